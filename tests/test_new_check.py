"""``crossval new`` writes a file that reproduces the scenario it starts from (a twin of the loader's own view of
it); ``crossval check`` validates a file and its closed-form estimates agree with independent computations and,
to the factor it states, with a run."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from crossval import output, scenario

from conftest import cli, default_run


def _physics(scn) -> dict:
    data = scenario.to_dict(scn)
    for key in ("name", "description", "group"):
        data.pop(key, None)
    data["cushion"].pop("curve", None)  # the template names it by its absolute path; its rows must be the same
    return data


@pytest.mark.parametrize("like", ["hao_chen_2015", "tabulated_cushion", "rectangular_strip", "shock_half_sine"])
def test_new_reproduces_the_scenario_it_starts_from(tmp_path, monkeypatch, like):
    monkeypatch.chdir(tmp_path)
    proc = cli("new", "mine", "--like", like)
    assert proc.returncode == 0, proc.stderr
    written = scenario.load(str(tmp_path / "mine.toml"))
    assert _physics(written) == _physics(scenario.load(like))
    text = (tmp_path / "mine.toml").read_text()
    assert all(f"\n{key.split('.')[-1]} = " in text for key in scenario.known_keys() if key not in ("name", "group"))


def test_new_refuses_to_overwrite_or_a_bad_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "taken.toml").write_text("x = 1\n")
    for name, said in (("taken", "exists"), ("a b", "not a scenario name"), ("my.product", "not a scenario name")):
        proc = cli("new", name)
        assert proc.returncode == 2 and said in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr
    assert (tmp_path / "taken.toml").read_text() == "x = 1\n"


def test_check_estimates_against_independent_numbers():
    proc = cli("check", "hao_chen_2015", "--json")
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert doc["schema"] == output.SCHEMA and doc["command"] == "check" and doc["valid"]
    est = doc["estimates"]
    scn = scenario.load("hao_chen_2015")
    m, k0, e, g, h = scn.main_body.mass, scn.cushion.k0, scn.cushion.e, scn.drop.gravity, scn.drop.height
    assert est["impact_velocity_m_s"] == pytest.approx(math.sqrt(2 * g * h), rel=1e-14)
    # e A^4 / 4 + k0 A^2 / 2 = m g H, solved here as a quadratic in A^2 by numpy
    a2 = max(np.roots([e / 4, k0 / 2, -m * g * h]).real)
    assert est["compression_m"] == pytest.approx(math.sqrt(a2), rel=1e-12)
    assert est["peak_deceleration_m_s2"] == pytest.approx((k0 * math.sqrt(a2) + e * a2 ** 1.5) / m, rel=1e-12)
    b = scn.beam
    r, area, inertia = b.radius, math.pi * b.radius**2, math.pi * b.radius**4 / 4
    ei, rho_a = b.youngs_modulus * inertia, b.density * area
    assert est["static_deflection_m"] == pytest.approx(g * (b.tip_mass * b.length**3 / 3 + rho_a * b.length**4 / 8)
                                                       / ei, rel=1e-12)
    assert est["slenderness"] == pytest.approx(b.length / r, rel=1e-14)
    assert doc["engines"]["fem"]["models_it"] and doc["engines"]["mujoco-native"]["models_it"]  # the cubic law


@pytest.mark.parametrize("name", ["hao_chen_2015", "tip_mass_10g", "cushion_e_1000", "shock_half_sine"])
def test_the_quasi_static_stress_is_the_order_of_the_answer(name):
    """The stated order: the run's peak root stress within a factor 2 above (a short impact's amplification) and
    not far below (a long one follows quasi-statically) the estimate."""
    from crossval.reference.limits import estimates

    estimate = estimates(scenario.load(name))["quasi_static_stress_pa"]
    peak = np.abs(default_run("fem", name)["root_stress"]).max()
    assert 0.8 < peak / estimate < 2.0, peak / estimate


def test_check_refuses_a_broken_file_in_one_line(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('extends = "hao_chen_2015"\n[beam]\nlength = -1\n')
    proc = cli("check", str(path))
    assert proc.returncode == 2 and "beam.length" in proc.stderr and proc.stderr.count("\n") == 1, proc.stderr


def test_check_of_a_pulse_names_the_pulses_figures_not_the_cushions():
    """Under a prescribed pulse the cushion and the drop height are not used: the lines say pulse, velocity change
    and travel (``estimates``' values for a pulse), never a cushion compression or an impact velocity."""
    proc = cli("check", "shock_half_sine")
    assert proc.returncode == 0, proc.stderr
    for line in ("pulse frequency 1 / (2 T)", "velocity change", "table travel in the pulse", "pulse peak",
                 "frequency ratio f1 / f_pulse"):
        assert line in proc.stdout, line
    assert "cushion compression" not in proc.stdout and "impact velocity" not in proc.stdout
    assert "cushion compression" in cli("check", "hao_chen_2015").stdout
