"""Broken stored-baseline files are refused in one line naming the file, what is wrong and how to regenerate it
(``crossval.baseline.BaselineFileError``, a CrossvalError: exit 2 through the CLI, no traceback), and a check
cannot pass on nothing: a baseline without a channel the engine provides fails, and noise floors must be finite,
non-negative and below the bound that keeps the check sharp (issue 24).

Every case tampers with a private copy of the stored fem pair on hao_chen_2015 and checks one real fem run
against it (one run for the module)."""

import json
import shutil

import numpy as np
import pytest

from crossval import baseline, engines, scenario
from crossval.engines import RunOutcome
from crossval.errors import CrossvalError
from crossval.report.render import DISPLAY

from conftest import cli

ENGINE, SCENARIO = "fem", "hao_chen_2015"
UPDATE = f"python -m crossval baseline update {SCENARIO} --engines {ENGINE}"
NOISE = "python -m crossval baseline noise"


@pytest.fixture(scope="module")
def result():
    """One real fem run of the paper's drop, shared by every test here."""
    return engines.get(ENGINE).run(scenario.load(SCENARIO))


@pytest.fixture()
def folder(tmp_path):
    """A private baselines folder: the stored fem pair on the paper's drop and noise.json."""
    source = baseline.BASELINE_DIR
    if not (source / ENGINE / f"{SCENARIO}.npz").is_file():
        pytest.skip("no tests/baselines here (the installed package has none)")
    (tmp_path / ENGINE).mkdir()
    for suffix in (".npz", ".json"):
        shutil.copy(source / ENGINE / f"{SCENARIO}{suffix}", tmp_path / ENGINE)
    shutil.copy(source / "noise.json", tmp_path / "noise.json")
    return tmp_path


def _npz(folder):
    return folder / ENGINE / f"{SCENARIO}.npz"


def _header(folder):
    return folder / ENGINE / f"{SCENARIO}.json"


def _arrays(folder):
    with np.load(_npz(folder)) as data:
        return {k: data[k] for k in data.files}


def _save(folder, arrays, **kwargs):
    np.savez_compressed(_npz(folder), **arrays, **kwargs)


def _noise(folder, engine_entry):
    path = folder / "noise.json"
    document = json.loads(path.read_text())
    document["noise"][ENGINE] = engine_entry
    path.write_text(json.dumps(document))


def _truncate(path, fraction=0.5):
    data = path.read_bytes()
    path.write_bytes(data[:int(len(data) * fraction)])


def _object_array(folder):
    arrays = _arrays(folder)
    arrays["root_stress"] = np.array(list(arrays["root_stress"]), dtype=object)
    _save(folder, arrays)


def _no_time(folder):
    arrays = _arrays(folder)
    del arrays["time"]
    _save(folder, arrays)


def _short(folder):
    arrays = _arrays(folder)
    arrays["tip_rel_acc"] = arrays["tip_rel_acc"][:100]
    _save(folder, arrays)


def _nan(folder):
    arrays = _arrays(folder)
    arrays["main_acc"][7] = np.nan
    _save(folder, arrays)


def _shuffled_time(folder):
    arrays = _arrays(folder)
    arrays["time"] = arrays["time"][::-1].copy()
    _save(folder, arrays)


def _unknown_array(folder):
    _save(folder, _arrays(folder), tip_rel_velocity=np.zeros(baseline.SAMPLES))


def _pickle_npz(folder):
    import pickle

    _npz(folder).write_bytes(pickle.dumps(_arrays(folder)))


def _corrupt_member(folder):
    """Bytes flipped inside the compressed data: the archive opens, one member does not decompress."""
    data = bytearray(_npz(folder).read_bytes())
    middle = len(data) // 2
    data[middle:middle + 64] = bytes(b ^ 0xFF for b in data[middle:middle + 64])
    _npz(folder).write_bytes(bytes(data))


def _no_header(folder):
    _header(folder).unlink()


def _header_samples(folder):
    meta = json.loads(_header(folder).read_text())
    meta["samples"] = 3
    _header(folder).write_text(json.dumps(meta))


def _header_versions(folder):
    meta = json.loads(_header(folder).read_text())
    meta["versions"] = ["numpy"]
    _header(folder).write_text(json.dumps(meta))


#: (label, how to break the copy, the file named, words of what is wrong, the fix)
BROKEN = [
    ("truncated npz", lambda f: _truncate(_npz(f)), "npz", "not a readable npz archive", UPDATE),
    ("empty npz", lambda f: _npz(f).write_bytes(b""), "npz", "not a readable npz archive", UPDATE),
    ("pickle as npz", _pickle_npz, "npz", "not an npz archive (pickled data", UPDATE),
    ("corrupted member", _corrupt_member, "npz", "unreadable (", UPDATE),
    ("object array", _object_array, "npz", "'root_stress' is an object array", UPDATE),
    ("no time", _no_time, "npz", "no 'time' array", UPDATE),
    ("short array", _short, "npz", "'tip_rel_acc' has 100 samples but 'time' has 250", UPDATE),
    ("nan in array", _nan, "npz", "'main_acc' holds 1 non-finite", UPDATE),
    ("time not increasing", _shuffled_time, "npz", "'time' is not strictly increasing", UPDATE),
    ("unknown array", _unknown_array, "npz", "unknown array(s) 'tip_rel_velocity'", UPDATE),
    ("no header", _no_header, "json", "missing (its pair", UPDATE),
    ("truncated json", lambda f: _truncate(_header(f)), "json", "not a readable JSON header", UPDATE),
    ("empty json", lambda f: _header(f).write_text(""), "json", "not a readable JSON header", UPDATE),
    ("json list", lambda f: _header(f).write_text("[]"), "json", "holds a JSON list, not the header object",
     UPDATE),
    ("json empty object", lambda f: _header(f).write_text("{}"), "json",
     "header without 'engine', 'scenario', 'samples', 'peaks', 'settings', 'versions'", UPDATE),
    ("json versions list", _header_versions, "json", "'versions' is a JSON list", UPDATE),
    ("json samples", _header_samples, "json", "'samples' is 3 but its npz holds 250", UPDATE),
    ("truncated noise", lambda f: _truncate(f / "noise.json"), "noise", "not readable JSON", NOISE),
    ("noise list", lambda f: (f / "noise.json").write_text("[]"), "noise", "holds a JSON list", NOISE),
    ("noise without table", lambda f: (f / "noise.json").write_text("{}"), "noise", "no 'noise' table", NOISE),
    ("noise engine not object", lambda f: _noise(f, 1e-9), "noise", "noise of 'fem' is a JSON float", NOISE),
    ("noise string", lambda f: _noise(f, {"root_stress": "1e-9"}), "noise", "noise fem root_stress is '1e-9'",
     NOISE),
    ("noise nan", lambda f: (f / "noise.json").write_text('{"noise": {"fem": {"main_acc": NaN}}}'), "noise",
     "noise fem main_acc is nan, not a finite non-negative number", NOISE),
    ("noise infinite", lambda f: (f / "noise.json").write_text('{"noise": {"fem": {"main_acc": Infinity}}}'),
     "noise", "noise fem main_acc is inf", NOISE),
    ("noise huge integer", lambda f: (f / "noise.json").write_text('{"noise": {"fem": {"main_acc": 1%s}}}'
                                                                   % ("0" * 400)),
     "noise", "main_acc is 1000000000000000000000000000000000000..., not a finite", NOISE),
    ("noise negative", lambda f: _noise(f, {"main_acc": -1e-9}), "noise", "noise fem main_acc is -1e-09", NOISE),
    ("noise 1e300", lambda f: _noise(f, {"tip_rel_acc": 1e300}), "noise", "cannot be a noise floor", NOISE),
    ("noise one percent", lambda f: _noise(f, {"tip_rel_acc": 1e-2}), "noise", "cannot be a noise floor", NOISE),
    ("noise unknown channel", lambda f: _noise(f, {"tip_velocity": 1e-9}), "noise", "unknown channel", NOISE),
]
IDS = [b[0] for b in BROKEN]


def _named(folder, which):
    return {"npz": _npz(folder), "json": _header(folder), "noise": folder / "noise.json"}[which]


def test_the_pristine_copy_passes(folder, result):
    drift = baseline.check(result, folder)
    assert drift.passed, drift.lines()
    assert set(drift.channels) == set(result.channels)


@pytest.mark.parametrize("label, breaks, which, problem, fix", BROKEN, ids=IDS)
def test_a_broken_file_is_refused_in_one_line(folder, result, label, breaks, which, problem, fix):
    breaks(folder)
    with pytest.raises(baseline.BaselineFileError) as caught:
        baseline.check(result, folder)
    exc = caught.value
    assert isinstance(exc, CrossvalError)
    text = str(exc)
    assert "\n" not in text
    assert exc.path == _named(folder, which) and text.startswith(f"{_named(folder, which)}: ")
    assert problem in text, text
    # the tmp folder is not the default one: the fix says how to write into it
    assert f"CROSSVAL_BASELINES={folder} {fix}" in text, text


@pytest.fixture()
def cli_folder(folder, result, monkeypatch):
    """The CLI on the private folder (CROSSVAL_BASELINES), its `baseline` runs reusing the module's fem run."""
    monkeypatch.setenv("CROSSVAL_BASELINES", str(folder))
    outcome = RunOutcome(ENGINE, SCENARIO, result=result)
    monkeypatch.setattr(baseline, "runs", lambda names=None, wanted=None: iter([(SCENARIO, ENGINE, outcome)]))
    return folder


@pytest.mark.parametrize("label, breaks, which, problem, fix", BROKEN, ids=IDS)
def test_the_cli_refuses_a_broken_file_with_exit_2(cli_folder, label, breaks, which, problem, fix):
    breaks(cli_folder)
    proc = cli("baseline", "check", SCENARIO, "--engines", ENGINE)
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert lines[0].startswith(f"error: {_named(cli_folder, which)}: ") and problem in lines[0], lines[0]
    assert fix in lines[0] and "CROSSVAL_BASELINES" not in lines[0]  # the default folder: the command as is


def test_the_cli_passes_the_pristine_copy(cli_folder):
    proc = cli("baseline", "check", SCENARIO, "--engines", ENGINE)
    assert proc.returncode == 0 and proc.stdout.strip() == "baseline check: 0 drifted, 0 failed to run", proc


def test_a_baseline_of_time_alone_fails_and_names_the_channels(folder, result, cli_folder):
    _save(folder, {"time": _arrays(folder)["time"]})
    drift = baseline.check(result, folder)
    assert not drift.passed and drift.channels == {}
    assert drift.absent_channels == list(result.channels)
    assert drift.lines()[0].startswith(f"INCOMPLETE {SCENARIO} {ENGINE}: the stored baseline has no main_disp")
    assert UPDATE in drift.lines()[0]
    proc = cli("baseline", "check", SCENARIO, "--engines", ENGINE)
    assert proc.returncode == 1 and "INCOMPLETE" in proc.stdout and "1 drifted" in proc.stdout, proc


def test_a_baseline_missing_one_channel_fails(folder, result):
    arrays = _arrays(folder)
    del arrays["root_stress"]
    _save(folder, arrays)
    drift = baseline.check(result, folder)
    assert not drift.passed and drift.absent_channels == ["root_stress"]
    assert all(c.passed for c in drift.channels.values())  # the others still agree
    assert "has no root_stress" in drift.lines()[0]


def test_a_shorter_stored_window_fails(folder, result):
    arrays = _arrays(folder)
    keep = arrays["time"] <= arrays["time"][-1] / 2
    _save(folder, {k: v[keep] for k, v in arrays.items()})
    meta = json.loads(_header(folder).read_text())
    meta["samples"] = int(keep.sum())
    _header(folder).write_text(json.dumps(meta))
    drift = baseline.check(result, folder)
    assert not drift.passed and drift.window_change is not None
    assert drift.lines()[0].startswith(f"WINDOW {SCENARIO} {ENGINE}: stored over")


def test_the_shipped_noise_floors_are_within_the_bound():
    floors = baseline.read_noise(baseline.BASELINE_DIR)
    assert floors and all(0 <= v < baseline.MAX_NOISE for e in floors.values() for v in e.values())
    # the bound is what keeps the check sharp: the tolerances the check derives from every shipped floor
    # (NOISE_MARGIN x the floor, baseline.tolerances) let no change of SHARPNESS of a channel's range through,
    # 2 abs_frac + rel < SHARPNESS (MAX_NOISE is defined from SHARPNESS: comparing the two constants could not fail)
    for engine, channels in floors.items():
        tolerance = baseline.tolerances(engine, baseline.BASELINE_DIR)
        for channel in channels:
            tol = tolerance[channel]
            assert tol == baseline.noise_tolerance(channels[channel]), (engine, channel)
            assert 2 * tol.abs_frac + tol.rel < baseline.SHARPNESS, (engine, channel)


def test_a_noise_floor_just_below_the_bound_is_used(folder):
    floor = 0.99 * baseline.MAX_NOISE
    _noise(folder, {"tip_rel_acc": floor})
    tol = baseline.tolerances(ENGINE, folder)["tip_rel_acc"]
    assert tol.rel == tol.abs_frac == baseline.NOISE_MARGIN * floor and 2 * tol.abs_frac + tol.rel < baseline.SHARPNESS


def test_a_subset_noise_measurement_refuses_a_broken_file_before_running(folder):
    _noise(folder, {"main_acc": -1.0})
    with pytest.raises(baseline.BaselineFileError, match="noise fem main_acc is -1.0"):
        baseline.measure_noise([SCENARIO], [ENGINE], folder=folder, configurations={"none": {}})


def test_update_replaces_a_broken_baseline_and_check_then_passes(cli_folder):
    _truncate(_npz(cli_folder))
    proc = cli("baseline", "update", SCENARIO, "--engines", ENGINE)
    assert proc.returncode == 0 and proc.stderr == "", proc
    assert f"replaced the broken {_npz(cli_folder)}: not a readable npz archive" in proc.stdout
    proc = cli("baseline", "check", SCENARIO, "--engines", ENGINE)
    assert proc.returncode == 0 and "0 drifted" in proc.stdout, proc


def test_the_cli_check_with_a_real_run_refuses_a_broken_header(folder, monkeypatch):
    """End to end, without reusing the module's run: the CLI runs fem itself."""
    monkeypatch.setenv("CROSSVAL_BASELINES", str(folder))
    _header(folder).write_text("[]")
    proc = cli("baseline", "check", SCENARIO, "--engines", ENGINE)
    assert proc.returncode == 2 and proc.stdout == "", proc
    assert proc.stderr == (f"error: {_header(folder)}: holds a JSON list, not the header object; regenerate it "
                           f"with {UPDATE}\n")


def test_all_reports_a_broken_stored_file_as_that_pair_s_failure_and_goes_on(folder, result, monkeypatch):
    """In ``all`` (pipeline.baseline_drift) a broken stored file is the pair's BROKEN drift row, not the end of
    the run."""
    from crossval import pipeline

    monkeypatch.setenv("CROSSVAL_BASELINES", str(folder))
    _truncate(_npz(folder))
    drift = pipeline.baseline_drift(scenario.load(SCENARIO), RunOutcome(ENGINE, SCENARIO, result=result))
    assert drift is not None and not drift.passed and drift.broken
    (line,) = drift.lines()
    assert line.startswith(f"BROKEN {SCENARIO} {ENGINE}: ") and UPDATE in line


def test_an_installed_crossval_outside_its_checkout_finds_the_working_directory_s_or_says_where(
        tmp_path, monkeypatch):
    """``pip install .`` leaves the baselines out (test data): run from a checkout, its tests/baselines is used;
    from anywhere else, ``baseline check`` and ``update`` are one line, exit 2, never a write into site-packages."""
    monkeypatch.delenv("CROSSVAL_BASELINES", raising=False)
    monkeypatch.setattr(baseline, "BASELINE_DIR", tmp_path / "site-packages" / "tests" / "baselines")
    monkeypatch.chdir(tmp_path)
    for action in ("check", "update"):
        out = cli("baseline", action, SCENARIO, "--engines", ENGINE)
        assert out.returncode == 2 and "no stored baselines at" in out.stderr and out.stderr.count("\n") == 1
    assert not (tmp_path / "site-packages").exists()
    (tmp_path / "tests" / "baselines").mkdir(parents=True)
    assert baseline.baseline_dir() == tmp_path / "tests" / "baselines"


@pytest.mark.parametrize("change", ["scaled", "flat"])
def test_the_band_drawn_in_the_drift_plot_is_the_band_checked(folder, result, change, monkeypatch, tmp_path):
    """The drift figure shades, at every stored time, the band ``check`` held the new history to: the baseline
    tolerance along the stored history (``Tolerance.pointwise`` of it), the one formula. A flat stored channel is
    the case that used to differ: the plot took its range as 1 where the check took its magnitude."""
    import matplotlib.axes

    from crossval.metrics import channel_range
    from crossval.report.scenario_page import _drift_figure

    arrays = _arrays(folder)
    stress = arrays["root_stress"]
    arrays["root_stress"] = (stress * (1 + 2 * baseline.SHARPNESS) if change == "scaled"
                             else np.full_like(stress, stress.max()))
    _save(folder, arrays)
    drift = baseline.check(result, folder)
    c = drift.channels["root_stress"]
    assert not c.passed
    tol = baseline.tolerances(ENGINE, folder)["root_stress"]
    np.testing.assert_array_equal(c.band, tol.pointwise(c.old))  # what was checked: deviation against c.band
    assert c.passed == bool(np.all(np.abs(c.new - c.old) <= c.band)) and c.allowed in c.band
    if change == "flat":
        assert channel_range(c.old) == abs(stress.max())  # the range of a flat channel is its magnitude
    drawn = []
    original = matplotlib.axes.Axes.fill_between
    monkeypatch.setattr(matplotlib.axes.Axes, "fill_between",
                        lambda ax, x, lo, hi, **kw: drawn.append((np.asarray(lo), np.asarray(hi)))
                        or original(ax, x, lo, hi, **kw))
    _drift_figure(drift, [c], tmp_path / "drift.png")
    (lo, hi), = drawn
    scale = DISPLAY["root_stress"][0]
    np.testing.assert_array_equal(hi, c.band * scale)
    np.testing.assert_array_equal(lo, -c.band * scale)
