"""A libfive-style tape: a Shape tree flattened once into instructions, run by numba.

``compile_shape(shape)`` walks the tree once and writes its nodes in postfix order as
instructions over a small stack of value registers: a leaf pushes its value, an
operator pops its operands and pushes its result, and a
:class:`~volcsg.shapes.base.Transformed` node pushes the transformed coordinates on a
stack of coordinate registers before its subtree and pops them after it (multiplying
the subtree's value by the transform's ``s``).  N-ary unions and intersections are
folded from the left, as :class:`~volcsg.shapes.csg.Union` does.  The modelling nodes
(issue 15) work the same way: a smooth :class:`~volcsg.shapes.csg.Join` is a binary
instruction per operand (a round or chamfer one is external), a shell a unary one, the 2-D profiles are leaves, and a plain
extrusion, a revolve and each candidate copy of a repeat push their own coordinate map
(the section at ``z = 0``; ``(hypot(x, y) - offset, z, 0)``; ``p - i * spacing``) before
their subtree, which a repeat emits once per copy and folds with ``max``.  A mapped
subtree with external leaves is made external whole (their numpy evaluation could not
follow the map).

The kernel runs in parallel over chunks of :data:`CHUNK` points; as in libfive, a
register holds one value per point of the chunk, and each instruction is one tight
loop over the chunk (one loop per opcode, so that the compiler vectorises it and the
dispatch is paid once per chunk, not once per point: about 6x faster than a
point-by-point interpreter on the classic CSG part).  The registers are allocated once
per chunk; there is no numpy temporary per node.  The kernel is compiled on first use
(a few seconds) and cached on disk by numba.

Nodes the tape has no instruction for (data fields, RBF fields, grafts, space maps,
the warps of :mod:`.warps`, twisted or tapered extrusions, round and chamfer joins (which
evaluate their operands' own compiled fields at other points), user subclasses: anything
whose exact type is not in the table) become *external*
leaves: before the kernel runs, each is evaluated with numpy at its local points
(through the Transformed nodes above it, exactly as their ``_eval`` would) and its
values are passed in as a row of the kernel's ``ext`` array.  So a partly compilable
tree still gains.

The instructions use the same floating-point formulas as the numpy evaluators
(``np.linalg.norm`` of three components is ``sqrt((x*x + y*y) + z*z)``, left folds in
the same order, and so on): values equal ``shape._eval`` bit for bit for axis-aligned
primitives and within a few units in the last place elsewhere (numpy's matrix products
go through BLAS, which may fuse or reorder the three products of a dot product).

Interval bounds run on the same tape (issue 12): a second kernel executes the
instructions over boxes, each value register holding a ``(lo, hi)`` pair and each
coordinate register a box, with the rule of the numpy node each instruction stands for
(a sphere's exact range, the other primitives' value at the box centre plus or minus
their Lipschitz constant times half the diagonal, a transform on the box of its mapped
corners, the folds on operands clipped to ``+-BIG``, the R-functions at the interval
ends, Pasko's blend by the range of its displacement, complements and offsets), so the
bounds equal the numpy ones to rounding and the sampler keeps exactly the same blocks.
External leaves get their numpy interval over their local boxes.  Trees with a node
that has no interval rule here (the joins, shells, extrusions, revolves, repeats and
2-D profiles) keep the numpy intervals of the original, which a :class:`Compiled`
shape keeps, with its ``lipschitz`` and ``distance_outside``.  Setting the
environment variable ``VOLCSG_TAPE=0`` turns compilation off (``compile_shape``
returns its argument), for benchmarks and debugging.
"""
from __future__ import annotations

import logging
import math
import os

import numba
import numpy as np

from .base import BIG, Shape, Transformed
from .csg import Blend, Complement, Intersection, Join, Offset, Union, reach
from .modelling import Extrude, Repeat, Revolve, Shell
from .primitives import Box, Cone, Cylinder, Drill, Ellipsoid, HalfSpace, Sphere, Torus
from .profiles import Circle, Polygon, Rectangle

log = logging.getLogger("volcsg")

# opcodes
SPHERE, BOX, CYLINDER, CONE, TORUS, ELLIPSOID, HALFSPACE, DRILL = range(8)
MAX, MIN, RUNION, RINTER, NEG, ADDC, BLEND = range(10, 17)
PUSHX, POPX = 20, 21
EXT = 30
SMAX, SMIN = 40, 41         # csg.Join's smooth joins (round and chamfer are external)
SHELL = 50
PUSHZ0, PUSHREV, PUSHREP, EXTRUDE = range(60, 64)       # section at z = 0, revolve, repeat
CIRCLE, RECT2, POLYGON = range(70, 73)                  # profiles
JOIN_CODES = {("k", True): SMAX, ("k", False): SMIN}
TIPS = {"flat": 0, "ball": 1, "cone": 2}

CHUNK = 128        # points per parallel work item: each instruction loops over them


# -- kernel ---------------------------------------------------------------------------------

@numba.njit(cache=True, error_model="numpy", inline="always")
def _norm3(x, y, z):
    return np.sqrt((x * x + y * y) + z * z)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _rz(x, y, z, q, k):
    dx, dy, dz = x - q[k], y - q[k + 1], z - q[k + 2]
    ax, ay, az = q[k + 3], q[k + 4], q[k + 5]
    w = (dx * ax + dy * ay) + dz * az
    return _norm3(dx - w * ax, dy - w * ay, dz - w * az), w


@numba.njit(cache=True, error_model="numpy", inline="always")
def _capped(rho, z, radius, h2):
    d0, d1 = rho - radius, abs(z) - h2
    m0, m1 = max(d0, 0.0), max(d1, 0.0)
    return -(min(max(d0, d1), 0.0) + np.sqrt(m0 * m0 + m1 * m1))


@numba.njit(cache=True, error_model="numpy", inline="always")
def _sphere(x, y, z, q, k):
    return q[k + 3] - _norm3(x - q[k], y - q[k + 1], z - q[k + 2])


@numba.njit(cache=True, error_model="numpy", inline="always")
def _box(x, y, z, q, k):
    qx = abs(x - q[k]) - q[k + 3]
    qy = abs(y - q[k + 1]) - q[k + 4]
    qz = abs(z - q[k + 2]) - q[k + 5]
    outside = _norm3(max(qx, 0.0), max(qy, 0.0), max(qz, 0.0))
    inside = min(max(max(qx, qy), qz), 0.0)
    return q[k + 6] - outside - inside


@numba.njit(cache=True, error_model="numpy", inline="always")
def _cylinder(x, y, z, q, k):
    rho, w = _rz(x, y, z, q, k)
    return _capped(rho, w, q[k + 6], q[k + 7])


@numba.njit(cache=True, error_model="numpy", inline="always")
def _segment(rho, w, r0, z0, r1, z1):
    er, ez = r1 - r0, z1 - z0
    t = min(max(((rho - r0) * er + (w - z0) * ez) / (er * er + ez * ez), 0.0), 1.0)
    dr = rho - (r0 + t * er)
    dz = w - (z0 + t * ez)
    return np.sqrt(dr * dr + dz * dz)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _frustum(rho, w, z0, a, z1, b, length):
    # primitives.frustum, the same operations in the same order
    hz, dr = z1 - z0, b - a
    side = (hz * (a - rho) + dr * (w - z0)) / length
    inside = min(min(side, w - z0), z1 - w)
    if inside >= 0:
        return inside
    out = min(_segment(rho, w, 0.0, z0, a, z0), _segment(rho, w, a, z0, b, z1))
    if b > 0:
        out = min(out, _segment(rho, w, 0.0, z1, b, z1))
    return -out


@numba.njit(cache=True, error_model="numpy", inline="always")
def _cone(x, y, z, q, k):
    rho, w = _rz(x, y, z, q, k)
    return _frustum(rho, w, 0.0, q[k + 6], q[k + 7], q[k + 8], q[k + 9])


@numba.njit(cache=True, error_model="numpy", inline="always")
def _torus(x, y, z, q, k):
    rho, w = _rz(x, y, z, q, k)
    return q[k + 7] - math.hypot(rho - q[k + 6], w)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _ellipsoid(x, y, z, q, k):
    n = _norm3((x - q[k]) / q[k + 3], (y - q[k + 1]) / q[k + 4], (z - q[k + 2]) / q[k + 5])
    return q[k + 6] * (1.0 - n)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _halfspace(x, y, z, q, k):
    return ((q[k] - x) * q[k + 3] + (q[k + 1] - y) * q[k + 4]) + (q[k + 2] - z) * q[k + 5]


@numba.njit(cache=True, error_model="numpy", inline="always")
def _drill(x, y, z, q, k):
    rho, w = _rz(x, y, z, q, k)
    radius, shank, tip = q[k + 6], q[k + 7], q[k + 8]
    f = _capped(rho, w - shank / 2, radius, shank / 2)
    if tip == 1.0:
        f = max(f, radius - math.hypot(rho, w - shank))
    elif tip == 2.0:
        f = max(f, _frustum(rho, w, shank, radius, q[k + 9], 0.0, q[k + 10]))
    return f


@numba.njit(cache=True, error_model="numpy")
def _leaves(op, x, y, z, q, k, v, m):
    # v[i] = the leaf's value at (x[i], y[i], z[i]), i < m: one loop per opcode
    if op == SPHERE:
        for i in range(m):
            v[i] = _sphere(x[i], y[i], z[i], q, k)
    elif op == BOX:
        for i in range(m):
            v[i] = _box(x[i], y[i], z[i], q, k)
    elif op == CYLINDER:
        for i in range(m):
            v[i] = _cylinder(x[i], y[i], z[i], q, k)
    elif op == CONE:
        for i in range(m):
            v[i] = _cone(x[i], y[i], z[i], q, k)
    elif op == TORUS:
        for i in range(m):
            v[i] = _torus(x[i], y[i], z[i], q, k)
    elif op == ELLIPSOID:
        for i in range(m):
            v[i] = _ellipsoid(x[i], y[i], z[i], q, k)
    elif op == HALFSPACE:
        for i in range(m):
            v[i] = _halfspace(x[i], y[i], z[i], q, k)
    else:
        for i in range(m):
            v[i] = _drill(x[i], y[i], z[i], q, k)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _blend(a, b, q, k):
    r = a + b + math.hypot(a, b) if q[k + 3] == 1.0 else a + b - math.hypot(a, b)
    t1, t2 = a / q[k + 1], b / q[k + 2]
    return r + q[k] / ((1.0 + t1 * t1) + t2 * t2)


@numba.njit(cache=True, error_model="numpy")
def _binaries(op, a, b, q, k, m):
    # a[i] = op(a[i], b[i]), i < m: the left operand is overwritten
    if op == MAX:
        for i in range(m):
            a[i] = max(a[i], b[i])
    elif op == MIN:
        for i in range(m):
            a[i] = min(a[i], b[i])
    elif op == RUNION:
        for i in range(m):
            a[i] = a[i] + b[i] + math.hypot(a[i], b[i])
    elif op == RINTER:
        for i in range(m):
            a[i] = a[i] + b[i] - math.hypot(a[i], b[i])
    else:
        for i in range(m):
            a[i] = _blend(a[i], b[i], q, k)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _join(op, a, b, r):
    if op == SMAX:
        w = min(max(0.5 + 0.5 * (a - b) / r, 0.0), 1.0)
        return b + (a - b) * w + r * w * (1.0 - w)
    w = min(max(0.5 + 0.5 * (b - a) / r, 0.0), 1.0)
    return b + (a - b) * w - r * w * (1.0 - w)


@numba.njit(cache=True, error_model="numpy")
def _joins(op, a, b, r, m):
    # a[i] = join(a[i], b[i]), i < m
    for i in range(m):
        a[i] = _join(op, a[i], b[i], r)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _extrude_join(a, b):
    return max(min(a, b), 0.0) - math.hypot(max(-a, 0.0), max(-b, 0.0))


@numba.njit(cache=True, error_model="numpy", inline="always")
def _rect2(x, y, q, k):
    qx = abs(x - q[k]) - q[k + 2]
    qy = abs(y - q[k + 1]) - q[k + 3]
    return q[k + 4] - math.hypot(max(qx, 0.0), max(qy, 0.0)) - min(max(qx, qy), 0.0)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _polygon(x, y, q, k):
    n = int(q[k])
    d2, sign = np.inf, 1.0
    for i in range(n):
        j = n - 1 if i == 0 else i - 1
        vx, vy = q[k + 1 + 2 * i], q[k + 2 + 2 * i]
        ex, ey = q[k + 1 + 2 * j] - vx, q[k + 2 + 2 * j] - vy
        wx, wy = x - vx, y - vy
        t = min(max((wx * ex + wy * ey) / (ex * ex + ey * ey), 0.0), 1.0)
        bx, by = wx - ex * t, wy - ey * t
        d2 = min(d2, bx * bx + by * by)
        c1, c2, c3 = y >= vy, y < q[k + 2 + 2 * j], ex * wy > ey * wx
        if (c1 and c2 and c3) or (not c1 and not c2 and not c3):
            sign = -sign
    return -sign * np.sqrt(d2)


@numba.njit(cache=True, error_model="numpy")
def _profiles(op, x, y, q, k, v, m):
    if op == CIRCLE:
        for i in range(m):
            v[i] = q[k + 2] - math.hypot(x[i] - q[k], y[i] - q[k + 1])
    elif op == RECT2:
        for i in range(m):
            v[i] = _rect2(x[i], y[i], q, k)
    else:
        for i in range(m):
            v[i] = _polygon(x[i], y[i], q, k)


@numba.njit(cache=True, error_model="numpy")
def _push_map(op, c, d, q, k, m):
    # d = the coordinates a section, a revolve or a repeat copy sees
    if op == PUSHZ0:
        for i in range(m):
            d[0, i], d[1, i], d[2, i] = c[0, i], c[1, i], 0.0
    elif op == PUSHREV:
        for i in range(m):
            d[0, i], d[1, i], d[2, i] = math.hypot(c[0, i], c[1, i]) - q[k], c[2, i], 0.0
    else:
        for j in range(3):
            s, o, n = q[k + j], q[k + 3 + j], q[k + 6 + j]
            for i in range(m):
                r = math.floor(c[j, i] / s + 0.5) if s > 0 else 0.0
                d[j, i] = c[j, i] - min(max(r + o, -n), n) * s


@numba.njit(cache=True, error_model="numpy")
def _push_x(c, d, q, k, m):
    # d = A^-1 (c - t) for the m points of the coordinate rows c (3, CHUNK)
    for i in range(m):
        dx, dy, dz = c[0, i] - q[k], c[1, i] - q[k + 1], c[2, i] - q[k + 2]
        for j in range(3):
            r = k + 3 + 3 * j
            d[j, i] = (dx * q[r] + dy * q[r + 1]) + dz * q[r + 2]


@numba.njit(cache=True, error_model="numpy")
def _chunk(i0, m, code, q, ext, vs, cs):
    sp, lv = 0, 0
    for j in range(code.shape[0]):
        op, k = code[j, 0], code[j, 1]
        if op < MAX:
            _leaves(op, cs[lv, 0], cs[lv, 1], cs[lv, 2], q, k, vs[sp], m)
            sp += 1
        elif op <= BLEND and op != NEG and op != ADDC:
            sp -= 1
            _binaries(op, vs[sp - 1], vs[sp], q, k, m)
        elif op == NEG:
            for i in range(m):
                vs[sp - 1, i] = -vs[sp - 1, i]
        elif op == ADDC:
            for i in range(m):
                vs[sp - 1, i] = vs[sp - 1, i] + q[k]
        elif op == PUSHX:
            _push_x(cs[lv], cs[lv + 1], q, k, m)
            lv += 1
        elif op == POPX:
            lv -= 1
            for i in range(m):
                vs[sp - 1, i] = q[k] * vs[sp - 1, i]
        elif op >= CIRCLE:
            _profiles(op, cs[lv, 0], cs[lv, 1], q, k, vs[sp], m)
            sp += 1
        elif op >= PUSHZ0 and op < EXTRUDE:
            _push_map(op, cs[lv], cs[lv + 1], q, k, m)
            lv += 1
        elif op == EXTRUDE:
            for i in range(m):
                vs[sp - 1, i] = _extrude_join(vs[sp - 1, i], q[k] - abs(cs[lv, 2, i]))
        elif op == SHELL:
            for i in range(m):
                vs[sp - 1, i] = min(vs[sp - 1, i] - q[k], q[k + 1] - vs[sp - 1, i])
        elif op == SMAX or op == SMIN:
            sp -= 1
            _joins(op, vs[sp - 1], vs[sp], q[k], m)
        else:
            for i in range(m):
                vs[sp, i] = ext[k, i0 + i]
            sp += 1


@numba.njit(cache=True, error_model="numpy", parallel=True)
def _run(points, code, q, ext, nv, nc, out):
    n = points.shape[0]
    for c in numba.prange((n + CHUNK - 1) // CHUNK):
        i0 = c * CHUNK
        m = min(n, i0 + CHUNK) - i0
        vs = np.empty((nv, CHUNK))
        cs = np.empty((nc, 3, CHUNK))
        for i in range(m):
            cs[0, 0, i], cs[0, 1, i], cs[0, 2, i] = points[i0 + i, 0], points[i0 + i, 1], points[i0 + i, 2]
        _chunk(i0, m, code, q, ext, vs, cs)
        for i in range(m):
            out[i0 + i] = vs[0, i]


# -- interval kernel ------------------------------------------------------------------------
# The same instructions over boxes: a value register holds (lo, hi) per box, a coordinate
# register the box's (lo, hi) corners.  Each instruction bounds as its numpy node does
# (Shape._interval and its overrides), in the same floating-point operations up to the
# order of the three products of a dot product: Sphere exactly, the other leaves by their
# value at the box centre -+ L times half the diagonal (NaN in ``lip``: no constant, an
# unbounded interval), a Transformed node on the box of its mapped corners, the folds on
# operands clipped to +-BIG, Pasko's blend by the range of its displacement.  (One
# difference: an R-function fold's running bound beyond +-BIG is clipped again before
# the next operand, where numpy's fold keeps it; both are unbounded there.)

@numba.njit(cache=True, error_model="numpy", inline="always")
def _clip_big(x):
    return min(max(x, -BIG), BIG)


@numba.njit(cache=True, error_model="numpy")
def _ileaves(op, blo, bhi, q, k, lipschitz, vlo, vhi, cx, cy, cz, m):
    if op == SPHERE:
        for i in range(m):
            nx = min(max(q[k], blo[0, i]), bhi[0, i]) - q[k]
            ny = min(max(q[k + 1], blo[1, i]), bhi[1, i]) - q[k + 1]
            nz = min(max(q[k + 2], blo[2, i]), bhi[2, i]) - q[k + 2]
            fx = max(abs(blo[0, i] - q[k]), abs(bhi[0, i] - q[k]))
            fy = max(abs(blo[1, i] - q[k + 1]), abs(bhi[1, i] - q[k + 1]))
            fz = max(abs(blo[2, i] - q[k + 2]), abs(bhi[2, i] - q[k + 2]))
            vlo[i] = q[k + 3] - _norm3(fx, fy, fz)
            vhi[i] = q[k + 3] - _norm3(nx, ny, nz)
        return
    for i in range(m):
        cx[i] = 0.5 * (blo[0, i] + bhi[0, i])
        cy[i] = 0.5 * (blo[1, i] + bhi[1, i])
        cz[i] = 0.5 * (blo[2, i] + bhi[2, i])
    _leaves(op, cx, cy, cz, q, k, vlo, m)
    for i in range(m):
        if np.isnan(lipschitz):
            vlo[i], vhi[i] = -np.inf, np.inf
        else:
            r = _norm3(max(bhi[0, i] - cx[i], cx[i] - blo[0, i]), max(bhi[1, i] - cy[i], cy[i] - blo[1, i]),
                       max(bhi[2, i] - cz[i], cz[i] - blo[2, i]))      # as Shape._interval
            v = vlo[i]
            vlo[i], vhi[i] = v - lipschitz * r, v + lipschitz * r


@numba.njit(cache=True, error_model="numpy")
def _ibinaries(op, alo, ahi, blo, bhi, q, k, m):
    # (alo, ahi) = op of the two intervals, i < m: the left operand is overwritten
    for i in range(m):
        l1, h1, l2, h2 = _clip_big(alo[i]), _clip_big(ahi[i]), _clip_big(blo[i]), _clip_big(bhi[i])
        if op == MAX:
            alo[i], ahi[i] = max(l1, l2), max(h1, h2)
        elif op == MIN:
            alo[i], ahi[i] = min(l1, l2), min(h1, h2)
        elif op == RUNION:
            alo[i], ahi[i] = l1 + l2 + math.hypot(l1, l2), h1 + h2 + math.hypot(h1, h2)
        elif op == RINTER:
            alo[i], ahi[i] = l1 + l2 - math.hypot(l1, l2), h1 + h2 - math.hypot(h1, h2)
        else:                                       # csg.Blend._interval
            s1, t1 = _sq_range(l1, h1)
            s2, t2 = _sq_range(l2, h2)
            a12, a22 = q[k + 1] ** 2, q[k + 2] ** 2
            d_small = q[k] / ((1.0 + t1 / a12) + t2 / a22)
            d_big = q[k] / ((1.0 + s1 / a12) + s2 / a22)
            dlo, dhi = min(d_small, d_big), max(d_small, d_big)
            if q[k + 3] == 1.0:
                alo[i] = l1 + l2 + math.hypot(l1, l2) + dlo
                ahi[i] = h1 + h2 + math.hypot(h1, h2) + dhi
            else:
                alo[i] = l1 + l2 - math.hypot(l1, l2) + dlo
                ahi[i] = h1 + h2 - math.hypot(h1, h2) + dhi


@numba.njit(cache=True, error_model="numpy", inline="always")
def _sq_range(lo, hi):
    lo2, hi2 = lo * lo, hi * hi
    return (0.0 if lo <= 0 and hi >= 0 else min(lo2, hi2)), max(lo2, hi2)


@numba.njit(cache=True, error_model="numpy")
def _ipush_x(alo, ahi, dlo, dhi, q, k, m):
    # the box of the 8 corners of each box, each mapped by A^-1 (c - t)
    for i in range(m):
        for j in range(3):
            dlo[j, i], dhi[j, i] = np.inf, -np.inf
        for corner in range(8):
            x = ahi[0, i] if corner & 4 else alo[0, i]
            y = ahi[1, i] if corner & 2 else alo[1, i]
            z = ahi[2, i] if corner & 1 else alo[2, i]
            dx, dy, dz = x - q[k], y - q[k + 1], z - q[k + 2]
            for j in range(3):
                r = k + 3 + 3 * j
                v = (dx * q[r] + dy * q[r + 1]) + dz * q[r + 2]
                dlo[j, i] = min(dlo[j, i], v)
                dhi[j, i] = max(dhi[j, i], v)


@numba.njit(cache=True, error_model="numpy")
def _ichunk(i0, m, code, q, lip, elo, ehi, vlo, vhi, clo, chi, tmp):
    sp, lv = 0, 0
    for j in range(code.shape[0]):
        op, k = code[j, 0], code[j, 1]
        if op < MAX:
            _ileaves(op, clo[lv], chi[lv], q, k, lip[j], vlo[sp], vhi[sp], tmp[0], tmp[1], tmp[2], m)
            sp += 1
        elif op <= BLEND and op != NEG and op != ADDC:
            sp -= 1
            _ibinaries(op, vlo[sp - 1], vhi[sp - 1], vlo[sp], vhi[sp], q, k, m)
        elif op == NEG:
            for i in range(m):
                vlo[sp - 1, i], vhi[sp - 1, i] = -vhi[sp - 1, i], -vlo[sp - 1, i]
        elif op == ADDC:
            for i in range(m):
                vlo[sp - 1, i] += q[k]
                vhi[sp - 1, i] += q[k]
        elif op == PUSHX:
            _ipush_x(clo[lv], chi[lv], clo[lv + 1], chi[lv + 1], q, k, m)
            lv += 1
        elif op == POPX:
            lv -= 1
            for i in range(m):
                vlo[sp - 1, i] = q[k] * vlo[sp - 1, i]
                vhi[sp - 1, i] = q[k] * vhi[sp - 1, i]
        else:                                       # EXT (the builder allows nothing else)
            for i in range(m):
                vlo[sp, i], vhi[sp, i] = elo[k, i0 + i], ehi[k, i0 + i]
            sp += 1


@numba.njit(cache=True, error_model="numpy", parallel=True)
def _run_interval(lo, hi, code, q, lip, elo, ehi, nv, nc, flo, fhi):
    n = lo.shape[0]
    for c in numba.prange((n + CHUNK - 1) // CHUNK):
        i0 = c * CHUNK
        m = min(n, i0 + CHUNK) - i0
        vlo = np.empty((nv, CHUNK))
        vhi = np.empty((nv, CHUNK))
        clo = np.empty((nc, 3, CHUNK))
        chi = np.empty((nc, 3, CHUNK))
        tmp = np.empty((3, CHUNK))
        for i in range(m):
            for j in range(3):
                clo[0, j, i], chi[0, j, i] = lo[i0 + i, j], hi[i0 + i, j]
        _ichunk(i0, m, code, q, lip, elo, ehi, vlo, vhi, clo, chi, tmp)
        for i in range(m):
            flo[i0 + i], fhi[i0 + i] = vlo[0, i], vhi[0, i]


# -- compiler -------------------------------------------------------------------------------

def _frame_params(s):
    return [*s.center, *s.axis]


def _drill_params(s):
    tip = TIPS[s.tip]
    depth = s.depth if tip == 2 else 0.0
    length = s.length if tip == 2 else 1.0
    return [*_frame_params(s), s.radius, s.shank, float(tip), depth, length]


#: exact type -> (opcode, parameters) of the leaves the tape computes itself
LEAVES = {
    Sphere: (SPHERE, lambda s: [*s.center, s.radius]),
    Box: (BOX, lambda s: [*s.center, *(s.half - s.rounding), s.rounding]),
    Cylinder: (CYLINDER, lambda s: [*_frame_params(s), s.radius, s.h2]),
    Cone: (CONE, lambda s: [*_frame_params(s), s.r0, s.height, s.r1, s.length]),
    Torus: (TORUS, lambda s: [*_frame_params(s), s.major, s.minor]),
    Ellipsoid: (ELLIPSOID, lambda s: [*s.center, *s.radii, s.radii.min()]),
    HalfSpace: (HALFSPACE, lambda s: [*s.point, *s.normal]),
    Drill: (DRILL, _drill_params),
    Circle: (CIRCLE, lambda s: [*s.center, s.radius]),
    Rectangle: (RECT2, lambda s: [*s.center, *(s.half - s.rounding), s.rounding]),
    Polygon: (POLYGON, lambda s: [len(s.vertices), *s.vertices.reshape(-1)]),
}


class _Builder:
    """Collects instructions, parameters and external leaves while walking a tree."""

    def __init__(self):
        self.code, self.params, self.externals, self.fallback = [], [], [], set()
        self.sp, self.nv, self.lv, self.nc, self.leaves = 0, 1, 0, 1, 0
        self.lip = []             # per instruction: a leaf's Lipschitz constant (NaN: none)
        self.intervals = True     # False once an instruction has no interval rule

    def emit(self, op, params=(), push=0, lipschitz=None):
        self.code.append((op, len(self.params)))
        self.params.extend(float(v) for v in params)
        self.lip.append(np.nan if lipschitz is None else float(lipschitz))
        self.sp += push
        self.nv = max(self.nv, self.sp)

    def node(self, s, chain):
        t = type(s)
        if t in LEAVES:
            op, make = LEAVES[t]
            self.emit(op, make(s), push=1, lipschitz=s.lipschitz)
            self.leaves += 1
            # the interval kernel bounds a Sphere exactly and other leaves as the base
            # class does (their value at the centre -+ L r); a leaf with its own rule
            # (the profiles) keeps the numpy intervals for the whole tree
            if t is not Sphere and t._interval is not Shape._interval:
                self.intervals = False
        elif t is Transformed:
            self.emit(PUSHX, [*s.t, *s.a_inv.reshape(-1)])
            self.lv += 1
            self.nc = max(self.nc, self.lv + 1)
            self.node(s.child, chain + (s,))
            self.lv -= 1
            self.emit(POPX, [s.s])
        elif t is Union or t is Intersection:
            self.fold(s, chain)
        elif t is Compiled:                 # a compiled subtree: its tree, inlined
            self.node(s.original, chain)
        elif t is Complement:
            self.node(s.child, chain)
            self.emit(NEG)
        elif t is Offset:
            self.node(s.child, chain)
            self.emit(ADDC, [s.distance])
        elif t is Blend:
            self.node(s.children[0], chain)
            self.node(s.children[1], chain)
            self.emit(BLEND, [s.a0, s.a1, s.a2, 1.0 if s.union else 0.0], push=-1)
        elif not self.modelling(s, t, chain):
            self.external(s, chain)

    def external(self, s, chain):
        """An external leaf: ``s`` evaluated with numpy through the Transformed ``chain``."""
        self.code.append((EXT, len(self.externals)))
        self.lip.append(np.nan)
        self.externals.append((s, chain))
        self.fallback.add(type(s).__name__)
        self.sp += 1
        self.nv = max(self.nv, self.sp)

    def modelling(self, s, t, chain):
        """Emit the nodes of :mod:`.modelling` and csg joins; False for any other type.
        Their intervals stay on numpy (the interval kernel has no rule for them)."""
        if t is Join and s.join != "k":
            return False        # round and chamfer evaluate their operands elsewhere: numpy
        if t in (Join, Shell, Extrude, Revolve, Repeat):
            self.intervals = False
        if t is Join:
            op = JOIN_CODES[s.join, s.union]
            self.node(s.children[0], chain)
            for c in s.children[1:]:
                self.node(c, chain)
                self.emit(op, [s.radius], push=-1)
        elif t is Shell:
            self.node(s.child, chain)
            self.emit(SHELL, [s.a, s.b])
        elif (t is Extrude and s.plain) or t is Revolve:
            if not self.mapped(s.child, PUSHZ0 if t is Extrude else PUSHREV,
                               [] if t is Extrude else [s.offset]):
                return False
            if t is Extrude:
                self.emit(EXTRUDE, [s.h2])
        elif t is Repeat:
            for j, o in enumerate(s.offsets):
                if not self.mapped(s.child, PUSHREP, [*s.spacing, *o, *s.count]):
                    return False
                if j:
                    self.emit(MAX, push=-1)
        else:
            return False
        return True

    def mapped(self, child, op, params):
        """``child`` under the coordinate map ``op``; False (nothing emitted) when the
        child has external leaves, whose numpy evaluation cannot follow the map."""
        probe = _Builder()
        probe.node(child, ())
        if probe.externals:
            return False
        self.emit(op, params)
        self.lv += 1
        self.nc = max(self.nc, self.lv + 1)
        self.node(child, ())
        self.lv -= 1
        self.emit(POPX, [1.0])
        return True

    def fold(self, s, chain):
        if s.kind == "minmax":
            op = MAX if type(s) is Union else MIN
        else:
            op = RUNION if type(s) is Union else RINTER
        self.node(s.children[0], chain)
        for c in s.children[1:]:
            self.node(c, chain)
            self.emit(op, push=-1)


class Compiled(Shape):
    """A Shape evaluated by its tape (see the module docstring); made by :func:`compile_shape`.

    Values come from the numba kernel (external leaves from numpy), and so do interval
    bounds where every node has an interval rule (``lip`` not None; else the original's
    intervals); bounds, ``lipschitz`` and ``distance_outside`` are the original's.  It
    pickles (plain numpy arrays and the original shape).

    Parameters
    ----------
    original : Shape
        The tree that was compiled.
    code : (M, 2) ndarray of int64
        Instructions ``(opcode, parameter offset or external column)``.
    params : (P,) ndarray of float64
        The instructions' parameters.
    externals : list of (Shape, tuple of Transformed)
        The external leaves and the Transformed nodes above each, outermost first.
    depths : (int, int)
        Depths of the value stack and of the coordinate stack.
    lip : (M,) ndarray of float64, optional
        Per instruction, a leaf's Lipschitz constant (NaN: none, or not a leaf), for
        the interval kernel; None: the tree has a node without an interval rule.

    Attributes
    ----------
    original : Shape
        The tree that was compiled.
    fallback : tuple of str
        Type names of the nodes evaluated with numpy (external leaves).
    """

    def __init__(self, original, code, params, externals, depths, lip=None):
        self.original = original
        self.children = (original,)
        self.code = np.ascontiguousarray(code, dtype=np.int64).reshape(-1, 2)
        self.params = np.ascontiguousarray(params, dtype=np.float64)
        self.externals = list(externals)
        self.depths = (int(depths[0]), int(depths[1]))
        # the leaves' Lipschitz constants for the interval kernel; None: intervals by numpy
        self.lip = None if lip is None else np.ascontiguousarray(lip, dtype=np.float64)
        self.lipschitz = original.lipschitz
        self.distance_outside = original.distance_outside
        self.fallback = tuple(sorted({type(s).__name__ for s, _ in self.externals}))
        super().__init__(original._bounds)

    def external_values(self, p):
        """Values of the external leaves at ``p``, each at its own local points.

        Parameters
        ----------
        p : (N, 3) ndarray of float64
            Points in world units.

        Returns
        -------
        (E, N) ndarray of float64
            Row ``e``: external leaf ``e`` evaluated with numpy at ``p`` mapped through
            the Transformed nodes above it (as their ``_eval`` maps them).
        """
        ext = np.zeros((len(self.externals), len(p)))
        for e, (s, chain) in enumerate(self.externals):
            q = p
            for t in chain:
                q = t._local(q)
            ext[e] = s._eval(q)
        return ext

    def _eval(self, p):
        p = np.ascontiguousarray(p, dtype=np.float64)
        out = np.empty(len(p))
        if len(p):
            _run(p, self.code, self.params, self.external_values(p), self.depths[0], self.depths[1], out)
        return out

    def external_intervals(self, lo, hi):
        """Intervals of the external leaves over boxes, each over its own local boxes.

        Parameters
        ----------
        lo, hi : (B, 3) ndarray of float64
            Boxes in world units.

        Returns
        -------
        lo, hi : (E, B) ndarray of float64
            Row ``e``: external leaf ``e``'s numpy interval over the boxes mapped
            through the Transformed nodes above it (the box of the mapped corners, as
            their ``_interval`` maps them), before those nodes' scale factors.
        """
        elo = np.zeros((len(self.externals), len(lo)))
        ehi = np.zeros((len(self.externals), len(lo)))
        for e, (s, chain) in enumerate(self.externals):
            a, b = lo, hi
            for t in chain:
                a, b = t.local_box(a, b)
            elo[e], ehi[e] = s._interval(a, b)
        return elo, ehi

    def _interval(self, lo, hi):
        if self.lip is None:
            return self.original._interval(lo, hi)
        lo = np.ascontiguousarray(lo, dtype=np.float64)
        hi = np.ascontiguousarray(hi, dtype=np.float64)
        flo, fhi = np.empty(len(lo)), np.empty(len(lo))
        if len(lo):
            elo, ehi = self.external_intervals(lo, hi)
            _run_interval(lo, hi, self.code, self.params, self.lip, elo, ehi, self.depths[0], self.depths[1],
                          flo, fhi)
        return flo, fhi

    def reach_bound(self):
        """The original's reach (see :func:`volcsg.shapes.csg.reach`)."""
        return reach(self.original)


def compile_shape(shape):
    """Flatten ``shape`` into a tape evaluated by a numba kernel.

    Parameters
    ----------
    shape : Shape
        Any Shape tree.

    Returns
    -------
    Shape
        A :class:`Compiled` shape with the same bounds and (to rounding) the same
        values and intervals; or ``shape`` itself when it has no node the tape computes (every leaf
        external), when it already is a Compiled shape, or when the environment
        variable ``VOLCSG_TAPE`` is ``0``.

    Notes
    -----
    Logs once (logger ``"volcsg"``, INFO) the node types evaluated with numpy.
    """
    if isinstance(shape, Compiled) or os.environ.get("VOLCSG_TAPE", "1") == "0":
        return shape
    b = _Builder()
    b.node(shape, ())
    if b.leaves == 0:
        return shape
    if b.fallback:
        log.info("tape: %s evaluated with numpy (not compiled)", ", ".join(sorted(b.fallback)))
    return Compiled(shape, b.code, b.params, b.externals, (b.nv, b.nc), b.lip if b.intervals else None)
