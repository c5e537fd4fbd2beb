"""Our marching cubes kernel (volcsg.meshing.cubes) against scikit-image's and on
hostile samples: closed, 2-manifold, consistently wound, the same vertices."""
import manifold3d as m3d
import numba
import numpy as np
import pytest
from skimage.measure import marching_cubes

from volcsg.meshing import cubes
from volcsg.meshing.bricks import brick_triangles
from volcsg.meshing.topology import edge_counts


def _ellipsoid(n=40):
    x = np.linspace(-1.2, 1.2, n)
    X, Y, Z = np.meshgrid(x, x, x, indexing="ij")
    a = 1 - np.sqrt(X ** 2 + Y ** 2 + (1.3 * Z) ** 2) + 0.05 * np.sin(9 * X) * np.cos(7 * Y)
    return a.astype(np.float32)


def _noise(seed, shape=(18, 19, 20)):
    a = np.random.default_rng(seed).standard_normal(shape).astype(np.float32)
    a[[0, -1]] = -1
    a[:, [0, -1]] = -1
    a[:, :, [0, -1]] = -1
    return a


def _proven(v, f):
    """Edge census and manifold3d on a brick's output (reversed to outward winding)."""
    out = f[:, ::-1].astype(np.int64)
    man = m3d.Manifold(m3d.Mesh(vert_properties=np.ascontiguousarray(v, np.float32),
                                tri_verts=out.astype(np.uint32)))
    return edge_counts(out), man.status().name, man


def _volume(v, f):
    a, b, c = (v[f[:, k]].astype(np.float64) for k in range(3))
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def test_same_vertices_as_scikit_image_and_same_winding():
    a = _ellipsoid()
    v, f = brick_triangles(a, 1e-5)
    v2, f2, _, _ = marching_cubes(a, level=0.0, allow_degenerate=False)
    assert v.dtype == np.float32 and f.dtype == np.int32
    np.testing.assert_array_equal(v[np.lexsort(v.T[::-1])], v2[np.lexsort(v2.T[::-1])])
    assert len(f) == len(f2)
    assert _volume(v, f) < 0 and _volume(v2, f2) < 0            # both wound inward
    assert abs(_volume(v, f) / _volume(v2, f2) - 1) < 1e-4
    census, status, man = _proven(v, f)
    assert census == (0, 0, 0) and status == "NoError" and man.genus() == 0


@pytest.mark.parametrize("seed", range(4))
def test_noise_meshes_closed_and_manifold(seed):
    # every face ambiguity and loop shape occurs in unit noise
    v, f = brick_triangles(_noise(seed), 1e-6)
    census, status, _ = _proven(v, f)
    assert census == (0, 0, 0)
    assert status == "NoError"
    assert len(np.unique(np.sort(f, axis=1), axis=0)) == len(f)   # no face twice


def test_centre_vertices_only_where_an_ear_would_cross_a_face():
    a = _noise(7)
    v, f = brick_triangles(a.copy(), 1e-6)
    on_edges = np.count_nonzero(np.sum(v != np.round(v), axis=1) == 1)
    inside = len(v) - on_edges
    assert on_edges == sum(int(np.count_nonzero((np.diff(a > 0, axis=k)))) for k in range(3))
    assert 0 < inside < on_edges / 10         # the centres are few, and strictly inside cells
    centres = v[np.sum(v != np.round(v), axis=1) != 1]
    assert np.all(centres != np.round(centres))


def test_two_bricks_share_their_face_exactly():
    # the face decider and the edge vertices depend only on the shared samples
    a = _noise(3, (30, 12, 12))
    left, right = a[:16].copy(), a[15:].copy()
    vl, fl = brick_triangles(left, 1e-6)
    vr, fr = brick_triangles(right, 1e-6)
    face_l = {tuple(p[1:]) for p in vl if p[0] == 15}
    face_r = {tuple(p[1:]) for p in vr if p[0] == 0}
    assert face_l == face_r and face_l
    vw, fw = brick_triangles(a.copy(), 1e-6)
    assert len(fl) + len(fr) == len(fw)


def test_output_does_not_depend_on_threads():
    a = _noise(5, (40, 30, 20))
    v2, f2 = brick_triangles(a.copy(), 1e-6)
    old = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        v1, f1 = brick_triangles(a.copy(), 1e-6)
    finally:
        numba.set_num_threads(old)
    np.testing.assert_array_equal(v1, v2)
    np.testing.assert_array_equal(f1, f2)


def test_nudge_and_trivial_bricks():
    a = np.full((5, 5, 5), 0.5, np.float32)
    assert brick_triangles(a, 1e-3) is None
    a[2, 2, 2] = 0.0                           # 0 counts as inside: still no surface
    assert brick_triangles(a, 1e-3) is None and a[2, 2, 2] == np.float32(1e-3)
    a[2, 2, 2] = -1e-4                         # nudged to -eps: a tiny closed surface
    v, f = brick_triangles(a, 1e-3)
    assert a[2, 2, 2] == np.float32(-1e-3) and len(f) == 8
    assert brick_triangles(np.ones((1, 5, 5), np.float32), 1e-3) is None
    with pytest.raises(TypeError):
        brick_triangles(np.ones((5, 5, 5)), 1e-3)


@pytest.mark.parametrize("seed,negate", [(0, False), (1, False), (2, True), (3, True)])
def test_one_pass_nudge_and_row_spans_equal_the_two_passes(seed, negate):
    """The mesher's one pass (nudge and the rows' sign spans, negating OpenVDB's values
    where asked) equals the passes it replaced (their numpy references below)."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(17, 13, 40)).astype(np.float32)
    a[rng.random(a.shape) < 0.2] = 0.0                     # zeros and near-zeros to nudge
    a[rng.random(a.shape) < 0.2] *= np.float32(1e-4)
    a[3] = 1.0                                             # rows of one sign, and an end change
    a[4, :, -1] = -1.0
    eps = np.float32(1e-3)
    b = a.copy()
    rows = np.empty(a.shape[:2] + (3,), np.int32)
    if negate:
        np.negative(a, out=a)                              # as OpenVDB holds it
    both = cubes._nudge_rows(a, eps, rows, negate)
    assert both == _nudge(b, eps)
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(rows, _row_signs(b))


def _nudge(a, eps):
    """The two passes' reference, numpy: |a| < eps to +-eps (0 to +eps), in place; True
    when both signs are left."""
    small = np.abs(a) < eps
    a[small] = np.where(a[small] < 0, -eps, eps)
    return bool((a > 0).any() and (a <= 0).any())


def _row_signs(a):
    """Per row: the first k whose sign differs from the first sample's (nz if none), the
    last k whose sign differs from the last sample's (-1 if none), the ends' signs."""
    s = a > 0
    nz = a.shape[2]
    d0 = s != s[..., :1]
    d1 = s != s[..., -1:]
    first = np.where(d0.any(-1), d0.argmax(-1), nz)
    last = np.where(d1.any(-1), nz - 1 - d1[..., ::-1].argmax(-1), -1)
    return np.stack([first, last, s[..., 0] | (s[..., -1].astype(np.int64) << 1)], axis=-1)
