"""Figures of the book and of ``trex pla``; every function returns a matplotlib Figure."""

from __future__ import annotations

from itertools import combinations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from . import envs, paper
from .clustering import Clusters


def silhouette(cl: Clusters, ax=None, title: str = ""):
    """Mean silhouette score against k, the chosen k marked."""
    fig, ax = _fig(ax, (4, 3))
    ax.plot(cl.ks, cl.silhouette, "o-")
    ax.axvline(cl.k, color="C3", ls="--", label=f"chosen k = {cl.k}")
    ax.set(xlabel="k", ylabel="mean silhouette", title=title or "Silhouette analysis")
    ax.legend()
    return fig


def pca(cl: Clusters, ax=None, title: str = ""):
    """2-D PCA of the sub-trajectory embeddings, coloured by cluster; stars: representatives."""
    fig, ax = _fig(ax, (4.5, 4))
    for c in range(cl.k):
        m = cl.labels == c
        ax.scatter(*cl.pca[m].T, s=6, alpha=0.6, color=f"C{c}", label=f"c{c} ({m.sum()})")
        ax.scatter(*cl.pca[cl.representative[c]], marker="*", s=160, color=f"C{c}", edgecolor="k", zorder=3)
    ax.set(xlabel="PC 1", ylabel="PC 2", title=title or "Sub-trajectory embeddings")
    ax.legend(fontsize=7, markerscale=2)
    return fig


def tradeoff(df: pd.DataFrame, ax=None, title: str = "", objectives: tuple[int, int] = (1, 2)):
    """Every policy at its mean (R^i, R^j) with its 95% interval (tables with intervals) or the spread (±1 std)
    over the report episodes; ``objectives`` = (i, j), the plane shown."""
    fig, ax = _fig(ax, (5, 4))
    x, y = (f"R{i}" for i in objectives)
    for _, r in df.iterrows():
        fixed = {"expert": ("k", "s"), "original": ("C7", "D")}
        style = fixed[r["policy"]] if r["policy"] in fixed else (f"C{int(r['policy'][1:])}", "o")
        if np.isnan(r[x]):  # a cluster too large to remove: no policy to plot
            continue
        if pd.notna(r.get(f"{x} lo", np.nan)):
            xerr = [[r[x] - r[f"{x} lo"]], [r[f"{x} hi"] - r[x]]]
            yerr = [[r[y] - r[f"{y} lo"]], [r[f"{y} hi"] - r[y]]]
        else:
            xerr, yerr = r.get(f"{x} std", np.nan), r.get(f"{y} std", np.nan)
        ax.errorbar(r[x], r[y], xerr=xerr, yerr=yerr, fmt=style[1], color=style[0], capsize=3, label=r["policy"])
    orig = df[df.policy == "original"].iloc[0]
    ax.axvline(orig[x], color="C7", lw=0.6, ls=":")
    ax.axhline(orig[y], color="C7", lw=0.6, ls=":")
    ax.set(xlabel=f"$R^{objectives[0]}$", ylabel=f"$R^{objectives[1]}$", title=title or "Trade-off plane")
    ax.legend(fontsize=7)
    return fig


def tradeoff_planes(df: pd.DataFrame, title: str = ""):
    """:func:`tradeoff` in every plane (R^i, R^j), i < j: one plane for two objectives, three for three, ..."""
    n = sum(1 for c in df.columns if str(c)[0] == "R" and str(c)[1:].isdigit())
    return _planes(n, lambda ax, ij: tradeoff(df, ax=ax, objectives=ij, title=_plane(ij)), title)


def front(points: dict[str, np.ndarray], ax=None, title: str = "", objectives: tuple[int, int] = (1, 2)):
    """Pareto fronts: {label: (N, n_obj) returns}, in the plane ``objectives`` = (i, j)."""
    fig, ax = _fig(ax, (5, 4))
    i, j = (o - 1 for o in objectives)
    for c, (label, P) in enumerate(points.items()):
        P = np.asarray(P)
        kw = {"s": 4, "alpha": 0.3} if label.startswith("dataset") else {"s": 30}
        ax.scatter(P[:, i], P[:, j], color=f"C{c}", label=label, **kw)
    ax.set(xlabel=f"$R^{objectives[0]}$", ylabel=f"$R^{objectives[1]}$", title=title or "Returns across preferences")
    ax.legend(fontsize=8)
    return fig


def paper_front(
    fronts: dict[str, pd.DataFrame], experts: dict[str, pd.DataFrame], paper_points: np.ndarray, ax=None, title=""
):
    """What a body allows against the paper's expert: behaviour policies' fronts ({label: evaluation rows}, each a
    grey line through its preferences in the order of w_1), each expert's returns at the paper's preferences
    ({label: rows with R1, R2}, joined in the order of ω) and the paper's expert points (3, 2), numbered 1-3 in
    the paper's order."""
    fig, ax = _fig(ax, (5, 4))
    for n, (label, front) in enumerate(fronts.items()):
        f = front.sort_values("w1")
        ax.plot(f.R1, f.R2, ["-", "--", ":"][n % 3], color="0.6", lw=1, marker=".", ms=4, label=label)
    for c, (label, e) in enumerate(experts.items()):
        ax.plot(e.R1, e.R2, "o-", color=f"C{c}", ms=6, lw=1, label=label)
    ax.scatter(paper_points[:, 0], paper_points[:, 1], marker="*", s=160, color="k", zorder=5, label="paper's expert")
    for n, (x, y) in enumerate(paper_points, 1):
        ax.annotate(str(n), (x, y), textcoords="offset points", xytext=(6, 4), fontsize=9)
    ax.set(xlabel="$R^1$", ylabel="$R^2$", title=title)
    ax.legend(fontsize=7)
    return fig


def front_planes(points: dict[str, np.ndarray], title: str = ""):
    """:func:`front` in every plane (R^i, R^j), i < j."""
    n = np.asarray(next(iter(points.values()))).shape[1]
    return _planes(n, lambda ax, ij: front(points, ax=ax, objectives=ij, title=_plane(ij)), title)


def _plane(ij) -> str:
    return f"$R^{ij[0]}$ against $R^{ij[1]}$"


def _planes(n_obj: int, draw, title: str):
    pairs = list(combinations(range(1, n_obj + 1), 2))
    fig, axes = plt.subplots(1, len(pairs), figsize=(5 * len(pairs), 4), layout="constrained", squeeze=False)
    for ax, ij in zip(axes[0], pairs):
        draw(ax, ij)
    if title:
        fig.suptitle(title)
    return fig


def training(card: dict, paper_score: float | None = None, ax=None, title: str = ""):
    """An expert card's training: the behaviour policy's probe (mean w·R over the paper's preferences, one
    deterministic episode each) after every chunk, the exported chunk marked; the paper expert's mean w·R
    as a dashed line when given."""
    fig, ax = _fig(ax, (4.5, 3.5))
    t = card["training"]
    probes = t.get("behaviour_probes") or []
    steps = np.array([p["step"] for p in probes])
    scores = np.array([p["probe_score"] for p in probes])
    ax.plot(steps, scores, "o-", ms=4, label="behaviour policy (probe)")
    exported = t.get("behaviour_exported_step")
    if exported in set(steps.tolist()):
        ax.scatter([exported], scores[steps == exported], marker="*", s=180, color="C3", zorder=3, label="exported")
    if paper_score is not None:
        ax.axhline(paper_score, color="k", ls="--", lw=1, label="paper's expert")
    ax.set_xlim(left=0)
    ax.set(xlabel="environment steps", ylabel="mean w·R at the paper's ω", title=title or "Behaviour-policy training")
    ax.legend(fontsize=7)
    return fig


def effects(df: pd.DataFrame, ax=None, title: str = "", legend: bool = True):
    """Each cluster's per-objective effect ΔR^i with its 95% interval (an interval table,
    :func:`trex_core.attribution.attribute` with seeds): a filled marker where the verdict is up or down (beyond the
    controls, interval excluding 0), a hollow one otherwise; the size-matched random removals' ΔR^i as grey dots
    beside each cluster (what removing as much random data does)."""
    from .attribution import objectives

    fig, ax = _fig(ax, (5, 3))
    comp = df[df.policy.str.match(r"c\d+$") & df.dR.notna()].reset_index(drop=True)
    objs = objectives(df.columns)
    width = 0.7 / max(1, len(objs))
    for j, i in enumerate(objs):
        x = np.arange(len(comp)) + (j - (len(objs) - 1) / 2) * width
        controls = sorted(
            c for c in df.columns if c.startswith(f"dR{i} control") and c[len(f"dR{i} control") :].isdigit()
        )
        for xi, (_, r) in zip(x, comp.iterrows()):
            vals = [r[c] for c in controls if pd.notna(r[c])]
            ax.scatter([xi + width * 0.3] * len(vals), vals, s=6, color="0.6", zorder=1)
        moved = comp.get(f"dR{i} verdict", pd.Series([""] * len(comp))).isin(["up", "down"]).to_numpy()
        y, lo, hi = (comp[f"dR{i}{suffix}"].to_numpy(float) for suffix in ("", " lo", " hi"))
        ax.errorbar(x, y, yerr=[y - lo, hi - y], fmt="none", ecolor=f"C{j}", elinewidth=1, zorder=2)
        ax.scatter(x[moved], y[moved], color=f"C{j}", s=28, zorder=3)
        ax.scatter(x[~moved], y[~moved], facecolor="white", edgecolor=f"C{j}", s=28, zorder=3)
        ax.scatter([], [], color=f"C{j}", s=28, label=rf"$\Delta R^{{{i}}}$")
    ax.axhline(0, color="k", lw=0.6)
    ax.set_xticks(np.arange(len(comp)), [f"{p}\n({int(n)})" for p, n in zip(comp.policy, comp["size"])])
    ax.set(ylabel=r"$\Delta R^i$ (> 0: removal lowers $R^i$)", title=title)
    if legend:
        ax.scatter([], [], s=6, color="0.6", label="random removals")
        ax.legend(fontsize=7, ncols=len(objs) + 1, title="filled: moves beyond the controls", title_fontsize=7)
    return fig


def controllability(cards: dict[str, dict], names: dict[str, str] | None = None):
    """Each expert's R^i against its weight w_i over the card's evaluation grid, one row per expert, one panel per
    objective, with the rank correlation in the panel's title (:func:`trex_core.experts.quality.controllability`); grey
    crosses are the behaviour policy it was distilled from, on the same grid."""
    from .experts.quality import controllability as table

    rho = table(cards).groupby("env")
    cols = int(rho.size().max()) if cards else 1
    size = (3.2 * cols, 2.4 * len(cards))
    fig, axes = plt.subplots(len(cards), cols, figsize=size, layout="constrained", squeeze=False)
    for row, (env, card) in zip(axes, cards.items()):
        ev = pd.DataFrame(card["evaluation"]).query("~paper")
        mine = rho.get_group(envs.display_name(env)).set_index("objective")["rank correlation of w_i and R^i"]
        for i, ax in enumerate(row, start=1):
            if i not in mine.index:
                ax.set_visible(False)
                continue
            if card.get("behaviour_evaluation"):
                beh = pd.DataFrame(card["behaviour_evaluation"]).query("~paper")
                ax.scatter(beh[f"w{i}"], beh[f"R{i}"], s=14, marker="x", color="0.6", label="behaviour policy")
            ax.scatter(ev[f"w{i}"], ev[f"R{i}"], s=10, color=f"C{i - 1}", label="expert")
            name = (names or {}).get(env, env)
            ax.set(xlabel=f"$w_{i}$", ylabel=f"$R^{i}$", title=f"{name}: ρ = {mine[i]:.2f}")
            ax.title.set_fontsize(9)
    axes[0, 0].legend(fontsize=7)
    return fig


def _fig(ax, size):
    if ax is None:
        fig, ax = plt.subplots(figsize=size, layout="constrained")
        return fig, ax
    return ax.figure, ax


def agreement(both: pd.DataFrame, ax=None):
    """Retraining's cluster-mean ΔR^i against another method's, one point per (cluster, objective) pair with two
    standard errors over the seeds each way, one colour per environment, and the diagonal
    (:func:`trex_core.agreement.pairs` of both methods merged: ``dR retrain``, ``dR new``, ``se ...``)."""
    fig, ax = _fig(ax, (6, 6))
    for env in paper.ENVS:
        part = both[np.array([c[0] == env for c in both.cell], dtype=bool)]
        ax.errorbar(
            part["dR retrain"],
            part["dR new"],
            xerr=2 * part["se retrain"],
            yerr=2 * part["se new"],
            fmt="o",
            alpha=0.8,
            label=paper.NAMES[env],
            elinewidth=0.8,
            capsize=0,
        )
    lim = max(both[["dR retrain", "dR new"]].abs().max()) * 1.1 if len(both) else 1.0
    ax.plot([-lim, lim], [-lim, lim], color="grey", lw=0.8)
    ax.set(xlabel="ΔR^i, retrained", ylabel="ΔR^i, warm-started", xlim=(-lim, lim), ylim=(-lim, lim))
    ax.set_title("Each (cluster, objective): cluster-mean ΔR^i ± 2 standard errors over seeds", fontsize=9)
    ax.legend()
    return fig


def stability(resampled: pd.DataFrame, verdicts: pd.DataFrame | None = None):
    """What survives a new D_k, one row per cell: left, the adjusted Rand index of each re-sampled D_k's clustering
    against the seed-0 centroids' (:func:`trex_core.stability.resample`, seed 0 left out: 1 by construction),
    labelled with its k; right, for each further attributed sample (:func:`trex_core.stability.verdict`), the share
    of matched (cluster, objective) verdicts that equal seed 0's, filled where the most influential cluster (largest
    ΔR(c)) persists. Both tables have ``env`` and ``preference`` (``"(0.25, 0.75)"`` or ``"0.25, 0.75"``)."""

    def label(df):
        return df.env.astype(str) + " (" + df.preference.astype(str).str.strip("()") + ")"

    res = resampled[resampled.seed != 0].assign(cell=lambda d: label(d))
    cells = list(dict.fromkeys(res.cell))
    y = {c: i for i, c in enumerate(cells)}
    panels = 2 if verdicts is not None and len(verdicts) else 1
    fig, axes = plt.subplots(1, panels, figsize=(4.2 * panels + 1.8, 0.42 * len(cells) + 1.2), layout="constrained")
    axes = np.atleast_1d(axes)
    offsets = np.linspace(-0.18, 0.18, max(res.groupby("cell").size().max(), 1))
    for cell, g in res.groupby("cell", sort=False):
        for off, (_, r) in zip(offsets, g.iterrows()):
            axes[0].plot(r["ARI vs seed 0"], y[cell] + off, "o", color="C0", ms=5)
            axes[0].annotate(
                f"k={int(r.k)}",
                (r["ARI vs seed 0"], y[cell] + off),
                xytext=(4, -3),
                fontsize=7,
                textcoords="offset points",
            )
    axes[0].set(xlim=(-0.05, 1.12), xlabel="ARI of a new $D_k$ against seed 0 (1: the same partition)")
    axes[0].set_title("The clusters under other sampling seeds", fontsize=9)
    if panels == 2:
        v = verdicts.assign(cell=lambda d: label(d), share=lambda d: d["verdicts persist"] / d["verdicts compared"])
        for cell, g in v.groupby("cell", sort=False):
            if cell not in y:
                y[cell] = len(y)
                cells.append(cell)
            for off, (_, r) in zip(np.linspace(-0.12, 0.12, len(g)), g.iterrows()):
                filled = bool(r["top cluster persists"])
                axes[1].plot(r.share, y[cell] + off, "s", ms=6, color="C1", mfc="C1" if filled else "none")
        axes[1].plot([], [], "s", color="C1", label="most influential cluster persists")
        axes[1].plot([], [], "s", color="C1", mfc="none", label="it does not")
        axes[1].set(xlim=(-0.05, 1.05), xlabel="share of seed 0's verdicts that persist")
        axes[1].set_title("Whole attributions on other samples of $D_k$", fontsize=9)
        axes[1].legend(fontsize=7, loc="lower left")
    for ax in axes:
        ax.set_yticks(range(len(cells)), cells if ax is axes[0] else [""] * len(cells), fontsize=8)
        ax.set_ylim(len(cells) - 0.5, -0.5)
        ax.grid(axis="x", alpha=0.3)
    return fig
