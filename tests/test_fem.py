"""The fem reference: convergence (observed order), energy, coupling, contact and the paper's trends."""

import numpy as np
import pytest

from crossval import engines, scenario
from crossval.engines.fem import auto_time_step
from crossval.reference.fem import mechanical_energy, solve_fem
from crossval.result import COMPARED


def _peaks(out, channels=COMPARED):
    return np.array([out[c][np.argmax(np.abs(out[c]))] for c in channels])


def _order(steps, errors):
    return np.polyfit(np.log(steps), np.log(errors), 1)[0]


def _trajectory_errors(scn, integrator, channels):
    """Max deviation over the window from a 16x finer run, relative to the channel's peak, for 3 steps."""
    fine_steps = 20000
    ref = solve_fem(scn, 12, scn.drop.duration / fine_steps, integrator=integrator)
    steps, errors = [], []
    for n in (625, 1250, 2500):
        out = solve_fem(scn, 12, scn.drop.duration / n, integrator=integrator)
        stride = fine_steps // n
        errors.append([np.max(np.abs(out[c] - ref[c][::stride])) / np.max(np.abs(ref[c])) for c in channels])
        steps.append(scn.drop.duration / n)
    return np.array(steps), np.array(errors)


def test_modal_integrator_is_second_order_in_time(baseline):
    channels = ("main_disp", "tip_rel_disp", "root_stress", "tip_rel_acc")
    steps, errors = _trajectory_errors(baseline, "modal", channels)
    for j, name in enumerate(channels):
        assert 1.8 < _order(steps, errors[:, j]) < 2.4, (name, errors[:, j])


def test_newmark_is_second_order_on_the_main_body(baseline):
    # Newmark's beam-mode period error (omega h)^2/12 dominates the stress/acceleration at these steps (a
    # pre-asymptotic phase error), which is why the modal integrator is the default; y1 shows the order
    steps, errors = _trajectory_errors(baseline, "newmark", ("main_disp",))
    assert 1.8 < _order(steps, errors[:, 0]) < 2.2, errors[:, 0]


@pytest.mark.parametrize("name, overrides",
                         [pytest.param(n, {}, marks=[pytest.mark.slow] if n == "physical_drop" else [])  # 0.6 s window
                          for n in scenario.list_scenarios()] + [("hao_chen_2015", {"beam.tip_mass": 0.0})])
def test_default_settings_converge_peaks_to_0p1_percent(name, overrides):
    """Defaults vs a 6x finer mesh and 4x finer step: the accuracy class the comparisons need, < 0.1 % on the three peaks. The case without
    a tip mass is the hardest: its tip acceleration is carried by the higher modes."""
    scn = scenario.load(name, overrides)
    default = engines.get("fem").run(scn)
    fine = solve_fem(scn, 96, auto_time_step(scn) / 4)
    got = np.array([default.peak(c).value for c in COMPARED])
    err = np.abs(got / _peaks(fine) - 1)
    assert np.all(err < 1e-3), dict(zip(COMPARED, err))


def test_mesh_refinement_converges(baseline):
    dt = auto_time_step(baseline)
    peaks = {n: _peaks(solve_fem(baseline, n, dt)) for n in (3, 6, 12, 24)}
    change = [np.max(np.abs(peaks[n] / peaks[24] - 1)) for n in (3, 6, 12)]
    assert change[0] > change[2] and change[2] < 1e-4, change


def test_energy_is_conserved_at_second_order(baseline):
    """Undamped bilateral system without gravity: the mechanical energy is an invariant."""
    drifts = []
    for n_steps in (2500, 5000):
        out = solve_fem(baseline, 12, baseline.drop.duration / n_steps, keep_state=True)
        energy = mechanical_energy(baseline, 12, out)
        assert energy[0] == pytest.approx(0.5 * (baseline.main_body.mass + baseline.beam.beam_mass
                                                 + baseline.beam.tip_mass) * baseline.drop.impact_velocity**2)
        drifts.append((energy.max() - energy.min()) / energy[0])
    assert drifts[1] < 1e-6, drifts
    assert 1.8 < np.log2(drifts[0] / drifts[1]) < 2.2, drifts


def test_one_way_and_two_way_differ_slightly_with_the_right_sign(baseline):
    """Two-way adds the beam's inertia to the main body: for a hardening cushion the peak deceleration
    F(A)/M falls as M grows (A ~ M^(1/4), F ~ A^3), so two-way peaks are lower, by ~0.2 % (PHYSICS.md)."""
    two = _peaks(solve_fem(baseline, 12, 1e-5))
    one = _peaks(solve_fem(baseline.with_overrides({"coupling": "one-way"}), 12, 1e-5))
    rel = two / one - 1
    assert -0.003 < rel[0] < -0.0005 and -0.003 < rel[2] < -0.0005, rel


def test_unilateral_equals_bilateral_until_rebound(baseline):
    """PHYSICS.md: both contact models agree until the rebound at about 31.9 ms."""
    bilateral = solve_fem(baseline, 12, 1e-5)
    unilateral = solve_fem(baseline.with_overrides({"cushion.contact": "unilateral"}), 12, 1e-5)
    apart = np.nonzero(np.abs(unilateral["main_disp"] - bilateral["main_disp"]) > 1e-12)[0][0]
    assert bilateral["time"][apart] == pytest.approx(31.9e-3, abs=0.2e-3)
    # after the rebound the package flies free while the bilateral cushion pulls it back
    assert np.max(np.abs(unilateral["main_disp"] - bilateral["main_disp"])) > 1e-3


def test_paper_trends_and_allowable_stress(baseline):
    """Section 3: all three peaks rise with the tip mass and with e; at e = 1000 N/cm^3 the root stress
    exceeds the 150 MPa allowable (and the baseline does not)."""
    fem = engines.get("fem")
    by_mass = [np.abs([fem.run(baseline.with_overrides({"beam.tip_mass": m})).peak(c).value for c in COMPARED])
               for m in (0.01, 0.02, 0.03, 0.04)]
    by_e = [np.abs([fem.run(baseline.with_overrides({"cushion.e": e * 1e6})).peak(c).value for c in COMPARED])
            for e in (72, 216, 500, 1000)]
    assert np.all(np.diff(by_mass, axis=0) > 0) and np.all(np.diff(by_e, axis=0) > 0)
    assert by_e[0][2] < baseline.beam.allowable_stress < by_e[-1][2]


def test_profiles_along_the_beam(baseline):
    result = engines.get("fem").run(baseline, {"profile_every": 10})
    prof = result.profiles
    assert prof.rel_disp.shape == (len(prof.time), 17)
    np.testing.assert_array_equal(prof.rel_disp[:, 0], 0.0)
    np.testing.assert_allclose(prof.rel_disp[:, -1], result["tip_rel_disp"][::10])
    # the relative displacement is largest at the tip and the stress at the clamp (paper Fig. 4)
    assert np.argmax(np.abs(prof.rel_disp).max(axis=0)) == 16
    assert np.argmax(np.abs(prof.stress).max(axis=0)) == 0


def test_one_way_main_body_reaches_the_duffing_amplitude(baseline):
    """One-way (eq. 36): the main body is a lone Duffing oscillator, its peak the energy-balance amplitude.
    Tolerance: sampling a smooth peak at step h costs ~(omega h)^2 / 8 ~ 1e-7, plus the integrator's O(h^2)."""
    from crossval.reference.modes import duffing_amplitude

    scn = baseline.with_overrides({"coupling": "one-way"})
    amplitude = duffing_amplitude(scn.main_body.mass, scn.cushion.k0, scn.cushion.e, scn.drop.impact_velocity)
    assert engines.get("fem").run(scn).peak("main_disp").abs == pytest.approx(amplitude, rel=1e-6)
