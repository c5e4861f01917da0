"""CAPQL (Lu et al., ICLR 2023): one preference-conditioned SAC, morl-baselines' agent with trex's data collection.

The agent is trained on the PEDA-objective environment in chunks of ``chunk`` environment steps; after every
chunk the whole agent (networks, optimisers, replay buffer, step count) is saved, so a killed run resumes from
its last chunk, and the policy is probed (:mod:`.common`). The best chunk's actor is exported as a plain torch
MLP (:class:`CAPQLPolicy`).

Where we deviate from morl-baselines: its ``CAPQL.train`` draws a new ω at every step within 22.5° of the
diagonal (w1 in [0.29, 0.71] for two objectives), so it never trains at the ends of the front, and acts with the
deterministic mean; :func:`_run_chunk` keeps its agent and ``update()`` and changes only how data are collected:
ω uniform on the simplex, held for an episode, actions sampled from the tanh-Gaussian policy as in SAC.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn
from tqdm import tqdm

from .. import artifacts, checks, envs
from ..seeding import derive, generator, seed_everything
from .common import ExportedPolicy, export_best, log_chunk, mlp, run_log

#: how the data of CAPQL's updates are collected (stated in the expert's card)
COLLECTOR = "trex: ω ~ Uniform(simplex) held per episode, actions sampled from the SAC policy"
#: what behaviour.json files written before trex had its own collection loop used
LEGACY_COLLECTOR = "morl-baselines CAPQL.train: a new ω per step within 22.5° of the diagonal, mean actions"


@dataclass
class CAPQLConfig:
    """CAPQL's settings (morl-baselines' names)."""

    steps: int = 100_000
    """Environment steps of online training."""
    chunk: int = 10_000
    """Environment steps between checkpoints and probes."""
    gamma: float = 0.99
    """Discount."""
    alpha: float = 0.2
    """SAC's entropy coefficient, relative to the reward scale."""
    net_arch: tuple[int, ...] = (256, 256)
    """Hidden layers of the actor and the critics."""
    learning_starts: int = 1000
    """Random-action steps before the first update."""
    batch_size: int = 128
    """Replay minibatch."""

    def check(self, prefix: str = "behaviour.capql.") -> None:
        """Every setting in its range (:mod:`trex_core.checks`), named ``prefix + field``."""
        checks.fields(
            self,
            prefix,
            steps=checks.at_least(1),
            chunk=checks.at_least(1),
            gamma=checks.within(0, 1),
            alpha=checks.at_least(0),
            learning_starts=checks.at_least(0),
            batch_size=checks.at_least(1),
        )
        checks.layers(self.net_arch, prefix + "net_arch")


class CAPQLPolicy(ExportedPolicy):
    """CAPQL's actor rebuilt with torch alone: tanh(mean(obs ⊕ ω)) (deterministic) or a tanh-Gaussian sample."""

    def __init__(self, obs_dim: int, n_obj: int, act_dim: int, net_arch=(256, 256)):
        super().__init__()
        self.latent_pi, d = mlp(obs_dim + n_obj, net_arch, nn.ReLU)
        self.mean = nn.Linear(d, act_dim)
        self.log_std_linear = nn.Linear(d, act_dim)
        self.dims = {"obs_dim": obs_dim, "n_obj": n_obj, "act_dim": act_dim, "net_arch": list(net_arch)}

    @torch.no_grad()
    def forward(self, obs: np.ndarray, w: np.ndarray, stochastic: bool = False, generator=None) -> np.ndarray:
        obs = torch.as_tensor(obs, dtype=torch.float32)
        w = torch.as_tensor(w, dtype=torch.float32).expand(obs.shape[0], -1)
        h = self.latent_pi(torch.cat([obs, w], -1))
        mean = self.mean(h)
        if stochastic:
            std = self.log_std_linear(h).clamp(-20, 2).exp()
            mean = mean + std * torch.randn(mean.shape, generator=generator)
        return torch.tanh(mean).numpy()


def train(env: str, s: CAPQLConfig, seed: int, key: dict, out_dir: Path) -> CAPQLPolicy:
    """Train (or resume) CAPQL in ``out_dir``: ``capql_resume.tar`` every chunk, ``behaviour.pt`` at the end.

    ``out_dir`` is the run's stage (:func:`trex_core.behaviour.train`): a larger budget ``steps`` trains on from
    the last chunk."""
    out_dir.mkdir(parents=True, exist_ok=True)
    final, resume, log_path = out_dir / "behaviour.pt", out_dir / "capql_resume.tar", out_dir / "behaviour.json"
    best_path = out_dir / "behaviour_best.pt"
    meta = run_log(log_path, key, s.steps)  # written after the resume file: a logged step has it
    if final.exists() and meta["step"] == s.steps:
        return CAPQLPolicy.from_checkpoint(artifacts.load_checkpoint(final))
    seed_everything(seed)
    agent = _agent(env, s, seed)
    if meta["step"]:
        agent.load(str(resume), load_replay_buffer=True)
        agent.global_step = meta["step"]
        seed_everything(derive("resumed", seed, meta["step"]))
    env_id = envs.resolve(env)
    bar = tqdm(total=s.steps, initial=meta["step"], desc=f"CAPQL {env_id}", unit="step")
    while meta["step"] < s.steps:
        n = min(s.chunk, s.steps - meta["step"])
        t0 = time.time()
        _run_chunk(agent, s, seed, meta["step"], n)
        meta["step"] += n
        meta["wall_s"] += time.time() - t0
        chunk = log_chunk(meta, _act(agent), lambda: _export(agent, env, s), env_id, seed, n, t0, best_path)
        tmp = out_dir / ".capql_resume.tmp.tar"
        agent.save(save_dir=str(out_dir), filename=tmp.stem, save_replay_buffer=True)
        tmp.replace(resume)
        artifacts.save_json(log_path, meta)
        bar.update(n)
        bar.set_postfix(score=f"{chunk['probe_score']:.0f}")
    bar.close()
    return CAPQLPolicy.from_checkpoint(export_best(meta, best_path, final, log_path))


def _agent(env: str, s: CAPQLConfig, seed: int):
    try:
        from morl_baselines.multi_policy.capql.capql import CAPQL
    except ImportError as e:  # pragma: no cover - depends on the optional extra
        raise ImportError("training a behaviour policy needs morl-baselines: pip install '.[experts]'") from e
    return CAPQL(
        envs.make(env),
        gamma=s.gamma,
        alpha=s.alpha,
        net_arch=list(s.net_arch),
        learning_starts=s.learning_starts,
        batch_size=s.batch_size,
        seed=seed,
        device="cpu",
        log=False,
    )


def _act(agent):
    """CAPQL's deterministic action as an ``act(obs, w) -> actions`` function."""

    def act(obs, w):
        with torch.no_grad():
            return agent.policy.get_action(torch.as_tensor(obs, dtype=torch.float32), torch.as_tensor(w)[None]).numpy()

    return act


def _run_chunk(agent, s: CAPQLConfig, seed: int, start: int, n: int) -> None:
    """n environment steps of CAPQL from global step ``start``, one preference ω ~ Uniform(simplex) per episode,
    actions sampled from the policy (see the module docstring)."""
    env, n_obj = agent.env, agent.reward_dim
    rng = generator("resumed", seed, start)
    obs, _ = env.reset(seed=derive("resumed", seed, start))
    env.action_space.seed(derive("resumed", seed, start))
    w = rng.dirichlet(np.ones(n_obj)).astype(np.float32)
    for _ in range(n):
        agent.global_step += 1
        if agent.global_step < s.learning_starts:
            action = env.action_space.sample()
        else:
            with torch.no_grad():
                action = agent.policy.sample(torch.as_tensor(obs, dtype=torch.float32)[None], torch.as_tensor(w)[None])[
                    0
                ]
            action = action[0].numpy()
        next_obs, r, terminated, truncated, _ = env.step(action)
        agent.replay_buffer.push(obs, action, w, r, next_obs, terminated)
        if agent.global_step >= s.learning_starts:
            agent.update()
        if terminated or truncated:
            obs, _ = env.reset()
            w = rng.dirichlet(np.ones(n_obj)).astype(np.float32)
        else:
            obs = next_obs


def _export(agent, env: str, s: CAPQLConfig) -> CAPQLPolicy:
    spec = envs.spec(env)
    policy = CAPQLPolicy(spec.obs_dim, spec.n_obj, spec.act_dim, s.net_arch)
    policy.load_state_dict({k: v for k, v in agent.policy.state_dict().items() if not k.startswith("action_")})
    return policy.eval()
