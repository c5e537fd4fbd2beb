"""Set-theoretic operations on Shapes, with interval arithmetic for each.

``kind="minmax"`` (default) uses ``max`` for union and ``min`` for intersection;
``kind="rfunc"`` uses Rvachev's R-functions (C1 away from the origin of (f1, f2)):

* union         ``f1 + f2 + sqrt(f1^2 + f2^2)``
* intersection  ``f1 + f2 - sqrt(f1^2 + f2^2)``

Pasko's blends add the displacement ``a0 / (1 + (f1/a1)^2 + (f2/a2)^2)`` to the
R-function (Pasko et al. 1995, HyperFun's ``hfBlendUni``/``hfBlendInt``): ``a0 > 0``
adds material along the seam, ``a0 < 0`` removes it.

Intervals: max/min and both R-functions are monotone non-decreasing in each argument,
so their interval is the function of the bounds; the displacement is bounded by the
ranges of ``f1^2`` and ``f2^2``.
"""
from __future__ import annotations

import numpy as np

from ..errors import BoundsError, ParameterError
from .base import BIG, Shape, number, positive

KINDS = ("minmax", "rfunc")


def _check_kind(kind):
    if kind not in KINDS:
        raise ParameterError(f"kind must be one of {KINDS}, got {kind!r}")
    return kind


def _shape(x, name):
    if not isinstance(x, Shape):
        raise ParameterError(f"{name} must be a Shape, got {type(x).__name__}")
    return x


def r_union(a, b):
    """Rvachev's R-union ``a + b + sqrt(a^2 + b^2)``.

    Positive where ``a > 0`` or ``b > 0``; monotone non-decreasing in each argument, so
    its value at interval bounds bounds it over the interval.

    Parameters
    ----------
    a, b : ndarray of float
        Field values (broadcastable).

    Returns
    -------
    ndarray of float64
    """
    return a + b + np.hypot(a, b)


def r_intersection(a, b):
    """Rvachev's R-intersection ``a + b - sqrt(a^2 + b^2)``.

    Positive where ``a > 0`` and ``b > 0``; monotone non-decreasing in each argument.

    Parameters
    ----------
    a, b : ndarray of float
        Field values (broadcastable).

    Returns
    -------
    ndarray of float64
    """
    return a + b - np.hypot(a, b)


def hull(boxes):
    """The smallest box ``(lo, hi)`` holding every box of ``boxes``.

    Parameters
    ----------
    boxes : sequence of pairs of (3,) ndarray of float
        Boxes ``(lo, hi)``; entries may be infinite.

    Returns
    -------
    lo, hi : (3,) ndarray of float64
        Elementwise minimum of the ``lo`` and maximum of the ``hi``.
    """
    return (np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0))


def meet(boxes):
    """The box ``(lo, hi)`` common to every box of ``boxes`` (may be empty: lo > hi).

    Parameters
    ----------
    boxes : sequence of pairs of (3,) ndarray of float
        Boxes ``(lo, hi)``; entries may be infinite.

    Returns
    -------
    lo, hi : (3,) ndarray of float64
        Elementwise maximum of the ``lo`` and minimum of the ``hi``.
    """
    return (np.max([b[0] for b in boxes], axis=0), np.min([b[1] for b in boxes], axis=0))


class _NAry(Shape):
    def __init__(self, shapes, kind, bounds):
        self.children = tuple(shapes)
        self.kind = kind
        lips = [s.lipschitz for s in shapes]
        if kind == "minmax" and all(l is not None for l in lips):
            self.lipschitz = max(lips)
        super().__init__(bounds)

    def _fold(self, values, op):
        acc = values[0]
        for v in values[1:]:
            acc = op(acc, v)
        return acc

    def _eval(self, p):
        vals = [c._eval(p) for c in self.children]
        if self.kind == "minmax":
            return self._fold(vals, self._minmax)
        return self._fold(vals, self._rfunc)

    def _interval(self, lo, hi):
        ivs = [c._interval(lo, hi) for c in self.children]
        op = self._minmax if self.kind == "minmax" else self._rfunc
        los = [np.clip(i[0], -BIG, BIG) for i in ivs]
        his = [np.clip(i[1], -BIG, BIG) for i in ivs]
        return self._fold(los, op), self._fold(his, op)


class Union(_NAry):
    """Union node: the maximum of the operands' fields, or their R-union.

    ``f = max(f_1, ..., f_n)`` (``kind="minmax"``) or the left fold of :func:`r_union`
    (``kind="rfunc"``).

    Bounds are the hull of the operands' bounds.  With ``"minmax"`` it is Lipschitz
    with the largest operand constant (when all have one), and a distance outside when
    every operand is.  Built by :func:`union` or ``a | b``.
    """

    _minmax = staticmethod(np.maximum)
    _rfunc = staticmethod(r_union)

    def __init__(self, shapes, kind):
        super().__init__(shapes, kind, hull([s._bounds for s in shapes]))
        self.distance_outside = kind == "minmax" and all(s.distance_outside for s in shapes)


class Intersection(_NAry):
    """Intersection node: the minimum of the operands' fields, or their R-intersection.

    ``f = min(f_1, ..., f_n)`` (``kind="minmax"``) or the left fold of
    :func:`r_intersection` (``kind="rfunc"``).

    Bounds are the common part of the operands' bounds.  Built by
    :func:`intersection`, :func:`difference`, ``a & b`` or ``a - b``.
    """

    _minmax = staticmethod(np.minimum)
    _rfunc = staticmethod(r_intersection)

    def __init__(self, shapes, kind):
        super().__init__(shapes, kind, meet([s._bounds for s in shapes]))


class Complement(Shape):
    """Complement node: ``-f``, everything outside the operand; unbounded.

    Built by :func:`complement` or ``~a``.
    """

    def __init__(self, shape):
        self.child = shape
        self.children = (shape,)
        self.lipschitz = shape.lipschitz
        super().__init__((np.full(3, -np.inf), np.full(3, np.inf)))

    def _eval(self, p):
        return -self.child._eval(p)

    def _interval(self, lo, hi):
        a, b = self.child._interval(lo, hi)
        return -b, -a


def _sq_range(lo, hi):
    """Range of ``x^2`` for ``x`` in ``[lo, hi]``."""
    lo2, hi2 = lo * lo, hi * hi
    top = np.maximum(lo2, hi2)
    bottom = np.where((lo <= 0) & (hi >= 0), 0.0, np.minimum(lo2, hi2))
    return bottom, top


class Blend(Shape):
    """Pasko's blending union or intersection of two shapes.

    ``f = R(f1, f2) + a0 / (1 + (f1/a1)^2 + (f2/a2)^2)`` with ``R`` the R-union or the
    R-intersection.  Built by :func:`blend_union` and :func:`blend_intersection`.
    """

    def __init__(self, a, b, a0, a1, a2, union_, bounds):
        self.children = (a, b)
        self.a0, self.a1, self.a2, self.union = a0, a1, a2, union_
        self._r = r_union if union_ else r_intersection
        super().__init__(bounds)

    def _disp(self, f1, f2):
        return self.a0 / (1.0 + (f1 / self.a1) ** 2 + (f2 / self.a2) ** 2)

    def _eval(self, p):
        f1, f2 = (c._eval(p) for c in self.children)
        return self._r(f1, f2) + self._disp(f1, f2)

    def _interval(self, lo, hi):
        (l1, h1), (l2, h2) = ((np.clip(x, -BIG, BIG) for x in c._interval(lo, hi))
                              for c in self.children)
        s1, t1 = _sq_range(l1, h1)
        s2, t2 = _sq_range(l2, h2)
        d_small = self.a0 / (1.0 + t1 / self.a1 ** 2 + t2 / self.a2 ** 2)
        d_big = self.a0 / (1.0 + s1 / self.a1 ** 2 + s2 / self.a2 ** 2)
        dlo, dhi = np.minimum(d_small, d_big), np.maximum(d_small, d_big)
        return self._r(l1, l2) + dlo, self._r(h1, h2) + dhi


class Offset(Shape):
    """Offset node: ``f + distance``, the operand grown (``distance > 0``) or shrunk.

    Keeps the operand's Lipschitz constant and ``distance_outside`` flag.  Built by
    :func:`offset` or :meth:`Shape.offset`.
    """

    def __init__(self, shape, distance, bounds):
        self.child = shape
        self.children = (shape,)
        self.distance = distance
        self.lipschitz = shape.lipschitz
        self.distance_outside = shape.distance_outside
        super().__init__(bounds)

    def _eval(self, p):
        return self.child._eval(p) + self.distance

    def _interval(self, lo, hi):
        a, b = self.child._interval(lo, hi)
        return a + self.distance, b + self.distance


def _blend_margin(a0, a1, a2, union_):
    """How far outside the plain result a Pasko blend with ``a0 > 0`` can reach.

    Outside the box, every distance-outside argument is ``<= -delta`` (``delta`` the
    L-infinity distance to the box) and the R-function is ``<= -(2 - sqrt 2) delta``
    (union) or ``<= -delta`` (intersection), while the displacement is at most
    ``a0 / (1 + delta^2 k)``.  Returns the smallest ``delta`` where the sum is ``<= 0``.
    """
    c = (2 - np.sqrt(2)) if union_ else 1.0
    k = (1 / a1 ** 2 + 1 / a2 ** 2) if union_ else 1 / max(a1, a2) ** 2
    lo, hi = 0.0, a0 / c + 1e-12
    for _ in range(80):  # bisection on the monotone c*d*(1 + k d^2) - a0
        mid = 0.5 * (lo + hi)
        if c * mid * (1 + k * mid * mid) >= a0:
            hi = mid
        else:
            lo = mid
    return hi


def _with_bounds(result_bounds, bounds):
    if bounds is None:
        return result_bounds
    lo, hi = (np.asarray(b, dtype=np.float64).reshape(3) for b in bounds)
    if np.any(lo >= hi):
        raise ParameterError(f"bounds must have lo < hi, got {bounds!r}")
    return lo, hi


# -- public API ---------------------------------------------------------------------------

def union(*shapes, kind="minmax"):
    """Union of two or more shapes (``a | b``).

    Parameters
    ----------
    *shapes : Shape
        Two or more operands.
    kind : {"minmax", "rfunc"}
        ``"minmax"``: ``max(f1, f2, ...)``; ``"rfunc"``: Rvachev's R-union
        ``f1 + f2 + sqrt(f1^2 + f2^2)``, folded from the left (C1 away from
        ``f1 = f2 = 0``).

    Returns
    -------
    Shape
        A :class:`Union`; bounds the hull of the operands' bounds.

    Raises
    ------
    ParameterError
        If fewer than two shapes are given, an operand is not a Shape, or ``kind`` is
        unknown.

    Notes
    -----
    Both operators are monotone non-decreasing in each argument, so the interval over
    a box is the operator applied to the operands' lower and to their upper bounds
    (clipped to ``-+BIG`` first, so infinite bounds never give ``inf - inf``).
    """
    if len(shapes) < 2:
        raise ParameterError("union needs at least two shapes")
    return Union([_shape(s, "union argument") for s in shapes], _check_kind(kind))


def intersection(*shapes, kind="minmax"):
    """Intersection of two or more shapes (``a & b``).

    Parameters
    ----------
    *shapes : Shape
        Two or more operands.
    kind : {"minmax", "rfunc"}
        ``"minmax"``: ``min(f1, f2, ...)``; ``"rfunc"``: Rvachev's R-intersection
        ``f1 + f2 - sqrt(f1^2 + f2^2)``, folded from the left.

    Returns
    -------
    Shape
        An :class:`Intersection`; bounds the common part of the operands' bounds
        (possibly empty).

    Raises
    ------
    ParameterError
        If fewer than two shapes are given, an operand is not a Shape, or ``kind`` is
        unknown.
    """
    if len(shapes) < 2:
        raise ParameterError("intersection needs at least two shapes")
    return Intersection([_shape(s, "intersection argument") for s in shapes], _check_kind(kind))


def difference(a, *others, kind="minmax"):
    """``a`` minus every shape in ``others`` (``a - b``): ``a & ~b & ...``; bounds of ``a``.

    Parameters
    ----------
    a : Shape
        The shape to cut from.
    *others : Shape
        One or more shapes to remove.
    kind : {"minmax", "rfunc"}
        As for :func:`intersection`.

    Returns
    -------
    Shape
        An :class:`Intersection` of ``a`` and the :class:`Complement` of each other.

    Raises
    ------
    ParameterError
        If ``others`` is empty, an operand is not a Shape, or ``kind`` is unknown.

    Examples
    --------
    >>> from volcsg.shapes.primitives import box, cylinder
    >>> part = difference(box(2.0), cylinder(0.3, 3.0))
    """
    if not others:
        raise ParameterError("difference needs at least two shapes")
    a = _shape(a, "difference argument")
    return Intersection([a] + [Complement(_shape(o, "difference argument")) for o in others],
                        _check_kind(kind))


def complement(shape):
    """Everything outside ``shape`` (``~a``); unbounded.

    Parameters
    ----------
    shape : Shape

    Returns
    -------
    Shape
        A :class:`Complement`, ``-f``, with infinite bounds: sample it with explicit
        bounds or intersect it with a bounded shape.

    Raises
    ------
    ParameterError
        If ``shape`` is not a Shape.
    """
    return Complement(_shape(shape, "complement argument"))


def _blend(a, b, a0, a1, a2, bounds, union_):
    a, b = _shape(a, "blend argument"), _shape(b, "blend argument")
    a0 = number(a0, "a0")
    a1, a2 = positive(a1, "a1"), positive(a2, "a2")
    plain = hull([a._bounds, b._bounds]) if union_ else meet([a._bounds, b._bounds])
    if a0 > 0 and bounds is None:
        if not (a.distance_outside and b.distance_outside):
            raise BoundsError("a blend with a0 > 0 can reach outside its arguments' bounds: "
                              "give bounds=(lo, hi), or blend distance fields")
        m = _blend_margin(a0, a1, a2, union_)
        plain = (plain[0] - m, plain[1] + m)
    return Blend(a, b, a0, a1, a2, union_, _with_bounds(plain, bounds))


def blend_union(a, b, a0=1.0, a1=1.0, a2=1.0, bounds=None):
    """Pasko's blending union of ``a`` and ``b`` (see the module docstring).

    Parameters
    ----------
    a, b : Shape
        The operands.
    a0 : float
        Amount of the blend: ``> 0`` adds material along the seam, ``< 0`` removes it,
        ``0`` gives the plain R-union.
    a1, a2 : float
        Reach of the blend along ``a`` and ``b`` (> 0), in units of the fields.
    bounds : pair of (3,) array_like of float, optional
        Bounds of the result.  Needed when ``a0 > 0`` and an operand is not a distance
        outside its solid; otherwise computed.

    Returns
    -------
    Shape
        A :class:`Blend`.

    Raises
    ------
    ParameterError
        If an operand is not a Shape, ``a0`` is not a finite number, ``a1`` or ``a2``
        is not a finite positive number, or ``bounds`` has ``lo >= hi`` on an axis.
    BoundsError
        If ``a0 > 0``, ``bounds`` is None and one of the operands does not have
        ``distance_outside``.

    Notes
    -----
    ``f = f1 + f2 + sqrt(f1^2 + f2^2) + a0 / (1 + (f1/a1)^2 + (f2/a2)^2)``.  Without
    ``bounds`` the result's bounds are the hull of the operands', grown when
    ``a0 > 0`` by the smallest margin ``delta`` at which
    ``(2 - sqrt 2) delta (1 + k delta^2) >= a0`` with ``k = 1/a1^2 + 1/a2^2`` (found by
    bisection).  The interval adds the displacement's range, bounded through the
    ranges of ``f1^2`` and ``f2^2``, to the R-union of the operands' bounds.
    """
    return _blend(a, b, a0, a1, a2, bounds, True)


def blend_intersection(a, b, a0=1.0, a1=1.0, a2=1.0, bounds=None):
    """Pasko's blending intersection of ``a`` and ``b``.

    Parameters
    ----------
    a, b : Shape
        The operands.
    a0 : float
        Amount of the blend: ``> 0`` adds material along the seam, ``< 0`` removes it,
        ``0`` gives the plain R-intersection.
    a1, a2 : float
        Reach of the blend along ``a`` and ``b`` (> 0), in units of the fields.
    bounds : pair of (3,) array_like of float, optional
        Bounds of the result.  Needed when ``a0 > 0`` and an operand is not a distance
        outside its solid; otherwise computed.

    Returns
    -------
    Shape
        A :class:`Blend`.

    Raises
    ------
    ParameterError
        If an operand is not a Shape, ``a0`` is not a finite number, ``a1`` or ``a2``
        is not a finite positive number, or ``bounds`` has ``lo >= hi`` on an axis.
    BoundsError
        If ``a0 > 0``, ``bounds`` is None and one of the operands does not have
        ``distance_outside``.

    Notes
    -----
    ``f = f1 + f2 - sqrt(f1^2 + f2^2) + a0 / (1 + (f1/a1)^2 + (f2/a2)^2)``.  Without
    ``bounds`` the result's bounds are the common part of the operands', grown when
    ``a0 > 0`` by the smallest ``delta`` with ``delta (1 + k delta^2) >= a0``,
    ``k = 1 / max(a1, a2)^2``.
    """
    return _blend(a, b, a0, a1, a2, bounds, False)


def offset(shape, distance, bounds=None):
    """``f + distance``: grows the solid by ``distance`` when ``f`` is a distance field.

    Growing (``distance > 0``) a shape whose field is not a distance outside it needs
    explicit ``bounds``, since the new extent cannot be proven.

    Parameters
    ----------
    shape : Shape
    distance : float
        Added to the field, world units where ``f`` is a distance: ``> 0`` grows,
        ``< 0`` shrinks.
    bounds : pair of (3,) array_like of float, optional
        Bounds of the result.  Default: the shape's bounds, grown by ``distance`` on
        every side when ``distance > 0`` (kept as they are when shrinking).

    Returns
    -------
    Shape
        An :class:`Offset`.

    Raises
    ------
    ParameterError
        If ``shape`` is not a Shape, ``distance`` is not a finite number, or ``bounds``
        has ``lo >= hi`` on an axis.
    BoundsError
        If ``distance > 0``, ``bounds`` is None and ``shape.distance_outside`` is False.
    """
    shape = _shape(shape, "offset argument")
    d = number(distance, "distance")
    lo, hi = shape.bounds
    if d > 0 and bounds is None:
        if not shape.distance_outside:
            raise BoundsError("offset grows a shape whose field is not a distance outside it: "
                              "give bounds=(lo, hi)")
        lo, hi = lo - d, hi + d
    return Offset(shape, d, _with_bounds((lo, hi), bounds))
