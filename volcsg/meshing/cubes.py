"""Our marching cubes: a numba kernel over one brick of samples, both cores.

The surface of a cell is built from its faces, not from a table of triangles.  On each
of the cell's six faces the edge crossings are joined into segments (one segment when the
face's corners change sign twice; two when they alternate, joined by the asymptotic
decider: the positive corners are connected when the product of the positive diagonal
exceeds that of the negative one, ``f0 f2 > f1 f3``, exact in float64 for float32
samples; the first kind are tabulated for the 256 sign cases, ``SEGMENTS``).  The
decision depends only on the face's four samples, so the two cells that
share a face draw the same segments on it: the surface is closed and 2-manifold by
construction, with no welding inside a brick (each lattice edge owns one vertex).
Segments are directed with the positive side on their left seen from outside the cell,
so the loops they chain into are consistently oriented, and neighbouring cells
traverse a shared segment in opposite directions (the loops of every sign case, for
each outcome of the decider on its alternating faces, are tabulated: ``LOOP_ROW``).  A
loop of ``n`` vertices becomes
``n - 2`` triangles, each step clipping the flattest ear (the one whose normal is
closest to the normal of the polygon it leaves), never drawing an edge between two
vertices of one cell face (the neighbouring cell could draw the same one, and the edge
would have four faces); a loop with no such ear left is fanned around its centre, a
vertex inside the cell.  (The flattest ear was chosen over the shortest new edge and
over the new edge whose midpoint is nearest the trilinear surface: on the fill tests'
cut meshes those two left jagged rims that folded a patch, and on a sphere at 20
voxels across all three are within 5 % of scikit-image's roughness.)

Vertices lie on lattice edges at ``t = f0 / (f0 - f1)`` from the lower sample, the
interpolation of scikit-image's marching cubes (the same vertices, bit for bit, in
``tests/test_cubes.py``); vertices on a brick's faces are computed from the same two samples in the
same order from both sides, hence bit-identical, and :func:`volcsg.meshing.bricks.join`
welds them by position.

Work is split by x-slabs of cells under ``numba.prange``: a first pass counts each
slab's crossings, a prefix sum places them, a second pass writes them; each slab's
triangles are written in one pass from a start its bound leaves room for (a cell makes
at most as many triangles as it has vertices) and packed after, so the output order
does not depend on the number of threads.  Every pass visits a row
of cells only between the first and the last sign change of its rows of samples
(:func:`_nudge_rows`), which in a narrow band is a few cells of the 128.
"""
from __future__ import annotations

import threading

import numba
import numpy as np


def _tables():
    """Corners, edges and the six faces of the unit cell, as small int arrays.

    Corner ``c = dx + 2 dy + 4 dz``.  Edges 0-3 run along x from corners with
    ``(dy, dz) = (0,0), (1,0), (0,1), (1,1)``; 4-7 along y, ``(dx, dz)`` likewise;
    8-11 along z, ``(dx, dy)``.  Each face lists its four corners counter-clockwise
    seen from outside the cell and the edge from each corner to the next.
    """
    corner = np.array([[c & 1, (c >> 1) & 1, (c >> 2) & 1] for c in range(8)])
    edge_corners = np.zeros((12, 2), np.int64)
    for axis in range(3):
        others = [a for a in range(3) if a != axis]
        for m in range(4):
            p = np.zeros(3, np.int64)
            p[others[0]], p[others[1]] = m & 1, (m >> 1) & 1
            q = p.copy()
            q[axis] = 1
            edge_corners[4 * axis + m] = [p @ [1, 2, 4], q @ [1, 2, 4]]
    lookup = {}
    for e, (p, q) in enumerate(edge_corners):
        lookup[(p, q)] = lookup[(q, p)] = e
    face_corners = np.zeros((6, 4), np.int64)
    face_edges = np.zeros((6, 4), np.int64)
    for f in range(6):
        axis, side = f // 2, f % 2
        n = np.zeros(3)
        n[axis] = 1.0 if side else -1.0
        cs = [c for c in range(8) if corner[c][axis] == side]
        u = np.zeros(3)
        u[(axis + 1) % 3] = 1.0
        v = np.cross(n, u)                       # (u, v, n) right-handed: CCW seen from outside
        centre = corner[cs].mean(axis=0)
        ang = [np.arctan2((corner[c] - centre) @ v, (corner[c] - centre) @ u) for c in cs]
        cs = [cs[i] for i in np.argsort(ang)]
        face_corners[f] = cs
        face_edges[f] = [lookup[(cs[k], cs[(k + 1) % 4])] for k in range(4)]
    share = np.zeros((12, 12), np.bool_)           # two edges bound a common face
    for f in range(6):
        for p in face_edges[f]:
            for q in face_edges[f]:
                share[p, q] = True
    return corner, edge_corners, face_corners, face_edges, share


CORNER, EDGE_CORNERS, FACE_CORNERS, FACE_EDGES, SHARE = _tables()


def _case_tables():
    """Per corner-sign case (bit ``c`` set: corner ``c`` positive): the segments of its
    faces whose corners change sign twice (``SEGMENTS[case, e]``: the edge the segment
    from crossing ``e`` runs to, or -1) and which faces alternate (``AMBIGUOUS[case]``,
    bit ``f``), left to the decider at run time.  A segment runs from the edge where,
    counter-clockwise from outside, a positive corner is left to the edge where one is
    entered: the positive side is on its left."""
    segments = np.full((256, 12), -1, np.int64)
    ambiguous = np.zeros(256, np.int64)
    for case in range(256):
        for f in range(6):
            ps = [bool(case >> int(c) & 1) for c in FACE_CORNERS[f]]
            changes = sum(ps[m] != ps[(m + 1) % 4] for m in range(4))
            if changes == 4:
                ambiguous[case] |= 1 << f
            elif changes == 2:
                start = [FACE_EDGES[f, m] for m in range(4) if ps[m] and not ps[(m + 1) % 4]][0]
                end = [FACE_EDGES[f, m] for m in range(4) if not ps[m] and ps[(m + 1) % 4]][0]
                segments[case, start] = end
    return segments, ambiguous


SEGMENTS, AMBIGUOUS = _case_tables()


def _loop_tables():
    """The loops each cell draws, for every sign case and every outcome of the decider on
    its alternating faces: ``LOOP_ROW[case] + sub`` is the row of the case whose r-th
    alternating face (in face order) has its positive corners joined where bit r of
    ``sub`` is set; the row holds ``LOOP_N`` loops of ``LOOP_LEN`` edges each, one after
    the other in ``LOOP_EDGES``.  Each loop starts at its lowest edge and follows the
    segments: the loops the kernel chained at run time before, in the same order."""
    rows = []
    first = np.zeros(256, np.int16)
    for case in range(256):
        faces = [f for f in range(6) if AMBIGUOUS[case] >> f & 1]
        first[case] = len(rows)
        for sub in range(1 << len(faces)):
            nxt = SEGMENTS[case].copy()
            for r, f in enumerate(faces):
                joined = bool(sub >> r & 1)
                for m in range(4):
                    before, after = FACE_EDGES[f, (m + 3) % 4], FACE_EDGES[f, m]
                    positive = bool(case >> int(FACE_CORNERS[f, m]) & 1)
                    if positive and not joined:
                        nxt[after] = before
                    elif not positive and joined:
                        nxt[before] = after
            loops = []
            for e0 in range(12):
                if nxt[e0] < 0:
                    continue
                loop, e = [], e0
                while e >= 0:
                    loop.append(e)
                    e2 = nxt[e]
                    nxt[e] = -1
                    e = e2
                    if e == e0:
                        break
                loops.append(loop)
            rows.append(loops)
    most = max(len(r) for r in rows)
    n = np.zeros(len(rows), np.int8)               # small: they are frozen into the kernel
    lens = np.zeros((len(rows), most), np.int8)
    edges = np.zeros((len(rows), 12), np.int8)
    for i, loops in enumerate(rows):
        n[i] = len(loops)
        flat = [e for loop in loops for e in loop]
        lens[i, :len(loops)] = [len(loop) for loop in loops]
        edges[i, :len(flat)] = flat
    return first, n, lens, edges


LOOP_ROW, LOOP_N, LOOP_LEN, LOOP_EDGES = _loop_tables()


@numba.njit(cache=True, inline="always")
def _edge_vertex(a, i, j, k, axis, out, row):
    """Write the crossing of the lattice edge from (i, j, k) along ``axis`` to ``out[row]``."""
    f0 = np.float64(a[i, j, k])
    if axis == 0:
        f1 = np.float64(a[i + 1, j, k])
    elif axis == 1:
        f1 = np.float64(a[i, j + 1, k])
    else:
        f1 = np.float64(a[i, j, k + 1])
    t = f0 / (f0 - f1)
    out[row, 0] = np.float32(i + t) if axis == 0 else np.float32(i)
    out[row, 1] = np.float32(j + t) if axis == 1 else np.float32(j)
    out[row, 2] = np.float32(k + t) if axis == 2 else np.float32(k)


@numba.njit(parallel=True, cache=True)
def _nudge_rows(a, eps, rows, negate):
    """Negate the samples first where ``negate`` (OpenVDB's sign to ours, in the same
    pass); move samples with ``|a| < eps`` to ``+-eps`` (sign kept, 0 to ``+eps``), in place,
    and, in the same pass, for each row ``a[i, j, :]``: ``rows[i, j] = (first, last,
    ends)``, the first ``k`` whose sign differs from the row's first sample (``nz`` if
    none), the last ``k`` whose sign differs from its last sample (-1 if none), and the
    signs of the two ends (bit 0: the first sample positive, bit 1: the last).  Before
    ``first`` and after ``last`` a row holds its end's sign, so the later passes visit
    only the ``k`` between, where a surface can cross.  Returns True when ``a`` then
    holds both signs (a surface can cross it)."""
    nx, ny, nz = a.shape
    pos = np.zeros(nx, np.bool_)
    neg = np.zeros(nx, np.bool_)
    for i in numba.prange(nx):
        p = False
        n = False
        for j in range(ny):
            # the nudge and the count of positive samples: branch-free, vectorised
            npos = 0
            for k in range(nz):
                x = -a[i, j, k] if negate else a[i, j, k]
                x = x if abs(x) >= eps or x != x else (-eps if x < 0 else eps)
                a[i, j, k] = x
                npos += x > 0
            s0 = a[i, j, 0] > 0
            s1 = a[i, j, nz - 1] > 0
            first = nz
            last = -1
            if 0 < npos < nz:       # a row of both signs (few, in a narrow band): its span
                for k in range(1, nz):
                    if (a[i, j, k] > 0) != s0:
                        first = k
                        break
                for k in range(nz - 2, -1, -1):
                    if (a[i, j, k] > 0) != s1:
                        last = k
                        break
            rows[i, j, 0] = first
            rows[i, j, 1] = last
            rows[i, j, 2] = int(s0) | (int(s1) << 1)
            p = p or npos > 0
            n = n or npos < nz
        pos[i] = p
        neg[i] = n
    return pos.any() and neg.any()


@numba.njit(cache=True, inline="always")
def _span(rows, i, j, f, l, s, e):
    """Fold row (i, j) into a running ``(first, last, start signs, end signs)`` (``s``,
    ``e``: bit 0 a positive end seen, bit 1 a negative one)."""
    r0 = rows[i, j, 0]
    r1 = rows[i, j, 1]
    r2 = rows[i, j, 2]
    return (min(f, r0), max(l, r1), s | (1 if r2 & 1 else 2), e | (1 if r2 & 2 else 2))


@numba.njit(cache=True, inline="always")
def _k_range(f, l, s, e, top):
    """The ``k`` range (inclusive) where rows folded by :func:`_span` can differ: from
    ``first - 1`` when their first samples agree, to ``last`` when their last ones do
    (``top`` the largest ``k``)."""
    lo = max(0, f - 1) if s != 3 else 0
    hi = min(top, l) if e != 3 else top
    return lo, hi


@numba.njit(parallel=True, cache=True)
def _vertices(a, rows, start, ids, verts, write):
    """Count each slab's crossing edges (``write`` False), or number them slab by slab
    (j, k, axis order) from ``start`` and place their vertices."""
    nx, ny, nz = a.shape
    count = np.zeros(nx, np.int64)
    for i in numba.prange(nx):
        row = start[i] if write else 0
        c = 0
        for j in range(ny):
            f, l, s, e = _span(rows, i, j, nz, -1, 0, 0)
            if i + 1 < nx:
                f, l, s, e = _span(rows, i + 1, j, f, l, s, e)
            if j + 1 < ny:
                f, l, s, e = _span(rows, i, j + 1, f, l, s, e)
            lo, hi = _k_range(f, l, s, e, nz - 1)
            for k in range(lo, hi + 1):
                here = a[i, j, k] > 0
                for axis in range(3):
                    if axis == 0:
                        crosses = i + 1 < nx and (a[i + 1, j, k] > 0) != here
                    elif axis == 1:
                        crosses = j + 1 < ny and (a[i, j + 1, k] > 0) != here
                    else:
                        crosses = k + 1 < nz and (a[i, j, k + 1] > 0) != here
                    if crosses:
                        if write:
                            ids[axis, i, j, k] = row + c
                            _edge_vertex(a, i, j, k, axis, verts, row + c)
                        c += 1
        count[i] = c
    return count


@numba.njit(cache=True, inline="always")
def _ear_flatness(pc, n, m):
    """Cosine between the normal of the ear at loop vertex ``m`` and the (Newell) normal
    of the polygon that clipping it leaves: 1 when the two are coplanar.  ``pc[:n]``
    holds the loop's vertices, as float64."""
    a = m - 1 if m > 0 else n - 1
    c = m + 1 if m + 1 < n else 0
    ux = pc[m, 0] - pc[a, 0]
    uy = pc[m, 1] - pc[a, 1]
    uz = pc[m, 2] - pc[a, 2]
    vx = pc[c, 0] - pc[a, 0]
    vy = pc[c, 1] - pc[a, 1]
    vz = pc[c, 2] - pc[a, 2]
    e0 = uy * vz - uz * vy
    e1 = uz * vx - ux * vz
    e2 = ux * vy - uy * vx
    r0 = 0.0
    r1 = 0.0
    r2 = 0.0
    for s in range(n):
        if s == m:
            continue
        t = s + 1 if s + 1 < n else 0
        if t == m:
            t = t + 1 if t + 1 < n else 0
        px, py, pz = pc[s, 0], pc[s, 1], pc[s, 2]
        qx, qy, qz = pc[t, 0], pc[t, 1], pc[t, 2]
        r0 += (py - qy) * (pz + qz)
        r1 += (pz - qz) * (px + qx)
        r2 += (px - qx) * (py + qy)
    ne = np.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    nr = np.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
    if ne == 0.0 or nr == 0.0:
        return -1.0
    return (e0 * r0 + e1 * r1 + e2 * r2) / (ne * nr)


@numba.njit(cache=True, inline="always")
def _cell(a, i, j, k, case, ids, verts, val, loop, loop_edge, pc, out, row, extra_row):
    """Triangulate cell (i, j, k), whose corner signs are ``case`` (bit ``c``: corner
    ``c`` positive; neither 0 nor 255).

    Its triangles go to ``out[row:]`` and its extra (centre) vertices to
    ``verts[extra_row:]``.  Returns ``(triangles, extra vertices)``."""
    # the cell's tables are module constants, frozen into the compiled code: as arguments
    # they were seven more arrays per call, and the kernel compiled 3 s slower
    corner, edge_corners, face_corners, face_edges = CORNER, EDGE_CORNERS, FACE_CORNERS, FACE_EDGES
    share, ambiguous = SHARE, AMBIGUOUS
    sub = 0
    amb = ambiguous[case]
    if amb:
        for c in range(8):
            val[c] = a[i + corner[c, 0], j + corner[c, 1], k + corner[c, 2]]
        r = 0
        for f in range(6):
            if not (amb >> f) & 1:
                continue
            # alternating: the asymptotic decider, symmetric in the face's two cells
            f0 = np.float64(val[face_corners[f, 0]])
            f1 = np.float64(val[face_corners[f, 1]])
            f2 = np.float64(val[face_corners[f, 2]])
            f3 = np.float64(val[face_corners[f, 3]])
            if f0 > 0:
                joined = f0 * f2 > f1 * f3          # positive corners connected
            else:
                joined = f1 * f3 > f0 * f2
            if joined:
                sub |= 1 << r
            r += 1
    lr = LOOP_ROW[case] + sub
    count = 0
    extras = 0
    at = 0
    for lp in range(LOOP_N[lr]):
        n = LOOP_LEN[lr, lp]
        for q in range(n):
            e = LOOP_EDGES[lr, at + q]
            c0 = edge_corners[e, 0]
            v = ids[e // 4, i + corner[c0, 0], j + corner[c0, 1], k + corner[c0, 2]]
            loop[q] = v
            loop_edge[q] = e
            pc[q, 0] = np.float64(verts[v, 0])
            pc[q, 1] = np.float64(verts[v, 1])
            pc[q, 2] = np.float64(verts[v, 2])
        at += n
        # ear clipping, flattest ear first (ties: the first); never a new edge
        # between two vertices of one cell face (the neighbour could draw it too)
        while n > 3:
            best = -1
            best_d = np.inf
            for m in range(n):
                mp = (m + n - 1) % n
                mq = (m + 1) % n
                if share[loop_edge[mp], loop_edge[mq]]:
                    continue
                d = -_ear_flatness(pc, n, m)
                if d < best_d:
                    best_d = d
                    best = m
            if best < 0:
                break
            out[row + count, 0] = loop[(best + n - 1) % n]
            out[row + count, 1] = loop[best]
            out[row + count, 2] = loop[(best + 1) % n]
            count += 1
            for m in range(best, n - 1):
                loop[m] = loop[m + 1]
                loop_edge[m] = loop_edge[m + 1]
                pc[m, 0] = pc[m + 1, 0]
                pc[m, 1] = pc[m + 1, 1]
                pc[m, 2] = pc[m + 1, 2]
            n -= 1
        if n == 3:
            out[row + count, 0] = loop[0]
            out[row + count, 1] = loop[1]
            out[row + count, 2] = loop[2]
            count += 1
            continue
        # no ear left: a fan around the polygon's centre, a vertex inside the cell
        centre = extra_row + extras
        for x in range(3):
            s = 0.0
            for m in range(n):
                s += np.float64(verts[loop[m], x])
            verts[centre, x] = np.float32(s / n)
        for m in range(n):
            out[row + count + m, 0] = loop[m]
            out[row + count + m, 1] = loop[(m + 1) % n]
            out[row + count + m, 2] = centre
        count += n
        extras += 1
    return count, extras


@numba.njit(parallel=True, cache=True)
def _triangles(a, ids, verts, start, extra_start, rows, out):
    """Write the triangles of every cell, slab by slab from ``start[i]`` (centre vertices
    from ``extra_start[i]``), and return each slab's counts; a row of cells is visited
    only where its four rows of samples can differ (:func:`_k_range`)."""
    nx, ny, nz = a.shape
    count = np.zeros(nx - 1, np.int64)
    extra = np.zeros(nx - 1, np.int64)
    for i in numba.prange(nx - 1):
        val = np.empty(8, np.float32)
        loop = np.empty(12, np.int64)
        loop_edge = np.empty(12, np.int64)
        pc = np.empty((12, 3), np.float64)
        row = start[i]
        erow = extra_start[i]
        c = 0
        x = 0
        for j in range(ny - 1):
            f, l, s, e = _span(rows, i, j, nz, -1, 0, 0)
            f, l, s, e = _span(rows, i + 1, j, f, l, s, e)
            f, l, s, e = _span(rows, i, j + 1, f, l, s, e)
            f, l, s, e = _span(rows, i + 1, j + 1, f, l, s, e)
            lo, hi = _k_range(f, l, s, e, nz - 2)
            for k in range(lo, hi + 1):
                case = (int(a[i, j, k] > 0) | int(a[i + 1, j, k] > 0) << 1
                        | int(a[i, j + 1, k] > 0) << 2 | int(a[i + 1, j + 1, k] > 0) << 3
                        | int(a[i, j, k + 1] > 0) << 4 | int(a[i + 1, j, k + 1] > 0) << 5
                        | int(a[i, j + 1, k + 1] > 0) << 6 | int(a[i + 1, j + 1, k + 1] > 0) << 7)
                if case == 0 or case == 255:
                    continue
                dc, dx = _cell(a, np.int64(i), j, k, case, ids, verts, val, loop, loop_edge,
                               pc, out, row + c, erow + x)
                c += dc
                x += dx
        count[i] = c
        extra[i] = x
    return count, extra


def triangles(a, eps, negate=False):
    """Marching cubes of one brick of samples, ``> 0`` inside, nudged off zero first.

    Parameters
    ----------
    a : (nx, ny, nz) ndarray of float32
        Samples, C-contiguous, each axis at least 2 long; nudged in place (``|a| < eps``
        to ``+-eps``, :func:`_nudge_rows`).
    eps : float32
        The nudge.
    negate : bool
        ``a`` holds OpenVDB's values (``< 0`` inside): negated in the nudge's pass.

    Returns
    -------
    (vertices, faces) or None
        ``vertices (V, 3) float32`` in voxels from ``a``'s first sample, one per lattice
        edge whose ends differ in sign, numbered slab by slab; ``faces (F, 3) int32``
        wound with their normals towards the positive side (inward for ``> 0``
        inside), as scikit-image winds them.  None when ``a`` holds one sign only.
    """
    with numba.parallel_chunksize(SLAB_CHUNK):
        return _triangles_of(a, eps, negate)


#: slabs handed to a thread at a time: a brick's surface can lie in a few of its 128
#: slabs, which a static split of the slabs into one half per core would give one core
SLAB_CHUNK = 4


def _triangles_of(a, eps, negate):
    ids, rows = _workspace(a.shape)
    if not _nudge_rows(a, eps, rows, bool(negate)):
        return None
    none = np.empty((0, 3), np.float32)
    nv = _vertices(a, rows, np.zeros(len(a), np.int64), ids, none, False)
    vstart = _starts(nv)
    # One pass writes the triangles, each slab from a start that its bound leaves room
    # for (no counting pass): a cell makes at most as many triangles as it has
    # vertices (n - 2 per loop of n cut by ears, n when fanned), and the cells of slab
    # i hold its vertices' edges at most 4 times (the x edges) and plane i+1's at most
    # twice; a fanned loop (>= 3 triangles) adds one centre vertex.
    bound = 4 * nv[:-1] + 2 * nv[1:]
    tstart = _starts(bound)
    xbound = bound // 3
    estart = int(nv.sum()) + _starts(xbound)
    verts = np.empty((int(nv.sum() + xbound.sum()), 3), np.float32)   # pages touched where written
    _vertices(a, rows, vstart, ids, verts, True)
    buf = _faces_workspace(int(bound.sum()))
    nt, ne = _triangles(a, ids, verts, tstart, estart, rows, buf)
    if np.any(nt > bound) or np.any(ne > xbound):     # cannot happen (see above)
        raise RuntimeError("marching cubes: a slab's triangles overran their bound")
    faces = np.empty((int(nt.sum()), 3), np.int32)
    nverts = _compact(buf, tstart, nt, verts, int(nv.sum()), estart, ne, faces)
    return verts[:nverts], faces


def _starts(counts):
    """Where each slab's rows begin, ``counts`` rows each, one after the other."""
    return np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)


@numba.njit(cache=True)
def _compact(buf, tstart, nt, verts, nv, estart, ne, out):
    """The slabs' triangles (``buf[tstart[i]:][:nt[i]]``) into ``out`` one after the
    other, and their centre vertices (``verts[estart[i]:][:ne[i]]``) moved down to follow
    the ``nv`` lattice vertices, the triangles' indices to them renumbered.  Returns the
    vertex count."""
    r = 0
    e = nv
    for i in range(len(nt)):
        for t in range(nt[i]):
            for c in range(3):
                v = buf[tstart[i] + t, c]
                if v >= nv:
                    v = v - estart[i] + e
                out[r, c] = v
            r += 1
        for x in range(ne[i]):          # to a lower or the same row: in order is safe
            for c in range(3):
                verts[e + x, c] = verts[estart[i] + x, c]
        e += ne[i]
    return e


_LOCAL = threading.local()


def _faces_workspace(n):
    """A triangle buffer of at least ``n`` rows, kept per thread between bricks (the
    slabs write at their bounded starts; only the rows written are ever touched)."""
    buf = getattr(_LOCAL, "faces", None)
    if buf is None or len(buf) < n:
        buf = _LOCAL.faces = np.empty((max(n, 2 * len(buf) if buf is not None else n), 3), np.int32)
    return buf


def _workspace(shape):
    """The edge-to-vertex table (read only where written: at crossings) and the row
    spans, for bricks of up to ``shape`` samples, kept per thread between bricks (fresh
    memory costs more than the kernel on a VM that backs its pages on first touch).
    Bricks index them from 0, so one table serves every smaller brick."""
    ids = getattr(_LOCAL, "ids", None)
    if ids is None or any(n > m for n, m in zip(shape, ids.shape[1:])):
        big = tuple(max(n, m) for n, m in zip(shape, ids.shape[1:] if ids is not None else shape))
        _LOCAL.ids = np.empty((3,) + big, np.int32)
        _LOCAL.rows = np.zeros(big[:2] + (3,), np.int32)
    return _LOCAL.ids, _LOCAL.rows
