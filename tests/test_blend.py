"""The blend's parts: rims, control points, the optimisers, the linear map."""
import numpy as np
import pytest

import volcsg
from volcsg.restoration import optimizers
from volcsg.restoration import rims as R
from volcsg.fields.points import vertex_normals as mesh_normals
from volcsg.sampling.grid import sample
from volcsg.meshing.mesh import mesh
from volcsg.fields.spacemap import SpaceMap


def _surface(shape, region, h):
    m = mesh(sample(shape, h))
    vn, _ = mesh_normals(m)
    keep = region(m.vertices) < -2 * h
    return m.vertices[keep], vn[keep]


def test_rims_of_blind_and_through_holes():
    h = 0.05
    ball = volcsg.sphere(1.0)
    blind = volcsg.drill((0, 0, 2.0), (0, 0, -1), 0.8, 1.5)
    rims = R.find_rims(*_surface(ball - blind, blind, h), blind, h, 2 * h)
    assert len(rims) == 1
    # the rim circle of a 0.8-wide drill on the unit sphere: radius 0.4 (+ the 2-voxel cut)
    assert 0.4 < rims[0].radius < 0.6
    assert np.all(rims[0].inward @ np.array([0, 0, 1.0]) < 0.9)
    plate = volcsg.box((2.0, 2.0, 0.4))
    through = volcsg.cylinder(0.4, 2.0)
    rims = R.find_rims(*_surface(plate - through, through, h), through, h, 2 * h)
    assert len(rims) == 2                       # top and bottom


def test_control_points_even_and_given():
    h = 0.05
    ball = volcsg.sphere(1.0)
    drill = volcsg.drill((0, 0, 2.0), (0, 0, -1), 0.8, 1.5)
    rim = R.find_rims(*_surface(ball - drill, drill, h), drill, h, 2 * h)[0]
    q, n, inward = R.control_points(rim, 8, h)
    seg = np.linalg.norm(np.roll(q, -1, axis=0) - q, axis=1)
    assert seg.std() < 0.15 * seg.mean()
    assert np.all(np.abs(np.linalg.norm(n, axis=1) - 1) < 1e-9)
    given = q[[5, 1, 3]] + 0.01
    q2, _, _ = R.control_points(rim, given, h)
    assert len(q2) == 3
    with pytest.raises(volcsg.ParameterError, match="from the rim"):
        R.control_points(rim, [(0, 0, 0), (0.5, 0, 0.8), (0, 0.5, 0.8)], h)
    with pytest.raises(volcsg.ParameterError, match="at least 3"):
        R.control_points(rim, 2, h)


def test_influence_is_the_spline():
    rng = np.random.default_rng(0)
    nodes = rng.normal(size=(12, 3))
    dest = nodes + 0.1 * rng.normal(size=(12, 3))
    x = rng.normal(size=(40, 3))
    base = SpaceMap(nodes, nodes)
    fwd = SpaceMap(dest, nodes)                  # forward: nodes -> dest
    assert np.allclose(x + base.influence(x) @ (dest - nodes), fwd.inverse(x), atol=1e-10)
    assert np.allclose(fwd.inverse(nodes), dest, atol=1e-9)


@pytest.mark.parametrize("name", ["differential_evolution", "genetic"])
def test_optimisers_deterministic_and_monotone(name):
    opt = optimizers.OPTIMIZERS[name]
    target = np.linspace(-1, 1, 6)

    def fitness(x):
        return np.sum((np.atleast_2d(x) - target) ** 2, axis=1)
    lo, hi = np.full(6, -2.0), np.full(6, 2.0)
    init = np.random.default_rng(3).uniform(lo, hi, (10, 6))
    a = opt(fitness, init, (lo, hi), 30, seed=7)
    b = opt(fitness, init, (lo, hi), 30, seed=7)
    assert np.array_equal(a[0], b[0]) and a[2] == b[2]
    assert np.all(np.diff(a[2]) <= 0)
    assert a[1] < fitness(init).min()
    c = opt(fitness, init, (lo, hi), 30, seed=8)
    assert not np.array_equal(a[0], c[0])


def test_blend_takes_its_options_as_keywords():
    from volcsg.restoration.blend import blend
    h = 0.05
    ball = volcsg.sphere(1.0)
    drill = volcsg.drill((0, 0, 2.0), (0, 0, -1), 0.8, 1.5)
    p, n = _surface(ball - drill, drill, h)
    with pytest.raises(TypeError):
        blend(p, n, drill, h, 8)
    r = blend(p, n, drill, h, control=8, steps=1, optimize=False)
    assert r.steps == 1 and len(r.control) == 1 and len(r.control[0][0][0]) == 8
    assert r.fitness_final == r.fitness_initial == r.fitness[0]["initial"]
    assert len(r.rim_radii) == len(r.rim_perimeters) == 1 and 0.4 < r.rim_radii[0] < 0.6


def test_steps_across_a_narrow_hole_do_not_fold_the_map():
    # the torus's contour contracts to a few voxels: full fifth steps folded it (4 sheet
    # points at voxel 0.02); such steps are shortened, or dropped when every shortening folds
    tor = volcsg.torus(1.0, 0.35)
    d = volcsg.drill((1.0, 0.0, 1.0), (0, 0, -1), 0.4, 1.1)
    rep = volcsg.restore(tor - d, d, method="blend_ga", voxel_size=0.03, control_points=16,
                         population=8, generations=4).report
    assert rep.folds_map == 0 and rep.folds == 0 and 3 <= rep.steps <= 5
    assert all(step["folding_refused"] in (False, True) for step in rep.fitness)


def test_a_population_mapped_at_once_equals_one_by_one(monkeypatch):
    import volcsg.restoration.blend as B
    seen = []
    orig = B._rank_correlation

    def check(st, rec, cfg):
        pop = rec.last[0]
        for c, (x, nn, det) in zip(pop, st.apply_many(pop)):
            _, x1, nn1, det1 = st.apply(c.reshape(-1, 3))
            seen.append(max(np.abs(x - x1).max(), np.abs(nn - nn1).max(), np.abs(det - det1).max()))
        return orig(st, rec, cfg)

    monkeypatch.setattr(B, "_rank_correlation", check)
    ball, d = volcsg.sphere(1.0), volcsg.drill((0.3, 0.2, 2.0), (0, 0, -1), 0.8, 1.5)
    volcsg.restore(ball - d, d, method="blend_ga", voxel_size=0.05, reference=ball, control_points=12,
                   population=6, generations=2, steps=1)
    assert len(seen) == 6 and max(seen) < 1e-12
