"""Hostile input, round four (issue 31): program files read like meshes, arithmetic that
fails at a point named with the point, a field that reaches past its bounds refused,
and every scene number refused where it enters."""
import os
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

import volcsg
from volcsg.errors import BoundsError, ParameterError, ProgramError
from volcsg.shapes.program import MAX_PROGRAM_BYTES

UNIT = ([-1.5] * 3, [1.5] * 3)
BALL_VM = "_0 var-x\n_1 var-y\n_2 var-z\n_3 square _0\n_4 square _1\n_5 square _2\n" \
          "_6 add _3 _4\n_7 add _6 _5\n_8 sqrt _7\n_9 const 1\n_a sub _8 _9\n"


def _cli(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "volcsg", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout)


def _load_within(path, seconds=30):
    """load_program(path) in a thread: its error, or a failure if it blocks."""
    result = {}

    def go():
        try:
            volcsg.load_program(path, bounds=UNIT)
            result["error"] = None
        except Exception as e:      # noqa: BLE001 - the test reads what it was
            result["error"] = e
    t = threading.Thread(target=go, daemon=True)
    t.start()
    t.join(seconds)
    assert not t.is_alive(), f"load_program({path}) blocked"
    return result["error"]


def test_a_program_that_is_a_fifo_is_refused_before_it_is_opened(tmp_path):
    fifo = tmp_path / "prog.vm"
    os.mkfifo(fifo)
    e = _load_within(fifo)
    assert isinstance(e, ProgramError) and str(e) == f"{fifo}: is a FIFO, not a regular file"


def test_a_program_that_is_a_device_or_a_folder_is_refused():
    assert str(_load_within("/dev/zero")) == "/dev/zero: is a device, not a regular file"
    assert "is a folder, not a regular file" in str(_load_within(Path(__file__).parent))


def test_a_huge_sparse_program_is_refused_unread(tmp_path):
    big = tmp_path / "big.vm"
    with open(big, "wb") as f:
        f.truncate(2 ** 30)                 # 1 GiB of holes: nothing on disk
    e = _load_within(big)
    assert isinstance(e, ProgramError) and f"over the {MAX_PROGRAM_BYTES // 2 ** 20} MiB" in str(e)


def test_a_long_line_is_refused_after_reading_only_that_much(tmp_path):
    path = tmp_path / "long.vm"
    path.write_bytes(b"\0" * (MAX_PROGRAM_BYTES - 10))      # one line of NULs, under the size ceiling
    e = _load_within(path)
    assert isinstance(e, ProgramError) and "line 1: over 1000 characters" in str(e)


def test_a_byte_order_mark_is_read_as_nothing(tmp_path):
    plain, marked = tmp_path / "plain.vm", tmp_path / "marked.vm"
    plain.write_text(BALL_VM)
    marked.write_bytes(b"\xef\xbb\xbf" + BALL_VM.encode())
    pts = np.array([[0.0, 0, 0], [0.5, 0.2, 0.1], [2, 0, 0]])
    a, b = volcsg.load_program(plain, bounds=UNIT), volcsg.load_program(marked, bounds=UNIT)
    assert np.array_equal(a(pts), b(pts)) and a(pts)[0] == 1.0


@pytest.mark.parametrize("text, value", [("1/x - 1", "inf"), ("x^-2", "inf"), ("1/(x^2+y^2+z^2) - 1", "inf"),
                                         ("x/x - 0.5", "nan")])
def test_arithmetic_that_fails_at_a_point_names_the_point(text, value):
    f = volcsg.formula(text, bounds=UNIT)
    with pytest.raises(ParameterError, match=rf"formula '.*' evaluates to {value} at \[0\.0, 0\.0, 0\.0\]"):
        f(np.zeros((1, 3)))
    with pytest.raises(ParameterError, match=rf"evaluates to {value} at \[0\.0, 0\.0, 0\.0\]"):
        f.gradient(np.zeros((1, 3)))
    with pytest.raises(ParameterError, match=rf"^the shape evaluates to {value} at \[.*\]: "):
        volcsg.sample(f, 0.1)
    assert np.isfinite(f(np.array([[0.7, 0.3, 0.2]]))).all()      # defined elsewhere: a number


def test_a_program_dividing_by_a_zero_constant_exits_two_in_one_line(tmp_path):
    prog = tmp_path / "div.vm"
    prog.write_text("_0 var-x\n_1 const 0\n_2 div _0 _1\n")
    scene = tmp_path / "div.toml"
    scene.write_text(f'[grid]\nvoxel_size = 0.1\n[objects.p]\ntype = "program"\nfile = "{prog}"\n'
                     'bounds = [[-1, -1, -1], [1, 1, 1]]\n')
    r = _cli("run", scene, "-o", tmp_path / "out", "-q")
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "objects.p" in lines[0] and "evaluates to" in lines[0], r.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("text", ["x*x - 0.25", "log(x*x) + 1"])
def test_a_formula_positive_outside_its_bounds_is_refused_not_meshed_into_a_sheet(text):
    f = volcsg.formula(text, bounds=UNIT)
    with pytest.raises(BoundsError, match=r"the shape is inside at \[.*\], on the edge of the box"):
        volcsg.sample(f, 0.1)
    boxed = volcsg.formula(f"min({text}, 1.4 - abs(x), 1.4 - abs(y), 1.4 - abs(z))", bounds=UNIT)
    m = volcsg.mesh(volcsg.sample(boxed, 0.1))                 # the same field boxed: a closed solid
    assert volcsg.validate(m).ok and np.all(np.abs(m.vertices) <= 1.5)


@pytest.mark.parametrize("params, key", [("{ bounds = 1.0 }", "'bounds'"), ("{ text = 1.0 }", "'text'")])
def test_formula_parameters_named_like_its_arguments_are_refused_by_name(tmp_path, params, key):
    scene = tmp_path / "f.toml"
    scene.write_text(f'[grid]\nvoxel_size = 0.1\n[objects.f]\ntype = "formula"\nformula = "1 - x*x - y*y - z*z"\n'
                     f'parameters = {params}\nbounds = [[-1, -1, -1], [1, 1, 1]]\n')
    r = _cli("run", scene, "-o", tmp_path / "out", "-q")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.strip() == (f"volcsg: error: {scene}: objects.f.parameters: formula: parameter {key} "
                                "shadows an argument of formula(); rename it"), r.stderr


def test_a_whole_number_beyond_float_range_is_a_parameter_error():
    with pytest.raises(ParameterError, match=r"parameter 'r' must be a finite number, got 1000.*\(401 characters\)"):
        volcsg.formula("r - x", r=10 ** 400)


def test_one_seed_rule_for_scene_reconstruct_and_cli():
    """Seeds up to 2^63 - 1 everywhere: the optimiser takes one beyond 2^32 (scipy's own
    limit) through numpy's Generator; below 2^32 its stream is unchanged."""
    from volcsg.restoration.optimizers import differential_evolution

    def fitness(x):
        return ((x - 0.3) ** 2).sum(axis=1)      # creatures as rows
    init = np.random.default_rng(0).uniform(0, 1, (6, 2))
    for seed in (7, 2 ** 32, 2 ** 63 - 1):
        x, f, _ = differential_evolution(fitness, init, ([0, 0], [1, 1]), 3, seed)
        assert np.isfinite(f) and np.all((0 <= x) & (x <= 1))
    a = differential_evolution(fitness, init, ([0, 0], [1, 1]), 3, 7)
    b = differential_evolution(fitness, init, ([0, 0], [1, 1]), 3, 7)
    assert np.array_equal(a[0], b[0])


def test_a_closed_mesh_with_a_non_manifold_edge_is_not_pointed_at_fill():
    from volcsg.sampling.volumes import check_closed
    tet = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])
    fin = np.vstack([tet, [[0, 1, 4]]])                         # a fourth face on edge 0-1
    with pytest.raises(ParameterError) as e:
        check_closed(fin, "m.ply", closed=True)
    assert "non-manifold" in str(e.value) and "Repair non Manifold Edges" in str(e.value)
    assert "volcsg fill" not in str(e.value)
    with pytest.raises(ParameterError, match="close it first with `volcsg fill`, or `close = true`"):
        check_closed(np.vstack([tet, tet[:3] + 4]), "open.ply")


def test_a_domain_too_large_to_mesh_and_prove_is_refused_from_a_coarse_count():
    """The classic CSG solid at 2048 voxels a side: sampled it held 7 GiB and its mesh and
    proof were killed for memory; a count at 4x the voxel size refuses it first."""
    from volcsg.errors import MemoryBudgetError
    from volcsg.pipeline import sample_mesh
    from volcsg.sampling.grid import estimated_blocks
    from volcsg.util import in_pieces
    from volcsg.scene import load_scene
    part = load_scene(Path(__file__).parent.parent / "scenes" / "csg_classic.toml").objects["part"]
    h = 2.7 / 2048
    est = estimated_blocks(part, h)
    assert est is not None and 2e6 < est < 4e6          # 2.7M at 4h x 16 (2.6-2.7M at 8h, 16h)
    with pytest.raises(MemoryBudgetError, match=r"meshing and proving the result would need about .* GiB, "
                                                r"over the budget of 8\.00 GiB; use a larger voxel size"):
        sample_mesh(part, h, memory_budget=8 * 2 ** 30)
    assert estimated_blocks(part, 0.05) is None          # a small domain is not counted twice
    with pytest.raises(MemoryBudgetError, match="needs an estimated .* GiB"):
        volcsg.sample(part, 2.7 / 8192, memory_budget=2 ** 30)
    seen = []
    in_pieces(1000, 3, lambda s, e: seen.append((s, e)))
    assert seen[0] == (0, 3) and seen[-1][1] == 1000 and all(a[1] == b[0] for a, b in zip(seen, seen[1:]))


def _expressions():
    from hypothesis import strategies as st
    leaf = st.sampled_from(["x", "y", "z", "0", "1", "0.5", "2", "1e300"])

    def grow(sub):
        binary = st.tuples(sub, st.sampled_from(["+", "-", "*", "/", "^"]), sub).map(
            lambda t: f"({t[0]} {t[1]} {t[2]})" if t[1] != "^" else f"({t[0]})^{len(t[2]) % 4 - 2}")
        unary = st.tuples(st.sampled_from(["sqrt", "log", "exp", "abs", "sin"]), sub).map(lambda t: f"{t[0]}({t[1]})")
        pair = st.tuples(st.sampled_from(["min", "max", "atan2"]), sub, sub).map(lambda t: f"{t[0]}({t[1]}, {t[2]})")
        return binary | unary | pair
    return st.recursive(leaf, grow, max_leaves=8)


def test_generated_formulas_mesh_or_are_refused_in_one_clean_error():
    """Formulas with divisions, logarithms, roots and powers of every sign (a zero, an
    overflow, a NaN somewhere): sampling gives a valid mesh or a VolcsgError, never a
    SystemError from numba, a ZeroDivisionError or a mesh cut open."""
    from hypothesis import HealthCheck, given, settings

    from volcsg.errors import VolcsgError

    @settings(max_examples=60, deadline=None, database=None, suppress_health_check=list(HealthCheck))
    @given(expr=_expressions(), boxed=st_booleans())
    def check(expr, boxed):
        text = f"min({expr}, 1 - abs(x), 1 - abs(y), 1 - abs(z))" if boxed else expr
        f = volcsg.formula(text, bounds=([-1.2] * 3, [1.2] * 3))
        try:
            m = volcsg.mesh(volcsg.sample(f, 0.25))
        except VolcsgError:
            return
        assert volcsg.validate(m).ok, text
        assert np.all(np.abs(m.vertices) <= 1.2 + 1e-9), text
    check()


def st_booleans():
    from hypothesis import strategies as st
    return st.booleans()


def test_an_unused_formula_parameter_is_refused_by_name():
    with pytest.raises(ParameterError, match=r"formula: parameter 'radius' is not used by the formula"):
        volcsg.formula("r - sqrt(x*x + y*y + z*z)", r=1.0, radius=2.0)
    assert volcsg.formula("r - x", r=1.0)(np.zeros((1, 3)))[0] == 1.0
