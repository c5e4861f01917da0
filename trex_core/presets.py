"""Named sets of settings, by their dotted names: ``trex pla --preset tiny``, ``trex expert train --preset tiny``
and the book's profiles.

A setting is named as ``--dry-run`` prints it (``sample.m``, ``proxy.steps``, ``report_episodes``,
``behaviour.ppo.steps``), the one spelling :func:`apply` and :func:`trex_core.resolved.resolved` share. The command
line applies a preset first and the options given on top of it; the book's profiles (``trexbook.profiles``) are
presets too.
"""

from __future__ import annotations

from dataclasses import fields, is_dataclass, replace

#: the cell presets of ``trex pla --preset``: ``paper``, the paper's parameters (every default); ``tiny``, a cell
#: that runs in about a minute on one core, to see the method work end to end (its proxies train for 10 steps:
#: its numbers are not findings)
CELL: dict[str, dict] = {
    "paper": {},
    "tiny": {
        "sample.m": 3,
        "sample.T": 60,
        "segment.l": 10,
        "segment.alpha": 2,
        "cluster.k_min": 2,
        "cluster.k_max": 3,
        "cluster.n_init": 2,
        "proxy.n_layer": 1,
        "proxy.n_embd": 16,
        "proxy.context": 10,
        "proxy.steps": 10,
        "proxy.eval_every": 5,
        "proxy.select_episodes": 1,
        "proxy.warmup": 2,
        "report_episodes": 2,
        "min_train_segments": 2,
        "proxy_seeds": 2,
        "controls": 1,
    },
}


#: the expert recipe's presets of ``trex expert train --preset``, over the environment's recipe: ``recipe``, the
#: recipe as it is (the shipped expert's); ``tiny``, every budget cut so that the recipe runs end to end in about a
#: minute on one core (its expert is not one: it shows the recipe work). One preset fits every recipe: each learner's
#: budget is cut (only the recipe's learner trains), and the budgets in :data:`WHERE_USED` only where the recipe
#: spends them
EXPERT: dict[str, dict] = {
    "recipe": {},
    "tiny": {
        "behaviour.capql.steps": 300,
        "behaviour.capql.chunk": 150,
        "behaviour.capql.learning_starts": 100,
        "behaviour.capql.batch_size": 32,
        "behaviour.capql.net_arch": (32, 32),
        "behaviour.ars.steps": 2_200,
        "behaviour.ars.chunk": 100,
        "behaviour.ppo.steps": 3_840,
        "behaviour.ppo.chunk": 256,
        "behaviour.ppo.n_envs": 2,
        "behaviour.ppo.n_steps": 64,
        "behaviour.ppo.batch_size": 64,
        "behaviour.ppo.epochs": 1,
        "behaviour.ppo.net_arch": (32, 32),
        "n_trajectories": 3,
        "T": 30,
        "modt.n_layer": 1,
        "modt.n_embd": 16,
        "modt.context": 10,
        "modt.steps": 10,
        "modt.eval_every": 5,
        "modt.select_episodes": 1,
        "modt.warmup": 2,
        "map_points": 3,
        "map_episodes": 1,
        "dagger_trajectories": 2,
        "dagger_steps": 5,
        "eval_points": 3,
        "eval_episodes": 1,
    },
}
#: budgets of parts that not every recipe has (a population's warm starts and member episodes, DAgger's rounds, a
#: selection grid): a preset sets each only where the recipe's own value is not 0, since 0 means the part is off
#: (and a setting of a part that is off is refused, :meth:`trex_core.behaviour.ppo.PPOConfig.check`)
WHERE_USED: dict[str, dict] = {
    "recipe": {},
    "tiny": {
        "behaviour.ppo.warm_steps": 128,
        "behaviour.ppo.member_episodes": 1,
        "behaviour.ppo.member_T": 30,
        "dagger_rounds": 1,
        "select_points": 3,
    },
}


def names(cfg, prefix: str = "") -> set[str]:
    """Every dotted setting name of a settings dataclass, nested settings' fields as ``part.field`` at any depth
    (``behaviour.ppo.steps``)."""
    out = set()
    for f in fields(cfg):
        value = getattr(cfg, f.name)
        out |= names(value, f"{prefix}{f.name}.") if is_dataclass(value) else {prefix + f.name}
    return out


def get(cfg, name: str):
    """The value of dotted setting ``name`` of ``cfg``."""
    for part in name.split("."):
        cfg = getattr(cfg, part)
    return cfg


def apply(cfg, settings: dict):
    """``cfg`` (a settings dataclass) with each dotted setting of ``settings`` replaced; an unknown name is a
    ValueError naming it."""
    unknown = sorted(set(settings) - names(cfg))
    if unknown:
        raise ValueError(f"unknown setting {unknown[0]!r}; expected one of {sorted(names(cfg))}")
    nested: dict[str, dict] = {}
    top = {}
    for name, value in settings.items():
        part, _, rest = name.partition(".")
        if rest:
            nested.setdefault(part, {})[rest] = value
        else:
            top[name] = value
    return replace(cfg, **top, **{part: apply(getattr(cfg, part), kw) for part, kw in nested.items()})


def preset(name: str) -> dict:
    """The settings of cell preset ``name``."""
    if name not in CELL:
        raise ValueError(f"unknown preset {name!r}; expected one of {sorted(CELL)}")
    return CELL[name]


def expert_preset(name: str, recipe) -> dict:
    """The settings expert preset ``name`` gives ``recipe`` (an :class:`~trex_core.experts.ExpertConfig`):
    :data:`EXPERT`'s, and :data:`WHERE_USED`'s where the recipe's value is not 0."""
    if name not in EXPERT:
        raise ValueError(f"unknown preset {name!r}; expected one of {sorted(EXPERT)}")
    return {**EXPERT[name], **{k: v for k, v in WHERE_USED[name].items() if get(recipe, k)}}
