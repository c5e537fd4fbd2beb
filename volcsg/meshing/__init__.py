"""Grid to Mesh: the Mesh type, marching cubes in bricks and their weld, and the
manifold3d proof of watertightness (:func:`validate`)."""
from .mesh import Mesh, load_mesh, mesh
from .validation import Report, validate

__all__ = ["Mesh", "load_mesh", "mesh", "Report", "validate"]
