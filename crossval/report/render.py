"""Rendering helpers shared by every page: matplotlib on Agg, deterministic PNGs, markdown tables, units."""

from __future__ import annotations

import io
import math
from pathlib import Path

from ..io import atomic_write_bytes
from ..result import STANDARD_GRAVITY

#: display scale and unit per channel
#: (scale, unit) of each channel on the scenario pages: accelerations in g, as packaging practice reads them
DISPLAY = {
    "main_disp": (1e3, "mm"), "main_acc": (1 / STANDARD_GRAVITY, "g"), "tip_rel_disp": (1e3, "mm"),
    "tip_rel_acc": (1 / STANDARD_GRAVITY, "g"), "root_stress": (1e-6, "MPa"),
}
#: the paper's units (its tables and figures give accelerations in m/s²): the paper page
SI_DISPLAY = {**DISPLAY, "main_acc": (1.0, "m/s²"), "tip_rel_acc": (1.0, "m/s²")}
LABEL = {
    "main_disp": "main-body displacement", "main_acc": "main-body acceleration",
    "tip_rel_disp": "tip relative displacement", "tip_rel_acc": "tip relative acceleration",
    "root_stress": "root bending stress",
}
#: how a verdict at the requirement reads in a table
VERDICT = {"pass": "pass", "fail": "**FAIL**",
           "undecidable": "undecidable (|error| ± U_ref straddles the requirement)"}


def claim_text(held: bool) -> str:
    """How an engine's claimed accuracy reads beside the verdict."""
    return "claim held" if held else "*claim broken*"


def pair_verdict(comparison) -> str:
    """An engine pair's verdict at the requirement and whether the engine's claims held."""
    broken = comparison.broken_claims
    claims = "claims held" if not broken else "*claim broken*: " + ", ".join(LABEL[c] for c in broken)
    return f"{VERDICT[comparison.verdict]} · {claims}"


def requirement_text(requirements: dict, scale_unit: dict | None = None) -> str:
    """``tip relative displacement 1 %, ...`` with each absolute part in the display unit, and the source."""
    scale_unit = scale_unit or DISPLAY
    parts = []
    for channel, t in requirements.items():
        scale, unit = scale_unit[channel]
        text = f"{100 * t.rel:.3g} %" + (f" + {t.absolute * scale:.3g} {unit}" if t.absolute else "")
        parts.append(f"{LABEL[channel]} {text}")
    reasons = sorted({t.reason for t in requirements.values()})
    return ", ".join(parts) + f"; source: {'; '.join(reasons)}"


def pyplot():
    """matplotlib.pyplot on the Agg backend (no window, deterministic files)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: Path) -> Path:
    """Write ``fig`` as PNG atomically (no timestamp in the metadata) and close it."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110, metadata={"Software": None}, bbox_inches="tight")
    pyplot().close(fig)
    atomic_write_bytes(path, buffer.getvalue())
    return path


def thin(*arrays, max_points: int = 3000):  # 3000 points: ~4 per pixel column of a 11-inch figure at 110 dpi
    """Every k-th sample so a line has at most ``max_points`` (plots only; the numbers use every sample)."""
    stride = max(1, len(arrays[0]) // max_points)
    return [a[::stride] for a in arrays]


def percent(value: float, digits: int = 3) -> str:
    """A fraction as a percentage, or a dash when there is no finite value."""
    return "–" if value is None or not math.isfinite(value) else f"{100 * value:.{digits}f} %"


def plain_text(text: str) -> str:
    """A user's free text (a scenario's ``description``) as inert markdown on one line: HTML escaped (no
    ``<script>``, no remote ``<img>``), markdown's link, image, emphasis, code and table characters backslashed."""
    import html
    import re

    one_line = " ".join(str(text).split())
    escaped = re.sub(r"([\\`*_\[\]!|#])", r"\\\1", html.escape(one_line, quote=False))
    return escaped.replace("~~", "\\~\\~")  # strikethrough; a single ~ (w/L ~ 10 %) is plain text


def markdown_table(header: list[str], rows: list[list]) -> str:
    """A markdown table; a '|' inside a cell is replaced so the columns stay put."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c).replace("|", "/") for c in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


_COLORS = ("tab:blue", "tab:green", "tab:orange", "tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan")
_LINES = ("-.", ":", "--", (0, (5, 1, 1, 1)), (0, (3, 1, 1, 1, 1, 1)))


def engine_style(name: str, capabilities=None, order=()) -> tuple:
    """(colour, line style) of an engine's curves: references solid black/grey, others by registry order."""
    if capabilities is not None and capabilities.reference:
        return ("k", "-") if capabilities.kinematics == "linear" else ("0.45", "-")
    index = list(order).index(name) if name in order else sum(map(ord, name))
    return _COLORS[index % len(_COLORS)], _LINES[index % len(_LINES)]


def with_uncertainty(value: float, u, scale: float, unit: str) -> str:
    """``value ± u unit`` in display units (``u`` a NumericalUncertainty or None); ``± ≤u`` with "(bound)" where the
    three levels are not in the asymptotic range, so u bounds the error without estimating it (docs/physics.md,
    "Effectivity of u_num")."""
    if u is None:
        return f"{value * scale:.6g} {unit}"
    if not getattr(u, "asymptotic", True):
        return f"{value * scale:.6g} ± ≤{u.u * scale:.2g} {unit} (bound)"
    return f"{value * scale:.6g} ± {u.u * scale:.2g} {unit}"
