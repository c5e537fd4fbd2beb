"""The round and chamfer joins of :class:`~volcsg.shapes.csg.Join`: a rolling-ball
fillet found from the operands' values and gradients.

A round union of radius ``r`` is the morphological closing of the union: at ``p``,
``r - |p - x|`` with ``x`` the nearest point of the set of ball centres, the points at
least ``r`` outside both operands (:func:`close_pair`).  ``x`` comes from projecting
onto that set with both operands linearised, first at ``p``, then at the last
projection (:func:`ball_centre`; a few projections: exact at once for planes meeting
at any angle, and converging to the ball touching both for curved faces).  Faces the
operands share stay flat (the ball rolls on them), which ``hg_sdf``'s operators, which
take every crease as a right angle, do not keep (they grow such a face by ``0.29 r``).
An intersection is the complement of the union of the complements; a fold of several
operands joins them from the left.  The operands are evaluated with their own
compiled fields (:func:`value_gradient`); the engines treat the join itself as an
external node.  Importing this module (the package does) lends
:mod:`volcsg.shapes.csg` its :func:`close`.
"""
from __future__ import annotations

import numpy as np

from . import csg as _csg
from .csg import chamfer_min, round_min

#: Projection steps of a round or chamfer join, at most (see :func:`close_pair`): each
#: evaluates both operands' values and gradients at the points still moving.
CLOSE_STEPS = 8
#: A point's projection stops once its ball centre moves less than this many radii.
CLOSE_TOL = 1e-6


def _unit(g):
    n = np.sqrt(np.einsum("ij,ij->i", g, g))
    return g / np.where(n > 0.0, n, 1.0)[:, None]


def ball_centre(p, q, u, gu, v, gv, r):
    """Nearest point to ``p`` of the set of ball centres of two faces linearised at ``q``.

    With the operands' distances outside ``u``, ``v`` and their gradients ``gu``,
    ``gv`` at ``q`` (outward, normalised here), the set is ``{x : u + nu . (x - q) >=
    r, v + nv . (x - q) >= r}``: the points at least ``r`` outside both faces, a wedge
    whose nearest point is ``p`` itself, a projection onto one face or the crease.  A
    crease sharper than a right angle (``nu . nv < 0``) is taken as a right angle, so
    that the fillet there is ``hg_sdf``'s.

    Parameters
    ----------
    p, q : (N, 3) ndarray of float64
        The points, and where the faces are linearised.
    u, v : (N,) ndarray of float64
        Distances outside each operand at ``q``.
    gu, gv : (N, 3) ndarray of float64
        Their gradients at ``q`` (outward).
    r : float
        Ball radius (> 0).

    Returns
    -------
    x : (N, 3) ndarray of float64
        The nearest centres.
    dist : (N,) ndarray of float64
        ``|x - p|`` in the wedge's metric (the crease's cosine clipped to ``[0, 1]``).
    """
    from .join_kernel import ball_centres      # numba: loaded on first use
    x, dist = np.empty_like(p), np.empty(len(p))
    if len(p):
        ball_centres(*(np.ascontiguousarray(t, dtype=np.float64) for t in (p, q, u, gu, v, gv)), float(r), x, dist)
    return x, dist


def close_pair(p, ua, ub, at_a, at_b, r, chamfer, ga=None, gb=None):
    """A rounded (or chamfered) union of two operands, in distances outside.

    The rolling-ball fillet of radius ``r``: ``r - |p - x|`` with ``x`` the nearest
    point to ``p`` of the set of points at least ``r`` outside both operands (the
    morphological closing of the union).  ``x`` is found by projecting onto that set
    with both operands linearised, first at ``p``, then at the last projection
    (:func:`ball_centre`), until it moves less than :data:`CLOSE_TOL` ``r`` or
    :data:`CLOSE_STEPS` projections.  A chamfer is the chord of that fillet: the plane
    through the feet of the last centre on both (linearised) faces, so legs of ``r``
    along faces at right angles, and no cut where the faces share a plane.  Only the
    points where ``hg_sdf``'s join differs from the plain one are projected (the
    operands' gradients are asked for there only), and the value is kept between the
    two.

    Parameters
    ----------
    p : (N, 3) ndarray of float64
    ua, ub : (N,) ndarray of float64
        Distances outside each operand at ``p``.
    at_a, at_b : callable
        ``at_a(q) -> (u, g)``: each operand's distance outside and its gradient
        (outward) at points ``q``.
    r : float
        Fillet radius or chamfer size (> 0).
    chamfer : bool
    ga, gb : (N, 3) ndarray of float64, optional
        The operands' gradients at ``p``, where the caller has them: then the join's
        gradient is returned too.

    Returns
    -------
    value : (N,) ndarray of float64
        Distance outside the joined solid (approximate away from the surface).
    grad : (N, 3) ndarray of float64, only with ``ga`` and ``gb``
        Its gradient (outward; where the join is active, the ball's direction).
    """
    plain = np.minimum(ua, ub)
    hg = chamfer_min(ua, ub, r) if chamfer else round_min(ua, ub, r)
    val = plain.copy()
    zone = np.flatnonzero(hg < plain)
    grad = ga is not None
    if grad:
        g = np.where((ua <= ub)[:, None], ga, gb)
    if not zone.size:
        return (val, g) if grad else val
    pz = p[zone]
    if grad:
        u, gu, v, gv = ua[zone], ga[zone], ub[zone], gb[zone]
    else:
        (u, gu), (v, gv) = at_a(pz), at_b(pz)
    last = [pz.copy(), u, gu, v, gv]        # where the faces were last linearised
    x, dist = ball_centre(pz, *last, r)
    live = np.arange(len(zone))
    for _ in range(CLOSE_STEPS - 1):
        if not live.size:
            break
        q = x[live]
        (u, gu), (v, gv) = at_a(q), at_b(q)
        xn, dn = ball_centre(pz[live], q, u, gu, v, gv, r)
        moved = np.abs(xn - q).max(axis=1) > CLOSE_TOL * r
        x[live], dist[live] = xn, dn
        for arr, new in zip(last, (q, u, gu, v, gv)):
            arr[live] = new
        live = live[moved]
    if chamfer:         # the chord through the feet of the last centre on both faces
        q, u, gu, v, gv = last
        nu, nv = _unit(gu), _unit(gv)
        ta = x - (u + np.einsum("ij,ij->i", nu, x - q))[:, None] * nu
        tb = x - (v + np.einsum("ij,ij->i", nv, x - q))[:, None] * nv
        w, m = tb - ta, nu + nv
        ww = np.einsum("ij,ij->i", w, w)
        far = ww > (1e-12 * r) ** 2
        m = m - np.where(far, np.einsum("ij,ij->i", m, w) / np.where(far, ww, 1.0), 0.0)[:, None] * w
        m = _unit(m) * np.sign(np.einsum("ij,ij->i", m, x - ta) + 1e-300)[:, None]
        fill = np.einsum("ij,ij->i", m, pz - ta)
        fill = np.where(np.einsum("ij,ij->i", m, m) > 0.5, fill, plain[zone])   # parallel faces
        gfill = m
    else:
        fill = r - dist
        gfill = _unit(x - pz)
    val[zone] = np.clip(fill, hg[zone], plain[zone])
    if not grad:
        return val
    g[zone] = np.where((fill < plain[zone])[:, None], gfill, g[zone])
    return val, g


def value_gradient(shape, q):
    """``shape``'s values and gradients at ``q``: one forward-mode pass of its field
    program, exact through every opcode; an ``extern`` node's own value and gradient
    enter it through the Jacobian of its coordinates (a round or chamfer join's from
    its operands, :meth:`~volcsg.shapes.csg.Join._value_gradient_numpy`; any other's by
    central differences of its numpy field).

    Parameters
    ----------
    shape : Shape
    q : (N, 3) ndarray of float64

    Returns
    -------
    values : (N,) ndarray of float64
    grad : (N, 3) ndarray of float64
    """
    return shape.program().value_gradient(np.ascontiguousarray(q, dtype=np.float64))


def close(join, p, grad=False):
    """A round or chamfer ``join``'s distance outside at ``p`` (and its gradient, with
    ``grad``): of the union for a union, of the union of the complements for an
    intersection (whose field is this distance)."""
    return _close(join, len(join.children), p, grad)


def _close(join, n, p, grad=False):
    s = -1.0 if join.union else 1.0
    last = join.children[n - 1]

    def at_last(q):
        v, g = value_gradient(last, q)
        return s * v, s * g
    if n == 1:
        return at_last(p) if grad else s * last.program()._eval(p)

    def at_first(q):
        return _close(join, n - 1, q, grad=True)
    if grad:
        (ua, ga), (ub, gb) = at_first(p), at_last(p)
        return close_pair(p, ua, ub, at_first, at_last, join.radius, join.join == "chamfer", ga, gb)
    ua, ub = _close(join, n - 1, p), s * last.program()._eval(p)
    return close_pair(p, ua, ub, at_first, at_last, join.radius, join.join == "chamfer")


_csg.CLOSE = close
