"""Where PLA step 4's proxies train: local processes or a Ray cluster (the jobs of :func:`trex_core.proxies.plan`).

``process`` (default) trains ``workers`` proxies at once in local processes; ``ray`` submits each unfinished job
as a Ray task (``pip install 'trex-core[ray]'``) to the cluster at ``ray_address`` (or ``RAY_ADDRESS``), else to a
local Ray with ``workers`` CPUs. A Ray task trains in a scratch folder on its node and returns the files, which
the driver writes into the run directory, so the nodes need not share a file system. Each proxy is its own cached
item of the cell's ``policies`` stage (checkpoint and report returns), so a killed cell keeps every finished one.
"""

from __future__ import annotations

import io
import multiprocessing
import os
import socket
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path

import torch
from tqdm import tqdm

from . import artifacts, cache, evaluation, training
from .evaluation import Returns
from .modt import MODT
from .proxies import ProxyJob, done, seeded
from .segments import Segments
from .training import Conditioning, TrainConfig

BACKENDS = ("process", "ray")
#: in a worker process: the pool's shared count of gradient steps done (:func:`worker_init`), else None
_STEPS = None


def worker_init(parent: int, threads: int = 1, steps=None) -> None:
    """A worker process's set-up: ``threads`` torch threads, and an exit as soon as ``parent`` (the process that
    started it) is gone, so that a killed run (SIGKILL, an out-of-memory kill, a scheduler) leaves no orphan
    training on in the folders its resumed run will train in (two writers of one proxy's resume files).
    ``steps``: a shared counter (``multiprocessing.Value``) the worker adds its gradient steps to, which the
    parent's progress bar reads."""
    global _STEPS
    torch.set_num_threads(threads)
    _STEPS = steps

    def watch():
        while os.getppid() == parent:
            time.sleep(1)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


def check_address(address: str | None, timeout_s: float = 10.0) -> None:
    """Before any work: a Ray cluster address (``host:port`` or ``ray://host:port``; ``auto`` and None are left to
    Ray) must answer a TCP connection within ``timeout_s``, else one line naming it (Ray itself retries an
    unreachable address for minutes)."""
    if not address or address == "auto":
        return
    host, _, port = address.removeprefix("ray://").rpartition(":")
    if not host or not port.isdigit():
        raise ValueError(f"Ray address {address!r}: expected host:port (or ray://host:port, or auto)")
    try:
        socket.create_connection((host, int(port)), timeout=timeout_s).close()
    except OSError as e:
        raise ValueError(
            f"Ray address {address!r}: nothing answers there ({e.strerror or e}); expected a running cluster "
            "(ray start --head prints its address)"
        ) from None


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
    init: dict[str, bytes] | None = None,
    common: bool = False,
) -> tuple[dict[str, MODT], dict[str, Returns]]:
    """Train (or load) every job, ``workers`` at a time; returns the models and their report returns by name.

    ``init`` ({job name: checkpoint bytes}): warm starts, each job from its checkpoint (π_k of the same seed,
    :func:`trex_core.proxies.warm_start_of`), sent to the worker with the job. ``common``: every job trains on
    all of ``seg`` with its ``keep`` mask and the window stream of its seed (common random numbers,
    :func:`trex_core.training.train`'s ``keep``), instead of on its subset alone."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; expected one of {BACKENDS}")
    args = [
        (stage_dir, j.name, seg if common else seg.subset(j.keep), env, w, seeded(p_cfg, j.replicate), T, report)
        + (conditioning, init[j.name] if init is not None else None, j.keep if common else None)
        for j in jobs
    ]
    stage = cache.Stage.at(stage_dir)
    bar = tqdm(
        total=len(jobs) * p_cfg.steps,
        desc=f"training {len(jobs)} proxies (pi_k, pi_c, controls; gradient steps)",
        disable=not progress,
        unit="step",
    )
    if backend == "ray":
        todo = [a for j, a in zip(jobs, args) if not done(stage, j.name)]
        _train_ray(todo, stage, workers, ray_address, bar, p_cfg.steps)
    elif workers == 1 or len(jobs) == 1:
        for a in args:
            _train_one(*a, on_steps=bar.update)
    else:
        threads = max(1, (os.cpu_count() or 1) // workers)
        ctx = multiprocessing.get_context("spawn")
        steps = ctx.Value("q", 0)
        with ProcessPoolExecutor(
            workers, mp_context=ctx, initializer=worker_init, initargs=(os.getpid(), threads, steps)
        ) as pool:
            pending = {pool.submit(_train_one, *a) for a in args}
            while pending:
                finished, pending = wait(pending, timeout=1.0, return_when=FIRST_COMPLETED)
                for fut in finished:
                    fut.result()
                bar.update(steps.value - bar.n)
    bar.close()
    models = {j.name: MODT.from_checkpoint(artifacts.load_checkpoint(stage.path(f"{j.name}.pt"))) for j in jobs}
    returns = {j.name: artifacts.load_arrays(Returns, stage.path(f"{j.name}_returns.npz")) for j in jobs}
    return models, returns


#: the files a proxy job leaves in its stage folder
_JOB_FILES = ("{}.pt", "{}_returns.npz", "{}.json")


def _ray_job(*args) -> dict[str, bytes]:
    """A Ray task: one proxy trained in a scratch folder of its node; returns its files' bytes."""
    import tempfile

    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        _train_one(Path(tmp), *args[1:])
        return {f.format(args[1]): (Path(tmp) / f.format(args[1])).read_bytes() for f in _JOB_FILES}


def _train_ray(args: list, stage: cache.Stage, workers: int, address: str | None, bar, steps: int) -> None:
    if not args:  # every proxy is cached: nothing to connect for
        return
    try:
        import ray
    except ImportError:
        raise ValueError("--backend ray needs Ray, which is not installed: pip install 'trex-core[ray]'") from None
    address = address or os.environ.get("RAY_ADDRESS")
    check_address(address)
    if not ray.is_initialized():
        kw = {"address": address} if address else {"num_cpus": workers}
        ray.init(**kw, include_dashboard=False, log_to_driver=False, configure_logging=False)
    task = ray.remote(num_cpus=1)(_ray_job)
    pending = [task.remote(*a) for a in args]
    bar.update(bar.total - len(pending) * steps)
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        for name, data in ray.get(done[0]).items():
            artifacts.atomic_write(stage.path(name), lambda f, data=data: f.write(data))
            if not name.endswith(".json"):
                stage.seal(name)
        bar.update(steps)


def _train_one(
    stage_dir,
    name,
    seg: Segments,
    env,
    w,
    p_cfg: TrainConfig,
    T,
    report,
    conditioning,
    init=None,
    keep=None,
    on_steps=None,
) -> None:
    """Train one proxy unless its checkpoint is cached, then evaluate it on the report seeds (a worker's job);
    ``init``: the bytes of a checkpoint to start from (a warm start); ``keep``: train on those rows of ``seg``
    with the common window stream. Its gradient steps are told to ``on_steps`` (default: the pool's shared
    counter, :func:`worker_init`); a cached proxy tells all of them at once."""
    stage, best = cache.Stage.at(stage_dir), {}
    if on_steps is None and _STEPS is not None:

        def on_steps(n, counter=_STEPS):
            with counter.get_lock():
                counter.value += n

    start = torch.load(io.BytesIO(init), map_location="cpu", weights_only=True)["model"] if init else None

    def fit() -> MODT:
        resume = stage.path(f"{name}.resume.pt")
        model, log = training.train(
            training.Trajectories.from_segments(seg),
            env,
            p_cfg,
            [w],
            T,
            resume_path=resume,
            desc=f"training {name}",
            progress=False,
            conditioning=conditioning,
            init=start,
            keep=keep,
            on_steps=on_steps,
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
    if not best and on_steps is not None:  # loaded, not trained
        on_steps(p_cfg.steps)
    stage.arrays(f"{name}_returns.npz", Returns, lambda: evaluation.evaluate(model, env, w, report, T))
