"""Named sets of a cell's settings by their dotted names (trex_core.presets): `trex pla --preset` and the book's
profiles share the names `--dry-run` prints."""

import pytest

from trex_core import cli, presets
from trex_core.pipeline import CellConfig
from trexbook import profiles


def test_a_preset_sets_nested_and_top_level_settings_by_their_dotted_names():
    cfg = presets.apply(CellConfig(), {"sample.m": 4, "proxy.steps": 7, "controls": 0})
    assert (cfg.sample.m, cfg.proxy.steps, cfg.controls) == (4, 7, 0)
    assert cfg.sample.T == CellConfig().sample.T and cfg.proxy.lr == CellConfig().proxy.lr  # nothing else moves
    with pytest.raises(ValueError, match="unknown setting 'sample.steps'"):
        presets.apply(CellConfig(), {"sample.steps": 3})
    assert "proxy.final_rows" in presets.names(CellConfig()) and "sample" not in presets.names(CellConfig())


def test_every_preset_names_real_settings_and_gives_a_valid_cell():
    for settings in presets.CELL.values():
        presets.apply(CellConfig(), settings).validate()
    assert presets.preset("paper") == {}
    with pytest.raises(ValueError, match="unknown preset 'huge'"):
        presets.preset("huge")


def test_the_books_smoke_profile_is_the_tiny_preset():
    smoke = profiles.cell_config("ant", (0.5, 0.5), "smoke")
    tiny = presets.apply(CellConfig(env="ant"), presets.CELL["tiny"])
    assert (smoke.sample, smoke.segment, smoke.cluster, smoke.proxy) == (
        tiny.sample,
        tiny.segment,
        tiny.cluster,
        tiny.proxy,
    )
    with pytest.raises(ValueError, match="unknown cell setting 'proxy.stepz'"):
        profiles.cell_config("ant", (0.5, 0.5), "smoke", proxy_stepz=3)


def test_the_command_line_applies_a_preset_under_the_options_given(tmp_path, capsys):
    runs = ["--runs", str(tmp_path / "runs")]
    assert cli.main(["pla", "--preset", "tiny", "--proxy-steps", "30", *runs, "--dry-run"]) == 0
    rows = {line.split()[0]: line.split()[1:] for line in capsys.readouterr().out.splitlines() if line.strip()}
    assert rows["sample.m"] == ["3", "preset", "tiny"] and rows["proxy.steps"] == ["30", "option", "--proxy-steps"]
    assert rows["proxy.eval_every"] == ["5", "preset", "tiny"]  # over the environment's proxy (100)
    assert rows["sample.epsilon"] == ["0.05", "default"]
    assert not (tmp_path / "runs").exists()


def test_a_profile_is_a_typed_object_the_functions_take_as_they_take_its_name():
    quick = profiles.get("quick")
    assert isinstance(quick, profiles.Profile) and profiles.get(quick) is quick
    assert profiles.cell_config("ant", (0.5, 0.5), quick) == profiles.cell_config("ant", (0.5, 0.5), "quick")
    assert profiles.samples(quick) == profiles.samples("quick") and quick.samples == profiles.SAMPLES["quick"]
    assert profiles.get("smoke").settings is presets.CELL["tiny"]


def test_every_option_of_a_cell_answers_to_the_dotted_name_dry_run_prints(tmp_path, capsys):
    from trex_core.resolved import resolved

    runs = ["--runs", str(tmp_path / "runs")]
    args = ["--sample.m", "4", "--segment.alpha", "3", "--cluster.k_max", "4", "--proxy.steps", "30"]
    assert cli.main(["pla", *args, "--report_episodes", "3", *runs, "--dry-run"]) == 0
    dotted = capsys.readouterr().out
    assert (
        cli.main(
            ["pla", "--m", "4", "--alpha", "3", "--cluster-k-max", "4", "--proxy-steps", "30"]
            + ["--report-episodes", "3", *runs, "--dry-run"]
        )
        == 0
    )
    short = capsys.readouterr().out
    # the same settings and values; the source column names each option as it was typed
    assert "option --sample.m" in dotted and "option --proxy.steps" in dotted and "option --m " not in dotted
    assert "option --m" in short and "option --proxy-steps" in short and "option --sample.m" not in short

    def unsourced(out):
        return [line.split(" option ")[0].rstrip() for line in out.splitlines()]

    assert unsourced(short) == unsourced(dotted) and dotted != short
    parser = cli.build_parser("pla").pla
    options = {o for a in parser._actions for o in a.option_strings}
    names = set(resolved(CellConfig()).setting) - {"env", "preference", "runs", "expert", "policy", "sample.seed"}
    names = {n for n in names if not n.startswith("seeds.")}
    assert {n for n in names if f"--{n}" not in options} == set()


def test_expert_presets_fit_every_recipe_and_cut_its_budgets():
    from trex_core import experts

    for env in experts.RECIPES:
        recipe = experts.default_config(env)
        assert presets.expert_preset("recipe", recipe) == {}
        tiny = presets.apply(recipe, presets.expert_preset("tiny", recipe))
        tiny.check()  # a valid recipe for every environment, whatever parts it has
        assert tiny.behaviour.learner == recipe.behaviour.learner and tiny.env == tiny.behaviour.env == recipe.env
        assert tiny.behaviour.settings.steps <= 3_840 and tiny.modt.steps == 10 and tiny.n_trajectories == 3
        # a part the recipe leaves off (0) stays off; one it has gets the tiny budget
        for name, value in presets.WHERE_USED["tiny"].items():
            assert presets.get(tiny, name) == (value if presets.get(recipe, name) else 0), (env, name)
    hopper = presets.apply(experts.default_config("mo-hopper-v5"), {"behaviour.ppo.grid": 4})
    assert hopper.behaviour.ppo.grid == 4 and hopper.behaviour.ppo.warm_start  # three levels deep, the rest kept
    with pytest.raises(ValueError, match="unknown preset 'huge'"):
        presets.expert_preset("huge", hopper)


def test_an_option_given_beats_the_expert_preset_in_both_spellings():
    from trex_core.experts.commands import config

    for option in ("--modt-steps", "--modt.steps"):
        argv = ["expert", "train", "--env", "mo-hopper-v5", "--preset", "tiny", option, "12", "--T", "40"]
        cfg = config(cli.build_parser("expert").parse_args(argv), cli.given_options(argv, "expert_train"))
        assert (cfg.modt.steps, cfg.T, cfg.n_trajectories, cfg.behaviour.ppo.warm_steps) == (12, 40, 3, 128)
    with pytest.raises(SystemExit) as e:  # argparse's choices: one line naming them, rc 2
        cli.main(["expert", "train", "--preset", "huge"])
    assert e.value.code == 2


@pytest.mark.slow
def test_the_tiny_expert_preset_runs_the_hopper_recipe_end_to_end(tmp_path, capsys):
    """The recipe with every part (a warm-started PPO population on a common scale, member episodes, DAgger)."""
    work = tmp_path / "hopper"
    assert cli.main(["expert", "train", "--env", "mo-hopper-v5", "--preset", "tiny", "--workdir", str(work)]) == 0
    card = (work / "card.json").read_text()
    assert '"dagger_rounds": 1' in card and (work / "dagger" / "round_1.pt").exists()
    assert "hypervolume" in capsys.readouterr().out
