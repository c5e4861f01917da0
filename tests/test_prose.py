"""The text check of the book's reading text (trexbook.prose): what it reads, and that it finds each pattern."""

import pytest

from trexbook import prose

PAGE = """<html><body><nav>trex_core.sidebar</nav><main><article>
<p>The change <span class="math notranslate nohighlight">\\(\\Delta R^i\\)</span> is read here.</p>
<div class="cell docutils container"><div class="cell_input"><pre>from trex_core import plots; D_k</pre></div>
<div class="cell_output"><pre>retrain-N3-R3</pre></div></div>
<p>A command: <code>trex pla --env halfcheetah</code>.</p>
{extra}
</article></main><footer>notebooks/pla.ipynb</footer></body></html>"""


def test_the_reading_text_leaves_out_code_math_and_the_frame():
    text = prose.reading_text(PAGE.format(extra=""))
    assert text == "The change is read here. A command: ."
    assert prose.problems(PAGE.format(extra="")) == []


@pytest.mark.parametrize(
    ("extra", "what"),
    [
        ("<p>computed by trex_core.statistics.compare</p>", "a module path"),
        ("<p>This page is one execution of notebooks/pla.ipynb.</p>", "a file of the repository"),
        ("<p>under the profile full</p>", "the profile's name"),
        ("<p>the record retrain-N3-R3 holds it</p>", "a record's label"),
        ("<p>halfcheetah 0.75;0.25 c0</p>", "a preference as a table key"),
        ("<p>removing c lowers R^1</p>", "a raw superscript or subscript"),
        ("<p>trained on D_k alone</p>", "a raw superscript or subscript"),
        ("<p>π_k and each π_c</p>", "a raw superscript or subscript"),
    ],
)
def test_each_pattern_is_found_in_reading_text(extra, what):
    found = prose.problems(PAGE.format(extra=extra))
    assert found and all(f.startswith(what) for f in found), found


def test_the_machinerys_pages_are_exempt(tmp_path):
    (tmp_path / "book").mkdir()
    for name in ("intro.html", "reproduce.html"):
        (tmp_path / "book" / name).write_text(PAGE.format(extra="<p>runs/full/halfcheetah</p>"))
    found = prose.check(tmp_path)
    assert set(found) == {"book/intro.html"} and found["book/intro.html"]
