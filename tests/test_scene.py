"""Scene files: every shipped scene runs; every kind of mistake names file and key."""
import json
from pathlib import Path

import numpy as np
import pytest

import volcsg
from volcsg.errors import SceneError
from volcsg.scene.expr import ExprError, parse
from volcsg.scene import load_scene, run_scene

SCENES = sorted((Path(__file__).parent.parent / "scenes").glob("*.toml"))
COARSE = {"drilled_molar": 0.12, "csg_classic": 0.05, "blend_gallery": 0.06}


@pytest.mark.parametrize("path", SCENES, ids=[p.stem for p in SCENES])
def test_every_shipped_scene_runs(tmp_path, path):
    scene = load_scene(path)
    report = run_scene(scene, tmp_path, voxel_size=COARSE.get(scene.name, 0.1))
    assert report["ok"]
    for f in report["files"]:
        assert (tmp_path / f).is_file(), f
    for name in scene.results:
        assert report["objects"][name]["validation"]["boundary_edges"] == 0
        assert volcsg.validate(volcsg.load_mesh(tmp_path / f"{name}.ply")).ok
    saved = json.loads((tmp_path / "report.json").read_text())
    assert saved["ok"] and saved["voxel_size"] == COARSE.get(scene.name, 0.1)
    assert saved["scene"] == scene.name and saved["seed"] == scene.seed
    assert saved["files"][-1] == "report.json"
    assert sorted(saved["files"]) == sorted(p.name for p in tmp_path.iterdir())
    for name in scene.results:
        assert saved["objects"][name]["role"] == "result" and saved["objects"][name]["valid"]
    # the restorations' reports (report.json's "methods"), one per method of [reconstruct]
    methods = scene.reconstruct["methods"] if scene.reconstruct else []
    assert list(saved["methods"]) == methods
    for m in methods:
        rep, obj = saved["methods"][m], saved["objects"][f"restored_{m}"]
        assert rep["method"] == m and rep["voxel_size"] == saved["voxel_size"]
        assert rep["valid"] is True and obj["valid"] and obj["role"] == "restored"
        assert rep["genus"] == obj["validation"]["genus"]
        assert obj["files"] == [f"restored_{m}.{fmt}" for fmt in scene.formats] + (
            [f"restored_{m}.vdb"] if scene.write_vdb else [])
    sections = scene.sections["methods"] if scene.sections else []
    assert list(saved.get("sections", {})) == sections
    for m in sections:
        assert saved["sections"][m]["method"] == m and saved["sections"][m]["valid"] is True


def test_csg_classic_is_genus_five(tmp_path):
    report = run_scene(load_scene(Path(__file__).parent.parent / "scenes" / "csg_classic.toml"),
                       tmp_path, voxel_size=0.04)
    assert report["objects"]["part"]["validation"]["genus"] == 5
    assert report["files"] == ["part.ply", "part.obj", "part.vdb", "preview.png", "csg_classic.mlp", "report.html", "report.json"]
    part = report["objects"]["part"]
    assert part["role"] == "result" and part["valid"] and part["files"] == ["part.ply", "part.obj", "part.vdb"]
    assert part["mesh"] == {"method": "marching_cubes", "vertices": part["validation"]["vertices"],
                            "faces": part["validation"]["faces"]}
    assert report["methods"] == {} and "sections" not in report and report["seed"] == 0


def test_drilled_molar_loses_the_drill_volume(tmp_path):
    scene = load_scene(Path(__file__).parent.parent / "scenes" / "drilled_molar.toml")
    rep = run_scene(scene, tmp_path, voxel_size=0.1)["objects"]
    lost = rep["tooth"]["validation"]["volume"] - rep["damaged"]["validation"]["volume"]
    assert lost > 0
    # the part of the drill inside the tooth is at most the whole drill
    r, depth = 1.3, 5.2
    assert lost < np.pi * r * r * (depth - r) + 2 / 3 * np.pi * r ** 3
    assert rep["damaged"]["validation"]["genus"] == 0


def write(tmp_path, text, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


BALL = '[objects.ball]\ntype = "sphere"\nradius = 1.0\n'


@pytest.mark.parametrize("text, match", [
    (BALL + '[objects]\nout = "ball - drill"\n', r"objects\.out: unknown name 'drill'"),
    ('[objects]\na = "b | ball"\nb = "a & ball"\n' + BALL, r"cycle between objects: a -> b -> a"),
    ('[objects.ball]\ntype = "sphere"\nradius = "big"\n', r"objects\.ball\.radius: must be a number, got 'big'"),
    ('[objects.ball]\ntype = "sphere"\nradius = -1.0\n', r"objects\.ball\.radius: radius must be positive, got -1"),
    ('[objects.d]\ntype = "drill"\nentry = [0, 0, 2]\ndirection = [0, 0, 0]\ndiameter = 1.0\ndepth = 2.0\n',
     r"objects\.d\.direction: direction must be a non-zero vector"),
    ('[objects.ball]\ntype = "sphere"\n', r"objects\.ball\.radius: missing"),
    ('[objects.ball]\ntype = "sphere"\nradius = 1.0\ncolour = "red"\n', r"objects\.ball\.colour: unknown parameter"),
    ('[objects.ball]\ntype = "blob"\n', r"objects\.ball\.type: unknown type 'blob'"),
    ('[objects.ball]\ntype = "sphere"\nradius = 1.0\ncenter = [0, 0]\n', r"objects\.ball\.center: must be a list of 3"),
    (BALL + '[objects]\nout = "ball | "\n', r"objects\.out: unexpected end of the expression"),
    (BALL + '[objects]\nout = "ball $ ball"\n', r"unexpected character '\$'"),
    (BALL + '[objects]\nout = "__import__(ball)"\n', r"unknown function '__import__'"),
    (BALL + '[objects]\nout = "offset(ball)"\n', r"offset\(\): missing a required argument: 'distance'"),
    (BALL + '[objects]\nout = "ball | 2"\n', r"'\|' needs shapes on both sides, got the number 2"),
    (BALL + '[objects]\nout = "union(ball, ball, kind=\'soft\')"\n', r"kind must be one of"),
    (BALL + '[grid]\nvoxel = 0.1\n', r"grid\.voxel: unknown key"),
    (BALL + '[grid]\nvoxel_size = -0.1\n', r"grid\.voxel_size: must be positive"),
    (BALL + '[output]\nresults = ["nothing"]\n', r"output\.results\[0\]: unknown object 'nothing'"),
    (BALL + '[output]\nformats = ["fbx"]\n', r"output\.formats: must be a list drawn from"),
    (BALL + '[mesh]\nmethod = "vdb"\nadaptivity = 3\n', r"mesh\.adaptivity"),
    ('[objects.ball\ntype = "sphere"\n', r"not valid TOML"),
    ('[render]\nfoo = 1\n' + BALL, r"render: unknown section"),
    ('[objects]\n', r"objects: a scene needs at least one object"),
    ('[objects."../evil"]\ntype = "sphere"\nradius = 1.0\n', r"objects\.\.\./evil: an object name must be"),
    ('[scene]\nname = "../up"\n' + BALL, r"scene\.name: must be letters"),
    ('[objects.e]\ntype = "elevation"\nfile = "nope.npy"\nspacing = 0.1\n', r"objects\.e\.file: .*nope\.npy: no such elevation file"),
    (BALL + '[objects.h]\ntype = "halfspace"\npoint = [0, 0, 0]\nnormal = [0, 0, 1]\n[output]\nresults = ["h"]\n',
     r"objects\.h: is unbounded"),
])
def test_scene_errors_name_file_and_key(tmp_path, text, match):
    p = write(tmp_path, text)
    with pytest.raises(SceneError, match=match) as info:
        scene = load_scene(p)
        run_scene(scene, tmp_path / "out", voxel_size=None)
    assert str(p) in str(info.value)
    assert not (tmp_path / "out").exists()


def test_nan_in_elevation_file_names_the_file(tmp_path):
    h = np.ones((8, 8))
    h[2, 2] = np.nan
    np.save(tmp_path / "tooth.npy", h)
    p = write(tmp_path, '[objects.t]\ntype = "elevation"\nfile = "tooth.npy"\nspacing = 0.1\n')
    with pytest.raises(SceneError, match=r"objects\.t: .*tooth\.npy: elevation data has 1 NaN"):
        load_scene(p)


def test_drill_that_removes_everything_writes_nothing(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "damaged.ply").write_text("earlier result")
    p = write(tmp_path, BALL + '[objects.d]\ntype = "drill"\nentry = [0, 0, 3]\ndirection = [0, 0, -1]\n'
              'diameter = 4.0\ndepth = 6.0\n[objects]\ndamaged = "ball - d"\n')
    with pytest.raises(SceneError, match=r"objects\.damaged: is empty .*remove the whole object"):
        run_scene(load_scene(p), out)
    assert sorted(x.name for x in out.iterdir()) == ["damaged.ply"]
    assert (out / "damaged.ply").read_text() == "earlier result"


def test_outputs_never_overwrite_inputs(tmp_path):
    np.save(tmp_path / "m.npy", np.full((8, 8), 1.0))
    p = write(tmp_path, '[objects.m]\ntype = "elevation"\nfile = "m.npy"\nspacing = 0.1\n'
              '[output]\nformats = ["ply"]\npreview = false\nproject = false\nvdb = false\n', name="m.toml")
    # results named like the scene file would clobber it
    q = write(tmp_path, BALL + '[objects]\ns = "ball"\n[output]\nresults = ["s"]\nformats = ["ply"]\n',
              name="s.ply")
    with pytest.raises(SceneError, match="would overwrite the input file"):
        run_scene(load_scene(q), tmp_path, voxel_size=0.2)
    assert q.read_text().startswith("[objects.ball]")
    assert run_scene(load_scene(p), tmp_path / "o", voxel_size=0.2)["ok"]


def test_transforms_and_bounds_in_objects(tmp_path):
    p = write(tmp_path, '[objects.rod]\ntype = "cylinder"\nradius = 0.2\nheight = 2.0\n'
              'rotate = {axis = [0, 1, 0], degrees = 90}\ntranslate = [0, 0, 1]\n'
              '[objects.cut]\ntype = "halfspace"\npoint = [0, 0, 1]\nnormal = [0, 0, 1]\n'
              'bounds = [[-1.5, -1.5, -0.5], [1.5, 1.5, 2.5]]\n'
              '[objects]\nhalf = "rod & cut"\n[output]\nresults = ["half"]\n')
    s = load_scene(p)
    rod = s.objects["rod"]
    assert rod([(0.9, 0, 1.0)])[0] > 0 and rod([(0, 0, 0.2)])[0] < 0
    rep = run_scene(s, tmp_path / "o", voxel_size=0.04)
    assert rep["objects"]["half"]["validation"]["volume"] == pytest.approx(np.pi * 0.04 * 2 / 2, rel=0.03)


# -- the expression parser ----------------------------------------------------------------

def _names(**kw):
    return lambda n, text, pos: kw[n]


def test_precedence_follows_python():
    a, b, c = volcsg.sphere(1.0), volcsg.sphere(0.8, (0.9, 0, 0)), volcsg.box(0.8)
    p = np.random.default_rng(5).uniform(-2, 2, (3000, 3))
    r = _names(a=a, b=b, c=c)
    assert np.array_equal(parse("a | b - c", r)(p), (a | (b - c))(p))
    assert np.array_equal(parse("a - b & c", r)(p), ((a - b) & c)(p))
    assert np.array_equal(parse("a | b & c", r)(p), (a | (b & c))(p))
    assert np.array_equal(parse("~(a | b)", r)(p), (~(a | b))(p))
    assert np.array_equal(parse("a - b - c", r)(p), ((a - b) - c)(p))
    got = parse("translate(blend_union(a, b, a0=0.2, a1=0.5, a2=0.5), [1, 0, -1.5e-1])", r)
    ref = volcsg.blend_union(a, b, a0=0.2, a1=0.5, a2=0.5).translate((1, 0, -0.15))
    assert np.array_equal(got(p), ref(p))
    assert np.array_equal(parse("offset(a, -0.25)", r)(p), volcsg.offset(a, -0.25)(p))


@pytest.mark.parametrize("text, match", [
    ("a |", "unexpected end of the expression"),
    ("(a | a", r"expected '\)'"),
    ("a a", "unexpected 'a'"),
    ("", "empty expression"),
    ("open('x')", "unknown function 'open'"),
    ("a.__class__", "unexpected character '.'"),
    ("union(a, kind='rfunc', a)", "positional argument after keyword"),
    ("-a", "unary '-' applies to numbers only"),
])
def test_parser_errors(text, match):
    with pytest.raises(ExprError, match=match):
        parse(text, _names(a=volcsg.sphere(1.0)))


def test_a_tree_that_expands_exponentially_is_refused_before_sampling(tmp_path):
    # 40 objects, each the union of the previous one and a moved copy of it: 2^40 operations
    lines = ['[objects.x0]\ntype = "sphere"\nradius = 0.5\n']
    lines += [f'[objects.x{i}]\nexpr = "x{i - 1} | translate(x{i - 1}, [0.001, 0, 0])"\n' for i in range(1, 41)]
    path = write(tmp_path, "".join(lines) + '[output]\nresults = ["x40"]\n')
    with pytest.raises(SceneError, match=r"objects\.x16: its CSG tree expands to .* over the ceiling of 100000"):
        load_scene(path)
