"""Design answers: critical drop height and cushion nonlinearity (bisection), the damage-boundary map."""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from .. import engines, scenario as scenario_mod
from ..errors import CrossvalError
from ..result import COMPARED, jsonable, settings_text
from ..scenario import Scenario
from .common import BISECTION_XTOL, REFERENCE_ENGINE, THRESHOLDS, engine_version, peak_errors, reference_solution
from .convergence import ConvergenceStudy
from ..exec.pool import local_map
from .sweeps import SweepCase, overrides_from_file, run_sweep


@dataclass
class CriticalValue:
    """The value of ``key`` at which the peak root stress reaches the allowable stress, by bisection."""

    scenario: str
    engine: str
    key: str  #: "drop.height" [m] or "cushion.e" [N/m^3]
    value: float  #: midpoint of the final bracket (nan if not found)
    bracket: tuple[float, float]  #: (below, at or above the allowable)
    bracket_stress: tuple[float, float]  #: peak |root_stress| at the bracket's ends [Pa]
    allowable: float  #: [Pa]
    xtol: float  #: relative bracket width at the stop
    evaluations: int
    wall_time_s: float
    settings: dict  #: the engine's resolved settings at the critical value
    version: str
    failure: str = ""
    contact: str = "bilateral"  #: the scenario's cushion contact law

    @property
    def ok(self) -> bool:
        return not self.failure


def peak_root_stress(scn: Scenario, engine: str, settings: Mapping[str, Any] | None = None) -> float:
    """Largest |root_stress| of one drop [Pa]."""
    return engines.get(engine).run(scn, settings).peak("root_stress").abs


def critical_value(scn: Scenario, engine: str, key: str, lo: float, hi: float,
                   settings: Mapping[str, Any] | None = None, xtol: float = BISECTION_XTOL,
                   max_expansions: int = 8) -> CriticalValue:
    """The ``key`` (``"drop.height"`` or ``"cushion.e"``) at which the peak root stress reaches the allowable.

    Bracketing first (``lo`` halved or ``hi`` doubled until the stress crosses the allowable between them, at most
    ``max_expansions`` times), then bisection until ``hi - lo <= xtol * hi``.  Bisection keeps a sign change of
    ``sigma - allowable`` in the bracket, so it ends on a crossing; near the allowable the peak stress rises
    smoothly with the height and with e (the damage map shows where it stops doing so, far above), so the stress at
    the returned midpoint differs from the allowable by at most ``(d ln sigma / d ln x) * xtol / 2`` relative
    (d ln sigma / d ln x is ~0.8 for the height and ~0.3 for e at the baseline, so under ``xtol / 2``).
    """
    start = time.perf_counter()
    allowable = scn.beam.allowable_stress
    evaluations = 0

    def excess(x: float) -> float:
        nonlocal evaluations
        evaluations += 1
        return peak_root_stress(scn.with_overrides({key: x}), engine, settings) - allowable

    def result(value, a, b, fa, fb, failure=""):
        resolved = engines.get(engine).resolve_settings(scn.with_overrides({key: value if math.isfinite(value) else a}),
                                                        settings)
        return CriticalValue(scn.name, engine, key, value, (a, b), (fa + allowable, fb + allowable), allowable,
                             xtol, evaluations, time.perf_counter() - start, jsonable(resolved),
                             engine_version(engine), failure, scn.cushion.contact)

    try:
        f_lo, f_hi = excess(lo), excess(hi)
        for _ in range(max_expansions):
            if f_lo < 0 <= f_hi:
                break
            if f_lo >= 0:
                lo, hi, f_hi = lo / 2, lo, f_lo
                f_lo = excess(lo)
            else:
                lo, f_lo, hi = hi, f_hi, hi * 2
                f_hi = excess(hi)
        if not f_lo < 0 <= f_hi:
            return result(math.nan, lo, hi, f_lo, f_hi, f"no crossing of the allowable stress in [{lo:g}, {hi:g}]")
        while hi - lo > xtol * hi:
            mid = 0.5 * (lo + hi)
            f_mid = excess(mid)
            if f_mid < 0:
                lo, f_lo = mid, f_mid
            else:
                hi, f_hi = mid, f_mid
    except Exception as exc:  # an engine refusing a bracket point ends this search, not the others
        return result(math.nan, lo, hi, math.nan, math.nan, f"{type(exc).__name__}: {exc}")
    return result(0.5 * (lo + hi), lo, hi, f_lo, f_hi)


#: key -> starting bracket: the baseline (below the allowable) and a value above it
CRITICAL_BRACKETS = {"drop.height": (0.6, 2.4), "cushion.e": (7.2e7, 1.0e9)}


#: the batched bisection's cost model: one batched fem call costs about this many drops' worth of fixed work
#: (the step loop: ~0.18 s, against ~1.1 ms a member on the elementwise path, measured at fem's defaults)
BATCH_CALL_MEMBERS = 160
#: at most this many levels of the bisection are evaluated ahead in one batched call
MAX_LEVELS_AHEAD = 6


def _levels_ahead(open_brackets: int) -> int:
    """Bisection levels to evaluate per call for ``open_brackets`` brackets: ``k`` minimising the cost per level
    ``(BATCH_CALL_MEMBERS + n (2^k - 1)) / k`` (4 for a few brackets, 1 from ~300 on)."""
    n = max(1, open_brackets)
    return min(range(1, MAX_LEVELS_AHEAD + 1), key=lambda k: (BATCH_CALL_MEMBERS + n * (2**k - 1)) / k)


def _midpoints(lo: float, hi: float, depth: int) -> list[float]:
    """Every midpoint bisection can reach in ``depth`` levels from (lo, hi), computed as it computes them."""
    if depth <= 0:
        return []
    mid = 0.5 * (lo + hi)
    return [mid] + _midpoints(lo, mid, depth - 1) + _midpoints(mid, hi, depth - 1)


class _Bracket:
    """One search of :func:`critical_values_batch`, stepped exactly as :func:`critical_value` steps."""

    def __init__(self, scn: Scenario, key: str, lo: float, hi: float, xtol: float, max_expansions: int):
        self.scn, self.key, self.lo, self.hi, self.xtol = scn, key, float(lo), float(hi), xtol
        self.f_lo = self.f_hi = math.nan
        self.expansions_left = max_expansions
        self.phase = "start"
        self.failure = ""
        self.evaluations = 0
        self.value = math.nan

    def wanted(self, ahead: int) -> list[float]:
        if self.phase == "start":
            return [self.lo, self.hi]
        if self.phase == "expand":
            return [self.lo / 2] if self.f_lo >= 0 else [self.hi * 2]
        if self.phase == "bisect":
            width, floor = self.hi - self.lo, self.xtol * self.lo
            if floor > 0:  # no deeper than the last level bisection can need (it stops by then)
                ahead = max(1, min(ahead, math.ceil(math.log2(max(width / floor, 2.0)))))
            return _midpoints(self.lo, self.hi, ahead)
        return []

    def fail(self, error: str) -> None:
        self.phase, self.failure, self.f_lo, self.f_hi = "done", error, math.nan, math.nan

    def advance(self, found: dict[float, tuple[float, str]]) -> None:
        """Take the excesses (sigma - allowable, or an error) of the points of :meth:`wanted`."""
        if self.phase == "start":
            for end in ("lo", "hi"):
                excess, error = found[getattr(self, end)]
                if error:
                    return self.fail(error)
                setattr(self, f"f_{end}", excess)
            return self._expand_or_bisect()
        if self.phase == "expand":
            self.expansions_left -= 1
            if self.f_lo >= 0:
                self.lo, self.hi, self.f_hi = self.lo / 2, self.lo, self.f_lo
                excess, error = found[self.lo]
                if error:
                    return self.fail(error)
                self.f_lo = excess
            else:
                self.lo, self.f_lo, self.hi = self.hi, self.f_hi, self.hi * 2
                excess, error = found[self.hi]
                if error:
                    return self.fail(error)
                self.f_hi = excess
            return self._expand_or_bisect()
        while self.hi - self.lo > self.xtol * self.hi:  # bisection, through the points evaluated ahead
            mid = 0.5 * (self.lo + self.hi)
            if mid not in found:
                return
            excess, error = found[mid]
            if error:
                return self.fail(error)
            if excess < 0:
                self.lo, self.f_lo = mid, excess
            else:
                self.hi, self.f_hi = mid, excess
        self.phase, self.value = "done", 0.5 * (self.lo + self.hi)

    def _expand_or_bisect(self) -> None:
        if self.f_lo < 0 <= self.f_hi:
            self.phase = "bisect"
            if not self.hi - self.lo > self.xtol * self.hi:
                self.advance({})
        elif self.expansions_left > 0:
            self.phase = "expand"
        else:
            self.phase = "done"
            self.failure = f"no crossing of the allowable stress in [{self.lo:g}, {self.hi:g}]"


def critical_values_batch(searches: Sequence[tuple[Scenario, str, float, float]],
                          settings: Mapping[str, Any] | None = None, xtol: float = BISECTION_XTOL,
                          max_expansions: int = 8, engine: str = REFERENCE_ENGINE) -> list[CriticalValue]:
    """:func:`critical_value` with ``engine`` for every (scenario, key, lo, hi), the brackets advanced together.

    Each call of the engine's batched path (``Engine.run_batch``; fem's: every drop at exactly fem's step, its
    peak equal to the single run's to round-off) evaluates, for every open bracket, its next point (the first two ends, an
    expansion) or the midpoints of its next ``k`` bisection levels (:func:`_levels_ahead`: more levels per call
    while there are few brackets, since a batched call has a fixed cost of ~:data:`BATCH_CALL_MEMBERS` drops).
    Each bracket is then stepped exactly as :func:`critical_value` steps it (the same expansions, midpoints,
    comparisons and stop), so the results are the scalar path's: the same brackets and values unless a stress lies
    within round-off (1e-12) of the allowable, and within ``xtol`` of them anyway. ``evaluations`` counts the
    drops run for the search (bisection's own and those evaluated ahead); ``wall_time_s`` is the whole batch's.
    A refusal or failure of a drop ends that search (its ``failure``), not the others.
    """
    runner = engines.get(engine)
    start = time.perf_counter()
    brackets = [_Bracket(scn, key, lo, hi, xtol, max_expansions) for scn, key, lo, hi in searches]
    while True:
        open_ = [b for b in brackets if b.phase != "done"]
        if not open_:
            break
        ahead = _levels_ahead(sum(1 for b in open_ if b.phase == "bisect"))
        points = [(b, x) for b in open_ for x in dict.fromkeys(b.wanted(ahead))]
        out = runner.run_batch([b.scn.with_overrides({b.key: x}) for b, x in points], settings, ("root_stress",))
        found: dict[int, dict] = {}
        for (b, x), stress, error in zip(points, np.abs(out["value"][:, 0]), out["error"]):
            found.setdefault(id(b), {})[x] = (float(stress) - b.scn.beam.allowable_stress, error)
            b.evaluations += 1
        for b in open_:
            b.advance(found.get(id(b), {}))
    wall = time.perf_counter() - start
    results = []
    for b in brackets:
        allowable = b.scn.beam.allowable_stress
        at = b.value if math.isfinite(b.value) else b.lo
        try:
            resolved = jsonable(runner.resolve_settings(b.scn.with_overrides({b.key: at}), settings))
        except Exception:  # the point is refused: its failure says why
            resolved = {}
        results.append(CriticalValue(b.scn.name, engine, b.key, b.value, (b.lo, b.hi),
                                     (b.f_lo + allowable, b.f_hi + allowable), allowable, xtol, b.evaluations, wall,
                                     resolved, engine_version(engine), b.failure, b.scn.cushion.contact))
    return results


def _critical_task(task: tuple):
    """Worker entry: ("one", scenario dict, source, engine, key, lo, hi, settings) -> CriticalValue, or
    ("batch", engine, [(scenario dict, source, key, lo, hi), ...], settings) -> list of CriticalValue (batched)."""
    if task[0] == "batch":
        _, engine, items, settings = task
        return critical_values_batch([(scenario_mod.from_dict(d, name=d["name"], source=src), key, lo, hi)
                                      for d, src, key, lo, hi in items], settings, engine=engine)
    _, data, source, engine, key, lo, hi, settings = task
    scn = scenario_mod.from_dict(data, name=data["name"], source=source)
    return critical_value(scn, engine, key, lo, hi, settings)


def critical_values(searches: Sequence[tuple[Scenario, str, str]], workers: int | None = None,
                    batch: bool = True) -> list[CriticalValue]:
    """:func:`critical_value` per (scenario, engine, key) from :data:`CRITICAL_BRACKETS`.

    ``batch``: the searches of an engine with a batched path (``Engine.batchable`` at its defaults) advance
    together through it (:func:`critical_values_batch`, the same values as one bisection after another), in this
    process when they are all there is, else as one task per engine beside the other engines' searches, which run
    in parallel processes, one search a task.
    """
    batched: dict[str, list[int]] = {}
    for i, (_, engine, _) in enumerate(searches):
        if batch and engines.get(engine).batchable({}):
            batched.setdefault(engine, []).append(i)
    together = {i for idx in batched.values() for i in idx}
    others = [i for i in range(len(searches)) if i not in together]
    out: list[CriticalValue | None] = [None] * len(searches)

    def failed(index, failure):
        scn, engine, key = searches[index]
        return CriticalValue(scn.name, engine, key, math.nan, CRITICAL_BRACKETS[key], (math.nan, math.nan),
                             scn.beam.allowable_stress, BISECTION_XTOL, 0, math.nan, {}, engine_version(engine),
                             failure, scn.cushion.contact)

    if len(batched) == 1 and not others:
        (engine, idx), = batched.items()
        for i, value in zip(idx, critical_values_batch([(searches[i][0], searches[i][2],
                                                         *CRITICAL_BRACKETS[searches[i][2]]) for i in idx],
                                                       engine=engine)):
            out[i] = value
        return out
    tasks, members = [], []
    for engine, idx in batched.items():
        tasks.append(("batch", engine, [(scenario_mod.to_dict(searches[i][0]), searches[i][0].source,
                                         searches[i][2], *CRITICAL_BRACKETS[searches[i][2]]) for i in idx], None))
        members.append(idx)
    for i in others:
        scn, engine, key = searches[i]
        tasks.append(("one", scenario_mod.to_dict(scn), scn.source, engine, key, *CRITICAL_BRACKETS[key], None))
        members.append([i])

    def done(index, value, failure):
        idx = members[index]
        values = value if isinstance(value, list) else [value] * len(idx)
        for i, v in zip(idx, values):
            out[i] = v if v is not None else failed(i, failure)

    local_map(_critical_task, tasks, workers or min(len(tasks), os.cpu_count() or 1), done)
    return out


# ============================================================================================== damage map

@dataclass
class DamageMap:
    """Peak root stress over a grid of drop height x cushion nonlinearity, with how its engine was chosen."""

    scenario: str
    engine: str
    settings: dict
    version: str
    heights: np.ndarray  #: [m]
    cushion_e: np.ndarray  #: [N/m^3]
    #: contact law -> peak |root_stress| [Pa], shape (len(heights), len(cushion_e)); nan where a case failed.
    #: The scenario's own law first; "unilateral" added for a bilateral scenario (the physical first impact).
    stress: dict[str, np.ndarray]
    #: contact law -> True where the peak comes after y1 first returns to 0 (bilateral: the cushion in tension)
    after_rebound: dict[str, np.ndarray]
    allowable: float
    reason: str  #: why this engine and settings
    check: dict  #: the chosen settings against the converged reference at the grid's most severe corner
    wall_time_s: float
    baseline: tuple[float, float] = (math.nan, math.nan)  #: the scenario's own (drop height, cushion e)
    failures: list[str] = field(default_factory=list)


def choose_map_engine(studies: Mapping[str, Any], threshold: float = THRESHOLDS[0]) -> list[tuple]:
    """Candidates (wall time per drop, engine, settings, error) meeting ``threshold``, fastest first.

    ``studies`` are envelope studies (the pick holds on the worst scenario of the set; wall time summed over the
    set, so divided by its size) or single-scenario convergence studies.
    """
    candidates = []
    for engine, study in studies.items():
        best = study.recommendations.get(threshold)
        if best is None:
            continue
        if hasattr(best, "worst"):  # an EnvelopePoint
            candidates.append((best.wall_time_s / max(1, len(best.errors)), engine, dict(best.settings),
                               best.worst[0]))
        else:
            candidates.append((best.wall_time_s, engine, dict(best.settings), best.max_error))
    return sorted(candidates, key=lambda c: c[0])


def damage_map(scn: Scenario, heights: Sequence[float], cushion_e: Sequence[float],
               studies: Mapping[str, ConvergenceStudy] | None = None, engine: str | None = None,
               settings: Mapping[str, Any] | None = None, workers: int | None = None,
               threshold: float = THRESHOLDS[0], log: Callable[[str], None] | None = None,
               batch: bool = True) -> DamageMap:
    """Peak root stress on the grid ``heights x cushion_e``.

    The engine is the fastest whose cheapest settings met ``threshold`` on all three peaks in ``studies`` (the
    references qualify); those settings are then checked against the converged reference of the engine's kinematics
    at the grid's most severe corner (largest
    height and e), and the next candidate is taken if they miss the threshold there.  ``engine``/``settings``
    given explicitly skip the choice.  The grid runs through :func:`run_sweep`: with fem, batched (``batch``; the
    same numbers as one drop after another, to round-off).
    """
    start = time.perf_counter()
    fallback = (math.nan, REFERENCE_ENGINE, {}, math.nan)
    if engine is not None:
        candidates = [(math.nan, engine, dict(settings or {}), math.nan)]
    else:
        candidates = choose_map_engine(studies or {}, threshold)
    corner = scn.with_overrides({"drop.height": float(max(heights)), "cushion.e": float(max(cushion_e))})
    corner_refs: dict = {}  # kinematics -> converged reference at the corner
    chosen, check = None, {}
    for candidate in candidates + [fallback]:
        _, name, chosen_settings, _ = candidate
        kinematics = engines.get(name).CAPABILITIES.kinematics
        try:
            corner_ref = corner_refs.get(kinematics) or corner_refs.setdefault(
                kinematics, reference_solution(corner, kinematics))
            result = engines.get(name).run(corner, chosen_settings)
        except Exception as exc:  # e.g. a step that is unstable at the stiffest cushion: try the next one
            if log:
                log(f"  damage map: {name} {settings_text(chosen_settings)} fails at the corner: {exc}")
            continue
        errors = peak_errors(corner_ref.peaks, {c: result.peak(c).value for c in COMPARED})
        check = {"engine": name, "settings": chosen_settings, "reference": corner_ref.engine,
                 "height": corner.drop.height,
                 "cushion_e": corner.cushion.e, "errors": errors, "wall_time_s": result.wall_time_s}
        if engine is not None or candidate is fallback or max(errors.values()) <= threshold:
            chosen = candidate
            break
        if log:
            log(f"  damage map: {name} {settings_text(chosen_settings)} misses {100 * threshold:g} % at the corner "
                f"({100 * max(errors.values()):.3f} %); next candidate")
    if chosen is None:
        raise CrossvalError(f"damage map: no engine runs at the grid's corner {corner.drop.height:g} m, "
                            f"e = {corner.cushion.e:g} N/m^3")
    wall, name, chosen_settings, error = chosen
    if engine is not None:
        reason = f"`{engine}` given explicitly"
    elif chosen is fallback:
        reason = (f"no setting of the convergence studies met {100 * threshold:g} % here, so `{REFERENCE_ENGINE}` at its defaults "
                  "(the reference solver)")
    else:
        others = ", ".join(f"`{c[1]}` {c[0]:.3f} s" for c in candidates if c is not chosen)
        reason = (f"`{name}` at {settings_text(chosen_settings)} is the fastest setting of any engine whose three peak "
                  f"errors met {100 * threshold:g} % on every scenario of the convergence study ({wall:.3f} s per drop, max "
                  f"error {100 * error:.4f} %)" + (f"; other candidates: {others}" if others else ""))
    base_overrides = overrides_from_file(scn)
    contacts = list(dict.fromkeys([scn.cushion.contact, "unilateral"]))
    cases = [SweepCase(scn.source or scn.name, {**base_overrides, "cushion.contact": contact,
                                                "drop.height": float(h), "cushion.e": float(e)}, name, chosen_settings)
             for contact in contacts for h in heights for e in cushion_e]
    sweep = run_sweep(cases, workers=workers, progress=False, batch=batch)
    shape = (len(contacts), len(heights), len(cushion_e))
    stress = np.abs(sweep.peaks("root_stress")).reshape(shape)
    peak_time = np.array([r["peaks"]["root_stress"][1] if not r["error"] else math.nan for r in sweep.records])
    rebound = np.array([math.nan if r.get("rebound_s") is None else r["rebound_s"] for r in sweep.records])
    after = (peak_time > rebound).reshape(shape)
    failures = [f"{c.overrides['cushion.contact']} H={c.overrides['drop.height']:g}, e={c.overrides['cushion.e']:g}: "
                f"{r['error']}" for c, r in zip(cases, sweep.records) if r["error"]]
    resolved = engines.get(name).resolve_settings(scn, chosen_settings)
    return DamageMap(scn.name, name, jsonable(resolved), engine_version(name), np.asarray(heights, float),
                     np.asarray(cushion_e, float), dict(zip(contacts, stress)), dict(zip(contacts, after)),
                     scn.beam.allowable_stress, reason, jsonable(check), time.perf_counter() - start,
                     (scn.drop.height, scn.cushion.e), failures)


# ============================================================================================== physical drop
