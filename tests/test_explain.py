"""Why this action, here? Per-state attribution from a finished cell's caches."""

import numpy as np
import pytest
from test_pipeline import PROXY, _cfg

from trex_core import cli, envs, explain, pipeline


@pytest.fixture(scope="module")
def cell(tmp_path_factory, tiny_expert):
    cfg = _cfg(tmp_path_factory.mktemp("explain"), tiny_expert, proxy_seeds=2, controls=2, proxy=PROXY)
    return pipeline.run_cell(cfg, progress=False)


def test_one_row_per_trained_cluster_with_every_action_dimension(cell):
    t = explain.explain_state(cell, episode=0, step=15)
    trained = cell.table[cell.table.policy.str.match(r"c\d+$") & cell.table.dR.notna()].policy
    assert list(t.cluster) == list(trained)
    assert {f"da{j}" for j in range(envs.spec("halfcheetah").act_dim)} <= set(t.columns)
    assert (t["ΔA"] >= 0).all() and (t["ΔA lo"] <= t["ΔA"]).all() and (t["ΔA"] <= t["ΔA hi"]).all()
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
