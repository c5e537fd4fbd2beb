"""The graft: the restored solid ``damaged | ((field | core) & zone)``.

``Grafted`` evaluates the fill's field only where the zone exceeds the damaged solid
(elsewhere the result is the damaged solid whatever the field), so the surviving
surface is kept exactly; ``cavity_core`` is the part of the region deeper than the
rim, filled unconditionally; ``fill_zone`` confines the fill to where its data can
decide it.
"""
from __future__ import annotations

import numpy as np

from ..shapes.base import Shape
from ..shapes.csg import hull, meet
from ..errors import ParameterError
from ..shapes.modelling import extrude
from ..shapes.primitives import axis_frame, box, halfspace
from ..shapes.profiles import polygon
from .rims import hole_axis


class Grafted(Shape):
    """The restored solid ``damaged | (field & zone)``, with min and max, or with a seam.

    ``field`` is evaluated only at the points where ``zone > damaged`` (elsewhere the
    result is ``damaged`` whatever the field), so the surviving surface is kept exactly
    and the field costs nothing away from the hole.  Values and intervals equal those
    of the CSG expression (its parts run as field programs, :mod:`volcsg.shapes.program`).

    With a ``seam`` width ``T`` (and the ``region``), the two surfaces are joined
    smoothly instead: ``damaged + w (min(field, zone) - damaged)``, ``w`` the quintic
    smooth step of ``region``'s value from 0 at ``-T`` (``T`` outside the region) to
    1 at its wall.  The surviving surface is kept exactly further than ``T`` from the
    region; across the seam the surface moves from it to the field's continuously and
    with a continuous tangent (the CSG expression's min and max leave a crease where
    the two surfaces cross, measured at 7-9 deg mean roughness on the molar's rim).
    Both fields are near distances there, so the mix of values is a mix of surfaces.

    Parameters
    ----------
    damaged : Shape
        The damaged solid.
    field : Shape
        The fill: the fitted field (with the cavity core, ``field | core``).
    zone : Shape
        Where the fill may add material (see :func:`fill_zone`); with a seam it must
        reach ``T`` beyond the region.
    region : Shape, optional
        The region that removed material; its field must be a distance outside it.
    seam : float
        The seam's width ``T``, world units (0: the CSG expression).
    """

    def __init__(self, damaged, field, zone, region=None, seam=0.0):
        self.damaged, self.field, self.zone = damaged, field, zone
        self.region, self.seam = region, float(seam)
        if self.seam > 0 and (region is None or not region.distance_outside):
            raise ValueError("a seam needs a region whose field is a distance outside it")
        self.children = (damaged, field, zone) + ((region,) if self.seam > 0 else ())
        super().__init__(hull([damaged.bounds, meet([field.bounds, zone.bounds])]))

    def _parts(self):
        """``(damaged, field, zone, region)`` as field programs (values and intervals;
        the same to rounding), made on first use."""
        got = self.__dict__.get("_compiled")
        if got is None:
            got = self._compiled = tuple(None if s is None else s.program()
                                         for s in (self.damaged, self.field, self.zone, self.region))
        return got

    def __getstate__(self):
        state = dict(self.__dict__)
        state.pop("_compiled", None)         # compiled again where it is used
        return state

    def _weight(self, s):
        t = np.clip((np.asarray(s, dtype=np.float64) + self.seam) / self.seam, 0.0, 1.0)
        return t * t * t * (10.0 + t * (6.0 * t - 15.0))

    def _eval(self, p):
        damaged, field, zone, region = self._parts()
        d = np.array(damaged._eval(p), dtype=np.float64)
        if self.seam > 0:
            w = self._weight(region._eval(p))
            need = w > 0
            if need.any():
                q = p[need]
                g = np.minimum(field._eval(q), zone._eval(q))
                d[need] += w[need] * (g - d[need])
            return d
        z = zone._eval(p)
        need = z > d
        if need.any():
            f = field._eval(p[need])
            d[need] = np.maximum(d[need], np.minimum(f, z[need]))
        return d

    def _interval(self, lo, hi):
        damaged, field, zone, region = self._parts()
        dl, dh = damaged._interval(lo, hi)
        dl, dh = np.array(dl, dtype=np.float64), np.array(dh, dtype=np.float64)
        if self.seam > 0:
            sl, sh = region._interval(lo, hi)
            wl, wh = self._weight(sl), self._weight(sh)
            need = wh > 0
            if need.any():
                fl, fh = field._interval(lo[need], hi[need])
                zl, zh = zone._interval(lo[need], hi[need])
                gl, gh = np.minimum(fl, zl), np.minimum(fh, zh)
                a, b, x, y = dl[need], dh[need], wl[need], wh[need]
                # (1 - w) d + w g rises with d and g, and is linear in w: its ends bound it
                dl[need] = np.minimum(_mix(a, gl, x, -np.inf), _mix(a, gl, y, -np.inf))
                dh[need] = np.maximum(_mix(b, gh, x, np.inf), _mix(b, gh, y, np.inf))
            return dl, dh
        zl, zh = zone._interval(lo, hi)
        need = zh > dl
        if need.any():
            fl, fh = field._interval(lo[need], hi[need])
            dl[need] = np.maximum(dl[need], np.minimum(fl, zl[need]))
            dh[need] = np.maximum(dh[need], np.minimum(fh, zh[need]))
        return dl, dh


def _mix(a, g, w, undecided):
    """``(1 - w) a + w g`` for interval ends that may be infinite: ``a`` where ``w`` is 0,
    ``g`` where it is 1, ``undecided`` (the safe side) where infinities of both signs meet."""
    with np.errstate(invalid="ignore"):
        out = (1.0 - w) * a + w * g
    out = np.where(w <= 0, a, np.where(w >= 1, g, out))
    return np.where(np.isnan(out), undecided, out)


def cavity_core(region, rims, h, margin=2.0):
    """The part of ``region`` deeper than the rim: filled whatever the cap's shape.

    Deeper means along the rims' mean outward normal, below the lowest rim point by
    ``margin`` voxels: material there is missing whatever the cap's shape, so the
    restored solid includes it unconditionally.

    Parameters
    ----------
    region : Shape
        The region that removed material (the drill).
    rims : list of Rim
        The hole's rims (:func:`volcsg.restoration.rims.find_rims`).
    h : float
        Voxel size, world units.
    margin : float
        Depth below the lowest rim point, voxels.

    Returns
    -------
    core : Shape or None
        ``region & halfspace``; None for a through hole (its rims face apart, so the
        hole has no bottom).
    """
    axis, one_way = hole_axis(rims)
    if not one_way:
        return None
    low = min(float((r.points @ axis).min()) for r in rims)
    # only under the rims: a region that reaches past the object's side below the rim (a
    # fracture plane through a cusp) would otherwise fill the air beside the object
    frame = axis_frame(axis).T                                    # local (x, y, z) -> world
    under = None
    for r in rims:
        flat = (r.points - r.centre) @ frame[:, :2]               # the rim seen along the axis
        length = 4.0 * (float(np.ptp(r.points @ axis)) + r.radius) + 2 * margin * h
        try:
            prism = extrude(polygon(flat), length)
        except ParameterError:                                    # a rim seen edge-on: no area
            continue
        m = np.eye(4)
        m[:3, :3], m[:3, 3] = frame, r.centre
        prism = prism.transform(m)
        under = prism if under is None else under | prism
    if under is None:
        return None
    return region & halfspace(axis * (low - margin * h), axis) & under


def fill_zone(region, rims, pts, h, g):
    """Where the fill may add material: the grown region, within reach of its data.

    The zone is ``region`` grown by ``g`` (when the region's field is a distance
    outside it), cut to the data's box widened by half the largest rim radius and, for
    a hole that faces one way, along the hole's axis to at most 0.35 of that radius
    (+ 2 voxels) above the highest data point: an RBF field through an open patch can
    turn positive again far from its data (a phantom sheet), and proving it negative
    block by block would cost most of the sampling anyway.

    Parameters
    ----------
    region : Shape
        The region that removed material (the drill).
    rims : list of Rim
        The hole's rims (:func:`volcsg.restoration.rims.find_rims`).
    pts : (N, 3) ndarray of float
        The points the field was fitted through, world units.
    h : float
        Voxel size, world units.
    g : float
        How far beyond ``region`` the fill may reach, world units.

    Returns
    -------
    zone : Shape
    """
    zone = region.offset(g) if region.distance_outside else region
    rmax = max(r.radius for r in rims)
    dlo, dhi = pts.min(axis=0) - 0.5 * rmax, pts.max(axis=0) + 0.5 * rmax
    zone = zone & box(dhi - dlo, center=(dlo + dhi) / 2)
    axis, one_way = hole_axis(rims)
    if one_way:
        top = float((pts @ axis).max()) + 0.35 * rmax + 2 * h
        zone = zone & halfspace(axis * top, axis)
    return zone
