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
from ..shapes.primitives import box, halfspace
from .rims import hole_axis


class Grafted(Shape):
    """``damaged | (field & zone)`` with min/max, evaluating ``field`` only at points
    where ``zone > damaged`` (elsewhere the result is ``damaged`` whatever the field)."""

    def __init__(self, damaged, field, zone):
        self.damaged, self.field, self.zone = damaged, field, zone
        self.children = (damaged, field, zone)
        super().__init__(hull([damaged.bounds, meet([field.bounds, zone.bounds])]))

    def _eval(self, p):
        d = np.array(self.damaged._eval(p), dtype=np.float64)
        z = self.zone._eval(p)
        need = z > d
        if need.any():
            f = self.field._eval(p[need])
            d[need] = np.maximum(d[need], np.minimum(f, z[need]))
        return d

    def _interval(self, lo, hi):
        dl, dh = self.damaged._interval(lo, hi)
        zl, zh = self.zone._interval(lo, hi)
        dl, dh = np.array(dl, dtype=np.float64), np.array(dh, dtype=np.float64)
        need = zh > dl
        if need.any():
            fl, fh = self.field._interval(lo[need], hi[need])
            dl[need] = np.maximum(dl[need], np.minimum(fl, zl[need]))
            dh[need] = np.maximum(dh[need], np.minimum(fh, zh[need]))
        return dl, dh


def cavity_core(region, rims, h, margin=2.0):
    """The part of ``region`` deeper (along the rims' mean outward normal) than the lowest
    rim point by ``margin`` voxels: material there is missing whatever the cap's shape,
    so the restored solid includes it unconditionally."""
    axis, one_way = hole_axis(rims)
    if not one_way:
        return None
    low = min(float((r.points @ axis).min()) for r in rims)
    return region & halfspace(axis * (low - margin * h), axis)
