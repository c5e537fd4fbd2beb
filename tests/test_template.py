"""Restoring from a model (restore(template=...)): alignment, the warp, the graft, errors."""
import json

import numpy as np
import pytest

import volcsg
from volcsg.cli import main
from volcsg.restoration.template import align, surface_points

H = 0.05


def _bumped(r_bump=0.45, height=0.75):
    """A ball with a round bump on top: the bump is what the drill removes."""
    return volcsg.union(volcsg.sphere(1.0), volcsg.sphere(r_bump, center=(0.25, 0.1, height)))


@pytest.fixture(scope="module")
def case():
    patient = _bumped()
    library = _bumped(0.42, 0.78).scale(1.02).rotate((0.3, 0.2, 1.0), 2.0).translate((0.02, -0.015, 0.01))
    drill = volcsg.drill((0.25, 0.1, 2.0), (0, 0, -1), 0.7, 1.4)
    runs = {m: volcsg.restore(patient - drill, drill, template=library, method=m, voxel_size=H,
                              reference=patient, generations=30, seed=1)
            for m in ("csrbf", "blend", "blend_ga")}
    return patient, library, drill, runs


def test_alignment_undoes_the_misplacement(case):
    patient, library, drill, runs = case
    al = runs["blend"].report.template["alignment"]
    assert al["scale"] == pytest.approx(1 / 1.02, abs=0.02)
    assert al["angle_deg"] < 4.0
    assert al["overlap"] > 0.9 and al["rms"] < H


def test_template_fill_is_valid_and_beats_the_field(case):
    patient, library, drill, runs = case
    for m in ("blend", "blend_ga"):
        rep = runs[m].report
        assert rep.valid and rep.genus == 0 and rep.folds == 0
        assert rep.template["ignored"] is False
        # the model brings back the lost bump: well under the CSRBF fill's error
        assert rep.hole_surface_rms < 0.5 * runs["csrbf"].report.hole_surface_rms
        assert rep.hole_surface_rms < H
        assert abs(rep.top_error) < 2 * H
        assert rep.roughness_deg["mean"] < 3 * rep.roughness_reference_deg["mean"] + 1.0


def test_the_surviving_surface_is_kept_exactly(case):
    patient, library, drill, runs = case
    p = np.array([[0.0, -0.9, 0.2], [-0.7, 0.3, -0.4]])
    assert np.allclose(runs["blend"].shape(p), (patient - drill)(p))


def test_field_methods_say_they_ignore_the_template(case):
    rep = case[3]["csrbf"].report
    assert rep.template["ignored"] is True and "only blend and blend_ga" in rep.template["reason"]


def test_optimiser_lowers_the_template_fitness_and_tracks_quality(case):
    rep = case[3]["blend_ga"].report
    assert rep.fitness_final <= rep.fitness_initial
    best = rep.fitness[0]["best"]
    assert all(b >= a - 1e-12 for a, b in zip(best[1:], best[:-1]))      # never worse
    tracked = rep.template["generations"]
    assert tracked[0]["generation"] == 0 and tracked[-1]["fitness"] <= tracked[0]["fitness"]
    assert all(g["hole_rms"] is not None and g["roughness_deg"] is not None for g in tracked)
    assert set(rep.template["rank_correlation"]) == {"first", "last"}


def test_seeded_template_restoration_reproduces():
    patient, drill = _bumped(), volcsg.drill((0.25, 0.1, 2.0), (0, 0, -1), 0.7, 1.4)
    library = _bumped(0.42, 0.78).translate((0.02, 0, 0))
    a, b = (volcsg.restore(patient - drill, drill, template=library, method="blend_ga", voxel_size=0.08,
                           generations=5, seed=4) for _ in range(2))
    assert np.array_equal(a.mesh.vertices, b.mesh.vertices) and np.array_equal(a.mesh.faces, b.mesh.faces)


@pytest.mark.parametrize("template, match", [
    (_bumped().translate((3.0, 0.0, 0.0)), "cannot be aligned"),             # too far
    (_bumped().scale(0.3), "cannot be aligned"),                              # too small
    (volcsg.torus(1.0, 0.3), "cannot be aligned"),                            # another shape
])
def test_a_template_that_cannot_be_aligned_is_refused(template, match):
    patient, drill = _bumped(), volcsg.drill((0.25, 0.1, 2.0), (0, 0, -1), 0.7, 1.4)
    with pytest.raises(volcsg.TemplateError, match=match):
        volcsg.restore(patient - drill, drill, template=template, method="blend", voxel_size=0.08)


def test_a_through_hole_is_refused_with_a_template():
    plate = volcsg.box((2.0, 2.0, 0.4))
    hole = volcsg.cylinder(0.4, 2.0)
    with pytest.raises(volcsg.TemplateError, match="one rim"):
        volcsg.restore(plate - hole, hole, template=plate, method="blend", voxel_size=0.08)


def test_template_must_be_a_shape():
    ball, drill = volcsg.sphere(1.0), volcsg.drill((0, 0, 2.0), (0, 0, -1), 0.6, 1.3)
    with pytest.raises(volcsg.ParameterError, match="template must be a Shape"):
        volcsg.restore(ball - drill, drill, template="library", method="blend")


def test_align_recovers_a_known_similarity():
    shape = volcsg.union(volcsg.ellipsoid((1.0, 0.7, 0.5)), volcsg.sphere(0.3, center=(0.4, 0.2, 0.35)))
    pts, nrm = surface_points(shape, 0.06)
    moved = shape.scale(1.03).rotate((0, 0, 1), 2.5).translate((0.03, 0.0, -0.02))
    mp, mn = surface_points(moved, 0.06)
    al = align(pts, nrm, mp, mn, 0.06)
    assert al.scale == pytest.approx(1.03, abs=0.01)
    assert al.angle_deg == pytest.approx(2.5, abs=0.3)
    t = np.radians(2.5)
    about_z = np.array([[np.cos(t), -np.sin(t), 0], [np.sin(t), np.cos(t), 0], [0, 0, 1]])
    assert np.allclose(al.matrix[:3, :3] / al.scale, about_z, atol=0.01)


SCENE = """
[grid]
voxel_size = 0.06
[objects.patient]
type = "sphere"
radius = 1.0
[objects.bump]
type = "sphere"
radius = 0.45
center = [0.25, 0.1, 0.75]
[objects.library]
expr = "translate(scale(patient | bump, 1.02), [{dx}, 0, 0])"
[objects.drill]
type = "drill"
entry = [0.25, 0.1, 2.0]
direction = [0, 0, -1]
diameter = 0.7
depth = 1.4
[objects]
intact = "patient | bump"
damaged = "intact - drill"
[reconstruct]
damaged = "damaged"
region = "drill"
template = "library"
reference = "intact"
methods = ["csrbf", "blend_ga"]
generations = 5
[output]
results = ["damaged"]
formats = ["ply"]
"""


def test_template_scene_runs_end_to_end(tmp_path):
    scene = tmp_path / "t.toml"
    scene.write_text(SCENE.format(dx=0.02))
    out = tmp_path / "out"
    assert main(["run", str(scene), "-o", str(out), "-q"]) == 0
    rep = json.loads((out / "report.json").read_text())
    ga = rep["methods"]["blend_ga"]
    assert ga["template"]["ignored"] is False and ga["valid"] and ga["folds"] == 0
    assert rep["methods"]["csrbf"]["template"]["ignored"] is True
    for f in ("template.png", "optimiser_blend_ga.png", "restoration.png", "restored_blend_ga.ply"):
        assert (out / f).stat().st_size > 0


def test_template_scene_that_cannot_align_exits_2_and_writes_nothing(tmp_path, capsys):
    scene = tmp_path / "t.toml"
    scene.write_text(SCENE.format(dx=3.0))
    out = tmp_path / "out"
    assert main(["run", str(scene), "-o", str(out), "-q"]) == 2
    err = capsys.readouterr().err
    assert "reconstruct.template" in err and "cannot be aligned" in err and "Traceback" not in err
    assert not out.exists() or not any(out.iterdir())


def test_a_narrow_band_model_is_fitted_on_a_band_its_nodes_reach():
    # a mesh's level set holds distances 3 voxels out and is clamped beyond: a node of the
    # warp projected from further away (a real model lies 8-10 voxels off the patient) found
    # no gradient there and walked off; the fit takes the model's mesh's level set with a
    # band as wide as the projection's steps reach, and keeps a distance field as it is
    from volcsg.restoration.template import MODEL_REACH, _onto, fitting_model
    from volcsg.sampling.volumes import from_mesh

    ball = volcsg.sphere(1.0)
    narrow = from_mesh(volcsg.mesh(volcsg.sample(ball, H)), voxel_size=H)
    model, pts, nrm = fitting_model(narrow, H)
    assert model is not narrow and fitting_model(ball, H)[0] is ball
    assert fitting_model(narrow, H)[0] is model                     # a fill and its prediction share it
    assert MODEL_REACH > 20
    pick = slice(None, None, 40)
    for off in (8.0, -8.0):                                         # outside the model, and inside
        start = pts[pick] + off * H * nrm[pick]
        err = {}
        for name, shape in (("narrow", narrow), ("fitted", model)):
            q = _onto(shape, start, nrm[pick], H)                   # along the (outward) normals
            err[name] = np.median(np.abs(np.linalg.norm(q, axis=1) - 1.0))
        assert err["fitted"] < 0.1 * H, err
        assert err["narrow"] > 3 * H, err                           # what the old fit did
    # a restoration from such a model says so, once
    drill = volcsg.drill((0.2, 0.1, 2.0), (0, 0, -1), 0.6, 1.3)
    said = []
    r = volcsg.restore(ball - drill, drill, template=narrow, method="blend", voxel_size=H, log=said.append)
    assert r.report.valid
    assert sum("26-voxel band" in s for s in said) == 1, said
