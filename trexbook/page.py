"""What a cell's page draws, read from the cell's record so that the page re-executes without the cell's caches.

A cell page (``notebooks/pla.ipynb``) shows the record's table (the findings computed from the evidence with the
environment's other records, :func:`trexbook.records.load`: the same numbers as the summary chapters), D_k and its
sub-trajectories, the clusters, the members the page renders and the per-state section's results. The record of a
cell's first sample keeps all of them (:func:`save`: ``episodes.npz`` and ``page.json`` beside the evidence), and
:func:`load` rebuilds the page from them: the sub-trajectories are cut from D_k again by the record's settings, the
frames are replayed from D_k's actions and reset seeds. Only what needs every proxy's weights (which of D_k's
states depend on a cluster) is computed when the cell is recorded, and kept as its results.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from trex_core import artifacts, cache, clustering, explain, segments
from trex_core.clustering import Clusters
from trex_core.pipeline import CellConfig
from trex_core.sampling import Episodes
from trex_core.segments import Segments

from . import records
from .browser import PER_CLUSTER, spread

#: the members nearest its centroid a page shows per cluster (strips, the first as a looping clip)
NEAREST = 3


@dataclass
class CellPage:
    """One cell as its page draws it."""

    config: CellConfig
    table: pd.DataFrame
    """the record's table (:func:`trexbook.records.load`)"""
    clusters: Clusters
    episodes: Episodes
    """D_k"""
    segments: Segments
    """its sub-trajectories, cut again by the record's settings"""
    expert_mean: np.ndarray
    """the expert's mean report returns (n_obj,)"""
    proxy_gap: float
    """π_k's signed gap to the expert's w·R, as a share of it (:func:`trex_core.attribution.proxy_gap`)"""
    nearest: list[list[int]]
    """per cluster, its :data:`NEAREST` members nearest the centroid, nearest first"""
    shown: list[int]
    """the members the cluster browser shows with frames (:func:`trexbook.browser.spread`)"""
    dependence: pd.DataFrame | None
    """per cluster, how often removing it changes the action beyond control inside and outside its own
    sub-trajectories (:func:`trex_core.explain.summary`); None where the cell has too few controls"""
    top_states: list[tuple[int, int, pd.DataFrame]]
    """the states whose action depends most on one cluster: (episode, step, :func:`trex_core.explain.explain_state`)"""


def save(folder: Path, res) -> None:
    """Keep beside a record what the page of its cell (a :class:`trex_core.pipeline.CellResult`) draws:
    ``episodes.npz`` (D_k, compressed) and ``page.json`` (the members shown, the per-state results)."""
    artifacts.save_arrays(folder / "episodes.npz", res.episodes, compressed=True)
    vectors = res.embeddings.vectors
    page = {
        "nearest": [clustering.nearest(vectors, res.clusters, c, n=NEAREST).tolist() for c in range(res.clusters.k)],
        "shown": [int(i) for i in spread(vectors, res.clusters, PER_CLUSTER)],
    }
    dep = explain.dependence(res)
    if not dep.empty:
        page["dependence summary"] = explain.summary(dep).to_dict("records")
        page["top states"] = [
            {
                "episode": int(t.episode),
                "step": int(t.step),
                "explanation": explain.explain_state(res, int(t.episode), int(t.step)).to_dict("records"),
            }
            for t in explain.top_states(dep).itertuples()
        ]
    artifacts.save_json(folder / "page.json", page)


def load(cfg: CellConfig, profile: str) -> CellPage:
    """The page of ``cfg`` from its record; :class:`trex_core.cache.NotComputed` where the record is missing, stale
    or lacks what its page draws (recorded before records kept it, or not a first sample)."""
    rec = records.load(cfg, profile)
    folder = records.folder(cfg, profile)
    if not (folder / "page.json").exists():
        raise cache.NotComputed(f"the record in {folder} keeps no page (recorded before records kept one)")
    page = artifacts.load_json(folder / "page.json")
    episodes = artifacts.load_arrays(Episodes, folder / "episodes.npz")
    ev = rec.evidence
    top = [(t["episode"], t["step"], pd.DataFrame(t["explanation"])) for t in page.get("top states", [])]
    summary = pd.DataFrame(page["dependence summary"]) if "dependence summary" in page else None
    return CellPage(
        config=cfg,
        table=rec.table,
        clusters=rec.clusters,
        episodes=episodes,
        segments=segments.split(episodes, cfg.segment),
        expert_mean=np.asarray(ev.expert_mean, float),
        proxy_gap=float(rec.proxy_gap["gap"]),
        nearest=page["nearest"],
        shown=page["shown"],
        dependence=summary,
        top_states=top,
    )


def compute(cfg: CellConfig, profile: str, workers: int = 1, **run) -> CellPage:
    """The page of ``cfg``: recorded first where its record is missing or stale (the cell is run, or read from its
    caches), then read from the record."""
    if not (records.current(cfg, profile) and (records.folder(cfg, profile) / "page.json").exists()):
        from trex_core.pipeline import run_cell

        if cfg.seed != 0:
            raise ValueError(f"a page is drawn for a cell's first sample of D_k (seed 0), not seed {cfg.seed}")
        records.save(run_cell(cfg, progress=False, workers=workers, **run), profile)
    return load(cfg, profile)
