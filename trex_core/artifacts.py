"""Saving stage outputs: dataclasses of numpy arrays as npz, dicts as json, models as pt.

Every write is atomic (a temporary file in the same folder, then
``os.replace``), so a run killed at any moment leaves either the old file or
the new one, never half of one. A file that cannot be read back raises
:class:`ArtifactError` naming the path.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
import tempfile
import zipfile
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import torch

T = TypeVar("T")


_UMASK = os.umask(0)
os.umask(_UMASK)


class ArtifactError(RuntimeError):
    """A stage output or checkpoint is missing, truncated or of the wrong kind."""


def check_room(path: Path, need: int) -> None:
    """Before any work: the folder ``path`` (existing or to be made) can be written, and its disk has about
    ``need`` bytes free; a ValueError in one line naming the place and the cause otherwise."""
    path, base = Path(path), Path(path)
    while not base.exists() and base != base.parent:
        base = base.parent
    if not base.is_dir():
        raise ValueError(f"{base} is a file: expected a folder (or nothing) there to hold {path}")
    if not os.access(base, os.W_OK | os.X_OK):
        raise ValueError(f"{base} is not writable by this user: expected a writable folder to hold {path}")
    free = shutil.disk_usage(base).free
    if free < need:
        raise ValueError(
            f"{base}'s disk has {free / 1e6:.1f} MB free: this run needs about {need / 1e6:.1f} MB under {path}"
        )


#: the locks this process holds ({path: its open file}, :func:`hold`)
_HELD: dict[str, Any] = {}


def hold(path: Path):
    """An exclusive lock on the file ``path`` (made if missing) until the function that took it returns
    (:func:`releases_holds`) or the process ends (a SIGKILL included); another process gets a ValueError naming
    the process that holds it. Holding it again from the same process replaces the old hold."""
    import fcntl

    if str(path) in _HELD:
        _HELD.pop(str(path)).close()
    f = open(path, "a+")
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        f.seek(0)
        holder = f.read().strip() or "another process"
        f.close()
        raise ValueError(f"{path.parent} is in use by {holder}: wait for it to finish, or stop it") from None
    f.truncate(0)
    f.write(f"process {os.getpid()}")
    f.flush()
    _HELD[str(path)] = f
    return f


def releases_holds(fn):
    """``fn`` releasing, when it returns or raises, every lock it took with :func:`hold`."""
    import functools

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        before = set(_HELD)
        try:
            return fn(*args, **kwargs)
        finally:
            for path in set(_HELD) - before:
                _HELD.pop(path).close()

    return wrapper


def atomic_write(path: Path, write) -> Path:
    """Call ``write(file)`` on a temporary file beside ``path``, then rename it over ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes it private; the result is an ordinary file
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def save_json(path: Path, obj: Any) -> Path:
    return atomic_write(path, lambda f: f.write(json.dumps(obj, indent=2, default=_jsonable).encode()))


def load_json(path: Path) -> Any:
    try:
        return json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise ArtifactError(f"cannot read JSON artifact {path}: {e}") from e


def _jsonable(x):
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, Path):
        return str(x)
    raise TypeError(f"not JSON serialisable: {type(x)}")


def save_arrays(path: Path, obj, compressed: bool = False) -> Path:
    """Save a dataclass whose fields are numpy arrays, numbers or strings (``compressed``: deflated, for what is
    committed)."""
    fields = {f.name: np.asarray(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    write = np.savez_compressed if compressed else np.savez
    return atomic_write(path, lambda f: write(f, **fields))


def load_arrays(cls: type[T], path: Path) -> T:
    """Rebuild a dataclass saved by :func:`save_arrays`; raises ArtifactError when unreadable."""
    try:
        with np.load(path, allow_pickle=False) as z:
            kwargs = {}
            for f in dataclasses.fields(cls):
                a = z[f.name]
                kwargs[f.name] = a.item() if a.ndim == 0 else a
        return cls(**kwargs)
    except (OSError, KeyError, ValueError, zipfile.BadZipFile, EOFError) as e:
        raise ArtifactError(f"cannot read {cls.__name__} artifact {path}: {e}") from e


def save_checkpoint(path: Path, ckpt: dict) -> Path:
    return atomic_write(path, lambda f: torch.save(ckpt, f))


def load_checkpoint(path: Path) -> dict:
    """torch.load with weights_only=True; a truncated or foreign file raises ArtifactError."""
    path = Path(path)
    if not path.exists():
        raise ArtifactError(f"checkpoint {path} does not exist")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # torch raises several kinds for a damaged file; its message advises an unsafe load
        raise ArtifactError(f"checkpoint {path} is corrupted or not a trex checkpoint ({type(e).__name__})") from None
    if not isinstance(ckpt, dict) or "model" not in ckpt or "config" not in ckpt:
        raise ArtifactError(f"checkpoint {path} is not a trex checkpoint (expected keys 'model' and 'config')")
    return ckpt


#: the metadata of a settings field added after results were cached under its dataclass
#: (``field(default=..., metadata=ADDED_LATER)``): at its default the field stays out of keys (:func:`key_dict`), so
#: what was cached before it existed keeps its key and is not computed again
ADDED_LATER = {"added_later": True}


def _key_fields(obj) -> list[dataclasses.Field]:
    """The fields of a dataclass instance that keys hold: all but those marked :data:`ADDED_LATER` at their
    default."""
    return [
        f for f in dataclasses.fields(obj) if not (f.metadata.get("added_later") and getattr(obj, f.name) == f.default)
    ]


def key_dict(obj: Any) -> Any:
    """``dataclasses.asdict`` for keys: dataclasses (nested ones too, in lists and dicts) as dicts, without the
    fields marked :data:`ADDED_LATER` that hold their default."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: key_dict(getattr(obj, f.name)) for f in _key_fields(obj)}
    if isinstance(obj, (list, tuple)):
        return type(obj)(key_dict(v) for v in obj)
    if isinstance(obj, dict):
        return {k: key_dict(v) for k, v in obj.items()}
    return obj


def key_repr(obj: Any) -> str:
    """``repr`` for keys: a dataclass's repr (nested ones too) without the fields marked :data:`ADDED_LATER` that
    hold their default, so a key written as a repr before a field existed is the same."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        shown = [f"{f.name}={key_repr(getattr(obj, f.name))}" for f in _key_fields(obj) if f.repr]
        return f"{type(obj).__qualname__}({', '.join(shown)})"
    if isinstance(obj, list):
        return "[" + ", ".join(map(key_repr, obj)) + "]"
    if isinstance(obj, tuple) and type(obj) is tuple:
        return "(" + ", ".join(map(key_repr, obj)) + ("," if len(obj) == 1 else "") + ")"
    if isinstance(obj, dict):
        return "{" + ", ".join(f"{key_repr(k)}: {key_repr(v)}" for k, v in obj.items()) + "}"
    return repr(obj)


def digest(*parts: Any) -> str:
    """A short hash of JSON-able parts (dataclasses, also inside lists and dicts, are converted with
    :func:`key_dict`)."""
    norm = [key_dict(p) for p in parts]
    return hashlib.sha256(json.dumps(norm, sort_keys=True, default=_jsonable).encode()).hexdigest()[:12]


def file_digest(path: Path, length: int | None = 12) -> str:
    """The sha256 of a file's bytes, hex, its first ``length`` characters (None: all of it)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()[:length]
