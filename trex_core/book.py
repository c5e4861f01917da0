"""The book's batch: papermill runs every notebook of ``notebooks/`` into ``book/``.

Profiles fix the budget of every cell:

* ``full``: the paper's parameters (m=25, ε=0.05, T=500, l=20, α=5, k in 3..10)
  and the default proxy budget, seeds and controls (``CellConfig``); the committed book is built with it;
* ``quick``: the same pipeline at a small budget, to check a change end to end (m=8 episodes of T=250, k=3,
  50 proxy steps, 2 proxy seeds, 1 control per cluster, 2 report episodes; the cells run two at a time; the
  stability chapter re-samples the clusters only): its proxies are far from the expert, so its numbers are not
  findings;
* ``smoke``: tiny budgets for CI (seconds per cell).

The batch is resumable: an executed notebook records the hash of its
parameters and the profile, and is skipped when both are unchanged. Papermill
writes to a temporary file that replaces the book's copy only on success.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

from . import artifacts, cache, paper, provenance, proxies
from .clustering import ClusterConfig
from .pipeline import CellConfig
from .policies import TrainConfig
from .sampling import SampleConfig
from .segments import SegmentConfig

ROOT = Path(__file__).resolve().parents[1]

PROFILES: dict[str, dict] = {
    "full": {},
    "quick": {
        "sample": SampleConfig(m=8, T=250),
        "cluster": ClusterConfig(k_min=3, k_max=3, n_init=4),
        "proxy": TrainConfig(steps=50, eval_every=25, select_episodes=1, warmup=10),
        "report_episodes": 2,
        "proxy_seeds": 2,
        "controls": 1,
    },
    "smoke": {
        "sample": SampleConfig(m=3, T=60),
        "segment": SegmentConfig(l=10, alpha=2),
        "cluster": ClusterConfig(k_min=2, k_max=3, n_init=2),
        "proxy": TrainConfig(n_layer=1, n_embd=16, context=10, steps=10, eval_every=5, select_episodes=1, warmup=2),
        "report_episodes": 2,
        "min_train_segments": 2,
        "proxy_seeds": 2,
        "controls": 1,
    },
}


def proxy_workers(profile: str | None = None, workers: int | None = None) -> int:
    """Proxies trained at once in a cell: ``workers`` if given, else $TREX_PROXY_WORKERS, else one per CPU
    (smoke: 1, its trainings are tiny). :func:`run` sets the variable to 1 when it runs cells in parallel."""
    if workers is not None:
        return workers
    if os.environ.get("TREX_PROXY_WORKERS"):
        return int(os.environ["TREX_PROXY_WORKERS"])
    return 1 if profile_name(profile) == "smoke" else os.cpu_count() or 1


def cell_workers(profile: str | None = None, workers: int | None = None) -> int:
    """Cells run at once by :func:`run`: ``workers`` if given, else one per CPU for the quick profile (whose
    cells are short and leave cores idle while a notebook starts, renders and plots) and 1 otherwise (the
    full profile's cells already keep every core busy with their proxy workers)."""
    if workers is not None:
        return workers
    return (os.cpu_count() or 1) if profile_name(profile) == "quick" else 1


def profile_name(name: str | None = None) -> str:
    """The profile: the argument, else $TREX_PROFILE, else 'smoke' (what nbval runs)."""
    name = name or os.environ.get("TREX_PROFILE", "smoke")
    if name not in PROFILES:
        raise ValueError(f"unknown profile {name!r}; expected one of {sorted(PROFILES)}")
    return name


def cell_config(env: str, preference, profile: str | None = None, seed: int = 0, **overrides) -> CellConfig:
    """The CellConfig of one book cell under a profile; ``overrides`` (not None) replace single fields.

    Keys of the nested settings are given flat: m, epsilon, T, l, alpha, k_min, k_max, proxy_steps, ...
    """
    base = CellConfig(env=env, preference=tuple(preference), seed=seed, runs=str(ROOT / "runs" / profile_name(profile)))
    cfg = replace(base, **PROFILES[profile_name(profile)])
    nested = {"sample": ("m", "epsilon", "T"), "segment": ("l", "alpha"), "cluster": ("k_min", "k_max", "n_init")}
    for key, value in overrides.items():
        if value is None:
            continue
        for part, names in nested.items():
            if key in names:
                setattr(cfg, part, replace(getattr(cfg, part), **{key: value}))
                break
        else:
            if key.startswith("proxy_"):
                cfg.proxy = replace(cfg.proxy, **{key.removeprefix("proxy_"): value})
            elif hasattr(cfg, key):
                setattr(cfg, key, value)
            else:
                raise ValueError(f"unknown cell setting {key!r}")
    return cfg


#: per profile: extra sampling seeds of the stability chapter's re-sampling, and of its whole attributions
#: (the (0.5, 0.5) cells; each whole attribution costs as much as a cell)
STABILITY = {"full": (4, 2), "quick": (2, 0), "smoke": (1, 1)}


def load_cell(env: str, preference, profile: str | None = None):
    """The result of one of the book's cells, read only (a summary chapter never recomputes a cell): a cell that
    was not run raises :class:`trex_core.cache.NotComputed` naming it."""
    from .pipeline import load_cell as _load

    return _load(cell_config(env, preference, profile))


def load_cells(profile: str | None = None) -> dict:
    """The nine cells of the book, read only: {(env, "w1;w2"): CellResult}, in the book's order (the key is
    the form the tables' ``preference`` column and :func:`trex_core.claims.check` use)."""
    return {(env, paper.tag(w)): load_cell(env, w, profile) for env in paper.ENVS for w in paper.PREFERENCES}


def pref_tag(w) -> str:
    return "-".join(f"{x:g}" for x in w)


#: the cells beyond the paper: environment -> preferences (three objectives: the centre and two that favour one)
BEYOND = {"mo-hopper-v5": [(1 / 3, 1 / 3, 1 / 3), (0.6, 0.2, 0.2), (0.2, 0.2, 0.6)]}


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
        "experts.ipynb",
        "tables.ipynb",
        "clusters.ipynb",
        "paper_audit.ipynb",
        "claims.ipynb",
        "own_policy.ipynb",
        "three_objectives.ipynb",
        "stability.ipynb",  # the longest (six more whole attributions): last, so the pages before it land first
    ):
        out.append((nb, Path(nb), {}))
    return out


#: chapters that do not read the nine cells' results (they may run beside the cells)
CELL_FREE = ("experts.ipynb", "paper_audit.ipynb")


def default_tree(profile: str | None) -> Path | None:
    """Where a profile's book goes: None (the committed ``book/``) for full, else ``runs/book-<profile>``."""
    name = profile_name(profile)
    return None if name == "full" else ROOT / "runs" / f"book-{name}"


def stage_tree(dest: Path) -> Path:
    """Copy the book's static part (config, toc, markdown pages) to ``dest``: a book that builds on its own.

    Used to build a smoke-profile book without touching the committed one; returns ``dest/book``.
    """
    import shutil

    dest = Path(dest)
    (dest / "book").mkdir(parents=True, exist_ok=True)
    for f in ("_config.yml", "_toc.yml"):
        shutil.copy(ROOT / f, dest / f)
    for f in (ROOT / "book").glob("*.md"):
        shutil.copy(f, dest / "book" / f.name)
    return dest / "book"


def keys(profile: str | None = None) -> list[str]:
    """The key of every notebook of :func:`jobs` for ``profile``: its parameters, the profile's settings, its
    proxy (a cell's: its environment's under the full profile), its template, the shipped experts it reads and
    the stages' versions."""
    profile = profile_name(profile)
    shipped = {p.stem: artifacts.file_digest(p) for p in sorted((ROOT / "trex_core" / "experts").glob("*.pt"))}
    out = []
    for template, _, params in jobs():
        params = {**params, "profile": profile}
        experts_id = shipped.get(params["env"]) if "env" in params else shipped  # a cell depends on its own expert
        notebook_id = artifacts.file_digest(ROOT / "notebooks" / template)
        settings = repr(PROFILES[profile]), STABILITY[profile]
        # a cell's proxy may depend on its environment (proxies.PROXY); the other notebooks read every cell
        proxy = cell_config(params["env"], params["preference"], profile).proxy if "env" in params else proxies.PROXY
        out.append(artifacts.digest(params, *settings, repr(proxy), notebook_id, experts_id, cache.VERSIONS))
    return out


def backend() -> tuple[str, str | None]:
    """The proxies' backend and Ray address a notebook uses: ``$TREX_BACKEND`` (process or ray), ``$RAY_ADDRESS``."""
    return os.environ.get("TREX_BACKEND", "process"), os.environ.get("RAY_ADDRESS")


def run(
    profile: str | None = None,
    only: list[str] | None = None,
    force: bool = False,
    book_dir: Path | None = None,
    workers: int = 1,
    backend: str = "process",
    ray_address: str | None = None,
) -> None:
    """Execute the notebooks with papermill into book/, skipping those already done with the same inputs.

    A notebook's key covers its parameters, its template, the shipped experts and the stages' versions
    (:data:`trex_core.cache.VERSIONS`: a code change that changes results bumps one). With ``workers`` > 1 the
    notebooks run ``workers`` at a time, one torch thread each: the nine cells and the chapters that do not
    read them (``CELL_FREE``), then the chapters that summarise the cells.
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
    if not todo:
        print(f"[book] every notebook in {book_dir} is up to date; `python -m trex_core.book --force` re-runs them")
        return
    env = {
        **os.environ,
        "TREX_PROFILE": profile,
        "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
        "TREX_BACKEND": backend,
    }
    if ray_address:
        env["RAY_ADDRESS"] = ray_address
    if workers > 1:
        env["OMP_NUM_THREADS"], env["TREX_PROXY_WORKERS"] = "1", "1"
    # the cells, and the chapters that do not read them, first; then the chapters that summarise the cells
    first = [t for t in todo if t[0] == "pla.ipynb" or t[0] in CELL_FREE]
    then = [t for t in todo if t not in first]
    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        for batch in (first, then):
            for f in [pool.submit(_execute, *t, env) for t in batch]:
                f.result()
    record(profile, book_dir)


def cell_results(env: str, preference, profile: str | None = None) -> dict:
    """What a cell computed, recorded in its executed notebook (so the README's blocks are generated from the
    committed book, not from a cache): its table, the table of its first training run alone (the paper's kind of
    evidence) and its stages' wall times when they were computed."""
    from . import report

    res = load_cell(env, preference, profile)
    return {
        "table": res.table.to_csv(index=False),
        "single_run_table": report.single_run_table(res).to_csv(index=False),
        "timings": res.timings,
    }


def stability_results(profile: str | None = None) -> dict:
    """What the stability chapter's whole attributions computed, recorded in its executed notebook: each repeated
    (0.5, 0.5) cell's stage wall times when they were computed ({"halfcheetah seed1": {stage: s}})."""
    from .pipeline import load_cell as _load

    n = STABILITY[profile_name(profile)][1]
    return {
        "timings": {
            f"{env} seed{s}": _load(cell_config(env, (0.5, 0.5), profile, seed=s)).timings
            for env in paper.ENVS
            for s in range(1, n + 1)
        }
    }


def _results(template: str, params: dict, profile: str) -> dict | None:
    """What a notebook records of its computation (:func:`cell_results`, :func:`stability_results`), if anything."""
    if template == "pla.ipynb":
        return cell_results(params["env"], params["preference"], profile)
    if template == "stability.ipynb":
        return stability_results(profile)
    return None


def record(profile: str | None = None, book_dir: Path | None = None) -> int:
    """Add what each executed, up-to-date notebook computed (:func:`_results`) where it lacks it; returns how many."""
    profile, book_dir = profile_name(profile), Path(book_dir or ROOT / "book")
    n = 0
    for (template, rel, params), key in zip(jobs(), keys(profile)):
        path = book_dir / rel
        if not path.exists() or _recorded_key(path) != key:
            continue
        nb = json.loads(path.read_text())
        if "results" in nb["metadata"]["trex"] or (results := _results(template, params, profile)) is None:
            continue
        nb["metadata"]["trex"]["results"] = results
        path.write_text(json.dumps(nb, indent=1))
        n += 1
    return n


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
    results = _results(template, params, params["profile"])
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


def _recorded_key(path: Path) -> str | None:
    try:
        return json.loads(path.read_text())["metadata"].get("trex", {}).get("key")
    except (OSError, json.JSONDecodeError, KeyError):
        return None


def main(argv=None) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="python -m trex_core.book", description=__doc__.splitlines()[0])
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
    a = p.parse_args(argv)
    tree = a.tree or (default_tree(a.profile) if a.book_dir is None else None)
    book_dir = stage_tree(tree) if tree else a.book_dir
    if tree:
        print(
            f"[book] profile {profile_name(a.profile)}: notebooks go to {book_dir} (build: jupyter-book build {tree})"
        )
    run(a.profile, a.only, a.force, book_dir, cell_workers(a.profile, a.workers), a.backend, a.ray_address)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
