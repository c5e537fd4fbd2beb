"""The hole as every restoration method sees it, and the same hole enlarged over surface
that survives: what predicts a restoration's error without the intact object.

:func:`problem` samples the damaged solid once and keeps what every method starts
from: its mesh, the surviving surface outside the region, the rims and the patch of
surface the fill is fitted to.  :func:`held_out` hides a band of that surviving surface
around the rims (the region grown by ``PREDICT_BAND`` rim radii) without sampling
anything again: the enlarged hole's surviving surface is the same mesh's vertices
outside the grown region.  A method restores the enlarged hole, and the distance of
its surface inside the band to the hidden surface — which is known — is its
``predicted_error`` (:func:`band_error`): the paper's gluing spots (small patches of
surviving data where the blended surface is compared with the given one) made into
held-out data, so that they measure prediction rather than fit.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import EmptyResultError, ParameterError
from ..fields.points import poisson_subsample, vertex_normals
from ..meshing.mesh import Mesh
from ..pipeline import sample_mesh
from ..shapes.base import Shape
from .measures import surface_error
from .rims import find_rims

# the hidden band's width, in rim radii (at least PREDICT_MIN_VOXELS voxels): wide
# enough that the enlarged hole asks a method to continue the surface as far as the
# real hole does from its rim to its middle, narrow enough to leave the rim's own
# neighbourhood as data
PREDICT_BAND = 0.5
PREDICT_MIN_VOXELS = 4.0


@dataclass
class Problem:
    """The damaged solid's surface around one hole, sampled once.

    Attributes
    ----------
    damaged, region : Shape
        The damaged solid and the region that removed material.
    h, g : float
        Voxel size and the region's growth (world units): surface within ``g`` of the
        region is not data.
    mesh : Mesh
        The damaged solid's mesh at ``h``.
    normals : (V, 3) ndarray
        Its vertex normals.
    points, point_normals : (S, 3) ndarray
        The surviving surface (vertices outside the region grown by ``g``).
    values : (S,) ndarray
        The region's field at those points.
    removed : (R, 3) ndarray
        The other vertices (the cut surface).
    rims : list of Rim
    patch, patch_normals : (P, 3) ndarray
        The surviving surface near the hole, one point per voxel: what the field is
        fitted to.
    """

    damaged: Shape
    region: Shape
    h: float
    g: float
    mesh: Mesh
    normals: np.ndarray
    points: np.ndarray
    point_normals: np.ndarray
    values: np.ndarray
    removed: np.ndarray
    rims: list
    patch: np.ndarray
    patch_normals: np.ndarray


def problem(damaged, region, h, g, patch=None, cluster=None):
    """Sample ``damaged`` at ``h`` and find the hole ``region`` made in it.

    Raises
    ------
    ParameterError
        When the region removes (nearly) all of the surface or cuts none of it.
    """
    _, dm = sample_mesh(damaged, h, cluster=cluster)
    return problem_from(dm, vertex_normals(dm)[0], damaged, region, h, g, patch)


def problem_from(mesh, normals, damaged, region, h, g, patch=None):
    """The :class:`Problem` of ``region``'s hole on the already sampled ``mesh`` of
    ``damaged`` (the surface outside the region grown by ``g`` is the data)."""
    rv = region(mesh.vertices)
    surv = rv < -g
    if np.count_nonzero(surv) < 10:
        raise ParameterError("the region removes (nearly) all of the damaged surface: nothing to fill from")
    pts, nrm = mesh.vertices[surv], normals[surv]
    rims = find_rims(pts, nrm, region, h, g, removed=mesh.vertices[~surv])
    reach = 1.5 * max(r.radius for r in rims) + 4 * h if patch is None else patch
    local = rv[surv] > -reach
    keep = poisson_subsample(pts[local], h)                 # marching-cubes vertices lie ~0.6 voxels apart
    return Problem(damaged, region, h, g, mesh, normals, pts, nrm, rv[surv], mesh.vertices[~surv], rims,
                   pts[local][keep], nrm[local][keep])


@dataclass
class HeldOut:
    """The hole enlarged over surviving surface (:func:`held_out`).

    Attributes
    ----------
    problem : Problem
        The enlarged hole: ``damaged - hidden`` and ``hidden``.
    band : Shape
        Where the hidden surface is known: inside ``hidden``, outside the region grown by
        ``g``.
    truth : Mesh
        The damaged mesh's faces outside the region grown by ``g`` (an open mesh).
    width : float
        The band's width, world units.
    """

    problem: Problem
    band: Shape
    truth: Mesh
    width: float


def held_out(pb, patch=None):
    """The hole of ``pb`` with a band of ``PREDICT_BAND`` rim radii of its surviving
    surface hidden, built from ``pb``'s mesh without sampling again.

    Raises
    ------
    ParameterError
        When the enlarged hole leaves too little surface, or has no rim.
    """
    width = max(PREDICT_BAND * max(r.radius for r in pb.rims), PREDICT_MIN_VOXELS * pb.h)
    hidden = pb.region.offset(width)
    try:
        inner = problem_from(pb.mesh, pb.normals, pb.damaged - hidden, hidden, pb.h, pb.g, patch)
    except ParameterError as e:
        raise ParameterError(f"the hole grown by {width:.3g} to predict the error: {e}") from None
    c = pb.mesh.vertices[pb.mesh.faces].mean(axis=1)
    truth = Mesh(pb.mesh.vertices, pb.mesh.faces[pb.region(c) < -pb.g])
    band = hidden - pb.region.offset(pb.g) if pb.g > 0 else hidden - pb.region
    return HeldOut(inner, band, truth, width)


def band_error(shape, ho):
    """The predicted error of a restored solid ``shape`` of the enlarged hole: the
    area-weighted RMS and largest distance of its surface inside the band to the hidden
    surface, world units.

    Returns
    -------
    dict
        ``{"rms", "max", "band"}`` (world units); ``rms`` and ``max`` are None where the
        restored surface never enters the band.
    """
    try:            # the whole solid: meshed within bounds, it showed faces beyond them (and meshed
                    # only around the band, the real box cavity's predictions moved)
        _, m = sample_mesh(shape, ho.problem.h)
    except EmptyResultError:
        return {"rms": None, "max": None, "band": ho.width}
    rms, top = surface_error(m, ho.band, ho.truth)
    ok = np.isfinite(rms)
    return {"rms": float(rms) if ok else None, "max": float(top) if ok else None, "band": ho.width}
