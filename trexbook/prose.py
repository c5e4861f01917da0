"""The book's reading text checked for what a researcher would not write in prose: code identifiers, file names,
the machinery's words, preferences written as the tables' keys, and raw sub- or superscripts that MathJax should
typeset.

    python -m trexbook.prose _build/html [--pages book/intro.html ...]

Reading text is a page's article outside code: code cells' input, ``<pre>`` (plain-text outputs), ``<code>`` spans
that are commands, scripts, and typeset formulas are left out. The reproduce and provenance pages are about the
machinery and are not read (:data:`EXEMPT`).
"""

from __future__ import annotations

import argparse
import re
from html.parser import HTMLParser
from pathlib import Path

#: what reading text must not hold: {what it is: pattern}
PATTERNS = {
    "a module path": re.compile(r"\btrex(?:_core|book)\.\w+"),
    "a file of the repository": re.compile(r"\b(?:notebooks|records|runs|benchmarks|tests)/\S*"),
    "the profile's name": re.compile(r"\bprofile [`']?(?:full|quick|smoke)\b"),
    "a record's label": re.compile(r"\b(?:retrain|warm-start)[\d.]*-N\d+-R\d+\b"),
    "a preference as a table key": re.compile(r"\b[01](?:\.\d+)?;[01](?:\.\d+)?\b"),
    "a raw superscript or subscript": re.compile(r"(?:\bR\^\d|\^i\b|\bD_k\b|π_[kc]\b)"),
}
#: pages about the machinery, whose text names it on purpose
EXEMPT = ("book/reproduce.html", "book/provenance.html")
#: elements whose text is not reading text (by tag, or by a class of theirs)
SKIP_TAGS = {"pre", "script", "style", "code", "nav", "header", "footer", "svg", "math"}
SKIP_CLASSES = {"cell_input", "math", "MathJax", "highlight", "toggle-details", "headerlink"}


class _Text(HTMLParser):
    """The reading text of a page's ``<article>`` (or ``<main>``), as a list of pieces."""

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.depth, self.skip, self.pieces, self.inside = 0, [], [], 0

    def handle_starttag(self, tag, attrs):
        if tag in ("br", "img", "hr", "meta", "link", "input", "source", "wbr"):
            return
        self.depth += 1
        classes = set((dict(attrs).get("class") or "").split())
        if tag in ("article", "main") and not self.inside:
            self.inside = self.depth
        if tag in SKIP_TAGS or classes & SKIP_CLASSES:
            self.skip.append(self.depth)

    def handle_endtag(self, tag):
        if tag in ("br", "img", "hr", "meta", "link", "input", "source", "wbr"):
            return
        if self.skip and self.skip[-1] == self.depth:
            self.skip.pop()
        if self.inside == self.depth:
            self.inside = 0
        self.depth -= 1

    def handle_data(self, data):
        if self.inside and not self.skip:
            self.pieces.append(data)


def reading_text(html: str) -> str:
    """A page's reading text (see the module's docstring)."""
    p = _Text()
    p.feed(html)
    return " ".join(" ".join(p.pieces).split())


def problems(html: str) -> list[str]:
    """Every match of :data:`PATTERNS` in a page's reading text: ``"<what it is>: <the text around it>"``."""
    text = reading_text(html)
    out = []
    for what, pattern in PATTERNS.items():
        for m in pattern.finditer(text):
            out.append(f"{what}: …{text[max(0, m.start() - 30) : m.end() + 30]}…")
    return out


def check(html_dir: Path, pages: list[str] | None = None) -> dict[str, list[str]]:
    """{page: its problems} for every page of a built book (or ``pages``), the exempt ones left out."""
    html_dir = Path(html_dir)
    pages = pages or [str(p.relative_to(html_dir)) for p in sorted((html_dir / "book").rglob("*.html"))]
    return {p: problems((html_dir / p).read_text()) for p in pages if p not in EXEMPT}


def main(argv=None) -> int:
    a = argparse.ArgumentParser(prog="python -m trexbook.prose", description=__doc__.splitlines()[0])
    a.add_argument("html", type=Path, help="the built book's html folder")
    a.add_argument("--pages", nargs="+", help="pages relative to it (default: every page under book/)")
    args = a.parse_args(argv)
    found = check(args.html, args.pages)
    for page, probs in found.items():
        for p in probs:
            print(f"{page}: {p}")
    bad = sum(map(len, found.values()))
    print(f"{bad} problems on {sum(bool(v) for v in found.values())} of {len(found)} pages")
    return 1 if bad else 0


if __name__ == "__main__":
    raise SystemExit(main())
