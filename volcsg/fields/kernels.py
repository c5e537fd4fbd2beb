"""Compactly supported RBF sums, compiled with numba (cached on disk).

``CellTable`` buckets centres into cubic cells of edge ``rho`` (the support radius)
behind an open-addressing hash of cell keys, so a point's neighbours lie in the 27
cells around it.  ``add_sum`` streams over those cells for every point (parallel over
points, no pair list) and adds ``sum_j lam_j * phi(|x - c_j| / rho)``;
``add_interval`` adds, for every box, proven bounds of the same sum: Wendland
functions decrease with distance, so each term lies between its values at the box's
farthest and nearest points.

``sum_reference`` and ``interval_reference`` are the plain numpy/scipy versions the
tests hold the kernels equal to.

Kernels (``r = d / rho`` in [0, 1], zero beyond; Wendland 1995):

* ``wendland_c2``  ``(1 - r)^4 (4 r + 1)``
* ``wendland_c4``  ``(1 - r)^6 (35 r^2 + 18 r + 3) / 3``
* ``wendland_c6``  ``(1 - r)^8 (32 r^3 + 25 r^2 + 8 r + 1)``
"""
from __future__ import annotations

import numba
import numpy as np

KERNELS = {"wendland_c2": 0, "wendland_c4": 1, "wendland_c6": 2}
_OFF = 1 << 20           # cell coordinates are offset into [0, 2^21) per axis
_MUL = 1 << 21


@numba.njit(cache=True, inline="always")
def _phi(kind, r):
    if r >= 1.0:
        return 0.0
    t = 1.0 - r
    if kind == 0:
        t2 = t * t
        return t2 * t2 * (4.0 * r + 1.0)
    if kind == 1:
        t2 = t * t
        return t2 * t2 * t2 * (35.0 * r * r + 18.0 * r + 3.0) / 3.0
    t2 = t * t
    t4 = t2 * t2
    return t4 * t4 * (((32.0 * r + 25.0) * r + 8.0) * r + 1.0)


def phi(kernel, r):
    """Vectorised kernel values for ``r = d / rho`` (numpy).

    Parameters
    ----------
    kernel : {"wendland_c2", "wendland_c4", "wendland_c6"}
        Kernel name (a KeyError for others).
    r : array_like of float
        Distances over the support radius, ``r >= 0``.

    Returns
    -------
    ndarray of float64
        The Wendland function of the module docstring; 0 for ``r >= 1``.  ``phi(0) = 1``
        for every kernel.
    """
    r = np.asarray(r, dtype=np.float64)
    t = np.clip(1.0 - r, 0.0, None)
    k = KERNELS[kernel]
    if k == 0:
        return t ** 4 * (4 * r + 1)
    if k == 1:
        return t ** 6 * (35 * r * r + 18 * r + 3) / 3
    return t ** 8 * (32 * r ** 3 + 25 * r * r + 8 * r + 1)


@numba.njit(cache=True, inline="always")
def _hash(key, mask):
    h = (key * np.int64(-7046029254386353131)) >> np.int64(17)
    return h & mask


@numba.njit(cache=True, inline="always")
def _lookup(key, tkeys, tslot, mask):
    h = _hash(key, mask)
    while True:
        k = tkeys[h]
        if k == key:
            return tslot[h]
        if k == -1:
            return -1
        h = (h + 1) & mask


@numba.njit(cache=True)
def _build_table(ukeys, size):
    mask = size - 1
    tkeys = np.full(size, -1, dtype=np.int64)
    tslot = np.full(size, -1, dtype=np.int64)
    for s in range(ukeys.shape[0]):
        h = _hash(ukeys[s], mask)
        while tkeys[h] != -1:
            h = (h + 1) & mask
        tkeys[h] = ukeys[s]
        tslot[h] = s
    return tkeys, tslot


def _keys(cells):
    c = cells + _OFF
    return (c[:, 0] * _MUL + c[:, 1]) * _MUL + c[:, 2]


class CellTable:
    """Centres ``(M, 3)`` and weights ``(M,)`` bucketed by cells of edge ``rho``.

    Centres are sorted by cell key; an open-addressing hash maps each occupied cell
    to its run of centres, so the centres within ``rho`` of a point lie in the 27
    cells around it.

    Parameters
    ----------
    centers : (M, 3) array_like of float
        Kernel centres, world units.
    weights : (M,) array_like of float
        Their coefficients, in the order of ``centers``.
    rho : float
        Support radius (the cell edge), world units; not checked for sign.

    Attributes
    ----------
    order : (M,) ndarray of int64
        ``centers[order]`` is the table's (sorted) order.
    centers, weights : ndarray of float64
        In the table's order.
    rho : float

    Raises
    ------
    ValueError
        If some cell coordinate ``floor(c / rho)`` reaches ``2^20 - 2`` in magnitude
        (``rho`` too small for the extent of the centres).
    """

    def __init__(self, centers, weights, rho):
        centers = np.ascontiguousarray(centers, dtype=np.float64)
        self.rho = float(rho)
        cells = np.floor(centers / self.rho).astype(np.int64)
        if np.abs(cells).max(initial=0) >= _OFF - 2:
            raise ValueError("support radius too small for the extent of the centres")
        keys = _keys(cells)
        order = np.argsort(keys, kind="stable")
        self.order = order
        self.centers = centers[order]
        self.weights = np.ascontiguousarray(np.asarray(weights, dtype=np.float64)[order])
        ukeys, start, count = np.unique(keys[order], return_index=True, return_counts=True)
        self.start = start.astype(np.int64)
        self.count = count.astype(np.int64)
        size = 1 << int(np.ceil(np.log2(max(2 * len(ukeys), 2))))
        self.tkeys, self.tslot = _build_table(ukeys.astype(np.int64), size)
        self.mask = size - 1

    def set_weights(self, weights):
        """Replace the weights (given in the original centre order).

        Parameters
        ----------
        weights : (M,) array_like of float
        """
        self.weights = np.ascontiguousarray(np.asarray(weights, dtype=np.float64)[self.order])

    def add_sum(self, points, out, kind):
        """Add ``sum_j w_j phi(|x_i - c_j| / rho)`` to ``out`` (in place), for every point.

        Only centres strictly closer than ``rho`` contribute.  Parallel over points
        (numba).

        Parameters
        ----------
        points : (N, 3) array_like of float
            World units.
        out : (N,) ndarray of float64
            Accumulator, updated in place.
        kind : int
            Kernel code, ``KERNELS[name]``.
        """
        _sum(np.ascontiguousarray(points, dtype=np.float64), self.centers, self.weights, self.rho,
             self.tkeys, self.tslot, self.mask, self.start, self.count, kind, out)

    def add_interval(self, lo, hi, flo, fhi, kind, groups=None):
        """Add proven bounds of the sum over each of ``B`` boxes to ``flo``, ``fhi``.

        Each term lies between the kernel's values at the box's farthest and nearest
        points from its centre (Wendland functions decrease with distance); negative
        weights swap the two.  Boxes within ``AGGREGATE_CELLS`` supports are grouped
        along a Morton curve and each group's centres gathered once (as in
        :func:`add_block_sum`); a box wider than that is bounded by the sums of the
        positive and of the negative weights of coarse cells (about ``AGGREGATE_CELLS``
        across it) that it meets grown by ``rho``, since every term lies between
        ``min(w, 0)`` and ``max(w, 0)``.

        Parameters
        ----------
        lo, hi : (B, 3) array_like of float
            Box corners, world units.
        flo, fhi : (B,) ndarray of float64
            Accumulators of the lower and upper bounds, updated in place.
        kind : int
            Kernel code, ``KERNELS[name]``.
        groups : dict, optional
            The box centres' Morton order and groups, shared with other levels (see
            :func:`add_block_sum`).
        """
        lo = np.ascontiguousarray(lo, dtype=np.float64)
        hi = np.ascontiguousarray(hi, dtype=np.float64)
        if len(lo) == 0:
            return
        span = float((hi - lo).max()) + 2 * self.rho
        if span <= AGGREGATE_CELLS * self.rho:       # boxes within a few supports
            self._per_term(lo, hi, flo, fhi, kind, groups)
            return
        # boxes that span many cells sum the weights of coarse cells instead
        inv = 1.0 / self.rho
        cells = np.prod(np.floor((hi + self.rho) * inv) - np.floor((lo - self.rho) * inv) + 1, axis=1)
        wide = cells > AGGREGATE_CELLS ** 3
        for part, per_term in ((np.flatnonzero(~wide), True), (np.flatnonzero(wide), False)):
            if len(part) == 0:
                continue
            a, b = np.zeros(len(part)), np.zeros(len(part))
            if per_term:
                self._per_term(lo[part], hi[part], a, b, kind, None)
            else:
                edge = self.rho * 2.0 ** max(0, int(np.ceil(np.log2(span / (AGGREGATE_CELLS * self.rho)))))
                _coarse_interval(lo[part], hi[part], self.rho, edge, *self._aggregate(edge), a, b)
            flo[part] += a
            fhi[part] += b

    def _per_term(self, lo, hi, flo, fhi, kind, groups):
        """Per-term bounds, the boxes grouped by their centres and each group's centres
        gathered once (:func:`_interval_block`)."""
        order, starts = _group_runs(0.5 * (lo + hi), groups, self.rho, GROUP_BOXES)
        _interval_block(lo, hi, order, starts, self.centers, self.weights, self.rho, self.tkeys, self.tslot,
                        self.mask, self.start, self.count, kind, flo, fhi)

    def __getstate__(self):
        state = dict(self.__dict__)
        state.pop("_aggregates", None)       # rebuilt where they are used
        return state

    def _aggregate(self, edge):
        """The sums of the positive and of the negative weights per cell of ``edge``
        (a power of two times ``rho``), behind their own hash table; made once per
        edge and weights."""
        cache = self.__dict__.setdefault("_aggregates", {})
        got = cache.get(edge)
        if got is None or got[0] is not self.weights:
            cells = np.floor(self.centers / edge).astype(np.int64)
            ukeys, inv = np.unique(_keys(cells), return_inverse=True)
            wpos = np.bincount(inv, np.maximum(self.weights, 0.0), len(ukeys))
            wneg = np.bincount(inv, np.minimum(self.weights, 0.0), len(ukeys))
            size = 1 << int(np.ceil(np.log2(max(2 * len(ukeys), 2))))
            akeys, aslot = _build_table(ukeys.astype(np.int64), size)
            got = cache[edge] = (self.weights, akeys, aslot, size - 1, wpos, wneg)
        return got[1:]


@numba.njit(cache=True, parallel=True)
def _sum(points, centers, w, rho, tkeys, tslot, mask, start, count, kind, out):
    inv = 1.0 / rho
    rho2 = rho * rho
    for i in numba.prange(points.shape[0]):
        x, y, z = points[i, 0], points[i, 1], points[i, 2]
        ci = np.int64(np.floor(x * inv)) + _OFF
        cj = np.int64(np.floor(y * inv)) + _OFF
        ck = np.int64(np.floor(z * inv)) + _OFF
        s = 0.0
        for a in range(ci - 1, ci + 2):
            for b in range(cj - 1, cj + 2):
                base = (a * _MUL + b) * _MUL
                for c in range(ck - 1, ck + 2):
                    slot = _lookup(base + c, tkeys, tslot, mask)
                    if slot < 0:
                        continue
                    for m in range(start[slot], start[slot] + count[slot]):
                        dx = x - centers[m, 0]
                        dy = y - centers[m, 1]
                        dz = z - centers[m, 2]
                        d2 = dx * dx + dy * dy + dz * dz
                        if d2 < rho2:
                            s += w[m] * _phi(kind, np.sqrt(d2) * inv)
        out[i] += s


AGGREGATE_CELLS = 8   # a box spanning more cells than this cubed is bounded by coarse cells' sums


@numba.njit(cache=True, parallel=True)
def _coarse_interval(lo, hi, rho, edge, akeys, aslot, amask, wpos, wneg, flo, fhi):
    # a box many supports wide: every term is between min(w, 0) and max(w, 0) (phi is
    # in [0, 1]), so the sums of the coarse cells (of ``edge``) that meet the box grown
    # by rho bound it: looser than per term by the cells that straddle its border (such
    # boxes hold the surface whichever bound is used)
    einv = 1.0 / edge
    for i in numba.prange(lo.shape[0]):
        slo = 0.0
        shi = 0.0
        for a in range(np.int64(np.floor((lo[i, 0] - rho) * einv)) + _OFF,
                       np.int64(np.floor((hi[i, 0] + rho) * einv)) + _OFF + 1):
            for b in range(np.int64(np.floor((lo[i, 1] - rho) * einv)) + _OFF,
                           np.int64(np.floor((hi[i, 1] + rho) * einv)) + _OFF + 1):
                base = (a * _MUL + b) * _MUL
                for c in range(np.int64(np.floor((lo[i, 2] - rho) * einv)) + _OFF,
                               np.int64(np.floor((hi[i, 2] + rho) * einv)) + _OFF + 1):
                    slot = _lookup(base + c, akeys, aslot, amask)
                    if slot >= 0:
                        slo += wneg[slot]
                        shi += wpos[slot]
        flo[i] += slo
        fhi[i] += shi


# -- references (numpy + scipy), for the tests ----------------------------------------------

def sum_reference(points, centers, weights, rho, kernel):
    """``sum_j w_j phi(|x_i - c_j| / rho)`` with a KD-tree pair list.

    The numpy/scipy reference for :meth:`CellTable.add_sum` (tests only).

    Parameters
    ----------
    points : (N, 3) ndarray of float
    centers : (M, 3) ndarray of float
    weights : (M,) array_like of float
    rho : float
        Support radius, world units.
    kernel : str
        Kernel name, a key of ``KERNELS``.

    Returns
    -------
    (N,) ndarray of float64
    """
    from scipy.spatial import cKDTree

    d = cKDTree(points).sparse_distance_matrix(cKDTree(centers), rho, output_type="coo_matrix")
    vals = phi(kernel, d.data / rho) * np.asarray(weights)[d.col]
    return np.bincount(d.row, weights=vals, minlength=len(points))


def interval_reference(lo, hi, centers, weights, rho, kernel):
    """The same bounds as ``add_interval``, by brute force over every centre.

    Parameters
    ----------
    lo, hi : (B, 3) ndarray of float
        Box corners.
    centers : (M, 3) ndarray of float
    weights : (M,) array_like of float
    rho : float
    kernel : str
        Kernel name, a key of ``KERNELS``.

    Returns
    -------
    flo, fhi : (B,) ndarray of float64
    """
    near = np.linalg.norm(np.clip(centers[None], lo[:, None], hi[:, None]) - centers[None], axis=2)
    far = np.linalg.norm(np.maximum(np.abs(centers[None] - lo[:, None]), np.abs(hi[:, None] - centers[None])),
                         axis=2)
    tmax, tmin = phi(kernel, near / rho), phi(kernel, far / rho)
    w = np.asarray(weights)[None]
    return (np.where(w >= 0, w * tmin, w * tmax).sum(axis=1),
            np.where(w >= 0, w * tmax, w * tmin).sum(axis=1))


# -- Poisson-disk subsampling: a minimum separation keeps the CSRBF systems well conditioned

@numba.njit(cache=True)
def _poisson(points, order, r, tkeys, tslot, mask, start, count, sorted_index, removed, keep, t0, t1):
    # the greedy pass over order[t0:t1], carrying removed and keep from the pieces before
    inv = 1.0 / r
    r2 = r * r
    for t in range(t0, t1):
        i = order[t]
        if removed[i]:
            continue
        keep[i] = True
        x, y, z = points[i, 0], points[i, 1], points[i, 2]
        ci = np.int64(np.floor(x * inv)) + _OFF
        cj = np.int64(np.floor(y * inv)) + _OFF
        ck = np.int64(np.floor(z * inv)) + _OFF
        for a in range(ci - 1, ci + 2):
            for b in range(cj - 1, cj + 2):
                base = (a * _MUL + b) * _MUL
                for c in range(ck - 1, ck + 2):
                    slot = _lookup(base + c, tkeys, tslot, mask)
                    if slot < 0:
                        continue
                    for m in range(start[slot], start[slot] + count[slot]):
                        j = sorted_index[m]
                        dx = x - points[j, 0]
                        dy = y - points[j, 1]
                        dz = z - points[j, 2]
                        if dx * dx + dy * dy + dz * dz < r2:
                            removed[j] = True
    return keep


def poisson_subsample(points, r):
    """Indices of a subset of ``points (N, 3)`` no two closer than ``r``.

    Every point is within ``r`` of a kept one (greedy, in input order: a point is kept
    unless an earlier kept point lies strictly closer than ``r``; deterministic).

    Parameters
    ----------
    points : (N, 3) array_like of float
    r : float
        Minimum separation, world units (> 0; not checked).

    Returns
    -------
    (K,) ndarray of int64
        Indices of the kept points, increasing.

    Raises
    ------
    ValueError
        If ``r`` is too small for the extent of the points (see :class:`CellTable`).
    """
    from ..util import in_pieces
    points = np.ascontiguousarray(points, dtype=np.float64)
    t = CellTable(points, np.zeros(len(points)), r)
    order, sorted_index = np.arange(len(points)), t.order.astype(np.int64)
    removed = np.zeros(len(points), dtype=np.bool_)
    keep = np.zeros(len(points), dtype=np.bool_)
    # in pieces of ~0.2 s: a dense cloud (10^6 points on a few triangles) took 86 s in one call
    in_pieces(len(points), 4096, lambda a, b: _poisson(points, order, float(r), t.tkeys, t.tslot, t.mask,
                                                       t.start, t.count, sorted_index, removed, keep, a, b))
    return np.flatnonzero(keep)


def poisson_reference(points, r):
    """The same greedy subsample with a KD-tree and a Python loop (tests only).

    Parameters
    ----------
    points : (N, 3) ndarray of float
    r : float

    Returns
    -------
    (K,) ndarray of int64
    """
    from scipy.spatial import cKDTree

    tree = cKDTree(points)
    removed = np.zeros(len(points), dtype=bool)
    keep = []
    for i in range(len(points)):
        if removed[i]:
            continue
        keep.append(i)
        removed[tree.query_ball_point(points[i], r * (1 - 1e-12))] = True
    return np.array(keep, dtype=np.int64)


# -- sparse assembly: the kernel matrix of a centre set, in CSR, straight from the cells ---

@numba.njit(cache=True, parallel=True)
def _rows(centers, order, starts, rho, tkeys, tslot, mask, start, count, kind, ridge, fill, indptr, indices, data,
          counts):
    """One pass over every centre's neighbours, by groups of rows that gather their
    candidates once (:func:`_gather`): count them (``fill`` False, into ``counts``) or
    write row ``i`` of the matrix from ``indptr[i]`` (``fill`` True).  A row's
    neighbours come in the table's order, as a scan of its 27 cells would give them."""
    inv = 1.0 / rho
    rho2 = rho * rho
    for q in numba.prange(starts.shape[0] - 1):
        k0, k1 = starts[q], starts[q + 1]
        x0, y0, z0, x1, y1, z1 = _group_box(centers, centers, order, k0, k1)
        gx, gy, gz, _, gi = _gather(x0, y0, z0, x1, y1, z1, rho, centers, centers[:, 0], rho, tkeys, tslot, mask,
                                    start, count, True)
        for k in range(k0, k1):
            i = order[k]
            x, y, z = centers[i, 0], centers[i, 1], centers[i, 2]
            j = indptr[i] if fill else 0
            for m in range(gx.shape[0]):
                dx = x - gx[m]
                dy = y - gy[m]
                dz = z - gz[m]
                d2 = dx * dx + dy * dy + dz * dz
                if d2 < rho2:
                    if fill:
                        indices[j] = gi[m]
                        data[j] = _phi(kind, np.sqrt(d2) * inv) + (ridge if gi[m] == i else 0.0)
                    j += 1
            if not fill:
                counts[i] = j


def kernel_matrix(table, kind, ridge=0.0):
    """The sparse kernel matrix of ``table``'s centres in CSR form.

    ``A_ij = phi(|c_i - c_j| / rho) + ridge delta_ij`` (symmetric positive definite),
    in the table's sorted order; only pairs strictly closer than ``rho`` are stored.

    Parameters
    ----------
    table : CellTable
    kind : int
        Kernel code, ``KERNELS[name]``.
    ridge : float
        Added to the diagonal.

    Returns
    -------
    indptr : (M + 1,) ndarray of int64
    indices : (nnz,) ndarray of int64
    data : (nnz,) ndarray of float64
        For ``scipy.sparse.csr_matrix((data, indices, indptr))``.
    """
    t = table
    n = len(t.centers)
    counts = np.zeros(n, dtype=np.int64)
    indptr = np.zeros(n + 1, dtype=np.int64)
    order, starts = _group_runs(t.centers, None, t.rho, GROUP_POINTS)
    args = (t.centers, order, starts, t.rho, t.tkeys, t.tslot, t.mask, t.start, t.count, kind, float(ridge))
    _rows(*args, False, indptr, np.empty(0, np.int64), np.empty(0), counts)
    np.cumsum(counts, out=indptr[1:])
    indices = np.empty(indptr[-1], dtype=np.int64)
    data = np.empty(indptr[-1], dtype=np.float64)
    _rows(*args, True, indptr, indices, data, counts)
    return indptr, indices, data


# -- second-order bounds: value and gradient at a box centre, plus a Hessian bound ----------

#: ``max over s of max(|phi''(s)|, |phi'(s) / s|)``: bounds the spectral norm of the Hessian
#: of ``x -> phi(|x| / rho)`` by ``HESSIAN[k] / rho^2`` (C2: 20, C4: 56/3, C6: 22, all at
#: s = 0), with a 5 % margin.
HESSIAN = np.array([20.0, 56.0 / 3.0, 22.0]) * 1.05


@numba.njit(cache=True, inline="always")
def _taylor_masked(kind, s, sd):
    """``phi(s)``, ``a = phi'(s) / s`` and ``a'(s) / s`` for ``s`` in [0, 1] (all zero at
    1), without branches: with them the gradient of ``x -> phi(|x| / rho)`` at offset
    ``d`` is ``a d / rho^2`` and its Hessian ``(a I + (a'/s) d d^T / rho^2) / rho^2``.
    ``sd`` is ``s`` or, where the distance is 0, 1 (C2's ``a'/s = 60 t^2 / s`` is then
    multiplied by zeros)."""
    t = 1.0 - s
    t2 = t * t
    p = _phi_masked(kind, s)
    if kind == 0:
        return p, -20.0 * t2 * t, 60.0 * t2 / sd
    t4 = t2 * t2
    if kind == 1:
        return p, -(56.0 / 3.0) * (5.0 * s + 1.0) * t4 * t, 560.0 * t4
    t6 = t4 * t2
    return p, -22.0 * (16.0 * s * s + 7.0 * s + 1.0) * t6 * t, 528.0 * (1.0 + 6.0 * s) * t6


#: ``sup over s of |a'(s)| + |b'(s)| + |b(s)| / s`` where the Hessian of
#: ``x -> phi(|x| / rho)`` is ``(a I + b u u^T) / rho^2`` (``a = phi'/s``, ``b = s a'``,
#: ``u`` the unit direction): bounds the Lipschitz constant of that Hessian (spectral
#: norm) by ``HESSIAN_LIPSCHITZ[k] / rho^3`` (C2: 180 at s = 0; C4: 144.5; C6: 194.7,
#: from a 2-million-point scan of the polynomials), with a 5 % margin.
HESSIAN_LIPSCHITZ = np.array([180.0, 144.55, 194.7]) * 1.05


def add_taylor(table, kind, centres, radii, val, grad, hess=None, groups=None):
    """Add one level's value, gradient and Hessian at ``centres``; bound what is left.

    Parameters
    ----------
    table : CellTable
    kind : int
        Kernel code, ``KERNELS[name]``.
    centres : (B, 3) array_like of float
        Points (box centres), world units.
    radii : (B,) array_like of float
        Radius around each centre that the bounds must cover, world units.
    val : (B,) ndarray of float64
        Updated in place: ``+= sum_j w_j phi(|x - c_j| / rho)``.
    grad : (B, 3) ndarray of float64
        Updated in place: ``+=`` the gradient of that sum.
    hess : (B, 6) ndarray of float64, optional
        Updated in place: ``+=`` its Hessian ``(xx, yy, zz, xy, xz, yz)``.
    groups : dict, optional
        The centres' Morton order and groups, shared with other levels (as in
        :func:`add_block_sum`): the boxes are grouped and each group's centres within
        ``rho + radii`` gathered once, then summed without branches.

    Returns
    -------
    h2, h3 : (B,) ndarray of float64
        With ``S`` the sum of ``|w_j|`` over the centres within ``rho + radii`` of a
        point: ``h2 = HESSIAN[kind] / rho^2 * S`` bounds the spectral norm of the level's
        Hessian within ``radii`` of it, and ``h3 = HESSIAN_LIPSCHITZ[kind] / rho^3 * S``
        the Lipschitz constant of that Hessian there.  So within ``radii``, ``f(c + d)``
        differs from ``f + g.d`` by at most ``h2 |d|^2 / 2``, and from
        ``f + g.d + d.H.d / 2`` by at most ``h3 |d|^3 / 6``.
    """
    absw = np.zeros(len(centres))
    if hess is None:
        hess = np.zeros((len(centres), 6))
    if len(centres) == 0:
        return absw, absw.copy()
    c = np.ascontiguousarray(centres, dtype=np.float64)
    order, starts = _group_runs(c, groups, table.rho, GROUP_BOXES)
    _taylor_block(c, np.ascontiguousarray(radii, dtype=np.float64), order, starts, table.centers, table.weights,
                  table.rho, table.tkeys, table.tslot, table.mask, table.start, table.count, kind, val, grad,
                  hess, absw)
    return absw * HESSIAN[kind] / table.rho ** 2, absw * HESSIAN_LIPSCHITZ[kind] / table.rho ** 3


# -- block-gathered sums (issue 12) --------------------------------------------------------

@numba.njit(cache=True, inline="always")
def _phi_masked(kind, r):
    """``_phi`` without the branch on ``r >= 1`` (the clamp zeroes it), so the loop over
    a gathered list vectorises."""
    t = max(1.0 - r, 0.0)
    if kind == 0:
        t2 = t * t
        return t2 * t2 * (4.0 * r + 1.0)
    if kind == 1:
        t2 = t * t
        return t2 * t2 * t2 * (35.0 * r * r + 18.0 * r + 3.0) / 3.0
    t2 = t * t
    t4 = t2 * t2
    return t4 * t4 * (((32.0 * r + 25.0) * r + 8.0) * r + 1.0)


@numba.njit(cache=True, fastmath=True)
def _gathered(kind, x, y, z, gx, gy, gz, gw, inv):
    """One point against a gathered list: a branch-free loop per kernel, vectorised
    (fastmath lets the compiler reorder the sum)."""
    s = 0.0
    if kind == 0:
        for m in range(gx.shape[0]):
            dx, dy, dz = x - gx[m], y - gy[m], z - gz[m]
            r = np.sqrt(dx * dx + dy * dy + dz * dz) * inv
            t = max(1.0 - r, 0.0)
            t2 = t * t
            s += gw[m] * (t2 * t2 * (4.0 * r + 1.0))
        return s
    for m in range(gx.shape[0]):
        dx, dy, dz = x - gx[m], y - gy[m], z - gz[m]
        s += gw[m] * _phi_masked(kind, np.sqrt(dx * dx + dy * dy + dz * dz) * inv)
    return s


@numba.njit(cache=True, inline="always")
def _spread(v):
    """The 21 low bits of ``v`` spread to every third bit (for Morton keys)."""
    v &= 0x1FFFFF
    v = (v | (v << 32)) & 0x1F00000000FFFF
    v = (v | (v << 16)) & 0x1F0000FF0000FF
    v = (v | (v << 8)) & 0x100F00F00F00F00F
    v = (v | (v << 4)) & 0x10C30C30C30C30C3
    v = (v | (v << 2)) & 0x1249249249249249
    return v


@numba.njit(cache=True, parallel=True)
def _morton(points):
    """Morton keys of the points on a power-of-two lattice from their low corner, fine
    enough that 21 bits per axis cover them; and the lattice edge."""
    n = points.shape[0]
    lo = np.empty(3)
    hi = np.empty(3)
    for k in range(3):
        lo[k], hi[k] = points[0, k], points[0, k]
    for i in range(n):
        for k in range(3):
            lo[k] = min(lo[k], points[i, k])
            hi[k] = max(hi[k], points[i, k])
    extent = max(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2])
    q = 2.0 ** np.ceil(np.log2(extent / 2.0 ** 20)) if extent > 0 else 1.0
    inv_q = 1.0 / q
    keys = np.empty(n, dtype=np.int64)
    for i in numba.prange(n):
        a = np.int64((points[i, 0] - lo[0]) * inv_q)
        b = np.int64((points[i, 1] - lo[1]) * inv_q)
        c = np.int64((points[i, 2] - lo[2]) * inv_q)
        keys[i] = (_spread(a) << 2) | (_spread(b) << 1) | _spread(c)
    return keys, q


@numba.njit(cache=True)
def _runs(keys, shift, chunk):
    """Starts of the runs of equal ``keys >> shift`` in sorted ``keys`` (runs longer than
    ``chunk`` cut into pieces, so that big groups still spread over the threads), and
    the run count before cutting."""
    n = keys.shape[0]
    starts = np.empty(n + 1, dtype=np.int64)
    r = 0
    groups = 0
    first = 0
    for i in range(n):
        if i == 0 or (keys[i] >> shift) != (keys[i - 1] >> shift):
            starts[r] = i
            r += 1
            groups += 1
            first = i
        elif i - first == chunk:
            starts[r] = i
            r += 1
            first = i
    starts[r] = n
    return starts[:r + 1].copy(), groups


@numba.njit(cache=True, inline="always")
def _group_box(lo, hi, order, k0, k1):
    """The box ``(x0, y0, z0, x1, y1, z1)`` of the rows ``order[k0:k1]``: ``lo``'s low
    corners to ``hi``'s high ones (for points, pass them as both)."""
    x0, y0, z0 = np.inf, np.inf, np.inf
    x1, y1, z1 = -np.inf, -np.inf, -np.inf
    for k in range(k0, k1):
        i = order[k]
        x0, x1 = min(x0, lo[i, 0]), max(x1, hi[i, 0])
        y0, y1 = min(y0, lo[i, 1]), max(y1, hi[i, 1])
        z0, z1 = min(z0, lo[i, 2]), max(z1, hi[i, 2])
    return x0, y0, z0, x1, y1, z1


@numba.njit(cache=True, inline="always")
def _gather(x0, y0, z0, x1, y1, z1, reach, centers, w, rho, tkeys, tslot, mask, start, count, index=False):
    """The centres (coordinate columns), weights and indices within ``reach`` of the box
    ``[x0, x1] x [y0, y1] x [z0, z1]``, from the table's cells (edge ``rho``) that the
    box grown by ``reach`` meets, or from every centre where those cells outnumber them;
    in the table's order (cells in key order, then their runs); the indices only when
    ``index`` (else an empty array)."""
    inv = 1.0 / rho
    reach2 = reach * reach
    a0 = np.int64(np.floor((x0 - reach) * inv)) + _OFF
    b0 = np.int64(np.floor((y0 - reach) * inv)) + _OFF
    c0 = np.int64(np.floor((z0 - reach) * inv)) + _OFF
    a1 = np.int64(np.floor((x1 + reach) * inv)) + _OFF
    b1 = np.int64(np.floor((y1 + reach) * inv)) + _OFF
    c1 = np.int64(np.floor((z1 + reach) * inv)) + _OFF
    scan = (a1 - a0 + 1) * (b1 - b0 + 1) * (c1 - c0 + 1) > centers.shape[0]
    total = centers.shape[0]
    if not scan:
        total = 0
        for a in range(a0, a1 + 1):
            for b in range(b0, b1 + 1):
                base = (a * _MUL + b) * _MUL
                for c in range(c0, c1 + 1):
                    slot = _lookup(base + c, tkeys, tslot, mask)
                    if slot >= 0:
                        total += count[slot]
    gx = np.empty(total)
    gy = np.empty(total)
    gz = np.empty(total)
    gw = np.empty(total)
    gi = np.empty(total if index else 0, dtype=np.int64)
    n = 0
    if scan:
        a0, a1, b0, b1, c0, c1 = 0, 0, 0, 0, 0, 0      # one pass over every centre below
    for a in range(a0, a1 + 1):
        for b in range(b0, b1 + 1):
            base = (a * _MUL + b) * _MUL
            for c in range(c0, c1 + 1):
                m0, m1 = 0, centers.shape[0]
                if not scan:
                    slot = _lookup(base + c, tkeys, tslot, mask)
                    if slot < 0:
                        continue
                    m0, m1 = start[slot], start[slot] + count[slot]
                for m in range(m0, m1):
                    cx, cy, cz = centers[m, 0], centers[m, 1], centers[m, 2]
                    dx = max(x0 - cx, 0.0, cx - x1)     # the centre's distance from the box
                    dy = max(y0 - cy, 0.0, cy - y1)
                    dz = max(z0 - cz, 0.0, cz - z1)
                    if dx * dx + dy * dy + dz * dz < reach2:
                        gx[n] = cx
                        gy[n] = cy
                        gz[n] = cz
                        gw[n] = w[m]
                        if index:
                            gi[n] = m
                        n += 1
    return gx[:n], gy[:n], gz[:n], gw[:n], gi[:n] if index else gi


@numba.njit(cache=True, parallel=True)
def _block_sum(points, order, starts, centers, w, rho, tkeys, tslot, mask, start, count, kind, out):
    inv = 1.0 / rho
    for q in numba.prange(starts.shape[0] - 1):
        k0, k1 = starts[q], starts[q + 1]
        x0, y0, z0, x1, y1, z1 = _group_box(points, points, order, k0, k1)     # the group's own box
        gx, gy, gz, gw, _ = _gather(x0, y0, z0, x1, y1, z1, rho, centers, w, rho, tkeys, tslot, mask, start, count)
        if gx.shape[0] == 0:
            continue
        for k in range(k0, k1):
            i = order[k]
            out[i] += _gathered(kind, points[i, 0], points[i, 1], points[i, 2], gx, gy, gz, gw, inv)


@numba.njit(cache=True, parallel=True, fastmath=True)
def _taylor_block(c, r, order, starts, centers, w, rho, tkeys, tslot, mask, start, count, kind, val, grad, hess,
                  absw):
    inv = 1.0 / rho
    inv2 = inv * inv
    inv4 = inv2 * inv2
    for q in numba.prange(starts.shape[0] - 1):
        k0, k1 = starts[q], starts[q + 1]
        x0, y0, z0, x1, y1, z1 = _group_box(c, c, order, k0, k1)
        rmax = 0.0
        for k in range(k0, k1):
            rmax = max(rmax, r[order[k]])
        gx, gy, gz, gw, _ = _gather(x0, y0, z0, x1, y1, z1, rho + rmax, centers, w, rho, tkeys, tslot, mask, start,
                                 count)
        for k in range(k0, k1):
            i = order[k]
            x, y, z = c[i, 0], c[i, 1], c[i, 2]
            reach = rho + r[i]
            reach2 = reach * reach
            f = gxx = gyy = gzz = hxx = hyy = hzz = hxy = hxz = hyz = aw = 0.0
            for m in range(gx.shape[0]):
                dx, dy, dz = x - gx[m], y - gy[m], z - gz[m]
                d2 = dx * dx + dy * dy + dz * dz
                wm = gw[m]
                aw += abs(wm) if d2 < reach2 else 0.0
                s = min(np.sqrt(d2) * inv, 1.0)
                p, a, b = _taylor_masked(kind, s, s if d2 > 0.0 else 1.0)
                f += wm * p
                a *= wm * inv2
                b *= wm * inv4
                gxx += a * dx
                gyy += a * dy
                gzz += a * dz
                hxx += a + b * dx * dx
                hyy += a + b * dy * dy
                hzz += a + b * dz * dz
                hxy += b * dx * dy
                hxz += b * dx * dz
                hyz += b * dy * dz
            val[i] += f
            grad[i, 0] += gxx
            grad[i, 1] += gyy
            grad[i, 2] += gzz
            hess[i, 0] += hxx
            hess[i, 1] += hyy
            hess[i, 2] += hzz
            hess[i, 3] += hxy
            hess[i, 4] += hxz
            hess[i, 5] += hyz
            absw[i] = aw


@numba.njit(cache=True, parallel=True, fastmath=True)
def _interval_block(lo, hi, order, starts, centers, w, rho, tkeys, tslot, mask, start, count, kind, flo, fhi):
    inv = 1.0 / rho
    for q in numba.prange(starts.shape[0] - 1):
        k0, k1 = starts[q], starts[q + 1]
        x0, y0, z0, x1, y1, z1 = _group_box(lo, hi, order, k0, k1)
        gx, gy, gz, gw, _ = _gather(x0, y0, z0, x1, y1, z1, rho, centers, w, rho, tkeys, tslot, mask, start, count)
        for k in range(k0, k1):
            i = order[k]
            lx, ly, lz, hx, hy, hz = lo[i, 0], lo[i, 1], lo[i, 2], hi[i, 0], hi[i, 1], hi[i, 2]
            slo = shi = 0.0
            for m in range(gx.shape[0]):
                cx, cy, cz = gx[m], gy[m], gz[m]
                nx, ny, nz = max(lx - cx, 0.0, cx - hx), max(ly - cy, 0.0, cy - hy), max(lz - cz, 0.0, cz - hz)
                fx, fy, fz = max(cx - lx, hx - cx), max(cy - ly, hy - cy), max(cz - lz, hz - cz)
                t0 = _phi_masked(kind, np.sqrt(fx * fx + fy * fy + fz * fz) * inv)     # at the farthest point
                t1 = _phi_masked(kind, np.sqrt(nx * nx + ny * ny + nz * nz) * inv)     # at the nearest
                wp, wn = max(gw[m], 0.0), min(gw[m], 0.0)
                slo += wp * t0 + wn * t1
                shi += wp * t1 + wn * t0
            flo[i] += slo
            fhi[i] += shi


GROUP_POINTS = 64    # points a group should hold on average before its list is gathered
GROUP_BOXES = 8      # the same for boxes (intervals)
GROUP_CHUNK = 1024   # points a thread takes of one group at a time
GROUP_EDGE = 0.5     # a group's cube edge, at most, against the support radius


def _grouping(p, groups):
    """The points' Morton order (:func:`_morton`), made once per evaluation:
    ``(order, sorted keys, lattice edge)``."""
    got = groups.get("morton")
    if got is None:
        keys, q = _morton(p)
        order = np.argsort(keys)
        got = groups["morton"] = (order, keys[order], q)
    return got


def add_block_sum(table, points, out, kind, groups=None):
    """Add ``sum_j w_j phi(|x_i - c_j| / rho)`` to ``out`` (in place), block-gathered.

    The points are sorted once along a Morton curve (shared by the levels of one
    evaluation through ``groups``) and grouped by its aligned cubes: of edge the power
    of two at or below ``GROUP_EDGE rho``, doubled while the groups hold fewer than
    :data:`GROUP_POINTS` points on average, up to ``2 rho``.  For each group, the centres
    within ``rho`` of the box of its points are gathered once into contiguous arrays
    (from the table's cells that the box grown by ``rho`` meets), and every point of the group is
    summed against that list without a branch (terms beyond the support are exact
    zeros), a loop the compiler vectorises.  Parallel over groups.  Same terms as
    :meth:`CellTable.add_sum`, summed in another order (equal to rounding).

    Parameters
    ----------
    table : CellTable
        The level's centres and weights, bucketed by cells of edge ``rho`` (the support).
    points : (N, 3) array_like of float
    out : (N,) ndarray of float64
        Accumulator, updated in place.
    kind : int
        Kernel code, ``KERNELS[name]``.
    groups : dict, optional
        The points' Morton order and runs, filled and reused across the levels of one
        evaluation (the same points).
    """
    p = np.ascontiguousarray(points, dtype=np.float64)
    if len(p) == 0:
        return
    order, starts = _group_runs(p, groups, table.rho, GROUP_POINTS)
    _block_sum(p, order, starts, table.centers, table.weights, table.rho, table.tkeys, table.tslot,
               table.mask, table.start, table.count, kind, out)


def _group_runs(p, groups, rho, min_count):
    """``(order, run starts)`` of the points ``p`` grouped by aligned cubes of their
    Morton order: of edge the power of two at or below ``GROUP_EDGE rho``, doubled while
    the groups hold fewer than ``min_count`` points on average, up to ``2 rho``; runs
    over :data:`GROUP_CHUNK` cut into pieces.  ``groups`` (a dict, or None) keeps the
    order and the runs for other levels with the same points."""
    groups = {} if groups is None else groups
    order, keys, q = _grouping(p, groups)
    s = int(np.clip(np.floor(np.log2(GROUP_EDGE * rho / q)), 0, 21))
    while True:
        if s not in groups:
            groups[s] = _runs(keys, 3 * s, GROUP_CHUNK)
        starts, n_groups = groups[s]
        if len(p) >= min_count * n_groups or q * 2.0 ** s >= 2 * rho or s >= 21:
            return order, starts
        s += 1                                          # groups too small: coarser groups


# -- the naive global polyharmonic spline (the paper's baseline) ---------------------------

# The interval's far field: centres farther than FAR_RATIO half-diagonals from a box's
# centre enter to second order (their summed Hessian keeps the cancellation of the
# weights' signs), with the third-order remainder of |y| along a segment:
# |d^3/ds^3 |y|| <= (2 / sqrt 3) / |y|^2, so |remainder| <= (1 / 6)(2 / sqrt 3) rho^3 /
# (r - rho)^2 = 0.19245.. rho^3 / (r - rho)^2 (rounded up).
FAR_RATIO = 2.0
THIRD_ORDER = 0.1925

@numba.njit(cache=True, parallel=True, fastmath=True)
def _global_sum(points, cx, cy, cz, w, cubic, shift, scale, poly, out):
    n = cx.shape[0]
    for i in numba.prange(points.shape[0]):
        x, y, z = points[i, 0], points[i, 1], points[i, 2]
        s = 0.0
        if cubic:
            for m in range(n):
                dx, dy, dz = x - cx[m], y - cy[m], z - cz[m]
                r = np.sqrt(dx * dx + dy * dy + dz * dz)
                s += w[m] * (r * r * r)
        else:
            for m in range(n):
                dx, dy, dz = x - cx[m], y - cy[m], z - cz[m]
                s -= w[m] * np.sqrt(dx * dx + dy * dy + dz * dz)
        out[i] = (s + poly[0] + poly[1] * (x - shift[0]) / scale[0] + poly[2] * (y - shift[1]) / scale[1]
                  + poly[3] * (z - shift[2]) / scale[2])


def coordinate_columns(points):
    """``(N, 3)`` points as three contiguous coordinate arrays (the vectorised loops
    read them unit-stride: 2.3x faster than reading the rows of ``(N, 3)``)."""
    p = np.asarray(points, dtype=np.float64)
    return tuple(np.ascontiguousarray(p[:, k]) for k in range(3))


def global_sum(points, centers, weights, cubic, shift, scale, poly, columns=None):
    """The global polyharmonic spline ``sum_j w_j phi(|x - c_j|) + p(x)`` at ``points``.

    ``phi(r) = -r`` (``cubic`` False) or ``r^3``; ``p(x) = poly[0] + sum_k poly[k + 1]
    (x_k - shift_k) / scale_k``.  Every point against every centre, in parallel over
    points (numba, a vectorised loop over the centres' coordinate columns).

    Parameters
    ----------
    columns : tuple of three (N,) ndarray, optional
        The centres' coordinates as contiguous columns (``coordinate_columns(centers)``), when the
        caller keeps them; made here otherwise.

    Returns
    -------
    (N,) ndarray of float64
    """
    p = np.ascontiguousarray(points, dtype=np.float64)
    out = np.empty(len(p))
    cx, cy, cz = coordinate_columns(centers) if columns is None else columns
    _global_sum(p, cx, cy, cz, np.ascontiguousarray(weights, dtype=np.float64),
                bool(cubic), np.asarray(shift, np.float64), np.asarray(scale, np.float64),
                np.asarray(poly, np.float64), out)
    return out


@numba.njit(cache=True, parallel=True, fastmath=True)
def _global_interval(lo, hi, cx, cy, cz, w, shift, scale, poly, lip, flo, fhi):
    n = cx.shape[0]
    for b in numba.prange(lo.shape[0]):
        x, y, z = 0.5 * (lo[b, 0] + hi[b, 0]), 0.5 * (lo[b, 1] + hi[b, 1]), 0.5 * (lo[b, 2] + hi[b, 2])
        # half extents from the rounded centre (0.5 (hi - lo) around it need not cover the
        # box far from the origin)
        hx, hy, hz = max(hi[b, 0] - x, x - lo[b, 0]), max(hi[b, 1] - y, y - lo[b, 1]), max(hi[b, 2] - z, z - lo[b, 2])
        rho2 = hx * hx + hy * hy + hz * hz
        rho = np.sqrt(rho2)
        cabs = abs(x) + abs(y) + abs(z)   # the differences x - c_j round at this scale
        s = 0.0
        gx = 0.0
        gy = 0.0
        gz = 0.0
        up = 0.0           # sum over w > 0 of w tau: what the curvature can take away
        down = 0.0         # sum over w < 0 of |w| tau: what it can add
        near_up = 0.0      # the same over the centres within FAR_RATIO rho only
        near_down = 0.0
        axx = ayy = azz = axy = axz = ayz = 0.0    # sum over the far centres of w H_j
        rem = 0.0          # sum over the far centres of |w| (the third-order remainder's bound)
        mag = 0.0          # sum |w| (r + rho): the scale of the rounding errors
        sw = 0.0           # sum |w|
        for m in range(n):
            dx, dy, dz = x - cx[m], y - cy[m], z - cz[m]
            r = np.sqrt(dx * dx + dy * dy + dz * dz)
            wm = w[m]
            s -= wm * r
            inv = 1.0 / max(r, 1e-300)
            ux, uy, uz = dx * inv, dy * inv, dz * inv
            gx -= wm * ux
            gy -= wm * uy
            gz -= wm * uz
            tau = min(2.0 * rho, rho2 / (2.0 * max(r - rho, 1e-300)))
            wp, wn = max(wm, 0.0), max(-wm, 0.0)
            up += wp * tau
            down += wn * tau
            if r > FAR_RATIO * rho:
                a = wm * inv
                axx += a * (1.0 - ux * ux)
                ayy += a * (1.0 - uy * uy)
                azz += a * (1.0 - uz * uz)
                axy -= a * ux * uy
                axz -= a * ux * uz
                ayz -= a * uy * uz
                g = r - rho
                rem += abs(wm) / (g * g)
            else:
                near_up += wp * tau
                near_down += wn * tau
            mag += abs(wm) * (r + rho)
            sw += abs(wm)
        ax, ay, az = poly[1] / scale[0], poly[2] / scale[1], poly[3] / scale[2]
        lin0 = poly[0] + ax * (x - shift[0]) + ay * (y - shift[1]) + az * (z - shift[2])
        v = s + lin0
        lin = abs(gx + ax) * hx + abs(gy + ay) * hy + abs(gz + az) * hz
        # the far centres to second order: half |d^T A d| <= half sum_kl |A_kl| h_k h_l,
        # plus the remainder
        quad = 0.5 * (abs(axx) * hx * hx + abs(ayy) * hy * hy + abs(azz) * hz * hz
                      + 2.0 * (abs(axy) * hx * hy + abs(axz) * hx * hz + abs(ayz) * hy * hz))
        far = quad + THIRD_ORDER * rho2 * rho * rem
        err = 8.0 * (n + 8) * 1.2e-16 * (mag + abs(lin0) + (abs(ax) + abs(ay) + abs(az)) * (rho + abs(x - shift[0])
                                          + abs(y - shift[1]) + abs(z - shift[2])))
        err += 4.0 * 1.2e-16 * (sw + abs(ax) + abs(ay) + abs(az)) * cabs + 1e-300   # x - c_j at |x|'s scale
        flo[b] = max(v - lin - min(up, near_up + far), v - lip * rho) - err   # never wider than Lipschitz
        fhi[b] = min(v + lin + min(down, near_down + far), v + lip * rho) + err


def global_interval(lo, hi, centers, weights, shift, scale, poly, columns=None, lipschitz=np.inf):
    """Proven bounds of the global spline with ``phi = -r`` over each of ``B`` boxes.

    With ``c`` a box's centre, ``d = x - c`` (``|d| <= rho``, half the box's diagonal) and
    ``u_j`` the unit vector from centre ``c_j`` to ``c``, ``|x - c_j| = |c - c_j| + u_j.d +
    t_j`` where ``0 <= t_j <= tau_j = min(2 rho, rho^2 / (2 (|c - c_j| - rho)))`` (``|.|`` is
    convex, its Hessian at ``y`` has norm ``1 / |y|``; the triangle inequality gives ``2
    rho`` for the centres within ``rho``).  So ``f(x) = f(c) + grad f(c).d - sum_j w_j t_j``
    lies within ``f(c) -+ sum_k |df/dx_k| half_k``, less ``sum_{w_j > 0} w_j tau_j`` below
    and plus ``sum_{w_j < 0} |w_j| tau_j`` above: the value and gradient keep the
    cancellation of the spline's large weights of both signs, which a Lipschitz bound
    ``sum |w|`` loses.  The centres farther than ``FAR_RATIO rho`` may instead enter to
    second order, ``t_j = d.H_j d / 2 + R_j`` with ``H_j = (I - u_j u_j^T) / |c - c_j|``:
    their sum ``A = sum w_j H_j`` keeps the cancellation in the curvature too, ``|d.A d|
    <= sum_kl |A_kl| half_k half_l``, and ``|R_j| <= 0.1925 rho^3 / (|c - c_j| - rho)^2``
    (``THIRD_ORDER``); each side takes the tighter of the two.  Met with ``f(c) -+
    lipschitz rho`` and widened by a bound on the rounding of the sums.  One pass over
    the centres per box (numba, parallel over boxes).

    Parameters
    ----------
    lo, hi : (B, 3) array_like of float
        Box corners, world units.
    centers, weights, shift, scale, poly, columns
        As :func:`global_sum` (``phi = -r``).
    lipschitz : float
        A proven bound on the gradient's norm, if any.

    Returns
    -------
    flo, fhi : (B,) ndarray of float64
    """
    lo = np.ascontiguousarray(lo, dtype=np.float64)
    hi = np.ascontiguousarray(hi, dtype=np.float64)
    flo, fhi = np.empty(len(lo)), np.empty(len(lo))
    cx, cy, cz = coordinate_columns(centers) if columns is None else columns
    _global_interval(lo, hi, cx, cy, cz, np.ascontiguousarray(weights, dtype=np.float64),
                     np.asarray(shift, np.float64), np.asarray(scale, np.float64), np.asarray(poly, np.float64),
                     float(lipschitz), flo, fhi)
    return flo, fhi


@numba.njit(cache=True, parallel=True, fastmath=True)
def _global_matvec(px, py, pz, cubic, xt, out):
    n = px.shape[0]
    k = xt.shape[0]
    for i in numba.prange(n):
        xi, yi, zi = px[i], py[i], pz[i]
        if k == 1:
            x0 = xt[0]
            s = 0.0
            for j in range(n):
                dx, dy, dz = xi - px[j], yi - py[j], zi - pz[j]
                r = np.sqrt(dx * dx + dy * dy + dz * dz)
                s += (r * r * r if cubic else -r) * x0[j]
            out[0, i] = s
        else:
            for c in range(0, k, 4):           # four columns per pass over the centres
                x0, x1 = xt[c], xt[min(c + 1, k - 1)]
                x2, x3 = xt[min(c + 2, k - 1)], xt[min(c + 3, k - 1)]
                s0 = s1 = s2 = s3 = 0.0
                for j in range(n):
                    dx, dy, dz = xi - px[j], yi - py[j], zi - pz[j]
                    r = np.sqrt(dx * dx + dy * dy + dz * dz)
                    a = r * r * r if cubic else -r
                    s0 += a * x0[j]
                    s1 += a * x1[j]
                    s2 += a * x2[j]
                    s3 += a * x3[j]
                out[c, i] = s0
                if c + 1 < k:
                    out[c + 1, i] = s1
                if c + 2 < k:
                    out[c + 2, i] = s2
                if c + 3 < k:
                    out[c + 3, i] = s3


def global_matvec(points, cubic, x):
    """``A x`` for the global spline's kernel matrix ``A_ij = phi(|x_i - x_j|)``
    (``-r`` or ``r^3``), its entries computed on the fly (no ``N x N`` array).

    Parameters
    ----------
    points : (N, 3) array_like of float
    cubic : bool
    x : (N,) or (N, K) array_like of float

    Returns
    -------
    ndarray of float64, the shape of ``x``
    """
    x = np.asarray(x, dtype=np.float64)
    xt = np.ascontiguousarray(x.reshape(len(x), -1).T)
    out = np.empty_like(xt)
    _global_matvec(*coordinate_columns(points), bool(cubic), xt, out)
    return out.T.reshape(x.shape)


@numba.njit(cache=True, inline="always", fastmath=True)
def _projected_column(j, px, py, pz, cubic, v, y, col):
    """Column ``j`` (rows ``j..M-1``) of the projected matrix; see :func:`global_projected`."""
    jj = j + 4
    xj, yj, zj = px[jj], py[jj], pz[jj]
    v0, v1, v2, v3 = v[0, jj], v[1, jj], v[2, jj], v[3, jj]
    y0, y1, y2, y3 = y[0, jj], y[1, jj], y[2, jj], y[3, jj]
    va, vb, vc, vd = v[0], v[1], v[2], v[3]
    ya, yb, yc, yd = y[0], y[1], y[2], y[3]
    for i in range(j, col.shape[0]):
        ii = i + 4
        dx, dy, dz = px[ii] - xj, py[ii] - yj, pz[ii] - zj
        r = np.sqrt(dx * dx + dy * dy + dz * dz)
        a = r * r * r if cubic else -r
        col[i] = a - (va[ii] * y0 + vb[ii] * y1 + vc[ii] * y2 + vd[ii] * y3
                      + ya[ii] * v0 + yb[ii] * v1 + yc[ii] * v2 + yd[ii] * v3)


@numba.njit(cache=True, parallel=True, fastmath=True)
def _global_projected(px, py, pz, cubic, v, y, out):
    m = out.shape[0]
    for k in numba.prange((m + 1) // 2):    # columns k and m-1-k together: even work per thread
        j = np.int64(k)
        _projected_column(j, px, py, pz, cubic, v, y, out[:, j])
        if m - 1 - j != j:
            _projected_column(m - 1 - j, px, py, pz, cubic, v, y, out[:, m - 1 - j])


def global_projected(points, cubic, v, y, out):
    """Fill the lower triangle of ``out`` (``(N-4, N-4)``, Fortran order, float32 or
    float64) with ``(A - V Y^T - Y V^T)[4:, 4:]``, ``A_ij = phi(|x_i - x_j|)``.

    With ``Q = I - V T V^T`` the Householder reflectors of the polynomial block ``P``
    (``Q^T P = [R; 0]``) and ``Y = A V T - V T^T (V^T A V) T / 2``, that is the block of
    ``Q^T A Q`` on the null space of ``P^T``: the kernel matrix projected onto the
    weights the polynomial's side conditions allow.  The entries are computed on the
    fly, two columns per task (from both ends, so that the triangle's work splits
    evenly).

    Parameters
    ----------
    points : (N, 3) array_like of float
    cubic : bool
    v, y : (N, 4) array_like of float
    out : (N-4, N-4) ndarray, Fortran order
        Only its lower triangle (diagonal included) is written.
    """
    _global_projected(*coordinate_columns(points), bool(cubic), np.ascontiguousarray(np.asarray(v, np.float64).T),
                      np.ascontiguousarray(np.asarray(y, np.float64).T), out)


@numba.njit(cache=True, parallel=True)
def _global_matrix(pts, cubic, m):
    n = pts.shape[0]
    for i in numba.prange(n):
        for j in range(n):
            dx, dy, dz = pts[i, 0] - pts[j, 0], pts[i, 1] - pts[j, 1], pts[i, 2] - pts[j, 2]
            r = np.sqrt(dx * dx + dy * dy + dz * dz)
            m[i, j] = r * r * r if cubic else -r


def global_matrix(points, cubic, out):
    """Fill ``out[:N, :N]`` with ``phi(|x_i - x_j|)`` (``-r`` or ``r^3``), in parallel."""
    _global_matrix(np.ascontiguousarray(points, dtype=np.float64), bool(cubic), out)
