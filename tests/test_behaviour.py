import json

import numpy as np
import pytest
import torch

from trex_core import artifacts, behaviour, envs
from trex_core.behaviour import (
    ARSConfig,
    BehaviourConfig,
    GaussianPolicy,
    PopulationPolicy,
    PPOConfig,
    PreferenceConditioned,
    population,
)
from trex_core.behaviour import ars as ars_learner
from trex_core.behaviour import ppo as ppo_learner

TINY_ARS = BehaviourConfig(env="swimmer", learner="ars", ars=ARSConfig(steps=900, chunk=150, grid=3))
TINY_PPO = BehaviourConfig(
    env="ant",
    learner="ppo",
    ppo=PPOConfig(steps=512, chunk=256, net_arch=(16,), n_envs=2, n_steps=64, batch_size=64, epochs=2),
)


def test_unknown_learner_is_named():
    with pytest.raises(ValueError, match=r"behaviour.learner='dqn': expected one of \['capql', 'ars', 'ppo'\]"):
        BehaviourConfig(learner="dqn").check()


def test_a_runs_key_holds_its_learners_settings_only_and_names_the_body():
    # a run's key holds its own learner's settings and the body (a run on another body is another run)
    key = BehaviourConfig(env="ant", learner="capql", ars=ARSConfig(grid=5, delta_std=0.5)).key()
    assert set(key) == {"env", "learner", "seed", "capql", "body"}
    assert set(key["capql"]) == {"steps", "chunk", "gamma", "alpha", "net_arch", "learning_starts", "batch_size"}
    assert key["body"]["actuator_gear"] == [100.0] * 8
    ars = BehaviourConfig(env="swimmer", learner="ars").key()
    assert (
        ars["learner"] == "ars" and set(ars) == {"env", "learner", "seed", "ars", "body"} and ars["ars"]["grid"] == 11
    )
    ppo = BehaviourConfig(env="ant", learner="ppo").key()
    assert ppo["ppo"]["gamma"] == 0.99 and ppo["ppo"]["n_envs"] == 8 and ppo["ppo"]["net_arch"] == [256, 256]
    cur = PPOConfig(steps=1000, curriculum=0.5)
    assert BehaviourConfig(env="halfcheetah", ppo=cur).key()["ppo"]["curriculum"] == 0.5
    assert (
        cur.concentration(0) == 20.0
        and cur.concentration(250) == pytest.approx(20**0.5)
        and cur.concentration(900) == 1.0
    )
    assert PPOConfig().concentration(10) == 1.0
    # a dict (as read from a card) rebuilds the nested settings
    again = BehaviourConfig(**{"env": "ant", "learner": "ppo", "ppo": {"n_envs": 2, "net_arch": [16]}})
    assert again.ppo == PPOConfig(n_envs=2, net_arch=(16,))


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


@pytest.mark.slow
def test_ars_population_trains_resumes_and_starts_afresh_on_other_settings(tmp_path):
    pop, run = behaviour.train(TINY_ARS, tmp_path), tmp_path / "behaviour"
    meta = artifacts.load_json(run / "behaviour.json")
    assert meta["step"] == 900 and [p["w"] for p in meta["policies"]] == [[0.0, 1.0], [0.5, 0.5], [1.0, 0.0]]
    assert len(meta["chunks"]) == 1 and len(meta["chunks"][0]["probe_R"]) == 3
    assert behaviour.collector(meta) == ars_learner.COLLECTOR
    # each kept policy is at least as good as ARS's zero initial policy at its own preference
    assert all(p["best_score"] >= p["initial_score"] for p in meta["policies"])
    # and the exported population acts, at each ω, with the policy whose probe return is best for ω
    R = np.array([p["best_R"] for p in meta["policies"]])
    obs = np.ones((1, 8))
    for w in ([0.0, 1.0], [0.3, 0.7], [0.5, 0.5], [1.0, 0.0]):
        j = int(np.argmax(R @ np.array(w)))
        np.testing.assert_allclose(pop(obs, np.array(w)), np.clip(pop.W[j].numpy() @ obs[0], -1, 1)[None], rtol=1e-5)
    # a run killed after the second policy resumes at the third and keeps the first two
    (run / "behaviour.pt").unlink()
    (run / "policy_02.pt").unlink()
    meta["policies"], meta["step"] = meta["policies"][:2], 600
    artifacts.save_json(run / "behaviour.json", meta)
    again = behaviour.train(TINY_ARS, tmp_path)
    torch.testing.assert_close(again.W[:2], pop.W[:2])
    assert artifacts.load_json(run / "behaviour.json")["step"] == 900
    # other settings (an ARS budget included: it is split over the grid) are another run: the stage is emptied,
    # with a warning naming it, and trained afresh
    for other in (ARSConfig(steps=900, chunk=150, grid=5), ARSConfig(steps=1200, chunk=150, grid=3)):
        with pytest.warns(UserWarning, match="behaviour holds results not computed with these settings"):
            behaviour.train(BehaviourConfig(env="swimmer", learner="ars", ars=other), tmp_path)
        meta = artifacts.load_json(run / "behaviour.json")
        assert len(meta["policies"]) == other.grid and meta["step"] == other.steps // other.grid * other.grid
        assert not (run / f"policy_{other.grid:02d}.pt").exists()


def test_ars_population_needs_two_objectives():
    with pytest.raises(ValueError, match="grid must be >= 2"):
        ars_learner.grid("swimmer", ARSConfig(grid=1))


def test_preference_conditioned_env_appends_the_preference_and_scalarises():
    env = PreferenceConditioned(envs.make("ant"), seed=3)
    obs, _ = env.reset(seed=0)
    w = env.w
    assert obs.shape == env.observation_space.shape == (29,) and np.all(obs[-2:] == w) and np.isclose(w.sum(), 1)
    raw = envs.make("ant")
    raw.reset(seed=0)
    a = np.full(8, 0.3)
    o, r, *_ = env.step(a)
    ro, rr, *_ = raw.step(a)
    np.testing.assert_allclose(o[:-2], ro)
    assert r == pytest.approx(float(w @ rr))
    ws = {tuple(env.reset()[0][-2:]) for _ in range(5)}
    assert len(ws) == 5  # a new ω every episode
    again = PreferenceConditioned(envs.make("ant"), seed=3)
    assert np.all(again.reset(seed=0)[0][-2:] == w)  # seeded
    # training-time termination: the torso outside the healthy z range (here: above it) ends the episode
    env.unwrapped.set_state(np.r_[0.0, 0.0, 2.0, env.unwrapped.init_qpos[3:]], env.unwrapped.init_qvel)
    assert env.step(np.zeros(8))[2]
    lenient = PreferenceConditioned(envs.make("ant"), terminate_unhealthy=False)
    lenient.reset(seed=0)
    lenient.unwrapped.set_state(np.r_[0.0, 0.0, 2.0, lenient.unwrapped.init_qpos[3:]], lenient.unwrapped.init_qvel)
    assert not lenient.step(np.zeros(8))[2]
    assert not PreferenceConditioned(envs.make("swimmer")).terminate_unhealthy  # no is_healthy: nothing to end


@pytest.mark.slow
def test_ppo_trains_exports_resumes_and_starts_afresh_on_other_settings(tmp_path):
    policy, run = behaviour.train(TINY_PPO, tmp_path), tmp_path / "behaviour"
    assert isinstance(policy, GaussianPolicy)
    meta = artifacts.load_json(run / "behaviour.json")
    assert meta["step"] == 512 and [c["step"] for c in meta["chunks"]] == [256, 512]
    assert behaviour.collector(meta) == ppo_learner.COLLECTOR
    best = int(np.argmax([c["probe_score"] for c in meta["chunks"]]))
    assert meta["exported_step"] == meta["chunks"][best]["step"]
    # the exported torch policy is PPO's: same deterministic action on the normalised s ⊕ ω
    from stable_baselines3 import PPO

    model = PPO.load(str(run / "ppo_resume.zip"), device="cpu")
    last = ppo_learner.export(model, _norm(run), "ant", TINY_PPO.ppo)
    rng = np.random.default_rng(0)
    obs, w = rng.normal(size=(5, 27)).astype(np.float32), np.array([0.3, 0.7], np.float32)
    x = np.concatenate([obs, np.tile(w, (5, 1))], 1)
    x = np.clip((x - last.obs_mean.numpy()) / np.sqrt(last.obs_var.numpy() + 1e-8), -10, 10)
    np.testing.assert_allclose(last(obs, w), model.predict(x, deterministic=True)[0], atol=1e-5)
    assert not np.allclose(last(obs, w, stochastic=True), last(obs, w))
    q = behaviour.load_policy(policy.checkpoint())
    assert isinstance(q, GaussianPolicy)
    np.testing.assert_allclose(q(obs, w), policy(obs, w))
    # a longer budget resumes from the last chunk; a budget below the step reached is an error before any work
    longer = BehaviourConfig(env="ant", learner="ppo", ppo=PPOConfig(**{**TINY_PPO.ppo.__dict__, "steps": 768}))
    behaviour.train(longer, tmp_path)
    assert [c["step"] for c in artifacts.load_json(run / "behaviour.json")["chunks"]] == [256, 512, 768]
    shorter = BehaviourConfig(env="ant", learner="ppo", ppo=PPOConfig(**{**TINY_PPO.ppo.__dict__, "steps": 256}))
    with pytest.raises(ValueError, match=r"holds a run at step 768; this run's budget steps=256 is below it"):
        behaviour.train(shorter, tmp_path)
    assert (run / "ppo_resume.zip").exists()
    # other settings are another run: the stage is emptied, with a warning naming it, and trained afresh
    other = PPOConfig(**{**TINY_PPO.ppo.__dict__, "epochs": 3})
    with pytest.warns(UserWarning, match="behaviour holds results not computed with these settings"):
        behaviour.train(BehaviourConfig(env="ant", learner="ppo", ppo=other), tmp_path)
    meta = artifacts.load_json(run / "behaviour.json")
    assert [c["step"] for c in meta["chunks"]] == [256, 512] and meta["config"]["ppo"]["epochs"] == 3


def _norm(run_dir):
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    norm = VecNormalize(DummyVecEnv([lambda: PreferenceConditioned(envs.make("ant"))]))
    ppo_learner.load_norm(run_dir / "ppo_norm.npz", norm)
    return norm


def test_the_curriculum_concentrates_the_preferences_at_the_centre():
    from trex_core import envs

    env = PreferenceConditioned(envs.make("swimmer"), seed=0)
    env.concentration = 20.0
    near = [env.reset(seed=i)[0][-2] for i in range(200)]
    env.concentration = 1.0
    uniform = [env.reset(seed=i)[0][-2] for i in range(200)]
    assert np.std(near) < 0.1 < np.std(uniform) and abs(np.mean(near) - 0.5) < 0.03


def test_a_curriculum_from_a_corner_starts_there_and_ends_uniform(tmp_path):
    """A curriculum from the forward-speed corner. α = (c n m)^(1 - f): at the start the mean preference is the
    centre m, at the curriculum's end every α_i is 1; a centre that does not fit the body's objectives is an error
    before any training."""
    from trex_core import envs
    from trex_core.behaviour import ppo as ppo_learner

    cur = PPOConfig(steps=1000, curriculum=0.5, curriculum_centre=(0.8, 0.1, 0.1))
    start = cur.concentration(0, 3)
    np.testing.assert_allclose(start / start.sum(), [0.8, 0.1, 0.1])
    np.testing.assert_allclose(cur.concentration(500, 3), 1.0)
    env = PreferenceConditioned(envs.make("mo-hopper-v5"), seed=0)
    env.concentration = start
    w = np.array([env.reset(seed=i)[0][-3:] for i in range(200)])
    assert abs(w[:, 0].mean() - 0.8) < 0.03 and w[:, 0].min() > 0.5
    with pytest.raises(ValueError, match=r"curriculum_centre \(0\.8, 0\.1, 0\.1\): expected 2 positive weights"):
        ppo_learner.train("swimmer", cur, 0, {}, tmp_path / "run")
    assert not (tmp_path / "run").exists()


def test_ppo_population_acts_with_the_member_best_for_the_preference():
    from trex_core.behaviour.population import PPOPopulation

    grid = [[0.0, 1.0], [0.5, 0.5], [1.0, 0.0]]
    p = PPOPopulation(obs_dim=2, n_obj=2, act_dim=1, net_arch=(4,), preferences=grid, low=[-1.0], high=[1.0])
    for k, m in enumerate(p.members):  # member k acts k / 4 whatever the state
        torch.nn.init.zeros_(m.action_net.weight)
        torch.nn.init.constant_(m.action_net.bias, k / 4)
    p.returns[:] = torch.tensor([[0.0, 10.0], [8.0, 8.0], [6.0, 1.0]])
    obs = np.ones((4, 2))
    w = np.array([[0.1, 0.9], [0.6, 0.4], [1.0, 0.0], [0.15, 0.85]])
    np.testing.assert_allclose(p(obs, w)[:, 0], [0.0, 0.25, 0.25, 0.0])
    q = behaviour.load_policy(p.checkpoint())
    assert isinstance(q, PPOPopulation) and q.dims["kind"] == "ppo-population"
    np.testing.assert_allclose(q(obs, w), p(obs, w))
    # each member sees its own ω_j, the preference it was trained at, not the query's
    seen = []
    p.members[1].register_forward_pre_hook(lambda m, args: seen.append(np.asarray(args[1])))
    p(obs[:1], np.array([0.6, 0.4]))
    np.testing.assert_allclose(seen[0], [0.5, 0.5])


def test_on_a_common_scale_the_reward_and_the_choice_weigh_returns_divided_by_the_scale():
    from trex_core.behaviour.population import PPOPopulation

    s = np.array([2.0, 0.5])
    env = PreferenceConditioned(envs.make("swimmer"), preference=[0.25, 0.75], scale=s)
    raw = envs.make("swimmer")
    env.reset(seed=0)
    raw.reset(seed=0)
    a = np.array([0.5, -0.3])
    r = env.step(a)[1]
    rr = raw.step(a)[1]
    assert r == pytest.approx(float(np.array([0.25, 0.75]) @ (rr / s)))  # the same simulation, so the same floats
    grid = [[0.0, 1.0], [1.0, 0.0]]
    p = PPOPopulation(2, 2, 1, (4,), grid, [-1.0], [1.0], scale=[10.0, 1.0])
    p.returns[:] = torch.tensor([[0.0, 1.0], [6.0, 0.0]])
    raw_choice = PPOPopulation(2, 2, 1, (4,), grid, [-1.0], [1.0])
    raw_choice.returns[:] = p.returns
    # at (0.3, 0.7): ω·R is 0.7 and 1.8 (member 1), ω·(R/s) is 0.7 and 0.18 (member 0); at (0.9, 0.1) both pick 1
    w = torch.tensor([[0.3, 0.7], [0.9, 0.1]])
    assert p.select(w).tolist() == [0, 1] and raw_choice.select(w).tolist() == [1, 1]
    q = behaviour.load_policy(p.checkpoint())
    assert q.dims["scale"] == [10.0, 1.0] and q.select(w).tolist() == [0, 1]


def test_corner_settings_without_a_warm_started_population_are_an_error():
    for bad in ({"warm_steps": 128}, {"payoff_scale": True}, {"payoff_scale": True, "grid": 3}):
        with pytest.raises(ValueError, match="expected them with a population that starts from its corners"):
            PPOConfig(**bad).check()


@pytest.mark.slow
def test_a_population_on_a_common_scale_starts_from_its_corners_whatever_the_jobs(tmp_path):
    """With ``payoff_scale`` the corners train first; s is each objective's range over their kept returns (over
    the ranges' mean); the
    member at (0.5, 0.5) starts from the corner best for ω·(R/s), trains ``warm_steps``, and the population
    chooses by ω·(R/s). Trained two at a time it is the population trained in order (the same starts, scale,
    steps and kept chunks: one torch thread in both)."""
    settings = {"steps": 3 * 256, "chunk": 256, "grid": 3, "warm_start": True, "warm_steps": 128, "payoff_scale": True}
    tiny = PPOConfig(**{**TINY_PPO.ppo.__dict__, **settings})
    cfg = BehaviourConfig(env="swimmer", learner="ppo", ppo=tiny)
    torch.set_num_threads(1)
    try:
        policy = behaviour.train(cfg, tmp_path / "order")
        behaviour.train(cfg, tmp_path / "jobs", jobs=2)
    finally:
        torch.set_num_threads(2)
    metas = [json.loads((tmp_path / d / "behaviour" / "behaviour.json").read_text()) for d in ("order", "jobs")]
    meta = metas[0]
    corners = np.array([meta["policies"][0]["best_R"], meta["policies"][2]["best_R"]])
    s = (corners.max(0) - corners.min(0)) / (corners.max(0) - corners.min(0)).mean()
    np.testing.assert_allclose(meta["scale"], s, rtol=1e-6)
    best = [0, 2][int(np.argmax(corners / s @ [0.5, 0.5]))]
    assert [m["start"] for m in meta["policies"]] == [None, meta["policies"][best]["w"], None]
    member = json.loads((tmp_path / "order" / "behaviour" / "member_01" / "behaviour.json").read_text())
    assert member["step"] == 128 and member["config"]["start"] == best
    assert metas[1]["scale"] == meta["scale"] and metas[1]["policies"] == meta["policies"]
    np.testing.assert_allclose(policy.scale.numpy(), s, rtol=1e-6)
    assert behaviour.collector(meta) == population.SCALED_POPULATION_COLLECTOR


def test_members_measured_on_several_episodes_choose_scale_and_start_by_those_returns(tmp_path):
    """With ``member_episodes`` each member's R_j is the mean of that many deterministic episodes of
    ``member_T`` steps at its ω_j on the "member returns" seeds (rolled out here again from the member's exported
    policy: the same returns); the scale, the warm start and the population's choice use it; the training probe
    stays in the card as ``probe_R``; a second run measures nothing again."""
    from trex_core import sampling, seeding

    settings = {"steps": 3 * 256, "chunk": 256, "grid": 3, "warm_start": True, "payoff_scale": True}
    tiny = PPOConfig(**{**TINY_PPO.ppo.__dict__, **settings, "member_episodes": 3, "member_T": 40})
    cfg = BehaviourConfig(env="swimmer", learner="ppo", ppo=tiny, seed=5)
    policy = behaviour.train(cfg, tmp_path)
    run = tmp_path / "behaviour"
    meta = json.loads((run / "behaviour.json").read_text())
    first = seeding.seeds("member returns", 5)
    for j, m in enumerate(meta["policies"]):
        member = behaviour.load_policy(torch.load(run / f"member_{j:02d}" / "behaviour.pt", weights_only=True))
        actor = sampling.FunctionActor(lambda o, w: member(o, w))
        ep = sampling.rollout(actor, envs.resolve("swimmer"), m["w"], [first, first + 1, first + 2], T=40)
        assert ep.lengths.tolist() == [40, 40, 40]
        np.testing.assert_allclose(m["best_R"], ep.returns.mean(0), rtol=1e-5, atol=1e-6)
        assert m["best_R"] != m["probe_R"]  # the probe is one episode of the body's 1000 steps
    corners = np.array([meta["policies"][0]["best_R"], meta["policies"][2]["best_R"]])
    s = (corners.max(0) - corners.min(0)) / (corners.max(0) - corners.min(0)).mean()
    np.testing.assert_allclose(meta["scale"], s, rtol=1e-6)
    best = [0, 2][int(np.argmax(corners / s @ [0.5, 0.5]))]
    assert meta["policies"][1]["start"] == meta["policies"][best]["w"]
    np.testing.assert_allclose(policy.returns.numpy(), [m["best_R"] for m in meta["policies"]], rtol=1e-6)
    stamp = (run / "member_01" / "behaviour.json").stat().st_mtime_ns
    behaviour.train(cfg, tmp_path)
    assert (run / "member_01" / "behaviour.json").stat().st_mtime_ns == stamp


@pytest.mark.parametrize(
    "bad", [{"member_episodes": 3}, {"grid": 3, "member_T": 500}, {"grid": 3, "member_episodes": -1}]
)
def test_member_episodes_need_a_population_and_member_T_needs_them(bad):
    with pytest.raises(ValueError, match="member_episodes"):
        PPOConfig(**bad).check()


def test_a_fixed_preference_is_every_episodes_preference():
    env = PreferenceConditioned(envs.make("swimmer"), seed=3, preference=[0.25, 0.75])
    assert {tuple(env.reset(seed=i)[0][-2:]) for i in range(4)} == {(0.25, 0.75)}


def test_ppo_population_trains_each_member_at_its_preference_and_resumes(tmp_path):
    tiny = PPOConfig(**{**TINY_PPO.ppo.__dict__, "steps": 3 * 256, "chunk": 256, "grid": 3})
    cfg = BehaviourConfig(env="swimmer", learner="ppo", ppo=tiny)
    policy = behaviour.train(cfg, tmp_path)
    run = tmp_path / "behaviour"
    meta = json.loads((run / "behaviour.json").read_text())
    assert [m["w"] for m in meta["policies"]] == [[0.0, 1.0], [0.5, 0.5], [1.0, 0.0]]
    assert meta["step"] == 3 * 256 and len(meta["chunks"]) == 1
    for j, m in enumerate(meta["policies"]):  # probed and kept at its own ω_j alone
        log = json.loads((run / f"member_{j:02d}" / "behaviour.json").read_text())
        assert [len(c["probe_R"]) for c in log["chunks"]] == [1]
        assert m["best_score"] == pytest.approx(float(np.dot(m["w"], m["best_R"])))
    np.testing.assert_allclose(policy.returns.numpy(), [m["best_R"] for m in meta["policies"]])
    again = behaviour.load_policy(torch.load(run / "behaviour.pt", weights_only=True))
    obs = np.zeros((2, envs.spec("swimmer").obs_dim))
    np.testing.assert_allclose(again(obs, np.array([0.3, 0.7])), policy(obs, np.array([0.3, 0.7])))
    stamp = (run / "member_00" / "behaviour.pt").stat().st_mtime_ns
    behaviour.train(cfg, tmp_path)  # finished members are not retrained
    assert (run / "member_00" / "behaviour.pt").stat().st_mtime_ns == stamp


@pytest.mark.slow
def test_a_population_trained_two_members_at_a_time_is_the_one_trained_in_order(tmp_path):
    """``jobs=2`` trains the members in two processes, each with the member's own seed and folder: the same
    logs (keys, steps, kept chunk) as in order, and the same weights up to float reassociation (the workers run
    one torch thread; the tolerance is far below one Adam step's change at lr 3e-4)."""
    tiny = PPOConfig(**{**TINY_PPO.ppo.__dict__, "steps": 3 * 256, "chunk": 256, "grid": 3})
    cfg = BehaviourConfig(env="swimmer", learner="ppo", ppo=tiny)
    torch.set_num_threads(1)
    try:
        behaviour.train(cfg, tmp_path / "order")
        behaviour.train(cfg, tmp_path / "jobs", jobs=2)
    finally:
        torch.set_num_threads(2)
    for j in range(3):
        logs = [
            json.loads((tmp_path / d / "behaviour" / f"member_{j:02d}" / "behaviour.json").read_text())
            for d in ("order", "jobs")
        ]
        assert logs[0]["config"] == logs[1]["config"] and logs[0]["step"] == logs[1]["step"] == 256
        assert logs[0]["exported_step"] == logs[1]["exported_step"]
        a, b = (
            torch.load(tmp_path / d / "behaviour" / f"member_{j:02d}" / "behaviour.pt", weights_only=True)
            for d in ("order", "jobs")
        )
        for k in a["model"]:
            torch.testing.assert_close(a["model"][k], b["model"][k], atol=1e-5, rtol=1e-4)


def test_jobs_must_be_positive_before_any_work(tmp_path, capsys):
    from trex_core import cli

    assert cli.main(["expert", "train", "--env", "swimmer", "--jobs", "0", "--workdir", str(tmp_path / "x")]) == 2
    assert "--jobs 0: expected a positive number" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_a_warm_started_member_starts_from_the_best_corner_for_its_preference(tmp_path):
    """With ``warm_start`` the corners train first and the member at (0.5, 0.5) starts from the corner whose kept
    return is best at (0.5, 0.5): after one chunk its weights are near that corner's last chunk and far from a
    fresh start's."""
    from stable_baselines3 import PPO

    tiny = PPOConfig(**{**TINY_PPO.ppo.__dict__, "steps": 3 * 256, "chunk": 256, "grid": 3, "warm_start": True})
    behaviour.train(BehaviourConfig(env="swimmer", learner="ppo", ppo=tiny), tmp_path)
    run = tmp_path / "behaviour"
    meta = json.loads((run / "behaviour.json").read_text())
    corners = {0: np.asarray(meta["policies"][0]["best_R"]), 2: np.asarray(meta["policies"][2]["best_R"])}
    best = max(corners, key=lambda i: float(np.dot([0.5, 0.5], corners[i])))
    assert [m["start"] for m in meta["policies"]] == [None, meta["policies"][best]["w"], None]
    assert json.loads((run / "member_01" / "behaviour.json").read_text())["config"]["start"] == best

    def weights(d):
        sd = PPO.load(str(d / "ppo_resume.zip"), device="cpu").policy.state_dict()
        return torch.cat([v.flatten() for k, v in sd.items() if k.startswith("mlp_extractor.policy_net")])

    warm = weights(run / "member_01")
    fresh = PPOConfig(**{**tiny.__dict__, "warm_start": False})
    behaviour.train(BehaviourConfig(env="swimmer", learner="ppo", ppo=fresh), tmp_path / "fresh")
    cold = weights(tmp_path / "fresh" / "behaviour" / "member_01")
    source = weights(run / f"member_{best:02d}")
    assert (warm - source).norm() < 0.5 * (cold - source).norm()


def test_a_ppo_populations_card_names_it():
    card = {"recipe": {"behaviour": {"learner": "ppo", "ppo": {"grid": 3}}}}
    assert behaviour.learner_label(card) == "PPO population"
    assert behaviour.learner_label({"recipe": {"behaviour": {"learner": "ppo", "ppo": {"grid": 0}}}}) == "PPO"
    meta = {"config": {"learner": "ppo", "ppo": {"grid": 3}}}
    assert behaviour.collector(meta) == population.POPULATION_COLLECTOR != ppo_learner.COLLECTOR


@pytest.mark.slow
def test_a_worker_stops_when_the_run_that_started_it_is_stopped(tmp_path):
    """A run stopped by a signal to its own process (``kill``, not Ctrl-C, which reaches the workers too) must not
    leave its workers training on: the resumed run would train the same members (or proxies: the cells' workers
    start with the same set-up, backends.worker_init) in the same folders."""
    import os
    import subprocess
    import sys
    import time

    script = tmp_path / "run.py"
    script.write_text(
        "import multiprocessing as mp, os, sys, time\n"
        "from concurrent.futures import ProcessPoolExecutor\n"
        "from trex_core import backends\n"
        "def task(path):\n"
        "    open(path, 'w').write(str(os.getpid()))\n"
        "    time.sleep(600)\n"
        "if __name__ == '__main__':\n"
        "    pool = ProcessPoolExecutor(1, mp_context=mp.get_context('spawn'), initializer=backends.worker_init,\n"
        "                               initargs=(os.getpid(),))\n"
        "    pool.submit(task, sys.argv[1])\n"
        "    time.sleep(600)\n"
    )
    pid_file = tmp_path / "worker.pid"
    run = subprocess.Popen([sys.executable, str(script), str(pid_file)])
    try:
        for _ in range(600):
            if pid_file.exists() and pid_file.read_text():
                break
            time.sleep(0.1)
        worker = int(pid_file.read_text())
        run.kill()
        run.wait()
        for _ in range(100):
            try:
                os.kill(worker, 0)
            except ProcessLookupError:
                break
            time.sleep(0.1)
        else:
            os.kill(worker, 9)
            pytest.fail(f"worker {worker} still ran 10 s after its run was stopped")
    finally:
        run.kill()


def test_a_run_cached_before_the_common_scale_settings_existed_keeps_its_key(tmp_path):
    """Settings added later stay out of a run's key at their defaults: the grid-4 Hopper population recorded in
    ``records/experts`` (its stage key written before ``warm_steps`` and ``payoff_scale`` existed) is still the run
    its command names, so its members are not trained again; set, the new settings make another run."""
    from pathlib import Path

    from trex_core import cache
    from trex_core.experts import default_config

    record = Path(__file__).parents[1] / "records" / "experts" / "mo-hopper-v5-grid4" / "behaviour" / "key.json"
    cfg = default_config("mo-hopper-v5").behaviour
    cfg.ppo = PPOConfig(grid=4, steps=8_192_000)  # the command's: every other PPO setting at its default
    (tmp_path / "behaviour").mkdir()
    (tmp_path / "behaviour" / "key.json").write_text(record.read_text())
    assert cache.Stage(tmp_path, "behaviour", cfg.stage_key()).reused
    scaled = PPOConfig(**{**cfg.ppo.__dict__, "warm_start": True, "payoff_scale": True})
    assert "payoff_scale" in BehaviourConfig(env=cfg.env, ppo=scaled).key()["ppo"]
    assert "payoff_scale" not in cfg.key()["ppo"]


def test_the_recorded_grid5_population_is_the_run_its_command_names(tmp_path):
    """``records/experts/mo-hopper-v5-grid5`` holds finished members: its stage key is the key of the command its
    README gives, so copied into a work directory they are reused; its members' logs hold the measured returns
    the population chose by."""
    from pathlib import Path

    from trex_core import cache
    from trex_core.experts import default_config

    record = Path(__file__).parents[1] / "records" / "experts" / "mo-hopper-v5-grid5" / "behaviour"
    cfg = default_config("mo-hopper-v5").behaviour
    settings = dict(grid=5, steps=12_288_000, warm_start=True, payoff_scale=True, warm_steps=409_600)
    cfg.ppo = PPOConfig(**settings, member_episodes=5, member_T=500)  # the README's command, the rest defaults
    (tmp_path / "behaviour").mkdir()
    (tmp_path / "behaviour" / "key.json").write_text((record / "key.json").read_text())
    assert cache.Stage(tmp_path, "behaviour", cfg.stage_key()).reused
    meta = json.loads((record / "behaviour.json").read_text())
    for j, m in enumerate(meta["policies"]):
        log = json.loads((record / f"member_{j:02d}" / "behaviour.json").read_text())
        assert len(log["member_R"]["returns"]) == 5 and log["member_R"]["T"] == 500
        np.testing.assert_allclose(m["best_R"], np.mean(log["member_R"]["returns"], axis=0))
        assert (record / f"member_{j:02d}" / "behaviour.pt").exists()


def test_the_recorded_nearest_population_is_the_grid5_run_with_its_second_pass(tmp_path):
    """``records/experts/mo-hopper-v5-grid5-nearest`` is the grid-5 run plus ``improve`` and ``choice`` (the shipped
    expert's behaviour population): its stage key is that command's; its log names the two members trained again,
    from the member that beat them, and holds their measured returns, which beat the first runs' at their own
    preferences (both kept)."""
    from pathlib import Path

    from trex_core import cache, sampling
    from trex_core.experts import default_config

    records = Path(__file__).parents[1] / "records" / "experts"
    record = records / "mo-hopper-v5-grid5-nearest" / "behaviour"
    cfg = default_config("mo-hopper-v5").behaviour  # the shipped expert's recipe is this command's
    settings = dict(grid=5, steps=12_288_000, warm_start=True, payoff_scale=True, warm_steps=409_600)
    settings |= dict(member_episodes=5, member_T=500, improve=0.1, choice="nearest")
    assert cfg.ppo == PPOConfig(**settings)
    (tmp_path / "behaviour").mkdir()
    (tmp_path / "behaviour" / "key.json").write_text((record / "key.json").read_text())
    assert cache.Stage(tmp_path, "behaviour", cfg.stage_key()).reused
    meta = json.loads((record / "behaviour.json").read_text())
    first = json.loads((records / "mo-hopper-v5-grid5" / "behaviour" / "behaviour.json").read_text())["policies"]
    ws, s = sampling.simplex_grid(5, 3), np.asarray(meta["scale"])
    improved = [j for j, m in enumerate(meta["policies"]) if "improvement" in m]
    assert improved == [6, 9]
    for j in improved:
        m = meta["policies"][j]
        log = json.loads((record / f"member_{j:02d}_improved" / "behaviour.json").read_text())
        assert log["config"]["improved"] is True and m["improvement"]["from"] == ws[log["config"]["start"]].tolist()
        np.testing.assert_allclose(m["best_R"], np.mean(log["member_R"]["returns"], axis=0))
        assert m["first_R"] == first[j]["best_R"] and m["improvement"]["kept"]
        assert ws[j] @ (np.asarray(m["best_R"]) / s) > ws[j] @ (np.asarray(m["first_R"]) / s)
        assert (record / f"member_{j:02d}_improved" / "behaviour.pt").exists()


def test_the_nearest_choice_acts_with_the_member_trained_nearest_to_the_preference():
    """With choice "nearest" the member of nearest ω_j acts, whatever the returns say (here the last member's
    are best everywhere); halfway between two grid points the lower j acts; the checkpoint keeps the rule, and a
    population of the best-return rule keeps the checkpoint it always had (no "choice" entry)."""
    from trex_core.behaviour.population import PPOPopulation

    grid = [[0.0, 1.0], [0.5, 0.5], [1.0, 0.0]]
    p = PPOPopulation(2, 2, 1, (4,), grid, [-1.0], [1.0], choice="nearest")
    p.returns[:] = torch.tensor([[0.0, 1.0], [1.0, 1.0], [10.0, 10.0]])
    w = torch.tensor([[0.2, 0.8], [0.6, 0.4], [0.75, 0.25], [0.9, 0.1]])
    assert p.select(w).tolist() == [0, 1, 1, 2]
    q = behaviour.load_policy(p.checkpoint())
    assert q.dims["choice"] == "nearest" and q.select(w).tolist() == [0, 1, 1, 2]
    best = PPOPopulation(2, 2, 1, (4,), grid, [-1.0], [1.0])
    best.returns[:] = p.returns
    assert "choice" not in best.dims and best.select(w).tolist() == [2, 2, 2, 2]
    with pytest.raises(ValueError, match="choice='closest': expected one of"):
        PPOPopulation(2, 2, 1, (4,), grid, [-1.0], [1.0], choice="closest")


@pytest.mark.parametrize(
    "bad, match",
    [
        ({"improve": 0.1, "grid": 3}, "expected them with a population that starts from its corners"),
        ({"improve": 1.0, "grid": 3, "warm_start": True}, r"behaviour.ppo.improve=1.0: expected a number in \[0, 1\)"),
        ({"improve": -0.1, "grid": 3, "warm_start": True}, r"improve=-0.1: expected a number in"),
        ({"choice": "closest", "grid": 3}, "choice='closest': expected one of"),
        ({"choice": "nearest"}, r"choice='nearest': expected it with a population \(grid >= 2"),
    ],
)
def test_bad_improve_and_choice_settings_are_named(bad, match):
    with pytest.raises(ValueError, match=match):
        PPOConfig(**bad).check()


def test_members_beaten_at_their_own_preference_train_again_from_the_member_that_beats_them(tmp_path, monkeypatch):
    """With ``improve`` a member j whose ω_j·(R_j/s) falls short of the best member's at ω_j by more than the
    fraction trains once more at ω_j from that member's last chunk (``member_<j>_improved``, its own seed and
    key) and replaces j only when it then scores better at ω_j. The members' first returns are set here so that
    both middle members are beaten (member 1's second run, really trained, beats its first; member 2's is set
    worse than its first); the population loads the kept runs' weights, counts every run's steps, acts with the
    nearest member, and a second run trains nothing again."""
    from trex_core import sampling

    set_R = {(1, False): [-1e4, -1e4], (2, False): [-5e3, -5e3], (2, True): [-9e3, -9e3]}
    real = population._member
    calls = []

    def member(args):
        j, kept = real(args)
        calls.append((j, args[5][4]))
        return j, {**kept, "best_R": set_R.get((j, args[5][4]), kept["best_R"])}

    monkeypatch.setattr(population, "_member", member)
    settings = dict(steps=4 * 256, chunk=256, grid=4, warm_start=True, warm_steps=128, improve=0.1, choice="nearest")
    cfg = BehaviourConfig(env="swimmer", learner="ppo", ppo=PPOConfig(**{**TINY_PPO.ppo.__dict__, **settings}))
    policy = behaviour.train(cfg, tmp_path)
    run = tmp_path / "behaviour"
    meta = json.loads((run / "behaviour.json").read_text())
    ws = sampling.simplex_grid(4, 2)
    first = np.array([set_R.get((j, False), meta["policies"][j]["best_R"]) for j in range(4)])
    s = np.asarray(meta["scale"])
    U = ws @ (first / s).T
    assert sorted(j for j, again in calls if again) == [1, 2]
    for j in (1, 2):
        log = json.loads((run / f"member_{j:02d}_improved" / "behaviour.json").read_text())
        assert log["config"]["start"] == int(U[j].argmax()) and log["config"]["improved"] is True
        assert log["step"] == 128
    one, two = meta["policies"][1], meta["policies"][2]
    assert one["improvement"]["kept"] is True and one["first_R"] == set_R[(1, False)]
    assert one["improvement"]["from"] == ws[int(U[1].argmax())].tolist()
    assert one["best_R"] == one["improvement"]["R"] != set_R[(1, False)]
    assert two["improvement"] == {"from": ws[int(U[2].argmax())].tolist(), "R": set_R[(2, True)], "kept": False}
    assert two["best_R"] == set_R[(2, False)] and "first_R" not in two
    assert all("improvement" not in meta["policies"][j] for j in (0, 3))
    for j, folder in ((1, "member_01_improved"), (2, "member_02")):
        saved = artifacts.load_checkpoint(run / folder / "behaviour.pt")["model"]
        for k, v in policy.members[j].state_dict().items():
            torch.testing.assert_close(v, saved[k])
    assert meta["step"] == 2 * 256 + 2 * 128 + 2 * 128
    assert policy.choice == "nearest" and behaviour.load_policy(policy.checkpoint()).choice == "nearest"
    assert "trains again from it; at ω, the policy trained at the grid ω nearest" in behaviour.collector(meta)
    calls.clear()
    behaviour.train(cfg, tmp_path)
    assert json.loads((run / "behaviour.json").read_text())["policies"] == meta["policies"]


def test_an_ars_probe_of_several_episodes_keeps_the_policy_by_their_mean(tmp_path, monkeypatch):
    """probe_episodes: each probe is that many episodes of distinct reset seeds (the first the one-episode probe's),
    and what a policy is kept and chosen by is their mean; at its default the key is the one-episode run's."""
    seen = []
    real = ars_learner.sampling.rollout

    def spy(actor, env_id, w, seeds, **kw):
        seen.append(list(seeds))
        return real(actor, env_id, w, seeds, **kw)

    monkeypatch.setattr(ars_learner.sampling, "rollout", spy)
    cfg = BehaviourConfig(env="swimmer", learner="ars", ars=ARSConfig(steps=300, chunk=150, grid=2, probe_episodes=3))
    behaviour.train(cfg, tmp_path)
    meta = artifacts.load_json(tmp_path / "behaviour" / "behaviour.json")
    probes = [s for s in seen if len(s) == 3]
    assert len(probes) == 2 * 2 and all(len(set(s)) == 3 for s in probes)  # 2 policies x (initial + 1 chunk)
    one = [s for s in seen if len(s) == 1]
    assert not one or all(s[0] not in {x for p in probes for x in p[1:]} for s in one)
    assert probes[0] == probes[1] != probes[2] == probes[3]  # the same seeds for every probe of a policy
    assert all(len(p["best_R"]) == 2 for p in meta["policies"])
    assert "probe_episodes" not in BehaviourConfig(env="swimmer", learner="ars").key()["ars"]
    assert cfg.key()["ars"]["probe_episodes"] == 3
