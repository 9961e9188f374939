"""Exudyn engine: frequencies against the analytic roots, peaks against fem, root-stress convergence, failures."""

import functools

import numpy as np
import pytest

exudyn = pytest.importorskip("exudyn", reason="exudyn is not installed: the exudyn engine is unavailable")

from crossval import engines, scenario  # noqa: E402
from crossval.errors import EngineFailure, SettingsError  # noqa: E402
from crossval.reference.modes import analytic_frequencies  # noqa: E402
from crossval.result import COMPARED  # noqa: E402

ENGINE = engines.get("exudyn")
#: the engine's peak tolerances against the reference; measured worst at defaults over models/: 0.008 %, 0.10 %, 0.005 %
PEAK_RTOL = {"tip_rel_disp": 1e-3, "tip_rel_acc": 3e-3, "root_stress": 1e-3}
#: frequencies 1-3 within 0.05 % at defaults (measured worst 0.042 %, mode 3, 8 elements)
FREQUENCY_RTOL = 5e-4


def _order(counts, errors):
    """Observed convergence order p of ``error ~ n^-p`` over element counts ``n``."""
    return -np.polyfit(np.log(counts), np.log(errors), 1)[0]


@functools.lru_cache(maxsize=None)
def _fem(name: str, overrides: tuple = ()):
    return engines.get("fem").run(scenario.load(name, dict(overrides)))


def test_available_with_version():
    ok, info = ENGINE.availability()
    assert ok and info == f"exudyn {exudyn.__version__}"
    assert ENGINE.versions()["exudyn"] == exudyn.__version__


def test_frequencies_converge_with_element_count(baseline):
    exact = analytic_frequencies(baseline.beam, 5)
    sizes = (4, 8, 16)
    errors = np.array([np.abs(ENGINE.modes(baseline, {"n_elements": n}, 5) / exact - 1) for n in sizes])
    default = np.abs(ENGINE.modes(baseline, count=3) / exact[:3] - 1)
    assert np.all(default < FREQUENCY_RTOL), default
    assert np.all(np.diff(errors[:, :3], axis=0) < 0), errors[:, :3]
    # cubic Hermite in position: frequency error ~ n^-4 (measured 3.9-4.0 for modes 1-3)
    for mode in range(3):
        assert 3.5 < _order(sizes, errors[:, mode]) < 4.5, (mode + 1, errors[:, mode])
    # the axial mode (7.2 kHz, between bending 3 and 4) must not be taken for bending mode 4
    assert np.all(errors[1] < 1e-2), errors[1]


def test_model_is_the_documented_one(baseline):
    # exudyn.beams lays out the beam: its nodes must all start at v0, its cables carry the integration flag and
    # its only ground constraints are the clamp's (root x and slope_y); the point masses sit on root and tip
    from crossval.engines.exudyn import cable

    settings = ENGINE.resolve_settings(baseline, {"n_elements": 3, "reduced_integration": True})
    model, _ = cable._build(baseline, settings)
    mbs = model.mbs
    nodes = [mbs.GetNode(i) for i in range(mbs.systemData.NumberOfNodes())]
    beam_nodes = [i for i, node in enumerate(nodes) if node["nodeType"] == "Point2DSlope1"]
    assert len(beam_nodes) == 4 and model.coordinates.shape == (4, 4)
    for i in beam_nodes:
        assert list(nodes[i]["initialVelocities"]) == [0.0, baseline.drop.impact_velocity, 0.0, 0.0]
    objects = [mbs.GetObject(i) for i in range(mbs.systemData.NumberOfObjects())]
    cables = [item for item in objects if item["objectType"] == "ANCFCable2D"]
    assert len(cables) == 3 and all(item["useReducedOrderIntegration"] for item in cables)
    clamp = [mbs.GetMarker(item["markerNumbers"][1]) for item in objects
             if item["objectType"] == "ConnectorCoordinate"]
    assert [(int(m["nodeNumber"]), m["coordinate"]) for m in clamp] == [(beam_nodes[0], c) for c in cable.CLAMP]
    masses = {int(item["nodeNumber"]): item["mass"] for item in objects if item["objectType"] == "MassPoint2D"}
    assert masses == {beam_nodes[0]: baseline.main_body.mass, beam_nodes[-1]: baseline.beam.tip_mass}


# the peaks against the reference of the engine's kinematics (fem-nl) on every shipped scenario, within the engine's
# declared tolerances: tests/test_engines.py


@pytest.mark.parametrize("overrides", [{"coupling": "one-way"}, {"drop.gravity_during_impact": True}],
                         ids=["one-way", "gravity"])
def test_coupling_and_gravity_options_match_fem(overrides):
    got = ENGINE.run(scenario.load("hao_chen_2015", overrides))
    ref = _fem("hao_chen_2015", tuple(overrides.items()))
    for channel in COMPARED:
        np.testing.assert_allclose(got.peak(channel).value, ref.peak(channel).value, rtol=PEAK_RTOL[channel],
                                   err_msg=f"{overrides}: {channel} peak against fem")
    np.testing.assert_allclose(got.peak("main_acc").abs, ref.peak("main_acc").abs, rtol=1e-5)


def test_root_stress_multiplier_converges_faster_than_curvature(baseline):
    ref = _fem("hao_chen_2015").peak("root_stress").value
    sizes = (2, 4, 8)

    def error(n, method):
        got = ENGINE.run(baseline, {"n_elements": n, "dt": 1e-5, "stress_method": method})
        return abs(got.peak("root_stress").value / ref - 1)

    multiplier = [error(n, "multiplier") for n in sizes]
    curvature = [error(n, "curvature") for n in sizes]
    assert max(multiplier) < 2e-4, multiplier  # the clamp reaction is exact up to the time step (measured 4e-5)
    assert 1.7 < _order(sizes, curvature) < 2.3, curvature  # element curvature at x = 0: ~ n^-2


def test_symbolic_and_python_user_functions_agree():
    scn = scenario.load("unilateral_baseline")  # the unilateral law exercises max(y1, 0)
    symbolic, python = ENGINE.run(scn), ENGINE.run(scn, {"user_function": "python"})
    assert symbolic.settings["user_function_used"] == "symbolic"
    for channel, values in symbolic.channels.items():
        np.testing.assert_allclose(values, python[channel], rtol=1e-12, atol=0, err_msg=channel)


def test_relative_acceleration_is_insensitive_to_newton_tolerance(baseline):
    # tip_rel_acc is tip minus root acceleration: Newton's residual must not leak into the small difference
    loose, tight = (ENGINE.run(baseline, {"newton_tolerance": tol}).peak("tip_rel_acc").value for tol in (1e-5, 1e-7))
    assert abs(loose / tight - 1) < 1e-5, (loose, tight)


def test_newton_failure_is_an_engine_failure(baseline):
    # below ~1e-8 the residual cannot drop under round-off of the axial stiffness: Newton fails at step 2
    with pytest.raises(EngineFailure, match="SolveDynamic terminated .* Newton did not converge"):
        ENGINE.run(baseline, {"newton_tolerance": 1e-12})
    outcome = engines.run_safely("exudyn", baseline, {"newton_tolerance": 1e-12})
    assert not outcome.ok and "Newton did not converge" in outcome.error


@pytest.mark.parametrize("settings, match", [
    ({"solver": "rk44"}, "refused"),
    ({"spectral_radius": 1.5}, r"\(0, 1\]"),
    ({"dt": 0.01}, "does not resolve the first beam period"),
    ({"dt": 1.0}, "exceeds the window"),
    ({"n_elemnts": 8}, "did you mean 'n_elements'"),
])
def test_bad_settings_are_one_line_settings_errors(baseline, settings, match):
    with pytest.raises(SettingsError, match=match) as info:
        ENGINE.run(baseline, settings)
    assert "\n" not in str(info.value)


def test_no_files_and_no_console_output(baseline, tmp_path, monkeypatch, capfd):
    monkeypatch.chdir(tmp_path)
    ENGINE.run(baseline, {"dt": 1e-5})
    ENGINE.modes(baseline)
    with pytest.raises(EngineFailure):
        ENGINE.run(baseline, {"newton_tolerance": 1e-12})
    assert list(tmp_path.iterdir()) == []
    assert capfd.readouterr() == ("", "")
    assert exudyn.config.printToConsole  # the engine restores Exudyn's printing


def test_benchmark_extras(baseline):
    extras = ENGINE.benchmark_extras(baseline)
    assert set(extras) == {"wall_per_drop_symbolic_s", "wall_per_drop_python_s", "python_over_symbolic"}
    assert all(np.isfinite(v) and v > 0 for v in extras.values())
