"""The scene format: which sections, keys and object types exist, and the checks that
turn a TOML value into a parameter (``convert``).  Pure data and checks: nothing here
builds a Shape or touches a file."""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

from .. import shapes
from ..sampling import volumes
from ..errors import ParameterError, SceneError
from ..shapes import models, program

# parameter kinds: num, int, str, bool, vec3, vec4, num|vec3, num|vec2, path, numtable
TYPES = {
    "sphere": (shapes.sphere, {"radius": "num", "center": "vec3"}),
    "box": (shapes.box, {"size": "num|vec3", "center": "vec3", "rounding": "num"}),
    "cylinder": (shapes.cylinder, {"radius": "num", "height": "num", "center": "vec3", "axis": "vec3"}),
    "cone": (shapes.cone, {"radius": "num", "height": "num", "center": "vec3", "axis": "vec3",
                           "top_radius": "num"}),
    "torus": (shapes.torus, {"major": "num", "minor": "num", "center": "vec3", "axis": "vec3"}),
    "ellipsoid": (shapes.ellipsoid, {"radii": "vec3", "center": "vec3"}),
    "halfspace": (shapes.halfspace, {"point": "vec3", "normal": "vec3"}),
    "drill": (shapes.drill, {"entry": "vec3", "direction": "vec3", "diameter": "num", "depth": "num",
                             "tip": "str", "tip_angle": "num"}),
    "molar": (models.molar, {"size": "num", "height": "num", "resolution": "int", "cusp_height": "num",
                             "fissure_depth": "num", "wall_exponent": "num", "base": "num",
                             "center": "vec3", "cusp_offsets": "vec4"}),
    "elevation": (shapes.load_elevation, {"file": "path", "spacing": "num|vec2", "origin": "vec3",
                                          "base": "num", "scale": "num"}),
    "circle": (shapes.circle, {"radius": "num", "center": "num|vec2"}),
    "rectangle": (shapes.rectangle, {"size": "num|vec2", "center": "num|vec2", "rounding": "num"}),
    "regular_polygon": (shapes.regular_polygon, {"n": "int", "radius": "num", "center": "num|vec2"}),
    "mesh": (volumes.from_mesh, {"file": "path", "voxel_size": "num", "band": "num", "close": "bool"}),
    "volume": (volumes.load_volume, {"file": "path", "iso": "num", "spacing": "num|vec3", "origin": "vec3",
                                    "inside": "str"}),
    "formula": (lambda formula, parameters=None, bounds=None: _formula(formula, parameters or {}, bounds),
                {"formula": "str", "parameters": "numtable"}),
    "program": (program.load_program, {"file": "path"}),
}


def _formula(text, parameters, bounds):
    """A scene's formula: a parameter named like one of formula()'s own arguments is
    refused by name (never a TypeError)."""
    for name in ("text", "bounds"):
        if name in parameters:
            raise ParameterError(f"formula: parameter {name!r} shadows an argument of formula(); rename it")
    return program.formula(text, bounds, **parameters)


# types whose object-level ``bounds`` is also the Shape's own box (a field has no other)
SHAPE_BOUNDS = ("formula", "program")
# types that read a file: the function's argument that takes the scene's ``file``
FILE_ARGUMENT = {"elevation": "path", "mesh": "mesh", "volume": "path", "program": "path"}
REQUIRED = {
    "sphere": ("radius",), "box": ("size",), "cylinder": ("radius", "height"),
    "cone": ("radius", "height"), "torus": ("major", "minor"), "ellipsoid": ("radii",),
    "halfspace": ("point", "normal"), "drill": ("entry", "direction", "diameter", "depth"),
    "molar": (), "elevation": ("file", "spacing"), "mesh": ("file",), "volume": ("file",),
    "circle": ("radius",), "rectangle": ("size",), "regular_polygon": ("n", "radius"),
    "formula": ("formula",), "program": ("file",),
}
COMMON = {"type", "expr", "translate", "rotate", "scale", "bounds"}
SECTIONS = {
    "scene": {"name", "description", "seed", "units"},
    "grid": {"voxel_size", "resolution", "band", "memory_budget_gib"},
    "mesh": {"method", "adaptivity"},
    "output": {"results", "before", "formats", "vdb", "project", "preview"},
    "reconstruct": {"damaged", "region", "s2", "template", "templates", "reference", "methods", "control_points", "population",
                    "generations", "lambda", "m", "steps", "seed", "optimizer", "panel", "field_base"},
    "sections": {"reference", "levels", "pole", "methods"},
}
PANEL_TITLES = {"template": "model (aligned)", "warped": "model (warped)", "intact": "intact",
                "damaged": "(a) damaged", "naive_rbf": "(b) naive RBF", "blend": "(c) blend",
                "blend_ga": "(d) blend + GA", "csrbf": "CSRBF fill"}
FORMATS = ("ply", "stl", "obj", "off", "3mf", "glb")
# Ceilings of the scene format, checked when a scene is loaded, before anything is
# allocated (issue 13: no input may eat the machine).  Keep them here, in one place.
MAX_SCENE_BYTES = 16 << 20     # a scene file (TOML text) is read whole: 16 MiB
MAX_SECTION_LEVELS = 1000      # [sections] levels: one rebuild section each
MAX_RESOLUTION = 8192          # [grid] resolution: voxels along the largest extent
MAX_VOXELS_PER_AXIS = 8192     # extent / voxel_size along the largest extent ([grid] voxel_size, --voxel-size)
MAX_BAND = 64                  # [grid] band: narrow-band half-width, voxels
MAX_MEMORY_BUDGET_GIB = 1 << 20  # [grid] memory_budget_gib (1 PiB: beyond any machine, keeps the int sane)
MAX_OBJECT_DEPTH = 64          # objects naming objects naming objects ... (a = "b", b = "c", ...)
MAX_SHAPE_DEPTH = 128          # nodes deep in one object's CSG tree (evaluating and pickling it recurse;
                               # pickle fails near 300 nodes deep)
MAX_SHAPE_NODES = 100_000      # operations one object's tree expands to, a shared part counted each time
                               # it is used (evaluation, like the tape, walks the tree: a = b | b.translate(..)
                               # nested 40 times is 2^40 operations per point)
# objects may not be named like the restorations' outputs (restored_<method>, sections_<method>)
RESERVED_PREFIXES = ("restored_", "sections_")

OBJECT_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")     # usable in expressions and file names
SCENE_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*\Z")


@dataclass
class Scene:
    path: Path
    name: str
    description: str
    seed: int
    objects: dict
    bounds: dict
    results: list
    before: str | None
    voxel_size: float | None
    resolution: int | None
    band: int
    memory_budget: int | None
    method: str
    adaptivity: float
    formats: list
    write_vdb: bool
    write_project: bool
    write_preview: bool
    inputs: list = field(default_factory=list)
    reconstruct: dict | None = None
    sections: dict | None = None
    units: str = "mm"


def isnum(v):
    """Whether ``v`` is a TOML number (int or float, not bool; NaN and infinities included)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def isfinite(v):
    """Whether ``v`` is a finite TOML number (not bool, NaN or an infinity)."""
    return isnum(v) and math.isfinite(v)


def convert(kind, value, err, base_dir):
    """Check ``value`` against ``kind``; ``err(msg)`` raises a SceneError at the key."""
    if kind == "num":
        if not isnum(value):
            err(f"must be a number, got {value!r}")
        if not math.isfinite(value):
            err(f"must be a finite number, got {value!r}")
        return float(value)
    if kind == "int":
        if not isinstance(value, int) or isinstance(value, bool):
            err(f"must be a whole number, got {value!r}")
        return value
    if kind == "str":
        if not isinstance(value, str):
            err(f"must be a string, got {value!r}")
        return value
    if kind == "bool":
        if not isinstance(value, bool):
            err(f"must be true or false, got {value!r}")
        return value
    if kind == "path":
        if not isinstance(value, str):
            err(f"must be a file path (string), got {value!r}")
        p = Path(value)
        return p if p.is_absolute() else base_dir / p
    if kind == "numtable":
        if not isinstance(value, dict):
            err(f"must be a table of names and numbers, got {value!r}")
        for k, v in value.items():
            if not OBJECT_NAME.match(k):
                err(f"{k!r} is not a parameter name (letters, digits, _)")
            if not isfinite(v):
                err(f"{k} must be a finite number, got {v!r}")
        return {k: float(v) for k, v in value.items()}
    if kind in ("vec3", "vec4", "num|vec3", "num|vec2"):
        if kind.startswith("num|") and isnum(value):
            if not math.isfinite(value):
                err(f"must be a finite number, got {value!r}")
            return float(value)
        n = int(kind[-1])
        if not (isinstance(value, list) and len(value) == n and all(isfinite(x) for x in value)):
            err(f"must be {'a number or ' if kind.startswith('num|') else ''}a list of {n} finite numbers, "
                f"got {value!r}")
        return [float(x) for x in value]
    raise AssertionError(kind)


def table(data, key, path):
    v = data.get(key, {})
    if not isinstance(v, dict):
        raise SceneError(path, key, f"must be a table, got {v!r}")
    unknown = set(v) - SECTIONS[key]
    if unknown:
        raise SceneError(path, f"{key}.{sorted(unknown)[0]}",
                         f"unknown key (known: {', '.join(sorted(SECTIONS[key]))})")
    return v
