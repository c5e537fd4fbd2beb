"""The paper's space mapping: a volume spline of control-point displacements."""
import numpy as np
import pytest
from scipy.interpolate import RBFInterpolator

import volcsg
from volcsg.errors import BoundsError, ParameterError
from volcsg.fields.spacemap import SpaceMap
from numpy_fields import assert_intervals_hold, field


@pytest.fixture
def points3():
    rng = np.random.default_rng(0)
    d = rng.uniform(-1, 1, (20, 3))
    return d + 0.1 * rng.normal(size=d.shape), d


@pytest.mark.parametrize("n, m", [(2, 2), (2, 3), (3, 2), (3, 3)])
def test_interpolates_at_control_points(n, m):
    rng = np.random.default_rng(n * 10 + m)
    d = rng.uniform(-1, 1, (25, n))
    q = d + 0.2 * rng.normal(size=d.shape)
    sm = SpaceMap(q, d, m=m)
    assert np.allclose(sm.inverse(d), q, atol=1e-8)
    assert sm.bending_energy() > 0


def test_identity_when_destinations_equal_control_points(points3):
    _, d = points3
    sm = SpaceMap(d, d)
    x = np.random.default_rng(1).uniform(-2, 2, (500, 3))
    assert np.allclose(sm.inverse(x), x, atol=1e-12)
    assert sm.bending_energy() == pytest.approx(0.0, abs=1e-12)
    assert np.allclose(sm.jacobian_det(x), 1.0)


def test_affine_displacements_cost_no_bending_energy(points3):
    _, d = points3
    A = np.array([[1.1, 0.2, 0.0], [-0.1, 0.9, 0.3], [0.05, 0.0, 1.2]])
    q = d @ A.T + np.array([0.3, -0.2, 0.1])
    sm = SpaceMap(q, d)
    assert sm.bending_energy() == pytest.approx(0.0, abs=1e-9)
    x = np.random.default_rng(2).uniform(-2, 2, (200, 3))
    assert np.allclose(sm.inverse(x), x @ A.T + np.array([0.3, -0.2, 0.1]), atol=1e-9)
    assert np.allclose(sm.jacobian_det(x), np.linalg.det(A))


def test_agrees_with_an_independent_thin_plate_spline():
    rng = np.random.default_rng(3)
    d = rng.uniform(0, 1, (30, 2))
    q = d + 0.05 * rng.normal(size=d.shape)
    sm = SpaceMap(q, d, m=2)
    tps = RBFInterpolator(d, q - d, kernel="thin_plate_spline", degree=1)
    x = rng.uniform(-0.2, 1.2, (400, 2))
    assert np.allclose(sm.displacement(x), tps(x), atol=1e-9)


def test_jacobian_matches_finite_differences(points3):
    q, d = points3
    sm = SpaceMap(q, d)
    x = np.random.default_rng(4).uniform(-1, 1, (50, 3))
    e = 1e-6
    fd = np.stack([(sm.inverse(x + e * np.eye(3)[k]) - sm.inverse(x - e * np.eye(3)[k])) / (2 * e)
                   for k in range(3)], axis=2)
    assert np.allclose(sm.jacobian(x), fd, atol=1e-5)


def test_a_strong_swap_folds():
    d = np.array([[0, 0], [1, 0], [0, 1], [1, 1], [0.5, 0.5], [0.4, 0.6]], float)
    q = d.copy()
    q[4], q[5] = d[5] + [0.3, -0.3], d[4] - [0.3, -0.3]     # two close points swap far
    sm = SpaceMap(q, d)
    grid = np.stack(np.meshgrid(np.linspace(0, 1, 40), np.linspace(0, 1, 40)), -1).reshape(-1, 2)
    assert (sm.jacobian_det(grid) <= 0).any()


def test_warped_shape_moves_the_surface():
    d = np.array([[0, 0, 1.0], [0, 0, -1], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0]])
    q = d.copy()
    q[0] = [0, 0, 0.7]                      # the point at the top comes from lower down
    sm = SpaceMap(q, d)
    ball = volcsg.sphere(0.85)
    warped = ball.mapped(sm, bounds=((-1.5, -1.5, -1.5), (1.5, 1.5, 1.5)))
    assert ball([(0, 0, 1.0)])[0] < 0 < warped([(0, 0, 1.0)])[0]
    rep = volcsg.validate(volcsg.mesh(volcsg.sample(warped, 0.06)))
    assert rep.ok and rep.genus == 0


@pytest.mark.parametrize("q, d, m, match", [
    (np.zeros((4, 3)), np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 1, 0]], float), 2, "duplicate destination"),
    (np.zeros((3, 3)), np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float), 2, "at least 4 control points"),
    (np.zeros((5, 3)), np.column_stack([np.arange(5.0), np.zeros(5), np.zeros(5)]), 2, "degenerate"),
    (np.zeros((5, 3)), np.random.default_rng(0).normal(size=(5, 3)), 1, "2m > n"),
    (np.zeros((5, 4)), np.zeros((5, 4)), 2, r"shape \(M, 2\) or \(M, 3\)"),
])
def test_bad_control_points(q, d, m, match):
    with pytest.raises(ParameterError, match=match):
        SpaceMap(q, d, m=m)


def test_warp_needs_bounds(points3):
    q, d = points3
    with pytest.raises(BoundsError, match="needs bounds"):
        volcsg.sphere(1.0).mapped(SpaceMap(q, d), bounds=None)


def test_moved_equals_a_fresh_spline_on_the_same_destinations():
    rng = np.random.default_rng(7)
    d = rng.uniform(-1, 1, (30, 3))
    base = SpaceMap(d, d)
    q = d + 0.1 * rng.normal(size=d.shape)
    fresh, moved = SpaceMap(q, d), base.moved(q)
    x = rng.uniform(-1.5, 1.5, (200, 3))
    assert np.allclose(moved.displacement(x), fresh.displacement(x), atol=1e-10)
    assert moved.bending_energy() == pytest.approx(fresh.bending_energy(), rel=1e-9)
    assert np.allclose(base.displacement(x), 0.0)                 # the base is left as it was
    with pytest.raises(ParameterError, match="must match"):
        base.moved(q[:5])


def test_influence_gradient_gives_the_jacobian_of_any_displacements():
    rng = np.random.default_rng(4)
    d = rng.normal(size=(25, 3))
    sm = SpaceMap(d + 0.05 * rng.normal(size=(25, 3)), d)
    x = rng.normal(size=(40, 3))
    g = sm.influence_gradient(x)
    for h in (sm.h, 0.1 * rng.normal(size=(25, 3))):
        jac = np.stack([g[k] @ h for k in range(3)], axis=-1) + np.eye(3)
        assert np.allclose(jac, sm.moved(d + h).jacobian(x), atol=1e-12)


@pytest.mark.parametrize("child", ["sphere", "elevation"])
def test_warped_shape_lowers_with_proven_intervals(child):
    # the map's kernel sum and polynomial as opcodes: the values of the numba kernel to
    # rounding, intervals that hold every sample, and a sampler that skips blocks
    rng = np.random.default_rng(5)
    d = rng.uniform(-1, 1, (30, 3))
    sm = SpaceMap(d + 0.08 * rng.normal(size=d.shape), d)
    if child == "sphere":
        s = volcsg.sphere(0.8)
    else:
        x = np.linspace(-1, 1, 33)
        X, Y = np.meshgrid(x, x)
        s = volcsg.elevation(0.5 + 0.3 * np.cos(np.pi * X / 2) * np.cos(np.pi * Y / 2), x[1] - x[0],
                             origin=(-1, -1, -0.6), base=0.1)
    warped = s.mapped(sm, bounds=((-1.3,) * 3, (1.3,) * 3))
    prog = warped.program()
    assert prog.arithmetic == (child == "sphere")
    p = rng.uniform(-1.3, 1.3, (4000, 3))
    np.testing.assert_allclose(prog(p), field(warped, p), rtol=0, atol=1e-12)
    lo = rng.uniform(-1.3, 1.1, (300, 3))
    hi = lo + rng.uniform(0, 0.2, (300, 3))
    assert_intervals_hold(warped, lo, hi, rng, 30, finite=True)
    g = volcsg.sample(warped, 0.05)
    assert g.stats["evaluated_points"] < 0.9 * g.stats["dense_points"]     # Σ|w| widens the boxes
    rep = volcsg.validate(volcsg.mesh(g))
    assert rep.ok and rep.genus == 0
