"""One place for randomness: the seeding of the generators, and every range of environment reset seeds.

Episodes of different purposes never share a reset seed (:func:`cell_ranges` names a cell's ranges,
:func:`check_disjoint` refuses an overlap before any work):

=================== ======================================== ==========================================
kind                first seed                               who
=================== ======================================== ==========================================
D_k                 ``SampleConfig.seed`` + 1000 x cell seed the expert's ε-greedy episodes of a cell
selection           ``TrainConfig.select_seed`` (100 000)    checkpoint selection of every proxy
report              ``CellConfig.report_seed`` (200 000)     the reported returns R^i of every policy
expert evaluation   ``ExpertConfig.eval_seed`` (300 000)     an expert's card
dataset             400 000 + 1000 x dataset seed            the expert recipe's training trajectories
probe               1 000 000 + training seed                a behaviour learner's probe of each chunk
=================== ======================================== ==========================================

The shipped experts' datasets were collected before this plan, on seeds 100 000 + i (their cards say so); a
dataset's reset seeds matter little (PEDA's reset noise is 1e-3), but a proxy's selection episodes should not
start where the expert's training data did.
"""

from __future__ import annotations

import os
import random

import numpy as np
import torch

#: the first reset seed of each kind of episode (D_k and dataset seeds add STRIDE x their own seed)
BASES = {
    "D_k": 0,
    "selection": 100_000,
    "report": 200_000,
    "expert evaluation": 300_000,
    "dataset": 400_000,
    "probe": 1_000_000,
}
#: the distance between the reset seeds of two cell (or dataset) seeds: at most this many episodes each
STRIDE = 1000


def seed_everything(seed: int) -> None:
    """Seed Python, NumPy and torch; environments are seeded separately with reset(seed=) and action_space.seed."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)
    os.environ.setdefault("PYTHONHASHSEED", str(seed))


def seeds(kind: str, index: int = 0) -> int:
    """The first reset seed of ``kind`` for its own seed ``index`` (a cell seed, a dataset seed, a training seed)."""
    if kind not in BASES:
        raise ValueError(f"unknown kind of seeds {kind!r}; expected one of {sorted(BASES)}")
    return BASES[kind] + (STRIDE * index if kind in ("D_k", "dataset") else index)


def cell_ranges(cfg) -> dict[str, range]:
    """The reset seeds of a cell (a :class:`trex_core.pipeline.CellConfig`): D_k's episodes, the proxies' selection
    episodes and the report episodes."""
    first = cfg.sample.seed + STRIDE * cfg.seed
    return {
        "D_k": range(first, first + cfg.sample.m),
        "selection": range(cfg.proxy.select_seed, cfg.proxy.select_seed + cfg.proxy.select_episodes),
        "report": range(cfg.report_seed, cfg.report_seed + cfg.report_episodes),
    }


def check_disjoint(ranges: dict[str, range]) -> None:
    """A ValueError naming the first two ranges that share a seed."""
    names = list(ranges)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            ra, rb = ranges[a], ranges[b]
            if ra and rb and ra.start < rb.stop and rb.start < ra.stop:
                raise ValueError(
                    f"the {a} seeds {ra.start}..{ra.stop - 1} overlap the {b} seeds {rb.start}..{rb.stop - 1}; "
                    "choose seeds apart (trex_core.seeding)"
                )
