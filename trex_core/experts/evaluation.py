"""An expert's (or a behaviour policy's) returns across preferences, and the hypervolume of its front.

The evaluation grid is ``eval_points`` evenly spaced preferences of the simplex plus the paper's three, each
rolled out for ``eval_episodes`` episodes on the expert-evaluation seeds (:mod:`trex_core.seeding`). For a body
with a known gait (:data:`trex_core.motion.GAIT`) each row also says what the body does: its mean forward
velocity and its torso's highest point over the steps alive, averaged over the episodes.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pandas as pd
from tqdm import tqdm

from .. import envs, paper
from ..modt import MODT, MODTActor
from ..motion import GAIT, motion
from ..sampling import FunctionActor, check_preference, rollout, simplex_grid
from ..seeding import episode_seeds


def grid(cfg, preferences=None) -> list[tuple[float, ...]]:
    """The evaluated preferences of an :class:`~.recipe.ExpertConfig`: ``preferences`` (each checked to lie on
    the simplex), else the evenly spaced grid of ``cfg.eval_points``; the paper's three are always added."""
    n_obj = envs.spec(cfg.env).n_obj
    base = [check_preference(w, n_obj) for w in preferences] if preferences else simplex_grid(cfg.eval_points, n_obj)
    points = [tuple(round(float(x), 6) for x in w) for w in base]
    return points + [w for w in paper.PREFERENCES if w not in points and len(w) == n_obj]


def _row(w, R: np.ndarray) -> dict:
    """One evaluated preference: w1..wn, R1..Rn (mean over episodes), their standard deviations, w·R, paper?"""
    row = {f"w{i + 1}": x for i, x in enumerate(w)}
    row |= {f"R{i + 1}": float(v) for i, v in enumerate(R.mean(0))}
    row |= {f"R{i + 1} std": float(v) for i, v in enumerate(R.std(0))}
    return row | {"w.R": float((R @ np.asarray(w)).mean()), "paper": w in paper.PREFERENCES}


def _episodes_row(actor, cfg, w, seeds) -> dict:
    """:func:`_row` of ``actor``'s episodes at ω, with the gait (``velocity``, ``height max``) if the body has one."""
    ep = rollout(actor, envs.spec(cfg.env), w, list(seeds), T=cfg.T)
    row, gait = _row(w, ep.returns), GAIT.get(envs.short_name(cfg.env))
    if gait is None:
        return row
    each = [
        motion(SimpleNamespace(obs=ep.obs[j : j + 1], lengths=ep.lengths[j : j + 1]), *gait)
        for j in range(len(ep.lengths))
    ]
    return row | {k: float(np.mean([m[k] for m in each])) for k in ("velocity", "height max")}


def objectives(table: pd.DataFrame) -> list[str]:
    """The return columns R1..Rn of an evaluation table."""
    return sorted((c for c in table.columns if c[0] == "R" and c[1:].isdigit()), key=lambda c: int(c[1:]))


def evaluate_expert(model: MODT, cfg, progress: bool = True, preferences=None) -> pd.DataFrame:
    """Returns at the evaluation grid and the paper's preferences, ``eval_episodes`` each."""
    seeds, actor = episode_seeds(cfg.eval_seed, cfg.eval_episodes), MODTActor(model)
    points = tqdm(grid(cfg, preferences), desc="evaluating expert", disable=not progress)
    return pd.DataFrame([_episodes_row(actor, cfg, w, seeds) for w in points])


def sampling_falls(model, env: str, config=None, progress: bool = False) -> pd.DataFrame:
    """How the expert fares under the cells' sampling of D_k (:class:`trex_core.sampling.SampleConfig`, default
    m = 25 episodes at ε = 0.05, the cells' settings and seeds): at each of the paper's preferences of its number
    of objectives (the probe preferences for others), the episodes that end before T (the body fell: the
    environment's own termination) and the mean episode length. An expert that falls under ε explains, in
    its cells, the motion of a body that tumbles. ``model``: a MODT(P), or a behaviour policy (called as
    ``model(obs, ω)``, deterministic)."""
    from ..sampling import SampleConfig, probe_preferences, sample

    cfg = config or SampleConfig()
    rows = []
    for w in probe_preferences(envs.spec(env).n_obj):
        actor = MODTActor(model) if isinstance(model, MODT) else FunctionActor(lambda o, w_: model(o, w_))
        ep = sample(actor, env, w, cfg, progress=progress)
        rows.append(
            {
                **{f"w{i + 1}": float(x) for i, x in enumerate(w)},
                "episodes": int(len(ep.lengths)),
                "ended early": int((ep.lengths < cfg.T).sum()),
                "mean length": float(ep.lengths.mean()),
                "epsilon": float(cfg.epsilon),
            }
        )
    return pd.DataFrame(rows)


def evaluate_behaviour(policy, cfg) -> pd.DataFrame:
    """The deterministic behaviour policy's returns on the same grid and seeds as the expert's."""
    seeds = episode_seeds(cfg.eval_seed, cfg.eval_episodes)
    actor = FunctionActor(lambda o, w: policy(o, w))
    return pd.DataFrame([_episodes_row(actor, cfg, w, seeds) for w in grid(cfg)])


def reference_point(env: str, points: np.ndarray) -> np.ndarray:
    """The documented default reference point of the hypervolume: the origin for the paper's environments (PEDA's
    choice, so our numbers compare with its), else each objective's minimum over ``points`` minus 10% of its range
    (MO-Gymnasium's energy objectives are negative, where the origin would give a hypervolume of 0)."""
    P = np.asarray(points, float)
    if envs.short_name(env) in paper.ENVS:
        return np.zeros(P.shape[1])
    lo, hi = P.min(0), P.max(0)
    return lo - 0.1 * np.maximum(hi - lo, 1e-9)


def hypervolume(points: np.ndarray, ref=None) -> float:
    """Hypervolume dominated by ``points`` (maximisation, any number of objectives; moocore) above ``ref``
    (default: the origin). A reference point of another dimension than the points is an error."""
    import moocore

    P = np.asarray(points, float)
    if P.ndim != 2 or len(P) == 0:
        raise ValueError(f"hypervolume needs a (points, objectives) array; got shape {P.shape}")
    ref = np.zeros(P.shape[1]) if ref is None else np.asarray(ref, float)
    if ref.shape != (P.shape[1],):
        raise ValueError(
            f"reference point {ref.tolist()} has {ref.size} entries; the points have {P.shape[1]} objectives"
        )
    P = P[(P > ref).all(1)]
    return float(moocore.hypervolume(P, ref=ref, maximise=True)) if len(P) else 0.0
