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

from ..errors import ParameterError
from ..fields import rbf
from ..fields.points import poisson_subsample, vertex_normals
from ..meshing.validation import validate
from ..pipeline import sample_mesh
from ..shapes.base import Shape, positive
from ..shapes.primitives import box, halfspace
from ..util import default_voxel_size
from .blend import LAMBDA, blend
from .graft import Grafted, cavity_core
from .measures import mesh_folds, rim_angles
from .options import METHODS
from .rims import find_rims, hole_axis



@dataclass
class Restoration:
    shape: Shape
    field: Shape
    report: dict = field(default_factory=dict)
    grid: object = None
    mesh: object = None
    blend: object = None


def surface_points(shape, voxel_size, exclude=None, margin=0.0):
    """Vertices and outward unit normals of ``shape``'s mesh at ``voxel_size``, without
    the points within ``margin`` of ``exclude`` (a Shape: ``exclude(p) > -margin``)."""
    _, m = sample_mesh(shape, voxel_size)
    vn, _ = vertex_normals(m)
    keep = np.ones(len(m.vertices), dtype=bool)
    if exclude is not None:
        keep = exclude(m.vertices) < -margin
    return m.vertices[keep], vn[keep]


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
    h = default_voxel_size(lo, hi) if voxel_size is None else positive(voxel_size, "voxel_size")
    g = 2 * h if grow is None else positive(grow, "grow")
    t0 = time.perf_counter()
    _, dm = sample_mesh(damaged, h, cluster=cluster)
    vn, _ = vertex_normals(dm)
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
