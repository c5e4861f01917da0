"""How the book shows a cell's table: styles (bold where beyond control, compact wide tables) and the few
sentences computed from tables that several chapters share. The numbers come from :mod:`trex_core.attribution`
and :mod:`trex_core.statistics`; this module only presents them.
"""

from __future__ import annotations

import pandas as pd

from trex_core.attribution import objectives
from trex_core.statistics import significance


def beyond_noise(table: pd.DataFrame, n_episodes: int, z: float = 2.0) -> str:
    """One sentence: which pi_c moved which objective by more than z standard errors (see :func:`significance`)."""
    sig = significance(table, n_episodes, z)
    moved = [
        f"{r.policy} on " + " and ".join(f"R^{i}" for i in objectives(table.columns) if r[f"sig{i}"])
        for _, r in sig.iterrows()
        if any(r[f"sig{i}"] for i in objectives(table.columns))
    ]
    return f"Beyond noise (|R_k − R_c| > {z:g} standard errors): {', '.join(moved) or 'none'}."


def describe(table: pd.DataFrame) -> str:
    """Plain sentences on one cell's table, findings first: which removals move which objective beyond their
    controls (per-objective verdicts), then the paper's descriptive numbers (the largest RAS and ΔR(c))."""
    comp = table[table.policy.str.match(r"c\d") & table.R1.notna()]
    if comp.empty:
        return "No complementary policy could be trained."
    objs = objectives(table.columns)
    top = comp.loc[comp.RAS.idxmax()]

    def move(r):
        return ", ".join(f"R^{i} {'down' if r[f'dR{i}'] > 0 else 'up'} {abs(r[f'dR{i}']):.1%}" for i in objs)

    paper = f"largest RAS: {top.policy} ({move(top)}; RAS {top.RAS:.3f})"
    if not all(f"dR{i} verdict" in comp for i in objs):
        return f"The paper's reading (one number per cluster, no control): {paper}."
    moved = [
        f"removing {r.policy} moves R^{i} {r[f'dR{i} verdict']} (ΔR^{i} {r[f'dR{i}']:+.3f} "
        f"[{r[f'dR{i} lo']:+.3f}, {r[f'dR{i} hi']:+.3f}])"
        for _, r in comp.iterrows()
        for i in objs
        if r[f"dR{i} verdict"] in ("up", "down")
    ]
    none = sum(int((comp[f"dR{i} verdict"] == "no effect").sum()) for i in objs)
    pairs = len(comp) * len(objs)
    text = "; ".join(moved)
    head = text[:1].upper() + text[1:] + "." if moved else "No removal moves an objective beyond its controls."
    return (
        f"{head} Of {pairs} (cluster, objective) pairs, {len(moved)} move, {none} are shown to have no effect and "
        f"{pairs - len(moved) - none} are undetermined. Descriptive, as in the paper: {paper}."
    )


def bold_max(df: pd.DataFrame, cols=("dR", "RAS")):
    """A Styler with the largest ΔR(c) and RAS(c) of each preference in bold (as in the paper)."""

    def per_pref(col):
        styles = pd.Series("", index=df.index)
        groups = df.groupby("preference").groups.values() if "preference" in df else [df.index]
        for idx in groups:
            vals = df.loc[idx, col.name]
            if vals.notna().any():
                styles[vals.idxmax()] = "font-weight: bold"
        return styles

    return df.style.apply(per_pref, subset=list(cols)).format(precision=3, na_rep="").hide(axis="index")


COMPACT = [{"selector": "td, th", "props": "white-space: nowrap; font-size: 0.8em; padding: 2px 5px"}]


def compact(df: pd.DataFrame, precision: int = 3):
    """A Styler of a wide table for the book: no index, cells that do not wrap, a smaller font."""
    return df.style.format(precision=precision, na_rep="").hide(axis="index").set_table_styles(COMPACT)


def bold_beyond_control(display: pd.DataFrame, table: pd.DataFrame):
    """A Styler of :func:`interval_table` with ΔR(c) in bold where the cluster is beyond control (RAS likewise);
    tables without the control fall back to the paper's rule (the largest in bold)."""
    if "beyond control" not in table:
        return bold_max(table)

    def col_style(col):
        flag = {"dR": "beyond control", "RAS": "RAS beyond control"}[col.name]
        return ["font-weight: bold" if table.loc[i, flag] is True else "" for i in col.index]

    styler = display.style.apply(col_style, subset=[c for c in ("dR", "RAS") if c in display]).hide(axis="index")
    return styler.set_table_styles(COMPACT)


def describe_control(table: pd.DataFrame) -> str:
    """Which removals are beyond their size-matched random removals, and on which objectives, in which direction."""
    if "beyond control" not in table:
        return ""
    comp = table[table.policy.str.match(r"c\d+$") & table.R1.notna()]
    if comp["beyond control"].isna().all():
        return "No random-removal control was trained for this cell."
    lines = []
    for _, r in comp.iterrows():
        objs = [
            f"R^{i} {'down' if r[f'dR{i}'] > 0 else 'up'}"
            for i in objectives(r.index)
            if r.get(f"dR{i} beyond control") is True
        ]
        what = "beyond control" if r["beyond control"] else "within what removing as much random data does"
        lines.append(
            f"{r.policy} ({int(r['size'])} sub-trajectories): ΔR {r.dR:.3f} [{r['dR lo']:.3f}, {r['dR hi']:.3f}] "
            f"against {r['dR control']:.3f} for random removals of the same size, {what}"
            + (f"; per objective beyond control: {', '.join(objs)}" if objs else "")
            + "."
        )
    seeds = int(comp.seeds.iloc[0]) if "seeds" in comp else 1
    note = "" if seeds > 1 else " With one proxy seed, training-seed variation is not in the intervals."
    return " ".join(lines) + note


def resample_sentence(resampled: pd.DataFrame) -> str:
    """What :func:`resample`'s rows of every cell (``env``, ``preference`` added) say, in one paragraph: how often
    another seed chose seed 0's k, and the ARI against seed 0 over the other seeds."""
    k0 = resampled.groupby(["env", "preference"], sort=False).k.transform("first")  # resample's first row: seed 0
    others = resampled[resampled.seed != 0]
    same = int((others.k == k0[others.index]).sum())
    n_cells = resampled.groupby(["env", "preference"]).ngroups
    ari = others["ARI vs seed 0"]
    worst = others.loc[ari.idxmin()]
    return (
        f"Over {len(others)} re-samplings ({n_cells} cells, {len(others) // n_cells} seeds each), "
        f"the silhouette chose seed 0's k again {same} times; the ARI against seed 0's clustering has median "
        f"{ari.median():.2f} (range {ari.min():.2f} to {ari.max():.2f}; lowest: {worst.env} {worst.preference}, "
        f"seed {int(worst.seed)})."
    )


def attribution_sentence(verdicts: pd.DataFrame, persist: pd.DataFrame) -> str:
    """What the repeated whole attributions say, in one paragraph: how often seed 0's cluster of largest ΔR(c) is
    again the largest (``verdicts``: the notebook's rows with ``top cluster persists``), and which claims' verdicts
    change with the sampling seed (``persist``: :func:`trexbook.claims.claims_persist`'s rows with ``env``
    and ``seed``)."""
    top = verdicts["top cluster persists"].astype(bool)
    text = (
        f"Seed 0's cluster of largest ΔR(c) is matched to the largest of the other seed in {int(top.sum())} of "
        f"{len(top)} repeated attributions"
    )
    missed = verdicts[~top]
    if len(missed):
        text += " (not in " + ", ".join(f"{r.env} seed {int(r.seed)}" for r in missed.itertuples()) + ")"
    kept = persist["persists"].astype(bool)
    text += f". The claims' verdicts persist in {int(kept.sum())} of {len(kept)} (claim, seed) pairs"
    changed = persist[~kept]
    if len(changed):
        text += "; they change for " + "; ".join(
            f"{r['env']} seed {int(r['seed'])}, “{r['claim'].rstrip('.')}” ({r['seed 0']} at seed 0, "
            f"{r['other seed']} with this seed)"
            for _, r in changed.iterrows()
        )
    return text + "."
