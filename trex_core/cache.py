"""Caching of a cell's stages: one idiom for every stage, keys that notice code changes, damaged files detected.

A stage (sampling, segments, ...) lives in one folder of its cell's run
directory, ``runs/<env>/<preference>/seed<n>/<stage>/``, with ``key.json``:
a digest of the stage's name, its **version** (:data:`VERSIONS`) and
everything its output depends on (settings, the expert's digest, the key of
the stage before it).

* **Opening** a stage (:class:`Stage`) compares the key: when it differs, the
  folder's old files are removed and the new key is written *at once*, before
  any work, so what a first run finishes is kept when it is killed: every item
  (a dataset, a proxy's checkpoint, its returns) is written atomically and is
  valid on its own.
* **Items** (:meth:`Stage.item`): each file has a ``<file>.sha256`` beside it,
  written after the file. An item is reused only when the file's digest matches
  it and it loads; a truncated or altered file, or one without its digest, is
  reported (a warning naming the path) and computed again. Items of one stage
  may be computed by several processes at once (the proxies of a cell): each
  writes only its own files.
* **Code changes.** A key covers the inputs, not the code. Each stage therefore
  carries a version number in :data:`VERSIONS`, which is part of its key: a
  change to the code that changes a stage's results must bump that stage's
  version (and so invalidates that stage and every stage after it, whose keys
  chain), while a refactor that changes no number keeps every cache and the
  committed book. ``tests/test_fingerprints.py`` enforces this: it runs each
  stage on a fixed recorded input and compares its output with the one
  recorded for the stage's version in ``tests/data/recorded/`` (floats within a
  tolerance the test measures, so it holds on any CPU); a change of results
  without a version bump fails there (re-record with
  ``TREX_RECORD_FINGERPRINTS=1 pytest tests/test_fingerprints.py`` after the bump).
  The book's notebook keys include :data:`VERSIONS` too.
* **One rule everywhere.** The expert recipe's steps are stages of the same kind in its work directory
  (``behaviour/``, ``dataset/``, ``modt/``, :mod:`trex_core.experts.recipe`); the book's notebook keys are the
  same :func:`~trex_core.artifacts.digest` of the same parts. A folder opened with another key is emptied (a
  warning names it when it held results: an hour of behaviour training is not removed silently) and computed
  again. What trains for long (a behaviour policy, a MODT) also resumes inside its stage from its own log, under
  the same key.
"""

from __future__ import annotations

import shutil
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from . import artifacts

T = TypeVar("T")

#: version of each stage's results; bump one when a code change changes what that stage computes
VERSIONS = {
    "sampling": 1,
    "segments": 1,
    "encoding": 1,
    "clustering": 1,
    "evaluation": 1,
    "policies": 2,  # 2: one conditioning for every proxy of a cell, seed replicates and controls
    "policies-common": 1,  # the same proxies trained with common random numbers (CellConfig.coupling)
    "warm-start": 1,  # π_c and the controls fine-tuned from π_k (CellConfig.proxy_method)
    "attribution": 3,  # 2: intervals and the random-removal control; 3: per-objective verdicts, the control as a null
}
#: stages added after cells were recorded: a record's or a notebook's key holds their versions only where it uses
#: them (:func:`versions`), so adding one stales nothing that does not
OPTIONAL = {"policies-common"}


def versions(*used: str) -> dict[str, int]:
    """:data:`VERSIONS` as keys hold them: every stage but the :data:`OPTIONAL` ones not in ``used``."""
    return {k: v for k, v in VERSIONS.items() if k not in OPTIONAL or k in used}


#: version of each stage of the expert recipe (:func:`trex_core.experts.train_expert`); apart from
#: :data:`VERSIONS`, which the cells' records and the book's notebook keys hold (a cell's key holds its expert's
#: digest instead)
RECIPE_VERSIONS = {
    "behaviour": 1,  # the behaviour policy (its budget, where it can be trained on, is not in the key)
    "behaviour_map": 1,  # its front and the map from ω to the behaviour it plays (trex_core.experts.targets)
    "dataset": 1,  # the D4MORL-layout dataset the behaviour policy collects
    "modt": 1,  # the expert MODT(P) trained on it
    "dagger": 1,  # its DAgger rounds (trex_core.experts.dagger)
}


def sha256(path: Path) -> str:
    """The full sha256 of an item's file (what its ``.sha256`` sidecar records)."""
    return artifacts.file_digest(path, length=None)


class NotComputed(RuntimeError):
    """A read-only stage (``Stage(..., readonly=True)``) lacks what it was asked for."""


class Stage:
    """One cached stage of a cell. ``Stage(root, name, *key_parts)`` opens ``root/name``: a folder whose key
    differs from ``digest(name, VERSIONS[name], *key_parts)`` is emptied and given the new key. With
    ``readonly=True`` nothing is removed, written or computed: a stage or item that is not there (with this key)
    raises :class:`NotComputed` (the book's summary chapters read the cells this way)."""

    def __init__(self, root: Path, name: str, *key_parts, readonly: bool = False):
        versions = {**VERSIONS, **RECIPE_VERSIONS}
        if name not in versions:
            raise ValueError(f"unknown stage {name!r}; expected one of {sorted(versions)}")
        self.name, self.dir = name, Path(root) / name
        self.key = artifacts.digest(name, versions[name], *key_parts)
        key_file = self.dir / "key.json"
        why = "not computed with these settings"
        try:
            old = artifacts.load_json(key_file).get("key") if key_file.exists() else None
        except (artifacts.ArtifactError, AttributeError):  # not JSON, or JSON that is not a key's
            old, why = None, f"whose key ({key_file.name}) cannot be read (damaged?)"
        self.reused, self.readonly = old == self.key, readonly
        if not self.reused and readonly:
            raise NotComputed(f"{self.dir} holds no results for these settings (stage {name!r} was not run with them)")
        if not self.reused:
            if self.dir.exists():
                if any(p.name != "key.json" for p in self.dir.iterdir()):
                    warnings.warn(f"{self.dir} holds results {why} (stage {name!r}); removing them", stacklevel=2)
                shutil.rmtree(self.dir)
            self.dir.mkdir(parents=True)
            artifacts.save_json(key_file, {"key": self.key, "stage": name, "version": versions[name]})

    @classmethod
    def at(cls, directory: Path) -> Stage:
        """A stage already opened (by another process): its items, without comparing or writing the key."""
        stage = cls.__new__(cls)
        stage.dir, stage.name, stage.reused, stage.readonly = Path(directory), Path(directory).name, True, False
        return stage

    def path(self, name: str) -> Path:
        return self.dir / name

    def valid(self, name: str) -> bool:
        """Whether item ``name`` is there with its digest, and the file matches it (a warning when it does not)."""
        path, sidecar = self.path(name), self.path(name + ".sha256")
        if not path.exists():
            return False
        if not sidecar.exists():
            warnings.warn(
                f"{path} has no recorded digest (interrupted while written?); computing it again", stacklevel=3
            )
            return False
        if sidecar.read_text().strip() != sha256(path):
            warnings.warn(f"{path} does not match its recorded digest (damaged); computing it again", stacklevel=3)
            return False
        return True

    def seal(self, name: str) -> None:
        """Record the digest of item ``name``, just written."""
        path = self.path(name)
        artifacts.atomic_write(self.path(name + ".sha256"), lambda f: f.write(sha256(path).encode()))

    def sealed(self, *names: str) -> bool:
        """Whether every one of the items was written to the end (its digest recorded); not checked against it."""
        return all(self.path(n + ".sha256").exists() for n in names)

    def forget(self, name: str) -> None:
        self.path(name + ".sha256").unlink(missing_ok=True)
        self.path(name).unlink(missing_ok=True)

    def item(
        self, name: str, load: Callable[[Path], T], compute: Callable[[], T], save: Callable[[Path, T], object]
    ) -> T:
        """The item ``name``: loaded when valid, else ``compute()`` saved with ``save(path, value)`` and sealed."""
        if self.valid(name):
            try:
                return load(self.path(name))
            except artifacts.ArtifactError as e:
                if self.readonly:
                    raise NotComputed(str(e)) from e
                warnings.warn(f"{e}; computing it again", stacklevel=2)
        if self.readonly:
            raise NotComputed(f"{self.path(name)} was not computed (or is damaged)")
        self.forget(name)
        value = compute()
        save(self.path(name), value)
        self.seal(name)
        return value

    def arrays(self, name: str, cls: type[T], compute: Callable[[], T]) -> T:
        """:meth:`item` for a dataclass of numpy arrays (npz)."""
        return self.item(name, lambda p: artifacts.load_arrays(cls, p), compute, artifacts.save_arrays)
