"""Sparse sampling onto OpenVDB: exact values, proven skipping, band, budget, files."""
import numpy as np
import pytest

import volcsg
from volcsg.errors import BoundsError, EmptyResultError, MemoryBudgetError, MeshFileError, ParameterError
from volcsg.sampling.octree import BLOCK


def _active_values(grid, shape):
    """(world points, stored F-rep values) of every voxel in the active bounding box."""
    lo, hi = grid.index_bbox()
    vals = grid.values(lo, hi - lo + 1)
    idx = np.stack(np.meshgrid(*[np.arange(lo[k], hi[k] + 1) for k in range(3)], indexing="ij"), -1)
    return idx.reshape(-1, 3) * grid.voxel_size, vals.reshape(-1)


def test_stored_values_are_the_field_and_signs_hold_everywhere():
    s = volcsg.torus(1.0, 0.35) - volcsg.sphere(0.4, (1.0, 0, 0.3))
    g = volcsg.sample(s, 0.05)
    p, stored = _active_values(g, s)
    f = s(p)
    near = np.abs(f) < g.band * g.voxel_size
    # inside the band the grid holds the exact field (float32)
    assert np.allclose(stored[near], f[near], atol=1e-6)
    # everywhere else (inactive voxels) the sign is still right
    assert np.array_equal(np.sign(stored[~near]), np.sign(f[~near]))


def test_sampling_is_sparse_and_grows_with_area():
    s = volcsg.sphere(1.0)
    a = volcsg.sample(s, 0.02).stats
    b = volcsg.sample(s, 0.01).stats
    assert b["active_blocks"] < b["domain_blocks"] / 4
    growth = b["evaluated_points"] / a["evaluated_points"]
    assert 2.5 < growth < 5.5          # ~4x per halving (area), not 8x (volume)
    assert b["dense_points"] / a["dense_points"] > 7


def test_every_voxel_within_the_band_is_active():
    s = volcsg.box((1.0, 0.7, 0.5), rounding=0.1).rotate((1, 2, 3), 25)
    g = volcsg.sample(s, 0.03, band=2)
    lo, hi = g.index_bbox()
    acc = g.vdb_grid.getConstAccessor()
    rng = np.random.default_rng(0)
    idx = rng.integers(lo - 3, hi + 4, size=(20000, 3))
    f = s(idx * g.voxel_size)
    band = np.abs(f) < 2 * g.voxel_size   # distance field: |f| is the distance
    for ijk in idx[band][:3000]:
        assert acc.isValueOn(tuple(int(x) for x in ijk))


def test_interval_skips_only_provably_empty_blocks():
    # a shape without a Lipschitz constant or intervals must be sampled densely
    class Opaque(volcsg.Shape):
        def __init__(self):
            super().__init__(((-1, -1, -1), (1, 1, 1)))

        def _eval(self, p):
            return 0.9 - np.linalg.norm(p, axis=1)

    g = volcsg.sample(Opaque(), 0.1)
    assert g.stats["active_blocks"] == g.stats["domain_blocks"]
    assert volcsg.validate(volcsg.mesh(g)).ok


def test_vdb_round_trip(tmp_path):
    s = volcsg.sphere(1.0) - volcsg.cylinder(0.3, 3.0)
    g = volcsg.sample(s, 0.05)
    path = tmp_path / "part.vdb"
    g.save(path)
    back = volcsg.load_grid(path)
    assert back.voxel_size == pytest.approx(0.05)
    assert back.band == g.band
    # the file is a narrow-band level set (Grid.save): only the band is active, every
    # value within +-background, divided by its gradient norm (about 1 for this distance
    # field but near its sharp edges), the same surface
    assert back.active_voxels < g.active_voxels
    lo, hi = g.index_bbox()
    a, b = g.values(lo, hi - lo + 1), back.values(lo, hi - lo + 1)
    bg = g.band * g.voxel_size
    assert np.all(np.abs(b) <= bg + 1e-7)
    near = np.abs(a) < 0.5 * bg
    close = np.abs(a[near] - b[near]) < 0.02 * g.voxel_size      # all but the kinks (the edges)
    assert close.mean() > 0.9
    assert np.array_equal(np.sign(a), np.sign(b))
    m1, m2 = volcsg.mesh(g), volcsg.mesh(back)
    from scipy.spatial import cKDTree
    assert len(m1.faces) == len(m2.faces) and len(m1.vertices) == len(m2.vertices)
    shift = cKDTree(m1.vertices).query(m2.vertices)[0]
    assert np.median(shift) < 1e-3 * g.voxel_size and shift.max() < 0.15 * g.voxel_size   # most at the edges
    r1, r2 = volcsg.validate(m1), volcsg.validate(m2)
    assert r2.ok and r2.genus == r1.genus and r2.volume == pytest.approx(r1.volume, rel=1e-3)


def test_load_grid_errors(tmp_path):
    with pytest.raises(MeshFileError, match="no such file"):
        volcsg.load_grid(tmp_path / "missing.vdb")
    bad = tmp_path / "bad.vdb"
    bad.write_bytes(b"this is not a vdb file")
    with pytest.raises(MeshFileError, match="bad.vdb"):
        volcsg.load_grid(bad)


def test_memory_budget_stops_before_allocating():
    with pytest.raises(MemoryBudgetError, match="over the budget"):
        volcsg.sample(volcsg.sphere(1.0), 0.001, memory_budget=50 * 2 ** 20)


def test_sample_argument_errors():
    s = volcsg.sphere(1.0)
    with pytest.raises(ParameterError, match="voxel_size must be positive"):
        volcsg.sample(s, 0.0)
    with pytest.raises(ParameterError, match="band must be"):
        volcsg.sample(s, 0.1, band=0)
    with pytest.raises(ParameterError, match="bounds must be finite with lo < hi"):
        volcsg.sample(s, 0.1, bounds=((0, 0, 0), (0, 1, 1)))
    with pytest.raises(ParameterError, match="takes a Shape"):
        volcsg.sample("sphere", 0.1)
    with pytest.raises(BoundsError, match="unbounded"):
        volcsg.sample(~s, 0.1)
    with pytest.raises(EmptyResultError, match="no surface"):
        volcsg.sample(s - volcsg.sphere(2.0), 0.1)


def test_explicit_bounds_sample_an_unbounded_shape():
    s = volcsg.sphere(1.0) & volcsg.halfspace((0, 0, 0), (1, 1, 1))
    plane = volcsg.halfspace((0, 0, 0.2), (0, 0, 1)) & volcsg.sphere(1.5)
    g = volcsg.sample(plane, 0.05, bounds=((-1.6, -1.6, -1.6), (1.6, 1.6, 1.6)))
    rep = volcsg.validate(volcsg.mesh(g))
    assert rep.ok
    assert volcsg.validate(volcsg.mesh(volcsg.sample(s, 0.05))).volume == pytest.approx(2 / 3 * np.pi, rel=0.01)


def test_leaf_blocks_align_with_openvdb_leaves():
    g = volcsg.sample(volcsg.sphere(0.5, (0.33, 0.1, -0.2)), 0.02)
    assert g.vdb_grid.activeVoxelCount() <= g.stats["active_blocks"] * BLOCK ** 3
    assert g.vdb_grid.leafCount() == g.stats["active_leaves"]


def _break_uniform_leaves(v, missing, ijk):
    """The numpy form write_block had: one sample of every whole 8^3 leaf of ``v`` that
    holds a single sampled value moved a float32 step towards zero, in place."""
    start = [(-int(i)) % 8 for i in ijk]
    n = [(v.shape[k] - start[k]) // 8 for k in range(3)]
    if min(n) <= 0:
        return
    box = (slice(start[0], start[0] + 8 * n[0]), slice(start[1], start[1] + 8 * n[1]),
           slice(start[2], start[2] + 8 * n[2]))
    leaves = v[box].reshape(n[0], 8, n[1], 8, n[2], 8)
    gaps = missing[box].reshape(n[0], 8, n[1], 8, n[2], 8).any(axis=(1, 3, 5))
    uniform = np.argwhere((leaves.min(axis=(1, 3, 5)) == leaves.max(axis=(1, 3, 5))) & ~gaps)
    for a, b, c in uniform:
        x, y, z = start[0] + 8 * a, start[1] + 8 * b, start[2] + 8 * c
        v[x, y, z] = np.nextafter(v[x, y, z], np.float32(0))


def test_the_block_kernel_equals_the_numpy_path_bit_for_bit():
    # write_block's numba pass against the numpy form it replaced
    from volcsg.sampling._leaves import to_vdb
    rng = np.random.default_rng(0)
    for trial in range(30):
        shape = tuple(int(n) for n in rng.integers(5, 40, 3))
        vals = rng.choice([0.1, -0.1, 0.3, -0.3], size=shape).astype(np.float32)
        if trial % 3 == 0:
            vals[:] = np.float32(-0.3)                   # uniform leaves, equal to -background
        if trial % 3 == 1:
            vals[rng.random(shape) < 0.01] = np.nan      # missing samples
        if trial % 5 == 0:
            vals += (rng.standard_normal(shape) * 0.01).astype(np.float32)
        ijk = tuple(int(i) for i in rng.integers(-20, 20, 3))
        bg = np.float32(0.3)
        missing = np.isnan(vals)
        ref = np.where(missing, 0.3, -vals).astype(np.float32)
        hit = (ref == bg) & ~missing
        ref[hit] = np.nextafter(bg, np.float32(0))
        _break_uniform_leaves(ref, missing, ijk)
        out = np.empty(shape, np.float32)
        to_vdb(vals, bg, np.nextafter(bg, np.float32(0)), np.array([(-i) % 8 for i in ijk]), out)
        assert np.array_equal(ref.view(np.int32), out.view(np.int32))


def test_a_value_that_overflows_float32_names_its_first_point():
    class Huge(volcsg.Shape):
        lipschitz = 1.0

        def __init__(self):
            super().__init__(((-1, -1, -1), (1, 1, 1)))

        def _eval(self, p):
            v = 0.5 - np.linalg.norm(p, axis=1)
            v[p[:, 0] > 0.3] = 1e300                     # finite in float64, inf in float32
            return v
    with pytest.raises(ParameterError, match=r"evaluates to inf at \[0\.3, -0\.6, -0\.6\]"):
        volcsg.sample(Huge(), 0.05)
