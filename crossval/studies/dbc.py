"""Damage boundary curves (ASTM D3332) of the critical component, and the cushion check of the drops.

Damage boundary.  On a shock machine the product's main body follows a half-sine of peak ``A`` and duration ``T``
(``excitation.kind = "half-sine"``, :class:`crossval.scenario.Excitation`).  For each duration the *critical peak*
``A_c(T)`` is the peak at which the largest |root stress| reaches the allowable: a scalar root of
``sigma(A) / sigma_allow - 1``, found by the secant method (``scipy.optimize.root_scalar``) from the closed-form
first-mode estimate; a linear beam's stress is proportional to ``A``, so it converges in one secant step (three
runs), a large-rotation engine's near the allowable in one or two more.  The curve is drawn, as the standard does,
as peak acceleration against the velocity change ``dv = 2 A T / pi``.

Its two asymptotes, in closed form from the exact modes of the beam (``reference.modes``), are drawn with it:

- *critical acceleration* (long pulses, quasi-static): the stress of a uniform acceleration ``a`` is ``a (rho A
  L^2 / 2 + m2 L) c / I``, so ``A_c = sigma_allow I / (c (rho A L^2 / 2 + m2 L))``, every mode included;
- *critical velocity change* (short pulses, an impulse ``dv``) of the first mode, which carries ~95 % of the root
  stress: ``dv_c = A_c1 / omega_1`` with ``A_c1`` the first mode's static critical acceleration.  Below ~T1 / 10
  the higher modes, no longer quasi-static, add to the root stress and the boundary falls below ``dv_c``: an
  Euler-Bernoulli clamp hit by an ideal impulse has no finite critical velocity change (its modes' shares of the
  root stress fall only like 1 / i), so the curve's shortest pulse (``DURATIONS``) is where it is read.

Between them a half-sine's boundary dips below ``A_c``, to ``A_c / 1.77`` near ``f1 T ~ 0.8`` (the largest shock
amplification of a half-sine): why D3332 measures the critical acceleration with trapezoidal pulses.  The exact
modal boundary (:func:`closed_form_boundary`, 40 modes, each in closed form) is drawn beside the engines' as their
check.  The durations span ``DURATIONS`` first beam periods, log-spaced; the window after each pulse holds
``WINDOW_PERIODS`` first beam periods, where the residual vibration's first maxima fall.

Cushion check.  The textbook way to choose a cushion: take the drop's main-body deceleration pulse, replace it by the
half-sine with the same peak and velocity change (``shock.equivalent_half_sine``) and read the damage boundary at
that duration: safe if the pulse's peak is below ``A_c(T_eq)``.  :func:`cushion_check` does that with the damage
boundary of the same engine and product, and sets it beside the direct simulation's stress verdict; where the
textbook calls a drop safe that the simulation fails (or the reverse) it says by how much, as the ratio of the
equivalent pulse's stress to the drop's.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import asdict, dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from .. import engines
from ..compare import DEFAULT_REQUIREMENT_REL, requirement_for
from ..errors import CrossvalError
from ..exec.progress import Progress
from ..reference import modes
from ..result import jsonable
from ..scenario import Scenario
from .common import REFERENCE_ENGINE, engine_version

#: the engines of the studies page's damage boundaries: the reference and one model per simulator
DEFAULT_ENGINES = (REFERENCE_ENGINE, "mujoco", "exudyn")
#: pulse durations, in first beam periods T1: from an impulse (T1 / 20) to quasi-static (10 T1)
DURATIONS = (0.05, 10.0)
DEFAULT_COUNT = 10
#: window after the pulse [T1]: the residual vibration's first maxima (mode 1 carries ~95 % of the root stress)
WINDOW_PERIODS = 2.5
#: the critical peak is accepted when the stress is within this of the allowable (relative)
STRESS_RTOL = 1e-4
MAX_ITERATIONS = 12
#: exact modes of the closed-form boundary: a finite pulse leaves the high modes quasi-static, whose shares of the
#: root stress fall like i^-3 (mode 40: < 1e-5 of the sum)
CLOSED_FORM_MODES = 40

@dataclass
class BoundaryPoint:
    """One point of a damage boundary: the critical half-sine of one duration."""

    duration: float  #: T [s]
    peak: float  #: A_c(T) [m/s^2] (nan if not found)
    velocity_change: float  #: 2 A_c T / pi [m/s]
    stress: float  #: peak |root stress| at A_c [Pa]
    evaluations: int
    failure: str = ""


@dataclass
class DamageBoundary:
    """The damage boundary curve of a product's critical component by one engine."""

    scenario: str
    engine: str
    settings: dict  #: the engine's resolved settings
    version: str
    allowable: float  #: [Pa]
    first_period: float  #: T1 [s]
    points: list[BoundaryPoint]
    closed_form: dict  #: the asymptotes and the exact modal boundary at the same durations (undamped)
    wall_time_s: float
    failures: list[str] = field(default_factory=list)
    #: the user's requirement on the root stress (relative): a critical peak further than this from the exact
    #: modal one is marked, the boundary there not accurate enough for the decision it draws
    requirement: float = DEFAULT_REQUIREMENT_REL

    @property
    def found(self) -> list[BoundaryPoint]:
        return [p for p in self.points if not p.failure]

    def deviations(self) -> list[float]:
        """Per point, ``A_c / A_c,exact - 1`` against the exact modal boundary (nan where a point failed, and
        everywhere on a damped beam: the closed form is undamped)."""
        exact = self.closed_form.get("peaks", [])
        if not self.closed_form.get("undamped", False) or len(exact) != len(self.points):
            return [math.nan] * len(self.points)
        return [p.peak / e - 1.0 if not p.failure else math.nan for p, e in zip(self.points, exact)]

    def beyond_requirement(self) -> list[tuple[BoundaryPoint, float]]:
        """(point, deviation) where the critical peak is further from the exact one than the requirement."""
        return [(p, d) for p, d in zip(self.points, self.deviations()) if abs(d) > self.requirement]

    @property
    def critical_acceleration(self) -> float:
        """The boundary's peak at its longest pulse (the quasi-static asymptote) [m/s^2]."""
        found = self.found
        return max(found, key=lambda p: p.duration).peak if found else math.nan

    @property
    def critical_velocity_change(self) -> float:
        """The boundary's velocity change at its shortest pulse (the impulse asymptote) [m/s]."""
        found = self.found
        return min(found, key=lambda p: p.duration).velocity_change if found else math.nan

    def critical_peak_at(self, duration: float) -> float:
        """``A_c`` at ``duration``, interpolated log-log between the points (nan outside them)."""
        found = sorted(self.found, key=lambda p: p.duration)
        if len(found) < 2 or not found[0].duration <= duration <= found[-1].duration:
            return math.nan
        return float(np.exp(np.interp(np.log(duration), np.log([p.duration for p in found]),
                                      np.log([p.peak for p in found]))))

    def to_json(self) -> dict:
        return jsonable({"scenario": self.scenario, "engine": self.engine, "settings": self.settings,
                         "version": self.version, "allowable_pa": self.allowable,
                         "first_period_s": self.first_period,
                         "critical_acceleration": self.critical_acceleration,
                         "critical_velocity_change": self.critical_velocity_change,
                         "closed_form": self.closed_form, "points": [asdict(p) for p in self.points],
                         "wall_time_s": self.wall_time_s, "failures": self.failures,
                         "requirement": self.requirement, "deviations_from_exact": self.deviations(),
                         "beyond_requirement_s": [p.duration for p, _ in self.beyond_requirement()]})


def first_period(scn: Scenario) -> float:
    return 1.0 / float(modes.analytic_frequencies(scn.beam, 1)[0])


def default_durations(scn: Scenario, count: int = DEFAULT_COUNT) -> np.ndarray:
    """``count`` durations log-spaced over ``DURATIONS`` first beam periods [s]."""
    if count < 2:
        raise CrossvalError(f"--count: a damage boundary needs at least 2 durations, got {count}")
    low, high = DURATIONS
    return first_period(scn) * np.geomspace(low, high, count)


def pulse_scenario(scn: Scenario, peak: float, duration: float) -> Scenario:
    """``scn``'s product on the shock machine: a half-sine of ``peak`` and ``duration``, window to match."""
    window = duration + WINDOW_PERIODS * first_period(scn)
    return scn.with_overrides({"excitation.kind": "half-sine", "excitation.peak": float(peak),
                               "excitation.duration": float(duration), "drop.duration": float(window),
                               "drop.gravity_during_impact": False})


def static_stress_per_acceleration(beam) -> float:
    """Root stress [Pa] of the cantilever under a uniform acceleration of 1 m/s^2 (tip mass included)."""
    moment = beam.mass_per_length * beam.length**2 / 2 + beam.tip_mass * beam.length
    return moment * beam.fibre_distance / beam.second_moment


def closed_form_asymptotes(beam, allowable: float) -> dict:
    """Critical acceleration (static, every mode) and the first mode's critical velocity change (impulse)."""
    m = modes.analytic_modes(beam, 1)
    static_first = m["gain"][0] * beam.youngs_modulus * beam.fibre_distance * m["root_curvature"][0] / m["omega"][0] ** 2
    return {"critical_acceleration": allowable / static_stress_per_acceleration(beam),
            "critical_velocity_change_first_mode": allowable / static_first / m["omega"][0]}


def closed_form_boundary(beam, allowable: float, durations, count: int = CLOSED_FORM_MODES) -> np.ndarray:
    """``A_c(T)`` of the undamped beam by ``count`` exact modes, each mode's half-sine response in closed form
    (``reference.modes.half_sine_base_response``): the allowable over the largest |root stress| per unit peak over
    the pulse and ``WINDOW_PERIODS`` first periods after it (200 samples per period of the fastest mode that matters
    near the maximum, refined around it)."""
    return np.array(_closed_form_boundary(beam, float(allowable), tuple(float(t) for t in durations), count))


@functools.lru_cache(maxsize=32)
def _closed_form_boundary(beam, allowable: float, durations: tuple, count: int) -> tuple:
    t1 = 1.0 / float(modes.analytic_frequencies(beam, 1)[0])
    out = []
    for duration in durations:
        window = duration + WINDOW_PERIODS * t1
        t = np.linspace(0.0, window, int(2000 * window / t1) + 1)
        stress = np.abs(modes.half_sine_base_response(beam, 1.0, duration, t, count)["root_stress"])
        k = int(np.argmax(stress))  # the sampled maximum, then 2001 samples across its two neighbouring intervals
        fine = np.linspace(t[max(k - 1, 0)], t[min(k + 1, t.size - 1)], 2001)
        peak = max(float(stress[k]), float(np.max(np.abs(
            modes.half_sine_base_response(beam, 1.0, duration, fine, count)["root_stress"]))))
        out.append(allowable / peak)
    return tuple(out)


def first_mode_guess(scn: Scenario, duration: float) -> float:
    """``A_c(T)`` of the first mode alone: the allowable over the static stress times the half-sine's shock
    amplification at f1 (closed-form undamped SRS)."""
    from ..shock import half_sine_srs_undamped  # scipy.signal: imported where used (worker start-up)

    f1 = float(modes.analytic_frequencies(scn.beam, 1)[0])
    amplification = float(half_sine_srs_undamped([f1], 1.0, duration).maximax[0])
    return scn.beam.allowable_stress / (static_stress_per_acceleration(scn.beam) * amplification)


def critical_peak(scn: Scenario, engine: str, duration: float, settings: Mapping[str, Any] | None = None,
                  rtol: float = STRESS_RTOL) -> BoundaryPoint:
    """The half-sine peak at ``duration`` at which the engine's peak |root stress| reaches the allowable."""
    from scipy import optimize

    allowable = scn.beam.allowable_stress
    runner = engines.get(engine)
    seen: dict[float, float] = {}

    def excess(peak: float) -> float:
        if not peak > 0:
            raise CrossvalError(f"the secant left the positive peaks ({peak:g} m/s^2)")
        if peak not in seen:
            seen[peak] = runner.run(pulse_scenario(scn, peak, duration), settings).peak("root_stress").abs
        return seen[peak] / allowable - 1.0

    guess = first_mode_guess(scn, duration)
    try:
        # stop on the stress, not on A: rtol on a linear function's root is reached by the first secant step
        root = optimize.root_scalar(excess, x0=guess, x1=1.05 * guess, method="secant", rtol=rtol / 10,
                                    maxiter=MAX_ITERATIONS)
        peak = float(root.root)
        error = abs(excess(peak))
        failure = "" if root.converged and error <= rtol else (
            f"no convergence after {len(seen)} runs (stress {100 * error:.3g} % off the allowable)")
    except Exception as exc:  # noqa: BLE001 - an engine failure at one duration is reported; the curve goes on
        peak, failure = math.nan, f"{type(exc).__name__}: {exc}"
    stress = seen.get(peak, math.nan) if not failure else math.nan
    dv = 2 * peak * duration / math.pi
    return BoundaryPoint(float(duration), peak if not failure else math.nan, dv if not failure else math.nan,
                         stress, len(seen), failure)


def damage_boundary(scn: Scenario, engine: str = REFERENCE_ENGINE, settings: Mapping[str, Any] | None = None,
                    durations: Sequence[float] | None = None, count: int = DEFAULT_COUNT,
                    progress: bool = False) -> DamageBoundary:
    """The damage boundary of ``scn``'s critical component by ``engine`` (its cushion and drop are not used);
    ``progress``: a bar over the pulse durations (on a terminal: ``crossval dbc``)."""
    start = time.perf_counter()
    durations = default_durations(scn, count) if durations is None else np.asarray(durations, float)
    if np.any(~np.isfinite(durations)) or np.any(durations <= 0):
        raise CrossvalError("--durations: pulse durations must be positive numbers [s]")
    with Progress(len(durations), 0, progress, f"dbc {engine}", "pulse") as bar:
        points = []
        for t in durations:
            points.append(critical_peak(scn, engine, float(t), settings))
            bar.update()
    failures = [f"T = {1e3 * p.duration:.4g} ms: {p.failure}" for p in points if p.failure]
    probe = pulse_scenario(scn, first_mode_guess(scn, float(durations[0])), float(durations[0]))
    resolved = engines.get(engine).resolve_settings(probe, settings)
    allowable = scn.beam.allowable_stress
    closed = {**closed_form_asymptotes(scn.beam, allowable),
              "modes": CLOSED_FORM_MODES, "undamped": scn.beam.damping_ratio == 0.0,
              "peaks": closed_form_boundary(scn.beam, allowable, durations).tolist()}
    requirement = requirement_for("root_stress", scn.acceptance).rel
    return DamageBoundary(scn.name, engine, jsonable(resolved), engine_version(engine), allowable,
                          first_period(scn), points, closed, time.perf_counter() - start, failures, requirement)


# ============================================================================================== cushion check
@dataclass
class CushionCheck:
    """A drop judged two ways: its equivalent half-sine on the damage boundary, and its direct simulation."""

    scenario: str
    engine: str
    pulse_peak: float  #: |peak| of the main body's deceleration [m/s^2]
    pulse_duration: float  #: of the half-sine with the same peak and velocity change [s]
    velocity_change: float  #: [m/s]
    critical_peak: float  #: A_c at that duration on the damage boundary [m/s^2]
    textbook_margin: float  #: A_c / peak - 1 (> 0: the textbook calls it safe)
    equivalent_stress: float  #: peak |root stress| under the equivalent half-sine [Pa]
    direct_stress: float  #: peak |root stress| of the drop itself [Pa]
    allowable: float
    complete: bool  #: the pulse ended inside the window
    exact_critical_peak: float = math.nan  #: the exact modal A_c at that duration (nan on a damped beam)
    requirement: float = DEFAULT_REQUIREMENT_REL  #: the user's requirement on the root stress (relative)

    @property
    def boundary_deviation(self) -> float:
        """The engine's critical peak against the exact modal one, minus 1."""
        return self.critical_peak / self.exact_critical_peak - 1.0

    @property
    def beyond_requirement(self) -> bool:
        """The engine's boundary at this duration is further from the exact one than the requirement."""
        return abs(self.boundary_deviation) > self.requirement

    @property
    def direct_margin(self) -> float:
        return self.allowable / self.direct_stress - 1.0

    @property
    def agree(self) -> bool:
        return (self.textbook_margin >= 0) == (self.direct_margin >= 0)

    @property
    def textbook_error(self) -> float:
        """The equivalent pulse's stress over the drop's, minus 1 (< 0: the textbook underestimates: unsafe)."""
        return self.equivalent_stress / self.direct_stress - 1.0

    def to_json(self) -> dict:
        return jsonable({**asdict(self), "direct_margin": self.direct_margin, "agree": self.agree,
                         "textbook_error": self.textbook_error, "boundary_deviation": self.boundary_deviation,
                         "beyond_requirement": self.beyond_requirement})


def cushion_check(drop: Scenario, history, engine: str = REFERENCE_ENGINE,
                  settings: Mapping[str, Any] | None = None) -> CushionCheck:
    """Lay ``drop``'s equivalent half-sine (from the main-body acceleration of ``history``, that engine's run of
    the drop) on the damage boundary at its duration, beside the drop's own peak root stress."""
    from ..shock import equivalent_half_sine

    if drop.excitation.prescribed:
        raise CrossvalError(f"{drop.name}: a cushion check needs a drop, not a prescribed pulse")
    pulse = equivalent_half_sine(history.time, history.channels["main_acc"])
    half_sine = pulse.same_velocity_change
    peak, duration = abs(half_sine.peak), half_sine.duration
    point = critical_peak(drop, engine, duration, settings)
    equivalent = engines.get(engine).run(pulse_scenario(drop, peak, duration), settings).peak("root_stress").abs
    exact = (float(closed_form_boundary(drop.beam, drop.beam.allowable_stress, [duration])[0])
             if drop.beam.damping_ratio == 0.0 else math.nan)
    return CushionCheck(drop.name, engine, peak, duration, abs(pulse.velocity_change), point.peak,
                        point.peak / peak - 1.0, equivalent, history.peak("root_stress").abs,
                        drop.beam.allowable_stress, pulse.complete, exact,
                        requirement_for("root_stress", drop.acceptance).rel)
