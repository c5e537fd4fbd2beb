"""Restoring the missing part of a damaged solid: ``volcsg.restore(damaged, region, ...)``.

``damaged`` is a Shape (for example ``tooth - drill``) and ``region`` a Shape that
covers the missing part (the drill).  Every method fills the same hole through the
same call and returns a :class:`Restoration` whose ``shape`` is the restored solid (a
Shape like any other) and whose ``report`` holds its figures.

Methods built so far:

* ``"csrbf"``: the multi-level CSRBF field (:func:`volcsg.rbf.fit`) through the
  damaged surface's points outside the region (the paper's compactly supported fill
  without the blend);
* ``"naive_rbf"``: the global polyharmonic spline through a subsample of the same
  points (the paper's Figure 4b, "naive RBF").

The restored solid is ``damaged | (field & grown region)``: the surviving surface is
kept exactly, and the field supplies material only where the region removed it.
``"blend"`` and ``"blend_ga"`` (the paper's space-mapping blend) are not built yet.
"""
from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from . import rbf
from .errors import ParameterError
from .grid import sample
from .mesh import mesh as make_mesh
from .shapes.base import Shape, positive
from .validate import validate

METHODS = ("naive_rbf", "csrbf", "blend", "blend_ga")


@dataclass
class Restoration:
    shape: Shape
    field: Shape
    report: dict = field(default_factory=dict)


def surface_points(shape, voxel_size, exclude=None, margin=0.0):
    """Vertices and outward unit normals of ``shape``'s mesh at ``voxel_size``, without
    the points within ``margin`` of ``exclude`` (a Shape: ``exclude(p) > -margin``)."""
    m = make_mesh(sample(shape, voxel_size))
    tri = m.vertices[m.faces]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    vn = np.zeros_like(m.vertices)
    for k in range(3):
        np.add.at(vn, m.faces[:, k], fn)
    vn /= np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-300)
    keep = np.ones(len(m.vertices), dtype=bool)
    if exclude is not None:
        keep = exclude(m.vertices) < -margin
    return m.vertices[keep], vn[keep]


def restore(damaged, region, s2=None, method="csrbf", voxel_size=None, reference=None, seed=0,
            grow=None, max_global=3000):
    """Fill the part of ``damaged`` that ``region`` removed.

    Parameters
    ----------
    damaged, region : Shape
    s2 : Shape, optional
        An object the user places in the hole (used by the blend; not yet).
    method : {"csrbf", "naive_rbf", "blend", "blend_ga"}
    voxel_size : float, optional
        Surface sampling and measuring resolution; default 1/128 of the extent.
    reference : Shape, optional
        The undamaged solid, if known: the report then gives the error inside the hole.
    grow : float, optional
        How far beyond ``region`` the field may add material; default 2 voxels.
    max_global : int
        Surface points for ``naive_rbf`` (its constraints are about 3x this).
    """
    if not isinstance(damaged, Shape) or not isinstance(region, Shape):
        raise ParameterError("restore() takes Shapes for damaged and region")
    if method not in METHODS:
        raise ParameterError(f"method must be one of {METHODS}, got {method!r}")
    if method in ("blend", "blend_ga"):
        raise ParameterError(f"method {method!r} (the paper's space-mapping blend) is not built yet; "
                             "use 'csrbf' or 'naive_rbf'")
    if s2 is not None:
        raise ParameterError("s2 is used by the blend, which is not built yet")
    lo, hi = damaged.bounds
    if not damaged.bounded:
        raise ParameterError("the damaged shape must be bounded")
    h = float((hi - lo).max()) / 128 if voxel_size is None else positive(voxel_size, "voxel_size")
    g = 2 * h if grow is None else positive(grow, "grow")
    t0 = time.perf_counter()
    pts, nrm = surface_points(damaged, h, exclude=region, margin=g)
    if len(pts) < 10:
        raise ParameterError("the region removes (nearly) all of the damaged surface: nothing to fill from")
    if method == "naive_rbf" and len(pts) > max_global:
        pick = np.random.default_rng(seed).choice(len(pts), size=max_global, replace=False)
        pts, nrm = pts[pick], nrm[pick]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", rbf.GapWarning)
        fld = rbf.fit(pts, normals=nrm, method="global" if method == "naive_rbf" else "csrbf")
    t1 = time.perf_counter()
    zone = region.offset(g) if region.distance_outside else region
    restored = damaged | (fld & zone)
    report = {"method": method, "voxel_size": h, "points": int(len(pts)),
              "gap_warnings": [str(w.message) for w in caught], "seconds_fit": t1 - t0}
    out = make_mesh(sample(restored, h))
    rep = validate(out)
    report["valid"] = rep.ok
    report["genus"] = rep.genus
    if reference is not None:
        # error inside the hole: |reference| along the restored surface where the region was
        v = out.vertices
        inside = region(v) > 0
        err = np.abs(reference(v[inside])) if inside.any() else np.zeros(1)
        report["hole_max"] = float(err.max())
        report["hole_rms"] = float(np.sqrt(np.mean(err ** 2)))
    report["seconds"] = time.perf_counter() - t0
    return Restoration(restored, fld, report)
