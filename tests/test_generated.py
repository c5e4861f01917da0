"""The README's generated blocks and the page "How this book was made" are what the code generates."""

import pytest

from trexbook import blocks, generated


@pytest.mark.slow
def test_readme_and_provenance_are_up_to_date():
    assert generated.main(["--check"]) == 0, "run `python -m trexbook.generated`"


def test_a_typed_number_in_a_block_is_stale():
    text = generated.README.read_text()
    start = text.index("<!-- BEGIN generated:experts -->\n") + len("<!-- BEGIN generated:experts -->\n")
    tampered = text[:start] + "| MO-Ant | 0.5;0.5 | 9999 |\n" + text[start:]
    assert generated.render_readme(tampered) == text


def test_the_bar_is_read_from_the_cards():
    cards = generated._cards()
    block = generated.experts_block(cards)
    for card in cards.values():
        assert f"{card['hypervolume']['expert']:.4g}" in block
    assert "MO-Ant, evaluated again: averaged over its 3 evaluations" in block  # records/experts/ant-shipped


def test_the_readme_layout_table_names_every_module_and_only_modules_that_exist():
    import re
    from pathlib import Path

    root = Path(__file__).parents[1]
    text = (root / "README.md").read_text()
    table = text[text.index("## Layout of the code") :].split("\n## ")[0]
    named = set()
    for head, alternatives in re.findall(r"`((?:trex_core|trexbook)\.[\w.]*?)(?:\{([\w,]+)\})?`", table):
        named |= {head + a for a in alternatives.split(",")} if alternatives else {head}
    modules = {
        f"{package}." + ".".join(p.relative_to(root / package).with_suffix("").parts)
        for package in ("trex_core", "trexbook")
        for p in (root / package).rglob("*.py")
        if p.name not in ("__init__.py", "__main__.py")
    }
    assert not modules - named, f"README's layout table does not name {sorted(modules - named)}"
    assert not named - modules, f"README's layout table names modules that do not exist: {sorted(named - modules)}"


def test_the_claims_block_is_generated_from_the_records(tmp_path, monkeypatch):
    """Without every sample of the nine cells recorded the block says how many are; with them it gives every
    claim's verdict over the samples, with ``x of n``, beside the paper's bar."""
    from types import SimpleNamespace

    from test_claims import _interval_results

    from trex_core import paper
    from trexbook import profiles, records

    monkeypatch.setattr(records, "RECORDS", tmp_path)
    monkeypatch.delenv("TREX_SCRATCH", raising=False)
    n = profiles.SAMPLES["full"][0]
    assert generated.claims_block().startswith(f"Not yet: 0 of the {9 * n} attributions")
    assert generated.recorded_attributions() == "None yet."
    tables = _interval_results(effect=20, control_effect=0)
    cfg = profiles.cell_config("halfcheetah", (0.5, 0.5), "full")
    cells = {k: SimpleNamespace(table=t, single_run_table=t, config=cfg) for k, t in tables.items()}
    monkeypatch.setattr(records, "current", lambda cfg, profile: True)
    monkeypatch.setattr(profiles, "load_cells", lambda profile, seed=0: cells)
    text = generated.claims_block()
    assert text.count("| ") > 4 and "HalfCheetah at (0.5, 0.5)" in text and f"{n} of {n}" in text
    assert f"differs for 0 of {len(paper.PREFERENCES) + 1} claims" in text


def test_the_compute_sentence_adds_the_other_samples(monkeypatch):
    cells = {("ant", "0.5;0.5"): {"timings": {"sampling": 60.0, "policies": 540.0}}}
    monkeypatch.setattr(generated, "recorded_cells", lambda book_dir=None: cells)
    monkeypatch.setattr(generated, "_recorded", lambda book_dir=None: iter([]))
    assert "(1 cells recorded, 10-10 min each; a cell resumed" in generated._compute_sentence()
    repeated = {"ant 0.5;0.5 seed1": {"policies": 3600.0}, "ant 0.5;0.5 seed2": {"policies": 1800.0}}
    monkeypatch.setattr(
        generated, "_recorded", lambda book_dir=None: iter([("stability.ipynb", {}, {"timings": repeated})])
    )
    assert "10-10 min each), their 2 attributions on other samples of D_k 1.5 h more (a cell" in (
        generated._compute_sentence()
    )


def test_a_memoised_block_is_computed_again_when_what_it_reads_changes(tmp_path, monkeypatch):
    monkeypatch.setattr(generated, "MEMO", tmp_path / "memo")
    data = tmp_path / "evidence.json"
    data.write_text("1")
    calls = []

    def compute():
        calls.append(data.read_text())
        return f"block of {data.read_text()}"

    assert generated.memo("b", compute, [data]) == "block of 1" and not (tmp_path / "memo").exists()  # a check
    assert generated.memo("b", compute, [data], write=True) == "block of 1" and len(calls) == 2
    assert generated.memo("b", compute, [data]) == "block of 1" and len(calls) == 2  # kept: not computed again
    data.write_text("2")
    assert generated.memo("b", compute, [data]) == "block of 2" and len(calls) == 3  # what it reads changed
    kept = (tmp_path / "memo" / "b.json").read_text()
    assert "block of 1" in kept  # a check writes nothing


def test_the_cost_of_a_rebuild_adds_the_records_it_reads(monkeypatch):
    """The reproduce page's cost: each record the book reads counted once (a cell's first sample is also the
    validation's retrained cell), its stages' wall time summed, the ones not recorded yet counted apart."""
    from trexbook import batch, profiles, records

    a, b = (profiles.cell_config("ant", (0.5, 0.5), "full", s) for s in (0, 1))
    monkeypatch.setattr(
        batch, "jobs", lambda: [("pla.ipynb", "cells/ant.ipynb", {"env": "ant", "preference": [0.5, 0.5]})]
    )
    monkeypatch.setattr(batch, "record_jobs", lambda profile, templates, only=None: [a, b])
    monkeypatch.setattr(records, "current", lambda cfg, profile: cfg.seed == 0)
    meta = {"timings": {"sampling": 600.0, "policies": 6600.0}, "training_seconds": {"retrain": 10800.0}}
    monkeypatch.setattr(blocks.artifacts, "load_json", lambda path: meta | {"machine": {"cpu": "X", "cores": 2}})
    text = blocks.cost_block()
    assert text.startswith("The 1 attribution the book reads took **2.0 hours** of wall time to compute (3.0 core")
    assert "on X, 2 cores); 1 more is not recorded" in text
