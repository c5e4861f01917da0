import numpy as np
import pandas as pd
import pytest

from trex_core import attribution, paper

PAPER = paper.tables_path()


def test_formulas_two_objectives():
    dR = attribution.delta_r([100.0, 200.0], [80.0, 220.0])
    np.testing.assert_allclose(dR, [0.2, -0.1])
    assert attribution.delta_r_norm(dR) == pytest.approx(np.sqrt(0.05))
    # Eq. 3 with the typo fixed: |w1 dR1 - w2 dR2|, not |w1 dR1 - w2 dR1|
    assert attribution.ras([0.25, 0.75], dR) == pytest.approx(abs(0.25 * 0.2 + 0.75 * 0.1))


def test_negative_return_keeps_sign_meaning():
    # energy as -control cost: pi_c spends more energy (-60 < -50): it lost return, so dR must be positive
    assert attribution.delta_r([-50.0], [-60.0])[0] == pytest.approx(0.2)


def test_pairwise_ras_for_three_objectives():
    w, dR = np.array([0.2, 0.3, 0.5]), np.array([0.1, -0.2, 0.3])
    wd = w * dR
    want = abs(wd[0] - wd[1]) + abs(wd[0] - wd[2]) + abs(wd[1] - wd[2])
    assert attribution.ras(w, dR) == pytest.approx(want)


def test_matches_the_paper_halfcheetah_row():
    """HalfCheetah (0.5,0.5) c0 of Table 1: dR1=-0.340, dR2=0.148, dR=0.371 from the printed R columns."""
    t = pd.read_csv(PAPER)
    cell = t[(t.env == "MO-HalfCheetah") & (t.preference == "0.5;0.5")].set_index("policy")
    dR = attribution.delta_r(cell.loc["original", ["R1", "R2"]].values, cell.loc["c0", ["R1", "R2"]].values)
    np.testing.assert_allclose(dR, cell.loc["c0", ["dR1", "dR2"]].values.astype(float), atol=1e-3)
    assert attribution.delta_r_norm(dR) == pytest.approx(cell.loc["c0", "dR"], abs=1e-3)


def test_action_deviation_in_and_out_of_cluster():
    a_k = np.zeros((4, 3, 2))
    a_c = a_k.copy()
    a_c[:2] = 1.0  # differs on the first two segments (cluster 0)
    d = attribution.action_deviation(a_k, a_c, np.array([0, 0, 1, 1]), 0)
    assert (
        d["ΔA(in c)"] == pytest.approx(np.sqrt(2)) and d["ΔA(rest)"] == 0 and d["ΔA"] == pytest.approx(np.sqrt(2) / 2)
    )


def test_table_columns():
    df = attribution.table(
        [0.5, 0.5], np.array([10, 10]), np.array([9, 11]), {0: np.array([8, 12]), 1: np.array([9, 11])}
    )
    assert list(df.policy) == ["expert", "original", "c0", "c1"]
    assert {"R1", "R2", "dR1", "dR2", "dR", "RAS"} <= set(df.columns)
    assert df.loc[3, "dR"] == 0


def _returns(rng, mean, n=10, sd=5.0):
    from trex_core.evaluation import Returns

    return Returns(mean + rng.standard_normal((n, 2)) * sd, np.arange(n), np.array([0.5, 0.5]))


def test_attribute_intervals_and_control():
    rng = np.random.default_rng(0)
    returns = {f"original.s{s}": _returns(rng, [1000.0 + 5 * s, 800.0]) for s in range(3)}
    returns |= {f"c0.s{s}": _returns(rng, [700.0, 900.0 + 5 * s]) for s in range(3)}  # a large, directed effect
    returns |= {f"c1.s{s}": _returns(rng, [995.0, 801.0 + 3 * s]) for s in range(3)}  # no effect
    for c in (0, 1):
        returns |= {f"c{c}.control{r}": _returns(rng, [990.0 - 5 * r, 805.0]) for r in range(3)}
    t = attribution.attribute([0.5, 0.5], _returns(rng, [1010.0, 790.0]), returns, k=2, seed=0)
    assert list(t.policy) == ["expert", "original", "c0", "c1"] and list(t.seeds) == [1, 3, 3, 3]
    for name in ("R1", "R2", "dR1", "dR2", "dR", "RAS"):
        rows = t.dropna(subset=[name])
        assert (rows[f"{name} lo"] <= rows[name]).all() and (rows[name] <= rows[f"{name} hi"]).all(), name
    c0, c1 = t.iloc[2], t.iloc[3]
    assert c0["beyond control"] and c0["dR1 beyond control"] and c0["dR2 beyond control"] and c0.dR1 > 0 > c0.dR2
    assert not c1["beyond control"] and not c1["dR1 beyond control"]
    np.testing.assert_allclose(c0.R1, np.mean([returns[f"c0.s{s}"].per_episode[:, 0].mean() for s in range(3)]))
    with pytest.raises(ValueError, match="needs the returns of pi_k"):
        attribution.attribute([0.5, 0.5], _returns(rng, [1.0, 1.0]), {"c0.s0": returns["c0.s0"]}, k=1)


def test_action_deviation_values():
    a_k = np.ones((4, 3, 2))
    a_c = a_k.copy()
    a_c[:2] += np.array([3.0, 4.0])  # the first two segments' actions moved by 5
    labels = np.array([0, 0, 1, 1])
    d = attribution.action_deviation(a_k, a_c, labels, 0)
    assert d == {"ΔA": 2.5, "ΔA(in c)": 5.0, "ΔA(rest)": 0.0}
    assert np.isnan(attribution.action_deviation(a_k, a_c, labels, 2)["ΔA(in c)"])


def test_attribute_keeps_the_clusters_after_a_skipped_one():
    rng = np.random.default_rng(1)
    returns = {f"original.s{s}": _returns(rng, [100.0, 100.0]) for s in range(2)}
    returns |= {f"c2.s{s}": _returns(rng, [90.0, 100.0]) for s in range(2)}  # c0 and c1 were not trained
    returns |= {"c2.control0": _returns(rng, [99.0, 100.0])}
    t = attribution.attribute([0.5, 0.5], _returns(rng, [100.0, 100.0]), returns, k=3)
    assert list(t.policy) == ["expert", "original", "c2"] and np.isfinite(t["dR control"].iloc[2])


def test_ras_of_a_three_objective_table_is_the_sum_over_pairs():
    from trex_core.evaluation import Returns

    w = np.array([0.5, 0.3, 0.2])
    rng = np.random.default_rng(0)

    def ret(m):
        return Returns(np.asarray(m, float) + 0.01 * rng.standard_normal((6, 3)), np.arange(6), w)

    returns = {f"original.s{s}": ret([100.0, 50.0, 20.0]) for s in range(3)}
    returns |= {f"c0.s{s}": ret([80.0, 55.0, 20.0]) for s in range(3)}
    t = attribution.attribute(w, ret([100.0, 50.0, 20.0]), returns, k=1)
    row = t[t.policy == "c0"].iloc[0]
    dR = np.array([row.dR1, row.dR2, row.dR3])
    np.testing.assert_allclose(dR, [0.2, -0.1, 0.0], atol=1e-3)
    pairs = abs(w[0] * dR[0] - w[1] * dR[1]) + abs(w[0] * dR[0] - w[2] * dR[2]) + abs(w[1] * dR[1] - w[2] * dR[2])
    assert row.RAS == pytest.approx(pairs, rel=1e-9) and row.dR == pytest.approx(np.linalg.norm(dR))
    assert row["RAS lo"] <= row.RAS <= row["RAS hi"]


def test_proxy_gap_with_its_interval():
    from types import SimpleNamespace

    from trex_core.evaluation import Returns

    rng = np.random.default_rng(0)
    w = np.array([0.5, 0.5])

    def ret(m, sd=1.0):
        return Returns(np.asarray(m, float) + sd * rng.standard_normal((10, 2)), np.arange(10), w)

    returns = {"expert": ret([100.0, 100.0])} | {f"original.s{s}": ret([90.0 + s, 90.0]) for s in range(3)}
    episodes = SimpleNamespace(returns=np.array([[50.0, 50.0], [80.0, 90.0], [60.0, 40.0]]))  # D_k: w·R 50, 85, 50
    cell = SimpleNamespace(config=SimpleNamespace(preference=(0.5, 0.5)), returns=returns, episodes=episodes)
    g = attribution.proxy_gap(cell)
    assert g["gap"] == pytest.approx((g["π_k w·R"] - g["expert w·R"]) / g["expert w·R"])
    e = g["expert w·R"]
    assert g["D_k best gap"] == pytest.approx((85 - e) / e) and g["D_k mean gap"] == pytest.approx((185 / 3 - e) / e)
    assert g["gap lo"] < g["gap"] < g["gap hi"] < 0 and g["gap"] == pytest.approx(-0.095, abs=0.01)
