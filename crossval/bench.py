"""``crossval bench``: wall time per drop for each engine at default settings (median of several runs).

A benchmark prints figures; it asserts nothing. Each engine declares its target per baseline drop on this
2-core machine (``Engine.BENCH_TARGET_S``).
"""

from __future__ import annotations

import statistics
import sys

from . import engines, scenario as scenario_mod
from .engines import BenchmarkExtras


def time_engine(name: str, scn, repeats: int) -> list[float]:
    """Wall times [s] of ``repeats`` drops after one warm-up run (imports, compilation)."""
    engine = engines.get(name)
    engine.run(scn)
    return [engine.run(scn).wall_time_s for _ in range(repeats)]


def run_bench(scenario_name: str = "hao_chen_2015", engine_names: str | None = None, repeats: int = 5) -> int:
    from .errors import CrossvalError

    if repeats < 1:
        raise CrossvalError(f"--repeats: must be >= 1, got {repeats}")
    scn = scenario_mod.load(scenario_name)
    names = engine_names.split(",") if engine_names else engines.names()
    print(f"benchmark: {scn.name}, {repeats} runs per engine after a warm-up, default settings")
    print(f"{'engine':14s} {'median [s]':>11s} {'min [s]':>9s} {'target [s]':>11s}  extra figures")
    for name in names:
        engine = engines.get(name)
        ok, info = engine.availability()
        if not ok:
            print(f"{name:14s} unavailable: {info}")
            continue
        walls = time_engine(name, scn, repeats)
        extras = engine.benchmark_extras(scn) if isinstance(engine, BenchmarkExtras) else {}
        figures = ", ".join(f"{k} = {v:.4g}" for k, v in extras.items())
        target = engine.BENCH_TARGET_S
        print(f"{name:14s} {statistics.median(walls):11.4f} {min(walls):9.4f} "
              f"{target if target else float('nan'):11.2f}  {figures}")
    print(f"comparator: ISO/TS 18571 rating of a 5000-sample pair at 10 kHz: {1e3 * time_iso_rating():.1f} ms")
    return 0


def batch_bench(members: int = 2048, repeats: int = 3) -> int:
    """``crossval bench --batch``: the batched fem figures (``crossval.studies.batch.benchmark_batch``)."""
    from .errors import CrossvalError
    from .studies.batch import benchmark_batch

    if members < 1 or repeats < 1:
        raise CrossvalError("--batch: members and repeats must be >= 1")
    benchmark_batch(members, repeats=repeats, out=sys.stdout)
    return 0


def rollout_bench(members: int = 16, repeats: int = 3, out=None) -> int:
    """``crossval bench --rollout`` (and the tail of ``--batch``): the batched mujoco-native figures
    (``crossval.engines.mujoco.rollout.benchmark_rollout``), or why there are none."""
    from .errors import CrossvalError

    out = sys.stdout if out is None else out
    if members < 1 or repeats < 1:
        raise CrossvalError("--rollout: members and repeats must be >= 1")
    from .engines.mujoco import rollout  # (it guards its own import of mujoco: available() says why not)

    ok, why = rollout.available()
    if not ok:
        print(f"batched mujoco-native (mujoco.rollout): unavailable: {why}", file=out)
        return 0
    rollout.benchmark_rollout(members, repeats=repeats, out=out)
    return 0


def time_iso_rating(repeats: int = 3) -> float:
    """Median wall time [s] of one ISO/TS 18571 rating of a 5000-sample pair (the standard's 10 kHz)."""
    import time

    import numpy as np

    from .metrics import iso18571

    t = np.arange(5000) * 1e-4
    ref = np.exp(-3 * t) * np.sin(2 * np.pi * 12 * t)
    cmp_ = 1.05 * np.exp(-3 * t) * np.sin(2 * np.pi * 12.4 * t + 0.1)
    walls = []
    for _ in range(repeats):
        start = time.perf_counter()
        iso18571(t, ref, cmp_)
        walls.append(time.perf_counter() - start)
    return statistics.median(walls)
