"""Why this action, here? Per-state attribution: which cluster's removal changes π_k's action at one state of D_k.

A finished cell holds π_k and every π_c with N training seeds and R size-matched random removals per cluster. At a
state s_t of D_k (episode e, step t, with its history window of K steps, teacher-forced as in training) each of them
gives an action. Per cluster c the action change is ‖a_c - a_k‖ for each seed (π_c against π_k of the same seed),
compared with the same change of the cluster's random removals (each against π_k of its seed) by the rule of the
findings (:func:`trex_core.statistics.compare`: the controls as a null distribution); per action dimension the mean
change over the seeds. Nothing is trained: everything is read from the cell's caches. Deshmukh et al. (ICLR 2023)
attribute single-objective offline RL decisions to trajectory clusters; this is the same question for one
preference of a multi-objective policy.
"""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
import torch

from . import artifacts, statistics
from .modt import MODT


def models(cell) -> dict[str, MODT]:
    """Every proxy of a finished cell (:class:`trex_core.pipeline.CellResult`), by item name, from its caches (the
    warm-started ones where the cell was attributed with warm starts)."""
    first = "policies-common" if getattr(cell.config, "coupling", "independent") == "common" else "policies"
    stages = [first] + (["warm-start"] if cell.config.proxy_method == "warm-start" else [])
    out = {}
    for stage in stages:
        for name in cell.returns:
            path = cell.directory / stage / f"{name}.pt"
            if name != "expert" and path.exists() and (stage == "warm-start" or name not in out):
                out[name] = MODT.from_checkpoint(artifacts.load_checkpoint(path))
    return out


@torch.no_grad()
def actions_at(proxies: dict[str, MODT], episodes, episode: int, step: int) -> dict[str, np.ndarray]:
    """Each proxy's action at step ``step`` of episode ``episode`` of D_k, from the window of the K steps before it
    (states, actions, weighted returns-to-go, timesteps, as in training)."""
    n_steps = int(episodes.lengths[episode]) if 0 <= episode < len(episodes.lengths) else 0
    if not 0 <= episode < len(episodes.lengths) or not 0 <= step < n_steps:
        raise ValueError(
            f"episode {episode}, step {step}: D_k has episodes 0..{len(episodes.lengths) - 1}"
            + (f" and episode {episode} has steps 0..{n_steps - 1}" if n_steps else "")
        )
    rtg = episodes.rtg()
    out = {}
    for name, model in proxies.items():
        a = max(0, step - model.cfg.context + 1)
        sl = slice(a, step + 1)
        pred = model(
            torch.as_tensor(episodes.obs[episode, sl][None], dtype=torch.float32),
            torch.as_tensor(episodes.actions[episode, sl][None], dtype=torch.float32),
            torch.as_tensor(rtg[episode, sl][None], dtype=torch.float32),
            torch.arange(a, step + 1)[None],
            torch.as_tensor(episodes.preference, dtype=torch.float32)[None],
        )
        out[name] = pred[0, -1].numpy()
    return out


def explain_state(cell, episode: int, step: int) -> pd.DataFrame:
    """One row per cluster of the cell: the action change at (episode, step) with its 95% interval over seeds, the
    controls' mean change, whether the change is beyond the controls, the detectable change, and the mean change
    in each action dimension (``da<j>``)."""
    acts = actions_at(models(cell), cell.episodes, episode, step)
    seeds = sorted(int(m.group(1)) for n in acts if (m := re.fullmatch(r"original\.s(\d+)", n)))
    rows = []
    for c in sorted({int(m.group(1)) for n in acts if (m := re.fullmatch(r"c(\d+)\.s\d+", n))}):
        x, y = _changes(acts, c, seeds)
        lo, hi = _t_interval(x)
        cmp = statistics.compare(x, y)
        mean_change = np.mean([acts[f"c{c}.s{s}"] - acts[f"original.s{s}"] for s in seeds if f"c{c}.s{s}" in acts], 0)
        rows.append(
            {
                "cluster": f"c{c}",
                "size": int(cell.clusters.sizes[c]),
                "in cluster": bool(_member(cell, episode, step, c)),
                "ΔA": float(x.mean()),
                "ΔA lo": lo,
                "ΔA hi": hi,
                "ΔA control": float(y.mean()) if len(y) else np.nan,
                "beyond control": cmp["beyond control"],
                "detectable": cmp["mde"],
                **{f"da{j}": float(v) for j, v in enumerate(mean_change)},
            }
        )
    return pd.DataFrame(rows)


def _changes(acts: dict[str, np.ndarray], c: int, seeds: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """The action changes of removing cluster c: each seed's π_c against π_k of that seed (``x``), each control
    against π_k of its seed (``y``); the norm over the last axis (one state or every state of D_k)."""
    x = np.stack(
        [np.linalg.norm(acts[f"c{c}.s{s}"] - acts[f"original.s{s}"], axis=-1) for s in seeds if f"c{c}.s{s}" in acts]
    )
    controls = sorted(n for n in acts if n.startswith(f"c{c}.control"))
    y = (
        np.stack([np.linalg.norm(acts[n] - acts[_base(n, seeds)], axis=-1) for n in controls])
        if controls
        else np.empty(0)
    )
    return x, y


def _base(control: str, seeds: list[int]) -> str:
    """The π_k a control is compared with: the one of its training seed (control r: seed r mod N)."""
    return f"original.s{seeds[int(control.rsplit('control', 1)[1]) % len(seeds)]}"


def _t_interval(x: np.ndarray) -> tuple[float, float]:
    """The 95% t-interval of the mean of ``x`` (its seeds' action changes); (nan, nan) with fewer than two. A
    change is a norm, so its mean is at least 0: the lower end is clipped there (the t-interval's symmetric lower
    end can fall below 0 at N = 3, which no mean of norms can)."""
    from scipy import stats

    if len(x) < 2:
        return float("nan"), float("nan")
    half = stats.t.ppf(1 - (1 - statistics.LEVEL) / 2, len(x) - 1) * x.std(ddof=1) / np.sqrt(len(x))
    return max(0.0, float(x.mean() - half)), float(x.mean() + half)


def _member(cell, episode: int, step: int, c: int) -> bool:
    """Whether a sub-trajectory of cluster c covers (episode, step)."""
    seg, labels = cell.segments, cell.clusters.labels
    length = seg.obs.shape[1]
    cover = (seg.episode == episode) & (seg.start <= step) & (step < seg.start + length)
    return bool((labels[cover] == c).any())


def figure(table: pd.DataFrame, title: str = ""):
    """Bars of each cluster's action change with its interval over seeds (red: beyond control); the mean change of
    the cluster's random removals as a dashed line across its bar."""
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    fig, ax = plt.subplots(figsize=(1.6 + 0.9 * len(table), 3.4), layout="constrained")
    x = np.arange(len(table))
    err = np.array([table["ΔA"] - table["ΔA lo"], table["ΔA hi"] - table["ΔA"]]).clip(0)
    ax.bar(x, table["ΔA"], yerr=err, color=["tab:red" if b else "tab:grey" for b in table["beyond control"]], capsize=4)
    ax.hlines(table["ΔA control"], x - 0.42, x + 0.42, colors="tab:blue", linestyles="--", lw=2)
    ax.set_xticks(x, [f"{c}\n({n})" for c, n in zip(table.cluster, table["size"])])
    ax.set(ylabel="‖a_c − a_k‖", title=title)
    handles = [
        Patch(color="tab:red", label="beyond control"),
        Patch(color="tab:grey", label="within"),
        Line2D([], [], color="tab:blue", ls="--", lw=2, label="random removals of its size"),
    ]
    fig.legend(handles=handles, loc="outside lower center", ncols=3, fontsize=8, frameon=False)
    return fig


def dependence(cell) -> pd.DataFrame:
    """Every state of D_k's sub-trajectories and every cluster at once: the action change of removing the cluster
    (mean over seeds), its controls' mean, the change beyond them in units of the rule's standard deviation
    (``score``) and whether it is beyond control (the rule of :func:`explain_state`, teacher-forced on the
    sub-trajectories' windows). One row per (sub-trajectory, step, cluster)."""
    from scipy import stats

    from .attribution import predict_actions

    acts = {name: predict_actions(m, cell.segments) for name, m in models(cell).items()}
    seeds = sorted(int(m.group(1)) for n in acts if (m := re.fullmatch(r"original\.s(\d+)", n)))
    seg = cell.segments
    S, L = seg.obs.shape[:2]
    rows = []
    for c in sorted({int(m.group(1)) for n in acts if (m := re.fullmatch(r"c(\d+)\.s\d+", n))}):
        x, y = _changes(acts, c, seeds)
        if len(y) < 2:
            continue
        d = x.mean(0) - y.mean(0)
        sd = y.std(0, ddof=1) * np.sqrt(1 + 1 / len(y))
        crit = stats.t.ppf(1 - (1 - statistics.LEVEL) / 2, len(y) - 1)
        score = np.where(sd > 0, d / np.maximum(sd, 1e-12), 0.0)
        rows.append(
            pd.DataFrame(
                {
                    "segment": np.repeat(np.arange(S), L),
                    "episode": np.repeat(seg.episode, L),
                    "step": (seg.start[:, None] + np.arange(L)).ravel(),
                    "cluster": f"c{c}",
                    "in cluster": np.repeat(cell.clusters.labels == c, L),
                    "ΔA": x.mean(0).ravel(),
                    "ΔA control": y.mean(0).ravel(),
                    "score": score.ravel(),
                    "beyond control": (np.abs(d) > crit * sd).ravel(),
                }
            )
        )
    return pd.concat(rows, ignore_index=True) if rows else pd.DataFrame()


def summary(dep: pd.DataFrame) -> pd.DataFrame:
    """Per cluster, from :func:`dependence`: how often removing it changes the action beyond control inside its own
    sub-trajectories and outside them."""
    out = dep.groupby(["cluster", "in cluster"])["beyond control"].mean().unstack("in cluster")
    return out.rename(columns={True: "beyond control inside", False: "beyond control outside"}).reset_index()


def top_states(dep: pd.DataFrame, n: int = 3) -> pd.DataFrame:
    """The n states of D_k whose action depends most on one cluster: the largest change beyond the controls (in the
    rule's units) among the pairs beyond control, one row per state (its cluster of largest score)."""
    hits = dep[dep["beyond control"] & (dep.score > 0)].sort_values("score", ascending=False)
    return hits.drop_duplicates(["episode", "step"]).head(n).reset_index(drop=True)
