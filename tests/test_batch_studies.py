"""The studies on the batched fem: sweeps in batched tasks, the batched bisection, the damage map.

Tolerance: the batched recursion differs from ``solve_fem`` only in the association of its sums (see
``crossval/reference/fem.py``), and each batched member runs at exactly the single run's step, so a peak value agrees
with the single run's within 1e-12 relative (measured: <= 5e-13 over these grids, as in tests/test_batch.py); the
peak times, the rebound, the errors, the settings used and everything else of a record are equal exactly.
"""

import math

import pytest

from crossval import studies
from crossval.studies import SweepCase, design, sweeps

#: a cheap fem (about 10 ms a drop, a shared step: the chunked path); its peaks are within 0.2 % of converged
CHEAP_FEM = {"n_elements": 4, "dt": 4e-5}
ROUND_OFF = 1e-12


def _grid():
    """36 cheap cases sharing one step (the chunked path), 4 at fem's automatic step (each its own step: the
    elementwise path), two refused by the engine inside a batched group, one that cannot load, one Newmark."""
    cases = [SweepCase("hao_chen_2015", {"drop.height": h, "cushion.e": e, "cushion.contact": c}, "fem", CHEAP_FEM)
             for h in (0.3, 0.7, 1.1, 1.5, 1.9, 2.3) for e in (2e7, 2e8, 1e9) for c in ("bilateral", "unilateral")]
    cases += [SweepCase("hao_chen_2015", {"drop.height": h, "cushion.e": e}, "fem", {})
              for h in (0.5, 1.4) for e in (7.2e7, 8e8)]
    cases += [SweepCase("hao_chen_2015", {"drop.height": 60.0, "beam.youngs_modulus": 5e7}, "fem", CHEAP_FEM),
              SweepCase("hao_chen_2015", {"drop.duration": 1e-3}, "fem", CHEAP_FEM),
              SweepCase("hao_chen_2015", {"drop.hieght": 0.5}, "fem", CHEAP_FEM),
              SweepCase("hao_chen_2015", {"drop.height": 0.5}, "fem", {"integrator": "newmark", **CHEAP_FEM})]
    return cases


def _assert_same_records(batched, single):
    assert [r["case_id"] for r in batched] == [r["case_id"] for r in single]
    for b, s in zip(batched, single):
        assert b["error"] == s["error"]
        assert set(b) == set(s)
        for key in ("case", "rebound_s", "versions", "settings_used"):
            assert b[key] == s[key], (key, b["case"])
        assert set(b["peaks"]) == set(s["peaks"])
        for channel, (value, when) in s["peaks"].items():
            assert b["peaks"][channel][1] == when, (channel, b["case"])
            assert b["peaks"][channel][0] == pytest.approx(value, rel=ROUND_OFF, abs=0), (channel, b["case"])


@pytest.fixture(scope="module")
def unbatched():
    return studies.run_sweep(_grid(), workers=1, progress=False, batch=False)


def test_batched_sweep_records_equal_the_unbatched_ones(unbatched):
    batched = studies.run_sweep(_grid(), workers=2, progress=False)
    assert batched.tasks < len(_grid()) - 2  # the fem cases went in batched tasks
    assert batched.compute_s > 0 and 0 <= batched.task_overhead < 1
    _assert_same_records(batched.records, unbatched.records)
    errors = [r["error"] for r in batched.records]
    assert "tip deflection" in errors[40] and "output samples" in errors[41]  # refused, inside a batched group
    assert "unknown key 'drop.hieght'" in errors[42]
    assert sum(bool(e) for e in errors) == 3  # the others went on


def test_resumed_batched_sweep_runs_only_the_missing_cases(tmp_path, unbatched):
    store = tmp_path / "sweep.jsonl"
    cases = _grid()
    first = studies.run_sweep(cases[:20], workers=1, progress=False, store=store)
    assert first.ran == 20
    lines = store.read_text().splitlines()
    store.write_text("\n".join(lines[:-1] + [lines[-1][:30]]) + "\n")  # the last record torn by an interruption
    again = studies.run_sweep(cases, workers=1, progress=False, store=store)
    assert (again.ran, again.resumed) == (len(cases) - 19, 19)
    assert len(studies.load_store(store)) == len(cases)
    _assert_same_records(again.records, unbatched.records)
    assert studies.run_sweep(cases, workers=1, progress=False, store=store).ran == 0


def test_batch_task_size_is_automatic():
    assert sweeps.batch_task_size(5_000, 2) == 2500  # a task a worker
    assert sweeps.batch_task_size(10_000, 2) == 2500  # two rounds: no task above BATCH_TASK_MAX_CASES
    assert sweeps.batch_task_size(300, 2) == 150  # an equal share
    for cases, slots in ((100_000, 4), (100_000, 64), (7, 2), (1_000_000, 8)):
        size = sweeps.batch_task_size(cases, slots)
        tasks = math.ceil(cases / size)
        assert size <= sweeps.BATCH_TASK_MAX_CASES and (tasks % slots == 0 or tasks < slots), (cases, slots)
    plan = sweeps._plan_tasks(_grid(), True, 2)
    batched = [members for is_batch, members in plan if is_batch]
    assert sorted(i for m in batched for i in m) == list(range(36)) + [40, 41, 42]  # one scenario, one setting
    assert [len(m) for m in batched] == [20, 19]  # an equal share per worker (fewer than BATCH_TASK_MIN_CASES)
    assert batched[0][:3] == [0, 2, 4]  # dealt out in turn: each chunk a like mix of the grid
    assert sorted(m[0] for is_batch, m in plan if not is_batch) == [36, 37, 38, 39, 43]  # 4 auto-step cases: too
    # few to batch; Newmark: not the batched scheme


def test_batched_bisection_gives_the_scalar_critical_values(baseline):
    unilateral = baseline.with_overrides({"cushion.contact": "unilateral"})
    searches = [(baseline, "drop.height", 0.3, 0.9),  # hi expands
                (unilateral, "cushion.e", 7.2e7, 1e9),
                (baseline, "cushion.e", 1e6, 2e6)]  # no crossing within one expansion
    batched = design.critical_values_batch(searches, CHEAP_FEM, max_expansions=1)
    for found, (scn, key, lo, hi) in zip(batched, searches):
        scalar = studies.critical_value(scn, "fem", key, lo, hi, CHEAP_FEM, max_expansions=1)
        assert found.failure == scalar.failure and found.ok == scalar.ok
        if not scalar.ok:
            assert math.isnan(found.value)
            continue
        # the same bisection on peaks equal to round-off: the same brackets (here exactly), so within xtol
        assert abs(found.value - scalar.value) <= scalar.xtol * scalar.value
        assert found.bracket[1] - found.bracket[0] <= found.xtol * found.bracket[1]
        assert found.bracket_stress == pytest.approx(scalar.bracket_stress, rel=ROUND_OFF)
        assert found.settings == scalar.settings and found.contact == scalar.contact
    assert batched[0].value > 0.9  # found after the expansion


def test_a_refused_point_ends_only_its_own_search(baseline):
    bad = baseline.with_overrides({"beam.youngs_modulus": 5e7})
    found = design.critical_values_batch([(bad, "drop.height", 30.0, 60.0), (baseline, "drop.height", 0.6, 2.4)],
                                         CHEAP_FEM)
    assert not found[0].ok and "tip deflection" in found[0].failure
    assert found[1].ok and 1.2 < found[1].value < 1.5


def test_damage_map_is_batched_and_unchanged(baseline):
    heights, cushion_e = (0.4, 1.0, 1.6), (7.2e7, 3e8)
    maps = {batch: studies.damage_map(baseline, heights, cushion_e, engine="fem", settings=CHEAP_FEM, workers=1,
                                      batch=batch) for batch in (True, False)}
    for contact, stress in maps[False].stress.items():
        assert maps[True].stress[contact] == pytest.approx(stress, rel=ROUND_OFF, abs=0)
        assert (maps[True].after_rebound[contact] == maps[False].after_rebound[contact]).all()
    assert maps[True].failures == maps[False].failures == []


def test_batched_sweep_on_a_dask_cluster_equals_the_unbatched_one(unbatched):
    distributed = pytest.importorskip("dask.distributed", reason='dask is not installed: pip install "dask[distributed]"')
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None) as cluster:
        result = studies.run_sweep(_grid(), executor="dask", scheduler=cluster.scheduler_address, progress=False)
    assert result.slots == 2 and result.tasks < len(_grid()) - 2
    _assert_same_records(result.records, unbatched.records)
