"""volcsg: implicit-volume (F-rep) CSG on OpenVDB voxels.

Sign convention, everywhere: ``f(p) > 0`` inside, ``f(p) = 0`` on the surface,
``f(p) < 0`` outside (F-rep, as in HyperFun and manifold3d's ``level_set``).  Only
:mod:`volcsg.vdb` sees OpenVDB's opposite sign.

    >>> import volcsg
    >>> part = (volcsg.box(2.0) & volcsg.sphere(1.3)) - volcsg.cylinder(0.5, 3.0)
    >>> grid = volcsg.sample(part, voxel_size=0.05)
    >>> m = volcsg.mesh(grid)
    >>> volcsg.validate(m).ok
    True
"""
from . import models
from .errors import (BoundsError, EmptyResultError, MemoryBudgetError, MeshFileError,
                     ParameterError, SceneError, VolcsgError)
from .exchange import load_mesh, save_project
from .grid import Grid, load_grid, sample
from .mesh import Mesh, mesh
from .shapes import (Shape, blend_intersection, blend_union, box, complement, cone, cylinder,
                     difference, drill, elevation, ellipsoid, halfspace, intersection,
                     load_elevation, offset, sphere, torus, union)
from .validate import Report, validate

__version__ = "0.1.0"

_LAZY = ("rbf", "fill", "reconstruct")   # submodules that load numba: imported on first use


def __getattr__(name):
    import importlib
    if name in _LAZY:
        return importlib.import_module(f".{name}", __name__)
    if name == "restore":
        return importlib.import_module(".reconstruct", __name__).restore
    raise AttributeError(f"module 'volcsg' has no attribute {name!r}")

__all__ = [
    "Shape", "sphere", "box", "cylinder", "cone", "torus", "ellipsoid", "halfspace", "drill",
    "union", "intersection", "difference", "complement", "blend_union", "blend_intersection",
    "offset", "elevation", "load_elevation", "models", "sample", "Grid", "load_grid", "mesh",
    "Mesh", "validate", "Report", "load_mesh", "save_project", "VolcsgError", "ParameterError",
    "BoundsError", "MemoryBudgetError", "EmptyResultError", "MeshFileError", "SceneError",
]
