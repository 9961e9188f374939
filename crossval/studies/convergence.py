"""Convergence and accuracy vs cost: refinement ladders, observed orders, cheapest settings per target."""

from __future__ import annotations

import dataclasses
import json
import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from .. import engines
from ..compare import requirements
from ..engines.base import STEP_SETTING
from ..exec.progress import Progress
from ..errors import CrossvalError
from ..result import COMPARED, TimeHistory, jsonable, settings_text
from ..scenario import Scenario
from .common import Reference, THRESHOLDS, engine_version, peak_errors, reference_solution


#: setting names that count cells (refinement = a larger value) and that are time steps
_COUNT_WORDS = ("element", "segment", "link", "node", "cell")

@dataclass
class LadderPoint:
    """One rung of a refinement ladder: settings, peaks, errors against the reference, cost."""

    settings: dict  #: the ladder's settings (the engine's resolved values for the ladder's keys)
    is_default: bool = False  #: the settings ``all`` uses
    peaks: dict = field(default_factory=dict)  #: compared channel -> signed peak
    errors: dict = field(default_factory=dict)  #: compared channel -> relative peak error
    iso_shortfall: dict = field(default_factory=dict)  #: compared channel -> 1 - ISO/TS 18571 R
    verdicts: dict = field(default_factory=dict)  #: compared channel -> verdict at the scenario's requirement
    wall_time_s: float = math.nan  #: per drop; the fastest of up to 3 runs when a run is under 0.1 s
    settings_used: dict = field(default_factory=dict)  #: everything the engine reports (steps used, ...)
    failure: str = ""  #: why the engine refused or failed these settings

    @property
    def ok(self) -> bool:
        return not self.failure

    @property
    def max_error(self) -> float:
        return max(self.errors.values()) if self.errors else math.inf

    @property
    def max_iso_shortfall(self) -> float:
        return max(self.iso_shortfall.values()) if self.iso_shortfall else math.nan

    @property
    def meets_requirement(self) -> bool:
        """Every compared peak passes the scenario's requirement (``[acceptance]`` / ``--require``, 1 % default)."""
        return self.ok and bool(self.verdicts) and all(v == "pass" for v in self.verdicts.values())


@dataclass(frozen=True)
class ObservedOrder:
    """Slope of log(error) against log(h) for one setting refined with the others held."""

    setting: str  #: the refined setting
    held: dict  #: the other ladder settings, fixed along the series
    channel: str
    order: float
    count: int  #: points in the fit
    spacing: str  #: "1/value" for counts (elements, links), "value" for steps
    error_ratio: float  #: largest over smallest error of the series: near 1, the held settings set the error

    @property
    def saturated(self) -> bool:
        """The error hardly moves along the series (< 2x): the order describes no trend."""
        return self.error_ratio < 2.0


@dataclass
class ConvergenceStudy:
    """A refinement study of one engine on one scenario against the converged reference of its kinematics."""

    scenario: str
    engine: str
    version: str
    ladder_name: str
    points: list[LadderPoint]
    orders: list[ObservedOrder]
    recommendations: dict[float, LadderPoint | None]  #: threshold -> cheapest point meeting it
    reference_engine: str
    reference_settings: dict
    reference_version: str
    reference_wall_s: float
    reference_peaks: dict
    wall_time_s: float  #: of the whole study
    requirement: dict = field(default_factory=dict)  #: compared channel -> the requirement (metrics.Tolerance)

    @property
    def cheapest_meeting_requirement(self) -> LadderPoint | None:
        """The cheapest rung whose three peaks pass the requirement (None: no rung does)."""
        passing = [p for p in self.points if p.meets_requirement]
        return min(passing, key=lambda p: p.wall_time_s) if passing else None

    @property
    def default(self) -> LadderPoint | None:
        return next((p for p in self.points if p.is_default), None)

    def to_dict(self) -> dict:
        """The study as plain data (``converge --json``): every rung with its errors and verdicts, the observed
        orders, the cheapest rung per threshold and meeting the requirement."""
        def point(p: LadderPoint | None) -> dict | None:
            if p is None:
                return None
            return {**dataclasses.asdict(p), "ok": p.ok, "meets_requirement": p.meets_requirement}

        best = self.cheapest_meeting_requirement
        return {
            "scenario": self.scenario, "engine": self.engine, "version": self.version, "ladder": self.ladder_name,
            "reference": {"engine": self.reference_engine, "settings": self.reference_settings,
                          "version": self.reference_version, "wall_time_s": self.reference_wall_s,
                          "peaks": self.reference_peaks},
            "requirement": {c: {"rel": t.rel, "abs": t.absolute, "reason": t.reason}
                            for c, t in self.requirement.items()},
            "points": [point(p) for p in self.points],
            "orders": [{**dataclasses.asdict(o), "saturated": o.saturated} for o in self.orders],
            "cheapest_per_threshold": {f"{t:g}": None if p is None else p.settings
                                       for t, p in self.recommendations.items()},
            "cheapest_meeting_requirement": None if best is None else best.settings,
            "wall_time_s": self.wall_time_s,
        }


def generic_ladder(engine: str, quick: bool = False) -> list[dict[str, Any]]:
    """A ladder from an engine's ``DEFAULTS``: its cell count halved and doubled, its numeric step too."""
    defaults = engines.get(engine).DEFAULTS
    counts = [k for k, v in defaults.items()
              if isinstance(v, int) and not isinstance(v, bool) and any(w in k for w in _COUNT_WORDS)]
    steps = [k for k, v in defaults.items() if k == STEP_SETTING and isinstance(v, float)]
    ladder = []
    for key in counts[:1]:
        n = defaults[key]
        ladder += [{key: max(2, int(round(n * f)))} for f in ((0.5, 2.0) if quick else (0.25, 0.5, 2.0))]
    for key in steps[:1] if not quick else []:
        ladder += [{key: defaults[key] * f} for f in (4.0, 2.0, 0.5)]
    return ladder


def ladder_for(engine: str, ladder: str | Sequence[Mapping[str, Any]] | None) -> tuple[str, list[dict]]:
    """(name, list of settings) of ``ladder``: None or "full", "quick" (the engine's declared ``LADDERS``, or a
    generic one for an engine that declares none), another name the engine declares, or a list of settings."""
    if ladder is not None and not isinstance(ladder, str):
        return "custom", [dict(p) for p in ladder]
    name = ladder or "full"
    runner = engines.get(engine)
    if name not in ("quick", "full") and name not in runner.LADDERS:
        raise CrossvalError(f"ladder: expected 'quick', 'full' or a list of settings, got {name!r}")
    known = runner.DEFAULTS
    points = runner.LADDERS.get(name)
    # a ladder naming settings the engine does not have (its DEFAULTS changed) falls back to a generic one
    if points is None or any(k not in known for p in points for k in p):
        return f"{name} (generic)", generic_ladder(engine, quick=name == "quick")
    return name, [dict(p) for p in points]


def _timed_run(engine: engines.Engine, scn: Scenario, settings: Mapping[str, Any]) -> TimeHistory:
    """Run once; a run under 0.1 s is repeated (up to 3 in all) and the fastest wall time kept (shared cores)."""
    result = engine.run(scn, settings)
    walls = [result.wall_time_s]
    while walls[-1] < 0.1 and len(walls) < 3:
        walls.append(engine.run(scn, settings).wall_time_s)
    return dataclasses.replace(result, wall_time_s=min(walls))


def _ladder_point(engine: engines.Engine, scn: Scenario, reference: Reference, overrides: dict,
                  keys: list[str], defaults: dict) -> LadderPoint:
    from ..compare import compare

    try:
        resolved = engine.resolve_settings(scn, overrides)
    except CrossvalError as exc:
        return LadderPoint(settings=dict(overrides), failure=f"settings refused: {exc}")
    point = LadderPoint(settings={k: resolved[k] for k in keys}, is_default=resolved == defaults)
    try:
        result = _timed_run(engine, scn, overrides)
    except Exception as exc:  # a failing rung is a result of the study, not the end of it
        point.failure = f"{type(exc).__name__}: {exc}"
        return point
    point.peaks = {c: result.peak(c).value for c in COMPARED}
    point.errors = peak_errors(reference.peaks, point.peaks)
    point.wall_time_s = result.wall_time_s
    point.settings_used = jsonable(result.settings)
    comparison = compare(reference.history, result, scn.tolerances, channels=COMPARED, acceptance=scn.acceptance)
    point.iso_shortfall = {c: (1.0 - ch.iso.overall) if ch.iso else math.nan
                           for c, ch in comparison.channels.items()}
    point.verdicts = {c: ch.verdict for c, ch in comparison.channels.items()}
    return point


def observed_orders(points: Sequence[LadderPoint], engine: str) -> list[ObservedOrder]:
    """Convergence orders: for each numeric setting, each series with the other settings held (>= 3 points).

    Counts (elements, links) are refined by raising them, so ``h = 1 / value``; steps by lowering them.
    """
    defaults = engines.get(engine).DEFAULTS
    ok = [p for p in points if p.ok]
    keys = sorted({k for p in ok for k in p.settings})
    out = []
    for key in keys:
        is_count = isinstance(defaults.get(key), int) and not isinstance(defaults.get(key), bool)
        series: dict[str, list[LadderPoint]] = {}
        for p in ok:
            value = p.settings.get(key)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                continue
            held = {k: v for k, v in p.settings.items() if k != key}
            series.setdefault(json.dumps(jsonable(held), sort_keys=True), []).append(p)
        for held_text, members in series.items():
            values = sorted({p.settings[key] for p in members})
            if len(values) < 3:
                continue
            members = sorted(members, key=lambda p: p.settings[key])
            h = np.array([1.0 / p.settings[key] if is_count else p.settings[key] for p in members], dtype=float)
            for channel in COMPARED:
                err = np.array([p.errors[channel] for p in members])
                keep = err > 0
                if keep.sum() < 3:
                    continue
                order = float(np.polyfit(np.log(h[keep]), np.log(err[keep]), 1)[0])
                out.append(ObservedOrder(key, json.loads(held_text), channel, order, int(keep.sum()),
                                         "1/value" if is_count else "value",
                                         float(err[keep].max() / err[keep].min())))
    return out


def recommend(points: Sequence[LadderPoint],
              thresholds: Iterable[float] = THRESHOLDS) -> dict[float, LadderPoint | None]:
    """Per threshold, the cheapest (wall time) point whose three peak errors all meet it; None if none does."""
    out = {}
    for threshold in thresholds:
        passing = [p for p in points if p.ok and p.errors and p.max_error <= threshold]
        out[threshold] = min(passing, key=lambda p: p.wall_time_s) if passing else None
    return out


def convergence_study(scn: Scenario, engine: str, ladder=None, reference: Reference | None = None,
                      log: Callable[[str], None] | None = None, progress: bool = False) -> ConvergenceStudy:
    """Refine ``engine``'s resolution settings on ``scn``; errors against the converged reference of its kinematics, orders, costs.

    Parameters
    ----------
    scn : Scenario
        The drop to study.
    engine : str
        A registered engine.
    ladder : None, "quick", "full" or list of dict
        The rungs (settings overrides); the engine's default settings are always added as one rung.
    reference : Reference, optional
        The converged reference of ``scn`` for the engine's beam kinematics (from :func:`reference_solution`),
        to share between engines of the same kinematics.
    progress : bool
        A progress bar over the rungs (on a terminal: ``crossval converge``; off inside other studies).
    """
    start = time.perf_counter()
    runner = engines.get(engine)
    ok, reason = runner.availability()
    if not ok:
        raise CrossvalError(f"engine {engine} is not available: {reason}")
    reference = reference or reference_solution(scn, runner.CAPABILITIES.kinematics)
    name, rungs = ladder_for(engine, ladder)
    defaults = runner.resolve_settings(scn)
    keys = list(dict.fromkeys(k for rung in rungs for k in rung)) or list(defaults)
    points = []
    with Progress(len(rungs) + 1, 0, progress, f"converge {engine}", "rung") as bar:
        for overrides in rungs + [{}]:
            if overrides == {} and any(p.is_default for p in points):
                break  # the defaults were already a rung
            point = _ladder_point(runner, scn, reference, overrides, keys, defaults)
            points.append(point)
            bar.update()
            if log:
                status = point.failure or f"max peak error {100 * point.max_error:.4f} %, {point.wall_time_s:.3f} s"
                log(f"  converge {scn.name} {engine} {settings_text(point.settings)}: {status}")
    points.sort(key=lambda p: (not p.ok, p.wall_time_s))
    return ConvergenceStudy(
        scenario=scn.name, engine=engine, version=engine_version(engine), ladder_name=name, points=points,
        orders=observed_orders(points, engine), recommendations=recommend(points),
        reference_engine=reference.engine, reference_settings=jsonable(reference.settings),
        reference_version=reference.version,
        reference_wall_s=reference.wall_time_s, reference_peaks=reference.peaks,
        wall_time_s=time.perf_counter() - start, requirement=requirements(scn.acceptance))


def pareto_front(points: Sequence[LadderPoint], measure: Callable[[LadderPoint], float]) -> list[LadderPoint]:
    """Points no cheaper point beats on ``measure``, cheapest first."""
    front, best = [], math.inf
    for p in sorted((p for p in points if p.ok), key=lambda p: p.wall_time_s):
        value = measure(p)
        if value < best:
            front.append(p)
            best = value
    return front


# ============================================================================================== critical values
