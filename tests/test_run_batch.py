"""``Engine.run_batch``, the batched runs of the engine protocol: by default one run after another; fem's batched
scheme gives each member what its single run gives (twin paths, to round-off); every member's refusal or failure
is its own."""

from __future__ import annotations

import numpy as np
import pytest

from crossval import engines, scenario
from crossval.engines.base import Engine

#: a member no engine can represent (L/r below 10: not a slender beam), refused before it runs
NOT_SLENDER = {"beam.length": 0.01}


def _members():
    base = scenario.load("hao_chen_2015")
    return [base.with_overrides({"drop.height": 0.6}), base.with_overrides(NOT_SLENDER),
            base.with_overrides({"drop.height": 1.0, "cushion.contact": "unilateral"})]


def test_the_default_is_one_run_after_another_each_failure_its_own():
    engine = engines.get("ifdm")
    settings = {"n_segments": 10, "dt": 1e-5}
    members = _members()
    out = engine.run_batch(members, settings, ("root_stress", "tip_rel_disp", "main_disp"))
    assert out["error"][0] == "" and out["error"][2] == ""
    assert out["error"][1].startswith("ScenarioError: beam.radius") and "slender" in out["error"][1]
    assert np.all(np.isnan(out["value"][1])) and out["settings"][1] == {}
    for i in (0, 2):
        single = engine.run(members[i], settings)
        for c, channel in enumerate(out["channels"]):
            assert out["value"][i, c] == single.peak(channel).value and out["time"][i, c] == single.peak(channel).time
        assert out["dt_used"][i] == single.dt
    # the unilateral drop lifts off inside the window, the bilateral one is pulled back through y1 = 0
    assert 0 < out["rebound_time"][2] < members[2].drop.duration


def test_fem_batched_scheme_is_its_single_runs():
    fem = engines.get("fem")
    settings = {"n_elements": 6}
    members = _members()
    assert fem.batchable(settings) and not engines.get("ifdm").batchable({})
    batched = fem.run_batch(members, settings)
    looped = Engine.run_batch(fem, members, settings)  # the protocol's default: one FemEngine.run per member
    assert batched["error"][1] == looped["error"][1] != "" and batched["error"][0] == batched["error"][2] == ""
    ok = [0, 2]
    span = np.array([[np.ptp(fem.run(members[i], settings)[c]) for c in batched["channels"]] for i in ok])
    assert np.all(np.abs(batched["value"][ok] - looped["value"][ok]) <= 1e-12 * span)  # round-off of the recursion
    assert np.array_equal(batched["dt_used"][ok], looped["dt_used"][ok])
    assert np.array_equal(batched["rebound_time"][ok], looped["rebound_time"][ok])


def test_shared_steps_are_the_batched_ladder_in_both_paths():
    """With a ``step_quantum`` the members share the ladder's steps whichever path runs them."""
    fem = engines.get("fem")
    members = [m for i, m in enumerate(_members()) if i != 1]
    batched = fem.run_batch(members, {}, ("root_stress",), step_quantum=64)
    looped = Engine.run_batch(fem, members, {}, ("root_stress",), step_quantum=64)
    counts = np.array([m.drop.duration for m in members]) / batched["dt_used"]
    assert np.allclose(counts, np.round(counts / 64) * 64, rtol=0, atol=1e-6)
    assert np.allclose(batched["dt_used"], looped["dt_used"], rtol=1e-15, atol=0)
    assert np.allclose(batched["value"], looped["value"], rtol=1e-12, atol=0)
