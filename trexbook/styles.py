"""How the book shows a table: no index, notation typeset, cells that do not wrap, bold where a finding is (beyond
the size-matched controls, or the paper's largest), ours beside the paper's. The sentences computed from the tables
are :mod:`trexbook.present`'s."""

from __future__ import annotations

import re

import pandas as pd


def bold_max(df: pd.DataFrame, cols=("dR", "RAS")):
    """A Styler with the largest ΔR(c) and RAS(c) of each preference in bold (as in the paper)."""

    def per_pref(col):
        styles = pd.Series("", index=df.index)
        groups = df.groupby("preference").groups.values() if "preference" in df else [df.index]
        for idx in groups:
            vals = df.loc[idx, col.name]
            if vals.notna().any():
                styles[vals.idxmax()] = "font-weight: bold"
        return styles

    return readable(df.style.apply(per_pref, subset=list(cols)).format(precision=3, na_rep="").hide(axis="index"))


#: a wide table's cells: they do not wrap, in a smaller type (at the book's, 0.7rem, its columns pass 1400 px)
COMPACT = [{"selector": "td, th", "props": "white-space: nowrap; font-size: 0.8em; padding: 2px 5px"}]
#: a narrow table's cells: they do not wrap, in the book's type
NARROW = [{"selector": "td, th", "props": "white-space: nowrap; padding: 2px 5px"}]


def side_by_side(parts: dict) -> str:
    """Tables (Stylers) side by side under their titles, each in its own column: one row on a wide page, stacked on
    a narrow one (Tables 1-3: ours beside the paper's)."""
    boxes = "".join(
        f'<div style="flex: 0 1 auto; min-width: 0"><p><b>{title}</b></p>{styler.to_html()}</div>'
        for title, styler in parts.items()
    )
    return f'<div style="display: flex; flex-wrap: wrap; gap: 0.5rem 2rem; align-items: flex-start">{boxes}</div>'


#: plain notation in a table: a one-letter symbol with a superscript (R^1, R^i) or a subscript (D_k, π_c, w_i)
_SUP = re.compile(r"(?<![A-Za-z])([A-Za-zΔπ]|ΔR)\^(\d|[ijk])\b")
_SUB = re.compile(r"(?<![A-Za-z])([A-Za-zπ])_(\d|[a-z])(?![A-Za-z0-9_])")
#: a preference as the records key it ("0.25;0.75", the hopper's "0.333333;0.333333;0.333333")
_PREFERENCE = re.compile(r"^[01](?:\.\d+)?(?:;[01](?:\.\d+)?)+$")


def typeset(text):
    """A table's label or cell as a reader reads it: R^1 and ΔR^i with their superscripts, D_k, π_c and w_i with
    their subscripts (as HTML: Unicode has no subscript c, and the book's MathJax does not read tables), and a
    preference keyed "0.25;0.75" written (0.25, 0.75). Anything else, numbers included, is returned as it is."""
    if not isinstance(text, str):
        return text
    if _PREFERENCE.match(text):
        from .profiles import omega

        return omega(float(x) for x in text.split(";"))
    return _SUB.sub(r"\1<sub>\2</sub>", _SUP.sub(r"\1<sup>\2</sup>", text))


def readable(styler, precision: int = 3):
    """A Styler with its column labels and its text cells typeset (:func:`typeset`); numbers keep their format (a
    number in a column of text at ``precision``), missing values are blank."""

    def cell(v):
        return f"{v:.{precision}f}" if isinstance(v, float) else typeset(v)

    text = [c for c in styler.data.columns if styler.data[c].map(lambda v: isinstance(v, str)).any()]
    styler = styler.format_index(typeset, axis=1)
    return styler.format(cell, subset=text, na_rep="") if text else styler


def compact(df: pd.DataFrame, precision: int = 3, wide: bool = True):
    """A Styler of a table for the book: no index, labels and text typeset (:func:`typeset`), cells that do not
    wrap, in a smaller font where the table is ``wide``."""
    styler = df.style.format(precision=precision, na_rep="").hide(axis="index")
    return readable(styler, precision).set_table_styles(COMPACT if wide else NARROW)


def bold_beyond_control(display: pd.DataFrame, table: pd.DataFrame, wide: bool = True):
    """A Styler of :func:`interval_table` with ΔR(c) in bold where the cluster is beyond control (RAS likewise);
    tables without the control fall back to the paper's rule (the largest in bold). ``wide=False`` (the verdict
    table) keeps the book's type size."""
    if "beyond control" not in table:
        return bold_max(table)

    def col_style(col):
        flag = {"dR": "beyond control", "RAS": "RAS beyond control"}[col.name]
        return ["font-weight: bold" if table.loc[i, flag] is True else "" for i in col.index]

    styler = display.style.apply(col_style, subset=[c for c in ("dR", "RAS") if c in display]).hide(axis="index")
    return readable(styler).set_table_styles(COMPACT if wide else NARROW)
