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
