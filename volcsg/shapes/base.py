"""Shape: the node type of volcsg's F-rep expression tree.

A Shape maps points ``(N, 3) float64`` (world units) to values ``(N,) float64`` with
the F-rep sign convention: ``f > 0`` inside, ``f = 0`` on the surface, ``f < 0``
outside.  Every Shape also knows

* ``bounds``: a conservative axis-aligned box ``(lo, hi)`` outside which ``f <= 0``
  (entries may be infinite, for example for a half-space);
* ``interval(lo, hi)``: proven lower and upper bounds of ``f`` over each of ``B``
  boxes (interval arithmetic through the tree, or a declared Lipschitz constant at
  the leaves).  The sparse sampler skips a block only where this proves that the
  surface cannot pass;
* ``gradient(points)``: exact (forward mode) where the tree has a field program
  (:meth:`Shape.program`), else central differences of ``f``.

Operators read like the paper: ``a | b`` union, ``a & b`` intersection, ``a - b``
difference, ``~a`` complement (min/max by default; see :mod:`volcsg.shapes.csg`
for Rvachev's R-functions and Pasko's blends).
"""
from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ParameterError

if TYPE_CHECKING:        # for the annotations only
    from .program import Program


#: Points per evaluation block: a Shape is evaluated over fixed-size blocks, never
#: point by point, so that temporaries stay small (2**16 points ~ 1.5 MiB per array).
BLOCK_POINTS = 1 << 16

#: ``lower(shape) -> Program``: set by :mod:`volcsg.shapes.program` when it is
#: imported (with the package), so that this module needs no import of it.
LOWER = None

#: The operators' nodes, ``{"union", "intersection", "difference", "complement", "offset"}``
#: -> function: set by :mod:`volcsg.shapes.csg` when it is imported (``volcsg.shapes``
#: imports it), so that this module needs no import of the nodes that are Shapes themselves.
OPERATORS = {}


def _operator(name):
    return OPERATORS[name]

#: ``{"png": item -> bytes or None, "save": (shape, path, voxel_size, units) -> written}``:
#: set by :mod:`volcsg.show` when the package is imported (pictures and files need the
#: sampler and the mesher, which sit above this module).
SHOW = None

#: Interval values are clipped to this magnitude before R-function arithmetic, so that
#: infinite bounds (a half-space, a complement) never produce ``inf - inf``.
BIG = 1e100


def as_points(points, name="points"):
    """Return ``points`` as a C-contiguous ``(N, 3) float64`` array, or raise.

    A single point of shape ``(3,)`` becomes ``(1, 3)``.

    Parameters
    ----------
    points : (N, 3) or (3,) array_like of float
        Points in world units.
    name : str
        Name of the argument, used in the error message.

    Returns
    -------
    (N, 3) ndarray of float64
        C-contiguous; a copy unless ``points`` already was such an array.

    Raises
    ------
    ParameterError
        If ``points`` does not have shape ``(N, 3)`` or ``(3,)``.
    ValueError or TypeError
        If ``points`` cannot be converted to float64 at all (not converted to
        ParameterError).
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim == 1 and p.shape[0] == 3:
        p = p[None, :]
    if p.ndim != 2 or p.shape[1] != 3:
        raise ParameterError(f"{name} must have shape (N, 3), got {p.shape}")
    return np.ascontiguousarray(p)


def vec3(value, name):
    """A finite 3-vector from ``value``, or a ParameterError naming ``name``.

    Parameters
    ----------
    value : array_like of float
        Anything that reshapes to exactly three numbers (``(3,)``, ``(1, 3)``, ...).
    name : str
        Name of the argument, used in the error message.

    Returns
    -------
    (3,) ndarray of float64

    Raises
    ------
    ParameterError
        If ``value`` is not numeric, does not hold exactly three numbers, or holds a NaN
        or an infinity.
    """
    try:
        v = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be three numbers, got {value!r}") from None
    if v.shape != (3,):
        raise ParameterError(f"{name} must be three numbers, got {value!r}")
    if not np.all(np.isfinite(v)):
        raise ParameterError(f"{name} must be finite, got {value!r}")
    return v


def positive(value, name, allow_zero=False):
    """A finite positive float from ``value``, or a ParameterError naming ``name``.

    Parameters
    ----------
    value : int or float
        A Python or NumPy scalar number; ``bool`` is refused.
    name : str
        Name of the argument, used in the error message.
    allow_zero : bool
        Accept ``0`` as well (then the check is "non-negative").

    Returns
    -------
    float

    Raises
    ------
    ParameterError
        If ``value`` is not a number (strings, arrays and bools are refused), is not
        finite, is negative, or is zero while ``allow_zero`` is False.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ParameterError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not np.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        req = "non-negative" if allow_zero else "positive"
        raise ParameterError(f"{name} must be {req}, got {value!r}")
    return v


def number(value, name):
    """A finite float from ``value``, or a ParameterError naming ``name``.

    Parameters
    ----------
    value : int or float
        A Python or NumPy scalar number; ``bool`` is refused.
    name : str
        Name of the argument, used in the error message.

    Returns
    -------
    float

    Raises
    ------
    ParameterError
        If ``value`` is not a scalar number or is NaN or infinite.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ParameterError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not np.isfinite(v):
        raise ParameterError(f"{name} must be finite, got {value!r}")
    return v


def unit(value, name):
    """A unit 3-vector from ``value``; a zero vector is an error.

    Parameters
    ----------
    value : (3,) array_like of float
        A direction, of any non-zero length.
    name : str
        Name of the argument, used in the error message.

    Returns
    -------
    (3,) ndarray of float64
        ``value / |value|``.

    Raises
    ------
    ParameterError
        If ``value`` is not three finite numbers (see :func:`vec3`) or is the zero vector.
    """
    v = vec3(value, name)
    n = np.linalg.norm(v)
    if n == 0:
        raise ParameterError(f"{name} must be a non-zero vector, got {value!r}")
    return v / n


def _central_differences(f, p, bounds, eps=None):
    """``(f(p + eps e_k) - f(p - eps e_k)) / (2 eps)``; ``eps`` by default 1e-6 of the
    largest finite extent of ``bounds`` (1e-6 where none is finite)."""
    if eps is None:
        ext = bounds[1] - bounds[0]
        ext = ext[np.isfinite(ext)]
        eps = 1e-6 * (float(ext.max()) if ext.size and ext.max() > 0 else 1.0)
    g = np.empty_like(p)
    for k in range(3):
        d = np.zeros(3)
        d[k] = eps
        g[:, k] = (f(p + d) - f(p - d)) / (2 * eps)
    return g


def inside_box(p, lo, hi):
    """A box field: positive inside the box ``[lo, hi]``, negative outside.

    The value is ``min_k min(p_k - lo_k, hi_k - p_k)``: inside, the distance to the
    nearest face; outside, minus the largest amount by which a coordinate leaves its
    range (the L-infinity distance to the box).  It is 1-Lipschitz.

    Parameters
    ----------
    p : (N, 3) ndarray of float
        Points in world units.
    lo, hi : (3,) ndarray of float
        Corners of the box, world units.

    Returns
    -------
    (N,) ndarray of float64
    """
    return np.min(np.minimum(p - lo, hi - p), axis=1)


def box_corners(lo, hi):
    """The 8 corners of each of ``B`` boxes.

    Parameters
    ----------
    lo, hi : (B, 3) ndarray of float
        Lower and upper corners of the boxes.

    Returns
    -------
    (B, 8, 3) ndarray of float64
        Corner ``i`` takes ``hi`` on axis ``k`` where bit ``k`` of ``i`` is set and
        ``lo`` elsewhere (corner 0 is ``lo``, corner 7 is ``hi``).
    """
    sel = np.array([[(i >> k) & 1 for k in range(3)] for i in range(8)], dtype=bool)
    return np.where(sel[None, :, :], hi[:, None, :], lo[:, None, :])


def _is_called(prog, node):
    """Whether ``prog`` calls ``node`` itself (an ``extern`` row: the node has no
    arithmetic form, so its own numpy ``_eval`` is its definition)."""
    return any(n is node for n, _ in prog.tape.externs)


class Shape:
    """Base class of every F-rep object.

    A Shape maps points ``(N, 3)`` (world units) to values ``(N,)`` with ``f > 0``
    inside, ``f = 0`` on the surface and ``f < 0`` outside.  Users build Shapes with
    the constructors of :mod:`volcsg.shapes.primitives` and :mod:`volcsg.shapes.csg`
    (or the operators ``|``, ``&``, ``-``, ``~``) rather than with this class.

    A built-in node's field is written once, as its lowering to opcodes
    (:mod:`volcsg.shapes.lowering`); :meth:`program` compiles the tree and ``__call__``,
    :meth:`interval` and :meth:`gradient` run it.  A subclass either registers a lowering
    (:func:`volcsg.shapes.program.register`) or implements ``_eval(p)`` on one block of
    points (an ``extern`` of the programs it is part of) and then declares
    ``lipschitz`` (a proven bound on ``|grad f|``) or overrides ``_interval``; it sets
    ``_bounds`` either way.  ``distance_outside`` is True where ``f(p) <= -dist(p, solid)``
    outside the solid (exact signed distance fields and their max-unions), which lets
    ``offset`` grow the bounds by the offset distance.

    Parameters
    ----------
    bounds : pair of (3,) array_like of float
        ``(lo, hi)``, a conservative axis-aligned box outside which ``f <= 0``; entries
        may be infinite.

    Attributes
    ----------
    lipschitz : float or None
        Proven bound on ``|grad f|``, or None when the class bounds ``f`` otherwise
        (or not at all).
    distance_outside : bool
        Whether ``f(p) <= -dist(p, solid)`` holds outside the solid.
    children : tuple of Shape
        The operands of a CSG or transform node; empty for a primitive.
    """

    lipschitz: float | None = None
    distance_outside: bool = False
    children: tuple = ()

    def __init__(self, bounds):
        lo, hi = (np.asarray(b, dtype=np.float64).reshape(3) for b in bounds)
        self._bounds = (lo, hi)

    # -- evaluation -------------------------------------------------------------------
    def __call__(self, points):
        """Evaluate ``f`` at ``points``.

        The points are evaluated in blocks of :data:`BLOCK_POINTS` so that temporaries
        stay small.

        Parameters
        ----------
        points : (N, 3) or (3,) array_like of float
            Points in world units.

        Returns
        -------
        (N,) ndarray of float64
            Field values: ``> 0`` inside, ``0`` on the surface, ``< 0`` outside.

        Raises
        ------
        ParameterError
            If ``points`` does not have shape ``(N, 3)`` or ``(3,)``.
        """
        return self.program()._eval(as_points(points))     # the field program, chunked in its kernel

    def _eval_numpy(self, p):
        """This node's own numpy ``_eval`` at ``p (N, 3)``, in blocks of
        :data:`BLOCK_POINTS` (what a field program's ``extern`` row calls)."""
        out = np.empty(len(p), dtype=np.float64)
        for s in range(0, len(p), BLOCK_POINTS):
            out[s:s + BLOCK_POINTS] = self._eval(p[s:s + BLOCK_POINTS])
        return out

    def _gradient_numpy(self, p, eps=None):
        """This node's gradient at ``p (N, 3)`` by central differences of its own
        ``_eval`` (what a field program's ``extern`` row calls); ``eps`` as in
        :meth:`gradient`."""
        return _central_differences(self._eval_numpy, p, self._bounds, eps)

    def _value_gradient_numpy(self, p):
        """This node's values and gradients at ``p (N, 3)`` as a field program's
        ``extern`` row takes them: :meth:`_eval_numpy` and central differences of it (a
        node whose gradient has a better form overrides this)."""
        return self._eval_numpy(p), self._gradient_numpy(p)

    def _eval(self, p):
        """``f`` at one block of points: a node with an arithmetic form (a lowering, see
        :mod:`volcsg.shapes.lowering`) has no numpy twin and is evaluated by its own field
        program; a node without one (a data field, a user's subclass) overrides this."""
        prog = self.program()
        if _is_called(prog, self):
            raise NotImplementedError(f"{type(self).__name__} has neither a lowering nor an _eval")
        return prog._eval(p)

    def program(self) -> Program:
        """This shape's field program: the tree lowered to one
        :class:`~volcsg.shapes.program.Program` (once, then cached), its nodes with no
        arithmetic form (see :mod:`volcsg.shapes.lowering`) as external calls to their
        own numpy ``_eval``/``_interval``.

        ``__call__``, :meth:`interval` and :meth:`gradient` go through it.
        """
        prog = self.__dict__.get("_program", False)
        if prog is False:
            prog = self.__dict__["_program"] = LOWER(self)
        return prog

    def interval(self, lo: ArrayLike, hi: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Proven bounds ``(fmin, fmax)`` of ``f`` over each of ``B`` boxes ``[lo, hi]``.

        A bound may be infinite where nothing can be proven; it is never tighter than the
        truth.  The sparse sampler skips a block only where ``fmin > 0`` or ``fmax < 0``.

        Parameters
        ----------
        lo, hi : (B, 3) or (3,) array_like of float
            Lower and upper corners of the boxes, world units.

        Returns
        -------
        fmin, fmax : (B,) ndarray of float64
            ``fmin <= f(p) <= fmax`` for every ``p`` in the box.

        Notes
        -----
        A shape with a field program (:meth:`program`) is bounded by interval
        arithmetic on it, node by node.  Otherwise, with a Lipschitz constant ``L``
        (and no specialised bound) the interval is ``f(c) -+ L r`` with ``c`` the box
        centre and ``r`` half its diagonal; without either, ``(-inf, inf)``.
        """
        lo = np.atleast_2d(np.asarray(lo, dtype=np.float64))
        hi = np.atleast_2d(np.asarray(hi, dtype=np.float64))
        return self.program()._interval(lo, hi)

    def _interval(self, lo, hi):
        prog = self.program()
        if not _is_called(prog, self):                          # a lowered node: its program's
            return prog._interval(lo, hi)
        if self.lipschitz is None:
            n = len(lo)
            return np.full(n, -np.inf), np.full(n, np.inf)
        c = 0.5 * (lo + hi)
        # the half extents from the rounded centre, so that the ball covers [lo, hi]
        # (far from the origin 0.5 (hi - lo) around a rounded centre does not)
        r = np.linalg.norm(np.maximum(hi - c, c - lo), axis=1)
        v = self._eval(c)
        return v - self.lipschitz * r, v + self.lipschitz * r

    def gradient(self, points: ArrayLike, eps: float | None = None) -> np.ndarray:
        """Gradient of ``f`` at ``points``: exact (forward mode on the field program,
        ``eps`` unused) where the shape has one (:meth:`program`), else central
        differences.

        Parameters
        ----------
        points : (N, 3) or (3,) array_like of float
            Points in world units.
        eps : float, optional
            Step in world units; defaults to ``1e-6`` times the largest finite extent of
            the bounds (``1e-6`` for a shape with no finite extent).

        Returns
        -------
        (N, 3) ndarray of float64
            ``(f(p + eps e_k) - f(p - eps e_k)) / (2 eps)`` for ``k = x, y, z``.  It points
            into the solid (``f`` grows inwards).

        Raises
        ------
        ParameterError
            If ``points`` does not have shape ``(N, 3)`` or ``(3,)``.
        """
        p = as_points(points)
        prog = self.program()
        if prog is not self and prog.arithmetic:
            return prog.gradient(p)
        return _central_differences(self, p, self._bounds, eps)

    # -- bounds -----------------------------------------------------------------------
    @property
    def bounds(self):
        """Conservative box ``(lo, hi)`` outside which ``f <= 0``.

        Returns copies, ``(3,)`` float64 each; entries may be infinite (a half-space, a
        complement).
        """
        return self._bounds[0].copy(), self._bounds[1].copy()

    @property
    def bounded(self):
        """True when every entry of ``bounds`` is finite."""
        return bool(np.all(np.isfinite(self._bounds[0])) and np.all(np.isfinite(self._bounds[1])))

    # -- operators --------------------------------------------------------------------
    def __or__(self, other):
        return _operator("union")(self, other)

    def __and__(self, other):
        return _operator("intersection")(self, other)

    def __sub__(self, other):
        return _operator("difference")(self, other)

    def __invert__(self):
        return _operator("complement")(self)

    def __bool__(self):
        raise TypeError("a Shape has no truth value; evaluate it at points instead")

    def _repr_png_(self):
        """A notebook's picture: the shape meshed at its largest extent over 96 voxels and
        shaded (:func:`volcsg.render`); None (the text repr) where it is unbounded or empty."""
        return SHOW["png"](self) if SHOW else None

    def save(self, path: str | os.PathLike, voxel_size: float | None = None, units: str = "mm") -> Any:
        """Write the shape by the extension of ``path``: a mesh (``.ply``, ``.stl``,
        ``.obj``, ``.off``, ``.3mf``, ``.glb``) sampled and meshed at ``voxel_size`` (by
        default its largest extent over 128), a ``.vdb`` grid, or a ``.png`` picture
        (:func:`volcsg.render`).  Returns the Mesh, Grid or path written.

        Raises
        ------
        ParameterError
            For another extension (before sampling).
        BoundsError
            For an unbounded shape.
        """
        return SHOW["save"](self, path, voxel_size, units)

    def __repr__(self):
        lo, hi = self._bounds
        box = (f"bounds {np.round(lo, 6).tolist()}..{np.round(hi, 6).tolist()}" if self.bounded
               else "unbounded")
        parts = [type(self).__name__]
        if self.children:
            parts.append(f"of {len(self.children)} operand{'s' if len(self.children) != 1 else ''}")
        return f"<{' '.join(parts)}, {box}>"

    def mapped(self, spacemap: Any, bounds: ArrayLike) -> Shape:     # a fields.spacemap.SpaceMap
        """This shape warped by a space map: ``f'(x) = f(x + U(x))``.

        Parameters
        ----------
        spacemap : volcsg.fields.spacemap.SpaceMap
            A 3-D space map.
        bounds : pair of (3,) array_like of float
            World box of the warped solid (required; see :meth:`SpaceMap.warp
            <volcsg.fields.spacemap.SpaceMap.warp>`).

        Returns
        -------
        Shape
            A :class:`volcsg.fields.spacemap.Mapped` node.

        Raises
        ------
        ParameterError
            If the map is not 3-D or ``bounds`` is not finite with ``lo < hi``.
        BoundsError
            If ``bounds`` is None.
        """
        return spacemap.warp(self, bounds)

    def offset(self, distance: float) -> Shape:
        """The solid grown (``distance > 0``) or shrunk (``< 0``) by adding to ``f``.

        Same as ``offset(self, distance)`` (:func:`volcsg.shapes.csg.offset`), without
        explicit bounds.

        Parameters
        ----------
        distance : float
            Added to ``f``, world units.

        Returns
        -------
        Shape

        Raises
        ------
        ParameterError
            If ``distance`` is not a finite number.
        BoundsError
            If ``distance > 0`` and the field is not a distance outside the solid
            (``distance_outside`` False): the grown extent cannot be proven.
        """
        return _operator("offset")(self, distance)

    # -- transforms -------------------------------------------------------------------
    def transform(self, matrix: ArrayLike) -> Shape:
        """Apply a 4x4 affine ``matrix`` (world = matrix @ local); see :class:`Transformed`.

        Parameters
        ----------
        matrix : (4, 4) array_like of float
            Homogeneous affine matrix; its last row must be ``0 0 0 1``.

        Returns
        -------
        Transformed

        Raises
        ------
        ParameterError
            If ``matrix`` is not a finite 4x4 array, its last row is not ``0 0 0 1``
            (within ``np.allclose``), or its linear part has ``|det| < 1e-12``.
        """
        m = np.asarray(matrix, dtype=np.float64)
        if m.shape != (4, 4) or not np.all(np.isfinite(m)):
            raise ParameterError(f"transform matrix must be a finite 4x4 array, got shape {m.shape}")
        if not np.allclose(m[3], [0, 0, 0, 1]):
            raise ParameterError("transform matrix must be affine (last row 0 0 0 1)")
        a = m[:3, :3]
        if abs(np.linalg.det(a)) < 1e-12:
            raise ParameterError("transform matrix is singular")
        return Transformed(self, a, m[:3, 3])

    def translate(self, offset: ArrayLike) -> Shape:
        """Move by ``offset``.

        Parameters
        ----------
        offset : (3,) array_like of float
            Translation, world units.

        Returns
        -------
        Transformed

        Raises
        ------
        ParameterError
            If ``offset`` is not three finite numbers.
        """
        return Transformed(self, np.eye(3), vec3(offset, "offset"))

    def rotate(self, axis: ArrayLike, degrees: float, about: ArrayLike = (0.0, 0.0, 0.0)) -> Shape:
        """Rotate by ``degrees`` (right-handed) about ``axis`` through point ``about``.

        Parameters
        ----------
        axis : (3,) array_like of float
            Rotation axis (any non-zero length).
        degrees : float
            Angle in degrees, counter-clockwise when seen from the tip of ``axis``
            (the axis pointing at the viewer).
        about : (3,) array_like of float
            A point on the axis, world units.

        Returns
        -------
        Transformed

        Raises
        ------
        ParameterError
            If ``axis`` is zero or not three finite numbers, ``degrees`` is not a finite
            number, or ``about`` is not three finite numbers.

        Notes
        -----
        The matrix is Rodrigues' ``R = I + sin(t) K + (1 - cos(t)) K^2`` with ``K`` the
        cross-product matrix of the unit axis; the field stays a distance.
        """
        u = unit(axis, "axis")
        t = np.radians(number(degrees, "degrees"))
        k = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
        r = np.eye(3) + np.sin(t) * k + (1 - np.cos(t)) * (k @ k)
        c = vec3(about, "about")
        return Transformed(self, r, c - r @ c)

    def scale(self, factor: float | ArrayLike, about: ArrayLike = (0.0, 0.0, 0.0)) -> Shape:
        """Scale uniformly (a number) or per axis (three numbers) about ``about``.

        Parameters
        ----------
        factor : float or (3,) array_like of float
            Positive scale factor(s).
        about : (3,) array_like of float
            The fixed point, world units.

        Returns
        -------
        Transformed

        Raises
        ------
        ParameterError
            If a factor is not positive and finite, or ``about`` is not three finite
            numbers.

        Notes
        -----
        A non-uniform scale multiplies ``f`` by the smallest factor (see
        :class:`Transformed`), so the field stays 1-Lipschitz but is no longer a distance.
        """
        if np.ndim(factor) == 0:
            s = np.full(3, positive(factor, "scale factor"))
        else:
            s = vec3(factor, "scale factor")
            if np.any(s <= 0):
                raise ParameterError(f"scale factors must be positive, got {factor!r}")
        c = vec3(about, "about")
        return Transformed(self, np.diag(s), c - s * c)


class Transformed(Shape):
    """A shape under an affine map ``world = A @ local + t``.

    ``f(p) = s * child(A^-1 (p - t))`` with ``s`` the smallest singular value of ``A``,
    so the Lipschitz constant is preserved and, for a similarity, so is the distance.
    Nested transforms are folded into one.  Built by :meth:`Shape.transform`,
    :meth:`Shape.translate`, :meth:`Shape.rotate` and :meth:`Shape.scale`.

    Parameters
    ----------
    child : Shape
        The shape in local coordinates.
    a : (3, 3) array_like of float
        Linear part ``A`` (non-singular; not checked here).
    t : (3,) array_like of float
        Translation ``t``, world units.

    Notes
    -----
    Bounds: a diagonal ``A`` maps the child's box exactly (infinite entries stay
    infinite); otherwise a bounded child's 8 corners are mapped and boxed, and an
    unbounded child gives an unbounded result.  Intervals (of the lowering's opcodes)
    bound the child over the box of each mapped query box: each local coordinate is a
    sum of one term per world coordinate, so its interval is exact.
    """

    def __init__(self, child, a, t):
        if isinstance(child, Transformed):
            a, t = a @ child.a, a @ child.t + t
            child = child.child
        self.child = child
        self.children = (child,)
        self.a = np.asarray(a, dtype=np.float64)
        self.t = np.asarray(t, dtype=np.float64)
        self.a_inv = np.linalg.inv(self.a)
        sv = np.linalg.svd(self.a, compute_uv=False)
        self.s = float(sv.min())
        self.similarity = bool(np.isclose(sv.max(), sv.min(), rtol=1e-9))
        self.lipschitz = child.lipschitz
        self.distance_outside = child.distance_outside and self.similarity
        clo, chi = child._bounds
        diagonal = not np.any(self.a - np.diag(np.diag(self.a)))
        if diagonal:
            d = np.diag(self.a)
            with np.errstate(invalid="ignore"):
                e1, e2 = d * clo + self.t, d * chi + self.t
            lo, hi = np.minimum(e1, e2), np.maximum(e1, e2)
        elif child.bounded:
            c = box_corners(clo[None], chi[None])[0] @ self.a.T + self.t
            lo, hi = c.min(axis=0), c.max(axis=0)
        else:
            lo, hi = np.full(3, -np.inf), np.full(3, np.inf)
        super().__init__((lo, hi))

    def _local(self, p):
        return (p - self.t) @ self.a_inv.T

