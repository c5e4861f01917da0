"""Page 1's answer in words (trexbook.answer): every number it states is the tables' own."""

from types import SimpleNamespace

import pandas as pd

from trexbook import answer


def _cell(rows):
    """A record as page 1 reads it: its table (π_k's size, and per cluster its verdicts and ΔR^i with interval)."""
    base = [{"policy": "expert", "size": None}, {"policy": "original", "size": 100.0}]
    return SimpleNamespace(table=pd.DataFrame(base + rows))


def _row(c, size, v1, d1, v2, d2):
    return {
        "policy": c,
        "size": size,
        **{"dR1 verdict": v1, "dR1": d1, "dR1 lo": d1 - 0.05, "dR1 hi": d1 + 0.05},
        **{"dR2 verdict": v2, "dR2": d2, "dR2 lo": d2 - 0.05, "dR2 hi": d2 + 0.05},
    }


CELLS = {
    ("halfcheetah", "0.5;0.5"): _cell(
        [_row("c0", 60.0, "down", 0.2, "up", -0.1), _row("c1", 40.0, "no effect", 0.0, "undetermined", 0.03)]
    ),
    ("ant", "0.5;0.5"): _cell([_row("c0", 70.0, "like random removal", 0.1, "no effect", 0.01)]),
}


def test_pairs_are_one_row_per_cluster_and_objective_named_by_the_body():
    p = answer.pairs(CELLS)
    assert len(p) == 6
    assert set(p[p.env == "halfcheetah"].objective) == {"speed", "energy"}
    assert set(p[p.env == "ant"].objective) == {"x-velocity", "y-velocity"}
    assert p[(p.env == "halfcheetah") & (p.cluster == "c0")].share.iloc[0] == 0.6


def test_a_move_reads_its_direction_and_its_interval_in_order():
    p = answer.pairs(CELLS)
    c0 = p[(p.env == "halfcheetah") & (p.cluster == "c0")].set_index("objective", drop=False)
    assert answer._move(c0.loc["speed"]) == "lowers speed by 20% (15% to 25%)"
    # a rise: ΔR^i < 0, its interval read as a rise, low to high
    assert answer._move(c0.loc["energy"]) == "raises energy by 10% (5.0% to 15%)"


def test_the_result_counts_what_the_tables_decide():
    claims = pd.DataFrame([{"claim": "A claim.", "verdict": "not reproduced", "samples": "0 of 2"}])
    audit = pd.DataFrame({"env": ["MO-HalfCheetah"] * 3, "RAS matches": ["unweighted |ΔR1-ΔR2|", "formula", "none"]})
    text = answer.result({0: CELLS, 1: CELLS}, claims, audit, pd.Series([0.1, 0.2, 0.3]))
    assert "2 of the 6 (cluster, objective) pairs of the paper's 2 cells move" in text
    assert "removing cluster c0 (60% of $D_k$) lowers speed by 20% (15% to 25%) and raises energy by 10%" in text
    assert "Over the 2 samples of $D_k$, 4 of 12 pairs move, 4 of them removals of more than half" in text
    assert "67% of all pairs are decided" in text  # down, up and two no effects: 4 of 6 per sample
    assert "A claim. **Not reproduced** (0 of 2)." in text
    assert "about 0.20 of" in text and "(0.10 to 0.30)" in text
    assert "in 1 of 3 rows" in text


def test_a_sample_where_nothing_moves_says_so():
    still = {("ant", "0.5;0.5"): CELLS[("ant", "0.5;0.5")]}
    claims = pd.DataFrame(columns=["claim", "verdict", "samples"])
    audit = pd.DataFrame({"env": ["MO-HalfCheetah"], "RAS matches": ["formula"]})
    text = answer.result({0: still}, claims, audit, pd.Series(dtype=float))
    assert "0 of the 2 (cluster, objective) pairs" in text and "; none does." in text
    assert "detectable" not in text


def test_the_legend_defines_every_claim_verdict():
    from trexbook import claims

    legend = answer.legend()
    for v in ("reproduced", "not reproduced", "unstable", "inconclusive"):
        assert f"*{v}*" in legend
    assert set(answer.VERDICTS) >= {
        claims.over_samples(v)[0]
        for v in (["reproduced"], ["not reproduced"], ["reproduced", "not reproduced"], ["inconclusive"])
    }


def test_a_cells_answer_is_a_sentence_per_cluster_with_its_name_and_verdicts():
    text = answer.cell_answer(CELLS[("halfcheetah", "0.5;0.5")].table, "halfcheetah", ["fast", "the start-up"])
    lines = text.splitlines()
    assert len(lines) == 2
    assert lines[0].startswith("* **c0**, fast, 60% of $D_k$: removing it lowers speed by 20% (15% to 25%)")
    assert "raises energy by 10%" in lines[0]
    assert lines[1] == (
        "* **c1**, the start-up, 40% of $D_k$: removing it leaves speed unchanged (*no effect*); lowers energy by "
        "3.0%, too uncertain to call (*undetermined*)."
    )


def test_a_cell_warns_where_pi_k_is_far_from_the_expert_or_episodes_end_early():
    import numpy as np

    assert answer.cell_warnings(0.05, 0.104, np.full(25, 500), 500, "halfcheetah") == ""
    far = answer.cell_warnings(-0.24, 0.104, np.full(25, 500), 500, "halfcheetah")
    assert ":class: warning" in far and "24% from the expert" in far and "10.4%" in far
    early = answer.cell_warnings(0.0, 0.104, np.array([500] * 20 + [120] * 5), 500, "halfcheetah")
    assert "5 of 25 episodes of $D_k$ end before" in early and "flipped" in early
    one = answer.cell_warnings(0.0, 0.104, np.array([500] * 24 + [120]), 500, "halfcheetah")
    assert "1 of 25 episodes of $D_k$ ends before" in one


def test_the_caveat_compares_each_expert_with_the_papers_at_the_same_preference():
    from trex_core import paper

    t = paper.table("halfcheetah").set_index(["preference", "policy"])
    cells = {}
    for pref, factor in (("0.75;0.25", 2.0), ("0.25;0.75", 1.0)):  # not in the paper's order
        e = t.loc[(pref, "expert")]
        cells[("halfcheetah", pref)] = SimpleNamespace(
            table=pd.DataFrame([{"policy": "expert", "R1": e.R1 * factor, "R2": e.R2}])
        )
    text = answer.caveat(cells)
    assert ":class: warning" in text and "**HalfCheetah**" in text
    assert "each return 100% to 200% of the paper's" in text
