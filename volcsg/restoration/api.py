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
* ``"csrbf"``: the multi-level CSRBF field (:func:`volcsg.fields.rbf.fit`) through the patch,
  without the blend;
* ``"blend"``: the paper's space-mapping blend (:mod:`volcsg.restoration.blend`) with the initial
  destinations (Figure 4c), its synthetic points added to the CSRBF data;
* ``"blend_ga"``: the same with the destinations tuned by the genetic optimiser
  (Figure 4d).

The restored solid is the damaged one joined to ``(field | core) & grown region`` across a
seam (a :class:`Grafted` shape that evaluates the field only where it can matter): the
surviving surface is kept exactly further than ``SEAM`` voxels from the region, moves
smoothly onto the fill's surface across the seam (a min/max graft left a crease there:
the molar's rim faces at 7-9 deg mean roughness, 2-3 with the seam), and the field
supplies material only within the grown region.
"""
from __future__ import annotations

import time
import warnings
import weakref
from dataclasses import dataclass, replace
from collections.abc import Callable, Mapping, Sequence

import numpy as np
from scipy.spatial import cKDTree
from numpy.typing import ArrayLike

from ..errors import EmptyResultError, ParameterError, TemplateError
from ..fields import rbf
from ..fields.points import poisson_subsample, vertex_normals
from ..meshing.topology import components
from ..meshing.validation import validate
from ..pipeline import sample_mesh
from ..shapes.base import Shape
from ..util import default_voxel_size, unit
from .blend import blend
from .graft import Grafted, cavity_core, fill_zone
from .measures import (angle_figures, folded_faces, hole_errors, rim_angles, roughness, roughness_summary,
                       signed_distance, surface_error, top_error)
from .options import GUARD_TOLERANCE, METHODS, RestoreOptions
from .report import RestorationReport
from .optimizers import OPTIMIZERS
from .problem import band_error, held_out, problem
from .rims import hole_axis
from .template import (MODEL_REACH, Recorder, TemplateFit, align, fitting_model, normal_matrix, point_roughness,
                       quality, surface_points)


# the synthetic points guide the levels of the fit whose support is at least this many rim
# radii (finer levels fit only the real surface: 0.3 left the molar's fill lumpy, 4.3 deg;
# with the seam and sparser guides, 0.6 gave blend 0.90 deg / 0.110 mm on the molar and
# 0.55 deg on the sphere, 1.0 gives 0.80 / 0.104 and 0.50)
GUIDE_SUPPORT = 1.0
# the guides' spacing on those levels, in units of the level's support: a level interpolates
# them exactly, so their residual noise tilts it by noise / spacing (0.15: blend 1.76 deg on
# the molar; 0.4: 0.9, against 0.78 for the intact crown)
GUIDE_SEPARATION = 0.4
# with field_base=N: the field's widest part is a global polyharmonic spline through N surface
# points (and the guides), the CSRBF levels only up to BASE_SUPPORT rim radii on what it
# leaves (docs/restoration.md, "How much of a figure is chance")
BASE_SUPPORT = 1.0
SEAM = 6.0                 # voxels: the width of the seam between the surviving surface and the fill

__all__ = ["METHODS", "Restoration", "restore", "surface_points"]


@dataclass
class Restoration:
    """A restored solid, with its field, figures, grid and mesh.

    Attributes
    ----------
    shape : Grafted
        The restored solid ``damaged | ((field | core) & zone)``: a Shape like any other.
    field : Shape
        The fitted field alone (without the cavity core and the zone).
    report : RestorationReport
        The restoration's figures; ``report.to_dict()`` is what a scene's
        ``report.json`` holds under ``methods``.
    grid : Grid
        The restored solid sampled at the voxel size.
    mesh : Mesh
        Its mesh.
    blend : BlendResult or None
        The blend's synthetic surface and figures (the blend methods only); for
        ``blend_ga``, the optimiser's run, also where ``report.optimiser_guard`` says
        that the fill from the initial destinations was kept.
    rims : list of Rim
        The hole's rims (ordered loops of surviving surface points around it).
    method : str
        What made it: a method's name, ``"<method> + <model>"`` for a restoration from a
        model (``"blend_ga + template"`` for ``template=``); with ``method="auto"`` the
        candidate chosen.

    Notes
    -----
    With a reference, ``mesh.quality`` is each vertex's signed distance to the intact
    surface (positive: material in excess; 0 where the surviving surface is kept), which
    a PLY carries as vertex quality for MeshLab's colour map.
    """

    shape: Shape
    field: Shape
    report: RestorationReport | None = None
    grid: object = None
    mesh: object = None
    blend: object = None
    rims: list = None
    method: str | None = None

    def _repr_html_(self):
        """A notebook's view: the restored mesh shaded (coloured by its distance to the
        reference where one was given, the rims drawn) and the figures as a table."""
        from ..show import restoration_html
        return restoration_html(self)


_D = RestoreOptions          # the defaults live there, once


def restore(damaged: Shape, region: Shape, *, s2: Shape | None = None, template: Shape | None = None,
            method: str = _D.method, control_points: int | ArrayLike = _D.control_points, seed: int = _D.seed,
            voxel_size: float | None = _D.voxel_size, reference: Shape | None = None,
            steps: int = _D.steps, population: int = _D.population, generations: int = _D.generations,
            lam: float = _D.lam, m: int = _D.m, optimizer: str | Callable = _D.optimizer,
            grow: float | None = _D.grow,
            patch: float | None = _D.patch, max_global: int = _D.max_global, field_base: int = _D.field_base,
            templates: Sequence[Shape] | Mapping[str, Shape] | None = None, predict: bool = True,
            log: Callable[[str], None] | None = None, cluster: object | None = None) -> Restoration:
    """Fill the part of ``damaged`` that ``region`` removed.

    Every argument is checked (:class:`~volcsg.restoration.options.RestoreOptions`)
    before anything is sampled.

    Parameters
    ----------
    damaged : Shape
        The damaged solid (bounded), e.g. ``tooth - drill``.
    region : Shape
        A region that covers the missing part (the drill).
    s2 : Shape, optional
        An object the user places in the hole (a model of the lost part): its surface that
        faces out of the hole joins the data of every method, and the blend stretches the
        rim onto it.
    template : Shape, optional
        A model of the intact object (e.g. a library tooth), roughly in place: with the
        blend methods it is aligned to the surviving surface (ICP, rotation + uniform
        scale + translation), warped by the space map so that it glues to the rim
        (``blend_ga`` tunes the map), and its material fills the hole
        (:mod:`volcsg.restoration.template`).  ``naive_rbf`` and ``csrbf`` ignore it
        (the report says so).
    method : {"blend_ga", "blend", "csrbf", "naive_rbf", "auto"}
        The restoration method (see the module docstring); ``"auto"`` predicts the
        error of each of them and of each model given (``blend_ga`` from it) on a hidden
        band of surviving surface, keeps the best and reports the ranking
        (``report.ranking``); a model predicted worse than the CSRBF fill is not used.
    control_points : int or (M, 3) array_like of float
        Rim control points q: how many (evenly spaced, >= 3), or the points themselves
        (world units; snapped to the rim).
    seed : int
        Seeds the optimiser and the subsamples: a run is reproducible.
    voxel_size : float, optional
        Surface sampling and meshing resolution, world units; default 1/128 of the extent.
    reference : Shape, optional
        The undamaged solid, if known: the report then gives the error inside the hole.
    steps, population, generations, lam, m, optimizer
        The blend's stretching steps, the optimiser's population and generations, the
        weight lambda of the bending energy in the fitness, the spline's order (m = 2:
        the paper saw folding with m = 3), and the optimiser (see :mod:`volcsg.restoration.blend`).
    grow : float, optional
        How far beyond ``region`` the field may add material, world units; default
        2 voxels.
    patch : float, optional
        Surface within this distance of the region is fitted, world units; default
        1.5 x the rim radius + 4 voxels (the rest of the object cannot influence the fill).
    max_global : int
        Surface points for ``naive_rbf`` (its constraints are about 3x this).
    field_base : int
        0 (default), or surface points of a global polyharmonic base under the field of
        ``csrbf``, ``blend`` and ``blend_ga`` (1000 is what was measured), whose CSRBF
        levels then reach one rim radius at most: steadier under the voxel size (on the
        real crown's drill and wall, spreads 13-14 % against 54-68 %) and better there,
        worse on the lost cusp, the proximal box's blend and the synthetic molar
        (:func:`volcsg.fields.rbf.fit`'s ``base``; docs/restoration.md).
    templates : sequence of Shape, or mapping of name to Shape, optional
        Models of the intact object for ``method="auto"`` to rank (with ``template``,
        if given, first); a single method takes at most one model.
    predict : bool
        Predict the error (``report.predicted_error``): the same method restores the hole
        grown over a band of surviving surface, whose distance to that hidden surface
        is the prediction (:mod:`volcsg.restoration.problem`).  It costs a second fill
        of the hole; ``"auto"`` always predicts.
    log : callable, optional
        Called with a progress line per stage.
    cluster : volcsg.parallel.cluster.Cluster, optional
        Sample and mesh the damaged and the restored solids tile by tile on it.

    Returns
    -------
    Restoration
        ``method`` the candidate that made it (``"csrbf"``, ``"blend_ga + <model>"``),
        ``shape`` the restored solid, ``report`` a :class:`RestorationReport`, ``grid``
        and ``mesh`` of the restored solid at ``voxel_size``, ``blend`` the blend's
        :class:`~volcsg.restoration.blend.BlendResult` (blend methods).

    Raises
    ------
    ParameterError
        For an option out of range or of the wrong type (naming it and its value), a
        damaged, region, s2 or reference that is no Shape, an unbounded damaged solid,
        a region that removes (nearly) all of the surface or does not cut it (no rim),
        control points that do not fit the rim, an ``s2`` outside the hole, a template
        that cannot be aligned (too far, too small, no overlap with the surviving
        surface) or a template with a hole of several rims.
    """
    models = _models(template, templates, damaged)
    _check_shapes(damaged, region, s2, reference, None)
    opts = RestoreOptions(method=method, control_points=control_points, seed=seed, voxel_size=voxel_size,
                          steps=steps, population=population, generations=generations, lam=lam, m=m,
                          optimizer=optimizer, grow=grow, patch=patch, max_global=max_global,
                          field_base=field_base)
    say = log or (lambda msg: None)
    h = default_voxel_size(*damaged.bounds) if opts.voxel_size is None else opts.voxel_size
    g = 2 * h if opts.grow is None else opts.grow
    t0 = time.perf_counter()
    pb = problem(damaged, region, h, g, opts.patch, cluster)
    if opts.method == "auto":
        return _auto(pb, models, s2, reference, opts, say, cluster, t0)
    if len(models) > 1:
        raise ParameterError(f"method {opts.method!r} restores from one template, got {len(models)}: "
                             "give one, or method='auto' to choose among them")
    tpl = models[0][1] if models else None
    ho = _held_out(pb, opts, say) if predict else None
    r = _restore_on(pb, opts, s2, tpl, reference, say, cluster, t0)
    if ho is not None:
        try:
            r.report.predicted_error = _predict(ho, opts, s2, tpl, say, cluster)
            _say_prediction(say, opts.method, r.report.predicted_error)
        except ParameterError as e:         # the enlarged hole may not suit the options (two rims, its rim)
            r.report.predicted_error = {"rms": None, "max": None, "band": ho.width, "refused": str(e)}
            say(f"{opts.method}: no predicted error: {e}")
    r.method = opts.method if tpl is None else f"{opts.method} + {models[0][0]}"
    return r


def _restore_on(pb, opts, s2, template, reference, say, cluster, t0):
    """One method's restoration of the hole of ``pb``, meshed and measured."""
    h, g, damaged, region, rims = pb.h, pb.g, pb.damaged, pb.region, pb.rims
    say(f"{opts.method}: {len(pb.patch)} surface points around {len(rims)} rim(s)")
    times = {"seconds_data": time.perf_counter() - t0}
    ref_mesh = None if reference is None else _reference_mesh(reference, h, cluster)
    fill = _fill(pb, opts, s2, template, say, cluster, times, ref_mesh)
    t_mesh0 = time.perf_counter()
    grid, out = sample_mesh(fill["shape"], h, cluster=cluster)
    t_mesh = time.perf_counter()
    measured = _measure(out, fill["shape"], region, reference, ref_mesh, rims, h, fill["figures"],
                        fill.get("spacemap"), pb.mesh)
    if ref_mesh is not None:
        out = out.with_quality(_distance_map(out, region, ref_mesh, h, g))
    t_end = time.perf_counter()
    report = RestorationReport(
        method=opts.method, voxel_size=h, points=int(len(pb.patch)), rims=len(rims), **fill["figures"], **measured,
        **times, seconds_mesh=t_mesh - t_mesh0, seconds_measure=t_end - t_mesh, seconds=t_end - t0)
    say(f"{opts.method}: {'valid' if report.valid else 'INVALID'}, {report.seconds:.2f} s")
    return Restoration(fill["shape"], fill["field"], report, grid, out, fill["blend"], rims, opts.method)


def _fill(pb, opts, s2, template, say, cluster, times, ref_mesh):
    """The fill of ``pb``'s hole by ``opts.method`` (from ``template`` for the blends)."""
    if template is not None and opts.blends:
        return _template_fill(template, pb.damaged, pb.region, pb.rims, (pb.points, pb.point_normals), pb.patch,
                              pb.h, pb.g, opts, say, cluster, times, ref_mesh)
    fill = _field_fill(pb.damaged, pb.region, s2, pb.rims, pb.patch, pb.patch_normals, pb.h, pb.g, opts, say,
                       times, ref_mesh)
    if template is not None:
        fill["figures"]["template"] = {"ignored": True, "reason": f"{opts.method} fills from the "
                                       "surviving surface alone; only blend and blend_ga fit a template"}
    return fill


def _held_out(pb, opts, say):
    """The enlarged hole of the prediction, or None (said) where it cannot be made."""
    try:
        return held_out(pb, opts.patch)
    except ParameterError as e:
        say(f"no predicted error: {e}")
        return None


def _predict(ho, opts, s2, template, say, cluster):
    """``predicted_error`` of ``opts.method`` (from ``template``): the error of its
    restoration of the enlarged hole ``ho`` on the hidden band (see :mod:`.problem`)."""
    t0 = time.perf_counter()
    quiet = lambda msg: None                       # noqa: E731 -- the rerun's stages are not news
    fill = _fill(ho.problem, opts, s2, template, quiet, cluster, {}, None)
    return {**band_error(fill["shape"], ho), "seconds": time.perf_counter() - t0}


def _say_prediction(say, name, err):
    if err.get("rms") is None:
        say(f"{name}: no predicted error (the fill never reached the hidden band)")
    else:
        say(f"{name}: predicted error RMS {err['rms']:.4g}, max {err['max']:.4g} "
            f"(on a hidden band {err['band']:.3g} wide)")


def _models(template, templates, damaged):
    """``[(name, Shape)]``: ``template`` (named "template") and ``templates`` (a sequence,
    named "template 1", ..., or a mapping of names), each checked."""
    given = [] if template is None else [("template", template)]
    if templates is not None:
        if isinstance(templates, Mapping):
            given += [(str(k), v) for k, v in templates.items()]
        elif isinstance(templates, (list, tuple)):
            given += [(f"template {i + 1}", v) for i, v in enumerate(templates)]
        else:
            raise ParameterError(f"templates must be a list of Shapes or a mapping of names to Shapes, "
                                 f"got {type(templates).__name__}")
    for name, x in given:
        if not isinstance(x, Shape):
            raise ParameterError(f"{name} must be a Shape, got {type(x).__name__}")
        if x is damaged:
            raise ParameterError(f"{name} is the damaged object itself: give a model of the intact object")
    if len({n for n, _ in given}) < len(given):
        raise ParameterError(f"the templates' names repeat: {[n for n, _ in given]}")
    return given


def _auto(pb, models, s2, reference, opts, say, cluster, t0):
    """``method="auto"``: every method and every model (``blend_ga`` from it) restores
    the enlarged hole of :func:`~volcsg.restoration.problem.held_out`; the one whose
    surface lies nearest the hidden band is run on the real hole.  A model predicted
    worse than the CSRBF fill is not used (said with both figures); a candidate whose
    restoration is not one valid solid where the damaged one was gives way to the next."""
    ho = held_out(pb, opts.patch)
    ranking = []
    for meth, (name, tpl) in [(m, (None, None)) for m in METHODS] + [("blend_ga", x) for x in models]:
        label = meth if name is None else f"{meth} + {name}"
        t = time.perf_counter()
        entry = {"candidate": label, "method": meth, "template": name}
        try:
            entry["predicted_error"] = _predict(ho, replace(opts, method=meth), s2, tpl, say, cluster)
        except TemplateError as e:
            entry["refused"] = str(e)
            say(f"auto: {label} refused: {e}")
        entry["seconds"] = time.perf_counter() - t
        if "refused" not in entry:
            _say_prediction(say, f"auto: {label}", entry["predicted_error"])
        ranking.append(entry)
    order = _rank(ranking, say)
    if not order:
        raise ParameterError("auto: no candidate restored the hole grown over the surviving surface")
    for entry in order:
        tpl = dict(models).get(entry["template"])
        r = _restore_on(pb, replace(opts, method=entry["method"]), s2, tpl, reference, say, cluster, t0)
        if r.report.valid or entry is order[-1]:
            break
        entry["rejected"] = "; ".join(r.report.problems)
        say(f"auto: {entry['candidate']} made no valid solid ({entry['rejected']}): the next is tried")
    r.report.predicted_error = entry["predicted_error"]
    r.report.ranking = ranking
    r.report.chosen = r.method = entry["candidate"]
    r.report.seconds = time.perf_counter() - t0
    say(f"auto: {entry['candidate']} chosen (predicted error RMS {entry['predicted_error']['rms']:.4g})")
    return r


def _rank(ranking, say):
    """The candidates that can be chosen, best predicted first: those with a prediction,
    models only where they predict no worse than the CSRBF fill (each model left out is
    said in one line with both figures, and marked ``"not_used"``)."""
    err = {e["candidate"]: (e.get("predicted_error") or {}).get("rms") for e in ranking}
    base = err.get("csrbf")
    usable = []
    for e in ranking:
        if err[e["candidate"]] is None:
            continue
        if e["template"] is not None and base is not None and err[e["candidate"]] > base:
            e["not_used"] = f"predicted error {err[e['candidate']]:.4g} above the CSRBF fill's {base:.4g}"
            say(f"auto: model {e['template']!r} not used: its predicted error {err[e['candidate']]:.4g} "
                f"is above the CSRBF fill's {base:.4g}")
            continue
        usable.append(e)
    return sorted(usable, key=lambda e: err[e["candidate"]])


def _distance_map(out, region, ref_mesh, h, g):
    """Each vertex's signed distance to the intact surface where the fill may have
    moved it (within the seam and the growth of the region, and 4 voxels more); 0
    elsewhere, where the surviving surface is kept exactly."""
    reach = max(_seam(region, h), g) + 4 * h
    q = np.zeros(len(out.vertices))
    near = region(out.vertices) > -reach
    q[near] = signed_distance(out.vertices[near], ref_mesh, region, 2 * reach)
    return q


def _field_fill(damaged, region, s2, rims, P, N, h, g, opts, say, times, ref_mesh=None):
    """The fill by a fitted field: the blend's synthetic points (blend methods) and the
    surface (and ``s2``'s) through the CSRBF field or the global spline, grafted with
    the cavity core inside the fill zone."""
    t0 = time.perf_counter()
    core = cavity_core(region, rims, h)
    s2_pts = None if s2 is None else _s2_data(s2, damaged, region, rims, h)
    bl = None
    pts, nrm = _fit_data(P, N, s2_pts, opts)

    def run_blend(optimize):
        return blend(P, N, region, h, control=opts.control_points, steps=opts.steps, s2=s2_pts,
                     optimize=optimize, population=opts.population,
                     generations=opts.generations, lam=opts.lam, m=opts.m, seed=opts.seed,
                     optimizer=opts.optimizer, log=say,
                     quality=None if ref_mesh is None or not optimize else _point_quality(ref_mesh, h))

    def fill(bl):
        fld, gaps = _fit_field(pts, nrm, None if bl is None else _guides(bl, s2, h), rims, opts.method,
                                opts.field_base)
        return fld, gaps, _graft(damaged, fld if core is None else (fld | core), region, rims, pts, h, g)

    if opts.blends:                       # blend() finds its own rims on P (see there why)
        bl = run_blend(opts.method == "blend_ga")
    t_blend = time.perf_counter()
    fld, gaps, shape = fill(bl)
    t_fit = time.perf_counter()
    times["seconds_blend"], times["seconds_fit"] = t_blend - t0, t_fit - t_blend
    guard = None
    if opts.method == "blend_ga":
        # what a user sees decides, not the fitness: the optimiser's fill is kept only
        # where its mesh is no rougher in the region than the fill from the initial
        # destinations (the gluing spots' fitness does not rank that: on the wall
        # defect and the lost cusp it chose fills 9-12 % rougher)
        bl0 = run_blend(False)
        t_blend0 = time.perf_counter()
        other = fill(bl0)
        # the report's own measure, so no tolerance
        guard = _guard(*(_fill_roughness(x, region, damaged, h) for x in (shape, other[2])))
        say(f"blend_ga: fill roughness {guard['optimised']} (optimised) against {guard['initial']} "
            f"(initial destinations): the {guard['kept']} kept")
        if guard["kept"] == "initial":    # the report keeps the optimiser's figures (what it did)
            fld, gaps, shape = other
        times["seconds_blend"] += t_blend0 - t_fit
        times["seconds_fit"] += time.perf_counter() - t_blend0
    figures = {**_blend_figures(bl), "gap_warnings": gaps}
    if guard is not None:
        figures["optimiser_guard"] = guard
    return {"shape": shape, "field": fld, "blend": bl, "figures": figures}


def _fill_roughness(shape, region, damaged, h):
    """The mean roughness (degrees) of the grafted solid ``shape``'s mesh inside
    ``region``, as the report measures it (:func:`~volcsg.restoration.measures.roughness`),
    from the solid sampled and meshed only around the part of the region where the fill
    may act (its zone); None where no face lies inside it."""
    lo = np.maximum.reduce([region.bounds[0], damaged.bounds[0], shape.zone.bounds[0]]) - 8 * h
    hi = np.minimum.reduce([region.bounds[1], damaged.bounds[1], shape.zone.bounds[1]]) + 8 * h
    try:
        _, m = sample_mesh(shape, h, bounds=(lo, hi))
    except EmptyResultError:
        return None
    rough = roughness(m, region, h)
    return float(rough.mean()) if len(rough) else None


def _template_fill(template, damaged, region, rims, surviving, P, h, g, opts, say, cluster, times, ref_mesh):
    """The fill from a model: align it, warp it onto the rim (tuned by the optimiser for
    ``blend_ga``) and graft its material inside the grown region."""
    t0 = time.perf_counter()
    if len(rims) != 1:
        raise TemplateError(f"a template fills a hole with one rim; this one has {len(rims)} "
                             "(a through hole): use csrbf or blend without a template")
    model, tp, tn = fitting_model(template, h, cluster=cluster)         # a distance as far as nodes are projected
    if model is not template:
        say(f"template: its field is a distance only near its surface (a mesh's level set): fitted on "
            f"its own mesh's level set with a {MODEL_REACH:g}-voxel band, as far as the warp's nodes reach")
    template = model
    al = align(tp, tn, surviving[0], surviving[1], h)
    say(f"template aligned: scale {al.scale:.4f}, proportions {'/'.join(f'{x:.3f}' for x in al.stretch)}, "
        f"turned {al.angle_deg:.2f} deg, RMS {al.stages['similarity']['rms']:.4g} (similarity) -> {al.rms:.4g} (affine)")
    aligned = template.transform(al.matrix)
    fit = TemplateFit(aligned, rims[0], opts.control_points, damaged, P, h, opts.lam, opts.m, far_points=surviving[0])
    rec = Recorder(fit.fitness)
    best, hist = _tune_template(fit, rec, opts)
    guard, tracked = None, {}
    if opts.method == "blend_ga":
        # the aligned model's samples near the hole (for the guard and the tracking)
        model = _model_samples(tp @ al.matrix[:3, :3].T + al.matrix[:3, 3], unit(tn @ normal_matrix(al.matrix)),
                               region, h)
        # as for the point blend: the optimiser's warp is kept only where the warped
        # model's patch is no rougher than with the initial creature
        q_opt, q_init = (x["roughness_deg"] for x in quality(fit, np.array([best, fit.x0]), *model, region, None, h))
        guard = _guard(q_opt, q_init, GUARD_TOLERANCE)
        if guard["kept"] == "initial":
            best = fit.x0
        tracked = _track_quality(fit, rec, model, region, ref_mesh, h)
    sm = fit.spacemap(best)
    seam = _seam(region, h)
    zone = region.offset(max(g, seam)) if region.distance_outside else region
    lo = np.maximum(zone.bounds[0], damaged.bounds[0] - g)
    hi = np.minimum(zone.bounds[1], damaged.bounds[1] + g)
    warped = aligned.mapped(sm, bounds=(lo, hi))
    times["seconds_blend"], times["seconds_fit"] = time.perf_counter() - t0, 0.0
    f0, fb = float(fit.fitness(fit.x0[None])[0]), float(fit.fitness(best[None])[0])
    say(f"template fit: fitness {f0:.4g} -> {fb:.4g}")
    stages = {**al.stages, "nonrigid": {**fit.residuals(sm, surviving[0]),
                                        "nodes": int(len(fit.nodes)), "dropped": fit.far_dropped}}
    say(f"template registration: surviving surface RMS {stages['nonrigid']['rms_before']:.4g} (affine) -> "
        f"{stages['nonrigid']['rms_after']:.4g} (non-rigid, {len(fit.nodes)} nodes)")
    figures = {"synthetic_points": 0, "steps": 1, "fitness": [{"rim": 0, "step": 0, "initial": f0, "best": hist}],
               "fitness_final": fb, "fitness_initial": f0, "bending_energy": sm.bending_energy(),
               "folds_map": 0, "folds_normal": 0, "gap_warnings": [],
               "control_points": [[sm.q[:fit.M].tolist(), fit.nodes[:fit.M].tolist()]],
               "template": {"ignored": False, "alignment": {**al.to_dict(), "stages": stages},
                            "nodes": int(len(fit.nodes)), **tracked},
               "rank_correlation": tracked.get("rank_correlation")}
    if guard is not None:
        figures["optimiser_guard"] = guard
    return {"shape": Grafted(damaged, warped, zone, region, seam), "field": warped, "blend": fit, "figures": figures,
            "spacemap": sm}


def _model_samples(points, normals, region, h):
    """The aligned model's surface samples (and normals) near the region, 1.5 voxels apart."""
    near = region(points) > -4 * h
    keep = poisson_subsample(points[near], 1.5 * h)
    return points[near][keep], normals[near][keep]


def _guard(optimised, initial, tolerance=0.0):
    """``report.optimiser_guard``: the roughness of the optimiser's fill and of the initial
    creature's, and which is kept (the optimiser's unless it is rougher by more than
    ``tolerance``, a share; where either is unknown, the optimiser's)."""
    keep = optimised is None or initial is None or optimised <= (1 + tolerance) * initial
    return {"optimised": optimised, "initial": initial, "kept": "optimised" if keep else "initial"}


def _track_quality(fit, rec, model, region, ref_mesh, h, checkpoints=10):
    """Does a lower fitness give a better patch?  The quality (roughness, and the error
    against the reference's mesh when given) of the best creature so far at up to
    ``checkpoints`` generations, and the rank correlation between fitness and quality
    over the first and the last population the optimiser evaluated; ``model`` is the
    aligned model's samples near the hole (:func:`_model_samples`)."""
    mp, mn = model
    ref_pts = None if ref_mesh is None else ref_mesh.vertices

    def measure(creatures):
        return quality(fit, creatures, mp, mn, region, ref_pts, h)
    per_gen = rec.checkpoints(measure, checkpoints)
    corr = rec.rank_correlation(measure)
    return {"generations": per_gen, "rank_correlation": corr}


def _tune_template(fit, fitness, opts):
    """The creature the optimiser picks (``blend_ga``) or the initial one (``blend``),
    and the best fitness per generation; ``fitness`` is ``fit.fitness`` or a wrapper."""
    if opts.method != "blend_ga":
        return fit.x0, [float(fit.fitness(fit.x0[None])[0])]
    opt = opts.optimizer if callable(opts.optimizer) else OPTIMIZERS[opts.optimizer]
    f0 = float(fit.fitness(fit.x0[None])[0])
    best, fbest, hist = opt(fitness, fit.population(opts.population, opts.seed), fit.bounds(),
                            opts.generations, opts.seed)
    best = np.asarray(best, dtype=np.float64).reshape(-1)
    if float(fit.fitness(best[None])[0]) > f0:        # never worse than the initial creature
        best = fit.x0
    return best, [min(f0, x) for x in hist] if hist else [f0]


def _check_shapes(damaged, region, s2, reference, template=None):
    """The solids restore() takes must be Shapes, and the damaged one bounded."""
    for name, x in (("damaged", damaged), ("region", region)):
        if not isinstance(x, Shape):
            raise ParameterError(f"restore() takes Shapes for damaged and region: {name} is a {type(x).__name__}")
    for name, x in (("s2", s2), ("reference", reference), ("template", template)):
        if x is not None and not isinstance(x, Shape):
            raise ParameterError(f"{name} must be a Shape, got {type(x).__name__}")
    if not damaged.bounded:
        raise ParameterError("the damaged shape must be bounded")


_REFERENCE_MESHES = {}      # (id, voxel size) -> (weak reference, Mesh): the last reference meshed


def _reference_mesh(reference, h, cluster):
    """The intact solid's mesh at ``h``, meshed once for the restorations that measure
    against the same reference one after the other (a scene's methods, a benchmark's
    rows): the last one is kept while its Shape lives, and never changed by a caller."""
    key = (id(reference), float(h))
    hit = _REFERENCE_MESHES.get(key)
    if hit is not None and hit[0]() is reference:
        return hit[1]
    mesh = sample_mesh(reference, h, cluster=cluster)[1]
    _REFERENCE_MESHES.clear()
    _REFERENCE_MESHES[key] = (weakref.ref(reference), mesh)
    return mesh


def _graft(damaged, fill, region, rims, pts, h, g):
    """The restored solid: ``fill`` joined to ``damaged`` across a seam of ``SEAM``
    voxels outside the region (without a seam where the region's field is no distance)."""
    seam = _seam(region, h)
    zone = fill_zone(region, rims, pts, h, max(g, seam))
    return Grafted(damaged, fill, zone, region, seam)


def _seam(region, h):
    """The seam's width, world units: ``SEAM`` voxels, or 0 (the min/max graft) where the
    region's field is no distance outside it."""
    return SEAM * h if region.distance_outside else 0.0


def _s2_data(s2, damaged, region, rims, h):
    """The points and normals of ``s2``'s surface inside the hole that face out of it."""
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
    return s2p[use], s2n[use]


def _point_quality(ref_mesh, h):
    """``quality(points, normals)`` of synthetic points against the intact surface: their
    mean point roughness within 3 voxels and their RMS distance to the reference mesh
    (to the tangent plane at its nearest vertex)."""
    vn, _ = vertex_normals(ref_mesh)
    tree = cKDTree(ref_mesh.vertices)

    def quality(p, n):
        if len(p) < 4:
            return {"roughness_deg": None, "hole_rms": None}
        _, j = tree.query(p)
        dist = np.sum((p - ref_mesh.vertices[j]) * vn[j], axis=1)
        return {"roughness_deg": float(point_roughness(p, n, 3 * h).mean()),
                "hole_rms": float(np.sqrt(np.mean(dist * dist)))}
    return quality


def _guides(bl, s2, h):
    """The blend's synthetic points as guides of the fit, without those the last step
    pushed into ``s2`` (they are not surface)."""
    gp, gn = bl.points, bl.normals
    if s2 is not None:
        out_s2 = s2(gp) < -2 * h
        gp, gn = gp[out_s2], gn[out_s2]
    return gp, gn


def _fit_data(P, N, s2_pts, opts):
    """The points the field is fitted through: the patch and ``s2``'s, for ``naive_rbf``
    a random subsample of ``max_global`` of them."""
    pts, nrm = P, N
    if s2_pts is not None:
        pts, nrm = np.vstack([pts, s2_pts[0]]), np.vstack([nrm, s2_pts[1]])
    if opts.method == "naive_rbf":
        rng = np.random.default_rng(opts.seed)
        if len(pts) > opts.max_global:
            pick = rng.choice(len(pts), size=opts.max_global, replace=False)
            pts, nrm = pts[pick], nrm[pick]
    return pts, nrm


def _fit_field(pts, nrm, guides, rims, method, base=0):
    """The fill's field (global spline for ``naive_rbf``, else the CSRBF field with the
    blend's guides) and the gap warnings of its fit."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", rbf.GapWarning)
        if method == "naive_rbf":
            fld = rbf.fit(pts, normals=nrm, method="global")
        else:
            radius = max(r.radius for r in rims)
            fld = rbf.fit(pts, normals=nrm, guides=guides, guide_support=GUIDE_SUPPORT * radius,
                          guide_separation=GUIDE_SEPARATION, base=base or None,
                          base_support=BASE_SUPPORT * radius if base else None)
    return fld, [str(w.message) for w in caught]


def _blend_figures(bl):
    """The report's figures of the blend (placeholders for a method without it)."""
    if bl is None:
        return {"fitness": None, "bending_energy": None, "folds_map": 0, "folds_normal": 0}
    return {"synthetic_points": int(len(bl.points)), "steps": bl.steps, "fitness": bl.fitness,
            "fitness_final": bl.fitness_final, "fitness_initial": bl.fitness_initial,
            "bending_energy": bl.bending_energy, "folds_map": bl.folds_map, "folds_normal": bl.folds_normal,
            "control_points": [[q.tolist(), d.tolist()] for q, d in bl.control[0]][:1],
            "rank_correlation": _mean_correlation([f["rank_correlation"] for f in bl.fitness
                                                   if "rank_correlation" in f])}


def _mean_correlation(per_step):
    """The mean over steps of each population's rank correlations (None without any)."""
    if not per_step:
        return None
    out = {}
    for which in ("first", "last"):
        out[which] = {"steps": len(per_step)}
        for key in ("roughness_deg", "hole_rms"):
            vals = [c[which][key] for c in per_step if key in c[which]]
            if vals:
                out[which][key] = float(np.mean(vals))
    return out


def _stray_parts(rep, damaged_mesh):
    """A restoration is one solid where the damaged one was: more components than the
    damaged solid's mesh has (a stray part of the fill) is a problem, never a valid result."""
    if damaged_mesh is None or not rep.ok:
        return []
    before = int(components(damaged_mesh).max()) + 1 if len(damaged_mesh.faces) else 0
    if rep.components <= before:
        return []
    return [f"{rep.components} components where the damaged solid has {before} (a stray part of the fill)"]


def _measure(out, restored, region, reference, ref_mesh, rims, h, figures, spacemap=None, damaged_mesh=None):
    """The report's measures of the restored mesh, independent of any fitness: validity,
    rim angles, folds (the mesh's, and the map's and the flipped normals in
    ``figures``, updated for a template's map), roughness inside the region and, with
    a reference, the errors inside the hole and the reference's own roughness there."""
    rep = validate(out)
    if spacemap is not None:                   # the warp folds where its Jacobian turns
        v = out.vertices[region(out.vertices) > 0]
        figures["folds_map"] = int(np.count_nonzero(spacemap.jacobian_det(v) <= 0)) if len(v) else 0
    angles = np.concatenate([rim_angles(restored, r, h) for r in rims])
    rim_max, rim_mean = angle_figures(angles)          # over the rim points that have normals
    rough = roughness(out, region, h)
    fm = folded_faces(rough)
    problems = list(rep.problems) + _stray_parts(rep, damaged_mesh)
    fig = {"valid": not problems, "genus": rep.genus, "components": rep.components, "problems": problems,
           "rim_angle_max_deg": rim_max, "rim_angle_mean_deg": rim_mean,
           "folds_mesh": fm, "folds": int(fm + figures["folds_map"] + figures["folds_normal"]),
           "roughness_deg": roughness_summary(rough)}
    if reference is not None:
        fig["hole_max"], fig["hole_rms"] = hole_errors(out, region, reference)
        ref_angles = np.concatenate([rim_angles(reference, r, h) for r in rims])
        fig["rim_angle_max_reference_deg"] = angle_figures(ref_angles)[0]
        fig["roughness_reference_deg"] = roughness_summary(roughness(ref_mesh, region, h))
        fig["hole_surface_rms"], fig["hole_surface_max"] = surface_error(out, region, ref_mesh)
        fig["top_error"] = top_error(out, ref_mesh, region, hole_axis(rims)[0])
    return fig
