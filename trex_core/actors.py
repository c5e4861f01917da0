"""Your own policy: a policy that is not a MODT(P), handed to a cell as ``MODULE:FACTORY``.

The factory takes the environment id and returns either an actor (the sampler's protocol,
:class:`trex_core.sampling.Actor`: ``reset(n, ω)``, ``act(obs) -> actions`` for n environments at once,
``update(actions, rewards)``) or a function ``(obs, ω) -> action`` (wrapped in a
:class:`~trex_core.sampling.FunctionActor`). ``MODULE`` is an importable module (the current folder is searched
first) or a ``.py`` file. :func:`load` checks everything before any work: the import, what the factory returns,
and the shape of the actions on a batch of reset observations. The cache key of such a cell names the factory
and a digest of its module's file; a factory whose policy loads weights from elsewhere names them in a
``trex_id`` attribute of what it returns (the shipped behaviour policies do).

A policy that is not a MODT(P) has no transformer to encode sub-trajectories with, so its cell uses the
model-free encoder (:class:`trex_core.encoding.FeatureEncoder`); the proxies are MODT(P)s trained on its D_k as
usual. Where we deviate from the paper: its method needs the expert's own embedding; ours then clusters hand-made
features of the states and actions.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from pathlib import Path

import numpy as np

from . import artifacts, envs
from .sampling import FunctionActor


def load(policy: str, env) -> tuple[object, str]:
    """The actor of ``policy`` (``MODULE:FACTORY``) for ``env`` and its identity for the cache (the spec and a
    digest of the module's file, so an edited policy is sampled again)."""
    module_name, sep, factory_name = policy.partition(":")
    if not sep or not module_name or not factory_name:
        raise ValueError(f"--policy {policy!r}: expected MODULE:FACTORY, e.g. mypolicies:make or path/to/file.py:make")
    try:
        module = _import(module_name)
    except (ImportError, OSError) as e:
        raise ValueError(f"--policy {policy!r}: cannot import {module_name!r}: {e}") from e
    factory = getattr(module, factory_name, None)
    if not callable(factory):
        raise ValueError(f"--policy {policy!r}: {module_name} has no callable {factory_name!r}")
    spec = envs.spec(env)
    try:
        made = factory(spec.env_id)
    except Exception as e:
        raise ValueError(
            f"--policy {policy!r}: {factory_name}({spec.env_id!r}) raised {type(e).__name__}: {e}; expected a "
            "factory that takes the environment id and returns an actor or a function (obs, ω) -> action"
        ) from None
    actor = as_actor(made, f"--policy {policy!r}")
    check(actor, spec, f"--policy {policy!r}")
    source = getattr(module, "__file__", None)
    weights = getattr(actor, "trex_id", None) or getattr(getattr(actor, "fn", None), "trex_id", None)
    code = artifacts.file_digest(Path(source)) if source else "builtin"
    return actor, f"{policy}@{code}" + (f"+{weights}" if weights else "")


def as_actor(obj, what: str = "the policy"):
    """An actor as it is, a function wrapped as one; anything else is an error naming what was given."""
    if all(callable(getattr(obj, m, None)) for m in ("reset", "act", "update")):
        return obj
    if callable(obj):
        return FunctionActor(obj)
    raise ValueError(
        f"{what} returned {type(obj).__name__}; expected an actor (reset(n, ω), act(obs), update(actions, rewards)) "
        "or a function (obs, ω) -> action"
    )


def check(actor, env, what: str = "the policy") -> None:
    """Ask ``actor`` for the actions of two reset observations at the centre of the simplex: an error unless they
    are finite with shape (2, act_dim)."""
    spec = envs.spec(env)
    e = envs.make(spec)
    obs = np.stack([e.reset(seed=s)[0] for s in (0, 1)]).astype(np.float32)
    e.close()
    try:
        actor.reset(2, np.full(spec.n_obj, 1 / spec.n_obj, np.float32))
        actions = np.asarray(actor.act(obs), dtype=np.float64)
    except Exception as e:
        raise ValueError(
            f"{what}: asked for the actions of 2 reset observations of shape {obs.shape}, it raised "
            f"{type(e).__name__}: {e}; expected actions of shape (2, {spec.act_dim})"
        ) from None
    if actions.shape != (2, spec.act_dim):
        raise ValueError(
            f"{what}: actions of shape {actions.shape} for 2 observations; {spec.env_id} expects (2, {spec.act_dim})"
        )
    if not np.isfinite(actions).all():
        raise ValueError(f"{what}: actions {actions.tolist()} are not finite")


class Checked:
    """An actor whose every step is checked (your own policy, in a cell): its actions must have shape
    (observations, act_dim) and be finite, else a ValueError naming the policy and the step, raised before the
    episodes are cached; actions outside the action space (which the sampler clips) are counted
    (``out_of_range`` of ``actions``)."""

    def __init__(self, actor, env, what: str = "the policy"):
        e = envs.make(envs.spec(env))
        space = e.action_space
        e.close()
        self.actor, self.what, self.low, self.high = actor, what, space.low, space.high
        self.step, self.out_of_range, self.actions = 0, 0, 0

    def reset(self, n, preference):
        self.step = 0
        return self.actor.reset(n, preference)

    def act(self, obs):
        a = np.asarray(self.actor.act(obs), dtype=np.float64)
        if a.shape != (len(obs), len(self.low)):
            raise ValueError(
                f"{self.what}: at step {self.step}, actions of shape {a.shape} for {len(obs)} observations; "
                f"expected ({len(obs)}, {len(self.low)})"
            )
        if not np.isfinite(a).all():
            raise ValueError(
                f"{self.what}: at step {self.step}, {int((~np.isfinite(a)).sum())} of {a.size} action entries "
                "are not finite; expected finite actions"
            )
        self.out_of_range += int(((a < self.low) | (a > self.high)).any(axis=1).sum())
        self.actions += len(a)
        self.step += 1
        return a

    def update(self, actions, rewards):
        return self.actor.update(actions, rewards)


def _import(name: str):
    if name.endswith(".py"):
        path = Path(name).resolve()
        spec = importlib.util.spec_from_file_location(path.stem, path)
        if spec is None or spec.loader is None:
            raise ImportError(f"{path} is not a Python file")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module
    if str(Path.cwd()) not in sys.path:
        sys.path.insert(0, str(Path.cwd()))
    return importlib.import_module(name)
