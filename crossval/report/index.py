"""``index.md``: what was run, the verdict table (each engine against the reference of its kinematics), the
validity warnings, the allowable-stress verdicts and the links to every page."""

from __future__ import annotations

import numpy as np

from ..engines import REFERENCES
from ..result import COMPARED
from .render import LABEL, VERDICT, claim_text, markdown_table, pair_verdict, percent

LINEAR, LARGE = REFERENCES["linear"], REFERENCES["large-rotation"]

HOW_TO_READ = f"""## How to read this

Each **scenario** (a TOML file shipped in `crossval/models/` or a user's own) is one drop test: a product on a
cubic cushion with a cantilever (the critical component) clamped to it. Every available **engine** simulates it.
Three kinds of difference are kept apart (ASME V&V 10/20):

- **numerical uncertainty** of the two in-house references — `{LINEAR}` (linear Euler-Bernoulli beam) and `{LARGE}`
  (large-rotation beam) — from three systematically refined runs (grid convergence index): every reference value
  on a scenario page reads `value ± u_num`;
- **model-form error** of the linear theory: `{LINEAR}` against `{LARGE}`, which only geometry separates;
- **engine error**: each engine against the reference *of its own kinematics* (a geometrically nonlinear simulator
  against `{LARGE}`, a linear method against `{LINEAR}`), so a simulator is not blamed for the linear theory's error.

For the three quantities the paper compares — the tip's displacement and acceleration relative to the body and the
bending stress at the clamp — the verdict table gives each engine's **peak error** (difference of the largest
absolute values, relative to the reference's) and its **verdict at the requirement**: the accuracy the product
needs, the same for every engine on a scenario (the scenario's `[acceptance]` table or `--require`; by default
1 % on each of the three, docs/physics.md). **pass** when the error plus the reference's numerical uncertainty is
within the requirement, **FAIL** when the error minus that uncertainty exceeds it, *undecidable* otherwise (the
reference is not accurate enough to judge at that requirement). Beside it, **claim held / claim broken**: whether
the engine met the accuracy it claims for itself (its module's `TOLERANCES`, the figure after "claim"); a claim
never decides the verdict. Then the **ISO/TS 18571** grade of the whole time history (excellent > 0.94,
good > 0.80, fair > 0.58, else poor). Follow a scenario's link for its time histories, error curves, frequencies
and provenance (engine version, settings, wall time).
"""


def _verdict_cell(comparison, channel: str) -> str:
    if channel not in comparison.channels:
        return "not provided"
    c = comparison.channels[channel]
    grade = c.iso.grade if c.iso else "–"
    return (f"{percent(c.peak_error)} (required {c.requirement.text(c.unit)}) {VERDICT[c.verdict]} · "
            f"{claim_text(c.claim_held)} ({c.claim.text()}) · ISO {grade}")



def drift_markdown(runset) -> str:
    """The "drift since baseline" table: every default run against its stored baseline (OpenFAST's rule)."""
    rows = []
    for name, runs in runset.runs.items():
        for engine, drift in runs.drift.items():
            worst = max(drift.channels.values(), key=lambda c: c.relative, default=None)
            failing = [c.channel for c in drift.channels.values() if not c.passed]
            versions = ", ".join(f"{k} {a} → {b}" for k, (a, b) in drift.version_changes.items()) or "same"
            rows.append([f"[{name}]({name}.md)", f"`{engine}`", "ok" if drift.passed else
                         "**DRIFT**: " + ", ".join(failing),
                         f"{worst.channel} {worst.relative:.2e}" if worst else "–",
                         f"{worst.tolerance.rtol:.1e}" if worst else "–", versions])
    if not rows:
        return "\n## Drift since the stored baselines\n\nNo stored baselines here (they live in the checkout's " \
               "`tests/baselines/`).\n"
    return ("\n## Drift since the stored baselines\n\nEach default run against `tests/baselines/` "
            "(`python -m crossval baseline check`): pass where |new − old| ≤ atol + rtol |old| at every stored "
            "time, tolerances from the measured noise floor (one vs two BLAS threads, and a rerun).\n\n"
            + markdown_table(["scenario", "engine", "status", "largest deviation / range", "rtol",
                              "versions (stored → now)"], rows))


def index_markdown(runset) -> str:
    out = ["# crossval report: can this simulator be trusted for the critical component?\n", HOW_TO_READ]
    out.append("## What was run\n")
    rows = []
    for name, (ok, info) in runset.engines.items():
        walls = [r.outcomes[name].result.wall_time_s for r in runset.runs.values()
                 if name in r.outcomes and r.outcomes[name].ok]
        caps = runset.capabilities.get(name)
        kind = "–" if caps is None else caps.kinematics + (", reference" if caps.reference else "")
        rows.append([f"`{name}`", "available" if ok else "unavailable", info or "–", kind,
                     f"{np.median(walls):.3f} s" if walls else "–", len(walls)])
    out.append(markdown_table(["engine", "status", "version / reason", "kinematics", "median wall per drop", "runs"],
                              rows))
    out.append(f"\nScenarios: {len(runset.runs)}; total wall time of this `python -m crossval all`: "
               f"{runset.total_wall_s:.1f} s.\n")
    out.append("\n## Verdicts at the requirement (each engine against the reference of its kinematics)\n\n")
    out.append("The requirement is the scenario's: 1 % of each peak unless its `[acceptance]` table or `--require` "
               "says otherwise (each cell names it). A claim held or broken is the engine's own promise, shown "
               "beside the verdict; it does not decide it.\n\n")
    rows = []
    for name, runs in runset.runs.items():
        for engine, comparison in runs.comparisons.items():
            rows.append([f"[{name}]({name}.md)", f"`{engine}`", f"`{comparison.reference_engine}`"]
                        + [_verdict_cell(comparison, c) for c in COMPARED] + [pair_verdict(comparison)])
        for engine, outcome in runs.outcomes.items():
            if outcome.unsupported:
                rows.append([f"[{name}]({name}.md)", f"`{engine}`", "–", outcome.error, "", "", "not supported"])
        for engine, reason in runs.missing_verdicts().items():
            rows.append([f"[{name}]({name}.md)", f"`{engine}`", "–", reason, "", "", "**FAILED**"])
    out.append(markdown_table(["scenario", "engine", "reference", *[LABEL[c] for c in COMPARED],
                               "verdict at the requirement · claim"], rows))
    out.append("\n## The linear theory's model-form error (`" + LINEAR + "` against `" + LARGE + "`)\n\n")
    rows = [[f"[{name}]({name}.md)"] + [percent(runs.model_form.channels[c].peak_error) for c in COMPARED]
            for name, runs in runset.runs.items() if runs.model_form is not None]
    out.append(markdown_table(["scenario", *[LABEL[c] for c in COMPARED]], rows) if rows
               else f"Not measured: `{LARGE}` did not run.\n")
    out.append(drift_markdown(runset))
    warnings = [(name, w) for name, runs in runset.runs.items() for w in runs.warnings]
    if warnings:
        out.append("\n## Validity warnings (read these verdicts with care)\n\n")
        out.append("".join(f"- [{name}]({name}.md) `{w.engine}` [{w.code}]: {w.message}\n" for name, w in warnings))
    out.append(f"\n## Allowable stress per case, `{LINEAR}`\n")
    rows = []
    for name, runs in runset.runs.items():
        ref, large = runs.reference, runs.result(LARGE)
        allowable = runs.scenario.beam.allowable_stress
        if ref is None:
            outcome = runs.outcomes.get(LINEAR)
            reason = "did not run" if outcome is None else f"failed: {outcome.error}"
            rows.append([f"[{name}]({name}.md)", f"`{LINEAR}` {reason}",
                         f"{large.peak('root_stress').abs / 1e6:.2f} MPa" if large is not None else "–",
                         f"{allowable / 1e6:.0f} MPa", "**no verdict**"])
            continue
        peak = ref.peak("root_stress").abs
        rows.append([f"[{name}]({name}.md)", f"{peak / 1e6:.2f} MPa",
                     f"{large.peak('root_stress').abs / 1e6:.2f} MPa" if large is not None else "–",
                     f"{allowable / 1e6:.0f} MPa", "**exceeds**" if peak > allowable else "below"])
    out.append(markdown_table(["scenario", f"peak root stress ({LINEAR})", f"({LARGE})", "allowable", "verdict"],
                              rows))
    out.append("\n## Pages\n")
    out.append("- [The paper's studies: Tables 2 and 3, Figures 4-7](paper.md)\n")
    if runset.studies:
        out.append("- [Studies beyond the paper: convergence, accuracy vs cost, design answers](studies.md)\n")
    for name, runs in runset.runs.items():
        out.append(f"- [{name}]({name}.md): {runs.scenario.description}\n")
    return "".join(out)
