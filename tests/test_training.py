"""The proxies' trainer: a model is built for the environment it is trained on."""

import pytest

from trex_core import envs, training
from trex_core.training import Trajectories


def test_data_of_another_environment_is_refused_by_name(random_episodes):
    """HalfCheetah's episodes (17, 6, 2) for a Swimmer model (8, 2, 2): a ValueError naming both sizes."""
    data = Trajectories.from_episodes(random_episodes)
    with pytest.raises(ValueError, match=r"sizes \(17, 6, 2\); environment trex/MO-Swimmer-v0 has \(8, 2, 2\)"):
        training.build_model(training.TrainConfig(), data, envs.spec("swimmer"))


def test_settings_added_later_stay_out_of_keys_at_their_defaults():
    """A TrainConfig at the new settings' defaults has the key of one written before they existed (the cached
    proxies and the book's records keep theirs); set, they change it."""
    from dataclasses import asdict

    from trex_core import artifacts

    cfg = training.TrainConfig(steps=40)
    later = ("lr_final", "select", "precision", "final_rows")
    before = {k: v for k, v in asdict(cfg).items() if k not in later}
    assert artifacts.key_dict(cfg) == before and artifacts.digest(cfg) == artifacts.digest(before)
    assert artifacts.digest({"proxy": cfg}) == artifacts.digest({"proxy": before})
    old_repr = repr(cfg).replace(", lr_final=1.0, select='utility', precision='float32', final_rows='all'", "")
    assert "lr_final" not in old_repr and artifacts.key_repr(cfg) == old_repr
    assert artifacts.key_repr({"p": [cfg, (1,)]}) == "{'p': [" + old_repr + ", (1,)]}"
    assert "lr_final=0.1" in artifacts.key_repr(training.TrainConfig(steps=40, lr_final=0.1))
    for changed in ({"precision": "bfloat16"}, {"final_rows": "states"}):
        assert artifacts.digest(training.TrainConfig(steps=40, **changed)) != artifacts.digest(before)
    for changed in ({"lr_final": 0.1}, {"select": "controllability"}):
        other = training.TrainConfig(steps=40, **changed)
        assert artifacts.key_dict(other) == {**before, **changed} and artifacts.digest(other) != artifacts.digest(cfg)


def test_the_learning_rate_warms_up_then_stays_or_decays_to_lr_final():
    const = training.TrainConfig(steps=100, warmup=10)
    decay = training.TrainConfig(steps=100, warmup=10, lr_final=0.1)
    for cfg in (const, decay):
        assert training.lr_factor(cfg, 0) == pytest.approx(0.1) and training.lr_factor(cfg, 9) == pytest.approx(1)
    assert {training.lr_factor(const, s) for s in range(10, 101)} == {1.0}
    f = [training.lr_factor(decay, s) for s in range(10, 101)]
    assert f[0] == pytest.approx(1) and f[-1] == pytest.approx(0.1) and all(a >= b for a, b in zip(f, f[1:]))
    assert training.lr_factor(decay, 55) == pytest.approx(0.55)  # half way: the cosine's mid-point


@pytest.mark.parametrize("bad", [{"lr_final": 0.0}, {"lr_final": 1.5}, {"select": "returns"}])
def test_bad_schedule_or_selection_is_refused(bad, random_episodes):
    cfg = training.TrainConfig(**bad)  # built as read, refused before any work
    with pytest.raises(ValueError, match=f"modt.{next(iter(bad))}="):
        cfg.check("modt.")
    with pytest.raises(ValueError, match=f"^{next(iter(bad))}="):
        training.train(training.Trajectories.from_episodes(random_episodes), "halfcheetah", cfg, progress=False)


def test_controllability_is_each_weights_rank_correlation_with_its_return():
    W = [[0, 1], [0.5, 0.5], [1, 0]]
    assert training.controllability(W, [[0, 3], [1, 2], [2, 1]]) == pytest.approx([1, 1])
    assert training.controllability(W, [[2, 3], [1, 2], [0, 2]]) == pytest.approx([-1, 0.866], abs=1e-3)
    assert training.controllability(W, [[1, 5], [1, 4], [1, 3]]) == [0.0, 1.0]  # R^1 does not move


def test_selection_by_controllability_keeps_the_checkpoint_whose_returns_follow_the_weights(random_episodes):
    """Every evaluation logs each objective's ρ over the selection preferences; the kept step is the one of best
    (min ρ, utility), which the utility selection on the same run need not keep. Too few selection preferences
    are refused before any training."""
    import numpy as np
    from conftest import TINY

    data = Trajectories.from_episodes(random_episodes)
    prefs = [[0.0, 1.0], [0.25, 0.75], [0.5, 0.5], [0.75, 0.25], [1.0, 0.0]]
    cfg = training.TrainConfig(**{**TINY.__dict__, "steps": 40, "eval_every": 10, "select": "controllability"})
    _, log = training.train(data, "halfcheetah", cfg, prefs, T=30, progress=False)
    evals = log["evals"]
    assert [len(e["rho"]) for e in evals] == [2, 2, 2, 2]
    best = max(evals, key=lambda e: (min(e["rho"]), e["score"]))
    assert log["best_step"] == best["step"] and log["best_rank"] == [min(best["rho"]), best["score"]]
    for e in evals:
        np.testing.assert_allclose(e["rho"], training.controllability(prefs, e["returns"]))
    with pytest.raises(ValueError, match="at least three that vary every weight"):
        training.train(data, "halfcheetah", cfg, prefs[:2], T=30, progress=False)
