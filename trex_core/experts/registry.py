"""The shipped experts: where each one is, loading one (with its sizes and body checked), its card, shipping one.

The experts shipped with the package sit beside this file as ``<env>.pt`` (loaded with torch alone, ``{"model",
"config", "body"}``) and ``<env>.json`` (their card: recipe, dataset, training log, evaluation). Some behaviour
policies they were distilled from are shipped too, in ``behaviour/<env>.pt`` (a policy that is not a MODT(P), to
explain with ``trex pla --policy trex_core.experts.registry:behaviour_policy``).
"""

from __future__ import annotations

from pathlib import Path

from .. import artifacts, envs
from ..modt import MODT

HERE = Path(__file__).parent


def default_path(env: str) -> Path:
    """The shipped expert of an environment; a clear error naming the shipped ones when there is none."""
    name = envs.short_name(env)
    p = HERE / f"{name}.pt"
    if not p.exists():
        shipped = sorted(q.stem for q in HERE.glob("*.pt"))
        raise FileNotFoundError(f"no expert is shipped for {env!r} (shipped: {shipped}); pass --expert PATH")
    return p


def recorded_body(path: Path, ckpt: dict | None = None) -> dict | None:
    """The body an expert checkpoint was trained on: its own ``body`` entry, else its card's (``<stem>.json``
    beside it); None when neither records one."""
    path = Path(path)
    ckpt = artifacts.load_checkpoint(path) if ckpt is None else ckpt
    if "body" in ckpt:
        return ckpt["body"]
    card_path = path.with_suffix(".json")
    return artifacts.load_json(card_path).get("body") if card_path.exists() else None


def load(path: Path, env: str | None = None, check_body: bool = True) -> MODT:
    """Load an expert checkpoint; with ``env``, check its sizes match the environment's and (``check_body``)
    that it was trained on the environment's body (:func:`envs.check_body`): a clear error otherwise."""
    ckpt = artifacts.load_checkpoint(path)
    model = MODT.from_checkpoint(ckpt)
    if env is not None:
        s = envs.spec(env)
        have = (model.cfg.state_dim, model.cfg.act_dim, model.cfg.n_obj)
        want = (s.obs_dim, s.act_dim, s.n_obj)
        if have != want:
            raise ValueError(
                f"checkpoint {path} has (state, action, objective) sizes {have}; environment {s.env_id} has {want}"
            )
        if check_body:
            envs.check_body(recorded_body(path, ckpt), env, f"expert {path}")
    return model


def behaviour_policy(env: str):
    """The shipped behaviour policy of ``env``'s expert as a function ``(obs, ω) -> action`` (deterministic):
    a factory for ``--policy``. A clear error naming the shipped ones when there is none."""
    from ..behaviour import load_policy

    path = HERE / "behaviour" / f"{envs.short_name(env)}.pt"
    if not path.exists():
        shipped = sorted(q.stem for q in (HERE / "behaviour").glob("*.pt"))
        raise FileNotFoundError(f"no behaviour policy is shipped for {env!r} (shipped: {shipped})")
    policy = load_policy(artifacts.load_checkpoint(path))

    def act(obs, w):
        return policy(obs, w)

    act.trex_id = artifacts.file_digest(path)  # the weights, in the cache key of a cell on this policy
    return act


def card(env: str) -> dict:
    """The card of the expert shipped for ``env``."""
    return artifacts.load_json(HERE / f"{envs.short_name(env)}.json")


def ship(workdir: Path, env: str, to: Path | None = None) -> Path:
    """Copy a trained expert and its card next to this file, making it the default for env; with ``to``, into that
    folder instead, in the same form (a candidate whose file, copied here later, keeps its digest)."""
    name, into = envs.short_name(env), Path(to) if to is not None else HERE
    card = artifacts.load_json(Path(workdir) / "card.json")
    ckpt = artifacts.load_checkpoint(Path(workdir) / card.get("expert_checkpoint", "modt/expert.pt"))
    ckpt = {"model": ckpt["model"], "config": ckpt["config"], "body": ckpt["body"]}
    into.mkdir(parents=True, exist_ok=True)
    artifacts.save_checkpoint(into / f"{name}.pt", ckpt)
    artifacts.save_json(into / f"{name}.json", card)
    return into / f"{name}.pt"
