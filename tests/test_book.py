"""The book end to end at the smoke profile: papermill batch -> recorded results -> Jupyter Book -> headless
Chromium."""

import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from trex_core import paper
from trexbook import batch, checkbook, profiles


@pytest.fixture(scope="module")
def tree(tmp_path_factory):
    root = tmp_path_factory.mktemp("smoke_book")
    batch.run("smoke", book_dir=batch.stage_tree(root), workers=profiles.cell_workers("smoke"))
    return root


@pytest.fixture(scope="module")
def html(tree):
    jb = Path(sys.executable).parent / "jupyter-book"
    out = subprocess.run([str(jb), "build", str(tree), "-W", "-n", "--keep-going"], capture_output=True, text=True)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    return tree / "_build" / "html"


@pytest.mark.slow
def test_every_notebook_ran_without_error(tree):
    for _, rel, _ in batch.jobs():
        nb = json.loads((tree / "book" / rel).read_text())
        assert nb["metadata"]["trex"]["profile"] == "smoke"
        errors = [o for c in nb["cells"] for o in c.get("outputs", []) if o.get("output_type") == "error"]
        assert not errors, f"{rel}: {errors[:1]}"


def test_cells_recorded_their_tables(tree):  # the smoke batch wrote them
    for env in paper.ENVS:
        for w in ((0.25, 0.75), (0.5, 0.5), (0.75, 0.25)):
            cfg = profiles.cell_config(env, w, "smoke")
            t = pd.read_csv(cfg.directory / "attribution" / "table.csv")
            assert list(t.policy[:2]) == ["expert", "original"] and t.policy.str.match(r"c\d").sum() >= 2
            assert t.RAS.notna().any()


def test_the_stability_chapter_recorded_its_repeated_attributions(tree):
    meta = json.loads((tree / "book" / "stability.ipynb").read_text())["metadata"]["trex"]
    expected = [f"{e} {paper.tag(w)} seed{s}" for e, w, s in batch.samples("smoke") if s > 0]
    assert len(expected) == len(paper.ENVS)  # the smoke profile re-samples the (0.5, 0.5) cells
    assert sorted(meta["results"]["timings"]) == sorted(expected)
    assert all(t["policies"] > 0 for t in meta["results"]["timings"].values())
    assert "results" not in json.loads((tree / "book" / "tables.ipynb").read_text())["metadata"]["trex"]


def test_rerun_skips_finished_notebooks(tree, capsys):
    batch.run("smoke", book_dir=tree / "book", only=["cells/halfcheetah_0.5-0.5"])
    out = capsys.readouterr().out
    assert "up to date, skipped" in out and "--force` re-runs them" in out


def test_a_stage_version_bump_makes_the_notebooks_stale(tree, capsys, monkeypatch):
    from trex_core import cache

    monkeypatch.setitem(cache.VERSIONS, "clustering", cache.VERSIONS["clustering"] + 1)
    monkeypatch.setattr(batch, "_execute", lambda template, target, *a: print(f"would run {target.name}"))
    batch.run("smoke", book_dir=tree / "book", only=["cells/ant_0.5-0.5"])
    assert "would run ant_0.5-0.5.ipynb" in capsys.readouterr().out


def test_an_environments_proxy_change_makes_its_cells_stale_under_the_full_profile(monkeypatch):
    from trex_core import proxies

    before = dict(zip([str(out) for _, out, _ in batch.jobs()], batch.keys("full")))
    monkeypatch.setitem(proxies.PROXY, "ant", {"steps": 1234})
    after = dict(zip([str(out) for _, out, _ in batch.jobs()], batch.keys("full")))
    changed = {name for name in before if before[name] != after[name]}
    cells = {name for name in before if name.startswith("cells/")}
    assert {name for name in changed & cells} == {n for n in cells if n.startswith("cells/ant_")}
    assert "tables.ipynb" in changed and "stability.ipynb" in changed  # they read every cell


def test_other_profiles_get_their_own_tree():
    assert batch.default_tree("full") is None
    assert batch.default_tree("quick") == profiles.scratch("quick") / "runs" / "book-quick"


@pytest.mark.slow
def test_the_numbers_pages_repeat_agree_with_each_other_and_the_records(html, tmp_path):
    """D_k's size and the cluster sizes of each cell's first sample: the cell page, the stability chapter and the
    record state the same numbers; a page changed to state another is caught."""
    import shutil

    assert checkbook.disagreements(html, "smoke") == []
    copy = tmp_path / "html"
    shutil.copytree(html / "book", copy / "book")
    rec = profiles.load_record("halfcheetah", (0.5, 0.5), "smoke")
    stability = copy / "book" / "stability.html"
    row = f"{rec.n_segments} {rec.clusters.k} "
    text = stability.read_text()
    assert row in checkbook.page_text(stability)
    stability.write_text(text.replace(f">{rec.n_segments}<", ">9999<"))  # every row of that size states another
    problems = checkbook.disagreements(copy, "smoke")
    assert problems and all("the stability chapter's row of seed 0" in p for p in problems), problems
    assert any(p.startswith("MO-HalfCheetah (0.5, 0.5)") for p in problems), problems


@pytest.mark.slow
def test_pages_and_images_load(html):
    pages = [str(p.relative_to(html)) for p in sorted((html / "book").rglob("*.html"))]
    assert len(pages) >= 9 + 5
    res, phone = checkbook.check_widths(html, pages)
    for page, r in res.items():
        assert "error" not in r, (page, r)
        assert phone[page]["sideways"] == 0, (page, phone[page])  # a phone's window does not scroll sideways
        assert r["broken"] == [], (page, r)
        assert r["external"] == [] and r["untypeset"] == 0, (page, r)  # offline: MathJax served from the book
        assert r["wide"] == [] and r["cropped"] == [], (page, r)  # everything fits the column at 1280 px, uncropped
        assert r["console errors"] == [], (page, r)  # no script fails (sphinx-thebe's doubled one: _ext)
        if page.startswith("book/cells/"):
            assert r["images"] >= 4, (page, r)  # figures + a strip and a GIF per cluster
            assert r["csv"] >= 1, (page, r)  # the cell's table, to take away
            assert r["browsers"] == 1 and r["browsers_showing_frames"] == 1, (page, r)  # a click shows frames
    assert res["book/method.html"]["math"] > 10  # the method page's formulas, typeset
    titles = [r["title"] for r in res.values()]
    assert len(set(titles)) == len(titles), (
        f"pages with the same title: {sorted(t for t in titles if titles.count(t) > 1)}"
    )
    assert res["book/cells/halfcheetah_0.5-0.5.html"]["title"].startswith("HalfCheetah, ω = (0.5, 0.5)")


def test_no_page_holds_machinery_in_its_prose(html):
    """Every page (the reproduce and provenance pages, about the machinery, aside) names no module, file, profile or
    record label in its reading text, writes preferences as a reader does and typesets its symbols, tables
    included (:mod:`trexbook.prose`)."""
    from trexbook import prose

    found = prose.check(html)
    assert len(found) >= 20 and "book/cells/halfcheetah_0.5-0.5.html" in found, sorted(found)
    assert not any(found.values()), {page: probs[:3] for page, probs in found.items() if probs}


def test_the_table_of_contents_names_each_cell_as_its_page_does():
    import yaml

    toc = yaml.safe_load((batch.ROOT / "_toc.yml").read_text())
    titled = {
        s["file"]: s["title"]
        for part in toc["parts"]
        for chapter in part["chapters"]
        for s in chapter.get("sections", [])
    }
    for template, rel, params in batch.jobs():
        if template == "pla.ipynb":
            assert titled[f"book/{rel.with_suffix('').as_posix()}"] == profiles.cell_title(
                params["env"], params["preference"]
            )


def test_checker_sees_a_console_error(tmp_path):
    (tmp_path / "p.html").write_text(
        "<html><body><article><p>x</p></article>"
        "<script>const A = 1;</script><script>const A = 2;</script></body></html>"
    )
    r = checkbook.check_pages(tmp_path, ["p.html"])["p.html"]
    assert any("already been declared" in e for e in r["console errors"]), r


def test_checker_gives_each_page_its_own_console_errors(tmp_path):
    """One browser loads the pages one after the other: a script error is the page's that threw it, not its
    neighbours', and a missing page among them is said to be missing."""
    clean = "<html><title>{t}</title><body><article><p>x</p></article></body></html>"
    for name in "ac":
        (tmp_path / f"{name}.html").write_text(clean.format(t=name))
    (tmp_path / "b.html").write_text("<html><title>b</title><body><script>undefinedFunction();</script></body></html>")
    r = checkbook.check_pages(tmp_path, ["a.html", "b.html", "gone.html", "c.html"])
    assert list(r) == ["a.html", "b.html", "gone.html", "c.html"]
    assert r["a.html"]["console errors"] == [] and r["c.html"]["console errors"] == [], r
    assert any("undefinedFunction" in e for e in r["b.html"]["console errors"]), r
    assert r["gone.html"] == {"error": "page missing"} and [r[f"{p}.html"]["title"] for p in "abc"] == list("abc")


def test_checker_sees_a_broken_image(tmp_path):
    (tmp_path / "book").mkdir()
    (tmp_path / "book" / "p.html").write_text('<html><title>t</title><img src="missing.png"></html>')
    r = checkbook.check_pages(tmp_path, ["book/p.html"])["book/p.html"]
    assert r["images"] == 1 and len(r["broken"]) == 1


def test_checker_sees_a_wide_table_a_cropped_image_and_csv_links(tmp_path):
    """A table wider than the article at 1280 px, a 4:1 image in a square box with object-fit: cover, a CSV link;
    then the same page with a narrow table and an uncropped image."""
    from PIL import Image

    (tmp_path / "book").mkdir()
    Image.new("RGB", (40, 10), "red").save(tmp_path / "book" / "x.png")
    wide = "".join(f"<td>column {i} with a long value</td>" for i in range(40))
    page = (
        '<html><title>t</title><body><article style="width: 700px"><table><tr>{cells}</tr></table>'
        '<img src="x.png" style="width: 200px; height: 200px; object-fit: {fit}"><a href="t.csv">csv</a>'
        "</article></body></html>"
    )
    (tmp_path / "book" / "p.html").write_text(page.format(cells=wide, fit="cover"))
    r = checkbook.check_pages(tmp_path, ["book/p.html"])["book/p.html"]
    assert len(r["wide"]) == 1 and r["wide"][0].startswith("TABLE") and len(r["cropped"]) == 1 and r["csv"] == 1
    (tmp_path / "book" / "p.html").write_text(page.format(cells="<td>1</td>", fit="contain"))
    r = checkbook.check_pages(tmp_path, ["book/p.html"])["book/p.html"]
    assert r["wide"] == [] and r["cropped"] == []


def test_checker_sees_a_page_that_scrolls_sideways_on_a_phone(tmp_path):
    """A 900 px block scrolls a 400 px window sideways; the same block in a scrolling box does not."""
    (tmp_path / "book").mkdir()
    block = '<div style="width: 900px">wide</div>'
    (tmp_path / "book" / "p.html").write_text(f"<html><title>t</title><body><article>{block}</article></body></html>")
    assert checkbook.check_pages(tmp_path, ["book/p.html"], checkbook.PHONE)["book/p.html"]["sideways"] > 400
    boxed = f'<div style="overflow-x: auto">{block}</div>'
    (tmp_path / "book" / "p.html").write_text(f"<html><title>t</title><body><article>{boxed}</article></body></html>")
    assert checkbook.check_pages(tmp_path, ["book/p.html"], checkbook.PHONE)["book/p.html"]["sideways"] == 0


def test_checker_sees_a_script_from_outside_and_raw_math(tmp_path):
    """The book's page with a CDN's MathJax (what Jupyter Book loads by default): no network, no formulas."""
    (tmp_path / "book").mkdir()
    cdn = "https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-chtml.js"
    page = f'<html><title>t</title><script defer src="{cdn}"></script><span class="math">\\(x\\)</span></html>'
    (tmp_path / "book" / "p.html").write_text(page)
    r = checkbook.check_pages(tmp_path, ["book/p.html"])["book/p.html"]
    assert cdn in r["external"] and r["math"] == 1 and r["untypeset"] == 1


def test_cells_run_before_the_chapters_that_read_them_and_stability_last():
    order = [rel.as_posix() for _, rel, _ in batch.jobs()]
    first_chapter = min(i for i, r in enumerate(order) if not r.startswith("cells/"))
    assert all(r.startswith("cells/") for r in order[:first_chapter])
    assert not any(r.startswith("cells/") for r in order[first_chapter:])
    assert order[-1] == "stability.ipynb"  # the longest chapter: the pages before it land first
