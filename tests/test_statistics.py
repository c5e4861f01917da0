"""The intervals' coverage on synthetic data with a known answer, and the control rule."""

import numpy as np
import pytest

from trex_core import attribution, statistics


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


def _row(dR, lo, hi, norm_lo=0.5, ras_lo=0.5):
    """One cluster's row: ΔR^i with its interval; the norms' lower ends."""
    row = {"dR lo": norm_lo, "RAS lo": ras_lo}
    for i, (d, a, b) in enumerate(zip(dR, lo, hi), 1):
        row |= {f"dR{i}": d, f"dR{i} lo": a, f"dR{i} hi": b}
    return row


def _controls(dR1, dR2):
    return [{"dR": 0.05, "RAS": 0.02, "dR1": a, "dR2": b} for a, b in zip(dR1, dR2)]


def test_control_rule():
    """R^1 falls well beyond the controls; R^2 moves no more than the controls do."""
    row = _row([0.30, -0.01], [0.25, -0.05], [0.35, 0.03])
    out = statistics.control(row, _controls([0.01, -0.02, 0.02], [0.01, -0.01, 0.0]), 2, [[0.29, 0.0], [0.31, -0.02]])
    assert out["dR1 beyond control"] and out["dR1 verdict"] == "down" and out["dR1 control"] == pytest.approx(1 / 300)
    assert not out["dR2 beyond control"] and out["dR2 verdict"] in ("no effect", "undetermined")
    assert out["beyond control"] and out["RAS beyond control"]  # an objective moves: the norms may be flagged
    assert [out[f"dR1 control{r}"] for r in range(3)] == [0.01, -0.02, 0.02]
    assert statistics.control(row, [], 2)["beyond control"] is None


def test_the_norms_are_never_flagged_without_an_objective_that_moves():
    """ΔR(c) and RAS above every control but no ΔR^i beyond it: nothing is flagged (the norms cannot be 0)."""
    row = _row([0.04, 0.03], [-0.05, -0.04], [0.13, 0.10], norm_lo=0.2, ras_lo=0.2)
    out = statistics.control(row, _controls([0.0, 0.05, -0.03], [0.02, -0.04, 0.0]), 2, [[0.1, 0.0], [-0.02, 0.06]])
    assert out["dR1 verdict"] == out["dR2 verdict"] == "undetermined"
    assert not out["beyond control"] and not out["RAS beyond control"]


@pytest.mark.parametrize(
    ("x", "y", "interval", "expected"),
    [
        ([0.30, 0.32, 0.31], [0.0, 0.01, -0.01], (0.2, 0.4), "down"),  # R^i falls when the cluster is removed
        ([-0.30, -0.32, -0.31], [0.0, 0.01, -0.01], (-0.4, -0.2), "up"),
        ([0.002, -0.001, 0.0], [0.001, 0.0, -0.002, 0.001, 0.0], (-0.01, 0.01), "no effect"),  # equivalent to 0
        ([0.05, 0.0, 0.1], [0.0, 0.2, -0.2], (-0.1, 0.2), "undetermined"),  # noisy controls: neither
        ([0.30, 0.32, 0.31], [0.0, 0.01, -0.01], (-0.1, 0.7), "undetermined"),  # beyond control, interval has 0
    ],
)
def test_a_verdict_for_each_case(x, y, interval, expected):
    cmp = statistics.compare(np.array(x), np.array(y))
    excludes = interval[0] > 0 or interval[1] < 0
    assert statistics.verdict(excludes, cmp["beyond control"], cmp["no effect"], float(np.mean(x))) == expected


def _null(rng, n, r, sigma, tau, effect=0.0):
    """π_c's N seeds (one removal, shared) and R controls (each its own removal and seed), relative to π_k."""
    x = 0.1 + effect + rng.normal(0, tau) + rng.normal(0, sigma, n)
    y = 0.1 + rng.normal(0, tau, r) + rng.normal(0, sigma, r)
    return x, y


@pytest.mark.parametrize("tau_over_sigma", [0.0, 1.0, 3.0])
def test_the_control_rule_raises_at_most_5_percent_false_alarms(tau_over_sigma):
    """The cluster is a random subset of its size: at the book's N = R = 3, whatever the removal-to-removal
    variance τ² against the seed variance σ², at most 5% of clusters are called beyond control (Monte-Carlo
    standard error 0.5% at 2000 draws: the bound allows 1.5 of them)."""
    rng = np.random.default_rng(7)
    calls = [statistics.compare(*_null(rng, 3, 3, 0.02, 0.02 * tau_over_sigma))["beyond control"] for _ in range(2000)]
    assert np.mean(calls) <= 0.06
    assert statistics.simulate(3, 3, 0.02, 0.02 * tau_over_sigma, 0.0, 2000, rng) <= 0.06


def test_the_simulation_is_the_rule_of_compare():
    """simulate (vectorised) and compare (one draw at a time) call the same share beyond control, within the
    Monte-Carlo error of 2000 draws each (binomial sd about 0.011 at a rate near 0.5: 4 sd allowed)."""
    rng = np.random.default_rng(3)
    calls = [statistics.compare(*_null(rng, 3, 3, 0.02, 0.02, 0.08))["beyond control"] for _ in range(2000)]
    assert abs(np.mean(calls) - statistics.simulate(3, 3, 0.02, 0.02, 0.08, 2000, rng)) < 0.045


def test_the_control_rule_detects_large_effects_and_states_what_it_could_detect():
    """At σ = 0.02 and τ = 0: a ΔR^i of 0.20 beyond the control is found nearly always, and the detectable
    effect at 80% power lies between the effects found half and nearly always."""
    rng = np.random.default_rng(8)
    runs = [statistics.compare(*_null(rng, 3, 3, 0.02, 0.0, effect=0.2)) for _ in range(500)]
    assert np.mean([c["beyond control"] for c in runs]) > 0.95
    mde = np.median([c["mde"] for c in runs])
    assert 0.05 < mde < 0.2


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


def test_no_effect_is_rarely_called_a_deviation():
    """Pure noise: the fraction of (cluster, objective) pairs called deviations stays under the 5% of one interval."""
    from trex_core.evaluation import Returns

    rng = np.random.default_rng(3)

    def ret():
        return Returns(100 + rng.standard_normal((10, 2)), np.arange(10), np.array([0.5, 0.5]))

    flagged, total = 0, 0
    for _ in range(150):
        r = {f"original.s{s}": ret() for s in range(3)} | {f"c0.s{s}": ret() for s in range(3)}
        r |= {f"c0.control{j}": ret() for j in range(3)}
        dev = statistics.deviations(
            attribution.attribute([0.5, 0.5], ret(), r, k=1, seed=int(rng.integers(1 << 20))), 10
        )
        flagged += int(dev[["sig1", "sig2"]].values.sum())
        total += 2
    assert flagged / total < 0.05


@pytest.mark.parametrize("effect", [0.0, 0.02, 0.1])
def test_intervals_of_delta_r_per_objective_cover_at_zero_near_zero_and_large(effect):
    """ΔR^i's interval (what the verdicts read) covers the truth about 95% of the time at an effect of 0, near 0
    and large; ΔR(c) and RAS are norms and are not asked to (their intervals cannot contain 0)."""
    rng = np.random.default_rng(11)
    mu_k = np.array([1000.0, 800.0])
    mu_c = mu_k * (1 - np.array([effect, -effect]))
    hits, n = np.zeros(2), 1500
    for _ in range(n):
        k, c = statistics.estimate(_policy(rng, mu_k)), statistics.estimate(_policy(rng, mu_c))
        iv = statistics.attribution_intervals([0.5, 0.5], k, c, np.random.default_rng(rng.integers(1 << 30)))
        hits += [iv["dR1"][0] <= effect <= iv["dR1"][1], iv["dR2"][0] <= -effect <= iv["dR2"][1]]
    assert ((0.93 <= hits / n) & (hits / n <= 0.975)).all(), hits / n


def test_a_collapsed_seed_is_marked():
    """One seed of three far outside its siblings (a proxy that fell): marked; ordinary spread is not."""
    seeds = np.array([[2300.0, 2050.0], [2250.0, 2080.0], [900.0, 1900.0]])
    assert statistics.collapsed(seeds).tolist() == [False, False, True]
    assert not statistics.collapsed(np.array([[2300.0, 2050.0], [2250.0, 2080.0], [2190.0, 2060.0]])).any()
    assert not statistics.collapsed(seeds[:2]).any()  # two seeds: no majority to judge by


def test_spreads_read_the_seeds_and_the_controls():
    from trex_core.evaluation import Returns

    rng = np.random.default_rng(0)

    def ret(m, sd=1.0):
        return Returns(np.asarray(m, float) + sd * rng.standard_normal((10, 2)), np.arange(10), np.array([0.5, 0.5]))

    r = {f"original.s{s}": ret([100, 100]) for s in range(3)} | {f"c0.s{s}": ret([90 + 5 * s, 100]) for s in range(3)}
    r |= {f"c0.control{j}": ret([100 + 2 * j, 100]) for j in range(3)}
    s = statistics.spreads(attribution.attribute([0.5, 0.5], ret([100, 100]), r, k=1)).set_index("objective")
    assert s.loc[1, "sigma"] == pytest.approx(0.05, abs=0.01) and s.loc[1, "control sd"] == pytest.approx(
        0.02, abs=0.01
    )
