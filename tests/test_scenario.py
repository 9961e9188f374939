"""Scenario loading, overrides and every bad-input case (one line naming the key, exit 2)."""

import numpy as np
import pytest

from crossval import scenario
from crossval.errors import ScenarioError


def test_baseline_matches_physics_table(baseline):
    assert baseline.main_body.mass == 10.0
    assert baseline.cushion.k0 == 1.0e4 and baseline.cushion.e == 7.2e7
    assert baseline.cushion.contact == "bilateral" and baseline.coupling == "two-way"
    assert baseline.beam.tip_mass == 0.02 and baseline.beam.allowable_stress == 150e6
    assert baseline.drop.duration == 0.05
    assert baseline.drop.impact_velocity == pytest.approx((2 * 9.81 * 0.6) ** 0.5, rel=1e-15)


def test_every_shipped_scenario_loads():
    names = scenario.list_scenarios()
    assert "hao_chen_2015" in names
    for name in names:
        assert scenario.load(name).name == name


def test_overrides_apply_and_validate(baseline):
    changed = baseline.with_overrides({"beam.tip_mass": 0.03, "cushion.e": 5e8})
    assert changed.beam.tip_mass == 0.03 and changed.cushion.e == 5e8
    assert baseline.beam.tip_mass == 0.02  # frozen: the original is untouched
    assert scenario.parse_override("cushion.contact=unilateral") == ("cushion.contact", "unilateral")
    assert scenario.parse_override("beam.tip_mass=3e-2") == ("beam.tip_mass", 0.03)


@pytest.mark.parametrize("override, fragment", [
    ({"beam.tip_mas": 0.03}, "did you mean 'beam.tip_mass'"),
    ({"beam.length": -0.1}, "beam.length: must be > 0"),
    ({"main_body.mass": 0}, "main_body.mass: must be > 0"),
    ({"beam.tip_mass": -1e-3}, "beam.tip_mass: must be >= 0"),
    ({"beam.radius": "thin"}, "beam.radius: expected a number"),
    ({"cushion.contact": "sticky"}, "cushion.contact: must be one of bilateral, unilateral"),
    ({"coupling": "three-way"}, "coupling: must be one of two-way, one-way"),
    ({"drop.gravity_during_impact": 1}, "expected true or false"),
])
def test_bad_overrides_name_the_key(baseline, override, fragment):
    with pytest.raises(ScenarioError, match=fragment.replace("(", r"\(")):
        baseline.with_overrides(override)


def test_missing_key_and_malformed_file(tmp_path):
    text = (scenario.MODELS_DIR / "hao_chen_2015.toml").read_text()
    missing = tmp_path / "missing.toml"
    missing.write_text(text.replace("k0 = 1.0e4", ""))
    with pytest.raises(ScenarioError, match="missing key 'cushion.k0'"):
        scenario.load(str(missing))
    broken = tmp_path / "broken.toml"
    broken.write_text(text.replace("[cushion]", "[cushion"))
    with pytest.raises(ScenarioError, match="malformed TOML"):
        scenario.load(str(broken))
    with pytest.raises(ScenarioError, match="scenario file not found"):
        scenario.load(str(tmp_path / "nowhere.toml"))
    with pytest.raises(ScenarioError, match="did you mean 'hao_chen_2015'"):
        scenario.load("hao_chen_2016")


# ---------------------------------------------------------------------------------------- where scenarios come from

def test_variants_hold_only_their_differences():
    """Every shipped variant extends the baseline and writes only keys whose values differ from it."""
    import tomllib

    base = scenario.to_dict(scenario.load("hao_chen_2015"))
    for name in scenario.shipped_scenarios():
        if name == "hao_chen_2015":
            continue
        own = tomllib.loads((scenario.MODELS_DIR / f"{name}.toml").read_text())
        assert own.get("extends") == "hao_chen_2015", name
        written = [(s, k, v) for s in ("main_body", "cushion", "beam", "drop") for k, v in own.get(s, {}).items()]
        assert written and all(base[s][k] != v for s, k, v in written), (name, written)
        data = scenario.to_dict(scenario.load(name))
        assert data["name"] == name and data["group"] != base["group"]  # own keys are not inherited


def test_extends_by_path_and_by_name_from_a_user_folder(tmp_path):
    (tmp_path / "soft.toml").write_text('extends = "hao_chen_2015"\n[cushion]\ne = 2e7\n')
    (tmp_path / "softer.toml").write_text('extends = "soft.toml"\n[beam]\ntip_mass = 0.03\n')
    softer = scenario.load(str(tmp_path / "softer.toml"))
    assert softer.cushion.e == 2e7 and softer.beam.tip_mass == 0.03 and softer.beam.length == 0.1
    assert softer.name == "softer"


def test_bad_extends_is_one_line(tmp_path):
    (tmp_path / "a.toml").write_text('extends = "b.toml"\n')
    (tmp_path / "b.toml").write_text('extends = "a.toml"\n')
    with pytest.raises(ScenarioError, match="extends: cycle a -> b -> a"):
        scenario.load(str(tmp_path / "a.toml"))
    (tmp_path / "c.toml").write_text('extends = "no_such_scenario"\n')
    with pytest.raises(ScenarioError, match="extends: unknown scenario 'no_such_scenario'"):
        scenario.load(str(tmp_path / "c.toml"))
    (tmp_path / "d.toml").write_text('extends = 3\n')
    with pytest.raises(ScenarioError, match="extends: expected a scenario name"):
        scenario.load(str(tmp_path / "d.toml"))


def test_a_local_models_folder_is_listed_beside_the_shipped_ones(tmp_path, monkeypatch):
    local = tmp_path / "models"
    local.mkdir()
    # a local file of a shipped name may extend the shipped one (never itself)
    (local / "hao_chen_2015.toml").write_text('extends = "hao_chen_2015"\n[beam]\ntip_mass = 0.05\n')
    (local / "mine.toml").write_text('extends = "hao_chen_2015"\n[drop]\nheight = 1.0\n')
    (local / "broken.toml").write_text("[cushion")
    monkeypatch.chdir(tmp_path)
    files = {f.name: f for f in scenario.scenario_files()}
    assert set(scenario.shipped_scenarios()) <= set(files) and {"mine", "broken"} <= set(files)
    assert files["hao_chen_2015"].origin == "local models/" and files["hao_chen_2015"].shadows
    assert scenario.load("hao_chen_2015").beam.tip_mass == 0.05  # the local one wins, and says so:
    assert any("shadows" in note for note in scenario.shadow_notes())
    assert scenario.load("tip_mass_10g").beam.tip_mass == 0.01  # the shipped variants still load
    with pytest.raises(ScenarioError, match="malformed TOML"):
        scenario.load("broken")


def test_scenario_names_are_identifiers(tmp_path):
    for bad in ("/some/dir/x", 'with"quote', "a b"):
        (tmp_path / "s.toml").write_text(f'extends = "hao_chen_2015"\nname = {bad!r}\n'.replace("'", '"')
                                         if '"' not in bad else "extends = \"hao_chen_2015\"\nname = 'with\"quote'\n")
        with pytest.raises(ScenarioError, match="is not a scenario name"):
            scenario.load(str(tmp_path / "s.toml"))


def test_every_package_is_installed():
    """pyproject.toml lists the packages (the shipped scenarios are mapped in): none may be forgotten."""
    import tomllib
    from pathlib import Path

    root = Path(scenario.__file__).resolve().parent
    if not (root.parent / "pyproject.toml").is_file():
        pytest.skip("not a source checkout: the installed package is what it is")
    listed = set(tomllib.loads((root.parent / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(root.parent).parts) for p in root.rglob("__init__.py")}
    assert found <= listed, found - listed


@pytest.mark.parametrize("contact, extrapolate", [("unilateral", "none"), ("bilateral", "linear")])
def test_the_per_step_cushion_law_is_the_array_law_bit_for_bit(contact, extrapolate):
    """A simulator's force law calls Cushion.force with one state (plain floats, no numpy); the report's and the
    solvers' arrays go through scipy's PPoly: the two paths must give the same bits (the curve's knots, its ends,
    random points, both signs, beyond the end where it continues)."""
    scn = scenario.load("tabulated_cushion").with_overrides(
        {"cushion.contact": contact, "cushion.extrapolate": extrapolate, "cushion.damping": 3.0})
    cushion = scn.cushion
    end = cushion.curve_table[-1][0]
    knots = [x for x, _ in cushion.curve_table]
    points = np.r_[knots, -np.array(knots), np.random.default_rng(7).uniform(-end, end, 2000), 0.0, -0.0]
    if extrapolate == "linear":
        points = np.r_[points, 1.5 * end, -2.0 * end]
    velocities = (-1.3, 0.0, 0.7)
    for v in velocities:
        scalar = [cushion.force(float(y), v) for y in points]
        array = cushion.force(points, np.full(points.size, v))
        assert all(type(f) is float for f in scalar)
        np.testing.assert_array_equal(np.array(scalar), array)
    scalar_stiffness = [cushion._curve_at(float(x), 1) for x in np.linspace(0.0, end, 501)]
    np.testing.assert_array_equal(scalar_stiffness, cushion._interpolant(np.linspace(0.0, end, 501), 1))
