"""Rims of holes: where the surviving surface borders the region (``find_rims``), the
rim's control points ``q_i`` (``control_points``), the hole's axis (``hole_axis``), and
(a mesh's open boundary loops are :func:`volcsg.meshing.topology.boundary_loops`).

(The point-cloud gap detector that warns an RBF fit of holes its support cannot
bridge, :func:`volcsg.fields.rbf.gaps`, works on unstructured points and stays with
the fit.)
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ..errors import ParameterError
from ..util import unit


def tangent(v, n):
    """The part of ``v (..., 3)`` perpendicular to the unit normals ``n (..., 3)``."""
    return v - np.sum(v * n, axis=-1, keepdims=True) * n


@dataclass
class Rim:
    """One closed rim loop: ordered polyline points, surface normals, into-hole directions."""
    points: np.ndarray
    normals: np.ndarray
    inward: np.ndarray
    perimeter: float
    centre: np.ndarray
    radius: float


def find_rims(points, normals, region, h, margin, min_points=12, removed=None):
    """The closed loops of ``points`` (the surviving surface) that border ``region``.

    ``margin`` is how far outside the region the surviving points were cut; ``removed``
    (optional) are the surface points that were cut, which a rim point must touch (so a
    face that merely passes near the region is no rim).  Raises ParameterError when the
    region does not cut the surface (no rim).
    """
    near = region(points) > -(margin + 1.6 * h)
    if removed is not None and len(removed):
        near &= cKDTree(removed).query(points, distance_upper_bound=1.6 * h)[0] < 1.6 * h
    idx = np.flatnonzero(near)
    if len(idx) < min_points:
        raise ParameterError("the region does not cut the damaged surface: the hole has no rim "
                             "(is the drill outside the object, or entirely inside it?)")
    pts, nrm = points[idx], normals[idx]
    pairs = cKDTree(pts).query_pairs(3.0 * h, output_type="ndarray")
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(pts), len(pts)))
    ncomp, label = connected_components(g, directed=False)
    rims = []
    for c in range(ncomp):
        sel = label == c
        if sel.sum() < min_points:
            continue
        rims.append(_order_loop(pts[sel], nrm[sel], region, h))
    if not rims:
        raise ParameterError("the region does not cut the damaged surface: the hole has no rim")
    rims.sort(key=lambda r: -r.perimeter)
    return rims


def _order_loop(pts, nrm, region, h):
    centre = pts.mean(axis=0)
    axis = nrm.mean(axis=0)
    if np.linalg.norm(axis) < 0.3:           # no dominant normal: the loop's best-fit plane
        axis = np.linalg.svd(pts - centre, full_matrices=False)[2][-1]
    axis = unit(axis)
    e1 = unit(np.cross(axis, [1.0, 0, 0]) if abs(axis[0]) < 0.9 else np.cross(axis, [0, 1.0, 0]))
    e2 = np.cross(axis, e1)
    rel = pts - centre
    ang = np.arctan2(rel @ e2, rel @ e1)
    radius = float(np.median(np.hypot(rel @ e1, rel @ e2)))
    nbins = int(np.clip(2 * np.pi * radius / (1.5 * h), 12, 720))
    b = np.minimum(((ang + np.pi) / (2 * np.pi) * nbins).astype(np.int64), nbins - 1)
    cnt = np.bincount(b, minlength=nbins)
    ok = cnt > 0
    loop = np.stack([np.bincount(b, weights=pts[:, k], minlength=nbins) for k in range(3)], axis=1)[ok]
    ln = np.stack([np.bincount(b, weights=nrm[:, k], minlength=nbins) for k in range(3)], axis=1)[ok]
    loop /= cnt[ok][:, None]
    ln = unit(ln)
    inward = unit(tangent(region.gradient(loop), ln))
    per = float(np.linalg.norm(np.roll(loop, -1, axis=0) - loop, axis=1).sum())
    return Rim(loop, ln, inward, per, centre, radius)


def _resample(rim, m):
    """``m`` points evenly spaced by arc length along the closed loop (with normals, inward)."""
    p = rim.points
    seg = np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.arange(m) * s[-1] / m
    j = np.minimum(np.searchsorted(s, t, side="right") - 1, len(p) - 1)
    u = ((t - s[j]) / np.maximum(seg[j], 1e-300))[:, None]
    k = (j + 1) % len(p)

    def lerp(a, normalise=False):
        v = (1 - u) * a[j] + u * a[k]
        return unit(v) if normalise else v
    return lerp(p), lerp(rim.normals, True), lerp(rim.inward, True)


def control_points(rim, spec, h):
    """The rim's control points: ``spec`` an int ``M`` (evenly spaced) or an ``(M, 3)``
    array of user points snapped to the rim and ordered along it."""
    if isinstance(spec, (int, np.integer)) and not isinstance(spec, bool):
        m = int(spec)
        if m < 3:
            raise ParameterError(f"control_points must be at least 3, got {m}")
        most = int(rim.perimeter / (2.0 * h))
        if m > most:
            raise ParameterError(f"control_points = {m} is more than the rim allows: its perimeter "
                                 f"{rim.perimeter:.4g} holds at most {most} points two voxels apart "
                                 f"(voxel size {h:.4g})")
        return _resample(rim, m)
    q = np.asarray(spec, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != 3 or len(q) < 3 or not np.all(np.isfinite(q)):
        raise ParameterError(f"control_points must be a count or an (M >= 3, 3) array of points, got shape {q.shape}")
    _, first, counts = np.unique(np.round(q, 12), axis=0, return_index=True, return_counts=True)
    if np.any(counts > 1):
        i = int(first[np.argmax(counts > 1)])
        raise ParameterError(f"duplicate control point {q[i].tolist()} (index {i})")
    dense_p, dense_n, dense_i = _resample(rim, max(len(rim.points) * 4, 64))
    d, j = cKDTree(dense_p).query(q)
    far = d > max(6 * h, 0.1 * rim.radius)
    if far.any():
        i = int(np.argmax(far))
        raise ParameterError(f"control point {q[i].tolist()} (index {i}) is {d[i]:.4g} from the rim "
                             "of the hole: control points must lie on it")
    if len(np.unique(j)) < len(j):
        raise ParameterError("two control points fall on the same place of the rim: give distinct ones")
    order = np.argsort(j)
    return dense_p[j[order]], dense_n[j[order]], dense_i[j[order]]


def hole_axis(rims):
    """The rims' mean outward normal (unit), and whether they face one way (False for a
    through hole, whose two rims face apart and give the hole no depth)."""
    axis = np.sum([r.normals.mean(axis=0) for r in rims], axis=0)
    return unit(axis + 1e-12), bool(np.linalg.norm(axis) >= 0.5 * len(rims))


