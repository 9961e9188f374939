"""Comparator: line two time histories of one scenario up and score every channel against tolerances.

Compute only: a :class:`PairComparison` is data; the report and the plots are drawn from it elsewhere.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from . import engines, metrics, verification
from .errors import ScenarioError
from .filters import filter_history
from .metrics import IsoRating, Tolerance
from .result import CHANNELS, COMPARED, Peak, TimeHistory


def tolerance_for(engine: str, channel: str, overrides: Mapping[str, Any] | None = None) -> Tolerance:
    """Tolerance of ``channel`` for ``engine`` against its reference: the engine's declared default, unless the
    scenario's ``[tolerances.ENGINE.CHANNEL]`` table (keys ``rel``, ``abs_frac``) overrides it."""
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
                         "set in the scenario file")
    except (TypeError, ValueError) as exc:
        raise ScenarioError(f"tolerances.{engine}.{channel}: {exc}") from None


@dataclass
class ChannelComparison:
    """All metrics of one channel of one engine pair."""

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
    tolerance: Tolerance
    band: float  #: allowed absolute peak deviation [unit], drawn in the error plot
    verdict: str  #: "pass", "fail", or "undecidable" (band narrower than 3 u_num of the reference peak)
    time: np.ndarray = field(repr=False)  #: common time base
    reference: np.ndarray = field(repr=False)
    compared: np.ndarray = field(repr=False)

    reference_uncertainty: float | None = None  #: u_num of the reference peak [unit] (None: not estimated)

    @property
    def passed(self) -> bool:
        return self.verdict == "pass"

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
            "tolerance": {"rel": self.tolerance.rel, "abs_frac": self.tolerance.abs_frac, "band": self.band,
                          "reason": self.tolerance.reason},
            "reference_uncertainty": self.reference_uncertainty,
            "verdict": self.verdict, "passed": self.passed,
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
        """"fail" if any compared channel fails, else "undecidable" if any is, else "pass"."""
        verdicts = {self.channels[c].verdict for c in COMPARED if c in self.channels}
        return "fail" if "fail" in verdicts else "undecidable" if "undecidable" in verdicts else "pass"

    @property
    def passed(self) -> bool:
        return self.verdict == "pass"

    @property
    def failed(self) -> bool:
        return self.verdict == "fail"

    def to_dict(self) -> dict[str, Any]:
        return {"scenario": self.scenario, "reference": self.reference_engine, "compared": self.compared_engine,
                "verdict": self.verdict, "passed": self.passed, "not_provided": list(self.not_provided),
                "filter": f"CFC {self.cfc}" if self.cfc else "none",
                "channels": {k: v.to_dict() for k, v in self.channels.items()}}


def compare(reference: TimeHistory, compared: TimeHistory, tolerances: Mapping[str, Any] | None = None,
            channels=tuple(CHANNELS), max_shift_fraction: float = 0.1,
            uncertainty: Mapping[str, float] | None = None, full: bool = True, cfc: int | None = None
            ) -> PairComparison:
    """Align ``compared`` to ``reference`` on a common time base and score each channel.

    The common base is the overlap of both windows at the coarser of the two steps; peaks are taken from each
    engine's own samples (interpolation would clip them).  A time shift is estimated by cross-correlation and
    reported, never applied.  ``uncertainty`` (channel -> u_num of the reference peak, in the channel's unit)
    turns a verdict whose tolerance band is narrower than 3 u_num into "undecidable". ``full=False`` skips the
    history metrics (ISO/TS 18571, Sprague-Geers, NRMSE, time shift: nan / None), for a peaks-only comparison.
    ``cfc``: filter both histories' accelerations with that CFC class first (``filters.filter_history``); the
    reference's ``uncertainty`` is then still that of its raw peaks.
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
        tol = tolerance_for(compared.engine, channel, tolerances)
        band = tol.band(reference[channel])
        iso = None
        if full and channel in COMPARED:  # the main-body channels are informative: no ISO rating for them
            try:
                iso = metrics.iso18571(time, ref, cmp_)
            except ValueError:
                iso = None
        u = None if uncertainty is None else uncertainty.get(channel)
        verdict = "pass" if tol.passes_peak(ref_peak.value, cmp_peak.value, reference[channel]) else "fail"
        if u is not None and not verification.verdict_decidable(band, u):
            verdict = "undecidable"
        out[channel] = ChannelComparison(
            channel=channel, unit=CHANNELS[channel][0], reference_peak=ref_peak, compared_peak=cmp_peak,
            peak_error=metrics.peak_relative_error(ref_peak.value, cmp_peak.value),
            peak_time_difference=cmp_peak.time - ref_peak.time,
            nrmse=metrics.nrmse(ref, cmp_) if full else float("nan"),
            sprague_geers=metrics.sprague_geers(ref, cmp_) if full else (float("nan"),) * 3, iso=iso,
            time_shift=(metrics.estimate_time_shift(time, ref, cmp_, max_shift_fraction * (time[-1] - time[0]))
                        if full else float("nan")),
            tolerance=tol, band=band, verdict=verdict, reference_uncertainty=u,
            time=time, reference=ref, compared=cmp_,
        )
    missing = tuple(c for c in channels if c not in both)
    return PairComparison(reference.scenario, reference.engine, compared.engine, out, missing, cfc)
