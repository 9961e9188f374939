"""Comparator: line two time histories of one scenario up and judge every compared channel.

Two numbers per channel, kept apart:

- the **requirement** (the user's and the product's: the scenario's ``[acceptance]`` table or ``--require``, 1 %
  by default, the same for every engine) decides the **verdict**: pass when ``|error| + U`` is within its band,
  fail when ``|error| - U`` exceeds it, undecidable otherwise (``U``: the reference peak's expanded numerical
  uncertainty, ``verification.judge``);
- the engine's **claim** (its own ``TOLERANCES``, which a scenario's ``[tolerances.ENGINE.CHANNEL]`` may override)
  is shown as held or broken beside the verdict and never decides it.

Both bands are ``metrics.Tolerance.band``. Compute only: a :class:`PairComparison` is data; the report and the
plots are drawn from it elsewhere.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from . import engines, metrics, verification
from .errors import ScenarioError
from .filters import filter_history
from .metrics import IsoRating, Tolerance
from .result import CHANNELS, COMPARED, Peak, TimeHistory


#: the accuracy requirement on every compared channel unless the scenario's [acceptance] or --require says
#: otherwise: 1 % of the peak (docs/physics.md, "The accuracy requirement")
DEFAULT_REQUIREMENT_REL = 0.01
DEFAULT_REASON = "default 1 % (docs/physics.md)"


def claim_for(engine: str, channel: str, overrides: Mapping[str, Any] | None = None) -> Tolerance:
    """The accuracy ``engine`` claims on ``channel`` against its reference: the engine's declared ``TOLERANCES``,
    unless the scenario's ``[tolerances.ENGINE.CHANNEL]`` table (keys ``rel``, ``abs_frac``) overrides it. A claim
    never decides a verdict; it is shown as held or broken beside it."""
    base = engines.get(engine).tolerance(channel)
    tables = overrides or {}
    if not isinstance(tables, Mapping) or not isinstance(tables.get(engine, {}), Mapping):
        raise ScenarioError(f"tolerances.{engine}: expected tables [tolerances.{engine}.CHANNEL] with keys rel "
                            "and/or abs_frac")
    table = tables.get(engine, {}).get(channel)
    if table is None:
        return base
    if not isinstance(table, Mapping) or set(table) - {"rel", "abs_frac"}:
        raise ScenarioError(f"tolerances.{engine}.{channel}: expected a table with keys rel and/or abs_frac")
    try:
        return Tolerance(float(table.get("rel", base.rel)), float(table.get("abs_frac", base.abs_frac)),
                         "claim set in the scenario file")
    except (TypeError, ValueError) as exc:
        raise ScenarioError(f"tolerances.{engine}.{channel}: {exc}") from None


def requirement_for(channel: str, acceptance: Mapping[str, Any] | None = None) -> Tolerance:
    """The user's accuracy requirement on ``channel``, the same for every engine: the scenario's
    ``[acceptance.CHANNEL]`` (``rel``, ``abs`` in the channel's unit; ``--require`` writes it too), else 1 %."""
    entry = (acceptance or {}).get(channel)
    if entry is None:
        return Tolerance(DEFAULT_REQUIREMENT_REL, 0.0, DEFAULT_REASON)
    return Tolerance(float(entry["rel"]), 0.0, "set by [acceptance] or --require",
                     absolute=float(entry.get("abs", 0.0)))


def requirements(acceptance: Mapping[str, Any] | None = None) -> dict[str, Tolerance]:
    """Compared channel -> requirement (:func:`requirement_for`)."""
    return {c: requirement_for(c, acceptance) for c in COMPARED}


def parse_require(values) -> dict[str, float]:
    """``--require`` values -> {channel: rel}: ``"1%"`` for every compared channel, ``"root_stress=0.5%"`` for one;
    repeatable, a later value wins. A bad value is one ``CrossvalError`` naming the option and the fix."""
    from .errors import CrossvalError

    out: dict[str, float] = {}
    example = "e.g. --require 1% or --require root_stress=0.5%"
    for text in values or []:
        channel, _, amount = str(text).rpartition("=")
        channel, amount = channel.strip(), amount.strip()
        if channel and channel not in COMPARED:
            raise CrossvalError(f"--require {text!r}: {channel!r} is not a compared channel; use one of "
                                f"{', '.join(COMPARED)} ({example})")
        if not amount.endswith("%"):
            raise CrossvalError(f"--require {text!r}: give a percentage of the peak, {example}")
        try:
            percent = float(amount[:-1])
        except ValueError:
            raise CrossvalError(f"--require {text!r}: {amount!r} is not a percentage, {example}") from None
        if not (math.isfinite(percent) and 0 < percent < 100):
            raise CrossvalError(f"--require {text!r}: the percentage must be above 0 and below 100, {example}")
        for c in [channel] if channel else COMPARED:
            out[c] = percent / 100
    return out


def with_requirement(scn, require: Mapping[str, float] | None):
    """``scn`` with ``--require``'s channels' requirement replaced (``rel``; ``abs`` 0), an [acceptance] override."""
    if not require:
        return scn
    overrides = {}
    for channel, rel in require.items():
        overrides.update({f"acceptance.{channel}.rel": rel, f"acceptance.{channel}.abs": 0.0})
    return scn.with_overrides(overrides)


@dataclass
class ChannelComparison:
    """All metrics of one channel of one engine pair, the verdict at the requirement and the engine's claim."""

    channel: str
    unit: str
    reference_peak: Peak
    compared_peak: Peak
    peak_error: float  #: ||peak_cmp| - |peak_ref|| / |peak_ref|, the paper's measure (metrics.peak_relative_error)
    peak_time_difference: float  #: [s], compared minus reference
    nrmse: float  #: RMS difference over the reference's range
    sprague_geers: tuple[float, float, float]  #: magnitude, phase, comprehensive
    iso: IsoRating | None
    time_shift: float  #: cross-correlation estimate [s] (reported, not applied)
    requirement: Tolerance  #: the user's requirement, the same for every engine on the scenario
    band: float  #: the requirement's allowed absolute peak deviation [unit], drawn in the error plot
    verdict: str  #: "pass", "fail" or "undecidable" at the requirement (verification.judge)
    claim: Tolerance  #: the engine's claimed accuracy (its TOLERANCES or the scenario's override)
    claim_band: float  #: the claim's allowed absolute peak deviation [unit]
    claim_held: bool  #: the peak deviation is within the claim's band
    time: np.ndarray = field(repr=False)  #: common time base
    reference: np.ndarray = field(repr=False)
    compared: np.ndarray = field(repr=False)

    reference_uncertainty: float | None = None  #: U of the reference peak [unit] (None: not estimated)

    @property
    def passed(self) -> bool:
        return self.verdict == "pass"

    @property
    def deviation(self) -> float:
        """||peak_cmp| - |peak_ref|| [unit]: what both bands are compared with."""
        return abs(abs(self.compared_peak.value) - abs(self.reference_peak.value))

    @property
    def difference(self) -> np.ndarray:
        return self.compared - self.reference

    def to_dict(self) -> dict[str, Any]:
        iso = self.iso
        return {
            "unit": self.unit,
            "reference_peak": {"value": self.reference_peak.value, "time": self.reference_peak.time},
            "compared_peak": {"value": self.compared_peak.value, "time": self.compared_peak.time},
            "peak_error": self.peak_error, "peak_time_difference_s": self.peak_time_difference,
            "nrmse": self.nrmse, "time_shift_s": self.time_shift,
            "sprague_geers": dict(zip(("M", "P", "C"), self.sprague_geers)),
            "iso18571": None if iso is None else {
                "R": iso.overall, "grade": iso.grade, "corridor": iso.corridor, "phase": iso.phase,
                "magnitude": iso.magnitude, "slope": iso.slope},
            "requirement": {"rel": self.requirement.rel, "abs": self.requirement.absolute, "band": self.band,
                            "unit": self.unit, "reason": self.requirement.reason},
            "reference_uncertainty": self.reference_uncertainty,
            "verdict": self.verdict, "passed": self.passed,
            "claim": {"rel": self.claim.rel, "abs_frac": self.claim.abs_frac, "band": self.claim_band,
                      "unit": self.unit, "reason": self.claim.reason},
            "claim_held": self.claim_held,
        }


@dataclass
class PairComparison:
    """One compared engine against its reference on one scenario."""

    scenario: str
    reference_engine: str
    compared_engine: str
    channels: dict[str, ChannelComparison]
    not_provided: tuple[str, ...] = ()  #: channels one of the two engines does not provide
    cfc: int | None = None  #: CFC class the accelerations were filtered with before scoring (None: raw)

    @property
    def verdict(self) -> str:
        """At the requirement: "fail" if any compared channel fails, else "undecidable" if any is, else "pass"."""
        verdicts = {self.channels[c].verdict for c in COMPARED if c in self.channels}
        return "fail" if "fail" in verdicts else "undecidable" if "undecidable" in verdicts else "pass"

    @property
    def passed(self) -> bool:
        return self.verdict == "pass"

    @property
    def failed(self) -> bool:
        return self.verdict == "fail"

    @property
    def broken_claims(self) -> list[str]:
        """Compared channels on which the engine's claimed accuracy did not hold."""
        return [c for c in COMPARED if c in self.channels and not self.channels[c].claim_held]

    @property
    def claims_held(self) -> bool:
        return not self.broken_claims

    def to_dict(self) -> dict[str, Any]:
        return {"scenario": self.scenario, "reference": self.reference_engine, "compared": self.compared_engine,
                "verdict": self.verdict, "passed": self.passed, "claims_held": self.claims_held,
                "broken_claims": self.broken_claims, "not_provided": list(self.not_provided),
                "filter": f"CFC {self.cfc}" if self.cfc else "none",
                "channels": {k: v.to_dict() for k, v in self.channels.items()}}


def compare(reference: TimeHistory, compared: TimeHistory, tolerances: Mapping[str, Any] | None = None,
            channels=tuple(CHANNELS), max_shift_fraction: float = 0.1,
            uncertainty: Mapping[str, float] | None = None, full: bool = True, cfc: int | None = None,
            acceptance: Mapping[str, Any] | None = None) -> PairComparison:
    """Align ``compared`` to ``reference`` on a common time base and score each channel.

    The common base is the overlap of both windows at the coarser of the two steps; peaks are taken from each
    engine's own samples (interpolation would clip them).  A time shift is estimated by cross-correlation and
    reported, never applied.  ``acceptance`` is the scenario's ``[acceptance]`` table (the requirement, 1 % where
    it names no channel); ``tolerances`` its ``[tolerances]`` table (claims overrides).  ``uncertainty``
    (channel -> expanded u_num of the reference peak, in the channel's unit) widens the verdict's decision: pass
    when ``|error| + U`` is within the requirement, fail when ``|error| - U`` exceeds it, else undecidable.
    ``full=False`` skips the history metrics (ISO/TS 18571, Sprague-Geers, NRMSE, time shift: nan / None), for a
    peaks-only comparison. ``cfc``: filter both histories' accelerations with that CFC class first
    (``filters.filter_history``); the reference's ``uncertainty`` is then still that of its raw peaks.
    """
    if reference.scenario != compared.scenario:
        raise ValueError(f"cannot compare runs of different scenarios: {reference.scenario} vs {compared.scenario}")
    reference, compared = filter_history(reference, cfc), filter_history(compared, cfc)
    time = metrics.common_time_base(reference.time, compared.time)
    out = {}
    both = [c for c in channels if reference.provides(c) and compared.provides(c)]
    for channel in both:
        ref = metrics.resample(reference.time, reference[channel], time)
        cmp_ = metrics.resample(compared.time, compared[channel], time)
        ref_peak, cmp_peak = reference.peak(channel), compared.peak(channel)
        claim = claim_for(compared.engine, channel, tolerances)
        requirement = requirement_for(channel, acceptance)
        band, claim_band = requirement.band(reference[channel]), claim.band(reference[channel])
        deviation = abs(abs(cmp_peak.value) - abs(ref_peak.value))
        iso = None
        if full and channel in COMPARED:  # the main-body channels are informative: no ISO rating for them
            try:
                iso = metrics.iso18571(time, ref, cmp_)
            except ValueError:
                iso = None
        u = None if uncertainty is None else uncertainty.get(channel)
        out[channel] = ChannelComparison(
            channel=channel, unit=CHANNELS[channel][0], reference_peak=ref_peak, compared_peak=cmp_peak,
            peak_error=metrics.peak_relative_error(ref_peak.value, cmp_peak.value),
            peak_time_difference=cmp_peak.time - ref_peak.time,
            nrmse=metrics.nrmse(ref, cmp_) if full else float("nan"),
            sprague_geers=metrics.sprague_geers(ref, cmp_) if full else (float("nan"),) * 3, iso=iso,
            time_shift=(metrics.estimate_time_shift(time, ref, cmp_, max_shift_fraction * (time[-1] - time[0]))
                        if full else float("nan")),
            requirement=requirement, band=band, verdict=verification.judge(deviation, band, u),
            claim=claim, claim_band=claim_band, claim_held=bool(deviation <= claim_band),
            reference_uncertainty=u, time=time, reference=ref, compared=cmp_,
        )
    missing = tuple(c for c in channels if c not in both)
    return PairComparison(reference.scenario, reference.engine, compared.engine, out, missing, cfc)


# ---------------------------------------------------------------------------------------------- the decision
@dataclass(frozen=True)
class StressDecision:
    """One engine's answer to the product question: does the peak root stress exceed the allowable?"""

    engine: str
    stress: float  #: peak |root stress| [Pa]
    allowable: float  #: [Pa]
    reference: str  #: the reference of the engine's kinematics
    reference_stress: float  #: its peak |root stress| [Pa] (nan when it did not run)
    requirement: float  #: the requirement on root_stress, relative

    @property
    def margin(self) -> float:
        """``allowable / stress - 1``: positive below the allowable, negative above it."""
        return self.allowable / self.stress - 1.0 if self.stress > 0 else math.inf

    @property
    def exceeds(self) -> bool:
        return self.stress > self.allowable

    @property
    def flipped(self) -> bool:
        """The engine's decision differs from its reference's: its error alone changed the answer."""
        return math.isfinite(self.reference_stress) and (self.reference_stress > self.allowable) != self.exceeds

    @property
    def could_flip(self) -> bool:
        """The engine's error on the stress is at least the reference's distance to the allowable: large enough
        to flip the decision (flipped, or the same error the other way would)."""
        return (math.isfinite(self.reference_stress)
                and abs(self.stress - self.reference_stress) >= abs(self.reference_stress - self.allowable))

    @property
    def within_requirement(self) -> bool:
        """The reference's stress is within the requirement of the allowable: an engine that meets the
        requirement could still land on either side, so the decision needs better than the requirement."""
        return (math.isfinite(self.reference_stress)
                and abs(self.reference_stress - self.allowable) <= self.requirement * self.reference_stress)

    def to_dict(self) -> dict[str, Any]:
        return {"engine": self.engine, "stress_Pa": self.stress, "allowable_Pa": self.allowable,
                "margin": self.margin, "exceeds": self.exceeds, "reference": self.reference,
                "reference_stress_Pa": self.reference_stress if math.isfinite(self.reference_stress) else None,
                "flipped": self.flipped, "could_flip": self.could_flip,
                "within_requirement": self.within_requirement}


def stress_decisions(scenario, results: Mapping[str, TimeHistory]) -> list[StressDecision]:
    """Every engine's allowable-stress decision on ``scenario`` (engine -> its run, references included), each
    beside the reference of its kinematics."""
    requirement = requirement_for("root_stress", getattr(scenario, "acceptance", None)).rel
    out = []
    for name, result in results.items():
        if not result.provides("root_stress"):
            continue  # an engine without the stress channel has no answer to give
        reference = engines.reference_for(name)
        ref = results.get(reference)
        ref = ref if ref is not None and ref.provides("root_stress") else None
        out.append(StressDecision(name, float(result.peak("root_stress").abs), float(scenario.beam.allowable_stress),
                                  reference, float(ref.peak("root_stress").abs) if ref is not None else math.nan,
                                  requirement))
    return out
