"""A cell's attribution table for reading: which removals are real deviations, the table as the book prints it
(mean and 95% interval, the control, bold where beyond control), and plain sentences on it.

* :func:`deviations` marks the π_c rows whose ΔR^i is real: the interval excludes 0 and the move is beyond the
  size-matched random removals (a single-run table falls back to :func:`significance`, 2 standard errors of the
  report episodes, the paper's kind of evidence);
* :func:`interval_table`, :func:`bold_beyond_control`, :func:`compact`: the table as the book shows it;
* :func:`describe`, :func:`describe_control`: sentences computed from the table (nothing typed).

The paper's own tables are in :mod:`trex_core.paper`, their audit in :mod:`trex_core.audit`, the claims in
:mod:`trex_core.claims`, the experts' quality in :mod:`trex_core.experts.quality`.
"""

from __future__ import annotations

import re

import numpy as np
import pandas as pd

from . import attribution


def significance(table: pd.DataFrame, n_episodes: int, z: float = 2.0) -> pd.DataFrame:
    """For every pi_c row: is |R^i_k - R^i_c| larger than z standard errors of the difference (per objective)?"""
    orig = table[table.policy == "original"].iloc[0]
    out = table[table.policy.str.match(r"c\d") & table.R1.notna()].copy()
    for i in _objectives(table.columns):
        se = np.sqrt((orig[f"R{i} std"] ** 2 + out[f"R{i} std"] ** 2) / n_episodes)
        out[f"sig{i}"] = (orig[f"R{i}"] - out[f"R{i}"]).abs() > z * np.maximum(se, 1e-9)
    return out


def beyond_noise(table: pd.DataFrame, n_episodes: int, z: float = 2.0) -> str:
    """One sentence: which pi_c moved which objective by more than z standard errors (see :func:`significance`)."""
    sig = significance(table, n_episodes, z)
    moved = [
        f"{r.policy} on " + " and ".join(f"R^{i}" for i in _objectives(table.columns) if r[f"sig{i}"])
        for _, r in sig.iterrows()
        if any(r[f"sig{i}"] for i in _objectives(table.columns))
    ]
    return f"Beyond noise (|R_k − R_c| > {z:g} standard errors): {', '.join(moved) or 'none'}."


def deviations(table: pd.DataFrame, n_episodes: int) -> pd.DataFrame:
    """The π_c rows with ``sig<i>``: does removing the cluster move objective i?

    Tables with intervals and the control (:func:`trex_core.attribution.attribute`): ΔR^i's 95% interval
    excludes 0 *and* ΔR^i is beyond the size-matched random removals. Tables without them (one training run:
    the paper's own kind of evidence): |R^i_k - R^i_c| larger than 2 standard errors of the report episodes
    (:func:`significance`)."""
    if "dR1 lo" not in table or "dR1 beyond control" not in table or table["dR1 beyond control"].isna().all():
        return significance(table, n_episodes)
    out = table[table.policy.str.match(r"c\d+$") & table.R1.notna()].copy()
    for i in _objectives(table.columns):
        excludes_zero = (out[f"dR{i} lo"] > 0) | (out[f"dR{i} hi"] < 0)
        out[f"sig{i}"] = excludes_zero & (out[f"dR{i} beyond control"] == True)  # noqa: E712 (object column)
    return out


def single_run_table(res) -> pd.DataFrame:
    """A cell's table from its first training run only (replicate 0 of π_k and of each π_c), as the paper reports:
    the evidence the paper's own bar rests on."""
    w = np.asarray(res.config.preference, float)
    r = res.returns
    comp = {int(n[1:-3]): r[n].mean for n in r if re.fullmatch(r"c\d+\.s0", n)}
    stds = {"expert": r["expert"].std, "original": r["original.s0"].std} | {f"c{c}": r[f"c{c}.s0"].std for c in comp}
    return attribution.table(w, r["expert"].mean, r["original.s0"].mean, comp, None, stds)


def proxy_gap(res, seed: int = 0) -> dict:
    """A cell's proxy gap: π_k's w·R against the expert's, (w·R_k - w·R_E) / |w·R_E|, with its 95% interval over
    π_k's training seeds and the report episodes (:func:`trex_core.statistics.gap_interval`); beside it the same
    gap of D_k's own episodes (their mean and their best), which π_k is cloned from."""
    from . import statistics

    w = np.asarray(res.config.preference, float)
    seeds = sorted(n for n in res.returns if re.fullmatch(r"original\.s\d+", n))
    expert = statistics.estimate([res.returns["expert"].per_episode])
    proxy = statistics.estimate([res.returns[n].per_episode for n in seeds])
    gap, lo, hi = statistics.gap_interval(w, expert, proxy, np.random.default_rng(seed))
    data = res.episodes.returns @ w  # D_k's episodes: the expert's with ε-greedy exploration
    return {
        "expert w·R": float(expert.mean @ w),
        "π_k w·R": float(proxy.mean @ w),
        "gap": gap,
        "gap lo": lo,
        "gap hi": hi,
        "D_k mean gap": float((data.mean() - expert.mean @ w) / abs(expert.mean @ w)),
        "D_k best gap": float((data.max() - expert.mean @ w) / abs(expert.mean @ w)),
    }


def describe(table: pd.DataFrame) -> str:
    """Plain sentences on one cell's table: which removal moves the trade-off most, and how."""
    comp = table[table.policy.str.match(r"c\d") & table.R1.notna()]
    if comp.empty:
        return "No complementary policy could be trained."
    top = comp.loc[comp.RAS.idxmax()]
    far = comp.loc[comp.dR.idxmax()]

    def move(r):
        return ", ".join(
            f"R^{i} {'down' if r[f'dR{i}'] > 0 else 'up'} {abs(r[f'dR{i}']):.1%}" for i in _objectives(table.columns)
        )

    s = f"The largest trade-off shift (RAS) comes from removing {top.policy}: {move(top)} (RAS {top.RAS:.3f})."
    if far.policy != top.policy:
        s += f" The largest total deviation ΔR(c) is {far.policy}'s ({far.dR:.3f}: {move(far)})."
    return s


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


def _objectives(columns) -> list[int]:
    """1..n for the objectives R1..Rn of a table (or a row's index)."""
    return sorted(int(c[1:]) for c in columns if re.fullmatch(r"R\d+", str(c)))


def interval_table(table: pd.DataFrame, digits: int = 3) -> pd.DataFrame:
    """A cell's table for reading: each quantity as "mean [lo, hi]" (95% interval), the controls and the verdict."""
    n = len(_objectives(table.columns))
    out = table[["policy"]].copy()
    out["size"] = table["size"].map(lambda v: "" if pd.isna(v) else f"{int(v)}")
    names = [f"R{i}" for i in range(1, n + 1)] + [f"dR{i}" for i in range(1, n + 1)] + ["dR", "RAS"]
    for name in names:
        if name not in table:
            continue
        fmt = "{:.0f}" if re.fullmatch(r"R\d+", name) else f"{{:.{digits}f}}"

        def cell(r, name=name, fmt=fmt):
            if pd.isna(r[name]):
                return ""
            iv = (
                f" [{fmt.format(r[name + ' lo'])}, {fmt.format(r[name + ' hi'])}]"
                if f"{name} lo" in r and pd.notna(r[f"{name} lo"])
                else ""
            )
            return fmt.format(r[name]) + iv

        out[name] = table.apply(cell, axis=1)
    for name in ("dR control", "RAS control"):
        if name in table:
            out[name] = table[name].map(lambda v: "" if pd.isna(v) else f"{v:.{digits}f}")
    if "beyond control" in table:
        out["beyond control"] = table.apply(_verdict, axis=1)
    if "note" in table:
        out["note"] = table["note"].fillna("")
    return out


def _verdict(r) -> str:
    if r.get("beyond control") is None or pd.isna(r.get("beyond control")):
        return ""
    parts = ["ΔR" if r["beyond control"] else "", "RAS" if r.get("RAS beyond control") else ""]
    parts += [f"ΔR^{i}" for i in _objectives(r.index) if r.get(f"dR{i} beyond control") is True]
    parts = [p for p in parts if p]
    return ", ".join(parts) if parts else "no"


#: table style of the book's wide tables: no wrapping inside a cell, a smaller font
def motion(episodes, height: int, velocity: int) -> dict[str, float]:
    """What a body does in D_k, from two observation columns (e.g. gymnasium's Hopper: 0 the torso's height, 5 its
    forward velocity): mean episode length, mean and highest height, mean velocity, over the steps alive."""
    alive = np.arange(episodes.obs.shape[1]) < episodes.lengths[:, None]
    h, v = episodes.obs[..., height][alive], episodes.obs[..., velocity][alive]
    return {
        "length": float(episodes.lengths.mean()),
        "height": float(h.mean()),
        "height max": float(h.max()),
        "velocity": float(v.mean()),
    }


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
            for i in _objectives(r.index)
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
