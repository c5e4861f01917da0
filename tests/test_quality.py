"""The experts' quality against the paper's experts, and how they respond to ω."""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.stats import spearmanr

from trex_core import sampling
from trex_core.experts import likeness, quality


def test_expert_quality_against_the_paper():
    card = {
        "evaluation": [
            {"w1": 0.5, "w2": 0.5, "R1": 1975.156, "R2": 2237.225, "w.R": 2106.1905, "paper": True},
            {"w1": 0.0, "w2": 1.0, "R1": 0.0, "R2": 1.0, "w.R": 1.0, "paper": False},
        ]
    }
    q = quality.quality({"halfcheetah": card})
    assert len(q) == 1 and q["% of paper"].iloc[0] == pytest.approx(100.0, abs=1e-3)  # the paper's own expert row


def _card(r1, r2, std=10.0):
    ev = [
        {"w1": w, "w2": 1 - w, "R1": a, "R2": b, "R1 std": std, "R2 std": std, "paper": True}
        for w, a, b in zip((0.75, 0.25, 0.5), r1, r2)
    ]
    return {"evaluation": ev, "recipe": {"eval_episodes": 5}}


def _paper_card(env, share1, share2, falls=None):
    """A card whose returns at the paper's preferences are the paper's expert's times ``share1`` and ``share2``."""
    from trex_core import paper

    table = paper.table(env)
    ev = []
    for w in (0.25, 0.5, 0.75):
        p = table[(table.preference == f"{w:g};{1 - w:g}") & (table.policy == "expert")].iloc[0]
        r1, r2 = p.R1 * share1, p.R2 * share2
        ev.append({"w1": w, "w2": 1 - w, "R1": r1, "R2": r2, "R1 std": 1.0, "R2 std": 1.0, "paper": True})
        ev[-1]["w.R"] = w * r1 + (1 - w) * r2
    card = {"evaluation": ev, "recipe": {"eval_episodes": 5}}
    if falls is not None:
        card["sampling_falls"] = [{"w1": w, "w2": 1 - w, "episodes": 25, "ended early": n} for w, n in falls]
    return card


def test_likeness_is_each_objective_within_its_margin_and_falls_are_read_where_kept():
    cards = {
        "ant": _paper_card("ant", 1.14, 0.86, falls=[(0.25, 0), (0.5, 3), (0.75, 25)]),
        "halfcheetah": _paper_card("halfcheetah", 1.16, 1.0),
        "swimmer": _paper_card("swimmer", 1.0, 0.84),
    }
    t = likeness.falls_and_likeness(cards).set_index(["env", "preference"])
    assert t["like the paper's"].xs("MO-Ant").all()  # 114% and 86%: inside ±15% on both
    assert not t["like the paper's"].xs("MO-HalfCheetah").any()  # R^1 at 116%
    assert not t["like the paper's"].xs("MO-Swimmer").any()  # R^2 at 84%
    assert t.loc[("MO-Ant", "0.5;0.5"), "R1, R2 % of paper's"] == "114 / 86"
    assert list(t["ended early at ε"].xs("MO-Ant")) == ["0 of 25", "3 of 25", "25 of 25"]
    assert set(t["ended early at ε"].xs("MO-Swimmer")) == {"not measured"}


def test_falls_are_added_to_a_card_without_them_and_never_replace_a_card_s_own(tmp_path, monkeypatch):
    from trex_core.experts import commands, evaluation

    measured = pd.DataFrame([{"w1": 0.5, "w2": 0.5, "episodes": 25, "ended early": 4, "mean length": 400.0}])
    monkeypatch.setattr(evaluation, "sampling_falls", lambda model, env, progress=False: measured)
    card = tmp_path / "expert.json"
    card.write_text(json.dumps({"env": "x"}))
    commands._falls_to_card(None, "swimmer", tmp_path, card)
    assert json.loads(card.read_text())["sampling_falls"] == measured.to_dict(orient="records")
    assert pd.read_csv(tmp_path / "sampling_falls.csv")["ended early"].tolist() == [4]
    kept = {"env": "x", "sampling_falls": [{"w1": 0.5, "ended early": 1}]}
    card.write_text(json.dumps(kept))
    commands._falls_to_card(None, "swimmer", tmp_path, card)
    assert json.loads(card.read_text()) == kept


def test_preference_response():
    cards = {
        "halfcheetah": _card((2400, 900, 1900), (1700, 2400, 2100)),
        "swimmer": _card((34, 30, 29), (142, 146, 146)),
    }
    resp = quality.preference_response(cards).set_index("env")
    assert resp.loc["MO-HalfCheetah", "responds to ω"]
    assert list(resp.filter(like="R1 at").loc["MO-HalfCheetah"]) == [900, 1900, 2400]
    assert not resp.loc["MO-Swimmer", "R1 rises"]  # not monotone, and the change is inside the noise
    text = quality.describe_response(quality.preference_response(cards))
    assert "HalfCheetah expert trades" in text and "Swimmer expert does not respond" in text


def test_population_table_names_the_policy_used_at_each_paper_preference():
    pop = [
        {"w": [0.0, 1.0], "best_R": [0.0, 150.0], "best_score": 150.0, "best_step": 0},
        {"w": [0.5, 0.5], "best_R": [90.0, 130.0], "best_score": 110.0, "best_step": 20000},
        {"w": [1.0, 0.0], "best_R": [60.0, 30.0], "best_score": 60.0, "best_step": 5000},
    ]
    t = quality.population({"training": {"behaviour_population": pop}})
    # (0.25, 0.75): 112.5 vs 120 -> the ω=(0.5, 0.5) policy; the one trained at (1, 0) is never used
    assert list(t["acts at the paper's ω"]) == ["", "(0.25, 0.75), (0.5, 0.5), (0.75, 0.25)", ""]
    assert quality.population({"training": {"behaviour_population": None}}) is None


def test_a_nearest_choice_population_table_names_the_member_of_nearest_preference():
    """Under the PPO choice "nearest" the table names the member trained nearest to each ω, whatever the returns
    (here the first member's are best everywhere); an ARS card, whose recipe has PPO settings beside it, and a card
    without the choice keep the best-return rule."""
    pop = [
        {"w": [0.0, 1.0], "best_R": [100.0, 150.0], "best_score": 150.0, "best_step": 0},
        {"w": [1.0, 0.0], "best_R": [60.0, 30.0], "best_score": 60.0, "best_step": 5000},
    ]
    recipe = {"behaviour": {"learner": "ppo", "ppo": {"grid": 2, "choice": "nearest"}}}
    card = {"recipe": recipe, "training": {"behaviour_population": pop}}
    assert quality.population_choice(card) == "nearest"
    assert list(quality.population(card)["acts at the paper's ω"]) == ["(0.25, 0.75), (0.5, 0.5)", "(0.75, 0.25)"]
    for other in ({**recipe, "behaviour": {**recipe["behaviour"], "learner": "ars"}}, {}):
        card = {"recipe": other, "training": {"behaviour_population": pop}}
        assert quality.population_choice(card) == "best"
        assert list(quality.population(card)["acts at the paper's ω"]) == ["(0.25, 0.75), (0.5, 0.5), (0.75, 0.25)", ""]


def test_a_three_objective_population_table_names_the_policy_used_at_given_preferences():
    pop = [
        {"w": [0.0, 0.0, 1.0], "best_R": [1000.0, 577.0, 999.0], "best_score": 999.0, "best_step": 204800},
        {"w": [1.0, 0.0, 0.0], "best_R": [3284.0, 2588.0, 439.0], "best_score": 3284.0, "best_step": 819200},
    ]
    t = quality.population({"training": {"behaviour_population": pop}}, [(0.2, 0.2, 0.6), (0.1, 0.1, 0.8)])
    assert list(t.columns[:4]) == ["trained at ω_j", "R1", "R2", "R3"] and t["trained at ω_j"][0] == "(0, 0, 1)"
    # at (0.2, 0.2, 0.6) hopping pays 1438 against 915 for standing still; at (0.1, 0.1, 0.8) 938 against 957
    assert list(t["acts at ω"]) == ["(0.1, 0.1, 0.8)", "(0.2, 0.2, 0.6)"]


def test_controllability_is_the_rank_correlation_of_each_weight_with_its_return():
    """A three-objective grid where R^1 follows w_1 exactly, R^2 runs against w_2 and R^3 ignores w_3 (constant
    but for one preference); the paper's rows are left out of the grid."""
    import itertools

    grid = [(a / 4, b / 4, 1 - (a + b) / 4) for a, b in itertools.product(range(5), repeat=2) if a + b <= 4]
    ev = [
        {"w1": w1, "w2": w2, "w3": w3, "R1": 100 * w1, "R2": -w2, "R3": float(i == 0), "paper": False}
        for i, (w1, w2, w3) in enumerate(grid)
    ]
    ev.append({"w1": 1.0, "w2": 0.0, "w3": 0.0, "R1": -1e6, "R2": 0.0, "R3": 0.0, "paper": True})
    c = quality.controllability({"mo-hopper-v5": {"evaluation": ev}}).set_index("objective")
    rho = c["rank correlation of w_i and R^i"]
    assert rho[1] == pytest.approx(1.0) and rho[2] == pytest.approx(-1.0) and abs(rho[3]) < 0.8
    assert list(c[f"at least {quality.CONTROL:g}"]) == [True, False, False] and set(c.preferences) == {len(grid)}
    assert c["its behaviour policy's ρ"].isna().all()
    # the behaviour policy beside it: R^2 follows w_2 there, so the expert lost what its data had
    beh = [{**r, "R2": 10 * r["w2"]} for r in ev]
    c = quality.controllability({"mo-hopper-v5": {"evaluation": ev, "behaviour_evaluation": beh}})
    assert c.set_index("objective")["its behaviour policy's ρ"][2] == pytest.approx(1.0)


def test_describe_controllability_says_whether_the_data_or_the_distillation_missed_the_bar():
    import pandas as pd

    ok = f"at least {quality.CONTROL:g}"
    rows = [
        ("Hopper", 1, 0.9, 0.95),
        ("Hopper", 2, 0.43, 0.61),
        ("Swimmer", 1, 0.77, 0.9),
    ]
    control = pd.DataFrame(
        [
            {
                "env": e,
                "objective": i,
                "rank correlation of w_i and R^i": r,
                ok: r >= 0.8,
                "its behaviour policy's ρ": b,
            }
            for e, i, r, b in rows
        ]
    )
    text = quality.describe_controllability(control)
    assert text.startswith("Below the bar: Hopper objective 2 (ρ = 0.43; its behaviour policy 0.61); Swimmer")
    assert "below the bar too for Hopper objective 2:" in text and "For Swimmer objective 1 the behaviour" in text
    assert "Hopper objective 1" not in text
    control[ok] = True
    assert quality.describe_controllability(control) == "Every objective of every expert follows its weight."


def test_a_populations_controllability_follows_from_its_members_returns():
    """On a hand-made population the chosen member, hence ρ, is known; on a recorded Hopper card (the grid-5
    population of ``records/experts``, choosing by best return on the common scale) the prediction from its
    fifteen members' returns (five episodes of T = 500 each) gives the ρ its behaviour evaluation measured (five
    other episodes at each of 66 preferences) to within 0.05: only the members' order on each objective enters ρ,
    and other episodes order these members alike."""
    W = np.array([[1.0, 0.0], [0.75, 0.25], [0.5, 0.5], [0.25, 0.75], [0.0, 1.0]])
    R = 10 * W / np.linalg.norm(W, axis=1, keepdims=True)  # a round front: each ω's best member is its own
    np.testing.assert_allclose(quality.population_controllability(R, W), [1.0, 1.0])
    flat = np.array([[10.0, 0.0], [0.0, 10.0], [0.0, 0.0]])  # only the corners: ties in the middle lower ρ
    assert quality.population_controllability(flat, W)[0] < 1.0
    with pytest.raises(ValueError, match="expected"):
        quality.population_controllability(R, np.ones((5, 3)))
    record = Path(__file__).parents[1] / "records" / "experts" / "mo-hopper-v5-grid5" / "card.json"
    card = json.loads(record.read_text())
    assert quality.population_choice(card) == "best"
    ev = pd.DataFrame(card["behaviour_evaluation"])
    ev = ev[~ev.paper]
    W = ev[["w1", "w2", "w3"]].values
    R = [p["best_R"] for p in card["training"]["behaviour_population"]]
    predicted = quality.population_controllability(R, W, card["training"]["behaviour_scale"])
    measured = [float(spearmanr(ev[f"w{i}"], ev[f"R{i}"]).statistic) for i in (1, 2, 3)]
    np.testing.assert_allclose(predicted, measured, atol=0.05)


def test_a_populations_choice_on_a_common_scale_is_its_choice_on_scaled_returns():
    """With a scale s the population chooses by ω·(R/s): on a front whose second objective pays a tenth of the
    first, raw ω·R hands almost every ω to the first corner and R^2 barely follows w2; on the common scale the
    front is round and both follow. ρ is a rank statistic, so choosing by ω·(R/s) and reporting R or R/s gives
    the same ρ."""
    W = sampling.simplex_grid(11, 2)
    R = np.array([[10.0, 0.0], [8.0, 0.6], [6.0, 0.8], [0.0, 1.0]])
    s = np.array([10.0, 1.0])
    raw, scaled = quality.population_controllability(R, W), quality.population_controllability(R, W, s)
    np.testing.assert_allclose(scaled, quality.population_controllability(R / s, W))
    assert raw[1] < 0.8 < 0.95 < scaled[1]  # below the bar raw, well above it on the common scale
    for bad in ([1.0], [1.0, 0.0]):
        with pytest.raises(ValueError, match=r"scale .*: expected 2 positive numbers"):
            quality.population_controllability(R, W, bad)


def test_a_population_that_acts_with_its_nearest_member_follows_the_members_own_trade_offs():
    """With ``members`` (each member's own ω_j) the member of nearest ω_j acts. A population whose middle members
    are dominated (their returns lie inside the corners' line) never lets them act under the best-return choice,
    so R jumps from corner to corner; acting with the nearest member, each objective's return rises with its
    weight through the middle members (ρ = 1 on grid points between them, by construction)."""
    P = sampling.simplex_grid(5, 2)
    R = np.array([[0.0, 10.0], [2.0, 6.0], [4.0, 4.0], [6.0, 2.0], [10.0, 0.0]])  # R^1 rises with w1 along P
    W = sampling.simplex_grid(21, 2)
    best = quality.population_controllability(R, W)
    near = quality.population_controllability(R, W, members=P)
    assert min(near) > 0.95 > max(best)
    with pytest.raises(ValueError, match=r"members \(3, 2\): expected one preference per member"):
        quality.population_controllability(R, W, members=P[:3])


def test_repeatability_is_each_repeats_controllability_and_the_sentence_follows_it():
    """Each repeat's ρ is :func:`controllability`'s on the same grid; the sentence says whether the expert clears
    the bar on every evaluation seed, on some or on none, and in how many training runs the recipe met it."""
    import itertools

    grid = [(a / 4, b / 4, 1 - (a + b) / 4) for a, b in itertools.product(range(5), repeat=2) if a + b <= 4]

    def evaluation(noise):
        rng = np.random.default_rng(0)
        return [
            {"w1": a, "w2": b, "w3": c, **{f"R{i}": w + noise * rng.normal() for i, w in enumerate((a, b, c), 1)}}
            | {"paper": False}
            for a, b, c in grid
        ]

    clean, noisy = evaluation(0.0), evaluation(1.0)
    t = quality.repeatability({"card": clean, "seed 1": clean, "again": noisy}, trained_again=["again"])
    assert list(t.repeat) == ["evaluation", "evaluation", "training"]
    c = quality.controllability({"x": {"evaluation": noisy}})["rank correlation of w_i and R^i"]
    np.testing.assert_allclose(t.loc[2, ["ρ1", "ρ2", "ρ3"]].astype(float), c)
    assert t.loc[0, "min ρ"] == pytest.approx(1.0) and not t.loc[2, f"every ρ ≥ {quality.CONTROL:g}"]
    said = quality.describe_repeatability(t)
    assert "clears the bar on every one" in said and "met the bar in 1 of 2 training runs" in said
    assert "behaviour policy" not in said  # no teacher given, none described
    said = quality.describe_repeatability(t, teacher=[0.81, 0.79, 0.91])
    assert "has ρ 0.81, 0.79, 0.91, itself below the bar on one objective" in said
    assert "itself below" not in quality.describe_repeatability(t, teacher=[0.81, 0.8, 0.91])  # 0.8 is on the bar
    t = quality.repeatability({"card": clean, "seed 1": noisy})
    assert "sits on the bar rather than clear of it (1 of 2 at or above it)" in quality.describe_repeatability(t)
    t = quality.repeatability({"card": noisy})
    assert "misses it on every one" in quality.describe_repeatability(t)
    with pytest.raises(ValueError, match=r"trained_again=\['b'\]: expected labels"):
        quality.repeatability({"card": clean}, trained_again=["b"])


def test_likeness_means_over_evaluations_and_says_which_objective_misses():
    cards = {e: _paper_card("swimmer", *shares) for e, shares in (("a", (1.10, 0.80)), ("b", (1.14, 0.84)))}
    like = likeness.likeness("swimmer", {k: c["evaluation"] for k, c in cards.items()})
    mean = like[like.evaluation == "mean"]
    np.testing.assert_allclose(mean["% of paper R1"], 112.0)
    np.testing.assert_allclose(mean["% of paper R2"], 82.0)
    assert not mean[likeness.LIKE].any()
    text = likeness.describe_likeness(like)
    assert "at 0 of the paper's 3 preferences" in text and "$R^2$ at ω = (0.25, 0.75) (82.0%)" in text
    assert "$R^1$ at" not in text  # 112% is inside the margin
    near = {e: _paper_card("swimmer", *shares) for e, shares in (("a", (1.0, 1.0)), ("b", (1.0, 1.2)))}
    text = likeness.describe_likeness(likeness.likeness("swimmer", {k: c["evaluation"] for k, c in near.items()}))
    assert "at 3 of the paper's 3 preferences." in text and "3 of the 6 single evaluations fall outside" in text
