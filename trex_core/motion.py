"""What a body does in D_k: a few motion statistics of sampled episodes, read from observation columns."""

from __future__ import annotations

import numpy as np


def motion(episodes, height: int, velocity: int) -> dict[str, float]:
    """What a body does in D_k, from two observation columns (e.g. gymnasium's Hopper: 0 the torso's height, 5 its
    forward velocity): mean episode length, mean and highest height, mean velocity, over the steps alive."""
    alive = np.arange(episodes.obs.shape[1]) < episodes.lengths[:, None]
    h, v = episodes.obs[..., height][alive], episodes.obs[..., velocity][alive]
    return {
        "length": float(episodes.lengths.mean()),
        "height": float(h.mean()),
        "height max": float(h.max()),
        "velocity": float(v.mean()),
    }
