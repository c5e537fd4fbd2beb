"""Sampling a Shape onto a sparse OpenVDB grid: the one way to sample a Shape.

``sample(shape, voxel_size, bounds=None, band=3)`` evaluates the shape only in the
4^3 blocks (inside OpenVDB's 8^3 leaves) that the surface may pass within ``band``
voxels of.  Blocks are found by octree refinement: a node is kept only while the shape's proven interval
over the node's box (grown by ``band`` voxels) contains zero, so a block is skipped
only on a proof, and everywhere else the stored values are exact (not clamped; the
field need not be a distance).  Voxel ``ijk`` lies at world ``ijk * voxel_size``.

Memory is estimated from the active-block count before voxel data is allocated; a
run over ``memory_budget`` (default: half of RAM) raises MemoryBudgetError.
"""
from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np

from . import vdb
from .errors import BoundsError, EmptyResultError, MemoryBudgetError, ParameterError
from .progress import progress_bar
from .shapes.base import Shape, positive

LEAF = 8            # voxels per leaf edge (OpenVDB's leaf size); the domain aligns to it
BLOCK = 4           # voxels per edge of the finest proven block: what is evaluated
BRICK = 64          # voxels per brick edge when copying into the VDB tree
BYTES_PER_BLOCK = BLOCK ** 3 * 4 + 100   # float32 voxels + masks and tree overhead
MAX_ROOT_NODES = 4096
INTERVAL_BATCH = 1 << 16   # boxes per interval call (a box's bound never depends on the others)


def default_budget():
    """Half of this machine's physical memory, in bytes."""
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") // 2


def _gib(n):
    return f"{n / 2 ** 30:.2f} GiB"


class Grid:
    """A Shape sampled on a sparse OpenVDB FloatGrid.

    Attributes
    ----------
    vdb_grid : pyopenvdb.FloatGrid
        The level-set grid (OpenVDB sign inside; use :mod:`volcsg.vdb` to read it).
    voxel_size : float
        Edge length of a voxel in world units.
    band : int
        Every voxel within ``band`` voxels of the surface is active and exact.
    stats : dict
        Figures from sampling (blocks evaluated, skipped, seconds, ...).
    """

    def __init__(self, vdb_grid, voxel_size, band, stats=None):
        self.vdb_grid = vdb_grid
        self.voxel_size = float(voxel_size)
        self.band = int(band)
        self.stats = dict(stats or {})

    @property
    def active_voxels(self):
        return int(self.vdb_grid.activeVoxelCount())

    def index_bbox(self):
        """Inclusive index box of the active voxels ``(lo (3,), hi (3,))``."""
        return vdb.active_bbox(self.vdb_grid)

    def values(self, ijk_lo, shape):
        """F-rep values of the voxel block starting at ``ijk_lo`` of ``shape`` (float32)."""
        return vdb.read_block(self.vdb_grid, ijk_lo, shape)

    def save(self, path):
        """Write the grid to a ``.vdb`` file (atomically: temporary file, then rename)."""
        from .exchange import atomic_path
        with atomic_path(path) as tmp:
            vdb.save(self.vdb_grid, tmp, {"volcsg_band": self.band,
                                          "volcsg_sign": "openvdb: negative inside"})

    def info(self):
        return vdb.stats(self.vdb_grid)


def load_grid(path):
    """Read a Grid from a ``.vdb`` file written by volcsg or any OpenVDB tool."""
    g = vdb.load(path)
    band = g.metadata.get("volcsg_band", 3)
    return Grid(g, vdb.voxel_size(g), band, {"source": str(Path(path))})


def _check_bounds(shape, bounds):
    if bounds is None:
        lo, hi = shape.bounds
        if not shape.bounded:
            raise BoundsError(f"the shape is unbounded (bounds {lo.tolist()} .. {hi.tolist()}); "
                              "give bounds=(lo, hi)")
    else:
        try:
            lo, hi = (np.asarray(b, dtype=np.float64).reshape(3) for b in bounds)
        except (TypeError, ValueError):
            raise ParameterError(f"bounds must be a pair (lo, hi) of 3-vectors, got {bounds!r}") from None
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))) or np.any(lo >= hi):
            raise ParameterError(f"bounds must be finite with lo < hi, got {bounds!r}")
    return lo, hi


def check_args(caller, shape, voxel_size, bounds, band):
    """Checked ``(voxel_size, band, lo, hi)`` for sampling ``shape``, or ParameterError."""
    if not isinstance(shape, Shape):
        raise ParameterError(f"{caller}() takes a Shape, got {type(shape).__name__}")
    h = positive(voxel_size, "voxel_size")
    if isinstance(band, bool) or not isinstance(band, (int, np.integer)) or band < 1:
        raise ParameterError(f"band must be a whole number of voxels >= 1, got {band!r}")
    lo, hi = _check_bounds(shape, bounds)
    return h, int(band), lo, hi


def _children(origins, size):
    half = size // 2
    off = np.array([[(i >> 2) & 1, (i >> 1) & 1, i & 1] for i in range(8)], dtype=np.int64) * half
    return (origins[:, None, :] + off[None, :, :]).reshape(-1, 3)


def domain(lo, hi, voxel_size, band):
    """The sampled index range ``(i0, i1)`` (aligned to OpenVDB leaves) around the world
    box ``[lo, hi]``, the octree's root node size and the root nodes' origins."""
    h = voxel_size
    i0 = (np.floor(lo / h).astype(np.int64) - band - 1) // LEAF * LEAF
    i1 = -((-(np.ceil(hi / h).astype(np.int64) + band + 2)) // LEAF) * LEAF
    dims = i1 - i0
    size = LEAF
    while np.prod(-(-dims // size)) > MAX_ROOT_NODES:
        size *= 2
    axes = [np.arange(i0[k], i1[k], size) for k in range(3)]
    roots = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return i0, i1, size, roots


def refine(shape, voxel_size, band, nodes, size, i1, stop=BLOCK, region=None, memory_budget=None):
    """Octree refinement on proven intervals, from ``nodes`` of edge ``size`` down to
    edge ``stop``: a node survives while the shape's interval over its box grown by
    ``band`` voxels contains zero.  Returns the surviving origins ``(N, 3)`` and, when
    ``region = (lo, hi)`` (inclusive index box) is given, only nodes meeting the region
    are followed and the pruned ones come back as ``[(origins, size, inside)]`` (their
    sign is proven: ``inside`` where the interval is positive)."""
    h = voxel_size
    margin = band * h
    pruned = []
    if region is not None:
        rlo, rhi = (np.asarray(r, dtype=np.int64) for r in region)
    while True:
        if region is not None:
            meet = np.all((nodes <= rhi) & (nodes + size - 1 >= rlo), axis=1)
            nodes = nodes[meet]
        if len(nodes) == 0:
            return nodes, pruned
        keep = np.empty(len(nodes), dtype=bool)
        inside = np.empty(len(nodes), dtype=bool)
        for s in range(0, len(nodes), INTERVAL_BATCH):   # bounded temporaries at any size
            part = nodes[s:s + INTERVAL_BATCH]
            flo, fhi = shape.interval(part * h - margin, (part + size - 1) * h + margin)
            keep[s:s + INTERVAL_BATCH] = (flo <= 0) & (fhi >= 0)
            inside[s:s + INTERVAL_BATCH] = flo > 0
        if region is not None:
            pruned.append((nodes[~keep], size, inside[~keep]))
        nodes = nodes[keep]
        if size <= stop:
            return nodes, pruned
        if memory_budget is not None:
            # estimate: surface blocks grow ~4x per halving; stop before allocating too much
            levels = int(np.log2(size // BLOCK))
            predicted = len(nodes) * 4 ** levels
            if predicted * BYTES_PER_BLOCK > memory_budget:
                raise MemoryBudgetError(
                    f"sampling at voxel size {h:g} would need about {_gib(predicted * BYTES_PER_BLOCK)} "
                    f"({predicted} active blocks predicted), over the budget of {_gib(memory_budget)}; "
                    "use a larger voxel size")
        nodes = _children(nodes, size)
        nodes = nodes[np.all(nodes < i1, axis=1)]
        size //= 2


def active_blocks(shape, voxel_size, lo, hi, band, memory_budget):
    """Origins ``(B, 3) int64`` of the ``BLOCK^3`` blocks that the surface may reach
    within ``band`` voxels, and the index range ``(i0, i1)`` of the sampled domain
    (aligned to OpenVDB blocks).  Found by octree refinement on proven intervals."""
    i0, i1, size, roots = domain(lo, hi, voxel_size, band)
    blocks, _ = refine(shape, voxel_size, band, roots, size, i1, memory_budget=memory_budget)
    return blocks, (i0, i1)


def sample(shape, voxel_size, bounds=None, band=3, memory_budget=None, progress=False):
    """Sample ``shape`` on a sparse narrow-band OpenVDB grid.

    Parameters
    ----------
    shape : Shape
        The F-rep solid (``f > 0`` inside).
    voxel_size : float
        Voxel edge length in world units.
    bounds : pair of (3,) array_like, optional
        World box to sample; default the shape's own (an unbounded shape needs it).
    band : int
        Half-width of the narrow band in voxels (>= 1).
    memory_budget : int, optional
        Bytes the grid may use; default half of physical memory.
    progress : bool
        Show a progress bar for runs longer than a second.

    Returns
    -------
    Grid

    Raises
    ------
    ParameterError, BoundsError, MemoryBudgetError, EmptyResultError
    """
    h, band, lo, hi = check_args("sample", shape, voxel_size, bounds, band)
    budget = default_budget() if memory_budget is None else int(memory_budget)
    t0 = time.perf_counter()
    blocks, (i0, i1) = active_blocks(shape, h, lo, hi, band, budget)
    need = len(blocks) * BYTES_PER_BLOCK
    if need > budget:
        raise MemoryBudgetError(f"sampling at voxel size {h:g} needs about {_gib(need)} "
                                f"({len(blocks)} active blocks), over the budget of {_gib(budget)}; "
                                "use a larger voxel size")
    if len(blocks) == 0:
        raise EmptyResultError("the shape has no surface inside its bounds (it is empty, or fills them)")
    t1 = time.perf_counter()

    grid = vdb.new_grid(h, background=band * h)
    local = np.stack(np.meshgrid(*(np.arange(BLOCK),) * 3, indexing="ij"), axis=-1).reshape(-1, 3)
    brick_of = (blocks - i0) // BRICK
    order = np.lexsort(brick_of.T[::-1])
    blocks, brick_of = blocks[order], brick_of[order]
    starts = np.flatnonzero(np.r_[True, np.any(np.diff(brick_of, axis=0) != 0, axis=1)])
    ends = np.r_[starts[1:], len(blocks)]
    block = np.empty((BRICK,) * 3, dtype=np.float32)
    fmin, fmax = np.inf, -np.inf
    for s, e in progress_bar(list(zip(starts, ends)), "sampling", enabled=progress):
        group = blocks[s:e]
        origin = i0 + brick_of[s] * BRICK
        pts = ((group[:, None, :] + local[None, :, :]).reshape(-1, 3)) * h
        vals = shape(pts).astype(np.float32).reshape(len(group), BLOCK, BLOCK, BLOCK)
        fmin, fmax = min(fmin, float(vals.min())), max(fmax, float(vals.max()))
        block.fill(np.nan)
        rel = group - origin
        for (a, b, c), v in zip(rel, vals):
            block[a:a + BLOCK, b:b + BLOCK, c:c + BLOCK] = v
        vdb.write_block(grid, origin, block)
    if not (fmin < 0 < fmax):
        raise EmptyResultError("the shape has no surface inside its bounds at voxel size "
                               f"{h:g}: every sample is {'outside' if fmax <= 0 else 'inside'}")
    vdb.finish(grid)
    t2 = time.perf_counter()
    stats = {
        "voxel_size": h,
        "band": band,
        "block_size": BLOCK,
        "domain_index_box": [i0.tolist(), (i1 - 1).tolist()],
        "active_blocks": int(len(blocks)),
        "domain_blocks": int(np.prod((i1 - i0) // BLOCK)),
        "active_leaves": int(len(np.unique(blocks // LEAF, axis=0))),
        "evaluated_points": int(len(blocks) * BLOCK ** 3),
        "dense_points": int(np.prod(i1 - i0)),
        "seconds_blocks": t1 - t0,
        "seconds_sampling": t2 - t1,
    }
    return Grid(grid, h, band, stats)
