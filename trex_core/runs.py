"""A cell's run folder (``runs/<env>/<ω>/seed<n>``): its name, the settings it recorded, what it holds, the room a
run needs before it starts, and what ``trex show --run`` prints."""

from __future__ import annotations

import re
from dataclasses import fields
from pathlib import Path

from . import artifacts, cache, envs


def room(cfg, spec: envs.EnvSpec, workers: int = 1) -> int:
    """About how many bytes a cell writes, at most: D_k and its sub-trajectories (float32 observations, actions,
    rewards and returns-to-go; each step in about l / (l - α) sub-trajectories), and every proxy it may train (at
    most k_max clusters, N seeds of π_k and of each π_c, R controls each) at 4 bytes a parameter, plus the resume
    files of the ``workers`` proxies in training (weights, best weights and Adam's two moments)."""
    from .modt import MODT, ModelConfig

    size = ModelConfig(
        state_dim=spec.obs_dim,
        act_dim=spec.act_dim,
        n_obj=spec.n_obj,
        max_ep_len=max(spec.max_steps, 1),
        **cfg.proxy.size(),
    )
    params = MODT(size).n_params()
    per_step = 4 * (spec.obs_dim + spec.act_dim + 2 * spec.n_obj + 2)
    copies = 1 + cfg.segment.l / max(cfg.segment.l - cfg.segment.alpha, 1)
    data = cfg.sample.m * cfg.sample.T * per_step * copies
    proxies_ = cfg.proxy_seeds * (1 + cfg.cluster.k_max) + cfg.controls * cfg.cluster.k_max
    return int(data + 4 * params * (proxies_ + 4 * workers))


def table_name(cfg) -> str:
    """The attribution table's file of a cell: ``table.csv`` for retrained independent proxies, else named after
    the proxy method (``table-warm-start.csv``) or the coupling (``table-common.csv``)."""
    if cfg.proxy_method != "retrain":
        return f"table-{cfg.proxy_method}.csv"
    return "table.csv" if cfg.coupling == "independent" else f"table-{cfg.coupling}.csv"


def config_of(run: Path):
    """The settings a run folder (``runs/<env>/<ω>/seed<n>``) was run with, from its ``config.json``, its runs root
    taken from where the folder is now (so a moved folder still loads)."""
    run = Path(run)
    try:
        recorded = artifacts.load_json(run / "config.json")
    except artifacts.ArtifactError:
        raise ValueError(f"{run} holds no config.json: expected a cell's run folder (runs/<env>/<ω>/seed<n>)") from None
    from .pipeline import CellConfig

    names = {f.name for f in fields(CellConfig)}
    cfg = CellConfig(**{k: v for k, v in recorded.items() if k in names} | {"runs": str(run.parents[2])})
    cfg.preference = tuple(cfg.preference)
    return cfg


def holdings(run: Path) -> dict[str, int]:
    """{stage folder: how many finished items it holds} of a run folder (an item is finished when sealed)."""
    run = Path(run)
    return {
        d.name: len(list(d.glob("*.sha256"))) for d in sorted(run.iterdir()) if d.is_dir() and (d / "key.json").exists()
    }


def folder(cfg, actor_id: str | None = None) -> Path:
    """The run folder of a cell: ``runs/<env>/<ω>/seed<n>``, or for a policy that is not a MODT(P) (``actor_id``,
    :func:`trex_core.actors.load`) ``seed<n>-<policy>-<digest>`` beside it, so two policies never share one."""
    return cfg.directory if actor_id is None else cfg.directory.with_name(f"{cfg.directory.name}-{slug(actor_id)}")


def slug(actor_id: str) -> str:
    """A folder name for a policy that is not the expert: its name's letters and a digest of the whole id, so two
    policies (or two versions of one) never share a cell's folder."""
    name = re.sub(r"[^A-Za-z0-9]+", "-", actor_id.split("@")[0]).strip("-")[:40]
    return f"{name}-{artifacts.digest(actor_id)[:8]}"


def save_timings(root: Path, timings: dict[str, float]) -> dict[str, float]:
    """Merge this run's stage wall times into the folder's ``timings.json`` (every stage keeps the wall time of its
    last computation) and return them all."""
    try:
        timings = {**artifacts.load_json(root / "timings.json"), **timings}
    except artifacts.ArtifactError:
        pass
    artifacts.save_json(root / "timings.json", timings)
    return timings


def own_timings(timings: dict[str, float], cfg) -> dict[str, float]:
    """A cell's stage times without the other designs': every proxy method and coupling shares the cell's folder
    and its ``timings.json``, so a retrained cell leaves out the ``warm-start`` stage that a validation run added,
    and each coupling the other's proxies."""
    other = {"policies" if cfg.coupling == "common" else "policies-common"}
    other |= set() if cfg.proxy_method == "warm-start" else {"warm-start"}
    return {k: v for k, v in timings.items() if k not in other}


def write_csv(df, path: Path) -> None:
    """A table as CSV, written atomically."""
    artifacts.atomic_write(path, lambda f: f.write(df.to_csv(index=False).encode()))


def describe(run: Path) -> str:
    """What ``trex show --run`` prints: the settings the folder recorded, its stages' finished items, and whether
    the cell is finished (or what it misses)."""
    import pandas as pd

    from .pipeline import NESTED, run_cell
    from .resolved import resolved

    cfg = config_of(Path(run))
    given = {f.name: "recorded (config.json)" for f in fields(cfg) if f.name not in NESTED}
    for name in NESTED:
        given |= {f"{name}.{f.name}": "recorded (config.json)" for f in fields(getattr(cfg, name))}
    with pd.option_context("display.max_rows", 200, "display.width", 200, "display.max_colwidth", 80):
        text = resolved(cfg, given).to_string(index=False)
    text += "\n\nstages: " + (", ".join(f"{k} {n}" for k, n in holdings(Path(run)).items()) or "none")
    try:
        run_cell(cfg, progress=False, readonly=True, until="proxies")
        return text + "\nthe cell is finished: `trex explain-state --run ...` reads it"
    except cache.NotComputed as e:
        return text + f"\nnot finished: {e}"
