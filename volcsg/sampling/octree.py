"""The octree proof behind sampling: which blocks the surface may reach.

The sampled domain is cut into root nodes; a node survives while the shape's proven
interval over its box (grown by ``band`` voxels) contains zero, and is split until it
is a ``BLOCK^3`` block.  A block is skipped only on that proof, never on a guess
(an RBF field or a blend is not a distance field).  Used by :func:`volcsg.sample`
and by the tiles of :mod:`volcsg.parallel.tiles`.
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import BoundsError, MemoryBudgetError, ParameterError
from ..shapes.base import Shape, positive
from ..util import gib

LEAF = 8            # voxels per leaf edge (OpenVDB's leaf size); the domain aligns to it
BLOCK = 4           # voxels per edge of the finest proven block: what is evaluated
BYTES_PER_BLOCK = BLOCK ** 3 * 4 + 100   # float32 voxels + masks and tree overhead
MAX_ROOT_NODES = 4096
INTERVAL_BATCH = 1 << 16   # boxes per interval call (a box's bound never depends on the others)


def check_bounds(shape, bounds):
    """The world box to sample: ``bounds`` checked, or the shape's own.

    Parameters
    ----------
    shape : Shape
    bounds : pair of (3,) array_like of float, or None
        ``(lo, hi)``; None takes ``shape.bounds``.

    Returns
    -------
    lo, hi : (3,) ndarray of float64

    Raises
    ------
    BoundsError
        If ``bounds`` is None and the shape is unbounded.
    ParameterError
        If ``bounds`` is not a pair of 3-vectors, is not finite, or has ``lo >= hi`` on
        an axis.
    """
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


MAX_VOXEL_INDEX = 2 ** 30       # voxel coordinates either way (OpenVDB's are int32; room for the padding)


def check_args(caller, shape, voxel_size, bounds, band):
    """Checked ``(voxel_size, band, lo, hi)`` for sampling ``shape``, or ParameterError.

    Parameters
    ----------
    caller : str
        Name of the calling function, for the error message.
    shape : Shape
    voxel_size : float
        Voxel edge length, world units.
    bounds : pair of (3,) array_like of float, or None
        See :func:`check_bounds`.
    band : int
        Narrow-band half-width in voxels.

    Returns
    -------
    voxel_size : float
    band : int
    lo, hi : (3,) ndarray of float64

    Raises
    ------
    ParameterError
        If ``shape`` is not a Shape, ``voxel_size`` is not a finite positive number,
        ``band`` is not a whole number >= 1 (bools refused), or ``bounds`` is invalid.
    BoundsError
        If ``bounds`` is None and the shape is unbounded.
    """
    if not isinstance(shape, Shape):
        raise ParameterError(f"{caller}() takes a Shape, got {type(shape).__name__}")
    h = positive(voxel_size, "voxel_size")
    from .vdb import check_voxel_size
    check_voxel_size(h)
    if isinstance(band, bool) or not isinstance(band, (int, np.integer)) or band < 1:
        raise ParameterError(f"band must be a whole number of voxels >= 1, got {band!r}")
    lo, hi = check_bounds(shape, bounds)
    reach = float(np.max(np.abs(np.concatenate([lo, hi]))))
    n = reach / h
    if n > MAX_VOXEL_INDEX:
        voxels = f"{n:.3g} voxels" if math.isfinite(n) else "more voxels than a float holds"
        raise ParameterError(
            f"the shape's bounds reach {reach:.3g}, {voxels} of {h:g} from the origin; OpenVDB's "
            f"voxel coordinates are 32-bit (at most {MAX_VOXEL_INDEX:.3g} voxels either way): move the object "
            f"nearer the origin or sample it coarser")
    return h, int(band), lo, hi


def _children(origins, size):
    half = size // 2
    off = np.array([[(i >> 2) & 1, (i >> 1) & 1, i & 1] for i in range(8)], dtype=np.int64) * half
    return (origins[:, None, :] + off[None, :, :]).reshape(-1, 3)


def domain(lo, hi, voxel_size, band):
    """The sampled index range around a world box, and the octree's root nodes.

    Parameters
    ----------
    lo, hi : (3,) ndarray of float
        World box, world units.
    voxel_size : float
        Voxel edge length, world units.
    band : int
        Narrow-band half-width in voxels.

    Returns
    -------
    i0, i1 : (3,) ndarray of int64
        Half-open index range ``[i0, i1)``: ``floor(lo / h) - band - 1`` rounded down
        and ``ceil(hi / h) + band + 2`` rounded up to multiples of ``LEAF`` (8).
    size : int
        Edge of a root node in voxels: ``LEAF`` doubled until at most
        ``MAX_ROOT_NODES`` roots cover the range.
    roots : (R, 3) ndarray of int64
        Origins of the root nodes, from ``i0`` in steps of ``size`` (the last ones may
        reach past ``i1``).
    """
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
    """Octree refinement on proven intervals.

    From ``nodes`` of edge ``size`` down to edge ``stop``: a node survives while the
    shape's interval over its box grown by ``band`` voxels contains zero; survivors
    are split into 8 children (those with an origin at or past ``i1`` on any axis are
    dropped) and the edge halves.

    Parameters
    ----------
    shape : Shape
    voxel_size : float
        Voxel edge length, world units.
    band : int
        Narrow-band half-width in voxels.
    nodes : (N, 3) ndarray of int64
        Origins of the starting nodes (voxel indices).
    size : int
        Their edge in voxels (a power of two times ``stop``).
    i1 : (3,) ndarray of int64
        Exclusive upper end of the index domain.
    stop : int
        Edge at which refinement stops (``BLOCK``, 4, by default).
    region : pair of (3,) array_like of int, optional
        Inclusive index box ``(lo, hi)``: only nodes meeting it are followed.
    memory_budget : int, optional
        Bytes; before each split the number of ``BLOCK^3`` blocks is predicted
        (surviving nodes times 4 per remaining halving) and checked against it.

    Returns
    -------
    nodes : (K, 3) ndarray of int64
        Origins of the surviving nodes of edge ``stop`` (or of the last edge reached).
    pruned : list of (origins (P, 3) int64, size int, inside (P,) bool)
        Only when ``region`` is given (else empty): the nodes dropped at each level,
        with ``inside`` True where the interval proved ``f > 0`` (else ``f < 0``).

    Raises
    ------
    MemoryBudgetError
        If the predicted block count times ``BYTES_PER_BLOCK`` exceeds
        ``memory_budget``.

    Notes
    -----
    A node with origin ``o`` covers voxels ``o .. o + size - 1``; its interval box is
    ``[o h - band h, (o + size - 1) h + band h]`` (``h`` the voxel size), so a block is
    dropped only when no sample of it, nor any point within ``band`` voxels, can be on
    the surface.  Intervals are asked ``INTERVAL_BATCH`` boxes at a time.
    """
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
            keep[s:s + INTERVAL_BATCH] = ~((flo > 0) | (fhi < 0))     # a NaN bound proves nothing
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
                    f"sampling at voxel size {h:g} would need about {gib(predicted * BYTES_PER_BLOCK)} "
                    f"({predicted} active blocks predicted), over the budget of {gib(memory_budget)}; "
                    "use a larger voxel size")
        nodes = _children(nodes, size)
        nodes = nodes[np.all(nodes < i1, axis=1)]
        size //= 2


def active_blocks(shape, voxel_size, lo, hi, band, memory_budget):
    """The ``BLOCK^3`` blocks that the surface may reach within ``band`` voxels.

    Found by octree refinement (:func:`refine`) from the root nodes of :func:`domain`.

    Parameters
    ----------
    shape : Shape
    voxel_size : float
        Voxel edge length, world units.
    lo, hi : (3,) ndarray of float
        World box to sample.
    band : int
        Narrow-band half-width in voxels.
    memory_budget : int or None
        Bytes allowed for the predicted blocks; None skips the check.

    Returns
    -------
    blocks : (B, 3) ndarray of int64
        Origins (voxel indices) of the active blocks.
    (i0, i1) : pair of (3,) ndarray of int64
        Half-open index range of the sampled domain, aligned to OpenVDB leaves (8).

    Raises
    ------
    MemoryBudgetError
        If the predicted block count exceeds ``memory_budget``.
    """
    i0, i1, size, roots = domain(lo, hi, voxel_size, band)
    blocks, _ = refine(shape, voxel_size, band, roots, size, i1, memory_budget=memory_budget)
    return blocks, (i0, i1)
