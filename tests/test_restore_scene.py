"""The [reconstruct] scene section and `volcsg restore`."""
import json

import pytest
from conftest import DRILLED_BALL_RESTORE

from volcsg.cli import main

SCENE = """
[scene]
name = "ball_restore"
[grid]
voxel_size = 0.08
[objects.ball]
type = "sphere"
radius = 1.0
""" + DRILLED_BALL_RESTORE + """methods = ["csrbf", "blend_ga"]
control_points = 10
population = 8
generations = 5
[output]
results = ["damaged"]
formats = ["ply"]
"""


def test_restore_scene_end_to_end(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text(SCENE)
    out = tmp_path / "out"
    assert main(["restore", str(f), "-o", str(out), "-q"]) == 0
    rep = json.loads((out / "report.json").read_text())
    assert set(rep["methods"]) == {"csrbf", "blend_ga"}
    for name, m in rep["methods"].items():
        assert m["method"] == name and m["valid"] is True and m["genus"] == 0 and m["problems"] == []
        assert 0 < m["hole_rms"] <= m["hole_max"]
        assert 0 < m["rim_angle_mean_deg"] <= m["rim_angle_max_deg"] < 90
        assert m["folds"] == m["folds_mesh"] + m["folds_map"] + m["folds_normal"]
        assert m["voxel_size"] == 0.08 and m["rims"] == 1 and m["seconds"] > 0
    csrbf, ga = rep["methods"]["csrbf"], rep["methods"]["blend_ga"]
    assert csrbf["hole_max"] < 0.05
    assert csrbf["fitness"] is None and csrbf["bending_energy"] is None and "synthetic_points" not in csrbf
    assert ga["bending_energy"] > 0 and ga["synthetic_points"] > 0 and ga["steps"] == 5
    assert len(ga["fitness"]) == 5 and len(ga["fitness"][0]["best"]) == 5
    assert ga["fitness_final"] <= ga["fitness_initial"]
    assert (out / "restored_blend_ga.ply").is_file() and (out / "restoration.png").is_file()
    assert rep["objects"]["restored_csrbf"]["role"] == "restored"
    assert "csrbf: hole max" in capsys.readouterr().out


@pytest.mark.parametrize("edit, key", [
    (("region = \"drill\"", "region = \"drll\""), "reconstruct.region"),
    (("methods = [\"csrbf\", \"blend_ga\"]", "methods = [\"magic\"]"), "reconstruct.methods"),
    (("control_points = 10", "control_points = 2"), "reconstruct.control_points"),
    (("generations = 5", "generations = 0"), "reconstruct.generations"),
    (("generations = 5", "generations = 5\nlambda = -1.0"), "reconstruct.lambda"),
    (("generations = 5", "generations = 5\noptimizer = \"annealing\""), "reconstruct.optimizer"),
    (("generations = 5", "generations = 5\nsteps = 0"), "reconstruct.steps"),
    (("generations = 5", "generations = 5\nm = 1"), "reconstruct.m"),
    (("generations = 5", "generations = 5\nfield_base = 5"), "reconstruct.field_base"),
    (("control_points = 10", "control_points = [[0.0, 0.0], [1.0, 0.0]]"), "reconstruct.control_points"),
    (("population = 8", "popsize = 8"), "reconstruct.popsize"),
    (("control_points = 10", "control_points = 900"), "more than the rim allows"),
])
def test_restore_scene_errors(tmp_path, capsys, edit, key):
    f = tmp_path / "s.toml"
    f.write_text(SCENE.replace(*edit))
    out = tmp_path / "out"
    assert main(["restore", str(f), "-o", str(out), "-q"]) == 2
    err = capsys.readouterr().err
    assert key in err and str(f) in err and "Traceback" not in err
    assert not out.exists() or not any(out.iterdir())


def test_restore_needs_the_section(tmp_path, capsys):
    f = tmp_path / "s.toml"
    f.write_text(SCENE.split("[reconstruct]")[0] + "[output]\nresults = [\"damaged\"]\n")
    assert main(["restore", str(f), "-o", str(tmp_path / "o"), "-q"]) == 2
    assert "needs a [reconstruct] section" in capsys.readouterr().err


def test_hemisphere_from_sections(tmp_path):
    from pathlib import Path
    scene = Path(__file__).parent.parent / "scenes" / "hemisphere.toml"
    out = tmp_path / "o"
    assert main(["run", str(scene), "-o", str(out), "-q"]) == 0
    rep = json.loads((out / "report.json").read_text())
    for m in ("naive_rbf", "csrbf"):
        assert rep["sections"][m]["valid"]
        assert 0 < rep["sections"][m]["max_error_relative"] < 0.1
