"""Drake engines: the model Drake parses, its modes, and the twin that a discrete Drake plant and MuJoCo's Euler are.

Tolerances and where they come from:
- ``drake-discrete`` against ``mujoco`` at the same step: both advance the same chain (the in-house calibration)
  by semi-implicit Euler with explicit springs and implicit joint damping, so they agree to round-off; measured
  <= 3e-13 relative on the paper's drop and 1.3e-13 on cushion_e_1000 (undamped), the bound 1e-9 leaves the
  room of the different orders of summation over 16,700 steps;
- the linearised plant's frequencies against the in-house chain's (same M and K, the plant's by central
  differences of its forward dynamics at 1e-6 rad: O(1e-12) geometric error): 1e-7;
- the first two against the analytic beam under ``f1f2-matched`` (what the rule matches): 1e-7;
- the exported SDFormat loads into a plant alone with the joints, springs and masses the engine builds: exact.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("pydrake", reason="drake is not installed: Drake engine tests skipped (pip install drake)")

from crossval import engines, scenario  # noqa: E402
from crossval.engines.drake import DrakeDiscreteEngine, DrakeEngine, sdformat  # noqa: E402
from crossval.errors import SettingsError  # noqa: E402
from crossval.reference import chain as chain_model  # noqa: E402
from crossval.reference.modes import analytic_frequencies  # noqa: E402
from crossval.result import COMPARED  # noqa: E402
from crossval.testing import check_engine  # noqa: E402

from conftest import check_runs_without  # noqa: E402

SAME_SCHEME = 1e-9


@pytest.mark.parametrize("engine_class", [DrakeEngine, DrakeDiscreteEngine], ids=["drake", "drake-discrete"])
def test_each_engine_meets_the_protocol(engine_class):
    check_engine(engine_class)


def test_the_exported_model_is_the_plant_that_runs(tmp_path, baseline):
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.multibody.tree import ForceElementIndex, RevoluteSpring

    engine = engines.get("drake")
    (path,) = engine.export_model(baseline, tmp_path)
    assert path.name == "hao_chen_2015.drake.sdf" and path.read_text() == sdformat(baseline, engine.DEFAULTS)
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModels(str(path))
    plant.Finalize()
    links = engine.DEFAULTS["links"]
    calibration = chain_model.calibrate(baseline.beam, links, engine.DEFAULTS["stiffness_rule"], False)
    elements = [plant.get_force_element(ForceElementIndex(i)) for i in range(plant.num_force_elements())]
    springs = [element for element in elements if isinstance(element, RevoluteSpring)]
    assert [s.default_stiffness() for s in springs] == list(calibration.hinge_stiffness)
    assert [s.joint().name() for s in springs] == [f"hinge{i}" for i in range(links)]
    assert plant.num_positions() == links + 1
    total = sum(plant.GetBodyByName(name).default_mass() for name in
                ["main_body", "tip_mass"] + [f"link{i}" for i in range(links)])
    beam = baseline.beam
    assert total == pytest.approx(baseline.main_body.mass + beam.beam_mass + beam.tip_mass, rel=1e-14)


def test_the_linearised_plant_has_the_chains_frequencies(baseline):
    engine = engines.get("drake")
    for links, rule in ((6, "half-root"), (10, "f1f2-matched")):
        settings = {"links": links, "stiffness_rule": rule}
        calibration = chain_model.calibrate(baseline.beam, links, rule, False)
        own = chain_model.chain_frequencies(baseline.beam, links, False, calibration)
        np.testing.assert_allclose(engine.modes(baseline, settings, links), own, rtol=1e-7)
    np.testing.assert_allclose(engine.modes(baseline, {}, 2), analytic_frequencies(baseline.beam, 2), rtol=1e-7)


@pytest.mark.parametrize("name", ["hao_chen_2015", "damped_drop", "unilateral_e_1000"])
def test_the_discrete_plant_is_mujocos_euler_to_round_off(name):
    """Same chain, same step, the same scheme: the two simulators' numbers agree to round-off."""
    scn = scenario.load(name)
    discrete = engines.get("drake-discrete").run(scn, {"links": 6})
    step = discrete.dt
    chain = engines.get("mujoco").run(scn, {"links": 6, "dt": step})
    assert chain.dt == pytest.approx(step, rel=1e-15)
    for channel in COMPARED + ("main_acc",):
        a, b = discrete[channel], chain[channel]
        assert np.max(np.abs(a - b)) <= SAME_SCHEME * np.max(np.abs(b)), channel


def test_an_unstable_discrete_step_is_refused_in_one_line(baseline):
    limit = DrakeDiscreteEngine().stable_timestep(baseline, DrakeDiscreteEngine().resolve_settings(baseline))
    with pytest.raises(SettingsError, match=r"drake-discrete\.dt = .* is unstable with 10 links"):
        engines.get("drake-discrete").resolve_settings(baseline, {"dt": 1.01 * limit})


def test_without_drake_the_engines_say_how_to_install_it_and_the_rest_runs():
    """pydrake made unimportable in a child process (the import machinery's own ``None`` entry)."""
    check_runs_without("pydrake", "drake", "drake")


def test_the_continuous_plant_says_what_its_integrator_did(baseline):
    result = engines.get("drake").run(baseline, {"links": 4})
    steps = result.settings["steps_taken"]
    assert steps >= math.ceil(baseline.drop.duration / 1e-5)  # at least one step per sample
    assert result.dt == pytest.approx(baseline.drop.duration / steps)
    assert result.settings["derivative_evaluations"] >= 3 * steps  # runge_kutta3: three stages a step


@pytest.mark.slow
def test_the_continuous_plant_converges_onto_the_exact_chain(baseline):
    """``drake`` (runge_kutta3) against ``chain-exact`` at rtol 1e-12 (the same chain, its peaks to ~1e-8) as the
    target accuracy tightens.  Measured relative peak errors on the tip acceleration: 2.7e-5 (1e-4), 4.6e-6 (1e-6,
    the default), 3.9e-7 (1e-8); the displacement and stress peaks are within 2e-7 at every accuracy (the step is
    held by the chain's stiffest mode, not by the accuracy: module docstring)."""
    exact = engines.get("chain-exact").run(baseline, {"rtol": 1e-12})

    def error(run, channel):
        return abs(run.peak(channel).value / exact.peak(channel).value - 1)

    tip = [error(engines.get("drake").run(baseline, {"accuracy": a}), "tip_rel_acc") for a in (1e-4, 1e-6, 1e-8)]
    assert tip[0] > tip[1] > tip[2], tip
    assert tip[2] < 1e-6, tip
    default = engines.get("drake").run(baseline)
    for channel in ("tip_rel_disp", "root_stress"):
        assert error(default, channel) < 2e-7, channel
