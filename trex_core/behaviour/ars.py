"""An ARS population: one linear policy per preference of an evenly spaced grid, each trained by sb3-contrib's
Augmented Random Search (Mania et al., 2018) on the scalarised reward ω·r (MO-Gymnasium's ``LinearReward``).

Acting at ω uses the population's policy whose return is best for ω (:class:`PopulationPolicy`), the way a
policy set (PGMORL's, for instance) covers the front. CAPQL (a SAC) needs far more environment steps than a CPU
budget affords to swim in MO-Swimmer, while linear ARS policies learn it within one, which is why Swimmer's
recipe uses ARS.
Each finished grid policy is saved, so a killed run resumes from the next one.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from .. import artifacts, checks, envs, sampling
from ..seeding import derive, seed_everything, seeds
from .common import ExportedPolicy, probe, run_log, score

#: how the ARS population is trained (stated in the expert's card)
COLLECTOR = (
    "sb3-contrib ARS: one linear policy per grid ω on the scalarised reward ω·r; at ω, the policy with the best ω·R"
)


@dataclass
class ARSConfig:
    """ARS's settings (sb3-contrib's names) and the population's grid."""

    steps: int = 2_200_000
    """Environment steps of online training, all of the population's policies together."""
    chunk: int = 10_000
    """Environment steps between a policy's probes."""
    grid: int = 11
    """Policies in the population, at ω1 = 0, 1/(grid-1), ..., 1 (two objectives)."""
    n_delta: int = 1
    """Random directions per update (the ARS paper's Swimmer setting: 1)."""
    delta_std: float = 0.01
    """Standard deviation ν of the parameter perturbations."""
    learning_rate: float = 0.02
    """Step size α."""
    action_noise: float = 0.1
    """Standard deviation of the Gaussian action noise of the stochastic (dataset-collecting) policy."""
    n_top: int = field(default=0, metadata=artifacts.ADDED_LATER)
    """Directions of best return that each update uses (ARS V1-t, Mania et al. 2018); 0: all ``n_delta``, as
    before the option existed."""
    probe_episodes: int = field(default=1, metadata=artifacts.ADDED_LATER)
    """Deterministic episodes of every probe, each from its own reset seed; a policy is kept, and its return R_j
    measured, by their mean. 1: one episode, as before the option existed. Why: the best of some fifty one-episode
    probes is an optimistic pick. A Swimmer member at ω = (0.1, 0.9) kept for its probe's (51.5, 149.5) swam
    23.4 on the front's episodes of other seeds."""

    def check(self, prefix: str = "behaviour.ars.") -> None:
        """Every setting in its range (:mod:`trex_core.checks`), named ``prefix + field``."""
        checks.fields(
            self,
            prefix,
            steps=checks.at_least(1),
            chunk=checks.at_least(1),
            grid=checks.at_least(2),
            n_delta=checks.at_least(1),
            delta_std=checks.positive(),
            learning_rate=checks.positive(),
            action_noise=checks.at_least(0),
            n_top=checks.within(0, self.n_delta),
            probe_episodes=checks.at_least(1),
        )


class PopulationPolicy(ExportedPolicy):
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
        self.dims = {
            "kind": "ars",
            "obs_dim": obs_dim,
            "n_obj": n_obj,
            "act_dim": act_dim,
            "preferences": np.asarray(preferences).tolist(),
            "low": np.asarray(low).tolist(),
            "high": np.asarray(high).tolist(),
            "noise": noise,
        }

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


def grid(env: str, s: ARSConfig) -> np.ndarray:
    """The population's preferences ω_j: ``s.grid`` evenly spaced points of the simplex."""
    if s.grid < 2:
        raise ValueError(f"grid must be >= 2 preferences, got {s.grid}")
    return sampling.simplex_grid(s.grid, envs.spec(env).n_obj)


def train(env: str, s: ARSConfig, seed: int, key: dict, out_dir: Path) -> PopulationPolicy:
    """Train (or resume) one linear ARS policy per grid preference ω_j on ω_j·r; writes ``behaviour.pt``.

    Each policy gets ``steps // grid`` environment steps, in chunks of ``chunk``; after every chunk (and before
    the first, at ARS's zero initial policy) it is rolled out deterministically at ω_j (``probe_episodes``
    episodes), and the parameters with the best mean ω_j·R are kept (ARS with one direction is noisy; the same
    guard as the best chunk of the other learners). A finished policy is saved in ``policy_<j>.pt``, so a killed
    run resumes at the next one. The card's probes are the population's returns at the paper's preferences."""
    try:
        from mo_gymnasium.wrappers import LinearReward
        from sb3_contrib import ARS
    except ImportError as e:  # pragma: no cover - depends on the optional extra
        raise ImportError("training an ARS behaviour policy needs sb3-contrib: pip install '.[experts]'") from e
    out_dir.mkdir(parents=True, exist_ok=True)
    final, log_path = out_dir / "behaviour.pt", out_dir / "behaviour.json"
    meta = run_log(log_path, key, s.steps, policies=[])
    if final.exists():
        return PopulationPolicy.from_checkpoint(artifacts.load_checkpoint(final))
    env_id, spec, ws = envs.resolve(env), envs.spec(env), grid(env, s)
    space = envs.make(env).action_space
    population = PopulationPolicy(spec.obs_dim, spec.n_obj, spec.act_dim, ws, space.low, space.high, s.action_noise)
    per_policy = s.steps // s.grid
    probe_seed = seeds("probe", seed)
    bar = tqdm(total=per_policy * s.grid, initial=meta["step"], desc=f"ARS {env_id}", unit="step")
    for j, w in enumerate(ws):
        path = out_dir / f"policy_{j:02d}.pt"
        if j < len(meta["policies"]) and path.exists():
            population.W[j] = artifacts.load_checkpoint(path)["model"]["W"]
            population.returns[j] = torch.as_tensor(meta["policies"][j]["best_R"])
            continue
        t0 = time.time()
        seed_everything(derive("member", seed, j))
        model = ARS(
            "LinearPolicy",
            LinearReward(envs.make(env), weight=w.astype(np.float64)),
            n_delta=s.n_delta,
            n_top=s.n_top or None,
            learning_rate=s.learning_rate,
            delta_std=s.delta_std,
            seed=derive("member", seed, j),
        )
        net = model.policy.action_net[0]

        def act(obs, _w, net=net):
            with torch.no_grad():
                return np.clip(net(torch.as_tensor(obs, dtype=torch.float32)).numpy(), space.low, space.high)

        probe_seeds = [derive("replicate", derive("member", probe_seed, j), e) for e in range(s.probe_episodes)]

        def probe_j():
            R = sampling.rollout(sampling.FunctionActor(act), env_id, w, probe_seeds, T=spec.max_steps).returns.mean(0)
            return float(w @ R), R.tolist()

        best_score, best_R = initial = probe_j()
        best_W, best_step, done = net.weight.detach().clone(), 0, 0
        while done < per_policy:
            n = min(s.chunk, per_policy - done)
            model.learn(n, reset_num_timesteps=False)
            done += n
            score_j, R = probe_j()
            if score_j > best_score:
                best_score, best_R, best_W, best_step = score_j, R, net.weight.detach().clone(), done
            bar.update(n)
            bar.set_postfix(w1=f"{w[0]:.2f}", score=f"{best_score:.1f}")
        population.W[j], population.returns[j] = best_W, torch.as_tensor(best_R)
        artifacts.save_checkpoint(path, {"model": {"W": best_W}, "config": {"w": w.tolist(), "score": best_score}})
        meta["step"] += per_policy
        meta["wall_s"] += time.time() - t0
        meta["policies"].append(
            {
                "w": w.tolist(),
                "best_step": best_step,
                "best_R": best_R,
                "best_score": best_score,
                "initial_score": initial[0],
            }
        )
        artifacts.save_json(log_path, meta)
    bar.close()
    R = probe(population, env_id, seed)
    meta["chunks"] = [{"step": meta["step"], "probe_R": R, "probe_score": score(R)}]
    meta["exported_step"] = meta["step"]
    artifacts.save_checkpoint(final, population.checkpoint())
    artifacts.save_json(log_path, meta)
    return population.eval()
