"""What a computed cell leaves for the book: a small record, committed, readable without the cell's caches.

A cell's caches (``runs/``: D_k, checkpoints of every π_k, π_c and control) stay on the machine that computed them;
a cell costs minutes to hours, so the book keeps, per cell, sampling seed and proxy method, what its summary
chapters read, in ``records/<profile>/<env>/<preference>/seed<n>/<method>/``:

* ``evidence.json``: what was measured, every proxy's report returns (:mod:`trex_core.evidence`); the table the
  book reads is computed from it when a page runs (:func:`load`, :mod:`trex_core.findings`), so a change of the
  rule is an edit of one module and a re-execution of the pages, never a retraining;
* ``table.json`` (and ``table.csv``, the same for a reader): the attribution table as the cell computed it with
  :func:`trex_core.attribution.attribute` (its own rule, without the environment's other records);
* ``single_run.json`` (and ``.csv``): the same from replicate 0 alone (the paper's kind of evidence);
* ``clusters.npz``: the cell's :class:`trex_core.clustering.Clusters` (labels, centroids, PCA);
* ``record.json``: the key of the cell's settings (:func:`key`), the stages' wall times, each proxy method's
  training seconds, π_k's proxy gap, the number of sub-trajectories, the machine.

A record is current when its key is the key of the settings asked for: the settings, the expert's digest and the
stages' versions (:data:`trex_core.cache.VERSIONS`), which a code change that changes results bumps. The book's
summary chapters read records only (:func:`trexbook.profiles.load_cells`), so they re-execute in seconds on any
machine, and the cells behind them are computed once, cell by cell, wherever they were computed.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path

import numpy as np
import pandas as pd

from trex_core import artifacts, attribution, cache, envs, experts, findings, runs
from trex_core import evidence as evidence_
from trex_core.agreement import training_seconds
from trex_core.clustering import Clusters
from trex_core.experts import likeness, quality
from trex_core.pipeline import CellConfig

from . import provenance

#: where the records live: ``ROOT/records/<profile>/...``
RECORDS = Path(__file__).resolve().parents[1] / "records"


def root(profile: str) -> Path:
    """Where the records of ``profile`` live: ``records/<profile>`` in the checkout, or for a profile other than
    the full one ``$TREX_SCRATCH/records/<profile>`` when that is set (the test suite's scratch folder: a test
    run writes nothing into the checkout)."""
    scratch = os.environ.get("TREX_SCRATCH")
    return (Path(scratch) / "records" if scratch and profile != "full" else RECORDS) / profile


@dataclass
class CellRecord:
    """One computed cell as the summary chapters read it (the fields they use of a
    :class:`trex_core.pipeline.CellResult`, plus what was measured while computing it)."""

    config: CellConfig
    table: pd.DataFrame
    """the attribution table with the findings of :mod:`trex_core.findings`, computed from the evidence with the
    null model of the environment's records (:func:`judged`)"""
    single_run_table: pd.DataFrame
    """the table of replicate 0 alone (:func:`trex_core.attribution.single_run_table`)"""
    clusters: Clusters
    timings: dict
    """wall seconds of each stage when it was computed"""
    training_seconds: dict
    """per proxy method (retrain, warm-start), the summed training seconds of its proxies' logs"""
    proxy_gap: dict
    """:func:`trex_core.attribution.proxy_gap`"""
    n_segments: int
    """the number of sub-trajectories of D_k"""
    machine: dict
    """the CPU that computed it (:func:`trexbook.provenance.machine`)"""
    key: str
    evidence: evidence_.Evidence | None = None
    """what was measured (:mod:`trex_core.evidence`)"""


def label(cfg: CellConfig) -> str:
    """The record's folder name for the proxy method and the amount of evidence: ``retrain-N3-R3``,
    ``warm-start0.4-N3-R8``, ``retrain-common-N3-R3`` (common random numbers)."""
    method = cfg.proxy_method + (f"{cfg.warm_fraction:g}" if cfg.proxy_method == "warm-start" else "")
    method += "" if cfg.coupling == "independent" else f"-{cfg.coupling}"
    return f"{method}-N{cfg.proxy_seeds}-R{cfg.controls}"


def key(cfg: CellConfig) -> str:
    """What a record's numbers depend on: every setting but where the caches go and where the expert's file is,
    the expert's digest (or the policy's name) and the stages' versions. An expert given by its path and the same
    file shipped as the default give one key (the round's cells are computed on a candidate before it ships)."""
    settings = {k: v for k, v in artifacts.key_dict(cfg).items() if k != "runs"} | {"expert": None}
    expert = cfg.policy or artifacts.file_digest(Path(cfg.expert) if cfg.expert else experts.default_path(cfg.env))
    used = ["policies-common"] if cfg.coupling == "common" else []
    return artifacts.digest(settings, expert, cache.versions(*used))


def folder(cfg: CellConfig, profile: str) -> Path:
    """``records/<profile>/<env>/<preference>/seed<n>/<label>``: the cell's run path under the records; a cell of
    a policy that is not a MODT(P) (``cfg.policy``) in ``seed<n>-<policy>-<digest>`` beside it
    (:func:`trex_core.runs.slug`), so that it never takes the expert cell's place."""
    rel = cfg.directory.relative_to(Path(cfg.runs))
    if cfg.policy:
        rel = rel.with_name(f"{rel.name}-{runs.slug(cfg.policy)}")
    return root(profile) / rel / label(cfg)


def save(res, profile: str) -> Path:
    """Record a computed cell (a :class:`trex_core.pipeline.CellResult` with its table); returns the folder."""
    if res.table is None:
        raise ValueError(
            f"cell {res.directory} has no attribution table (stopped after clustering?): nothing to record"
        )
    out = folder(res.config, profile)
    out.mkdir(parents=True, exist_ok=True)
    _save_table(out, "table", res.table)
    single = attribution.single_run_table(res)
    _save_table(out, "single_run", single)
    artifacts.save_arrays(out / "clusters.npz", res.clusters)
    notes = {r.policy: r.note for r in res.table.itertuples() if isinstance(getattr(r, "note", None), str)}
    actions = {
        int(r["policy"][1:]): {a: r[a] for a in evidence_.ACTION_COLUMNS if a in r and pd.notna(r[a])}
        for _, r in res.table[res.table.policy.str.fullmatch(r"c\d+")].iterrows()
    }
    ev = evidence_.from_returns(
        res.config.preference, len(res.segments), res.clusters.labels, res.returns, notes, actions
    )
    evidence_.save(out / "evidence.json", ev)
    judged.cache_clear()
    meta = {
        "key": key(res.config),
        "cell": f"{envs.short_name(res.config.spec)} {tuple(res.config.preference)} seed {res.config.seed}",
        "timings": res.timings,
        "training_seconds": training_seconds(res.directory),
        "proxy_gap": attribution.proxy_gap(res),
        "n_segments": len(res.segments),
        "machine": provenance.machine(),
    }
    c = res.config
    if c.seed == 0 and c.proxy_method == "retrain" and c.coupling == "independent":  # a page's: what it draws
        from . import page

        page.save(out, res)
    artifacts.save_json(out / "record.json", meta)  # last: a folder without it is not a record
    return out


def current(cfg: CellConfig, profile: str) -> bool:
    """Whether the record of ``cfg`` exists with ``cfg``'s key."""
    try:
        return artifacts.load_json(folder(cfg, profile) / "record.json")["key"] == key(cfg)
    except (artifacts.ArtifactError, KeyError):
        return False


def load(cfg: CellConfig, profile: str) -> CellRecord:
    """The record of ``cfg``; a missing or stale one raises :class:`trex_core.cache.NotComputed` naming it."""
    out = folder(cfg, profile)
    try:
        meta = artifacts.load_json(out / "record.json")
    except artifacts.ArtifactError:
        raise cache.NotComputed(
            f"no record of {cfg.env} {tuple(cfg.preference)} seed {cfg.seed} ({label(cfg)}) in {out}: "
            f"compute it with `python -m trexbook --profile {profile}`"
        ) from None
    if meta.get("key") != key(cfg):
        raise cache.NotComputed(
            f"the record in {out} was computed with other settings or code versions (key {meta.get('key')}, "
            f"expected {key(cfg)}): recompute it with `python -m trexbook --profile {profile}`"
        )
    ev = evidence_.load(out / "evidence.json")
    return CellRecord(
        config=cfg,
        table=findings.table(ev, judged(profile, out.name)[str(out.relative_to(root(profile)))]),
        single_run_table=_table(out / "single_run.json"),
        clusters=artifacts.load_arrays(Clusters, out / "clusters.npz"),
        timings=meta["timings"],
        training_seconds=meta["training_seconds"],
        proxy_gap=meta["proxy_gap"],
        n_segments=meta["n_segments"],
        machine=meta["machine"],
        key=meta["key"],
        evidence=ev,
    )


def evidences(profile: str, method: str, policies: bool = False) -> dict[str, evidence_.Evidence]:
    """{record path under ``records/<profile>``: its evidence} of every record of ``profile`` whose folder is
    ``method`` (a :func:`label`, e.g. ``retrain-N3-R3``): the expert's cells, or with ``policies`` the cells of
    policies that are not a MODT(P) (:func:`folder`)."""
    base = root(profile)
    return {
        str(p.parent.relative_to(base)): evidence_.load(p)
        for p in sorted(base.glob(f"*/*/seed*/{method}/evidence.json"))
        if (p.parent / "record.json").exists() and bool(re.fullmatch(r"seed\d+", p.parent.parent.name)) != policies
    }


def judged(profile: str, method: str) -> dict[str, pd.DataFrame]:
    """:func:`_judged`, computed once per state of the records it reads: a record written since, by this process or
    another (the batch computes records in other processes), is judged with the rest."""
    files = sorted(root(profile).glob(f"*/*/seed*/{method}/*.json"))
    return _judged(profile, method, tuple((str(f), f.stat().st_mtime_ns, f.stat().st_size) for f in files))


@lru_cache(maxsize=8)
def _judged(profile: str, method: str, state: tuple) -> dict[str, pd.DataFrame]:
    """{record path: its pairs judged}: every record of ``profile`` and ``method`` judged by
    :func:`trex_core.findings.decide` under the null model fitted on the expert's cells (each environment's
    records borrow strength from each other). A policy's cell is judged under that model, at its environment's
    and preference's level, and lends it nothing, so that explaining another policy never moves the book's
    verdicts; where no expert cell shares its environment and preference, the model is fitted with it."""
    pool = findings.pairs(evidences(profile, method))
    own = findings.pairs(evidences(profile, method, policies=True))
    out, fitted = [], set()
    if not pool.empty:
        model = findings.fit(pool)
        fitted = {cell for cell, _, _ in model.priors}
        out.append(findings.decide(pool, model))
    if not own.empty:
        known = own.cell.isin(fitted)
        if known.any():
            out.append(findings.decide(own[known], model))
        if not known.all():
            alone = pd.concat([pool, own[~known]], ignore_index=True)
            out.append(findings.decide(own[~known], findings.fit(alone)))
    return {rec: g for rec, g in pd.concat(out).groupby("record")} if out else {}


judged.cache_clear = _judged.cache_clear  # what a test or a save clears


def tables(profile: str, method: str) -> dict[int, dict[tuple[str, str], pd.DataFrame]]:
    """{sampling seed: {(env, "w1;w2"): table}} of every expert cell of the paper recorded under ``method`` (a
    :func:`label`), judged on read as :func:`load` judges: a design's records read without its settings, so that
    the first round's stay readable (the first experts' verdicts) after the profile has moved on."""
    from trex_core import paper

    verdicts, out = judged(profile, method), {}
    for rec, ev in evidences(profile, method).items():
        env, pref, seed, _ = rec.split("/")
        if env in paper.ENVS:
            cell = (env, paper.tag([float(x) for x in pref.split("-")]))
            out.setdefault(int(seed.removeprefix("seed")), {})[cell] = findings.table(ev, verdicts[rec])
    return dict(sorted(out.items()))


def recorded_table(profile: str, record: str) -> pd.DataFrame:
    """The table the cell ``record`` (a path under ``records/<profile>``) wrote when it was computed: its
    verdicts are the cells' own rule's of that time (:mod:`trex_core.statistics`, each pair against its own
    controls), which the pages set beside the rule computed on read (:func:`load`)."""
    return _table(root(profile) / record / "table.json")


def _table(path: Path) -> pd.DataFrame:
    """A recorded table as it was built: its values as JSON has them and its columns' dtypes (CSV loses which
    columns are text, which are flags, and which cells are empty rather than missing)."""
    d = artifacts.load_json(path)
    rows = [[np.nan if v is None else v for v in row] for row in d["data"]]  # JSON's null: pandas' missing value
    return pd.DataFrame(rows, columns=d["columns"], dtype=object).astype(dict(zip(d["columns"], d["dtypes"])))


def _save_table(out: Path, name: str, df: pd.DataFrame) -> None:
    """``name.json`` (what :func:`load` reads) and ``name.csv`` (the same table for a reader to take away)."""
    values = df.astype(object).where(df.notna(), None).values.tolist()
    dtypes = [str(t) for t in df.dtypes]
    artifacts.save_json(out / f"{name}.json", {"columns": list(df.columns), "dtypes": dtypes, "data": values})
    artifacts.atomic_write(out / f"{name}.csv", lambda f: f.write(df.to_csv(index=False).encode()))


def compute(cfg: CellConfig, profile: str, workers: int = 1) -> CellRecord:
    """The record of ``cfg``: read when it is current, else the cell is run (or loaded from its caches) and
    recorded first."""
    from trex_core.pipeline import run_cell

    if not current(cfg, profile):
        save(run_cell(cfg, progress=False, workers=workers), profile)
    return load(cfg, profile)


#: a shipped expert's repeats (``records/experts``): {env: (the folder of the shipped expert's own training run, its
#: record's name there, {label: the card of the same recipe trained again})}; each folder also holds the card-grid
#: evaluation under each of :data:`REPEAT_SEEDS` (``evaluation_seed<s>.csv``)
EXPERT_REPEATS: dict[str, tuple[str, str, dict[str, str]]] = {
    "ant": ("experts/ant-shipped", "card.json", {}),
    "halfcheetah": ("experts/halfcheetah-paper-eps10", "halfcheetah.json", {}),
    "swimmer": ("experts/swimmer-paper", "swimmer.json", {}),
    "mo-hopper-v5": (
        "experts/mo-hopper-v5-grid5-nearest/keep_best",
        "card.json",
        {
            "trained again, MODT(P) seed 1": "experts/mo-hopper-v5-grid5-nearest/keep_best_modt_seed1/card.json",
            "trained again, MODT(P) seed 2": "experts/mo-hopper-v5-grid5-nearest/keep_best_modt_seed2/card.json",
        },
    ),
}
#: the evaluation seeds each shipped expert was evaluated again with (its card's own is the recipe's ``eval_seed``)
REPEAT_SEEDS = (310000, 320000)


def _repeated_evaluations(env: str) -> tuple[dict[str, pd.DataFrame], list[str]]:
    """The shipped expert's card-grid evaluations of :data:`EXPERT_REPEATS` (its card's own first) and the labels
    of those trained again; ValueError as :func:`expert_repeats`."""
    if env not in EXPERT_REPEATS:
        raise ValueError(f"env={env!r}: expected one with recorded repeats, {sorted(EXPERT_REPEATS)}")
    folder, name, trained = EXPERT_REPEATS[env]
    own = f"{folder}/{name}"
    evaluated = {f"evaluation seed {s}": f"{folder}/evaluation_seed{s}.csv" for s in REPEAT_SEEDS}
    card = experts.card(env)
    if artifacts.load_json(RECORDS / own)["evaluation"] != card["evaluation"]:
        raise ValueError(f"{RECORDS / own}: its evaluation is not the shipped {env} expert's card's")
    out = {f"the card, evaluation seed {card['recipe']['eval_seed']}": pd.DataFrame(card["evaluation"])}
    for label, rel in {**evaluated, **trained}.items():
        path = RECORDS / rel
        out[label] = (
            pd.DataFrame(artifacts.load_json(path)["evaluation"]) if path.suffix == ".json" else pd.read_csv(path)
        )
    return out, list(trained)


def expert_repeats(env: str) -> pd.DataFrame:
    """The shipped expert of ``env`` evaluated again and trained again (:data:`EXPERT_REPEATS`), each a card-grid
    evaluation, its card's own first, as :func:`trex_core.experts.quality.repeatability`'s table. Raises
    ValueError for an expert with no recorded repeats, and when the recorded run is not the shipped expert (its
    card's evaluation differs: the repeats would be another expert's)."""
    return quality.repeatability(*_repeated_evaluations(env))


def expert_likeness(env: str) -> pd.DataFrame:
    """The shipped expert of one of the paper's environments against the paper's expert on each of its recorded
    evaluations (the card's and those with other evaluation seeds, not the recipe trained again) and their mean
    (:func:`trex_core.experts.likeness.likeness`)."""
    evaluations, trained = _repeated_evaluations(env)
    return likeness.likeness(env, {k: v for k, v in evaluations.items() if k not in trained})


def main(argv=None) -> int:
    """``python -m trexbook.records --profile P --cells JSON``: book cells' records, one after the other in this
    process (what the batch runs for the samples of D_k that have no page)."""
    import argparse
    import json
    import time
    import warnings

    from trex_core.cli import one_line_warning

    from .profiles import cell_config, proxy_workers

    warnings.formatwarning = one_line_warning  # a long job's log: one plain line per warning
    p = argparse.ArgumentParser(prog="python -m trexbook.records", description=main.__doc__.splitlines()[0])
    p.add_argument("--profile", required=True)
    fields = {"env", "preference", "seed", "proxy_method", "proxy_seeds", "controls", "coupling"}
    p.add_argument(
        "--cells",
        required=True,
        help="a JSON list of cells, each an object with env and preference and any of seed (default 0) and "
        "proxy_method, proxy_seeds, controls and coupling (default: the profile's)",
    )
    a = p.parse_args(argv)
    try:
        cells = json.loads(a.cells)
    except json.JSONDecodeError as e:
        p.error(f"--cells {a.cells[:80]!r}: not JSON ({e})")
    if not isinstance(cells, list) or not all(isinstance(c, dict) and {"env", "preference"} <= set(c) for c in cells):
        p.error(f"--cells {a.cells[:80]!r}: expected a JSON list of objects, each with env and preference")
    if bad := sorted({k for c in cells for k in c} - fields):
        p.error(f"--cells: unknown field(s) {bad}; expected some of {sorted(fields)}")
    cfgs = []
    for c in cells:
        given = {k: c.get(k) for k in ("proxy_method", "proxy_seeds", "controls", "coupling")}
        cfg = cell_config(c["env"], c["preference"], a.profile, c.get("seed") or 0)
        cfgs.append(replace(cfg, **{k: v for k, v in given.items() if v is not None}))
    for cfg in cfgs:  # every cell checked before the first is computed
        try:
            cfg.validate()
        except ValueError as e:
            p.error(f"{cfg.env} {tuple(cfg.preference)} seed {cfg.seed}: {e}")
    for n, cfg in enumerate(cfgs, 1):
        t0 = time.time()
        compute(cfg, a.profile, proxy_workers(a.profile))
        what = f"{cfg.env} {tuple(cfg.preference)} seed {cfg.seed} ({n} of {len(cfgs)})"
        print(f"[records] {what}: {folder(cfg, a.profile)} in {time.time() - t0:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
