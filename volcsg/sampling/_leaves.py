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
