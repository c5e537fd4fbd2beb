"""What a user sees of a restoration, measured independently of the optimiser's
fitness: the angle across the rim (:func:`rim_angles`), the roughness of the restored
surface (:func:`roughness`) and its folded faces (:func:`folded_faces`,
:func:`mesh_folds`), the error inside the hole against the intact solid
(:func:`hole_errors`, :func:`surface_error`, :func:`top_error`) and each vertex's
distance to it (:func:`signed_distance`).

Three counts of folds, three names, one total in the report (``folds``): the restored
mesh's faces turned against their neighbourhood (here), the space map's folds (the
blend's ``_map_folds``: Jacobian determinant <= 0 or a mapped normal turned), and a
hole patch's kinks over its limit (:func:`volcsg.restoration.holes.patch_folds`, for
``volcsg fill``)."""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ..fields.points import sample_triangles
from ..util import unit
from .projection import project


def _project(shape, p, h, iters=4):
    """Newton steps onto the zero set of ``shape`` from ``p``; returns points and unit gradients."""
    x, _ = project(shape, p, h, iters=iters)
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
        Degrees, one per rim point; NaN where either side has no normal (the field's
        gradient vanishes there, as in a model's fill that is flat in value).
    """
    po, no = _project(shape, rim.points - offset * h * rim.inward, h)
    pi, ni = _project(shape, rim.points + offset * h * rim.inward, h)
    ang = np.degrees(np.arccos(np.clip(np.sum(no * ni, axis=1), -1.0, 1.0)))
    ang[~(np.any(no != 0, axis=1) & np.any(ni != 0, axis=1))] = np.nan
    return ang


def angle_figures(angles):
    """``(max, mean)`` of :func:`rim_angles`' angles over the rim points that have them
    (NaN when none has)."""
    a = angles[np.isfinite(angles)]
    return (float(a.max()), float(a.mean())) if len(a) else (float("nan"), float("nan"))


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
    return folded_faces(roughness(m, region, h, radius))


def folded_faces(angles):
    """How many of :func:`roughness`'s angles exceed 90 degrees: the folded faces."""
    return int(np.count_nonzero(angles > 90.0))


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


def neighbour_sums(c, fn, rows, radius):
    """Sum of the vectors ``fn`` of the points ``c`` within ``radius`` of each ``c[rows]``
    (for face centres and face normals: their area-weighted mean normal, unnormalised),
    in batches of 65 536 rows (bounded memory).

    Parameters
    ----------
    c : (N, 3) ndarray of float64
    fn : (N, 3) ndarray of float64
    rows : (R,) ndarray of int
    radius : float

    Returns
    -------
    (R, 3) ndarray of float64
    """
    tree = cKDTree(c)
    out = np.empty((len(rows), 3))
    for s in range(0, len(rows), 65536):
        part = cKDTree(c[rows[s:s + 65536]])
        pairs = part.sparse_distance_matrix(tree, radius, output_type="ndarray")
        i, j = pairs["i"], pairs["j"]
        for k in range(3):
            out[s:s + 65536, k] = np.bincount(i, weights=fn[j, k], minlength=part.n)
    return out


def roughness(m, region, h, radius=3.0):
    """How rough a mesh is inside ``region``, as a user sees it.

    For every face whose centre lies inside ``region``: the angle between its normal
    and the area-weighted mean normal of the faces within ``radius`` voxels.  A smooth
    surface sampled at ``h`` gives a degree or less; lumps, ridges and folds give tens.
    Measured on the mesh alone, independently of any fitness.

    Parameters
    ----------
    m : Mesh
    region : Shape
        The region whose faces count (the drill).
    h : float
        Voxel size, world units.
    radius : float
        Neighbourhood radius, voxels.

    Returns
    -------
    (F,) ndarray of float64
        Angles in degrees, one per face inside the region (empty when none is).
    """
    tri = m.vertices[m.faces]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])      # length: twice the area
    c = tri.mean(axis=1)
    inside = np.flatnonzero(region(c) > 0)
    if not len(inside):
        return np.zeros(0)
    mean = neighbour_sums(c, fn, inside, radius * h)
    own = fn[inside]
    cos = np.sum(mean * own, axis=1) / np.maximum(np.linalg.norm(mean, axis=1) * np.linalg.norm(own, axis=1),
                                                  1e-300)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def roughness_summary(angles):
    """``{"mean", "p99", "max"}`` of :func:`roughness` angles (degrees; None when empty)."""
    if not len(angles):
        return {"mean": None, "p99": None, "max": None}
    return {"mean": float(angles.mean()), "p99": float(np.percentile(angles, 99)), "max": float(angles.max())}


def surface_error(m, region, reference_mesh, samples=250_000, seed=0):
    """Area-weighted RMS distance from the faces of ``m`` inside ``region`` to the
    surface of ``reference_mesh`` (the intact solid), sampled densely near the region.

    Parameters
    ----------
    m : Mesh
        The restored mesh.
    region : Shape
        The faces whose centre lies inside it count.
    reference_mesh : Mesh
        The intact solid's mesh (at the same voxel size or finer).
    samples : int
        Area-weighted random points on the reference's faces near the region; a face's
        distance is that to the tangent plane of its nearest sample.
    seed : int

    Returns
    -------
    rms, max : float
        World units; ``nan`` when no face lies inside the region.
    """
    tri = m.vertices[m.faces]
    c = tri.mean(axis=1)
    inside = region(c) > 0
    if not inside.any():
        return float("nan"), float("nan")
    area = 0.5 * np.linalg.norm(np.cross(tri[inside, 1] - tri[inside, 0], tri[inside, 2] - tri[inside, 0]), axis=1)
    reach = 0.25 * float(np.ptp(c[inside], axis=0).max())
    d = np.abs(signed_distance(c[inside], reference_mesh, region, reach, samples, seed))
    return float(np.sqrt(np.sum(area * d * d) / area.sum())), float(d.max())


def signed_distance(points, reference_mesh, region, reach, samples=250_000, seed=0):
    """The signed distance of ``points`` near ``region`` to the intact surface:
    positive outside it (material in excess), negative inside (material short).

    As in :func:`surface_error`: the distance to the tangent plane of the nearest of
    ``samples`` area-weighted samples of the reference's faces within ``reach`` of the
    region (the plain distance, signed by that plane, where the nearest sample lies off
    to the side).

    Parameters
    ----------
    points : (N, 3) ndarray of float64
    reference_mesh : Mesh
        The intact solid's mesh.
    region : Shape
        The defect's region: the reference's faces within ``reach`` of it are sampled.
    reach : float
        World units.
    samples : int
    seed : int

    Returns
    -------
    (N,) ndarray of float64
        World units.
    """
    rt = reference_mesh.vertices[reference_mesh.faces]
    rt = rt[region(rt.mean(axis=1)) > -reach]
    if not len(rt) or not len(points):
        return np.zeros(len(points))
    pts, nrm = sample_triangles(rt, samples, seed)
    dist, j = cKDTree(pts).query(points, workers=-1)
    # the distance to the nearest sample's tangent plane: as exact with 250k samples as the
    # distance to the nearest of 4M (molar 0.10686 against 0.10687 mm), ten times sooner;
    # the plain distance where the nearest sample lies off to the side (beyond the patch)
    plane = np.sum((points - pts[j]) * nrm[j], axis=1)
    rt_area = 0.5 * np.linalg.norm(np.cross(rt[:, 1] - rt[:, 0], rt[:, 2] - rt[:, 0]), axis=1).sum()
    side = np.sqrt(np.maximum(dist * dist - plane * plane, 0.0))
    return np.where(side <= 2.0 * np.sqrt(rt_area / samples), plane, np.copysign(dist, plane))


def top_error(m, reference_mesh, region, axis):
    """How far the restored surface's highest point inside ``region`` lies from the
    reference's, along ``axis`` (the hole's outward axis): for a drilled cusp, the
    error of the rebuilt cusp tip's height (positive: too high).

    Parameters
    ----------
    m, reference_mesh : Mesh
    region : Shape
    axis : (3,) array_like of float
        Unit outward direction of the hole.

    Returns
    -------
    float
        World units; ``nan`` when either mesh has no vertex inside the region.
    """
    a = np.asarray(axis, dtype=np.float64)
    tops = []
    for mesh in (m, reference_mesh):
        v = mesh.vertices[region(mesh.vertices) > 0]
        tops.append(float((v @ a).max()) if len(v) else float("nan"))
    return tops[0] - tops[1]
