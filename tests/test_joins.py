"""Round and chamfer joins: a rolling-ball fillet (the union's morphological closing) from
the operands' values and gradients, so that faces sharing a plane stay flat and faces
at any angle get a circular fillet of the given radius."""
import pickle

import numpy as np
import pytest

import volcsg
from volcsg.shapes.csg import chamfer_max, round_max, round_min
from volcsg.shapes.joins import value_gradient

R = 2.0
PLATE = volcsg.box([20.0, 20.0, 4.0], center=[0, 0, 2.0])
BOSS = volcsg.cylinder(3.0, 10.0, center=[0, 0, 5.0])          # flush with the plate's bottom face


def _lines(x0, x1, depth, nx=121, nz=801):
    x, z = np.meshgrid(np.linspace(x0, x1, nx), np.linspace(-depth, 0.0, nz), indexing="ij")
    return np.stack([x.ravel(), np.zeros(x.size), z.ravel()], axis=1), -z.ravel()


def _bulge(values, depth):
    return float(np.max(np.where(values > 0, depth, 0.0)))


@pytest.mark.parametrize("join", ["round", "chamfer"])
def test_operands_sharing_a_face_keep_it_flat(join):
    part = volcsg.union(PLATE, BOSS, **{join: R})
    p, depth = _lines(-6.0, 6.0, 0.5 * R)            # below the shared bottom face, across the rim
    assert _bulge(part(p), depth) == 0.0
    # hg_sdf's operator on the same operands grows that face by 0.29 r (0.5 r for the chamfer)
    old = (round_max if join == "round" else chamfer_max)(PLATE(p), BOSS(p), R)
    assert _bulge(old, depth) > 0.25 * R
    # the crease where the boss rises from the plate's top face is filleted as before:
    # on the 45-degree line from the crease, (sqrt 2 - 1) r out for the round, r / sqrt 2
    # for the chamfer
    s = np.linspace(0.0, 2.0, 20001)
    q = np.stack([3.0 + s / np.sqrt(2), np.zeros_like(s), 4.0 + s / np.sqrt(2)], axis=1)
    f = part(q)
    cross = s[np.flatnonzero(np.diff(np.sign(f)))[0]]
    want = (np.sqrt(2) - 1) * R if join == "round" else R / np.sqrt(2)
    assert abs(cross - want) < 2e-4


def test_the_mesh_of_a_flush_union_is_flat_and_proven():
    part = volcsg.union(PLATE, BOSS, round=R)
    mesh = volcsg.mesh(volcsg.sample(part, 0.25))
    assert volcsg.validate(mesh).ok
    assert mesh.vertices[:, 2].min() > -1e-3             # hg_sdf's: -0.29 r = -0.59
    # the fillet adds a ring of section (1 - pi/4) r^2 about the boss, its centroid
    # (10 - 3 pi) / (12 - 3 pi) r from both faces (Pappus): its volume within 1 %
    ring = 2 * np.pi * (3.0 + (10 - 3 * np.pi) / (12 - 3 * np.pi) * R) * (1 - np.pi / 4) * R * R
    plain = 20 * 20 * 4 + np.pi * 9 * 6
    assert abs(volcsg.validate(mesh).volume - (plain + ring)) < 0.01 * ring


def test_faces_at_right_angles_get_hg_sdfs_fillet():
    a = volcsg.box([2.0, 2.0, 2.0], center=[0, 0, -1.0])       # top face z = 0
    b = volcsg.box([2.0, 2.0, 2.0], center=[-1.0, 0, 0])       # side face x = 0
    r = 0.3
    p = np.random.default_rng(5).uniform([-0.1, -0.5, -0.1], [0.5, 0.5, 0.5], (4000, 3))
    np.testing.assert_allclose(volcsg.union(a, b, round=r)(p), round_max(a(p), b(p), r), atol=1e-9)
    np.testing.assert_allclose(volcsg.union(a, b, chamfer=r)(p), chamfer_max(a(p), b(p), r), atol=1e-9)


def test_an_open_crease_gets_a_circular_fillet():
    # two half-spaces whose faces meet at 135 degrees: the fillet on the bisector lies
    # r / sin(67.5 deg) - r from the crease (hg_sdf's treats it as a right angle)
    r = 0.3
    n2 = np.array([np.sin(np.pi / 4), 0.0, np.cos(np.pi / 4)])
    w = volcsg.union(volcsg.halfspace([0, 0, 0], [0, 0, 1]), volcsg.halfspace([0, 0, 0], n2), round=r)
    bis = (np.array([0, 0, 1.0]) + n2) / np.linalg.norm(np.array([0, 0, 1.0]) + n2)
    s = np.linspace(0.0, 0.2, 200001)
    f = w(s[:, None] * bis)
    cross = s[np.flatnonzero(np.diff(np.sign(f)))[0]]
    assert abs(cross - (r / np.sin(3 * np.pi / 8) - r)) < 2e-5


def test_two_balls_get_the_rolling_ball_fillet():
    # the ball of radius r touching both spheres: on the mid-plane the fillet is at
    # sqrt((R + r)^2 - (D/2)^2) - r from the axis
    rad, d, r = 1.0, 1.6, 0.3
    u = volcsg.union(volcsg.sphere(rad, [-d / 2, 0, 0]), volcsg.sphere(rad, [d / 2, 0, 0]), round=r)
    rho = np.linspace(0.5, 1.0, 50001)
    f = u(np.stack([np.zeros_like(rho), rho, np.zeros_like(rho)], axis=1))
    cross = rho[np.flatnonzero(np.diff(np.sign(f)))[0]]
    assert abs(cross - (np.sqrt((rad + r) ** 2 - (d / 2) ** 2) - r)) < 1e-3 * r


def test_a_rounded_intersection_keeps_a_shared_face_flat():
    block = volcsg.box([4.0, 4.0, 2.0], center=[0, 0, 1.0])         # top face z = 2
    slab = volcsg.box([2.0, 2.0, 2.0], center=[0, 0, 1.0])          # the same top face
    r = 0.4
    part = volcsg.intersection(block, slab, round=r)
    p = np.random.default_rng(1).uniform([-0.9 + r, -0.9 + r, 1.5], [0.9 - r, 0.9 - r, 2.0], (3000, 3))
    assert np.all(part(p) > 0)                    # hg_sdf's rounds the shared face's inside away
    assert np.any(round_min(block(p), slab(p), r) <= 0)
    # a convex edge where the operands cross at right angles is rounded to radius r:
    # on the bisector the surface is r (sqrt 2 - 1) in from the edge
    edge = volcsg.intersection(volcsg.box(2.0, center=[-1.0, 0, 0]), volcsg.box(2.0, center=[0, 0, -1.0]), round=r)
    s = np.linspace(0.0, 0.5, 50001)
    f = edge(np.stack([-s / np.sqrt(2), np.zeros_like(s), -s / np.sqrt(2)], axis=1))
    assert abs(s[np.flatnonzero(np.diff(np.sign(f)))[0]] - (np.sqrt(2) - 1) * r) < 1e-4


def test_join_gradients_and_pickling():
    part = volcsg.union(PLATE, BOSS, round=R)
    p = np.random.default_rng(3).uniform([-6, -6, -1], [6, 6, 6], (500, 3))
    v, g = value_gradient(part, p)
    np.testing.assert_array_equal(v, part(p))
    e = 1e-6
    fd = np.stack([(part(p + e * np.eye(3)[k]) - part(p - e * np.eye(3)[k])) / (2 * e) for k in range(3)], axis=1)
    assert np.mean(np.all(np.abs(g - fd) < 1e-3, axis=1)) > 0.95
    again = pickle.loads(pickle.dumps(part))                # for cluster tiles
    np.testing.assert_array_equal(again(p), part(p))


def test_a_join_called_by_a_program_hands_in_its_own_gradient():
    # a round join over a data field is an extern of the programs around it: a tree above
    # it (a complement, a transform) chains the join's own gradient (from its operands'),
    # not central differences of the join
    x = np.linspace(-1, 1, 41)
    X, Y = np.meshgrid(x, x)
    hill = volcsg.elevation(0.5 + 0.3 * np.cos(np.pi * X / 2) * np.cos(np.pi * Y / 2), x[1] - x[0],
                            origin=(-1, -1, 0), base=0.1)
    join = volcsg.union(hill, volcsg.sphere(0.3, center=(0.0, 0.0, 0.8)), round=0.15)
    tree = (~join).translate((0.1, -0.2, 0.05))
    assert [n for n, _ in tree.program().tape.externs] == [join]
    p = np.random.default_rng(4).uniform([-0.8, -0.8, 0.0], [0.8, 0.8, 1.2], (400, 3))
    v, g = value_gradient(tree, p)
    jv, jg = join._value_gradient_numpy(p - [0.1, -0.2, 0.05])
    np.testing.assert_array_equal(v, -jv)
    np.testing.assert_array_equal(g, -jg)
    e = 1e-6
    fd = np.stack([(tree(p + e * np.eye(3)[k]) - tree(p - e * np.eye(3)[k])) / (2 * e) for k in range(3)], axis=1)
    assert np.mean(np.all(np.abs(g - fd) < 1e-3, axis=1)) > 0.9
