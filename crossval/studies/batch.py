"""Batched drops for the studies: sweep cases in groups through their engine's batched path
(``Engine.run_batch``: fem's vectorised recursion, ``crossval.engines.fem_batch``; mujoco-native's
``mujoco.rollout``), and the batched fem's benchmark.

:func:`run_cases_batch` turns a group of sweep cases into ``run_case``'s records (one batched task of
``sweeps.run_sweep``): each case as its engine's single run gives it, refusals and failures included, one case's
not stopping the others.
"""

from __future__ import annotations

import math
import time
from typing import Any, Mapping, Sequence

import numpy as np

from .. import engines, scenario as scenario_mod
from ..engines.fem import auto_time_step
from ..reference import fem as fem_ref
from ..scenario import Scenario
from .sweeps import SweepCase, run_case

# ---------------------------------------------------------------------------------------------- sweep cases

def case_scenarios(cases: Sequence[SweepCase]) -> list[Scenario | Exception]:
    """Each case's scenario (its file loaded once per name, then the overrides), or the error loading it."""
    bases: dict[str, Any] = {}
    out: list = []
    for case in cases:
        try:
            if case.scenario not in bases:
                bases[case.scenario] = scenario_mod.load(case.scenario)
            out.append(bases[case.scenario].with_overrides(dict(case.overrides)))
        except Exception as exc:
            out.append(exc)
    return out


def run_cases_batch(cases: Sequence[SweepCase | Mapping], quantum: int | None = None) -> list[dict]:
    """Records of SweepCase-like inputs, in the format of ``sweeps.run_case``, the cases of a batchable engine
    (``Engine.batchable`` at their settings) run together.

    Those are grouped by engine, scenario file and settings and run through the engine's ``run_batch``
    (``quantum=None``: each at exactly its single run's step, so every number equals ``run_case``'s to round-off,
    1e-12); each keeps its own failure (a refusal, a load error, a Newton failure) while the others go on.  Other
    cases run one by one through ``run_case``.  ``wall_time_s`` is the group's time shared out; ``versions`` the
    engine's.  This is what one batched task of ``run_sweep`` runs.
    """
    cases = [c if isinstance(c, SweepCase) else SweepCase(**c) for c in cases]
    records: list = [None] * len(cases)
    scenarios = case_scenarios(cases)
    groups: dict = {}
    for i, (case, scn) in enumerate(zip(cases, scenarios)):
        if isinstance(scn, Exception):
            records[i] = _record(case, {}, f"{type(scn).__name__}: {scn}", math.nan, {})
        elif engines.get(case.engine).batchable(case.settings):
            key = (case.engine, case.scenario, repr(sorted(dict(case.settings).items())))
            groups.setdefault(key, []).append(i)
        else:
            records[i] = run_case(case)
    for (name, _, _), idx in groups.items():
        engine = engines.get(name)
        start = time.perf_counter()
        out = engine.run_batch([scenarios[i] for i in idx], dict(cases[idx[0]].settings), step_quantum=quantum)
        share = (time.perf_counter() - start) / len(idx)
        versions = engine.versions()
        for j, i in enumerate(idx):
            if out["error"][j]:
                records[i] = _record(cases[i], {}, out["error"][j], share, {})
                continue
            peaks = {c: [float(out["value"][j, k]), float(out["time"][j, k])] for k, c in enumerate(out["channels"])}
            records[i] = _record(cases[i], peaks, "", share, out["settings"][j], float(out["rebound_time"][j]),
                                 versions)
    return records


def _record(case: SweepCase, peaks: dict, error: str, wall: float, settings: dict, rebound=None,
            versions=None) -> dict:
    return {"case_id": case.case_id, "case": case.to_dict(), "peaks": peaks, "wall_time_s": wall,
            "rebound_s": rebound, "error": error, "versions": dict(versions or {}), "settings_used": settings}


# ---------------------------------------------------------------------------------------------- benchmark

def benchmark_batch(members: int = 2048, scenario_name: str = "hao_chen_2015", repeats: int = 3,
                    single_drops: int = 8, out=None) -> dict:
    """Drops per second of single ``solve_fem`` runs against one batched run, at fem's defaults (16 elements, the
    automatic step of the baseline, shared by the members), on drop heights spread +-20 % about the scenario's.

    Also: the engine's own single run (``FemEngine.run``, which adds the automatic step and the checks) and the
    elementwise path (members whose main-body masses differ, so each has its own modes).  Best of ``repeats``
    (timings on a shared machine only get slower); one BLAS thread is assumed (``OPENBLAS_NUM_THREADS=1``).
    """
    base = scenario_mod.load(scenario_name)
    rng = np.random.default_rng(0)
    heights = base.drop.height * rng.uniform(0.8, 1.2, members)
    scenarios = [base.with_overrides({"drop.height": float(h)}) for h in heights]
    n_elements = int(engines.get("fem").SETTINGS["n_elements"].default)
    dt = auto_time_step(base)
    masses = base.main_body.mass * rng.uniform(0.9, 1.1, members)
    hetero = [s.with_overrides({"main_body.mass": float(m)}) for s, m in zip(scenarios, masses)]
    n_hetero = min(members, fem_ref.BATCH_BLOCK_ELEMENTWISE)
    fem_ref.solve_fem(base, n_elements, dt)  # warm-up
    engine = engines.get("fem")
    single, engine_single, batched, elementwise = [], [], [], []
    for _ in range(repeats):
        start = time.perf_counter()
        for s in scenarios[:single_drops]:
            fem_ref.solve_fem(s, n_elements, dt)
        single.append((time.perf_counter() - start) / single_drops)
        start = time.perf_counter()
        for s in scenarios[:single_drops]:
            engine.run(s)
        engine_single.append((time.perf_counter() - start) / single_drops)
        start = time.perf_counter()
        fem_ref.fem_batch_peaks(scenarios, n_elements, dt)
        batched.append((time.perf_counter() - start) / members)
        start = time.perf_counter()
        fem_ref.fem_batch_peaks(hetero[:n_hetero], n_elements, dt)
        elementwise.append((time.perf_counter() - start) / n_hetero)
    figures = {
        "members": members, "n_elements": n_elements, "dt": dt, "steps": int(round(base.drop.duration / dt)),
        "single_drops_per_s": 1.0 / min(single), "engine_single_drops_per_s": 1.0 / min(engine_single),
        "batched_drops_per_s": 1.0 / min(batched), "elementwise_drops_per_s": 1.0 / min(elementwise),
    }
    figures["ratio"] = figures["batched_drops_per_s"] / figures["single_drops_per_s"]
    figures["ratio_vs_engine"] = figures["batched_drops_per_s"] / figures["engine_single_drops_per_s"]
    figures["elementwise_ratio"] = figures["elementwise_drops_per_s"] / figures["single_drops_per_s"]
    if out is not None:
        print(f"batched fem benchmark: {scenario_name}, {n_elements} elements, dt = {dt:.4g} s "
              f"({figures['steps']} steps), heights +-20 %, best of {repeats}", file=out)
        print(f"  single solve_fem      {figures['single_drops_per_s']:9.1f} drops/s", file=out)
        print(f"  single FemEngine.run  {figures['engine_single_drops_per_s']:9.1f} drops/s", file=out)
        print(f"  batched ({members} members, shared system) {figures['batched_drops_per_s']:9.1f} drops/s: "
              f"{figures['ratio']:.1f}x solve_fem, {figures['ratio_vs_engine']:.1f}x FemEngine.run", file=out)
        print(f"  batched elementwise ({n_hetero} members, main-body masses differ) "
              f"{figures['elementwise_drops_per_s']:9.1f} drops/s: {figures['elementwise_ratio']:.1f}x", file=out)
    return figures


__all__ = ["benchmark_batch", "case_scenarios", "run_cases_batch"]
