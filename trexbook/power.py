"""The method page's block on the book's rule (``<!-- BEGIN generated:power -->``, written by
:mod:`trexbook.generated`): how :mod:`trex_core.findings` fares on the full profile's records."""

from __future__ import annotations

import numpy as np
import pandas as pd

from trex_core import artifacts, envs, findings, nulls, paper

from . import records

#: the records the block reads (the full profile's first-round design)
METHOD = "retrain-N3-R3"


def block() -> str:
    """The rule of :mod:`trex_core.findings` on the full profile's retrained records: its false alarms on the real
    nulls (:func:`trex_core.nulls.real_nulls`) with cluster-bootstrap intervals over the attributions, its power
    by simulation at each cell's fitted noise (:func:`trex_core.nulls.power_grid`: N = R = 3, the cell's median
    removed fraction, 400 draws, seeded), and the share of pairs it decides beside the cells' own rule (the
    recorded tables, :func:`trexbook.records.recorded_table`)."""
    evs = records.evidences("full", METHOD)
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
            "cell, objective": f"{_cell_name(r['cell'])}, $R^{r['objective']}$",
            "median share of $D_k$ removed": f"{r['fraction']:.2f}",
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
    return f"{validation}\n\n{power}\n\n{share}\n\n{frontier(pairs, model)}\n"


#: the designs the frontier sets side by side: (N proxy seeds, R controls per cluster); the first is the records'
DESIGNS = ((3, 3), (5, 3), (6, 3), (8, 3), (5, 5), (10, 10))
#: where ``benchmarks/proxy.py --compare --out`` recorded today's proxy against the cheaper ones
PROXY_COMPARE = records.RECORDS / "benchmarks" / "proxy-compare.json"


def frontier(pairs: pd.DataFrame, model, reps: int = 40) -> str:
    """Power against core time per cell, for each of :data:`DESIGNS`: the proxies an attribution trains
    (:func:`trex_core.nulls.proxies_per_cell` at the records' median k), its core hours at the records' median
    seconds per proxy (today's proxy) and at the book's cheaper proxy (:data:`trexbook.profiles.BOOK`; today's
    times the ratio of medians that :data:`PROXY_COMPARE` measured side by side), and the labels the rule would give the
    two-objective pairs at that design (:func:`trex_core.nulls.projected_labels`, ``reps`` draws per pair, seeded)."""
    two = pairs[pairs.objective.groupby(pairs.record).transform("max") == 2]
    k = float(two.groupby("record").cluster.nunique().median())
    n0, r0 = DESIGNS[0]
    per_proxy = [
        artifacts.load_json(records.RECORDS / "full" / rec / "record.json")["training_seconds"]["retrain"]
        / nulls.proxies_per_cell(g.cluster.nunique(), n0, r0)
        for rec, g in two.groupby("record")
    ]
    sec = float(np.median(per_proxy))
    from .profiles import cell_config

    book = cell_config(paper.ENVS[0], paper.PREFERENCES[0], "full")  # the book's design (its profile's settings)
    chosen = (book.proxy_seeds, book.controls)
    proxy = {"final_rows": book.proxy.final_rows, "precision": book.proxy.precision}
    ratio, cheap = None, None
    if PROXY_COMPARE.exists():
        bench = artifacts.load_json(PROXY_COMPARE)
        walls = {name: float(np.median(v["cpu_s"])) for name, v in bench["variants"].items()}
        cheap = next(name for name, v in bench["variants"].items() if v["settings"] == proxy)
        ratio = walls[cheap] / next(iter(walls.values()))
    rows = []
    for n, r in DESIGNS:
        shares = nulls.projected_labels(two, model, n, r, reps, seed=n * 100 + r)
        proxies = nulls.proxies_per_cell(k, n, r)
        mark = " (the records')" if (n, r) == DESIGNS[0] else " (the book's)" if (n, r) == chosen else ""
        rows.append(
            {
                "N, R": f"{n}, {r}{mark}",
                "proxies per cell": f"{proxies:.0f}",
                "core h per cell, today's proxy": f"{proxies * sec / 3600:.1f}",
                "core h, cheaper proxy": f"{proxies * sec * ratio / 3600:.1f}" if ratio else "not measured",
                "decided": f"{shares[list(findings.DECIDED)].sum():.0%}",
                **{label: f"{shares[label]:.0%}" for label in findings.LABELS},
            }
        )
    table = pd.DataFrame(rows).to_markdown(index=False)
    cost = (
        f"the cheaper proxy ({cheap}) took {ratio:.2f} of today's CPU time per proxy, side by side in one run "
        f"({bench['seeds']} seeds of a {bench['env']} proxy, {bench['machine']['cpu']})"
        if ratio
        else "the cheaper proxy is not measured yet"
    )
    return (
        f"{table}\n\nThe frontier: at the records' median of k = {k:.0f} clusters and {sec:.0f} s of core time per "
        f"proxy (today's proxy, the records' own training times), and by a plug-in projection of the {len(two)} "
        f"two-objective pairs (each keeps its observed effect, with fresh noise at the fitted variances; "
        f"{reps} draws each); {cost}."
    )


def _cell_name(cell: str) -> str:
    """A record's cell (``env/w1-w2``) as its page is titled."""
    from .profiles import cell_title

    env, pref = cell.split("/")
    return cell_title(env, [float(x) for x in pref.split("-")])
