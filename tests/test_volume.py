"""Meshes and volumes as Shapes (issue 14): OpenVDB's converter, .vdb/.npy/.nrrd
volumes, proven intervals, CSG with drills, restore, pickling, 3MF and GLB files,
scene types."""
import pickle
import zipfile

import manifold3d as m3
import numpy as np
import pyopenvdb as vdb
import pytest
from hypothesis import given, settings, strategies as st
from scipy import ndimage

import volcsg
from volcsg.errors import MeshFileError, ParameterError, SceneError
from volcsg.io.nrrd import read_nrrd, write_nrrd
from volcsg.scene import load_scene, scene_voxel_size


def manifold_mesh(man):
    mm = man.to_mesh()
    return volcsg.Mesh(mm.vert_properties[:, :3], mm.tri_verts)


@pytest.fixture(scope="module")
def part():
    """A closed solid made by manifold3d: a slab with a dome, and its Volume."""
    man = m3.Manifold.cube((2, 2, 1.2), center=True) + m3.Manifold.sphere(0.8, 128).translate((0, 0, 0.6))
    return man, volcsg.from_mesh(manifold_mesh(man), voxel_size=2.0 / 128)


def test_a_drilled_manifold3d_mesh_matches_manifold3d_own_boolean(part):
    man, shape = part
    drilled = shape - volcsg.cylinder(0.35, 3.0)
    ref = man - m3.Manifold.cylinder(3.0, 0.35, 0.35, 256, center=True)
    m = volcsg.mesh(volcsg.sample(drilled, voxel_size=2.0 / 128))
    rep = volcsg.validate(m)
    assert rep.ok and rep.genus == ref.genus() == 1
    assert abs(rep.volume / ref.volume() - 1) < 0.005


def test_values_are_distances_near_the_surface_and_signs_are_right():
    sph = manifold_mesh(m3.Manifold.sphere(1.0, 256))
    shape = volcsg.from_mesh(sph, voxel_size=0.04)
    p = np.random.default_rng(0).uniform(-1.5, 1.5, (20000, 3))
    r = np.linalg.norm(p, axis=1)
    f = shape(p)
    near = np.abs(r - 1) < 0.08
    assert np.abs(f[near] - (1 - r[near])).max() < 0.02
    far = np.abs(r - 1) > 0.05
    assert np.all(np.sign(f[far]) == np.sign(1 - r[far]))
    assert shape(np.array([[0.0, 0, 0]]))[0] == pytest.approx(3 * 0.04, rel=1e-6)     # band value inside
    assert shape(np.array([[9.0, 9, 9]]))[0] == pytest.approx(-3 * 0.04, rel=1e-6)    # and far outside
    lo, hi = shape.bounds
    assert np.all(lo <= -1) and np.all(hi >= 1) and np.all(hi - lo < 3)


@settings(max_examples=25, deadline=None)
@given(st.lists(st.floats(-1.4, 1.4), min_size=3, max_size=3), st.floats(0.001, 1.5), st.integers(0, 2 ** 16))
def test_intervals_contain_every_sampled_value(part, corner, size, seed):
    _, shape = part
    lo = np.array(corner)
    hi = lo + size * np.array([1.0, 0.7, 0.4])
    fmin, fmax = shape.interval(lo, hi)
    q = lo + (hi - lo) * np.random.default_rng(seed).uniform(0, 1, (400, 3))
    f = shape(q)
    assert f.min() >= fmin[0] - 1e-12 and f.max() <= fmax[0] + 1e-12


def test_intervals_prune_the_sampler(part, monkeypatch):
    _, shape = part
    analytic = volcsg.box((2, 2, 1.2)) | volcsg.sphere(0.8, center=(0, 0, 0.6))
    g = volcsg.sample(shape, voxel_size=2.0 / 128)
    # the reference: the exact field bounded as a distance (Lipschitz 1), the same kind of
    # bound as the volume's; its field program's interval arithmetic prunes tighter still
    # (checked below)

    class Distance(volcsg.Shape):
        lipschitz = 1.0

        def __init__(self, s):
            self.s = s
            super().__init__(s.bounds)

        def _eval(self, p):
            return self.s(p)
    ga = volcsg.sample(Distance(analytic), voxel_size=2.0 / 128)
    gp = volcsg.sample(analytic, voxel_size=2.0 / 128)
    # 1.65x the exact field's points: half-leaf (4^3) bounds of a band clamped at 3 voxels
    assert g.stats["evaluated_points"] < 2 * ga.stats["evaluated_points"]
    assert gp.stats["evaluated_points"] <= ga.stats["evaluated_points"]


@pytest.mark.parametrize("bad, what", [("open", "open edges.*close it first with `volcsg fill`"),
                                      ("nonmanifold", "non-manifold.*no holes that filling closes: repair"),
                                      ("flipped", "misoriented.*no holes that filling closes: repair")])
def test_open_or_nonmanifold_meshes_are_refused_with_advice(bad, what):
    m = manifold_mesh(m3.Manifold.cube((1, 1, 1)))
    f = np.array(m.faces)
    if bad == "open":
        f = f[1:]
    elif bad == "nonmanifold":
        f = np.vstack([f, f[:2]])
    else:
        f[0] = f[0, ::-1]
    with pytest.raises(ParameterError, match=what):
        volcsg.from_mesh(volcsg.Mesh(m.vertices, f))


def test_bad_arguments_name_themselves(tmp_path):
    cube = manifold_mesh(m3.Manifold.cube((1, 1, 1)))
    with pytest.raises(ParameterError, match="voxel_size"):
        volcsg.from_mesh(cube, voxel_size=-1)
    with pytest.raises(ParameterError, match="band"):
        volcsg.from_mesh(cube, band=1)
    with pytest.raises(ParameterError, match="ceiling"):
        volcsg.from_mesh(cube, voxel_size=1e-6)
    with pytest.raises(ParameterError, match="from_mesh needs a Mesh"):
        volcsg.from_mesh(42)
    with pytest.raises(MeshFileError, match="no such file"):
        volcsg.from_mesh(tmp_path / "none.stl")


def test_a_vdb_level_set_round_trips_inside_its_band(tmp_path):
    h = 0.02      # float32 in OpenVDB's transform: the points below fall a hair off the lattice
    ls = vdb.createLevelSetSphere(radius=1.0, center=(0.1, 0.2, 0.3), voxelSize=h, halfWidth=3.0)
    vdb.write(str(tmp_path / "ls.vdb"), grids=[ls])
    shape = volcsg.load_volume(tmp_path / "ls.vdb")
    acc = ls.getConstAccessor()
    lo, hi = ls.evalActiveVoxelBoundingBox()
    ijk = np.random.default_rng(0).integers(lo, np.array(hi) + 1, (8000, 3))
    ijk[:4000, 2] = lo[2]                               # the first layer of the data, too
    on = np.array([acc.isValueOn(tuple(map(int, c))) for c in ijk])
    want = np.array([-acc.getValue(tuple(map(int, c))) for c in ijk[on]])
    assert on.sum() > 500
    assert np.abs(shape(ijk[on] * h) - want).max() < 1e-6


def fog(n=60, h=0.04, radius=0.9):
    x = (np.arange(n) - n / 2) * h
    r = np.sqrt(sum(c ** 2 for c in np.meshgrid(x, x, x, indexing="ij")))
    return np.clip((radius - r) / (3 * h) + 0.5, 0, 1).astype(np.float32), x[0], h


def test_a_fog_volume_meshes_within_two_percent_of_the_analytic_volume(tmp_path):
    d, x0, h = fog()
    g = vdb.FloatGrid(0.0)
    g.copyFromArray(d, ijk=(-30, -30, -30), tolerance=0.0)
    g.gridClass = vdb.GridClass.FOG_VOLUME
    g.transform = vdb.createLinearTransform(voxelSize=h)
    vdb.write(str(tmp_path / "fog.vdb"), grids=[g])
    shape = volcsg.load_volume(tmp_path / "fog.vdb", iso=0.5)
    m = volcsg.mesh(volcsg.sample(shape, voxel_size=h))
    assert volcsg.validate(m).ok
    assert abs(m.signed_volume / (4 / 3 * np.pi * 0.9 ** 3) - 1) < 0.02


def ct_sphere(n=64, h=0.03, radius=0.8):
    x = (np.arange(n) - n / 2 + 0.5) * h
    r = np.sqrt(sum(c ** 2 for c in np.meshgrid(x, x, x, indexing="ij")))
    return ndimage.gaussian_filter((r < radius) * 1000.0, 1.0).astype(np.int16), x[0], h


@pytest.mark.parametrize("ext", [".npy", ".nrrd"])
def test_a_dense_ct_like_array_at_its_iso_value(tmp_path, ext):
    d, x0, h = ct_sphere()
    path = tmp_path / f"ct{ext}"
    if ext == ".npy":
        np.save(path, d)
        shape = volcsg.load_volume(path, iso=500, spacing=h, origin=(x0, x0, x0))
    else:
        write_nrrd(path, d, spacing=(h, h, h), origin=(x0, x0, x0))
        shape = volcsg.load_volume(path, iso=500)
    m = volcsg.mesh(volcsg.sample(shape, voxel_size=h))
    rep = volcsg.validate(m)
    assert rep.ok and rep.genus == 0
    assert abs(rep.volume / (4 / 3 * np.pi * 0.8 ** 3) - 1) < 0.02
    assert shape(np.array([[0.0, 0, 0]]))[0] > 0 and shape(np.array([[0.0, 0, 1.2]]))[0] < 0
    air = volcsg.load_volume(path, iso=500, spacing=h, origin=(x0, x0, x0), inside="low")
    assert air(np.array([[0.0, 0, 0]]))[0] < 0 and air(np.array([[0.0, 0, 0.9]]))[0] > 0


def test_nrrd_anisotropic_spacing_and_origin_are_read(tmp_path):
    a = np.arange(2 * 3 * 4, dtype=np.float32).reshape(2, 3, 4)
    write_nrrd(tmp_path / "a.nrrd", a, spacing=(0.5, 0.25, 2.0), origin=(1, 2, 3))
    b, sp, org = read_nrrd(tmp_path / "a.nrrd")
    assert np.array_equal(np.asarray(b), a) and sp.tolist() == [0.5, 0.25, 2.0] and org.tolist() == [1, 2, 3]


@pytest.mark.parametrize("body, message", [
    (b"PNG\n\n", "not a NRRD file"),
    (b"NRRD0004\ntype: float\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n\n" + b"\0" * 31, "raw data has 31 bytes"),
    (b"NRRD0004\ntype: float\ndimension: 2\nsizes: 2 2\nencoding: raw\n\n", "dimension 3"),
    (b"NRRD0004\ntype: complex\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n\n", "unsupported type"),
    (b"NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 2\ndata file: x.raw\nencoding: raw\n\n", "detached"),
    (b"NRRD0004\ntype: uchar\ndimension: 3\nsizes: 99999 99999 99999\nencoding: raw\n\n", "ceiling"),
    (b"NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: bzip2\n\n", "unsupported encoding"),
    (b"NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: gzip\n\nnot gzip", "gzip data is corrupt"),
])
def test_hostile_nrrd_files_are_refused_by_name(tmp_path, body, message):
    path = tmp_path / "bad.nrrd"
    path.write_bytes(body)
    with pytest.raises(MeshFileError, match=message) as e:
        volcsg.load_volume(path)
    assert str(path) in str(e.value)


def test_a_gzip_bomb_stops_at_the_announced_size(tmp_path):
    import gzip
    path = tmp_path / "bomb.nrrd"
    path.write_bytes(b"NRRD0004\ntype: uchar\ndimension: 3\nsizes: 4 4 4\nencoding: gzip\n\n"
                     + gzip.compress(b"\0" * (64 << 20)))
    with pytest.raises(MeshFileError, match="more than the 64 bytes"):
        volcsg.load_volume(path)


def test_volumes_with_nothing_inside_or_bad_values_are_refused(tmp_path):
    np.save(tmp_path / "flat.npy", np.zeros((8, 8, 8)))
    with pytest.raises(ParameterError, match="no inside"):
        volcsg.load_volume(tmp_path / "flat.npy")
    bad = np.zeros((8, 8, 8))
    bad[3, 3, 3] = np.nan
    np.save(tmp_path / "nan.npy", bad)
    with pytest.raises(MeshFileError, match="NaN"):
        volcsg.load_volume(tmp_path / "nan.npy", iso=0.5)
    np.save(tmp_path / "2d.npy", np.zeros((8, 8)))
    with pytest.raises(MeshFileError, match="3-D numeric"):
        volcsg.load_volume(tmp_path / "2d.npy")
    (tmp_path / "x.raw").write_bytes(b"1")
    with pytest.raises(MeshFileError, match="unknown volume format"):
        volcsg.load_volume(tmp_path / "x.raw")
    with pytest.raises(ParameterError, match="inside"):
        volcsg.load_volume(tmp_path / "flat.npy", iso=0.5, inside="up")


def test_a_volume_pickles_and_gives_the_same_values(part):
    _, shape = part
    drilled = shape - volcsg.drill((0, 0, 2), (0, 0, -1), 0.5, 1.5)
    back = pickle.loads(pickle.dumps(drilled))
    p = np.random.default_rng(3).uniform(-1.2, 1.2, (5000, 3))
    assert np.array_equal(back(p), drilled(p))


def test_restore_takes_a_mesh_as_the_damaged_object_and_as_the_template():
    tooth_mesh = volcsg.mesh(volcsg.sample(volcsg.models.molar(resolution=61), voxel_size=0.2))
    tooth = volcsg.from_mesh(tooth_mesh, voxel_size=0.2)
    drill = volcsg.drill((1.3, -1.4, 9.0), (0, 0, -1), 2.6, 5.2, tip="ball")
    r = volcsg.restore(tooth - drill, drill, method="csrbf", voxel_size=0.2, reference=tooth)
    assert r.report.valid and r.report.hole_rms < 2 * 0.2          # the coarse CSRBF fill: ~1.5 voxels
    t = volcsg.restore(tooth - drill, drill, template=tooth.translate((0.1, 0, 0)), method="blend",
                       voxel_size=0.2, reference=tooth)
    assert t.report.valid and t.report.hole_rms < 0.05 * 0.2       # the template, moved back in place


@pytest.mark.parametrize("ext", ["3mf", "glb"])
def test_3mf_and_glb_round_trip_a_solid(tmp_path, ext):
    m = volcsg.mesh(volcsg.sample(volcsg.sphere(1.0) - volcsg.cylinder(0.4, 3), voxel_size=0.1))
    m.save(tmp_path / f"a.{ext}")
    r = volcsg.load_mesh(tmp_path / f"a.{ext}")
    rep = volcsg.validate(r)
    assert rep.ok and rep.genus == 1 and len(r.faces) == len(m.faces)
    assert r.signed_volume == pytest.approx(m.signed_volume, rel=1e-6)
    if ext == "3mf":
        model = zipfile.ZipFile(tmp_path / "a.3mf").read("3D/3dmodel.model")
        assert b'unit="millimeter"' in model and model.count(b"<object ") == 1


@pytest.mark.parametrize("ext", ["3mf", "glb"])
def test_3mf_and_glb_bytes_do_not_depend_on_the_run(tmp_path, ext):
    m = volcsg.mesh(volcsg.sample(volcsg.sphere(1.0), voxel_size=0.25))
    (tmp_path / "1").mkdir()
    (tmp_path / "2").mkdir()
    m.save(tmp_path / "1" / f"x.{ext}")
    m.save(tmp_path / "2" / f"x.{ext}")
    assert (tmp_path / "1" / f"x.{ext}").read_bytes() == (tmp_path / "2" / f"x.{ext}").read_bytes()


def test_glb_keeps_vertex_colours(tmp_path):
    m = volcsg.mesh(volcsg.sample(volcsg.sphere(1.0), voxel_size=0.25))
    c = np.tile(np.array([[200, 10, 30, 255]], np.uint8), (len(m.vertices), 1))
    c[0] = (1, 2, 3, 255)
    m.with_colors(c).save(tmp_path / "c.glb")
    assert np.array_equal(volcsg.load_mesh(tmp_path / "c.glb").colors, c)


@pytest.mark.parametrize("name, body, message", [
    ("a.glb", b"glTF\x01\0\0\0\x0c\0\0\0", "version 1"),
    ("a.glb", b"PK\3\4 not gltf", "no 'glTF' magic"),
    ("a.3mf", b"not a zip", "not a readable zip"),
])
def test_hostile_3mf_and_glb_files_are_refused_by_name(tmp_path, name, body, message):
    path = tmp_path / name
    path.write_bytes(body)
    with pytest.raises(MeshFileError, match=message) as e:
        volcsg.load_mesh(path)
    assert str(path) in str(e.value)


def test_a_3mf_zip_bomb_is_refused_before_unpacking(tmp_path):
    path = tmp_path / "bomb.3mf"
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as z:
        z.writestr("3D/3dmodel.model", b" " * (64 << 20))
    with pytest.raises(MeshFileError, match="over the ceiling"):
        volcsg.load_mesh(path)


def test_a_3mf_without_a_mesh_is_refused(tmp_path):
    path = tmp_path / "empty.3mf"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("3D/3dmodel.model", b"<model/>")
    with pytest.raises(MeshFileError, match=str(path)):
        volcsg.load_mesh(path)


def test_scene_types_mesh_and_volume(tmp_path):
    cube = manifold_mesh(m3.Manifold.cube((2, 2, 2), center=True))
    cube.save(tmp_path / "cube.stl")
    d, x0, h = ct_sphere(n=40, h=0.05)
    np.save(tmp_path / "ct.npy", d)
    (tmp_path / "s.toml").write_text(f"""
[grid]
voxel_size = 0.05
[objects.cube]
type = "mesh"
file = "cube.stl"
[objects.ct]
type = "volume"
file = "ct.npy"
iso = 500
spacing = {h}
origin = [{x0}, {x0}, {x0}]
[objects]
part = "cube - ct"
[output]
results = ["part"]
""")
    scene = load_scene(tmp_path / "s.toml")
    assert scene.objects["cube"].spacing.tolist() == [0.05] * 3      # the scene's voxel
    part = scene.objects["part"]
    assert part(np.array([[0.0, 0, 0]]))[0] < 0 and part(np.array([[0.9, 0.9, 0.9]]))[0] > 0
    (tmp_path / "bad.toml").write_text('[objects.t]\ntype = "mesh"\nfile = "missing.stl"\n'
                                       '[output]\nresults = ["t"]\n')
    with pytest.raises(SceneError, match="objects.t.file"):
        load_scene(tmp_path / "bad.toml")


def test_a_mesh_objects_level_set_is_at_the_runs_voxel_size(tmp_path):
    # a mesh object without its own voxel_size is a level set at the voxel size the run
    # samples and restores it at: grid.resolution's, --voxel-size's, or its own when given
    cube = manifold_mesh(m3.Manifold.cube((2, 2, 2), center=True))
    cube.save(tmp_path / "cube.stl")
    body = ('[objects.cube]\ntype = "mesh"\nfile = "cube.stl"\n[objects.ball]\ntype = "sphere"\nradius = 0.8\n'
            '[objects]\npart = "cube - ball"\n[output]\nresults = ["part"]\n')
    (tmp_path / "r.toml").write_text("[grid]\nresolution = 40\n" + body)
    scene = load_scene(tmp_path / "r.toml")
    h = scene_voxel_size(scene)
    assert scene.voxel_size == h and abs(h - 2.0 / 40) < 0.05 * h        # the resolution's, from the extent
    assert scene.objects["cube"].spacing.tolist() == [h] * 3
    scene = load_scene(tmp_path / "r.toml", voxel_size=0.07)             # --voxel-size wins
    assert scene.objects["cube"].spacing.tolist() == [0.07] * 3 and scene_voxel_size(scene, 0.07) == 0.07
    assert scene.voxel_size is None
    (tmp_path / "own.toml").write_text("[grid]\nresolution = 40\n" + body.replace('"cube.stl"\n', '"cube.stl"\nvoxel_size = 0.1\n', 1))
    assert load_scene(tmp_path / "own.toml", voxel_size=0.07).objects["cube"].spacing.tolist() == [0.1] * 3
    with pytest.raises(SceneError, match="--voxel-size"):
        load_scene(tmp_path / "r.toml", voxel_size=-1.0)
    with pytest.raises(SceneError, match="--voxel-size: 1e-08 gives"):
        load_scene(tmp_path / "r.toml", voxel_size=1e-8)                 # too many voxels: before any level set
    with pytest.raises(SceneError, match=r"r\.toml: --voxel-size: objects\.cube: .*samples exceed the ceiling"):
        load_scene(tmp_path / "r.toml", voxel_size=3e-4)                 # the level set's lattice over the ceiling


def test_the_shipped_scan_and_ct_load_as_solids():
    for name in ("drilled_scan", "ct_molar"):
        scene = load_scene(f"scenes/{name}.toml")
        tooth = scene.objects["tooth"]
        assert isinstance(tooth, volcsg.Volume)
        assert tooth(np.array([[0.0, 0, 3.0]]))[0] > 0 and tooth(np.array([[0.0, 0, 9.0]]))[0] < 0


def test_the_compiled_kernel_equals_the_numpy_reference(part):
    _, shape = part
    p = np.random.default_rng(5).uniform(-1.6, 1.6, (30000, 3))
    p[:10] = [[9, 9, 9]] * 10                                   # beyond the lattice
    assert np.array_equal(shape(p), shape.reference(p))


@pytest.mark.parametrize("ext", ["ply", "off", "glb"])
def test_a_genuine_uniform_colour_survives_and_no_colour_stays_none(tmp_path, ext):
    m = volcsg.mesh(volcsg.sample(volcsg.sphere(1.0), voxel_size=0.25))
    c = np.tile(np.array([[200, 10, 30, 255]], np.uint8), (len(m.vertices), 1))
    m.with_colors(c).save(tmp_path / f"u.{ext}")
    assert np.array_equal(volcsg.load_mesh(tmp_path / f"u.{ext}").colors, c)
    m.save(tmp_path / f"n.{ext}")
    assert volcsg.load_mesh(tmp_path / f"n.{ext}").colors is None


@pytest.mark.parametrize("h", [0.05, 0.1, 0.25])
def test_a_solid_that_fills_its_data_meshes_closed_at_any_voxel(tmp_path, h):
    # constant leaves of a clamped field used to become active tiles that the flood fill
    # overwrote: a cube of data that is all inside came out open at voxel >= its spacing
    np.save(tmp_path / "full.npy", np.full((20, 20, 20), 200, np.uint8))
    cube = volcsg.load_volume(tmp_path / "full.npy", iso=100.0, spacing=0.1)
    rep = volcsg.validate(volcsg.mesh(volcsg.sample(cube, h)))
    assert rep.ok and rep.genus == 0
    assert rep.volume == pytest.approx(2.0 ** 3, rel=0.03 + h)     # samples 0 .. 1.9, the edge halfway out


def test_inside_low_gives_the_air_around_a_ct_tooth_as_a_closed_solid():
    air = volcsg.load_volume("scenes/data/molar_ct.nrrd", iso=110.0, inside="low")
    rep = volcsg.validate(volcsg.mesh(volcsg.sample(air, 0.25)))
    assert rep.ok and rep.components == 2          # the data's box, and the tooth-shaped cavity


def test_hostile_volume_and_mesh_inputs_are_refused_by_name(tmp_path):
    np.savez(tmp_path / "z.npz", a=np.zeros((4, 4, 4)))
    (tmp_path / "z.npz").rename(tmp_path / "z.npy")
    with pytest.raises(MeshFileError, match=r"z\.npy: not a \.npy array"):
        volcsg.load_volume(tmp_path / "z.npy")
    (tmp_path / "d.npy").mkdir()
    with pytest.raises(MeshFileError, match="is a folder, not a regular file"):
        volcsg.load_volume(tmp_path / "d.npy")
    with pytest.raises(ParameterError, match="needs a file path"):
        volcsg.load_volume(None)
    import gzip
    (tmp_path / "b.nrrd").write_bytes(b"NRRD0004\ntype: uchar\ndimension: 3\nsizes: 512 512 512\nencoding: gzip\n\n"
                                      + gzip.compress(b"\0" * (1 << 20)))
    with pytest.raises(MeshFileError, match="gzip bomb"):
        volcsg.load_volume(tmp_path / "b.nrrd")
    (tmp_path / "o.nrrd").write_bytes(b"NRRD0004\ntype: uchar\ndimension: 3\nsizes: " + b"9" * 400
                                      + b" 1 1\nencoding: raw\n\n")
    with pytest.raises(MeshFileError, match="400 digits"):
        volcsg.load_volume(tmp_path / "o.nrrd")
    cube = manifold_mesh(m3.Manifold.cube((1, 1, 1)))
    with pytest.raises(ParameterError, match="band must be between 2 and 64"):
        volcsg.from_mesh(cube, band=1e308)
    tiny = manifold_mesh(m3.Manifold.sphere(1e-6, 16))
    with pytest.raises(ParameterError, match="OpenVDB cannot make a level set"):
        volcsg.from_mesh(tiny)
    with pytest.raises(ParameterError, match=r"\(F, 3\) triangles"):
        volcsg.from_mesh(type("M", (), {"vertices": cube.vertices, "faces": np.zeros((4, 4), int)})())


def test_a_glb_that_names_an_external_buffer_is_refused(tmp_path):
    import json
    import struct
    (tmp_path / "secret.bin").write_bytes(b"SECRET" * 20)
    doc = json.dumps({"asset": {"version": "2.0"}, "buffers": [{"uri": "secret.bin", "byteLength": 120}]}).encode()
    doc += b" " * (-len(doc) % 4)
    body = struct.pack("<I4s", len(doc), b"JSON") + doc
    (tmp_path / "x.glb").write_bytes(b"glTF" + struct.pack("<II", 2, 12 + len(body)) + body)
    with pytest.raises(MeshFileError, match="external or data URI"):
        volcsg.load_mesh(tmp_path / "x.glb")


def test_a_3mf_in_inches_comes_in_as_millimetres_and_a_bad_unit_is_refused(tmp_path):
    m = volcsg.mesh(volcsg.sample(volcsg.box(1.0), voxel_size=0.25))
    m.save(tmp_path / "a.3mf")
    src = zipfile.ZipFile(tmp_path / "a.3mf")
    for unit, scale in ((b"inch", 25.4), (b"furlong", None)):
        with zipfile.ZipFile(tmp_path / "u.3mf", "w") as dst:
            for info in src.infolist():
                body = src.read(info)
                dst.writestr(info.filename, body.replace(b'unit="millimeter"', b'unit="' + unit + b'"'))
        if scale is None:
            with pytest.raises(MeshFileError, match="unknown 3MF unit 'furlong'"):
                volcsg.load_mesh(tmp_path / "u.3mf")
        else:
            r = volcsg.load_mesh(tmp_path / "u.3mf")
            assert np.allclose(r.bounds[1] - r.bounds[0], scale * (m.bounds[1] - m.bounds[0]))
