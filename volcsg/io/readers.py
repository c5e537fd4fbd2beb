"""Strict checks of mesh files before MeshLab reads them (PLY, OBJ, OFF, STL).

MeshLab's readers trust their input: a face that indexes a vertex the file does not
hold crashes the process, a header that claims 10^12 elements allocates or loops for
minutes, a non-finite coordinate is dropped and shifts the indices.  As trusted
format libraries do, each ``check_<fmt>(path)`` here reads the file once, at most
what it needs, and rejects it early with a :class:`~volcsg.errors.MeshFileError`
naming the file and the line or byte offset: claimed counts are compared with the
file's size before anything is allocated from them, every number is numeric and
every coordinate finite, every face index is in range.  A file that passes is one
MeshLab reads safely; :func:`check_mesh_file` picks the check by extension.
"""
from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from ..errors import MeshFileError

HEADER_LIMIT = 64 * 1024          # PLY headers must end within this many bytes
CHUNK_RECORDS = 1 << 18           # binary records checked per numpy chunk

_PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
              "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
              "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}
_PLY_FORMATS = {"ascii": None, "binary_little_endian": "<", "binary_big_endian": ">"}
_FACE_LISTS = ("vertex_indices", "vertex_index")
_OFF_KEY = re.compile(r"^(ST)?C?N?C?OFF$")


def _fail(path, where, what):
    """A one-line MeshFileError: ``<path>: cannot read mesh: <where>: <what>``."""
    what = " ".join(str(what).split())
    raise MeshFileError(f"{path}: cannot read mesh: {where}: {what}" if where else
                        f"{path}: cannot read mesh: {what}")


def _number(path, where, tok):
    """``tok`` as a finite float, or a MeshFileError naming ``where``."""
    try:
        x = float(tok)
    except ValueError:
        _fail(path, where, f"{_show(tok)} is not a number")
    if not math.isfinite(x):
        _fail(path, where, f"has a NaN or infinite coordinate ({_show(tok)})")
    return x


def _numbers(path, where, toks):
    """Check that every token is a finite number (a fast path, then one by one)."""
    try:
        total = sum(map(float, toks))
        if total - total == 0:
            return
    except ValueError:
        pass
    for t in toks:
        _number(path, where, t)


def _integer(path, where, tok):
    """``tok`` as an int (decimal digits, optional sign), or a MeshFileError."""
    try:
        return int(tok)
    except ValueError:
        _fail(path, where, f"{_show(tok)} is not an integer")


def _show(tok):
    """A short printable form of a token for a message."""
    if isinstance(tok, bytes):
        tok = tok.decode("latin-1")
    tok = tok.encode("unicode_escape").decode("ascii")
    return repr(tok[:40] + ("..." if len(tok) > 40 else ""))


def _lines(path):
    """``(line number, tokens)`` of a text file's non-blank lines, comments (#) cut."""
    with open(path, "rb") as fh:
        for no, raw in enumerate(fh, 1):
            raw = raw.split(b"#", 1)[0]
            toks = raw.split()
            if toks:
                yield no, toks


# ----------------------------------------------------------------------------- PLY
def _ply_header(path, head):
    """Parse a PLY header: ``(format, elements, data offset, header lines)``.

    ``elements`` is a list of ``(name, count, props)``; a prop is ``(name, type)`` or
    ``(name, (count type, item type))`` for a list."""
    end = re.search(rb"(?m)^end_header[ \t]*\r?\n", head)
    magic = head.split(b"\n", 1)[0].strip() == b"ply"
    if not magic or end is None:
        where = "line 1" if not magic else f"first {HEADER_LIMIT} bytes"
        _fail(path, where, "not a PLY file (expected 'ply' ... 'end_header')"
              if where == "line 1" else "no 'end_header' (header too long or truncated)")
    lines = head[:end.start()].decode("latin-1").splitlines()
    fmt, elements = None, []
    for no, line in enumerate(lines[1:], 2):
        t = line.split()
        if not t or t[0] in ("comment", "obj_info"):
            continue
        if t[0] == "format" and len(t) == 3 and t[1] in _PLY_FORMATS and t[2] == "1.0" and fmt is None:
            fmt = t[1]
        elif t[0] == "element" and len(t) == 3:
            count = _integer(path, f"line {no}", t[2])
            if count < 0:
                _fail(path, f"line {no}", f"element {t[1]!r} has a negative count {count}")
            elements.append((t[1], count, []))
        elif t[0] == "property" and elements and len(t) == 3 and t[1] in _PLY_TYPES:
            elements[-1][2].append((t[2], _PLY_TYPES[t[1]]))
        elif (t[0] == "property" and elements and len(t) == 5 and t[1] == "list"
              and _PLY_TYPES.get(t[2], "f")[0] in "iu" and _PLY_TYPES.get(t[3], "f")[0] in "iu"):
            elements[-1][2].append((t[4], (_PLY_TYPES[t[2]], _PLY_TYPES[t[3]])))
        else:
            _fail(path, f"line {no}", f"bad PLY header line {_show(line)}")
    if fmt is None:
        _fail(path, "line 2", "no 'format ascii|binary_little_endian|binary_big_endian 1.0' line")
    return fmt, elements, end.end(), len(lines) + 1


def _ply_vertex_faces(path, elements):
    """Vertex count, and check the vertex element holds x, y, z."""
    nv = next((c for n, c, _ in elements if n == "vertex"), 0)
    for name, count, props in elements:
        if count and not props:
            _fail(path, "header", f"element {name!r} has {count} records and no properties")
        if name == "vertex":
            names = [p for p, _ in props]
            if not all(k in names for k in "xyz"):
                _fail(path, "header", "element 'vertex' lacks an x, y or z property")
    return nv


def check_ply(path):
    """Check a PLY file (ascii or binary) before it is read.

    Parameters
    ----------
    path : str or Path
        The file.

    Raises
    ------
    MeshFileError
        The header breaks the grammar (``ply``, ``format ... 1.0``, ``element`` and
        ``property`` lines, ``end_header`` within the first 64 KiB), an element count
        is negative or larger than the file can hold, a face indexes a vertex that is
        not there, or a coordinate is non-finite or not a number.  The message names
        the file and the line (ascii) or byte offset (binary).
    """
    path = Path(path)
    with open(path, "rb") as fh:
        head = fh.read(HEADER_LIMIT)
    fmt, elements, offset, nlines = _ply_header(path, head)
    nv = _ply_vertex_faces(path, elements)
    if fmt == "ascii":
        _ply_ascii(path, elements, offset, nlines, nv)
    else:
        _ply_binary(path, elements, offset, nv, _PLY_FORMATS[fmt])


def _ply_ascii(path, elements, offset, nlines, nv):
    """Check the records of an ascii PLY, one line per record, token by token."""
    size = path.stat().st_size
    need = sum(c for _, c, _ in elements)
    if need > (size - offset + 1) // 2:
        _fail(path, "header", f"claims {need} records, more than the {size - offset} bytes after the "
                              f"header can hold")
    with open(path, "rb") as fh:
        fh.seek(offset)
        lines = enumerate(fh, nlines + 1)
        for name, count, props in elements:
            for _ in range(count):
                no, raw = next(lines, (None, None))
                while raw is not None and not raw.strip():
                    no, raw = next(lines, (None, None))
                if raw is None:
                    _fail(path, "end of file", f"truncated: element {name!r} has fewer than {count} records")
                _ply_ascii_record(path, f"line {no}", raw.split(), name, props, nv)


def _ply_ascii_record(path, where, toks, element, props, nv):
    """Check one ascii PLY record's tokens against its properties."""
    i = 0
    for pname, ptype in props:
        if i >= len(toks):
            _fail(path, where, f"too few values for element {element!r}")
        if isinstance(ptype, tuple):
            n = _integer(path, where, toks[i])
            vals = toks[i + 1:i + 1 + n]
            if n < 0 or len(vals) < n:
                _fail(path, where, f"bad list length {n}")
            ints = [_integer(path, where, t) for t in vals] if ptype[1][0] in "iu" else vals
            if element == "face" and pname in _FACE_LISTS:
                if n < 3:
                    _fail(path, where, f"a face with {n} vertices")
                bad = [k for k in ints if not 0 <= k < nv]
                if bad:
                    _fail(path, where, f"face index {bad[0]} out of range (the file has {nv} vertices)")
            i += 1 + n
        else:
            if ptype[0] == "f":
                _number(path, where, toks[i])
            else:
                _integer(path, where, toks[i])
            i += 1
    if i != len(toks):
        _fail(path, where, f"{len(toks) - i} value(s) too many for element {element!r}")


def _ply_binary(path, elements, offset, nv, order):
    """Check the sizes, coordinates and face indices of a binary PLY."""
    size = path.stat().st_size
    minimum = offset + sum(c * _ply_min_record(name, props) for name, c, props in elements)
    if minimum > size:
        _fail(path, f"byte {size}", f"truncated or bad counts: the header needs at least {minimum} bytes, "
                                    f"the file has {size}")
    pos = offset
    with open(path, "rb") as fh:
        for name, count, props in elements:
            fh.seek(pos)
            if all(not isinstance(t, tuple) for _, t in props):
                pos = _ply_fixed(path, fh, pos, name, count, props, order)
            else:
                pos = _ply_lists(path, fh, pos, name, count, props, order, nv)
    if pos != size:
        _fail(path, f"byte {pos}", f"{size - pos} byte(s) after the last element (bad counts or types)")


def _ply_min_record(name, props):
    """The fewest bytes one record of an element can take (a face has >= 3 indices)."""
    n = 0
    for pname, t in props:
        if isinstance(t, tuple):
            n += int(t[0][1]) + (3 * int(t[1][1]) if name == "face" and pname in _FACE_LISTS else 0)
        else:
            n += int(t[1])
    return n


def _ply_fixed(path, fh, pos, name, count, props, order):
    """Check a fixed-size binary element (vertex coordinates finite); its end offset."""
    dt = np.dtype([(f"p{k}", order + t) for k, (_, t) in enumerate(props)])
    coords = [f"p{k}" for k, (p, t) in enumerate(props) if name == "vertex" and p in "xyz" and t[0] == "f"]
    done = 0
    while done < count and coords:
        rec = np.frombuffer(fh.read(dt.itemsize * min(CHUNK_RECORDS, count - done)), dt)
        for c in coords:
            bad = np.flatnonzero(~np.isfinite(rec[c]))
            if bad.size:
                _fail(path, f"byte {pos + (done + bad[0]) * dt.itemsize}",
                      f"vertex {done + bad[0]} has a NaN or infinite coordinate")
        done += len(rec)
    return pos + dt.itemsize * count


def _ply_lists(path, fh, pos, name, count, props, order, nv):
    """Check an element with list properties in numpy chunks of records whose lists
    have the first record's lengths (the usual case: all faces triangles), shrinking
    the chunk where the lengths change; its end offset."""
    size = path.stat().st_size
    done, chunk = 0, 64
    while done < count:
        k = _ply_guess_lengths(path, fh, props, order, pos, size - pos)
        dt = np.dtype(_ply_list_dtype(props, k, order))
        if pos + dt.itemsize > size:
            _fail(path, f"byte {pos}", f"truncated: element {name!r} record {done} runs past the "
                                       f"end of the file ({size} bytes)")
        fh.seek(pos)
        buf = fh.read(dt.itemsize * min(chunk, count - done))
        rec = np.frombuffer(buf[:len(buf) - len(buf) % dt.itemsize], dt)
        ok = np.ones(len(rec), bool)
        for j, (_, t) in enumerate(props):
            if isinstance(t, tuple):
                ok &= rec[f"n{j}"] == k[j]
        good = len(rec) if ok.all() else int(np.argmin(ok))
        if good == 0:
            _fail(path, f"byte {pos}", f"truncated: element {name!r} record {done}")
        _ply_check_faces(path, rec[:good], pos, dt.itemsize, done, name, props, nv)
        pos += good * dt.itemsize
        done += good
        chunk = min(CHUNK_RECORDS, 2 * chunk) if good == len(rec) else 64
    return pos


def _ply_guess_lengths(path, fh, props, order, pos, left):
    """The list lengths of the record at byte ``pos``; a length that is negative or
    runs past the ``left`` bytes of the file is an error."""
    k, at = {}, 0
    for j, (_, t) in enumerate(props):
        if not isinstance(t, tuple):
            at += int(t[1])
            continue
        cdt = np.dtype(order + t[0])
        fh.seek(pos + at)
        raw = fh.read(cdt.itemsize)
        if len(raw) < cdt.itemsize:
            _fail(path, f"byte {pos + at}", "truncated: a list runs past the end of the file")
        k[j] = int(np.frombuffer(raw, cdt)[0])
        if k[j] < 0 or at + cdt.itemsize + k[j] * int(t[1][1]) > left:
            _fail(path, f"byte {pos + at}", f"list length {k[j]} is negative or runs past the end of the file")
        at += cdt.itemsize + k[j] * int(t[1][1])
    return k


def _ply_list_dtype(props, k, order):
    """A structured dtype for records whose lists have the lengths ``k``."""
    fields = []
    for j, (_, t) in enumerate(props):
        if isinstance(t, tuple):
            fields.append((f"n{j}", order + t[0]))
            if k.get(j, 0):
                fields.append((f"l{j}", order + t[1], (k[j],)))
        else:
            fields.append((f"p{j}", order + t))
    return fields


def _ply_check_faces(path, rec, pos, itemsize, first, name, props, nv):
    """Face lists in ``rec`` have >= 3 indices, all in ``[0, nv)``."""
    if name != "face":
        return
    for j, (pname, t) in enumerate(props):
        if not (isinstance(t, tuple) and pname in _FACE_LISTS):
            continue
        if f"l{j}" not in rec.dtype.names or rec.dtype[f"l{j}"].shape[0] < 3:
            _fail(path, f"byte {pos}", f"face {first} has fewer than 3 vertices")
        idx = rec[f"l{j}"].astype(np.int64)
        bad = np.flatnonzero(((idx < 0) | (idx >= nv)).any(axis=1))
        if bad.size:
            r = int(bad[0])
            v = idx[r][(idx[r] < 0) | (idx[r] >= nv)][0]
            _fail(path, f"byte {pos + r * itemsize}",
                  f"face {first + r} index {v} out of range (the file has {nv} vertices)")


# ----------------------------------------------------------------------------- OBJ
_OBJ_IGNORED = {b"o", b"g", b"s", b"usemtl", b"mtllib"}


def check_obj(path):
    """Check a Wavefront OBJ file line by line before it is read.

    ``v x y z [w]`` or ``v x y z r g b``, ``vn x y z``, ``vt u [v [w]]`` and ``f``
    with ``v``, ``v/vt``, ``v//vn`` or ``v/vt/vn`` corners are checked; ``o``, ``g``,
    ``s``, ``usemtl``, ``mtllib``, comments and blank lines are skipped.

    Parameters
    ----------
    path : str or Path
        The file.

    Raises
    ------
    MeshFileError
        A line has another keyword (named), a number is not numeric or not finite, a
        face has fewer than 3 corners or indexes a vertex, texture coordinate or
        normal the file does not hold (negative indices count back from the last one
        defined so far).  The message names the file and the line.
    """
    path = Path(path)
    counts = {b"v": 0, b"vt": 0, b"vn": 0}
    sizes = {b"v": (3, 4, 6, 7), b"vn": (3,), b"vt": (1, 2, 3)}
    late = {}                       # kind -> (largest positive index, its line): checked at the end
    for no, toks in _lines(path):
        key = toks[0]
        if key in sizes:
            if len(toks) - 1 not in sizes[key]:
                _fail(path, f"line {no}", f"{key.decode()} takes {' or '.join(map(str, sizes[key]))} "
                                          f"numbers, got {len(toks) - 1}")
            _numbers(path, f"line {no}", toks[1:])
            counts[key] += 1
        elif key == b"f":
            _obj_face(path, no, toks[1:], counts, late)
        elif key == b"mtllib":
            _obj_mtllib(path, no, toks[1:])
        elif key not in _OBJ_IGNORED:
            _fail(path, f"line {no}", f"unsupported OBJ keyword {_show(key)}")
    for kind, (i, no) in late.items():
        if i > counts[kind]:
            _fail(path, f"line {no}", f"face index {i} out of range (the file has {counts[kind]} "
                                      f"{ {b'v': 'vertices', b'vt': 'texture coordinates', b'vn': 'normals'}[kind]})")


MAX_MTL_BYTES = 16 * 1024 ** 2   # the largest material library MeshLab is let read


def _obj_mtllib(path, no, names):
    """A material library MeshLab would read must be a plain file of sane size (not
    /dev/zero, a pipe or a directory); a missing one MeshLab skips."""
    for name in names:
        lib = Path(path).parent / name.decode("latin-1")
        if lib.exists() and (not lib.is_file() or lib.stat().st_size > MAX_MTL_BYTES):
            _fail(path, f"line {no}", f"material library {_show(name)} is not a plain file of at most "
                                      f"{MAX_MTL_BYTES} bytes")


def _obj_face(path, no, corners, counts, late):
    """Check one OBJ face's corners; positive indices go to ``late``."""
    if len(corners) < 3:
        _fail(path, f"line {no}", f"a face with {len(corners)} corners")
    if _obj_face_fast(corners, late, no):
        return
    form = None
    for c in corners:
        parts = c.split(b"/")
        shape = tuple(bool(p) for p in parts)
        if len(parts) > 3 or not parts[0] or (form is not None and shape != form):
            _fail(path, f"line {no}", f"bad face corner {_show(c)}")
        form = shape
        for kind, p in zip((b"v", b"vt", b"vn"), parts):
            if not p:
                continue
            i = _integer(path, f"line {no}", p)
            if i == 0 or (i < 0 and -i > counts[kind]):
                _fail(path, f"line {no}", f"face index {i} out of range ({counts[kind]} "
                                          f"{kind.decode()} defined so far)")
            if i > late.get(kind, (0, 0))[0]:
                late[kind] = (i, no)


def _obj_face_fast(corners, late, no):
    """The usual face (positive indices, one corner form): checked and True, or False
    for :func:`_obj_face`'s corner-by-corner check."""
    first = corners[0].split(b"/")
    width = len(first)
    flat = b"/".join(corners).split(b"/")
    if (width > 3 or not first[0] or len(flat) != width * len(corners)
            or any(c.count(b"/") != width - 1 for c in corners)):
        return False
    for kind, j in zip((b"v", b"vt", b"vn"), range(width)):
        col = flat[j::width]
        if not first[j]:
            if any(col):
                return False
            continue
        if not all(c.isdigit() for c in col):
            return False
        ids = list(map(int, col))
        if min(ids) == 0:
            return False
        if max(ids) > late.get(kind, (0, 0))[0]:
            late[kind] = (max(ids), no)
    return True


# ----------------------------------------------------------------------------- OFF
def check_off(path):
    """Check an OFF file (``OFF``, ``COFF``, ``NOFF``, ``NCOFF``, ``STOFF``) before it is read.

    Parameters
    ----------
    path : str or Path
        The file.

    Raises
    ------
    MeshFileError
        The first word is not an OFF keyword, the counts are missing, negative or more
        than the file can hold, a vertex has fewer than 3 numbers or a non-finite or
        non-numeric one, a face has fewer than 3 corners or indexes a vertex that is
        not there, or data are missing or left over.  The message names the file and
        the line.
    """
    path = Path(path)
    lines = _lines(path)
    no, toks = next(lines, (1, [b""]))
    if not _OFF_KEY.match(toks[0].decode("latin-1")):
        _fail(path, f"line {no}", f"not an OFF file (first word {_show(toks[0])})")
    toks = toks[1:]
    if not toks:
        no, toks = next(lines, (no, []))
    if len(toks) not in (2, 3):
        _fail(path, f"line {no}", "expected the counts 'vertices faces [edges]'")
    nv, nf = (_integer(path, f"line {no}", t) for t in toks[:2])
    size = path.stat().st_size
    if nv < 0 or nf < 0 or 6 * nv + 8 * nf > size + 8:
        _fail(path, f"line {no}", f"counts {nv} vertices, {nf} faces: negative or more than the "
                                  f"{size} bytes of the file can hold")
    for k in range(nv + nf):
        no, toks = next(lines, (None, None))
        if toks is None:
            _fail(path, "end of file", f"truncated: {nv} vertices and {nf} faces claimed, "
                                       f"{k} records found")
        if k < nv:
            if len(toks) < 3:
                _fail(path, f"line {no}", f"a vertex needs 3 coordinates, got {len(toks)}")
            _numbers(path, f"line {no}", toks)
        else:
            _off_face(path, f"line {no}", toks, nv)
    extra = next(lines, None)
    if extra is not None:
        _fail(path, f"line {extra[0]}", "data after the last face (bad counts)")


def _off_face(path, where, toks, nv):
    """Check one OFF face line: ``n i1 .. in [colour]``."""
    n = _integer(path, where, toks[0])
    if n < 3 or len(toks) < 1 + n:
        _fail(path, where, f"a face with {n} corners and {len(toks) - 1} numbers")
    ids = [_integer(path, where, t) for t in toks[1:1 + n]]
    if min(ids) < 0 or max(ids) >= nv:
        i = next(i for i in ids if not 0 <= i < nv)
        _fail(path, where, f"face index {i} out of range (the file has {nv} vertices)")
    _numbers(path, where, toks[1 + n:])


# ----------------------------------------------------------------------------- STL
_STL_DT = np.dtype([("n", "<f4", (3,)), ("v", "<f4", (9,)), ("attr", "<u2")])


def check_stl(path):
    """Check an STL file, binary or ascii, before it is read.

    A file is binary when its size is ``84 + 50 n`` with ``n`` the triangle count in
    its header; otherwise it must be ascii STL (``solid``, then ``facet normal``,
    ``outer loop``, three ``vertex`` lines, ``endloop``, ``endfacet`` per facet, and
    ``endsolid``).

    Parameters
    ----------
    path : str or Path
        The file.

    Raises
    ------
    MeshFileError
        A binary file of the wrong size (truncated: the message says the expected and
        actual size) or with a non-finite coordinate, or an ascii file that breaks the
        grammar or has a non-numeric or non-finite number (the line is named).
    """
    path = Path(path)
    size = path.stat().st_size
    with open(path, "rb") as fh:
        head = fh.read(84)
    n = int(np.frombuffer(head[80:84], "<u4")[0]) if len(head) == 84 else -1
    if size == 84 + 50 * n:
        _stl_binary(path, n)
    elif head.lstrip().startswith(b"solid") and not re.search(rb"[\x00-\x08\x0e-\x1f\x7f-\xff]", head):
        _stl_ascii(path)
    elif n >= 0:
        _fail(path, f"byte {size}", f"truncated or bad binary STL: {n} triangles need "
                                    f"{84 + 50 * n} bytes, the file has {size}")
    else:
        _fail(path, "byte 0", f"not an STL file ({size} bytes)")


def _stl_binary(path, n):
    """Check a binary STL's triangle count and coordinates."""
    if n == 0:
        raise MeshFileError(f"{path}: holds no triangles")
    with open(path, "rb") as fh:
        fh.seek(84)
        done = 0
        while done < n:
            rec = np.frombuffer(fh.read(50 * min(CHUNK_RECORDS, n - done)), _STL_DT)
            bad = np.flatnonzero(~np.isfinite(rec["v"]).all(axis=1))
            if bad.size:
                _fail(path, f"byte {84 + 50 * (done + bad[0])}",
                      f"triangle {done + bad[0]} has a NaN or infinite coordinate")
            done += len(rec)


_STL_STEPS = ((b"facet", b"normal", 5), (b"outer", b"loop", 2), (b"vertex", None, 4),
              (b"vertex", None, 4), (b"vertex", None, 4), (b"endloop", None, 1), (b"endfacet", None, 1))


def _stl_step(path, where, toks, step):
    """Check one line of a facet against its expected form (step 0 to 6)."""
    word, second, ntok = _STL_STEPS[step]
    if toks[0] != word or len(toks) != ntok or (second is not None and toks[1] != second):
        form = " ".join(w.decode() for w in (word, second) if w)
        _fail(path, where, f"expected {form!r}, got {_show(b' '.join(toks))}")
    if word in (b"facet", b"vertex"):
        for t in toks[-3:]:
            _number(path, where, t)


def _stl_ascii(path):
    """Check an ascii STL's grammar and numbers, line by line."""
    state, facets = "solid", 0       # "solid": expect solid; "facet": facet or endsolid; int: step
    with open(path, "rb") as fh:
        for no, raw in enumerate(fh, 1):
            toks = raw.split()
            if not toks:
                continue
            if state == "solid":
                if toks[0] != b"solid":
                    _fail(path, f"line {no}", f"expected 'solid', got {_show(toks[0])}")
                state = "facet"
            elif state == "facet" and toks[0] == b"endsolid":
                state = "solid"
            else:
                step = 0 if state == "facet" else state
                _stl_step(path, f"line {no}", toks, step)
                state = "facet" if step == len(_STL_STEPS) - 1 else step + 1
                facets += state == "facet"
    if state != "solid":
        _fail(path, "end of file", "truncated ascii STL (no 'endsolid' after the last facet)")
    if facets == 0:
        raise MeshFileError(f"{path}: holds no triangles")


CHECKS = {".ply": check_ply, ".obj": check_obj, ".off": check_off, ".stl": check_stl}


def check_mesh_file(path):
    """Run the strict check for ``path``'s format (by extension, case-insensitive).

    Parameters
    ----------
    path : str or Path
        A ``.ply``, ``.obj``, ``.off`` or ``.stl`` file that exists and is not empty.

    Raises
    ------
    MeshFileError
        From the format's ``check_<fmt>``; the message names the file and says what is
        wrong, on one line.
    """
    path = Path(path)
    check = CHECKS.get(path.suffix.lower())
    if check is None:
        raise MeshFileError(f"{path}: unknown mesh format {path.suffix.lower()!r}")
    try:
        check(path)
    except (UnicodeDecodeError, OSError) as e:
        if isinstance(e, MeshFileError):
            raise
        raise MeshFileError(f"{path}: cannot read mesh: {' '.join(str(e).split())}") from None
