import pickle
from dataclasses import replace

import numpy as np
import pytest

from trex_core import artifacts, behaviour, experts
from trex_core.behaviour import BehaviourConfig, CAPQLConfig
from trex_core.experts import ExpertConfig
from trex_core.training import TrainConfig

TINY_RECIPE = ExpertConfig(
    env="halfcheetah",
    behaviour=BehaviourConfig(
        env="halfcheetah",
        learner="capql",
        capql=CAPQLConfig(steps=300, learning_starts=100, chunk=150, batch_size=32, net_arch=(32, 32)),
    ),
    n_trajectories=3,
    T=30,
    modt=TrainConfig(n_layer=1, n_embd=16, context=10, steps=10, eval_every=5, select_episodes=1, warmup=2),
    eval_points=3,
    eval_episodes=1,
)


def _d4morl(n=3, T=25, obs=17, act=6):
    rng = np.random.default_rng(0)
    out = []
    for _ in range(n):
        w = rng.dirichlet([1, 1])
        out.append(
            {
                "observations": rng.normal(size=(T, obs)),
                "actions": rng.uniform(-1, 1, (T, act)),
                "next_observations": rng.normal(size=(T, obs)),
                "raw_rewards": rng.uniform(0, 1, (T, 2)),
                "preference": np.tile(w, (T, 1)),
                "terminals": np.arange(T) == T - 1,
            }
        )
    return out


def test_d4morl_loader_reads_the_layout(tmp_path):
    data = _d4morl()
    p = tmp_path / "halfcheetah_expert_uniform.pkl"
    p.write_bytes(pickle.dumps(data))
    tr = experts.load_d4morl(p)
    assert tr.obs.shape == (3, 25, 17) and tr.rtg.shape == (3, 25, 2)
    np.testing.assert_allclose(tr.returns, [d["raw_rewards"].sum(0) for d in data], rtol=1e-5)
    np.testing.assert_allclose(tr.rtg[:, 0], tr.returns * tr.preference, rtol=1e-5)


def test_d4morl_loader_names_what_is_wrong():
    data = _d4morl()
    del data[1]["raw_rewards"]
    with pytest.raises(ValueError, match=r"trajectory 1 lacks key\(s\) \['raw_rewards'\]"):
        experts.load_d4morl(data)
    data = _d4morl()
    data[0]["actions"] = data[0]["actions"][:-3]
    with pytest.raises(ValueError, match="trajectory 0: actions has 22 rows, observations has 25"):
        experts.load_d4morl(data)


def test_hypervolume_2d_3d_and_reference():
    assert experts.hypervolume([[1, 3], [2, 2], [3, 1]]) == pytest.approx(6.0)
    assert experts.hypervolume([[1, 1], [2, 2]]) == pytest.approx(4.0)  # dominated point adds nothing
    assert experts.hypervolume([[1, 1, 1], [2, 0.5, 1]]) == pytest.approx(1 + 0.5)
    assert experts.hypervolume([[-1, -2]], ref=[-3, -3]) == pytest.approx(2.0)
    assert experts.hypervolume([[-1, -2]]) == 0.0  # negative returns against the origin
    with pytest.raises(ValueError, match=r"reference point \[0.0, 0.0, 0.0\] has 3 entries; the points have 2"):
        experts.hypervolume([[1, 2]], ref=[0, 0, 0])

    ref = experts.reference_point("mo-halfcheetah-v5", np.array([[100.0, -50.0], [200.0, -10.0]]))
    np.testing.assert_allclose(ref, [90.0, -54.0])
    np.testing.assert_array_equal(experts.reference_point("ant", np.ones((2, 2))), [0.0, 0.0])


@pytest.mark.slow
def test_tiny_recipe_end_to_end_and_resume(tmp_path):
    """CAPQL -> dataset in the D4MORL layout -> MODT(P) -> evaluation, then a rerun that redoes nothing."""
    model, info = experts.train_expert(TINY_RECIPE, tmp_path, progress=False)
    assert (tmp_path / "behaviour" / "behaviour.pt").exists()
    tr = experts.load_d4morl(tmp_path / "dataset" / "dataset.pkl")
    assert tr.obs.shape[0] == 3 and info["dataset"]["trajectories"] == 3
    assert len(info["evaluation"]) == 3 + 2 and "expert" in info["hypervolume"]
    # the preference -> return regression of the target returns was fitted on the dataset
    assert model.return_intercept.abs().sum() > 0
    # the card says how CAPQL collected its data, and the probe of each chunk (2 chunks of 150 steps)
    assert info["training"]["behaviour_collector"] == behaviour.capql.COLLECTOR
    assert [p["step"] for p in info["training"]["behaviour_probes"]] == [150, 300]
    assert info["training"]["behaviour_exported_step"] in (150, 300)
    stamp = (tmp_path / "modt" / "expert.pt").stat().st_mtime_ns
    experts.train_expert(TINY_RECIPE, tmp_path, progress=False)
    assert (tmp_path / "modt" / "expert.pt").stat().st_mtime_ns == stamp
    # each step is a stage keyed by its settings and the step before: another MODT budget retrains the MODT only
    # (with a warning naming its stage), a longer behaviour budget trains on and collects a new dataset
    behaviour_stamp = (tmp_path / "behaviour" / "behaviour.pt").stat().st_mtime_ns
    dataset_stamp = (tmp_path / "dataset" / "dataset.pkl").stat().st_mtime_ns
    longer_modt = replace(TINY_RECIPE, modt=replace(TINY_RECIPE.modt, steps=12))
    with pytest.warns(UserWarning, match="modt holds results not computed with these settings"):
        _, card = experts.train_expert(longer_modt, tmp_path, progress=False)
    assert card["training"]["modt_steps"] == 12 and (tmp_path / "modt" / "expert.pt").stat().st_mtime_ns != stamp
    assert (tmp_path / "behaviour" / "behaviour.pt").stat().st_mtime_ns == behaviour_stamp
    assert (tmp_path / "dataset" / "dataset.pkl").stat().st_mtime_ns == dataset_stamp
    longer = replace(
        longer_modt, behaviour=replace(TINY_RECIPE.behaviour, capql=replace(TINY_RECIPE.behaviour.capql, steps=450))
    )
    with pytest.warns(UserWarning, match="dataset holds results not computed with these settings"):
        _, card = experts.train_expert(longer, tmp_path, progress=False)
    assert [p["step"] for p in card["training"]["behaviour_probes"]] == [150, 300, 450]
    assert (tmp_path / "dataset" / "dataset.pkl").stat().st_mtime_ns != dataset_stamp


@pytest.mark.slow
def test_an_expert_selected_by_controllability_on_a_grid(tmp_path):
    """``select_points`` gives MODT(P)'s selection the simplex grid and ``modt.select='controllability'`` keeps the
    checkpoint of best (min ρ, utility): every logged evaluation has one ρ per objective over the grid's three
    preferences. The grid is part of the MODT stage's key: the same dataset, another MODT."""
    cfg = replace(TINY_RECIPE, select_points=3, modt=replace(TINY_RECIPE.modt, select="controllability"))
    _, card = experts.train_expert(cfg, tmp_path, progress=False)
    evals = card["training"]["modt_evals"]
    assert [len(e["returns"]) for e in evals] == [3, 3] and [len(e["rho"]) for e in evals] == [2, 2]
    assert card["training"]["modt_best_step"] == max(evals, key=lambda e: (min(e["rho"]), e["score"]))["step"]
    assert card["recipe"]["select_points"] == 3
    dataset = (tmp_path / "dataset" / "dataset.pkl").stat().st_mtime_ns
    with pytest.warns(UserWarning, match="modt holds results not computed with these settings"):
        _, card = experts.train_expert(replace(cfg, select_points=4), tmp_path, progress=False)
    assert (tmp_path / "dataset" / "dataset.pkl").stat().st_mtime_ns == dataset
    assert [len(e["returns"]) for e in card["training"]["modt_evals"]] == [4, 4]
    with pytest.raises(ValueError, match="select_points=1: expected 0"):
        replace(cfg, select_points=1).check()
    with pytest.raises(ValueError, match="select_points=2 with modt.select='controllability'"):
        replace(cfg, select_points=2).check()


@pytest.mark.parametrize("env", ["halfcheetah", "ant", "swimmer", "mo-hopper-v5"])
def test_every_shipped_expert_loads_on_its_body(env):
    """The paper's three bodies and the three-objective hopper: a missing or broken expert fails here."""
    model = experts.load(experts.default_path(env), env)
    assert experts.card(env)["model"]["state_dim"] == model.cfg.state_dim


class _Exploit:
    def __reduce__(self):
        import os

        return (os.system, ("touch pwned_by_d4morl",))


def test_d4morl_loader_refuses_a_crafted_pickle(tmp_path, monkeypatch):
    import pickle

    monkeypatch.chdir(tmp_path)
    p = tmp_path / "evil.pkl"
    p.write_bytes(pickle.dumps([{"observations": _Exploit()}]))
    with pytest.raises(
        artifacts.ArtifactError, match=r"cannot read dataset .*evil.pkl: refused global (posix|os)\.system"
    ):
        experts.load_d4morl(p)
    assert not (tmp_path / "pwned_by_d4morl").exists()


@pytest.mark.parametrize("env", ["halfcheetah", "ant", "swimmer", "mo-hopper-v5"])
def test_the_recipe_table_is_the_shipped_experts_recipe(env):
    """`trex expert train --env <env>` starts from the recipe the shipped expert was trained with (its card)."""
    from dataclasses import asdict

    assert asdict(ExpertConfig(**experts.card(env)["recipe"])) == asdict(experts.default_config(env))


def test_dataset_reset_seeds_are_apart_from_every_other_kind():
    from trex_core import seeding

    first = seeding.seeds("dataset", TINY_RECIPE.dataset_seed)
    data = experts.recipe.collect_dataset(lambda o, w, **kw: np.zeros((len(o), 6)), TINY_RECIPE)
    assert len(data) == TINY_RECIPE.n_trajectories
    dataset = range(first, first + TINY_RECIPE.n_trajectories)
    kinds = {k: range(seeding.seeds(k), seeding.seeds(k) + 1000) for k in seeding.BASES if k != "dataset"}
    seeding.check_disjoint({"dataset": dataset, **kinds})


@pytest.mark.parametrize("n", [0, 1001])
def test_a_dataset_larger_than_its_seed_range_is_refused_before_any_work(n):
    """Dataset seed d's episodes reset on 400 000 + 1000 d onwards: more than 1000 trajectories would share
    reset seeds with dataset seed d + 1."""
    with pytest.raises(ValueError, match=rf"n_trajectories={n}: expected a number in \[1, 1000\]"):
        ExpertConfig(n_trajectories=n).check()
