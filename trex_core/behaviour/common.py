"""What every behaviour learner shares: the probe of each chunk, the best-chunk export, the run's log and
the layout of the exported policies' checkpoints.

A learner trains in chunks of environment steps; after every chunk its deterministic policy is rolled out once
at each probe preference (:func:`probe`; :func:`trex_core.sampling.probe_preferences`: the paper's three for two
objectives; on seeds apart from training) and the chunk with the best mean w·R is kept (:func:`log_chunk`); at the
end that chunk becomes the run's ``behaviour.pt`` (:func:`export_best`). A behaviour learner on a short budget
can collapse late in training (CAPQL to standing still, PPO to a worse gait); the best chunk guards against it.
An exported policy's checkpoint is ``{"model": state_dict, "config": {"kind": learner, sizes...}}`` and
rebuilds with torch alone (:class:`ExportedPolicy`).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch.nn as nn

from .. import artifacts, envs, sampling
from ..seeding import seeds


class ExportedPolicy(nn.Module):
    """Base of the exported behaviour policies: ``forward(obs, w, stochastic=False, generator=None) -> actions``;
    the checkpoint is ``{"model": state_dict, "config": self.dims}`` and rebuilds the policy from its config."""

    dims: dict

    def checkpoint(self) -> dict:
        return {"model": self.state_dict(), "config": self.dims}

    @classmethod
    def from_checkpoint(cls, ckpt: dict):
        p = cls(**{k: v for k, v in ckpt["config"].items() if k != "kind"})
        p.load_state_dict(ckpt["model"])
        return p.eval()


def mlp(d: int, net_arch, activation) -> tuple[nn.Sequential, int]:
    """Linear + activation per hidden layer of ``net_arch`` (stable-baselines3's layout), and its output width."""
    layers = []
    for h in net_arch:
        layers += [nn.Linear(d, h), activation()]
        d = h
    return nn.Sequential(*layers), d


def probe(act, env_id: str, seed: int, preferences=None) -> list[list[float]]:
    """Deterministic returns R of ``act(obs, w) -> actions`` at each probe preference (``preferences``; None:
    :func:`trex_core.sampling.probe_preferences`), one episode each, on the probe seeds of training seed ``seed``
    (:func:`trex_core.seeding.seeds`)."""
    spec, first = envs.spec(env_id), seeds("probe", seed)
    prefs = sampling.probe_preferences(spec.n_obj) if preferences is None else preferences
    return [
        sampling.rollout(sampling.FunctionActor(act), spec.env_id, w, [first + i], T=spec.max_steps).returns[0].tolist()
        for i, w in enumerate(prefs)
    ]


def score(returns: list[list[float]], preferences=None) -> float:
    """Mean scalarised return w·R over the probe preferences (``preferences``; None: the default ones)."""
    prefs = sampling.probe_preferences(len(returns[0])) if preferences is None else preferences
    return float(np.mean([np.dot(w, R) for w, R in zip(prefs, returns)]))


def log_chunk(
    meta: dict, act, export, env_id: str, seed: int, n: int, t0: float, best_path: Path, preferences=None
) -> dict:
    """After a chunk of n steps begun at ``t0``: probe ``act`` (at ``preferences``; None: the default probe
    preferences), log the chunk in ``meta``, and save ``export()`` (the policy's checkpoint) in ``best_path``
    when its probe is the best so far."""
    R = probe(act, env_id, seed, preferences)
    chunk = {
        "step": meta["step"],
        "steps_per_s": n / (time.time() - t0),
        "probe_R": R,
        "probe_score": score(R, preferences),
    }
    meta["chunks"].append(chunk)
    if chunk["probe_score"] >= max(c.get("probe_score", -np.inf) for c in meta["chunks"]):
        artifacts.save_checkpoint(best_path, {**export().checkpoint(), "step": meta["step"]})
    return chunk


def export_best(meta: dict, best_path: Path, final: Path, log_path: Path) -> dict:
    """The best chunk's checkpoint becomes the run's ``behaviour.pt``; its step is logged as exported."""
    best = artifacts.load_checkpoint(best_path)
    meta["exported_step"] = int(best.pop("step"))
    artifacts.save_checkpoint(final, best)
    artifacts.save_json(log_path, meta)
    return best


def run_log(log_path: Path, key: dict, steps: int, **fresh) -> dict:
    """The log of the run in a ``behaviour`` stage (whose key checked the settings): the one written there, or a
    fresh one at step 0 (with ``fresh``'s entries). A budget ``steps`` below the step the run reached is an error:
    trained steps are not undone."""
    if not log_path.exists():
        return {"config": key, "step": 0, "wall_s": 0.0, "chunks": [], **fresh}
    old = artifacts.load_json(log_path)
    if old["step"] > steps:
        raise ValueError(
            f"{log_path.parent} holds a run at step {old['step']}; this run's budget steps={steps} is below it "
            f"(expected steps >= {old['step']}, or another work directory)"
        )
    return {**old, "config": key}
