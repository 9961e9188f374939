"""One time step: every engine's step is the setting ``dt`` (a number [s] or "auto"), resolved in one place
(``Engine.time_step``), and every result says the step it took (``TimeHistory.dt``, its ``dt_used``)."""

from __future__ import annotations

import pytest

from crossval import engines, scenario
from crossval.engines.base import STEP_SETTING
from crossval.errors import SettingsError

from conftest import cli


def test_every_engine_names_its_step_dt():
    for name in engines.names():
        settings = engines.get(name).SETTINGS
        assert STEP_SETTING in settings, name
        assert not {"step", "timestep", "time_step"} & set(settings), name


@pytest.mark.parametrize("old", ["timestep", "step"])
def test_an_old_name_is_refused_with_the_new_one(old):
    with pytest.raises(SettingsError, match=rf"'{old}' is called 'dt' now"):
        engines.get("mujoco").resolve_settings(scenario.load("hao_chen_2015"), {old: 1e-6})
    proc = cli("run", "hao_chen_2015", "--engine", "exudyn", "--opt", f"{old}=1e-5")
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "dt" in proc.stderr, proc.stderr


# the cheap settings of each engine on the paper's drop; the step each run took against what it asked for:
# "whole steps" (the window cut into a whole number of steps, the nearest count to what was asked: within one
# step's share of the window), "at most" (a simulator shortens it so whole samples end on the window)
CASES = {
    "fem": ({"n_elements": 4}, "whole steps"),
    "fem-nl": ({"n_elements": 2}, "whole steps"),
    "ifdm": ({"n_segments": 10, "dt": 1e-5}, "whole steps"),
    "exudyn": ({"n_elements": 2, "dt": 2e-5}, "whole steps"),
    "mujoco": ({"links": 4}, "at most"),
    "mujoco-flex": ({"segments": 6}, "at most"),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_the_result_says_the_step_it_took(name):
    engine = engines.get(name)
    ok, why = engine.availability()
    if not ok:
        pytest.skip(f"{name} is not available here: {why}")
    scn = scenario.load("hao_chen_2015")
    overrides, rule = CASES[name]
    asked = engine.time_step(scn, engine.resolve_settings(scn, overrides))
    result = engine.run(scn, overrides)
    assert result.dt == result.settings["dt_used"]
    if rule == "whole steps":  # these store every step: the spacing of the samples is the step
        steps = scn.drop.duration / result.dt
        assert steps == pytest.approx(round(steps), abs=1e-6) and abs(steps - scn.drop.duration / asked) <= 1
        assert result.time[1] - result.time[0] == pytest.approx(result.dt, rel=1e-9)
    else:
        assert result.dt <= asked * (1 + 1e-12)
        assert result.dt > asked / 2  # shortened to end on a sample, not halved
