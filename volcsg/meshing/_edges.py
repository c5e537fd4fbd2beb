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
