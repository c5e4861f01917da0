"""Step 4 of the method: the proxy policies of a cell, π_k and every π_c, their seed replicates and controls.

Every proxy is a MODT(P) of the same size and budget trained on a part of D_k
(:func:`plan`):

* ``original.s<s>``: π_k, on all of D_k, with training seed replicate s;
* ``c<c>.s<s>``: π_c, on D_k without cluster c, replicate s;
* ``c<c>.control<r>``: the size-matched random-removal control r of cluster c:
  D_k without |c| sub-trajectories drawn at random (its own draw and its own
  training seed r), which answers "what does removing this much random data do?"
  (:mod:`trex_core.statistics`).

All of them share one :class:`~trex_core.policies.Conditioning` (state
normalisation and target-return regression) fitted once on all of D_k, as the
authors' code does, so removing a cluster changes the proxy's training data
only. Replicate s is trained with seed ``proxy.seed + 1000 s``. Each proxy is
its own cached item of the cell's ``policies`` stage (checkpoint and report
returns), trained in worker processes when ``workers`` > 1, so a killed cell
keeps every finished proxy.
"""

from __future__ import annotations

import multiprocessing
import os
import warnings
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from . import artifacts, cache, policies
from .modt import MODT
from .policies import Conditioning, Returns, TrainConfig
from .segments import Segments

#: training seeds of replicate s are proxy.seed + SEED_STRIDE * s
SEED_STRIDE = 1000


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
            skipped[c] = f"only {int(keep.sum())} sub-trajectories left without it (< {min_train})"
            warnings.warn(f"cluster c{c}: {skipped[c]}; not trained", stacklevel=2)
            continue
        jobs += [ProxyJob(f"c{c}.s{s}", f"c{c}", s, keep) for s in range(seeds)]
        size = int((~keep).sum())
        for r in range(controls):
            removed = np.random.default_rng([cell_seed, c, r]).choice(S, size=size, replace=False)
            mask = np.ones(S, bool)
            mask[removed] = False
            jobs.append(ProxyJob(f"c{c}.control{r}", f"c{c}.control{r}", r, mask))
    return jobs, skipped


def train_all(
    jobs: list[ProxyJob], stage_dir: Path, seg: Segments, env: str, w, p_cfg: TrainConfig, T: int, report,
    conditioning: Conditioning, workers: int = 1, progress: bool = True,
) -> tuple[dict[str, MODT], dict[str, Returns]]:  # fmt: skip
    """Train (or load) every job, ``workers`` at a time; returns the models and their report returns by name."""
    args = [(stage_dir, j.name, seg.subset(j.keep), env, w, _seeded(p_cfg, j.replicate), T, report, conditioning) for j in jobs]
    bar = tqdm(total=len(jobs), desc="proxies (pi_k, pi_c, controls)", disable=not progress)
    if workers == 1 or len(jobs) == 1:
        for a in args:
            _train_one(*a, progress=progress)
            bar.update(1)
    else:
        threads = max(1, (os.cpu_count() or 1) // workers)
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(workers, mp_context=ctx, initializer=torch.set_num_threads, initargs=(threads,)) as pool:
            for fut in as_completed([pool.submit(_train_one, *a) for a in args]):
                fut.result()
                bar.update(1)
    bar.close()
    stage = cache.Stage.at(stage_dir)
    models = {j.name: MODT.from_checkpoint(artifacts.load_checkpoint(stage.path(f"{j.name}.pt"))) for j in jobs}
    returns = {j.name: artifacts.load_arrays(Returns, stage.path(f"{j.name}_returns.npz")) for j in jobs}
    return models, returns


def require(jobs: list[ProxyJob], stage: cache.Stage) -> None:
    """Raise :class:`cache.NotComputed` unless every job's checkpoint and returns are cached (read-only cells)."""
    for j in jobs:
        for item in (f"{j.name}.pt", f"{j.name}_returns.npz"):
            if not stage.valid(item):
                raise cache.NotComputed(f"{stage.path(item)} was not computed (or is damaged)")


def _seeded(p_cfg: TrainConfig, replicate: int) -> TrainConfig:
    return TrainConfig(**{**asdict(p_cfg), "seed": p_cfg.seed + SEED_STRIDE * replicate})


def _train_one(stage_dir, name, seg: Segments, env, w, p_cfg: TrainConfig, T, report, conditioning, progress=False) -> None:
    """Train one proxy unless its checkpoint is cached, then evaluate it on the report seeds (a worker's job)."""
    stage, best = cache.Stage.at(stage_dir), {}

    def fit() -> MODT:
        resume = stage.path(f"{name}.resume.pt")
        model, log = policies.train(
            policies.Trajectories.from_segments(seg), env, p_cfg, [w], T, resume_path=resume, desc=f"training {name}",
            progress=progress, conditioning=conditioning,
        )  # fmt: skip
        artifacts.save_json(stage.path(f"{name}.json"), log)
        best["step"] = log["best_step"]
        resume.unlink(missing_ok=True)
        resume.with_suffix(".json").unlink(missing_ok=True)
        return model

    def save(path: Path, model: MODT) -> None:
        artifacts.save_checkpoint(path, model.checkpoint(train_log_best_step=best["step"]))

    def load(path: Path) -> MODT:
        return MODT.from_checkpoint(artifacts.load_checkpoint(path))

    model = stage.item(f"{name}.pt", load, fit, save)
    stage.arrays(f"{name}_returns.npz", Returns, lambda: policies.evaluate(model, env, w, report, T))
