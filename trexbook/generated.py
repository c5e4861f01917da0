"""Text that is generated, never typed: the README's result blocks and the book's page "How this book was made".

Every number in them is read from committed files: the shipped experts' cards
(``trex_core/experts/<env>.json``) and the metadata that the book's batch
writes into every executed notebook (``metadata.trex``: key, profile, wall
time, the machine and the package versions it ran with). The README holds
blocks between ``<!-- BEGIN generated:NAME -->`` and ``<!-- END generated:NAME -->``;
``python -m trexbook.generated`` rewrites them (and those of ``book/method.md``: the bodies and the power of
the control rule; of ``book/reproduce.md``: what a rebuild costs) and
``book/provenance.md``,
``--check`` fails when either differs from what it would write (the tests run
the check).
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from trex_core import artifacts, paper
from trex_core.experts import likeness, quality

from . import power
from .blocks import bodies_block, cost_block, episodes_block, markdown

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
PROVENANCE = ROOT / "book" / "provenance.md"
METHOD = ROOT / "book" / "method.md"
REPRODUCE = ROOT / "book" / "reproduce.md"
EXPERTS = ROOT / "trex_core" / "experts"
#: the blocks that take minutes to compute, kept with a digest of what they read and of the code
#: (:func:`memo`): ``records/generated/<name>.json``
MEMO = ROOT / "records" / "generated"
BLOCK = re.compile(
    r"(<!-- BEGIN generated:(?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- END generated:(?P=name) -->)", re.S
)


def _cards(paper_only: bool = True) -> dict[str, dict]:
    """The shipped experts' cards (of the paper's environments only: the ones compared with the paper's experts)."""
    paths = sorted(EXPERTS.glob("*.json"))
    return {p.stem: artifacts.load_json(p) for p in paths if not paper_only or p.stem in paper.ENVS}


def experts_block(cards: dict[str, dict] | None = None) -> str:
    """The shipped experts against the paper's expert and the bar, their hypervolumes, bodies and wall times."""
    cards = _cards() if cards is None else cards
    bar = quality.bar(cards)
    table = bar[["env", "preference", "R1", "R2", "w·R", "paper w·R", "% of paper w·R", "% of paper R1", "meets bar"]]
    like = likeness.falls_and_likeness(cards)
    yes_no = {True: "yes", False: "**no**"}
    table = table.assign(
        **{
            "meets bar": table["meets bar"].map(yes_no),
            "R1, R2 % of paper's": like["R1, R2 % of paper's"],
            f"within ±{likeness.LIKENESS:.0%}": like[likeness.LIKE].map(yes_no),
            "D_k episodes ending early": like["ended early at ε"],
        }
    )
    lines = [
        f"The bar: at each of the paper's preferences, w·R at least {quality.BAR_WR:.0%} of the paper's expert's and "
        f"R1 at least {quality.BAR_R1:.0%} of its R1, and a front monotone in ω (R1 rising and R2 falling across the "
        "three preferences by more than two standard errors; `experts.quality.bar`); "
        "evaluation episodes per preference: "
        + ", ".join(f"{paper.NAMES.get(e, e)} {c['recipe']['eval_episodes']}" for e, c in cards.items())
        + ".",
        "",
        markdown(table),
        "",
        f"R1, R2 % of paper's: each objective as a share of the paper's expert's; within ±{likeness.LIKENESS:.0%}: "
        "both are, on the card's evaluation (the likeness asked of an expert that behaves like the paper's, not "
        "part of the bar); "
        "D_k episodes ending early: of the 25 episodes a cell samples at ε = 0.05, those in which the body falls "
        "(`trex expert eval --falls-to-card` measures it for a card without it)." + _likeness_over_seeds(cards),
        "",
    ]
    lines += [markdown(quality.overview(cards), floatfmt=".4g"), ""]
    lines.append(
        "Hypervolumes with reference point (0, 0) over the 11-point evaluation grid; "
        "PEDA's are its MODT(P) on D4MORL expert data."
    )
    return "\n".join(lines) + "\n"


def _likeness_over_seeds(cards: dict[str, dict]) -> str:
    """For the shipped experts evaluated again with other seeds (:data:`trexbook.records.EXPERT_REPEATS`), the
    likeness of the mean over their evaluations (the experts chapter shows each)."""
    from . import records

    out = ""
    for env in (e for e in cards if e in records.EXPERT_REPEATS and e in paper.ENVS):
        text = likeness.describe_likeness(records.expert_likeness(env)).replace("$R^1$", "R1").replace("$R^2$", "R2")
        out += f" {paper.NAMES[env]}, evaluated again: {text[0].lower()}{text[1:]}"
    return out


def notebooks(book_dir: Path | None = None) -> pd.DataFrame:
    """One row per executed notebook of the book: its path, profile, wall time, key and what it ran on."""
    from . import batch

    book_dir = Path(book_dir or ROOT / "book")
    expected = {str(rel): key for (_, rel, _), key in zip(batch.jobs(), batch.keys("full"))}
    rows = []
    for p in sorted(book_dir.rglob("*.ipynb")):
        if "_build" in p.parts or p.name.startswith("."):
            continue
        meta = json.loads(p.read_text())["metadata"].get("trex", {})
        machine = meta.get("machine", {})
        rows.append(
            {
                "notebook": str(p.relative_to(book_dir)),
                "profile": meta.get("profile", "?"),
                "wall (s)": meta.get("wall_s", np.nan),
                "up to date": "yes" if expected.get(str(p.relative_to(book_dir))) == meta.get("key") else "**no**",
                "executed": meta.get("executed", "not recorded"),
                "machine": f"{machine['cpu']}, {machine['cores']} cores" if machine else "not recorded",
                "key": meta.get("key", "?"),
                "versions": meta.get("versions"),
            }
        )
    return pd.DataFrame(rows)


def book_block(book_dir: Path | None = None) -> str:
    nb = notebooks(book_dir)
    cells = nb[nb.notebook.str.startswith("cells/")]
    stale = int((nb["up to date"] != "yes").sum())
    note = (
        f" **{stale} of {len(nb)} notebooks are not up to date** with the committed code and experts." if stale else ""
    )
    return (
        f"{len(nb)} executed notebooks ({len(cells)} cells), profiles {sorted(set(nb.profile))}; papermill wall time "
        f"{nb['wall (s)'].sum() / 60:.1f} min in all "
        f"(cells {cells['wall (s)'].min():.0f}-{cells['wall (s)'].max():.0f} s each). "
        f"Per notebook: the book's page *How this book was made*.{note}" + _compute_sentence() + "\n"
    )


def _compute_sentence() -> str:
    minutes = {k: sum(c["timings"].values()) / 60 for k, c in recorded_cells().items()}
    if not minutes:
        return ""
    text = (
        f" The paper's cells' stages took {sum(minutes.values()) / 60:.1f} h to compute "
        f"({len(minutes)} cells recorded, {min(minutes.values()):.0f}-{max(minutes.values()):.0f} min each"
    )
    repeated = next((r["timings"] for t, _, r in _recorded() if t == "stability.ipynb"), {})
    if repeated:
        hours = sum(sum(t.values()) for t in repeated.values()) / 3600
        text += f"), their {len(repeated)} attributions on other samples of D_k {hours:.1f} h more ("
    else:
        text += "; "
    return text + "a cell resumed after an interruption counts only its last run)."


def _recorded(book_dir: Path | None = None):
    """(template, parameters, results) of every executed notebook that is up to date with the committed code and
    experts and recorded what it computed (:func:`trexbook.batch.record`)."""
    from . import batch

    book_dir = Path(book_dir or ROOT / "book")
    for (template, rel, params), key in zip(batch.jobs(), batch.keys("full")):
        path = book_dir / rel
        if not path.exists():
            continue
        meta = json.loads(path.read_text())["metadata"].get("trex", {})
        if meta.get("key") == key and "results" in meta:
            yield template, params, meta["results"]


def recorded_cells(book_dir: Path | None = None) -> dict[tuple[str, str], dict]:
    """The results each executed, up-to-date cell notebook of the paper's nine recorded
    (:func:`trexbook.results.cell_results`): {(env, "w1;w2"): {"table", "single_run_table", "timings"}}."""
    import io

    return {
        (params["env"], paper.tag(params["preference"])): {
            "table": pd.read_csv(io.StringIO(r["table"])),
            "single_run_table": pd.read_csv(io.StringIO(r["single_run_table"])),
            "timings": r["timings"],
        }
        for template, params, r in _recorded(book_dir)
        if template == "pla.ipynb" and params["env"] in paper.ENVS
    }


def claims_block(book_dir: Path | None = None) -> str:
    """Each of the paper's claims: our verdict over the samples of D_k (N proxy seeds, intervals and the
    size-matched control; :func:`trexbook.claims.per_sample`) with ``x of n`` samples, beside the verdict the
    paper's own kind of evidence gives on the first sample (one training run, 2 standard errors), from the
    committed records of the full profile (:mod:`trexbook.records`)."""
    from . import batch, claims, profiles, records

    wanted = batch.samples("full")
    have = [j for j in wanted if records.current(profiles.cell_config(*j[:2], "full", j[2]), "full")]
    if len(have) < len(wanted):
        return (
            f"Not yet: {len(have)} of the {len(wanted)} attributions (the nine cells on {profiles.SAMPLES['full'][0]} "
            "samples of D_k each) are recorded in the full profile with the committed code and settings.\n"
        )
    samples = {s: profiles.load_cells("full", seed=s) for s in range(profiles.SAMPLES["full"][0])}
    cfg = next(iter(samples[0].values())).config
    ours = claims.per_sample({s: {k: r.table for k, r in c.items()} for s, c in samples.items()}, cfg.report_episodes)
    one = claims.check({k: r.single_run_table for k, r in samples[0].items()}, cfg.report_episodes)
    rows = pd.DataFrame(
        {
            "claim": ours["claim"],
            "ours (intervals, control)": ours["verdict"],
            "samples": ours["samples"],
            "one run, 2 SE (the paper's bar)": [o.verdict for o in one],
        }
    )
    changed = int((rows["ours (intervals, control)"] != rows["one run, 2 SE (the paper's bar)"]).sum())
    return (
        markdown(rows)
        + f"\n\nProfile `full`: {len(samples)} samples of D_k per cell (*samples*: how many reproduce the claim), "
        f"N = {cfg.proxy_seeds} proxy seeds, R = {cfg.controls} random removals per cluster ({cfg.proxy_method} "
        f"proxies); the verdict differs for {changed} of {len(rows)} claims from the paper's bar on one run of the "
        "first sample (the book's chapter *The paper's claims* says why for each).\n"
    )


def provenance_page(book_dir: Path | None = None) -> str:
    """The page ``book/provenance.md``: for every notebook its profile, wall time, key and machine; the recorded
    attributions the summary chapters read; the shipped experts' digests and bodies; the package versions the
    notebooks ran with."""
    nb = notebooks(book_dir)
    experts = pd.DataFrame(
        [
            {
                "expert": p.name,
                "sha256 (12)": artifacts.file_digest(p),
                "body": json.dumps(_cards(False)[p.stem].get("body")) if p.stem in _cards(False) else "no card",
            }
            for p in sorted(EXPERTS.glob("*.pt"))
        ]
    )
    versions = sorted({json.dumps(v, sort_keys=True) for v in nb.versions if v})
    out = [
        "# How this book was made",
        "",
        "Generated by `python -m trexbook.generated` from the metadata that `python -m trexbook` writes into "
        "every notebook it executes with papermill; nothing on this page is typed. A notebook's key is the digest of "
        "its parameters, its profile's settings, its template, the shipped experts it reads and the stages' versions "
        "(`trex_core.cache.VERSIONS`); `make book` skips a notebook whose key is unchanged. *Up to date* compares the "
        "recorded key with the key of the committed code, experts and notebooks: a notebook that is not up to date "
        "shows results of older inputs (`make book` re-runs it).",
        "",
        "## Notebooks",
        "",
        markdown(nb.drop(columns=["versions"]), floatfmt=".0f"),
        "",
        "## Recorded attributions",
        "",
        "The summary chapters read these records (`records/full/`), not the cells' caches: a chapter re-executed "
        "in seconds shows numbers computed once, on the machine below, whose proxies took the training time below "
        "(summed over the proxies' own logs, one torch thread each).",
        "",
        recorded_attributions(),
        "",
        "## Shipped experts",
        "",
        markdown(experts),
        "",
        "## Package versions",
        "",
    ]
    if versions:
        for v in versions:
            out += [markdown(pd.DataFrame([json.loads(v)])), ""]
    else:
        out += ["Not recorded: these notebooks were executed before the batch recorded versions.", ""]
    return "\n".join(out)


def recorded_attributions() -> str:
    """Every current record of the full profile: cell, sampling seed, method, the machine that computed it and its
    proxies' summed training time (each proxy's own log; :mod:`trexbook.records`)."""
    from . import batch, records

    rows, seen = [], set()
    for cfg in batch.record_jobs("full", ["claims.ipynb", "validation.ipynb"]):
        if records.current(cfg, "full") and records.folder(cfg, "full") not in seen:
            seen.add(records.folder(cfg, "full"))
            r = records.load(cfg, "full")
            rows.append(
                {
                    "cell": f"{paper.NAMES.get(cfg.env, cfg.env)} {tuple(cfg.preference)}",
                    "seed": cfg.seed,
                    "method": records.label(cfg),
                    "machine": f"{r.machine.get('cpu')}, {r.machine.get('cores')} cores",
                    "proxies' training (core-min)": r.training_seconds[cfg.proxy_method] / 60,
                }
            )
    return markdown(pd.DataFrame(rows)) if rows else "None yet."


def memo(name: str, compute, inputs: list[Path], write: bool = False) -> str:
    """``compute()``, or the text it gave when neither ``inputs`` nor any module of ``trex_core`` or ``trexbook``
    has changed since (their digests are kept with the text in ``records/generated/<name>.json``; with ``write``
    a new text is kept). A block that takes minutes (the method page's validation and power, a few hundred
    fits of the null model) is computed again only when what it reads or the code does change, so the check
    takes seconds."""
    code = sorted((ROOT / "trex_core").rglob("*.py")) + sorted((ROOT / "trexbook").glob("*.py"))
    where = [p.relative_to(ROOT).as_posix() if p.is_relative_to(ROOT) else str(p) for p in inputs + code]
    digest = artifacts.digest(list(zip(where, map(artifacts.file_digest, inputs + code))))
    path = MEMO / f"{name}.json"
    try:
        kept = artifacts.load_json(path)
        if kept["digest"] == digest:
            return kept["text"]
    except (artifacts.ArtifactError, KeyError):
        pass
    text = compute()
    if write:
        artifacts.save_json(path, {"digest": digest, "text": text})
    return text


def power_block(write: bool = False) -> str:
    """:func:`trexbook.power.block`, through :func:`memo` on the records it reads."""
    from . import records

    folders = sorted((records.RECORDS / "full").glob(f"*/*/seed*/{power.METHOD}"))
    inputs = [f for d in folders for f in sorted(d.iterdir()) if f.is_file()]
    return memo("power", power.block, inputs + [power.PROXY_COMPARE], write)


def render_readme(text: str, write: bool = False) -> str:
    blocks = {
        "experts": experts_block,
        "book": book_block,
        "bodies": bodies_block,
        "cost": cost_block,
        "episodes": episodes_block,
        "claims": claims_block,
        "power": lambda: power_block(write),
    }

    def sub(m: re.Match) -> str:
        name = m.group("name")
        if name not in blocks:
            raise ValueError(f"README block {name!r} has no generator; expected one of {sorted(blocks)}")
        return m.group(1) + blocks[name]() + m.group(4)

    return BLOCK.sub(sub, text)


def main(argv=None) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="python -m trexbook.generated", description=__doc__.splitlines()[0])
    p.add_argument(
        "--check",
        action="store_true",
        help="only check that README.md and the book's generated pages and blocks are up to date",
    )
    a = p.parse_args(argv)
    targets = {
        README: render_readme(README.read_text(), write=not a.check),
        METHOD: render_readme(METHOD.read_text(), write=not a.check),
        REPRODUCE: render_readme(REPRODUCE.read_text()),
        PROVENANCE: provenance_page(),
    }
    stale = [
        str(path.relative_to(ROOT)) for path, text in targets.items() if not path.exists() or path.read_text() != text
    ]
    if a.check:
        if stale:
            print(f"stale: {stale}; run `python -m trexbook.generated`", file=sys.stderr)
            return 1
        return 0
    for path, text in targets.items():
        path.write_text(text)
    print(f"wrote {', '.join(str(p.relative_to(ROOT)) for p in targets)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
