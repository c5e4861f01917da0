"""What the book shows, computed from the runs and the paper's table: no number is typed by hand.

* :func:`paper_table` reads the paper's Tables 1-3 (``book/data/paper_tables.csv``,
  a copy of the published numbers);
* :func:`audit` recomputes ΔR^i, ΔR(c) and RAS(c) from the paper's own R columns;
* :func:`significance` marks which of our deviations exceed the evaluation noise;
* :func:`claims` checks the paper's qualitative claims as patterns that do not
  depend on how clusters are numbered, and gives a verdict for each.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from . import attribution, envs

ROOT = Path(__file__).resolve().parents[1]
PAPER_CSV = ROOT / "book" / "data" / "paper_tables.csv"
#: the paper's display name of each paper environment (from :data:`trex_core.envs.PAPER_ENVS`)
ENV_NAMES = {name: display for name, (_, _, display) in envs.PAPER_ENVS.items()}


def paper_table(env: str | None = None) -> pd.DataFrame:
    t = pd.read_csv(PAPER_CSV)
    return t if env is None else t[t.env == ENV_NAMES.get(env, env)].reset_index(drop=True)


def _w(pref: str) -> np.ndarray:
    return np.array([float(x) for x in pref.split(";")])


def audit(t: pd.DataFrame | None = None, tol: float = 0.0015) -> pd.DataFrame:
    """Row by row: the published ΔR^1, ΔR^2, ΔR(c), RAS(c) against the formulas applied to the published R columns.

    Also tries the variants a reader may suspect: RAS with Eq. 3's typo (|w1ΔR^1 - w2ΔR^1|) and
    RAS computed from the *printed* (rounded) ΔR columns. ``tol`` allows for 3-decimal rounding.
    """
    t = paper_table() if t is None else t
    rows = []
    for (env, pref), cell in t.groupby(["env", "preference"], sort=False):
        w = _w(pref)
        orig = cell[cell.policy == "original"][["R1", "R2"]].values[0]
        for _, r in cell[cell.policy.str.match(r"c\d")].iterrows():
            dR = attribution.delta_r(orig, r[["R1", "R2"]].values.astype(float))
            printed = r[["dR1", "dR2"]].values.astype(float)
            ras = float(attribution.ras(w, dR))
            row = {
                "env": env, "preference": pref, "policy": r.policy,
                "dR1 printed": r.dR1, "dR1 formula": dR[0], "dR2 printed": r.dR2, "dR2 formula": dR[1],
                "dR printed": r.dR, "dR formula": float(attribution.delta_r_norm(dR)),
                "RAS printed": r.RAS, "RAS formula": ras,
                "RAS typo (w1ΔR1-w2ΔR1)": abs(w[0] * dR[0] - w[1] * dR[0]),
                "RAS from printed ΔR": float(attribution.ras(w, printed)),
            }  # fmt: skip
            row["dR1 ok"] = abs(row["dR1 printed"] - row["dR1 formula"]) <= tol
            row["dR2 ok"] = abs(row["dR2 printed"] - row["dR2 formula"]) <= tol
            row["dR ok"] = abs(row["dR printed"] - row["dR formula"]) <= tol
            row["RAS ok"] = abs(row["RAS printed"] - ras) <= tol
            row["RAS matches"] = ", ".join(
                name
                for name, v in (
                    ("formula", ras), ("typo", row["RAS typo (w1ΔR1-w2ΔR1)"]),
                    ("unweighted |ΔR1-ΔR2|", abs(dR[0] - dR[1])), ("sum |w_i ΔR^i|", float(np.abs(w * dR).sum())),
                )
                if abs(r.RAS - v) <= tol
            ) or "none"  # fmt: skip
            rows.append(row)
    return pd.DataFrame(rows)


def significance(table: pd.DataFrame, n_episodes: int, z: float = 2.0) -> pd.DataFrame:
    """For every pi_c row: is |R^i_k - R^i_c| larger than z standard errors of the difference (per objective)?"""
    orig = table[table.policy == "original"].iloc[0]
    out = table[table.policy.str.match(r"c\d") & table.R1.notna()].copy()
    for i in (1, 2):
        se = np.sqrt((orig[f"R{i} std"] ** 2 + out[f"R{i} std"] ** 2) / n_episodes)
        out[f"sig{i}"] = (orig[f"R{i}"] - out[f"R{i}"]).abs() > z * np.maximum(se, 1e-9)
    return out


def beyond_noise(table: pd.DataFrame, n_episodes: int, z: float = 2.0) -> str:
    """One sentence: which pi_c moved which objective by more than z standard errors (see :func:`significance`)."""
    sig = significance(table, n_episodes, z)
    moved = [
        f"{r.policy} on " + " and ".join(f"R^{i}" for i in (1, 2) if r[f"sig{i}"]) for _, r in sig.iterrows() if r.sig1 or r.sig2
    ]
    return f"Beyond noise (|R_k − R_c| > {z:g} standard errors): {', '.join(moved) or 'none'}."


@dataclass
class Claim:
    text: str
    verdict: str
    why: str
    cells: tuple = ()
    """The (env, "w1;w2") cells whose tables the claim reads."""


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


def paper_gap_limit() -> float:
    """The largest proxy gap |w·R_k - w·R_E| / |w·R_E| in the paper's own tables: our π_k may be as far from our
    expert as the paper's furthest π_k was from its expert."""
    t = paper_table()
    gaps = []
    for (_, pref), g in t.groupby(["env", "preference"]):
        w = _w(pref)
        e, o = (g[g.policy == p][["R1", "R2"]].values[0] @ w for p in ("expert", "original"))
        gaps.append(abs(o - e) / abs(e))
    return float(max(gaps))


def single_run_table(res) -> pd.DataFrame:
    """A cell's table from its first training run only (replicate 0 of π_k and of each π_c), as the paper reports:
    the evidence the paper's own bar rests on."""
    w = np.asarray(res.config.preference, float)
    r = res.returns
    comp = {int(n[1:-3]): r[n].mean for n in r if re.fullmatch(r"c\d+\.s0", n)}
    stds = {"expert": r["expert"].std, "original": r["original.s0"].std} | {f"c{c}": r[f"c{c}.s0"].std for c in comp}
    return attribution.table(w, r["expert"].mean, r["original.s0"].mean, comp, None, stds)


def claims(results: dict[tuple[str, str], pd.DataFrame], n_episodes: int, gap_limit: float | None = None) -> list[Claim]:
    """Check the paper's qualitative claims against our tables, with :func:`deviations` as the bar.

    ``results``: {(env short name, "0.5;0.5"): attribution table}. A claim whose cells are missing, or whose
    proxy gap (|w·R_k - w·R_E| / |w·R_E|) exceeds ``gap_limit`` (default :func:`paper_gap_limit`), is
    inconclusive. No other threshold: a deviation is what :func:`deviations` says.
    """
    gap_limit = paper_gap_limit() if gap_limit is None else gap_limit
    out = []

    def gap(df):
        w = _w(df.preference.iloc[0])
        e, o = (df[df.policy == p][["R1", "R2"]].values[0] @ w for p in ("expert", "original"))
        return abs(o - e) / abs(e)

    def check(text, cells, test):
        have = [(k, results[k]) for k in cells if k in results]
        if len(have) < len(cells):
            missing = [f"{e} {p}" for e, p in cells if (e, p) not in results]
            out.append(Claim(text, "inconclusive", f"cells not run: {', '.join(missing)}", tuple(cells)))
            return
        bad = [f"{e} {p} ({gap(df):.0%})" for (e, p), df in have if gap(df) > gap_limit]
        verdict, why = test({k: deviations(df, n_episodes) for k, df in have})
        if bad and verdict != "reproduced":
            verdict, why = "inconclusive", why + f"; the proxy pi_k is far from the expert in {', '.join(bad)}"
        out.append(Claim(text, verdict, why, tuple(cells)))

    def contrary(sig):
        df = sig[("halfcheetah", "0.5;0.5")]
        hit = df[df.sig1 & df.sig2 & (np.sign(df.dR1) != np.sign(df.dR2))]
        if len(hit):
            names = ", ".join(f"{r.policy} (ΔR1={r.dR1:+.3f}, ΔR2={r.dR2:+.3f})" for _, r in hit.iterrows())
            return (
                "reproduced",
                f"clusters whose removal moves the objectives in opposite directions, both deviations real: {names}",
            )
        return "not reproduced", f"no cluster moves R1 and R2 in opposite directions beyond the bar (max ΔR(c) {df.dR.max():.3f})"

    check("HalfCheetah at (0.5,0.5): some clusters cause contrary deviations (one objective up, the other down).",
          [("halfcheetah", "0.5;0.5")], contrary)  # fmt: skip

    def flat(sig):
        parts, sig_any = [], False
        for (e, p), df in sig.items():
            s = df[df.sig1 | df.sig2]
            sig_any |= bool(len(s))
            parts.append(f"{e} {p}: max ΔR(c) {df.dR.max():.3f}, {len(s)} of {len(df)} clusters deviate")
        return ("not reproduced" if sig_any else "reproduced"), "; ".join(parts)

    check("At (0.75,0.25) no cluster deviates significantly in HalfCheetah and Swimmer.",
          [("halfcheetah", "0.75;0.25"), ("swimmer", "0.75;0.25")], flat)  # fmt: skip

    def insensitive(sig):
        m = max(float(df.dR2.abs().max()) for df in sig.values())
        hits = sum(int(df.sig2.sum()) for df in sig.values())
        verdict = "reproduced" if hits == 0 else "not reproduced"
        return verdict, f"{hits} Swimmer clusters move R^2 beyond the bar; largest |ΔR^2| {m:.3f}"

    check("Swimmer's second objective (energy) is insensitive to removing any cluster.",
          [("swimmer", p) for p in ("0.25;0.75", "0.5;0.5", "0.75;0.25")], insensitive)  # fmt: skip

    def both_down(sig):
        hits = [
            f"{p} {r.policy} (ΔR1={r.dR1:+.3f}, ΔR2={r.dR2:+.3f})"
            for (_, p), df in sig.items() for _, r in df.iterrows() if r.sig1 and r.sig2 and r.dR1 > 0 and r.dR2 > 0
        ]  # fmt: skip
        if hits:
            return "reproduced", "clusters whose removal lowers both objectives beyond the bar: " + "; ".join(hits)
        return "not reproduced", "no Ant cluster lowers both objectives beyond the bar"

    check("Ant: there are clusters whose removal lowers both objectives (a sign of data quality, not trade-off).",
          [("ant", p) for p in ("0.25;0.75", "0.5;0.5", "0.75;0.25")], both_down)  # fmt: skip
    return out


def describe(table: pd.DataFrame) -> str:
    """Plain sentences on one cell's table: which removal moves the trade-off most, and how."""
    comp = table[table.policy.str.match(r"c\d") & table.R1.notna()]
    if comp.empty:
        return "No complementary policy could be trained."
    top = comp.loc[comp.RAS.idxmax()]
    far = comp.loc[comp.dR.idxmax()]

    def move(r):
        return ", ".join(f"R^{i} {'down' if r[f'dR{i}'] > 0 else 'up'} {abs(r[f'dR{i}']):.1%}" for i in (1, 2))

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
            f"R^{i} {'down' if r[f'dR{i}'] > 0 else 'up'}" for i in _objectives(r.index) if r.get(f"dR{i} beyond control") is True
        ]
        what = "beyond control" if r["beyond control"] else "within what removing as much random data does"
        lines.append(f"{r.policy} ({int(r['size'])} sub-trajectories): ΔR {r.dR:.3f} [{r['dR lo']:.3f}, {r['dR hi']:.3f}] "
                     f"against {r['dR control']:.3f} for random removals of the same size, {what}"
                     + (f"; per objective beyond control: {', '.join(objs)}" if objs else "") + ".")  # fmt: skip
    seeds = int(comp.seeds.iloc[0]) if "seeds" in comp else 1
    note = "" if seeds > 1 else " With one proxy seed, training-seed variation is not in the intervals."
    return " ".join(lines) + note


def expert_quality(cards: dict[str, dict]) -> pd.DataFrame:
    """Our experts' returns at the paper's preferences against the paper's expert rows (w·R and % of it)."""
    rows = []
    for env, card in cards.items():
        ev = pd.DataFrame(card["evaluation"])
        paper = paper_table(env)
        for _, r in ev[ev.paper].iterrows():
            pref = f"{r.w1:g};{r.w2:g}"
            p = paper[(paper.preference == pref) & (paper.policy == "expert")].iloc[0]
            paper_wr = float(np.array([r.w1, r.w2]) @ [p.R1, p.R2])
            rows.append({"env": ENV_NAMES.get(env, env), "preference": pref, "R1": r.R1, "R2": r.R2, "paper R1": p.R1,
                         "paper R2": p.R2, "w·R": r["w.R"], "paper w·R": paper_wr,
                         "% of paper": 100 * r["w.R"] / paper_wr})  # fmt: skip
    return pd.DataFrame(rows)


#: the bar a shipped expert meets at each of the paper's preferences: w·R and R1 (speed) as shares of the paper's expert's
BAR_WR, BAR_R1 = 0.90, 0.80
#: PEDA's MODT(P) on D4MORL expert data, hypervolume with reference point (0, 0) (PEDA, ICLR 2023)
PEDA_HYPERVOLUME = {"halfcheetah": 5.73e6, "ant": 6.21e6, "swimmer": 3.15e4}


def expert_overview(cards: dict[str, dict]) -> pd.DataFrame:
    """One row per expert card: its behaviour learner and budget, the body it was trained on, its hypervolume (and
    its behaviour policy's) beside PEDA's MODT(P), and the recipe's wall times."""
    from .behaviour import learner_label

    rows = []
    for env, card in cards.items():
        wall = card.get("training", {}).get("wall_s", {})
        body = card.get("body")
        gears = " ".join(f"{g:g}" for g in body["actuator_gear"]) if body else ""
        rows.append({
            "env": ENV_NAMES.get(env, env), "behaviour learner": learner_label(card),
            "behaviour steps": card.get("training", {}).get("behaviour_steps"),
            "body: gear, reset noise": f"gear {gears}, noise {body['reset_noise_scale']:g}" if body else "not recorded",
            "hypervolume": card["hypervolume"]["expert"], "behaviour policy": card["hypervolume"].get("behaviour", np.nan),
            "PEDA's MODT(P)": PEDA_HYPERVOLUME.get(env, np.nan),
            "behaviour, dataset, MODT(P) (min)": ", ".join(
                f"{wall[k] / 60:.1f}" for k in ("behaviour_s", "dataset_s", "modt_s") if k in wall
            ),
        })  # fmt: skip
    return pd.DataFrame(rows)


def expert_bar(cards: dict[str, dict]) -> pd.DataFrame:
    """:func:`expert_quality` with the shares of the paper's expert's w·R and R1 and whether each row meets the bar
    (w·R >= BAR_WR and R1 >= BAR_R1 of the paper's expert's, and the front moves monotonically with ω: R1 rises and
    R2 falls across the paper's three preferences by more than 2 standard errors, :func:`preference_response` without
    its 10% size threshold)."""
    q = expert_quality(cards)
    q = q.assign(w1=q.preference.str.split(";").str[0].astype(float)).sort_values(["env", "w1"]).drop(columns="w1")
    q = q.reset_index(drop=True)
    q["% of paper w·R"] = q["% of paper"]
    q["% of paper R1"] = 100 * q.R1 / q["paper R1"]
    monotone = preference_response(cards, min_change=0.0).set_index("env")["responds to ω"]
    q["front monotone in ω"] = q.env.map(monotone)
    q["meets bar"] = (q["% of paper w·R"] >= 100 * BAR_WR) & (q["% of paper R1"] >= 100 * BAR_R1) & q["front monotone in ω"]
    return q


def preference_response(cards: dict[str, dict], z: float = 2.0, min_change: float = 0.1) -> pd.DataFrame:
    """Does each expert's behaviour change with ω? Its returns at the paper's three preferences (by w_1).

    "R1 rises" / "R2 falls": monotone across the three, and the change from the first to the last is larger
    than z standard errors of the difference (the card's evaluation episodes) and than ``min_change`` of |R^i|.
    """
    rows = []
    for env, card in cards.items():
        ev = pd.DataFrame(card["evaluation"])
        ev = ev[ev.paper].sort_values("w1")
        n = card.get("recipe", {}).get("eval_episodes", 1)
        row = {"env": ENV_NAMES.get(env, env)}
        for i, sign in ((1, 1), (2, -1)):
            r, sd = ev[f"R{i}"].to_numpy(), ev[f"R{i} std"].to_numpy()
            for w1, v in zip(ev.w1, r):
                row[f"R{i} at w1={w1:g}"] = v
            se = np.sqrt((sd[0] ** 2 + sd[-1] ** 2) / n)
            row[f"R{i} {'rises' if sign > 0 else 'falls'}"] = bool(
                np.all(sign * np.diff(r) > 0) and sign * (r[-1] - r[0]) > max(z * se, min_change * np.abs(r).mean(), 1e-9)
            )
        row["responds to ω"] = row["R1 rises"] and row["R2 falls"]
        rows.append(row)
    return pd.DataFrame(rows)


def describe_response(resp: pd.DataFrame) -> str:
    """One sentence per expert from :func:`preference_response`."""
    out = []
    for _, r in resp.iterrows():
        r1 = [v for k, v in r.items() if str(k).startswith("R1 at")]
        if r["responds to ω"]:
            out.append(f"the {r.env} expert trades objective 2 for objective 1 as w_1 grows (R^1 {r1[0]:.0f} → {r1[-1]:.0f})")
        else:
            what = [w for w, ok in (("R^1 does not rise", r["R1 rises"]), ("R^2 does not fall", r["R2 falls"])) if not ok]
            what[-1] += " by 10% beyond noise"
            why = " and ".join(what)
            how = "does not respond to ω" if len(what) == 2 else "responds to ω on one objective only"
            out.append(f"the {r.env} expert {how} ({why}; R^1 {r1[0]:.0f} → {r1[-1]:.0f})")
    return "Across ω = (0.25, 0.75), (0.5, 0.5), (0.75, 0.25): " + "; ".join(out) + "."


def population(card: dict) -> pd.DataFrame | None:
    """An ARS expert's behaviour population, one row per grid policy π_j: the preference ω_j it was trained
    at, its probe return R_j, ω_j·R_j, the chunk that was kept, and the preferences of the paper at which
    the population acts with π_j (its best ω·R_j); None for a CAPQL expert."""
    from .experts import PAPER_PREFERENCES

    pop = card.get("training", {}).get("behaviour_population")
    if not pop:
        return None
    R = np.array([p["best_R"] for p in pop])
    chosen = {j: [] for j in range(len(pop))}
    for w in PAPER_PREFERENCES:
        chosen[int(np.argmax(R @ np.array(w)))].append(f"({w[0]:g}, {w[1]:g})")
    return pd.DataFrame(
        {
            "trained at w1": [p["w"][0] for p in pop],
            "R1": R[:, 0],
            "R2": R[:, 1],
            "ω_j·R_j": [p["best_score"] for p in pop],
            "kept step": [p["best_step"] for p in pop],
            "acts at the paper's ω": [", ".join(chosen[j]) for j in range(len(pop))],
        }
    )
