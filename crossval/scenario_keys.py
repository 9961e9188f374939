"""The keys of a scenario file, read off the loader itself: each key's type, default (or "required"), unit and
meaning (the ``#:`` comment of its field in :mod:`crossval.scenario`) and the values it may take (the loader's
own choices and bounds). The key table of docs/scenarios.md is this module's :func:`markdown_table`
(``python -m crossval.scenario_keys`` prints it); tests/test_scenario_keys.py fails when the page and the loader
disagree, so the page cannot drift."""

from __future__ import annotations

import dataclasses
import inspect
import json
import math
import re
from pathlib import Path

from . import scenario as model

#: the tables a scenario may hold besides the sections of keys (their format: docs/scenarios.md)
FREE_TABLES = {
    "engines": "[engines.ENGINE] KEY = VALUE: settings of one engine for this scenario (see crossval list --settings)",
    "acceptance": "[acceptance.CHANNEL] rel = 0.01, abs = 0.0: your accuracy requirement on a compared peak",
    "tolerances": "[tolerances.ENGINE.CHANNEL] rel, abs_frac: override an engine's claimed accuracy",
    "uncertain": "[uncertain] \"KEY\" = { dist = ..., ... }: uncertain inputs for crossval reliability",
}
_CHOICES = {
    "coupling": model.COUPLING_MODES, "cushion.contact": model.CONTACT_MODES, "cushion.extrapolate": ("none", "linear"),
    "beam.section": model.SECTIONS, "excitation.kind": model.EXCITATION_KINDS,
}
_USED = f">= {model.MIN_SECTION_SIZE:g} where the section uses it"
_LIMITS = {  # what the loader checks beyond a sign and a bound (crossval.scenario.from_dict)
    "beam.damping_ratio": "< 1 (an underdamped first mode)",
    "beam.radius": _USED,
    "beam.outer_radius": _USED,
    "beam.height": _USED,
    "beam.width": f"{_USED}; at most {model.MAX_WIDTH_RATIO:g} x the length (wider is a plate)",
    "beam.inner_radius": f"{_USED}; below outer_radius",
    "cushion.damping": f"at most {model.MAX_CUSHION_DAMPING_RATIO:g} x critical, 2 sqrt(k m1) at the law's tangent "
                       "stiffness",
    "cushion.curve": "a CSV of (compression [m], force [N]) rows, increasing; relative to the scenario file",
    "cushion.k0": "not needed with a curve (then the curve's first slope)",
    "cushion.e": "not needed with a curve (then 0)",
}
_FIELD = re.compile(r"^\s+(\w+):[^#=]*(?:=[^#]*)?#:\s*(.+?)\s*$")


def _meanings(cls) -> dict[str, str]:
    """field name -> the ``#:`` comment on its line in the class's source."""
    out = {}
    for line in inspect.getsource(cls).splitlines():
        match = _FIELD.match(line)
        if match:
            out[match.group(1)] = match.group(2)
    return out


def _default(f: dataclasses.Field):
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
        return None
    return dataclasses.MISSING


def _allowed(key: str, kind: str) -> str:
    parts = []
    if key in _CHOICES:
        parts.append(", ".join(f"`{c}`" for c in _CHOICES[key]))
    low, high, _ = model._BOUNDS.get(key, (0.0, math.inf, ""))
    if low > 0:
        parts.append(f">= {low:g}")
    elif key in model._POSITIVE:
        parts.append("> 0")
    elif key in model._NON_NEGATIVE:
        parts.append(">= 0")
    if math.isfinite(high):
        parts.append(f"<= {high:g}")
    if key in _LIMITS:
        parts.append(_LIMITS[key])
    if not parts and kind == "float":
        parts.append("a finite number")
    return "; ".join(parts) or "–"


def key_table() -> list[dict]:
    """One row per key the loader reads (``crossval.scenario.known_keys``, in that order): ``key``, ``type``,
    ``default`` (the string ``"required"`` where there is none), ``meaning`` and ``allowed``."""
    classes = {"": model.Scenario, **model._SECTIONS}
    meanings = {section: _meanings(cls) for section, cls in classes.items()}
    fields = {section: {f.name: f for f in dataclasses.fields(cls)} for section, cls in classes.items()}
    rows = []
    for key in model.known_keys():
        section, _, name = key.rpartition(".")
        f = fields[section][name]
        default = _default(f)
        kind = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type))
        if key == "name":  # the loader names a scenario after its file
            default = "(the file's stem)"
        rows.append({"key": key, "type": kind, "default": "required" if default is dataclasses.MISSING else default,
                     "meaning": meanings[section].get(name, ""), "allowed": _allowed(key, kind)})
    return rows


def markdown_table() -> str:
    """The key table of docs/scenarios.md."""
    lines = ["| key | type | default | unit and meaning | allowed |", "|---|---|---|---|---|"]
    for row in key_table():
        default = row["default"]
        shown = ("**required**" if default == "required" else default if isinstance(default, str) and
                 default.startswith("(") else f"`{default!r}`" if default is not None else "–")
        lines.append(f"| `{row['key']}` | {row['type']} | {shown} | {row['meaning'].replace('|', '/')} | "
                     f"{row['allowed']} |")
    lines += ["", "| table | format |", "|---|---|"]
    lines += [f"| `[{name}]` | {text} |" for name, text in FREE_TABLES.items()]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(markdown_table(), end="")


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    return json.dumps(str(value))  # a TOML basic string: JSON's escapes are TOML's


def template(like: model.Scenario, name: str) -> str:
    """A scenario file with every key, its value taken from ``like`` (after its ``extends``), its unit and meaning
    and what it may be, ready to edit (``crossval new``). A curve is named by its absolute path (the new file
    lives elsewhere)."""
    data = model.to_dict(like)
    rows = {row["key"]: row for row in key_table()}
    lines = [f"# {name}: written by `crossval new` from the scenario {like.name}; every key with its unit, default and "
             "allowed values", "# (docs/scenarios.md). Edit the values; `crossval check THIS_FILE` validates it and "
             "prints what to sanity-check.", ""]

    def line(key: str, value) -> str:
        row = rows[key]
        default = row["default"]
        said = "required" if default == "required" else f"default {_toml_value(default)}"
        return (f"{key.rpartition('.')[2]} = {_toml_value(value)}  # {row['meaning']} ({said}; allowed: "
                f"{row['allowed'].replace('`', '')})")

    lines.append(f"description = {_toml_value(data.get('description') or f'{name}: describe the product here')}")
    lines.append(line("coupling", data.get("coupling", "two-way")))
    for section in model._SECTIONS:
        values = data.get(section, {})
        lines += ["", f"[{section}]"]
        for key in (k for k in rows if k.startswith(section + ".")):
            field = key.split(".", 1)[1]
            value = values.get(field, rows[key]["default"])
            if key == "cushion.curve" and value:
                value = str((Path(like.source).parent / value).resolve()) if like.source else value
            lines.append(line(key, value))
    lines += ["", "# Optional tables (docs/scenarios.md):"] + [f"# {text}" for text in FREE_TABLES.values()]
    return "\n".join(lines) + "\n"
