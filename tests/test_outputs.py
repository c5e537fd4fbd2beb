"""Outputs as one set: the overwrite guard over every planned file, stale temporaries
and staging folders of killed runs cleaned, report.json moved last (the manifest)."""
import os
import subprocess

import pytest

import volcsg
from volcsg.errors import SceneError
from volcsg.io.atomic import atomic_path, clean_stale
from volcsg.scene import load_scene, run_scene

SCENE = """
[scene]
name = "proj"
[grid]
voxel_size = 0.1
[objects.ball]
type = "sphere"
radius = 1.0
[output]
results = ["ball"]
formats = ["{fmt}"]
vdb = false
preview = false
"""


def _dead_pid():
    p = subprocess.Popen(["true"])
    p.wait()
    return p.pid


def test_the_project_layer_meshes_are_in_the_overwrite_guard(tmp_path):
    # formats without ply: the MeshLab project writes proj.ball.ply itself
    scene = tmp_path / "proj.ball.ply"
    scene.write_text(SCENE.format(fmt="stl"))
    with pytest.raises(SceneError, match="would overwrite the input file"):
        run_scene(load_scene(scene), tmp_path)
    assert scene.read_text().startswith("\n[scene]")          # the input is untouched


def test_an_output_on_a_folder_is_refused(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text(SCENE.format(fmt="ply"))
    out = tmp_path / "out"
    (out / "ball.ply").mkdir(parents=True)
    with pytest.raises(SceneError, match="replace the folder"):
        run_scene(load_scene(scene), out)


def test_stale_staging_and_temporaries_of_killed_runs_are_removed(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text(SCENE.format(fmt="ply"))
    out = tmp_path / "out"
    out.mkdir()
    dead = _dead_pid()
    (out / f".staging-{dead}").mkdir()
    (out / f".staging-{dead}" / "ball.ply").write_bytes(b"partial")
    (out / f".ball.volcsg-{dead}.x1y2.ply").write_bytes(b"")
    mine = out / f".staging-{os.getpid() + 0}-keep"           # not ours by name: left alone
    mine.mkdir()
    run_scene(load_scene(scene), out)
    left = sorted(os.listdir(out))
    assert f".staging-{dead}" not in left and f".ball.volcsg-{dead}.x1y2.ply" not in left
    assert mine.name in left and "report.json" in left and "ball.ply" in left


def test_clean_stale_keeps_the_temporaries_of_live_processes(tmp_path):
    live = tmp_path / f".a.volcsg-{os.getpid()}.zz.ply"
    live.write_bytes(b"")
    dead = tmp_path / f".a.volcsg-{_dead_pid()}.zz.ply"
    dead.write_bytes(b"")
    assert clean_stale(tmp_path) == [dead.name]
    assert live.exists() and not dead.exists()


def test_temporaries_carry_the_process_id_and_vanish_on_failure(tmp_path):
    target = tmp_path / "m.ply"
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            assert f".volcsg-{os.getpid()}." in os.path.basename(tmp)
            raise RuntimeError("boom")
    assert os.listdir(tmp_path) == []


def test_report_json_moves_last_and_the_old_one_goes_first(tmp_path, monkeypatch):
    scene = tmp_path / "s.toml"
    scene.write_text(SCENE.format(fmt="ply"))
    out = tmp_path / "out"
    run_scene(load_scene(scene), out)
    assert (out / "report.json").exists()
    real = os.replace
    moved = []

    def failing(src, dst):
        if os.path.dirname(os.path.abspath(dst)) == str(out) and ".staging-" in str(src):
            moved.append(os.path.basename(dst))              # a move out of the staging folder
            if len(moved) == 2:                              # killed after the first file
                raise OSError("disk gone")
        return real(src, dst)
    monkeypatch.setattr(os, "replace", failing)
    with pytest.raises(OSError):
        run_scene(load_scene(scene), out)
    monkeypatch.setattr(os, "replace", real)
    assert not (out / "report.json").exists()               # the set is marked incomplete
    assert "report.json" not in moved[:1]
    assert not [n for n in os.listdir(out) if n.startswith(".staging-")]
    volcsg.load_mesh(out / "ball.ply")                       # what moved is whole


def test_fill_refuses_to_write_its_filled_heights_over_the_input(tmp_path, capsys):
    import numpy as np
    from volcsg.cli import main

    heights = np.full((20, 20), 1.0)
    heights[8:12, 8:12] = np.nan
    src = tmp_path / "map.heights.npy"
    np.save(src, heights)
    before = src.read_bytes()
    assert main(["fill", str(src), "-o", str(tmp_path / "map.ply"), "--spacing", "0.1", "-q"]) == 2
    assert "refusing to overwrite the input" in capsys.readouterr().err
    assert src.read_bytes() == before and not (tmp_path / "map.ply").exists()
