"""Pictures and files of anything volcsg makes: ``volcsg.render``, ``Shape.save``, and
the notebook display of Shapes, Meshes and Restorations.

:func:`render` draws Shapes (meshed at a coarse voxel size), Grids, Meshes and
Restorations side by side from the one camera of ``preview.png``
(:func:`volcsg.io.preview.render`); a mesh with vertex quality (a restoration against
its reference) is coloured by it, with a colour bar in ``unit``.  The same picture is
what a notebook shows for a Shape or a Mesh (``_repr_png_``) and, with the figures,
for a Restoration (``_repr_html_``).  :func:`save` writes a Shape by extension: a
mesh format, a ``.vdb`` grid or a ``.png`` picture.

The Shape and Mesh classes sit below this module, so it lends them their display and
``save`` through the hooks they declare (``shapes.base.SHOW``, ``meshing.mesh.SHOW``)
when the package is imported, as the compiler lends Shapes their programs.
"""
from __future__ import annotations

import base64
import html
import io
import os
import sys
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from .errors import BoundsError, ParameterError, VolcsgError
from .meshing.mesh import Mesh, mesh
from .sampling.grid import Grid
from .shapes import base as _base_module
from .shapes.base import Shape
from .io.formats import FORMATS, TRIMESH
from .io.preview import render as render_panels

#: A Shape is pictured at its largest extent over this many voxels (a notebook's view is
#: a glance: the molar at 96 takes about a second); ``voxel_size=`` for more.
DISPLAY_RESOLUTION = 96
MESH_EXTENSIONS = tuple(FORMATS) + tuple(TRIMESH)


def _bounded(shape):
    """``shape``'s bounds, or a BoundsError where they are not finite."""
    lo, hi = (np.asarray(b, float) for b in shape.bounds)
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise BoundsError(f"{shape!r} is unbounded: give it bounds (intersect it with a box) to picture "
                          "or save it")
    return lo, hi


def _voxel(shape, voxel_size):
    if voxel_size is not None:
        return voxel_size
    lo, hi = _bounded(shape)
    return float((hi - lo).max()) / DISPLAY_RESOLUTION


def _panel(item, title, voxel_size):
    """``(title, Mesh, outlines)`` of one item."""
    from .pipeline import sample_mesh

    if isinstance(item, Mesh):
        return title or f"{len(item.faces)} faces", item, []
    if isinstance(item, Grid):
        return title or "grid", mesh(item), []
    if isinstance(item, Shape):
        return title or type(item).__name__, sample_mesh(item, _voxel(item, voxel_size))[1], []
    rims = getattr(item, "rims", None)
    if getattr(item, "mesh", None) is not None and getattr(item, "report", None) is not None:
        return title or item.method, item.mesh, [r.points for r in rims or []]
    raise ParameterError(f"render() takes Shapes, Meshes, Grids and Restorations (or (title, item) pairs), "
                         f"got {type(item).__name__}")


def render(*items: object, path: str | os.PathLike | None = None, voxel_size: float | None = None,
           size: float = 4.0, max_faces: int = 20000, focus: ArrayLike | None = None, scale: float | None = None,
           unit: str = "") -> bytes | Path:
    """A shaded picture of ``items`` side by side, as PNG bytes or written to ``path``.

    Parameters
    ----------
    *items : Shape, Mesh, Grid, Restoration or (str, item)
        What to draw, one panel each, titled by the item (its type, face count or
        restoration method) or by the string of a ``(title, item)`` pair.  A Shape is
        sampled and meshed at ``voxel_size``.
    path : str or Path, optional
        The PNG file (written atomically); by default the PNG's bytes are returned.
    voxel_size : float, optional
        For Shapes: by default their largest extent over ``DISPLAY_RESOLUTION`` (96).
    size : float
        Height of the picture and width of a panel, inches (110 dots per inch).
    max_faces : int
        Meshes with more faces are simplified for the picture only (vertex clustering).
    focus : ((3,), (3,)) array_like, optional
        A box to close up on (faces outside it are left out).
    scale : float, optional
        The vertex quality at the colour map's ends (default: the largest magnitude).
    unit : str
        The quality's unit, on the colour bar ("mm").

    Returns
    -------
    bytes or Path
        The PNG's bytes, or ``path``.

    Raises
    ------
    ParameterError
        For no items or an item of another type.
    BoundsError
        For an unbounded Shape.
    """
    if not items:
        raise ParameterError("render() needs at least one Shape, Mesh, Grid or Restoration")
    panels, outlines = [], []
    for item in items:
        title = None
        if isinstance(item, tuple) and len(item) == 2 and isinstance(item[0], str):
            title, item = item
        t, m, rim = _panel(item, title, voxel_size)
        if len(m.faces) == 0:
            raise ParameterError(f"render(): {t!r} has no faces to draw")
        panels.append((t, m))
        outlines.append(rim)
    kw = dict(max_faces=max_faces, size=size, outlines=outlines, focus=focus, scale=scale, unit=unit)
    if path is None:
        buf = io.BytesIO()
        render_panels(panels, buf, **kw)
        return buf.getvalue()
    render_panels(panels, Path(path), **kw)
    return Path(path)


def save(shape: Shape, path: str | os.PathLike, voxel_size: float | None = None,
         units: str = "mm") -> Mesh | Grid | Path:
    """Write ``shape`` by the extension of ``path``: a mesh (PLY, STL, OBJ, OFF, 3MF,
    GLB) or a ``.vdb`` grid sampled at ``voxel_size`` (by default its largest extent over
    128, as :func:`volcsg.sample`), or a ``.png`` picture (:func:`render`); returns the
    Mesh, Grid or path written.

    Raises
    ------
    ParameterError
        For an extension of none of those kinds (before any sampling).
    """
    from .pipeline import sample_mesh
    from .sampling.grid import sample
    from .util import default_voxel_size

    ext = Path(path).suffix.lower()
    if ext == ".png":
        return render(shape, path=path, voxel_size=voxel_size)
    if ext != ".vdb" and ext not in MESH_EXTENSIONS:
        raise ParameterError(f"save(): {os.fspath(path)!r}: unknown extension {ext or '(none)'!r}; one of "
                             f"{', '.join(MESH_EXTENSIONS + ('.vdb', '.png'))}")
    h = voxel_size if voxel_size is not None else default_voxel_size(*_bounded(shape))
    if ext == ".vdb":
        grid = sample(shape, h)
        grid.save(path)
        return grid
    _, m = sample_mesh(shape, h)
    m.save(path, units=units)
    return m


def png_or_none(item):
    """The notebook's picture of ``item``, or None (the text repr then) where it cannot
    be drawn: an unbounded or empty Shape, a mesh without faces."""
    try:
        return render(item)
    except VolcsgError:
        return None


def restoration_html(r):
    """A Restoration in a notebook: its picture and its figures as a table."""
    rep = r.report
    rows = [("method", r.method), ("valid", rep.valid)]
    if rep.hole_surface_rms is not None:
        rows.append(("hole RMS against the reference", f"{rep.hole_surface_rms:.4g}"))
    pred = rep.predicted_error or {}
    if pred.get("rms") is not None:
        rows.append(("predicted error RMS / max", f"{pred['rms']:.4g} / {pred['max']:.4g}"))
    rows += [("components", rep.components), ("genus", rep.genus), ("seconds", f"{rep.seconds:.1f}")]
    png = png_or_none(r)
    img = "" if png is None else (f'<img src="data:image/png;base64,{base64.b64encode(png).decode()}" '
                                  'style="max-width:100%">')
    table = "".join(f"<tr><th style='text-align:left'>{html.escape(str(k))}</th>"
                    f"<td>{html.escape(str(v))}</td></tr>" for k, v in rows)
    return f"<div>{img}<table>{table}</table></div>"


_HOOKS = {"png": png_or_none, "save": save, "save_png": lambda m, path: render(m, path=path)}
_base_module.SHOW = sys.modules[Mesh.__module__].SHOW = _HOOKS     # the module, not the function mesh()
