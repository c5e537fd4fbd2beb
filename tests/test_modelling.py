"""The modelling vocabulary (issue 15): profiles, extrude/revolve, shell, joins with one
radius, repetition and warps; bounds that compose through blends of blends.

Volumes are checked against formulas at 1/128 of each shape's extent (1 %), intervals
against sampled values (hypothesis), the tape against numpy, and the bracket scene for
its genus.
"""
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import volcsg
from volcsg import (bend, circle, difference, extrude, halfspace, intersection, mirror, polar_array,
                    polygon, rectangle, regular_polygon, repeat, revolve, shell, taper, twist, union)
from volcsg.errors import BoundsError, ParameterError
from volcsg.scene.expr import parse
from volcsg.scene.load import load_scene
from volcsg.shapes.csg import reach
from volcsg.shapes.program import lower
from numpy_fields import field

PI = np.pi
ROOT = Path(__file__).resolve().parent.parent
K = R = 0.2


def lens(r, d):
    """Volume of the intersection of two balls of radius ``r`` whose centres are ``d`` apart."""
    return PI * (4 * r + d) * (2 * r - d) ** 2 / 12


def shoelace(v):
    return 0.5 * abs(np.dot(v[:, 0], np.roll(v[:, 1], -1)) - np.dot(v[:, 1], np.roll(v[:, 0], -1)))


def strips(a, b, **join):
    """The rectangle |x| < a, |y| < b as the intersection of four exact half-planes."""
    hs = [halfspace((a, 0, 0), (1, 0, 0)), halfspace((-a, 0, 0), (-1, 0, 0)),
          halfspace((0, b, 0), (0, 1, 0)), halfspace((0, -b, 0), (0, -1, 0))]
    return intersection(*hs, **join)


def plus(**join):
    """A plus sign of two 2 x 0.5 bars (area 1.75), its 4 concave corners joined."""
    return union(rectangle([2.0, 0.5]), rectangle([0.5, 2.0]), **join)


def notched(**join):
    """A 1.6 square less its upper-right quarter (area 1.92): two convex corners joined."""
    return difference(rectangle(1.6), rectangle(1.6, center=(0.8, 0.8)), **join)


def bend_area(k, lx, ly, n=1500):
    """Area of {(x, y): R(k x) (x, y) in the rectangle [-lx, lx] x [-ly, ly]} (midpoint rule)."""
    r = np.hypot(lx, ly)
    xs = (np.arange(n) + 0.5) / n * 2 * r - r
    x, y = np.meshgrid(xs, xs, indexing="ij")
    c, s = np.cos(k * x), np.sin(k * x)
    inside = (abs(c * x - s * y) <= lx) & (abs(s * x + c * y) <= ly)
    return np.count_nonzero(inside) * (2 * r / n) ** 2


CONCAVE = np.array([[0, 0], [1.2, 0], [1.2, 1.0], [0.6, 0.4], [0, 1.0]]) - [0.6, 0.5]
PENTAGON = 2.5 * 0.7 ** 2 * np.sin(np.radians(72))

# name: (shape, exact volume).  Joins of perpendicular faces: a round of radius r adds (or
# removes) (1 - pi/4) r^2 per corner, a chamfer r^2 / 2, a smooth join of width k k^2 / 6.
CASES = {
    "extrude": (lambda: extrude(rectangle([1.6, 1.0], rounding=0.25), 0.6), (1.6 - (4 - PI) * 0.0625) * 0.6),
    "extrude_polygon": (lambda: extrude(polygon(CONCAVE), 0.5), shoelace(CONCAVE) * 0.5),
    "extrude_twist": (lambda: extrude(rectangle([1.2, 0.6]), 1.0, twist=90), 0.72),
    "extrude_taper": (lambda: extrude(circle(0.6), 1.0, taper=0.5), PI * 0.36 * 1.75 / 3),
    "extrude_twist_taper": (lambda: extrude(regular_polygon(5, 0.7), 1.0, twist=60, taper=0.6),
                            PENTAGON * (1 + 0.6 + 0.36) / 3),
    "revolve_torus": (lambda: revolve(circle(0.25), 0.75), 2 * PI ** 2 * 0.75 * 0.0625),
    "revolve_rectangle": (lambda: revolve(rectangle([0.6, 0.8], center=(0.5, 0.0))), PI * 0.6 * 0.8),
    "shell_inside": (lambda: shell(volcsg.sphere(0.9), 0.15), 4 / 3 * PI * (0.9 ** 3 - 0.75 ** 3)),
    "shell_center": (lambda: shell(volcsg.box(1.2), 0.1, side="center"),
                     1.2 ** 3 + 6 * 1.44 * 0.05 + 3 * PI * 1.2 * 0.0025 + 4 / 3 * PI * 0.05 ** 3 - 1.1 ** 3),
    "shell_outside": (lambda: shell(volcsg.sphere(0.7), 0.2, side="outside"), 4 / 3 * PI * (0.9 ** 3 - 0.7 ** 3)),
    "union_k": (lambda: extrude(plus(k=K), 0.5), (1.75 + 4 * K * K / 6) * 0.5),
    "union_round": (lambda: extrude(plus(round=R), 0.5), (1.75 + 4 * (1 - PI / 4) * R * R) * 0.5),
    "union_chamfer": (lambda: extrude(plus(chamfer=R), 0.5), (1.75 + 2 * R * R) * 0.5),
    "intersection_k": (lambda: extrude(strips(0.8, 0.5, k=K), 0.5), (1.6 - 4 * K * K / 6) * 0.5),
    "intersection_round": (lambda: extrude(strips(0.8, 0.5, round=R), 0.5), (1.6 - (4 - PI) * R * R) * 0.5),
    "intersection_chamfer": (lambda: extrude(strips(0.8, 0.5, chamfer=R), 0.5), (1.6 - 2 * R * R) * 0.5),
    "difference_k": (lambda: extrude(notched(k=K), 0.5), (1.92 - 2 * K * K / 6) * 0.5),
    "difference_round": (lambda: extrude(notched(round=R), 0.5), (1.92 - 2 * (1 - PI / 4) * R * R) * 0.5),
    "difference_chamfer": (lambda: extrude(notched(chamfer=R), 0.5), (1.92 - R * R) * 0.5),
    "repeat": (lambda: repeat(volcsg.sphere(0.25), 0.7, count=1), 27 * 4 / 3 * PI * 0.25 ** 3),
    "repeat_overlapping": (lambda: repeat(volcsg.sphere(0.5), (0.8, 0, 0), count=2),
                           5 * 4 / 3 * PI * 0.125 - 4 * lens(0.5, 0.8)),
    "repeat_off_centre": (lambda: repeat(volcsg.sphere(0.2, (0.9, 0.0, 0.0)), (0.5, 0, 0), count=2),
                          5 * 4 / 3 * PI * 0.2 ** 3),
    "mirror": (lambda: mirror(volcsg.sphere(0.4, (0.5, 0.1, 0.0))), 2 * 4 / 3 * PI * 0.4 ** 3),
    "polar_array": (lambda: polar_array(volcsg.cylinder(0.2, 0.4), 6, offset=0.7), 6 * PI * 0.04 * 0.4),
    "twist": (lambda: twist(volcsg.box((1.5, 0.5, 1.5)), 1.0), 1.5 * 0.5 * 1.5),
    "bend": (lambda: bend(volcsg.box((1.6, 0.3, 0.3)), 0.5), None),      # area by quadrature
    "taper": (lambda: taper(volcsg.box(1.2), 0.5), 1.44 * 1.2 * 1.75 / 3),
}
GENUS = {"revolve_torus": 1, "revolve_rectangle": 1}     # the handles summed over the components
COMPONENTS = {"repeat": 27, "repeat_off_centre": 5, "mirror": 2, "polar_array": 6,
              "shell_inside": 2, "shell_center": 2, "shell_outside": 2}   # the parts (balls: genus 0 each)


@pytest.mark.parametrize("name", sorted(CASES))
def test_volume_within_one_percent_at_1_128(name):
    shape, exact = CASES[name][0](), CASES[name][1]
    if exact is None:
        exact = bend_area(0.5, 0.8, 0.15) * 0.3
    lo, hi = shape.bounds
    grid = volcsg.sample(shape, float((hi - lo).max()) / 128)
    rep = volcsg.validate(volcsg.mesh(grid))
    assert rep.ok, rep.problems
    assert rep.volume == pytest.approx(exact, rel=0.01)
    assert rep.genus == GENUS.get(name, 0) and rep.components == COMPONENTS.get(name, 1)


def _manifold_repeat():
    from manifold3d import Manifold
    bar = Manifold.cube([0.6, 0.2, 0.2], center=True).rotate([0, 0, 30])
    ref = bar.translate([-0.6, 0, 0])
    for i in range(-1, 3):
        ref = ref + bar.translate([0.3 * i, 0, 0])
    return repeat(volcsg.box((0.6, 0.2, 0.2)).rotate((0, 0, 1), 30), (0.3, 0, 0), count=(2, 0, 0)), ref


def _manifold_polar():
    from manifold3d import Manifold
    arm = Manifold.cube([0.8, 0.25, 0.25], center=True).translate([0.5, 0, 0])
    ref = arm
    for i in range(1, 5):
        ref = ref + arm.rotate([0, 0, 72 * i])
    return polar_array(volcsg.box((0.8, 0.25, 0.25)), 5, offset=0.5), ref


@pytest.mark.parametrize("make", [_manifold_repeat, _manifold_polar], ids=["repeat", "polar_array"])
def test_overlapping_copies_match_manifold3d_booleans(make):
    """Copies whose bounds overlap: each point must evaluate every copy that may hold it."""
    shape, ref = make()
    lo, hi = shape.bounds
    rep = volcsg.validate(volcsg.mesh(volcsg.sample(shape, float((hi - lo).max()) / 128)))
    assert rep.ok and rep.genus == ref.genus() + rep.components - 1     # manifold3d's: 1 - chi/2 in all
    assert rep.volume == pytest.approx(ref.volume(), rel=0.01)


@pytest.mark.parametrize("name", sorted(CASES))
def test_bounds_hold_the_solid(name):
    shape = CASES[name][0]()
    lo, hi = shape.bounds
    assert shape.bounded
    p = np.random.default_rng(5).uniform(lo - 1, hi + 1, (40000, 3))
    outside = np.any((p < lo) | (p > hi), axis=1)
    assert np.all(shape(p[outside]) <= 0)


_SHAPES = {name: case[0]() for name, case in CASES.items()}


@settings(max_examples=150, deadline=None)
@given(name=st.sampled_from(sorted(_SHAPES)),
       c=st.tuples(*[st.floats(-1.3, 1.3)] * 3),
       w=st.tuples(*[st.floats(0.001, 0.9)] * 3),
       seed=st.integers(0, 2 ** 31))
def test_interval_bounds_contain_every_value(name, c, w, seed):
    shape = _SHAPES[name]
    lo, hi = np.array(c) - np.array(w), np.array(c) + np.array(w)
    p = np.random.default_rng(seed).uniform(lo, hi, (300, 3))
    p = np.vstack([p, lo, hi, 0.5 * (lo + hi)])
    flo, fhi = shape.interval(lo[None], hi[None])
    v = shape(p)
    assert flo[0] <= v.min() + 1e-9 and v.max() <= fhi[0] + 1e-9


# round and chamfer joins project onto their operands at other points: the join is an
# extern of the program, numpy over its operands' own programs
EXTERN = {f"{op}_{j}" for op in ("union", "intersection", "difference") for j in ("round", "chamfer")}


@pytest.mark.parametrize("name", sorted(CASES))
def test_the_new_nodes_lower(name):
    shape = _SHAPES[name]
    c = lower(shape)
    p = np.random.default_rng(11).uniform(-1.5, 1.5, (5000, 3))
    assert np.allclose(c(p), field(shape, p), rtol=1e-12, atol=1e-12)
    assert c.arithmetic == (name not in EXTERN)


def test_profiles_are_exact_2d_distances():
    p = np.random.default_rng(2).uniform(-2, 2, (5000, 3))
    square = polygon([[-0.5, -0.3], [0.5, -0.3], [0.5, 0.3], [-0.5, 0.3]])
    assert np.allclose(square(p), rectangle([1.0, 0.6])(p), atol=1e-12)
    assert np.allclose(polygon(square.vertices[::-1])(p), square(p), atol=1e-12)   # either winding
    d = np.hypot(p[:, 0] - 0.2, p[:, 1])
    assert np.allclose(circle(0.7, (0.2, 0.0))(p), 0.7 - d)
    moved = p + [0, 0, 5]
    assert np.array_equal(square(p), square(moved))          # constant along z
    hexagon = regular_polygon(6, 1.0)
    assert hexagon([[0.0, 0.0, 0.0]])[0] == pytest.approx(np.sqrt(3) / 2)
    lo, hi = square.bounds
    assert np.isinf(lo[2]) and np.isinf(hi[2])


def test_sdf_readme_example_translates_line_for_line():
    X, Y, Z = np.eye(3)
    f = volcsg.sphere(1) & volcsg.box(1.5)
    c = volcsg.cylinder(0.5, 3.0)
    f -= c.orient(X) | c.orient(Y) | c.orient(Z)
    rep = volcsg.validate(volcsg.mesh(volcsg.sample(f, 0.04)))
    assert rep.ok and rep.genus == 5
    lo, hi = c.orient(X).bounds
    assert np.allclose(lo, (-1.5, -0.5, -0.5)) and np.allclose(hi, (1.5, 0.5, 0.5))
    assert np.allclose(c.orient(-Z)([[0, 0.4, 1.4]]), c([[0, 0.4, 1.4]]))


def test_extrude_of_a_rotated_profile_is_bounded():
    bar = rectangle([2.0, 0.2]).rotate((0, 0, 1), 45)
    part = extrude(union(bar, circle(0.3), round=0.05), 0.5)
    lo, hi = part.bounds
    assert part.bounded and np.all(hi[:2] < 0.9) and hi[2] == 0.25


# -- bounds that compose: blends of blends need no bounds= ---------------------------------------

def _chain(op, n=20):
    c = np.random.default_rng(0).uniform(-1, 1, (n, 3))
    s = volcsg.sphere(0.3, c[0])
    for x in c[1:]:
        s = op(s, volcsg.sphere(0.3, x))
    return s, (c.min(axis=0) - 0.8, c.max(axis=0) + 0.8)


@pytest.mark.parametrize("op", [lambda a, b: volcsg.blend_union(a, b, a0=0.1, a1=0.1, a2=0.1),
                                lambda a, b: union(a, b, k=0.1)], ids=["pasko", "smooth"])
def test_chained_blends_of_twenty_spheres_need_no_bounds(op):
    chained, hand = _chain(op)
    lo, hi = chained.bounds
    p = np.random.default_rng(3).uniform(lo - 1, hi + 1, (30000, 3))
    outside = np.any((p < lo) | (p > hi), axis=1)
    assert np.all(chained(p[outside]) <= 0)
    auto = volcsg.sample(chained, 2.6 / 64)
    given_ = volcsg.sample(chained, 2.6 / 64, bounds=hand)
    assert auto.stats["evaluated_points"] <= given_.stats["evaluated_points"]


def test_smooth_union_reaches_at_most_k():
    a, b = volcsg.sphere(0.5), volcsg.sphere(0.5, (0.6, 0, 0))
    s = union(a, b, k=0.4)
    lo, hi = s.bounds
    assert np.allclose(lo, -0.5 - 0.1, atol=1e-3) and hi[0] == pytest.approx(1.1 + 0.1, abs=1e-3)
    assert s([[0.3, 0.42, 0.0]])[0] > 0 > union(a, b)([[0.3, 0.42, 0.0]])[0]   # filled at the seam


def test_offsets_and_transforms_of_blends_compose():
    blob = volcsg.blend_union(volcsg.sphere(0.5), volcsg.sphere(0.5, (0.8, 0, 0)), a0=0.2, a1=0.2, a2=0.2)
    grown = blob.rotate((0, 1, 1), 30).translate((1, 0, 0)).offset(0.1)
    again = volcsg.blend_union(grown, volcsg.box(0.4, center=(2, 0, 0)), a0=0.1)
    for s in (grown, again):
        lo, hi = s.bounds
        p = np.random.default_rng(4).uniform(lo - 1, hi + 1, (30000, 3))
        outside = np.any((p < lo) | (p > hi), axis=1)
        assert s.bounded and np.all(s(p[outside]) <= 0)
    with pytest.raises(BoundsError, match="bounds"):
        union(volcsg.ellipsoid((1, 0.5, 0.5)), volcsg.ellipsoid((0.5, 1, 0.5)), k=0.2)


def test_reach_of_a_distance_field_is_minus_the_distance():
    lo, hi, phi = reach(volcsg.sphere(1.0))
    assert np.allclose(phi(np.array([0.0, 2.0])), [0.0, -2.0])


# -- the bracket scene -------------------------------------------------------------------------

def test_bracket_scene_is_a_valid_genus_8_part():
    scene = load_scene(ROOT / "scenes" / "bracket.toml")
    part = scene.objects["bracket"]
    rep = volcsg.validate(volcsg.mesh(volcsg.sample(part, 0.1)))
    assert rep.ok and rep.genus == 8          # 3 bolt holes, the bore, 4 screw holes
    # the chamfered difference and the filleted frame are joins evaluated with numpy (externs);
    # every cutter and the frame's ribs and housing are opcodes whole
    frame, *cutters = part.children
    for s in (*cutters, *frame.children[1:]):
        assert lower(s).arithmetic
    assert not lower(part).arithmetic


def test_scene_functions_and_methods():
    r = lambda name, text, pos: volcsg.sphere(1.0)
    s = parse("shell(extrude(polygon([[0, 0], [1, 0], [0, 1]]), 0.5, twist=30), 0.05, side='center')", r)
    assert s.bounded
    assert np.allclose(volcsg.sphere(1.0).shell(0.1)([[0, 0, 0.95]]),
                       shell(volcsg.sphere(1.0), 0.1)([[0, 0, 0.95]]))
    assert circle(1.0).extrude(2.0).bounds[1][2] == 1.0


@pytest.mark.parametrize("call, match", [
    (lambda: circle(-1.0), "radius must be positive"),
    (lambda: rectangle([1.0, 2.0], rounding=0.6), "rounding must be at most half"),
    (lambda: polygon([[0, 0], [1, 1]]), "at least 3"),
    (lambda: polygon([[0, 0], [1, 1], [2, 2]]), "enclose an area"),
    (lambda: regular_polygon(2, 1.0), "n must be a whole number"),
    (lambda: extrude(circle(1.0), 0.0), "height must be positive"),
    (lambda: extrude(circle(1.0), 1.0, taper=0), "taper must be positive"),
    (lambda: extrude(halfspace((0, 0, 0), (1, 1, 0)), 1.0), "bounded in x and y"),
    (lambda: revolve(circle(0.5), -2.0), "offset .* leaves no part"),
    (lambda: shell(volcsg.sphere(1.0), 0.1, side="both"), "side must be one of"),
    (lambda: shell(volcsg.sphere(1.0), -0.1), "thickness must be positive"),
    (lambda: repeat(volcsg.sphere(1.0), 0.0), "spacing must be"),
    (lambda: repeat(volcsg.sphere(1.0), 1.0, count=1.5), "count must be whole numbers"),
    (lambda: repeat(volcsg.sphere(1.0), 0.1, count=3), "overlapping copies"),
    (lambda: polar_array(volcsg.sphere(1.0), 0), "count must be a whole number"),
    (lambda: mirror(volcsg.sphere(1.0), (0, 0, 0)), "normal must be a non-zero vector"),
    (lambda: twist(halfspace((0, 0, 0), (1, 1, 0)), 1.0), "bounded in x and y"),
    (lambda: taper(volcsg.box(1.0), 0.5, z0=1.0, z1=1.0), "two different finite heights"),
    (lambda: union(volcsg.sphere(1.0), volcsg.sphere(1.0), k=0.1, round=0.1), "at most one of"),
    (lambda: union(volcsg.sphere(1.0), volcsg.sphere(1.0), k=-0.1), "k must be positive"),
    (lambda: union(volcsg.sphere(1.0), volcsg.sphere(1.0), kind="rfunc", k=0.1), "kind must be 'minmax'"),
])
def test_parameter_errors(call, match):
    with pytest.raises(ParameterError, match=match):
        call()


def test_explicit_bounds_where_the_reach_proves_none():
    e1, e2 = volcsg.ellipsoid((1, 0.5, 0.5)), volcsg.ellipsoid((0.5, 1, 0.5))
    box = ((-1.5, -1.5, -1), (1.5, 1.5, 1))
    u = union(e1, e2, k=0.2, bounds=box)
    assert np.allclose(u.bounds[0], box[0]) and u([[0.0, 0.0, 0.0]])[0] > 0
    with pytest.raises(BoundsError, match="bounds"):
        shell(e1, 0.1, side="center")
    assert shell(e1, 0.1, side="center", bounds=box).bounded
