"""Every setting of a cell checked before any work (trex_core.checks): a bad value of any field is one line
naming the setting and what was expected, from the library and from `trex pla --dry-run` alike, and no folder."""

import dataclasses
import math

import pytest

from trex_core import checks, cli
from trex_core.clustering import ClusterConfig
from trex_core.pipeline import NESTED, CellConfig
from trex_core.sampling import SampleConfig
from trex_core.segments import SegmentConfig
from trex_core.training import TrainConfig

NESTED_TYPES = {"sample": SampleConfig, "segment": SegmentConfig, "cluster": ClusterConfig, "proxy": TrainConfig}


def _bad_values(f: dataclasses.Field) -> list:
    """Values no setting of this type accepts: NaN and infinity for a float, a negative or fractional number for
    an integer (every count, size and seed is non-negative), an unknown name for a choice."""
    kind = f.type if isinstance(f.type, str) else f.type.__name__
    return {"float": [math.nan, math.inf, -math.inf], "int": [-1, 2.5, True], "str": ["nonsense"]}.get(kind, [])


def _cases():
    out = [(f"{f.name}", None, f, v) for f in dataclasses.fields(CellConfig) for v in _bad_values(f)]
    out = [c for c in out if c[0] not in ("env", "runs", "expert", "policy")]  # paths and ids: checked by loading
    for name in NESTED:
        out += [
            (f"{name}.{f.name}", name, f, v) for f in dataclasses.fields(NESTED_TYPES[name]) for v in _bad_values(f)
        ]
    return out


@pytest.mark.parametrize(
    "setting, nested, f, bad", _cases(), ids=lambda x: repr(x) if not isinstance(x, dataclasses.Field) else ""
)
def test_every_field_with_a_bad_value_is_named_before_any_work(tmp_path, setting, nested, f, bad):
    runs = tmp_path / "runs"
    with pytest.raises(ValueError) as err:
        if nested is None:
            cfg = CellConfig(runs=str(runs), **{f.name: bad})
        else:
            base = CellConfig(runs=str(runs))
            cfg = dataclasses.replace(base, **{nested: dataclasses.replace(getattr(base, nested), **{f.name: bad})})
        cfg.validate()
    msg = str(err.value)
    assert "\n" not in msg and f"{f.name}={bad!r}" in msg and "expected" in msg, msg
    assert not runs.exists()


def test_a_nan_preference_is_refused():
    with pytest.raises(ValueError, match="non-finite"):
        CellConfig(preference=(math.nan, 0.5)).validate()


def test_n_head_must_divide_the_width():
    with pytest.raises(ValueError, match=r"proxy.n_head=3: expected a divisor of proxy.n_embd=64"):
        CellConfig(proxy=TrainConfig(n_head=3)).validate()


def test_a_number_field_without_a_rule_is_a_programming_error():
    @dataclasses.dataclass
    class Forgot:
        a: int = 1
        b: float = 0.5

    with pytest.raises(TypeError, match="Forgot.b has no rule"):
        checks.fields(Forgot(), "", a=checks.at_least(0))


def _options():
    """(option, bad value, the setting it names) for every number or choice option of `trex pla`."""
    parser = cli.build_parser().pla
    dests = {a.dest: a for a in parser._actions}
    cases = []
    for _, nested, f, bad in _cases():
        if isinstance(bad, bool) or (isinstance(bad, float) and not math.isnan(bad) and f.type != "float"):
            continue  # what argparse itself refuses (an integer option given 2.5) is argparse's message
        dest = {None: f.name, "sample": f.name, "segment": f.name}.get(nested, f"{nested}_{f.name}")
        if dest in dests and dests[dest].type in (int, float, None) and not dests[dest].choices:
            cases.append((f"--{dest.replace('_', '-')}", "nan" if isinstance(bad, float) else str(bad), f.name))
    return cases


@pytest.mark.parametrize("option, bad, name", _options())
def test_dry_run_names_a_bad_option_in_one_line_and_makes_no_folder(tmp_path, capsys, option, bad, name):
    runs = tmp_path / "runs"
    assert cli.main(["pla", "--env", "halfcheetah", option, bad, "--runs", str(runs), "--dry-run"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and f"{name}=" in err and "expected" in err, err
    assert not runs.exists()


def test_the_option_walk_covers_the_proxy_and_the_sampling():
    named = {o for o, _, _ in _options()}
    assert {"--epsilon", "--m", "--T", "--proxy-steps", "--proxy-lr", "--proxy-dropout", "--cluster-n-init"} <= named


def _expert_cases():
    """(setting, path of nested fields, field, bad value) for every field of the expert recipe's settings: the
    recipe's own, the behaviour policy's (each learner's) and MODT(P)'s."""
    from trex_core.behaviour import ARSConfig, BehaviourConfig, CAPQLConfig, PPOConfig
    from trex_core.experts import ExpertConfig

    parts = {
        (): ExpertConfig,
        ("behaviour",): BehaviourConfig,
        ("behaviour", "capql"): CAPQLConfig,
        ("behaviour", "ars"): ARSConfig,
        ("behaviour", "ppo"): PPOConfig,
        ("modt",): TrainConfig,
    }
    skip = {"env", "behaviour", "modt", "capql", "ars", "ppo"}  # ids, and the nested settings walked on their own
    return [
        (".".join([*path, f.name]), path, f, v)
        for path, cls in parts.items()
        for f in dataclasses.fields(cls)
        if f.name not in skip
        for v in _bad_values(f)
    ]


def _with(obj, path: tuple, name: str, value):
    """``obj`` with the field ``path + (name,)`` set to ``value``, the nested settings copied on the way."""
    if not path:
        return dataclasses.replace(obj, **{name: value})
    return dataclasses.replace(obj, **{path[0]: _with(getattr(obj, path[0]), path[1:], name, value)})


@pytest.mark.parametrize(
    "setting, path, f, bad", _expert_cases(), ids=lambda x: repr(x) if not isinstance(x, dataclasses.Field) else ""
)
def test_every_field_of_the_expert_recipe_with_a_bad_value_is_named(setting, path, f, bad):
    from trex_core.experts import ExpertConfig

    with pytest.raises(ValueError) as err:
        _with(ExpertConfig(), path, f.name, bad).check()
    msg = str(err.value)
    assert "\n" not in msg and f"{setting}={bad!r}" in msg and "expected" in msg, msg


def test_the_expert_walk_covers_every_learner_and_modt():
    named = {s for s, *_ in _expert_cases()}
    assert {"n_trajectories", "behaviour.seed", "behaviour.ppo.gamma", "behaviour.ars.grid", "modt.lr"} <= named
    assert {"behaviour.capql.batch_size", "dagger_vertices", "eval_seed"} <= named


@pytest.mark.parametrize(
    "option, bad",
    [
        ("--behaviour-ppo-steps", "0"),
        ("--behaviour-ppo-gamma", "nan"),
        ("--behaviour-ars-grid", "1"),
        ("--modt-steps", "-5"),
        ("--dagger-boundary", "1.5"),
        ("--n-trajectories", "5000"),
    ],
)
def test_expert_train_names_a_bad_option_in_one_line_before_any_work(tmp_path, capsys, option, bad):
    work = tmp_path / "work"
    assert cli.main(["expert", "train", "--env", "halfcheetah", "--workdir", str(work), option, bad]) == 2
    err = capsys.readouterr().err.strip()
    setting = option[2:].replace("-", "_").replace("behaviour_ppo_", "behaviour.ppo.")
    setting = setting.replace("behaviour_ars_", "behaviour.ars.").replace("modt_", "modt.")
    assert err.count("\n") == 0 and f"{setting}=" in err and "expected" in err, err
    assert not work.exists()
