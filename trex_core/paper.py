"""The paper itself: its environments, preferences and names, its Tables 1-3, and the figures it compares with.

Everything the book checks against the paper comes from here. The tables are package data
(``trex_core/data/paper_tables.csv``, a copy of the published numbers: one row per environment, preference
and policy, with R^1, R^2, ΔR^1, ΔR^2, ΔR(c) and RAS(c) as printed), so an installed package finds them.
"""

from __future__ import annotations

from importlib.resources import files

import numpy as np
import pandas as pd

from . import envs
from .environments import paper_envs

#: the paper's environments, in its order (short names of :data:`trex_core.envs.PAPER_ENVS`)
ENVS: tuple[str, ...] = tuple(envs.PAPER_ENVS)
#: the paper's display name of each of its environments
NAMES: dict[str, str] = {name: display for name, (_, _, display) in envs.PAPER_ENVS.items()}
#: the paper's three preferences ω_k = (w_1, w_2), in its order
PREFERENCES: list[tuple[float, float]] = [(0.25, 0.75), (0.5, 0.5), (0.75, 0.25)]
#: PEDA's MODT(P) on D4MORL expert data: hypervolume with reference point (0, 0) (Zhu et al., ICLR 2023)
PEDA_HYPERVOLUME: dict[str, float] = {name: d.hypervolume for name, d in paper_envs().items()}


def tables_path():
    """Where the paper's Tables 1-3 are (a Traversable of the installed package)."""
    return files("trex_core") / "data" / "paper_tables.csv"


def table(env: str | None = None) -> pd.DataFrame:
    """The paper's Tables 1-3 (all environments, or one by short or display name)."""
    with tables_path().open() as f:
        t = pd.read_csv(f)
    return t if env is None else t[t.env == NAMES.get(env, env)].reset_index(drop=True)


def tag(w) -> str:
    """A preference as the tables write it: (0.5, 0.5) -> "0.5;0.5"."""
    return ";".join(f"{x:g}" for x in w)


def weights(tag: str) -> np.ndarray:
    """The inverse of :func:`tag`: "0.5;0.5" -> array([0.5, 0.5])."""
    return np.array([float(x) for x in tag.split(";")])


def proxy_gap_limit() -> float:
    """The largest proxy gap |w·R_k - w·R_E| / |w·R_E| in the paper's own tables: our π_k may be as far from our
    expert as the paper's furthest π_k was from its expert."""
    gaps = []
    for (_, pref), g in table().groupby(["env", "preference"]):
        w = weights(pref)
        e, o = (g[g.policy == p][["R1", "R2"]].values[0] @ w for p in ("expert", "original"))
        gaps.append(abs(o - e) / abs(e))
    return float(max(gaps))
