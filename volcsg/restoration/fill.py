"""Filling holes: a broken mesh (or an elevation map with NaNs) to a watertight solid.

``fill_mesh(mesh)`` repairs what people's meshes actually have (duplicated vertices
and faces, degenerate and non-manifold pieces, inconsistent winding, several
components) with pymeshlab, drops the specks (tiny components), finds the holes
(boundary loops), fits an RBF field (:func:`volcsg.fields.rbf.fit`) to area-weighted
surface samples with their face normals, one per component with holes, and then, by
default (``mode="patch"``), keeps the input's triangles and closes each hole with a
disc patch on the field (:mod:`volcsg.restoration.holes`), or (``mode="remesh"``)
samples and meshes the whole field.  It validates the result and reports per hole its
status before and after, patch and rim figures, the genus before and after, the
distance from the output to the input away from the holes, and times (a
:class:`FillReport`).  ``fill_elevation(heights)`` fills the NaN region of a height map
with a 2-D multi-level CSRBF of the heights and returns the completed map;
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
from ..meshing.topology import adjacency, boundary_loops, components, edge_census, surface_genus
from ..meshing.validation import validate
from ..pipeline import sample_mesh
from ..shapes.csg import union
from ..util import default_voxel_size
from .holes import close_loops, compact, drop_specks, loop_is_flat, trim_ears


class FillError(VolcsgError, ValueError):
    """A mesh or map that cannot be filled; nothing is written."""


# the keys of FillReport.to_dict(), in order: a mesh's fill, a height map's, then the files
_MESH_KEYS = ("ok", "mode", "method", "voxel_size", "max_hole", "repairs", "components", "holes_before",
              "holes_after", "genus", "holes", "distance_away_from_holes", "validation", "fit", "gap_warnings",
              "samples", "seconds")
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
        The RBF field's report; with one field per component (several with holes),
        ``{"method", "count", "fields": their reports}``; None: nothing was fitted (no
        hole to patch, a height map without NaN cells).
    seconds : dict
        Times by step, ``"total"`` among them, seconds.
    mode : str, optional
        Meshes: ``"patch"`` (the input kept, holes patched) or ``"remesh"``.
    method : str, optional
        Meshes: ``"csrbf"`` or ``"global"``.
    max_hole : int, optional
        Meshes: the largest hole filled, boundary edges (None: every hole).
    repairs : dict, optional
        Meshes: vertex and face counts before and after the repair; ``mode="patch"``
        adds ``rim_ears_removed``, the faces removed for sticking into a hole
        (:func:`volcsg.restoration.holes.trim_ears`).
    components : dict, optional
        Meshes: components of the repaired input (``input``, ``kept``), the specks
        dropped (``min_faces``, ``dropped_count``, ``dropped_faces``, ``dropped``: up to 50
        with ``faces``, ``area``, ``centre``); ``mode="remesh"`` adds ``output``, the same
        for the remeshed surface.
    holes_before : dict, optional
        Meshes: ``{"count": boundary loops, "boundary_edges": ...}`` of the repaired input.
    genus : dict, optional
        Meshes: ``before`` (the repaired input, its holes taken as capped) and ``after``,
        each the sum over components of ``(2 - chi - boundary loops) / 2``.
    holes : list of dict, optional
        Meshes, per hole (the largest 1000, by perimeter): ``id``, ``edges``,
        ``vertices``, ``perimeter``, ``diameter`` (world units), ``before`` ("open"),
        ``after`` ("filled" or "open"), ``left_open`` (why, or None), ``patch`` ("rbf": on
        the field, "faired": the field refused, "fan", "remesh"), ``refused`` (why the
        field was refused), ``patch_faces``, ``patch_area`` (square world units),
        ``rim_distance_max`` / ``rim_distance_mean`` (from the input's rim vertices to
        the output, world units: 0 when the rim is kept) and, for patches,
        ``rim_angle_max_deg`` / ``rim_angle_mean_deg`` (the kink between the input's
        and the patch's faces across the rim edges).
    distance_away_from_holes : dict, optional
        Meshes: ``hausdorff``, ``mean``, ``rms`` (world units) and ``vertices`` of the
        distance from the output's vertices away from the holes (over 3 voxels from a
        rim) to the input.
    gap_warnings : list of str, optional
        Meshes: the fit's :class:`volcsg.fields.rbf.GapWarning` messages.
    samples : int, optional
        Meshes: the surface samples fitted (in all; None when nothing was fitted).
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
    mode: str | None = None
    method: str | None = None
    max_hole: int | None = None
    repairs: dict | None = None
    components: dict | None = None
    holes_before: dict | None = None
    genus: dict | None = None
    holes: list | None = None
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
    from ..io.formats import meshlab

    pymeshlab = meshlab()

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


def _orient_outward(v, f):
    """Flip every component whose signed volume (about its own centroid) is negative."""
    labels = components(Mesh(v, f))
    f = f.copy()
    for c in np.unique(labels):
        sel = labels == c
        tri = v[f[sel]]
        tri = tri - tri.reshape(-1, 3).mean(axis=0)
        vol = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum()
        if vol < 0:
            f[sel] = f[sel][:, ::-1]
    return f


def hole_stats(mesh, loops=None, ordered=True):
    """Perimeter and diameter (box diagonal of the rim) of each hole, largest first.

    Parameters
    ----------
    mesh : Mesh
        The mesh with holes.
    loops : list of (K,) int ndarray, optional
        Its boundary loops (vertex indices); found when not given.
    ordered : bool
        Sort by decreasing perimeter (else in the order of ``loops``).

    Returns
    -------
    list of dict
        Per hole: ``vertices`` (int), ``perimeter`` and ``diameter`` (world units).
    """
    loops = boundary_loops(mesh) if loops is None else loops
    out = []
    for loop in loops:
        pts = mesh.vertices[loop]
        per = float(np.linalg.norm(pts - np.roll(pts, -1, axis=0), axis=1).sum())
        out.append({"vertices": int(len(loop)), "perimeter": per,
                    "diameter": float(np.linalg.norm(np.ptp(pts, axis=0)))})
    return sorted(out, key=lambda h: -h["perimeter"]) if ordered else out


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
    from ..io.formats import meshlab

    pymeshlab = meshlab()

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
    _, nearest = cKDTree(samples).query(points, workers=-1)
    d_rim, _ = cKDTree(rim).query(samples[nearest], workers=-1)
    return d_rim < radius


MODES = ("patch", "remesh")
DEFAULT_MIN_FACES = 32       # components with fewer faces are specks (never the largest one)
MIN_HOLE_EDGES = 3           # the smallest --max-hole: a loop has at least 3 edges
MAX_LISTED_HOLES = 1000      # FillReport.holes lists at most this many (the largest)


def fill_mesh(mesh, voxel_size=None, method="csrbf", samples=None, seed=0, progress=False,
              fit_options=None, *, mode="patch", max_hole=None, min_faces=DEFAULT_MIN_FACES):
    """Fill the holes of ``mesh``: repair it, drop its specks, fit an RBF field to its
    surface and close each hole with a patch on the field (or remesh the whole field).

    Parameters
    ----------
    mesh : Mesh
        The mesh with holes (any mess: duplicates, flipped faces, several components).
    voxel_size : float, optional
        World units; default 1/128 of the mesh's largest extent.  The patches' new
        triangles are about the rim's edge length; ``voxel_size`` sets the fit's sample
        density and the tolerances (and the grid of ``mode="remesh"``).
    method : {"csrbf", "global"}
        The field (:func:`volcsg.fields.rbf.fit`).
    samples : int, optional
        Surface points for the fit, shared by area among the components with holes
        (each fitted alone; at least 200 each); default for each about one per
        voxel-size squared of its area, within [2000, 100000] for the largest and
        [500, 100000] for the others (``method="global"``: at most 3000, its refusal
        limit / 3).  ``mode="remesh"`` fits the whole mesh.
    seed : int
        Seed of the surface sampling.
    progress : bool
        A progress bar while sampling the field (``mode="remesh"``).
    fit_options : dict, optional
        More keyword arguments of :func:`volcsg.fields.rbf.fit`.
    mode : {"patch", "remesh"}
        ``"patch"`` (default): the input's own triangles are kept, and each hole is
        closed by a disc of new triangles stitched to its rim edges, on the field's zero
        surface where that is sound (:func:`volcsg.restoration.holes.patch_hole`).
        ``"remesh"``: the whole field is sampled and meshed (the surface is re-made
        everywhere: watertight whatever the input, but smoothed, and it can gain handles
        where parts touch).
    max_hole : int, optional
        ``mode="patch"``: holes whose boundary loop has more edges than this are left
        open (the output is then not watertight).  Default: fill every hole.
    min_faces : int
        Components with fewer faces are dropped as specks (the largest never is):
        from the repaired input, and (``mode="remesh"``) from the output.

    Returns
    -------
    Mesh
        The filled mesh.
    RBFField or GlobalRBFField or Shape or None
        The fitted field; with several components with holes, the union of their
        fields; None when ``mode="patch"`` has no hole to fill.
    FillReport
        ``kind="mesh"``: components dropped, holes before and after, per hole its
        status, patch and rim figures, genus before and after, distance away from the
        holes, fit, validation, times.

    Raises
    ------
    ParameterError
        ``mesh`` is not a Mesh; ``voxel_size`` is not positive; ``mode``, ``max_hole``
        or ``min_faces`` out of range.
    FillError
        The mesh encloses nothing (under two faces, collinear or flat), or nothing is
        left after the repair.
    FitError
        The field cannot be fitted.
    """
    t = [time.perf_counter()]
    _check_fillable(mesh)
    _check_fill_options(mode, max_hole, min_faces)
    fixed, repairs = repair(mesh)
    fixed, comps = drop_specks(fixed, int(min_faces))
    if mode == "patch":
        fixed, repairs["rim_ears_removed"] = trim_ears(fixed)
    h = default_voxel_size(*mesh.bounds) if voxel_size is None else float(voxel_size)
    if not np.isfinite(h) or h <= 0:
        raise ParameterError(f"voxel_size must be positive, got {voxel_size!r}")
    loops = boundary_loops(fixed)
    holes, todo = _hole_table(fixed, loops, max_hole if mode == "patch" else None)
    parts, owner = ([fixed], [0] * len(todo)) if mode == "remesh" else _with_holes(fixed, [loops[i] for i in todo])
    # a part whose holes are all flat is patched flat: no field is fitted to it
    adj = None if mode == "remesh" or not todo else adjacency(fixed)
    need = range(len(parts)) if mode == "remesh" else sorted(
        {owner[j] for j, i in enumerate(todo) if not loop_is_flat(fixed, loops[i], h, adj)})
    t.append(time.perf_counter())
    fitted, gap_warnings, samples = _fit_parts([parts[j] for j in need], h, samples, seed, method, fit_options)
    fields = [None] * len(parts)
    for j, f in zip(need, fitted):
        fields[j] = f
    field = None if not fitted else fitted[0] if len(fitted) == 1 else union(*fitted)
    t.append(time.perf_counter())
    if mode == "patch":
        out, patched = close_loops(fixed, [loops[i] for i in todo], [fields[j] for j in owner], h, adj)
        for i, info in zip(todo, patched):
            holes[i].update(info, after="filled")
    else:
        _, out = sample_mesh(field, h, progress=progress)
        out, comps["output"] = drop_specks(out, int(min_faces))
    t.append(time.perf_counter())
    rep = validate(out)
    away = _measure_holes(out, fixed, loops, holes, h, mode)
    t.append(time.perf_counter())
    report = FillReport(
        kind="mesh", ok=rep.ok, mode=mode, method=method, voxel_size=h, max_hole=max_hole, repairs=repairs,
        components=comps, holes_before={"count": len(loops), "boundary_edges": int(sum(map(len, loops)))},
        holes_after={"count": len(boundary_loops(out)), "boundary_edges": rep.boundary_edges},
        holes=_listed(holes), genus={"before": surface_genus(fixed), "after": surface_genus(out)},
        distance_away_from_holes=away, validation=rep.to_dict(), fit=_fit_report(fitted, method),
        gap_warnings=gap_warnings, samples=samples,
        seconds={"repair": t[1] - t[0], "fit": t[2] - t[1], "patch" if mode == "patch" else "sample_and_mesh": t[3] - t[2],
                 "validate_and_measure": t[4] - t[3], "total": t[4] - t[0]})
    return out, field, report


def _check_fill_options(mode, max_hole, min_faces):
    """``mode``, ``max_hole`` and ``min_faces`` of :func:`fill_mesh`, before any work."""
    if mode not in MODES:
        raise ParameterError(f"mode must be 'patch' or 'remesh', got {mode!r}")
    if max_hole is not None:
        if isinstance(max_hole, bool) or not isinstance(max_hole, (int, np.integer)) or max_hole < MIN_HOLE_EDGES:
            raise ParameterError(f"max_hole must be a whole number of boundary edges, at least {MIN_HOLE_EDGES}, "
                                 f"got {max_hole!r}")
        if mode != "patch":
            raise ParameterError("max_hole applies to mode='patch' only (mode='remesh' closes everything)")
    if isinstance(min_faces, bool) or not isinstance(min_faces, (int, np.integer)) or min_faces < 1:
        raise ParameterError(f"min_faces must be a whole number of faces, at least 1, got {min_faces!r}")


def _hole_table(fixed, loops, max_hole):
    """Per loop its figures and status, and the indices of the loops to close."""
    e, inv, cnt = edge_census(fixed.faces)
    border = e[cnt[inv] == 1]
    n = len(fixed.vertices)
    keys = set((border[:, 0] * n + border[:, 1]).tolist())
    table, todo = [], []
    for i, (loop, st) in enumerate(zip(loops, hole_stats(fixed, loops, ordered=False))):
        closed = len(np.unique(loop)) == len(loop) >= 3 and all(
            k in keys for k in (loop * n + np.roll(loop, -1)).tolist())
        why = None
        if not closed:
            why = "its boundary is not a simple closed loop"
        elif max_hole is not None and len(loop) > max_hole:
            why = f"larger than max_hole ({len(loop)} edges > {max_hole})"
        table.append({"id": i, "edges": int(len(loop)), **st, "before": "open", "after": "open" if why else None,
                      "left_open": why, "patch": None, "refused": None, "patch_faces": 0, "patch_area": 0.0,
                      "rim_angle_max_deg": None, "rim_angle_mean_deg": None})
        if why is None:
            todo.append(i)
    return table, todo


def _with_holes(fixed, loops):
    """The components of ``fixed`` that have one of ``loops`` (each fitted alone, so that
    overlapping parts, such as a limb pushed into a body, do not shape each other's
    patches), and for each loop the index of its component among them."""
    if not loops:
        return [], []
    lab = components(fixed)
    vlab = np.zeros(len(fixed.vertices), dtype=np.int64)
    vlab[fixed.faces.reshape(-1)] = np.repeat(lab, 3)
    of_loop = np.array([vlab[lp[0]] for lp in loops])
    wanted, owner = np.unique(of_loop, return_inverse=True)
    return [compact(fixed.vertices, fixed.faces[lab == c]) for c in wanted], owner.tolist()


def _fit_parts(parts, h, samples, seed, method, fit_options):
    """One field per part; their gap warnings; the samples fitted in all (None: no part).
    ``samples`` (given) is shared among the parts by area, else each part gets about one
    per voxel-size squared, within [2000, 100000] for the largest and [500, 100000] for
    the others (``"global"``: at most 3000)."""
    fields, warned, total = [], [], 0
    area = sum(p.area for p in parts)
    largest = max((p.area for p in parts), default=0.0)
    for part in parts:
        if samples is None:
            least = 2000 if part.area == largest else 500
            n = int(np.clip(part.area / h ** 2, least, 100000 if method == "csrbf" else 3000))
        else:
            n = max(int(round(samples * part.area / area)), min(int(samples), 200))
        field, w = _fit_surface(part, n, seed, method, fit_options)
        fields.append(field)
        warned += w
        total += n
    return fields, warned, (total if parts else None)


def _fit_report(fields, method):
    """``FillReport.fit``: the field's report, or (several) ``method``, ``count`` and ``fields``."""
    if not fields:
        return None
    if len(fields) == 1:
        return fields[0].report
    return {"method": method, "count": len(fields), "fields": [f.report for f in fields]}


def _listed(holes):
    """The hole table for the report: the largest :data:`MAX_LISTED_HOLES`, by perimeter."""
    return sorted(holes, key=lambda x: -x["perimeter"])[:MAX_LISTED_HOLES]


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


def _measure_holes(out, fixed, loops, holes, h, mode):
    """The distance away from the holes (returned) and, in ``holes``, each hole's rim
    distance (and, ``mode="remesh"``, its status after and patch area)."""
    dist = distance_to(out, fixed)
    patch = np.arange(len(out.vertices)) >= len(fixed.vertices) if mode == "patch" else None
    away = distance_away_from_holes(out, fixed, loops, h, dist, patch)
    if loops:
        rim = np.concatenate(loops)
        owner = np.repeat(np.arange(len(loops)), [len(lp) for lp in loops])
        d_rim = distance_to(Mesh(fixed.vertices[rim], np.zeros((0, 3), dtype=np.int64)), out)
        for i, hole in enumerate(holes):
            sel = d_rim[owner == i]
            hole["rim_distance_max"], hole["rim_distance_mean"] = float(sel.max()), float(sel.mean())
        if mode == "remesh":
            _remeshed_holes(out, fixed.vertices[rim], owner, dist, holes, h)
    return away


def distance_away_from_holes(out, surface, loops, h, dist=None, patch=None):
    """How far a fill's output departs from the input away from the holes: the distance
    from the output's vertices that are not within 3 voxels of a rim (:func:`near_holes`)
    to the input's surface.

    Parameters
    ----------
    out : Mesh
        The filled mesh.
    surface : Mesh
        The input (with holes).
    loops : list of (K,) int ndarray
        Its boundary loops.
    h : float
        Voxel size, world units.
    dist : (V,) ndarray, optional
        :func:`distance_to` ``(out, surface)``, when already known.
    patch : (V,) bool ndarray, optional
        The output's vertices known to be new (a patch's), left out as well: the
        nearest input point of a patch vertex may be another part, not its rim.

    Returns
    -------
    dict
        ``hausdorff``, ``mean``, ``rms`` (world units) and ``vertices`` (how many were
        measured; all of them when every vertex is near a hole).
    """
    fill = near_holes(out.vertices, surface, loops, radius=3 * h)
    fill = fill if patch is None else fill | patch
    dist = distance_to(out, surface) if dist is None else dist
    away = dist[~fill] if np.any(~fill) else dist
    return {"hausdorff": float(away.max()), "mean": float(away.mean()),
            "rms": float(np.sqrt(np.mean(away ** 2))), "vertices": int(len(away))}


def _remeshed_holes(out, rim_pts, owner, dist, holes, h):
    """``mode="remesh"``: each hole's status after (open if an output border lies within 3
    voxels of its rim) and patch area (the output faces over half a voxel from the input,
    given to the nearest rim)."""
    tree = cKDTree(rim_pts)
    border = np.unique(np.concatenate(boundary_loops(out) or [np.zeros(0, dtype=np.int64)]))
    open_near = set()
    if len(border):
        d, j = tree.query(out.vertices[border])
        open_near = set(owner[j[d < 3 * h]].tolist())
    new = dist[out.faces].min(axis=1) > 0.5 * h
    tri = out.vertices[out.faces[new]]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    _, j = tree.query(tri.mean(axis=1)) if len(tri) else (None, np.zeros(0, dtype=np.int64))
    per = np.bincount(owner[j], weights=area, minlength=len(holes))
    cnt = np.bincount(owner[j], minlength=len(holes))
    for i, hole in enumerate(holes):
        hole.update(after="open" if i in open_near else "filled", patch="remesh",
                    patch_faces=int(cnt[i]), patch_area=float(per[i]))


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
