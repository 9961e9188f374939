"""Probability of failure: P(peak |root stress| > allowable) when scenario inputs are uncertain.

The uncertain inputs are the scenario's ``[uncertain]`` table (``crossval.uncertain``: distributions, their
Gaussian-copula dependence, their truncation to each key's physical domain).

Estimators.  Plain Monte Carlo: ``p = k / N`` with the Wilson and Clopper-Pearson (``scipy.stats.beta``) 95 %
intervals and the coefficient of variation ``sqrt((1 - p) / (N p))``; the running estimate at N = 100, 200, 500,
...; each input's Spearman rank correlation with the peak stress.  Importance sampling (small probabilities): the
design point ``u*`` (the most probable failure point: for a single uncertain drop height the critical height of
``design.critical_value``, else a FORM search ``min |u| s.t. g(u) = 0`` by SLSQP on the batched fem), then
``u ~ N(u*, I)`` with the likelihood-ratio weights ``w = phi(u) / phi(u - u*) = exp(-u.u* + |u*|^2 / 2)``:
``p = mean(w 1[fail])``, its normal-approximation 95 % interval and coefficient of variation.

fem runs batched (``FemEngine.run_batch``: each sample at fem's automatic step rounded down onto a ladder of
64-step windows, so samples share steps; ``batch=False`` runs the same drops one by one and agrees to round-off);
other engines run one drop at a time.  A JSON-lines ``store`` keeps every evaluated sample keyed by the study
(:func:`study_key`: the scenario's content with the files it reads, the engine, its resolved settings, the versions)
and the sample's values: a rerun with the same seed and store resumes (only the missing samples run); after an edit
of the scenario or its curve file, other settings or another version, the samples run again.
"""

from __future__ import annotations

import hashlib
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from scipy import optimize, stats

from .. import engines, scenario as scenario_mod
from ..engines.base import Engine
from ..engines.fem_batch import STEP_QUANTUM
from ..errors import CrossvalError, ScenarioError
from ..exec import plan
from ..exec.pool import local_map, prestart_workers
from ..exec.progress import Progress
from ..exec.store import JsonlStore, decode
from ..result import jsonable
from ..scenario import Scenario
from ..uncertain import UncertainSpec, parse_uncertain
from .common import REFERENCE_ENGINE

#: sample counts of the running estimate (plus the final count)
CONVERGENCE_POINTS = (100, 200, 500, 1000, 2000, 5000, 10_000, 20_000, 50_000, 100_000, 200_000, 500_000, 1_000_000)
#: ``method="auto"``: fewer Monte Carlo exceedances than this (coefficient of variation above ~0.22) switch to
#: importance sampling at the design point
MIN_FAILURES = 20
#: samples per evaluation task (a task is one batched fem call in one process)
EVAL_CHUNK = 8192
#: at most this many samples a study: each costs ~0.5 ms of one core on the batched fem and ~0.2 kB of arrays
#: (more with a store): 10 million is ~1.4 h of one core and ~2 GB; a smaller probability than Monte Carlo of that
#: size resolves is importance sampling's (--method importance), which needs thousands, not billions
MAX_SAMPLES = 10_000_000
#: bytes of memory per sample (inputs, normal scores, peaks, allowables, errors, ids) on top of d doubles x 4
SAMPLE_BYTES = 200
#: an upper estimate of one sample record's bytes in a store, for ``ulimit -f``
SAMPLE_RECORD_BYTES = 320
#: forward-difference step of the design-point search, in standard-normal units
FORM_STEP = 1e-3
Z95 = float(stats.norm.ppf(0.975))


# ============================================================================================== samples -> drops

def sample_scenarios(scn: Scenario, keys: Sequence[str], x: np.ndarray) -> list[Scenario]:
    """The scenario with each row of ``x`` set on ``keys`` (``dataclasses.replace``: the values are already in
    their domains; cross-key constraints are checked by :func:`check_samples`)."""
    import dataclasses

    parts = [k.split(".", 1) for k in keys]
    out = []
    for row in np.asarray(x, float):
        changes: dict = {}
        for (section, name), value in zip(parts, row):
            changes.setdefault(section, {})[name] = float(value)
        out.append(dataclasses.replace(scn, **{s: dataclasses.replace(getattr(scn, s), **c)
                                              for s, c in changes.items()}))
    return out


def check_samples(scn: Scenario, keys: Sequence[str], x: np.ndarray, engine: str | None = None,
                  settings: Mapping[str, Any] | None = None) -> None:
    """Validate the rows holding each input's smallest and largest value through the scenario validator (and,
    with ``engine``, the engine's checks of its settings on them: limits, drops no engine can represent)."""
    x = np.atleast_2d(x)
    if not len(x):
        return
    rows = sorted({int(i) for j in range(x.shape[1]) for i in (np.argmin(x[:, j]), np.argmax(x[:, j]))})
    for i in rows:
        overrides = {k: float(v) for k, v in zip(keys, x[i])}
        label = ", ".join(f"{k}={v:g}" for k, v in overrides.items())
        try:
            sample = scn.with_overrides(overrides)
            if engine is not None:
                engines.get(engine).resolve_settings(sample, dict(settings or {}))
        except CrossvalError as exc:
            raise type(exc)(f"uncertain: the sample {label} cannot run: {exc}") from None


def _settings_for(engine: str, scn: Scenario, settings) -> dict:
    return jsonable(dict(engines.get(engine).resolve_settings(scn, dict(settings or {}))))


def _evaluate_chunk(task: tuple) -> tuple[np.ndarray, np.ndarray, list[str], float, float]:
    """Worker entry: (scenario dict, source, keys, x, engine, settings, batched, quantum) -> (peak |root stress|,
    allowable, error) per sample, and the CPU and wall seconds the chunk took in its process."""
    cpu, wall = time.process_time(), time.perf_counter()
    data, source, keys, x, engine, settings, batched, quantum = task
    scn = scenario_mod.from_dict(data, name=data["name"], source=source)
    members = sample_scenarios(scn, keys, x)
    allowable = np.array([s.beam.allowable_stress for s in members])
    runner = engines.get(engine)
    if batched and runner.batchable(settings):  # the engine's batched scheme
        out = runner.run_batch(members, settings, ("root_stress",), step_quantum=quantum)
    else:  # one drop after another, at the steps the batched scheme would share (the same drops, to round-off)
        out = Engine.run_batch(runner, members, settings, ("root_stress",), step_quantum=quantum)
    return (np.abs(out["value"][:, 0]), allowable, list(out["error"]), time.process_time() - cpu,
            time.perf_counter() - wall)


#: the sample store's format, part of every study key: a record of an older format never matches
STORE_FORMAT = 2


def study_key(scn: Scenario, engine: str, settings: Mapping[str, Any], keys: Sequence[str],
              quantum: int | None) -> str:
    """The key of a study's samples in the store: sha256 of the canonical JSON (``scenario.canonical_json``) of
    the scenario's content (``scenario.content_digest``: after ``extends`` and overrides, with the rows of its
    cushion curve file, not its name or description), the engine, its resolved settings, the uncertain keys, the
    batched step quantum, :data:`STORE_FORMAT` and the versions (the engine's ``versions()``: crossval, numpy,
    scipy, its simulator; and its availability text). A sample is reused only under the same key: an edited
    scenario or curve file, other settings or another version runs its samples again."""
    runner = engines.get(engine)
    ok, text = runner.availability()
    study = {"format": STORE_FORMAT, "scenario": scenario_mod.content_digest(scn), "engine": engine,
             "settings": jsonable(dict(settings)), "keys": list(keys), "quantum": quantum,
             "versions": {"versions": dict(runner.versions()), "availability": text if ok else "unavailable"}}
    return hashlib.sha256(scenario_mod.canonical_json(study).encode("ascii")).hexdigest()[:32]


class _SampleStore:
    """Evaluated samples in the study store (:class:`crossval.exec.store.JsonlStore`: locked against a second run,
    which would evaluate the same samples again and append them twice), keyed by the study (:func:`study_key`) and
    the sample's values; a torn or garbled line, and a record of another study (other content, settings or
    versions, or an older format), is ignored (that sample runs again)."""

    def __init__(self, path, study: str):
        self.study = study
        self.done: dict[str, dict] = {}
        self.file = JsonlStore(path, busy="another reliability run is using this store; wait for it to finish "
                               "(then rerun: only missing samples run) or give another --store",
                               runs="reliability studies")
        self.path = self.file.path
        for line in self.file.lines:
            record = decode(line)
            if isinstance(record, dict) and record.get("study") == study and isinstance(record.get("id"), str) \
                    and isinstance(record.get("peak"), (int, float)) and isinstance(record.get("error"), str):
                self.done[record["id"]] = record
        try:
            self.file.end_torn_line()
        except BaseException:
            self.close()
            raise

    @property
    def keeps(self) -> bool:
        """Whether samples are kept (a store file is open)."""
        return self.file.fd is not None

    def sample_id(self, row: np.ndarray) -> str:
        # little-endian doubles on every machine (the same bytes as before on the usual, little-endian, ones)
        return hashlib.sha256(self.study.encode() + np.ascontiguousarray(row, "<f8").tobytes()).hexdigest()[:24]

    def add(self, ids, x, peaks, allowable, errors) -> None:
        records = []
        for i, sid in enumerate(ids):
            record = {"study": self.study, "id": sid, "x": [float(v) for v in x[i]], "peak": float(peaks[i]),
                      "allowable": float(allowable[i]), "error": errors[i]}
            self.done[sid] = record
            records.append(record)
        self.file.append(records, "samples", "the samples stored before")

    def close(self) -> None:
        self.file.close()


class _Evaluator:
    """Peak |root stress| and allowable of sample inputs: the store first, then batched or single drops, in
    chunks of :data:`EVAL_CHUNK` on ``workers`` processes."""

    def __init__(self, scn: Scenario, spec: UncertainSpec, engine: str, settings: dict, batched: bool, workers: int,
                 store, progress: bool, quantum: int | None):
        self.scn, self.spec, self.engine, self.settings = scn, spec, engine, settings
        self.batched, self.workers, self.progress, self.quantum = batched, max(1, int(workers)), progress, quantum
        self.data = scenario_mod.to_dict(scn)
        self.store = _SampleStore(store, study_key(scn, engine, settings, spec.keys, quantum))
        self.ran = self.resumed = 0
        self.cpu_s = 0.0  #: CPU seconds of the drops in whichever process ran them
        self.task_s = 0.0  #: wall seconds of the chunks in their processes (above cpu_s: the cores were shared)
        if self.workers > 1:  # the pool's fork server imports crossval while this process samples and checks
            prestart_workers()

    def __call__(self, x: np.ndarray, label: str = "", keep: bool = True):
        x = np.atleast_2d(np.asarray(x, float))
        keep = keep and self.store.keeps
        ids = [self.store.sample_id(row) for row in x] if keep else [""] * len(x)
        todo = [i for i, sid in enumerate(ids) if not (keep and sid in self.store.done)]
        self.resumed += len(x) - len(todo) if keep else 0
        peaks, allowable, errors = np.full(len(x), np.nan), np.full(len(x), np.nan), [""] * len(x)
        for i, sid in enumerate(ids):
            if keep and sid in self.store.done:
                r = self.store.done[sid]
                peaks[i], allowable[i], errors[i] = r["peak"], r.get("allowable", math.nan), r["error"]
        if todo:
            check_samples(self.scn, self.spec.keys, x[todo], self.engine, self.settings)
            # equal chunks, a multiple of the workers, none above EVAL_CHUNK (the last round keeps every worker busy)
            chunks = plan.chunks(todo, plan.task_size(len(todo), self.workers, most=EVAL_CHUNK))
            tasks = [(self.data, self.scn.source, self.spec.keys, x[c], self.engine, self.settings, self.batched,
                      self.quantum) for c in chunks]
            lost: list[str] = []
            bar = Progress(len(todo), 0, self.progress, f"reliability{label}", "drop")

            def done(index: int, value, failure: str) -> None:
                rows = chunks[index]
                if value is None or failure:  # the executor failed, not the drops: nothing is stored
                    lost.append(failure or "no result")
                    return
                p, a, e, cpu, wall = value
                self.cpu_s += cpu
                self.task_s += wall
                peaks[rows], allowable[rows] = p, a
                for j, r in enumerate(rows):
                    errors[r] = e[j]
                if keep:
                    self.store.add([ids[r] for r in rows], x[rows], p, a, list(e))
                bar.update(len(rows))

            with bar:
                if self.workers == 1 or len(tasks) == 1:
                    for index, task in enumerate(tasks):
                        done(index, _evaluate_chunk(task), "")
                else:
                    local_map(_evaluate_chunk, tasks, min(self.workers, len(tasks)), done)
            if lost:
                raise CrossvalError(f"reliability: {len(lost)} of {len(tasks)} batches of drops could not be evaluated "
                                    f"({lost[0]}); a script running workers needs the if __name__ == \"__main__\": "
                                    "guard")
            self.ran += len(todo)
        return peaks, allowable, errors


# ============================================================================================== estimators

def wilson_interval(failures: int, samples: int, z: float = Z95) -> tuple[float, float]:
    if samples == 0:
        return (0.0, 1.0)
    p = failures / samples
    denom = 1 + z * z / samples
    centre = (p + z * z / (2 * samples)) / denom
    half = z * math.sqrt(p * (1 - p) / samples + z * z / (4 * samples * samples)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def clopper_pearson_interval(failures: int, samples: int, level: float = 0.95) -> tuple[float, float]:
    alpha = 1 - level
    lo = 0.0 if failures == 0 else float(stats.beta.ppf(alpha / 2, failures, samples - failures + 1))
    hi = 1.0 if failures == samples else float(stats.beta.ppf(1 - alpha / 2, failures + 1, samples - failures))
    return (lo, hi)


def _mc_estimate(fail: np.ndarray) -> dict:
    """Monte Carlo ``p = k / n``; its 95 % interval is Wilson's, except with no (or every) sample over, where it
    is the exact Clopper-Pearson one (``[0, 1 - 0.025^(1/n)]`` for k = 0, ~3.7 / n; the rule of three's 3 / n is the
    one-sided 95 % bound): an interval of 0 .. 0 would claim a certainty that n samples cannot give."""
    n, k = int(fail.size), int(fail.sum())
    p = k / n if n else math.nan
    exact = n > 0 and k in (0, n)
    interval = clopper_pearson_interval(k, n) if exact else wilson_interval(k, n)
    return {"probability": p, "samples": n, "failures": k, "ci95": list(interval),
            "ci95_method": "Clopper-Pearson" if exact else "Wilson",
            "ci95_wilson": list(wilson_interval(k, n)), "ci95_clopper_pearson": list(clopper_pearson_interval(k, n)),
            "cov": math.sqrt((1 - p) / (n * p)) if n and p > 0 else math.inf}


def _is_estimate(terms: np.ndarray) -> dict:
    n = int(terms.size)
    p = float(terms.mean()) if n else math.nan
    se = float(terms.std(ddof=1) / math.sqrt(n)) if n > 1 else math.inf
    hits = int(np.count_nonzero(terms))
    if hits == 0:  # no importance sample over: the normal approximation's 0 .. 0 means nothing, so no interval
        return {"probability": p, "samples": n, "failures": 0, "ci95": [0.0, math.nan], "ci95_method": "undefined",
                "standard_error": math.nan, "cov": math.inf}
    return {"probability": p, "samples": n, "failures": hits, "ci95_method": "normal approximation",
            "ci95": [max(0.0, p - Z95 * se), p + Z95 * se], "standard_error": se,
            "cov": se / p if p > 0 else math.inf}


def _convergence(values: np.ndarray, estimate: Callable[[np.ndarray], dict]) -> list[dict]:
    n = values.size
    points = [c for c in CONVERGENCE_POINTS if c < n] + ([n] if n else [])
    return [{"samples": c, **{k: v for k, v in estimate(values[:c]).items() if k in ("probability", "ci95", "cov")}}
            for c in points]


def _spearman(x: np.ndarray, y: np.ndarray, keys: Sequence[str]) -> dict:
    out = {}
    for j, key in enumerate(keys):
        why = ("fewer than 3 samples" if x.shape[0] < 3 else "constant input" if np.ptp(x[:, j]) == 0
               else "constant output" if np.ptp(y) == 0 else "")
        if why:  # a rank correlation with a constant is undefined (0 / 0), not a number
            out[key] = {"spearman": math.nan, "p_value": math.nan, "undefined": why}
            continue
        res = stats.spearmanr(x[:, j], y)
        out[key] = {"spearman": float(res.statistic), "p_value": float(res.pvalue)}
    return out


# ============================================================================================== result

@dataclass
class ReliabilityResult:
    """P(peak |root stress| > allowable) with its intervals, convergence and the inputs' importance."""

    scenario: str
    engine: str
    settings: dict
    method: str  #: "monte-carlo" or "importance"
    probability: float
    ci95: tuple  #: Wilson (Monte Carlo) or normal approximation (importance)
    samples: int  #: samples that ran to an answer (failed drops excluded)
    failures: int  #: samples over the allowable
    cov: float  #: coefficient of variation of the estimate
    convergence: list  #: running estimate at N = 100, 200, 500, ...
    importance: dict  #: key -> Spearman rank correlation with the peak stress (+ FORM alpha for importance)
    allowable: float  #: the nominal scenario's allowable stress [Pa]
    seed: int
    inputs: dict  #: key -> {"dist", params..., "truncated_mass"}
    ci95_method: str = "Wilson"  #: "Wilson", "Clopper-Pearson" (no or every sample over), "normal approximation"
    note: str = ""  #: e.g. why "auto" kept the Monte Carlo estimate
    ci95_wilson: tuple | None = None
    ci95_clopper_pearson: tuple | None = None
    design_point: dict | None = None  #: importance: {"x": {key: value}, "u": [...], "beta", "form_probability", ...}
    monte_carlo: dict | None = None  #: "auto" switched to importance: the Monte Carlo run it started with
    failed_runs: int = 0  #: drops that failed (excluded from the estimate)
    first_errors: list = field(default_factory=list)
    ran: int = 0  #: drops run by this call
    resumed: int = 0  #: samples taken from the store
    workers: int = 1
    wall_time_s: float = math.nan
    cpu_time_s: float = math.nan  #: CPU seconds of the drops run by this call (all processes)
    task_time_s: float = math.nan  #: wall seconds of the chunks of drops in their processes, summed

    def to_json(self) -> dict:
        return jsonable({
            "probability": self.probability, "ci95": list(self.ci95), "samples": self.samples, "cov": self.cov,
            "method": self.method, "importance": self.importance, "convergence": self.convergence,
            "failures": self.failures, "ci95_method": self.ci95_method, "note": self.note,
            "ci95_wilson": self.ci95_wilson,
            "ci95_clopper_pearson": self.ci95_clopper_pearson, "design_point": self.design_point,
            "monte_carlo": self.monte_carlo, "scenario": self.scenario, "engine": self.engine,
            "settings": self.settings, "allowable": self.allowable, "seed": self.seed, "inputs": self.inputs,
            "failed_runs": self.failed_runs, "first_errors": self.first_errors, "ran": self.ran,
            "resumed": self.resumed, "workers": self.workers, "wall_time_s": self.wall_time_s,
            "cpu_time_s": self.cpu_time_s,
        })

    def summary(self) -> str:
        lo, hi = self.ci95
        if math.isfinite(hi):
            how = f", {self.ci95_method}" if self.ci95_method == "Clopper-Pearson" else ""
            interval = f"95 % CI {lo:.4g} .. {hi:.4g}{how}"
        else:
            interval = "95 % CI undefined: no sample over the allowable"
        cov = f"cov {self.cov:.3g}" if math.isfinite(self.cov) else "cov undefined"
        text = (f"P(root stress > {self.allowable / 1e6:g} MPa) = {self.probability:.4g} ({interval}, {cov}; "
                f"{self.method}, {self.samples} samples, {self.failures} over)")
        return text + (f"\n  note: {self.note}" if self.note else "")


# ============================================================================================== design point

def design_point(scn: Scenario, spec: UncertainSpec, evaluate: Callable[[np.ndarray], np.ndarray], engine: str,
                 settings: Mapping[str, Any]) -> dict:
    """The most probable failure point in standard-normal space.

    A single uncertain drop height: the critical height (``design.critical_value``, bisection at the same engine
    settings) mapped to its normal score.  Otherwise FORM: ``min |u|^2 / 2`` subject to ``g(u) = 1 - sigma /
    allowable = 0`` by SLSQP, ``g`` and its forward-difference gradient from one batched call per iterate.
    ``evaluate(x)`` -> g of input rows.
    """
    start = time.perf_counter()
    if spec.keys == ["drop.height"]:
        from .design import critical_value

        median = float(spec.transform(np.zeros((1, 1)))[0, 0])
        found = critical_value(scn, engine, "drop.height", median, 2 * median, dict(settings))
        if found.ok:
            u = spec.inverse(np.array([[found.value]]))[0]
            return _point(spec, u, "critical drop height (bisection, design.critical_value)", found.evaluations,
                          True, time.perf_counter() - start, 0.0)
    cache: dict = {}
    d = spec.dimension
    calls = [0]

    def at(u):
        key = tuple(np.round(u, 14))
        if key not in cache:
            points = np.vstack([u, u + FORM_STEP * np.eye(d)])
            g = evaluate(spec.transform(points))
            calls[0] += len(points)
            if not np.all(np.isfinite(g)):
                raise CrossvalError("design point: a drop failed during the search")
            cache[key] = (g[0], (g[1:] - g[0]) / FORM_STEP)
        return cache[key]

    result = optimize.minimize(lambda u: 0.5 * float(u @ u), np.zeros(d), jac=lambda u: u, method="SLSQP",
                               constraints=[{"type": "eq", "fun": lambda u: at(u)[0], "jac": lambda u: at(u)[1]}],
                               options={"maxiter": 60, "ftol": 1e-10})
    u = np.asarray(result.x, float)
    g_final = at(u)[0]
    converged = bool(result.success) and abs(g_final) < 1e-3
    return _point(spec, u, "FORM (SLSQP in standard-normal space)", calls[0], converged,
                  time.perf_counter() - start, float(g_final))


def _point(spec, u, how, evaluations, converged, wall, g) -> dict:
    beta = float(np.linalg.norm(u))
    x = spec.transform(u[None])[0]
    return {"x": {k: float(v) for k, v in zip(spec.keys, x)}, "u": [float(v) for v in u], "beta": beta,
            "form_probability": float(stats.norm.sf(beta)), "alpha": {k: float(v / beta) if beta else math.nan
                                                                      for k, v in zip(spec.keys, u)},
            "method": how, "evaluations": int(evaluations), "converged": converged, "limit_state": g,
            "wall_time_s": wall}


# ============================================================================================== the study

def reliability(scenario: Scenario, spec: UncertainSpec | Mapping, samples: int, engine: str = REFERENCE_ENGINE,
                seed: int = 0, batch: bool = True, store=None, progress: bool = False, *,
                method: str = "auto", settings: Mapping[str, Any] | None = None, workers: int = 1,
                quantum: int | None = STEP_QUANTUM) -> ReliabilityResult:
    """P(peak |root stress| > allowable) of ``scenario`` under ``spec`` (an :class:`UncertainSpec` or the
    ``[uncertain]`` table).

    ``method``: "monte-carlo"; "importance" (design point, then ``samples`` importance samples); "auto" (Monte
    Carlo, then importance sampling with as many samples if fewer than :data:`MIN_FAILURES` exceed the allowable;
    the Monte Carlo figures are kept in ``monte_carlo``).  ``settings``: the engine's (default: its defaults);
    ``batch``: fem through the batched scheme; ``workers``: processes; ``store``: JSON-lines file to resume from.
    """
    start = time.perf_counter()
    if not isinstance(spec, UncertainSpec):
        spec = parse_uncertain(spec)
    if method not in ("auto", "monte-carlo", "importance"):
        raise CrossvalError(f"reliability: method must be auto, monte-carlo or importance, got {method!r}")
    samples, seed = check_study_size(samples, seed, spec.dimension, what="reliability: ")
    resolved = _settings_for(engine, scenario, settings)
    evaluator = _Evaluator(scenario, spec, engine, resolved, batch, workers, store, progress, quantum)
    inputs = {i.key: {"dist": i.dist, **dict(i.params), "truncated_mass": i.truncated_mass} for i in spec.inputs}
    common = dict(scenario=scenario.name, engine=engine, settings=resolved, allowable=scenario.beam.allowable_stress,
                  seed=int(seed), inputs=inputs, workers=max(1, int(workers)))
    try:
        mc = None
        if method in ("auto", "monte-carlo"):
            mc = _monte_carlo(spec, evaluator, samples, seed)
            if method == "monte-carlo" or mc["estimate"]["failures"] >= MIN_FAILURES:
                return _finish(mc, "monte-carlo", evaluator, start, common)
        point = design_point(scenario, spec, lambda x: _limit_state(evaluator(x, " design point", keep=False)),
                             engine, resolved)
        result = _importance(spec, evaluator, samples, seed, np.array(point["u"]))
        result["design_point"] = point
        if mc is not None and result["estimate"]["failures"] == 0:
            mc["note"] = (f"importance sampling at the design point (beta {point['beta']:.3g}) found no sample over "
                          "the allowable either: the Monte Carlo estimate and its exact interval are kept")
            mc["design_point"] = point
            return _finish(mc, "monte-carlo", evaluator, start, common)
        if mc is not None:
            result["monte_carlo"] = {k: v for k, v in mc["estimate"].items()}
            result["failed_runs"] += mc["failed_runs"]
        return _finish(result, "importance", evaluator, start, common)
    finally:
        evaluator.store.close()


def _physical_memory() -> int | None:
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return None


def check_study_size(samples, seed, dimension: int = 1, what: str = "") -> tuple[int, int]:
    """``(samples, seed)`` as ints, or CrossvalError before anything runs: a count below 1 or above
    :data:`MAX_SAMPLES` (or whose arrays would not fit in half this machine's memory), a seed numpy refuses."""
    opt = (lambda name: f"{what}{name}") if what else (lambda name: f"--{name}")
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or int(samples) < 1:
        raise CrossvalError(f"{opt('samples')} {samples}: must be an integer >= 1, e.g. --samples 10000")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or int(seed) < 0:
        raise CrossvalError(f"{opt('seed')} {seed}: must be an integer >= 0 (numpy's random seeds are "
                            "non-negative), e.g. --seed 0")
    samples = int(samples)
    need = samples * (SAMPLE_BYTES + 32 * max(1, int(dimension)))
    memory = _physical_memory()
    if samples > MAX_SAMPLES or (memory and need > memory // 2):
        hours = samples * 0.5e-3 / 3600
        raise CrossvalError(f"{opt('samples')} {samples}: beyond the limit of {MAX_SAMPLES:,} samples (~{hours:.3g} h "
                            f"of one core at ~0.5 ms a drop, ~{need / 2**30:.3g} GiB of sample arrays); for a small "
                            "probability use --method importance, which needs thousands of samples")
    return samples, int(seed)


def _limit_state(evaluated) -> np.ndarray:
    peaks, allowable, _ = evaluated
    return 1.0 - peaks / allowable


def _monte_carlo(spec: UncertainSpec, evaluator: _Evaluator, samples: int, seed) -> dict:
    x = spec.sample(samples, seed)
    peaks, allowable, errors = evaluator(x, " monte carlo")
    ok = np.array([not e for e in errors]) & np.isfinite(peaks)
    fail = peaks[ok] > allowable[ok]
    return {"estimate": _mc_estimate(fail), "convergence": _convergence(fail, _mc_estimate),
            "importance": _spearman(x[ok], peaks[ok], spec.keys), "failed_runs": int((~ok).sum()),
            "first_errors": sorted({e for e in errors if e})[:3], "design_point": None, "monte_carlo": None}


def _importance(spec: UncertainSpec, evaluator: _Evaluator, samples: int, seed, u_star: np.ndarray) -> dict:
    u = u_star + spec.standard_normal(samples, seed, stream=1)
    x = spec.transform(u)
    peaks, allowable, errors = evaluator(x, " importance")
    ok = np.array([not e for e in errors]) & np.isfinite(peaks)
    weights = np.exp(-u[ok] @ u_star + 0.5 * float(u_star @ u_star))
    terms = weights * (peaks[ok] > allowable[ok])
    importance = _spearman(x[ok], peaks[ok], spec.keys)
    return {"estimate": _is_estimate(terms), "convergence": _convergence(terms, _is_estimate),
            "importance": importance, "failed_runs": int((~ok).sum()),
            "first_errors": sorted({e for e in errors if e})[:3], "monte_carlo": None}


def _finish(run: dict, method: str, evaluator: _Evaluator, start: float, common: dict) -> ReliabilityResult:
    est = run["estimate"]
    importance = run["importance"]
    point = run.get("design_point")
    if point is not None:
        for key in importance:
            importance[key]["form_alpha"] = point["alpha"][key]
            importance[key]["note"] = "spearman over the importance samples (not the input distribution)"
    return ReliabilityResult(
        method=method, probability=est["probability"], ci95=tuple(est["ci95"]), samples=est["samples"],
        ci95_method=est.get("ci95_method", "Wilson"), note=run.get("note", ""),
        failures=est["failures"], cov=est["cov"], convergence=run["convergence"], importance=importance,
        ci95_wilson=tuple(est["ci95_wilson"]) if "ci95_wilson" in est else None,
        ci95_clopper_pearson=tuple(est["ci95_clopper_pearson"]) if "ci95_clopper_pearson" in est else None,
        design_point=point, monte_carlo=run.get("monte_carlo"), failed_runs=run["failed_runs"],
        first_errors=run["first_errors"], ran=evaluator.ran, resumed=evaluator.resumed,
        wall_time_s=time.perf_counter() - start, cpu_time_s=evaluator.cpu_s, task_time_s=evaluator.task_s,
        **common)


def uncertain_table_from_file(path) -> dict:
    """The ``[uncertain]`` table of a TOML file (a scenario file or a file of its own)."""
    import tomllib

    try:
        data = tomllib.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"--uncertain {path}: cannot read: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"--uncertain {path}: malformed TOML: {exc}") from None
    table = data.get("uncertain")
    if not isinstance(table, Mapping) or not table:
        raise ScenarioError(f"--uncertain {path}: no [uncertain] table")
    return dict(table)


def reliability_inputs(scenario_name: str, samples: int, overrides: Mapping[str, Any] | None = None,
                       uncertain=None, seed: int = 0):
    """(scenario, parsed ``[uncertain]`` table, samples, seed) of a reliability study, each checked: the study's
    size and seed, the scenario, and its ``[uncertain]`` table or ``uncertain`` (a table, or a TOML file holding
    one)."""
    samples, seed = check_study_size(samples, seed)
    scn = scenario_mod.load(scenario_name, overrides)
    if isinstance(uncertain, (str, Path)):
        uncertain = uncertain_table_from_file(uncertain)
    table = uncertain if uncertain is not None else getattr(scn, "uncertain", None)
    if not table:
        raise ScenarioError(f"scenario {scn.name}: no [uncertain] table (add one, or pass --uncertain FILE.toml)")
    spec = parse_uncertain(table)
    check_study_size(samples, seed, spec.dimension)
    return scn, spec, samples, seed


def store_bytes(samples: int) -> int:
    """Room a reliability store needs for its first chunk of records (the check of ``--store`` up front)."""
    return min(samples, EVAL_CHUNK) * SAMPLE_RECORD_BYTES


#: the benchmark's uncertain drop height: P ~ 0.09 at fem's defaults on the baseline
BENCHMARK_TABLE = {"drop.height": {"dist": "norm", "loc": 1.2, "scale": 0.1}}


def benchmark_reliability(samples: int = 100_000, workers: Sequence[int] = (1, 2),
                          scenario_name: str = "hao_chen_2015", out=None) -> dict:
    """Wall time of a Monte Carlo reliability study of ``samples`` fem drops at fem's defaults (batched), on each
    worker count, with the CPU time the drops took in their processes and the load average before each run: on a
    shared machine ``cpu / (workers x wall)`` below 1 shows the cores were busy with other work, and ``on_core``
    (the chunks' CPU time over their wall time in their processes) below 1 that other work took the cores from them.
    ``alone_s`` estimates the wall time with the cores to itself (the time taken from the chunks given back), for a
    second scaling figure beside the measured one.

    Prints and returns ``{workers: {"wall_s", "drops_per_s", "cpu_s", "busy", "on_core", "alone_s", "probability",
    "load"}, "scaling", "scaling_alone"}``.
    """
    out = out or sys.stdout
    scn = scenario_mod.load(scenario_name)
    spec = parse_uncertain(BENCHMARK_TABLE)
    figures: dict = {}
    print(f"reliability benchmark: {samples} fem drops (defaults, batched), {scenario_name}, drop.height "
          f"norm(1.2, 0.1), {os.cpu_count()} cores", file=out)
    for count in workers:
        load = os.getloadavg()[0]
        result = reliability(scn, spec, samples, method="monte-carlo", workers=count)
        wall, cpu = result.wall_time_s, result.cpu_time_s
        on_core = cpu / result.task_time_s if result.task_time_s > 0 else math.nan
        alone = wall - max(0.0, result.task_time_s - cpu) / count
        figures[count] = {"wall_s": wall, "drops_per_s": samples / wall, "cpu_s": cpu, "busy": cpu / (count * wall),
                          "on_core": on_core, "alone_s": alone, "probability": result.probability, "load": load}
        print(f"  {count} worker{'s' if count > 1 else ' '}: {wall:7.1f} s, {samples / wall:8.0f} drops/s; drops' "
              f"cpu {cpu:6.1f} s ({100 * cpu / (count * wall):3.0f} % of {count} core{'s' if count > 1 else ''}, on a "
              f"core {100 * on_core:3.0f} % of their time); P = {result.probability:.5f}; load average before "
              f"{load:.2f}", file=out)
    if 1 in figures and len(figures) > 1:
        top = max(k for k in figures if isinstance(k, int))
        figures["scaling"] = figures[1]["wall_s"] / figures[top]["wall_s"]
        figures["scaling_alone"] = figures[1]["alone_s"] / figures[top]["alone_s"]
        print(f"  scaling {top} vs 1 worker: {figures['scaling']:.2f} (ideal {top}, goal >= 1.8 on 2; "
              f"{figures['scaling_alone']:.2f} estimated with the cores to itself); {samples} samples on {top} workers "
              f"in {figures[top]['wall_s']:.1f} s (goal <= 60 s for 10^5 on 2)", file=out)
    return figures


__all__ = ["ReliabilityResult", "reliability",
           "design_point", "wilson_interval", "clopper_pearson_interval", "sample_scenarios", "check_samples",
           "reliability_inputs", "store_bytes", "benchmark_reliability", "uncertain_table_from_file"]
