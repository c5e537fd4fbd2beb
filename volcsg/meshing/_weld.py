"""The weld's kernels (numba), for :func:`volcsg.meshing.bricks.join`: imported when a
mesh is joined, so that importing the package does not load numba."""
from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def place_rows(pv, origin, v, n):
    """Brick-local float32 vertices ``pv`` plus the brick's integer ``origin`` into the
    float64 rows of ``v`` from row ``n`` (exact: integer offsets)."""
    for i in range(pv.shape[0]):
        for c in range(3):
            v[n + i, c] = np.float64(pv[i, c]) + np.float64(origin[c])


@numba.njit(cache=True)
def weld_sorted(v, order, voxel_size, rank):
    """The distinct rows of ``v`` in the sorted ``order``, times ``voxel_size``; each
    row's index among them into ``rank`` (no sorted copy of ``v`` is made)."""
    n = order.shape[0]
    distinct = 0
    for i in range(n):
        a, b = order[i], order[i - 1]
        if i == 0 or v[a, 0] != v[b, 0] or v[a, 1] != v[b, 1] or v[a, 2] != v[b, 2]:
            distinct += 1
    out = np.empty((distinct, 3))
    r = -1
    for i in range(n):
        a, b = order[i], order[i - 1]
        if i == 0 or v[a, 0] != v[b, 0] or v[a, 1] != v[b, 1] or v[a, 2] != v[b, 2]:
            r += 1
            out[r, 0] = v[a, 0] * voxel_size
            out[r, 1] = v[a, 1] * voxel_size
            out[r, 2] = v[a, 2] * voxel_size
        rank[a] = r
    return out


@numba.njit(cache=True)
def place_faces(pf, rank, start, faces, n):
    """Write a brick's faces, reversed (bricks wind inward for f > 0 inside) and through
    ``rank``, into ``faces`` from row ``n``, but those that collapse; the next row."""
    for i in range(pf.shape[0]):
        a, b, c = rank[start + pf[i, 2]], rank[start + pf[i, 1]], rank[start + pf[i, 0]]
        if a != b and b != c and a != c:
            faces[n, 0], faces[n, 1], faces[n, 2] = a, b, c
            n += 1
    return n
