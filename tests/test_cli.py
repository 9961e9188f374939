"""The command line's contracts: JSON output, exit codes, one-line errors without tracebacks."""

import json

import pytest

from crossval.result import CHANNELS

from conftest import cli as _cli


def test_run_json_contract():
    proc = _cli("run", "hao_chen_2015", "--engine", "fem", "--json", "--set", "beam.tip_mass=0.03")
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert data["scenario"] == "hao_chen_2015" and data["engine"] == "fem"
    assert isinstance(data["settings"], dict) and data["wall_time_s"] > 0
    for channel in CHANNELS:
        peak = data["peaks"][channel]
        assert peak["abs"] == pytest.approx(abs(peak["value"])) and 0 <= peak["time"] <= 0.05


def test_run_writes_csv(tmp_path):
    path = tmp_path / "drop.csv"
    proc = _cli("run", "hao_chen_2015", "--csv", str(path))
    assert proc.returncode == 0, proc.stderr
    import pandas as pd

    frame = pd.read_csv(path, comment="#")
    assert list(frame.columns)[1:] == [f"{c} [{u}]" for c, (u, _) in CHANNELS.items()]
    assert len(frame) > 1000


def test_modes_json():
    proc = _cli("modes", "hao_chen_2015", "--json")
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert len(data["frequencies_hz"]) == 5 and len(data["analytic_hz"]) == 5
    assert data["frequencies_hz"][0] == pytest.approx(195.631, rel=1e-5)


def test_list_names_scenarios_and_engines():
    proc = _cli("list")
    assert proc.returncode == 0
    assert "hao_chen_2015" in proc.stdout and "fem" in proc.stdout and "ifdm" in proc.stdout


@pytest.mark.parametrize("args, fragment", [
    (("run", "hao_chen_2015", "--set", "beam.tip_mas=0.03"), "did you mean 'beam.tip_mass'"),
    (("run", "hao_chen_2015", "--set", "beam.length=-1"), "beam.length: must be > 0"),
    (("run", "hao_chen_2015", "--set", "beam.radius=abc"), "beam.radius: expected a number"),
    (("run", "hao_chen_2015", "--set", "cushion.contact=sticky"), "cushion.contact"),
    (("run", "hao_chen_2015", "--set", "nonsense"), "expected KEY=VALUE"),
    (("run", "no_such_scenario"), "unknown scenario"),
    (("run", "/nonexistent/x.toml"), "scenario file not found"),
    (("run", "hao_chen_2015", "--engine", "mujuco"), "unknown engine 'mujuco'"),
    (("run", "hao_chen_2015", "--opt", "n_elements=0"), "fem.n_elements"),
    (("run", "hao_chen_2015", "--opt", "n_elemnts=8"), "did you mean 'n_elements'"),
    (("run", "hao_chen_2015", "--bogus"), "unrecognized arguments"),
    (("run", "hao_chen_2015", "--engine", "ifdm", "--opt", "dt=1e-30"), "ifdm.dt: 1e-30 s over 0.05 s is 5e+28 steps"),
    # runs that cannot finish, cannot fit or cannot mean anything are refused before they start
    (("run", "hao_chen_2015", "--opt", "dt=1"), "fem.dt: 1 s does not resolve the first beam period"),
    (("run", "hao_chen_2015", "--set", "drop.duration=150"), "GiB"),
    (("run", "hao_chen_2015", "--opt", "n_elements=2000"), "fem.n_elements: 2000 is more than 500"),
    (("run", "hao_chen_2015", "--set", "beam.radius=50"), "not a slender beam"),
    (("run", "hao_chen_2015", "--set", "drop.height=5e4"), "times the beam length"),
    (("run", "hao_chen_2015", "--set", "beam.radius=1e15"), "beam.radius: 1e+15 is outside [0, 100]"),
    (("run", "hao_chen_2015", "--set", "drop.duration=1e-300"), "at least 100 are needed"),
    (("run", "hao_chen_2015", "--set", "beam.youngs_modulus=1e-320"), "beam.youngs_modulus"),
    (("run", "hao_chen_2015", "--engine", "ifdm", "--opt", "n_segments=1"), "ifdm.n_segments"),
    (("modes", "hao_chen_2015", "--count", "0"), "--count: must be >= 1"),
    (("bench", "--repeats", "0"), "--repeats: must be >= 1"),
    (("compare", "hao_chen_2015", "--engines", "ifdm", "--opt", "links=3"), "expected ENGINE.KEY=VALUE"),
    (("--max-steps", "-1", "list"), "--max-steps: must be a positive number"),
])
def test_bad_input_is_one_line_exit_2(args, fragment):
    proc = _cli(*args)
    assert proc.returncode == 2
    assert fragment in proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1, proc.stderr


def test_malformed_toml_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[main_body\nmass = 10\n")
    proc = _cli("run", str(bad))
    assert proc.returncode == 2 and "malformed TOML" in proc.stderr and "Traceback" not in proc.stderr


def test_shipped_scenarios_are_found_from_any_directory(tmp_path, monkeypatch):
    """After pip install, scenario names resolve against the package, not the working directory (read when a name
    is resolved, Path.cwd(), so changing it in this process is what another directory's shell would do)."""
    monkeypatch.chdir("/")
    proc = _cli("run", "hao_chen_2015", "--json", "--no-uncertainty")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["scenario"] == "hao_chen_2015"
    monkeypatch.chdir(tmp_path)
    listing = _cli("list")
    assert listing.returncode == 0 and "tip_mass_40g" in listing.stdout and "shipped" in listing.stdout


def test_run_json_carries_uncertainty_and_warnings():
    """A reference engine's peaks come with u_num (GCI); a 0.5 kg tip mass on the linear fem warns."""
    proc = _cli("run", "hao_chen_2015", "--json", "--set", "beam.tip_mass=0.5")
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert set(data["uncertainty"]) >= {"tip_rel_disp", "tip_rel_acc", "root_stress"}
    assert 0 < data["uncertainty"]["root_stress"] < 1e-3 * data["peaks"]["root_stress"]["abs"]
    codes = {w["code"] for w in data["warnings"]}
    assert {"large-deflection", "beyond-elastic-limit", "outside-validated-range"} <= codes
    assert "warning [large-deflection]" in proc.stderr
