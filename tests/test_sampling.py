import numpy as np
import pytest

from trex_core import experts, sampling
from trex_core.modt import MODTActor
from trex_core.sampling import SampleConfig


def test_records_and_lengths(random_episodes):
    ep = random_episodes
    assert ep.obs.shape == (4, 60, 17) and ep.rewards.shape == (4, 60, 2)
    assert (ep.lengths == 60).all() and list(ep.seeds) == [0, 1, 2, 3]
    np.testing.assert_allclose(ep.returns, ep.rewards.sum(1))


def test_batched_equals_one_at_a_time(tiny_expert):
    """Lockstep sampling with one batched forward pass gives the episodes of the one-at-a-time loop (epsilon=0)."""
    model = experts.load(tiny_expert, "halfcheetah")
    cfg = SampleConfig(m=3, T=30, epsilon=0.0)
    a = sampling.sample(MODTActor(model), "halfcheetah", [0.5, 0.5], cfg, progress=False)
    b = sampling.sample(MODTActor(model), "halfcheetah", [0.5, 0.5], cfg, batched=False, progress=False)
    np.testing.assert_allclose(a.obs, b.obs, atol=1e-4)
    np.testing.assert_allclose(a.returns, b.returns, rtol=1e-4)


def test_worker_cohorts_equal_one_process(tiny_expert):
    """Sampling in worker processes (contiguous cohorts, each with its columns of the same ε mask) gives
    the one-process episodes up to floating-point noise, in seed order; bad worker counts are named."""
    model = experts.load(tiny_expert, "halfcheetah")
    cfg = SampleConfig(m=5, T=30, epsilon=0.2, seed=3)
    a = sampling.sample(MODTActor(model), "halfcheetah", [0.5, 0.5], cfg, progress=False)
    b = sampling.sample(MODTActor(model), "halfcheetah", [0.5, 0.5], cfg, progress=False, workers=2)
    assert list(b.seeds) == list(a.seeds) == [3, 4, 5, 6, 7] and a.random.any()
    np.testing.assert_array_equal(b.random, a.random)
    np.testing.assert_allclose(b.obs, a.obs, atol=1e-4)
    np.testing.assert_allclose(b.returns, a.returns, rtol=1e-4)
    with pytest.raises(ValueError, match="workers=0"):
        sampling.sample(MODTActor(model), "halfcheetah", [0.5, 0.5], cfg, progress=False, workers=0)
    # the workers inherit the actor, so one that cannot be pickled (a closure) works too
    zero = sampling.FunctionActor(lambda obs, w: np.zeros((len(obs), 6)))
    c = sampling.sample(zero, "halfcheetah", [0.5, 0.5], cfg, progress=False, workers=3)
    d = sampling.sample(zero, "halfcheetah", [0.5, 0.5], cfg, progress=False)
    np.testing.assert_array_equal(c.actions, d.actions)
    np.testing.assert_allclose(c.obs, d.obs)


def test_precomputed_mask_is_the_per_step_draw():
    """The ε mask drawn before the first step is the sequence of per-step draws of one generator."""
    T, n, eps = 40, 6, 0.3
    rng = np.random.default_rng(11)
    per_step = np.stack([rng.random(n) < eps for _ in range(T)])
    np.testing.assert_array_equal(np.random.default_rng(11).random((T, n)) < eps, per_step)


def test_epsilon_fraction_and_seeding(tiny_expert):
    model = experts.load(tiny_expert, "halfcheetah")
    cfg = SampleConfig(m=4, T=50, epsilon=0.3, seed=7)
    a = sampling.sample(MODTActor(model), "halfcheetah", [0.25, 0.75], cfg, progress=False)
    b = sampling.sample(MODTActor(model), "halfcheetah", [0.25, 0.75], cfg, progress=False)
    assert 0.15 < a.random.mean() < 0.45
    np.testing.assert_array_equal(a.actions, b.actions)


@pytest.mark.parametrize(
    "w,msg",
    [([0.5, 0.3, 0.2], "3 entries; expected 2"), ([1.2, -0.2], "negative"), ([0.5, 0.6], "sums to 1.1")],
)
def test_bad_preference(w, msg):
    with pytest.raises(ValueError, match=msg):
        sampling.check_preference(w, 2)


@pytest.mark.parametrize("kw", [{"m": 0}, {"T": 0}, {"epsilon": 1.5}, {"epsilon": -0.1}])
def test_each_bad_sample_setting_alone_is_an_error(kw):
    actor = sampling.FunctionActor(lambda o, w: np.zeros((o.shape[0], 6)))
    cfg = sampling.SampleConfig(**{"m": 2, "T": 5, **kw})
    with pytest.raises(ValueError, match="expected m>=1, T>=1, 0<=epsilon<=1"):
        sampling.sample(actor, "halfcheetah", [0.5, 0.5], cfg, progress=False)


def test_the_nearest_grid_point_breaks_ties_to_the_lower_index_in_any_order():
    """(0.1, 0.1, 0.8) is as near to (0, 0.25, 0.75) as to (0.25, 0, 0.75): the lower index wins whichever of the
    two comes first, in float32 as in float64 (the sums are rounded before the comparison)."""
    a, b, far = [0.0, 0.25, 0.75], [0.25, 0.0, 0.75], [1.0, 0.0, 0.0]
    w = np.array([[0.1, 0.1, 0.8], [0.9, 0.05, 0.05], [0.2, 0.1, 0.7]])
    for dtype in (np.float32, np.float64):
        assert sampling.nearest(w.astype(dtype), np.array([a, b, far], dtype)).tolist() == [0, 2, 1]
        assert sampling.nearest(w.astype(dtype), np.array([b, a, far], dtype)).tolist() == [0, 2, 0]


@pytest.mark.parametrize("env", ["halfcheetah", "mo-hopper-v5"])
def test_a_rollout_on_kept_environments_is_the_rollout_on_new_ones(env, monkeypatch):
    """A finished rollout's environments are kept for the next (:data:`sampling.KEEP_IDLE`): the next builds none,
    and its episodes are those of new environments, exactly (the same computation on the same machine: each
    environment is reset with its episode's seed). The shipped expert with ε = 0.5 ends some hopper episodes
    early, so a kept environment has ended an episode before it starts the next."""
    from trex_core import envs

    model = experts.load(experts.default_path(env), env)
    w = np.full(envs.spec(env).n_obj, 1 / envs.spec(env).n_obj)
    monkeypatch.setattr(sampling, "_IDLE", {})
    fresh = sampling.rollout(MODTActor(model), env, w, [5, 6, 7], T=100, epsilon=0.5, rng_seed=1)
    built = []
    make = envs.make
    monkeypatch.setattr(envs, "make", lambda *a, **kw: built.append(a) or make(*a, **kw))
    sampling.rollout(  # the kept environments, each now with another seed
        MODTActor(model), env, w, [7, 5, 6], T=200, epsilon=0.3, rng_seed=1
    )
    assert built == [] and len(sampling._IDLE[envs.resolve(env)]) == 3
    again = sampling.rollout(MODTActor(model), env, w, [5, 6, 7], T=100, epsilon=0.5, rng_seed=1)
    for name in ("obs", "actions", "rewards", "lengths"):
        np.testing.assert_array_equal(getattr(again, name), getattr(fresh, name))
    if env == "mo-hopper-v5":
        assert (fresh.lengths < 100).any(), fresh.lengths
    monkeypatch.setattr(sampling, "KEEP_IDLE", 2)
    sampling.rollout(MODTActor(model), env, w, [1, 2, 3, 4], T=5)
    assert len(sampling._IDLE[envs.resolve(env)]) == 2  # the rest closed
