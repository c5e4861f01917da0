"""The README's generated blocks and the page "How this book was made" are what the code generates."""

from trexbook import generated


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


def test_the_claims_block_is_generated_from_what_the_notebooks_recorded(tmp_path, monkeypatch):
    """Without the nine cells recorded the block says so; with them it gives every claim's two verdicts."""
    from test_claims import _interval_results

    from trex_core import paper

    assert generated.claims_block(tmp_path).startswith("Not yet: 0 of the 9 cells")
    tables = _interval_results(effect=20, control_effect=0)
    recorded = {k: {"table": t, "single_run_table": t, "timings": {"policies": 60.0}} for k, t in tables.items()}
    monkeypatch.setattr(generated, "recorded_cells", lambda book_dir=None: recorded)
    text = generated.claims_block(tmp_path)
    assert text.count("| ") > 4 and "HalfCheetah at (0.5,0.5)" in text and "reproduced" in text
    assert f"changes for 0 of {len(paper.PREFERENCES) + 1} claims" in text


def test_the_compute_sentence_adds_the_stability_chapter(monkeypatch):
    cells = {("ant", "0.5;0.5"): {"timings": {"sampling": 60.0, "policies": 540.0}}}
    monkeypatch.setattr(generated, "recorded_cells", lambda book_dir=None: cells)
    monkeypatch.setattr(generated, "_recorded", lambda book_dir=None: iter([]))
    assert "(1 cells recorded, 10-10 min each; a cell resumed" in generated._compute_sentence()
    repeated = {"ant seed1": {"policies": 3600.0}, "ant seed2": {"policies": 1800.0}}
    monkeypatch.setattr(
        generated, "_recorded", lambda book_dir=None: iter([("stability.ipynb", {}, {"timings": repeated})])
    )
    assert "10-10 min each), the stability chapter's 2 repeated attributions 1.5 h more (a cell" in (
        generated._compute_sentence()
    )
