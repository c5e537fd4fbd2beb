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
3. **The map.**  The volume spline of order ``m`` (:class:`volcsg.spacemap.SpaceMap`)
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
from ..fields.points import pca_normals, poisson_subsample
from ..util import unit
from .optimizers import OPTIMIZERS
from .rims import control_points, find_rims, tangent
from .stretch import StretchStep, frame, hermite, paths

LAMBDA = 1.0                   # weight of the (scaled) bending energy in the fitness


@dataclass
class BlendResult:
    points: np.ndarray                  # synthetic surface points
    normals: np.ndarray
    control: list                       # per rim, per step: (q, d) arrays
    fitness: list                       # per rim and step: best fitness per generation
    fitness_final: float                # sum over rims and steps of the chosen creatures' fitness
    fitness_initial: float              # the same for the unoptimised creatures of those steps
    bending_energy: float
    folds_map: int                      # sheet points where det J <= 0
    folds_normal: int                   # synthetic points whose normal flipped
    steps: int
    report: dict = field(default_factory=dict)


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


def blend(surf_p, surf_n, region, h, control=20, steps=5, s2=None, optimize=True, population=30,
          generations=40, lam=LAMBDA, m=2, seed=0, optimizer="differential_evolution", width=None, log=None):
    """Synthetic surface points in the hole (see the module docstring).

    ``surf_p, surf_n``: the surviving surface near the hole (points, outward normals),
    cut ``2 h`` outside ``region``.  ``s2``: ``(points, normals)`` of the surface of an
    object placed in the hole; each control point then heads for its nearest point of
    it, reaching it at the last step.  Returns a :class:`BlendResult`.
    """
    say = log or (lambda msg: None)
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise ParameterError(f"steps must be a whole number >= 1, got {steps!r}")
    for name, val, low in (("population", population, 5), ("generations", generations, 1)):
        if isinstance(val, bool) or not isinstance(val, (int, np.integer)) or val < low:
            raise ParameterError(f"{name} must be a whole number >= {low}, got {val!r}")
    if isinstance(lam, bool) or not isinstance(lam, (int, float)) or not 0 <= lam < float("inf"):
        raise ParameterError(f"lambda must be a number >= 0, got {lam!r}")
    if callable(optimizer):
        opt = optimizer
    elif optimizer in OPTIMIZERS:
        opt = OPTIMIZERS[optimizer]
    else:
        raise ParameterError(f"optimizer must be one of {sorted(OPTIMIZERS)} or a callable, got {optimizer!r}")
    rims = find_rims(surf_p, surf_n, region, h, 2 * h)
    if not isinstance(control, (int, np.integer)) and len(rims) > 1:
        raise ParameterError(f"the hole has {len(rims)} rims: give a control point count, not points")
    syn_p, syn_n, ctrl, fit_hist = [], [], [], []
    f_final = f_init = energy = 0.0
    folds_map = folds_normal = 0
    for ri, rim in enumerate(rims):
        q, n, inward = control_points(rim, control, h)
        step = rim.radius / (steps + 1)
        w = max(1.5 * step, 4 * h) if width is None else float(width)
        sp, sn = surf_p, surf_n
        ctrl.append([])
        for k in range(steps):
            if k == 0:
                fr = frame(q, n, inward, cKDTree(surf_p), surf_p, max(w, 4 * h))
            if k == 0 and s2 is not None:
                curve = paths(q, fr, s2[0])
            path = None if s2 is None else hermite(*curve, (k + 1) / steps)
            st = StretchStep(q, n, inward, fr, step, w, h, lam, m, (sp, sn), path)
            f0 = float(st.fitness(st.d0)[0])
            if optimize:
                init = st.population(population, seed + 7919 * k + 104729 * ri)
                best, fbest, hist = opt(st.fitness, init, st.bounds(), generations, seed + k + 1000 * ri)
                d = np.asarray(best).reshape(-1, 3)
                fbest = float(st.fitness(d.reshape(-1))[0])
                hist = [min(f0, x) for x in hist] if hist else [fbest]
            else:
                d, fbest, hist = st.d0, f0, [f0]
            fit_hist.append({"rim": ri, "step": k, "initial": f0, "best": hist})
            f_final += fbest
            f_init += f0
            fwd, x, nn, det = st.apply(d)
            energy += fwd.bending_energy()
            folds_map += int(np.count_nonzero(det <= 0))
            # keep mapped points that landed past the old contour
            _, j = cKDTree(q).query(x)
            past = np.sum((x - q[j]) * st.b[j], axis=1) > 0.25 * h
            past &= region(x) > -2 * h
            _, jd = cKDTree(d).query(x)         # ... and not beyond the new contour
            past &= np.sum((x - d[jd]) * st.b[jd], axis=1) < h
            flipped = past & (np.sum(nn * st.sheet_n, axis=1) < 0)
            folds_normal += int(np.count_nonzero(flipped))
            past &= ~flipped & (det > 0)          # a folded piece of the sheet is no data
            syn_p.append(x[past])
            syn_n.append(nn[past])
            ctrl[-1].append((q.copy(), d.copy()))
            say(f"blend rim {ri} step {k + 1}/{steps}: fitness {f0:.4g} -> {fbest:.4g}, "
                f"{int(past.sum())} synthetic points")
            # the new state: the contour at its destinations, normals carried by the map
            n = st.normals_at(d)
            inward = unit(tangent(inward, n))
            q = d
            sp = np.vstack([sp, x[past]])
            sn = np.vstack([sn, nn[past]])
    p = np.vstack(syn_p) if syn_p else np.zeros((0, 3))
    nrm = np.vstack(syn_n) if syn_n else np.zeros((0, 3))
    if len(p):
        # one layer: no synthetic point within 1.5 voxels of the data or of another one
        far = cKDTree(surf_p if s2 is None else np.vstack([surf_p, s2[0]])).query(p)[0] > 1.5 * h
        p, nrm = p[far], nrm[far]
        keep = poisson_subsample(p, 1.5 * h) if len(p) else np.zeros(0, dtype=np.int64)
        p, nrm = p[keep], nrm[keep]
        fitted = pca_normals(p, nrm, np.vstack([surf_p, p]))
        p, nrm = _consistent(p, fitted, nrm)
        p, nrm = _one_layer(p, nrm, surf_p if s2 is None else np.vstack([surf_p, s2[0]]),
                            surf_n if s2 is None else np.vstack([surf_n, s2[1]]), h)
    return BlendResult(p, nrm, ctrl, fit_hist, f_final, f_init, energy, folds_map, folds_normal,
                       sum(len(c) for c in ctrl),
                       {"rims": len(rims), "rim_perimeters": [r.perimeter for r in rims],
                        "rim_radii": [r.radius for r in rims]})
