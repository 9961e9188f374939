"""Twin-path conformance of the MuJoCo engines: two code paths that compute the same model must give the same drop.

Pairs, each run on the same scenario with the same settings:

(a) ``mujoco`` with the compiled C cushion callback against ``--opt callback=python``;
(b) ``mujoco-flex``, the same two callbacks;
(c) ``mujoco-native`` (the cushion as MuJoCo's polynomial spring, no callback; cubic law without damping only, it
    raises UnsupportedScenario otherwise: those cases are skipped) against ``mujoco`` (compiled callback): the
    same chain by construction (``native.py``: "the same physics through a different code path"), under the
    default ``euler`` integrator; under ``discrete`` they differ by design (the spring is then implicit), held to
    the documented ~1e-3 in :func:`test_native_differs_by_design_under_discrete`;
(d) ``crossval.engines.mujoco.rollout.rollout_peaks`` against single ``mujoco-native`` runs.

Tolerances (histories compared sample by sample, on the same time grid, each channel relative to its own peak).
Where they come from: the twins compute the same law, so they differ by round-off, which the run then carries.  How
far a run carries round-off was measured directly: the drop height changed by 4e-16 (relative) moves
cushion_e_216's histories by the same amounts as its twins differ (chain: 4e-12 against 3.8e-12 on tip_rel_acc;
flex: 1.5e-7 against 1.8e-7).  Measured twin differences (this machine, mujoco 4.1.0; "short": the default run
below, at 4 and at 6 links / flex segments, over the shipped cases, the variants and 40 generated scenarios;
"full": every case's whole window at the engines' defaults, ``-m slow``):

- (a) ``mujoco`` C vs Python: <= 2.2e-12 short on every channel, and in full windows <= 1e-12 on every channel but
  tip_rel_acc, a sum of joint accelerations: 1.6e-11 (physical_drop's 0.8 s); 2.8e-10 on a generated product
  with a 1e-13 kg tip mass at 6 links (its 1-ulp height perturbation: 2.7e-10).  Held to :data:`SAME_LAW`: 1e-9,
  tip_rel_acc 1e-8.
- (b) ``mujoco-flex`` C vs Python: main_disp <= 7e-13, tip_rel_disp <= 9e-10, main_acc <= 3e-10 short / 5e-9
  full, root_stress <= 1e-8 short / 3.4e-8 full, tip_rel_acc <= 5.4e-8 short, 1.8e-7 over 50 ms (full), 4e-5
  over physical_drop's 0.8 s, and 7.9e-5 on a generated product with a 1e-9 kg tip mass (6 segments; its 1-ulp
  height perturbation: 5e-5).  The flex's accelerations are its vertices' raw accelerations, which carry the
  cable's undamped top modes (axial up to ~300 kHz): a round-off perturbation of the state shows there magnified
  by (omega_max / omega_peak)^2, most where no tip mass holds the tip vertex, and grows over a long window.  Held
  to :data:`FLEX_SAME_LAW` (short) and :data:`FLEX_SAME_LAW_FULL` (full windows), per channel, 13x (tip_rel_acc) to
  1000x the measured worst.
- (c) ``mujoco-native`` vs ``mujoco``: the same chain, "only the order MuJoCo sums the forces" (``native.py``,
  1.1e-11 measured there over the shipped scenarios; ``test_mujoco_models.py`` asserts 1e-10 on three cases):
  <= 1.5e-11 here over the shipped cases (full), 2.2e-10 on tip_rel_acc of the generated product above.  Held to
  the chain's round-off bounds, :data:`SAME_MODEL` = :data:`SAME_LAW`.
- (d) the rollout runs the single run's own ``mj_step`` sequence and sample arithmetic (``rollout.py``): peaks to
  :data:`SAME_ARITHMETIC` = 1e-12 relative, their times exactly (as ``test_mujoco_rollout.py``).

Every bound is far below a difference of law: issue 21's wrong answer was O(1) (main_disp 0.024 m against 0.110 m).

Cases: every shipped scenario; ``twin_scenarios.foam_tube_product()`` (issue 21's product, its unused ``e`` 0) and
variants (cushion damping, one-way coupling, gravity with lift-off and re-contact, a curve extrapolated beyond its
end, a curve with a flat plateau, a bilateral curve, the e = 0 linear unilateral cushion); and hypothesis-generated
scenarios (``twin_scenarios.scenarios()``, whose simplest draws are the trigger: unilateral, e = 0).  The default
run cuts each window to its last main-body event (peak, lift-off, a unilateral re-contact, within 60 ms, from
``twin_scenarios.main_body_events``) plus 1 ms, or a pulse plus 1 ms, checks that the lift-off and re-contact
really happen in the run, and runs 4 links and 4 flex segments (:data:`DEFAULT_RUN`; the twins are the same model
at any resolution).  ``-m slow``: full windows at the engines' defaults, and 60 generated scenarios.

On the code before the fix of issue 21 (``biasprm[2]`` holding the unilateral flag, rewritten by MuJoCo's
compiler when e = 0), checked by running this file against that code: 16 tests fail.  (a) and (b) on
foam_tube_product and its damped, one-way, re-contact, extrapolated and flat variants and on linear_unilateral (the
compiled callback pulls the product back after lift-off: main_disp off by 2e-4 to 1.2 of its peak, tip_rel_acc by
0.1 to 0.8), (c) on linear_unilateral (e = 0), and the generated test on its first example (unilateral, e = 0);
(d), the bilateral curve and every shipped scenario pass (none has e = 0: they never met the bug).

Measured cost of the default run of this file: ~45 s of CPU on this 2-core machine (3 generated examples: ~14 s).
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco", reason="the mujoco package is not installed: MuJoCo twin tests skipped")

from hypothesis import HealthCheck, Phase, given, settings  # noqa: E402

import twin_scenarios  # noqa: E402
from crossval import engines  # noqa: E402
from crossval import scenario as scenario_mod  # noqa: E402
from crossval.engines.base import MIN_SAMPLES  # noqa: E402
from crossval.engines.mujoco import common, rollout  # noqa: E402
from crossval.errors import CrossvalError, UnsupportedScenario  # noqa: E402

#: the chain's twins, per channel (module docstring): tip_rel_acc, a sum of joint accelerations, carries round-off
#: most (up to 3e-10 of its peak where no tip mass holds the tip)
SAME_LAW = {"main_disp": 1e-9, "tip_rel_disp": 1e-9, "main_acc": 1e-9, "root_stress": 1e-9, "tip_rel_acc": 1e-8}
#: mujoco-flex's raw vertex accelerations carry the cable's undamped top modes, which magnify round-off by
#: (omega_max / omega_peak)^2 and grow with the window: per-channel bounds, short and full windows (module docstring)
FLEX_SAME_LAW = {"main_disp": 1e-9, "tip_rel_disp": 1e-7, "main_acc": 1e-7, "root_stress": 1e-6, "tip_rel_acc": 1e-3}
FLEX_SAME_LAW_FULL = {**FLEX_SAME_LAW, "main_acc": 1e-6, "root_stress": 1e-5}
#: mujoco-native against mujoco: the same chain, its forces summed in another order: the chain's round-off bounds
SAME_MODEL = SAME_LAW
SAME_ARITHMETIC = 1e-12
#: generated examples are runs of seconds: no shrinking (a failure reports the example as generated)
PHASES = (Phase.explicit, Phase.reuse, Phase.generate)
#: the default run's window: the last main-body event within EVENT_HORIZON, plus MARGIN (100 samples)
EVENT_HORIZON = 0.06
MARGIN = 0.001
#: the default run's resolution (the engines' defaults, 10 links and 20 segments, under -m slow): the twins are the
#: same model at any resolution, and the 4-link chain takes a 6x longer step than the 10-link one
DEFAULT_RUN = {"mujoco": {"links": 4}, "mujoco-native": {"links": 4}, "mujoco-flex": {"segments": 4}}
CHANNELS = ("main_disp", "main_acc", "tip_rel_disp", "tip_rel_acc", "root_stress")


def _plateau_curve() -> tuple:
    """A foam curve whose force is flat over the middle (PCHIP slope 0 at those knots), 32 points to 0.05 m."""
    x = np.linspace(0.0, 0.05, 32)
    force = np.minimum(4.0e4 * x, 400.0) + np.where(x > 0.02, 3.0e9 * np.clip(x - 0.02, 0, None) ** 3, 0.0)
    return tuple((float(a), float(b)) for a, b in zip(x, force))


def _variants() -> dict:
    foam = twin_scenarios.foam_tube_product
    critical = 2.0 * math.sqrt(4.0e4 * 2.0)
    return {
        "foam_tube_product": foam(),
        "foam_damped": foam(damping=0.2 * critical),
        "foam_one_way": foam(coupling="one-way"),
        # a 0.5 kg body dropped 0.3 mm, gravity on: lift-off at ~14 ms, back on the cushion at ~30 ms
        "foam_re_contact": foam(main_mass=0.5, height=0.0003, gravity_during_impact=True, duration=0.06),
        "foam_extrapolated": foam(curve=twin_scenarios.foam_curve(end=0.012), extrapolate="linear"),
        "foam_flat": foam(curve=_plateau_curve()),
        "foam_bilateral": foam(contact="bilateral"),
        # the cubic law with e = 0, unilateral, stiff enough to lift off at ~31 ms: mujoco-native's twin too
        "linear_unilateral": scenario_mod.load("unilateral_baseline").with_overrides({"cushion.e": 0.0,
                                                                                       "cushion.k0": 1e5}),
    }


@functools.lru_cache(maxsize=None)
def cases() -> dict:
    out = {name: scenario_mod.load(name) for name in scenario_mod.shipped_scenarios()}
    out.update(_variants())
    return out


CASE_NAMES = sorted(cases())


def events(scn) -> dict:
    return twin_scenarios.main_body_events(scn)


def short(scn):
    """``scn`` cut to its last main-body event within :data:`EVENT_HORIZON` plus :data:`MARGIN` (a pulse: its
    duration plus the margin), never shorter than 2 MIN_SAMPLES samples nor longer than its own window."""
    if scn.excitation.prescribed:
        window = scn.excitation.duration + MARGIN
    else:
        found = events(scn)
        if scn.cushion.contact == "bilateral":  # its "re-contact" is the next swing of the same oscillation
            found["re_contact"] = None
        found = [t for t in found.values() if t is not None and t <= EVENT_HORIZON]
        window = (max(found) if found else EVENT_HORIZON) + MARGIN
    # the engines refuse fewer than MIN_SAMPLES samples: keep twice that many at the coarsest sampling of the runs
    window = max(window, 2 * MIN_SAMPLES * max(_sample_spacing(scn, name) for name in DEFAULT_RUN))
    if window >= scn.drop.duration:
        return scn
    return scn.with_overrides({"drop.duration": window})


def _sample_spacing(scn, name: str) -> float:
    """The output sample spacing [s] of engine ``name`` in the default run (0 if it refuses the settings)."""
    engine = engines.get(name)
    try:
        return engine.plan(scn, engine.resolve_settings(scn, options_of(name, False))).sample_s
    except CrossvalError:
        return 0.0


@functools.lru_cache(maxsize=None)
def scenario_of(name: str, full: bool):
    scn = cases()[name]
    return scn if full else short(scn)


def options_of(engine: str, full: bool, callback: str | None = None) -> dict:
    options = {} if full else dict(DEFAULT_RUN[engine])
    return options if callback is None else {**options, "callback": callback}


@functools.lru_cache(maxsize=None)
def run(name: str, engine: str, callback: str | None, full: bool):
    """One run of a case (cached: pairs share runs), or the UnsupportedScenario the engine declares (or raised)."""
    options = options_of(engine, full, callback)
    supported, why = engines.get(engine).supports(scenario_of(name, full))
    if not supported:
        return UnsupportedScenario(why)
    try:
        return engines.get(engine).run(scenario_of(name, full), options)
    except UnsupportedScenario as exc:
        return exc


def differences(a, b) -> dict[str, float]:
    """Largest difference of each channel's whole history, relative to the channel's peak in ``b``."""
    assert np.array_equal(a.time, b.time), "the twins sample different instants"
    out = {}
    for channel in CHANNELS:
        scale = float(np.max(np.abs(b[channel])))
        out[channel] = float(np.max(np.abs(a[channel] - b[channel]))) / (scale if scale > 0 else 1.0)
    return out


def assert_twins(a, b, tolerance, what: str) -> None:
    """Every channel within ``tolerance`` (a number, or one per channel) of its peak, over the whole history."""
    diff = differences(a, b)
    bound = tolerance if isinstance(tolerance, dict) else dict.fromkeys(CHANNELS, tolerance)
    over = {k: v for k, v in diff.items() if not v <= bound[k]}
    assert not over, (f"{what}: " + ", ".join(f"{k} differs by {v:.3g} of its peak (tolerance {bound[k]:g})"
                                              for k, v in over.items())
                      + "; all: " + ", ".join(f"{k} {v:.2g}" for k, v in diff.items()))


def assert_events_happen(scn, result) -> None:
    """The window holds the main body's lift-off (and re-contact) that :func:`events` predicted."""
    if scn.excitation.prescribed:
        return
    found = events(scn)
    y, t = result["main_disp"], result.time
    if found["lift_off"] is not None and found["lift_off"] < t[-1] - MARGIN / 2:
        assert np.min(y) < 0, f"{scn.name}: no lift-off in the window (predicted at {found['lift_off']:.4g} s)"
        if found["re_contact"] is not None and found["re_contact"] < t[-1] - MARGIN / 2:
            after = t > t[np.argmax(y < 0)]
            assert np.any(y[after] > 0), f"{scn.name}: no re-contact (predicted at {found['re_contact']:.4g} s)"


def _c_available() -> bool:
    return common._c_callback() is not None


needs_c = pytest.mark.skipif(not _c_available(), reason="no C compiler or mujoco headers: the compiled callback "
                                                       "is not built, nothing to compare with the Python one")


# ------------------------------------------------------------------------------------------------ the pairs
def _compiled_vs_python(name: str, engine: str, full: bool) -> None:
    compiled, python = run(name, engine, "c", full), run(name, engine, "python", full)
    assert compiled.settings["callback_used"] == "c" and python.settings["callback_used"] == "python"
    assert_events_happen(scenario_of(name, full), python)
    tolerance = SAME_LAW if engine == "mujoco" else FLEX_SAME_LAW_FULL if full else FLEX_SAME_LAW
    assert_twins(compiled, python, tolerance, f"{engine} {name}: compiled vs Python callback")


def _native_vs_mujoco(name: str, full: bool) -> None:
    native = run(name, "mujoco-native", None, full)
    if isinstance(native, UnsupportedScenario):
        pytest.skip(f"mujoco-native does not model {name}: {native}")
    assert_twins(native, run(name, "mujoco", "c", full), SAME_MODEL, f"mujoco-native vs mujoco, {name}")


def _rollout_vs_single(names, full: bool) -> None:
    names = [n for n in names if not isinstance(run(n, "mujoco-native", None, full), UnsupportedScenario)]
    batched = rollout.rollout_peaks([scenario_of(n, full) for n in names], options_of("mujoco-native", full),
                                    nthread=2)
    assert batched["error"] == [""] * len(names), batched["error"]
    for i, name in enumerate(names):
        single = run(name, "mujoco-native", None, full)
        for c, channel in enumerate(batched["channels"]):
            peak = single.peak(channel)
            assert batched["time"][i, c] == peak.time, f"{name} {channel}: peak time"
            np.testing.assert_allclose(batched["value"][i, c], peak.value, rtol=SAME_ARITHMETIC, atol=0,
                                       err_msg=f"rollout vs single mujoco-native, {name} {channel}")


@needs_c
@pytest.mark.parametrize("name", CASE_NAMES)
def test_mujoco_compiled_and_python_callbacks_agree(name):
    _compiled_vs_python(name, "mujoco", full=False)


@needs_c
@pytest.mark.parametrize("name", CASE_NAMES)
def test_flex_compiled_and_python_callbacks_agree(name):
    _compiled_vs_python(name, "mujoco-flex", full=False)


@needs_c
@pytest.mark.parametrize("name", CASE_NAMES)
def test_native_reproduces_mujoco(name):
    _native_vs_mujoco(name, full=False)


def test_rollout_peaks_equal_single_native_runs():
    _rollout_vs_single(CASE_NAMES, full=False)


def test_native_differs_by_design_under_discrete():
    """``discrete`` takes the native spring implicitly, ``mujoco``'s bias stays explicit: ``native.py`` documents
    ~1e-3 of the peaks at h = 2e-6 s.  Held to (1e-5, 5e-3): a different integration, not a different law."""
    scn = short(scenario_mod.load("hao_chen_2015"))
    options = {"integrator": "discrete", "dt": 2e-6}
    native = engines.get("mujoco-native").run(scn, {**options_of("mujoco-native", False), **options})
    chain = engines.get("mujoco").run(scn, {**options_of("mujoco", False), **options})
    diff = differences(native, chain)
    assert 1e-5 < diff["main_disp"] < 5e-3 and max(diff.values()) < 5e-3, diff


# --------------------------------------------------------------------------------------- generated scenarios
def _generated_twins(scn, full: bool) -> None:
    scn = scn if full else short(scn)
    chain, flex, native = engines.get("mujoco"), engines.get("mujoco-flex"), engines.get("mujoco-native")
    compiled = chain.run(scn, options_of("mujoco", full, "c"))
    python = chain.run(scn, options_of("mujoco", full, "python"))
    assert_events_happen(scn, python)
    assert_twins(compiled, python, SAME_LAW, "mujoco: compiled vs Python callback")
    assert_twins(flex.run(scn, options_of("mujoco-flex", full, "c")),
                 flex.run(scn, options_of("mujoco-flex", full, "python")),
                 FLEX_SAME_LAW_FULL if full else FLEX_SAME_LAW, "mujoco-flex: compiled vs Python callback")
    if not native.supports(scn)[0]:
        return
    single = native.run(scn, options_of("mujoco-native", full))
    assert_twins(single, compiled, SAME_MODEL, "mujoco-native vs mujoco")
    batched = rollout.rollout_peaks([scn], options_of("mujoco-native", full))
    assert batched["error"] == [""], batched["error"]
    for c, channel in enumerate(batched["channels"]):
        assert batched["time"][0, c] == single.peak(channel).time
        np.testing.assert_allclose(batched["value"][0, c], single.peak(channel).value, rtol=SAME_ARITHMETIC, atol=0)


@needs_c
@settings(max_examples=3, deadline=None, derandomize=True, phases=PHASES, suppress_health_check=[HealthCheck.too_slow])
@given(twin_scenarios.scenarios())
def test_generated_scenarios_keep_the_twins_together(scn):
    _generated_twins(scn, full=False)


# ------------------------------------------------------------------------------------------------ slow: all of it
@pytest.mark.slow
@needs_c
@pytest.mark.parametrize("name", CASE_NAMES)
def test_full_windows_keep_the_twins_together(name):
    """Every pair over each case's whole window, flex at its default 20 segments (physical_drop: 0.8 s with its
    second impact; damped_drop's flex step is ~4e-8 s: ~15 s per flex run)."""
    _compiled_vs_python(name, "mujoco", full=True)
    _compiled_vs_python(name, "mujoco-flex", full=True)
    if not isinstance(run(name, "mujoco-native", None, True), UnsupportedScenario):
        _native_vs_mujoco(name, full=True)
        _rollout_vs_single([name], full=True)


@pytest.mark.slow
@needs_c
@settings(max_examples=60, deadline=None, derandomize=True, phases=PHASES, suppress_health_check=[HealthCheck.too_slow])
@given(twin_scenarios.scenarios())
def test_many_generated_scenarios_keep_the_twins_together(scn):
    _generated_twins(scn, full=False)
