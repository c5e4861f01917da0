"""What a body does in D_k: a few motion statistics of sampled episodes, read from observation columns."""

from __future__ import annotations

import numpy as np

from .environments import DECLARED


def motion(episodes, height: int, velocity: int) -> dict[str, float]:
    """What a body does in D_k, from two observation columns (e.g. gymnasium's Hopper: 0 the torso's height, 5 its
    forward velocity): mean episode length, the share of episodes that end before the horizon (a fall), mean and
    highest height, mean velocity, over the steps alive."""
    T = episodes.obs.shape[1]
    alive = np.arange(T) < episodes.lengths[:, None]
    h, v = episodes.obs[..., height][alive], episodes.obs[..., velocity][alive]
    return {
        "length": float(episodes.lengths.mean()),
        "ended early": float((episodes.lengths < T).mean()),
        "height": float(h.mean()),
        "height max": float(h.max()),
        "velocity": float(v.mean()),
    }


#: the observation columns of the torso's height and of its forward velocity, per body whose expert's evaluation
#: reports its gait (gymnasium's observations leave the root's x out: qpos[1:], then qvel)
GAIT = {name: d.gait for name, d in DECLARED.items() if d.gait}

#: observation columns with a physical meaning, per body (gymnasium's and PEDA's observations: the root's x is
#: left out, so column 0 is the torso's height and column 1 its pitch, in radians)
COLUMNS = {name: dict(d.columns) for name, d in DECLARED.items() if d.columns}


def member_descriptors(episodes, segments, body: str | None = None):
    """What each sub-trajectory of D_k does, one row per sub-trajectory: its episode and first step; each
    objective's mean reward per step; the action energy Σ a² per step; the body's observation columns of
    :data:`COLUMNS` (angles in degrees); the share of ε-random actions in it; and whether it contains its episode's
    early end (a fall, a flip)."""
    import pandas as pd

    length = segments.obs.shape[1]
    T = episodes.obs.shape[1]
    steps = segments.start[:, None] + np.arange(length)
    random = episodes.random[segments.episode[:, None], np.minimum(steps, T - 1)]
    ends = (segments.start + length >= episodes.lengths[segments.episode]) & (episodes.lengths[segments.episode] < T)
    out = {"episode": segments.episode.astype(int), "first step": segments.start.astype(int)}
    for i in range(segments.rewards.shape[-1]):
        out[f"R^{i + 1} per step"] = segments.rewards[..., i].mean(1, dtype=np.float64)
    out["action energy"] = (segments.actions.astype(np.float64) ** 2).sum(-1).mean(1)
    for name, col in COLUMNS.get(body or "", {}).items():
        v = segments.obs[:, :, col].astype(np.float64)
        out[name] = np.degrees(v).mean(1) if "°" in name else v.mean(1)
    out["random actions"] = random.mean(1, dtype=np.float64)
    out["ends its episode"] = ends.astype(float)
    return pd.DataFrame(out)


def descriptors(episodes, segments, labels: np.ndarray, body: str | None = None):
    """What tells the clusters apart, one row per cluster: its size and the means of :func:`member_descriptors`
    over its sub-trajectories (where in their episodes they lie: the mean first step)."""
    members = member_descriptors(episodes, segments, body)
    members = members.drop(columns="episode").rename(columns={"first step": "mean first step"})
    first = members.pop("mean first step")
    members.insert(len(members.columns) - 2, "mean first step", first.astype(float))
    table = members.groupby(np.asarray(labels)).mean()
    table.insert(0, "size", np.bincount(labels))
    table.insert(0, "cluster", [f"c{c}" for c in table.index])
    return table.reset_index(drop=True)


def names(described, objectives: tuple[str, ...], l: int) -> list[str]:
    """A short behavioural name per cluster, derived from its row of :func:`descriptors` relative to the cell's
    other clusters (no name is typed by hand): *the start-up* where its sub-trajectories begin, on average, within
    the episode's first ``2 l`` steps; *the fall* where most of them hold their episode's early end; else, per
    objective whose reward per step differs between the clusters by more than a tenth of its largest magnitude,
    *high*, *middle* or *low* by the cluster's place in that range (thirds). Each name ends with where in their
    episodes its sub-trajectories lie."""
    out = []
    for _, row in described.iterrows():
        where = f"around step {row['mean first step']:.0f}"
        if row["mean first step"] < 2 * l:
            out.append(f"the start-up ({where})")
            continue
        if row["ends its episode"] >= 0.5:
            out.append(f"the fall ({where})")
            continue
        traits = []
        for i, name in enumerate(objectives, start=1):
            col = described[f"R^{i} per step"].astype(float)
            span = col.max() - col.min()
            if span <= 0.1 * col.abs().max():
                continue
            place = (row[f"R^{i} per step"] - col.min()) / span
            traits.append(f"{'high' if place > 2 / 3 else 'low' if place < 1 / 3 else 'middle'} {name}")
        out.append(f"{', '.join(traits) or 'like the others'} ({where})")
    return out
