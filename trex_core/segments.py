"""Step 2 of PLA: split the episodes of D_k into sub-trajectories.

Sub-trajectories have length l and overlap by α steps, so consecutive ones
start l - α apart; a tail shorter than l is dropped, and no sub-trajectory
crosses from one episode into the next.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import checks
from .sampling import Episodes


@dataclass
class SegmentConfig:
    """Settings of the segmentation."""

    l: int = 20  # noqa: E741  (the paper's symbol)
    """Length of a sub-trajectory."""
    alpha: int = 5
    """Overlap of consecutive sub-trajectories (stride l - alpha)."""

    def check(self, prefix: str = "segment.") -> None:
        """Every setting in its range (:mod:`trex_core.checks`); l > alpha and l <= T are :func:`check_config`'s."""
        checks.fields(self, prefix, l=checks.at_least(1), alpha=checks.at_least(0))


@dataclass
class Segments:
    """Sub-trajectories of D_k, copies of the episode data (S, l, ·)."""

    episode: np.ndarray  # (S,) index into Episodes
    start: np.ndarray  # (S,) first timestep
    obs: np.ndarray  # (S, l, obs_dim)
    actions: np.ndarray  # (S, l, act_dim)
    rewards: np.ndarray  # (S, l, n_obj)
    rtg: np.ndarray  # (S, l, n_obj) weighted return-to-go of the whole episode from each step
    episode_return: np.ndarray  # (S, n_obj) cumulative return R of the segment's episode
    preference: np.ndarray  # (n_obj,)

    def __len__(self) -> int:
        return len(self.episode)

    @property
    def timesteps(self) -> np.ndarray:
        return self.start[:, None] + np.arange(self.obs.shape[1])

    def subset(self, mask: np.ndarray) -> Segments:
        m = np.asarray(mask)
        return Segments(
            self.episode[m],
            self.start[m],
            self.obs[m],
            self.actions[m],
            self.rewards[m],
            self.rtg[m],
            self.episode_return[m],
            self.preference,
        )


def check_config(cfg: SegmentConfig, T: int) -> None:
    if cfg.alpha < 0:
        raise ValueError(f"overlap alpha={cfg.alpha}; expected alpha >= 0")
    if cfg.l <= cfg.alpha:
        raise ValueError(f"sub-trajectory length l={cfg.l} <= overlap alpha={cfg.alpha}; expected l > alpha")
    if cfg.l > T:
        raise ValueError(f"sub-trajectory length l={cfg.l} > episode length T={T}; expected l <= T")


def split(episodes: Episodes, cfg: SegmentConfig) -> Segments:
    """All sub-trajectories [s, s + l) with s = 0, l-α, 2(l-α), ... and s + l <= episode length."""
    check_config(cfg, episodes.obs.shape[1])
    stride = cfg.l - cfg.alpha
    pairs = [(e, s) for e, n in enumerate(episodes.lengths) for s in range(0, int(n) - cfg.l + 1, stride)]
    ep = np.array([p[0] for p in pairs], dtype=np.int64)
    st = np.array([p[1] for p in pairs], dtype=np.int64)
    idx = st[:, None] + np.arange(cfg.l)
    rtg = episodes.rtg()
    return Segments(
        ep,
        st,
        episodes.obs[ep[:, None], idx],
        episodes.actions[ep[:, None], idx],
        episodes.rewards[ep[:, None], idx],
        rtg[ep[:, None], idx],
        episodes.returns[ep],
        episodes.preference,
    )
