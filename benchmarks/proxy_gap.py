"""Probe another proxy budget, size or checkpoint selection for one cell (by hand, not in CI): is π_k within 5%?

    python benchmarks/proxy_gap.py --env halfcheetah --preference 0.75 0.25 --steps 2000 [--seeds 3]
        [--n-layer 3 --n-embd 128] [--eval-every 100 --select-episodes 5] [--dropout 0]

Reads the cell's D_k, its shared conditioning and its report seeds from the full profile's cache (the cell must
have run), trains π_k with ``--seeds`` training seeds at ``--steps`` and, if given, another size or checkpoint
selection (the cell's own seeds and settings otherwise), and prints the proxy gap (w·R_k - w·R_E) / |w·R_E| with
its 95% interval next to the cell's own (``attribution.proxy_gap``), each seed's w·R and the wall time per proxy. Each
seed's report returns are kept under ``runs/probes/proxy_gap/`` so an interrupted probe resumes; nothing in the
cell's cache is touched.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np
import torch

from trex_core import envs, evaluation, proxies, statistics, training
from trex_core.attribution import proxy_gap
from trexbook import profiles


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="halfcheetah")
    p.add_argument("--preference", type=float, nargs="+", default=[0.75, 0.25])
    p.add_argument("--steps", type=int, default=2000, help="training steps of the probed π_k (default 2000)")
    p.add_argument("--seeds", type=int, default=3, help="training seeds of the probed π_k (default 3)")
    p.add_argument(
        "--n-layer", type=int, default=None, help="transformer blocks of the probed π_k (default: the cell's)"
    )
    p.add_argument("--n-embd", type=int, default=None, help="embedding width of the probed π_k (default: the cell's)")
    p.add_argument(
        "--eval-every", type=int, default=None, help="steps between checkpoint candidates (default: steps/4)"
    )
    p.add_argument(
        "--select-episodes", type=int, default=None, help="episodes scoring each candidate (default: the cell's)"
    )
    p.add_argument("--dropout", type=float, default=None, help="dropout of the probed π_k (default: the cell's)")
    p.add_argument("--profile", default="full")
    args = p.parse_args()
    if args.steps < 4 or args.seeds < 2:
        p.error(f"--steps {args.steps} and --seeds {args.seeds}: expected at least 4 steps and 2 seeds")
    torch.set_num_threads(1)
    res = profiles.load_cell(args.env, args.preference, args.profile)  # raises NotComputed when the cell has not run
    cfg, w = res.config, np.asarray(res.config.preference, np.float32)
    env_id = envs.spec(cfg.env).env_id
    given = {
        "n_layer": args.n_layer,
        "n_embd": args.n_embd,
        "select_episodes": args.select_episodes,
        "dropout": args.dropout,
    }
    overrides = {k: v for k, v in given.items() if v is not None}
    train = replace(cfg.proxy, steps=args.steps, eval_every=args.eval_every or max(1, args.steps // 4), **overrides)
    data = training.Trajectories.from_segments(res.segments)
    conditioning = training.Conditioning.fit(data)
    report = list(res.returns["expert"].seeds)
    out = profiles.ROOT / "runs" / "probes" / "proxy_gap" / envs.short_name(cfg.env) / profiles.pref_tag(cfg.preference)
    name = f"steps{args.steps}-{train.n_layer}x{train.n_embd}-every{train.eval_every}-select{train.select_episodes}"
    out = out / (name if train.dropout == cfg.proxy.dropout else f"{name}-dropout{train.dropout:g}")
    out.mkdir(parents=True, exist_ok=True)
    per_seed, walls = [], []
    for r in range(args.seeds):
        path = out / f"s{r}.npz"
        if not path.exists():
            t0 = time.time()
            model, _ = training.train(
                data,
                env_id,
                proxies._seeded(train, r),
                [w],
                cfg.sample.T,
                progress=False,
                conditioning=conditioning,
            )
            walls.append(time.time() - t0)
            ret = evaluation.evaluate(model, env_id, w, report, cfg.sample.T)
            np.savez(path, per_episode=ret.per_episode)
        per_seed.append(np.load(path)["per_episode"])
    own = proxy_gap(res)
    expert = statistics.estimate([res.returns["expert"].per_episode])
    gap, lo, hi = statistics.gap_interval(w, expert, statistics.estimate(per_seed), np.random.default_rng(0))
    print(f"{args.env} at ω = {tuple(args.preference)}: D_k {len(res.segments)} sub-trajectories")
    print(
        f"  cell's π_k ({cfg.proxy.n_layer} x {cfg.proxy.n_embd}, {cfg.proxy.steps} steps, {cfg.proxy_seeds} seeds): "
        f"{100 * own['gap']:+.1f}% [{100 * own['gap lo']:+.1f}, {100 * own['gap hi']:+.1f}]"
    )
    print(
        f"  probed π_k ({train.n_layer} x {train.n_embd}, {args.steps} steps, a candidate every {train.eval_every} "
        f"scored on {train.select_episodes} episodes, {args.seeds} seeds): "
        f"{100 * gap:+.1f}% [{100 * lo:+.1f}, {100 * hi:+.1f}]; w·R per seed "
        + ", ".join(f"{x.mean(0) @ w:.1f}" for x in per_seed)
        + f" (expert {expert.mean @ w:.1f})"
    )
    if walls:
        print(f"  {np.mean(walls):.1f} s per probed proxy (training only, one torch thread)")


if __name__ == "__main__":
    main()
