"""The compiled cushion callback's run-time guard (``crossval.engines.mujoco.common.verify_cushion``) and the
``biasprm`` layout it protects (issue 21).

Cause of issue 21, shown on this MuJoCo: its compiler (``mj_setConst``) takes any actuator with ``gainprm[0] ==
-biasprm[1]`` and ``biasprm[2] > 0`` for a position servo given a damping ratio and rewrites ``biasprm[2]``; the
cushion's gain is 0, so ``e = 0`` met the test and the unilateral flag, then in slot 2, became -0.  The layout now
keeps slot 2 at 0, and the compiled ``biasprm`` must be what crossval wrote, bit for bit.

The guard must fire when the compiled path and the Python law differ, and the run must then be an EngineFailure,
never a number.  The wrong paths are injected through seams of the real code, never a mock of MuJoCo: a library
compiled from another source (``common._C_SOURCE``: one built for another slot layout, as a stale build would be),
parameters written wrongly (``common.cushion_bias_parameters``), the pre-fix layout (the flag also in slot 2, which
the real MuJoCo compiler then rewrites), and a corrupted curve id or curve in the compiled model.

Tolerance of the agreement test: the guard's states evaluated through MuJoCo with the C callback against
``Cushion.force``; the same formulas in double precision, measured <= 3.2e-16 of the largest force (shipped and 400
generated scenarios), asserted 1e-14 (the guard itself allows 1e-9: ``GUARD_RTOL``).
"""

from __future__ import annotations

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco", reason="the mujoco package is not installed: MuJoCo guard tests skipped")

from hypothesis import HealthCheck, given, settings  # noqa: E402

import twin_scenarios  # noqa: E402
from crossval import cli, engines  # noqa: E402
from crossval import scenario as scenario_mod  # noqa: E402
from crossval.engines.mujoco import chain, common, flex  # noqa: E402
from crossval.errors import EngineFailure  # noqa: E402

if common.mujoco is not None and common._c_callback() is None:
    pytest.skip("no C compiler or mujoco headers: the compiled callback (and its guard) is not used",
                allow_module_level=True)

ROUND_OFF = 1e-14
#: issue 21's product in a window that holds its lift-off (~13 ms), at a cheap resolution
PRODUCT_WINDOW = {"drop.duration": 0.016}
CHEAP = {"mujoco": {"links": 6}, "mujoco-flex": {"segments": 6}}


@pytest.fixture(scope="module")
def product():
    return twin_scenarios.foam_tube_product().with_overrides(PRODUCT_WINDOW)


def _compiled(scn, module=chain):
    engine = engines.get("mujoco" if module is chain else "mujoco-flex")
    model = module._compile(module.drop_spec(scn, engine.resolve_settings(scn)))
    return model, mujoco.MjData(model)


def _disagreement(scn, module=chain) -> float:
    """Largest |compiled - law| at the guard's states, relative to the largest |law| (through mj_fwdActuation)."""
    model, data = _compiled(scn, module)
    actuator = model.actuator("cushion").id
    y, v, t = common.guard_states(scn)
    law = np.asarray(common.cushion_law(scn)(y, v, t), dtype=float)
    got = np.empty_like(law)
    with common.cushion_installed(common._c_callback()):
        for i in range(y.size):
            data.actuator_length[actuator], data.actuator_velocity[actuator], data.time = y[i], v[i], t[i]
            mujoco.mj_fwdActuation(model, data)
            got[i] = data.actuator_force[actuator]
    return float(np.max(np.abs(got - law)) / max(np.max(np.abs(law)), 1e-300))


# ------------------------------------------------------------------------------------------------ the layout
def test_mujoco_rewrites_a_positive_biasprm2_of_a_zero_gain_actuator_with_e_zero():
    """The trap itself, on this MuJoCo: slot 2 of a zero-gain user-bias actuator is rewritten when slot 1 is 0."""
    spec = mujoco.MjSpec()
    body = spec.worldbody.add_body(name="b", mass=1.0, inertia=[1, 1, 1], explicitinertial=True)
    body.add_joint(name="drop", type=mujoco.mjtJoint.mjJNT_SLIDE)
    for name, e in (("e_zero", 0.0), ("e_set", 5.0)):
        bias = np.zeros(mujoco.mjNBIAS)
        bias[:3] = 1e4, e, 1.0
        spec.add_actuator(name=name, target="drop", trntype=mujoco.mjtTrn.mjTRN_JOINT,
                          gainprm=np.zeros(mujoco.mjNGAIN), biastype=mujoco.mjtBias.mjBIAS_USER, biasprm=bias)
    model = spec.compile()
    if model.actuator("e_zero").biasprm[2] == 1.0:
        pytest.skip(f"mujoco {mujoco.__version__} no longer rewrites biasprm[2]: the trap is gone, the layout stays")
    assert model.actuator("e_zero").biasprm[2] == 0.0  # -0: the unilateral flag of the pre-fix layout, lost
    assert model.actuator("e_set").biasprm[2] == 1.0


@pytest.mark.parametrize("module", [chain, flex], ids=["mujoco", "mujoco-flex"])
@pytest.mark.parametrize("changes", [
    {}, {"cushion.e": 3e8}, {"cushion.damping": 100.0}, {"coupling": "one-way"}, {"cushion.contact": "bilateral"},
], ids=["curve_e0", "curve_e", "damped", "one_way", "bilateral"])
def test_compiled_biasprm_is_what_crossval_wrote(module, changes, product):
    scn = product.with_overrides(changes) if changes else product
    model, _ = _compiled(scn, module)
    curve_id = model.numeric(common.CURVE_NUMERIC).id
    np.testing.assert_array_equal(model.actuator("cushion").biasprm, common.cushion_bias(scn, curve_id))
    assert model.actuator("cushion").biasprm[common.BIAS_MUJOCO_DAMPRATIO] == 0.0


@pytest.mark.parametrize("name", ["unilateral_baseline", "shock_half_sine"])
def test_compiled_biasprm_of_the_cubic_law_and_the_pulse(name):
    scn = scenario_mod.load(name)
    if name == "unilateral_baseline":
        scn = scn.with_overrides({"cushion.e": 0.0})  # the linear unilateral cushion: the trigger without a curve
    model, _ = _compiled(scn)
    np.testing.assert_array_equal(model.actuator("cushion").biasprm, common.cushion_bias(scn))


# ------------------------------------------------------------------------------------------------ agreement
@pytest.mark.parametrize("name", scenario_mod.shipped_scenarios())
def test_guard_states_agree_to_round_off_on_shipped_scenarios(name):
    assert _disagreement(scenario_mod.load(name)) <= ROUND_OFF


@settings(max_examples=25, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(twin_scenarios.scenarios())
def test_guard_states_agree_to_round_off_on_generated_scenarios(scn):
    assert _disagreement(scn) <= ROUND_OFF


def test_guard_covers_both_signs_knots_and_beyond_the_curve(product):
    y, v, t = common.guard_states(product)
    x = np.asarray(product.cushion.curve_table)[:, 0]
    assert set(x) <= set(y) and set(-x[1:]) <= set(y)  # every knot, both signs
    assert y.max() > x[-1] and y.min() < -x[-1] and 0.0 in y
    assert (v > 0).any() and (v < 0).any() and 0.0 in v
    assert ((y > 0) & (v < 0)).any() and ((y < 0) & (v > 0)).any()  # lifting off, coming back
    pulse = scenario_mod.load("shock_half_sine")
    _, _, t = common.guard_states(pulse)
    assert t.min() < 0 < pulse.excitation.duration < t.max()


# ------------------------------------------------------------------------------------------------ it fires
@pytest.fixture
def wrong_library(tmp_path, monkeypatch):
    """The compiled callback rebuilt from a source for another slot layout (the unilateral flag read from slot 2,
    as before the fix): a real, wrong library in a fresh cache."""
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    wrong = common._C_SOURCE.replace(f"#define SLOT_UNILATERAL {common.BIAS_UNILATERAL}\n",
                                     f"#define SLOT_UNILATERAL {common.BIAS_MUJOCO_DAMPRATIO}\n")
    assert wrong != common._C_SOURCE
    monkeypatch.setattr(common, "_C_SOURCE", wrong)
    monkeypatch.setattr(common, "_C_CALLBACK", [])
    assert common._c_callback() is not None
    return common._C_CALLBACK[0][0]._name


@pytest.mark.parametrize("engine", ["mujoco", "mujoco-flex"])
def test_a_wrong_library_fails_the_run(engine, product, wrong_library):
    with pytest.raises(EngineFailure, match="cushion callback check failed") as info:
        engines.get(engine).run(product, {**CHEAP[engine], "callback": "c"})
    message = str(info.value)
    assert message.startswith(f"{engine}: ") and "\n" not in message
    assert "y1 = -" in message  # the worst state is off the cushion: the wrong library pulls there
    assert wrong_library in message and "compute another law" in message
    assert mujoco.get_mjcb_act_bias() is None
    # the outcome an engine's caller sees: a failure with that message, no result
    outcome = engines.run_safely(engine, product, {**CHEAP[engine], "callback": "c"})
    assert not outcome.ok and outcome.result is None and "cushion callback check failed" in outcome.error
    # the Python callback does not use the library and still gives the law's answer: the product has lifted off
    assert engines.get(engine).run(product, {**CHEAP[engine], "callback": "python"})["main_disp"][-1] < 0


def test_a_wrong_library_fails_the_command_line(tmp_path, wrong_library, capsys):
    """Issue 21's path: a scenario file and a CSV curve in a folder, ``crossval --models DIR run NAME --engine
    mujoco``: exit 1, the guard's one line on stderr, no numbers on stdout."""
    curve = tmp_path / "foam.csv"
    curve.write_text("compression_m,force_N\n" + "".join(f"{x!r},{f!r}\n" for x, f in twin_scenarios.foam_curve()))
    (tmp_path / "foam_tube.toml").write_text(
        'name = "foam_tube"\n[main_body]\nmass = 2.0\n'
        '[cushion]\nk0 = 4.0e4\ne = 0.0\ncontact = "unilateral"\ncurve = "foam.csv"\n'
        '[beam]\nlength = 0.06\ndensity = 2700.0\nyoungs_modulus = 70e9\ntip_mass = 0.015\n'
        'allowable_stress = 150e6\nsection = "tube"\nouter_radius = 0.003\ninner_radius = 0.002\n'
        '[drop]\nheight = 0.8\ngravity = 9.81\nduration = 0.016\n')
    try:
        code = cli.main(["--models", str(tmp_path), "run", "foam_tube", "--engine", "mujoco", "--opt", "links=6",
                         "--json"])
    finally:
        scenario_mod.set_user_dirs([])  # --models is process-wide: leave no folder for the next test
    captured = capsys.readouterr()
    assert code == 1 and "cushion callback check failed" in captured.err and captured.out == ""


def test_wrong_parameters_fail_the_run(product, monkeypatch):
    """The law written into biasprm loses the unilateral flag: the model holds it, the law says otherwise."""
    right = common.cushion_bias_parameters

    def bilateral(scn):
        parameters = right(scn)
        parameters[common.BIAS_UNILATERAL] = 0.0
        return parameters

    monkeypatch.setattr(common, "cushion_bias_parameters", bilateral)
    with pytest.raises(EngineFailure, match=r"differs from the law .*y1 = -"):
        engines.get("mujoco").run(product, {**CHEAP["mujoco"], "callback": "c"})


def test_the_pre_fix_layout_is_caught_where_mujoco_rewrites_it(product, monkeypatch):
    """The flag also written into slot 2, as before the fix: the real compiler rewrites it (e = 0) and the guard
    names the slot; with e != 0 MuJoCo leaves it alone and only the written layout differs from the law's."""
    right = common.cushion_bias_parameters

    def pre_fix(scn):
        parameters = right(scn)
        parameters[common.BIAS_MUJOCO_DAMPRATIO] = parameters[common.BIAS_UNILATERAL]
        return parameters

    monkeypatch.setattr(common, "cushion_bias_parameters", pre_fix)
    with pytest.raises(EngineFailure, match=r"biasprm\[2\] \(mujoco_dampratio\) is -0\.0 in the compiled model, "
                                            r"crossval wrote 1\.0"):
        engines.get("mujoco").run(product, {**CHEAP["mujoco"], "callback": "c"})


def test_the_curve_is_found_among_other_numerics_and_a_wrong_id_or_curve_is_caught(product):
    settings_ = engines.get("mujoco").resolve_settings(product)
    spec = chain.drop_spec(product, settings_)
    # a model with other numerics before the curve: rebuild the cushion on a spec that already has two
    spec.delete(spec.actuator("cushion"))
    spec.delete(spec.numeric(common.CURVE_NUMERIC))
    spec.add_numeric(name="first", data=[1.0, 2.0])
    spec.add_numeric(name="second", data=[3.0])
    common.add_cushion(spec, product)
    model = chain._compile(spec)
    data = mujoco.MjData(model)
    curve_id = model.numeric(common.CURVE_NUMERIC).id
    assert curve_id == 2 and model.actuator("cushion").biasprm[common.BIAS_CURVE_ID] == curve_id
    with common.cushion_installed(common._c_callback()):
        common.verify_cushion("mujoco", model, data, product, "c")  # passes
        model.actuator_biasprm[0, common.BIAS_CURVE_ID] = 0  # the callback would read numeric "first"
        with pytest.raises(EngineFailure, match=r"biasprm\[6\] \(curve_id\) is 0\.0 in the compiled model, "
                                                r"crossval wrote 2\.0"):
            common.verify_cushion("mujoco", model, data, product, "c")
        model.actuator_biasprm[0, common.BIAS_CURVE_ID] = curve_id
        adr = model.numeric_adr[curve_id]
        model.numeric_data[adr + 5] *= 1.01  # a compression of the curve moved
        with pytest.raises(EngineFailure, match="is not the curve crossval wrote"):
            common.verify_cushion("mujoco", model, data, product, "c")


def test_the_python_callback_is_not_checked(product):
    """kind "python": the callback is the law itself and reads no biasprm; nothing to check, nothing evaluated."""
    model, data = _compiled(product)
    model.actuator_biasprm[0, common.BIAS_UNILATERAL] = 0.0
    common.verify_cushion("mujoco", model, data, product, "python")


def test_no_c_compiler_means_the_python_callback(monkeypatch, product):
    """Without a compiler (the build tried and gave nothing) "fastest" falls back to the Python callback, which
    needs no guard."""
    monkeypatch.setattr(common, "_C_CALLBACK", [None])
    result = engines.get("mujoco").run(product, CHEAP["mujoco"])
    assert result.settings["callback_used"] == "python" and result["main_disp"][-1] < 0


def test_a_law_without_a_value_is_named_not_blamed_on_the_library():
    """A law that starts beyond zero has no Python value below its first point: the guard says so instead of
    blaming the library. The loader prepends (0, 0) to every curve (a file's or an inline ``curve_table``), so
    such a law is built past it, as a plugin or future loader could: the cushion replaced on a loaded product."""
    import dataclasses

    scn = twin_scenarios.foam_tube_product(duration=0.005)
    curve = tuple(row for row in scn.cushion.curve_table if row[0] > 0)
    scn = dataclasses.replace(scn, cushion=dataclasses.replace(scn.cushion, curve_table=curve))
    with pytest.raises(EngineFailure, match=r"the law \(Cushion\.force\) is not finite at .*\(does it start at "
                                            r"\(0, 0\)\?\)") as info:
        engines.get("mujoco").run(scn, {**CHEAP["mujoco"], "callback": "c"})
    assert "compute another law" not in str(info.value)
