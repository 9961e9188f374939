"""fem's batched path (``FemEngine.run_batch``): many drops through one vectorised recursion
(``crossval.reference.fem.fem_batch_peaks``), each member's peaks those of ``FemEngine.run`` on it.

A sweep, a damage map or a Monte Carlo study runs thousands of drops that differ only in a few numbers (drop height,
cushion, contact law, gravity...).  Members that share the beam, the main-body mass, the coupling and the step go
through the chunked path of ``fem_batch_peaks`` (tens of times more drops per second than one ``solve_fem`` after
another: ``crossval bench --batch``), the others elementwise, and what the batched scheme does not cover (a
measured cushion curve, a viscous cushion, beam damping, the Newmark integrator, a prescribed pulse) one by one
(``crossval.engines.base.one_by_one``).  Each member stands alone: the engine's refusals and failures are its own
(:func:`member_refusals`), one member's not stopping the others.

The step.  Each member at exactly fem's step (:func:`exact_steps`, so the peaks equal the single runs' to
round-off), unless a ``quantum`` is given: ``dt = "auto"`` is fem's automatic step ``min(T1 / 500, T_main /
5000)``, which depends on each drop (the main-body period shortens with the drop energy), and to let members share
steps the ladder of :func:`batch_time_steps` rounds each member's step *down*: the window is cut into a multiple
of ``quantum`` steps (:data:`STEP_QUANTUM` by default), the fewest that are at least as fine as the automatic step
(at most 1.3 % finer at the baseline's ~4900 steps), so each member is at least as well resolved as fem at its
defaults (measured < 0.01 % on the peaks) and its result is that of ``solve_fem`` at its own ladder step.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from ..reference import fem as fem_ref
from ..reference.limits import MAX_DEFLECTION_RATIO
from ..reference.modes import first_bending_frequency_batch, main_body_frequency_batch
from ..scenario import Scenario
from .base import LIMITS, MIN_SAMPLES, one_by_one
from .fem import STEPS_PER_BEAM_PERIOD, STEPS_PER_MAIN_PERIOD, auto_time_step

#: the batched "auto" step: the window is cut into a multiple of this many steps (module docstring)
STEP_QUANTUM = 64


def batchable(settings: Mapping[str, Any]) -> bool:
    """Whether fem ``settings`` can use the batched scheme (the modal integrator; profiles are not kept)."""
    return settings.get("integrator", "modal") == "modal" and not settings.get("profile_every", 0)


def batch_time_steps(scenarios: Sequence[Scenario], dt: Any = "auto", quantum: int | None = STEP_QUANTUM) -> np.ndarray:
    """Each member's step: ``dt`` (a number) for all, or fem's automatic step rounded down onto the ladder of
    :data:`STEP_QUANTUM` (``quantum=None``: fem's automatic step exactly, as ``auto_time_step``)."""
    if dt != "auto":
        return np.full(len(scenarios), float(dt))
    if quantum is None:
        return np.array([auto_time_step(s) for s in scenarios])
    beams = [s.beam for s in scenarios]
    unique = list(dict.fromkeys(beams))
    f1 = dict(zip(unique, first_bending_frequency_batch(unique)))
    f_beam = np.array([f1[b] for b in beams])
    f_main = main_body_frequency_batch(scenarios)
    auto = np.minimum(1.0 / (f_beam * STEPS_PER_BEAM_PERIOD), 1.0 / (f_main * STEPS_PER_MAIN_PERIOD))
    duration = np.array([s.drop.duration for s in scenarios])
    # 1e-9 absorbs round-off in the frequencies: a window that is already a whole multiple stays one
    steps = np.ceil(duration / auto / quantum * (1 - 1e-9)) * quantum
    return duration / steps


#: a member whose screened quantities come within this factor of a limit of fem's checks is checked exactly
SCREEN_MARGIN = 2.0


def _prescribed(scn: Scenario) -> bool:
    """A prescribed base pulse instead of a drop: the batched recursion does not model it (run by the engine)."""
    return scn.excitation.prescribed


def _error_text(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


def exact_steps(scenarios: Sequence[Scenario], dt: Any = "auto") -> np.ndarray:
    """Each member's step as ``FemEngine`` runs it: ``dt`` (a number), or fem's automatic step ``auto_time_step``
    vectorised (the frequencies of ``modes.first_bending_frequency_batch`` and ``modes.main_body_frequency_batch``,
    within 1e-13 of the scalar ones), returned as the step ``solve_fem`` takes, ``duration / round(duration /
    dt)``, which the 1e-13 cannot move unless ``duration / dt`` is within 1e-9 of a half-integer: those members get
    the scalar ``auto_time_step``. So the members run at exactly the single run's step."""
    scenarios = list(scenarios)
    if not scenarios:
        return np.zeros(0)
    if dt != "auto":
        return np.full(len(scenarios), float(dt))
    beams = [s.beam for s in scenarios]
    unique = list(dict.fromkeys(beams))
    f1 = dict(zip(unique, first_bending_frequency_batch(unique)))
    f_beam = np.array([f1[b] for b in beams])
    with np.errstate(all="ignore"):
        auto = np.minimum(1.0 / (f_beam * STEPS_PER_BEAM_PERIOD), 1.0 / (main_body_frequency_batch(scenarios)
                                                                          * STEPS_PER_MAIN_PERIOD))
        duration = np.array([s.drop.duration for s in scenarios])
        ratio = duration / auto
        near = ~np.isfinite(ratio) | (np.abs(ratio - np.floor(ratio) - 0.5) < 1e-9 * np.maximum(ratio, 1.0))
    for i in np.flatnonzero(near):
        auto[i] = auto_time_step(scenarios[i])
    return duration / np.maximum(1, np.round(duration / auto))


def member_refusals(engine, scenarios: Sequence[Scenario], settings: Mapping[str, Any] | None = None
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
    scenarios = list(scenarios)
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
        plan = engine.run_plan(scenarios[next(i for i in checked if not errors[i])], resolved)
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
                f1 = first_bending_frequency_batch([s.beam for s in scenarios])
                dt = np.minimum(1.0 / (f1 * STEPS_PER_BEAM_PERIOD),
                                1.0 / (main_body_frequency_batch(scenarios) * STEPS_PER_MAIN_PERIOD))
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


def run_batch(engine, scenarios: Sequence[Scenario], settings: Mapping[str, Any] | None = None,
              channels: Sequence[str] | None = None, quantum: int | None = None) -> dict:
    """``FemEngine.run_batch``: the peaks ``engine.run(member, settings)`` gives each member, the batchable ones
    run together (``engine``: the fem engine).

    Each member stands alone as in a sweep: a member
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
    for idx in groups.values():
        members = [scenarios[i] for i in idx]
        refusals, resolved = member_refusals(engine, members, settings)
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
        if alone:
            out = one_by_one(engine, [members[j] for j in alone], settings, names)
            for row, j in enumerate(alone):
                i = idx[j]
                errors[i], used_settings[i] = out["error"][row], out["settings"][row]
                value[i], when[i] = out["value"][row], out["time"][row]
                used[i], rebound[i] = out["dt_used"][row], out["rebound_time"][row]
    return {"channels": names, "value": value, "time": when, "dt_used": used, "rebound_time": rebound,
            "error": errors, "settings": used_settings}
