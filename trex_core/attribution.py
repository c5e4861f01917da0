"""Step 5 of PLA: what each behaviour cluster contributes to the trade-off.

With R^i_k the return of the original policy pi_k on objective i and R^i_c
that of the complementary policy pi_c (trained without cluster c):

* ΔR^i = (R^i_k - R^i_c) / |R^i_k|  (paper Eq. 1; positive: pi_c lost return on i).
  The paper divides by R^i_k; we divide by |R^i_k| so that a negative return
  (MO-Gymnasium's energy objectives are -control cost) keeps the sign's
  meaning. For the paper's objectives, all positive, the two agree.
* ΔR(c) = sqrt(sum_i (ΔR^i)^2)  (Eq. 2).
* RAS(c) = |w_1 ΔR^1 - w_2 ΔR^2|  (Eq. 3, whose print has ΔR^1 twice: a typo);
  for n > 2 objectives, "combinatorial": sum over pairs i < j of |w_i ΔR^i - w_j ΔR^j|.

The paper promises deviations on rewards *and actions*; :func:`action_deviation`
is the missing half: the mean L2 distance between the actions of pi_c and
pi_k on the states of D_k (as in Deshmukh et al.'s trajectory attribution).
"""

from __future__ import annotations

from itertools import combinations

import numpy as np
import pandas as pd
import torch

from .modt import MODT
from .segments import Segments


def delta_r(R_k: np.ndarray, R_c: np.ndarray) -> np.ndarray:
    """ΔR^i = (R^i_k - R^i_c) / |R^i_k| per objective (last axis)."""
    R_k, R_c = np.asarray(R_k, float), np.asarray(R_c, float)
    return (R_k - R_c) / np.abs(R_k)


def delta_r_norm(dR: np.ndarray) -> np.ndarray:
    """ΔR(c) = ||ΔR||_2 over objectives."""
    return np.sqrt(np.sum(np.square(dR), axis=-1))


def ras(w: np.ndarray, dR: np.ndarray) -> np.ndarray:
    """RAS(c) = sum_{i<j} |w_i ΔR^i - w_j ΔR^j| (for two objectives: |w_1 ΔR^1 - w_2 ΔR^2|)."""
    wd = np.asarray(w, float) * np.asarray(dR, float)
    pairs = list(combinations(range(wd.shape[-1]), 2))
    return sum(np.abs(wd[..., i] - wd[..., j]) for i, j in pairs)


@torch.no_grad()
def predict_actions(model: MODT, seg: Segments, batch: int = 512) -> np.ndarray:
    """Actions a policy predicts on every step of D_k's sub-trajectories, teacher-forced, (S, l, act_dim)."""
    out = []
    w = torch.as_tensor(seg.preference, dtype=torch.float32)
    for i in range(0, len(seg), batch):
        sl = slice(i, i + batch)
        s = torch.as_tensor(seg.obs[sl])
        out.append(
            model(
                s, torch.as_tensor(seg.actions[sl]), torch.as_tensor(seg.rtg[sl]),
                torch.as_tensor(seg.timesteps[sl]).long(), w.expand(s.shape[0], -1),
            ).numpy()
        )  # fmt: skip
    return np.concatenate(out)


def action_deviation(a_k: np.ndarray, a_c: np.ndarray, labels: np.ndarray, c: int) -> dict:
    """Mean L2 distance ||pi_c(s) - pi_k(s)|| over D_k's states: all, cluster c's own, and the rest."""
    d = np.linalg.norm(a_c - a_k, axis=-1).mean(axis=1)  # per segment
    inside = labels == c
    return {
        "ΔA": float(d.mean()),
        "ΔA(in c)": float(d[inside].mean()) if inside.any() else np.nan,
        "ΔA(rest)": float(d[~inside].mean()) if (~inside).any() else np.nan,
    }


def table(
    w, expert: np.ndarray, original: np.ndarray, complementary: dict, actions: dict | None = None, stds=None
) -> pd.DataFrame:
    """The paper's table for one preference.

    ``expert``, ``original``: mean returns (n_obj,); ``complementary``: {c: mean returns};
    ``actions``: {c: action_deviation dict}; ``stds``: {"expert"|"original"|"c0"...: std (n_obj,)}.
    Columns: preference, policy, R^1..R^n, ΔR^1..ΔR^n, ΔR(c), RAS(c), then the action columns.
    """
    w = np.asarray(w, float)
    n = len(w)
    pref = ";".join(f"{x:g}" for x in w)
    rows = []

    def row(name, R):
        r = {"preference": pref, "policy": name}
        r.update({f"R{i + 1}": float(R[i]) for i in range(n)})
        if stds and name in stds:
            r.update({f"R{i + 1} std": float(stds[name][i]) for i in range(n)})
        return r

    rows.append(row("expert", expert))
    rows.append(row("original", original))
    for c, R_c in complementary.items():
        r = row(f"c{c}", R_c)
        dR = delta_r(original, R_c)
        r.update({f"dR{i + 1}": float(dR[i]) for i in range(n)})
        r["dR"], r["RAS"] = float(delta_r_norm(dR)), float(ras(w, dR))
        if actions is not None and c in actions:
            r.update(actions[c])
        rows.append(r)
    return pd.DataFrame(rows)
