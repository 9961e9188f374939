"""Issue 24: hostile or nonsense scenario input is one line naming the field and the fix (a ScenarioError, exit 2
from the CLI), never a traceback, a hang or a silently meaningless number."""

from __future__ import annotations

import os

import pytest

from crossval import scenario
from crossval.errors import ScenarioError

from conftest import cli

BASE = 'extends = "hao_chen_2015"\n'


@pytest.fixture(autouse=True)
def _no_user_dirs():
    scenario.set_user_dirs([])
    yield
    scenario.set_user_dirs([])


def _one_line(exc_info) -> str:
    text = str(exc_info.value)
    assert "\n" not in text, text
    return text


def _fails(path_or_name, match, overrides=None):
    with pytest.raises(ScenarioError, match=match) as exc:
        scenario.load(str(path_or_name), overrides)
    return _one_line(exc)


def _cli_refuses(*args, fragment=""):
    proc = cli(*args)
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert fragment in lines[0], lines[0]
    return lines[0]


def _symlink(target, link):
    try:
        os.symlink(target, link)
    except (OSError, NotImplementedError) as exc:
        pytest.skip(f"symlinks not available here: {exc}")


# --- 1. extends chains ------------------------------------------------------------------------------------------

def test_extends_symlink_loop_is_one_line(tmp_path):
    _symlink("loop.toml", tmp_path / "loop.toml")
    child = tmp_path / "child.toml"
    child.write_text('extends = "loop.toml"\n')
    _fails(child, "extends")


def test_extends_cycle_through_a_symlink_is_named(tmp_path):
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    a.write_text('extends = "b.toml"\n')
    _symlink("a.toml", b)  # b is a itself: a cycle by resolved path
    text = _fails(a, "cycle")
    assert "a -> a" in text


def test_extends_cycle_of_two_files(tmp_path):
    (tmp_path / "a.toml").write_text('extends = "b.toml"\n')
    (tmp_path / "b.toml").write_text('extends = "a.toml"\n')
    assert "a -> b -> a" in _fails(tmp_path / "a.toml", "cycle")


def test_extends_chain_of_1000_levels_is_capped(tmp_path):
    (tmp_path / "s0.toml").write_text(BASE)
    for i in range(1, 1000):
        (tmp_path / f"s{i}.toml").write_text(f'extends = "s{i - 1}.toml"\n')
    text = _fails(tmp_path / "s999.toml", f"more than {scenario.MAX_EXTENDS_DEPTH} files")
    assert "s999 -> s998" in text and len(text) < 400


def test_extends_chain_within_the_cap_loads(tmp_path):
    (tmp_path / "s0.toml").write_text(BASE)
    for i in range(1, 20):
        (tmp_path / f"s{i}.toml").write_text(f'extends = "s{i - 1}.toml"\n[beam]\ntip_mass = {0.001 * i}\n')
    assert scenario.load(str(tmp_path / "s19.toml")).beam.tip_mass == pytest.approx(0.019)


# --- 2. listings with entries that are not regular files --------------------------------------------------------

def _bad_models_dir(tmp_path):
    models = tmp_path / "mymodels"
    models.mkdir()
    (models / "good_one.toml").write_text(BASE + 'name = "good_one"\n')
    (models / "folder.toml").mkdir()
    _symlink("nowhere.toml", models / "dangling.toml")
    _symlink("loopy.toml", models / "loopy.toml")
    if hasattr(os, "mkfifo"):
        os.mkfifo(models / "pipe.toml")
    return models


def test_listing_skips_entries_that_are_not_regular_files(tmp_path):
    models = _bad_models_dir(tmp_path)
    scenario.set_user_dirs([models])
    names = scenario.list_scenarios()
    assert "good_one" in names and "hao_chen_2015" in names
    assert not {"folder", "dangling", "loopy", "pipe"} & set(names)
    notes = scenario.skipped_notes()
    assert any("folder.toml" in n for n in notes) and any("dangling.toml" in n for n in notes)
    assert all("\n" not in n for n in notes)
    # the "did you mean" hint lists names from the same folders
    assert "did you mean 'good_one'" in _fails("good_onee", "unknown scenario")


def test_cli_list_with_a_hostile_models_dir(tmp_path):
    models = _bad_models_dir(tmp_path)
    proc = cli("--models", str(models), "list")
    assert proc.returncode == 0, proc.stderr
    assert "good_one" in proc.stdout and "Traceback" not in proc.stderr
    assert "skipped" in proc.stderr and "folder.toml" in proc.stderr


def test_a_folder_named_toml_is_not_a_scenario_file(tmp_path):
    (tmp_path / "x.toml").mkdir()
    _fails(tmp_path / "x.toml", "not a regular file")


# --- 3. cushion.curve naming what is not a small regular file ---------------------------------------------------

@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="no FIFOs on this OS")
def test_curve_fifo_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "curve.csv"
    os.mkfifo(fifo)
    _fails("hao_chen_2015", "a FIFO, not a regular file", {"cushion.curve": str(fifo)})


@pytest.mark.parametrize("device", ["/dev/zero", "/dev/full", "/dev/null"])
def test_curve_device_is_refused(device):
    if not os.path.exists(device):
        pytest.skip(f"{device} does not exist on this OS")
    _fails("hao_chen_2015", "a device, not a regular file", {"cushion.curve": device})


def test_curve_folder_is_refused(tmp_path):
    _fails("hao_chen_2015", "a folder, not a regular file", {"cushion.curve": str(tmp_path)})


def test_curve_huge_file_is_refused_before_reading(tmp_path):
    huge = tmp_path / "huge.csv"
    with open(huge, "wb") as handle:  # sparse: no disk, no time
        handle.truncate(scenario.MAX_FILE_BYTES + 1)
    _fails("hao_chen_2015", "MB read", {"cushion.curve": str(huge)})


def test_cli_curve_dev_zero_is_exit_2():
    if not os.path.exists("/dev/zero"):
        pytest.skip("no /dev/zero on this OS")
    _cli_refuses("run", "hao_chen_2015", "--set", "cushion.curve=/dev/zero", fragment="cushion.curve")


# --- 4. parse errors do not quote the file ----------------------------------------------------------------------

def test_curve_parse_error_does_not_quote_the_line(tmp_path):
    secret = tmp_path / "secret.csv"
    secret.write_text("root:x:0:0:root:/root:/bin/bash\ndaemon:x:1:1:daemon:/usr/sbin:/usr/sbin/nologin\n")
    text = _fails("hao_chen_2015", "line 2", {"cushion.curve": str(secret)})
    assert "daemon" not in text and "nologin" not in text and "expected compression" in text


def test_curve_wrong_count_does_not_quote_the_line(tmp_path):
    curve = tmp_path / "c.csv"
    curve.write_text("x,F\n0.001,10\n0.002,20,12345678\n")
    text = _fails("hao_chen_2015", "line 3", {"cushion.curve": str(curve)})
    assert "12345678" not in text


def test_curve_not_utf8(tmp_path):
    curve = tmp_path / "c.csv"
    curve.write_bytes(b"\xff\xfe0,0\n")
    _fails("hao_chen_2015", "not UTF-8", {"cushion.curve": str(curve)})


# --- 5. a relative curve path given as an override is relative to the working directory -------------------------

def test_override_curve_is_relative_to_the_working_directory(tmp_path, monkeypatch):
    (tmp_path / "myfoam.csv").write_text("compression,force\n0.005,100\n0.01,400\n0.02,2000\n")
    monkeypatch.chdir(tmp_path)
    scn = scenario.load("hao_chen_2015", {"cushion.curve": "myfoam.csv", "cushion.extrapolate": "linear"})
    assert scn.cushion.curve_table[-1] == (0.02, 2000.0)
    assert scn.cushion.curve == str(tmp_path / "myfoam.csv")


def test_cli_override_curve_relative_to_cwd(tmp_path, monkeypatch):
    (tmp_path / "myfoam.csv").write_text("0.005,100\n0.01,400\n0.02,2000\n")
    monkeypatch.chdir(tmp_path)
    # no such file relative to the shipped scenario's folder: the cwd's file is found (the run itself is refused
    # later or runs; either way the curve was read, so its message is not "cannot read")
    scn = scenario.load("hao_chen_2015", {"cushion.curve": "myfoam.csv"})
    assert len(scn.cushion.curve_table) == 4


def test_curve_in_a_file_stays_relative_to_the_file(tmp_path, monkeypatch):
    folder = tmp_path / "product"
    folder.mkdir()
    (folder / "foam.csv").write_text("0.01,100\n0.02,400\n")
    (folder / "p.toml").write_text(BASE + '[cushion]\ncurve = "foam.csv"\n')
    monkeypatch.chdir(tmp_path)  # foam.csv is not in the working directory
    assert scenario.load(str(folder / "p.toml")).cushion.curve_table[-1] == (0.02, 400.0)


# --- 6. cushion.curve_table is derived, not an input ------------------------------------------------------------

def test_curve_table_in_a_file_is_refused(tmp_path):
    path = tmp_path / "t.toml"
    path.write_text(BASE + '[cushion]\ncurve_table = "oops"\n')
    _fails(path, "cushion.curve_table is computed from cushion.curve")


def test_curve_table_as_override_is_unknown():
    _fails("hao_chen_2015", "unknown key 'cushion.curve_table'", {"cushion.curve_table": [[0, 0], [1, 1]]})


@pytest.mark.parametrize("table, match", [
    ("oops", "expected rows"),
    (5, "expected rows"),
    ([[0, 0], "x"], "row 2: expected two numbers"),
    ([[0, 0], [0.01, True]], "row 2: expected two numbers"),
    ([[0, 0], [0.01, float("nan")]], "row 2: expected two finite"),
    ([[0, 0], [0.01, 10], [0.005, 20]], "increase strictly"),
])
def test_curve_table_from_code_is_validated(table, match):
    data = scenario.to_dict(scenario.load("hao_chen_2015"))
    data["cushion"]["curve_table"] = table
    with pytest.raises(ScenarioError, match=match) as exc:
        scenario.from_dict(data)
    _one_line(exc)


def test_curve_table_from_code_still_works():
    data = scenario.to_dict(scenario.load("hao_chen_2015"))
    data["cushion"]["curve_table"] = ((0.0, 0.0), (0.01, 100.0), (0.02, 400.0))
    scn = scenario.from_dict(data)
    assert scn.cushion.curve_table[-1] == (0.02, 400.0)
    assert scn.with_overrides({"beam.tip_mass": 0.01}).cushion.curve_table == scn.cushion.curve_table


# --- 7. nonsense values -----------------------------------------------------------------------------------------

@pytest.mark.parametrize("key, value, match", [
    ("cushion.damping", 1e12, "critical damping"),
    ("cushion.damping", 1e300, "critical damping"),
    ("drop.height", 1e-300, "drop.height"),
    ("main_body.mass", 1e12, "main_body.mass"),
    ("main_body.mass", 1e-300, "main_body.mass"),
    ("beam.tip_mass", 1e300, "beam.tip_mass"),
    ("beam.allowable_stress", 1e300, "beam.allowable_stress"),
    ("beam.allowable_stress", 3e11, "beam.allowable_stress"),  # above 100 GPa
    ("beam.elastic_limit", 1e300, "beam.elastic_limit"),
    ("beam.youngs_modulus", 1e300, "beam.youngs_modulus"),
    ("beam.density", 1e300, "beam.density"),
])
def test_nonsense_value_is_refused(key, value, match):
    _fails("hao_chen_2015", match, {key: value})


@pytest.mark.parametrize("width", [1e12, 1e300])
def test_strip_wider_than_a_plate_is_refused(width):
    _fails("rectangular_strip", "beam.width", {"beam.width": width})


def test_heavy_but_tested_cushion_damping_and_a_soft_beam_still_load():
    """1000 times critical is inside the cushion solve's tested envelope (tests/test_cushion_solve.py); a beam
    softer than its allowable stress (an elastomer strip's strength exceeds its modulus) is the run-time
    deflection check's to judge, not the loader's."""
    base = scenario.load("hao_chen_2015")
    critical = 2 * (base.cushion.k0 * base.main_body.mass) ** 0.5
    scenario.load("hao_chen_2015", {"cushion.damping": 1000 * critical})
    scenario.load("hao_chen_2015", {"beam.youngs_modulus": 1e8})


def test_cushion_damping_of_a_pulse_is_not_judged_against_the_cushion():
    # a prescribed pulse does not use the cushion: its damping cannot make the result meaningless
    scenario.load("shock_half_sine", {"cushion.damping": 1e6})


def test_tolerance_bool_is_refused(tmp_path):
    path = tmp_path / "t.toml"
    path.write_text(BASE + "[tolerances.fem.root_stress]\nrel = true\n")
    _fails(path, r"tolerances\.fem\.root_stress\.rel: expected a finite number")


@pytest.mark.parametrize("entry, match", [
    ("rel = -0.1", "expected a finite number"),
    ('rel = "1%"', "expected a finite number"),
    ("rell = 0.1", "unknown key"),
])
def test_tolerance_bad_values(tmp_path, entry, match):
    path = tmp_path / "t.toml"
    path.write_text(BASE + f"[tolerances.fem.root_stress]\n{entry}\n")
    _fails(path, match)


@pytest.mark.parametrize("setting, fragment", [
    ("cushion.damping=1e12", "cushion.damping"),
    ("beam.allowable_stress=1e300", "beam.allowable_stress"),
    ("main_body.mass=1e12", "main_body.mass"),
    ("drop.height=1e-300", "drop.height"),
])
def test_cli_nonsense_is_exit_2(setting, fragment):
    _cli_refuses("run", "hao_chen_2015", "--set", setting, fragment=fragment)


def test_cli_strip_width_is_exit_2():
    _cli_refuses("run", "rectangular_strip", "--set", "beam.width=1e300", fragment="beam.width")


def test_every_shipped_scenario_still_loads():
    for name in scenario.list_scenarios():
        scenario.load(name)


def test_bounds_have_reasons():
    for key, (low, high, why) in scenario._BOUNDS.items():
        assert low < high and why, key
