"""Issue 12: the engines' tolerances and automatic steps follow the scenario's scales.

``crossval.studies.scales`` rescales the paper's drop two decades each way in stiffness, length and mass (exact
similarity: every dimensionless group is the paper's) plus the issue's beam alone 100x stiffer, and judges every
engine at its defaults against the reference of its kinematics. The fast tests check the cases themselves, that the
scale-following rules leave every shipped drop at its measured numbers (bit for bit: the stored baselines and the
TOLERANCES' evidence stay valid), and one extreme case each for fem, fem-nl, mujoco and exudyn (< 30 s together);
the slow one runs the whole study.
"""

import json
import math

import pytest

from crossval import engines, scenario
from crossval.engines import scaling
from crossval.studies import scales
from crossval.validity import envelope_quantities

from conftest import cli

BASE = scenario.load(scales.BASE_SCENARIO)
DROPS = [n for n in scenario.shipped_scenarios() if not scenario.load(n).excitation.prescribed]


def _available(*names):
    for name in names:
        ok, reason = engines.get(name).availability()
        if not ok:
            pytest.skip(f"{name} unavailable: {reason}")


@pytest.mark.parametrize("case", [c for c in scales.CASES if c.similar], ids=lambda c: c.label)
def test_similar_cases_are_the_papers_drop_in_other_units(case):
    """Every dimensionless group of a similar case is the paper's; its windows and drop heights follow tau and v0."""
    scn = case.scenario(BASE)
    for key, value in envelope_quantities(scn).items():
        assert value == pytest.approx(envelope_quantities(BASE)[key], rel=1e-9), key
    assert scn.drop.duration == pytest.approx(BASE.drop.duration * case.time, rel=1e-12)
    assert scn.drop.impact_velocity == pytest.approx(BASE.drop.impact_velocity * case.length / case.time, rel=1e-12)
    # the main body's frequency and compression scale as 1 / tau and lambda: the cushion's e A^2 / k0 is the paper's
    assert scaling.main_period(scn) == pytest.approx(scaling.main_period(BASE) * case.time, rel=1e-9)
    assert scaling.first_period(scn) == pytest.approx(scaling.first_period(BASE) * case.time, rel=1e-9)


def test_cases_span_two_decades_each_way():
    spans = {}
    for c in scales.CASES:
        spans.setdefault(c.family, set()).add(c.factor)
    for family in ("stiffness", "length", "mass"):
        assert {0.01, 100.0} <= spans[family], family
    assert scales.case("beam E x100").scenario(BASE).beam.youngs_modulus == 2e13  # the issue's own case


@pytest.mark.parametrize("name", DROPS)
def test_scale_following_rules_keep_every_shipped_drop_at_its_measured_numbers(name):
    """Inside the shipped drops' spans each rule returns the measured number exactly, so no stored baseline and no
    measured tolerance moves: the Exudyn step, Newton tolerance scale, the MuJoCo sampling, the ifdm time unit."""
    from crossval.engines.exudyn.common import MEASURED_STEP, auto_step
    from crossval.engines.base import MEASURED_SAMPLE_PERIOD, sample_period

    scn = scenario.load(name)
    low, high = scaling.FIRST_PERIOD_SPAN
    assert low <= scaling.first_period(scn) <= high
    low, high = scaling.MAIN_PERIOD_SPAN
    assert low <= scaling.main_period(scn) <= high
    low, high = scaling.PHASE_ERROR_SPAN
    assert low <= scaling.phase_error(MEASURED_STEP, scn) <= high
    assert auto_step(scn) == MEASURED_STEP
    assert sample_period(scn, {"sample_period": "auto"}) == MEASURED_SAMPLE_PERIOD
    assert scaling.time_unit(scn) == 1.0


def test_the_spans_are_the_shipped_drops_own():
    """Each span is the shipped drops' extremes, widened by 2 % at most (the rounding margin its comment states):
    the constants record where the defaults were measured, and cannot be wider than what was measured."""
    from crossval.engines.exudyn.common import MEASURED_STEP

    drops = [scenario.load(name) for name in DROPS]
    measured = {"FIRST_PERIOD_SPAN": [scaling.first_period(s) for s in drops],
                "MAIN_PERIOD_SPAN": [scaling.main_period(s) for s in drops],
                "PHASE_ERROR_SPAN": [scaling.phase_error(MEASURED_STEP, s) for s in drops]}
    for name, values in measured.items():
        low, high = getattr(scaling, name)
        assert min(values) / 1.02 <= low <= min(values) and max(values) <= high <= 1.02 * max(values), \
            (name, (low, high), (min(values), max(values)))


def test_rules_follow_the_scale_outside_the_shipped_span():
    """On a similar case the automatic steps scale with tau (within the span's edge factor)."""
    from crossval.engines.exudyn.common import auto_step
    from crossval.engines.ifdm import ifdm_time_step
    from crossval.engines.base import sample_period

    for label in ("length x0.01", "length x100"):
        c = scales.case(label)
        scn = c.scenario(BASE)
        for rule, paper in ((auto_step, 5e-6), (ifdm_time_step, 5e-6),
                            (lambda s: sample_period(s, {"sample_period": "auto"}), 1e-5)):
            ratio = rule(scn) / (paper * c.time)
            assert 0.1 < ratio < 2.0, (label, rule, ratio)


def _row(engine, label):
    study = scales.scale_study([engine], [scales.case(label)])
    (row,) = study.rows
    return row


@pytest.mark.parametrize("engine, label", [
    ("fem", "length x0.01"),
    ("fem-nl", "stiffness x100"),  # its defaults against its converged settings (twice the mesh, half the step)
    ("mujoco", "mass x0.01"),
    ("exudyn", "length x0.01"),  # was refused: 5e-6 s does not resolve the 51 us first period
])
def test_one_extreme_case_each_passes_at_the_defaults(engine, label):
    _available(engine)
    row = _row(engine, label)
    assert row.verdict == "pass", (row.reason, row.errors)
    assert set(row.errors) == {"tip_rel_disp", "tip_rel_acc", "root_stress"}
    # judged against the reference of its kinematics (a reference: against its own converged settings), within
    # the accuracy it claims itself: Engine.tolerance (its TOLERANCES) or, for a reference, REFERENCE_TOLERANCE.
    # The peak error is |deviation| / |peak| and the claim's band rel |peak| + abs_frac range(ref) with
    # range <= 2 |peak|, so a held claim means error <= rel + 2 abs_frac
    eng = engines.get(engine)
    if eng.CAPABILITIES.reference:
        assert row.reference == f"{engine} converged"
        claims = {c: (scales.REFERENCE_TOLERANCE, 0.0) for c in row.errors}
    else:
        assert row.reference == engines.reference_for(engine)
        claims = {c: (eng.tolerance(c).rel, eng.tolerance(c).abs_frac) for c in row.errors}
    for channel, error in row.errors.items():
        rel, abs_frac = claims[channel]
        assert row.tolerances[channel] == rel, channel
        assert math.isfinite(error) and 0 <= error <= rel + 2 * abs_frac, (channel, error, rel, abs_frac)
    # the wall time is recorded (nan when it is not), not bounded: a speed limit on a shared machine fails on load,
    # not on a defect; speed is checked by `python -m crossval bench`, not by the tests
    assert math.isfinite(row.wall_time_s) and row.wall_time_s > 0


def test_mujoco_refuses_a_beam_below_its_mass_floor_in_one_line():
    """The 1 mm replica's links weigh 2e-9 kg with inertias ~1e-18 kg m^2, below MuJoCo's absolute mjMINVAL: a
    one-line refusal naming the setting and the way out, not a compiler error."""
    _available("mujoco")
    row = _row("mujoco", "length x0.01")
    assert row.verdict == "refused" and row.acceptable
    assert "mujoco.links" in row.reason and "mjMINVAL" in row.reason and "mujoco-flex" in row.reason
    assert "\n" not in row.reason


def test_scales_cli_prints_the_table_and_refuses_bad_input():
    proc = cli("scales", "--engines", "fem", "--cases", "length", "--json")
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert [r["case"] for r in data["rows"]] == ["length x0.01", "length x100"]
    assert all(r["verdict"] == "pass" and r["worst_error"] < 1e-4 for r in data["rows"])
    for bad in (("--engines", "femm"), ("--cases", "size")):
        proc = cli("scales", *bad)
        assert proc.returncode == 2 and proc.stderr.startswith("error: ") and proc.stderr.count("\n") == 1
        assert "Traceback" not in proc.stderr


@pytest.mark.slow
def test_every_engine_passes_every_scale_or_refuses_in_one_line():
    """The whole study (~3-4 min on 2 cores): on every similar case each engine passes at its defaults or refuses in
    one line; on the issue's beam alone 100x stiffer (not similar: 137x the main body's frequency, outside every
    engine's validated envelope) each engine runs (the issue's Newton failure is gone) and passes, or fails flagged
    outside its validated envelope."""
    study = scales.scale_study()
    bad = [f"{r.engine} on {r.case}: {r.verdict} {r.reason}" for r in study.rows
           if not (r.acceptable if scales.case(r.case).similar else r.explained)]
    assert not bad, "\n".join(bad)
    assert study.acceptable
    issue = [r for r in study.rows if r.case == "beam E x100"]
    assert issue and all(r.verdict in ("pass", "fail") for r in issue), [(r.engine, r.reason) for r in issue]
    assert all(not math.isnan(r.wall_time_s) for r in study.rows)
