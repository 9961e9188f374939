"""The MuJoCo stiffness calibration table as the report renders it (studies page, issue 14 item 5), and two physics
checks on its numbers.

Tolerances and where they come from:
- f1-matched: the chain's springs are scaled by s = (f1_EB / f1_chain)^2 computed from the same eigen-solve, so its
  EI from f1 is 1 *by construction*; what is left is the eigen-solver's round-off, measured <= 3.6e-10 (N = 40):
  asserted at 1e-9.  It is not a measurement of the model's accuracy.
- naive (EI/h at every hinge, the clamp included): the tip deflection of the chain is h^3/EI sum_{m=1}^{N} m^2, so
  EI_eff / EI = 2 N^2 / ((N + 1)(2 N + 1)) exactly (asserted to 1e-12, round-off) and the static error
  (3 N + 1) / ((N + 1)(2 N + 1)) falls like 3 / (2 N): first order.  N x error is 1.34..1.46 for N = 10..40
  (within 11 % of 3/2, asserted), and the log-log slope over N = 10..40 is 0.94 (asserted 0.9..1.1: the
  (1 + 1/N)(1 + 1/(2N)) correction makes it approach 1 from below).
"""

from __future__ import annotations

import pytest

pytest.importorskip("mujoco", reason="the mujoco package is not installed: calibration tests skipped")

from crossval import scenario  # noqa: E402
from crossval.pipeline import RunSet  # noqa: E402
from crossval.studies.calibration import (CHAIN_RULES, FLEX, calibration_answer, calibration_table,  # noqa: E402
                                          observed_order)

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def calibration():
    base = scenario.load("hao_chen_2015")
    rows = calibration_table(base)  # ~0.4 s
    return {"scenario": base.name, "beam": base.beam, "rows": rows, "answer": calibration_answer(rows),
            "version": "mujoco test", "wall_time_s": 0.4}


def test_studies_page_renders_the_calibration_table_and_plot(tmp_path, calibration):
    from crossval.report.studies_page import write_studies_page

    written = write_studies_page(RunSet(runs={}, engines={}, studies={"calibration": calibration}), tmp_path,
                                 tmp_path / "figures")
    page = (tmp_path / "studies.md").read_text()
    section = page[page.index("## MuJoCo stiffness calibration"):]
    assert "| engine | rule | links N | EI_eff/EI static | EI_eff/EI from f1 | EI_eff/EI from f2 |" in section
    for rule in CHAIN_RULES:
        assert f"| `mujoco` | `{rule}` | 4 |" in section and f"| `mujoco` | `{rule}` | 40 |" in section
    assert f"| `mujoco-flex` | `{FLEX}` | 20 |" in section
    assert section.count("\n| `mujoco") == len(calibration["rows"]) == 5 * 8  # one table row per model
    assert "What to set in MuJoCo for a beam of E, I, L" in section and calibration["answer"] in section
    figure = tmp_path / "figures" / "mujoco_stiffness_calibration.png"
    assert figure in written and figure.read_bytes()[:8] == PNG_SIGNATURE
    assert "](figures/mujoco_stiffness_calibration.png)" in section


def test_f1_matched_ei_from_f1_is_one_by_construction(calibration):
    rows = [r for r in calibration["rows"] if r.rule == "f1-matched"]
    assert rows
    for row in rows:
        assert abs(row.f1_ratio - 1) < 1e-9, f"N = {row.links}: EI from f1 is {row.f1_ratio!r} (round-off only)"


def test_naive_static_error_falls_like_one_over_n(calibration):
    rows = [r for r in calibration["rows"] if r.rule == "naive"]
    for row in rows:
        n = row.links
        assert row.static_ratio == pytest.approx(2 * n**2 / ((n + 1) * (2 * n + 1)), rel=1e-12)
        if n >= 10:
            assert n * (1 - row.static_ratio) == pytest.approx(1.5, rel=0.11)
    order = observed_order([r for r in rows if r.links >= 10], "mujoco", "naive")
    assert 0.9 < order < 1.1, f"naive static EI error falls like N^-{order:.2f}, not 1/N"
