"""Command line: ``python -m crossval {list,run,modes,compare,all,bench,reliability,sweep,srs,dbc,baseline,converge,
scales,new,check}``.

Results go to stdout (text, or with ``--json`` one JSON document with the header of ``crossval.output``),
progress and warnings to stderr. Exit codes, the same for every command: 2 for a usage error or bad input (one
line on stderr), 1 for a failed verdict, a failed or unavailable engine or an output that could not be written,
0 otherwise; 130 when interrupted.
"""

from __future__ import annotations

import argparse
import errno
import json
import math
import os
import signal
import stat
import sys
import threading

from .runtime import default_to_one_blas_thread

default_to_one_blas_thread()  # before numpy loads; a user's own setting wins (measurement: crossval/runtime.py)

from pathlib import Path  # noqa: E402

from . import __version__, cache, engines, output, scenario as scenario_mod  # noqa: E402
from .errors import CrossvalError, ScenarioErrors, one_line  # noqa: E402
from .filters import check_cfc  # noqa: E402
from .io import OutputFailure, check_writable  # noqa: E402
from .result import CHANNELS, COMPARED, STANDARD_GRAVITY, settings_text  # noqa: E402
from .runtime import log  # noqa: E402


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2, no usage dump
        self.exit(2, f"error: {message} (see '{self.prog} --help')\n")


class _Help(argparse.ArgumentDefaultsHelpFormatter):
    """Every option's help ends with its default, where it has one worth saying (not None, not a switch's False)
    and the help does not already say it."""

    def _get_help_string(self, action):
        text = action.help or ""
        if action.default in (None, False, argparse.SUPPRESS) or "default" in text or action.nargs == 0:
            return text
        return super()._get_help_string(action)


def _global_options(parser, after: bool = False) -> None:
    """The options every command takes, before the command's name or (``after``) after it."""
    suffix = "_after" if after else ""
    parser.add_argument("--models", action="append", metavar="DIR", dest="models" + suffix,
                        help="also look for scenarios here (searched first; repeatable)")
    parser.add_argument("--max-steps", type=float, default=None, metavar="N", dest="max_steps" + suffix,
                        help="refuse a run of more time steps than this (default 2e7)")
    parser.add_argument("--max-memory", type=float, default=None, metavar="GIB", dest="max_memory" + suffix,
                        help="refuse a run that would need more memory than this [GiB] (default 4)")
    parser.add_argument("--no-cache", action="store_true", dest="no_cache" + suffix,
                        help="compute every run afresh: neither read nor keep the result cache (see crossval cache)")


def _merge_global_options(args) -> None:
    """``--models`` given before and after the command's name both count; a limit given after wins."""
    args.models = (args.models or []) + (getattr(args, "models_after", None) or []) or None
    args.no_cache = args.no_cache or getattr(args, "no_cache_after", False)
    for name in ("max_steps", "max_memory"):
        after = getattr(args, name + "_after", None)
        if after is not None:
            setattr(args, name, after)


def _overrides(pairs: list[str] | None) -> dict:
    return dict(scenario_mod.parse_override(p) for p in pairs or [])


def _load(args):
    return scenario_mod.load(args.scenario, _overrides(args.set))


CFC_HELP = "filter the accelerations with this SAE J211 / ISO 6487 class (60, 180, 600, 1000) first; default off"


def _settings(args) -> dict:
    out = {}
    for pair in args.opt or []:
        key, value = scenario_mod.parse_override(pair)
        out[key] = value
    return out


def _engine_settings(args, engine_names: list[str]) -> dict[str, dict]:
    """``--opt ENGINE.KEY=VALUE`` -> {engine: {key: value}} (``compare``)."""
    out: dict[str, dict] = {}
    for pair in args.opt or []:
        key, value = scenario_mod.parse_override(pair)
        engine, _, setting = key.rpartition(".")
        if not engine or not setting:
            raise CrossvalError(f"--opt {pair!r}: expected ENGINE.KEY=VALUE, e.g. --opt mujoco.links=14")
        engines.get(engine)  # an unknown engine is a usage error
        out.setdefault(engine, {})[setting] = value
    return out


REQUIRE_HELP = ("accuracy requirement on the compared peaks, the same for every engine: 1%% (all three channels) or "
                "root_stress=0.5%% (one); repeatable; replaces the scenario's [acceptance] on those channels "
                "(default 1%%)")


def _require(args) -> dict:
    """``--require`` -> {channel: rel} (``compare.parse_require``; a bad value is one line and exit 2)."""
    from .compare import parse_require

    return parse_require(args.require)


def cmd_list(args) -> int:
    scenarios = []
    for entry in scenario_mod.scenario_files():
        item = {"name": entry.name, "origin": entry.origin, "path": str(entry.path), "shadows": len(entry.shadows)}
        try:
            item["description"] = scenario_mod.load(str(entry.path)).description
        except CrossvalError as exc:  # one bad file is reported, the list goes on
            item["error"] = str(exc)
        scenarios.append(item)
    for note in scenario_mod.shadow_notes():
        log(note)
    listed = []
    for name, (ok, info) in engines.available().items():
        engine = engines.get(name)
        caps = engine.CAPABILITIES
        listed.append({"name": name, "available": ok, "info": info, "kinematics": caps.kinematics,
                       "reference": caps.reference, "description": engine.description,
                       "settings": {k: {"default": v.default, "meaning": v.meaning}
                                    for k, v in engine.SETTINGS.items()}})
    if args.json:
        output.emit("list", {"scenarios": scenarios, "engines": listed})
        return 0
    print("scenarios (first match wins: --models, ./models, shipped):")
    for item in scenarios:
        text = item.get("description", f"(cannot be loaded: {item.get('error')})")
        shadow = f" [shadows {item['shadows']} file(s) of this name]" if item["shadows"] else ""
        print(f"  {item['name']:24s} {item['origin']:14s} {text}{shadow}")
    print("engines:")
    for item in listed:
        state = "available" if item["available"] else "unavailable"
        kind = f"{item['kinematics']}{', reference' if item['reference'] else ''}"
        info = item["info"]
        print(f"  {item['name']:14s} {state:12s} [{kind}] {item['description']} {('(' + info + ')') if info else ''}")
        if args.settings:
            for key, setting in item["settings"].items():
                print(f"      {key} = {setting['default']!r}: {setting['meaning']}")
    return 0


def cmd_run(args) -> int:
    from . import validity
    from .exec.progress import Progress
    from .uncertainty import reference_uncertainty, uncertainty_json

    if args.csv:
        check_writable(args.csv, "--csv")  # before the run, not after it
    scn = _load(args)
    settings = _settings(args)
    engine = engines.get(args.engine)
    verified = engine.FORMAL_ORDER is not None and not args.no_uncertainty  # a reference, or an exact model
    with Progress(3 if verified else 1, 0, True, f"run {args.engine}", "run") as bar:  # (terminal only)
        outcome = engines.run_safely(args.engine, scn, settings)
        bar.update()
        if not outcome.ok:
            bar.close()
            print(f"error: engine {args.engine} failed: {outcome.error}", file=sys.stderr)
            return 1
        result = outcome.result
        uncertainty = {}
        if verified:
            uncertainty = reference_uncertainty(args.engine, scn, settings, fine=result, on_run=bar.update)
    warnings = validity.result_warnings(engine, scn, result)
    for w in warnings:
        log(w.line())
    if args.csv:
        result.to_csv(args.csv)
    answer = _run_answer(scn, result)
    if args.json:
        output.emit("run", {**result.summary(), **(uncertainty_json(uncertainty) if uncertainty else {}),
                            **answer, "warnings": validity.warnings_json(warnings)})
    else:
        print(f"{scn.name} on {result.engine} ({result.wall_time_s:.3f} s wall); signs: downward positive, so the "
              "cushion's push on the body is main_acc < 0 (docs/physics.md)")
        for name, peak in result.peaks().items():
            unit = result.units()[name]
            u = f" ± {uncertainty[name].u:.2e}" if name in uncertainty else ""
            print(f"  {name:14s} peak {peak.value: .6e}{u} {unit:6s} at t = {peak.time * 1e3:.3f} ms")
        if answer.get("compression"):
            c = answer["compression"]
            print(f"  cushion compression  {1e3 * c['value']:.4g} mm at t = {1e3 * c['time']:.3f} ms (the largest "
                  "main_disp: where the window ends the body may be in flight)")
        if answer.get("stress"):
            s = answer["stress"]
            verdict = "below it" if s["margin"] >= 0 else "EXCEEDS it"
            print(f"  root stress |peak|   {s['peak_pa'] / 1e6:.4g} MPa against the allowable "
                  f"{s['allowable_pa'] / 1e6:.4g} MPa: margin {100 * s['margin']:+.1f} % ({verdict})")
    return 0


def _run_answer(scn, result) -> dict:
    """What ``run`` says beyond the peaks: the cushion's largest compression (not main_disp's largest magnitude,
    which the window's end can hold while the body flies) and the root stress against the allowable."""
    import numpy as np

    out = {}
    if result.provides("main_disp") and not scn.excitation.prescribed:
        i = int(np.argmax(result["main_disp"]))
        out["compression"] = {"value": float(max(result["main_disp"][i], 0.0)), "time": float(result.time[i])}
    if result.provides("root_stress"):
        peak = result.peak("root_stress").abs
        out["stress"] = {"peak_pa": peak, "allowable_pa": scn.beam.allowable_stress,
                         "margin": 1 - peak / scn.beam.allowable_stress}
    return out


def cmd_modes(args) -> int:
    from .reference.modes import PAPER_TABLE3_HZ, analytic_frequencies

    scn = _load(args)
    if args.count < 1:
        raise CrossvalError(f"--count: must be >= 1, got {args.count}")
    try:
        freqs = engines.get(args.engine).modes(scn, _settings(args), args.count)
    except CrossvalError:
        raise
    except Exception as exc:  # an engine's failure: one line, exit 1
        print(f"error: engine {args.engine} failed: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    exact = analytic_frequencies(scn.beam, len(freqs))
    paper_beam = scn.beam == scenario_mod.load("hao_chen_2015").beam  # Table 3 is the paper's beam only
    if args.json:
        out = {"scenario": scn.name, "engine": args.engine, "frequencies_hz": freqs.tolist(),
               "analytic_hz": exact.tolist()}
        if paper_beam:
            out["paper_table3_hz"] = list(PAPER_TABLE3_HZ[:args.count])
        output.emit("modes", out)
    else:
        print(f"{scn.name}: bending frequencies [Hz], {args.engine} vs analytic")
        for i, (f, fa) in enumerate(zip(freqs, exact), 1):
            paper = f"  paper Table 3 {PAPER_TABLE3_HZ[i - 1]:g}" if paper_beam and i <= len(PAPER_TABLE3_HZ) else ""
            print(f"  mode {i}: {f:12.4f}  analytic {fa:12.4f}  error {100 * (f / fa - 1):+.4f} %{paper}")
    return 0


def cmd_all(args) -> int:
    from .pipeline import run_all

    if args.workers is not None and args.workers < 1:
        raise CrossvalError(f"--workers: must be >= 1, got {args.workers}")
    if not args.check:
        check_writable(args.reports, "--reports", kind="folder")
    return run_all(reports_dir=args.reports, scenarios=args.scenario or None, engine_names=args.engines,
                   strict=args.strict, quick=args.quick, workers=args.workers, cfc=check_cfc(args.cfc),
                   check=args.check, require=_require(args))


def cmd_bench(args) -> int:
    if args.batch or args.rollout:
        from .bench import batch_bench, rollout_bench

        # --batch: the batched fem, then the batched mujoco-native (mujoco.rollout) lines; --rollout: those alone
        return (batch_bench(args.members) if args.batch else 0) or rollout_bench(args.rollout_members)
    if args.reliability:
        from .studies.reliability import benchmark_reliability

        benchmark_reliability(args.samples)
        return 0
    if args.cases < 1 or args.members < 1 or args.samples < 1:
        raise CrossvalError("--cases, --members and --samples: must be >= 1")
    if args.sweep:
        from .studies import sweep_benchmark

        sweep_benchmark(args.cases)
        return 0
    from .bench import run_bench

    return run_bench(args.scenario, engine_names=args.engines, repeats=args.repeats)


def cmd_reliability(args) -> int:
    """``crossval reliability SCENARIO --samples N``: the scenario's ``[uncertain]`` table, or ``--uncertain``'s;
    prints the estimate and the inputs' importance, or with ``--json`` its JSON document instead, and with
    ``--json-file`` writes that document to a file. The outputs are checked before anything runs (a folder, a
    FIFO, a device, read-only, past ``ulimit -f``); a store filling up during the run keeps its samples, and a
    rerun resumes."""
    from .studies.reliability import reliability, reliability_inputs, store_bytes

    scn, spec, samples, seed = reliability_inputs(args.scenario, args.samples, _overrides(args.set),
                                                  args.uncertain, args.seed)
    if args.store is not None:
        check_writable(args.store, "--store", kind="append", size=store_bytes(samples))
    if args.json_file is not None:
        check_writable(args.json_file, "--json-file")
    result = reliability(scn, spec, samples, engine=args.engine, seed=seed, batch=not args.no_batch,
                         store=args.store, progress=not args.no_progress, method=args.method, workers=args.workers,
                         settings=_settings(args))
    if args.json:
        output.emit("reliability", result.to_json())
    else:
        print(result.summary())
        for key, value in result.importance.items():
            rho = value["spearman"]
            text = f"{rho:+.3f}" if math.isfinite(rho) else f"undefined ({value.get('undefined') or 'constant'})"
            print(f"  {key}: Spearman {text}")
    if args.json_file:
        output.emit("reliability", result.to_json(), path=args.json_file)
    return 0


def cmd_sweep(args) -> int:
    """``crossval sweep``: one engine over a grid of overrides; prints peak root stress per case.

    Exit 2 (CrossvalError) for bad input, found before any worker starts: the grid and every case
    (``studies.sweeps.plan_sweep``), the executor options (``--scheduler`` only with dask), the output locations
    (``--store``, ``--csv``), a store in use by another sweep. Exit 1 when a case failed, the engine is
    unavailable, or an output could not be written during the run (one line saying what was kept).
    """
    from .exec import check as check_executor
    from .io import atomic_write_text
    from .studies.sweeps import STORE_RECORD_BYTES, case_label, plan_sweep, run_sweep

    check_executor(args.executor, args.workers, args.scheduler)
    if args.store is not None:  # a file past ``ulimit -f`` (no room for one record) is refused too; a store that
        # fills up during the run keeps its whole records and says so (exit 1), and a rerun resumes
        check_writable(args.store, "--store", kind="append", size=STORE_RECORD_BYTES)
    if args.csv is not None:
        check_writable(args.csv, "--csv")
    cases = plan_sweep(args.scenario, args.engine, args.grid, _overrides(args.set), _settings(args))
    ok, reason = engines.get(args.engine).availability()
    if not ok:
        print(f"error: engine {args.engine} is not available: {one_line(reason)}", file=sys.stderr)
        return 1
    try:
        result = run_sweep(cases, executor=args.executor, workers=args.workers, scheduler=args.scheduler,
                           store=args.store, progress=not args.no_progress, batch=not args.no_batch)
    except OutputFailure as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    keys = list(dict.fromkeys(k for c in cases for k in c.overrides))
    lines = [",".join(keys + ["root_stress_peak_Pa", "tip_rel_disp_peak_m", "tip_rel_acc_peak_m_s2", "wall_time_s",
                              "error"])]
    tasks = (f" ({result.tasks} tasks on {min(result.slots, result.tasks)} workers, task overhead "
             f"{100 * result.task_overhead:.1f} %)") if result.tasks else ""
    say = log if args.json else print  # with --json, stdout carries the document only
    say(f"{len(cases)} cases of {args.scenario} on {args.engine} ({args.executor}): ran {result.ran}, from the "
        f"store {result.resumed}, failed {len(result.failed)}, {result.wall_time_s:.1f} s{tasks}")
    for case, record in zip(cases, result.records):
        values = [case.overrides.get(k, "") for k in keys]
        peaks = [record["peaks"].get(c, [math.nan])[0] for c in ("root_stress", "tip_rel_disp", "tip_rel_acc")]
        lines.append(",".join(map(str, values + peaks + [record["wall_time_s"], json.dumps(record["error"])])))
        if not args.json:
            status = f"FAILED: {record['error']}" if record["error"] else f"root stress {abs(peaks[0]) / 1e6:9.3f} MPa"
            print(f"  {case_label(case.overrides)}: {status}")
    if args.json:
        output.emit("sweep", {
            "scenario": args.scenario, "engine": args.engine, "executor": args.executor, "ran": result.ran,
            "resumed": result.resumed, "failed": len(result.failed), "wall_time_s": result.wall_time_s,
            "cases": [{"overrides": case.overrides, "settings_used": record.get("settings_used", {}),
                       "peaks": {c: {"value": v[0], "abs": abs(v[0]), "time": v[1]}
                                 for c, v in record["peaks"].items()},
                       "wall_time_s": record["wall_time_s"], "error": record["error"]}
                      for case, record in zip(cases, result.records)]})
    if args.csv:
        try:
            atomic_write_text(args.csv, "\n".join(lines) + "\n")
        except OutputFailure as exc:
            kept = (f"the {len(result.records)} records are kept in --store {args.store}" if args.store
                    else "no --store was given")
            print(f"error: {exc}; {kept}", file=sys.stderr)
            return 1
    return 1 if result.failed else 0


def cmd_compare(args) -> int:
    from .pipeline import compare_cli

    names = [n for n in args.engines.split(",") if n]
    require = _require(args)
    return compare_cli(_load(args), names, _engine_settings(args, names), as_json=args.json,
                       cfc=check_cfc(args.cfc), require=require)


#: ``srs --low/--high`` at most [Hz]: a drop's accelerations hold nothing near it (the highest frequency the shipped
#: engines resolve is below 1e5 Hz), and 1/12-octave from 10 Hz to it is 200 lines
SRS_HIGHEST_HZ = 1e6


def cmd_srs(args) -> int:
    """``crossval srs``: the maximax shock response spectrum of one engine's drop."""
    from .exec.progress import Progress
    from .filters import filter_history, filter_text
    from .pipeline import SRS_CHANNELS, shock_channel
    from .shock import srs, srs_frequencies

    if args.channel not in SRS_CHANNELS:
        raise CrossvalError(f"--channel: must be one of {', '.join(SRS_CHANNELS)}, got {args.channel!r}")
    if not (args.q > 0.5 and args.q < 1e6):
        raise CrossvalError(f"--q: must be in (0.5, 1e6), got {args.q!r}")
    for flag, value in (("--low", args.low), ("--high", args.high)):
        if not (math.isfinite(value) and 0 < value <= SRS_HIGHEST_HZ):
            raise CrossvalError(f"{flag}: must be in (0, {SRS_HIGHEST_HZ:g}] Hz (no drop's response reaches past "
                                f"1 MHz), got {value!r}")
    if not args.low < args.high:
        raise CrossvalError(f"--low {args.low:g} Hz must be below --high {args.high:g} Hz")
    cfc = check_cfc(args.cfc)
    scn = _load(args)
    with Progress(1, 0, True, f"srs {args.engine}", "run") as bar:  # (terminal only)
        outcome = engines.run_safely(args.engine, scn, _settings(args))
        bar.update()
    if not outcome.ok:
        print(f"error: engine {args.engine} failed: {outcome.error}", file=sys.stderr)
        return 1
    nyquist = 0.5 / float(outcome.result.time[1] - outcome.result.time[0])
    if args.high > nyquist:
        log(f"srs: --high {args.high:g} Hz is above the record's Nyquist frequency {nyquist:.4g} Hz; the "
            "spectrum stops there")
        args.high = max(min(args.high, nyquist), args.low)
    try:
        result = filter_history(outcome.result, cfc)
        spectrum = srs(result.time, shock_channel(result, args.channel),
                       srs_frequencies(args.low, args.high, 12), q=args.q)
    except ValueError as exc:
        raise CrossvalError(f"srs: {exc}") from None
    if args.json:
        output.emit("srs", {"scenario": scn.name, "engine": args.engine, "channel": args.channel, "q": args.q,
                            "filter": f"CFC {cfc}" if cfc else "none",
                            "frequencies_hz": spectrum.frequencies.tolist(), "maximax": spectrum.maximax.tolist(),
                            "pseudo_velocity": spectrum.pseudo_velocity.tolist(),
                            "accurate": spectrum.accurate.tolist()})
    else:
        scale = 1.0 / STANDARD_GRAVITY if args.units == "g" else 1.0
        print(f"{scn.name} on {args.engine}: maximax SRS of {args.channel}, Q = {args.q:g}, {filter_text(cfc)}")
        for f, a, ok in zip(spectrum.frequencies, spectrum.maximax, spectrum.accurate):
            print(f"  {f:10.2f} Hz  {a * scale:12.5g} {args.units}{'' if ok else '  (under-sampled)'}")
    return 0


def cmd_dbc(args) -> int:
    """``crossval dbc``: the damage boundary curve of a scenario's critical component, per engine, and (for a drop)
    its cushion check."""
    from .studies.dbc import cushion_check, damage_boundary

    names = [n for n in args.engines.split(",") if n]
    if not names:
        raise CrossvalError("--engines: name at least one engine, e.g. --engines fem,mujoco")
    settings = _engine_settings(args, names)
    durations = None
    if args.durations:
        try:
            durations = [float(v) for v in args.durations.split(",") if v.strip()]
        except ValueError:
            raise CrossvalError(f"--durations: expected comma-separated seconds, got {args.durations!r}") from None
        if len(durations) < 2 or any(not (math.isfinite(t) and t > 0) for t in durations):
            raise CrossvalError("--durations: at least 2 positive durations [s], e.g. --durations 0.001,0.003,0.01")
    if not 2 <= args.count <= 200:
        raise CrossvalError(f"--count: must be in [2, 200], got {args.count}")
    from .compare import with_requirement

    scn = with_requirement(_load(args), _require(args))
    for name in names:
        ok, why = engines.get(name).availability()
        if not ok:  # an engine that cannot run: exit 1, as every command (a name that is no engine: 2)
            print(f"error: engine {name} is not available: {one_line(why)}", file=sys.stderr)
            return 1
    boundaries, failed = [], False
    for name in names:
        boundary = damage_boundary(scn, name, settings.get(name), durations, args.count, progress=True)
        failed |= bool(boundary.failures)
        boundaries.append(boundary)
    check = None
    if not scn.excitation.prescribed:
        reference = names[0]
        outcome = engines.run_safely(reference, scn, settings.get(reference))
        if outcome.ok:
            check = cushion_check(scn, outcome.result, reference, settings.get(reference))
        else:
            failed = True
            log(f"dbc: the cushion check's drop failed on {reference}: {outcome.error}")
    if args.json:
        output.emit("dbc", {"scenario": scn.name, "boundaries": [b.to_json() for b in boundaries],
                            "cushion_check": check.to_json() if check else None})
    else:
        for b in boundaries:
            closed = b.closed_form
            print(f"{scn.name} on {b.engine} ({b.version}, {settings_text(b.settings)}): damage boundary, allowable "
                  f"{b.allowable / 1e6:g} MPa, {b.wall_time_s:.1f} s")
            print(f"  {'T [ms]':>9s} {'A_c [m/s^2]':>12s} {'A_c [g]':>8s} {'dv [m/s]':>9s} {'exact modes':>12s} "
                  f"{'diff':>8s}")
            for p, exact, diff in zip(b.points, closed["peaks"], b.deviations()):
                mark = f" > {100 * b.requirement:g} % required" if abs(diff) > b.requirement else ""
                text = p.failure or (f"{p.peak:12.2f} {p.peak / STANDARD_GRAVITY:8.2f} {p.velocity_change:9.4f} "
                                     f"{exact:12.2f} "
                                     + (f"{100 * diff:+7.2f}%{mark}" if math.isfinite(diff) else "       –"))
                print(f"  {1e3 * p.duration:9.4g} {text}")
            beyond = b.beyond_requirement()
            if beyond:
                print(f"  WARNING: {b.engine}'s critical peak is further from the exact modal boundary than the "
                      f"requirement ({100 * b.requirement:g} %) at T = "
                      + ", ".join(f"{1e3 * p.duration:.3g} ms ({100 * d:+.1f} %)" for p, d in beyond)
                      + ": do not read the boundary there from this engine at these settings")
            print(f"  critical acceleration {b.critical_acceleration:.2f} m/s^2 at the longest pulse (closed form, "
                  f"quasi-static: {closed['critical_acceleration']:.2f}); critical velocity change "
                  f"{b.critical_velocity_change:.4f} m/s at the shortest (first mode's impulse: "
                  f"{closed['critical_velocity_change_first_mode']:.4f})")
        if check:
            print(f"cushion check ({check.engine}): the drop's equivalent half-sine {check.pulse_peak:.1f} m/s^2, "
                  f"{1e3 * check.pulse_duration:.3g} ms, dv {check.velocity_change:.3f} m/s; critical peak there "
                  f"{check.critical_peak:.1f} m/s^2 (textbook margin {100 * check.textbook_margin:+.1f} %); the drop's "
                  f"own stress {check.direct_stress / 1e6:.1f} MPa (margin {100 * check.direct_margin:+.1f} %), the "
                  f"equivalent pulse's {check.equivalent_stress / 1e6:.1f} MPa: the methods "
                  f"{'agree' if check.agree else 'DISAGREE'}, textbook error {100 * check.textbook_error:+.1f} %"
                  + (f"; WARNING: {check.engine}'s critical peak there is {100 * check.boundary_deviation:+.1f} % "
                     f"from the exact modal one, beyond the requirement ({100 * check.requirement:g} %)"
                     if check.beyond_requirement else ""))
    return 1 if failed else 0


def _drift_json(drift) -> dict:
    return {"scenario": drift.scenario, "engine": drift.engine, "passed": drift.passed, "missing": drift.missing,
            "broken": drift.broken or None, "lines": drift.lines(),
            "channels": {c: {"passed": d.passed, "max_deviation": d.max_deviation, "at_time_s": d.at_time,
                             "allowed": d.allowed, "relative": d.relative} for c, d in drift.channels.items()},
            "version_changes": {k: list(v) for k, v in drift.version_changes.items()},
            "settings_changes": {k: list(v) for k, v in drift.settings_changes.items()}}


def cmd_baseline(args) -> int:
    """``baseline check`` (exit 1 on drift), ``baseline update`` (rewrite, say what moved), ``baseline noise``."""
    from . import baseline

    names = args.scenario or None
    for name in names or []:
        scenario_mod.scenario_path(name)  # an unknown scenario is a usage error before any run
    wanted = args.engines.split(",") if args.engines else None
    for name in wanted or []:
        engines.get(name)
    baseline.require_baseline_dir()  # before any run: where to compare with, or to write
    say = log if args.json else print  # with --json, stdout carries the document only
    if args.action == "noise":
        document = baseline.measure_noise(names, wanted, log=log)
        for label, why in document["not_measured"].items():
            say(f"{label}: not measured, {why}")
        for engine, channels in document["noise"].items():
            say(f"{engine:14s} " + "  ".join(f"{c} {v:.2e}" for c, v in channels.items()))
        say(f"wrote {baseline.noise_path()}")
        if args.json:
            output.emit("baseline", {"action": "noise", "noise": document["noise"],
                                     "not_measured": document["not_measured"], "path": str(baseline.noise_path())})
        return 0
    drifted = failed = 0
    replaced: set[str] = set()
    pairs: list[dict] = []
    from .exec.progress import Progress

    names, wanted = baseline.pairs(names, wanted)
    bar = Progress(len(names) * len(wanted), 0, True, f"baseline {args.action}", "run")  # closed below, or at exit
    for scenario_name, engine, outcome in baseline.runs(names, wanted):
        bar.update()
        if outcome.unsupported:
            continue  # the engine does not model this scenario: nothing to store or check
        if not outcome.ok:
            say(f"FAILED {scenario_name} {engine}: {outcome.error}")
            pairs.append({"scenario": scenario_name, "engine": engine, "passed": False, "error": outcome.error})
            failed += 1
            continue
        try:
            drift = baseline.check(outcome.result)
        except baseline.BaselineFileError as exc:  # check: refused (exit 2); update: what replaces it
            if args.action != "update":
                raise
            if str(exc) not in replaced:  # a broken noise.json is named once, not once per pair
                noise = exc.path == baseline.noise_path()
                say(f"warning: {exc}" if noise else f"replaced the broken {exc.path}: {exc.problem}")
                replaced.add(str(exc))
            baseline.write(outcome.result)
            pairs.append({"scenario": scenario_name, "engine": engine, "written": True, "replaced": exc.problem})
            continue
        pairs.append({**_drift_json(drift), **({"written": True} if args.action == "update" else {})})
        if args.action == "update":
            if not drift.passed:
                for line in drift.lines():
                    say(f"moved: {line}")
            baseline.write(outcome.result)
            continue
        for line in drift.lines():
            if not drift.passed or args.verbose:
                say(line)
        drifted += not drift.passed
    bar.close()
    if args.action == "update":
        say(f"baselines written to {baseline.baseline_dir()}")
        code = 1 if failed else 0
    else:
        say(f"baseline check: {drifted} drifted, {failed} failed to run")
        code = 1 if drifted or failed else 0
    if args.json:
        output.emit("baseline", {"action": args.action, "folder": str(baseline.baseline_dir()), "drifted": drifted,
                                 "failed": failed, "pairs": pairs})
    return code


def _converge_envelope(args) -> int:
    """``converge --envelope``: the ladder over the whole envelope set; the picks on the worst case."""
    from .studies.envelope import ENVELOPE, QUICK_ENVELOPE, envelope_study

    entries = QUICK_ENVELOPE if args.quick else ENVELOPE
    study = envelope_study(args.engine, "quick" if args.quick else "full", entries, log=log)
    print(f"{args.engine} ({study.version}): {study.ladder_name} ladder over {len(study.scenarios)} scenarios, "
          f"{study.wall_time_s:.1f} s; worst peak error over the set per setting:")
    for p in study.points:
        worst = p.worst
        text = (f"worst {100 * worst[0]:.4f} % ({worst[1]}, {worst[2]})" if p.ok
                else f"failed: {'; '.join(f'{k}: {v}' for k, v in p.failures.items())}")
        print(f"  {settings_text(p.settings):40s} cost {p.cost:10.3g}  {text}{'  default' if p.is_default else ''}")
    for threshold, p in study.recommendations.items():
        pick = f"{settings_text(p.settings)} (worst {100 * p.worst[0]:.4f} %, {p.worst[1]})" if p else "not reached"
        print(f"  cheapest for <= {100 * threshold:g} % on every scenario of the set: {pick}")
    return 0


def cmd_converge(args) -> int:
    from .compare import with_requirement
    from .studies.convergence import convergence_study

    require = _require(args)
    scn = with_requirement(_load(args), require)
    if args.reports:
        check_writable(args.reports, "--reports", kind="folder")
    engine = engines.get(args.engine)
    ok, reason = engine.availability()
    if not ok:
        print(f"error: engine {args.engine} is not available: {reason}", file=sys.stderr)
        return 1
    if args.envelope:
        if args.json:
            raise CrossvalError("--json: not with --envelope (its study is on the report's studies page); drop one")
        return _converge_envelope(args)
    log(f"converge {scn.name} on {args.engine} ({'quick' if args.quick else 'full'} ladder) against the converged "
        f"{engines.reference_for(args.engine)} ...")
    study = convergence_study(scn, args.engine, "quick" if args.quick else "full", log=log, progress=True)
    if args.json:
        output.emit("converge", study.to_dict())
    else:
        _print_convergence(scn, study)
    if args.reports:
        from .io import atomic_write_text
        from .report.studies_page import convergence_markdown, pareto_figure

        folder = Path(args.reports)
        figure = pareto_figure([study], folder / "figures" / f"converge_{scn.name}_{args.engine}.png")
        page = folder / f"converge_{scn.name}_{args.engine}.md"
        atomic_write_text(page, f"# Convergence of `{args.engine}` on `{scn.name}`\n"
                          + convergence_markdown(study, f"figures/{figure.name}"))
        (log if args.json else print)(f"wrote {page} and {figure}")
    return 0


def _print_convergence(scn, study) -> None:
    print(f"{scn.name}: {study.engine} ({study.version}) vs {study.reference_engine} "
          f"{settings_text(study.reference_settings)} ({study.reference_wall_s:.2f} s); {study.ladder_name} ladder, "
          f"{study.wall_time_s:.1f} s")
    keys = list(dict.fromkeys(k for p in study.points for k in p.settings))
    requirement = ", ".join(f"{c} {t.text(CHANNELS[c][0])}" for c, t in study.requirement.items())
    print(f"  requirement: {requirement} ({next(iter(study.requirement.values())).reason})")
    print("  " + "".join(f"{k:>12s}" for k in keys) + f"{'wall [s]':>10s}"
          + "".join(f"{c + ' err':>18s}" for c in COMPARED) + f"{'1-ISO R':>10s}  verdict")
    for p in study.points:
        cells = "".join(f"{p.settings.get(k, ''):>12.4g}" if isinstance(p.settings.get(k), float)
                        else f"{str(p.settings.get(k, '')):>12s}" for k in keys)
        if not p.ok:
            print(f"  {cells}  failed: {p.failure}")
            continue
        mark = "  default" if p.is_default else ""
        verdict = "pass" if p.meets_requirement else ",".join(sorted({v for v in p.verdicts.values() if v != "pass"}))
        print(f"  {cells}{p.wall_time_s:10.4f}" + "".join(f"{100 * p.errors[c]:16.5f} %" for c in COMPARED)
              + f"{p.max_iso_shortfall:10.2e}  {verdict}{mark}")
    for o in study.orders:
        print(f"  order in {o.setting} ({settings_text(o.held)}), {o.channel}: {o.order:.2f} ({o.count} points"
              + (", no trend: error range < 2x)" if o.saturated else ")"))
    for threshold, p in study.recommendations.items():
        text = f"{settings_text(p.settings)} ({p.wall_time_s:.4f} s per drop)" if p else "not reached on this ladder"
        print(f"  cheapest for <= {100 * threshold:g} % on all three peaks: {text}")
    best = study.cheapest_meeting_requirement
    print(f"  cheapest meeting the requirement ({requirement}): "
          + (f"{settings_text(best.settings)} ({best.wall_time_s:.4f} s per drop)" if best
             else "not met on this ladder"))


def cmd_scales(args) -> int:
    """``scales``: every engine at its defaults on the paper's drop rescaled in stiffness, length and mass."""
    from .studies.scales import CASES, scale_study, select_cases, table_text

    names = None
    if args.engines:
        names = [n.strip() for n in args.engines.split(",") if n.strip()]
        if not names:
            raise CrossvalError("--engines: expected comma-separated engine names, e.g. --engines fem,exudyn")
        for name in names:
            engines.get(name)  # an unknown engine is a usage error (one line, exit 2)
    cases = select_cases(args.cases) if args.cases else list(CASES)
    study = scale_study(names, cases, log=log if not args.json else None, progress=not args.no_progress)
    if args.json:
        output.emit("scales", study.to_dict())
    else:
        print(table_text(study))
    return 1 if args.strict and not study.acceptable else 0


def cmd_new(args) -> int:
    """``crossval new NAME [--like SCENARIO]``: a commented scenario file with every key, ready to edit."""
    from .io import atomic_write_text
    from .scenario_keys import template

    path = Path(args.name if args.name.endswith(".toml") else f"{args.name}.toml")
    if not scenario_mod.NAME_PATTERN.fullmatch(path.stem):  # the loader names the scenario after the file
        raise CrossvalError(f"new: {args.name!r} is not a scenario name (letters, digits, _ and -); choose another")
    if path.exists():
        raise CrossvalError(f"new: {path} exists; choose another name or remove it first")
    like = scenario_mod.load(args.like)
    check_writable(path, "new")
    atomic_write_text(path, template(like, path.stem))
    print(f"wrote {path} (every key, from {like.name}); edit it, then: python -m crossval check {path}")
    return 0


def cmd_check(args) -> int:
    """``crossval check SCENARIO``: the file validated, and what a user should sanity-check, without a run."""
    from .reference.limits import check_representable, estimates
    from .validity import outside_validated

    scn = _load(args)
    check_representable(scn)
    unused = scenario_mod.unused_keys(scn)
    for note in unused:
        log(f"warning: {note}")
    numbers = estimates(scn)
    support = {}
    for name in engines.names():
        engine = engines.get(name)
        ok, why = engine.supports(scn)
        outside = [f"{key} {value:.4g} outside [{low:.4g}, {high:.4g}]"
                   for key, value, low, high in outside_validated(engine, scn)]
        support[name] = {"models_it": ok, "reason": why, "defaults_validated": not outside, "outside": outside}
    margin = 1 - numbers["quasi_static_stress_pa"] / scn.beam.allowable_stress
    if args.json:
        output.emit("check", {"scenario": scn.name, "source": scn.source, "valid": True, "unused_keys": unused,
                              "estimates": numbers,
                              "allowable_pa": scn.beam.allowable_stress, "quasi_static_margin": margin,
                              "engines": support})
        return 0
    g = STANDARD_GRAVITY
    f_main = numbers["main_body_frequency_hz"]
    pulse = scn.excitation.prescribed  # then the cushion and the drop height are not used: the pulse's own figures
    lines = [
        ("first beam frequency", f"{numbers['first_beam_frequency_hz']:.4g} Hz"),
        ("pulse frequency 1 / (2 T)" if pulse else "main-body frequency",
         f"{f_main:.4g} Hz" if f_main == f_main else "– (a measured curve: it changes along the stroke)"),
        ("velocity change" if pulse else "impact velocity", f"{numbers['impact_velocity_m_s']:.4g} m/s"),
        ("table travel in the pulse" if pulse else "cushion compression",
         f"{1e3 * numbers['compression_m']:.4g} mm" if numbers["compression_m"] < float("inf")
         else "beyond the curve's end: the drop's energy is more than the curve stores (the run will fail there)"),
        ("pulse peak" if pulse else "peak deceleration",
         f"{numbers['peak_deceleration_m_s2']:.4g} m/s^2 ({numbers['peak_deceleration_m_s2'] / g:.3g} g)"),
        ("static tip deflection (1 g)", f"{1e3 * numbers['static_deflection_m']:.4g} mm"),
        ("quasi-static root stress", f"{numbers['quasi_static_stress_pa'] / 1e6:.4g} MPa against the allowable "
                                     f"{scn.beam.allowable_stress / 1e6:.4g} MPa (margin {100 * margin:+.0f} %): the "
                                     "order of the answer; a short impact can amplify it up to ~2x"),
        ("slenderness L/c", f"{numbers['slenderness']:.4g} (a beam for L/c >= 10)"),
        ("frequency ratio f1 / f_pulse" if pulse else "frequency ratio f1 / f_main",
         f"{numbers['frequency_ratio']:.4g}" if numbers["frequency_ratio"] == numbers["frequency_ratio"] else "–"),
    ]
    print(f"{scn.name} ({scn.source or 'overrides'}): valid; closed-form estimates, no engine run:")
    for label, text in lines:
        print(f"  {label:28s} {text}")
    models = [n for n, v in support.items() if v["models_it"]]
    print(f"  engines that model it: {', '.join(models)}")
    for name, v in support.items():
        if not v["models_it"]:
            print(f"  {name} does not: {v['reason']}")
    outside = {n: v["outside"] for n, v in support.items() if v["models_it"] and v["outside"]}
    if outside:
        print("  outside the envelope where their defaults were shown to converge (run `crossval converge` first): "
              + "; ".join(f"{n} ({', '.join(o)})" for n, o in outside.items()))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="python -m crossval", description=__doc__,
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"crossval {__version__}",
                        help="print crossval's version and exit")
    _global_options(parser)
    common = argparse.ArgumentParser(add_help=False)
    _global_options(common, after=True)
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser, metavar="COMMAND")

    class _Commands:  # every command: its help as its description, the global options, defaults shown
        @staticmethod
        def add_parser(name, help):
            return commands.add_parser(name, help=help, description=help, parents=[common], formatter_class=_Help)

    sub = _Commands()

    def json_arg(p, what="the result"):
        p.add_argument("--json", action="store_true",
                       help=f"print {what} as one JSON document (the header of every command: schema, command, "
                            "crossval, units)")

    def scenario_args(p, optional=False):
        if optional:
            p.add_argument("scenario", nargs="?", default="hao_chen_2015", help="scenario name or a TOML path")
        else:
            p.add_argument("scenario", help="scenario name (see list) or a TOML path")
        p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a scenario key; repeatable")

    p = sub.add_parser("list", help="scenarios and engines")
    p.add_argument("--settings", action="store_true", help="also each engine's settings, defaults and meaning")
    json_arg(p, "the scenarios and the engines (with their settings)")
    p.set_defaults(func=cmd_list)

    p = sub.add_parser("run", help="run one scenario on one engine")
    scenario_args(p)
    p.add_argument("--engine", default="fem", help="the engine (see list)")
    p.add_argument("--opt", action="append", metavar="KEY=VALUE", help="engine setting, e.g. n_elements=20")
    json_arg(p, "the peaks, settings, versions, uncertainty and warnings")
    p.add_argument("--csv", metavar="FILE", help="write the time history as CSV")
    p.add_argument("--no-uncertainty", action="store_true",
                   help="reference engines and chain-exact: skip the numerical uncertainty (two more runs: coarser "
                        "for a reference, tighter tolerances for chain-exact)")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("modes", help="natural frequencies of the critical component")
    scenario_args(p)
    p.add_argument("--engine", default="fem", help="the engine (see list)")
    p.add_argument("--opt", action="append", metavar="KEY=VALUE", help="engine setting, e.g. n_elements=20")
    p.add_argument("--count", type=int, default=5, help="how many bending modes")
    json_arg(p, "the frequencies")
    p.set_defaults(func=cmd_modes)

    p = sub.add_parser("compare", help="compare engines on one scenario")
    scenario_args(p)
    p.add_argument("--engines", default="ifdm,mujoco,exudyn",
                   help="comma-separated; each is judged against the reference of its kinematics (run too)")
    p.add_argument("--opt", action="append", metavar="ENGINE.KEY=VALUE", help="engine setting, e.g. mujoco.links=14")
    p.add_argument("--cfc", type=int, default=None, help=CFC_HELP)
    p.add_argument("--require", action="append", metavar="[CHANNEL=]PERCENT%", help=REQUIRE_HELP)
    json_arg(p, "the comparisons")
    p.set_defaults(func=cmd_compare)

    p = sub.add_parser("all", help="run every scenario on every engine and write reports/")
    p.add_argument("--reports", default="reports", help="output folder")
    p.add_argument("--scenario", action="append", help="restrict to these scenarios")
    p.add_argument("--engines", default=None, help="comma-separated subset of engines")
    p.add_argument("--strict", action="store_true", help="exit 1 when a verdict at the requirement fails")
    p.add_argument("--require", action="append", metavar="[CHANNEL=]PERCENT%", help=REQUIRE_HELP)
    p.add_argument("--quick", action="store_true", help="skip the long studies")
    p.add_argument("--workers", type=int, default=None, help="processes for the scenarios (default: cores, <= 4)")
    p.add_argument("--cfc", type=int, default=None, help=CFC_HELP)
    p.add_argument("--check", action="store_true",
                   help="write nothing: exit 1 if the committed reports' results.json differs from a fresh run")
    p.set_defaults(func=cmd_all)

    p = sub.add_parser("bench", help="wall time per drop for each engine")
    p.add_argument("scenario", nargs="?", default="hao_chen_2015", help="scenario name or a TOML path")
    p.add_argument("--engines", default=None, help="comma-separated subset of engines (default: every available one)")
    p.add_argument("--repeats", type=int, default=5, help="runs per engine (the fastest is kept)")
    p.add_argument("--sweep", action="store_true", help="cases per second of a sweep with 1 and 2 workers")
    p.add_argument("--cases", type=int, default=200, help="sweep size for --sweep")
    p.add_argument("--batch", action="store_true", help="drops per second of the batched fem against single runs")
    p.add_argument("--members", type=int, default=2048, help="batch size for --batch")
    p.add_argument("--rollout", action="store_true",
                   help="drops per second of batched mujoco-native (mujoco.rollout, 1 and 2 threads) against single runs")
    p.add_argument("--rollout-members", type=int, default=16, help="batch size of the rollout lines (--batch, --rollout)")
    p.add_argument("--reliability", action="store_true", help="wall time of a reliability study on 1 and 2 workers")
    p.add_argument("--samples", type=int, default=100_000, help="samples for --reliability")
    p.set_defaults(func=cmd_bench)

    p = sub.add_parser("reliability", help="P(peak root stress > allowable) under the scenario's [uncertain] inputs")
    scenario_args(p)
    p.add_argument("--samples", type=int, default=10_000, help="Monte Carlo (or importance) samples")
    p.add_argument("--uncertain", default=None, metavar="FILE.toml",
                   help="TOML file with the [uncertain] table (default: the scenario's own)")
    p.add_argument("--engine", default="fem", help="the engine (see list)")
    p.add_argument("--opt", action="append", metavar="KEY=VALUE", help="engine setting, e.g. --opt n_elements=8")
    p.add_argument("--method", choices=("auto", "monte-carlo", "importance"), default="auto",
                   help="auto: Monte Carlo, importance sampling at the design point when it sees too few failures")
    p.add_argument("--seed", type=int, default=0, help="the random seed (the same seed gives the same samples)")
    p.add_argument("--workers", type=int, default=1, help="processes")
    p.add_argument("--store", default=None, metavar="FILE.jsonl", help="samples store; a rerun resumes from it")
    json_arg(p, "the estimate, its intervals and the inputs' importance")
    p.add_argument("--json-file", default=None, metavar="FILE.json", help="write that JSON document to this file")
    p.add_argument("--no-batch", action="store_true", help="fem drops one by one (the same results, slower)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=cmd_reliability)

    p = sub.add_parser("sweep", help="one engine over a grid of scenario overrides, in parallel")
    scenario_args(p)
    p.add_argument("--engine", default="fem", help="the engine (see list)")
    p.add_argument("--grid", action="append", required=True, metavar="KEY=START:STOP:COUNT|KEY=V1,V2",
                   help="one axis of the grid: COUNT values from START to STOP, or the values listed; repeatable")
    p.add_argument("--opt", action="append", metavar="KEY=VALUE", help="engine setting, e.g. n_elements=8")
    p.add_argument("--executor", choices=("local", "dask"), default="local",
                   help="local: a process pool here; dask: a dask.distributed cluster")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS", help="dask.distributed scheduler address")
    p.add_argument("--workers", type=int, default=None, help="processes (default: one per core)")
    p.add_argument("--store", default=None, metavar="FILE.jsonl", help="results store; a rerun resumes from it")
    p.add_argument("--csv", default=None, metavar="FILE", help="write one line per case as CSV")
    json_arg(p, "every case's peaks")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.add_argument("--no-batch", action="store_true", help="fem cases one a task (the same records, slower)")
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("srs", help="shock response spectrum of one engine's drop")
    scenario_args(p)
    p.add_argument("--engine", default="fem", help="the engine (see list)")
    p.add_argument("--opt", action="append", metavar="KEY=VALUE", help="engine setting, e.g. n_elements=20")
    p.add_argument("--channel", default="main_acc", help="main_acc (the product) or tip_abs_acc (the component)")
    p.add_argument("--q", type=float, default=10.0, help="amplification Q = 1 / (2 zeta)")
    p.add_argument("--low", type=float, default=10.0, help="lowest natural frequency [Hz]")
    p.add_argument("--high", type=float, default=10_000.0, help="highest natural frequency [Hz]")
    p.add_argument("--units", choices=("m/s^2", "g"), default="m/s^2",
                   help="the text's unit of acceleration (--json is SI, m/s^2); g = 9.80665 m/s^2")
    p.add_argument("--cfc", type=int, default=None, help=CFC_HELP)
    json_arg(p, "the spectrum")
    p.set_defaults(func=cmd_srs)

    p = sub.add_parser("dbc", help="damage boundary curve (half-sine pulses) per engine, and the cushion check")
    scenario_args(p)
    p.add_argument("--engines", default="fem", help="comma-separated, e.g. fem,mujoco,exudyn (first: cushion check)")
    p.add_argument("--opt", action="append", metavar="ENGINE.KEY=VALUE", help="engine setting, e.g. mujoco.links=8")
    p.add_argument("--count", type=int, default=10, help="pulse durations, log-spaced over T1 / 20 .. 10 T1")
    p.add_argument("--durations", default=None, metavar="T1,T2,...", help="pulse durations [s] instead of --count")
    p.add_argument("--require", action="append", metavar="root_stress=PERCENT%",
                   help="accuracy requirement on the root stress: a critical peak further than this from the exact "
                        "modal boundary is marked (default: the scenario's [acceptance], else 1%%)")
    json_arg(p, "the boundaries and the cushion check")
    p.set_defaults(func=cmd_dbc)

    p = sub.add_parser("baseline", help="stored regression baselines: check (exit 1 on drift), update, noise")
    p.add_argument("action", choices=("check", "update", "noise"),
                   help="check: fresh runs against the stored baselines; update: rewrite them; noise: measure the "
                        "noise floor across BLAS kernels")
    p.add_argument("scenario", nargs="*", help="scenario names (default: every shipped one)")
    p.add_argument("--engines", default=None, help="comma-separated (default: every available engine)")
    p.add_argument("--verbose", action="store_true", help="check: also list the channels that pass")
    json_arg(p, "every pair's drift (or the noise floor)")
    p.set_defaults(func=cmd_baseline)

    p = sub.add_parser("converge", help="refinement study of one engine against the converged reference of its kinematics")
    scenario_args(p)
    p.add_argument("--engine", default="fem", help="the engine (see list)")
    p.add_argument("--reports", default=None, help="also write the study page here")
    p.add_argument("--quick", action="store_true", help="the engine's short ladder")
    p.add_argument("--envelope", action="store_true",
                   help="the ladder over the envelope of the shipped scenarios; picks on the worst case")
    p.add_argument("--require", action="append", metavar="[CHANNEL=]PERCENT%", help=REQUIRE_HELP)
    json_arg(p, "the study")
    p.set_defaults(func=cmd_converge)

    p = sub.add_parser("cache", help="the result cache: where it is and its size (info), or empty it (clear)")
    p.add_argument("action", choices=("info", "clear"), help="info: folder, entries, size; clear: remove them all")
    p.set_defaults(func=cmd_cache)

    p = sub.add_parser("scales", help="every engine at its defaults on the paper's drop rescaled 0.01x and 100x in "
                                      "stiffness, length and mass (issue 12)")
    p.add_argument("--engines", default=None, help="comma-separated (default: every available engine)")
    p.add_argument("--cases", default=None,
                   help="comma-separated case labels or families (paper, stiffness, length, mass, 'beam E x100'); "
                        "default: all")
    json_arg(p, "the study")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.add_argument("--strict", action="store_true",
                   help="exit 1 unless every engine passes or refuses in one line on every similar case (on the "
                        "beam alone 100x stiffer: or fails flagged outside its validated envelope)")
    p.set_defaults(func=cmd_scales)

    p = sub.add_parser("new", help="write a scenario file with every key, its unit and default, ready to edit")
    p.add_argument("name", help="the new scenario's name (NAME.toml is written here) or a path ending in .toml")
    p.add_argument("--like", default="hao_chen_2015", help="the scenario whose values it starts from")
    p.set_defaults(func=cmd_new)

    p = sub.add_parser("check", help="validate a scenario file and print what to sanity-check, without a run")
    scenario_args(p)
    json_arg(p, "the estimates and which engines model it")
    p.set_defaults(func=cmd_check)
    return parser


def _quiet_exit_streams() -> None:
    """After a closed pipe (``... | head``): point stdout/stderr at /dev/null so the exit flush cannot fail."""
    for stream in (sys.stdout, sys.stderr):
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, stream.fileno())
            os.close(devnull)
        except (OSError, ValueError, AttributeError):  # not a real file (captured in tests)
            pass


def _interrupt(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


#: signals handled like Ctrl-C: SIGTERM (kill, systemd, docker stop) and SIGHUP (the terminal or ssh session
#: closed): sweeps finish their running cases into the store, temporary files are removed, pools shut down
_INTERRUPTS = tuple(getattr(signal, name) for name in ("SIGTERM", "SIGHUP") if hasattr(signal, name))

#: a write of the output failing with one of these: the machine's fault, not the input's (exit 1)
_WRITE_ERRNOS = {errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EIO, errno.EROFS, errno.EBADF}


def _error(text) -> None:
    """One line on stderr, if there is a stderr to write to (never on stdout instead)."""
    stream = sys.stderr
    if stream is None:
        return
    try:
        print(f"error: {one_line(text)}", file=stream, flush=True)
    except (OSError, ValueError):  # stderr closed or full too: nothing else can be said
        pass


def _fd_open(fd: int) -> bool:
    try:
        os.fstat(fd)
    except OSError:
        return False
    return True


def _plug_closed_streams() -> bool:
    """Point a closed fd 1 or 2 (``>&-``, ``2>&-``) at /dev/null, so that no file opened later (a store, a
    report) takes that number and receives what is printed, by us or by a worker; a closed stderr becomes a
    quiet one. True when stdout was closed (its results would be lost: :func:`main` refuses)."""
    closed_out = sys.stdout is None and not _fd_open(1)
    for fd, name in ((1, "stdout"), (2, "stderr")):
        if getattr(sys, name) is None and not _fd_open(fd):
            try:
                devnull = os.open(os.devnull, os.O_WRONLY)
                if devnull != fd:
                    os.dup2(devnull, fd)
                    os.close(devnull)
            except OSError:
                continue
    if sys.stderr is None:
        try:
            sys.stderr = open(os.devnull, "w")
        except OSError:
            pass
    return closed_out


def _stdout_problem() -> str | None:
    """Why stdout cannot take the results, known before anything runs: /dev/full (every write fails)."""
    try:
        info = os.fstat(sys.stdout.fileno())
        full = os.stat("/dev/full")
    except (OSError, ValueError, AttributeError):  # no real file (captured in tests), or no /dev/full here
        return None
    if stat.S_ISCHR(info.st_mode) and info.st_rdev == full.st_rdev:
        return ("stdout is /dev/full, where every write fails (no space left on device); redirect it to a file or "
                "/dev/null")
    return None


def main(argv: list[str] | None = None) -> int:
    stdout_closed = _plug_closed_streams()
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # usage error (one line, exit 2) or --help (exit 0)
        return exc.code if isinstance(exc.code, int) else 2
    if stdout_closed:  # refused before anything runs: the results would go nowhere
        _error("stdout is closed (>&-): the results are printed there; redirect it to a file or to /dev/null")
        return 2
    problem = _stdout_problem()
    if problem:
        _error(problem)
        return 2
    # SIGTERM and SIGHUP are handled like Ctrl-C (see _INTERRUPTS); exit 130
    handled = _INTERRUPTS if threading.current_thread() is threading.main_thread() else ()
    previous = {sig: signal.signal(sig, _interrupt) for sig in handled}
    _merge_global_options(args)
    from .engines.base import LIMITS, set_limits

    limits = dict(LIMITS)  # this command's limits end with it (main called again in one process starts afresh)
    cache_setting = os.environ.get(cache.ENV)  # and so does its use of the result cache
    os.environ[cache.ENV] = _cache_use(args, cache_setting)
    try:
        scenario_mod.set_user_dirs(args.models)
        set_limits(args.max_steps, None if args.max_memory is None else args.max_memory * 2**30)
        code = args.func(args)
        sys.stdout.flush()  # a closed pipe or a full disk shows here, not in the interpreter's exit flush
        return code
    except ScenarioErrors as exc:  # every mistake of a scenario file, one line each
        for problem in exc.problems:
            _error(problem)
        return 2
    except CrossvalError as exc:
        _error(exc)
        return 2
    except OutputFailure as exc:  # a write failed during the run; the message says what was kept
        _error(exc)
        return 1
    except BrokenPipeError:  # the reader went away (| head): nothing more to say to it, quietly (as head expects)
        _quiet_exit_streams()
        return 1
    except OSError as exc:
        if exc.errno not in _WRITE_ERRNOS:
            raise
        # the results computed could not be written to stdout (a full disk, a quota, a file size limit): exit 1,
        # as for any output that failed during the run (crossval.io.OutputFailure); the input was fine
        where = exc.filename or "stdout"
        _error(f"cannot write the output to {where} ({exc.strerror or exc}); it is incomplete: free some space "
               "or choose another place, then run again")
        _quiet_stdout()
        return 1
    except KeyboardInterrupt:
        try:
            print("interrupted", file=sys.stderr)
        except OSError:
            pass
        return 130
    finally:
        LIMITS.update(limits)
        if cache_setting is None:
            os.environ.pop(cache.ENV, None)
        else:
            os.environ[cache.ENV] = cache_setting
        for sig, handler in previous.items():
            if handler is not None:  # None: a handler set outside Python, left alone
                signal.signal(sig, handler)


def _cache_use(args, setting: str | None) -> str:
    """The result cache of this command (``crossval.cache``): off with ``--no-cache``, for the commands that check
    or time what the code computes (``all --check``, ``baseline``, ``bench``), and where the environment says off;
    else the environment's folder, or the user's cache folder."""
    fresh = args.func in (cmd_baseline, cmd_bench) or (args.func is cmd_all and args.check)
    if args.no_cache or fresh:
        return "off"
    return setting if setting is not None else "auto"


def cmd_cache(args) -> int:
    """``crossval cache info|clear``: where the result cache is, its size; or empty it."""
    where = cache.folder()
    if where is None:
        why = ("off (--no-cache, or CROSSVAL_RESULT_CACHE=off)" if os.environ.get(cache.ENV) in ("off", "", "0")
               else "none: no folder this user owns that no one else can write; every run is computed afresh")
        print(f"result cache: {why}")
        return 0
    if args.action == "clear":
        count, size = cache.clear()
        print(f"result cache {where}: removed {count} entries ({size / 2**20:.1f} MiB)")
        return 0
    entries = list(where.glob("*.npz"))
    size = sum(p.stat().st_size for p in entries if p.exists())
    print(f"result cache {where}: {len(entries)} entries, {size / 2**20:.1f} MiB (at most "
          f"{cache.MAX_BYTES / 2**30:g} GiB: the entries used longest ago go first)")
    return 0


def _quiet_stdout() -> None:
    """After a failed write to stdout: what is still buffered goes to /dev/null, so the exit flush cannot fail."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):
        pass
