"""Mesh files through pymeshlab (PLY, STL, OBJ, OFF), as plain arrays.

A format registry maps an extension to the pymeshlab save options it takes.  This
layer reads and writes ``(vertices, faces, colors)`` arrays and never imports the
Mesh class (:func:`volcsg.load_mesh` and :meth:`volcsg.Mesh.save` wrap it), as
trimesh's ``exchange/`` does.  Writes are atomic (:mod:`volcsg.io.atomic`).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import MeshFileError
from .atomic import atomic_path
from .readers import check_mesh_file

# extension -> (save options, whether vertex colours are stored)
FORMATS = {
    ".ply": ({"binary": True}, True),
    ".stl": ({"binary": True}, False),
    ".obj": ({}, True),
    ".off": ({}, True),
}


def _format(path):
    ext = Path(path).suffix.lower()
    if ext not in FORMATS:
        raise MeshFileError(f"{path}: unknown mesh format {ext!r} (use {', '.join(FORMATS)})")
    return ext


def write_mesh(path, vertices, faces, colors=None):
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

    Raises
    ------
    MeshFileError
        Unknown extension, or the writer failed (nothing new is left at ``path``; an
        earlier file there is kept).
    """
    import pymeshlab

    ext = _format(path)
    opts, colour_ok = FORMATS[ext]
    kw = {}
    if colors is not None and colour_ok:
        c = colors.astype(np.float64) / 255.0
        if c.shape[1] == 3:
            c = np.hstack([c, np.ones((len(c), 1))])
        kw["v_color_matrix"] = c
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=vertices, face_matrix=faces.astype(np.int32), **kw))
    save_kw = dict(opts)
    if ext != ".stl":
        save_kw["save_vertex_color"] = "v_color_matrix" in kw
    with atomic_path(path) as tmp:
        try:
            ms.save_current_mesh(tmp, **save_kw)
        except pymeshlab.PyMeshLabException as e:
            raise MeshFileError(f"{path}: cannot write mesh: {e}") from None
        if ext == ".obj":
            _name_obj_header(tmp, Path(path).name)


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
    import pymeshlab

    path = Path(path)
    ext = _format(path)
    if not path.is_file():
        raise MeshFileError(f"{path}: no such file")
    if path.stat().st_size == 0:
        raise MeshFileError(f"{path}: file is empty")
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
        if not np.allclose(c, c[:1]):   # MeshLab reports white when a file has none
            colors = np.clip(np.round(c * 255), 0, 255).astype(np.uint8)
    if not np.all(np.isfinite(v)):
        raise MeshFileError(f"{path}: has non-finite vertex coordinates")
    return v, f, colors
