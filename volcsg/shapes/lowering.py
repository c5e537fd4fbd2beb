"""The arithmetic form of each built-in node: one registration per node type.

Each function ``lower_X(node, b, xyz)`` writes node ``X``'s field into the
:class:`~volcsg.shapes.program.Builder` ``b`` as opcodes of :mod:`.ops`, at the
coordinates ``xyz`` (three SSA ids), and returns the id of its value; its operands are
lowered by ``b.lower(child, xyz)``.  The interval and derivative of every node follow
from the opcodes' rules, so a node type needs nothing else to be sampled with tape
shortening, sliced, and differentiated exactly.  :func:`~volcsg.shapes.program.register`
adds a user's own node type the same way.

These are the only definitions of the built-in nodes' fields: no numpy twin stands
beside them (the tests hold them to an independent numpy evaluator,
``tests/numpy_fields.py``, written from the nodes' docstrings).  A dot product is
``(x a0 + y a1) + z a2``, a fold goes from the left.  The radial coordinate of the solids
of revolution is written in the axis' frame, ``|(d . u, d . v)|``, whose interval is the
box's own (``|d - (d . a) a|`` repeats ``d``, which interval arithmetic cannot see); a
frustum's two sides are joined by ``ifge0``.

The warps (twist, bend, taper) and the twisted or tapered extrusions are written as
their maps: a rotation by ``cos``/``sin`` of ``k u``, a scale linear in z clipped by
``max``/``min``; their intervals then follow from the opcodes'.

A polygon's sign is its crossings (``lt`` as 0/1, the flips a product of +-1) and a
repeat's copies are about ``floor(p / spacing + 0.5)``: their values equal the tests'
numpy evaluator's bit for bit; their intervals are loose near a vertex's height (the crossing tests of a
box) and over a box spanning copies, and tighten as the boxes shrink.

Not lowered (each enters a program as an ``extern`` row, its own numpy value and
interval): round and chamfer joins (they project onto their operands at other points),
data and RBF fields, elevations, Volumes and grafts.  (The space map's warp is registered
beside its class: :func:`volcsg.fields.spacemap.lower_mapped`.)
"""
from __future__ import annotations

from .base import Transformed
from .csg import Blend, Complement, Intersection, Join, Offset, Union
from .modelling import Extrude, Repeat, Revolve, Shell
from .primitives import (Box, Cone, Cylinder, Drill, Ellipsoid, HalfSpace, Sphere, Torus,
                         axis_frame)
from .profiles import Circle, Polygon, Rectangle
from .warps import Rotational, Taper


def _dot(b, d, vec):
    """``(d0 v0 + d1 v1) + d2 v2`` with constant ``vec`` (zero terms left out: for finite
    coordinates the same value)."""
    terms = [b.mul(d[k], b.c(vec[k])) for k in range(len(d)) if vec[k] != 0.0]
    if not terms:
        return b.c(0.0)
    v = terms[0]
    for t in terms[1:]:
        v = b.add(v, t)
    return v


def _norm(b, comps):
    v = b.square(comps[0])
    for c in comps[1:]:
        v = b.add(v, b.square(c))
    return b.sqrt(v)


def _minus(b, xyz, point):
    return [b.sub(xyz[k], b.c(point[k])) for k in range(3)]


def _rz(node, b, xyz):
    """Radial and axial coordinates about ``node.center`` and ``node.axis``."""
    d = _minus(b, xyz, node.center)
    frame = axis_frame(node.axis)
    rho = _norm(b, [_dot(b, d, frame[0]), _dot(b, d, frame[1])])
    return rho, _dot(b, d, node.axis)


def _capped(b, rho, z, radius, h2):
    # -(min(max(d), 0) + |max(d, 0)|) with d = (rho - radius, |z| - h2)
    d0, d1 = b.sub(rho, b.c(radius)), b.sub(b.abs(z), b.c(h2))
    zero = b.c(0.0)
    inner = b.min(b.max(d0, d1), zero)
    outer = b.sqrt(b.add(b.square(b.max(d0, zero)), b.square(b.max(d1, zero))))
    return b.neg(b.add(inner, outer))


def _segment(b, rho, z, r0, z0, r1, z1):
    er, ez = r1 - r0, z1 - z0
    t = b.div(b.add(b.mul(b.sub(rho, b.c(r0)), b.c(er)), b.mul(b.sub(z, b.c(z0)), b.c(ez))),
              b.c(er * er + ez * ez))
    t = b.min(b.max(t, b.c(0.0)), b.c(1.0))
    dr = b.sub(rho, b.add(b.c(r0), b.mul(t, b.c(er))))
    dz = b.sub(z, b.add(b.c(z0), b.mul(t, b.c(ez))))
    return b.sqrt(b.add(b.square(dr), b.square(dz)))


def _frustum(b, rho, z, z0, a, z1, r1, length):
    hz, dr = z1 - z0, r1 - a
    side = b.div(b.add(b.mul(b.c(hz), b.sub(b.c(a), rho)), b.mul(b.c(dr), b.sub(z, b.c(z0)))), b.c(length))
    inside = b.min(b.min(side, b.sub(z, b.c(z0))), b.sub(b.c(z1), z))
    out = b.min(_segment(b, rho, z, 0.0, z0, a, z0), _segment(b, rho, z, a, z0, r1, z1))
    if r1 > 0:
        out = b.min(out, _segment(b, rho, z, 0.0, z1, r1, z1))
    return b.ifge0(inside, b.neg(out))


def lower_sphere(s, b, xyz):
    return b.sub(b.c(s.radius), _norm(b, _minus(b, xyz, s.center)))


def lower_box(s, b, xyz):
    half = s.half - s.rounding
    q = [b.sub(b.abs(b.sub(xyz[k], b.c(s.center[k]))), b.c(half[k])) for k in range(3)]
    zero = b.c(0.0)
    outside = _norm(b, [b.max(v, zero) for v in q])
    inside = b.min(b.max(b.max(q[0], q[1]), q[2]), zero)
    return b.sub(b.sub(b.c(s.rounding), outside), inside)


def lower_cylinder(s, b, xyz):
    rho, z = _rz(s, b, xyz)
    return _capped(b, rho, z, s.radius, s.h2)


def lower_cone(s, b, xyz):
    rho, z = _rz(s, b, xyz)
    return _frustum(b, rho, z, 0.0, s.r0, s.height, s.r1, s.length)


def lower_torus(s, b, xyz):
    rho, z = _rz(s, b, xyz)
    return b.sub(b.c(s.minor), b.hypot(b.sub(rho, b.c(s.major)), z))


def lower_ellipsoid(s, b, xyz):
    d = [b.div(v, b.c(s.radii[k])) for k, v in enumerate(_minus(b, xyz, s.center))]
    return b.mul(b.c(s.radii.min()), b.sub(b.c(1.0), _norm(b, d)))


def lower_halfspace(s, b, xyz):
    return _dot(b, [b.sub(b.c(s.point[k]), xyz[k]) for k in range(3)], s.normal)


def lower_drill(s, b, xyz):
    rho, z = _rz(s, b, xyz)
    f = _capped(b, rho, b.sub(z, b.c(s.shank / 2)), s.radius, s.shank / 2)
    if s.tip == "ball":
        f = b.max(f, b.sub(b.c(s.radius), b.hypot(rho, b.sub(z, b.c(s.shank)))))
    elif s.tip == "cone":
        f = b.max(f, _frustum(b, rho, z, s.shank, s.radius, s.depth, 0.0, s.length))
    return f


def _r_fold(b, values, union):
    acc = values[0]
    for v in values[1:]:
        h = b.hypot(acc, v)
        acc = b.add(b.add(acc, v), h) if union else b.sub(b.add(acc, v), h)
    return acc


def lower_nary(s, b, xyz):
    values = [b.lower(c, xyz) for c in s.children]
    if s.kind != "minmax":
        return _r_fold(b, values, type(s) is Union)
    op = b.max if type(s) is Union else b.min
    acc = values[0]
    for v in values[1:]:
        acc = op(acc, v)
    return acc


def lower_complement(s, b, xyz):
    return b.neg(b.lower(s.child, xyz))


def lower_offset(s, b, xyz):
    return b.add(b.lower(s.child, xyz), b.c(s.distance))


def lower_blend(s, b, xyz):
    f1, f2 = (b.lower(c, xyz) for c in s.children)
    r = _r_fold(b, [f1, f2], s.union)
    disp = b.div(b.c(s.a0), b.add(b.add(b.c(1.0), b.square(b.div(f1, b.c(s.a1)))),
                                  b.square(b.div(f2, b.c(s.a2)))))
    return b.add(r, disp)


def _smooth(b, union, x, y, r):
    """fogleman's polynomial smooth max (union) or min: ``b + (a - b) w +- k w (1 - w)``,
    ``w = clip(1/2 +- (a - b) / 2k)``."""
    zero, k = b.c(0.0), b.c(r)
    if union:
        w = b.add(b.c(0.5), b.div(b.mul(b.c(0.5), b.sub(x, y)), k))
    else:
        w = b.add(b.c(0.5), b.div(b.mul(b.c(0.5), b.sub(y, x)), k))
    w = b.min(b.max(w, zero), b.c(1.0))
    bend = b.mul(b.mul(k, w), b.sub(b.c(1.0), w))
    base = b.add(y, b.mul(b.sub(x, y), w))
    return b.add(base, bend) if union else b.sub(base, bend)


def lower_join(s, b, xyz):
    if s.join != "k":
        raise b.NotLowered("a round or chamfer join (it evaluates its operands at other points)")
    values = [b.lower(c, xyz) for c in s.children]
    acc = values[0]
    for v in values[1:]:
        acc = _smooth(b, s.union, acc, v, s.radius)
    return acc


def lower_shell(s, b, xyz):
    g = b.lower(s.child, xyz)
    return b.min(b.sub(g, b.c(s.a)), b.sub(b.c(s.b), g))


def lower_extrude(s, b, xyz):
    x, y = xyz[0], xyz[1]
    if s.plain:
        g = b.lower(s.child, (x, y, b.c(0.0)))
    else:            # the section at z: turned by t(z) and scaled by sc(z), both linear in z
        u = b.div(b.add(b.min(b.max(xyz[2], b.c(-s.h2)), b.c(s.h2)), b.c(s.h2)), b.c(s.height))
        sc = b.add(b.c(1.0), b.mul(b.c(s.taper - 1.0), u))
        t = b.mul(b.c(s.twist), u)
        c, n = b.cos(t), b.sin(t)
        q = (b.div(b.add(b.mul(c, x), b.mul(n, y)), sc), b.div(b.sub(b.mul(c, y), b.mul(n, x)), sc))
        g = b.mul(sc, b.lower(s.child, (q[0], q[1], b.c(0.0))))
    h = b.sub(b.c(s.h2), b.abs(xyz[2]))
    zero = b.c(0.0)
    return b.sub(b.max(b.min(g, h), zero), b.hypot(b.max(b.neg(g), zero), b.max(b.neg(h), zero)))


def lower_revolve(s, b, xyz):
    rho = b.sub(b.hypot(xyz[0], xyz[1]), b.c(s.offset))
    return b.lower(s.child, (rho, xyz[2], b.c(0.0)))


def lower_circle(s, b, xyz):
    return b.sub(b.c(s.radius), b.hypot(b.sub(xyz[0], b.c(s.center[0])), b.sub(xyz[1], b.c(s.center[1]))))


def lower_rectangle(s, b, xyz):
    half = s.half - s.rounding
    q = [b.sub(b.abs(b.sub(xyz[k], b.c(s.center[k]))), b.c(half[k])) for k in range(2)]
    zero = b.c(0.0)
    outside = b.hypot(b.max(q[0], zero), b.max(q[1], zero))
    return b.sub(b.sub(b.c(s.rounding), outside), b.min(b.max(q[0], q[1]), zero))


def lower_polygon(s, b, xyz):
    """Quilez's ``sdPolygon``, :class:`~.profiles.Polygon`'s field: the least squared
    distance to an edge, the sign flipped per edge a ray along +x crosses (``lt``: a
    crossing's three tests as 0/1, the flip a product of ``1 - 2 flip``)."""
    x, y = xyz[0], xyz[1]
    v = s.vertices
    one = b.c(1.0)
    d2, sign = None, None
    for i in range(len(v)):
        vi, vj = v[i], v[i - 1]
        ex, ey = vj - vi
        wx, wy = b.sub(x, b.c(vi[0])), b.sub(y, b.c(vi[1]))
        t = b.div(b.add(b.mul(wx, b.c(ex)), b.mul(wy, b.c(ey))), b.c(ex * ex + ey * ey))
        t = b.min(b.max(t, b.c(0.0)), one)
        bx, by = b.sub(wx, b.mul(b.c(ex), t)), b.sub(wy, b.mul(b.c(ey), t))
        e2 = b.add(b.square(bx), b.square(by))
        d2 = e2 if d2 is None else b.min(d2, e2)
        c1 = b.sub(one, b.lt(y, b.c(vi[1])))               # y >= vi.y
        c2 = b.lt(y, b.c(vj[1]))                           # y < vj.y
        c3 = b.lt(b.mul(b.c(ey), wx), b.mul(b.c(ex), wy))  # ex wy > ey wx
        flip = b.add(b.mul(b.mul(c1, c2), c3),
                     b.mul(b.mul(b.sub(one, c1), b.sub(one, c2)), b.sub(one, c3)))
        f = b.sub(one, b.mul(b.c(2.0), flip))              # -1 where it flips, else 1
        sign = f if sign is None else b.mul(sign, f)
    return b.mul(b.neg(sign), b.sqrt(d2))


def lower_repeat(s, b, xyz):
    """:class:`~.modelling.Repeat`'s copies: about the nearest lattice index
    ``floor(p / spacing + 0.5)``, each offset clamped to ``-count .. count``, folded by max."""
    r = [b.floor(b.add(b.div(xyz[k], b.c(s.spacing[k])), b.c(0.5))) if s.spacing[k] > 0 else None
         for k in range(3)]
    out = None
    for o in s.offsets:
        local = []
        for k in range(3):
            if r[k] is None:
                local.append(xyz[k])
                continue
            c = float(s.count[k])
            idx = b.min(b.max(b.add(r[k], b.c(o[k])), b.c(-c)), b.c(c))
            local.append(b.sub(xyz[k], b.mul(idx, b.c(s.spacing[k]))))
        v = b.lower(s.child, tuple(local))
        out = v if out is None else b.max(out, v)
    return out


def lower_transformed(s, b, xyz):
    d = [b.sub(xyz[k], b.c(s.t[k])) for k in range(3)]
    local = tuple(_dot(b, d, s.a_inv[j]) for j in range(3))
    v = b.lower(s.child, local)
    return v if s.s == 1.0 else b.mul(b.c(s.s), v)


def lower_rotational(s, b, xyz):
    """Twist or bend: the child at ``(c x - s y, s x + c y, z)``, ``c, s = cos, sin(k u)``."""
    t = b.mul(b.c(s.k), xyz[s.along])
    c, sn = b.cos(t), b.sin(t)
    x, y = xyz[0], xyz[1]
    return b.lower(s.child, (b.sub(b.mul(c, x), b.mul(sn, y)), b.add(b.mul(sn, x), b.mul(c, y)), xyz[2]))


def lower_taper(s, b, xyz):
    """``scale * child(x / scale, y / scale, z)``, ``scale = 1 + (f - 1) clip((z - z0) / (z1 - z0), 0, 1)``."""
    u = b.div(b.sub(xyz[2], b.c(s.z0)), b.c(s.z1 - s.z0))
    u = b.min(b.max(u, b.c(0.0)), b.c(1.0))
    scale = b.add(b.c(1.0), b.mul(b.c(s.factor - 1.0), u))
    v = b.lower(s.child, (b.div(xyz[0], scale), b.div(xyz[1], scale), xyz[2]))
    return b.mul(scale, v)


#: exact type -> lowering, for the built-in node types
BUILTIN = {
    Sphere: lower_sphere, Box: lower_box, Cylinder: lower_cylinder, Cone: lower_cone,
    Torus: lower_torus, Ellipsoid: lower_ellipsoid, HalfSpace: lower_halfspace, Drill: lower_drill,
    Union: lower_nary, Intersection: lower_nary, Complement: lower_complement, Offset: lower_offset,
    Blend: lower_blend, Join: lower_join, Shell: lower_shell, Extrude: lower_extrude,
    Revolve: lower_revolve, Circle: lower_circle, Rectangle: lower_rectangle, Polygon: lower_polygon,
    Repeat: lower_repeat,
    Transformed: lower_transformed, Rotational: lower_rotational, Taper: lower_taper,
}
