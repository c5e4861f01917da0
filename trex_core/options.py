"""Settings dataclasses as command-line options: one ``--prefix-field`` per field, its docstring as the help.

Nothing is defined twice: the options, their defaults and their help come from the dataclasses (and the
dataclasses they extend), read with :mod:`inspect` and :mod:`ast`.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import textwrap


def field_docs(cls) -> dict[str, str]:
    """The docstring under each field of a dataclass and of the dataclasses it extends (read from their source)."""
    docs = {}
    for klass in reversed([k for k in cls.__mro__ if dataclasses.is_dataclass(k)]):
        body = ast.parse(textwrap.dedent(inspect.getsource(klass))).body[0].body
        for a, b in zip(body, body[1:]):
            if isinstance(a, ast.AnnAssign) and isinstance(b, ast.Expr) and isinstance(b.value, ast.Constant):
                docs[a.target.id] = " ".join(b.value.value.split())
    return docs


def add_fields(
    parser, cls, prefix: str = "", skip=(), defaults=None, per_env: dict | None = None, dotted: str | None = None
):
    """One ``--prefix-field`` option per scalar field of a settings dataclass (defaults from ``defaults`` if given);
    with ``dotted`` (``"sample."``, ``"proxy."``), each also answers to the setting's dotted name, as ``--dry-run``
    prints it and the presets and profiles name it (``--sample.m``, ``--proxy.steps``).
    ``per_env`` ({environment: an instance of ``cls``}): the settings each environment uses where the option is not
    given; the options then have no default on the command line and their help lists the values that differ."""
    docs = field_docs(cls)
    group = parser.add_argument_group(f"{cls.__name__} ({cls.__doc__.strip().splitlines()[0]})")
    for f in dataclasses.fields(cls):
        nested = f.default_factory if f.default_factory is not dataclasses.MISSING else None
        if f.name in skip or dataclasses.is_dataclass(nested):
            continue
        default = f.default if f.default is not dataclasses.MISSING else None
        if defaults is not None:
            default = getattr(defaults, f.name)
        kind = {
            "int": int,
            "float": float,
            "str": str,
            "bool": _bool,
            "tuple[int, ...]": int,
            "tuple[float, ...]": float,
        }.get(str(f.type).split(" |")[0])
        if kind is None:
            continue
        shown = _shown(default, {env: getattr(v, f.name) for env, v in (per_env or {}).items()})
        names = [f"--{prefix}{f.name.replace('_', '-')}"]
        names += [f"--{dotted}{f.name}"] if dotted is not None and f"--{dotted}{f.name}" != names[0] else []
        group.add_argument(
            *names,
            dest=f"{prefix.replace('-', '_')}{f.name}",
            type=kind,
            nargs="+" if str(f.type).startswith("tuple") else None,
            default=None if per_env else default,
            help=f"{docs.get(f.name, '')} (default: {shown})".replace("%", "%%"),  # argparse formats help with %
        )


def _shown(default, by_env: dict) -> str:
    """A default as the help states it: the value, or each value an environment uses instead and then the value."""
    other: dict = {}
    for env, v in by_env.items():
        if v != default:
            other.setdefault(_plain(v), []).append(env)
    if not other:
        return _plain(default)
    return "; ".join(f"{v} for {', '.join(envs)}" for v, envs in other.items()) + f"; else {_plain(default)}"


def _plain(v) -> str:
    """A value as it is typed on the command line (a tuple as its items)."""
    return " ".join(map(str, v)) if isinstance(v, (tuple, list)) else str(v)


def _bool(s: str) -> bool:
    if s.lower() in ("1", "true", "yes"):
        return True
    if s.lower() in ("0", "false", "no"):
        return False
    raise argparse.ArgumentTypeError(f"expected true/false, got {s!r}")


def given(args, prefix: str, cls) -> dict:
    """The fields of ``cls`` given on the command line (options without a default that were not given: None)."""
    out = {f.name: getattr(args, f"{prefix}{f.name}", None) for f in dataclasses.fields(cls)}
    return {k: tuple(v) if isinstance(v, list) else v for k, v in out.items() if v is not None}


def collect(args, cls, prefix: str = "", **overrides):
    names = {f.name for f in dataclasses.fields(cls)}
    kw = {n: getattr(args, f"{prefix}{n}") for n in names if hasattr(args, f"{prefix}{n}")}
    kw = {n: tuple(v) if isinstance(v, list) else v for n, v in kw.items()}
    return cls(**{**kw, **overrides})


def sources(options) -> dict[str, str]:
    """``trex pla``'s given options as :func:`trex_core.pipeline.resolved`'s sources: the setting each one sets, and
    the option as it was typed (``options``: destinations, or a dict of destination -> the spelling given)."""
    prefixes = {"cluster_": "cluster.", "proxy_": "proxy."}
    from .sampling import SampleConfig
    from .segments import SegmentConfig

    nested = {f.name: f"sample.{f.name}" for f in dataclasses.fields(SampleConfig)}
    nested |= {f.name: f"segment.{f.name}" for f in dataclasses.fields(SegmentConfig)}
    from .pipeline import CellConfig

    top = {f.name for f in dataclasses.fields(CellConfig)}
    out = {}
    for dest in options:
        prefix = None if dest in top else next((p for p in prefixes if dest.startswith(p)), None)
        name = prefixes[prefix] + dest.removeprefix(prefix) if prefix else nested.get(dest, dest)
        typed = options[dest] if isinstance(options, dict) else "--" + dest.replace("_", "-")
        out[name] = f"option {typed}"
    return out
