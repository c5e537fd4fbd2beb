"""The numba kernel of :class:`volcsg.shapes.volume.Volume`: trilinear interpolation
over block-sparse leaves, in parallel over points (imported on first evaluation, so
that ``import volcsg`` does not load numba).  Same formula, in the same order, as the
numpy reference ``volume.trilinear_reference``."""
from __future__ import annotations

import numba
import numpy as np

LEAF = 8


@numba.njit(parallel=True, cache=True)
def trilinear(p, origin, spacing, index, const, blocks, outside, out):
    """``out[i]`` = the Volume's value at ``p[i]`` (see the module docstring)."""
    nx, ny, nz = index.shape
    for i in numba.prange(p.shape[0]):
        u0 = (p[i, 0] - origin[0]) / spacing[0]
        u1 = (p[i, 1] - origin[1]) / spacing[1]
        u2 = (p[i, 2] - origin[2]) / spacing[2]
        if not (u0 >= 0 and u1 >= 0 and u2 >= 0 and u0 < nx * LEAF and u1 < ny * LEAF and u2 < nz * LEAF):
            out[i] = outside
            continue
        c0, c1, c2 = int(np.floor(u0)), int(np.floor(u1)), int(np.floor(u2))
        t0, t1, t2 = u0 - c0, u1 - c1, u2 - c2
        b0, b1, b2 = c0 // LEAF, c1 // LEAF, c2 // LEAF
        row = index[b0, b1, b2]
        if row < 0:
            out[i] = const[b0, b1, b2]
            continue
        c0 -= b0 * LEAF
        c1 -= b1 * LEAF
        c2 -= b2 * LEAF
        acc = 0.0
        for corner in range(8):
            d0, d1, d2 = corner & 1, (corner >> 1) & 1, (corner >> 2) & 1
            w = (t0 if d0 else 1.0 - t0) * (t1 if d1 else 1.0 - t1) * (t2 if d2 else 1.0 - t2)
            acc += w * blocks[row, c0 + d0, c1 + d1, c2 + d2]
        out[i] = acc
