"""One stretching step of the paper's section 3: the destinations ``d_i`` of the
contour's control points ``q_i``, the volume spline that carries the sheet, the gluing
spots (``SPOT x SPOT`` samples per control point) and the fitness
``sum r_ij + lambda h^T A^-1 h`` of a population of creatures (``3M`` destination
coordinates each), with ``h`` the displacements of the spline's nodes (the spline runs
original-to-deformed, the paper's roles of ``q`` and ``d`` swapped: a contour node's
displacement is ``d_i - q_i``)."""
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
    """Each control point's frame and the quadric of the surface around it.

    Parameters
    ----------
    q : (M, 3) ndarray of float
        Control points q_i on the rim, world units.
    n : (M, 3) ndarray of float
        Their unit surface normals.
    inward : (M, 3) ndarray of float
        Unit directions into the hole.
    tree : scipy.spatial.cKDTree
        Tree of ``pts``.
    pts : (P, 3) ndarray of float
        The surviving surface points, world units.
    radius : float
        The quadrics are fitted to the points within this distance, behind the
        contour, world units.

    Returns
    -------
    frame : tuple
        ``(q0, tau, v, n, coef)``: a copy of ``q``, unit vectors along the rim, into the
        hole and along the normal ((M, 3) each), and the coefficients (M, 6) of the
        least-squares quadric ``z = c0 + c1 x + c2 y + c3 x^2 + c4 x y + c5 y^2`` in
        that frame (zero where fewer than 6 points were found).
    """
    tau = unit(tangent(np.roll(q, -1, axis=0) - np.roll(q, 1, axis=0), n))
    v = unit(np.cross(n, tau))
    v[np.sum(v * inward, axis=1) < 0] *= -1.0
    tau = unit(np.cross(v, n))
    return q.copy(), tau, v, n.copy(), _quadrics(q, n, tau, v, tree, pts, radius)


def paths(q, frame, s2_points):
    """Each control point's path to ``s2``, a cubic Hermite curve.

    The curve leaves the rim along the surface (tangent to its quadric, towards the
    target) and reaches the nearest point of ``s2``'s outward surface along the chord.

    Parameters
    ----------
    q : (M, 3) ndarray of float
        Control points q_i on the rim, world units.
    frame : tuple
        Their frames and quadrics, from :func:`frame`.
    s2_points : (K, 3) ndarray of float
        Points of ``s2``'s surface that faces out of the hole, world units.

    Returns
    -------
    p0, p1, t0, t1 : (M, 3) ndarray of float
        The curves' ends (the control points and their targets on ``s2``) and their
        tangents there; :func:`hermite` evaluates them.
    """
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
    """Points of cubic Hermite curves at parameter ``t``.

    Parameters
    ----------
    p0, p1 : (M, 3) ndarray of float
        The curves' start and end points.
    t0, t1 : (M, 3) ndarray of float
        Their tangents at the start and at the end.
    t : float
        Curve parameter, 0 (``p0``) to 1 (``p1``).

    Returns
    -------
    points : (M, 3) ndarray of float
    """
    return ((2 * t ** 3 - 3 * t ** 2 + 1) * p0 + (t ** 3 - 2 * t ** 2 + t) * t0
            + (-2 * t ** 3 + 3 * t ** 2) * p1 + (t ** 3 - t ** 2) * t1)


def quadric_height(coef, x, y):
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

    Parameters
    ----------
    q : (M, 3) ndarray of float
        The contour's control points q_i at the start of the step, world units.
    n : (M, 3) ndarray of float
        Their surface normals (unused: the normals come from the quadrics of ``frame``).
    inward : (M, 3) ndarray of float
        Unit directions into the hole, in the floating plane.
    frame : tuple
        ``(q0, tau0, v0, n0, coef)`` from :func:`frame`: the rim points where the
        control points started, their frames ((M, 3) each: along the rim, into the
        hole, the normal) and quadric coefficients (M, 6).
    step : float
        Length of the step along the bisector, world units (without a path).
    width : float
        Width of the sheet behind the contour, world units.
    h : float
        Voxel size, world units.
    lam : float
        Weight lambda of the scaled bending energy in the fitness.
    m : int
        Order of the volume spline.
    sheet : tuple of two (P, 3) ndarray of float
        Surface points and outward unit normals (real and synthetic so far); those
        within ``width`` of the contour form the sheet.
    path : (M, 3) ndarray of float, optional
        The destinations on the paths to ``s2`` (:func:`hermite`); they replace the
        bisector and become the initial destinations.

    Attributes
    ----------
    d0 : (M, 3) ndarray of float
        The initial destinations d_i (the initial creature).
    b : (M, 3) ndarray of float
        Unit stretching directions (bisectors in the floating plane, or along the path).
    s : (M,) ndarray of float
        Step lengths, world units.
    nodes : (Nn, 3) ndarray of float
        Nodes of the spline: contour, rings, fixed ring, two anchors.
    h0 : (Nn, 3) ndarray of float
        The nodes' displacements at the initial creature.
    prop : (Nn,) ndarray of float
        Each node's share of the creature's deviation from ``d0``.
    sheet_p, sheet_n : (P, 3) ndarray of float
        The sheet: surface points behind the contour and their normals.
    spot : (K, 3) ndarray of float
        The gluing spots: ``SPOT x SPOT`` samples per control point (K = 25 M).
    escale : float
        Scale of the bending energy: it equals the residuals at ``d0``.
    """

    RINGS = 2

    def __init__(self, q, n, inward, frame, step, width, h, lam, m, sheet, path=None):
        self.q, self.lam, self.M = q, lam, len(q)
        self.frame = frame
        self._xq, self._yq = self._local(q)
        n = self._grad_n(self._xq, self._yq)
        self._destinations(n, inward, step, h, path)
        self.nodes, self.h0, self.prop = self._nodes(n, width)
        self.base = SpaceMap(self.nodes, self.nodes, m=m)       # the identity; linear in h
        self.energy = self.base.energy_matrix
        self.sheet_p, self.sheet_n = self._sheet(sheet, width)
        self.spot, self.spot_owner = self._gluing_spots(n, width)
        self.spot0, self.g_dev = self._spot_influence()
        self.escale = self._energy_scale(h)

    # -- the control points' quadrics (the frame of the real surface where each started)

    def _local(self, p):
        """Tangent coordinates ``(x, y)`` of ``p (M, 3)`` in the control points' frames."""
        q0, tau0, v0, n0, c0 = self.frame
        rel = p - q0
        return np.sum(rel * tau0, axis=1), np.sum(rel * v0, axis=1)

    def _on_quadric(self, ux, uy):
        """The points of the control points' quadrics at tangent coordinates ``(ux, uy)``."""
        q0, tau0, v0, n0, c0 = self.frame
        z = quadric_height(c0, ux, uy) - c0[:, 0]
        return q0 + ux[:, None] * tau0 + uy[:, None] * v0 + z[:, None] * n0

    def _grad_n(self, ux, uy):
        """The quadrics' unit normals at tangent coordinates ``(ux, uy)``."""
        q0, tau0, v0, n0, c0 = self.frame
        qx = c0[:, 1] + 2 * c0[:, 3] * ux + c0[:, 4] * uy
        qy = c0[:, 2] + c0[:, 4] * ux + 2 * c0[:, 5] * uy
        return unit(n0 - qx[:, None] * tau0 - qy[:, None] * v0)

    def _along(self, t):
        """Points ``t`` along b from q (``t < 0``: behind), on the quadrics."""
        return self._on_quadric(self._xq + t * self._bl[:, 0], self._yq + t * self._bl[:, 1])

    # -- the parts of __init__

    def _destinations(self, n, inward, step, h, path):
        """The stretching directions b (bisectors, or along the path), the step lengths s
        and the initial destinations d0."""
        q, M = self.q, self.M
        q0, tau0, v0, n0, c0 = self.frame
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
        self._bl = unit(np.stack([np.sum(b * tau0, axis=1), np.sum(b * v0, axis=1)], axis=1))
        self.d0 = self._along(s) if path is None else path.copy()
        self.towards_s2 = path is not None

    def _nodes(self, n, width):
        """The spline's nodes, their displacements at the initial creature (h0) and their
        shares of the creature's deviation (prop)."""
        q, M, s = self.q, self.M, self.s
        nodes, h0, prop = [q], [self.d0 - q], [np.ones(M)]
        for k in range(1, self.RINGS + 2):
            phi = k / (self.RINGS + 1)
            p0 = self._along(-phi * width * np.ones(M))
            nodes.append(p0)
            h0.append(self._along(-phi * width + (1 - phi) * s) - p0 if phi < 1 else np.zeros((M, 3)))
            prop.append(np.full(M, 1 - phi))
        # two fixed anchors on the contour's axis, well above and below it: the nodes of
        # a flat sheet are coplanar, which leaves the linear part of the spline undefined
        c, ax = q.mean(axis=0), unit(n.mean(axis=0))
        reach = 2.0 * float(np.linalg.norm(q - c, axis=1).max()) + width
        nodes.append(np.array([c + reach * ax, c - reach * ax]))
        h0.append(np.zeros((2, 3)))
        prop.append(np.zeros(2))
        return np.vstack(nodes), np.vstack(h0), np.concatenate(prop)    # prop: (Nn,)

    def _sheet(self, sheet, width):
        """The sheet: surface points within ``width`` of the contour (densified), behind it."""
        q = self.q
        sp, sn = sheet
        dense = np.vstack([(1 - t) * q + t * np.roll(q, -1, axis=0) for t in np.linspace(0, 1, 8, endpoint=False)])
        dd, _ = cKDTree(dense).query(sp, distance_upper_bound=width)
        pick = np.flatnonzero(np.isfinite(dd))
        return sp[pick], sn[pick]

    def _gluing_spots(self, n, width):
        """Gluing spots: SPOT x SPOT samples on the quadric, along the contour and behind
        it; returns the samples (K, 3) and their control points' indices (K,)."""
        q, M, bl, xq, yq = self.q, self.M, self._bl, self._xq, self._yq
        q0, tau0, v0, n0, c0 = self.frame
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
        z = quadric_height(c0[own], ux, uy) - c0[own, 0]
        spot = q0[own] + ux[:, None] * tau0[own] + uy[:, None] * v0[own] + z[:, None] * n0[own]
        return spot, own

    def _spot_influence(self):
        """The gluing spots mapped by the initial creature (K, 3), and how they move with
        each control point's deviation from it (K, M): the map is linear in the creature."""
        g = self.base.influence(self.spot)                      # (K, Nn)
        spot0 = self.spot + g @ self.h0
        # node j (block r, control point i = j mod M) deviates by prop_j times creature i's
        g_dev = (g[:, :-2] * self.prop[None, :-2]).reshape(len(g), -1, self.M).sum(axis=1)
        return spot0, g_dev

    def _energy_scale(self, h):
        """lambda weighs the bending energy against the residuals at the initial creature:
        the raw energy's scale depends on the node spacing (units of length^(3-2m)+2)."""
        r0, e0 = self.terms(self.d0)
        floor = 0.01 * h * len(self.spot)
        return max(float(r0[0]), floor) / max(float(e0[0]), 1e-300)

    # -- the fitness of creatures and the map they give

    def heights(self, creatures):
        """The spline's node displacements for each creature.

        The displacement of a node is its new place minus the node (for the contour's
        nodes ``d_i - q_i``): the heights of the swapped-role spline
        ``SpaceMap(q=nodes + heights, d=nodes)``.

        Parameters
        ----------
        creatures : (S, 3M) or (3M,) array_like of float
            Destination coordinates, ``d_i`` flattened, world units.

        Returns
        -------
        heights : (S, Nn, 3) ndarray of float
        """
        dev = np.atleast_2d(creatures).reshape(-1, self.M, 3) - self.d0[None]
        reps = (len(self.nodes) - 2) // self.M
        dev = np.concatenate([np.tile(dev, (1, reps, 1)), np.zeros((len(dev), 2, 3))], axis=1)
        return self.h0[None] + self.prop[None, :, None] * dev

    def normals_at(self, d):
        """Surface normals at the destinations, from the control points' quadrics.

        Parameters
        ----------
        d : (M, 3) ndarray of float
            Destinations d_i, world units.

        Returns
        -------
        normals : (M, 3) ndarray of float
            Unit normals of each control point's quadric below its destination.
        """
        return self._grad_n(*self._local(d))

    def bounds(self, spread=0.1):
        """The optimiser's box: each destination coordinate within ``spread`` steps of d0.

        Parameters
        ----------
        spread : float
            Half-width of the box, in step lengths ``s_i``.

        Returns
        -------
        lo, hi : (3M,) ndarray of float
            Lower and upper bounds of the creature's coordinates, world units.
        """
        r = spread * np.repeat(self.s, 3)
        x0 = self.d0.reshape(-1)
        return x0 - r, x0 + r

    def population(self, size, seed, spread=0.04):
        """The optimiser's initial population: random distortions of the initial creature.

        Parameters
        ----------
        size : int
            Creatures.
        seed : int
            Seed of the normal deviates.
        spread : float
            Standard deviation of the distortion, in step lengths ``s_i``.

        Returns
        -------
        population : (size, 3M) ndarray of float
            The first creature is d0; all lie within :meth:`bounds`.
        """
        lo, hi = self.bounds()
        rng = np.random.default_rng(seed)
        x0 = self.d0.reshape(-1)
        pop = x0 + rng.normal(0.0, spread, (size, len(x0))) * np.repeat(self.s, 3)
        pop[0] = x0
        return np.clip(pop, lo, hi)

    def terms(self, creatures):
        """The two terms of the fitness: residuals on the gluing spots, bending energy.

        Parameters
        ----------
        creatures : (S, 3M) or (3M,) array_like of float
            Destination coordinates, world units.

        Returns
        -------
        residuals : (S,) ndarray of float
            Sum over the gluing spots of the mapped sample's distance from its control
            point's quadric, world units (towards ``s2``: only samples still over the
            real surface count).
        energy : (S,) ndarray of float
            The map's raw bending energy ``sum_c h_c^T A^-1 h_c``.
        """
        c = np.atleast_2d(creatures).reshape(-1, self.M, 3)
        dev = c - self.d0[None]                                 # (S, M, 3)
        mapped = self.spot0[None] + np.matmul(self.g_dev, dev)
        q0, tau0, v0, n0, c0 = self.frame
        o = self.spot_owner
        rel = mapped - q0[o][None]
        x = np.einsum("skc,kc->sk", rel, tau0[o])
        y = np.einsum("skc,kc->sk", rel, v0[o])
        z = np.einsum("skc,kc->sk", rel, n0[o])
        r = np.abs(z - (quadric_height(c0[o][None], x, y) - c0[o][None, :, 0]))
        if self.towards_s2:                 # the path, not the quadric, models the hole:
            r = r * (y < 0)                 # only the glue onto the real surface counts
        resid = r.sum(axis=1)
        hh = self.heights(c)
        energy = np.einsum("snc,snc->s", hh, np.matmul(self.energy, hh))      # sum_c h_c^T A^-1 h_c
        return resid, energy

    def fitness(self, creatures):
        """Fitness of each creature: ``residuals + lambda * escale * bending energy``.

        Parameters
        ----------
        creatures : (S, 3M) or (3M,) array_like of float
            Destination coordinates, world units.

        Returns
        -------
        fitness : (S,) ndarray of float
            Lower is better.
        """
        r, e = self.terms(creatures)
        return r + self.lam * self.escale * e

    def apply_many(self, creatures):
        """:meth:`apply`'s mapped sheet for a whole population at once (the spline is
        linear in the creature: one influence matrix and its gradient serve them all).

        Parameters
        ----------
        creatures : (S, 3M) array_like of float
            Destination coordinates, world units.

        Yields
        ------
        x, normals, det : ndarray
            Per creature, as :meth:`apply` returns them.
        """
        if not hasattr(self, "_sheet_g"):
            self._sheet_g = self.base.influence(self.sheet_p)                # (P, Nn)
            self._sheet_dg = self.base.influence_gradient(self.sheet_p)      # (3, P, Nn)
        n = self.sheet_n
        for hh in self.heights(np.atleast_2d(creatures)):
            x = self.sheet_p + self._sheet_g @ hh
            # the columns of J = I + grad U: d(x + U)/dx_k
            a, b, c = (self._sheet_dg[k] @ hh + np.eye(3)[k] for k in range(3))
            bc, ca, ab = np.cross(b, c), np.cross(c, a), np.cross(a, b)
            det = np.sum(a * bc, axis=1)
            # J^-T n = (n_0 b x c + n_1 c x a + n_2 a x b) / det: its direction, unit
            nn = unit(np.sign(det)[:, None] * (n[:, :1] * bc + n[:, 1:2] * ca + n[:, 2:] * ab))
            yield x, nn, det

    def apply(self, d):
        """Map the sheet with the destinations ``d``.

        Parameters
        ----------
        d : (M, 3) ndarray of float
            Destinations d_i, world units.

        Returns
        -------
        fwd : SpaceMap
            The forward (original-to-deformed) map: ``fwd.inverse(x)`` moves ``x``.
        x : (P, 3) ndarray of float
            The sheet's points, mapped.
        normals : (P, 3) ndarray of float
            Their unit normals carried by the map (``J^-T n``).
        det : (P,) ndarray of float
            The map's Jacobian determinant at the sheet's points (<= 0: a fold).
        """
        hh = self.heights(d.reshape(1, -1))[0]
        fwd = self.base.moved(self.nodes + hh)           # same nodes d: the factorised system reused
        x = fwd.inverse(self.sheet_p)
        jac = fwd.jacobian(self.sheet_p)
        det = np.linalg.det(jac)
        nn = np.einsum("nij,ni->nj", np.linalg.inv(jac), self.sheet_n)   # J^-T n
        nn = unit(nn)
        return fwd, x, nn, det
