"""Uncertainty of an attribution: 95% intervals over proxy seeds and report episodes, and the random-removal control.

A proxy's return is noisy twice: its report episodes differ, and a proxy trained
with another seed is another policy. With N training seeds per policy (π_k and
every π_c), R^i = the mean over seeds of the mean over the report episodes.

**Intervals** (:func:`estimate`, :func:`draws`, :func:`interval`). The N seed
means of a policy are independent draws of its expected return; their mean has
standard error ``sd / sqrt(N)`` (the spread of the seed means contains the
episodes' noise too), and (R^1..R^n) is drawn from the multivariate
Student-t with N - 1 degrees of freedom around the mean, with the seed means'
covariance / N (the objectives of one proxy are correlated). ΔR^i, ΔR(c) and
RAS(c) are computed on joint draws of π_k and π_c (one t scale with
Welch-Satterthwaite degrees of freedom), and their 95% interval is
the 2.5-97.5 percentiles of the draws. For a mean this is exactly the
t-interval (coverage 95% for normal seed means: tested on synthetic data); for
the nonlinear ΔR(c) and RAS(c) it is the usual Monte-Carlo propagation; both are norms, so near 0 their draws
are biased upwards and the point estimate (the norm of the mean ΔR^i) can lie below the interval's lower end:
read a small ΔR(c) through its ΔR^i, whose intervals have no such bias (the claims use those). With a
single seed the spread of the report episodes is used instead, and training-seed
variation is not measured (the table says so). This deviates from the paper,
which reports one run and no interval.

**The paper's bar** (:func:`significance`): one training run, |R^i_k - R^i_c| beyond 2 standard errors of the
report episodes. :func:`deviations` applies the control rule to a table with intervals and falls back to it.

**The control** (:func:`control`, :func:`compare`). Removing a cluster of |c| sub-trajectories removes data
too. For each cluster, R random subsets of D_k of the same size are removed and a proxy is trained on the rest (one
seed each): a null distribution of what removing that much data does. Per objective, the cluster's mean ΔR^i over its
N seeds is compared with the prediction interval of one more control; with ΔR^i's interval excluding 0 that is a
finding, *up* or *down* (:func:`verdict`); an equivalence test against :data:`MARGIN` gives *no effect*; anything
else is *undetermined*, with the effect the cell could have detected (``mde``). ΔR(c) and RAS(c), norms, are only
flagged beyond control (their interval's lower end above every control's) when an objective of the cluster moves.
With one control (the quick and smoke profiles) nothing can be decided: every pair is undetermined.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np
import pandas as pd

from .attribution import delta_r, delta_r_norm, objectives, ras

#: the confidence level of every interval
LEVEL = 0.95
#: Monte-Carlo draws per interval
DRAWS = 4000


@dataclass
class Estimate:
    """A policy's mean return and the covariance of that mean, with the degrees of freedom of its t-distribution."""

    mean: np.ndarray  # (n_obj,)
    cov: np.ndarray  # (n_obj, n_obj) covariance of the mean
    dof: int
    seeds: int


def estimate(per_seed: list[np.ndarray]) -> Estimate:
    """From the report returns of each training seed, ``per_seed[s]`` of shape (episodes, n_obj)."""
    per_seed = [np.asarray(x, float) for x in per_seed]
    if not per_seed or any(x.ndim != 2 or len(x) == 0 for x in per_seed):
        raise ValueError(
            f"estimate needs one (episodes, n_obj) array per seed; got shapes {[np.shape(x) for x in per_seed]}"
        )
    means = np.stack([x.mean(0) for x in per_seed])
    if len(means) >= 2:
        return Estimate(means.mean(0), np.atleast_2d(np.cov(means.T)) / len(means), len(means) - 1, len(means))
    episodes = per_seed[0]
    if len(episodes) < 2:
        return Estimate(means[0], np.zeros((means.shape[1],) * 2), 1, 1)
    return Estimate(means[0], np.atleast_2d(np.cov(episodes.T)) / len(episodes), len(episodes) - 1, 1)


def _normal(est: Estimate, rng: np.random.Generator, n: int) -> np.ndarray:
    vals, vecs = np.linalg.eigh((est.cov + est.cov.T) / 2)
    return rng.standard_normal((n, len(est.mean))) @ (vecs * np.sqrt(np.clip(vals, 0.0, None))).T


def _t_scale(dof: float, rng: np.random.Generator, n: int) -> np.ndarray:
    return np.sqrt(dof / rng.chisquare(dof, size=(n, 1)))


def draws(est: Estimate, rng: np.random.Generator, n: int = DRAWS) -> np.ndarray:
    """(n, n_obj) draws of the mean return from its multivariate t."""
    return est.mean + _normal(est, rng, n) * _t_scale(est.dof, rng, n)


def welch_dof(a: Estimate, b: Estimate) -> float:
    """Welch-Satterthwaite degrees of freedom of a - b (on the traces of the covariances)."""
    va, vb = np.trace(a.cov), np.trace(b.cov)
    if va + vb <= 0:
        return float(a.dof + b.dof)
    return float((va + vb) ** 2 / (va**2 / a.dof + vb**2 / b.dof))


def interval(x: np.ndarray, level: float = LEVEL) -> tuple[float, float]:
    lo, hi = np.percentile(np.asarray(x), [50 * (1 - level), 50 * (1 + level)])
    return float(lo), float(hi)


def attribution_intervals(w, k: Estimate, c: Estimate, rng: np.random.Generator) -> dict[str, tuple[float, float]]:
    """95% intervals of π_c's R^i and of ΔR^i, ΔR(c) and RAS(c) against π_k.

    π_k and π_c are drawn jointly with one t scale of Welch-Satterthwaite degrees of freedom (two independent t
    scales with few degrees of freedom each would make the intervals of a difference too wide)."""
    scale = _t_scale(welch_dof(k, c), rng, DRAWS)
    Rk, Rc = k.mean + _normal(k, rng, DRAWS) * scale, c.mean + _normal(c, rng, DRAWS) * scale
    out = {f"R{i + 1}": interval(draws(c, rng)[:, i]) for i in range(len(c.mean))}
    dR = delta_r(Rk, Rc)
    out |= {f"dR{i + 1}": interval(dR[:, i]) for i in range(dR.shape[1])}
    out["dR"] = interval(delta_r_norm(dR))
    out["RAS"] = interval(ras(np.asarray(w, float), dR))
    return out


def gap_interval(w, expert: Estimate, proxy: Estimate, rng: np.random.Generator) -> tuple[float, float, float]:
    """The proxy gap (w·R_k - w·R_E) / |w·R_E| of π_k against the expert, with its 95% interval (joint draws with
    one Welch-Satterthwaite t scale, as :func:`attribution_intervals`)."""
    w = np.asarray(w, float)
    scale = _t_scale(welch_dof(expert, proxy), rng, DRAWS)
    e = (expert.mean + _normal(expert, rng, DRAWS) * scale) @ w
    k = (proxy.mean + _normal(proxy, rng, DRAWS) * scale) @ w
    lo, hi = interval((k - e) / np.abs(e))
    gap = float((proxy.mean @ w - expert.mean @ w) / abs(expert.mean @ w))
    return gap, lo, hi


def return_intervals(est: Estimate, rng: np.random.Generator) -> dict[str, tuple[float, float]]:
    R = draws(est, rng)
    return {f"R{i + 1}": interval(R[:, i]) for i in range(R.shape[1])}


def control(row: dict, controls: list[dict], n_obj: int, per_seed: list[np.ndarray] | None = None) -> dict:
    """The control columns of one cluster's row: ``controls`` holds each random removal's dR1.., dR and RAS,
    ``per_seed`` each training seed's ΔR^1.. of π_c (default: the row's ΔR^i alone).

    Per objective (the findings): ``dR<i> control`` (the controls' mean, what :func:`compare` compares with),
    ``dR<i> control<r>`` (each control), ``dR<i> vs control``, ``dR<i> beyond control``, ``dR<i> mde`` and
    ``dR<i> verdict`` (:func:`verdict`). ΔR(c) and RAS(c) are norms: their intervals cannot contain 0 and are
    biased upwards near it, so they are descriptive; ``beyond control`` and ``RAS beyond control`` are set only
    when an objective moves (up or down) and the norm's interval lies above every control's."""
    if not controls:
        return {"dR control": np.nan, "RAS control": np.nan, "beyond control": None}
    per_seed = [np.array([row[f"dR{i}"] for i in range(1, n_obj + 1)])] if per_seed is None else per_seed
    x = np.stack(per_seed)
    out = {
        "dR control": float(np.mean([c["dR"] for c in controls])),
        "RAS control": float(np.mean([c["RAS"] for c in controls])),
    }
    moves = False
    for i in range(1, n_obj + 1):
        y = np.array([c[f"dR{i}"] for c in controls])
        cmp = compare(x[:, i - 1], y)
        excludes_zero = bool(row[f"dR{i} lo"] > 0 or row[f"dR{i} hi"] < 0)
        v = verdict(excludes_zero, cmp["beyond control"], cmp["no effect"], row[f"dR{i}"])
        moves |= v in ("up", "down")
        out[f"dR{i} control"] = float(y.mean())
        out |= {f"dR{i} control{r}": float(val) for r, val in enumerate(y)}
        out |= {f"dR{i} vs control": cmp["vs control"], f"dR{i} beyond control": cmp["beyond control"]}
        out |= {f"dR{i} mde": cmp["mde"], f"dR{i} verdict": v}
    dR, RAS = np.array([c["dR"] for c in controls]), np.array([c["RAS"] for c in controls])
    out["beyond control"] = bool(moves and row["dR lo"] > dR.max())
    out["RAS beyond control"] = bool(moves and row["RAS lo"] > RAS.max())
    return out


#: the margin of "no effect": an effect beyond the control smaller than this (5% of π_k's return) is negligible
MARGIN = 0.05
#: the power at which :func:`compare` states the smallest detectable effect
POWER = 0.8


def compare(x: np.ndarray, y: np.ndarray, alpha: float = 1 - LEVEL, margin: float = MARGIN) -> dict:
    """One cluster and one objective against its size-matched random removals, the controls as a null
    distribution.

    ``x`` (N,): ΔR^i of π_c for each training seed; ``y`` (R,): ΔR^i of each random removal of the cluster's size
    (each with its own draw and its own training seed). Under the null hypothesis the cluster is like a random
    subset of its size: its removal is one more draw from the controls' distribution, whose spread holds both the
    removal-to-removal and the seed-to-seed variance. The effect beyond the control d = mean(x) - mean(y) is
    compared with the prediction interval of one more control, sd(d) = sd(y) sqrt(1 + 1/R), Student's t with
    R - 1 degrees of freedom: exact when the cluster's own seeds vary as much as a control, conservative when
    they vary less (π_c's N seeds average the seed noise away, not the removal's). π_k's mean cancels in d.
    Measured by simulation (``tests/test_statistics.py``): at most 5% false alarms whatever the two variances.

    * ``beyond control``: |d| / sd(d) beyond the two-sided 1 - alpha quantile;
    * ``no effect``: an equivalence test (two one-sided tests at alpha): d's 1 - 2 alpha interval inside
      (-margin, margin);
    * ``mde``: the smallest |d| detected with probability :data:`POWER` (two-sided alpha).
    """
    from scipy import stats

    x, y = np.asarray(x, float), np.asarray(y, float)
    r = len(y)
    if len(x) < 1 or r < 2:
        return {"vs control": np.nan, "beyond control": None, "no effect": False, "mde": np.nan}
    d, sd, dof = float(x.mean() - y.mean()), float(np.std(y, ddof=1) * np.sqrt(1 + 1 / r)), r - 1
    crit = stats.t.ppf(1 - alpha / 2, dof)
    half = stats.t.ppf(1 - alpha, dof) * sd
    return {
        "vs control": d,
        "beyond control": bool(abs(d) > crit * sd) if sd > 0 else bool(d != 0),
        "no effect": bool(-margin < d - half and d + half < margin),
        "mde": float((crit + stats.t.ppf(POWER, dof)) * sd),
    }


def simulate(n: int, r: int, sigma: float, tau: float, effect: float, reps: int, rng: np.random.Generator) -> float:
    """How often :func:`compare` calls a cluster beyond control when its removal moves ΔR^i by ``effect`` more
    than a random removal of its size does (``effect`` 0: the false-alarm rate): N seeds of π_c share one removal
    (removal-to-removal standard deviation ``tau``) with seed noise ``sigma``; each of the R controls is its own
    removal and seed. All ``reps`` draws at once (the rule of :func:`compare`, vectorised)."""
    from scipy import stats

    x = effect + rng.normal(0, tau, (reps, 1)) + rng.normal(0, sigma, (reps, n))
    y = rng.normal(0, tau, (reps, r)) + rng.normal(0, sigma, (reps, r))
    d = x.mean(1) - y.mean(1)
    sd = y.std(1, ddof=1) * np.sqrt(1 + 1 / r)
    crit = stats.t.ppf(1 - (1 - LEVEL) / 2, r - 1)
    beyond = np.where(sd > 0, np.abs(d) > crit * sd, d != 0)
    return float(beyond.mean())


def spreads(table: pd.DataFrame) -> pd.DataFrame:
    """Per cluster and objective of a cell's table: the seed-to-seed standard deviation of π_c's ΔR^i (from the
    per-seed columns) and the controls' standard deviation (each control its own removal and seed): what
    :func:`simulate` needs, at the cell's own noise. Their difference of variances estimates τ²."""
    k = table[table.policy == "original"].iloc[0]
    rows = []
    for _, row in table[table.policy.str.match(r"c\d+$") & table.dR.notna()].iterrows():
        for i in objectives(table.columns):
            seeds = [row[c] for c in table.columns if re.fullmatch(rf"R{i} s\d+", c) and pd.notna(row[c])]
            ctrl = [
                row[c] for c in table.columns if c.startswith(f"dR{i} control") and c[len(f"dR{i} control") :].isdigit()
            ]
            x = delta_r(k[f"R{i}"], np.asarray(seeds, float)) if len(seeds) > 1 else np.array([np.nan])
            rows.append(
                {
                    "cluster": row.policy,
                    "objective": i,
                    "sigma": float(np.std(x, ddof=1)) if len(seeds) > 1 else np.nan,
                    "control sd": float(np.std(ctrl, ddof=1)) if len(ctrl) > 1 else np.nan,
                }
            )
    return pd.DataFrame(rows)


def verdict(excludes_zero: bool, moved: bool | None, no_effect: bool, direction: float) -> str:
    """A cluster's per-objective finding: ``down`` or ``up`` (objective i's return falls or rises when the
    cluster is removed: ΔR^i's interval excludes 0 and the effect is beyond the control, :func:`compare`),
    ``no effect`` (the equivalence test) or ``undetermined``; ΔR^i > 0 is a fall (ΔR^i = (R_k - R_c) / |R_k|)."""
    if moved and excludes_zero:
        return "down" if direction > 0 else "up"
    return "no effect" if no_effect else "undetermined"


def collapsed(per_seed: np.ndarray, ratio: float = 5.0) -> np.ndarray:
    """Which seeds of one policy collapsed: a seed mean farther from the median of the others than ``ratio``
    times their spread (the median absolute deviation, at least 2% of their median's size), per objective any.
    ``per_seed`` (N, n_obj); with fewer than 3 seeds nothing is marked."""
    m = np.asarray(per_seed, float)
    out = np.zeros(len(m), bool)
    if len(m) < 3:
        return out
    for s in range(len(m)):
        rest = np.delete(m, s, axis=0)
        centre = np.median(rest, 0)
        spread = np.maximum(np.median(np.abs(rest - centre), 0), 0.02 * np.abs(centre))
        out[s] = bool((np.abs(m[s] - centre) > ratio * np.maximum(spread, 1e-12)).any())
    return out


def significance(table: pd.DataFrame, n_episodes: int, z: float = 2.0) -> pd.DataFrame:
    """For every pi_c row: is |R^i_k - R^i_c| larger than z standard errors of the difference (per objective)?"""
    orig = table[table.policy == "original"].iloc[0]
    out = table[table.policy.str.match(r"c\d") & table.R1.notna()].copy()
    for i in objectives(table.columns):
        se = np.sqrt((orig[f"R{i} std"] ** 2 + out[f"R{i} std"] ** 2) / n_episodes)
        out[f"sig{i}"] = (orig[f"R{i}"] - out[f"R{i}"]).abs() > z * np.maximum(se, 1e-9)
    return out


def deviations(table: pd.DataFrame, n_episodes: int) -> pd.DataFrame:
    """The π_c rows with ``sig<i>``: does removing the cluster move objective i? (With verdicts, also ``none<i>``:
    shown to have no effect on it, :func:`verdict`.)

    Tables with intervals and the control (:func:`trex_core.attribution.attribute`): ΔR^i's 95% interval
    excludes 0 *and* ΔR^i is beyond the size-matched random removals. Tables without them (one training run:
    the paper's own kind of evidence): |R^i_k - R^i_c| larger than 2 standard errors of the report episodes
    (:func:`significance`)."""
    if "dR1 lo" not in table or "dR1 beyond control" not in table or table["dR1 beyond control"].isna().all():
        return significance(table, n_episodes)
    out = table[table.policy.str.match(r"c\d+$") & table.R1.notna()].copy()
    for i in objectives(table.columns):
        if f"dR{i} verdict" in out:
            out[f"sig{i}"] = out[f"dR{i} verdict"].isin(["up", "down"])
            out[f"none{i}"] = out[f"dR{i} verdict"] == "no effect"
        else:  # a table of an earlier version (intervals and the control's extremes, no verdicts)
            excludes_zero = (out[f"dR{i} lo"] > 0) | (out[f"dR{i} hi"] < 0)
            out[f"sig{i}"] = excludes_zero & (out[f"dR{i} beyond control"] == True)  # noqa: E712 (object column)
    return out
