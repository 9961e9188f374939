"""The answer for a user's own product (issue 23): the quick ladders over the user's scenarios, not only over the
shipped envelope, so the cheapest settings the first screen recommends hold on the product they asked about."""

from __future__ import annotations

from crossval import scenario
from crossval.studies import THRESHOLDS, user_envelopes, user_scenarios


def _mine(tmp_path):
    folder = tmp_path / "mine"
    folder.mkdir()
    path = folder / "my_tube.toml"
    path.write_text('extends = "hao_chen_2015"\ndescription = "my product"\n[beam]\ntip_mass = 0.03\n'
                    '[drop]\nheight = 0.8\n')
    return scenario.load(str(path))


def test_only_the_users_scenarios_are_theirs(tmp_path):
    mine, shipped = _mine(tmp_path), scenario.load("hao_chen_2015")
    assert user_scenarios([shipped, mine]) == [mine]


def test_the_ladders_run_over_the_users_scenarios(tmp_path):
    mine = _mine(tmp_path)
    envelopes = user_envelopes([mine], ["ifdm"], workers=1, log=lambda line: None)
    study = envelopes["ifdm"]
    assert list(study.per_scenario) == ["my_tube"]
    # each recommendation meets its class on the user's scenario (the worst over their set: here the one)
    for threshold in THRESHOLDS:
        best = study.recommendations.get(threshold)
        if best is not None:
            assert best.worst[0] <= threshold and best.worst[1] == "my_tube"
    # the ladder's points were judged on the user's drop: its reference is the user's scenario, not the paper's
    assert study.per_scenario["my_tube"].scenario == "my_tube"
