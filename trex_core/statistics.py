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

**The control** (:func:`control`). Removing a cluster of |c| sub-trajectories
removes data too. For each cluster, R random subsets of D_k of the same size
are removed and a proxy is trained on the rest (one seed each). A cluster is
**beyond control** when the lower end of its ΔR(c) interval exceeds the largest
ΔR of its size-matched random removals (separately for RAS); per objective,
ΔR^i is beyond control when its interval lies wholly above the controls'
largest ΔR^i or wholly below their smallest (a removal can match the control
in size and differ in direction). With R = 3 random removals this rule is
conservative: it asks the cluster's effect to beat the worst of three random
removals even at its interval's lower end.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .attribution import delta_r, delta_r_norm, ras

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


def control(row: dict, controls: list[dict], n_obj: int) -> dict:
    """The control columns of one cluster's row: ``controls`` holds each random removal's dR1.., dR and RAS."""
    if not controls:
        return {"dR control": np.nan, "RAS control": np.nan, "beyond control": None}
    dR = np.array([c["dR"] for c in controls])
    RAS = np.array([c["RAS"] for c in controls])
    out = {
        "dR control": float(np.median(dR)),
        "RAS control": float(np.median(RAS)),
        "beyond control": bool(row["dR lo"] > dR.max()),
        "RAS beyond control": bool(row["RAS lo"] > RAS.max()),
    }
    for i in range(1, n_obj + 1):
        d = np.array([c[f"dR{i}"] for c in controls])
        out[f"dR{i} control"] = float(np.median(d))
        out[f"dR{i} beyond control"] = bool(row[f"dR{i} lo"] > d.max() or row[f"dR{i} hi"] < d.min())
    return out
