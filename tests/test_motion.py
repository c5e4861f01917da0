"""What a body does in D_k."""

from types import SimpleNamespace

import numpy as np
import pytest

from trex_core import motion


def test_motion_reads_only_the_steps_alive():
    obs = np.zeros((2, 4, 3))
    obs[0, :, 0], obs[1, :2, 0], obs[1, 2:, 0] = 1.0, 2.0, 9.0  # episode 1 ends after 2 steps: 9 is padding
    obs[..., 2] = 0.5
    m = motion.motion(SimpleNamespace(obs=obs, lengths=np.array([4, 2])), height=0, velocity=2)
    assert m == {"length": 3.0, "height": pytest.approx(8 / 6), "height max": 2.0, "velocity": 0.5}
