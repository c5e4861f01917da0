"""The windows a gradient step of behaviour cloning trains on (:func:`trex_core.training.train`): drawn from a
proxy's own data (:func:`draw`), or from the stream common to every proxy of one training seed, the removed rows
thinned out (:func:`common`: common random numbers, ``CellConfig.coupling = "common"``). A window is W consecutive
steps of a row of :class:`trex_core.training.Trajectories`."""

from __future__ import annotations

import numpy as np
import torch

from . import seeding


def draw(data, W: int, rng: np.random.Generator, batch: int):
    """``batch`` windows of W steps from ``data``'s own stream: a row with probability proportional to the windows it
    holds, then a start uniformly among them (every window of the data equally likely)."""
    weights = np.maximum(data.lengths - W + 1, 0).astype(np.float64)
    p = weights / weights.sum()
    i = rng.choice(len(p), size=batch, p=p)
    return gather(data, i, (rng.random(batch) * weights[i]).astype(np.int64), W)


def gather(data, i: np.ndarray, s: np.ndarray, W: int):
    """The windows of W steps starting at step ``s`` of rows ``i``: states, actions, returns-to-go, timesteps,
    preferences and target actions, as tensors."""
    idx = s[:, None] + np.arange(W)
    t = lambda a: torch.as_tensor(a[i[:, None], idx])  # noqa: E731
    w = torch.as_tensor(data.preference[i])
    return t(data.obs), t(data.actions), t(data.rtg), t(data.timesteps).long(), w, t(data.targets)


def common(data, W: int, seed: int, step: int, batch: int, keep: np.ndarray):
    """The windows of gradient step ``step`` from the stream common to every proxy of training seed ``seed``
    (common random numbers): ``batch`` candidates (a row and a start, drawn as :func:`draw` draws them from all
    of ``data``) from the step's own generator; a candidate in a removed row (``keep`` False) is replaced, in
    order, by the next kept candidate of the same stream. So every kept candidate sits in the same batch
    position for π_k and for each π_c or control of the seed (and meets the same dropout mask), while each
    position is still an independent draw from the kept rows alone, weighted as :func:`draw` weighs them:
    each proxy's training data is distributed as training on its own data (rejection sampling)."""
    weights = np.maximum(data.lengths - W + 1, 0).astype(np.float64) * keep
    if weights.sum() == 0:
        raise ValueError(f"no kept row is at least {W} steps long ({int(keep.sum())} kept of {len(keep)})")
    full = np.maximum(data.lengths - W + 1, 0).astype(np.float64)
    p = full / full.sum()
    rng = seeding.generator("windows", seed, step)
    i, u = rng.choice(len(p), size=batch, p=p), rng.random(batch)
    missing = ~keep[i]
    while missing.any():
        j, v = rng.choice(len(p), size=int(missing.sum()), p=p), rng.random(int(missing.sum()))
        ok = keep[j]
        at = np.flatnonzero(missing)[: int(ok.sum())]
        i[at], u[at], missing[at] = j[ok], v[ok], False
    return gather(data, i, (u * full[i]).astype(np.int64), W)
