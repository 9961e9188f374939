"""Batched fem drops: many scenarios through one vectorised recursion (``crossval.reference.fem.solve_fem_batch``).

A sweep, a damage map or a Monte Carlo study runs thousands of drops that differ only in a few numbers (drop height,
cushion, contact law, gravity...).  :func:`peak_root_stress_batch` runs them together: members that share the beam,
the main-body mass, the coupling and the step go through the chunked path of ``fem_batch_peaks`` (tens of times more
drops per second than one ``solve_fem`` after another: :func:`benchmark_batch`), the others elementwise, and what the
batched scheme does not cover (a measured cushion curve, a viscous cushion, beam damping, the Newmark integrator)
one by one.

The step.  ``dt = "auto"`` is fem's automatic step ``min(T1 / 500, T_main / 5000)``, which depends on each drop
(the main-body period shortens with the drop energy).  To let members share steps, the batched "auto" rounds each
member's step *down* onto a ladder: the window is cut into a multiple of :data:`STEP_QUANTUM` steps, the fewest
that are at least as fine as the automatic step (at most 1.3 % finer at the baseline's ~4900 steps).  Each member
is therefore at least as well resolved as fem at its defaults (the 0.1 % setting; measured < 0.01 % on the peaks)
and its result is that of ``solve_fem`` at its own ladder step, to round-off.  ``quantum=None`` keeps fem's
automatic step exactly (then only members with identical steps are chunked).

Sweeps, the damage map and the critical-value bisections need more: each drop must give what ``FemEngine.run``
gives it, refusals and failures included, one member's not stopping the others.  :func:`run_members` does that:
every member at exactly fem's step (:func:`exact_steps`, so the peaks equal the single runs' to round-off), the
engine's checks on the members that could fail them (:func:`member_refusals`), the engine's own error strings;
:func:`run_cases_batch` turns it into ``run_case``'s records (one batched task of ``sweeps.run_sweep``).
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any, Mapping, Sequence

import numpy as np

from .. import engines, scenario as scenario_mod
from ..engines.fem import STEPS_PER_BEAM_PERIOD, STEPS_PER_MAIN_PERIOD, auto_time_step
from ..errors import CrossvalError
from ..reference import fem as fem_ref
from ..result import jsonable
from ..scenario import Scenario
from .physical_drop import zero_crossings
from .sweeps import SweepCase, run_case

#: the batched "auto" step: the window is cut into a multiple of this many steps (module docstring)
STEP_QUANTUM = 64

_GAUSS = np.polynomial.legendre.leggauss(48)


def first_bending_frequency(beams: Sequence) -> np.ndarray:
    """f1 [Hz] of clamped-free beams with tip masses: the first root of ``reference.modes.frequency_equation``
    (vectorised bisection to round-off; the same root as ``modes.analytic_frequencies(beam, 1)``)."""
    mu = np.array([b.tip_mass / b.beam_mass for b in beams], float)
    lo, hi = np.full(mu.shape, 1e-3), np.full(mu.shape, 1.8751040687119611)  # the mu = 0 root bounds the first
    hi = hi * (1 + 1e-12)

    def f(b):
        return 1.0 / np.cosh(b) + np.cos(b) + mu * b * (np.cos(b) * np.tanh(b) - np.sin(b))

    # each pass halves the bracket until its ends are adjacent doubles (then hi - lo = ulp(hi) <= 2.2e-16 hi passes
    # the test): from [1e-3, 1.88] that is at most log2(1.88 / (4e-16 * 1e-3)) < 63 passes, so 200 is never reached
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        below = f(mid) > 0
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
        if np.all(hi - lo <= 4e-16 * hi):
            break
    b = 0.5 * (lo + hi)
    stiff = np.array([math.sqrt(x.bending_stiffness / x.mass_per_length) / x.length**2 for x in beams])
    return b**2 * stiff / (2 * math.pi)


def main_body_frequency(scenarios: Sequence[Scenario]) -> np.ndarray:
    """Exact Duffing frequency [Hz] for each drop's energy (``modes.main_body_frequencies(s)["exact_hz"]``,
    vectorised: 48-point Gauss-Legendre on the same smooth integrand, exact to round-off)."""
    m = np.array([s.main_body.mass for s in scenarios], float)
    k0 = np.array([s.cushion.k0 for s in scenarios], float)
    e = np.array([s.cushion.e for s in scenarios], float)
    v = np.array([s.drop.impact_velocity for s in scenarios], float)
    energy = 0.5 * m * v**2
    with np.errstate(divide="ignore", invalid="ignore"):
        a2 = np.where(e > 0, (-k0 / 2 + np.sqrt(k0**2 / 4 + e * energy)) / (e / 2), 2 * energy / k0)
    x, w = _GAUSS
    theta = (x + 1) * np.pi / 4
    integrand = 1.0 / np.sqrt((2.0 / m)[:, None] * (k0[:, None] / 2 + (e * a2)[:, None] * (1 + np.sin(theta) ** 2) / 4))
    return 1.0 / (4.0 * (integrand @ (w * np.pi / 4)))


def batch_time_steps(scenarios: Sequence[Scenario], dt: Any = "auto", quantum: int | None = STEP_QUANTUM) -> np.ndarray:
    """Each member's step: ``dt`` (a number) for all, or fem's automatic step rounded down onto the ladder of
    :data:`STEP_QUANTUM` (``quantum=None``: fem's automatic step exactly, as ``auto_time_step``)."""
    if dt != "auto":
        return np.full(len(scenarios), float(dt))
    if quantum is None:
        return np.array([auto_time_step(s) for s in scenarios])
    beams = [s.beam for s in scenarios]
    unique = list(dict.fromkeys(beams))
    f1 = dict(zip(unique, first_bending_frequency(unique)))
    f_beam = np.array([f1[b] for b in beams])
    f_main = main_body_frequency(scenarios)
    auto = np.minimum(1.0 / (f_beam * STEPS_PER_BEAM_PERIOD), 1.0 / (f_main * STEPS_PER_MAIN_PERIOD))
    duration = np.array([s.drop.duration for s in scenarios])
    # 1e-9 absorbs round-off in the frequencies: a window that is already a whole multiple stays one
    steps = np.ceil(duration / auto / quantum * (1 - 1e-9)) * quantum
    return duration / steps


def resolve_fem_settings(scn: Scenario, settings: Mapping[str, Any] | None) -> dict:
    """fem's settings (defaults filled in, validated by the engine)."""
    return dict(engines.get("fem").resolve_settings(scn, dict(settings or {})))


def batchable(settings: Mapping[str, Any]) -> bool:
    """Whether fem ``settings`` can use the batched scheme (the modal integrator; profiles are not kept)."""
    return settings.get("integrator", "modal") == "modal" and not settings.get("profile_every", 0)


def fem_peaks_batch(scenarios: Sequence[Scenario], settings: Mapping[str, Any] | None = None,
                    channels: Sequence[str] | None = None, quantum: int | None = STEP_QUANTUM) -> dict:
    """``fem_batch_peaks`` with fem settings (``n_elements``, ``dt`` number or "auto", ``integrator``).

    Returns the dict of ``fem_batch_peaks`` (``channels``, ``value``, ``time``, ``dt_used``, ``rebound_time``,
    ``error``); with settings the batched scheme cannot take (Newmark, profiles) every drop is run by the engine,
    one by one.  The engine's own checks (its limits, drops no engine can represent) run on representative members
    (:func:`_representatives`): a refusal there is raised, as ``FemEngine.run`` would.
    """
    scenarios = list(scenarios)
    names = list(channels or fem_ref.BATCH_CHANNELS)
    if not scenarios:
        return {"channels": names, "value": np.zeros((0, len(names))), "time": np.zeros((0, len(names))),
                "dt_used": np.zeros(0), "rebound_time": np.zeros(0), "error": []}
    resolved = resolve_fem_settings(scenarios[0], settings)
    for scn in _representatives(scenarios):  # what the engine refuses (limits, unrepresentable drops) at the extremes
        resolve_fem_settings(scn, settings)
    if batchable(resolved) and not any(_prescribed(s) for s in scenarios):  # a pulse: the engine, one by one
        steps = batch_time_steps(scenarios, resolved["dt"], quantum)
        return fem_ref.fem_batch_peaks(scenarios, int(resolved["n_elements"]), steps, channels=names)
    value = np.full((len(scenarios), len(names)), np.nan)
    when = np.full_like(value, np.nan)
    used = np.full(len(scenarios), np.nan)
    rebound = np.full(len(scenarios), np.nan)
    errors = [""] * len(scenarios)
    engine = engines.get("fem")
    for i, scn in enumerate(scenarios):
        try:
            result = engine.run(scn, resolved)
        except Exception as exc:  # one drop failing does not stop the others
            errors[i] = f"{type(exc).__name__}: {exc}"
            continue
        for c, name in enumerate(names):
            peak = result.peak(name)
            value[i, c], when[i, c] = peak.value, peak.time
        used[i] = result.settings.get("dt_used", math.nan)
        if "main_disp" in names:
            ups, _ = zero_crossings(result.time, result["main_disp"])
            rebound[i] = ups[0] if ups else math.inf
    return {"channels": names, "value": value, "time": when, "dt_used": used, "rebound_time": rebound,
            "error": errors}


def _representatives(scenarios: Sequence[Scenario]) -> list[Scenario]:
    """The members the engine's checks run on (each costs a few ms): one per beam, and the hardest drops (largest
    impact velocity, stiffest cushion, lightest main body)."""
    picks = {id(s): s for s in {s.beam: s for s in reversed(scenarios)}.values()}
    for key in (lambda s: s.drop.impact_velocity, lambda s: s.cushion.e, lambda s: s.cushion.k0,
                lambda s: -s.main_body.mass, lambda s: s.drop.duration):
        pick = max(scenarios, key=key)
        picks[id(pick)] = pick
    return list(picks.values())


def peak_root_stress_batch(scenarios: Sequence[Scenario], settings: Mapping[str, Any] | None = None,
                           quantum: int | None = STEP_QUANTUM) -> np.ndarray:
    """Largest |root_stress| [Pa] of each drop with fem at ``settings`` (defaults: fem's), NaN where one failed."""
    out = fem_peaks_batch(scenarios, settings, ("root_stress",), quantum)
    return np.abs(out["value"][:, 0])


# --------------------------------------------------------------------------------- members as the engine runs them

#: a member whose screened quantities come within this factor of a limit of fem's checks is checked exactly
SCREEN_MARGIN = 2.0


def _prescribed(scn: Scenario) -> bool:
    """A prescribed base pulse instead of a drop: the batched recursion does not model it (run by the engine)."""
    return bool(getattr(getattr(scn, "excitation", None), "prescribed", False))


def _error_text(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


def exact_steps(scenarios: Sequence[Scenario], dt: Any = "auto") -> np.ndarray:
    """Each member's step as ``FemEngine`` runs it: ``dt`` (a number), or fem's automatic step ``auto_time_step``
    vectorised (the frequencies of :func:`first_bending_frequency` and :func:`main_body_frequency`, within 1e-13 of
    the scalar ones), returned as the step ``solve_fem`` takes, ``duration / round(duration / dt)``, which the
    1e-13 cannot move unless ``duration / dt`` is within 1e-9 of a half-integer: those members get the scalar
    ``auto_time_step``. So the members run at exactly the single run's step."""
    scenarios = list(scenarios)
    if not scenarios:
        return np.zeros(0)
    if dt != "auto":
        return np.full(len(scenarios), float(dt))
    beams = [s.beam for s in scenarios]
    unique = list(dict.fromkeys(beams))
    f1 = dict(zip(unique, first_bending_frequency(unique)))
    f_beam = np.array([f1[b] for b in beams])
    with np.errstate(all="ignore"):
        auto = np.minimum(1.0 / (f_beam * STEPS_PER_BEAM_PERIOD), 1.0 / (main_body_frequency(scenarios)
                                                                          * STEPS_PER_MAIN_PERIOD))
        duration = np.array([s.drop.duration for s in scenarios])
        ratio = duration / auto
        near = ~np.isfinite(ratio) | (np.abs(ratio - np.floor(ratio) - 0.5) < 1e-9 * np.maximum(ratio, 1.0))
    for i in np.flatnonzero(near):
        auto[i] = auto_time_step(scenarios[i])
    return duration / np.maximum(1, np.round(duration / auto))


def member_refusals(scenarios: Sequence[Scenario], settings: Mapping[str, Any] | None = None
                    ) -> tuple[list[str], dict | None]:
    """What ``FemEngine.run(member, settings)`` refuses before running, per member ("" if nothing), and the resolved
    settings of an accepted member (None if every member is refused).

    The engine's checks cost ~12 ms a drop (the frequencies of the representability and plan checks), tens of
    times a batched drop, so they run exactly on one member per beam (the beam's and the settings' checks: mesh,
    step against the beam period, slenderness) and on every member a vectorised screen puts within a factor
    :data:`SCREEN_MARGIN` of a drop-dependent limit: the quasi-static tip deflection of ``check_representable``,
    the step count, memory and samples of ``check_plan``, or derived quantities that are not finite.  A member
    refused by an exact check gets the engine's own message; the members of a beam whose representative is refused
    are each checked exactly.  The screen mirrors the checks of today: a new drop-dependent check in the engine
    reaches the batched members only through the representatives and the screened ones until it is mirrored here.
    """
    from ..engines.base import LIMITS, MIN_SAMPLES
    from ..reference.limits import MAX_DEFLECTION_RATIO

    scenarios = list(scenarios)
    engine = engines.get("fem")
    errors = [""] * len(scenarios)
    resolved: dict | None = None
    checked: set[int] = set()

    def check(i: int) -> None:
        nonlocal resolved
        checked.add(i)
        try:
            settled = engine.resolve_settings(scenarios[i], dict(settings or {}))
        except Exception as exc:  # the engine's refusal, as run_case records it
            errors[i] = _error_text(exc)
            return
        if resolved is None:
            resolved = dict(settled)

    first_of_beam: dict = {}
    for i, scn in enumerate(scenarios):
        first_of_beam.setdefault(scn.beam, i)
    for i in first_of_beam.values():
        check(i)
    refused_beams = {scenarios[i].beam for i in first_of_beam.values() if errors[i]}
    flagged = np.array([s.beam in refused_beams for s in scenarios], bool)
    if resolved is None:
        flagged[:] = True
    else:
        plan = engine.plan(scenarios[next(i for i in checked if not errors[i])], resolved)
        bytes_per_step = plan.memory_bytes / (plan.steps + 1)
        m = np.array([s.main_body.mass for s in scenarios], float)
        k0 = np.array([s.cushion.k0 for s in scenarios], float)
        e = np.array([s.cushion.e for s in scenarios], float)
        v = np.array([s.drop.impact_velocity for s in scenarios], float)
        length = np.array([s.beam.length for s in scenarios], float)
        duration = np.array([s.drop.duration for s in scenarios], float)
        reach = np.array([(s.beam.tip_mass * s.beam.length**3 / 3 + s.beam.mass_per_length * s.beam.length**4 / 8)
                          / s.beam.bending_stiffness for s in scenarios], float)
        with np.errstate(all="ignore"):
            energy = 0.5 * m * v**2
            a2 = np.where(e > 0, (-k0 / 2 + np.sqrt(k0**2 / 4 + e * energy)) / (e / 2), 2 * energy / k0)
            amplitude = np.sqrt(a2)
            deflection = (k0 * amplitude + e * amplitude**3) / m * reach
            if resolved["dt"] == "auto":
                f1 = first_bending_frequency([s.beam for s in scenarios])
                dt = np.minimum(1.0 / (f1 * STEPS_PER_BEAM_PERIOD),
                                1.0 / (main_body_frequency(scenarios) * STEPS_PER_MAIN_PERIOD))
            else:
                dt = np.full(len(scenarios), float(resolved["dt"]))
            steps = duration / dt
            flagged |= ~(np.isfinite(deflection) & np.isfinite(steps) & (dt > 0))
            flagged |= deflection > MAX_DEFLECTION_RATIO * length / SCREEN_MARGIN
            flagged |= steps > LIMITS["steps"] / SCREEN_MARGIN
            flagged |= (steps + 1) * bytes_per_step > LIMITS["memory_bytes"] / SCREEN_MARGIN
            flagged |= steps < MIN_SAMPLES * SCREEN_MARGIN
    for i in np.flatnonzero(flagged):
        if i not in checked:
            check(int(i))
    return errors, resolved


def run_members(scenarios: Sequence[Scenario], settings: Mapping[str, Any] | None = None,
                channels: Sequence[str] | None = None, quantum: int | None = None) -> dict:
    """The peaks ``FemEngine.run(member, settings)`` gives each member, the batchable ones run together.

    Unlike :func:`fem_peaks_batch` (one refusal stops all), each member stands alone as in a sweep: a member
    the engine refuses (:func:`member_refusals`) or that fails (Newton, divergence) gets the error string
    ``run_case`` would record (``"SettingsError: ..."``), the others go on.  ``quantum=None`` (default): each member
    at exactly fem's step (:func:`exact_steps`), so the peaks equal the single runs' to round-off (1e-12); a
    ``quantum``: the ladder steps of :func:`batch_time_steps`.  Members whose scenario files give fem settings of
    their own are resolved in groups; what the batched scheme does not take (Newmark, profiles, a prescribed
    pulse) is run by the engine, one by one.

    Returns ``channels``, ``value`` and ``time`` (members x channels, signed peak and its time), ``dt_used``,
    ``rebound_time`` (inf if y1 never returns to 0; NaN unless main_disp is a channel), ``error`` (list of str) and
    ``settings`` (list: each member's resolved settings with ``dt_used``, or {} where it failed).
    """
    scenarios = list(scenarios)
    names = list(channels or fem_ref.BATCH_CHANNELS)
    count = len(scenarios)
    value = np.full((count, len(names)), np.nan)
    when = np.full_like(value, np.nan)
    used = np.full(count, np.nan)
    rebound = np.full(count, np.nan)
    errors = [""] * count
    used_settings: list[dict] = [{} for _ in range(count)]
    groups: dict = {}
    for i, scn in enumerate(scenarios):
        key = repr(sorted(scn.engine_settings("fem").items()))
        groups.setdefault(key, []).append(i)
    engine = engines.get("fem")
    for idx in groups.values():
        members = [scenarios[i] for i in idx]
        refusals, resolved = member_refusals(members, settings)
        accepted = [j for j, r in enumerate(refusals) if not r]
        for j, reason in enumerate(refusals):
            errors[idx[j]] = reason
        if not accepted:
            continue
        alone = [j for j in accepted if not batchable(resolved) or _prescribed(members[j])]
        together = [j for j in accepted if j not in set(alone)]
        if together:
            group = [members[j] for j in together]
            steps = exact_steps(group, resolved["dt"]) if quantum is None else \
                batch_time_steps(group, resolved["dt"], quantum)
            out = fem_ref.fem_batch_peaks(group, int(resolved["n_elements"]), steps, channels=names)
            for row, j in enumerate(together):
                i = idx[j]
                if out["error"][row]:
                    errors[i] = f"EngineFailure: {out['error'][row]}"
                    continue
                value[i], when[i] = out["value"][row], out["time"][row]
                used[i], rebound[i] = out["dt_used"][row], out["rebound_time"][row]
                used_settings[i] = {**resolved, "dt_used": float(out["dt_used"][row])}
        for j in alone:
            i = idx[j]
            try:
                result = engine.run(members[j], dict(settings or {}))
            except Exception as exc:  # one drop failing does not stop the others
                errors[i] = _error_text(exc)
                continue
            for c, name in enumerate(names):
                peak = result.peak(name)
                value[i, c], when[i, c] = peak.value, peak.time
            used[i] = result.settings.get("dt_used", math.nan)
            used_settings[i] = jsonable(dict(result.settings))
            if "main_disp" in names:
                ups, _ = zero_crossings(result.time, result["main_disp"])
                rebound[i] = ups[0] if ups else math.inf
    return {"channels": names, "value": value, "time": when, "dt_used": used, "rebound_time": rebound,
            "error": errors, "settings": used_settings}


# ---------------------------------------------------------------------------------------------- sweep cases

def case_scenarios(cases: Sequence[SweepCase]) -> list[Scenario | Exception]:
    """Each case's scenario (its file loaded once per name, then the overrides), or the error loading it."""
    bases: dict[str, Any] = {}
    out: list = []
    for case in cases:
        try:
            if case.scenario not in bases:
                bases[case.scenario] = scenario_mod.load(case.scenario)
            out.append(bases[case.scenario].with_overrides(dict(case.overrides)))
        except Exception as exc:
            out.append(exc)
    return out


def run_cases_batch(cases: Sequence[SweepCase | Mapping], quantum: int | None = None) -> list[dict]:
    """Records of SweepCase-like inputs, in the format of ``sweeps.run_case``, the fem cases run together.

    fem cases with the batched scheme's settings (the modal integrator, no profiles) are grouped by scenario file
    and settings and run through :func:`run_members` (``quantum=None``: at exactly fem's step, so every number
    equals ``run_case``'s to round-off, 1e-12); each keeps its own failure (a refusal, a load error, a Newton
    failure) while the others go on.  Other cases run one by one through ``run_case``.  ``wall_time_s`` is the
    group's time shared out; ``versions`` the engine's.  This is what one batched task of ``run_sweep`` runs.
    """
    cases = [c if isinstance(c, SweepCase) else SweepCase(**c) for c in cases]
    records: list = [None] * len(cases)
    scenarios = case_scenarios(cases)
    groups: dict = {}
    for i, (case, scn) in enumerate(zip(cases, scenarios)):
        if isinstance(scn, Exception):
            records[i] = _record(case, {}, _error_text(scn), math.nan, {})
        elif case.engine == "fem" and batchable(case.settings) and not _prescribed(scn):
            key = (case.scenario, repr(sorted(dict(case.settings).items())))
            groups.setdefault(key, []).append(i)
        else:
            records[i] = run_case(case)
    versions = engines.get("fem").versions() if groups else {}
    for idx in groups.values():
        start = time.perf_counter()
        out = run_members([scenarios[i] for i in idx], dict(cases[idx[0]].settings), quantum=quantum)
        share = (time.perf_counter() - start) / len(idx)
        for j, i in enumerate(idx):
            if out["error"][j]:
                records[i] = _record(cases[i], {}, out["error"][j], share, {})
                continue
            peaks = {c: [float(out["value"][j, k]), float(out["time"][j, k])] for k, c in enumerate(out["channels"])}
            records[i] = _record(cases[i], peaks, "", share, out["settings"][j], float(out["rebound_time"][j]),
                                 versions)
    return records


def _record(case: SweepCase, peaks: dict, error: str, wall: float, settings: dict, rebound=None,
            versions=None) -> dict:
    return {"case_id": case.case_id, "case": case.to_dict(), "peaks": peaks, "wall_time_s": wall,
            "rebound_s": rebound, "error": error, "versions": dict(versions or {}), "settings_used": settings}


# ---------------------------------------------------------------------------------------------- benchmark

def benchmark_batch(members: int = 2048, scenario_name: str = "hao_chen_2015", repeats: int = 3,
                    single_drops: int = 8, out=None) -> dict:
    """Drops per second of single ``solve_fem`` runs against one batched run, at fem's defaults (16 elements, the
    automatic step of the baseline, shared by the members), on drop heights spread +-20 % about the scenario's.

    Also: the engine's own single run (``FemEngine.run``, which adds the automatic step and the checks) and the
    elementwise path (members whose main-body masses differ, so each has its own modes).  Best of ``repeats``
    (timings on a shared machine only get slower); one BLAS thread is assumed (``OPENBLAS_NUM_THREADS=1``).
    """
    base = scenario_mod.load(scenario_name)
    rng = np.random.default_rng(0)
    heights = base.drop.height * rng.uniform(0.8, 1.2, members)
    scenarios = [base.with_overrides({"drop.height": float(h)}) for h in heights]
    n_elements = int(engines.get("fem").SETTINGS["n_elements"].default)
    dt = auto_time_step(base)
    masses = base.main_body.mass * rng.uniform(0.9, 1.1, members)
    hetero = [s.with_overrides({"main_body.mass": float(m)}) for s, m in zip(scenarios, masses)]
    n_hetero = min(members, fem_ref.BATCH_BLOCK_ELEMENTWISE)
    fem_ref.solve_fem(base, n_elements, dt)  # warm-up
    engine = engines.get("fem")
    single, engine_single, batched, elementwise = [], [], [], []
    for _ in range(repeats):
        start = time.perf_counter()
        for s in scenarios[:single_drops]:
            fem_ref.solve_fem(s, n_elements, dt)
        single.append((time.perf_counter() - start) / single_drops)
        start = time.perf_counter()
        for s in scenarios[:single_drops]:
            engine.run(s)
        engine_single.append((time.perf_counter() - start) / single_drops)
        start = time.perf_counter()
        fem_ref.fem_batch_peaks(scenarios, n_elements, dt)
        batched.append((time.perf_counter() - start) / members)
        start = time.perf_counter()
        fem_ref.fem_batch_peaks(hetero[:n_hetero], n_elements, dt)
        elementwise.append((time.perf_counter() - start) / n_hetero)
    figures = {
        "members": members, "n_elements": n_elements, "dt": dt, "steps": int(round(base.drop.duration / dt)),
        "single_drops_per_s": 1.0 / min(single), "engine_single_drops_per_s": 1.0 / min(engine_single),
        "batched_drops_per_s": 1.0 / min(batched), "elementwise_drops_per_s": 1.0 / min(elementwise),
    }
    figures["ratio"] = figures["batched_drops_per_s"] / figures["single_drops_per_s"]
    figures["ratio_vs_engine"] = figures["batched_drops_per_s"] / figures["engine_single_drops_per_s"]
    figures["elementwise_ratio"] = figures["elementwise_drops_per_s"] / figures["single_drops_per_s"]
    if out is not None:
        print(f"batched fem benchmark: {scenario_name}, {n_elements} elements, dt = {dt:.4g} s "
              f"({figures['steps']} steps), heights +-20 %, best of {repeats}", file=out)
        print(f"  single solve_fem      {figures['single_drops_per_s']:9.1f} drops/s", file=out)
        print(f"  single FemEngine.run  {figures['engine_single_drops_per_s']:9.1f} drops/s", file=out)
        print(f"  batched ({members} members, shared system) {figures['batched_drops_per_s']:9.1f} drops/s: "
              f"{figures['ratio']:.1f}x solve_fem, {figures['ratio_vs_engine']:.1f}x FemEngine.run", file=out)
        print(f"  batched elementwise ({n_hetero} members, main-body masses differ) "
              f"{figures['elementwise_drops_per_s']:9.1f} drops/s: {figures['elementwise_ratio']:.1f}x", file=out)
    return figures


def batch_bench_cli(members: int = 2048, repeats: int = 3) -> int:
    """``crossval bench --batch``: print the batched fem figures."""
    if members < 1 or repeats < 1:
        raise CrossvalError("--batch: members and repeats must be >= 1")
    benchmark_batch(members, repeats=repeats, out=sys.stdout)
    return 0


__all__ = ["STEP_QUANTUM", "SCREEN_MARGIN", "batch_time_steps", "benchmark_batch", "batch_bench_cli",
           "case_scenarios", "exact_steps", "fem_peaks_batch", "first_bending_frequency", "main_body_frequency",
           "member_refusals", "peak_root_stress_batch", "run_cases_batch", "run_members"]
