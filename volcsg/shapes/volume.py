"""Shapes from voxels: a closed mesh or a volume file as an F-rep leaf.

A :class:`Volume` is the trilinear interpolant of samples on a regular lattice (world
``origin + ijk * spacing``), stored block-sparse as OpenVDB stores it: the lattice is
cut into leaves of 8^3 cells, a leaf whose samples (its 9^3 corners, one shared apron
layer included) are all one value is kept as that constant, and only the others are
stored, as ``(9, 9, 9)`` float32 arrays.  The narrow band of a level set is what is
stored; inside and outside it the field is the clamped band value (``+band`` voxels
inside, ``-band`` outside), so the zero set and the signs are exact and memory follows
the surface, never the box.  A margin of one constant leaf surrounds the data, so the
field is continuous out to infinity, where it takes the outside value.

Intervals are proven two ways and the tighter wins:

* a trilinear cell lies between its 8 corner samples (it is a convex combination of
  them), so over a box ``f`` lies between the smallest minimum and the largest
  maximum of the half-leaves (4^3 cells) the box meets; a min/max pyramid over the
  half-leaf lattice (2x coarser per level) answers any box with 8 look-ups;
* the interpolant's Lipschitz constant, computed from the data per half-leaf: inside
  a cell each partial derivative is a convex combination of the cell's edge
  differences along that axis, so ``|grad f| <= sqrt(sum_k (max |diff_k| /
  spacing_k)^2)`` there; a box takes the largest constant of the half-leaves it meets
  (a max pyramid beside the min/max one) and ``f(centre) +- L r``.

The builders that read files or call OpenVDB (:func:`~volcsg.sampling.volumes.from_mesh`,
:func:`~volcsg.sampling.volumes.load_volume`, :func:`~volcsg.sampling.volumes.volume_from_grid`)
are in :mod:`volcsg.sampling.volumes`; this module reads nothing and imports nothing
above ``shapes/``.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ParameterError
from .base import Shape


LEAF = 8                 # cells per leaf edge, as OpenVDB's leaf nodes
HALF = LEAF // 2         # cells per half-leaf edge: the intervals' finest granularity
MAX_SAMPLES = 1 << 34    # lattice samples a volume may span (16 G, ~64 GiB dense): a ceiling
MAX_AXIS = 1 << 16       # samples along one axis
MAX_BAND = 64            # from_mesh's band, voxels (the [grid] band's ceiling)
SLAB_BYTES = 3 << 30     # a slab read at once holds at most this many bytes (3 GiB: 4k x 4k layers)


class Volume(Shape):
    """Trilinear field over block-sparse voxel samples (see the module docstring).

    Built by :func:`from_mesh` and :func:`load_volume`, not directly.

    Parameters
    ----------
    blocks : (K, 9, 9, 9) ndarray of float32
        Samples of the stored leaves, their apron layer included.
    index : (nx, ny, nz) ndarray of int32
        Leaf lattice: the row of ``blocks`` of each leaf, or -1 for a constant leaf.
    const : (nx, ny, nz) ndarray of float32
        The value of each constant leaf (the minimum of a stored one; unused there).
    spacing, origin : (3,) ndarray of float
        Sample ``ijk`` of the leaf lattice sits at world ``origin + ijk * spacing``.
    outside : float
        The value beyond the lattice.
    source : str
        What the samples came from, for ``repr`` and reports.

    Attributes
    ----------
    lipschitz : float
        Proven bound on ``|grad f|`` of the interpolant (from the data).
    nbytes : int
        Memory of the stored arrays.
    """

    def __init__(self, blocks, index, const, spacing, origin, outside, source=""):
        self.blocks, self.index, self.const = blocks, index, const
        self.spacing = np.asarray(spacing, dtype=np.float64)
        self.origin = np.asarray(origin, dtype=np.float64)
        self.outside = float(outside)
        self.source = source
        self._levels = _pyramid(index, const, blocks, self.spacing)
        self.lipschitz = float(self._levels[-1][2].max())
        super().__init__(self._inside_box())

    def __repr__(self):
        return (f"Volume({self.source!r}, leaves={len(self.blocks)}, lattice={self.index.shape}, "
                f"spacing={self.spacing.tolist()})")

    @property
    def nbytes(self):
        """Bytes held by the samples, the leaf lattice and the interval pyramid."""
        return int(self.blocks.nbytes + self.index.nbytes + self.const.nbytes
                   + sum(a.nbytes + b.nbytes + c.nbytes for a, b, c in self._levels))

    def _inside_box(self):
        """World box of the leaves that reach above zero (everything if outside does)."""
        if self.outside > 0:
            return np.full(3, -np.inf), np.full(3, np.inf)
        hot = np.argwhere(self._levels[0][1] > 0)
        if not len(hot):
            raise ParameterError(f"{self.source}: the volume has no inside (no value above the iso level)")
        lo = self.origin + hot.min(axis=0) * HALF * self.spacing
        hi = self.origin + (hot.max(axis=0) + 1) * HALF * self.spacing
        return lo, hi

    def _eval(self, p):
        from .voxel_kernel import trilinear
        out = np.empty(len(p))
        trilinear(np.ascontiguousarray(p), self.origin, self.spacing, self.index, self.const,
                  self.blocks, self.outside, out)
        return out

    def reference(self, p: np.ndarray) -> np.ndarray:
        """The field at ``p (N, 3)`` in plain numpy (the kernel's reference, for tests)."""
        u = (p - self.origin) / self.spacing
        n = np.array(self.index.shape) * LEAF
        out = np.full(len(p), self.outside)
        ok = np.all((u >= 0) & (u < n), axis=1)
        u = u[ok]
        c = np.floor(u).astype(np.int64)
        t = u - c
        b = c // LEAF
        c -= b * LEAF
        row = self.index[b[:, 0], b[:, 1], b[:, 2]]
        val = self.const[b[:, 0], b[:, 1], b[:, 2]].astype(np.float64)
        s = row >= 0
        val[s] = _trilinear(self.blocks, row[s], c[s], t[s])
        out[ok] = val
        return out

    def _interval(self, lo, hi):
        a, b, slope = self._leaf_bounds(lo, hi)
        cen = 0.5 * (lo + hi)
        r = 0.5 * np.linalg.norm(hi - lo, axis=1) * slope
        v = self._eval(cen)
        return np.maximum(a, v - r), np.minimum(b, v + r)

    def _leaf_bounds(self, lo, hi):
        """Min/max of the half-leaf bounds, and the largest half-leaf Lipschitz constant,
        over the half-leaves (4^3 cells) each box meets (pyramid look-up)."""
        nb = np.array(self._levels[0][0].shape)
        b0 = np.floor((lo - self.origin) / self.spacing / HALF).astype(np.int64)
        b1 = np.floor((hi - self.origin) / self.spacing / HALF).astype(np.int64)
        beyond = np.any((b0 < 0) | (b1 >= nb), axis=1)
        b0, b1 = np.clip(b0, 0, nb - 1), np.clip(b1, 0, nb - 1)
        fmin = np.full(len(lo), np.inf)
        fmax = np.full(len(lo), -np.inf)
        slope = np.zeros(len(lo))
        level = np.array([int(s).bit_length() for s in (b1 - b0).max(axis=1)])
        for lv in np.unique(level):
            m = level == lv
            mn, mx, sl = self._levels[min(lv, len(self._levels) - 1)]
            k0, k1 = b0[m] >> lv, b1[m] >> lv
            for corner in range(8):
                sel = [(corner >> k) & 1 for k in range(3)]
                ijk = tuple(np.minimum(np.where(sel[k], k1[:, k], k0[:, k]), mn.shape[k] - 1) for k in range(3))
                fmin[m] = np.minimum(fmin[m], mn[ijk])
                fmax[m] = np.maximum(fmax[m], mx[ijk])
                slope[m] = np.maximum(slope[m], sl[ijk])
        fmin[beyond] = np.minimum(fmin[beyond], self.outside)
        fmax[beyond] = np.maximum(fmax[beyond], self.outside)
        return fmin, fmax, slope


def _trilinear(blocks, row, c, t):
    """Trilinear interpolation inside stored leaves: ``row (N,)``, cell ``c (N, 3)``
    (0..7 within the leaf), fraction ``t (N, 3)``."""
    out = np.zeros(len(row))
    for corner in range(8):
        d = [(corner >> k) & 1 for k in range(3)]
        w = np.ones(len(row))
        for k in range(3):
            w *= t[:, k] if d[k] else 1.0 - t[:, k]
        out += w * blocks[row, c[:, 0] + d[0], c[:, 1] + d[1], c[:, 2] + d[2]]
    return out


def _half_leaves(blocks, spacing):
    """Per stored leaf and each of its 2^3 half-leaves (4^3 cells, 5^3 samples): the
    samples' min and max, and ``sqrt(sum_k (max |diff_k| / spacing_k)^2)``, a bound on
    the interpolant's gradient there (each partial derivative of a trilinear cell is a
    convex combination of its edge differences along that axis)."""
    k = len(blocks)
    mn, mx, sl = (np.empty((k, 2, 2, 2), dtype=np.float32) for _ in range(3))
    for s in range(0, k, 4096):
        chunk = blocks[s:s + 4096]
        for a in range(2):
            for b in range(2):
                for c in range(2):
                    part = chunk[:, HALF * a:HALF * a + HALF + 1, HALF * b:HALF * b + HALF + 1,
                                 HALF * c:HALF * c + HALF + 1]
                    flat = part.reshape(len(chunk), -1)
                    mn[s:s + 4096, a, b, c] = flat.min(axis=1)
                    mx[s:s + 4096, a, b, c] = flat.max(axis=1)
                    worst = [np.abs(np.diff(part, axis=i + 1)).reshape(len(chunk), -1).max(axis=1) / spacing[i]
                             for i in range(3)]
                    g = np.sqrt(worst[0] ** 2 + worst[1] ** 2 + worst[2] ** 2).astype(np.float32)
                    sl[s:s + 4096, a, b, c] = np.nextafter(g, np.float32(np.inf))     # rounded up
    return mn, mx, sl


def _pyramid(index, const, blocks, spacing):
    """Per half-leaf (min, max, Lipschitz), then 2x coarser levels until one cell remains."""
    shape = tuple(2 * n for n in index.shape)
    rep = const.astype(np.float32).repeat(2, 0).repeat(2, 1).repeat(2, 2)
    mn, mx = rep.copy(), rep
    sl = np.zeros(shape, dtype=np.float32)
    rows = np.argwhere(index >= 0)
    if len(rows):
        hmn, hmx, hsl = _half_leaves(blocks, spacing)
        k = index[tuple(rows.T)]
        for a in range(2):
            for b in range(2):
                for c in range(2):
                    at = (2 * rows[:, 0] + a, 2 * rows[:, 1] + b, 2 * rows[:, 2] + c)
                    mn[at], mx[at], sl[at] = hmn[k, a, b, c], hmx[k, a, b, c], hsl[k, a, b, c]
    levels = [(mn, mx, sl)]
    while max(mn.shape) > 1:
        pad = [(0, n % 2) for n in mn.shape]
        a, b, c = (np.pad(x, pad, mode="edge") for x in (mn, mx, sl))
        sh = [n // 2 for n in a.shape]
        mn = a.reshape(sh[0], 2, sh[1], 2, sh[2], 2).min(axis=(1, 3, 5))
        mx = b.reshape(sh[0], 2, sh[1], 2, sh[2], 2).max(axis=(1, 3, 5))
        sl = c.reshape(sh[0], 2, sh[1], 2, sh[2], 2).max(axis=(1, 3, 5))
        levels.append((mn, mx, sl))
    return levels


class _Builder:
    """Cuts a lattice of samples, delivered in slabs along z, into 9^3 leaves.

    ``slab(k0, k1)`` returns the F-rep samples of data layers ``k0 .. k1 - 1`` as an
    ``(nx, ny, k1 - k0)`` array.  The leaf lattice puts one leaf of margin (value
    ``outside``) before the data on each axis and at least one after it.
    """

    def __init__(self, dims, outside):
        self.dims = np.asarray(dims, dtype=np.int64)
        self.outside = np.float32(outside)
        self.nb = -(-self.dims // LEAF) + 2

    def build(self, slab):
        nbx, nby, nbz = (int(n) for n in self.nb)
        nx, ny, nz = (int(n) for n in self.dims)
        index = np.full((nbx, nby, nbz), -1, dtype=np.int32)
        const = np.full((nbx, nby, nbz), self.outside, dtype=np.float32)
        stored, count = [], 0
        layer = np.empty((LEAF * nbx + 1, LEAF * nby + 1, LEAF + 1), dtype=np.float32)
        for bz in range(nbz):
            layer.fill(self.outside)
            k0 = LEAF * bz - LEAF                      # data layer of the leaf's first sample
            lo, hi = max(k0, 0), min(k0 + LEAF + 1, nz)
            if lo < hi:
                layer[LEAF:LEAF + nx, LEAF:LEAF + ny, lo - k0:hi - k0] = slab(lo, hi)
            leaves = _leaves(layer, nbx, nby)
            flat = leaves.reshape(nbx, nby, -1)
            mn, mx = flat.min(axis=2), flat.max(axis=2)
            const[:, :, bz] = mn
            keep = np.argwhere(mn != mx)
            index[keep[:, 0], keep[:, 1], bz] = np.arange(count, count + len(keep), dtype=np.int32)
            count += len(keep)
            stored.append(np.ascontiguousarray(leaves[keep[:, 0], keep[:, 1]]))
        blocks = np.concatenate(stored) if stored else np.zeros((0, 9, 9, 9), np.float32)
        return blocks, index, const


def _leaves(layer, nbx, nby):
    """``(nbx, nby, 9, 9, 9)`` overlapping views of a ``(8 nbx + 1, 8 nby + 1, 9)`` layer."""
    s = layer.strides
    return np.lib.stride_tricks.as_strided(
        layer, shape=(nbx, nby, LEAF + 1, LEAF + 1, LEAF + 1),
        strides=(LEAF * s[0], LEAF * s[1], s[0], s[1], s[2]), writeable=False)


def check_dims(dims, source):
    """The lattice's sample counts, or a ParameterError: at least 2 per axis, at most
    :data:`MAX_AXIS` per axis and :data:`MAX_SAMPLES` in all, and a slab of 9 layers
    (what the builder holds at once) within :data:`SLAB_BYTES`."""
    dims = tuple(int(d) for d in dims)
    if len(dims) != 3 or min(dims) < 2:
        raise ParameterError(f"{source}: a volume needs at least 2 samples along each of 3 axes, got {dims}")
    if max(dims) > MAX_AXIS or np.prod(dims, dtype=np.float64) > MAX_SAMPLES:
        raise ParameterError(f"{source}: {dims} samples exceed the ceiling ({MAX_AXIS} per axis, "
                             f"{MAX_SAMPLES:.3g} in all)")
    if (dims[0] + 16.0) * (dims[1] + 16.0) * 9 * 4 * 4 > SLAB_BYTES:
        raise ParameterError(f"{source}: {dims[0]} x {dims[1]} samples a layer exceed the ceiling "
                             f"({SLAB_BYTES >> 30} GiB a 9-layer slab); crop the volume")
    return dims


def volume_from_slabs(dims, slab, spacing, origin, outside, source):
    """A :class:`Volume` from a lattice delivered slab by slab (see :class:`_Builder`).

    Parameters
    ----------
    dims : (3,) sequence of int
        Samples along x, y, z.
    slab : callable ``(k0, k1) -> (nx, ny, k1 - k0) ndarray``
        F-rep samples of layers ``k0 .. k1 - 1`` (positive inside).
    spacing, origin : (3,) array_like of float
        World position of data sample ``ijk``: ``origin + ijk * spacing``.
    outside : float
        The value beyond the data (negative: outside).
    source : str
        Name for messages.

    Returns
    -------
    Volume

    Raises
    ------
    ParameterError
        Fewer than 2 samples on an axis, more than the ceiling, or no positive sample.
    """
    dims = check_dims(dims, source)
    spacing = np.asarray(spacing, dtype=np.float64)
    o = np.asarray(origin, dtype=np.float64)
    with np.errstate(over="ignore", invalid="ignore"):
        lo, hi = o - 2 * LEAF * spacing, o + (np.asarray(dims) + 2 * LEAF) * spacing
        step = (hi - lo) / (np.asarray(dims) + 4 * LEAF)
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(step > 0.5 * spacing)):
        raise ParameterError(f"{source}: spacing {spacing.tolist()} and origin {o.tolist()} put the volume "
                             "beyond floating-point range, or make its voxels vanish against the origin")
    blocks, index, const = _Builder(dims, outside).build(slab)
    origin = np.asarray(origin, dtype=np.float64) - LEAF * spacing
    return Volume(blocks, index, const, spacing, origin, outside, source)
