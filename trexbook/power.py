"""The method page's block on the book's rule (``<!-- BEGIN generated:power -->``, written by
:mod:`trexbook.generated`): how :mod:`trex_core.findings` fares on the full profile's records."""

from __future__ import annotations

import pandas as pd

from trex_core import envs, findings, nulls

from . import records


def block() -> str:
    """The rule of :mod:`trex_core.findings` on the full profile's retrained records: its false alarms on the real
    nulls (:func:`trex_core.nulls.real_nulls`) with cluster-bootstrap intervals over the attributions, its power
    by simulation at each cell's fitted noise (:func:`trex_core.nulls.power_grid`: N = R = 3, the cell's median
    removed fraction, 400 draws, seeded), and the share of pairs it decides beside the cells' own rule (the
    recorded tables, :func:`trexbook.records.recorded_table`)."""
    method = "retrain-N3-R3"
    evs = records.evidences("full", method)
    if not evs:
        return "Not yet: no attribution is recorded in the full profile.\n"
    pairs = findings.pairs(evs)
    model = findings.fit(pairs)
    played = nulls.real_nulls(pairs)
    name = {e: envs.display_name(e) for e in pairs.env.unique()}
    by = {"all": played.env.notna(), **{name[e]: played.env == e for e in name}}
    rates = nulls.false_alarms(played, by | {"removals over half": played.fraction > 0.5})

    def pct(r, col):
        return f"{r[col]:.1%} [{r[col + ' lo']:.1%}, {r[col + ' hi']:.1%}]"

    validation = pd.DataFrame(
        {
            "real nulls": r["nulls"],
            "controls": r["controls"],
            "called up or down": pct(r, "fires"),
            "beyond the controls": pct(r, "beyond"),
            "beyond at the nominal 5%": pct(r, "beyond nominal"),
            "calibrated level": next((f"{model.alpha(e):.3f}" for e, n in name.items() if n == r["nulls"]), ""),
        }
        for r in rates.to_dict("records")
    ).to_markdown(index=False)
    grid = nulls.power_grid(pairs, model)
    power = pd.DataFrame(
        {
            "cell, objective": f"{_cell_name(r['cell'])}, R^{r['objective']}",
            "median |c| / |D_k|": f"{r['fraction']:.2f}",
            **{("false alarms" if e == 0 else f"power at {e:.2f}"): f"{r[e]:.2f}" for e in (0.0, 0.05, 0.10, 0.20)},
        }
        for r in grid.to_dict("records")
    ).to_markdown(index=False)
    judged = findings.decide(pairs, model)
    own = []
    for rec, g in judged.groupby("record"):
        t = records.recorded_table("full", rec).set_index("policy")
        own += [t.loc[f"c{r.cluster}", f"dR{r.objective} verdict"] for r in g.itertuples()]
    judged["own"] = own
    two = judged[judged.objective.groupby(judged.record).transform("max") == 2]
    share = (
        f"Over the {two.record.nunique()} two-objective attributions ({len(two)} pairs) this rule decides "
        f"{two.label.isin(findings.DECIDED).mean():.0%} of the pairs (up, down or no effect: "
        + ", ".join(f"{(two.label == v).sum()} {v}" for v in findings.LABELS)
        + f"); the cells' own rule, each pair against its own three controls, decided "
        f"{two.own.isin(findings.DECIDED).mean():.0%} of them."
    )
    return f"{validation}\n\n{power}\n\n{share}\n"


def _cell_name(cell: str) -> str:
    env, pref = cell.split("/")
    return f"{envs.display_name(env)} ({pref.replace('-', ', ')})"
