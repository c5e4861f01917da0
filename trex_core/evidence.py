"""What an attribution measured: every proxy's returns, the evidence its findings are computed from.

A cell trains π_k (N seeds), every π_c (N seeds) and R size-matched random removals per cluster (one seed each,
:mod:`trex_core.proxies`). :class:`Evidence` keeps, for each of them, which policy it is, its cluster, its
training seed replicate, how many of D_k's sub-trajectories it was trained without, and its report returns (per
episode and objective where they were recorded, else the mean over the episodes); the expert's returns beside
them. Nothing decided is stored: the table, the verdicts and the claims are pure functions of this evidence
(:mod:`trex_core.findings`), computed when a page runs, so a better rule never needs retraining.

Which sub-trajectories a proxy lacks is not stored: a π_c lacks its cluster (the record's ``clusters.npz``
labels), a control the draw :func:`trex_core.proxies.plan` makes again from the labels and the cell's seed.

:func:`from_table` converts a record written before the evidence existed (its table's per-seed means and
per-control ΔR^i): the seed means are exact, each control's mean return is R̄_k^i (1 - ΔR^i) (exact up to
floating point), the report episodes themselves are lost (``per_episode`` is None) and the expert has its mean
and standard deviation only.
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from . import artifacts

#: the action deviation's columns (:func:`trex_core.attribution.action_deviation`)
ACTION_COLUMNS = ("ΔA", "ΔA(in c)", "ΔA(rest)")


@dataclass
class Evidence:
    """The measured returns of one attribution (one cell, one sample of D_k, one proxy method)."""

    preference: list[float]
    """ω"""
    n_segments: int
    """|D_k|: sub-trajectories"""
    sizes: dict[str, int]
    """{``c<c>``: |c|} for every cluster, trained or not"""
    names: list[str]
    """each proxy's item name: ``original.s<s>``, ``c<c>.s<s>``, ``c<c>.control<r>``"""
    means: np.ndarray
    """(P, n_obj) each proxy's mean report return"""
    expert_mean: np.ndarray
    """(n_obj,) the expert's mean report return"""
    expert_std: np.ndarray
    """(n_obj,) the standard deviation of its report episodes"""
    expert_episodes: int
    """how many report episodes the expert was evaluated on"""
    per_episode: np.ndarray | None = None
    """(P, E, n_obj) each proxy's report returns per episode, the same episode seeds for every proxy (None in a
    converted record)"""
    expert_per_episode: np.ndarray | None = None
    """(E, n_obj) the expert's (None in a converted record)"""
    notes: dict[str, str] = field(default_factory=dict)
    """{``c<c>``: why it was not trained} and anything else the attribution said of a cluster"""
    actions: dict[str, dict[str, float]] = field(default_factory=dict)
    """{``c<c>``: its action deviation ΔA, ΔA(in c), ΔA(rest)} (:func:`trex_core.attribution.action_deviation`)"""

    def __post_init__(self):
        self.means = np.asarray(self.means, float).reshape(len(self.names), -1)
        self.expert_mean, self.expert_std = np.asarray(self.expert_mean, float), np.asarray(self.expert_std, float)
        if self.per_episode is not None:
            self.per_episode = np.asarray(self.per_episode, float)
        if self.expert_per_episode is not None:
            self.expert_per_episode = np.asarray(self.expert_per_episode, float)

    @property
    def n_obj(self) -> int:
        return self.means.shape[1]

    @property
    def proxies(self) -> pd.DataFrame:
        """One row per proxy: name, policy, kind, cluster (-1 for π_k), replicate, removed (|removal|), fraction
        (of D_k), and R1..Rn (mean report returns)."""
        rows = []
        for name, m in zip(self.names, self.means):
            policy, _, rest = name.partition(".")
            kind = "original" if policy == "original" else ("control" if rest.startswith("control") else "cluster")
            cluster = -1 if kind == "original" else int(policy[1:])
            replicate = int(re.sub(r"\D", "", rest))
            removed = 0 if kind == "original" else self.sizes[policy]
            rows.append(
                {
                    "name": name,
                    "policy": name if kind == "control" else policy,
                    "kind": kind,
                    "cluster": cluster,
                    "replicate": replicate,
                    "removed": removed,
                    "fraction": removed / self.n_segments,
                    **{f"R{i + 1}": float(v) for i, v in enumerate(m)},
                }
            )
        return pd.DataFrame(rows)


def episode_share(ev: Evidence) -> pd.DataFrame:
    """How much of a seed mean's variance its report episodes are: for each group of proxies trained alike (π_k's
    seeds, each π_c's seeds; the controls have one seed each) and each objective, s_e^2 / E over s_m^2, where
    s_e^2 is the episodes' variance within a seed (pooled over the group's seeds), E the episodes per seed and
    s_m^2 the variance of the group's seed means (which holds the episodes' part and the training seed's).
    One row per group and objective: group, objective, episodes, share. Empty for a record without per-episode
    returns (converted ones) or with fewer than 3 seeds a group."""
    if ev.per_episode is None:
        return pd.DataFrame(columns=["group", "objective", "episodes", "share"])
    p, rows = ev.proxies, []
    for group, g in p[p.kind != "control"].groupby("policy", sort=False):
        if len(g) < 3:
            continue
        per = ev.per_episode[g.index.to_numpy()]  # (seeds, E, objectives)
        within, between = per.var(1, ddof=1).mean(0) / per.shape[1], per.mean(1).var(0, ddof=1)
        for i in range(ev.n_obj):
            if between[i] > 0:
                rows.append(
                    {"group": group, "objective": i + 1, "episodes": per.shape[1], "share": within[i] / between[i]}
                )
    return pd.DataFrame(rows, columns=["group", "objective", "episodes", "share"])


def from_returns(preference, n_segments: int, labels: np.ndarray, returns: dict, notes=None, actions=None) -> Evidence:
    """The evidence of a computed cell: ``returns`` {item name: :class:`trex_core.evaluation.Returns`} (``expert``
    and every proxy), ``labels`` the clusters of D_k's sub-trajectories, ``actions`` {c: ΔA dict}."""
    labels = np.asarray(labels)
    names = sorted(n for n in returns if n != "expert")
    per = np.stack([returns[n].per_episode for n in names])
    e = returns["expert"]
    return Evidence(
        preference=[float(x) for x in preference],
        n_segments=int(n_segments),
        sizes={f"c{c}": int((labels == c).sum()) for c in range(int(labels.max()) + 1)},
        names=names,
        means=per.mean(1),
        expert_mean=e.mean,
        expert_std=e.std,
        expert_episodes=len(e.per_episode),
        per_episode=per,
        expert_per_episode=e.per_episode,
        notes=dict(notes or {}),
        actions={f"c{c}": {k: float(v) for k, v in a.items()} for c, a in (actions or {}).items()},
    )


def from_table(table: pd.DataFrame, n_segments: int, expert_episodes: int) -> Evidence:
    """The evidence of a record written before evidence was kept, from its attribution ``table``."""
    n = len([c for c in table.columns if re.fullmatch(r"R\d+", c)])
    obj = range(1, n + 1)
    expert = table[table.policy == "expert"].iloc[0]
    k = table[table.policy == "original"].iloc[0]
    Rk = np.array([k[f"R{i}"] for i in obj], float)
    names, means, sizes, notes, actions = [], [], {}, {}, {}

    def seeds(row, policy):
        for s in range(int(row["seeds"])):
            names.append(f"{policy}.s{s}")
            means.append([row[f"R{i} s{s}"] for i in obj])

    seeds(k, "original")
    for _, row in table[table.policy.str.fullmatch(r"c\d+")].iterrows():
        sizes[row.policy] = int(row["size"])
        if isinstance(row.get("note"), str) and row["note"]:
            notes[row.policy] = row["note"]
        if pd.isna(row["R1"]):
            continue
        actions[row.policy] = {a: float(row[a]) for a in ACTION_COLUMNS if a in row and pd.notna(row[a])}
        seeds(row, row.policy)
        controls = sorted({int(m.group(1)) for c in table.columns if (m := re.fullmatch(r"dR1 control(\d+)", c))})
        for r in controls:
            if pd.notna(row[f"dR1 control{r}"]):
                names.append(f"{row.policy}.control{r}")
                means.append([Rk[i - 1] - row[f"dR{i} control{r}"] * abs(Rk[i - 1]) for i in obj])
    order = np.argsort(names, kind="stable")
    return Evidence(
        preference=[float(x) for x in str(k.preference).split(";")],
        n_segments=int(n_segments),
        sizes=sizes,
        names=[names[i] for i in order],
        means=np.asarray(means, float)[order],
        expert_mean=np.array([expert[f"R{i}"] for i in obj], float),
        expert_std=np.array([expert[f"R{i} std"] for i in obj], float),
        expert_episodes=int(expert_episodes),
        notes=notes,
        actions=actions,
    )


def save(path: Path, ev: Evidence) -> Path:
    """``evidence.json``: small, readable, no pickled objects."""
    d = asdict(ev)
    for name in ("means", "expert_mean", "expert_std", "per_episode", "expert_per_episode"):
        d[name] = None if d[name] is None else np.asarray(d[name]).tolist()
    return artifacts.save_json(Path(path), d)


def load(path: Path) -> Evidence:
    return Evidence(**artifacts.load_json(Path(path)))
