"""How the book shows a table (trexbook.styles): notation typeset, bold where it should be."""

import re

import pandas as pd
import pytest
from test_present import _table

from trexbook import styles


def test_bold_max_marks_the_largest_per_preference():
    t = pd.concat([_table("0.5;0.5", {"expert": (1, 1), "original": (10, 10), "c0": (5, 10), "c1": (9, 10)})])
    html = styles.bold_max(t).to_html()
    # c0 (row 2) has the largest dR and RAS: both of its cells, and nothing else, are bold
    assert re.search(r"#T_\w+_row2_col\d+, #T_\w+_row2_col\d+ \{\s*font-weight: bold", html)
    assert html.count("font-weight: bold") == 1


@pytest.mark.parametrize(
    ("plain", "shown"),
    [
        ("R^1", "R<sup>1</sup>"),
        ("ΔR^i (speed)", "ΔR<sup>i</sup> (speed)"),
        ("D_k mean gap %", "D<sub>k</sub> mean gap %"),
        ("π_k w·R", "π<sub>k</sub> w·R"),
        ("rank correlation of w_i and R^i", "rank correlation of w<sub>i</sub> and R<sup>i</sup>"),
        ("0.25;0.75", "(0.25, 0.75)"),
        ("0.333333;0.333333;0.333333", "(1/3, 1/3, 1/3)"),
        # what is not notation stays as it is: a file's name, a column of our tables, a number
        ("halfcheetah_0.5-0.5", "halfcheetah_0.5-0.5"),
        ("dR1 printed", "dR1 printed"),
        ("behaviour_steps", "behaviour_steps"),
        (0.25, 0.25),
    ],
)
def test_typeset_writes_notation_as_a_reader_reads_it(plain, shown):
    assert styles.typeset(plain) == shown


def test_a_compact_table_typesets_its_labels_and_text_but_not_its_numbers():
    df = pd.DataFrame({"preference": ["0.5;0.5", None], "π_k w·R": [1.23456, 2.0], "note": ["R^2 falls", 0.5]})
    html = styles.compact(df, 1).to_html()
    assert "π<sub>k</sub> w·R" in html and "(0.5, 0.5)" in html and "R<sup>2</sup> falls" in html
    assert ">1.2<" in html and ">0.5<" in html and "1.23456" not in html and "nan" not in html.lower()
    assert "0.5;0.5" not in html and "π_k" not in html
