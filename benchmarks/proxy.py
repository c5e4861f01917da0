"""Benchmark one proxy policy (run by hand, not in CI): where its time goes and what the levers give.

    python benchmarks/proxy.py [--env halfcheetah] [--preference 0.5 0.5] [--steps 1000]
    python benchmarks/proxy.py --split [--env halfcheetah]
    python benchmarks/proxy.py --compare [--env halfcheetah] [--seeds 3]

``--split``: where one proxy's time goes, at the environment's own proxy settings (``proxies.proxy_config``):
its training steps, its checkpoint selection's evaluations (``eval_every``, ``select_episodes``), its report
evaluation (``--report-episodes``) and the rest, each timed in this run on one torch thread.

``--compare``: today's proxy against the cheaper ones, side by side in this run, on ``--seeds`` training seeds
each at the environment's own proxy settings: the model as every record was trained (its final block computes
every token's output, though the loss reads only the state tokens'), the final block computing the state tokens
alone (``TrainConfig.final_rows``), and that in bfloat16 (``TrainConfig.precision``). Prints each proxy's wall
and CPU time (training and selection), the ratio of the medians of CPU time (which other jobs on the machine change
less than wall time), and π_k's w·R on the report episodes, so that a lever that
costs quality shows.

Samples D_k from the shipped expert at the paper's parameters (m=25, T=500, l=20, α=5), then trains the
default proxy (2 x 64, 1000 steps) and each variant side by side in this run, on one torch thread: the
environment's own proxy (``proxies.PROXY``) where it has one, dropout 0 instead of 0.1, and a batch of 128 for half
the steps (the same number of windows seen). Prints each one's
wall time, its ratio to the default, and π_k's w·R on the report seeds, so a lever that costs quality shows.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from trex_core import envs, evaluation, experts, proxies, sampling, segments, training
from trex_core.modt import MODTActor
from trex_core.training import TrainConfig


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="halfcheetah")
    p.add_argument("--preference", type=float, nargs="+", default=[0.5, 0.5])
    p.add_argument("--steps", type=int, default=TrainConfig.steps)
    p.add_argument("--report-episodes", type=int, default=10)
    p.add_argument("--split", action="store_true", help="time one proxy's parts instead of the variants")
    p.add_argument("--compare", action="store_true", help="today's proxy against the cheaper ones, per seed")
    p.add_argument("--seeds", type=int, default=3, help="training seeds per proxy in --compare")
    p.add_argument("--out", help="--compare: also write the measurements to this JSON file (a record the book reads)")
    args = p.parse_args()
    torch.set_num_threads(1)
    w = np.asarray(args.preference, np.float32)
    expert = experts.load(experts.default_path(args.env), args.env)
    eps = sampling.sample(MODTActor(expert), args.env, w, sampling.SampleConfig(), progress=False)
    seg = segments.split(eps, segments.SegmentConfig())
    data = training.Trajectories.from_segments(seg)
    if args.split:
        return split(data, args, w)
    if args.compare:
        return compare(data, args, w)
    base = TrainConfig(steps=args.steps, eval_every=args.steps // 4)
    own = {f"{args.env}'s proxy (proxies.PROXY)": replace(proxies.proxy_config(args.env), steps=args.steps)}
    variants = {
        "default (dropout 0.1, batch 64)": base,
        **(own if envs.short_name(args.env) in proxies.PROXY else {}),
        "dropout 0": replace(base, dropout=0.0),
        "batch 128, half the steps": replace(base, batch=128, steps=args.steps // 2, eval_every=args.steps // 8),
    }
    report = [200_000 + j for j in range(args.report_episodes)]
    print(f"D_k: {len(seg)} sub-trajectories of {args.env} at ω = {tuple(args.preference)}")
    first = None
    for name, cfg in variants.items():
        t0 = time.time()
        model, log = training.train(data, args.env, cfg, [w], progress=False)
        wall = time.time() - t0
        first = first or wall
        wr = float(evaluation.evaluate(model, args.env, w, report).scalarised.mean())
        print(
            f"{name:34s} {wall:7.1f} s  ({wall / first:.2f} of the default)  "
            f"π_k w·R {wr:8.1f}  best step {log['best_step']}"
        )


def split(data, args, w) -> None:
    """One proxy at the environment's settings: its wall time split into training steps, selection evaluations,
    the report evaluation and the rest (the selection's evaluations are timed by wrapping the trainer's
    ``evaluate``)."""
    cfg = replace(proxies.proxy_config(args.env), steps=args.steps)
    spent = {"selection": 0.0}
    inner = training.evaluate

    def timed(*a, **k):
        t0 = time.time()
        out = inner(*a, **k)
        spent["selection"] += time.time() - t0
        return out

    training.evaluate = timed
    t0 = time.time()
    model, log = training.train(data, args.env, cfg, [w], progress=False)
    total = time.time() - t0
    training.evaluate = inner
    t0 = time.time()
    evaluation.evaluate(model, args.env, w, [200_000 + j for j in range(args.report_episodes)])
    report = time.time() - t0
    steps = log["wall_s"] - spent["selection"]
    n_evals = len(log["evals"])
    print(f"one {args.env} proxy: {cfg.steps} steps, {n_evals} selection evaluations of {cfg.select_episodes} episodes")
    rows = {
        "training steps": steps,
        "selection evaluations": spent["selection"],
        "report evaluation": report,
        "rest (set-up, copies)": total - log["wall_s"],
    }
    whole = sum(rows.values())
    for name, sec in rows.items():
        print(f"{name:24s} {sec:7.1f} s  ({sec / whole:.0%})")
    print(f"{'all':24s} {whole:7.1f} s")


def compare(data, args, w) -> None:
    """Today's proxy and the cheaper ones, each on the same training seeds, interleaved seed by seed so that the
    machine's load falls on all of them alike."""
    cfg = replace(proxies.proxy_config(args.env), steps=args.steps)
    variants = {
        "today (final block: every token)": cfg,
        "final block: state tokens": replace(cfg, final_rows="states"),
        "state tokens, bfloat16": replace(cfg, final_rows="states", precision="bfloat16"),
    }
    report = [200_000 + j for j in range(args.report_episodes)]
    wall = {name: [] for name in variants}
    cpu = {name: [] for name in variants}  # this process's CPU seconds: what other jobs on the machine do not change
    score = {name: [] for name in variants}
    for seed in range(args.seeds):
        for name, c in variants.items():
            t0, c0 = time.time(), time.process_time()
            model, _ = training.train(data, args.env, replace(c, seed=seed), [w], progress=False)
            wall[name].append(time.time() - t0)
            cpu[name].append(time.process_time() - c0)
            score[name].append(float(evaluation.evaluate(model, args.env, w, report).scalarised.mean()))
            print(
                f"seed {seed}  {name:34s} {wall[name][-1]:7.1f} s ({cpu[name][-1]:6.1f} s CPU)  "
                f"π_k w·R {score[name][-1]:8.1f}",
                flush=True,
            )
    if args.out:
        import json

        from trexbook import provenance

        out = {
            "env": args.env,
            "preference": list(map(float, w)),
            "steps": cfg.steps,
            "seeds": args.seeds,
            "threads": torch.get_num_threads(),
            "machine": provenance.machine(),
            "variants": {
                name: {
                    "settings": {"final_rows": c.final_rows, "precision": c.precision},
                    "wall_s": wall[name],
                    "cpu_s": cpu[name],
                    "w·R": score[name],
                }
                for name, c in variants.items()
            },
        }
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(out, indent=1))
    first = float(np.median(cpu[next(iter(variants))]))
    print(f"\n{args.env} proxy ({cfg.steps} steps, a candidate every {cfg.eval_every}), {args.seeds} seeds, one thread")
    for name in variants:
        m, s = float(np.median(cpu[name])), np.array(score[name])
        print(
            f"{name:34s} median {m:7.1f} s CPU  ({m / first:.2f} of today's)  "
            f"π_k w·R {s.mean():8.1f} ± {s.std(ddof=1) / np.sqrt(len(s)):.1f} (mean ± SE over seeds)"
        )


if __name__ == "__main__":
    main()
