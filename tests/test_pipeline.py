"""``all`` and ``compare`` end to end on a quick subset, and the generated report's structure."""

import json
import re

import numpy as np
import pytest

from crossval import engines, pipeline, scenario
from crossval.compare import claim_for, compare, requirement_for
from crossval.errors import ScenarioError
from crossval.result import COMPARED

from conftest import cli, default_run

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


def _table_row(page: str, label: str) -> list[str]:
    """The cells after the first of the markdown table row whose first cell is ``label``."""
    for line in page.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if line.startswith("|") and cells[0] == label:
            return cells[1:]
    raise AssertionError(f"no row {label!r} on the page")


def _number(cell: str) -> float:
    return float(re.match(r"[-+0-9.e]+", cell).group())


def _exact_beam_frequencies(count: int) -> np.ndarray:
    """Clamped-free beam with a tip mass m2, from the scenario file's raw inputs: the roots b of
    1 + cos b cosh b + mu b (cos b sinh b - sin b cosh b) = 0 (mu = m2 / rho A L; divided by cosh b to stay finite),
    f = b^2 / (2 pi L^2) sqrt(E I / rho A) with a circular section, A = pi r^2, I = pi r^4 / 4."""
    from scipy.optimize import brentq

    beam = scenario.load("hao_chen_2015").beam
    area, inertia = np.pi * beam.radius**2, np.pi * beam.radius**4 / 4
    mu = beam.tip_mass / (beam.density * area * beam.length)

    def equation(b):
        return 1 / np.cosh(b) + np.cos(b) + mu * b * (np.cos(b) * np.tanh(b) - np.sin(b))

    grid = np.linspace(0.5, (count + 1) * np.pi, 20000)
    values = equation(grid)
    roots = [brentq(equation, grid[i], grid[i + 1], xtol=1e-14)
             for i in np.nonzero(np.sign(values[:-1]) != np.sign(values[1:]))[0][:count]]
    b = np.array(roots)
    return b**2 / (2 * np.pi * beam.length**2) * np.sqrt(beam.youngs_modulus * inertia / (beam.density * area))


def _duffing_by_integration():
    """(frequency [Hz], amplitude [m]) of the paper's main body m1 y'' + k0 y + e y^3 = 0 started at y = 0 with the
    impact speed sqrt(2 g H), by direct integration (scipy's DOP853 to a 1e-12 relative tolerance) to the first
    turning point, a quarter of the period of this symmetric oscillator."""
    from scipy.integrate import solve_ivp

    scn = scenario.load("hao_chen_2015")
    m, k0, e = scn.main_body.mass, scn.cushion.k0, scn.cushion.e
    v0 = np.sqrt(2 * scn.drop.gravity * scn.drop.height)
    turning = lambda t, y: y[1]
    turning.terminal, turning.direction = True, -1
    sol = solve_ivp(lambda t, y: [y[1], -(k0 * y[0] + e * y[0] ** 3) / m], (0, 1.0), [0.0, v0], method="DOP853",
                    rtol=1e-12, atol=1e-15, events=turning)
    quarter, = sol.t_events[0]
    return 1 / (4 * quarter), sol.y_events[0][0][0]


def test_paper_page_reproduces_tables(quick_report):
    """The page's numbers against independent computations, each to the page's printed rounding (half a unit of
    its last digit) plus the computation's own error (negligible: root and integration tolerances 1e-12):
    Table 3 from the frequency equation solved here; the paper's modes 1-3 are the same roots to the paper's own
    printed digits (its modes 4-5 are a coarse FEM's, the page says); fem's frequencies are upper bounds of the
    exact ones (a consistent-mass FEM is Rayleigh-Ritz); Table 2 from the Duffing oscillator integrated here;
    Fig. 5's errors from the two engines' runs, peaks taken here, equal to the step study's row at the same step."""
    folder, _ = quick_report
    paper = (folder / "paper.md").read_text()
    assert "## Table 2" in paper and "## Table 3" in paper and "## Figure 5: FEM vs IFDM" in paper

    exact = _exact_beam_frequencies(5)
    shown = np.array([_number(c) for c in _table_row(paper, "exact roots of the frequency equation")])
    np.testing.assert_allclose(shown, exact, rtol=0, atol=0.5e-3 + 1e-9)  # printed with 3 decimals
    # the paper's Table 3 (195.63, 1967.7, 6144.4 Hz: typed from the paper, not read from crossval)
    for ours, theirs, half_digit in zip(exact, (195.63, 1967.7, 6144.4), (0.005, 0.05, 0.05)):
        assert abs(ours - theirs) <= half_digit, (ours, theirs)
    assert [_number(c) for c in _table_row(paper, "paper Table 3")][:3] == [195.63, 1967.7, 6144.4]
    fem = np.array([_number(c) for c in _table_row(paper, "`fem`")])
    assert np.all(fem >= exact - 0.5e-3), (fem, exact)

    f_main, amplitude = _duffing_by_integration()
    paper_hz, exact_hz, hb_hz, gap, ratio = _table_row(paper, "72")  # e = 72 N/cm^3, the baseline
    assert _number(exact_hz) == pytest.approx(f_main, abs=0.5e-3 + 1e-9)
    # first-order harmonic balance, omega^2 = (k0 + 3/4 e A^2) / m1, at the integrated amplitude
    scn = scenario.load("hao_chen_2015")
    hb = np.sqrt((scn.cushion.k0 + 0.75 * scn.cushion.e * amplitude**2) / scn.main_body.mass) / (2 * np.pi)
    assert _number(hb_hz) == pytest.approx(hb, abs=0.5e-3 + 1e-9)
    assert _number(paper_hz) == 14.32  # the paper's Table 2 at e = 72 N/cm^3
    assert _number(gap) == pytest.approx(100 * (14.32 / f_main - 1), abs=0.5e-2 + 1e-9)
    assert _number(ratio) == pytest.approx(f_main / exact[0], abs=0.5e-4 + 1e-9)

    # Fig. 5, "this run": ||peak_ifdm| - |peak_fem|| / |peak_fem| from fem's and ifdm's own runs at their defaults
    reference, ifdm = default_run("fem", "hao_chen_2015"), default_run("ifdm", "hao_chen_2015")
    row = next(line for line in paper.splitlines() if line.startswith("| this run: `fem` vs `ifdm`"))
    label, *cells = [c.strip() for c in row.strip().strip("|").split("|")]
    for channel, cell in zip(COMPARED, cells):
        peak_fem, peak_ifdm = np.abs(reference[channel]).max(), np.abs(ifdm[channel]).max()
        assert _number(cell) == pytest.approx(100 * abs(peak_ifdm - peak_fem) / peak_fem, abs=0.5e-3 + 1e-9)
    # the same numbers by the step study's run at the step the default chose (its own run of ifdm)
    dt_used = re.search(r"dt_used=([0-9.e+-]+)", label).group(1)
    assert _table_row(paper, f"n_segments=20, dt={float(dt_used):g}")[:3] == cells, (label, dt_used)
    # the paper's own FEM-vs-IFDM figures (section 3, typed from the paper) are shown beside ours, and ours is closer
    assert _table_row(paper, "paper: FEM vs IFDM") == ["7.320 %", "5.220 %", "3.420 %"]
    assert all(_number(c) < p for c, p in zip(cells, (7.32, 5.22, 3.42)))


def test_comparison_finds_a_known_scale_and_a_known_delay():
    """compare on copies of one fem run altered by a known amount, the expected numbers set by construction:
    root_stress times 1.02 is a 2 % peak error (to rounding), a failed 1 % requirement, no time shift, and leaves
    the other channels exact (error 0, ISO 1 'excellent'); every channel delayed by 20 samples (0.2 ms, peaks stay
    in the window) keeps the peaks, moves them 20 dt later, and the estimated shift is 20 dt within one sample (the
    cross-correlation's resolution, tests/test_metrics.py)."""
    from crossval.result import TimeHistory

    ref = default_run("fem", "hao_chen_2015")
    scaled = TimeHistory(ref.time, {**ref.channels, "root_stress": 1.02 * ref["root_stress"]}, "fem", ref.scenario)
    pair = compare(ref, scaled)
    stress = pair.channels["root_stress"]
    assert stress.peak_error == pytest.approx(0.02, rel=1e-12) and stress.verdict == "fail" and pair.failed
    assert stress.iso.overall < 1 and abs(stress.time_shift) < 1e-12
    for channel in ("tip_rel_disp", "tip_rel_acc"):
        c = pair.channels[channel]
        assert c.peak_error == 0 and c.nrmse == 0 and c.passed and abs(c.time_shift) < 1e-12
        assert c.iso.overall == pytest.approx(1.0) and c.iso.grade == "excellent"

    k = 20
    dt = ref.time[1] - ref.time[0]
    delayed = TimeHistory(ref.time, {c: np.concatenate([np.full(k, v[0]), v[:-k]]) for c, v in ref.channels.items()},
                          "fem", ref.scenario)
    pair = compare(ref, delayed)
    for channel in COMPARED:
        c = pair.channels[channel]
        assert c.peak_error == 0 and c.peak_time_difference == pytest.approx(k * dt, rel=1e-9), channel
        assert c.time_shift == pytest.approx(k * dt, abs=dt), channel
        assert c.nrmse > 0 and c.iso.overall < 1, channel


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
    proc = cli("compare", "hao_chen_2015", "--engines", "ifdm", "--require", "10%", "--json")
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
    proc = cli("compare", "hao_chen_2015", "--engines", "ifdm", "--opt", "ifdm.dt=1e-4")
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
