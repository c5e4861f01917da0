"""Your own policy: ``--policy MODULE:FACTORY`` and ``run_cell(actor=...)``, and the errors before any work."""

import numpy as np
import pytest

from trex_core import actors, cli, envs, experts, pipeline
from trexbook import profiles


def _smoke(tmp_path, env="ant", **kw):
    cfg = profiles.cell_config(env, (0.5, 0.5), "smoke", m=3, T=30, l=10, alpha=2, k_max=2, proxy_steps=2)
    return pipeline.CellConfig(**{**cfg.__dict__, "runs": str(tmp_path), "controls": 1, "proxy_seeds": 1, **kw})


def test_a_plain_function_from_a_file_explains_end_to_end(tmp_path, monkeypatch):
    (tmp_path / "mine.py").write_text(
        "import numpy as np\n\ndef make(env_id):\n    assert env_id == 'trex/MO-Ant-v0'\n"
        "    return lambda obs, w: np.tanh(obs[:, :8] * w[0])\n"
    )
    monkeypatch.chdir(tmp_path)
    res = pipeline.run_cell(_smoke(tmp_path, policy="mine:make"), progress=False)
    assert res.embeddings.vectors.shape[0] == len(res.segments)  # model-free features: no transformer
    assert res.table.policy.tolist()[:2] == ["expert", "original"] and res.table.R1[:2].notna().all()
    cached = pipeline.run_cell(_smoke(tmp_path, policy=f"{tmp_path / 'mine.py'}:make"), progress=False)
    assert cached.episodes.obs.shape == res.episodes.obs.shape


def test_the_shipped_ppo_behaviour_policy_as_an_actor(tmp_path):
    """The stable-baselines3 PPO policy the recipe trains (exported to torch), handed over from Python."""
    fn = experts.behaviour_policy("ant")
    res = pipeline.run_cell(_smoke(tmp_path), actor=fn, actor_id="ant-ppo-behaviour", progress=False)
    assert res.table is not None and (res.directory / "encoding" / "key.json").exists()
    with pytest.raises(ValueError, match="needs actor_id"):
        pipeline.run_cell(_smoke(tmp_path), actor=fn, progress=False)
    with pytest.raises(FileNotFoundError, match="no behaviour policy is shipped for 'swimmer'"):
        experts.behaviour_policy("swimmer")


@pytest.mark.parametrize(
    ("source", "policy", "message"),
    [
        ("", "nocolon", "expected MODULE:FACTORY"),
        ("", "no_such_module_xyz:make", "cannot import 'no_such_module_xyz'"),
        ("def other(env_id):\n    return None\n", "bad:make", "has no callable 'make'"),
        ("def make(env_id):\n    return 3\n", "bad:make", "returned int; expected an actor"),
        (
            "import numpy as np\ndef make(env_id):\n    return lambda o, w: np.zeros((len(o), 3))\n",
            "bad:make",
            r"actions of shape \(2, 3\) for 2 observations; trex/MO-Ant-v0 expects \(2, 8\)",
        ),
        ("", "os:getcwd", r"getcwd\('trex/MO-Ant-v0'\) raised TypeError.*expected a factory that takes the env"),
        ("def make(env_id):\n    raise RuntimeError('no weights')\n", "bad:make", r"raised RuntimeError: no weights"),
        (
            "def make(env_id):\n    return lambda o, w: o[:, 99]\n",
            "bad:make",
            r"it raised IndexError.*expected actions of shape \(2, 8\)",
        ),
    ],
)
def test_a_bad_policy_is_named_before_any_work(tmp_path, monkeypatch, capsys, source, policy, message):
    if source:
        name = f"bad_{abs(hash(source)) % 10**8}"  # a fresh module per case (an imported module stays imported)
        (tmp_path / f"{name}.py").write_text(source)
        policy = policy.replace("bad:", f"{name}:")
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ValueError, match=message):
        actors.load(policy, "ant")
    rc = cli.main(["pla", "--env", "ant", "--policy", policy, "--runs", str(tmp_path / "runs"), "--quiet"])
    assert rc == 2 and "--policy" in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()


def test_an_actor_of_the_protocol_is_taken_as_it_is():
    class Zero:
        def reset(self, n, w):
            self.n = n

        def act(self, obs):
            return np.zeros((len(obs), envs.spec("swimmer").act_dim))

        def update(self, actions, rewards):
            pass

    z = Zero()
    assert actors.as_actor(z) is z
    actors.check(z, "swimmer")


def test_a_policy_cell_never_shares_the_expert_cells_folder(tmp_path):
    cfg = _smoke(tmp_path)
    res = pipeline.run_cell(
        cfg, actor=experts.behaviour_policy("ant"), actor_id="ant-ppo@v1", progress=False, until="clustering"
    )
    other = pipeline.run_cell(
        cfg, actor=experts.behaviour_policy("ant"), actor_id="ant-ppo@v2", progress=False, until="clustering"
    )
    assert res.directory != other.directory != cfg.directory
    assert res.directory.parent == cfg.directory.parent and res.directory.name.startswith("seed0-ant-ppo-")


class _Drifting:
    """Zero actions, then at step 5 a NaN (or, with ``wide``, actions twice the range from the start)."""

    def __init__(self, act_dim, wide=False):
        self.act_dim, self.wide = act_dim, wide

    def reset(self, n, w):
        self.t = 0

    def act(self, obs):
        self.t += 1
        a = np.full((len(obs), self.act_dim), 2.0 if self.wide else 0.0)
        if not self.wide and self.t == 6:
            a[0, 0] = np.nan
        return a

    def update(self, actions, rewards):
        pass


def test_your_policy_is_checked_at_every_step_before_anything_is_cached(tmp_path):
    act_dim = envs.spec("ant").act_dim
    cfg = _smoke(tmp_path)
    with pytest.raises(ValueError, match=r"actor 'drift': at step 5, 1 of \d+ action entries are not finite"):
        pipeline.run_cell(cfg, actor=_Drifting(act_dim), actor_id="drift", progress=False)
    assert not list(tmp_path.rglob("episodes.npz"))  # the NaN D_k was not cached
    with pytest.warns(UserWarning, match=r"actor 'wide': \d+ of \d+ actions had an entry outside the action space"):
        pipeline.run_cell(cfg, actor=_Drifting(act_dim, wide=True), actor_id="wide", progress=False, until="clustering")


def test_a_policy_and_an_expert_together_are_refused_before_any_work(tmp_path):
    with pytest.raises(ValueError, match="a policy cell explains that policy, not an expert"):
        pipeline.run_cell(_smoke(tmp_path, policy="mine:make", expert="x.pt"), progress=False)
    assert not list(tmp_path.iterdir())


def test_a_policy_cell_records_the_encoder_it_uses_and_its_folder(tmp_path, monkeypatch, capsys):
    """A policy cell encodes with the model-free features: ``--encoder transformer`` is refused, the dry run and
    ``config.json`` say "features", and the dry run names the folder the run writes (``seed0-<policy>-...``)."""
    import json

    (tmp_path / "mine.py").write_text("import numpy as np\n\ndef make(env_id):\n    return lambda o, w: 0 * o[:, :8]\n")
    monkeypatch.chdir(tmp_path)
    runs = ["--runs", str(tmp_path / "runs")]
    base = ["pla", "--env", "ant", "--policy", "mine:make", *runs]
    assert cli.main([*base, "--encoder", "transformer", "--dry-run"]) == 2
    assert "no transformer" in capsys.readouterr().err
    assert cli.main([*base, "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "encoder" in out and "features" in out and "--policy (a policy" in out
    planned = out.split("under ")[-1].split(";")[0]
    assert planned.startswith(str(tmp_path / "runs" / "ant" / "0.5-0.5" / "seed0-mine-make-"))
    res = pipeline.run_cell(_smoke(tmp_path / "runs", policy="mine:make"), progress=False, until="clustering")
    assert json.loads((res.directory / "config.json").read_text())["encoder"] == "features"
    assert str(res.directory) == planned and res.config.encoder == "features"
