"""RBF fields: scattered surface points to an implicit volume (a Shape, f > 0 inside).

``fit(points, *, normals=None, ...)`` builds a **multi-level compactly supported RBF**
field in the manner of Ohtake, Belyaev and Seidel's hierarchical CSRBF (2003): a
negative constant base ``f_0 = -beta`` (outside), then levels ``l = 0..L-1`` with
supports ``rho_l`` shrinking by ``level_ratio`` down to the finest support; level
``l`` interpolates the residual of the sum of the levels above it at a Poisson-disk
subsample of the points (no two closer than ``0.3 rho_l``: the minimum separation is
what keeps the systems well conditioned, ~40-60 CG iterations per level; random
near-duplicates took 2000+).  Each level's constraints are the subsample's surface
points (value 0) and off-surface points along the normals (Carr et al. 2001; Turk
and O'Brien 2002): ``p - eps n`` inside with value ``+eps``, ``p + eps n`` outside
with ``-eps``, ``eps = rho_l / 3``, halved where another data point lies closer.

Why levels: a bare CSRBF is zero beyond its supports, so a hole wider than the
support stays open (the paper's Figure 1).  The coarsest support is 4x the object's
median inner radius and at least half the widest gap found among the points
(boundary rims, by the angle criterion), so supports from a hole's rim meet in its
middle; if the caller fixes ``support`` and ``levels`` so that a gap cannot be
bridged, :class:`GapWarning` says so with both sizes.

Outside the bounds (the centres' box grown by the coarsest support) every kernel is
zero and ``f = -beta < 0``, which the interval arithmetic (and so the sparse
sampler) uses as a proof.

``method="global"`` is the paper's "naive RBF": one polyharmonic spline through
all constraints with its linear polynomial (the system scipy's ``RBFInterpolator``
solves, solved on the null space of the polynomial's side conditions by Cholesky and
conjugate gradients, and evaluated by a numba kernel); it
needs O(N^2) memory and O(N^3) time and is refused above ``GLOBAL_MAX``.

Linear systems: the sparse SPD matrix is assembled straight from the cell table
(numba, rows in spatial order) and solved by conjugate gradients with a Jacobi
preconditioner (a direct sparse solver took 215 s at 300k constraints here).
"""
from __future__ import annotations

import time
import warnings
from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.sparse.linalg import cg
from scipy.spatial import cKDTree
from numpy.typing import ArrayLike

from ..errors import ParameterError, VolcsgError
from ..shapes.base import Shape, as_points, inside_box
from .kernels import (KERNELS, CellTable, add_block_sum, add_taylor, coordinate_columns, global_interval,
                      global_matrix, global_matvec, global_projected, global_sum, kernel_matrix, phi,
                      poisson_subsample)
from .points import estimate_normals, spacing


DENSE_MAX = 1200            # levels up to this many constraints by dense Cholesky; CG (1e-8) beyond it
GLOBAL_MAX = 12000          # constraints; a dense 20k solve took 47 s / 3.1 GiB, 30k crashed
POLYHARMONIC = {"polyharmonic1": "linear", "polyharmonic3": "cubic"}


class GapWarning(UserWarning):
    """The support radius cannot bridge a gap in the data: the fill there is garbage."""


class FitError(VolcsgError, ValueError):
    """Points cannot be fitted (too few, degenerate, mismatched normals...)."""


# -- input checks and normals ------------------------------------------------------------

def _check_points(points, normals, values):
    try:
        p = as_points(points)
    except ParameterError as e:
        raise FitError(str(e)) from None
    if not np.all(np.isfinite(p)):
        bad = int(np.count_nonzero(~np.all(np.isfinite(p), axis=1)))
        raise FitError(f"points hold {bad} row(s) with NaN or infinite coordinates")
    if len(p) < 10:
        raise FitError(f"need at least 10 points to fit a surface, got {len(p)}")
    rank = np.linalg.matrix_rank(p - p.mean(axis=0), tol=1e-9 * max(np.ptp(p, axis=0).max(), 1e-300))
    if rank < 2:
        raise FitError("all points are collinear (or coincide): they do not describe a surface")
    n = None
    if normals is not None:
        n = np.asarray(normals, dtype=np.float64)
        if n.shape != p.shape:
            raise FitError(f"normals must match points: got {n.shape} for {p.shape} points")
        if not np.all(np.isfinite(n)):
            raise FitError("normals hold NaN or infinite values")
        length = np.linalg.norm(n, axis=1)
        if np.any(length == 0):
            raise FitError(f"{int(np.count_nonzero(length == 0))} normal(s) are zero vectors")
        n = n / length[:, None]
    v = None
    if values is not None:
        v = np.asarray(values, dtype=np.float64).reshape(-1)
        if v.shape != (len(p),):
            raise FitError(f"values must have one entry per point: got {v.shape[0]} for {len(p)} points")
        if not np.all(np.isfinite(v)):
            raise FitError("values hold NaN or infinite entries")
    return p, n, v


def inner_radius(points, normals, n=300, steps=12, seed=0):
    """Median radius of the largest inside ball touching the surface at a point (the
    distance to the medial axis, by bisection along -normal), over ``n`` points.

    Computed on a Poisson-disk thinning of the points (spacing 1/60 of the extent): a
    coarse estimate is all the level choice needs, and from deep inside a round object
    every point is nearly equidistant, the worst case for a k-d tree query.

    Parameters
    ----------
    points : (N, 3) ndarray
        Surface points, world units.
    normals : (N, 3) ndarray
        Their outward unit normals.
    n : int
        How many (thinned) points to measure at, picked at random.
    steps : int
        Bisection steps per point.
    seed : int
        Seed of the pick.

    Returns
    -------
    float
        The median inner radius, world units.
    """
    ext = float(np.ptp(points, axis=0).max())
    keep = poisson_subsample(points, ext / 60.0)
    pts, nrm_all = points[keep], normals[keep]
    tree = cKDTree(pts)
    rng = np.random.default_rng(seed)
    pick = rng.choice(len(pts), size=min(n, len(pts)), replace=False)
    p, nrm = pts[pick], nrm_all[pick]
    lo = np.zeros(len(p))
    hi = np.full(len(p), ext)
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        # no point beyond the largest mid can decide `ok`: the search stops there (inf)
        d, _ = tree.query(p - mid[:, None] * nrm, distance_upper_bound=1.0001 * float(mid.max()), workers=-1)
        ok = d >= 0.999 * mid              # the ball of radius mid holds no other point
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    return float(np.median(lo))


def gaps(points, normals, h=None, k=16):
    """Diameters of the rims of holes among surface points (largest first).

    A point is on a rim when the largest angle between its neighbours, projected on
    its tangent plane, exceeds 120 degrees; rim points closer than ``4 h`` (``h`` the
    point spacing) form one rim, whose diameter is its box diagonal.

    Parameters
    ----------
    points : (N, 3) ndarray
        Surface points, world units.
    normals : (N, 3) ndarray
        Their unit normals.
    h : float, optional
        The point spacing, world units; default the median nearest-neighbour distance.
    k : int
        Neighbours per point for the angle criterion.

    Returns
    -------
    list of float
        The rims' diameters, world units, largest first; empty when fewer than three
        points are on rims.
    """
    from scipy.sparse.csgraph import connected_components

    h = spacing(points) if h is None else h
    k = min(k, len(points) - 1)
    _, idx = cKDTree(points).query(points, k=k + 1, workers=-1)
    d = points[idx[:, 1:]] - points[:, None, :]
    n = normals
    a = np.cross(n, np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]]))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b = np.cross(n, a)
    ang = np.sort(np.arctan2(np.einsum("nkj,nj->nk", d, b), np.einsum("nkj,nj->nk", d, a)), axis=1)
    gap = np.max(np.diff(np.concatenate([ang, ang[:, :1] + 2 * np.pi], axis=1), axis=1), axis=1)
    rim = np.flatnonzero(gap > np.radians(120))
    if len(rim) < 3:
        return []
    pairs = cKDTree(points[rim]).query_pairs(4 * h, output_type="ndarray")
    g = sparse.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(rim),) * 2)
    ncomp, labels = connected_components(g, directed=False)
    sizes = []
    for c in range(ncomp):
        members = points[rim[labels == c]]
        if len(members) >= 3:
            sizes.append(float(np.linalg.norm(np.ptp(members, axis=0))))
    return sorted(sizes, reverse=True)


# -- the multi-level CSRBF field -----------------------------------------------------------

def _offsets(points, normals, eps, tree):
    """Off-surface points ``p -+ eps n`` (inside, outside) with their ``eps``; eps is
    halved (up to 4 times) where another data point is closer than eps, else dropped."""
    out_p, out_v = [], []
    for sign in (-1.0, 1.0):                  # -1: inside (value +eps), +1: outside (value -eps)
        e = np.full(len(points), eps)
        keep = np.zeros(len(points), dtype=bool)
        q = points + sign * e[:, None] * normals
        for _ in range(5):
            d, _ = tree.query(q, distance_upper_bound=float(e.max()), workers=-1)
            ok = d >= 0.99 * e
            keep |= ok
            if ok.all():
                break
            e = np.where(ok, e, e / 2)
            q = np.where(ok[:, None], q, points + sign * e[:, None] * normals)
        out_p.append(q[keep])
        out_v.append(-sign * e[keep])
    return np.vstack(out_p), np.concatenate(out_v)


def assemble_reference(centers, rho, kernel, ridge):
    """The level's kernel matrix through a KD-tree pair list (the tests' reference).

    Parameters
    ----------
    centers : (N, 3) ndarray
        The level's centres, world units.
    rho : float
        Its support radius, world units.
    kernel : str
        A name in :data:`volcsg.fields.kernels.KERNELS`.
    ridge : float
        Added to the diagonal.

    Returns
    -------
    scipy.sparse.csr_matrix
        The symmetric ``(N, N)`` matrix ``phi(|c_i - c_j| / rho) + ridge * I``.
    """
    pairs = cKDTree(centers).query_pairs(rho, output_type="ndarray")
    d = np.linalg.norm(centers[pairs[:, 0]] - centers[pairs[:, 1]], axis=1)
    v = phi(kernel, d / rho)
    n = len(centers)
    rows = np.concatenate([pairs[:, 0], pairs[:, 1], np.arange(n)])
    cols = np.concatenate([pairs[:, 1], pairs[:, 0], np.arange(n)])
    vals = np.concatenate([v, v, np.full(n, phi(kernel, 0.0) + ridge)])
    return sparse.csr_matrix((vals, (rows, cols)), shape=(n, n))


def solve_spd(a, b, tol=1e-8, maxiter=2000):
    """Solve the SPD system ``a x = b`` by CG with a Jacobi preconditioner.

    Parameters
    ----------
    a : (N, N) sparse matrix
        Symmetric positive definite.
    b : (N,) ndarray
        The right-hand side.
    tol : float
        Relative residual at which CG stops.
    maxiter : int
        The most CG iterations.

    Returns
    -------
    x : (N,) ndarray
        The solution.
    iterations : int
        CG iterations run.
    residual : float
        ``|a x - b| / |b|``.

    Raises
    ------
    FitError
        CG did not converge and the relative residual is above 1e-3.
    """
    diag = a.diagonal()
    m = sparse.diags(1.0 / diag)
    it = [0]

    def count(_):
        it[0] += 1
    x, info = cg(a, b, rtol=tol, maxiter=maxiter, M=m, callback=count)
    res = float(np.linalg.norm(a @ x - b) / max(np.linalg.norm(b), 1e-300))
    if info > 0 and res > 1e-3:
        raise FitError(f"conjugate gradients did not converge in {maxiter} iterations "
                       f"(relative residual {res:.2e}); try a smaller support")
    return x, it[0], res


class Level:
    """One CSRBF level: centres, weights, support ``rho``, kernel.

    Parameters
    ----------
    centers : (N, 3) ndarray
        The centres, world units.
    weights : (N,) ndarray
        Their weights (in the centres' order).
    rho : float
        The support radius, world units.
    kernel : str
        A name in :data:`volcsg.fields.kernels.KERNELS`.
    """

    def __init__(self, centers, weights, rho, kernel):
        self.rho, self.kernel, self.kind = float(rho), kernel, KERNELS[kernel]
        self.table = CellTable(centers, weights, rho)
        self.n = len(centers)

    @property
    def centers(self):
        """``(N, 3)`` ndarray: the centres, in the cell table's order."""
        return self.table.centers

    @property
    def weights(self):
        """``(N,)`` ndarray: the weights, in the cell table's order."""
        return self.table.weights

    def add(self, points, out, groups=None):
        """Add the level's sum at ``points (P, 3)`` to ``out (P,)`` in place.

        Parameters
        ----------
        points : (P, 3) ndarray
            Query points, world units.
        out : (P,) ndarray of float64
            Accumulates ``sum_j w_j phi(|p - c_j| / rho)``.
        groups : dict, optional
            The points' groupings, shared with the other levels of one evaluation (see
            :func:`volcsg.fields.kernels.add_block_sum`).
        """
        add_block_sum(self.table, points, out, self.kind, groups)


class RBFField(Shape):
    """A fitted multi-level CSRBF field, ``f = -beta + sum_l sum_j w_lj phi(|x - c_lj| / rho_l)``,
    or with a ``base`` (a :class:`GlobalRBFField`) ``f = base(x) + sum_l ...``.

    Parameters
    ----------
    levels : list of Level
        Coarsest first.
    beta : float
        The field's value far outside is ``-beta`` (without a base).
    report : dict
        The fit's figures (see :func:`fit`).
    base : GlobalRBFField, optional
        The global spline under the levels (``fit(base=)``); its intervals join theirs.

    Attributes
    ----------
    levels, beta, report, base
        As given; the bounds are the centres' box grown by each level's support (and
        the base's box).
    """

    def __init__(self, levels, beta, report, base=None):
        self.levels, self.beta, self.report, self.base = levels, float(beta), report, base
        lo = np.min([lv.centers.min(axis=0) - lv.rho for lv in levels], axis=0)
        hi = np.max([lv.centers.max(axis=0) + lv.rho for lv in levels], axis=0)
        if base is not None:
            lo, hi = np.minimum(lo, base.bounds[0]), np.maximum(hi, base.bounds[1])
        super().__init__((lo, hi))

    def _eval(self, p):
        out = np.full(len(p), -self.beta) if self.base is None else self.base._eval(p)
        groups = {}                  # the points' groupings by cell edge, shared by the levels
        for lv in self.levels:
            lv.add(p, out, groups)
        return out

    def _interval(self, lo, hi):
        """Proven bounds over boxes.  Levels whose support is wide against the box use a
        Taylor bound at the box centre: the value and gradient, then the tighter of two
        remainders — the Hessian bounded by ``sum |w| K2 / rho^2`` (second order), or the
        exact Hessian at the centre plus its Lipschitz bound ``sum |w| K3 / rho^3``
        (third order, far tighter where the box is small against the support).  The
        levels' large weights cancel in the value, gradient and Hessian but not in a
        per-term bound.  Narrow levels use per-term bounds."""
        c = 0.5 * (lo + hi)
        half = np.maximum(hi - c, c - lo)      # from the rounded centre: the box stays covered
        r = np.linalg.norm(half, axis=1)
        if self.base is None:
            flo = np.full(len(lo), -self.beta)
            fhi = np.full(len(lo), -self.beta)
        else:
            flo, fhi = self.base._interval(lo, hi)
        val = np.zeros(len(lo))
        grad = np.zeros((len(lo), 3))
        hess = np.zeros((len(lo), 6))
        rem2 = np.zeros(len(lo))
        rem3 = np.zeros(len(lo))
        groups = {}                  # the box centres' groupings, shared by the levels
        for lv in self.levels:
            if np.median(r) < 0.5 * lv.rho:
                h2, h3 = add_taylor(lv.table, lv.kind, c, r, val, grad, hess, groups)
                rem2 += 0.5 * h2 * r * r
                rem3 += h3 * r ** 3 / 6.0
            else:
                lv.table.add_interval(lo, hi, flo, fhi, lv.kind, groups)
        lin = np.einsum("ij,ij->i", np.abs(grad), half)   # max of grad . (p - c) over the box
        a = np.abs(hess)
        quad = 0.5 * (a[:, 0] * half[:, 0] ** 2 + a[:, 1] * half[:, 1] ** 2 + a[:, 2] * half[:, 2] ** 2
                      + 2 * (a[:, 3] * half[:, 0] * half[:, 1] + a[:, 4] * half[:, 0] * half[:, 2]
                             + a[:, 5] * half[:, 1] * half[:, 2]))      # max |d.H.d| / 2 over the box
        spread = lin + np.minimum(rem2, quad + rem3)
        return flo + val - spread, fhi + val + spread


class GlobalRBFField(Shape):
    """The naive global polyharmonic spline ``sum_j w_j phi(|x - c_j|) + p(x)``
    (``phi(r) = -r`` or ``r^3``, ``p`` linear), intersected with the constraints' box
    grown by 10 % so that it is bounded.  For ``phi = -r`` its intervals (the value and
    gradient at a box's centre and a curvature bound, within the Lipschitz bound of the
    constant ``sum |w| + |grad p|``) make the sparse sampler's skipping a proof.
    Evaluated by a numba kernel (every point against every centre, read as coordinate
    columns).

    Parameters
    ----------
    centers : (N, 3) ndarray
        The constraints' points.
    weights : (N,) ndarray
    poly : (4,) ndarray
        ``p(x) = poly[0] + sum_k poly[k + 1] (x_k - shift_k) / scale_k``.
    shift, scale : (3,) ndarray
    cubic : bool
        ``phi(r) = r^3`` instead of ``-r``.
    box : tuple of (3,) ndarray
        ``(lo, hi)``, world units: the field is cut to it.
    report : dict
        The fit's figures.
    """

    def __init__(self, centers, weights, poly, shift, scale, cubic, box, report):
        self.centers, self.weights, self.poly = centers, weights, poly
        self.shift, self.scale, self.cubic, self.report = shift, scale, cubic, report
        self.lipschitz = None if cubic else float(np.abs(weights).sum() + np.linalg.norm(poly[1:] / scale))
        super().__init__(box)

    def _cols(self):
        cols = self.__dict__.get("_columns")
        if cols is None:                  # the centres' coordinate columns, for the vectorised sums
            cols = self._columns = coordinate_columns(self.centers)
        return cols

    def _eval(self, p):
        f = global_sum(p, self.centers, self.weights, self.cubic, self.shift, self.scale, self.poly, self._cols())
        return np.minimum(f, inside_box(p, *self._bounds))

    def _interval(self, lo, hi):
        """Proven bounds over boxes: for ``phi = -r`` the value and gradient at the box
        centre, a per-centre bound on the curvature for the near centres and the far ones'
        summed Hessian (:func:`volcsg.fields.kernels.global_interval`), never wider than
        the Lipschitz bound ``f(c) -+ L r``; met with the box's own field.  On the molar's
        naive restoration the far centres' Hessian cut the points the sampler evaluates
        on this field from 440k to 314k (the same mesh, bit for bit).  For ``r^3`` (no
        Lipschitz constant) unbounded."""
        if self.cubic:
            return super()._interval(lo, hi)
        flo, fhi = global_interval(lo, hi, self.centers, self.weights, self.shift, self.scale, self.poly,
                                   self._cols(), self.lipschitz)
        # the box field min_k min(p_k - lo_k, hi_k - p_k): its least value is at a corner, and
        # per axis the most is at the middle of the bounds clamped to the box
        blo, bhi = self._bounds
        low = np.min(np.minimum(lo - blo, bhi - hi), axis=1)
        mid = np.clip(0.5 * (blo + bhi), lo, hi)
        high = np.min(np.minimum(mid - blo, bhi - mid), axis=1)
        return np.minimum(flo, low), np.minimum(fhi, high)

    def __getstate__(self):
        state = dict(self.__dict__)
        state.pop("_columns", None)       # rebuilt where it is used
        return state


def _global_scaling(pts):
    """The polynomial's centring and scaling: ``p(x)`` is linear in ``(x - shift) / scale``."""
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    return 0.5 * (lo + hi), np.maximum(0.5 * (hi - lo), 1e-300)


def _solve_global_lu(pts, vals, cubic):
    """Weights and the linear polynomial of the polyharmonic spline through ``pts``:
    the saddle-point system ``[[A, P], [P^T, 0]]`` (``A_ij = phi(|x_i - x_j|)``, ``P``
    the scaled linear monomials), symmetric indefinite, filled by a numba kernel and
    solved by LU (LAPACK ``gesv``; OpenBLAS's ``sysv`` took 4x longer here).  The same
    system as scipy's ``RBFInterpolator(kernel="linear" or "cubic", degree=1)``.  What
    :func:`_solve_global` falls back on (and the tests' reference)."""
    from scipy.linalg.lapack import dgesv

    shift, scale = _global_scaling(pts)
    n = len(pts)
    m = np.zeros((n + 4, n + 4), order="F")     # symmetric: the Fortran order LAPACK wants, no copy
    global_matrix(pts, cubic, m)
    m[:n, n] = m[n, :n] = 1.0
    m[:n, n + 1:] = (pts - shift) / scale
    m[n + 1:, :n] = m[:n, n + 1:].T
    rhs = np.concatenate([vals, np.zeros(4)])
    _, _, x, info = dgesv(m, rhs, overwrite_a=True, overwrite_b=True)
    if info != 0:
        raise FitError(f"the global spline's system is singular (LAPACK info {info}); are points duplicated?")
    return x[:n], x[n:], shift, scale


def _householder(p):
    """``Q = I - V T V^T`` with ``Q^T p = [R; 0]`` for ``p (N, K)``: the compact WY form of
    LAPACK ``geqrf``'s reflectors (``V`` unit lower trapezoidal, ``T`` upper triangular)."""
    from scipy.linalg import qr

    (h, tau), _ = qr(p, mode="raw")
    k = p.shape[1]
    v = np.tril(h, -1)
    v[np.arange(k), np.arange(k)] = 1.0
    t = np.zeros((k, k))
    for i in range(k):                      # LAPACK larft, forward and columnwise
        t[i, i] = tau[i]
        t[:i, i] = -tau[i] * (t[:i, :i] @ (v[:, :i].T @ v[:, i]))
    return v, t, np.triu(h[:k])


PCG_TOL = 1e-12       # relative residual of the projected system at which PCG stops (4 iterations on the molar)
PCG_ACCEPT = 1e-10    # above this (after stalling) the next solver is tried


def _solve_global(pts, vals, cubic, info=None):
    """Weights and the linear polynomial of the polyharmonic spline through ``pts``: the
    solution of the saddle-point system ``[[A, P], [P^T, 0]] [w; a] = [f; 0]`` of
    :func:`_solve_global_lu` (and of scipy's ``RBFInterpolator``), found on the null space
    of ``P^T``.

    ``phi = -r`` and ``r^3`` are conditionally positive definite (of order 1 and 2) with
    the linear polynomial: ``w^T A w > 0`` for every ``w != 0`` with ``P^T w = 0``.  With
    ``Q = [Q1 Q2]`` the Householder reflectors of ``P`` (``Q^T P = [R; 0]``), ``w = Q2 y``
    for the SPD system ``(Q2^T A Q2) y = Q2^T f`` (order ``N - 4``), and ``R a = Q1^T (f - A
    w)``.  The projected matrix is filled straight from the points (numba: its lower
    triangle, two-sided rank-8 update included, no ``N x N`` copy of ``A``) and factored
    by Cholesky (LAPACK ``potrf``, half the flops of ``gesv``'s LU and no pivoting): for
    ``phi = -r`` in single precision (half the memory, twice the speed) as the
    preconditioner of conjugate gradients run in double precision with ``A`` applied
    on the fly: 4 iterations reach a relative residual of ``PCG_TOL`` on the molar
    (9000 constraints: 1.9 s against the LU's 7.9 s, the field equal to 1.2e-12).  Where single precision does not hold (``potrf`` fails, or CG stalls
    above ``PCG_ACCEPT``) and for ``r^3`` the factor is in double; where that fails too,
    the LU of :func:`_solve_global_lu` (which reports singular systems).

    ``info``, when given, receives ``solver``, ``pcg_iterations`` and
    ``relative_residual``."""
    info = {} if info is None else info
    shift, scale = _global_scaling(pts)
    n = len(pts)
    p = np.empty((n, 4))
    p[:, 0] = 1.0
    p[:, 1:] = (pts - shift) / scale
    if n > 8:
        v, t, r = _householder(p)
        d = np.abs(np.diag(r))
        if d.min() > 1e-10 * d.max():         # P of full rank (else: the LU says singular)
            for dtype in ((np.float64,) if cubic else (np.float32, np.float64)):
                got = _solve_projected(pts, vals, cubic, v, t, r, dtype)
                if got is not None and got[3] <= PCG_ACCEPT:
                    w, poly, its, res = got
                    info.update(solver=f"projected cholesky ({np.dtype(dtype).name}) + pcg",
                                pcg_iterations=its, relative_residual=res)
                    return w, poly, shift, scale
    info.update(solver="lu (dgesv)", pcg_iterations=0, relative_residual=None)
    return _solve_global_lu(pts, vals, cubic)


def _solve_projected(pts, vals, cubic, v, t, r, dtype):
    """The spline by the projected Cholesky and PCG (see :func:`_solve_global`) with the
    factor in ``dtype``: ``(w, poly, iterations, relative residual)``, or None when
    ``potrf`` finds the matrix not positive definite in that precision."""
    from scipy.linalg import lapack, solve_triangular

    n = len(pts)
    mv = lambda x: x - v @ (t @ (v.T @ x))          # Q x
    mtv = lambda x: x - v @ (t.T @ (v.T @ x))       # Q^T x
    av = global_matvec(pts, cubic, v)               # A V
    y = av @ t - 0.5 * v @ (t.T @ (v.T @ av) @ t)   # A' = Q^T A Q = A - V Y^T - Y V^T
    b = _fresh((n - 4, n - 4), dtype)
    global_projected(pts, cubic, v, y, b)
    single = np.dtype(dtype) == np.float32
    potrf, potrs = (lapack.spotrf, lapack.spotrs) if single else (lapack.dpotrf, lapack.dpotrs)
    fac, bad = potrf(b, lower=1, overwrite_a=1, clean=0)
    if bad != 0:
        return None

    def lift(yv):                                   # w = Q2 y
        return mv(np.concatenate([np.zeros(4), yv]))

    def apply(yv):                                  # (Q2^T A Q2) y, A on the fly
        return mtv(global_matvec(pts, cubic, lift(yv)))[4:]

    def precondition(res):
        x, _ = potrs(fac, res.astype(dtype), lower=1)
        return x.astype(np.float64)

    rhs = mtv(vals)[4:]
    yv, its, res = _pcg(apply, precondition, rhs)
    w = lift(yv)
    poly = solve_triangular(r, mtv(vals - global_matvec(pts, cubic, w))[:4])
    return w, poly, its, res


def _pcg(apply, precondition, rhs, maxiter=40):
    """Conjugate gradients on ``apply(x) = rhs`` from 0 with ``precondition``: stops at a
    relative residual of ``PCG_TOL``, or after 3 iterations without halving it; returns
    the best iterate, its iteration count and relative residual."""
    x = np.zeros_like(rhs)
    norm = float(np.linalg.norm(rhs))
    if norm == 0.0:
        return x, 0, 0.0
    r = rhs.copy()
    z = precondition(r)
    d = z.copy()
    rz = float(r @ z)
    best, best_x, stall, its = np.inf, x.copy(), 0, 0
    for its in range(1, maxiter + 1):
        q = apply(d)
        dq = float(d @ q)
        if not dq > 0:                              # not positive definite in practice
            break
        alpha = rz / dq
        x += alpha * d
        r -= alpha * q
        res = float(np.linalg.norm(r)) / norm
        stall = 0 if res < 0.5 * best else stall + 1
        if res < best:
            best, best_x = res, x.copy()
        if res <= PCG_TOL or stall >= 3:
            break
        z = precondition(r)
        rz, rz_old = float(r @ z), rz
        d = z + (rz / rz_old) * d
    return best_x, its, best


def _fresh(shape, dtype):
    """An uninitialised Fortran-order array on a fresh anonymous mapping (4 KiB pages),
    unmapped when the array goes.  numpy asks the kernel for transparent huge pages on
    large arrays, and where free memory is fragmented the kernel compacts it first: the
    molar's 324 MB matrix took 2.6 s to fill on a fresh process here against 0.12 s on
    small pages, for the same ``potrf`` time (1.0 s, within 5 %)."""
    import mmap

    count = int(np.prod(shape))
    buf = mmap.mmap(-1, max(count * np.dtype(dtype).itemsize, 1))
    return np.frombuffer(buf, dtype=dtype, count=count).reshape(shape, order="F")


def _fit_global(p, n, v, kernel, seconds0, eps=None, tree=None):
    """``fit(method="global")`` on checked points: the naive global spline (off-surface
    points at ``eps``, default half the points' spacing, clear of the points of ``tree``,
    default theirs)."""
    kernel = "polyharmonic1" if kernel == "wendland_c2" else kernel
    if kernel not in POLYHARMONIC:
        raise ParameterError(f"kernel for method='global' must be one of {sorted(POLYHARMONIC)}, got {kernel!r}")
    if n is None and v is None:
        n = estimate_normals(p)
    if v is None:
        eps = 0.5 * spacing(p) if eps is None else eps
        q, qv = _offsets(p, n, eps, cKDTree(p) if tree is None else tree)
        pts, vals = np.vstack([p, q]), np.concatenate([np.zeros(len(p)), qv])
    else:
        pts, vals = p, v
    if len(pts) > GLOBAL_MAX:
        raise FitError(f"the global RBF baseline needs a dense {len(pts)}x{len(pts)} system "
                       f"(about {len(pts) ** 2 * 8 / 2 ** 30:.1f} GiB and O(N^3) time); it is refused "
                       f"above {GLOBAL_MAX} constraints: use method='csrbf', or fewer points")
    t = time.perf_counter()
    cubic = POLYHARMONIC[kernel] == "cubic"
    info = {}
    w, poly, shift, scale = _solve_global(pts, vals, cubic, info)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    grow = 0.1 * (hi - lo).max()
    report = {"method": "global", "kernel": kernel, "constraints": int(len(pts)), **info,
              "seconds": time.perf_counter() - seconds0, "seconds_solve": time.perf_counter() - t}
    return GlobalRBFField(np.ascontiguousarray(pts), w, poly, shift, scale, cubic, (lo - grow, hi + grow), report)


@dataclass(frozen=True)
class _Options:
    """The ``method="csrbf"`` options of :func:`fit` (see there), checked by :meth:`check`."""
    kernel: str
    support: object
    levels: object
    level_ratio: float
    ridge: float
    tol: float
    offset_ratio: float
    separation: float
    coarsest: float
    coarse_separation: float
    coarse_levels: int
    guide_support: object
    guide_spacing: object = None

    def check(self):
        """Raise ParameterError for the first option out of its range (the same order as ever)."""
        if self.kernel not in KERNELS:
            raise ParameterError(f"kernel must be one of {sorted(KERNELS)}, got {self.kernel!r}")
        if not (isinstance(self.level_ratio, (int, float)) and self.level_ratio > 1):
            raise ParameterError(f"level_ratio must be a number > 1, got {self.level_ratio!r}")
        named = {n: getattr(self, n) for n in ("tol", "offset_ratio", "separation", "coarsest", "coarse_separation")}
        if self.guide_spacing is not None:
            named["guide_separation"] = self.guide_spacing
        for name, val in named.items():
            if isinstance(val, bool) or not isinstance(val, (int, float)) or not 0 < val < float("inf"):
                raise ParameterError(f"{name} must be a positive number, got {val!r}")
        ridge = self.ridge
        if isinstance(ridge, bool) or not isinstance(ridge, (int, float)) or not 0 <= ridge < float("inf"):
            raise ParameterError(f"ridge must be a number >= 0, got {ridge!r}")

    @property
    def guide_separation(self):
        """The guides' Poisson-disk separation at every level they reach, in units of the
        level's support: ``guide_separation`` when given, else the coarsest level's
        separation."""
        if self.guide_spacing is not None:
            return self.guide_spacing
        return self.coarse_separation if 0 < self.coarse_levels else self.separation


def fit(points: ArrayLike, *, normals: ArrayLike | None = None, values: ArrayLike | None = None,
        kernel: str = "wendland_c2", support: float | None = None, method: str = "csrbf",
        levels: int | None = None, level_ratio: float = 2.0, ridge: float = 1e-6, tol: float = 1e-7,
        offset_ratio: float = 0.33, separation: float = 0.3, coarsest: float = 4.0,
        coarse_separation: float = 0.15, coarse_levels: int = 2, guides: ArrayLike | None = None,
        guide_support: float | None = None, guide_separation: float | None = None,
        base: int | None = None, base_support: float | None = None) -> Shape:
    """Fit an implicit RBF field through surface ``points``.

    Every option after ``points`` is keyword-only.

    Parameters
    ----------
    points : (N, 3) array_like
        Surface samples, world units.
    normals : (N, 3) array_like, optional
        Outward normals (any length; normalised here); estimated (and oriented) from
        the points when not given.
    values : (N,) array_like, optional
        Fit these values instead of an implicit surface (no off-surface points).
    kernel : str
        ``"wendland_c2" | "wendland_c4" | "wendland_c6"`` (``csrbf``) or
        ``"polyharmonic1" | "polyharmonic3"`` (``global``: r and r^3).
    support : float, optional
        Finest support radius, world units; default 3 x the median point spacing.
    method : {"csrbf", "global"}
    levels : int, optional
        Number of levels.  Default: the coarsest support is ``coarsest`` times the
        median inner radius of the object (distance from the surface to its medial
        axis) and at least half the widest gap, with supports spaced geometrically
        (ratio <= ``level_ratio``) down to the finest.  ``coarsest = 4`` was chosen on
        the hole-filling benchmark (sphere, torus, ellipsoid; ``benchmarks/fill.py``):
        a support much wider than the object's thickness blurs opposite sides.
    level_ratio : float
        Support ratio between consecutive levels (an upper bound when levels are automatic).
    ridge : float
        Added to the diagonal (regularisation; 0 interpolates exactly).
    tol : float
        Relative residual at which conjugate gradients stop.
    offset_ratio : float
        Off-surface distance ``eps`` in units of the level's support.
    separation : float
        Minimum distance between a level's centres, in units of its support.
    coarsest : float
        The automatic coarsest support, in units of the median inner radius.
    coarse_separation, coarse_levels : float, int
        The ``coarse_levels`` coarsest levels use this (denser) Poisson-disk separation
        in units of their support, and are solved by dense Cholesky while small: the
        coarse levels alone shape the middle of a wide hole.
    guides : tuple (points (G, 3), normals (G, 3)), optional
        Surface points that only the levels with support ``>= guide_support`` fit (with
        their off-surface points): synthetic points, such as the blend's, shape the field
        where there is no data without their small-scale noise reaching the fine levels.
    guide_support : float, optional
        The smallest support, world units, of the levels that fit the guides; needed
        with ``guides``.
    guide_separation : float, optional
        The guides' Poisson-disk separation on those levels, in units of the level's
        support (default: the coarsest level's separation).  A level interpolates its
        constraints exactly, so noise ``e`` in guides ``s`` apart tilts it by about
        ``e / s``: sparser guides, a smoother field.
    base : int, optional
        The field's widest part is a global polyharmonic spline (``phi = -r``, the
        naive method's) through this many of the points (a seeded random choice, 10 or
        more), their off-surface points and the guides (thinned to ``guide_separation``
        x ``guide_support``); the compactly supported levels fit what it leaves.  A
        spline that minimises its bending energy depends smoothly on the data where
        there is none, while coarse CSRBF levels of a few dozen centres swing with which
        points a Poisson-disk pass keeps (``docs/restoration.md``, "How much of a
        figure is chance").
    base_support : float, optional
        With ``base``: only the levels of support ``<=`` this are fitted (the base stands
        for the wider ones; the finest is kept if none is); default all.

    Returns
    -------
    RBFField or GlobalRBFField
        A Shape; ``.report`` holds levels, constraints, CG iterations and residuals, gaps
        and seconds.

    Raises
    ------
    ParameterError
        An option out of its range (method, kernel, support, levels, ratios...).
    FitError
        Points that cannot be fitted (fewer than 10, collinear, non-finite, normals or
        values that do not match), guides without ``guide_support`` or with
        ``values``, a ``base`` with ``values``, a global system above ``GLOBAL_MAX`` constraints, or conjugate
        gradients that do not converge.

    Warns
    -----
    GapWarning
        Given ``support`` and ``levels``, the coarsest support cannot bridge the widest
        gap among the points.
    """
    t0 = time.perf_counter()
    if method not in ("csrbf", "global"):
        raise ParameterError(f"method must be 'csrbf' or 'global', got {method!r}")
    p, n, v = _check_points(points, normals, values)
    if method == "global":
        return _fit_global(p, n, v, kernel, t0)
    opt = _Options(kernel, support, levels, level_ratio, ridge, tol, offset_ratio, separation, coarsest,
                   coarse_separation, coarse_levels, guide_support, guide_separation)
    opt.check()
    _check_base(base, base_support, v)
    if n is None and v is None:
        n = estimate_normals(p)
    gp, gn = _check_guides(guides, v, opt)
    h = spacing(p)
    rho_f = _finest_support(opt.support, h)
    holes = _gaps_of(p, n, v, h)
    widest = holes[0] if holes else 0.0
    r_in = inner_radius(p, n) if v is None and (opt.levels is None or base is not None) else None
    rhos = _supports(p, v, rho_f, widest, opt, r_in)
    if base is None:
        _gap_check(widest, rhos)
    if gp is not None and rhos[0] < opt.guide_support and base is None:
        gp = gn = None                # no level is wide enough for the guides
    # off-surface points must not cross any data, the guides' included
    tree_off = cKDTree(p) if gp is None else cKDTree(np.vstack([p, gp]))
    beta = rhos[0] / 5.0 if v is None else 0.0   # the field far outside
    g = None
    if base is not None:              # a global spline stands for the levels wider than base_support
        g = _fit_base(p, n, gp, gn, base, opt, tree_off, r_in)
        beta = 0.0
        if base_support is not None:
            rhos = [r for r in rhos if r <= base_support] or rhos[-1:]
    subsets = _subsets(p, rhos, opt)
    built, per_level = [], []
    for rho, idx in zip(rhos, subsets):
        tl = time.perf_counter()
        c, target = _constraints(p, n, v, idx, rho, (gp, gn), tree_off, opt)
        if g is not None:
            target = target - g._eval(c)
        level, stats = _solve_level(c, _residual(target, beta, built, c), rho, opt)
        built.append(level)
        per_level.append({**stats, "seconds": time.perf_counter() - tl})
    report = {"method": "csrbf", "kernel": opt.kernel, "points": int(len(p)), "spacing": h,
              "support": rho_f, "levels": per_level, "constraints": int(sum(x["centers"] for x in per_level)),
              "gaps": holes[:10], "beta": beta, "seconds": time.perf_counter() - t0}
    if g is not None:
        report["base"] = {k: g.report[k] for k in ("constraints", "seconds_solve")}
    return RBFField(built, beta, report, base=g)


BASE_OFFSET = 0.3     # the base's off-surface distance, in median inner radii of the object


def _check_base(base, base_support, v):
    """Raise for a ``base`` or ``base_support`` of :func:`fit` out of its range."""
    if base is not None:
        if isinstance(base, bool) or not isinstance(base, (int, np.integer)) or base < 10:
            raise ParameterError(f"base must be a whole number >= 10 (points of the global base), got {base!r}")
        if v is not None:
            raise FitError("a global base goes with an implicit surface (normals), not values")
    if base_support is not None and (isinstance(base_support, bool) or not isinstance(base_support, (int, float))
                                     or not 0 < base_support < float("inf")):
        raise ParameterError(f"base_support must be a positive number, got {base_support!r}")


def _fit_base(p, n, gp, gn, count, opt, tree, r_in):
    """The global base of :func:`fit`: the polyharmonic spline (``phi = -r``) through
    ``count`` of the points (a seeded random choice) and the guides thinned to the
    spacing of the finest level that fits them, with off-surface points ``BASE_OFFSET``
    inner radii (``r_in``, the object's median) away, clear of every point of ``tree``.
    Off-surface points half a spacing away, the naive method's, tell the spline the
    gradient at the surface only: over the missing cap of a unit sphere (1.6 wide) its
    zero surface sagged to 0.83 (0.92 at 0.15 inner radii, 1.03 at 0.3, 1.01 at 0.6)."""
    eps = BASE_OFFSET * r_in
    if len(p) > count:
        pick = np.random.default_rng(0).choice(len(p), size=count, replace=False)
        p, n = p[pick], n[pick]
    if gp is not None:
        gi = poisson_subsample(gp, opt.guide_separation * opt.guide_support)
        p, n = np.vstack([p, gp[gi]]), np.vstack([n, gn[gi]])
    return _fit_global(p, n, None, "polyharmonic1", time.perf_counter(), eps=eps, tree=tree)


def _check_guides(guides, v, opt):
    """The guides' checked ``(points, unit normals)``, or ``(None, None)`` (none, or under 10)."""
    if guides is None:
        return None, None
    if v is not None:
        raise FitError("guides only go with an implicit surface (normals), not values")
    gp, gn, _ = _check_points(guides[0], guides[1], None) if len(guides[0]) >= 10 else (None, None, None)
    if opt.guide_support is None or not opt.guide_support > 0:
        raise FitError("guides need a positive guide_support")
    return gp, gn


def _finest_support(support, h):
    """The finest support radius: ``support``, or 3 x the point spacing ``h``."""
    if support is None:
        return 3.0 * h
    if isinstance(support, bool) or not isinstance(support, (int, float)) or not support > 0:
        raise ParameterError(f"support must be a positive number, got {support!r}")
    return float(support)


def _gaps_of(p, n, v, h):
    """The gaps among the points (:func:`gaps`, largest first); none for values."""
    if v is not None:
        return []
    thin = poisson_subsample(p, 2.0 * h)        # wide gaps show on a thinned copy too, 4x cheaper
    return gaps(p[thin], n[thin], spacing(p[thin]))


def _supports(p, v, rho_f, widest, opt, r_in):
    """The levels' support radii, coarsest first, down to ``rho_f`` (``r_in``: the
    object's median inner radius, needed for an implicit surface with automatic levels)."""
    levels = opt.levels
    if levels is None:
        # the coarsest support: a few times the object's typical inner radius (a support
        # much wider than the object's thickness blurs opposite sides together), and
        # enough to bridge the widest gap; levels spaced geometrically down to rho_f
        # values (a height field, no thickness to respect): the widest support fits best
        extent = float(np.ptp(p, axis=0).max())
        r_in = 0.4 * extent if v is not None else r_in
        top = max(opt.coarsest * r_in, 0.5 * widest, rho_f)
        levels = 1 + max(0, int(np.ceil(np.log(top / rho_f) / np.log(opt.level_ratio) - 1e-9)))
        ratio = (top / rho_f) ** (1.0 / (levels - 1)) if levels > 1 else opt.level_ratio
    elif isinstance(levels, bool) or not isinstance(levels, (int, np.integer)) or levels < 1:
        raise ParameterError(f"levels must be a whole number >= 1, got {levels!r}")
    else:
        ratio = opt.level_ratio
    return [rho_f * ratio ** (levels - 1 - l) for l in range(levels)]


def _gap_check(widest, rhos):
    """Warn (:class:`GapWarning`, at :func:`fit`'s caller) when the coarsest support
    cannot bridge the widest gap: supports from the rim must meet in its middle."""
    if widest > 2 * rhos[0]:
        warnings.warn(GapWarning(
            f"a gap of {widest:.4g} in the points is too wide for the coarsest support radius "
            f"{rhos[0]:.4g} to bridge (supports from its rim reach {2 * rhos[0]:.4g} across): the "
            "field will not close it; use more levels or a larger support"), stacklevel=3)


def _subsets(p, rhos, opt):
    """Each level's Poisson-disk subset of the points (indices), coarsest first; nested:
    each coarser subset thins the finer one."""
    subsets, idx = [], np.arange(len(p))
    for l, rho in list(enumerate(rhos))[::-1]:
        sep = opt.coarse_separation if l < opt.coarse_levels else opt.separation
        idx = idx[poisson_subsample(p[idx], sep * rho)]
        subsets.append(idx)
    return subsets[::-1]


def _constraints(p, n, v, idx, rho, guides, tree_off, opt):
    """One level's constraint points and target values: the subset ``idx`` and its
    off-surface points (and the guides' where the support reaches them), or its values."""
    if v is not None:
        return p[idx], v[idx]
    q, qv = _offsets(p[idx], n[idx], opt.offset_ratio * rho, tree_off)
    c = np.vstack([p[idx], q])
    target = np.concatenate([np.zeros(len(idx)), qv])
    gp, gn = guides
    if gp is not None and rho >= opt.guide_support:
        gi = poisson_subsample(gp, opt.guide_separation * rho)
        gq, gqv = _offsets(gp[gi], gn[gi], opt.offset_ratio * rho, tree_off)
        c = np.vstack([c, gp[gi], gq])
        target = np.concatenate([target, np.zeros(len(gi)), gqv])
    return c, target


def _residual(target, beta, built, c):
    """What a new level at ``c`` must add: the target less the base and the levels so far."""
    resid = target.copy()
    resid -= -beta
    groups = {}                  # the constraints' groupings by cell edge, shared by the levels
    for lv in built:
        acc = np.zeros(len(c))
        lv.add(c, acc, groups)
        resid -= acc
    return resid


_BLAS = None                # threadpoolctl's controller of the loaded BLAS, made on first use


def one_blas_thread():
    """A context in which the BLAS runs one thread.  A factorisation of a coarse level
    (at most ``DENSE_MAX`` rows) is too small to share: with OpenBLAS's two threads the
    5 000-point fit took 0.31-0.40 s alone and 0.38-1.31 s beside a busy core, with one
    0.23-0.32 s and 0.28-0.35 s."""
    global _BLAS
    from threadpoolctl import ThreadpoolController

    if _BLAS is None:
        _BLAS = ThreadpoolController()
    return _BLAS.limit(limits=1, user_api="blas")


def _solve_level(c, resid, rho, opt):
    """The Level through centres ``c`` interpolating ``resid``, and its figures."""
    level = Level(c, np.zeros(len(c)), rho, opt.kernel)
    indptr, indices, data = kernel_matrix(level.table, level.kind, opt.ridge)
    a = sparse.csr_matrix((data, indices, indptr), shape=(len(c), len(c)))
    if len(c) <= DENSE_MAX:                 # small (coarse) levels: dense Cholesky
        from scipy.linalg import cho_factor, cho_solve
        b = resid[level.table.order]
        with one_blas_thread():
            w = cho_solve(cho_factor(a.toarray()), b)
        iters, res = 0, float(np.linalg.norm(a @ w - b) / max(np.linalg.norm(b), 1e-300))
    else:
        w, iters, res = solve_spd(a, resid[level.table.order], tol=opt.tol)
    level.table.weights = w                 # already in the table's order
    return level, {"support": rho, "centers": int(len(c)), "nnz": int(a.nnz),
                   "cg_iterations": iters, "relative_residual": res}
