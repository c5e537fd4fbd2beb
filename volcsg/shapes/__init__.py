"""The F-rep expression tree: every object a user composes is a :class:`Shape`.

Sign convention (F-rep, as in the paper and HyperFun): ``f(p) > 0`` inside,
``f(p) = 0`` on the surface, ``f(p) < 0`` outside.
"""
from .base import Shape, as_points
from .primitives import sphere, box, cylinder, cone, torus, ellipsoid, halfspace, drill
from .csg import (union, intersection, difference, complement, blend_union,
                  blend_intersection, offset)
from .data import elevation, load_elevation
from .volume import Volume
from .profiles import circle, rectangle, polygon, regular_polygon
from .modelling import extrude, revolve, shell, repeat, mirror, polar_array, circular_array, orient
from .warps import twist, bend, taper
from .program import Program, ProgramError, formula, load_program
from . import joins as _joins       # lends csg's round and chamfer joins their evaluation
from .base import Shape as _Shape

# one table: each modelling function is also a method (``part.shell(0.1)``), as in sdf
for _f in (extrude, revolve, shell, repeat, mirror, polar_array, orient, twist, bend, taper):
    setattr(_Shape, _f.__name__, _f)
del _f, _Shape

__all__ = ["Shape", "as_points", "sphere", "box", "cylinder", "cone", "torus", "ellipsoid",
           "halfspace", "drill", "union", "intersection", "difference", "complement",
           "blend_union", "blend_intersection", "offset", "elevation", "load_elevation",
           "Volume",
           "circle", "rectangle", "polygon", "regular_polygon", "extrude", "revolve", "shell",
           "repeat", "mirror", "polar_array", "circular_array", "orient", "twist", "bend", "taper",
           "Program", "ProgramError", "formula", "load_program"]
