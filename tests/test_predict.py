"""Predicted error from hidden surviving surface, and method="auto" choosing by it."""
import json
import re

import numpy as np
import pytest
from conftest import DRILLED_BALL_RESTORE

import volcsg
from volcsg.cli import main
from volcsg.restoration.problem import held_out, problem

H = 0.08
BALL = volcsg.sphere(1.0)
DRILL = volcsg.drill((0.3, 0.2, 2.0), (0, 0, -1), 0.8, 1.5)


def test_the_band_is_hidden_from_the_same_samples():
    pb = problem(BALL - DRILL, DRILL, H, 2 * H)
    ho = held_out(pb)
    inner = ho.problem
    # the enlarged hole's surviving surface is the same mesh's, fewer points, a wider rim
    assert len(inner.points) < len(pb.points)
    assert {tuple(p) for p in inner.points[:200]} <= {tuple(p) for p in pb.points}
    assert inner.rims[0].radius > pb.rims[0].radius
    assert ho.width == pytest.approx(max(0.5 * pb.rims[0].radius, 4 * H))
    # the band is outside the original hole and inside the hidden one
    c = ho.truth.vertices[ho.truth.faces].mean(axis=1)
    assert np.all(DRILL(c) < -2 * H)
    assert np.any(ho.band(c) > 0)


def test_every_restoration_reports_its_predicted_error():
    r = volcsg.restore(BALL - DRILL, DRILL, method="csrbf", voxel_size=H, reference=BALL)
    pred = r.report.predicted_error
    assert pred["rms"] is not None and 0 < pred["rms"] <= pred["max"]
    # on a sphere the fill continues the surface: the prediction is small against the radius,
    # of the order of the true error
    assert pred["rms"] < 0.03 and r.report.hole_surface_rms < 0.03
    assert r.report.to_dict()["predicted_error"] == pred
    assert r.method == "csrbf" and r.report.components == 1


def test_without_prediction_the_report_says_nothing_of_it():
    r = volcsg.restore(BALL - DRILL, DRILL, method="csrbf", voxel_size=H, predict=False)
    assert r.report.predicted_error is None and "predicted_error" not in r.report.to_dict()


def test_auto_ranks_every_method_and_model_and_keeps_the_best():
    dented = BALL - volcsg.sphere(0.55).translate((0.3, 0.2, 0.95))     # a model with a dent where the hole is
    lines = []
    r = volcsg.restore(BALL - DRILL, DRILL, method="auto", voxel_size=H, reference=BALL, control_points=10,
                       population=8, generations=5, templates={"dented": dented, "ball": BALL}, log=lines.append)
    rank = {e["candidate"]: e for e in r.report.ranking}
    assert set(rank) == {"naive_rbf", "csrbf", "blend", "blend_ga", "blend_ga + dented", "blend_ga + ball"}
    err = {k: e["predicted_error"]["rms"] for k, e in rank.items()}
    # the model with the dent predicts worse than the CSRBF fill: not used, said with both figures
    assert err["blend_ga + dented"] > err["csrbf"]
    assert "predicted error" in rank["blend_ga + dented"]["not_used"]
    assert any("model 'dented' not used" in x and f"{err['csrbf']:.4g}" in x for x in lines)
    usable = {k: v for k, v in err.items() if "not_used" not in rank[k]}
    assert r.method == r.report.chosen == min(usable, key=usable.get)
    assert r.report.predicted_error == rank[r.method]["predicted_error"]
    assert r.report.valid and r.report.hole_surface_rms < 0.03


def test_a_single_method_takes_one_model():
    with pytest.raises(volcsg.ParameterError, match="one template"):
        volcsg.restore(BALL - DRILL, DRILL, method="blend", voxel_size=H, templates=[BALL, BALL.scale(1.01)])
    damaged = BALL - DRILL
    with pytest.raises(volcsg.ParameterError, match="template 1 is the damaged object"):
        volcsg.restore(damaged, DRILL, method="auto", voxel_size=H, templates=[damaged])
    with pytest.raises(volcsg.ParameterError, match="templates must be a list"):
        volcsg.restore(BALL - DRILL, DRILL, method="auto", voxel_size=H, templates=BALL)


SCENE = """
[scene]
name = "ball_auto"
[grid]
voxel_size = 0.08
[objects.ball]
type = "sphere"
radius = 1.0
[objects.model]
type = "sphere"
radius = 1.02
""" + DRILLED_BALL_RESTORE + """{methods}
templates = {templates}
control_points = 10
population = 8
generations = 5
[output]
results = ["damaged"]
formats = ["ply"]
"""


def test_restore_scene_chooses_by_prediction_by_default(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text(SCENE.format(methods="", templates='["model"]'))
    assert main(["restore", str(f), "-o", str(tmp_path / "out"), "-q"]) == 0
    out = capsys.readouterr().out
    assert "auto: chose " in out and "predicted error rms" in out
    rep = json.loads((tmp_path / "out" / "report.json").read_text())["methods"]["auto"]
    assert rep["chosen"] in {e["candidate"] for e in rep["ranking"]}
    assert (tmp_path / "out" / "restored_auto.ply").is_file()


@pytest.mark.parametrize("methods, templates, key", [
    ('methods = ["csrbf"]', '["model"]', "reconstruct.templates"),
    ("", '"model"', "reconstruct.templates"),
    ("", '["nothing"]', r"reconstruct.templates\[0\]"),
    ("", '["damaged"]', r"reconstruct.templates\[0\]"),
    ('methods = ["best"]', "[]", "reconstruct.methods"),
])
def test_bad_templates_and_methods_name_their_key(tmp_path, capsys, methods, templates, key):
    f = tmp_path / "s.toml"
    f.write_text(SCENE.format(methods=methods, templates=templates))
    assert main(["restore", str(f), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert re.search(key, err), err
    assert not (tmp_path / "out").exists()


def test_a_projection_without_a_gradient_leaves_the_point_and_warns_nothing():
    import warnings

    from volcsg.restoration.measures import angle_figures
    from volcsg.restoration.projection import project

    ball = volcsg.sphere(1.0)
    p = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]])      # the centre: no gradient there
    with warnings.catch_warnings():
        warnings.simplefilter("error")                     # no overflow, no invalid value
        x, _ = project(ball, p, 0.05)
    assert np.array_equal(x[0], p[0])                      # stays, where it was sent to infinity
    assert abs(np.linalg.norm(x[1]) - 1.0) < 1e-9          # the other lands on the sphere
    # a rim point with no normal on either side is left out of the rim's figures
    assert angle_figures(np.array([10.0, np.nan, 30.0])) == (30.0, 20.0)
    assert all(np.isnan(angle_figures(np.array([np.nan]))))
