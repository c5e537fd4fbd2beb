"""volcsg.restore: every method fills the same hole through the same call."""
import numpy as np
import pytest

import volcsg


@pytest.fixture(scope="module")
def drilled():
    ball = volcsg.sphere(1.0)
    drill = volcsg.drill((0.3, 0.2, 2.0), (0, 0, -1), 0.8, 1.5)
    return ball, drill


@pytest.mark.parametrize("method", ["csrbf", "naive_rbf"])
def test_restores_a_drilled_ball(drilled, method):
    ball, drill = drilled
    r = volcsg.restore(ball - drill, drill, method=method, voxel_size=0.05, reference=ball, max_global=1500)
    assert r.report["valid"] and r.report["genus"] == 0
    assert r.report["hole_max"] < 0.03          # the 0.8-wide hole, against the exact sphere
    # the surviving surface is kept exactly, and the cavity is filled
    assert r.shape([(0.8, -0.5, 0.0)])[0] == pytest.approx((ball - drill)([(0.8, -0.5, 0.0)])[0])
    assert r.shape([(0.3, 0.2, 0.8)])[0] > 0 > (ball - drill)([(0.3, 0.2, 0.8)])[0]


def test_restore_errors(drilled):
    ball, drill = drilled
    with pytest.raises(volcsg.ParameterError, match="not built yet"):
        volcsg.restore(ball - drill, drill, method="blend_ga")
    with pytest.raises(volcsg.ParameterError, match="method must be one of"):
        volcsg.restore(ball - drill, drill, method="magic")
    with pytest.raises(volcsg.ParameterError, match="nothing to fill from"):
        volcsg.restore(volcsg.sphere(0.5) - volcsg.sphere(0.45), volcsg.sphere(2.0), voxel_size=0.05)
