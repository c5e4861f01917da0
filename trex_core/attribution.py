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

import re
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
                s,
                torch.as_tensor(seg.actions[sl]),
                torch.as_tensor(seg.rtg[sl]),
                torch.as_tensor(seg.timesteps[sl]).long(),
                w.expand(s.shape[0], -1),
            ).numpy()
        )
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


def attribute(w, expert, returns: dict, k: int, seed: int = 0, actions: dict | None = None) -> pd.DataFrame:
    """The paper's table with 95% intervals and the size-matched random-removal control
    (:mod:`trex_core.statistics`).

    ``expert``: the expert's :class:`~trex_core.evaluation.Returns`; ``returns``: the report returns of every proxy
    by item name (``original.s<s>``, ``c<c>.s<s>``, ``c<c>.control<r>``, :mod:`trex_core.proxies`). R^i of a
    policy is the mean over its seeds of the mean over the report episodes. Columns, beside the paper's:
    ``<name> lo`` / ``<name> hi`` for R1.., dR1.., dR and RAS; ``seeds``; ``R<i> std`` (report episodes, all
    seeds pooled); ``R<i> s<s>`` (each training seed) and ``collapsed`` (the seeds far outside their siblings,
    :func:`trex_core.statistics.collapsed`); the per-objective findings and the controls of
    :func:`trex_core.statistics.control` (``dR<i> verdict``: up, down, no effect or undetermined).
    """
    from . import statistics

    w = np.asarray(w, float)
    n = len(w)
    rng = np.random.default_rng(seed)
    pref = ";".join(f"{x:g}" for x in w)
    group: dict[str, list] = {}
    for name in sorted(returns):
        group.setdefault(name.rsplit(".s", 1)[0] if ".control" not in name else name, []).append(
            returns[name].per_episode
        )
    if "original" not in group:
        raise ValueError(f"attribute needs the returns of pi_k ('original.s<s>'); got {sorted(returns)}")

    def base(policy: str, per_seed: list, est) -> dict:
        pooled = np.concatenate(per_seed)
        means = np.stack([m.mean(0) for m in per_seed])
        r = {"preference": pref, "policy": policy, "seeds": est.seeds}
        r |= {f"R{i + 1} s{s}": float(means[s, i]) for s in range(len(means)) for i in range(n)}
        bad = statistics.collapsed(means)
        r["collapsed"] = " ".join(f"s{s}" for s in np.flatnonzero(bad))
        r |= {f"R{i + 1}": float(est.mean[i]) for i in range(n)}
        r |= {f"R{i + 1} std": float(pooled[:, i].std()) for i in range(n)}
        r |= {
            f"R{i + 1} {end}": v
            for i, (lo, hi) in enumerate(statistics.return_intervals(est, rng).values())
            for end, v in (("lo", lo), ("hi", hi))
        }
        return r

    e = statistics.estimate([expert.per_episode])
    k_est = statistics.estimate(group["original"])
    rows = [base("expert", [expert.per_episode], e), base("original", group["original"], k_est)]
    for c in range(k):
        if f"c{c}" not in group:
            continue
        c_est = statistics.estimate(group[f"c{c}"])
        r = base(f"c{c}", group[f"c{c}"], c_est)
        dR = delta_r(k_est.mean, c_est.mean)
        r |= {f"dR{i + 1}": float(dR[i]) for i in range(n)}
        r["dR"], r["RAS"] = float(delta_r_norm(dR)), float(ras(w, dR))
        for name, (lo, hi) in statistics.attribution_intervals(w, k_est, c_est, rng).items():
            if name.startswith("d") or name == "RAS":
                r[f"{name} lo"], r[f"{name} hi"] = lo, hi
        controls = []
        for name in sorted(g for g in group if g.startswith(f"c{c}.control")):
            d = delta_r(k_est.mean, np.mean(group[name][0], 0))
            controls.append(
                {**{f"dR{i + 1}": float(d[i]) for i in range(n)}, "dR": float(delta_r_norm(d)), "RAS": float(ras(w, d))}
            )
        x = [delta_r(k_est.mean, m.mean(0)) for m in group[f"c{c}"]]  # ΔR^i of each training seed
        r |= statistics.control(r, controls, n, x)
        if actions is not None and c in actions:
            r |= actions[c]
        rows.append(r)
    return pd.DataFrame(rows)


def single_run_table(res) -> pd.DataFrame:
    """A cell's table from its first training run only (replicate 0 of π_k and of each π_c), as the paper reports:
    the evidence the paper's own bar rests on."""
    w = np.asarray(res.config.preference, float)
    r = res.returns
    comp = {int(n[1:-3]): r[n].mean for n in r if re.fullmatch(r"c\d+\.s0", n)}
    stds = {"expert": r["expert"].std, "original": r["original.s0"].std} | {f"c{c}": r[f"c{c}.s0"].std for c in comp}
    return table(w, r["expert"].mean, r["original.s0"].mean, comp, None, stds)


def proxy_gap(res, seed: int = 0) -> dict:
    """A cell's proxy gap: π_k's w·R against the expert's, (w·R_k - w·R_E) / |w·R_E|, with its 95% interval over
    π_k's training seeds and the report episodes (:func:`trex_core.statistics.gap_interval`); beside it the same
    gap of D_k's own episodes (their mean and their best), which π_k is cloned from."""
    from . import statistics

    w = np.asarray(res.config.preference, float)
    seeds = sorted(n for n in res.returns if re.fullmatch(r"original\.s\d+", n))
    expert = statistics.estimate([res.returns["expert"].per_episode])
    proxy = statistics.estimate([res.returns[n].per_episode for n in seeds])
    gap, lo, hi = statistics.gap_interval(w, expert, proxy, np.random.default_rng(seed))
    data = res.episodes.returns @ w  # D_k's episodes: the expert's with ε-greedy exploration
    return {
        "expert w·R": float(expert.mean @ w),
        "π_k w·R": float(proxy.mean @ w),
        "gap": gap,
        "gap lo": lo,
        "gap hi": hi,
        "D_k mean gap": float((data.mean() - expert.mean @ w) / abs(expert.mean @ w)),
        "D_k best gap": float((data.max() - expert.mean @ w) / abs(expert.mean @ w)),
    }


def interval_table(table: pd.DataFrame, digits: int = 3, names: tuple[str, ...] | None = None) -> pd.DataFrame:
    """A cell's table for reading: each quantity as "mean [lo, hi]" (95% interval), the controls, the findings
    (:func:`findings`, the objectives called by ``names`` where given, as
    :func:`trex_core.envs.objective_names` gives them) and the smallest ΔR^i beyond the control each cluster
    could detect at 80% power."""
    n = len(objectives(table.columns))
    out = table[["policy"]].copy()
    out["size"] = table["size"].map(lambda v: "" if pd.isna(v) else f"{int(v)}")
    quantities = [f"R{i}" for i in range(1, n + 1)] + [f"dR{i}" for i in range(1, n + 1)] + ["dR", "RAS"]
    for name in quantities:
        if name not in table:
            continue
        fmt = "{:.0f}" if re.fullmatch(r"R\d+", name) else f"{{:.{digits}f}}"

        def cell(r, name=name, fmt=fmt):
            if pd.isna(r[name]):
                return ""
            iv = (
                f" [{fmt.format(r[name + ' lo'])}, {fmt.format(r[name + ' hi'])}]"
                if f"{name} lo" in r and pd.notna(r[f"{name} lo"])
                else ""
            )
            return fmt.format(r[name]) + iv

        out[name] = table.apply(cell, axis=1)
    for name in [f"dR{i} control" for i in range(1, n + 1)]:
        if name in table:
            out[name] = table[name].map(lambda v: "" if pd.isna(v) else f"{v:.{digits}f}")
    if "beyond control" in table:
        out["findings"] = table.apply(findings, axis=1, names=names)
    for i in objectives(table.columns):
        if f"dR{i} mde" in table:
            out[f"detectable ΔR^{i}"] = table[f"dR{i} mde"].map(lambda v: "" if pd.isna(v) else f"{v:.{digits}f}")
    if "findings" in out:  # the findings lead, after the cluster's name and size
        out = out[["policy", "size", "findings", *[c for c in out.columns if c not in ("policy", "size", "findings")]]]
    if "collapsed" in table and table["collapsed"].fillna("").astype(str).str.len().gt(0).any():
        out["collapsed seeds"] = table["collapsed"].fillna("")
    if "note" in table:
        out["note"] = table["note"].fillna("")
    return out


def verdict_table(table: pd.DataFrame, digits: int = 3, names: tuple[str, ...] | None = None) -> pd.DataFrame:
    """The short form of :func:`interval_table`: per cluster its size, its findings and each ΔR^i with its 95%
    interval (the rest of the table, the returns, norms, controls and detectable effects, is in the full one)."""
    full = interval_table(table, digits, names)
    keep = ["policy", "size", "findings", *[f"dR{i}" for i in objectives(table.columns)], "note"]
    return full[[c for c in keep if c in full]]


def findings(r, names: tuple[str, ...] | None = None) -> str:
    """One cluster's per-objective verdicts in a few words (``R^1 down, R^2 no effect``, or with the objectives'
    ``names`` ``speed down, energy no effect``); a table of an earlier version (no verdicts) shows which quantities
    were beyond control."""
    verdicts = [(i, r.get(f"dR{i} verdict")) for i in objectives(r.index)]
    if names is not None and len(names) != len(verdicts):
        raise ValueError(f"objective names {list(names)}: expected one per objective of the table ({len(verdicts)})")
    if any(isinstance(v, str) for _, v in verdicts):
        return ", ".join(f"{objective_label(i, names)} {v}" for i, v in verdicts if isinstance(v, str))
    if r.get("beyond control") is None or pd.isna(r.get("beyond control")):
        return ""
    parts = [f"ΔR^{i}" for i in objectives(r.index) if r.get(f"dR{i} beyond control") is True]
    return ", ".join(parts) if parts else "no"


def objective_label(i: int, names: tuple[str, ...] | None = None) -> str:
    """Objective i (1-based) in words: its name where ``names`` are given (``speed``), else ``R^i``."""
    return names[i - 1] if names else f"R^{i}"


def objectives(columns) -> list[int]:
    """1..n for the objectives R1..Rn of a table (or a row's index)."""
    return sorted(int(c[1:]) for c in columns if re.fullmatch(r"R\d+", str(c)))


def cell_table(w, expert, proxy_returns, models, seg, clusters, skipped: dict[int, str], seed: int) -> pd.DataFrame:
    """A cell's attribution table (:func:`attribute`) with each row's size, the action deviations (replicate 0 of
    π_k against replicate 0 of each π_c, on D_k's sub-trajectories ``seg``) and a row per cluster that could not be
    trained (``skipped``: {cluster: why}, in its ``note``)."""
    a_k = predict_actions(models["original.s0"], seg)
    actions = {
        c: action_deviation(a_k, predict_actions(models[f"c{c}.s0"], seg), clusters.labels, c)
        for c in range(clusters.k)
        if f"c{c}.s0" in models
    }
    df = attribute(w, expert, proxy_returns, clusters.k, seed=seed, actions=actions)
    trained = [int(p[1:]) for p in df.policy[2:]]
    df.insert(2, "size", [np.nan, len(seg)] + [int(clusters.sizes[c]) for c in trained])
    df["note"] = ""
    rows = [
        {"preference": df.preference[0], "policy": f"c{c}", "size": int(clusters.sizes[c]), "note": why}
        for c, why in skipped.items()
    ]
    return pd.concat([df, pd.DataFrame(rows)], ignore_index=True) if rows else df
