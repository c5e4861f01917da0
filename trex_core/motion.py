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


#: observation columns with a physical meaning, per body (gymnasium's and PEDA's observations: the root's x is
#: left out, so column 0 is the torso's height and column 1 its pitch, in radians)
COLUMNS = {
    "halfcheetah": {"torso height": 0, "pitch (°)": 1},
    "mo-hopper-v5": {"torso height": 0, "pitch (°)": 1},
}


def descriptors(episodes, segments, labels: np.ndarray, body: str | None = None):
    """What tells the clusters apart, one row per cluster: its size; each objective's mean reward per step; the
    action energy Σ a² per step; the body's observation columns of :data:`COLUMNS` (angles in degrees); where in
    their episodes its sub-trajectories lie (mean first step); the share of ε-random actions in them; and the share
    that contain their episode's early end (a fall, a flip)."""
    import pandas as pd

    labels = np.asarray(labels)
    length = segments.obs.shape[1]
    T = episodes.obs.shape[1]
    steps = segments.start[:, None] + np.arange(length)
    random = episodes.random[segments.episode[:, None], np.minimum(steps, T - 1)]
    ends = (segments.start + length >= episodes.lengths[segments.episode]) & (episodes.lengths[segments.episode] < T)
    rows = []
    for c in range(int(labels.max()) + 1):
        m = labels == c
        row = {"cluster": f"c{c}", "size": int(m.sum())}
        for i in range(segments.rewards.shape[-1]):
            row[f"R^{i + 1} per step"] = float(segments.rewards[m, :, i].mean())
        row["action energy"] = float((segments.actions[m] ** 2).sum(-1).mean())
        for name, col in COLUMNS.get(body or "", {}).items():
            v = segments.obs[m, :, col]
            row[name] = float(np.degrees(v).mean() if "°" in name else v.mean())
        row["mean first step"] = float(segments.start[m].mean())
        row["random actions"] = float(random[m].mean())
        row["ends its episode"] = float(ends[m].mean())
        rows.append(row)
    return pd.DataFrame(rows)
