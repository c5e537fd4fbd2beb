"""Patches for the holes of a mesh: one boundary loop in, a disc of new triangles out.

``patch_hole(mesh, loop, field, h, adj, rim_faces)`` triangulates the loop as a disc
(the loop projected on its best-fit plane when that projection is a simple polygon,
else mapped by arc length onto a circle; a fan only when neither works), lifts the
disc to 3-D by a bi-Laplacian fairing that keeps the loop and the input's ring of
vertices around it fixed (the patch leaves the rim along the surface), then moves the
new vertices onto the fitted field's zero surface by Newton steps.  That projection is
kept only when it converges, does not fold the patch and stays over the loop's
footprint, and not in a flat region (where the faired patch is exactly flat); otherwise
the faired patch is kept (a thin open tube gets a cap, not the field's ball).  Sliver
triangles folded over a jagged rim are flipped away (``unfold_rim``).  The loop's own vertices are never moved, so the patch shares the
input's rim edges exactly and the input's triangles are kept as they are;
``close_loops`` patches many loops of one mesh.

``drop_specks`` drops tiny components, ``trim_ears`` the faces that stick into a
hole; ``patch_rim_angles`` is the kink between a patch and the input across the rim.  (The
mesh's topology, its components, boundary loops and genus, is
:mod:`volcsg.meshing.topology`'s.)
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.sparse.linalg import spsolve
from scipy.spatial import Delaunay

from ..meshing.mesh import Mesh
from ..meshing.topology import adjacency, components, edge_census
from .projection import project

MAX_SIMPLE_CHECK = 3000      # loops longer than this skip the planar projection (O(n^2) test)
FOOTPRINT_SLACK = 1.25       # a projected patch may reach this times the loop's radius (+2 voxels)
FOLD_LIMIT = 100.0           # degrees: a kink over this (patch-patch or patch-input) is a fold
FOLDED_AREA = 0.02           # a projection folding more of the patch's area than this is refused
FLAT_TOLERANCE = 0.1         # voxels: a rim and ring this close to a plane are filled flat
FLAT_PATCH = "the rim and the surface around it are flat: the patch is kept flat"


@dataclass
class Patch:
    """The triangles that close one hole.

    Attributes
    ----------
    points : (M, 3) ndarray of float64
        The new (interior) vertices, world units.
    faces : (T, 3) ndarray of int64
        Triangles wound outward; index ``i < 0`` means the input vertex ``-i - 1``,
        ``i >= 0`` the new vertex ``points[i]``.
    kind : {"rbf", "faired", "fan"}
        ``"rbf"``: new vertices on the field's zero surface; ``"faired"``: the projection
        was refused (or no field), the bi-Laplacian patch is kept; ``"fan"``: a loop
        whose disc triangulations all folded (or too small for one), closed by a
        faired fan around one new vertex.
    refused : str or None
        Why the field's projection was refused.
    """
    points: np.ndarray
    faces: np.ndarray
    kind: str
    refused: str | None = None


def drop_specks(mesh, min_faces):
    """Remove the components with fewer than ``min_faces`` faces (never the largest).

    Parameters
    ----------
    mesh : Mesh
    min_faces : int

    Returns
    -------
    Mesh
        What is left, unreferenced vertices removed.
    dict
        ``input`` and ``kept`` component counts, ``min_faces``, ``dropped_count``,
        ``dropped_faces`` and ``dropped`` (up to 50 of them: ``faces``, ``area`` in square
        world units, ``centre``).
    """
    lab = components(mesh)
    count = np.bincount(lab)
    small = count < min_faces
    small[np.argmax(count)] = False
    tri = mesh.vertices[mesh.faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    dropped = [{"faces": int(count[c]), "area": float(area[lab == c].sum()),
                "centre": tri[lab == c].reshape(-1, 3).mean(axis=0).tolist()} for c in np.flatnonzero(small)[:50]]
    info = {"input": int(len(count)), "kept": int((~small).sum()), "min_faces": int(min_faces),
            "dropped_count": int(small.sum()), "dropped_faces": int(count[small].sum()), "dropped": dropped}
    return compact(mesh.vertices, mesh.faces[~small[lab]]), info


def trim_ears(mesh, rounds=3):
    """Remove the faces that stick into a hole: those with two or three edges on the
    border (an ear of a jagged rim, whose patch would fold over it), ``rounds`` times.

    Parameters
    ----------
    mesh : Mesh
    rounds : int

    Returns
    -------
    Mesh
        The mesh without its ears (unreferenced vertices removed).
    int
        The faces removed.
    """
    removed = 0
    for _ in range(rounds):
        if len(mesh.faces) == 0:
            break
        e, inv, cnt = edge_census(mesh.faces)
        ear = (cnt[inv] == 1).reshape(3, -1).sum(axis=0) >= 2
        if not ear.any() or ear.all():
            break
        removed += int(ear.sum())
        mesh = compact(mesh.vertices, mesh.faces[~ear])
    return mesh, removed


def compact(vertices, faces):
    """The Mesh of ``faces`` over ``vertices`` without the vertices no face uses.

    Parameters
    ----------
    vertices : (V, 3) ndarray
    faces : (F, 3) ndarray of int

    Returns
    -------
    Mesh
    """
    used, inv = np.unique(faces.reshape(-1), return_inverse=True)
    return Mesh(vertices[used], inv.reshape(-1, 3))


def loop_frame(points):
    """The loop's centre, its unit normal (Newell's, by the right-hand rule along the
    loop) and two unit vectors ``e1``, ``e2`` with ``e1 x e2 = normal``.

    Parameters
    ----------
    points : (K, 3) ndarray
        The loop's vertices in order.

    Returns
    -------
    centre, normal, e1, e2 : (3,) ndarray
    """
    c = points.mean(axis=0)
    area = 0.5 * np.cross(points - c, np.roll(points, -1, axis=0) - c).sum(axis=0)
    if np.linalg.norm(area) < 1e-300:
        area = np.linalg.svd(points - c, full_matrices=False)[2][-1]
    n = area / np.linalg.norm(area)
    e1 = np.cross(n, [1.0, 0, 0]) if abs(n[0]) < 0.9 else np.cross(n, [0, 1.0, 0])
    e1 /= np.linalg.norm(e1)
    return c, n, e1, np.cross(n, e1)


def _simple(uv):
    """Whether the closed polygon ``uv (K, 2)`` is simple (no two non-adjacent edges meet)
    and counter-clockwise."""
    k = len(uv)
    a, b = uv, np.roll(uv, -1, axis=0)
    if 0.5 * np.sum(a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1]) <= 0:
        return False

    def orient(p, q, r):
        return np.sign((q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1])
                       - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0]))
    for i in range(0, k, 256):                           # blocks of edges against all edges
        ai, bi = a[i:i + 256, None], b[i:i + 256, None]
        o1, o2 = orient(ai, bi, a[None]), orient(ai, bi, b[None])
        o3, o4 = orient(a[None], b[None], ai), orient(a[None], b[None], bi)
        hit = (o1 * o2 < 0) & (o3 * o4 < 0)
        idx = np.arange(i, min(i + 256, k))[:, None] - np.arange(k)[None]
        hit &= (np.abs(idx) > 1) & (np.abs(idx) < k - 1)
        if hit.any():
            return False
    return True


def _inside(pts, poly):
    """Which ``pts (P, 2)`` lie inside the polygon ``poly (K, 2)`` (crossing number)."""
    a, b = poly, np.roll(poly, -1, axis=0)
    out = np.zeros(len(pts), dtype=bool)
    for i in range(0, len(pts), 2048):
        p = pts[i:i + 2048, None]
        cross = (a[None, :, 1] > p[..., 1]) != (b[None, :, 1] > p[..., 1])
        t = (p[..., 1] - a[None, :, 1]) / np.where(b[:, 1] == a[:, 1], 1e-300, b[:, 1] - a[:, 1])[None]
        x = a[None, :, 0] + t * (b[None, :, 0] - a[None, :, 0])
        out[i:i + 2048] = (np.count_nonzero(cross & (p[..., 0] < x), axis=1) % 2) == 1
    return out


def _edge_distance(pts, poly):
    """Distance from each of ``pts (P, 2)`` to the closed polygon ``poly (K, 2)``."""
    a, d = poly, np.roll(poly, -1, axis=0) - poly
    dd = np.maximum(np.sum(d * d, axis=1), 1e-300)
    out = np.empty(len(pts))
    for i in range(0, len(pts), 2048):
        p = pts[i:i + 2048, None] - a[None]
        t = np.clip(np.sum(p * d[None], axis=2) / dd[None], 0, 1)
        out[i:i + 2048] = np.linalg.norm(p - t[..., None] * d[None], axis=2).min(axis=1)
    return out


def disc_triangulation(uv):
    """A triangulation of the simple counter-clockwise polygon ``uv`` with interior points.

    Interior points lie on a hexagonal lattice of the polygon's mean edge length,
    at least 0.55 of it from the boundary; the Delaunay triangles whose centres lie
    inside are kept, and the result is accepted only if it is a disc whose boundary
    is exactly the polygon.

    Parameters
    ----------
    uv : (K, 2) ndarray
        The polygon, counter-clockwise.

    Returns
    -------
    interior : (M, 2) ndarray
        The interior points.
    tris : (T, 3) ndarray of int64
        Counter-clockwise triangles over ``[uv, interior]`` (index ``< K``: a polygon
        vertex); None when the triangulation is not such a disc.
    """
    k = len(uv)
    s = float(np.mean(np.linalg.norm(np.roll(uv, -1, axis=0) - uv, axis=1)))
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    rows = np.arange(lo[1], hi[1] + s, s * np.sqrt(3) / 2)
    cols = np.arange(lo[0], hi[0] + s, s)
    gx, gy = np.meshgrid(cols, rows)
    gx = gx + (np.arange(len(rows)) % 2)[:, None] * s / 2
    lattice = np.column_stack([gx.ravel(), gy.ravel()])
    keep = _inside(lattice, uv)
    lattice = lattice[keep]
    inner = lattice[_edge_distance(lattice, uv) > 0.55 * s]
    pts = np.vstack([uv, inner])
    tris = Delaunay(pts).simplices.astype(np.int64)
    tris = tris[_inside(pts[tris].mean(axis=1), uv)]
    p = pts[tris]
    a, b = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    area = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]          # 2-D cross product (twice the signed area)
    tris[area < 0] = tris[area < 0][:, ::-1]
    used = np.unique(tris)
    if len(used) != len(pts):                     # a point no kept triangle uses
        remap = np.full(len(pts), -1)
        remap[used] = np.arange(len(used))
        if np.any(used[:k] != np.arange(k)):
            return inner, None
        inner, tris = pts[used[k:]], remap[tris]
    return inner, (tris if _is_disc(tris, k) else None)


def _is_disc(tris, k):
    """Whether ``tris`` is an oriented disc whose boundary is the loop ``0 -> 1 -> ... -> k-1 -> 0``."""
    if len(tris) == 0:
        return False
    e, inv, cnt = edge_census(tris)
    if np.any(cnt > 2):
        return False
    border = e[cnt[inv] == 1]
    want = np.column_stack([np.arange(k), (np.arange(k) + 1) % k])
    if len(border) != k or not np.array_equal(np.unique(border, axis=0), np.unique(want, axis=0)):
        return False
    fsum = np.bincount(inv, weights=(e[:, 0] < e[:, 1]), minlength=len(cnt))
    if np.any((cnt == 2) & (fsum != 1)):
        return False
    nv = int(tris.max()) + 1
    return nv - len(cnt) + len(tris) == 1


def triangulations(points):
    """Disc triangles for the closed 3-D loop ``points`` (in the patch's order), best first.

    Yields, in turn: the loop projected on its best-fit plane (when that is a simple
    polygon), the loop mapped by arc length onto a circle, a fan around the centre.

    Parameters
    ----------
    points : (K, 3) ndarray
        The loop in the order the patch traverses it.

    Yields
    ------
    tris : (T, 3) ndarray of int64
        Triangles over ``K + M`` vertices (the first ``K`` are the loop's, the others new).
    kind : {"plane", "circle", "fan"}
    """
    k = len(points)
    c, n, e1, e2 = loop_frame(points)
    if k >= 6:
        rel = points - c
        flat = np.column_stack([rel @ e1, rel @ e2])
        seg = np.linalg.norm(np.roll(points, -1, axis=0) - points, axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)[:-1]]) / seg.sum() * 2 * np.pi
        circle = np.column_stack([np.cos(s), np.sin(s)])
        if k <= MAX_SIMPLE_CHECK and _simple(flat):
            tris = disc_triangulation(flat)[1]
            if tris is not None:
                yield tris, "plane"
        tris = disc_triangulation(circle)[1]
        if tris is not None:
            yield tris, "circle"
    yield np.column_stack([np.full(k, k), np.arange(k), (np.arange(k) + 1) % k]).astype(np.int64), "fan"


def kinks(x, tris, k, rim_normals):
    """The kinks of a patch: the angle, degrees, between the normals of the two patch
    triangles on each inner edge, and of the patch triangle and the input face on each
    rim edge.

    Parameters
    ----------
    x : (K + M, 3) ndarray
        The loop's vertices (patch order) then the new ones.
    tris : (T, 3) ndarray of int64
    k : int
        The loop's length.
    rim_normals : (K, 3) ndarray
        Unit normals of the input faces on the patch's boundary edges ``j -> j + 1``.

    Returns
    -------
    angles : (E,) ndarray
        Degrees: the inner edges', then the rim edges'.
    faces : (E, 2) ndarray of int64
        The patch triangles on each edge (a rim edge's twice).
    """
    nrm = _normals(x, tris)
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
    e, inv, cnt = edge_census(tris)
    face = np.tile(np.arange(len(tris)), 3)
    order = np.argsort(inv, kind="stable")
    pairs = np.flatnonzero(cnt[inv[order]] == 2)
    first, second = face[order[pairs[::2]]], face[order[pairs[1::2]]]
    cos = [np.sum(nrm[first] * nrm[second], axis=1)]
    j = np.arange(k)
    on_rim = faces_on_edges(tris, j, (j + 1) % k)
    on_rim = np.maximum(on_rim, 0)
    cos.append(np.sum(nrm[on_rim] * rim_normals, axis=1))
    faces = np.vstack([np.column_stack([first, second]), np.column_stack([on_rim, on_rim])])
    return np.degrees(np.arccos(np.clip(np.concatenate(cos), -1, 1))), faces


def patch_folds(x, tris, k, rim_normals):
    """``(count, worst, area)``: how many kinks of :func:`kinks` exceed
    :data:`FOLD_LIMIT`, the largest (degrees), and the share of the patch's area in the
    triangles on those kinks (a patch folds where a kink is over the limit)."""
    a, faces = kinks(x, tris, k, rim_normals)
    bad = np.unique(faces[a > FOLD_LIMIT])
    area = np.linalg.norm(_normals(x, tris), axis=1)
    return int(np.count_nonzero(a > FOLD_LIMIT)), float(a.max()), float(area[bad].sum() / max(area.sum(), 1e-300))


def fair(loop_pts, ring, tris, start):
    """Positions of a patch's new vertices that minimise the discrete bending (the
    uniform bi-Laplacian) with the loop and the input's ring around it held fixed.

    Parameters
    ----------
    loop_pts : (K, 3) ndarray
        The loop's vertices, patch order.
    ring : tuple (points (R, 3), edges (E, 2))
        The input's vertices next to the loop and the input's edges at the loop, over
        local indices (``< K``: a loop vertex, ``>= K + M``: a ring vertex).
    tris : (T, 3) ndarray of int64
        The patch over ``K + M`` local vertices.
    start : (M, 3) ndarray
        Initial positions of the new vertices (returned when the solve fails).

    Returns
    -------
    (M, 3) ndarray
    """
    k, m = len(loop_pts), len(start)
    if m == 0:
        return start
    ring_pts, ring_edges = ring
    n = k + m + len(ring_pts)
    e = np.vstack([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]], ring_edges])
    e = np.vstack([e, e[:, ::-1]])
    a = sparse.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    a.data[:] = 1.0
    deg = np.asarray(a.sum(axis=1)).ravel()
    lap = (sparse.diags(1.0 / np.maximum(deg, 1)) @ a - sparse.eye(n)).tocsr()[:k + m]
    bi = (lap[k:k + m, :k + m] @ lap).tocsc()
    free = np.arange(k, k + m)
    fixed = np.concatenate([np.arange(k), np.arange(k + m, n)])
    xf = np.vstack([loop_pts, ring_pts])
    rhs = -(bi[:, fixed] @ xf)
    x = spsolve(bi[:, free].tocsc(), rhs)
    x = np.asarray(x).reshape(m, 3)
    return x if np.all(np.isfinite(x)) else start


def _normals(x, tris):
    t = x[tris]
    return np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])


def _refusal(field_pts, loop_pts, h, res):
    """Why the projected patch ``field_pts`` is refused (not converged, or beyond the
    hole's footprint: a ball, not a cap), or None."""
    if not np.isfinite(res) or res > 0.05 * h:
        return f"the field's zero surface was not reached (residual {res:.3g})"
    c, n, e1, e2 = loop_frame(loop_pts)
    rl = np.hypot((loop_pts - c) @ e1, (loop_pts - c) @ e2).max()
    rp = np.hypot((field_pts - c) @ e1, (field_pts - c) @ e2).max()
    if rp > FOOTPRINT_SLACK * rl + 2 * h:
        return f"the field bulges beyond the hole ({rp:.3g} from its axis, the rim {rl:.3g})"
    if np.max(np.abs((field_pts - c) @ n)) > 2 * rl + 2 * h:
        return "the field reaches too far from the hole"
    return None


def _relax(x, tris, k, field, h, rounds=2):
    """Even out the new vertices (``x[k:]``): half a step to their neighbours' mean, then
    back onto the field."""
    m = len(x) - k
    e = np.vstack([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    e = np.vstack([e, e[:, ::-1]])
    a = sparse.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(len(x), len(x))).tocsr()
    a.data[:] = 1.0
    avg = sparse.diags(1.0 / np.asarray(a.sum(axis=1)).ravel()) @ a
    for _ in range(rounds):
        mean = avg[k:] @ x
        x = np.vstack([x[:k], 0.5 * x[k:] + 0.5 * mean])
        x[k:], res = project(field, x[k:], h, iters=4, max_step=2 * h, gradient="forward", tol=1e-4 * h)
    return x[k:], res if m else 0.0


def ring_of(loop, adj, mesh):
    """The input's vertices next to ``loop`` and the input edges at the loop, in the local
    numbering of :func:`fair` (``k + m`` is added later: ring indices start at 0 here).

    Parameters
    ----------
    loop : (K,) ndarray of int
        The loop's vertex indices, patch order.
    adj : scipy.sparse.csr_matrix
        The input's adjacency (:func:`adjacency`).
    mesh : Mesh

    Returns
    -------
    points : (R, 3) ndarray
    edges : (E, 2) ndarray of int64
        ``(loop index, other)``: ``other < K`` a loop index, else ``K + ring index``
        (shift ring indices by ``M`` before use).
    """
    k = len(loop)
    local = {int(v): i for i, v in enumerate(loop)}
    ring, edges = {}, []
    for i, v in enumerate(loop):
        for w in adj.indices[adj.indptr[v]:adj.indptr[v + 1]]:
            w = int(w)
            j = local.get(w)
            if j is None:
                j = k + ring.setdefault(w, len(ring))
            edges.append((i, j))
    pts = mesh.vertices[np.fromiter(ring.keys(), dtype=np.int64, count=len(ring))] if ring else np.zeros((0, 3))
    return pts, np.array(edges, dtype=np.int64).reshape(-1, 2)


def patch_hole(mesh, loop, field, h, adj, rim_faces):
    """The patch that closes the boundary loop ``loop`` of ``mesh``.

    Each triangulation of :func:`triangulations` in turn is faired and its new vertices
    are projected onto ``field``'s zero surface (the projection refused when it does
    not converge, leaves the hole's footprint or folds the patch), until the result
    does not fold (no kink over :data:`FOLD_LIMIT` degrees, :func:`folds`); else the
    least folded result is kept.

    Parameters
    ----------
    mesh : Mesh
    loop : (K,) ndarray of int
        A boundary loop as :func:`volcsg.meshing.topology.boundary_loops` gives it
        (along the input's border edges; the patch runs the other way).
    field : Shape or None
        The fitted field whose zero surface the patch should follow (None: faired only).
    h : float
        Voxel size, world units.
    adj : scipy.sparse.csr_matrix
        The input's adjacency (:func:`adjacency`).
    rim_faces : (K, 3) ndarray of int
        The input's face on each edge ``loop[i] -> loop[i + 1]``.

    Returns
    -------
    Patch
    """
    order = loop[::-1]
    pts = mesh.vertices[order]
    k = len(order)
    t = mesh.vertices[rim_faces[::-1]]             # patch edge j -> j + 1 is loop edge k - 2 - j
    rim_n = np.roll(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), -1, axis=0)
    rim_n /= np.maximum(np.linalg.norm(rim_n, axis=1, keepdims=True), 1e-300)
    ring_pts, ring_edges = ring_of(order, adj, mesh)
    best = None
    unfielded = FLAT_PATCH if field is None and _flat(pts, ring_pts, h) else "no field"
    options = list(triangulations(pts))
    for tris, kind in options[:-1] or options:        # the fan only when no disc triangulation exists
        m = int(tris.max()) + 1 - k
        start = np.repeat(pts.mean(axis=0)[None], m, axis=0) if kind == "fan" else _harmonic(pts, tris, m)
        faired = fair(pts, (ring_pts, np.where(ring_edges >= k, ring_edges + m, ring_edges)), tris, start)
        new, refused = faired, unfielded
        if field is not None:
            new, refused = _on_field(field, faired, pts, ring_pts, tris, h, rim_n)
        fold = patch_folds(np.vstack([pts, new]), tris, k, rim_n)
        if best is None or fold < best[0]:
            best = (fold, tris, kind, new, refused)
        if fold[0] == 0:
            break
    fold, tris, kind, new, refused = best
    if fold[0]:
        tris = unfold_rim(np.vstack([pts, new]), tris, k, rim_n)
    faces = np.where(tris < k, -order[np.minimum(tris, k - 1)] - 1, tris - k)
    return Patch(new, faces.astype(np.int64), "rbf" if refused is None else ("fan" if kind == "fan" else "faired"),
                 refused)


def _on_field(field, faired, pts, ring_pts, tris, h, rim_n):
    """The faired new vertices projected onto ``field`` (and evened out where that folds
    nothing more), and None; or the faired ones and why the projection was refused (the
    hole lies in a flat region, where the faired patch is exactly flat; the projection
    did not converge, left the hole's footprint, or folds the patch)."""
    k = len(pts)
    if len(faired) == 0:            # a hole closed by its rim's own vertices (a triangle)
        return faired, None
    if _flat(pts, ring_pts, h):
        return faired, FLAT_PATCH
    moved, res = project(field, faired, h, iters=20, max_step=2 * h, gradient="forward", tol=1e-4 * h)
    why = _refusal(moved, pts, h, res)
    if why is not None:
        return faired, why
    count = patch_folds(np.vstack([pts, moved]), tris, k, rim_n)[0]
    relaxed, res = _relax(np.vstack([pts, moved]), tris, k, field, h)
    if _refusal(relaxed, pts, h, res) is None and patch_folds(np.vstack([pts, relaxed]), tris, k, rim_n)[0] <= count:
        moved = relaxed
    why = _folded(moved, pts, tris, rim_n)
    return (faired, why) if why is not None else (moved, None)


def loop_is_flat(mesh, loop, h, adj):
    """Whether the boundary loop ``loop`` of ``mesh`` and the input's ring of vertices
    around it lie in one plane within :data:`FLAT_TOLERANCE` voxels: such a hole is
    patched flat, and needs no field (``adj``: :func:`adjacency` of ``mesh``)."""
    return _flat(mesh.vertices[loop], ring_of(loop[::-1], adj, mesh)[0], h)


def _flat(pts, ring_pts, h):
    """Whether the loop ``pts`` and the input's ring around it lie in one plane, within
    :data:`FLAT_TOLERANCE` voxels."""
    both = np.vstack([pts, ring_pts])
    c = both.mean(axis=0)
    normal = np.linalg.svd(both - c, full_matrices=False)[2][-1]
    return bool(np.abs((both - c) @ normal).max() < FLAT_TOLERANCE * h)


def _folded(x, pts, tris, rim_n):
    """Why the new vertices ``x`` fold the patch (over :data:`FOLDED_AREA` of its area in
    triangles on kinks over :data:`FOLD_LIMIT`: slivers on a jagged rim do not count),
    or None."""
    count, worst, area = patch_folds(np.vstack([pts, x]), tris, len(pts), rim_n)
    if area > FOLDED_AREA:
        return (f"the projection folds the patch ({count} kinks over {FOLD_LIMIT:.0f} degrees, up to {worst:.0f}, "
                f"on {100 * area:.0f} % of its area)")
    return None


def unfold_rim(x, tris, k, rim_normals, passes=3):
    """Flip patch edges next to folded rim edges while that lowers :func:`folds`.

    On a jagged (staircase) rim a new vertex can end up beyond a step of the rim, and
    the patch triangle on that rim edge folds back over the input; flipping one of its
    two inner edges (the quad ``p, s, q, r`` of triangles ``(p, q, r)``, ``(q, p, s)``
    re-cut along ``r - s``) usually undoes it.  Positions are not changed.

    Parameters
    ----------
    x : (K + M, 3) ndarray
        The loop's vertices (patch order) then the new ones.
    tris : (T, 3) ndarray of int64
        The patch.
    k : int
    rim_normals : (K, 3) ndarray
        As for :func:`kinks`.
    passes : int

    Returns
    -------
    (T, 3) ndarray of int64
        The patch, re-cut.
    """
    tris = tris.copy()
    best = patch_folds(x, tris, k, rim_normals)
    for _ in range(passes):
        ang, _ = kinks(x, tris, k, rim_normals)
        j = np.arange(k)
        bad = faces_on_edges(tris, j, (j + 1) % k)[ang[-k:] > FOLD_LIMIT]
        changed = False
        for f in bad:
            for i in range(3):                       # the rim edge has no patch triangle beyond
                p, q, r = tris[f, i], tris[f, (i + 1) % 3], tris[f, (i + 2) % 3]
                g = faces_on_edges(tris, [q], [p])[0]
                if g < 0:
                    continue
                s = [v for v in tris[g] if v not in (p, q)][0]
                if r == s or _has_edge(tris, r, s):
                    continue
                trial = tris.copy()
                trial[f], trial[g] = (r, p, s), (s, q, r)
                score = patch_folds(x, trial, k, rim_normals)
                if score < best:
                    tris, best, changed = trial, score, True
                    break
        if not changed:
            break
    return tris


def _has_edge(tris, a, b):
    """Whether some triangle of ``tris`` has the edge ``a - b`` (either way)."""
    has = (tris == a).any(axis=1) & (tris == b).any(axis=1)
    return bool(has.any())


def _harmonic(pts, tris, m):
    """The new vertices at the uniform harmonic (membrane) positions spanning the loop."""
    k = len(pts)
    n = k + m
    e = np.vstack([tris[:, [0, 1]], tris[:, [1, 2]], tris[:, [2, 0]]])
    e = np.vstack([e, e[:, ::-1]])
    a = sparse.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    a.data[:] = 1.0
    lap = (sparse.diags(np.asarray(a.sum(axis=1)).ravel()) - a).tocsr()[k:]
    x = spsolve(lap[:, k:].tocsc(), -(lap[:, :k] @ pts))
    return np.asarray(x).reshape(m, 3)


def faces_on_edges(faces, p, q):
    """The face of ``faces`` that runs along each directed edge ``p[i] -> q[i]``.

    Parameters
    ----------
    faces : (F, 3) ndarray of int
    p, q : (K,) ndarray of int
        Vertex indices.

    Returns
    -------
    (K,) ndarray of int64
        Face indices; -1 where no face has that directed edge.
    """
    f = np.asarray(faces, dtype=np.int64)
    n = int(max(f.max(), np.max(p), np.max(q))) + 1
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    key = e[:, 0] * n + e[:, 1]
    order = np.argsort(key, kind="stable")
    want = np.asarray(p, dtype=np.int64) * n + np.asarray(q, dtype=np.int64)
    pos = np.minimum(np.searchsorted(key[order], want), len(key) - 1)
    hit = key[order][pos] == want
    return np.where(hit, order[pos] % len(f), -1)


def patch_rim_angles(vertices, inner, outer):
    """The kink across a rim: the angle between the normals of the input face and the
    patch face on each rim edge.

    Parameters
    ----------
    vertices : (V, 3) ndarray
    inner, outer : (K, 3) ndarray of int
        The input's faces and the patch's faces on the rim edges, in pairs.

    Returns
    -------
    (K,) ndarray
        Degrees, one per rim edge.
    """
    def unit_normals(f):
        t = vertices[f]
        nrm = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
        return nrm / np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
    cos = np.sum(unit_normals(inner) * unit_normals(outer), axis=1)
    return np.degrees(np.arccos(np.clip(cos, -1, 1)))


def close_loops(mesh, loops, fields, h, adj=None):
    """``mesh`` with a patch on each of ``loops``; the input's vertices and faces come
    first, unchanged.

    Parameters
    ----------
    mesh : Mesh
        The (repaired) input.
    loops : list of (K,) ndarray of int
        The boundary loops to close.
    fields : list of (Shape or None)
        Per loop, the field its patch follows (see :func:`patch_hole`).
    h : float
        Voxel size, world units.
    adj : scipy.sparse.csr_matrix, optional
        :func:`adjacency` of ``mesh``, where the caller has it.

    Returns
    -------
    Mesh
        The input's vertices then the patches' new ones; the input's faces then the
        patches'.
    list of dict
        Per loop: ``patch`` (kind), ``refused``, ``patch_faces``, ``patch_area`` (square
        world units) and ``rim_angle_max_deg`` / ``rim_angle_mean_deg`` (the kink
        between input and patch across the rim, :func:`patch_rim_angles`).
    """
    adj = adjacency(mesh) if adj is None else adj
    nv = len(mesh.vertices)
    verts, faces, spans = [mesh.vertices], [mesh.faces], []
    if not loops:
        return mesh, []
    at = np.cumsum([0] + [len(lp) for lp in loops])
    on_rim = faces_on_edges(mesh.faces, np.concatenate(loops), np.concatenate([np.roll(lp, -1) for lp in loops]))
    for i, (loop, field) in enumerate(zip(loops, fields)):
        pt = patch_hole(mesh, loop, field, h, adj, mesh.faces[on_rim[at[i]:at[i + 1]]])
        f = np.where(pt.faces < 0, -pt.faces - 1, pt.faces + nv)
        nv += len(pt.points)
        verts.append(pt.points)
        faces.append(f)
        spans.append(pt)
    v = np.vstack(verts)
    out = Mesh(v, np.vstack(faces))
    info = []
    for loop, pt, f, a in zip(loops, spans, faces[1:], at):
        t = v[f]
        area = float(0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1).sum())
        b = np.roll(loop, -1)
        inner = mesh.faces[on_rim[a:a + len(loop)]]
        outer = f[faces_on_edges(f, b, loop)]
        ang = patch_rim_angles(v, inner, outer)
        info.append({"patch": pt.kind, "refused": pt.refused, "patch_faces": int(len(f)), "patch_area": area,
                     "rim_angle_max_deg": float(ang.max()), "rim_angle_mean_deg": float(ang.mean())})
    return out, info
