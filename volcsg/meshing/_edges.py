"""The numba kernel behind :func:`volcsg.meshing.validation.repeats_directed_edge`."""
from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def repeats_directed(faces, n):
    """Whether some directed edge ``a -> b`` of the triangles ``faces`` (vertex ids below
    ``n``) occurs twice."""
    start = np.zeros(n + 1, np.int64)
    for t in range(faces.shape[0]):
        for c in range(3):
            start[faces[t, c] + 1] += 1
    for a in range(n):
        start[a + 1] += start[a]
    pos = start[:-1].copy()
    succ = np.empty(3 * faces.shape[0], np.int32)
    for t in range(faces.shape[0]):
        for c in range(3):
            a = faces[t, c]
            succ[pos[a]] = faces[t, (c + 1) % 3]
            pos[a] += 1
    for a in range(n):
        for i in range(start[a], start[a + 1]):
            for j in range(i + 1, start[a + 1]):
                if succ[i] == succ[j]:
                    return True
    return False


@numba.njit(cache=True)
def _root(parent, x):
    while parent[x] != x:
        parent[x] = parent[parent[x]]
        x = parent[x]
    return x


@numba.njit(cache=True)
def component_genera(faces, n):
    """The genus of each connected component of the closed, 2-manifold triangles
    ``faces`` (vertex ids below ``n``), faces joined where they share a vertex: one
    union-find pass, then ``1 - chi / 2`` per component from its vertex and face counts
    (``chi = V - E + F``, ``E = 3F / 2``); returns ``(genera, faces per component)``."""
    parent = np.arange(n)
    used = np.zeros(n, np.bool_)
    for t in range(faces.shape[0]):
        a = _root(parent, faces[t, 0])
        used[faces[t, 0]] = True
        for c in (1, 2):
            used[faces[t, c]] = True
            b = _root(parent, faces[t, c])
            if a != b:
                parent[b] = a
    slot = np.full(n, -1, np.int64)
    count = 0
    for v in range(n):
        if used[v] and _root(parent, v) == v:
            slot[v] = count
            count += 1
    nv = np.zeros(count, np.int64)
    nf = np.zeros(count, np.int64)
    for v in range(n):
        if used[v]:
            nv[slot[_root(parent, v)]] += 1
    for t in range(faces.shape[0]):
        nf[slot[_root(parent, faces[t, 0])]] += 1
    genera = np.empty(count, np.int64)
    for c in range(count):
        genera[c] = (4 - 2 * nv[c] + nf[c]) // 4          # 1 - (V - F / 2) / 2
    return genera, nf
