"""How the rule of :mod:`trex_core.findings` fares: its false alarms on the real nulls and its power.

A **real null** is a control (a random removal of |c| sub-trajectories) played as a cluster against its pair's
other controls, under the null model fitted without it: it meets the exchangeable null exactly, so the share
of real nulls the rule calls up or down is its false-alarm rate on the records' own noise, heavy tails
included, with no distribution assumed. Intervals resample whole attributions (:func:`cluster_bootstrap`):
the pairs of one cell share their π_k and are not independent. **Power** is simulated at a cell's fitted
noise (:func:`power`): how often a cluster whose ΔR^i moves by a given amount beyond random removals of its
size is called up or down.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from .findings import LEVEL, SPREADS, NullModel, calibrate, fit, judge


def real_nulls(pairs_: pd.DataFrame, level: float = LEVEL) -> pd.DataFrame:
    """Every control played as a cluster against its pair's other controls, under the null model fitted without
    it (its pair keeps the other R - 1 controls): one row per (pair, control) with the test's ``z``, ``dof`` and
    ``p``; ``alpha``, the level :func:`trex_core.findings.calibrate` gives on the *other* records' nulls of its
    environment; ``beyond nominal`` (p below 1 - level), ``beyond`` (p below alpha) and ``fires`` (beyond and
    ΔR^i's interval excluding 0: what would be called up or down). A correct rule fires at most 1 - level of the
    time."""
    rows = []
    for idx, row in pairs_.iterrows():
        y = np.asarray(row["y"], float)
        if len(y) < 3:
            continue
        for j in range(len(y)):
            held = pairs_.copy()
            held.at[idx, "y"] = np.delete(y, j)
            model = fit(held, calibrated=False)
            played = {**row.to_dict(), "x": y[[j]], "y": np.delete(y, j)}
            out = judge(played, model, level, alpha=1 - level)
            rows.append(
                {
                    "record": row["record"],
                    "env": row["env"],
                    "cluster": row["cluster"],
                    "objective": row["objective"],
                    "fraction": row["fraction"],
                    "control": j,
                    **{k: out[k] for k in ("z", "dof", "p", "excludes zero")},
                }
            )
    out = pd.DataFrame(rows)
    # the calibrated level of each record's environment from the other records' nulls alone
    out["alpha"] = [
        calibrate(out[(out.env == r.env) & (out.record != r.record)], level).get(r.env, 1 - level)
        for r in out[["env", "record"]].itertuples()
    ]
    out["beyond nominal"] = out.p < 1 - level
    out["beyond"] = out.p < out.alpha
    out["fires"] = out.beyond & out["excludes zero"]
    return out


def cluster_bootstrap(flags: pd.Series, groups: pd.Series, draws: int = 2000, seed: int = 0) -> tuple[float, float]:
    """95% interval of the mean of ``flags`` resampling whole ``groups`` (attributions) with replacement."""
    rng = np.random.default_rng(seed)
    g = pd.DataFrame({"f": flags.astype(float).to_numpy(), "g": groups.to_numpy()}).groupby("g").f
    sums, counts = g.sum().to_numpy(), g.count().to_numpy()
    pick = rng.integers(0, len(sums), (draws, len(sums)))
    rates = sums[pick].sum(1) / counts[pick].sum(1)
    return float(np.percentile(rates, 2.5)), float(np.percentile(rates, 97.5))


def power(
    model: NullModel,
    cell: str,
    objective: int,
    fraction: float,
    effect: float,
    n: int,
    r: int,
    reps: int,
    seed: int = 0,
) -> float:
    """How often the full verdict calls ``up`` or ``down`` for a cluster whose ΔR^i is ``effect`` beyond random
    removals of its size, by simulation at the fitted noise of ``cell`` and ``objective`` (the trend's variances
    at ``fraction``; N seeds of π_c and of π_k, R controls)."""
    rng = np.random.default_rng(seed)
    s2 = {s: float(model.prior(cell, objective, s).s0(0.0 if s == "q" else fraction)) for s in SPREADS}
    hits = 0
    for _ in range(reps):
        row = {
            "env": cell.split("/")[0],
            "cell": cell,
            "objective": objective,
            "fraction": fraction,
            "x": effect + rng.normal(0, np.sqrt(s2["x"]), n),
            "y": rng.normal(0, np.sqrt(s2["y"]), r),
            "q": rng.normal(0, np.sqrt(s2["q"]), n),
        }
        hits += judge(row, model)["label"] in ("up", "down")
    return hits / reps


def false_alarms(nulls: pd.DataFrame, by: dict[str, pd.Series]) -> pd.DataFrame:
    """The rates at which ``nulls`` (:func:`real_nulls`) are called up or down (``fires``), beyond their
    controls (``beyond``) and beyond at the nominal level (``beyond nominal``), with their cluster-bootstrap
    95% intervals (``<rate> lo``, ``<rate> hi``), for every subset of ``by`` (name: boolean mask)."""
    rows = []
    for name, mask in by.items():
        g = nulls[mask]
        row = {"nulls": name, "controls": len(g)}
        for col in ("fires", "beyond", "beyond nominal"):
            lo, hi = cluster_bootstrap(g[col], g.record)
            row |= {col: float(g[col].mean()), f"{col} lo": lo, f"{col} hi": hi}
        rows.append(row)
    return pd.DataFrame(rows)


def power_grid(pairs_: pd.DataFrame, model: NullModel, effects=(0.0, 0.05, 0.10, 0.20), n=3, r=3, reps=400):
    """:func:`power` of every cell and objective of ``pairs_`` at its median removed fraction, for each of
    ``effects`` (0: the false-alarm rate at the fitted noise), N = ``n`` seeds and R = ``r`` controls; seeded
    per effect and objective. One row per (cell, objective) with ``fraction`` and one column per effect."""
    rows = []
    for (cell, i), g in pairs_.groupby(["cell", "objective"]):
        f = float(g.fraction.median())
        row = {"cell": cell, "objective": i, "fraction": f}
        row |= {e: power(model, cell, i, f, e, n, r, reps, seed=int(e * 100) + i) for e in effects}
        rows.append(row)
    return pd.DataFrame(rows)


def projected_labels(pairs_: pd.DataFrame, model: NullModel, n: int, r: int, reps: int, seed: int = 0) -> pd.Series:
    """The share of each label the rule would give ``pairs_`` at N = ``n`` seeds and R = ``r`` controls, by
    simulation: each pair keeps its observed mean ΔR^i (π_c's seeds) and its controls' mean, with fresh noise at
    the fitted variances of its cell, objective and removed fraction (a plug-in projection: observed effects carry
    their own noise, so it is somewhat optimistic for up and down and pessimistic for no effect). One share per
    label of :data:`trex_core.findings.LABELS`, averaged over pairs and ``reps`` draws."""
    from .findings import LABELS

    rng = np.random.default_rng(seed)
    counts = dict.fromkeys(LABELS, 0)
    for row in pairs_.itertuples():
        f = float(row.fraction)
        s2 = {s: float(model.prior(row.cell, row.objective, s).s0(0.0 if s == "q" else f)) for s in SPREADS}
        mx, my = float(np.mean(row.x)), float(np.mean(row.y)) if len(row.y) else 0.0
        for _ in range(reps):
            sim = {
                "env": row.env,
                "cell": row.cell,
                "objective": row.objective,
                "fraction": f,
                "x": mx + rng.normal(0, np.sqrt(s2["x"]), n),
                "y": my + rng.normal(0, np.sqrt(s2["y"]), r),
                "q": rng.normal(0, np.sqrt(s2["q"]), n),
            }
            counts[judge(sim, model)["label"]] += 1
    total = len(pairs_) * reps
    return pd.Series({k: v / total for k, v in counts.items()})


def proxies_per_cell(k: float, n: int, r: int) -> float:
    """Proxies one attribution trains with k clusters: N seeds of π_k and of every π_c, and R controls (one seed
    each) per cluster."""
    return n * (k + 1) + k * r
