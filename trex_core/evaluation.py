"""A policy's returns R at ω: greedy episodes on given reset seeds (the report and selection episodes)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import envs
from .modt import MODT, MODTActor
from .sampling import rollout


@dataclass
class Returns:
    """Returns of a policy at ω on a list of seeds."""

    per_episode: np.ndarray  # (N, n_obj)
    seeds: np.ndarray  # (N,)
    preference: np.ndarray  # (n_obj,)

    @property
    def mean(self) -> np.ndarray:
        return self.per_episode.mean(0)

    @property
    def std(self) -> np.ndarray:
        return self.per_episode.std(0)

    @property
    def scalarised(self) -> np.ndarray:
        """ω·R of every episode."""
        return self.per_episode @ self.preference


def evaluate(model, env: str, preference, seeds, T: int = 500, target=None, progress=False) -> Returns:
    """Roll the policy out greedily at ω, all seeds in lockstep; ``model`` a MODT(P) or any actor of the
    sampler's protocol (:class:`trex_core.sampling.Actor`)."""
    actor = MODTActor(model, target) if isinstance(model, MODT) else model
    ep = rollout(actor, envs.spec(env), preference, list(seeds), T=T, progress=progress)
    return Returns(ep.returns, np.asarray(seeds), ep.preference)
