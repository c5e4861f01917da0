"""The paper's tables as package data, and the gap limit read from them."""

from trex_core import paper


def test_the_gap_limit_is_the_papers_largest_gap():
    assert 0.10 < paper.proxy_gap_limit() < 0.11


def test_the_papers_tables_are_package_data():
    """A non-editable install finds the tables: they lie inside the package and pyproject ships them."""
    import fnmatch
    import tomllib
    from pathlib import Path

    import trex_core

    pkg = Path(trex_core.__file__).parent
    rel = Path(str(paper.tables_path())).relative_to(pkg).as_posix()
    shipped = tomllib.loads((pkg.parent / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"][
        "trex_core"
    ]
    assert any(fnmatch.fnmatch(rel, pattern) for pattern in shipped)
    t = paper.table("ant")
    assert set(t.preference) == {paper.tag(w) for w in paper.PREFERENCES} and (t.env == paper.NAMES["ant"]).all()
