"""Issue 23: verdicts at the user's requirement, the engines' own tolerances shown as claims beside them.

The requirement is the scenario's ``[acceptance]`` table (per channel ``rel``, optional ``abs`` in the channel's unit)
or ``--require``, 1 % by default, the same for every engine; a claim (the engine's ``TOLERANCES``) never decides a
verdict. Cheap: one fem + ifdm run of the paper's drop without uncertainty, and two in-process ``compare`` calls.
"""

import pytest

from crossval import cli, pipeline, scenario
from crossval.compare import parse_require, requirements, with_requirement
from crossval.errors import CrossvalError, ScenarioError
from crossval.pipeline import RunSet
from crossval.report.index import index_markdown
from crossval.report.results import differences, results_document
from crossval.report.scenario_page import _errors


# ------------------------------------------------------------------------------------------ [acceptance] parsing

def test_acceptance_table_sets_the_requirement_per_channel():
    scn = scenario.load("hao_chen_2015", {"acceptance.root_stress.rel": 0.005, "acceptance.root_stress.abs": 2e5})
    req = requirements(scn.acceptance)
    assert req["root_stress"].rel == 0.005 and req["root_stress"].absolute == 2e5
    assert req["root_stress"].band([3e7, -5e7]) == pytest.approx(0.005 * 5e7 + 2e5)  # rel * max|ref| + abs [Pa]
    assert req["tip_rel_acc"].rel == 0.01 and req["tip_rel_acc"].absolute == 0.0  # unset: the 1 % default
    assert scenario.from_dict(scenario.to_dict(scn)).acceptance == scn.acceptance  # round trip


def test_acceptance_table_from_a_file(tmp_path):
    path = tmp_path / "strict.toml"
    path.write_text('extends = "hao_chen_2015"\nname = "strict"\n[acceptance.tip_rel_disp]\nrel = 0.002\n'
                    '[acceptance.root_stress]\nrel = 0.0\nabs = 1e5\n')
    scn = scenario.load(str(path))
    assert dict(scn.acceptance["tip_rel_disp"]) == {"rel": 0.002, "abs": 0.0}
    assert requirements(scn.acceptance)["root_stress"].band([1e7]) == pytest.approx(1e5)


@pytest.mark.parametrize("overrides, message", [
    ({"acceptance.main_acc.rel": 0.01}, "acceptance.main_acc: not a compared channel"),
    ({"acceptance.root_stress.abs": 1e5}, "missing key 'acceptance.root_stress.rel'"),
    ({"acceptance.root_stress.rel": -0.01}, "acceptance.root_stress.rel: expected a finite number >= 0"),
    ({"acceptance.root_stress.rel": "1%"}, "acceptance.root_stress.rel: expected a finite number >= 0"),
    ({"acceptance.root_stress.rel": True}, "acceptance.root_stress.rel: expected a finite number >= 0"),
    ({"acceptance.root_stress.rel": 1}, "acceptance.root_stress.rel: 1 is not a fraction below 1"),
    ({"acceptance.root_stress.rel": 0.0}, "acceptance.root_stress: rel = 0 and abs = 0"),
    ({"acceptance.root_stress.tol": 0.01}, "unknown key 'acceptance.root_stress.tol'"),
    ({"acceptance.root_stress": 0.01}, "acceptance.root_stress: expected a table with rel"),
    ({"acceptance": 0.01}, "acceptance: expected tables"),
])
def test_bad_acceptance_values_are_one_line_errors_naming_the_key(overrides, message):
    with pytest.raises(ScenarioError) as info:
        scenario.load("hao_chen_2015", overrides)
    assert message in str(info.value) and "\n" not in str(info.value)


# ------------------------------------------------------------------------------------------------ --require

def test_require_parsing():
    assert parse_require(["1%"]) == {"tip_rel_disp": 0.01, "tip_rel_acc": 0.01, "root_stress": 0.01}
    assert parse_require(["2%", "root_stress=0.5%"]) == {"tip_rel_disp": 0.02, "tip_rel_acc": 0.02,
                                                         "root_stress": 0.005}
    assert parse_require(["root_stress = 0.5 %"]) == {"root_stress": 0.005}
    assert parse_require(None) == {}
    for bad in ("0.01", "1", "x%", "main_acc=1%", "stress=1%", "0%", "100%", "-1%", "nan%", "inf%", "="):
        with pytest.raises(CrossvalError, match="--require"):
            parse_require([bad])
    scn = with_requirement(scenario.load("hao_chen_2015", {"acceptance.root_stress.rel": 0.2,
                                                           "acceptance.root_stress.abs": 1e6}),
                           {"root_stress": 0.005})
    assert dict(scn.acceptance["root_stress"]) == {"rel": 0.005, "abs": 0.0}  # --require replaces the channel's


@pytest.mark.parametrize("command", ["compare", "all", "converge"])
def test_a_bad_require_is_one_line_and_exit_2(command, capsys, tmp_path):
    args = {"compare": ["compare", "hao_chen_2015", "--engines", "ifdm"],
            "all": ["all", "--reports", str(tmp_path), "--scenario", "hao_chen_2015", "--engines", "ifdm"],
            "converge": ["converge", "hao_chen_2015", "--engine", "ifdm", "--quick"]}[command]
    assert cli.main(args + ["--require", "0.5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--require '0.5'" in err[0] and "--require root_stress=0.5%" in err[0]


def test_a_tightened_requirement_fails_an_engine_a_looser_one_passes(capsys):
    """ifdm on the paper's drop (errors ~0.1-1.6 %, tests/test_ifdm.py): PASS at 10 %, FAIL at 0.1 %, exit 0 and 1;
    its claims hold either way."""
    assert cli.main(["compare", "hao_chen_2015", "--engines", "ifdm", "--require", "10%"]) == 0
    loose = capsys.readouterr().out
    assert "ifdm vs fem: PASS at the requirement; claims held" in loose
    assert cli.main(["compare", "hao_chen_2015", "--engines", "ifdm", "--require", "0.1%"]) == 1
    tight = capsys.readouterr().out
    assert "ifdm vs fem: FAIL at the requirement; claims held" in tight and "(required 0.1 %" in tight


# ------------------------------------------------------------------------------- claims held / broken, shown

@pytest.fixture(scope="module")
def paper_runs():
    scn = scenario.load("hao_chen_2015")
    return scn, pipeline.run_scenario(scn, ["fem", "ifdm"], uncertainty=False)


def _rejudged(runs, scn):
    """The same runs judged on another scenario definition (requirement and claims overrides)."""
    from crossval.pipeline import EngineRun, assemble

    return assemble(scn, {name: EngineRun(outcome) for name, outcome in runs.outcomes.items()})


def test_claims_are_shown_and_never_decide_the_verdict(paper_runs):
    """A claim overridden to 1e-6 breaks (shown on the index, the scenario page and in results.json), and the
    verdict at the requirement stays what it was; a changed claim or verdict is a difference for all --check."""
    scn, runs = paper_runs
    base = runs.comparisons["ifdm"]
    assert base.claims_held and all(c.claim_held for c in base.channels.values() if c.channel in requirements())
    broken_scn = scn.with_overrides({"tolerances.ifdm.root_stress.rel": 1e-6})
    broken = _rejudged(runs, broken_scn).comparisons["ifdm"]
    assert broken.broken_claims == ["root_stress"] and not broken.claims_held
    assert {c: ch.verdict for c, ch in broken.channels.items()} == {c: ch.verdict for c, ch in base.channels.items()}

    rerun = _rejudged(runs, broken_scn)
    runset = RunSet(runs={scn.name: rerun}, engines={"fem": (True, ""), "ifdm": (True, "")})
    index = index_markdown(runset)
    row = next(line for line in index.splitlines() if "| `ifdm` | `fem` |" in line)
    assert "*claim broken*: root bending stress" in row and "claim held (" in row and "(required 1 %)" in row
    page = _errors(rerun)
    assert "*claim broken*" in page and "claim held" in page and "requirement band" in page
    assert "Requirement on this scenario, the same for every engine" in page

    fresh = results_document(runset)
    entry = fresh["scenarios"][scn.name]["verdicts"]["ifdm"]
    assert entry["claims_held"] is False and entry["channels"]["root_stress"]["claim_held"] is False
    assert entry["channels"]["root_stress"]["requirement"] == {"rel": 0.01, "abs": 0.0, "unit": "Pa",
                                                              "reason": "default 1 % (docs/physics.md)"}
    assert entry["verdict"] == base.verdict
    held = results_document(RunSet(runs={scn.name: runs}, engines={"fem": (True, ""), "ifdm": (True, "")}))
    found = differences(held, fresh)
    assert "hao_chen_2015 ifdm: claims held True in the reports, False now" in found
    assert "hao_chen_2015 ifdm root_stress: claim held True in the reports, False now" in found


def test_the_requirement_decides_the_verdict_for_every_engine_alike(paper_runs):
    """Tightening [acceptance] flips the verdict; the claims stay held."""
    scn, runs = paper_runs
    tight = _rejudged(runs, scn.with_overrides({"acceptance.root_stress.rel": 1e-6})).comparisons["ifdm"]
    assert tight.channels["root_stress"].verdict == "fail" and tight.failed and tight.claims_held
    loose = _rejudged(runs, with_requirement(scn, parse_require(["50%"]))).comparisons["ifdm"]
    assert loose.passed and loose.claims_held


def test_converge_judges_every_rung_at_the_requirement(capsys):
    """converge --require: a verdict per rung and the cheapest rung that meets the requirement."""
    assert cli.main(["converge", "hao_chen_2015", "--engine", "ifdm", "--quick", "--require", "2%"]) == 0
    out = capsys.readouterr().out
    assert "requirement: tip_rel_disp 2 %, tip_rel_acc 2 %, root_stress 2 %" in out
    rungs = [line for line in out.splitlines() if line.rstrip().endswith(("pass", "fail", "default"))]
    assert any(" fail" in line for line in rungs) and any(" pass" in line for line in rungs)
    assert "cheapest meeting the requirement (tip_rel_disp 2 %, tip_rel_acc 2 %, root_stress 2 %): n_segments=" in out


def test_the_band_drawn_in_the_error_plot_is_the_band_that_decides_the_verdict(paper_runs, monkeypatch, tmp_path):
    """Each shaded band of the differences plot is ``Tolerance.band`` of the very reference history the verdict
    was taken on (the requirement's peak band), and the verdict is ``judge`` of the peak deviation against it."""
    import matplotlib.axes

    from crossval import verification
    from crossval.report.render import DISPLAY
    from crossval.report.scenario_page import _history_figure

    _, runs = paper_runs
    comparison = runs.comparisons["ifdm"]
    drawn = []
    original = matplotlib.axes.Axes.axhspan
    monkeypatch.setattr(matplotlib.axes.Axes, "axhspan",
                        lambda ax, lo, hi, **kw: drawn.append((lo, hi)) or original(ax, lo, hi, **kw))
    assert _history_figure(runs, tmp_path / "histories.png", {}, list(runs.outcomes))
    reference = runs.result(comparison.reference_engine)
    expected = []
    for channel in requirements():
        c = comparison.channels[channel]
        band = c.requirement.band(reference[channel])
        assert c.band == band and c.verdict == verification.judge(c.deviation, band, c.reference_uncertainty)
        expected.append((-band * DISPLAY[channel][0], band * DISPLAY[channel][0]))
    assert drawn == expected
