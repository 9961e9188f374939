"""``all`` and ``compare`` end to end on a quick subset, and the generated report's structure."""

import json
import re
import subprocess
import sys

import numpy as np
import pytest

from crossval import engines, pipeline, scenario
from crossval.compare import claim_for, compare, requirement_for
from crossval.errors import ScenarioError

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _tables_parse(markdown: str) -> int:
    """Every markdown table has one column count throughout; returns the number of tables."""
    count, width = 0, None
    for line in markdown.splitlines() + [""]:
        if line.startswith("|"):
            cells = line.count("|")
            if width is None:
                width, count = cells, count + 1
            assert cells == width, line
        else:
            width = None
    return count


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory):
    folder = tmp_path_factory.mktemp("reports")
    broken = folder / "broken_ifdm.toml"
    text = (scenario.MODELS_DIR / "tip_mass_10g.toml").read_text()
    hostile = '<script>alert(1)</script> ![x](http://example.invalid/x.png)'  # a description is the user's text
    broken.write_text(text.replace('name = "tip_mass_10g"', 'name = "broken_ifdm"')
                      .replace('description = "Fig. 6 tip-mass study: m2 = 0.01 kg"', f"description = '{hostile}'")
                      + "\n[engines.ifdm]\ndt = 1e-30\n")
    code = pipeline.run_all(reports_dir=folder, scenarios=["hao_chen_2015", str(broken)],
                            engine_names="fem,ifdm", quick=True)
    return folder, code


def test_all_writes_index_pages_and_figures(quick_report):
    folder, code = quick_report
    index = (folder / "index.md").read_text()
    assert _tables_parse(index) >= 3
    for page in ("hao_chen_2015.md", "broken_ifdm.md", "paper.md"):
        assert (folder / page).is_file() and f"({page})" in index
        assert _tables_parse((folder / page).read_text()) >= 2
    pngs = list((folder / "figures").glob("*.png"))
    assert len(pngs) >= 3
    for png in pngs:
        assert png.read_bytes()[:8] == PNG_SIGNATURE
    assert not list(folder.rglob("*.tmp"))  # atomic writes leave no temporaries
    for page in ("index.md", "broken_ifdm.md"):  # the user's description is inert text, not HTML or an image
        text = (folder / page).read_text()
        assert "<script>" not in text and "![x]" not in text and "&lt;script&gt;" in text, page


def test_failed_engine_is_reported_and_the_rest_goes_on(quick_report):
    folder, code = quick_report
    assert code == 1  # an engine failed: the run says so, after writing everything
    page = (folder / "broken_ifdm.md").read_text()
    assert "settings refused" in page or "failed" in page
    # fem still ran on the broken scenario, and the baseline comparison is complete
    assert re.search(r"\| `fem` \| [-0-9.]+ ± ≤?[-0-9.e]+ mm ", page)  # value ± its numerical uncertainty
    index = (folder / "index.md").read_text()
    assert "**FAILED**" in index and re.search(r"hao_chen_2015.*`ifdm`.* pass", index)


def test_paper_page_reproduces_tables(quick_report):
    folder, _ = quick_report
    paper = (folder / "paper.md").read_text()
    assert "195.63" in paper and "7.320 %" in paper and "Table 2" in paper


def test_comparison_of_identical_runs_is_perfect(baseline):
    result = engines.get("fem").run(baseline)
    pair = compare(result, result)
    for channel, c in pair.channels.items():
        assert c.peak_error == 0 and c.nrmse == 0 and c.passed
        if channel in ("tip_rel_disp", "tip_rel_acc", "root_stress"):  # main-body channels get no ISO rating
            assert c.iso.overall == pytest.approx(1.0) and c.iso.grade == "excellent"
        assert abs(c.time_shift) < 1e-12


def test_claim_override_from_scenario_and_the_default_requirement(baseline):
    """[tolerances.ENGINE.CHANNEL] overrides an engine's claim; the requirement is the scenario's, 1 % by default."""
    tol = claim_for("mujoco", "tip_rel_acc", {"mujoco": {"tip_rel_acc": {"rel": 0.02}}})
    assert tol.rel == 0.02 and claim_for("mujoco", "tip_rel_acc").rel == 0.005
    with pytest.raises(ScenarioError, match="tolerances.mujoco.tip_rel_acc"):
        claim_for("mujoco", "tip_rel_acc", {"mujoco": {"tip_rel_acc": {"relative": 0.02}}})
    assert requirement_for("root_stress").rel == 0.01 and requirement_for("root_stress").absolute == 0
    assert requirement_for("root_stress", {"root_stress": {"rel": 0.005, "abs": 1e5}}).band([2e7, -4e7]) == \
        pytest.approx(0.005 * 4e7 + 1e5)


def test_compare_cli_json():
    """ifdm (linear) is judged against fem, which compare runs on its own; the JSON names the reference and carries
    both the verdict at the requirement (10 % here: a pass) and the engine's claim."""
    proc = subprocess.run([sys.executable, "-m", "crossval", "compare", "hao_chen_2015", "--engines", "ifdm",
                           "--require", "10%", "--json"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    comparison = data["comparisons"][0]
    assert comparison["compared"] == "ifdm" and comparison["reference"] == "fem"
    assert comparison["verdict"] == "pass" and comparison["claims_held"] and comparison["broken_claims"] == []
    channel = comparison["channels"]["root_stress"]
    assert channel["requirement"]["rel"] == 0.1 and channel["verdict"] == "pass"
    assert channel["peak_error"] < channel["claim"]["rel"] and channel["claim_held"] is True
    assert channel["iso18571"]["grade"] == "excellent" and data["requirement"]["root_stress"]["rel"] == 0.1
    assert isinstance(data["warnings"], list) and data["uncertainty"]["fem"]["root_stress"] > 0


def test_compare_exits_1_on_a_failed_verdict_and_takes_engine_options():
    """A too-coarse ifdm step (--opt ifdm.dt=...) fails the default 1 % requirement: compare exits 1, says FAIL."""
    proc = subprocess.run([sys.executable, "-m", "crossval", "compare", "hao_chen_2015", "--engines", "ifdm",
                           "--opt", "ifdm.dt=1e-4"], capture_output=True, text=True)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "FAIL at the requirement" in proc.stdout


def test_rerun_gives_the_same_numbers(baseline):
    a, b = engines.get("fem").run(baseline), engines.get("fem").run(baseline)
    for channel in a.channels:
        np.testing.assert_array_equal(a[channel], b[channel])


def test_validity_warnings_flag_large_deflection_yield_and_range(baseline):
    from crossval.validity import result_warnings

    fem = engines.get("fem")
    assert result_warnings(fem, baseline, fem.run(baseline)) == []  # w/L = 0.4 %, 80 MPa: inside the model
    floppy = baseline.with_overrides({"beam.tip_mass": 0.2, "cushion.e": 5e8})
    warnings = result_warnings(fem, floppy, fem.run(floppy))
    codes = {w.code: w for w in warnings}
    assert codes["large-deflection"].figure > codes["large-deflection"].limit == 0.05
    assert codes["beyond-elastic-limit"].figure > 180e6
    ranges = [w.figure for w in warnings if w.code == "outside-validated-range"]
    assert pytest.approx(0.2 / floppy.beam.beam_mass) in ranges  # the tip-mass ratio, 9.0 against 1.81


def test_strict_exits_1_on_a_failed_verdict(tmp_path):
    """A verdict failure alone exits 0 (everything ran) unless --strict. ifdm's tip_rel_acc is ~1.6 % off fem at its
    defaults (tests/test_ifdm.py), so a 0.5 % requirement fails, and fem's u_num (~1e-4 relative) leaves it
    decidable."""
    tight = tmp_path / "tight.toml"
    tight.write_text((scenario.MODELS_DIR / "hao_chen_2015.toml").read_text().replace(
        'name = "hao_chen_2015"', 'name = "tight"') + "\n[acceptance.tip_rel_acc]\nrel = 0.005\n")
    kwargs = dict(reports_dir=tmp_path / "out", scenarios=[str(tight)], engine_names="fem,ifdm", quick=True)
    assert pipeline.run_all(**kwargs) == 0
    assert pipeline.run_all(strict=True, **kwargs) == 1
    index = (tmp_path / "out" / "index.md").read_text()
    assert "**FAIL**" in index
    # the answer: ifdm fails the tightened requirement, so it is not among the engines that meet it
    answer = index.split("## How to read this")[0]
    assert re.search(r"\| `ifdm` \| 0 pass, 1 \*\*FAIL\*\*", answer) and "**No engine meets" in answer, answer


def test_the_reference_uncertainty_makes_a_verdict_undecidable(baseline):
    """pass when |error| + U is within the requirement, fail when |error| - U exceeds it, undecidable between: ifdm's
    tip_rel_acc error e against a reference known to 0.1 % of its peak (U), at requirements e - U/2 (undecidable),
    e + 2U (pass) and e - 2U (fail); with no U the first is a plain fail."""
    fem, ifdm = engines.get("fem").run(baseline), engines.get("ifdm").run(baseline)
    peak = fem.peak("tip_rel_acc").abs
    error = abs(ifdm.peak("tip_rel_acc").abs - peak) / peak
    u = {"tip_rel_acc": 1e-3 * peak}

    def verdict(rel, uncertainty=u):
        return compare(fem, ifdm, uncertainty=uncertainty, acceptance={"tip_rel_acc": {"rel": rel, "abs": 0.0}})

    pair = verdict(error - 0.5e-3)
    assert pair.channels["tip_rel_acc"].verdict == "undecidable"
    assert pair.channels["root_stress"].verdict == "pass"  # no uncertainty given for it: decided, 1 % default
    assert pair.verdict == "undecidable" and not pair.failed
    assert verdict(error + 2e-3).channels["tip_rel_acc"].verdict == "pass"
    assert verdict(error - 2e-3).channels["tip_rel_acc"].verdict == "fail"
    assert verdict(error - 0.5e-3, {"tip_rel_acc": 0.0}).channels["tip_rel_acc"].verdict == "fail"
    # the engine's claim is the same in all four: the requirement decides, the claim is only shown
    assert len({verdict(r).channels["tip_rel_acc"].claim_held for r in (error - 2e-3, error + 2e-3)}) == 1


def test_the_answer_is_the_first_section_of_the_index(quick_report):
    """The first screen: the answer (per engine and the engine x scenario matrix) before how to read the rest; the
    failed engine is a row with its count, not a gap."""
    folder, _ = quick_report
    index = (folder / "index.md").read_text()
    sections = re.findall(r"^## (.+)$", index, flags=re.M)
    assert sections[0] == "The answer" and sections[1] == "How to read this", sections[:3]
    answer = index.split("## How to read this")[0]
    assert re.search(r"\| `ifdm` \| .*1 \*\*failed\*\* or without a verdict \(broken_ifdm\)", answer)
    assert re.search(r"\| \[broken_ifdm\]\(broken_ifdm\.md\) \| \*\*failed\*\* \|", answer)
    assert "Requirement: 1 % on each of the three compared peaks" in answer


def test_a_decision_near_the_allowable_is_flagged():
    """Hand-computed cases of the allowable-stress decision (150 MPa, 1 % requirement)."""
    from crossval.compare import StressDecision

    flipped = StressDecision("e", 151e6, 150e6, "fem", 149e6, 0.01)
    assert flipped.exceeds and flipped.flipped and flipped.could_flip and flipped.margin == pytest.approx(150 / 151 - 1)
    agree = StressDecision("e", 149.5e6, 150e6, "fem", 148e6, 0.01)  # 1.5 MPa error, 2 MPa from the allowable
    assert not agree.exceeds and not agree.flipped and not agree.could_flip and not agree.within_requirement
    close = StressDecision("e", 148.2e6, 150e6, "fem", 149e6, 0.01)  # 0.8 MPa error, 1 MPa < 1 % of 149 MPa
    assert not close.could_flip and close.within_requirement
    large = StressDecision("e", 146e6, 150e6, "fem", 148e6, 0.01)  # 2 MPa error, the other way: could flip
    assert not large.flipped and large.could_flip


def test_a_long_drop_has_each_impact_found_for_its_zoom():
    """physical_drop flies and lands again (docs/physics.md): the reference's main body touches the cushion twice
    (0-32 ms and 731-763 ms, the flight time 2 v / g after the first rebound, measured on fem); the unilateral
    baseline once, so it gets no zoom; a bilateral cushion is always attached, so it has no impacts to zoom."""
    from types import SimpleNamespace

    from crossval import engines
    from crossval.report.scenario_page import impact_windows

    def windows(name):
        scn = scenario.load(name)
        return impact_windows(SimpleNamespace(reference=engines.get("fem").run(scn), scenario=scn))

    (a0, b0), (a1, b1) = windows("physical_drop")
    assert a0 < 1e-4 and 0.030 < b0 < 0.034 and 0.72 < a1 < 0.74 and 0.030 < b1 - a1 < 0.034
    assert len(windows("unilateral_baseline")) == 1 and windows("hao_chen_2015") == []
