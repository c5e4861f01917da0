import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from trex_core import envs


@pytest.mark.parametrize("name", ["halfcheetah", "ant", "swimmer"])
def test_env_checker_and_spaces(name):
    env = envs.make(name)
    check_env(env.unwrapped, skip_render_check=True)
    assert env.unwrapped.reward_space.shape == (2,)
    assert env.spec.max_episode_steps == 500
    env.close()


@pytest.mark.parametrize("seed", [0, 1])
def test_halfcheetah_objectives(seed):
    env = envs.make("halfcheetah")
    env.reset(seed=seed)
    u = env.unwrapped
    a = np.random.default_rng(seed).uniform(-1.5, 1.5, 6)  # out of range on purpose: the env clips
    x0 = u.data.qpos[0]
    obs, r, *_ = env.step(a)
    v = (u.data.qpos[0] - x0) / (5 * u.model.opt.timestep)
    c = np.clip(a, -1, 1)
    np.testing.assert_allclose(r, [min(4, v) + 1, 4 - np.sum(c**2) + 1], rtol=1e-5)
    np.testing.assert_allclose(obs, np.concatenate([u.data.qpos[1:], u.data.qvel]), rtol=1e-6)


def test_halfcheetah_terminates_when_flipped():
    env = envs.make("halfcheetah")
    env.reset(seed=0)
    u = env.unwrapped
    qpos, qvel = u.data.qpos.copy(), u.data.qvel.copy()
    qpos[2] = np.deg2rad(80)
    u.set_state(qpos, qvel)
    assert env.step(np.zeros(6))[2]


def test_ant_objectives():
    env = envs.make("ant")
    env.reset(seed=0)
    u = env.unwrapped
    a = np.random.default_rng(0).uniform(-1, 1, 8)
    xy0 = u.get_body_com("torso")[:2].copy()
    obs, r, term, *_ = env.step(a)
    v = (u.get_body_com("torso")[:2] - xy0) / (5 * u.model.opt.timestep)
    other = 1 - 0.5 * np.sum(a**2)
    np.testing.assert_allclose(r, v + other, rtol=1e-4)
    assert obs.shape == (27,) and not term
    np.testing.assert_allclose(obs, np.concatenate([u.data.qpos[2:], u.data.qvel]), rtol=1e-6)


def test_swimmer_objectives():
    env = envs.make("swimmer")
    env.reset(seed=0)
    u = env.unwrapped
    a = np.array([0.3, -0.9])
    x0 = u.data.qpos[0]
    obs, r, *_ = env.step(a)
    v = (u.data.qpos[0] - x0) / (4 * u.model.opt.timestep)
    np.testing.assert_allclose(r, [v, 0.3 - 0.15 * np.sum(a**2)], rtol=1e-5, atol=1e-7)
    assert obs.shape == (8,)


def test_registered_ids_and_mo_gymnasium_ids():
    assert envs.resolve("halfcheetah") == "trex/MO-HalfCheetah-v0"
    assert "trex/MO-Swimmer-v0" in gym.registry
    assert envs.spec("mo-halfcheetah-v5")["n_obj"] == 2


def test_unknown_env_lists_known():
    with pytest.raises(ValueError, match="unknown environment 'cheetah'.*halfcheetah"):
        envs.resolve("cheetah")
