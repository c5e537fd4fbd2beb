"""Shapes from data: elevation maps ``z = f(x, y) >= 0`` (the paper's tooth data).

``elevation(heights, spacing, origin, base)`` is the solid between ``z0 + base`` and
``z0 + h(x, y)`` over the map's rectangle, where ``h`` is the cubic B-spline
interpolant of the heights (C2, so at least the C1 the paper's blend needs).  Its
field is ``min(h(x, y) - z, z - base, distance to the rectangle's sides)``.

Proven intervals: a B-spline lies in the convex hull of its coefficients, so over
any box ``h`` is bounded by the min/max of the coefficients whose supports meet the
box's footprint (sliding-window min/max of the coefficient array).
"""
from __future__ import annotations

from pathlib import Path
import os

import numpy as np
from numpy.typing import ArrayLike

from ..errors import MeshFileError, ParameterError
from .base import Shape, positive, vec3


_PAD = 3  # samples of edge padding around the map before computing spline coefficients


class Elevation(Shape):
    """Field of the solid under a height map (see the module docstring).

    ``f(p) = min(h(x, y) - z, z - base, distance to the rectangle's sides)`` with
    ``z = p_z - origin[2]`` and ``h`` the cubic B-spline interpolant of the
    edge-padded heights.  Built by :func:`elevation` and :func:`load_elevation`.

    Raises
    ------
    ParameterError
        From the constructor, if no spline coefficient rises above ``base``.

    Notes
    -----
    Bounds: the map's rectangle in x and y, ``origin[2] + base`` to ``origin[2]`` plus
    the largest spline coefficient in z.  The interval over a box bounds ``h`` by the
    min/max of the coefficients whose supports meet the box's footprint (convex-hull
    property), read from cached sliding-window min/max filters.
    """

    def __init__(self, heights, spacing, origin, base):
        ny, nx = heights.shape
        self.heights = heights
        self.spacing = spacing  # (sx, sy)
        self.origin = origin
        self.base = base
        self.shape2d = (ny, nx)
        from scipy import ndimage        # 0.1 s to import: only where an elevation map is made

        padded = np.pad(heights, _PAD, mode="edge")
        self.coeffs = ndimage.spline_filter(padded, order=3, mode="mirror")
        self._windows = {}
        x0, y0, z0 = origin
        self.x1 = x0 + (nx - 1) * spacing[0]
        self.y1 = y0 + (ny - 1) * spacing[1]
        top = float(self.coeffs.max())
        if top <= base:
            raise ParameterError(f"elevation data never rises above base ({base:g}); max height {heights.max():g}")
        super().__init__(((x0, y0, z0 + base), (self.x1, self.y1, z0 + top)))

    def _uv(self, x, y):
        """Coefficient-array indices (column u, row v) of clamped map coordinates."""
        x0, y0, _ = self.origin
        u = (np.clip(x, x0, self.x1) - x0) / self.spacing[0] + _PAD
        v = (np.clip(y, y0, self.y1) - y0) / self.spacing[1] + _PAD
        return u, v

    def height(self, x, y):
        """Interpolated height ``h(x, y)`` above ``z0`` (clamped to the map's rectangle).

        Parameters
        ----------
        x, y : array_like of float
            World coordinates (broadcast against each other).  Points outside the map's
            rectangle take the height at the nearest point of its border.

        Returns
        -------
        ndarray of float64
            Heights above ``origin[2]`` in world units, of the broadcast shape of ``x``
            and ``y``.
        """
        from .spline_kernel import heights     # loads numba: only when evaluated

        x, y = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
        out = np.empty(x.size)
        x0, y0, _ = self.origin
        heights(np.ascontiguousarray(self.coeffs, dtype=np.float64), np.ascontiguousarray(x.reshape(-1)),
                np.ascontiguousarray(y.reshape(-1)), float(x0), float(y0), float(self.x1), float(self.y1),
                float(self.spacing[0]), float(self.spacing[1]), float(_PAD), out)
        return out.reshape(x.shape)

    def _sides(self, x, y):
        x0, y0, _ = self.origin
        return np.minimum(np.minimum(x - x0, self.x1 - x), np.minimum(y - y0, self.y1 - y))

    def _eval(self, p):
        z = p[:, 2] - self.origin[2]
        top = self.height(p[:, 0], p[:, 1]) - z
        return np.minimum(np.minimum(top, z - self.base), self._sides(p[:, 0], p[:, 1]))

    def __getstate__(self):
        state = dict(self.__dict__)
        state["_windows"] = {}          # a cache of filtered copies: rebuilt where it is used
        return state

    def _window(self, wv, wu):
        key = (wv, wu)
        if key not in self._windows:
            from scipy import ndimage

            o = (-(wv // 2), -(wu // 2))  # window [k, k + w) along each axis
            self._windows[key] = (
                ndimage.minimum_filter(self.coeffs, size=(wv, wu), mode="nearest", origin=o),
                ndimage.maximum_filter(self.coeffs, size=(wv, wu), mode="nearest", origin=o))
        return self._windows[key]

    def _interval(self, lo, hi):
        ulo, vlo = self._uv(lo[:, 0], lo[:, 1])
        uhi, vhi = self._uv(hi[:, 0], hi[:, 1])
        n0, n1 = self.coeffs.shape
        ku0 = np.clip(np.floor(ulo).astype(np.int64) - 1, 0, n1 - 1)
        ku1 = np.clip(np.floor(uhi).astype(np.int64) + 2, 0, n1 - 1)
        kv0 = np.clip(np.floor(vlo).astype(np.int64) - 1, 0, n0 - 1)
        kv1 = np.clip(np.floor(vhi).astype(np.int64) + 2, 0, n0 - 1)
        # each box reads the min/max filter whose window is its own cells: the bound of a
        # box does not depend on the other boxes asked with it
        wu, wv = ku1 - ku0 + 1, kv1 - kv0 + 1
        hmin, hmax = np.empty(len(lo)), np.empty(len(lo))
        keys, inv = np.unique(wv * (n1 + 1) + wu, return_inverse=True)
        for j, key in enumerate(keys):
            sel = inv == j
            cmin, cmax = self._window(int(key // (n1 + 1)), int(key % (n1 + 1)))
            hmin[sel], hmax[sel] = cmin[kv0[sel], ku0[sel]], cmax[kv0[sel], ku0[sel]]
        z0 = self.origin[2]
        zlo, zhi = lo[:, 2] - z0, hi[:, 2] - z0
        x0, y0, _ = self.origin
        side_hi = np.minimum(np.minimum(hi[:, 0] - x0, self.x1 - lo[:, 0]),
                             np.minimum(hi[:, 1] - y0, self.y1 - lo[:, 1]))
        side_lo = np.minimum(np.minimum(lo[:, 0] - x0, self.x1 - hi[:, 0]),
                             np.minimum(lo[:, 1] - y0, self.y1 - hi[:, 1]))
        flo = np.minimum(np.minimum(hmin - zhi, zlo - self.base), side_lo)
        fhi = np.minimum(np.minimum(hmax - zlo, zhi - self.base), side_hi)
        return flo, fhi


def _spacing2(spacing):
    if np.ndim(spacing) == 0:
        s = positive(spacing, "spacing")
        return (s, s)
    s = np.asarray(spacing, dtype=np.float64).reshape(-1)
    if s.shape != (2,) or not np.all(np.isfinite(s)) or np.any(s <= 0):
        raise ParameterError(f"spacing must be a positive number or two, got {spacing!r}")
    return (float(s[0]), float(s[1]))


def check_heights(heights, source="heights"):
    """Return ``heights`` as a finite, non-negative 2-D float64 array, or raise naming ``source``.

    Parameters
    ----------
    heights : (ny, nx) array_like of number
        Height samples.
    source : str
        What to name in error messages (a file name, for example).

    Returns
    -------
    (ny, nx) ndarray of float64
        A new array.

    Raises
    ------
    ParameterError
        If ``heights`` is not 2-D, is smaller than 4x4, is not numeric, holds a NaN or
        infinity (the message names the first one's row and column) or a negative value.
    """
    h = np.asarray(heights)
    if h.ndim != 2 or min(h.shape) < 4:
        raise ParameterError(f"{source}: elevation data must be a 2-D array of at least 4x4, got shape {h.shape}")
    if not np.issubdtype(h.dtype, np.number):
        raise ParameterError(f"{source}: elevation data must be numeric, got {h.dtype}")
    h = h.astype(np.float64)
    bad = ~np.isfinite(h)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise ParameterError(f"{source}: elevation data has {int(bad.sum())} NaN or infinite value(s), "
                             f"the first at row {r}, column {c}")
    if h.min() < 0:
        raise ParameterError(f"{source}: elevation heights must be >= 0 (z = f(x, y) >= 0), min is {h.min():g}")
    return h


def elevation(heights: ArrayLike, spacing: float | ArrayLike, origin: ArrayLike = (0.0, 0.0, 0.0), base: float = 0.0) -> Shape:
    """The solid under a height map.

    Parameters
    ----------
    heights : (ny, nx) array_like
        Heights ``>= 0`` above ``origin[2]``; row ``i``, column ``j`` lies at
        ``x = origin[0] + j * sx``, ``y = origin[1] + i * sy``.  At least 4x4.
    spacing : float or (sx, sy)
        Sample spacing in world units.
    origin : (3,) array_like
        World position of sample ``[0, 0]`` at height zero.
    base : float
        Height of the solid's flat bottom above ``origin[2]``; the solid is where
        ``base < z - origin[2] < h(x, y)`` inside the map's rectangle.

    Returns
    -------
    Shape
        An :class:`Elevation` over the rectangle ``origin[:2]`` to
        ``origin[:2] + ((nx - 1) sx, (ny - 1) sy)``.

    Raises
    ------
    ParameterError
        If ``heights`` fails :func:`check_heights`, ``spacing`` is not one or two
        finite positive numbers, ``origin`` is not three finite numbers, ``base`` is
        negative or not finite, or the heights never rise above ``base``.

    Notes
    -----
    ``h`` is the cubic B-spline interpolant (C2) of the heights, padded by 3 samples of
    edge values; ``f = min(h(x, y) - z, z - base, distance to the rectangle's sides)``.
    """
    h = check_heights(heights)
    return Elevation(h, _spacing2(spacing), vec3(origin, "origin"),
                     positive(base, "base", allow_zero=True))


HEIGHT_FORMATS = (".npy", ".csv", ".png", ".tif", ".tiff")

MAX_HEIGHT_CELLS = 16384 ** 2     # the most samples a height-map file may claim (2^28)
MAX_CSV_BYTES = 64 * 1024 ** 2    # the largest .csv height map read
_IMAGE_MODES = ("L", "I", "I;16", "I;16L", "I;16B", "I;16N", "F")


def _cells_ok(path, shape, dtype):
    """Refuse a claimed shape or dtype before anything is decoded."""
    if len(shape) > 2:
        raise MeshFileError(f"{path}: elevation data must be 2-D, the file claims shape {tuple(shape)}")
    if dtype.kind not in "iuf":
        raise MeshFileError(f"{path}: elevation data must be real numbers, the file holds {dtype} "
                            f"({'complex' if dtype.kind == 'c' else 'not numeric'})")
    n = int(np.prod([int(d) for d in shape], dtype=object)) if len(shape) else 1
    if n > MAX_HEIGHT_CELLS:
        raise MeshFileError(f"{path}: the file claims {' x '.join(map(str, shape))} = {n} samples, "
                            f"more than the {MAX_HEIGHT_CELLS} (16384^2) a height map may have")
    return n


def _read_npy(path):
    """A .npy array, its header (shape, dtype, size) checked before the data are read."""
    with open(path, "rb") as fh:
        try:
            version = np.lib.format.read_magic(fh)
            if version == (1, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_1_0(fh, max_header_size=10000)
            elif version in ((2, 0), (3, 0)):
                shape, fortran, dtype = np.lib.format.read_array_header_2_0(fh, max_header_size=10000)
            else:
                raise ValueError(f"unsupported .npy version {version}")
        except (ValueError, SyntaxError, TypeError) as e:
            raise MeshFileError(f"{path}: cannot read elevation data: {' '.join(str(e).split())}") from None
        n = _cells_ok(path, shape, dtype)
        need, have = n * dtype.itemsize, path.stat().st_size - fh.tell()
    if have < need:
        raise MeshFileError(f"{path}: truncated: shape {shape} of {dtype} needs {need} bytes of data, "
                            f"the file has {have}")
    return np.load(path, allow_pickle=False)


def _read_png(path):
    """A greyscale PNG's pixels, its size and mode checked on the lazily opened header."""
    from PIL import Image

    with open(path, "rb") as fh:
        head = fh.read(24)
    if head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR":   # before Pillow's own limit
        _cells_ok(path, (int.from_bytes(head[20:24], "big"), int.from_bytes(head[16:20], "big")),
                  np.dtype(np.uint8))
    with Image.open(path) as im:
        w, h = im.size
        _cells_ok(path, (h, w), np.dtype(np.uint8))
        if im.mode not in _IMAGE_MODES:
            raise MeshFileError(f"{path}: elevation images must be greyscale (L, I;16, I or F), "
                                f"this one is {im.mode}")
        im.load()
        return np.array(im)


def _read_tiff(path):
    """A TIFF's first series, its shape and dtype checked before it is decoded."""
    import logging

    import tifffile

    log = logging.getLogger("tifffile")
    level, log.level = log.level, logging.CRITICAL   # its warnings would be more lines on stderr
    try:
        with tifffile.TiffFile(path) as tif:
            if not tif.series:
                raise MeshFileError(f"{path}: cannot read elevation data: no image in the file")
            series = tif.series[0]
            _cells_ok(path, series.shape, np.dtype(series.dtype))
            return series.asarray()
    finally:
        log.level = level


def _read_csv(path):
    """A comma-separated table; an empty field is NaN (a hole), any other text is an error."""
    if path.stat().st_size > MAX_CSV_BYTES:
        raise MeshFileError(f"{path}: {path.stat().st_size} bytes, larger than the {MAX_CSV_BYTES} "
                            f"a .csv height map may have (use .npy)")
    rows = []
    with open(path, "rb") as fh:
        for no, raw in enumerate(fh, 1):
            if not raw.strip():
                continue
            try:
                rows.append(np.array([float(f) if f.strip() else np.nan for f in raw.split(b",")]))
            except ValueError:
                bad = next(f for f in raw.split(b",") if f.strip() and not _is_float(f))
                raise MeshFileError(f"{path}: line {no}: {bad.strip()[:40].decode('latin-1')!r} "
                                    f"is not a number") from None
            if len(rows[-1]) != len(rows[0]):
                raise MeshFileError(f"{path}: line {no}: {len(rows[-1])} fields, the first row has "
                                    f"{len(rows[0])}")
    if not rows:
        raise MeshFileError(f"{path}: no elevation data (empty file)")
    return np.array(rows, dtype=np.float64)


def _is_float(text):
    try:
        float(text)
    except ValueError:
        return False
    return True


_READERS = {".npy": _read_npy, ".csv": _read_csv, ".png": _read_png, ".tif": _read_tiff, ".tiff": _read_tiff}


def read_height_map(path, scale=1.0):
    """The raw 2-D array of a height-map file times ``scale``.

    NaNs are kept: they are the holes :func:`volcsg.restoration.fill.fill_height_map`
    fills (see :func:`check_heights`).  The file's dimensions and type are checked
    before its data are decoded: at most :data:`MAX_HEIGHT_CELLS` (16384^2) samples,
    at most 2 dimensions, real numbers (no complex, object or text arrays).

    Parameters
    ----------
    path : str or Path
        A ``.npy``, ``.csv`` (comma-separated; empty fields read as NaN, at most
        :data:`MAX_CSV_BYTES`), ``.png`` (greyscale, read with Pillow, typically
        16-bit) or ``.tif``/``.tiff`` file.
    scale : float
        World units per stored unit (> 0).

    Returns
    -------
    ndarray of float64
        The file's array times ``scale``; whether it is 2-D and at least 4x4 is not
        checked here.

    Raises
    ------
    MeshFileError
        If ``path`` is not a file, its extension is not one of the formats, the reader
        fails, the file claims too many samples or more than 2 dimensions, holds
        complex or non-numeric data, or an infinite height (the message names the file).
    ParameterError
        If ``scale`` is not a finite positive number.
    """
    path = Path(path)
    if not path.is_file():
        raise MeshFileError(f"{path}: no such elevation file")
    ext = path.suffix.lower()
    if ext not in HEIGHT_FORMATS:
        raise MeshFileError(f"{path}: unknown elevation format {ext!r} (use .npy, .csv, .png, .tif)")
    scale = positive(scale, "scale")
    try:
        data = np.asarray(_READERS[ext](path))
    except MeshFileError:
        raise
    except (ValueError, OSError, SyntaxError, EOFError, MemoryError) as e:
        raise MeshFileError(f"{path}: cannot read elevation data: {' '.join(str(e).split())}") from None
    except Exception as e:  # noqa: BLE001 - Pillow's DecompressionBombError and the like
        raise MeshFileError(f"{path}: cannot read elevation data: {type(e).__name__}: "
                            f"{' '.join(str(e).split())}") from None
    _cells_ok(path, data.shape, data.dtype)
    with np.errstate(over="ignore"):
        out = data.astype(np.float64) * scale
    inf = np.isinf(out)
    if inf.any():
        r = np.argwhere(inf)[0]
        raise MeshFileError(f"{path}: {int(inf.sum())} infinite height(s), the first at index "
                            f"{tuple(int(i) for i in r)} (a hole is NaN, not infinity)")
    return out


def load_elevation(path: str | os.PathLike, spacing: float | ArrayLike, origin: ArrayLike = (0.0, 0.0, 0.0),
                   base: float = 0.0, scale: float = 1.0) -> Shape:
    """Read a height map and build the solid under it.

    The file is read by :func:`read_height_map` (``.npy``, ``.csv``, 16-bit ``.png`` or
    ``.tif``); heights are multiplied by ``scale`` (world units per stored unit), then
    checked by :func:`check_heights` and passed to :func:`elevation`.

    Parameters
    ----------
    path : str or Path
        The height-map file.
    spacing : float or (sx, sy)
        Sample spacing in world units.
    origin : (3,) array_like
        World position of sample ``[0, 0]`` at height zero.
    base : float
        Height of the flat bottom above ``origin[2]``.
    scale : float
        World units per stored unit (> 0).

    Returns
    -------
    Shape
        An :class:`Elevation`.

    Raises
    ------
    MeshFileError
        If the file is missing, of an unknown format or unreadable, claims more than
        :data:`MAX_HEIGHT_CELLS` samples or 2 dimensions, or holds complex, non-numeric
        or infinite data (see :func:`read_height_map`).
    ParameterError
        If the data are not a valid height map (error messages name the file) or an
        argument is invalid, as for :func:`elevation`.
    """
    h = check_heights(read_height_map(path, scale), source=str(path))
    return elevation(h, spacing, origin, base)
