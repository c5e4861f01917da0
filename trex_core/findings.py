"""The findings of attributions, computed from their evidence (:mod:`trex_core.evidence`) when a page runs.

For a cluster c and objective i of a cell, ΔR^i = (R̄_k^i - R̄_c^i) / |R̄_k^i| (R̄: the mean over training
seeds of the mean report return). Per training seed, x_s = (R̄_k^i - R^i_{c,s}) / |R̄_k^i| (N seeds of π_c),
y_r = (R̄_k^i - R^i_r) / |R̄_k^i| (R controls: random removals of |c| sub-trajectories, one seed each), and
π_k's own seeds q_s = (R̄_k^i - R^i_{k,s}) / |R̄_k^i|.

**A null model that borrows strength** (:func:`fit`). A pair's own three controls give a variance on 2 degrees
of freedom, which no number of proxies can sharpen, while an environment trains hundreds of proxies whose noise
is one quantity. Following the empirical-Bayes moderation of variances (Smyth 2004, "limma"; its trend and
robust variants, Law et al. 2014 and Phipson et al. 2016), for each environment and objective and for each kind
of proxy separately (the controls, π_c's seeds, π_k's seeds: they do not share one noise: π_c's seeds vary
about twice as much as the controls), the log sample variances of all the environment's pairs are regressed on
the removed fraction f (a straight line, fitted by least absolute deviations so that heavy-tailed pairs do not
drag it), and the spread of their residuals beyond what d degrees of freedom explain gives the prior degrees of
freedom d0. Each pair's variance is shrunk towards the trend:
s̃² = (d0 s0²(f) + d s²) / (d0 + d), on d0 + d degrees of freedom. A pair with a heavy-tailed seed keeps part of
its large variance (the robust fit of the trend and of d0 is the model's treatment of heavy tails: one
collapsed seed widens its own pair, not the environment's prior).

**The test of a cluster against its controls.** Under the null the cluster is one more random removal of its
size: d = x̄ - ȳ has variance Var(x̄) + Ṽ_y / R, with Var(x̄) the larger of a random removal's variance Ṽ_y (a
removal's own effect plus one seed's noise) and π_c's moderated seed variance over N, s̃_x² / N; Student's t
with Welch-Satterthwaite degrees of freedom. A control played as a cluster (N = 1) meets exactly the
exchangeable null, which is how :func:`trex_core.nulls.real_nulls` checks the false alarms. The proxies'
returns are heavier-tailed than the model's t (at the nominal 5% the test calls more real nulls beyond their
controls than 5%: the method page says how many), so the test's level is calibrated per environment on its own
controls played as clusters (:func:`calibrate`): the 5% quantile of their p-values, never above 5%.

**ΔR^i's own interval**: Var(ΔR^i) = s̃_x² / N + s̃_q² / N (π_c's and π_k's moderated seed variances), t with
Welch-Satterthwaite degrees of freedom.

**Labels** (:func:`label`), per cluster and objective:

* ``up`` / ``down``: ΔR^i's 95% interval excludes 0 and the cluster is beyond its controls (ΔR^i > 0 is a fall);
* ``no effect``: an equivalence test on ΔR^i itself (two one-sided tests at 5%): its 90% interval inside
  ±:data:`MARGIN`;
* ``like random removal``: not beyond its controls, and ΔR^i's 95% interval excludes 0: the objective moves, as
  much as random removals of the cluster's size move it;
* ``undetermined``: the rest.

This deviates from the paper, which reports one training run with no interval and no control.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy import optimize, special, stats

from .evidence import Evidence

#: the confidence level of every interval and the test against the controls
LEVEL = 0.95
#: the margin of "no effect": |ΔR^i| below 5% of π_k's return is negligible
MARGIN = 0.05
#: the power at which the smallest detectable effect is stated
POWER = 0.8
#: the verdicts, in the order the pages list them; the decided ones are the first three
LABELS = ("up", "down", "no effect", "like random removal", "undetermined")
DECIDED = LABELS[:3]
#: the kinds of spread the null model estimates: the controls (y), π_c's seeds (x), π_k's seeds (q)
SPREADS = ("y", "x", "q")


def pairs(evidences: dict[str, Evidence], env: dict[str, str] | None = None) -> pd.DataFrame:
    """One row per (attribution, cluster, objective) of trained clusters: ``record``, ``env`` (``env[record]``, or
    the record's first path part), ``cell`` (its first two: environment and preference), ``cluster``,
    ``objective``, ``fraction`` (|c| / |D_k|), ``size``, and the
    arrays ``x`` (π_c's seeds), ``y`` (the controls), ``q`` (π_k's seeds), in ΔR^i units."""
    rows = []
    for rec, ev in evidences.items():
        p = ev.proxies
        k = p[p.kind == "original"]
        for i in range(1, ev.n_obj + 1):
            Rk = float(k[f"R{i}"].mean())
            q = ((Rk - k[f"R{i}"]) / abs(Rk)).to_numpy()
            for c in sorted(p[p.kind == "cluster"].cluster.unique()):
                x = (Rk - p[(p.kind == "cluster") & (p.cluster == c)][f"R{i}"]) / abs(Rk)
                y = (Rk - p[(p.kind == "control") & (p.cluster == c)][f"R{i}"]) / abs(Rk)
                size = ev.sizes[f"c{c}"]
                rows.append(
                    {
                        "record": rec,
                        "env": (env or {}).get(rec, rec.split("/")[0]),
                        "cell": "/".join(rec.split("/")[:2]),
                        "cluster": int(c),
                        "objective": i,
                        "size": size,
                        "fraction": size / ev.n_segments,
                        "x": x.to_numpy(),
                        "y": y.to_numpy(),
                        "q": q,
                    }
                )
    return pd.DataFrame(rows)


@dataclass
class Prior:
    """The moderated variance of one kind of spread in one environment and objective: log s0²(f) = a + b f on
    d0 degrees of freedom (d0 = inf: every pair's variance is the trend's)."""

    a: float
    b: float
    d0: float
    """0: nothing was borrowed (too few variances to fit): a pair keeps its own"""

    def s0(self, f) -> np.ndarray:
        return np.exp(self.a + self.b * np.asarray(f, float))

    def moderate(self, s2, d, f) -> tuple[np.ndarray, np.ndarray]:
        """(s̃², its degrees of freedom) of sample variances ``s2`` on ``d`` degrees of freedom at fraction ``f``."""
        s2, d = np.asarray(s2, float), np.asarray(d, float)
        if np.isinf(self.d0):
            return self.s0(f) * np.ones_like(s2), np.full_like(s2, 1e6)
        if self.d0 == 0:
            return np.where(d > 0, s2, np.nan), d
        return (self.d0 * self.s0(f) + d * np.nan_to_num(s2)) / (self.d0 + d), self.d0 + d


def _trigamma_inverse(v: float) -> float:
    """y with trigamma(y) = v (Smyth 2004, Newton's iteration on 1/trigamma)."""
    if v > 1e7:
        return 1 / np.sqrt(v)
    if v < 1e-6:
        return 1 / v
    y = 0.5 + 1 / v
    for _ in range(50):
        tri = special.polygamma(1, y)
        step = tri * (1 - tri / v) / special.polygamma(2, y)
        y += step
        if -step / y < 1e-8:
            break
    return float(y)


def fit_prior(s2: np.ndarray, d: np.ndarray, f: np.ndarray, cells) -> dict[str, Prior]:
    """{cell: its :class:`Prior`}: the trend and prior degrees of freedom of sample variances ``s2`` on ``d``
    degrees of freedom at removed fractions ``f``, one level per cell (``cells``: each variance's; one level for
    all where there are too few variances for that), one slope in f and one d0 shared (pairs with d = 0 or
    s² = 0 carry no information and are left out)."""
    s2, d, f, cells = *(np.asarray(v, float) for v in (s2, d, f)), np.asarray(cells)
    every = sorted(set(cells))
    ok = (d > 0) & (s2 > 0) & np.isfinite(s2)
    s2, d, f, cells = s2[ok], d[ok], f[ok], cells[ok]
    names = sorted(set(cells))
    if len(s2) < 3:  # nothing to borrow from: each pair keeps its own variance (d0 = 0)
        return dict.fromkeys(every, Prior(np.nan, 0.0, 0.0))
    # too few variances to give each cell its level, or a cell without one: one level for all
    if names != every or (len(names) > 1 and len(s2) < len(names) + 2):
        one = fit_prior(s2, d, f, np.full(len(s2), every[0]))[every[0]]
        return dict.fromkeys(every, one)
    # E[log s²] = log s0² + digamma(d/2) - log(d/2) (s² ~ s0² chi²_d / d)
    z = np.log(s2) - special.digamma(d / 2) + np.log(d / 2)
    X = np.column_stack([cells == c for c in names] + [f]).astype(float)
    m = X.shape[1]
    # least absolute deviations: the median trend, robust to heavy-tailed pairs
    res = optimize.linprog(
        np.r_[np.zeros(m), np.ones(len(z)), np.ones(len(z))],
        A_eq=np.column_stack([X, np.eye(len(z)), -np.eye(len(z))]),
        b_eq=z,
        bounds=[(None, None)] * m + [(0, None)] * (2 * len(z)),
    )
    coef = res.x[:m]
    resid = z - X @ coef
    # the median of log(chi²_d/d) lies below its mean: recentre the median trend on the mean
    shift = float(np.mean(resid))
    resid = resid - shift
    # the residuals' variance (robust: the MAD scaled to a normal sd, squared, with the fitted levels' share of
    # the degrees of freedom put back) beyond sampling's trigamma(d/2)
    spread = (1.4826 * np.median(np.abs(resid - np.median(resid)))) ** 2 * len(z) / max(len(z) - m, 1)
    extra = spread - float(np.mean(special.polygamma(1, d / 2)))
    d0 = 2 * _trigamma_inverse(extra) if extra > 0 else np.inf
    return {c: Prior(float(coef[j] + shift), float(coef[-1]), float(d0)) for j, c in enumerate(names)}


@dataclass
class NullModel:
    """{(cell, objective, spread): :class:`Prior`} for the spreads of :data:`SPREADS`; a cell is an environment
    and preference (its samples of D_k share one level)."""

    priors: dict[tuple[str, int, str], Prior]
    levels: dict[str, float] = field(default_factory=dict)
    """{env: the test's level against the controls}, calibrated on the environment's real nulls
    (:func:`calibrate`); an environment not in it is tested at the nominal 1 - :data:`LEVEL`"""

    def alpha(self, env: str) -> float:
        return self.levels.get(env, 1 - LEVEL)

    def prior(self, cell: str, objective: int, spread: str) -> Prior:
        try:
            return self.priors[(cell, int(objective), spread)]
        except KeyError:
            raise ValueError(
                f"no null model for {cell} objective {objective} ({spread}): fitted for {sorted(self.priors)}"
            ) from None


def _var(a) -> tuple[float, int]:
    a = np.asarray(a, float)
    return (float(np.var(a, ddof=1)), len(a) - 1) if len(a) > 1 else (np.nan, 0)


def fit(pairs_: pd.DataFrame, calibrated: bool = True) -> NullModel:
    """The null model of every environment and objective in ``pairs_`` (:func:`pairs`): the priors, and with
    ``calibrated`` the levels :func:`calibrate` finds on the environment's controls."""
    priors = {}
    for (_, i), g in pairs_.groupby(["env", "objective"]):
        for spread in SPREADS:
            v = np.array([_var(a) for a in g[spread]])
            # π_k's seeds are one sample per attribution, repeated on each of its pairs: count them once
            keep = ~g.record.duplicated().to_numpy() if spread == "q" else np.ones(len(g), bool)
            f = np.zeros(keep.sum()) if spread == "q" else g.fraction.to_numpy()
            for cell, prior in fit_prior(v[keep, 0], v[keep, 1], f, g.cell.to_numpy()[keep]).items():
                priors[(cell, int(i), spread)] = prior
    model = NullModel(priors)
    if calibrated:
        model.levels = calibrate(played(pairs_, model))
    return model


def played(pairs_: pd.DataFrame, model: NullModel) -> pd.DataFrame:
    """Every control of ``pairs_`` played as a cluster against its pair's other controls under ``model`` (fitted
    with it): one row per (pair, control) with ``env``, ``record`` and the test's ``p``."""
    rows = []
    for _, row in pairs_.iterrows():
        y = np.asarray(row["y"], float)
        for j in range(len(y) if len(y) >= 3 else 0):
            out = judge({**row.to_dict(), "x": y[[j]], "y": np.delete(y, j)}, model, alpha=1 - LEVEL)
            rows.append({"env": row["env"], "record": row["record"], "p": out["p"]})
    return pd.DataFrame(rows, columns=["env", "record", "p"])


def calibrate(nulls: pd.DataFrame, level: float = LEVEL) -> dict[str, float]:
    """{env: the level of the test against the controls}: the 1 - ``level`` quantile of the p-values of the
    environment's controls played as clusters (``nulls``: ``env`` and ``p`` per control), never above the nominal
    1 - ``level``: the test then calls at most 1 - ``level`` of the real nulls beyond their controls, whatever
    the tails of the proxies' returns (a model that is right gets its nominal level back)."""
    return {
        env: float(min(1 - level, np.quantile(g.p.dropna(), 1 - level))) for env, g in nulls.groupby("env") if len(g)
    }


def _welch(parts: list[tuple[float, float]]) -> float:
    """Welch-Satterthwaite degrees of freedom of a sum of variances [(v, dof)]."""
    total = sum(v for v, _ in parts)
    return float(total**2 / sum(v**2 / d for v, d in parts if v > 0)) if total > 0 else 1e6


def judge(row, model: NullModel, level: float = LEVEL, margin: float = MARGIN, alpha: float | None = None) -> dict:
    """One pair's statistics and label (:data:`LABELS`) under ``model``; ``row`` a row of :func:`pairs`. ΔR^i's
    interval is at ``level``; the test against the controls at ``alpha`` (default: the model's level for the
    pair's environment, :meth:`NullModel.alpha`)."""
    x, y, q = (np.asarray(row[s], float) for s in ("x", "y", "q"))
    n, r, f = len(x), len(y), row["fraction"]
    test = model.alpha(row["env"]) if alpha is None else alpha
    alpha = 1 - level
    out = {"dR": float(x.mean()), "control": float(y.mean()) if r else np.nan}
    sx, dx = model.prior(row["cell"], row["objective"], "x").moderate(*_var(x), f)
    sq, dq = model.prior(row["cell"], row["objective"], "q").moderate(*_var(q), 0.0)
    v_dr, dof_dr = float(sx / n + sq / len(q)), _welch([(sx / n, dx), (sq / len(q), dq)])
    half = stats.t.ppf(1 - alpha / 2, dof_dr) * np.sqrt(v_dr)
    half90 = stats.t.ppf(1 - alpha, dof_dr) * np.sqrt(v_dr)
    out |= {"lo": out["dR"] - half, "hi": out["dR"] + half}
    excludes_zero = bool(out["lo"] > 0 or out["hi"] < 0)
    no_effect = bool(-margin < out["dR"] - half90 and out["dR"] + half90 < margin)
    beyond, mde, z = None, np.nan, np.nan
    if not np.isfinite(v_dr):
        excludes_zero = no_effect = False
    if r >= 1:
        sy, dy = model.prior(row["cell"], row["objective"], "y").moderate(*_var(y), f)
        own = (float(sy), float(dy)) if n == 1 or sy >= sx / n else (float(sx / n), float(dx))
        parts = [own, (float(sy / r), float(dy))]
        sd, dof = float(np.sqrt(sum(v for v, _ in parts))), _welch(parts)
        d = out["dR"] - out["control"]
        crit = stats.t.ppf(1 - test / 2, dof)
        z = d / sd if sd > 0 else np.inf * np.sign(d)
        beyond = bool(abs(z) > crit) if np.isfinite(sd) else None
        mde = float((crit + stats.t.ppf(POWER, dof)) * sd) if np.isfinite(sd) else np.nan
        out |= {"vs control": d, "sd": sd, "dof": dof, "p": float(2 * stats.t.sf(abs(z), dof)), "alpha": test}
    out |= {"z": float(z), "beyond": beyond, "mde": mde, "excludes zero": excludes_zero, "no effect": no_effect}
    out["label"] = label(excludes_zero, beyond, no_effect, out["dR"])
    return out


def label(excludes_zero: bool, beyond: bool | None, no_effect: bool, direction: float) -> str:
    """A pair's verdict (:data:`LABELS`; see the module's docstring): the order of the tests is the order of the
    labels."""
    if beyond and excludes_zero:
        return "down" if direction > 0 else "up"
    if no_effect:
        return "no effect"
    if beyond is False and excludes_zero:
        return "like random removal"
    return "undetermined"


def decide(pairs_: pd.DataFrame, model: NullModel | None = None) -> pd.DataFrame:
    """Every pair of ``pairs_`` judged (:func:`judge`) under ``model`` (default: fitted on ``pairs_`` itself)."""
    model = fit(pairs_) if model is None else model
    judged = pd.DataFrame([judge(row, model) for _, row in pairs_.iterrows()], index=pairs_.index)
    return pd.concat([pairs_[["record", "env", "cell", "cluster", "objective", "size", "fraction"]], judged], axis=1)


def _estimate(seed_means: np.ndarray):
    """A policy's :class:`trex_core.statistics.Estimate` from its training seeds' mean returns (N, n_obj)."""
    from .statistics import Estimate

    m = np.atleast_2d(np.asarray(seed_means, float))
    if len(m) < 2:
        return Estimate(m[0], np.zeros((m.shape[1],) * 2), 1, 1)
    return Estimate(m.mean(0), np.atleast_2d(np.cov(m.T)) / len(m), len(m) - 1, len(m))


def table(ev: Evidence, judged: pd.DataFrame, seed: int = 0) -> pd.DataFrame:
    """An attribution's table (the columns of :func:`trex_core.attribution.attribute`'s), computed from its
    evidence ``ev`` and its pairs as :func:`decide` judged them (``judged``: the rows of this attribution):
    per-seed returns, R^i with their 95% t-intervals over the seeds, ΔR^i with the interval and verdict of
    :func:`judge`, the norms ΔR(c) and RAS(c) with Monte-Carlo intervals (:mod:`trex_core.statistics`), each
    control's ΔR^i and the action deviations. ``R<i> std`` (the report episodes' spread) is the expert's only
    where the per-episode returns were not recorded."""
    from . import statistics
    from .attribution import delta_r, delta_r_norm, ras

    w = np.asarray(ev.preference, float)
    n = ev.n_obj
    pref = ";".join(f"{x:g}" for x in w)
    p = ev.proxies
    cols = [f"R{i}" for i in range(1, n + 1)]
    rng = np.random.default_rng(seed)

    def seeds_of(sel) -> np.ndarray:
        return p[sel].sort_values("replicate")[cols].to_numpy()

    def base(policy: str, m: np.ndarray, std=None) -> dict:
        est = _estimate(m)
        r = {"preference": pref, "policy": policy, "seeds": len(m)}
        r |= {f"R{i + 1} s{s}": float(m[s, i]) for s in range(len(m)) for i in range(n)}
        r["collapsed"] = " ".join(f"s{s}" for s in np.flatnonzero(statistics.collapsed(m)))
        r |= {f"R{i + 1}": float(est.mean[i]) for i in range(n)}
        r |= {f"R{i + 1} std": float(std[i]) if std is not None else np.nan for i in range(n)}
        if len(m) > 1:
            half = stats.t.ppf(1 - (1 - LEVEL) / 2, len(m) - 1) * np.sqrt(np.diag(est.cov))
            r |= {f"R{i + 1} lo": float(est.mean[i] - half[i]) for i in range(n)}
            r |= {f"R{i + 1} hi": float(est.mean[i] + half[i]) for i in range(n)}
        return r

    def spread(name: str):
        if ev.per_episode is None:
            return None
        sel = [j for j, x in enumerate(ev.names) if x.startswith(name + ".s")]
        return ev.per_episode[sel].reshape(-1, n).std(0)

    rows = [base("expert", ev.expert_mean[None], ev.expert_std)]
    rows[0]["seeds"] = 1
    mk = seeds_of(p.kind == "original")
    rows.append({"size": ev.n_segments, **base("original", mk, spread("original"))})
    k_est = _estimate(mk)
    for c in sorted(int(x[1:]) for x in ev.sizes):
        name = f"c{c}"
        sel = (p.kind == "cluster") & (p.cluster == c)
        if not sel.any():
            rows.append({"preference": pref, "policy": name, "size": ev.sizes[name], "note": ev.notes.get(name)})
            continue
        mc = seeds_of(sel)
        r = {"size": ev.sizes[name], **base(name, mc, spread(name))}
        c_est = _estimate(mc)
        dR = delta_r(k_est.mean, c_est.mean)
        r |= {f"dR{i + 1}": float(dR[i]) for i in range(n)}
        r["dR"], r["RAS"] = float(delta_r_norm(dR)), float(ras(w, dR))
        for key, (lo, hi) in statistics.attribution_intervals(w, k_est, c_est, rng).items():
            if key in ("dR", "RAS"):
                r[f"{key} lo"], r[f"{key} hi"] = lo, hi
        ctrl = p[(p.kind == "control") & (p.cluster == c)].sort_values("replicate")
        dc = delta_r(k_est.mean, ctrl[cols].to_numpy())
        moves = False
        for i in range(1, n + 1):
            j = judged[(judged.cluster == c) & (judged.objective == i)].iloc[0]
            r[f"dR{i} lo"], r[f"dR{i} hi"] = float(j["lo"]), float(j["hi"])
            if len(dc):
                r[f"dR{i} control"] = float(dc[:, i - 1].mean())
                r |= {f"dR{i} control{s}": float(v) for s, v in zip(ctrl.replicate, dc[:, i - 1])}
            r |= {f"dR{i} vs control": j.get("vs control", np.nan), f"dR{i} beyond control": j["beyond"]}
            r |= {f"dR{i} mde": j["mde"], f"dR{i} verdict": j["label"]}
            moves |= j["label"] in ("up", "down")
        if len(dc):
            norms, shifts = delta_r_norm(dc), ras(w, dc)
            r["dR control"], r["RAS control"] = float(norms.mean()), float(shifts.mean())
            r["beyond control"] = bool(moves and r["dR lo"] > norms.max())
            r["RAS beyond control"] = bool(moves and r["RAS lo"] > shifts.max())
        r |= ev.actions.get(name, {})
        r["note"] = ev.notes.get(name)
        rows.append(r)
    return pd.DataFrame(rows)
