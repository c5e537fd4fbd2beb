"""The tape (volcsg.shapes.tape) is held equal to the numpy evaluators it replaces."""
import logging
import pickle

import cloudpickle
import numpy as np
import pytest

import volcsg
from volcsg.shapes import (blend_intersection, blend_union, box, complement, cone, cylinder, difference,
                           drill, ellipsoid, halfspace, intersection, offset, sphere, torus, union)
from volcsg.shapes.base import Shape
from volcsg.shapes.tape import Compiled, compile_shape

RTOL = ATOL = 1e-12


def points(n=6000, lo=-2.5, hi=2.5, seed=7):
    return np.random.default_rng(seed).uniform(lo, hi, (n, 3))


def assert_same(shape, p=None):
    c = compile_shape(shape)
    assert isinstance(c, Compiled)
    p = points() if p is None else p
    want, got = shape(p), c(p)
    assert (want > 0).any() and (want < 0).any()          # the points span inside and outside
    assert np.allclose(got, want, rtol=RTOL, atol=ATOL), np.abs(got - want).max()
    assert_same_intervals(shape, c)
    return c


def assert_same_intervals(shape, c, n=3000, seed=8):
    """The compiled intervals equal the numpy ones (where the tape has interval rules
    for every node; else they are the numpy ones) and contain the values."""
    rng = np.random.default_rng(seed)
    lo = rng.uniform(-2.5, 2.5, (n, 3))
    hi = lo + rng.uniform(0.0, 1.0, (n, 3)) ** 2
    (wlo, whi), (glo, ghi) = shape.interval(lo, hi), c.interval(lo, hi)
    for w, g in ((wlo, glo), (whi, ghi)):
        assert np.array_equal(np.isinf(w), np.isinf(g))
        fin = np.isfinite(w)
        assert np.allclose(g[fin], w[fin], rtol=RTOL, atol=ATOL), np.abs(g[fin] - w[fin]).max()
    p = lo[:200, None, :] + rng.uniform(0, 1, (200, 16, 3)) * (hi - lo)[:200, None, :]
    v = shape(p.reshape(-1, 3)).reshape(200, 16)
    assert np.all(glo[:200, None] <= v + 1e-9) and np.all(v <= ghi[:200, None] + 1e-9)


PRIMITIVES = {
    "sphere": sphere(1.2, center=(0.1, -0.2, 0.3)),
    "box": box((2.0, 1.5, 1.0), center=(0.2, 0.0, -0.1)),
    "box_rounded": box((2.0, 1.5, 1.0), center=(0.2, 0.0, -0.1), rounding=0.3),
    "cylinder": cylinder(0.6, 2.0, center=(0.1, 0.2, 0.0), axis=(1.0, 2.0, 0.5)),
    "cone": cone(1.0, 1.8, center=(0.0, 0.0, -0.9), axis=(0.3, -0.2, 1.0)),
    "cone_frustum": cone(1.0, 1.8, center=(0.0, 0.0, -0.9), top_radius=0.4),
    "cone_flared": cone(0.3, 1.5, axis=(1.0, 0.0, 0.0), top_radius=1.1),
    "torus": torus(1.2, 0.4, center=(0.0, 0.1, 0.0), axis=(0.0, 1.0, 1.0)),
    "ellipsoid": ellipsoid((1.5, 0.8, 1.1), center=(0.1, 0.0, 0.2)),
    "halfspace": halfspace((0.2, 0.1, 0.0), (1.0, -1.0, 0.5)),
    "drill_ball": drill((0.0, 0.0, 2.0), (0.1, 0.0, -1.0), 0.8, 3.0, tip="ball"),
    "drill_cone": drill((0.0, 0.0, 2.0), (0.0, 0.2, -1.0), 0.8, 3.0, tip="cone"),
    "drill_cone_60": drill((-2.0, 0.0, 0.0), (1.0, 0.0, 0.0), 1.0, 3.0, tip="cone", tip_angle=60.0),
    "drill_flat": drill((0.0, 0.0, 2.0), (0.0, 0.0, -1.0), 0.8, 3.0, tip="flat"),
}


@pytest.mark.parametrize("name", sorted(PRIMITIVES))
def test_every_primitive(name):
    assert_same(PRIMITIVES[name])


def _transformed():
    b, s = box(1.5, rounding=0.2), sphere(0.8)
    return {
        "translate": b.translate((0.3, -0.2, 0.1)),
        "rotate": b.rotate((1.0, 1.0, 0.0), 37.0, about=(0.2, 0.0, 0.0)),
        "scale": b.scale(1.7),
        "scale_axes": s.scale((1.5, 0.7, 1.2), about=(0.1, 0.1, 0.1)),
        "general": cylinder(0.4, 2.0).transform([[1.2, 0.3, 0, 0.1], [0, 0.8, 0.2, 0], [0.1, 0, 1.1, -0.2],
                                                [0, 0, 0, 1]]),
        "folded": b.rotate((0, 0, 1), 20).translate((0.5, 0, 0)).scale(0.9),
        "nested": (b.rotate((0, 1, 0), 30) | s.translate((0.5, 0.5, 0)).scale((1.2, 1.0, 0.8))).rotate(
            (1, 0, 0), 45).translate((0.0, 0.2, 0.0)),
    }


@pytest.mark.parametrize("name", sorted(_transformed()))
def test_transforms(name):
    assert_same(_transformed()[name])


OPERANDS = [box(1.8), sphere(1.2, center=(0.3, 0, 0)), cylinder(0.5, 3.0, axis=(0, 1, 0)),
            torus(1.0, 0.3)]


@pytest.mark.parametrize("kind", ["minmax", "rfunc"])
@pytest.mark.parametrize("op", [union, intersection, difference])
@pytest.mark.parametrize("n", [2, 3, 4])
def test_csg_operators_fold_like_numpy(op, kind, n):
    assert_same(op(*OPERANDS[:n], kind=kind))


@pytest.mark.parametrize("op", [blend_union, blend_intersection])
@pytest.mark.parametrize("a0", [0.5, -0.3, 0.0])
def test_blends(op, a0):
    assert_same(op(box(1.5), sphere(1.0, center=(0.6, 0, 0)), a0=a0, a1=0.7, a2=1.3))


def test_offsets_complements_and_a_deep_tree():
    classic = (box(2.0) & sphere(1.35)) - (cylinder(0.5, 3.0, axis=(1, 0, 0)) | cylinder(0.5, 3.0, axis=(0, 1, 0))
                                           | cylinder(0.5, 3.0))
    assert_same(offset(sphere(1.0), 0.2))
    assert_same(offset(box(2.0), -0.3))
    assert_same(complement(torus(1.0, 0.4)))
    assert_same(classic)
    deep = blend_union(offset(classic.rotate((1, 1, 1), 25), -0.05), ~(~sphere(0.7, center=(1, 1, 0))),
                       a0=0.2, bounds=((-3, -3, -3), (3, 3, 3)))
    deep = intersection(deep, halfspace((0, 0, 0.8), (0, 0, 1)), kind="rfunc").scale(1.1)
    c = assert_same(deep)
    assert c.depths[1] == 3                       # world, scaled, rotated coordinates
    assert c.lip is not None                      # every node of it has an interval rule


def _elevation():
    x = np.linspace(-1, 1, 41)
    X, Y = np.meshgrid(x, x)
    return volcsg.elevation(0.5 + 0.3 * np.cos(np.pi * X / 2) * np.cos(np.pi * Y / 2), x[1] - x[0],
                            origin=(-1, -1, 0), base=0.1)


class Plain(Shape):
    """A user subclass: not in the tape's table, evaluated with numpy."""
    lipschitz = float(np.sqrt(3.0))          # |grad| of the 1-norm

    def __init__(self):
        super().__init__(((-1, -1, -1), (1, 1, 1)))

    def _eval(self, p):
        return 0.9 - np.abs(p).sum(axis=1)


def test_external_leaves_are_evaluated_with_numpy_at_their_local_points(caplog):
    e = _elevation()
    tree = (e.rotate((0, 0, 1), 30).translate((0.1, 0, 0)) | sphere(0.4, center=(0, 0, 1.0))) \
        - cylinder(0.2, 3.0).scale(1.3)
    tree = union(tree.rotate((1, 0, 0), 10), Plain().scale(0.5))
    with caplog.at_level(logging.INFO, logger="volcsg"):
        c = assert_same(tree, points(lo=-1.5, hi=1.5))
    assert c.fallback == ("Elevation", "Plain")
    assert "Elevation" in caplog.text and "Plain" in caplog.text
    assert compile_shape(e) is e and compile_shape(e.scale(2.0)).__class__ is not Compiled   # nothing to compile


def test_an_rbf_field_is_an_external_leaf():
    from volcsg.fields import rbf
    rng = np.random.default_rng(0)
    v = rng.normal(size=(800, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    f = rbf.fit(v, normals=v)
    c = assert_same(f - cylinder(0.3, 3.0), points(lo=-1.3, hi=1.3))
    assert c.fallback == (type(f).__name__,)


def test_compiled_keeps_bounds_intervals_and_pickles():
    s = PRIMITIVES["drill_cone"] | box(1.0).rotate((0, 1, 0), 10)
    c = compile_shape(s)
    assert compile_shape(c) is c
    for a, b in zip(c.bounds, s.bounds):
        assert np.array_equal(a, b)
    assert c.lip is not None                      # its intervals come from the interval kernel
    assert_same_intervals(s, c)
    assert c.lipschitz == s.lipschitz and c.distance_outside == s.distance_outside
    p = points(100)
    for back in (pickle.loads(pickle.dumps(c)), cloudpickle.loads(cloudpickle.dumps(c))):
        assert np.array_equal(back(p), c(p))
    assert len(c(np.zeros((0, 3)))) == 0
    outer = compile_shape(c.translate((0.1, 0, 0)) - sphere(0.3))      # a compiled subtree is inlined
    assert not outer.externals
    assert_same(s.translate((0.1, 0, 0)) - sphere(0.3))
    assert np.array_equal(outer(p), compile_shape(s.translate((0.1, 0, 0)) - sphere(0.3))(p))


def test_the_tape_can_be_turned_off(monkeypatch):
    monkeypatch.setenv("VOLCSG_TAPE", "0")
    s = box(1.0) | sphere(0.7)
    assert compile_shape(s) is s


class Opaque(Shape):
    """Wraps a shape so that the tape cannot see into it (the numpy reference)."""

    def __init__(self, inner):
        self.inner, self.lipschitz = inner, inner.lipschitz
        super().__init__(inner._bounds)

    def _eval(self, p):
        return self.inner._eval(p)

    def _interval(self, lo, hi):
        return self.inner._interval(lo, hi)


@pytest.mark.parametrize("name", ["classic", "molar"])
def test_sample_with_and_without_the_tape(name, monkeypatch):
    monkeypatch.setenv("VOLCSG_TAPE", "tape")      # this tape, not the field program's walk
    if name == "classic":
        s = (box(2.0) & sphere(1.35)) - (cylinder(0.5, 3.0, axis=(1, 0, 0)) | cylinder(0.5, 3.0, axis=(0, 1, 0))
                                         | cylinder(0.5, 3.0))
        h = 0.04
    else:
        s = (_elevation() - drill((0.2, 0.1, 1.0), (0, 0, -1), 0.3, 0.8, tip="cone")).rotate((0, 0, 1), 15)
        h = 0.03
    g1, g2 = volcsg.sample(s, h), volcsg.sample(Opaque(s), h)
    assert g1.stats["compiled"] and not g2.stats["compiled"]
    assert g1.stats["active_blocks"] == g2.stats["active_blocks"] and g1.active_voxels == g2.active_voxels
    lo, hi = g2.index_bbox()
    assert np.array_equal(np.asarray(g1.index_bbox()), np.asarray((lo, hi)))
    a, b = g1.values(lo - 1, hi - lo + 3), g2.values(lo - 1, hi - lo + 3)
    assert np.array_equal(np.isnan(a), np.isnan(b)) and np.allclose(a, b, rtol=0, atol=1e-6)
    # the field program's walk (where the tree lowers): a tighter proof, a subset of the
    # blocks, the same values where both sampled, and the same mesh
    monkeypatch.setenv("VOLCSG_TAPE", "1")
    g3 = volcsg.sample(s, h)
    assert ("tape_lengths" in g3.stats) == (name == "classic")
    assert g3.stats["active_blocks"] <= g2.stats["active_blocks"]
    c = g3.values(lo - 1, hi - lo + 3)
    near = (np.abs(b) < 2 * h) & (np.abs(c) < 2 * h)       # inside the band: exact in both
    assert near.sum() > 1000 and np.allclose(c[near], b[near], rtol=0, atol=1e-6)
    m2, m3 = volcsg.mesh(g2), volcsg.mesh(g3)
    assert len(m2.faces) == len(m3.faces)
    assert np.allclose(np.sort(m2.vertices, axis=0), np.sort(m3.vertices, axis=0), atol=1e-9)


@pytest.mark.parametrize("offset", [1e6, 5e7])
def test_intervals_cover_small_boxes_far_from_the_origin(offset):
    """A box's centre rounds at its coordinates' scale: the Lipschitz bound around it
    must take the half extents from that centre, or a box of a few hundred ulps loses its
    corners (found by a hostile review: the global spline's kernel, the same pattern)."""
    rng = np.random.default_rng(4)
    o = (offset, offset, offset)          # primitives placed there, not translated (that
    s = volcsg.box(1.0, center=o) - volcsg.cylinder(0.3, 2.0, center=o) | volcsg.torus(0.5, 0.1, center=o)
    c = offset + rng.uniform(-0.7, 0.7, (3000, 3))        # would bound them near the origin)
    w = rng.uniform(1, 40, (3000, 1)) * np.spacing(offset)
    lo, hi = c - w * rng.uniform(0.1, 1, (3000, 3)), c + w * rng.uniform(0.1, 1, (3000, 3))
    corners = np.stack([np.where(np.array(b, bool), hi, lo) for b in np.ndindex(2, 2, 2)], axis=1)
    for shape in (s, compile_shape(s)):
        flo, fhi = shape.interval(lo, hi)
        v = shape(corners.reshape(-1, 3)).reshape(3000, 8)
        assert np.all(flo[:, None] <= v) and np.all(v <= fhi[:, None])      # 51-52 boxes failed before
