"""Modelling operations that make parts: extrude, revolve, shell, repetition.

Each takes Shapes and returns a Shape with proven bounds and interval bounds, so the
sparse sampler keeps pruning:

* :func:`extrude` (a 2-D profile of :mod:`.profiles` along z, with ``twist`` and
  ``taper``) and :func:`revolve` (a profile about the z axis), as fogleman's ``sdf``;
* :func:`shell`: the solid hollowed to a wall of ``thickness`` (inside the surface by
  default; ``side="center"`` is ``sdf``'s ``shell``);
* :func:`repeat` (a lattice of copies, ``sdf``'s ``repeat``), :func:`mirror` (the
  shape and its mirror image) and :func:`polar_array` (copies about the z axis,
  ``sdf``'s ``circular_array``).

Space warps (twist, bend, taper) live in :mod:`.warps`.  Every one of these
functions is also a method of :class:`~volcsg.shapes.base.Shape` (``part.shell(0.1)``,
``profile.extrude(2.0)``), registered at the end of this module, as in ``sdf``.
"""
from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ParameterError
from .base import Shape, Transformed, number, positive, unit, vec3
from .csg import Complement, Intersection, Join, Offset, Union, reach, reach_bounds
from .primitives import HalfSpace
from .profiles import Profile


MAX_COPIES = 64     # candidate copies per box in a repeat's interval before it gives up (-inf, inf)
MAX_OVERLAP = 125   # copies one point of a repeat may have to evaluate (shape wider than the spacing)


def _shape(x, name):
    if not isinstance(x, Shape):
        raise ParameterError(f"{name} must be a Shape, got {type(x).__name__}")
    return x


def plane_bounds(shape):
    """The x-y box of a profile (a shape constant along z), through its CSG tree.

    Parameters
    ----------
    shape : Shape

    Returns
    -------
    lo, hi : (2,) ndarray of float64
        A box of the plane outside which the profile is ``<= 0`` (entries may be
        infinite).  Unlike ``shape.bounds`` it stays finite for a profile rotated
        about z, and for unions and intersections of such.
    """
    t = type(shape)
    if t is Transformed and not np.any(shape.a[2, :2]) and not np.any(shape.a[:2, 2]):
        clo, chi = plane_bounds(shape.child)
        if np.all(np.isfinite(clo)) and np.all(np.isfinite(chi)):
            c = np.array([[clo[0], clo[1]], [chi[0], clo[1]], [clo[0], chi[1]], [chi[0], chi[1]]])
            c = c @ shape.a[:2, :2].T + shape.t[:2]
            return c.min(axis=0), c.max(axis=0)
    elif (t is Union or (t is Join and shape.union)) and not shape.bounded:
        parts = [plane_bounds(c) for c in shape.children]
        lo, hi = np.min([p[0] for p in parts], axis=0), np.max([p[1] for p in parts], axis=0)
        if t is Join:       # the join reaches at most its radius past the plain union
            lo, hi = lo - shape.radius, hi + shape.radius
        return lo, hi
    elif (t is Intersection or (t is Join and not shape.union)) \
            and any(type(c) is not Complement for c in shape.children):
        parts = [plane_bounds(c) for c in shape.children if type(c) is not Complement]
        return np.max([p[0] for p in parts], axis=0), np.min([p[1] for p in parts], axis=0)
    elif t is Offset and shape.distance > 0 and shape.child.distance_outside:
        lo, hi = plane_bounds(shape.child)
        return lo - shape.distance, hi + shape.distance
    return shape._bounds[0][:2].copy(), shape._bounds[1][:2].copy()


def z_invariant(shape):
    """Whether ``shape``'s field provably does not depend on z (a profile).

    Parameters
    ----------
    shape : Shape

    Returns
    -------
    bool
        True for the profiles of :mod:`.profiles`, half-spaces with a normal in the x-y
        plane, and unions, intersections, joins, complements, offsets and z-preserving
        transforms of such.
    """
    t = type(shape)
    if isinstance(shape, Profile):
        return True
    if t is HalfSpace:
        return shape.normal[2] == 0
    if t is Transformed:
        return not np.any(shape.a[2, :2]) and not np.any(shape.a[:2, 2]) and z_invariant(shape.child)
    if t in (Union, Intersection, Join, Complement, Offset):
        return all(z_invariant(c) for c in shape.children)
    return False


class Extrude(Shape):
    """A profile extruded along z from ``-height / 2`` to ``height / 2``; see :func:`extrude`.

    Without twist and taper, with ``a = g(x, y, 0)`` and ``b = height / 2 - |z|``,
    ``f = max(min(a, b), 0) - hypot(max(-a, 0), max(-b, 0))``: the
    exact distance when ``g`` is (Lipschitz and ``distance_outside`` follow ``g``).
    With them, the section at height ``z`` is the profile scaled by ``s(z)`` and
    rotated by ``theta(z)`` (both linear from the bottom, 1 and 0, to the top,
    ``taper`` and ``twist``): ``g_z(x, y) = s g(R(-theta) (x, y) / s, 0)``, which is
    not a distance; intervals then come from interval arithmetic on that map.
    """

    def __init__(self, child, height, twist, taper):
        self.child, self.children = child, (child,)
        self.h2, self.height, self.twist, self.taper = height / 2, height, twist, taper
        plo, phi = plane_bounds(child)
        plain = twist == 0 and taper == 1
        if plain:
            self.lipschitz = None if child.lipschitz is None else max(child.lipschitz, 1.0)
            self.distance_outside = child.distance_outside and z_invariant(child)
        elif twist != 0:
            r = float(np.max(np.hypot(np.maximum(abs(plo[0]), abs(phi[0])),
                                      np.maximum(abs(plo[1]), abs(phi[1]))))) * max(1.0, taper)
            plo, phi = np.array([-r, -r]), np.array([r, r])
        else:
            s = np.array([min(1.0, taper), max(1.0, taper)])
            plo, phi = np.minimum(plo * s[0], plo * s[1]), np.maximum(phi * s[0], phi * s[1])
        self.plain = plain
        super().__init__(((plo[0], plo[1], -self.h2), (phi[0], phi[1], self.h2)))

    def reach_bound(self):
        """The proven reach ``(lo, hi, phi)`` (see :func:`~volcsg.shapes.csg.reach`).

        For a twisted or tapered extrusion of a distance field, a point ``d`` outside the
        box maps to a section point at least ``d / max(s)`` from the profile's box, so
        ``phi(d) = -d min(s) / max(s)``; otherwise ``phi = 0`` (``f <= 0`` outside)."""
        lo, hi = self._bounds
        if not (self.child.distance_outside and z_invariant(self.child)):
            return lo, hi, (lambda d: 0.0 * d)
        ratio = min(1.0, self.taper) / max(1.0, self.taper)
        return lo, hi, (lambda d: -ratio * d)


class Revolve(Shape):
    """A profile revolved about the z axis: ``f = g(hypot(x, y) - offset, z, 0)``; see :func:`revolve`.

    The profile's x is the distance from the axis (less ``offset``), its y the height.
    1-Lipschitz and exact when ``g`` is, as long as the profile lies where
    ``x >= -offset``.  The interval evaluates ``g`` over the range of the radius over
    the box (exact: nearest and farthest points of the box from the axis).
    """

    def __init__(self, child, offset):
        self.child, self.children, self.offset = child, (child,), offset
        plo, phi = plane_bounds(child)
        r = phi[0] + offset
        self.lipschitz = child.lipschitz
        self.distance_outside = child.distance_outside and plo[0] + offset >= 0 and z_invariant(child)
        super().__init__(((-r, -r, plo[1]), (r, r, phi[1])))


SHELL_SIDES = ("inside", "center", "outside")


class Shell(Shape):
    """A wall along the surface: ``f = min(g - a, b - g)``; see :func:`shell`.

    ``(a, b) = (0, t)`` inside the surface, ``(-t/2, t/2)`` centred on it, ``(-t, 0)``
    outside it.  ``f`` peaks at ``g = (a + b) / 2``, so its interval is the smaller end
    value and the value at the point of the child's range nearest the peak.
    Lipschitz as the child; bounds from the child's :func:`~volcsg.shapes.csg.reach`
    grown by ``-a``.
    """

    def __init__(self, child, thickness, side, bounds=None):
        self.child, self.children, self.thickness, self.side = child, (child,), thickness, side
        self.a, self.b = {"inside": (0.0, thickness), "center": (-thickness / 2, thickness / 2),
                          "outside": (-thickness, 0.0)}[side]
        self.lipschitz = child.lipschitz
        self.distance_outside = child.distance_outside and side == "inside"
        if bounds is None:
            bounds = child._bounds if side == "inside" else reach_bounds(self.reach_bound(), "shell")
        super().__init__(bounds)

    def reach_bound(self):
        """The proven reach ``(lo, hi, phi)`` (see :func:`~volcsg.shapes.csg.reach`)."""
        lo, hi, phi = reach(self.child)
        return lo, hi, lambda d: phi(d) - self.a


class Repeat(Shape):
    """Copies of a shape on a lattice: ``f = max_i child(p - i * spacing)``; see :func:`repeat`.

    Only the copies that can hold ``p`` are evaluated: the nearest lattice index
    ``round(p / spacing)`` (clamped to ``-count .. count``) plus the fixed offsets that
    cover the child's extent.  So ``f > 0`` exactly where some copy is positive, and
    ``f`` is at most the union of all copies (``distance_outside`` follows the child).
    The interval takes every copy that any point of the box may evaluate.
    """

    def __init__(self, child, spacing, count):
        self.child, self.children, self.spacing, self.count = child, (child,), spacing, count
        clo, chi = child._bounds
        rep = spacing > 0
        with np.errstate(invalid="ignore", divide="ignore"):
            olo = np.where(rep, np.minimum(np.ceil(-chi / np.where(rep, spacing, 1) - 0.5), 0), 0)
            ohi = np.where(rep, np.maximum(np.floor(-clo / np.where(rep, spacing, 1) + 0.5), 0), 0)
        if not (np.all(np.isfinite(olo)) and np.all(np.isfinite(ohi))):
            raise ParameterError("repeat needs a bounded shape along every repeated axis")
        with np.errstate(over="ignore"):
            n = float(np.prod(ohi - olo + 1))       # in floats: a tiny spacing overflows an int
        if not n <= MAX_OVERLAP:
            raise ParameterError(f"repeat: each point would evaluate {n:.3g} overlapping copies (more than "
                                 f"{MAX_OVERLAP}); use a larger spacing, or union the copies")
        n = int(n)
        self.offsets = np.array(list(itertools.product(*[range(int(a), int(b) + 1) for a, b in zip(olo, ohi)])),
                                dtype=np.float64)
        self.olo, self.ohi = olo, ohi
        self.distance_outside = child.distance_outside
        reach_lo = np.where(rep, -count * spacing, 0.0)
        with np.errstate(invalid="ignore"):
            lo = np.where(rep, clo + reach_lo, clo)
            hi = np.where(rep, chi - reach_lo, chi)
        super().__init__((lo, hi))

    def reach_bound(self):
        """The proven reach ``(lo, hi, phi)`` (see :func:`~volcsg.shapes.csg.reach`)."""
        lo, hi, phi = reach(self.child)
        rep = self.spacing > 0
        with np.errstate(invalid="ignore"):
            return (np.where(rep, lo - self.count * self.spacing, lo),
                    np.where(rep, hi + self.count * self.spacing, hi), phi)


# -- public constructors (checked) ---------------------------------------------------------

def extrude(profile: Shape, height: float, twist: float = 0.0, taper: float = 1.0) -> Shape:
    """Extrude a 2-D profile along z, from ``z = -height / 2`` to ``height / 2``.

    Parameters
    ----------
    profile : Shape
        A profile of :mod:`volcsg.shapes.profiles` (or any shape: its section at
        ``z = 0`` is extruded).
    height : float
        Length of the prism, world units (> 0); centred on ``z = 0`` as ``sdf``'s
        ``extrude``.
    twist : float
        Rotation of the top section against the bottom one, degrees, counter-clockwise
        seen from +z (OpenSCAD's ``linear_extrude`` turns the other way).
    taper : float
        Scale of the top section against the bottom one (> 0; 1: a prism).

    Returns
    -------
    Shape
        An :class:`Extrude`; bounds the profile's x-y box (grown to hold the twisted or
        tapered sections) times ``-height/2 .. height/2``.

    Raises
    ------
    ParameterError
        If ``profile`` is not a Shape or its x-y box is not finite, ``height`` or
        ``taper`` is not a finite positive number, or ``twist`` is not finite.

    Notes
    -----
    Without twist and taper the field is the exact distance of the prism when the
    profile's is (Quilez's ``opExtrusion``).  The volume is ``A height`` (twisted too)
    and ``A height (1 + taper + taper^2) / 3`` tapered, ``A`` the profile's area.
    """
    profile = _shape(profile, "profile")
    h = positive(height, "height")
    t = np.radians(number(twist, "twist"))
    s = positive(taper, "taper")
    plo, phi = plane_bounds(profile)
    if not (np.all(np.isfinite(plo)) and np.all(np.isfinite(phi))):
        raise ParameterError(f"extrude needs a profile bounded in x and y, got {plo.tolist()} .. {phi.tolist()}")
    return Extrude(profile, h, t, s)


def revolve(profile: Shape, offset: float = 0.0) -> Shape:
    """Revolve a 2-D profile about the z axis (``sdf``'s ``revolve``).

    The profile's x axis becomes the distance from the z axis (plus ``offset``), its y
    axis the height z.

    Parameters
    ----------
    profile : Shape
        A profile (its section at ``z = 0`` is used), with its x-y box finite.
    offset : float
        Added to the profile's x before revolving, world units: ``revolve(circle(r),
        R)`` is a torus of major radius ``R``.

    Returns
    -------
    Shape
        A :class:`Revolve`.

    Raises
    ------
    ParameterError
        If ``profile`` is not a Shape or is unbounded in x-y, ``offset`` is not finite,
        or no part of the profile lies at ``x > -offset``.

    Notes
    -----
    The volume is Pappus's ``2 pi`` times the first moment of the part of the profile
    at ``x >= -offset`` about ``x = -offset``.
    """
    profile = _shape(profile, "profile")
    off = number(offset, "offset")
    plo, phi = plane_bounds(profile)
    if not (np.all(np.isfinite(plo)) and np.all(np.isfinite(phi))):
        raise ParameterError(f"revolve needs a profile bounded in x and y, got {plo.tolist()} .. {phi.tolist()}")
    if phi[0] + off <= 0:
        raise ParameterError(f"offset ({off:g}) leaves no part of the profile at x > -offset "
                             f"(its x reaches {phi[0]:g})")
    return Revolve(profile, off)


def shell(shape: Shape, thickness: float, side: str = "inside", bounds: Sequence[ArrayLike] | None = None) -> Shape:
    """The solid hollowed to a wall of ``thickness`` along its surface.

    Parameters
    ----------
    shape : Shape
        The solid; its field should be a distance (or close to one) for the wall to
        have the stated thickness.
    thickness : float
        Wall thickness, world units (> 0).
    side : {"inside", "center", "outside"}
        Where the wall lies: inside the surface (the part keeps its outer size: a
        hollow part), centred on it (``sdf``'s ``shell``), or outside it.
    bounds : pair of (3,) array_like of float, optional
        Bounds of the result, needed only for ``"center"`` and ``"outside"`` where the
        shape's reach proves none.

    Returns
    -------
    Shape
        A :class:`Shell`: ``min(f, t - f)`` inside, ``t/2 - |f|`` centred,
        ``min(f + t, -f)`` outside.

    Raises
    ------
    ParameterError
        If ``shape`` is not a Shape, ``thickness`` is not a finite positive number or
        ``side`` is unknown.
    BoundsError
        For ``"center"`` or ``"outside"`` without ``bounds`` when the shape's reach
        proves no bound.

    Notes
    -----
    A closed solid shelled inside is a hollow part with a sealed cavity: two surfaces,
    the outer one and the cavity's (no opening; subtract one to make it).
    """
    shape = _shape(shape, "shape")
    t = positive(thickness, "thickness")
    if side not in SHELL_SIDES:
        raise ParameterError(f"side must be one of {SHELL_SIDES}, got {side!r}")
    if bounds is not None:
        lo, hi = (np.asarray(b, dtype=np.float64).reshape(3) for b in bounds)
        if np.any(lo >= hi) or not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise ParameterError(f"bounds must be finite with lo < hi, got {bounds!r}")
        bounds = (lo, hi)
    return Shell(shape, t, side, bounds)


def _counts(count):
    if count is None:
        return np.full(3, np.inf)
    c = np.full(3, float(count)) if np.ndim(count) == 0 else vec3(count, "count")
    if np.any(c < 0) or np.any(c != np.round(c)) or np.any(c > 10000):
        raise ParameterError(f"count must be whole numbers from 0 to 10000, got {count!r}")
    return c


def repeat(shape: Shape, spacing: float | Sequence[float], count: int | Sequence[int] | None = None) -> Shape:
    """Copies of ``shape`` at ``i * spacing``, ``i = -count .. count`` per axis (``sdf``'s ``repeat``).

    Parameters
    ----------
    shape : Shape
        The copy at the origin; bounded along every repeated axis.
    spacing : float or (3,) array_like of float
        Lattice step per axis, world units (>= 0; 0: no copies along that axis).
    count : int or (3,) array_like of int, optional
        Copies on each side of the origin per axis (``2 count + 1`` in all); None:
        endless (the result is then unbounded: sample it with ``bounds=``).

    Returns
    -------
    Shape
        A :class:`Repeat`; bounds the hull of the outermost copies.

    Raises
    ------
    ParameterError
        If ``shape`` is not a Shape or is unbounded along a repeated axis, a spacing is
        negative or not finite (or all are 0), a count is not a whole number from 0
        to 10000, or the shape is so much wider than the spacing that a point would
        evaluate more than :data:`MAX_OVERLAP` (125) copies.

    Notes
    -----
    Each point evaluates only the copies whose bounds may hold it (1 when the shape
    fits in half a cell, up to 2 or 3 per axis when copies overlap), so ``f > 0``
    exactly inside the union of all copies.
    """
    shape = _shape(shape, "shape")
    s = np.full(3, positive(spacing, "spacing", allow_zero=True)) if np.ndim(spacing) == 0 \
        else vec3(spacing, "spacing")
    if np.any(s < 0) or not np.any(s > 0):
        raise ParameterError(f"spacing must be >= 0 and not all 0, got {spacing!r}")
    counts = np.where(s > 0, _counts(count), 0.0)
    # the farthest copy's position (endless copies: the spacing itself) must stay far from overflow
    if not all(float(si) * (float(ci) + 1.0 if math.isfinite(ci) else 1.0) < 1e150 for si, ci in zip(s, counts)):
        raise ParameterError(f"spacing {spacing!r} x count {count!r} reaches beyond 1e150: the copies' "
                             "positions would overflow")
    return Repeat(shape, s, counts)


def mirror(shape: Shape, normal: ArrayLike = (1.0, 0.0, 0.0), point: ArrayLike = (0.0, 0.0, 0.0), keep: bool = True) -> Shape:
    """The shape and its mirror image in the plane through ``point`` normal to ``normal``.

    Parameters
    ----------
    shape : Shape
    normal : (3,) array_like of float
        Normal of the mirror plane (any non-zero length).
    point : (3,) array_like of float
        A point of the mirror plane, world units.
    keep : bool
        Keep the shape itself (the union of both, a symmetric part); False: the
        mirror image only.

    Returns
    -------
    Shape
        A :class:`~volcsg.shapes.csg.Union` of the shape and a reflected
        :class:`~volcsg.shapes.base.Transformed` copy (compiled with the rest of the
        tree), or the copy alone.

    Raises
    ------
    ParameterError
        If ``shape`` is not a Shape, ``normal`` is zero or ``point`` not finite.
    """
    shape = _shape(shape, "shape")
    n, c = unit(normal, "normal"), vec3(point, "point")
    a = np.eye(3) - 2.0 * np.outer(n, n)
    image = Transformed(shape, a, c - a @ c)
    return Union([shape, image], "minmax") if keep else image


def polar_array(shape: Shape, count: int, offset: float = 0.0) -> Shape:
    """``count`` copies of ``shape`` evenly about the z axis (``sdf``'s ``circular_array``).

    Parameters
    ----------
    shape : Shape
        The first copy (before ``offset``).
    count : int
        Number of copies, 1 to 1000, at ``360 / count`` degree steps.
    offset : float
        Move the shape by ``offset`` along +x before copying, world units.

    Returns
    -------
    Shape
        A :class:`~volcsg.shapes.csg.Union` of rotated copies (a single copy for
        ``count = 1``); its cost is ``count`` evaluations of the shape.

    Raises
    ------
    ParameterError
        If ``shape`` is not a Shape, ``count`` is not a whole number from 1 to 1000 or
        ``offset`` is not finite.
    """
    shape = _shape(shape, "shape")
    if isinstance(count, bool) or not isinstance(count, (int, float, np.integer, np.floating)) \
            or count != int(count) or not 1 <= count <= 1000:
        raise ParameterError(f"count must be a whole number from 1 to 1000, got {count!r}")
    base = shape.translate((number(offset, "offset"), 0.0, 0.0)) if offset else shape
    copies = [base] + [base.rotate((0, 0, 1), 360.0 * i / int(count)) for i in range(1, int(count))]
    return copies[0] if len(copies) == 1 else Union(copies, "minmax")


circular_array = polar_array


def orient(shape: Shape, axis: ArrayLike) -> Shape:
    """Turn ``shape`` so that its +z axis points along ``axis`` (``sdf``'s ``orient``).

    Parameters
    ----------
    shape : Shape
    axis : (3,) array_like of float
        The new direction of +z (any non-zero length).

    Returns
    -------
    Shape
        A :class:`~volcsg.shapes.base.Transformed` rotation (about the origin, by the
        smallest angle; a half turn about x for ``-z``).

    Raises
    ------
    ParameterError
        If ``shape`` is not a Shape or ``axis`` is zero or not three finite numbers.
    """
    shape = _shape(shape, "shape")
    a = unit(axis, "axis")
    turn = np.cross([0.0, 0.0, 1.0], a)
    if np.linalg.norm(turn) < 1e-12:
        return shape if a[2] > 0 else shape.rotate((1, 0, 0), 180.0)
    return shape.rotate(turn, np.degrees(np.arccos(np.clip(a[2], -1.0, 1.0))))
