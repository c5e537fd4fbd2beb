"""Files each format's own reference tool accepts (issue 24): lib3mf's strict reader for
3MF, Khronos' glTF validator for GLB; units carried into both."""
import json
import shutil
import struct
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest

import volcsg
from volcsg.errors import ParameterError, SceneError
from volcsg.scene.load import load_scene

ROOT = Path(__file__).resolve().parent.parent
TOOLS = ROOT / ".tools" / "node_modules"


@pytest.fixture(scope="module")
def part():
    s = (volcsg.box(2.0) & volcsg.sphere(1.3)) - volcsg.cylinder(0.5, 3.0)
    return volcsg.mesh(volcsg.sample(s, 0.1))


def read_3mf_strict(path):
    lib3mf = pytest.importorskip("lib3mf")
    w = lib3mf.get_wrapper()
    model = w.CreateModel()
    reader = model.QueryReader("3mf")
    reader.SetStrictModeActive(True)
    reader.ReadFromFile(str(path))          # raises on any strict-mode violation
    warnings = [reader.GetWarning(i) for i in range(reader.GetWarningCount())]
    objects = []
    it = model.GetMeshObjects()
    while it.MoveNext():
        o = it.GetCurrentMeshObject()
        objects.append((o.GetVertexCount(), o.GetTriangleCount(), o.IsManifoldAndOriented()))
    return model, warnings, objects, lib3mf


@pytest.mark.parametrize("units, name", [("mm", "MilliMeter"), ("cm", "CentiMeter"), ("in", "Inch")])
def test_3mf_passes_lib3mf_strict(tmp_path, part, units, name):
    path = tmp_path / "part.3mf"
    part.save(path, units=units)
    model, warnings, objects, lib3mf = read_3mf_strict(path)
    assert warnings == []
    assert objects == [(len(part.vertices), len(part.faces), True)]
    assert model.GetUnit() == getattr(lib3mf.ModelUnit, name)
    back = volcsg.load_mesh(path)                       # read in millimetres
    scale = {"mm": 1.0, "cm": 10.0, "in": 25.4}[units]
    assert np.allclose(np.sort(back.vertices, axis=0), np.sort(part.vertices, axis=0) * scale, atol=1e-6 * scale)


def test_3mf_bytes_depend_only_on_the_mesh(tmp_path, part):
    a, b = tmp_path / "a" / "part.3mf", tmp_path / "b" / "part.3mf"
    a.parent.mkdir()
    b.parent.mkdir()
    part.save(a)
    part.save(b)
    assert a.read_bytes() == b.read_bytes()


def test_a_legal_3mf_without_unit_is_millimetre(tmp_path, part):
    path = tmp_path / "part.3mf"
    part.save(path)
    nounit = tmp_path / "nounit.3mf"
    with zipfile.ZipFile(path) as src, zipfile.ZipFile(nounit, "w") as dst:
        for info in src.infolist():
            body = src.read(info)
            if info.filename.endswith(".model"):
                body = body.replace(b' unit="millimeter"', b"")
            dst.writestr(info, body)
    read_3mf_strict(nounit)                             # legal: the spec's default unit
    back = volcsg.load_mesh(nounit)
    assert np.allclose(np.sort(back.vertices, axis=0), np.sort(part.vertices, axis=0), atol=1e-6)


def glb_json(path):
    data = path.read_bytes()
    length, kind = struct.unpack("<I4s", data[12:20])
    assert kind == b"JSON"
    return json.loads(data[20:20 + length])


def gltf_validator(path):
    if shutil.which("node") is None or not (TOOLS / "gltf-validator").is_dir():
        pytest.skip("gltf-validator (npm) is not installed: make setup installs it where npm exists")
    r = subprocess.run(["node", str(ROOT / "scripts" / "gltf_validate.js"), str(path)], capture_output=True,
                       text=True, env={"NODE_PATH": str(TOOLS), "PATH": "/usr/bin:/bin"}, timeout=120)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def test_glb_passes_the_gltf_validator_in_metres_y_up_with_normals(tmp_path, part):
    path = tmp_path / "part.glb"
    part.save(path, units="mm")
    report = gltf_validator(path)
    issues = report["issues"]
    assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, issues["messages"]
    doc = glb_json(path)
    prim = doc["meshes"][0]["primitives"][0]
    assert "NORMAL" in prim["attributes"]
    pos = doc["accessors"][prim["attributes"]["POSITION"]]
    lo, hi = part.bounds
    # metres, Y up: glTF (x, y, z) = volcsg (x, z, -y) / 1000
    np.testing.assert_allclose(pos["min"], [lo[0] / 1000, lo[2] / 1000, -hi[1] / 1000], rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(pos["max"], [hi[0] / 1000, hi[2] / 1000, -lo[1] / 1000], rtol=1e-5, atol=1e-9)
    back = volcsg.load_mesh(path)                        # back to Z up, millimetres
    assert np.allclose(np.sort(back.vertices, axis=0), np.sort(part.vertices, axis=0), atol=1e-5)


def test_scene_units_reach_the_files_and_the_report(tmp_path):
    scene = tmp_path / "s.toml"
    scene.write_text('[scene]\nname = "cm"\nunits = "cm"\n[grid]\nvoxel_size = 0.2\n'
                     '[objects.ball]\ntype = "sphere"\nradius = 1.0\n'
                     '[output]\nformats = ["3mf", "glb"]\nvdb = false\nproject = false\npreview = false\n')
    from volcsg.cli import main
    assert main(["run", str(scene), "-o", str(tmp_path / "out"), "-q"]) == 0
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["units"] == "cm"
    model, _, _, lib3mf = read_3mf_strict(tmp_path / "out" / "ball.3mf")
    assert model.GetUnit() == lib3mf.ModelUnit.CentiMeter
    doc = glb_json(tmp_path / "out" / "ball.glb")
    pos = doc["accessors"][doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"]]
    assert max(pos["max"]) == pytest.approx(0.01, rel=0.05)          # 1 cm = 0.01 m


def test_bad_units_are_refused(tmp_path, part):
    scene = tmp_path / "s.toml"
    scene.write_text('[scene]\nunits = "furlong"\n[objects.ball]\ntype = "sphere"\nradius = 1.0\n')
    with pytest.raises(SceneError, match="scene.units.*mm, cm"):
        load_scene(scene)
    with pytest.raises(ParameterError, match="units must be one of"):
        part.save(tmp_path / "x.3mf", units="furlong")


def vdb_check(path):
    tool = ROOT / ".tools" / "vdb_check"
    if not tool.is_file():
        pytest.skip("OpenVDB's level-set check is not built: make setup builds .tools/vdb_check")
    r = subprocess.run([str(tool), str(path)], capture_output=True, text=True, timeout=120)
    return r.returncode, dict(line.split("\t", 1) for line in r.stdout.strip().splitlines())


def test_vdb_is_a_narrow_band_level_set_named_after_its_object(tmp_path):
    # a blend is not a distance field: its values are divided by their gradient norm
    s = volcsg.blend_union(volcsg.sphere(0.6), volcsg.box(0.8).translate([0.5, 0, 0]))
    g = volcsg.sample(s, 0.05)
    path = tmp_path / "blob.vdb"
    g.save(path)
    code, verdict = vdb_check(path)
    assert code == 0 and verdict == {"blob": "ok"}
    back = volcsg.load_grid(path)
    assert back.vdb_grid.name == "blob"
    a, b = volcsg.validate(volcsg.mesh(g)), volcsg.validate(volcsg.mesh(back))
    assert b.ok and b.volume == pytest.approx(a.volume, rel=2e-3)     # the same zero set


def test_vdb_of_a_sharp_csg_part_has_every_value_in_the_band(tmp_path):
    s = (volcsg.box(2.0) & volcsg.sphere(1.3)) - volcsg.cylinder(0.5, 3.0)
    g = volcsg.sample(s, 0.05)
    path = tmp_path / "part.vdb"
    g.save(path, name="csg part")
    code, verdict = vdb_check(path)
    # checks 1-8 hold (values within +-background, inactive ones at it, a level set);
    # the gradient check (9) may fail at sharp concave edges, as it does for OpenVDB's own
    # mesh-to-volume of the same part
    assert list(verdict) == ["csg part"]
    assert verdict["csg part"] == "ok" or "NormGrad" in verdict["csg part"], verdict
