"""The paper's hemisphere test: rebuild a solid from cross-sections and a pole point."""
from __future__ import annotations

import time
from typing import NamedTuple
from typing import TYPE_CHECKING
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ParameterError
from ..fields import rbf
from ..fields.points import poisson_subsample
from ..meshing.validation import validate
from ..pipeline import sample_mesh
from ..shapes.base import positive
from ..shapes.primitives import halfspace
from ..util import default_voxel_size, unit
from .report import SectionsReport

if TYPE_CHECKING:        # for the annotations only
    from ..shapes.base import Shape


__all__ = ["Rebuilt", "from_sections", "section_points"]


class Rebuilt(NamedTuple):
    """What :func:`from_sections` returns; unpacks as ``shape, report, grid, mesh``.

    Attributes
    ----------
    shape : Shape
        The rebuilt solid: the field cut at the lowest level.
    report : SectionsReport
        Its figures; ``report.to_dict()`` is what a scene's ``report.json`` holds under
        ``sections``.
    grid : Grid
        The rebuilt solid sampled at the voxel size.
    mesh : Mesh
        Its mesh.
    """

    shape: object
    report: SectionsReport
    grid: object
    mesh: object


def section_points(reference, level, h, axis=2):
    """Points and in-plane outward normals of a cross-section of ``reference``.

    Marching squares on the slice ``x[axis] = level`` sampled at ``h``.

    Parameters
    ----------
    reference : Shape
        A bounded solid.
    level : float
        Where the section plane cuts the axis, world units.
    h : float
        Sampling step of the slice, world units.
    axis : {0, 1, 2}
        The axis the plane is perpendicular to.

    Returns
    -------
    points : (P, 3) ndarray of float
        Points of the section's contours, world units.
    normals : (P, 3) ndarray of float
        Outward unit normals in the plane (no component along ``axis``).

    Raises
    ------
    ParameterError
        When the plane misses ``reference``.
    """
    from skimage.measure import find_contours

    lo, hi = reference.bounds
    others = [k for k in range(3) if k != axis]
    u = np.arange(lo[others[0]] - h, hi[others[0]] + 2 * h, h)
    v = np.arange(lo[others[1]] - h, hi[others[1]] + 2 * h, h)
    uu, vv = np.meshgrid(u, v, indexing="ij")
    p = np.zeros((uu.size, 3))
    p[:, others[0]], p[:, others[1]], p[:, axis] = uu.ravel(), vv.ravel(), level
    f = reference(p).reshape(uu.shape)
    pts = []
    for c in find_contours(f, 0.0):
        q = np.zeros((len(c), 3))
        q[:, others[0]] = u[0] + c[:, 0] * h
        q[:, others[1]] = v[0] + c[:, 1] * h
        q[:, axis] = level
        pts.append(q)
    if not pts:
        raise ParameterError(f"the reference has no cross-section at level {level}")
    q = np.vstack(pts)
    g = -reference.gradient(q, eps=0.25 * h)
    g[:, axis] = 0.0                            # a cross-section shows only in-plane normals
    return q, unit(g)


def from_sections(reference: Shape, levels: Sequence[float], pole: ArrayLike, method: str = "naive_rbf",
                  voxel_size: float | None = None, axis: int = 2) -> Rebuilt:
    """Rebuild a solid from cross-sections and a pole point: the paper's hemisphere test.

    The sections of ``reference`` at ``levels`` (along ``axis``), thinned to points
    about 4 voxels apart, and the ``pole`` (its normal along the axis, away from the
    sections) are fitted by a field; the solid is the field cut at the lowest level.

    Parameters
    ----------
    reference : Shape
        The solid whose sections are taken (bounded).
    levels : sequence of float
        Section levels along ``axis``, world units (at least one).
    pole : (3,) array_like of float
        The pole point, world units.
    method : {"naive_rbf", "csrbf"}
        A global polyharmonic spline, or the multi-level CSRBF field.
    voxel_size : float, optional
        Sampling resolution of the sections and of the rebuilt solid, world units;
        default 1/128 of the reference's extent.
    axis : {0, 1, 2}
        The axis the section planes are perpendicular to.

    Returns
    -------
    Rebuilt
        ``(shape, report, grid, mesh)``, a named tuple: the rebuilt solid, its
        :class:`~volcsg.restoration.report.SectionsReport` (the largest and RMS distance
        from the rebuilt surface, beyond the lowest level towards the pole, to the
        reference's surface, absolute and relative to the reference's half-extent across
        the axis), its grid and its mesh.

    Raises
    ------
    ParameterError
        For an unknown method, a voxel size that is not a positive number, no levels, or
        a level where the plane misses the reference.
    """
    if method not in ("naive_rbf", "csrbf"):
        raise ParameterError(f"method must be 'naive_rbf' or 'csrbf', got {method!r}")
    lo, hi = reference.bounds
    h = default_voxel_size(lo, hi) if voxel_size is None else positive(voxel_size, "voxel_size")
    levels = sorted(float(x) for x in levels)
    if len(levels) < 1:
        raise ParameterError("give at least one section level")
    pole = np.asarray(pole, dtype=np.float64).reshape(3)
    t0 = time.perf_counter()
    pts, nrm = zip(*(section_points(reference, z, h, axis) for z in levels))
    e = np.zeros(3)
    e[axis] = 1.0 if pole[axis] > levels[-1] else -1.0
    pts, nrm = np.vstack(pts), np.vstack(nrm)
    keep = poisson_subsample(pts, 4 * h)       # contour samples about 4 voxels apart
    pts = np.vstack([pts[keep], pole[None]])
    nrm = np.vstack([nrm[keep], e[None]])
    fld = rbf.fit(pts, normals=nrm, method="global" if method == "naive_rbf" else "csrbf")
    base = np.zeros(3)
    base[axis] = levels[0]
    solid = fld & halfspace(base, -e)
    grid, out = sample_mesh(solid, h)
    v = out.vertices
    curved = (v[:, axis] - levels[0]) * e[axis] > 2 * h
    err = np.abs(reference(v[curved]))
    others = [k for k in range(3) if k != axis]
    half = 0.5 * float((hi - lo)[others].max())
    rep = validate(out)
    report = SectionsReport(method=method, levels=levels, pole=pole.tolist(), points=int(len(pts)),
                            max_error=float(err.max()), rms_error=float(np.sqrt(np.mean(err ** 2))),
                            max_error_relative=float(err.max() / half), valid=rep.ok,
                            seconds=time.perf_counter() - t0)
    return Rebuilt(solid, report, grid, out)
