"""Files: meshes through pymeshlab (PLY, STL, OBJ, OFF), MeshLab projects (.mlp).

A format registry maps an extension to the pymeshlab save options it takes.  Every
write goes to a temporary file in the target's folder and is renamed into place, so
a failed write never leaves a partial file or clobbers an earlier one.
"""
from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

from .errors import MeshFileError
from .mesh import Mesh

# extension -> (save options, whether vertex colours are stored)
FORMATS = {
    ".ply": ({"binary": True}, True),
    ".stl": ({"binary": True}, False),
    ".obj": ({}, True),
    ".off": ({}, True),
}


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path`` (same extension); rename it onto
    ``path`` when the block succeeds, remove it when it fails."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)   # mkstemp makes 0600; give the file the usual mode
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _format(path):
    ext = Path(path).suffix.lower()
    if ext not in FORMATS:
        raise MeshFileError(f"{path}: unknown mesh format {ext!r} (use {', '.join(FORMATS)})")
    return ext


def save_mesh(mesh, path):
    """Write ``mesh`` to ``path`` (format by extension); vertex colours where the format
    stores them."""
    import pymeshlab

    ext = _format(path)
    opts, colour_ok = FORMATS[ext]
    kw = {}
    if mesh.colors is not None and colour_ok:
        c = mesh.colors.astype(np.float64) / 255.0
        if c.shape[1] == 3:
            c = np.hstack([c, np.ones((len(c), 1))])
        kw["v_color_matrix"] = c
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=mesh.vertices, face_matrix=mesh.faces.astype(np.int32), **kw))
    save_kw = dict(opts)
    if ext != ".stl":
        save_kw["save_vertex_color"] = "v_color_matrix" in kw
    with atomic_path(path) as tmp:
        try:
            ms.save_current_mesh(tmp, **save_kw)
        except pymeshlab.PyMeshLabException as e:
            raise MeshFileError(f"{path}: cannot write mesh: {e}") from None


_NONFINITE = {"nan", "+nan", "-nan", "inf", "+inf", "-inf", "infinity", "+infinity", "-infinity"}


def _text_nonfinite(path):
    """Line number of the first coordinate line holding nan/inf in a text mesh file, or
    None.  (MeshLab's readers drop such vertices silently and shift the indices.)"""
    with open(path, "rb") as fh:
        head = fh.read(512)
        if b"\0" in head or (head[:3] == b"ply" and b"format ascii" not in head):
            return None                    # binary: the loaded values are checked instead
        fh.seek(0)
        for no, raw in enumerate(fh, 1):
            toks = raw.decode("latin-1").split()
            if not toks or not any(t.lower() in _NONFINITE for t in toks):
                continue
            first = toks[0].lower()
            numeric = all(t.lower() in _NONFINITE or t.replace(".", "", 1).replace("e", "", 1)
                          .replace("-", "").replace("+", "").isdigit() for t in toks)
            if first in ("v", "vn", "vertex") or numeric:
                return no
    return None


def load_mesh(path):
    """Read a Mesh from PLY, STL (ascii or binary), OBJ or OFF; duplicated STL vertices
    are merged.  Raises MeshFileError for a missing, unreadable or empty file."""
    import pymeshlab

    path = Path(path)
    ext = _format(path)
    if not path.is_file():
        raise MeshFileError(f"{path}: no such file")
    if path.stat().st_size == 0:
        raise MeshFileError(f"{path}: file is empty")
    bad_line = _text_nonfinite(path)
    if bad_line is not None:
        raise MeshFileError(f"{path}: line {bad_line} has a NaN or infinite coordinate")
    ms = pymeshlab.MeshSet()
    try:
        ms.load_new_mesh(str(path))
    except pymeshlab.PyMeshLabException as e:
        raise MeshFileError(f"{path}: cannot read mesh: {str(e).strip()}") from None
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
        if not np.allclose(c, c[:1]):   # MeshLab reports white when a file has none
            colors = np.clip(np.round(c * 255), 0, 255).astype(np.uint8)
    if not np.all(np.isfinite(v)):
        raise MeshFileError(f"{path}: has non-finite vertex coordinates")
    return Mesh(v, f, colors)


def save_project(path, layers):
    """Write a MeshLab project ``path`` (.mlp) bundling ``layers``, a dict of
    label -> Mesh (or -> an existing mesh file); meshes are written beside it as PLY.
    Returns the list of files written."""
    path = Path(path)
    if path.suffix.lower() != ".mlp":
        raise MeshFileError(f"{path}: a MeshLab project must end in .mlp")
    written, entries = [], []
    for label, item in layers.items():
        if isinstance(item, Mesh):
            target = path.parent / f"{path.stem}.{label}.ply"
            item.save(target)
            written.append(target)
        else:
            target = Path(item)
        rel = os.path.relpath(target, path.parent)
        entries.append(f'  <MLMesh label={quoteattr(label)} filename={quoteattr(rel)} visible="1">\n'
                       '   <MLMatrix44>\n1 0 0 0 \n0 1 0 0 \n0 0 1 0 \n0 0 0 1 \n</MLMatrix44>\n'
                       '  </MLMesh>')
    xml = ('<!DOCTYPE MeshLabDocument>\n<MeshLabProject>\n <MeshGroup>\n' + "\n".join(entries)
           + '\n </MeshGroup>\n <RasterGroup/>\n</MeshLabProject>\n')
    with atomic_path(path) as tmp:
        Path(tmp).write_text(xml)
    written.append(path)
    return written
