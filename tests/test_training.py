"""The proxies' trainer: a model is built for the environment it is trained on."""

import pytest

from trex_core import envs, training
from trex_core.training import Trajectories


def test_data_of_another_environment_is_refused_by_name(random_episodes):
    """HalfCheetah's episodes (17, 6, 2) for a Swimmer model (8, 2, 2): a ValueError naming both sizes."""
    data = Trajectories.from_episodes(random_episodes)
    with pytest.raises(ValueError, match=r"sizes \(17, 6, 2\); environment trex/MO-Swimmer-v0 has \(8, 2, 2\)"):
        training.build_model(training.TrainConfig(), data, envs.spec("swimmer"))
