"""One stretching step of the paper's section 3: the destinations ``d_i`` of the
contour's control points ``q_i``, the volume spline that carries the sheet, the gluing
spots (``SPOT x SPOT`` samples per control point) and the fitness
``sum r_ij + lambda h^T A^-1 h`` of a population of creatures (``3M`` destination
coordinates each), with ``h = q - d`` the displacement of the spline's nodes."""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from ..fields.spacemap import SpaceMap
from ..util import unit
from .rims import tangent

SPOT = 5                       # gluing spots are SPOT x SPOT samples


def _quadrics(q, n, tau, v, tree, pts, radius):
    """Least-squares quadric ``z = Q(x, y)`` of the surface around each control point, in
    its frame (tau along the rim, v into the hole, n the normal)."""
    coef = np.zeros((len(q), 6))
    for i in range(len(q)):
        nb = tree.query_ball_point(q[i], radius)
        rel = pts[nb] - q[i]
        x, y, z = rel @ tau[i], rel @ v[i], rel @ n[i]
        out = y <= 0.5 * radius / 4              # the existing surface: behind the contour
        x, y, z = x[out], y[out], z[out]
        if len(x) < 6:
            continue
        a = np.stack([np.ones_like(x), x, y, x * x, x * y, y * y], axis=1)
        coef[i] = np.linalg.lstsq(a, z, rcond=None)[0]
    return coef


def frame(q, n, inward, tree, pts, radius):
    """Each control point's frame (tau along the rim, v into the hole, n) and quadric."""
    tau = unit(tangent(np.roll(q, -1, axis=0) - np.roll(q, 1, axis=0), n))
    v = unit(np.cross(n, tau))
    v[np.sum(v * inward, axis=1) < 0] *= -1.0
    tau = unit(np.cross(v, n))
    return q.copy(), tau, v, n.copy(), _quadrics(q, n, tau, v, tree, pts, radius)


def paths(q, frame, s2_points):
    """Each control point's path to ``s2``: a cubic Hermite curve that leaves the rim
    along the surface (tangent to its quadric, towards the target) and reaches the
    nearest point of ``s2``'s outward surface along the chord."""
    _, j = cKDTree(s2_points).query(q)
    target = s2_points[j]
    q0, tau0, v0, n0, c0 = frame
    chord = target - q
    length = np.linalg.norm(chord, axis=1, keepdims=True)
    fl = unit(tangent(chord, n0))
    slope = c0[:, 1] * np.sum(fl * tau0, axis=1) + c0[:, 2] * np.sum(fl * v0, axis=1)
    t0 = length * unit(fl + slope[:, None] * n0)
    t1 = length * unit(chord)
    return q.copy(), target, t0, t1


def hermite(p0, p1, t0, t1, t):
    return ((2 * t ** 3 - 3 * t ** 2 + 1) * p0 + (t ** 3 - 2 * t ** 2 + t) * t0
            + (-2 * t ** 3 + 3 * t ** 2) * p1 + (t ** 3 - t ** 2) * t1)


def _qz(coef, x, y):
    return (coef[..., 0] + coef[..., 1] * x + coef[..., 2] * y + coef[..., 3] * x * x
            + coef[..., 4] * x * y + coef[..., 5] * y * y)


class StretchStep:
    """One stretching step's fixed geometry; ``fitness(creatures)`` is vectorised.

    Each control point keeps the frame and quadric of the real surface where it started
    on the rim (``frame``): its path across the hole, the rings of the sheet behind it
    and its gluing spot all lie on that quadric, so the surface's own curvature carries
    on across the hole, and later steps are not fitted to synthetic points.

    Nodes of the spline: the contour's control points (their destinations are the
    creature), ``RINGS`` intermediate rings behind them, a fixed ring at ``width`` (the
    sheet's boundary condition) and two fixed anchors on the axis.  A ring node a
    fraction ``phi`` of the width behind the contour moves along the quadric by
    ``(1 - phi)`` of the step, plus
    ``(1 - phi)`` of the creature's deviation from the initial destinations: the sheet
    slides over the surface, and the map stays linear in the creature.
    """

    RINGS = 2

    def __init__(self, q, n, inward, frame, step, width, h, lam, m, sheet, path=None):
        M = len(q)
        self.q, self.lam, self.M = q, lam, M
        q0, tau0, v0, n0, c0 = frame
        self.frame = frame

        def local(p):
            rel = p - q0
            return np.sum(rel * tau0, axis=1), np.sum(rel * v0, axis=1)

        def onq(ux, uy):
            z = _qz(c0, ux, uy) - c0[:, 0]
            return q0 + ux[:, None] * tau0 + uy[:, None] * v0 + z[:, None] * n0

        def grad_n(ux, uy):
            qx = c0[:, 1] + 2 * c0[:, 3] * ux + c0[:, 4] * uy
            qy = c0[:, 2] + c0[:, 4] * ux + 2 * c0[:, 5] * uy
            return unit(n0 - qx[:, None] * tau0 - qy[:, None] * v0)

        self._local, self._grad_n = local, grad_n
        xq, yq = local(q)
        n = grad_n(xq, yq)
        e1 = unit(np.roll(q, 1, axis=0) - q)
        e2 = unit(np.roll(q, -1, axis=0) - q)
        b = e1 + e2
        straight = np.linalg.norm(b, axis=1) < 0.1
        b[straight] = inward[straight]
        b = unit(tangent(b, n))
        b[np.sum(b * inward, axis=1) < 0] *= -1.0            # into the hole
        s = np.full(M, float(step))
        if path is not None:                    # heading for s2 along the planned path
            b = unit(tangent(path - q, n))
            s = np.maximum(np.linalg.norm(tangent(path - q, n), axis=1), 0.5 * h)
        self.b, self.s = b, s
        # b in the frame's tangent coordinates
        bl = unit(np.stack([np.sum(b * tau0, axis=1), np.sum(b * v0, axis=1)], axis=1))

        def along(t):                           # t along b from q (t < 0: behind), on the quadric
            return onq(xq + t * bl[:, 0], yq + t * bl[:, 1])

        self.d0 = along(s) if path is None else path.copy()
        self.towards_s2 = path is not None
        nodes, h0, prop = [q], [self.d0 - q], [np.ones(M)]
        for k in range(1, self.RINGS + 2):
            phi = k / (self.RINGS + 1)
            p0 = along(-phi * width * np.ones(M))
            nodes.append(p0)
            h0.append(along(-phi * width + (1 - phi) * s) - p0 if phi < 1 else np.zeros((M, 3)))
            prop.append(np.full(M, 1 - phi))
        # two fixed anchors on the contour's axis, well above and below it: the nodes of
        # a flat sheet are coplanar, which leaves the linear part of the spline undefined
        c, ax = q.mean(axis=0), unit(n.mean(axis=0))
        reach = 2.0 * float(np.linalg.norm(q - c, axis=1).max()) + width
        nodes.append(np.array([c + reach * ax, c - reach * ax]))
        h0.append(np.zeros((2, 3)))
        prop.append(np.zeros(2))
        self.nodes = np.vstack(nodes)
        self.h0 = np.vstack(h0)
        self.prop = np.concatenate(prop)                        # (Nn,) share of the deviation
        self.base = SpaceMap(self.nodes, self.nodes, m=m)       # the identity; linear in h
        self.energy = self.base.energy_matrix
        # the sheet: surface points within `width` of the contour (densified), behind it
        sp, sn = sheet
        dense = np.vstack([(1 - t) * q + t * np.roll(q, -1, axis=0) for t in np.linspace(0, 1, 8, endpoint=False)])
        dd, _ = cKDTree(dense).query(sp, distance_upper_bound=width)
        pick = np.flatnonzero(np.isfinite(dd))
        self.sheet_p, self.sheet_n = sp[pick], sn[pick]
        # gluing spots: SPOT x SPOT samples on the quadric, along the contour and behind it
        tang = unit(tangent(np.roll(q, -1, axis=0) - np.roll(q, 1, axis=0), n))
        tl = np.stack([np.sum(tang * tau0, axis=1), np.sum(tang * v0, axis=1)], axis=1)
        edge = np.linalg.norm(np.roll(q, -1, axis=0) - q, axis=1)
        du = np.minimum(edge / SPOT, width / (SPOT - 1))
        gu = (np.arange(SPOT) - SPOT // 2).astype(float)
        gv = np.arange(SPOT) * width / SPOT
        ux = xq[:, None, None] + du[:, None, None] * gu[None, :, None] * tl[:, None, None, 0] \
            - gv[None, None, :] * bl[:, None, None, 0]
        uy = yq[:, None, None] + du[:, None, None] * gu[None, :, None] * tl[:, None, None, 1] \
            - gv[None, None, :] * bl[:, None, None, 1]
        own = np.repeat(np.arange(M), SPOT * SPOT)
        ux, uy = ux.reshape(-1), uy.reshape(-1)
        z = _qz(c0[own], ux, uy) - c0[own, 0]
        self.spot = q0[own] + ux[:, None] * tau0[own] + uy[:, None] * v0[own] + z[:, None] * n0[own]
        self.spot_owner = own
        g = self.base.influence(self.spot)                      # (K, Nn)
        self.spot0 = self.spot + g @ self.h0
        # node j (block r, control point i = j mod M) deviates by prop_j times creature i's
        self.g_dev = (g[:, :-2] * self.prop[None, :-2]).reshape(len(g), -1, M).sum(axis=1)
        # lambda weighs the bending energy against the residuals at the initial creature:
        # the raw energy's scale depends on the node spacing (units of length^(3-2m)+2)
        r0, e0 = self.terms(self.d0)
        floor = 0.01 * h * len(self.spot)
        self.escale = max(float(r0[0]), floor) / max(float(e0[0]), 1e-300)

    def heights(self, creatures):
        """Node displacements ``(S, Nn, 3)`` for creatures ``(S, 3M)``."""
        dev = np.atleast_2d(creatures).reshape(-1, self.M, 3) - self.d0[None]
        reps = (len(self.nodes) - 2) // self.M
        dev = np.concatenate([np.tile(dev, (1, reps, 1)), np.zeros((len(dev), 2, 3))], axis=1)
        return self.h0[None] + self.prop[None, :, None] * dev

    def normals_at(self, d):
        """Surface normals at destinations ``d`` from the control points' quadrics."""
        return self._grad_n(*self._local(d))

    def bounds(self, spread=0.1):
        r = spread * np.repeat(self.s, 3)
        x0 = self.d0.reshape(-1)
        return x0 - r, x0 + r

    def population(self, size, seed, spread=0.04):
        lo, hi = self.bounds()
        rng = np.random.default_rng(seed)
        x0 = self.d0.reshape(-1)
        pop = x0 + rng.normal(0.0, spread, (size, len(x0))) * np.repeat(self.s, 3)
        pop[0] = x0
        return np.clip(pop, lo, hi)

    def terms(self, creatures):
        c = np.atleast_2d(creatures).reshape(-1, self.M, 3)
        dev = c - self.d0[None]                                 # (S, M, 3)
        mapped = self.spot0[None] + np.einsum("km,smc->skc", self.g_dev, dev)
        q0, tau0, v0, n0, c0 = self.frame
        o = self.spot_owner
        rel = mapped - q0[o][None]
        x = np.einsum("skc,kc->sk", rel, tau0[o])
        y = np.einsum("skc,kc->sk", rel, v0[o])
        z = np.einsum("skc,kc->sk", rel, n0[o])
        r = np.abs(z - (_qz(c0[o][None], x, y) - c0[o][None, :, 0]))
        if self.towards_s2:                 # the path, not the quadric, models the hole:
            r = r * (y < 0)                 # only the glue onto the real surface counts
        resid = r.sum(axis=1)
        hh = self.heights(c)
        energy = np.einsum("snc,nk,skc->s", hh, self.energy, hh)
        return resid, energy

    def fitness(self, creatures):
        r, e = self.terms(creatures)
        return r + self.lam * self.escale * e

    def apply(self, d):
        """Map the sheet with destinations ``d``: the forward map, its Jacobians."""
        hh = self.heights(d.reshape(1, -1))[0]
        fwd = SpaceMap(self.nodes + hh, self.nodes, m=self.base.m)
        x = fwd.inverse(self.sheet_p)
        jac = fwd.jacobian(self.sheet_p)
        det = np.linalg.det(jac)
        nn = np.einsum("nij,ni->nj", np.linalg.inv(jac), self.sheet_n)   # J^-T n
        nn = unit(nn)
        return fwd, x, nn, det
