"""The F-rep expression tree: every object a user composes is a :class:`Shape`.

Sign convention (F-rep, as in the paper and HyperFun): ``f(p) > 0`` inside,
``f(p) = 0`` on the surface, ``f(p) < 0`` outside.
"""
from .base import Shape, as_points
from .primitives import sphere, box, cylinder, cone, torus, ellipsoid, halfspace, drill
from .csg import (union, intersection, difference, complement, blend_union,
                  blend_intersection, offset)
from .data import elevation, load_elevation
from .volume import Volume, from_mesh, load_volume

__all__ = ["Shape", "as_points", "sphere", "box", "cylinder", "cone", "torus", "ellipsoid",
           "halfspace", "drill", "union", "intersection", "difference", "complement",
           "blend_union", "blend_intersection", "offset", "elevation", "load_elevation",
           "Volume", "from_mesh", "load_volume"]
