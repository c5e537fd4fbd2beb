"""Restoring from a model: a library shape fitted into the hole by a shape transformation.

The paper's abstract: "the surface of a given model, in particular tooth shape, is
fitted by a shape transformation to extrapolate the remaining surface of a patient's
tooth".  Three steps:

1. **Alignment** (:func:`align`): the model's surface is moved onto the surviving
   surface outside the hole by a similarity (rotation, uniform scale, translation),
   iterating closest points (ICP) with Umeyama's closed-form fit; pairs whose
   normals disagree or that lie far apart are left out.  A model that cannot be
   aligned (too far, too small, no overlap) is a ParameterError.
2. **The space map** (:class:`TemplateFit`): nodes ``d_i`` on the patient side (the
   rim's control points and two rings of surviving surface behind them) and their
   counterparts ``q_i`` on the aligned model (each node projected onto the model's
   surface); the volume spline ``U`` with ``U(d_i) = q_i - d_i`` warps the model,
   ``f'(x) = f(x + U(x))``, so that its surface passes through the nodes: the model
   glues to the rim and carries its own shape (cusps, fissures) into the hole.
3. **Optimisation**: the creature is the ``3M`` counterparts of the rim's control
   points (the rings' stay where they were projected); the fitness is the paper's
   ``sum r_ij + lambda h^T A^-1 h`` with ``h_i = q_i - d_i``, where the gluing spots are
   ``5 x 5`` samples at each control point straddling the rim: two rows on the
   surviving surface behind it (position) and two on that surface's quadric
   continuation in front of it (tangent continuity across the rim), and ``r`` is the
   warped model's signed distance there.  The map is linear in the creature, so a
   population is evaluated with a matrix product and one evaluation of the model.

The hole is then filled with the warped model's material inside the grown region
(:class:`~volcsg.restoration.graft.Grafted`); the surviving surface is kept exactly.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..errors import ParameterError
from ..fields.points import poisson_subsample, vertex_normals
from ..fields.spacemap import SpaceMap
from ..pipeline import sample_mesh
from ..util import unit
from .rims import control_points as rim_control_points
from .stretch import SPOT, frame, quadric_height

ICP_ITERATIONS = 40
ALIGN_MAX_RMS = 0.02       # of the surviving surface's extent: worse is "cannot be aligned"
ALIGN_MIN_OVERLAP = 0.5    # share of surviving points that must find a model point nearby


@dataclass(frozen=True)
class Alignment:
    """A similarity ``x -> scale * rotation @ x + translation`` (model to patient).

    Attributes
    ----------
    matrix : (4, 4) ndarray of float64
        The affine matrix (world = matrix @ model).
    scale : float
        Uniform scale factor.
    angle_deg : float
        Rotation angle, degrees.
    translation : (3,) ndarray of float64
        World units.
    rms : float
        RMS distance of the paired points after alignment, world units.
    overlap : float
        Share of the surviving points paired with a model point (0..1).
    iterations : int
        ICP iterations run.
    """

    matrix: np.ndarray
    scale: float
    angle_deg: float
    translation: np.ndarray
    rms: float
    overlap: float
    iterations: int

    def to_dict(self):
        """The alignment as plain lists and numbers (for ``report.json``)."""
        return {"scale": self.scale, "angle_deg": self.angle_deg, "translation": self.translation.tolist(),
                "rms": self.rms, "overlap": self.overlap, "iterations": self.iterations}


def _similarity(x, y):
    """Umeyama's least-squares similarity ``y ~ s R x + t`` for paired points ``(K, 3)``."""
    mx, my = x.mean(axis=0), y.mean(axis=0)
    xc, yc = x - mx, y - my
    u, sv, vt = np.linalg.svd(yc.T @ xc / len(x))
    d = np.eye(3)
    d[2, 2] = np.sign(np.linalg.det(u @ vt))
    rot = u @ d @ vt
    s = float(np.trace(np.diag(sv) @ d) / (xc ** 2).sum(axis=1).mean())
    return s, rot, my - s * rot @ mx


def align(model_points, model_normals, points, normals, h, *, iterations=ICP_ITERATIONS):
    """Align a model's surface onto the surviving surface by ICP with a similarity.

    Parameters
    ----------
    model_points, model_normals : (T, 3) ndarray of float64
        The model's surface samples and outward unit normals, world units.
    points, normals : (P, 3) ndarray of float64
        The surviving surface of the damaged solid (outside the hole).
    h : float
        Voxel size, world units: pairs closer than 2 voxels are always used.
    iterations : int
        ICP iterations.

    Returns
    -------
    Alignment

    Raises
    ------
    ParameterError
        When the model cannot be aligned: fewer than half of the surviving points find
        a model point with an agreeing normal, or the RMS distance stays above 2 % of
        the surviving surface's extent (the model is too far, too small or another
        shape).
    """
    sub = poisson_subsample(points, 4 * h)
    ps, ns = points[sub], normals[sub]
    s, rot, t = 1.0, np.eye(3), np.zeros(3)
    extent = float(np.ptp(points, axis=0).max())
    for it in range(iterations):
        tree = cKDTree(s * model_points @ rot.T + t)
        dist, j = tree.query(ps)
        ok = (np.sum((model_normals[j] @ rot.T) * ns, axis=1) > 0.7) & (dist < max(3 * np.median(dist), 2 * h))
        if np.count_nonzero(ok) < 10:
            break
        s, rot, t = _similarity(model_points[j[ok]], ps[ok])
    tree = cKDTree(s * model_points @ rot.T + t)
    dist, j = tree.query(ps)
    ok = (np.sum((model_normals[j] @ rot.T) * ns, axis=1) > 0.7) & (dist < 4 * h)
    overlap = float(np.mean(ok))
    rms = float(np.sqrt(np.mean(dist[ok] ** 2))) if ok.any() else float("inf")
    if overlap < ALIGN_MIN_OVERLAP or rms > ALIGN_MAX_RMS * extent:
        raise ParameterError(
            f"the template cannot be aligned to the surviving surface: after ICP only {100 * overlap:.0f}% of "
            f"it lies within 4 voxels of the template (need {100 * ALIGN_MIN_OVERLAP:.0f}%), RMS "
            f"{rms:.3g} (limit {ALIGN_MAX_RMS * extent:.3g}); is the template too far, too small or another shape?")
    m4 = np.eye(4)
    m4[:3, :3], m4[:3, 3] = s * rot, t
    angle = float(np.degrees(np.arccos(np.clip((np.trace(rot) - 1) / 2, -1.0, 1.0))))
    return Alignment(m4, s, angle, t, rms, overlap, it + 1)


def project(shape, p, normals, h, iters=6):
    """Points of ``shape``'s surface reached from ``p`` along ``normals`` by Newton steps.

    Parameters
    ----------
    shape : Shape
    p, normals : (N, 3) ndarray of float64
        Start points and the unit directions to move along, world units.
    h : float
        Voxel size: the finite-difference step of the gradient is ``h / 4``.
    iters : int

    Returns
    -------
    (N, 3) ndarray of float64
    """
    x = p.copy()
    for _ in range(iters):
        f = shape(x)
        g = np.sum(shape.gradient(x, eps=0.25 * h) * normals, axis=1)
        step = f / np.where(np.abs(g) > 1e-3, g, np.copysign(1e-3, g + 1e-300))
        x = x - np.clip(step, -4 * h, 4 * h)[:, None] * normals
    return x


class TemplateFit:
    """The warp of an aligned model onto the rim, and its fitness (see the module text).

    Parameters
    ----------
    model : Shape
        The aligned model (the template after :func:`align`).
    rim : Rim
        The hole's rim (:func:`~volcsg.restoration.rims.find_rims`).
    control : int or (M, 3) array_like
        The rim's control points: a count or the points.
    surface : Shape
        The damaged solid (its surface gives the rings of nodes behind the rim).
    points : (P, 3) ndarray of float64
        Surviving surface points around the hole (for the rim's quadrics).
    h : float
        Voxel size, world units.
    lam : float
        Weight of the (scaled) bending energy.
    m : int
        Order of the volume spline.
    """

    RINGS = (0.5, 1.0)      # ring nodes, in sheet widths behind the rim

    def __init__(self, model, rim, control, surface, points, h, lam, m):
        self.model, self.h, self.lam, self.m = model, h, lam, m
        q, n, inward = rim_control_points(rim, control, h)
        self.M = len(q)
        self.width = max(0.25 * rim.radius, 4 * h)
        self.frame = frame(q, n, inward, cKDTree(points), points, self.width)
        rings = [project(surface, q - f * self.width * inward, n, h) for f in self.RINGS]
        self.nodes = np.vstack([q] + rings)                     # d_i: patient side
        outward = unit(-surface.gradient(self.nodes, eps=0.25 * h))   # f > 0 inside
        self.counter0 = project(model, self.nodes, outward, h)  # q_i: on the model
        self.base = SpaceMap(self.nodes, self.nodes, m=m)       # identity on these nodes
        self.energy = self.base.energy_matrix
        self._spots()
        r0, e0 = self.terms(self.x0[None])
        self.escale = max(float(r0[0]), 0.01 * h * len(self.spot)) / max(float(e0[0]), 1e-300)

    @property
    def x0(self):
        """The initial creature: the rim nodes' projections onto the model, ``(3M,)``."""
        return self.counter0[:self.M].reshape(-1)

    def _spots(self):
        """Gluing spots: ``SPOT x SPOT`` samples per control point, along the rim and
        across it (two rows behind on the surface, the middle row on the rim, two in
        front on the surface's quadric continuation); their influence matrix and the
        model's gradient length there (signed distance = value / gradient)."""
        q0, tau0, v0, n0, c0 = self.frame
        edge = np.linalg.norm(np.roll(q0, -1, axis=0) - q0, axis=1)
        du = edge / SPOT
        gu = (np.arange(SPOT) - SPOT // 2).astype(float)
        gv = (np.arange(SPOT) - SPOT // 2) * (0.5 * self.width / (SPOT // 2))
        ux = np.broadcast_to((du[:, None] * gu[None, :])[:, :, None], (self.M, SPOT, SPOT))
        uy = np.broadcast_to(gv[None, None, :], (self.M, SPOT, SPOT))   # v0 points into the hole
        own = np.repeat(np.arange(self.M), SPOT * SPOT)
        ux, uy = ux.reshape(-1), uy.reshape(-1)
        z = quadric_height(c0[own], ux, uy) - c0[own, 0]
        self.spot = q0[own] + ux[:, None] * tau0[own] + uy[:, None] * v0[own] + z[:, None] * n0[own]
        g = self.base.influence(self.spot)                      # (K, Nn)
        self.g_rim = g[:, :self.M]
        self.spot_fixed = self.spot + g[:, self.M:] @ (self.counter0[self.M:] - self.nodes[self.M:])
        grad = self.model.gradient(self.spot_fixed + self.g_rim @ (self.counter0[:self.M] - self.nodes[:self.M]),
                                   eps=0.25 * self.h)
        self.glen = np.maximum(np.linalg.norm(grad, axis=1), 1e-6)

    def heights(self, creatures):
        """Node displacements ``h_i = q_i - d_i``, ``(S, Nn, 3)``, for creatures ``(S, 3M)``."""
        c = np.atleast_2d(creatures).reshape(-1, self.M, 3)
        rest = np.broadcast_to(self.counter0[self.M:] - self.nodes[self.M:], (len(c),) + self.nodes[self.M:].shape)
        return np.concatenate([c - self.nodes[None, :self.M], rest], axis=1)

    def terms(self, creatures):
        """Gluing residuals ``sum r_ij`` (world units) and bending energies, ``(S,)`` each."""
        hh = self.heights(creatures)
        mapped = self.spot_fixed[None] + np.einsum("km,smc->skc", self.g_rim, hh[:, :self.M])
        vals = self.model(mapped.reshape(-1, 3)).reshape(len(hh), -1)
        resid = np.abs(vals / self.glen[None]).sum(axis=1)
        energy = np.einsum("snc,nk,skc->s", hh, self.energy, hh)
        return resid, energy

    def fitness(self, creatures):
        """``sum r_ij + lambda * escale * h^T A^-1 h`` for creatures ``(S, 3M)``."""
        r, e = self.terms(creatures)
        return r + self.lam * self.escale * e

    def bounds(self, spread=None):
        """The creature's box: each counterpart within a tenth of a sheet width of its projection."""
        r = 0.1 * self.width if spread is None else spread
        return self.x0 - r, self.x0 + r

    def population(self, size, seed, spread=None):
        """``size`` random distortions of the initial creature (the first is it), in the box."""
        lo, hi = self.bounds()
        rng = np.random.default_rng(seed)
        s = 0.01 * self.width if spread is None else spread   # wider: most creatures glue worse than x0
        pop = self.x0 + rng.normal(0.0, s, (size, len(self.x0)))
        pop[0] = self.x0
        return np.clip(pop, lo, hi)

    def spacemap(self, creature):
        """The volume spline for ``creature``: ``U(d_i) = q_i - d_i`` at every node."""
        counter = self.counter0.copy()
        counter[:self.M] = np.asarray(creature, dtype=np.float64).reshape(self.M, 3)
        return SpaceMap(counter, self.nodes, m=self.m)


def model_surface(model, h, cluster=None):
    """The model's surface samples and unit normals at voxel size ``h`` (its mesh's vertices).

    Returns
    -------
    points, normals : (T, 3) ndarray of float64
    """
    _, tm = sample_mesh(model, h, cluster=cluster)
    vn, _ = vertex_normals(tm)
    return tm.vertices, unit(vn)
