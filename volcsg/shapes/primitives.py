"""Primitive solids as exact (or 1-Lipschitz) signed distance fields, f > 0 inside.

Each constructor checks its arguments and raises :class:`~volcsg.errors.ParameterError`
naming the parameter.  ``center`` defaults to the origin and ``axis`` to +z.  All
primitives are 1-Lipschitz, so the sparse sampler's block test ``|f(c)| > r`` is a
proof; those that are exact distance fields outside also set ``distance_outside``.
"""
from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from .base import Shape, number, positive, unit, vec3


def _frame(axis):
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
    def __init__(self, radius, center):
        self.radius, self.center = radius, center
        super().__init__((center - radius, center + radius))

    def _eval(self, p):
        return self.radius - np.linalg.norm(p - self.center, axis=1)

    def _interval(self, lo, hi):
        # exact: nearest and farthest points of each box from the centre
        near = np.linalg.norm(np.clip(self.center, lo, hi) - self.center, axis=1)
        far = np.linalg.norm(np.maximum(np.abs(lo - self.center), np.abs(hi - self.center)), axis=1)
        return self.radius - far, self.radius - near


class Box(_Primitive):
    def __init__(self, size, center, rounding):
        self.half, self.center, self.rounding = size / 2, center, rounding
        super().__init__((center - size / 2, center + size / 2))

    def _eval(self, p):
        q = np.abs(p - self.center) - (self.half - self.rounding)
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
        inside = np.minimum(q.max(axis=1), 0.0)
        return self.rounding - outside - inside


class _Axial(_Primitive):
    """Helper for solids of revolution: local (rho, z) about ``center`` and ``axis``."""

    def _rz(self, p):
        d = p - self.center
        z = d @ self.axis
        rho = np.linalg.norm(d - z[:, None] * self.axis, axis=1)
        return rho, z


class Cylinder(_Axial):
    def __init__(self, radius, height, center, axis):
        self.radius, self.h2, self.center, self.axis = radius, height / 2, center, axis
        super().__init__(_axis_bounds(center, axis, -height / 2, height / 2, radius))

    def _eval(self, p):
        rho, z = self._rz(p)
        d = np.stack([rho - self.radius, np.abs(z) - self.h2], axis=1)
        return -(np.minimum(d.max(axis=1), 0.0) + np.linalg.norm(np.maximum(d, 0.0), axis=1))


class Cone(_Axial):
    """Frustum from radius ``r0`` at the base (``center``) to ``r1`` at ``center + height*axis``."""

    def __init__(self, radius, height, center, axis, top_radius):
        self.r0, self.r1, self.height, self.center, self.axis = radius, top_radius, height, center, axis
        length = np.hypot(height, top_radius - radius)
        self._n = (height / length, (top_radius - radius) / length)
        super().__init__(_axis_bounds(center, axis, 0.0, height, max(radius, top_radius)))

    def _eval(self, p):
        rho, z = self._rz(p)
        side = self._n[0] * (self.r0 - rho) + self._n[1] * z
        return np.minimum(np.minimum(side, z), self.height - z)


class Torus(_Axial):
    def __init__(self, major, minor, center, axis):
        self.major, self.minor, self.center, self.axis = major, minor, center, axis
        super().__init__(_axis_bounds(center, axis, -minor, minor, major + minor))

    def _eval(self, p):
        rho, z = self._rz(p)
        return self.minor - np.hypot(rho - self.major, z)


class Ellipsoid(Shape):
    """``f = min(r) * (1 - |(p - c) / r|)``: 1-Lipschitz, exact on the surface."""

    lipschitz = 1.0

    def __init__(self, radii, center):
        self.radii, self.center = radii, center
        super().__init__((center - radii, center + radii))

    def _eval(self, p):
        return self.radii.min() * (1.0 - np.linalg.norm((p - self.center) / self.radii, axis=1))


class HalfSpace(_Primitive):
    """The solid behind a plane: ``f = (point - p) . n``, inside where ``n`` points away."""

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

    def _eval(self, p):
        return (self.point - p) @ self.normal


class Drill(_Axial):
    """A drill-hole solid: shank from ``entry`` along ``direction``, then the tip.

    ``depth`` is the distance from ``entry`` to the deepest point of the tip.  The
    field is the max-union of a capped cylinder and the tip (ball, cone or nothing),
    so it is 1-Lipschitz and exact outside.
    """

    def __init__(self, entry, direction, diameter, depth, tip, tip_angle):
        r = diameter / 2
        self.center, self.axis, self.radius, self.depth, self.tip = entry, direction, r, depth, tip
        if tip == "ball":
            self.shank = depth - r
        elif tip == "cone":
            self.tip_length = r / np.tan(np.radians(tip_angle) / 2)
            self.shank = depth - self.tip_length
        else:
            self.shank = depth
        super().__init__(_axis_bounds(entry, direction, 0.0, depth, r))

    def _eval(self, p):
        rho, z = self._rz(p)
        zc = z - self.shank / 2
        d = np.stack([rho - self.radius, np.abs(zc) - self.shank / 2], axis=1)
        f = -(np.minimum(d.max(axis=1), 0.0) + np.linalg.norm(np.maximum(d, 0.0), axis=1))
        if self.tip == "ball":
            f = np.maximum(f, self.radius - np.hypot(rho, z - self.shank))
        elif self.tip == "cone":
            length = np.hypot(self.tip_length, self.radius)
            side = (self.tip_length * (self.radius - rho) - self.radius * (z - self.shank)) / length
            f = np.maximum(f, np.minimum(side, z - self.shank))
        return f


# -- public constructors (checked) ------------------------------------------------------

def sphere(radius, center=(0.0, 0.0, 0.0)):
    """Ball of ``radius`` about ``center``."""
    return Sphere(positive(radius, "radius"), vec3(center, "center"))


def box(size, center=(0.0, 0.0, 0.0), rounding=0.0):
    """Axis-aligned box with full edge lengths ``size`` (a number or three), edges
    rounded by ``rounding`` (at most half the shortest edge)."""
    s = np.full(3, positive(size, "size")) if np.ndim(size) == 0 else vec3(size, "size")
    if np.any(s <= 0):
        raise ParameterError(f"size must be positive, got {size!r}")
    r = positive(rounding, "rounding", allow_zero=True)
    if r > s.min() / 2:
        raise ParameterError(f"rounding must be at most half the shortest edge ({s.min() / 2:g}), got {r:g}")
    return Box(s, vec3(center, "center"), r)


def cylinder(radius, height, center=(0.0, 0.0, 0.0), axis=(0.0, 0.0, 1.0)):
    """Capped cylinder of full length ``height`` centred on ``center`` along ``axis``."""
    return Cylinder(positive(radius, "radius"), positive(height, "height"), vec3(center, "center"),
                    unit(axis, "axis"))


def cone(radius, height, center=(0.0, 0.0, 0.0), axis=(0.0, 0.0, 1.0), top_radius=0.0):
    """Cone (or frustum when ``top_radius > 0``) with its base of ``radius`` centred on
    ``center`` and its apex (top) at ``center + height * axis``."""
    return Cone(positive(radius, "radius"), positive(height, "height"), vec3(center, "center"),
                unit(axis, "axis"), positive(top_radius, "top_radius", allow_zero=True))


def torus(major, minor, center=(0.0, 0.0, 0.0), axis=(0.0, 0.0, 1.0)):
    """Torus with tube radius ``minor`` around a circle of radius ``major``."""
    R, r = positive(major, "major"), positive(minor, "minor")
    if r >= R:
        raise ParameterError(f"minor radius ({r:g}) must be smaller than major radius ({R:g})")
    return Torus(R, r, vec3(center, "center"), unit(axis, "axis"))


def ellipsoid(radii, center=(0.0, 0.0, 0.0)):
    """Axis-aligned ellipsoid with semi-axes ``radii (3,)``."""
    r = vec3(radii, "radii")
    if np.any(r <= 0):
        raise ParameterError(f"radii must be positive, got {radii!r}")
    return Ellipsoid(r, vec3(center, "center"))


def halfspace(point, normal):
    """Everything behind the plane through ``point``; ``normal`` points outward."""
    return HalfSpace(vec3(point, "point"), unit(normal, "normal"))


def drill(entry, direction, diameter, depth, tip="ball", tip_angle=118.0):
    """The solid a drill removes: its axis starts at ``entry`` (which may lie outside
    the object) and runs along ``direction``; ``depth`` is the distance from ``entry``
    to the deepest point of the tip.  ``tip`` is ``"ball"``, ``"cone"`` (with the
    included ``tip_angle`` in degrees, 118 for a twist drill) or ``"flat"``."""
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
