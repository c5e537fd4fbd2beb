"""Set-theoretic operations on Shapes, with interval arithmetic for each.

``kind="minmax"`` (default) uses ``max`` for union and ``min`` for intersection;
``kind="rfunc"`` uses Rvachev's R-functions (C1 away from the origin of (f1, f2)):

* union         ``f1 + f2 + sqrt(f1^2 + f2^2)``
* intersection  ``f1 + f2 - sqrt(f1^2 + f2^2)``

Pasko's blends add the displacement ``a0 / (1 + (f1/a1)^2 + (f2/a2)^2)`` to the
R-function (Pasko et al. 1995, HyperFun's ``hfBlendUni``/``hfBlendInt``): ``a0 > 0``
adds material along the seam, ``a0 < 0`` removes it.

The joins with one radius (``union(a, b, k=...)``, ``round=``, ``chamfer=``; also for
``intersection`` and ``difference``) are :class:`Join` nodes: the polynomial smooth
maximum of fogleman's ``sdf`` and Quilez (``k``: blend width), and a rolling-ball
round and its chord, the chamfer (``r``: fillet radius, chamfer size; see
:func:`volcsg.shapes.joins.close_pair`), which keep faces that the operands share flat and are mercury's
``hg_sdf`` operators where faces meet at right angles.

Intervals: max/min, both R-functions and the smooth joins are monotone non-decreasing
in each argument, so their interval is the function of the bounds; a round or chamfer
join lies between the plain one and ``hg_sdf``'s, both monotone; Pasko's displacement
is bounded by the ranges of ``f1^2`` and ``f2^2``.

Bounds compose through :func:`reach`: every Shape has a proven *reach* ``(lo, hi,
phi)``, with ``f(p) <= phi(d)`` wherever ``p`` lies at Chebyshev distance ``d`` or more
outside ``[lo, hi]`` (``phi(d) = -d`` for a distance field, ``0`` for any bounded
shape).  A blend's reach is its operator applied to its operands' reaches, plus the
bound of its displacement; its bounds are the box grown to where ``phi`` turns
non-positive.  So a blend of blends needs no ``bounds=``.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from ..errors import BoundsError, ParameterError
from . import base as _base
from .base import BIG, Shape, Transformed, box_corners, number, positive


KINDS = ("minmax", "rfunc")
JOINS = ("k", "round", "chamfer")
SQRT_HALF = np.sqrt(0.5)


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


class Union(_NAry):
    """Union node: the maximum of the operands' fields, or their R-union.

    ``f = max(f_1, ..., f_n)`` (``kind="minmax"``) or the left fold of :func:`r_union`
    (``kind="rfunc"``).

    Bounds are the hull of the operands' bounds.  With ``"minmax"`` it is Lipschitz
    with the largest operand constant (when all have one), and a distance outside when
    every operand is.  Built by :func:`union` or ``a | b``.
    """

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


class Blend(Shape):
    """Pasko's blending union or intersection of two shapes.

    ``f = R(f1, f2) + a0 / (1 + (f1/a1)^2 + (f2/a2)^2)`` with ``R`` the R-union or the
    R-intersection.  Built by :func:`blend_union` and :func:`blend_intersection`.
    """

    def __init__(self, a, b, a0, a1, a2, union_, bounds):
        self.children = (a, b)
        self.a0, self.a1, self.a2, self.union = a0, a1, a2, union_
        super().__init__(bounds)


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


def smooth_max(a, b, k):
    """Polynomial smooth maximum of fogleman's ``sdf`` (F-rep union with radius ``k``).

    ``K = clip(1/2 + (a - b) / (2k), 0, 1)``, ``b + (a - b) K + k K (1 - K)``: equal to
    ``max(a, b)`` where ``|a - b| >= k``, at most ``k / 4`` above it; monotone in each
    argument (the weights are ``K`` and ``1 - K``) and shift-equivariant.

    Parameters
    ----------
    a, b : ndarray of float
        Field values (broadcastable).
    k : float
        Blend width, units of the fields (> 0).

    Returns
    -------
    ndarray of float64
    """
    w = np.clip(0.5 + 0.5 * (a - b) / k, 0.0, 1.0)
    return b + (a - b) * w + k * w * (1.0 - w)


def smooth_min(a, b, k):
    """Polynomial smooth minimum: ``-smooth_max(-a, -b, k)`` (F-rep intersection).

    Parameters
    ----------
    a, b : ndarray of float
        Field values (broadcastable).
    k : float
        Blend width (> 0).

    Returns
    -------
    ndarray of float64
    """
    w = np.clip(0.5 + 0.5 * (b - a) / k, 0.0, 1.0)
    return b + (a - b) * w - k * w * (1.0 - w)


def round_max(a, b, r):
    """Union with a circular fillet of radius ``r`` (mercury's ``fOpUnionRound``, F-rep).

    ``min(-r, max(a, b)) + hypot(max(r + a, 0), max(r + b, 0))``: ``max(a, b)`` where
    both values are ``<= -r`` or either is ``>= 0``; monotone in each argument.

    Parameters
    ----------
    a, b : ndarray of float
        Field values (broadcastable).
    r : float
        Fillet radius (> 0).

    Returns
    -------
    ndarray of float64
    """
    return np.minimum(-r, np.maximum(a, b)) + np.hypot(np.maximum(r + a, 0.0), np.maximum(r + b, 0.0))


def round_min(a, b, r):
    """Intersection with its edges rounded to radius ``r``: ``-round_max(-a, -b, r)``.

    Parameters
    ----------
    a, b : ndarray of float
        Field values (broadcastable).
    r : float
        Rounding radius (> 0).

    Returns
    -------
    ndarray of float64
    """
    return np.maximum(r, np.minimum(a, b)) - np.hypot(np.maximum(r - a, 0.0), np.maximum(r - b, 0.0))


def chamfer_max(a, b, r):
    """Union with a 45-degree chamfer of size ``r``: ``max(a, b, (a + b + r) / sqrt 2)``.

    Parameters
    ----------
    a, b : ndarray of float
        Field values (broadcastable).
    r : float
        Chamfer size (> 0).

    Returns
    -------
    ndarray of float64
    """
    return np.maximum(np.maximum(a, b), (a + b + r) * SQRT_HALF)


def chamfer_min(a, b, r):
    """Intersection with its edges chamfered by ``r``: ``min(a, b, (a + b - r) / sqrt 2)``.

    Parameters
    ----------
    a, b : ndarray of float
        Field values (broadcastable).
    r : float
        Chamfer size (> 0).

    Returns
    -------
    ndarray of float64
    """
    return np.minimum(np.minimum(a, b), (a + b - r) * SQRT_HALF)


#: (join, union?) -> the binary operator of a :class:`Join`
JOIN_OPS = {("k", True): smooth_max, ("k", False): smooth_min, ("round", True): round_max,
            ("round", False): round_min, ("chamfer", True): chamfer_max, ("chamfer", False): chamfer_min}


#: ``close(join, p, grad=False)``: a round or chamfer :class:`Join`'s distance outside
#: (and gradient) at ``p``; set by :mod:`volcsg.shapes.joins` when it is imported (with
#: the package), so that this module needs no import of the evaluators it uses.
CLOSE = None


class Join(Shape):
    """A union or intersection with one radius: smooth (``k``), rounded or chamfered.

    ``k``: the left fold of :func:`smooth_max` (union) or :func:`smooth_min` over the
    operands' fields, every engine's arithmetic.  ``round`` and ``chamfer``: the left
    fold of :func:`~volcsg.shapes.joins.close_pair`, a rolling-ball fillet (the morphological closing of the
    union, an intersection's of its complements) found from the operands' values and
    gradients, so that faces meeting at any angle get a circular fillet of radius ``r``
    and faces that share a plane (two boxes flush on one side) stay flat; evaluated
    with numpy over the operands' own compiled fields (the engines lower it as an
    external node).  ``hg_sdf``'s operators (:func:`round_max`, :func:`chamfer_max`
    and their ``_min`` twins), which treat every crease as a right angle, bound it:
    a union lies between the plain union and theirs, an intersection between theirs
    and the plain one.  Every one of these is monotone non-decreasing in each
    argument, so the interval is the fold of the operands' interval bounds.
    Lipschitz: the largest operand constant for ``k`` (the weights sum to 1), none
    declared for round and chamfer.  Bounds: a union's come from :func:`reach` (a
    smooth union reaches at most ``k / 4`` past the plain one), an intersection's are
    the common part of the operands'.  Built by :func:`union`, :func:`intersection`
    and :func:`difference` with ``k=``, ``round=`` or ``chamfer=``.

    Parameters
    ----------
    shapes : sequence of Shape
        Two or more operands.
    join : {"k", "round", "chamfer"}
    radius : float
        ``k``, the fillet radius or the chamfer size, units of the fields (> 0).
    union_ : bool
        Union (True) or intersection.
    bounds : pair of (3,) array_like of float
    """

    def __init__(self, shapes, join, radius, union_, bounds):
        self.children = tuple(shapes)
        self.join, self.radius, self.union = join, radius, union_
        self._op = JOIN_OPS[join, union_]
        lips = [s.lipschitz for s in shapes]
        if join == "k" and all(l is not None for l in lips):
            self.lipschitz = max(lips)
        super().__init__(bounds)

    def _fold(self, values, op=None):
        op = op or self._op
        acc = values[0]
        for v in values[1:]:
            acc = op(acc, v, self.radius)
        return acc

    def _eval(self, p):
        if self.join == "k":            # lowered (see lowering.lower_join): its program's
            return super()._eval(p)
        return CLOSE(self, p) * (-1.0 if self.union else 1.0)

    def _value_gradient_numpy(self, p):
        if self.join == "k":
            return super()._value_gradient_numpy(p)
        s = -1.0 if self.union else 1.0          # round and chamfer: from the operands'
        v, g = CLOSE(self, p, grad=True)
        return s * v, s * g

    def _interval(self, lo, hi):
        if self.join == "k":
            return super()._interval(lo, hi)
        ivs = [c.interval(lo, hi) for c in self.children]      # each operand's program
        flo = [np.clip(i[0], -BIG, BIG) for i in ivs]
        fhi = [np.clip(i[1], -BIG, BIG) for i in ivs]
        if self.union:          # between the plain union and hg_sdf's
            return self._fold(flo, lambda a, b, r: np.maximum(a, b)), self._fold(fhi)
        return self._fold(flo), self._fold(fhi, lambda a, b, r: np.minimum(a, b))

    def reach_bound(self):
        """The proven reach ``(lo, hi, phi)`` of this node (see :func:`reach`)."""
        parts = [reach(c) for c in self.children]
        if self.union:
            lo, hi = hull([(p[0], p[1]) for p in parts])
            return lo, hi, lambda d: self._fold([p[2](d) for p in parts])
        return _meet_reach(parts)


# -- reach: how far outside its box a shape can be positive ---------------------------------

def reach(shape):
    """A proven bound on how far outside a box ``shape`` can still be inside.

    Parameters
    ----------
    shape : Shape

    Returns
    -------
    lo, hi : (3,) ndarray of float64
        The reach box (entries may be infinite).
    phi : callable
        ``phi(d)`` for ``d`` an ndarray of distances >= 0: non-increasing, and
        ``f(p) <= phi(d)`` wherever ``p`` lies at Chebyshev (L-infinity) distance
        ``>= d`` outside ``[lo, hi]``.

    Notes
    -----
    A distance field (``distance_outside``) has ``phi(d) = -d`` on its bounds (the
    Euclidean distance to the solid is at least the Chebyshev distance to its box);
    any other leaf ``phi = 0`` on its bounds (``f <= 0`` outside them).  Unions take the
    hull of their operands' boxes and apply their (monotone) operator to the operands'
    ``phi``; intersections take the common part and the largest ``phi`` (outside the
    common box by ``d``, a point is at least ``d`` outside one operand's box, and an
    intersection is at most each operand); a Pasko blend adds the bound of its
    displacement, an offset its distance; a transform maps the box and scales ``d`` by
    its largest stretch (times ``sqrt 3`` unless the map is diagonal).  Nodes of other
    modules give theirs through a ``reach_bound()`` method.
    """
    lo, hi = shape._bounds
    if shape.distance_outside:
        return lo, hi, (lambda d: -d)
    if hasattr(shape, "reach_bound"):
        return shape.reach_bound()
    t = type(shape)
    if t is Union or t is Intersection:
        parts = [reach(c) for c in shape.children]
        if t is Intersection:
            return _meet_reach(parts)
        blo, bhi = hull([(p[0], p[1]) for p in parts])
        op = np.maximum if shape.kind == "minmax" else r_union
        return blo, bhi, lambda d: shape._fold([p[2](d) for p in parts], op)
    if t is Offset:
        clo, chi, phi = reach(shape.child)
        return clo, chi, lambda d: phi(d) + shape.distance
    if t is Blend:
        return _blend_reach(shape, [reach(c) for c in shape.children])
    if t is Transformed:
        return _transformed_reach(shape)
    return lo, hi, (lambda d: 0.0 * d)


def _meet_reach(parts):
    """Reach of an intersection of operands with reaches ``parts``."""
    keep = [p for p in parts if np.any(np.isfinite(p[0])) or np.any(np.isfinite(p[1]))]
    if not keep:
        return parts[0][0], parts[0][1], (lambda d: 0.0 * d)
    lo, hi = meet([(p[0], p[1]) for p in keep])
    return lo, hi, lambda d: np.max([p[2](d) for p in keep], axis=0)


def _blend_reach(b, parts):
    """Reach of a Pasko blend: the R-function of the reaches plus the displacement's bound."""
    (_, _, p1), (_, _, p2) = parts
    a0, a1, a2 = b.a0, b.a1, b.a2
    if b.union:
        lo, hi = hull([(p[0], p[1]) for p in parts])

        def phi(d):
            f1, f2 = p1(d), p2(d)
            disp = a0 / (1 + np.maximum(-f1, 0) ** 2 / a1 ** 2 + np.maximum(-f2, 0) ** 2 / a2 ** 2)
            return r_union(f1, f2) + (disp if a0 > 0 else 0.0)
        return lo, hi, phi
    lo, hi, pmax = _meet_reach(parts)

    def phi_i(d):       # the displacement at the operand whose box the point is outside
        f1, f2 = p1(d), p2(d)
        disp = np.maximum(a0 / (1 + np.maximum(-f1, 0) ** 2 / a1 ** 2),
                          a0 / (1 + np.maximum(-f2, 0) ** 2 / a2 ** 2))
        return pmax(d) + (disp if a0 > 0 else 0.0)
    return lo, hi, phi_i


def _transformed_reach(t):
    """Reach of a :class:`Transformed` node from its child's."""
    clo, chi, phi = reach(t.child)
    diagonal = not np.any(t.a - np.diag(np.diag(t.a)))
    stretch = float(np.linalg.svd(t.a, compute_uv=False).max())
    if diagonal:
        d = np.diag(t.a)
        with np.errstate(invalid="ignore"):
            e1, e2 = d * clo + t.t, d * chi + t.t
        lo, hi = np.minimum(e1, e2), np.maximum(e1, e2)
    elif np.all(np.isfinite(clo)) and np.all(np.isfinite(chi)):
        c = box_corners(clo[None], chi[None])[0] @ t.a.T + t.t
        lo, hi = c.min(axis=0), c.max(axis=0)
        stretch *= np.sqrt(3.0)
    else:
        return t._bounds[0], t._bounds[1], (lambda d: 0.0 * d)
    return lo, hi, lambda d: t.s * phi(d / stretch)


def reach_margin(phi, scale=1.0):
    """The smallest ``d >= 0`` (found to about 0.1 %) with ``phi(d) <= 0``, or None.

    Parameters
    ----------
    phi : callable
        Non-increasing bound of :func:`reach`, vectorised over an ndarray of ``d``.
    scale : float
        A length of the problem (the box's extent), to start the search from.

    Returns
    -------
    float or None
        None when ``phi`` stays positive up to ``1e12 * scale``.
    """
    if phi(np.zeros(1))[0] <= 0:
        return 0.0
    d = scale * 2.0 ** np.arange(-40.0, 41.0)
    ok = np.flatnonzero(phi(d) <= 0)
    if not len(ok):
        return None
    a, b = (d[ok[0] - 1] if ok[0] else 0.0), d[ok[0]]
    for _ in range(2):      # two passes of 33 points: 1/1024 of the bracket
        x = np.linspace(a, b, 33)
        j = int(np.flatnonzero(phi(x) <= 0)[0])
        a, b = x[max(j - 1, 0)], x[j]
    return float(b)


def reach_bounds(parts, what):
    """Bounds grown from a reach ``(lo, hi, phi)``, or a BoundsError naming ``what``.

    Parameters
    ----------
    parts : (lo, hi, phi)
        A reach (see :func:`reach`).
    what : str
        The operation, for the message.

    Returns
    -------
    lo, hi : (3,) ndarray of float64
    """
    lo, hi, phi = parts
    ext = hi - lo
    ext = ext[np.isfinite(ext)]
    m = reach_margin(phi, float(ext.max()) if ext.size and ext.max() > 0 else 1.0)
    if m is None:
        raise BoundsError(f"{what} can reach outside its arguments' bounds without limit: give bounds=(lo, hi)")
    return lo - m, hi + m


def _with_bounds(result_bounds, bounds):
    if bounds is None:
        return result_bounds
    lo, hi = (np.asarray(b, dtype=np.float64).reshape(3) for b in bounds)
    if np.any(lo >= hi):
        raise ParameterError(f"bounds must have lo < hi, got {bounds!r}")
    return lo, hi


# -- public API ---------------------------------------------------------------------------

def _join_option(k, round, chamfer):
    """``(join, radius)`` from the keyword options, or None for a plain operation."""
    given = [(n, v) for n, v in zip(JOINS, (k, round, chamfer)) if v is not None]
    if len(given) > 1:
        raise ParameterError(f"give at most one of k, round, chamfer, got {', '.join(n for n, _ in given)}")
    if not given:
        return None
    name, value = given[0]
    return name, positive(value, name)


def _joined(shapes, kind, join, union_, what, bounds=None):
    if len(shapes) < 2:
        raise ParameterError(f"{what} needs at least two shapes")
    if join is not None and kind != "minmax":
        raise ParameterError(f"kind must be 'minmax' with k, round or chamfer, got {kind!r}")
    _check_kind(kind)
    if join is None:
        return (Union if union_ else Intersection)(list(shapes), kind)
    node = Join(shapes, join[0], join[1], union_, (np.full(3, -np.inf), np.full(3, np.inf)))
    if bounds is not None:
        node._bounds = _with_bounds(None, bounds)
    elif union_:
        node._bounds = reach_bounds(reach(node), f"a union with {join[0]}")
    else:
        node._bounds = meet([s._bounds for s in shapes])
    return node


_JOIN_DOC = """k : float, optional
        Smooth join of width ``k`` (fogleman's ``sdf``: the polynomial smooth
        max/min, at most ``k / 4`` from the plain field).
    round : float, optional
        Round the edges along which the operands meet with the fillet a ball of this
        radius rolled along them makes (circular and tangent to both faces; faces the
        operands share stay flat; mercury's ``hg_sdf`` where faces meet at right
        angles).
    chamfer : float, optional
        Chamfer those edges by this size: the chord of that fillet (45 degrees, legs of
        this size, where faces meet at right angles)."""


def union(*shapes: Shape, kind: str = "minmax", k: float | None = None, round: float | None = None,
          chamfer: float | None = None, bounds: Sequence[ArrayLike] | None = None) -> Shape:
    """Union of two or more shapes (``a | b``), optionally smooth, rounded or chamfered.

    Parameters
    ----------
    *shapes : Shape
        Two or more operands.
    kind : {"minmax", "rfunc"}
        ``"minmax"``: ``max(f1, f2, ...)``; ``"rfunc"``: Rvachev's R-union
        ``f1 + f2 + sqrt(f1^2 + f2^2)``, folded from the left (C1 away from
        ``f1 = f2 = 0``).
    %s
    bounds : pair of (3,) array_like of float, optional
        Bounds of a joined union, needed only where the operands' :func:`reach` proves
        none (ignored without a join).

    Returns
    -------
    Shape
        A :class:`Union` (bounds the hull of the operands' bounds), or a :class:`Join`
        with ``k``, ``round`` or ``chamfer`` (bounds from :func:`reach`: the hull grown
        by at most ``k``).

    Raises
    ------
    ParameterError
        If fewer than two shapes are given, an operand is not a Shape, ``kind`` is
        unknown (or not ``"minmax"`` with a join), more than one of ``k``, ``round``,
        ``chamfer`` is given, the one given is not a positive number, or ``bounds`` has
        ``lo >= hi`` on an axis.
    BoundsError
        With a join and no ``bounds``, when the operands' reach proves no bound (no
        operand is a distance field nor built from them).

    Notes
    -----
    Every operator is monotone non-decreasing in each argument, so the interval over
    a box is the operator applied to the operands' lower and to their upper bounds
    (clipped to ``-+BIG`` first, so infinite bounds never give ``inf - inf``).

    Examples
    --------
    >>> from volcsg.shapes.primitives import sphere
    >>> blob = union(sphere(1.0), sphere(1.0, (1.5, 0, 0)), k=0.25)
    """
    shapes = [_shape(s, "union argument") for s in shapes]
    return _joined(shapes, kind, _join_option(k, round, chamfer), True, "union", bounds)


def intersection(*shapes: Shape, kind: str = "minmax", k: float | None = None, round: float | None = None,
                 chamfer: float | None = None) -> Shape:
    """Intersection of two or more shapes (``a & b``), optionally smooth, rounded or chamfered.

    Parameters
    ----------
    *shapes : Shape
        Two or more operands.
    kind : {"minmax", "rfunc"}
        ``"minmax"``: ``min(f1, f2, ...)``; ``"rfunc"``: Rvachev's R-intersection
        ``f1 + f2 - sqrt(f1^2 + f2^2)``, folded from the left.
    %s

    Returns
    -------
    Shape
        An :class:`Intersection`, or a :class:`Join` with ``k``, ``round`` or
        ``chamfer``; bounds the common part of the operands' bounds (possibly empty).

    Raises
    ------
    ParameterError
        If fewer than two shapes are given, an operand is not a Shape, ``kind`` is
        unknown (or not ``"minmax"`` with a join), or the join options are invalid
        (see :func:`union`).
    """
    shapes = [_shape(s, "intersection argument") for s in shapes]
    return _joined(shapes, kind, _join_option(k, round, chamfer), False, "intersection")


def difference(a: Shape, *others: Shape, kind: str = "minmax", k: float | None = None,
               round: float | None = None, chamfer: float | None = None) -> Shape:
    """``a`` minus every shape in ``others`` (``a - b``): ``a & ~b & ...``; bounds of ``a``.

    Parameters
    ----------
    a : Shape
        The shape to cut from.
    *others : Shape
        One or more shapes to remove.
    kind : {"minmax", "rfunc"}
        As for :func:`intersection`.
    %s

    Returns
    -------
    Shape
        An :class:`Intersection` (or :class:`Join`) of ``a`` and the
        :class:`Complement` of each other.

    Raises
    ------
    ParameterError
        If ``others`` is empty, an operand is not a Shape, ``kind`` is unknown, or the
        join options are invalid (see :func:`union`).

    Examples
    --------
    >>> from volcsg.shapes.primitives import box, cylinder
    >>> part = difference(box(2.0), cylinder(0.3, 3.0))
    >>> countersunk = difference(box(2.0), cylinder(0.3, 3.0), chamfer=0.1)
    """
    if not others:
        raise ParameterError("difference needs at least two shapes")
    a = _shape(a, "difference argument")
    shapes = [a] + [Complement(_shape(o, "difference argument")) for o in others]
    return _joined(shapes, kind, _join_option(k, round, chamfer), False, "difference")


for _f in (union, intersection, difference):
    _f.__doc__ = _f.__doc__ % _JOIN_DOC
del _f


def complement(shape: Shape) -> Shape:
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
    node = Blend(a, b, a0, a1, a2, union_, (np.full(3, -np.inf), np.full(3, np.inf)))
    if bounds is None:
        node._bounds = reach_bounds(reach(node), "a blend with a0 > 0")
    else:
        node._bounds = _with_bounds(None, bounds)
    return node


def blend_union(a: Shape, b: Shape, a0: float = 1.0, a1: float = 1.0, a2: float = 1.0, bounds: Sequence[ArrayLike] | None = None) -> Shape:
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
        Bounds of the result.  Needed only when ``a0 > 0`` and the operands' reach (see
        :func:`reach`) proves no bound: distance fields, and blends, offsets, unions and
        transforms of them, need none.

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
        If ``a0 > 0``, ``bounds`` is None and the operands' reach proves no bound (an
        operand is neither a distance field nor built from them, as an ellipsoid).

    Notes
    -----
    ``f = f1 + f2 + sqrt(f1^2 + f2^2) + a0 / (1 + (f1/a1)^2 + (f2/a2)^2)``.  Without
    ``bounds`` the result's bounds are the hull of the operands' reach boxes, grown to
    where the R-union of their reach plus the displacement's bound turns non-positive:
    for two distance fields the smallest ``delta`` with
    ``(2 - sqrt 2) delta (1 + k delta^2) >= a0``, ``k = 1/a1^2 + 1/a2^2``.  The interval adds the displacement's range, bounded through the
    ranges of ``f1^2`` and ``f2^2``, to the R-union of the operands' bounds.
    """
    return _blend(a, b, a0, a1, a2, bounds, True)


def blend_intersection(a: Shape, b: Shape, a0: float = 1.0, a1: float = 1.0, a2: float = 1.0,
                       bounds: Sequence[ArrayLike] | None = None) -> Shape:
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
        Bounds of the result.  Needed only when ``a0 > 0`` and the operands' reach (see
        :func:`reach`) proves no bound: distance fields, and blends, offsets, unions and
        transforms of them, need none.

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
        If ``a0 > 0``, ``bounds`` is None and the operands' reach proves no bound (an
        operand is neither a distance field nor built from them, as an ellipsoid).

    Notes
    -----
    ``f = f1 + f2 - sqrt(f1^2 + f2^2) + a0 / (1 + (f1/a1)^2 + (f2/a2)^2)``.  Without
    ``bounds`` the result's bounds are the common part of the operands' reach boxes,
    grown when ``a0 > 0`` (for distance fields, by the smallest ``delta`` with
    ``delta (1 + k delta^2) >= a0``, ``k = 1 / max(a1, a2)^2``).
    """
    return _blend(a, b, a0, a1, a2, bounds, False)


def offset(shape: Shape, distance: float, bounds: Sequence[ArrayLike] | None = None) -> Shape:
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
        Bounds of the result.  Default: the shape's bounds, grown when ``distance > 0``
        to where its :func:`reach` plus ``distance`` turns non-positive (by
        ``distance`` for a distance field); kept as they are when shrinking.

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
        If ``distance > 0``, ``bounds`` is None and the shape's :func:`reach` does not
        prove how far the grown solid extends (its field is neither a distance outside
        it nor built from distance fields by the operations of this module).
    """
    shape = _shape(shape, "offset argument")
    d = number(distance, "distance")
    node = Offset(shape, d, shape._bounds)
    if d > 0 and bounds is None:
        lo, hi, phi = reach(shape)
        try:
            node._bounds = reach_bounds((lo, hi, lambda x: phi(x) + d), "offset")
        except BoundsError:
            raise BoundsError("offset grows a shape whose field is not a distance outside it, nor "
                              "a blend of such fields: give bounds=(lo, hi)") from None
    elif bounds is not None:
        node._bounds = _with_bounds(None, bounds)
    return node


# the operators on Shape build these nodes (see base.OPERATORS)
_base.OPERATORS.update(union=union, intersection=intersection, difference=difference, complement=complement,
                       offset=offset)
