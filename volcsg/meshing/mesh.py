"""The Mesh type and the two meshers that turn a Grid into a Mesh.

``Mesh`` holds ``vertices (V, 3) float64`` in world units and ``faces (F, 3) int64``,
wound outward (positive signed volume), optionally ``colors (V, 3|4) uint8``; its
arrays are read-only so derived figures can be cached.

``mesh(grid, method="marching_cubes" | "vdb", adaptivity=0)``:

* ``marching_cubes`` (our numba kernel, :mod:`volcsg.meshing.cubes`, on both cores;
  scikit-image's vertices, faces closed by construction) runs brick by brick over the
  grid's active box, each brick read from the VDB tree with a one-voxel overlap into one
  reused buffer (negated to our sign in the kernel's first pass); a brick whose values
  never change sign is skipped.  Vertices on brick faces come out
  bit-identical from both sides (same samples, same local coordinates along the
  face), so welding by exact position closes every seam.  Bricks lie on the lattice
  of multiples of 128 voxels, the same cut as the tiled mesher's (:mod:`volcsg.parallel.tiles`).
  Samples closer to zero than ``1e-3`` voxel are nudged off zero so that no vertex
  sits on a grid node.
* ``vdb`` is OpenVDB's ``convertToPolygons`` (adaptive when ``adaptivity > 0``).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import os

from functools import cached_property

import numpy as np

from ..errors import EmptyResultError, MemoryBudgetError, ParameterError
from ..io.formats import read_mesh, write_mesh
from ..sampling import vdb
from ..sampling.grid import Grid
from ..util import default_budget, gib, progress_bar
from .bricks import MC_BRICK, ZERO_NUDGE, brick_origins, brick_triangles, join, weld

#: ``{"png": ..., "save_png": (mesh, path) -> None}``: set by :mod:`volcsg.show` when
#: the package is imported (the renderer sits above this module).
SHOW = None

BYTES_PER_SURFACE_VOXEL = 200 # vertices, faces and welding temporaries, per surface voxel
# the grid held, its mesh and manifold3d's proof of it at once, per surface voxel (measured
# 664 on the classic CSG solid at 512: grid 127, mesh 104, the proof's peak 433)
BYTES_PER_PROVED_SURFACE_VOXEL = 700


def check_proof_budget(surface_voxels, budget=None):
    """Refuse a mesh that could not be made and proved in ``budget`` bytes (default half
    of RAM): the grid, the mesh and manifold3d's proof are held together, about
    :data:`BYTES_PER_PROVED_SURFACE_VOXEL` per surface voxel.

    Raises
    ------
    MemoryBudgetError
        Saying what it would need, before the meshing starts.
    """
    budget = default_budget() if budget is None else int(budget)
    need = int(surface_voxels * BYTES_PER_PROVED_SURFACE_VOXEL)
    if need > budget:
        raise MemoryBudgetError(f"meshing and proving the result would need about {gib(need)}, over the "
                                f"budget of {gib(budget)}; use a larger voxel size")


class Mesh:
    """A triangle mesh in world units, wound outward.

    The arrays are copied and made read-only, so derived figures (``signed_volume``,
    ``area``) can be cached.  The winding is not checked here (see
    :func:`volcsg.meshing.validation.validate`).

    Parameters
    ----------
    vertices : (V, 3) array_like of float
        Vertex positions, world units; reshaped to ``(-1, 3)``.
    faces : (F, 3) array_like of int
        Vertex indices of each triangle, counter-clockwise seen from outside;
        reshaped to ``(-1, 3)``.
    colors : (V, 3) or (V, 4) array_like of uint8, optional
        Per-vertex RGB or RGBA colours.
    quality : (V,) array_like of float, optional
        A per-vertex scalar (MeshLab's vertex quality: a restoration's distance to the
        intact surface), written by PLY.
    copy : bool
        False: take over ``vertices`` and ``faces`` when they are already float64 and
        int64 arrays (the meshers' fresh output; at 512^3 a copy is 150 MB of new
        memory) and make them read-only; the caller must keep no writable reference.

    Attributes
    ----------
    vertices : (V, 3) ndarray of float64, read-only
    faces : (F, 3) ndarray of int64, read-only
    colors : (V, 3) or (V, 4) ndarray of uint8, read-only, or None
    quality : (V,) ndarray of float64, read-only, or None

    Raises
    ------
    ParameterError
        If a face index is outside ``0 .. V - 1``, a vertex coordinate is not finite,
        ``colors`` is not ``(V, 3)`` or ``(V, 4)``, or ``quality`` is not ``(V,)``
        finite numbers.
    """

    def __init__(self, vertices, faces, colors=None, copy=True, quality=None):
        v = np.array(vertices, dtype=np.float64, copy=copy).reshape(-1, 3)
        f = np.array(faces, dtype=np.int64, copy=copy).reshape(-1, 3)
        if len(f) and (f.min() < 0 or f.max() >= len(v)):
            raise ParameterError(f"faces index vertices 0..{len(v) - 1}, found {f.min()}..{f.max()}")
        if not np.all(np.isfinite(v)):
            raise ParameterError("vertices must be finite")
        if colors is not None:
            c = np.array(colors, dtype=np.uint8, copy=True)
            if c.ndim != 2 or c.shape[0] != len(v) or c.shape[1] not in (3, 4):
                raise ParameterError(f"colors must be (V, 3) or (V, 4) with V = {len(v)}, got {c.shape}")
            c.flags.writeable = False
            colors = c
        if quality is not None:
            q = np.array(quality, dtype=np.float64, copy=True)
            if q.shape != (len(v),) or not np.all(np.isfinite(q)):
                raise ParameterError(f"quality must be {len(v)} finite numbers (one per vertex), got shape {q.shape}")
            q.flags.writeable = False
            quality = q
        v.flags.writeable = False
        f.flags.writeable = False
        self.vertices, self.faces, self.colors, self.quality = v, f, colors, quality

    def __repr__(self):
        return f"Mesh({len(self.vertices)} vertices, {len(self.faces)} faces)"

    def _repr_png_(self):
        """A notebook's picture of the mesh, shaded (coloured by its vertex quality where
        it has one; :func:`volcsg.render`); None for a mesh without faces."""
        return SHOW["png"](self) if SHOW and len(self.faces) else None

    def to_trimesh(self) -> trimesh.Trimesh:
        """This mesh as a ``trimesh.Trimesh`` (no processing: the same vertices, faces
        and order; vertex colours where it has them).

        Returns
        -------
        trimesh.Trimesh
        """
        import trimesh
        return trimesh.Trimesh(vertices=np.array(self.vertices), faces=np.array(self.faces),
                               vertex_colors=None if self.colors is None else np.array(self.colors),
                               process=False)

    @classmethod
    def from_trimesh(cls, mesh):
        """A Mesh from a ``trimesh.Trimesh`` (its vertices, faces and, where it has
        them, per-vertex colours).

        Parameters
        ----------
        mesh : trimesh.Trimesh

        Returns
        -------
        Mesh

        Raises
        ------
        ParameterError
            If ``mesh`` has no ``vertices`` and ``faces``.
        """
        from ..errors import ParameterError
        if not (hasattr(mesh, "vertices") and hasattr(mesh, "faces")):
            raise ParameterError(f"from_trimesh() takes a trimesh.Trimesh, got {type(mesh).__name__}")
        colors = None
        visual = getattr(mesh, "visual", None)
        if getattr(visual, "kind", None) == "vertex":
            colors = np.asarray(visual.vertex_colors, dtype=np.uint8)
        return cls(np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64), colors)

    @cached_property
    def signed_volume(self):
        """Signed volume (positive when wound outward), by the divergence theorem.

        ``sum over faces of a . (b x c) / 6``, in cubic world units; cached.
        """
        a, b, c = (self.vertices[self.faces[:, k]] for k in range(3))
        return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)

    @cached_property
    def area(self):
        """Total surface area, in square world units (cached)."""
        a, b, c = (self.vertices[self.faces[:, k]] for k in range(3))
        return float(0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum())

    @property
    def bounds(self):
        """Axis-aligned box of the vertices.

        Returns
        -------
        lo, hi : (3,) ndarray of float64
            Elementwise minimum and maximum of ``vertices`` (a ValueError for a mesh with
            no vertices).
        """
        v = self.vertices            # column by column: 12x numpy's reduction over rows of 3
        return (np.array([v[:, k].min() for k in range(3)]), np.array([v[:, k].max() for k in range(3)]))

    def with_colors(self, colors: ArrayLike) -> Mesh:
        """The same vertices and faces with per-vertex ``colors``.

        Parameters
        ----------
        colors : (V, 3) or (V, 4) array_like of uint8, or None

        Returns
        -------
        Mesh
            A new Mesh (the arrays are copied).

        Raises
        ------
        ParameterError
            If ``colors`` does not have shape ``(V, 3)`` or ``(V, 4)``.
        """
        return Mesh(self.vertices, self.faces, colors, quality=self.quality)

    def with_quality(self, quality: ArrayLike) -> Mesh:
        """The same mesh with a per-vertex scalar ``quality (V,)`` (or None).

        Returns
        -------
        Mesh
            A new Mesh (the arrays are copied).

        Raises
        ------
        ParameterError
            If ``quality`` is not ``(V,)`` finite numbers.
        """
        return Mesh(self.vertices, self.faces, self.colors, quality=quality)

    def save(self, path: str | os.PathLike, units: str = "mm") -> None:
        """Write to PLY (binary), STL, OBJ, OFF, 3MF or GLB, by the extension of ``path``,
        or a ``.png`` picture of it (:func:`volcsg.render`).

        Written atomically; colours are kept by PLY, OBJ, OFF and GLB and dropped by STL
        and 3MF.

        Parameters
        ----------
        path : str or Path
        units : str
            The coordinates' unit (``"mm"`` default, ``"cm"``, ``"m"``, ``"in"``, ...): a
            3MF records it; a GLB is converted to glTF's metres and Y up.

        Raises
        ------
        MeshFileError
            If the extension is unknown or the writer fails (see
            :func:`volcsg.io.formats.write_mesh`).
        """
        if SHOW and os.fspath(path).lower().endswith(".png"):
            SHOW["save_png"](self, path)
            return
        write_mesh(path, self.vertices, self.faces, self.colors, self.quality, units)


def load_mesh(path: str | os.PathLike) -> Mesh:
    """Read a Mesh from PLY, STL (ascii or binary), OBJ or OFF.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    Mesh
        Duplicated STL vertices merged; vertex colours where the file has them.

    Raises
    ------
    MeshFileError
        For a missing, unreadable or empty file (see :func:`volcsg.io.formats.read_mesh`).
    """
    return Mesh(*read_mesh(path))


def _marching_cubes(grid, progress, brick=None):
    """The bricks' triangles, joined: :func:`brick_triangles` of each brick read as
    OpenVDB holds it into one reused buffer (negated in the kernel's first pass), or
    ``brick``, a peer with its signature (``benchmarks/sample.py``), of the F-rep values."""
    box = grid.index_bbox()
    if box is None:
        raise EmptyResultError("the grid has no active voxels")
    lo, hi = box[0] - 1, box[1] + 1            # one background voxel of margin
    eps = ZERO_NUDGE * grid.voxel_size
    pieces = []
    buf = np.empty((MC_BRICK + 1) ** 3, np.float32) if brick is None else None
    for o in progress_bar(brick_origins(lo, hi), "meshing", enabled=progress):
        shape = np.minimum(MC_BRICK + 1, hi - o + 1)
        if np.any(shape < 2):
            continue
        if brick is None:
            piece = brick_triangles(vdb.read_block(grid.vdb_grid, o, shape, buf, frep=False), eps, negate=True)
        else:
            piece = brick(grid.values(o, shape), eps)
        if piece is not None:
            pieces.append((o, *piece))
    return join(pieces, grid.voxel_size)


def mesh(grid: Grid, method: str = "marching_cubes", adaptivity: float = 0.0, progress: bool = False,
         memory_budget: int | None = None) -> Mesh:
    """Extract the zero surface of ``grid`` as a welded, outward-wound Mesh.

    Parameters
    ----------
    grid : Grid
    method : {"marching_cubes", "vdb"}
        ``"marching_cubes"``: marching cubes (:mod:`volcsg.meshing.cubes`) brick by
        brick (128^3 cells, one voxel of overlap), welded by exact position, with samples
        closer to zero than 1e-3 voxel nudged off it.  ``"vdb"``: OpenVDB's
        ``convertToPolygons``, quads split and vertices welded.
    adaptivity : float in [0, 1]
        Only for ``"vdb"``: 0 keeps every polygon, larger merges flat regions.
    progress : bool
        Show a progress bar over bricks (marching cubes only).
    memory_budget : int, optional
        Bytes the meshing may use; default half of physical memory.

    Returns
    -------
    Mesh
        Vertices in world units, sorted by x, then y, then z (both methods); no
        colours.

    Raises
    ------
    ParameterError
        If ``grid`` is not a Grid, ``method`` is unknown, ``adaptivity`` is not a
        number in [0, 1], or ``adaptivity`` is non-zero with ``"marching_cubes"``.
    MemoryBudgetError
        If the estimate (about 200 bytes per surface voxel, taken as
        ``active_voxels / (2 band)``) exceeds the budget.
    EmptyResultError
        If the grid has no active voxels or no surface.
    """
    if not isinstance(grid, Grid):
        raise ParameterError(f"mesh() takes a Grid, got {type(grid).__name__}")
    if method not in ("marching_cubes", "vdb"):
        raise ParameterError(f"method must be 'marching_cubes' or 'vdb', got {method!r}")
    if isinstance(adaptivity, bool) or not isinstance(adaptivity, (int, float)) or not 0 <= adaptivity <= 1:
        raise ParameterError(f"adaptivity must be a number in [0, 1], got {adaptivity!r}")
    if method == "marching_cubes" and adaptivity:
        raise ParameterError("adaptivity applies to method='vdb' only")
    surface = grid.active_voxels / max(2 * grid.band, 1)
    need = int(surface * BYTES_PER_SURFACE_VOXEL)
    budget = default_budget() if memory_budget is None else int(memory_budget)
    if need > budget:
        raise MemoryBudgetError(f"meshing would need about {gib(need)}, over the budget of {gib(budget)}")
    if method == "marching_cubes":
        v, f = _marching_cubes(grid, progress)
    else:
        v, f = vdb.to_polygons(grid.vdb_grid, adaptivity)
        if len(f) == 0:
            raise EmptyResultError("the grid holds no surface")
        v, f = weld(v, f[:, ::-1])
    return Mesh(v, f, copy=False)


from numpy.typing import ArrayLike

if TYPE_CHECKING:        # for the annotations only
    import trimesh
    from ..sampling.grid import Grid
