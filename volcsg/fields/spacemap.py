"""Space mapping by a volume spline of control-point displacements (paper, section 2).

Control points ``q_i`` (non-deformed object) and destinations ``d_i`` (deformed
object), ``i = 1..M``, in R^n (n = 2 or 3).  The volume spline ``U: R^n -> R^n``
interpolates the displacements ``h_i = q_i - d_i`` at the destinations,
``U(d_i) = h_i``, and minimises the order-``m`` bending energy

    Phi(U) = int sum_{|a| = m} m!/a! (D^a U)^2,

whose minimiser is a combination of the functional's Green's function plus a
polynomial of degree ``m - 1`` (Duchon 1977; Bookstein 1989 for n = 2, m = 2):

* n = 2:  ``phi(r) = (-1)^(m+1+n/2) r^(2m-2) log r``  (m = 2: the thin-plate spline ``r^2 log r``)
* n = 3:  ``phi(r) = (-1)^(m-(n-1)/2) r^(2m-3)``      (m = 2: ``-r``; m = 3: ``r^3``)

with the signs that make the energy ``w^T K w`` positive.  ``2m > n`` is required.
The inverse mapping ``q = U(d) + d`` carries a point of the deformed space back to the
original one, so a Shape ``f`` is warped as ``f'(x) = f(x + U(x))``
(:meth:`SpaceMap.warp`).  ``bending_energy() = sum over components of h^T A^-1 h``,
with ``A^-1`` the upper-left M x M block of the inverse of the spline's system matrix
(Bookstein's bending-energy matrix): zero exactly for affine displacements.  The
paper found m = 3 folds over the blended area, so the default is m = 2.

Folding: the inverse map ``x -> x + U(x)`` folds where the determinant of its
Jacobian ``I + grad U`` is ``<= 0`` (:meth:`SpaceMap.jacobian_det`).
"""
from __future__ import annotations

from itertools import combinations_with_replacement

import numba
import numpy as np

from ..errors import BoundsError, ParameterError
from ..shapes import program
from ..shapes.base import Shape
from ..shapes.ops import POWI


def _check(name, a, n=None):
    a = np.asarray(a, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] not in (2, 3) or (n is not None and a.shape[1] != n):
        raise ParameterError(f"{name} must have shape (M, 2) or (M, 3), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ParameterError(f"{name} must be finite")
    return a


@numba.njit(cache=True, parallel=True)
def _kernel_sum(x, d, w, sign, k):
    """``sum_j w_j phi(|x_i - d_j|)`` for ``phi(r) = sign r^k`` (odd dimensions), each
    distance from the difference (no cancellation near a node), ``(N, C)``."""
    out = np.zeros((x.shape[0], w.shape[1]))
    for i in numba.prange(x.shape[0]):
        for j in range(d.shape[0]):
            r = np.sqrt((x[i, 0] - d[j, 0]) ** 2 + (x[i, 1] - d[j, 1]) ** 2 + (x[i, 2] - d[j, 2]) ** 2)
            v = sign * r ** k
            for c in range(w.shape[1]):
                out[i, c] += v * w[j, c]
    return out


@numba.njit(cache=True, parallel=True)
def _kernel_jacobian(x, d, w, sign, k):
    """``sum_j w_jc phi'(r)/r (x_i - d_j)_k`` for ``phi(r) = sign r^k``, ``(N, C, 3)``
    (a term at ``r = 0`` has zero gradient)."""
    out = np.zeros((x.shape[0], w.shape[1], 3))
    for i in numba.prange(x.shape[0]):
        for j in range(d.shape[0]):
            e0, e1, e2 = x[i, 0] - d[j, 0], x[i, 1] - d[j, 1], x[i, 2] - d[j, 2]
            r = np.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
            if r == 0.0:
                continue
            g = sign * k * r ** (k - 2)
            for c in range(w.shape[1]):
                gw = g * w[j, c]
                out[i, c, 0] += gw * e0
                out[i, c, 1] += gw * e1
                out[i, c, 2] += gw * e2
    return out


def monomials(n, degree):
    """Exponent tuples of the monomials of total degree <= ``degree`` in n variables.

    Parameters
    ----------
    n : int
        Number of variables.
    degree : int
        Largest total degree.

    Returns
    -------
    (P, n) ndarray of int64
        One row of exponents per monomial, by increasing total degree (the constant
        first).
    """
    out = []
    for d in range(degree + 1):
        for combo in combinations_with_replacement(range(n), d):
            e = [0] * n
            for k in combo:
                e[k] += 1
            out.append(tuple(e))
    return np.array(out, dtype=np.int64)


class SpaceMap:
    """The volume spline ``U`` with ``U(d_i) = q_i - d_i`` (see the module docstring).

    Calling the map is :meth:`displacement`: ``sm(x) = U(x)``.

    Parameters
    ----------
    q : (M, n) array_like
        Control points on the non-deformed object (n = 2 or 3, world units).
    d : (M, n) array_like
        Their destinations; must be distinct.
    m : int
        Order of the bending energy (``2m > n``); 2 by default.

    Attributes
    ----------
    n, m : int
        Dimension and order.
    q, d, h : (M, n) ndarray of float64
        Control points, destinations and displacements ``h = q - d``.
    w : (M, n) ndarray of float64
        Kernel weights.
    a : (P, n) ndarray of float64
        Coefficients of the polynomial part (degree ``m - 1``, monomials ``powers``).
    energy_matrix : (M, M) ndarray of float64
        Bookstein's bending-energy matrix ``A^-1``.

    Raises
    ------
    ParameterError
        If ``q`` or ``d`` is not a finite ``(M, 2)`` or ``(M, 3)`` array, their shapes
        differ, ``m`` is not a whole number with ``2m > n``, two destinations coincide,
        there are fewer control points than polynomial terms, the destinations are
        degenerate for the polynomial part (all on a line or plane), or the system is
        singular.

    Notes
    -----
    As in the paper (section 2), ``U`` minimises the bending energy
    ``Phi(U) = int sum_{|a| = m} m!/a! (D^a U)^2`` subject to ``q_i = U(d_i) + d_i``.
    It is ``U(x) = sum_j w_j phi(|x - d_j|) + p(x)`` with ``phi`` the Green's
    function (n = 3, m = 2: ``phi(r) = -r``; n = 2, m = 2: ``r^2 log r``) and ``p`` a
    polynomial of degree ``m - 1``; ``(w, a)`` solve::

        [K  P] [w]   [h]
        [P' 0] [a] = [0],    K_ij = phi(|d_i - d_j|),  P_it = d_i^(powers_t).

    The bending energy is ``sum over components c of h_c^T A^-1 h_c`` with ``h = q - d``
    and ``A^-1`` the upper-left ``M x M`` block of the inverse system matrix.

    Examples
    --------
    >>> import numpy as np
    >>> d = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1.0]])
    >>> sm = SpaceMap(d + 0.5, d)          # a translation: affine, no bending
    >>> bool(np.allclose(sm.displacement(d), 0.5))
    True
    """

    def __init__(self, q, d, m=2):
        q = _check("control points q", q)
        d = _check("destinations d", d, q.shape[1])
        if q.shape != d.shape:
            raise ParameterError(f"q and d must match: got {q.shape} and {d.shape}")
        n = q.shape[1]
        if isinstance(m, bool) or not isinstance(m, (int, np.integer)) or 2 * m <= n:
            raise ParameterError(f"m must be a whole number with 2m > n = {n}, got {m!r}")
        _, first, counts = np.unique(d, axis=0, return_index=True, return_counts=True)
        if np.any(counts > 1):
            i = int(first[np.argmax(counts > 1)])
            raise ParameterError(f"duplicate destination control point {d[i].tolist()} (index {i})")
        self.n, self.m, self.q, self.d = n, int(m), q, np.ascontiguousarray(d)
        self.h = q - d
        self.powers = monomials(n, self.m - 1)
        M, P = len(d), len(self.powers)
        if M < P:
            raise ParameterError(f"need at least {P} control points for m = {m} in {n}-D, got {M}")
        K = self._phi(np.linalg.norm(d[:, None] - d[None], axis=2))
        Pm = self._poly(d)
        L = np.zeros((M + P, M + P))
        L[:M, :M], L[:M, M:], L[M:, :M] = K, Pm, Pm.T
        if np.linalg.matrix_rank(Pm) < P:
            raise ParameterError("the destinations are degenerate for the polynomial part "
                                 "(all on a line or plane): the spline is not unique")
        try:
            Linv = np.linalg.inv(L)
        except np.linalg.LinAlgError:
            raise ParameterError("the spline system is singular for these control points") from None
        sol = Linv @ np.vstack([self.h, np.zeros((P, n))])
        self.w, self.a = sol[:M], sol[M:]
        self._linv = Linv
        self.energy_matrix = Linv[:M, :M]           # Bookstein's bending-energy matrix A^-1

    def moved(self, q):
        """The spline with the same destinations ``d`` and new control points ``q``.

        The system matrix depends on ``d`` only, so its inverse is reused: one matrix
        product instead of an inversion (the blend's stretching steps move the same
        nodes many times).

        Parameters
        ----------
        q : (M, n) array_like of float
            New control points, in the order of ``d``.

        Returns
        -------
        SpaceMap
            Equal to ``SpaceMap(q, self.d, self.m)``.

        Raises
        ------
        ParameterError
            If ``q`` does not match ``d``'s shape or is not finite.
        """
        q = _check("control points q", q, self.n)
        if q.shape != self.d.shape:
            raise ParameterError(f"q and d must match: got {q.shape} and {self.d.shape}")
        new = object.__new__(SpaceMap)
        new.__dict__.update(self.__dict__)
        new.q, new.h = q, q - self.d
        sol = self._linv @ np.vstack([new.h, np.zeros((len(self.powers), self.n))])
        new.w, new.a = sol[:len(self.d)], sol[len(self.d):]
        return new

    # kernel and its derivative ----------------------------------------------------------
    @property
    def _sign(self):
        n, m = self.n, self.m
        return (-1.0) ** (m + 1 + n // 2) if n % 2 == 0 else (-1.0) ** (m - (n - 1) // 2)

    def _phi(self, r):
        k = 2 * self.m - self.n
        if self.n % 2 == 0:
            with np.errstate(divide="ignore", invalid="ignore"):
                v = np.where(r > 0, r ** k * np.log(np.where(r > 0, r, 1.0)), 0.0)
        else:
            v = r ** k
        return self._sign * v

    def _dphi_over_r(self, r):
        """``phi'(r) / r`` (0 where r = 0, where every such term has zero gradient)."""
        k = 2 * self.m - self.n
        safe = np.where(r > 0, r, 1.0)
        if self.n % 2 == 0:
            v = safe ** (k - 2) * (k * np.log(safe) + 1.0)
        else:
            v = k * safe ** (k - 2)
        return self._sign * np.where(r > 0, v, 0.0)

    def _poly(self, x):
        return np.prod(x[:, None, :] ** self.powers[None, :, :], axis=2)

    def _check_x(self, x):
        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        if x.ndim != 2 or x.shape[1] != self.n:
            raise ParameterError(f"points must have shape (N, {self.n}), got {x.shape}")
        return x

    # the map --------------------------------------------------------------------------
    def displacement(self, x, block=4096):
        """``U(x)``: ``(N, n)`` displacements at points ``x (N, n)``.

        Parameters
        ----------
        x : (N, n) or (n,) array_like of float
            Points in the deformed space.
        block : int
            Points per evaluation block (bounds the ``(block, M)`` temporaries).

        Returns
        -------
        (N, n) ndarray of float64
            ``U(x)``; ``U(d_i) = h_i`` at the destinations.

        Raises
        ------
        ParameterError
            If ``x`` does not have ``n`` columns.
        """
        x = self._check_x(x)
        if self.n == 3:                  # odd n: phi = sign r^k, summed by a compiled kernel
            return _kernel_sum(np.ascontiguousarray(x), self.d, np.ascontiguousarray(self.w), self._sign,
                               2 * self.m - self.n) + self._poly(x) @ self.a
        out = np.empty_like(x)
        for s in range(0, len(x), block):
            xs = x[s:s + block]
            out[s:s + block] = self._phi(self._distances(xs)) @ self.w + self._poly(xs) @ self.a
        return out

    def _distances(self, xs):
        """``|x - d_j|`` for points ``xs (B, n)``, ``(B, M)``: from ``|x|^2 + |d|^2 - 2 x.d``
        about the nodes' centre (one matrix product; 3x faster than the norm of the
        ``(B, M, n)`` differences), pairs within 1e-3 of the nodes' extent from their
        differences (where the expansion would cancel)."""
        c = self.d.mean(axis=0)
        dc = self.d - c
        xc = xs - c
        dd = np.sum(dc * dc, axis=1)
        r2 = np.sum(xc * xc, axis=1)[:, None] + dd[None] - 2.0 * (xc @ dc.T)
        # near a node the expansion cancels: those few pairs from their differences
        i, j = np.nonzero(r2 < 1e-6 * max(float(dd.max()), 1e-300))
        if len(i):
            r2[i, j] = np.sum((xs[i] - self.d[j]) ** 2, axis=1)
        return np.sqrt(np.maximum(r2, 0.0))

    __call__ = displacement

    def influence(self, x):
        """The matrix ``G`` with ``U'(x) = G @ h'`` for any node displacements ``h'``.

        The spline is linear in its data, so one matrix serves every candidate set of
        destinations (the genetic optimiser's whole population) at once.

        Parameters
        ----------
        x : (N, n) or (n,) array_like of float
            Points in the deformed space.

        Returns
        -------
        (N, M) ndarray of float64
            ``G = [phi(|x - d|), poly(x)] @ L^-1[:, :M]``; ``G @ self.h`` equals
            ``displacement(x)``.

        Raises
        ------
        ParameterError
            If ``x`` does not have ``n`` columns.
        """
        x = self._check_x(x)
        M = len(self.d)
        return np.hstack([self._phi(self._distances(x)), self._poly(x)]) @ self._linv[:, :M]

    def influence_gradient(self, x):
        """The matrices ``G_k`` with ``d U'(x) / d x_k = G_k @ h'`` for any node
        displacements ``h'``: the gradient of :meth:`influence`, analytically.

        Parameters
        ----------
        x : (N, n) or (n,) array_like of float
            Points in the deformed space.

        Returns
        -------
        (n, N, M) ndarray of float64
            ``I + sum_k`` of these times ``h'`` along ``k`` is the Jacobian the spline
            with displacements ``h'`` has at ``x`` (:meth:`jacobian` for ``self.h``).

        Raises
        ------
        ParameterError
            If ``x`` does not have ``n`` columns.
        """
        x = self._check_x(x)
        diff = x[:, None] - self.d[None]                            # (N, M, n)
        g = self._dphi_over_r(np.linalg.norm(diff, axis=2))          # (N, M)
        M = len(self.d)
        out = np.empty((self.n, len(x), M))
        for k in range(self.n):
            dpoly = np.zeros((len(x), len(self.powers)))
            for t, e in enumerate(self.powers):
                if e[k]:
                    ee = e.copy()
                    ee[k] -= 1
                    dpoly[:, t] = e[k] * np.prod(x ** ee, axis=1)
            out[k] = np.hstack([g * diff[:, :, k], dpoly]) @ self._linv[:, :M]
        return out

    def inverse(self, x):
        """The inverse mapping ``q = U(x) + x``: deformed-space points to original ones.

        Parameters
        ----------
        x : (N, n) or (n,) array_like of float

        Returns
        -------
        (N, n) ndarray of float64
            ``x + U(x)``; ``q_i`` at ``d_i``.

        Raises
        ------
        ParameterError
            If ``x`` does not have ``n`` columns.
        """
        x = self._check_x(x)
        return x + self.displacement(x)

    def jacobian(self, x, block=2048):
        """``I + grad U`` at ``x``: ``(N, n, n)``, rows the components of the map.

        Parameters
        ----------
        x : (N, n) or (n,) array_like of float
        block : int
            Points per evaluation block.

        Returns
        -------
        (N, n, n) ndarray of float64
            ``J[i, c, k] = d(x + U(x))_c / dx_k`` at ``x_i``, analytically.

        Raises
        ------
        ParameterError
            If ``x`` does not have ``n`` columns.
        """
        x = self._check_x(x)
        out = np.empty((len(x), self.n, self.n))
        for s in range(0, len(x), block):
            xs = x[s:s + block]
            if self.n == 3:
                jac = _kernel_jacobian(np.ascontiguousarray(xs), self.d, np.ascontiguousarray(self.w),
                                       self._sign, 2 * self.m - self.n)
            else:
                diff = xs[:, None] - self.d[None]                       # (B, M, n)
                g = self._dphi_over_r(np.linalg.norm(diff, axis=2))      # (B, M)
                # kernel part: sum_j w_jc phi'(r)/r (x - d_j)_k
                jac = np.einsum("bm,bmk,mc->bck", g, diff, self.w)
            # polynomial part: d/dx_k of prod x^e
            for t, e in enumerate(self.powers):
                for k in range(self.n):
                    if e[k] == 0:
                        continue
                    ee = e.copy()
                    ee[k] -= 1
                    dp = e[k] * np.prod(xs ** ee, axis=1)
                    jac[:, :, k] += dp[:, None] * self.a[t][None, :]
            out[s:s + block] = jac + np.eye(self.n)
        return out

    def jacobian_det(self, x):
        """Determinant of the inverse map's Jacobian; ``<= 0`` marks folding.

        Parameters
        ----------
        x : (N, n) or (n,) array_like of float

        Returns
        -------
        (N,) ndarray of float64
        """
        return np.linalg.det(self.jacobian(x))

    def bending_energy(self):
        """Bending energy ``sum_c h_c^T A^-1 h_c`` (paper, section 3); >= 0 up to rounding.

        Zero exactly when the displacements are an affine function of the destinations.

        Returns
        -------
        float
        """
        return float(np.einsum("mc,mk,kc->", self.h, self.energy_matrix, self.h))

    def warp(self, shape, bounds):
        """``shape`` seen through the map: ``f'(x) = f(x + U(x))`` (3-D maps only).

        ``bounds`` (a pair of 3-vectors) is required: where the warped solid lies
        depends on U everywhere, which no cheap argument bounds.

        Parameters
        ----------
        shape : Shape
        bounds : pair of (3,) array_like of float
            World box of the warped solid; the field is also clipped to it.

        Returns
        -------
        Mapped
            ``min(f(x + U(x)), box(x))`` with ``box`` the L-infinity field of ``bounds``
            (:func:`volcsg.shapes.base.inside_box`), so the solid never leaves them.  Its
            field program (:func:`lower_mapped`) bounds it by interval arithmetic on the
            map, so the sampler skips the blocks that cannot reach its surface.

        Raises
        ------
        ParameterError
            If ``shape`` is not a Shape, the map is not 3-D, or ``bounds`` is not finite
            with ``lo < hi``.
        BoundsError
            If ``bounds`` is None.
        """
        return Mapped(shape, self, bounds)


class Mapped(Shape):
    """A Shape warped by a :class:`SpaceMap`; its field program (:func:`lower_mapped`)
    bounds it by interval arithmetic on the map.

    ``f'(x) = min(f(x + U(x)), inside_box(x, lo, hi))``: the warped field, clipped to
    its bounds.  Built by :meth:`SpaceMap.warp`.
    """

    def __init__(self, shape, spacemap, bounds):
        if not isinstance(shape, Shape):
            raise ParameterError(f"warp() takes a Shape, got {type(shape).__name__}")
        if spacemap.n != 3:
            raise ParameterError("only a 3-D space map warps a Shape")
        if bounds is None:
            raise BoundsError("a warped shape needs bounds=(lo, hi): the map's reach is not bounded")
        lo, hi = (np.asarray(b, dtype=np.float64).reshape(3) for b in bounds)
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))) or np.any(lo >= hi):
            raise ParameterError(f"bounds must be finite with lo < hi, got {bounds!r}")
        self.child, self.map = shape, spacemap
        self.children = (shape,)
        super().__init__((lo, hi))


def lower_mapped(s, b, xyz):
    """``min(child(x + U(x)), inside_box(x))`` in opcodes: ``U``'s kernel sum in the order
    of :func:`_kernel_sum` (``sign r^k`` per destination, each distance from the
    difference), its polynomial part as the monomials of ``powers`` times ``a``; so the
    warped model has the intervals of its map and its child (the same values to rounding:
    numpy hands the polynomial's matrix product to BLAS)."""
    sm = s.map
    k = 2 * sm.m - sm.n
    terms = []
    for dj in sm.d:
        r = b.sqrt(b.add(b.add(b.square(b.sub(xyz[0], b.c(dj[0]))), b.square(b.sub(xyz[1], b.c(dj[1])))),
                         b.square(b.sub(xyz[2], b.c(dj[2])))))
        terms.append(b.mul(b.c(sm._sign), r if k == 1 else b.emit(POWI, r, imm=float(k))))
    monos = []
    for e in sm.powers:
        v = None
        for axis in range(3):
            for _ in range(int(e[axis])):
                v = xyz[axis] if v is None else b.mul(v, xyz[axis])
        monos.append(b.c(1.0) if v is None else v)
    mapped = []
    for c in range(3):
        u = None
        for j, t in enumerate(terms):
            wt = b.mul(t, b.c(sm.w[j, c]))
            u = wt if u is None else b.add(u, wt)
        poly = None
        for t, m in enumerate(monos):
            pt = b.mul(m, b.c(sm.a[t, c]))
            poly = pt if poly is None else b.add(poly, pt)
        mapped.append(b.add(xyz[c], b.add(u, poly)))
    lo, hi = s._bounds
    box = None
    for axis in range(3):
        side = b.min(b.sub(xyz[axis], b.c(lo[axis])), b.sub(b.c(hi[axis]), xyz[axis]))
        box = side if box is None else b.min(box, side)
    return b.min(b.lower(s.child, tuple(mapped)), box)


program.register(Mapped, lower_mapped)
