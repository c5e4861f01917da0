"""How far a cheaper proxy method agrees with retraining, on the same cells (the same D_k and clusters).

For every (cell, cluster, objective) pair, each method gives a per-objective verdict (:func:`trex_core.statistics.
verdict`) and a cluster-mean ΔR^i. Pairs that neither method finds moving are not evidence and are not counted.

* ``recall``: of the pairs retraining finds moving (up or down), the share the other method finds the same way;
* ``precision``: of the pairs the other method finds moving, the share retraining confirms the same way;
* ``opposite``: pairs both find moving, in opposite directions;
* ``spearman``: the rank correlation of the cluster-mean ΔR^i of the two methods over all pairs;
* ``spearman_ceiling``: the same correlation between two halves of retraining itself, its seed 0 against the
  mean of its other seeds (the per-seed columns ``R<i> s<s>``): how well a method could agree at this noise;
* ``within_noise``: the share of pairs whose two cluster-mean ΔR^i differ by less than the 95% t-quantile of their
  standard errors over the seeds (about 0.95 when the methods estimate the same effect; it counts the pairs that
  neither finds moving too, and says whether a method is biased where nothing is significant).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.stats import spearmanr
from scipy.stats import t as t_dist

from .attribution import delta_r, objectives


def pairs(tables: dict, method: str) -> pd.DataFrame:
    """One row per (cell, cluster, objective) of ``tables`` ({cell: attribution table}): ΔR^i, the verdict, and the
    standard error of ΔR^i over π_c's seeds (``se``, from the per-seed columns ``R<i> s<s>``; NaN with one seed)."""
    rows = []
    for cell, t in tables.items():
        k = t[t.policy == "original"].iloc[0]
        comp = t[t.policy.str.match(r"c\d+$") & t.dR.notna()]
        for _, r in comp.iterrows():
            for i in objectives(t.columns):
                per_seed = [float(delta_r(k[f"R{i}"], r[f"R{i} s{s}"])) for s in _seeds(t, r, i)]
                se = np.std(per_seed, ddof=1) / np.sqrt(len(per_seed)) if len(per_seed) > 1 else float("nan")
                rows.append(
                    {
                        "cell": cell,
                        "cluster": r.policy,
                        "objective": i,
                        f"dR {method}": r[f"dR{i}"],
                        f"se {method}": se,
                        f"verdict {method}": r.get(f"dR{i} verdict"),
                    }
                )
    columns = ["cell", "cluster", "objective", f"dR {method}", f"se {method}", f"verdict {method}"]
    return pd.DataFrame(rows, columns=columns)


def _seeds(t: pd.DataFrame, row, i: int) -> list[int]:
    """The seeds of a row's per-seed returns of objective ``i`` (columns ``R<i> s<s>`` that are set)."""
    return sorted(int(m.group(1)) for c in t.columns if (m := re.fullmatch(rf"R{i} s(\d+)", c)) and pd.notna(row[c]))


def halves(tables: dict) -> pd.DataFrame:
    """Retraining against itself: per pair, ΔR^i of π_c's seed 0 and of the mean of its other seeds, each
    against π_k's mean over its seeds (from the per-seed columns ``R<i> s<s>``)."""
    rows = []
    for cell, t in tables.items():
        k = t[t.policy == "original"].iloc[0]
        for _, r in t[t.policy.str.match(r"c\d+$") & t.dR.notna()].iterrows():
            for i in objectives(t.columns):
                seeds = _seeds(t, r, i)
                if len(seeds) < 2:
                    continue
                rest = np.mean([r[f"R{i} s{s}"] for s in seeds[1:]])
                rows.append(
                    {
                        "cell": cell,
                        "cluster": r.policy,
                        "objective": i,
                        "half 0": float(delta_r(k[f"R{i}"], r[f"R{i} s{seeds[0]}"])),
                        "half 1": float(delta_r(k[f"R{i}"], rest)),
                    }
                )
    return pd.DataFrame(rows, columns=["cell", "cluster", "objective", "half 0", "half 1"])


def both(reference: dict, other: dict) -> pd.DataFrame:
    """:func:`pairs` of retraining (``reference``) and of the other method side by side, one row per (cell,
    cluster, objective): ``dR retrain``, ``dR new``, their ``se`` and verdicts."""
    return pairs(reference, "retrain").merge(pairs(other, "new"), on=["cell", "cluster", "objective"])


def agreement(reference: dict, other: dict) -> dict:
    """Recall, precision, opposite, spearman and its ceiling of ``other``'s tables against ``reference``'s
    (retraining's), cell by cell ({cell: table}, the same cells and clusters)."""
    joint = both(reference, other)
    moving = {"up", "down"}
    ref_moves, new_moves = joint["verdict retrain"].isin(moving), joint["verdict new"].isin(moving)
    same = ref_moves & new_moves & (joint["verdict retrain"] == joint["verdict new"])
    opposite = ref_moves & new_moves & (joint["verdict retrain"] != joint["verdict new"])
    h = halves(reference)
    # within noise: the two cluster-mean ΔR^i apart by less than a 95% t-quantile of their standard errors
    # (each over its N seeds: 2(N-1) degrees of freedom)
    n = joint[["se retrain", "se new"]].notna().all(axis=1)
    dof = 2 * (_n_seeds(reference) - 1)
    bound = (t_dist.ppf(0.975, dof) if dof > 0 else np.inf) * np.hypot(joint["se retrain"], joint["se new"])
    within = (joint["dR new"] - joint["dR retrain"]).abs() <= bound
    return {
        "recall": float(same.sum() / ref_moves.sum()) if ref_moves.any() else float("nan"),
        "precision": float(same.sum() / new_moves.sum()) if new_moves.any() else float("nan"),
        "opposite": int(opposite.sum()),
        "moving": {"retrain": int(ref_moves.sum()), "new": int(new_moves.sum()), "both": int(same.sum())},
        "spearman": float(spearmanr(joint["dR retrain"], joint["dR new"]).statistic)
        if len(joint) > 2
        else float("nan"),
        "spearman_ceiling": float(spearmanr(h["half 0"], h["half 1"]).statistic) if len(h) > 2 else float("nan"),
        "pairs": int(len(joint)),
        "within_noise": float(within[n].mean()) if n.any() else float("nan"),
    }


def _n_seeds(tables: dict) -> int:
    """The number of proxy seeds of the tables (the largest s of the columns ``R1 s<s>``, plus one)."""
    seeds = [int(m.group(1)) for t in tables.values() for c in t.columns if (m := re.fullmatch(r"R1 s(\d+)", c))]
    return max(seeds, default=-1) + 1


def training_seconds(directory) -> dict[str, float]:
    """The training wall time of a cell's proxies every way, from each proxy's log (``<name>.json``): retraining
    (every proxy of the ``policies`` stage), warm starts (its π_k, retrained, and the ``warm-start`` stage) and
    retraining with common random numbers (the ``policies-common`` stage)."""

    def seconds(folder: Path, pattern: str) -> float:
        return float(sum(json.loads(p.read_text())["wall_s"] for p in sorted(folder.glob(pattern))))

    d = Path(directory)
    return {
        "retrain": seconds(d / "policies", "original.s*.json") + seconds(d / "policies", "c*.json"),
        "warm-start": seconds(d / "policies", "original.s*.json") + seconds(d / "warm-start", "c*.json"),
        "common": seconds(d / "policies-common", "original.s*.json") + seconds(d / "policies-common", "c*.json"),
    }


#: the validation's targets for a cheaper method: recall and precision of the moving pairs at least these
TARGETS = {"recall": 0.8, "precision": 0.8}
#: ... the rank correlation at least this share of its noise ceiling, and no pair found the opposite way
CEILING_SHARE = 0.9
#: detection is judged only when both methods find at least this many moving pairs (below it a recall or a
#: precision is one or two coin flips)
MIN_MOVING = 3
#: ... and its proxies' training time at most this share of retraining's
COST_TARGET = 1 / 3


def outcome(result: dict) -> str:
    """The validation's verdict on :func:`agreement`'s ``result``: ``"passes"`` (the ranks agree within
    :data:`CEILING_SHARE` of their ceiling, nothing opposite, and recall and precision reach :data:`TARGETS`),
    ``"fails"`` (the ranks or the directions disagree, or detection is testable and misses a target) or
    ``"cannot judge detection"`` (the ranks agree but a method finds fewer than :data:`MIN_MOVING` moving pairs)."""
    testable = min(result["moving"]["retrain"], result["moving"]["new"]) >= MIN_MOVING
    ranks = result["spearman"] >= CEILING_SHARE * result["spearman_ceiling"] and result["opposite"] == 0
    detects = testable and all(result[k] >= v for k, v in TARGETS.items())
    if ranks and detects:
        return "passes"
    return "fails" if testable or not ranks else "cannot judge detection"


def disagreements(reference: dict, other: dict) -> pd.DataFrame:
    """Where the methods part: every pair that either finds moving, then the other pairs whose cluster-mean ΔR^i
    differ by more than 0.1, with both ΔR^i, their difference and both verdicts, the largest difference first."""
    joint = both(reference, other)
    joint["difference"] = joint["dR new"] - joint["dR retrain"]
    moving = joint["verdict retrain"].isin({"up", "down"}) | joint["verdict new"].isin({"up", "down"})
    out = joint[moving | (joint["difference"].abs() > 0.1)].copy()
    out["moving"] = moving[out.index]
    cols = ["cell", "cluster", "objective", "dR retrain", "dR new", "difference", "verdict retrain", "verdict new"]
    order = out.assign(size=out["difference"].abs()).sort_values(["moving", "size"], ascending=False).index
    return out.loc[order, cols].reset_index(drop=True)
