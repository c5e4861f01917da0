"""Common random numbers for the proxies of one seed (CellConfig.coupling = "common", trex_core.windows.common)."""

import numpy as np
import pandas as pd
import pytest
from test_pipeline import RIGOUR, _cfg

from trex_core import pipeline, windows
from trex_core.training import Trajectories


def _data(n=12, L=6, seed=0):
    rng = np.random.default_rng(seed)
    lengths = rng.integers(3, L + 1, n)  # rows of unequal length: unequal weights
    return Trajectories(
        obs=np.arange(n)[:, None, None] * np.ones((n, L, 2)),  # obs[..., 0] is the row's index
        actions=np.zeros((n, L, 1)),
        rtg=np.zeros((n, L, 2)),
        timesteps=np.tile(np.arange(L), (n, 1)),
        preference=np.full((n, 2), 0.5),
        lengths=lengths,
        returns=np.zeros((n, 2)),
    )


def _rows(data, keep, step, W=3, batch=64, seed=7):
    s, *_ = windows.common(data, W, seed, step, batch, keep)
    return s[:, 0, 0].numpy().astype(int), s[:, :, 0]


def test_every_kept_window_of_pi_k_sits_in_the_same_place_for_pi_c():
    data = _data()
    every, keep = np.ones(12, bool), np.arange(12) % 3 != 0
    for step in range(5):
        rk, wk = _rows(data, every, step)
        rc, wc = _rows(data, keep, step)
        assert keep[rc].all()  # π_c sees its own rows only
        shared = keep[rk]
        assert np.array_equal(rc[shared], rk[shared]) and np.array_equal(wc[shared], wk[shared])
        assert 0.5 < shared.mean() < 0.85  # about two thirds of the batch is common (a third of the rows removed)
    assert not np.array_equal(_rows(data, every, 0)[0], _rows(data, every, 1)[0])  # each step its own draw


def test_a_removal_trains_on_its_own_data_as_if_alone():
    """Rejection from the common stream leaves each proxy's windows distributed as drawing from its rows alone
    (row r with probability ∝ its number of windows, L_r - W + 1): a chi-square test over 400 steps of 64."""
    from scipy import stats

    data, W = _data(), 3
    keep = np.arange(12) % 3 != 0
    counts = np.bincount(np.concatenate([_rows(data, keep, t, W)[0] for t in range(400)]), minlength=12)[keep]
    weights = (data.lengths - W + 1)[keep].astype(float)
    assert stats.chisquare(counts, counts.sum() * weights / weights.sum()).pvalue > 0.001


def test_nothing_to_keep_is_named():
    data = _data()
    data.lengths[:] = 2
    with pytest.raises(ValueError, match="no kept row is at least 3 steps long"):
        windows.common(data, 3, 0, 0, 8, np.ones(12, bool))


@pytest.mark.slow
def test_a_coupled_cell_keeps_its_own_proxies_beside_the_independent_ones(tmp_path, tiny_expert):
    independent = pipeline.run_cell(_cfg(tmp_path, tiny_expert, **RIGOUR), progress=False)
    common = pipeline.run_cell(_cfg(tmp_path, tiny_expert, coupling="common", **RIGOUR), progress=False)
    root = common.directory
    assert (root / "policies-common" / "c0.s0.pt").exists() and (root / "policies" / "c0.s0.pt").exists()
    assert (root / "attribution" / "table-common.csv").exists() and (root / "attribution" / "table.csv").exists()
    # the same D_k and clusters, other proxies: the expert's row agrees, π_k's returns do not
    pd.testing.assert_frame_equal(independent.table.iloc[:1], common.table.iloc[:1])
    assert not np.array_equal(independent.returns["original.s0"].mean, common.returns["original.s0"].mean)
    assert "policies-common" in common.timings and "policies" not in common.timings
    from trex_core import agreement

    spent = agreement.training_seconds(root)
    assert spent["common"] > 0 and spent["retrain"] > 0  # each design's proxies from its own stage
    # a rerun trains nothing
    stamps = {p: p.stat().st_mtime_ns for p in (root / "policies-common").glob("*.pt")}
    pipeline.run_cell(_cfg(tmp_path, tiny_expert, coupling="common", **RIGOUR), progress=False)
    assert {p: p.stat().st_mtime_ns for p in (root / "policies-common").glob("*.pt")} == stamps


def test_coupling_is_for_retrained_proxies():
    with pytest.raises(ValueError, match="coupling='common' with proxy_method='warm-start'"):
        pipeline.CellConfig(coupling="common", proxy_method="warm-start").validate()


def test_the_coupled_stage_stales_no_independent_record():
    from trex_core import cache
    from trexbook import records

    indep = pipeline.CellConfig()
    common = pipeline.CellConfig(coupling="common")
    assert "policies-common" in cache.VERSIONS and "policies-common" not in cache.versions()
    assert records.key(indep) == records.key(pipeline.CellConfig()) != records.key(common)
    assert records.label(common) == "retrain-common-N3-R3" and records.label(indep) == "retrain-N3-R3"
