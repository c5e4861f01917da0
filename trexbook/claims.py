"""The paper's qualitative claims, each checked as a pattern of our cells' tables, with a verdict and why.

A claim reads one or more cells; it is *reproduced* when the pattern holds by the per-objective verdicts of
:func:`trex_core.statistics.deviations` (up or down: ΔR^i's 95% interval excludes 0 and the move is beyond the
size-matched random removals; on a single run: 2 standard errors, the paper's kind of evidence), *not reproduced*
when it does not, and *inconclusive* when a cell is missing, when its proxy π_k is further from the expert than the
paper's furthest π_k was (:func:`trex_core.paper.proxy_gap_limit`), whichever way the verdict points, or, for a
claim of absence ("no cluster deviates", "insensitive"), when some cluster concerned is neither shown to move nor
shown to have no effect (the equivalence test of :func:`trex_core.statistics.compare`): absence is read off
evidence, not off its lack. :func:`over_samples` judges a claim over several samples of D_k by a rule fixed in
advance. The patterns do not depend on how clusters are numbered. No other threshold is typed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from trex_core import paper
from trex_core.statistics import deviations


def _cell(env: str, pref: str) -> str:
    """A cell as a reader names it: MO-HalfCheetah (0.5, 0.5)."""
    return f"{paper.NAMES.get(env, env)} ({', '.join(f'{x:g}' for x in paper.weights(pref))})"


def _count(n: int, one: str, many: str) -> str:
    """The start of a sentence that counts: "No cluster moves", "1 cluster moves", "3 clusters move"."""
    return f"No {one}" if n == 0 else f"{n} {one if n == 1 else many}"


@dataclass
class Claim:
    text: str
    verdict: str
    why: str
    cells: tuple = ()
    """The (env, "w1;w2") cells whose tables the claim reads."""


def check(results: dict[tuple[str, str], pd.DataFrame], n_episodes: int, gap_limit: float | None = None) -> list[Claim]:
    """Check the paper's qualitative claims against our tables, with :func:`deviations` as the bar.

    ``results``: {(env short name, "0.5;0.5"): attribution table}. A claim whose cells are missing, or whose
    proxy gap (|w·R_k - w·R_E| / |w·R_E|) exceeds ``gap_limit`` (default :func:`trex_core.paper.proxy_gap_limit`), is
    inconclusive. No other threshold: a deviation is what :func:`deviations` says.
    """
    gap_limit = paper.proxy_gap_limit() if gap_limit is None else gap_limit
    out = []

    def gap(df):
        w = paper.weights(df.preference.iloc[0])
        e, o = (df[df.policy == p][["R1", "R2"]].values[0] @ w for p in ("expert", "original"))
        return abs(o - e) / abs(e)

    def check(text, cells, test):
        have = [(k, results[k]) for k in cells if k in results]
        if len(have) < len(cells):
            missing = [_cell(e, p) for e, p in cells if (e, p) not in results]
            out.append(Claim(text, "inconclusive", f"Not run: {', '.join(missing)}.", tuple(cells)))
            return
        bad = [f"{_cell(e, p)} ({gap(df):.0%})" for (e, p), df in have if gap(df) > gap_limit]
        verdict, why = test({k: deviations(df, n_episodes) for k, df in have})
        if bad:
            verdict = "inconclusive"
            why += f" The proxy π_k is further from the expert than the paper's ever was in {', '.join(bad)}."
        out.append(Claim(text, verdict, why, tuple(cells)))

    def contrary(sig):
        df = sig[("halfcheetah", "0.5;0.5")]
        hit = df[df.sig1 & df.sig2 & (np.sign(df.dR1) != np.sign(df.dR2))]
        if len(hit):
            names = ", ".join(f"{r.policy} (ΔR^1 {r.dR1:+.3f}, ΔR^2 {r.dR2:+.3f})" for _, r in hit.iterrows())
            return (
                "reproduced",
                f"Removing {names} moves the two objectives in opposite directions, both beyond the bar.",
            )
        return (
            "not reproduced",
            f"No cluster moves speed and energy in opposite directions beyond the bar (the largest ΔR(c) is "
            f"{df.dR.max():.3f}).",
        )

    check(
        "HalfCheetah at (0.5, 0.5): some clusters cause contrary deviations (one objective up, the other down).",
        [("halfcheetah", "0.5;0.5")],
        contrary,
    )

    def absent(sig, objectives):
        """A claim of absence on ``objectives``: not reproduced when a cluster moves one, reproduced only when every
        cluster is shown to have no effect on each (tables with verdicts), else inconclusive."""
        parts, moved, open_, pairs = [], False, [], 0
        for (e, p), df in sig.items():
            s = df[np.logical_or.reduce([df[f"sig{i}"] for i in objectives])]
            moved |= bool(len(s))
            parts.append(f"{len(s)} of {len(df)} in {_cell(e, p)}")
            pairs += len(df) * len(objectives)
            if all(f"none{i}" in df for i in objectives):
                for i in objectives:
                    open_ += list(df.loc[~df[f"sig{i}"] & ~df[f"none{i}"], f"dR{i} mde"])
        said = f"Clusters that move an objective beyond the bar: {', '.join(parts)}."
        if moved:
            return "not reproduced", said
        if open_:
            mde = pd.Series(open_, dtype=float).dropna()
            sizes = f", {mde.min():.2f} to {mde.max():.2f}," if len(mde) else ""
            return "inconclusive", (
                f"No cluster moves, but {len(open_)} of the {pairs} (cluster, objective) pairs are not shown to have "
                f"no effect: their smallest detectable effects{sizes} are above the equivalence margin."
            )
        return "reproduced", said

    def flat(sig):
        return absent(sig, (1, 2))

    check(
        "At (0.75, 0.25) no cluster deviates significantly in HalfCheetah and Swimmer.",
        [("halfcheetah", "0.75;0.25"), ("swimmer", "0.75;0.25")],
        flat,
    )

    def insensitive(sig):
        m = max(float(df.dR2.abs().max()) for df in sig.values())
        hits = sum(int(df.sig2.sum()) for df in sig.values())
        verdict, why = absent(sig, (2,))
        said = f"{_count(hits, 'Swimmer cluster moves', 'Swimmer clusters move')} energy beyond the bar; the largest"
        return verdict, f"{said} |ΔR^2| is {m:.3f}." + (f" {why}" if verdict == "inconclusive" else "")

    check(
        "Swimmer's second objective (energy) is insensitive to removing any cluster.",
        [("swimmer", p) for p in ("0.25;0.75", "0.5;0.5", "0.75;0.25")],
        insensitive,
    )

    def both_down(sig):
        hits = [
            f"{r.policy} of {_cell(e, p)} (ΔR^1 {r.dR1:+.3f}, ΔR^2 {r.dR2:+.3f})"
            for (e, p), df in sig.items()
            for _, r in df.iterrows()
            if r.sig1 and r.sig2 and r.dR1 > 0 and r.dR2 > 0
        ]
        if hits:
            return "reproduced", f"Removing {', '.join(hits)} lowers both objectives beyond the bar."
        return "not reproduced", "No Ant cluster lowers both objectives beyond the bar."

    check(
        "Ant: there are clusters whose removal lowers both objectives (a sign of data quality, not trade-off).",
        [("ant", p) for p in ("0.25;0.75", "0.5;0.5", "0.75;0.25")],
        both_down,
    )
    return out


#: a claim's verdict in a sample of D_k that lacks a cell it reads (:func:`per_sample`)
NOT_SAMPLED = "not sampled"


def per_sample(samples: dict[int, dict], n_episodes: int) -> pd.DataFrame:
    """Every claim judged on each sample of D_k (``samples``: {sampling seed: {cell: table}}) and over them
    (:func:`over_samples`): one row per claim with the headline verdict, ``x of n`` samples reproduced, the verdict
    in each sample (``seed <s>``; ``not sampled`` where the sample lacks a cell the claim reads, which is not counted)
    and why, in the first sample."""
    if not samples:
        raise ValueError("per_sample needs at least one sample of D_k")
    seeds = sorted(samples)
    checked = {s: check(samples[s], n_episodes) for s in seeds}
    rows = []
    for i, first in enumerate(checked[seeds[0]]):
        per = {
            f"seed {s}": checked[s][i].verdict if all(c in samples[s] for c in first.cells) else NOT_SAMPLED
            for s in seeds
        }
        verdict, x = over_samples([v for v in per.values() if v != NOT_SAMPLED] or [per[f"seed {seeds[0]}"]])
        rows.append({"claim": first.text, "verdict": verdict, "samples": x, **per, "why": first.why})
    return pd.DataFrame(rows)


def over_samples(verdicts: list[str]) -> tuple[str, str]:
    """A claim's headline verdict over several samples of D_k, by the rule fixed before looking: *reproduced* when
    it is reproduced in every sample, *not reproduced* when it is not reproduced in every sample, *unstable* when
    it is reproduced in some and not in others, else *inconclusive* (some sample cannot tell and the others agree);
    with ``x of n`` (the samples in which it is reproduced)."""
    if not verdicts:
        raise ValueError("over_samples needs the claim's verdict in at least one sample")
    x, n = sum(v == "reproduced" for v in verdicts), len(verdicts)
    if x == n:
        return "reproduced", f"{x} of {n}"
    if all(v == "not reproduced" for v in verdicts):
        return "not reproduced", f"{x} of {n}"
    if x and "not reproduced" in verdicts:
        return "unstable", f"{x} of {n}"
    return "inconclusive", f"{x} of {n}"


def changes(before: pd.DataFrame, after: pd.DataFrame, labels: tuple[str, str] = ("before", "after")) -> pd.DataFrame:
    """Two :func:`per_sample` tables of the same claims (two sets of records: the first experts' and the round's)
    side by side: per claim, each one's verdict and samples under ``labels``, and whether the verdict changed
    ("yes" or "no", as a reader reads it)."""
    a, b = (t.set_index("claim")[["verdict", "samples"]] for t in (before, after))
    out = a.join(b, lsuffix=f" ({labels[0]})", rsuffix=f" ({labels[1]})", how="outer")
    out = out.reindex([*a.index, *b.index.difference(a.index, sort=False)]).reset_index()  # the claims' order
    differs = out[f"verdict ({labels[0]})"] != out[f"verdict ({labels[1]})"]
    out["changed"] = differs.map({True: "yes", False: "no"})
    return out
