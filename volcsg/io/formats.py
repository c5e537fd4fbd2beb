"""Mesh files as plain arrays: PLY, STL, OBJ, OFF read through pymeshlab, binary PLY
and STL written in numpy, OBJ and OFF written through pymeshlab; 3MF and GLB through
trimesh.

A format registry maps an extension to the pymeshlab save options it takes; 3MF (a
solid for printing and CAD: one object, units millimetres, as manifold's guidance asks)
and GLB (binary glTF 2.0, for viewers) go through trimesh's exchange layer.  This
layer reads and writes ``(vertices, faces, colors)`` arrays and never imports the
Mesh class (:func:`volcsg.load_mesh` and :meth:`volcsg.Mesh.save` wrap it), as
trimesh's ``exchange/`` does.  Writes are atomic (:mod:`volcsg.io.atomic`).
"""
from __future__ import annotations

import contextlib
from pathlib import Path

import numpy as np

from ..errors import MeshFileError
from .atomic import atomic_path, check_source, interrupts_deferred
from .readers import check_mesh_file
from .units import DEFAULT as DEFAULT_UNITS, METRES, MM_PER_3MF, THREEMF, check_units

# extension -> (save options, whether vertex colours are stored)
FORMATS = {
    ".ply": ({"binary": True}, True),
    ".stl": ({"binary": True}, False),
    ".obj": ({}, True),
    ".off": ({"save_vertex_normal": False}, True),   # MeshLab misreads its own NCOFF colours
}
# extension -> trimesh file type; vertex colours are kept by GLB only
TRIMESH = {".3mf": "3mf", ".glb": "glb"}
MAX_UNZIPPED = 4 << 30   # a 3MF's parts may unpack to at most 4 GiB (zip bombs)
MAX_RATIO = 200          # ... and to at most 200x their compressed size (XML meshes: 5-20x)
# 3MF's unit attribute -> millimetres (a 3MF is read in millimetres, whatever its unit)
UNITS_MM = MM_PER_3MF
CORE_3MF = "http://schemas.microsoft.com/3dmanufacturing/core/2015/02"


def meshlab():
    """pymeshlab, imported on first use with a Ctrl-C held back until the import is done
    (then raised as KeyboardInterrupt): its plugin loader turns an interrupt that lands
    in it into ``RuntimeError("Irreversible error: ...")``, without a cause."""
    with interrupts_deferred():
        import pymeshlab
    return pymeshlab


def _format(path):
    ext = Path(path).suffix.lower()
    if ext not in FORMATS and ext not in TRIMESH:
        raise MeshFileError(f"{path}: unknown mesh format {ext!r} (use {', '.join([*FORMATS, *TRIMESH])})")
    return ext


def write_mesh(path, vertices, faces, colors=None, quality=None, units=DEFAULT_UNITS):
    """Write a triangle mesh to ``path`` (format by extension), atomically.

    Parameters
    ----------
    path : str or Path
        Target file; ``.ply`` (binary), ``.stl`` (binary), ``.obj`` or ``.off``
        (extension case-insensitive).
    vertices : (V, 3) ndarray of float64
    faces : (F, 3) ndarray of int
        Written as int32.
    colors : (V, 3) or (V, 4) ndarray of uint8, optional
        Written where the format stores vertex colours (not STL); RGB gets an opaque
        alpha.
    quality : (V,) ndarray of float, optional
        Per-vertex quality (a scalar MeshLab maps to colour), written by PLY.
    units : str
        The coordinates' unit (``"mm"``, ``"cm"``, ``"m"``, ``"in"``, ...): a 3MF's
        ``unit`` attribute; a GLB is written in metres, Y up, as glTF defines them.
        The other formats have no unit and take the numbers as they are.

    Raises
    ------
    MeshFileError
        Unknown extension, or the writer failed (nothing new is left at ``path``; an
        earlier file there is kept).
    """
    ext = _format(path)
    units = check_units(units)
    if ext == ".3mf":
        return _write_3mf(path, vertices, faces, units)
    if ext in (".ply", ".stl"):
        return _write_binary(path, ext, vertices, faces, colors, quality)
    if ext in TRIMESH:
        return _write_trimesh(path, ext, vertices, faces, colors, units)
    pymeshlab = meshlab()

    opts, colour_ok = FORMATS[ext]
    kw = {}
    if colors is not None and colour_ok:
        c = colors.astype(np.float64) / 255.0
        if c.shape[1] == 3:
            c = np.hstack([c, np.ones((len(c), 1))])
        kw["v_color_matrix"] = c
    if quality is not None and ext == ".ply":
        kw["v_scalar_array"] = np.asarray(quality, dtype=np.float64)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=vertices, face_matrix=faces.astype(np.int32), **kw))
    save_kw = dict(opts)
    if ext != ".stl":
        save_kw["save_vertex_color"] = "v_color_matrix" in kw
    if ext == ".ply":
        save_kw["save_vertex_quality"] = "v_scalar_array" in kw
    with atomic_path(path) as tmp:
        try:
            ms.save_current_mesh(tmp, **save_kw)
        except pymeshlab.PyMeshLabException as e:
            raise MeshFileError(f"{path}: cannot write mesh: {e}") from None
        if ext == ".obj":
            _name_obj_header(tmp, Path(path).name)


def _write_binary(path, ext, vertices, faces, colors, quality):
    """A binary little-endian PLY or binary STL written from the arrays in numpy, the
    layout MeshLab writes (PLY: double x, y, z, uchar RGBA where there are colours, double
    quality where there is one, a uchar-counted int32 face list; STL: each triangle's
    float32 unit normal and corners, a zero attribute), without its mesh copy: the PLY of
    1.07 M triangles in 0.03 s instead of 0.62 s (``benchmarks/sample.py --section steps``)."""
    v = np.ascontiguousarray(vertices, dtype="<f8")
    f = np.asarray(faces)
    if ext == ".stl":
        rec = np.zeros(len(f), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
        a, b, c = (np.take(v, f[:, k], axis=0) for k in range(3))
        for k, corner in enumerate((a, b, c)):
            rec["v"][:, k] = corner
        b -= a
        c -= a                                  # the edges; their cross product by columns (np.cross is slow)
        n = np.empty_like(a)
        for k in range(3):
            i, j = (k + 1) % 3, (k + 2) % 3
            n[:, k] = b[:, i] * c[:, j] - b[:, j] * c[:, i]
        norm = np.sqrt(np.einsum("ij,ij->i", n, n))[:, None]
        rec["n"] = np.divide(n, norm, out=np.zeros_like(n), where=norm > 0)
        head = b"binary STL written by volcsg".ljust(80, b" ") + np.uint32(len(f)).tobytes()
    else:
        fields = [("xyz", "<f8", 3)]
        props = ["property double x", "property double y", "property double z"]
        if colors is not None:
            fields.append(("rgba", "u1", 4))
            props += [f"property uchar {c}" for c in ("red", "green", "blue", "alpha")]
        if quality is not None:
            fields.append(("q", "<f8"))
            props.append("property double quality")
        vert = np.empty(len(v), dtype=fields)
        vert["xyz"] = v
        if colors is not None:
            c = np.asarray(colors, dtype=np.uint8)
            vert["rgba"] = c if c.shape[1] == 4 else np.hstack([c, np.full((len(c), 1), 255, np.uint8)])
        if quality is not None:
            vert["q"] = np.asarray(quality, dtype=np.float64)
        rec = np.empty(len(f), dtype=[("k", "u1"), ("i", "<i4", 3)])
        rec["k"], rec["i"] = 3, f
        head = ("\n".join(["ply", "format binary_little_endian 1.0", "comment written by volcsg",
                            f"element vertex {len(v)}", *props, f"element face {len(f)}",
                            "property list uchar int vertex_indices", "end_header"]) + "\n").encode()
    with atomic_path(path) as tmp:
        try:
            with open(tmp, "wb") as fh:
                fh.write(head)
                if ext == ".ply":
                    vert.tofile(fh)
                rec.tofile(fh)
        except OSError as e:
            raise MeshFileError(f"{path}: cannot write mesh: {e.strerror or e}") from None


def _name_obj_header(tmp, name):
    """MeshLab's OBJ header names the file it wrote (our temporary): put the real name
    there, so no output carries a temporary name and a run's bytes do not depend on it."""
    with open(tmp, "rb") as fh:
        head = fh.read(4096)
    tag = b"# Object "
    at = head.find(tag)
    if at < 0:
        return
    end = head.find(b"\n", at)
    with open(tmp, "rb") as fh:
        data = fh.read()
    with open(tmp, "wb") as fh:
        fh.write(data[:at + len(tag)] + name.encode("utf-8", "replace") + data[end:])


def read_mesh(path):
    """Read a triangle mesh from PLY, STL (ascii or binary), OBJ or OFF.

    Duplicated STL vertices are merged.  The file is checked first by
    :func:`volcsg.io.readers.check_mesh_file` (header grammar, counts against the file
    size, numbers finite, face indices in range), since MeshLab's readers trust their
    input: they crash on a bad face index and drop non-finite vertices silently.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    vertices : (V, 3) ndarray of float64
    faces : (F, 3) ndarray of int
    colors : (V, 3|4) ndarray of uint8 or None
        Vertex colours when the file stores real ones (MeshLab reports uniform white
        for a file without colours, so a uniform colour reads as None; always None for
        STL).

    Raises
    ------
    MeshFileError
        Missing, empty or unreadable file, unknown extension, no triangles, a malformed
        file (the message names the line or byte offset), or a non-finite coordinate.
    """
    path = Path(path)
    check_source(path)            # "is a folder" before "unknown format ''"
    ext = _format(path)
    if path.stat().st_size == 0:
        raise MeshFileError(f"{path}: file is empty")
    # the bytes checked must be the bytes parsed: a file swapped between the check and
    # MeshLab's read (its readers trust their input) crashed it; read a private copy
    with _private_copy(path, ext) as copy:
        try:
            return _read_copy(copy, ext)
        except MeshFileError as e:
            raise MeshFileError(str(e).replace(str(copy), str(path))) from None


@contextlib.contextmanager
def _private_copy(path, ext):
    """A copy of ``path`` in a private folder (0700), removed afterwards."""
    import shutil
    import tempfile

    with tempfile.TemporaryDirectory(prefix="volcsg-mesh-") as folder:
        copy = Path(folder) / f"mesh{ext}"
        try:
            with open(path, "rb") as src, open(copy, "wb") as dst:
                shutil.copyfileobj(src, dst, 1 << 20)
        except OSError as e:
            raise MeshFileError(f"{path}: cannot read ({e.strerror})") from None
        yield copy


def _read_copy(path, ext):
    if ext in TRIMESH:
        return _read_trimesh(path, ext)
    pymeshlab = meshlab()

    check_mesh_file(path)                  # MeshLab's readers trust their input: check it first
    ms = pymeshlab.MeshSet()
    try:
        ms.load_new_mesh(str(path))
    except pymeshlab.PyMeshLabException as e:
        raise MeshFileError(f"{path}: cannot read mesh: {' '.join(str(e).split())}") from None
    cm = ms.current_mesh()
    if cm.face_number() == 0:
        raise MeshFileError(f"{path}: holds no triangles")
    if ext == ".stl":
        ms.meshing_remove_duplicate_vertices()
        cm = ms.current_mesh()
    v = cm.vertex_matrix()
    f = cm.face_matrix()
    colors = None
    if ext != ".stl" and cm.has_vertex_color():
        c = cm.vertex_color_matrix()
        # MeshLab reports white when a file has none: a uniform colour counts only when
        # the file declares colours
        if not np.allclose(c, c[:1]) or _declares_colours(path, ext):
            colors = np.clip(np.round(c * 255), 0, 255).astype(np.uint8)
    if not np.all(np.isfinite(v)):
        raise MeshFileError(f"{path}: has non-finite vertex coordinates")
    return v, f, colors


def _declares_colours(path, ext):
    """Whether a PLY, OFF or OBJ file declares per-vertex colours (header properties,
    the ``COFF`` keyword, or six numbers on the first ``v`` line)."""
    with open(path, "rb") as fh:
        head = fh.read(1 << 16)
    if ext == ".ply":
        end = head.find(b"end_header")
        props = head[:end if end >= 0 else len(head)].split(b"element")
        vertex = next((e for e in props if e.strip().startswith(b"vertex")), b"")
        return any(name in vertex.split() for name in (b"red", b"diffuse_red", b"r"))
    if ext == ".off":
        first = head.lstrip().split(None, 1)[:1]
        return bool(first) and first[0].endswith(b"OFF") and b"C" in first[0][:-3]
    for line in head.splitlines():
        t = line.split()
        if t and t[0] == b"v":
            return len(t) >= 7
    return False


def _to_gltf(vertices, units):
    """Scene coordinates (Z up, ``units``) -> glTF's (Y up, metres): ``(x, z, -y) * s``."""
    v = np.asarray(vertices, np.float64) * METRES[units]
    return np.stack([v[:, 0], v[:, 2], -v[:, 1]], axis=1)


def _from_gltf(vertices):
    """glTF's coordinates (Y up, metres) -> volcsg's reading unit (Z up, millimetres)."""
    v = np.asarray(vertices, np.float64) / METRES["mm"]
    return np.stack([v[:, 0], -v[:, 2], v[:, 1]], axis=1)


def _write_trimesh(path, ext, vertices, faces, colors, units):
    """GLB through trimesh, atomically: Y up and metres as glTF defines them, with vertex
    normals (the faces' area-weighted normals)."""
    import trimesh

    m = trimesh.Trimesh(vertices=_to_gltf(vertices, units), faces=np.asarray(faces, np.int64),
                        vertex_colors=colors if colors is not None else None, process=False)
    m.metadata["name"] = Path(path).stem
    try:
        data = m.export(file_type=TRIMESH[ext], include_normals=True)
    except Exception as e:      # trimesh raises many types; any of them means "cannot write"
        raise MeshFileError(f"{path}: cannot write mesh: {' '.join(str(e).split())}") from None
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(data)


def _write_3mf(path, vertices, faces, units):
    """A 3MF package of one mesh object in the core namespace only, with the scene's
    unit, that lib3mf's strict reader accepts; its bytes depend only on the mesh and
    the name (fixed zip timestamps, no UUIDs)."""
    import zipfile
    from xml.sax.saxutils import quoteattr

    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    name = quoteattr(Path(path).stem)
    head = (f'<?xml version="1.0" encoding="UTF-8"?>\n<model unit="{THREEMF[units]}" xml:lang="en-US" '
            f'xmlns="{CORE_3MF}">\n <metadata name="Application">volcsg</metadata>\n'
            f' <metadata name="Title">{name[1:-1]}</metadata>\n <resources>\n'
            f'  <object id="1" type="model" name={name}>\n   <mesh>\n    <vertices>\n')
    verts = "".join([f'     <vertex x="{x:.9g}" y="{y:.9g}" z="{z:.9g}"/>\n' for x, y, z in v.tolist()])
    tris = "".join([f'     <triangle v1="{a}" v2="{b}" v3="{c}"/>\n' for a, b, c in f.tolist()])
    model = (head + verts + "    </vertices>\n    <triangles>\n" + tris
             + '    </triangles>\n   </mesh>\n  </object>\n </resources>\n <build>\n  <item objectid="1"/>\n'
             ' </build>\n</model>\n')
    types = ('<?xml version="1.0" encoding="UTF-8"?>\n<Types xmlns="http://schemas.openxmlformats.org/package/'
             '2006/content-types"><Default Extension="rels" ContentType="application/vnd.openxmlformats-package.'
             'relationships+xml"/><Default Extension="model" ContentType="application/vnd.ms-package.'
             '3dmanufacturing-3dmodel+xml"/></Types>\n')
    rels = ('<?xml version="1.0" encoding="UTF-8"?>\n<Relationships xmlns="http://schemas.openxmlformats.org/'
            'package/2006/relationships"><Relationship Target="/3D/3dmodel.model" Id="rel0" '
            'Type="http://schemas.microsoft.com/3dmanufacturing/2013/01/3dmodel"/></Relationships>\n')
    with atomic_path(path) as tmp:
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as z:
            for part, body in (("[Content_Types].xml", types), ("_rels/.rels", rels), ("3D/3dmodel.model", model)):
                info = zipfile.ZipInfo(part, date_time=(1980, 1, 1, 0, 0, 0))
                info.compress_type = zipfile.ZIP_DEFLATED
                z.writestr(info, body.encode("utf-8"))


def _check_container(path, ext):
    """Refuse what would make trimesh eat the machine: a 3MF zip that unpacks too far,
    a GLB whose header does not match the file."""
    import struct
    import zipfile

    size = path.stat().st_size
    if ext == ".glb":
        with open(path, "rb") as fh:
            head = fh.read(12)
        if len(head) < 12 or head[:4] != b"glTF":
            raise MeshFileError(f"{path}: not a binary glTF file (no 'glTF' magic)")
        version, length = struct.unpack("<II", head[4:])
        if version != 2 or length != size:
            raise MeshFileError(f"{path}: glTF header says version {version}, {length} bytes; "
                                f"the file has {size} (version 2 and the file's size expected)")
        _check_glb_buffers(path)
        return
    try:
        z = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, OSError, ValueError) as e:
        raise MeshFileError(f"{path}: not a 3MF package (not a readable zip: {e})") from None
    with z:
        infos = z.infolist()
        unpacked = sum(i.file_size for i in infos)
        if unpacked > MAX_UNZIPPED or unpacked > MAX_RATIO * max(size, 1):
            raise MeshFileError(f"{path}: its parts unpack to {unpacked} bytes from {size}, over the ceiling "
                                f"({MAX_UNZIPPED} bytes, {MAX_RATIO}x)")
        for info in infos:
            if info.filename.lower().endswith(".model"):
                _check_3mf_graph(path, z, info)


MAX_3MF_TRIANGLES = 10 ** 8     # a 3MF's build, components expanded, may hold at most this many
MAX_3MF_DEPTH = 64              # components nested at most this deep


def _check_3mf_graph(path, z, info):
    """Count what a 3MF model expands to before a reader builds it: every object's
    triangles and components, then the build's items with each component expanded
    (by memo, so 200 objects each using the one before twice count at once, not in
    2^200 steps); refuse a cycle, nesting beyond :data:`MAX_3MF_DEPTH`, or more than
    :data:`MAX_3MF_TRIANGLES` triangles in all.  A DTD or entity is refused (3MF has
    none)."""
    import xml.etree.ElementTree as ET

    with z.open(info) as fh:
        head = fh.read(1 << 16)
    if b"<!DOCTYPE" in head or b"<!ENTITY" in head:
        raise MeshFileError(f"{path}: {info.filename} declares a DTD or entities (3MF has none)")
    objects, items, current = {}, [], None
    try:
        with z.open(info) as fh:
            for event, el in ET.iterparse(fh, events=("start", "end")):
                tag = el.tag.rsplit("}", 1)[-1]
                if event == "start":
                    if tag == "object":
                        current = el.get("id")
                        objects[current] = [0, []]
                    elif tag == "component" and current is not None:
                        objects[current][1].append(el.get("objectid"))
                    elif tag == "item":
                        items.append(el.get("objectid"))
                    continue
                if tag == "triangle" and current is not None:
                    objects[current][0] += 1
                elif tag == "object":
                    current = None
                el.clear()
    except ET.ParseError as e:
        raise MeshFileError(f"{path}: {info.filename} is not well-formed XML ({e})") from None
    memo, visiting = {}, set()

    def expanded(oid, depth):
        if oid in memo:
            return memo[oid]
        if oid not in objects:
            raise MeshFileError(f"{path}: a component or item names object {str(oid)[:40]!r}, which is not defined")
        if oid in visiting:
            raise MeshFileError(f"{path}: object {oid!r} contains itself (a cycle of components)")
        if depth > MAX_3MF_DEPTH:
            raise MeshFileError(f"{path}: components nested deeper than {MAX_3MF_DEPTH} levels")
        visiting.add(oid)
        own, parts = objects[oid]
        total = own + sum(expanded(c, depth + 1) for c in parts)
        visiting.discard(oid)
        memo[oid] = total
        return total
    total = sum(expanded(oid, 1) for oid in items)
    if total > MAX_3MF_TRIANGLES:
        raise MeshFileError(f"{path}: its build expands to {total:.3g} triangles (components used over and over), "
                            f"over the ceiling of {MAX_3MF_TRIANGLES:.0e}")


def _check_glb_buffers(path):
    """Refuse a GLB whose buffers or images name a URI: a binary glTF embeds its data,
    and a URI would read another file (trimesh resolves names beside the file)."""
    import json
    import struct

    with open(path, "rb") as fh:
        fh.seek(12)
        head = fh.read(8)
        if len(head) < 8:
            raise MeshFileError(f"{path}: truncated glTF (no JSON chunk)")
        length, kind = struct.unpack("<I4s", head)
        if kind != b"JSON" or length > (64 << 20):
            raise MeshFileError(f"{path}: the first glTF chunk is not JSON of at most 64 MiB")
        try:
            doc = json.loads(fh.read(length))
        except (ValueError, UnicodeDecodeError) as e:
            raise MeshFileError(f"{path}: the glTF JSON chunk is not JSON ({e})") from None
    if not isinstance(doc, dict):
        raise MeshFileError(f"{path}: the glTF JSON chunk is not an object")
    _check_glb_accessors(path, doc)
    for key in ("buffers", "images"):
        for item in doc.get(key) or []:
            if isinstance(item, dict) and "uri" in item:
                raise MeshFileError(f"{path}: {key} name an external or data URI "
                                    f"({str(item['uri'])[:40]!r}); only embedded GLB data is read")


GLTF_COMPONENTS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
GLTF_BYTES = {5120: 1, 5121: 1, 5122: 2, 5123: 2, 5125: 4, 5126: 4}


def _check_glb_accessors(path, doc):
    """Refuse an accessor whose data could not be in the file: its count times its
    element size beyond the file (with a bufferView), or beyond 16x the file (without
    one: zeros, which a reader allocates) -- counted before anything is allocated."""
    size = path.stat().st_size
    for i, acc in enumerate(doc.get("accessors") or []):
        if not isinstance(acc, dict):
            raise MeshFileError(f"{path}: accessor {i} is not an object")
        count = acc.get("count")
        kind = GLTF_COMPONENTS.get(acc.get("type"))
        width = GLTF_BYTES.get(acc.get("componentType"))
        if not isinstance(count, int) or isinstance(count, bool) or count < 0 or kind is None or width is None:
            raise MeshFileError(f"{path}: accessor {i} has no valid count, type and componentType")
        need = count * kind * width
        room = size if "bufferView" in acc else 16 * size
        if need > room:
            raise MeshFileError(f"{path}: accessor {i} asks for {need} bytes ({count} x {acc.get('type')}), more "
                                f"than a {size}-byte file can hold")


def _read_trimesh(path, ext):
    import trimesh

    _check_container(path, ext)
    try:
        m = trimesh.load(str(path), file_type=TRIMESH[ext], force="mesh", process=False)
    except Exception as e:      # trimesh raises many types on a bad file
        what = ' '.join(str(e).split())
        raise MeshFileError(f"{path}: cannot read mesh ({type(e).__name__}{': ' + what if what else ''})") from None
    if ext == ".3mf":
        # no unit attribute: the spec's default, millimetre (trimesh reports "millimeters")
        unit = str(getattr(m, "units", None) or "millimeter")
        if unit not in UNITS_MM:
            raise MeshFileError(f"{path}: unknown 3MF unit {unit!r} (known: {', '.join(UNITS_MM)})")
        if UNITS_MM[unit] != 1.0 and hasattr(m, "vertices"):
            m.vertices = np.asarray(m.vertices, dtype=np.float64) * UNITS_MM[unit]
    v = np.asarray(getattr(m, "vertices", np.zeros((0, 3))), dtype=np.float64).reshape(-1, 3)
    f = np.asarray(getattr(m, "faces", np.zeros((0, 3))), dtype=np.int64).reshape(-1, 3)
    if ext == ".glb":
        v = _from_gltf(v)              # Y up, metres -> Z up, millimetres
    if len(f) == 0:
        raise MeshFileError(f"{path}: holds no triangles")
    if f.min() < 0 or f.max() >= len(v):
        bad = int(f.min()) if f.min() < 0 else int(f.max())
        raise MeshFileError(f"{path}: a face indexes vertex {bad} of {len(v)}")
    if not np.all(np.isfinite(v)):
        raise MeshFileError(f"{path}: has non-finite vertex coordinates")
    colors = None
    visual = getattr(m, "visual", None)
    if ext == ".glb" and getattr(visual, "kind", None) == "vertex":
        colors = np.asarray(visual.vertex_colors, dtype=np.uint8)
    merged, f = _merge_vertices(v, f)
    if len(merged) != len(v) or colors is None or len(colors) != len(v):
        colors = None       # colours are per stored vertex: dropped where vertices merge
    return merged, f, colors


def _merge_vertices(v, f):
    """Merge vertices at exactly the same position (glTF splits them per primitive)."""
    uniq, inv = np.unique(v, axis=0, return_inverse=True)
    if len(uniq) == len(v):
        return v, f
    return uniq, inv.reshape(-1)[f]
