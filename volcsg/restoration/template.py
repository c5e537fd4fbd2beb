"""Restoring from a model: a library shape fitted into the hole by a shape transformation.

The paper's abstract: "the surface of a given model, in particular tooth shape, is
fitted by a shape transformation to extrapolate the remaining surface of a patient's
tooth".  Three steps:

1. **Alignment** (:func:`align`): the model's surface is moved onto the surviving
   surface outside the hole by a similarity (rotation, uniform scale, translation),
   iterating closest points (ICP): a few steps of Umeyama's closed-form fit, then
   linearised point-to-plane steps (which do not slide along the surface); pairs
   whose normals disagree or that lie far apart are left out.  A model that cannot be
   aligned (too far, too small, no overlap) is a ParameterError.
2. **The space map** (:class:`TemplateFit`): nodes ``d_i`` on the patient side (the
   rim's control points, two rings of surviving surface behind them, and fixed nodes
   spread over the surviving surface around the hole, so that the model adapts to the
   patient's other cusps as well as to the rim) and their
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

import weakref
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..errors import ParameterError, TemplateError
from ..fields.points import poisson_subsample, vertex_normals
from ..fields.spacemap import SpaceMap
from ..pipeline import sample_mesh
from ..sampling.volumes import from_mesh
from ..util import unit
from .measures import neighbour_sums
from .projection import project
from .rims import control_points as rim_control_points
from .stretch import SPOT, frame, quadric_height

ICP_ITERATIONS = 40
AFFINE_ITERATIONS = 20     # point-to-plane steps of the affine stage after the similarity
AFFINE_MAX_TURN = 3.0      # degrees: the affine stage may not turn the model further than this from the similarity
AFFINE_GAIN = 0.9          # the affine stage is kept where it lowers the similarity's RMS by 10 % or more
# Every tolerance of the alignment is a share of the surviving surface's extent (the
# object's units), never voxels: the same model is accepted or refused at every voxel size.
ALIGN_TOLERANCE = 0.02     # a surviving point is matched when a model point lies this close (0.2 mm on a 10 mm crown)
ALIGN_PAIR_FLOOR = 0.005   # ICP pairs closer than this always count
ALIGN_MAX_RMS = 0.02       # of the extent: worse is "cannot be aligned"
# share of surviving points that must find a model point nearby: a floor against another
# shape only (a torus for a sphere, a box for a ball: under 20 %), not the judge of a model
# (a patient's own contralateral tooth mirrored matched 29 % of a real molar within 2 %
# of its extent: natural asymmetry is 0.1-0.3 mm); the predicted error judges
# (``method="auto"``)
ALIGN_MIN_OVERLAP = 0.2
ALIGN_MAX_START = 0.1      # of the extent: the median distance to the model before ICP ("roughly in place")
ALIGN_MAX_ANGLE = 30.0     # degrees, and a scale within 1/1.5 .. 1.5: a larger similarity is no alignment
ALIGN_MAX_SCALE = 1.5
ALIGN_MAX_STRETCH = 1.25   # the affine stage's proportions: each axis within 1/1.25 .. 1.25 of the mean scale
# fixed nodes of the warp over the surviving surface around the hole (its other cusps,
# ridges and walls): within FAR_REACH rim radii of the rim's centre, FAR_SPACING rim
# radii apart but at most NONRIGID_SPACING of the object's extent (the non-rigid stage:
# the model follows the patient's surviving surface at every node; a library cusp
# 0.35 mm higher than the patient's: tip +0.19 mm with the rim's nodes alone, +0.12 with
# sparse far nodes)
FAR_REACH = 4.0
FAR_SPACING = 0.75
NONRIGID_SPACING = 0.06
# a far node whose projection onto the model moved further than this share of the extent,
# or did not reach the model's surface, is left out (a part the model does not have)
NONRIGID_MAX_MOVE = 0.04
# a node is projected onto the model by at most PROJECT_STEPS Newton steps of PROJECT_STEP
# voxels (:func:`_onto`), so the model's field must be a distance (a non-vanishing
# gradient) that far from its surface, MODEL_REACH voxels with a margin: a mesh's
# narrow-band level set is clamped 3 voxels out (0.12 mm on a real crown, whose mirrored
# contralateral tooth lies 0.3-0.4 mm from it), where the projections stalled at the
# step cap (the rim's nodes 1.44 mm off the model) and the real molar's hole came out at
# 0.6-1.1 mm; such a model is fitted on its own mesh's level set with that band
PROJECT_STEPS = 6
PROJECT_STEP = 4.0
MODEL_REACH = PROJECT_STEPS * PROJECT_STEP + 2.0


@dataclass(frozen=True)
class Alignment:
    """An affine map ``x -> matrix @ x`` (model to patient), found in two stages: a
    similarity (rotation, uniform scale, translation), then a general affine map (a
    library tooth differs from the patient's in proportions, not only in size).

    Attributes
    ----------
    matrix : (4, 4) ndarray of float64
        The affine matrix (world = matrix @ model).
    scale : float
        Mean scale factor, ``cbrt(det)`` of the linear part.
    angle_deg : float
        Rotation angle of the linear part's rotation (polar decomposition), degrees.
    translation : (3,) ndarray of float64
        World units.
    rms : float
        RMS distance of the matched points after alignment, world units.
    overlap : float
        Share of the surviving points matched by a model point within
        ``ALIGN_TOLERANCE`` of the extent (0..1).
    iterations : int
        ICP iterations run (both stages).
    stretch : (3,) ndarray of float64
        The linear part's singular values over ``scale``: the proportions the affine
        stage changed (all 1 for a similarity).
    stages : dict
        ``{"similarity": {"rms", "overlap"}, "affine": {"rms", "overlap"}}``: the
        residual after each stage (the report adds the non-rigid stage's).
    tolerance : float
        The matching distance, world units (``ALIGN_TOLERANCE`` of the extent).
    """

    matrix: np.ndarray
    scale: float
    angle_deg: float
    translation: np.ndarray
    rms: float
    overlap: float
    iterations: int
    stretch: np.ndarray = None
    stages: dict = None
    tolerance: float = None

    def to_dict(self):
        """The alignment as plain lists and numbers (for ``report.json``)."""
        return {"scale": self.scale, "angle_deg": self.angle_deg, "translation": self.translation.tolist(),
                "rms": self.rms, "overlap": self.overlap, "iterations": self.iterations,
                "stretch": None if self.stretch is None else self.stretch.tolist(),
                "tolerance": self.tolerance, "stages": self.stages}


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


def _rodrigues(w):
    """The rotation matrix of the rotation vector ``w (3,)`` (radians)."""
    t = float(np.linalg.norm(w))
    if t < 1e-15:
        return np.eye(3)
    k = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]) / t
    return np.eye(3) + np.sin(t) * k + (1 - np.cos(t)) * (k @ k)


def _plane_step(x, y, n):
    """One linearised point-to-plane step: the small rotation ``w``, scale ``ds`` (about
    the centroid of ``x``) and translation ``t`` that minimise
    ``sum(((x + w x (x - c) + ds (x - c) + t - y) . n)^2)``; returns the 4x4 update."""
    c = x.mean(axis=0)
    xc = x - c
    a = np.hstack([np.cross(xc, n), np.sum(xc * n, axis=1, keepdims=True), n])      # (K, 7)
    r = -np.sum((x - y) * n, axis=1)
    sol = np.linalg.lstsq(a, r, rcond=None)[0]
    rot, ds, t = _rodrigues(sol[:3]), sol[3], sol[4:]
    m = np.eye(4)
    m[:3, :3] = (1 + ds) * rot
    m[:3, 3] = c + t - (1 + ds) * rot @ c
    return m


def _affine_step(x, y, n):
    """One linearised point-to-plane step of a general affine map: the ``B (3, 3)`` and
    ``t`` that minimise ``sum(((x + B (x - c) + t - y) . n)^2)`` (``c`` the centroid of
    ``x``); returns the 4x4 update."""
    c = x.mean(axis=0)
    xc = x - c
    a = np.hstack([(n[:, :, None] * xc[:, None, :]).reshape(-1, 9), n])            # (K, 12)
    r = -np.sum((x - y) * n, axis=1)
    sol = np.linalg.lstsq(a, r, rcond=None)[0]
    lin = np.eye(3) + sol[:9].reshape(3, 3)
    m = np.eye(4)
    m[:3, :3] = lin
    m[:3, 3] = c + sol[9:] - lin @ c
    return m


def normal_matrix(m4):
    """The matrix that carries row normals under ``m4``'s linear part (``n @ inv(A)``,
    the inverse transpose), up to length."""
    return np.linalg.inv(m4[:3, :3])


def _pairs(model, m4, ps, ns, floor, cut):
    """Closest model point (under ``m4``) of each patient point, and which pairs count:
    normals within 45 degrees and distance under ``cut(distances)`` (at least ``floor``).

    ``model`` is ``(points, normals, tree)``, the tree built once on the model's own
    points: the patient points are carried into the model's frame and looked up there
    (the closest point under a similarity; under the affine stage's small stretch, the
    closest in the model's frame)."""
    model_points, model_normals, tree = model
    lin, t = m4[:3, :3], m4[:3, 3]
    inv = normal_matrix(m4)                     # the inverse: into the model's frame, and its normals out
    _, j = tree.query((ps - t) @ inv.T)
    moved = model_points[j] @ lin.T + t
    dist = np.linalg.norm(moved - ps, axis=1)
    agree = np.sum(unit(model_normals[j] @ inv) * ns, axis=1) > 0.7
    return moved, dist, j, agree & (dist < max(cut(dist), floor))


def _polar(lin):
    """Mean scale, rotation angle (degrees) and proportions of a linear map."""
    u, sv, vt = np.linalg.svd(lin)
    s = float(np.cbrt(np.prod(sv)))
    rot = u @ vt
    angle = float(np.degrees(np.arccos(np.clip((np.trace(rot) - 1) / 2, -1.0, 1.0))))
    return s, angle, sv / s


def align(model_points, model_normals, points, normals, h, *, iterations=ICP_ITERATIONS, affine=True):
    """Align a model's surface onto the surviving surface by ICP: a similarity, then
    (``affine``) a general affine map.

    Parameters
    ----------
    model_points, model_normals : (T, 3) ndarray of float64
        The model's surface samples and outward unit normals, world units.
    points, normals : (P, 3) ndarray of float64
        The surviving surface of the damaged solid (outside the hole).
    h : float
        Voxel size, world units: the surviving points are thinned to one per 4 voxels
        (every tolerance is a share of the extent, see ``ALIGN_TOLERANCE``).
    iterations : int
        ICP iterations of the similarity stage.
    affine : bool
        Whether to run the affine stage (proportions) after the similarity.

    Returns
    -------
    Alignment

    Raises
    ------
    TemplateError
        (a ParameterError) When the model cannot be aligned: it is not roughly in place
        (the surviving surface lies over 10 % of its extent from it on the median before
        ICP), the map found turns it over 30 degrees, scales it beyond 1/1.5..1.5 or
        changes its proportions beyond 1/1.25..1.25, or fewer than a fifth of the
        surviving points find a model point with an agreeing normal within 2 % of the
        extent, or the RMS distance stays above 2 % of the extent (the model is too
        far, too small or another shape).  The message gives the residual that decided.
    """
    sub = poisson_subsample(points, 4 * h)
    ps, ns = points[sub], normals[sub]
    extent = float(np.ptp(points, axis=0).max())
    tol, floor = ALIGN_TOLERANCE * extent, ALIGN_PAIR_FLOOR * extent
    model = (model_points, model_normals, cKDTree(model_points))
    start = float(np.median(model[2].query(ps)[0]))
    if start > ALIGN_MAX_START * extent:
        raise TemplateError(
            f"the template cannot be aligned to the surviving surface: it is not roughly in place (the "
            f"surviving surface lies {start:.3g} from it on the median, over {100 * ALIGN_MAX_START:.0f}% of "
            f"the object's extent {extent:.3g}); move it near the damaged object first")

    def residual(m):
        _, dist, _, ok = _pairs(model, m, ps, ns, tol, lambda d: tol)
        return (float(np.sqrt(np.mean(dist[ok] ** 2))) if ok.any() else float("inf")), float(np.mean(ok))

    m4, runs = _similarity_stage(model, ps, ns, floor, iterations)
    sim_rms, sim_overlap = residual(m4)
    stages = {"similarity": {"rms": sim_rms, "overlap": sim_overlap}}
    if affine:
        best = m4
        m4, more = _affine_stage(model, m4, ps, ns, floor)
        runs += more
        aff_rms, aff_overlap = residual(m4)
        # proportions are changed only where that fits clearly better (on a nearly
        # symmetric part a shear can stand in for a rotation and fit no better), and
        # not where it turns the model away from the similarity's pose (on a nearly
        # round part the turn is not seen by the surface, and the affine steps drift in it)
        turn = _polar(m4[:3, :3] @ np.linalg.inv(best[:3, :3]))[1]
        if not (aff_rms < AFFINE_GAIN * sim_rms and aff_overlap >= sim_overlap - 0.02
                and turn <= AFFINE_MAX_TURN):
            m4, aff_rms, aff_overlap = best, sim_rms, sim_overlap
        stages["affine"] = {"rms": aff_rms, "overlap": aff_overlap}
    rms, overlap = residual(m4)
    s, angle, stretch = _polar(m4[:3, :3])
    _refuse(rms, overlap, s, angle, stretch, extent, tol, "affine" if affine else "similarity")
    return Alignment(m4, s, angle, m4[:3, 3].copy(), rms, overlap, runs, stretch, stages, tol)


def _similarity_stage(model, ps, ns, floor, iterations):
    """ICP with a similarity: a few point-to-point (Umeyama) steps find the basin,
    point-to-plane steps then converge without sliding along the surface (rotations
    about a near-symmetry).  Returns the 4x4 matrix and the iterations run."""
    m4, runs = np.eye(4), 0
    for it in range(iterations):
        moved, dist, j, ok = _pairs(model, m4, ps, ns, floor, lambda d: 3 * np.median(d))
        runs += 1
        if np.count_nonzero(ok) < 10:
            break
        if it < 5:
            s, rot, t = _similarity(model[0][j[ok]], ps[ok])
            m4 = np.eye(4)
            m4[:3, :3], m4[:3, 3] = s * rot, t
        else:
            step = _plane_step(moved[ok], ps[ok], ns[ok])
            m4 = step @ m4
            if np.abs(step - np.eye(4)).max() < 1e-7:
                break
    return m4, runs


def _affine_stage(model, m4, ps, ns, floor):
    """Point-to-plane ICP steps of a general affine map from ``m4``: the 4x4 matrix and
    the iterations run."""
    runs = 0
    for _ in range(AFFINE_ITERATIONS):
        moved, dist, j, ok = _pairs(model, m4, ps, ns, floor, lambda d: 3 * np.median(d))
        runs += 1
        if np.count_nonzero(ok) < 20:
            break
        step = _affine_step(moved[ok], ps[ok], ns[ok])
        m4 = step @ m4
        if np.abs(step - np.eye(4)).max() < 1e-7:
            break
    return m4, runs


def _refuse(rms, overlap, s, angle, stretch, extent, tol, last):
    """The TemplateError of an alignment that is none (see :func:`align`), naming the
    figure that decided."""
    if overlap < ALIGN_MIN_OVERLAP or rms > ALIGN_MAX_RMS * extent:
        raise TemplateError(
            f"the template cannot be aligned to the surviving surface: after the {last} stage only "
            f"{100 * overlap:.0f}% of it lies within {tol:.3g} ({100 * ALIGN_TOLERANCE:g}% of the object's "
            f"extent {extent:.3g}) of the template (need {100 * ALIGN_MIN_OVERLAP:.0f}%), RMS {rms:.3g} "
            f"(limit {ALIGN_MAX_RMS * extent:.3g}); is the template too far, too small or another shape?")
    if angle > ALIGN_MAX_ANGLE or not 1 / ALIGN_MAX_SCALE <= s <= ALIGN_MAX_SCALE:
        raise TemplateError(
            f"the template cannot be aligned to the surviving surface: it would have to be turned "
            f"{angle:.1f} degrees and scaled by {s:.3g} (limits {ALIGN_MAX_ANGLE:.0f} degrees, "
            f"{1 / ALIGN_MAX_SCALE:.2f}..{ALIGN_MAX_SCALE:.2f}); is it the right model, of the right size?")
    if stretch.max() > ALIGN_MAX_STRETCH or stretch.min() < 1 / ALIGN_MAX_STRETCH:
        raise TemplateError(
            f"the template cannot be aligned to the surviving surface: its proportions would have to change "
            f"by {stretch.min():.3g}..{stretch.max():.3g} (limit {1 / ALIGN_MAX_STRETCH:.2f}..{ALIGN_MAX_STRETCH:.2f}); "
            f"is it a model of the same kind of object?")


def _onto(shape, p, normals, h):
    """Points of ``shape``'s surface reached from ``p`` along ``normals``: six Newton
    steps of at most 4 voxels (:func:`~volcsg.restoration.projection.project`)."""
    return project(shape, p, h, along=normals, iters=PROJECT_STEPS, max_step=PROJECT_STEP * h)[0]


def _off_surface(shape, x, h):
    """``|f| / |grad f|`` at ``x``: about how far each point lies from ``shape``'s surface."""
    g = shape.gradient(x, eps=0.25 * h)
    return np.abs(shape(x)) / np.maximum(np.linalg.norm(g, axis=1), 1e-6)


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
    far_points : (F, 3) ndarray of float64, optional
        The whole surviving surface: the far nodes are picked from it (none without).
    """

    RINGS = (0.5, 1.0)      # ring nodes, in sheet widths behind the rim

    def __init__(self, model, rim, control, surface, points, h, lam, m, far_points=None):
        self.model, self.h, self.lam, self.m, self.rim = model, h, lam, m, rim
        q, n, inward = rim_control_points(rim, control, h)
        self.M = len(q)
        self.width = max(0.25 * rim.radius, 4 * h)
        self.frame = frame(q, n, inward, cKDTree(points), points, self.width)
        rings = [_onto(surface, q - f * self.width * inward, n, h) for f in self.RINGS]
        nodes = np.vstack([q] + rings)
        outward = unit(-surface.gradient(nodes, eps=0.25 * h))       # f > 0 inside
        counter = _onto(model, nodes, outward, h)
        self.far_dropped = 0
        if far_points is not None:
            far, far_out, far_counter = self._far_nodes(far_points, rim, surface, model)
            nodes, counter = np.vstack([nodes, far]), np.vstack([counter, far_counter])
            outward = np.vstack([outward, far_out])
        self.nodes, self.counter0 = nodes, counter              # d_i: patient side, q_i: on the model
        self.base = SpaceMap(self.nodes, self.nodes, m=m)       # identity on these nodes
        self.energy = self.base.energy_matrix
        self._spots()
        r0, e0 = self.terms(self.x0[None])
        self.escale = max(float(r0[0]), 0.01 * h * len(self.spot)) / max(float(e0[0]), 1e-300)

    def _far_nodes(self, pts, rim, surface, model):
        """The non-rigid stage's fixed nodes over the rest of the surviving surface: the
        points further than two sheet widths from the rim and within ``FAR_REACH`` rim
        radii of its centre, ``FAR_SPACING`` rim radii apart but at most
        ``NONRIGID_SPACING`` of the extent, with their outward normals and their
        projections onto the model.  A node whose projection does not reach the model's
        surface or moves further than ``NONRIGID_MAX_MOVE`` of the extent is left out
        (``far_dropped`` counts them): the model lacks that part."""
        extent = float(np.ptp(pts, axis=0).max())
        far = pts[self.beyond_rim(pts)]
        if not len(far):
            return np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3))
        far = far[poisson_subsample(far, min(FAR_SPACING * rim.radius, NONRIGID_SPACING * extent))]
        out = unit(-surface.gradient(far, eps=0.25 * self.h))
        counter = _onto(model, far, out, self.h)
        ok = (_off_surface(model, counter, self.h) < 0.25 * self.h) & (np.linalg.norm(counter - far, axis=1) < NONRIGID_MAX_MOVE * extent)
        self.far_dropped = int(np.count_nonzero(~ok))
        return far[ok], out[ok], counter[ok]

    def beyond_rim(self, pts):
        """Which of ``pts`` lie further than two sheet widths from the rim and within
        ``FAR_REACH`` rim radii of its centre: where the far nodes pin the warp."""
        near_rim = cKDTree(self.rim.points).query(pts)[0] <= 2.0 * self.width
        return ~near_rim & (np.linalg.norm(pts - self.rim.points.mean(axis=0), axis=1) < FAR_REACH * self.rim.radius)

    def residuals(self, spacemap, points):
        """How far the surviving surface lies from the model before and after the warp
        ``spacemap``: the RMS of ``|f| / |grad f|`` of the aligned and of the warped model
        at ``points`` thinned to one per 4 voxels, beyond the rim (:meth:`beyond_rim`),
        world units (the non-rigid stage's residual)."""
        pts = points[poisson_subsample(points, 4 * self.h)]
        pts = pts[self.beyond_rim(pts)]
        warped = self.model.mapped(spacemap, bounds=self.model.bounds)
        out = {}
        for key, shp in (("rms_before", self.model), ("rms_after", warped)):
            d = _off_surface(shp, pts, self.h)
            out[key] = float(np.sqrt(np.mean(d * d)))
        out["points"] = int(len(pts))
        return out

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
        mapped = self.spot_fixed[None] + np.matmul(self.g_rim, hh[:, :self.M])
        vals = self.model(mapped.reshape(-1, 3)).reshape(len(hh), -1)
        resid = np.abs(vals / self.glen[None]).sum(axis=1)
        energy = np.einsum("snc,snc->s", hh, np.matmul(self.energy, hh))      # sum_c h_c^T A^-1 h_c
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
        return self.base.moved(counter)                  # same nodes: the factorised system reused


def surface_points(shape, voxel_size, cluster=None):
    """Vertices and outward unit normals of a shape's mesh (through
    :func:`volcsg.pipeline.sample_mesh`).

    Parameters
    ----------
    shape : Shape
        A bounded solid.
    voxel_size : float
        Sampling and meshing resolution, world units.
    cluster : volcsg.parallel.cluster.Cluster, optional

    Returns
    -------
    points, normals : (P, 3) ndarray of float64
        Marching-cubes vertices, world units, and their area-weighted outward unit normals.
    """
    _, m = sample_mesh(shape, voxel_size, cluster=cluster)
    return m.vertices, vertex_normals(m)[0]


# (id, voxel size) -> (weak reference, result): the last few templates' (a fill and its
# prediction share one)
_FITTING_MODELS = {}


def fitting_model(template, voxel_size, cluster=None):
    """The template as the fit needs it, and its surface samples: the template itself
    where its field is a distance out to ``MODEL_REACH`` voxels from its surface (its
    gradient does not vanish there), else the level set of its own mesh at
    ``voxel_size`` with a band of ``MODEL_REACH`` voxels (a mesh's narrow-band level
    set, clamped a few voxels out, cannot take a node projected from further away).

    The result of the last few templates is kept while they live (``method="auto"``
    fits each model twice, for its fill and its prediction); never change it.

    Returns
    -------
    model : Shape
    points, normals : (P, 3) ndarray of float64
        As :func:`surface_points` gives them.
    """
    key = (id(template), float(voxel_size))
    hit = _FITTING_MODELS.get(key)
    if hit is not None and hit[0]() is template:
        return hit[1]
    _, m = sample_mesh(template, voxel_size, cluster=cluster)
    points, normals = m.vertices, vertex_normals(m)[0]
    model = template
    if not _distance_reaches(template, points, normals, MODEL_REACH * voxel_size, voxel_size):
        try:
            model = from_mesh(m, voxel_size=voxel_size, band=MODEL_REACH)
        except ParameterError:          # a band beyond the memory budget: the model as given
            model = template
    while len(_FITTING_MODELS) >= 4:
        _FITTING_MODELS.pop(next(iter(_FITTING_MODELS)))
    _FITTING_MODELS[key] = (weakref.ref(template), (model, points, normals))
    return model, points, normals


def _distance_reaches(shape, points, normals, reach, h, count=512):
    """Whether ``shape``'s field keeps its gradient ``reach`` off its surface: at
    ``count`` of its surface samples moved ``reach`` out and in along their normals,
    the median gradient length is at least a tenth of that on the surface (a clamped
    band's is zero)."""
    pick = np.linspace(0, len(points) - 1, min(count, len(points))).round().astype(int)
    p, n = points[pick], normals[pick]
    glen = [np.linalg.norm(shape.gradient(x, eps=0.25 * h), axis=1) for x in (p, p + reach * n, p - reach * n)]
    return bool(np.median(np.concatenate(glen[1:])) >= 0.1 * np.median(glen[0]))


def warped_surface(spacemap, points, normals, iters=4):
    """Where the warp carries the model's surface: the points ``x`` with
    ``x + U(x) = p`` for model surface points ``p``, and their normals ``J^T n``.

    Solved by fixed-point iteration ``x <- p - U(x)`` (the map is close to the
    identity: the displacements are small against their spacing).

    Parameters
    ----------
    spacemap : SpaceMap
        The template's map (``U(d_i) = q_i - d_i``: patient side to model side).
    points, normals : (N, 3) ndarray of float64
        Surface samples of the aligned model and their unit outward normals.
    iters : int

    Returns
    -------
    points, normals : (N, 3) ndarray of float64
        The warped surface, patient space; unit normals.
    """
    x = points.copy()
    for _ in range(iters):
        x = points - spacemap.displacement(x)
    jac = spacemap.jacobian(x)                          # rows: components of x + U(x)
    return x, unit(np.einsum("nij,ni->nj", jac, normals))


def point_roughness(points, normals, radius):
    """The angle between each point's normal and the mean normal of the points within
    ``radius`` (degrees): :func:`~volcsg.restoration.measures.roughness` for a point
    sample of a surface."""
    mean = neighbour_sums(points, normals, np.arange(len(points)), radius)
    cos = np.sum(unit(mean) * normals, axis=1)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


class Recorder:
    """Wraps a fitness function and keeps, per call (one generation of a vectorised
    optimiser), the best creature and its fitness, and the last batch evaluated (the
    final population), and the first batch (the initial population)."""

    def __init__(self, fitness):
        self.fitness, self.best, self.first, self.last = fitness, [], None, None

    def __call__(self, creatures):
        c = np.atleast_2d(creatures)
        f = self.fitness(c)
        i = int(np.argmin(f))
        self.best.append((float(f[i]), c[i].copy()))
        self.last = (c.copy(), f.copy())
        if self.first is None:
            self.first = self.last
        return f

    def checkpoints(self, measure, count=10):
        """The best creature so far at up to ``count`` generations, measured:
        ``[{"generation", "fitness", **measure}]``; ``measure(creatures)`` gives a dict
        per creature."""
        running, best = [], (np.inf, None)
        for f, c in self.best:
            best = min(best, (f, c), key=lambda t: t[0])
            running.append(best)
        picks = sorted(set(np.linspace(0, len(running) - 1, min(count, len(running))).round().astype(int)))
        q = measure(np.array([running[i][1] for i in picks]))
        return [{"generation": int(i), "fitness": running[i][0], **qi} for i, qi in zip(picks, q)]

    def rank_correlation(self, measure, keys=("roughness_deg", "hole_rms"), most=16):
        """Spearman's rank correlation between fitness and each of ``measure``'s
        ``keys`` over the first and the last population evaluated (a key is left out
        where a value is missing or all are equal); of a larger population, ``most``
        creatures evenly spread over its fitness ranks are measured (a diagnostic: each
        measure maps the creature's whole patch)."""
        from scipy.stats import spearmanr

        out = {}
        for which, (pop, fpop) in (("first", self.first), ("last", self.last)):
            if len(pop) > most:
                pick = np.argsort(fpop, kind="stable")[np.linspace(0, len(pop) - 1, most).round().astype(int)]
                pop, fpop = pop[pick], fpop[pick]
            qp = measure(pop)
            out[which] = {"creatures": int(len(pop))}
            for key in keys:
                vals = [x[key] for x in qp]
                if all(v is not None for v in vals) and np.ptp(vals) > 0:
                    out[which][key] = float(spearmanr(fpop, vals)[0])
        return out


def quality(fit, creatures, model_pts, model_nrm, region, reference_pts, h):
    """What a user would see of the patch each creature makes, without meshing it.

    Parameters
    ----------
    fit : TemplateFit
    creatures : (S, 3M) ndarray
    model_pts, model_nrm : (T, 3) ndarray
        The aligned model's surface samples and normals.
    region : Shape
        The hole's region: only warped points inside it count.
    reference_pts : (R, 3) ndarray or None
        Dense samples of the intact surface (for the hole error).
    h : float
        Voxel size.

    Returns
    -------
    list of dict
        Per creature: ``roughness_deg`` (mean point roughness within 3 voxels) and
        ``hole_rms`` (RMS distance to the reference samples; None without them).
    """
    tree = None if reference_pts is None else cKDTree(reference_pts)
    near = region(model_pts) > -4 * h
    out = []
    for c in creatures:
        x, n = warped_surface(fit.spacemap(c), model_pts[near], model_nrm[near])
        inside = region(x) > 0
        rough = float(point_roughness(x[inside], n[inside], 3 * h).mean()) if inside.sum() > 3 else None
        rms = None
        if tree is not None and inside.any():
            rms = float(np.sqrt(np.mean(tree.query(x[inside])[0] ** 2)))
        out.append({"roughness_deg": rough, "hole_rms": rms})
    return out


def views(fit, spacemap, voxel_size):
    """Meshes of the aligned model and of the whole model warped by ``spacemap``, for a
    picture (sampled at ``voxel_size``, typically coarser than the restoration's: the
    warped model has no interval bound and is sampled densely in its box).

    Returns
    -------
    aligned, warped : Mesh
    """
    lo, hi = fit.model.bounds
    pad = 0.05 * (hi - lo)
    _, aligned = sample_mesh(fit.model, voxel_size)
    _, warped = sample_mesh(fit.model.mapped(spacemap, bounds=(lo - pad, hi + pad)), voxel_size)
    return aligned, warped
