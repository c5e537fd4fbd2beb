"""volcsg fill: messy meshes with holes, height maps with NaNs, bad inputs."""
import json
import subprocess
import sys

import numpy as np
import pytest
from scipy.spatial import cKDTree

import volcsg
from volcsg.errors import ParameterError
from volcsg.restoration.fill import FillError, FillReport, fill_elevation, fill_mesh, hole_stats
from volcsg.restoration.holes import compact
from volcsg.meshing.topology import boundary_loops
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


MESH_KEYS = ["ok", "mode", "method", "voxel_size", "max_hole", "repairs", "components", "holes_before",
             "holes_after", "genus", "holes", "distance_away_from_holes", "validation", "fit", "gap_warnings",
             "samples", "seconds"]


def triangles(mesh):
    """The set of a mesh's triangles as sorted tuples of vertex coordinates."""
    t = np.round(mesh.vertices[mesh.faces], 9)
    return {tuple(sorted(map(tuple, tri))) for tri in t}


def cut(shape, h, keep):
    """``shape`` meshed at voxel ``h`` without the faces whose centres fail ``keep``."""
    m = volcsg.mesh(volcsg.sample(shape, h))
    c = m.vertices[m.faces].mean(axis=1)
    return compact(m.vertices, m.faces[keep(c)])


def test_fill_patches_the_hole_and_keeps_the_input(holey_ball):
    out, field, rep = fill_mesh(holey_ball, voxel_size=0.05, samples=4000)
    assert isinstance(rep, FillReport) and rep.kind == "mesh"
    assert rep.ok and rep.mode == "patch" and rep.method == "csrbf" and rep.voxel_size == 0.05
    assert rep.samples == 4000 and rep.max_hole is None
    assert rep.holes_before == {"count": 1, "boundary_edges": len(boundary_loops(holey_ball)[0])}
    assert rep.holes_after == {"count": 0, "boundary_edges": 0}
    assert rep.repairs["vertices_in"] == len(holey_ball.vertices) and rep.repairs["faces_in"] == len(holey_ball.faces)
    # every input triangle is in the output, untouched (but the ears sticking into the
    # hole); away from the hole nothing moved
    assert len(triangles(holey_ball) - triangles(out)) == rep.repairs["rim_ears_removed"] < 10
    assert len(out.faces) > len(holey_ball.faces)
    d = rep.distance_away_from_holes
    assert d["hausdorff"] < 1e-12 and 0 < d["vertices"] < len(out.vertices)
    assert rep.validation["boundary_edges"] == 0 and rep.validation["genus"] == 0
    assert rep.genus == {"before": 0, "after": 0}
    (hole,) = rep.holes
    assert hole["perimeter"] == pytest.approx(2 * np.pi * np.sqrt(1 - 0.7 ** 2), rel=0.05)
    assert hole["before"] == "open" and hole["after"] == "filled" and hole["left_open"] is None
    assert hole["patch"] == "rbf" and hole["refused"] is None
    assert hole["patch_area"] == pytest.approx(2 * np.pi * (1 - 0.7), rel=0.05)    # the spherical cap
    assert hole["rim_distance_max"] == 0.0 and hole["rim_angle_max_deg"] < 15
    assert hole["patch_faces"] == len(out.faces) - len(holey_ball.faces)
    assert rep.fit is field.report and rep.fit["method"] == "csrbf" and rep.gap_warnings == []
    parts = ("repair", "fit", "patch", "validate_and_measure")
    assert rep.seconds["total"] == pytest.approx(sum(rep.seconds[k] for k in parts))
    r = np.linalg.norm(out.vertices, axis=1)
    # the patch lies on the sphere, within a voxel everywhere and a fifth of one on
    # average: the field's reach across the 0.7-radius hole from 4 000 random samples
    # varies with them (seeds 0-9: patch max 0.009-0.045, mean 0.002-0.014 on
    # scikit-image's triangles; 0.013-0.049 and 0.003-0.014 on ours, the maxima 0.032
    # on average against 0.026; 0.02 held at seed 0 on scikit-image's triangles only)
    kept = {tuple(p) for p in holey_ball.vertices}
    patch = np.array([tuple(p) not in kept for p in out.vertices])
    assert np.abs(r - 1).max() < 0.05 and np.abs(r[patch] - 1).mean() < 0.01
    # report.json's keys, in order; the command line's files only once it sets them
    d = rep.to_dict()
    assert list(d) == MESH_KEYS
    assert d["holes"] is rep.holes and d["samples"] == 4000
    rep.input, rep.output = "in.stl", "out.ply"
    assert list(rep.to_dict())[-2:] == ["input", "output"] and rep.to_dict()["output"] == "out.ply"


def test_remesh_mode_remakes_the_whole_surface(holey_ball):
    out, field, rep = fill_mesh(holey_ball, voxel_size=0.05, samples=4000, mode="remesh")
    assert rep.ok and rep.mode == "remesh" and rep.holes_after == {"count": 0, "boundary_edges": 0}
    assert not triangles(holey_ball) & triangles(out)            # nothing of the input is kept
    d = rep.distance_away_from_holes
    assert 0 < d["hausdorff"] < 0.01 and 0 < d["mean"] <= d["rms"] <= d["hausdorff"]
    (hole,) = rep.holes
    assert hole["patch"] == "remesh" and hole["after"] == "filled" and 0 < hole["rim_distance_max"] < 0.01
    assert hole["patch_area"] == pytest.approx(2 * np.pi * (1 - 0.7), rel=0.25)
    assert rep.components["output"]["dropped_count"] == 0 and "sample_and_mesh" in rep.seconds
    with pytest.raises(ParameterError, match="max_hole applies to mode='patch' only"):
        fill_mesh(holey_ball, mode="remesh", max_hole=100)


def test_a_figure_keeps_its_genus_loses_its_specks_and_caps_its_tube():
    # a body with a hole, a thin open tube pushed into it (a limb of a scan: its own
    # component) and a speck; the whole-surface remesh made handles, a ball on the
    # tube's tip and kept the speck
    h, rad, end = 0.05, 0.12, 2.0
    body = cut(volcsg.sphere(1.0), h, lambda c: c[:, 2] < 0.75)
    tube = cut(volcsg.cylinder(rad, 1.4, center=(1.5, 0, 0), axis=(1, 0, 0)), h, lambda c: c[:, 0] < end)
    speck = volcsg.mesh(volcsg.sample(volcsg.sphere(0.04, (0, 0, 1.6)), h))
    parts = [body, tube, speck]
    offsets = np.cumsum([0] + [len(p.vertices) for p in parts])
    fig = Mesh(np.vstack([p.vertices for p in parts]), np.vstack([p.faces + o for p, o in zip(parts, offsets)]))
    out, field, rep = fill_mesh(fig, voxel_size=h)
    assert rep.ok and rep.validation["components"] == 2 and rep.holes_after["count"] == 0
    assert rep.components["input"] == 3 and rep.components["kept"] == 2 and rep.components["dropped_count"] == 1
    assert rep.components["dropped_faces"] == len(speck.faces) < 32
    assert rep.components["dropped"][0]["centre"] == pytest.approx([0, 0, 1.6], abs=0.01)
    assert rep.genus == {"before": 0, "after": 0}
    assert len((triangles(body) | triangles(tube)) - triangles(out)) == rep.repairs["rim_ears_removed"]
    assert rep.distance_away_from_holes["hausdorff"] < 1e-12
    assert [x["after"] for x in rep.holes] == ["filled", "filled"] and rep.fit["count"] == 2
    tip = out.vertices[out.vertices[:, 0] > end - 0.1]
    assert tip[:, 0].max() < end + 1.1 * rad                       # a cap, no ball
    assert np.hypot(tip[:, 1], tip[:, 2]).max() < 1.02 * rad


def test_a_staircase_rim_is_patched_without_folds():
    # the benchmark's torus: faces cut by their centres leave a jagged rim, where new
    # vertices can land beyond a step and fold a sliver over the input (178 degrees
    # before the rim's edges were flipped)
    h = 0.02
    torus = cut(volcsg.torus(1.0, 0.35), h, lambda c: ~((np.abs(np.arctan2(c[:, 1], c[:, 0])) < np.radians(35))
                                                       & (np.hypot(c[:, 0], c[:, 1]) > 1.0)))
    out, _, rep = fill_mesh(torus, voxel_size=h)
    (hole,) = rep.holes
    assert rep.ok and rep.genus == {"before": 1, "after": 1} and hole["patch"] == "rbf"
    assert hole["rim_angle_max_deg"] < 100 and hole["rim_angle_mean_deg"] < 10
    new = out.vertices[cKDTree(torus.vertices).query(out.vertices)[0] > 1e-12]        # the patch's own
    assert len(new) > 1000
    r = np.hypot(np.hypot(new[:, 0], new[:, 1]) - 1.0, new[:, 2])
    assert np.abs(r - 0.35).max() < 0.06                  # the benchmark's hole max: 0.051


def test_a_hole_in_a_flat_face_is_filled_flat():
    h = 0.05
    box = cut(volcsg.box([1.6, 1.2, 1.0]), h, lambda c: ~((np.abs(c[:, 0]) < 0.4) & (np.abs(c[:, 1]) < 0.3)
                                                           & (c[:, 2] > 0.45)))
    out, _, rep = fill_mesh(box, voxel_size=h)
    (hole,) = rep.holes
    assert rep.ok and hole["patch"] == "faired" and "flat" in hole["refused"]
    new = out.vertices[len(box.vertices):]
    # on the face's own plane (which marching cubes nudges by up to 1e-3 voxel)
    assert len(new) > 50 and np.abs(new[:, 2] - 0.5).max() < 1e-3 * h and hole["rim_angle_max_deg"] < 1
    assert hole["patch_area"] == pytest.approx(0.8 * 0.6, rel=0.1)


def test_max_hole_leaves_large_openings_and_the_torus_keeps_its_genus():
    h = 0.05
    ang = lambda c: np.arctan2(c[:, 1], c[:, 0])
    torus = cut(volcsg.torus(1.0, 0.35), h, lambda c: ~((np.abs(ang(c)) < 0.5) & (c[:, 2] > 0.1))
                & ~((np.abs(ang(c) - 2.5) < 0.15) & (c[:, 2] > 0.2)))
    assert sorted(map(len, boundary_loops(torus))) == [58, 114]
    out, _, rep = fill_mesh(torus, voxel_size=h, max_hole=75)      # (ears trimmed: 49 and 96 edges)
    assert not rep.ok and rep.max_hole == 75
    big, small = rep.holes
    assert big["edges"] > 75 >= small["edges"] and big["edges"] + small["edges"] == rep.holes_before["boundary_edges"]
    assert rep.holes_before["count"] == 2 and rep.holes_after == {"count": 1, "boundary_edges": big["edges"]}
    assert big["after"] == "open" and big["patch"] is None
    assert big["left_open"] == f"larger than max_hole ({big['edges']} edges > 75)"
    assert small["after"] == "filled" and small["patch"] == "rbf"
    assert any("boundary edges" in p for p in rep.validation["problems"])
    out, _, rep = fill_mesh(torus, voxel_size=h)
    assert rep.ok and rep.validation["genus"] == 1 and rep.genus == {"before": 1, "after": 1}
    assert len(triangles(torus) - triangles(out)) == rep.repairs["rim_ears_removed"] > 0
    assert rep.holes_after["count"] == 0 and max(x["rim_angle_max_deg"] for x in rep.holes) < 30
    r = np.hypot(np.hypot(out.vertices[:, 0], out.vertices[:, 1]) - 1.0, out.vertices[:, 2])
    assert np.abs(r - 0.35).max() < 0.03                  # the patches lie on the torus (0.6 voxel)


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
    assert rep.holes_before["count"] == 1 and rep.samples == 5000    # only the ball has a hole: fitted alone
    assert rep.ok and rep.validation["components"] == 2 and rep.holes_after == {"count": 0, "boundary_edges": 0}
    assert rep.components["dropped_count"] == 0 and rep.genus == {"before": 0, "after": 0}
    assert triangles(small) <= triangles(out)


def test_fill_errors():
    with pytest.raises(FillError, match="1 triangle"):
        fill_mesh(Mesh(np.eye(3), [[0, 1, 2]]))
    line = np.column_stack([np.linspace(0, 1, 6), np.zeros(6), np.zeros(6)])
    with pytest.raises(FillError, match="collinear"):
        fill_mesh(Mesh(line, [[0, 1, 2], [2, 3, 4], [3, 4, 5]]))
    flat = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float)
    with pytest.raises(FillError, match="flat"):
        fill_mesh(Mesh(flat, [[0, 1, 2], [1, 3, 2]]))
    tet = Mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    with pytest.raises(ParameterError, match="mode must be 'patch' or 'remesh', got 'smooth'"):
        fill_mesh(tet, mode="smooth")
    with pytest.raises(ParameterError, match="max_hole must be a whole number of boundary edges, at least 3, got 2"):
        fill_mesh(tet, max_hole=2)
    with pytest.raises(ParameterError, match="max_hole .* got 10.5"):
        fill_mesh(tet, max_hole=10.5)
    with pytest.raises(ParameterError, match="min_faces must be a whole number of faces, at least 1, got 0"):
        fill_mesh(tet, min_faces=0)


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
    assert r.stdout.splitlines()[:2] == [f"{out}: valid; holes before 1, after 0", "  genus before 0, after 0"]
    assert r.stdout.splitlines()[-1] == f"report: {tmp_path / 'out' / 'report.json'}"
    rep = json.loads((tmp_path / "out" / "report.json").read_text())
    assert list(rep) == MESH_KEYS + ["input", "output"]
    assert rep["ok"] and rep["mode"] == "patch" and rep["method"] == "csrbf" and rep["voxel_size"] == 0.05
    assert rep["samples"] == 4000 and rep["holes"][0]["after"] == "filled" and rep["holes"][0]["patch_area"] > 1.5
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


def test_cli_fill_max_hole_specks_and_remesh(tmp_path, holey_ball):
    speck = volcsg.mesh(volcsg.sample(volcsg.sphere(0.04, (0, 0, -1.5)), 0.05))
    m = Mesh(np.vstack([holey_ball.vertices, speck.vertices]),
             np.vstack([holey_ball.faces, speck.faces + len(holey_ball.vertices)]))
    m.save(tmp_path / "in.ply")
    edges = len(boundary_loops(holey_ball)[0])
    r = cli("fill", tmp_path / "in.ply", "-o", tmp_path / "open.ply", "--voxel-size", "0.05", "--max-hole", 20, "-q")
    assert r.returncode == 1, r.stderr                    # written, but not watertight: the hole is left
    lines = r.stdout.splitlines()
    assert lines[0].startswith(f"{tmp_path / 'open.ply'}: INVALID ({edges} boundary edges (holes)")
    assert lines[0].endswith("holes before 1, after 1")
    assert lines[1] == f"  left open: 1 hole(s), the largest {edges} edges: larger than max_hole ({edges} edges > 20)"
    assert lines[2] == f"  dropped 1 speck(s) of the input ({len(speck.faces)} faces, under 32 faces each)"
    rep = json.loads((tmp_path / "report.json").read_text())
    assert not rep["ok"] and rep["max_hole"] == 20 and rep["holes"][0]["left_open"].startswith("larger than")
    assert rep["fit"] is None and rep["samples"] is None and rep["components"]["dropped_count"] == 1
    assert volcsg.load_mesh(tmp_path / "open.ply").faces.shape[0] == len(holey_ball.faces)
    r = cli("fill", tmp_path / "in.ply", "-o", tmp_path / "r" / "ball.ply", "--voxel-size", "0.05", "--mode", "remesh",
            "--min-faces", 1, "--samples", 3000, "-q")
    assert r.returncode == 0, r.stderr
    rep = json.loads((tmp_path / "r" / "report.json").read_text())
    assert rep["mode"] == "remesh" and rep["components"]["dropped_count"] == 0 and rep["validation"]["components"] == 2
    for args, msg in [(("--max-hole", 2), "argument --max-hole: must be a whole number from 3 to"),
                      (("--min-faces", "x"), "argument --min-faces: must be a whole number from 1 to"),
                      (("--mode", "smooth"), "argument --mode: invalid choice: 'smooth'"),
                      (("--mode", "remesh", "--max-hole", 50), "--max-hole applies to --mode patch only")]:
        r = cli("fill", tmp_path / "in.ply", "-o", tmp_path / "bad.ply", *args, "-q")
        assert r.returncode == 2 and msg in r.stderr and len(r.stderr.splitlines()) == 1, r.stderr
        assert not (tmp_path / "bad.ply").exists()


def test_cli_fill_height_map_needs_spacing(tmp_path):
    np.save(tmp_path / "m.npy", np.ones((8, 8)))
    r = cli("fill", tmp_path / "m.npy", "-o", tmp_path / "o.ply")
    assert r.returncode == 2 and "needs --spacing" in r.stderr



def test_holes_whose_patch_needs_no_new_vertex_close():
    """An icosphere less its first six faces (holes that touch; after the repair one of
    them is closed by a triangle of its rim's vertices, nothing to project onto the field)
    crashed the projection with a reduction over no points (found by a hostile review)."""
    import trimesh
    ico = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    out, _, rep = fill_mesh(Mesh(np.asarray(ico.vertices), np.asarray(ico.faces)[6:]))
    assert rep.ok and len(boundary_loops(out)) == 0 and rep.genus["after"] == 0


def test_a_flat_hole_is_patched_without_fitting_a_field():
    # a box with a square hole in its top face: the patch is the flat faired one, so no
    # field is fitted (it was 3.7 s of a 3.7 s fill, for a field the patch did not use)
    import trimesh

    t = trimesh.creation.box(extents=(2, 2, 1)).subdivide().subdivide().subdivide()
    c = t.vertices[t.faces].mean(axis=1)
    hole = (c[:, 2] > 0.49) & (np.abs(c[:, 0]) < 0.4) & (np.abs(c[:, 1]) < 0.4)
    out, field, rep = fill_mesh(volcsg.Mesh(t.vertices, t.faces[~hole]))
    assert rep.ok and field is None and rep.fit is None and rep.samples is None
    assert [h["patch"] for h in rep.holes] == ["faired"] and "flat" in rep.holes[0]["refused"]
    assert volcsg.validate(out).volume == pytest.approx(4.0, rel=1e-9)
    # a box with the same hole and a ball-shaped one in another part: only that part is fitted
    ball = volcsg.mesh(volcsg.sample(volcsg.sphere(0.5).translate((3, 0, 0)), 0.1))
    bc = ball.vertices[ball.faces].mean(axis=1)
    both = volcsg.Mesh(np.vstack([t.vertices, ball.vertices]),
                       np.vstack([t.faces[~hole], ball.faces[bc[:, 2] < 0.35] + len(t.vertices)]))
    out, field, rep = fill_mesh(both)
    assert rep.ok and field is not None and sorted(h["patch"] for h in rep.holes) == ["faired", "rbf"]
