"""What a user sees of a restoration, measured independently of the optimiser's
fitness: the angle across the rim, folds of the restored surface, the error inside
the hole against the intact solid."""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ..fields.points import vertex_normals
from ..util import unit


def _project(shape, p, h, iters=4):
    """Newton steps onto the zero set of ``shape`` from ``p``; returns points and unit gradients."""
    x = p.copy()
    for _ in range(iters):
        f = shape(x)
        g = shape.gradient(x, eps=0.25 * h)
        x = x - (f / np.maximum(np.sum(g * g, axis=1), 1e-300))[:, None] * g
    return x, unit(shape.gradient(x, eps=0.25 * h))


def rim_angles(shape, rim, h, offset=3.0):
    """Angle (degrees) between the surface normals ``offset`` voxels either side of each
    rim point, after projecting both onto ``shape``'s surface."""
    po, no = _project(shape, rim.points - offset * h * rim.inward, h)
    pi, ni = _project(shape, rim.points + offset * h * rim.inward, h)
    return np.degrees(np.arccos(np.clip(np.sum(no * ni, axis=1), -1.0, 1.0)))


def mesh_folds(m, region, h, radius=3.0):
    """Faces inside the hole whose normal turns more than 90 degrees from the mean normal
    of the surface within ``radius`` voxels: where the restored surface folds over."""
    _, fn = vertex_normals(m)
    c = m.vertices[m.faces].mean(axis=1)
    inside = np.flatnonzero(region(c) > 0)
    if not len(inside):
        return 0
    nb = cKDTree(c).query_ball_point(c[inside], radius * h)
    counts = np.array([len(x) for x in nb])
    flat = np.fromiter((j for x in nb for j in x), dtype=np.int64, count=int(counts.sum()))
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    mean = np.add.reduceat(fn[flat], starts, axis=0)
    return int(np.count_nonzero(np.sum(mean * fn[inside], axis=1) < 0))
