"""A cell page's frames: one renderer and one replay per episode (:func:`trex_core.render.replay_many`) against one
renderer and one replay per strip (:func:`trex_core.render.replay` in a loop, what the pages did before), side by side
in one run on the same strips (run by hand, not in CI).

    MUJOCO_GL=egl python benchmarks/render.py [--env halfcheetah] [--strips 36] [--episodes 6]

The strips are what the cluster browser draws: three frames (first, middle, last step) of sub-trajectories of
length 20 at 120 x 160, taken from a few episodes of uniformly random actions. Both ways give the same pixels
(checked here, and in ``tests/test_render.py``); the ratio is the time of one way to the other's.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from trex_core import envs, render, sampling


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--env", default="halfcheetah", help="a paper environment (default: halfcheetah)")
    p.add_argument("--strips", type=int, default=36, help="strips drawn, as a browser of 3 clusters x 12 (default: 36)")
    p.add_argument("--episodes", type=int, default=6, help="episodes they come from (default: 6)")
    p.add_argument("--steps", type=int, default=200, help="steps per episode (default: 200)")
    a = p.parse_args(argv)
    rng = np.random.default_rng(0)
    act_dim = envs.make(a.env).action_space.shape[0]
    actor = sampling.FunctionActor(lambda o, w: rng.uniform(-1, 1, (o.shape[0], act_dim)))
    episodes = sampling.sample(actor, a.env, [0.5, 0.5], sampling.SampleConfig(m=a.episodes, T=a.steps), progress=False)
    length, pick = 20, np.array([0, 10, 19])
    long_enough = np.flatnonzero(episodes.lengths > length)  # an episode of D_k may end early
    requests = []
    for e in rng.choice(long_enough, a.strips):
        requests.append((int(e), int(rng.integers(episodes.lengths[e] - length)), pick))

    t0 = time.perf_counter()
    one = [render.replay(episodes, e, s, length, size=(120, 160), offsets=o) for e, s, o in requests]
    t_one = time.perf_counter() - t0
    t0 = time.perf_counter()
    many = render.replay_many(episodes, requests, size=(120, 160))
    t_many = time.perf_counter() - t0
    same = all(np.array_equal(x, y) for x, y in zip(one, many, strict=True))
    print(f"{a.env}: {a.strips} strips of 3 frames from {a.episodes} episodes; the same pixels: {same}")
    print(f"  one replay per strip:   {t_one:6.1f} s")
    print(f"  one replay per episode: {t_many:6.1f} s   ratio {t_many / t_one:.2f}")


if __name__ == "__main__":
    main()
