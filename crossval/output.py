"""One output path for every command's machine-readable result: ``--json`` prints one JSON document on stdout
(``--json-file FILE`` writes it to a file instead, where a command offers that), with the same header on every
command:

- ``schema``: :data:`SCHEMA`, the version of this layout (raised when a key changes meaning or goes);
- ``command``: the command that made it (``run``, ``compare``, ``sweep``, ...);
- ``crossval``: what made it (version, commit, uncommitted changes, date: :func:`crossval.provenance.build_info`);
- ``units``: the unit of every channel; every other number is SI, named with its unit where it has one
  (``wall_time_s``, ``frequencies_hz``, ``allowable_pa``) or a ratio.

A number that is not finite (a peak error with nothing to compare, an undefined correlation) is ``null``: the
document is strict JSON, which every reader accepts.
"""

from __future__ import annotations

import json
import math
from typing import Any, Mapping

from .io import atomic_write_text
from .provenance import build_info
from .result import CHANNELS, jsonable

#: the version of the documents' layout
SCHEMA = "crossval/1"


def _finite(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite(v) for v in value]
    return value


def document(command: str, body: Mapping[str, Any]) -> dict:
    """``body`` under the common header (see the module's docstring), as plain JSON types."""
    header = {"schema": SCHEMA, "command": command, "crossval": dict(build_info()),
              "units": {name: unit for name, (unit, _) in CHANNELS.items()}}
    return _finite(jsonable({**header, **body}))


def dumps(command: str, body: Mapping[str, Any], indent: int | None = None) -> str:
    return json.dumps(document(command, body), allow_nan=False, indent=indent)


def emit(command: str, body: Mapping[str, Any], path=None) -> None:
    """The document on stdout, or written to ``path`` whole (never half-written)."""
    if path is None:
        print(dumps(command, body))
    else:
        atomic_write_text(path, dumps(command, body, indent=2) + "\n")
