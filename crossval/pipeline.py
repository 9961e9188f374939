"""``all`` and ``compare``: run scenarios on engines, judge each against the reference of its kinematics.

Compute only: :func:`run_scenario` returns a :class:`ScenarioRuns` and :func:`run_all` a :class:`RunSet` that
``crossval/report/`` renders. Three kinds of difference are kept apart (ASME V&V 10/20):

- *numerical uncertainty of the references*: each reference peak's GCI from three coarsened runs
  (``crossval/uncertainty.py``);
- *model-form error of the linear theory*: ``fem`` (linear) against ``fem-nl`` (large rotation), per channel;
- *engine error*: every engine against the reference of its own beam kinematics (``engines.REFERENCES``), judged
  against the scenario's requirement (``[acceptance]`` or ``--require``, 1 % by default, the same for every
  engine): pass, fail, or "undecidable" where the reference's u_num straddles the requirement; the engine's own
  claimed accuracy is shown held or broken beside it; and, for context, against the other reference too.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import engines, output, scenario as scenario_mod, validity
from .compare import PairComparison, compare, requirements, with_requirement
from .engines import REFERENCES, RunOutcome, run_safely
from .errors import CrossvalError
from .exec.pool import parallel_map
from .metrics import peak_relative_error
from .reference import modes as modal
from .result import CHANNELS, COMPARED
from .runtime import log
from .scenario import Scenario
from .uncertainty import reference_uncertainty


@dataclass
class ScenarioRuns:
    """Every engine's outcome on one scenario, the comparisons, the references' uncertainty and the frequencies."""

    scenario: Scenario
    outcomes: dict[str, RunOutcome] = field(default_factory=dict)
    #: engine -> comparison against the reference of its kinematics (the verdict)
    comparisons: dict[str, PairComparison] = field(default_factory=dict)
    #: engine -> comparison against the other kinematics' reference (context: modelling vs numerics)
    cross_comparisons: dict[str, PairComparison] = field(default_factory=dict)
    #: the linear reference against the large-rotation one: the linear theory's model-form error
    model_form: PairComparison | None = None
    #: engine -> comparison against the exact solution of its own discrete model (``Capabilities.exact_model``):
    #: its integration error; that engine's own comparison is the model's discretisation error
    integration: dict[str, PairComparison] = field(default_factory=dict)
    #: engine -> why its error is not split here (the exact model did not run, or ran another discrete model)
    integration_notes: dict[str, str] = field(default_factory=dict)
    #: reference engine -> channel -> numerical uncertainty of its peak (GCI)
    uncertainty: dict = field(default_factory=dict)
    uncertainty_errors: dict[str, str] = field(default_factory=dict)
    frequencies: dict[str, np.ndarray] = field(default_factory=dict)  #: engine -> bending frequencies [Hz]
    frequency_errors: dict[str, str] = field(default_factory=dict)
    comparison_errors: dict[str, str] = field(default_factory=dict)
    warnings: list = field(default_factory=list)  #: validity warnings of every result
    analytic_hz: np.ndarray = field(default_factory=lambda: np.empty(0))  #: exact bending frequencies [Hz]
    main_body: dict = field(default_factory=dict)  #: main-body (Duffing) frequencies and amplitude
    is_paper_beam: bool = False  #: the paper's beam (its Table 3 applies)
    drift: dict = field(default_factory=dict)  #: engine -> baseline.Drift of its default run (stored baselines)
    #: engine -> {"main_acc": SRS, "tip_abs_acc": SRS}: maximax shock response spectra (Q = 10)
    spectra: dict = field(default_factory=dict)
    cfc: int | None = None  #: CFC class of the accelerations in the metrics and the SRS (None: raw)
    pulse: object = None  #: the linear reference's main-body deceleration pulse and its equivalent half-sines

    @property
    def reference(self):
        """The linear reference's result (the paper's model), or None."""
        return self.result(REFERENCES["linear"])

    def result(self, engine: str):
        outcome = self.outcomes.get(engine)
        return outcome.result if outcome and outcome.ok else None

    def missing_verdicts(self) -> dict[str, str]:
        """Engine -> why it has no verdict here: it failed, its reference failed, or the comparison failed (an
        engine that does not model the scenario is "not supported", not missing). Every table that would have held
        a verdict shows these as rows, so no engine vanishes from a report."""
        out = {}
        for name, outcome in self.outcomes.items():
            if outcome.unsupported or name in self.comparisons:
                continue
            if not outcome.ok:
                out[name] = f"failed: {outcome.error}"
                continue
            if engines.get(name).CAPABILITIES.reference:
                continue
            ref = engines.reference_for(name)
            ref_outcome = self.outcomes.get(ref)
            if ref_outcome is None:
                out[name] = f"no verdict: its reference `{ref}` did not run"
            elif not ref_outcome.ok:
                out[name] = f"no verdict: its reference `{ref}` failed: {ref_outcome.error}"
            else:
                errors = [m for k, m in self.comparison_errors.items() if k.startswith(f"{name} vs ")]
                out[name] = "no verdict: comparison failed: " + ("; ".join(errors) or "unknown")
        return out


@dataclass
class RunSet:
    """Everything ``all`` computed; the report is rendered from this alone."""

    runs: dict[str, ScenarioRuns]
    engines: dict[str, tuple[bool, str]]  #: name -> (available, version or reason)
    started: float = field(default_factory=time.perf_counter)  #: perf_counter at the start of the run
    total_wall_s: float = 0.0  #: set when the index is written
    studies: dict = field(default_factory=dict)  #: extra study results (convergence, design answers)
    paper: dict = field(default_factory=dict)  #: the paper's studies (step study of its second method, Table 2)
    capabilities: dict = field(default_factory=dict)  #: engine -> Capabilities

    def failures(self) -> list[RunOutcome]:
        """Engines that failed (a scenario feature an engine does not model is not a failure)."""
        return [o for r in self.runs.values() for o in r.outcomes.values() if not o.ok and not o.unsupported]

    def failed_verdicts(self) -> list[PairComparison]:
        return [c for r in self.runs.values() for c in r.comparisons.values() if c.failed]


def _ordered(engine_names) -> list[str]:
    """References first (so every comparison has its reference), then the rest in the given order."""
    refs = [e for e in REFERENCES.values() if e in engine_names]
    return refs + [e for e in engine_names if e not in refs]


@dataclass
class EngineRun:
    """Everything computed for one engine on one scenario (a worker's job in ``all``)."""

    outcome: RunOutcome
    uncertainty: dict | None = None  #: channel -> NumericalUncertainty (reference engines)
    uncertainty_error: str = ""
    spectra: dict | None = None  #: shock channel -> SRS
    frequencies: object = None  #: bending frequencies [Hz], or the failure text
    drift: object = None  #: baseline.Drift against the stored baseline, if there is one


def run_engine(scn: Scenario, name: str, settings: dict, uncertainty: bool = True, label: str = "",
               extras: bool = False, cfc: int | None = None) -> EngineRun:
    """Run one engine on one scenario; a reference also gets its GCI. ``extras``: spectra (of the accelerations
    filtered with ``cfc``, if given), modes, drift too."""
    engine = engines.get(name)
    start = time.perf_counter()
    outcome = run_safely(name, scn, settings, settings_errors_fail=True)
    status = f"{outcome.result.wall_time_s:.2f} s" if outcome.ok else f"FAILED: {outcome.error}"
    log(f"{label}{scn.name:22s} {name:7s} {status} ({time.perf_counter() - start:.1f} s with set-up)")
    out = EngineRun(outcome)
    if outcome.ok and uncertainty and engine.CAPABILITIES.reference:
        try:
            out.uncertainty = reference_uncertainty(name, scn, settings, fine=outcome.result)
        except Exception as exc:  # the uncertainty is reported missing, the comparison goes on
            out.uncertainty_error = f"{type(exc).__name__}: {exc}"
    if extras and outcome.ok:
        out.spectra = spectra_of(outcome.result, cfc=cfc)
        if engine.CAPABILITIES.modes:
            try:
                out.frequencies = engine.modes(scn, None, 5)
            except Exception as exc:  # a failing modal analysis is reported, the rest goes on
                out.frequencies = f"{type(exc).__name__}: {exc}"
        out.drift = baseline_drift(scn, outcome)
    return out


def assemble(scn: Scenario, results: dict[str, EngineRun], cfc: int | None = None) -> ScenarioRuns:
    """The comparisons, the model-form error and the warnings of one scenario from its engines' runs; ``cfc``
    filters the accelerations of both engines of each comparison first."""
    runs = ScenarioRuns(scn, analytic_hz=modal.analytic_frequencies(scn.beam, 5),
                        main_body=modal.main_body_frequencies(scn), is_paper_beam=_is_paper_beam(scn), cfc=cfc)
    for name, done in results.items():
        runs.outcomes[name] = done.outcome
        if done.uncertainty is not None:
            runs.uncertainty[name] = done.uncertainty
        if done.uncertainty_error:
            runs.uncertainty_errors[name] = done.uncertainty_error
        if done.spectra:
            runs.spectra[name] = done.spectra
        if isinstance(done.frequencies, str):
            runs.frequency_errors[name] = done.frequencies
        elif done.frequencies is not None:
            runs.frequencies[name] = done.frequencies
        if done.drift is not None:
            runs.drift[name] = done.drift
    linear, large = runs.result(REFERENCES["linear"]), runs.result(REFERENCES["large-rotation"])
    if linear is not None and large is not None:
        runs.model_form = _compare(runs, large, linear, "model form", full=False)
    for name, outcome in runs.outcomes.items():
        if not outcome.ok:
            continue
        engine = engines.get(name)
        runs.warnings += validity.result_warnings(engine, scn, outcome.result, large)
        if engine.CAPABILITIES.reference:
            continue
        kinematics = engine.CAPABILITIES.kinematics
        for ref_kinematics, ref_name in REFERENCES.items():
            ref = runs.result(ref_name)
            if ref is None:
                continue
            u = {c: v.u for c, v in runs.uncertainty.get(ref_name, {}).items()}
            comparison = _compare(runs, ref, outcome.result, name, u, full=ref_kinematics == kinematics)
            if comparison is None:
                continue
            target = runs.comparisons if ref_kinematics == kinematics else runs.cross_comparisons
            target[name] = comparison
    _split_errors(runs)
    if linear is not None:
        _equivalent_pulse(runs, linear)
    return runs


def _split_errors(runs: ScenarioRuns) -> None:
    """Each engine with an exact model (``Capabilities.exact_model``) against that model's run, where both ran
    the same discrete model (its ``model_settings`` agree): the integration part of the engine's error."""
    for name, outcome in runs.outcomes.items():
        caps = engines.get(name).CAPABILITIES
        if not caps.exact_model or not outcome.ok:
            continue
        exact = runs.result(caps.exact_model)
        if exact is None:
            runs.integration_notes[name] = f"`{caps.exact_model}` did not run"
            continue
        differ = [k for k in caps.model_settings if outcome.result.settings.get(k) != exact.settings.get(k)]
        if differ:
            runs.integration_notes[name] = (f"`{caps.exact_model}` ran another discrete model ("
                                            + ", ".join(f"{k} {exact.settings.get(k)!r} vs {outcome.result.settings.get(k)!r}"
                                                        for k in differ) + ")")
            continue
        comparison = _compare(runs, exact, outcome.result, f"{name} integration", full=False)
        if comparison is not None:
            runs.integration[name] = comparison


def _settings_for(scn: Scenario, name: str, overrides: dict | None, profiles: bool) -> dict:
    settings = dict((overrides or {}).get(name, {}))
    if profiles and engines.get(name).CAPABILITIES.profiles:
        settings.setdefault("profile_every", 20)
    return settings


def run_scenario(scn: Scenario, engine_names: list[str], profiles: bool = False, label: str = "",
                 overrides: dict | None = None, uncertainty: bool = True, cfc: int | None = None) -> ScenarioRuns:
    """Run ``scn`` on each engine (references first), compare each against the reference of its kinematics.

    ``overrides`` maps an engine to settings overrides; ``uncertainty`` estimates the references' GCI; ``cfc``
    filters the accelerations before the comparison.
    """
    results = {name: run_engine(scn, name, _settings_for(scn, name, overrides, profiles), uncertainty, label)
               for name in _ordered(engine_names)}
    return assemble(scn, results, cfc)


def _compare(runs: ScenarioRuns, ref, cmp_, key: str, uncertainty=None, full: bool = True) -> PairComparison | None:
    try:
        return compare(ref, cmp_, runs.scenario.tolerances, uncertainty=uncertainty, full=full, cfc=runs.cfc,
                       acceptance=runs.scenario.acceptance)
    except (ValueError, FloatingPointError) as exc:
        runs.comparison_errors[f"{key} vs {ref.engine}"] = str(exc)
        return None


def _is_paper_beam(scn: Scenario) -> bool:
    try:
        return scn.beam == scenario_mod.load("hao_chen_2015").beam
    except CrossvalError:
        return False


def _engine_task(task) -> EngineRun:
    """One engine on one scenario with everything the report needs (a worker's job)."""
    scn, name, settings, label, limits, cfc = task
    from .engines.base import set_limits

    set_limits(limits["steps"], limits["memory_bytes"])  # the parent's --max-steps / --max-memory
    return run_engine(scn, name, settings, True, label, extras=True, cfc=cfc)


def _cost_hint(scn: Scenario, name: str) -> float:
    """Rough cost of a task, to start the long ones first: the window times the engine's declared scheduling
    weight (``Engine.COST_HINT_S``; the benchmark's target ``BENCH_TARGET_S`` is not a scheduling input)."""
    return scn.drop.duration * engines.get(name).COST_HINT_S


def run_all(reports_dir="reports", scenarios=None, engine_names=None, strict=False, quick=False,
            workers: int | None = None, cfc: int | None = None, check: bool = False,
            require: dict | None = None) -> int:
    """Run every scenario on every available engine, compare, write the reports; see ``crossval all``.

    ``workers``: processes the scenarios are spread over (default: the machine's cores, at most 4); the report
    is the same for any count. ``cfc``: CFC class of the accelerations in the metrics and the SRS (None: raw).
    ``check``: write nothing; compare the committed ``results.json`` in ``reports_dir`` with a fresh run of its
    scenarios and engines (exit 1 on any difference beyond the baseline tolerance, naming it). ``require``:
    channel -> relative requirement (``--require``, ``compare.parse_require``) replacing each scenario's.

    A run that writes holds :func:`reports_lock` on ``reports_dir`` from start to end: a second one on the same
    folder is refused at once (:class:`CrossvalError`, exit 2) instead of interleaving its pages and index with
    this one's. ``check`` takes no lock: it writes nothing (and works on a folder it cannot write), and each file
    it reads is whole, since the writer replaces files atomically.
    """
    if check:
        return _run_all(reports_dir, scenarios, engine_names, strict, quick, workers, cfc, check, require)
    with reports_lock(reports_dir):
        return _run_all(reports_dir, scenarios, engine_names, strict, quick, workers, cfc, check, require)



def reports_lock(reports_dir):
    """The exclusive, non-blocking lock of ``all`` on its reports folder (``DIR/.crossval.lock``, an ``flock``
    released when the process ends, killed or not); :meth:`~crossval.io.FolderLock.acquire` raises the one-line
    :class:`CrossvalError` naming the folder and the holder's pid when another run holds it."""
    from .io import FolderLock

    return FolderLock(reports_dir, "--reports", f"--reports {reports_dir}: another crossval all is writing there "
                                                "(pid {pid}); wait for it or choose another folder")


def _run_all(reports_dir, scenarios, engine_names, strict, quick, workers, cfc, check, require) -> int:
    import os

    from . import report
    from .report.results import differences, results_document, stale_pages, write_results

    workers = workers if workers is not None else min(4, os.cpu_count() or 1)
    start = time.perf_counter()
    reports = Path(reports_dir)
    committed = None
    if check:
        committed = _committed_results(reports)
        scenarios = scenarios or sorted(committed["scenarios"])
        engine_names = engine_names or list(committed["engines"])
    status = engines.available()
    wanted = engine_names.split(",") if isinstance(engine_names, str) else engine_names
    if wanted:
        for name in wanted:
            engines.get(name)  # unknown names are a usage error
        status = {k: v for k, v in status.items() if k in wanted or k in REFERENCES.values()}
    runnable = [name for name, (ok, _) in status.items() if ok]
    for name, (ok, reason) in status.items():
        if not ok:
            log(f"engine {name} unavailable: {reason}")
    names = scenarios or scenario_mod.list_scenarios()
    loaded = [with_requirement(scenario_mod.load(n), require) for n in names]
    runset = RunSet(runs={}, engines=status, started=start,
                    capabilities={n: engines.get(n).CAPABILITIES for n in status})
    from .engines.base import LIMITS

    try:  # an interrupt while computing stops at once (parallel_map) and leaves the folder as it was
        # one task per (scenario, engine), the longest first, so no worker is left with a long drop at the end
        tasks = [(scn, name, _settings_for(scn, name, None, scn.group == "baseline"), f"[{i}/{len(loaded)}] ",
                  dict(LIMITS), cfc) for i, scn in enumerate(loaded, 1) for name in _ordered(runnable)]
        order = sorted(range(len(tasks)), key=lambda k: -_cost_hint(tasks[k][0], tasks[k][1]))
        done = parallel_map(_engine_task, [tasks[k] for k in order], workers, progress="all: drops")
        results: dict[str, dict[str, EngineRun]] = {scn.name: {} for scn in loaded}
        for k, run in sorted(zip(order, done)):
            results[tasks[k][0].name][tasks[k][1]] = run
        for scn in loaded:
            runset.runs[scn.name] = assemble(scn, results[scn.name], cfc)
        if committed is not None:
            found = stale_pages(reports, committed) + differences(committed, results_document(runset))
            for line in found:
                print(f"DIFFERS {line}")
            print(f"all --check: {len(found)} difference(s) between {reports}/results.json and a fresh run "
                  f"({time.perf_counter() - start:.0f} s)")
            return 1 if found else 0
        runset.paper = paper_study(runset, runnable, quick=quick)
        if not quick:
            from . import studies

            runset.studies = studies.quick_studies(loaded, runnable, runset, log=log, workers=workers)
    except KeyboardInterrupt:
        from . import cache

        resume = ("the drops that finished are kept in the result cache, so it resumes from them"
                  if cache.folder() is not None else "it starts afresh: the result cache is off")
        log(f"interrupted before anything was written: {reports}/ is as it was; run the same command again "
            f"({resume})" if not check else "interrupted: nothing was compared")
        raise
    try:
        written = report.write_reports(runset, reports, workers)
        written.append(write_results(runset, reports))
    except KeyboardInterrupt:
        log(f"interrupted while writing {reports}/: each file there is whole, but some pages are this run's and "
            "the rest (results.json among them) the previous run's; run the same command again")
        raise
    total = time.perf_counter() - start
    log(f"wrote {len(written)} files to {reports}/ in {total:.1f} s total")
    failures = runset.failures()
    for outcome in failures:
        log(f"engine failure: {outcome.engine} on {outcome.scenario}: {outcome.error}")
    failed = runset.failed_verdicts()
    if failed:
        log(f"{len(failed)} engine-pair verdict(s) failed: "
            + ", ".join(f"{c.compared_engine}@{c.scenario}" for c in failed))
    if failures:
        return 1
    return 1 if strict and failed else 0


def _committed_results(reports: Path) -> dict:
    """The committed ``results.json`` of ``reports`` (one-line error when it is missing or unreadable)."""
    path = reports / "results.json"
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise CrossvalError(f"--check: cannot read {path} ({exc}): generate the reports first with "
                            "python -m crossval all") from None


#: the shock the product sees (main body) and the one the component's tip sees (absolute)
SRS_CHANNELS = ("main_acc", "tip_abs_acc")


def shock_channel(result, channel: str):
    """A shock channel of a result: ``main_acc`` or the tip's absolute acceleration ``main_acc + tip_rel_acc``."""
    if channel == "tip_abs_acc":
        return result["main_acc"] + result["tip_rel_acc"]
    return result[channel]


def spectra_of(result, q: float = 10.0, cfc: int | None = None) -> dict | None:
    """Maximax SRS of a result's main-body and tip accelerations, CFC-filtered first if ``cfc`` is given (None if
    it lacks them or they are too short or too coarse for the filter)."""
    from .filters import filter_history
    from .shock import srs

    if not (result.provides("main_acc") and result.provides("tip_rel_acc")):
        return None
    try:
        result = filter_history(result, cfc)
        return {c: srs(result.time, shock_channel(result, c), q=q) for c in SRS_CHANNELS}
    except ValueError:
        return None


def _equivalent_pulse(runs: ScenarioRuns, reference) -> None:
    from .shock import equivalent_half_sine

    try:
        runs.pulse = equivalent_half_sine(reference.time, reference["main_acc"])
    except ValueError as exc:
        runs.comparison_errors["equivalent half-sine"] = str(exc)


def baseline_drift(scn: Scenario, outcome: RunOutcome):
    """A default run of a shipped scenario against its stored baseline (None: nothing stored)."""
    from . import baseline

    if not outcome.ok or scn.name not in scenario_mod.shipped_scenarios():
        return None
    try:
        if baseline.read(outcome.engine, scn.name) is None:
            return None
        return baseline.check(outcome.result)
    except baseline.BaselineFileError as exc:  # a broken stored file is this pair's failure; the run goes on
        return baseline.Drift(outcome.engine, scn.name, {}, {}, {}, broken=str(exc))


def paper_study(runset: RunSet, runnable, quick: bool = False) -> dict:
    """The paper's own studies: Table 2 (main-body frequency vs e) and, for its second method (an engine that
    declares ``PAPER_AGREEMENT``), the step study of Fig. 5 against the linear reference on the baseline."""
    out: dict = {"table2": [], "step_studies": {}}
    for runs in runset.runs.values():
        if runs.scenario.group.startswith("cushion") or runs.scenario.name == "hao_chen_2015":
            e_key = int(round(runs.scenario.cushion.e / 1e6))
            out["table2"].append({"e": runs.scenario.cushion.e, "paper_hz": modal.PAPER_TABLE2_HZ.get(e_key),
                                  **runs.main_body})
    out["table2"].sort(key=lambda row: row["e"])
    base = runset.runs.get("hao_chen_2015")
    if base is None or base.reference is None:
        return out
    for name in runnable:
        engine = engines.get(name)
        if not engine.PAPER_AGREEMENT or "paper" not in engine.LADDERS:
            continue
        rungs = engine.LADDERS["paper"][:-1] if quick else engine.LADDERS["paper"]
        rows = []
        for rung in rungs:
            outcome = run_safely(name, base.scenario, rung, settings_errors_fail=True)
            if not outcome.ok:
                rows.append({"settings": rung, "error": outcome.error})
                continue
            errors = {c: peak_relative_error(base.reference.peak(c).value, outcome.result.peak(c).value)
                      for c in COMPARED}
            rows.append({"settings": rung, "errors": errors, "wall_time_s": outcome.result.wall_time_s})
        out["step_studies"][name] = rows
    return out


def compare_cli(scn: Scenario, engine_names: list[str], settings: dict[str, dict], as_json: bool = False,
                cfc: int | None = None, require: dict | None = None) -> int:
    """``crossval compare``: each engine against the reference of its kinematics (run too if not listed), judged
    at the scenario's requirement (``require``: ``--require``, replacing its ``[acceptance]``), its claim beside.

    Exit 1 when a verdict at the requirement fails or an engine fails; 0 otherwise ("undecidable" verdicts and
    broken claims do not fail).
    """
    scn = with_requirement(scn, require)
    if len(engine_names) < 1:
        raise CrossvalError("--engines: give at least one engine, e.g. --engines mujoco")
    for name in engine_names:
        engines.get(name)
    unknown = set(settings) - set(engine_names) - set(REFERENCES.values())
    if unknown:
        raise CrossvalError(f"--opt {sorted(unknown)[0]}.KEY=VALUE: engine not in --engines")
    needed = list(dict.fromkeys(engine_names + [engines.reference_for(n) for n in engine_names]))
    runs = run_scenario(scn, needed, overrides=settings, cfc=cfc)
    code = 0
    items = []
    for name in engine_names:
        outcome = runs.outcomes[name]
        if not outcome.ok:
            items.append({"compared": name, "error": outcome.error})
            code = 1
            continue
        if engines.get(name).CAPABILITIES.reference:
            continue
        comparison = runs.comparisons.get(name)
        if comparison is None:
            ref = engines.reference_for(name)
            reason = runs.outcomes[ref].error if not runs.outcomes[ref].ok else "comparison failed"
            items.append({"compared": name, "reference": ref, "error": f"no comparison: {reason}"})
            code = 1
            continue
        item = comparison.to_dict()
        other = runs.cross_comparisons.get(name)
        if other is not None:
            item["against_other_reference"] = {
                "reference": other.reference_engine,
                "peak_error": {c: other.channels[c].peak_error for c in COMPARED if c in other.channels}}
        items.append(item)
        if comparison.failed:
            code = 1
    warnings = runs.warnings
    for w in warnings:
        log(w.line())
    out = {"scenario": scn.name, "filter": f"CFC {cfc}" if cfc else "none",
           "requirement": {c: {"rel": t.rel, "abs": t.absolute, "reason": t.reason}
                           for c, t in requirements(scn.acceptance).items()},
           "comparisons": items,
           "uncertainty": {e: {c: u.u for c, u in us.items()} for e, us in runs.uncertainty.items()},
           "model_form": None if runs.model_form is None else {
               c: runs.model_form.channels[c].peak_error for c in COMPARED if c in runs.model_form.channels},
           "warnings": validity.warnings_json(warnings)}
    if as_json:
        output.emit("compare", out)
        return code
    from .filters import filter_text

    print(f"accelerations: {filter_text(cfc)}; requirement: "
          + ", ".join(f"{c} {t.text(CHANNELS[c][0])}" for c, t in requirements(scn.acceptance).items()))
    for item in items:
        if "error" in item:
            print(f"{item['compared']}: FAILED: {item['error']}")
            continue
        broken = item["broken_claims"]
        print(f"{scn.name}: {item['compared']} vs {item['reference']}: {item['verdict'].upper()} at the requirement; "
              + (f"claim broken on {', '.join(broken)}" if broken else "claims held"))
        for channel, c in item["channels"].items():
            iso = c["iso18571"]
            compared = channel in COMPARED
            u = c["reference_uncertainty"]
            u_text = f", U_ref {abs(u) / abs(c['reference_peak']['value']) * 100:.1e} %" if u else ""
            req = c["requirement"]
            req_text = f"{100 * req['rel']:.3g} %" + (f" + {req['abs']:.3g} {c['unit']}" if req["abs"] else "")
            judged = (f" (required {req_text}{u_text}) {c['verdict']}; claim {100 * c['claim']['rel']:.2f} % "
                      f"{'held' if c['claim_held'] else 'BROKEN'}") if compared else " (informative)"
            rating = (f"ISO R {iso['R']:.3f} {iso['grade']}" if iso
                      else "ISO R – (rated on the compared channels only)")
            print(f"  {channel:13s} peak err {100 * c['peak_error']:8.4f} %{judged}  NRMSE {100 * c['nrmse']:7.4f} %"
                  f"  {rating}")
        for channel in item["not_provided"]:
            print(f"  {channel:13s} not provided")
    if out["model_form"]:
        print("linear theory's model-form error (fem vs fem-nl): "
              + ", ".join(f"{c} {100 * e:.3f} %" for c, e in out["model_form"].items()))
    return code
