"""Elevation data z = f(x, y) >= 0: volume, smoothness, loaders, errors; the molar."""
import hashlib

import numpy as np
import pytest
import tifffile
from PIL import Image

import volcsg
from volcsg.errors import MeshFileError, ParameterError
from conftest import solid_volume


def bump_map(n=41, L=2.0):
    """Heights 0.5 + 0.3 cos(pi x / L) cos(pi y / L) on [-L/2, L/2]^2 (flat at the rim)."""
    x = np.linspace(-L / 2, L / 2, n)
    X, Y = np.meshgrid(x, x)
    return 0.5 + 0.3 * np.cos(np.pi * X / L) * np.cos(np.pi * Y / L), x[1] - x[0]


def test_volume_under_a_height_map():
    h, dx = bump_map()
    s = volcsg.elevation(h, dx, origin=(-1, -1, 0), base=0.1)
    # integral of 0.5 + 0.3 cos cos over [-1, 1]^2 minus the base slab
    exact = 0.5 * 4 + 0.3 * (2 * 2 / np.pi) ** 2 - 0.1 * 4
    vol, rep = solid_volume(s, 0.03)
    assert rep.genus == 0
    assert vol == pytest.approx(exact, rel=0.01)


def test_interpolant_passes_through_the_samples_and_is_smooth():
    h, dx = bump_map(21)
    s = volcsg.elevation(h, dx, origin=(-1, -1, 0))
    x = np.linspace(-1, 1, 21)
    X, Y = np.meshgrid(x, x)
    assert np.allclose(s.height(X.ravel(), Y.ravel()), h.ravel(), atol=1e-9)
    # C1: one-sided slopes agree across a sample line
    e = 1e-6
    for x0 in (-0.3, 0.0, 0.4):
        left = (s.height(x0, 0.1) - s.height(x0 - e, 0.1)) / e
        right = (s.height(x0 + e, 0.1) - s.height(x0, 0.1)) / e
        assert left == pytest.approx(right, abs=1e-4)


def test_sign_at_known_points():
    h, dx = bump_map()
    s = volcsg.elevation(h, dx, origin=(-1, -1, 2.0), base=0.1)
    assert s([(0, 0, 2.5)])[0] > 0            # under the surface (top at 2.8)
    assert s([(0, 0, 2.9)])[0] < 0            # above it
    assert s([(0, 0, 2.05)])[0] < 0           # below the base
    assert s([(1.2, 0, 2.5)])[0] < 0          # beside the map


@pytest.mark.parametrize("ext", ["npy", "csv", "png", "tif"])
def test_loaders_round_trip(tmp_path, ext):
    h, dx = bump_map(17)
    counts = np.round(h * 1000).astype(np.uint16)      # 16-bit heights in micrometres
    path = tmp_path / f"map.{ext}"
    if ext == "npy":
        np.save(path, counts)
    elif ext == "csv":
        np.savetxt(path, counts, delimiter=",", fmt="%d")
    elif ext == "png":
        Image.fromarray(counts).save(path)
    else:
        tifffile.imwrite(path, counts)
    s = volcsg.load_elevation(path, dx, origin=(-1, -1, 0), scale=0.001)
    assert np.allclose(s.heights, counts / 1000.0)
    if ext == "png":
        with Image.open(path) as im:
            assert im.mode.startswith("I")       # really 16-bit, not 8


def test_nan_in_elevation_data_is_an_error(tmp_path):
    h, dx = bump_map(9)
    h[3, 5] = np.nan
    with pytest.raises(ParameterError, match="1 NaN or infinite value.*row 3, column 5"):
        volcsg.elevation(h, dx)
    np.save(tmp_path / "holes.npy", h)
    with pytest.raises(ParameterError, match="holes.npy: elevation data has 1 NaN"):
        volcsg.load_elevation(tmp_path / "holes.npy", dx)


@pytest.mark.parametrize("data, match", [
    (np.zeros((3, 10)), "at least 4x4"),
    (np.zeros(16), "2-D array"),
    (-np.ones((5, 5)), "must be >= 0"),
    (np.zeros((5, 5)), "never rises above base"),
])
def test_bad_elevation_arrays(data, match):
    with pytest.raises(ParameterError, match=match):
        volcsg.elevation(data, 0.1)


def test_loader_errors(tmp_path):
    with pytest.raises(MeshFileError, match="no such elevation file"):
        volcsg.load_elevation(tmp_path / "nope.npy", 0.1)
    (tmp_path / "map.xyz").write_text("1 2 3")
    with pytest.raises(MeshFileError, match="unknown elevation format"):
        volcsg.load_elevation(tmp_path / "map.xyz", 0.1)
    (tmp_path / "broken.png").write_bytes(b"\x89PNG garbage")
    with pytest.raises(MeshFileError, match="broken.png: cannot read"):
        volcsg.load_elevation(tmp_path / "broken.png", 0.1)


def test_molar_is_deterministic_and_meshes_watertight():
    a = volcsg.models.molar_heights(resolution=65)[0]
    b = volcsg.models.molar_heights(resolution=65)[0]
    assert hashlib.sha256(a.tobytes()).hexdigest() == hashlib.sha256(b.tobytes()).hexdigest()
    tooth = volcsg.models.molar(resolution=65)
    lo, hi = tooth.bounds
    assert 6.5 < hi[2] < 8.0 and np.allclose(lo[:2], -5)
    # four cusps: local maxima of the occlusal surface away from the walls
    from scipy.ndimage import maximum_filter
    peaks = (a == maximum_filter(a, size=9)) & (a > 0.8 * a.max())
    assert peaks.sum() == 4
    _, rep = solid_volume(tooth, 0.1)
    assert rep.genus == 0 and rep.components == 1


def test_heights_are_scipy_map_coordinates_bit_for_bit():
    # the numba kernel against the scipy call it replaced, inside and outside the map
    from scipy import ndimage
    rng = np.random.default_rng(3)
    e = volcsg.elevation(rng.random((37, 53)), spacing=(0.1, 0.07), origin=(-1.0, 0.5, 0.0))
    x = rng.uniform(-1.5, 5.0, 20000)
    y = rng.uniform(0.0, 3.5, 20000)
    x0, y0, _ = e.origin
    u = (np.clip(x, x0, e.x1) - x0) / e.spacing[0] + 3
    v = (np.clip(y, y0, e.y1) - y0) / e.spacing[1] + 3
    ref = ndimage.map_coordinates(e.coeffs, [v, u], order=3, prefilter=False, mode="nearest")
    np.testing.assert_array_equal(e.height(x, y), ref)
    assert e.height(np.array([[0.0, 0.1]]), np.array([[1.0, 1.1]])).shape == (1, 2)
