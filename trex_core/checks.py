"""Every setting checked before any work: the rules a settings dataclass states for its fields.

A settings dataclass (:class:`trex_core.sampling.SampleConfig`, :class:`trex_core.training.TrainConfig`, ...)
has a ``check(prefix)`` method that calls :func:`fields` with one rule per number or name it holds; the cell's
:meth:`trex_core.pipeline.CellConfig.validate` calls them all with the dotted names a user sets them by
(``sample.epsilon``, ``proxy.steps``), before a folder exists. A number must be a number of its type, finite
(NaN passes every comparison's negation) and in its range; an error is one line naming the setting, the value,
and what was expected. A number field without a rule is a programming error, so a new setting cannot go
unchecked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from dataclasses import fields as _fields


@dataclass(frozen=True)
class Rule:
    """What a setting accepts: a number in [lo, hi] (an end open where ``open_lo`` / ``open_hi``), or one of
    ``choices``."""

    lo: float = -math.inf
    hi: float = math.inf
    open_lo: bool = False
    open_hi: bool = False
    choices: tuple = ()

    def ok(self, v) -> bool:
        if self.choices:
            return v in self.choices
        above = v > self.lo if self.open_lo else v >= self.lo
        below = v < self.hi if self.open_hi else v <= self.hi
        return above and below

    def expected(self) -> str:
        if self.choices:
            return f"one of {list(self.choices)}"
        if self.hi == math.inf:
            return f"{'more than' if self.open_lo else 'at least'} {self.lo:g}"
        lo, hi = "(" if self.open_lo else "[", ")" if self.open_hi else "]"
        return f"a number in {lo}{self.lo:g}, {self.hi:g}{hi}"


def at_least(lo: float) -> Rule:
    return Rule(lo=lo)


def positive() -> Rule:
    return Rule(lo=0, open_lo=True)


def within(lo: float, hi: float, open_lo: bool = False, open_hi: bool = False) -> Rule:
    return Rule(lo=lo, hi=hi, open_lo=open_lo, open_hi=open_hi)


def one_of(*choices) -> Rule:
    return Rule(choices=tuple(choices))


#: a seed: numpy and torch take non-negative integers
SEED = at_least(0)


def fields(obj, prefix: str = "", **rules: Rule) -> None:
    """Check every field of the dataclass ``obj`` named in ``rules``: an ``int`` field holds an integer (not a
    bool), a ``float`` field a finite real number, and each value meets its rule. Raises ValueError naming
    ``prefix + name``. Every ``int`` or ``float`` field must have a rule (a TypeError otherwise: the dataclass
    forgot one)."""
    for f in _fields(obj):
        kind = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", "")
        v, name = getattr(obj, f.name), prefix + f.name
        if kind in ("int", "float") and f.name not in rules:
            raise TypeError(f"{type(obj).__name__}.{f.name} has no rule in its check(): every number needs one")
        if f.name not in rules:
            continue
        rule = rules[f.name]
        if kind == "int" and (isinstance(v, bool) or not isinstance(v, int)):
            raise ValueError(f"{name}={v!r}: expected an integer, {rule.expected()}")
        if kind == "float" and (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)):
            raise ValueError(f"{name}={v!r}: expected a finite number, {rule.expected()}")
        if not rule.ok(v):
            raise ValueError(f"{name}={v!r}: expected {rule.expected()}")


def layers(value, name: str) -> None:
    """Hidden layers of a network: a non-empty sequence of positive integers."""
    ok = len(value) > 0 and all(isinstance(n, int) and not isinstance(n, bool) and n >= 1 for n in value)
    if not ok:
        raise ValueError(f"{name}={list(value)!r}: expected hidden layer widths, positive integers (e.g. 256 256)")
