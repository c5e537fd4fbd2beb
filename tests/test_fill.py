"""volcsg fill: messy meshes with holes, height maps with NaNs, bad inputs."""
import json
import subprocess
import sys

import numpy as np
import pytest

import volcsg
from volcsg.restoration.fill import FillError, FillReport, fill_elevation, fill_mesh, hole_stats
from volcsg.meshing.mesh import Mesh


@pytest.fixture(scope="module")
def holey_ball():
    m = volcsg.mesh(volcsg.sample(volcsg.sphere(1.0), 0.05))
    c = m.vertices[m.faces].mean(axis=1)
    return Mesh(m.vertices, m.faces[c[:, 2] < 0.7])


def test_holes_are_found_with_perimeters(holey_ball):
    holes = hole_stats(holey_ball)
    assert len(holes) == 1
    assert holes[0]["perimeter"] == pytest.approx(2 * np.pi * np.sqrt(1 - 0.7 ** 2), rel=0.05)


def test_fill_closes_the_hole_and_keeps_the_rest(holey_ball):
    out, field, rep = fill_mesh(holey_ball, voxel_size=0.05, samples=4000)
    assert isinstance(rep, FillReport) and rep.kind == "mesh"
    assert rep.ok and rep.method == "csrbf" and rep.voxel_size == 0.05 and rep.samples == 4000
    assert rep.holes_before["count"] == 1 and len(rep.holes_before["holes"]) == 1
    assert rep.holes_before["holes"][0]["perimeter"] == pytest.approx(2 * np.pi * np.sqrt(1 - 0.7 ** 2), rel=0.05)
    assert rep.holes_after == {"count": 0, "boundary_edges": 0}
    assert rep.repairs["vertices_in"] == len(holey_ball.vertices) and rep.repairs["faces_in"] == len(holey_ball.faces)
    d = rep.distance_away_from_holes
    assert d["hausdorff"] < 0.01 and 0 < d["mean"] <= d["rms"] <= d["hausdorff"]
    assert 0 < d["vertices"] < len(out.vertices)
    assert rep.validation["boundary_edges"] == 0 and rep.validation["genus"] == 0
    assert rep.fit is field.report and rep.fit["method"] == "csrbf" and rep.gap_warnings == []
    parts = ("repair", "fit", "sample_and_mesh", "validate_and_measure")
    assert rep.seconds["total"] == pytest.approx(sum(rep.seconds[k] for k in parts))
    r = np.linalg.norm(out.vertices, axis=1)
    assert np.abs(r - 1).max() < 0.06
    # report.json's keys, in order; the command line's files only once it sets them
    d = rep.to_dict()
    assert list(d) == ["ok", "method", "voxel_size", "repairs", "holes_before", "holes_after",
                       "distance_away_from_holes", "validation", "fit", "gap_warnings", "samples", "seconds"]
    assert d["holes_before"] is rep.holes_before and d["samples"] == 4000
    rep.input, rep.output = "in.stl", "out.ply"
    assert list(rep.to_dict())[-2:] == ["input", "output"] and rep.to_dict()["output"] == "out.ply"


def test_messy_mesh_is_repaired_then_filled(holey_ball):
    # duplicated vertices (every face its own), some faces flipped, a second component
    v = holey_ball.vertices[holey_ball.faces].reshape(-1, 3)
    f = np.arange(len(v)).reshape(-1, 3)
    f[::7] = f[::7, ::-1]
    small = volcsg.mesh(volcsg.sample(volcsg.sphere(0.3, (2.5, 0, 0)), 0.05))
    messy = Mesh(np.vstack([v, small.vertices]), np.vstack([f, small.faces + len(v)]))
    out, _, rep = fill_mesh(messy, voxel_size=0.05, samples=5000)
    assert rep.repairs["vertices_in"] == len(messy.vertices) and rep.repairs["faces_in"] == len(messy.faces)
    used = len(np.unique(holey_ball.faces))                  # the ball's vertices that faces use
    assert rep.repairs["vertices_out"] == used + len(small.vertices)   # duplicates merged, nothing lost
    assert rep.repairs["faces_out"] == len(messy.faces)
    assert rep.holes_before["count"] == 1 and rep.samples == 5000
    assert rep.ok and rep.validation["components"] == 2 and rep.holes_after == {"count": 0, "boundary_edges": 0}


def test_fill_errors():
    with pytest.raises(FillError, match="1 triangle"):
        fill_mesh(Mesh(np.eye(3), [[0, 1, 2]]))
    line = np.column_stack([np.linspace(0, 1, 6), np.zeros(6), np.zeros(6)])
    with pytest.raises(FillError, match="collinear"):
        fill_mesh(Mesh(line, [[0, 1, 2], [2, 3, 4], [3, 4, 5]]))
    flat = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float)
    with pytest.raises(FillError, match="flat"):
        fill_mesh(Mesh(flat, [[0, 1, 2], [1, 3, 2]]))


def test_elevation_nan_region_is_filled_smoothly():
    x = np.linspace(-1, 1, 61)
    X, Y = np.meshgrid(x, x)
    H = 1 + 0.3 * np.cos(np.pi * X / 2) * np.cos(np.pi * Y / 2)
    holes = H.copy()
    holes[(X - 0.2) ** 2 + Y ** 2 < 0.16] = np.nan
    filled, info = fill_elevation(holes, x[1] - x[0])
    assert info["filled_cells"] == np.isnan(holes).sum() > 100
    assert info["fit"]["method"] == "csrbf" and info["fit"]["points"] == np.isfinite(holes).sum()
    assert fill_elevation(H, x[1] - x[0])[1] == {"filled_cells": 0}
    assert np.abs(filled - H)[np.isnan(holes)].max() < 0.01
    assert np.array_equal(filled[~np.isnan(holes)], H[~np.isnan(holes)])
    with pytest.raises(FillError, match="no finite value"):
        fill_elevation(np.full((8, 8), np.nan), 0.1)


def cli(*args):
    return subprocess.run([sys.executable, "-m", "volcsg.cli", *map(str, args)], capture_output=True,
                          text=True, timeout=600)


def test_cli_fill_mesh_and_height_map(tmp_path, holey_ball):
    holey_ball.save(tmp_path / "holey.stl")
    r = cli("fill", tmp_path / "holey.stl", "-o", tmp_path / "out" / "ball.ply", "--voxel-size", "0.05",
            "--samples", "4000", "-q")
    assert r.returncode == 0, r.stderr
    out = tmp_path / "out" / "ball.ply"
    assert r.stdout.splitlines()[0] == f"{out}: valid; holes before 1, after 0"
    assert r.stdout.splitlines()[-1] == f"report: {tmp_path / 'out' / 'report.json'}"
    rep = json.loads((tmp_path / "out" / "report.json").read_text())
    assert list(rep) == ["ok", "method", "voxel_size", "repairs", "holes_before", "holes_after",
                         "distance_away_from_holes", "validation", "fit", "gap_warnings", "samples", "seconds",
                         "input", "output"]
    assert rep["ok"] and rep["method"] == "csrbf" and rep["voxel_size"] == 0.05 and rep["samples"] == 4000
    assert rep["holes_before"]["count"] == 1 and rep["holes_after"] == {"count": 0, "boundary_edges": 0}
    assert rep["input"] == str(tmp_path / "holey.stl") and rep["output"] == str(out)
    assert volcsg.validate(volcsg.load_mesh(out)).ok
    x = np.linspace(-1, 1, 41)
    X, Y = np.meshgrid(x, x)
    H = 1 + 0.3 * np.cos(np.pi * X / 2) * np.cos(np.pi * Y / 2)
    H[X ** 2 + Y ** 2 < 0.1] = np.nan
    np.save(tmp_path / "map.npy", H)
    r = cli("fill", tmp_path / "map.npy", "--spacing", 0.05, "--base", 0.1, "-o", tmp_path / "m" / "map.ply", "-q")
    assert r.returncode == 0, r.stderr
    nan = int(np.isnan(H).sum())
    assert r.stdout.splitlines()[0] == f"{tmp_path / 'm' / 'map.ply'}: valid; {nan} NaN cells filled, holes after 0"
    filled = np.load(tmp_path / "m" / "map.heights.npy")
    assert np.isfinite(filled).all() and np.array_equal(filled[~np.isnan(H)], H[~np.isnan(H)])
    rep = json.loads((tmp_path / "m" / "report.json").read_text())
    assert list(rep) == ["ok", "voxel_size", "nan_cells", "filled_cells", "fit", "holes_after", "validation",
                         "seconds", "input", "output", "heights_file"]
    assert rep["ok"] and rep["nan_cells"] == rep["filled_cells"] == nan
    assert rep["holes_after"] == {"count": 0, "boundary_edges": 0} and rep["fit"]["method"] == "csrbf"
    assert rep["heights_file"] == str(tmp_path / "m" / "map.heights.npy")


@pytest.mark.parametrize("name, content, match", [
    ("empty.stl", b"", "file is empty"),
    ("one.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "1 triangle"),
    ("line.off", b"OFF\n4 2 0\n0 0 0\n1 0 0\n2 0 0\n3 0 0\n3 0 1 2\n3 1 2 3\n", "collinear"),
    ("nan.obj", b"v 0 0 0\nv nan 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 3 4\nf 1 4 2\nf 2 4 3\n", "non-finite|NaN"),
])
def test_cli_fill_bad_inputs_exit_two(tmp_path, name, content, match):
    (tmp_path / name).write_bytes(content)
    r = cli("fill", tmp_path / name, "-o", tmp_path / "o.ply", "-q")
    assert r.returncode == 2, r.stdout + r.stderr
    assert "Traceback" not in r.stderr
    import re
    assert re.search(match, r.stderr), r.stderr
    assert not (tmp_path / "o.ply").exists()


def test_cli_fill_height_map_needs_spacing(tmp_path):
    np.save(tmp_path / "m.npy", np.ones((8, 8)))
    r = cli("fill", tmp_path / "m.npy", "-o", tmp_path / "o.ply")
    assert r.returncode == 2 and "needs --spacing" in r.stderr
