"""The result cache (crossval/cache.py, consulted by Engine.run): a kept run reads back bit for bit, what decides a
run's numbers is its key (a changed scenario, setting or source is a new run), an entry that does not verify is
never used, and the commands that check or time the code never read it."""

from __future__ import annotations

import os

import numpy as np
import pytest

from crossval import cache, engines, scenario
from crossval.engines.fem import FemEngine

from conftest import cli


@pytest.fixture
def cached(tmp_path, monkeypatch):
    """The cache on, in a folder of this test's; a counter of fem's real computations."""
    folder = tmp_path / "results"
    monkeypatch.setenv(cache.ENV, str(folder))
    calls = []
    original = FemEngine._run

    def counted(self, scn, settings):
        calls.append(scn.name)
        return original(self, scn, settings)

    monkeypatch.setattr(FemEngine, "_run", counted)
    return folder, calls


def _same(a, b, recomputed=False):
    assert np.array_equal(a.time, b.time) and list(a.channels) == list(b.channels)
    assert all(np.array_equal(a[c], b[c]) for c in a.channels)
    assert list(a.settings.items()) == list(b.settings.items()) and dict(a.versions) == dict(b.versions)
    assert a.notes == b.notes and a.engine == b.engine
    assert recomputed or a.wall_time_s == b.wall_time_s  # a kept run's wall time is its computation's


def test_a_kept_run_reads_back_bit_for_bit_without_computing(cached):
    folder, calls = cached
    scn = scenario.load("hao_chen_2015")
    first = engines.get("fem").run(scn)
    second = engines.get("fem").run(scn)
    assert calls == ["hao_chen_2015"] and len(list(folder.glob("*.npz"))) == 1
    _same(first, second)
    profiled = [engines.get("fem").run(scn, {"profile_every": 20}) for _ in range(2)]  # along-beam profiles too
    assert len(calls) == 2 and profiled[1].profiles is not None
    for name in ("x", "time", "rel_disp", "rel_acc", "stress"):
        assert np.array_equal(getattr(profiled[0].profiles, name), getattr(profiled[1].profiles, name)), name


def test_what_decides_the_numbers_is_the_key(cached):
    folder, calls = cached
    scn = scenario.load("hao_chen_2015")
    base = engines.get("fem").run(scn)
    heavier = engines.get("fem").run(scn.with_overrides({"beam.tip_mass": 0.03}))
    finer = engines.get("fem").run(scn, {"n_elements": 12})
    assert len(calls) == 3 and len(list(folder.glob("*.npz"))) == 3
    assert heavier.peak("root_stress").abs != base.peak("root_stress").abs
    assert finer.settings["n_elements"] == 12
    # a description that does not change the drop is not part of the key
    engines.get("fem").run(scn.with_overrides({"description": "another text"}))
    assert len(calls) == 3


@pytest.mark.parametrize("damage", ["truncate", "flip", "foreign"])
def test_an_entry_that_does_not_verify_is_recomputed_and_replaced(cached, damage):
    folder, calls = cached
    scn = scenario.load("hao_chen_2015")
    fresh = engines.get("fem").run(scn)
    entry = next(folder.glob("*.npz"))
    data = entry.read_bytes()
    if damage == "truncate":
        entry.write_bytes(data[: len(data) // 2])
    elif damage == "flip":  # one byte of the arrays changed: the zip's CRC or the entry's digest catches it
        middle = len(data) // 2
        entry.write_bytes(data[:middle] + bytes([data[middle] ^ 0xFF]) + data[middle + 1:])
    else:  # another run's entry under this name: its recorded key is not this one
        other = engines.get("fem").run(scn.with_overrides({"beam.tip_mass": 0.03}))
        assert other is not None
        entry.write_bytes(next(p for p in folder.glob("*.npz") if p != entry).read_bytes())
    before = len(calls)
    again = engines.get("fem").run(scn)
    _same(fresh, again, recomputed=True)
    assert len(calls) == before + 1  # computed again, not read
    assert cache.load(entry.stem) is not None  # and kept again, whole


def test_off_unless_asked_and_off_in_an_untrusted_folder(tmp_path, monkeypatch):
    monkeypatch.setenv(cache.ENV, "off")
    assert cache.folder() is None
    shared = tmp_path / "shared"
    shared.mkdir()
    os.chmod(shared, 0o777)  # anyone may write here: a planted entry could not be told from ours
    monkeypatch.setenv(cache.ENV, str(shared / "results"))
    assert cache.folder() is None
    monkeypatch.setenv(cache.ENV, "relative/folder")
    assert cache.folder() is None


def test_the_commands_that_check_or_time_the_code_never_use_it(cached):
    folder, calls = cached
    assert cli("run", "hao_chen_2015", "--no-uncertainty").returncode == 0
    assert len(list(folder.glob("*.npz"))) == 1
    assert cli("run", "hao_chen_2015", "--no-uncertainty").returncode == 0 and len(calls) == 1  # read back
    assert cli("run", "hao_chen_2015", "--no-uncertainty", "--no-cache").returncode == 0 and len(calls) == 2
    assert cli("baseline", "check", "hao_chen_2015", "--engines", "fem").returncode == 0 and len(calls) == 3
    proc = cli("cache", "info")
    assert proc.returncode == 0 and "1 entries" in proc.stdout, proc.stdout
    proc = cli("cache", "clear")
    assert proc.returncode == 0 and "removed 1 entries" in proc.stdout and not list(folder.glob("*.npz"))


def test_the_size_bound_removes_the_entries_used_longest_ago(cached):
    folder, _ = cached
    scn = scenario.load("hao_chen_2015")
    for mass in (0.01, 0.02, 0.03):
        engines.get("fem").run(scn.with_overrides({"beam.tip_mass": mass}))
    entries = sorted(folder.glob("*.npz"), key=lambda p: p.stat().st_mtime)
    for age, path in enumerate(entries):
        os.utime(path, (1e9 + age, 1e9 + age))
    cache._trim(folder, limit=sum(p.stat().st_size for p in entries[1:]))
    assert not entries[0].exists() and all(p.exists() for p in entries[1:])


def test_all_run_again_reads_its_drops_back_and_writes_the_same_results(cached, tmp_path):
    """What an interrupted or repeated ``all`` resumes from: the second run computes no drop, and its results.json
    says what the first one's does (peaks, verdicts, u_num: ``all --check`` finds no difference)."""
    folder, calls = cached
    first, second = tmp_path / "first", tmp_path / "second"
    argv = ["all", "--quick", "--scenario", "hao_chen_2015", "--engines", "fem,ifdm", "--workers", "1"]
    assert cli(*argv, "--reports", str(first)).returncode == 0
    computed = len(calls)
    assert computed >= 3  # the drop and its two coarser levels of u_num at least
    assert cli(*argv, "--reports", str(second)).returncode == 0
    assert len(calls) == computed
    proc = cli("all", "--check", "--reports", str(first), "--workers", "1")
    assert proc.returncode == 0 and "0 difference(s)" in proc.stdout
    assert len(calls) > computed  # --check computed afresh
    assert (first / "results.json").read_text().count('"verdict"') == (second / "results.json").read_text().count(
        '"verdict"')
