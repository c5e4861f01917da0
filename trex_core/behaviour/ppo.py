"""PPO: one preference-conditioned stochastic policy trained by stable-baselines3's PPO.

ω ~ Dirichlet is drawn at every reset and appended to the observation, the reward is ω·r
(:class:`PreferenceConditioned`), over ``n_envs`` environments with observations and rewards normalised by
stable-baselines3's ``VecNormalize``. PPO's cheap updates let it run many more environment steps per CPU-second
than SAC, which is what a walking Ant needs. Training-time episodes end when the body is unhealthy (MuJoCo's
``is_healthy``: the Ant's torso leaves z ∈ [0.2, 1]), the usual shaping for Ant; the dataset and every
evaluation use the PEDA environment unchanged. Every ``chunk`` steps the agent and its normalisation statistics
are saved and the policy is probed; the best chunk is exported (:class:`GaussianPolicy`).

With ``grid`` set, PPO trains a population instead (:mod:`.population`): one policy per preference ω_j of a
simplex grid.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
import torch.nn as nn
from tqdm import tqdm

from .. import artifacts, checks, envs
from ..seeding import derive, seed_everything
from .common import ExportedPolicy, export_best, log_chunk, mlp, run_log

#: how PPO's data are collected (stated in the expert's card)
COLLECTOR = "stable-baselines3 PPO: ω ~ Uniform(simplex) per episode appended to the observation, reward ω·r"
#: how a population picks the member that acts at ω (:attr:`PPOConfig.choice`)
CHOICES = ("best", "nearest")


@dataclass
class PPOConfig:
    """PPO's settings (stable-baselines3's names) and the preference curriculum."""

    steps: int = 2_048_000
    """Environment steps of online training."""
    chunk: int = 204_800
    """Environment steps between checkpoints and probes (rounded up to whole rollouts of n_envs x n_steps)."""
    gamma: float = 0.99
    """Discount."""
    net_arch: tuple[int, ...] = (256, 256)
    """Hidden layers of the actor and the critic."""
    n_envs: int = 8
    """Environments stepped together."""
    n_steps: int = 256
    """Steps per environment per rollout (a rollout is n_envs x n_steps transitions)."""
    batch_size: int = 512
    """Minibatch of each gradient step."""
    epochs: int = 10
    """Passes over each rollout."""
    learning_rate: float = 3e-4
    """Adam step size."""
    gae_lambda: float = 0.95
    """λ of generalised advantage estimation."""
    log_std_init: float = -1.0
    """Initial log standard deviation of the Gaussian policy."""
    terminate_unhealthy: bool = True
    """End training episodes when the body is unhealthy (environments with ``is_healthy``: Ant)."""
    curriculum: float = 0.0
    """A preference curriculum from the centre of the simplex outwards: over this fraction of the budget the
    concentration of ω ~ Dirichlet(c, ..., c) falls geometrically, chunk by chunk, from
    ``curriculum_concentration`` to 1 (uniform), so gaits are learnt where both objectives count before the
    policy meets the preferences where standing still is a local optimum (HalfCheetah at w1 <= 0.3).
    0: uniform from the start."""
    curriculum_concentration: float = 20.0
    """The Dirichlet concentration c at the start of the curriculum (20: w1 within 0.5 ± 0.08 for 2 objectives)."""
    curriculum_centre: tuple[float, ...] | None = None
    """Where the curriculum starts: the mean preference m of its first Dirichlet, one positive weight per objective
    (None: the simplex's centre). Each α_i = (c n m_i)^(1 - f) falls to 1 as the curriculum's fraction f of its
    budget passes. A corner first lets a gait be learnt where it pays before the policy meets the preferences
    where it does not (tried on the Hopper: the policy then hopped at every preference; its recipe is a
    population, :attr:`grid`)."""
    grid: int = 0
    """0: one preference-conditioned policy. n >= 2: a population (:class:`PPOPopulation`), one policy per
    preference ω_j of the simplex grid with n points along each edge (:func:`trex_core.sampling.simplex_grid`),
    each trained at its ω_j alone for ``steps`` // (the grid's size) steps, probed and kept at its ω_j; the
    curriculum does not apply."""
    warm_start: bool = False
    """With ``grid``: the members at the simplex's corners train first, from scratch; every other member then
    starts from the last chunk (weights and normalisation) of the corner member whose kept return is best for its
    ω_j (argmax ω_j·R_i, with :attr:`payoff_scale` on the common scale), as PGMORL improves a policy of its set
    towards a new preference. Starting from a corner only, the members after the corners do not depend on each
    other, so they train ``jobs`` at a time. Tried on mo-hopper-v5 without a common scale (each member then started
    from the best finished member, corners and others): its members at (0, 0.5, 0.5) and (0.5, 0.5, 0) stood still
    from scratch; started from the jumping and running members they jumped and ran, and the member at
    (0.5, 0.5, 0) came to score best at most preferences, so the expert built on it ran at nearly every ω: a better
    front that answered ω less. False: every member from scratch."""
    warm_steps: int = field(default=0, metadata=artifacts.ADDED_LATER)
    """With ``warm_start``: environment steps of each member that starts from a corner (0: a corner's budget,
    ``steps`` // the grid's size). A member that starts from a gait fine-tunes it and needs fewer steps."""
    payoff_scale: bool = field(default=False, metadata=artifacts.ADDED_LATER)
    """With ``warm_start``: put the objectives on one scale first. The corners (each trained on one objective alone,
    where a scale changes nothing) form a payoff table; s_i is the range of R^i over them (ideal minus nadir),
    divided by the mean range, so that a member's reward keeps the size of the corner's it starts from (whose
    return normalisation and critic it inherits: with s the raw ranges, rewards a thousand times smaller than the
    inherited normalisation expected made the members fall at once). Every other member then trains on
    ω_j·(r/s), and the population acts at ω with the member of best ω·(R/s), so ω weighs returns on that common
    scale rather than raw. Why: mo-hopper-v5's jump pays R^2 of about 4000 over
    1000 steps where energy can pay at most 1000, so under raw ω·R the jump wins wherever w2 is not small and R^3
    cannot rise with w3 (grid-4 population from scratch: ρ_3 = 0.40)."""
    member_episodes: int = field(default=0, metadata=artifacts.ADDED_LATER)
    """With ``grid``: after its training, each member's return R_j is measured again on this many deterministic
    episodes of :attr:`member_T` steps at its ω_j (reset seeds "member returns" of the training seed, the same
    for every member), and R_j (their mean) is what the population chooses by, and with :attr:`payoff_scale` what
    the scale and the warm starts are computed from. 0: R_j is the kept chunk's probe, one episode of the body's
    longest episode. Why: on mo-hopper-v5 the common-scale member at (0, 2/3, 1/3) jumped in its one 1000-step
    probe but fell in some of the card's 500-step episodes, and it acted at 20 of the card's 66 preferences:
    R^2's rank correlation with w2 was 0.87 by the probes and 0.53 as measured."""
    member_T: int = field(default=0, metadata=artifacts.ADDED_LATER)
    """Episode length of the :attr:`member_episodes` episodes (0: the body's longest episode); the horizon the
    population will be used at (the expert recipe's dataset: 500)."""
    improve: float = field(default=0.0, metadata=artifacts.ADDED_LATER)
    """With ``warm_start``: after every member has trained, a member j whose own scalarised return
    u_jj = ω_j·(R_j/s) falls short of another member's at ω_j, max_i u_ji, by more than this fraction of
    abs(max_i u_ji) trains once more at ω_j for ``warm_steps``, starting from that member i's last chunk (in
    ``member_<j>_improved``, seed ``derive("improved member", seed, j)``), and replaces member j when its measured
    return then scores better at ω_j; one such pass, as PGMORL moves a policy of its set that another beats towards
    the preference it was meant for. 0: no second pass. Why: on mo-hopper-v5 (grid 5, common scale) the members at
    (0.25, 0.25, 0.5) and (0.5, 0, 0.5) started from the standing corner and stood, although the run-jump member
    scores 21% and 26% better at their own preferences; beside them the other members fall short by at most 5%,
    within their episodes' spread. Under :attr:`choice` "best" a beaten member never acts, so this matters with
    "nearest"."""
    epsilon: float = field(default=0.0, metadata=artifacts.ADDED_LATER)
    """Probability that a training step's action is replaced by a uniformly random one (the cells' ε-greedy
    sampling of D_k, :class:`trex_core.sampling.SampleConfig`), as noise of the environment: the gait learnt
    survives the sampling. Why: on HalfCheetah the fast run learnt without it flips in most of D_k's episodes (the
    experts chapter's table of episodes under the sampling). 0: no noise, as before the option existed."""
    choice: str = field(default="best", metadata=artifacts.ADDED_LATER)
    """With ``grid``: which member acts at ω. "best": the member of best ω·(R_j/s) (the population's convex
    coverage set, as PGMORL's set is used). "nearest": the member trained at the grid preference ω_j nearest to ω
    (Euclidean distance; ties, such as ω halfway between two grid points, go to the lower j), so that the
    trade-off each member learnt is the one it answers. Why: on mo-hopper-v5 (grid 5, common scale) under "best"
    the jump and run-jump members act at every preference with w3 below 0.7, so R^3 does not rise with w3 until the
    population stands (ρ_3 = 0.65 over the card's 66 preferences), while the members' own R^3 rises with their
    w3."""

    def check(self, prefix: str = "behaviour.ppo.") -> None:
        """Every setting in its range (:mod:`trex_core.checks`), named ``prefix + field``, and the population's
        settings only with a population."""
        checks.fields(
            self,
            prefix,
            steps=checks.at_least(1),
            chunk=checks.at_least(1),
            gamma=checks.within(0, 1),
            n_envs=checks.at_least(1),
            n_steps=checks.at_least(1),
            batch_size=checks.at_least(2),
            epochs=checks.at_least(1),
            learning_rate=checks.positive(),
            gae_lambda=checks.within(0, 1),
            log_std_init=checks.Rule(),
            curriculum=checks.within(0, 1),
            curriculum_concentration=checks.positive(),
            grid=checks.at_least(0),
            warm_steps=checks.at_least(0),
            member_episodes=checks.at_least(0),
            member_T=checks.at_least(0),
            improve=checks.within(0, 1, open_hi=True),
            epsilon=checks.within(0, 1),
            choice=checks.one_of(*CHOICES),
        )
        checks.layers(self.net_arch, prefix + "net_arch")
        if self.n_envs * self.n_steps < 2:
            raise ValueError(f"{prefix}n_envs x {prefix}n_steps = 1: expected a rollout of at least 2 transitions")
        if self.grid == 1:
            raise ValueError(f"{prefix}grid=1: expected 0 (one policy) or at least 2 points per edge (a population)")
        if (self.warm_steps or self.payoff_scale or self.improve) and not (self.grid and self.warm_start):
            raise ValueError(
                f"{prefix}warm_steps={self.warm_steps}, {prefix}payoff_scale={self.payoff_scale}, {prefix}improve="
                f"{self.improve}: expected them with a population that starts from its corners (grid >= 2 and "
                f"warm_start=True; here grid={self.grid}, warm_start={self.warm_start})"
            )
        if self.choice != "best" and not self.grid:
            raise ValueError(f"{prefix}choice={self.choice!r}: expected it with a population (grid >= 2; here 0)")
        if self.member_T and not self.member_episodes:
            raise ValueError(f"{prefix}member_T={self.member_T}: expected it only with member_episodes > 0")
        if self.member_episodes and not self.grid:
            raise ValueError(
                f"{prefix}member_episodes={self.member_episodes}: expected it with a population (grid >= 2)"
            )

    def concentration(self, step: int, n_obj: int | None = None) -> float | np.ndarray:
        """The Dirichlet concentration of the preference curriculum at training step ``step`` (1: uniform): one
        number, or with :attr:`curriculum_centre` one per objective (``n_obj`` of them)."""
        frac = min(1.0, step / (self.curriculum * self.steps)) if self.curriculum else 1.0
        if self.curriculum_centre is None:
            return float(self.curriculum_concentration ** (1.0 - frac)) if self.curriculum else 1.0
        m = np.asarray(self.curriculum_centre, float)
        if n_obj is not None and (len(m) != n_obj or (m <= 0).any()):
            raise ValueError(f"curriculum_centre {self.curriculum_centre}: expected {n_obj} positive weights")
        return (self.curriculum_concentration * len(m) * m / m.sum()) ** (1.0 - frac)


class GaussianPolicy(ExportedPolicy):
    """PPO's actor rebuilt with torch alone: a = clip(μ(norm(s) ⊕ ω)) (deterministic) or clip(μ + σ ε)
    (stochastic), where norm(s) is the running observation normalisation PPO trained with (clipped to ±10)
    and σ the learned state-independent standard deviation."""

    def __init__(self, obs_dim: int, n_obj: int, act_dim: int, net_arch=(256, 256), low=None, high=None):
        super().__init__()
        self.policy_net, d = mlp(obs_dim + n_obj, net_arch, nn.Tanh)
        self.action_net = nn.Linear(d, act_dim)
        self.log_std = nn.Parameter(torch.zeros(act_dim))
        self.register_buffer("obs_mean", torch.zeros(obs_dim + n_obj))
        self.register_buffer("obs_var", torch.ones(obs_dim + n_obj))
        low = -np.ones(act_dim) if low is None else np.asarray(low)
        high = np.ones(act_dim) if high is None else np.asarray(high)
        self.register_buffer("low", torch.as_tensor(low, dtype=torch.float32))
        self.register_buffer("high", torch.as_tensor(high, dtype=torch.float32))
        self.dims = {
            "kind": "ppo",
            "obs_dim": obs_dim,
            "n_obj": n_obj,
            "act_dim": act_dim,
            "net_arch": list(net_arch),
            "low": low.tolist(),
            "high": high.tolist(),
        }

    @torch.no_grad()
    def forward(self, obs: np.ndarray, w: np.ndarray, stochastic: bool = False, generator=None) -> np.ndarray:
        obs = torch.as_tensor(obs, dtype=torch.float32)
        x = torch.cat([obs, torch.as_tensor(w, dtype=torch.float32).expand(obs.shape[0], -1)], -1)
        x = ((x - self.obs_mean) / torch.sqrt(self.obs_var + 1e-8)).clamp(-10, 10)
        a = self.action_net(self.policy_net(x))
        if stochastic:
            a = a + self.log_std.exp() * torch.randn(a.shape, generator=generator)
        return torch.maximum(torch.minimum(a, self.high), self.low).numpy()


class PreferenceConditioned(gym.Wrapper):
    """A multi-objective environment as the single-objective one PPO trains on: at every reset a preference
    ω ~ Dirichlet(concentration) (uniform on the simplex at 1; one number or one per objective) is drawn
    (seeded), or ω is ``preference`` in every episode; the observation is s ⊕ ω and the reward ω·r (with
    ``scale``: ω·(r/s), :attr:`PPOConfig.payoff_scale`). With ``terminate_unhealthy``, an episode also ends when
    the body is unhealthy (``unwrapped.is_healthy``), for training only."""

    def __init__(
        self, env: gym.Env, seed=0, terminate_unhealthy: bool = True, preference=None, scale=None, epsilon=0.0
    ):
        super().__init__(env)
        self.epsilon = float(epsilon)
        self.n_obj = env.unwrapped.reward_space.shape[0]
        self.scale = np.ones(self.n_obj) if scale is None else np.asarray(scale, np.float64)
        space = env.observation_space
        lo, hi = np.zeros(self.n_obj, space.dtype), np.ones(self.n_obj, space.dtype)
        self.observation_space = gym.spaces.Box(np.concatenate([space.low, lo]), np.concatenate([space.high, hi]))
        self.rng = np.random.default_rng(seed)
        self.terminate_unhealthy = terminate_unhealthy and hasattr(env.unwrapped, "is_healthy")
        self.concentration = 1.0
        self.preference = None if preference is None else np.asarray(preference, np.float32)
        self.w = self.rng.dirichlet(np.ones(self.n_obj)).astype(np.float32)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        alpha = np.broadcast_to(np.asarray(self.concentration, np.float64), (self.n_obj,))
        self.w = self.rng.dirichlet(alpha).astype(np.float32) if self.preference is None else self.preference
        return np.concatenate([obs, self.w]).astype(np.float32), info

    def step(self, action):
        if self.epsilon and self.rng.random() < self.epsilon:  # ε-greedy noise (PPOConfig.epsilon)
            action = self.rng.uniform(self.action_space.low, self.action_space.high).astype(np.float32)
        obs, r, terminated, truncated, info = self.env.step(action)
        if self.terminate_unhealthy and not self.env.unwrapped.is_healthy:
            terminated = True
        reward = float(self.w @ (r / self.scale))
        return np.concatenate([obs, self.w]).astype(np.float32), reward, terminated, truncated, info


def train(
    env: str,
    s: PPOConfig,
    seed: int,
    key: dict,
    out_dir: Path,
    preference=None,
    start: Path | None = None,
    progress: bool = True,
    scale=None,
) -> GaussianPolicy:
    """Train (or resume) one policy in ``out_dir``: ``ppo_resume.zip`` (+ its observation and return
    normalisation in ``ppo_norm.npz``) every chunk, ``behaviour.pt`` at the end. ``out_dir`` is the run's stage
    (:func:`trex_core.behaviour.train`): a larger budget ``steps`` trains on from the last chunk. With
    ``preference``, ω is that preference in every episode and the policy is probed and kept at it alone. With
    ``start`` (another run's folder), a run at step 0 starts from that run's last chunk: its PPO weights (actor
    and critic) and its normalisation statistics. With ``scale`` s the reward is ω·(r/s)
    (:attr:`PPOConfig.payoff_scale`)."""
    try:
        from stable_baselines3 import PPO
        from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize
    except ImportError as e:  # pragma: no cover - depends on the optional extra
        raise ImportError("training a PPO behaviour policy needs stable-baselines3: pip install '.[experts]'") from e
    n_obj = envs.spec(env).n_obj
    s.concentration(0, n_obj)  # a curriculum centre that does not fit the objectives: an error before any work
    out_dir.mkdir(parents=True, exist_ok=True)
    final, resume, norm_path = out_dir / "behaviour.pt", out_dir / "ppo_resume.zip", out_dir / "ppo_norm.npz"
    log_path, best_path = out_dir / "behaviour.json", out_dir / "behaviour_best.pt"
    meta = run_log(log_path, key, s.steps)  # written after the resume files: a logged step has them
    if final.exists() and meta["step"] == s.steps:
        return GaussianPolicy.from_checkpoint(artifacts.load_checkpoint(final))
    seed_everything(derive("resumed", seed, meta["step"]))
    make = [
        lambda i=i: PreferenceConditioned(
            envs.make(env), [seed, meta["step"], i], s.terminate_unhealthy, preference, scale, s.epsilon
        )
        for i in range(s.n_envs)
    ]
    norm = VecNormalize(DummyVecEnv(make), gamma=s.gamma)
    norm.seed(derive("resumed", seed, meta["step"]))
    kwargs = dict(
        n_steps=s.n_steps,
        batch_size=s.batch_size,
        n_epochs=s.epochs,
        learning_rate=s.learning_rate,
        gamma=s.gamma,
        gae_lambda=s.gae_lambda,
        seed=derive("resumed", seed, meta["step"]),
        device="cpu",
    )
    if meta["step"] or start is not None:
        base = out_dir if meta["step"] else start
        load_norm(base / "ppo_norm.npz", norm)
        model = PPO.load(str(base / "ppo_resume.zip"), env=norm, **kwargs)
    else:
        policy_kwargs = {"net_arch": list(s.net_arch), "log_std_init": s.log_std_init}
        model = PPO("MlpPolicy", norm, policy_kwargs=policy_kwargs, **kwargs)
    rollout = s.n_envs * s.n_steps
    chunk = -(-s.chunk // rollout) * rollout
    env_id = envs.resolve(env)
    bar = tqdm(total=s.steps, initial=meta["step"], desc=f"PPO {env_id}", unit="step", disable=not progress)
    while meta["step"] < s.steps:
        n = min(chunk, s.steps - meta["step"])
        t0 = time.time()
        for e in norm.venv.envs:
            e.concentration = s.concentration(meta["step"], n_obj)
        model.learn(n, reset_num_timesteps=False)
        meta["step"] += n
        meta["wall_s"] += time.time() - t0
        policy = export(model, norm, env, s)
        probes = None if preference is None else [preference]
        chunk_log = log_chunk(meta, policy, lambda: policy, env_id, seed, n, t0, best_path, probes)
        _save_norm(norm_path, norm)
        tmp = out_dir / ".ppo_resume.tmp.zip"
        model.save(str(tmp))
        tmp.replace(resume)
        artifacts.save_json(log_path, meta)
        bar.update(n)
        bar.set_postfix(score=f"{chunk_log['probe_score']:.0f}")
    bar.close()
    return GaussianPolicy.from_checkpoint(export_best(meta, best_path, final, log_path))


def export(model, norm, env: str, s: PPOConfig) -> GaussianPolicy:
    """stable-baselines3's PPO actor and its observation normalisation as a :class:`GaussianPolicy`."""
    spec, space = envs.spec(env), envs.make(env).action_space
    policy = GaussianPolicy(spec.obs_dim, spec.n_obj, spec.act_dim, s.net_arch, space.low, space.high)
    sd = model.policy.state_dict()

    def part(prefix):
        return {k[len(prefix) :]: v for k, v in sd.items() if k.startswith(prefix)}

    policy.policy_net.load_state_dict(part("mlp_extractor.policy_net."))
    policy.action_net.load_state_dict(part("action_net."))
    policy.log_std.data.copy_(sd["log_std"])
    policy.obs_mean.copy_(torch.as_tensor(norm.obs_rms.mean))
    policy.obs_var.copy_(torch.as_tensor(norm.obs_rms.var))
    return policy.eval()


def _save_norm(path: Path, norm) -> None:
    rms = {"obs": norm.obs_rms, "ret": norm.ret_rms}
    stats = {f"{name}_{k}": np.asarray(getattr(r, k)) for name, r in rms.items() for k in ("mean", "var", "count")}
    artifacts.atomic_write(path, lambda f: np.savez(f, **stats))


def load_norm(path: Path, norm) -> None:
    """Restore ``VecNormalize`` statistics saved with a chunk."""
    with np.load(path, allow_pickle=False) as f:
        z = dict(f)
    norm.obs_rms.mean, norm.obs_rms.var, norm.obs_rms.count = z["obs_mean"], z["obs_var"], float(z["obs_count"])
    norm.ret_rms.mean, norm.ret_rms.var, norm.ret_rms.count = z["ret_mean"], z["ret_var"], float(z["ret_count"])
