"""Studies beyond the paper: convergence order, recommendations, critical values, sweeps, the physical drop."""

import json
import math
import sys

import numpy as np
import pytest

from crossval import studies
from crossval.errors import CrossvalError
from crossval.result import COMPARED
from crossval.studies import LadderPoint, SweepCase

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: a cheap fem (about 10 ms per drop) for sweeps and bisections; its peaks are within 0.2 % of converged
CHEAP_FEM = {"n_elements": 4, "dt": 4e-5}


@pytest.fixture(scope="module")
def reference(baseline):
    return studies.reference_solution(baseline)


# ------------------------------------------------------------------------------------------------ convergence

def test_fem_dt_ladder_converges_at_second_order(baseline, reference):
    ladder = [{"n_elements": 12, "dt": dt} for dt in (1.6e-4, 8e-5, 4e-5, 2e-5)]
    study = studies.convergence_study(baseline, "fem", ladder, reference)
    orders = {o.channel: o.order for o in study.orders if o.setting == "dt" and o.held == {"n_elements": 12}}
    # the modal integrator's first-order hold of the cushion force is second order in dt
    for channel in ("tip_rel_disp", "root_stress"):
        assert 1.8 < orders[channel] < 2.6, (channel, orders)
    assert orders["tip_rel_acc"] > 1.8, orders
    assert study.default is not None and study.default.max_error < 1e-3  # defaults converged (fem's accuracy class: 0.1 %)
    assert all(p.ok and p.wall_time_s > 0 and 0 <= p.max_iso_shortfall < 0.01 for p in study.points)


def _point(errors, wall, failure="", **settings):
    return LadderPoint(settings=settings, errors=dict(zip(COMPARED, errors)), wall_time_s=wall, failure=failure)


def test_recommendation_is_the_cheapest_meeting_the_threshold_on_all_three_peaks():
    table = [
        _point((0.002, 0.009, 0.001), 0.01, n=1),  # meets 1 % only
        _point((0.0005, 0.02, 0.0001), 0.005, n=2),  # cheapest, but tip_rel_acc misses 1 %
        _point((0.0002, 0.0009, 0.0001), 0.05, n=3),  # meets 0.1 %
        _point((0.0001, 0.0002, 0.0001), 0.20, n=4),  # meets 0.1 %, dearer
        _point((0.0, 0.0, 0.0), 0.001, "settings refused", n=5),  # failed: never recommended
    ]
    best = studies.recommend(table)
    assert best[0.01].settings == {"n": 1}
    assert best[0.001].settings == {"n": 3}
    assert studies.recommend(table, thresholds=(1e-5,)) == {1e-5: None}
    assert [p.settings["n"] for p in studies.pareto_front(table, lambda p: p.max_error)] == [2, 1, 3, 4]


def test_observed_orders_hold_the_other_settings_and_invert_counts():
    # error = C h^2 with h = 1/n for the count and h = dt for the step, two series sharing one point
    points = [_point([(1 / n) ** 2] * 3, 1.0, n_elements=n, dt=1e-5) for n in (2, 4, 8)]
    points += [_point([(dt / 1e-5) ** 1 * 0.25] * 3, 1.0, n_elements=2, dt=dt) for dt in (2e-5, 4e-5)]
    orders = studies.observed_orders(points, "fem")
    by_setting = {(o.setting, json.dumps(o.held)): o.order for o in orders if o.channel == "root_stress"}
    assert by_setting[("n_elements", '{"dt": 1e-05}')] == pytest.approx(2.0)
    assert by_setting[("dt", '{"n_elements": 2}')] == pytest.approx(1.0)
    assert len(by_setting) == 2  # no fit mixes a series with another one's held value


def test_every_registered_engine_has_a_ladder_it_understands():
    from crossval import engines

    for name in engines.names():
        engine = engines.get(name)
        if not engine.availability()[0]:
            continue
        for kind in ("quick", "full"):
            label, rungs = studies.ladder_for(name, kind)
            assert rungs and "generic" not in label, (name, kind)
            for rung in rungs:
                assert set(rung) <= set(engine.DEFAULTS), (name, rung)


# ------------------------------------------------------------------------------------------------ critical values

def test_critical_height_by_bisection_meets_the_allowable_within_tolerance(baseline):
    cv = studies.critical_value(baseline, "fem", "drop.height", 0.3, 0.9, settings=CHEAP_FEM)  # hi must expand
    assert cv.ok, cv.failure
    allowable = baseline.beam.allowable_stress
    lo, hi = cv.bracket
    assert lo < cv.value < hi and hi - lo <= cv.xtol * hi
    stress = lambda h: studies.peak_root_stress(baseline.with_overrides({"drop.height": h}), "fem", CHEAP_FEM)
    # the bracket holds the sign change, checked by direct runs
    assert stress(lo) < allowable <= stress(hi)
    # the stated tolerance: the stress at the value is within xtol / 2 of the allowable
    assert stress(cv.value) == pytest.approx(allowable, rel=studies.BISECTION_XTOL / 2)
    assert 1.2 < cv.value < 1.5  # sigma ~ H^0.8 from 80.4 MPa at 0.6 m


def test_critical_value_without_a_crossing_says_so(baseline):
    cv = studies.critical_value(baseline, "fem", "cushion.e", 1e6, 2e6, settings=CHEAP_FEM, max_expansions=1)
    assert not cv.ok and math.isnan(cv.value) and "no crossing" in cv.failure


# ------------------------------------------------------------------------------------------------ sweeps

def _cases():
    grid = [SweepCase("hao_chen_2015", {"drop.height": h, "cushion.e": e}, "fem", CHEAP_FEM)
            for h in (0.4, 0.8) for e in (7.2e7, 5e8)]
    refused = SweepCase("hao_chen_2015", {"drop.height": 0.5}, "fem", {"n_elements": 5000})  # over MAX_NODES
    bad_key = SweepCase("hao_chen_2015", {"drop.hieght": 0.5}, "fem", CHEAP_FEM)
    return grid[:2] + [refused] + grid[2:] + [bad_key]


def _numbers(result):
    return [(r["case_id"], r["peaks"], r["error"], r["rebound_s"]) for r in result.records]


@pytest.fixture(scope="module")
def local_sweeps():
    return {workers: studies.run_sweep(_cases(), workers=workers, progress=False) for workers in (1, 2)}


def test_sweep_results_are_identical_with_one_and_two_workers(local_sweeps):
    one, two = local_sweeps[1], local_sweeps[2]
    assert _numbers(one) == _numbers(two)  # same numbers, same order: exact equality
    assert [r["case_id"] for r in one.records] == [c.case_id for c in _cases()]


def test_failed_cases_are_recorded_and_the_sweep_goes_on(local_sweeps):
    result = local_sweeps[2]
    errors = [r["error"] for r in result.records]
    assert "SettingsError" in errors[2] and "n_elements" in errors[2]
    assert "unknown key 'drop.hieght'" in errors[5]
    assert all(not e for i, e in enumerate(errors) if i not in (2, 5))
    peaks = np.abs(result.peaks("root_stress"))
    assert np.isnan(peaks[2]) and np.all(np.isfinite(np.delete(peaks, [2, 5])))
    assert peaks[0] < peaks[1] and peaks[3] < peaks[4]  # stress rises with the height


def test_sweep_on_a_dask_local_cluster_is_identical(local_sweeps):
    distributed = pytest.importorskip("dask.distributed", reason='dask is not installed: pip install "dask[distributed]"')
    with distributed.LocalCluster(n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None) as cluster:
        result = studies.run_sweep(_cases(), executor="dask", scheduler=cluster.scheduler_address, progress=False)
    assert _numbers(result) == _numbers(local_sweeps[1])


def test_missing_dask_is_a_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "dask.distributed", None)  # makes the import fail
    with pytest.raises(CrossvalError, match=r'pip install "dask\[distributed\]"'):
        studies.run_sweep(_cases()[:1], executor="dask", scheduler="tcp://127.0.0.1:1", progress=False)


def test_case_ids_are_deterministic_and_distinct():
    cases = _cases()
    assert len({c.case_id for c in cases}) == len(cases)
    same = SweepCase("hao_chen_2015", {"cushion.e": 7.2e7, "drop.height": 0.4}, "fem", dict(CHEAP_FEM))
    assert same.case_id == cases[0].case_id  # key order does not matter


# ------------------------------------------------------------------------------------------------ physical drop

def test_physical_drop_flies_and_lands_again():
    from crossval import scenario

    physical = scenario.load("physical_drop")
    study = studies.physical_drop_study(physical)
    flying, paper = study.variants["physical"], study.variants["paper"]
    assert flying.zero_up_s[0] == pytest.approx(31.9e-3, abs=0.3e-3)
    # an undamped rebound leaves at ~v0 and flies 2 v0 / g (the beam keeps a little of the energy)
    flight = flying.touch_downs_s[0] - flying.zero_up_s[0]
    assert flight == pytest.approx(2 * physical.drop.impact_velocity / physical.drop.gravity, rel=0.01)
    assert len(flying.zero_up_s) == 2 and flying.peaks_second  # the second impact ends inside the window
    assert not paper.touch_downs_s and math.isnan(paper.departure_s["main_disp"])
    # the contact law alone changes nothing before the rebound; gravity changes the first impact
    assert study.variants["unilateral only"].departure_s["main_disp"] > 31.9e-3
    assert abs(flying.peaks_first["root_stress"]) > abs(study.variants["unilateral only"].peaks_first["root_stress"])


# ------------------------------------------------------------------------------------------------ page and CLI

def test_studies_page_and_figures(tmp_path, baseline, reference):
    from crossval import scenario
    from crossval.pipeline import RunSet

    convergence = {"fem": studies.convergence_study(baseline, "fem", [{"n_elements": 4, "dt": 8e-5}], reference)}
    critical = [studies.critical_value(baseline, "fem", "drop.height", 0.6, 2.4, settings=CHEAP_FEM)]
    dmap = studies.damage_map(baseline, (0.4, 1.6), (7.2e7, 5e8), convergence, workers=2)
    assert dmap.engine == "fem" and "fastest" in dmap.reason and max(dmap.check["errors"].values()) < 0.01
    assert set(dmap.stress) == {"bilateral", "unilateral"} and dmap.stress["bilateral"].shape == (2, 2)
    short = scenario.load("physical_drop").with_overrides({"drop.duration": 0.1})
    physical = studies.physical_drop_study(short, settings=CHEAP_FEM)
    runset = RunSet(runs={}, engines={}, studies={"convergence": convergence, "critical": critical,
                                                  "damage_map": dmap, "physical_drop": physical})
    from crossval.report.studies_page import write_studies_page

    written = write_studies_page(runset, tmp_path, tmp_path / "figures")
    page = (tmp_path / "studies.md").read_text()
    for section in ("Accuracy vs cost", "Critical drop height", "Damage-boundary map", "Physical drop"):
        assert section in page
    assert "crossval 0.1.0" in page and "n_elements=4" in page  # provenance: version and settings
    pngs = [p for p in written if p.suffix == ".png"]
    assert len(pngs) == 3 and all(p.read_bytes()[:8] == PNG_SIGNATURE for p in pngs)
    assert not list(tmp_path.rglob("*.tmp"))


def test_converge_cli_prints_the_table(tmp_path, baseline, capsys):
    from crossval.cli import main

    code = main(["converge", "hao_chen_2015", "--engine", "fem", "--reports", str(tmp_path), "--quick"])
    out = capsys.readouterr().out
    assert code == 0
    assert "order in dt" in out and "cheapest for <= 1 %" in out and "default" in out
    assert (tmp_path / "converge_hao_chen_2015_fem.md").is_file()


@pytest.mark.slow
def test_sweep_benchmark_scales_with_workers(capsys):
    rates = studies.sweep_benchmark(200)
    assert rates[2] / rates[1] > 1.3, rates
    assert "scaling ratio" in capsys.readouterr().out


def test_sweep_command_runs_a_grid_and_writes_csv(tmp_path):
    from conftest import cli

    assert studies.parse_grid(["drop.height=0.5:1.5:3", "cushion.contact=bilateral,unilateral"])[1] == {
        "drop.height": 0.5, "cushion.contact": "unilateral"}
    csv = tmp_path / "sweep.csv"
    proc = cli("sweep", "hao_chen_2015", "--grid", "drop.height=0.5,1.0", "--workers", "1", "--no-progress",
               "--csv", str(csv), *[f"--opt={k}={v}" for k, v in CHEAP_FEM.items()])
    assert proc.returncode == 0 and "2 cases" in proc.stdout, proc.stderr
    assert len(csv.read_text().splitlines()) == 3
    assert len(studies.plan_sweep("hao_chen_2015", "fem", ["drop.height=0.5:1.5:3"], settings=CHEAP_FEM)) == 3
    with pytest.raises(CrossvalError, match="--grid"):
        studies.parse_grid(["drop.height"])


def test_envelope_picks_hold_on_every_scenario_of_the_set(capsys):
    """The worst case over the set decides: the recommended setting meets its class on each scenario, and the
    pick is deterministic (cost = steps x unknowns, not wall time): two studies pick the same."""
    from crossval.studies.envelope import QUICK_ENVELOPE, envelope_study

    first, second = (envelope_study("fem", [{"n_elements": 4, "dt": 8e-5}, {"n_elements": 8, "dt": 4e-5}],
                                    QUICK_ENVELOPE) for _ in range(2))
    for threshold, pick in first.recommendations.items():
        assert pick is not None and all(error <= threshold for error in pick.errors.values())
        assert second.recommendations[threshold].settings == pick.settings
    assert len(first.scenarios) == len(QUICK_ENVELOPE)
