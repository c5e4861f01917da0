"""What a body does in D_k."""

from types import SimpleNamespace

import numpy as np
import pytest

from trex_core import motion


def test_motion_reads_only_the_steps_alive():
    obs = np.zeros((2, 4, 3))
    obs[0, :, 0], obs[1, :2, 0], obs[1, 2:, 0] = 1.0, 2.0, 9.0  # episode 1 ends after 2 steps: 9 is padding
    obs[..., 2] = 0.5
    m = motion.motion(SimpleNamespace(obs=obs, lengths=np.array([4, 2])), height=0, velocity=2)
    assert m == {
        "length": 3.0,
        "ended early": 0.5,
        "height": pytest.approx(8 / 6),
        "height max": 2.0,
        "velocity": 0.5,
    }


def test_descriptors_tell_a_fast_cluster_from_a_slow_one(random_episodes):
    """Two hand-made clusters of sub-trajectories: one where objective 1's reward is doubled and the actions are
    zero, one left as sampled; the descriptors see it, and count the sub-trajectories that hold an episode's end."""
    import dataclasses

    from trex_core import segments as seg_mod

    ep = dataclasses.replace(random_episodes, lengths=np.array([60, 60, 60, 40]))
    seg = seg_mod.split(ep, seg_mod.SegmentConfig(l=10, alpha=2))
    labels = (np.arange(len(seg)) % 2).astype(int)
    seg.rewards[labels == 0, :, 0] *= 2
    seg.actions[labels == 0] = 0
    d = motion.descriptors(ep, seg, labels, body="halfcheetah")
    assert list(d.cluster) == ["c0", "c1"] and d["size"].sum() == len(seg)
    assert d.loc[0, "R^1 per step"] > 1.5 * d.loc[1, "R^1 per step"] and d.loc[0, "action energy"] == 0
    assert {"torso height", "pitch (°)", "random actions", "ends its episode"} <= set(d.columns)
    ends = (seg.start + 10 >= ep.lengths[seg.episode]) & (ep.lengths[seg.episode] < 60)
    assert d["ends its episode"].to_numpy() @ d["size"].to_numpy() == pytest.approx(ends.sum())


@pytest.mark.parametrize("body", sorted(motion.GAIT))
def test_the_gait_columns_are_the_torso_height_and_the_forward_velocity(body):
    from trex_core import envs

    env = envs.make(body)
    obs, _ = env.reset(seed=0)
    height, velocity = motion.GAIT[body]
    for a in np.random.default_rng(0).uniform(-1, 1, (5, env.action_space.shape[0])):
        obs, *_ = env.step(a)
        data = env.unwrapped.data
        assert obs[height] == pytest.approx(data.qpos[1]) and obs[velocity] == pytest.approx(data.qvel[0])


def test_an_experts_evaluation_reports_the_gait_of_its_body():
    """A hopper that does nothing stands at its start height and does not travel; a body without a known gait gets
    returns only."""
    from trex_core import envs, experts
    from trex_core.experts.evaluation import evaluate_behaviour

    cfg = experts.ExpertConfig(env="mo-hopper-v5", eval_points=2, eval_episodes=2, T=60)
    table = evaluate_behaviour(lambda o, w: np.zeros((len(o), 3)), cfg)
    z0 = envs.make("mo-hopper-v5").unwrapped.init_qpos[1]
    assert len(table) == 3 and (table.velocity.abs() < 0.05).all()
    assert ((table["height max"] - z0).abs() < 0.02).all()
    swim = evaluate_behaviour(
        lambda o, w: np.zeros((len(o), 2)), experts.ExpertConfig(env="swimmer", eval_points=2, eval_episodes=1, T=10)
    )
    assert "velocity" not in swim and "R2" in swim


def test_cluster_names_follow_the_descriptors():
    """The start-up, the fall, then each objective's place in the cell's range (thirds); an objective whose reward
    barely differs between clusters is not named."""
    import pandas as pd

    from trex_core.motion import names

    d = pd.DataFrame(
        {
            "R^1 per step": [4.5, 2.6, 4.4, 1.0],
            "R^2 per step": [4.08, 4.07, 4.12, 4.1],
            "mean first step": [197.0, 20.0, 264.0, 300.0],
            "ends its episode": [0.0, 0.0, 0.1, 0.8],
        }
    )
    assert names(d, ("speed", "energy"), l=20) == [
        "high speed (around step 197)",
        "the start-up (around step 20)",
        "high speed (around step 264)",
        "the fall (around step 300)",
    ]
    d["R^2 per step"] = [1.0, 4.0, 2.5, 3.0]
    assert names(d, ("speed", "energy"), l=20)[0] == "high speed, low energy (around step 197)"
    assert names(d, ("speed", "energy"), l=20)[2] == "high speed, middle energy (around step 264)"
