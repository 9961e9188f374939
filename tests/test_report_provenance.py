"""Reports that say what made them and stay true: every page names crossval's version, commit and date;
``all --check`` fails, naming the figure, when the committed results differ from a fresh run by more than the
baseline tolerance (a 0.01 % change of a peak is caught) or when a page was not made by the run that wrote
``results.json``; an engine whose reference fails keeps its rows ("no verdict: its reference ... failed")."""

import json
import re

import pytest

from crossval import cli, pipeline, provenance, scenario
from crossval.pipeline import RunSet
from crossval.report.index import index_markdown
from crossval.report.results import results_document

ENGINES = "fem,ifdm"  # the cheapest pair: a reference and an engine judged against it


@pytest.fixture(scope="module")
def reports(tmp_path_factory):
    folder = tmp_path_factory.mktemp("reports")
    code = cli.main(["all", "--quick", "--scenario", "hao_chen_2015", "--engines", ENGINES, "--reports", str(folder)])
    assert code == 0
    return folder


def test_every_page_names_the_version_commit_and_date(reports):
    info = provenance.build_info()
    pages = sorted(reports.glob("*.md"))
    assert len(pages) >= 3
    for page in pages:
        head = page.read_text().splitlines()[:4]
        stamped = [line for line in head if line.startswith("*Made by crossval ")]
        assert stamped, f"{page.name} does not say what made it: {head}"
        assert info["date"] in stamped[0] and info["crossval"] in stamped[0]
        if info["commit"]:
            assert info["commit"][:12] in stamped[0]
    document = json.loads((reports / "results.json").read_text())
    assert document["schema"] == "crossval.results/2" and document["made_by"]["date"] == info["date"]


def test_the_check_passes_on_fresh_reports_and_catches_a_changed_peak(reports, capsys):
    assert cli.main(["all", "--check", "--reports", str(reports)]) == 0
    assert "0 difference(s)" in capsys.readouterr().out
    path = reports / "results.json"
    original = path.read_text()
    try:
        document = json.loads(original)
        peak = document["scenarios"]["hao_chen_2015"]["engines"]["ifdm"]["peaks"]["root_stress"]
        peak["value"] *= 1.0001  # 0.01 %
        path.write_text(json.dumps(document))
        assert cli.main(["all", "--check", "--reports", str(reports)]) == 1
        out = capsys.readouterr().out
        assert "DIFFERS hao_chen_2015 ifdm root_stress: peak" in out and "1 difference(s)" in out
    finally:
        path.write_text(original)


def test_the_check_catches_a_changed_verdict_and_a_stale_page(reports, capsys):
    path, index = reports / "results.json", reports / "index.md"
    original, page = path.read_text(), index.read_text()
    try:
        document = json.loads(original)
        entry = document["scenarios"]["hao_chen_2015"]["verdicts"]["ifdm"]
        now = entry["verdict"]  # at the default 1 % requirement: ifdm's ~1.6 % tip_rel_acc fails
        entry["verdict"] = committed = "pass" if now == "fail" else "fail"
        path.write_text(json.dumps(document))
        index.write_text(re.sub(r"\*Made by [^\n]*", "*Made by crossval 0.0.1 · commit 000000000000 · 2000-01-01.*",
                                page))
        assert cli.main(["all", "--check", "--reports", str(reports)]) == 1
        out = capsys.readouterr().out
        assert f"hao_chen_2015 ifdm: verdict {committed} in the reports, {now} now" in out
        assert "index.md: not made by the run that wrote results.json" in out
    finally:
        path.write_text(original)
        index.write_text(page)


def test_the_check_catches_a_changed_reference_uncertainty(reports, capsys):
    """u_num is a figure of the reports too: a 1 % change of fem's on one channel is one difference."""
    path = reports / "results.json"
    original = path.read_text()
    try:
        document = json.loads(original)
        document["scenarios"]["hao_chen_2015"]["uncertainty"]["fem"]["tip_rel_acc"] *= 1.01
        path.write_text(json.dumps(document))
        assert cli.main(["all", "--check", "--reports", str(reports)]) == 1
        out = capsys.readouterr().out
        assert "DIFFERS hao_chen_2015 fem tip_rel_acc: u_num" in out and "1 difference(s)" in out, out
    finally:
        path.write_text(original)


def test_the_check_without_committed_results_is_a_one_line_error(tmp_path, capsys):
    assert cli.main(["all", "--check", "--reports", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "results.json" in err[0] and "python -m crossval all" in err[0]


def test_an_engine_whose_reference_failed_keeps_its_rows():
    """fem refused (Newmark cannot integrate beam damping): ifdm ran but has no verdict; both keep their rows in
    the verdict table, and the allowable-stress table says why it has no verdict."""
    scn = scenario.load("damped_drop", {"engines.fem.integrator": "newmark"})
    runs = pipeline.run_scenario(scn, ["fem", "ifdm"], uncertainty=False)
    missing = runs.missing_verdicts()
    assert missing["fem"].startswith("failed: ") and "modal integrator only" in missing["fem"]
    assert missing["ifdm"].startswith("no verdict: its reference `fem` failed: ")
    runset = RunSet(runs={scn.name: runs}, engines={"fem": (True, ""), "ifdm": (True, "")})
    page = index_markdown(runset)
    assert "| `ifdm` | – | no verdict: its reference `fem` failed" in page
    assert "| `fem` | – | failed: " in page
    assert "`fem` failed: " in page.split("## Allowable stress")[1]
    entry = results_document(runset)["scenarios"][scn.name]
    assert entry["engines"]["fem"]["status"] == "failed" and entry["engines"]["ifdm"]["status"] == "ok"
    assert entry["missing_verdicts"] == missing and entry["allowable_stress"]["verdict"] is None
