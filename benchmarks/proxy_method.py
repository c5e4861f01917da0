"""Benchmark the two ways to train π_c and the controls (run by hand, not in CI): retraining against warm starts.

    python benchmarks/proxy_method.py [--env halfcheetah] [--preference 0.5 0.5] [--repeats 2]

Samples D_k from the shipped expert at the paper's parameters and clusters it (k = 3), trains π_k once, then, side
by side in this run on one torch thread and interleaved (so that a change of load touches both), ``--repeats``
proxies each way on D_k without the largest cluster: retrained from scratch (the environment's proxy,
``proxies.PROXY``) and warm-started from π_k (``proxies.warm_start_config``, ``CellConfig.warm_fraction`` of the steps).
Prints each one's wall time and the cost of one rigorous attribution (k = 3, N = 3, R = 3: 3 π_k and 18 π_c or
controls; a warm start still needs its π_k retrained) both ways, and the ratio.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from trex_core import clustering, encoding, experts, proxies, sampling, segments, training
from trex_core.modt import MODTActor
from trex_core.pipeline import CellConfig


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--env", default="halfcheetah")
    p.add_argument("--preference", type=float, nargs="+", default=[0.5, 0.5])
    p.add_argument("--repeats", type=int, default=2)
    args = p.parse_args()
    torch.set_num_threads(1)
    w = np.asarray(args.preference, np.float32)
    cell = CellConfig(env=args.env, preference=tuple(args.preference))
    expert = experts.load(experts.default_path(args.env), args.env)
    seg = segments.split(sampling.sample(MODTActor(expert), args.env, w, cell.sample, progress=False), cell.segment)
    vectors = encoding.encode(seg, encoding.TransformerEncoder(expert)).vectors
    labels = clustering.cluster(vectors, clustering.ClusterConfig(k_min=3, k_max=3)).labels
    big = int(np.bincount(labels).argmax())
    data, rest = (
        training.Trajectories.from_segments(seg),
        training.Trajectories.from_segments(seg.subset(labels != big)),
    )
    shared = training.Conditioning.fit(data)
    retrain_cfg, t0 = cell.proxy, time.time()
    pi_k, _ = training.train(data, args.env, retrain_cfg, [w], progress=False, conditioning=shared)
    t_k = time.time() - t0
    warm_cfg = proxies.warm_start_config(retrain_cfg, cell.warm_steps)
    times = {"retrain": [], "warm-start": []}
    for r in range(args.repeats):
        for method, cfg, init in (("retrain", retrain_cfg, None), ("warm-start", warm_cfg, pi_k.state_dict())):
            seeded = proxies.seeded(cfg, r + 1)
            t0 = time.time()
            training.train(rest, args.env, seeded, [w], progress=False, conditioning=shared, init=init)
            times[method].append(time.time() - t0)
    print(f"D_k: {len(seg)} sub-trajectories of {args.env} at ω = {tuple(args.preference)}; π_k {t_k:.1f} s")
    per = {m: float(np.mean(t)) for m, t in times.items()}
    for m, t in times.items():
        print(f"{m:10s} per proxy {per[m]:6.1f} s  ({', '.join(f'{x:.1f}' for x in t)})")
    retrain, warm = 21 * per["retrain"], 3 * per["retrain"] + 18 * per["warm-start"]
    print(
        f"one attribution (k=3, N=3, R=3): retrain {retrain:.0f} core-s, warm-start {warm:.0f} core-s, "
        f"ratio {warm / retrain:.2f}"
    )


if __name__ == "__main__":
    main()
