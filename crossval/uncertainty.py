"""Numerical uncertainty of a reference solver's peaks: three systematically coarsened runs and the GCI.

Solution verification in the ASME V&V 20 sense: the reference engine declares its three refinement levels (mesh
and step coarsened together from the settings actually used, :meth:`Engine.refinement_levels`) and its formal
order; the peak magnitude of every channel is computed at each level and :func:`crossval.verification.gci` turns
the three into ``u_num`` of the finest, which is the value the comparisons use. The coarser levels cost less than
the run itself (ratios >= 1.5 in mesh and step: at most (1/1.5)^2 + (1/1.5)^4 ~ 0.64 of it).

The GCI is taken of the peaks between samples (:func:`vertex_peak`) and the finest run's sampling deficit is added
(:func:`peak_uncertainty`); the engine's ``PEAK_REL_FLOOR`` is the floor. Effectivity measured against exact
answers: docs/physics.md, "Effectivity of u_num", and tests/test_effectivity.py.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Mapping

import numpy as np

from . import engines
from .result import TimeHistory
from .scenario import Scenario
from .verification import NumericalUncertainty, gci, spacing_ratios


def vertex_peak(time, values) -> float:
    """Largest ``|values|`` between the samples: the vertex of the parabola through the largest sample and its two
    neighbours (the sampled maximum itself at an end of the window or where the three are not concave).

    The sampled maximum lies below the continuous one by up to ``|phi''| h^2 / 8``, and where in ``[0, h^2 / 8]``
    depends on the peak's phase on the sample grid: not a smooth function of the step, so it scatters a refinement
    sequence of sampled peaks (measured: it was the larger part of the fem peaks' error in 7 of 18 pulse cases,
    docs/physics.md). The vertex removes it to O(h^3).
    """
    y = np.abs(np.asarray(values, dtype=float))
    i = int(np.argmax(y))
    if i == 0 or i == y.size - 1:
        return float(y[i])
    t = np.asarray(time, dtype=float)[i - 1:i + 2] - float(time[i])
    a, b, _ = np.linalg.solve(np.vander(t, 3), y[i - 1:i + 2])
    if not a < 0:
        return float(y[i])
    return float(max(y[i], y[i] - b * b / (4 * a)))


def reference_uncertainty(engine_name: str, scenario: Scenario, settings: Mapping[str, Any] | None = None,
                          fine: TimeHistory | None = None, on_run=None) -> dict[str, NumericalUncertainty]:
    """Channel -> numerical uncertainty of the peak magnitude of ``engine_name`` on ``scenario`` at ``settings``.

    ``fine`` is the run at ``settings`` if the caller has it (it is not repeated); ``on_run()`` is called after each
    run this makes (a progress bar's update).
    """
    engine = engines.get(engine_name)
    if on_run is not None:
        engine = _Counted(engine, on_run)
    resolved = engine.resolve_settings(scenario, settings)
    levels = engine.refinement_levels(scenario, resolved)
    ratios = spacing_ratios([h for _, h in levels])
    rel_floor = engine.PEAK_REL_FLOOR
    if levels[0][1] < 1.0:  # the engine refines below the run: spacings (h1 < h2 < 1), the run the coarsest
        run = fine if fine is not None else engine.run(scenario, levels[-1][0])
        runs = [engine.run(scenario, level) for level, _ in levels[:-1]] + [run]
        return {channel: run_uncertainty(run, runs, channel, ratios, engine.FORMAL_ORDER, rel_floor)
                for channel in run.channels}
    runs = [fine if fine is not None else engine.run(scenario, levels[0][0])]
    runs += [engine.run(scenario, level) for level, _ in levels[1:]]
    out = {}
    for channel in runs[0].channels:
        out[channel] = peak_uncertainty(runs, channel, ratios, engine.FORMAL_ORDER, rel_floor)
    return out


class _Counted:
    """An engine whose every ``run`` calls ``on_run()`` after it (the rest of it as the engine's own)."""

    def __init__(self, engine, on_run):
        self._engine, self._on_run = engine, on_run

    def run(self, *args, **kwargs):
        result = self._engine.run(*args, **kwargs)
        self._on_run()
        return result

    def __getattr__(self, name):
        return getattr(self._engine, name)


def run_uncertainty(run: TimeHistory, runs, channel: str, ratios, formal_order: float,
                    rel_floor: float = 1e-12) -> NumericalUncertainty:
    """u_num of ``run``'s sampled peak of ``channel`` from three runs finer than it or as fine (fine to coarse,
    ``runs``): its between-sample peak's distance from their extrapolated one (from the finest where the three do
    not extrapolate), plus their GCI, plus its own sampling deficit. Where the levels coarser than the run leave the
    asymptotic range (an explicit integrator at its stability bound, say) the finer three still are in it."""
    vertices = [vertex_peak(r.time, r.channels[channel]) for r in runs]
    res = gci(vertices, ratios, formal_order, rel_floor=rel_floor, coarse_bound=True)
    sampled = run.peak(channel).abs
    vertex = vertex_peak(run.time, run.channels[channel])
    extrapolates = res.extrapolated == res.extrapolated  # not NaN
    target = res.extrapolated if extrapolates else vertices[0]
    distance, deficit = abs(vertex - target), abs(vertex - sampled)
    u = distance + res.u + deficit
    note = "; ".join(([res.note] if res.note else [])
                     + [f"plus the run's distance {distance:.3g} from the finer levels' "
                        f"{'extrapolation' if extrapolates else 'finest'} and its sampling deficit {deficit:.3g}"])
    return dataclasses.replace(res, value=sampled, u=u, u_rel=u / sampled if sampled else float("inf"), note=note)


def peak_uncertainty(runs, channel: str, ratios, formal_order: float, rel_floor: float = 1e-12) -> NumericalUncertainty:
    """u_num of the finest run's sampled peak magnitude of ``channel`` from three runs, fine to coarse.

    The GCI is taken of the between-sample peaks (:func:`vertex_peak`), whose sequence the sampling phase does not
    scatter, with the coarse-pair bound on (:func:`crossval.verification.gci`); the finest run's known sampling
    deficit ``|vertex - sampled|`` is added, so ``u`` is that of the sampled peak the comparisons use (``value``).
    ``values`` and ``extrapolated`` are those of the vertex peaks.
    """
    sampled = runs[0].peak(channel).abs
    vertices = [vertex_peak(run.time, run.channels[channel]) for run in runs]
    res = gci(vertices, ratios, formal_order, rel_floor=rel_floor, coarse_bound=True)
    deficit = abs(vertices[0] - sampled)
    u = res.u + deficit
    note = res.note
    if deficit > 0:
        note = "; ".join(([note] if note else []) + [f"plus the sampling deficit {deficit:.3g} of the finest peak"])
    return dataclasses.replace(res, value=sampled, u=u, u_rel=u / sampled if sampled else float("inf"), note=note)


def uncertainty_json(uncertainty: Mapping[str, NumericalUncertainty]) -> dict[str, Any]:
    """``{"channel": u}`` plus the details per channel, for ``run --json``."""
    return {"uncertainty": {c: u.u for c, u in uncertainty.items()},
            "uncertainty_detail": {c: u.to_dict() for c, u in uncertainty.items()}}
