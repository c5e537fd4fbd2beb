"""The numba kernel of :func:`volcsg.sampling.vdb.write_block`: F-rep samples to
OpenVDB's sign in one pass, without numpy temporaries (imported when sampling)."""
from __future__ import annotations

import numba
import numpy as np


@numba.njit(parallel=True, cache=True)
def to_vdb(values, bg, inside_bg, start, out):
    """``out = -values`` as float32, NaN -> ``bg`` (no sample), a sample equal to ``bg``
    -> ``inside_bg`` (a float32 step inside the band); then the first voxel of every
    whole 8^3 leaf from ``start`` that holds one sampled value everywhere is moved a
    float32 step towards zero (see :func:`volcsg.sampling.vdb.write_block`)."""
    nx, ny, nz = values.shape
    for i in numba.prange(nx):
        for j in range(ny):
            for k in range(nz):
                x = values[i, j, k]
                if np.isnan(x):
                    out[i, j, k] = bg
                else:
                    y = np.float32(-x)
                    out[i, j, k] = inside_bg if y == bg else y
    n0 = (nx - start[0]) // 8
    n1 = (ny - start[1]) // 8
    n2 = (nz - start[2]) // 8
    if n0 <= 0 or n1 <= 0 or n2 <= 0:
        return
    for leaf in numba.prange(n0 * n1 * n2):
        a = leaf // (n1 * n2)
        b = (leaf // n2) % n1
        c = leaf % n2
        x0 = start[0] + 8 * a
        y0 = start[1] + 8 * b
        z0 = start[2] + 8 * c
        first = out[x0, y0, z0]
        uniform = True
        for i in range(x0, x0 + 8):
            for j in range(y0, y0 + 8):
                for k in range(z0, z0 + 8):
                    if np.isnan(values[i, j, k]) or out[i, j, k] != first:
                        uniform = False
                        break
                if not uniform:
                    break
            if not uniform:
                break
        if uniform:
            out[x0, y0, z0] = np.float32(np.nextafter(first, np.float32(0)))


@numba.njit(parallel=True, cache=True)
def block_points(blocks, edge, h, out):
    """``out[b * edge^3 + (i * edge + j) * edge + k] = (blocks[b] + (i, j, k)) * h``: the
    world points of every voxel of the blocks of ``edge`` voxels at ``blocks`` (origins,
    voxel indices), in C order within a block."""
    n = edge * edge * edge
    for b in numba.prange(blocks.shape[0]):
        for i in range(edge):
            for j in range(edge):
                for k in range(edge):
                    r = b * n + (i * edge + j) * edge + k
                    out[r, 0] = np.float64(blocks[b, 0] + i) * h
                    out[r, 1] = np.float64(blocks[b, 1] + j) * h
                    out[r, 2] = np.float64(blocks[b, 2] + k) * h


@numba.njit(parallel=True, cache=True)
def place_blocks(values, blocks, origin, edge, brick):
    """``brick`` (float32) set to NaN, then each block's values (float64, in
    :func:`block_points`' order) written at its place, rounded to float32.  Returns
    ``(first, fmin, fmax)``: the index of the first value that is not finite as a
    float32 (-1 if none) and the float32 values' range."""
    for i in numba.prange(brick.shape[0]):
        for j in range(brick.shape[1]):
            for k in range(brick.shape[2]):
                brick[i, j, k] = np.nan
    n = edge * edge * edge
    nb = blocks.shape[0]
    lo = np.full(nb, np.inf, dtype=np.float32)
    hi = np.full(nb, -np.inf, dtype=np.float32)
    bad = np.full(nb, -1, dtype=np.int64)
    for b in numba.prange(nb):
        x0, y0, z0 = blocks[b, 0] - origin[0], blocks[b, 1] - origin[1], blocks[b, 2] - origin[2]
        for i in range(edge):
            for j in range(edge):
                for k in range(edge):
                    r = b * n + (i * edge + j) * edge + k
                    v = np.float32(values[r])
                    if not np.isfinite(v):
                        if bad[b] < 0:
                            bad[b] = r
                    else:
                        lo[b] = min(lo[b], v)
                        hi[b] = max(hi[b], v)
                    brick[x0 + i, y0 + j, z0 + k] = v
    first = -1
    for b in range(nb):
        if bad[b] >= 0:
            first = bad[b]
            break
    return first, lo.min() if nb else np.float32(np.inf), hi.max() if nb else np.float32(-np.inf)
