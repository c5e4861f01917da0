"""The D4MORL dataset layout (PEDA's): a pickled list of trajectories, each a dict of numpy arrays
(observations, actions, next_observations, raw_rewards, preference, terminals), so PEDA's real files can be
used in place of the recipe's own data.
"""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np

from .. import artifacts
from ..training import Trajectories

KEYS = ("observations", "actions", "next_observations", "raw_rewards", "preference", "terminals")

#: what a D4MORL pickle may contain: numpy arrays, their dtypes and scalars (plus lists, dicts, numbers and
#: strings, which pickle builds without a global)
_GLOBALS = {
    ("numpy.core.multiarray", "_reconstruct"),
    ("numpy._core.multiarray", "_reconstruct"),
    ("numpy.core.multiarray", "scalar"),
    ("numpy._core.multiarray", "scalar"),
    ("numpy", "ndarray"),
    ("numpy", "dtype"),
}


class _Unpickler(pickle.Unpickler):
    """Unpickles only the layout's own types: a crafted file that names any other callable is refused before it
    runs (``pickle.load`` would call it)."""

    def find_class(self, module: str, name: str):
        if (module, name) in _GLOBALS:
            return super().find_class(module, name)
        raise pickle.UnpicklingError(
            f"refused global {module}.{name}: "
            "a D4MORL dataset holds only numpy arrays, lists, dicts, numbers and strings"
        )


def trajectory(obs, actions, rewards, w) -> dict:
    """One trajectory in the layout; the next observation of the last step is not known to a rollout, so the
    last one is repeated (D4MORL marks that step terminal)."""
    n = len(obs)
    return {
        "observations": obs,
        "actions": actions,
        "next_observations": np.concatenate([obs[1:], obs[-1:]]),
        "raw_rewards": rewards,
        "preference": np.tile(w, (n, 1)),
        "terminals": np.arange(n) == n - 1,
    }


def save(data: list[dict], path: Path) -> None:
    """Write trajectories in the layout (atomically)."""
    artifacts.atomic_write(Path(path), lambda f: pickle.dump(data, f))


def load(path_or_data) -> Trajectories:
    """Read a D4MORL-layout dataset (file or list of dicts) into :class:`Trajectories`, checking keys and shapes.

    A file is read with a restricted unpickler (numpy arrays and dtypes, lists, dicts, scalars, strings), so a
    crafted pickle cannot run code."""
    if isinstance(path_or_data, (str, Path)):
        try:
            with open(path_or_data, "rb") as f:
                data = _Unpickler(f).load()
        except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ValueError) as e:
            raise artifacts.ArtifactError(f"cannot read dataset {path_or_data}: {e}") from e
    else:
        data = path_or_data
    if not isinstance(data, list) or not data:
        raise ValueError(f"a D4MORL dataset is a non-empty list of trajectories; got {type(data).__name__}")
    for i, tr in enumerate(data):
        missing = [k for k in KEYS if k not in tr]
        if missing:
            raise ValueError(f"trajectory {i} lacks key(s) {missing}; the D4MORL layout has {list(KEYS)}")
        n = len(tr["observations"])
        for k in KEYS:
            if len(tr[k]) != n:
                raise ValueError(f"trajectory {i}: {k} has {len(tr[k])} rows, observations has {n}")
        if np.ndim(tr["raw_rewards"]) != 2 or np.shape(tr["preference"]) != np.shape(tr["raw_rewards"]):
            raise ValueError(
                f"trajectory {i}: raw_rewards {np.shape(tr['raw_rewards'])} and "
                f"preference {np.shape(tr['preference'])} "
                "must both be (T, n_obj)"
            )
    L = max(len(tr["observations"]) for tr in data)
    N = len(data)

    def pad(key, dtype=np.float32):
        first = np.asarray(data[0][key])
        out = np.zeros((N, L, *first.shape[1:]), dtype)
        for i, tr in enumerate(data):
            out[i, : len(tr[key])] = tr[key]
        return out

    obs, act, rew = pad("observations"), pad("actions"), pad("raw_rewards")
    w = np.stack([np.asarray(tr["preference"][0], np.float32) for tr in data])
    suffix = np.flip(np.cumsum(np.flip(rew, 1), 1), 1)
    lengths = np.array([len(tr["observations"]) for tr in data])
    ts = np.broadcast_to(np.arange(L), (N, L)).copy()
    return Trajectories(obs, act, suffix * w[:, None, :], ts, w, lengths, rew.sum(1))
