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
returns), so a killed cell keeps every finished proxy.

Backends (the jobs are independent): ``process`` (default) trains ``workers``
proxies at once in local processes; ``ray`` submits each unfinished job as a
Ray task (``pip install 'trex-core[ray]'``) to the cluster at ``ray_address``
(or ``RAY_ADDRESS``), else to a local Ray with ``workers`` CPUs. A Ray task
trains in a scratch folder on its node and returns the files, which the driver
writes into the run directory, so the nodes need not share a file system.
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

from . import artifacts, cache, envs, policies
from .modt import MODT
from .policies import Conditioning, Returns, TrainConfig
from .segments import Segments

#: training seeds of replicate s are proxy.seed + SEED_STRIDE * s
SEED_STRIDE = 1000

#: the bar on π_k's proxy gap |w·R_k - w·R_E| / |w·R_E| that :data:`PROXY` is chosen to meet (ours; the paper's own
#: gaps reach :func:`trex_core.paper.proxy_gap_limit`)
GAP_TARGET = 0.05

#: per environment, the proxy settings that differ from :class:`~trex_core.policies.TrainConfig`'s defaults; one
#: setting for π_k, every π_c and every control of each of its cells. Where the default proxy's π_k fell more than
#: GAP_TARGET short of the expert in a cell (the tables chapter's proxy gap), a checkpoint candidate every 100 steps
#: scored on 5 selection episodes (instead of every 250 on 3): the gap was candidate-to-candidate and
#: seed-to-seed spread, which more steps or a larger model did not remove (``benchmarks/proxy_gap.py``).
PROXY: dict[str, dict] = {
    "halfcheetah": {"eval_every": 100, "select_episodes": 5},
    "swimmer": {"eval_every": 100, "select_episodes": 5},
}


def proxy_config(env: str) -> TrainConfig:
    """The proxy of ``env``'s cells: :data:`PROXY`'s settings for it over TrainConfig's defaults."""
    return TrainConfig(**PROXY.get(envs.short_name(env), {}))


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


BACKENDS = ("process", "ray")


def train_all(
    jobs: list[ProxyJob],
    stage_dir: Path,
    seg: Segments,
    env: str,
    w,
    p_cfg: TrainConfig,
    T: int,
    report,
    conditioning: Conditioning,
    workers: int = 1,
    progress: bool = True,
    backend: str = "process",
    ray_address: str | None = None,
) -> tuple[dict[str, MODT], dict[str, Returns]]:
    """Train (or load) every job, ``workers`` at a time; returns the models and their report returns by name."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; expected one of {BACKENDS}")
    args = [
        (stage_dir, j.name, seg.subset(j.keep), env, w, _seeded(p_cfg, j.replicate), T, report, conditioning)
        for j in jobs
    ]
    bar = tqdm(total=len(jobs), desc="proxies (pi_k, pi_c, controls)", disable=not progress)
    stage = cache.Stage.at(stage_dir)
    if backend == "ray":
        _train_ray([a for j, a in zip(jobs, args) if not done(stage, j.name)], stage, workers, ray_address, bar)
    elif workers == 1 or len(jobs) == 1:
        for a in args:
            _train_one(*a, progress=progress)
            bar.update(1)
    else:
        threads = max(1, (os.cpu_count() or 1) // workers)
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(
            workers, mp_context=ctx, initializer=torch.set_num_threads, initargs=(threads,)
        ) as pool:
            for fut in as_completed([pool.submit(_train_one, *a) for a in args]):
                fut.result()
                bar.update(1)
    bar.close()
    models = {j.name: MODT.from_checkpoint(artifacts.load_checkpoint(stage.path(f"{j.name}.pt"))) for j in jobs}
    returns = {j.name: artifacts.load_arrays(Returns, stage.path(f"{j.name}_returns.npz")) for j in jobs}
    return models, returns


def require(jobs: list[ProxyJob], stage: cache.Stage) -> None:
    """Raise :class:`cache.NotComputed` unless every job's checkpoint and returns are cached (read-only cells)."""
    for j in jobs:
        for item in (f"{j.name}.pt", f"{j.name}_returns.npz"):
            if not stage.valid(item):
                raise cache.NotComputed(f"{stage.path(item)} was not computed (or is damaged)")


def done(stage: cache.Stage, name: str) -> bool:
    """Whether the proxy ``name``'s checkpoint and report returns are both cached in ``stage``."""
    return stage.sealed(f"{name}.pt", f"{name}_returns.npz")


#: the files a proxy job leaves in its stage folder
_JOB_FILES = ("{}.pt", "{}_returns.npz", "{}.json")


def _ray_job(*args) -> dict[str, bytes]:
    """A Ray task: one proxy trained in a scratch folder of its node; returns its files' bytes."""
    import tempfile

    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        _train_one(Path(tmp), *args[1:])
        return {f.format(args[1]): (Path(tmp) / f.format(args[1])).read_bytes() for f in _JOB_FILES}


def _train_ray(args: list, stage: cache.Stage, workers: int, address: str | None, bar) -> None:
    try:
        import ray
    except ImportError as e:
        raise ImportError("--backend ray needs Ray: pip install 'trex-core[ray]'") from e
    address = address or os.environ.get("RAY_ADDRESS")
    if not ray.is_initialized():
        kw = {"address": address} if address else {"num_cpus": workers}
        ray.init(**kw, include_dashboard=False, log_to_driver=False, configure_logging=False)
    task = ray.remote(num_cpus=1)(_ray_job)
    pending = [task.remote(*a) for a in args]
    bar.update(bar.total - len(pending))
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        for name, data in ray.get(done[0]).items():
            artifacts.atomic_write(stage.path(name), lambda f, data=data: f.write(data))
            if not name.endswith(".json"):
                stage.seal(name)
        bar.update(1)


def _seeded(p_cfg: TrainConfig, replicate: int) -> TrainConfig:
    return TrainConfig(**{**asdict(p_cfg), "seed": p_cfg.seed + SEED_STRIDE * replicate})


def _train_one(
    stage_dir, name, seg: Segments, env, w, p_cfg: TrainConfig, T, report, conditioning, progress=False
) -> None:
    """Train one proxy unless its checkpoint is cached, then evaluate it on the report seeds (a worker's job)."""
    stage, best = cache.Stage.at(stage_dir), {}

    def fit() -> MODT:
        resume = stage.path(f"{name}.resume.pt")
        model, log = policies.train(
            policies.Trajectories.from_segments(seg),
            env,
            p_cfg,
            [w],
            T,
            resume_path=resume,
            desc=f"training {name}",
            progress=progress,
            conditioning=conditioning,
        )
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
