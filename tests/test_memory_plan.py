"""Limits that hold (issue 24): each engine's memory estimate (``Engine.run_plan``, what ``--max-memory`` checks)
is at least the run's measured peak and within 1.5 times it. The peak is ``tracemalloc``'s: every allocation of
the run that Python sees (numpy's arrays included; a simulator's own C++ storage, Exudyn's sensors, is not), which
is deterministic, so this is not a timing test."""

from __future__ import annotations

import gc
import tracemalloc

import pytest

from crossval import engines, scenario

#: the engines with a plan, on windows long enough that the stored history dominates (0.1 s: ~1e4 steps)
CASES = [("fem", {}), ("ifdm", {}), ("fem-nl", {}), ("mujoco", {"links": 6}), ("mujoco-flex", {"segments": 10}),
         ("exudyn", {"n_elements": 4}), ("exudyn-modal", {})]


@pytest.mark.parametrize("name, settings", CASES, ids=[c[0] for c in CASES])
@pytest.mark.parametrize("scenario_name", ["hao_chen_2015", "cushion_e_1000"])
def test_the_memory_estimate_holds_and_is_sharp(name, settings, scenario_name):
    engine = engines.get(name)
    ok, why = engine.availability()
    if not ok:
        pytest.skip(f"{name} is not available here: {why}")
    scn = scenario.load(scenario_name, {"drop.duration": 0.1})
    estimate = engine.run_plan(scn, engine.resolve_settings(scn, settings)).memory_bytes
    gc.collect()
    tracemalloc.start()
    try:
        engine.run(scn, settings)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak <= estimate <= 1.5 * peak, (name, peak / 2**20, estimate / 2**20)
