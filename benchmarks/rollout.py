"""Benchmark a rollout on kept environments against one on new ones (run by hand, not in CI).

    python benchmarks/rollout.py [--envs halfcheetah ant swimmer mo-hopper-v5] [--repeats 5]

:func:`trex_core.sampling.rollout` keeps a finished rollout's environments for the next one in the process
(``sampling.KEEP_IDLE``); building one compiles its MuJoCo model. This times, side by side in one run on one torch
thread, the shipped expert's rollouts of 5 episodes at two lengths: 30 steps (the tests' and the tiny recipes'
episodes) and 500 (a proxy's selection and report episodes at the paper's T), each ``--repeats`` times with new
environments every time (``KEEP_IDLE = 0``, as before) and with kept ones, and prints the medians, their ratio
and what building one environment costs.
Both give the same episodes (``tests/test_sampling.py``); this checks that here too.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch

from trex_core import envs, experts, sampling
from trex_core.modt import MODTActor


def timed(model, env: str, T: int, keep: int, repeats: int) -> tuple[float, sampling.Episodes]:
    """Median wall time of ``repeats`` rollouts (5 episodes of ``T`` steps) with ``KEEP_IDLE = keep``."""
    sampling.KEEP_IDLE, sampling._IDLE = keep, {}
    w = np.full(envs.spec(env).n_obj, 1 / envs.spec(env).n_obj)
    sampling.rollout(MODTActor(model), env, w, [0], T=2)  # the first build of the process (imports, caches)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        ep = sampling.rollout(MODTActor(model), env, w, [1, 2, 3, 4, 5], T=T)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), ep


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", nargs="+", default=["halfcheetah", "ant", "swimmer", "mo-hopper-v5"])
    p.add_argument("--repeats", type=int, default=5)
    a = p.parse_args()
    torch.set_num_threads(1)
    default = sampling.KEEP_IDLE
    print(f"{'env':14} {'T':>4} {'new (s)':>8} {'kept (s)':>9} {'kept / new':>10}  same episodes  build (ms)")
    for env in a.envs:
        model = experts.load(experts.default_path(env), env)
        t0 = time.perf_counter()
        for _ in range(20):
            envs.make(env).close()
        build = (time.perf_counter() - t0) / 20 * 1000
        for T in (30, 500):
            new, a_ep = timed(model, env, T, 0, a.repeats)
            kept, b_ep = timed(model, env, T, default, a.repeats)
            same = all(np.array_equal(getattr(a_ep, f), getattr(b_ep, f)) for f in ("obs", "actions", "rewards"))
            print(f"{env:14} {T:>4} {new:8.3f} {kept:9.3f} {kept / new:10.2f}  {same!s:13}  {build:10.1f}")
    sampling.KEEP_IDLE = default


if __name__ == "__main__":
    main()
