"""Every engine against the reference of its own beam kinematics on every shipped scenario, at its defaults,
holds its claimed accuracy (the report's "claim held"; the numbers and their reasons are the engine's
``TOLERANCES``), except where a claim is known broken (:data:`KNOWN_BROKEN`, measured, and the report shows it);
and the protocol every engine declares. The verdict at the user's requirement is not what this checks.

A geometrically nonlinear simulator is judged against ``fem-nl``, a linear method against ``fem``: on the
large-deflection scenarios the two references differ by the linear theory's model-form error (0.2-0.8 %), which
no engine should be blamed or credited for.  The longest drops (``conftest.LONG_DROPS``) run with ``-m slow`` and
in CI.
"""

import pytest

from crossval import engines, scenario
from crossval.compare import compare
from crossval.engines.base import KINEMATICS
from crossval.result import CHANNELS, COMPARED

from conftest import MATRIX, default_run, matrix_case

ENGINES = [n for n in engines.names() if not engines.get(n).CAPABILITIES.reference]

#: (engine, scenario) -> channels whose claim is broken at the defaults, measured (the scenario files' comments):
#: until issue 23 those scenarios widened the claim to the measurement x 1.25; now the report says "claim broken"
KNOWN_BROKEN = {
    ("mujoco-flex", "tabulated_cushion"): {"tip_rel_acc"},  # 2.03 %, claim 1 %
    ("mujoco-flex", "physical_drop"): {"tip_rel_acc"},  # +9.0 % at the second impact, claim 1 %
}


def _available(name):
    ok, reason = engines.get(name).availability()
    if not ok:
        pytest.skip(f"{name} unavailable: {reason}")


@pytest.mark.parametrize("scenario_name, engine_name",
                         [matrix_case(s, e) for e in ENGINES for s in scenario.shipped_scenarios()])
@MATRIX
def test_engine_holds_its_claims_against_its_reference(engine_name, scenario_name):
    _available(engine_name)
    reference = engines.reference_for(engine_name)
    scn = scenario.load(scenario_name)
    supported, why = engines.get(engine_name).supports(scn)
    if not supported:  # declared: nothing is run to learn it
        pytest.skip(f"not supported: {why}")
    result = default_run(engine_name, scenario_name)
    pair = compare(default_run(reference, scenario_name), result, scn.tolerances, channels=COMPARED)
    known = KNOWN_BROKEN.get((engine_name, scenario_name), set())
    failing = {c: f"{100 * v.peak_error:.3f} % > {100 * v.claim.rel:.2f} %" for c, v in pair.channels.items()
               if not v.claim_held and c not in known}
    assert not failing, f"{engine_name} vs {reference} on {scenario_name}: {failing}"
    assert set(pair.broken_claims) >= known, f"now held, drop them from KNOWN_BROKEN: {known - set(pair.broken_claims)}"


@pytest.mark.parametrize("engine_name", engines.names())
def test_engine_declares_the_protocol(engine_name):
    engine = engines.get(engine_name)
    caps = engine.CAPABILITIES
    assert caps.kinematics in KINEMATICS and set(caps.channels) <= set(CHANNELS)
    assert engine.description and engine.SETTINGS and all(s.meaning for s in engine.SETTINGS.values())
    assert {"quick", "full"} <= set(engine.LADDERS), "a refinement ladder for the convergence study"
    if not caps.reference:
        for channel in COMPARED:
            assert engine.TOLERANCES[channel].reason, f"{engine_name}: the reason for its {channel} tolerance"
    else:
        assert engine.FORMAL_ORDER and engine.converged_settings(scenario.load("hao_chen_2015"))
    assert engines.REFERENCES[caps.kinematics] in engines.names()
