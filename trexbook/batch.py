"""The book's batch: papermill runs every notebook of ``notebooks/`` into ``book/`` (``python -m trexbook``).

The batch is resumable: an executed notebook records the key of its inputs (:func:`keys`: its parameters, the
profile's settings, its template, the shipped experts and the stages' versions) and is skipped when it is
unchanged. Papermill writes to a temporary file that replaces the book's copy only on success. The profiles are
in :mod:`trexbook.profiles`.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

from trex_core import artifacts, cache, paper, proxies

from . import provenance, records
from .profiles import (
    BEYOND,
    PROFILES,
    ROOT,
    SAMPLES,
    STABILITY,
    cell_config,
    cell_title,
    cell_workers,
    load_cell,
    load_record,
    pref_tag,
    profile_name,
    samples,
    scratch,
)
from .results import cell_results, notebook_results


def jobs() -> list[tuple[str, Path, dict]]:
    """(template, output, parameters) of every notebook of the book, in the order they must run."""
    out = []
    for env in paper.ENVS:
        for w in paper.PREFERENCES:
            out.append(("pla.ipynb", Path(f"cells/{env}_{pref_tag(w)}.ipynb"), {"env": env, "preference": list(w)}))
    for env, prefs in BEYOND.items():
        for w in prefs:
            out.append(("pla.ipynb", Path(f"cells/{env}_{pref_tag(w)}.ipynb"), {"env": env, "preference": list(w)}))
    for nb in (
        "intro.ipynb",  # the first page: what the nine cells found, from their records
        "experts.ipynb",
        "tables.ipynb",
        "clusters.ipynb",
        "paper_audit.ipynb",
        "claims.ipynb",
        "own_policy.ipynb",
        "three_objectives.ipynb",
        "validation.ipynb",  # warm starts against retraining on the nine cells (not yet in the toc: see its issue)
        "stability.ipynb",  # the longest (six more whole attributions): last, so the pages before it land first
    ):
        out.append((nb, Path(nb), {}))
    return out


#: chapters that do not read the nine cells' results (they may run beside the cells)
CELL_FREE = ("experts.ipynb", "paper_audit.ipynb")

#: chapters that read every sample of D_k of the nine cells (:data:`trexbook.profiles.SAMPLES`): the batch
#: computes the missing ones before it runs them
SAMPLE_READERS = ("claims.ipynb", "stability.ipynb")

#: chapters that show what is recorded so far: their key covers which records are there (:func:`recorded`), so
#: a record added makes them stale (every chapter that reads the samples shows them so far)
PARTIAL_READERS = ("intro.ipynb", "validation.ipynb", *SAMPLE_READERS)


def record_jobs(profile: str, templates: list[str], only: list[str] | None = None) -> list:
    """The attributions without a page that the chapters ``templates`` read (CellConfigs): the samples of D_k
    (:func:`samples`) for :data:`SAMPLE_READERS` or ``--only records``; both methods of the validation
    (:func:`trexbook.profiles.validation_configs`) for ``validation.ipynb`` or ``--only validation-records``."""
    from .profiles import validation_configs

    out = []
    if any(t in SAMPLE_READERS for t in templates) or (only and "records" in only):
        out += [cell_config(env, w, profile, s) for env, w, s in samples(profile)]
    if "validation.ipynb" in templates or (only and "validation-records" in only):
        out += [
            c for env in paper.ENVS for w in paper.PREFERENCES for c in validation_configs(env, w, profile).values()
        ]
    return out


def recorded(profile: str | None = None) -> list[str]:
    """The attributions of :func:`record_jobs` (every sample and the validation's) whose records are current (a
    chapter of :data:`PARTIAL_READERS` is re-run when one is added)."""
    profile = profile_name(profile)
    return [
        str(records.folder(c, profile).relative_to(records.root(profile).parent))
        for c in record_jobs(profile, ["claims.ipynb", "validation.ipynb"])
        if records.current(c, profile)
    ]


def default_tree(profile: str | None) -> Path | None:
    """Where a profile's book goes: None (the committed ``book/``) for full, else ``runs/book-<profile>``."""
    name = profile_name(profile)
    return None if name == "full" else scratch(name) / "runs" / f"book-{name}"


def stage_tree(dest: Path) -> Path:
    """Copy the book's static part (config, toc, style sheet, markdown pages) to ``dest``: a book that builds on its
    own.

    Used to build a smoke-profile book without touching the committed one; returns ``dest/book``.
    """
    import shutil

    dest = Path(dest)
    (dest / "book").mkdir(parents=True, exist_ok=True)
    for f in ("_config.yml", "_toc.yml"):
        shutil.copy(ROOT / f, dest / f)
    for d in ("_static", "_ext"):
        shutil.copytree(ROOT / d, dest / d, dirs_exist_ok=True)
    for f in (ROOT / "book").glob("*.md"):
        shutil.copy(f, dest / "book" / f.name)
    return dest / "book"


#: the modules that turn recorded evidence into findings (:mod:`trex_core.findings`): a chapter that reads the
#: records is stale when they change, a record never is
RULE = ("findings.py", "evidence.py")


def keys(profile: str | None = None) -> list[str]:
    """The key of every notebook of :func:`jobs` for ``profile``: its parameters, the profile's settings, its
    proxy (a cell's: its environment's under the full profile), its template, the shipped experts it reads and
    the stages' versions; a chapter's also the rule's modules (:data:`RULE`)."""
    profile = profile_name(profile)
    shipped = {p.stem: artifacts.file_digest(p) for p in sorted((ROOT / "trex_core" / "experts").glob("*.pt"))}
    present = recorded(profile)
    # the chapters judge the records when they run (trexbook.records.load): the rule is one of their inputs
    rule = [artifacts.file_digest(ROOT / "trex_core" / f) for f in RULE]
    out = []
    for template, _, params in jobs():
        params = {**params, "profile": profile}
        experts_id = shipped.get(params["env"]) if "env" in params else shipped  # a cell depends on its own expert
        notebook_id = artifacts.file_digest(ROOT / "notebooks" / template)
        settings = artifacts.key_repr(PROFILES[profile]), STABILITY[profile], SAMPLES[profile]
        # a cell's proxy may depend on its environment (proxies.PROXY); the other notebooks read every cell
        proxy = cell_config(params["env"], params["preference"], profile).proxy if "env" in params else proxies.PROXY
        parts = params, *settings, artifacts.key_repr(proxy), notebook_id, experts_id, cache.versions()
        parts += () if template == "pla.ipynb" else (rule,)
        out.append(artifacts.digest(*parts, present) if template in PARTIAL_READERS else artifacts.digest(*parts))
    return out


def run(
    profile: str | None = None,
    only: list[str] | None = None,
    force: bool = False,
    book_dir: Path | None = None,
    workers: int = 1,
    backend: str = "process",
    ray_address: str | None = None,
    recorded_only: bool = False,
) -> None:
    """Execute the notebooks with papermill into book/, skipping those already done with the same inputs.

    A notebook's key covers its parameters, its template, the shipped experts and the stages' versions
    (:data:`trex_core.cache.VERSIONS`: a code change that changes results bumps one). With ``workers`` > 1 the
    notebooks run ``workers`` at a time, one torch thread each: the nine cells and the chapters that do not
    read them (``CELL_FREE``), then the attributions without a page that the chapters read (:func:`record_jobs`;
    none with ``recorded_only``: the chapters then show what is recorded), then the chapters that summarise the
    cells.
    """
    from concurrent.futures import ThreadPoolExecutor

    profile = profile_name(profile)
    book_dir = Path(book_dir or ROOT / "book")
    todo = []
    for (template, rel, params), key in zip(jobs(), keys(profile)):
        if only and not any(o in str(rel) for o in only):
            continue
        params = {**params, "profile": profile}
        if not force and (book_dir / rel).exists() and _recorded_key(book_dir / rel) == key:
            print(f"[book] {rel}: up to date, skipped")
            continue
        todo.append((template, book_dir / rel, params, key))
    asked = bool(only) and bool({"records", "validation-records"} & set(only))  # records without a notebook
    if not todo and not asked:
        print(f"[book] every notebook in {book_dir} is up to date; `python -m trexbook --force` re-runs them")
        return
    env = {
        **os.environ,
        "TREX_PROFILE": profile,
        "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
        "TREX_BACKEND": backend,
        # the notebooks import trexbook, which lives in the checkout, not in the installed package
        "PYTHONPATH": os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p),
    }
    if ray_address:
        env["RAY_ADDRESS"] = ray_address
    if workers > 1:
        env["OMP_NUM_THREADS"], env["TREX_PROXY_WORKERS"] = "1", "1"
    # the cells, and the chapters that do not read them, first; then the samples of D_k without a page (records
    # only, each a whole attribution), then the chapters that summarise the cells
    first = [t for t in todo if t[0] == "pla.ipynb" or t[0] in CELL_FREE]
    then = [t for t in todo if t not in first]
    wanted = [] if recorded_only else record_jobs(profile, [t[0] for t in then], only)
    missing = {records.folder(job, profile): job for job in wanted if not records.current(job, profile)}
    missing = list(missing.values())  # a sample of seed 0 may be the validation's retrained cell: computed once
    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        for f in [pool.submit(_execute, *t, env) for t in first]:
            f.result()
        for f in [pool.submit(_records, missing[i :: max(1, workers)], profile, env) for i in range(max(1, workers))]:
            f.result()
        if missing:  # a chapter that shows what is recorded has a new key now
            now = {book_dir / rel: key for (_, rel, _), key in zip(jobs(), keys(profile))}
            then = [(template, target, params, now[target]) for template, target, params, _ in then]
        for f in [pool.submit(_execute, *t, env) for t in then]:
            f.result()
    record(profile, book_dir)


def record(profile: str | None = None, book_dir: Path | None = None) -> int:
    """Add what each executed, up-to-date notebook computed (:func:`trexbook.results.notebook_results`) where it
    lacks it; returns how many."""
    profile, book_dir = profile_name(profile), Path(book_dir or ROOT / "book")
    n = 0
    for (template, rel, params), key in zip(jobs(), keys(profile)):
        path = book_dir / rel
        if not path.exists() or _recorded_key(path) != key:
            continue
        nb = json.loads(path.read_text())
        if "results" in nb["metadata"]["trex"] or (results := notebook_results(template, params, profile)) is None:
            continue
        nb["metadata"]["trex"]["results"] = results
        path.write_text(json.dumps(nb, indent=1))
        n += 1
    return n


def _records(cfgs: list, profile: str, env: dict) -> None:
    """Compute and record attributions that have no page (:func:`trexbook.records.compute`), one after the other in
    one subprocess (its imports, seconds, paid once), which prints a line as each is recorded."""
    if not cfgs:
        return
    t0 = time.time()
    what = ", ".join(f"{c.env} {tuple(c.preference)} seed {c.seed} ({records.label(c)})" for c in cfgs)
    print(f"[book] records {what}: computing", flush=True)
    cells = [
        {
            "env": c.env,
            "preference": list(c.preference),
            "seed": c.seed,
            "proxy_method": c.proxy_method,
            "proxy_seeds": c.proxy_seeds,
            "controls": c.controls,
        }
        for c in cfgs
    ]
    cmd = [sys.executable, "-m", "trexbook.records", "--profile", profile, "--cells", json.dumps(cells)]
    out = subprocess.run(cmd, env=env, stderr=subprocess.PIPE, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"[book] records {what} FAILED:\n{out.stderr[-3000:]}")
    print(f"[book] records {what}: done in {time.time() - t0:.0f} s", flush=True)


def _cell_record(env: str, preference, profile: str) -> records.CellRecord:
    """The record of a cell page's cell, what the page read: recorded again from the cell's caches where this
    machine has them (a cell just computed), else the committed record as it is (a fresh clone, without
    ``runs/``). The page's table (CSV) and the results kept in its notebook are the record's, verdicts included."""
    try:
        records.save(load_cell(env, preference, profile), profile)
    except cache.NotComputed:
        pass  # no caches here: the committed record is the cell's (the page itself ran from it)
    return load_record(env, preference, profile)


def _execute(template: str, target: Path, params: dict, key: str, env: dict) -> None:
    """papermill template -> hidden temporary notebook -> target (only when every cell succeeded)."""
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f".{target.stem}.running.ipynb")
    t0 = time.time()
    print(f"[book] {target.name}: running {template} with {params}", flush=True)
    cmd = [
        sys.executable,
        "-m",
        "papermill",
        str(ROOT / "notebooks" / template),
        str(tmp),
        "-y",
        json.dumps(params),
        "-k",
        "python3",
        "--cwd",
        str(ROOT / "notebooks"),
        "--no-progress-bar",
        "--log-level",
        "ERROR",
    ]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"[book] {target.name} FAILED (partial notebook: {tmp}):\n{out.stderr[-3000:]}")
    nb = json.loads(tmp.read_text())
    if template == "pla.ipynb":
        title(nb, params)
        rec = _cell_record(params["env"], params["preference"], params["profile"])
        data = target.parent.parent / "data" / f"{target.stem}.csv"  # linked from the page (present.data_link)
        data.parent.mkdir(exist_ok=True)
        rec.table.to_csv(data, index=False)
        results = cell_results(params["env"], params["preference"], params["profile"], rec)
    else:
        results = notebook_results(template, params, params["profile"])
    results = {} if results is None else {"results": results}
    nb["metadata"]["trex"] = results | {
        "key": key,
        "profile": params["profile"],
        "wall_s": round(time.time() - t0, 1),
        "executed": time.strftime("%Y-%m-%d"),
        "machine": provenance.machine(),
        "versions": provenance.versions(),
    }
    tmp.write_text(json.dumps(nb, indent=1))
    os.replace(tmp, target)
    print(f"[book] {target.name}: done in {time.time() - t0:.0f} s", flush=True)


def title(nb: dict, params: dict) -> None:
    """Give an executed cell notebook the heading of its cell (:func:`trexbook.profiles.cell_title`): markdown is
    not parameterised, so the template's heading is replaced after papermill ran it."""
    first = nb["cells"][0]
    text = "".join(first["source"]).split("\n", 1)
    first["source"] = f"# {cell_title(params['env'], params['preference'])}\n" + (text[1] if len(text) > 1 else "")


def _recorded_key(path: Path) -> str | None:
    try:
        return json.loads(path.read_text())["metadata"].get("trex", {}).get("key")
    except (OSError, json.JSONDecodeError, KeyError):
        return None


def main(argv=None) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="python -m trexbook", description=__doc__.splitlines()[0])
    p.add_argument("--profile", default=None, help="full, quick or smoke (default: $TREX_PROFILE or smoke)")
    p.add_argument("--only", nargs="*", help="run only the notebooks whose output path contains one of these")
    p.add_argument("--force", action="store_true", help="re-run even when up to date")
    p.add_argument("--book-dir", default=None, help="where executed notebooks go (default: book/ for the full profile)")
    p.add_argument(
        "--tree",
        default=None,
        help="build a separate book tree here (config, pages and notebooks); implies --book-dir "
        "(default for profiles other than full: runs/book-<profile>, so the committed book is never replaced)",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        help="cells run in parallel, one torch thread each (default: one per CPU for the quick profile, else 1)",
    )
    p.add_argument("--backend", choices=("process", "ray"), default="process", help="where the cells' proxies train")
    p.add_argument(
        "--ray-address", default=None, help="a running Ray cluster (default: $RAY_ADDRESS, else a local Ray)"
    )
    p.add_argument(
        "--recorded-only",
        action="store_true",
        help="compute no attribution without a page: the chapters show what is recorded (records/<profile>/)",
    )
    a = p.parse_args(argv)
    tree = a.tree or (default_tree(a.profile) if a.book_dir is None else None)
    book_dir = stage_tree(tree) if tree else a.book_dir
    if tree:
        print(
            f"[book] profile {profile_name(a.profile)}: notebooks go to {book_dir} (build: jupyter-book build {tree})"
        )
    workers = cell_workers(a.profile, a.workers)
    run(a.profile, a.only, a.force, book_dir, workers, a.backend, a.ray_address, a.recorded_only)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
