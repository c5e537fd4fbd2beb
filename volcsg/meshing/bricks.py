"""Marching cubes in bricks and the weld that joins them.

The grid is cut into bricks of ``MC_BRICK`` cells on the lattice of multiples of
``MC_BRICK`` (the same cut for the serial mesher and the tiles of
:mod:`volcsg.parallel.tiles`).  Vertices on brick faces come out bit-identical from
both sides (same samples, same local coordinates along the face), so welding by exact
position closes every seam; ``join`` returns the same arrays however the bricks were
computed.
"""
from __future__ import annotations

import numpy as np

from ..errors import EmptyResultError

MC_BRICK = 128                # cells per brick edge
ZERO_NUDGE = 1e-3             # in voxels: |f| below this is moved to +-this


def weld(vertices, faces):
    """Merge vertices at exactly the same position; drop faces that collapse.

    Parameters
    ----------
    vertices : (V, 3) ndarray of float
    faces : (F, 3) ndarray of int

    Returns
    -------
    vertices : (V', 3) ndarray
        The distinct positions, sorted lexicographically (``np.unique``).
    faces : (F', 3) ndarray of int
        Re-indexed faces, without those that have two equal corners after merging.
    """
    uniq, inverse = np.unique(vertices, axis=0, return_inverse=True)
    f = inverse.reshape(-1)[faces]
    good = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    return uniq, f[good]


def brick_triangles(a, eps, negate=False):
    """Marching cubes (:mod:`volcsg.meshing.cubes`) of one brick of F-rep samples.

    ``a`` is nudged in place (``|a| < eps`` moves to ``+-eps``, keeping the sign; 0
    becomes ``+eps``) so that no vertex sits on a sample.  Add the brick's origin in
    float64 (exact) with :func:`place`.

    Parameters
    ----------
    a : (nx, ny, nz) ndarray of float32
        Samples, ``> 0`` inside.
    eps : float
        Nudge, in the units of ``a`` (world units: ``ZERO_NUDGE * voxel_size``),
        rounded to float32.
    negate : bool
        ``a`` holds OpenVDB's values (``< 0`` inside, :func:`volcsg.sampling.vdb.read_block`
        with ``frep=False``): negated in the nudge's pass over it.

    Returns
    -------
    (vertices, faces) or None
        ``vertices (V, 3) float32`` in voxels from ``a``'s first sample and
        ``faces (F, 3) int32`` wound towards the positive side (inward for ``f > 0``
        inside, as scikit-image winds them); None when an axis of ``a`` has fewer than
        2 samples or ``a`` has no sign change.
    """
    from . import cubes     # loads numba: only when meshing

    if np.any(np.asarray(a.shape) < 2):
        return None
    if a.dtype != np.float32 or not a.flags.c_contiguous:
        raise TypeError("brick_triangles takes a C-contiguous float32 array")
    return cubes.triangles(a, np.float32(eps), negate)


def place(vertices, origin):
    """Brick-local float32 vertices to float64 index units (exact: integer offsets).

    Parameters
    ----------
    vertices : (V, 3) ndarray of float32
        Brick-local vertex positions, voxels.
    origin : (3,) array_like of int
        Index of the brick's first sample.

    Returns
    -------
    (V, 3) ndarray of float64
        ``vertices + origin``.
    """
    from ._weld import place_rows     # loads numba: only when meshing

    out = np.empty(vertices.shape)
    place_rows(vertices, np.asarray(origin, dtype=np.int64), out, 0)
    return out


def brick_origins(lo, hi):
    """Origins of the ``MC_BRICK`` bricks covering the cells of ``[lo, hi]``.

    The bricks lie on the lattice of multiples of ``MC_BRICK`` (so every mesher,
    serial or tiled, cuts the grid in the same places).

    Parameters
    ----------
    lo, hi : (3,) ndarray of int
        Inclusive index box.

    Returns
    -------
    (K, 3) ndarray of int64
        Brick origins, in C order (x slowest).
    """
    starts = [np.arange(lo[k] // MC_BRICK * MC_BRICK, hi[k], MC_BRICK) for k in range(3)]
    return np.stack(np.meshgrid(*starts, indexing="ij"), axis=-1).reshape(-1, 3)


def on_brick_faces(origin, vertices):
    """Which of a brick's vertices (index units) lie on its faces (shared with neighbours).

    Parameters
    ----------
    origin : (3,) array_like of int
        The brick's origin.
    vertices : (V, 3) ndarray of float64
        Vertices in index units (after :func:`place`).

    Returns
    -------
    (V,) ndarray of bool
        True where a coordinate equals ``origin`` or ``origin + MC_BRICK`` exactly.
    """
    o = np.asarray(origin)
    return np.any((vertices == o) | (vertices == o + MC_BRICK), axis=1)


def join(pieces, voxel_size):
    """Weld bricks' triangles into outward-wound world arrays.

    A vertex on a brick face comes out bit-identical from the bricks that share it, and
    two vertices of one brick never coincide (one per lattice edge, or a cell's centre),
    so welding every exactly equal position merges just the shared ones.  Vertices come
    out sorted (x, then y, then z), faces in brick order: the same arrays however the
    bricks were computed (downstream steps such as Poisson-disk thinning depend on the
    order).  One sort finds both the order and the duplicates: the vertices bucketed by
    ``floor(x)`` and each bucket merge-sorted, on both cores (a global ``np.lexsort`` of
    the rows took 0.43 s of the 1.6 s mesh at 512^3); one pass over that order writes
    the distinct vertices and every vertex's rank (no sorted copy), and the faces are
    written piece by piece into one array by a second kernel (big temporaries cost more
    than arithmetic here: this VM backs fresh pages at 2-10 ms per MiB).

    Parameters
    ----------
    pieces : list of (origin, vertices, faces)
        Per brick: its origin, its vertices as :func:`brick_triangles` returns them
        (float32, voxels from the origin; placed here, straight into the joined array)
        and its faces as :func:`brick_triangles` winds them.
    voxel_size : float
        World units per voxel.

    Returns
    -------
    vertices : (V, 3) ndarray of float64
        World units.
    faces : (F, 3) ndarray of int64
        Wound outward (the bricks' inward winding reversed); faces that collapse are
        dropped.

    Raises
    ------
    EmptyResultError
        If ``pieces`` is empty.
    """
    if not pieces:
        raise EmptyResultError("the grid holds no surface")
    from ._weld import place_faces, place_rows, weld_sorted     # loads numba: only when meshing

    v = np.empty((sum(len(p[1]) for p in pieces), 3))
    n = 0
    for o, pv, _ in pieces:
        place_rows(pv, np.asarray(o, dtype=np.int64), v, n)
        n += len(pv)
    rank = np.empty(len(v), dtype=np.int32)
    v = weld_sorted(v, float(voxel_size), rank)         # canonical: by x, then y, then z
    faces = np.empty((sum(len(p[2]) for p in pieces), 3), dtype=np.int64)
    n = start = 0
    for _, pv, pf in pieces:
        n = place_faces(pf, rank, start, faces, n)
        start += len(pv)
    return v, faces[:n]

