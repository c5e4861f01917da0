"""DAgger for MODT(P): rollouts of the expert, labelled by the behaviour policy, trained on with their labels."""

from dataclasses import replace

import numpy as np
import pytest
import torch
from conftest import TINY
from test_experts import TINY_RECIPE

from trex_core import artifacts, envs, experts, seeding, training
from trex_core.experts import ExpertConfig, dagger
from trex_core.modt import MODT, MODTActor
from trex_core.sampling import rollout
from trex_core.training import Trajectories


def _label(obs, w):
    """A behaviour policy with a recognisable answer: the first six state features, squashed."""
    return np.tanh(np.asarray(obs, np.float32)[:, :6] + float(w[0]))


class _Recorder(MODTActor):
    """MODTActor that records the return-to-go it is conditioned on at every step."""

    def act(self, obs):
        self.seen.append(self.rtg[0, -1].numpy().copy())
        return super().act(obs)

    def reset(self, n, preference):
        super().reset(n, preference)
        self.seen = []


def test_a_relabelled_rollout_holds_what_the_expert_saw_and_the_behaviour_policys_answers(tiny_expert):
    """Each row is one deterministic episode of the expert at its ω: its executed actions and the return-to-go it
    acted on (the target minus the weighted rewards so far, recorded here from the actor itself), and as labels the
    behaviour policy's action at every visited state."""
    model = MODT.from_checkpoint(artifacts.load_checkpoint(tiny_expert))
    prefs = dagger.preferences(2, 2, dataset_seed=1, round_=1)
    np.testing.assert_allclose(prefs.sum(1), 1, rtol=1e-6)
    assert not np.allclose(prefs, dagger.preferences(2, 2, dataset_seed=1, round_=2))  # each round its own ω
    data = dagger.relabel(model, _label, "halfcheetah", prefs, first_seed=7, T=25, progress=False)
    assert data.obs.shape == (2, 25, 17) and data.labels.shape == data.actions.shape == (2, 25, 6)
    for i, w in enumerate(prefs):
        actor = _Recorder(model)
        ep = rollout(actor, envs.resolve("halfcheetah"), w, [7 + i], T=25)
        np.testing.assert_allclose(data.obs[i], ep.obs[0], atol=1e-6)
        np.testing.assert_allclose(data.actions[i], ep.actions[0], atol=1e-6)
        np.testing.assert_allclose(data.rtg[i], np.array(actor.seen), rtol=1e-5, atol=1e-4)
        np.testing.assert_allclose(data.labels[i], _label(ep.obs[0], w), atol=1e-6)
        np.testing.assert_allclose(data.returns[i], ep.returns[0], rtol=1e-5)
    assert not np.allclose(data.targets, data.actions)


@pytest.mark.slow
def test_training_fits_the_labels_not_the_executed_actions(random_episodes):
    """With labels, the loss's targets are the labels: a model trained on random executed actions labelled with a
    constant 0.5 predicts 0.5 (within 0.1; the executed actions average 0), and concatenating bare trajectories
    with labelled ones keeps each part's targets."""
    bare = Trajectories.from_episodes(random_episodes)
    assert bare.targets is bare.actions
    labelled = replace(bare, labels=np.full_like(bare.actions, 0.5))
    cfg = training.TrainConfig(**{**TINY.__dict__, "steps": 300, "eval_every": 0, "lr": 3e-3, "warmup": 10})
    model, _ = training.train(labelled, "halfcheetah", cfg, T=60, progress=False)
    with torch.no_grad():
        t = lambda a: torch.as_tensor(a[:, :20])  # noqa: E731
        w = torch.as_tensor(bare.preference)
        pred = model(t(bare.obs), t(bare.actions), t(bare.rtg), t(bare.timesteps).long(), w)
    assert abs(float(pred.mean()) - 0.5) < 0.1
    both = Trajectories.concat([bare, labelled])
    assert len(both.lengths) == 2 * len(bare.lengths)
    np.testing.assert_array_equal(both.targets[: len(bare.lengths)], bare.actions)
    np.testing.assert_array_equal(both.targets[len(bare.lengths) :], 0.5)


@pytest.mark.slow
def test_the_recipe_runs_dagger_rounds_resumes_and_goes_on(tmp_path, monkeypatch):
    """dagger_rounds=1 after the tiny recipe: round 1's rollouts (on the dagger seeds) and model in ``dagger/``, the
    card names that model as the expert and logs the round; a rerun redoes nothing; two rounds keep round 1 and
    add round 2, trained on the dataset plus both rounds' rollouts; shipping copies the last round's model."""
    cfg = replace(TINY_RECIPE, dagger_rounds=1, dagger_trajectories=2, dagger_steps=6)
    model, card = experts.train_expert(cfg, tmp_path, progress=False)
    assert card["expert_checkpoint"] == "dagger/round_1.pt" and card["recipe"]["dagger_rounds"] == 1
    (r1,) = card["training"]["dagger"]
    assert (r1["round"], r1["trajectories"], r1["transitions"]) == (1, 2, 60)
    rolled = artifacts.load_arrays(Trajectories, tmp_path / "dagger" / "round_1.npz")
    assert rolled.lengths.tolist() == [30, 30] and r1["action_rms_to_labels"] > 0
    ckpt = artifacts.load_checkpoint(tmp_path / "dagger" / "round_1.pt")
    for k, v in MODT.from_checkpoint(ckpt).state_dict().items():
        torch.testing.assert_close(model.state_dict()[k], v)
    bc = MODT.from_checkpoint(artifacts.load_checkpoint(tmp_path / "modt" / "expert.pt"))
    assert not torch.equal(bc.state_dict()["head.0.weight"], model.state_dict()["head.0.weight"])
    torch.testing.assert_close(bc.state_dict()["return_coef"], model.state_dict()["return_coef"])  # targets kept
    stamp = (tmp_path / "dagger" / "round_1.pt").stat().st_mtime_ns
    experts.train_expert(cfg, tmp_path, progress=False)
    assert (tmp_path / "dagger" / "round_1.pt").stat().st_mtime_ns == stamp
    _, card = experts.train_expert(replace(cfg, dagger_rounds=2), tmp_path, progress=False)
    assert (tmp_path / "dagger" / "round_1.pt").stat().st_mtime_ns == stamp
    assert [r["round"] for r in card["training"]["dagger"]] == [1, 2]
    assert card["expert_checkpoint"] == "dagger/round_2.pt"
    monkeypatch.setattr(experts.registry, "HERE", tmp_path / "shipped")
    (tmp_path / "shipped").mkdir()
    shipped = artifacts.load_checkpoint(experts.ship(tmp_path, "halfcheetah"))
    last = artifacts.load_checkpoint(tmp_path / "dagger" / "round_2.pt")
    for k, v in last["model"].items():
        torch.testing.assert_close(shipped["model"][k], v)
    assert seeding.seeds("dagger", 2) - seeding.seeds("dagger", 1) == seeding.STRIDE
    assert [r["kept"] for r in card["training"]["dagger"]] == [False, True]
    # keeping the best round: the same rounds (nothing retrained), the expert the one its selection ranked highest
    model, card = experts.train_expert(replace(cfg, dagger_rounds=2, dagger_keep="best"), tmp_path, progress=False)
    assert (tmp_path / "dagger" / "round_1.pt").stat().st_mtime_ns == stamp
    log = card["training"]["dagger"]
    for r in log:
        tlog = artifacts.load_checkpoint(tmp_path / "dagger" / f"round_{r['round']}.pt")["train_log"]
        assert r["selection"] == dagger.selection_rank(tlog) and len(r["selection"]) == 1  # utility selection
    best = max(log, key=lambda r: (r["selection"], r["round"]))
    assert [r["kept"] for r in log] == [r is best for r in log]
    assert card["expert_checkpoint"] == f"dagger/round_{best['round']}.pt" and card["recipe"]["dagger_keep"] == "best"
    kept = artifacts.load_checkpoint(tmp_path / card["expert_checkpoint"])
    for k, v in kept["model"].items():
        torch.testing.assert_close(model.state_dict()[k], v)
    with pytest.warns(UserWarning, match="not computed with these settings"):  # another draw: the rounds again
        _, card = experts.train_expert(replace(cfg, dagger_boundary=0.5), tmp_path, progress=False)
    assert card["recipe"]["dagger_boundary"] == 0.5
    assert (tmp_path / "dagger" / "round_1.pt").stat().st_mtime_ns != stamp
    with pytest.warns(UserWarning, match="not computed with these settings"):
        _, card = experts.train_expert(replace(cfg, dagger_boundary=0.5, dagger_vertices=0.5), tmp_path, progress=False)
    assert card["recipe"]["dagger_vertices"] == 0.5


def test_a_fraction_of_the_rollouts_lies_on_the_simplex_boundary():
    """``dagger_boundary`` = 0 draws what the rounds drew before the option existed; 0.25 of 200 moves 50 of them
    onto a face of the simplex (exactly one weight 0, each of the three faces used), keeping the ratios of their
    other weights, and leaves the other 150 as they were; with two objectives the faces are the corners."""
    before = dagger.preferences(200, 3, dataset_seed=1, round_=1)
    np.testing.assert_array_equal(dagger.preferences(200, 3, 1, 1, boundary=0.0), before)
    assert not (before == 0).any()
    w = dagger.preferences(200, 3, 1, 1, boundary=0.25)
    on = (w == 0).any(1)
    assert on.sum() == 50 and ((w == 0).sum(1) <= 1).all()
    assert set(np.argwhere(w == 0)[:, 1]) == {0, 1, 2}
    np.testing.assert_array_equal(w[~on], before[~on])
    np.testing.assert_allclose(w.sum(1), 1, rtol=1e-6)
    kept = np.where(w[on] == 0, 0, before[on])
    np.testing.assert_allclose(w[on], kept / kept.sum(1, keepdims=True), rtol=1e-5)
    corners = dagger.preferences(10, 2, 1, 1, boundary=1.0)
    assert {tuple(c) for c in corners} <= {(1.0, 0.0), (0.0, 1.0)}


def test_a_fraction_of_the_rollouts_lies_on_the_simplex_vertices():
    """``dagger_vertices`` = 0.1 of 200 puts 20 rollouts on a vertex (one weight 1, each of the three used), the
    boundary's 50 rows and the other 130 as they were without it; boundary and vertices together may fill a round
    (2 objectives: every row a corner) but not more."""
    edges = dagger.preferences(200, 3, 1, 1, boundary=0.25)
    w = dagger.preferences(200, 3, 1, 1, boundary=0.25, vertices=0.1)
    vertex = (w == 1).any(1)
    assert vertex.sum() == 20 and ((w[vertex] == 0).sum(1) == 2).all()
    assert set(np.argwhere(w[vertex] == 1)[:, 1]) == {0, 1, 2}
    np.testing.assert_array_equal(w[~vertex], edges[~vertex])
    assert ((edges[vertex] == 0).sum(1) == 0).all()  # taken from the inside, never from the boundary's rows
    alone = dagger.preferences(200, 3, 1, 1, vertices=0.1)
    assert (alone == 1).any(1).sum() == 20 and ((alone == 0).sum(1) != 1).all()
    corners = dagger.preferences(10, 2, 1, 1, boundary=0.5, vertices=0.5)
    assert {tuple(c) for c in corners} <= {(1.0, 0.0), (0.0, 1.0)}
    ExpertConfig(dagger_boundary=0.25, dagger_vertices=0.75).check()
    with pytest.raises(ValueError, match=r"dagger_vertices=0.8: expected a fraction in \[0, 1 - dagger_boundary"):
        ExpertConfig(dagger_boundary=0.25, dagger_vertices=0.8).check()


def test_the_selection_rank_of_a_round_is_its_kept_checkpoints():
    """Under controllability the smallest ρ ranks first and the utility breaks ties; under utility the utility;
    without selection nothing (every round ties and the later is kept)."""
    evals = [{"step": 5, "score": 9.0, "rho": [0.9, 0.2]}, {"step": 10, "score": 1.0, "rho": [0.5, 0.6]}]
    assert dagger.selection_rank({"evals": evals, "best_step": 10}) == [0.5, 1.0]
    assert dagger.selection_rank({"evals": [{"step": 5, "score": 2.0}], "best_step": 5}) == [2.0]
    assert dagger.selection_rank({"evals": [], "best_step": 30}) == []
    log = [
        {"round": 1, "selection": [0.5, 1.0]},
        {"round": 2, "selection": [0.2, 9.0]},
        {"round": 3, "selection": [0.5, 1.0]},
    ]
    assert dagger.kept_round(log[:2], "best") == 1 and dagger.kept_round(log[:2], "last") == 2
    assert dagger.kept_round(log, "best") == 3  # a tie: the later round


@pytest.mark.parametrize(
    "bad, match",
    [
        ({"dagger_rounds": -1}, "dagger_rounds=-1"),
        ({"dagger_steps": 0}, "dagger_steps=0"),
        ({"dagger_trajectories": 1001}, "dagger_trajectories=1001"),
        ({"dagger_boundary": 1.5}, "dagger_boundary=1.5"),
        ({"dagger_vertices": -0.1}, "dagger_vertices=-0.1"),
        ({"dagger_keep": "first"}, "dagger_keep='first': expected one of"),
    ],
)
def test_bad_dagger_settings_are_refused_before_any_work(bad, match):
    with pytest.raises(ValueError, match=match):
        ExpertConfig(**bad).check()


def test_dagger_needs_the_recipes_behaviour_policy(tmp_path):
    """With a D4MORL file in place of the recipe's data nothing can label the expert's states: refused by name."""
    import pickle

    from test_experts import _d4morl

    p = tmp_path / "d.pkl"
    p.write_bytes(pickle.dumps(_d4morl(T=30)))
    with pytest.raises(ValueError, match="dagger_rounds needs the recipe's behaviour policy"):
        experts.train_expert(replace(TINY_RECIPE, dagger_rounds=1), tmp_path / "w", progress=False, dataset=str(p))
