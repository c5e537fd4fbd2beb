"""Sections: the inside of a shape's z-section as a boolean image, through a pruned quadtree.

:func:`slice` covers the shape's x-y bounds (or a window given by ``bounds=``) with square
pixels: the longer side gets ``N`` pixel centres from edge to edge (``numpy.linspace``), the
shorter as many at the same spacing, centred; the first row at +y, as the Prospero
challenge's renderer and an image viewer expect.  The walk runs on the ``N x N`` square
around the window (pruned at once where it leaves the shape's bounds) and the image is
its middle rows or columns.  Tiles of 128, 32, then 8 pixels are bounded by the shape's interval: a tile proven
inside or outside is filled whole; only undecided 8 x 8 tiles are evaluated, pixel by pixel.  A shape with
an arithmetic form (:func:`volcsg.shapes.program.lower`) runs the whole walk in one numba
kernel that hands each tile's children a tape shortened by the tile's interval; any other
shape walks the same quadtree level by level with its own ``interval`` and values.
"""
from __future__ import annotations

import time

import numpy as np
from numpy.typing import ArrayLike

from ..errors import BoundsError, ParameterError
from ..shapes.base import Shape, number

LEVELS = (128, 32, 8)       # tile edges in pixels: root tiles, ..., leaf tiles evaluated per pixel
                            # (the fastest of 9 choices on the Prospero section at 1024^2)
MAX_RESOLUTION = 32768


def _check(shape, resolution, z, bounds):
    if not isinstance(shape, Shape):
        raise ParameterError(f"slice() takes a Shape, got {type(shape).__name__}")
    if (isinstance(resolution, bool) or not isinstance(resolution, (int, np.integer))
            or not 2 <= resolution <= MAX_RESOLUTION):
        raise ParameterError(f"slice(): resolution must be a whole number of pixels in 2..{MAX_RESOLUTION}, "
                             f"got {resolution!r}")
    z = number(z, "z")
    if bounds is None:
        lo, hi = shape.bounds
        if not (np.all(np.isfinite(lo[:2])) and np.all(np.isfinite(hi[:2]))):
            raise BoundsError(f"slice(): the shape's x-y bounds are not finite ({lo[:2].tolist()} .. "
                              f"{hi[:2].tolist()}); give it bounds (e.g. formula(..., bounds=...)) or "
                              "slice(..., bounds=((x0, y0), (x1, y1)))")
        lo, hi = np.asarray(lo[:2], float), np.asarray(hi[:2], float)
    else:
        try:
            lo, hi = (np.asarray(b, dtype=float).reshape(-1)[:2] for b in bounds)
            ok = len(lo) == 2 and len(hi) == 2
        except (TypeError, ValueError):
            ok = False
        if not ok or not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))) or np.any(hi <= lo):
            raise ParameterError(f"slice(): bounds must be ((x0, y0), (x1, y1)) with finite x0 < x1 and "
                                 f"y0 < y1, got {bounds!r}")
    return int(resolution), float(z), lo, hi


def window(lo, hi, resolution):
    """The square-pixel raster of the x-y window ``lo..hi`` at ``resolution`` pixels along
    its longer side: ``(x0, y0, d, ncols, nrows)``, column ``c`` at ``x0 + c d`` and row
    ``r`` at ``y0 - r d`` (the first row at +y), centred on the window."""
    n = resolution
    ext = hi - lo
    d = float(ext.max()) / (n - 1)
    cols, rows = ((n, min(n, max(2, int(round(ext[1] / d)) + 1))) if ext[0] >= ext[1]
                  else (min(n, max(2, int(round(ext[0] / d)) + 1)), n))
    mid = 0.5 * (lo + hi)
    return float(mid[0] - 0.5 * (cols - 1) * d), float(mid[1] + 0.5 * (rows - 1) * d), d, cols, rows


def slice(shape: Shape, resolution: int, z: float = 0.0, bounds: ArrayLike | None = None,
          stats: dict | None = None) -> np.ndarray:
    """The inside of ``shape``'s section at height ``z`` as a boolean image of square pixels.

    Parameters
    ----------
    shape : Shape
        With finite x-y bounds (or give ``bounds``).
    resolution : int
        ``N``, pixels along the window's longer side (2..32768); the shorter side gets as
        many pixels as fit at the same spacing (a 61 x 41 plate at 512: 512 x 344).
    z : float
        Height of the section.
    bounds : ((x0, y0), (x1, y1)), optional
        The window (a shape's 3-D ``bounds`` do too: their x and y); by default the
        shape's x-y bounds.
    stats : dict, optional
        Filled with ``seconds``, ``pixel`` (the spacing), ``origin`` (the x of column 0
        and the y of row 0), ``pruned`` (whether the shortened-tape kernel ran),
        ``tape_length`` and, for a program, per level ``levels`` (tile edge), ``tiles``
        (undecided tiles) and ``mean_tape`` (mean length of the tapes those tiles hand on).

    Returns
    -------
    (rows, cols) ndarray of bool
        ``image[r, c]`` is True where ``f > 0`` at ``x = x0 + c d``, ``y = y0 - r d``
        (``stats["origin"] = (x0, y0)``, ``stats["pixel"] = d``; the first row at +y);
        ``N x N`` for a square window, as ``linspace`` over it on each axis.

    Raises
    ------
    ParameterError
        If ``shape`` is not a Shape, ``resolution`` is not a whole number in range, ``z``
        is not a finite number or ``bounds`` is not a finite window.
    BoundsError
        If the shape's x-y bounds are not finite and no ``bounds`` is given.
    """
    n, z, lo, hi = _check(shape, resolution, z, bounds)
    from ..shapes.program import lower
    t0 = time.perf_counter()
    x0, y0, d, cols, rows = window(lo, hi, n)
    c0, r0 = (n - cols) // 2, (n - rows) // 2          # the image within the n x n square walked
    sx, sy = x0 - c0 * d, y0 + r0 * d
    img = np.zeros((n, n), dtype=bool)
    prog = lower(shape)
    info = {"levels": list(LEVELS)}
    if prog.arithmetic:
        from ..shapes.ops_kernel import run_slice, workers
        tape = prog.tape
        nt = -(-n // LEVELS[0])
        counts = np.zeros((nt * nt, 2 * len(LEVELS)), dtype=np.int64)
        with np.errstate(all="ignore"):
            run_slice(tape.ssa, tape.imm, np.array(LEVELS, dtype=np.int64), n,
                      float(sx), float(d), float(sy), float(d), z, img, counts,
                      workers(nt * nt))
        c = counts.sum(axis=0)
        tiles = c[len(LEVELS):]
        info.update(pruned=True, tape_length=len(tape), tiles=tiles.tolist(),
                    mean_tape=[float(c[k] / tiles[k]) if tiles[k] else 0.0 for k in range(len(LEVELS))])
    else:
        _walk(shape, img, n, sx, d, sy, d, z)
        info.update(pruned=False, tape_length=None)
    img = np.ascontiguousarray(img[r0:r0 + rows, c0:c0 + cols])
    info.update(seconds=time.perf_counter() - t0, pixel=d, origin=(x0, y0))
    if stats is not None:
        stats.update(info)
    return img


def _walk(shape, img, n, x0, dx, y0, dy, z):
    """The quadtree of :data:`LEVELS` with the shape's own ``interval`` and values."""
    top = LEVELS[0]
    c0, r0 = np.meshgrid(np.arange(0, n, top), np.arange(0, n, top))
    tiles = np.stack([c0.ravel(), r0.ravel()], axis=1)
    for d, size in enumerate(LEVELS):
        c1 = np.minimum(tiles[:, 0] + size, n)
        r1 = np.minimum(tiles[:, 1] + size, n)
        lo = np.stack([x0 + tiles[:, 0] * dx, y0 - (r1 - 1) * dy, np.full(len(tiles), z)], axis=1)
        hi = np.stack([x0 + (c1 - 1) * dx, y0 - tiles[:, 1] * dy, np.full(len(tiles), z)], axis=1)
        flo, fhi = shape.interval(lo, hi) if len(tiles) else (np.empty(0), np.empty(0))
        for (c, r), e1, e2 in zip(tiles[flo > 0], c1[flo > 0], r1[flo > 0]):
            img[r:e2, c:e1] = True
        open_ = ~((flo > 0) | (fhi <= 0))
        tiles, c1, r1 = tiles[open_], c1[open_], r1[open_]
        if d + 1 < len(LEVELS):
            sub = LEVELS[d + 1]
            k = size // sub
            off = np.stack(np.meshgrid(np.arange(k), np.arange(k)), axis=-1).reshape(-1, 2) * sub
            tiles = (tiles[:, None, :] + off[None]).reshape(-1, 2)
            tiles = tiles[(tiles[:, 0] < n) & (tiles[:, 1] < n)]
    leaf = LEVELS[-1]
    off = np.stack(np.meshgrid(np.arange(leaf), np.arange(leaf)), axis=-1).reshape(-1, 2)
    pix = (tiles[:, None, :] + off[None]).reshape(-1, 2)
    pix = pix[(pix[:, 0] < n) & (pix[:, 1] < n)]
    if len(pix):
        pts = np.stack([x0 + pix[:, 0] * dx, y0 - pix[:, 1] * dy, np.full(len(pix), z)], axis=1)
        img[pix[:, 1], pix[:, 0]] = shape(pts) > 0
