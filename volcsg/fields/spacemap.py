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

import numpy as np

from ..errors import BoundsError, ParameterError
from ..shapes.base import Shape, inside_box


def _check(name, a, n=None):
    a = np.asarray(a, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] not in (2, 3) or (n is not None and a.shape[1] != n):
        raise ParameterError(f"{name} must have shape (M, 2) or (M, 3), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ParameterError(f"{name} must be finite")
    return a


def monomials(n, degree):
    """Exponent tuples of the monomials of total degree <= ``degree`` in n variables."""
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

    Parameters
    ----------
    q : (M, n) array_like
        Control points on the non-deformed object.
    d : (M, n) array_like
        Their destinations; must be distinct.
    m : int
        Order of the bending energy (``2m > n``); 2 by default.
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
        self.n, self.m, self.q, self.d = n, int(m), q, d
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
        """``U(x)``: ``(N, n)`` displacements at points ``x (N, n)``."""
        x = self._check_x(x)
        out = np.empty_like(x)
        for s in range(0, len(x), block):
            xs = x[s:s + block]
            r = np.linalg.norm(xs[:, None] - self.d[None], axis=2)
            out[s:s + block] = self._phi(r) @ self.w + self._poly(xs) @ self.a
        return out

    __call__ = displacement

    def influence(self, x):
        """``G (N, M)`` with ``U'(x) = G @ h'`` for any displacements ``h' (M, n)`` at these
        nodes: the spline is linear in its data, so one matrix serves every candidate set
        of destinations (the genetic optimiser's whole population) at once."""
        x = self._check_x(x)
        r = np.linalg.norm(x[:, None] - self.d[None], axis=2)
        M = len(self.d)
        return np.hstack([self._phi(r), self._poly(x)]) @ self._linv[:, :M]

    def inverse(self, x):
        """The inverse mapping ``q = U(x) + x``: deformed-space points to original ones."""
        x = self._check_x(x)
        return x + self.displacement(x)

    def jacobian(self, x, block=2048):
        """``I + grad U`` at ``x``: ``(N, n, n)``, rows the components of the map."""
        x = self._check_x(x)
        out = np.empty((len(x), self.n, self.n))
        for s in range(0, len(x), block):
            xs = x[s:s + block]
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
        """Determinant of the inverse map's Jacobian; ``<= 0`` marks folding."""
        return np.linalg.det(self.jacobian(x))

    def bending_energy(self):
        """``sum over components c of h_c^T A^-1 h_c`` (paper, section 3); >= 0."""
        return float(np.einsum("mc,mk,kc->", self.h, self.energy_matrix, self.h))

    def warp(self, shape, bounds):
        """``shape`` seen through the map: ``f'(x) = f(x + U(x))`` (3-D maps only).

        ``bounds`` (a pair of 3-vectors) is required: where the warped solid lies
        depends on U everywhere, which no cheap argument bounds.
        """
        return Mapped(shape, self, bounds)


class Mapped(Shape):
    """A Shape warped by a :class:`SpaceMap` (no interval bound: sampled densely)."""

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

    def _eval(self, p):
        return np.minimum(self.child._eval(self.map.inverse(p)), inside_box(p, *self._bounds))
