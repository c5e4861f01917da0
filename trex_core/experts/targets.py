"""Which behaviour the expert plays at ω: the map from the dataset's preference to the behaviour policy's.

The paper's expert is PEDA's MODT(P) cloned from D4MORL, whose trajectories PGMORL's policies collected: the
behaviour it shows at ω is whatever PGMORL's population played at ω, which the paper never states. Our behaviour
policy, trained on ω·r, plays at ω the behaviour of best ω·R, and on the HalfCheetah body that is a fast run at
every ω with w_1 >= 0.25 (standing is a poor optimum of ω·r there), while the paper's expert trots at about
1 m/s at ω = (0.25, 0.75). Both are valid experts; only the paper's has the trade-off the paper explained.

**The rule** (:func:`paper_map`, two objectives): the expert plays at the paper's preference ω the behaviour of
our body's front nearest the paper's expert's returns at ω, distance measured in each objective divided by the
front's range; between the paper's preferences, and from them to the simplex's corners (which map to
themselves), the behaviour policy's w_1 is linear in ω's w_1. The front is the behaviour policy's own, evaluated
deterministically on ``points`` evenly spaced preferences (:func:`trex_core.experts.evaluation.evaluate_behaviour`).
So the map is explicit and computed from what the body does and the paper's published returns, never set by
hand; the experts chapter states it and shows where each preference lands. The dataset keeps ω (the expert is
asked for ω and answers with the paper's behaviour at ω); without a map (``ExpertConfig.behaviour_map = ""``)
the behaviour policy plays at ω itself, as before the rule existed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from .. import envs, paper

#: the rules an :class:`~trex_core.experts.recipe.ExpertConfig` may name ("": none, the behaviour plays at ω)
RULES = ("", "paper")
#: an objective is "like the paper's" within this share of the paper's expert's return
WITHIN = 0.15


@dataclass
class PreferenceMap:
    """w_1 ↦ g(w_1) (two objectives; w_2 = 1 - w_1 on both sides), piecewise linear through the anchors."""

    at: list[float]
    """The dataset's w_1 of each anchor, increasing from 0 to 1."""
    to: list[float]
    """The behaviour policy's w_1 at each anchor, non-decreasing from 0 to 1 (so g is monotone: an objective's
    weight never lowers the behaviour's weight on it)."""

    def __post_init__(self):
        a, b = np.asarray(self.at, float), np.asarray(self.to, float)
        if a.shape != b.shape or a[0] != 0 or a[-1] != 1 or np.any(np.diff(a) <= 0):
            raise ValueError(f"anchors at {self.at}: expected w_1 increasing from 0 to 1, one target each")
        if b[0] != 0 or b[-1] != 1 or np.any(np.diff(b) < 0):
            raise ValueError(f"anchors to {self.to}: expected w_1 non-decreasing from 0 to 1")

    def __call__(self, w: np.ndarray) -> np.ndarray:
        """The behaviour's preference of each ω (last axis: the two weights)."""
        w = np.asarray(w, np.float32)
        g = np.interp(w[..., 0], self.at, self.to).astype(np.float32)
        return np.stack([g, 1 - g], axis=-1)


class Mapped:
    """A behaviour policy acting at g(ω) when asked for ω (the recipe's teacher: dataset, DAgger's labels and the
    card's behaviour evaluation all see the mapped behaviour)."""

    def __init__(self, policy, preference_map: PreferenceMap):
        self.policy, self.map = policy, preference_map

    def __call__(self, obs, w, **kwargs):
        return self.policy(obs, self.map(w), **kwargs)


def paper_map(front: pd.DataFrame, env: str) -> tuple[PreferenceMap, pd.DataFrame]:
    """The rule of this module for ``env`` (one of the paper's two-objective environments) on ``front`` (an
    evaluation table: ``w1``, ``R1``, ``R2``); returns the map and one row per paper preference: ω's w_1, the
    paper's expert's returns, the front's nearest point (its w_1, R1, R2), the distance, and ``reachable``: whether
    any point of the front is within ±:data:`WITHIN` of the paper's expert on both objectives. Where the nearest
    points' w_1 would fall as ω's w_1 rises (the front is noisy where it is flat) the later anchor takes the
    earlier one's w_1, so g stays monotone; the table then says so (``monotone``: False)."""
    if envs.short_name(env) not in paper.ENVS:
        raise ValueError(f"behaviour_map='paper' for {env!r}: expected one of the paper's environments {paper.ENVS}")
    pts = front.reset_index(drop=True)
    R = pts[["R1", "R2"]].to_numpy(float)
    scale = np.maximum(R.max(0) - R.min(0), 1e-9)
    t = paper.table(env)
    rows, last = [], 0.0
    for w in paper.PREFERENCES:
        target = t[(t.preference == paper.tag(w)) & (t.policy == "expert")][["R1", "R2"]].to_numpy(float)[0]
        d = np.linalg.norm((R - target) / scale, axis=1)
        j = int(np.argmin(d))
        g = float(pts.w1.iloc[j])
        rows.append(
            {
                "w1": w[0],
                "paper R1": float(target[0]),
                "paper R2": float(target[1]),
                "behaviour w1": max(g, last),
                "front R1": float(R[j, 0]),
                "front R2": float(R[j, 1]),
                "distance": float(d[j]),
                "reachable": bool((np.abs(R / target - 1) <= WITHIN).all(1).any()),
                "monotone": bool(g >= last),
            }
        )
        last = max(g, last)
    table = pd.DataFrame(rows)
    at = [0.0, *table.w1, 1.0]
    return PreferenceMap(at=at, to=[0.0, *table["behaviour w1"], 1.0]), table


def against_paper(evaluation: pd.DataFrame, env: str) -> pd.DataFrame:
    """An expert's returns at the paper's preferences (rows of an evaluation table) against the paper's expert:
    per preference R^1, R^2, the paper's, each as a share of the paper's, and whether both are within ±
    :data:`WITHIN` of it."""
    t, rows = paper.table(env), []
    for w in paper.PREFERENCES:
        e = evaluation[np.isclose(evaluation.w1, w[0]) & np.isclose(evaluation.w2, w[1])].iloc[0]
        p = t[(t.preference == paper.tag(w)) & (t.policy == "expert")].iloc[0]
        share = [float(e[f"R{i}"] / p[f"R{i}"]) for i in (1, 2)]
        rows.append(
            {
                "preference": paper.tag(w),
                "R1": float(e.R1),
                "R2": float(e.R2),
                "paper R1": float(p.R1),
                "paper R2": float(p.R2),
                "R1 % of paper's": 100 * share[0],
                "R2 % of paper's": 100 * share[1],
                "within ±15%": all(abs(x - 1) <= WITHIN for x in share),
            }
        )
    return pd.DataFrame(rows)
