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

Builders: :func:`from_mesh` (OpenVDB's mesh-to-level-set converter) and
:func:`load_volume` (a ``.vdb`` level set or fog volume, a ``.npy`` array or an
``.nrrd`` file, read slab by slab).  Only :mod:`volcsg.sampling.vdb` touches OpenVDB.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import MeshFileError, ParameterError
from .base import Shape, number, positive, vec3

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

    def reference(self, p):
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


def _check_dims(dims, source):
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
    dims = _check_dims(dims, source)
    spacing = np.asarray(spacing, dtype=np.float64)
    blocks, index, const = _Builder(dims, outside).build(slab)
    origin = np.asarray(origin, dtype=np.float64) - LEAF * spacing
    return Volume(blocks, index, const, spacing, origin, outside, source)


# -- meshes -------------------------------------------------------------------------------

def _mesh_arrays(mesh):
    """``(vertices, faces, name)`` of a Mesh-like object or a mesh file path."""
    if isinstance(mesh, (str, Path)):
        from ..io.formats import read_mesh
        v, f, _ = read_mesh(mesh)
        return np.asarray(v, np.float64), np.asarray(f, np.int64), str(mesh)
    if hasattr(mesh, "vertices") and hasattr(mesh, "faces"):
        try:
            v = np.asarray(mesh.vertices, np.float64)
            f = np.asarray(mesh.faces, np.int64)
        except (TypeError, ValueError) as e:
            raise ParameterError(f"mesh vertices and faces must be numeric arrays ({e})") from None
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
            raise ParameterError(f"mesh needs (V, 3) vertices and (F, 3) triangles, got {v.shape} and {f.shape}")
        if len(f) and (f.min() < 0 or f.max() >= len(v)) or not np.all(np.isfinite(v)):
            raise ParameterError("mesh faces must index its vertices and its vertices be finite")
        return v, f, "mesh"
    raise ParameterError(f"from_mesh needs a Mesh or a mesh file path, got {type(mesh).__name__}")


def check_closed(faces, name):
    """Raise a ParameterError unless ``faces`` form a closed, edge-manifold, consistently
    wound surface (what OpenVDB's converter needs to know inside from outside)."""
    from ..meshing.topology import edge_counts
    if len(faces) < 4:
        raise ParameterError(f"{name}: {len(faces)} triangles cannot enclose a solid")
    boundary, nonmanifold, misoriented = edge_counts(faces)
    problems = [f"{n} {what} edges" for n, what in
                ((boundary, "open"), (nonmanifold, "non-manifold"), (misoriented, "misoriented")) if n]
    if problems:
        raise ParameterError(f"{name}: not a closed manifold mesh ({', '.join(problems)}); "
                             "close it first with `volcsg fill`")


def from_mesh(mesh, voxel_size=None, band=3, close=False):
    """A closed triangle mesh as a Shape (``f > 0`` inside), through OpenVDB's converter.

    The mesh becomes a narrow-band signed distance level set (OpenVDB's
    ``createLevelSetFromPolygons``), kept block-sparse as a :class:`Volume`: ``f`` is
    the distance to the surface within ``band`` voxels of it, ``+-band`` voxels
    beyond.  It composes with CSG, drills, ``restore`` and the tiled extractor.

    Parameters
    ----------
    mesh : Mesh, object with ``vertices``/``faces``, or str or Path
        A closed, edge-manifold, consistently wound triangle mesh, or a mesh file
        (PLY, STL, OBJ, OFF, 3MF, GLB).
    voxel_size : float, optional
        Lattice spacing of the level set, world units; defaults to the mesh's largest
        extent / 128.  Sample the Shape no finer than this: detail below it is gone.
    band : float
        Half-width of the stored band in voxels (>= 2; 3 as OpenVDB's default).
    close : bool
        Close an open mesh first (a library crown or an intra-oral scan, open at its
        margin): its holes are patched on a CSRBF field fitted to its surface, as
        ``volcsg fill`` does (:func:`volcsg.restoration.fill.fill_mesh`, at
        ``voxel_size``); a closed mesh is taken as it is.

    Returns
    -------
    Volume

    Raises
    ------
    ParameterError
        An open, non-manifold or misoriented mesh (the message says so and suggests
        ``volcsg fill``), a bad ``voxel_size`` or ``band``, or a lattice over the
        ceiling.
    MeshFileError
        An unreadable mesh file.
    """
    v, f, name = _mesh_arrays(mesh)
    lo, hi = v.min(axis=0), v.max(axis=0)
    if voxel_size is None:
        from ..util import default_voxel_size
        voxel_size = default_voxel_size(lo, hi)
    h = positive(voxel_size, "voxel_size")
    if close:
        v, f = _closed(v, f, h, name)
    check_closed(f, name)
    band = positive(band, "band")
    if not 2 <= band <= MAX_BAND:
        raise ParameterError(f"band must be between 2 and {MAX_BAND} voxels, got {band!r}")
    if not h >= 1e-9 * max(float((hi - lo).max()), 1e-300):
        raise ParameterError(f"voxel_size {h:.3g} is below 1e-9 of the mesh's extent")
    _check_dims(np.ceil((hi - lo) / h) + 2 * band + 2, name)
    _check_band_memory(v, f, h, band, name)
    from ..sampling import vdb
    try:
        grid = vdb.level_set_from_mesh(v, f, h, band)
    except (ArithmeticError, RuntimeError, ValueError) as e:
        raise ParameterError(f"{name}: OpenVDB cannot make a level set at voxel_size {h:.3g} "
                             f"({' '.join(str(e).split())})") from None
    return volume_from_grid(grid, iso=None, source=name)


def _closed(v, f, h, name):
    """``(vertices, faces)`` of the mesh with its holes patched (``volcsg fill``'s
    patches); the mesh as it is when it has no hole."""
    from ..meshing.topology import edge_census
    _, inv, cnt = edge_census(f)
    if not np.any(cnt[inv] == 1):
        return v, f
    from ..meshing.mesh import Mesh
    from ..restoration.fill import FillError, fill_mesh
    try:
        out, _, _ = fill_mesh(Mesh(v, f), voxel_size=h)
    except FillError as e:
        raise ParameterError(f"{name}: cannot close the open mesh: {e}") from None
    return out.vertices, out.faces


def _check_band_memory(v, f, h, band, name):
    """Refuse a level set whose narrow band would not fit the memory budget (OpenVDB's
    converter needs ~40 bytes per band voxel at its peak; the band holds about
    ``area / h^2 * 2 band`` voxels)."""
    from ..errors import MemoryBudgetError
    from ..util import default_budget, gib
    e1, e2 = v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]
    area = 0.5 * float(np.linalg.norm(np.cross(e1, e2), axis=1).sum())
    need = 40.0 * area / (h * h) * 2 * band
    if need > default_budget():
        raise MemoryBudgetError(f"{name}: a level set at voxel_size {h:.3g} needs about {gib(need)} "
                                f"(over the budget of {gib(default_budget())}); use a larger voxel_size")


# -- volumes ------------------------------------------------------------------------------

def volume_from_grid(grid, iso=None, source="grid", inside="high"):
    """A :class:`Volume` from a pyopenvdb FloatGrid (level set or fog), read slab by slab.

    A level set (OpenVDB sign: negative inside) gives ``f = iso - value`` (``iso``
    defaults to 0) in world units; any other grid class is a density: ``f = value - iso``
    (``iso`` defaults to the middle of the active values' range), scaled to world units
    by the median gradient at the crossings and clamped to ``+-3`` voxels.

    Raises
    ------
    ParameterError
        An empty grid, a transform that is not axis-aligned, or no inside.
    """
    from ..sampling import vdb
    try:
        info = vdb.lattice(grid)
    except ParameterError as e:
        raise ParameterError(f"{source}: {e}") from None
    if info is None:
        raise ParameterError(f"{source}: the grid has no active voxels")
    lo, dims, spacing, origin = info
    dims = _check_dims(dims, source)
    level_set = vdb.is_level_set(grid)
    bg = float(grid.background)
    if level_set:
        iso = 0.0 if iso is None else number(iso, "iso")
        clamp = bg - abs(iso)
        if clamp <= 0:
            raise ParameterError(f"{source}: iso {iso:g} lies outside the level set's band (+-{bg:g})")
        raw = _grid_reader(grid, lo, dims)
        def slab(k0, k1):                              # a level set is negative inside
            return np.clip(np.float32(iso) - raw(k0, k1), -clamp, clamp)
        return volume_from_slabs(dims, slab, spacing, origin, -clamp, source)
    mn, mx = grid.evalMinMax()
    iso = 0.5 * (mn + mx) if iso is None else number(iso, "iso")
    reader = _grid_reader(grid, lo, dims)
    return _density_volume(dims, reader, spacing, origin, iso, inside, source, beyond=bg)


def _grid_reader(grid, lo, dims):
    """Slabs of ``grid``'s raw values (OpenVDB's sign) over its active box."""
    from ..sampling import vdb
    def reader(k0, k1):
        # read_block negates to F-rep; undo it: the caller chooses the sign
        return -vdb.read_block(grid, (lo[0], lo[1], lo[2] + k0), (dims[0], dims[1], k1 - k0))
    return reader


def _density_volume(dims, reader, spacing, origin, iso, inside, source, beyond=None):
    """A Volume of ``s (value - iso) / g``, clamped to 3 voxels, where ``s`` is +1 for
    ``inside="high"`` and -1 for ``"low"`` and ``g`` the median gradient magnitude at the
    crossings (so that ``f`` is about a distance near the surface).  ``beyond`` is the
    raw value around the data (a grid's background), None for "outside"."""
    if inside not in ("high", "low"):
        raise ParameterError(f"inside must be 'high' or 'low', got {inside!r}")
    sign = 1.0 if inside == "high" else -1.0
    g = _crossing_gradient(dims, reader, spacing, iso) or 1.0
    clamp = 3.0 * float(np.min(spacing))
    def slab(k0, k1):
        a = reader(k0, k1).astype(np.float32)
        return np.clip(sign * (a - np.float32(iso)) / np.float32(g), -clamp, clamp)
    outside = -clamp if beyond is None else float(np.clip(sign * (beyond - iso) / g, -clamp, clamp))
    if outside >= 0:
        raise ParameterError(f"{source}: the value around the data ({beyond:g}) is inside at iso "
                             f"{iso:g}; pass inside='low' or another iso")
    return volume_from_slabs(dims, slab, spacing, origin, outside, source)


def _crossing_gradient(dims, reader, spacing, iso):
    """Median ``|grad value|`` (forward differences) at the cells an iso crossing
    passes, slab by slab (at most 2^20 samples a slab), or None where nothing crosses."""
    found = []
    step = int(max(1, min(32, SLAB_BYTES // (8 * 8 * dims[0] * dims[1]))))   # ~8 float64 arrays a slab
    for k0 in range(0, dims[2] - 1, step):
        a = reader(k0, min(k0 + step + 1, dims[2])).astype(np.float64)
        gx = np.diff(a, axis=0)[:, :-1, :-1] / spacing[0]
        gy = np.diff(a, axis=1)[:-1, :, :-1] / spacing[1]
        gz = np.diff(a, axis=2)[:-1, :-1, :] / spacing[2]
        d = np.sign(a - iso)
        base = d[:-1, :-1, :-1]
        cross = (d[1:, :-1, :-1] != base) | (d[:-1, 1:, :-1] != base) | (d[:-1, :-1, 1:] != base)
        if cross.any():
            found.append(np.sqrt(gx[cross] ** 2 + gy[cross] ** 2 + gz[cross] ** 2)[:1 << 20])
    if not found:
        return None
    g = float(np.median(np.concatenate(found)))
    return g if g > 0 else None


def _npy_reader(path):
    try:
        a = np.load(path, mmap_mode="r", allow_pickle=False)
    except (ValueError, OSError, EOFError, OverflowError) as e:
        raise MeshFileError(f"{path}: not a readable .npy array ({' '.join(str(e).split())})") from None
    if not isinstance(a, np.ndarray):           # a zip (.npz) under a .npy name
        raise MeshFileError(f"{path}: not a .npy array (an .npz archive?)")
    if a.ndim != 3 or a.dtype.kind not in "fiub":
        raise MeshFileError(f"{path}: a volume must be a 3-D numeric array, got shape {a.shape} {a.dtype}")
    return a


def _dense_reader(a, path):
    def reader(k0, k1):
        s = np.asarray(a[:, :, k0:k1], dtype=np.float32)
        if not np.all(np.isfinite(s)):
            raise MeshFileError(f"{path}: holds NaN or infinite values (layers {k0}..{k1 - 1})")
        return s
    return reader


def _range(reader, dims):
    mn, mx = np.inf, -np.inf
    step = int(max(1, min(32, SLAB_BYTES // (4 * dims[0] * dims[1]))))
    for k0 in range(0, dims[2], step):
        a = reader(k0, min(k0 + step, dims[2]))
        mn, mx = min(mn, float(a.min())), max(mx, float(a.max()))
    return mn, mx


def load_volume(path, iso=None, spacing=1.0, origin=(0.0, 0.0, 0.0), inside="high"):
    """A Shape from a volume file: a ``.vdb`` grid, a ``.npy`` array or an ``.nrrd`` file.

    * ``.vdb``: the first float grid.  A level set keeps its own transform and gives
      ``f = iso - value`` (OpenVDB is negative inside; ``iso`` defaults to 0); a fog
      volume gives ``f = value - iso``, as a density below.
    * ``.npy`` / ``.nrrd``: a 3-D array of densities indexed ``[x, y, z]`` (CT-like),
      read slab by slab (``.npy`` is memory-mapped; NRRD's raw or gzip data is
      streamed), with ``f = value - iso`` (``inside="low"``: ``iso - value``) scaled to
      world units by the median gradient at the crossings and clamped to 3 voxels.
      ``iso`` defaults to the middle of the value range.  NRRD's ``spacings`` and
      ``space origin`` are used when the file has them.

    Only the voxels near the iso surface are stored (see :class:`Volume`).

    Parameters
    ----------
    path : str or Path
    iso : float, optional
        The iso value of the surface.
    spacing : float or (3,) array_like of float
        Sample spacing for ``.npy`` (world units per index step, per axis).
    origin : (3,) array_like of float
        World position of sample ``[0, 0, 0]`` for ``.npy``.
    inside : {"high", "low"}
        Which side of ``iso`` is the solid, for densities.

    Returns
    -------
    Volume

    Raises
    ------
    MeshFileError
        A missing or unreadable file, an array that is not 3-D numeric, or NaN values.
    ParameterError
        Bad ``iso``, ``spacing``, ``origin`` or ``inside``; a volume over the ceiling;
        nothing inside at ``iso``.
    """
    if not isinstance(path, (str, Path)):
        raise ParameterError(f"load_volume needs a file path, got {type(path).__name__}")
    path = Path(path)
    if path.is_dir():
        raise MeshFileError(f"{path}: is a directory, not a volume file")
    if not path.is_file():
        raise MeshFileError(f"{path}: no such file")
    ext = path.suffix.lower()
    if ext == ".vdb":
        from ..sampling import vdb
        return volume_from_grid(vdb.load(path), iso=iso, source=str(path), inside=inside)
    if ext == ".npy":
        a = _npy_reader(path)
        sp = _spacing3(spacing)
        org = vec3(origin, "origin")
    elif ext == ".nrrd":
        from ..io.nrrd import read_nrrd
        a, sp, org = read_nrrd(path, _spacing3(spacing), vec3(origin, "origin"), MAX_SAMPLES)
    else:
        raise MeshFileError(f"{path}: unknown volume format {ext!r} (use .vdb, .npy or .nrrd)")
    dims = _check_dims(a.shape, str(path))
    reader = _dense_reader(a, path)
    if iso is None:
        mn, mx = _range(reader, dims)
        iso = 0.5 * (mn + mx)
    return _density_volume(dims, reader, sp, org, number(iso, "iso"), inside, str(path))


def _spacing3(spacing):
    if np.ndim(spacing) == 0:
        return np.full(3, positive(spacing, "spacing"))
    s = vec3(spacing, "spacing")
    if np.any(s <= 0):
        raise ParameterError(f"spacing must be positive, got {spacing!r}")
    return s
