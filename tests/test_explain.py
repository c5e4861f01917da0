"""Why this action, here? Per-state attribution from a finished cell's caches."""

import numpy as np
import pytest
from test_pipeline import PROXY, _cfg

from trex_core import cli, envs, explain, pipeline


@pytest.fixture(scope="module")
def cell(tmp_path_factory, tiny_expert):
    cfg = _cfg(tmp_path_factory.mktemp("explain"), tiny_expert, proxy_seeds=2, controls=2, proxy=PROXY)
    return pipeline.run_cell(cfg, progress=False)


@pytest.mark.slow
def test_one_row_per_trained_cluster_with_every_action_dimension(cell):
    t = explain.explain_state(cell, episode=0, step=15)
    trained = cell.table[cell.table.policy.str.match(r"c\d+$") & cell.table.dR.notna()].policy
    assert list(t.cluster) == list(trained)
    assert {f"da{j}" for j in range(envs.spec("halfcheetah").act_dim)} <= set(t.columns)
    assert (t["ΔA"] >= 0).all() and (t["ΔA lo"] <= t["ΔA"]).all() and (t["ΔA"] <= t["ΔA hi"]).all()
    assert (t["ΔA lo"] >= 0).all()  # a mean of norms: its interval is clipped at 0
    assert t["in cluster"].dtype == bool and t["beyond control"].notna().all()


def test_a_state_outside_d_k_is_named(cell):
    with pytest.raises(ValueError, match=r"episode 0, step 999: D_k has episodes 0..2 and episode 0 has steps 0..39"):
        explain.explain_state(cell, episode=0, step=999)
    with pytest.raises(ValueError, match=r"episode 7, step 0: D_k has episodes 0..2"):
        explain.explain_state(cell, episode=7, step=0)


def test_the_command_line_reads_the_cell_and_writes_a_figure(cell, tiny_expert, capsys):
    c = cell.config
    argv = ["explain-state", "--env", "halfcheetah", "--expert", str(tiny_expert), "--runs", c.runs]
    argv += ["--m", "3", "--T", "40", "--l", "10", "--alpha", "2", "--cluster-k-min", "2", "--cluster-k-max", "3"]
    argv += ["--cluster-n-init", "2", "--report-episodes", "2", "--min-train-segments", "2", "--proxy-seeds", "2"]
    argv += ["--controls", "2", "--proxy-n-layer", "1", "--proxy-n-embd", "16", "--proxy-context", "10"]
    argv += ["--proxy-steps", "10", "--proxy-eval-every", "5", "--proxy-select-episodes", "1", "--proxy-warmup", "2"]
    assert cli.main([*argv, "--episode", "1", "--step", "3"]) == 0
    out = capsys.readouterr().out
    assert "ΔA control" in out and (cell.directory / "attribution" / "state_e1_t3.png").exists()
    assert cli.main([*argv, "--episode", "1", "--step", "3", "--seed", "5"]) == 2  # a cell never run
    assert "run `trex pla` with the same options first" in capsys.readouterr().err
    assert np.isfinite(explain.explain_state(cell, 1, 3)["ΔA"]).all()


def _manoeuvre_cell(tmp_path, seeds=2, controls=3):
    """A hand-built cell: in episodes 0-1 (cluster c0 alone) the body is in a recognisable state (obs[0] = +4) and
    takes a distinctive action (a[0] = +0.9); elsewhere obs[0] is near 0 and a[0] = -0.5. Proxies trained on it as
    the pipeline would (π_k, π_c and controls per seed), saved where a cell keeps them."""
    from types import SimpleNamespace

    from trex_core import artifacts, proxies, segments, training
    from trex_core.sampling import Episodes

    rng = np.random.default_rng(0)
    m, T, spec = 6, 40, envs.spec("halfcheetah")
    obs = rng.normal(0, 0.3, (m, T, spec.obs_dim)).astype(np.float32)
    act = rng.uniform(-0.2, 0.2, (m, T, spec.act_dim)).astype(np.float32)
    obs[:2, :, 0], act[:2, :, 0], act[2:, :, 0] = 4.0, 0.9, -0.5
    rewards = np.ones((m, T, 2), np.float32)
    eps = Episodes(
        obs,
        act,
        rewards,
        np.zeros((m, T), bool),
        np.full(m, T),
        np.array([0.5, 0.5], np.float32),
        np.arange(m),
        spec.env_id,
    )
    seg = segments.split(eps, segments.SegmentConfig(l=10, alpha=2))
    labels = np.minimum(seg.episode // 2, 2)  # c0: episodes 0-1, c1: 2-3, c2: 4-5
    jobs, _ = proxies.plan(labels, seeds=seeds, controls=controls, cell_seed=0, min_train=2)
    cfg = training.TrainConfig(
        n_layer=1, n_embd=32, context=10, steps=150, eval_every=0, warmup=10, lr=1e-3, dropout=0.0
    )
    shared = training.Conditioning.fit(training.Trajectories.from_segments(seg))
    (tmp_path / "policies").mkdir()
    for j in jobs:
        model, _ = training.train(
            training.Trajectories.from_segments(seg.subset(j.keep)),
            spec,
            proxies.seeded(cfg, j.replicate),
            progress=False,
            conditioning=shared,
        )
        artifacts.save_checkpoint(tmp_path / "policies" / f"{j.name}.pt", model.checkpoint())
    clusters = SimpleNamespace(labels=labels, sizes=np.bincount(labels))
    return SimpleNamespace(
        config=SimpleNamespace(proxy_method="retrain"),
        directory=tmp_path,
        episodes=eps,
        segments=seg,
        clusters=clusters,
        returns={j.name: None for j in jobs},
    )


@pytest.fixture(scope="module")
def manoeuvre(tmp_path_factory):
    """The hand-built cell of :func:`_manoeuvre_cell`, trained once for the tests that read it."""
    return _manoeuvre_cell(tmp_path_factory.mktemp("manoeuvre"))


@pytest.mark.slow
def test_the_cluster_that_alone_holds_a_manoeuvre_is_named_where_it_is_needed(manoeuvre):
    """At a state of the manoeuvre only removing c0 changes the action beyond its random removals; at an ordinary
    state it does not stand out."""
    cell = manoeuvre
    here = explain.explain_state(cell, episode=0, step=25).set_index("cluster")
    assert here.loc["c0", "beyond control"] and here.loc["c0", "in cluster"]
    assert here["ΔA"].idxmax() == "c0" and here.loc["c0", "da0"] < -0.5  # without it, a[0] falls from +0.9
    assert not here.loc[["c1", "c2"], "beyond control"].any()
    elsewhere = explain.explain_state(cell, episode=3, step=25).set_index("cluster")
    assert not elsewhere.loc["c0", "beyond control"]


def test_the_manoeuvre_is_where_the_actions_depend_on_its_cluster(manoeuvre):
    """Over every state of D_k: removing c0 changes the action beyond control mostly inside its own sub-trajectories,
    and the states whose actions depend most on one cluster are the manoeuvre's, naming c0."""
    cell = manoeuvre
    dep = explain.dependence(cell)
    assert len(dep) == len(cell.segments) * cell.segments.obs.shape[1] * 3
    s = explain.summary(dep).set_index("cluster")
    assert s.loc["c0", "beyond control inside"] > 0.5 > 0.1 > s.loc["c0", "beyond control outside"]
    top = explain.top_states(dep, 3)
    assert len(top) == 3 and (top.cluster == "c0").all() and (top.episode < 2).all()


def test_interval_of_action_changes_is_clipped_at_zero():
    """Three seeds' changes with a wide spread: the t-interval's lower end (mean - 4.30 sd/√3) is below 0, which
    no mean of norms can be; it is reported as 0, the upper end unchanged."""
    x = np.array([0.01, 0.02, 0.09])
    lo, hi = explain._t_interval(x)
    half = 4.302653 * x.std(ddof=1) / np.sqrt(3)
    assert lo == 0.0 and hi == pytest.approx(x.mean() + half, rel=1e-6)
    assert explain._t_interval(np.array([0.5, 0.51, 0.52]))[0] > 0.45  # a tight spread keeps its lower end
