"""The Mesh type and the two meshers that turn a Grid into a Mesh.

``Mesh`` holds ``vertices (V, 3) float64`` in world units and ``faces (F, 3) int64``,
wound outward (positive signed volume), optionally ``colors (V, 3|4) uint8``; its
arrays are read-only so derived figures can be cached.

``mesh(grid, method="marching_cubes" | "vdb", adaptivity=0)``:

* ``marching_cubes`` (scikit-image, Lewiner) runs brick by brick over the grid's
  active box, each brick read from the VDB tree with a one-voxel overlap; a brick
  whose values never change sign is skipped.  Vertices on brick faces come out
  bit-identical from both sides (same samples, same local coordinates along the
  face), so welding by exact position closes every seam.  Bricks lie on the lattice
  of multiples of 128 voxels, the same cut as the tiled mesher's (:mod:`volcsg.tiles`).
  Samples closer to zero than ``1e-3`` voxel are nudged off zero so that no vertex
  sits on a grid node.
* ``vdb`` is OpenVDB's ``convertToPolygons`` (adaptive when ``adaptivity > 0``).
"""
from __future__ import annotations

from functools import cached_property

import numpy as np

from . import vdb
from .errors import EmptyResultError, MemoryBudgetError, ParameterError
from .progress import progress_bar

MC_BRICK = 128                # cells per brick edge
ZERO_NUDGE = 1e-3             # in voxels: |f| below this is moved to +-this
BYTES_PER_SURFACE_VOXEL = 200 # vertices, faces and welding temporaries, per surface voxel


class Mesh:
    """A triangle mesh in world units, wound outward.

    Parameters
    ----------
    vertices : (V, 3) array_like of float
    faces : (F, 3) array_like of int
    colors : (V, 3) or (V, 4) array_like of uint8, optional
    """

    def __init__(self, vertices, faces, colors=None):
        v = np.array(vertices, dtype=np.float64, copy=True).reshape(-1, 3)
        f = np.array(faces, dtype=np.int64, copy=True).reshape(-1, 3)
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
        v.flags.writeable = False
        f.flags.writeable = False
        self.vertices, self.faces, self.colors = v, f, colors

    def __repr__(self):
        return f"Mesh({len(self.vertices)} vertices, {len(self.faces)} faces)"

    @cached_property
    def signed_volume(self):
        """Signed volume (positive when wound outward), by the divergence theorem."""
        a, b, c = (self.vertices[self.faces[:, k]] for k in range(3))
        return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)

    @cached_property
    def area(self):
        a, b, c = (self.vertices[self.faces[:, k]] for k in range(3))
        return float(0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum())

    @property
    def bounds(self):
        return self.vertices.min(axis=0), self.vertices.max(axis=0)

    def with_colors(self, colors):
        return Mesh(self.vertices, self.faces, colors)

    def save(self, path):
        """Write to PLY (binary), STL, OBJ or OFF, by the extension of ``path``."""
        from .exchange import save_mesh
        save_mesh(self, path)


def weld(vertices, faces):
    """Merge vertices at exactly the same position; drop faces that collapse.

    Returns ``(vertices (V', 3), faces (F', 3))``.
    """
    uniq, inverse = np.unique(vertices, axis=0, return_inverse=True)
    f = inverse.reshape(-1)[faces]
    good = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    return uniq, f[good]


def _nudge(a, eps):
    small = np.abs(a) < eps
    a[small] = np.where(a[small] < 0, -eps, eps)
    return a


def brick_triangles(a, eps):
    """Marching cubes (scikit-image, Lewiner) of the F-rep samples ``a``: ``(vertices
    (V, 3) float32 in voxels from a's first sample, faces (F, 3) int32 as skimage winds
    them)``, or None when ``a`` has no sign change.  ``a`` is nudged in place (``|a| <
    eps`` moves to ``+-eps``).  Add the brick's origin in float64 (exact)."""
    from skimage.measure import marching_cubes

    if np.any(np.asarray(a.shape) < 2) or a.min() > 0 or a.max() < 0:
        return None
    _nudge(a, eps)
    if a.min() > 0 or a.max() < 0:
        return None
    v, f, _, _ = marching_cubes(a, level=0.0, allow_degenerate=False)
    return v.astype(np.float32, copy=False), f.astype(np.int32, copy=False)


def place(vertices, origin):
    """Brick-local float32 vertices to float64 index units (exact: integer offsets)."""
    return vertices.astype(np.float64) + np.asarray(origin)


def brick_origins(lo, hi):
    """Origins of the ``MC_BRICK`` bricks, on the lattice of multiples of ``MC_BRICK``
    (so every mesher, serial or tiled, cuts the grid in the same places), that cover
    the cells of the inclusive index box ``[lo, hi]``."""
    starts = [np.arange(lo[k] // MC_BRICK * MC_BRICK, hi[k], MC_BRICK) for k in range(3)]
    return np.stack(np.meshgrid(*starts, indexing="ij"), axis=-1).reshape(-1, 3)


def on_brick_faces(origin, vertices):
    """Which of a brick's vertices (index units) lie on its faces (shared with neighbours)."""
    o = np.asarray(origin)
    return np.any((vertices == o) | (vertices == o + MC_BRICK), axis=1)


def join(pieces, voxel_size):
    """Weld ``[(origin, vertices in index units, faces)]`` from bricks into outward-wound
    world arrays ``(vertices, faces)``.  A brick's vertices are its own except those on
    its faces, so only those are merged (by exact position) across bricks.  Vertices
    come out sorted (x, then y, then z), faces in brick order: the same arrays however
    the bricks were computed (downstream steps such as Poisson-disk thinning depend on
    the order)."""
    if not pieces:
        raise EmptyResultError("the grid holds no surface")
    on = [on_brick_faces(o, v) for o, v, _ in pieces]
    inner = [v[~m] for (_, v, _), m in zip(pieces, on)]
    uniq, inverse = np.unique(np.vstack([v[m] for (_, v, _), m in zip(pieces, on)]), axis=0,
                              return_inverse=True)
    inverse = inverse.reshape(-1) + sum(len(vi) for vi in inner)
    faces, start_inner, start_shared = [], 0, 0
    for (_, v, f), m, vi in zip(pieces, on, inner):
        ids = np.empty(len(v), dtype=np.int64)
        ids[~m] = start_inner + np.arange(len(vi))
        n_shared = len(v) - len(vi)
        ids[m] = inverse[start_shared:start_shared + n_shared]
        start_inner += len(vi)
        start_shared += n_shared
        faces.append(ids[f])
    f = np.vstack(faces)
    f = f[(f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])]
    v = np.vstack(inner + [uniq])
    order = np.lexsort(v.T[::-1])                 # canonical: sorted by x, then y, then z
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return v[order] * voxel_size, rank[f][:, ::-1]   # skimage winds inward for f > 0 inside


def _marching_cubes(grid, progress):
    box = grid.index_bbox()
    if box is None:
        raise EmptyResultError("the grid has no active voxels")
    lo, hi = box[0] - 1, box[1] + 1            # one background voxel of margin
    eps = ZERO_NUDGE * grid.voxel_size
    pieces = []
    for o in progress_bar(brick_origins(lo, hi), "meshing", enabled=progress):
        shape = np.minimum(MC_BRICK + 1, hi - o + 1)
        if np.any(shape < 2):
            continue
        piece = brick_triangles(grid.values(o, shape), eps)
        if piece is not None:
            pieces.append((o, place(piece[0], o), piece[1]))
    return join(pieces, grid.voxel_size)


def mesh(grid, method="marching_cubes", adaptivity=0.0, progress=False, memory_budget=None):
    """Extract the zero surface of ``grid`` as a welded, outward-wound Mesh.

    Parameters
    ----------
    grid : Grid
    method : {"marching_cubes", "vdb"}
    adaptivity : float in [0, 1]
        Only for ``"vdb"``: 0 keeps every polygon, larger merges flat regions.
    """
    from .grid import Grid, _gib, default_budget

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
        raise MemoryBudgetError(f"meshing would need about {_gib(need)}, over the budget of {_gib(budget)}")
    if method == "marching_cubes":
        v, f = _marching_cubes(grid, progress)
    else:
        v, f = vdb.to_polygons(grid.vdb_grid, adaptivity)
        if len(f) == 0:
            raise EmptyResultError("the grid holds no surface")
        v, f = weld(v, f[:, ::-1])
    return Mesh(v, f)
