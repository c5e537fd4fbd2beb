"""Meshes and volume files as Shapes: the builders of :class:`~volcsg.shapes.volume.Volume`.

:func:`from_mesh` (a closed mesh, or an open one closed first, through OpenVDB's
mesh-to-level-set converter) and :func:`load_volume` (a ``.vdb`` level set or fog
volume, a ``.npy`` array or an ``.nrrd`` file, read slab by slab), and
:func:`volume_from_grid` (an OpenVDB grid in memory).  Only :mod:`volcsg.sampling.vdb`
touches OpenVDB; the Volume itself (block-sparse storage, intervals) is
:mod:`volcsg.shapes.volume`'s.
"""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING
import os

import numpy as np
from numpy.typing import ArrayLike

from ..errors import MeshFileError, ParameterError
from ..shapes.base import number, positive, vec3
from ..shapes.volume import MAX_BAND, MAX_SAMPLES, SLAB_BYTES, check_dims, volume_from_slabs

if TYPE_CHECKING:        # for the annotations only
    from ..meshing.mesh import Mesh
    from ..shapes.volume import Volume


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


def check_closed(faces, name, closed=False):
    """Raise a ParameterError unless ``faces`` form a closed, edge-manifold, consistently
    wound surface (what OpenVDB's converter needs to know inside from outside).  The
    advice fits the fault: holes are closed by ``volcsg fill`` (``close = true``), which
    ``closed`` says was done already; non-manifold or misoriented edges are no holes."""
    from ..meshing.topology import edge_counts
    if len(faces) < 4:
        raise ParameterError(f"{name}: {len(faces)} triangles cannot enclose a solid")
    boundary, nonmanifold, misoriented = edge_counts(faces)
    problems = [f"{n} {what} edges" for n, what in
                ((boundary, "open"), (nonmanifold, "non-manifold"), (misoriented, "misoriented")) if n]
    if not problems:
        return
    if nonmanifold or misoriented:
        advice = ("non-manifold or misoriented edges are no holes that filling closes: repair them first "
                  "(MeshLab: Filters > Cleaning and Repairing > Repair non Manifold Edges, Re-Orient all faces "
                  "coherently)")
    elif closed:
        advice = "closing its holes (close = true) left these open: check the mesh in MeshLab"
    else:
        advice = "close it first with `volcsg fill`, or `close = true` on the scene's mesh object"
    raise ParameterError(f"{name}: not a closed manifold mesh ({', '.join(problems)}); {advice}")


def from_mesh(mesh: Mesh | str | os.PathLike, voxel_size: float | None = None, band: int = 3, close: bool = False) -> Volume:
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
    check_closed(f, name, closed=close)
    band = positive(band, "band")
    if not 2 <= band <= MAX_BAND:
        raise ParameterError(f"band must be between 2 and {MAX_BAND} voxels, got {band!r}")
    if not h >= 1e-9 * max(float((hi - lo).max()), 1e-300):
        raise ParameterError(f"voxel_size {h:.3g} is below 1e-9 of the mesh's extent")
    check_dims(np.ceil((hi - lo) / h) + 2 * band + 2, name)
    _check_band_memory(v, f, h, band, name)
    from . import vdb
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
    from . import vdb
    try:
        info = vdb.lattice(grid)
    except ParameterError as e:
        raise ParameterError(f"{source}: {e}") from None
    if info is None:
        raise ParameterError(f"{source}: the grid has no active voxels")
    lo, dims, spacing, origin = info
    dims = check_dims(dims, source)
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
    low = min(mn, bg) if inside == "high" else max(mx, bg)
    if (inside == "high" and iso <= low) or (inside == "low" and iso >= low):
        # every voxel inside: the whole lattice as a box (the other side is refused below)
        raise ParameterError(f"{source}: iso {iso:g} lies {'below' if inside == 'high' else 'above'} the data's "
                             f"range ({min(mn, bg):g} .. {max(mx, bg):g}): every voxel would be inside")
    raw = _grid_reader(grid, lo, dims)

    def reader(k0, k1):                # a NaN voxel is refused, as in .npy and NRRD data
        a = raw(k0, k1)
        if not np.all(np.isfinite(a)):
            raise ParameterError(f"{source}: holds NaN or infinite values (layers {k0}..{k1 - 1})")
        return a
    return _density_volume(dims, reader, spacing, origin, iso, inside, source, beyond=bg)


def _grid_reader(grid, lo, dims):
    """Slabs of ``grid``'s raw values (OpenVDB's sign) over its active box."""
    from . import vdb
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


def load_volume(path: str | os.PathLike, iso: float | None = None, spacing: float | ArrayLike = 1.0,
                origin: ArrayLike = (0.0, 0.0, 0.0), inside: str = "high") -> Volume:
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
    from ..io.atomic import check_source
    check_source(path)
    ext = path.suffix.lower()
    if ext == ".vdb":
        from . import vdb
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
    dims = check_dims(a.shape, str(path))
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
