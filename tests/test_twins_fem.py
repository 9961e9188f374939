"""Twin paths of fem: the batched fem against single runs of the same scenario at the same step.

The batched fem (``crossval.reference.fem.solve_fem_batch`` / ``fem_batch_peaks``: the *chunked* path for members
that share system and step, the *elementwise* path for the others; ``FemEngine.run_batch`` on top,
which sweeps, the damage map and the critical-value bisections use) promises each member what ``solve_fem`` gives
it, to round-off.  A member it does not model (:func:`fem.batch_supported`: a prescribed pulse, a measured curve,
a viscous cushion, beam damping) it must say so and run alone through ``solve_fem``, not compute something else.

Tolerance: :data:`TWIN` = 1e-9 of each channel's range, sample by sample.  Both paths run the same recursion and
the same cushion equation, solved to round-off (``tests/test_cushion_solve.py``); only the association of the
sums differs, so they differ by round-off that a stable recursion of 1e3-1e5 steps accumulates.  Measured: <= 3e-12
of the range on the shipped scenarios, <= 2.5e-11 on the generated ones (tip_rel_acc without a tip mass: the stiff
modes carry it, each term ~1e4 times the sum).  1e-9 is the project's floor for what summation order alone moves a
long recursion (``crossval/baseline.py``, MIN_RTOL), 40x above the worst measured and far below any difference of
model (the coupling moves peaks by 2e-3, gravity during the impact by 1e-2, a cushion root stopped at 1e-6 by ~1e-6).
The member run alone is the same code: bit for bit.

Cases: every shipped scenario (at fem's defaults: 16 elements, the automatic step); the issue's foam product
(``twin_scenarios.foam_tube_product()``, lift-off inside the window); hypothesis-generated scenarios
(``twin_scenarios.scenarios()``), each twice: as drawn (its refusal checked where the batch does not model a feature)
and as its batchable core (no pulse, curve, cushion or beam damping), 8 elements and 2000 steps a window by default
(``-m slow``: fem's defaults, more scenarios).  A batch of ``BATCH_MIN_CHUNKED`` members (drop heights +-10 %)
exercises the chunked path, a pair with different main-body masses the elementwise one.

Measured cost of the default run: ~30 s of CPU on this 2-core machine.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

import twin_scenarios
from crossval import engines, scenario
from crossval.engines.fem import auto_time_step
from crossval.reference import fem

TWIN = 1e-9
DEFAULT_ELEMENTS = int(engines.get("fem").SETTINGS["n_elements"].default)
#: the reasons batch_supported gives, and the scenario feature each stands for
FEATURES = {
    "a prescribed pulse": lambda s: s.excitation.prescribed,
    "a measured cushion curve": lambda s: not s.cushion.is_cubic,
    "a viscous cushion": lambda s: s.cushion.damping != 0.0,
    "beam damping": lambda s: s.beam.damping_ratio != 0.0,
}


def _core(scn):
    """The scenario without what the batched scheme does not model (it becomes batchable)."""
    return scn.with_overrides({"cushion.damping": 0.0, "beam.damping_ratio": 0.0, "cushion.curve": "",
                               "excitation.kind": "drop", "excitation.peak": 0.0, "excitation.duration": 0.0})


def _step(scn, steps: int | None) -> float:
    """fem's automatic step (``steps=None``) or the window cut into ``steps``, as solve_fem takes it."""
    dt = auto_time_step(scn) if steps is None else scn.drop.duration / steps
    return scn.drop.duration / max(1, round(scn.drop.duration / dt))


def assert_same_channels(batched: dict, single: dict, label: str) -> None:
    assert batched["error"] == "", (label, batched["error"])
    np.testing.assert_array_equal(batched["time"], single["time"])
    for c in fem.BATCH_CHANNELS:
        span = np.ptp(single[c])
        worst = float(np.max(np.abs(batched[c] - single[c])))
        assert worst <= TWIN * span, f"{label} {c}: max |batched - single| = {worst:.3g}, {worst / span:.2e} of range"


def assert_same_peaks(peaks: dict, row: int, single: dict, label: str) -> None:
    """fem_batch_peaks' row: each peak is the single run's to TWIN of the range, at a sample that is a peak of the
    single run (two samples within TWIN of each other may swap), and the same rebound."""
    assert peaks["error"][row] == "", (label, peaks["error"][row])
    time = single["time"]
    h = time[1] - time[0]
    for c, name in enumerate(peaks["channels"]):
        values = single[name]
        tol = TWIN * np.ptp(values)
        k = int(np.argmax(np.abs(values)))
        assert abs(peaks["value"][row, c] - values[k]) <= tol, (label, name, peaks["value"][row, c], values[k])
        at = int(round(peaks["time"][row, c] / h))
        assert abs(abs(values[at]) - abs(values[k])) <= tol, (label, name, "peak at another sample")
    if "main_disp" in peaks["channels"]:
        y1 = single["main_disp"]
        out = np.flatnonzero(y1[1:] <= 0.0)
        expected = time[out[0] + 1] if out.size else np.inf
        got = peaks["rebound_time"][row]
        tie = out.size and abs(y1[out[0] + 1]) <= TWIN * np.ptp(y1)
        assert got == expected or tie, (label, "rebound", got, expected)


def check_twins(scn, n_elements: int, steps: int | None, label: str) -> None:
    """A batchable ``scn`` in a chunked batch (height variants sharing its system and step) and in an elementwise one
    (beside a member of another main-body mass), against single runs."""
    assert not fem.batch_supported(scn), fem.batch_supported(scn)
    dt = _step(scn, steps)
    heights = scn.drop.height * np.linspace(0.9, 1.1, fem.BATCH_MIN_CHUNKED - 1)
    members = [scn] + [scn.with_overrides({"drop.height": float(h)}) for h in heights]
    single = fem.solve_fem(scn, n_elements, dt)
    assert_same_channels(fem.solve_fem_batch(members, n_elements, dt)[0], single, f"{label} chunked")
    assert_same_peaks(fem.fem_batch_peaks(members, n_elements, dt), 0, single, f"{label} chunked")
    other = scn.with_overrides({"main_body.mass": 1.3 * scn.main_body.mass})
    pair = fem.solve_fem_batch([scn, other], n_elements, [dt, _step(other, steps)])
    assert_same_channels(pair[0], single, f"{label} elementwise")


def check_refused(scn, n_elements: int, steps: int | None, label: str, peaks: bool = False) -> None:
    """A member the batch does not model: the reason names a feature the scenario has, and the member is run alone,
    bit for bit the single run (beside a batchable member); ``peaks``: fem_batch_peaks' too."""
    reason = fem.batch_supported(scn)
    present = {r for r, has in FEATURES.items() if has(scn)}
    assert reason in present, (label, reason, present)
    core = _core(scn)
    dt, steps_used = _step(scn, steps), [_step(scn, steps), _step(core, steps)]
    single = fem.solve_fem(scn, n_elements, dt)
    out = fem.solve_fem_batch([scn, core], n_elements, steps_used)[0]
    assert out["error"] == "", (label, out["error"])
    for name in fem.BATCH_CHANNELS:
        np.testing.assert_array_equal(out[name], single[name], err_msg=f"{label} {name}")
    if peaks:
        found = fem.fem_batch_peaks([scn, core], n_elements, steps_used)
        assert found["error"][0] == ""
        for c, name in enumerate(fem.BATCH_CHANNELS):
            assert found["value"][0, c] == single[name][np.argmax(np.abs(single[name]))], (label, name)


SHIPPED = scenario.list_scenarios()
BATCHED = [n for n in SHIPPED if not fem.batch_supported(scenario.load(n))]
ALONE = [n for n in SHIPPED if fem.batch_supported(scenario.load(n))]
#: windows of more than 0.1 s (physical_drop's 0.8 s, its second impact): 8 elements and 8000 steps by default,
#: fem's defaults with -m slow (the twin property does not depend on the mesh or the step)
LONG = [n for n in SHIPPED if scenario.load(n).drop.duration > 0.1]


@pytest.mark.parametrize("name", [n for n in BATCHED if n not in LONG])
def test_shipped_scenario_batched_equals_single_runs(name):
    check_twins(scenario.load(name), DEFAULT_ELEMENTS, None, name)


@pytest.mark.parametrize("name", [n for n in BATCHED if n in LONG])
def test_long_shipped_scenario_batched_equals_single_runs(name):
    check_twins(scenario.load(name), 8, 8000, name)


@pytest.mark.slow
@pytest.mark.parametrize("name", [n for n in BATCHED if n in LONG])
def test_long_shipped_scenario_at_fem_defaults_batched_equals_single_runs(name):
    check_twins(scenario.load(name), DEFAULT_ELEMENTS, None, name)


@pytest.mark.parametrize("name", ALONE)
def test_shipped_scenario_the_batch_does_not_model_is_run_alone(name):
    check_refused(scenario.load(name), DEFAULT_ELEMENTS, None, name, peaks=True)


@pytest.mark.parametrize("n_elements, steps", [(8, 2000), pytest.param(DEFAULT_ELEMENTS, None, marks=pytest.mark.slow)])
def test_foam_product_is_refused_and_its_cubic_core_batched(n_elements, steps):
    """The issue's product: its curve is refused (run alone); the same product on a cubic cushion lifts off inside
    the window and is batched."""
    product = twin_scenarios.foam_tube_product()
    check_refused(product, n_elements, steps, "foam_tube_product")
    core = _core(product).with_overrides({"cushion.e": 3.0e8})
    y1 = fem.solve_fem(core, n_elements, _step(core, steps))["main_disp"]
    assert np.any(y1[1:] <= 0.0), "the cubic core should lift off inside the window"
    check_twins(core, n_elements, steps, "foam_tube_product cubic core")


@pytest.mark.parametrize("names", [[n for n in SHIPPED if n not in LONG],
                                   pytest.param(SHIPPED, marks=pytest.mark.slow)])
def test_run_members_gives_each_shipped_scenario_the_engine_run(names):
    """The studies' entry (``FemEngine.run_batch``, every member at fem's exact step) against
    ``FemEngine.run`` at its defaults, refused features run by the engine: the same peaks and steps (the long
    windows with -m slow: a pooled block steps to its longest member's end)."""
    from conftest import default_run

    out = engines.get("fem").run_batch([scenario.load(n) for n in names])
    for i, name in enumerate(names):
        assert out["error"][i] == "", (name, out["error"][i])
        result = default_run("fem", name)
        assert out["dt_used"][i] == result.settings["dt_used"]
        for c, channel in enumerate(out["channels"]):
            span = np.ptp(result[channel])
            assert abs(out["value"][i, c] - result.peak(channel).value) <= TWIN * span, (name, channel)


def test_a_prescribed_pulse_goes_to_the_engine_in_the_studies_batch():
    """``FemEngine.run_batch`` does not put a pulse through the batched scheme: the engine runs it."""
    scn = scenario.load("shock_half_sine")
    out = engines.get("fem").run_batch([scn])
    result = engines.get("fem").run(scn)
    assert out["error"] == [""]
    for c, channel in enumerate(out["channels"]):
        assert out["value"][0, c] == result.peak(channel).value, channel


def _generated(scn, n_elements: int, steps: int | None) -> None:
    if fem.batch_supported(scn):
        check_refused(scn, n_elements, steps, "generated")
    check_twins(_core(scn), n_elements, steps, "generated core")


@given(twin_scenarios.scenarios())
@settings(max_examples=10, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
def test_generated_scenarios_batched_equal_single_runs(scn):
    _generated(scn, 8, 2000)


@pytest.mark.slow
@given(twin_scenarios.scenarios())
@settings(max_examples=40, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
def test_generated_scenarios_at_fem_defaults_batched_equal_single_runs(scn):
    _generated(scn, DEFAULT_ELEMENTS, None)
