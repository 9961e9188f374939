"""Stored regression baselines: every shipped scenario on every available engine at its defaults matches its
stored histories (OpenFAST's rule, tolerances from the noise floor measured across BLAS kernels, thread counts
and numpy's SIMD dispatch, crossval/baseline.py); the check fails, naming the channel, on a 0.01 % change of a
stored channel or on a changed engine default.  The longest drops (``conftest.LONG_DROPS``) run with ``-m slow``
and in CI."""

import json
import shutil

import numpy as np
import pytest

from crossval import baseline, engines, scenario

from conftest import MATRIX, default_run, matrix_case

PAIRS = [matrix_case(s, e) for s in scenario.shipped_scenarios() for e in engines.names()]


@pytest.mark.parametrize("scenario_name, engine_name", PAIRS)
@MATRIX
def test_fresh_run_matches_its_stored_baseline(scenario_name, engine_name):
    ok, reason = engines.get(engine_name).availability()
    if not ok:
        pytest.skip(f"{engine_name} unavailable: {reason}")
    if not baseline.baseline_dir().is_dir():
        pytest.skip("no tests/baselines here (the installed package has none)")
    supported, why = engines.get(engine_name).supports(scenario.load(scenario_name))
    if not supported:  # declared: nothing is run to learn it
        pytest.skip(f"not supported: {why}")
    result = default_run(engine_name, scenario_name)
    drift = baseline.check(result)
    assert not drift.missing, f"{engine_name} on {scenario_name}: no stored baseline; run crossval baseline update"
    assert drift.passed, "\n".join(drift.lines())


@pytest.fixture()
def stored(tmp_path):
    """A private copy of one stored pair (fem on the baseline) to tamper with."""
    if baseline.read("fem", "hao_chen_2015") is None:
        pytest.skip("no stored baseline for fem")
    (tmp_path / "fem").mkdir()
    for suffix in (".npz", ".json"):
        shutil.copy(baseline.baseline_dir() / "fem" / f"hao_chen_2015{suffix}", tmp_path / "fem")
    shutil.copy(baseline.noise_path(), tmp_path / "noise.json")
    return tmp_path


def test_a_changed_stored_channel_fails_naming_it(stored):
    result = engines.get("fem").run(scenario.load("hao_chen_2015"))
    assert baseline.check(result, stored).passed
    path = stored / "fem" / "hao_chen_2015.npz"
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["tip_rel_acc"] = arrays["tip_rel_acc"] * (1 + baseline.SHARPNESS)  # 0.01 %
    np.savez_compressed(path, **arrays)
    drift = baseline.check(result, stored)
    assert not drift.passed and not drift.channels["tip_rel_acc"].passed
    assert [c for c, d in drift.channels.items() if not d.passed] == ["tip_rel_acc"]
    assert "DRIFT hao_chen_2015 fem tip_rel_acc" in drift.lines()[0]


@pytest.mark.parametrize("engine_name", engines.names())
def test_every_tolerance_is_sharp_enough_to_catch_a_hundredth_of_a_percent(engine_name):
    """(2 abs_frac + rel) < SHARPNESS: a channel scaled by 1 + SHARPNESS leaves the band at its largest value
    (there |new - old| = SHARPNESS |peak| and the band, Tolerance.band of the stored history, is at most
    (2 abs_frac + rel) |peak|); and the noise floor was measured under more than one configuration."""
    document = json.loads(baseline.noise_path().read_text())
    assert len(document["measured_under"]) >= 4, document["measured_under"]
    for channel, tol in baseline.tolerances(engine_name).items():
        assert 2 * tol.abs_frac + tol.rel < baseline.SHARPNESS, (engine_name, channel, tol)


def test_a_changed_engine_default_fails_and_says_which_setting(stored):
    result = engines.get("fem").run(scenario.load("hao_chen_2015"), {"n_elements": 6, "dt": 4e-5})
    drift = baseline.check(result, stored)
    assert not drift.passed
    assert "n_elements" in drift.settings_changes and "n_elements 16 -> 6" in drift.lines()[0]


def test_a_version_change_is_named(stored):
    import json

    header = stored / "fem" / "hao_chen_2015.json"
    meta = json.loads(header.read_text())
    meta["versions"]["numpy"] = "0.0.1"
    header.write_text(json.dumps(meta))
    drift = baseline.check(engines.get("fem").run(scenario.load("hao_chen_2015")), stored)
    assert drift.version_changes["numpy"][0] == "0.0.1" and "numpy 0.0.1 ->" in drift.lines()[0]
