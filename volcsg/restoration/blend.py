"""The paper's blend (section 3): stretch the rim of a hole across it, step by step,
with a space mapping whose destinations a genetic optimiser tunes.

Given the surviving surface of a damaged solid (points and outward normals) and the
region that removed material:

1. **Rims.**  The surviving points next to the region form one or more closed loops
   (a blind drill hole has one, a through hole two).  Each loop is ordered by angle
   around its axis (the mean surface normal) and resampled by arc length into ``M``
   control points ``q_i`` (default 20), or the user's control points are snapped to it.
2. **A step.**  At each ``q_i`` the stretching direction is the bisector of the two
   adjacent contour edges, kept in the floating plane (perpendicular to the surface
   normal) and turned into the hole; the step ``s`` scales it, and the local quadric of
   the surface at ``q_i`` (least squares on the points behind the rim) lifts it onto
   the surface's continuation: the destination ``d_i``.  The contour's normals for the
   next step come from the same quadrics (the paper's closing remark: use the known
   geometry of the new state).  A second ring of control points, ``w`` further out on the
   surface, is held fixed (the paper's "fixation" crosses, Figure 3).
3. **The map.**  The volume spline of order ``m`` (:class:`volcsg.fields.spacemap.SpaceMap`)
   carries every surface point of the sheet (the band of width ``w`` behind the
   contour) forward: ``x -> x + V(x)`` with ``V(q_i) = d_i - q_i`` and ``V = 0`` on the
   fixed ring.  Mapped points that land past the old contour are the new synthetic
   surface points; their normals follow the map (``J^-T n``).
4. **Optimisation.**  A creature is the ``3M`` destination coordinates.  Its fitness is
   the sum of residuals on the gluing spots (a 5 x 5 grid of sheet samples at each
   control point, along the contour and behind it, mapped by the creature's spline;
   each residual is the sample's distance from the quadric of the real surface where
   its control point started: the continuation of that surface, or, when the contour
   heads for ``s2``, only where the sheet still lies over the real surface, which is
   the gluing proper) plus ``lambda`` times the map's bending energy
   ``sum_c h_c^T A^-1 h_c``, scaled so that at the initial creature it equals the
   residuals (the raw energy's size depends on the spacing of the nodes; ``lambda = 1``
   weighs the two alike).  For fixed nodes the spline is linear in the displacements,
   so a whole population is evaluated by two matrix products.  The default optimiser
   is scipy's ``differential_evolution`` started from ``population`` random
   distortions of the initial creature (within a tenth of the step of it); ``"genetic"``
   is a plain real-coded GA (tournament, blend crossover, Gaussian mutation, elitism);
   any callable ``optimizer(fitness, init, bounds, generations, seed) -> (x, f, history)``
   serves.
5. **Steps repeat** ``steps`` times: without ``s2`` the contour contracts by
   ``radius / (steps + 1)`` each time, leaving a small opening that the field bridges;
   with ``s2`` each control point follows a cubic Hermite path from the rim (leaving it
   tangent to the surface) to its nearest point of ``s2``'s outward surface (arriving
   along the chord), a ``1/steps`` share of it per step, so the last step puts the
   contour on ``s2``; the path replaces the bisector.
6. **No folds.**  A step whose initial destinations fold the sheet (the map's Jacobian
   determinant <= 0 at a sheet point, or a mapped normal turned against the sheet's: a
   contour contracted to a few voxels does) is
   shortened, to 0.7, 0.49, 0.343 of itself, and dropped with the steps after it when
   each folds (the field bridges the rest of the opening); an optimised creature that
   folds the map is refused for the initial one.

Direction convention: the paper writes the map deformed-to-original, ``q = U(d) + d``;
for moving points we need original-to-deformed, which is the same volume spline with
the roles of ``q`` and ``d`` swapped (``SpaceMap(q=d, d=q)``), built on the nodes the
step starts from.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from ..errors import ParameterError
from ..fields.points import pca_normals, poisson_subsample, smooth_points
from ..util import unit
from .optimizers import OPTIMIZERS
from .options import LAMBDA, RestoreOptions
from .rims import control_points, find_rims, tangent
from .stretch import StretchStep, frame, hermite, paths
from .template import Recorder

SMOOTH_RADIUS = 4.0            # voxels: the synthetic sheet is smoothed at this scale

__all__ = ["LAMBDA", "BlendResult", "blend"]


@dataclass
class BlendResult:
    """The blend's synthetic surface and its figures.

    Attributes
    ----------
    points : (S, 3) ndarray of float
        Synthetic surface points in the hole, world units.
    normals : (S, 3) ndarray of float
        Their outward unit normals.
    control : list of list of tuple
        Per rim, per stretching step: ``(q, d)``, the control points q and destinations
        d of the step, (M, 3) arrays.
    fitness : list of dict
        Per rim and stretching step, in the order they ran: ``{"rim", "step",
        "initial", "best", "folding_refused"}``, the initial creature's fitness, the best
        fitness per generation, and whether the optimiser's creature folded the map
        (then the step keeps the initial creature).
    fitness_final : float
        Sum over rims and steps of the chosen creatures' fitness.
    fitness_initial : float
        The same for the initial creatures of those steps.
    bending_energy : float
        Sum over rims and steps of the chosen maps' bending energy.
    folds_map : int
        Sheet points where the map folds (Jacobian determinant <= 0).
    folds_normal : int
        Synthetic points whose mapped normal flipped against the sheet's.
    steps : int
        Stretching steps run, over all rims.
    rim_perimeters, rim_radii : list of float
        Perimeter and radius of each rim the blend stretched, world units.
    """

    points: np.ndarray
    normals: np.ndarray
    control: list
    fitness: list
    fitness_final: float
    fitness_initial: float
    bending_energy: float
    folds_map: int
    folds_normal: int
    steps: int
    rim_perimeters: list = field(default_factory=list)
    rim_radii: list = field(default_factory=list)


@dataclass(frozen=True)
class _Settings:
    """The blend's checked arguments, shared by every rim and step."""
    region: object
    h: float
    control: object
    steps: int
    s2: tuple | None
    optimize: bool
    population: int
    generations: int
    lam: float
    m: int
    seed: int
    opt: object
    width: float | None
    say: object
    quality: object = None


@dataclass
class _Tally:
    """What the steps produce, in the order they run (the sums too: summing per rim
    first would change the floating-point results)."""
    points: list = field(default_factory=list)
    normals: list = field(default_factory=list)
    control: list = field(default_factory=list)
    fitness: list = field(default_factory=list)
    f_final: float = 0.0
    f_init: float = 0.0
    energy: float = 0.0
    folds_map: int = 0
    folds_normal: int = 0


def _one_layer(p, nrm, data, data_n, h, radius=5.0):
    """Drop synthetic points that sit off the local layer or turn against it: the
    points (synthetic and data) within ``radius`` voxels must lie within 1.5 voxels of
    its tangent plane on the median and within 4 voxels of it all, and their mean normal
    must be within 60 degrees of its own.  Overlapping sheets from different steps, or
    one flipped normal, otherwise give the field two surfaces and a bubble between."""
    if len(p) == 0:
        return p, nrm
    cloud = np.vstack([data, p])
    cloud_n = np.vstack([data_n, nrm])
    tree = cKDTree(cloud)
    keep = np.ones(len(p), dtype=bool)
    for i, nb in enumerate(tree.query_ball_point(p, radius * h)):
        off = (cloud[nb] - p[i]) @ nrm[i]
        mean_n = cloud_n[nb].sum(axis=0)
        agree = mean_n @ nrm[i] > 0.5 * np.linalg.norm(mean_n)
        keep[i] = abs(np.median(off)) < 1.5 * h and np.ptp(off) < 4 * h and agree
    return p[keep], nrm[keep]


def _consistent(p, nrm, hint, cos=0.5):
    """Keep the points whose fitted normal agrees with the mapped one (within 60 degrees)."""
    ok = np.sum(nrm * hint, axis=1) > cos
    return p[ok], nrm[ok]


_D = RestoreOptions          # the defaults live there, once


def blend(surf_p, surf_n, region, h, *, control=_D.control_points, steps=_D.steps, s2=None, optimize=True,
          population=_D.population, generations=_D.generations, lam=_D.lam, m=_D.m, seed=_D.seed,
          optimizer=_D.optimizer, width=None, log=None, quality=None):
    """Synthetic surface points in the hole: the paper's blend (see the module docstring).

    The options are taken as they are: :class:`volcsg.restoration.options.RestoreOptions`
    checks them (:func:`volcsg.restore` builds one before it samples anything).

    Parameters
    ----------
    surf_p : (P, 3) ndarray of float
        The surviving surface near the hole, cut ``2 h`` outside ``region``, world units.
    surf_n : (P, 3) ndarray of float
        Its outward unit normals.
    region : Shape
        The region that removed material (the drill).
    h : float
        Voxel size, world units.
    control : int or (M, 3) array_like of float
        The rims' control points q: how many per rim (evenly spaced), or the points
        themselves (a hole with one rim only).
    steps : int
        Stretching steps per rim.
    s2 : tuple of two (K, 3) ndarray of float, optional
        ``(points, normals)`` of the surface of an object placed in the hole (the part
        that faces out of it); each control point then heads for its nearest point of
        it, reaching it at the last step.
    optimize : bool
        Tune the destinations d with ``optimizer`` (else the initial destinations).
    population, generations : int
        The optimiser's population and generations.
    lam : float
        Weight lambda of the scaled bending energy in the fitness.
    m : int
        Order of the volume spline.
    seed : int
        Seeds the initial populations and the optimiser.
    optimizer : str or callable
        A name from :data:`volcsg.restoration.optimizers.OPTIMIZERS`, or a callable
        ``optimizer(fitness, init, bounds, generations, seed) -> (x, f, history)``.
    width : float, optional
        Width of the sheet behind the contour, world units; default
        ``max(1.5 step, 4 h)``.
    log : callable, optional
        Called with a progress line per step.
    quality : callable, optional
        ``quality(points, normals) -> {"roughness_deg", "hole_rms"}`` of a step's new
        synthetic points (measured against the intact surface: a benchmark's or a
        scene's reference).  With it and ``optimize``, every creature of each step's
        first and last population is mapped and measured, and the step's fitness entry
        gains ``rank_correlation`` (Spearman between fitness and each measure: does a
        lower fitness mean a better patch?) and ``generations`` (the best creature's
        fitness and quality at ten generations).

    Returns
    -------
    BlendResult

    Raises
    ------
    ParameterError
        When the region does not cut the surface (no rim), when control points are
        given for a hole with several rims, or when the control points do not fit the
        rim (:func:`volcsg.restoration.rims.control_points`).
    """
    opt = optimizer if callable(optimizer) else OPTIMIZERS[optimizer]
    # the rims of the points given (thinned, cut at 2 h): restore()'s own rims come from
    # the unthinned marching-cubes vertices cut at `grow`, and touch the removed ones;
    # their loops, radii and so the step lengths differ, and so would the blend
    rims = find_rims(surf_p, surf_n, region, h, 2 * h)
    if not isinstance(control, (int, np.integer)) and len(rims) > 1:
        raise ParameterError(f"the hole has {len(rims)} rims: give a control point count, not points")
    cfg = _Settings(region, h, control, steps, s2, optimize, population, generations, lam, m, seed, opt,
                    width, log or (lambda msg: None), quality)
    tally = _Tally()
    for ri, rim in enumerate(rims):
        _stretch_rim(ri, rim, surf_p, surf_n, cfg, tally)
    p, nrm = _clean_synthetic(tally.points, tally.normals, surf_p, surf_n, s2, h)
    return BlendResult(p, nrm, tally.control, tally.fitness, tally.f_final, tally.f_init, tally.energy,
                       tally.folds_map, tally.folds_normal, sum(len(c) for c in tally.control),
                       [r.perimeter for r in rims], [r.radius for r in rims])


def _stretch_rim(ri, rim, surf_p, surf_n, cfg, tally):
    """Stretch rim ``ri`` across the hole in ``cfg.steps`` stretching steps."""
    q, n, inward = control_points(rim, cfg.control, cfg.h)
    step = rim.radius / (cfg.steps + 1)
    w = max(1.5 * step, 4 * cfg.h) if cfg.width is None else float(cfg.width)
    fr = frame(q, n, inward, cKDTree(surf_p), surf_p, max(w, 4 * cfg.h))
    curve = None if cfg.s2 is None else paths(q, fr, cfg.s2[0])
    sp, sn = surf_p, surf_n
    tally.control.append([])
    for k in range(cfg.steps):
        path = None if curve is None else hermite(*curve, (k + 1) / cfg.steps)
        st = _fold_free_step(q, n, inward, fr, step, w, cfg, (sp, sn), path)
        if st is None:
            cfg.say(f"blend rim {ri} step {k + 1}/{cfg.steps}: every shortening folds the map; "
                    "the field bridges the rest of the opening")
            break
        d, new_p, new_n = _one_step(st, ri, k, cfg, tally)
        # the new state: the contour at its destinations, normals carried by the map
        n = st.normals_at(d)
        inward = unit(tangent(inward, n))
        q = d
        sp = np.vstack([sp, new_p])
        sn = np.vstack([sn, new_n])


def _fold_free_step(q, n, inward, fr, step, w, cfg, sheet, path, shorten=(1.0, 0.7, 0.49, 0.343)):
    """The step from ``q`` whose initial destinations do not fold the sheet (the map's
    Jacobian determinant positive and no normal turned at every sheet point): the full step, or the first of
    ``shorten`` times it that does not fold; None when each folds.  A contour contracted
    to a few voxels (the last steps across a narrow hole) folds a full step: the torus's
    fifth step did at 4 sheet points."""
    for a in shorten:
        st = StretchStep(q, n, inward, fr, a * step, w, cfg.h, cfg.lam, cfg.m, sheet,
                         None if path is None else q + a * (path - q))
        if _map_folds(st, st.apply(st.d0)) == 0:
            return st
    return None


def _map_folds(st, applied):
    """Sheet points where the mapped sheet folds: the Jacobian determinant <= 0, or the
    mapped normal turned against the sheet's."""
    _, _, nn, det = applied
    return int(np.count_nonzero((det <= 0) | (np.sum(nn * st.sheet_n, axis=1) < 0)))


def _one_step(st, ri, k, cfg, tally):
    """Step ``k`` of rim ``ri``: choose the destinations, map the sheet, keep what landed
    past the old contour; returns the destinations and the new synthetic points."""
    d, f0, fbest, hist, extra = _choose_destinations(st, ri, k, cfg)
    fwd, x, nn, det = st.apply(d)
    refused = d is not st.d0 and _map_folds(st, (fwd, x, nn, det)) > 0
    if refused:                          # the optimiser's creature folds the map: the initial one
        d, fbest = st.d0, f0
        fwd, x, nn, det = st.apply(d)
    entry = {"rim": ri, "step": k, "initial": f0, "best": hist, "folding_refused": refused}
    tally.fitness.append({**entry, **extra})
    tally.f_final += fbest
    tally.f_init += f0
    tally.energy += fwd.bending_energy()
    tally.folds_map += int(np.count_nonzero(det <= 0))
    past, flipped = _new_points(st, d, x, nn, det, cfg)
    tally.folds_normal += int(np.count_nonzero(flipped))
    tally.points.append(x[past])
    tally.normals.append(nn[past])
    tally.control[-1].append((st.q.copy(), d.copy()))
    cfg.say(f"blend rim {ri} step {k + 1}/{cfg.steps}: fitness {f0:.4g} -> {fbest:.4g}, "
            f"{int(past.sum())} synthetic points")
    return d, x[past], nn[past]


def _new_points(st, d, x, nn, det, cfg):
    """Which mapped sheet points are new surface: past the old contour (by a quarter
    voxel), not beyond the new one, near the region, unfolded and not turned; and which
    of those turned (their normal against the sheet's)."""
    q, h = st.q, cfg.h
    _, j = cKDTree(q).query(x)
    past = np.sum((x - q[j]) * st.b[j], axis=1) > 0.25 * h
    past &= cfg.region(x) > -2 * h
    _, jd = cKDTree(d).query(x)         # ... and not beyond the new contour
    past &= np.sum((x - d[jd]) * st.b[jd], axis=1) < h
    flipped = past & (np.sum(nn * st.sheet_n, axis=1) < 0)
    past &= ~flipped & (det > 0)          # a folded piece of the sheet is no data
    return past, flipped


def _choose_destinations(st, ri, k, cfg):
    """The step's destinations: the optimiser's best creature, or the initial ones;
    with the initial and the chosen fitness, the best fitness per generation, and (with
    ``cfg.quality``) ``{"rank_correlation", "generations"}``: the rank correlation of
    fitness and quality, and the quality of the best creature at ten generations."""
    f0 = float(st.fitness(st.d0)[0])
    if not cfg.optimize:
        return st.d0, f0, f0, [f0], {}
    init = st.population(cfg.population, cfg.seed + 7919 * k + 104729 * ri)
    rec = Recorder(st.fitness)
    best, fbest, hist = cfg.opt(rec, init, st.bounds(), cfg.generations, cfg.seed + k + 1000 * ri)
    d = np.asarray(best).reshape(-1, 3)
    fbest = float(st.fitness(d.reshape(-1))[0])
    hist = [min(f0, x) for x in hist] if hist else [fbest]
    extra = {} if cfg.quality is None else {"rank_correlation": _rank_correlation(st, rec, cfg),
                                            "generations": rec.checkpoints(lambda c: _quality_of(st, c, cfg))}
    return d, f0, fbest, hist, extra


def _quality_of(st, creatures, cfg):
    """``cfg.quality`` of the new points each of ``creatures`` makes."""
    out = []
    for c, (x, nn, det) in zip(creatures, st.apply_many(creatures)):
        past, _ = _new_points(st, c.reshape(-1, 3), x, nn, det, cfg)
        out.append(cfg.quality(x[past], nn[past]))
    return out


def _rank_correlation(st, rec, cfg):
    """Spearman's rank correlation between the fitness and the quality of the new points
    each creature makes, over the optimiser's first and last populations."""
    return rec.rank_correlation(lambda creatures: _quality_of(st, creatures, cfg))


def _clean_synthetic(syn_p, syn_n, surf_p, surf_n, s2, h):
    """One layer of synthetic points: none within 1.5 voxels of the data or of another
    one, normals refitted and consistent with the mapped ones, on the local layer,
    smoothed across the sheet (:func:`~volcsg.fields.points.smooth_points`)."""
    p = np.vstack(syn_p) if syn_p else np.zeros((0, 3))
    nrm = np.vstack(syn_n) if syn_n else np.zeros((0, 3))
    if not len(p):
        return p, nrm
    data_p = surf_p if s2 is None else np.vstack([surf_p, s2[0]])
    data_n = surf_n if s2 is None else np.vstack([surf_n, s2[1]])
    far = cKDTree(data_p).query(p)[0] > 1.5 * h
    p, nrm = p[far], nrm[far]
    keep = poisson_subsample(p, 1.5 * h) if len(p) else np.zeros(0, dtype=np.int64)
    p, nrm = p[keep], nrm[keep]
    fitted = pca_normals(p, nrm, np.vstack([surf_p, p]))
    p, nrm = _consistent(p, fitted, nrm)
    p, nrm = _one_layer(p, nrm, data_p, data_n, h)
    # points of several steps lie at slightly different depths: a field through them
    # exactly is lumpy (8.8 deg mean roughness on the molar against 2.7 smoothed)
    return smooth_points(p, nrm, SMOOTH_RADIUS * h)
