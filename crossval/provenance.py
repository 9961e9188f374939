"""What made a result: crossval's version, the commit of the checkout it ran from (and whether its code had
uncommitted changes), the date. Every report page and ``results.json`` carry it."""

from __future__ import annotations

import datetime
import functools
import subprocess
from pathlib import Path

from . import __version__

#: what decides the results: a change here is an "uncommitted change" (a regenerated report is not)
_CODE_PATHS = ("crossval", "models", "pyproject.toml")


def _git(root: Path, *args: str) -> str | None:
    try:
        proc = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return proc.stdout.strip() if proc.returncode == 0 else None


@functools.lru_cache(maxsize=1)
def build_info() -> dict:
    """``{"crossval": version, "commit": sha or None, "uncommitted_changes": bool or None, "date": ISO date}``.

    The commit is that of the git checkout the package was imported from (None for an installed copy, which
    knows only its version); uncommitted changes are looked for in the code and the shipped scenarios only.
    """
    root = Path(__file__).resolve().parent.parent
    commit = _git(root, "rev-parse", "HEAD") if (root / ".git").exists() else None
    dirty = None
    if commit:
        status = _git(root, "status", "--porcelain", "--", *_CODE_PATHS)
        dirty = None if status is None else bool(status)
    return {"crossval": __version__, "commit": commit, "uncommitted_changes": dirty,
            "date": datetime.date.today().isoformat()}


def stamp(info: dict | None = None) -> str:
    """One line for a page: ``crossval 0.1.0 · commit 1a2b3c4d5e6f (uncommitted changes) · 2026-12-19``."""
    info = info or build_info()
    if info["commit"] is None:
        commit = "commit unknown (an installed copy, not a checkout)"
    else:
        commit = f"commit {info['commit'][:12]}" + (" (uncommitted changes)" if info["uncommitted_changes"] else "")
    return f"crossval {info['crossval']} · {commit} · {info['date']}"
