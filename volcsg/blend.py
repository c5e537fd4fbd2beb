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
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from .errors import ParameterError
from .kernels.csrbf import poisson_subsample
from .spacemap import SpaceMap

LAMBDA = 1.0                   # weight of the (scaled) bending energy in the fitness
SPOT = 5                       # gluing spots are SPOT x SPOT samples


@dataclass
class Rim:
    """One closed rim loop: ordered polyline points, surface normals, into-hole directions."""
    points: np.ndarray
    normals: np.ndarray
    inward: np.ndarray
    perimeter: float
    centre: np.ndarray
    radius: float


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


def _unit(v):
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-300)


def _tangent(v, n):
    return v - np.sum(v * n, axis=-1, keepdims=True) * n


# -- rims --------------------------------------------------------------------------------

def find_rims(points, normals, region, h, margin, min_points=12, removed=None):
    """The closed loops of ``points`` (the surviving surface) that border ``region``.

    ``margin`` is how far outside the region the surviving points were cut; ``removed``
    (optional) are the surface points that were cut, which a rim point must touch (so a
    face that merely passes near the region is no rim).  Raises ParameterError when the
    region does not cut the surface (no rim).
    """
    near = region(points) > -(margin + 1.6 * h)
    if removed is not None and len(removed):
        near &= cKDTree(removed).query(points, distance_upper_bound=1.6 * h)[0] < 1.6 * h
    idx = np.flatnonzero(near)
    if len(idx) < min_points:
        raise ParameterError("the region does not cut the damaged surface: the hole has no rim "
                             "(is the drill outside the object, or entirely inside it?)")
    pts, nrm = points[idx], normals[idx]
    pairs = cKDTree(pts).query_pairs(3.0 * h, output_type="ndarray")
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(pts), len(pts)))
    ncomp, label = connected_components(g, directed=False)
    rims = []
    for c in range(ncomp):
        sel = label == c
        if sel.sum() < min_points:
            continue
        rims.append(_order_loop(pts[sel], nrm[sel], region, h))
    if not rims:
        raise ParameterError("the region does not cut the damaged surface: the hole has no rim")
    rims.sort(key=lambda r: -r.perimeter)
    return rims


def _order_loop(pts, nrm, region, h):
    centre = pts.mean(axis=0)
    axis = nrm.mean(axis=0)
    if np.linalg.norm(axis) < 0.3:           # no dominant normal: the loop's best-fit plane
        axis = np.linalg.svd(pts - centre, full_matrices=False)[2][-1]
    axis = _unit(axis)
    e1 = _unit(np.cross(axis, [1.0, 0, 0]) if abs(axis[0]) < 0.9 else np.cross(axis, [0, 1.0, 0]))
    e2 = np.cross(axis, e1)
    rel = pts - centre
    ang = np.arctan2(rel @ e2, rel @ e1)
    radius = float(np.median(np.hypot(rel @ e1, rel @ e2)))
    nbins = int(np.clip(2 * np.pi * radius / (1.5 * h), 12, 720))
    b = np.minimum(((ang + np.pi) / (2 * np.pi) * nbins).astype(np.int64), nbins - 1)
    cnt = np.bincount(b, minlength=nbins)
    ok = cnt > 0
    loop = np.stack([np.bincount(b, weights=pts[:, k], minlength=nbins) for k in range(3)], axis=1)[ok]
    ln = np.stack([np.bincount(b, weights=nrm[:, k], minlength=nbins) for k in range(3)], axis=1)[ok]
    loop /= cnt[ok][:, None]
    ln = _unit(ln)
    inward = _unit(_tangent(region.gradient(loop), ln))
    per = float(np.linalg.norm(np.roll(loop, -1, axis=0) - loop, axis=1).sum())
    return Rim(loop, ln, inward, per, centre, radius)


def _resample(rim, m):
    """``m`` points evenly spaced by arc length along the closed loop (with normals, inward)."""
    p = rim.points
    seg = np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.arange(m) * s[-1] / m
    j = np.minimum(np.searchsorted(s, t, side="right") - 1, len(p) - 1)
    u = ((t - s[j]) / np.maximum(seg[j], 1e-300))[:, None]
    k = (j + 1) % len(p)

    def lerp(a, unit=False):
        v = (1 - u) * a[j] + u * a[k]
        return _unit(v) if unit else v
    return lerp(p), lerp(rim.normals, True), lerp(rim.inward, True)


def control_points(rim, spec, h):
    """The rim's control points: ``spec`` an int ``M`` (evenly spaced) or an ``(M, 3)``
    array of user points snapped to the rim and ordered along it."""
    if isinstance(spec, (int, np.integer)) and not isinstance(spec, bool):
        m = int(spec)
        if m < 3:
            raise ParameterError(f"control_points must be at least 3, got {m}")
        most = int(rim.perimeter / (2.0 * h))
        if m > most:
            raise ParameterError(f"control_points = {m} is more than the rim allows: its perimeter "
                                 f"{rim.perimeter:.4g} holds at most {most} points two voxels apart "
                                 f"(voxel size {h:.4g})")
        return _resample(rim, m)
    q = np.asarray(spec, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != 3 or len(q) < 3 or not np.all(np.isfinite(q)):
        raise ParameterError(f"control_points must be a count or an (M >= 3, 3) array of points, got shape {q.shape}")
    _, first, counts = np.unique(np.round(q, 12), axis=0, return_index=True, return_counts=True)
    if np.any(counts > 1):
        i = int(first[np.argmax(counts > 1)])
        raise ParameterError(f"duplicate control point {q[i].tolist()} (index {i})")
    dense_p, dense_n, dense_i = _resample(rim, max(len(rim.points) * 4, 64))
    d, j = cKDTree(dense_p).query(q)
    far = d > max(6 * h, 0.1 * rim.radius)
    if far.any():
        i = int(np.argmax(far))
        raise ParameterError(f"control point {q[i].tolist()} (index {i}) is {d[i]:.4g} from the rim "
                             "of the hole: control points must lie on it")
    if len(np.unique(j)) < len(j):
        raise ParameterError("two control points fall on the same place of the rim: give distinct ones")
    order = np.argsort(j)
    return dense_p[j[order]], dense_n[j[order]], dense_i[j[order]]


# -- optimisers -----------------------------------------------------------------------------

def differential_evolution(fitness, init, bounds, generations, seed):
    """scipy's differential_evolution from the given population (vectorised)."""
    from scipy.optimize import differential_evolution as de

    history = []

    def cb(intermediate_result):
        history.append(float(intermediate_result.fun))

    res = de(lambda x: fitness(x.T), bounds=list(zip(bounds[0], bounds[1])), init=init,
             maxiter=int(generations), seed=int(seed), polish=False, tol=0.0, atol=0.0,
             vectorized=True, updating="deferred", callback=cb)
    return res.x, float(res.fun), history


def genetic(fitness, init, bounds, generations, seed, elite=2, tournament=3, alpha=0.3, sigma=0.1):
    """A plain real-coded genetic algorithm: tournament selection, BLX-alpha crossover,
    Gaussian mutation (``sigma`` of the bound width, one gene in ten), ``elite`` kept."""
    rng = np.random.default_rng(seed)
    lo, hi = bounds
    pop = np.array(init, dtype=np.float64)
    f = fitness(pop)
    history = []
    for _ in range(int(generations)):
        order = np.argsort(f)
        kids = [pop[order[:elite]]]
        n = len(pop) - elite
        pick = rng.integers(0, len(pop), size=(2, n, tournament))
        a = pop[pick[0][np.arange(n), np.argmin(f[pick[0]], axis=1)]]
        b = pop[pick[1][np.arange(n), np.argmin(f[pick[1]], axis=1)]]
        u = rng.uniform(-alpha, 1 + alpha, size=a.shape)
        child = a + u * (b - a)
        mut = rng.random(child.shape) < 0.1
        child = child + mut * rng.normal(0.0, sigma, child.shape) * (hi - lo)
        kids.append(np.clip(child, lo, hi))
        pop = np.vstack(kids)
        f = np.concatenate([f[order[:elite]], fitness(pop[elite:])])
        history.append(float(f.min()))
    i = int(np.argmin(f))
    return pop[i], float(f[i]), history


OPTIMIZERS = {"differential_evolution": differential_evolution, "genetic": genetic}


# -- the blend ------------------------------------------------------------------------------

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


def _pca_normals(p, hint, cloud, k=16):
    """Normals of the points ``p`` from their ``k`` neighbours in ``cloud`` (local PCA),
    turned to agree with ``hint`` (the normals the map carried): positions and normals
    that disagree make the field bulge."""
    if len(p) == 0:
        return hint
    _, j = cKDTree(cloud).query(p, k=min(k, len(cloud)))
    nb = cloud[j] - cloud[j].mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", nb, nb)
    n = np.linalg.eigh(cov)[1][:, :, 0]
    n[np.sum(n * hint, axis=1) < 0] *= -1.0
    return n


def _consistent(p, nrm, hint, cos=0.5):
    """Keep the points whose fitted normal agrees with the mapped one (within 60 degrees)."""
    ok = np.sum(nrm * hint, axis=1) > cos
    return p[ok], nrm[ok]


def _quadrics(q, n, tau, v, tree, pts, radius):
    """Least-squares quadric ``z = Q(x, y)`` of the surface around each control point, in
    its frame (tau along the rim, v into the hole, n the normal)."""
    coef = np.zeros((len(q), 6))
    for i in range(len(q)):
        nb = tree.query_ball_point(q[i], radius)
        rel = pts[nb] - q[i]
        x, y, z = rel @ tau[i], rel @ v[i], rel @ n[i]
        out = y <= 0.5 * radius / 4              # the existing surface: behind the contour
        x, y, z = x[out], y[out], z[out]
        if len(x) < 6:
            continue
        a = np.stack([np.ones_like(x), x, y, x * x, x * y, y * y], axis=1)
        coef[i] = np.linalg.lstsq(a, z, rcond=None)[0]
    return coef


def _frame(q, n, inward, tree, pts, radius):
    """Each control point's frame (tau along the rim, v into the hole, n) and quadric."""
    tau = _unit(_tangent(np.roll(q, -1, axis=0) - np.roll(q, 1, axis=0), n))
    v = _unit(np.cross(n, tau))
    v[np.sum(v * inward, axis=1) < 0] *= -1.0
    tau = _unit(np.cross(v, n))
    return q.copy(), tau, v, n.copy(), _quadrics(q, n, tau, v, tree, pts, radius)


def _paths(q, frame, s2_points):
    """Each control point's path to ``s2``: a cubic Hermite curve that leaves the rim
    along the surface (tangent to its quadric, towards the target) and reaches the
    nearest point of ``s2``'s outward surface along the chord."""
    _, j = cKDTree(s2_points).query(q)
    target = s2_points[j]
    q0, tau0, v0, n0, c0 = frame
    chord = target - q
    length = np.linalg.norm(chord, axis=1, keepdims=True)
    fl = _unit(_tangent(chord, n0))
    slope = c0[:, 1] * np.sum(fl * tau0, axis=1) + c0[:, 2] * np.sum(fl * v0, axis=1)
    t0 = length * _unit(fl + slope[:, None] * n0)
    t1 = length * _unit(chord)
    return q.copy(), target, t0, t1


def _hermite(p0, p1, t0, t1, t):
    return ((2 * t ** 3 - 3 * t ** 2 + 1) * p0 + (t ** 3 - 2 * t ** 2 + t) * t0
            + (-2 * t ** 3 + 3 * t ** 2) * p1 + (t ** 3 - t ** 2) * t1)


def _qz(coef, x, y):
    return (coef[..., 0] + coef[..., 1] * x + coef[..., 2] * y + coef[..., 3] * x * x
            + coef[..., 4] * x * y + coef[..., 5] * y * y)


class _Step:
    """One stretching step's fixed geometry; ``fitness(creatures)`` is vectorised.

    Each control point keeps the frame and quadric of the real surface where it started
    on the rim (``frame``): its path across the hole, the rings of the sheet behind it
    and its gluing spot all lie on that quadric, so the surface's own curvature carries
    on across the hole, and later steps are not fitted to synthetic points.

    Nodes of the spline: the contour's control points (their destinations are the
    creature), ``RINGS`` intermediate rings behind them, a fixed ring at ``width`` (the
    sheet's boundary condition) and two fixed anchors on the axis.  A ring node a
    fraction ``phi`` of the width behind the contour moves along the quadric by
    ``(1 - phi)`` of the step, plus
    ``(1 - phi)`` of the creature's deviation from the initial destinations: the sheet
    slides over the surface, and the map stays linear in the creature.
    """

    RINGS = 2

    def __init__(self, q, n, inward, frame, step, width, h, lam, m, sheet, path=None):
        M = len(q)
        self.q, self.lam, self.M = q, lam, M
        q0, tau0, v0, n0, c0 = frame
        self.frame = frame

        def local(p):
            rel = p - q0
            return np.sum(rel * tau0, axis=1), np.sum(rel * v0, axis=1)

        def onq(ux, uy):
            z = _qz(c0, ux, uy) - c0[:, 0]
            return q0 + ux[:, None] * tau0 + uy[:, None] * v0 + z[:, None] * n0

        def grad_n(ux, uy):
            qx = c0[:, 1] + 2 * c0[:, 3] * ux + c0[:, 4] * uy
            qy = c0[:, 2] + c0[:, 4] * ux + 2 * c0[:, 5] * uy
            return _unit(n0 - qx[:, None] * tau0 - qy[:, None] * v0)

        self._local, self._grad_n = local, grad_n
        xq, yq = local(q)
        n = grad_n(xq, yq)
        e1 = _unit(np.roll(q, 1, axis=0) - q)
        e2 = _unit(np.roll(q, -1, axis=0) - q)
        b = e1 + e2
        straight = np.linalg.norm(b, axis=1) < 0.1
        b[straight] = inward[straight]
        b = _unit(_tangent(b, n))
        b[np.sum(b * inward, axis=1) < 0] *= -1.0            # into the hole
        s = np.full(M, float(step))
        if path is not None:                    # heading for s2 along the planned path
            b = _unit(_tangent(path - q, n))
            s = np.maximum(np.linalg.norm(_tangent(path - q, n), axis=1), 0.5 * h)
        self.b, self.s = b, s
        # b in the frame's tangent coordinates
        bl = _unit(np.stack([np.sum(b * tau0, axis=1), np.sum(b * v0, axis=1)], axis=1))

        def along(t):                           # t along b from q (t < 0: behind), on the quadric
            return onq(xq + t * bl[:, 0], yq + t * bl[:, 1])

        self.d0 = along(s) if path is None else path.copy()
        self.towards_s2 = path is not None
        nodes, h0, prop = [q], [self.d0 - q], [np.ones(M)]
        for k in range(1, self.RINGS + 2):
            phi = k / (self.RINGS + 1)
            p0 = along(-phi * width * np.ones(M))
            nodes.append(p0)
            h0.append(along(-phi * width + (1 - phi) * s) - p0 if phi < 1 else np.zeros((M, 3)))
            prop.append(np.full(M, 1 - phi))
        # two fixed anchors on the contour's axis, well above and below it: the nodes of
        # a flat sheet are coplanar, which leaves the linear part of the spline undefined
        c, ax = q.mean(axis=0), _unit(n.mean(axis=0))
        reach = 2.0 * float(np.linalg.norm(q - c, axis=1).max()) + width
        nodes.append(np.array([c + reach * ax, c - reach * ax]))
        h0.append(np.zeros((2, 3)))
        prop.append(np.zeros(2))
        self.nodes = np.vstack(nodes)
        self.h0 = np.vstack(h0)
        self.prop = np.concatenate(prop)                        # (Nn,) share of the deviation
        self.base = SpaceMap(self.nodes, self.nodes, m=m)       # the identity; linear in h
        self.energy = self.base.energy_matrix
        # the sheet: surface points within `width` of the contour (densified), behind it
        sp, sn = sheet
        dense = np.vstack([(1 - t) * q + t * np.roll(q, -1, axis=0) for t in np.linspace(0, 1, 8, endpoint=False)])
        dd, _ = cKDTree(dense).query(sp, distance_upper_bound=width)
        pick = np.flatnonzero(np.isfinite(dd))
        self.sheet_p, self.sheet_n = sp[pick], sn[pick]
        # gluing spots: SPOT x SPOT samples on the quadric, along the contour and behind it
        tang = _unit(_tangent(np.roll(q, -1, axis=0) - np.roll(q, 1, axis=0), n))
        tl = np.stack([np.sum(tang * tau0, axis=1), np.sum(tang * v0, axis=1)], axis=1)
        edge = np.linalg.norm(np.roll(q, -1, axis=0) - q, axis=1)
        du = np.minimum(edge / SPOT, width / (SPOT - 1))
        gu = (np.arange(SPOT) - SPOT // 2).astype(float)
        gv = np.arange(SPOT) * width / SPOT
        ux = xq[:, None, None] + du[:, None, None] * gu[None, :, None] * tl[:, None, None, 0] \
            - gv[None, None, :] * bl[:, None, None, 0]
        uy = yq[:, None, None] + du[:, None, None] * gu[None, :, None] * tl[:, None, None, 1] \
            - gv[None, None, :] * bl[:, None, None, 1]
        own = np.repeat(np.arange(M), SPOT * SPOT)
        ux, uy = ux.reshape(-1), uy.reshape(-1)
        z = _qz(c0[own], ux, uy) - c0[own, 0]
        self.spot = q0[own] + ux[:, None] * tau0[own] + uy[:, None] * v0[own] + z[:, None] * n0[own]
        self.spot_owner = own
        g = self.base.influence(self.spot)                      # (K, Nn)
        self.spot0 = self.spot + g @ self.h0
        # node j (block r, control point i = j mod M) deviates by prop_j times creature i's
        self.g_dev = (g[:, :-2] * self.prop[None, :-2]).reshape(len(g), -1, M).sum(axis=1)
        # lambda weighs the bending energy against the residuals at the initial creature:
        # the raw energy's scale depends on the node spacing (units of length^(3-2m)+2)
        r0, e0 = self.terms(self.d0)
        floor = 0.01 * h * len(self.spot)
        self.escale = max(float(r0[0]), floor) / max(float(e0[0]), 1e-300)

    def heights(self, creatures):
        """Node displacements ``(S, Nn, 3)`` for creatures ``(S, 3M)``."""
        dev = np.atleast_2d(creatures).reshape(-1, self.M, 3) - self.d0[None]
        reps = (len(self.nodes) - 2) // self.M
        dev = np.concatenate([np.tile(dev, (1, reps, 1)), np.zeros((len(dev), 2, 3))], axis=1)
        return self.h0[None] + self.prop[None, :, None] * dev

    def normals_at(self, d):
        """Surface normals at destinations ``d`` from the control points' quadrics."""
        return self._grad_n(*self._local(d))

    def bounds(self, spread=0.1):
        r = spread * np.repeat(self.s, 3)
        x0 = self.d0.reshape(-1)
        return x0 - r, x0 + r

    def population(self, size, seed, spread=0.04):
        lo, hi = self.bounds()
        rng = np.random.default_rng(seed)
        x0 = self.d0.reshape(-1)
        pop = x0 + rng.normal(0.0, spread, (size, len(x0))) * np.repeat(self.s, 3)
        pop[0] = x0
        return np.clip(pop, lo, hi)

    def terms(self, creatures):
        c = np.atleast_2d(creatures).reshape(-1, self.M, 3)
        dev = c - self.d0[None]                                 # (S, M, 3)
        mapped = self.spot0[None] + np.einsum("km,smc->skc", self.g_dev, dev)
        q0, tau0, v0, n0, c0 = self.frame
        o = self.spot_owner
        rel = mapped - q0[o][None]
        x = np.einsum("skc,kc->sk", rel, tau0[o])
        y = np.einsum("skc,kc->sk", rel, v0[o])
        z = np.einsum("skc,kc->sk", rel, n0[o])
        r = np.abs(z - (_qz(c0[o][None], x, y) - c0[o][None, :, 0]))
        if self.towards_s2:                 # the path, not the quadric, models the hole:
            r = r * (y < 0)                 # only the glue onto the real surface counts
        resid = r.sum(axis=1)
        hh = self.heights(c)
        energy = np.einsum("snc,nk,skc->s", hh, self.energy, hh)
        return resid, energy

    def fitness(self, creatures):
        r, e = self.terms(creatures)
        return r + self.lam * self.escale * e

    def apply(self, d):
        """Map the sheet with destinations ``d``: the forward map, its Jacobians."""
        hh = self.heights(d.reshape(1, -1))[0]
        fwd = SpaceMap(self.nodes + hh, self.nodes, m=self.base.m)
        x = fwd.inverse(self.sheet_p)
        jac = fwd.jacobian(self.sheet_p)
        det = np.linalg.det(jac)
        nn = np.einsum("nij,ni->nj", np.linalg.inv(jac), self.sheet_n)   # J^-T n
        nn = _unit(nn)
        return fwd, x, nn, det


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
                frame = _frame(q, n, inward, cKDTree(surf_p), surf_p, max(w, 4 * h))
            if k == 0 and s2 is not None:
                curve = _paths(q, frame, s2[0])
            path = None if s2 is None else _hermite(*curve, (k + 1) / steps)
            st = _Step(q, n, inward, frame, step, w, h, lam, m, (sp, sn), path)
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
            inward = _unit(_tangent(inward, n))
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
        fitted = _pca_normals(p, nrm, np.vstack([surf_p, p]))
        p, nrm = _consistent(p, fitted, nrm)
        p, nrm = _one_layer(p, nrm, surf_p if s2 is None else np.vstack([surf_p, s2[0]]),
                            surf_n if s2 is None else np.vstack([surf_n, s2[1]]), h)
    return BlendResult(p, nrm, ctrl, fit_hist, f_final, f_init, energy, folds_map, folds_normal,
                       sum(len(c) for c in ctrl),
                       {"rims": len(rims), "rim_perimeters": [r.perimeter for r in rims],
                        "rim_radii": [r.radius for r in rims]})
