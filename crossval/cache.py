"""The result cache: one engine run's time history kept by what decides it, so a rerun that changes nothing
recomputes nothing (``all`` after editing one scenario reruns that scenario's drops only).

An entry's key is the SHA-256 of the engine's name, the scenario's content (:func:`crossval.scenario.content`:
after ``extends`` and overrides, the curve's rows, not its path or name), the resolved settings, the engine's and
its simulator's versions and :func:`code_digest` (every source file of this crossval, so an edited line is a new
key whatever the version says). An entry is one ``.npz`` (``numpy.load`` with ``allow_pickle=False``: loading it
runs no code) holding the arrays, the provenance as JSON and a SHA-256 over both; an entry whose digest or key does
not match, or that cannot be read, is ignored and replaced, never trusted.

Where: ``results/`` in the per-user cache folder (``crossval.io.user_cache_folder``: this user's, no one else can
write it or a folder on the way; otherwise no cache at all). On or off: the environment's
``CROSSVAL_RESULT_CACHE`` (``auto``: that folder; a path: that folder, checked alike; unset, empty or ``off``:
none), so the library (``Engine.run`` from Python, the tests) computes everything unless asked, and the command
line turns it on (``--no-cache`` keeps it off; ``all --check`` never uses it: it checks what the code computes).
Its size is kept under :data:`MAX_BYTES` by removing the entries used longest ago. A well-kept library
(joblib.Memory, diskcache) was not taken: both pickle, and loading a pickle runs whatever it holds.
"""

from __future__ import annotations

import functools
import hashlib
import io
import json
import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .io import OutputFailure, atomic_write_bytes, safe_folder, user_cache_folder

ENV = "CROSSVAL_RESULT_CACHE"
#: the cache's size bound [bytes]: past it the entries used longest ago go
MAX_BYTES = 2 * 2**30
_SUFFIX = ".npz"


def folder() -> Path | None:
    """The results folder in use, made if need be, or None (off, or no folder that can be trusted)."""
    setting = os.environ.get(ENV, "").strip()
    if setting in ("", "off", "0"):
        return None
    if setting == "auto":
        base = user_cache_folder()
        if base is None:
            return None
        where = base / "results"
    else:
        where = Path(setting)
        if not where.is_absolute():
            return None
    try:
        where.mkdir(mode=0o700, parents=True, exist_ok=True)
    except OSError:
        return None
    return where if safe_folder(where) else None


@functools.lru_cache(maxsize=1)
def code_digest() -> str:
    """SHA-256 over this crossval's source files (path and content, in a fixed order)."""
    root = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        digest.update(str(path.relative_to(root)).encode())
        digest.update(b"\0")
        digest.update(path.read_bytes())
        digest.update(b"\0")
    return digest.hexdigest()


def key(description: str) -> str:
    """The key of one run from ``description``, the canonical JSON of what decides its numbers (the engine, the
    scenario's content, the resolved settings, the versions: ``Engine.run``), and :func:`code_digest`."""
    return hashlib.sha256(description.encode("utf-8") + b"\0" + code_digest().encode()).hexdigest()


def _digest(arrays: Mapping[str, np.ndarray], meta: str) -> str:
    digest = hashlib.sha256(meta.encode("utf-8"))
    for name in sorted(arrays):
        values = np.ascontiguousarray(arrays[name], dtype=float)
        digest.update(name.encode() + b"\0" + str(values.shape).encode() + b"\0" + values.tobytes())
    return digest.hexdigest()


def load(entry_key: str) -> tuple[dict[str, np.ndarray], dict] | None:
    """(arrays, provenance) of the entry ``entry_key``, or None (no cache, no entry, or an entry not verified:
    then it is removed)."""
    where = folder()
    if where is None:
        return None
    path = where / f"{entry_key}{_SUFFIX}"
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: np.array(data[name], dtype=float) for name in data.files if name not in ("meta", "digest")}
            meta_text, digest = str(data["meta"]), str(data["digest"])
        meta = json.loads(meta_text)
        if meta.get("key") != entry_key or digest != _digest(arrays, meta_text):
            raise ValueError("not this entry")
    except FileNotFoundError:
        return None
    except Exception:  # truncated, corrupt, foreign: never trusted, rewritten by the next store
        try:
            path.unlink()
        except OSError:
            pass
        return None
    try:
        os.utime(path)  # used now: the last to go when the cache is trimmed
    except OSError:
        pass
    return arrays, meta


def store(entry_key: str, arrays: Mapping[str, np.ndarray], meta: Mapping[str, Any]) -> None:
    """Keep one entry (atomically: a reader sees all of it or none); a cache that cannot be written is skipped."""
    where = folder()
    if where is None:
        return
    meta_text = json.dumps({**meta, "key": entry_key}, allow_nan=True)  # in its order: settings read back alike
    buffer = io.BytesIO()
    plain = {name: np.ascontiguousarray(values, dtype=float) for name, values in arrays.items()}
    np.savez(buffer, meta=np.array(meta_text), digest=np.array(_digest(plain, meta_text)), **plain)
    try:
        atomic_write_bytes(where / f"{entry_key}{_SUFFIX}", buffer.getvalue())
    except OutputFailure:  # a full disk or a removed folder costs the cache, never the run
        return
    _trim(where)


def _entries(where: Path) -> list[tuple[float, int, Path]]:
    out = []
    for path in where.glob(f"*{_SUFFIX}"):
        try:
            info = path.stat()
        except OSError:
            continue
        out.append((info.st_mtime, info.st_size, path))
    return out


def _trim(where: Path, limit: int = MAX_BYTES) -> None:
    entries = sorted(_entries(where))
    total = sum(size for _, size, _ in entries)
    for _, size, path in entries:
        if total <= limit:
            break
        try:
            path.unlink()
            total -= size
        except OSError:
            pass


def clear() -> tuple[int, int]:
    """Remove every entry; (entries, bytes) removed."""
    where = folder()
    if where is None:
        return 0, 0
    count = size = 0
    for _, bytes_, path in _entries(where):
        try:
            path.unlink()
            count, size = count + 1, size + bytes_
        except OSError:
            pass
    return count, size
