"""A strict reader of NRRD volumes (the format of 3D Slicer, ITK and most CT tools).

Only what a 3-D scalar volume needs: attached data (no ``data file``), encodings
``raw`` and ``gzip``, the fixed-size numeric types, ``sizes``, ``spacings`` or a
diagonal ``space directions``, ``space origin`` and ``endian``.  Raw data is
memory-mapped; gzip data is streamed into an anonymous temporary file (at most the
size the header announces, and at most 500x the compressed size, so a gzip bomb
cannot fill the disk) and memory-mapped
from there.  The array is returned indexed ``[x, y, z]`` (NRRD stores x fastest).
"""
from __future__ import annotations

import gzip
import math
import re
import tempfile
import zlib
from pathlib import Path

import numpy as np

from ..errors import MeshFileError

MAX_HEADER = 1 << 16      # bytes of header text
MAX_RATIO = 500           # gzip data may inflate to at most 500x its size (CT data: 2-20x, label masks more)
TYPES = {
    "u1": ("uchar", "unsigned char", "uint8", "uint8_t"),
    "i1": ("signed char", "int8", "int8_t"),
    "i2": ("short", "short int", "signed short", "signed short int", "int16", "int16_t"),
    "u2": ("ushort", "unsigned short", "unsigned short int", "uint16", "uint16_t"),
    "i4": ("int", "signed int", "int32", "int32_t"),
    "u4": ("uint", "unsigned int", "uint32", "uint32_t"),
    "i8": ("longlong", "long long", "long long int", "signed long long", "int64", "int64_t"),
    "u8": ("ulonglong", "unsigned long long", "unsigned long long int", "uint64", "uint64_t"),
    "f4": ("float",),
    "f8": ("double",),
}
_DTYPE = {name: code for code, names in TYPES.items() for name in names}


def _header(path):
    """``(fields, data offset)``: the header's ``field: value`` lines, lower-cased keys."""
    with open(path, "rb") as fh:
        head = fh.read(MAX_HEADER)
    if not re.match(rb"NRRD000[1-5]\r?\n", head):
        raise MeshFileError(f"{path}: not a NRRD file (no 'NRRD000n' magic line)")
    end = re.search(rb"\r?\n\r?\n", head)
    if end is None:
        raise MeshFileError(f"{path}: no end of header (blank line) in the first {MAX_HEADER} bytes")
    fields = {}
    for no, raw in enumerate(head[:end.start()].split(b"\n")[1:], start=2):
        line = raw.decode("ascii", "replace").strip()
        if not line or line.startswith("#") or ":=" in line:
            continue
        key, sep, value = line.partition(": ")
        if not sep:
            raise MeshFileError(f"{path}: line {no}: not a 'field: value' line: {line[:60]!r}")
        fields[key.strip().lower()] = value.strip()
    return fields, end.end()


def _field(path, fields, key):
    if key not in fields:
        raise MeshFileError(f"{path}: header has no '{key}' field")
    return fields[key]


def _vector(path, text, key):
    try:
        return [float(t) for t in text.strip("()").split(",")]
    except ValueError:
        raise MeshFileError(f"{path}: '{key}' is not a vector: {text[:60]!r}") from None


def _geometry(path, fields, spacing, origin):
    """Spacing and origin from the header where it has them, else the arguments."""
    if "spacings" in fields:
        try:
            spacing = np.array([float(t) for t in fields["spacings"].split()])
        except ValueError:
            raise MeshFileError(f"{path}: 'spacings' is not three numbers: {fields['spacings']!r}") from None
    elif "space directions" in fields:
        dirs = [_vector(path, t, "space directions") for t in fields["space directions"].split()]
        m = np.array(dirs)
        if m.shape != (3, 3) or np.any(np.abs(m - np.diag(np.diag(m))) > 1e-9 * np.abs(m).max()):
            raise MeshFileError(f"{path}: only axis-aligned 'space directions' are supported")
        spacing = np.diag(m).copy()
    if "space origin" in fields:
        origin = np.array(_vector(path, fields["space origin"], "space origin"))
    spacing = np.asarray(spacing, dtype=np.float64)
    if spacing.shape != (3,) or not np.all(np.isfinite(spacing)) or np.any(spacing <= 0):
        raise MeshFileError(f"{path}: spacings must be three positive numbers, got {spacing.tolist()}")
    origin = np.asarray(origin, dtype=np.float64)
    if origin.shape != (3,) or not np.all(np.isfinite(origin)):
        raise MeshFileError(f"{path}: space origin must be three finite numbers, got {origin.tolist()}")
    return spacing, origin


def _layout(path, fields):
    """``(dtype, sizes)`` from the header."""
    if "data file" in fields or "datafile" in fields:
        raise MeshFileError(f"{path}: detached data ('data file') is not supported; attach it to the header")
    if _field(path, fields, "dimension") != "3":
        raise MeshFileError(f"{path}: a volume has dimension 3, got {fields['dimension']!r}")
    kind = _field(path, fields, "type").lower()
    if kind not in _DTYPE:
        raise MeshFileError(f"{path}: unsupported type {kind!r}")
    try:
        sizes = [int(t) for t in _field(path, fields, "sizes").split()]
    except ValueError:
        raise MeshFileError(f"{path}: 'sizes' is not three integers: {fields['sizes']!r}") from None
    if len(sizes) != 3 or min(sizes) < 1:
        raise MeshFileError(f"{path}: 'sizes' must be three positive integers, got {sizes}")
    dtype = np.dtype(_DTYPE[kind])
    if dtype.itemsize > 1:
        endian = fields.get("endian", "little").lower()
        if endian not in ("little", "big"):
            raise MeshFileError(f"{path}: endian must be little or big, got {endian!r}")
        dtype = dtype.newbyteorder("<" if endian == "little" else ">")
    return dtype, sizes


def _inflate(path, offset, nbytes):
    """The gzip data after ``offset`` inflated into an anonymous temporary file."""
    out = tempfile.TemporaryFile()
    left = nbytes
    try:
        with open(path, "rb") as fh:
            fh.seek(offset)
            with gzip.GzipFile(fileobj=fh) as gz:
                while left > 0:
                    chunk = gz.read(min(left, 1 << 24))
                    if not chunk:
                        break
                    out.write(chunk)
                    left -= len(chunk)
                extra = gz.read(1)
    except (OSError, EOFError, zlib.error) as e:
        out.close()
        raise MeshFileError(f"{path}: gzip data is corrupt ({' '.join(str(e).split())})") from None
    if left or extra:
        out.close()
        raise MeshFileError(f"{path}: gzip data holds {'less' if left else 'more'} than the "
                            f"{nbytes} bytes the header announces")
    out.flush()
    return out


def read_nrrd(path, spacing=(1.0, 1.0, 1.0), origin=(0.0, 0.0, 0.0), max_samples=1 << 34):
    """Read a 3-D NRRD volume as a read-only array indexed ``[x, y, z]``.

    Parameters
    ----------
    path : str or Path
    spacing, origin : (3,) array_like of float
        Used where the header gives none.
    max_samples : int
        Ceiling on the announced sample count, checked before any data is read.

    Returns
    -------
    array : (nx, ny, nz) memory-mapped ndarray
    spacing, origin : (3,) ndarray of float64

    Raises
    ------
    MeshFileError
        Anything outside the supported subset, a header that is not NRRD, data shorter
        or longer than announced, corrupt gzip data; the message names the file.
    """
    path = Path(path)
    fields, offset = _header(path)
    dtype, sizes = _layout(path, fields)
    if math.prod(sizes) > max_samples:
        shown = [s if s < 10 ** 12 else f"{str(s)[:4]}...({len(str(s))} digits)" for s in sizes]
        raise MeshFileError(f"{path}: {shown} samples exceed the ceiling ({max_samples:.3g})")
    spacing, origin = _geometry(path, fields, spacing, origin)
    nbytes = int(np.prod(sizes)) * dtype.itemsize
    encoding = _field(path, fields, "encoding").lower()
    shape = tuple(reversed(sizes))            # z slowest in the file
    if encoding == "raw":
        if path.stat().st_size - offset != nbytes:
            raise MeshFileError(f"{path}: raw data has {path.stat().st_size - offset} bytes; "
                                f"the header announces {nbytes}")
        data = np.memmap(path, dtype=dtype, mode="r", offset=offset, shape=shape)
    elif encoding in ("gzip", "gz"):
        packed = path.stat().st_size - offset
        if nbytes > MAX_RATIO * max(packed, 1):
            raise MeshFileError(f"{path}: {packed} gzip bytes announce {nbytes} bytes of data, "
                                f"over {MAX_RATIO}x (a gzip bomb?)")
        fh = _inflate(path, offset, nbytes)
        data = np.memmap(fh, dtype=dtype, mode="r", shape=shape)
    else:
        raise MeshFileError(f"{path}: unsupported encoding {encoding!r} (raw or gzip)")
    return data.transpose(2, 1, 0), spacing, origin


def write_nrrd(path, array, spacing=(1.0, 1.0, 1.0), origin=(0.0, 0.0, 0.0)):
    """Write ``array [x, y, z]`` as a gzip NRRD with ``spacings`` and ``space origin``
    (for the shipped example volume and the tests)."""
    from .atomic import atomic_path
    a = np.asarray(array)
    kind = TYPES[a.dtype.str[1:]][0]
    head = (f"NRRD0004\ntype: {kind}\ndimension: 3\nsizes: {' '.join(map(str, a.shape))}\n"
            f"spacings: {' '.join(repr(float(s)) for s in spacing)}\n"
            f"space origin: ({','.join(repr(float(o)) for o in origin)})\n"
            f"endian: little\nencoding: gzip\n\n")
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:
            fh.write(head.encode("ascii"))
            fh.write(gzip.compress(np.ascontiguousarray(a.transpose(2, 1, 0)).astype(a.dtype.newbyteorder("<")).tobytes(), mtime=0))
