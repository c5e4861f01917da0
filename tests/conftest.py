"""Shared fixtures: a tiny MODT(P) expert trained in the test session (seconds, not minutes)."""

import os
import tempfile

os.environ.setdefault("MUJOCO_GL", "egl")
# the smoke and quick profiles' runs and records go to a scratch folder, not into the checkout (make test gives one
# folder to pytest and nbval alike, so that the notebooks read the smoke records the tests wrote)
if "TREX_SCRATCH" not in os.environ:
    import atexit
    import shutil

    os.environ["TREX_SCRATCH"] = tempfile.mkdtemp(prefix="trex-tests-")
    atexit.register(shutil.rmtree, os.environ["TREX_SCRATCH"], ignore_errors=True)

import numpy as np
import pytest
import torch

from trex_core import artifacts, envs, sampling, training
from trex_core.training import TrainConfig, Trajectories

#: torch threads of the test session; run the suite once with another count (another reduction order, as another
#: CPU gives): TREX_TEST_THREADS=2 pytest tests
torch.set_num_threads(int(os.environ.get("TREX_TEST_THREADS", "1")))

TINY = TrainConfig(n_layer=1, n_embd=32, context=10, steps=20, eval_every=10, select_episodes=1, warmup=5)


@pytest.fixture(scope="session")
def random_episodes():
    rng = np.random.default_rng(0)
    actor = sampling.FunctionActor(lambda o, w: rng.uniform(-1, 1, (o.shape[0], 6)))
    return sampling.sample(actor, "halfcheetah", [0.5, 0.5], sampling.SampleConfig(m=4, T=60), progress=False)


@pytest.fixture(scope="session")
def tiny_expert(tmp_path_factory, random_episodes):
    """Path of a tiny HalfCheetah MODT(P) checkpoint."""
    model, _ = training.train(Trajectories.from_episodes(random_episodes), "halfcheetah", TINY, T=60, progress=False)
    path = tmp_path_factory.mktemp("expert") / "tiny.pt"
    artifacts.save_checkpoint(path, model.checkpoint(body=envs.body("halfcheetah")))
    return path


#: fixtures that build something large (the smoke book, a cell end to end): a test that uses one is slow
SLOW_FIXTURES = {"tree", "html", "manoeuvre", "uninterrupted"}


def pytest_collection_modifyitems(items):
    """Mark slow every test that needs a :data:`SLOW_FIXTURES` fixture (``make test-fast`` leaves them out)."""
    for item in items:
        if SLOW_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.slow)
