"""One page per scenario: parameters, reference values with their numerical uncertainty, the linear theory's
model-form error, every engine's error against both references (the verdict against its own kinematics'),
validity warnings, histories, frequencies, provenance."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..engines import REFERENCES
from ..filters import filter_text
from ..io import atomic_write_text
from ..reference.modes import PAPER_TABLE3_HZ
from ..result import CHANNELS, COMPARED, settings_text
from ..compare import requirements, stress_decisions
from .render import (DISPLAY, LABEL, VERDICT, claim_text, engine_style, markdown_table, pair_verdict, percent,
                     plain_text, pyplot, requirement_text, save_figure, thin, with_uncertainty)


def scenario_page(runs, folder: Path, figures: Path, capabilities: dict, order) -> list[Path]:
    scn = runs.scenario
    out = [f"# {scn.name}\n\n{plain_text(scn.description)}\n\nScenario file: `{Path(scn.source).name}`"
           + (f" · excitation: {scn.excitation.kind}\n" if scn.excitation.prescribed else
              f" · contact: {scn.cushion.contact} · coupling: {scn.coupling}\n")]
    for (code, message), names in grouped_warnings(runs.warnings):
        out.append(f"\n> **Validity ({code}, " + ", ".join(f"`{e}`" for e in names) + f"):** {message}.\n")
    out.append("\n## Parameters\n")
    excitation = scn.excitation
    if excitation.prescribed:  # a shock machine: the main body's motion is given, the cushion and height unused
        how = [["excitation", f"{excitation.kind}, peak {excitation.peak:g} m/s² ({excitation.peak / 9.80665:.4g} g), "
                f"duration {excitation.duration * 1e3:g} ms, velocity change {excitation.velocity_change:.4f} m/s "
                "(main body's motion prescribed; cushion and drop height not used)"]]
    else:
        how = [["main_body.mass", f"{scn.main_body.mass:g} kg"], ["cushion.k0", f"{scn.cushion.k0:g} N/m"],
               ["cushion.e", f"{scn.cushion.e:g} N/m³ ({scn.cushion.e / 1e6:g} N/cm³)"],
               ["drop.height", f"{scn.drop.height:g} m (v0 = {scn.drop.impact_velocity:.4f} m/s)"]]
    out.append(markdown_table(["key", "value"], how + [
        ["beam.length", f"{scn.beam.length:g} m"], ["beam.section", scn.beam.section_text],
        ["beam.density, youngs_modulus", f"{scn.beam.density:g} kg/m³, {scn.beam.youngs_modulus:g} Pa"],
        ["beam.tip_mass", f"{scn.beam.tip_mass:g} kg"],
        ["drop.duration", f"{scn.drop.duration:g} s (window)"],
        ["gravity during impact", str(scn.drop.gravity_during_impact).lower()],
    ]))
    out.append(_extrema(runs))
    out.append(_model_form(runs))
    out.append(_errors(runs))
    out.append(_split(runs))
    written = []
    figure = figures / f"{scn.name}_histories.png"
    if _history_figure(runs, figure, capabilities, order):
        written.append(figure)
        out.append("\n## Time histories and differences from the reference of each engine's kinematics\n\n"
                   f"![time histories](figures/{figure.name})\n\nRight column: an engine minus its reference on the "
                   "common time base; the shaded band is the requirement's band around the reference peak (the same "
                   "number that decides the verdict).\n")
    impacts = impact_windows(runs)
    # a long drop (bounce, flight, landing): each impact zoomed, the whole window shows none of them well
    if len(impacts) > 1 and sum(b - a for a, b in impacts) < 0.5 * scn.drop.duration:
        figure = figures / f"{scn.name}_impacts.png"
        _impacts_figure(runs, impacts, figure, capabilities, order)
        written.append(figure)
        spans = ", ".join(f"{1e3 * a:.1f}-{1e3 * b:.1f} ms" for a, b in impacts)
        out.append(f"\n## Each impact, zoomed\n\n![impacts](figures/{figure.name})\n\nThe {len(impacts)} contacts of "
                   f"the reference's main body with the cushion ({spans}), each from just before it to as long again "
                   "after it, every engine on the same axes.\n")
    out.append(_frequencies(runs))
    if runs.spectra:
        path = figures / f"{scn.name}_srs.png"
        _srs_figure(runs, path, capabilities, order)
        written.append(path)
        out.append(_shock(runs, path.name))
    for engine, drift in runs.drift.items():
        failing = [c for c in drift.channels.values() if not c.passed]
        if failing:
            path = figures / f"{scn.name}_{engine}_drift.png"
            _drift_figure(drift, failing, path)
            written.append(path)
            out.append(f"\n## Drift of `{engine}` since its stored baseline\n\n"
                       + "".join(f"- {line}\n" for line in drift.lines())
                       + f"\n![drift](figures/{path.name})\n\nStored and new histories with the allowed band around "
                         "the stored one (the baseline tolerance along the stored history, "
                         "`metrics.Tolerance.pointwise`: the band the check holds it to).\n")
    ref = runs.reference
    if ref is None:
        outcome = runs.outcomes.get(REFERENCES["linear"])
        why = "did not run" if outcome is None else f"failed: {outcome.error}"
        out.append(f"\n## Allowable stress\n\nNo verdict: the linear reference `{REFERENCES['linear']}` {why}.\n")
    else:
        peak = ref.peak("root_stress").abs
        allowable = scn.beam.allowable_stress
        verdict = ("**exceeds** the allowable stress: redesign the cushion" if peak > allowable
                   else "is below the allowable stress")
        out.append(f"\n## Allowable stress\n\nThe peak root stress ({peak / 1e6:.2f} MPa, `{ref.engine}`) {verdict} "
                   f"({allowable / 1e6:.0f} MPa; elastic limit {scn.beam.elastic_limit / 1e6:.0f} MPa).\n")
        out.append(decisions_markdown(runs))
    out.append(_provenance(runs))
    for engine, outcome in runs.outcomes.items():
        for path in sorted((folder / "models").glob(f"{scn.name}.{engine}.*")) if outcome.ok else ():
            out.append(f"\nThe {engine} model of this scenario (default settings) is [`models/{path.name}`]"
                       f"(models/{path.name}): it loads on its own in the simulator (its viewer for MuJoCo's MJCF, "
                       "Drake's parser for its SDFormat).\n")
    page = folder / f"{scn.name}.md"
    atomic_write_text(page, "".join(out))
    return written + [page]


def grouped_warnings(warnings) -> list[tuple[tuple[str, str], list[str]]]:
    """((code, message), engines) per distinct warning, in first-seen order: a warning every engine shares is
    shown once, with the engines it concerns."""
    groups: dict[tuple[str, str], list[str]] = {}
    for w in warnings:
        groups.setdefault((w.code, w.message), []).append(w.engine)
    return list(groups.items())


def decisions_markdown(runs) -> str:
    """Each engine's answer to the allowable-stress question, its margin, and whether its error decides it."""
    results = {e: o.result for e, o in runs.outcomes.items() if o.ok}
    decisions = stress_decisions(runs.scenario, results)
    if not decisions:
        return ""
    rows = []
    for d in decisions:
        flag = ("**decision flipped** against its reference" if d.flipped else
                "*error large enough to flip it*" if d.could_flip else "")
        rows.append([f"`{d.engine}`", f"{d.stress / 1e6:.3f} MPa", f"{100 * d.margin:+.2f} %",
                     "**exceeds**" if d.exceeds else "below", f"`{d.reference}`", flag])
    linear = next((d for d in decisions if d.engine == REFERENCES["linear"]), decisions[0])
    note = (f"\nThe reference's stress is within the requirement ({100 * linear.requirement:g} %) of the "
            "allowable: an engine that meets the requirement could still give either answer here.\n"
            if linear.within_requirement else "")
    return ("\nPer engine (margin: allowable / stress - 1; flagged where the engine's error against the reference "
            "of its kinematics is at least that reference's distance to the allowable):\n\n"
            + markdown_table(["engine", "peak root stress", "margin to the allowable", "decision", "reference",
                              "its error and the decision"], rows) + note)


def _extrema(runs) -> str:
    out = ["\n## Table 1: extrema (largest absolute value, signed) and their times\n\n"
           "A reference value reads `value ± u_num`: its numerical uncertainty from three systematically refined "
           "runs (grid convergence index, Roache's safety factor 1.25, or 3 where the observed order is off the "
           "formal one; of the peaks between samples, plus the finest run's sampling deficit). `± ≤u (bound)`: the "
           "three runs are not in the asymptotic range, so u bounds the error without estimating it (measured 2 to 350 "
           "times the actual error on exact cases, docs/physics.md, \"Effectivity of u_num\").\n\n"]
    rows = []
    for engine, outcome in runs.outcomes.items():
        if not outcome.ok:
            rows.append([f"`{engine}`", f"failed: {outcome.error}"] + [""] * (len(CHANNELS) - 1))
            continue
        uncertainty = runs.uncertainty.get(engine, {})
        cells = []
        for channel in CHANNELS:
            if not outcome.result.provides(channel):
                cells.append("not provided")
                continue
            peak = outcome.result.peak(channel)
            scale, unit = DISPLAY[channel]
            u = uncertainty.get(channel)
            text = with_uncertainty(peak.value, u, scale, unit)
            cells.append(f"{text} @ {peak.time * 1e3:.2f} ms" + (f" ({u.kind})" if u is not None else ""))
        rows.append([f"`{engine}`"] + cells)
    out.append(markdown_table(["engine", *[LABEL[c] for c in CHANNELS]], rows))
    for engine, message in runs.uncertainty_errors.items():
        out.append(f"\nNumerical uncertainty of `{engine}` not estimated: {message}\n")
    return "".join(out)


def _model_form(runs) -> str:
    linear, large = REFERENCES["linear"], REFERENCES["large-rotation"]
    out = [f"\n## Model-form error of the linear theory (`{linear}` against `{large}`)\n\n"]
    if runs.model_form is None:
        return out[0] + f"Not measured: `{large}` or `{linear}` did not run.\n"
    rows = []
    for channel in COMPARED:
        c = runs.model_form.channels.get(channel)
        if c is None:
            continue
        u_lin = runs.uncertainty.get(linear, {}).get(channel)
        u_nl = runs.uncertainty.get(large, {}).get(channel)
        numeric = max((u.u_rel for u in (u_lin, u_nl) if u is not None), default=float("nan"))
        rows.append([LABEL[channel], percent(c.peak_error, 4), percent(numeric, 4),
                     "resolved" if c.peak_error > 3 * numeric else "within the numerical uncertainty"])
    out.append(markdown_table(["channel", "linear vs large-rotation peak", "larger reference u_num (relative)",
                               "model-form error"], rows))
    out.append("\nThe two references share the beam's physics except the geometry of large rotations; their "
               "difference is what the linear theory costs on this drop, and it is not an error of any engine.\n")
    return "".join(out)


def _errors(runs) -> str:
    scn = runs.scenario
    out = ["\n## Engine errors against both references (the paper's measure: relative error of the extremum)\n\n"
           f"Requirement on this scenario, the same for every engine: {requirement_text(requirements(scn.acceptance))}."
           " The verdict uses the reference of the engine's own kinematics: pass when the error plus the reference's "
           "numerical uncertainty is within the requirement, FAIL when the error minus it exceeds it, undecidable "
           "otherwise; beside it, whether the engine held the accuracy it claims for itself (its `TOLERANCES`), "
           "which does not decide the verdict. The other column shows how much of an engine's difference from the "
           "other reference is the linear theory's model-form error. "
           f"Accelerations: {filter_text(runs.cfc)}.\n\n"]
    rows = []
    for engine, comparison in runs.comparisons.items():
        other = runs.cross_comparisons.get(engine)
        for comp, role in ((comparison, "verdict"), (other, "context")):
            if comp is None:
                continue
            cells = [percent(comp.channels[c].peak_error) if c in comp.channels else "not provided" for c in COMPARED]
            verdict = pair_verdict(comp) if role == "verdict" else "–"
            rows.append([f"`{engine}`", f"`{comp.reference_engine}` ({role})", *cells, verdict])
        agreement = _paper_agreement(engine, runs)
        if agreement:
            rows.append([f"paper: FEM vs {engine.upper()}", "the paper"] + agreement + [""])
    for engine, reason in runs.missing_verdicts().items():
        rows.append([f"`{engine}`", "–", reason, "", "", "**FAILED**"])
    if not rows:
        return "".join(out) + "No engine other than the references ran.\n"
    out.append(markdown_table(["engine", "against", *[LABEL[c] for c in COMPARED],
                               "verdict at the requirement · claim"], rows))
    out.append("\nAll metrics per channel against the verdict's reference (NRMSE = RMS difference over the "
               "reference's range; S&G = Sprague-Geers magnitude/phase/comprehensive; time shift by "
               "cross-correlation, reported, not applied; ISO/TS 18571 overall rating R and its grade; the "
               "requirement's band and the verdict; the engine's claimed band with its reason, held or broken):\n\n")
    rows = []
    for engine, comparison in runs.comparisons.items():
        for channel, c in comparison.channels.items():
            m, p, comp = c.sprague_geers
            scale, unit = DISPLAY[channel]
            compared = channel in COMPARED
            rows.append([f"`{engine}`", channel, percent(c.peak_error), f"{c.peak_time_difference * 1e3:+.3f} ms",
                         percent(c.nrmse), f"{m:+.2e} / {p:.2e} / {comp:.2e}", f"{c.time_shift * 1e6:+.1f} µs",
                         f"{c.iso.overall:.3f} {c.iso.grade}" if c.iso else "–",
                         f"±{c.band * scale:.3g} {unit} ({c.requirement.text(c.unit)})" if compared else "–",
                         VERDICT[c.verdict] if compared else "info",
                         (f"±{c.claim_band * scale:.3g} {unit} ({c.claim.text()}: {c.claim.reason})"
                          if compared else "–"),
                         claim_text(c.claim_held) if compared else "–"])
        for channel in comparison.not_provided:
            rows.append([f"`{engine}`", channel, "not provided", "", "", "", "", "", "", "", "", ""])
    out.append(markdown_table(["engine", "channel", "peak error", "peak time diff", "NRMSE", "S&G M / P / C",
                               "time shift", "ISO R", "requirement band", "verdict", "claimed band", "claim"], rows))
    for key, message in runs.comparison_errors.items():
        out.append(f"\nComparison {key} failed: {message}\n")
    return "".join(out)


def _signed(c) -> float:
    """``(|compared peak| - |reference peak|) / |reference peak|``: the peak error with its sign (the split's parts
    then add up)."""
    return (c.compared_peak.abs - c.reference_peak.abs) / c.reference_peak.abs


def _split(runs) -> str:
    """Each engine with an exact solution of its own discrete model: its error against its reference as that
    model's discretisation (exact solution against the reference) plus the engine's integration (engine against
    the exact solution)."""
    if not runs.integration and not runs.integration_notes:
        return ""
    out = ["\n## Discretisation and integration\n\nAn engine whose discrete model has an exact in-house solution "
           "(a rigid-link chain: `chain-exact`, the same links, masses and springs integrated to round-off) has its "
           "error against its reference split in two: how well the discrete model represents the beam "
           "(discretisation: the exact solution against the reference) and how well the engine integrates that "
           "model (integration: the engine against the exact solution). Signed peak errors, |peak| against |peak|; "
           "the parts add up to the total to first order.\n\n"]
    rows = []
    for engine, integration in runs.integration.items():
        exact = integration.reference_engine
        total, discretisation = runs.comparisons.get(engine), runs.comparisons.get(exact)
        for channel in COMPARED:
            if channel not in integration.channels:
                continue
            parts = [total.channels.get(channel) if total else None,
                     discretisation.channels.get(channel) if discretisation else None, integration.channels[channel]]
            rows.append([f"`{engine}`", LABEL[channel]]
                        + [percent(_signed(c), 4) if c is not None else "–" for c in parts])
    if rows:
        reference = next(iter(runs.integration.values()))
        against = runs.comparisons.get(next(iter(runs.integration)))
        ref_name = against.reference_engine if against else "its reference"
        out.append(markdown_table(["engine", "channel", f"total (engine vs `{ref_name}`)",
                                   f"discretisation (`{reference.reference_engine}` vs `{ref_name}`)",
                                   f"integration (engine vs `{reference.reference_engine}`)"], rows))
    for engine, note in runs.integration_notes.items():
        out.append(f"\n`{engine}`: not split: {note}.\n")
    return "".join(out)


def _paper_agreement(engine: str, runs) -> list[str]:
    from .. import engines

    agreement = engines.get(engine).PAPER_AGREEMENT
    return [percent(agreement[c]) for c in COMPARED] if agreement else []


def _frequencies(runs) -> str:
    out = ["\n## Natural frequencies of the critical component (main body fixed) [Hz]\n"]
    exact = runs.analytic_hz
    rows = [["analytic (frequency equation)"] + [f"{f:.2f}" for f in exact]]
    if runs.is_paper_beam:
        rows.append(["paper Table 3"] + [f"{f:g}" for f in PAPER_TABLE3_HZ])
    for engine, freqs in runs.frequencies.items():
        rows.append([f"`{engine}`"] + [f"{f:.2f} ({100 * (f / fa - 1):+.3f} %)" for f, fa in zip(freqs, exact)])
    for engine, message in runs.frequency_errors.items():
        rows.append([f"`{engine}`", f"failed: {message}", "", "", "", ""])
    out.append(markdown_table(["source", "mode 1", "mode 2", "mode 3", "mode 4", "mode 5"], rows))
    main = runs.main_body
    out.append(f"\nMain component (Duffing, drop energy): exact {main['exact_hz']:.3f} Hz, first-order harmonic "
               f"balance {main['harmonic_balance_hz']:.3f} Hz, amplitude {main['amplitude_m'] * 1e3:.2f} mm.\n")
    return "".join(out)


def _provenance(runs) -> str:
    rows = []
    for engine, outcome in runs.outcomes.items():
        if outcome.ok:
            r = outcome.result
            rows.append([f"`{engine}`", ", ".join(f"{k} {v}" for k, v in r.versions.items()),
                         settings_text(r.settings), f"{r.wall_time_s:.3f} s", "; ".join(r.notes) or "–"])
        else:
            rows.append([f"`{engine}`", "–", "–", "–", "failed: " + outcome.error])
    return "\n## Provenance\n\n" + markdown_table(["engine", "versions", "settings", "wall time", "notes"], rows)


def _history_figure(runs, path: Path, capabilities: dict, order) -> bool:
    ok = {e: o.result for e, o in runs.outcomes.items() if o.ok}
    if not ok:
        return False
    plt = pyplot()
    fig, axes = plt.subplots(len(COMPARED), 2, figsize=(11, 8.5), sharex=True)
    for row, channel in enumerate(COMPARED):
        scale, unit = DISPLAY[channel]
        ax_signal, ax_diff = axes[row]
        for engine, result in ok.items():
            if not result.provides(channel):
                continue
            color, style = engine_style(engine, capabilities.get(engine), order)
            t, y = thin(result.time, result[channel])
            ax_signal.plot(t * 1e3, y * scale, linestyle=style, color=color, lw=1.1, label=engine)
        for engine, comparison in runs.comparisons.items():
            if channel not in comparison.channels:
                continue
            c = comparison.channels[channel]
            color, style = engine_style(engine, capabilities.get(engine), order)
            t, d = thin(c.time, c.difference)
            ax_diff.plot(t * 1e3, d * scale, linestyle=style, color=color, lw=1.0,
                         label=f"{engine} − {comparison.reference_engine}")
            ax_diff.axhspan(-c.band * scale, c.band * scale, color=color or "grey", alpha=0.08)
        ax_signal.set_ylabel(f"{LABEL[channel]} [{unit}]")
        ax_diff.set_ylabel(f"difference [{unit}]")
        ax_signal.grid(alpha=0.3)
        ax_diff.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time after contact [ms]")
    axes[-1, 1].set_xlabel("time after contact [ms]")
    # the legends below the panels, outside the data: left the engines, right each difference and its reference
    for column, title in ((0, "engine"), (1, "difference (shaded: the requirement's band)")):
        handles, labels = axes[0, column].get_legend_handles_labels()
        if handles:
            axes[-1, column].legend(handles, labels, title=title, fontsize=7, title_fontsize=7, ncol=3,
                                    loc="upper center", bbox_to_anchor=(0.5, -0.32), frameon=False)
    fig.suptitle(f"{runs.scenario.name}: engines and their differences from their references")
    fig.tight_layout()
    save_figure(fig, path)
    return True


def impact_windows(runs) -> list[tuple[float, float]]:
    """(start, end) [s] of each contact of the reference's main body with a unilateral cushion (compression
    ``main_disp`` > 0); none for a bilateral one (always attached: its sign changes are oscillation, not
    impacts), a prescribed pulse (no cushion) or without a reference."""
    ref = runs.reference
    scn = runs.scenario
    if (ref is None or scn.excitation.prescribed or scn.cushion.contact != "unilateral"
            or not ref.provides("main_disp")):
        return []
    pressed = np.asarray(ref["main_disp"]) > 0
    edges = np.flatnonzero(np.diff(pressed.astype(np.int8)))
    starts = [0] if pressed[0] else []
    starts += [int(i) + 1 for i in edges if not pressed[i]]
    ends = [int(i) for i in edges if pressed[i]] + ([pressed.size - 1] if pressed[-1] else [])
    return [(float(ref.time[a]), float(ref.time[b])) for a, b in zip(starts, ends) if b > a]


def _impacts_figure(runs, impacts, path: Path, capabilities: dict, order) -> None:
    """Rows: the compared channels; columns: each impact, from a tenth of its contact before it to as long again
    after it; every engine that ran."""
    ok = {e: o.result for e, o in runs.outcomes.items() if o.ok}
    plt = pyplot()
    fig, axes = plt.subplots(len(COMPARED), len(impacts), figsize=(5.5 * len(impacts), 8.5), squeeze=False)
    for column, (start, end) in enumerate(impacts):
        lo, hi = start - 0.1 * (end - start), end + (end - start)
        for row, channel in enumerate(COMPARED):
            scale, unit = DISPLAY[channel]
            ax = axes[row, column]
            for engine, result in ok.items():
                if not result.provides(channel):
                    continue
                keep = (result.time >= lo) & (result.time <= hi)
                color, style = engine_style(engine, capabilities.get(engine), order)
                t, y = thin(result.time[keep], result[channel][keep])
                ax.plot(t * 1e3, y * scale, linestyle=style, color=color, lw=1.1, label=engine)
            ax.axvspan(start * 1e3, end * 1e3, color="0.85", alpha=0.4, lw=0)
            ax.grid(alpha=0.3)
            if column == 0:
                ax.set_ylabel(f"{LABEL[channel]} [{unit}]")
        axes[0, column].set_title(f"impact {column + 1}: contact {1e3 * start:.1f}-{1e3 * end:.1f} ms (shaded)",
                                  fontsize=9)
        axes[-1, column].set_xlabel("time after first contact [ms]")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, title="engine", fontsize=7, title_fontsize=7, ncol=min(len(labels), 9),
                   loc="lower center", bbox_to_anchor=(0.5, -0.04), frameon=False)
    fig.suptitle(f"{runs.scenario.name}: each impact")
    fig.tight_layout()
    save_figure(fig, path)


def _drift_figure(drift, failing, path: Path) -> None:
    plt = pyplot()
    fig, axes = plt.subplots(len(failing), 2, figsize=(11, 3.2 * len(failing)), squeeze=False)
    for row, c in enumerate(failing):
        scale, unit = DISPLAY[c.channel]
        band = c.band  # the band baseline.check held the new history to (Tolerance.pointwise of the stored)
        ax, ax_diff = axes[row]
        ax.plot(c.time * 1e3, c.old * scale, "k-", lw=1.2, label="stored")
        ax.plot(c.time * 1e3, c.new * scale, "r--", lw=1.0, label="new")
        ax.set_ylabel(f"{LABEL[c.channel]} [{unit}]")
        ax_diff.plot(c.time * 1e3, (c.new - c.old) * scale, "r-", lw=1.0, label="new − stored")
        ax_diff.fill_between(c.time * 1e3, -band * scale, band * scale, color="grey", alpha=0.3, label="allowed")
        ax_diff.set_ylabel(f"difference [{unit}]")
        for a in (ax, ax_diff):
            a.grid(alpha=0.3)
            a.legend(fontsize=8)
    axes[-1, 0].set_xlabel("time after contact [ms]")
    axes[-1, 1].set_xlabel("time after contact [ms]")
    fig.suptitle(f"{drift.scenario} {drift.engine}: drift since the stored baseline")
    fig.tight_layout()
    save_figure(fig, path)


def _srs_ratio(runs, engine: str, channel: str):
    """(reference, frequencies, SRS / reference SRS - 1) over the frequencies both resolve, against the reference
    of the engine's kinematics; None for a reference itself or when that reference has no spectrum."""
    from .. import engines as registry

    reference = registry.REFERENCES[registry.get(engine).CAPABILITIES.kinematics]
    mine, theirs = runs.spectra[engine][channel], runs.spectra.get(reference, {}).get(channel)
    if theirs is None or engine == reference:
        return None
    ok = mine.accurate & theirs.accurate
    return reference, mine.frequencies[ok], mine.maximax[ok] / theirs.maximax[ok] - 1


def _srs_difference(runs, engine: str, channel: str) -> float:
    """Largest relative difference of an engine's SRS from its reference's, over the accurate frequencies."""
    ratio = _srs_ratio(runs, engine, channel)
    return float(np.max(np.abs(ratio[2]))) if ratio is not None and ratio[2].size else float("nan")


def _shock(runs, figure_name: str) -> str:
    out = ["\n## Shock response spectra and the equivalent half-sine\n\n"
           f"![SRS](figures/{figure_name})\n\nMaximax absolute-acceleration SRS (Q = 10, 10 Hz-10 kHz at 1/12 "
           "octave; Smallwood's ramp-invariant filter, equal to pyyeti's srs.srs to 1e-15 in the tests; "
           f"accelerations: {filter_text(runs.cfc)}) of the main body's acceleration (the shock the product sees) "
           "and of the tip's absolute acceleration. Largest relative difference from the reference of each engine's kinematics, over "
           "the frequencies the sampling resolves:\n\n"]
    rows = []
    for engine, spectra in runs.spectra.items():
        top = {c: float(np.max(s.maximax)) for c, s in spectra.items()}
        rows.append([f"`{engine}`", f"{top['main_acc'] / 9.80665:.4g}", f"{top['tip_abs_acc'] / 9.80665:.4g}",
                     percent(_srs_difference(runs, engine, "main_acc")),
                     percent(_srs_difference(runs, engine, "tip_abs_acc"))])
    out.append(markdown_table(["engine", "peak SRS, main body [g]", "peak SRS, tip [g]",
                               "difference, main body", "difference, tip"], rows))
    pulse = runs.pulse
    if pulse is not None:
        eq = pulse.same_velocity_change
        out.append(f"\nThe main body's deceleration pulse (`{runs.reference.engine}`): peak {abs(pulse.peak):.4g} m/s² "
                   f"at {pulse.peak_time * 1e3:.2f} ms, duration {pulse.duration * 1e3:.2f} ms, velocity change "
                   f"{abs(pulse.velocity_change):.4g} m/s (shape factor {pulse.shape_factor:.3f}; a half-sine's is "
                   f"0.637){'' if pulse.complete else ', truncated by the window'}. The half-sine with the same "
                   f"peak and velocity change lasts {eq.duration * 1e3:.2f} ms; the one with the same peak and "
                   f"duration changes the velocity by {pulse.same_peak_duration.velocity_change:.4g} m/s.\n")
    return "".join(out)


def _srs_figure(runs, path: Path, capabilities: dict, order) -> None:
    """Top: each engine's SRS in g; bottom: its ratio to the SRS of the reference of its kinematics, minus 1, over
    the frequencies both resolve (the engines keyed by the same colour and line)."""
    plt = pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(12, 6.4), sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    for column, channel, title in ((0, "main_acc", "main body"), (1, "tip_abs_acc", "tip (absolute)")):
        ax, ax_diff = axes[0, column], axes[1, column]
        for engine, spectra in runs.spectra.items():
            color, style = engine_style(engine, capabilities.get(engine), order)
            spectrum = spectra[channel]
            ax.loglog(spectrum.frequencies, spectrum.maximax / 9.80665, linestyle=style, color=color, lw=1.1,
                      label=engine)
            ratio = _srs_ratio(runs, engine, channel)
            if ratio is not None:
                reference, frequencies, difference = ratio
                ax_diff.semilogx(frequencies, 100 * difference, linestyle=style, color=color, lw=1.0,
                                 label=f"{engine} / {reference} − 1")
        ax.set_ylabel("maximax acceleration [g]")
        ax.set_title(f"SRS (Q = 10), {title}")
        ax_diff.axhline(0.0, color="k", lw=0.6)
        ax_diff.set_ylabel("difference [%]")
        ax_diff.set_xlabel("natural frequency [Hz]")
        for a in (ax, ax_diff):
            a.grid(alpha=0.3, which="both")
    # the legends below the panels, outside the data: the engines (left), the differences (right)
    for column, source, title in ((0, axes[0, 0], "engine"), (1, axes[1, 0], "difference from the reference of "
                                                                             "its kinematics")):
        handles, labels = source.get_legend_handles_labels()
        if handles:
            axes[1, column].legend(handles, labels, title=title, fontsize=7, title_fontsize=7, ncol=3,
                                   loc="upper center", bbox_to_anchor=(0.5, -0.3), frameon=False)
    fig.tight_layout()
    save_figure(fig, path)
