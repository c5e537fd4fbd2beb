"""2-D profiles: shapes of the x-y plane, for :func:`~volcsg.shapes.modelling.extrude` and
:func:`~volcsg.shapes.modelling.revolve`.

A profile is an ordinary :class:`~volcsg.shapes.base.Shape` whose field does not depend
on ``z``: ``f(x, y, z) = g(x, y)``, an infinite prism along z.  So 2-D CSG is the 3-D
CSG (``a | b``, ``a - b``, ``union(a, b, round=r)``, ``offset``, ``translate``,
``rotate`` about z all work on profiles and stay profiles), and a profile sampled on its
own needs ``bounds=`` (its bounds are infinite along z).  Each profile here is the
exact signed distance in the plane (1-Lipschitz, ``distance_outside``), ``g > 0``
inside, as fogleman's ``sdf`` 2-D primitives (``circle``, ``rectangle``,
``rounded_rectangle``, ``polygon``).

Intervals of a profile use its 2-D Lipschitz bound: ``g(c) -+ r`` with ``r`` half the
box's x-y diagonal (the z extent of a box does not matter).
"""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ParameterError
from .base import Shape, positive


def vec2(value, name):
    """A finite 2-vector from ``value``, or a ParameterError naming ``name``.

    Parameters
    ----------
    value : (2,) array_like of float
    name : str
        Name of the argument, used in the error message.

    Returns
    -------
    (2,) ndarray of float64

    Raises
    ------
    ParameterError
        If ``value`` is not exactly two finite numbers.
    """
    try:
        v = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be two numbers, got {value!r}") from None
    if v.shape != (2,) or not np.all(np.isfinite(v)):
        raise ParameterError(f"{name} must be two finite numbers, got {value!r}")
    return v


class Profile(Shape):
    """Base of the 2-D profiles: ``f(x, y, z) = g(x, y)``, bounds infinite along z.

    Subclasses pass their x-y box; each built-in profile's field is its lowering
    (:mod:`.lowering`), written once.

    Parameters
    ----------
    lo, hi : (2,) array_like of float
        The profile's box in the plane.
    """

    lipschitz = 1.0
    distance_outside = True

    def __init__(self, lo, hi):
        super().__init__(((lo[0], lo[1], -np.inf), (hi[0], hi[1], np.inf)))


class Circle(Profile):
    """Disc ``g = radius - |(x, y) - center|``; built by :func:`circle`."""

    def __init__(self, radius, center):
        self.radius, self.center = radius, center
        super().__init__(center - radius, center + radius)


class Rectangle(Profile):
    """Rectangle with rounded corners, the exact 2-D signed distance; built by :func:`rectangle`.

    With ``q = |(x, y) - center| - (half - rounding)``,
    ``g = rounding - |max(q, 0)| - min(max(q), 0)``.
    """

    def __init__(self, size, center, rounding):
        self.half, self.center, self.rounding = size / 2, center, rounding
        super().__init__(center - size / 2, center + size / 2)


class Polygon(Profile):
    """A simple polygon, the exact 2-D signed distance (even-odd inside); built by :func:`polygon`.

    ``|g|`` is the distance to the nearest edge; the sign is flipped once per edge that
    a ray from the point along +x crosses (Quilez's ``sdPolygon``).
    """

    def __init__(self, vertices):
        self.vertices = vertices
        super().__init__(vertices.min(axis=0), vertices.max(axis=0))


# -- public constructors (checked) ---------------------------------------------------------

def circle(radius: float, center: ArrayLike = (0.0, 0.0)) -> Shape:
    """Disc of ``radius`` about ``center`` in the x-y plane (a profile).

    Parameters
    ----------
    radius : float
        Radius, world units (> 0).
    center : (2,) array_like of float
        Centre in the plane, world units.

    Returns
    -------
    Shape
        A :class:`Circle`: ``g = radius - |(x, y) - center|``, constant along z.

    Raises
    ------
    ParameterError
        If ``radius`` is not a finite positive number or ``center`` not two finite numbers.
    """
    return Circle(positive(radius, "radius"), vec2(center, "center"))


def rectangle(size: float | ArrayLike, center: ArrayLike = (0.0, 0.0), rounding: float = 0.0) -> Shape:
    """Axis-aligned rectangle of full edge lengths ``size``, corners rounded by ``rounding``.

    ``rectangle(size, rounding=r)`` is ``sdf``'s ``rounded_rectangle``.

    Parameters
    ----------
    size : float or (2,) array_like of float
        Full edge lengths along x and y, world units (one number for a square).
    center : (2,) array_like of float
        Centre in the plane, world units.
    rounding : float
        Corner radius, world units, at most half the shorter edge; 0 for sharp corners.

    Returns
    -------
    Shape
        A :class:`Rectangle`, the exact 2-D signed distance, constant along z.

    Raises
    ------
    ParameterError
        If a size is not a finite positive number, ``rounding`` is negative or more than
        half the shorter edge, or ``center`` is not two finite numbers.
    """
    s = np.full(2, positive(size, "size")) if np.ndim(size) == 0 else vec2(size, "size")
    if np.any(s <= 0):
        raise ParameterError(f"size must be positive, got {size!r}")
    r = positive(rounding, "rounding", allow_zero=True)
    if r > s.min() / 2:
        raise ParameterError(f"rounding must be at most half the shorter edge ({s.min() / 2:g}), got {r:g}")
    return Rectangle(s, vec2(center, "center"), r)


def polygon(points: ArrayLike) -> Shape:
    """A polygon through ``points`` (in order, either winding) in the x-y plane.

    Parameters
    ----------
    points : (M, 2) array_like of float
        Its vertices, world units, ``M >= 3``; the last joins the first.

    Returns
    -------
    Shape
        A :class:`Polygon`, the exact 2-D signed distance, constant along z.  A
        self-crossing outline is filled by the even-odd rule.

    Raises
    ------
    ParameterError
        If ``points`` is not an ``(M, 2)`` array of finite numbers with ``M >= 3``, or
        encloses no area.
    """
    try:
        v = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError):
        raise ParameterError(f"points must be an (M, 2) array of numbers, got {points!r}") from None
    if v.ndim != 2 or v.shape[1] != 2 or len(v) < 3 or not np.all(np.isfinite(v)):
        raise ParameterError(f"points must be at least 3 finite (x, y) pairs, got shape {v.shape}")
    area = 0.5 * abs(np.dot(v[:, 0], np.roll(v[:, 1], -1)) - np.dot(v[:, 1], np.roll(v[:, 0], -1)))
    if not area > 0:
        raise ParameterError("points must enclose an area (they lie on one line)")
    return Polygon(np.ascontiguousarray(v))


def regular_polygon(n: int, radius: float, center: ArrayLike = (0.0, 0.0)) -> Shape:
    """A regular ``n``-gon with its vertices on a circle of ``radius`` (a vertex on +x).

    ``regular_polygon(6, r)`` is a hexagon (``sdf``'s ``hexagon`` rotated by 30 degrees).

    Parameters
    ----------
    n : int
        Number of sides, 3 to 1000.
    radius : float
        Circumradius, world units (> 0).
    center : (2,) array_like of float
        Centre in the plane, world units.

    Returns
    -------
    Shape
        A :class:`Polygon`.

    Raises
    ------
    ParameterError
        If ``n`` is not a whole number from 3 to 1000, ``radius`` is not positive or
        ``center`` not two finite numbers.
    """
    if isinstance(n, bool) or not isinstance(n, (int, float, np.integer, np.floating)) \
            or n != int(n) or not 3 <= n <= 1000:
        raise ParameterError(f"n must be a whole number from 3 to 1000, got {n!r}")
    r, c = positive(radius, "radius"), vec2(center, "center")
    t = 2 * np.pi * np.arange(int(n)) / int(n)
    return Polygon(np.ascontiguousarray(c + r * np.stack([np.cos(t), np.sin(t)], axis=1)))
