"""Validation proves what it claims: holes, inside-out, non-manifold all fail."""
import numpy as np
import pytest

import volcsg
from volcsg.meshing.mesh import Mesh


@pytest.fixture(scope="module")
def ball():
    return volcsg.mesh(volcsg.sample(volcsg.sphere(1.0), 0.1))


def test_closed_ball_is_ok(ball):
    rep = volcsg.validate(ball)
    assert rep.ok and rep.status == "NoError" and rep.genus == 0 and rep.components == 1
    assert rep.boundary_edges == 0 and rep.volume > 0
    assert '"ok": true' in rep.to_json()


def test_a_missing_face_is_a_hole(ball):
    rep = volcsg.validate(Mesh(ball.vertices, ball.faces[1:]))
    assert not rep.ok and rep.boundary_edges == 3
    assert any("boundary edges" in p for p in rep.problems)


def test_inside_out_is_not_ok(ball):
    rep = volcsg.validate(Mesh(ball.vertices, ball.faces[:, ::-1]))
    assert not rep.ok and any("inside-out" in p for p in rep.problems)


def test_non_manifold_edge_is_reported():
    # two tetrahedra sharing one edge: that edge has four faces
    v = np.array([[0, 0, 0], [0, 0, 1], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]], float)
    t1 = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]
    t2 = [(0, 1, 4), (0, 5, 1), (0, 4, 5), (1, 5, 4)]
    rep = volcsg.validate(Mesh(v, t1 + t2))
    assert not rep.ok and rep.nonmanifold_edges == 1


def test_two_components(ball):
    both = Mesh(np.vstack([ball.vertices, ball.vertices + (3, 0, 0)]),
                np.vstack([ball.faces, ball.faces + len(ball.vertices)]))
    rep = volcsg.validate(both)
    assert rep.ok and rep.components == 2


def test_repeated_directed_edges_match_a_sort_of_the_keys():
    from volcsg.meshing.validation import repeats_directed_edge
    rng = np.random.default_rng(4)
    m = volcsg.mesh(volcsg.sample(volcsg.torus(1.0, 0.4), 0.1))
    assert not repeats_directed_edge(m.faces)
    f = m.faces.copy()
    for _ in range(20):
        g = f.copy()
        a, b = rng.integers(len(f), size=2)
        g[b] = np.roll(g[a], rng.integers(3))          # a face repeated (rotated): its edges repeat
        n = len(m.vertices)
        key = np.sort(np.concatenate([g[:, 0] * n + g[:, 1], g[:, 1] * n + g[:, 2], g[:, 2] * n + g[:, 0]]))
        assert repeats_directed_edge(g) == bool(np.any(key[1:] == key[:-1])) == (a != b)
    assert not repeats_directed_edge(np.zeros((0, 3), np.int64))


def test_reports_give_each_component_its_genus_in_words(tmp_path, capsys):
    from volcsg.cli import main

    # a torus (the larger part, genus 1) beside a ball (genus 0): never a negative genus
    part = volcsg.torus(1.0, 0.3) | volcsg.sphere(0.5).translate((3.0, 0.0, 0.0))
    m = volcsg.mesh(volcsg.sample(part, 0.05))
    rep = volcsg.validate(m)
    assert rep.ok and rep.components == 2 and rep.genera == [1, 0] and rep.genus == 1
    assert rep.genus_words() == "2 components, of genus 1 and 0"
    balls = volcsg.validate(volcsg.mesh(volcsg.sample(
        volcsg.sphere(0.3) | volcsg.sphere(0.3).translate((1, 0, 0)) | volcsg.sphere(0.3).translate((2, 0, 0)), 0.05)))
    assert balls.genera == [0, 0, 0] and balls.genus_words() == "3 components, each of genus 0"
    m.save(tmp_path / "two.ply")
    assert main(["validate", str(tmp_path / "two.ply")]) == 0
    assert "2 components, of genus 1 and 0 (genus 1 summed)" in capsys.readouterr().out
    open_mesh = volcsg.Mesh(m.vertices, m.faces[:-10])
    assert volcsg.validate(open_mesh).genera == [] and volcsg.validate(open_mesh).genus_words() == "genus unknown"
