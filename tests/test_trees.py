"""Every tree lowers to one field program (issue 32), held equal to an independent numpy
evaluator of its nodes (tests/numpy_fields.py): opcodes where a node has an arithmetic
form, an ``extern`` row (the node's own numpy value and interval at the coordinates the
program hands it) elsewhere."""
import pickle

import cloudpickle
import numpy as np
import pytest

import volcsg
from volcsg.shapes import (blend_intersection, blend_union, box, complement, cone, cylinder, difference,
                           drill, ellipsoid, halfspace, intersection, offset, sphere, torus, union)
from volcsg.shapes.base import Shape
from volcsg.shapes.program import Program, lower
from numpy_fields import field

RTOL = ATOL = 1e-12


def points(n=6000, lo=-2.5, hi=2.5, seed=7):
    return np.random.default_rng(seed).uniform(lo, hi, (n, 3))


def assert_same(shape, p=None):
    c = lower(shape)
    assert isinstance(c, Program)
    p = points() if p is None else p
    want, got = field(shape, p), c(p)                     # numpy node by node (tests/numpy_fields.py)
    assert (want > 0).any() and (want < 0).any()          # the points span inside and outside
    assert np.allclose(got, want, rtol=RTOL, atol=ATOL), np.abs(got - want).max()
    assert_same_intervals(shape, c)
    return c


def assert_same_intervals(shape, c, n=3000, seed=8):
    """The program's intervals contain the numpy values of random points of each box, and
    an arithmetic program's are finite."""
    rng = np.random.default_rng(seed)
    lo = rng.uniform(-2.5, 2.5, (n, 3))
    hi = lo + rng.uniform(0.0, 1.0, (n, 3)) ** 2
    glo, ghi = c.interval(lo, hi)
    if c.arithmetic:
        assert np.all(np.isfinite(glo)) and np.all(np.isfinite(ghi))
    p = lo[:, None, :] + rng.uniform(0, 1, (n, 16, 3)) * (hi - lo)[:, None, :]
    v = field(shape, p.reshape(-1, 3)).reshape(n, 16)
    assert np.all(glo[:, None] <= v + 1e-9) and np.all(v <= ghi[:, None] + 1e-9)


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
    assert c.arithmetic                           # every node of it is opcodes


def _elevation():
    x = np.linspace(-1, 1, 41)
    X, Y = np.meshgrid(x, x)
    return volcsg.elevation(0.5 + 0.3 * np.cos(np.pi * X / 2) * np.cos(np.pi * Y / 2), x[1] - x[0],
                            origin=(-1, -1, 0), base=0.1)


class Plain(Shape):
    """A user subclass with no lowering: an extern, evaluated with numpy."""
    lipschitz = float(np.sqrt(3.0))          # |grad| of the 1-norm

    def __init__(self):
        super().__init__(((-1, -1, -1), (1, 1, 1)))

    def _eval(self, p):
        return 0.9 - np.abs(p).sum(axis=1)


def test_external_nodes_are_evaluated_with_numpy_at_their_local_points():
    e = _elevation()
    tree = (e.rotate((0, 0, 1), 30).translate((0.1, 0, 0)) | sphere(0.4, center=(0, 0, 1.0))) \
        - cylinder(0.2, 3.0).scale(1.3)
    tree = union(tree.rotate((1, 0, 0), 10), Plain().scale(0.5))
    c = assert_same(tree, points(lo=-1.5, hi=1.5))
    assert sorted(type(n).__name__ for n, _ in c.tape.externs) == ["Elevation", "Plain"]
    assert [n for n, _ in lower(e).tape.externs] == [e] and len(lower(e).tape) == 1   # the node, called


def test_an_rbf_field_is_an_extern():
    from volcsg.fields import rbf
    rng = np.random.default_rng(0)
    v = rng.normal(size=(800, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    f = rbf.fit(v, normals=v)
    c = assert_same(f - cylinder(0.3, 3.0), points(lo=-1.3, hi=1.3))
    assert [type(n) for n, _ in c.tape.externs] == [type(f)]


def test_programs_keep_bounds_and_pickle():
    s = PRIMITIVES["drill_cone"] | box(1.0).rotate((0, 1, 0), 10)
    for tree in (s, s - Plain().translate((0.2, 0, 0))):
        c = lower(tree)
        assert lower(c) is c
        for a, b in zip(c.bounds, tree.bounds):
            assert np.array_equal(a, b)
        assert_same_intervals(tree, c)
        assert c.lipschitz == tree.lipschitz and c.distance_outside == tree.distance_outside
        p = points(100)
        for back in (pickle.loads(pickle.dumps(c)), cloudpickle.loads(cloudpickle.dumps(c))):
            assert np.array_equal(back(p), c(p))
        assert len(c(np.zeros((0, 3)))) == 0
    outer = lower(lower(s).translate((0.1, 0, 0)) - sphere(0.3))      # a program is inlined
    assert outer.arithmetic
    assert_same(s.translate((0.1, 0, 0)) - sphere(0.3))
    assert np.array_equal(outer(p), lower(s.translate((0.1, 0, 0)) - sphere(0.3))(p))


class Opaque(Shape):
    """Wraps a shape so that the program cannot see into it (one extern: the numpy reference)."""

    def __init__(self, inner):
        self.inner, self.lipschitz = inner, inner.lipschitz
        super().__init__(inner._bounds)

    def _eval(self, p):
        return field(self.inner, p)                 # numpy node by node (tests/numpy_fields.py)

    def _interval(self, lo, hi):
        return self.inner.interval(lo, hi)


@pytest.mark.parametrize("name", ["classic", "molar"])
def test_sample_program_against_numpy_per_node(name):
    if name == "classic":
        s = (box(2.0) & sphere(1.35)) - (cylinder(0.5, 3.0, axis=(1, 0, 0)) | cylinder(0.5, 3.0, axis=(0, 1, 0))
                                         | cylinder(0.5, 3.0))
        h = 0.04
    else:
        s = (_elevation() - drill((0.2, 0.1, 1.0), (0, 0, -1), 0.3, 0.8, tip="cone")).rotate((0, 0, 1), 15)
        h = 0.03
    g2, g3 = volcsg.sample(Opaque(s), h), volcsg.sample(s, h)    # numpy's intervals and values; the program
    assert g3.stats["compiled"] == (name == "classic") and not g2.stats["compiled"]
    assert ("tape_lengths" in g3.stats) == (name == "classic")      # the numba walk, or level by level
    lo, hi = g2.index_bbox()
    b, c = g2.values(lo - 1, hi - lo + 3), g3.values(lo - 1, hi - lo + 3)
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
    for shape in (s, Opaque(s)):
        flo, fhi = shape.interval(lo, hi)
        v = shape(corners.reshape(-1, 3)).reshape(3000, 8)
        assert np.all(flo[:, None] <= v) and np.all(v <= fhi[:, None])      # 51-52 boxes failed before


def test_every_shipped_scene_object_is_one_program():
    # issue 32: no tree is left without a field program; where its nodes are all opcodes it
    # runs the numba walks (the CSG scenes), else its externs are its numpy nodes
    import pathlib

    from volcsg.scene.load import load_scene
    root = pathlib.Path(__file__).resolve().parent.parent / "scenes"
    arithmetic = set()
    for path in sorted(root.glob("*.toml")):
        scene = load_scene(path)
        for name, obj in scene.objects.items():
            if not isinstance(obj, Shape):
                continue
            prog = obj.program()
            assert isinstance(prog, Program), (path.name, name)
            lo, hi = obj.bounds
            lo, hi = np.where(np.isfinite(lo), lo, -1.0), np.where(np.isfinite(hi), hi, 1.0)
            p = np.random.default_rng(0).uniform(lo, hi, (500, 3))
            np.testing.assert_allclose(prog(p), field(obj, p), rtol=1e-12, atol=1e-12, err_msg=f"{path.name} {name}")
            if name == scene.results[-1] and prog.arithmetic:
                arithmetic.add(path.stem)
    # the molars hold an elevation map (an extern), the bracket its round joins
    assert arithmetic == {"blend_gallery", "csg_classic", "hemisphere", "sheet_stretch", "tracking_square"}
