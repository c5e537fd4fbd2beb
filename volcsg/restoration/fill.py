"""Filling holes: a broken mesh (or an elevation map with NaNs) to a watertight solid.

``fill_mesh(mesh)`` repairs what people's meshes actually have (duplicated vertices
and faces, degenerate and non-manifold pieces, inconsistent winding, several
components) with pymeshlab, finds the holes (boundary loops), fits an RBF field
(:func:`volcsg.fields.rbf.fit`) to area-weighted surface samples with their face normals,
samples, meshes and validates it, and reports the holes before and after, their
perimeters, the distance from the output to the input away from the holes, and
times (a :class:`FillReport`).  ``fill_elevation(heights)`` fills the NaN region of a
height map with a 2-D multi-level CSRBF of the heights and returns the completed map;
``fill_height_map(path, ...)`` does so for a file and meshes the elevation solid.
"""
from __future__ import annotations

import time
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..errors import ParameterError, VolcsgError
from ..fields import rbf
from ..fields.points import sample_triangles
from ..meshing.mesh import Mesh
from ..meshing.validation import validate
from ..pipeline import sample_mesh
from ..util import default_voxel_size
from .rims import boundary_loops


class FillError(VolcsgError, ValueError):
    """A mesh or map that cannot be filled; nothing is written."""


# the keys of FillReport.to_dict(), in order: a mesh's fill, a height map's, then the files
_MESH_KEYS = ("ok", "method", "voxel_size", "repairs", "holes_before", "holes_after",
              "distance_away_from_holes", "validation", "fit", "gap_warnings", "samples", "seconds")
_MAP_KEYS = ("ok", "voxel_size", "nan_cells", "filled_cells", "fit", "holes_after", "validation", "seconds")
_FILE_KEYS = ("input", "output", "heights_file")


@dataclass
class FillReport:
    """What a fill did: the holes before and after, the fit, the validation, times.

    Parameters
    ----------
    kind : {"mesh", "height_map"}
        What was filled (:func:`fill_mesh` or :func:`fill_height_map`); it picks the
        keys of :meth:`to_dict`.
    ok : bool
        The output mesh is valid (watertight, manifold, outward).
    voxel_size : float
        The sampling voxel size, world units.
    holes_after : dict
        ``{"count": boundary loops of the output, "boundary_edges": ...}``.
    validation : dict
        The output's :meth:`volcsg.meshing.validation.Report.to_dict`.
    fit : dict or None
        The RBF field's report (None: a height map without NaN cells).
    seconds : dict
        Times by step, ``"total"`` among them, seconds.
    method : str, optional
        Meshes: ``"csrbf"`` or ``"global"``.
    repairs : dict, optional
        Meshes: vertex and face counts before and after the repair.
    holes_before : dict, optional
        Meshes: ``{"count": ..., "holes": the 50 largest (vertices, perimeter, diameter)}``.
    distance_away_from_holes : dict, optional
        Meshes: ``hausdorff``, ``mean``, ``rms`` (world units) and ``vertices`` of the
        distance from the output's vertices away from the holes to the input.
    gap_warnings : list of str, optional
        Meshes: the fit's :class:`volcsg.fields.rbf.GapWarning` messages.
    samples : int, optional
        Meshes: the surface samples fitted.
    nan_cells, filled_cells : int, optional
        Height maps: the NaN cells read, and those filled.
    input, output, heights_file : str, optional
        The files, when the command line wrote them (added to :meth:`to_dict` when set).
    """
    kind: str
    ok: bool
    voxel_size: float
    holes_after: dict
    validation: dict
    fit: dict | None
    seconds: dict
    method: str | None = None
    repairs: dict | None = None
    holes_before: dict | None = None
    distance_away_from_holes: dict | None = None
    gap_warnings: list | None = None
    samples: int | None = None
    nan_cells: int | None = None
    filled_cells: int | None = None
    input: str | None = None
    output: str | None = None
    heights_file: str | None = None

    def to_dict(self):
        """The report as a dict (``report.json``): the keys of its kind, in their order,
        then ``input``, ``output`` and ``heights_file`` where set.

        Returns
        -------
        dict
        """
        out = {k: getattr(self, k) for k in (_MESH_KEYS if self.kind == "mesh" else _MAP_KEYS)}
        out.update({k: getattr(self, k) for k in _FILE_KEYS if getattr(self, k) is not None})
        return out


def repair(mesh):
    """Clean ``mesh`` with pymeshlab.

    Merges duplicated vertices, removes duplicated, degenerate and non-manifold faces
    and unreferenced vertices, makes the winding coherent per component and turns each
    closed-ish component outward (positive signed volume).

    Parameters
    ----------
    mesh : Mesh
        The mesh to clean.

    Returns
    -------
    Mesh
        The cleaned mesh.
    dict
        ``vertices_in``, ``faces_in``, ``vertices_out``, ``faces_out``.

    Raises
    ------
    FillError
        No face is left after the cleaning.
    """
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=mesh.vertices, face_matrix=mesh.faces.astype(np.int32)))
    v0, f0 = len(mesh.vertices), len(mesh.faces)
    ms.meshing_remove_duplicate_vertices()
    ms.meshing_remove_duplicate_faces()
    ms.meshing_remove_null_faces()
    ms.meshing_repair_non_manifold_edges()
    ms.meshing_repair_non_manifold_vertices()
    ms.meshing_remove_unreferenced_vertices()
    cm = ms.current_mesh()
    if cm.face_number() == 0:
        raise FillError("nothing is left of the mesh after removing degenerate and non-manifold faces")
    ms.meshing_re_orient_faces_coherently()
    cm = ms.current_mesh()
    v, f = cm.vertex_matrix(), cm.face_matrix().astype(np.int64)
    f = _orient_outward(v, f)
    out = Mesh(v, f)
    return out, {"vertices_in": v0, "faces_in": f0, "vertices_out": len(v), "faces_out": len(f)}


def _components(n_vertices, faces):
    from scipy import sparse
    from scipy.sparse.csgraph import connected_components

    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]]])
    g = sparse.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n_vertices,) * 2)
    return connected_components(g, directed=False)[1]


def _orient_outward(v, f):
    """Flip every component whose signed volume (about its own centroid) is negative."""
    labels = _components(len(v), f)[f[:, 0]]
    f = f.copy()
    for c in np.unique(labels):
        sel = labels == c
        tri = v[f[sel]]
        tri = tri - tri.reshape(-1, 3).mean(axis=0)
        vol = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum()
        if vol < 0:
            f[sel] = f[sel][:, ::-1]
    return f


def hole_stats(mesh, loops=None):
    """Perimeter and diameter (box diagonal of the rim) of each hole, largest first.

    Parameters
    ----------
    mesh : Mesh
        The mesh with holes.
    loops : list of (K,) int ndarray, optional
        Its boundary loops (vertex indices); found when not given.

    Returns
    -------
    list of dict
        Per hole: ``vertices`` (int), ``perimeter`` and ``diameter`` (world units),
        by decreasing perimeter.
    """
    loops = boundary_loops(mesh) if loops is None else loops
    out = []
    for loop in loops:
        pts = mesh.vertices[loop]
        per = float(np.linalg.norm(pts - np.roll(pts, -1, axis=0), axis=1).sum())
        out.append({"vertices": int(len(loop)), "perimeter": per,
                    "diameter": float(np.linalg.norm(np.ptp(pts, axis=0)))})
    return sorted(out, key=lambda h: -h["perimeter"])


def surface_samples(mesh, n, seed=0):
    """``n`` area-weighted random points on ``mesh`` with their faces' unit normals.

    Parameters
    ----------
    mesh : Mesh
    n : int
    seed : int

    Returns
    -------
    points, normals : (n, 3) ndarray of float64
    """
    return sample_triangles(mesh.vertices[mesh.faces], n, seed)


def distance_to(measure, reference):
    """Unsigned distance from every vertex of ``measure`` to the surface of ``reference``
    (pymeshlab).

    Parameters
    ----------
    measure, reference : Mesh

    Returns
    -------
    (V,) ndarray
        One distance per vertex of ``measure``, world units.
    """
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=measure.vertices, face_matrix=measure.faces.astype(np.int32)))
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=reference.vertices, face_matrix=reference.faces.astype(np.int32)))
    ms.compute_scalar_by_distance_from_another_mesh_per_vertex(measuremesh=0, refmesh=1, signeddist=False)
    return np.abs(ms.mesh(0).vertex_scalar_array())


def near_holes(points, surface, loops, radius):
    """Which ``points`` belong to a fill, not to the input: those whose nearest sample of
    ``surface`` lies within ``radius`` of a hole rim.

    Parameters
    ----------
    points : (P, 3) ndarray
        World units.
    surface : Mesh
        The input surface (with holes).
    loops : list of (K,) int ndarray
        Its boundary loops (vertex indices).
    radius : float
        World units.

    Returns
    -------
    (P,) bool ndarray
        All False when there is no loop.
    """
    if not loops:
        return np.zeros(len(points), dtype=bool)
    rim = surface.vertices[np.concatenate(loops)]
    samples, _ = surface_samples(surface, min(200000, 20 * len(surface.faces)), seed=1)
    samples = np.vstack([samples, surface.vertices])
    _, nearest = cKDTree(samples).query(points)
    d_rim, _ = cKDTree(rim).query(samples[nearest])
    return d_rim < radius


def fill_mesh(mesh, voxel_size=None, method="csrbf", samples=None, seed=0, progress=False,
              fit_options=None):
    """Fill the holes of ``mesh``: repair it, fit an RBF field to its surface, mesh that.

    Parameters
    ----------
    mesh : Mesh
        The mesh with holes (any mess: duplicates, flipped faces, several components).
    voxel_size : float, optional
        World units; default 1/128 of the mesh's largest extent.
    method : {"csrbf", "global"}
        The field (:func:`volcsg.fields.rbf.fit`).
    samples : int, optional
        Surface points for the fit; default about one per voxel-size squared of area,
        within [2000, 100000] (``method="global"``: at most 3000, its refusal limit / 3).
    seed : int
        Seed of the surface sampling.
    progress : bool
        A progress bar while sampling the field.
    fit_options : dict, optional
        More keyword arguments of :func:`volcsg.fields.rbf.fit`.

    Returns
    -------
    Mesh
        The filled solid's mesh.
    RBFField or GlobalRBFField
        The fitted field.
    FillReport
        ``kind="mesh"``: holes before and after, distance away from the holes, fit,
        validation, times.

    Raises
    ------
    ParameterError
        ``mesh`` is not a Mesh, or ``voxel_size`` is not positive.
    FillError
        The mesh encloses nothing (under two faces, collinear or flat), or nothing is
        left after the repair.
    FitError
        The field cannot be fitted.
    """
    t0 = time.perf_counter()
    _check_fillable(mesh)
    fixed, repairs = repair(mesh)
    loops = boundary_loops(fixed)
    holes = hole_stats(fixed, loops)
    h = default_voxel_size(*mesh.bounds) if voxel_size is None else float(voxel_size)
    if not np.isfinite(h) or h <= 0:
        raise ParameterError(f"voxel_size must be positive, got {voxel_size!r}")
    if samples is None:
        samples = int(np.clip(fixed.area / h ** 2, 2000, 100000 if method == "csrbf" else 3000))
    t1 = time.perf_counter()
    field, gap_warnings = _fit_surface(fixed, samples, seed, method, fit_options)
    t2 = time.perf_counter()
    _, out = sample_mesh(field, h, progress=progress)
    t3 = time.perf_counter()
    rep = validate(out)
    away = _distance_away_from_holes(out, fixed, loops, h)
    t4 = time.perf_counter()
    report = FillReport(
        kind="mesh", ok=rep.ok, method=method, voxel_size=h, repairs=repairs,
        holes_before={"count": len(holes), "holes": holes[:50]},
        holes_after={"count": len(boundary_loops(out)), "boundary_edges": rep.boundary_edges},
        distance_away_from_holes=away, validation=rep.to_dict(), fit=field.report,
        gap_warnings=gap_warnings, samples=int(samples),
        seconds={"repair": t1 - t0, "fit": t2 - t1, "sample_and_mesh": t3 - t2,
                 "validate_and_measure": t4 - t3, "total": t4 - t0})
    return out, field, report


def _check_fillable(mesh):
    """Refuse what is not a Mesh, or a mesh that encloses nothing (few faces, a line, a plane)."""
    if not isinstance(mesh, Mesh):
        raise ParameterError(f"fill_mesh() takes a Mesh, got {type(mesh).__name__}")
    if len(mesh.faces) < 2:
        raise FillError(f"a mesh of {len(mesh.faces)} triangle(s) encloses nothing to fill")
    v = mesh.vertices
    centred = v - v.mean(axis=0)
    ext = float(np.ptp(v, axis=0).max())
    rank = np.linalg.matrix_rank(centred, tol=1e-9 * max(ext, 1e-300))
    if rank < 2:
        raise FillError("all vertices are collinear: the mesh has no surface")
    if rank < 3:
        raise FillError("the mesh is flat (all vertices in one plane): it bounds no volume")


def _fit_surface(fixed, samples, seed, method, fit_options):
    """The RBF field through ``samples`` surface points of ``fixed``, and its gap warnings."""
    pts, nrm = surface_samples(fixed, samples, seed)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", rbf.GapWarning)
        field = rbf.fit(pts, normals=nrm, method=method, **(fit_options or {}))
    return field, [str(w.message) for w in caught if issubclass(w.category, rbf.GapWarning)]


def _distance_away_from_holes(out, fixed, loops, h):
    """Distance figures from the vertices of ``out`` outside the fills to ``fixed``."""
    fill = near_holes(out.vertices, fixed, loops, radius=3 * h)
    dist = distance_to(out, fixed)
    away = dist[~fill] if np.any(~fill) else dist
    return {"hausdorff": float(away.max()), "mean": float(away.mean()),
            "rms": float(np.sqrt(np.mean(away ** 2))), "vertices": int(len(away))}


def fill_elevation(heights, spacing, support=None):
    """Fill the NaN cells of a height map with a 2-D multi-level CSRBF fitted to the
    valid cells (their values interpolated).

    Parameters
    ----------
    heights : (ny, nx) array_like
        Heights, world units; NaN (or infinite) where missing.  At least 4 x 4.
    spacing : float or (2,) sequence of float
        Cell spacing along x and y, world units.
    support : float, optional
        The finest support of the fit, world units (default: :func:`volcsg.fields.rbf.fit`'s).

    Returns
    -------
    filled : (ny, nx) ndarray
        The heights with the missing cells filled, clipped at 0.
    info : dict
        ``filled_cells`` and, when there were any, ``fit`` (the field's report) and
        ``seconds``.

    Raises
    ------
    FillError
        Not a 2-D array of at least 4 x 4, or no finite value at all.
    """
    hgt = np.asarray(heights, dtype=np.float64)
    if hgt.ndim != 2 or min(hgt.shape) < 4:
        raise FillError(f"elevation data must be a 2-D array of at least 4x4, got shape {hgt.shape}")
    sx, sy = (spacing, spacing) if np.ndim(spacing) == 0 else tuple(spacing)
    hole = ~np.isfinite(hgt)
    if not hole.any():
        return hgt.copy(), {"filled_cells": 0}
    if hole.all():
        raise FillError("elevation data holds no finite value to fill from")
    yy, xx = np.mgrid[0:hgt.shape[0], 0:hgt.shape[1]]
    pts = np.column_stack([xx[~hole] * sx, yy[~hole] * sy, np.zeros((~hole).sum())])
    t = time.perf_counter()
    fld = rbf.fit(pts, values=hgt[~hole], support=support)
    q = np.column_stack([xx[hole] * sx, yy[hole] * sy, np.zeros(hole.sum())])
    out = hgt.copy()
    out[hole] = fld(q)
    return np.clip(out, 0.0, None), {"filled_cells": int(hole.sum()), "fit": fld.report,
                                     "seconds": time.perf_counter() - t}


def fill_height_map(path, spacing, origin=(0.0, 0.0, 0.0), base=0.0, scale=1.0, voxel_size=None,
                    progress=False):
    """Fill the NaN cells of a height-map file and mesh the completed elevation solid.

    Parameters
    ----------
    path : str or Path
        The height map (a format of :data:`volcsg.shapes.data.HEIGHT_FORMATS`).
    spacing : sequence of float
        One spacing (x and y) or two, world units.
    origin : (3,) sequence of float
        World position of the map's cell (row 0, column 0) at height 0.
    base : float
        Height of the solid's bottom above the origin, world units.
    scale : float
        World units per stored height unit.
    voxel_size : float, optional
        World units; default 1/128 of the solid's largest extent.
    progress : bool
        A progress bar while sampling.

    Returns
    -------
    Mesh
        The elevation solid's mesh.
    FillReport
        ``kind="height_map"``: NaN and filled cells, fit, holes after, validation, time.
    (ny, nx) ndarray
        The filled heights (scaled).

    Raises
    ------
    FillError
        The map is not 2-D, or cannot be filled (see :func:`fill_elevation`).
    VolcsgError
        The file cannot be read, or its heights make no solid.
    """
    from ..shapes.data import check_heights, elevation, read_height_map

    t0 = time.perf_counter()
    raw = read_height_map(path, scale)
    if raw.ndim != 2:
        raise FillError(f"{path}: elevation data must be 2-D, got shape {raw.shape}")
    sp = spacing[0] if len(spacing) == 1 else tuple(spacing)
    filled, info = fill_elevation(raw, sp)
    shape = elevation(check_heights(filled, str(path)), sp, origin, base)
    lo, hi = shape.bounds
    h = default_voxel_size(lo, hi) if voxel_size is None else float(voxel_size)
    _, out = sample_mesh(shape, h, progress=progress)
    rep = validate(out)
    report = FillReport(
        kind="height_map", ok=rep.ok, voxel_size=h, nan_cells=int(np.count_nonzero(~np.isfinite(raw))),
        filled_cells=info["filled_cells"], fit=info.get("fit"),
        holes_after={"count": len(boundary_loops(out)), "boundary_edges": rep.boundary_edges},
        validation=rep.to_dict(), seconds={"total": time.perf_counter() - t0})
    return out, report, filled
