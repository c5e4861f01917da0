import numpy as np
import pytest

from trex_core import pipeline, stability
from trex_core.clustering import Clusters


def _clusters(centroids, labels):
    c = np.asarray(centroids, np.float32)
    k = len(c)
    return Clusters(
        np.asarray(labels),
        c,
        np.array([k]),
        np.array([0.5]),
        np.arange(k),
        np.zeros((len(labels), 2)),
        np.zeros((k, 2)),
    )


def test_match_is_one_to_one_on_centroid_distance():
    ref = _clusters([[0, 0], [10, 0], [0, 10]], [0, 1, 2])
    other = _clusters([[0, 9], [1, 0], [11, 1]], [0, 1, 2])
    assert stability.match(ref, other) == {0: 2, 1: 0, 2: 1}
    fewer = _clusters([[9, 0], [0, 1]], [0, 1])
    assert stability.match(ref, fewer) == {0: 1, 1: 0}


def test_assign_to_nearest_centroid():
    ref = _clusters([[0, 0], [10, 0]], [0, 1])
    np.testing.assert_array_equal(stability.assign(np.array([[1, 1], [9, -1], [6, 0]]), ref), [0, 1, 1])


def test_resample_reports_every_seed(tmp_path, tiny_expert):
    from test_pipeline import _cfg

    cfg = _cfg(tmp_path, tiny_expert)
    t = stability.resample(cfg, seeds=(1, 2))
    assert list(t.seed) == [0, 1, 2] and t["ARI vs seed 0"].iloc[0] == pytest.approx(1.0)
    assert t["ARI vs seed 0"].between(-1, 1).all() and (t.k >= 2).all()
    assert not (cfg.directory.parent / "seed1" / "policies").exists()  # sampling and clustering only
    with pytest.raises(ValueError, match="must not contain 0"):
        stability.resample(cfg, seeds=(0, 1))


def test_compare_matches_two_attributions(tmp_path, tiny_expert):
    from dataclasses import replace

    from test_pipeline import _cfg

    cfg = _cfg(tmp_path, tiny_expert)
    a, b = pipeline.run_cell(cfg, progress=False), pipeline.run_cell(replace(cfg, seed=1), progress=False)
    t = stability.compare(a, b)
    assert len(t) == min(a.clusters.k, b.clusters.k) and {"dR", "dR (seed 0)", "beyond control"} <= set(t.columns)
    v = stability.verdict(a, b)
    assert v["of"] == b.table.policy.str.match(r"c\d+$").sum() - len(b.skipped)
    assert 0 <= v["clusters beyond control"] <= v["of"] and v["top cluster persists"] == stability.top_persists(a, b)


def test_summary_per_cell():
    import pandas as pd

    rows = pd.DataFrame(
        {
            "env": ["a"] * 3,
            "preference": ["p"] * 3,
            "k": [3, 3, 4],
            "largest share": [0.5, 0.6, 0.7],
            "ARI vs seed 0": [1.0, 0.8, 0.4],
        }
    )
    s = stability.summary(rows).iloc[0]
    assert s.k == "3, 3, 4" and s.k_same_as_seed0 == "1 of 2" and s.largest_share == "50%-70%"
    assert s.ARI_min == 0.4 and s.ARI_median == pytest.approx(0.6)


def test_claims_persist_reads_only_the_claims_of_the_cell():
    from test_report import _interval_results

    seed0 = _interval_results(effect=20, control_effect=0)
    other = _interval_results(effect=0, control_effect=0)[("halfcheetah", "0.5;0.5")]
    p = stability.claims_persist(seed0, ("halfcheetah", "0.5;0.5"), other, n_episodes=10)
    assert len(p) == 1 and p["claim"][0].startswith("HalfCheetah at (0.5,0.5)")
    assert (p["seed 0"][0], p["other seed"][0], bool(p["persists"][0])) == ("reproduced", "not reproduced", False)
    same = stability.claims_persist(seed0, ("ant", "0.5;0.5"), seed0[("ant", "0.5;0.5")], n_episodes=10)
    assert len(same) == 1 and same["claim"][0].startswith("Ant") and same["persists"].all()
    with pytest.raises(ValueError, match="hopper"):
        stability.claims_persist(seed0, ("hopper", "0.5;0.5"), other, n_episodes=10)


def test_resample_sentence_counts_k_and_ari():
    import pandas as pd

    rows = pd.DataFrame(
        {
            "env": ["a"] * 3 + ["b"] * 3,
            "preference": ["p"] * 6,
            "seed": [0, 1, 2] * 2,
            "k": [3, 3, 4, 5, 4, 4],
            "ARI vs seed 0": [1.0, 0.8, 0.4, 1.0, 0.9, 0.3],
        }
    )
    text = stability.resample_sentence(rows)
    assert "Over 4 re-samplings (2 cells, 2 seeds each)" in text and "k again 1 times" in text
    assert "median 0.60 (range 0.30 to 0.90; lowest: b p, seed 2)" in text


def test_attribution_sentence_names_what_changes():
    import pandas as pd

    verdicts = pd.DataFrame({"env": ["A", "A", "B"], "seed": [1, 2, 1], "top cluster persists": [True, False, True]})
    persist = pd.DataFrame(
        {
            "env": ["A", "B"],
            "seed": [1, 1],
            "claim": ["x holds", "y holds"],
            "seed 0": ["reproduced", "not reproduced"],
            "other seed": ["reproduced", "reproduced"],
            "persists": [True, False],
        }
    )
    text = stability.attribution_sentence(verdicts, persist)
    assert "in 2 of 3 repeated attributions (not in A seed 2)" in text
    assert "persist in 1 of 2 (claim, seed) pairs; they change for B seed 1, “y holds”" in text
    assert "(not reproduced at seed 0, reproduced with this seed)" in text
    assert "change for" not in stability.attribution_sentence(verdicts, persist[persist.persists])
