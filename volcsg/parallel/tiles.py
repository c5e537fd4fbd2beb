"""Tile-parallel sampling and meshing: the grid and mesh of ``sample`` + ``mesh``, one
128^3 tile at a time, on any executor (in this process, or a Dask cluster through
:class:`volcsg.parallel.cluster.Cluster`).

A tile is the index box ``[o, o + 128)`` with ``o`` on the lattice of multiples of 128,
the same lattice the serial marching cubes cuts its bricks on.  Its task gets the
Shape, the run's :class:`Plan` (a few numbers) and ``o``, and

1. re-runs the sampler's octree from the same root nodes, following only the nodes
   that meet the tile and its one-voxel overlap ``[o, o + 128]`` (so it finds the same
   active blocks that ``sample`` finds there, and proven signs for everything else);
2. evaluates the shape at the active voxels of that 129^3 box;
3. runs marching cubes on it (the serial mesher's brick at ``o``, sample for sample)
   and returns the triangles and the values of its own active blocks.

A cell with a sign change has all eight corners active (an inactive corner's block,
grown by the band, is proven to hold one sign, and it holds the whole cell), so the
triangles depend only on exact samples; tiles welded by exact position give the
serial mesh, vertex for vertex.  The plan keeps only the tiles that the octree does
not prove empty: the sparse narrow band decides which tiles have any work.

``extract(shape, voxel_size, ..., cluster=None)`` runs every tile and returns
``(grid, mesh, stats)``; ``ply=`` streams the mesh to a PLY file instead (each tile is
written as it arrives; only the vertices on tile faces are remembered, to be shared
with the neighbours that come later).
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass

import numpy as np

from ..errors import EmptyResultError, VolcsgError
from ..io.plystream import PlyStream
from ..meshing.bricks import MC_BRICK, ZERO_NUDGE, brick_triangles, join, place
from ..meshing.mesh import Mesh
from ..sampling import vdb
from ..sampling.grid import check_finite
from ..sampling.grid import Grid
from ..sampling.octree import BLOCK, LEAF, check_args, domain, refine
from ..util import progress_bar

TILE = MC_BRICK


def _cube(n):
    return np.stack(np.meshgrid(*(np.arange(n),) * 3, indexing="ij"), axis=-1).reshape(-1, 3)


_LOCAL = _cube(BLOCK)


class TileError(VolcsgError, RuntimeError):
    """A tile's task failed; the message names the tile."""


@dataclass(frozen=True)
class Plan:
    """What every tile's task needs besides the Shape: a few numbers, no arrays of data."""
    voxel_size: float
    band: int
    i0: tuple
    i1: tuple
    root: int
    want_grid: bool = True
    want_mesh: bool = True

    def box(self, origin):
        """World box ``(lo, hi)``, two ``(3,)`` arrays in world units, of the tile at
        voxel index ``origin`` (3 ints)."""
        o = np.asarray(origin)
        return o * self.voxel_size, (o + TILE - 1) * self.voxel_size


@dataclass
class TileResult:
    """What one tile's task returns (see the fields); ``seconds`` is the task's time and
    ``pid`` the process that ran it."""
    origin: tuple
    blocks: np.ndarray       # (B, 3) int64 origins of the tile's own active blocks
    values: np.ndarray       # (B, 4, 4, 4) float32 F-rep samples of those blocks
    vertices: np.ndarray     # (V, 3) float32, voxels from the tile's origin (brick_triangles')
    faces: np.ndarray        # (F, 3) int32, brick_triangles' winding (inward)
    fmin: float
    fmax: float
    seconds: float
    pid: int


def plan(shape, voxel_size, bounds=None, band=3, grid=True, mesh=True):
    """The run's Plan and the tiles the surface may meet.

    Parameters
    ----------
    shape : Shape
        The solid.
    voxel_size : float
        World units.
    bounds : tuple of (3,) array_like, optional
        ``(lo, hi)``, world units (as for :func:`volcsg.sample`).
    band : int
        Narrow-band half-width, voxels.
    grid, mesh : bool
        Whether the tiles return their samples, and their triangles.

    Returns
    -------
    Plan
        What every tile's task needs besides the Shape.
    (T, 3) int64 ndarray
        The tiles' origins, voxel indices (multiples of ``TILE``).

    Raises
    ------
    ParameterError, BoundsError
        Bad arguments (as for :func:`volcsg.sample`).
    """
    h, band, lo, hi = check_args("extract", shape, voxel_size, bounds, band)
    i0, i1, root, roots = domain(lo, hi, h, band)
    leaves, _ = refine(shape.program(), h, band, roots, root, i1, stop=LEAF)   # never straddle tiles
    tiles = np.unique(leaves // TILE, axis=0) * TILE if len(leaves) else np.zeros((0, 3), np.int64)
    p = Plan(h, band, tuple(int(x) for x in i0), tuple(int(x) for x in i1), int(root), bool(grid), bool(mesh))
    return p, tiles


def run_tile(shape, plan, origin):
    """One tile's task (see the module's text).

    Parameters
    ----------
    shape : Shape
        The solid.
    plan : Plan
        The run's plan (:func:`plan`).
    origin : (3,) sequence of int
        The tile's origin, voxel indices.

    Returns
    -------
    TileResult
        The tile's own active blocks and their samples, and its triangles.

    Raises
    ------
    TileError
        The task failed; the message names the tile and its world box.
    """
    try:
        return _tile(shape, plan, np.asarray(origin, dtype=np.int64))
    except TileError:
        raise
    except Exception as e:
        lo, hi = plan.box(origin)
        raise TileError(f"tile at voxel {list(map(int, origin))} (world box {np.round(lo, 6).tolist()} .. "
                        f"{np.round(hi, 6).tolist()}) failed: {type(e).__name__}: {e}") from e


def _tile(shape, plan, o):
    t0 = time.perf_counter()
    h, band = plan.voxel_size, plan.band
    i0, i1, root = np.array(plan.i0), np.array(plan.i1), plan.root
    rlo, rhi = o, o + TILE                              # inclusive: the tile and its overlap
    k0 = np.maximum((rlo - i0) // root, 0)
    k1 = np.minimum((rhi - i0) // root, (i1 - i0 - 1) // root)
    if np.any(k1 < k0):
        return _empty(plan, o, t0)
    axes = [i0[k] + root * np.arange(k0[k], k1[k] + 1) for k in range(3)]
    roots = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    shape = shape.program()                     # the field program, for intervals and values, as sample() uses
    blocks, pruned = refine(shape, h, band, roots, root, i1, region=(rlo, rhi))
    a = _proven_signs(pruned, o, np.float32(band * h))
    # active voxels: the tile's own blocks whole, the overlap's blocks only their first layer
    rel_b = blocks - o
    own = np.all(rel_b < TILE, axis=1)                      # blocks start inside [o, o + TILE]
    inner = (rel_b[own][:, None, :] + _LOCAL[None, :, :]).reshape(-1, 3)
    edge = (rel_b[~own][:, None, :] + _LOCAL[None, :, :]).reshape(-1, 3)
    rel = np.vstack([inner, edge[np.all(edge <= TILE, axis=1)]])
    vals = shape((rel + o) * h).astype(np.float32)
    check_finite(vals, (rel + o) * h)
    a[rel[:, 0], rel[:, 1], rel[:, 2]] = vals
    mine = vals[:len(inner)].reshape(-1, BLOCK, BLOCK, BLOCK)
    fmin = float(mine.min()) if len(mine) else np.inf
    fmax = float(mine.max()) if len(mine) else -np.inf
    verts, faces = np.zeros((0, 3), np.float32), np.zeros((0, 3), np.int32)
    if plan.want_mesh:
        piece = brick_triangles(a, ZERO_NUDGE * h)
        if piece is not None:
            verts, faces = piece
    keep = plan.want_grid
    return TileResult(tuple(int(x) for x in o), blocks[own] if keep else blocks[:0],
                      mine if keep else mine[:0], verts, faces, fmin, fmax,
                      time.perf_counter() - t0, os.getpid())


def _proven_signs(pruned, o, bg):
    """The tile's ``(TILE + 1)^3`` float32 samples, every voxel set to ``+-bg`` by the proven
    sign of its pruned node (they never overlap; every node is aligned to 4^3 blocks, so
    they are painted on a map of blocks); outside the domain is outside."""
    nb = TILE // BLOCK + 1
    signs = np.full((nb,) * 3, -bg, dtype=np.float32)
    for nodes, size, inside in pruned:
        k = size // BLOCK
        rel = (nodes - o) // BLOCK
        val = np.where(inside, bg, -bg).astype(np.float32)
        if k <= 2:                                      # small nodes start inside the map
            cells = (rel[:, None, :] + _cube(k)[None, :, :]).reshape(-1, 3)
            ok = np.all(cells < nb, axis=1)
            signs[cells[ok, 0], cells[ok, 1], cells[ok, 2]] = np.repeat(val, k ** 3)[ok]
            continue
        for r, v in zip(rel, val):
            s0, s1 = np.maximum(r, 0), np.minimum(r + k, nb)
            signs[s0[0]:s1[0], s0[1]:s1[1], s0[2]:s1[2]] = v
    a = np.repeat(np.repeat(np.repeat(signs, BLOCK, 0), BLOCK, 1), BLOCK, 2)[:TILE + 1, :TILE + 1, :TILE + 1]
    return np.ascontiguousarray(a)


def _empty(plan, o, t0):
    return TileResult(tuple(int(x) for x in o), np.zeros((0, 3), np.int64),
                      np.zeros((0, BLOCK, BLOCK, BLOCK), np.float32), np.zeros((0, 3), np.float32),
                      np.zeros((0, 3), np.int32), np.inf, -np.inf, time.perf_counter() - t0, os.getpid())


def _serial_map(shape, plan, tiles):
    for o in tiles:
        yield run_tile(shape, plan, o)


def extract(shape, voxel_size, bounds=None, band=3, cluster=None, grid=True, mesh=True, ply=None,
            progress=False):
    """Sample and mesh ``shape`` tile by tile.

    The grid and mesh equal those of :func:`volcsg.sample` + :func:`volcsg.mesh`
    (vertex for vertex, in the same order), whatever the order in which the tiles
    arrive.

    Parameters
    ----------
    shape : Shape
        The solid (F-rep, f > 0 inside).
    voxel_size : float
        World units.
    bounds : tuple of (3,) array_like, optional
        ``(lo, hi)``, world units; default the shape's own bounds (as for
        :func:`volcsg.sample`).
    band : int
        Narrow-band half-width, voxels (as for :func:`volcsg.sample`).
    cluster : volcsg.parallel.cluster.Cluster, optional
        Run the tiles there; default: one after another in this process.
    grid : bool
        Assemble the tiles' samples into a Grid (OpenVDB) here.
    mesh : bool
        Mesh the tiles (False: the grid only).
    ply : str or Path, optional
        Stream the mesh to this PLY file instead of returning a Mesh.
    progress : bool
        A progress bar over tiles.

    Returns
    -------
    Grid or None
        The assembled grid (``grid=True``), its ``stats`` updated with the run's.
    Mesh or None
        The mesh (``mesh=True`` and no ``ply``).
    dict
        ``tiles``, ``tile_size`` (voxels), ``seconds_plan``, ``seconds_tiles``,
        ``seconds_in_tasks``, ``processes``, ``cluster`` and, with ``ply``,
        ``shared_left`` and ``shared_peak`` (tile-face vertices of the stream).

    Raises
    ------
    ParameterError, BoundsError
        Bad arguments (as for :func:`volcsg.sample`).
    EmptyResultError
        No tile meets the surface, or every sample is on one side.
    TileError
        A tile's task failed; the message names the tile.  The PLY file is not written.
    """
    t0 = time.perf_counter()
    p, tiles = plan(shape, voxel_size, bounds, band, grid=grid, mesh=mesh or ply is not None)
    if len(tiles) == 0:
        raise EmptyResultError("the shape has no surface inside its bounds (it is empty, or fills them)")
    t1 = time.perf_counter()
    asm = _Assembler(p, grid, ply)
    results = cluster.map_tiles(shape, p, tiles) if cluster is not None else _serial_map(shape, p, tiles)
    try:
        for r in progress_bar(results, "tiles", enabled=progress, total=len(tiles)):
            asm.add(r)
        m = asm.finish_mesh()
    finally:
        asm.abort()                     # a stream not closed: a tile failed, or an interrupt
    out = asm.finish_grid()
    t2 = time.perf_counter()
    stats = {"tiles": int(len(tiles)), "tile_size": TILE, "seconds_plan": t1 - t0,
             "seconds_tiles": t2 - t1, "seconds_in_tasks": asm.busy, "processes": len(asm.workers),
             "cluster": None if cluster is None else cluster.describe(), **asm.streamed}
    if out is not None:
        out.stats.update(stats)
    return out, m, stats


class _Assembler:
    """Takes the tiles' results as they arrive (any order): their blocks into the grid,
    their triangles into the pieces of the mesh (or the PLY stream), and their value
    ranges and times."""

    def __init__(self, plan, grid, ply):
        h = plan.voxel_size
        self.plan = plan
        self.grid = vdb.new_grid(h, background=plan.band * h) if grid else None
        self.stream = PlyStream(ply, h) if ply is not None else None
        self.pieces, self.fmin, self.fmax, self.busy, self.nblocks = {}, np.inf, -np.inf, 0.0, 0
        self.workers, self.streamed = set(), {}
        self.brick = np.empty((TILE,) * 3, dtype=np.float32)
        nb = TILE // BLOCK
        self.by_block = self.brick.reshape(nb, BLOCK, nb, BLOCK, nb, BLOCK).transpose(0, 2, 4, 1, 3, 5)   # a view

    def add(self, r):
        """Take one TileResult."""
        self.fmin, self.fmax = min(self.fmin, r.fmin), max(self.fmax, r.fmax)
        self.busy += r.seconds
        self.workers.add(r.pid)
        if self.grid is not None and len(r.blocks):
            self.brick.fill(np.nan)
            a, b, c = ((r.blocks - np.asarray(r.origin)) // BLOCK).T
            self.by_block[a, b, c] = r.values
            vdb.write_block(self.grid, r.origin, self.brick)
            self.nblocks += len(r.blocks)
        if len(r.faces):
            if self.stream is not None:
                self.stream.add(r.origin, place(r.vertices, r.origin), r.faces)
            else:
                self.pieces[r.origin] = (r.vertices, r.faces)       # placed by join

    def finish_mesh(self):
        """After the last tile: the Mesh (None when streamed or not meshed); closes the stream.

        Raises EmptyResultError when every sample was on one side of the surface."""
        h = self.plan.voxel_size
        if not (self.fmin < 0 < self.fmax):
            raise EmptyResultError(f"the shape has no surface inside its bounds at voxel size {h:g}: "
                                   f"every sample is {'outside' if self.fmax <= 0 else 'inside'}")
        if self.stream is not None:
            self.streamed = {"shared_left": len(self.stream._shared), "shared_peak": self.stream.shared_peak}
            self.stream.close()
            self.stream = None
            return None
        if self.plan.want_mesh:
            pieces = self.pieces
            return Mesh(*join([(o, *pieces.pop(o)) for o in sorted(pieces)], h), copy=False)   # the serial order
        return None

    def abort(self):
        """Drop the PLY stream if it is still open (the output file is not written)."""
        if self.stream is not None:
            self.stream.abort()

    def finish_grid(self):
        """The assembled Grid, or None without one."""
        if self.grid is None:
            return None
        p, h = self.plan, self.plan.voxel_size
        vdb.finish(self.grid)
        return Grid(self.grid, h, p.band, {"voxel_size": h, "band": p.band, "block_size": BLOCK,
                                           "domain_index_box": [list(p.i0), [x - 1 for x in p.i1]],
                                           "active_blocks": self.nblocks})
