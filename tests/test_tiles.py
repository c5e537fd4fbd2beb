"""Tiles in this process: the same grid and mesh as sample() + mesh(), seams closed,
the PLY stream, failures that name their tile, and every kind of Shape pickling."""
import pickle
from pathlib import Path

import cloudpickle
import numpy as np
import pytest

import volcsg
from volcsg.fields import rbf
from volcsg.scene import load_scene
from volcsg.fields.spacemap import SpaceMap
from volcsg.parallel.tiles import TILE, PlyStream, TileError, extract, plan

SCENES = Path(__file__).resolve().parent.parent / "scenes"


def classic():
    return load_scene(SCENES / "csg_classic.toml").objects["part"]


def serial(shape, h, bounds=None):
    g = volcsg.sample(shape, h, bounds=bounds)
    return g, volcsg.mesh(g)


def same_mesh(a, b, tol=1e-9):
    """Same vertex set (within tol), same faces as vertex triples, same genus and volume."""
    from scipy.spatial import cKDTree

    assert len(a.vertices) == len(b.vertices) and len(a.faces) == len(b.faces)
    d, match = cKDTree(a.vertices).query(b.vertices)      # b's vertex i is a's match[i]
    assert d.max() <= tol
    assert len(np.unique(match)) == len(match)

    def canon(f):
        k = np.argmin(f, axis=1)                      # rotate each face to start at its least vertex
        f = np.stack([f[np.arange(len(f)), (k + j) % 3] for j in range(3)], axis=1)
        return f[np.lexsort(f.T[::-1])]
    assert np.array_equal(canon(a.faces), canon(match[b.faces]))
    va, vb = volcsg.validate(a), volcsg.validate(b)
    assert va.ok and vb.ok and va.genus == vb.genus
    assert va.volume == pytest.approx(vb.volume, rel=1e-6)


def test_tiles_give_the_serial_mesh_and_grid_exactly():
    part = classic()
    h = 2.7 / 96
    g, m = serial(part, h)
    g2, m2, st = extract(part, h)
    assert st["tiles"] > 1
    same_mesh(m, m2, tol=0.0)
    assert np.array_equal(m.vertices, m2.vertices) and np.array_equal(m.faces, m2.faces)   # same order too
    assert g2.active_voxels == g.active_voxels
    lo, hi = g.index_bbox()
    assert np.array_equal(g.values(lo - 1, hi - lo + 3), g2.values(lo - 1, hi - lo + 3))
    assert volcsg.validate(m2).genus == 5
    g3, none, _ = extract(part, h, mesh=False)                      # the grid alone
    assert none is None and g3.active_voxels == g.active_voxels


def test_a_tile_boundary_through_the_surface_leaves_no_crack():
    # tiles lie on multiples of 128 voxels: the planes x, y, z = 0 cut this ball through
    # its middle, and the ball is offset so that the cut is not a symmetry plane
    ball = volcsg.sphere(1.0, center=(0.13, -0.07, 0.21))
    h = 1.0 / 40
    g, m, st = extract(ball, h)
    assert st["tiles"] == 8 and st["tile_size"] == TILE and st["processes"] == 1 and st["cluster"] is None
    assert "shared_left" not in st and g.stats["tiles"] == 8 and g.stats["active_blocks"] > 0
    on_cut = np.isclose(m.vertices / h % TILE, 0).any(axis=1)
    assert on_cut.sum() > 100                        # vertices sit on the tile faces
    rep = volcsg.validate(m)
    assert rep.boundary_edges == 0 and rep.ok and rep.genus == 0 and rep.components == 1
    assert rep.volume == pytest.approx(4 / 3 * np.pi, rel=0.01)


def test_molar_tiles_equal_serial_and_stream_to_ply(tmp_path):
    dm = load_scene(SCENES / "drilled_molar.toml").objects["damaged"]
    lo, hi = dm.bounds
    h = float((hi - lo).max()) / 100
    g, m = serial(dm, h)
    g2, m2, _ = extract(dm, h)
    same_mesh(m, m2, tol=0.0)
    assert g2.active_voxels == g.active_voxels
    out = tmp_path / "molar.ply"
    g3, none, st = extract(dm, h, grid=False, ply=out)
    assert g3 is None and none is None
    streamed = volcsg.load_mesh(out)
    assert st["shared_left"] == 0                    # every tile-face vertex met all its sharers
    assert st["shared_peak"] > 0 and st["tiles"] > 1
    same_mesh(m, streamed, tol=1e-5 * h * 100)       # PLY stores float32
    assert not list(tmp_path.glob(".molar*"))       # no temporary left behind


def test_an_rbf_field_tiles_like_serial():
    rng = np.random.default_rng(0)
    v = rng.normal(size=(3000, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    v = v[v[:, 2] < 0.6]
    f = rbf.fit(v, normals=v)
    g, m = serial(f, 0.05)
    _, m2, _ = extract(f, 0.05)
    same_mesh(m, m2)


def test_plan_skips_tiles_the_surface_cannot_reach():
    ball = volcsg.sphere(0.2, center=(1.6, 1.6, 1.6))   # voxels 140..180: inside tile 128
    p, tiles = plan(ball, 0.01, bounds=((-4, -4, -4), (4, 4, 4)))
    domain = np.prod([-(-(b - a) // TILE) for a, b in zip(p.i0, p.i1)])
    assert len(tiles) == 1 and domain > 100
    assert len(cloudpickle.dumps((p, (0, 0, 0)))) < 1000      # a task's own payload is small


class Broken(volcsg.Shape):
    """A sphere whose evaluation fails beyond x = 0.5 (a task failing on a worker)."""

    def __init__(self):
        super().__init__(((-1, -1, -1), (1, 1, 1)))

    def _eval(self, p):
        if np.any(p[:, 0] > 0.5):
            raise FloatingPointError("overflow in the user's field")
        return 1.0 - np.linalg.norm(p, axis=1)


def test_a_failing_tile_is_named_and_the_ply_is_not_written(tmp_path):
    out = tmp_path / "broken.ply"
    out.write_bytes(b"the user's old file")
    with pytest.raises(TileError, match=r"tile at voxel \[0, .*world box .*FloatingPointError: overflow"):
        extract(Broken(), 1 / 80, ply=out)
    assert out.read_bytes() == b"the user's old file"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["broken.ply"]


def test_empty_and_bad_arguments():
    with pytest.raises(volcsg.EmptyResultError):
        extract(volcsg.sphere(1.0) - volcsg.sphere(2.0), 0.1, bounds=((-1, -1, -1), (1, 1, 1)))
    with pytest.raises(volcsg.ParameterError, match="voxel_size"):
        extract(volcsg.sphere(1.0), -1)
    with pytest.raises(volcsg.ParameterError, match="extract\\(\\) takes a Shape"):
        extract("sphere", 0.1)


def test_every_kind_of_shape_pickles():
    rng = np.random.default_rng(1)
    v = rng.normal(size=(800, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    field = rbf.fit(v, normals=v)
    q = rng.normal(size=(12, 3))
    sm = SpaceMap(q, q + 0.05 * rng.normal(size=q.shape))
    shapes = list(load_scene(SCENES / "drilled_molar.toml").objects.values())
    shapes += list(load_scene(SCENES / "blend_gallery.toml").objects.values())
    shapes += [field, field & volcsg.box(1.5), volcsg.sphere(1.0).mapped(sm, ((-2,) * 3, (2,) * 3)),
               volcsg.torus(1.0, 0.3).rotate((1, 0, 0), 30).offset(0.1)]
    p = rng.uniform(-1.5, 1.5, size=(500, 3))
    for s in shapes:
        s2 = pickle.loads(cloudpickle.dumps(s))
        assert np.array_equal(s(p), s2(p)), type(s).__name__
        lo, hi = p[:50] - 0.1, p[:50] + 0.1
        assert all(np.array_equal(a, b) for a, b in zip(s.interval(lo, hi), s2.interval(lo, hi)))
    sm2 = pickle.loads(cloudpickle.dumps(sm))
    assert np.array_equal(sm2.displacement(p), sm.displacement(p))


def test_ply_stream_shares_vertices_on_tile_faces(tmp_path):
    # two triangles in neighbouring tiles that share the edge on the tile face x = TILE
    t = float(TILE)
    s = PlyStream(tmp_path / "two.ply", 1.0)
    s.add((0, 0, 0), np.array([[t, 1, 1], [t, 2, 1], [t - 0.5, 1.5, 1]]), np.array([[0, 1, 2]]))
    s.add((TILE, 0, 0), np.array([[t, 2, 1], [t, 1, 1], [t + 0.5, 1.5, 1]]), np.array([[0, 1, 2]]))
    s.close()
    m = volcsg.load_mesh(tmp_path / "two.ply")
    assert len(m.vertices) == 4 and len(m.faces) == 2
