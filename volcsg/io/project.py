"""MeshLab projects (.mlp): one file that opens every mesh of a run as a layer."""
from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING
from collections.abc import Mapping

from ..errors import MeshFileError
from .atomic import atomic_path

if TYPE_CHECKING:        # for the annotations only
    from ..meshing.mesh import Mesh


def save_project(path: str | os.PathLike, layers: Mapping[str, Mesh | str | os.PathLike]) -> list[Path]:
    """Write a MeshLab project bundling ``layers``.

    Each Mesh is written beside the project as ``<stem>.<label>.ply``; a path is
    referenced as it is.  Paths in the project are relative to its folder, and every
    layer gets the identity matrix.  The project file is written atomically.

    Parameters
    ----------
    path : str or Path
        The project file; must end in ``.mlp``.
    layers : dict
        Label -> Mesh (anything with ``save(path)``) or -> the path of an existing
        mesh file.  Labels are used verbatim in the file names.

    Returns
    -------
    list of Path
        The files written: the layers' PLY files, then the project.

    Raises
    ------
    MeshFileError
        If ``path`` does not end in ``.mlp`` (checked before anything is written), or
        a layer's ``save`` fails.
    """
    from xml.sax.saxutils import quoteattr    # imports urllib: only when a project is written

    path = Path(path)
    if path.suffix.lower() != ".mlp":
        raise MeshFileError(f"{path}: a MeshLab project must end in .mlp")
    written, entries = [], []
    for label, item in layers.items():
        if hasattr(item, "save"):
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
