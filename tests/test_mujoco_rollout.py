"""Batched ``mujoco-native`` drops through ``mujoco.rollout`` (``crossval.engines.mujoco.rollout``).

Tolerance: the rollout performs the single run's own ``mj_step`` sequence and evaluates each peak with the single
run's own sample arithmetic (``mj_setState`` + ``mj_forward`` at the recorded state, ``chain._channels``), so the
peaks are the same floating-point numbers (measured: identical, relative difference 0 on every channel); they are
asserted to ``1e-12`` relative (a thousand times below the engine's round-off agreement with ``mujoco``, 1e-10 in
``test_mujoco_models.py``, and far above nothing), the peak *times* exactly, and the results for 1 and 2 threads
and for different chunk sizes bit for bit.  Short windows (``drop.duration`` 6 ms: 601 samples, ~2000 steps) keep
the file fast; small ``chunk_steps`` put many chunk boundaries (and, for the lone unilateral member, consecutive
equal chunks, whose buffer is reused) inside them.
"""

from __future__ import annotations

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco", reason="the mujoco package is not installed: rollout tests skipped")
pytest.importorskip("mujoco.rollout", reason="this mujoco has no mujoco.rollout: rollout tests skipped")

from crossval import engines, scenario  # noqa: E402
from crossval.bench import rollout_bench  # noqa: E402
from crossval.engines.mujoco import rollout  # noqa: E402
from crossval.errors import CrossvalError, SettingsError, UnsupportedScenario  # noqa: E402

from conftest import cli  # noqa: E402

SAME_ARITHMETIC = 1e-12
WINDOW = {"drop.duration": 0.006}


@pytest.fixture(scope="module")
def members():
    base = scenario.load("hao_chen_2015").with_overrides(WINDOW)
    e = base.cushion.e
    return [base.with_overrides({"drop.height": h}) for h in (0.4, 0.6, 0.9)] + [
        base.with_overrides({"cushion.e": 0.5 * e, "drop.height": 0.7}),  # own models, same rollout call
        base.with_overrides({"cushion.e": 2.0 * e}),
        base.with_overrides({"cushion.contact": "unilateral", "drop.height": 0.5}),  # other sizes: its own call
    ]


@pytest.fixture(scope="module")
def singles(members):
    engine = engines.get("mujoco-native")
    runs = [engine.run(s) for s in members]
    value = np.array([[r.peak(c).value for c in rollout.CHANNELS] for r in runs])
    when = np.array([[r.peak(c).time for c in rollout.CHANNELS] for r in runs])
    return value, when


@pytest.fixture(scope="module")
def batched(members):
    return {n: rollout.rollout_peaks(members, nthread=n, chunk_steps=300) for n in (1, 2)}


def test_peaks_equal_single_runs(batched, singles):
    value, when = singles
    for out in batched.values():
        assert out["error"] == [""] * len(value)
        assert out["method"] == ["rollout"] * len(value)  # the screen held: candidates only
        assert out["channels"] == list(rollout.CHANNELS)
        np.testing.assert_allclose(out["value"], value, rtol=SAME_ARITHMETIC, atol=0)
        np.testing.assert_array_equal(out["time"], when)


def test_thread_counts_and_chunks_agree_bit_for_bit(batched, members):
    np.testing.assert_array_equal(batched[1]["value"], batched[2]["value"])
    np.testing.assert_array_equal(batched[1]["time"], batched[2]["time"])
    whole = rollout.rollout_peaks(members[:2], nthread=2)  # default chunk: the window in one call
    np.testing.assert_array_equal(whole["value"], batched[1]["value"][:2])
    np.testing.assert_array_equal(whole["time"], batched[1]["time"][:2])


def test_channel_subset_and_step(members, batched):
    out = rollout.rollout_peaks(members[:1], channels=["root_stress", "tip_rel_acc"], chunk_steps=1000)
    np.testing.assert_array_equal(out["value"][0], batched[1]["value"][0, [4, 3]])
    step = engines.get("mujoco-native").run(members[0]).settings["dt_used"]
    assert out["dt_used"][0] == step


def test_prescribed_pulse_runs_singly():
    pulse = scenario.load("hao_chen_2015").with_overrides(
        {**WINDOW, "excitation.kind": "half-sine", "excitation.peak": 500.0, "excitation.duration": 0.003})
    out = rollout.rollout_peaks([pulse])
    assert out["method"] == ["single"] and out["error"] == [""]
    single = engines.get("mujoco-native").run(pulse)
    np.testing.assert_array_equal(out["value"][0], [single.peak(c).value for c in rollout.CHANNELS])


def test_divergence_fails_that_member_only():
    # past the engine's checks (rollout_peaks refuses this drop up front): a 5 km drop blows the step up
    base = scenario.load("hao_chen_2015").with_overrides({"drop.duration": 0.02})
    built = rollout._build(base, engines.get("mujoco-native").resolve_settings(base))
    members = [(base, built), (base.with_overrides({"drop.height": 5000.0}), built)]
    with mujoco.rollout.Rollout(nthread=2) as pool:
        out = rollout._roll_block(pool, [mujoco.MjData(built.model) for _ in range(2)], members,
                                  list(rollout.CHANNELS), mujoco.MjData(built.model), rollout.CHUNK_STEPS)
    assert not isinstance(out[0], str) and out[0][2] == "rollout"
    assert isinstance(out[1], str) and "diverged after t = " in out[1] and "\n" not in out[1]


def test_bad_input_is_one_line():
    base = scenario.load("hao_chen_2015").with_overrides(WINDOW)
    for bad in (0, -1, 1.5, "2", True):
        with pytest.raises(SettingsError, match="nthread"):
            rollout.rollout_peaks([base], nthread=bad)
    with pytest.raises(SettingsError, match="chunk_steps"):
        rollout.rollout_peaks([base], chunk_steps=0)
    with pytest.raises(SettingsError, match="unknown channel"):
        rollout.rollout_peaks([base], channels=["tip_disp"])
    with pytest.raises(SettingsError, match="unknown setting"):
        rollout.rollout_peaks([base], settings={"callback": "c"})  # mujoco's setting, not mujoco-native's
    with pytest.raises(UnsupportedScenario):
        rollout.rollout_peaks([scenario.load("damped_drop").with_overrides(WINDOW)])  # viscous cushion
    with pytest.raises(CrossvalError, match="not a Scenario"):
        rollout.rollout_peaks(["hao_chen_2015"])
    with pytest.raises(CrossvalError, match="members and repeats"):
        rollout_bench(members=0)
    empty = rollout.rollout_peaks([])
    assert empty["value"].shape == (0, len(rollout.CHANNELS)) and empty["error"] == []


def test_cli_refuses_bad_rollout_members_in_one_line():
    proc = cli("bench", "--rollout", "--rollout-members", "0")
    assert proc.returncode == 2 and "--rollout: members and repeats must be >= 1" in proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
