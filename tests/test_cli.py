import argparse
import json
from dataclasses import replace

import pandas as pd
import pytest

from trex_core import cli

SMALL = [
    "--m",
    "3",
    "--T",
    "40",
    "--l",
    "10",
    "--alpha",
    "2",
    "--cluster-k-max",
    "3",
    "--cluster-n-init",
    "2",
    "--proxy-n-layer",
    "1",
    "--proxy-n-embd",
    "16",
    "--proxy-context",
    "10",
    "--proxy-steps",
    "6",
    "--proxy-eval-every",
    "3",
    "--proxy-select-episodes",
    "1",
    "--report-episodes",
    "2",
    "--min-train-segments",
    "2",
    "--quiet",
]


#: a MODT(P) of a few steps on 20-step episodes, for the recipe end to end
TINY_MODT = "--T 20 --modt-n-layer 1 --modt-n-embd 16 --modt-context 5 --modt-steps 4 --modt-eval-every 2".split()


def test_help_documents_every_option(capsys):
    with pytest.raises(SystemExit):
        cli.main(["pla", "--help"])
    out = capsys.readouterr().out
    for opt in (
        "--preference",
        "--m",
        "--epsilon",
        "--T",
        "--l",
        "--alpha",
        "--cluster-k-min",
        "--proxy-steps",
        "--seed",
    ):
        assert opt in out
    assert "Probability of a uniformly random action" in out and "(default: 0.05)" in out


def test_the_command_list_imports_none_of_the_heavy_libraries():
    """``trex --help`` builds no command's options, so it imports neither torch nor scikit-learn nor MuJoCo."""
    import subprocess
    import sys

    code = (
        "import sys\nfrom trex_core import cli\ntry:\n    cli.main(['--help'])\nexcept SystemExit:\n    pass\n"
        "print(sorted({'torch', 'sklearn', 'mujoco', 'gymnasium', 'pandas'} & set(sys.modules)))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert "expert" in out and out.strip().endswith("[]"), out


@pytest.mark.slow
def test_pla_writes_table_and_figures(tmp_path, tiny_expert, capsys):
    rc = cli.main(
        [
            "pla",
            "--env",
            "halfcheetah",
            "--preference",
            "0.25",
            "0.75",
            "--expert",
            str(tiny_expert),
            "--runs",
            str(tmp_path),
            *SMALL,
        ]
    )
    assert rc == 0
    out = tmp_path / "halfcheetah" / "0.25-0.75" / "seed0" / "attribution"
    for f in ("table.csv", "pca.png", "silhouette.png", "tradeoff.png"):
        assert (out / f).stat().st_size > 0
    first = capsys.readouterr().out
    assert "RAS" in first and "resumed" not in first
    assert set(pd.read_csv(out / "table.csv").policy) >= {"expert", "original", "c0", "c1"}
    (out.parent / "policies" / "c0.s0.pt.sha256").unlink()  # one proxy to train again
    assert (
        cli.main(
            ["pla", "--env", "halfcheetah", "--preference", "0.25", "0.75", "--expert", str(tiny_expert)]
            + ["--runs", str(tmp_path), *SMALL]
        )
        == 0
    )
    said = capsys.readouterr().out.split("resumed: ")[1]
    n = len(list((out.parent / "policies").glob("*.pt")))
    assert said.startswith(f"sampling, segments, encoding, clustering, expert evaluation, policies ({n - 1} of {n})")


@pytest.mark.parametrize(
    "args,msg",
    [
        (["--preference", "0.7", "0.7"], "sums to 1.4"),
        (["--preference", "1"], "has 1 entry; expected 2"),
        (["--env", "hopper"], "unknown environment 'hopper'"),
        (["--l", "5", "--alpha", "6"], "l=5 <= overlap alpha=6"),
        (["--sample-workers", "0"], "sample_workers=0; expected at least 1 each"),
    ],
)
def test_bad_input_is_a_clear_error(tmp_path, tiny_expert, capsys, args, msg):
    rc = cli.main(["pla", "--expert", str(tiny_expert), "--runs", str(tmp_path), *SMALL, *args])
    assert rc == 2 and msg in capsys.readouterr().err
    assert not any(tmp_path.iterdir())


def test_expert_eval(tmp_path, tiny_expert, capsys):
    rc = cli.main(
        [
            "expert",
            "eval",
            "--env",
            "halfcheetah",
            "--expert",
            str(tiny_expert),
            "--out",
            str(tmp_path),
            "--eval-points",
            "3",
            "--eval-episodes",
            "1",
            "--T",
            "20",
        ]
    )
    assert rc == 0 and (tmp_path / "front.png").exists()
    assert len(pd.read_csv(tmp_path / "evaluation.csv")) == 5  # (0,1), (0.5,0.5), (1,0) + the paper's other two
    assert "hypervolume" in capsys.readouterr().out


def test_expert_eval_reference_point_and_body_warning(tmp_path, tiny_expert, capsys):
    import torch

    from trex_core import envs

    rc = cli.main(["expert", "eval", "--expert", str(tiny_expert), "--out", str(tmp_path), "--hv-ref", "0", "0", "0"])
    assert (
        rc == 2
        and "--hv-ref [0.0, 0.0, 0.0] has 3 entries; trex/MO-HalfCheetah-v0 has 2 objectives" in capsys.readouterr().err
    )
    other = tmp_path / "other_body.pt"
    ckpt = torch.load(tiny_expert, weights_only=True)
    torch.save({**ckpt, "body": {**envs.body("halfcheetah"), "reset_noise_scale": 0.1}}, other)
    args = ["--out", str(tmp_path), "--eval-points", "2", "--eval-episodes", "1", "--T", "10", "--hv-ref", "-1", "-1"]
    rc = cli.main(["expert", "eval", "--expert", str(other), *args])
    out = capsys.readouterr()
    assert rc == 0 and "WARNING: expert" in out.err and "reset_noise_scale: 0.1 there, 0.001" in out.err
    assert "reference point [-1.0, -1.0]" in out.out


def test_pla_refuses_an_expert_of_another_body(tmp_path, tiny_expert, capsys):
    import torch

    from trex_core import envs

    other = tmp_path / "other_body.pt"
    ckpt = torch.load(tiny_expert, weights_only=True)
    torch.save({**ckpt, "body": {**envs.body("halfcheetah"), "actuator_gear": [150.0] * 6}}, other)
    rc = cli.main(["pla", "--env", "halfcheetah", "--expert", str(other), "--runs", str(tmp_path / "runs")])
    assert rc == 2 and "trained on another body" in capsys.readouterr().err
    nobody = tmp_path / "no_body.pt"
    torch.save({k: v for k, v in ckpt.items() if k != "body"}, nobody)
    rc = cli.main(["pla", "--env", "halfcheetah", "--expert", str(nobody), "--runs", str(tmp_path / "runs")])
    assert rc == 2 and "records no body" in capsys.readouterr().err


def test_expert_eval_rejects_a_grid_off_the_simplex(tmp_path, tiny_expert, capsys):
    rc = cli.main(
        ["expert", "eval", "--expert", str(tiny_expert), "--out", str(tmp_path), "--preferences", "0.5,0.5", "0.5,0.6"]
    )
    assert rc == 2 and "[0.5, 0.6] sums to 1.1" in capsys.readouterr().err


def test_expert_train_rejects_a_bad_dataset(tmp_path, capsys):
    bad = tmp_path / "bad.pkl"
    bad.write_bytes(b"garbage")
    rc = cli.main(["expert", "train", "--env", "halfcheetah", "--dataset", str(bad), "--workdir", str(tmp_path / "w")])
    assert rc == 2 and "cannot read dataset" in capsys.readouterr().err


@pytest.mark.slow
def test_expert_train_tiny_budget(tmp_path, capsys):
    # Swimmer's default behaviour learner is the ARS population
    rc = cli.main(
        [
            "expert",
            "train",
            "--env",
            "swimmer",
            "--workdir",
            str(tmp_path),
            "--behaviour-ars-steps",
            "600",
            "--behaviour-ars-chunk",
            "100",
            "--behaviour-ars-grid",
            "3",
            "--n-trajectories",
            "2",
            *TINY_MODT,
            "--eval-points",
            "2",
            "--eval-episodes",
            "1",
        ]
    )
    assert rc == 0 and "hypervolume" in capsys.readouterr().out
    card = json.loads((tmp_path / "card.json").read_text())
    assert card["recipe"]["behaviour"]["learner"] == "ars" and card["recipe"]["behaviour"]["ars"]["grid"] == 3
    assert card["training"]["behaviour_collector"].startswith("sb3-contrib ARS")
    assert len(card["training"]["behaviour_probes"]) == 1
    assert [p["w"][0] for p in card["training"]["behaviour_population"]] == [0.0, 0.5, 1.0]


@pytest.mark.slow
def test_expert_train_tiny_budget_ppo(tmp_path, capsys):
    # Ant's default behaviour learner is PPO
    rc = cli.main(
        [
            "expert",
            "train",
            "--env",
            "ant",
            "--workdir",
            str(tmp_path),
            "--behaviour-ppo-steps",
            "256",
            "--behaviour-ppo-chunk",
            "128",
            "--behaviour-ppo-n-envs",
            "2",
            "--behaviour-ppo-n-steps",
            "64",
            "--behaviour-ppo-batch-size",
            "64",
            "--behaviour-ppo-epochs",
            "1",
            "--behaviour-ppo-net-arch",
            "16",
            "--n-trajectories",
            "2",
            *TINY_MODT,
            "--eval-points",
            "2",
            "--eval-episodes",
            "1",
        ]
    )
    assert rc == 0 and "hypervolume" in capsys.readouterr().out
    card = json.loads((tmp_path / "card.json").read_text())
    b = card["recipe"]["behaviour"]
    assert (b["learner"], b["ppo"]["net_arch"], b["ppo"]["chunk"]) == ("ppo", [16], 128)
    assert card["training"]["behaviour_collector"].startswith("stable-baselines3 PPO")
    assert len(card["training"]["behaviour_probes"]) == 2 and card["training"]["behaviour_exported_step"] in (128, 256)


def test_expert_train_rejects_an_unknown_learner(tmp_path, capsys):
    rc = cli.main(["expert", "train", "--env", "swimmer", "--workdir", str(tmp_path), "--behaviour-learner", "sarsa"])
    assert rc == 2 and "behaviour.learner='sarsa': expected one of" in capsys.readouterr().err


def test_expert_train_learner_defaults_per_environment():
    from trex_core import experts
    from trex_core.cli import build_parser
    from trex_core.experts.commands import config as _expert_config

    for env, learner in (("swimmer", "ars"), ("ant", "ppo"), ("halfcheetah", "ppo"), ("mo-hopper-v5", "ppo")):
        cfg = _expert_config(build_parser().parse_args(["expert", "train", "--env", env]))
        assert cfg.behaviour.learner == learner and cfg == experts.default_config(env)
    assert experts.default_config("halfcheetah").behaviour.ppo.curriculum == 0.5  # the shipped expert's recipe
    assert experts.default_config("swimmer").modt.select_episodes == 5  # Swimmer's MODT(P) recipe
    hopper = experts.default_config("mo-hopper-v5")
    assert hopper.behaviour.ppo.grid == 5 and hopper.behaviour.ppo.choice == "nearest"  # the Hopper's population
    assert (hopper.dagger_rounds, hopper.dagger_keep) == (6, "best")  # and its DAgger rounds
    assert experts.default_config("mo-hopper-v5").n_trajectories == 600  # and its dataset
    cfg = _expert_config(build_parser().parse_args(["expert", "train", "--env", "mo-hopper-v5", "--T", "50"]))
    assert (cfg.n_trajectories, cfg.T) == (600, 50)  # a dataset setting given changes only itself
    cfg = _expert_config(build_parser().parse_args(["expert", "train", "--env", "swimmer", "--modt-steps", "10"]))
    assert cfg.modt == replace(experts.default_config("swimmer").modt, steps=10)  # only what is given changes
    assert _expert_config(build_parser().parse_args(["expert", "train", "--env", "ant"])).modt.select_episodes == 1
    cfg = _expert_config(
        build_parser().parse_args(["expert", "train", "--env", "swimmer", "--behaviour-learner", "capql"])
    )
    assert cfg.behaviour.learner == "capql" and cfg.behaviour.settings.steps == 100_000  # the learner's budget
    assert (cfg.behaviour.settings.chunk, cfg.behaviour.capql.gamma) == (10_000, 0.9999)  # Swimmer's recipe
    args = [
        "expert",
        "train",
        "--env",
        "ant",
        "--behaviour-ppo-net-arch",
        "64",
        "64",
        "--behaviour-ppo-curriculum",
        "0.3",
    ]
    cfg = _expert_config(build_parser().parse_args(args))
    assert (cfg.behaviour.ppo.steps, cfg.behaviour.ppo.net_arch, cfg.behaviour.ppo.curriculum) == (
        2_048_000,
        (64, 64),
        0.3,
    )


@pytest.mark.slow
def test_three_objectives_end_to_end_expert_eval_and_pla(tmp_path, capsys):
    """mo-hopper-v5 (forward, jump, energy): the recipe, its evaluation and a cell, at tiny budgets."""
    work = tmp_path / "hopper"
    rc = cli.main(
        [
            "expert",
            "train",
            "--env",
            "mo-hopper-v5",
            "--workdir",
            str(work),
            "--behaviour-ppo-steps",
            "256",
            "--behaviour-ppo-chunk",
            "128",
            "--behaviour-ppo-n-envs",
            "2",
            "--behaviour-ppo-n-steps",
            "64",
            "--behaviour-ppo-batch-size",
            "64",
            "--behaviour-ppo-epochs",
            "1",
            "--behaviour-ppo-net-arch",
            "16",
            "--behaviour-ppo-grid",
            "3",
            "--behaviour-ppo-warm-steps",
            "128",
            "--behaviour-ppo-member-episodes",
            "1",
            "--behaviour-ppo-member-T",
            "20",
            "--n-trajectories",
            "3",
            *TINY_MODT,
            "--select-points",
            "3",
            "--dagger-rounds",
            "1",
            "--dagger-trajectories",
            "2",
            "--dagger-steps",
            "2",
            "--eval-points",
            "3",
            "--eval-episodes",
            "1",
        ]
    )
    assert rc == 0
    card = json.loads((work / "card.json").read_text())
    assert len(card["training"]["dagger"]) == 1 and card["expert_checkpoint"] == "dagger/round_1.pt"
    assert len(card["hypervolume_reference"]) == 3 and len(card["evaluation"]) == 6  # the 3-point simplex grid
    assert {"w3", "R3", "R3 std", "velocity", "height max"} <= set(card["evaluation"][0])  # and the Hopper's gait
    population = card["training"]["behaviour_population"]  # one PPO policy per point of the 3-per-edge grid
    assert len(population) == 6 and [1.0, 0.0, 0.0] in [m["w"] for m in population]
    expert = str(work / card["expert_checkpoint"])  # the recipe's last stage: its DAgger round
    rc = cli.main(
        [
            "expert",
            "eval",
            "--env",
            "mo-hopper-v5",
            "--expert",
            expert,
            "--out",
            str(work / "eval"),
            "--eval-points",
            "3",
            "--eval-episodes",
            "1",
            "--T",
            "20",
            "--preferences",
            "0.5,0.3,0.2",
            "--hv-ref",
            "0",
            "0",
            "-100",
        ]
    )
    assert rc == 0 and (work / "eval" / "front.png").exists()
    rc = cli.main(
        [
            "expert",
            "eval",
            "--env",
            "mo-hopper-v5",
            "--expert",
            expert,
            "--preferences",
            "0.5,0.5",
        ]
    )
    assert rc == 2 and "has 2 entries; expected 3" in capsys.readouterr().err
    rc = cli.main(
        [
            "pla",
            "--env",
            "mo-hopper-v5",
            "--expert",
            expert,
            "--preference",
            "0.4",
            "0.3",
            "0.3",
            "--m",
            "6",
            "--T",
            "40",
            "--l",
            "10",
            "--alpha",
            "2",
            "--cluster-k-min",
            "2",
            "--cluster-k-max",
            "3",
            "--proxy-steps",
            "4",
            "--proxy-eval-every",
            "2",
            "--proxy-n-layer",
            "1",
            "--proxy-n-embd",
            "16",
            "--proxy-context",
            "5",
            "--report-episodes",
            "2",
            "--proxy-seeds",
            "2",
            "--controls",
            "1",
            "--runs",
            str(tmp_path / "runs"),
            "--min-train-segments",
            "3",
            "--quiet",
        ]
    )
    assert rc == 0
    out = tmp_path / "runs" / "mo-hopper-v5" / "0.4-0.3-0.3" / "seed0" / "attribution"
    table = __import__("pandas").read_csv(out / "table.csv")
    assert {"R3", "dR3", "dR3 lo", "dR3 beyond control"} <= set(table.columns) and (out / "tradeoff.png").exists()
    rc = cli.main(["pla", "--env", "mo-hopper-v5", "--expert", expert, "--preference", "0.5", "0.5"])
    assert rc == 2 and "has 2 entries; expected 3" in capsys.readouterr().err


def test_pla_proxy_defaults_per_environment(monkeypatch):
    """`trex pla` trains the environment's proxy (proxies.PROXY) and changes only the fields it is given; the
    book's full profile trains the same one, its final block at the state tokens in bfloat16."""
    from trex_core import proxies
    from trex_core.training import TrainConfig
    from trexbook import profiles

    seen = []
    monkeypatch.setattr("trex_core.pipeline.run_cell", lambda cfg, **kw: seen.append(cfg) or 1 / 0)
    for env, extra in (("halfcheetah", []), ("ant", []), ("halfcheetah", ["--proxy-steps", "7"])):
        with pytest.raises(ZeroDivisionError):
            cli.main(["pla", "--env", env, "--quiet", *extra])
    hc, ant, hc7 = (c.proxy for c in seen)
    assert hc == proxies.proxy_config("halfcheetah") and (hc.eval_every, hc.select_episodes) == (100, 5)
    assert ant == TrainConfig()  # Ant's π_k was within 5% with the default proxy
    assert hc7 == replace(hc, steps=7)
    # the book's cells: the environment's proxy, made cheaper (the full profile's final rows and precision)
    assert profiles.cell_config("halfcheetah", (0.5, 0.5), "full").proxy == replace(
        hc, final_rows="states", precision="bfloat16"
    )
    assert profiles.cell_config("trex/MO-Swimmer-v0", (0.5, 0.5), "full").proxy == replace(
        proxies.proxy_config("swimmer"), final_rows="states", precision="bfloat16"
    )


def test_dry_run_prints_every_setting_with_its_source_and_does_no_work(tmp_path, capsys):
    """Each setting says where it came from: the option given, the environment's proxy, or the default."""
    runs = tmp_path / "runs"
    argv = ["pla", "--env", "halfcheetah", "--m", "5", "--proxy-steps", "300", "--cluster-k-max", "4"]
    assert cli.main([*argv, "--runs", str(runs), "--dry-run"]) == 0
    out = capsys.readouterr().out
    rows = {line.split()[0]: line.split(None, 2)[1:] for line in out.splitlines()[1:] if line.strip() and "." in line}
    assert rows["sample.m"] == ["5", "option --m"] and rows["proxy.steps"] == ["300", "option --proxy-steps"]
    assert rows["proxy.eval_every"] == ["100", "environment (proxies.PROXY['halfcheetah'])"]
    assert rows["proxy.n_layer"] == ["2", "default"] and rows["seeds.D_k"] == ["0..4", "derived (trex_core.seeding)"]
    assert "21 to 27 proxies, each of 300 steps" in out
    assert not runs.exists()


def test_dry_run_checks_the_settings_first(tmp_path, capsys):
    assert cli.main(["pla", "--env", "ant", "--preference", "0.7", "0.7", "--dry-run"]) == 2
    assert "preference" in capsys.readouterr().err


def test_no_help_text_shows_a_doubled_percent_sign():
    """argparse %-formats option help but prints a description as written: a "%%" there reaches the reader."""
    parser = cli.build_parser()
    subs = [parser.pla, *(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))]
    pages = [parser.format_help(), parser.pla.format_help()]
    for action in subs[1:]:
        for sub in action.choices.values():
            pages.append(sub.format_help())
            pages += [
                s.format_help()
                for a in sub._actions
                if isinstance(a, argparse._SubParsersAction)
                for s in a.choices.values()
            ]
    assert len(pages) >= 5 and not [p for p in pages if "%%" in p]


@pytest.mark.slow
def test_show_and_explain_state_read_a_run_folder(tmp_path, tiny_expert, capsys, monkeypatch):
    from test_pipeline import _cfg

    from trex_core import pipeline

    cfg = _cfg(tmp_path, tiny_expert, proxy_seeds=1, controls=1)
    res = pipeline.run_cell(cfg, progress=False)
    assert cli.main(["show", "--run", str(res.directory)]) == 0
    out = capsys.readouterr().out
    assert "recorded (config.json)" in out and "policies" in out and "the cell is finished" in out
    figure = tmp_path / "state.png"
    args = ["explain-state", "--run", str(res.directory), "--episode", "0", "--step", "12", "--out", str(figure)]
    assert cli.main([*args, "--workers", "2", "--quiet", "--backend", "process"]) == 0 and figure.exists()
    # the retyped form that finds nothing says what the folder holds
    assert (
        cli.main(
            ["explain-state", "--env", "halfcheetah", "--runs", str(tmp_path / "runs"), "--episode", "0", "--step", "3"]
        )
        == 2
    )
    assert "its folder holds" in capsys.readouterr().err
    # whether the cell is finished is read from its files' digests: no proxy is loaded or run to say it
    from trex_core import attribution, backends

    def fail(*args, **kwargs):
        raise AssertionError("trex show loaded the cell's proxies")

    monkeypatch.setattr(attribution, "cell_table", fail)
    monkeypatch.setattr(backends, "train_all", fail)
    with pytest.raises(ValueError, match="read only"):  # checking without loading is for a cell read only
        pipeline.run_cell(cfg, progress=False, until="proxies")
    assert cli.main(["show", "--run", str(res.directory)]) == 0
    assert "the cell is finished" in capsys.readouterr().out
    missing = sorted((res.directory / "policies").glob("c*_returns.npz"))[0]
    missing.unlink()
    assert cli.main(["show", "--run", str(res.directory)]) == 0
    out = capsys.readouterr().out
    assert "not finished" in out and missing.name in out
    assert cli.main(["show", "--run", str(tmp_path)]) == 2  # not a run folder: one line
    assert "holds no config.json" in capsys.readouterr().err


def test_a_warning_on_the_command_line_is_one_plain_line():
    import warnings

    cli.main(["pla", "--env", "halfcheetah", "--dry-run"])
    assert warnings.formatwarning is cli.one_line_warning
    line = cli.one_line_warning(UserWarning("modt holds results\n not computed"), UserWarning, "/x/cache.py", 173)
    assert line == "trex: warning: modt holds results not computed\n"
