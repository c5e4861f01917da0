import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from trex_core.sampling import Episodes
from trex_core.segments import SegmentConfig, split


def _episodes(lengths, T):
    E = len(lengths)
    obs = np.zeros((E, T, 2), np.float32)
    obs[..., 0] = np.arange(E)[:, None]  # episode id
    obs[..., 1] = np.arange(T)  # timestep
    rew = np.ones((E, T, 2), np.float32) * (np.arange(T) < np.array(lengths)[:, None])[..., None]
    return Episodes(
        obs,
        np.zeros((E, T, 1), np.float32),
        rew,
        np.zeros((E, T), bool),
        np.array(lengths),
        np.array([0.5, 0.5], np.float32),
        np.arange(E),
        "trex/MO-HalfCheetah-v0",
    )


@settings(max_examples=60, deadline=None)
@given(
    lengths=st.lists(st.integers(1, 60), min_size=1, max_size=5),
    l=st.integers(2, 20),
    alpha=st.integers(0, 19),
)
def test_counts_coverage_and_no_crossing(lengths, l, alpha):
    if alpha >= l:
        return
    seg = split(_episodes(lengths, 60), SegmentConfig(l=l, alpha=alpha))
    stride = l - alpha
    assert len(seg) == sum(max(0, (n - l) // stride + 1) for n in lengths)
    # every sub-trajectory lies in one episode, is contiguous and ends within the episode
    assert (seg.obs[..., 0] == seg.episode[:, None]).all()
    assert (seg.obs[..., 1] == seg.start[:, None] + np.arange(l)).all()
    assert (seg.start + l <= np.array(lengths)[seg.episode]).all()
    # consecutive sub-trajectories overlap by exactly alpha
    for e in np.unique(seg.episode):
        starts = seg.start[seg.episode == e]
        assert (np.diff(starts) == stride).all() and starts[0] == 0
        # coverage: what is left uncovered is a tail shorter than the stride plus overlap
        assert lengths[e] - (starts[-1] + l) < stride


def test_rtg_is_weighted_suffix_return():
    seg = split(_episodes([30], 30), SegmentConfig(l=10, alpha=5))
    np.testing.assert_allclose(seg.rtg[0, 0], [15.0, 15.0])  # 30 steps of reward 1, weight 0.5
    np.testing.assert_allclose(seg.rtg[1, 0], [12.5, 12.5])  # from step 5
    np.testing.assert_allclose(seg.episode_return[0], [30, 30])


@pytest.mark.parametrize(
    "l,alpha,msg", [(5, 5, "l=5 <= overlap alpha=5"), (5, -1, "alpha=-1"), (100, 5, "l=100 > episode length T=60")]
)
def test_bad_settings(l, alpha, msg):
    with pytest.raises(ValueError, match=msg):
        split(_episodes([60], 60), SegmentConfig(l=l, alpha=alpha))
