"""chain-exact: the MuJoCo engine's hinge chain solved exactly, against MuJoCo, physics and fem-nl.

Tolerances and where they come from:
- twin of the calibration: the analytic mass matrix against ``mj_fullM`` (round-off, measured 1e-15) and the
  stiffness rules through it (the eigenvectors of the f1f2 rule amplify round-off: measured 3.6e-10 worst at
  N = 17), so 1e-9 on the springs and 1e-10 on M and K;
- the f1f2-matched rule matches f1 and f2 by construction: 1e-9 (the eigen-solve's round-off);
- energy of the undamped drop without gravity: each step's error is below rtol = 1e-10 of the state's scale,
  measured drift ``ENERGY_DRIFT`` over the window;
- MuJoCo approaching the exact chain as its step falls (rk4: fourth order), numbers measured in
  :func:`test_mujoco_converges_to_the_exact_chain`;
- against fem-nl: the mujoco engine's own claim, the same discrete model;
- rtol tightened 100x, and the GCI's u_num over rtol / 100, rtol / 10, rtol: the engine's stated
  ``RTOL_UNCERTAINTY``; the u_num must cover the distance to MuJoCo's rk4 at a tiny step (an independent integrator
  of the same chain).
"""

from __future__ import annotations

import numpy as np
import pytest

from crossval import engines, scenario
from crossval.engines.chain_exact import RTOL_UNCERTAINTY, ChainExactEngine
from crossval.reference import chain
from crossval.reference.modes import analytic_frequencies
from crossval.testing import check_engine

BEAM_CHANNELS = ("tip_rel_disp", "tip_rel_acc", "root_stress")
#: bound on the relative drift of the undamped drop's energy over a 0.02 s window at rtol 1e-10: measured 4.9e-15
#: (1.2e-14 at rtol 1e-12: round-off), the bound leaves room for another BLAS's summation order
ENERGY_DRIFT = 1e-12


@pytest.fixture(scope="module")
def baseline_scenario():
    return scenario.load("hao_chen_2015")


@pytest.fixture(scope="module")
def tight(baseline_scenario):
    """chain-exact on the baseline at rtol 1e-12 (the exact chain to ~1e-8 on the peaks; ~35 s)."""
    return ChainExactEngine().run(baseline_scenario, {"rtol": 1e-12})


def _relative(run, reference, channel) -> float:
    return abs(run.peak(channel).value - reference.peak(channel).value) / abs(reference.peak(channel).value)


# ---------------------------------------------------------------------------------------------- twins
@pytest.mark.parametrize("links", [4, 10, 17])
@pytest.mark.parametrize("rotary_inertia", [False, True])
def test_calibration_and_matrices_equal_mujocos(baseline_scenario, links, rotary_inertia):
    pytest.importorskip("mujoco", reason="the mujoco package is not installed: no MuJoCo chain to compare with")
    from crossval.engines.mujoco import chain as mujoco_chain

    beam = baseline_scenario.beam
    for rule in chain.STIFFNESS_RULES:
        ours, theirs = chain.calibrate(beam, links, rule, rotary_inertia), mujoco_chain.calibrate(
            beam, links, rule, rotary_inertia)
        assert ours.rule == theirs.rule
        np.testing.assert_allclose(ours.scale, theirs.scale, rtol=1e-9, err_msg=f"{rule} scale")
        np.testing.assert_allclose(ours.hinge_stiffness, theirs.hinge_stiffness, rtol=1e-9, err_msg=f"{rule} hinges")
        np.testing.assert_allclose(ours.tendon_stiffness, theirs.tendon_stiffness, rtol=1e-9, err_msg=f"{rule} tendon")
        np.testing.assert_allclose(np.asarray(ours.tendon_coef), np.asarray(theirs.tendon_coef), rtol=0, atol=1e-9,
                                   err_msg=f"{rule} tendon coefficients (max |c| = 1)")
        mass, stiffness = chain.chain_matrices(beam, links, rotary_inertia, ours)
        mj_mass, mj_stiffness = mujoco_chain.chain_matrices(
            mujoco_chain._compile(mujoco_chain.chain_spec(beam, links, rotary_inertia, theirs)))
        np.testing.assert_allclose(mass, mj_mass, rtol=0, atol=1e-10 * np.abs(mj_mass).max(), err_msg=f"{rule} M")
        np.testing.assert_allclose(stiffness, mj_stiffness, rtol=0, atol=1e-10 * np.abs(mj_stiffness).max(),
                                   err_msg=f"{rule} K")


# ---------------------------------------------------------------------------------------------- physics
@pytest.mark.parametrize("name", ["hao_chen_2015", "tip_mass_40g", "rectangular_strip"])
def test_f1f2_matched_chain_has_the_analytic_first_two_frequencies(name):
    scn = scenario.load(name)
    np.testing.assert_allclose(ChainExactEngine().modes(scn, count=2), analytic_frequencies(scn.beam, 2), rtol=1e-9)


def _energy(scn, raw) -> np.ndarray:
    """Kinetic + spring + cushion energy from the samples, the kinetic part from the mass points' velocities (the
    kinematics, not the solver's mass matrix)."""
    beam, links = scn.beam, raw["angle"].shape[1]
    h, link_mass, inertia = beam.length / links, *chain.link_properties(beam, links, False)
    phi, rate = np.cumsum(raw["angle"], axis=1), np.cumsum(raw["rate"], axis=1)
    # velocities of each link's unit vector times h, then of the hinges (clamp first) and the link centres
    step_x, step_w = -h * np.sin(phi) * rate, h * np.cos(phi) * rate
    hinge_x = np.concatenate([np.zeros((phi.shape[0], 1)), np.cumsum(step_x, axis=1)], axis=1)
    hinge_w = np.concatenate([np.zeros((phi.shape[0], 1)), np.cumsum(step_w, axis=1)], axis=1)
    centre_x, centre_w = hinge_x[:, :-1] + step_x / 2, hinge_w[:, :-1] + step_w / 2 + raw["y1_rate"][:, None]
    tip_x, tip_w = hinge_x[:, -1], hinge_w[:, -1] + raw["y1_rate"]
    kinetic = (0.5 * scn.main_body.mass * raw["y1_rate"] ** 2
               + 0.5 * link_mass * np.sum(centre_x**2 + centre_w**2, axis=1) + 0.5 * inertia * np.sum(rate**2, axis=1)
               + 0.5 * beam.tip_mass * (tip_x**2 + tip_w**2))
    stiffness = chain.stiffness_matrix(chain.calibrate(beam, links, "f1f2-matched", False))
    springs = 0.5 * np.einsum("ti,ij,tj->t", raw["angle"], stiffness, raw["angle"])
    y1, cushion = raw["y1"], scn.cushion
    return kinetic + springs + 0.5 * cushion.k0 * y1**2 + 0.25 * cushion.e * y1**4


def test_undamped_drop_conserves_energy(baseline_scenario):
    scn = baseline_scenario.with_overrides({"drop.duration": 0.02})  # past the deepest compression
    assert not scn.beam.damping_ratio and not scn.drop.gravity_during_impact and scn.cushion.contact == "bilateral"
    cushion = scn.cushion
    raw = chain.solve_chain(scn, 10, chain.calibrate(scn.beam, 10, "f1f2-matched", False), False,
                            scn.main_body.mass, lambda t, y1, y1_t: cushion.force(y1, y1_t))
    energy = _energy(scn, raw)
    assert energy[0] == pytest.approx(0.5 * (scn.main_body.mass + scn.beam.beam_mass + scn.beam.tip_mass)
                                      * scn.initial_velocity**2, rel=1e-14)
    drift = np.max(np.abs(energy - energy[0])) / energy[0]
    assert drift < ENERGY_DRIFT, f"energy drifts by {drift:.3g} of itself"
    # the beam does take energy: the conservation is not that of a rigid body
    assert np.max(0.5 * np.einsum("ti,ij,tj->t", raw["angle"], chain.stiffness_matrix(
        chain.calibrate(scn.beam, 10, "f1f2-matched", False)), raw["angle"])) > 1e-6 * energy[0]


# ---------------------------------------------------------------------------------------------- accuracy
@pytest.mark.slow
def test_rtol_tightened_100x_moves_peaks_within_the_stated_uncertainty(baseline_scenario, tight):
    default = ChainExactEngine().run(baseline_scenario, {"rtol": 1e-10})
    for channel in BEAM_CHANNELS:
        assert _relative(default, tight, channel) < RTOL_UNCERTAINTY, channel


@pytest.mark.slow
def test_mujoco_converges_to_the_exact_chain(baseline_scenario, tight):
    """MuJoCo's rk4 at dt = 1e-6 and 2.5e-7 s (same links, rule, inertia) against the exact chain.

    Measured relative peak errors (tip_rel_disp, tip_rel_acc, root_stress): 2.6e-12, 5.6e-6, 3.5e-9 at 1e-6 s;
    2.8e-13, 5.2e-9, 1.7e-11 at 2.5e-7 s (fourth order on the acceleration: 5.6e-6 / 5.2e-9 ~ 4^5, its peak's
    sample moving too).  Euler (symplectic, first order) is 3.6e-5 and 6.0e-6 on tip_rel_acc.  So the error falls
    with the step and ends below 1e-4 (the same chain sampled at the same instants)."""
    pytest.importorskip("mujoco", reason="the mujoco package is not installed")
    errors = {}
    for dt in (1e-6, 2.5e-7):
        run = engines.get("mujoco").run(baseline_scenario, {"integrator": "rk4", "dt": dt})
        errors[dt] = {channel: _relative(run, tight, channel) for channel in BEAM_CHANNELS}
    for channel in BEAM_CHANNELS:
        coarse, fine = errors[1e-6][channel], errors[2.5e-7][channel]
        assert fine <= coarse or fine < 1e-8, f"{channel}: {coarse:.3g} at 1e-6 s, {fine:.3g} at 2.5e-7 s"
        assert fine < 1e-4, f"{channel}: {fine:.3g} at 2.5e-7 s"


def test_its_gci_bounds_its_error_against_an_independent_integrator(baseline_scenario):
    """u_num of the default run (the GCI over rtol 1e-12, 1e-11 and the run's 1e-10) covers the run's distance
    from MuJoCo's rk4 at dt = 2.5e-7 s (the same chain by another integrator: 5.2e-9 from rtol 1e-12 on every
    peak) on each beam peak, and stays within the stated ``RTOL_UNCERTAINTY``. Measured: u_rel 2.1e-7, 6.0e-6,
    4.7e-7 (tip_rel_disp, tip_rel_acc, root_stress; mostly the sampled peak's deficit), distances 3e-13, 9.8e-7,
    4e-10."""
    pytest.importorskip("mujoco", reason="the mujoco package is not installed")
    from conftest import default_run

    from crossval.uncertainty import reference_uncertainty

    run = default_run("chain-exact", "hao_chen_2015")
    uncertainty = reference_uncertainty("chain-exact", baseline_scenario, fine=run)
    independent = engines.get("mujoco").run(baseline_scenario, {"integrator": "rk4", "dt": 2.5e-7})
    for channel in BEAM_CHANNELS:
        u = uncertainty[channel]
        assert abs(run.peak(channel).abs - independent.peak(channel).abs) <= u.u, (channel, u.line())
        assert u.u_rel < RTOL_UNCERTAINTY, (channel, u.line())


def test_within_mujocos_claim_of_fem_nl():
    """The same discrete model as mujoco: its claimed accuracy against fem-nl holds for the exact chain."""
    from conftest import default_run

    claims = engines.get("mujoco").TOLERANCES
    ours, reference = default_run("chain-exact", "hao_chen_2015"), default_run("fem-nl", "hao_chen_2015")
    for channel in BEAM_CHANNELS:
        assert _relative(ours, reference, channel) < claims[channel].rel, channel


def test_meets_the_engine_protocol():
    check_engine(ChainExactEngine)
