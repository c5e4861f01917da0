"""The book's answer in words: page 1's *Result* paragraph, the caveat on our experts and the legend of the claims'
verdicts, each computed from the records when the page executes (no number is typed here).

Every count, share and effect size below is read off the attribution tables (their ``dR<i> verdict`` columns, the
rule of :mod:`trex_core.findings`), the claims table (:func:`trexbook.claims.per_sample`) and the audit of the
paper's own tables (:func:`trexbook.audit.audit`); the objectives are named as the environments name them
(:func:`trex_core.envs.objective_names`).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from trex_core import envs, findings, paper

from .present import cell_link
from .profiles import cell_title

#: what a claim's verdict over the samples of D_k means (:func:`trexbook.claims.over_samples`'s rule), for the legend
VERDICTS = {
    "reproduced": "the pattern the paper describes holds in every sample of $D_k$",
    "not reproduced": "it fails in every sample",
    "unstable": "it holds in some samples and fails in others",
    "inconclusive": (
        "some sample cannot tell (a cluster neither shown to move nor shown to have no effect, where the claim is "
        "one of absence; or a proxy further from the expert than the paper's furthest), and the others agree"
    ),
}


def pairs(cells: dict) -> pd.DataFrame:
    """One row per (cell, cluster, objective) of the attribution tables ``cells`` ({(env, "w1;w2"): record}):
    the verdict, ΔR^i with its interval, and the cluster's share of D_k."""
    rows = []
    for (env, pref), rec in cells.items():
        t = rec.table
        whole = float(t[t.policy == "original"]["size"].iloc[0])
        for _, r in t[t.policy.str.match(r"c\d+$")].iterrows():
            for i, name in enumerate(envs.objective_names(env), start=1):
                rows.append(
                    {
                        "env": env,
                        "preference": pref,
                        "cluster": r.policy,
                        "objective": name,
                        "verdict": r[f"dR{i} verdict"],
                        "dR": r[f"dR{i}"],
                        "lo": r[f"dR{i} lo"],
                        "hi": r[f"dR{i} hi"],
                        "share": r["size"] / whole,
                    }
                )
    return pd.DataFrame(rows)


def _pct(x: float) -> str:
    """A share of π_k's return as a reader writes it: whole percents, a tenth of one below 10%."""
    return f"{x:.1%}" if abs(x) < 0.1 else f"{x:.0%}"


def _move(row) -> str:
    """One pair that moves, in words: which objective, which way, by how much of π_k's return (with its interval)."""
    way, (lo, hi) = ("lowers", (row.lo, row.hi)) if row.dR > 0 else ("raises", (-row.hi, -row.lo))
    return f"{way} {row.objective} by {_pct(abs(row.dR))} ({_pct(lo)} to {_pct(hi)})"


def moves_list(first: pd.DataFrame) -> str:
    """The pairs of one sample of D_k that move beyond random removals of their size, a bullet per cluster."""
    moved = first[first.verdict.isin(["up", "down"])]
    items = []
    for (env, pref, c), g in moved.groupby(["env", "preference", "cluster"], sort=False):
        what = " and ".join(_move(r) for r in g.sort_values("dR", key=abs, ascending=False).itertuples())
        items.append(f"* {cell_link(env, pref)}: removing cluster {c} ({g.share.iloc[0]:.0%} of $D_k$) {what}.")
    return "\n".join(items)


def result(samples: dict[int, dict], claims_table: pd.DataFrame, audit_table: pd.DataFrame, mde: pd.Series) -> str:
    """Page 1's *Result*: what moves beyond random removals in the first sample and over all of them, the decided
    share, each claim's verdict, the effect a cell can detect, and the audit's finding (percentages of π_k's
    return, with 95% intervals)."""
    first_seed = min(samples)
    first = pairs(samples[first_seed])
    every = pd.concat([pairs(c).assign(sample=s) for s, c in samples.items()], ignore_index=True)
    moved = first.verdict.isin(["up", "down"])
    moved_all = every[every.verdict.isin(["up", "down"])]
    decided = every.verdict.isin(findings.DECIDED)
    head = (
        f"**Result.** In the first sample of $D_k$, {moved.sum()} of the {len(first)} (cluster, objective) pairs "
        f"of the paper's {len(samples[first_seed])} cells move beyond random removals of the same size"
    )
    text = [head + (":" if moved.any() else "; none does.")]
    if moved.any():
        text.append(moves_list(first))
    text.append(
        f"Over the {len(samples)} samples of $D_k$, {len(moved_all)} of {len(every)} pairs move, "
        f"{(moved_all.share > 0.5).sum()} of them removals of more than half of $D_k$. "
        f"{decided.mean():.0%} of all pairs are decided (a move, or shown to have no effect); the rest are "
        "*undetermined* or *like a random removal*."
    )
    text.append(f"**The paper's claims**, each judged on every sample of $D_k$ ({len(samples)}):")
    claims = [f"* {r.claim} **{r.verdict.capitalize()}** ({r.samples})." for r in claims_table.itertuples()]
    text.append("\n".join(claims))
    if not mde.empty:
        text.append(
            r"**What the evidence can show.** A cell detects a change of one objective at 80% power when "
            rf"$|\Delta R^i|$ is above about {mde.median():.2f} of the return of $\pi_k$. That is the median minimum "
            f"detectable effect over clusters and objectives ({mde.min():.2f} to {mde.max():.2f}). A smaller effect "
            "is *undetermined*, never read as absent."
        )
    hc = audit_table[audit_table.env == paper.NAMES["halfcheetah"]]
    unweighted = hc["RAS matches"].str.contains("unweighted") & ~hc["RAS matches"].str.contains("formula")
    text.append(
        r"**The paper's arithmetic.** Its own HalfCheetah RAS column is the unweighted $|\Delta R^1 - \Delta R^2|$, "
        f"not its Eq. 3, in {unweighted.sum()} of {len(hc)} rows ({{doc}}`paper_audit`)."
    )
    return "\n\n".join(text)


def expert_spread(cells: dict) -> pd.DataFrame:
    """Per paper environment and objective: the expert's return across the paper's preferences, ours (the records'
    expert rows) and the paper's (Tables 1-3), as (min, max), and ours as a share of the paper's at each preference
    the records hold."""
    rows = []
    published = paper.table()
    for env in paper.ENVS:
        have = {pref: c.table[c.table.policy == "expert"].iloc[0] for (e, pref), c in cells.items() if e == env}
        if not have:
            continue
        theirs = published[(published.env == paper.NAMES[env]) & (published.policy == "expert")].set_index("preference")
        for i, name in enumerate(envs.objective_names(env), start=1):
            o = pd.Series({pref: float(r[f"R{i}"]) for pref, r in have.items()})
            p = theirs[f"R{i}"].astype(float)
            rows.append(
                {"env": env, "objective": name, "ours": (o.min(), o.max()), "paper": (p.min(), p.max())}
                | {"ratio": (o / p.reindex(o.index)).to_numpy()}
            )
    return pd.DataFrame(rows)


def caveat(cells: dict) -> str:
    """The caveat box: our experts are rebuilt; per body, each objective's range across the paper's preferences,
    ours against the paper's, and the smallest and largest of our returns as a share of the paper's at the same ω."""
    spread = expert_spread(cells)
    if spread.empty:
        return ""
    lines = []
    for env, g in spread.groupby("env", sort=False):
        ratios = np.concatenate(list(g.ratio))
        span = [
            f"{r.objective} {r.ours[0]:.0f} to {r.ours[1]:.0f} (the paper's {r.paper[0]:.0f} to {r.paper[1]:.0f})"
            for r in g.itertuples()
        ]
        lines.append(
            f"* **{cell_title(env, paper.PREFERENCES[0]).split(',')[0]}**: across the three preferences, "
            f"{'; '.join(span)}; each return {np.nanmin(ratios):.0%} to {np.nanmax(ratios):.0%} of the paper's."
        )
    return "\n".join(
        [
            ":::{admonition} Our experts are not the paper's",
            ":class: warning",
            "The paper's datasets and checkpoints cannot be obtained, so every expert here is rebuilt from scratch "
            "({doc}`experts`): each explains *our* policy. Where our expert trades off less than the paper's, a "
            "cluster has less trade-off to shift. The experts' returns at the paper's preferences:",
            "",
            *lines,
            ":::",
        ]
    )


def legend() -> str:
    """The legend under the claims table: what each verdict over the samples of D_k means."""
    return (
        "**Verdicts.** "
        + "; ".join(f"*{v}*: {m}" for v, m in VERDICTS.items())
        + ". *Samples*: in how many "
        + (
            "samples of $D_k$ the claim is reproduced (two claims with the same count can differ in verdict: a sample "
            "that cannot tell is not a sample that fails)."
        )
    )


def _effect(row, i: int, objective: str) -> str:
    """What removing a cluster does to one objective, in words, by its verdict (:data:`trex_core.findings.LABELS`)."""
    v, d = row[f"dR{i} verdict"], row[f"dR{i}"]
    if v in ("up", "down"):
        return _move(pd.Series({"dR": d, "lo": row[f"dR{i} lo"], "hi": row[f"dR{i} hi"], "objective": objective}))
    if v == "no effect":
        return f"leaves {objective} unchanged (*no effect*)"
    way = "lowers" if d > 0 else "raises"
    if v == "like random removal":
        return f"{way} {objective} by {_pct(abs(d))}, no more than a random removal of its size does"
    return f"{way} {objective} by {_pct(abs(d))}, too uncertain to call (*undetermined*)"


def cell_answer(table: pd.DataFrame, env: str, names: list[str]) -> str:
    """A cell's answer first: per cluster, its behavioural name (:func:`trex_core.motion.names`), its share of
    D_k and what removing it does to each objective."""
    whole = float(table[table.policy == "original"]["size"].iloc[0])
    objectives = envs.objective_names(env)
    lines = []
    for (_, row), name in zip(table[table.policy.str.match(r"c\d+$")].iterrows(), names, strict=True):
        effects = "; ".join(_effect(row, i, o) for i, o in enumerate(objectives, start=1))
        lines.append(f"* **{row.policy}**, {name}, {row['size'] / whole:.0%} of $D_k$: removing it {effects}.")
    return "\n".join(lines)


def cell_warnings(gap: float, limit: float, lengths: np.ndarray, horizon: int, env: str) -> str:
    """A warning box where a cell explains less than it seems to: π_k further from the expert than the paper's
    furthest π_k (``limit``, :func:`trex_core.paper.proxy_gap_limit`), or episodes of D_k that end early."""
    notes = []
    if abs(gap) > limit:
        notes.append(
            rf"The proxy $\pi_k$ is {abs(gap):.0%} from the expert's $w \cdot R$, more than the paper's furthest "
            f"({limit:.1%}): its clusters' effects describe a policy that differs from the expert, so the claims "
            "do not read this cell."
        )
    early = int((np.asarray(lengths) < horizon).sum())
    if early:
        notes.append(
            f"{early} of {len(lengths)} episodes of $D_k$ {'ends' if early == 1 else 'end'} before {horizon} "
            f"steps; an episode of this body ends when {envs.termination(env)}. Part of what is explained is how the "
            "expert falls."
        )
    if not notes:
        return ""
    return "\n".join([":::{admonition} Read this cell with care", ":class: warning", *notes, ":::"])
