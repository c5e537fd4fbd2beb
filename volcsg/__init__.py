"""volcsg: implicit-volume (F-rep) CSG on OpenVDB voxels.

Sign convention, everywhere: ``f(p) > 0`` inside, ``f(p) = 0`` on the surface,
``f(p) < 0`` outside (F-rep, as in HyperFun and manifold3d's ``level_set``).  Only
:mod:`volcsg.sampling.vdb` sees OpenVDB's opposite sign.

    >>> import volcsg
    >>> part = (volcsg.box(2.0) & volcsg.sphere(1.3)) - volcsg.cylinder(0.5, 3.0)
    >>> grid = volcsg.sample(part, voxel_size=0.05)
    >>> m = volcsg.mesh(grid)
    >>> volcsg.validate(m).ok
    True
"""
def _preload_tbb():
    """Load the system's TBB before anything else can: numba takes its threading layer
    from the TBB loaded first, and pymeshlab bundles an older one (numba then disables
    TBB with a warning on stderr).  pyopenvdb used to load the system's on import; it is
    now imported only where a grid is made or read."""
    import ctypes
    for name in ("libtbb.so.12", "libtbb.so.2"):
        try:
            ctypes.CDLL(name, mode=ctypes.RTLD_GLOBAL)
            return
        except OSError:
            continue


_preload_tbb()

from .errors import (BoundsError, EmptyResultError, MemoryBudgetError, MeshFileError,
                     ParameterError, ProgramError, SceneError, TemplateError, VolcsgError)
from .io.project import save_project
from .meshing import Mesh, Report, load_mesh, mesh, validate
from .pipeline import sample_mesh
from .sampling import Grid, load_grid, sample
from .shapes import models
from .shapes import (Shape, blend_intersection, blend_union, box, complement, cone, cylinder,
                     difference, drill, elevation, ellipsoid, halfspace, intersection,
                     load_elevation, offset, sphere, torus, union)
from .shapes import Volume
from .sampling.volumes import from_mesh, load_volume
from .shapes import Program, formula, load_program
from .sampling.section import slice
from .show import render
from .shapes import (bend, circle, circular_array, extrude, mirror, orient, polar_array, polygon,
                     rectangle, regular_polygon, repeat, revolve, shell, taper, twist)

__version__ = "0.1.0"

# names that load numba, imported on first use: name -> (module, attribute or None)
_LAZY = {"fields": (".fields", None), "restoration": (".restoration", None),
         "restore": (".restoration", "restore"), "from_sections": (".restoration", "from_sections"),
         "fit": (".fields.rbf", "fit")}


def __getattr__(name):
    import importlib
    if name in _LAZY:
        module, attr = _LAZY[name]
        mod = importlib.import_module(module, __name__)
        return mod if attr is None else getattr(mod, attr)
    raise AttributeError(f"module 'volcsg' has no attribute {name!r}")

__all__ = [
    "Shape", "sphere", "box", "cylinder", "cone", "torus", "ellipsoid", "halfspace", "drill",
    "union", "intersection", "difference", "complement", "blend_union", "blend_intersection",
    "offset", "circle", "rectangle", "polygon", "regular_polygon", "extrude", "revolve", "shell",
    "repeat", "mirror", "polar_array", "circular_array", "orient", "twist", "bend", "taper", "elevation", "load_elevation", "Volume", "formula", "load_program", "Program", "slice", "render", "from_mesh", "load_volume", "models", "sample", "Grid", "load_grid", "mesh",
    "Mesh", "validate", "Report", "load_mesh", "save_project", "sample_mesh", "restore",
    "from_sections", "fit", "VolcsgError", "ParameterError",
    "BoundsError", "MemoryBudgetError", "EmptyResultError", "MeshFileError", "SceneError", "TemplateError", "ProgramError",
]
