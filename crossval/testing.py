"""Helpers for the tests of an engine package: :func:`check_engine` checks an engine class against the protocol.

A third-party engine's own test suite calls it on its class (registered or not)::

    from crossval.testing import check_engine
    from my_package.my_module import MyEngine

    def test_my_engine_meets_the_protocol():
        check_engine(MyEngine)

It instantiates the class, checks what the engine declares (``crossval.engines.base``), asks ``supports()`` on the
paper's scenario ``hao_chen_2015`` and runs it there once at the defaults, then checks the result and its
provenance and, with ``reference=True`` (default), that its peaks are within the engine's own ``TOLERANCES`` of
the reference solver of its kinematics (one more run: ``fem`` takes ~0.1 s, ``fem-nl`` ~1 s). Every violated rule
is one line of the AssertionError it raises.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from . import engines, scenario as scenario_mod
from .engines.base import KINEMATICS, MIN_SAMPLES, Capabilities, Engine, Setting
from .metrics import Tolerance
from .result import CHANNELS, COMPARED, TimeHistory

#: the scenario every engine must model and is run on: the paper's baseline drop
PAPER_SCENARIO = "hao_chen_2015"


def check_engine(engine_class: type, reference: bool = True) -> TimeHistory | None:
    """Check ``engine_class`` against the engine protocol; AssertionError naming every rule it breaks.

    Declarations: ``name``, ``description``; ``SETTINGS`` of :class:`~crossval.engines.base.Setting` with a
    meaning and a default of its own type that resolves; ``LADDERS`` ``"quick"`` and ``"full"`` (lists of known
    settings that resolve); ``TOLERANCES`` with a reason per compared channel it provides; ``CAPABILITIES`` a
    :class:`~crossval.engines.base.Capabilities`.  Behaviour on ``hao_chen_2015``: ``supports()`` is ``(True, "")``;
    one run at the defaults returns a :class:`~crossval.result.TimeHistory` with exactly the declared channels,
    finite, on an increasing time base that spans the window, in crossval's units, with its provenance (engine
    and scenario name, versions, the resolved settings, a wall time); with ``reference``, its peaks within its
    claimed accuracy of the reference of its kinematics.  Returns the run (None if it did not run).
    """
    label = getattr(engine_class, "__name__", repr(engine_class))
    problems: list[str] = []

    def fail(rule: str, detail: str) -> None:
        problems.append(f"{rule}: {detail}")

    def done() -> None:
        if problems:
            raise AssertionError(f"engine class {label} breaks {len(problems)} rule(s) of the engine protocol:\n"
                                 + "\n".join(f"  - {p}" for p in problems))

    if not (isinstance(engine_class, type) and issubclass(engine_class, Engine)):
        fail("class", f"{label} is not a subclass of crossval.engines.base.Engine")
        done()
    try:
        engine = engine_class()
    except Exception as exc:  # noqa: BLE001 - reported as the broken rule
        fail("instantiate", f"{label}() raised {type(exc).__name__}: {exc}")
        done()
    name = engine.name
    if not (isinstance(name, str) and name and name == name.strip() and " " not in name):
        fail("name", f"must be a non-empty string without spaces (the registry's key), got {name!r}")
    if not (isinstance(engine.description, str) and engine.description.strip()):
        fail("description", f"must be a non-empty one-line string, got {engine.description!r}")
    caps = engine.CAPABILITIES
    if not isinstance(caps, Capabilities):
        fail("CAPABILITIES", f"must be a crossval.engines.base.Capabilities, got {type(caps).__name__}")
        done()  # everything below reads it
    if caps.kinematics not in KINEMATICS:
        fail("CAPABILITIES", f"kinematics must be one of {KINEMATICS}, got {caps.kinematics!r}")
    _check_settings(engine, fail)
    _check_tolerances(engine, caps, fail)
    ok, why = engine.availability()
    if not ok:
        fail("availability", f"{name} cannot run here: {why}")
        done()
    scn = scenario_mod.load(PAPER_SCENARIO)
    _check_ladders(engine, scn, fail)
    answer = engine.supports(scn)
    if not (isinstance(answer, tuple) and len(answer) == 2 and isinstance(answer[0], bool)
            and isinstance(answer[1], str)):
        fail("supports", f"supports(scenario) must return (bool, str), got {answer!r}")
    elif answer != (True, ""):
        fail("supports", f"every engine must model the paper's scenario {PAPER_SCENARIO}; supports() says "
                         f"{answer!r}")
    done()  # a run of a mis-declared engine would only repeat these
    try:
        result = engine.run(scn)
    except Exception as exc:  # noqa: BLE001 - reported as the broken rule
        fail("run", f"run({PAPER_SCENARIO}) at the defaults raised {type(exc).__name__}: {exc}")
        done()
    if not isinstance(result, TimeHistory):
        fail("run", f"run() must return a crossval.result.TimeHistory, got {type(result).__name__}")
        done()
    _check_result(engine, caps, scn, result, fail)
    if reference and not caps.reference and not problems:
        _check_against_reference(engine, caps, scn, result, fail)
    done()
    return result


def _check_settings(engine: Engine, fail) -> None:
    settings = engine.SETTINGS
    if not isinstance(settings, Mapping) or not settings:
        fail("SETTINGS", f"must be a non-empty mapping of name -> Setting, got {settings!r}")
        return
    for key, setting in settings.items():
        where = f"{engine.name}.{key}"
        if not isinstance(setting, Setting):
            fail("SETTINGS", f"{where} must be a crossval.engines.base.Setting, got {type(setting).__name__}")
            continue
        if not (isinstance(setting.meaning, str) and setting.meaning.strip()):
            fail("SETTINGS", f"{where} needs a one-line meaning")
        try:
            coerced = setting.coerce(where, setting.default)
        except Exception as exc:  # noqa: BLE001 - reported as the broken rule
            fail("SETTINGS", f"{where}: its default {setting.default!r} is not a valid value: {exc}")
            continue
        if coerced != setting.default:
            fail("SETTINGS", f"{where}: its default {setting.default!r} resolves to {coerced!r}")


def _check_ladders(engine: Engine, scn, fail) -> None:
    ladders = engine.LADDERS
    if not isinstance(ladders, Mapping):
        fail("LADDERS", f"must be a mapping with 'quick' and 'full' lists, got {ladders!r}")
        return
    missing = [k for k in ("quick", "full") if k not in ladders]
    if missing:
        fail("LADDERS", f"needs the refinement ladders 'quick' and 'full' (coarse to fine); missing {missing}")
    try:
        engine.resolve_settings(scn)
    except Exception as exc:  # noqa: BLE001 - reported as the broken rule
        fail("SETTINGS", f"the defaults do not resolve on {scn.name}: {type(exc).__name__}: {exc}")
    for kind in ("quick", "full"):
        rungs = ladders.get(kind)
        if rungs is None:
            continue
        if not isinstance(rungs, (list, tuple)) or not rungs:
            fail("LADDERS", f"{kind!r} must be a non-empty list of settings overrides, got {rungs!r}")
            continue
        for i, rung in enumerate(rungs):
            if not isinstance(rung, Mapping):
                fail("LADDERS", f"{kind}[{i}] must be a mapping of settings, got {rung!r}")
                continue
            try:
                engine.resolve_settings(scn, rung)
            except Exception as exc:  # noqa: BLE001 - reported as the broken rule
                fail("LADDERS", f"{kind}[{i}] = {dict(rung)} does not resolve on {scn.name}: {exc}")


def _check_tolerances(engine: Engine, caps: Capabilities, fail) -> None:
    tolerances = engine.TOLERANCES
    if not isinstance(tolerances, Mapping):
        fail("TOLERANCES", f"must be a mapping of channel -> Tolerance, got {tolerances!r}")
        return
    unknown = sorted(set(tolerances) - set(CHANNELS))
    if unknown:
        fail("TOLERANCES", f"unknown channels {unknown}; known: {', '.join(CHANNELS)}")
    for channel, tolerance in tolerances.items():
        if not isinstance(tolerance, Tolerance):
            fail("TOLERANCES", f"{channel} must be a crossval.metrics.Tolerance, got {type(tolerance).__name__}")
        elif not tolerance.reason.strip():
            fail("TOLERANCES", f"{channel}: the reason for its number is missing")
    if caps.reference:
        return
    undeclared = [c for c in COMPARED if c in caps.channels and c not in tolerances]
    if undeclared:
        fail("TOLERANCES", f"no claimed accuracy for the compared channel(s) {undeclared} it provides "
                           "(Tolerance(rel, abs_frac, reason) each)")


def _check_result(engine: Engine, caps: Capabilities, scn, result: TimeHistory, fail) -> None:
    declared, provided = set(caps.channels), set(result.channels)
    if provided != declared:
        fail("channels", f"the run provides {sorted(provided)}, CAPABILITIES.channels declares {sorted(declared)}")
    if not result.is_finite():
        bad = [c for c, v in result.channels.items() if not np.all(np.isfinite(v))]
        fail("finite", f"the result holds NaN or inf (time: {not np.all(np.isfinite(result.time))}; channels: "
                       f"{bad})")
    time = np.asarray(result.time, dtype=float)
    duration = scn.drop.duration
    if time.ndim != 1 or time.size < MIN_SAMPLES:
        fail("time", f"needs a 1-D time base of at least {MIN_SAMPLES} samples, got shape {time.shape}")
    elif np.all(np.isfinite(time)):
        spacing = float(np.max(np.diff(time)))
        if not np.all(np.diff(time) > 0):
            fail("time", "the time base must increase strictly")
        elif abs(time[0]) > spacing or abs(time[-1] - duration) > spacing:
            fail("time", f"the samples span {time[0]:g}..{time[-1]:g} s, the window is 0..{duration:g} s")
    units = result.units()
    wrong = {c: u for c, u in units.items() if c in CHANNELS and u != CHANNELS[c][0]}
    if wrong:
        fail("units", f"channels not in crossval's units: {wrong}")
    if result.engine != engine.name:
        fail("provenance", f"the result names the engine {result.engine!r}, the engine is {engine.name!r}")
    if result.scenario != scn.name:
        fail("provenance", f"the result names the scenario {result.scenario!r}, it ran {scn.name!r}")
    versions = dict(result.versions)
    if "crossval" not in versions or not all(isinstance(v, str) and v for v in versions.values()):
        fail("provenance", f"versions must name crossval and each package behind the numbers, got {versions}")
    absent = [k for k in engine.SETTINGS if k not in result.settings]
    if absent:
        fail("provenance", f"the resolved settings {absent} are missing from the result's settings")
    wall = result.wall_time_s
    if not (isinstance(wall, float) and math.isfinite(wall) and wall > 0):
        fail("provenance", f"the wall time must be a positive number of seconds, got {wall!r}")


def _check_against_reference(engine: Engine, caps: Capabilities, scn, result: TimeHistory, fail) -> None:
    reference_name = engines.REFERENCES[caps.kinematics]
    ref = engines.get(reference_name).run(scn)
    for channel in COMPARED:
        if channel not in result.channels or channel not in engine.TOLERANCES:
            continue
        claim = engine.tolerance(channel)
        ref_peak, peak = ref.peak(channel).value, result.peak(channel).value
        if not claim.passes_peak(ref_peak, peak, ref[channel]):
            error = abs(abs(peak) - abs(ref_peak)) / abs(ref_peak)
            fail("accuracy", f"{channel} peak {peak:.6g} vs {reference_name}'s {ref_peak:.6g} on {scn.name}: "
                             f"{100 * error:.3g} % off, beyond its own claim {100 * claim.rel:.3g} % "
                             f"(+ {claim.abs_frac:g} of the range)")
