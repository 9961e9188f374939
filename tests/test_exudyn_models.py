"""The Exudyn Reissner-beam and modal-body engines: peaks against fem, the shear correction of f1, error against the
number of modes, the modal body's construction, options and failures."""

import functools

import numpy as np
import pytest

exudyn = pytest.importorskip("exudyn", reason="exudyn is not installed: the exudyn-gebeam and exudyn-modal engines "
                                              "are unavailable")

from crossval import scenario  # noqa: E402
from crossval.engines.exudyn.gebeam import ExudynGebeamEngine, timoshenko_estimate  # noqa: E402
from crossval.engines.exudyn.modal import ExudynModalEngine, clamped_modes  # noqa: E402
from crossval.engines.fem import FemEngine  # noqa: E402
from crossval.errors import SettingsError  # noqa: E402
from crossval.reference.beam import assemble_beam, translation_vector  # noqa: E402
from crossval.reference.modes import analytic_frequencies, fem_frequencies  # noqa: E402
from crossval.result import COMPARED  # noqa: E402

GEBEAM = ExudynGebeamEngine()
MODAL = ExudynModalEngine()


@functools.lru_cache(maxsize=None)
def _fem(name: str, overrides: tuple = ()):
    return FemEngine().run(scenario.load(name, dict(overrides)))


def _errors(result, reference, channels=COMPARED) -> dict:
    return {c: result.peak(c).value / reference.peak(c).value - 1 for c in channels}


# ------------------------------------------------------------------------------------------------- gebeam
@pytest.mark.parametrize("name", ["hao_chen_2015", "unilateral_e_1000"])
def test_gebeam_peaks_match_fem_within_its_tolerance(name):
    # measured at the defaults: tip_rel_disp / tip_rel_acc / root_stress -0.0054 / -0.019 / -0.0044 % (e = 1000:
    # the geometric nonlinearity the linear fem lacks), +0.0008 / -0.088 / -0.0008 % (baseline)
    errors = _errors(GEBEAM.run(scenario.load(name)), _fem(name))
    for channel, error in errors.items():
        assert abs(error) < GEBEAM.tolerance(channel).rel, (name, channel, error)
    assert abs(errors["tip_rel_disp"]) < 1e-4 and abs(errors["root_stress"]) < 1e-4, errors


@pytest.mark.parametrize("overrides", [{"coupling": "one-way"}, {"drop.gravity_during_impact": True}],
                         ids=["one-way", "gravity"])
def test_gebeam_coupling_and_gravity_options_match_fem(overrides):
    got, ref = GEBEAM.run(scenario.load("hao_chen_2015", overrides)), _fem("hao_chen_2015", tuple(overrides.items()))
    for channel, error in _errors(got, ref).items():
        assert abs(error) < GEBEAM.tolerance(channel).rel, (overrides, channel, error)
    np.testing.assert_allclose(got.peak("main_acc").abs, ref.peak("main_acc").abs, rtol=1e-5)


def test_gebeam_f1_carries_exactly_the_shear_correction(baseline):
    exact = analytic_frequencies(baseline.beam, 3)
    estimate = timoshenko_estimate(baseline.beam, 3)  # rows (shear, rotary inertia)
    # measured at 16 elements: f1 -0.1184 % with both, -0.1067 % shear only; the first-order estimate -0.1186 %
    timoshenko = GEBEAM.modes(baseline, {"shear": "physical", "rotary_inertia": True}, 3) / exact - 1
    shear_only = GEBEAM.modes(baseline, {"shear": "physical"}, 1) / exact[:1] - 1
    assert abs(timoshenko[0] - estimate[0].sum()) < 2e-5, (timoshenko, estimate)
    assert abs(shear_only[0] - estimate[0, 0]) < 2e-5, (shear_only, estimate)
    np.testing.assert_allclose(timoshenko[1:], estimate[1:].sum(axis=1), rtol=0.1)  # first order: f2, f3 within 10 %
    # the default (stiff shear, no rotary inertia) leaves 1/100 of the shear term: the Euler-Bernoulli roots
    default = GEBEAM.modes(baseline, count=5) / analytic_frequencies(baseline.beam, 5) - 1
    assert abs(default[0]) < 2e-5 and np.all(np.abs(default) < 5e-4), default  # measured f1 -8e-6, f5 +2.7e-4


def test_gebeam_clamp_multiplier_converges_faster_than_the_element_moment(baseline):
    ref = _fem("hao_chen_2015").peak("root_stress").value

    def error(n, method):
        got = GEBEAM.run(baseline, {"n_elements": n, "dt": 1e-5, "stress_method": method})
        return abs(got.peak("root_stress").value / ref - 1)

    sizes = (2, 4, 8)
    multiplier = [error(n, "multiplier") for n in sizes]
    torque = [error(n, "torque") for n in sizes]
    assert max(multiplier) < 1e-4, multiplier  # measured 6.5e-5, 7e-6, 1.9e-5
    order = -np.polyfit(np.log(sizes), np.log(torque), 1)[0]
    assert 1.7 < order < 2.3, torque  # the quadratic element's moment at x = 0: ~n^-2 (1.46, 0.36, 0.092 %)


def test_gebeam_model_is_the_documented_one(baseline):
    from crossval.engines.exudyn import gebeam

    settings = GEBEAM.resolve_settings(baseline, {"n_elements": 3})
    model, _ = gebeam._build(baseline, settings)
    mbs = model.mbs
    nodes = [mbs.GetNode(i) for i in range(mbs.systemData.NumberOfNodes())]
    beam_nodes = [i for i, node in enumerate(nodes) if node["nodeType"] == "RigidBody2D"]
    assert len(beam_nodes) == 7 and model.coordinates.shape == (7, 3)  # 3 quadratic elements
    for i in beam_nodes:
        assert list(nodes[i]["initialVelocities"]) == [0.0, baseline.drop.impact_velocity, 0.0]
    objects = [mbs.GetObject(i) for i in range(mbs.systemData.NumberOfObjects())]
    beams = [item for item in objects if item["objectType"] == "BeamGeometricallyExact2D"]
    assert len(beams) == 3 and all(len(item["nodeNumbers"]) == 3 for item in beams)
    kappa = 6 * 1.3 / (7 + 6 * 0.3)
    shear = kappa * baseline.beam.youngs_modulus / 2.6 * baseline.beam.area
    assert beams[0]["shearStiffness"] == pytest.approx(100 * shear, rel=1e-12)
    clamp = [mbs.GetMarker(item["markerNumbers"][1]) for item in objects
             if item["objectType"] == "ConnectorCoordinate"]
    assert [(int(m["nodeNumber"]), m["coordinate"]) for m in clamp] == [(beam_nodes[0], c) for c in gebeam.CLAMP]
    masses = {int(item["nodeNumber"]): item["mass"] for item in objects if item["objectType"] == "MassPoint2D"}
    assert masses == {beam_nodes[0]: baseline.main_body.mass, beam_nodes[-1]: baseline.beam.tip_mass}


# -------------------------------------------------------------------------------------------------- modal
def test_modal_error_falls_with_the_number_of_modes(baseline):
    ref = _fem("hao_chen_2015")
    counts = (1, 2, 4, 8)
    runs = [MODAL.run(baseline, {"n_modes": n, "dt": 1e-5}) for n in counts]
    stress = [abs(_errors(r, ref, ["root_stress"])["root_stress"]) for r in runs]
    # mode-displacement stress recovery misses the truncated modes' quasi-static share of the root moment:
    # measured 5.5, 1.3, 0.31, 0.075 % low, ~n^-2
    assert np.all(np.diff(stress) < 0) and stress[0] > 0.03 and stress[-1] < 1e-3, stress
    assert all(r.peak("root_stress").value < ref.peak("root_stress").value for r in runs)  # always low (unconservative)
    tip = [abs(_errors(r, ref, ["tip_rel_disp"])["tip_rel_disp"]) for r in runs]
    assert tip[0] > 1e-3 and max(tip[1:]) < 1e-4, tip  # 0.13 % with one mode, < 0.005 % from two on
    # mode acceleration (clamp reaction plus the truncated modes' static response): converged with one mode
    fixed = MODAL.run(baseline, {"n_modes": 1, "dt": 1e-5, "stress_recovery": "mode-acceleration"})
    assert abs(_errors(fixed, ref, ["root_stress"])["root_stress"]) < 1e-4  # measured 2.8e-5


@pytest.mark.parametrize("name", ["hao_chen_2015", "tip_mass_10g"])
def test_modal_peaks_match_fem_within_its_tolerance(name):
    # measured at the defaults (4 modes, 5e-6 s): tip_rel_acc -0.044 / -0.11 %, root_stress -0.31 / -0.46 %
    errors = _errors(MODAL.run(scenario.load(name)), _fem(name))
    for channel, error in errors.items():
        assert abs(error) < MODAL.tolerance(channel).rel, (name, channel, error)


@pytest.mark.parametrize("overrides", [{"coupling": "one-way"}, {"drop.gravity_during_impact": True}],
                         ids=["one-way", "gravity"])
def test_modal_coupling_and_gravity_options_match_fem(overrides):
    scn = scenario.load("hao_chen_2015", overrides)
    got = MODAL.run(scn, {"stress_recovery": "mode-acceleration"})
    ref = _fem("hao_chen_2015", tuple(overrides.items()))
    for channel, error in _errors(got, ref).items():
        assert abs(error) < {"tip_rel_acc": 1e-3}.get(channel, 1e-5), (overrides, channel, error)
    np.testing.assert_allclose(got.peak("main_acc").abs, ref.peak("main_acc").abs, rtol=1e-6)


def test_modal_body_holds_the_hermite_beam(baseline):
    # Exudyn's FEM interface reduced the mass points: M_red = I, total mass rho A L + m2, and the frame-mode
    # coupling Phi_t^T M Psi equals E^T M Psi of the Hermite matrices (4 Gauss points per element are exact)
    from crossval.engines.exudyn import modal

    settings = MODAL.resolve_settings(baseline, {"n_modes": 5})
    model, _ = modal._build(baseline, settings)
    mbs, body = model.mbs, model.modal_body
    beam = baseline.beam
    assert mbs.GetObjectParameter(body, "mass") == pytest.approx(beam.beam_mass + beam.tip_mass, rel=1e-13)
    mass, _ = assemble_beam(beam.bending_stiffness, beam.mass_per_length, beam.length, 16, beam.tip_mass)
    coupling = np.asarray(mbs.GetObjectParameter(body, "mPhitTPsi"))
    np.testing.assert_allclose(coupling[1], translation_vector(16) @ mass @ model.basis.shapes, rtol=1e-11)
    assert np.abs(coupling[[0, 2]]).max() == 0.0
    reduced = np.asarray(mbs.GetObjectParameter(body, "massMatrixReduced").Convert2DenseMatrix())
    np.testing.assert_allclose(reduced, np.eye(5), atol=1e-12)
    # its frequencies through Exudyn's eigen solver (frame fixed) are the Hermite FE ones
    np.testing.assert_allclose(MODAL.modes(baseline, {"n_modes": 5}, 5), fem_frequencies(beam, 16, 5), rtol=1e-8)


def test_modal_basis_stress_is_the_mode_clamp_moment(baseline):
    basis = clamped_modes(baseline, 3, 16)
    beam = baseline.beam
    mass, stiffness = assemble_beam(beam.bending_stiffness, beam.mass_per_length, beam.length, 16, beam.tip_mass)
    # a clamped mode in free vibration: the clamp moment is (K - omega^2 M) phi at the root rotation
    moment = (stiffness[1] - basis.omega2[:, None] * mass[1]) @ basis.shapes
    np.testing.assert_allclose(basis.stress, np.diag(moment) * beam.radius / beam.second_moment, rtol=1e-12)


# ------------------------------------------------------------------------------------------- both engines
@pytest.mark.parametrize("engine, settings, match", [
    (GEBEAM, {"solver": "rk44"}, "refused"),
    (GEBEAM, {"shear": "soft"}, "must be one of"),
    (MODAL, {"n_modes": 40}, "raise fe_elements"),
    (MODAL, {"dt": 0.01}, "does not resolve the first beam period"),
])
def test_bad_settings_are_one_line_settings_errors(baseline, engine, settings, match):
    with pytest.raises(SettingsError, match=match) as info:
        engine.run(baseline, settings)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("engine", [GEBEAM, MODAL], ids=lambda e: e.name)
def test_symbolic_and_python_user_functions_agree(engine):
    scn = scenario.load("unilateral_baseline")  # the unilateral law exercises max(y1, 0)
    settings = {"dt": 1e-5}
    symbolic, python = engine.run(scn, settings), engine.run(scn, {**settings, "user_function": "python"})
    assert symbolic.settings["user_function_used"] == "symbolic"
    for channel, values in symbolic.channels.items():
        np.testing.assert_allclose(values, python[channel], rtol=1e-9, atol=1e-12 * np.abs(values).max(),
                                   err_msg=channel)


def test_modal_refuses_more_modes_than_it_keeps(baseline):
    with pytest.raises(SettingsError, match="raise n_modes"):
        MODAL.modes(baseline, count=5)


def test_no_files_and_no_console_output(baseline, tmp_path, monkeypatch, capfd):
    monkeypatch.chdir(tmp_path)
    GEBEAM.run(baseline, {"n_elements": 2, "dt": 2e-5})
    MODAL.run(baseline, {"n_modes": 2, "dt": 2e-5})
    MODAL.modes(baseline, count=2)
    assert list(tmp_path.iterdir()) == []
    assert capfd.readouterr() == ("", "")
    assert exudyn.config.printToConsole
