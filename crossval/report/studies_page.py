"""The studies page of the report: figures and markdown drawn from computed study data (no physics)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from .. import engines
from ..io import atomic_write_text
from ..result import COMPARED, STANDARD_GRAVITY, settings_text
from ..studies.calibration import FLEX
from ..studies.common import BISECTION_XTOL, ERROR_FLOOR, ISO_FLOOR, REFERENCE_ENGINE, THRESHOLDS
from ..studies.convergence import ConvergenceStudy, pareto_front
from ..studies.design import CriticalValue, DamageMap
from ..studies.physical_drop import DEPARTURE_FRACTION, PhysicalDropStudy
from .render import engine_style, markdown_table, percent, pyplot, save_figure




def _pct(value: float) -> str:
    return percent(value, digits=4)


def pareto_figure(studies: Sequence[ConvergenceStudy], path: Path) -> Path:
    """Peak error and 1 - ISO R against wall time per drop, log-log, one curve per engine, defaults starred."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.6))
    measures = (("largest of the three peak errors", lambda p: max(p.max_error, ERROR_FLOOR)),
                ("largest 1 - ISO/TS 18571 R of the three channels", lambda p: max(p.max_iso_shortfall, ISO_FLOOR)))
    for ax, (label, measure) in zip(axes, measures):
        for study in studies:
            ok = [p for p in study.points if p.ok and math.isfinite(measure(p))]
            if not ok:
                continue
            color, _ = engine_style(study.engine, engines.get(study.engine).CAPABILITIES, engines.names())
            ax.loglog([p.wall_time_s for p in ok], [measure(p) for p in ok], "o", color=color, alpha=0.45, ms=5)
            # the front as a staircase: the best accuracy available for a given cost, up to the dearest rung
            front = pareto_front(ok, measure)
            walls = [p.wall_time_s for p in front] + [max(p.wall_time_s for p in ok)]
            values = [measure(p) for p in front] + [measure(front[-1])]
            ax.step(walls, values, where="post", color=color, label=study.engine)
            if study.default is not None and study.default.ok:
                ax.loglog([study.default.wall_time_s], [measure(study.default)], "*", color=color, ms=15,
                          markeredgecolor="k")
        if ax is axes[0]:
            for threshold in THRESHOLDS:
                ax.axhline(threshold, color="grey", ls="--", lw=0.8)
                ax.text(ax.get_xlim()[0] if ax.has_data() else 1e-3, threshold, f" {100 * threshold:g} %",
                        va="bottom", fontsize=8, color="grey")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("wall time per drop [s]")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=8, title="engine (staircase: Pareto front, ★ default)", title_fontsize=8)
    fig.suptitle(f"{studies[0].scenario}: accuracy vs cost against the converged reference of each engine's "
                 "kinematics" if studies else "")
    fig.tight_layout()
    return save_figure(fig, path)


def damage_map_figure(dmap: DamageMap, path: Path, critical: Sequence[CriticalValue] = ()) -> Path:
    """Contours of the peak root stress over drop height x cushion.e, the allowable stress as a bold line."""
    plt = pyplot()
    baseline = dmap.baseline
    fig, ax = plt.subplots(figsize=(8, 5.4))
    e_ncm3 = dmap.cushion_e / 1e6
    own, *others = dmap.stress
    filled = ax.contourf(e_ncm3, dmap.heights, dmap.stress[own] / 1e6, levels=14, cmap="viridis")
    fig.colorbar(filled, ax=ax, label=f"peak root stress, {own} cushion [MPa]")
    handles = []
    for contact, style in zip([own, *others], ("-", "--")):
        ax.contour(e_ncm3, dmap.heights, dmap.stress[contact] / 1e6, levels=[dmap.allowable / 1e6], colors="r",
                   linewidths=2.2, linestyles=style)
        handles.append(plt.Line2D([], [], color="r", ls=style, lw=2.2,
                                  label=f"allowable {dmap.allowable / 1e6:.0f} MPa, {contact} cushion"))
    grid_e, grid_h = np.meshgrid(e_ncm3, dmap.heights)
    late = dmap.after_rebound[own]
    ax.plot(grid_e[~late], grid_h[~late], ".", color="w", ms=4)
    if late.any():
        handles += ax.plot(grid_e[late], grid_h[late], "o", mfc="none", color="w", ms=6,
                           label=f"{own}: peak after y1 returns to 0")
    if all(map(math.isfinite, baseline)):
        handles += ax.plot([baseline[1] / 1e6], [baseline[0]], "s", color="w", markeredgecolor="k",
                           label="paper baseline")
        for cv in critical:
            if not cv.ok or cv.engine != REFERENCE_ENGINE:
                continue
            style = "x" if cv.contact == own else "+"
            if cv.key == "drop.height":
                handles += ax.plot([baseline[1] / 1e6], [cv.value], style, color="r", ms=10,
                                   label=f"critical H, {cv.contact} (bisection, {cv.engine})")
            else:
                handles += ax.plot([cv.value / 1e6], [baseline[0]], style, color="orange", ms=10,
                                   label=f"critical e, {cv.contact} (bisection, {cv.engine})")
    ax.set_xlabel("cushion nonlinearity e [N/cm³]")
    ax.set_ylabel("drop height H [m]")
    ax.set_title(f"damage boundary: peak root stress, {dmap.engine} ({settings_text(_short(dmap.settings))})",
                 fontsize=9)
    ax.legend(handles=handles, fontsize=7, loc="upper right", framealpha=0.85)
    fig.tight_layout()
    return save_figure(fig, path)


def physical_drop_figure(study: PhysicalDropStudy, path: Path) -> Path:
    """Main-body displacement and root stress of the physical drop and the paper's model, departures marked."""
    plt = pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(11, 6.5), sharex=True)
    physical, paper = study.variants["physical"], study.variants["paper"]
    for ax, attr, scale, unit in ((axes[0], "main_disp", 1e3, "mm"), (axes[1], "root_stress", 1e-6, "MPa")):
        ax.plot(paper.time * 1e3, getattr(paper, attr) * scale, "k-", lw=0.8, label="paper: bilateral, no gravity")
        ax.plot(physical.time * 1e3, getattr(physical, attr) * scale, color="tab:red", lw=0.8,
                label="physical: unilateral, gravity")
        if math.isfinite(physical.departure_s[attr]):
            ax.axvline(physical.departure_s[attr] * 1e3, color="tab:red", ls="--", lw=0.8)
        for t in physical.zero_up_s[:1] + physical.touch_downs_s[:1]:
            ax.axvline(t * 1e3, color="tab:blue", ls=":", lw=0.9)
        ax.set_ylabel(f"{attr.replace('_', ' ')} [{unit}]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="lower left")
    axes[1].set_xlabel("time after first contact [ms] (red dashed: departure; blue dotted: lift-off, touch-down)")
    fig.suptitle(f"{study.scenario}: the physical drop vs the paper's model ({study.engine})")
    fig.tight_layout()
    return save_figure(fig, path)


def _short(settings: Mapping) -> dict:
    """The settings that set resolution (drop provenance noise like profile output)."""
    return {k: v for k, v in settings.items() if k not in ("profile_every",)}


def convergence_markdown(study: ConvergenceStudy, figure_link: str | None = None) -> str:
    out = [f"\n### `{study.engine}` ({study.version}) on `{study.scenario}`, {study.ladder_name} ladder\n\n"]
    header = ["settings", "wall per drop"] + [f"error {c}" for c in COMPARED] + ["1 - ISO R (worst)", "note"]
    rows = []
    best = {t: p for t, p in study.recommendations.items() if p is not None}
    for p in study.points:
        marks = ["**default**"] if p.is_default else []
        marks += [f"cheapest ≤ {100 * t:g} %" for t, q in best.items() if q is p]
        if not p.ok:
            rows.append([settings_text(p.settings), "–", "", "", "", "", f"failed: {p.failure}"])
            continue
        rows.append([settings_text(p.settings), f"{p.wall_time_s:.4f} s"] + [_pct(p.errors[c]) for c in COMPARED]
                    + [f"{p.max_iso_shortfall:.2e}", ", ".join(marks)])
    out.append(markdown_table(header, rows))
    out.append(f"\nReference: `{study.reference_engine}` ({study.reference_version}) {settings_text(study.reference_settings)}, "
               f"{study.reference_wall_s:.3f} s; errors are relative differences of the peak magnitudes; wall times "
               "are the fastest of up to 3 runs for runs under 0.1 s, on a shared 2-core machine.\n")
    if study.orders:
        rows = [[o.setting, settings_text(o.held), o.channel, f"{o.order:.2f}", o.count, f"h = {o.spacing}",
                 f"{o.error_ratio:.3g}" + (" (no trend: the held settings set the error)" if o.saturated else "")]
                for o in study.orders]
        out.append("\nObserved orders (slope of log error vs log h, `np.polyfit`):\n\n")
        out.append(markdown_table(["refined", "held", "channel", "order", "points", "spacing", "error range"], rows))
    out.append("\n" + "".join(
        f"- **{100 * t:g} %**: " + (f"`{settings_text(p.settings)}` ({p.wall_time_s:.4f} s per drop, max error "
                                     f"{_pct(p.max_error)})" if p else "not reached on this ladder") + "\n"
        for t, p in study.recommendations.items()))
    if figure_link:
        out.append(f"\n![accuracy vs cost]({figure_link})\n")
    return "".join(out)


def _critical_markdown(critical: Sequence[CriticalValue]) -> str:
    out = ["\n## Critical drop height and cushion nonlinearity\n\nThe value at which the peak root stress reaches the "
           "allowable stress (150 MPa), everything else at the baseline; bracketing, then bisection until the bracket "
           f"is narrower than {BISECTION_XTOL:g} of the value, whose midpoint is given (the stress there is within "
           f"{BISECTION_XTOL / 2:g} of the allowable, relative). Each engine at its default settings; the bilateral "
           "column is the paper's model, the unilateral one the physical first impact (no tension in the cushion).\n\n"]
    columns = list(dict.fromkeys((cv.engine, cv.contact) for cv in critical))
    rows = []
    for key, unit, scale in (("drop.height", "m", 1.0), ("cushion.e", "N/cm³", 1e-6)):
        cells = []
        for engine, contact in columns:
            cv = next((c for c in critical if (c.key, c.engine, c.contact) == (key, engine, contact)), None)
            if cv is None:
                cells.append("–")
            elif not cv.ok:
                cells.append(f"failed: {cv.failure}")
            else:
                cells.append(f"**{cv.value * scale:.5g} {unit}** (bracket {cv.bracket[0] * scale:.6g}–"
                             f"{cv.bracket[1] * scale:.6g}: {cv.bracket_stress[0] / 1e6:.3f}–"
                             f"{cv.bracket_stress[1] / 1e6:.3f} MPa; {cv.evaluations} drops, {cv.wall_time_s:.1f} s)")
        rows.append([f"`{key}`"] + cells)
    out.append(markdown_table(["critical", *[f"`{e}`, {c}" for e, c in columns]], rows))
    ref = {(c.key, c.contact): c for c in critical if c.engine == REFERENCE_ENGINE and c.ok}
    diffs = []
    for cv in critical:
        base = ref.get((cv.key, cv.contact))
        if cv.engine != REFERENCE_ENGINE and cv.ok and base:
            diff = cv.value / base.value - 1
            note = " (inside the bisection tolerance)" if abs(diff) <= BISECTION_XTOL else ""
            diffs.append(f"`{cv.engine}` {cv.key} {100 * diff:+.4f} %{note}")
    if diffs:
        out.append(f"\nDifference from `{REFERENCE_ENGINE}`: " + ", ".join(diffs) + ".\n")
    out.append("\nProvenance: " + "; ".join(dict.fromkeys(
        f"`{cv.engine}` ({cv.version}) {settings_text(_short(cv.settings))}" for cv in critical)) + ".\n")
    return "".join(out)


def _damage_map_markdown(dmap: DamageMap, figure_name: str) -> str:
    own = next(iter(dmap.stress))
    out = [f"\n## Damage-boundary map: peak root stress over drop height x cushion nonlinearity\n\n"
           f"![damage map](figures/{figure_name})\n\n"
           f"Engine: `{dmap.engine}` ({dmap.version}), {settings_text(_short(dmap.settings))}; "
           f"{sum(a.size for a in dmap.stress.values())} drops in {dmap.wall_time_s:.1f} s (local process pool). "
           f"Why this engine: {dmap.reason}. Check at the grid's most severe corner (H = {dmap.check['height']:g} m, "
           f"e = {dmap.check['cushion_e'] / 1e6:g} N/cm³) against the converged `{dmap.check.get('reference', REFERENCE_ENGINE)}`: "
           + ", ".join(f"{c} {_pct(v)}" for c, v in dmap.check["errors"].items()) + ".\n"]
    for contact, stress in dmap.stress.items():
        late = dmap.after_rebound[contact]
        out.append(f"\nPeak root stress [MPa], {contact} cushion; bold: above the allowable "
                   f"{dmap.allowable / 1e6:.0f} MPa" + ("; * : the peak comes after y1 first returns to 0 (the "
                                                        "cushion in tension, which a real cushion cannot be)"
                                                        if contact == "bilateral" and late.any() else "") + ".\n\n")
        rows = []
        for h, row, late_row in zip(dmap.heights, stress, late):
            cells = []
            for value, after in zip(row, late_row):
                text = f"{value / 1e6:.1f}" + ("*" if after and contact == "bilateral" else "")
                cells.append(f"**{text}**" if value > dmap.allowable else text)
            rows.append([f"{h:g}"] + cells)
        out.append(markdown_table(["H [m] \\ e [N/cm³]", *[f"{e / 1e6:g}" for e in dmap.cushion_e]], rows))
    if own == "bilateral" and "unilateral" in dmap.stress:
        out.append("\nThe paper's bilateral window peak and the physical first impact agree where the peak comes "
                   "before y1 returns to 0; elsewhere the bilateral map is set by a tension phase a real cushion "
                   "cannot carry (the stress keeps growing while the beam rings undamped), so the unilateral "
                   "boundary (dashed) is the design answer.\n")
    if dmap.failures:
        out.append("\nFailed cases: " + "; ".join(dmap.failures) + "\n")
    return "".join(out)


def _first_cause(phys: PhysicalDropStudy) -> str:
    """Which single change (gravity, the unilateral law) moves the root stress first, with both times."""
    times = {label: phys.variants[label].departure_s["root_stress"] for label in ("gravity only", "unilateral only")}
    times = {k: (v if math.isfinite(v) else math.inf) for k, v in times.items()}
    first = min(times, key=times.get)
    other = next(k for k in times if k != first)
    text = lambda t: f"{t * 1e3:.1f} ms" if math.isfinite(t) else "never"
    return (f"{'gravity' if first == 'gravity only' else 'the unilateral law'} ({text(times[first])}; "
            f"{'gravity' if other == 'gravity only' else 'the unilateral law'} alone: {text(times[other])})")


def _physical_drop_markdown(phys: PhysicalDropStudy, figure_name: str) -> str:
    physical, paper = phys.variants["physical"], phys.variants["paper"]
    out = [f"\n## Physical drop: where it departs from the paper's model\n\n"
           f"`{phys.scenario}`: unilateral cushion (the package leaves the floor), gravity after contact, "
           f"{phys.duration:g} s window; `{phys.engine}` ({phys.version}), {settings_text(_short(phys.settings))}. "
           "Each row is the same drop with only the contact law and gravity changed; departure = the first time a "
           f"channel differs from the paper's model by more than {100 * DEPARTURE_FRACTION:g} % of that model's range."
           f"\n\n![physical drop](figures/{figure_name})\n\n"]
    rows = []
    for v in phys.variants.values():
        up = ", ".join(f"{t * 1e3:.1f}" for t in v.zero_up_s[:3]) + (" ..." if len(v.zero_up_s) > 3 else "")
        rows.append([v.label, v.contact, "yes" if v.gravity else "no"]
                    + [f"{v.departure_s[c] * 1e3:.2f} ms" if math.isfinite(v.departure_s[c]) else "–"
                       for c in ("main_disp", "root_stress")]
                    + [(f"lift-off {up}" if v.contact == "unilateral" else f"tension from {up}") if up else "–",
                       ", ".join(f"{t * 1e3:.1f}" for t in v.touch_downs_s) or "–"]
                    + [f"{abs(v.peaks_first[c]) * s:.5g} / {abs(v.peaks_window[c][0]) * s:.5g} @ "
                       f"{v.peaks_window[c][1] * 1e3:.1f} ms"
                       + (f" / {abs(v.peaks_second[c]) * s:.5g}" if v.peaks_second else "")
                       for c, s in zip(COMPARED, (1e3, 1.0, 1e-6))]
                    + [f"{v.wall_time_s:.2f} s"])
    out.append(markdown_table(["model", "contact", "gravity", "departs: main_disp", "departs: root_stress",
                       "y1 = 0 upward [ms]", "touch-downs [ms]", "tip_rel_disp [mm]", "tip_rel_acc [m/s²]",
                       "root_stress [MPa]", "wall"], rows))
    out.append("\nPeaks: first impact (until y1 first returns to 0) / whole window @ its time / second impact "
               "(from the touch-down on, unilateral only).\n")
    if physical.zero_up_s and physical.touch_downs_s:
        flight = physical.touch_downs_s[0] - physical.zero_up_s[0]
        out.append(f"\nThe physical package leaves the cushion at {physical.zero_up_s[0] * 1e3:.1f} ms, flies "
                   f"{flight * 1e3:.0f} ms (2 v / g for an undamped rebound at ~v0) and lands at "
                   f"{physical.touch_downs_s[0] * 1e3:.1f} ms; the paper's bilateral cushion instead pulls it back in "
                   "tension. The root stress departs first through " + _first_cause(phys) + ".\n")
    if paper.zero_up_s:
        peak, at = phys.paper_window_peaks["root_stress"]
        tension = at > paper.zero_up_s[0]
        no_gravity = abs(phys.variants["unilateral only"].peaks_first["root_stress"])
        with_gravity = abs(physical.peaks_first["root_stress"])
        out.append(f"\nIn the paper's own {phys.paper_window_s * 1e3:g} ms window its peak root stress is "
                   f"{abs(peak) / 1e6:.3f} MPa at {at * 1e3:.1f} ms, "
                   + ("**after** y1 returns to 0 (" if tension else "before y1 returns to 0 (")
                   + f"{paper.zero_up_s[0] * 1e3:.1f} ms)"
                   + (": the extremum of the paper's model over its window belongs to the tension phase, which "
                      "the physical drop does not have. " if tension else ". ")
                   + f"The physical first impact peaks at {with_gravity / 1e6:.3f} MPa "
                   f"({100 * (with_gravity / abs(peak) - 1):+.2f} %), {no_gravity / 1e6:.3f} MPa without gravity "
                   f"({100 * (no_gravity / abs(peak) - 1):+.2f} %).\n")
    return "".join(out)


def _envelope_markdown(envelopes) -> str:
    """Recommended settings decided on the worst error over the envelope set, and where that worst case is."""
    first = next(iter(envelopes.values()))
    out = ["\n## Recommended settings over the envelope (worst case)\n\n"
           f"Each engine's quick ladder on {len(first.scenarios)} scenarios spanning the envelope ("
           + ", ".join(first.scenarios) + "), each against the converged reference of its kinematics; a setting "
           "qualifies for an accuracy class only if its largest peak error over *every* scenario of the set meets "
           "it, and the cheapest is chosen by a deterministic cost (time steps x unknowns; wall time where an "
           "engine declares no cost), so reruns pick the same. `python -m crossval converge SCENARIO --engine E` "
           "runs a full ladder.\n\n"]
    rows = []
    for engine, env in envelopes.items():
        cells = []
        for threshold in THRESHOLDS:
            p = env.recommendations.get(threshold)
            if p is None:
                cells.append("not reached")
                continue
            worst, where, channel = p.worst
            cells.append(f"`{settings_text(p.settings)}`: worst {_pct(worst)} ({where}, {channel})")
        d = env.default
        default = (f"worst {_pct(d.worst[0])} ({d.worst[1]}, {d.worst[2]})" if d is not None and d.ok
                   else "–")
        rows.append([f"`{engine}`", *cells, default])
    out.append(markdown_table(["engine", *[f"cheapest for ≤ {100 * t:g} %, over the set" for t in THRESHOLDS],
                               "defaults: worst over the set"], rows))
    rows = []
    for engine, env in envelopes.items():
        for p in env.points:
            if not p.ok:
                continue
            rows.append([f"`{engine}`", f"`{settings_text(p.settings)}`" + (" (default)" if p.is_default else ""),
                         *[_pct(p.errors.get(label, math.nan)) for label in env.scenarios],
                         f"{p.cost:.3g}" if math.isfinite(p.cost) else "–"])
    out.append("\nPer setting and scenario, the largest of the three peak errors:\n\n")
    out.append(markdown_table(["engine", "settings", *first.scenarios, "cost (steps x unknowns)"], rows))
    return "".join(out)


#: the calibration table's measures: (CalibrationRow attribute, label, line style)
_CALIBRATION_MEASURES = (("static_ratio", "static tip deflection", "-"), ("f1_ratio", "f1", "--"),
                         ("f2_ratio", "f2", ":"))
#: below this |EI_eff / EI - 1| a model matches the measure by construction (eigen-solver round-off)
_MATCHED = 1e-8


def _calibration_models(rows) -> list[tuple[str, str]]:
    return list(dict.fromkeys((r.engine, r.rule) for r in rows))


def _calibration_label(engine: str, rule: str) -> str:
    return f"{engine} {rule}" if rule != FLEX else engine  # a flex cable has no spring rule


def calibration_figure(rows, path: Path) -> Path:
    """EI_eff / EI against the link count (log x), one line per model and measure; right: |EI_eff / EI - 1|."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8))
    for k, (engine, rule) in enumerate(_calibration_models(rows)):
        picked = sorted((r for r in rows if (r.engine, r.rule) == (engine, rule)), key=lambda r: r.links)
        links = [r.links for r in picked]
        color = f"C{k}"
        for attr, measure, style in _CALIBRATION_MEASURES:
            ratio = np.array([getattr(r, attr) for r in picked])
            axes[0].semilogx(links, ratio, style, color=color, marker="o", ms=3)
            error = np.abs(ratio - 1)
            if np.any(error > _MATCHED):  # a measure matched by construction is round-off: not drawn
                axes[1].loglog(links, np.where(error > _MATCHED, error, np.nan), style, color=color, marker="o",
                               ms=3)
    axes[0].axhline(1.0, color="k", lw=0.8)
    axes[0].set_ylabel("EI_eff / EI (1 = Euler-Bernoulli)")
    axes[1].set_ylabel("|EI_eff / EI - 1| (matched measures left out)")
    counts = sorted({r.links for r in rows})
    for ax in axes:
        ax.set_xlabel("links (chain) / segments (flexcomp cable)")
        ax.grid(alpha=0.3, which="both")
        ax.xaxis.set_minor_formatter(plt.NullFormatter())
        ax.set_xticks(counts)
        ax.set_xticklabels([str(n) for n in counts])
    handles = [plt.Line2D([], [], color=f"C{k}", marker="o", ms=3, label=_calibration_label(*model))
               for k, model in enumerate(_calibration_models(rows))]
    handles += [plt.Line2D([], [], color="k", ls=style, label=f"from {measure}")
                for _, measure, style in _CALIBRATION_MEASURES]
    axes[0].legend(handles=handles, fontsize=7, loc="lower right", title="model (colour), measure (line)",
                   title_fontsize=7)
    fig.suptitle("MuJoCo beam models: effective bending stiffness from statics (solid), f1 (dashed), f2 (dotted)")
    fig.tight_layout()
    return save_figure(fig, path)


def _calibration_markdown(calibration: Mapping, figure_name: str) -> str:
    rows, beam = calibration["rows"], calibration.get("beam")
    out = ["\n## MuJoCo stiffness calibration: what bending stiffness a MuJoCo beam really has\n\n"
           "For each MuJoCo model of the cantilever, the effective bending stiffness EI_eff as a fraction of the "
           "Euler-Bernoulli EI, measured three ways with the main body fixed: from the static tip deflection "
           "delta under a tip force P (the model's own stiffness matrix, EI_eff = P L³ / (3 delta)), and from its "
           "first and second frequencies (tip mass included; at fixed mass f_k scales with sqrt(EI), so "
           "EI_eff = EI (f_k / f_k,EB)²). `mujoco` is the hinge chain of N links under each stiffness rule (`naive`: "
           "EI/h at every hinge; `half-root`: 2 EI/h at the clamp; `f1-matched`: the half-root springs times s, "
           "f1 matched by construction; `f1f2-matched`: plus a rank-one tendon matching f2 as well), "
           "`mujoco-flex` the 1-D flexcomp cable of N segments (no spring constant, E and r only)"]
    if beam is not None:
        out.append(f"; beam of `{calibration.get('scenario', '')}`: E = {beam.youngs_modulus / 1e9:g} GPa, "
                   f"I = {beam.second_moment:.4g} m⁴, L = {beam.length:g} m, tip mass {beam.tip_mass * 1e3:g} g")
    out.append(f". {calibration.get('version', '')}; {len(rows)} models in "
               f"{calibration.get('wall_time_s', math.nan):.2f} s.\n\n![MuJoCo stiffness calibration]"
               f"(figures/{figure_name})\n\n")
    table = []
    for engine, rule in _calibration_models(rows):
        for r in sorted((r for r in rows if (r.engine, r.rule) == (engine, rule)), key=lambda r: r.links):
            table.append([f"`{engine}`", f"`{rule}`", r.links, f"{r.static_ratio:.6f}", f"{r.f1_ratio:.6f}",
                          f"{r.f2_ratio:.6f}", f"{r.f1_hz:.5g}", f"{r.f2_hz:.5g}",
                          f"{r.stiffness_scale:.6f}" if rule != FLEX else "–"])
    out.append(markdown_table(["engine", "rule", "links N", "EI_eff/EI static", "EI_eff/EI from f1",
                               "EI_eff/EI from f2", "f1 [Hz]", "f2 [Hz]", "spring scale s"], table))
    out.append("\n`f1-matched` and `f1f2-matched` reproduce f1 (and f2) by construction: their 1.000000 is the "
               "eigen-solver's round-off, not a measurement. Every hinge chain takes these springs from the same "
               "rules (`crossval/reference/chain.py`): the `mujoco` rows hold for `mujoco-native`, `drake`, "
               "`drake-discrete` and `chain-exact` too (their mass matrices agree with MuJoCo's to 5e-12, "
               "tests/test_chain_exact.py).\n")
    if calibration.get("answer"):
        out.append(f"\n**What to set in MuJoCo for a beam of E, I, L.** {calibration['answer']}\n")
    return "".join(out)


def damage_boundary_figure(boundaries, path: Path) -> Path:
    """Left: each engine's damage boundary (peak vs velocity change) with the exact modal one and its asymptotes;
    right: each engine's critical peak relative to the exact modal one, against the pulse duration."""
    plt = pyplot()
    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 4.6))
    order = [b.engine for b in boundaries]
    first = boundaries[0]
    closed = first.closed_form
    durations = np.array([p.duration for p in first.points])
    exact = np.array(closed["peaks"])
    left.loglog(2 * exact * durations / math.pi, exact / STANDARD_GRAVITY, "k--", lw=1,
                label="exact modes (closed form)")
    for b in boundaries:
        found = b.found
        colour, style = engine_style(b.engine, engines.get(b.engine).CAPABILITIES, order)
        left.loglog([p.velocity_change for p in found], [p.peak / STANDARD_GRAVITY for p in found], color=colour,
                    ls=style, marker="o", ms=3, label=f"{b.engine}")
        peaks = {p.duration: p.peak for p in found}
        ratio = [(t / b.first_period, peaks[t] / e - 1) for t, e in zip(durations, exact) if t in peaks]
        if ratio:
            right.semilogx(*zip(*ratio), color=colour, ls=style, marker="o", ms=3, label=b.engine)
    left.axhline(closed["critical_acceleration"] / STANDARD_GRAVITY, color="0.5", ls=":", lw=1)
    left.axvline(closed["critical_velocity_change_first_mode"], color="0.5", ls=":", lw=1)
    left.set_xlabel("velocity change [m/s]")
    left.set_ylabel("critical peak acceleration [g]")
    left.set_title("damage boundary (half-sine): damage above and right of the curve", fontsize=9)
    left.legend(fontsize=7)
    right.axhline(0.0, color="k", lw=0.8)
    right.set_xlabel("pulse duration / first beam period")
    right.set_ylabel("critical peak / exact modal one - 1")
    right.set_title("each engine against the closed form (undamped)", fontsize=9)
    right.legend(fontsize=7)
    fig.suptitle(f"{first.scenario}: damage boundary of the critical component (allowable "
                 f"{first.allowable / 1e6:.0f} MPa); dotted: critical acceleration and first-mode velocity change",
                 fontsize=9)
    return save_figure(fig, path)


def _damage_boundary_markdown(boundaries, checks, figure_name: str) -> str:
    first = boundaries[0]
    closed = first.closed_form
    out = [f"\n## Damage boundary curves (ASTM D3332, half-sine pulses)\n\n![damage boundary](figures/{figure_name})\n\n"
           f"The product of `{first.scenario}` on a shock machine (`excitation.kind = \"half-sine\"`: the main body's "
           f"motion prescribed, the cushion unused). For each of {len(first.points)} pulse durations from "
           f"{first.points[0].duration * 1e3:.3g} to {first.points[-1].duration * 1e3:.3g} ms (T1 / 20 to 10 T1, T1 = "
           f"{first.first_period * 1e3:.3g} ms the first beam period) the peak at which the largest root stress "
           f"reaches the allowable {first.allowable / 1e6:.0f} MPa, by the secant method to 1e-4 of the stress. "
           f"Closed forms from the exact modes: critical acceleration (quasi-static, every mode) "
           f"{closed['critical_acceleration']:.1f} m/s² = {closed['critical_acceleration'] / STANDARD_GRAVITY:.1f} g; "
           "the first "
           f"mode's critical velocity change (impulse) {closed['critical_velocity_change_first_mode']:.3f} m/s. Between "
           "them the half-sine boundary dips below the critical acceleration (the half-sine's largest shock "
           "amplification is 1.77), and below ~T1 / 10 the higher modes take the boundary under the first mode's "
           "velocity change: an Euler-Bernoulli clamp has no finite critical velocity change for an ideal impulse, "
           "so the shortest pulse is where it is read. The dashed curve is the exact modal boundary "
           f"({closed['modes']} modes, each in closed form{', undamped' if closed.get('undamped') else ''}).\n\n"]
    rows = []
    for b in boundaries:
        exact = dict(zip([p.duration for p in first.points], closed["peaks"]))
        worst = max((abs(p.peak / exact[p.duration] - 1) for p in b.found if p.duration in exact), default=math.nan)
        runs = sum(p.evaluations for p in b.points)
        rows.append([f"`{b.engine}`", b.version, f"`{settings_text(_short(b.settings))}`",
                     f"{b.critical_acceleration:.1f} ({b.critical_acceleration / STANDARD_GRAVITY:.1f} g)",
                     f"{b.critical_velocity_change:.3f}", _pct(worst),
                     ", ".join(f"{p.duration / b.first_period:.3g} T1 ({100 * d:+.1f} %)"
                               for p, d in b.beyond_requirement()) or "none",
                     f"{runs} runs, {b.wall_time_s:.1f} s", "; ".join(b.failures) or "–"])
    out.append(markdown_table(["engine", "version", "settings", "critical acceleration, longest pulse [m/s²]",
                               "critical velocity change, shortest pulse [m/s]", "worst |diff| from exact modes",
                               f"**beyond the requirement** ({100 * first.requirement:g} % of the exact peak)",
                               "cost", "failures"], rows))
    out.append("\nSettings: the reference at its defaults; each simulator at its cheapest settings that met 1 % on "
               "the three peaks over the quick envelope of drops (the table above), else its defaults.\n")
    if checks:
        out.append("\n## Cushion check: the drop's equivalent half-sine on the damage boundary, beside the drop "
                   "itself\n\nThe textbook way to choose a cushion: replace the main body's deceleration pulse by "
                   "the half-sine of the same peak and velocity change and read the damage boundary at its duration "
                   f"(safe if the peak is below the critical peak there). Engine `{checks[0].engine}` for both. "
                   "Textbook error: the equivalent half-sine's peak root stress over the drop's own, minus 1 "
                   "(negative: the textbook method underestimates the stress, unsafe).\n\n")
        rows = []
        for c in checks:
            verdict = ("agree" if c.agree else "**disagree**")
            rows.append([c.scenario, f"{c.pulse_peak:.1f}", f"{c.pulse_duration * 1e3:.2f}",
                         f"{c.velocity_change:.3f}", f"{c.critical_peak:.1f}" + (
                             f" (**{100 * c.boundary_deviation:+.1f} % from the exact modal one**)"
                             if c.beyond_requirement else ""), f"{100 * c.textbook_margin:+.1f} %",
                         f"{c.direct_stress / 1e6:.1f}", f"{100 * c.direct_margin:+.1f} %",
                         f"{c.equivalent_stress / 1e6:.1f}",
                         (f"**{100 * c.textbook_error:+.1f} %**" if c.textbook_error < 0
                          else f"{100 * c.textbook_error:+.1f} %"), verdict + ("" if c.complete else
                                                                                " (pulse cut by the window)")])
        out.append(markdown_table(["drop", "peak [m/s²]", "equivalent T [ms]", "Δv [m/s]", "critical peak at T [m/s²]",
                                   "textbook margin", "drop's stress [MPa]", "direct margin",
                                   "equivalent pulse's stress [MPa]", "textbook error", "verdicts"], rows))
        unsafe = [c for c in checks if c.textbook_error < 0]
        worst = min(checks, key=lambda c: c.textbook_error)
        out.append(f"\nThe two methods agree on {sum(c.agree for c in checks)} of {len(checks)} drops. "
                   + (f"The textbook method underestimates the stress on {len(unsafe)} "
                      f"({', '.join(c.scenario for c in unsafe)}), worst `{worst.scenario}` by "
                      f"{-100 * worst.textbook_error:.1f} %: its pulse is not a half-sine (shape factor), so the "
                      "same peak and velocity change load the beam differently. "
                      if unsafe else "It overestimates the stress on every drop here (conservative). ")
                   + "On the others the half-sine overestimates: it is conservative by the margins above.\n")
    return "".join(out)


def write_studies_page(runset, folder, figures) -> list[Path]:
    """Write ``studies.md`` and its figures from ``runset.studies``; return the paths."""
    folder, figures = Path(folder), Path(figures)
    data = runset.studies
    written: list[Path] = []
    timings = data.get("timings", {})
    out = ["# Studies beyond the paper\n\n"
           "Convergence and accuracy vs cost of every engine against the converged reference of its kinematics; "
           "design answers (critical drop "
           "height and cushion nonlinearity, a damage-boundary map); the physical drop through rebound. Quick "
           f"versions, computed by this `python -m crossval all` in {timings.get('total', math.nan):.1f} s; "
           "`python -m crossval converge SCENARIO --engine E` runs a full ladder.\n"]

    envelopes = data.get("envelope", {})
    if envelopes:
        out.append(_envelope_markdown(envelopes))
    studies: dict[str, ConvergenceStudy] = data.get("convergence", {})
    if studies:
        out.append("\n## Accuracy vs cost (baseline)\n\nWhich settings does a user need for 1 % or 0.1 % on the "
                   "three compared peaks, and what does a drop then cost?\n\n")
        rows = []
        for engine, study in studies.items():
            d = study.default
            rows.append([f"`{engine}`", study.version]
                        + [f"`{settings_text(p.settings)}` ({p.wall_time_s:.4f} s)" if p else "not reached"
                           for p in study.recommendations.values()]
                        + [f"{_pct(d.max_error)} at {d.wall_time_s:.4f} s" if d and d.ok else "–"])
        out.append("For contrast, the same ladders on the baseline alone (a baseline-only pick may be a "
                   "cancellation of errors that holds nowhere else: use the worst-case table above):\n\n")
        out.append(markdown_table(["engine", "version", *[f"cheapest for ≤ {100 * t:g} % (baseline only)"
                                                          for t in THRESHOLDS],
                           "default settings: max error, wall"], rows))
        by_scenario: dict[str, list[ConvergenceStudy]] = {}
        for study in studies.values():
            by_scenario.setdefault(study.scenario, []).append(study)
        for name, group in by_scenario.items():
            path = pareto_figure(group, figures / f"{name}_pareto.png")
            written.append(path)
            out.append(f"\n![accuracy vs cost, {name}](figures/{path.name})\n\nLeft: the largest of the three peak "
                       "errors; right: the largest 1 - ISO/TS 18571 R over the three channels (0 = identical "
                       f"histories, drawn at {ISO_FLOOR:g}); staircase = Pareto front (the best accuracy an engine "
                       "offers for that cost), star = default settings. Measured on the baseline only.\n")
        for study in studies.values():
            out.append(convergence_markdown(study))

    critical: list[CriticalValue] = data.get("critical", [])
    if critical:
        out.append(_critical_markdown(critical))

    dmap: DamageMap | None = data.get("damage_map")
    if dmap is not None:
        path = damage_map_figure(dmap, figures / f"{dmap.scenario}_damage_map.png", critical)
        written.append(path)
        out.append(_damage_map_markdown(dmap, path.name))

    phys: PhysicalDropStudy | None = data.get("physical_drop")
    if phys is not None:
        path = physical_drop_figure(phys, figures / f"{phys.scenario}_vs_paper.png")
        written.append(path)
        out.append(_physical_drop_markdown(phys, path.name))

    boundaries = data.get("damage_boundary") or []
    if boundaries:
        path = damage_boundary_figure(boundaries, figures / f"{boundaries[0].scenario}_damage_boundary.png")
        written.append(path)
        out.append(_damage_boundary_markdown(boundaries, data.get("cushion_check") or [], path.name))

    calibration = data.get("calibration")
    if calibration and calibration.get("rows"):
        path = calibration_figure(calibration["rows"], figures / "mujoco_stiffness_calibration.png")
        written.append(path)
        out.append(_calibration_markdown(calibration, path.name))
    page = folder / "studies.md"
    atomic_write_text(page, "".join(out))
    return written + [page]
