"""Space warps (HyperFun's space-map primitives, ``sdf``'s deformations): twist, bend, taper.

Each evaluates its child at mapped points, ``f(p) = child(w(p))`` (times the taper's
scale), so the field is no longer a distance.  Bounds are proven from the child's box.
Their fields are written once, as opcodes (:func:`~.lowering.lower_rotational`,
``lower_taper``), whose interval rules bound the map over a query box and then the
child over the mapped box.

* :func:`twist`: rotate each z-slice by ``k z`` radians about the z axis (``sdf``);
* :func:`bend`: rotate each x-slice by ``k x`` radians about the z axis (``sdf``'s
  ``bend``, Quilez's cheap bend);
* :func:`taper`: scale x and y by a factor linear in z (HyperFun's ``hfTaperZ``).
"""
from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from .base import Shape, number, positive


class Rotational(Shape):
    """Twist or bend: the child at ``R(k u) (x, y)``, ``u = z`` (twist) or ``x`` (bend).

    Bounds: the disc of the child's x-y box about the axis (rotations keep ``|(x, y)|``),
    the child's z range.  Built by :func:`twist` and :func:`bend`.
    """

    def __init__(self, child, k, along):
        self.child, self.children, self.k, self.along = child, (child,), k, along
        lo, hi = child._bounds
        r = float(np.hypot(max(abs(lo[0]), abs(hi[0])), max(abs(lo[1]), abs(hi[1]))))
        super().__init__(((-r, -r, lo[2]), (r, r, hi[2])))

    def reach_bound(self):
        """The proven reach ``(lo, hi, phi)`` (see :func:`~volcsg.shapes.csg.reach`): the
        rotation keeps ``|(x, y)|`` and ``z``, so a distance field stays ``<= -d`` at
        ``d`` outside the box; any other child gives ``phi = 0``."""
        lo, hi = self._bounds
        return lo, hi, (lambda d: -d) if self.child.distance_outside else (lambda d: 0.0 * d)


class Taper(Shape):
    """The child with x and y scaled by ``s(z)``: ``f = s child(x / s, y / s, z)``.

    ``s`` goes linearly from 1 at ``z0`` to ``factor`` at ``z1`` (held outside).  Built
    by :func:`taper`.
    """

    def __init__(self, child, factor, z0, z1):
        self.child, self.children, self.factor, self.z0, self.z1 = child, (child,), factor, z0, z1
        lo, hi = child._bounds
        s = np.array([min(1.0, factor), max(1.0, factor)])
        with np.errstate(invalid="ignore"):
            blo = np.minimum(lo[:2] * s[0], lo[:2] * s[1])
            bhi = np.maximum(hi[:2] * s[0], hi[:2] * s[1])
        super().__init__(((blo[0], blo[1], lo[2]), (bhi[0], bhi[1], hi[2])))

    def reach_bound(self):
        """The proven reach ``(lo, hi, phi)`` (see :func:`~volcsg.shapes.csg.reach`):
        ``phi(d) = -d min(s) / max(s)`` for a distance field, else 0."""
        lo, hi = self._bounds
        if not self.child.distance_outside:
            return lo, hi, (lambda d: 0.0 * d)
        ratio = min(1.0, self.factor) / max(1.0, self.factor)
        return lo, hi, (lambda d: -ratio * d)


def _bounded_xy(shape, what):
    if not isinstance(shape, Shape):
        raise ParameterError(f"{what} needs a Shape, got {type(shape).__name__}")
    lo, hi = shape._bounds
    if not (np.all(np.isfinite(lo[:2])) and np.all(np.isfinite(hi[:2]))):
        raise ParameterError(f"{what} needs a shape bounded in x and y, got {lo.tolist()} .. {hi.tolist()}")
    return shape


def twist(shape: Shape, k: float) -> Shape:
    """Twist ``shape`` about the z axis by ``k`` radians per unit of z (``sdf``'s ``twist``).

    Parameters
    ----------
    shape : Shape
        Bounded in x and y.
    k : float
        Twist rate, radians per world unit along z (the slice at height ``z`` of the
        result is the shape's slice rotated by ``-k z``).

    Returns
    -------
    Shape
        A :class:`Rotational` warp.

    Raises
    ------
    ParameterError
        If ``shape`` is not a Shape bounded in x and y, or ``k`` is not finite.
    """
    return Rotational(_bounded_xy(shape, "twist"), number(k, "k"), 2)


def bend(shape: Shape, k: float) -> Shape:
    """Bend ``shape`` in the x-y plane by ``k`` radians per unit of x (``sdf``'s ``bend``).

    Parameters
    ----------
    shape : Shape
        Bounded in x and y, typically long along x.
    k : float
        Bend rate, radians per world unit along x.

    Returns
    -------
    Shape
        A :class:`Rotational` warp: the child at ``R(k x) (x, y)``.

    Raises
    ------
    ParameterError
        If ``shape`` is not a Shape bounded in x and y, or ``k`` is not finite.
    """
    return Rotational(_bounded_xy(shape, "bend"), number(k, "k"), 0)


def taper(shape: Shape, factor: float, z0: float | None = None, z1: float | None = None) -> Shape:
    """Scale the x-y sections of ``shape`` from 1 at ``z0`` to ``factor`` at ``z1``.

    Parameters
    ----------
    shape : Shape
    factor : float
        Scale of the section at ``z1`` (> 0); linear in between, held beyond.
    z0, z1 : float, optional
        Heights, world units, ``z0 != z1``; default the shape's z bounds.

    Returns
    -------
    Shape
        A :class:`Taper`: ``s(z) child(x / s, y / s, z)``; its volume, for a prism of
        section ``A`` from ``z0`` to ``z1``, is ``A (z1 - z0) (1 + f + f^2) / 3``.

    Raises
    ------
    ParameterError
        If ``factor`` is not a finite positive number, ``z0``/``z1`` are not finite
        (or not given for a shape unbounded in z) or equal.
    """
    if not isinstance(shape, Shape):
        raise ParameterError(f"taper needs a Shape, got {type(shape).__name__}")
    f = positive(factor, "factor")
    lo, hi = shape._bounds
    a = number(lo[2] if z0 is None else z0, "z0") if (z0 is not None or np.isfinite(lo[2])) else None
    b = number(hi[2] if z1 is None else z1, "z1") if (z1 is not None or np.isfinite(hi[2])) else None
    if a is None or b is None or a == b:
        raise ParameterError(f"taper needs two different finite heights z0, z1, got {z0!r}, {z1!r}")
    return Taper(shape, f, a, b)
