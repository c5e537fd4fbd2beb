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
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from . import vdb
from ..io.atomic import atomic_path
from ..errors import BoundsError, EmptyResultError, MemoryBudgetError, ParameterError, not_finite
from ..util import default_budget, gib, in_pieces, progress_bar
from ..shapes.base import Shape
from .octree import BLOCK, BYTES_PER_BLOCK, LEAF, active_blocks, check_args, domain


BRICK = 64          # voxels per brick edge when copying into the VDB tree


class Grid:
    """A Shape sampled on a sparse OpenVDB FloatGrid.

    Made by :func:`sample` (or :func:`volcsg.parallel.tiles.extract`) and
    :func:`load_grid`; values read through this class are F-rep (``> 0`` inside).

    Parameters
    ----------
    vdb_grid : pyopenvdb.FloatGrid
        The level-set grid.
    voxel_size : float
        Edge length of a voxel in world units.
    band : int
        Narrow-band half-width in voxels.
    stats : dict, optional
        Figures from sampling; copied.

    Attributes
    ----------
    vdb_grid : pyopenvdb.FloatGrid
        The level-set grid (OpenVDB sign, negative inside; use
        :mod:`volcsg.sampling.vdb` to read it with the F-rep sign).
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

    def __repr__(self):
        box = self.index_bbox()
        span = "empty" if box is None else f"index box {np.asarray(box[0]).tolist()}..{np.asarray(box[1]).tolist()}"
        return (f"<Grid {self.vdb_grid.name!r}: voxel size {self.voxel_size:g}, band {self.band}, "
                f"{self.active_voxels} active voxels, {span}>")

    @property
    def active_voxels(self):
        """Number of active voxels in the tree."""
        return int(self.vdb_grid.activeVoxelCount())

    def index_bbox(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Inclusive index box of the active voxels.

        Returns
        -------
        (lo, hi) : pair of (3,) ndarray of int64, or None
            Voxel indices (voxel ``ijk`` lies at world ``ijk * voxel_size``); None when the
            grid has no active voxel.
        """
        return vdb.active_bbox(self.vdb_grid)

    def values(self, ijk_lo: Sequence[int], shape: Sequence[int]) -> np.ndarray:
        """F-rep values of a box of voxels.

        Parameters
        ----------
        ijk_lo : (3,) array_like of int
            Index of the box's first voxel.
        shape : (3,) array_like of int
            Number of voxels along each axis.

        Returns
        -------
        ndarray of float32, shape ``shape``
            Values at voxels ``ijk_lo .. ijk_lo + shape - 1``; ``> 0`` inside.  Inactive
            voxels read ``+-band * voxel_size`` (the background) with the sign of the
            region they lie in.
        """
        return vdb.read_block(self.vdb_grid, ijk_lo, shape)

    def save(self, path: str | os.PathLike, name: str | None = None) -> None:
        """Write the grid to a ``.vdb`` file as a narrow-band level set (atomically:
        temporary file, then rename).

        What is written is :func:`volcsg.sampling.vdb.level_set`'s copy: the values
        divided by their (one-sided differences') gradient norm, active only within the band, so that OpenVDB's
        ``checkLevelSet`` accepts it (its gradient check can still fail at sharp concave
        edges, as it does for OpenVDB's own mesh-to-volume of the same part).  The grid
        is named ``name`` (default: the file's stem, a scene's object name) and carries
        the metadata ``volcsg_band`` (the band) and ``volcsg_sign``.

        Parameters
        ----------
        path : str or Path
            Target file; missing parent folders are created.
        name : str, optional
            The grid's name in the file.

        Notes
        -----
        Errors of the OpenVDB writer propagate as they are; nothing is left at ``path``
        then (an earlier file there is kept).
        """
        out = vdb.level_set(self.vdb_grid, str(name) if name is not None else Path(path).stem)
        with atomic_path(path) as tmp:
            vdb.save(out, tmp, {"volcsg_band": self.band, "volcsg_sign": "openvdb: negative inside"})

    def info(self) -> dict:
        """Plain figures about the grid (name, voxel size, active voxels, memory, ...).

        Returns
        -------
        dict
            See :func:`volcsg.sampling.vdb.stats`.
        """
        return vdb.stats(self.vdb_grid)


def load_grid(path: str | os.PathLike) -> Grid:
    """Read a Grid from a ``.vdb`` file written by volcsg or any OpenVDB tool.

    Parameters
    ----------
    path : str or Path
        A ``.vdb`` file; its first FloatGrid is read.

    Returns
    -------
    Grid
        Its voxel size from the grid's transform, its band from the ``volcsg_band``
        metadata (3 when absent) and ``stats = {"source": path}``.

    Raises
    ------
    MeshFileError
        If the file is missing, unreadable, or holds no float grid.
    """
    g = vdb.load(path)
    band = g.metadata.get("volcsg_band", 3)
    return Grid(g, vdb.voxel_size(g), band, {"source": str(Path(path))})


def sample(shape: Shape, voxel_size: float, bounds: Sequence[ArrayLike] | None = None, band: int = 3,
           memory_budget: int | None = None, progress: bool = False) -> Grid:
    """Sample ``shape`` on a sparse narrow-band OpenVDB grid.

    Only the ``4^3`` blocks that the octree cannot prove to lie farther than ``band``
    voxels from the surface are evaluated; their values are exact (not clamped).
    Voxel ``ijk`` lies at world ``ijk * voxel_size``.

    Parameters
    ----------
    shape : Shape
        The F-rep solid (``f > 0`` inside).
    voxel_size : float
        Voxel edge length in world units.
    bounds : pair of (3,) array_like, optional
        World box to sample; default the shape's own (an unbounded shape needs it).  A
        box smaller than the shape's own is a window: the solid is cut open at its edge.
    band : int
        Half-width of the narrow band in voxels (>= 1).
    memory_budget : int, optional
        Bytes the grid may use; default half of physical memory.
    progress : bool
        Show a progress bar for runs longer than a second.

    Returns
    -------
    Grid
        With ``stats`` holding ``voxel_size``, ``band``, ``block_size``,
        ``domain_index_box``, ``active_blocks``, ``domain_blocks``, ``active_leaves``,
        ``evaluated_points``, ``dense_points``, ``seconds_blocks``,
        ``seconds_sampling`` and ``compiled`` (whether the shape's field program is
        opcodes throughout, sampled by the numba walk; False where it holds an extern,
        sampled level by level); for such a walk also ``tape_lengths``: per octree
        level, the node edge in voxels, the nodes whose interval held 0 and the mean
        length of the tape they hand their children.

    Raises
    ------
    ParameterError
        If ``shape`` is not a Shape, ``voxel_size`` is not a finite positive number,
        ``band`` is not a whole number >= 1, or ``bounds`` is not a finite pair of
        3-vectors with ``lo < hi``.
    BoundsError
        If ``bounds`` is None and the shape is unbounded.
    BoundsError
        If the sampled box holds the shape's own bounds and the shape is inside on its
        edge: the shape reaches past the bounds it claims (a formula positive outside
        the bounds it was given, a gyroid); the point is named.
    MemoryBudgetError
        If the active blocks (predicted during refinement, or counted after it) would
        need more than ``memory_budget`` bytes; raised before voxel data is allocated.
    EmptyResultError
        If no block may hold the surface, or no evaluated sample changes sign (the
        shape is empty in, or fills, the bounds at this voxel size).
    """
    h, band, lo, hi = check_args("sample", shape, voxel_size, bounds, band)
    own_lo, own_hi = shape.bounds
    claimed = bool(np.all(own_lo >= lo) and np.all(own_hi <= hi))    # no window into the shape
    budget = default_budget() if memory_budget is None else int(memory_budget)
    t0 = time.perf_counter()
    program = shape = shape.program()
    values, tapes = None, None
    if program.arithmetic:              # the octree walk with shortened tapes, in numba
        blocks, values, (i0, i1), tapes = program_blocks(program, h, lo, hi, band, budget)
    else:                               # level by level: the externs' nodes are numpy
        blocks, (i0, i1) = active_blocks(program, h, lo, hi, band, budget)
    need = len(blocks) * BYTES_PER_BLOCK
    if need > budget:
        raise MemoryBudgetError(f"sampling at voxel size {h:g} needs about {gib(need)} "
                                f"({len(blocks)} active blocks), over the budget of {gib(budget)}; "
                                "use a larger voxel size")
    if len(blocks) == 0:
        raise EmptyResultError("the shape has no surface inside its bounds (it is empty, or fills them)"
                               + _thin(lo, hi, h))
    t1 = time.perf_counter()

    grid = vdb.new_grid(h, background=band * h)
    try:
        blocks = _write_blocks(grid, shape, blocks, (i0, i1), h, progress, values, claimed)
    except EmptyResultError as e:
        raise EmptyResultError(f"{e}{_thin(lo, hi, h)}") from None
    vdb.finish(grid)
    t2 = time.perf_counter()
    stats = {
        "voxel_size": h,
        "band": band,
        "block_size": BLOCK,
        "domain_index_box": [i0.tolist(), (i1 - 1).tolist()],
        "active_blocks": int(len(blocks)),
        "domain_blocks": int(np.prod((i1 - i0) // BLOCK)),
        "active_leaves": _distinct(blocks // LEAF),
        "evaluated_points": int(len(blocks) * BLOCK ** 3),
        "dense_points": int(np.prod(i1 - i0)),
        "seconds_blocks": t1 - t0,
        "seconds_sampling": t2 - t1,
        "compiled": program.arithmetic,
    }
    if tapes is not None:
        stats["tape_lengths"] = tapes
    return Grid(grid, h, band, stats)


def _thin(lo, hi, h):
    """A hint for an empty result: the bounds are narrower than a voxel along some axis
    (an elevation map 1e-300 wide is not empty, only far finer than the lattice)."""
    width = np.asarray(hi, dtype=np.float64) - np.asarray(lo, dtype=np.float64)
    axis = int(np.argmin(width))
    if width[axis] >= h:
        return ""
    return (f" (its bounds are {width[axis]:.3g} wide along {'xyz'[axis]}, less than one voxel of {h:g}: "
            "sample it finer)")


def _distinct(cells):
    """How many distinct rows ``cells (N, 3)`` of int holds: one int64 key per row and a
    1-D unique (``np.unique(axis=0)`` sorts structured rows: 0.12 s against 0.003 for
    the molar's 207k blocks at 1/512).  Spans fit: at most 8192 voxels per axis."""
    if len(cells) == 0:
        return 0
    c = cells - cells.min(axis=0)
    span = c.max(axis=0) + 1
    return int(len(np.unique((c[:, 0] * span[1] + c[:, 1]) * span[2] + c[:, 2])))


def check_finite(vals, pts):
    """Raise a ParameterError when the shape evaluated to NaN or infinity, naming the
    first such point and the likely causes (:func:`volcsg.errors.not_finite`)."""
    bad = ~np.isfinite(vals.reshape(-1))
    if bad.any():
        raise ParameterError(f"the shape {not_finite(vals.reshape(-1)[bad][0], pts[int(np.argmax(bad))])}")


def _check_edges(blocks, vals, box, h):
    """Raise BoundsError where a sample on the outer face of the domain ``box = (i0, i1)``
    is inside: the shape reaches past the bounds it was sampled in (a formula positive
    outside the bounds it was given, an unbounded field such as a gyroid), and its mesh
    would be cut open there."""
    i0, i1 = box
    v = np.asarray(vals).reshape(len(blocks), BLOCK, BLOCK, BLOCK)
    for axis in range(3):
        for face, at in ((0, i0[axis]), (BLOCK - 1, i1[axis] - 1)):
            on = blocks[:, axis] + face == at
            if not on.any():
                continue
            layer = np.take(v[on], face, axis=axis + 1)
            if (layer > 0).any():
                b, *rest = np.argwhere(layer > 0)[0]
                ijk = list(rest)
                ijk.insert(axis, face)
                p = (blocks[on][b] + ijk) * h
                raise BoundsError(f"the shape is inside at {np.round(p, 6).tolist()}, on the edge of the box it "
                                  f"is sampled in ({np.round(i0 * h, 6).tolist()} .. "
                                  f"{np.round((i1 - 1) * h, 6).tolist()}): it reaches past its bounds (a formula "
                                  "positive outside the bounds it was given, or an unbounded field such as a "
                                  "gyroid: intersect it with a box)")


def program_blocks(program, h, lo, hi, band, budget):
    """The active blocks of a :class:`~volcsg.shapes.program.Program` and their values,
    by one octree walk in which each node hands its children the tape its interval
    shortened (:func:`volcsg.shapes.ops_kernel.count_blocks` then ``fill_blocks``).

    The blocks are those :func:`~.octree.active_blocks` keeps with the program's
    interval (the same proof, node by node); the values are the program's, each block
    evaluated with its own shortened tape.  Returns ``blocks (B, 3)``, ``values (B, 64)``,
    ``(i0, i1)`` and the tape lengths per level (see :func:`sample`).

    The walk runs in pieces of roots of about :data:`volcsg.util.PIECE_SECONDS` each, so that a
    Ctrl-C or SIGTERM is answered between two pieces; a large domain is first counted
    at four times the voxel size, and a count that would need more than ``budget`` is
    refused from that estimate (then from the running count) before the long part.

    Raises MemoryBudgetError, counted before the values are allocated."""
    from ..shapes.ops_kernel import fill_blocks, workers
    i0, i1, size, roots = domain(lo, hi, h, band)
    tape = program.tape
    per_block = BYTES_PER_BLOCK + BLOCK ** 3 * 8
    if np.prod((i1 - i0).astype(float)) > COARSE_ESTIMATE_VOXELS:
        _refuse_by_estimate(program, h, lo, hi, band, budget, per_block)
    nw = workers(len(roots))

    def within_budget(so_far):
        if so_far * per_block > budget:
            _over_budget(h, so_far * per_block, so_far, budget, "at least ")
    found = _count_roots(tape, roots, size, i1, h, band, within_budget)
    total = int(found.sum())
    start = np.concatenate([[0], np.cumsum(found)[:-1]]).astype(np.int64)
    blocks = np.empty((total, 3), dtype=np.int64)
    values = np.empty((total, BLOCK ** 3))
    depth = int(np.log2(size // BLOCK)) + 1
    counts = np.zeros((len(roots), 2 * depth), dtype=np.int64)

    def fill(s, e):
        first = start[s]
        with np.errstate(all="ignore"):
            fill_blocks(tape.ssa, tape.imm, roots[s:e], size, BLOCK, i1, h, band * h, start[s:e] - first,
                        blocks[first:], values[first:], counts[s:e], nw)
    in_pieces(len(roots), nw, fill)
    c = counts.sum(axis=0)
    levels = [{"edge": int(size >> d), "nodes": int(c[depth + d]),
               "mean_tape": round(float(c[d] / c[depth + d]), 1) if c[depth + d] else 0.0}
              for d in range(depth)]
    return blocks, values, (i0, i1), {"full": len(tape), "levels": levels}


COARSE_ESTIMATE_VOXELS = 1024 ** 3  # domains above this are estimated at 4h first


def estimated_blocks(shape, voxel_size, bounds=None, band=3):
    """About how many active blocks :func:`sample` will find, from a count at 4x the
    voxel size (64x fewer voxels, the same band in voxels: a surface's blocks grow as
    4^2), for a field program whose domain is over :data:`COARSE_ESTIMATE_VOXELS`;
    None for a smaller domain or a program with an extern (then nothing is counted)."""
    h, band, lo, hi = check_args("sample", shape, voxel_size, bounds, band)
    i0, i1, _, _ = domain(lo, hi, h, band)
    if np.prod((i1 - i0).astype(float)) <= COARSE_ESTIMATE_VOXELS:
        return None
    program = shape.program()
    return program_blocks_count(program, 4 * h, lo, hi, band) * 16 if program.arithmetic else None


def _refuse_by_estimate(program, h, lo, hi, band, budget, per_block):
    """Refuse when :func:`estimated_blocks` needs over 1.5x ``budget``."""
    estimate = program_blocks_count(program, 4 * h, lo, hi, band) * 16
    if estimate * per_block > 1.5 * budget:
        _over_budget(h, estimate * per_block, estimate, budget, "an estimated ")


def program_blocks_count(program, h, lo, hi, band):
    """The number of active blocks of ``program`` at voxel size ``h`` (the walk's count
    only, in pieces)."""
    _, i1, size, roots = domain(lo, hi, h, band)
    return int(_count_roots(program.tape, roots, size, i1, h, band).sum())


def _count_roots(tape, roots, size, i1, h, band, each=None):
    """The active blocks under each root (``count_blocks``), in pieces; ``each(so_far)``
    is called after every piece with the count so far (a budget check may raise)."""
    from ..shapes.ops_kernel import count_blocks, workers
    found = np.zeros(len(roots), dtype=np.int64)
    nw = workers(len(roots))

    def count(s, e):
        with np.errstate(all="ignore"):
            count_blocks(tape.ssa, tape.imm, roots[s:e], size, BLOCK, i1, h, band * h, found[s:e], nw)
        if each is not None:
            each(int(found[:e].sum()))
    in_pieces(len(roots), nw, count)
    return found


def _over_budget(h, need, blocks, budget, how="about "):
    raise MemoryBudgetError(f"sampling at voxel size {h:g} needs {how}{gib(need)} "
                            f"({blocks} active blocks), over the budget of {gib(budget)}; "
                            "use a larger voxel size")


def _write_blocks(grid, shape, blocks, box, h, progress, values=None, claimed=False):
    """Evaluate ``shape`` on every voxel of ``blocks`` (origins ``(B, 3)``), brick by brick,
    and write the values into ``grid``; returns the blocks in the order written.
    ``values (B, BLOCK^3)``, where given, are the blocks' values already; ``box`` is the
    domain's index range ``(i0, i1)``; ``claimed``: it holds the shape's own bounds
    (not a window into the shape), which the shape must then keep.

    Raises EmptyResultError when no sample changes sign, BoundsError when ``claimed``
    and the shape is inside on the domain's edge (it reaches past its own bounds)."""
    from ._leaves import block_points, place_blocks     # loads numba: only when sampling
    i0, i1 = box

    brick_of = (blocks - i0) // BRICK
    order = np.lexsort(brick_of.T[::-1])
    blocks, brick_of = blocks[order], brick_of[order]
    if values is not None:
        values = values[order]
    starts = np.flatnonzero(np.r_[True, np.any(np.diff(brick_of, axis=0) != 0, axis=1)])
    ends = np.r_[starts[1:], len(blocks)]
    block = np.empty((BRICK,) * 3, dtype=np.float32)
    fmin, fmax = np.inf, -np.inf
    for s, e in progress_bar(list(zip(starts, ends)), "sampling", enabled=progress):
        group = np.ascontiguousarray(blocks[s:e])
        origin = i0 + brick_of[s] * BRICK
        if values is None:
            pts = np.empty((len(group) * BLOCK ** 3, 3))
            block_points(group, BLOCK, float(h), pts)        # (block origin + voxel) * h
            vals = shape(pts)
        else:                                                # the program walk's own values
            vals = values[s:e].reshape(-1)
        bad, lo, hi = place_blocks(vals, group, origin, BLOCK, block)   # as float32, NaN elsewhere
        if bad >= 0:
            b, k = divmod(int(bad), BLOCK ** 3)              # the bad sample's point, for the message
            i, j, l = k // BLOCK ** 2, (k // BLOCK) % BLOCK, k % BLOCK
            at = ((group[b] + (i, j, l)) * h).reshape(1, 3)
            with np.errstate(over="ignore"):
                check_finite(np.float32(vals[bad:bad + 1]), at)
        if claimed and hi > 0:
            _check_edges(group, vals, box, h)
        fmin, fmax = min(fmin, float(lo)), max(fmax, float(hi))
        vdb.write_block(grid, origin, block)
    if not (fmin < 0 < fmax):
        raise EmptyResultError("the shape has no surface inside its bounds at voxel size "
                               f"{h:g}: every sample is {'outside' if fmax <= 0 else 'inside'}")
    return blocks
