"""Scales: every engine at its defaults on the paper's drop rescaled two decades each way in stiffness, length
and mass, against the reference of its kinematics.

Why similarity.  An engine whose tolerances or automatic steps are absolute numbers tuned on the paper's drop works
there and breaks elsewhere (issue 12: Exudyn's absolute Newton tolerance 1e-6 on a beam 100 times stiffer).  The
cleanest probe is a scenario that *is* the paper's drop in other units: every input multiplied by its dimension's
scale, ``L^a M^b T^c`` for length, mass and time factors (lambda, mu, tau), so every dimensionless group (tip mass
ratio, slenderness, beam over main-body frequency, cushion nonlinearity ``e A^2 / k0``, deflection over length,
steps per period) is the paper's.  The exact solution is the paper's, its peaks scaled (displacement lambda,
acceleration lambda / tau^2, stress mu / (lambda tau^2)); a scale-free engine makes the paper's relative errors on
every case, and whatever else it makes comes from an absolute number.  The three families:

- *stiffness* x s (0.01, 100): E, the cushion's k0 and e, and the stress limits x s (tau = s^-1/2, lambda = mu =
  1).  The cushion scales with the beam: a beam alone 100 times softer (E x 0.01) would have its first frequency
  (19.6 Hz) on the main body's (14.3 Hz), resonate with the cushion pulse and deflect ~40 % of L beyond the
  elastic limit: a different, non-slender problem no linear engine represents, not the paper's at another
  scale.  Keeping k0 / E fixed keeps f1 / f_main = 13.7.  The drop height follows the impact speed, H x s
  (v0 ~ lambda / tau; g is kept, it only sets v0 since gravity is off during the impact), so the cushion
  compresses as far as in the paper: 6 mm and 60 m.  The window x s^-1/2 (0.5 s, 5 ms) covers the same part of the
  main body's contact period.  The stress limits x s keep the yield strain (no material is 2e13 Pa stiff anyway).
- *length* x lambda (0.01, 100), the replica of the paper's drop in the same materials at the same impact speed:
  lengths x lambda (beam length and radius together: L / r = 33 stays slender), masses x lambda^3 (the density is
  the material's, so the main body and the tip mass scale with the beam's own mass), time x lambda (E and rho
  fixed set tau = lambda), so k0 x lambda and e x lambda^-1 (a geometrically similar foam pad), the same drop
  height, the window x lambda: a 1 mm wire of 30 um radius on a 10 mg body (window 0.5 ms, f1 19.6 kHz), and a
  10 m pole of 0.3 m radius on a 10 000 t body (window 5 s, f1 1.96 Hz).
- *mass* x mu (0.01, 100): both masses and the beam's density x mu (the tip mass ratio is kept), stiffnesses and
  lengths fixed, so tau = mu^1/2; H x 1/mu keeps the compression (60 m, 6 mm), the window x mu^1/2 (5 ms, 0.5 s).

Plus the paper's drop itself (the control: what a scale-free engine scores everywhere) and the issue's own case,
the beam alone 100 times stiffer (``beam.youngs_modulus = 2e13``, nothing else changed): f1 = 1956 Hz, 137 times
the main body's, a quasi-static beam in the paper's window (not a similar problem: its errors may differ from the
paper's, but every engine must run it at its defaults within the default limits).

Verdicts per engine and case, at the engine's defaults (no per-case settings): ``pass`` / ``fail`` (the three peaks
within the engine's own claimed accuracy, its ``TOLERANCES``, against the reference of its kinematics:
``crossval.compare``'s ``claim_held``, not the user's requirement), ``refused``
(a SettingsError: one line naming the setting and the fix), ``failed`` (the engine ran and failed), ``unsupported``
(a feature the engine does not model). The references themselves (``fem``, ``fem-nl``) are judged at their
defaults against their converged settings (``converged_settings``) within :data:`REFERENCE_TOLERANCE`.  Each row
also says where the case lies outside the engine's validated envelope (``Engine.VALIDATED``: the similar cases
never do, the beam alone 100x stiffer does, its frequency ratio being 125): :attr:`ScaleStudy.acceptable` asks
every similar case to pass or be refused in one line, and the issue's case to pass, be refused, or fail flagged
outside that envelope (what every output's ``outside-validated-range`` warning already says).
The study computes data only (:class:`ScaleStudy` of :class:`ScaleRow`); ``crossval scales`` prints the table.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

from .. import engines, scenario as scenario_mod
from ..errors import CrossvalError
from ..exec.progress import Progress
from ..result import COMPARED, TimeHistory, jsonable
from ..scenario import Scenario

#: the paper's drop every case is derived from
BASE_SCENARIO = "hao_chen_2015"
#: a reference at its defaults against its converged settings: its defaults are documented to converge the peaks
#: to < 0.01 % (fem: tests/test_fem.py; fem-nl: crossval/reference/fem_nl.py, worst 4.8e-5 on the shipped
#: scenarios with a tip mass); 1e-4 is that claim, 10x below the tightest simulator tolerance (0.1 %)
REFERENCE_TOLERANCE = 1e-4

#: dimension (length, mass, time exponents) of every scenario key the similarity scales; the rest is
#: dimensionless (beam.damping_ratio, contact, section, coupling) and kept
DIMENSIONS: dict[str, tuple[int, int, int]] = {
    "main_body.mass": (0, 1, 0),
    "cushion.k0": (0, 1, -2),  # N/m
    "cushion.e": (-2, 1, -2),  # N/m^3
    "cushion.damping": (0, 1, -1),  # N s/m
    "beam.length": (1, 0, 0), "beam.radius": (1, 0, 0), "beam.outer_radius": (1, 0, 0),
    "beam.inner_radius": (1, 0, 0), "beam.width": (1, 0, 0), "beam.height": (1, 0, 0),
    "beam.density": (-3, 1, 0),
    "beam.youngs_modulus": (-1, 1, -2), "beam.allowable_stress": (-1, 1, -2), "beam.elastic_limit": (-1, 1, -2),
    "beam.tip_mass": (0, 1, 0),
    # g is kept (it only sets v0 = sqrt(2 g H) while gravity is off during the impact): H carries v0^2 ~ L^2 T^-2
    "drop.height": (2, 0, -2),
    "drop.duration": (0, 0, 1),
    # a prescribed pulse (zero for a drop, and kept zero): its peak acceleration and its duration
    "excitation.peak": (1, 0, -2),
    "excitation.duration": (0, 0, 1),
}


@dataclass(frozen=True)
class ScaleCase:
    """One rescaled drop: the similarity factors (length, mass, time) and any plain overrides on top."""

    label: str  #: e.g. "stiffness x100"
    family: str  #: "paper", "stiffness", "length", "mass" or "beam stiffness" (the issue's case)
    factor: float  #: the family's factor
    length: float = 1.0  #: lambda
    mass: float = 1.0  #: mu
    time: float = 1.0  #: tau
    overrides: Mapping[str, Any] = field(default_factory=dict)  #: applied after the similarity
    why: str = ""  #: one line: what the case is

    @property
    def similar(self) -> bool:
        """The exact paper's drop in other units (no plain overrides)."""
        return not self.overrides

    def scenario(self, base: Scenario) -> Scenario:
        """``base`` with every dimensional input times lambda^a mu^b tau^c, then ``overrides``; named
        ``<base>-<label>`` (letters, digits, ``_`` and ``-``)."""
        if base.cushion.curve_table:
            raise CrossvalError("scales: a measured cushion curve has no similarity rule here; use a cubic cushion")
        if base.drop.gravity_during_impact and (self.length, self.time) != (1.0, 1.0):
            raise CrossvalError("scales: drop.gravity_during_impact would need g scaled too; use a drop without it")
        data = scenario_mod.to_dict(base)
        values = {}
        for key, (a, b, c) in DIMENSIONS.items():
            section, name = key.split(".")
            if name not in data.get(section, {}):  # a section this version of the scenario does not have
                continue
            value = data[section][name]
            values[key] = value * self.length**a * self.mass**b * self.time**c if value else value
        values.update(self.overrides)
        scn = base.with_overrides(values)
        tag = "".join(ch if ch.isalnum() else "_" for ch in self.label).strip("_")
        return scenario_mod.from_dict({**scenario_mod.to_dict(scn), "name": f"{base.name}-{tag}",
                                       "description": f"{base.name} {self.label}: {self.why}"},
                                      name=f"{base.name}-{tag}", source=base.source)


def _family(name: str, factor: float, length: float, mass: float, time_: float, why: str) -> ScaleCase:
    return ScaleCase(f"{name} x{factor:g}", name, factor, length, mass, time_, why=why)


#: the cases: the paper's drop, two decades each side in stiffness, length and mass (exact similarity), and the
#: issue's beam alone 100 times stiffer (see the module docstring for each choice)
CASES: tuple[ScaleCase, ...] = (
    ScaleCase("paper", "paper", 1.0, why="the paper's drop: the control, what a scale-free engine scores everywhere"),
    _family("stiffness", 0.01, 1.0, 1.0, 10.0, "E, k0, e x0.01; H 6 mm, window 0.5 s"),
    _family("stiffness", 100.0, 1.0, 1.0, 0.1, "E, k0, e x100; H 60 m, window 5 ms"),
    _family("length", 0.01, 0.01, 1e-6, 0.01, "replica 1:100, same materials and v0; L 1 mm, m1 10 mg, window 0.5 ms"),
    _family("length", 100.0, 100.0, 1e6, 100.0, "replica 100:1, same materials and v0; L 10 m, m1 1e7 kg, window 5 s"),
    _family("mass", 0.01, 1.0, 0.01, 0.1, "m1, m2, rho x0.01; H 60 m, window 5 ms"),
    _family("mass", 100.0, 1.0, 100.0, 10.0, "m1, m2, rho x100; H 6 mm, window 0.5 s"),
    ScaleCase("beam E x100", "beam stiffness", 100.0, overrides={"beam.youngs_modulus": 2e13},
              why="the issue's case: the beam alone 100x stiffer, f1 1956 Hz, the paper's window"),
)


def case(label: str) -> ScaleCase:
    for c in CASES:
        if c.label == label:
            return c
    raise CrossvalError(f"scales: unknown case {label!r}; known: {', '.join(c.label for c in CASES)}")


def select_cases(text: str) -> list[ScaleCase]:
    """The cases named in a comma-separated list of labels ("length x0.01") or families ("stiffness"), in
    :data:`CASES` order; an unknown name is a one-line CrossvalError (``--cases``)."""
    wanted = [w.strip() for w in text.split(",") if w.strip()]
    if not wanted:
        raise CrossvalError("--cases: expected comma-separated case labels or families, got nothing")
    known = {c.label for c in CASES} | {c.family for c in CASES}
    unknown = [w for w in wanted if w not in known]
    if unknown:
        raise CrossvalError(f"--cases: unknown {', '.join(map(repr, unknown))}; known: "
                            f"{', '.join(dict.fromkeys([c.family for c in CASES] + [c.label for c in CASES]))}")
    return [c for c in CASES if c.label in wanted or c.family in wanted]


@dataclass
class ScaleRow:
    """One engine on one case at its defaults: the verdict, the three peak errors, the wall time."""

    engine: str
    case: str  #: ScaleCase.label
    verdict: str  #: "pass", "fail", "refused", "failed", "unsupported" or "no reference"
    reference: str  #: the engine it was judged against ("fem converged" for a reference itself)
    errors: dict = field(default_factory=dict)  #: channel -> relative peak error
    tolerances: dict = field(default_factory=dict)  #: channel -> allowed relative error
    wall_time_s: float = math.nan
    reason: str = ""  #: one line: why refused / failed / unsupported, or which channels fail
    settings_used: dict = field(default_factory=dict)  #: what the engine reports (steps used, ...)
    #: envelope quantity -> (value, low, high) where the case lies outside the engine's ``VALIDATED`` envelope (the
    #: ``outside-validated-range`` warning every output carries): its defaults were never shown to converge there
    outside: dict = field(default_factory=dict)

    @property
    def worst(self) -> tuple[float, str]:
        """(largest relative peak error, its channel); (nan, "") without a comparison."""
        if not self.errors:
            return math.nan, ""
        channel = max(self.errors, key=self.errors.get)
        return self.errors[channel], channel

    @property
    def acceptable(self) -> bool:
        """Passed, or refused / unsupported with a one-line message (an honest refusal)."""
        one_line = bool(self.reason) and "\n" not in self.reason
        return self.verdict == "pass" or (self.verdict in ("refused", "unsupported") and one_line)

    @property
    def explained(self) -> bool:
        """Acceptable, or a ``fail`` on a case outside the engine's validated envelope (flagged, with its warning):
        what the study accepts on a case that is not a similar copy of the paper's drop."""
        return self.acceptable or (self.verdict == "fail" and bool(self.outside))

    def to_dict(self) -> dict:
        worst, channel = self.worst
        return jsonable({"engine": self.engine, "case": self.case, "verdict": self.verdict, "outside": self.outside,
                         "reference": self.reference, "errors": self.errors, "tolerances": self.tolerances,
                         "worst_error": None if math.isnan(worst) else worst, "worst_channel": channel,
                         "wall_time_s": None if math.isnan(self.wall_time_s) else self.wall_time_s,
                         "reason": self.reason, "settings_used": self.settings_used})


@dataclass
class ScaleStudy:
    """Every engine x every case."""

    base: str
    cases: list  #: ScaleCase, in order
    engines: list  #: engine names, in order
    rows: list  #: ScaleRow
    wall_time_s: float

    def row(self, engine: str, label: str) -> ScaleRow | None:
        return next((r for r in self.rows if r.engine == engine and r.case == label), None)

    @property
    def acceptable(self) -> bool:
        """Every engine passes, or refuses in one line, on every similar case; on the others (the issue's beam
        alone) it may also fail where the case lies outside its validated envelope (:attr:`ScaleRow.explained`)."""
        similar = {c.label for c in self.cases if c.similar}
        return all(r.acceptable if r.case in similar else r.explained for r in self.rows)

    def to_dict(self) -> dict:
        return {"base": self.base, "wall_time_s": self.wall_time_s,
                "cases": [{"label": c.label, "family": c.family, "factor": c.factor, "length": c.length,
                           "mass": c.mass, "time": c.time, "overrides": dict(c.overrides), "why": c.why}
                          for c in self.cases],
                "engines": list(self.engines), "rows": [r.to_dict() for r in self.rows]}


def _run(name: str, scn: Scenario, settings: Mapping[str, Any] | None = None):
    """(result or None, verdict if not run, one-line reason, wall time) of one run at the given settings."""
    start = time.perf_counter()
    try:
        outcome = engines.run_safely(name, scn, settings, settings_errors_fail=True)
    except CrossvalError as exc:  # the scenario itself refused (it should not be: the cases are representable)
        return None, "refused", f"scenario refused: {' '.join(str(exc).split())}", time.perf_counter() - start
    wall = outcome.result.wall_time_s if outcome.ok else time.perf_counter() - start
    if outcome.ok:
        return outcome.result, "", "", wall
    reason = " ".join(outcome.error.split())
    if outcome.unsupported:
        return None, "unsupported", reason, wall
    return None, "refused" if reason.startswith("settings refused") else "failed", reason, wall


def _judge(name: str, label: str, reference_name: str, reference: TimeHistory, result: TimeHistory, wall: float,
           tolerances: Mapping[str, Any] | None = None) -> ScaleRow:
    from ..compare import compare

    pair = compare(reference, result, tolerances, channels=COMPARED, full=False)
    errors = {c: pair.channels[c].peak_error for c in COMPARED if c in pair.channels}
    allowed = {c: pair.channels[c].claim.rel for c in COMPARED if c in pair.channels}  # the engine's own claim
    failing = [f"{c} {100 * errors[c]:.3g} % > {100 * allowed[c]:.3g} %" for c in errors
               if not pair.channels[c].claim_held]
    settings = {k: v for k, v in result.settings.items() if k.endswith("_used")}
    return ScaleRow(name, label, "fail" if failing else "pass", reference_name, errors, allowed, wall,
                    "; ".join(failing), jsonable(settings))


def _outside(engine, scn: Scenario) -> dict:
    """Envelope quantity -> (value, low, high) of ``scn`` outside ``engine.VALIDATED``."""
    from ..validity import envelope_quantities

    quantities = envelope_quantities(scn)
    return {k: (float(quantities[k]), lo, hi) for k, (lo, hi) in engine.VALIDATED.items()
            if not lo <= quantities[k] <= hi}


def scale_study(engine_names: Sequence[str] | None = None, cases: Sequence[ScaleCase] = CASES,
                base: Scenario | str = BASE_SCENARIO, log: Callable[[str], None] | None = None,
                progress: bool = False) -> ScaleStudy:
    """Run every engine of ``engine_names`` (default: every available one) at its defaults on every case.

    The references of the engines' kinematics run once per case at their defaults (every other engine is judged
    against that run, as in ``crossval compare``); a reference asked for itself is also run at its converged
    settings and judged against them within :data:`REFERENCE_TOLERANCE`. ``progress``: a progress bar over the
    engine x case runs (on a terminal: ``crossval scales``).
    """
    start = time.perf_counter()
    base_scn = scenario_mod.load(base) if isinstance(base, str) else base
    names = list(engine_names) if engine_names is not None else [
        n for n in engines.names() if engines.get(n).availability()[0]]
    for name in names:
        engines.get(name)  # an unknown engine is the user's error (CrossvalError)
    rows = []
    with Progress(len(cases) * len(names), 0, progress, "scales", "run") as bar:
        for c in cases:
            _case_rows(c, base_scn, names, rows, log, bar)
    return ScaleStudy(base_scn.name, list(cases), names, rows, time.perf_counter() - start)


def _case_rows(c: ScaleCase, base_scn: Scenario, names: Sequence[str], rows: list, log, bar: Progress) -> None:
    """Every engine of ``names`` on case ``c``, a row each appended to ``rows`` (``bar`` advanced by one)."""
    scn = c.scenario(base_scn)
    references: dict[str, tuple] = {}

    def reference_run(kinematics: str):
        ref = engines.REFERENCES[kinematics]
        if ref not in references:
            references[ref] = _run(ref, scn)
        return ref, references[ref]

    for name in names:
        engine = engines.get(name)
        ok, why = engine.availability()
        if not ok:
            rows.append(ScaleRow(name, c.label, "failed", "", reason=f"unavailable: {why}"))
            bar.update()
            continue
        ref_name, (ref_result, ref_verdict, ref_reason, ref_wall) = reference_run(engine.CAPABILITIES.kinematics)
        if engine.CAPABILITIES.reference:  # the reference's defaults against its converged settings
            if ref_result is None:
                rows.append(ScaleRow(name, c.label, ref_verdict, f"{name} converged", wall_time_s=ref_wall,
                                     reason=ref_reason))
            else:
                fine, verdict, reason, _ = _run(name, scn, engine.converged_settings(scn))
                if fine is None:
                    rows.append(ScaleRow(name, c.label, "no reference", f"{name} converged",
                                         wall_time_s=ref_wall, reason=f"converged run: {reason}"))
                else:
                    table = {name: {ch: {"rel": REFERENCE_TOLERANCE, "abs_frac": 0.0} for ch in COMPARED}}
                    rows.append(_judge(name, c.label, f"{name} converged", fine, ref_result, ref_wall, table))
        else:
            result, verdict, reason, wall = _run(name, scn)
            if result is None:
                rows.append(ScaleRow(name, c.label, verdict, ref_name, wall_time_s=wall, reason=reason))
            elif ref_result is None:
                rows.append(ScaleRow(name, c.label, "no reference", ref_name, wall_time_s=wall,
                                     reason=f"{ref_name}: {ref_reason}"))
            else:
                rows.append(_judge(name, c.label, ref_name, ref_result, result, wall, scn.tolerances))
        rows[-1].outside = _outside(engine, scn)
        bar.update()
        if log:
            row = rows[-1]
            worst, channel = row.worst
            text = f"{100 * worst:.3g} % ({channel})" if channel else row.reason
            log(f"scales: {name:14s} {c.label:16s} {row.verdict:8s} {row.wall_time_s:7.2f} s  {text}")


def table_text(study: ScaleStudy) -> str:
    """Engine x case: verdict, worst peak error [%], wall [s]; then the reasons of every row that did not pass."""
    width = max(16, *(len(c.label) + 2 for c in study.cases))
    lines = [f"scales of {study.base}: every engine at its defaults ({study.wall_time_s:.1f} s); "
             "cell: verdict (* outside the engine's validated envelope), worst peak error %, wall s",
             f"{'engine':14s}" + "".join(f"{c.label:>{width + 9}s}" for c in study.cases)]
    notes = []
    for name in study.engines:
        cells = []
        for c in study.cases:
            row = study.row(name, c.label)
            if row is None:
                cells.append(f"{'-':>{width + 9}s}")
                continue
            worst, _ = row.worst
            error = f"{100 * worst:.3f}" if not math.isnan(worst) else "-"
            flag = "*" if row.outside else ""
            cells.append(f"{row.verdict + flag:>{width - 6}s} {error:>7s} {row.wall_time_s:6.2f}")
            if row.verdict != "pass":
                where = "; ".join(f"{k} = {v:.4g} outside the validated [{lo:.4g}, {hi:.4g}]"
                                  for k, (v, lo, hi) in row.outside.items())
                notes.append(f"  {name} on {c.label}: {row.verdict}: {row.reason}" + (f" ({where})" if where else ""))
        lines.append(f"{name:14s}" + "".join(cells))
    return "\n".join(lines + notes)


__all__ = ["BASE_SCENARIO", "CASES", "DIMENSIONS", "REFERENCE_TOLERANCE", "ScaleCase", "ScaleRow",
           "ScaleStudy", "case", "scale_study", "select_cases", "table_text"]
