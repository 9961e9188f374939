"""Studies beyond the paper: convergence and accuracy vs cost, design answers, the physical drop, sweeps at scale.

Studies compute data and never render: :func:`convergence_study`, :func:`critical_value`, :func:`damage_map`,
:func:`physical_drop_study` and :func:`run_sweep` return dataclasses that ``crossval/report/`` draws.

Every error is measured against the *converged* reference of the engine's beam kinematics (the reference engine's
``converged_settings``), with the paper's measure: the relative difference of the largest absolute values of
``tip_rel_disp``, ``tip_rel_acc`` and ``root_stress``. The refinement ladders are declared by each engine
(``Engine.LADDERS``); an engine without one gets a ladder built from its defaults (:func:`generic_ladder`).

One concept per module: ``convergence`` (ladders, orders, recommendations), ``design`` (critical values, damage
map), ``physical_drop``, ``sweeps`` (parallel/dask execution, store, benchmark); ``common`` holds the converged
references and shared constants. This module runs the quick versions for ``crossval all``.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Sequence

from .. import engines, scenario as scenario_mod
from ..errors import CrossvalError
from ..exec.pool import parallel_map
from ..runtime import log as log_stderr
from ..scenario import Scenario
from .calibration import CHAIN_ENGINE, FLEX_ENGINE
from .common import BISECTION_XTOL, CHEAP_DROP_S, REFERENCE_ENGINE, THRESHOLDS, Reference, reference_solution
from .convergence import (ConvergenceStudy, LadderPoint, ObservedOrder, convergence_study, generic_ladder,
                          ladder_for, observed_orders, pareto_front, recommend)
from .dbc import DEFAULT_ENGINES as DBC_ENGINES
from .dbc import (BoundaryPoint, CushionCheck, DamageBoundary, cushion_check, damage_boundary, default_durations,
                  first_mode_guess)
from .dbc import pulse_scenario as boundary_pulse
from .envelope import ENVELOPE, QUICK_ENVELOPE, EnvelopeStudy, envelope_scenarios, envelope_study
from .design import (CRITICAL_BRACKETS, CriticalValue, DamageMap, critical_value, critical_values, damage_map,
                     peak_root_stress)
from .physical_drop import PHYSICAL_DROP, PhysicalDropStudy, physical_drop_study
from .sweeps import (SweepCase, SweepResult, load_store, parse_grid, plan_sweep, run_case, run_sweep,
                     sweep_benchmark)


QUICK_HEIGHTS = (0.3, 0.6, 1.0, 1.5, 2.0, 2.5)
QUICK_CUSHION_E = (2e7, 7.2e7, 2.16e8, 5e8, 7.5e8, 1e9)


def _baseline(loaded: Sequence[Scenario]) -> Scenario:
    for scn in loaded:
        if scn.name == "hao_chen_2015":
            return scn
    return next((s for s in loaded if s.group == "baseline"), None) or scenario_mod.load("hao_chen_2015")


def _reference_task(task):
    label, scn, kinematics = task
    return (label, kinematics), reference_solution(scn, kinematics)


def _envelope_task(task):
    engine, references, entries = task
    return envelope_study(engine, "quick", entries, dict(references))


#: a user's own scenarios get the quick ladders over them too (``user_envelopes``): at most this many, the first
#: by name (each costs one converged reference per kinematics and every engine's quick ladder)
USER_ENVELOPE_MAX = 6


def user_scenarios(loaded: Sequence[Scenario]) -> list[Scenario]:
    """The scenarios of ``loaded`` that are not shipped (found in ``--models`` folders or a local ``models/``)."""
    shipped = scenario_mod.MODELS_DIR.resolve()
    return [s for s in loaded if s.source and not Path(s.source).resolve().is_relative_to(shipped)]


def user_envelopes(scenarios: Sequence[Scenario], runnable: Sequence[str], workers: int = 1,
                   log=log_stderr) -> dict[str, EnvelopeStudy]:
    """Each engine's quick ladder over the user's own ``scenarios`` (the first :data:`USER_ENVELOPE_MAX`): the
    cheapest settings that meet each accuracy class on the worst of *their* scenarios, not the shipped envelope's.
    The scenarios are named by their files, so worker processes load the same ones."""
    mine = sorted(scenarios, key=lambda s: s.name)[:USER_ENVELOPE_MAX]
    if not mine:
        return {}
    return _ladders_over(tuple((s.name, str(s.source), {}) for s in mine), runnable, workers, log, "your scenarios")


def _ladders_over(entries, runnable: Sequence[str], workers: int, log, what: str) -> dict[str, EnvelopeStudy]:
    """Every runnable engine's quick ladder over the envelope ``entries`` (``envelope.ENVELOPE``'s form), against
    converged references computed once per kinematics and shared by the engines of those kinematics; an engine
    whose study fails is logged and left out (one failing study must not take the page down)."""
    kinematics = sorted({engines.get(e).CAPABILITIES.kinematics for e in runnable})
    tasks = [(label, scn, k) for label, scn in envelope_scenarios(entries) for k in kinematics]
    references = dict(parallel_map(_reference_task, tasks, workers, progress=f"studies: references ({what})"))
    out = {}
    tasks = [(e, references, entries) for e in runnable]
    ladders = parallel_map(_safe_envelope, tasks, workers, progress=f"studies: ladders ({what})")
    for engine, envelope in zip(runnable, ladders):
        if isinstance(envelope, str):
            log(f"studies: {engine}'s ladders over {what} failed: {envelope}")
            continue
        out[engine] = envelope
    return out


def _safe_envelope(task):
    try:
        return _envelope_task(task)
    except Exception as exc:  # noqa: BLE001 - reported by the caller
        return f"{type(exc).__name__}: {exc}"


def _boundary_task(task):
    kind, scn, engine, settings, history = task
    try:
        if kind == "boundary":
            return damage_boundary(scn, engine, settings)
        if history is None or history.engine != engine:
            history = engines.get(engine).run(scn, settings)
        return cushion_check(scn, history, engine, settings)
    except Exception as exc:  # noqa: BLE001 - one failing curve or check is reported, the others go on
        return f"{scn.name} {engine}: {type(exc).__name__}: {exc}"


def _damage_boundaries(base: Scenario, loaded: Sequence[Scenario], runnable: Sequence[str], envelopes: dict,
                       runset, workers: int, log) -> dict:
    """The baseline product's damage boundary by the reference and one model per simulator (each at its cheapest
    settings that met 1 % over the quick envelope, else its defaults), and every drop's cushion check (reference)."""
    def cheapest(engine):
        """The envelope's cheapest 1 % settings if they resolve the boundary's shortest pulse, else the defaults."""
        best = envelopes.get(engine).recommendations.get(THRESHOLDS[0]) if engine in envelopes else None
        if best is None or engine == REFERENCE_ENGINE:
            return {}
        shortest = float(default_durations(base)[0])
        try:
            pulse = boundary_pulse(base, first_mode_guess(base, shortest), shortest)
            engines.get(engine).validate(pulse, engines.get(engine).resolve_settings(pulse, best.settings))
        except CrossvalError as exc:
            log(f"studies: damage boundary of {engine} at its defaults: its cheapest 1 % settings "
                f"{dict(best.settings)} do not run the shortest pulse ({exc})")
            return {}
        return dict(best.settings)

    tasks = [("boundary", base, e, cheapest(e), None) for e in DBC_ENGINES if e in runnable]
    runs = getattr(runset, "runs", None) or {}
    for scn in loaded:
        if not scn.excitation.prescribed:
            reference = getattr(runs.get(scn.name), "reference", None)
            tasks.append(("check", scn, REFERENCE_ENGINE, {}, reference))
    boundaries, checks = [], []
    for task, result in zip(tasks, parallel_map(_boundary_task, tasks, workers, progress="studies: boundaries")):
        if isinstance(result, str):
            log(f"studies: {task[0]} failed: {result}")
        else:
            (boundaries if task[0] == "boundary" else checks).append(result)
    return {"damage_boundary": boundaries, "cushion_check": checks}


def quick_studies(loaded: Sequence[Scenario], runnable: Sequence[str], runset=None, log=log_stderr,
                  workers: int = 1) -> dict:
    """The quick version of every study for ``crossval all`` (~15-30 s on 2 cores).

    Quick ladders on the baseline for each runnable engine; critical height and e with fem (both contact laws)
    and the cheapest simulator (if its default drop costs under :data:`CHEAP_DROP_S`); a 6 x 6 damage map; the
    physical drop against the paper's model.
    """
    start = time.perf_counter()
    base = _baseline(loaded)
    timings = {}
    out: dict[str, Any] = {"baseline": base.name}

    tic = time.perf_counter()
    envelopes = _ladders_over(QUICK_ENVELOPE, runnable, workers, log, "the quick envelope")
    studies = {engine: envelope.per_scenario["baseline"] for engine, envelope in envelopes.items()}
    out["convergence"] = studies  # the baseline's ladders: orders, Pareto front
    out["envelope"] = envelopes  # the same ladders over the quick envelope: the recommendations
    timings["convergence"] = time.perf_counter() - tic
    log(f"studies: quick convergence ladders ({', '.join(studies)}) in {timings['convergence']:.1f} s")
    mine = user_scenarios(loaded)
    if mine:  # the answer for the user's own product: the same ladders over their scenarios
        tic = time.perf_counter()
        out["user_envelope"] = user_envelopes(mine, runnable, workers, log)
        timings["user_envelope"] = time.perf_counter() - tic
        log(f"studies: quick ladders over your {min(len(mine), USER_ENVELOPE_MAX)} scenario(s) in "
            f"{timings['user_envelope']:.1f} s")

    tic = time.perf_counter()
    design_engines = [REFERENCE_ENGINE]
    simulators = {e: s.default.wall_time_s for e, s in studies.items()
                  if engines.get(e).CAPABILITIES.simulator and s.default is not None and s.default.ok}
    if simulators:
        cheapest = min(simulators, key=simulators.get)
        if simulators[cheapest] < CHEAP_DROP_S:
            design_engines.append(cheapest)
    searches = [(base, engine, key) for key in CRITICAL_BRACKETS for engine in design_engines]
    if base.cushion.contact == "bilateral":  # the physical first impact, for the design answer
        unilateral = base.with_overrides({"cushion.contact": "unilateral"})
        searches += [(unilateral, REFERENCE_ENGINE, key) for key in CRITICAL_BRACKETS]
    out["critical"] = critical_values(searches)
    timings["critical"] = time.perf_counter() - tic
    log(f"studies: critical drop height and cushion e ({', '.join(design_engines)}) in {timings['critical']:.1f} s")

    tic = time.perf_counter()
    try:
        out["damage_map"] = damage_map(base, QUICK_HEIGHTS, QUICK_CUSHION_E, envelopes, log=log)
    except Exception as exc:
        log(f"studies: damage map failed: {type(exc).__name__}: {exc}")
    timings["damage_map"] = time.perf_counter() - tic
    log(f"studies: {len(QUICK_HEIGHTS)}x{len(QUICK_CUSHION_E)} damage map in {timings['damage_map']:.1f} s")

    tic = time.perf_counter()
    try:
        physical = next((s for s in loaded if s.name == PHYSICAL_DROP), None) or scenario_mod.load(PHYSICAL_DROP)
        runs = (getattr(runset, "runs", None) or {}).get(physical.name)
        out["physical_drop"] = physical_drop_study(physical, physical_history=runs.reference if runs else None,
                                                   paper_window_s=base.drop.duration)
    except Exception as exc:
        log(f"studies: physical drop failed: {type(exc).__name__}: {exc}")
    timings["physical_drop"] = time.perf_counter() - tic

    tic = time.perf_counter()
    boundary = _damage_boundaries(base, loaded, runnable, envelopes, runset, workers, log)
    out.update(boundary)
    timings["damage_boundary"] = time.perf_counter() - tic
    log(f"studies: damage boundary curves ({', '.join(b.engine for b in boundary['damage_boundary'])}) and "
        f"{len(boundary['cushion_check'])} cushion checks in {timings['damage_boundary']:.1f} s")

    tic = time.perf_counter()
    chain, cable = CHAIN_ENGINE in runnable, FLEX_ENGINE in runnable
    if chain or cable:  # the MuJoCo stiffness calibration table: eigen-solves and static solves, < 1 s
        try:
            from .calibration import CHAIN_RULES, calibration_answer, calibration_table

            rows = calibration_table(base, rules=CHAIN_RULES if chain else (), flex=cable)
            out["calibration"] = {"scenario": base.name, "beam": base.beam, "rows": rows,
                                  "answer": calibration_answer(rows),
                                  "version": engines.get(CHAIN_ENGINE if chain else FLEX_ENGINE).availability()[1],
                                  "wall_time_s": time.perf_counter() - tic}
        except Exception as exc:
            log(f"studies: MuJoCo calibration table failed: {type(exc).__name__}: {exc}")
        timings["calibration"] = time.perf_counter() - tic
        log(f"studies: MuJoCo stiffness calibration table in {timings['calibration']:.1f} s")
    timings["total"] = time.perf_counter() - start
    out["timings"] = timings
    log(f"studies: physical drop in {timings['physical_drop']:.1f} s; all studies {timings['total']:.1f} s")
    return out


__all__ = [
    "THRESHOLDS", "BISECTION_XTOL", "Reference", "reference_solution", "LadderPoint", "ObservedOrder",
    "ConvergenceStudy", "convergence_study", "observed_orders", "recommend", "pareto_front", "CriticalValue",
    "critical_value", "critical_values", "DamageMap", "damage_map", "PhysicalDropStudy", "physical_drop_study",
    "SweepCase", "SweepResult", "run_case", "run_sweep", "load_store", "parse_grid", "plan_sweep", "sweep_benchmark",
    "quick_studies", "generic_ladder", "ladder_for", "peak_root_stress", "ENVELOPE", "EnvelopeStudy",
    "envelope_study", "DamageBoundary", "BoundaryPoint", "damage_boundary", "CushionCheck", "cushion_check",
    "user_scenarios", "user_envelopes",
]
