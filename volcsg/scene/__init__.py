"""Scene files (TOML) as data, never code: the format (:mod:`.schema`), loading and
checking (:mod:`.load`), running into an output folder (:mod:`.run`) and the CSG
expression parser (:mod:`.expr`)."""
from .load import load_scene, scene_voxel_size
from .run import run_scene
from .schema import Scene

__all__ = ["Scene", "load_scene", "run_scene", "scene_voxel_size"]
