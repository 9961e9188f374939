"""Declared capabilities: ``Engine.supports(scenario)`` says, without running anything, whether an engine models
every feature a scenario uses, and says it exactly as the engine's run-time refusal does.

How the agreement with the runs is checked without running every drop (the full runs are the matrix of
``tests/test_engines.py`` and ``tests/test_baselines.py``, which now ask ``supports()`` first and so fail, not
skip, should a run raise UnsupportedScenario where ``supports()`` said yes):

- where ``supports()`` says no, the engine's own ``_run`` is called directly (past ``Engine.run``'s declared check):
  it must raise UnsupportedScenario with the same text; this is cheap, the refusal comes while the model is built,
  before any step;
- where it says yes, the engine's validation path (``resolve_settings``) must not refuse, nor must the model
  build that holds the only run-time refusal (``mujoco-native``'s cushion, ``drop_spec(..., cushion="native")``),
  and no other module raises UnsupportedScenario (checked on the source).
"""

import re
from pathlib import Path

import pytest

from crossval import engines, scenario
from crossval.engines.base import FEATURES, Capabilities, Engine, lacking, scenario_features
from crossval.errors import UnsupportedScenario

SCENARIOS = [f.name for f in scenario.scenario_files()]
PAIRS = [(e, s) for e in engines.names() for s in SCENARIOS]


@pytest.mark.parametrize("engine_name, scenario_name", PAIRS)
def test_supports_agrees_with_the_run_time_refusal(engine_name, scenario_name):
    engine = engines.get(engine_name)
    ok, reason = engine.availability()
    if not ok:
        pytest.skip(f"{engine_name} unavailable: {reason}")
    scn = scenario.load(scenario_name)
    supported, why = engine.supports(scn)
    assert isinstance(supported, bool) and isinstance(why, str)
    if not supported:
        assert why and "\n" not in why, f"{engine_name}: the reason must be one line: {why!r}"
        settings = engine.resolve_settings(scn)
        with pytest.raises(UnsupportedScenario) as raised:
            engine._run(scn, settings)  # the run-time refusal itself (defence in depth), past Engine.run's check
        assert str(raised.value) == why
        with pytest.raises(UnsupportedScenario) as raised:
            engine.run(scn)
        assert str(raised.value) == why
        outcome = engines.run_safely(engine_name, scn)
        assert outcome.unsupported and outcome.error == f"not supported: {why}"
        return
    assert why == ""
    settings = engine.resolve_settings(scn)  # the validation path does not refuse
    if engine_name == "mujoco-native":
        from crossval.engines.mujoco.chain import drop_spec

        drop_spec(scn, settings, cushion="native")  # the model build, where its run would refuse


def test_only_declared_refusals_are_raised():
    """Every UnsupportedScenario raised in crossval carries a declared reason (``supports`` / ``refusal``): the
    run-time refusals cannot say something ``supports()`` does not."""
    root = Path(engines.__file__).parents[1]
    raising = {}
    for path in root.rglob("*.py"):
        for line in path.read_text().splitlines():
            if re.search(r"raise UnsupportedScenario\(", line):
                raising.setdefault(str(path.relative_to(root)), []).append(line.strip())
    assert set(raising) == {"engines/base.py", "engines/mujoco/common.py", "engines/mujoco/rollout.py"}, raising
    assert all(lines == ["raise UnsupportedScenario(why)"] or lines == ["raise UnsupportedScenario(reason)"]
               for lines in raising.values()), raising


def test_mujoco_native_refuses_a_curve_and_a_viscous_cushion():
    native = engines.get("mujoco-native")
    caps = native.CAPABILITIES
    assert set(FEATURES) - set(caps.features) == {"cushion-curve", "cushion-damping"}
    base = scenario.load("hao_chen_2015")
    assert native.supports(base) == (True, "")
    viscous = base.with_overrides({"cushion.damping": 10.0})
    ok, why = native.supports(viscous)
    assert not ok and why.startswith("mujoco-native: MuJoCo's polynomial spring is k0 y + e y^3 only")
    # under a prescribed pulse the cushion is not part of the model: nothing to refuse
    assert "cushion-damping" not in scenario_features(
        viscous.with_overrides({"excitation.kind": "half-sine", "excitation.peak": 500.0,
                                "excitation.duration": 0.002}))


def test_scenario_features_of_the_shipped_scenarios():
    features = {name: scenario_features(scenario.load(name)) for name in ("hao_chen_2015", "tabulated_cushion",
                                                                           "damped_drop", "shock_half_sine")}
    assert features["hao_chen_2015"] == ()
    assert "cushion-curve" in features["tabulated_cushion"]
    assert {"cushion-damping", "beam-damping"} <= set(features["damped_drop"])
    assert features["shock_half_sine"] == ("prescribed-pulse",)


def test_a_declared_lack_without_a_reason_gets_one_naming_the_feature():
    class Undamped(Engine):
        name = "undamped"
        CAPABILITIES = Capabilities("linear", features=lacking("beam-damping"))

    ok, why = Undamped().supports(scenario.load("damped_drop"))
    assert not ok and why == f"undamped: does not model {FEATURES['beam-damping']}"
    assert Undamped().supports(scenario.load("hao_chen_2015")) == (True, "")


def test_capabilities_refuse_unknown_or_contradictory_features():
    with pytest.raises(ValueError, match="unknown scenario features"):
        Capabilities("linear", features=("cushion-curve", "magnetism"))
    with pytest.raises(ValueError, match="both modelled and refused"):
        Capabilities("linear", refusals={"cushion-curve": "no"})
