"""MuJoCo engine: the chain against analytic physics and against the ``fem`` reference.

Tolerances and where they come from:
- frequencies: the f1-matched rule pins f1 by construction (target 0.05 %); half-root is second order in N
  (Hencky bar-chain = central differences), naive first order (the root spring is half what it should be);
- peaks against ``fem``: the engine's declared tolerances (0.3 % tip_rel_disp and root_stress, 0.5 % tip_rel_acc);
  the measured worst cases at the defaults are 0.10 %, 0.25 % and 0.11 % over the shipped scenarios;
- the exported XML matches the engine's model to the 6 significant digits of MuJoCo's writer;
- everything else is exact (text equality, exceptions) or a sign/shape check with a loose physical margin.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco", reason="the mujoco package is not installed: MuJoCo engine tests skipped")

from crossval import engines, scenario  # noqa: E402
from crossval.engines.mujoco.chain import MujocoEngine, calibrate, drop_spec, mjcf  # noqa: E402
from crossval.engines.mujoco.common import cushion_callback  # noqa: E402
from crossval.errors import EngineFailure, SettingsError  # noqa: E402
from crossval.reference.modes import analytic_frequencies  # noqa: E402

PEAK_RTOL = {"tip_rel_disp": 3e-3, "tip_rel_acc": 5e-3, "root_stress": 3e-3}


@pytest.fixture(scope="module")
def engine():
    return MujocoEngine()


@pytest.fixture(scope="module")
def fem_results():
    """``fem`` runs at its default settings, one per scenario, computed on first use."""
    cache = {}

    def get(name):
        if name not in cache:
            cache[name] = engines.get("fem").run(scenario.load(name))
        return cache[name]

    return get


@pytest.fixture(scope="module")
def baseline_run(engine, baseline):
    return engine.run(baseline)


def test_registry_finds_the_engine():
    engine = engines.get("mujoco")
    assert isinstance(engine, MujocoEngine)
    assert engine.availability() == (True, f"mujoco {mujoco.__version__}")
    assert engine.versions()["mujoco"] == mujoco.__version__


def test_f1_matched_first_frequency_is_analytic(engine, baseline):
    exact = analytic_frequencies(baseline.beam, 1)[0]
    for links in (6, 10, 16):
        f1 = engine.modes(baseline, {"stiffness_rule": "f1-matched", "links": links}, 1)[0]
        np.testing.assert_allclose(f1, exact, rtol=5e-4, err_msg=f"f1 of the f1-matched chain, N = {links}")


def _order(engine, scn, rule, links):
    exact = analytic_frequencies(scn.beam, 1)[0]
    err = [abs(engine.modes(scn, {"stiffness_rule": rule, "links": n}, 1)[0] / exact - 1) for n in links]
    return -np.polyfit(np.log(links), np.log(err), 1)[0]


def test_half_root_converges_at_second_order(engine, baseline):
    order = _order(engine, baseline, "half-root", [6, 8, 12, 16, 24])
    assert 1.7 < order < 2.3, f"half-root frequency error falls like N^-{order:.2f}, expected N^-2"


def test_naive_converges_at_first_order_only(engine, baseline):
    order = _order(engine, baseline, "naive", [6, 8, 12, 16, 24])
    assert 0.8 < order < 1.2, f"naive frequency error falls like N^-{order:.2f}, expected N^-1"


def test_f1f2_correction_moves_mode_two_only(engine, baseline):
    exact = analytic_frequencies(baseline.beam, 2)
    f1 = engine.modes(baseline, {"stiffness_rule": "f1-matched"}, 6)
    f12 = engine.modes(baseline, {"stiffness_rule": "f1f2-matched"}, 6)
    np.testing.assert_allclose(f12[:2], exact, rtol=1e-9, err_msg="f1, f2 of the f1f2-matched chain")
    # the rank-one tendon acts along M phi_2, orthogonal to every other mode: those stay put (round-off)
    np.testing.assert_allclose(f12[2:], f1[2:], rtol=1e-9, err_msg="modes 3-6 moved by the mode-2 correction")


def test_rotary_inertia_lowers_the_frequencies(engine, baseline):
    plain = engine.modes(baseline, {"stiffness_rule": "half-root"}, 3)
    rayleigh = engine.modes(baseline, {"stiffness_rule": "half-root", "rotary_inertia": True}, 3)
    assert np.all(rayleigh < plain)
    # Rayleigh's correction is ~(r k)^2: tiny for this slender beam (r / L = 0.03)
    np.testing.assert_allclose(rayleigh[0], plain[0], rtol=1e-3)


# the peaks against the reference of the engine's kinematics (fem-nl) on every shipped scenario, within the engine's
# declared tolerances: tests/test_engines.py


def test_signs_and_shapes_follow_fem(baseline_run, fem_results):
    reference = fem_results("hao_chen_2015")
    for channel in ("main_disp", "tip_rel_disp", "tip_rel_acc", "root_stress"):
        ours = np.interp(reference.time, baseline_run.time, baseline_run[channel])
        corr = np.corrcoef(ours, reference[channel])[0, 1]
        assert corr > 0.999, f"{channel}: correlation with fem {corr:.5f} (sign or shape differs)"


def test_tip_rel_acc_is_the_second_derivative_of_tip_rel_disp(baseline_run):
    t, w, acc = baseline_run.time, baseline_run["tip_rel_disp"], baseline_run["tip_rel_acc"]
    dt = t[1] - t[0]
    second_difference = (w[2:] - 2 * w[1:-1] + w[:-2]) / dt**2
    # central differences at ~9 µs err by (omega dt)^2 / 12: ~0.1 % of the 2 kHz content, far below 1 %
    scale = np.max(np.abs(acc))
    assert np.max(np.abs(second_difference - acc[1:-1])) < 0.01 * scale


def test_window_and_provenance(baseline_run, baseline):
    assert baseline_run.time[0] == 0.0
    assert math.isclose(baseline_run.time[-1], baseline.drop.duration, rel_tol=1e-9)
    settings = baseline_run.settings
    assert settings["stiffness_rule"] == "f1f2-matched" and settings["stiffness_scale"] > 1.0
    engine = MujocoEngine()
    assert settings["dt_used"] < engine.stable_timestep(baseline, engine.resolve_settings(baseline))


def test_unstable_step_is_refused_with_the_limit(engine, baseline):
    settings = engine.resolve_settings(baseline)
    limit = engine.stable_timestep(baseline, settings)
    with pytest.raises(SettingsError, match=r"stability limit is " + f"{limit:.3g}".replace(".", r"\.")) as info:
        engine.run(baseline, {"dt": 1.5 * limit})
    assert "\n" not in str(info.value)
    engine.resolve_settings(baseline, {"dt": 0.9 * limit})  # just below the limit is accepted


def test_discrete_integrator_is_not_limited_by_the_chain(engine, baseline):
    settings = engine.resolve_settings(baseline, {"integrator": "discrete"})
    assert engine.stable_timestep(baseline, settings) > 1e-3  # only the (slow) explicit cushion remains


def test_divergence_fails_visibly_and_clears_the_callback(engine, baseline):
    short = baseline.with_overrides({"drop.duration": 0.002})
    settings = engine.resolve_settings(short)
    unstable = {**settings, "dt": 5 * engine.stable_timestep(short, settings)}
    with pytest.raises(EngineFailure, match="diverged"):
        engine._run(short, unstable)  # bypasses validate() on purpose: a real unstable MuJoCo run
    assert mujoco.get_mjcb_act_bias() is None


def test_callback_is_cleared_after_a_run(baseline_run, baseline):
    assert mujoco.get_mjcb_act_bias() is None
    # the run used the callback "fastest" picks, and it acted: the cushion stopped the falling main body
    assert baseline_run.settings["callback_used"] == cushion_callback(baseline, "fastest")[1]
    assert baseline_run.peak("main_acc").abs > 100.0  # ~534 m/s^2; a free fall would give g


def test_python_callback_gives_the_same_drop(engine, baseline):
    if cushion_callback(baseline, "fastest")[1] != "c":
        pytest.skip("the C cushion callback could not be built (no C compiler or no mujoco headers): "
                    "'fastest' is the Python callback too, nothing to compare")
    short = baseline.with_overrides({"drop.duration": 0.01})
    python, fastest = engine.run(short, {"callback": "python"}), engine.run(short)
    for channel in ("main_disp", "tip_rel_acc"):
        np.testing.assert_allclose(python[channel], fastest[channel], rtol=1e-9,
                                   atol=1e-12 * np.abs(fastest[channel]).max())
    assert mujoco.get_mjcb_act_bias() is None


def test_one_way_coupling_matches_fem_one_way(engine, baseline, baseline_run):
    one_way = baseline.with_overrides({"coupling": "one-way"})
    ours, reference = engine.run(one_way), engines.get("fem").run(one_way)
    # the main body moves as if alone: the beam's reaction is scaled down by ONE_WAY_MASS_FACTOR = 1e4
    np.testing.assert_allclose(ours.peak("main_disp").abs, reference.peak("main_disp").abs, rtol=1e-5,
                               err_msg="one-way y1 peak against fem")
    for channel, rtol in PEAK_RTOL.items():
        np.testing.assert_allclose(ours.peak(channel).abs, reference.peak(channel).abs, rtol=rtol,
                                   err_msg=f"one-way: peak |{channel}| against fem")
    # the coupling is really off: two-way y1 differs by ~0.1 % (PHYSICS.md: ~0.2 % on the peaks)
    assert abs(ours.peak("main_disp").abs / baseline_run.peak("main_disp").abs - 1) > 5e-4


def test_spec_has_explicit_inertia_only(engine, baseline):
    model = drop_spec(baseline, engine.resolve_settings(baseline)).compile()
    beam = baseline.beam
    np.testing.assert_allclose(model.body_mass.sum(), baseline.main_body.mass + beam.beam_mass + beam.tip_mass,
                               rtol=1e-12, err_msg="total mass (the capsules and the box add none)")
    np.testing.assert_allclose(model.body("link3").mass[0], beam.beam_mass / 10, rtol=1e-12)
    np.testing.assert_allclose(model.body("link3").ipos, [beam.length / 20, 0, 0], rtol=1e-12)
    assert model.body("tip_mass").mass[0] == beam.tip_mass and not model.body("tip_mass").inertia.any()
    assert not model.geom_contype.any() and not model.geom_conaffinity.any()
    assert model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT


def test_mjcf_is_deterministic_and_loads_alone(engine, baseline):
    settings = engine.resolve_settings(baseline)
    text = mjcf(baseline, settings)
    calibrate.cache_clear()  # the same inputs from scratch: the calibration recomputed gives the same text
    assert text == mjcf(baseline, settings)
    assert text.startswith(f'<mujoco model="{baseline.name}">') and "crossval MuJoCo engine" in text
    model = mujoco.MjModel.from_xml_string(text)
    assert (model.nv, model.nu, model.ntendon) == (1 + settings["links"], 1, 1)
    # MuJoCo's writer keeps 6 significant digits: the file is the engine's model to that precision
    ours = drop_spec(baseline, settings).compile()
    for field in ("body_mass", "body_inertia", "body_ipos", "body_pos", "jnt_stiffness", "tendon_stiffness",
                  "wrap_prm", "actuator_biasprm", "key_qvel"):
        np.testing.assert_allclose(getattr(model, field), getattr(ours, field), rtol=5e-6, atol=1e-12,
                                   err_msg=field)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("impact").id)
    assert data.joint("drop").qvel[0] == pytest.approx(baseline.drop.impact_velocity, rel=5e-6)
    data.joint("drop").qpos[0] = 0.01  # compressed cushion, but no callback installed: the actuator is inactive
    mujoco.mj_forward(model, data)
    assert data.actuator("cushion").force[0] == 0.0


def test_export_model_writes_the_xml(engine, baseline, tmp_path):
    (path,) = engine.export_model(baseline, tmp_path)
    assert path == tmp_path / "hao_chen_2015.mujoco.xml"
    assert path.read_text() == mjcf(baseline, engine.resolve_settings(baseline))
    mujoco.MjModel.from_xml_path(str(path))


def test_benchmark_figures(engine, baseline):
    extras = engine.benchmark_extras(baseline)
    for key in ("us_per_step", "us_per_step_bare", "wall_per_drop_s", "callback_overhead_ratio"):
        assert math.isfinite(extras[key]) and extras[key] > 0, key
    assert mujoco.get_mjcb_act_bias() is None


def test_a_planted_cached_callback_is_rebuilt_not_run(tmp_path, monkeypatch, baseline):
    """A library planted in the callback cache (no cushion at all) is never loaded: its digest does not match."""
    import shutil as sh

    from crossval.engines.mujoco import common

    if sh.which("cc") is None and sh.which("gcc") is None:
        pytest.skip("no C compiler: the compiled callback is not used")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(common, "_C_CALLBACK", [])
    assert common._c_callback() is not None  # builds into tmp_path/crossval
    library = next((tmp_path / "crossval").glob("mujoco-cushion-*.so"))
    planted = common._C_SOURCE.replace("return -force;", "return 0;")  # a callback without any cushion
    src = tmp_path / "planted.c"
    src.write_text(planted)
    import subprocess

    include = __import__("pathlib").Path(mujoco.__file__).parent / "include"
    subprocess.run([sh.which("cc") or sh.which("gcc"), "-shared", "-fPIC", f"-I{include}", str(src), "-o",
                    str(library)], check=True)
    monkeypatch.setattr(common, "_C_CALLBACK", [])
    result = MujocoEngine().run(baseline, {"callback": "c"})
    assert result.peak("main_acc").abs > 500  # the real cushion acted: the planted library was rebuilt
    assert common._digest(library) == library.with_suffix(".so.sha256").read_text().strip()
