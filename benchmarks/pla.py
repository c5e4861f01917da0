"""Benchmark one PLA cell at the paper's parameters (run by hand, not in CI).

    python benchmarks/pla.py [--env halfcheetah] [--preference 0.5 0.5] [--expert PATH]

Prints the wall time of every stage, the peak memory of the process, and the
speed-up of the batched sampler (in one process, and in two worker processes
with half the episodes each) over sampling the same m x T dataset one episode
at a time (as the paper's code does), all measured in this run.
Targets on a 2-core machine: sampler >= 5x, whole cell <= 10 min, peak <= 4 GB.
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time

import numpy as np
import torch

from trex_core import experts, sampling
from trex_core.modt import MODTActor
from trex_core.pipeline import CellConfig, run_cell


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="halfcheetah")
    p.add_argument("--preference", type=float, nargs="+", default=[0.5, 0.5])
    p.add_argument("--expert", default=None)
    p.add_argument("--runs", default=None, help="run directory (default: a fresh temporary one, so nothing is cached)")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="proxy trainings at once (default: CPUs)")
    p.add_argument("--sampling-only", action="store_true", help="only the batched vs one-at-a-time sampler comparison")
    args = p.parse_args()
    torch.set_num_threads(2)
    expert_path = args.expert or str(experts.default_path(args.env))
    model = experts.load(expert_path, args.env)
    runs = args.runs or tempfile.mkdtemp(prefix="trex-bench-")
    cfg = CellConfig(env=args.env, preference=tuple(args.preference), expert=expert_path, runs=runs)

    t0 = time.perf_counter()
    batched = sampling.sample(MODTActor(model), args.env, cfg.preference, cfg.sample, progress=False)
    t_batched = time.perf_counter() - t0
    t0 = time.perf_counter()
    parallel = sampling.sample(MODTActor(model), args.env, cfg.preference, cfg.sample, progress=False, workers=2)
    t_parallel = time.perf_counter() - t0
    t0 = time.perf_counter()
    single = sampling.sample(MODTActor(model), args.env, cfg.preference, cfg.sample, batched=False, progress=False)
    t_single = time.perf_counter() - t0
    print(
        f"sampling m={cfg.sample.m} x T={cfg.sample.T}: batched {t_batched:.1f} s, batched in 2 worker processes "
        f"{t_parallel:.1f} s, one at a time {t_single:.1f} s; "
        f"ratio one at a time / batched {t_single / t_batched:.1f}x, "
        f"/ 2 workers {t_single / t_parallel:.1f}x (mean returns {batched.returns.mean(0).round(1)}, "
        f"{parallel.returns.mean(0).round(1)}, {single.returns.mean(0).round(1)})"
    )

    if args.sampling_only:
        return
    t0 = time.perf_counter()
    res = run_cell(cfg, progress=False, workers=args.workers)
    total = time.perf_counter() - t0
    peak_gb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    child_gb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 2**20
    print(
        f"cell {args.env} {cfg.preference}: k={res.clusters.k}, {len(res.segments)} sub-trajectories, "
        f"proxy {cfg.proxy.n_layer}x{cfg.proxy.n_embd} x {cfg.proxy.steps} steps, {args.workers} workers"
    )
    for stage, s in res.timings.items():
        print(f"  {stage:<18} {s:8.1f} s")
    print(f"  {'total':<18} {total:8.1f} s  ({total / 60:.1f} min)")
    print(
        f"peak memory: main process {peak_gb:.2f} GB, largest proxy worker {child_gb:.2f} GB; "
        f"at most {peak_gb + args.workers * child_gb:.2f} GB with {args.workers} workers"
    )
    print(np.round(res.table[["policy", "R1", "R2", "dR", "RAS"]].set_index("policy"), 3).to_string())


if __name__ == "__main__":
    main()
