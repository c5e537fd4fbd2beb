"""An independent numpy evaluator of Shape trees: the tests' oracle for the field programs.

The package writes each built-in node's field once, as its lowering to opcodes
(volcsg/shapes/lowering.py); this module writes the same mathematics again, node by node
in plain numpy, from the formulas of the nodes' docstrings, so that a lowering that drifts
from its geometry fails a test.  A node the package evaluates with numpy itself (an
``extern``: data and RBF fields, elevations, Volumes, grafts, round and chamfer joins, a
user's subclass) is its own reference; a formula's program is read by the opcode
interpreter ``reference_values`` (each opcode's own numpy rule).
"""
import numpy as np

from volcsg.fields.spacemap import Mapped
from volcsg.shapes.base import Transformed, inside_box
from volcsg.shapes.csg import Blend, Complement, Intersection, Join, Offset, Union, smooth_max, smooth_min
from volcsg.shapes.modelling import Extrude, Repeat, Revolve, Shell
from volcsg.shapes.primitives import (Box, Cone, Cylinder, Drill, Ellipsoid, HalfSpace, Sphere, Torus)
from volcsg.shapes.profiles import Circle, Polygon, Rectangle
from volcsg.shapes.program import Program, reference_values
from volcsg.shapes.warps import Rotational, Taper


def _rz(s, p):
    d = p - s.center
    z = d @ s.axis
    return np.linalg.norm(d - z[:, None] * s.axis, axis=1), z


def _capped(rho, z, radius, h2):
    d = np.stack([rho - radius, np.abs(z) - h2], axis=1)
    return -(np.minimum(d.max(axis=1), 0.0) + np.linalg.norm(np.maximum(d, 0.0), axis=1))


def _segment(rho, z, r0, z0, r1, z1):
    er, ez = r1 - r0, z1 - z0
    t = np.clip(((rho - r0) * er + (z - z0) * ez) / (er * er + ez * ez), 0.0, 1.0)
    return np.hypot(rho - (r0 + t * er), z - (z0 + t * ez))


def _frustum(rho, z, z0, a, z1, b):
    """The frustum from radius ``a`` at ``z0`` to ``b`` at ``z1``: inside, the nearest of
    the side and the caps; outside, minus the distance to the boundary segments."""
    hz, dr = z1 - z0, b - a
    side = (hz * (a - rho) + dr * (z - z0)) / np.hypot(hz, dr)
    inside = np.minimum(np.minimum(side, z - z0), z1 - z)
    out = np.minimum(_segment(rho, z, 0.0, z0, a, z0), _segment(rho, z, a, z0, b, z1))
    if b > 0:
        out = np.minimum(out, _segment(rho, z, 0.0, z1, b, z1))
    return np.where(inside >= 0, inside, -out)


def _polygon(v, x, y):
    """Quilez's ``sdPolygon``: the distance to the nearest edge, its sign flipped per
    crossing of a ray along +x."""
    d2, sign = np.full(len(x), np.inf), np.ones(len(x))
    for i in range(len(v)):
        vi, vj = v[i], v[i - 1]
        ex, ey = vj - vi
        wx, wy = x - vi[0], y - vi[1]
        t = np.clip((wx * ex + wy * ey) / (ex * ex + ey * ey), 0.0, 1.0)
        d2 = np.minimum(d2, (wx - ex * t) ** 2 + (wy - ey * t) ** 2)
        c1, c2, c3 = y >= vi[1], y < vj[1], ex * wy > ey * wx
        sign = np.where((c1 & c2 & c3) | (~c1 & ~c2 & ~c3), -sign, sign)
    return -sign * np.sqrt(d2)


def extrude_join(a, b):
    """A prism's exact distance from its section's ``a`` and its slab's ``b``."""
    return np.maximum(np.minimum(a, b), 0.0) - np.hypot(np.maximum(-a, 0.0), np.maximum(-b, 0.0))


def _r(a, b, union):
    return a + b + np.hypot(a, b) if union else a + b - np.hypot(a, b)


def _primitive(s, p):
    t = type(s)
    if t is Sphere:
        return s.radius - np.linalg.norm(p - s.center, axis=1)
    if t is Box:
        q = np.abs(p - s.center) - (s.half - s.rounding)
        return s.rounding - np.linalg.norm(np.maximum(q, 0.0), axis=1) - np.minimum(q.max(axis=1), 0.0)
    if t is Ellipsoid:
        return s.radii.min() * (1.0 - np.linalg.norm((p - s.center) / s.radii, axis=1))
    if t is HalfSpace:
        return (s.point - p) @ s.normal
    if t not in (Cylinder, Cone, Torus, Drill):
        return None
    rho, z = _rz(s, p)
    if t is Cylinder:
        return _capped(rho, z, s.radius, s.h2)
    if t is Cone:
        return _frustum(rho, z, 0.0, s.r0, s.height, s.r1)
    if t is Torus:
        return s.minor - np.hypot(rho - s.major, z)
    if t is Drill:
        f = _capped(rho, z - s.shank / 2, s.radius, s.shank / 2)
        if s.tip == "ball":
            f = np.maximum(f, s.radius - np.hypot(rho, z - s.shank))
        elif s.tip == "cone":
            f = np.maximum(f, _frustum(rho, z, s.shank, s.radius, s.depth, 0.0))
        return f


def _profile(s, x, y):
    t = type(s)
    if t is Circle:
        return s.radius - np.hypot(x - s.center[0], y - s.center[1])
    if t is Rectangle:
        qx = np.abs(x - s.center[0]) - (s.half[0] - s.rounding)
        qy = np.abs(y - s.center[1]) - (s.half[1] - s.rounding)
        return s.rounding - np.hypot(np.maximum(qx, 0.0), np.maximum(qy, 0.0)) - np.minimum(np.maximum(qx, qy), 0.0)
    return _polygon(s.vertices, x, y)


def _fold(values, op):
    acc = values[0]
    for v in values[1:]:
        acc = op(acc, v)
    return acc


def _combination(s, p):
    t = type(s)
    if t in (Union, Intersection):
        vals = [field(c, p) for c in s.children]
        if s.kind == "minmax":
            return _fold(vals, np.maximum if t is Union else np.minimum)
        return _fold(vals, lambda a, b: _r(a, b, t is Union))
    if t is Complement:
        return -field(s.child, p)
    if t is Offset:
        return field(s.child, p) + s.distance
    if t is Blend:
        f1, f2 = (field(c, p) for c in s.children)
        return _r(f1, f2, s.union) + s.a0 / (1.0 + (f1 / s.a1) ** 2 + (f2 / s.a2) ** 2)
    if t is Join and s.join == "k":
        op = smooth_max if s.union else smooth_min
        return _fold([field(c, p) for c in s.children], lambda a, b: op(a, b, s.radius))
    if t is Shell:
        g = field(s.child, p)
        return np.minimum(g - s.a, s.b - g)
    return None


def _rotated(x, y, c, n):
    return c * x - n * y, n * x + c * y


def _mapping(s, p):
    t = type(s)
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    if t is Transformed:
        return s.s * field(s.child, (p - s.t) @ s.a_inv.T)
    if t is Rotational:
        a = s.k * p[:, s.along]
        qx, qy = _rotated(x, y, np.cos(a), np.sin(a))
        return field(s.child, np.stack([qx, qy, z], axis=1))
    if t is Taper:
        k = 1.0 + (s.factor - 1.0) * np.clip((z - s.z0) / (s.z1 - s.z0), 0.0, 1.0)
        return k * field(s.child, np.stack([x / k, y / k, z], axis=1))
    if t is Revolve:
        return field(s.child, np.stack([np.hypot(x, y) - s.offset, z, np.zeros(len(p))], axis=1))
    if t is Extrude:
        u = (np.clip(z, -s.h2, s.h2) + s.h2) / s.height
        k, a = 1.0 + (s.taper - 1.0) * u, s.twist * u       # the section's scale and angle
        qx, qy = _rotated(x, y, np.cos(a), -np.sin(a))
        g = k * field(s.child, np.stack([qx / k, qy / k, np.zeros(len(p))], axis=1))
        return extrude_join(g, s.h2 - np.abs(z))
    if t is Repeat:
        safe = np.where(s.spacing > 0, s.spacing, 1.0)
        r = np.where(s.spacing > 0, np.floor(p / safe + 0.5), 0.0)
        return _fold([field(s.child, p - np.clip(r + o, -s.count, s.count) * s.spacing) for o in s.offsets],
                     np.maximum)
    if t is Mapped:
        return np.minimum(field(s.child, s.map.inverse(p)), inside_box(p, *s._bounds))
    return None


def field(shape, p):
    """``shape``'s field at ``p (N, 3)`` by plain numpy, node by node."""
    p = np.asarray(p, dtype=np.float64)
    if type(shape) is Program:
        return reference_values(shape.tape, p)
    if type(shape) in (Circle, Rectangle, Polygon):
        return _profile(shape, p[:, 0], p[:, 1])
    for part in (_primitive, _combination, _mapping):
        v = part(shape, p)
        if v is not None:
            return v
    return shape._eval_numpy(p)          # a node the package itself evaluates with numpy



def assert_intervals_hold(shape, lo, hi, rng, per_box, finite=False, label=None):
    """``shape.interval`` over each box ``[lo[k], hi[k]]`` holds :func:`field` at
    ``per_box`` random points of the box (to 1e-12), and is finite with ``finite``."""
    flo, fhi = shape.interval(lo, hi)
    if finite:
        assert np.isfinite(flo).all() and np.isfinite(fhi).all()
    for k in range(len(lo)):
        v = field(shape, lo[k] + rng.uniform(0, 1, (per_box, 3)) * (hi[k] - lo[k]))
        assert np.all(v >= flo[k] - 1e-12) and np.all(v <= fhi[k] + 1e-12), (label, k)
    return flo, fhi
