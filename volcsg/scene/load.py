"""Scene files (TOML): parse and check them, then run them into an output folder.

A scene is data, never code: object parameters are checked against a table of
types, and CSG expressions go through :mod:`volcsg.expr`'s own parser.  Every error
names the file and the key (``objects.drill.diameter``) and is raised before any
heavy work.  See the README for the format; in short::

    [grid]      voxel_size = 0.04 | resolution = 256, band = 3
    [mesh]      method = "marching_cubes" | "vdb", adaptivity = 0
    [objects.tooth]   type = "molar", size = 10.0
    [objects.drill]   type = "drill", entry = [..], direction = [..], diameter = 3, depth = 5
    [objects]   damaged = "tooth - drill"
    [output]    results = ["damaged"], before = "tooth", formats = ["ply", "stl"]

``run_scene`` (:mod:`.run`) samples, meshes and validates every result (and ``before``) first, then
writes the meshes, ``.vdb`` grids, ``report.json``, ``preview.png`` and a MeshLab
project into a staging folder and moves them into place, so a failed run writes
nothing and an input file is never overwritten.
"""
from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np

from ..errors import MeshFileError, ParameterError, SceneError, VolcsgError
from ..shapes.base import Shape
from ..io.units import METRES
from ..shapes.program import ProgramError
from .expr import ExprError, parse
from .reconstruct import reconstruct_section, sections_section
from .schema import (COMMON, FILE_ARGUMENT, FORMATS, MAX_BAND, MAX_MEMORY_BUDGET_GIB, MAX_OBJECT_DEPTH, MAX_RESOLUTION,
                     MAX_SCENE_BYTES, MAX_SHAPE_DEPTH, MAX_SHAPE_NODES, MAX_VOXELS_PER_AXIS, OBJECT_NAME, REQUIRED, RESERVED_PREFIXES,
                     SCENE_NAME, SECTIONS, SHAPE_BOUNDS, TYPES, Scene, convert, isfinite, isnum, table)


def load_scene(path, voxel_size=None):
    """Read and check a scene file and build every object in it.

    Parameters
    ----------
    path : str or Path
        The scene file (TOML).  Relative file names inside it (an elevation's
        ``file``) are taken from the scene file's folder.
    voxel_size : float, optional
        The voxel size the run will use when it is not the scene's (the command line's
        ``--voxel-size``).  A mesh object without its own ``voxel_size`` gets its level
        set at the run's voxel size: this one, else ``grid.voxel_size``, else the one
        ``grid.resolution`` gives (the scene is then built twice, the first time to size
        it, and ``scene.voxel_size`` is that voxel size).

    Returns
    -------
    Scene
        The checked options, with every object built as a :class:`volcsg.Shape`
        (``scene.objects``, by name) and the optional bounds of each, world units.

    Raises
    ------
    SceneError
        For any mistake (a missing file, invalid TOML, an unknown section, key, type or
        name, a bad value, a cycle between objects); the message names the file and
        the key (``objects.drill.diameter``).  Raised before any heavy work: the
        ceilings of :mod:`.schema` (``MAX_RESOLUTION``, ``MAX_VOXELS_PER_AXIS``,
        ``MAX_BAND``, ``MAX_OBJECT_DEPTH``, ``MAX_SHAPE_DEPTH``, ...) are checked here,
        before anything is sampled.
    """
    path = Path(path)
    data = _read_toml(path)
    conv = _converter(path)
    sc, gr, me, out = (table(data, k, path) for k in ("scene", "grid", "mesh", "output"))
    name, description, seed, units = _scene_options(sc, path, conv)
    voxel, resolution, band, budget = _grid_options(gr, path, conv)
    method, adaptivity = _mesh_options(me, path, conv)
    flags = {k: conv(f"output.{k}", "bool", out.get(k, True)) for k in ("vdb", "project", "preview")}
    specs = _object_specs(data, path)

    def build(mesh_voxel, key):
        objects = _ObjectBuilder(path, specs, conv, mesh_voxel, key)
        try:
            for obj in objects.raw:
                objects.build(obj, [])
        except RecursionError:      # a combination the explicit depth limits let through
            raise SceneError(path, "objects", "nesting too deep (objects and expressions nested beyond "
                                              "what the loader handles)") from None
        results, before, formats = _output_options(out, path, objects)
        rec = reconstruct_section(data, path, conv, objects.objname, objects.built, before, seed)
        secs = sections_section(data, path, conv, objects.objname)
        scene = Scene(path, name, description, seed, objects.built, objects.bounds, results, before, voxel,
                      resolution, band, budget, method, adaptivity, formats, flags["vdb"], flags["project"],
                      flags["preview"], objects.inputs, rec, secs, units)
        return scene, objects.unsized

    scene, unsized = build(voxel, "grid.voxel_size")
    if voxel is not None:
        check_voxel_count(scene, voxel, "grid.voxel_size")
    if unsized and (voxel_size is not None or voxel is None):
        # a mesh's level set at the voxel size the run samples and restores it at (the
        # figures then hold still under the voxel size): --voxel-size, or the one the
        # resolution gives from the results' extent on this first build (checked there);
        # the second build is the scene
        h = scene_voxel_size(scene, voxel_size)
        scene, _ = build(h, "--voxel-size" if voxel_size is not None else "grid.resolution")
        if voxel_size is None:
            scene.voxel_size = h
    return scene


def _read_toml(path):
    """The scene file's TOML as a dict, its sections checked against the known ones."""
    if not path.is_file():
        from ..io.atomic import kind_of
        try:
            what = f"is {kind_of(path.stat().st_mode)}, not a scene file"
        except OSError:
            what = "no such scene file"
        raise SceneError(path, None, what)
    try:
        size = path.stat().st_size
    except OSError as e:
        raise SceneError(path, None, f"cannot read: {e}") from None
    if size > MAX_SCENE_BYTES:
        raise SceneError(path, None, f"a scene file may hold at most {MAX_SCENE_BYTES >> 20} MiB, this one "
                                     f"{size / 2 ** 20:.1f} MiB (data belongs in an elevation's file)")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as e:
        raise SceneError(path, None, f"not valid TOML: {e}") from None
    except RecursionError:      # tomllib parses nested arrays and inline tables recursively
        raise SceneError(path, None, "not valid TOML: nesting too deep (arrays or inline tables "
                                     "nested hundreds of levels)") from None
    except (UnicodeDecodeError, OSError) as e:
        raise SceneError(path, None, f"cannot read: {e}") from None
    unknown = set(data) - set(SECTIONS) - {"objects"}
    if unknown:
        raise SceneError(path, sorted(unknown)[0],
                         f"unknown section (known: objects, {', '.join(sorted(SECTIONS))})")
    return data


def _converter(path):
    """``conv(where, kind, value)``: :func:`.schema.convert` raising a SceneError at ``where``."""
    base_dir = path.parent

    def conv(where, kind, value):
        def err(msg):
            raise SceneError(path, where, msg)
        return convert(kind, value, err, base_dir)
    return conv


def _scene_options(sc, path, conv):
    """``[scene]``: ``(name, description, seed, units)``; the name defaults to the file's
    stem, the units (the world unit: 3MF and GLB files carry it) to ``"mm"``."""
    name = conv("scene.name", "str", sc.get("name", path.stem))
    if not SCENE_NAME.match(name):
        raise SceneError(path, "scene.name", f"must be letters, digits, '_', '-' or '.' (it names files), got {name!r}")
    description = conv("scene.description", "str", sc.get("description", ""))
    seed = conv("scene.seed", "int", sc.get("seed", 0))
    if seed < 0:
        raise SceneError(path, "scene.seed", f"must be a whole number >= 0, got {seed!r}")
    units = conv("scene.units", "str", sc.get("units", "mm"))
    if units not in METRES:
        raise SceneError(path, "scene.units", f"must be one of {', '.join(METRES)}, got {units!r}")
    return name, description, seed, units


def _object_specs(data, path):
    """``[objects]``: the raw table of object specs, by name (names checked)."""
    raw = data.get("objects")
    if not isinstance(raw, dict) or not raw:
        raise SceneError(path, "objects", "a scene needs at least one object under [objects]")
    bad = [k for k in raw if not OBJECT_NAME.match(k)]
    if bad:
        raise SceneError(path, f"objects.{bad[0]}", "an object name must be a letter or '_' followed by "
                         "letters, digits or '_' (it is used in expressions and file names)")
    taken = [k for k in raw if k.startswith(RESERVED_PREFIXES)]
    if taken:
        names = ", ".join(p + "<method>" for p in RESERVED_PREFIXES)
        raise SceneError(path, f"objects.{taken[0]}",
                         f"the names {names} are reserved for the restorations' outputs: rename the object")
    return raw


class _ObjectBuilder:
    """Builds the scene's objects from their specs, each once; an expression builds the
    objects it names first.  Collects ``built`` (name -> Shape), ``bounds`` (name ->
    ``(lo, hi)``) and ``inputs`` (the files the objects read)."""

    def __init__(self, path, raw, conv, voxel=None, voxel_key="grid.voxel_size"):
        self.path, self.raw, self.conv, self.voxel, self.voxel_key = path, raw, conv, voxel, voxel_key
        self.built, self.bounds, self.inputs = {}, {}, []
        self.unsized = []           # mesh objects without a voxel_size of their own

    def build(self, obj, stack):
        """The Shape of object ``obj``; ``stack``: the objects whose expressions led here."""
        if obj in self.built:
            return self.built[obj]
        if obj in stack:
            cycle = " -> ".join(stack[stack.index(obj):] + [obj])
            raise SceneError(self.path, f"objects.{stack[-1]}", f"cycle between objects: {cycle}")
        if len(stack) >= MAX_OBJECT_DEPTH:
            raise SceneError(self.path, f"objects.{stack[-1]}", f"objects nested deeper than {MAX_OBJECT_DEPTH} "
                             f"levels (an expression names an object whose expression names another ...)")
        spec = self.raw[obj]
        where = f"objects.{obj}"
        if isinstance(spec, str):
            spec = {"expr": spec}
        if not isinstance(spec, dict):
            raise SceneError(self.path, where, f"must be a table or an expression string, got {spec!r}")
        if ("type" in spec) == ("expr" in spec):
            raise SceneError(self.path, where, "needs exactly one of 'type' or 'expr'")
        if "expr" in spec:
            shape = self._expression_object(obj, spec, where, stack)
        else:
            shape = self._typed_object(spec, where)
        shape = self._transforms(shape, spec, where)
        if "bounds" in spec:
            self.bounds[obj] = self._bounds(spec["bounds"], where)
        if shape_depth(shape) > MAX_SHAPE_DEPTH:
            raise SceneError(self.path, where, f"its CSG tree is nested deeper than {MAX_SHAPE_DEPTH} operations "
                             "(split it, or use union(a, b, c, ...) for long chains)")
        size = shape_size(shape)
        if size > MAX_SHAPE_NODES:
            raise SceneError(self.path, where, f"its CSG tree expands to {size:.3g} operations per point (a shared "
                             f"part counts each time it is used), over the ceiling of {MAX_SHAPE_NODES}")
        self.built[obj] = shape
        return shape

    def objname(self, where, v):
        """``v`` checked as the name of a built object (the key ``where`` in messages)."""
        v = self.conv(where, "str", v)
        if v not in self.built:
            raise SceneError(self.path, where, f"unknown object {v!r} (objects: {', '.join(sorted(self.built))})")
        return v

    def _expression_object(self, obj, spec, where, stack):
        text = self.conv(f"{where}.expr", "str", spec["expr"])
        extra = set(spec) - COMMON
        if extra:
            raise SceneError(self.path, f"{where}.{sorted(extra)[0]}", "unknown key for an expression object")

        def resolve(ref, _text, _pos):
            if ref not in self.raw:
                known = ", ".join(sorted(self.raw))
                raise SceneError(self.path, where, f"unknown name {ref!r} in {text!r} (objects: {known})")
            return self.build(ref, stack + [obj])
        try:
            shape = parse(text, resolve)
        except ExprError as e:
            raise SceneError(self.path, where, str(e)) from None
        if not isinstance(shape, Shape):
            raise SceneError(self.path, where, f"{text!r} is not a shape")
        return shape

    def _typed_object(self, spec, where):
        kind = self.conv(f"{where}.type", "str", spec["type"])
        if kind not in TYPES:
            raise SceneError(self.path, f"{where}.type", f"unknown type {kind!r} (known: {', '.join(sorted(TYPES))})")
        fn, params = TYPES[kind]
        kwargs = self._parameters(kind, params, spec, where)
        if kind in SHAPE_BOUNDS and "bounds" in spec:
            kwargs["bounds"] = self._bounds(spec["bounds"], where)
        if kind in FILE_ARGUMENT:
            self.inputs.append(kwargs["file"])
            kwargs[FILE_ARGUMENT[kind]] = kwargs.pop("file")
        if kind == "mesh" and "voxel_size" not in kwargs:
            self.unsized.append(where)
            if self.voxel is not None:
                kwargs["voxel_size"] = self.voxel    # the mesh's lattice is the run's grid
        try:
            return fn(**kwargs)
        except VolcsgError as e:
            msg = str(e)
            key = next((k for k in kwargs if msg.startswith(k + " ")), None)
            if key is None and isinstance(e, MeshFileError) and kind in FILE_ARGUMENT:
                key = "file"
            if key is None and kind == "formula":
                key = "parameters" if msg.startswith("formula: parameter") else "formula"
            elif key is None and isinstance(e, ProgramError):
                key = "file"
            if where in self.unsized and self.voxel is not None and ("voxel_size" in msg or "samples exceed" in msg):
                # the run's voxel size made the mesh's level set, not a key of the object
                raise SceneError(self.path, self.voxel_key, f"{where}: {msg}") from None
            raise SceneError(self.path, f"{where}.{key}" if key else where, msg) from None

    def _parameters(self, kind, params, spec, where):
        kwargs = {}
        for key, value in spec.items():
            if key in COMMON:
                continue
            if key not in params:
                raise SceneError(self.path, f"{where}.{key}",
                                 f"unknown parameter for {kind} (known: {', '.join(params)})")
            kwargs[key] = self.conv(f"{where}.{key}", params[key], value)
        missing = [k for k in REQUIRED[kind] if k not in kwargs]
        if missing:
            raise SceneError(self.path, f"{where}.{missing[0]}", f"missing (a {kind} needs {', '.join(REQUIRED[kind])})")
        return kwargs

    def _transforms(self, shape, spec, where):
        conv = self.conv
        try:
            if "scale" in spec:
                shape = shape.scale(conv(f"{where}.scale", "num|vec3", spec["scale"]))
            if "rotate" in spec:
                rot = spec["rotate"]
                if not isinstance(rot, dict) or set(rot) - {"axis", "degrees", "about"} or "degrees" not in rot:
                    raise SceneError(self.path, f"{where}.rotate",
                                     "must be a table {axis = [..], degrees = .., about = [..]}")
                shape = shape.rotate(conv(f"{where}.rotate.axis", "vec3", rot.get("axis", [0, 0, 1])),
                                     conv(f"{where}.rotate.degrees", "num", rot["degrees"]),
                                     conv(f"{where}.rotate.about", "vec3", rot.get("about", [0, 0, 0])))
            if "translate" in spec:
                shape = shape.translate(conv(f"{where}.translate", "vec3", spec["translate"]))
        except ParameterError as e:
            raise SceneError(self.path, where, str(e)) from None
        return shape

    def _bounds(self, b, where):
        ok = (isinstance(b, list) and len(b) == 2 and all(isinstance(x, list) and len(x) == 3
                                                           and all(isfinite(y) for y in x) for x in b))
        if not ok or any(b[0][k] >= b[1][k] for k in range(3)):
            raise SceneError(self.path, f"{where}.bounds",
                             f"must be [[xlo, ylo, zlo], [xhi, yhi, zhi]] of finite numbers with lo < hi, got {b!r}")
        return np.array(b[0], float), np.array(b[1], float)


def _output_options(out, path, objects):
    """``[output]``: ``(results, before, formats)``; results default to the last object."""
    results = out.get("results")
    if results is None:
        results = [list(objects.raw)[-1]]
    if not isinstance(results, list) or not results:
        raise SceneError(path, "output.results", f"must be a non-empty list of object names, got {results!r}")
    results = [objects.objname(f"output.results[{i}]", r) for i, r in enumerate(results)]
    before = objects.objname("output.before", out["before"]) if "before" in out else None
    formats = out.get("formats", ["ply"])
    if not isinstance(formats, list) or not formats or any(f not in FORMATS for f in formats):
        raise SceneError(path, "output.formats", f"must be a list drawn from {list(FORMATS)}, got {formats!r}")
    return results, before, formats


def _grid_options(gr, path, conv):
    """``[grid]``: ``(voxel_size or None, resolution or None, band, memory budget in bytes or None)``."""
    if "voxel_size" in gr and "resolution" in gr:
        raise SceneError(path, "grid", "give voxel_size or resolution, not both")
    voxel = resolution = None
    if "voxel_size" in gr:
        voxel = conv("grid.voxel_size", "num", gr["voxel_size"])
        if voxel <= 0:
            raise SceneError(path, "grid.voxel_size", f"must be positive, got {voxel!r}")
    elif "resolution" in gr:
        resolution = conv("grid.resolution", "int", gr["resolution"])
        if not 8 <= resolution <= MAX_RESOLUTION:
            raise SceneError(path, "grid.resolution", f"must be from 8 to {MAX_RESOLUTION}, got {resolution!r}")
    else:
        resolution = 128
    band = conv("grid.band", "int", gr.get("band", 3))
    if not 1 <= band <= MAX_BAND:
        raise SceneError(path, "grid.band", f"must be from 1 to {MAX_BAND} voxels, got {band!r}")
    budget = None
    if "memory_budget_gib" in gr:
        gib = conv("grid.memory_budget_gib", "num", gr["memory_budget_gib"])
        if not 0 < gib <= MAX_MEMORY_BUDGET_GIB:
            raise SceneError(path, "grid.memory_budget_gib",
                             f"must be positive and at most {MAX_MEMORY_BUDGET_GIB} GiB, got {gib!r}")
        budget = int(gib * 2 ** 30)
    return voxel, resolution, band, budget


def _mesh_options(me, path, conv):
    """``[mesh]``: ``(method, adaptivity)``."""
    method = conv("mesh.method", "str", me.get("method", "marching_cubes"))
    if method not in ("marching_cubes", "vdb"):
        raise SceneError(path, "mesh.method", f"must be 'marching_cubes' or 'vdb', got {method!r}")
    adaptivity = conv("mesh.adaptivity", "num", me.get("adaptivity", 0.0))
    if not 0 <= adaptivity <= 1 or (adaptivity and method != "vdb"):
        raise SceneError(path, "mesh.adaptivity", f"must be in [0, 1], and only with method 'vdb'; got {adaptivity!r}")
    return method, adaptivity


def scene_voxel_size(scene, override=None):
    """The voxel size a run of ``scene`` uses.

    Parameters
    ----------
    scene : Scene
        A loaded scene (:func:`load_scene`).
    override : float, optional
        A voxel size that wins over the scene's (the command line's ``--voxel-size``),
        world units.

    Returns
    -------
    float
        ``override``; else the scene's ``grid.voxel_size``; else the largest extent of
        the results (and ``before``) divided by ``grid.resolution``.  World units.

    Raises
    ------
    SceneError
        ``override`` is not a positive finite number or would give more than
        :data:`.schema.MAX_VOXELS_PER_AXIS` voxels along the scene's largest extent,
        or a result to size the grid by is unbounded and has no ``bounds``.
    """
    if override is not None:
        if not isnum(override) or not np.isfinite(override) or override <= 0:
            raise SceneError(scene.path, "--voxel-size", f"must be a positive number, got {override!r}")
        check_voxel_count(scene, float(override), "--voxel-size")
        return _openvdb_voxel(scene, float(override), "--voxel-size")
    if scene.voxel_size is not None:
        return _openvdb_voxel(scene, scene.voxel_size, "grid.voxel_size")
    ext, widest = 0.0, None
    for name in scene.results + ([scene.before] if scene.before else []):
        lo, hi = scene.bounds.get(name, scene.objects[name].bounds)
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise SceneError(scene.path, f"objects.{name}", "is unbounded: give it bounds = [[..], [..]]")
        if float((hi - lo).max()) >= ext:
            ext, widest = float((hi - lo).max()), name
    if not np.isfinite(ext):
        raise SceneError(scene.path, "objects", f"the results' extent is not a finite number ({ext!r})")
    # the widest result sets the voxel: an error names that object (a scale of 1e300 there)
    return _openvdb_voxel(scene, ext / scene.resolution, f"objects.{widest}" if widest else "grid.resolution",
                          f" (its extent {ext:.3g} over grid.resolution = {scene.resolution})")


def _openvdb_voxel(scene, h, key, why=""):
    """``h``, or a SceneError at ``key`` when OpenVDB cannot make grids of that voxel size."""
    from ..sampling.vdb import check_voxel_size
    try:
        return check_voxel_size(h)
    except ParameterError as e:
        raise SceneError(scene.path, key, f"{e}{why}") from None


def _sized_objects(scene):
    """The names of the scene's objects that a run samples or restores at the voxel size."""
    names = scene.results + ([scene.before] if scene.before else [])
    rec, sec = scene.reconstruct or {}, scene.sections or {}
    names += [rec[k] for k in ("damaged", "region", "reference") if rec.get(k)]
    names += [sec["reference"]] if sec.get("reference") else []
    return names


def check_voxel_count(scene, h, where):
    """Refuse a voxel size that gives too many voxels along the scene's largest extent.

    Parameters
    ----------
    scene : Scene
        A loaded scene.
    h : float
        The voxel size, world units (positive and finite).
    where : str
        The key or option that gave ``h`` (``"grid.voxel_size"``, ``"--voxel-size"``),
        for the message.

    Raises
    ------
    SceneError
        At ``where``, if the largest extent of a bounded result, ``before`` or object
        of ``[reconstruct]`` / ``[sections]`` spans more than
        :data:`.schema.MAX_VOXELS_PER_AXIS` voxels (unbounded objects are skipped:
        sizing them fails later, before sampling).
    """
    ext = 0.0
    for name in _sized_objects(scene):
        lo, hi = scene.bounds.get(name, scene.objects[name].bounds)
        span = np.asarray(hi, float) - np.asarray(lo, float)
        if np.all(np.isfinite(span)):
            ext = max(ext, float(span.max()))
    if ext / h > MAX_VOXELS_PER_AXIS:
        raise SceneError(scene.path, where, f"{h!r} gives {ext / h:.4g} voxels along the largest extent "
                         f"({ext:.4g}); at most {MAX_VOXELS_PER_AXIS} (use a voxel size >= "
                         f"{ext / MAX_VOXELS_PER_AXIS:.4g})")


def shape_size(shape):
    """The number of operations evaluating ``shape`` at a point walks: 1 per node, a
    shared subtree counted once for every reference to it (found without recursion)."""
    size, stack = {}, [shape]
    while stack:
        s = stack[-1]
        todo = [c for c in getattr(s, "children", ()) if id(c) not in size]
        if todo:
            stack.extend(todo)
            continue
        stack.pop()
        size[id(s)] = 1 + sum(size[id(c)] for c in getattr(s, "children", ()))
    return size[id(shape)]


def shape_depth(shape):
    """The depth of a Shape's tree of operations (its ``children``), found without recursion.

    Parameters
    ----------
    shape : Shape
        Any shape.

    Returns
    -------
    int
        1 for a primitive; 1 + the deepest child's depth for an operation or a
        transform.  Shared subtrees are visited once.
    """
    depth, stack = {}, [shape]
    while stack:
        s = stack[-1]
        todo = [c for c in getattr(s, "children", ()) if id(c) not in depth]
        if todo:
            stack.extend(todo)
            continue
        stack.pop()
        depth[id(s)] = 1 + max((depth[id(c)] for c in getattr(s, "children", ())), default=0)
    return depth[id(shape)]
