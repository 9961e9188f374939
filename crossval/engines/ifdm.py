"""``ifdm``: the paper's implicit finite-difference beam with an RK4 main body (``crossval/reference/ifdm.py``).

The fully implicit scheme damps the beam's vibration numerically at first order in dt. ``dt = "auto"`` holds
that damping rate fixed (:func:`rate_time_step`): at the baseline that is 5e-6 s, where the ``tip_rel_acc``
peak is ~1.6 % low (~4 % at 10 g) and the other two peaks within 0.2 %, inside the paper's own FEM-vs-IFDM
agreement; ``n_segments = 40, dt = 5e-7`` brings all three within 0.25 % (``tests/test_ifdm.py``).

The damping is the scheme's, not the step rule's: mode ``n`` decays as under stiffness-proportional damping with
``beta = dt`` (``zeta_n = omega_n dt / 2``), and fem with that damping reproduces ifdm's peaks (held-out
"linear bilateral cushion, steel rod, one-way", ``tests/test_held_out.py``: tip_rel_acc 6.28 / 5.23 / 3.81 /
2.28 % low at 5 / 2.64 / 1.32 / 0.66 us against ifdm's 6.32 / 5.12 / 3.78 / 2.25 %). What a rate per unit of
impact time misses is how long the vibration behind a peak is exposed to it: on the shipped (stiffening) cushions
that vibration is excited late in the impact, on a linear one (``e = 0``) by the contact's jerk at t = 0, and the
peak is then mostly that free vibration (98.6 % mode 1, 1.7 % mode 2 on that product, against <= 0.9 % mode 2 on
the shipped drops). At the rate rule's 2.64 us it lost 5.12 % (claim 4.31 %): 3.8 % from mode 1's decay over the
window (a step matter) and 1.4 % from modes 2+, which any affordable step damps out (the method's own: 1.3 %
still at 1.32 us). So :func:`ifdm_time_step` estimates each compared peak's loss from the beam's exact modes driven
by the main body's motion, with and without ``beta = dt`` (:func:`damping_loss`; 5.23 vs 5.12 % there,
tabulated_cushion 2.55 / 8.49 / 2.39 % vs 2.47 / 6.85 / 2.48 %), and shrinks the step where an estimate exceeds the largest
on the shipped drops (:data:`DAMPING_LOSS_LIMITS`): every shipped drop but tabulated_cushion keeps its step bit for
bit; the steel rod gets 1.12 us and is 3.37 % low; tabulated_cushion gets 0.86 us (from 5 us, 8.7x the wall time:
its curve cushion is evaluated four times per RK4 step) and its claims, broken at 5 us (2.47 / 6.85 / 2.48 %), hold
(0.37 / 0.15 / 0.46 %).
"""

from __future__ import annotations

import dataclasses
import json
import math

from ..errors import SettingsError
from ..metrics import Tolerance
import numpy as np

from ..reference import modes as modal
from ..result import ValidityWarning
from .base import Capabilities, Engine, RunPlan, Setting
from .fem import STEPS_PER_PULSE, check_mesh, history

#: amplitude decay rate omega1^2 dt / 2 [1/s] of the first beam mode under the fully implicit step that "auto"
#: holds fixed; 3.78 /s gives dt = 5e-6 s at the baseline
IFDM_DAMPING_RATE = 3.78
#: bound of the automatic step: above 5e-6 s the first-order time error of the quasi-static response grows even
#: where mode 1 is slow (measured: 4.9 % on tip_rel_disp at 7.7e-5 s for a 0.15 m beam). Both numbers are per unit
#: of the impact's time (:func:`ifdm_time_step`). No lower bound: the former 2.5e-7 s (a cost guard, 2e5 steps of a
#: 0.05 s window) tripled the damping of a 100x stiffer beam (tip_rel_acc 18 % low); the run plan's step limit
#: (--max-steps) guards the cost and names the setting
IFDM_MAX_STEP = 5e-6
#: the automatic step resolves the main-body (Duffing) period by at least this many steps: RK4 on y1 then errs by
#: ~(2 pi / 2000)^4 ~ 1e-10 per period, nothing beside the beam's first-order damping error
STEPS_PER_MAIN_PERIOD = 2000
#: the paper's own FEM-vs-IFDM differences of the three compared peaks (Hao & Chen 2015, section 3)
PAPER_AGREEMENT = {"tip_rel_disp": 0.0732, "tip_rel_acc": 0.0522, "root_stress": 0.0342}
#: default tolerances: the measured worst error at the defaults over the shipped scenarios times 1.25, so that a
#: regression is caught (the paper's own figures, 7.32 / 5.22 / 3.42 %, would let a 4x worse ifdm pass); measured
#: worst 0.50 % (large_deflection), 3.45 % (tip_mass_10g), 0.60 % (large_deflection); tabulated_cushion, a
#: vibration-dominated response the fully implicit step damps more, declares its own in its scenario file
_MEASURED = {"tip_rel_disp": (0.0050, "large_deflection"), "tip_rel_acc": (0.0345, "tip_mass_10g"),
             "root_stress": (0.0060, "large_deflection")}
TOLERANCE_MARGIN = 1.25


#: the largest estimated loss of each compared peak to the scheme's numerical damping (:func:`damping_loss`) at the
#: rate rule's step (:func:`rate_time_step`) over the shipped drops on which the claims were measured, widened by
#: 1 %: tip_rel_acc cushion_e_1000 0.06 % .. hao_chen_2015 1.93 %, shock_half_sine 2.53 %, tip_mass_10g 3.36 %;
#: tip_rel_disp and root_stress at most 0.48 % and 0.38 % (shock_half_sine); tabulated_cushion (8.5 / 2.6 / 2.4 %,
#: its claims known broken) is not among them. While every estimate is within its limit the rate rule's step is
#: kept (bit for bit); else the step shrinks until they are
DAMPING_LOSS_LIMITS = {"tip_rel_disp": 0.00485, "tip_rel_acc": 0.0340, "root_stress": 0.00387}
#: the modes the estimate superposes (a tip acceleration's 6th mode carries < 0.01 % of the peak with a tip mass)
ESTIMATE_MODES = 6
#: the shrinking stops at this fraction of the rate rule's step: a loss carried by modes 2, 3, ..., which any
#: affordable step damps out, does not fall with the step (the ``numerical-damping`` warning then says so)
MIN_STEP_FRACTION = 1.0 / 16.0


def rate_time_step(scenario) -> float:
    """IFDM step for a fixed numerical damping of mode 1 over the impact, bounded by the main-body period.

    The rate [1/s] and the bound [s] were measured on the shipped drops, whose impacts last 34-64 ms: they are
    per unit of the impact's time (``scaling.time_unit``: 1 over the shipped drops' main-body periods, the period
    over the span's edge outside), so the damping accumulated until the peaks is the measured one at any scale
    (a fixed 3.78 /s is 100x too strict for a 1 mm replica's 0.6 ms impact, 1e6 steps, and 100x too loose for a
    10 m one's 6 s impact)."""
    from .scaling import time_unit

    omega1 = 2 * math.pi * modal.analytic_frequencies(scenario.beam, 1)[0]
    unit = time_unit(scenario)
    # a prescribed pulse has no Runge-Kutta main body: it is resolved as fem resolves it
    main = modal.main_motion_step(scenario, STEPS_PER_MAIN_PERIOD, STEPS_PER_PULSE)
    return min(2 * IFDM_DAMPING_RATE / (unit * omega1**2), IFDM_MAX_STEP * unit, main)


def ifdm_time_step(scenario) -> float:
    """``dt = "auto"``: the rate rule's step (:func:`rate_time_step`), shrunk where the damping it lets through
    would cost a compared peak more than on the shipped drops (:func:`damping_loss` above
    :data:`DAMPING_LOSS_LIMITS`), to at most :data:`MIN_STEP_FRACTION` of it.

    A rate per unit of impact time holds the damping accumulated until the peak only where the vibration that makes
    the peak is excited as on the shipped drops, late in a stiffening cushion's impact. On a linear cushion the
    contact's jerk ``k0 v0 / m1`` excites it at t = 0, it is exposed to the damping over the whole window, and modes
    2+ (which any affordable step damps out) carry more of it: the held-out steel rod on ``k0 y`` lost 5.1 % at the
    rate rule's step against 3.45 % at worst on the shipped drops (module docstring)."""
    from ..scenario import to_dict

    key = json.dumps(to_dict(scenario), sort_keys=True, default=repr)  # a Scenario is not hashable
    if key not in _AUTO_STEPS:
        if len(_AUTO_STEPS) >= 256:
            _AUTO_STEPS.clear()
        _AUTO_STEPS[key] = _auto_step(scenario)
    return _AUTO_STEPS[key]


#: scenario content -> automatic step (plan, cost, run and the warnings each ask for it)
_AUTO_STEPS: dict = {}


def _auto_step(scenario) -> float:
    step = rate_time_step(scenario)
    motion = base_excitation(scenario)

    def within(dt):
        loss = damping_loss(scenario, dt, motion)
        return all(loss[channel] <= limit for channel, limit in DAMPING_LOSS_LIMITS.items())

    if within(step):
        return step
    low, high = step * MIN_STEP_FRACTION, step
    if not within(low):
        return low
    for _ in range(14):  # bisection in log(dt): the largest step whose estimates are within the limits, to ~0.02 %
        middle = math.sqrt(low * high)
        if within(middle):
            low = middle
        else:
            high = middle
    return low


def base_excitation(scenario) -> tuple:
    """The main body's acceleration less gravity (what drives the beam relative to it) over the impact, ``(t, a)``
    on a grid of T1 / 100 at most: the prescribed pulse, or the main body alone on its cushion (carrying the beam
    rigidly when two-way) by RK4 at T_main / 500, over the window or the first main-body period if shorter (the
    first impact: a later one depends on the vibration's phase at re-contact, which this does not model)."""
    from .scaling import first_period, main_period

    window, pulse = scenario.drop.duration, scenario.excitation
    period = main_period(scenario)
    horizon = window if period is None else min(window, period)
    fine = first_period(scenario) / 100.0
    gravity = scenario.drop.gravity if scenario.drop.gravity_during_impact and not pulse.prescribed else 0.0
    if pulse.prescribed:
        count = max(2, math.ceil(horizon / min(fine, pulse.duration / 200.0)))
        t = np.linspace(0.0, horizon, count + 1)
        return t, pulse.acceleration(t)
    beam, cushion = scenario.beam, scenario.cushion
    if not cushion.is_cubic:  # the estimate must not fail: the run itself refuses a curve's end
        cushion = dataclasses.replace(cushion, extrapolate="linear")
    mass = scenario.main_body.mass + (0.0 if scenario.one_way else beam.beam_mass + beam.tip_mass)
    count = max(2, math.ceil(horizon / (period / 500.0)))
    h = horizon / count

    def rate(y, v):
        return gravity - float(cushion.force(y, v)) / mass

    y, v = 0.0, scenario.initial_velocity
    acc = np.empty(count + 1)
    acc[0] = rate(y, v)
    for k in range(count):
        a1 = acc[k]
        a2 = rate(y + h / 2 * v, v + h / 2 * a1)
        a3 = rate(y + h / 2 * (v + h / 2 * a1), v + h / 2 * a2)
        a4 = rate(y + h * (v + h / 2 * a2), v + h * a3)
        y += h * v + h * h / 6 * (a1 + a2 + a3)
        v += h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
        acc[k + 1] = rate(y, v)
    t = np.linspace(0.0, horizon, count + 1)
    fine_t = np.linspace(0.0, horizon, max(count, math.ceil(horizon / fine)) + 1)
    return fine_t, np.interp(fine_t, t, acc) - gravity


def damping_loss(scenario, dt: float, motion: tuple | None = None) -> dict[str, float]:
    """Estimated fraction of each compared peak the fully implicit step ``dt`` damps away, per channel.

    The scheme damps mode ``n`` as stiffness-proportional damping with ``beta = dt`` would (``zeta_n = omega_n dt /
    2``; fem with that damping reproduces ifdm's peaks: tip_rel_acc 5.23 vs 5.12 % low on the held-out steel rod,
    3.81 vs 3.78 % at half its step). So: the first :data:`ESTIMATE_MODES` exact modes of the clamped beam driven
    by the main body's motion (:func:`base_excitation`), each stepped exactly (first-order hold), with the beam's
    own damping, and with it plus ``beta = dt``; a channel's loss is one minus the ratio of its two peaks (the tip's
    relative displacement and acceleration, the root curvature for the stress)."""
    from ..reference.common import rayleigh_beta

    t, a = base_excitation(scenario) if motion is None else motion
    h = float(t[1] - t[0])
    modes = modal.analytic_modes(scenario.beam, ESTIMATE_MODES)
    beta = rayleigh_beta(scenario.beam)
    peaks = []
    for extra in (0.0, dt):
        out = {channel: np.zeros_like(a) for channel in DAMPING_LOSS_LIMITS}
        for omega, gain, tip, curvature in zip(modes["omega"], modes["gain"], modes["tip"], modes["root_curvature"]):
            q, acceleration = _mode_response(omega, (beta + extra) * omega / 2.0, -gain * a, h)
            out["tip_rel_disp"] += tip * q
            out["tip_rel_acc"] += tip * acceleration
            out["root_stress"] += curvature * q
        peaks.append({channel: float(np.max(np.abs(values))) for channel, values in out.items()})
    return {channel: 1.0 - peaks[1][channel] / peaks[0][channel] if peaks[0][channel] > 0 else 0.0
            for channel in DAMPING_LOSS_LIMITS}


def _mode_response(omega: float, zeta: float, force, h: float) -> tuple:
    """``(q, q'')`` of ``q'' + 2 zeta omega q' + omega^2 q = force(t)`` from rest, ``force`` sampled at spacing
    ``h`` and linear between samples, stepped exactly (the state transition in closed form; a linear recursion by
    lfilter)."""
    from scipy import signal

    damped = omega * np.sqrt(complex(1.0 - zeta**2))  # imaginary when overdamped: cos, sin continue as cosh, sinh
    decay = math.exp(-zeta * omega * h)
    cosine = (np.cos(damped * h)).real
    sine = (np.sin(damped * h) / damped).real if abs(damped * h) > 1e-12 else h  # sin(w_d h) / w_d
    system = np.array([[0.0, 1.0], [-omega**2, -2.0 * zeta * omega]])
    identity = np.eye(2)
    transition = decay * (cosine * identity + sine * (system + zeta * omega * identity))
    inverse = np.linalg.inv(system)
    load = np.array([0.0, 1.0])
    integral0 = inverse @ (transition - identity)  # int_0^h e^{A s} ds
    integral1 = inverse @ (h * transition - integral0)  # int_0^h e^{A s} s ds
    g_start = (integral1 / h) @ load  # the weights of force_k and force_k+1 in x_k+1
    g_end = (integral0 - integral1 / h) @ load
    # z_k = x_k - g_end f_k: z_k+1 = T z_k + (T g_end + g_start) f_k; an output row r of x (plus d f) is then
    # r z_k + (r g_end + d) f_k
    gain = (transition @ g_end + g_start)[:, None]
    out = []
    for row, direct in ((np.array([1.0, 0.0]), 0.0), (system[1], 1.0)):  # q; q'' = -omega^2 q - 2 zeta omega q' + f
        numerator, denominator = signal.ss2tf(transition, gain, row[None, :], np.array([[row @ g_end + direct]]))
        out.append(signal.lfilter(numerator[0], denominator, force))
    return tuple(out)


class IfdmEngine(Engine):
    """The paper's implicit finite-difference beam with the main body by Runge-Kutta (section 2.1.2, 2.2)."""

    name = "ifdm"
    #: measured peak / plan: 2.00-2.05 (tracemalloc; Engine.MEMORY_FACTOR)
    MEMORY_FACTOR = 2.2
    description = "in-house implicit finite differences + RK4 (the paper's second method), linear"
    SETTINGS = {
        "n_segments": Setting(20, "finite-difference segments along the beam"),
        "dt": Setting("auto", "time step [s], or auto: fixed numerical damping of mode 1 (ifdm_time_step)"),
        "main_body_method": Setting("rk4", "rk4 | rk2 for the main body", choices=("rk4", "rk2")),
        "profile_every": Setting(0, "store along-beam profiles every this many steps (0: none)", minimum=0,
                                 affects_results=False),
    }
    LADDERS = {
        # the fully implicit beam damps vibration at first order in dt: the step dominates tip_rel_acc
        "quick": [{"n_segments": 10, "dt": 1e-5}, {"n_segments": 20, "dt": 1e-5},
                  {"n_segments": 20, "dt": 2.5e-6}, {"n_segments": 40, "dt": 2.5e-6}],
        "full": [{"n_segments": 40, "dt": dt} for dt in (1e-5, 5e-6, 2.5e-6, 1.25e-6, 6.25e-7, 3.125e-7)]
        + [{"n_segments": n, "dt": 1.25e-6} for n in (10, 20, 80)]
        + [{"n_segments": 80, "dt": 3.125e-7}],
        # the paper's Fig. 5 question: how the FEM-vs-IFDM difference arises as the step shrinks
        "paper": [{"n_segments": 20, "dt": dt} for dt in (1e-4, 2e-5, 1e-5, 5e-6, 2e-6)]
        + [{"n_segments": 40, "dt": 5e-7}],
    }
    TOLERANCES = {c: Tolerance(round(TOLERANCE_MARGIN * worst, 4), 0.0,
                               f"measured worst at defaults {100 * worst:.2f} % ({where}) x {TOLERANCE_MARGIN}")
                  for c, (worst, where) in _MEASURED.items()}
    PAPER_AGREEMENT = PAPER_AGREEMENT
    CAPABILITIES = Capabilities("linear", profiles=True)
    BENCH_TARGET_S = 0.3
    COST_HINT_S = 0.3  # scheduling weight of ``all`` (Engine.COST_HINT_S), not a target

    def validity_warnings(self, scenario, settings, result):
        """``numerical-damping``: the time-step error of each compared peak, estimated from a rerun at dt / 2 (the
        scheme is first order in dt, so the error of the dt run is ~2x the difference, Richardson), above the
        engine's tolerance on that channel."""
        half = self.run(scenario, {"n_segments": settings["n_segments"], "dt": settings["dt_used"] / 2,
                                   "main_body_method": settings["main_body_method"]})
        out = []
        for channel, tolerance in self.TOLERANCES.items():
            estimate = 2 * abs(result.peak(channel).abs - half.peak(channel).abs) / half.peak(channel).abs
            if estimate > tolerance.rel:
                out.append(ValidityWarning(
                    "numerical-damping", self.name,
                    f"{channel}: the implicit step dt = {settings['dt_used']:.3g} s costs an estimated "
                    f"{100 * estimate:.2f} % of the peak (rerun at dt/2, first order; limit: the tolerance "
                    f"{100 * tolerance.rel:.2f} %); lower dt", estimate, tolerance.rel))
        return out

    def auto_time_step(self, scenario, settings):
        return ifdm_time_step(scenario)

    def cost(self, scenario, settings):
        return scenario.drop.duration / self.time_step(scenario, settings) * (settings["n_segments"] + 1)

    def validate(self, scenario, settings):
        check_mesh(self.name, "n_segments", settings["n_segments"])
        if settings["n_segments"] < 3:
            raise SettingsError(f"ifdm.n_segments: the ghost nodes of both ends need >= 3 segments, got "
                                f"{settings['n_segments']}")
        super().validate(scenario, settings)

    def plan(self, scenario, settings):
        dt = self.time_step(scenario, settings)
        steps = scenario.drop.duration / dt
        # six channels of every step, plus ~200 profile frames of the nodes
        return RunPlan(steps, settings["n_segments"] + 1, steps, (steps + 1) * 8 * 6, dt, dt)

    def _run(self, scenario, settings):
        from ..reference.ifdm import solve_ifdm

        dt = self.time_step(scenario, settings)
        out = solve_ifdm(scenario, settings["n_segments"], dt,
                         main_body_method=settings["main_body_method"], profile_every=settings["profile_every"])
        if not settings["profile_every"]:  # solve_ifdm keeps ~200 profile samples regardless
            out = {k: v for k, v in out.items() if not (k == "x" or k.startswith("profile_"))}
        return history(self.name, scenario, out, {"dt_used": float(out["time"][1] - out["time"][0])})
