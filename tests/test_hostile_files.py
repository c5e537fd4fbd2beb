"""Hostile input files: nothing a user feeds volcsg crashes it, hangs it or eats the machine.

Each file of a corpus generated here (bad face indices, counts of -1 and 10^12,
truncated binaries, broken grammar, non-finite and non-numeric numbers, images and
arrays that claim 100000^2 samples, complex and infinite height maps, empty files,
random bytes) goes through ``volcsg validate``, ``volcsg info`` and ``volcsg fill`` in
a subprocess with a timeout and an address-space ceiling: exit code 2, one line on
stderr naming the file, no traceback, nothing written.  A property-based test mutates
small valid files byte by byte and reads them through :func:`volcsg.load_mesh` in a
subprocess: it loads or raises MeshFileError, never dies of a signal or another error.
Legal files the readers once refused (OBJ lines and curves, bytes after the last PLY
element, OFF variants) load with the right counts, and the numpy scan of OBJ and OFF
agrees with the line-by-line check on every corpus file and on mutated ones, message
included.
"""
import resource
import struct
import subprocess
import sys
import zlib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

TIMEOUT = 20                 # seconds per command
MEMORY = 3 * 1024 ** 3       # address-space ceiling per command (bytes)

TET_V = [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)]
TET_F = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]


def _limits():
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY, MEMORY))


def run(args, timeout=TIMEOUT):
    """Run ``args`` (a python -c/-m command line) under the time and memory ceilings."""
    return subprocess.run([sys.executable, *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, preexec_fn=_limits)


# ----------------------------------------------------------------------------- valid files
def obj_text(v=TET_V, f=TET_F, one_based=True):
    lines = [f"v {x} {y} {z}" for x, y, z in v]
    return "\n".join(lines + ["f " + " ".join(str(i + one_based) for i in t) for t in f]) + "\n"


def off_text(v=TET_V, f=TET_F, counts=None):
    head = counts if counts is not None else f"{len(v)} {len(f)} 0"
    return "\n".join(["OFF", head] + [f"{x} {y} {z}" for x, y, z in v]
                     + [f"3 {a} {b} {c}" for a, b, c in f]) + "\n"


def ply_ascii(v=TET_V, f=TET_F, nv=None, nf=None):
    head = ["ply", "format ascii 1.0", f"element vertex {len(v) if nv is None else nv}",
            "property float x", "property float y", "property float z",
            f"element face {len(f) if nf is None else nf}", "property list uchar int vertex_indices",
            "end_header"]
    return "\n".join(head + [f"{x} {y} {z}" for x, y, z in v] + [f"3 {a} {b} {c}" for a, b, c in f]) + "\n"


def ply_binary(v=TET_V, f=TET_F, nv=None, nf=None, count_type="uchar", count=3):
    head = ("ply\nformat binary_little_endian 1.0\n"
            f"element vertex {len(v) if nv is None else nv}\n"
            "property float x\nproperty float y\nproperty float z\n"
            f"element face {len(f) if nf is None else nf}\n"
            f"property list {count_type} int vertex_indices\nend_header\n").encode()
    cfmt = {"uchar": "<B", "char": "<b", "int": "<i"}[count_type]
    body = b"".join(struct.pack("<3f", *p) for p in v)
    body += b"".join(struct.pack(cfmt, count) + struct.pack("<3i", *t) for t in f)
    return head + body


def stl_binary(v=TET_V, f=TET_F, n=None):
    out = b"\0" * 80 + struct.pack("<I", len(f) if n is None else n)
    for t in f:
        out += struct.pack("<3f", 0, 0, 0) + b"".join(struct.pack("<3f", *v[i]) for i in t) + b"\0\0"
    return out


def stl_ascii(v=TET_V, f=TET_F, loop=True):
    lines = ["solid t"]
    for t in f:
        lines += ["facet normal 0 0 0"] + (["outer loop"] if loop else [])
        lines += [f"vertex {' '.join(map(str, v[i]))}" for i in t] + (["endloop"] if loop else []) + ["endfacet"]
    return "\n".join(lines + ["endsolid t"]) + "\n"


# ----------------------------------------------------------------------------- hostile files
def png_claiming(w, h):
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
    ihdr = struct.pack(">IIBBBBB", w, h, 16, 0, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 64))
            + chunk(b"IEND", b""))


def tiff_claiming(w, h):
    tags = [(256, 4, w), (257, 4, h), (258, 3, 16), (259, 3, 1), (262, 3, 1), (273, 4, 8 + 2 + 10 * 12 + 4),
            (277, 3, 1), (278, 4, h), (279, 4, 2 * w * h % 2 ** 32)]
    ifd = struct.pack("<H", len(tags)) + b"".join(
        struct.pack("<HHII", t, k, 1, val) if k == 4 else struct.pack("<HHIHH", t, k, 1, val, 0) for t, k, val in tags)
    return b"II*\0" + struct.pack("<I", 8) + ifd + struct.pack("<I", 0) + b"\0" * 64


def npy_header(shape, descr="<f8"):
    d = repr({"descr": descr, "fortran_order": False, "shape": shape}).encode()
    d += b" " * ((64 - (10 + len(d) + 1) % 64) % 64) + b"\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(d)) + d


def npy_of(a):
    import io
    buf = io.BytesIO()
    np.save(buf, a)
    return buf.getvalue()


def _random(n, seed):
    return np.random.default_rng(seed).integers(0, 256, n, dtype=np.uint8).tobytes()


MAP = np.tile(np.linspace(1.0, 2.0, 8), (8, 1))
INF_MAP = MAP.copy()
INF_MAP[3, 4] = np.inf
NEG_INF_MAP = MAP.copy()
NEG_INF_MAP[2, 2] = -np.inf

CORPUS = {
    # OBJ
    "bad_index.obj": obj_text(f=[(0, 1, 8), (0, 2, 3)]),
    "neg_out_of_range.obj": "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -1 -2 -5\n",
    "zero_index.obj": "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n",
    "bad_normal_index.obj": "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//7 3//1\n",
    "nan.obj": obj_text(v=[(0, 0, 0), ("nan", 0, 0), (0, 1, 0), (0, 0, 1)]),
    "inf.obj": obj_text(v=[(0, 0, 0), (1, 0, 0), (0, "-inf", 0), (0, 0, 1)]),
    "text_coordinate.obj": obj_text(v=[(0, 0, 0), (1, "abc", 0), (0, 1, 0), (0, 0, 1)]),
    "unknown_keyword.obj": obj_text() + "xyz 0 1 2\n",
    "csh.obj": obj_text() + "csh echo hello\n",
    "call.obj": obj_text() + "call other.obj\n",
    "short_face.obj": "v 0 0 0\nv 1 0 0\nf 1 2\n",
    "mtllib_dev_zero.obj": "mtllib /dev/zero\n" + obj_text(),
    "mtllib_directory.obj": "mtllib .\n" + obj_text(),
    # OFF
    "bad_index.off": off_text(f=[(0, 1, 9), (0, 2, 3)]),
    "negative_count.off": off_text(counts="-4 4 0"),
    "huge_count.off": off_text(counts="1000000000000 4 0"),
    "huge_faces.off": off_text(counts="4 1000000000000 0"),
    "nan.off": off_text(v=[(0, 0, 0), (1, 0, "nan"), (0, 1, 0), (0, 0, 1)]),
    "text_coordinate.off": off_text(v=[(0, 0, 0), (1, 0, "x1"), (0, 1, 0), (0, 0, 1)]),
    "truncated.off": off_text()[:-20],
    "not_off.off": "NOT AN OFF FILE\n1 2 3\n",
    "homogeneous.off": off_text().replace("OFF", "4OFF"),
    "dimension.off": off_text().replace("OFF", "nOFF\n3"),
    "binary.off": b"OFF BINARY\n" + struct.pack(">3i", 4, 4, 0) + b"\0" * 100,
    # PLY ascii
    "bad_index_ascii.ply": ply_ascii(f=[(0, 1, 7), (0, 2, 3)]),
    "negative_count_ascii.ply": ply_ascii(nv=-1),
    "huge_count_ascii.ply": ply_ascii(nv=10 ** 12),
    "huge_faces_ascii.ply": ply_ascii(nf=10 ** 12),
    "nan_ascii.ply": ply_ascii(v=[(0, 0, 0), (1, 0, 0), ("nan", 1, 0), (0, 0, 1)]),
    "text_coordinate_ascii.ply": ply_ascii(v=[(0, 0, 0), (1, 0, 0), ("one", 1, 0), (0, 0, 1)]),
    "no_end_header.ply": "ply\nformat ascii 1.0\nelement vertex 3\n" + "comment x\n" * 10000,
    "bad_format.ply": ply_ascii().replace("ascii 1.0", "ascii 2.0"),
    # PLY binary
    "bad_index_binary.ply": ply_binary(f=[(0, 1, 2), (0, 1, 1 << 30)]),
    "negative_index_binary.ply": ply_binary(f=[(0, 1, 2), (0, -3, 1)]),
    "huge_count_binary.ply": ply_binary(nv=10 ** 12),
    "huge_faces_binary.ply": ply_binary(nf=10 ** 12),
    "negative_count_binary.ply": ply_binary(nf=-5),
    "negative_list_binary.ply": ply_binary(count_type="char", count=-3),
    "huge_list_binary.ply": ply_binary(count_type="int", count=2 ** 31 - 1),
    "truncated_binary.ply": ply_binary()[:-7],
    "no_properties_binary.ply": ply_binary().replace(b"element face", b"element junk 1000000000000\nelement face"),
    "inf_binary.ply": ply_binary(v=[(0, 0, 0), (1, 0, 0), (0, float("inf"), 0), (0, 0, 1)]),
    # a no-break space (0xa0) for the space before a count: one word to MeshLab (a segfault
    # found by the mutation test), so refused by our header check
    "nbsp_count_binary.ply": ply_binary().replace(b"element face 4", b"element face\xa04"),
    "nbsp_property_binary.ply": ply_binary().replace(b"property float y", b"property\xa0float y"),
    # STL
    "truncated.stl": stl_binary()[:-13],
    "claims_billion.stl": stl_binary(n=10 ** 9),
    "nan_binary.stl": stl_binary(v=[(0, 0, 0), (1, 0, float("nan")), (0, 1, 0), (0, 0, 1)]),
    "no_loop.stl": stl_ascii(loop=False),
    "nan_ascii.stl": stl_ascii(v=[(0, 0, 0), (1, 0, 0), (0, "inf", 0), (0, 0, 1)]),
    "text_ascii.stl": stl_ascii(v=[(0, 0, 0), (1, 0, 0), (0, "zz", 0), (0, 0, 1)]),
    "no_endsolid.stl": stl_ascii().replace("endsolid t\n", ""),
    # height maps
    "huge.png": png_claiming(100000, 100000),
    "huge.tif": tiff_claiming(100000, 100000),
    "huge.npy": npy_header((100000, 100000)),
    "huge_1d.npy": npy_header((10 ** 12,)),
    "three_d.npy": npy_of(np.ones((4, 4, 4))),
    "complex.npy": npy_of(MAP + 1j),
    "text.npy": npy_of(np.full((8, 8), "a")),
    "inf.npy": npy_of(INF_MAP),
    "neg_inf.npy": npy_of(NEG_INF_MAP),
    "truncated.npy": npy_of(MAP)[:-10],
    "inf.csv": "\n".join(",".join(map(str, r)) for r in INF_MAP) + "\n",
    "text.csv": "\n".join(",".join(map(str, r)) for r in MAP).replace("2.0", "two") + "\n",
    "rgb.png": None,
    # empty files and random bytes with a valid extension
    **{f"empty{ext}": b"" for ext in (".ply", ".obj", ".off", ".stl", ".npy", ".png", ".tif", ".csv")},
    **{f"random{ext}": _random(4000, k) for k, ext in enumerate((".ply", ".obj", ".off", ".stl", ".npy",
                                                                 ".png", ".tif", ".csv"))},
    "random_header.ply": b"ply\nformat binary_little_endian 1.0\n" + _random(4000, 99),
    "random_solid.stl": b"solid " + _random(4000, 98),
}


def _write(path, content):
    if content is None:                              # rgb.png: a colour image
        from PIL import Image
        Image.fromarray(np.zeros((8, 8, 3), np.uint8)).save(path)
    elif isinstance(content, str):
        path.write_text(content)
    else:
        path.write_bytes(content)


COMMANDS = {
    "validate": lambda f, out: ["validate", f],
    "info": lambda f, out: ["info", f],
    "fill": lambda f, out: ["fill", f, "-o", out, "--spacing", "0.1", "-q"],
}


@pytest.mark.parametrize("name", sorted(CORPUS))
def test_hostile_file_is_refused_cleanly(tmp_path, name):
    path = tmp_path / name
    _write(path, CORPUS[name])
    out = tmp_path / "out" / "out.ply"
    for command, argv in COMMANDS.items():
        r = run(["-m", "volcsg.cli", *argv(path, out)])
        where = f"volcsg {command} {name}: rc {r.returncode}, stderr {r.stderr!r}"
        assert r.returncode == 2, where
        assert "Traceback" not in r.stderr, where
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and str(path) in lines[0], where
        assert not out.exists() and not (tmp_path / "out" / "report.json").exists(), where
        assert not any(p.name.startswith("out") and p.is_file() for p in tmp_path.rglob("*")), where


def test_valid_small_files_still_load(tmp_path):
    import volcsg

    files = {"t.obj": obj_text(), "t.off": off_text(), "a.ply": ply_ascii(), "b.ply": ply_binary(),
             "b.stl": stl_binary(), "a.stl": stl_ascii(),
             "slash.obj": obj_text().replace("f 1 3 2", "f 1/1 3/1 2/1").replace("v 0 0 0", "vt 0 0\nv 0 0 0"),
             "neg.obj": obj_text() + "f -4 -3 -2\n"}
    for name, content in files.items():
        _write(tmp_path / name, content)
        m = volcsg.load_mesh(tmp_path / name)
        assert len(m.faces) >= 4 and len(m.vertices) == 4, name


# ----------------------------------------------------------------------------- mutations
LOADER = ("import sys, volcsg\nfrom volcsg.errors import MeshFileError\n"
          "try:\n    volcsg.load_mesh(sys.argv[1])\nexcept MeshFileError as e:\n"
          "    msg = str(e)\n    assert '\\n' not in msg and sys.argv[1] in msg, msg\n    sys.exit(3)\n")

SEEDS = {".ply": ply_binary(), ".obj": obj_text().encode(), ".off": off_text().encode(),
         ".stl": stl_binary(), ".stl_ascii": stl_ascii().encode(), ".ply_ascii": ply_ascii().encode()}

mutation = st.tuples(st.sampled_from(["flip", "insert", "delete", "truncate"]),
                     st.floats(0, 1), st.integers(0, 255))


def mutate(data, mutations):
    b = bytearray(data)
    for op, where, byte in mutations:
        i = min(int(where * len(b)), max(len(b) - 1, 0))
        if op == "flip" and b:
            b[i] ^= 1 << (byte % 8)
        elif op == "insert":
            b.insert(i, byte)
        elif op == "delete" and b:
            del b[i]
        elif op == "truncate":
            del b[i:]
    return bytes(b)


@pytest.mark.parametrize("name, content", [
    ("renamed_list.ply", ply_binary().replace(b"vertex_indices", b"vertex_iodices")),
    ("trailing_byte.stl", stl_ascii().encode()[:-1] + b"\x8a"),
])
def test_mesh_lab_refusals_are_one_line_mesh_file_errors(tmp_path, name, content):
    (tmp_path / name).write_bytes(content)        # found by the mutation test below
    r = run(["-c", LOADER, tmp_path / name])
    assert r.returncode == 3, r.stderr


@pytest.mark.parametrize("kind", sorted(SEEDS))
@settings(max_examples=25, deadline=None, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(mutations=st.lists(mutation, min_size=1, max_size=4))
def test_mutated_files_load_or_raise_mesh_file_error(tmp_path, kind, mutations):
    path = tmp_path / ("m" + kind.split("_")[0])
    path.write_bytes(mutate(SEEDS[kind], mutations))
    r = run(["-c", LOADER, path])
    assert r.returncode in (0, 3), f"rc {r.returncode} for {mutate(SEEDS[kind], mutations)!r}: {r.stderr[-2000:]}"


# ----------------------------------------------------------------------------- legal files
TET_OBJ = obj_text()
FREEFORM = ("cstype bspline\ndeg 3\ncurv 0.0 1.0 1 2 3 4\ncurv2 1 2\nparm u 0 0 0 0 1 1 1 1\n"
            "surf 0 1 0 1 1 2 3 4\ntrim 0 1 1\nhole 0 1 1\nscrv 0 1 1\nsp 1 2\nend\n"
            "con 1 0 1 1 2 0 1 1\nbmat u 1 0 0 1\nstep 1 1\nmg 1 0.5\nlod 1\nmaplib a.mpl\n"
            "usemap off\nbevel off\nc_interp off\nd_interp off\nshadow_obj /dev/zero\n"
            "trace_obj /dev/zero\nctech cparm 1\nstech cparm 1 1\n")
OFF_V = ["0 0 0", "1 0 0", "0 1 0", "0 0 1"]
OFF_F = "3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n"


def off_variant(key, extra):
    return f"{key}\n4 4 0\n" + "".join(f"{v} {extra}\n" for v in OFF_V) + OFF_F


LEGAL = {
    "lines_points.obj": (TET_OBJ + "l 1 2 3\np 4\nl 1/1 2/1\n", 4, 4),
    "line_to_missing_vertex.obj": (TET_OBJ + "l 1 99\np -7\nl abc\n", 4, 4),
    "vp_between.obj": ("v 0 0 0\nvp 0.5 0.5\nv 1 0 0\nl 1 2\nv 0 1 0\nv 0 0 1\n"
                       + "\n".join(TET_OBJ.splitlines()[4:]) + "\n", 4, 4),
    "freeform.obj": ("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n" + FREEFORM
                     + "\n".join(TET_OBJ.splitlines()[4:]) + "\n", 4, 4),
    "trailing_blank_ascii.ply": (ply_ascii() + "\n\n  \n\t\r\n", 4, 4),
    "trailing_newline_binary.ply": (ply_binary() + b"\n", 4, 4),
    "trailing_bytes_binary.ply": (ply_binary() + bytes(range(256)) * 4, 4, 4),
    "colours.off": (off_variant("COFF", "255 0 0 255"), 4, 4),
    "normals.off": (off_variant("NOFF", "0 0 1"), 4, 4),
    "both.off": (off_variant("CNOFF", "0 0 1 255 0 0 255"), 4, 4),
    "both_swapped.off": (off_variant("NCOFF", "0 0 1 255 0 0 255"), 4, 4),
    "texture.off": (off_variant("STOFF", "0.5 0.5"), 4, 4),
    "all.off": (off_variant("STCNOFF", "0 0 1 255 0 0 255 0.5 0.5"), 4, 4),
    "inline_counts.off": ("OFF 4 4 0\n" + "".join(v + "\n" for v in OFF_V) + OFF_F, 4, 4),
    "quad.off": ("OFF\n4 2 0\n" + "".join(v + "\n" for v in OFF_V) + "4 0 1 2 3\n3 0 1 3\n", 4, 3),
}


@pytest.mark.parametrize("name", sorted(LEGAL))
def test_legal_files_load(tmp_path, name):
    import volcsg

    content, nv, nf = LEGAL[name]
    _write(tmp_path / name, content)
    m = volcsg.load_mesh(tmp_path / name)
    assert (len(m.vertices), len(m.faces)) == (nv, nf)
    assert np.allclose(np.sort(m.vertices, axis=0), np.sort(np.array(TET_V, float), axis=0))


@pytest.mark.parametrize("name, match", [
    ("homogeneous.off", r"line 1: the OFF variant '4OFF' is not supported"),
    ("dimension.off", r"line 1: the OFF variant 'nOFF' is not supported"),
    ("binary.off", r"line 1: binary OFF is not supported"),
    ("csh.obj", r"line 9: unsupported OBJ keyword 'csh'"),
    ("call.obj", r"line 9: unsupported OBJ keyword 'call'"),
    ("unknown_keyword.obj", r"line 9: unsupported OBJ keyword 'xyz'"),
])
def test_unsupported_files_are_named(tmp_path, name, match):
    import volcsg
    from volcsg.errors import MeshFileError

    _write(tmp_path / name, CORPUS[name])
    with pytest.raises(MeshFileError, match=match):
        volcsg.load_mesh(tmp_path / name)


# ----------------------------------------------------------------------------- fast scan
# The OBJ and OFF checks scan a file with numpy first and check it line by line only
# when the scan cannot vouch for it: the two must agree on every file, message included.
def _outcome(path, line_by_line=False, chunk=None):
    from volcsg.errors import MeshFileError
    from volcsg.io import readers

    saved = readers._obj_scan, readers._off_scan, readers.SCAN_CHUNK

    def unsure(*args):
        raise readers._Unsure
    if line_by_line:
        readers._obj_scan = readers._off_scan = unsure
    readers.SCAN_CHUNK = chunk or readers.SCAN_CHUNK
    try:
        readers.check_mesh_file(path)
        return "ok"
    except MeshFileError as e:
        return str(e)
    finally:
        readers._obj_scan, readers._off_scan, readers.SCAN_CHUNK = saved


BLENDER_OBJ = ("# Blender\nmtllib missing.mtl\no Tet\nv 0.0 0.0 0.0\nv 1.0 0.0 0.0 1.0\nv 0 1.5e-3 -0\n"
               "v 0 0 1 0.5 0.5 0.5\nvt 0 0\nvt 1\nvn 0 0 1\nvn -1E+01 .5 5.\ng a\nusemtl m\ns off\n"
               "f 1/1/1 3/2/1 2/1/1\nf 1//1 2//2 4//1\nf -4 -1 -2\nf 2/1 3/2 4/1  # quad? no\n"
               "l 1 2 3\n\n  \nf\t2 3 4\r\n")
COFF = ("COFF\n# comment\n4 4 6\n0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n\n0 1 0 0 0 255 255\n"
        "0 0 1 1 1 1 1\n3 0 2 1\n3 0 1 3 1 0 0\n3 0 3 2\n4 1 2 3 0\n")
SCAN_SEEDS = {".obj": TET_OBJ, "b.obj": BLENDER_OBJ, ".off": off_text(), "c.off": COFF,
              "i.off": LEGAL["inline_counts.off"][0]}


@pytest.mark.parametrize("name", sorted(n for n in [*CORPUS, *LEGAL] if n.endswith((".obj", ".off"))))
def test_scan_and_line_by_line_agree_on_the_corpus(tmp_path, name):
    content = CORPUS[name] if name in CORPUS else LEGAL[name][0]
    _write(tmp_path / name, content)
    expected = _outcome(tmp_path / name, line_by_line=True)
    assert _outcome(tmp_path / name) == expected
    assert _outcome(tmp_path / name, chunk=16) == expected       # lines split over chunks


def test_scan_vouches_for_usual_files(tmp_path):
    from pathlib import Path

    from volcsg.io import readers

    for name in ("t.obj", "b.obj"):
        (tmp_path / name).write_text(TET_OBJ if name == "t.obj" else BLENDER_OBJ)
        counts, top = readers._obj_scan(Path(tmp_path / name))
        assert counts == {b"v": 4, b"vt": 0 if name == "t.obj" else 2, b"vn": 0 if name == "t.obj" else 2}
    (tmp_path / "t.off").write_text(off_text())
    assert readers._off_scan(Path(tmp_path / "t.off"), 4, 4, 2)


TEXT = b"0123456789 .-+eE/\n\t#vfntl"


@settings(max_examples=300, deadline=None, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.sampled_from(sorted(SCAN_SEEDS)), chunk=st.sampled_from([None, 16, 40]),
       edits=st.lists(st.tuples(st.sampled_from(["set", "insert", "delete"]), st.floats(0, 1),
                                st.one_of(st.sampled_from(list(TEXT)), st.integers(0, 255))),
                      min_size=1, max_size=4))
def test_scan_and_line_by_line_agree_on_mutations(tmp_path, seed, chunk, edits):
    data = bytearray(SCAN_SEEDS[seed].encode())
    for op, where, byte in edits:
        i = min(int(where * len(data)), len(data))
        if op == "set" and i < len(data):
            data[i] = byte
        elif op == "insert":
            data.insert(i, byte)
        elif op == "delete" and i < len(data):
            del data[i]
    path = tmp_path / ("m" + seed[-4:])
    path.write_bytes(bytes(data))
    assert _outcome(path, chunk=chunk) == _outcome(path, line_by_line=True), bytes(data)


def test_damaged_vdb_files_never_crash_the_process(tmp_path):
    """Issue 25: 1-4 random bytes changed in a valid level-set .vdb used to segfault or
    abort the reader in ~7 % of files.  Now a child process reads the bytes first; the
    loop runs in its own process so that a crash would fail this test, not pytest."""
    import subprocess
    import sys
    code = f"""
import random, volcsg
g = volcsg.sample(volcsg.sphere(1.0) - volcsg.box(0.8), 0.1)
g.save({str(tmp_path / 'good.vdb')!r})
data = open({str(tmp_path / 'good.vdb')!r}, 'rb').read()
rng = random.Random(25)
outcomes = set()
for i in range(24):
    b = bytearray(data)
    for _ in range(rng.randint(1, 4)):
        b[rng.randrange(len(b))] = rng.randrange(256)
    path = {str(tmp_path)!r} + f'/m{{i}}.vdb'
    open(path, 'wb').write(b)
    try:
        volcsg.mesh(volcsg.load_grid(path))
        outcomes.add('read')
    except volcsg.MeshFileError as e:
        assert path in str(e), e
        outcomes.add('refused')
print(sorted(outcomes))
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, (r.returncode, r.stderr[-2000:])
    assert "refused" in r.stdout


VDB_LOADER = ("import sys, volcsg\nfrom volcsg.errors import MeshFileError\n"
              "try:\n    volcsg.mesh(volcsg.load_grid(sys.argv[1]))\nexcept MeshFileError as e:\n"
              "    msg = str(e)\n    assert '\\n' not in msg and sys.argv[1] in msg, msg\n    sys.exit(3)\n")


@pytest.fixture(scope="module")
def vdb_seed(tmp_path_factory):
    import volcsg
    path = tmp_path_factory.mktemp("vdb") / "seed.vdb"
    volcsg.sample(volcsg.sphere(1.0) - volcsg.box(0.8), 0.25).save(path)
    return path.read_bytes()


# half the edits in the first 2 % of the file: its header, metadata, grid descriptors and
# tree topology (the rest is leaf values), where a changed length or count asks for memory
vdb_mutation = st.tuples(st.sampled_from(["flip", "insert", "delete", "truncate"]),
                         st.one_of(st.floats(0, 0.02), st.floats(0, 1)), st.integers(0, 255))


@settings(max_examples=20, deadline=None, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(mutations=st.lists(vdb_mutation, min_size=1, max_size=4))
def test_mutated_vdb_structure_loads_or_is_refused_never_a_signal(tmp_path, vdb_seed, mutations):
    """Issue 25: structure mutations (bytes inserted, deleted, flipped, the file cut) of a
    level-set .vdb, each read in its own process under the tests' memory ceiling: it
    reads, or it is refused in one line naming the file; never a signal or a traceback."""
    path = tmp_path / "m.vdb"
    path.write_bytes(mutate(vdb_seed, mutations))
    r = run(["-c", VDB_LOADER, path])
    assert r.returncode in (0, 3), f"rc {r.returncode} for {mutations}: {r.stderr[-2000:]}"


def test_a_file_swapped_between_the_check_and_the_read_never_crashes(tmp_path):
    """Issue 25: `validate x.obj` while another process os.replace()s a good OBJ with one
    whose face index is 4e8 crashed MeshLab in 21 of 60 runs.  The reader now parses a
    private copy, the same bytes it checked."""
    import subprocess
    import sys
    code = f"""
import os, threading, time, volcsg
d = {str(tmp_path)!r}
good = "".join(f"v {{x}} {{y}} {{z}}\\n" for x, y, z in [(0,0,0),(1,0,0),(0,1,0),(0,0,1)]) + "f 1 3 2\\nf 1 2 4\\nf 1 4 3\\nf 2 3 4\\n"
bad = good.replace("f 2 3 4", "f 2 3 400000000")
open(d + "/good.obj", "w").write(good)
open(d + "/bad.obj", "w").write(bad)
target = d + "/x.obj"
open(target, "w").write(good)
stop = False
def swap():
    i = 0
    while not stop:
        src = d + ("/good.obj" if i % 2 else "/bad.obj")
        tmp = d + f"/t{{i % 2}}.obj"
        open(tmp, "w").write(open(src).read())
        os.replace(tmp, target)
        i += 1
t = threading.Thread(target=swap)
t.start()
seen = set()
for _ in range(200):
    try:
        volcsg.load_mesh(target)
        seen.add("read")
    except volcsg.MeshFileError:
        seen.add("refused")
stop = True
t.join()
print(sorted(seen))
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, (r.returncode, r.stderr[-2000:])


def _edited_glb(tmp_path, voxel, edit, name):
    """A sphere meshed at ``voxel`` and saved as GLB, its JSON chunk changed by
    ``edit(doc)`` and written back (the binary chunk kept): ``(good, edited)`` paths."""
    import json
    import struct
    import volcsg
    good = tmp_path / "ok.glb"
    volcsg.mesh(volcsg.sample(volcsg.sphere(1.0), voxel)).save(good)
    data = good.read_bytes()
    length = struct.unpack("<I", data[12:16])[0]
    doc = json.loads(data[20:20 + length])
    edit(doc)
    body = json.dumps(doc).encode()
    body += b" " * (-len(body) % 4)
    rest = data[20 + length:]
    bad = tmp_path / name
    bad.write_bytes(struct.pack("<4sII", b"glTF", 2, 20 + len(body) + len(rest))
                    + struct.pack("<I4s", len(body), b"JSON") + body + rest)
    return good, bad


def test_a_glb_accessor_count_beyond_the_file_is_refused_before_allocating(tmp_path):
    import volcsg

    def edit(doc):
        doc["accessors"].append({"componentType": 5126, "type": "VEC3", "count": 300_000_000})
        doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"] = len(doc["accessors"]) - 1
    good, bad = _edited_glb(tmp_path, 0.25, edit, "bad.glb")
    with pytest.raises(volcsg.MeshFileError, match="accessor .* asks for 3600000000 bytes"):
        volcsg.load_mesh(bad)
    assert volcsg.load_mesh(good).faces.shape[0] > 0


def test_a_3mf_component_fan_out_is_counted_before_it_is_built(tmp_path):
    import time
    import zipfile
    import volcsg
    ns = "http://schemas.microsoft.com/3dmanufacturing/core/2015/02"
    objs = [TET_OBJECT]
    for i in range(2, 61):        # each object uses the one before twice: 2^59 copies (the had 200)
        objs.append(f'<object id="{i}" type="model"><components><component objectid="{i - 1}"/>'
                    f'<component objectid="{i - 1}" transform="1 0 0 0 1 0 0 0 1 1 0 0"/></components></object>')
    model = (f'<?xml version="1.0" encoding="UTF-8"?><model unit="millimeter" xmlns="{ns}"><resources>'
             + "".join(objs) + '</resources><build><item objectid="60"/></build></model>')
    path = tmp_path / "fan.3mf"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("[Content_Types].xml", '<?xml version="1.0"?><Types xmlns="http://schemas.openxmlformats.org/'
                   'package/2006/content-types"><Default Extension="model" ContentType="application/vnd.ms-package.'
                   '3dmanufacturing-3dmodel+xml"/></Types>')
        z.writestr("3D/3dmodel.model", model)
    t = time.perf_counter()
    with pytest.raises(volcsg.MeshFileError, match="expands to .* triangles"):
        volcsg.load_mesh(path)
    assert time.perf_counter() - t < 60          # refused by counting, not by building (it hung)
    cyc = tmp_path / "cycle.3mf"
    with zipfile.ZipFile(cyc, "w") as z:
        z.writestr("3D/3dmodel.model", f'<?xml version="1.0"?><model xmlns="{ns}"><resources>'
                   '<object id="1"><components><component objectid="2"/></components></object>'
                   '<object id="2"><components><component objectid="1"/></components></object>'
                   '</resources><build><item objectid="1"/></build></model>')
    with pytest.raises(volcsg.MeshFileError, match="contains itself"):
        volcsg.load_mesh(cyc)


def _vdb_with(tmp_path, transform=None, name="g"):
    import numpy
    import pyopenvdb
    g = pyopenvdb.FloatGrid()
    if transform is not None:
        g.transform = transform
    g.name = name
    g.copyFromArray(numpy.linspace(-1, 1, 1000, dtype=numpy.float32).reshape(10, 10, 10))
    path = tmp_path / f"{name}.vdb"
    pyopenvdb.write(str(path), grids=[g])
    return path


def test_the_vdb_structure_walk_passes_every_map_that_openvdb_writes(tmp_path):
    import pyopenvdb
    from volcsg.sampling.vdb import _check_structure
    transforms = {"uniform": pyopenvdb.createLinearTransform(0.5),
                  "affine": pyopenvdb.createLinearTransform([[0, 1, 0, 0], [-1, 0, 0, 0], [0, 0, 1, 0], [1, 2, 3, 1]]),
                  "scale": pyopenvdb.createLinearTransform([[1, 0, 0, 0], [0, 2, 0, 0], [0, 0, 3, 0], [0, 0, 0, 1]]),
                  "scale_translate": pyopenvdb.createLinearTransform([[1, 0, 0, 0], [0, 2, 0, 0], [0, 0, 3, 0], [4, 5, 6, 1]]),
                  "frustum": pyopenvdb.createFrustumTransform(xyzMin=(0, 0, 0), xyzMax=(10, 10, 10), taper=0.5,
                                                             depth=5, voxelSize=1.0)}
    for name, t in transforms.items():
        _check_structure(_vdb_with(tmp_path, t, name), name)          # raises if it misreads


def test_a_damaged_vdb_header_is_refused_before_openvdb_reads_it(tmp_path):
    """Issue 25: a changed length or offset byte in the header made OpenVDB's reader ask
    for gigabytes (3-20 s a file) before it failed; the walk refuses it in one line naming
    the field and its byte, without a child process."""
    import struct
    from volcsg.errors import MeshFileError
    from volcsg.sampling.vdb import _check_structure
    good = _vdb_with(tmp_path).read_bytes()
    count_at = 0x39 + 4                       # after the UUID and the empty file metadata: the grid count
    assert struct.unpack_from("<i", good, count_at)[0] == 1
    name_at = count_at + 4                    # the first grid's name length
    offsets_at = name_at + 4 + 1 + 4 + len(b"Tree_float_5_4_3") + 4
    cases = {"version": (8, struct.pack("<I", 0xE0FF00), "file format version"),
             "file metadata": (0x39, struct.pack("<i", 0x7F000000), "the file metadata"),
             "grid count": (count_at, struct.pack("<i", 0x7F000000), "grid count"),
             "name length": (name_at, struct.pack("<I", 0x7F000000), "grid 0's name of"),
             "grid offset": (offsets_at, struct.pack("<q", 1 << 40), "grid 0's offsets"),
             "cut": (None, None, "the file ends inside")}
    for what, (at, value, expect) in cases.items():
        b = bytearray(good)
        if at is None:
            del b[offsets_at + 10:]
        else:
            b[at:at + len(value)] = value
        path = tmp_path / f"bad_{what.replace(' ', '_')}.vdb"
        path.write_bytes(bytes(b))
        with pytest.raises(MeshFileError, match=expect) as e:
            _check_structure(path, path)
        assert str(path) in str(e.value) and "\n" not in str(e.value)


# ----------------------------------------------------------------------------- generated graphs and accessors
COUNTING_LOADER = ("import sys, volcsg\nfrom volcsg.errors import MeshFileError\n"
                   "try:\n    print(len(volcsg.load_mesh(sys.argv[1]).faces))\nexcept MeshFileError as e:\n"
                   "    msg = str(e)\n    assert '\\n' not in msg and sys.argv[1] in msg, msg\n"
                   "    print(msg)\n    sys.exit(3)\n")
TET_OBJECT = ('<object id="1" type="model"><mesh><vertices><vertex x="0" y="0" z="0"/><vertex x="1" y="0" z="0"/>'
              '<vertex x="0" y="1" z="0"/><vertex x="0" y="0" z="1"/></vertices><triangles>'
              '<triangle v1="0" v2="2" v3="1"/><triangle v1="0" v2="1" v3="3"/><triangle v1="0" v2="3" v3="2"/>'
              '<triangle v1="1" v2="2" v3="3"/></triangles></mesh></object>')


@st.composite
def component_graphs(draw):
    """Objects 2..n, each made of 1-4 uses of objects (mostly earlier ones: a DAG whose
    expansion may double at every level; sometimes a later one: a cycle), and a build."""
    n = draw(st.integers(2, 40))
    uses = {}
    for i in range(2, n + 1):
        refs = draw(st.lists(st.integers(1, i - 1), min_size=1, max_size=4))
        if draw(st.integers(0, 9)) == 0:
            refs.append(draw(st.integers(i, n)))            # a reference forward, maybe back to itself
        uses[i] = refs
    build = draw(st.lists(st.integers(1, n), min_size=1, max_size=3))
    return uses, build


def _expansion(uses, build):
    """Triangles the graph expands to, or None where it contains a cycle."""
    memo, active = {1: 4}, set()

    def count(i):
        if i in memo:
            return memo[i]
        if i in active:
            raise RecursionError
        active.add(i)
        memo[i] = sum(count(j) for j in uses[i])
        active.discard(i)
        return memo[i]
    try:
        return sum(count(i) for i in build)
    except RecursionError:
        return None


@settings(max_examples=20, deadline=None, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.filter_too_much])
@given(graph=component_graphs())
def test_generated_3mf_component_graphs_load_exactly_or_are_refused_quickly(tmp_path, graph):
    """Issue 25: a 3MF's component graph, generated: a graph that expands to at most 10^8
    triangles loads (here at most its expansion's faces, more than none), a larger one or
    a cycle is refused in one line, all within the per-command time and memory ceilings."""
    import zipfile
    from hypothesis import assume
    uses, build = graph
    expect = _expansion(uses, build)
    # legal and between 2e5 and 1e8 triangles: building it is slow by nature, not a check
    assume(expect is None or expect <= 200_000 or expect > 10 ** 8)
    objs = [TET_OBJECT] + [
        f'<object id="{i}" type="model"><components>'
        + "".join(f'<component objectid="{j}" transform="1 0 0 0 1 0 0 0 1 {k} {i} 0"/>' for k, j in enumerate(refs))
        + "</components></object>" for i, refs in uses.items()]
    model = ('<?xml version="1.0" encoding="UTF-8"?><model unit="millimeter" '
             'xmlns="http://schemas.microsoft.com/3dmanufacturing/core/2015/02"><resources>' + "".join(objs)
             + "</resources><build>" + "".join(f'<item objectid="{i}"/>' for i in build) + "</build></model>")
    path = tmp_path / "graph.3mf"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("3D/3dmodel.model", model)
    r = run(["-c", COUNTING_LOADER, path], timeout=60)
    if expect is None:
        assert r.returncode == 3 and "contains itself" in r.stdout, (graph, r.stdout, r.stderr[-1000:])
    elif expect > 10 ** 8:
        assert r.returncode == 3 and "expands to" in r.stdout, (expect, r.stdout, r.stderr[-1000:])
    else:
        assert r.returncode == 0 and 0 < int(r.stdout) <= expect, (expect, r.stdout, r.stderr[-1000:])


@st.composite
def accessor_edits(draw):
    keys = st.sampled_from(["count", "byteOffset", "componentType", "type", "bufferView"])
    values = st.one_of(st.integers(-1, 2 ** 33), st.sampled_from([5120, 5121, 5123, 5125, 5126, 9999]),
                       st.sampled_from(["SCALAR", "VEC2", "VEC3", "MAT4", "BOGUS"]), st.none())
    view_keys = st.sampled_from(["byteLength", "byteOffset", "byteStride", "buffer"])
    return (draw(st.lists(st.tuples(st.integers(0, 1), keys, values), min_size=1, max_size=4)),
            draw(st.lists(st.tuples(st.integers(0, 1), view_keys, st.integers(-1, 2 ** 33)), max_size=2)))


@settings(max_examples=20, deadline=None, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(edits=accessor_edits())
def test_generated_glb_accessor_edits_load_or_are_refused(tmp_path, edits):
    """Issue 25: a GLB's accessors and buffer views with counts, offsets, strides, types
    and indices changed: it loads or is refused in one line, under the memory ceiling."""
    accessor_edits_, view_edits = edits

    def edit(doc):
        for which, key, value in accessor_edits_:
            acc = doc["accessors"][which % len(doc["accessors"])]
            if value is None:
                acc.pop(key, None)
            else:
                acc[key] = value
        for which, key, value in view_edits:
            doc["bufferViews"][which % len(doc["bufferViews"])][key] = value
    _, bad = _edited_glb(tmp_path, 0.5, edit, "edited.glb")
    r = run(["-c", COUNTING_LOADER, bad])
    assert r.returncode in (0, 3), (edits, r.returncode, r.stderr[-2000:])


@pytest.mark.parametrize("voxel, background, match", [(1e300, 3.0, "voxel size 1e\\+300 is above 1e\\+30"),
                                                      (0.1, float("inf"), "background value inf, not a finite")])
def test_a_vdb_with_a_huge_voxel_or_an_infinite_background_is_refused(tmp_path, voxel, background, match):
    """Issue 25, item 7: a .vdb voxel of 1e300 overflowed float32 (RuntimeWarning, then
    infinite vertices); an infinite background ended in "vertices must be finite"."""
    import warnings
    import numpy
    import pyopenvdb
    import volcsg
    g = pyopenvdb.FloatGrid(background=background)
    g.transform = pyopenvdb.createLinearTransform(voxel)
    g.copyFromArray(numpy.linspace(-1, 1, 1000, dtype=numpy.float32).reshape(10, 10, 10))
    path = tmp_path / "odd.vdb"
    pyopenvdb.write(str(path), grids=[g])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for load in (volcsg.load_grid, volcsg.load_volume):
            with pytest.raises(volcsg.MeshFileError, match=match) as e:
                load(path)
            assert str(path) in str(e.value)
