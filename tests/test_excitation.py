"""Shock-machine excitation (``excitation.kind = "half-sine"``): the pulse, the scenario keys, and every engine's
response against closed forms.

The closed forms are independent of the FEM: the exact modes of the clamped-free beam with tip mass
(``reference.modes.analytic_modes``, checked here against the static deflection and root moment of a uniformly
accelerated cantilever) and the closed-form response of each mode to a half-sine (``half_sine_mode_response``).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate

from crossval import engines, scenario
from crossval.errors import ScenarioError
from crossval.reference import modes
from crossval.shock import half_sine_srs_undamped

BASE = scenario.load("hao_chen_2015")
BEAM = BASE.beam
T1 = 1.0 / modes.analytic_frequencies(BEAM, 1)[0]
PEAK = 500.0


def pulse_scenario(duration: float, window: float | None = None):
    return BASE.with_overrides({"excitation.kind": "half-sine", "excitation.peak": PEAK,
                                "excitation.duration": duration, "drop.duration": window or duration + 3 * T1})


def test_pulse_kinematics_integrate_to_each_other():
    excitation = pulse_scenario(0.004).excitation
    t = np.linspace(0.0, 0.01, 20001)
    velocity = excitation.velocity_change + integrate.cumulative_trapezoid(excitation.acceleration(t), t, initial=0)
    displacement = integrate.cumulative_trapezoid(excitation.velocity(t), t, initial=0)
    # trapezoid error (h^2 / 12) max|a'| T = 1.2e-8 m/s and 1e-10 m here: 1e-6 is far above it
    assert np.max(np.abs(velocity - excitation.velocity(t))) < 1e-6
    assert np.max(np.abs(displacement - excitation.displacement(t))) < 1e-6
    assert excitation.velocity(0.0) == pytest.approx(2 * PEAK * 0.004 / math.pi, rel=1e-15)
    assert excitation.velocity(0.004) == pytest.approx(0.0, abs=1e-15)


@pytest.mark.parametrize("overrides, key", [
    ({"excitation.kind": "trapezoid"}, "excitation.kind"),
    ({"excitation.kind": "half-sine", "excitation.duration": 0.003}, "excitation.peak"),
    ({"excitation.kind": "half-sine", "excitation.peak": 100.0}, "excitation.duration"),
    ({"excitation.kind": "half-sine", "excitation.peak": 100.0, "excitation.duration": 0.2}, "excitation.duration"),
    ({"excitation.peak": 100.0}, "excitation.peak"),
    ({"excitation.kind": "half-sine", "excitation.peak": 100.0, "excitation.duration": 0.003,
      "drop.gravity_during_impact": True}, "drop.gravity_during_impact"),
])
def test_bad_excitation_is_one_line_naming_the_key(overrides, key):
    with pytest.raises(ScenarioError) as info:
        BASE.with_overrides(overrides)
    message = str(info.value)
    assert message.startswith(key) and "\n" not in message


def test_exact_modes_sum_to_the_static_cantilever():
    """Independent check of ``analytic_modes``: under a uniform acceleration a the modes' static shares sum to the
    cantilever's tip deflection ``a (rho A L^4 / 8 EI + m2 L^3 / 3 EI)`` and root moment ``a (rho A L^2 / 2 + m2 L)``."""
    m = modes.analytic_modes(BEAM, 40)
    share = m["gain"] / m["omega"] ** 2
    ei, line, length = BEAM.bending_stiffness, BEAM.mass_per_length, BEAM.length
    tip = line * length**4 / (8 * ei) + BEAM.tip_mass * length**3 / (3 * ei)
    moment = line * length**2 / 2 + BEAM.tip_mass * length
    # the tip series converges like i^-4 (share 1.5e-16 of the sum at mode 40); the moment like i^-3
    assert np.sum(share * m["tip"]) == pytest.approx(tip, rel=1e-8)
    assert np.sum(share * m["root_curvature"]) * ei == pytest.approx(moment, rel=2e-4)


def _tail_bound(channel: str, first: int, peak_response: float) -> float:
    """Largest relative share of the modes from ``first`` on in a half-sine response: each mode's response is at
    most the half-sine's largest shock amplification (the maximum of its undamped SRS, closed form) times its static
    share; modes beyond 40 add less than the 40th's share times 40 / 3 (the moment series falls like i^-3)."""
    m = modes.analytic_modes(BEAM, 40)
    at = m["tip"] if channel == "tip_rel_disp" else BEAM.bending_stiffness * m["root_curvature"] * (
        BEAM.fibre_distance / BEAM.second_moment)
    share = np.abs(m["gain"] / m["omega"] ** 2 * at)[first - 1:]
    ratio = np.linspace(0.05, 5.0, 4000)  # f T
    amplification = np.max(half_sine_srs_undamped(ratio / 1.0, 1.0, 1.0).maximax)
    assert 1.7 < amplification < 1.8  # the known maximum, 1.77 near f T = 0.8
    return amplification * PEAK * (share.sum() + share[-1] * 40 / 3) / peak_response


@pytest.mark.parametrize("ratio", [0.2, 1.0, 5.0])
def test_fem_follows_the_closed_form_modal_response(ratio):
    """fem against the exact first mode (tolerance: the higher modes' largest possible share) and against eight
    exact modes (tolerance: the ninth mode on, plus fem's accuracy target at its defaults, 1e-4 of the peak: its
    step T / 200 and 16 elements put the histories 2.1e-5 (tip) and 1.0e-3 (stress, the modal tail) apart here)."""
    scn = pulse_scenario(ratio * T1)
    result = engines.get("fem").run(scn)
    t = result.time
    for channel in ("tip_rel_disp", "root_stress"):
        simulated = result.channels[channel]
        peak = np.max(np.abs(simulated))
        first = modes.half_sine_base_response(BEAM, PEAK, ratio * T1, t, count=1)[channel]
        assert np.max(np.abs(simulated - first)) / peak <= _tail_bound(channel, 2, peak)
        eight = modes.half_sine_base_response(BEAM, PEAK, ratio * T1, t, count=8)[channel]
        assert np.max(np.abs(simulated - eight)) / peak <= 1e-4 + _tail_bound(channel, 9, peak)
    # the main body follows the pulse: its acceleration at the samples exactly; its travel through the first-order
    # hold of the pulse, whose end falls inside a step: a velocity error ~ peak h^2 / T (measured 2e-5 of the
    # velocity change), so a travel error growing like it; bounded by fem's 1e-4 target on the velocity
    np.testing.assert_allclose(result.channels["main_acc"], scn.excitation.acceleration(t), atol=1e-12 * PEAK)
    drift = np.abs(result.channels["main_disp"] - scn.excitation.displacement(t))
    assert np.all(drift <= 1e-4 * scn.excitation.velocity_change * t + 1e-15)


def test_long_pulse_approaches_the_static_stress():
    """A pulse 20 beam periods long loads the beam quasi-statically: the peak root stress is the static stress of
    the peak acceleration, within the half-sine's dynamic overshoot for f1 T = 20 (closed form, undamped SRS)."""
    duration = 20 * T1
    result = engines.get("fem").run(pulse_scenario(duration, duration + T1))
    static = PEAK * (BEAM.mass_per_length * BEAM.length**2 / 2 + BEAM.tip_mass * BEAM.length) \
        * BEAM.fibre_distance / BEAM.second_moment
    overshoot = float(half_sine_srs_undamped([20.0 / duration], 1.0, duration).maximax[0])
    assert 1.0 < overshoot < 1.1
    assert result.peak("root_stress").abs == pytest.approx(static * overshoot, rel=5e-3)  # higher modes: 0.3 %


@pytest.mark.parametrize("engine_name", [n for n in engines.names() if n != "fem"])
def test_every_engine_runs_the_pulse_and_its_main_body_follows_it(engine_name):
    engine = engines.get(engine_name)
    ok, why = engine.availability()
    if not ok:
        pytest.skip(why)
    scn = pulse_scenario(T1, 0.012)
    result = engine.run(scn)
    prescribed = scn.excitation.acceleration(result.time)
    # the simulators drive a main body 1e4 times heavier by the known force: the beam's reaction leaves ~1e-7 of
    # the pulse; their explicit steps sample the force at the step's start (Euler: a step's delay, (W h) ~ 1e-3)
    error = np.max(np.abs(result.channels["main_acc"] - prescribed)) / PEAK
    assert error < 2e-3
    reference = engines.get(engines.REFERENCES[engine.CAPABILITIES.kinematics]).run(scn)
    for channel in ("tip_rel_disp", "root_stress"):
        if result.provides(channel):
            tolerance = engine.tolerance(channel)
            assert result.peak(channel).abs == pytest.approx(reference.peak(channel).abs, rel=tolerance.rel), channel
