"""The online behaviour policy of the expert recipe: morl-baselines' CAPQL, an ARS population, or PPO.

``learner="capql"``: CAPQL (Lu et al., ICLR 2023) is a preference-conditioned
SAC; it is trained here on the PEDA-objective environment in chunks of
``chunk`` environment steps, and after every chunk the whole agent (networks,
optimisers, replay buffer, step count) is saved, so a killed run resumes from
its last chunk. The final policy is exported as a plain torch MLP
(:class:`BehaviourPolicy`).

``learner="ars"``: a population of linear policies, one per preference of an
evenly spaced grid, each trained by sb3-contrib's Augmented Random Search
(Mania et al., 2018) on the scalarised reward ω·r (MO-Gymnasium's
``LinearReward``); acting at ω uses the population's policy whose return is
best for ω (:class:`PopulationPolicy`), the way a policy set (PGMORL's, for
instance) covers the front.
CAPQL does not learn to swim in MO-Swimmer within 100k steps here (SAC needs
~1M), while ARS's linear policies do within a few hundred thousand, which is
why Swimmer's recipe uses it. Each finished grid policy is saved, so a killed
run resumes from the last one.

``learner="ppo"``: one preference-conditioned stochastic policy trained by
stable-baselines3's PPO: ω ~ Uniform(simplex) is drawn at every reset and
appended to the observation, the reward is ω·r (:class:`PreferenceConditioned`).
PPO's cheap updates let it run ~30x more environment steps per CPU-second than
SAC here (~1000 vs ~34 steps/s on one core for Ant, probes and checkpoints
included), which is what a walking Ant needs. Training-time episodes end when the body is unhealthy (MuJoCo's
``is_healthy``: the Ant's torso leaves z ∈ [0.2, 1]), the usual shaping for
Ant; the dataset and every evaluation use the PEDA environment unchanged.
Every ``chunk`` steps the agent and its normalisation statistics are saved
and the policy is probed; the best chunk is exported (:class:`GaussianPolicy`).

Using a behaviour policy needs only torch; training needs the ``experts``
extra (``pip install .[experts]``: morl-baselines, sb3-contrib, stable-baselines3).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
import torch.nn as nn
from tqdm import tqdm

from . import artifacts, envs, sampling
from .seeding import seed_everything


@dataclass
class BehaviourConfig:
    """Behaviour-policy settings for one environment (CAPQL, or an ARS population)."""

    env: str = "halfcheetah"
    """Short name or gymnasium id."""
    learner: str = "capql"
    """'capql' (one preference-conditioned SAC), 'ars' (one linear ARS policy per grid preference) or
    'ppo' (one preference-conditioned PPO policy)."""
    steps: int = 100_000
    """Environment steps of online training, all of the population's policies together (shipped: DEFAULT_STEPS)."""
    gamma: float = 0.99
    """Discount of CAPQL and PPO (Swimmer needs a long horizon: 0.9999)."""
    alpha: float = 0.2
    """SAC's entropy coefficient, relative to the reward scale (Swimmer's rewards are ~10x smaller)."""
    net_arch: tuple[int, ...] = (256, 256)
    """Hidden layers of the actor and the critics (CAPQL, PPO)."""
    learning_starts: int = 1000
    """Random-action steps before the first update."""
    batch_size: int = 128
    """Replay minibatch."""
    chunk: int | None = None
    """Environment steps between checkpoints; None: the learner's (LEARNER_CHUNK: CAPQL and ARS 10 000,
    PPO 204 800). PPO rounds it up to whole rollouts of ppo_n_envs x ppo_n_steps."""
    seed: int = 0
    """Seed of networks, environment and preference sampling."""
    grid: int = 11
    """ARS: policies in the population, at ω1 = 0, 1/(grid-1), ..., 1 (two objectives)."""
    ars_n_delta: int = 1
    """ARS: random directions per update (the ARS paper's Swimmer setting: 1)."""
    ars_delta_std: float = 0.01
    """ARS: standard deviation ν of the parameter perturbations."""
    ars_learning_rate: float = 0.02
    """ARS: step size α."""
    ars_action_noise: float = 0.1
    """ARS: standard deviation of the Gaussian action noise of the stochastic (dataset-collecting) policy."""
    ppo_n_envs: int = 8
    """PPO: environments stepped together."""
    ppo_n_steps: int = 256
    """PPO: steps per environment per rollout (a rollout is ppo_n_envs x ppo_n_steps transitions)."""
    ppo_batch_size: int = 512
    """PPO: minibatch of each gradient step."""
    ppo_epochs: int = 10
    """PPO: passes over each rollout."""
    ppo_learning_rate: float = 3e-4
    """PPO: Adam step size."""
    ppo_gae_lambda: float = 0.95
    """PPO: λ of generalised advantage estimation."""
    ppo_log_std_init: float = -1.0
    """PPO: initial log standard deviation of the Gaussian policy."""
    ppo_terminate_unhealthy: bool = True
    """PPO: end training episodes when the body is unhealthy (environments with ``is_healthy``: Ant)."""
    ppo_curriculum: float = 0.0
    """PPO: a preference curriculum from the centre of the simplex outwards: over this fraction of the budget the
    concentration of ω ~ Dirichlet(c, ..., c) falls geometrically, chunk by chunk, from
    ``ppo_curriculum_concentration`` to 1 (uniform), so gaits are learnt where both objectives count before
    the policy meets the preferences where standing still is a local optimum (HalfCheetah at w1 <= 0.3).
    0: uniform from the start."""
    ppo_curriculum_concentration: float = 20.0
    """PPO: the Dirichlet concentration c at the start of the curriculum (20: w1 within 0.5 ± 0.08 for 2 objectives)."""

    def __post_init__(self):
        if self.learner not in LEARNERS:
            raise ValueError(f"unknown behaviour learner {self.learner!r}; expected one of {LEARNERS}")
        if self.chunk is None:
            self.chunk = LEARNER_CHUNK[self.learner]

    def key(self) -> dict:
        """The settings that define the run: those of its learner only (a CAPQL run's key predates the ARS fields)."""
        d = {**asdict(self), "net_arch": list(self.net_arch), "body": envs.body(self.env)}
        if self.learner == "capql":
            return {k: v for k, v in d.items() if k not in ARS_FIELDS + PPO_FIELDS and k != "learner"}
        if self.learner == "ars":
            return {k: v for k, v in d.items() if k not in CAPQL_FIELDS + PPO_FIELDS}
        d = {k: v for k, v in d.items() if k not in ARS_FIELDS + ("alpha", "learning_starts", "batch_size")}
        if not self.ppo_curriculum:  # runs without a curriculum keep the keys they had before it existed
            d = {k: v for k, v in d.items() if k not in CURRICULUM_FIELDS}
        return d

    def concentration(self, step: int) -> float:
        """The Dirichlet concentration of the preference curriculum at training step ``step`` (1: uniform)."""
        if not self.ppo_curriculum:
            return 1.0
        frac = min(1.0, step / (self.ppo_curriculum * self.steps))
        return float(self.ppo_curriculum_concentration ** (1.0 - frac))


LEARNERS = ("capql", "ars", "ppo")
ARS_FIELDS = ("grid", "ars_n_delta", "ars_delta_std", "ars_learning_rate", "ars_action_noise")
PPO_FIELDS = ("ppo_n_envs", "ppo_n_steps", "ppo_batch_size", "ppo_epochs", "ppo_learning_rate", "ppo_gae_lambda",
              "ppo_log_std_init", "ppo_terminate_unhealthy", "ppo_curriculum", "ppo_curriculum_concentration")  # fmt: skip
CURRICULUM_FIELDS = ("ppo_curriculum", "ppo_curriculum_concentration")
CAPQL_FIELDS = ("gamma", "alpha", "net_arch", "learning_starts", "batch_size")


#: a gamma per paper environment (SPEC / TOOLCHAIN: Swimmer stalls with 0.99)
DEFAULT_GAMMA = {"halfcheetah": 0.99, "ant": 0.99, "swimmer": 0.9999}
#: an entropy coefficient per paper environment (SAC's 0.2). Swimmer's rewards are ~10x smaller than
#: HalfCheetah's, so 0.02 was tried there as well: neither swam faster than ~0.07 per step within 50-60k steps
DEFAULT_ALPHA = {"halfcheetah": 0.2, "ant": 0.2, "swimmer": 0.2}
#: the learner of each shipped expert's behaviour policy (CAPQL does not learn to swim within 100k steps,
#: and its Ant walks at ~1 per step after 100k; PPO's ~35 min of 2M steps walks at ~3)
DEFAULT_LEARNER = {"halfcheetah": "capql", "ant": "ppo", "swimmer": "ars"}
#: the online budget of each shipped expert (Swimmer: 11 ARS policies x 200k steps, ~20 min here;
#: Ant: 10 PPO chunks of 204 800 steps, ~35 min here)
DEFAULT_STEPS = {"halfcheetah": 100_000, "ant": 2_048_000, "swimmer": 2_200_000}
#: the budget of a learner that is not the environment's default one
LEARNER_STEPS = {"capql": 100_000, "ars": 2_200_000, "ppo": 2_048_000}
#: environment steps between checkpoints of each learner (PPO's: ~3 min here)
LEARNER_CHUNK = {"capql": 10_000, "ars": 10_000, "ppo": 204_800}


def _mlp(d: int, net_arch, activation) -> tuple[nn.Sequential, int]:
    """Linear + activation per hidden layer of ``net_arch`` (the layout of stable-baselines3's networks), and its output width."""
    layers = []
    for h in net_arch:
        layers += [nn.Linear(d, h), activation()]
        d = h
    return nn.Sequential(*layers), d


class BehaviourPolicy(nn.Module):
    """CAPQL's actor rebuilt with torch alone: tanh(mean(obs ⊕ ω)) (deterministic) or a tanh-Gaussian sample."""

    def __init__(self, obs_dim: int, n_obj: int, act_dim: int, net_arch=(256, 256)):
        super().__init__()
        self.latent_pi, d = _mlp(obs_dim + n_obj, net_arch, nn.ReLU)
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

    def checkpoint(self) -> dict:
        return {"model": self.state_dict(), "config": self.dims}

    @classmethod
    def from_checkpoint(cls, ckpt: dict) -> BehaviourPolicy:
        p = cls(**ckpt["config"])
        p.load_state_dict(ckpt["model"])
        return p.eval()


class PopulationPolicy(nn.Module):
    """ARS's population as one preference-conditioned policy: at ω, the linear policy π_j whose return R_j
    is best for ω (j = argmax_j ω·R_j, the population's convex coverage set), a = clip(W_j s) (deterministic),
    plus Gaussian noise of std ``noise`` before clipping (stochastic). A linear policy ignores ω, so R_j
    (one probe episode) is its return at every preference."""

    def __init__(self, obs_dim: int, n_obj: int, act_dim: int, preferences, low, high, noise: float = 0.1):
        super().__init__()
        self.register_buffer("preferences", torch.as_tensor(np.asarray(preferences, np.float32)))
        self.register_buffer("W", torch.zeros(len(self.preferences), act_dim, obs_dim))
        self.register_buffer("returns", torch.zeros(len(self.preferences), n_obj))
        self.register_buffer("low", torch.as_tensor(np.asarray(low, np.float32)))
        self.register_buffer("high", torch.as_tensor(np.asarray(high, np.float32)))
        self.noise = noise
        self.dims = {"kind": "ars", "obs_dim": obs_dim, "n_obj": n_obj, "act_dim": act_dim,
                     "preferences": np.asarray(preferences).tolist(), "low": np.asarray(low).tolist(),
                     "high": np.asarray(high).tolist(), "noise": noise}  # fmt: skip

    def select(self, w: torch.Tensor) -> torch.Tensor:
        """Index j of the population's policy with the best scalarised return ω·R_j, for each row of ω."""
        return (w @ self.returns.T).argmax(1)

    @torch.no_grad()
    def forward(self, obs: np.ndarray, w: np.ndarray, stochastic: bool = False, generator=None) -> np.ndarray:
        obs = torch.as_tensor(obs, dtype=torch.float32)
        w = torch.as_tensor(w, dtype=torch.float32).expand(obs.shape[0], -1)
        a = torch.einsum("bij,bj->bi", self.W[self.select(w)], obs)
        if stochastic:
            a = a + self.noise * torch.randn(a.shape, generator=generator)
        return torch.maximum(torch.minimum(a, self.high), self.low).numpy()

    def checkpoint(self) -> dict:
        return {"model": self.state_dict(), "config": self.dims}

    @classmethod
    def from_checkpoint(cls, ckpt: dict) -> PopulationPolicy:
        cfg = {k: v for k, v in ckpt["config"].items() if k != "kind"}
        p = cls(**cfg)
        p.load_state_dict(ckpt["model"])
        return p.eval()


class GaussianPolicy(nn.Module):
    """PPO's actor rebuilt with torch alone: a = clip(μ(norm(s) ⊕ ω)) (deterministic) or clip(μ + σ ε)
    (stochastic), where norm(s) is the running observation normalisation PPO trained with (clipped to ±10)
    and σ the learned state-independent standard deviation."""

    def __init__(self, obs_dim: int, n_obj: int, act_dim: int, net_arch=(256, 256), low=None, high=None):
        super().__init__()
        self.policy_net, d = _mlp(obs_dim + n_obj, net_arch, nn.Tanh)
        self.action_net = nn.Linear(d, act_dim)
        self.log_std = nn.Parameter(torch.zeros(act_dim))
        self.register_buffer("obs_mean", torch.zeros(obs_dim + n_obj))
        self.register_buffer("obs_var", torch.ones(obs_dim + n_obj))
        low = -np.ones(act_dim) if low is None else np.asarray(low)
        high = np.ones(act_dim) if high is None else np.asarray(high)
        self.register_buffer("low", torch.as_tensor(low, dtype=torch.float32))
        self.register_buffer("high", torch.as_tensor(high, dtype=torch.float32))
        self.dims = {"kind": "ppo", "obs_dim": obs_dim, "n_obj": n_obj, "act_dim": act_dim, "net_arch": list(net_arch),
                     "low": low.tolist(), "high": high.tolist()}  # fmt: skip

    @torch.no_grad()
    def forward(self, obs: np.ndarray, w: np.ndarray, stochastic: bool = False, generator=None) -> np.ndarray:
        obs = torch.as_tensor(obs, dtype=torch.float32)
        x = torch.cat([obs, torch.as_tensor(w, dtype=torch.float32).expand(obs.shape[0], -1)], -1)
        x = ((x - self.obs_mean) / torch.sqrt(self.obs_var + 1e-8)).clamp(-10, 10)
        a = self.action_net(self.policy_net(x))
        if stochastic:
            a = a + self.log_std.exp() * torch.randn(a.shape, generator=generator)
        return torch.maximum(torch.minimum(a, self.high), self.low).numpy()

    def checkpoint(self) -> dict:
        return {"model": self.state_dict(), "config": self.dims}

    @classmethod
    def from_checkpoint(cls, ckpt: dict) -> GaussianPolicy:
        p = cls(**{k: v for k, v in ckpt["config"].items() if k != "kind"})
        p.load_state_dict(ckpt["model"])
        return p.eval()


def load_policy(ckpt: dict) -> BehaviourPolicy | PopulationPolicy | GaussianPolicy:
    """Rebuild a behaviour policy of any learner from its checkpoint."""
    kind = ckpt["config"].get("kind", "capql")
    return {"ars": PopulationPolicy, "ppo": GaussianPolicy}.get(kind, BehaviourPolicy).from_checkpoint(ckpt)


class PreferenceConditioned(gym.Wrapper):
    """A multi-objective environment as the single-objective one PPO trains on: at every reset a preference
    ω ~ Uniform(simplex) is drawn (seeded); the observation is s ⊕ ω and the reward ω·r. With
    ``terminate_unhealthy``, an episode also ends when the body is unhealthy (``unwrapped.is_healthy``),
    for training only."""

    def __init__(self, env: gym.Env, seed: int = 0, terminate_unhealthy: bool = True):
        super().__init__(env)
        self.n_obj = env.unwrapped.reward_space.shape[0]
        space = env.observation_space
        lo, hi = np.zeros(self.n_obj, space.dtype), np.ones(self.n_obj, space.dtype)
        self.observation_space = gym.spaces.Box(np.concatenate([space.low, lo]), np.concatenate([space.high, hi]))
        self.rng = np.random.default_rng(seed)
        self.terminate_unhealthy = terminate_unhealthy and hasattr(env.unwrapped, "is_healthy")
        self.concentration = 1.0  # of the Dirichlet ω is drawn from (1: uniform; a curriculum lowers it to 1)
        self.w = self.rng.dirichlet(np.ones(self.n_obj)).astype(np.float32)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.w = self.rng.dirichlet(np.full(self.n_obj, self.concentration)).astype(np.float32)
        return np.concatenate([obs, self.w]).astype(np.float32), info

    def step(self, action):
        obs, r, terminated, truncated, info = self.env.step(action)
        if self.terminate_unhealthy and not self.env.unwrapped.is_healthy:
            terminated = True
        return np.concatenate([obs, self.w]).astype(np.float32), float(self.w @ r), terminated, truncated, info


def _agent(cfg: BehaviourConfig):
    try:
        from morl_baselines.multi_policy.capql.capql import CAPQL
    except ImportError as e:  # pragma: no cover - depends on the optional extra
        raise ImportError("training a behaviour policy needs morl-baselines: pip install '.[experts]'") from e
    env = envs.make(cfg.env)
    return CAPQL(
        env, gamma=cfg.gamma, alpha=cfg.alpha, net_arch=list(cfg.net_arch), learning_starts=cfg.learning_starts,
        batch_size=cfg.batch_size, seed=cfg.seed, device="cpu", log=False,
    )  # fmt: skip


#: how the data of CAPQL's updates are collected (stated in the expert's card)
COLLECTOR = "trex: ω ~ Uniform(simplex) held per episode, actions sampled from the SAC policy"
#: what behaviour.json files written before trex had its own collection loop used
LEGACY_COLLECTOR = "morl-baselines CAPQL.train: a new ω per step within 22.5° of the diagonal, mean actions"


#: how PPO's data are collected (stated in the expert's card)
PPO_COLLECTOR = "stable-baselines3 PPO: ω ~ Uniform(simplex) per episode appended to the observation, reward ω·r"
#: how the ARS population is trained (stated in the expert's card)
ARS_COLLECTOR = "sb3-contrib ARS: one linear policy per grid ω on the scalarised reward ω·r; at ω, the policy with the best ω·R"


def learner_label(card: dict) -> str:
    """Short name of the learner of an expert card's behaviour policy (cards before the ARS learner: CAPQL)."""
    learner = card.get("recipe", {}).get("behaviour", {}).get("learner", "capql")
    return {"capql": "CAPQL", "ars": "ARS population", "ppo": "PPO"}[learner]


def collector(meta: dict) -> str:
    """How the behaviour policy logged in ``meta`` (a behaviour.json) collected its data: only trex's loop probes."""
    learner = meta.get("config", {}).get("learner")
    if learner in ("ars", "ppo"):
        return {"ars": ARS_COLLECTOR, "ppo": PPO_COLLECTOR}[learner]
    return COLLECTOR if any("probe_R" in c for c in meta.get("chunks", [])) else LEGACY_COLLECTOR


#: the preferences at which every chunk's probe rolls the policy out (the paper's three)
PROBE_PREFERENCES = ((0.25, 0.75), (0.5, 0.5), (0.75, 0.25))


def _capql_act(agent):
    """CAPQL's deterministic action as an ``act(obs, w) -> actions`` function."""

    def act(obs, w):
        with torch.no_grad():
            return agent.policy.get_action(torch.as_tensor(obs, dtype=torch.float32), torch.as_tensor(w)[None]).numpy()

    return act


def _probe(act, env_id: str, seed: int) -> list[list[float]]:
    """Deterministic returns R of ``act(obs, w) -> actions`` at each probe preference, one episode each
    (seeds apart from training)."""
    T = envs.spec(env_id)["max_steps"]
    return [
        sampling.rollout(sampling.FunctionActor(act), env_id, w, [seed + i], T=T).returns[0].tolist()
        for i, w in enumerate(PROBE_PREFERENCES)
    ]


def _score(returns: list[list[float]]) -> float:
    """Mean scalarised return w·R over the probe preferences."""
    return float(np.mean([np.dot(w, R) for w, R in zip(PROBE_PREFERENCES, returns)]))


def _log_chunk(meta: dict, act, export, env_id: str, seed: int, n: int, t0: float, best_path: Path) -> dict:
    """After a chunk of n steps begun at ``t0``: probe ``act``, log the chunk in ``meta``, and save
    ``export()`` (the policy's checkpoint) in ``best_path`` when its probe is the best so far."""
    probe = _probe(act, env_id, seed=1_000_000 + seed)
    chunk = {"step": meta["step"], "steps_per_s": n / (time.time() - t0), "probe_R": probe, "probe_score": _score(probe)}
    meta["chunks"].append(chunk)
    if chunk["probe_score"] >= max(c.get("probe_score", -np.inf) for c in meta["chunks"]):
        artifacts.save_checkpoint(best_path, {**export().checkpoint(), "step": meta["step"]})
    return chunk


def _export_best(meta: dict, best_path: Path, final: Path, log_path: Path) -> dict:
    """The best chunk's checkpoint becomes the run's ``behaviour.pt``; its step is logged as exported."""
    best = artifacts.load_checkpoint(best_path)
    meta["exported_step"] = int(best.pop("step"))
    artifacts.save_checkpoint(final, best)
    artifacts.save_json(log_path, meta)
    return best


def _run_chunk(agent, cfg: BehaviourConfig, start: int, n: int) -> None:
    """n environment steps of CAPQL from global step ``start``, one preference ω ~ Uniform(simplex) per episode.

    morl-baselines' own ``CAPQL.train`` draws a new ω at every step within 22.5° of the diagonal
    (w1 in [0.29, 0.71] for two objectives), so it never trains at the ends of the front; this loop
    keeps its agent and ``update()`` and changes only how data are collected: ω uniform on the simplex,
    held for an episode, and actions sampled from the tanh-Gaussian policy as in SAC (``CAPQL.train``
    acts with the deterministic mean, which explores only through the random warm-up steps).
    """
    env, n_obj = agent.env, agent.reward_dim
    rng = np.random.default_rng([cfg.seed, start])
    obs, _ = env.reset(seed=cfg.seed + start)
    env.action_space.seed(cfg.seed + start)
    w = rng.dirichlet(np.ones(n_obj)).astype(np.float32)
    for _ in range(n):
        agent.global_step += 1
        if agent.global_step < cfg.learning_starts:
            action = env.action_space.sample()
        else:
            with torch.no_grad():  # SAC's stochastic action (morl-baselines collects with the mean action)
                action = agent.policy.sample(torch.as_tensor(obs, dtype=torch.float32)[None], torch.as_tensor(w)[None])[0]
            action = action[0].numpy()
        next_obs, r, terminated, truncated, _ = env.step(action)
        agent.replay_buffer.push(obs, action, w, r, next_obs, terminated)
        if agent.global_step >= cfg.learning_starts:
            agent.update()
        if terminated or truncated:
            obs, _ = env.reset()
            w = rng.dirichlet(np.ones(n_obj)).astype(np.float32)
        else:
            obs = next_obs


def _export(agent, cfg: BehaviourConfig) -> BehaviourPolicy:
    spec = envs.spec(cfg.env)
    policy = BehaviourPolicy(spec["obs_dim"], spec["n_obj"], spec["act_dim"], cfg.net_arch)
    policy.load_state_dict({k: v for k, v in agent.policy.state_dict().items() if not k.startswith("action_")})
    return policy.eval()


def train_behaviour(cfg: BehaviourConfig, out_dir: Path) -> BehaviourPolicy | PopulationPolicy | GaussianPolicy:
    """Train (or resume) the behaviour policy of ``cfg.learner`` in ``out_dir``."""
    train = {"capql": _train_capql, "ars": _train_ars, "ppo": _train_ppo}[cfg.learner]
    return train(cfg, Path(out_dir))


def _train_capql(cfg: BehaviourConfig, out_dir: Path) -> BehaviourPolicy:
    """Train (or resume) CAPQL; writes ``out_dir/capql_resume.tar`` every chunk and ``behaviour.pt`` at the end.

    After every chunk the policy is probed at the paper's three preferences (``PROBE_PREFERENCES``,
    one deterministic episode each) and the chunk with the best mean w·R is kept in ``behaviour_best.pt``;
    CAPQL on short budgets can collapse to a standing-still policy late in training, and the exported
    behaviour policy is that best chunk. A resumed run must have the same settings, except that its
    budget ``steps`` may be larger (train on) or smaller down to the step already reached (stop there).
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    final, resume, log_path = out_dir / "behaviour.pt", out_dir / "capql_resume.tar", out_dir / "behaviour.json"
    best_path = out_dir / "behaviour_best.pt"
    meta = {"config": cfg.key(), "step": 0, "wall_s": 0.0, "chunks": []}
    if final.exists() and log_path.exists():
        done = artifacts.load_json(log_path)
        if done["config"] == meta["config"] and done["step"] == cfg.steps:
            return BehaviourPolicy.from_checkpoint(artifacts.load_checkpoint(final))
    seed_everything(cfg.seed)
    agent = _agent(cfg)
    if resume.exists():
        old = artifacts.load_json(log_path)
        budget_free = [{k: v for k, v in c.items() if k != "steps"} for c in (old["config"], meta["config"])]
        same = budget_free[0] == budget_free[1]
        if not same or old["step"] > cfg.steps:
            raise ValueError(
                f"resume checkpoint {resume} was written with {old['config']} (at step {old['step']}); this run asks for "
                f"{meta['config']} (only a budget 'steps' >= the step reached may differ)"
            )
        old["config"] = meta["config"]
        agent.load(str(resume), load_replay_buffer=True)
        meta = old
        agent.global_step = meta["step"]
        seed_everything(cfg.seed + meta["step"])
    env_id = envs.resolve(cfg.env)
    bar = tqdm(total=cfg.steps, initial=meta["step"], desc=f"CAPQL {env_id}", unit="step")
    while meta["step"] < cfg.steps:
        n = min(cfg.chunk, cfg.steps - meta["step"])
        t0 = time.time()
        _run_chunk(agent, cfg, meta["step"], n)
        meta["step"] += n
        meta["wall_s"] += time.time() - t0
        chunk = _log_chunk(meta, _capql_act(agent), lambda: _export(agent, cfg), env_id, cfg.seed, n, t0, best_path)
        tmp = out_dir / ".capql_resume.tmp.tar"
        agent.save(save_dir=str(out_dir), filename=tmp.stem, save_replay_buffer=True)
        tmp.replace(resume)
        artifacts.save_json(log_path, meta)
        bar.update(n)
        bar.set_postfix(score=f"{chunk['probe_score']:.0f}")
    bar.close()
    return BehaviourPolicy.from_checkpoint(_export_best(meta, best_path, final, log_path))


def _ars_grid(cfg: BehaviourConfig) -> np.ndarray:
    if cfg.grid < 2:
        raise ValueError(f"grid must be >= 2 preferences, got {cfg.grid}")
    return sampling.simplex_grid(cfg.grid, envs.spec(cfg.env)["n_obj"])


def _train_ars(cfg: BehaviourConfig, out_dir: Path) -> PopulationPolicy:
    """Train (or resume) one linear ARS policy per grid preference ω_j on ω_j·r; writes ``behaviour.pt``.

    Each policy gets ``steps // grid`` environment steps, in chunks of ``chunk``; after every chunk
    (and before the first, at ARS's zero initial policy) it is rolled out once, deterministically, at
    ω_j, and the parameters with the best ω_j·R are kept (ARS with one direction is noisy; the same
    guard as CAPQL's best chunk). A finished policy is saved in ``policy_<j>.pt``, so a killed run
    resumes at the next one. The card's probes are the population's returns at the paper's preferences.
    """
    try:
        from mo_gymnasium.wrappers import LinearReward
        from sb3_contrib import ARS
    except ImportError as e:  # pragma: no cover - depends on the optional extra
        raise ImportError("training an ARS behaviour policy needs sb3-contrib: pip install '.[experts]'") from e
    out_dir.mkdir(parents=True, exist_ok=True)
    final, log_path = out_dir / "behaviour.pt", out_dir / "behaviour.json"
    meta = {"config": cfg.key(), "step": 0, "wall_s": 0.0, "policies": [], "chunks": []}
    if log_path.exists():
        old = artifacts.load_json(log_path)
        if old["config"] != meta["config"]:
            raise ValueError(f"{out_dir} holds an ARS run with {old['config']}; this run asks for {meta['config']}")
        if final.exists():
            return PopulationPolicy.from_checkpoint(artifacts.load_checkpoint(final))
        meta = old
    env_id, spec, grid = envs.resolve(cfg.env), envs.spec(cfg.env), _ars_grid(cfg)
    space = envs.make(cfg.env).action_space
    population = PopulationPolicy(spec["obs_dim"], 2, spec["act_dim"], grid, space.low, space.high, cfg.ars_action_noise)
    per_policy = cfg.steps // cfg.grid
    probe_seed = 1_000_000 + cfg.seed
    bar = tqdm(total=per_policy * cfg.grid, initial=meta["step"], desc=f"ARS {env_id}", unit="step")
    for j, w in enumerate(grid):
        path = out_dir / f"policy_{j:02d}.pt"
        if j < len(meta["policies"]) and path.exists():
            population.W[j] = artifacts.load_checkpoint(path)["model"]["W"]
            population.returns[j] = torch.as_tensor(meta["policies"][j]["best_R"])
            continue
        t0 = time.time()
        seed_everything(cfg.seed + j)
        env = LinearReward(envs.make(cfg.env), weight=w.astype(np.float64))
        model = ARS(
            "LinearPolicy", env, n_delta=cfg.ars_n_delta, learning_rate=cfg.ars_learning_rate,
            delta_std=cfg.ars_delta_std, seed=cfg.seed + j,
        )  # fmt: skip
        net = model.policy.action_net[0]

        def act(obs, _w, net=net):
            with torch.no_grad():
                return np.clip(net(torch.as_tensor(obs, dtype=torch.float32)).numpy(), space.low, space.high)

        def probe():
            R = sampling.rollout(sampling.FunctionActor(act), env_id, w, [probe_seed + j], T=spec["max_steps"]).returns[0]
            return float(w @ R), R.tolist()

        best_score, best_R = initial = probe()
        best_W, best_step, done = net.weight.detach().clone(), 0, 0
        while done < per_policy:
            n = min(cfg.chunk, per_policy - done)
            model.learn(n, reset_num_timesteps=False)
            done += n
            score, R = probe()
            if score > best_score:
                best_score, best_R, best_W, best_step = score, R, net.weight.detach().clone(), done
            bar.update(n)
            bar.set_postfix(w1=f"{w[0]:.2f}", score=f"{best_score:.1f}")
        population.W[j], population.returns[j] = best_W, torch.as_tensor(best_R)
        artifacts.save_checkpoint(path, {"model": {"W": best_W}, "config": {"w": w.tolist(), "score": best_score}})
        meta["step"] += per_policy
        meta["wall_s"] += time.time() - t0
        meta["policies"].append({
            "w": w.tolist(), "best_step": best_step, "best_R": best_R, "best_score": best_score, "initial_score": initial[0],
        })  # fmt: skip
        artifacts.save_json(log_path, meta)
    bar.close()
    probe = _probe(population, env_id, seed=probe_seed)
    meta["chunks"] = [{"step": meta["step"], "probe_R": probe, "probe_score": _score(probe)}]
    meta["exported_step"] = meta["step"]
    artifacts.save_checkpoint(final, population.checkpoint())
    artifacts.save_json(log_path, meta)
    return population.eval()


def _ppo_export(model, norm, cfg: BehaviourConfig) -> GaussianPolicy:
    spec, space = envs.spec(cfg.env), envs.make(cfg.env).action_space
    policy = GaussianPolicy(spec["obs_dim"], spec["n_obj"], spec["act_dim"], cfg.net_arch, space.low, space.high)
    sd = model.policy.state_dict()
    policy.policy_net.load_state_dict({k[len("mlp_extractor.policy_net."):]: v for k, v in sd.items()
                                       if k.startswith("mlp_extractor.policy_net.")})  # fmt: skip
    policy.action_net.load_state_dict({k[len("action_net.") :]: v for k, v in sd.items() if k.startswith("action_net.")})
    policy.log_std.data.copy_(sd["log_std"])
    policy.obs_mean.copy_(torch.as_tensor(norm.obs_rms.mean))
    policy.obs_var.copy_(torch.as_tensor(norm.obs_rms.var))
    return policy.eval()


def _save_norm(path: Path, norm) -> None:
    stats = {f"{name}_{k}": np.asarray(getattr(getattr(norm, f"{name}_rms"), k))
             for name in ("obs", "ret") for k in ("mean", "var", "count")}  # fmt: skip
    artifacts.atomic_write(path, lambda f: np.savez(f, **stats))


def _load_norm(path: Path, norm) -> None:
    with np.load(path, allow_pickle=False) as f:
        z = dict(f)
    norm.obs_rms.mean, norm.obs_rms.var, norm.obs_rms.count = z["obs_mean"], z["obs_var"], float(z["obs_count"])
    norm.ret_rms.mean, norm.ret_rms.var, norm.ret_rms.count = z["ret_mean"], z["ret_var"], float(z["ret_count"])


def _train_ppo(cfg: BehaviourConfig, out_dir: Path) -> GaussianPolicy:
    """Train (or resume) one preference-conditioned PPO policy; writes ``ppo_resume.zip`` (+ its observation
    and return normalisation in ``ppo_norm.npz``) every chunk and ``behaviour.pt`` at the end.

    The agent sees s ⊕ ω with ω ~ Uniform(simplex) per episode and is rewarded ω·r
    (:class:`PreferenceConditioned`), over ``ppo_n_envs`` environments with observations and rewards
    normalised by stable-baselines3's ``VecNormalize``. After every chunk the deterministic policy is probed
    at the paper's three preferences on the PEDA environment and the best chunk is kept, as for CAPQL.
    A resumed run must have the same settings except for a budget ``steps`` >= the step reached.
    """
    try:
        from stable_baselines3 import PPO
        from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize
    except ImportError as e:  # pragma: no cover - depends on the optional extra
        raise ImportError("training a PPO behaviour policy needs stable-baselines3: pip install '.[experts]'") from e
    out_dir.mkdir(parents=True, exist_ok=True)
    final, resume, norm_path = out_dir / "behaviour.pt", out_dir / "ppo_resume.zip", out_dir / "ppo_norm.npz"
    log_path, best_path = out_dir / "behaviour.json", out_dir / "behaviour_best.pt"
    meta = {"config": cfg.key(), "step": 0, "wall_s": 0.0, "chunks": []}
    if log_path.exists():
        old = artifacts.load_json(log_path)
        budget_free = [{k: v for k, v in c.items() if k != "steps"} for c in (old["config"], meta["config"])]
        if budget_free[0] != budget_free[1] or old["step"] > cfg.steps:
            raise ValueError(
                f"{out_dir} holds a PPO run with {old['config']} (at step {old['step']}); this run asks for "
                f"{meta['config']} (only a budget 'steps' >= the step reached may differ)"
            )
        if final.exists() and old["step"] == cfg.steps:
            return GaussianPolicy.from_checkpoint(artifacts.load_checkpoint(final))
        if resume.exists():
            meta = {**old, "config": meta["config"]}
    seed_everything(cfg.seed + meta["step"])
    make = [
        lambda i=i: PreferenceConditioned(envs.make(cfg.env), [cfg.seed, meta["step"], i], cfg.ppo_terminate_unhealthy)
        for i in range(cfg.ppo_n_envs)
    ]  # fmt: skip
    norm = VecNormalize(DummyVecEnv(make), gamma=cfg.gamma)
    norm.seed(cfg.seed + meta["step"])
    kwargs = dict(
        n_steps=cfg.ppo_n_steps, batch_size=cfg.ppo_batch_size, n_epochs=cfg.ppo_epochs, learning_rate=cfg.ppo_learning_rate,
        gamma=cfg.gamma, gae_lambda=cfg.ppo_gae_lambda, seed=cfg.seed + meta["step"], device="cpu",
        policy_kwargs={"net_arch": list(cfg.net_arch), "log_std_init": cfg.ppo_log_std_init},
    )  # fmt: skip
    if meta["step"]:
        _load_norm(norm_path, norm)
        model = PPO.load(str(resume), env=norm, **{k: v for k, v in kwargs.items() if k not in ("policy_kwargs",)})
    else:
        model = PPO("MlpPolicy", norm, **kwargs)
    rollout = cfg.ppo_n_envs * cfg.ppo_n_steps
    chunk = -(-cfg.chunk // rollout) * rollout
    env_id = envs.resolve(cfg.env)
    bar = tqdm(total=cfg.steps, initial=meta["step"], desc=f"PPO {env_id}", unit="step")
    while meta["step"] < cfg.steps:
        n = min(chunk, cfg.steps - meta["step"])
        t0 = time.time()
        for e in norm.venv.envs:
            e.concentration = cfg.concentration(meta["step"])
        model.learn(n, reset_num_timesteps=False)
        meta["step"] += n
        meta["wall_s"] += time.time() - t0
        policy = _ppo_export(model, norm, cfg)
        chunk_log = _log_chunk(meta, policy, lambda: policy, env_id, cfg.seed, n, t0, best_path)
        _save_norm(norm_path, norm)
        tmp = out_dir / ".ppo_resume.tmp.zip"
        model.save(str(tmp))
        tmp.replace(resume)
        artifacts.save_json(log_path, meta)
        bar.update(n)
        bar.set_postfix(score=f"{chunk_log['probe_score']:.0f}")
    bar.close()
    return GaussianPolicy.from_checkpoint(_export_best(meta, best_path, final, log_path))
