"""What each registered engine models, read off its declared :class:`~crossval.engines.base.Capabilities`: its
beam kinematics, whether it is a reference, and the scenario features it refuses with the reason it gives. The
table "What each engine models" of docs/scenarios.md is :func:`markdown_table` (``python -m
crossval.engines.support`` prints it; tests/test_scenario_keys.py fails when the page and the engines disagree)."""

from __future__ import annotations

from . import BUILTIN, get
from .base import FEATURES


def support_rows() -> list[dict]:
    """One row per built-in engine (a plugin's are its own package's to document): ``engine``, ``kinematics``,
    ``reference`` and ``refuses`` (feature -> the one-line reason)."""
    rows = []
    for name in BUILTIN:
        caps = get(name).CAPABILITIES
        refuses = {feature: caps.refusals.get(feature) or f"does not model {text}"
                   for feature, text in FEATURES.items() if feature not in caps.features}
        rows.append({"engine": name, "kinematics": caps.kinematics, "reference": caps.reference, "refuses": refuses})
    return rows


def markdown_table() -> str:
    """The table of docs/scenarios.md: one row per engine, the features it does not model and why."""
    lines = ["| engine | beam kinematics | does not model |", "|---|---|---|"]
    for row in support_rows():
        kind = row["kinematics"] + (" (reference)" if row["reference"] else "")
        by_reason: dict[str, list[str]] = {}  # one reason for several features is said once
        for feature, why in row["refuses"].items():
            by_reason.setdefault(why, []).append(FEATURES[feature])
        refused = "; ".join(f"{', '.join(features)}: {why}" for why, features in by_reason.items()) or "–"
        lines.append(f"| `{row['engine']}` | {kind} | {refused.replace('|', '/')} |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(markdown_table(), end="")
