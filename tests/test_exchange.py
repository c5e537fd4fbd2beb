"""Mesh files through pymeshlab, MeshLab projects, and bad files."""
import numpy as np
import pymeshlab
import pytest

import volcsg
from volcsg.errors import MeshFileError


@pytest.fixture(scope="module")
def part():
    s = volcsg.torus(1.0, 0.35) - volcsg.box(0.5, center=(1.0, 0, 0.3))
    return volcsg.mesh(volcsg.sample(s, 0.06))


@pytest.mark.parametrize("ext", ["ply", "stl", "obj", "off"])
def test_round_trip(tmp_path, part, ext):
    path = tmp_path / f"part.{ext}"
    part.save(path)
    back = volcsg.load_mesh(path)
    assert len(back.faces) == len(part.faces)
    assert len(back.vertices) == len(part.vertices)
    # same vertex set (float32 in STL/PLY), same solid
    a = part.vertices[np.lexsort(part.vertices.T)]
    b = back.vertices[np.lexsort(back.vertices.T)]
    assert np.allclose(a, b, atol=1e-5)
    rep = volcsg.validate(back)
    assert rep.ok and rep.genus == 1
    assert rep.volume == pytest.approx(part.signed_volume, rel=1e-5)


def test_ply_keeps_vertex_colours(tmp_path, part):
    rgb = np.zeros((len(part.vertices), 3), np.uint8)
    rgb[:, 0] = 200
    rgb[::2, 2] = 90
    part.with_colors(rgb).save(tmp_path / "c.ply")
    back = volcsg.load_mesh(tmp_path / "c.ply")
    assert back.colors is not None and np.array_equal(back.colors[:, :3], rgb)


def test_meshlab_project_bundles_layers(tmp_path, part):
    ball = volcsg.mesh(volcsg.sample(volcsg.sphere(0.5), 0.1))
    written = volcsg.save_project(tmp_path / "scene.mlp", {"input": ball, "result": part})
    assert (tmp_path / "scene.mlp") in written
    ms = pymeshlab.MeshSet()
    ms.load_project(str(tmp_path / "scene.mlp"))
    assert ms.mesh_number() == 2
    counts = sorted(ms.mesh(i).face_number() for i in range(2))
    assert counts == sorted([len(ball.faces), len(part.faces)])


def test_writes_are_atomic(tmp_path, part):
    target = tmp_path / "keep.ply"
    part.save(target)
    before = target.read_bytes()
    with pytest.raises(MeshFileError, match="unknown mesh format"):
        part.save(tmp_path / "keep.xyz")
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.ply"]


@pytest.mark.parametrize("name, content, match", [
    ("empty.stl", b"", "file is empty"),
    ("junk.ply", b"this is not a ply file\n", "cannot read mesh"),
    ("points.off", b"OFF\n3 0 0\n0 0 0\n1 0 0\n0 1 0\n", "holds no triangles"),
    ("missing.obj", None, "no such file"),
    ("model.3ds", b"xx", "unknown mesh format"),
])
def test_bad_mesh_files(tmp_path, name, content, match):
    path = tmp_path / name
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(MeshFileError, match=match):
        volcsg.load_mesh(path)


def test_ascii_stl_with_duplicated_vertices_is_welded(tmp_path):
    tet = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    faces = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
    lines = ["solid t"]
    for f in faces:
        lines += ["facet normal 0 0 0", " outer loop"] + [f"  vertex {' '.join(map(str, tet[i]))}" for i in f]
        lines += [" endloop", "endfacet"]
    (tmp_path / "t.stl").write_text("\n".join(lines + ["endsolid t"]) + "\n")
    m = volcsg.load_mesh(tmp_path / "t.stl")
    assert len(m.vertices) == 4
    rep = volcsg.validate(m)
    assert rep.ok and rep.volume == pytest.approx(1 / 6)


@pytest.mark.parametrize("ext", ["obj", "off"])
def test_written_text_files_pass_the_vectorised_scan(tmp_path, part, ext):
    """What volcsg (MeshLab) writes is vouched for by the numpy scan of the readers, so
    a large OBJ or OFF is not checked line by line (seconds at 300k vertices)."""
    from volcsg.io import readers

    path = tmp_path / f"part.{ext}"
    part.save(path)
    nv = len(part.vertices)
    if ext == "obj":
        counts, top = readers._obj_scan(path)
        assert counts[b"v"] == nv and top[b"v"] == nv
    else:
        assert readers._off_scan(path, nv, len(part.faces), 2)
