"""MuJoCo's other beam models: ``mujoco-native`` (the chain, cushion as MuJoCo's polynomial spring), ``mujoco-flex``
(MuJoCo's 1-D flexcomp cable) and the stiffness calibration table.

Tolerances and where they come from:
- native vs mujoco: the same model summed in another order; measured <= 1.1e-11 of a channel's peak over every
  shipped scenario (tip_rel_acc, a sum of joint accelerations ~30x its peak, is the largest): asserted at 1e-10;
- the polynomial cushion against ``k0 y + e y^3``: round-off (1e-13 relative), and exactly 0 in the dead band;
- flex peaks against ``fem``: the engine's declared tolerances (measured worst at the defaults in its docstring);
- flex frequencies: second order in the segment count, f1 within 0.1 % at the default 20 segments (-0.094 %);
- calibration: the half-root chain's static EI is exactly 1 / (1 + 1 / (2 N^2)), order 2 by a log-log fit over
  N = 6..40 (1.8..2.2); f1-matched reproduces f1 by construction (1e-9, the eigen-solver's round-off).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco", reason="the mujoco package is not installed: MuJoCo model tests skipped")

from crossval import engines, scenario  # noqa: E402
from crossval.engines.mujoco import flex  # noqa: E402
from crossval.engines.mujoco.chain import MujocoEngine, _compile, drop_spec  # noqa: E402
from crossval.engines.mujoco.common import DEAD_BAND_LOWER  # noqa: E402
from crossval.engines.mujoco.flex import FlexEngine  # noqa: E402
from crossval.engines.mujoco.native import NativeEngine  # noqa: E402
from crossval.errors import SettingsError  # noqa: E402
from crossval.reference.modes import analytic_frequencies  # noqa: E402
from crossval.result import COMPARED  # noqa: E402
from crossval.studies.calibration import (CHAIN_RULES, FLEX, calibration_answer, calibration_table,  # noqa: E402
                                          observed_order)

ROUND_OFF = 1e-10


def _cases():
    base = scenario.load("hao_chen_2015")
    return {"baseline": base, "unilateral": scenario.load("unilateral_baseline"),
            "one-way": base.with_overrides({"coupling": "one-way"})}


CASES = _cases()


# ------------------------------------------------------------------------------------------ mujoco-native
@pytest.mark.parametrize("case", list(CASES))
def test_native_reproduces_mujoco_to_round_off(case):
    scn = CASES[case]
    ours, theirs = NativeEngine().run(scn), MujocoEngine().run(scn)
    np.testing.assert_array_equal(ours.time, theirs.time)
    for channel in theirs.channels:
        worst = np.max(np.abs(ours[channel] - theirs[channel])) / np.max(np.abs(theirs[channel]))
        assert worst < ROUND_OFF, f"{case}: {channel} differs by {worst:.2e} of its peak"


def _spring_force(scn, y: float) -> float:
    model = _compile(drop_spec(scn, NativeEngine().resolve_settings(scn), cushion="native"))
    data = mujoco.MjData(model)
    data.qpos[model.joint("drop").qposadr[0]] = y
    mujoco.mj_forward(model, data)
    return float(data.qfrc_spring[model.joint("drop").dofadr[0]])


@pytest.mark.parametrize("case", list(CASES))
def test_native_cushion_is_the_polynomial_law(case):
    scn = CASES[case]
    factor = 1.0 if scn.coupling == "two-way" else engines.base.ONE_WAY_MASS_FACTOR
    for y in (-0.03, -1e-6, 0.0, 1e-6, 0.01, 0.041):
        expected = -factor * scn.cushion.force(y)
        got = _spring_force(scn, y)
        if scn.cushion.contact == "unilateral" and y <= 0:
            assert got == 0.0, f"{case}: dead band leaks {got!r} N at y1 = {y}"
        else:
            assert got == pytest.approx(expected, rel=1e-13, abs=0.0), f"{case}: y1 = {y}"


def test_native_model_has_no_actuator_and_a_dead_band_tendon():
    plain = _compile(drop_spec(CASES["baseline"], NativeEngine().resolve_settings(CASES["baseline"]), cushion="native"))
    assert plain.nu == 0 and plain.ntendon == 1  # the f1f2 mode-2 tendon only
    np.testing.assert_array_equal(plain.jnt_stiffnesspoly[plain.joint("drop").id], [0.0, CASES["baseline"].cushion.e])
    scn = CASES["unilateral"]
    model = _compile(drop_spec(scn, NativeEngine().resolve_settings(scn), cushion="native"))
    tendon = model.tendon("cushion")
    np.testing.assert_array_equal(model.tendon_lengthspring[tendon.id], [DEAD_BAND_LOWER, 0.0])
    assert model.jnt_stiffness[model.joint("drop").id] == 0.0


def test_native_runs_without_any_callback():
    mujoco.set_mjcb_act_bias(None)
    result = NativeEngine().run(CASES["baseline"].with_overrides({"drop.duration": 0.005}))
    assert "callback_used" not in result.settings and "callback" not in NativeEngine.SETTINGS
    assert result.peak("main_disp").abs > 0.01  # the cushion acted: y1 ~ v0 t over 5 ms without it would be 0.017


# -------------------------------------------------------------------------------------------- mujoco-flex
@pytest.fixture(scope="module")
def flex_baseline():
    return FlexEngine().run(scenario.load("hao_chen_2015"))


def test_flex_peaks_within_declared_tolerance_of_fem(flex_baseline, baseline):
    reference = engines.get("fem").run(baseline)
    for channel in COMPARED:
        rtol = FlexEngine.TOLERANCES[channel].rel
        np.testing.assert_allclose(flex_baseline.peak(channel).abs, reference.peak(channel).abs, rtol=rtol,
                                   err_msg=f"peak |{channel}| of mujoco-flex against fem")
        assert np.sign(flex_baseline.peak(channel).value) == np.sign(reference.peak(channel).value), channel


def test_flex_histories_follow_fem(flex_baseline, baseline):
    reference = engines.get("fem").run(baseline)
    for channel in ("main_disp", "tip_rel_disp", "tip_rel_acc", "root_stress"):
        ours = np.interp(reference.time, flex_baseline.time, flex_baseline[channel])
        assert np.corrcoef(ours, reference[channel])[0, 1] > 0.9995, channel


def test_flex_tip_acc_is_the_second_derivative_of_tip_disp(flex_baseline):
    t, w, acc = flex_baseline.time, flex_baseline["tip_rel_disp"], flex_baseline["tip_rel_acc"]
    dt = t[1] - t[0]
    second_difference = (w[2:] - 2 * w[1:-1] + w[:-2]) / dt**2
    assert np.max(np.abs(second_difference - acc[1:-1])) < 1e-3 * np.max(np.abs(acc))


def test_flex_frequencies_converge_to_euler_bernoulli_at_second_order(baseline):
    exact = analytic_frequencies(baseline.beam, 2)
    engine = FlexEngine()
    default = engine.modes(baseline, None, 2)
    np.testing.assert_allclose(default[0], exact[0], rtol=1e-3, err_msg="f1 of the default cable")
    np.testing.assert_allclose(default[1], exact[1], rtol=1e-2, err_msg="f2 of the default cable")
    counts = [6, 10, 14, 20]
    errors = [abs(engine.modes(baseline, {"segments": n}, 1)[0] / exact[0] - 1) for n in counts]
    order = -np.polyfit(np.log(counts), np.log(errors), 1)[0]
    assert 1.8 < order < 2.2, f"flex f1 error falls like N^-{order:.2f}"


def test_flex_bending_stiffness_is_mujocos_from_young_and_radius(baseline):
    """MuJoCo's coefficient on the squared curvature binormal is EI / (l_prev + l_next), with I = pi r^4 / 4."""
    model = _compile(flex.flex_spec(baseline.beam, 10, "elastic"))
    records = model.flex_bending[1:].reshape(-1, 10)  # (v0, v1, v2, -1, k_bend, 0, 0, twist dof, k_twist, 0)
    h, ei = baseline.beam.length / 10, baseline.beam.bending_stiffness
    np.testing.assert_allclose(records[0, 4], ei / (h * (1 + flex.GHOST_FRACTION)), rtol=1e-12)  # the clamp
    np.testing.assert_allclose(records[1:, 4], ei / (2 * h), rtol=1e-12)
    assert np.all(records[:, 7] == -1)  # the twist hinges are removed: planar bending


def test_flex_refuses_an_unstable_step(baseline):
    engine = FlexEngine()
    limit = engine.stable_timestep(baseline, engine.resolve_settings(baseline))
    with pytest.raises(SettingsError, match="stability limit"):
        engine.resolve_settings(baseline, {"dt": 1.05 * limit})
    engine.resolve_settings(baseline, {"dt": 0.95 * limit})


def test_flex_names_the_explicit_damping_when_its_step_is_past_the_limit():
    """A thin damped tube (held-out product, tests/test_held_out.py): the stiffness-proportional damping of the top
    bending mode sets the automatic step 91 times below the undamped one, 2.5e7 steps over 0.12 s; the refusal says
    why and how (fewer segments, --max-steps), not "use a larger step", which would diverge."""
    import twin_scenarios as products

    damped = products.foam_tube_product(damping=20.0, damping_ratio=0.02, duration=0.12)
    with pytest.raises(SettingsError, match="integrates the flex damping explicitly.*fewer mujoco-flex.segments"):
        FlexEngine().resolve_settings(damped, {})
    undamped = damped.with_overrides({"beam.damping_ratio": 0.0})
    FlexEngine().resolve_settings(undamped, {})  # the same product undamped is well inside the limit


def test_flex_declarations():
    engine = FlexEngine()
    assert engine.CAPABILITIES.kinematics == "large-rotation" and engine.CAPABILITIES.modes
    assert set(engine.TOLERANCES) == set(COMPARED) and all(t.reason for t in engine.TOLERANCES.values())
    assert set(engine.LADDERS) == {"quick", "full"}
    for rung in engine.LADDERS["full"]:
        engine.resolve_settings(scenario.load("hao_chen_2015"), rung)


# ------------------------------------------------------------------------------------------- calibration
@pytest.fixture(scope="module")
def table():
    return calibration_table()


def test_half_root_static_error_is_second_order(table):
    order = observed_order([r for r in table if r.links >= 6], "mujoco", "half-root")
    assert 1.8 < order < 2.2, f"half-root static EI error falls like N^-{order:.2f}"
    for row in (r for r in table if r.rule == "half-root"):
        assert row.static_ratio == pytest.approx(1 / (1 + 1 / (2 * row.links**2)), rel=1e-9)


def test_f1_matched_frequency_ei_is_exact_for_mode_one(table):
    for row in (r for r in table if r.rule in ("f1-matched", "f1f2-matched")):
        assert abs(row.f1_ratio - 1) < 1e-9, f"{row.rule} N = {row.links}: EI from f1 is {row.f1_ratio!r}"
    for row in (r for r in table if r.rule == "f1f2-matched"):
        assert abs(row.f2_ratio - 1) < 1e-9


def test_flex_statics_are_the_half_root_chains(table):
    """The cable's hinge law linearises to the Hencky bar chain with a 2 EI / h clamp: same static tip deflection."""
    half = {r.links: r.static_ratio for r in table if r.rule == "half-root"}
    for row in (r for r in table if r.rule == FLEX):
        assert row.static_ratio == pytest.approx(half[row.links], rel=1e-5)


def test_table_covers_every_rule_and_answers(table):
    assert {r.rule for r in table} == set(CHAIN_RULES) | {FLEX}
    text = calibration_answer(table)
    assert "2 EI/h" in text and "young" in text and not math.isnan(observed_order(table, "mujoco", "naive"))
