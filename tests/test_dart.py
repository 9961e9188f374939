"""The DART engine: the skeleton it builds, its modes, its implicit joint springs, and its error as the step shrinks.

Tolerances and where they come from:
- the skeleton's mass matrix and modes against the in-house chain's (``reference.chain``: the same M, built by
  DART's articulated-body algorithm, and the same K): measured 2e-16 on M, the bound 1e-10 on the frequencies;
- one DART step against the map of the module docstring, ``M a = f - K_s (q + h v+) - D v+ - c(q, v)``,
  ``v+ = v + h a``: bound 1e-10 of the velocity change;
- ``dart`` against ``mujoco`` at the same step (links 6): not the same scheme (DART's springs are implicit,
  MuJoCo's explicit), so they differ by the two schemes' integration errors, which at 1e-6 s are measured in
  :data:`AGAINST_MUJOCO` (worst of the two scenarios, rounded up);
- against ``chain-exact`` (links 6, hao_chen_2015): the tip acceleration's error falls as the step falls, measured
  -1.32e-2, -4.9e-3, -1.8e-3 at 3e-6, 1e-6, 3e-7 s (tip_rel_disp 2.5e-4, 8.6e-5, 2.6e-5); the bound at 3e-7 s
  is 0.5 % (measured 0.18 %);
- the exported SDFormat loads into a skeleton with the engine's mass matrix (4e-20 measured), springs and damping
  (exact).
"""

from __future__ import annotations


import numpy as np
import pytest

pytest.importorskip("dartpy", reason="dartpy is not installed: DART engine tests skipped (pip install dartpy)")

from crossval import engines, scenario  # noqa: E402
from crossval.engines.dart import DartEngine, _Chain, body_inertias, sdformat  # noqa: E402
from crossval.engines.hinge_chain import calibration_of  # noqa: E402
from crossval.errors import SettingsError  # noqa: E402
from crossval.reference import chain as chain_model  # noqa: E402
from crossval.reference.common import rayleigh_beta  # noqa: E402
from crossval.result import COMPARED  # noqa: E402
from crossval.testing import check_engine  # noqa: E402

from conftest import check_runs_without  # noqa: E402

#: |dart - mujoco| / max|mujoco| per channel at dt = 1e-6 s, links 6 (measured worst of hao_chen_2015 and
#: damped_drop, rounded up; the two schemes' integration errors, DART's backward-Euler damping of the top modes
#: dominating the tip acceleration)
#: measured: hao_chen_2015 2.3e-4, 9.9e-3, 2.4e-4, 1.1e-6; damped_drop 1.4e-3, 1.15e-2, 1.3e-3, 4.7e-6
AGAINST_MUJOCO = {"tip_rel_disp": 2e-3, "tip_rel_acc": 1.5e-2, "root_stress": 2e-3, "main_acc": 1e-5}


def _skeleton(scn, settings):
    import dartpy as dart

    return _Chain._skeleton(dart, scn, settings, calibration_of(scn, settings))


def test_the_engine_meets_the_protocol():
    check_engine(DartEngine)


def test_a_positive_hinge_angle_lowers_the_tip_and_the_masses_are_the_scenarios(baseline):
    settings = DartEngine().resolve_settings(baseline, {"links": 4})
    skeleton = _skeleton(baseline, settings)
    beam = baseline.beam
    assert skeleton.getMass() == pytest.approx(baseline.main_body.mass + beam.beam_mass + beam.tip_mass, rel=1e-14)
    h = beam.length / 4
    last = skeleton.getBodyNode("link3")
    for hinge in range(4):
        q = np.zeros(5)
        q[1 + hinge] = 0.01
        skeleton.setPositions(q)
        tip = last.getWorldTransform().matrix() @ np.array([h, 0.0, 0.0, 1.0])
        assert tip[2] == pytest.approx(-(beam.length - hinge * h) * np.sin(0.01), rel=1e-12)  # z up: the tip went down
    q = np.zeros(5)
    q[0] = 0.01
    skeleton.setPositions(q)
    assert skeleton.getBodyNode("main_body").getWorldTransform().translation()[2] == pytest.approx(-0.01)


def test_the_composed_tip_keeps_the_links_and_the_tips_inertia(baseline):
    """The last link with the tip mass composed in has the two bodies' mass, first and second moments."""
    settings = {"links": 5, "stiffness_rule": "f1f2-matched", "rotary_inertia": False}
    *_, (name, mass, centre, moment) = body_inertias(baseline, settings)
    h = baseline.beam.length / 5
    link, bend = chain_model.link_properties(baseline.beam, 5, False)
    tip = baseline.beam.tip_mass
    assert mass == pytest.approx(link + tip, rel=1e-15)
    assert mass * centre == pytest.approx(link * h / 2 + tip * h, rel=1e-14)
    # about the hinge: J + m (h/2)^2 + m_tip h^2
    assert moment[1, 1] + mass * centre**2 == pytest.approx(bend + link * h * h / 4 + tip * h * h, rel=1e-13)


def test_the_skeletons_mass_matrix_and_modes_are_the_chains(baseline):
    engine = engines.get("dart")
    for links, rule in ((6, "half-root"), (10, "f1f2-matched")):
        settings = engine.resolve_settings(baseline, {"links": links, "stiffness_rule": rule})
        skeleton = _skeleton(baseline, settings)
        skeleton.setPositions(np.zeros(links + 1))
        own = chain_model.clamped_mass(baseline.beam, links, False)
        np.testing.assert_allclose(np.asarray(skeleton.getMassMatrix())[1:, 1:], own, rtol=0, atol=1e-10 * own.max())
        calibration = chain_model.calibrate(baseline.beam, links, rule, False)
        np.testing.assert_allclose(engine.modes(baseline, settings, links),
                                   chain_model.chain_frequencies(baseline.beam, links, False, calibration), rtol=1e-10)


def test_one_dart_step_is_backward_euler_on_the_joint_springs():
    """DART's step: springs and dampers at the step's end, ``M a = f - K_s (q + h v+) - D v+ - c(q, v)``, the
    applied forces (here the tendons') at its start, ``q+ = q + h v+``; no gravity, the slide unloaded."""
    scn = scenario.load("damped_drop").with_overrides({"drop.gravity_during_impact": False})
    settings = DartEngine().resolve_settings(scn, {"links": 6})
    h = 1e-5
    model = _Chain(scn, settings, h)
    rng = np.random.default_rng(3)
    q, v = np.r_[0.0, rng.normal(0, 1e-3, 6)], np.r_[0.0, rng.normal(0, 0.1, 6)]
    model.skeleton.setPositions(q)
    model.skeleton.setVelocities(v)
    force = model.forces(0.0, q, v)
    force[0] = 0.0
    model.skeleton.setForces(force)
    model.world.step()
    springs = np.r_[0.0, calibration_of(scn, settings).hinge_stiffness]
    damping = rayleigh_beta(scn.beam) * springs
    model.twin.setPositions(q)
    model.twin.setVelocities(v)
    mass, bias = np.asarray(model.twin.getMassMatrix()), np.asarray(model.twin.getCoriolisForces())
    # M a = f - K (q + h v+) - D v+ - c(q, v), v+ = v + h a
    lhs = mass + h * np.diag(damping) + h * h * np.diag(springs)
    expected = v + h * np.linalg.solve(lhs, force - springs * (q + h * v) - damping * v - bias)
    got = np.asarray(model.skeleton.getVelocities())
    assert np.max(np.abs(got - expected)) <= 1e-10 * np.max(np.abs(expected - v))
    np.testing.assert_allclose(model.skeleton.getPositions(), q + h * got, rtol=1e-13, atol=1e-18)


@pytest.mark.parametrize("name", ["hao_chen_2015", "damped_drop"])
def test_dart_and_mujoco_at_the_same_step(name):
    """Same chain, same step, two schemes (DART's implicit springs, MuJoCo's explicit ones): within their
    measured integration errors of each other."""
    scn = scenario.load(name)
    result = engines.get("dart").run(scn, {"links": 6, "dt": 1e-6})
    chain = engines.get("mujoco").run(scn, {"links": 6, "dt": result.dt})
    assert chain.dt == pytest.approx(result.dt, rel=1e-15)
    for channel in COMPARED + ("main_acc",):
        a, b = result[channel], chain[channel]
        assert np.max(np.abs(a - b)) <= AGAINST_MUJOCO[channel] * np.max(np.abs(b)), channel


def test_the_integration_error_against_chain_exact_shrinks_with_the_step(baseline):
    exact = engines.get("chain-exact").run(baseline, {"links": 6})
    errors = []
    for dt in (3e-6, 1e-6, 3e-7):
        result = engines.get("dart").run(baseline, {"links": 6, "dt": dt})
        errors.append([abs(result.peak(c).value / exact.peak(c).value - 1) for c in COMPARED])
    errors = np.array(errors)
    assert np.all(errors[1:, 1] < errors[:-1, 1]), errors  # the tip acceleration: DART's largest error
    assert np.all(errors[-1] < errors[0]), errors
    assert errors[-1, 1] < 0.005, errors


def test_no_step_below_the_run_plans_limit_is_unstable_and_beyond_it_is_refused(baseline):
    """DART's implicit springs leave no explicit limit: 63 times 2 / omega_max runs bounded, and the plan's limit
    (a twentieth of the first beam period) refuses a longer step in one line naming dart.dt."""
    result = engines.get("dart").run(baseline, {"dt": 2.5e-4, "sample_period": 2.5e-4})
    assert np.max(np.abs(result["tip_rel_disp"])) < 2 * abs(result.peak("tip_rel_disp").value)
    with pytest.raises(SettingsError, match=r"^dart\.dt: .* does not resolve the first beam period") as raised:
        engines.get("dart").resolve_settings(baseline, {"dt": 3e-4})
    assert "\n" not in str(raised.value)


def test_the_exported_model_is_the_skeleton_that_runs(tmp_path, baseline):
    import dartpy as dart

    engine = engines.get("dart")
    (path,) = engine.export_model(baseline, tmp_path)
    assert path.name == "hao_chen_2015.dart.sdf" and path.read_text() == sdformat(baseline, engine.DEFAULTS)
    loaded = dart.utils.SdfParser.readSkeleton(dart.common.Uri(f"file://{path}"))
    own = _skeleton(baseline, engine.DEFAULTS)
    q = np.r_[0.01, np.linspace(0.05, -0.1, engine.DEFAULTS["links"])]
    for skeleton in (loaded, own):
        skeleton.setPositions(q)
    np.testing.assert_allclose(loaded.getMassMatrix(), own.getMassMatrix(), rtol=0,
                               atol=1e-14 * np.max(np.abs(own.getMassMatrix())))
    for a, b in zip(loaded.getJoints(), own.getJoints()):
        assert a.getName() == b.getName() and a.getSpringStiffness(0) == b.getSpringStiffness(0)
        assert a.getDampingCoefficient(0) == b.getDampingCoefficient(0)
        np.testing.assert_array_equal(a.getAxis(), b.getAxis())


def test_without_dartpy_the_engine_says_how_to_install_it_and_the_rest_runs():
    """dartpy made unimportable in a child process (the import machinery's own ``None`` entry)."""
    check_runs_without("dartpy", "dart", "dartpy")
