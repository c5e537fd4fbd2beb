"""volcsg.restore: every method fills the same hole through the same call."""
import numpy as np
import pytest

import volcsg
from volcsg.restoration.graft import Grafted


@pytest.fixture(scope="module")
def drilled():
    ball = volcsg.sphere(1.0)
    drill = volcsg.drill((0.3, 0.2, 2.0), (0, 0, -1), 0.8, 1.5)
    return ball, drill


@pytest.fixture(scope="module")
def blends(drilled):
    ball, drill = drilled
    return {m: volcsg.restore(ball - drill, drill, method=m, voxel_size=0.05, reference=ball,
                              generations=15, population=12, control_points=12)
            for m in ("blend", "blend_ga")}


@pytest.mark.parametrize("method", ["csrbf", "naive_rbf"])
def test_restores_a_drilled_ball(drilled, method):
    ball, drill = drilled
    r = volcsg.restore(ball - drill, drill, method=method, voxel_size=0.05, reference=ball, max_global=1500)
    assert r.report["valid"] and r.report["genus"] == 0
    assert r.report["hole_max"] < 0.03          # the 0.8-wide hole, against the exact sphere
    # the surviving surface is kept exactly, and the cavity is filled
    assert r.shape([(0.8, -0.5, 0.0)])[0] == pytest.approx((ball - drill)([(0.8, -0.5, 0.0)])[0])
    assert r.shape([(0.3, 0.2, 0.8)])[0] > 0 > (ball - drill)([(0.3, 0.2, 0.8)])[0]


@pytest.mark.parametrize("method", ["blend", "blend_ga"])
def test_blend_restores_a_drilled_ball(drilled, blends, method):
    ball, drill = drilled
    r = blends[method]
    rep = r.report
    assert rep["valid"] and rep["genus"] == 0
    # a regression guard, not a success: the blend's synthetic points are still worse
    # than the plain CSRBF fill (hole max 0.009 here, the blends 0.05-0.06); see the README
    assert rep["hole_max"] < 0.1
    assert rep["synthetic_points"] > 20 and rep["rims"] == 1
    # the synthetic points lie near the true sphere (median within 0.1 of the 0.4-radius hole)
    assert np.median(np.abs(np.linalg.norm(r.blend.points, axis=1) - 1)) < 0.1
    assert rep["folds_map"] == 0
    assert r.shape([(0.3, 0.2, 0.8)])[0] > 0 > (ball - drill)([(0.3, 0.2, 0.8)])[0]
    for key in ("hole_rms", "rim_angle_max_deg", "folds", "bending_energy", "fitness", "seconds"):
        assert key in rep


def test_optimised_blend_has_lower_fitness(blends):
    b, g = blends["blend"].report, blends["blend_ga"].report
    assert g["fitness"][0]["best"][-1] < b["fitness"][0]["initial"]
    assert g["fitness"][0]["initial"] == pytest.approx(b["fitness"][0]["initial"])
    assert g["fitness_final"] < g["fitness_initial"]
    for step in g["fitness"]:                    # the best creature never gets worse
        assert np.all(np.diff(step["best"]) <= 1e-12)


def test_grafted_equals_the_csg_expression(drilled):
    ball, drill = drilled
    fld = volcsg.sphere(1.05)
    zone = drill.offset(0.1)
    g = Grafted(ball - drill, fld, zone)
    ref = (ball - drill) | (fld & zone)
    p = np.random.default_rng(0).uniform(-1.2, 1.2, (5000, 3))
    assert np.array_equal(g(p), ref(p))
    lo, hi = p[:50] - 0.1, p[:50] + 0.1
    a, b = g.interval(lo, hi)
    c = np.random.default_rng(1).uniform(lo, hi)
    assert np.all((a <= g(c)) & (g(c) <= b))


def test_restore_errors(drilled):
    ball, drill = drilled
    with pytest.raises(volcsg.ParameterError, match="method must be one of"):
        volcsg.restore(ball - drill, drill, method="magic")
    with pytest.raises(volcsg.ParameterError, match="nothing to fill from"):
        volcsg.restore(volcsg.sphere(0.5) - volcsg.sphere(0.45), volcsg.sphere(2.0), voxel_size=0.05)
    far = volcsg.drill((5.0, 5.0, 2.0), (0, 0, -1), 0.8, 1.5)
    with pytest.raises(volcsg.ParameterError, match="no rim"):
        volcsg.restore(ball - far, far, method="blend", voxel_size=0.05)
    with pytest.raises(volcsg.ParameterError, match="more than the rim allows"):
        volcsg.restore(ball - drill, drill, method="blend", voxel_size=0.05, control_points=500)
    q = [(0.7, 0.2, 0.7), (0.7, 0.2, 0.7), (0.3, 0.6, 0.8)]
    with pytest.raises(volcsg.ParameterError, match="duplicate control point"):
        volcsg.restore(ball - drill, drill, method="blend", voxel_size=0.05, control_points=q)
    with pytest.raises(volcsg.ParameterError, match="s2 lies outside the hole"):
        volcsg.restore(ball - drill, drill, s2=volcsg.sphere(0.2, center=(-0.5, -0.5, 1.5)),
                       method="blend", voxel_size=0.05)
    with pytest.raises(volcsg.ParameterError, match="optimizer must be"):
        volcsg.restore(ball - drill, drill, method="blend_ga", voxel_size=0.05, optimizer="annealing")


def test_blend_ga_is_reproducible(drilled):
    ball, drill = drilled
    runs = [volcsg.restore(ball - drill, drill, method="blend_ga", voxel_size=0.06, generations=6,
                           population=8, control_points=10, steps=2, seed=s) for s in (4, 4, 5)]
    a, b, c = (r.report for r in runs)
    assert a["fitness"] == b["fitness"] and a["synthetic_points"] == b["synthetic_points"]
    assert np.array_equal(runs[0].blend.points, runs[1].blend.points)
    assert a["fitness"] != c["fitness"]


def test_blend_has_no_folds_on_the_molar():
    from pathlib import Path
    from volcsg.scene import load_scene
    o = load_scene(Path(__file__).parent.parent / "scenes" / "drilled_molar.toml").objects
    r = volcsg.restore(o["damaged"], o["drill"], s2=o["cusp"], method="blend", voxel_size=0.08,
                       reference=o["tooth"])
    rep = r.report
    assert rep["valid"] and rep["genus"] == 0
    assert rep["folds"] == 0 and rep["folds_map"] == 0 and rep["folds_mesh"] == 0
    assert rep["hole_max"] < 0.6                 # mm; the lost cusp's flank is the error (README)
    # (the optimised blend folds once here: a target the README reports as missed)
