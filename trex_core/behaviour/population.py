"""A PPO population: one policy per preference ω_j of a simplex grid, acting as one preference-conditioned policy.

One conditioned policy (:mod:`.ppo`) can learn one gait for every ω where the preferences ask for different
ones: the mo-hopper-v5 policy balanced at every preference when ω was uniform from the start and hopped at
every preference after a forward-speed curriculum, while PPO at ω = (0, 0, 1) alone learns to stand still within
its first chunk. With :attr:`PPOConfig.grid` set, PPO trains a population instead
(:func:`train`): each member at its ω_j alone, and acting at ω uses the member whose return is best for ω
(:class:`PPOPopulation`), the way PGMORL's policy set (from which D4MORL's datasets were collected) covers the
front.
"""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn
from tqdm import tqdm

from .. import artifacts, envs, sampling
from ..backends import worker_init
from ..seeding import derive, episode_seeds, seeds
from . import ppo
from .common import ExportedPolicy, probe, score
from .ppo import CHOICES, GaussianPolicy, PPOConfig

#: how a PPO population collects its data
POPULATION_COLLECTOR = (
    "stable-baselines3 PPO population: one policy per grid ω on the scalarised reward ω·r; at ω, the policy with the "
    "best ω·R"
)
#: how a PPO population on a common scale (:attr:`PPOConfig.payoff_scale`) collects its data
SCALED_POPULATION_COLLECTOR = (
    "stable-baselines3 PPO population on a common scale s (each objective's range over the corner members, trained "
    "first on one objective each): every other member starts from the best corner and trains on ω·(r/s); at ω, the "
    "policy with the best ω·(R/s)"
)
#: what a population's collector says instead of its closing rule with :attr:`PPOConfig.improve` and "nearest"
IMPROVED = "; a member another beats at its own ω by more than the fraction improve trains again from it"
NEAREST = "; at ω, the policy trained at the grid ω nearest to ω"


def population_collector(ppo: dict) -> str:
    """How a PPO population with settings ``ppo`` (a behaviour key's "ppo" entry) collected its data."""
    text = SCALED_POPULATION_COLLECTOR if ppo.get("payoff_scale") else POPULATION_COLLECTOR
    training, rule = text.rsplit("; at ω", 1)  # how the members trained; how one is chosen at ω
    rule = NEAREST if ppo.get("choice", "best") == "nearest" else "; at ω" + rule
    return training + (IMPROVED if ppo.get("improve") else "") + rule


class PPOPopulation(ExportedPolicy):
    """A population of PPO policies as one preference-conditioned policy: at ω, the member π_j whose return R_j at
    its own ω_j (its kept chunk's probe, one deterministic episode, or :attr:`PPOConfig.member_episodes`) is best
    for ω (j = argmax_j ω·(R_j/s), as
    :class:`~.ars.PopulationPolicy`; s = 1 but with :attr:`PPOConfig.payoff_scale`), or with ``choice``
    "nearest" the member whose ω_j is nearest to ω (:attr:`PPOConfig.choice`), acting as it was trained, with ω_j
    as its preference input."""

    def __init__(
        self, obs_dim: int, n_obj: int, act_dim: int, net_arch, preferences, low, high, scale=None, choice="best"
    ):
        super().__init__()
        if choice not in CHOICES:
            raise ValueError(f"choice={choice!r}: expected one of {list(CHOICES)}")
        self.choice = choice
        scale = np.ones(n_obj) if scale is None else np.asarray(scale, float)
        self.members = nn.ModuleList(
            GaussianPolicy(obs_dim, n_obj, act_dim, net_arch, low, high) for _ in range(len(preferences))
        )
        self.register_buffer("preferences", torch.as_tensor(np.asarray(preferences, np.float32)))
        self.register_buffer("returns", torch.zeros(len(self.preferences), n_obj))
        self.scale = torch.as_tensor(scale, dtype=torch.float32)
        self.dims = {
            **self.members[0].dims,
            "kind": "ppo-population",
            "preferences": np.asarray(preferences).tolist(),
            "scale": scale.tolist(),
            # only where it is not the rule every earlier population used, so their checkpoints stay as they were
            **({"choice": choice} if choice != "best" else {}),
        }

    def select(self, w: torch.Tensor) -> torch.Tensor:
        """Index j of the acting member for each row of ω: the best scalarised return ω·(R_j/s), or with
        ``choice`` "nearest" the nearest ω_j (:func:`trex_core.sampling.nearest`)."""
        if self.choice == "nearest":
            return torch.as_tensor(sampling.nearest(w.numpy(), self.preferences.numpy()))
        return (w @ (self.returns / self.scale).T).argmax(1)

    @torch.no_grad()
    def forward(self, obs: np.ndarray, w: np.ndarray, stochastic: bool = False, generator=None) -> np.ndarray:
        obs = np.asarray(obs, np.float32)
        j = self.select(torch.as_tensor(w, dtype=torch.float32).expand(obs.shape[0], -1)).numpy()
        a = np.empty((obs.shape[0], self.members[0].action_net.out_features), np.float32)
        for k in np.unique(j):
            a[j == k] = self.members[k](obs[j == k], self.preferences[k], stochastic, generator)
        return a


def train(env: str, s: PPOConfig, seed: int, key: dict, out_dir: Path, jobs: int = 1) -> PPOPopulation:
    """Train (or resume) the population of ``s.grid`` (at least 2) in ``out_dir``: member j in
    ``out_dir/member_<j>`` (:func:`.ppo.train`) at grid preference ω_j with seed ``derive("member", seed, j)``,
    then ``behaviour.pt``. A larger budget ``steps`` trains every member on from its last chunk. With
    ``s.warm_start`` the corners train first and every other member starts from the best corner for its ω_j
    (:attr:`PPOConfig.warm_start`, on the common scale with :attr:`PPOConfig.payoff_scale`); with
    :attr:`PPOConfig.improve` the members another beats at their own ω_j then train again from it. ``jobs`` > 1
    trains that many members at a time, each in its own process with one torch thread; a member's seed, start and
    folder do not depend on it, so the population is the one trained in order."""
    if s.grid < 2:
        raise ValueError(f"grid={s.grid}: a population needs at least 2 points per edge (0: one policy, ppo.train)")
    spec, space = envs.spec(env), envs.make(env).action_space
    ws = sampling.simplex_grid(s.grid, spec.n_obj)
    population_only = dict(
        warm_start=False, warm_steps=0, payoff_scale=False, member_episodes=0, member_T=0, improve=0.0, choice="best"
    )
    member = replace(s, steps=s.steps // len(ws), grid=0, curriculum=0.0, **population_only)
    measure = (s.member_episodes, s.member_T or spec.max_steps, seeds("member returns", seed))
    corner = [bool(np.isclose(w.max(), 1.0)) for w in ws]
    first = [j for j in range(len(ws)) if corner[j] or not s.warm_start]
    todo = [(j, ws[j], None, None, False) for j in first]
    kept = _train_members(env, member, seed, key, out_dir, todo, jobs, measure)
    scale = np.ones(spec.n_obj)
    if s.payoff_scale:
        table = np.array([kept[j]["best_R"] for j in first])
        scale = table.max(0) - table.min(0)
        if (scale <= 0).any():
            raise ValueError(f"corner returns {table.tolist()}: expected every objective to differ between corners")
        scale /= scale.mean()
    if s.warm_start:
        warm = replace(member, steps=s.warm_steps or member.steps)

        def best_corner(w):
            return max(first, key=lambda i: float(w @ (np.asarray(kept[i]["best_R"]) / scale)))

        todo = [
            (j, ws[j], best_corner(ws[j]), scale if s.payoff_scale else None, False)
            for j in range(len(ws))
            if not corner[j]
        ]
        kept |= _train_members(env, warm, seed, key, out_dir, todo, jobs, measure)
    folders = {j: f"member_{j:02d}" for j in range(len(ws))}
    if s.improve:
        U = ws @ (np.array([kept[j]["best_R"] for j in range(len(ws))]) / scale).T  # U[j, i] = ω_j·(R_i/s)
        beaten = [j for j in range(len(ws)) if U[j].max() - U[j, j] > s.improve * abs(U[j].max())]
        todo = [(j, ws[j], int(U[j].argmax()), scale if s.payoff_scale else None, True) for j in beaten]
        for j, again in _train_members(env, warm, seed, key, out_dir, todo, jobs, measure).items():
            better = float(ws[j] @ (np.asarray(again["best_R"]) / scale)) > U[j, j]
            tried = {"from": ws[again["start"]].tolist(), "R": again["best_R"], "kept": better}
            if better:
                again["start"], folders[j] = kept[j]["start"], f"member_{j:02d}_improved"
                kept[j] = {**again, "first_R": kept[j]["best_R"]}
            kept[j]["improvement"] = tried
    population = PPOPopulation(
        spec.obs_dim, spec.n_obj, spec.act_dim, s.net_arch, ws, space.low, space.high, scale, s.choice
    )
    meta = {"config": key, "step": 0, "wall_s": 0.0, "scale": scale.tolist()}
    for j in range(len(ws)):
        population.members[j].load_state_dict(artifacts.load_checkpoint(out_dir / folders[j] / "behaviour.pt")["model"])
        population.returns[j] = torch.as_tensor(kept[j]["best_R"])
        runs = [f"member_{j:02d}"] + ([f"member_{j:02d}_improved"] if "improvement" in kept[j] else [])
        for folder in runs:  # every run a member took counts, kept or not
            log = artifacts.load_json(out_dir / folder / "behaviour.json")
            meta["step"] += log["step"]
            meta["wall_s"] += log["wall_s"]
        kept[j]["start"] = None if kept[j]["start"] is None else ws[kept[j]["start"]].tolist()
    meta["policies"] = [kept[j] for j in range(len(ws))]
    R = probe(population, envs.resolve(env), seed)
    meta["chunks"] = [{"step": meta["step"], "probe_R": R, "probe_score": score(R)}]
    meta["exported_step"] = meta["step"]
    artifacts.save_checkpoint(out_dir / "behaviour.pt", population.checkpoint())
    artifacts.save_json(out_dir / "behaviour.json", meta)
    return population.eval()


def _member(args: tuple) -> tuple[int, dict]:
    """Population member j (:func:`train`), from scratch or from member ``start``'s last chunk, on ω_j·(r/s) with
    ``scale`` s (None: ω_j·r); ``improved``: its second run (:attr:`PPOConfig.improve`), in
    ``member_<j>_improved``. In a worker process (``jobs`` > 1, :func:`trex_core.backends.worker_init`) no
    progress bar of its own (the parent shows members finished)."""
    env, member, seed, key, out_dir, (j, w, start, scale, again), (n, T, first), worker = args
    start_dir = None if start is None else out_dir / f"member_{start:02d}"
    mkey = {**key, "member": j, "start": start, **({"improved": True} if again else {})}
    mdir = out_dir / (f"member_{j:02d}_improved" if again else f"member_{j:02d}")
    mseed = derive("improved member" if again else "member", seed, j)
    policy = ppo.train(env, member, mseed, mkey, mdir, w, start_dir, not worker, scale)
    log = artifacts.load_json(mdir / "behaviour.json")
    best = next(c for c in log["chunks"] if c["step"] == log["exported_step"])
    kept = {"w": np.asarray(w).tolist(), "start": start, "best_step": log["exported_step"]}
    if not n:
        return j, {**kept, "best_R": best["probe_R"][0], "best_score": best["probe_score"]}
    how = {"episodes": n, "T": T, "first_seed": first, "step": log["exported_step"]}
    if {k: log.get("member_R", {}).get(k) for k in how} != how:  # measured once per kept chunk, in the member's log
        ep = sampling.rollout(sampling.FunctionActor(policy), envs.resolve(env), w, episode_seeds(first, n), T=T)
        log["member_R"] = {**how, "returns": ep.returns.tolist()}
        artifacts.save_json(mdir / "behaviour.json", log)
    R = np.mean(log["member_R"]["returns"], axis=0)
    kept |= {"probe_R": best["probe_R"][0], "R_std": np.std(log["member_R"]["returns"], axis=0).tolist()}
    return j, {**kept, "best_R": R.tolist(), "best_score": float(np.dot(w, R))}


def _train_members(
    env: str, member: PPOConfig, seed: int, key: dict, out_dir: Path, todo, jobs: int, measure=(0, 0, 0)
) -> dict:
    """Train the members ``todo`` ((j, ω_j, start, scale, improved) each, :func:`_member`) in order, or ``jobs``
    processes at a time (spawned: MuJoCo and torch are not fork-safe); each member resumes from its own chunks as
    :func:`.ppo.train` does. ``measure``: (episodes, T, first reset seed) of each member's return R_j
    (:attr:`PPOConfig.member_episodes`; 0 episodes: the kept chunk's probe). Returns each member's kept chunk:
    {j: {"w", "start", "best_step", "best_R", "best_score"}} (measured: also "probe_R" and "R_std")."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    parallel = jobs > 1 and len(todo) > 1
    args = [(env, member, seed, key, out_dir, t, measure, parallel) for t in todo]
    if not parallel:
        return dict(_member(a) for a in args)
    context = mp.get_context("spawn")
    with ProcessPoolExecutor(jobs, mp_context=context, initializer=worker_init, initargs=(os.getpid(),)) as pool:
        done = [pool.submit(_member, a) for a in args]
        bar = tqdm(as_completed(done), total=len(done), desc=f"PPO population ({jobs} at a time)", unit="member")
        return dict(f.result() for f in bar)
