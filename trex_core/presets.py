"""Named sets of a cell's settings, by their dotted names: ``trex pla --preset tiny`` and the book's profiles.

A setting is named as ``--dry-run`` prints it (``sample.m``, ``proxy.steps``, ``report_episodes``), the one
spelling :func:`apply` and :func:`trex_core.resolved.resolved` share. The command line applies a preset first and
the options given on top of it; the book's profiles (``trexbook.profiles``) are presets too.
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


def names(cfg) -> set[str]:
    """Every dotted setting name of a settings dataclass (its nested settings' fields as ``part.field``)."""
    out = set()
    for f in fields(cfg):
        value = getattr(cfg, f.name)
        out |= {f"{f.name}.{g.name}" for g in fields(value)} if is_dataclass(value) else {f.name}
    return out


def apply(cfg, settings: dict):
    """``cfg`` (a settings dataclass) with each dotted setting of ``settings`` replaced; an unknown name is a
    ValueError naming it."""
    unknown = sorted(set(settings) - names(cfg))
    if unknown:
        raise ValueError(f"unknown setting {unknown[0]!r}; expected one of {sorted(names(cfg))}")
    nested: dict[str, dict] = {}
    top = {}
    for name, value in settings.items():
        part, _, field = name.rpartition(".")
        if part:
            nested.setdefault(part, {})[field] = value
        else:
            top[name] = value
    return replace(cfg, **top, **{part: replace(getattr(cfg, part), **kw) for part, kw in nested.items()})


def preset(name: str) -> dict:
    """The settings of cell preset ``name``."""
    if name not in CELL:
        raise ValueError(f"unknown preset {name!r}; expected one of {sorted(CELL)}")
    return CELL[name]
