"""What ``run`` and ``srs`` say to a person (issue 25): the sign convention, the cushion's compression (not the
window's end), the root stress against the allowable with its margin, the SRS in g on request."""

from __future__ import annotations

import json

import numpy as np
import pytest

from crossval import scenario

from conftest import cli, default_run


def test_run_says_the_compression_and_the_margin():
    proc = cli("run", "physical_drop", "--json", "--no-uncertainty")
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    result = default_run("fem", "physical_drop")
    y1 = result["main_disp"]
    # the body rebounds: main_disp's largest magnitude is not the compression, the largest positive value is
    assert doc["compression"]["value"] == pytest.approx(float(y1.max()), rel=1e-12)
    allowable = scenario.load("physical_drop").beam.allowable_stress
    peak = float(np.abs(result["root_stress"]).max())
    assert doc["stress"]["allowable_pa"] == allowable
    assert doc["stress"]["margin"] == pytest.approx(1 - peak / allowable, rel=1e-12)
    text = cli("run", "physical_drop", "--no-uncertainty").stdout
    assert "downward positive" in text and "cushion compression" in text and "margin" in text


def test_a_prescribed_pulse_has_no_cushion_compression():
    doc = json.loads(cli("run", "shock_half_sine", "--json", "--no-uncertainty").stdout)
    assert "compression" not in doc and doc["stress"]["margin"] < 1


def test_srs_in_g_is_the_si_spectrum_over_g0():
    argv = ["srs", "hao_chen_2015", "--opt", "n_elements=4", "--low", "100", "--high", "150"]
    si = json.loads(cli(*argv, "--json").stdout)["maximax"]
    rows = [line.split() for line in cli(*argv, "--units", "g").stdout.splitlines()[1:]]
    assert all(row[3] == "g" for row in rows)
    assert np.allclose([float(row[2]) for row in rows], np.array(si) / 9.80665, rtol=1e-4)  # 5 printed digits


@pytest.mark.parametrize("args, named", [(["--high", "1e300"], "--high"), (["--low", "0"], "--low"),
                                          (["--high", "nan"], "--high"), (["--low", "100", "--high", "50"], "--low")])
def test_srs_frequency_limits_are_refused_before_the_run(args, named):
    """A band no drop can have (past 1 MHz, empty, not a number) is bad input: one line, exit 2, no run (it printed
    11,920 lines of 1e300 Hz)."""
    proc = cli("srs", "hao_chen_2015", *args)
    assert proc.returncode == 2 and proc.stderr.startswith(f"error: {named}") and proc.stderr.count("\n") == 1, \
        proc.stderr
    assert proc.stdout == ""


def test_srs_stops_at_the_records_nyquist_frequency():
    proc = cli("srs", "hao_chen_2015", "--high", "1e5")
    assert proc.returncode == 0 and "Nyquist" in proc.stderr, proc.stderr
    highest = float(proc.stdout.splitlines()[-1].split()[0])
    assert highest < 5e4 + 1, highest  # the fem record's samples, ~1e-5 s apart
