"""``results.json``: the figures and verdicts of the report's tables as data, and the check that committed reports
still agree with a fresh run (``python -m crossval all --check``).

The check holds every peak to the stored-baseline tolerance of its engine and channel (``crossval/baseline.py``:
the measured machine-to-machine noise floor times a margin): a peak moves by at most the tolerance's peak band
(``metrics.Tolerance.band``) when its history stays inside the band along it, and the range is at most twice the
peak, so by at most ``(2 abs_frac + rel) |peak|``; a peak error (a ratio of two peaks) by at most the sum of the
two engines' relative bands. Verdicts (at the requirement), claims (held or broken), the requirement itself,
failures and "not supported" must be identical.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from .. import baseline, engines
from ..compare import stress_decisions
from ..io import atomic_write_text
from ..provenance import build_info, stamp
from ..result import COMPARED

SCHEMA = "crossval.results/2"  #: 2: verdicts at the user's requirement, the engines' claims beside them


def _number(value):
    value = float(value)
    return value if math.isfinite(value) else None  # JSON has no NaN: null, and the check treats it as missing


def scenario_entry(runs) -> dict:
    """One scenario's engines (status, peaks, wall time), verdicts, missing verdicts and allowable-stress verdict."""
    out: dict = {"engines": {}, "verdicts": {}, "missing_verdicts": runs.missing_verdicts(), "uncertainty": {}}
    for name, outcome in runs.outcomes.items():
        if outcome.unsupported:
            out["engines"][name] = {"status": "not supported", "reason": outcome.error}
        elif not outcome.ok:
            out["engines"][name] = {"status": "failed", "reason": outcome.error}
        else:
            r = outcome.result
            out["engines"][name] = {
                "status": "ok", "wall_time_s": r.wall_time_s,
                "peaks": {c: {"value": _number(p.value), "time_s": _number(p.time), "unit": r.units().get(c, "")}
                          for c, p in r.peaks().items()}}
    for name, comparison in runs.comparisons.items():
        out["verdicts"][name] = {
            "reference": comparison.reference_engine, "verdict": comparison.verdict,
            "claims_held": comparison.claims_held,
            "channels": {c: {"peak_error": _number(ch.peak_error), "verdict": ch.verdict,
                             "requirement": {"rel": ch.requirement.rel, "abs": ch.requirement.absolute,
                                             "unit": ch.unit, "reason": ch.requirement.reason},
                             "claim": {"rel": ch.claim.rel, "abs_frac": ch.claim.abs_frac, "reason": ch.claim.reason},
                             "claim_held": ch.claim_held}
                         for c, ch in comparison.channels.items() if c in COMPARED}}
    for name, channels in runs.uncertainty.items():
        out["uncertainty"][name] = {c: _number(u.u) for c, u in channels.items()}
    out["stress_decisions"] = [d.to_dict() for d in stress_decisions(
        runs.scenario, {e: o.result for e, o in runs.outcomes.items() if o.ok})]
    ref = runs.reference
    allowable = runs.scenario.beam.allowable_stress
    out["allowable_stress"] = {"allowable_Pa": allowable, "reference": engines.REFERENCES["linear"],
                               "verdict": None if ref is None else
                               ("exceeds" if ref.peak("root_stress").abs > allowable else "below")}
    return out


def results_document(runset) -> dict:
    """Everything the tables of the report hold, versioned (``schema``) and stamped with what made it."""
    return {"schema": SCHEMA, "made_by": build_info(),
            "engines": {n: {"available": ok, "version_or_reason": info} for n, (ok, info) in runset.engines.items()},
            "scenarios": {name: scenario_entry(runs) for name, runs in runset.runs.items()}}


def write_results(runset, folder: Path) -> Path:
    path = Path(folder) / "results.json"
    atomic_write_text(path, json.dumps(results_document(runset), indent=1, sort_keys=True) + "\n")
    return path


def _peak_band(engine: str, channel: str) -> float:
    """Relative band of a peak from the engine's baseline tolerance (module docstring)."""
    tol = baseline.tolerances(engine).get(channel)
    return 2.0 * tol.abs_frac + tol.rel if tol else 0.0


#: how far a reference's u_num may move between the committed reports and a fresh run, relative to itself: u is
#: made of differences between peaks (a GCI), so round-off of 1e-13 in the peaks moves it by ~1e-8 of itself; a
#: change of how it is computed moves it by percents
UNCERTAINTY_BAND = 1e-3


def differences(committed: dict, fresh: dict) -> list[str]:
    """One line per figure or verdict of ``committed`` that a fresh run does not reproduce (empty: they agree)."""
    out = []
    if committed.get("schema") != SCHEMA:
        return [f"results.json: schema {committed.get('schema')!r}, expected {SCHEMA!r}: regenerate the reports"]
    old_all, new_all = committed["scenarios"], fresh["scenarios"]
    for name in sorted(set(old_all) | set(new_all)):
        if name not in new_all or name not in old_all:
            out.append(f"{name}: {'not in the fresh run' if name not in new_all else 'not in the committed reports'}")
            continue
        old, new = old_all[name], new_all[name]
        for engine in sorted(set(old["engines"]) | set(new["engines"])):
            a, b = old["engines"].get(engine), new["engines"].get(engine)
            if a is None or b is None or a["status"] != b["status"]:
                out.append(f"{name} {engine}: {a and a['status']} in the reports, {b and b['status']} now"
                           + (f" ({b.get('reason')})" if b and b.get("reason") else ""))
                continue
            if a["status"] != "ok":
                continue
            for channel, pa in a["peaks"].items():
                pb = b["peaks"].get(channel)
                band = _peak_band(engine, channel)
                if pb is None or pa["value"] is None or pb["value"] is None:
                    if pb != pa:
                        out.append(f"{name} {engine} {channel}: peak {pa} in the reports, {pb} now")
                    continue
                if abs(pb["value"] - pa["value"]) > band * abs(pa["value"]):
                    out.append(f"{name} {engine} {channel}: peak {pa['value']:.10g} in the reports, "
                               f"{pb['value']:.10g} now (allowed relative {band:.2g})")
        for engine in sorted(set(old["verdicts"]) | set(new["verdicts"])):
            a, b = old["verdicts"].get(engine), new["verdicts"].get(engine)
            if a is None or b is None:
                out.append(f"{name} {engine}: verdict {a and a['verdict']} in the reports, {b and b['verdict']} now")
                continue
            if a["verdict"] != b["verdict"]:
                out.append(f"{name} {engine}: verdict {a['verdict']} in the reports, {b['verdict']} now")
            if a["claims_held"] != b["claims_held"]:
                out.append(f"{name} {engine}: claims held {a['claims_held']} in the reports, {b['claims_held']} now")
            band = {c: _peak_band(engine, c) + _peak_band(a["reference"], c) for c in a["channels"]}
            for channel, ca in a["channels"].items():
                cb = b["channels"].get(channel, {})
                for key in ("requirement", "verdict", "claim_held"):
                    if ca[key] != cb.get(key):
                        out.append(f"{name} {engine} {channel}: {key.replace('_', ' ')} {ca[key]} in the reports, "
                                   f"{cb.get(key)} now")
                ea, eb = ca["peak_error"], cb.get("peak_error")
                if (ea is None) != (eb is None) or (ea is not None and abs(eb - ea) > band[channel]):
                    out.append(f"{name} {engine} {channel}: peak error {ea} in the reports, {eb} now "
                               f"(allowed {band[channel]:.2g})")
        for engine in sorted(set(old.get("uncertainty", {})) | set(new.get("uncertainty", {}))):
            ua, ub = old.get("uncertainty", {}).get(engine), new.get("uncertainty", {}).get(engine)
            if (ua is None) != (ub is None):
                out.append(f"{name} {engine}: u_num {'absent' if ua is None else 'given'} in the reports, "
                           f"{'absent' if ub is None else 'given'} now")
                continue
            for channel, va in (ua or {}).items():
                vb = ub.get(channel)
                if va is None or vb is None:
                    if va != vb:
                        out.append(f"{name} {engine} {channel}: u_num {va} in the reports, {vb} now")
                elif abs(vb - va) > UNCERTAINTY_BAND * abs(va):
                    out.append(f"{name} {engine} {channel}: u_num {va:.6g} in the reports, {vb:.6g} now "
                               f"(allowed relative {UNCERTAINTY_BAND:g})")
        if old["missing_verdicts"] != new["missing_verdicts"]:
            out.append(f"{name}: missing verdicts {old['missing_verdicts']} in the reports, "
                       f"{new['missing_verdicts']} now")
        decided = {d["engine"]: (d["exceeds"], d["flipped"]) for d in old.get("stress_decisions", [])}
        for d in new.get("stress_decisions", []):
            if decided.pop(d["engine"], None) != (d["exceeds"], d["flipped"]):
                out.append(f"{name} {d['engine']}: allowable-stress decision (exceeds, flipped) now "
                           f"{(d['exceeds'], d['flipped'])}, not as in the reports")
        out.extend(f"{name} {e}: an allowable-stress decision in the reports, none now" for e in decided)
        if old["allowable_stress"]["verdict"] != new["allowable_stress"]["verdict"]:
            out.append(f"{name}: allowable-stress verdict {old['allowable_stress']['verdict']} in the reports, "
                       f"{new['allowable_stress']['verdict']} now")
    return out


def stale_pages(folder: Path, committed: dict) -> list[str]:
    """Pages of ``folder`` not made by the run that wrote its ``results.json`` (their stamp line differs)."""
    line = f"*Made by {stamp(committed['made_by'])}.*"
    return [f"{page.name}: not made by the run that wrote results.json (expected '{line}' under its title)"
            for page in sorted(Path(folder).glob("*.md")) if line not in page.read_text().splitlines()[:4]]
