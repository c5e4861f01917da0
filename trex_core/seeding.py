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
member returns      2 000 000 + training seed                the returns R_j of a PPO population's members
dagger              3 000 000 + 1000 x round                 an expert's DAgger rollouts of each round
=================== ======================================== ==========================================

Every seed derived from another goes through :func:`derive` (an integer seed) or :func:`generator` (a NumPy
generator seeded with a list of integers), by purpose:

=================== ======================================= ===============================================
purpose             derived seed                            what it seeds
=================== ======================================= ===============================================
``cell``            base + cell seed                        a cell's proxies' training and its K-means
``replicate``       base + STRIDE x replicate               training seed replicate s of a proxy
``member``          base + j                                population member j (one per preference)
``improved member`` base + 1000 + j                         a PPO population member j's second run
``resumed``         base + step; generator [base, step]     a training resumed at ``step``
``alone``           base x 100 003 + reset seed             ε draws of an episode sampled on its own
``control``         generator [cell seed, cluster, control] which sub-trajectories a control removes
``power``           generator [N, R]                        the simulated draws of the control rule's power
``dagger``          generator [dataset seed, round]         the preferences of a DAgger round's rollouts
=================== ======================================= ===============================================

:func:`episode_seeds` gives the consecutive reset seeds of n episodes from the first of their range.

The shipped experts' datasets were collected before this plan, on seeds 100 000 + i (their cards say so); a
dataset's reset seeds matter little (PEDA's reset noise is 1e-3), but a proxy's selection episodes should not
start where the expert's training data did.
"""

from __future__ import annotations

import os
import random

import numpy as np
import torch

#: the first reset seed of each kind of episode (D_k, dataset and dagger seeds add STRIDE x their own seed)
BASES = {
    "D_k": 0,
    "selection": 100_000,
    "report": 200_000,
    "expert evaluation": 300_000,
    "dataset": 400_000,
    "probe": 1_000_000,
    "member returns": 2_000_000,
    "dagger": 3_000_000,
}
#: the distance between the reset seeds of two cell (or dataset) seeds: at most this many episodes each
STRIDE = 1000


#: integer seeds derived from a base seed and indices (the table above)
DERIVED = {
    "cell": lambda base, cell: base + cell,
    "replicate": lambda base, s: base + STRIDE * s,
    "member": lambda base, j: base + j,
    "improved member": lambda base, j: base + 1000 + j,
    "resumed": lambda base, step: base + step,
    "alone": lambda base, reset: base * 100_003 + reset,
}
#: generators seeded with a list: purpose -> how many integers it takes
GENERATORS = {"resumed": 2, "control": 3, "power": 2, "dagger": 2, "dagger boundary": 2, "windows": 2}


def derive(purpose: str, base: int, index: int) -> int:
    """The seed of ``purpose`` derived from ``base`` and ``index`` (:data:`DERIVED`)."""
    if purpose not in DERIVED:
        raise ValueError(f"unknown purpose of a derived seed {purpose!r}; expected one of {sorted(DERIVED)}")
    return int(DERIVED[purpose](int(base), int(index)))


def generator(purpose: str, *parts: int) -> np.random.Generator:
    """A NumPy generator for ``purpose`` seeded with the list ``parts`` (:data:`GENERATORS`)."""
    if GENERATORS.get(purpose) != len(parts):
        raise ValueError(f"a generator for {purpose!r} takes {GENERATORS.get(purpose)} integers; got {parts}")
    return np.random.default_rng([int(p) for p in parts])


def episode_seeds(first: int, n: int) -> list[int]:
    """The reset seeds of n episodes: first, first + 1, ..."""
    return [int(first) + j for j in range(n)]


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
    return BASES[kind] + (STRIDE * index if kind in ("D_k", "dataset", "dagger") else index)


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
