"""volcsg.restore: every method fills the same hole through the same call."""
import numpy as np
import pytest

import volcsg
from volcsg.restoration.graft import Grafted
from volcsg.restoration.options import RestoreOptions
from volcsg.restoration.report import RestorationReport, SectionsReport

# report.json's `methods` entries: these keys, in this order (the timings included)
BLEND_KEYS = ["method", "voxel_size", "points", "rims", "seconds_data", "synthetic_points", "steps", "fitness",
              "fitness_final", "fitness_initial", "bending_energy", "folds_map", "folds_normal",
              "control_points", "gap_warnings", "valid", "genus", "problems", "rim_angle_max_deg",
              "rim_angle_mean_deg", "folds_mesh", "folds", "hole_max", "hole_rms",
              "rim_angle_max_reference_deg", "roughness_deg", "roughness_reference_deg", "hole_surface_rms",
              "hole_surface_max", "top_error", "rank_correlation", "components", "predicted_error", "seconds_blend", "seconds_fit", "seconds_mesh",
              "seconds_measure", "seconds"]
FIELD_KEYS = [k for k in BLEND_KEYS if k not in ("synthetic_points", "steps", "fitness_final",
                                                  "fitness_initial", "control_points", "rank_correlation")]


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
    rep = r.report
    assert isinstance(rep, RestorationReport)
    assert rep.valid and rep.genus == 0 and rep.problems == [] and rep.rims == 1
    assert 0 < rep.hole_rms <= rep.hole_max < 0.03      # the 0.8-wide hole, against the exact sphere
    # no blend: its figures are placeholders, and report.json shows no blend-only keys
    assert rep.fitness is None and rep.bending_energy is None and rep.synthetic_points is None
    assert rep.folds_map == rep.folds_normal == 0 and rep.folds == rep.folds_mesh
    assert list(rep.to_dict()) == FIELD_KEYS
    assert r.blend is None
    # the surviving surface is kept exactly, and the cavity is filled
    assert r.shape([(0.8, -0.5, 0.0)])[0] == pytest.approx((ball - drill)([(0.8, -0.5, 0.0)])[0])
    assert r.shape([(0.3, 0.2, 0.8)])[0] > 0 > (ball - drill)([(0.3, 0.2, 0.8)])[0]


def test_a_global_base_under_the_field_restores_the_drilled_ball(drilled):
    ball, drill = drilled
    plain = volcsg.restore(ball - drill, drill, method="csrbf", voxel_size=0.05, reference=ball, predict=False)
    r = volcsg.restore(ball - drill, drill, method="csrbf", voxel_size=0.05, reference=ball, predict=False,
                       field_base=600)
    rep = r.report
    assert rep.valid and rep.genus == 0 and rep.problems == []
    assert r.field.base is not None and plain.field.base is None
    radius = max(x.radius for x in r.rims)                  # the CSRBF levels reach one rim radius
    assert all(lv.rho <= radius for lv in r.field.levels) and len(r.field.levels) < len(plain.field.levels)
    assert 0 < rep.hole_rms < 0.03 and rep.hole_rms != plain.report.hole_rms


@pytest.mark.parametrize("method", ["blend", "blend_ga"])
def test_blend_restores_a_drilled_ball(drilled, blends, method):
    ball, drill = drilled
    r = blends[method]
    rep = r.report
    assert rep.valid and rep.genus == 0 and rep.problems == []
    # a regression guard, not a success: the blend's synthetic points are still worse
    # than the plain CSRBF fill (hole max 0.009 here, the blends 0.05-0.06); see the README
    assert 0 < rep.hole_rms <= rep.hole_max < 0.1
    assert rep.synthetic_points == len(r.blend.points) > 20 and rep.rims == 1
    # the synthetic points lie near the true sphere (median within 0.1 of the 0.4-radius hole)
    assert np.median(np.abs(np.linalg.norm(r.blend.points, axis=1) - 1)) < 0.1
    assert rep.folds_map == 0
    assert rep.folds == rep.folds_mesh + rep.folds_map + rep.folds_normal
    assert 0 < rep.rim_angle_mean_deg <= rep.rim_angle_max_deg < 90
    assert 0 < rep.rim_angle_max_reference_deg < 20      # 0.3 apart on the unit sphere: 17 degrees
    assert rep.bending_energy > 0 and rep.bending_energy == r.blend.bending_energy
    assert rep.steps == 5 and len(rep.fitness) == 5 and rep.fitness == r.blend.fitness
    q, d = rep.control_points[0]
    assert np.array_equal(q, r.blend.control[0][0][0]) and np.array_equal(d, r.blend.control[0][0][1])
    assert len(q) == len(d) == 12
    assert rep.seconds >= rep.seconds_fit > 0
    assert r.shape([(0.3, 0.2, 0.8)])[0] > 0 > (ball - drill)([(0.3, 0.2, 0.8)])[0]
    # blend_ga says which fill its guard kept (the optimiser's or the initial destinations')
    keys = list(BLEND_KEYS)
    if method == "blend_ga":
        keys.insert(keys.index("rank_correlation") + 1, "optimiser_guard")
    assert list(rep.to_dict()) == keys


def test_optimised_blend_has_lower_fitness(blends):
    b, g = blends["blend"].report, blends["blend_ga"].report
    # with a reference, blend_ga says how its fitness ranks against the quality of the points
    assert b.rank_correlation is None and set(g.rank_correlation) == {"first", "last"}
    for step in g.fitness:
        corr = step["rank_correlation"]["last"]
        assert corr["creatures"] == 12 and all(-1 <= corr[k] <= 1 for k in ("roughness_deg", "hole_rms"))
    assert g.fitness[0]["best"][-1] < b.fitness[0]["initial"]
    assert g.fitness[0]["initial"] == pytest.approx(b.fitness[0]["initial"])
    assert g.fitness_final < g.fitness_initial
    assert b.fitness_final == b.fitness_initial          # without the optimiser: the initial creatures
    for step in g.fitness:                       # the best creature never gets worse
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
    assert a.fitness == b.fitness and a.synthetic_points == b.synthetic_points
    assert np.array_equal(runs[0].blend.points, runs[1].blend.points)
    assert a.fitness != c.fitness


def test_blend_has_no_folds_on_the_molar():
    from pathlib import Path
    from volcsg.scene import load_scene
    o = load_scene(Path(__file__).parent.parent / "scenes" / "drilled_molar.toml").objects
    r = volcsg.restore(o["damaged"], o["drill"], s2=o["cusp"], method="blend", voxel_size=0.08,
                       reference=o["tooth"])
    rep = r.report
    assert rep.valid and rep.genus == 0
    assert rep.folds == 0 and rep.folds_map == 0 and rep.folds_mesh == 0
    assert 0 < rep.hole_rms <= rep.hole_max < 0.6    # mm; the lost cusp's flank is the error (README)
    # (the optimised blend folds once here: a target the README reports as missed)


class Untouchable(volcsg.Shape):
    """A solid that must never be evaluated: restore() checks its options first."""

    def __init__(self):
        super().__init__(((-1, -1, -1), (1, 1, 1)))

    def _eval(self, p):
        raise RuntimeError("evaluated")

    def _interval(self, lo, hi):
        raise RuntimeError("evaluated")


@pytest.mark.parametrize("option, value, match", [
    ("generations", 0, "generations must be a whole number >= 1, got 0"),
    ("steps", 0, "steps must be a whole number >= 1, got 0"),
    ("population", 2, "population must be a whole number >= 5, got 2"),
    ("lam", -1, r"lam .* must be a number from 0 to 1e\+06, got -1"),
    ("lam", 1e308, r"lam .* must be a number from 0 to 1e\+06, got 1e\+308"),
    ("method", "nope", "method must be one of .* got 'nope'"),
    ("optimizer", "nope", "optimizer must be one of .* got 'nope'"),
    ("control_points", 2, "control_points must be at least 3, got 2"),
    ("control_points", [(0, 0, 1), (1, 0, 0)], r"control_points must be a count .* array of points"),
    ("voxel_size", -0.1, "voxel_size must be a positive number"),
    ("seed", 1.5, "seed must be a whole number >= 0, got 1.5"),
    ("m", 1, "m must be a whole number >= 2, got 1"),
    ("grow", 0, "grow must be a positive number"),
    ("max_global", True, "max_global must be a whole number >= 1, got True"),
    ("field_base", 5, r"field_base .* must be 0 \(none\) or a whole number from 10 to 3000, got 5"),
    ("field_base", 1.5, r"field_base .* got 1.5"),
])
def test_restore_checks_its_options_before_sampling(option, value, match):
    shape, region = Untouchable(), Untouchable()
    with pytest.raises(volcsg.ParameterError, match=match) as info:
        volcsg.restore(shape, region, **{option: value})
    assert info.value.option == option
    with pytest.raises(volcsg.ParameterError, match=match):
        RestoreOptions(**{option: value})


def test_restore_checks_its_solids_and_keywords():
    shape = Untouchable()
    with pytest.raises(volcsg.ParameterError, match="s2 must be a Shape, got int"):
        volcsg.restore(shape, shape, s2=3)
    with pytest.raises(volcsg.ParameterError, match="reference must be a Shape, got str"):
        volcsg.restore(shape, shape, reference="ball")
    with pytest.raises(volcsg.ParameterError, match="takes Shapes for damaged and region"):
        volcsg.restore(shape, np.zeros(3))
    with pytest.raises(TypeError):
        volcsg.restore(shape, shape, None, "csrbf")     # the options are keywords only


def test_restore_options_are_frozen_and_normalised():
    o = RestoreOptions(control_points=np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0]]), lam=2, voxel_size=1)
    assert o.control_points == ((0.0, 0.0, 1.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0))
    assert o.lam == 2.0 and o.voxel_size == 1.0 and o.blends
    assert o == RestoreOptions(control_points=o.control_points, lam=2.0, voxel_size=1.0)
    with pytest.raises(AttributeError):
        o.steps = 3


def test_from_sections_returns_a_named_rebuild():
    ball = volcsg.sphere(1.0)
    rb = volcsg.from_sections(ball, [0.0, 0.5], (0, 0, 1.0), method="naive_rbf", voxel_size=0.08)
    shape, rep, grid, mesh = rb
    assert shape is rb.shape and mesh is rb.mesh and grid is rb.grid
    assert isinstance(rep, SectionsReport) and rep.valid and rep.method == "naive_rbf"
    assert rep.levels == [0.0, 0.5] and rep.pole == [0.0, 0.0, 1.0]
    assert 0 < rep.rms_error <= rep.max_error and 0 < rep.max_error_relative < 0.1
    assert rep.max_error_relative == pytest.approx(rep.max_error)   # the unit ball's half-extent is 1
    assert list(rep.to_dict()) == ["method", "levels", "pole", "points", "max_error", "rms_error",
                                   "max_error_relative", "valid", "seconds"]


def test_grafted_seam_joins_continuously_and_keeps_the_far_surface(drilled):
    ball, drill = drilled
    fld = volcsg.sphere(1.03)
    zone = drill.offset(0.3)
    g = Grafted(ball - drill, fld, zone, drill, seam=0.3)
    p = np.random.default_rng(2).uniform(-1.2, 1.2, (20000, 3))
    s = drill(p)
    far, inside = s < -0.3, s > 0
    assert np.array_equal(g(p[far]), (ball - drill)(p[far]))          # beyond the seam: the damaged solid
    assert np.allclose(g(p[inside]), np.minimum(fld(p[inside]), zone(p[inside])))
    # the surface moves monotonically from the ball's (r = 1) to the field's (r = 1.03):
    # rays from the centre at angles that cross the seam, their root found by bisection
    u = np.linspace(-0.5, 0.3, 161)             # along the line through the drill's axis
    phi = np.arctan2(0.2, 0.3)
    dirs = np.c_[u * np.cos(phi), u * np.sin(phi), np.sqrt(1 - u * u)]
    lo_r, hi_r = np.full(len(u), 0.9), np.full(len(u), 1.1)
    for _ in range(40):
        mid = 0.5 * (lo_r + hi_r)
        inside_mid = g(dirs * mid[:, None]) > 0
        lo_r, hi_r = np.where(inside_mid, mid, lo_r), np.where(inside_mid, hi_r, mid)
    sv = drill(dirs * lo_r[:, None])
    order = np.argsort(sv)
    r = lo_r[order]
    assert abs(r[0] - 1.0) < 1e-9 and abs(r[-1] - 1.03) < 1e-9
    assert np.all(np.diff(r) >= -1e-9) and np.max(np.diff(r)) < 0.01
    lo, hi = p[:400] - 0.05, p[:400] + 0.05
    a, b = g.interval(lo, hi)
    c = np.random.default_rng(3).uniform(lo, hi)
    assert np.all((a <= g(c)) & (g(c) <= b))
    with pytest.raises(ValueError, match="seam needs a region"):
        Grafted(ball - drill, fld, zone, None, seam=0.3)
