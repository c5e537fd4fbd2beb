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


@numba.njit(cache=True, inline="always")
def _less(v, a, b):
    """Row ``a`` of ``v`` before row ``b``: by x, then y, then z."""
    if v[a, 0] != v[b, 0]:
        return v[a, 0] < v[b, 0]
    if v[a, 1] != v[b, 1]:
        return v[a, 1] < v[b, 1]
    return v[a, 2] < v[b, 2]


@numba.njit(cache=True)
def _merge_sort(v, idx, tmp):
    """Sort the row ids ``idx`` by :func:`_less` (bottom-up merge sort, ``tmp`` as long
    as ``idx``); runs of up to 16 by insertion first."""
    n = idx.shape[0]
    run = 16
    for s in range(0, n, run):
        e = min(s + run, n)
        for i in range(s + 1, e):
            x = idx[i]
            j = i - 1
            while j >= s and _less(v, x, idx[j]):
                idx[j + 1] = idx[j]
                j -= 1
            idx[j + 1] = x
    src, dst = idx, tmp
    width = run
    while width < n:
        for s in range(0, n, 2 * width):
            m = min(s + width, n)
            e = min(s + 2 * width, n)
            i, j, k = s, m, s
            while i < m and j < e:
                if _less(v, src[j], src[i]):
                    dst[k] = src[j]
                    j += 1
                else:
                    dst[k] = src[i]
                    i += 1
                k += 1
            while i < m:
                dst[k] = src[i]
                i += 1
                k += 1
            while j < e:
                dst[k] = src[j]
                j += 1
                k += 1
        src, dst = dst, src
        width *= 2
    if src is not idx:
        idx[:] = src


@numba.njit(parallel=True, cache=True)
def weld_sorted(v, voxel_size, rank):
    """The distinct rows of ``v`` (index units) sorted by x, then y, then z, times
    ``voxel_size``; each row's index among them into ``rank``.

    The rows are bucketed by ``floor(x)`` (a counting sort: the buckets are in x order)
    and each bucket merge-sorted on its own, the buckets shared among the cores: the
    order of the distinct rows is that of one global lexicographic sort, whatever the
    number of threads."""
    n = v.shape[0]
    out_empty = np.empty((0, 3))
    if n == 0:
        return out_empty
    x0 = np.floor(v[:, 0].min())
    nb = int(np.floor(v[:, 0].max()) - x0) + 1
    start = np.zeros(nb + 1, np.int64)
    key = np.empty(n, np.int32)
    for i in range(n):
        b = int(np.floor(v[i, 0]) - x0)
        key[i] = b
        start[b + 1] += 1
    for b in range(nb):
        start[b + 1] += start[b]
    order = np.empty(n, np.int32)
    pos = start[:-1].copy()
    for i in range(n):
        order[pos[key[i]]] = i
        pos[key[i]] += 1
    tmp = np.empty(n, np.int32)
    for b in numba.prange(nb):
        s, e = start[b], start[b + 1]
        if e - s > 1:
            _merge_sort(v, order[s:e], tmp[s:e])
    new = key                                   # reused: 1 where a distinct row starts
    for i in numba.prange(n):
        a = order[i]
        if i == 0:
            new[i] = 1
        else:
            b = order[i - 1]
            new[i] = 1 if (v[a, 0] != v[b, 0] or v[a, 1] != v[b, 1] or v[a, 2] != v[b, 2]) else 0
    r = 0
    for i in range(n):                          # the distinct rows' ranks, in place
        r += new[i]
        new[i] = r - 1
    out = np.empty((r, 3))
    for i in numba.prange(n):
        a = order[i]
        rank[a] = new[i]
        if i == 0 or new[i] != new[i - 1]:
            out[new[i], 0] = v[a, 0] * voxel_size
            out[new[i], 1] = v[a, 1] * voxel_size
            out[new[i], 2] = v[a, 2] * voxel_size
    return out


@numba.njit(parallel=True, cache=True)
def place_faces(pf, rank, start, faces, n):
    """Write a brick's faces, reversed (bricks wind inward for f > 0 inside) and through
    ``rank``, into ``faces`` from row ``n``, but those that collapse; the next row.

    A brick's own vertices never coincide, so no face collapses in practice: the rows
    are written in parallel and packed (in order) only when one does."""
    m = pf.shape[0]
    bad = 0
    for i in numba.prange(m):
        a, b, c = rank[start + pf[i, 2]], rank[start + pf[i, 1]], rank[start + pf[i, 0]]
        faces[n + i, 0], faces[n + i, 1], faces[n + i, 2] = a, b, c
        if a == b or b == c or a == c:
            bad += 1
    if bad == 0:
        return n + m
    r = n
    for i in range(m):
        a, b, c = faces[n + i, 0], faces[n + i, 1], faces[n + i, 2]
        if a != b and b != c and a != c:
            faces[r, 0], faces[r, 1], faces[r, 2] = a, b, c
            r += 1
    return r
