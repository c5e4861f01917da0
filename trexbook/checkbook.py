"""Open a built book in headless Chromium and check that its pages load, every image loads, nothing is loaded
from outside the book (scripts, stylesheets, fonts, images), the browser's console shows no error, every formula is
typeset, no table or image is wider
than the page's content column at a 1280 px window and no page scrolls sideways at 400 px (a phone), no image is
cropped to fit its box, every cell page links its
table as CSV, and a click on a cluster browser's point shows that sub-trajectory's frames. With ``--profile``, the
numbers two pages repeat must agree with each other and with the records (:func:`disagreements`).

    python -m trexbook.checkbook _build/html [--pages book/tables.html ...] [--profile full]

A small local HTTP server serves the HTML; for every page, a probe page in
the same origin loads it in an iframe, waits, and writes into its own DOM
how many ``<img>`` the page has and which ones have ``naturalWidth == 0``, the addresses of what the page
loads from another origin (its elements' sources and the browser's resource timing), how many of its
formulas MathJax left untypeset, the visible tables and images wider than the ``<article>``, the images whose box
crops them (``object-fit: cover`` at another aspect ratio), and its links to ``.csv`` files; then it clicks the
first bold point of every cluster browser (:mod:`trexbook.browser`) and counts the browsers whose panel then shows
a loaded image of frames.
Chromium's ``--dump-dom`` prints that DOM, which is parsed here.
"""

from __future__ import annotations

import argparse
import functools
import html.parser
import http.server
import json
import re
import shutil
import subprocess
import tempfile
import threading
from pathlib import Path

PROBE = """<!doctype html><html><body><pre id="out">pending</pre>
<script>
var pages = {pages}, results = [], i = -1, f = null, timer = null;
function next() {{  // one page after the other, each in a fresh iframe; a console line marks where each begins
  i += 1;
  if (i >= pages.length) {{
    document.getElementById("out").textContent = "RESULT" + JSON.stringify(results) + "END";
    return;
  }}
  console.log("TREXPAGE " + i);
  if (f) {{ f.remove(); }}
  f = document.createElement("iframe");
  f.width = {width}; f.height = 900;
  timer = setTimeout(function () {{ done({{error: "page did not load"}}); }}, 20000);
  f.onload = function () {{
    var mj = f.contentWindow.MathJax;
    if (mj && mj.startup && mj.startup.promise) {{
      mj.startup.promise.then(function () {{ setTimeout(report, 300); }});
    }} else {{
      setTimeout(report, 1500);
    }}
  }};
  f.src = pages[i];
  document.body.appendChild(f);
}}
function done(res) {{
  if (results.length > i) {{ return; }}  // the page reported after its time ran out: its timeout counted
  clearTimeout(timer);
  results.push(res);
  setTimeout(next, 0);
}}
function report() {{
  try {{ measure(); }} catch (e) {{ done({{error: "probe failed: " + e}}); }}
}}
function measure() {{
  var w = f.contentWindow, d = f.contentDocument, here = location.origin;
  var imgs = Array.from(d.images);
  var bad = imgs.filter(function (i) {{ return !(i.complete && i.naturalWidth > 0); }})
                .map(function (i) {{ return i.src.slice(0, 80); }});
  var loads = Array.from(d.querySelectorAll("script[src], img[src], iframe[src], source[src], link[href]"))
    .filter(function (e) {{ return e.tagName != "LINK" || /stylesheet|preload|icon|prefetch/.test(e.rel); }})
    .map(function (e) {{ return e.src || e.href; }});
  loads = loads.concat(w.performance.getEntriesByType("resource").map(function (r) {{ return r.name; }}));
  var external = loads.filter(function (u) {{ return /^(https?:)?[/][/]/.test(u) && u.indexOf(here) != 0; }});
  var article = d.querySelector("article") || d.querySelector("main") || d.body;
  var limit = article.clientWidth + 2;
  var wide = Array.from(article.querySelectorAll("table, img"))
    .filter(function (e) {{  // what a reader sees: not in a collapsed toggle (visibility: hidden) or display: none
      var shown = e.checkVisibility ? e.checkVisibility({{visibilityProperty: true, opacityProperty: true}})
                                    : e.offsetParent !== null && w.getComputedStyle(e).visibility != "hidden";
      shown = shown && !e.closest("details:not([open])");
      return shown && e.getBoundingClientRect().width > limit;
    }})
    .map(function (e) {{
      var what = (e.innerText || e.getAttribute("src") || "").slice(0, 40).replace(/\\s+/g, " ");
      return e.tagName + " " + Math.round(e.getBoundingClientRect().width) + " > " + limit + ": " + what;
    }});
  var cropped = imgs.filter(function (i) {{
      var fit = w.getComputedStyle(i).objectFit, r = i.getBoundingClientRect();
      return i.naturalWidth > 0 && r.height > 0 && (fit == "cover" || fit == "none") &&
             Math.abs(r.width / r.height - i.naturalWidth / i.naturalHeight) > 0.02;
    }}).map(function (i) {{ return i.src.slice(0, 60); }});
  var csv = d.querySelectorAll("a[href$='.csv']").length;
  var math = d.querySelectorAll("span.math, div.math");
  var raw = Array.from(math).filter(function (e) {{ return !e.querySelector("mjx-container"); }}).length;
  var root = d.documentElement, sideways = Math.max(0, root.scrollWidth - root.clientWidth);
  var res = {{title: d.title, images: imgs.length, broken: bad, external: Array.from(new Set(external)),
             math: math.length, untypeset: raw, wide: wide, cropped: cropped, csv: csv, sideways: sideways}};
  browsers(w, d, res);
}}
function browsers(w, d, res) {{  // click the first bold point of every cluster browser; its frames must appear
  var boxes = Array.from(d.querySelectorAll(".trex-browser"));
  res.browsers = boxes.length; res.browsers_showing_frames = 0;
  if (!boxes.length) {{ done(res); return; }}
  try {{
    var plots = Array.from(w.Bokeh.index.roots).filter(function (v) {{ return v.model.type == "Figure"; }});
    boxes.forEach(function (box) {{
      var pv = plots.find(function (v) {{ return box.contains(v.el); }});
      var gv = pv && Array.from(pv.renderer_views.values()).find(function (r) {{
        return r.model.data_source && r.model.data_source.data.img; }});
      if (!gv) {{ return; }}
      var ev = pv.canvas_view.events_el, b = ev.getBoundingClientRect();
      var o = {{bubbles: true, cancelable: true, composed: true, clientX: b.left + gv.glyph.sx[0],
               clientY: b.top + gv.glyph.sy[0], pointerId: 1, pointerType: "mouse", isPrimary: true, buttons: 1}};
      ev.dispatchEvent(new w.PointerEvent("pointerdown", o));
      ev.dispatchEvent(new w.PointerEvent("pointerup", Object.assign({{}}, o, {{buttons: 0}})));
    }});
  }} catch (e) {{ res.browser_error = String(e); }}
  setTimeout(function () {{
    res.browsers_showing_frames = boxes.filter(function (box) {{
      var img = box.querySelector(".trex-panel img");
      return img && img.complete && img.naturalWidth > 0;
    }}).length;
    done(res);
  }}, 700);
}}
next();
</script></body></html>"""

CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]

#: the virtual time (ms) a page is given to load, typeset and answer the probe
PAGE_BUDGET = 8000


def chromium() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        if path := shutil.which(name):
            return path
    raise FileNotFoundError("no chromium binary found (Debian: apt-get install chromium)")


#: the window widths a page is checked at: a desktop (nothing wider than the content column) and a phone (the page
#: does not scroll sideways)
DESKTOP, PHONE = 1280, 400


def check_pages(html_dir: Path, pages: list[str], width: int = DESKTOP) -> dict[str, dict]:
    """Every check of the module on ``pages`` in a window ``width`` px wide: one browser loads them one after the
    other (a browser's start costs more than most pages); the console lines between the probe's marks are a page's."""
    html_dir = Path(html_dir)
    results = {page: {"error": "page missing"} for page in pages if not (html_dir / page).exists()}
    present = [page for page in pages if page not in results]
    if not present:
        return results
    handler = functools.partial(_QuietHandler, directory=str(html_dir))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    port = server.server_address[1]
    probe = html_dir / f"_probe_{width}_{abs(hash(tuple(present)))}.html"
    probe.write_text(PROBE.format(pages=json.dumps(["/" + page for page in present]), width=width))
    try:
        with tempfile.TemporaryDirectory() as profile:
            out = subprocess.run(
                [
                    chromium(),
                    *CHROMIUM_FLAGS,
                    f"--virtual-time-budget={PAGE_BUDGET * len(present)}",
                    f"--user-data-dir={profile}",
                    "--enable-logging=stderr",
                    "--v=0",
                    "--dump-dom",
                    f"http://127.0.0.1:{port}/{probe.name}",
                ],
                capture_output=True,
                text=True,
                timeout=60 + 10 * len(present),
            )
    finally:
        probe.unlink()
        server.shutdown()
    m = re.search(r"RESULT(.*?)END", out.stdout, re.S)
    found = json.loads(m.group(1)) if m else []
    logs = _per_page(out.stderr, len(present))
    for n, page in enumerate(present):
        results[page] = found[n] if n < len(found) else {"error": "page did not load", "stderr": logs[n][-500:]}
        results[page]["console errors"] = console_errors(logs[n])
    return {page: results[page] for page in pages}


def _per_page(stderr: str, n: int) -> list[str]:
    """The browser's log cut at the probe's marks (``TREXPAGE i``): what it logged while page i was shown."""
    parts, current = [[] for _ in range(n)], 0
    for line in stderr.splitlines():
        if mark := re.search(r'"TREXPAGE (\d+)"', line):
            current = int(mark.group(1))
            continue
        parts[min(current, n - 1)].append(line)
    return ["\n".join(lines) for lines in parts]


def check_widths(html_dir: Path, pages: list[str]) -> tuple[dict[str, dict], dict[str, dict]]:
    """:func:`check_pages` at the desktop's and at the phone's width, the two at once (each browser is a process of
    its own): (desktop, phone)."""
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(2) as pool:
        desktop, phone = (pool.submit(check_pages, html_dir, pages, w) for w in (DESKTOP, PHONE))
        return desktop.result(), phone.result()


#: a console message of the browser that is an error (an uncaught exception, a failed script, an explicit error)
_CONSOLE = re.compile(r'CONSOLE\(?:?\d*\)?\] "(.*?)", source: (\S+)')
_ERROR = re.compile(r"Uncaught|Error|Failed to load", re.I)


def console_errors(stderr: str) -> list[str]:
    """The error messages among the browser's console lines (``--enable-logging=stderr``), with their source."""
    return [f"{msg} ({src})" for msg, src in _CONSOLE.findall(stderr) if _ERROR.search(msg)]


class _Text(html.parser.HTMLParser):
    """A page's text as a reader sees it: scripts, styles and code cells' source left out."""

    SKIP = {"script", "style"}

    def __init__(self):
        super().__init__()
        self.parts, self.skipping, self.depth = [], 0, 0

    def handle_starttag(self, tag, attrs):
        self.depth += 1
        classes = dict(attrs).get("class") or ""
        if self.skipping:
            self.skipping += 1
        elif tag in self.SKIP or "cell_input" in classes.split():
            self.skipping = 1

    def handle_endtag(self, tag):
        self.depth -= 1
        if self.skipping:
            self.skipping -= 1

    def handle_data(self, data):
        if not self.skipping:
            self.parts.append(data)


def page_text(path: Path) -> str:
    """The reading text of a built page, whitespace collapsed."""
    parser = _Text()
    parser.feed(Path(path).read_text())
    return " ".join(" ".join(parser.parts).split())


def disagreements(html_dir: Path, profile: str) -> list[str]:
    """Where two pages, or a page and its record, state one number differently: for the first sample of D_k of
    each of the paper's cells, the number of sub-trajectories and every cluster's size, on the cell page and in
    the stability chapter's row of seed 0, against the cell's record (:mod:`trexbook.records`). A cell without a
    current record is left out (its page says it is missing)."""
    from trex_core import paper
    from trex_core.cache import NotComputed

    from . import profiles

    html_dir, out = Path(html_dir), []
    stability = page_text(html_dir / "book" / "stability.html")
    for env in paper.ENVS:
        for w in paper.PREFERENCES:
            try:
                rec = profiles.load_record(env, w, profile)
            except NotComputed:
                continue
            n, sizes = rec.n_segments, sorted((int(x) for x in rec.clusters.sizes), reverse=True)
            name = f"{paper.NAMES[env]} {profiles.omega(w)}"
            cell = page_text(html_dir / "book" / "cells" / f"{env}_{profiles.pref_tag(w)}.html")
            tokens = set(re.findall(r"\d+", cell))
            missing = [x for x in [n, *sizes] if str(x) not in tokens]
            if missing:
                out.append(f"{name}: the cell page does not state {missing} (its record: {n} in {sizes})")
            row = f"{name} 0 {n} {rec.clusters.k} {' / '.join(map(str, sizes))}"
            if row not in stability:
                out.append(f"{name}: the stability chapter's row of seed 0 is not {row!r} (the record's)")
    return out


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("html_dir")
    p.add_argument(
        "--pages", nargs="*", default=None, help="pages relative to html_dir (default: every book/**/*.html)"
    )
    p.add_argument(
        "--min-images", type=int, default=0, help="fail a page under book/cells/ with fewer images than this"
    )
    p.add_argument(
        "--profile",
        default=None,
        help="the book's profile: check that the numbers the pages repeat agree with each other and with its "
        "records (default: not checked)",
    )
    a = p.parse_args(argv)
    root = Path(a.html_dir)
    pages = a.pages or sorted(str(q.relative_to(root)) for q in (root / "book").rglob("*.html"))
    res, phone = check_widths(root, pages)
    for page, r in res.items():  # at a phone's width the page must not scroll sideways; the rest is the desktop's
        r[f"sideways at {PHONE} px"] = phone[page].get("sideways", "page did not load")
    titles = [r.get("title") for r in res.values()]
    failed = len(set(titles)) < len(titles)
    if failed:
        print(f"FAIL pages with the same title: {sorted({t for t in titles if titles.count(t) > 1})}")
    for page, r in res.items():
        bad = "error" in r or r["broken"] or r["external"] or r["untypeset"] or r["wide"] or r["cropped"]
        bad = bad or bool(r.get("console errors")) or r[f"sideways at {PHONE} px"] != 0
        bad = bad or r.get("browsers_showing_frames", 0) < r.get("browsers", 0)
        bad = bad or ("cells/" in page and (r["images"] < a.min_images or r["csv"] < 1))
        failed |= bool(bad)
        print(f"{'FAIL' if bad else 'ok  '} {page}: {r}")
    if a.profile:
        for problem in disagreements(root, a.profile):
            failed = True
            print(f"FAIL disagree: {problem}")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
