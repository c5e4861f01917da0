import numpy as np
import pytest
import torch

from trex_core import artifacts, behaviour
from trex_core.behaviour import BehaviourConfig, PopulationPolicy

TINY_ARS = BehaviourConfig(env="swimmer", learner="ars", steps=900, chunk=150, grid=3)


def test_unknown_learner_is_named():
    with pytest.raises(ValueError, match="unknown behaviour learner 'ppo'"):
        BehaviourConfig(learner="ppo")


def test_capql_key_is_unchanged_by_the_ars_fields():
    # dataset and MODT cache keys of CAPQL runs made before the ARS learner existed stay valid
    key = BehaviourConfig(env="ant", grid=5, ars_delta_std=0.5).key()
    assert set(key) == {"env", "steps", "gamma", "alpha", "net_arch", "learning_starts", "batch_size", "chunk", "seed"}
    ars = BehaviourConfig(env="swimmer", learner="ars").key()
    assert ars["learner"] == "ars" and "gamma" not in ars and ars["grid"] == 11


def test_population_policy_acts_with_the_policy_best_for_the_preference():
    grid = [[0.0, 1.0], [0.5, 0.5], [1.0, 0.0]]
    p = PopulationPolicy(obs_dim=2, n_obj=2, act_dim=1, preferences=grid, low=[-1.0], high=[1.0], noise=0.0)
    p.W[:, 0, 0] = torch.tensor([0.1, 0.2, 3.0])
    # the policy trained at (1, 0) turned out worse there than the one trained at (0.5, 0.5)
    p.returns[:] = torch.tensor([[0.0, 10.0], [8.0, 8.0], [6.0, 1.0]])
    obs = np.ones((4, 2)) * [1.0, 0.0]
    w = np.array([[0.1, 0.9], [0.6, 0.4], [1.0, 0.0], [0.15, 0.85]])
    np.testing.assert_array_equal(p.select(torch.as_tensor(w, dtype=torch.float32)).numpy(), [0, 1, 1, 0])
    np.testing.assert_allclose(p(obs, w)[:, 0], [0.1, 0.2, 0.2, 0.1])
    p.W[2, 0, 0], p.returns[2] = 3.0, torch.tensor([20.0, 0.0])
    assert p(obs[:1], np.array([1.0, 0.0]))[0, 0] == 1.0  # clipped to the action bound
    q = behaviour.load_policy(p.checkpoint())
    assert isinstance(q, PopulationPolicy)
    np.testing.assert_allclose(q(obs, w), p(obs, w))


def test_ars_population_trains_resumes_and_refuses_other_settings(tmp_path):
    pop = behaviour.train_behaviour(TINY_ARS, tmp_path)
    meta = artifacts.load_json(tmp_path / "behaviour.json")
    assert meta["step"] == 900 and [p["w"] for p in meta["policies"]] == [[0.0, 1.0], [0.5, 0.5], [1.0, 0.0]]
    assert len(meta["chunks"]) == 1 and len(meta["chunks"][0]["probe_R"]) == 3
    assert behaviour.collector(meta) == behaviour.ARS_COLLECTOR
    # each kept policy is at least as good as ARS's zero initial policy at its own preference
    assert all(p["best_score"] >= p["initial_score"] for p in meta["policies"])
    # and the exported population acts, at each ω, with the policy whose probe return is best for ω
    R = np.array([p["best_R"] for p in meta["policies"]])
    obs = np.ones((1, 8))
    for w in ([0.0, 1.0], [0.3, 0.7], [0.5, 0.5], [1.0, 0.0]):
        j = int(np.argmax(R @ np.array(w)))
        np.testing.assert_allclose(pop(obs, np.array(w)), np.clip(pop.W[j].numpy() @ obs[0], -1, 1)[None], rtol=1e-5)
    # a run killed after the second policy resumes at the third and keeps the first two
    (tmp_path / "behaviour.pt").unlink()
    (tmp_path / "policy_02.pt").unlink()
    meta["policies"], meta["step"] = meta["policies"][:2], 600
    artifacts.save_json(tmp_path / "behaviour.json", meta)
    again = behaviour.train_behaviour(TINY_ARS, tmp_path)
    torch.testing.assert_close(again.W[:2], pop.W[:2])
    assert artifacts.load_json(tmp_path / "behaviour.json")["step"] == 900
    with pytest.raises(ValueError, match="holds an ARS run"):
        behaviour.train_behaviour(BehaviourConfig(env="swimmer", learner="ars", steps=900, chunk=150, grid=5), tmp_path)


def test_ars_population_needs_two_objectives():
    with pytest.raises(ValueError, match="grid must be >= 2"):
        behaviour._ars_grid(BehaviourConfig(env="swimmer", learner="ars", grid=1))
