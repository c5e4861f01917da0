"""What an executed notebook records of its computation in its metadata (``trex.results``), so that the README's
blocks and the summary chapters read the committed book, not a cache: a cell page's tables and wall times, the
stability chapter's samples' wall times, the validation page's agreement."""

from __future__ import annotations

from trex_core import paper

from . import records
from .profiles import load_record, profile_name


def cell_results(env: str, preference, profile: str | None = None, res=None) -> dict:
    """What a cell computed, recorded in its executed notebook (so the README's blocks are generated from the
    committed book, not from a cache): its table, the table of its first training run alone (the paper's kind of
    evidence) and its stages' wall times when they were computed, from its record (``res``, else read)."""
    res = load_record(env, preference, profile) if res is None else res
    return {
        "table": res.table.to_csv(index=False),
        "single_run_table": res.single_run_table.to_csv(index=False),
        "timings": res.timings,
    }


def stability_results(profile: str | None = None) -> dict:
    """What the samples of D_k without a page cost, recorded in the stability chapter's executed notebook: each
    recorded one's stage wall times when it was computed ({"halfcheetah 0.5;0.5 seed1": {stage: s}}, from the
    records; a sample not recorded yet is left out, as the chapter says)."""
    from .profiles import recorded_samples

    return {
        "timings": {
            f"{env} {w} seed{s}": record.timings
            for s, (have, _) in recorded_samples(profile).items()
            if s > 0
            for (env, w), record in have.items()
        }
    }


def validation_results(profile: str | None = None) -> dict:
    """What the validation page computed, recorded in its executed notebook: the agreement of warm starts with
    retraining (:func:`trex_core.agreement.agreement`) over the paper's cells recorded both ways, and how many."""
    from trex_core import agreement

    from .profiles import validation_configs

    tables, name = {"retrain": {}, "warm-start": {}}, profile_name(profile)
    for env in paper.ENVS:
        for w in paper.PREFERENCES:
            cfgs = validation_configs(env, w, profile)
            if all(records.current(c, name) for c in cfgs.values()):  # the cells recorded both ways so far
                for m, cfg in cfgs.items():
                    tables[m][(env, paper.tag(w))] = records.load(cfg, name).table
    return {"agreement": agreement.agreement(tables["retrain"], tables["warm-start"]), "cells": len(tables["retrain"])}


def notebook_results(template: str, params: dict, profile: str) -> dict | None:
    """What a notebook records of its computation (:func:`cell_results`, :func:`stability_results`,
    :func:`validation_results`), if anything."""
    if template == "pla.ipynb":
        return cell_results(params["env"], params["preference"], profile)
    if template == "stability.ipynb":
        return stability_results(profile)
    if template == "validation.ipynb":
        return validation_results(profile)
    return None
