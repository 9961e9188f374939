"""Scale-following numerics (issue 12): how an engine's absolute number, measured on the paper's drop, follows the
scale of another scenario.

The engines' defaults were measured on the shipped scenarios: their stored baselines (``tests/baselines``) and the
reason of every ``TOLERANCES`` entry are at those numbers (a 5e-6 s step, a 1e-5 s sampling period, a 1e-6 N
Newton tolerance, a 3.78 /s numerical damping rate).  So such a number is kept wherever the scenario's own scale
(a period, a force) lies in the span the shipped scenarios cover, and follows that scale outside it:
:func:`held` multiplies it by ``scale / clip(scale, low, high)`` -- 1 inside the span (bit for bit: nothing
measured moves), continuous and proportional to the scale outside (so the steps per period, or the tolerance per
newton of force, stay those of the nearest measured scenario).  ``crossval.studies.scales`` is the evidence:
the paper's drop rescaled two decades each way in stiffness, length and mass.
"""

from __future__ import annotations

import functools
import math

#: the spans of the shipped drops (``tests/test_scales.py`` checks every shipped drop lies inside them): the first
#: bending period T1 (tip_mass_10g 3.976 ms .. large_deflection 17.70 ms) and the main body's period T_main
#: (cushion_e_1000 33.51 ms .. the paper's 63.81 ms), each widened by ~1 % so rounding cannot move an edge case
FIRST_PERIOD_SPAN = (3.93e-3, 17.9e-3)
MAIN_PERIOD_SPAN = (33.1e-3, 64.5e-3)
#: and the phase error of the second bending mode accumulated over the impact at 5e-6 s (:func:`phase_error`):
#: large_deflection 6.8e-4 cycles .. tip_mass_10g 0.0453 cycles, widened likewise
PHASE_ERROR_SPAN = (6.7e-4, 0.0458)


def held(value: float, scale: float, low: float, high: float) -> float:
    """``value`` (measured on scenarios whose ``scale`` lay in [low, high]) for a scenario of ``scale``: unchanged
    inside the span, times ``scale / low`` below it and ``scale / high`` above it."""
    return value * scale / min(max(scale, low), high)


@functools.lru_cache(maxsize=256)
def _frequencies(beam) -> tuple[float, float]:
    from ..reference.modes import analytic_frequencies

    f1, f2 = analytic_frequencies(beam, 2)
    return float(f1), float(f2)


def _first_period(beam) -> float:
    return 1.0 / _frequencies(beam)[0]


def first_period(scenario) -> float:
    """T1 [s]: the clamped beam's first bending period with its tip mass (the exact frequency equation)."""
    return _first_period(scenario.beam)


def main_period(scenario) -> float | None:
    """T_main [s]: the main body's (Duffing) period at the drop's energy; None for a prescribed pulse (the main
    body then follows the pulse: no cushion period)."""
    excitation = getattr(scenario, "excitation", None)
    if excitation is not None and getattr(excitation, "prescribed", False):
        return None
    from ..reference.modes import main_body_frequencies

    return 1.0 / float(main_body_frequencies(scenario)["exact_hz"])


def held_step(value: float, scenario) -> float:
    """A time step (or sampling period) measured as ``value`` on the shipped drops, for ``scenario``: held in the
    steps per first beam period and per main-body period the shipped drops span (the finer of the two rules)."""
    step = held(value, first_period(scenario), *FIRST_PERIOD_SPAN)
    period = main_period(scenario)
    if period is not None:
        step = min(step, held(value, period, *MAIN_PERIOD_SPAN))
    return step


def phase_error(step: float, scenario) -> float:
    """Cycles of phase error the second bending mode gathers over the impact at ``step`` under a second-order
    undamped integrator (generalized-alpha with rho_inf = 1, trapezoidal): the period error ``(omega_2 h)^2 / 12``
    times the cycles of mode 2 in the impact (its main-body period; a prescribed pulse's window). What sets the
    ``tip_rel_acc`` peak's step error: the peak carries a little of mode 2, whose phase at the peak drifts."""
    f2 = _frequencies(scenario.beam)[1]
    period = main_period(scenario)
    impact = scenario.drop.duration if period is None else period
    return (2.0 * math.pi * f2 * step) ** 2 / 12.0 * f2 * impact


def held_phase_step(value: float, scenario) -> float:
    """A step measured as ``value`` on the shipped drops, for ``scenario``: unchanged while its accumulated mode-2
    phase error (:func:`phase_error`) lies in the shipped drops' span, else the step that puts it on the nearest
    edge (the error goes like h^2); and no longer than the main-body rule of :func:`held_step`. Steps per period
    alone do not hold it: a beam 100x stiffer in the paper's window has 10x the cycles of mode 2 to drift over."""
    step = value / math.sqrt(held(1.0, phase_error(value, scenario), *PHASE_ERROR_SPAN))
    period = main_period(scenario)
    if period is not None:
        step = min(step, held(value, period, *MAIN_PERIOD_SPAN))
    return step


def time_unit(scenario) -> float:
    """The scenario's impact time over the shipped drops' (1 inside their span of main-body periods): the unit in
    which a rate [1/s] or a duration measured there carries over. 1 for a prescribed pulse."""
    period = main_period(scenario)
    return 1.0 if period is None else held(1.0, period, *MAIN_PERIOD_SPAN)
