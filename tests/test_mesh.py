"""Meshers: watertight, welded, outward; brick seams; genus; both methods agree."""
import numpy as np
import pytest

import volcsg
from volcsg.errors import ParameterError
from volcsg.meshing.mesh import MC_BRICK, Mesh
from volcsg.meshing.topology import edge_counts


def classic():
    return ((volcsg.box(2.0) & volcsg.sphere(1.35))
            - (volcsg.cylinder(0.5, 3, axis=(1, 0, 0)) | volcsg.cylinder(0.5, 3, axis=(0, 1, 0))
               | volcsg.cylinder(0.5, 3)))


@pytest.mark.parametrize("method", ["marching_cubes", "vdb"])
def test_genus_of_torus_and_classic(method):
    t = volcsg.validate(volcsg.mesh(volcsg.sample(volcsg.torus(1.0, 0.3), 0.04), method=method))
    c = volcsg.validate(volcsg.mesh(volcsg.sample(classic(), 0.03), method=method))
    assert t.ok and t.genus == 1 and t.components == 1
    assert c.ok and c.genus == 5 and c.components == 1


def test_brick_seams_leave_no_crack():
    h = 0.01                                    # ~200 voxels across: the brick planes through 0 cut it
    g = volcsg.sample(volcsg.sphere(1.0, (0.013, -0.007, 0.021)), h)
    lo, hi = g.index_bbox()
    assert np.all((hi - lo) > MC_BRICK) and np.all(lo < 0) and np.all(hi > 0)
    m = volcsg.mesh(g)
    boundary, nonmanifold, misoriented = edge_counts(m.faces)
    assert (boundary, nonmanifold, misoriented) == (0, 0, 0)
    rep = volcsg.validate(m)
    assert rep.ok and rep.genus == 0
    assert rep.volume == pytest.approx(4 / 3 * np.pi, rel=0.002)
    # the mesher reads OpenVDB's values raw and negates them in its first pass: the same
    # arrays as meshing the F-rep values that Grid.values reads
    from volcsg.meshing.bricks import brick_triangles
    from volcsg.meshing.mesh import _marching_cubes
    v, f = _marching_cubes(g, False, brick_triangles)
    np.testing.assert_array_equal(v, m.vertices)
    np.testing.assert_array_equal(f, m.faces)


def test_weld_orders_and_merges_as_one_lexicographic_sort():
    """The weld's bucketed, per-core sort gives the rows of one global lexicographic
    sort (np.unique's): negative coordinates, rows equal in x or in x and y, exact
    duplicates across buckets' edges."""
    from volcsg.meshing._weld import weld_sorted
    rng = np.random.default_rng(5)
    v = np.round(rng.uniform(-40, 40, size=(20000, 3)) * 4) / 4       # many ties in each coordinate
    v[::7, 0] = np.floor(v[::7, 0])                                    # on a bucket's lower edge
    v = np.vstack([v, v[rng.integers(0, len(v), 5000)]])               # exact duplicates
    rank = np.empty(len(v), np.int32)
    out = weld_sorted(v, 0.5, rank)
    uniq, inverse = np.unique(v, axis=0, return_inverse=True)
    np.testing.assert_array_equal(out, uniq * 0.5)
    np.testing.assert_array_equal(rank, inverse.reshape(-1))


def test_winding_is_outward_and_vertices_lie_on_the_surface():
    s = volcsg.ellipsoid((1.0, 0.7, 0.5))
    m = volcsg.mesh(volcsg.sample(s, 0.03))
    assert m.signed_volume > 0
    tri = m.vertices[m.faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    c = tri.mean(axis=1)
    assert np.mean(np.einsum("ij,ij->i", n, s.gradient(c)) < 0) > 0.99   # normals oppose grad f
    assert np.abs(s(m.vertices)).max() < 0.03 * 0.1


def test_marching_cubes_and_vdb_mesher_agree():
    s = volcsg.torus(1.0, 0.4) | volcsg.sphere(0.75)   # the ball plugs the hole: genus 0
    g = volcsg.sample(s, 0.04)
    a, b = volcsg.validate(volcsg.mesh(g)), volcsg.validate(volcsg.mesh(g, method="vdb"))
    assert a.ok and b.ok
    assert a.volume == pytest.approx(b.volume, rel=0.005)
    assert a.genus == b.genus
    ad = volcsg.validate(volcsg.mesh(g, method="vdb", adaptivity=0.5))
    assert ad.ok and ad.faces < b.faces


def test_shape_exactly_on_grid_nodes_meshes_cleanly():
    # faces at exact multiples of the voxel size put zeros on grid nodes
    m = volcsg.mesh(volcsg.sample(volcsg.box(1.0), 0.05))
    rep = volcsg.validate(m)
    assert rep.ok and rep.volume == pytest.approx(1.0, rel=0.01)


def test_mesh_argument_errors():
    g = volcsg.sample(volcsg.sphere(1.0), 0.1)
    with pytest.raises(ParameterError, match="method must be"):
        volcsg.mesh(g, method="dual_contouring")
    with pytest.raises(ParameterError, match="adaptivity"):
        volcsg.mesh(g, method="vdb", adaptivity=2)
    with pytest.raises(ParameterError, match="adaptivity applies to method='vdb' only"):
        volcsg.mesh(g, adaptivity=0.5)
    with pytest.raises(ParameterError, match="takes a Grid"):
        volcsg.mesh(volcsg.sphere(1.0))


def test_mesh_type_checks_and_is_frozen():
    with pytest.raises(ParameterError, match="faces index vertices"):
        Mesh(np.zeros((3, 3)), [[0, 1, 3]])
    m = Mesh(np.eye(3), [[0, 1, 2]])
    with pytest.raises(ValueError):
        m.vertices[0, 0] = 5.0
