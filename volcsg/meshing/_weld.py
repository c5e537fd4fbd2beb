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
    width = run
    while width < n:
        for s in range(0, n, 2 * width):
            m = min(s + width, n)
            e = min(s + 2 * width, n)
            i, j, k = s, m, s
            while i < m and j < e:
                if _less(v, idx[j], idx[i]):
                    tmp[k] = idx[j]
                    j += 1
                else:
                    tmp[k] = idx[i]
                    i += 1
                k += 1
            while i < m:
                tmp[k] = idx[i]
                i += 1
                k += 1
            while j < e:
                tmp[k] = idx[j]
                j += 1
                k += 1
        for s in range(n):
            idx[s] = tmp[s]
        width *= 2


@numba.njit(cache=True, nogil=True)
def _sort_buckets(v, start, order, tmp, b0, b1):
    """Merge-sort each bucket ``order[start[b]:start[b + 1]]``, ``b0 <= b < b1``, by
    :func:`_less` (without the GIL: threads sort disjoint ranges of buckets)."""
    for b in range(b0, b1):
        s, e = start[b], start[b + 1]
        if e - s > 1:
            _merge_sort(v, order[s:e], tmp[s:e])


@numba.njit(cache=True)
def _buckets(v):
    """The rows of ``v`` by ``floor(x)``: a counting sort; ``(start, order, key)``, the
    buckets' first rows in ``order`` (in x order) and each row's bucket."""
    n = v.shape[0]
    lo = hi = v[0, 0]
    for i in range(n):
        lo = min(lo, v[i, 0])
        hi = max(hi, v[i, 0])
    x0 = np.floor(lo)
    nb = int(np.floor(hi) - x0) + 1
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
    return start, order, key


@numba.njit(cache=True)
def _distinct(v, order, new, voxel_size, rank):
    """The distinct rows of ``v`` in the sorted ``order``, times ``voxel_size``, and each
    row's index among them into ``rank`` (``new``: scratch, as long as ``order``)."""
    n = order.shape[0]
    r = 0
    for i in range(n):
        a = order[i]
        if i == 0:
            r += 1
        else:
            b = order[i - 1]
            r += 1 if (v[a, 0] != v[b, 0] or v[a, 1] != v[b, 1] or v[a, 2] != v[b, 2]) else 0
        new[i] = r - 1
    out = np.empty((r, 3))
    for i in range(n):
        a = order[i]
        rank[a] = new[i]
        if i == 0 or new[i] != new[i - 1]:
            out[new[i], 0] = v[a, 0] * voxel_size
            out[new[i], 1] = v[a, 1] * voxel_size
            out[new[i], 2] = v[a, 2] * voxel_size
    return out


def weld_sorted(v, voxel_size, rank):
    """The distinct rows of ``v`` (index units) sorted by x, then y, then z, times
    ``voxel_size``; each row's index among them into ``rank``.

    The rows are bucketed by ``floor(x)`` (a counting sort: the buckets are in x order)
    and each bucket merge-sorted on its own, the buckets split among the cores in ranges
    of equal rows, each range sorted by a kernel that runs without the GIL in a thread of
    its own (a ``prange`` kernel did the same at 5 s more of compilation): the order of
    the distinct rows is that of one global lexicographic sort, whatever the number of
    threads."""
    if len(v) == 0:
        return np.empty((0, 3))
    start, order, key = _buckets(v)
    tmp = np.empty_like(order)
    nb = len(start) - 1
    k = max(1, min(numba.get_num_threads(), nb))
    cuts = [0] + [int(np.searchsorted(start, len(v) * q / k)) for q in range(1, k)] + [nb]
    ranges = [(b0, b1) for b0, b1 in zip(cuts[:-1], cuts[1:]) if b1 > b0]
    if len(ranges) == 1:
        _sort_buckets(v, start, order, tmp, 0, nb)
    else:
        from concurrent.futures import ThreadPoolExecutor
        with ThreadPoolExecutor(len(ranges)) as pool:
            for f in [pool.submit(_sort_buckets, v, start, order, tmp, b0, b1) for b0, b1 in ranges]:
                f.result()
    return _distinct(v, order, key, float(voxel_size), rank)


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
