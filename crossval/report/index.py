"""``index.md``: first the answer (per engine: its verdicts at the requirement over every scenario, worst error,
claims, cost and the envelope's cheapest settings; the engine x scenario matrix), then what was run, the verdict
table (each engine against the reference of its kinematics), the validity warnings, the allowable-stress verdicts
with every engine's decision, and the links to every page."""

from __future__ import annotations

import numpy as np

from ..compare import stress_decisions
from ..engines import REFERENCES
from ..result import COMPARED, settings_text
from .scenario_page import grouped_warnings
from .render import LABEL, VERDICT, claim_text, markdown_table, pair_verdict, percent, plain_text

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
                         f"**BROKEN** stored file: {drift.broken}" if drift.broken else
                         "**DRIFT**: " + ", ".join(failing or drift.absent_channels + drift.vanished_channels
                                                   or ["window" if drift.window_change else "no channel"]),
                         f"{worst.channel} {worst.relative:.2e}" if worst else "–",
                         f"{worst.tolerance.rel:.1e}" if worst else "–", versions])
    if not rows:
        return "\n## Drift since the stored baselines\n\nNo stored baselines here (they live in the checkout's " \
               "`tests/baselines/`).\n"
    return ("\n## Drift since the stored baselines\n\nEach default run against `tests/baselines/` "
            "(`python -m crossval baseline check`): pass where |new − old| is within the baseline tolerance's band "
            "along the stored history (`metrics.Tolerance.pointwise`: rel |old| + abs_frac × range) at every stored "
            "time, tolerances from the measured noise floor (one vs two BLAS threads, and a rerun).\n\n"
            + markdown_table(["scenario", "engine", "status", "largest deviation / range", "rel",
                              "versions (stored → now)"], rows))


#: how a verdict reads in a cell of the answer's matrix
SHORT = {"pass": "pass", "fail": "**FAIL**", "undecidable": "*undecidable*"}


def _worst(comparison) -> tuple[float, str]:
    """(largest |peak error| over the compared channels, its channel) of one engine pair."""
    errors = [(abs(ch.peak_error), c) for c, ch in comparison.channels.items()
              if c in COMPARED and np.isfinite(ch.peak_error)]
    return max(errors, default=(np.nan, ""))


def _requirement_phrase(runset) -> str:
    """The requirement, once, when every scenario states the same; else where each differs, per cell."""
    texts = {tuple(ch.requirement.text(ch.unit) for c, ch in sorted(comp.channels.items()) if c in COMPARED)
             for runs in runset.runs.values() for comp in runs.comparisons.values()}
    if len(texts) == 1:
        (only,) = texts
        if len(set(only)) == 1:
            return f"{only[0]} on each of the three compared peaks"
    return "each scenario's own (its page and the verdict table below name it)"


def _common_requirement(runset) -> float:
    """The tightest relative requirement on the compared peaks over every scenario (1 % by default)."""
    return min((ch.requirement.rel for runs in runset.runs.values() for comp in runs.comparisons.values()
                for c, ch in comp.channels.items() if c in COMPARED), default=0.01)


def answer_markdown(runset) -> str:
    """The first screen: per engine, its verdicts at the requirement over every scenario, its worst error, its
    claims and cost, and the cheapest settings the envelope study found; then the engine x scenario matrix."""
    names = [e for e in runset.engines if not getattr(runset.capabilities.get(e), "reference", False)
             and any(e in runs.outcomes for runs in runset.runs.values())]  # an unavailable engine: "What was run"
    studies = runset.studies or {}
    mine = studies.get("user_envelope") or {}
    envelopes = mine or studies.get("envelope", {})  # the user's own scenarios, where there are any
    out = [f"## The answer\n\nRequirement: {_requirement_phrase(runset)} (the user's: `[acceptance]` or "
           "`--require`), each engine against the reference of its kinematics, at its default settings. An engine "
           "**meets it** on a scenario when its error plus the reference's numerical uncertainty is within it.\n\n"]
    # the envelope study's accuracy class for the requirement: the loosest of its classes that is within it
    classes = sorted(next(iter(envelopes.values())).recommendations) if envelopes else []
    required = _common_requirement(runset)
    threshold = max((t for t in classes if t <= required * (1 + 1e-9)), default=min(classes, default=None))
    rows, meets = [], []
    for engine in names:
        counts = {"pass": 0, "fail": 0, "undecidable": 0}
        failed, unsupported, broken, walls, worst = [], 0, 0, [], (np.nan, "", "")
        for scenario_name, runs in runset.runs.items():
            outcome = runs.outcomes.get(engine)
            if outcome is None:
                continue
            if outcome.unsupported:
                unsupported += 1
                continue
            if not outcome.ok:
                failed.append(scenario_name)
                continue
            walls.append(outcome.result.wall_time_s)
            comparison = runs.comparisons.get(engine)
            if comparison is None:
                failed.append(scenario_name)  # ran, but no verdict (its reference failed): missing_verdicts
                continue
            counts[comparison.verdict] += 1
            broken += bool(comparison.broken_claims)
            error, channel = _worst(comparison)
            if not np.isfinite(worst[0]) or error > worst[0]:
                worst = (error, scenario_name, channel)
        if not any(counts.values()) and not failed:
            continue
        verdicts = ", ".join([f"{counts['pass']} pass"] + [f"{n} {SHORT[v]}" for v, n in counts.items()
                                                          if n and v != "pass"]
                             + ([f"{len(failed)} **failed** or without a verdict ({', '.join(failed)})"] if failed
                                else []) + ([f"{unsupported} not modelled"] if unsupported else []))
        env = envelopes.get(engine)
        best = env.recommendations.get(threshold) if env is not None and threshold is not None else None
        cheapest = "–" if env is None else "not reached" if best is None else (
            f"`{settings_text(best.settings)}` (worst {percent(best.worst[0])})")
        wall = float(np.median(walls)) if walls else np.nan
        if counts["pass"] and not counts["fail"] and not counts["undecidable"] and not failed:
            meets.append((wall, engine))
        rows.append([f"`{engine}`", verdicts,
                     f"{percent(worst[0])} ({worst[1]}, {LABEL.get(worst[2], worst[2])})" if worst[1] else "–",
                     "held" if not broken else f"*broken on {broken}*", f"{wall:.3g} s" if walls else "–", cheapest])
    where = (f"over your {len(next(iter(mine.values())).per_scenario)} scenario(s)" if mine
             else "over the envelope (studies)")
    envelope_header = (f"cheapest settings for ≤ {100 * threshold:g} % {where}"
                       if threshold is not None else "cheapest settings over the envelope (studies not run)")
    out.append(markdown_table(["engine", "verdicts over the scenarios", "worst peak error (scenario, channel)",
                               "its own claims", "median wall per drop", envelope_header], rows))
    if meets:
        ranked = ", ".join(f"`{e}` ({w:.3g} s per drop)" for w, e in sorted(meets))
        out.append(f"\n**Meets the requirement on every scenario it ran, cheapest first:** {ranked}. Wall times "
                   "are this machine's (provenance on each scenario page).\n")
    else:
        out.append("\n**No engine meets the requirement on every scenario it ran**: see the matrix.\n")
    out.append("\nPer scenario (cell: verdict at the requirement, worst of the three peak errors, wall time; † "
               "the engine's own claim broken):\n\n")
    rows = []
    for scenario_name, runs in runset.runs.items():
        cells = []
        for engine in names:
            outcome = runs.outcomes.get(engine)
            comparison = runs.comparisons.get(engine)
            if outcome is None:
                cells.append("–")
            elif outcome.unsupported:
                cells.append("not modelled")
            elif not outcome.ok:
                cells.append("**failed**")
            elif comparison is None:
                cells.append("no verdict (reference failed)")
            else:
                cells.append(f"{SHORT[comparison.verdict]} {percent(_worst(comparison)[0], 2)} "
                             f"{outcome.result.wall_time_s:.2g} s" + (" †" if comparison.broken_claims else ""))
        rows.append([f"[{scenario_name}]({scenario_name}.md)", *cells])
    out.append(markdown_table(["scenario", *[f"`{e}`" for e in names]], rows))
    return "".join(out)


def index_markdown(runset) -> str:
    out = ["# crossval report: can this simulator be trusted for the critical component?\n\n",
           answer_markdown(runset), "\n", HOW_TO_READ]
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
    warnings = [(name, key, names) for name, runs in runset.runs.items()
                for key, names in grouped_warnings(runs.warnings)]
    if warnings:
        out.append("\n## Validity warnings (read these verdicts with care)\n\n")
        out.append("".join(f"- [{name}]({name}.md) " + ", ".join(f"`{e}`" for e in names) + f" [{code}]: {message}\n"
                           for name, (code, message), names in warnings))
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
        decisions = stress_decisions(runs.scenario, {e: o.result for e, o in runs.outcomes.items() if o.ok})
        flagged = ([f"`{d.engine}` **flipped**" for d in decisions if d.flipped]
                   + [f"`{d.engine}` could flip" for d in decisions if d.could_flip and not d.flipped])
        rows.append([f"[{name}]({name}.md)", f"{peak / 1e6:.2f} MPa",
                     f"{large.peak('root_stress').abs / 1e6:.2f} MPa" if large is not None else "–",
                     f"{allowable / 1e6:.0f} MPa", f"{100 * (allowable / peak - 1):+.1f} %",
                     "**exceeds**" if peak > allowable else "below",
                     ", ".join(flagged) or f"all {len(decisions)} agree"])
    out.append(markdown_table(["scenario", f"peak root stress ({LINEAR})", f"({LARGE})", "allowable", "margin",
                               "verdict", "the engines' decisions (error vs distance to the allowable)"], rows))
    out.append("\n## Pages\n")
    out.append("- [The paper's studies: Tables 2 and 3, Figures 4-7](paper.md)\n")
    if runset.studies:
        out.append("- [Studies beyond the paper: convergence, accuracy vs cost, design answers](studies.md)\n")
    for name, runs in runset.runs.items():
        out.append(f"- [{name}]({name}.md): {plain_text(runs.scenario.description)}\n")
    return "".join(out)
