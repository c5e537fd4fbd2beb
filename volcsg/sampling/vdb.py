"""The OpenVDB adapter: the only module that imports ``pyopenvdb``.

OpenVDB level sets are negative inside; volcsg is F-rep (positive inside).  The sign
is flipped here and nowhere else: every function takes and returns F-rep values.
Grids use a linear transform with index ``(0, 0, 0)`` at the world origin, so voxel
``ijk`` sits at world ``ijk * voxel_size``.

Takes: float32 arrays of F-rep values; throws :class:`~volcsg.errors.MeshFileError`
for unreadable files.  Side effects: ``write_block`` activates voxels whose value is
not the background.
"""
from __future__ import annotations

import math
import mmap
import os
import struct
from pathlib import Path

import numpy as np

from ..errors import MeshFileError, VolcsgError

INSTALL_HINT = ("OpenVDB's Python bindings (pyopenvdb) are not installed: on Debian, "
                "'apt install python3-openvdb' and a venv that sees them ('make setup' does both)")


class OpenVDBMissing(VolcsgError):
    """pyopenvdb cannot be imported: making or reading a grid needs it."""


class _Lazy:
    """``pyopenvdb``, imported on first use: ``--help``, ``validate``, ``info`` on a mesh
    and every mesh-only path work without it; the rest fails with one line saying how
    to get it (:data:`INSTALL_HINT`)."""

    _mod = None

    def __getattr__(self, name):
        if _Lazy._mod is None:
            try:
                import pyopenvdb
            except ImportError:
                raise OpenVDBMissing(INSTALL_HINT) from None
            _Lazy._mod = pyopenvdb
        return getattr(_Lazy._mod, name)


_vdb = _Lazy()


def library_version():
    """OpenVDB's version as a string (``"10.0.1"``), or ``"not installed"``."""
    try:
        return ".".join(map(str, _vdb.LIBRARY_VERSION))
    except OpenVDBMissing:
        return "not installed"


#: OpenVDB's linear transforms refuse a scale whose cube is below 3e-15 ("Non-zero scale
#: values required"): voxels of 1.44e-5 world units or less
MIN_VOXEL_SIZE = 1.5e-5


MAX_VOXEL_SIZE = 1e30          # a band of voxels in float32 world units stays far below 3.4e38


def check_voxel_size(h, name="voxel_size"):
    """``h`` if OpenVDB can make a grid of that voxel size, else ParameterError naming
    ``name`` and what to do (a smaller world unit)."""
    from ..errors import ParameterError
    if not h >= MIN_VOXEL_SIZE:
        raise ParameterError(f"{name} {h:g} is below {MIN_VOXEL_SIZE:g}, the smallest voxel OpenVDB's transform "
                             "takes: give the object in a smaller unit (in a scene, [scene] units = \"um\" "
                             "and coordinates in micrometres)")
    if not h <= MAX_VOXEL_SIZE:
        raise ParameterError(f"{name} {h:g} is above {MAX_VOXEL_SIZE:g}: the samples, float32 in world units, "
                             "would overflow; give the object in a larger unit")
    return h


def new_grid(voxel_size, background, name="volcsg"):
    """An empty level-set FloatGrid whose inactive voxels read as F-rep ``-background``.

    Parameters
    ----------
    voxel_size : float
        Voxel edge length, world units (linear transform, index 0 at the world origin).
    background : float
        Background value in world units (OpenVDB sign: positive outside).
    name : str
        Grid name.

    Returns
    -------
    pyopenvdb.FloatGrid
    """
    check_voxel_size(float(voxel_size))
    g = _vdb.FloatGrid(float(background))
    g.transform = _vdb.createLinearTransform(voxelSize=float(voxel_size))
    g.gridClass = _vdb.GridClass.LEVEL_SET
    g.name = name
    return g


def write_block(grid, ijk, values):
    """Copy F-rep ``values (nx, ny, nz)`` into ``grid`` starting at voxel ``ijk``.

    NaN entries mean "no sample" and are left inactive (background).  Values are
    negated to OpenVDB's sign and stored as float32; a sample equal to the background
    is moved a float32 step inside the band so that it stays active (OpenVDB's
    ``copyFromArray`` leaves background values inactive, and a clamped field's outside
    samples next to the surface would be lost to the flood fill).

    Parameters
    ----------
    grid : pyopenvdb.FloatGrid
    ijk : (3,) array_like of int
        Index of the first voxel.
    values : (nx, ny, nz) ndarray of float
        F-rep values (``> 0`` inside), NaN where there is no sample.
    """
    # a sample that happens to equal the background (a clamped field: a Volume's band,
    # the sampler's band the same width) must stay active, or the flood fill loses the
    # outside next to the surface: nudge it a hair inside the band
    # (and every whole 8^3 leaf of one sampled value gets one sample a float32 step
    # towards zero: copyFromArray would store it as an active tile, which signedFloodFill
    # then overwrites with +-background from its neighbours' signs — a clamped field, a
    # Volume's band, lost its inside and outside next to the surface)
    from ._leaves import to_vdb     # loads numba: only when sampling

    bg = np.float32(grid.background)
    values = np.ascontiguousarray(values, dtype=np.float32)
    v = np.empty(values.shape, np.float32)
    to_vdb(values, bg, np.nextafter(bg, np.float32(0)), np.array([(-int(i)) % 8 for i in ijk], np.int64), v)
    grid.copyFromArray(v, ijk=tuple(int(i) for i in ijk), tolerance=0.0)


def finish(grid):
    """Give inactive voxels the sign of the region they lie in and prune the tree.

    Runs OpenVDB's ``signedFloodFill`` then ``prune`` on ``grid`` in place.
    """
    grid.signedFloodFill()
    grid.prune()


def read_block(grid, ijk, shape, out=None, frep=True):
    """F-rep values of voxels ``ijk .. ijk + shape - 1``.

    Parameters
    ----------
    grid : pyopenvdb.FloatGrid
    ijk : (3,) array_like of int
        Index of the first voxel.
    shape : (3,) array_like of int
        Voxels along each axis.
    out : ndarray of float32, optional
        A flat buffer of at least ``prod(shape)`` values to read into (its first ones,
        viewed as ``shape``), so that a caller reading brick after brick touches no fresh
        memory.
    frep : bool
        False: the grid's own values, negative inside (the caller negates them).

    Returns
    -------
    ndarray of float32, shape ``shape``
        ``> 0`` inside; inactive voxels read as ``+-background`` with the sign of their
        region.
    """
    shape = tuple(int(s) for s in shape)
    if out is None:
        a = np.empty(shape, dtype=np.float32)
    else:
        a = out[:int(np.prod(shape))].reshape(shape)
    grid.copyToArray(a, ijk=tuple(int(i) for i in ijk))
    if frep:
        np.negative(a, out=a)
    return a


LEVEL_SET_BRICK = 64      # voxels per brick edge of the level-set copy
MIN_NORM = 0.05           # gradient norms below this (a field's flat spot) are not divided by


def level_set(grid, name):
    """A narrow-band level-set copy of ``grid`` named ``name``, for a ``.vdb`` file:
    what OpenVDB's ``tools::checkLevelSet`` asks of one.

    The sampled field is exact in every active block, so it holds values beyond the band
    (blocks the octree could not prove far) and, for a field that is not a distance (a
    blend, an ellipsoid, an R-function), a gradient norm other than 1 at the surface.
    The copy divides each value by the mean norm of its two one-sided difference
    gradients (the first-order distance: the zero set is unchanged; about 1 for a
    distance field, even at its sharp edges, where a central difference is shorter),
    keeps active only the voxels within the band (``|v| < background``), and gives the
    rest ``+-background`` by OpenVDB's sign flood fill.

    Parameters
    ----------
    grid : pyopenvdb.FloatGrid
        A grid of :func:`new_grid` (level set, volcsg's sign in :func:`read_block`).
    name : str

    Returns
    -------
    pyopenvdb.FloatGrid
    """
    h = voxel_size(grid)
    bg = float(grid.background)
    out = new_grid(h, bg, name)
    box = active_bbox(grid)
    if box is None:
        return out
    lo, hi = box
    e = LEVEL_SET_BRICK
    for i in range(lo[0], hi[0] + 1, e):
        for j in range(lo[1], hi[1] + 1, e):
            for k in range(lo[2], hi[2] + 1, e):
                o = np.array([i, j, k])
                n = np.minimum(e, hi - o + 1)
                v = read_block(grid, o - 1, n + 2).astype(np.float64)
                if np.all(np.abs(v) >= bg):
                    continue
                c = v[1:-1, 1:-1, 1:-1]
                # the one-sided gradients' norms, averaged: 1 for a distance field even at
                # its kinks (where the central difference is shorter), |grad f| elsewhere
                fx, bx = v[2:, 1:-1, 1:-1] - c, c - v[:-2, 1:-1, 1:-1]
                fy, by = v[1:-1, 2:, 1:-1] - c, c - v[1:-1, :-2, 1:-1]
                fz, bz = v[1:-1, 1:-1, 2:] - c, c - v[1:-1, 1:-1, :-2]
                g = 0.5 * (np.sqrt(fx * fx + fy * fy + fz * fz) + np.sqrt(bx * bx + by * by + bz * bz)) / h
                d = np.where(g > MIN_NORM, c / np.maximum(g, MIN_NORM), c)
                d = np.where(np.abs(d) < bg, d, np.nan)             # outside the band: inactive
                if not np.all(np.isnan(d)):
                    write_block(out, o, d)
    finish(out)
    return out


def active_bbox(grid):
    """Inclusive index box ``(lo (3,), hi (3,))`` of the active voxels, or None if none.

    Returns
    -------
    (lo, hi) : pair of (3,) ndarray of int64, or None
    """
    if grid.activeVoxelCount() == 0:
        return None
    lo, hi = grid.evalActiveVoxelBoundingBox()
    return np.array(lo, dtype=np.int64), np.array(hi, dtype=np.int64)


def voxel_size(grid):
    """The voxel edge length of ``grid`` in world units (x component of its transform).

    Returns
    -------
    float
    """
    return float(grid.transform.voxelSize()[0])


def stats(grid):
    """Plain figures about ``grid`` for reports and ``volcsg info``.

    Returns
    -------
    dict
        ``name``, ``voxel_size``, ``background`` (OpenVDB sign), ``active_voxels``,
        ``leaf_nodes``, ``memory_bytes``, ``index_bbox`` (``[lo, hi]`` lists or None)
        and ``metadata`` (values other than int, float, str and bool as strings).
    """
    box = active_bbox(grid)
    return {
        "name": grid.name,
        "voxel_size": voxel_size(grid),
        "background": float(grid.background),
        "active_voxels": int(grid.activeVoxelCount()),
        "leaf_nodes": int(grid.leafCount()),
        "memory_bytes": int(grid.memUsage()),
        "index_bbox": None if box is None else [box[0].tolist(), box[1].tolist()],
        "metadata": {k: (v if isinstance(v, (int, float, str, bool)) else str(v))
                     for k, v in grid.metadata.items()},
    }


def to_polygons(grid, adaptivity=0.0):
    """OpenVDB's mesher at the zero level, quads split into triangles.

    Parameters
    ----------
    grid : pyopenvdb.FloatGrid
    adaptivity : float
        OpenVDB's adaptivity in [0, 1]: 0 keeps every polygon (not checked here).

    Returns
    -------
    points : (V, 3) ndarray of float64
        Vertices, world units.
    triangles : (F, 3) ndarray of int64
        As OpenVDB winds them (inward); each quad ``(a, b, c, d)`` becomes
        ``(a, b, c)`` and ``(a, c, d)``, after the original triangles.
    """
    pts, tris, quads = grid.convertToPolygons(0.0, float(adaptivity))
    tris = np.asarray(tris, dtype=np.int64).reshape(-1, 3)
    quads = np.asarray(quads, dtype=np.int64).reshape(-1, 4)
    faces = np.vstack([tris, quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    return np.asarray(pts, dtype=np.float64), faces


def save(grid, path, metadata=None):
    """Write ``grid`` (with ``metadata``) to a ``.vdb`` file at ``path``.

    Parameters
    ----------
    grid : pyopenvdb.FloatGrid
        Written as it is; ``metadata`` is set on it in place first.
    path : str or Path
    metadata : dict, optional
        Key-value pairs stored in the grid's metadata.

    Notes
    -----
    Not atomic by itself (:meth:`Grid.save <volcsg.sampling.grid.Grid.save>` wraps it
    in :func:`volcsg.io.atomic.atomic_path`); errors of the OpenVDB writer propagate.
    """
    for k, v in (metadata or {}).items():
        grid[k] = v
    _vdb.write(str(path), grids=[grid])


MAX_VDB_BYTES = 16 << 30        # a .vdb file larger than this is refused before it is copied
# The check run in a child process: read every grid with delayed loading off (every leaf
# decompressed at read), then touch every node and value.
_CHILD = """
import sys
import pyopenvdb as v
grids, _ = v.readAll(sys.argv[1])
for g in grids:
    if isinstance(g, v.FloatGrid):
        g.activeVoxelCount()
        g.evalActiveVoxelBoundingBox()
        g.evalMinMax()
print("ok")
"""


# OpenVDB's maps and the bytes each writes after its name (tools/openvdb Map*::write);
# a frustum map's size varies, and the check stops before its tree
_MAP_BYTES = {"AffineMap": 128, "UnitaryMap": 128, "ScaleMap": 120, "UniformScaleMap": 120,
              "ScaleTranslateMap": 144, "UniformScaleTranslateMap": 144, "TranslationMap": 24,
              "NonlinearFrustumMap": None}
_VDB_MAGIC = 0x56444220
_VDB_VERSIONS = (222, 224)      # the layouts read below (OpenVDB 10 writes 224)


class _Cursor:
    """Bounds-checked reads from a mapped .vdb file; every failure is one MeshFileError."""

    def __init__(self, data, size, shown):
        self.d, self.size, self.shown = data, size, shown

    def bad(self, what, at):
        raise MeshFileError(f"{self.shown}: not a readable .vdb file ({what} at byte {at})")

    def unpack(self, fmt, at, what):
        n = struct.calcsize(fmt)
        if at + n > self.size:
            self.bad(f"the file ends inside {what}", at)
        return struct.unpack_from(fmt, self.d, at), at + n

    def string(self, at, what, limit=1 << 20):
        (n,), at = self.unpack("<I", at, what)
        if n > min(limit, self.size - at):
            self.bad(f"{what} of {n} bytes", at - 4)
        return bytes(self.d[at:at + n]), at + n

    def metamap(self, at, what):
        (count,), at = self.unpack("<i", at, what)
        if not 0 <= count <= (self.size - at) // 12:
            self.bad(f"{what}: {count} entries", at - 4)
        for _ in range(count):
            _, at = self.string(at, f"a name in {what}", 1 << 16)
            _, at = self.string(at, f"a type name in {what}", 1 << 16)
            _, at = self.string(at, f"a value in {what}", self.size)
        return at


def _check_structure(copy, shown):
    """Walk a .vdb file's header, file metadata, grid descriptors and each float grid's
    metadata, transform and root node before OpenVDB sees it: every length, count and
    offset must fit in the bytes that are there (a changed length byte made OpenVDB's
    reader ask for gigabytes before it failed).  Raises MeshFileError naming ``shown``,
    the field and its byte offset.  Layouts outside file versions 222-224 are left to
    the child's read."""
    with open(copy, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        if size < 8:
            raise MeshFileError(f"{shown}: not a .vdb file ({size} bytes)")
        with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as d:
            c = _Cursor(d, size, shown)
            (magic,), at = c.unpack("<q", 0, "the magic number")
            if magic != _VDB_MAGIC:
                raise MeshFileError(f"{shown}: not a .vdb file (no OpenVDB magic number)")
            (version,), at = c.unpack("<I", at, "the file version")
            if version > _VDB_VERSIONS[1]:
                c.bad(f"file format version {version}; OpenVDB {library_version()} reads up to "
                      f"{_VDB_VERSIONS[1]}", 8)
            if version < _VDB_VERSIONS[0]:
                return                                  # an older layout: the child reads it
            _, at = c.unpack("<II", at, "the library version")
            (offsets,), at = c.unpack("<B", at, "the grid-offsets flag")
            if offsets > 1:
                c.bad(f"a grid-offsets flag of {offsets}", at - 1)
            at = c.metamap(at + 36, "the file metadata")        # after the 36-character UUID
            if not offsets:
                return                                  # a streamed file: no descriptors to check
            (count,), at = c.unpack("<i", at, "the grid count")
            if not 0 <= count <= (size - at) // 36:
                c.bad(f"a grid count of {count}", at - 4)
            grids = []
            for i in range(count):
                _, at = c.string(at, f"grid {i}'s name", 1 << 16)
                kind, at = c.string(at, f"grid {i}'s type", 1 << 10)
                _, at = c.string(at, f"grid {i}'s instance parent", 1 << 16)
                (start, block, end), at = c.unpack("<qqq", at, f"grid {i}'s offsets")
                grids.append((i, kind, start, block, end, at - 24))
            for i, kind, start, block, end, where in grids:
                if not at <= start <= block <= end <= size:
                    c.bad(f"grid {i}'s offsets {start}, {block}, {end} outside the file's {size} bytes", where)
                if kind.split(b"_HalfFloat")[0] == b"Tree_float_5_4_3":   # volcsg reads float grids only
                    _check_float_grid(c, i, start, block)


def _check_float_grid(c, i, start, block):
    """A float grid's compression flags, metadata, transform and root node counts."""
    (flags,), g = c.unpack("<I", start, f"grid {i}'s compression")
    if flags > 7:
        c.bad(f"grid {i}'s compression flags {flags}", start)
    g = c.metamap(g, f"grid {i}'s metadata")
    name, g = c.string(g, f"grid {i}'s map type", 1 << 10)
    try:
        length = _MAP_BYTES[name.decode("ascii")]
    except (UnicodeDecodeError, KeyError):
        c.bad(f"grid {i}'s map type {name[:40]!r}", g - len(name) - 4)
    if length is None:
        return                                          # a frustum map: its tree is the child's
    (*maps, buffers, background, tiles, children), _ = c.unpack(
        f"<{length // 8}diIII", g, f"grid {i}'s transform and root node")
    g += length
    if not all(math.isfinite(m) for m in maps):
        c.bad(f"grid {i}'s transform is not finite", g - length)
    if buffers != 1:
        c.bad(f"grid {i}'s tree with {buffers} buffers", g)
    room = block - g - 16                               # the topology lies between here and the values
    if tiles * 17 + children * (12 + 4096) > room:
        c.bad(f"grid {i}'s root with {tiles} tiles and {children} children in {room} bytes", g + 8)


def _check_in_child(copy, shown):
    """Read ``copy`` in a child process that may die: OpenVDB's reader is C++ that trusts
    its input (a few flipped bytes can corrupt memory), so a user's file reaches it in
    this process only after a child has read the same bytes whole.  Raises MeshFileError
    naming ``shown`` when the child fails or dies."""
    import resource
    import subprocess
    import sys

    size = os.path.getsize(copy)
    limit = int(min((1 << 30) + 40 * size, _physical_bytes() // 2))   # a 35 MB level set reads in 0.6 GiB

    hard = resource.getrlimit(resource.RLIMIT_AS)[1]
    if hard != resource.RLIM_INFINITY:
        limit = min(limit, hard)      # a process may lower its ceiling, not raise it

    def limits():                 # in the child: no more memory than the file can justify
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
        resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
    env = dict(os.environ, OPENVDB_DISABLE_DELAYED_LOAD="1")
    try:
        r = subprocess.run([sys.executable, "-c", _CHILD, str(copy)], capture_output=True, text=True,
                           env=env, timeout=600, preexec_fn=limits)
    except subprocess.TimeoutExpired:
        raise MeshFileError(f"{shown}: not a readable .vdb file (OpenVDB's reader ran past 600 s on it)") from None
    if r.returncode == 0 and r.stdout.strip().endswith("ok"):
        return
    if r.returncode < 0:
        raise MeshFileError(f"{shown}: a damaged .vdb file (OpenVDB's reader crashed on it: signal "
                            f"{-r.returncode}); nothing was read")
    last = [line for line in r.stderr.strip().splitlines() if line.strip()]
    what = last[-1] if last else f"exit {r.returncode}"
    if "MemoryError" in what or "bad_alloc" in what:
        what = f"it asks for more memory than a file of {size} bytes can justify"
    raise MeshFileError(f"{shown}: not a readable .vdb file ({' '.join(what.split())[:300]})")


def _physical_bytes():
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError):
        return 8 << 30


def load(path):
    """Read the first FloatGrid from a ``.vdb`` file, or raise MeshFileError.

    The file is copied once into a private folder; a child process reads that copy whole
    first (:func:`_check_in_child`), then this process reads the same bytes, with
    OpenVDB's delayed loading off, so that every leaf is read inside the ``try``.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    pyopenvdb.FloatGrid

    Raises
    ------
    MeshFileError
        If ``path`` is not a file, OpenVDB cannot read it, or it holds no float grid.
    """
    import shutil
    import tempfile

    p = Path(path)
    from ..io.atomic import check_source
    check_source(p)
    with tempfile.TemporaryDirectory(prefix="volcsg-vdb-") as folder:
        copy = Path(folder) / "grid.vdb"
        try:
            with open(p, "rb") as src, open(copy, "wb") as dst:
                size = os.fstat(src.fileno()).st_size
                if size > MAX_VDB_BYTES:
                    raise MeshFileError(f"{p}: {size} bytes, over the ceiling of {MAX_VDB_BYTES} for a .vdb file")
                shutil.copyfileobj(src, dst, 1 << 20)
        except OSError as e:
            raise MeshFileError(f"{p}: cannot read ({e.strerror})") from None
        _check_structure(copy, p)
        _check_in_child(copy, p)
        os.environ["OPENVDB_DISABLE_DELAYED_LOAD"] = "1"     # every leaf read now, inside the try
        try:
            grids, _ = _vdb.readAll(str(copy))
        except (RuntimeError, ValueError, KeyError, IOError, LookupError, ArithmeticError) as e:
            raise MeshFileError(f"{p}: not a readable .vdb file ({' '.join(str(e).split())[:300]})") from None
    floats = [g for g in grids if isinstance(g, _vdb.FloatGrid)]
    if not floats:
        raise MeshFileError(f"{p}: holds no float grid")
    g = floats[0]
    label = f"grid {g.name!r}" if g.name else "its grid"
    if not math.isfinite(float(g.background)):
        raise MeshFileError(f"{p}: {label} has the background value {g.background}, not a finite number")
    from ..errors import ParameterError
    try:
        check_voxel_size(voxel_size(g), f"{label}'s voxel size")
    except ParameterError as e:
        raise MeshFileError(f"{p}: {e}") from None
    return g


def level_set_from_mesh(vertices, faces, voxel_size, band):
    """OpenVDB's mesh-to-level-set converter (``createLevelSetFromPolygons``).

    Parameters
    ----------
    vertices : (V, 3) ndarray of float
        World units.
    faces : (F, 3) ndarray of int
        A closed surface (OpenVDB finds inside and outside by flood fill, so the
        winding does not matter; holes do).
    voxel_size : float
        Lattice spacing, world units (index 0 at the world origin).
    band : float
        Half-width of the narrow band, voxels.

    Returns
    -------
    pyopenvdb.FloatGrid
        A level set, OpenVDB's sign (negative inside), background ``band * voxel_size``.
    """
    return _vdb.FloatGrid.createLevelSetFromPolygons(
        np.ascontiguousarray(vertices, dtype=np.float32),
        triangles=np.ascontiguousarray(faces, dtype=np.int32),
        transform=_vdb.createLinearTransform(voxelSize=float(voxel_size)), halfWidth=float(band))


def is_level_set(grid):
    """Whether ``grid`` is marked as a level set (its grid class)."""
    return grid.gridClass == _vdb.GridClass.LEVEL_SET


def lattice(grid):
    """The active index box of ``grid`` as a lattice in world units, or None if empty.

    Returns
    -------
    lo : (3,) ndarray of int64
        Index of the first active voxel corner of the box.
    dims : tuple of int
        Voxels of the box along each axis.
    spacing : (3,) ndarray of float64
        World step per index step along each axis.
    origin : (3,) ndarray of float64
        World position of index ``lo``.

    Raises
    ------
    ParameterError
        If the grid's transform is not linear and axis-aligned (a frustum, a rotation).
    """
    from ..errors import ParameterError
    box = active_bbox(grid)
    if box is None:
        return None
    t = grid.transform
    o = np.array(t.indexToWorld((0.0, 0.0, 0.0)))
    axes = np.array([np.array(t.indexToWorld(tuple(float(x) for x in np.eye(3)[k]))) - o for k in range(3)])
    if not t.isLinear or np.any(np.abs(axes - np.diag(np.diag(axes))) > 1e-9 * np.abs(axes).max()) \
            or np.any(np.diag(axes) <= 0):
        raise ParameterError(f"grid {grid.name!r}: only axis-aligned linear transforms are supported")
    lo, hi = box
    return lo, tuple(int(d) for d in hi - lo + 1), np.diag(axes).copy(), o + lo * np.diag(axes)
