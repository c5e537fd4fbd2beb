"""Sections: the inside of a shape's z-section as a boolean image, through a pruned quadtree.

:func:`slice` covers the shape's x-y bounds with ``N x N`` pixel centres (``numpy.linspace``
per axis, the first row at +y, as the Prospero challenge's renderer and an image viewer
expect).  Tiles of 128, 32, then 8 pixels are bounded by the shape's interval: a tile proven
inside or outside is filled whole; only undecided 8 x 8 tiles are evaluated, pixel by pixel.  A shape with
an arithmetic form (:func:`volcsg.shapes.program.lower`) runs the whole walk in one numba
kernel that hands each tile's children a tape shortened by the tile's interval; any other
shape walks the same quadtree level by level with its own ``interval`` and values.
"""
from __future__ import annotations

import time

import numpy as np

from ..errors import BoundsError, ParameterError
from ..shapes.base import Shape, number

LEVELS = (128, 32, 8)       # tile edges in pixels: root tiles, ..., leaf tiles evaluated per pixel
                            # (the fastest of 9 choices on the Prospero section at 1024^2)
MAX_RESOLUTION = 32768


def _check(shape, resolution, z):
    if not isinstance(shape, Shape):
        raise ParameterError(f"slice() takes a Shape, got {type(shape).__name__}")
    if (isinstance(resolution, bool) or not isinstance(resolution, (int, np.integer))
            or not 2 <= resolution <= MAX_RESOLUTION):
        raise ParameterError(f"slice(): resolution must be a whole number of pixels in 2..{MAX_RESOLUTION}, "
                             f"got {resolution!r}")
    z = number(z, "z")
    lo, hi = shape.bounds
    if not (np.all(np.isfinite(lo[:2])) and np.all(np.isfinite(hi[:2]))):
        raise BoundsError(f"slice(): the shape's x-y bounds are not finite ({lo[:2].tolist()} .. "
                          f"{hi[:2].tolist()}); give it bounds (e.g. formula(..., bounds=...))")
    return int(resolution), float(z), lo, hi


def slice(shape: Shape, resolution: int, z: float = 0.0, stats: dict | None = None) -> np.ndarray:
    """The inside of ``shape``'s section at height ``z`` as an ``(N, N)`` boolean image.

    Parameters
    ----------
    shape : Shape
        With finite x-y bounds.
    resolution : int
        ``N``, pixels per side (2..32768).
    z : float
        Height of the section.
    stats : dict, optional
        Filled with ``seconds``, ``pruned`` (whether the shortened-tape kernel ran),
        ``tape_length`` and, for a program, per level ``levels`` (tile edge), ``tiles``
        (undecided tiles) and ``mean_tape`` (mean length of the tapes those tiles hand on).

    Returns
    -------
    (N, N) ndarray of bool
        ``image[r, c]`` is True where ``f > 0`` at ``x = linspace(lo_x, hi_x, N)[c]``,
        ``y = linspace(hi_y, lo_y, N)[r]`` (first row at +y).

    Raises
    ------
    ParameterError
        If ``shape`` is not a Shape, ``resolution`` is not a whole number in range, or
        ``z`` is not a finite number.
    BoundsError
        If the shape's x-y bounds are not finite.
    """
    n, z, lo, hi = _check(shape, resolution, z)
    from ..shapes.program import lower
    t0 = time.perf_counter()
    x0, x1, y0, y1 = lo[0], hi[0], lo[1], hi[1]
    dx, dy = (x1 - x0) / (n - 1), (y1 - y0) / (n - 1)
    img = np.zeros((n, n), dtype=bool)
    prog = lower(shape)
    info = {"levels": list(LEVELS)}
    if prog is not None:
        from ..shapes.ops_kernel import run_slice, workers
        tape = prog.tape
        nt = -(-n // LEVELS[0])
        counts = np.zeros((nt * nt, 2 * len(LEVELS)), dtype=np.int64)
        with np.errstate(all="ignore"):
            run_slice(tape.ssa, tape.imm, np.array(LEVELS, dtype=np.int64), n,
                      float(x0), float(dx), float(y1), float(dy), z, img, counts,
                      workers(nt * nt))
        c = counts.sum(axis=0)
        tiles = c[len(LEVELS):]
        info.update(pruned=True, tape_length=len(tape), tiles=tiles.tolist(),
                    mean_tape=[float(c[d] / tiles[d]) if tiles[d] else 0.0 for d in range(len(LEVELS))])
    else:
        _walk(shape, img, n, x0, dx, y1, dy, z)
        info.update(pruned=False, tape_length=None)
    info["seconds"] = time.perf_counter() - t0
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
