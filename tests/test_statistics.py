"""The intervals' coverage on synthetic data with a known answer, and the control rule."""

import numpy as np
import pytest

from trex_core import statistics


def _policy(rng, mu, seeds=3, episodes=10, seed_sd=(30.0, 20.0), episode_sd=(15.0, 10.0), rho=-0.5):
    cov = np.array([[seed_sd[0] ** 2, rho * seed_sd[0] * seed_sd[1]], [rho * seed_sd[0] * seed_sd[1], seed_sd[1] ** 2]])
    centres = rng.multivariate_normal(mu, cov, size=seeds)
    return [c + rng.standard_normal((episodes, 2)) * episode_sd for c in centres]


@pytest.mark.parametrize("seeds", [3, 5])
def test_interval_of_a_mean_covers_95_percent(seeds):
    rng = np.random.default_rng(0)
    mu = np.array([1000.0, 800.0])
    hits, n = 0, 2000
    for _ in range(n):
        est = statistics.estimate(_policy(rng, mu, seeds=seeds))
        lo, hi = statistics.interval(statistics.draws(est, rng, 1000)[:, 0])
        hits += lo <= mu[0] <= hi
    assert 0.93 <= hits / n <= 0.97


def test_intervals_of_delta_r_its_norm_and_ras_cover_95_percent():
    rng = np.random.default_rng(1)
    mu_k, mu_c = np.array([1000.0, 800.0]), np.array([900.0, 850.0])
    true = (mu_k - mu_c) / np.abs(mu_k)
    norm, shift = np.linalg.norm(true), abs(0.5 * true[0] - 0.5 * true[1])
    hits, n = np.zeros(4), 2000
    for _ in range(n):
        k, c = statistics.estimate(_policy(rng, mu_k)), statistics.estimate(_policy(rng, mu_c))
        iv = statistics.attribution_intervals([0.5, 0.5], k, c, np.random.default_rng(rng.integers(1 << 30)))
        hits += [
            iv["dR1"][0] <= true[0] <= iv["dR1"][1],
            iv["dR2"][0] <= true[1] <= iv["dR2"][1],
            iv["dR"][0] <= norm <= iv["dR"][1],
            iv["RAS"][0] <= shift <= iv["RAS"][1],
        ]
    assert ((0.93 <= hits / n) & (hits / n <= 0.975)).all(), hits / n


def test_one_seed_uses_the_episodes_spread():
    rng = np.random.default_rng(2)
    episodes = rng.standard_normal((10, 2)) * 5 + 100
    est = statistics.estimate([episodes])
    assert est.seeds == 1 and est.dof == 9
    np.testing.assert_allclose(np.sqrt(np.diag(est.cov)), episodes.std(0, ddof=1) / np.sqrt(10))


def test_estimate_names_bad_input():
    with pytest.raises(ValueError, match="one \\(episodes, n_obj\\) array per seed"):
        statistics.estimate([np.ones(3)])


def test_control_rule():
    row = {"dR lo": 0.06, "RAS lo": 0.01, "dR1 lo": 0.02, "dR1 hi": 0.05, "dR2 lo": -0.04, "dR2 hi": -0.01}
    controls = [
        {"dR": d, "RAS": r, "dR1": a, "dR2": b} for d, r, a, b in [(0.02, 0.02, 0.01, 0.0), (0.05, 0.03, 0.0, 0.01)]
    ]
    out = statistics.control(row, controls, 2)
    assert out["beyond control"] and not out["RAS beyond control"]
    assert out["dR1 beyond control"] and out["dR2 beyond control"]  # above the controls / below them
    assert out["dR control"] == pytest.approx(0.035)
    assert statistics.control(row, [], 2)["beyond control"] is None


def test_two_seeds_use_the_seed_means_and_one_episode_has_no_spread():
    a, b = np.array([[10.0, 1.0], [12.0, 3.0]]), np.array([[20.0, 2.0], [22.0, 4.0]])
    est = statistics.estimate([a, b])
    assert est.seeds == 2 and est.dof == 1
    np.testing.assert_allclose(est.mean, [16.0, 2.5])
    np.testing.assert_allclose(est.cov, np.cov(np.stack([a.mean(0), b.mean(0)]).T) / 2)
    one = statistics.estimate([np.array([[5.0, 6.0]])])
    np.testing.assert_array_equal(one.mean, [5.0, 6.0])
    assert one.seeds == 1 and one.dof == 1 and (one.cov == 0).all()


def test_welch_dof():
    a = statistics.Estimate(np.zeros(1), np.array([[4.0]]), 2, 3)
    b = statistics.Estimate(np.zeros(1), np.array([[1.0]]), 4, 5)
    assert statistics.welch_dof(a, b) == pytest.approx(25 / (16 / 2 + 1 / 4))
    zero = statistics.Estimate(np.zeros(1), np.zeros((1, 1)), 2, 3)
    assert statistics.welch_dof(zero, zero) == 4.0


def test_control_columns_and_the_ras_rule():
    row = {"dR lo": 0.01, "RAS lo": 0.05, "dR1 lo": -0.09, "dR1 hi": -0.05, "dR2 lo": 0.0, "dR2 hi": 0.0}
    controls = [{"dR": 0.02, "RAS": 0.04, "dR1": -0.05, "dR2": 0.0}, {"dR": 0.03, "RAS": 0.01, "dR1": 0.01, "dR2": 0.0}]
    out = statistics.control(row, controls, 2)
    assert not out["beyond control"] and out["RAS beyond control"]
    assert not out["dR1 beyond control"]  # its interval touches the controls' smallest ΔR^1
    assert not out["dR2 beyond control"]  # equal to the controls is not beyond them
    assert out["dR1 control"] == pytest.approx(-0.02) and out["RAS control"] == pytest.approx(0.025)
    assert set(statistics.control(row, [], 2)) == {"dR control", "RAS control", "beyond control"}
