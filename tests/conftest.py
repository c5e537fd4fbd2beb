import numpy as np
import pytest

import volcsg


def solid_volume(shape, h, bounds=None):
    """Volume of ``shape`` meshed at voxel size ``h`` (validated watertight first)."""
    m = volcsg.mesh(volcsg.sample(shape, h, bounds=bounds))
    rep = volcsg.validate(m)
    assert rep.ok, rep.problems
    return rep.volume, rep


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


# a scene's drill through the unit ball and its [reconstruct] head (methods, options follow)
DRILLED_BALL_RESTORE = """[objects.drill]
type = "drill"
entry = [0.3, 0.2, 2.0]
direction = [0.0, 0.0, -1.0]
diameter = 0.8
depth = 1.5
[objects]
damaged = "ball - drill"
[reconstruct]
damaged = "damaged"
region = "drill"
reference = "ball"
"""
