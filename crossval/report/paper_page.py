"""``paper.md``: the paper's own studies reproduced — Tables 2 and 3, Figs. 4-7 — with the linear reference, as in
the paper, and the paper's second method (the engine that declares the paper's agreement figures)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import engines
from ..engines import PAPER_REFERENCE
from ..io import atomic_write_text
from ..reference.modes import PAPER_TABLE3_HZ
from ..result import COMPARED, settings_text
from .render import SI_DISPLAY, LABEL, engine_style, markdown_table, percent, pyplot, save_figure, thin


def paper_page(runset, folder: Path, figures: Path) -> list[Path]:
    runs = runset.runs
    out = ["# The paper's studies (Hao & Chen 2015), reproduced\n\n"
           "Numbers computed by this run; the paper's values where it prints them. "
           "Its Table 1 (extrema) did not survive in the seed text: each scenario page publishes ours.\n"]
    written = []
    base = runs.get("hao_chen_2015")
    out.append("\n## Table 3: natural frequencies of the critical component [Hz]\n\n")
    rows = [["paper Table 3"] + [f"{f:g}" for f in PAPER_TABLE3_HZ]]
    if base:
        exact = base.analytic_hz
        rows.append(["exact roots of the frequency equation"] + [f"{f:.3f}" for f in exact])
        for engine, freqs in base.frequencies.items():
            rows.append([f"`{engine}`"] + [f"{f:.3f} ({100 * (f / fa - 1):+.4f} %)" for f, fa in zip(freqs, exact)])
    out.append(markdown_table(["source", "mode 1", "mode 2", "mode 3", "mode 4", "mode 5"], rows))
    out.append("\nThe paper's modes 4-5 (12689, 21613 Hz) match a ~20-element FEM rather than the exact roots "
               "(12688.4, 21609.9 Hz).\n")

    out.append("\n## Table 2: frequency of the main component vs the cushion nonlinearity\n\n")
    rows = []
    f1 = base.analytic_hz[0] if base else float("nan")
    for row in runset.paper.get("table2", []):
        paper = row["paper_hz"]
        rows.append([f"{row['e'] / 1e6:g}", f"{paper:g}" if paper else "–", f"{row['exact_hz']:.3f}",
                     f"{row['harmonic_balance_hz']:.3f}",
                     f"{100 * (paper / row['exact_hz'] - 1):+.2f} %" if paper else "–",
                     f"{row['exact_hz'] / f1:.4f}"])
    out.append(markdown_table(["e [N/cm³]", "paper (VIM)", "exact period [Hz]", "harmonic balance [Hz]",
                               "paper vs exact", "main / first critical frequency"], rows))
    gaps = [row["paper_hz"] / row["exact_hz"] - 1 for row in runset.paper.get("table2", []) if row["paper_hz"]]
    spread = f"{100 * -max(gaps):.1f}-{100 * -min(gaps):.1f} %" if gaps else "–"
    out.append("\nThe exact period of the stated Duffing oscillator is obtained by energy quadrature (checked "
               f"against direct integration in the tests). The paper's values are {spread} lower than the exact "
               "ones and also below first-order harmonic balance, which should equal first-order VIM; we report "
               "the difference and do not tune parameters to hide it.\n")

    if base and base.reference is not None and base.reference.profiles is not None:
        path = figures / "fig4_profiles.png"
        _profiles_figure(base.reference, path)
        written.append(path)
        prof = base.reference.profiles
        where = {k: prof.x[np.argmax(np.abs(v).max(axis=0))] for k, v in
                 {"relative displacement": prof.rel_disp, "relative acceleration": prof.rel_acc,
                  "stress": prof.stress}.items()}
        out.append(f"\n## Figure 4: responses along the beam over time (`{PAPER_REFERENCE}`, baseline)\n\n"
                   f"![Fig. 4](figures/{path.name})\n\nLargest magnitudes along the beam: "
                   + ", ".join(f"{k} at x = {v * 1e3:.1f} mm" for k, v in where.items())
                   + " — the relative displacement and acceleration peak at the free end and the stress at the clamp, "
                     "as the paper states.\n")

    for method, rows_data in runset.paper.get("step_studies", {}).items():
        if not base or method not in base.comparisons:
            continue
        path = figures / f"fig5_{PAPER_REFERENCE}_vs_{method}.png"
        _overlay_figure({e: base.outcomes[e].result for e in (PAPER_REFERENCE, method)}, path,
                        f"Fig. 5: {PAPER_REFERENCE} vs {method}", runset)
        written.append(path)
        comparison = base.comparisons[method]
        agreement = engines.get(method).PAPER_AGREEMENT
        out.append(f"\n## Figure 5: FEM vs {method.upper()} (baseline)\n\n![Fig. 5](figures/{path.name})\n\n")
        out.append(markdown_table(["", *[LABEL[c] for c in COMPARED]], [
            [f"paper: FEM vs {method.upper()}"] + [percent(agreement[c]) for c in COMPARED],
            [f"this run: `{PAPER_REFERENCE}` vs `{method}` ({settings_text(base.outcomes[method].result.settings)})"]
            + [percent(comparison.channels[c].peak_error) for c in COMPARED]]))
        out.append("\nThe fully implicit scheme damps the beam's vibration numerically, at first order in the step; "
                   f"the acceleration, dominated by vibration, shows it most. Peak errors against `{PAPER_REFERENCE}` "
                   "as the step shrinks (baseline):\n\n")
        rows = []
        for row in rows_data:
            label = settings_text(row["settings"])
            if "error" in row:
                rows.append([label, f"failed: {row['error']}", "", "", ""])
                continue
            rows.append([label] + [percent(row["errors"][c]) for c in COMPARED] + [f"{row['wall_time_s']:.3f} s"])
        out.append(markdown_table(["settings", *[LABEL[c] for c in COMPARED], "wall"], rows))

    for title, key, label, fname in (
            ("Figure 6: tip-mass study", "tip", lambda s: s.beam.tip_mass, "fig6_tip_mass.png"),
            ("Figure 7: cushion study (main-component frequency)", "cushion", lambda s: s.cushion.e, "fig7_cushion.png")):
        cases = _sweep(runs, key, label)
        if len(cases) < 2:
            continue
        path = figures / fname
        _sweep_figure(cases, label, key, path, runset)
        written.append(path)
        out.append(f"\n## {title}\n\n![{title}](figures/{fname})\n\n")
        rows = []
        for r in cases:
            ref = r.reference
            if ref is None:
                continue
            s = r.scenario
            stress = ref.peak("root_stress").abs
            param = f"{s.beam.tip_mass:g} kg" if key == "tip" else f"{s.cushion.e / 1e6:g} N/cm³"
            rows.append([param] + [f"{ref.peak(c).abs * SI_DISPLAY[c][0]:.5g} {SI_DISPLAY[c][1]}"
                                   for c in COMPARED]
                        + [f"**exceeds {s.beam.allowable_stress / 1e6:g} MPa**" if stress > s.beam.allowable_stress
                           else f"below {s.beam.allowable_stress / 1e6:g} MPa"])
        out.append(markdown_table(["case", *[f"peak {LABEL[c]} ({PAPER_REFERENCE})" for c in COMPARED],
                                   "allowable stress"], rows))
    page = folder / "paper.md"
    atomic_write_text(page, "".join(out))
    return written + [page]


def _sweep(runs, key: str, param) -> list:
    """Bilateral two-way cases of one parameter study, the baseline included, sorted by the parameter."""
    base = runs.get("hao_chen_2015")
    cases = [r for r in runs.values() if r.scenario.group.startswith(key)]
    if base:
        cases.append(base)
    return sorted(cases, key=lambda r: param(r.scenario))


def _profiles_figure(result, path: Path) -> None:
    plt = pyplot()
    prof = result.profiles
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for ax, (title, data, scale, unit) in zip(axes, (
            ("relative displacement", prof.rel_disp, 1e3, "mm"), ("relative acceleration", prof.rel_acc, 1.0, "m/s²"),
            ("bending stress", prof.stress, 1e-6, "MPa"))):
        mesh = ax.pcolormesh(prof.x * 1e3, prof.time * 1e3, data * scale, shading="nearest", cmap="RdBu_r")
        fig.colorbar(mesh, ax=ax, label=unit)
        ax.set_xlabel("x along the beam [mm]")
        ax.set_ylabel("time [ms]")
        ax.set_title(title)
    fig.suptitle(f"Fig. 4: responses along the cantilever ({result.engine}, baseline)")
    fig.tight_layout()
    save_figure(fig, path)


def _overlay_figure(results: dict, path: Path, title: str, runset) -> None:
    plt = pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    for ax, channel in zip(axes, COMPARED):
        scale, unit = SI_DISPLAY[channel]
        for engine, result in results.items():
            color, style = engine_style(engine, runset.capabilities.get(engine), list(runset.engines))
            t, y = thin(result.time, result[channel])
            ax.plot(t * 1e3, y * scale, linestyle=style, color=color, lw=1.1, label=engine)
        ax.set_xlabel("time [ms]")
        ax.set_ylabel(f"{LABEL[channel]} [{unit}]")
        ax.grid(alpha=0.3)
    axes[0].legend()
    fig.suptitle(title)
    fig.tight_layout()
    save_figure(fig, path)


def _sweep_figure(cases, param, key, path: Path, runset) -> None:
    plt = pyplot()
    fig, axes = plt.subplots(2, 3, figsize=(13, 7))
    values = [param(r.scenario) for r in cases]
    xscale = 1e3 if key == "tip" else 1e-6
    xlabel = "tip mass [g]" if key == "tip" else "cushion e [N/cm³]"
    for col, channel in enumerate(COMPARED):
        scale, unit = SI_DISPLAY[channel]
        ax = axes[0, col]
        for r, v in zip(cases, values):
            if r.reference is not None:
                t, y = thin(r.reference.time, r.reference[channel])
                ax.plot(t * 1e3, y * scale, lw=1.0, label=f"{v * xscale:g}")
        ax.set_xlabel("time [ms]")
        ax.set_ylabel(f"{LABEL[channel]} [{unit}] ({PAPER_REFERENCE})")
        ax.grid(alpha=0.3)
        ax = axes[1, col]
        engines = sorted({e for r in cases for e, o in r.outcomes.items() if o.ok})
        for engine in engines:
            xs = [v * xscale for r, v in zip(cases, values) if engine in r.outcomes and r.outcomes[engine].ok]
            ys = [r.outcomes[engine].result.peak(channel).abs * scale for r in cases
                  if engine in r.outcomes and r.outcomes[engine].ok]
            color, style = engine_style(engine, runset.capabilities.get(engine), list(runset.engines))
            ax.plot(xs, ys, linestyle=style, marker="o", color=color, label=engine)
        if channel == "root_stress":
            ax.axhline(cases[0].scenario.beam.allowable_stress * scale, color="r", lw=1, label="allowable")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(f"peak {LABEL[channel]} [{unit}]")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(title=xlabel, fontsize=8)
    axes[1, 2].legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)


