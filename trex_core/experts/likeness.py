"""How like the paper's expert a shipped expert is, one objective at a time: R^1 and R^2 at the paper's preferences
as shares of the paper's expert's (on a card's evaluation, or on each evaluation seed and their mean), and the
episodes of D_k that end early under the cells' sampling, where the card keeps them. Not part of the bar
(:func:`trex_core.experts.quality.bar`): the bar asks for w·R and speed; likeness asks for the same trade-off.
"""

from __future__ import annotations

import pandas as pd

from .. import envs, paper
from .quality import bar

#: how far each of R^1 and R^2 may be from the paper's expert's, as a share of it, for an expert that behaves like
#: the paper's (not part of the bar: a likeness, :func:`falls_and_likeness`)
LIKENESS = 0.15
#: the column of :func:`likeness` that says whether both objectives are within :data:`LIKENESS`
LIKE = "like the paper's"


def likeness(env: str, evaluations: dict[str, object]) -> pd.DataFrame:
    """R^1 and R^2 at the paper's preferences as shares of the paper's expert's, for each evaluation of one expert
    (``{label: evaluation}``, a card's ``evaluation`` records or the frame ``trex expert eval`` writes), and their
    mean over the evaluations (the last rows, ``evaluation`` "mean"): how much of an expert's likeness to the paper's
    is the seed of its evaluation episodes. ``like the paper's``: both within :data:`LIKENESS`."""
    table = paper.table(env)
    expert = table[table.policy == "expert"].set_index("preference")
    rows = []
    for label, evaluation in evaluations.items():
        ev = pd.DataFrame(evaluation)
        for _, r in ev[ev.paper].sort_values("w1").iterrows():
            pref = f"{r.w1:g};{r.w2:g}"
            share = (100 * r.R1 / expert.loc[pref, "R1"], 100 * r.R2 / expert.loc[pref, "R2"])
            rows.append({"evaluation": label, "preference": pref, "% of paper R1": share[0], "% of paper R2": share[1]})
    out = pd.DataFrame(rows)
    shares = ["% of paper R1", "% of paper R2"]
    mean = out.groupby("preference", sort=False)[shares].mean().reset_index()
    out = pd.concat([out, mean.assign(evaluation="mean")], ignore_index=True)
    out[LIKE] = (out[shares] - 100).abs().max(axis=1) <= 100 * LIKENESS
    return out


def describe_likeness(table: pd.DataFrame) -> str:
    """The sentences under :func:`likeness`'s table (Markdown): at how many of the paper's preferences the mean of
    the evaluations is within :data:`LIKENESS` on both objectives, which objectives miss and by how much, and how
    many single evaluations miss where their mean does not."""
    mean, single = table[table.evaluation == "mean"], table[table.evaluation != "mean"]
    n, margin = single.evaluation.nunique(), f"±{LIKENESS:.0%}"

    def where(pref: str) -> str:
        return "(" + ", ".join(pref.split(";")) + ")"

    misses = [
        f"$R^{i}$ at ω = {where(r.preference)} ({r[f'% of paper R{i}']:.1f}%)"
        for _, r in mean.iterrows()
        for i in (1, 2)
        if abs(r[f"% of paper R{i}"] - 100) > 100 * LIKENESS
    ]
    out = (
        f"Averaged over its {n} evaluations, $R^1$ and $R^2$ are both within {margin} of the paper's expert's at "
        f"{int(mean[LIKE].sum())} of the paper's {len(mean)} preferences"
    )
    out += f"; outside: {', '.join(misses)}." if misses else "."
    passed = set(mean[mean[LIKE]].preference)
    noisy = single[~single[LIKE] & single.preference.isin(passed)]
    if len(noisy):
        out += (
            f" {len(noisy)} of the {len(single)} single evaluations fall outside where their mean does not: "
            "one evaluation's miss there is its episodes' seed."
        )
    return out


def falls_and_likeness(cards: dict[str, dict]) -> pd.DataFrame:
    """Per expert and paper preference: R^1 and R^2 as shares of the paper's expert's (``R1, R2 % of paper's``,
    ``like the paper's``: both within :data:`LIKENESS`), and the episodes of D_k that end early under the cells'
    sampling where the card keeps that measure (``sampling_falls``; "not measured" otherwise)."""
    q = bar(cards)[["env", "preference"]]
    like, falls = {}, {}
    for env, card in cards.items():
        name = envs.display_name(env)
        own = likeness(env, {"card": card["evaluation"]})
        for _, r in own[own.evaluation == "card"].iterrows():
            like[(name, r.preference)] = (r["% of paper R1"], r["% of paper R2"], bool(r[LIKE]))
        for f in card.get("sampling_falls", []):
            falls[(name, f"{f['w1']:g};{f['w2']:g}")] = f"{f['ended early']} of {f['episodes']}"
    keys = list(zip(q.env, q.preference))
    return q.assign(
        **{
            "R1, R2 % of paper's": [f"{like[k][0]:.0f} / {like[k][1]:.0f}" for k in keys],
            LIKE: [like[k][2] for k in keys],
            "ended early at ε": [falls.get(k, "not measured") for k in keys],
        }
    )
