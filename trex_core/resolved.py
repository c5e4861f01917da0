"""A cell's settings resolved: every setting with where it came from, the seeds derived from them and the
proxies the cell would train (what ``trex pla --dry-run`` prints)."""

from __future__ import annotations

from dataclasses import fields

import pandas as pd

from . import envs, proxies, seeding
from .pipeline import NESTED, CellConfig


def resolved(cfg: CellConfig, given: dict[str, str] | None = None) -> pd.DataFrame:
    """Every setting of a cell with where it came from: one row per setting (``sample.m``, ``proxy.steps``, ...)
    with its value and its source. ``given`` names the settings the caller set (``{"sample.m": "option --m"}``,
    or a book profile's); a proxy setting not given comes from the environment's proxy (:data:`proxies.PROXY`)
    when that sets it, anything else is the default. Then the seeds derived from them (:mod:`trex_core.seeding`)."""
    given = given or {}
    env_proxy = proxies.PROXY.get(envs.short_name(cfg.spec), {})
    rows = []
    for f in fields(cfg):
        value = getattr(cfg, f.name)
        parts = [(f"{f.name}.{g.name}", getattr(value, g.name)) for g in fields(value)] if f.name in NESTED else []
        for name, v in parts or [(f.name, value)]:
            source = given.get(name)
            if source is None and name.removeprefix("proxy.") in env_proxy and name.startswith("proxy."):
                source = f"environment (proxies.PROXY[{envs.short_name(cfg.spec)!r}])"
            rows.append({"setting": name, "value": v, "from": source or "default"})
    ranges = seeding.cell_ranges(cfg)
    derived = {
        "seeds.D_k": ranges["D_k"],
        "seeds.selection": ranges["selection"],
        "seeds.report": ranges["report"],
        "seeds.proxy training": seeding.derive("cell", cfg.proxy.seed, cfg.seed),
        "seeds.K-means": seeding.derive("cell", cfg.cluster.random_state, cfg.seed),
    }
    for name, v in derived.items():
        shown = f"{v.start}..{v.stop - 1}" if isinstance(v, range) else v
        rows.append({"setting": name, "value": shown, "from": "derived (trex_core.seeding)"})
    return pd.DataFrame(rows)


def planned(cfg: CellConfig) -> str:
    """The proxies a cell would train, before its clusters are known (k is chosen in [k_min, k_max])."""
    n, r, lo, hi = cfg.proxy_seeds, cfg.controls, cfg.cluster.k_min, cfg.cluster.k_max
    per = n + r
    how = (
        f"each of {cfg.proxy.steps} steps"
        if cfg.proxy_method == "retrain"
        else f"π_k of {cfg.proxy.steps} steps, π_c and the controls warm-started from it for {cfg.warm_steps} steps"
    )
    return (
        f"π_k: {n} training seeds; per cluster c: {n} π_c and {r} size-matched random removals; k from {lo} to {hi} "
        f"(silhouette): {n + lo * per} to {n + hi * per} proxies, {how}"
    )
