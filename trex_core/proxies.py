"""Step 4 of the method: the proxy policies of a cell, π_k and every π_c, their seed replicates and controls.

Every proxy is a MODT(P) of the same size and budget trained on a part of D_k
(:func:`plan`):

* ``original.s<s>``: π_k, on all of D_k, with training seed replicate s;
* ``c<c>.s<s>``: π_c, on D_k without cluster c, replicate s;
* ``c<c>.control<r>``: the size-matched random-removal control r of cluster c:
  D_k without |c| sub-trajectories drawn at random (its own draw and its own
  training seed r), which answers "what does removing this much random data do?"
  (:mod:`trex_core.statistics`).

All of them share one :class:`~trex_core.training.Conditioning` (state
normalisation and target-return regression) fitted once on all of D_k, as the
authors' code does, so removing a cluster changes the proxy's training data
only. Replicate s is trained with seed ``seeding.derive("replicate", proxy.seed, s)``. Each proxy is
its own cached item of the cell's ``policies`` stage (checkpoint and report
returns), so a killed cell keeps every finished proxy.

The backends that train them are in :mod:`trex_core.backends`.
"""

from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass

import numpy as np

from . import cache, envs, seeding
from .environments import DECLARED
from .training import TrainConfig

#: the bar on π_k's proxy gap |w·R_k - w·R_E| / |w·R_E| that :data:`PROXY` is chosen to meet (ours; the paper's own
#: gaps reach :func:`trex_core.paper.proxy_gap_limit`)
GAP_TARGET = 0.05

#: per environment, the proxy settings that differ from :class:`~trex_core.training.TrainConfig`'s defaults; one
#: setting for π_k, every π_c and every control of each of its cells. Where the default proxy's π_k fell more than
#: GAP_TARGET short of the expert in a cell (the tables chapter's proxy gap), a checkpoint candidate every 100 steps
#: scored on 5 selection episodes (instead of every 250 on 3): the gap was candidate-to-candidate and
#: seed-to-seed spread, which more steps or a larger model did not remove (``benchmarks/proxy_gap.py``).
PROXY: dict[str, dict] = {name: dict(d.proxy) for name, d in DECLARED.items() if d.proxy}


def proxy_config(env: str) -> TrainConfig:
    """The proxy of ``env``'s cells: :data:`PROXY`'s settings for it over TrainConfig's defaults."""
    return TrainConfig(**PROXY.get(envs.short_name(env), {}))


#: how π_c and each control are trained (:attr:`trex_core.pipeline.CellConfig.proxy_method`): ``retrain`` from a
#: fresh initialisation (the paper's; the reference), or ``warm-start`` from π_k's weights of the same seed,
#: fine-tuned on their part of D_k (the proximal view of removal, cf. Bae et al. 2022)
METHODS = ("retrain", "warm-start")


def warm_start_config(p_cfg: TrainConfig, steps: int) -> TrainConfig:
    """A warm-started proxy's settings: the proxy's own for ``steps`` steps, at its learning rate from the first
    step (no warm-up), keeping its last weights (no checkpoint selection: selecting by score pulls a warm start
    back to the checkpoint nearest π_k)."""
    return TrainConfig(**{**asdict(p_cfg), "steps": steps, "eval_every": 0, "warmup": 0})


def warm_start_of(job: ProxyJob, seeds: int) -> str:
    """The π_k a warm-started job starts from: the same training seed replicate (a control r beyond the N seeds
    of π_k starts from π_k's replicate r mod N)."""
    return f"original.s{job.replicate % seeds}"


@dataclass
class ProxyJob:
    """One proxy to train: its item name, the policy it replicates, its seed replicate and its training set."""

    name: str
    policy: str
    replicate: int
    keep: np.ndarray  # (S,) bool: the sub-trajectories of D_k it is trained on


def plan(labels: np.ndarray, seeds: int, controls: int, cell_seed: int, min_train: int) -> tuple[list[ProxyJob], dict]:
    """The proxies of a cell with cluster ``labels``; returns the jobs and {cluster: why it is not trained}."""
    labels = np.asarray(labels)
    S, k = len(labels), int(labels.max()) + 1
    if S < min_train:
        raise ValueError(f"D_k has {S} sub-trajectories; pi_k needs at least min_train_segments={min_train}")
    jobs = [ProxyJob(f"original.s{s}", "original", s, np.ones(S, bool)) for s in range(seeds)]
    skipped = {}
    for c in range(k):
        keep = labels != c
        if keep.sum() < min_train:
            left = int(keep.sum())
            skipped[c] = f"only {left} sub-trajector{'y' if left == 1 else 'ies'} left without it (< {min_train})"
            warnings.warn(f"cluster c{c}: {skipped[c]}; not trained", stacklevel=2)
            continue
        jobs += [ProxyJob(f"c{c}.s{s}", f"c{c}", s, keep) for s in range(seeds)]
        size = int((~keep).sum())
        for r in range(controls):
            removed = seeding.generator("control", cell_seed, c, r).choice(S, size=size, replace=False)
            mask = np.ones(S, bool)
            mask[removed] = False
            jobs.append(ProxyJob(f"c{c}.control{r}", f"c{c}.control{r}", r, mask))
    return jobs, skipped


def require(jobs: list[ProxyJob], stage: cache.Stage) -> None:
    """Raise :class:`cache.NotComputed` unless every job's checkpoint and returns are cached (read-only cells)."""
    for j in jobs:
        for item in (f"{j.name}.pt", f"{j.name}_returns.npz"):
            if not stage.valid(item):
                raise cache.NotComputed(f"{stage.path(item)} was not computed (or is damaged)")


def done(stage: cache.Stage, name: str) -> bool:
    """Whether the proxy ``name``'s checkpoint and report returns are both cached in ``stage``."""
    return stage.sealed(f"{name}.pt", f"{name}_returns.npz")


def seeded(p_cfg: TrainConfig, replicate: int) -> TrainConfig:
    """The settings of training seed replicate ``replicate``."""
    return TrainConfig(**{**asdict(p_cfg), "seed": seeding.derive("replicate", p_cfg.seed, replicate)})
