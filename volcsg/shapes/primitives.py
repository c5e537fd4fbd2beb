"""Primitive solids as exact (or 1-Lipschitz) signed distance fields, f > 0 inside.

Each node's field is written once, as its lowering to opcodes (:mod:`.lowering`); the
classes hold the parameters and the bounds.  Each constructor checks its arguments and raises :class:`~volcsg.errors.ParameterError`
naming the parameter.  ``center`` defaults to the origin and ``axis`` to +z.  All
primitives are 1-Lipschitz, so the sparse sampler's block test ``|f(c)| > r`` is a
proof; those that are exact distance fields outside also set ``distance_outside``.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ParameterError
from .base import Shape, number, positive, unit, vec3


def axis_frame(axis):
    """An orthonormal frame ``(3, 3)`` whose third row is ``axis``."""
    w = unit(axis, "axis")
    helper = np.array([1.0, 0, 0]) if abs(w[0]) < 0.9 else np.array([0, 1.0, 0])
    u = np.cross(w, helper)
    u /= np.linalg.norm(u)
    return np.stack([u, np.cross(w, u), w])


def _axis_bounds(center, axis, z0, z1, radius):
    """Box around a solid of revolution of ``radius`` spanning ``z0..z1`` along ``axis``."""
    a, b = center + z0 * axis, center + z1 * axis
    ext = radius * np.sqrt(np.clip(1.0 - axis ** 2, 0.0, 1.0))
    return np.minimum(a, b) - ext, np.maximum(a, b) + ext


class _Primitive(Shape):
    lipschitz = 1.0
    distance_outside = True


class Sphere(_Primitive):
    """Ball field ``f(p) = radius - |p - center|``: exact signed distance.

    Its interval over a box is exact: ``radius`` minus the farthest and the nearest
    distance from ``center`` to the box.  Built by :func:`sphere`.
    """

    def __init__(self, radius, center):
        self.radius, self.center = radius, center
        super().__init__((center - radius, center + radius))


class Box(_Primitive):
    """Rounded axis-aligned box field: the exact signed distance.

    With ``q = |p - center| - (half - rounding)`` (per axis),
    ``f(p) = rounding - |max(q, 0)| - min(max_k q_k, 0)``.  Built by :func:`box`.
    """

    def __init__(self, size, center, rounding):
        self.half, self.center, self.rounding = size / 2, center, rounding
        super().__init__((center - size / 2, center + size / 2))


class _Axial(_Primitive):
    """Solids of revolution about ``center`` and ``axis`` (their lowerings write the
    radial and axial coordinates, ``lowering._rz``)."""


class Cylinder(_Axial):
    """Capped cylinder field: the exact signed distance.

    With ``(rho, z)`` the radial and axial coordinates about ``center`` and ``axis``
    and ``d = (rho - radius, |z| - height / 2)``,
    ``f(p) = -(min(max(d), 0) + |max(d, 0)|)``.  Built by :func:`cylinder`.
    """

    def __init__(self, radius, height, center, axis):
        self.radius, self.h2, self.center, self.axis = radius, height / 2, center, axis
        super().__init__(_axis_bounds(center, axis, -height / 2, height / 2, radius))


class Cone(_Axial):
    """Frustum from radius ``r0`` at the base (``center``) to ``r1`` at ``center + height*axis``.

    The exact signed distance (``lowering._frustum``): inside, the distance to the nearest of
    the side cone and the two cap planes; outside, to the nearest of the side and cap
    segments in the axial half-plane, so it is exact beyond the rims and the apex too.
    Built by :func:`cone`.
    """

    def __init__(self, radius, height, center, axis, top_radius):
        self.r0, self.r1, self.height, self.center, self.axis = radius, top_radius, height, center, axis
        self.length = float(np.hypot(height, top_radius - radius))
        super().__init__(_axis_bounds(center, axis, 0.0, height, max(radius, top_radius)))


class Torus(_Axial):
    """Torus field ``f(p) = minor - hypot(rho - major, z)``: exact signed distance.

    ``(rho, z)`` are the radial and axial coordinates about ``center`` and ``axis``.
    Built by :func:`torus`.
    """

    def __init__(self, major, minor, center, axis):
        self.major, self.minor, self.center, self.axis = major, minor, center, axis
        super().__init__(_axis_bounds(center, axis, -minor, minor, major + minor))


class Ellipsoid(Shape):
    """``f = min(r) * (1 - |(p - c) / r|)``: 1-Lipschitz, exact on the surface.

    Not a distance field (``distance_outside`` is False).  Built by :func:`ellipsoid`.
    """

    lipschitz = 1.0

    def __init__(self, radii, center):
        self.radii, self.center = radii, center
        super().__init__((center - radii, center + radii))


class HalfSpace(_Primitive):
    """The solid behind a plane: ``f = (point - p) . n``, inside where ``n`` points away.

    An exact signed distance.  Its bounds are infinite except, for an axis-aligned
    ``n``, on the side the normal points to.  Built by :func:`halfspace`.
    """

    def __init__(self, point, normal):
        self.point, self.normal = point, normal
        lo, hi = np.full(3, -np.inf), np.full(3, np.inf)
        for k in range(3):  # an axis-aligned plane bounds one side
            if np.count_nonzero(normal) == 1 and normal[k] != 0:
                if normal[k] > 0:
                    hi[k] = point[k]
                else:
                    lo[k] = point[k]
        super().__init__((lo, hi))


class Drill(_Axial):
    """A drill-hole solid: shank from ``entry`` along ``direction``, then the tip.

    ``depth`` is the distance from ``entry`` to the deepest point of the tip.  The
    field is the max-union of a capped cylinder (the shank, from ``z = 0`` to the
    tip's start) and the tip: a ball of the drill's radius (``"ball"``), a cone of the
    included tip angle (``"cone"``, the exact frustum distance of a cone with its
    apex at ``depth``), or nothing (``"flat"``).  It is 1-Lipschitz and, a max-union of
    exact distances, exact outside for every tip.
    Built by :func:`drill`.
    """

    def __init__(self, entry, direction, diameter, depth, tip, tip_angle):
        r = diameter / 2
        self.center, self.axis, self.radius, self.depth, self.tip = entry, direction, r, depth, tip
        if tip == "ball":
            self.shank = depth - r
        elif tip == "cone":
            self.tip_length = r / np.tan(np.radians(tip_angle) / 2)
            self.shank = depth - self.tip_length
            self.length = float(np.hypot(self.tip_length, r))
        else:
            self.shank = depth
        super().__init__(_axis_bounds(entry, direction, 0.0, depth, r))


# -- public constructors (checked) ------------------------------------------------------

def sphere(radius: float, center: ArrayLike = (0.0, 0.0, 0.0)) -> Shape:
    """Ball of ``radius`` about ``center``.

    Parameters
    ----------
    radius : float
        Radius, world units (> 0).
    center : (3,) array_like of float
        Centre, world units.

    Returns
    -------
    Shape
        A :class:`Sphere`; bounds ``center -+ radius``.

    Raises
    ------
    ParameterError
        If ``radius`` is not a finite positive number or ``center`` not three finite
        numbers.

    Notes
    -----
    ``f(p) = radius - |p - center|``, the exact signed distance.

    Examples
    --------
    >>> s = sphere(1.0)
    >>> float(s([0.0, 0.0, 0.0])[0])
    1.0
    """
    return Sphere(positive(radius, "radius"), vec3(center, "center"))


def box(size: float | ArrayLike, center: ArrayLike = (0.0, 0.0, 0.0), rounding: float = 0.0) -> Shape:
    """Axis-aligned box with full edge lengths ``size``, edges rounded by ``rounding``.

    Parameters
    ----------
    size : float or (3,) array_like of float
        Full edge length(s), world units: one number for a cube, three for a cuboid.
    center : (3,) array_like of float
        Centre, world units.
    rounding : float
        Radius of the rounded edges and corners, world units; ``0`` for sharp edges,
        at most half the shortest edge.

    Returns
    -------
    Shape
        A :class:`Box`; bounds ``center -+ size / 2``.

    Raises
    ------
    ParameterError
        If a size is not a finite positive number, ``rounding`` is negative or more than
        half the shortest edge, or ``center`` is not three finite numbers.

    Notes
    -----
    With ``q = |p - center| - (size / 2 - rounding)`` per axis,
    ``f(p) = rounding - |max(q, 0)| - min(max_k q_k, 0)``: the exact signed distance.
    """
    s = np.full(3, positive(size, "size")) if np.ndim(size) == 0 else vec3(size, "size")
    if np.any(s <= 0):
        raise ParameterError(f"size must be positive, got {size!r}")
    r = positive(rounding, "rounding", allow_zero=True)
    if r > s.min() / 2:
        raise ParameterError(f"rounding must be at most half the shortest edge ({s.min() / 2:g}), got {r:g}")
    return Box(s, vec3(center, "center"), r)


def cylinder(radius: float, height: float, center: ArrayLike = (0.0, 0.0, 0.0),
             axis: ArrayLike = (0.0, 0.0, 1.0)) -> Shape:
    """Capped cylinder of full length ``height`` centred on ``center`` along ``axis``.

    Parameters
    ----------
    radius : float
        Radius, world units (> 0).
    height : float
        Full length along the axis, world units (> 0); the caps lie at
        ``center -+ height / 2 * axis``.
    center : (3,) array_like of float
        Centre, world units.
    axis : (3,) array_like of float
        Direction of the axis (any non-zero length; normalised).

    Returns
    -------
    Shape
        A :class:`Cylinder`, the exact signed distance.

    Raises
    ------
    ParameterError
        If ``radius`` or ``height`` is not a finite positive number, ``center`` is not
        three finite numbers, or ``axis`` is zero.
    """
    return Cylinder(positive(radius, "radius"), positive(height, "height"), vec3(center, "center"),
                    unit(axis, "axis"))


def cone(radius: float, height: float, center: ArrayLike = (0.0, 0.0, 0.0), axis: ArrayLike = (0.0, 0.0, 1.0),
         top_radius: float = 0.0) -> Shape:
    """Cone (or frustum when ``top_radius > 0``) with its base on ``center``.

    The base of ``radius`` is centred on ``center``, the apex (top) at
    ``center + height * axis``.

    Parameters
    ----------
    radius : float
        Base radius, world units (> 0).
    height : float
        Distance from base to top along the axis, world units (> 0).
    center : (3,) array_like of float
        Centre of the base, world units.
    axis : (3,) array_like of float
        Direction from base to top (any non-zero length; normalised).
    top_radius : float
        Radius of the top, world units (>= 0; 0 makes a pointed cone; it may exceed
        ``radius``).

    Returns
    -------
    Shape
        A :class:`Cone`.

    Raises
    ------
    ParameterError
        If ``radius`` or ``height`` is not a finite positive number, ``top_radius`` is
        negative or not finite, ``center`` is not three finite numbers, or ``axis`` is
        zero.

    Notes
    -----
    ``f = min(n0 (radius - rho) + n1 z, z, height - z)`` with ``(rho, z)`` the radial and
    axial coordinates and ``(n0, n1)`` the unit normal of the side: 1-Lipschitz, but
    outside it underestimates the distance beyond the rims (see :class:`Cone`).
    """
    return Cone(positive(radius, "radius"), positive(height, "height"), vec3(center, "center"),
                unit(axis, "axis"), positive(top_radius, "top_radius", allow_zero=True))


def torus(major: float, minor: float, center: ArrayLike = (0.0, 0.0, 0.0),
          axis: ArrayLike = (0.0, 0.0, 1.0)) -> Shape:
    """Torus with tube radius ``minor`` around a circle of radius ``major``.

    Parameters
    ----------
    major : float
        Radius of the centre circle, world units (> 0).
    minor : float
        Radius of the tube, world units (``0 < minor < major``).
    center : (3,) array_like of float
        Centre, world units.
    axis : (3,) array_like of float
        Normal of the centre circle's plane (any non-zero length; normalised).

    Returns
    -------
    Shape
        A :class:`Torus`: ``f = minor - hypot(rho - major, z)``, the exact signed
        distance.

    Raises
    ------
    ParameterError
        If ``major`` or ``minor`` is not a finite positive number, ``minor >= major``,
        ``center`` is not three finite numbers, or ``axis`` is zero.
    """
    R, r = positive(major, "major"), positive(minor, "minor")
    if r >= R:
        raise ParameterError(f"minor radius ({r:g}) must be smaller than major radius ({R:g})")
    return Torus(R, r, vec3(center, "center"), unit(axis, "axis"))


def ellipsoid(radii: ArrayLike, center: ArrayLike = (0.0, 0.0, 0.0)) -> Shape:
    """Axis-aligned ellipsoid with semi-axes ``radii``.

    Parameters
    ----------
    radii : (3,) array_like of float
        Semi-axes along x, y, z, world units (each > 0).
    center : (3,) array_like of float
        Centre, world units.

    Returns
    -------
    Shape
        An :class:`Ellipsoid`; bounds ``center -+ radii``.

    Raises
    ------
    ParameterError
        If ``radii`` is not three finite positive numbers or ``center`` not three finite
        numbers.

    Notes
    -----
    ``f = min(radii) * (1 - |(p - center) / radii|)``: 1-Lipschitz and zero exactly on
    the surface, but not a distance away from it.
    """
    r = vec3(radii, "radii")
    if np.any(r <= 0):
        raise ParameterError(f"radii must be positive, got {radii!r}")
    return Ellipsoid(r, vec3(center, "center"))


def halfspace(point: ArrayLike, normal: ArrayLike) -> Shape:
    """Everything behind the plane through ``point``; ``normal`` points outward.

    Parameters
    ----------
    point : (3,) array_like of float
        A point on the plane, world units.
    normal : (3,) array_like of float
        Outward normal (any non-zero length; normalised).

    Returns
    -------
    Shape
        A :class:`HalfSpace`, ``f = (point - p) . normal``; unbounded unless ``normal``
        is along an axis, and then bounded on one side only.

    Raises
    ------
    ParameterError
        If ``point`` is not three finite numbers or ``normal`` is zero.
    """
    return HalfSpace(vec3(point, "point"), unit(normal, "normal"))


def drill(entry: ArrayLike, direction: ArrayLike, diameter: float, depth: float, tip: str = "ball",
          tip_angle: float = 118.0) -> Shape:
    """The solid a drill removes.

    Its axis starts at ``entry`` (which may lie outside the object) and runs along
    ``direction``; ``depth`` is the distance from ``entry`` to the deepest point of the
    tip.  Subtract it from a part: ``part - drill(...)``.

    Parameters
    ----------
    entry : (3,) array_like of float
        Start of the hole's axis, world units.
    direction : (3,) array_like of float
        Drilling direction (any non-zero length; normalised).
    diameter : float
        Hole diameter, world units (> 0).
    depth : float
        Distance from ``entry`` to the deepest point of the tip, world units; it must
        exceed the tip's length.
    tip : {"ball", "cone", "flat"}
        Shape of the bottom: a hemisphere, a cone, or a flat end.
    tip_angle : float
        Included angle of a ``"cone"`` tip in degrees, strictly between 0 and 180 (118
        for a twist drill); checked for every tip, used only by ``"cone"``.

    Returns
    -------
    Shape
        A :class:`Drill`; bounds the box around the cylinder from ``entry`` to
        ``entry + depth * direction``.

    Raises
    ------
    ParameterError
        If ``entry`` is not three finite numbers, ``direction`` is zero, ``diameter``
        or ``depth`` is not a finite positive number, ``tip`` is not one of the three
        names, ``tip_angle`` is not in (0, 180), or ``depth`` is not greater than the
        tip's length (``diameter / 2`` for a ball, ``diameter / 2 / tan(tip_angle / 2)``
        for a cone).
    """
    e = vec3(entry, "entry")
    u = unit(direction, "direction")
    d = positive(diameter, "diameter")
    L = positive(depth, "depth")
    if tip not in ("ball", "cone", "flat"):
        raise ParameterError(f"tip must be 'ball', 'cone' or 'flat', got {tip!r}")
    a = number(tip_angle, "tip_angle")
    if not 0 < a < 180:
        raise ParameterError(f"tip_angle must be between 0 and 180 degrees, got {tip_angle!r}")
    need = d / 2 if tip == "ball" else (d / 2 / np.tan(np.radians(a) / 2) if tip == "cone" else 0.0)
    if L <= need:
        raise ParameterError(f"depth ({L:g}) must exceed the {tip} tip's length ({need:g})")
    return Drill(e, u, d, L, tip, a)
