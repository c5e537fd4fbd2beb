"""The numba kernel of :meth:`volcsg.shapes.data.Elevation.height`: the cubic B-spline
of the height map at many points, in parallel (imported on first evaluation, so that
``import volcsg`` does not load numba).

Bit for bit ``scipy.ndimage.map_coordinates(coeffs, [v, u], order=3, prefilter=False,
mode="nearest")``: the same weights (the last one is one minus the others), the same
clamped taps and the same sequential sum, ``t += (c * w_v) * w_u`` over the 16 taps in
C order (tested in ``tests/test_shapes.py``); 15-20x faster on two cores.
"""
from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, inline="always")
def _weights(x, w):
    start = np.floor(x)
    y = x - start
    z = 1.0 - y
    w[1] = (y * y * (y - 2.0) * 3.0 + 4.0) / 6.0
    w[2] = (z * z * (z - 2.0) * 3.0 + 4.0) / 6.0
    w[0] = z * z * z / 6.0
    w[3] = 1.0 - w[0] - w[1] - w[2]
    return int(start) - 1


@numba.njit(parallel=True, cache=True)
def heights(coeffs, x, y, x0, y0, x1, y1, sx, sy, pad, out):
    """``out[i]`` = the spline at world ``(x[i], y[i])`` clamped to ``[x0, x1] x [y0, y1]``
    (coefficient column ``u = (x - x0) / sx + pad``, row ``v`` likewise)."""
    n0, n1 = coeffs.shape
    for p in numba.prange(x.shape[0]):
        wv = np.empty(4)
        wu = np.empty(4)
        u = (min(max(x[p], x0), x1) - x0) / sx + pad
        v = (min(max(y[p], y0), y1) - y0) / sy + pad
        sv = _weights(v, wv)
        su = _weights(u, wu)
        t = 0.0
        for i in range(4):
            ii = min(max(sv + i, 0), n0 - 1)
            for j in range(4):
                jj = min(max(su + j, 0), n1 - 1)
                t += coeffs[ii, jj] * wv[i] * wu[j]
        out[p] = t
