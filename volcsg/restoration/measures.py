"""What a user sees of a restoration, measured independently of the optimiser's
fitness: the angle across the rim (:func:`rim_angles`), folds of the restored surface
(:func:`mesh_folds`), the error inside the hole against the intact solid
(:func:`hole_errors`)."""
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
    """Angle between the surface normals either side of each rim point.

    The two points ``offset`` voxels out of and into the hole (along the rim's inward
    directions) are projected onto ``shape``'s surface by Newton steps; the angle is
    that between the shape's normals there.

    Parameters
    ----------
    shape : Shape
        The restored (or the undamaged) solid.
    rim : Rim
        One rim of the hole (:func:`volcsg.restoration.rims.find_rims`).
    h : float
        Voxel size, world units.
    offset : float
        Distance from the rim, voxels.

    Returns
    -------
    angles : (P,) ndarray of float
        Degrees, one per rim point.
    """
    po, no = _project(shape, rim.points - offset * h * rim.inward, h)
    pi, ni = _project(shape, rim.points + offset * h * rim.inward, h)
    return np.degrees(np.arccos(np.clip(np.sum(no * ni, axis=1), -1.0, 1.0)))


def mesh_folds(m, region, h, radius=3.0):
    """Faces inside the hole where the restored surface folds over.

    A face folds when its normal turns more than 90 degrees from the mean normal of the
    faces whose centres lie within ``radius`` voxels of its own.

    Parameters
    ----------
    m : Mesh
        The restored mesh.
    region : Shape
        The region that removed material: faces with their centre inside it count.
    h : float
        Voxel size, world units.
    radius : float
        Neighbourhood radius, voxels.

    Returns
    -------
    folds : int
        Number of folded faces inside the region.
    """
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


def hole_errors(m, region, reference):
    """The error of a restored mesh inside the hole, against the undamaged solid.

    Parameters
    ----------
    m : Mesh
        The restored mesh.
    region : Shape
        The region that removed material: the vertices inside it count.
    reference : Shape
        The undamaged solid; ``|reference(v)|`` is the error at vertex ``v`` (a
        distance, for a distance field), world units.

    Returns
    -------
    hole_max, hole_rms : float
        Largest and root-mean-square error over the vertices inside ``region`` (0.0 when
        none lies inside).
    """
    v = m.vertices
    inside = region(v) > 0
    err = np.abs(reference(v[inside])) if inside.any() else np.zeros(1)
    return float(err.max()), float(np.sqrt(np.mean(err ** 2)))
