"""Restoring the missing part of a damaged solid: ``volcsg.restore(damaged, region, ...)``.

``damaged`` is a Shape (for example ``tooth - drill``) and ``region`` a Shape that
covers the missing part (the drill).  Every method fills the same hole through the
same call and returns a :class:`Restoration` whose ``shape`` is the restored solid (a
Shape like any other) and whose ``report`` holds its figures.

The data every method starts from: the damaged solid's surface (marching-cubes
vertices at ``voxel_size``) within a patch around the hole, without the points in or
next to the region.  The part of the region deeper than the rim (the bottom of a
drill cavity) is filled unconditionally (:func:`cavity_core`); the field decides the
rest.

Methods:

* ``"naive_rbf"``: a global polyharmonic spline (scipy) through a subsample of the
  patch (the paper's Figure 4b);
* ``"csrbf"``: the multi-level CSRBF field (:func:`volcsg.rbf.fit`) through the patch,
  without the blend;
* ``"blend"``: the paper's space-mapping blend (:mod:`volcsg.blend`) with the initial
  destinations (Figure 4c), its synthetic points added to the CSRBF data;
* ``"blend_ga"``: the same with the destinations tuned by the genetic optimiser
  (Figure 4d).

The restored solid is ``damaged | ((field | core) & grown region)`` (a :class:`Grafted` shape
that evaluates the field only where it can matter): the surviving surface is kept
exactly, and the field supplies material only where the region removed it.
"""
from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from . import rbf
from .blend import LAMBDA, _unit, blend, find_rims
from .errors import ParameterError
from .grid import sample
from .kernels.csrbf import poisson_subsample
from .mesh import mesh as make_mesh
from .shapes.base import Shape, positive
from .shapes.csg import _hull, _meet
from .shapes.primitives import box, halfspace
from .tiles import sample_mesh
from .validate import validate

METHODS = ("naive_rbf", "csrbf", "blend", "blend_ga")


@dataclass
class Restoration:
    shape: Shape
    field: Shape
    report: dict = field(default_factory=dict)
    grid: object = None
    mesh: object = None
    blend: object = None


class Grafted(Shape):
    """``damaged | (field & zone)`` with min/max, evaluating ``field`` only at points
    where ``zone > damaged`` (elsewhere the result is ``damaged`` whatever the field)."""

    def __init__(self, damaged, field, zone):
        self.damaged, self.field, self.zone = damaged, field, zone
        self.children = (damaged, field, zone)
        super().__init__(_hull([damaged.bounds, _meet([field.bounds, zone.bounds])]))

    def _eval(self, p):
        d = np.array(self.damaged._eval(p), dtype=np.float64)
        z = self.zone._eval(p)
        need = z > d
        if need.any():
            f = self.field._eval(p[need])
            d[need] = np.maximum(d[need], np.minimum(f, z[need]))
        return d

    def _interval(self, lo, hi):
        dl, dh = self.damaged._interval(lo, hi)
        zl, zh = self.zone._interval(lo, hi)
        dl, dh = np.array(dl, dtype=np.float64), np.array(dh, dtype=np.float64)
        need = zh > dl
        if need.any():
            fl, fh = self.field._interval(lo[need], hi[need])
            dl[need] = np.maximum(dl[need], np.minimum(fl, zl[need]))
            dh[need] = np.maximum(dh[need], np.minimum(fh, zh[need]))
        return dl, dh


def mesh_normals(m):
    tri = m.vertices[m.faces]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    vn = np.zeros_like(m.vertices)
    for k in range(3):
        np.add.at(vn, m.faces[:, k], fn)
    return _unit(vn), fn


def surface_points(shape, voxel_size, exclude=None, margin=0.0):
    """Vertices and outward unit normals of ``shape``'s mesh at ``voxel_size``, without
    the points within ``margin`` of ``exclude`` (a Shape: ``exclude(p) > -margin``)."""
    m = make_mesh(sample(shape, voxel_size))
    vn, _ = mesh_normals(m)
    keep = np.ones(len(m.vertices), dtype=bool)
    if exclude is not None:
        keep = exclude(m.vertices) < -margin
    return m.vertices[keep], vn[keep]


def _project(shape, p, h, iters=4):
    """Newton steps onto the zero set of ``shape`` from ``p``; returns points and unit gradients."""
    x = p.copy()
    for _ in range(iters):
        f = shape(x)
        g = shape.gradient(x, eps=0.25 * h)
        x = x - (f / np.maximum(np.sum(g * g, axis=1), 1e-300))[:, None] * g
    return x, _unit(shape.gradient(x, eps=0.25 * h))


def rim_angles(shape, rim, h, offset=3.0):
    """Angle (degrees) between the surface normals ``offset`` voxels either side of each
    rim point, after projecting both onto ``shape``'s surface."""
    po, no = _project(shape, rim.points - offset * h * rim.inward, h)
    pi, ni = _project(shape, rim.points + offset * h * rim.inward, h)
    return np.degrees(np.arccos(np.clip(np.sum(no * ni, axis=1), -1.0, 1.0)))


def mesh_folds(m, region, h, radius=3.0):
    """Faces inside the hole whose normal turns more than 90 degrees from the mean normal
    of the surface within ``radius`` voxels: where the restored surface folds over."""
    _, fn = mesh_normals(m)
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


def hole_axis(rims):
    """The rims' mean outward normal (unit), and whether they face one way (False for a
    through hole, whose two rims face apart and give the hole no depth)."""
    axis = np.sum([r.normals.mean(axis=0) for r in rims], axis=0)
    return _unit(axis + 1e-12), bool(np.linalg.norm(axis) >= 0.5 * len(rims))


def cavity_core(region, rims, h, margin=2.0):
    """The part of ``region`` deeper (along the rims' mean outward normal) than the lowest
    rim point by ``margin`` voxels: material there is missing whatever the cap's shape,
    so the restored solid includes it unconditionally."""
    axis, one_way = hole_axis(rims)
    if not one_way:
        return None
    low = min(float((r.points @ axis).min()) for r in rims)
    return region & halfspace(axis * (low - margin * h), axis)


def restore(damaged, region, s2=None, method="blend_ga", control_points=20, seed=0, voxel_size=None,
            reference=None, steps=5, population=30, generations=40, lam=LAMBDA, m=2,
            optimizer="differential_evolution", grow=None, patch=None, max_global=3000, log=None,
            cluster=None):
    """Fill the part of ``damaged`` that ``region`` removed.

    Parameters
    ----------
    damaged, region : Shape
    s2 : Shape, optional
        An object the user places in the hole (a model of the lost part): its surface that
        faces out of the hole joins the data of every method, and the blend stretches the
        rim onto it.
    method : {"blend_ga", "blend", "csrbf", "naive_rbf"}
    control_points : int or (M, 3) array
        Rim control points: how many (evenly spaced), or the points themselves.
    seed : int
        Seeds the optimiser and the subsamples: a run is reproducible.
    voxel_size : float, optional
        Surface sampling and meshing resolution; default 1/128 of the extent.
    reference : Shape, optional
        The undamaged solid, if known: the report then gives the error inside the hole.
    steps, population, generations, lam, m, optimizer
        The blend's stretching steps, the optimiser's population and generations, the
        weight of the bending energy in the fitness, the spline's order (m = 2: the paper
        saw folding with m = 3), and the optimiser (see :mod:`volcsg.blend`).
    grow : float, optional
        How far beyond ``region`` the field may add material; default 2 voxels.
    patch : float, optional
        Surface within this distance of the region is fitted; default 1.5 x the rim
        radius (the rest of the object cannot influence the fill).
    max_global : int
        Surface points for ``naive_rbf`` (its constraints are about 3x this).
    cluster : volcsg.cluster.Cluster, optional
        Sample and mesh the damaged and the restored solids tile by tile on it.
    """
    say = log or (lambda msg: None)
    if not isinstance(damaged, Shape) or not isinstance(region, Shape):
        raise ParameterError("restore() takes Shapes for damaged and region")
    if s2 is not None and not isinstance(s2, Shape):
        raise ParameterError(f"s2 must be a Shape, got {type(s2).__name__}")
    if method not in METHODS:
        raise ParameterError(f"method must be one of {METHODS}, got {method!r}")
    if not damaged.bounded:
        raise ParameterError("the damaged shape must be bounded")
    lo, hi = damaged.bounds
    h = float((hi - lo).max()) / 128 if voxel_size is None else positive(voxel_size, "voxel_size")
    g = 2 * h if grow is None else positive(grow, "grow")
    t0 = time.perf_counter()
    _, dm = sample_mesh(damaged, h, cluster=cluster)
    vn, _ = mesh_normals(dm)
    rv = region(dm.vertices)
    surv = rv < -g
    P, N = dm.vertices[surv], vn[surv]
    if len(P) < 10:
        raise ParameterError("the region removes (nearly) all of the damaged surface: nothing to fill from")
    rims = find_rims(P, N, region, h, g, removed=dm.vertices[~surv])
    reach = 1.5 * max(r.radius for r in rims) + 4 * h if patch is None else positive(patch, "patch")
    local = rv[surv] > -reach
    P, N = P[local], N[local]
    # marching-cubes vertices lie ~0.6 voxels apart: thin them to one per voxel
    keep = poisson_subsample(P, h)
    P, N = P[keep], N[keep]
    core = cavity_core(region, rims, h)
    s2_pts = None
    if s2 is not None:
        s2p, s2n = surface_points(s2, h)
        inhole = (region(s2p) > 0) & (damaged(s2p) < 0)
        if inhole.mean() < 0.5:
            raise ParameterError(f"s2 lies outside the hole: only {100 * inhole.mean():.0f}% of its surface "
                                 "is inside the region and outside the damaged solid")
        # the part of s2 that faces out of the hole joins the surface
        axis, _ = hole_axis(rims)
        use = inhole & (s2n @ axis > 0.7)
        if use.sum() < 4:
            raise ParameterError("s2 shows no surface facing out of the hole")
        s2_pts = (s2p[use], s2n[use])
    t_data = time.perf_counter()
    report = {"method": method, "voxel_size": h, "points": int(len(P)), "rims": len(rims),
              "seconds_data": t_data - t0}
    say(f"{method}: {len(P)} surface points around {len(rims)} rim(s)")
    bl = guides = None
    pts, nrm = P, N
    if method in ("blend", "blend_ga"):
        bl = blend(P, N, region, h, control=control_points, steps=steps, s2=s2_pts,
                   optimize=method == "blend_ga", population=population, generations=generations,
                   lam=lam, m=m, seed=seed, optimizer=optimizer, log=say)
        gp, gn = bl.points, bl.normals
        if s2 is not None:                       # what the last step pushed into s2 is not surface
            out_s2 = s2(gp) < -2 * h
            gp, gn = gp[out_s2], gn[out_s2]
        guides = (gp, gn)
        report.update({"synthetic_points": int(len(bl.points)), "steps": bl.steps,
                       "fitness": bl.fitness, "fitness_final": bl.fitness_final,
                       "fitness_initial": bl.fitness_initial, "bending_energy": bl.bending_energy,
                       "folds_map": bl.folds_map, "folds_normal": bl.folds_normal,
                       "control_points": [[q.tolist(), d.tolist()] for q, d in bl.control[0]][:1]})
    else:
        report.update({"fitness": None, "bending_energy": None, "folds_map": 0, "folds_normal": 0})
    if s2_pts is not None:
        pts, nrm = np.vstack([pts, s2_pts[0]]), np.vstack([nrm, s2_pts[1]])
    if method == "naive_rbf":
        rng = np.random.default_rng(seed)
        if len(pts) > max_global:
            pick = rng.choice(len(pts), size=max_global, replace=False)
            pts, nrm = pts[pick], nrm[pick]
    t_blend = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", rbf.GapWarning)
        if method == "naive_rbf":
            fld = rbf.fit(pts, normals=nrm, method="global")
        else:
            fld = rbf.fit(pts, normals=nrm, guides=guides,
                          guide_support=0.3 * max(r.radius for r in rims))
    t_fit = time.perf_counter()
    zone = region.offset(g) if region.distance_outside else region
    # the fill stays within the data's box, and along the hole's axis at most a
    # tenth of the rim radius above the highest data point: an RBF field through an open patch
    # can turn positive again far from its data (a phantom sheet), and proving it
    # negative block by block would cost most of the sampling anyway
    rmax = max(r.radius for r in rims)
    dlo, dhi = pts.min(axis=0) - 0.5 * rmax, pts.max(axis=0) + 0.5 * rmax
    zone = zone & box(dhi - dlo, center=(dlo + dhi) / 2)
    axis, one_way = hole_axis(rims)
    if one_way:
        top = float((pts @ axis).max()) + 0.1 * rmax + 2 * h
        zone = zone & halfspace(axis * top, axis)
    restored = Grafted(damaged, fld if core is None else (fld | core), zone)
    report["gap_warnings"] = [str(w.message) for w in caught]
    grid, out = sample_mesh(restored, h, cluster=cluster)
    t_mesh = time.perf_counter()
    rep = validate(out)
    report["valid"] = rep.ok
    report["genus"] = rep.genus
    report["problems"] = rep.problems
    angles = np.concatenate([rim_angles(restored, r, h) for r in rims])
    report["rim_angle_max_deg"] = float(angles.max())
    report["rim_angle_mean_deg"] = float(angles.mean())
    fm = mesh_folds(out, region, h)
    report["folds_mesh"] = fm
    report["folds"] = int(fm + report["folds_map"] + report["folds_normal"])
    if reference is not None:
        v = out.vertices
        inside = region(v) > 0
        err = np.abs(reference(v[inside])) if inside.any() else np.zeros(1)
        report["hole_max"] = float(err.max())
        report["hole_rms"] = float(np.sqrt(np.mean(err ** 2)))
        ref_angles = np.concatenate([rim_angles(reference, r, h) for r in rims])
        report["rim_angle_max_reference_deg"] = float(ref_angles.max())
    t_end = time.perf_counter()
    report["seconds_blend"] = t_blend - t_data
    report["seconds_fit"] = t_fit - t_blend
    report["seconds_mesh"] = t_mesh - t_fit
    report["seconds_measure"] = t_end - t_mesh
    report["seconds"] = t_end - t0
    say(f"{method}: {'valid' if rep.ok else 'INVALID'}, {report['seconds']:.2f} s")
    return Restoration(restored, fld, report, grid, out, bl)


def section_points(reference, level, h, axis=2):
    """Points and in-plane outward normals of ``reference``'s cross-section at
    ``x[axis] = level`` (marching squares on a slice sampled at ``h``)."""
    from skimage.measure import find_contours

    lo, hi = reference.bounds
    others = [k for k in range(3) if k != axis]
    u = np.arange(lo[others[0]] - h, hi[others[0]] + 2 * h, h)
    v = np.arange(lo[others[1]] - h, hi[others[1]] + 2 * h, h)
    uu, vv = np.meshgrid(u, v, indexing="ij")
    p = np.zeros((uu.size, 3))
    p[:, others[0]], p[:, others[1]], p[:, axis] = uu.ravel(), vv.ravel(), level
    f = reference(p).reshape(uu.shape)
    pts = []
    for c in find_contours(f, 0.0):
        q = np.zeros((len(c), 3))
        q[:, others[0]] = u[0] + c[:, 0] * h
        q[:, others[1]] = v[0] + c[:, 1] * h
        q[:, axis] = level
        pts.append(q)
    if not pts:
        raise ParameterError(f"the reference has no cross-section at level {level}")
    q = np.vstack(pts)
    g = -reference.gradient(q, eps=0.25 * h)
    g[:, axis] = 0.0                            # a cross-section shows only in-plane normals
    return q, _unit(g)


def from_sections(reference, levels, pole, method="naive_rbf", voxel_size=None, axis=2):
    """Rebuild a solid from cross-sections of ``reference`` at ``levels`` (along ``axis``)
    and one ``pole`` point (normal along the axis): the paper's hemisphere test.

    Returns ``(shape, report)``; the report gives the largest distance from the rebuilt
    surface (between the lowest level and the pole) to the reference's surface, absolute
    and relative to the reference's half-extent across the axis.
    """
    if method not in ("naive_rbf", "csrbf"):
        raise ParameterError(f"method must be 'naive_rbf' or 'csrbf', got {method!r}")
    lo, hi = reference.bounds
    h = float((hi - lo).max()) / 128 if voxel_size is None else positive(voxel_size, "voxel_size")
    levels = sorted(float(x) for x in levels)
    if len(levels) < 1:
        raise ParameterError("give at least one section level")
    pole = np.asarray(pole, dtype=np.float64).reshape(3)
    t0 = time.perf_counter()
    pts, nrm = zip(*(section_points(reference, z, h, axis) for z in levels))
    e = np.zeros(3)
    e[axis] = 1.0 if pole[axis] > levels[-1] else -1.0
    pts, nrm = np.vstack(pts), np.vstack(nrm)
    keep = poisson_subsample(pts, 4 * h)       # contour samples about 4 voxels apart
    pts = np.vstack([pts[keep], pole[None]])
    nrm = np.vstack([nrm[keep], e[None]])
    fld = rbf.fit(pts, normals=nrm, method="global" if method == "naive_rbf" else "csrbf")
    base = np.zeros(3)
    base[axis] = levels[0]
    solid = fld & halfspace(base, -e)
    grid = sample(solid, h)
    out = make_mesh(grid)
    v = out.vertices
    curved = (v[:, axis] - levels[0]) * e[axis] > 2 * h
    err = np.abs(reference(v[curved]))
    others = [k for k in range(3) if k != axis]
    half = 0.5 * float((hi - lo)[others].max())
    rep = validate(out)
    report = {"method": method, "levels": levels, "pole": pole.tolist(), "points": int(len(pts)),
              "max_error": float(err.max()), "rms_error": float(np.sqrt(np.mean(err ** 2))),
              "max_error_relative": float(err.max() / half), "valid": rep.ok,
              "seconds": time.perf_counter() - t0}
    return solid, report, grid, out
