"""Every mistake of a scenario file in one run, one line each naming the key (issue 25); keys the chosen cushion
law does not use are not required (``k0``/``e`` with a curve)."""

from __future__ import annotations

import pytest

from crossval import scenario
from crossval.errors import ScenarioError, ScenarioErrors

from conftest import cli

FIVE = '''extends = "hao_chen_2015"
colour = "red"
[main_body]
mas = 10
[beam]
length = -0.1
radius = "3 mm"
[drop]
height = true
'''


def test_five_mistakes_give_five_lines(tmp_path):
    path = tmp_path / "five.toml"
    path.write_text(FIVE)
    with pytest.raises(ScenarioErrors) as info:
        scenario.load(str(path))
    keys = ["'colour'", "'main_body.mas'", "beam.length", "beam.radius", "drop.height"]
    assert len(info.value.problems) == 5
    assert all(any(key in p for p in info.value.problems) for key in keys), info.value.problems
    proc = cli("check", str(path))
    lines = proc.stderr.splitlines()
    assert proc.returncode == 2 and len(lines) == 5 and all(line.startswith("error: ") for line in lines)
    assert "did you mean 'main_body.mass'" in proc.stderr


#: five more, of kinds the checks of a whole section used to hold back until every section was right: a choice
#: (contact, extrapolate) is checked with its key, a tube's missing inner radius with the beam's keys
CHOICES = '''extends = "hao_chen_2015"
[cushion]
contact = "sideways"
extrapolate = "quadratic"
[beam]
section = "tube"
outer_radius = 0.003
tip_mass = "heavy"
[drop]
duration = 0
'''


def test_choices_and_section_keys_are_named_with_the_rest(tmp_path):
    path = tmp_path / "choices.toml"
    path.write_text(CHOICES)
    proc = cli("check", str(path))
    lines = proc.stderr.splitlines()
    assert proc.returncode == 2 and len(lines) == 5 and all(line.startswith("error: ") for line in lines), lines
    for key in ("cushion.contact", "cushion.extrapolate", "beam.tip_mass", "beam.inner_radius", "drop.duration"):
        assert any(line.startswith(f"error: {key}:") for line in lines), (key, lines)


def test_one_mistake_is_still_one_line(tmp_path):
    path = tmp_path / "one.toml"
    path.write_text('extends = "hao_chen_2015"\n[beam]\nlength = -0.1\n')
    with pytest.raises(ScenarioError) as info:
        scenario.load(str(path))
    assert not isinstance(info.value, ScenarioErrors) and str(info.value) == "beam.length: must be > 0, got -0.1"


def test_a_curve_needs_no_k0_or_e(tmp_path):
    (tmp_path / "foam.csv").write_text("compression_m,force_N\n0.002,600\n0.004,1200\n0.05,3000\n")
    (tmp_path / "foam.toml").write_text(
        '[main_body]\nmass = 2\n[cushion]\ncurve = "foam.csv"\ncontact = "unilateral"\n'
        "[beam]\nlength = 0.1\ndensity = 7850\nyoungs_modulus = 2e11\ntip_mass = 0.02\nallowable_stress = 1.5e8\n"
        "radius = 0.003\n[drop]\nheight = 0.3\ngravity = 9.81\nduration = 0.05\n")
    scn = scenario.load(str(tmp_path / "foam.toml"))
    assert scn.cushion.k0 == pytest.approx(600 / 0.002) and scn.cushion.e == 0.0  # the curve's first slope
    assert scn.cushion.force(0.004) == pytest.approx(1200.0)  # the curve is the law
    assert cli("check", str(tmp_path / "foam.toml")).returncode == 0
    # without a curve they are required, each named
    (tmp_path / "cubic.toml").write_text((tmp_path / "foam.toml").read_text().replace('curve = "foam.csv"\n', ""))
    with pytest.raises(ScenarioErrors) as info:
        scenario.load(str(tmp_path / "cubic.toml"))
    assert {p.split("'")[1] for p in info.value.problems} == {"cushion.k0", "cushion.e"}


def test_keys_the_model_does_not_use_are_warnings_naming_them(tmp_path):
    """Set in the file itself and not used by its model: a warning line each on check (exit 0), in its JSON too;
    what the file inherits through extends is not the file's doing and is not named."""
    import json

    (tmp_path / "foam.csv").write_text("0.002,600\n0.004,1200\n0.05,3600\n")
    (tmp_path / "curve.toml").write_text('extends = "hao_chen_2015"\n[cushion]\ncurve = "foam.csv"\nk0 = 5e4\n')
    (tmp_path / "pulse.toml").write_text('extends = "shock_half_sine"\n[cushion]\ne = 5e8\n[drop]\nheight = 2.0\n')
    proc = cli("check", str(tmp_path / "curve.toml"))
    warnings = [line for line in proc.stderr.splitlines() if line.startswith("warning:")]
    assert proc.returncode == 0 and warnings == ["warning: cushion.k0: not used with a curve (the curve is the law)"]
    proc = cli("check", str(tmp_path / "pulse.toml"), "--json")
    unused = json.loads(proc.stdout)["unused_keys"]
    assert proc.returncode == 0 and [u.split(":")[0] for u in unused] == ["cushion.e", "drop.height"], unused
    assert scenario.unused_keys(scenario.load("shock_half_sine")) == []  # its cushion is hao_chen_2015's
    assert scenario.unused_keys(scenario.load("tabulated_cushion")) == []
