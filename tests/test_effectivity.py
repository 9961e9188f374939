"""Effectivity of the references' numerical uncertainty, ``eff = u_num / |actual error|`` (issue 23, item 3).

``u_num`` is what ``crossval.uncertainty.reference_uncertainty`` publishes for each compared peak (tip_rel_disp,
tip_rel_acc, root_stress) at the default settings of ``fem`` and ``fem-nl``; the actual error is measured against
answers that do not come from the code under test:

* prescribed half-sine pulses of f1 T = 0.1, 0.5, 1, 2, 5 and 20 (f1 the first beam frequency): the exact modes of
  the clamped-free beam with tip mass (``reference.modes.analytic_modes``, checked in tests/test_excitation.py)
  with each mode's closed-form half-sine response; the static (mode-acceleration) correction makes the series
  converge fast: 80 and 160 modes agree to 2e-9 of every peak (measured), 60 are used. The continuous peak is found
  by a dense scan and a bounded search. fem at 100 g; fem-nl at 1 g, where its geometric nonlinearity, ~(w/L)^2,
  is 5e-11 of the peaks (at 100 g it is ~5e-5, larger than fem-nl's numerical error: the linear modes are then not
  its exact answer);
* the e = 0 (linear, bilateral cushion) drop of the baseline, fem only: a fem run converged far beyond the default
  (96 elements, dt / 8) -- independently converged, not a closed form: the coupled continuous system's modes were
  not derived here. Its own error is taken as twice its distance to 64 elements at dt / 8 (2e-8 of the displacement
  and stress peaks, 2e-6 of the acceleration's, measured).

Tolerances. The band 1 <= eff <= 3 is the issue's requirement (safe, and at most Roache's fallback factor 3 above
the error). It is asserted for every estimate that ``gci`` reports as ``asymptotic`` (observed order trusted, or
the round-off floor) whose error is above the floor (``PEAK_REL_FLOOR`` = 1e-6 of the peak, measured: below it the
errors stop falling with refinement); below the floor only safety is asserted (no ratio is meaningful). Estimates
that are not asymptotic (fallback order, half-range of an oscillating sequence, divergent) must say so
(``asymptotic`` False, "bound" in the note) and must still be safe: on these cases they are 1.1 to 350 times the
error (docs/physics.md, "Effectivity of u_num"). The exact answers' own errors (1e-8 of the peak, or the converged
run's) are added on the side that makes each assertion harder to pass.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import optimize

from crossval import engines, scenario
from crossval.reference import modes
from crossval.uncertainty import reference_uncertainty, vertex_peak

pytestmark = pytest.mark.slow

BASE = scenario.load("hao_chen_2015")
BEAM = BASE.beam
T1 = 1.0 / modes.analytic_frequencies(BEAM, 1)[0]
CHANNELS = ("tip_rel_disp", "tip_rel_acc", "root_stress")
RATIOS = (0.1, 0.5, 1.0, 2.0, 5.0, 20.0)
PEAKS = {"fem": 981.0, "fem-nl": 9.81}  # 100 g; 1 g for fem-nl (linear to 5e-11)
EXACT_REL = 1e-8  #: the modal answer's error: 80 vs 160 modes differ by <= 2e-9 (measured), 60 used
MODES = 60


def exact_pulse(peak: float, duration: float, t) -> dict[str, np.ndarray]:
    """Base half-sine ``y1_tt = -peak sin(pi t / T)``: the exact quasi-static response plus each exact mode's dynamic
    remainder ``d_i = q_i - gain_i f / omega_i^2`` (``q_i`` in closed form); ``w_tt(L) = -sum phi_i(L) omega_i^2
    d_i`` (from ``q'' = gain f - omega^2 q``, exact per mode)."""
    m = modes.analytic_modes(BEAM, MODES, 1024)
    t = np.asarray(t, dtype=float)
    f = np.where(t <= duration, peak * np.sin(math.pi * np.clip(t, 0.0, duration) / duration), 0.0)
    ei, line, length = BEAM.bending_stiffness, BEAM.mass_per_length, BEAM.length
    tip = f * (line * length**4 / (8 * ei) + BEAM.tip_mass * length**3 / (3 * ei))
    curvature = f * (line * length**2 / 2 + BEAM.tip_mass * length) / ei
    acc = np.zeros_like(t)
    for omega, gain, at_tip, at_root in zip(m["omega"], m["gain"], m["tip"], m["root_curvature"]):
        q, _ = modes.half_sine_mode_response(omega, gain * peak, duration, t)
        d = q - gain * f / omega**2
        tip += at_tip * d
        curvature += at_root * d
        acc -= at_tip * omega**2 * d
    return {"tip_rel_disp": tip, "tip_rel_acc": acc,
            "root_stress": -BEAM.youngs_modulus * BEAM.fibre_distance * curvature}


def continuous_peak(func, end: float, points: int) -> float:
    """max |func| on [0, end]: a dense scan, then a bounded search between the best sample's neighbours."""
    t = np.linspace(0.0, end, points)
    v = np.abs(func(t))
    i = int(np.argmax(v))
    lo, hi = t[max(i - 1, 0)], t[min(i + 1, points - 1)]
    res = optimize.minimize_scalar(lambda s: -abs(float(func(np.array([s]))[0])), bounds=(lo, hi),
                                   method="bounded", options={"xatol": 1e-15})
    return float(max(v[i], -res.fun))


def check(u, error: float, exact: float, exact_error: float, floor: float, where: str) -> None:
    """The assertions of the module docstring on one NumericalUncertainty ``u``."""
    assert u.u >= abs(error) + exact_error, f"{where}: unsafe, u = {u.u:.3g} < |error| = {abs(error):.3g} ({u})"
    if u.asymptotic and abs(error) - exact_error > floor * abs(exact):
        eff = u.u / (abs(error) - exact_error)
        assert eff <= 3.0, f"{where}: eff = {eff:.3g} > 3 on an asymptotic estimate ({u})"
    if not u.asymptotic:
        assert "bound" in u.note, f"{where}: a non-asymptotic u must say it is a bound ({u.note})"


@pytest.mark.parametrize("engine_name", ["fem", "fem-nl"])
@pytest.mark.parametrize("ratio", RATIOS)
def test_pulse_effectivity(engine_name, ratio):
    peak, duration = PEAKS[engine_name], ratio * T1
    window = duration + (3 * T1 if ratio <= 5 else T1)
    scn = BASE.with_overrides({"excitation.kind": "half-sine", "excitation.peak": peak,
                               "excitation.duration": duration, "drop.duration": window})
    uncertainty = reference_uncertainty(engine_name, scn)
    floor = engines.get(engine_name).PEAK_REL_FLOOR
    for channel in CHANNELS:
        exact = continuous_peak(lambda s: exact_pulse(peak, duration, s)[channel], window, 60001)
        u = uncertainty[channel]
        check(u, u.value - exact, exact, EXACT_REL * exact, floor, f"{engine_name} f1T={ratio} {channel}")


def test_linear_cushion_drop_effectivity_fem():
    scn = BASE.with_overrides({"cushion.e": 0.0})
    engine = engines.get("fem")
    uncertainty = reference_uncertainty("fem", scn)
    dt = engine.refinement_levels(scn, engine.resolve_settings(scn, None))[0][0]["dt"]
    finest, check_run = (engine.run(scn, {"n_elements": n, "dt": dt / 8}) for n in (96, 64))
    for channel in CHANNELS:
        exact = vertex_peak(finest.time, finest.channels[channel])
        exact_error = 2 * abs(exact - vertex_peak(check_run.time, check_run.channels[channel])) + EXACT_REL * exact
        u = uncertainty[channel]
        check(u, u.value - exact, exact, exact_error, engine.PEAK_REL_FLOOR, f"fem e=0 drop {channel}")
