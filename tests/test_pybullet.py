"""PyBullet engine: the URDF it loads, its modes, its accelerations, and its time stepping against MuJoCo's Euler
and against the chain's exact solution.

Tolerances and where they come from:
- ``pybullet`` against ``mujoco`` at the same step, undamped: both advance the same chain by semi-implicit Euler
  with explicit springs, so they agree to round-off; measured <= 4.2e-12 of each channel's range over the whole
  history at 6 links (hao_chen_2015, unilateral_baseline); the bound 1e-9 is drake-discrete's (the room of
  different orders of summation over thousands of steps);
- damped (damped_drop, 6 links, 1.58e-6 s): PyBullet's damping torques are explicit, MuJoCo's joint damping
  implicit, so they differ by first-order terms: measured max |difference| over the history 9.1e-5 (tip_rel_disp),
  1.64e-3 (tip_rel_acc), 8.6e-5 (root_stress) of each channel's range, 9.6e-5 on the tip_rel_acc peak; the bounds
  are twice those;
- the linearised model's frequencies against the in-house chain's (PyBullet's mass matrix against the analytic
  one, the same K): measured <= 6.7e-13 relative (10 links; 1.2e-13 at 6); bound 1e-11;
- PyBullet's forward dynamics at the sampled states against the in-house equations of motion: measured 1.3e-13 of
  the largest component (4 links, five random states); bound 1e-9;
- its integration error against ``chain-exact`` (hao_chen_2015, 6 links, the steps 5e-6, 2.5e-6, 1.25e-6 s, whose
  samples fall on chain-exact's): the largest difference over the history of each compared channel shrinks by
  measured factors 4.1, 3.9 (tip_rel_disp), 2.6, 2.2 (tip_rel_acc), 3.2, 2.9 (root_stress) per halving; the test
  asks for 1.8 (first order with room) and the finest within twice its measured 2.9e-8 / 1.6e-4 / 5.3e-7;
- the exported URDF loads alone with the joints and masses the engine builds: exact (repr precision).
"""

from __future__ import annotations


import numpy as np
import pytest

pytest.importorskip("pybullet",
                    reason="pybullet is not installed: PyBullet engine tests skipped (pip install pybullet)")

from crossval import engines, scenario  # noqa: E402
from crossval.engines.base import main_body_factor, slide_force  # noqa: E402
from crossval.engines.pybullet import PybulletEngine, explicit_limit, urdf  # noqa: E402
from crossval.errors import SettingsError  # noqa: E402
from crossval.reference import chain as chain_model  # noqa: E402
from crossval.reference.modes import analytic_frequencies  # noqa: E402
from crossval.result import COMPARED  # noqa: E402
from crossval.testing import check_engine  # noqa: E402

from conftest import check_runs_without  # noqa: E402

SAME_SCHEME = 1e-9
#: damped_drop at 6 links, pybullet against mujoco at the same step: twice the measured (module docstring)
EXPLICIT_DAMPING = {"tip_rel_disp": 2e-4, "tip_rel_acc": 3.5e-3, "root_stress": 2e-4, "main_disp": 1e-8,
                    "main_acc": 4e-6}


def test_the_engine_meets_the_protocol():
    check_engine(PybulletEngine)


def test_the_exported_model_is_the_multibody_that_runs(tmp_path, baseline):
    import pybullet as p

    engine = engines.get("pybullet")
    (path,) = engine.export_model(baseline, tmp_path)
    assert path.name == "hao_chen_2015.pybullet.urdf" and path.read_text() == urdf(baseline, engine.DEFAULTS)
    links = engine.DEFAULTS["links"]
    cid = p.connect(p.DIRECT)
    try:
        body = p.loadURDF(str(path), useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=cid)
        count = p.getNumJoints(body, physicsClientId=cid)
        info = [p.getJointInfo(body, j, physicsClientId=cid) for j in range(count)]
        assert [i[1].decode() for i in info] == ["drop"] + [f"hinge{i}" for i in range(links)] + ["tip"]
        assert [i[2] for i in info] == [p.JOINT_PRISMATIC] + [p.JOINT_REVOLUTE] * links + [p.JOINT_FIXED]
        masses = [p.getDynamicsInfo(body, j, physicsClientId=cid)[0] for j in range(count)]
        link_mass, bend = chain_model.link_properties(baseline.beam, links, False)
        assert masses == [baseline.main_body.mass] + [link_mass] * links + [baseline.beam.tip_mass]
        inertia = p.getDynamicsInfo(body, 1, physicsClientId=cid)[2]
        assert inertia[1] == bend  # the in-plane inertia, from the file (not from a collision shape)
        assert p.getNumConstraints(physicsClientId=cid) == 0
    finally:
        p.disconnect(cid)


def test_the_linearised_model_has_the_chains_frequencies(baseline):
    engine = engines.get("pybullet")
    for links, rule in ((6, "half-root"), (10, "f1f2-matched")):
        settings = {"links": links, "stiffness_rule": rule}
        calibration = chain_model.calibrate(baseline.beam, links, rule, False)
        own = chain_model.chain_frequencies(baseline.beam, links, False, calibration)
        np.testing.assert_allclose(engine.modes(baseline, settings, links), own, rtol=1e-11)
    np.testing.assert_allclose(engine.modes(baseline, {}, 2), analytic_frequencies(baseline.beam, 2), rtol=1e-7)


def test_the_accelerations_are_the_states_not_the_step_map(baseline):
    """PyBullet's forward dynamics at each sample equal the in-house equations of motion at the same state."""
    from crossval.engines import pybullet as module

    settings = engines.get("pybullet").resolve_settings(baseline, {"links": 4})
    step = engines.get("pybullet").step_plan(baseline, settings)[0]
    client = module._Client(baseline, settings, step)
    forces = module._Forces(baseline, settings)
    law = slide_force(baseline)
    calibration = chain_model.calibrate(baseline.beam, 4, settings["stiffness_rule"], False)
    main = main_body_factor(baseline) * baseline.main_body.mass
    model = chain_model.drop_model(baseline, 4, calibration, False, main, lambda t, y, v: -law(y, v, t))
    rng = np.random.default_rng(3)
    try:
        for _ in range(5):
            q = np.r_[0.02, rng.normal(0.0, 0.01, 4)]
            qd = np.r_[2.0, rng.normal(0.0, 5.0, 4)]
            ours = client.acceleration(q, qd, forces(0.0, q, qd))
            y1_tt, theta_tt = chain_model.accelerations(model, 0.0, q[0], qd[0], q[1:], qd[1:])
            theirs = np.r_[y1_tt, theta_tt]
            assert np.max(np.abs(ours - theirs)) <= 1e-9 * np.max(np.abs(theirs))
    finally:
        client.close()


@pytest.mark.parametrize("name", ["hao_chen_2015", "unilateral_baseline"])
def test_undamped_it_is_mujocos_euler_to_round_off(name):
    scn = scenario.load(name)
    bullet = engines.get("pybullet").run(scn, {"links": 6})
    chain = engines.get("mujoco").run(scn, {"links": 6, "dt": bullet.dt})
    assert chain.dt == pytest.approx(bullet.dt, rel=1e-15)
    for channel in COMPARED + ("main_acc",):
        a, b = bullet[channel], chain[channel]
        assert np.max(np.abs(a - b)) <= SAME_SCHEME * np.max(np.abs(b)), channel


def test_damped_its_explicit_damping_departs_from_mujocos_implicit_one_by_a_bounded_amount():
    scn = scenario.load("damped_drop")
    bullet = engines.get("pybullet").run(scn, {"links": 6})
    chain = engines.get("mujoco").run(scn, {"links": 6, "dt": bullet.dt})
    for channel, bound in EXPLICIT_DAMPING.items():
        a, b = bullet[channel], chain[channel]
        assert np.max(np.abs(a - b)) <= bound * np.max(np.abs(b)), channel


#: hao_chen_2015, 6 links at 1.25e-6 s: twice the measured history error against chain-exact (module docstring)
FINEST = {"tip_rel_disp": 6e-8, "tip_rel_acc": 3.2e-4, "root_stress": 1.1e-6}


# chain-exact's drop and three PyBullet drops: 14 s alone (measured), ~40 s on a loaded 2-core machine
def test_its_integration_error_against_the_exact_chain_shrinks_with_the_step(baseline):
    exact = engines.get("chain-exact").run(baseline, {"links": 6})
    errors = []
    for step in (5e-6, 2.5e-6, 1.25e-6):
        run = engines.get("pybullet").run(baseline, {"links": 6, "dt": step})
        np.testing.assert_allclose(run.time, exact.time, rtol=0, atol=1e-12)
        errors.append({c: np.max(np.abs(run[c] - exact[c])) / np.max(np.abs(exact[c])) for c in COMPARED})
    for channel in COMPARED:
        history = [e[channel] for e in errors]
        assert history[0] > 1.8 * history[1] > 1.8**2 * history[2], (channel, history)
        assert history[2] <= FINEST[channel], (channel, history)


def test_the_solver_iterations_change_nothing_without_contacts(baseline):
    few = engines.get("pybullet").run(baseline, {"links": 4, "solver_iterations": 1})
    many = engines.get("pybullet").run(baseline, {"links": 4, "solver_iterations": 200})
    for channel in few.channels:
        assert np.array_equal(few[channel], many[channel]), channel


def test_an_unstable_step_is_refused_in_one_line(baseline):
    engine = engines.get("pybullet")
    limit = engine.stable_timestep(baseline, engine.resolve_settings(baseline))
    with pytest.raises(SettingsError, match=r"^pybullet\.dt = .* is unstable with 10 links[^\n]*$"):
        engine.resolve_settings(baseline, {"dt": 1.01 * limit})
    damped = scenario.load("damped_drop")
    assert explicit_limit(damped, engine.resolve_settings(damped)) < 0.1 * limit  # explicit beta K
    with pytest.raises(SettingsError, match=r"pybullet\.dt"):
        engine.resolve_settings(damped, {"dt": 0.5 * limit})


def test_without_pybullet_the_engine_says_how_to_install_it_and_the_rest_runs():
    """pybullet made unimportable in a child process (the import machinery's own ``None`` entry)."""
    check_runs_without("pybullet", "pybullet", "pybullet")
