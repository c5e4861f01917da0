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
    assert envs.spec("mo-halfcheetah-v5").n_obj == 2


def test_unknown_env_lists_known():
    with pytest.raises(ValueError, match="unknown environment 'cheetah'.*halfcheetah"):
        envs.resolve("cheetah")


# -- the paper's bodies (PEDA's gears and reset noise) ----------------------------------------

PEDA_BODIES = {  # PEDA's assets/*.xml and reset_model, read by hand from its repository
    "halfcheetah": ([120, 90, 60, 120, 60, 30], 1e-3),
    "ant": ([100] * 8, 1e-3),
    "swimmer": ([300] * 2, 1e-3),
}


@pytest.mark.parametrize("name", sorted(PEDA_BODIES))
def test_bodies_are_pedas(name):
    gear, noise = PEDA_BODIES[name]
    env = envs.make(name)
    u = env.unwrapped
    np.testing.assert_array_equal(u.model.actuator_gear[:, 0], gear)
    assert u._reset_noise_scale == noise
    assert envs.body(name)["actuator_gear"] == gear and envs.body(name)["reset_noise_scale"] == noise
    # the noise as sampled: qpos within U(-c, c) of the initial pose; qvel of scale c
    dq, dv = [], []
    for seed in range(40):
        env.reset(seed=seed)
        dq.append(u.data.qpos - u.init_qpos)
        dv.append(u.data.qvel - u.init_qvel)
    dq, dv = np.array(dq), np.array(dv)
    assert np.abs(dq).max() <= noise and np.abs(dq).max() > 0.5 * noise
    assert 0.3 * noise < dv.std() < 1.5 * noise
    env.close()


def test_the_gear_changes_the_dynamics():
    """The compiled gear is what acts: the same action moves PEDA's Swimmer (gear 300) further than gear 150."""

    def dx(gear):
        env = envs.make("swimmer", gear=gear, reset_noise_scale=0.0)
        env.reset(seed=0)
        env.step(np.array([1.0, -1.0]))
        return float(np.abs(env.unwrapped.data.qvel[3:]).sum())  # the two joints' speed after one step

    assert dx(300.0) > 1.5 * dx(150.0)


@pytest.mark.parametrize(
    "kw", [{"gear": -1.0}, {"gear": float("nan")}, {"reset_noise_scale": -0.1}, {"reset_noise_scale": "big"}]
)
def test_body_options_outside_range_are_errors(kw):
    name, value = next(iter(kw.items()))
    with pytest.raises(ValueError, match=f"{name}={value!r} is outside the options"):
        envs.make("ant", **kw)


def test_check_body_names_the_difference():
    b = envs.body("ant")
    envs.check_body(b, "ant", "x")  # same body: fine
    with pytest.raises(ValueError, match=r"actuator_gear: \[150.0.*\[100.0"):
        envs.check_body({**b, "actuator_gear": [150.0] * 8}, "ant", "expert e.pt")
    with pytest.raises(ValueError, match="reset_noise_scale: 0.1 there, 0.001"):
        envs.check_body({**b, "reset_noise_scale": 0.1}, "ant", "expert e.pt")
    with pytest.raises(ValueError, match="records no body"):
        envs.check_body(None, "ant", "expert e.pt")


def test_no_passive_checker_warning_about_vector_rewards():
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = envs.make("halfcheetah")
        env.reset(seed=0)
        env.step(np.zeros(6))
    assert not [w for w in caught if "must be a float" in str(w.message)]


def test_an_env_spec_is_cached_per_id_and_accepted_everywhere():
    s = envs.spec("ant")
    assert isinstance(s, envs.EnvSpec) and (s.env_id, s.obs_dim, s.act_dim, s.n_obj) == ("trex/MO-Ant-v0", 27, 8, 2)
    assert envs.spec(s) is s and envs.spec("trex/MO-Ant-v0") is s  # cached per id
    assert envs.resolve(s) == "trex/MO-Ant-v0" and envs.short_name(s) == "ant" and envs.display_name(s) == "MO-Ant"
    assert envs.body(s) == envs.body("ant")
    assert envs.make(s).unwrapped.reward_space.shape == (2,)


def test_every_declared_environment_has_a_reader_s_name_and_others_keep_their_id():
    from trexbook.profiles import cell_title

    assert envs.display_name("mo-hopper-v5") == "MO-Hopper" and envs.display_name("mo-walker2d-v5") == "mo-walker2d-v5"
    assert cell_title("mo-hopper-v5", (0.6, 0.2, 0.2)) == "Hopper, ω = (0.6, 0.2, 0.2)"
    assert cell_title("halfcheetah", (0.5, 0.5)) == "HalfCheetah, ω = (0.5, 0.5)"


def test_vector_rewards_raise_no_scalar_reward_warning():  # gymnasium's checker warns on them (mo-hopper-v5 pages)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        e = envs.make("mo-hopper-v5")
        e.reset(seed=0)
        _, r, *_ = e.step(e.action_space.sample())
    assert r.shape == (3,)
