import numpy as np
import pytest

from trex_core import render


def test_segment_frames_replays_the_episode(random_episodes):
    frames = render.segment_frames(random_episodes, episode=2, start=10, length=6, size=(48, 64), every=2)
    assert frames.shape == (3, 48, 64, 3) and frames.dtype == np.uint8
    assert frames.std() > 0  # not a blank image
    gif = render.gif_bytes(frames)
    assert gif[:6] == b"GIF89a"


def test_replay_detects_a_foreign_episode(random_episodes):
    import dataclasses

    tampered = dataclasses.replace(random_episodes, obs=random_episodes.obs + 1.0)
    with pytest.raises(RuntimeError, match="diverged"):
        render.segment_frames(tampered, episode=0, start=0, length=3, size=(32, 32))
