"""Point-cloud helpers: normals (one estimator: local PCA), spacing, Poisson-disk thinning.

Every normal estimate in volcsg is :func:`pca_normals` (the smallest principal axis of
a point's neighbours), oriented either by a hint (:func:`pca_normals`) or by
propagation over a spanning tree (:func:`estimate_normals`).  Mesh vertex normals
(:func:`vertex_normals`) come from the faces instead.
"""
from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.spatial import cKDTree

from ..shapes.base import as_points
from ..util import unit
from .kernels import poisson_subsample

__all__ = ["pca_normals", "estimate_normals", "vertex_normals", "spacing", "poisson_subsample", "smooth_points",
           "sample_triangles"]


def _pca(cloud, idx):
    """Smallest principal axis of each row of neighbours ``cloud[idx]`` (``idx (N, k)``)."""
    nb = cloud[idx] - cloud[idx].mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", nb, nb)
    return np.linalg.eigh(cov)[1][:, :, 0]


def pca_normals(p, hint, cloud, k=16):
    """Normals of the points ``p`` from their ``k`` neighbours in ``cloud`` (local PCA),
    turned to agree with ``hint``.

    Parameters
    ----------
    p : (N, 3) ndarray of float64
    hint : (N, 3) ndarray of float64
        Normals the result must agree with in sign (e.g. those a space map carried).
    cloud : (C, 3) ndarray of float64
        The points whose neighbourhoods give the tangent planes.
    k : int
        Neighbours per point (at most ``C`` are used).

    Returns
    -------
    (N, 3) ndarray of float64
        Unit normals, the eigenvector of the smallest eigenvalue of each
        neighbourhood's covariance, flipped where its dot product with ``hint`` is
        negative; ``hint`` itself when ``p`` is empty.
    """
    if len(p) == 0:
        return hint
    _, j = cKDTree(cloud).query(p, k=min(k, len(cloud)), workers=-1)
    n = _pca(cloud, j)
    n[np.sum(n * hint, axis=1) < 0] *= -1.0
    return n


def estimate_normals(points, k=12):
    """Unit normals by local PCA, oriented consistently.

    Normals are the smallest principal axis of each point's ``k`` nearest neighbours,
    oriented by propagation along a minimum spanning tree of the neighbour graph
    (Hoppe et al. 1992, edge weight ``1 - |n_i . n_j|``), then outward: in each
    connected component the highest point's normal is turned to ``+z`` first, and the
    whole component is flipped if its normals point towards the centroid of all
    points on the whole.

    Parameters
    ----------
    points : (N, 3) array_like of float
        At least 2 points, world units.
    k : int
        Neighbours per point (at most ``N - 1``).

    Returns
    -------
    (N, 3) ndarray of float64

    Raises
    ------
    ParameterError
        If ``points`` does not have shape ``(N, 3)``.
    """
    from scipy.sparse.csgraph import breadth_first_order, connected_components, minimum_spanning_tree

    p = as_points(points)
    k = min(k, len(p) - 1)
    tree = cKDTree(p)
    _, idx = tree.query(p, k=k + 1, workers=-1)
    n = _pca(p, idx)
    rows = np.repeat(np.arange(len(p)), k)
    cols = idx[:, 1:].reshape(-1)
    w = 1.0 - np.abs(np.einsum("ij,ij->i", n[rows], n[cols])) + 1e-9
    g = sparse.coo_matrix((w, (rows, cols)), shape=(len(p), len(p))).tocsr()
    g = g.maximum(g.T)
    mst = minimum_spanning_tree(g)
    mst = mst + mst.T
    ncomp, labels = connected_components(mst, directed=False)
    centroid = p.mean(axis=0)
    for comp in range(ncomp):
        members = np.flatnonzero(labels == comp)
        root = members[np.argmax(p[members, 2])]          # the top point's normal faces +z
        if n[root, 2] < 0:
            n[root] = -n[root]
        order, pred = breadth_first_order(mst, root, directed=False)
        for v in order[1:]:                                # propagate along the tree
            if n[v] @ n[pred[v]] < 0:
                n[v] = -n[v]
        if np.sum(np.einsum("ij,ij->i", n[members], p[members] - centroid)) < 0:
            n[members] = -n[members]
    return n


def vertex_normals(m):
    """Area-weighted vertex normals of a mesh and its (unnormalised) face normals.

    Parameters
    ----------
    m : Mesh

    Returns
    -------
    vertex_normals : (V, 3) ndarray of float64
        Unit length, outward for an outward-wound mesh.
    face_normals : (F, 3) ndarray of float64
        Cross products of the edges: length twice the face's area.
    """
    tri = m.vertices[m.faces]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    vn = np.zeros_like(m.vertices)
    for k in range(3):
        np.add.at(vn, m.faces[:, k], fn)
    return unit(vn), fn


def spacing(points):
    """Median distance from a point to its nearest neighbour.

    Parameters
    ----------
    points : (N, 3) array_like of float
        At least 2 points, world units.

    Returns
    -------
    float
        World units.
    """
    d, _ = cKDTree(points).query(points, k=2, workers=-1)
    return float(np.median(d[:, 1]))


def smooth_points(p, hint, radius, k=24, iters=2):
    """Moving-least-squares smoothing of a point set that samples one surface sheet.

    Each point moves onto the plane fitted (local PCA) to its neighbours within
    ``radius`` (at most ``k`` of them), and takes that plane's normal, turned to agree
    with ``hint``; repeated ``iters`` times.  Noise across the sheet (points of
    several stretching steps at slightly different depths) is removed; the sheet's
    shape at scales above ``radius`` is kept.

    Parameters
    ----------
    p : (N, 3) ndarray of float64
        Points, world units.
    hint : (N, 3) ndarray of float64
        Unit normals the results must agree with in sign.
    radius : float
        Neighbourhood radius, world units.
    k : int
        Most neighbours per point.
    iters : int
        Smoothing passes.

    Returns
    -------
    points, normals : (N, 3) ndarray of float64
        ``p`` and ``hint`` themselves when there are fewer than 4 points.
    """
    if len(p) < 4:
        return p, hint
    x, n = p.copy(), hint.copy()
    kk = min(k, len(p))
    for _ in range(iters):
        d, j = cKDTree(x).query(x, k=kk, workers=-1)
        w = (d <= radius).astype(np.float64)                      # (N, k); the point itself always counts
        cnt = w.sum(axis=1, keepdims=True)
        centre = np.einsum("nk,nkc->nc", w, x[j]) / cnt
        rel = (x[j] - centre[:, None]) * w[:, :, None]
        normal = np.linalg.eigh(np.einsum("nki,nkj->nij", rel, rel))[1][:, :, 0]
        normal[np.sum(normal * hint, axis=1) < 0] *= -1.0
        few = cnt[:, 0] < 4                                       # no plane from fewer points
        x = np.where(few[:, None], x, x - np.sum((x - centre) * normal, axis=1, keepdims=True) * normal)
        n = np.where(few[:, None], n, normal)
    return x, n


def sample_triangles(tri, n, seed=0):
    """``n`` area-weighted random points on the triangles ``tri``, with their unit normals.

    Parameters
    ----------
    tri : (F, 3, 3) ndarray of float64
        Triangle corners, world units; zero-area triangles are never drawn.
    n : int
        How many points.
    seed : int
        Seeds the draw: the same triangles and seed give the same points.

    Returns
    -------
    points, normals : (n, 3) ndarray of float64
    """
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = 0.5 * np.linalg.norm(cross, axis=1)
    good = area > 0
    tri, cross, area = tri[good], cross[good], area[good]
    rng = np.random.default_rng(seed)
    face = rng.choice(len(tri), size=n, p=area / area.sum())
    u, w = rng.random(n), rng.random(n)
    flip = u + w > 1
    u[flip], w[flip] = 1 - u[flip], 1 - w[flip]
    t = tri[face]
    pts = t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + w[:, None] * (t[:, 2] - t[:, 0])
    nrm = cross[face] / np.linalg.norm(cross[face], axis=1, keepdims=True)
    return pts, nrm
