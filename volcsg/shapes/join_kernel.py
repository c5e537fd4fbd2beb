"""The numba kernel of the round and chamfer joins (:func:`volcsg.shapes.csg.ball_centre`):
the nearest point of two linearised faces' ball centres, one point per iteration, in
parallel over points (imported on first use, so that ``import volcsg`` does not load
numba)."""
from __future__ import annotations

import math

import numba


@numba.njit(parallel=True, cache=True)
def ball_centres(p, q, u, gu, v, gv, r, x, dist):
    """``x[i]``, ``dist[i]``: see :func:`volcsg.shapes.csg.ball_centre`."""
    for i in numba.prange(p.shape[0]):
        lu = math.sqrt(gu[i, 0] ** 2 + gu[i, 1] ** 2 + gu[i, 2] ** 2)
        lv = math.sqrt(gv[i, 0] ** 2 + gv[i, 1] ** 2 + gv[i, 2] ** 2)
        lu = lu if lu > 0.0 else 1.0
        lv = lv if lv > 0.0 else 1.0
        du, dv, c = 0.0, 0.0, 0.0
        for k in range(3):
            du += gu[i, k] / lu * (p[i, k] - q[i, k])
            dv += gv[i, k] / lv * (p[i, k] - q[i, k])
            c += gu[i, k] / lu * (gv[i, k] / lv)
        a = r - (u[i] + du)             # how far p must move along nu
        b = r - (v[i] + dv)
        c = min(max(c, 0.0), 1.0)       # a crease sharper than a right angle: as a right angle
        al1, be2 = max(a, 0.0), max(b, 0.0)
        if al1 * c >= b:                # the projection onto u's face clears v's
            al, be = al1, 0.0
        elif be2 * c >= a:
            al, be = 0.0, be2
        else:                           # the crease
            det = 1.0 - c * c
            al, be = (a - c * b) / det, (b - c * a) / det
        for k in range(3):
            x[i, k] = p[i, k] + al * gu[i, k] / lu + be * gv[i, k] / lv
        dist[i] = math.sqrt(max(al * al + be * be + 2.0 * c * al * be, 0.0))
