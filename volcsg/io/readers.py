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

OBJ and OFF text is first scanned with numpy a megabyte at a time (the "fast text
scan" below); only a file the scan cannot vouch for is read again line by line, and
that check words every message.  What MeshLab skips is skipped here too: OBJ
elements that are not triangles, and data after the last PLY element.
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
        # spaces and tabs only: str.split() also splits at a no-break space (0xa0 in
        # latin-1), where MeshLab's reader sees one word and crashed (a mutated header)
        t = [w for w in re.split(r"[ \t]+", line) if w]
        if not t or t[0] in ("comment", "obj_info"):
            continue
        if any(not w.isascii() or not w.isprintable() for w in t):
            _fail(path, f"line {no}", f"bad PLY header line {_show(line)} (a byte that is not printable ASCII)")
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

    Notes
    -----
    Data after the last element (trailing newlines, padding, a writer's extra bytes)
    are not read, ascii or binary: MeshLab stops after the last element too.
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
    # bytes after the last element (a newline, padding) are left alone: MeshLab ignores them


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


# ----------------------------------------------------------------------------- fast text scan
# The OBJ and OFF checks first try a vectorised scan of the file in chunks of whole
# lines: every byte is mapped to a class, and the grammar of numbers and face indices
# is checked on the class array (pairs of neighbouring classes, the few markers of a
# token, integer values of the face indices) with numpy.  The scan only decides
# "all good" or "not sure": on any doubt the line-by-line check runs from the start,
# so every error message is the line-by-line check's, naming the first bad line.
SCAN_CHUNK = 1 << 20          # bytes of text per vectorised step (whole lines; fits a cache)
SCAN_MAX_LINE = 200           # longer number lines go to the line-by-line check
SCAN_MAX_PYTHON_LINES = 1 << 16   # comments and other lines per chunk handled one by one

_W, _N, _D, _P, _S, _E, _SL, _X, _H = range(9)   # blank, newline, digit, . + - e / other #
_CLASS = bytearray([_X] * 256)
for _chars, _code in ((b" \t\r\x0b\x0c", _W), (b"\n", _N), (b"0123456789", _D), (b".", _P),
                      (b"+-", _S), (b"eE", _E), (b"/", _SL), (b"#", _H)):
    for _ch in _chars:
        _CLASS[_ch] = _code
_CLASS = bytes(_CLASS)


def _pairs(pairs):
    """The byte codes ``prev << 4 | cur`` of the allowed neighbouring classes."""
    return bytes(sorted({(p << 4) | q for p, q in pairs}))


# neighbours allowed in number lines ([+-]?(d+.?d*|.d+)([eE][+-]?d+)?) and face lines
_B = (_W, _N)
_PAIRS_OK = _pairs([(p, q) for p in _B for q in (*_B, _S, _D, _P)]
                   + [(_S, _D), (_S, _P), (_D, _D), (_D, _P), (_D, _E), (_P, _D), (_P, _E), (_E, _S),
                      (_E, _D)] + [(q, b) for q in (_D, _P) for b in _B]
                   + [(_D, _SL), (_SL, _D), (_SL, _SL)])
_PAIRS_PLAIN = bytes(x for x in _PAIRS_OK if x & 15 != _P or x >> 4 == _D)   # but '.' after no digit
_NEUTRAL, _NUMBERS, _CORNERS, _INTEGERS = range(4)     # line kinds of a scan


class _Unsure(Exception):
    """The vectorised scan cannot vouch for the file: check it line by line."""


def _chunks(path, offset=0):
    """Whole lines of the file from byte ``offset`` on, a chunk at a time, each ending
    in a newline and followed by 8 more (:class:`_Scan` reads past the end); a line
    longer than a chunk raises :class:`_Unsure`."""
    pad = b"\n" * 8
    with open(path, "rb") as fh:
        fh.seek(offset)
        rest = b""
        while True:
            data = fh.read(SCAN_CHUNK)
            if not data:
                if rest:
                    yield rest + b"\n" + pad
                return
            cut = data.rfind(b"\n") + 1
            if cut == 0:
                if len(rest) + len(data) > SCAN_CHUNK:
                    raise _Unsure
                rest += data
                continue
            yield b"".join([rest, memoryview(data)[:cut], pad])
            rest = data[cut:]


class _Scan:
    """One chunk of text as classes: ``a`` the bytes (8 more readable past the end),
    ``c`` their classes (comments cut to blanks; ``buf`` holds them), ``starts`` and
    ``ends`` of its lines (``ends`` at the newlines)."""

    def __init__(self, padded):
        self.padded = np.frombuffer(padded, np.uint8)         # the chunk and 8 newlines
        self.a = self.padded[:-8]
        self.buf = bytearray(memoryview(padded)[:-8]).translate(_CLASS)
        self.c = c = np.frombuffer(self.buf, np.uint8)
        self.ends = np.flatnonzero(c == _N)
        self.starts = np.concatenate([[0], self.ends[:-1] + 1])
        if self.buf.find(_H) < 0:
            return
        hashes = np.flatnonzero(c == _H)
        if len(hashes) > SCAN_MAX_PYTHON_LINES:
            raise _Unsure
        line = np.searchsorted(self.ends, hashes)
        first = np.concatenate([[True], line[1:] != line[:-1]])
        for h, i in zip(hashes[first], line[first]):
            c[h:self.ends[i]] = _W

    def tokens(self):
        """Tokens per line (runs of non-blank classes)."""
        c = self.c
        start = np.empty(len(c), bool)
        start[0] = c[0] > _N
        np.greater(c[1:], _N, out=start[1:])
        start[1:] &= c[:-1] <= _N
        first = np.flatnonzero(start)
        return np.diff(np.searchsorted(first, self.starts), append=len(first))

    def blank(self, lines):
        """Blank the bytes of ``lines`` (indices) but their newlines."""
        if len(lines) > SCAN_MAX_PYTHON_LINES:
            raise _Unsure
        for i in lines:
            self.c[self.starts[i]:self.ends[i]] = _W

    def check(self, kinds):
        """Check every pair of neighbouring classes, and the tokens of the lines of
        kind ``_NUMBERS`` against the number grammar; :class:`_Unsure` if not good."""
        c, buf = self.c, self.buf
        pairs = bytearray(len(c) - 1)
        p = np.frombuffer(pairs, np.uint8)
        np.left_shift(c[:-1], 4, out=p)
        p |= c[1:]
        odd = pairs.translate(None, _PAIRS_PLAIN)    # bad neighbours and '.' after no digit
        if odd.translate(None, _PAIRS_OK) or (_N << 4 | int(c[0])) not in _PAIRS_OK:
            raise _Unsure                         # an 'other' byte, or a bad neighbour
        if ((self.ends - self.starts > SCAN_MAX_LINE) & (kinds == _NUMBERS)).any():
            raise _Unsure
        if c[0] == _P or odd:
            dots = np.flatnonzero(c == _P)    # a '.' after no digit needs one after it
            if ((c[dots - 1] != _D) & ((c[dots + 1] <= _N) | (c[dots + 1] == _E))).any():
                raise _Unsure
        marks = buf.translate(None, bytes([_D, _S, _SL]))
        if any(bytes(m) in marks for m in ((_P, _P), (_E, _E), (_E, _P))):
            raise _Unsure                     # one '.' and one 'e' per number, in that order
        if buf.find(_E) >= 0:                 # exponents of at most 2 digits: never infinite
            exps = np.flatnonzero(c == _E)
            at = exps + 1 + (c[exps + 1] == _S)              # c[-1] is a newline: no overrun
            end = len(c) - 1
            if ((c[np.minimum(at + 1, end)] == _D) & (c[np.minimum(at + 2, end)] == _D)).any():
                raise _Unsure

    def runs(self, kinds, kind, allowed):
        """The digit runs (:class:`_Runs`) of the lines of ``kind``, whose bytes must
        all be of the ``allowed`` classes, or :class:`_Unsure`."""
        lines = np.flatnonzero(kinds == kind)
        if not len(lines):
            return _Runs(self.padded[:8], self.c[:0], self.buf.count(_SL))
        if lines[-1] - lines[0] + 1 == len(lines):        # one block of lines: views
            lo, hi = self.starts[lines[0]], self.ends[lines[-1]] + 1
            a, c = self.padded[lo:hi + 8], self.c[lo:hi]
            cb = self.buf[lo:hi]
            outside = self.buf.count(_SL, 0, lo) + self.buf.count(_SL, hi)
        else:
            mask = np.repeat(kinds == kind, self.ends - self.starts + 1)
            a, c = np.concatenate([self.a[mask], self.padded[-8:]]), self.c[mask]
            cb = bytes(c)
            outside = self.buf.count(_SL) - cb.count(_SL)
        if any(cb.find(k) >= 0 for k in (_P, _S, _E, _SL) if k not in allowed):
            raise _Unsure                     # other classes are refused by check()
        return _Runs(a, c, outside)


class _Runs:
    """The runs of digits in some whole lines of a scan: ``first`` (offsets), ``size``,
    ``lead`` (their first bytes), ``prev`` (the classes one, two and three bytes before
    each), ``outside`` (the number of '/' in the chunk's other lines); at most 7
    digits each, or :class:`_Unsure`."""

    def __init__(self, a, c, outside):
        self.a, self.c, self.outside = a, c, outside     # a: bytes, 8 readable past the end
        digit = c == _D
        edge = np.flatnonzero(np.diff(digit))          # the last byte before each change
        if len(c) and digit[0]:
            edge = np.concatenate([[-1], edge])
        self.first = edge[0::2] + 1
        self.size = edge[1::2] - edge[0::2]
        if len(self.size) and self.size.max() > 7:
            raise _Unsure
        self.lead = a[self.first]

    @property
    def prev(self):
        """The classes one, two and three bytes before each run (``c[-1]`` is a newline)."""
        return tuple(self.c.take(self.first - k, mode="wrap") for k in (1, 2, 3))

    def values(self, which):
        """Keys of the runs ``which`` (indices) that order them as their values do (no
        leading zeros): the digit count in the top byte, the digits below."""
        words = np.ndarray((len(self.a) - 7,), "<u8", self.a, 0, (1,))     # 8 bytes from each offset
        size = self.size[which].astype(np.uint64)
        digits = words[self.first[which]].byteswap() >> (np.uint64(64) - np.uint64(8) * size)
        return (size << np.uint64(56)) | digits

    def largest(self, part, bounds, present):
        """Per part ``j`` (``part`` gives each run's, ``present`` the parts there are):
        ``bounds[j]`` if no run of that part is larger, else the largest value (no
        leading zeros allowed)."""
        least = str(min(bounds[j] for j in present))     # only runs that may pass it are read
        maybe = np.flatnonzero((self.size > len(least))
                               | ((self.size == len(least)) & (self.lead >= ord(least[0]))))
        out = list(bounds)
        if len(maybe):
            key, part = self.values(maybe), part[maybe]
            for j in range(len(out)):
                if (part == j).any():
                    out[j] = max(out[j], _value(key[part == j].max()))
        return out


def _value(key):
    """The integer a key of :meth:`_Runs.values` stands for."""
    key = int(key)
    return int((key & ((1 << 56) - 1)).to_bytes(key >> 56, "big")) if key else 0


# ----------------------------------------------------------------------------- OBJ
# o, g, s, usemtl (groups and materials), and the legal keywords of elements that are
# not triangles (points, lines, free-form curves and surfaces, their parameters and
# display attributes): MeshLab skips all of them, whatever they hold.
_OBJ_IGNORED = {b"o", b"g", b"s", b"usemtl", b"l", b"p", b"vp", b"cstype", b"deg", b"curv", b"curv2",
                b"surf", b"parm", b"trim", b"hole", b"scrv", b"sp", b"end", b"con", b"bmat", b"step",
                b"mg", b"lod", b"maplib", b"usemap", b"bevel", b"c_interp", b"d_interp", b"shadow_obj",
                b"trace_obj", b"ctech", b"stech"}
_OBJ_SIZES = {b"v": (3, 4, 6, 7), b"vn": (3,), b"vt": (1, 2, 3)}
_OBJ_KINDS = (b"v", b"vt", b"vn")
_OBJ_NAMES = {b"v": "vertices", b"vt": "texture coordinates", b"vn": "normals"}


def check_obj(path):
    """Check a Wavefront OBJ file before it is read.

    ``v x y z [w]`` or ``v x y z r g b``, ``vn x y z``, ``vt u [v [w]]`` and ``f``
    with ``v``, ``v/vt``, ``v//vn`` or ``v/vt/vn`` corners are checked.  Skipped
    unread, as MeshLab skips them: ``o``, ``g``, ``s``, ``usemtl``, comments, blank
    lines and the elements that are not triangles (``l``, ``p``, ``vp``, ``cstype``,
    ``deg``, ``curv``, ``curv2``, ``surf``, ``parm``, ``trim``, ``hole``, ``scrv``,
    ``sp``, ``end``, ``con``, ``bmat``, ``step``, ``mg``, ``lod``, ``maplib``,
    ``usemap``, ``bevel``, ``c_interp``, ``d_interp``, ``shadow_obj``, ``trace_obj``,
    ``ctech``, ``stech``): those are not part of the mesh read, and their indices
    are never followed (a line indexing a missing vertex is harmless).  ``mtllib``
    must name plain files of sane size.  ``call`` and ``csh`` (which run other files
    and commands) and unknown keywords are refused.

    Parameters
    ----------
    path : str or Path
        The file.

    Raises
    ------
    MeshFileError
        A line has an unsupported keyword (named), a number is not numeric or not
        finite, a face has fewer than 3 corners or indexes a vertex, texture
        coordinate or normal the file does not hold (negative indices count back from
        the last one defined so far).  The message names the file and the line.

    Notes
    -----
    The file is first scanned with numpy, a megabyte at a time (0.35 s of CPU for the
    64 MB of a 300k-vertex OBJ); only a file that scan cannot vouch for is checked
    line by line (2.7 s at that size), which gives the message.
    """
    path = Path(path)
    try:
        counts, top = _obj_scan(path)
        if all(top[k] <= counts[k] for k in _OBJ_KINDS):
            return
    except _Unsure:
        pass
    counts, late = {b"v": 0, b"vt": 0, b"vn": 0}, {}
    for no, toks in _lines(path):
        _obj_line(path, no, toks, counts, late)
    for kind, (i, no) in late.items():
        if i > counts[kind]:
            _fail(path, f"line {no}", f"face index {i} out of range (the file has {counts[kind]} "
                                      f"{_OBJ_NAMES[kind]})")


def _obj_line(path, no, toks, counts, late):
    """Check one OBJ line's tokens; count its vertex data in ``counts``, its largest
    positive face indices in ``late`` (kind -> (index, line))."""
    key = toks[0]
    if key in _OBJ_SIZES:
        if len(toks) - 1 not in _OBJ_SIZES[key]:
            _fail(path, f"line {no}", f"{key.decode()} takes {' or '.join(map(str, _OBJ_SIZES[key]))} "
                                      f"numbers, got {len(toks) - 1}")
        _numbers(path, f"line {no}", toks[1:])
        counts[key] += 1
    elif key == b"f":
        _obj_face(path, no, toks[1:], counts, late)
    elif key == b"mtllib":
        _obj_mtllib(path, no, toks[1:])
    elif key not in _OBJ_IGNORED:
        _fail(path, f"line {no}", f"unsupported OBJ keyword {_show(key)}")


def _obj_scan(path):
    """The vectorised check of an OBJ: ``(counts, largest face index)`` per kind
    (``v``, ``vt``, ``vn``), or :class:`_Unsure`.  Lines other than plain ``v``,
    ``vn``, ``vt`` and ``f`` lines go through :func:`_obj_line` one by one."""
    counts, top = {k: 0 for k in _OBJ_KINDS}, {k: 0 for k in _OBJ_KINDS}
    line0 = 0
    for chunk in _chunks(path):
        scan = _Scan(chunk)
        key, kinds = _obj_kinds(scan)
        ntok = scan.tokens()
        others = np.flatnonzero((kinds == _NEUTRAL) & (ntok > 0))
        scan.blank(others)
        scan.check(kinds)
        _obj_sizes(key, ntok)
        before = {k: counts[k] for k in _OBJ_KINDS}
        for k, code in zip(_OBJ_KINDS, (1, 2, 3)):
            counts[k] += int(np.count_nonzero(key == code))
        for k, m in _obj_corners(scan, kinds, ntok[kinds == _CORNERS], counts).items():
            top[k] = max(top[k], m)
        if len(others):
            _obj_others(path, scan, key, others, line0, before, counts, top)
        line0 += len(scan.ends)
    return counts, top


def _obj_kinds(scan):
    """Per line: the keyword code (1 ``v``, 2 ``vt``, 3 ``vn``, 4 ``f`` with no '-',
    0 other) and the scan kind; the keywords of those lines are blanked."""
    s, a, c = scan.starts, scan.a, scan.c
    s1, s2 = np.minimum(s + 1, len(a) - 1), np.minimum(s + 2, len(a) - 1)   # the last byte: '\n'
    k0, k1, sep1, sep2 = a[s], a[s1], c[s1] == _W, c[s2] == _W
    key = np.zeros(len(s), np.uint8)
    key[(k0 == ord("v")) & sep1] = 1
    key[(k0 == ord("v")) & (k1 == ord("t")) & sep2] = 2
    key[(k0 == ord("v")) & (k1 == ord("n")) & sep2] = 3
    key[(k0 == ord("f")) & sep1] = 4
    c[s[key > 0]] = _W
    c[s[(key == 2) | (key == 3)] + 1] = _W
    if (key == 4).any() and scan.buf.find(_S) >= 0:      # faces with negative indices: one by one
        line = np.unique(np.searchsorted(scan.ends, np.flatnonzero(c == _S)))
        key[line[key[line] == 4]] = 0
    kinds = np.where(key == 4, _CORNERS, np.where(key > 0, _NUMBERS, _NEUTRAL))
    return key, kinds


def _obj_sizes(key, ntok):
    """Numbers per line (``ntok``, keywords not counted): 3, 4, 6 or 7 for ``v``, 3
    for ``vn``, 1 to 3 for ``vt``; at least 3 corners per face; else _Unsure."""
    n = ntok
    bad = (((key == 1) & ~np.isin(n, (3, 4, 6, 7))) | ((key == 2) & ((n < 1) | (n > 3)))
           | ((key == 3) & (n != 3)) | ((key == 4) & (n < 3)))
    if bad.any():
        raise _Unsure


def _obj_corners(scan, kinds, ntok, bounds):
    """Largest face index per kind (``v``, ``vt``, ``vn``) over the ``f`` lines
    (``ntok`` corners each), or its count so far in ``bounds`` when none is larger;
    corners of one form per face (``v``, ``v/vt``, ``v//vn`` or ``v/vt/vn``), indices
    >= 1 without leading zeros, no '/' in other lines; else :class:`_Unsure`."""
    runs = scan.runs(kinds, _CORNERS, (*_B, _D, _SL))
    if runs.outside:
        raise _Unsure
    if not len(runs.first):
        return {}
    if (runs.lead == ord("0")).any():
        raise _Unsure
    slash, slash2, slash3 = (p == _SL for p in runs.prev)
    double = slash & slash2                            # after '//': the normal of v//vn
    if (double & slash3).any():
        raise _Unsure
    part, present = _obj_uniform_parts(slash.view(np.int8) + double, ntok)
    if part is None:
        part = _obj_parts(slash, double, ntok)
        present = [j for j in range(3) if (part == j).any()]
    return dict(zip(_OBJ_KINDS, runs.largest(part, [bounds[k] for k in _OBJ_KINDS], present)))


_OBJ_FORMS = {(0,): (0,), (0, 1): (0, 1), (0, 1, 1): (0, 1, 2), (0, 2): (0, 2)}   # v, v/vt, ...


def _obj_uniform_parts(after, ntok):
    """The parts (0 v, 1 vt, 2 vn) of the runs when every face has the first one's
    corners (``after``: 0 a run after a blank, 1 after '/', 2 after '//'), and the
    parts there are; else ``(None, None)``."""
    lines, runs = len(ntok), len(after)
    if runs % lines:
        return None, None
    rows = after.reshape(lines, runs // lines)
    first = tuple(int(x) for x in rows[0])
    starts = [i for i, x in enumerate(first) if x == 0] + [len(first)]
    forms = {first[i:j] for i, j in zip(starts, starts[1:])}
    if len(forms) != 1 or next(iter(forms)) not in _OBJ_FORMS or first[0] != 0 \
            or (ntok != len(starts) - 1).any() or (rows != rows[0]).any():
        return None, None
    form = _OBJ_FORMS[next(iter(forms))]
    return np.tile(np.array(form * (len(starts) - 1), np.int8), lines), form


def _obj_parts(slash, double, ntok):
    """The parts (0 v, 1 vt, 2 vn) of the runs of any faces: corners of one form per
    face, ``ntok`` corners each, else :class:`_Unsure`."""
    n = len(slash)
    new = ~slash                                       # a run after a blank starts a corner
    at = np.arange(n)
    place = at - np.maximum.accumulate(np.where(new, at, 0))     # runs since the corner began
    after = np.concatenate([[False], double[:-1]])
    if not new[0] or (place > 2).any() or (double & (place != 1)).any() or ((place == 2) & after).any():
        raise _Unsure
    corners = np.flatnonzero(new)
    if len(corners) != int(ntok.sum()):
        raise _Unsure
    size = np.diff(corners, append=n)                  # the form: runs per corner, '//' or not
    form = size * 2 + np.concatenate([double, [False]])[corners + 1]
    face_start = np.zeros(len(corners), bool)
    face_start[np.cumsum(ntok) - ntok] = True
    if ((form[1:] != form[:-1]) & ~face_start[1:]).any():
        raise _Unsure
    return place + double


def _obj_others(path, scan, key, others, line0, before, counts, top):
    """Check the lines the scan left (other keywords, negative indices, odd spacing)
    one by one with :func:`_obj_line`, with the counts defined before each."""
    sofar = {k: np.cumsum(key == code) for k, code in zip(_OBJ_KINDS, (1, 2, 3))}
    extra, late = {k: 0 for k in _OBJ_KINDS}, {}
    for i in others:
        toks = scan.a[scan.starts[i]:scan.ends[i]].tobytes().split(b"#", 1)[0].split()
        here = {k: before[k] + int(sofar[k][i]) + extra[k] for k in _OBJ_KINDS}
        was = dict(here)
        _obj_line(path, line0 + i + 1, toks, here, late)
        for k in _OBJ_KINDS:
            extra[k] += here[k] - was[k]
            counts[k] += here[k] - was[k]
    for k, (i, _) in late.items():
        top[k] = max(top[k], i)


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
        for kind, p in zip(_OBJ_KINDS, parts):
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
    for kind, j in zip(_OBJ_KINDS, range(width)):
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
_OFF_KEY = re.compile(r"^(ST)?C?N?C?OFF$")
_OFF_UNSUPPORTED = re.compile(r"^(ST)?C?N?C?4?n?OFF$")     # 4OFF, nOFF, ...: MeshLab cannot read them


def check_off(path):
    """Check an OFF file before it is read.

    Accepted: the ascii variants MeshLab reads, ``[ST][C][N]OFF`` (``OFF``,
    ``COFF``, ``NOFF``, ``CNOFF``, ``NCOFF``, ``STOFF``, ``STCNOFF``, ...), the
    counts on the keyword's line or the next.  Refused as not supported, since MeshLab
    cannot read them: homogeneous (``4OFF``), n-dimensional (``nOFF``) and binary
    (``OFF BINARY``) files.

    Parameters
    ----------
    path : str or Path
        The file.

    Raises
    ------
    MeshFileError
        The first word is not an OFF keyword or names an unsupported variant, the
        counts are missing, negative or more than the file can hold, a vertex has
        fewer than 3 numbers or a non-finite or non-numeric one, a face has fewer than
        3 corners or indexes a vertex that is not there, or data are missing or left
        over.  The message names the file and the line.

    Notes
    -----
    The records are first scanned with numpy (0.22 s of CPU for a 300k-vertex OFF,
    1.1 s line by line); only a file that scan cannot vouch for (fractional face
    colours, say) is checked line by line, which gives the message.
    """
    path = Path(path)
    lines = _lines(path)
    nv, nf, no = _off_header(path, lines)
    try:
        if _off_scan(path, nv, nf, no):
            return
    except _Unsure:
        pass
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


def _off_header(path, lines):
    """The keyword and the counts from ``lines`` (of :func:`_lines`): ``(vertices,
    faces, line of the counts)``."""
    no, toks = next(lines, (1, [b""]))
    key = toks[0].decode("latin-1")
    if not _OFF_KEY.match(key):
        if _OFF_UNSUPPORTED.match(key):
            _fail(path, f"line {no}", f"the OFF variant {_show(key)} is not supported (MeshLab reads "
                                      f"[ST][C][N]OFF only)")
        _fail(path, f"line {no}", f"not an OFF file (first word {_show(toks[0])})")
    toks = toks[1:]
    if toks[:1] == [b"BINARY"]:
        _fail(path, f"line {no}", "binary OFF is not supported (MeshLab reads ascii OFF only)")
    if not toks:
        no, toks = next(lines, (no, []))
    if len(toks) not in (2, 3):
        _fail(path, f"line {no}", "expected the counts 'vertices faces [edges]'")
    nv, nf = (_integer(path, f"line {no}", t) for t in toks[:2])
    size = path.stat().st_size
    if nv < 0 or nf < 0 or 6 * nv + 8 * nf > size + 8:
        _fail(path, f"line {no}", f"counts {nv} vertices, {nf} faces: negative or more than the "
                                  f"{size} bytes of the file can hold")
    return nv, nf, no


def _off_scan(path, nv, nf, no):
    """The vectorised check of an OFF's records after the counts on line ``no``:
    True when all are good, False or :class:`_Unsure` when not sure."""
    with open(path, "rb") as fh:
        head = fh.read(HEADER_LIMIT)
    at = -1
    for _ in range(no):
        at = head.find(b"\n", at + 1)
        if at < 0:
            return False
    done = 0                                       # records seen so far
    for chunk in _chunks(path, at + 1):
        scan = _Scan(chunk)
        ntok = scan.tokens()
        record = np.cumsum(ntok > 0) - 1 + done    # record index of each non-blank line
        kinds = np.where(ntok == 0, _NEUTRAL, np.where(record < nv, _NUMBERS, _INTEGERS))
        if (record[ntok > 0] >= nv + nf).any() or ((kinds == _NUMBERS) & (ntok < 3)).any():
            return False
        scan.check(kinds)
        _off_faces(scan, kinds, ntok[kinds == _INTEGERS], nv)
        done += int(np.count_nonzero(ntok))
    return done == nv + nf


def _off_faces(scan, kinds, ntok, nv):
    """Face records ``n i1 .. in [colour]`` of whole numbers (``ntok`` tokens each):
    3 <= n <= 9, at least n indices, all below ``nv``, no leading zeros; else
    :class:`_Unsure`."""
    runs = scan.runs(kinds, _INTEGERS, (*_B, _D))
    if runs.outside:
        raise _Unsure
    lines, total = len(ntok), len(runs.first)
    if not total:
        return
    if total != int(ntok.sum()) or ((runs.lead == ord("0")) & (runs.size > 1)).any():
        raise _Unsure
    first = np.cumsum(ntok) - ntok
    n = runs.lead[first].astype(np.int64) - ord("0")
    if (runs.size[first] > 1).any() or (n < 3).any() or (ntok < 1 + n).any():
        raise _Unsure
    width = int(ntok[0])
    if total == width * lines and (ntok == width).all() and (n == n[0]).all():    # all alike
        index = np.tile((np.arange(width) >= 1) & (np.arange(width) <= n[0]), lines)
    else:
        place = np.arange(total) - np.repeat(first, ntok)
        index = (place >= 1) & (place <= np.repeat(n, ntok))
    bound = max(nv - 1, 0)
    if runs.largest(index.view(np.int8), [bound, bound], [1])[1] >= nv:
        raise _Unsure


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
