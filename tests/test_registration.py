"""The library model follows the patient (issue 22): the affine stage, the non-rigid
stage's residual, tolerances in the object's units, defects beyond a vertical drill."""
import json

import numpy as np
import pytest

import volcsg
from volcsg.cli import main
from volcsg.restoration.template import ALIGN_TOLERANCE, align, surface_points
from volcsg.shapes.models import molar_heights


def _part():
    """An ellipsoid with a bump off its axes: no symmetry a shear could stand in for."""
    return volcsg.union(volcsg.ellipsoid((1.0, 0.7, 0.5)), volcsg.sphere(0.3, center=(0.4, 0.2, 0.35)),
                        volcsg.sphere(0.22, center=(-0.5, -0.3, 0.2)))


def test_the_affine_stage_recovers_the_proportions():
    shape = _part()
    pts, nrm = surface_points(shape, 0.05)
    moved = shape.scale((1.04, 0.97, 1.0)).rotate((0, 0, 1), 3.0).translate((0.02, -0.01, 0.0))
    mp, mn = surface_points(moved, 0.05)
    al = align(pts, nrm, mp, mn, 0.05)          # model: the original; patient: the moved one
    st = al.stages
    assert st["affine"]["rms"] < 0.9 * st["similarity"]["rms"]     # both above the vertex-spacing floor
    lin = al.matrix[:3, :3]
    want = volcsg.sphere(1.0).scale((1.04, 0.97, 1.0)).rotate((0, 0, 1), 3.0).a
    assert np.allclose(lin, want, atol=0.01)
    assert sorted(al.stretch) == pytest.approx(sorted(np.array([1.04, 0.97, 1.0]) / np.cbrt(1.04 * 0.97)), abs=0.01)


def test_a_similarity_keeps_the_similarity():
    shape = _part()
    pts, nrm = surface_points(shape, 0.06)
    moved = shape.scale(1.03).rotate((0, 0, 1), 2.5)
    mp, mn = surface_points(moved, 0.06)
    al = align(pts, nrm, mp, mn, 0.06)
    assert np.allclose(al.stretch, 1.0, atol=0.005)


@pytest.mark.parametrize("h", [0.04, 0.08])
def test_acceptance_is_in_the_objects_units_not_voxels(h):
    """The same model is judged the same at every voxel size: the matching tolerance is a
    share of the extent, and the overlap comes out alike."""
    shape = _part()
    pts, nrm = surface_points(shape, h)
    moved = shape.scale((1.02, 0.99, 1.0)).translate((0.01, 0.0, 0.0))
    mp, mn = surface_points(moved, h)
    al = align(mp, mn, pts, nrm, h)
    extent = float(np.ptp(pts, axis=0).max())
    assert al.tolerance == pytest.approx(ALIGN_TOLERANCE * extent, rel=0.02)
    assert al.overlap > 0.95


def test_another_shape_is_refused_with_the_residual_that_decided():
    ball = volcsg.sphere(1.0)
    drill = volcsg.drill((0.3, 0.2, 2.0), (0, 0, -1), 0.6, 1.3)
    with pytest.raises(volcsg.TemplateError, match=r"after the affine stage only \d+% of it lies within"):
        volcsg.restore(ball - drill, drill, template=volcsg.box(1.7), method="blend", voxel_size=0.08)


def test_cusp_offsets_raise_one_cusp_smoothly():
    base, dx = molar_heights(resolution=81)
    up, _ = molar_heights(resolution=81, cusp_offsets=(0.3, 0.0, 0.0, 0.0))
    x = np.linspace(-5, 5, 81)
    i, j = np.argmin(abs(x - 0.40 * 4.0)), np.argmin(abs(x - 0.42 * 4.6))     # the mesio-buccal cusp
    assert up[i, j] - base[i, j] == pytest.approx(0.3, abs=0.02)
    assert np.abs(up[-i - 1, -j - 1] - base[-i - 1, -j - 1]) < 0.01            # the opposite cusp unchanged
    with pytest.raises(volcsg.ParameterError, match="cusp_offsets"):
        molar_heights(cusp_offsets=(0.1, 0.2))
    with pytest.raises(volcsg.ParameterError, match=r"cusp_offsets\[3\]"):
        molar_heights(cusp_offsets=(0.0, 0.0, 0.0, -5.0))


def test_a_plane_cut_is_filled_without_material_beside_the_object():
    """A fracture plane (an unbounded half-space) through a ball's cap: the fill stays on
    the object (the cavity core only under the rim)."""
    ball = volcsg.sphere(1.0)
    cut = volcsg.halfspace(point=(0.45, 0.0, 0.6), normal=(-0.6, 0.0, -0.8))    # faces the cap
    r = volcsg.restore(ball - cut, cut, method="csrbf", voxel_size=0.05, reference=ball)
    rep = r.report
    assert rep.valid and rep.rims == 1
    assert rep.hole_max < 0.1 and rep.hole_surface_rms < 0.03
    far = np.array([[1.3, 0.0, 0.3], [0.9, 0.0, 1.1]])                           # air beside the cap
    assert np.all(r.shape(far) < 0)


def test_registration_stages_are_reported():
    patient = _part()
    library = patient.scale((1.05, 0.97, 1.0)).rotate((0.3, 0.2, 1.0), 2.0).translate((0.02, -0.015, 0.01))
    drill = volcsg.drill((0.4, 0.2, 2.0), (0, 0, -1), 0.5, 1.5)
    rep = volcsg.restore(patient - drill, drill, template=library, method="blend", voxel_size=0.04,
                         reference=patient, control_points=12).report
    st = rep.template["alignment"]["stages"]
    assert set(st) == {"similarity", "affine", "nonrigid"}
    assert st["affine"]["rms"] < st["similarity"]["rms"]
    assert st["nonrigid"]["rms_after"] <= st["nonrigid"]["rms_before"]
    assert st["nonrigid"]["nodes"] > 20 and st["nonrigid"]["points"] > 50
    assert rep.valid and rep.folds == 0


@pytest.mark.parametrize("scene, region", [("molar_wall_defect", "drill"), ("molar_lost_cusp", "fracture"),
                                           ("molar_box_cavity", "box")])
def test_defect_scenes_load(scene, region):
    from pathlib import Path
    from volcsg.scene import load_scene
    sc = load_scene(Path(__file__).resolve().parent.parent / "scenes" / f"{scene}.toml")
    assert sc.reconstruct["template"] == "library" and sc.reconstruct["region"] == region
    tooth = sc.objects["patient"]
    rim_side = sc.objects[region]
    p = tooth.bounds
    assert tooth.bounded and np.all(np.isfinite(p[0]))
    # the defect removes material from the crown, but not all of it
    pts, _ = surface_points(tooth, 0.2)
    inside = rim_side(pts) > 0
    assert 0.01 < inside.mean() < 0.3


def test_wall_defect_scene_runs_end_to_end(tmp_path):
    from pathlib import Path
    text = (Path(__file__).resolve().parent.parent / "scenes" / "molar_wall_defect.toml").read_text()
    text = text.replace("resolution = 256", "resolution = 80").replace("generations = 40", "generations = 3")
    scene = tmp_path / "wall.toml"
    scene.write_text(text)
    out = tmp_path / "out"
    assert main(["run", str(scene), "-o", str(out), "-q"]) == 0
    rep = json.loads((out / "report.json").read_text())
    ga = rep["methods"]["blend_ga"]
    assert ga["valid"] and ga["folds"] == 0 and ga["template"]["ignored"] is False
    assert ga["hole_surface_rms"] < 0.5 * rep["methods"]["csrbf"]["hole_surface_rms"]


def test_restored_mesh_carries_its_distance_to_the_intact_surface(tmp_path):
    """The error shown where people look: the restored mesh's vertex quality is its
    signed distance to the reference, 0 where the surviving surface is kept, and a PLY
    carries it for MeshLab."""
    import pymeshlab
    ball = volcsg.sphere(1.0)
    drill = volcsg.drill((0.3, 0.2, 2.0), (0, 0, -1), 0.8, 1.5)
    r = volcsg.restore(ball - drill, drill, method="csrbf", voxel_size=0.05, reference=ball)
    q = r.mesh.quality
    v = r.mesh.vertices
    assert q.shape == (len(v),)
    exact = np.linalg.norm(v, axis=1) - 1.0              # the sphere's own signed distance
    hole = drill(v) > 0
    assert np.abs(q[hole] - exact[hole]).max() < 0.01
    assert np.abs(q[hole]).max() > 0.005                 # the CSRBF fill is not exact
    assert np.all(q[drill(v) < -0.5] == 0.0)
    r.mesh.save(tmp_path / "r.ply")
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(tmp_path / "r.ply"))
    assert np.allclose(ms.current_mesh().vertex_scalar_array(), q)
    with pytest.raises(volcsg.ParameterError, match="quality must be"):
        r.mesh.with_quality(q[:-1])


def test_an_open_mesh_is_closed_on_load(tmp_path):
    """A crown open at its margin (as library crowns and scans come): from_mesh(close=True)
    patches the hole and makes a level set; without it the open mesh is refused."""
    ball = volcsg.mesh(volcsg.sample(volcsg.sphere(1.0), 0.05))
    c = ball.vertices[ball.faces].mean(axis=1)
    open_mesh = volcsg.Mesh(ball.vertices, ball.faces[c[:, 2] > -0.7])
    path = tmp_path / "open.ply"
    open_mesh.save(path)
    with pytest.raises(volcsg.ParameterError, match="fill"):
        volcsg.from_mesh(path, voxel_size=0.05)
    shape = volcsg.from_mesh(path, voxel_size=0.05, close=True)
    assert shape(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -0.9]])).min() > 0     # inside, also where it was open
    vol = volcsg.validate(volcsg.mesh(volcsg.sample(shape, 0.05))).volume
    assert vol == pytest.approx(4 / 3 * np.pi, rel=0.03)


def test_the_optimiser_is_kept_only_where_it_is_no_rougher():
    ball = volcsg.sphere(1.0)
    drill = volcsg.drill((0.3, 0.2, 2.0), (0, 0, -1), 0.8, 1.5)
    rep = volcsg.restore(ball - drill, drill, method="blend_ga", voxel_size=0.05, generations=5).report
    g = rep.optimiser_guard
    assert set(g) == {"optimised", "initial", "kept"}
    assert g["kept"] == ("optimised" if g["optimised"] <= g["initial"] else "initial")
    # the guard measured what the report measures: the kept fill's roughness, on a mesh
    # made around the region only
    assert rep.roughness_deg["mean"] == pytest.approx(g[g["kept"]], rel=1e-9)
    assert rep.roughness_deg["mean"] <= max(g["optimised"], g["initial"])
    assert "optimiser_guard" in rep.to_dict()
    assert "optimiser_guard" not in volcsg.restore(ball - drill, drill, method="csrbf", voxel_size=0.08).report.to_dict()


@pytest.mark.parametrize("h", [0.1, 0.2])
def test_a_second_molar_is_accepted_at_every_voxel_size(h):
    """Another kind of molar (other cusps, fissures and walls, 8 % / 7 % / 5 % other
    proportions, turned): the similarity alone leaves much of it out of tolerance, the
    affine stage brings nearly all of it in, at either voxel size."""
    patient = volcsg.models.molar(resolution=81)
    second = (volcsg.models.molar(resolution=81, cusp_height=1.2, fissure_depth=1.2, wall_exponent=4.5)
              .scale((1.08, 0.93, 0.95)).rotate((0.1, 0.3, 1.0), 6.0, about=(0, 0, 3)))
    pts, nrm = surface_points(patient, h)
    mp, mn = surface_points(second, h)
    al = align(mp, mn, pts, nrm, h)
    assert al.stages["similarity"]["overlap"] < 0.9
    # (the RMS is to the nearest model vertex: its floor grows with the voxel)
    assert al.overlap > 0.97 and al.stages["affine"]["rms"] < 0.8 * al.stages["similarity"]["rms"]
