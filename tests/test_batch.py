"""The batched fem reference: the same drops as one solve_fem after another, to round-off."""

import numpy as np
import pytest

from crossval import engines, scenario
from crossval.engines import fem_batch
from crossval.engines.fem import auto_time_step
from crossval.reference import fem, modes
from crossval.studies import batch
from crossval.studies.sweeps import SweepCase, run_case

N_ELEMENTS, DT = 8, 4e-5

#: varied members: drop height, cushion k0/e/contact, main-body mass, coupling, gravity, window
VARIED = [
    {},
    {"cushion.contact": "unilateral"},
    {"coupling": "one-way"},
    {"drop.gravity_during_impact": True, "drop.height": 1.0},
    {"cushion.e": 1e9, "drop.height": 1.3},
    {"main_body.mass": 7.0, "cushion.k0": 2e4},
    {"cushion.contact": "unilateral", "cushion.e": 5e8, "coupling": "one-way"},
    {"drop.duration": 0.03, "main_body.mass": 12.0, "drop.gravity_during_impact": True},
    {"cushion.contact": "unilateral", "drop.height": 2.0, "cushion.e": 1e9, "beam.tip_mass": 0.04},
]


def _worst(batched: dict, single: dict) -> dict:
    """max |batched - single| / max |single| per channel."""
    assert np.array_equal(batched["time"], single["time"])
    return {c: float(np.max(np.abs(batched[c] - single[c])) / np.max(np.abs(single[c]))) for c in fem.BATCH_CHANNELS}


def test_heterogeneous_members_match_single_runs(baseline):
    """Every member its own system or step (the elementwise path): every channel within 1e-12 of solve_fem."""
    scenarios = [baseline.with_overrides(o) for o in VARIED]
    steps = [DT * (1 + 0.1 * i) for i in range(len(scenarios))]
    out = fem.solve_fem_batch(scenarios, N_ELEMENTS, steps)
    peaks = fem.fem_batch_peaks(scenarios, N_ELEMENTS, steps)
    for i, (scn, dt) in enumerate(zip(scenarios, steps)):
        single = fem.solve_fem(scn, N_ELEMENTS, dt)
        assert out[i]["error"] == "" and peaks["error"][i] == ""
        worst = _worst(out[i], single)
        assert max(worst.values()) < 1e-12, (VARIED[i], worst)
        for c, name in enumerate(fem.BATCH_CHANNELS):
            k = int(np.argmax(np.abs(single[name])))
            assert peaks["value"][i, c] == pytest.approx(single[name][k], rel=1e-12, abs=0)
            assert peaks["time"][i, c] == single["time"][k]
        out_of_contact = np.flatnonzero(single["main_disp"][1:] <= 0)
        assert peaks["rebound_time"][i] == (single["time"][out_of_contact[0] + 1] if out_of_contact.size else np.inf)


def test_shared_system_members_match_single_runs(baseline):
    """Members sharing beam, mass, coupling and step (the chunked path, >= BATCH_MIN_CHUNKED of them, a partial last
    chunk): drop height, cushion, contact law and gravity differ; every channel within 1e-12 of solve_fem."""
    rng = np.random.default_rng(3)
    count = fem.BATCH_MIN_CHUNKED + 8
    overrides = [{"drop.height": float(rng.uniform(0.3, 2.0)), "cushion.e": float(rng.uniform(2e7, 1e9)),
                  "cushion.k0": float(rng.uniform(5e3, 2e4)),
                  "cushion.contact": ("bilateral", "unilateral")[i % 2],
                  "drop.gravity_during_impact": bool(i % 3 == 0)} for i in range(count)]
    scenarios = [baseline.with_overrides(o) for o in overrides]
    out = fem.solve_fem_batch(scenarios, N_ELEMENTS, DT)
    peaks = fem.fem_batch_peaks(scenarios, N_ELEMENTS, DT, channels=["root_stress"])
    assert peaks["channels"] == ["root_stress"]
    for i in range(0, count, 5):
        single = fem.solve_fem(scenarios[i], N_ELEMENTS, DT)
        worst = _worst(out[i], single)
        assert max(worst.values()) < 1e-12, (overrides[i], worst)
        k = int(np.argmax(np.abs(single["root_stress"])))
        assert peaks["value"][i, 0] == pytest.approx(single["root_stress"][k], rel=1e-12, abs=0)


def test_no_tip_mass_tip_acceleration_is_as_accurate_as_the_single_run(baseline):
    """Without a tip mass the tip acceleration is carried by the stiff modes, where the recursion's own round-off
    is ~1e-12 of the peak (measured against an 80-bit run: single 1.3e-12, batched 1.0e-12): both runs are that far
    apart; the other channels agree within 1e-12."""
    scn = baseline.with_overrides({"beam.tip_mass": 0.0, "drop.height": 0.3})
    out = fem.solve_fem_batch([scn, baseline], N_ELEMENTS, [1.7 * DT, DT])[0]
    worst = _worst(out, fem.solve_fem(scn, N_ELEMENTS, 1.7 * DT))
    assert worst.pop("tip_rel_acc") < 5e-12
    assert max(worst.values()) < 1e-12


def test_members_the_scheme_does_not_cover_run_alone(baseline):
    """A damped beam is run by solve_fem itself (bit for bit) inside a batch of others."""
    damped = baseline.with_overrides({"beam.damping_ratio": 0.02})
    assert fem.batch_supported(damped) and not fem.batch_supported(baseline)
    out = fem.solve_fem_batch([baseline, damped], N_ELEMENTS, DT)
    single = fem.solve_fem(damped, N_ELEMENTS, DT)
    assert all(np.array_equal(out[1][c], single[c]) for c in fem.BATCH_CHANNELS)


def test_ladder_steps_are_at_least_as_fine_as_the_automatic_step(baseline):
    scenarios = [baseline.with_overrides(o) for o in ({}, {"beam.tip_mass": 0.0}, {"drop.height": 2.0},
                                                       {"cushion.e": 1e9})]
    auto = np.array([auto_time_step(s) for s in scenarios])
    ladder = fem_batch.batch_time_steps(scenarios)
    counts = baseline.drop.duration / ladder
    assert np.all(ladder <= auto) and np.all(ladder > auto * (1 - 64 / counts))
    assert np.allclose(counts, np.round(counts / fem_batch.STEP_QUANTUM) * fem_batch.STEP_QUANTUM, rtol=0, atol=1e-6)
    assert np.array_equal(fem_batch.batch_time_steps(scenarios, quantum=None), auto)
    f1 = modes.first_bending_frequency_batch([s.beam for s in scenarios])
    assert np.allclose(f1, [modes.analytic_frequencies(s.beam, 1)[0] for s in scenarios], rtol=1e-13, atol=0)
    f_main = modes.main_body_frequency_batch(scenarios)
    assert np.allclose(f_main, [modes.main_body_frequencies(s)["exact_hz"] for s in scenarios], rtol=1e-13, atol=0)


def test_sweep_cases_in_batches_match_run_case():
    settings = {"n_elements": N_ELEMENTS, "dt": DT}
    cases = [SweepCase("hao_chen_2015", {"drop.height": h, "cushion.contact": c}, "fem", settings)
             for h in (0.4, 0.9) for c in ("bilateral", "unilateral")]
    records = batch.run_cases_batch(cases)
    for case, record in zip(cases, records):
        reference = run_case(case)
        assert record["case_id"] == case.case_id and not record["error"]
        assert record["rebound_s"] == reference["rebound_s"]  # y1 back at 0 (bilateral: the cushion in tension)
        for channel, (value, when) in reference["peaks"].items():
            assert record["peaks"][channel][0] == pytest.approx(value, rel=1e-12, abs=0)
            assert record["peaks"][channel][1] == when
    out = engines.get("fem").run_batch([scenario.load("hao_chen_2015", {"drop.height": 0.4})], settings,
                                       ("root_stress",))
    assert abs(out["value"][0, 0]) == pytest.approx(abs(records[0]["peaks"]["root_stress"][0]), rel=1e-12, abs=0)
