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


def test_resample_against_the_books_clusters(tmp_path, tiny_expert):
    """With the record's clustering as seed 0, seed 0's row is that clustering's (not seed 0 sampled again), and
    the other seeds are assigned to its centroids."""
    from dataclasses import replace

    from test_pipeline import _cfg

    from trex_core.pipeline import run_cell

    cfg = _cfg(tmp_path, tiny_expert)
    book = run_cell(replace(cfg, seed=0), progress=False, until="clustering")
    shifted = replace(book.clusters, centroids=book.clusters.centroids + 100.0)  # another seed-0 clustering
    t = stability.resample(cfg, seeds=(1,), reference=(shifted, 999))
    assert t.loc[0, "sub-trajectories"] == 999 and t.loc[0, "ARI vs seed 0"] == 1.0
    plain = stability.resample(cfg, seeds=(1,))
    one = run_cell(replace(cfg, seed=1), progress=False, until="clustering")
    expected = stability.adjusted_rand_score(stability.assign(one.embeddings.vectors, shifted), one.clusters.labels)
    assert t.loc[1, "ARI vs seed 0"] == pytest.approx(expected)
    assert t.loc[1, "sizes"] == plain.loc[1, "sizes"]


@pytest.mark.slow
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
    assert v["top by RAS persists"] == stability.top_persists(a, b, by="RAS")
    assert 0 <= v["verdicts persist"] <= v["verdicts compared"]
    assert stability.objective_verdicts_persist(a, a) == (_pairs(a), _pairs(a))


def _pairs(cell) -> int:
    """(cluster, objective) pairs of a cell's trained removals."""
    comp = cell.table[cell.table.policy.str.match(r"c\d+$") & cell.table.dR.notna()]
    return len(comp) * sum(c.startswith("dR") and c.endswith(" verdict") for c in comp.columns)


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


def test_the_stability_figure_has_a_row_per_cell_and_marks_whether_the_top_cluster_persists():
    import matplotlib

    matplotlib.use("Agg")
    import pandas as pd

    from trex_core import plots

    resampled = pd.DataFrame(
        {
            "env": ["MO-Ant"] * 3 + ["MO-Swimmer"] * 3,
            "preference": ["(0.5, 0.5)"] * 3 + ["(0.25, 0.75)"] * 3,
            "seed": [0, 3, 4] * 2,
            "k": [3, 3, 4, 2, 2, 2],
            "ARI vs seed 0": [1.0, 0.8, 0.4, 1.0, 0.9, 0.95],
        }
    )
    verdicts = pd.DataFrame(
        {
            "env": ["MO-Ant", "MO-Ant", "MO-Swimmer"],
            "preference": ["0.5, 0.5", "0.5, 0.5", "0.25, 0.75"],
            "seed": [1, 2, 1],
            "top cluster persists": [True, False, True],
            "verdicts persist": [4, 2, 3],
            "verdicts compared": [6, 6, 4],
        }
    )
    fig = plots.stability(resampled, verdicts)
    left, right = fig.axes
    assert [t.get_text() for t in left.get_yticklabels()] == ["MO-Ant (0.5, 0.5)", "MO-Swimmer (0.25, 0.75)"]
    assert sorted(round(line.get_xdata()[0], 2) for line in left.lines) == [0.4, 0.8, 0.9, 0.95]  # seed 0 left out
    marks = [
        (round(line.get_xdata()[0], 3), line.get_markerfacecolor()) for line in right.lines if len(line.get_xdata())
    ]
    assert sorted(x for x, _ in marks) == [0.333, 0.667, 0.75]
    assert [face for x, face in marks if x == 0.333] == ["none"]  # the top cluster did not persist: hollow
    assert len(plots.stability(resampled).axes) == 1  # the clusters alone
