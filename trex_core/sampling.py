"""Step 1 of PLA: sample the dataset D_k of an expert pi_E at preference ω_k.

m episodes of at most T steps are stepped together: at every step one batched
call of the actor gives all m actions, and with probability ε each is
replaced by a uniformly random action. What was executed is what is recorded
(and what the actor is told, so a Decision Transformer's context stays true).
"""

from __future__ import annotations

import multiprocessing
import threading
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from tqdm import tqdm

from . import checks, envs, seeding


@dataclass
class SampleConfig:
    """Settings of the ε-greedy sampling of D_k."""

    m: int = 25
    """Episodes in D_k."""
    epsilon: float = 0.05
    """Probability of a uniformly random action at each step."""
    T: int = 500
    """Maximum episode length."""
    seed: int = 0
    """Episode j is reset with seed + j (:func:`trex_core.seeding.episode_seeds`); the ε draws use seed as well."""

    def check(self, prefix: str = "sample.") -> None:
        """Every setting in its range (:mod:`trex_core.checks`), named ``prefix + field``."""
        checks.fields(
            self, prefix, m=checks.at_least(1), epsilon=checks.within(0, 1), T=checks.at_least(1), seed=checks.SEED
        )


@dataclass
class Episodes:
    """D_k: m episodes at one preference, padded to T steps (entries past ``lengths`` are zero)."""

    obs: np.ndarray  # (E, T, obs_dim)
    actions: np.ndarray  # (E, T, act_dim) executed actions
    rewards: np.ndarray  # (E, T, n_obj) vector rewards r_t
    random: np.ndarray  # (E, T) bool: the action was the ε-random one
    lengths: np.ndarray  # (E,)
    preference: np.ndarray  # (n_obj,)
    seeds: np.ndarray  # (E,) reset seed of each episode
    env_id: str

    @property
    def returns(self) -> np.ndarray:
        """Cumulative vector return of every episode, (E, n_obj)."""
        return self.rewards.sum(axis=1)

    @property
    def timesteps(self) -> np.ndarray:
        return np.broadcast_to(np.arange(self.obs.shape[1]), self.obs.shape[:2])

    def rtg(self) -> np.ndarray:
        """Weighted returns-to-go g_t = ω ⊙ sum_{t'>=t} r_t', (E, T, n_obj)."""
        suffix = np.flip(np.cumsum(np.flip(self.rewards, 1), 1), 1)
        return suffix * self.preference


class Actor(Protocol):
    """What the sampler needs from a policy acting in n environments at once."""

    def reset(self, n: int, preference: np.ndarray) -> None: ...

    def act(self, obs: np.ndarray) -> np.ndarray: ...

    def update(self, actions: np.ndarray, rewards: np.ndarray) -> None: ...


class FunctionActor:
    """Wraps any memoryless ``act(obs_batch, preference) -> actions`` as an :class:`Actor`."""

    def __init__(self, fn):
        self.fn = fn

    def reset(self, n, preference):
        self.w = np.asarray(preference, dtype=np.float32)

    def act(self, obs):
        return np.asarray(self.fn(obs, self.w))

    def update(self, actions, rewards):
        pass


def check_preference(w, n_obj: int) -> np.ndarray:
    """A preference must have n_obj non-negative entries summing to 1; returns it as float32."""
    w = np.asarray(w, dtype=np.float64).ravel()
    if w.shape != (n_obj,):
        raise ValueError(
            f"preference {w.tolist()} has {w.size} {'entry' if w.size == 1 else 'entries'}; "
            f"expected {n_obj} (one per objective)"
        )
    if not np.isfinite(w).all():
        raise ValueError(f"preference {w.tolist()} has a non-finite entry; expected finite entries >= 0 summing to 1")
    if (w < 0).any():
        raise ValueError(f"preference {w.tolist()} has negative entries; expected entries >= 0")
    if abs(w.sum() - 1) > 1e-6:
        raise ValueError(f"preference {w.tolist()} sums to {w.sum():.6g}; expected entries summing to 1")
    return w.astype(np.float32)


def probe_preferences(n_obj: int) -> list[tuple[float, ...]]:
    """The preferences at which training checks a policy (a behaviour learner's probe, MODT(P)'s checkpoint
    selection): the paper's three for two objectives; else the centre of the simplex and, for each objective,
    a preference that favours it (0.6 on it, the rest shared)."""
    if n_obj == 2:
        return [(0.25, 0.75), (0.5, 0.5), (0.75, 0.25)]
    rest = 0.4 / (n_obj - 1)
    favour = [tuple(0.6 if j == i else rest for j in range(n_obj)) for i in range(n_obj)]
    return [tuple(1 / n_obj for _ in range(n_obj)), *favour]


def simplex_grid(n_points: int, n_obj: int = 2) -> np.ndarray:
    """Evenly spaced preferences on the simplex: pymoo's Das-Dennis reference directions with ``n_points`` points
    along each edge (two objectives: (0, 1), (1/(n-1), 1 - 1/(n-1)), ..., (1, 0); three: C(n_points + 1, 2))."""
    from pymoo.util.ref_dirs import get_reference_directions

    if n_points < 2 or n_obj < 2:
        raise ValueError(f"a grid needs n_points >= 2 and n_obj >= 2; got n_points={n_points}, n_obj={n_obj}")
    return get_reference_directions("das-dennis", n_obj, n_partitions=n_points - 1).astype(np.float32)


def rollout(
    actor: Actor,
    env_id: str,
    preference,
    seeds,
    T: int = 500,
    epsilon: float = 0.0,
    rng_seed: int = 0,
    progress: bool | str = False,
    explore: np.ndarray | None = None,
) -> Episodes:
    """Run len(seeds) episodes in lockstep, one batched ``actor.act`` per step.

    Step t of episode j takes the ε-random action where ``explore[t, j]``; by default that mask is
    ``default_rng(rng_seed).random((T, n)) < epsilon``, drawn before the first step.
    """
    n = len(seeds)
    venv = _take(env_id, n)
    try:
        return _run(venv, actor, env_id, preference, seeds, T, epsilon, rng_seed, progress, explore)
    finally:
        _give(env_id, venv)


def _run(venv, actor, env_id, preference, seeds, T, epsilon, rng_seed, progress, explore) -> Episodes:
    """:func:`rollout` on the environments ``venv``, one per seed, each reset with its seed first."""
    n = len(seeds)
    n_obj = venv[0].unwrapped.reward_space.shape[0]
    w = check_preference(preference, n_obj)
    space = venv[0].action_space
    if explore is None:
        explore = np.random.default_rng(rng_seed).random((T, n)) < epsilon
    obs_dim, act_dim = venv[0].observation_space.shape[0], space.shape[0]
    O, A = np.zeros((n, T, obs_dim), np.float32), np.zeros((n, T, act_dim), np.float32)
    R, rand = np.zeros((n, T, n_obj), np.float32), np.zeros((n, T), bool)
    lengths = np.full(n, T)
    obs = np.stack([e.reset(seed=int(s))[0] for e, s in zip(venv, seeds)]).astype(np.float32)
    for e, s in zip(venv, seeds):
        e.action_space.seed(int(s))
    alive = np.ones(n, bool)
    actor.reset(n, w)
    bar = tqdm(range(T), desc=progress if isinstance(progress, str) else "rollout", disable=not progress, leave=False)
    for t in bar:
        act = np.clip(actor.act(obs), space.low, space.high).astype(np.float32)
        for j in np.flatnonzero(explore[t]):
            act[j] = venv[j].action_space.sample()
        rew = np.zeros((n, n_obj), np.float32)
        for j in np.flatnonzero(alive):
            O[j, t], A[j, t], rand[j, t] = obs[j], act[j], explore[t, j]
            o, r, term, trunc, _ = venv[j].step(act[j])
            R[j, t] = rew[j] = r
            obs[j] = o
            if term or trunc:
                alive[j], lengths[j] = False, t + 1
        actor.update(act, rew)
        if not alive.any():
            break
    return Episodes(O, A, R, rand, lengths, w, np.asarray(seeds), envs.resolve(env_id))


#: environments of finished rollouts, by id, kept for the next one in this process: building an environment
#: compiles its MuJoCo model, which costs more than a short episode's steps (``benchmarks/rollout.py``), and a
#: rollout resets each with its episode's seed before its first step, so that an episode is the same on a kept
#: environment as on a new one
_IDLE: dict[str, list] = {}
_IDLE_LOCK = threading.Lock()
#: the most idle environments kept per id (a large D_k's cohort builds the rest and closes them after)
KEEP_IDLE = 64


def _take(env, n: int) -> list:
    """``n`` environments ``env``: kept ones first (each used by one rollout at a time), then new ones."""
    env_id = envs.resolve(env)
    with _IDLE_LOCK:
        idle = _IDLE.setdefault(env_id, [])
        kept = [idle.pop() for _ in range(min(n, len(idle)))]
    return kept + [envs.make(env_id) for _ in range(n - len(kept))]


def _give(env, venv: list) -> None:
    """Keep a finished rollout's environments for the next one, up to :data:`KEEP_IDLE`; close the others."""
    with _IDLE_LOCK:
        idle = _IDLE.setdefault(envs.resolve(env), [])
        room = max(0, KEEP_IDLE - len(idle))
        idle.extend(venv[:room])
    for e in venv[room:]:
        e.close()


#: what the forked sampling workers inherit from the parent (set only while they run)
_FORKED: dict = {}


def _one_thread() -> None:
    import torch

    torch.set_num_threads(1)


def _cohort(env_id: str, preference, seeds, T: int, epsilon: float, explore: np.ndarray) -> Episodes:
    """One worker's cohort of episodes, stepped in lockstep by the actor inherited from the parent."""
    return rollout(_FORKED["actor"], env_id, preference, seeds, T, epsilon, explore=explore)


def sample(
    actor: Actor, env: str, preference, cfg: SampleConfig, batched: bool = True, progress=True, workers: int = 1
) -> Episodes:
    """D_k: cfg.m ε-greedy episodes of the expert at ω_k.

    ``workers`` > 1 splits the m episodes into that many contiguous cohorts stepped in lockstep in
    separate (forked) processes, one torch thread each, each with its columns of the same ε mask: the
    same data as ``workers=1`` up to floating-point noise (a window's output depends on the batch it is
    computed in, in the last bits), which the chaotic dynamics can grow over an episode.
    ``batched=False`` runs one episode at a time as the paper's code does
    (same seeds, so the same data up to floating-point noise); it exists for
    the benchmark.
    """
    env_id = envs.spec(env)
    if cfg.m < 1 or cfg.T < 1 or not 0 <= cfg.epsilon <= 1:
        raise ValueError(
            f"SampleConfig m={cfg.m}, T={cfg.T}, epsilon={cfg.epsilon}: expected m>=1, T>=1, 0<=epsilon<=1"
        )
    if workers < 1:
        raise ValueError(f"workers={workers}; expected at least 1")
    seeds = np.asarray(seeding.episode_seeds(cfg.seed, cfg.m))
    label = "sampling D_k" if progress else False
    if batched and (workers == 1 or cfg.m == 1):
        return rollout(actor, env_id, preference, seeds, cfg.T, cfg.epsilon, cfg.seed, progress=label)
    if batched:
        if "fork" not in multiprocessing.get_all_start_methods():
            raise ValueError(f"workers={workers} needs the 'fork' start method (Linux, macOS); use workers=1 here")
        explore = np.random.default_rng(cfg.seed).random((cfg.T, cfg.m)) < cfg.epsilon
        cohorts = np.array_split(np.arange(cfg.m), min(workers, cfg.m))
        _FORKED["actor"] = actor  # the forked workers inherit it: any actor works, picklable or not
        try:
            ctx = multiprocessing.get_context("fork")
            with ProcessPoolExecutor(len(cohorts), mp_context=ctx, initializer=_one_thread) as pool:
                futures = [
                    pool.submit(_cohort, env_id, preference, seeds[c], cfg.T, cfg.epsilon, explore[:, c])
                    for c in cohorts
                ]
                desc = f"sampling D_k ({len(cohorts)} workers)"
                parts = [f.result() for f in tqdm(futures, desc=desc, disable=not progress)]
        finally:
            _FORKED.clear()
    else:
        parts = [
            rollout(actor, env_id, preference, [s], cfg.T, cfg.epsilon, seeding.derive("alone", cfg.seed, s))
            for s in tqdm(seeds, desc="sampling one at a time", disable=not progress, leave=False)
        ]
    return Episodes(
        *(np.concatenate([getattr(p, f) for p in parts]) for f in ("obs", "actions", "rewards", "random", "lengths")),
        parts[0].preference,
        seeds,
        env_id,
    )


def nearest(w: np.ndarray, preferences: np.ndarray) -> np.ndarray:
    """Index of the row of ``preferences`` nearest to each row of ``w`` (Euclidean). The squared distances are
    taken in float64 and rounded to 1e-9 first, so that a tie (ω halfway between two grid points) goes to the
    lower index whatever the order of the float sums on a machine."""
    d = ((np.asarray(w, np.float64)[:, None, :] - np.asarray(preferences, np.float64)[None]) ** 2).sum(-1)
    return np.round(d, 9).argmin(1)
