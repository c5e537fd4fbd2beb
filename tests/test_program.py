"""Field programs (issue 23): the opcode registry's rules, formulas, the SSA text format,
tape shortening, sections and the pruned sampler, against numpy references."""
import math
import os

import numpy as np
import pytest

import volcsg
from volcsg.errors import BoundsError, ParameterError, ProgramError, SceneError
from volcsg.scene.load import load_scene
from volcsg.shapes.ops import OPS, VAR_X, VAR_Y, VAR_Z
from volcsg.shapes.base import Shape
from volcsg.shapes.program import Builder, Program, lower, read_program, reference_values
from numpy_fields import assert_intervals_hold, field

RNG = np.random.default_rng(23)
UNIT = ([-1, -1, -1], [1, 1, 1])


def op_program(name, positive=False):
    """A program applying opcode ``name`` to two affine functions of x, y, z (operands kept
    away from 0 for the ops that need it)."""
    b = Builder()
    x, y, z = b.var(0), b.var(1), b.var(2)
    u = b.emit(OPS["add"].code, b.emit(OPS["mul"].code, x, b.const(1.7)), b.emit(OPS["mul"].code, y, b.const(0.6)))
    v = b.emit(OPS["sub"].code, b.emit(OPS["mul"].code, z, b.const(-1.3)), b.emit(OPS["mul"].code, x, b.const(0.4)))
    if positive:
        u = b.emit(OPS["add"].code, b.emit(OPS["square"].code, u), b.const(0.2))
        v = b.emit(OPS["add"].code, b.emit(OPS["square"].code, v), b.const(0.3))
    op = OPS[name]
    if op.arity == 1:
        r = b.emit(op.code, u, imm=3.0 if name == "powi" else 0.0)
    else:
        r = b.emit(op.code, u, v)
    return Program(b.tape(r), UNIT, "test", name), op


def reference(name, p, positive=False):
    x, y, z = p.T
    u = x * 1.7 + y * 0.6
    v = z * -1.3 - x * 0.4
    if positive:
        u, v = u * u + 0.2, v * v + 0.3
    op = OPS[name]
    if name == "powi":
        return u ** 3
    return op.ref(u) if op.arity == 1 else op.ref(u, v)


ARITH = [n for n in OPS if OPS[n].arity > 0]
NEEDS_POSITIVE = {"sqrt", "ln", "div"}


@pytest.mark.parametrize("name", ARITH)
def test_each_opcode_value_interval_and_derivative(name):
    pos = name in NEEDS_POSITIVE
    shape, op = op_program(name, pos)
    p = RNG.uniform(-1, 1, (500, 3))
    # the value rule: the numpy reference, to rounding
    np.testing.assert_allclose(shape(p), reference(name, p, pos), rtol=1e-13, atol=1e-13)
    # the interval rule: every sample of a box lies in its bound
    lo = RNG.uniform(-1, 0.8, (200, 3))
    hi = lo + RNG.uniform(0.0, 0.2, (200, 3))
    flo, fhi = shape.interval(lo, hi)
    for k in range(200):
        q = lo[k] + RNG.uniform(0, 1, (30, 3)) * (hi[k] - lo[k])
        vals = reference(name, q, pos)
        assert np.all(vals >= flo[k] - 1e-12 * (1 + abs(flo[k]))), (name, k)
        assert np.all(vals <= fhi[k] + 1e-12 * (1 + abs(fhi[k]))), (name, k)
    # the derivative rule: forward mode against central differences of the reference
    q = RNG.uniform(-0.9, 0.9, (100, 3))
    g = shape.gradient(q)
    e = 1e-6
    fd = np.stack([(reference(name, q + e * np.eye(3)[k], pos) - reference(name, q - e * np.eye(3)[k], pos)) / (2 * e)
                   for k in range(3)], axis=1)
    if name in ("min", "max", "abs"):       # kinks: compare away from them
        u = q @ [1.7, 0.6, 0.0]
        v = q @ [-0.4, 0.0, -1.3]
        away = np.abs(u - v) > 1e-3 if name != "abs" else np.abs(u) > 1e-3
        g, fd = g[away], fd[away]
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-5)


def test_formula_ball_gradient_exact():
    ball = volcsg.formula("1 - sqrt(x*x + y*y + z*z)")
    p = RNG.uniform(-2, 2, (1000, 3))
    analytic = -p / np.linalg.norm(p, axis=1)[:, None]
    assert np.abs(ball.gradient(p) - analytic).max() < 1e-12
    np.testing.assert_array_equal(ball(p), 1 - np.sqrt(p[:, 0] * p[:, 0] + p[:, 1] * p[:, 1] + p[:, 2] * p[:, 2]))


def test_formula_grammar_parameters_and_constants():
    f = volcsg.formula("r^2 - x**2 - (y - c)^2 - z^2 + 0*pi*e", r=2, c=0.5)
    p = RNG.uniform(-3, 3, (200, 3))
    np.testing.assert_allclose(f(p), 4 - p[:, 0] ** 2 - (p[:, 1] - 0.5) ** 2 - p[:, 2] ** 2, atol=1e-12)
    g = volcsg.formula("min(x, y, z) + max(x, -y) - atan2(y, x) + tan(x) / exp(z) - ln(2 + cos(y)) + abs(-x)^3")
    x, y, z = p.T
    ref = (np.minimum(np.minimum(x, y), z) + np.maximum(x, -y) - np.arctan2(y, x) + np.tan(x) / np.exp(z)
           - np.log(2 + np.cos(y)) + np.abs(x) ** 3)
    np.testing.assert_allclose(g(p), ref, rtol=1e-12, atol=1e-12)
    # -x^2 is -(x^2), 2^3^2 is 2^(3^2)
    np.testing.assert_allclose(volcsg.formula("-x^2 + 2^3^2")(p), -x ** 2 + 512.0)
    # a real power: exp(b log a)
    np.testing.assert_allclose(volcsg.formula("(x*x + 1)^1.5")(p), (x * x + 1) ** 1.5, rtol=1e-12)


@pytest.mark.parametrize("text, match", [
    ("1 - ", "expected a number, a name or '\\(' at column 5"),
    ("x +* y", "column 4"),
    ("sqrt(x, y)", "sqrt\\(\\) takes 1 argument, got 2"),
    ("foo(x)", "unknown function 'foo'"),
    ("w + 1", "unknown name 'w' at column 1"),
    ("__import__('os')", "unexpected"),
    ("x $ y", "unexpected '\\$' at column 3"),
    ("(x", "expected '\\)'"),
    ("x y", "expected an operator or the end at column 3"),
    ("", "empty"),
    ("(" * 150 + "x" + ")" * 150, "nested deeper than 100"),
])
def test_formula_errors_name_the_column(text, match):
    with pytest.raises(ProgramError, match=match):
        volcsg.formula(text)


def test_formula_bad_arguments():
    with pytest.raises(ParameterError, match="finite number"):
        volcsg.formula("x - r", r=float("nan"))
    with pytest.raises(ParameterError, match="shadows"):
        volcsg.formula("x", x=1.0)
    with pytest.raises(ParameterError, match="lo < hi"):
        volcsg.formula("x", bounds=([0, 0, 0], [0, 1, 1]))
    with pytest.raises(ParameterError, match="string"):
        volcsg.formula(3.0)


def write(tmp_path, text, name="p.vm"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_load_program_is_the_negation(tmp_path):
    path = write(tmp_path, "# a disc of radius 0.5 (negative inside)\n_0 var-x\n_1 var-y\n_2 square _0\n"
                           "_3 square _1\n_4 add _2 _3\n_5 sqrt _4\n_6 const 0.5\n_7 sub _5 _6\n")
    s = volcsg.load_program(path, bounds=UNIT)
    p = RNG.uniform(-1, 1, (300, 3))
    np.testing.assert_array_equal(s(p), -(np.sqrt(p[:, 0] ** 2 + p[:, 1] ** 2) - 0.5))
    assert s.kind == "program" and "p.vm" in repr(s)


@pytest.mark.parametrize("text, match", [
    ("_0 var-x\n_1 frobnicate _0\n", "line 2: unknown opcode 'frobnicate'"),
    ("_0 var-x\n_1 add _0\n", "line 2: add takes 2 operands, got 1"),
    ("_0 var-x\n_1 add _0 _9\n", "line 2: operand '_9' is not defined"),
    ("_0 const abc\n", "line 1: bad constant 'abc'"),
    ("# only a comment\n\n", "no instructions"),
    ("_0\n", "line 1: expected 'NAME OPCODE ARGS"),
])
def test_load_program_errors_name_the_line(tmp_path, text, match):
    with pytest.raises(ProgramError, match=match):
        volcsg.load_program(write(tmp_path, text))


def test_load_program_unreadable(tmp_path):
    with pytest.raises(ProgramError, match="missing.vm: no such file"):       # as a mesh says it
        volcsg.load_program(tmp_path / "missing.vm")
    (tmp_path / "bin.vm").write_bytes(b"_0 var-x\n\xff\xfe\n")
    with pytest.raises(ProgramError, match="cannot read"):
        volcsg.load_program(tmp_path / "bin.vm")


def test_long_program_loads(tmp_path):
    # 100 000 lines: a union (min) of 25 000 discs along a spiral
    lines = ["x var-x", "y var-y"]
    for i in range(25_000):
        t = i * 0.01
        lines += [f"a{i} const {0.9 * math.cos(t) * i / 25_000}", f"b{i} const {0.9 * math.sin(t) * i / 25_000}",
                  f"u{i} sub x a{i}", f"v{i} sub y b{i}"]
    # keep it at 100k lines: the min chain on a subsample
    prog = "\n".join(lines[:99_000]) + "\n"
    prog += "d0 square u0\ne0 square v0\nf0 add d0 e0\nr const 0.0001\ng0 sub f0 r\n"
    s = volcsg.load_program(write(tmp_path, prog), bounds=UNIT)
    assert len(s.tape) < 20          # only what the result needs
    assert s([[0.0, 0.0, 0.0]])[0] == pytest.approx(0.0001)


def two_discs():
    # far apart: a tile near one decides the min against the other
    return volcsg.formula("max(0.2 - sqrt((x - 0.5)^2 + y^2), 0.2 - sqrt((x + 0.5)^2 + y^2))",
                          bounds=([-1, -1, -1], [1, 1, 1]))


def brute_force(shape, n, z=0.0):
    lo, hi = shape.bounds
    xs = np.linspace(lo[0], hi[0], n)
    ys = np.linspace(lo[1], hi[1], n)[::-1]
    X, Y = np.meshgrid(xs, ys)
    p = np.stack([X.ravel(), Y.ravel(), np.full(X.size, z)], axis=1)
    return (shape(p) > 0).reshape(n, n)


def test_slice_shortens_tapes_and_matches_every_pixel():
    s = two_discs()
    stats = {}
    img = volcsg.slice(s, 300, stats=stats)
    assert img.shape == (300, 300) and img.dtype == bool
    np.testing.assert_array_equal(img, brute_force(s, 300))
    assert stats["pruned"]
    assert stats["mean_tape"][-1] < 0.7 * stats["tape_length"]     # one disc's branch gone
    # the first row is +y: a half-plane y > 0.5 fills the top quarter
    top = volcsg.slice(volcsg.formula("y - 0.5", bounds=UNIT), 101)
    assert top[:25].all() and not top[26:].any()


class Knob(Shape):
    """A node with no arithmetic form: a ball by numpy, with no interval of its own (the
    Lipschitz bound of ``Shape._interval``)."""

    def __init__(self, r=0.5):
        self.r = r
        super().__init__(([-r] * 3, [r] * 3))
        self.lipschitz = 1.0

    def _eval(self, p):
        return self.r - np.sqrt(np.sum(p * p, axis=1))


def test_slice_of_a_tree_with_an_extern():
    part = volcsg.box(1.5) - Knob(0.5).scale([1, 1, 4])    # a numpy node: an extern in the program
    assert not part.program().arithmetic and len(part.program().tape.externs) == 1
    stats = {}
    img = volcsg.slice(part, 130, z=0.1, stats=stats)
    assert not stats["pruned"]
    np.testing.assert_array_equal(img, brute_force(part, 130, 0.1))


def test_slice_pixels_are_square_on_a_long_plate():
    # a 61 x 41 plate with a round hole: the longer side gets the resolution, the hole stays round
    plate = volcsg.box(size=(61.0, 41.0, 10.0)) - volcsg.cylinder(8.0, 20.0)
    for engine in ("program", "numpy"):
        shape = plate if engine == "program" else plate - Knob(0.5).translate((25, 15, 0))
        stats = {}
        img = volcsg.slice(shape, 512, stats=stats)
        assert img.shape == (344, 512)                     # 41 / 61 * 511 + 1 rows
        assert stats["pruned"] is (engine == "program")
        d, (x0, y0) = stats["pixel"], stats["origin"]
        assert d == pytest.approx(61.0 / 511)
        row, col = img[img.shape[0] // 2], img[:, img.shape[1] // 2]
        across = (~row[100:-100]).sum(), (~col[50:-50]).sum()        # the hole, not the plate's edges
        assert abs(across[0] - across[1]) <= 1 and across[0] * d == pytest.approx(16.0, abs=2 * d)
        # every pixel is the shape's value at its centre
        c, r = np.meshgrid(np.arange(img.shape[1]), np.arange(img.shape[0]))
        p = np.stack([x0 + c.ravel() * d, y0 - r.ravel() * d, np.zeros(c.size)], axis=1)
        np.testing.assert_array_equal(img.ravel(), shape(p) > 0)


def test_slice_in_a_window():
    s = two_discs()
    whole = volcsg.slice(s, 300)
    lo, hi = s.bounds
    assert np.array_equal(volcsg.slice(s, 300, bounds=s.bounds), whole)        # 3-D bounds: their x-y
    stats = {}
    img = volcsg.slice(s, 200, bounds=((lo[0], lo[1]), (0.5 * (lo[0] + hi[0]), hi[1])), stats=stats)
    assert img.shape[0] == 200 and stats["origin"][0] == pytest.approx(lo[0], abs=stats["pixel"])
    # a formula without bounds is sliced in a window
    half = volcsg.slice(volcsg.formula("y - 0.5"), 101, bounds=((-1, -1), (1, 1)))
    assert half[:25].all() and not half[26:].any()
    for bad in (((0, 0), (0, 1)), ((0, 0), (1, float("nan"))), "window", ((0, 0),)):
        with pytest.raises(ParameterError, match="bounds must be"):
            volcsg.slice(s, 64, bounds=bad)


def test_slice_arguments():
    with pytest.raises(BoundsError, match="x-y bounds"):
        volcsg.slice(volcsg.formula("1 - x*x"), 64)
    with pytest.raises(ParameterError, match="resolution"):
        volcsg.slice(two_discs(), 1)
    with pytest.raises(ParameterError, match="slice\\(\\) takes a Shape"):
        volcsg.slice("x", 64)


def test_lowered_csg_matches_the_tree():
    a = volcsg.formula("0.6 - sqrt(x*x + y*y + z*z)", bounds=UNIT)
    b = volcsg.formula("0.3 - abs(x)", bounds=UNIT)
    tree = ((a - b.rotate([1, 1, 0], 30).translate([0.1, 0, 0])) | ~b.offset(-0.05).scale(0.5)) & a
    prog = lower(tree)
    assert prog is not None and prog.kind == "lowered"
    p = RNG.uniform(-1, 1, (2000, 3))
    np.testing.assert_allclose(prog(p), field(tree, p), atol=1e-12)     # numpy per node (tests/numpy_fields.py): the reference
    mixed = lower(Knob(0.4).translate([0.2, 0, 0]) | a)               # a numpy node: one extern
    assert len(mixed.tape.externs) == 1
    np.testing.assert_allclose(mixed(p), np.maximum(0.4 - np.linalg.norm(p - [0.2, 0, 0], axis=1),
                                                    0.6 - np.linalg.norm(p, axis=1)), atol=1e-12)
    # round and chamfer joins project onto their operands at other points: the join is
    # called (numpy over the operands' own programs)
    for j in (volcsg.intersection(a, b, round=0.1), volcsg.intersection(a, b, chamfer=0.1)):
        assert len(lower(j).tape.externs) == 1 and lower(j).tape.externs[0][0] is j
    assert lower(volcsg.intersection(a, b, k=0.1)).arithmetic


def test_extern_values_intervals_and_gradients_through_a_map():
    # a numpy node under a rotation and a scale, inside arithmetic CSG: its coordinates are
    # tapes of their own, its gradient chains through their Jacobian
    knob = Knob(0.5).scale([1.0, 0.5, 2.0]).rotate([1, 2, 3], 40).translate([0.1, -0.2, 0])
    tree = (knob | volcsg.sphere(0.3, [0.5, 0.5, 0])) - volcsg.cylinder(0.1, 3.0)
    prog = tree.program()
    assert len(prog.tape.externs) == 1 and prog.kind == "lowered"
    p = RNG.uniform(-1, 1, (3000, 3))
    np.testing.assert_allclose(prog(p), field(tree, p), atol=1e-12)
    blo = RNG.uniform(-1, 0.8, (200, 3))
    bhi = blo + RNG.uniform(0, 0.2, (200, 3))
    assert_intervals_hold(tree, blo, bhi, RNG, 40, finite=True)
    val, grad = prog.value_gradient(p[:500])
    e = 1e-6
    fd = np.stack([(field(tree, p[:500] + e * np.eye(3)[k]) - field(tree, p[:500] - e * np.eye(3)[k])) / (2 * e)
                   for k in range(3)], axis=1)
    close = np.all(np.abs(grad - fd) < 1e-4, axis=1)
    assert close.mean() > 0.97
    # inlined into a larger program, the extern comes along with its coordinates
    outer = lower(prog.translate([0.3, 0, 0]) & volcsg.box(1.5))
    np.testing.assert_allclose(outer(p), np.minimum(field(tree, p - [0.3, 0, 0]), field(volcsg.box(1.5), p)),
                               atol=1e-12)
    # sampled level by level (the numba walk takes no extern): the same voxels as numpy
    g = volcsg.sample(tree, 0.05)
    assert not g.stats["compiled"] and "tape_lengths" not in g.stats
    lo, hi = g.index_bbox()
    v = g.values(lo, hi - lo + 1)
    near = np.abs(v) < 0.99 * 3 * 0.05                     # the band's samples (else the background)
    ref = field(tree, (np.argwhere(near) + lo) * 0.05)
    assert near.sum() > 1000
    np.testing.assert_allclose(v[near], ref.astype(np.float32), rtol=1e-6, atol=1e-7)


def test_sampled_formula_ball_is_the_sphere():
    ball = volcsg.formula("0.8 - sqrt(x*x + y*y + z*z)", bounds=([-0.8] * 3, [0.8] * 3))
    g = volcsg.sample(ball, 0.05)
    ref = volcsg.sample(volcsg.sphere(0.8), 0.05)
    # the interval of sqrt of squares is the sphere's exact bound: the same blocks
    assert g.stats["active_blocks"] == ref.stats["active_blocks"]
    assert g.stats["tape_lengths"]["full"] == len(ball.tape)
    lo, hi = ref.index_bbox()
    shape = tuple(np.asarray(hi) - np.asarray(lo) + 1)
    np.testing.assert_allclose(g.values(lo, shape), ref.values(lo, shape), atol=1e-6, equal_nan=True)
    report = volcsg.validate(volcsg.mesh(g))
    assert report.ok and report.genus == 0 and report.components == 1
    assert report.volume == pytest.approx(4 / 3 * math.pi * 0.8 ** 3, rel=0.01)


def test_sampled_program_tapes_shorten_with_depth():
    s = volcsg.formula("max(" + ", ".join(f"0.08 - sqrt((x - {c})^2 + y^2 + z^2)" for c in np.linspace(-0.8, 0.8, 5))
                       + ")", bounds=UNIT)
    g = volcsg.sample(s, 0.02)
    levels = g.stats["tape_lengths"]["levels"]
    assert levels[-1]["mean_tape"] < 0.5 * g.stats["tape_lengths"]["full"]
    report = volcsg.validate(volcsg.mesh(g))
    assert report.ok and report.components == 5


def scene(tmp_path, objects, extra=""):
    path = tmp_path / "s.toml"
    path.write_text(f'[scene]\nname = "t"\n[grid]\nvoxel_size = 0.1\n{objects}\n{extra}')
    return path


def test_scene_formula_and_program(tmp_path):
    write(tmp_path, "_0 var-x\n_1 var-y\n_2 var-z\n_3 square _0\n_4 square _1\n_5 square _2\n_6 add _3 _4\n"
                    "_7 add _6 _5\n_8 sqrt _7\n_9 const 0.7\n_a sub _8 _9\n", "ball.vm")
    sc = load_scene(scene(tmp_path, '[objects.f]\ntype = "formula"\nformula = "r - sqrt(x^2 + y^2 + z^2)"\n'
                                    'parameters = { r = 0.9 }\nbounds = [[-1, -1, -1], [1, 1, 1]]\n'
                                    '[objects.p]\ntype = "program"\nfile = "ball.vm"\nbounds = [[-1, -1, -1], [1, 1, 1]]\n'
                                    '[objects.both]\nexpr = "f - p"\n'))
    f, p = sc.objects["f"], sc.objects["p"]
    assert isinstance(f, Program) and isinstance(p, Program)
    assert f([[0.0, 0.0, 0.0]])[0] == pytest.approx(0.9) and p([[0.0, 0.0, 0.0]])[0] == pytest.approx(0.7)
    assert lower(sc.objects["both"]) is not None


@pytest.mark.parametrize("obj, key, match", [
    ('type = "formula"\nformula = "sqrt(x, y)"', "objects.a.formula", "sqrt\\(\\) takes 1"),
    ('type = "formula"\nformula = "x - k"', "objects.a.formula", "unknown name 'k'"),
    ('type = "formula"\nformula = "x - k"\nparameters = { k = "one" }', "objects.a.parameters", "finite number"),
    ('type = "formula"\nformula = "x"\nparameters = { x = 1 }', "objects.a.parameters", "shadows"),
    ('type = "formula"', "objects.a.formula", "missing"),
    ('type = "program"\nfile = "bad.vm"', "objects.a.file", "line 2: unknown opcode"),
    ('type = "program"\nfile = "none.vm"', "objects.a.file", "none.vm: no such file"),
])
def test_scene_errors_name_the_key(tmp_path, obj, key, match):
    write(tmp_path, "_0 var-x\n_1 cube _0\n", "bad.vm")
    with pytest.raises(SceneError, match=match) as e:
        load_scene(scene(tmp_path, f"[objects.a]\n{obj}\n"))
    assert key in str(e.value)


def test_vars_are_registered_opcodes():
    # the registry is the one table the parsers and kernels share
    assert (OPS["var-x"].code, OPS["var-y"].code, OPS["var-z"].code) == (VAR_X, VAR_Y, VAR_Z)
    b, r = read_program(["a var-x", "b var-z", "c min a b"])
    assert len(b.tape(r)) == 3
    assert os.path.basename(volcsg.shapes.program.__file__) == "program.py"


def node_shapes():
    """One of every built-in node type with an arithmetic form."""
    v = volcsg
    return {
        "sphere": v.sphere(0.7, [0.1, 0.2, 0.3]), "box": v.box([1, 0.8, 0.6], rounding=0.1),
        "cylinder": v.cylinder(0.3, 1.2), "tilted_cylinder": v.cylinder(0.3, 1.2, axis=[1, 1, 0.3]),
        "cone": v.cone(0.5, 1.0, top_radius=0.1, axis=[0.2, 0.1, 1]), "torus": v.torus(0.6, 0.2, axis=[0, 1, 1]),
        "ellipsoid": v.ellipsoid([0.5, 0.7, 0.9]), "halfspace": v.halfspace([0, 0, 0.1], [0.3, 0.4, 1]),
        "drill_ball": v.drill([0, 0, 1], [0, 0, -1], 0.4, 1.2, tip="ball"),
        "drill_cone": v.drill([0, 0, 1], [0.1, 0, -1], 0.4, 1.2, tip="cone"),
        "drill_flat": v.drill([0, 0, 1], [0, 0, -1], 0.4, 1.2, tip="flat"),
        "blend": v.blend_union(v.sphere(0.5), v.box(0.8).translate([0.5, 0, 0])),
        "blend_inter": v.blend_intersection(v.sphere(0.6), v.box(0.8)),
        "rfunc": v.union(v.sphere(0.5), v.box(0.6).translate([0.3, 0, 0]), kind="rfunc"),
        "rfunc_inter": v.intersection(v.sphere(0.7), v.box(1.0), kind="rfunc"),
        "smooth": v.union(v.sphere(0.5), v.box(0.6).translate([0.4, 0, 0]), k=0.1),
        "smooth_inter": v.intersection(v.sphere(0.7), v.box(1.0), k=0.1),
        "shell": v.sphere(0.8).shell(0.1), "offset": v.offset(v.box(0.8), 0.1),
        "complement": v.sphere(0.5) - v.sphere(0.3),
        "extrude": v.extrude(v.rectangle([0.8, 0.5], rounding=0.1), 0.6),
        "revolve": v.revolve(v.circle(0.2, [0.5, 0])),
        "transformed": v.box(1.0).rotate([1, 2, 3], 33).scale(1.3).translate([0.1, 0, 0]),
        "twist": v.twist(v.box([1.5, 0.5, 1.5]), 1.0), "bend": v.bend(v.box([1.6, 0.3, 0.3]), 0.5),
        "taper": v.taper(v.box(1.2), 0.5), "taper_up": v.taper(v.sphere(0.6), 1.7, z0=0.5, z1=-0.4),
        "extrude_twist": v.extrude(v.rectangle([1.2, 0.6]), 1.0, twist=90),
        "extrude_twist_taper": v.extrude(v.circle(0.5, [0.1, 0.0]), 1.2, twist=-40, taper=0.6),
        "polygon": v.extrude(v.regular_polygon(5, 0.6), 0.8),
        "concave_polygon": v.extrude(v.polygon([[-0.6, -0.5], [0.7, -0.4], [0.0, 0.0], [0.6, 0.6], [-0.5, 0.4]]), 1.0),
        "repeat": v.repeat(v.sphere(0.2), 0.5, count=2),
        "repeat_xy": v.repeat(v.box(0.3).rotate([0, 0, 1], 20), [0.45, 0.6, 0], count=[1, 2, 0]),
    }


@pytest.mark.parametrize("name", list(node_shapes()))
def test_every_node_type_lowers_to_its_numpy_field(name):
    s = node_shapes()[name]
    prog = lower(s)
    assert prog.arithmetic, name
    lo, hi = s.bounds
    lo, hi = np.where(np.isfinite(lo), lo, -1.5) - 0.2, np.where(np.isfinite(hi), hi, 1.5) + 0.2
    p = RNG.uniform(lo, hi, (3000, 3))
    ref = field(s, p)                                       # the numpy formulas (tests/numpy_fields.py): the reference
    np.testing.assert_allclose(prog(p), ref, rtol=1e-12, atol=1e-12)
    assert s.program() is not None
    np.testing.assert_array_equal(s(p), prog(p))           # __call__ goes through the program
    np.testing.assert_array_equal(reference_values(prog.tape, p), prog(p))   # numpy per opcode: the same bits
    # intervals hold every sample of their box
    blo = RNG.uniform(lo, hi - 0.1, (100, 3))
    bhi = blo + RNG.uniform(0.0, 0.3, (100, 3))
    assert_intervals_hold(s, blo, bhi, RNG, 40, label=name)
    # exact gradients against central differences of the numpy field, away from kinks
    g = s.gradient(p[:300])
    e = 1e-6
    fd = np.stack([(field(s, p[:300] + e * np.eye(3)[k]) - field(s, p[:300] - e * np.eye(3)[k])) / (2 * e)
                   for k in range(3)], axis=1)
    close = np.all(np.abs(g - fd) < 1e-4, axis=1)
    assert close.mean() > 0.97, (name, close.mean())


def test_axis_aligned_primitives_are_bit_identical():
    p = RNG.uniform(-1.5, 1.5, (5000, 3))
    for s in (volcsg.sphere(0.7, [0.1, 0.2, 0.3]), volcsg.box([1, 0.8, 0.6], rounding=0.1),
              volcsg.cylinder(0.3, 1.2, axis=[1, 0, 0]), volcsg.ellipsoid([0.5, 0.7, 0.9]),
              (volcsg.box(1.5) & volcsg.sphere(1.0)) - volcsg.cylinder(0.4, 3)):
        np.testing.assert_array_equal(lower(s)(p), field(s, p))


def test_a_user_node_is_one_registration():
    from volcsg.shapes.base import Shape
    from volcsg.shapes.program import register

    class Slab(Shape):
        def __init__(self, t):
            self.t = t
            super().__init__(([-1.0, -1.0, -t], [1.0, 1.0, t]))

        def _eval(self, p):
            return self.t - np.abs(p[:, 2])

    part = Slab(0.2) & volcsg.sphere(0.8)
    assert not part.program().arithmetic                   # not registered: an extern
    register(Slab, lambda s, b, xyz: b.sub(b.c(s.t), b.abs(xyz[2])))
    part = Slab(0.2) & volcsg.sphere(0.8)
    assert part.program().arithmetic
    g = volcsg.sample(part, 0.05)
    assert "tape_lengths" in g.stats
    rep = volcsg.validate(volcsg.mesh(g))
    assert rep.ok and rep.genus == 0
    with pytest.raises(ParameterError, match="Shape subclass"):
        register(int, lambda s, b, xyz: 0)
