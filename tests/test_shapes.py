"""Primitives and CSG: volumes against formulas, signs at known points, algebra."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import volcsg
from volcsg.errors import BoundsError, ParameterError
from conftest import solid_volume

PI = np.pi
H = 0.04  # voxel size for the 1 % volume checks below (shapes are ~2 units across)


def lens(r1, r2, d):
    """Volume of the intersection of two balls whose centres are ``d`` apart."""
    return PI * (r1 + r2 - d) ** 2 * (d * d + 2 * d * (r1 + r2) - 3 * (r1 - r2) ** 2) / (12 * d)


def drill_ball(r, depth):
    return PI * r * r * (depth - r) + 2 / 3 * PI * r ** 3


@pytest.mark.parametrize("shape, exact", [
    (volcsg.sphere(1.0, center=(0.3, -0.2, 0.1)), 4 / 3 * PI),
    (volcsg.box((2.0, 1.2, 0.8)), 2.0 * 1.2 * 0.8),
    (volcsg.box((2.0, 1.2, 0.8), rounding=0.2),
     # core + slabs on faces + quarter cylinders on edges + ball at corners
     1.6 * 0.8 * 0.4 + 2 * 0.2 * (1.6 * 0.8 + 0.8 * 0.4 + 1.6 * 0.4) + PI * 0.04 * (1.6 + 0.8 + 0.4)
     + 4 / 3 * PI * 0.008),
    (volcsg.cylinder(0.6, 1.5, axis=(1, 1, 0)), PI * 0.36 * 1.5),
    (volcsg.cone(0.8, 1.6), PI * 0.64 * 1.6 / 3),
    (volcsg.cone(0.8, 1.2, top_radius=0.4), PI * 1.2 / 3 * (0.64 + 0.32 + 0.16)),
    (volcsg.torus(0.9, 0.3, axis=(0, 1, 0)), 2 * PI ** 2 * 0.9 * 0.09),
    (volcsg.ellipsoid((1.0, 0.6, 0.4)), 4 / 3 * PI * 0.24),
    (volcsg.drill((0, 0, 1), (0, 0, -1), 0.8, 1.6, tip="ball"), drill_ball(0.4, 1.6)),
    (volcsg.drill((0, 0, 1), (0, 0, -1), 0.8, 1.6, tip="flat"), PI * 0.16 * 1.6),
    (volcsg.drill((0, 0, 1), (0, 0, -1), 0.8, 1.6, tip="cone", tip_angle=90),
     PI * 0.16 * 1.2 + PI * 0.16 * 0.4 / 3),
    (volcsg.sphere(1.0) | volcsg.sphere(0.8, (1.0, 0, 0)),
     4 / 3 * PI * (1 + 0.512) - lens(1.0, 0.8, 1.0)),
    (volcsg.sphere(1.0) & volcsg.sphere(0.8, (1.0, 0, 0)), lens(1.0, 0.8, 1.0)),
    (volcsg.sphere(1.0) - volcsg.sphere(0.8, (1.0, 0, 0)), 4 / 3 * PI - lens(1.0, 0.8, 1.0)),
    (volcsg.box(2.0) & volcsg.halfspace((0, 0, 0.25), (0, 0, 1)), 2 * 2 * 1.25),
    (volcsg.box(1.0).scale((2.0, 1.0, 0.5)), 1.0),
    (volcsg.sphere(0.5).scale(2.0).translate((1, 1, 1)), 4 / 3 * PI),
])
def test_volume_within_one_percent(shape, exact):
    vol, _ = solid_volume(shape, H)
    assert vol == pytest.approx(exact, rel=0.01)


def test_halfspace_alone_is_unbounded():
    with pytest.raises(BoundsError, match="unbounded"):
        volcsg.sample(volcsg.halfspace((0, 0, 0), (0, 0, 1)), 0.1)


def test_signs_after_each_operation():
    a, b = volcsg.sphere(1.0), volcsg.sphere(1.0, (1.5, 0, 0))
    only_a, both, only_b, neither = [(-0.5, 0, 0)], [(0.75, 0, 0)], [(2.0, 0, 0)], [(0, 3, 0)]
    for op, expect in [(a | b, (1, 1, 1, -1)), (a & b, (-1, 1, -1, -1)), (a - b, (1, -1, -1, -1)),
                       (~a, (-1, -1, 1, 1))]:
        got = [np.sign(op(p)[0]) for p in (only_a, both, only_b, neither)]
        assert got == list(expect)


@pytest.mark.parametrize("kind", ["minmax", "rfunc"])
def test_rfunc_and_minmax_share_signs(kind):
    a, b = volcsg.sphere(1.0), volcsg.box(1.2, center=(0.8, 0, 0))
    p = np.random.default_rng(0).uniform(-2, 2, (4000, 3))
    ref_u = np.sign(np.maximum(a(p), b(p)))
    ref_i = np.sign(np.minimum(a(p), b(p)))
    assert np.array_equal(np.sign(volcsg.union(a, b, kind=kind)(p)), ref_u)
    assert np.array_equal(np.sign(volcsg.intersection(a, b, kind=kind)(p)), ref_i)


@pytest.mark.parametrize("kind", ["minmax", "rfunc"])
def test_de_morgan_and_commutativity_pointwise(kind):
    a, b = volcsg.torus(1.0, 0.3), volcsg.cylinder(0.5, 3.0, axis=(1, 0, 0))
    p = np.random.default_rng(1).uniform(-2, 2, (5000, 3))
    u = lambda x, y: volcsg.union(x, y, kind=kind)
    i = lambda x, y: volcsg.intersection(x, y, kind=kind)
    assert np.allclose((~u(a, b))(p), i(~a, ~b)(p), atol=1e-12)
    assert np.allclose((~i(a, b))(p), u(~a, ~b)(p), atol=1e-12)
    assert np.allclose(u(a, b)(p), u(b, a)(p), atol=1e-12)
    assert np.allclose(i(a, b)(p), i(b, a)(p), atol=1e-12)


def test_pasko_blend_adds_material_at_the_seam_only():
    a, b = volcsg.sphere(1.0), volcsg.sphere(1.0, (1.8, 0, 0))
    blend = volcsg.blend_union(a, b, a0=0.3, a1=0.3, a2=0.3)
    plain = volcsg.union(a, b, kind="rfunc")
    seam = np.array([[0.9, 0.55, 0.0]])         # just outside both balls, near their seam
    far = np.array([[-1.05, 0.0, 0.0]])         # just outside a, far from b
    assert plain(seam)[0] < 0 < blend(seam)[0]
    assert blend(far)[0] < 0
    # a negative a0 removes material along the seam
    assert volcsg.blend_union(a, b, a0=-0.3, a1=0.3, a2=0.3)(seam)[0] < plain(seam)[0]
    vb, rep = solid_volume(blend, 0.05)
    vp, _ = solid_volume(plain, 0.05)
    assert vb > vp and rep.genus == 0


def test_blend_bounds_contain_the_fillet():
    a, b = volcsg.box(1.0), volcsg.box(1.0, center=(1.0, 0, 0))
    blend = volcsg.blend_union(a, b, a0=0.5, a1=0.2, a2=0.2)
    lo, hi = blend.bounds
    p = np.random.default_rng(2).uniform(lo - 2, hi + 2, (20000, 3))
    outside = np.any((p < lo) | (p > hi), axis=1)
    assert np.all(blend(p[outside]) <= 0)


def test_blend_of_non_distance_fields_needs_bounds():
    e = volcsg.ellipsoid((1, 0.5, 0.5))
    with pytest.raises(BoundsError, match="bounds"):
        volcsg.blend_union(e, volcsg.sphere(0.4), a0=0.5)
    bl = volcsg.blend_union(e, volcsg.sphere(0.4), a0=0.5, bounds=((-2, -2, -2), (2, 2, 2)))
    assert bl.bounded


def test_offset_grows_distance_fields_and_needs_bounds_otherwise():
    s = volcsg.sphere(1.0).offset(0.25)
    vol, _ = solid_volume(s, H)
    assert vol == pytest.approx(4 / 3 * PI * 1.25 ** 3, rel=0.01)
    with pytest.raises(BoundsError, match="bounds"):
        volcsg.ellipsoid((1, 1, 2)).offset(0.1)
    assert volcsg.ellipsoid((1, 1, 2)).offset(-0.1).bounded


def test_transforms_move_the_solid():
    s = volcsg.cylinder(0.2, 2.0)                      # along z
    r = s.rotate((0, 1, 0), 90)                         # now along x
    assert r([(0.9, 0, 0)])[0] > 0 and r([(0, 0, 0.9)])[0] < 0
    t = s.translate((5, 0, 0))
    assert t([(5, 0, 0.5)])[0] > 0 and t([(0, 0, 0.5)])[0] < 0
    m = np.eye(4)
    m[:3, 3] = (5, 0, 0)
    assert np.allclose(s.transform(m)([(5, 0, 0.5)]), t([(5, 0, 0.5)]))
    lo, hi = r.bounds
    assert np.allclose(lo, (-1, -0.2, -0.2)) and np.allclose(hi, (1, 0.2, 0.2))
    rr = s.rotate((1, 0, 0), 30, about=(0, 0, 1)).rotate((1, 0, 0), -30, about=(0, 0, 1))
    p = np.random.default_rng(3).uniform(-1, 1, (100, 3))
    assert np.allclose(rr(p), s(p), atol=1e-12)


def test_gradient_points_inward_with_unit_length():
    s = volcsg.sphere(2.0)
    p = np.array([[1.0, 1.0, 0.5], [0.0, -3.0, 0.0]])
    g = s.gradient(p)
    assert np.allclose(g, -p / np.linalg.norm(p, axis=1, keepdims=True), atol=1e-6)


@pytest.mark.parametrize("call, match", [
    (lambda: volcsg.sphere(-1.0), "radius must be positive, got -1"),
    (lambda: volcsg.sphere("big"), "radius must be a number"),
    (lambda: volcsg.box((1, 1)), "size must be three numbers"),
    (lambda: volcsg.box(1.0, rounding=0.8), "rounding must be at most half"),
    (lambda: volcsg.cylinder(1.0, 0.0), "height must be positive"),
    (lambda: volcsg.torus(0.5, 0.6), "minor radius"),
    (lambda: volcsg.ellipsoid((1, 0, 1)), "radii must be positive"),
    (lambda: volcsg.halfspace((0, 0, 0), (0, 0, 0)), "normal must be a non-zero vector"),
    (lambda: volcsg.drill((0, 0, 0), (0, 0, 0), 1.0, 2.0), "direction must be a non-zero vector"),
    (lambda: volcsg.drill((0, 0, 0), (0, 0, 1), 1.0, 0.4), "depth .* must exceed the ball tip"),
    (lambda: volcsg.drill((0, 0, 0), (0, 0, 1), 1.0, 2.0, tip="star"), "tip must be"),
    (lambda: volcsg.drill((0, 0, 0), (0, 0, 1), 1.0, 2.0, tip="cone", tip_angle=180), "tip_angle"),
    (lambda: volcsg.sphere(1.0, center=(0, float("nan"), 0)), "center must be finite"),
    (lambda: volcsg.union(volcsg.sphere(1.0), volcsg.sphere(1.0), kind="fuzzy"), "kind must be one of"),
    (lambda: volcsg.sphere(1.0).scale(-2), "scale factor must be positive"),
    (lambda: volcsg.sphere(1.0).transform(np.zeros((4, 4))), "affine"),
])
def test_parameter_errors(call, match):
    with pytest.raises(ParameterError, match=match):
        call()


def test_shape_has_no_truth_value():
    with pytest.raises(TypeError, match="no truth value"):
        bool(volcsg.sphere(1.0))


def test_points_must_be_n_by_3():
    with pytest.raises(ParameterError, match=r"shape \(N, 3\)"):
        volcsg.sphere(1.0)(np.zeros((4, 2)))


# -- interval arithmetic is a proof: never tighter than the truth ----------------------

_SHAPES = {
    "sphere": volcsg.sphere(0.8, (0.1, 0, 0)),
    "rounded box": volcsg.box((1.2, 0.8, 1.0), rounding=0.2),
    "cone": volcsg.cone(0.7, 1.2, center=(0, 0, -0.6), axis=(0.2, 0.1, 1)),
    "torus": volcsg.torus(0.8, 0.25, axis=(1, 0, 1)),
    "drill": volcsg.drill((0, 0, 1.5), (0.1, 0, -1), 0.6, 2.0, tip="cone"),
    "rfunc": volcsg.union(volcsg.sphere(0.7), volcsg.box(0.9, center=(0.5, 0, 0)), kind="rfunc")
    - volcsg.cylinder(0.2, 3.0),
    "pasko": volcsg.blend_union(volcsg.sphere(0.6), volcsg.sphere(0.6, (0.9, 0, 0)), a0=0.4, a1=0.3, a2=0.3),
    "pasko int": volcsg.blend_intersection(volcsg.sphere(0.8), volcsg.box(1.0), a0=-0.2),
    "transformed": volcsg.ellipsoid((0.9, 0.5, 0.3)).rotate((1, 1, 0), 40).scale((1.0, 1.5, 0.7)),
    "elevation": volcsg.models.molar(size=2.0, height=1.4, resolution=33, base=0.1),
}


@settings(max_examples=60, deadline=None)
@given(name=st.sampled_from(sorted(_SHAPES)),
       c=st.tuples(*[st.floats(-1.2, 1.2)] * 3),
       w=st.tuples(*[st.floats(0.001, 0.8)] * 3),
       seed=st.integers(0, 2 ** 31))
def test_interval_bounds_contain_every_value(name, c, w, seed):
    shape = _SHAPES[name]
    lo, hi = np.array(c) - np.array(w), np.array(c) + np.array(w)
    p = np.random.default_rng(seed).uniform(lo, hi, (400, 3))
    p = np.vstack([p, lo, hi, 0.5 * (lo + hi)])
    flo, fhi = shape.interval(lo[None], hi[None])
    v = shape(p)
    assert flo[0] <= v.min() + 1e-9 and v.max() <= fhi[0] + 1e-9


@pytest.mark.parametrize("shape", [volcsg.cone(1.0, 0.5, top_radius=0.2),
                                   volcsg.cone(0.8, 1.0, axis=(1, 0, 1)),
                                   volcsg.drill((0, 0, 1.5), (0, 0, -1), 1.0, 1.2, tip="cone")],
                         ids=["frustum", "tilted cone", "cone-tipped drill"])
def test_cones_are_exact_distances_outside_so_offsets_are_not_clipped(shape):
    from scipy.spatial import cKDTree
    m = volcsg.mesh(volcsg.sample(shape, 0.01))
    tree = cKDTree(m.vertices)
    q = np.random.default_rng(2).uniform(-2, 2.5, (4000, 3))
    f = shape(q)
    out = f < -0.05                                   # beyond rims and apex too
    d, _ = tree.query(q[out])
    assert np.abs(-f[out] - d).max() < 0.01           # the mesh's own sampling error
    grown = shape.offset(0.2)                         # bounds grown by the distance: a proof
    g = volcsg.mesh(volcsg.sample(grown, 0.02))
    assert volcsg.validate(g).ok
    assert np.abs(shape(g.vertices) + 0.2).max() < 0.01   # the whole offset surface, none clipped
