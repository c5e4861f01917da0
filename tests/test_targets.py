"""The map from ω to the behaviour the expert plays (trex_core.experts.targets)."""

from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from test_experts import TINY_RECIPE

from trex_core import experts, paper
from trex_core.experts import targets


def _front(R1, R2):
    w1 = np.linspace(0, 1, len(R1))
    return pd.DataFrame({"w1": w1, "w2": 1 - w1, "R1": R1, "R2": R2, "paper": False})


def test_the_paper_map_anchors_each_paper_preference_at_the_front_point_nearest_its_expert():
    t = paper.table("halfcheetah")
    expert = {
        w: t[(t.preference == paper.tag(w)) & (t.policy == "expert")][["R1", "R2"]].to_numpy()[0]
        for w in paper.PREFERENCES
    }
    # a front of 11 points, the paper's three expert points placed at w_1 = 0.1, 0.3 and 0.6
    R1, R2 = np.linspace(500, 2500, 11), np.linspace(2500, 1700, 11)
    for w, j in zip(paper.PREFERENCES, (1, 3, 6)):
        R1[j], R2[j] = expert[w]
    pmap, table = targets.paper_map(_front(R1, R2), "halfcheetah")
    assert pmap.to == pytest.approx([0, 0.1, 0.3, 0.6, 1]) and pmap.at == [0, 0.25, 0.5, 0.75, 1]
    assert table.distance.max() == pytest.approx(0) and table.monotone.all()
    # linear in between; ω and the behaviour's preference both on the simplex
    g = pmap(np.array([[0.375, 0.625], [0.0, 1.0], [1.0, 0.0]]))
    assert g[:, 0] == pytest.approx([0.2, 0.0, 1.0]) and g.sum(1) == pytest.approx(1)


def test_a_front_whose_nearest_points_fall_back_keeps_the_map_monotone():
    t = paper.table("halfcheetah")
    R1, R2 = np.full(11, 0.0), np.full(11, 0.0)
    for w, j in zip(paper.PREFERENCES, (5, 2, 8)):  # the middle preference's point lies before the first's
        R1[j], R2[j] = t[(t.preference == paper.tag(w)) & (t.policy == "expert")][["R1", "R2"]].to_numpy()[0]
    pmap, table = targets.paper_map(_front(R1, R2), "halfcheetah")
    assert np.all(np.diff(pmap.to) >= 0) and table.monotone.tolist() == [True, False, True]
    assert pmap.to[2] == pmap.to[1] == pytest.approx(0.5)


@pytest.mark.parametrize(
    "at, to", [([0, 0.5], [0, 1]), ([0, 0.5, 1], [0, 0.7, 0.6]), ([0, 1], [0.1, 1]), ([0, 0.5, 0.5, 1], [0, 0, 1, 1])]
)
def test_a_bad_map_is_refused(at, to):
    with pytest.raises(ValueError, match="anchors"):
        targets.PreferenceMap(at=at, to=to)


@pytest.mark.parametrize(
    "change, match",
    [
        (dict(behaviour_map="pap"), "behaviour_map='pap'"),
        (dict(behaviour_map="paper", env="mo-hopper-v5"), "paper's two-objective environments"),
        (dict(behaviour_map="paper", map_points=2), "map_points=2"),
    ],
)
def test_bad_map_settings_are_refused_before_any_work(change, match):
    base = {k: v for k, v in vars(TINY_RECIPE).items()}
    with pytest.raises(ValueError, match=match):
        experts.ExpertConfig(**{**base, "behaviour": replace(TINY_RECIPE.behaviour), **change}).check()


@pytest.mark.slow
def test_a_mapped_recipe_collects_its_dataset_at_the_mapped_behaviour(tmp_path):
    cfg = replace(TINY_RECIPE, behaviour_map="paper", map_points=3, behaviour=replace(TINY_RECIPE.behaviour))
    _, card = experts.train_expert(cfg, tmp_path, progress=False)
    m = card["behaviour_map"]
    # the front: 3 evenly spaced points (0, 0.5, 1) and the paper's two that are not among them
    assert m["rule"] == "paper" and len(m["anchors"]) == 3 and len(m["front"]) == 3 + 2
    pmap = targets.PreferenceMap(**m["map"])
    # the dataset keeps ω; its actions are the behaviour policy's at g(ω): one that plays at ω itself differs
    _, plain = experts.train_expert(replace(cfg, behaviour_map=""), tmp_path / "plain", progress=False)
    assert card["dataset"]["preferences"] == plain["dataset"]["preferences"]
    if not np.allclose(pmap(np.array([[0.5, 0.5]])), [[0.5, 0.5]]):
        assert card["dataset"]["returns"] != plain["dataset"]["returns"]
