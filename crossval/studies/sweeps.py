"""Sweeps at scale: parallel local or dask.distributed execution, resumable store, benchmark."""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from .. import engines, scenario as scenario_mod
from ..errors import CrossvalError
from ..exec import Executor
from ..exec.cluster import dask_worker_config
from ..exec.plan import task_size
from ..exec.pool import sigterm_as_interrupt
from ..exec.progress import Progress
from ..exec.store import JsonlStore
from ..metrics import lift_off_time
from ..result import jsonable
from ..runtime import log, one_blas_thread_for_children
from ..scenario import Scenario
from .common import REFERENCE_ENGINE


@dataclass(frozen=True)
class SweepCase:
    """One drop of a sweep: a scenario (name in models/ or a TOML path), its overrides, an engine, its settings.

    Small and picklable on purpose: this is what travels to a worker process or a dask cluster.
    """

    scenario: str
    overrides: Mapping[str, Any] = field(default_factory=dict)
    engine: str = REFERENCE_ENGINE
    settings: Mapping[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"scenario": self.scenario, "overrides": jsonable(dict(self.overrides)), "engine": self.engine,
                "settings": jsonable(dict(self.settings))}

    @property
    def case_id(self) -> str:
        """Deterministic key of the case (same case, same id, on any machine): the store is keyed by it."""
        text = json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()[:20]


def overrides_from_file(scn: Scenario) -> dict[str, Any]:
    """Dotted-key overrides that turn the scenario's file into ``scn`` (changes made in memory, e.g. ``--set``)."""
    if not scn.source:
        raise CrossvalError(f"scenario {scn.name} has no file: a sweep case names a file in models/ or a path")
    on_file, here = scenario_mod.to_dict(scenario_mod.load(scn.source)), scenario_mod.to_dict(scn)
    out = {}
    for section, values in here.items():
        if isinstance(values, dict):
            for key, value in values.items():
                if on_file.get(section, {}).get(key) != value:
                    out[f"{section}.{key}"] = value
        elif on_file.get(section) != values:
            out[section] = values
    return {k: v for k, v in out.items() if not k.startswith(("engines.", "tolerances."))}


#: the store's record format: 2 keys each record by what computed it (:func:`store_keys`); a record without a
#: ``key`` (written by an older crossval) is never reused: its case runs again
STORE_FORMAT = 2
#: override keys that change one value of the scenario and reference no file: with them a case's content is
#: the file's content plus the overrides (``cushion.curve`` names a file, ``engines.*`` change the settings)
_PLAIN_OVERRIDES = frozenset(scenario_mod.known_keys()) - {"cushion.curve"}


def _plain_json(value) -> str:
    """``scenario.canonical_json`` of a value already in plain JSON types (skips its ~0.1 ms a case conversion)."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=True)


def _failure_text(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


def _key_settings(engine, table: Mapping[str, Any], given: Mapping[str, Any]):
    """The engine's settings as ``Engine.resolve_settings`` resolves them (defaults, the scenario's
    ``[engines.NAME]`` table, the case's), without its checks (they cost ~20 ms a case; a refused setting is the
    case's recorded error, and its text goes in the key)."""
    settings = dict(engine.DEFAULTS)
    try:
        for source in (table, given):
            for key, value in source.items():
                setting = engine.SETTINGS.get(key)
                settings[key] = setting.coerce(f"{engine.name}.{key}", value) if setting is not None else value
    except Exception as exc:
        return {"unresolved": jsonable({"table": dict(table), "given": dict(given)}), "error": _failure_text(exc)}
    return jsonable(settings)


def store_keys(cases: Sequence[SweepCase]) -> list[str]:
    """The store key of each case: sha256 of the canonical JSON (``scenario.canonical_json``) of

    - the case (scenario reference, overrides, engine, settings as given: its ``case_id``) and :data:`STORE_FORMAT`;
    - the content of the scenario (``scenario.content_digest``: after ``extends``, with the rows of the cushion
      curve file; the file's content, which with the case's overrides determines the drop; where an override
      names a file or changes the engine's table, the overridden scenario's own content);
    - the engine's resolved settings (:func:`_key_settings`);
    - the versions: the engine's ``versions()`` (crossval, numpy, scipy, its simulator) and its availability text.

    A scenario that cannot be loaded or an unknown engine puts its error text in place of what it lacks. The
    worker running a case stamps the key of what it ran on the record (:func:`run_case`, :func:`_sweep_task`);
    :func:`run_sweep` reuses a stored record only where that key equals the one it computes now, so an edited
    scenario or curve file, other settings or another version runs again. Files are read once per call and
    scenario name (a grid's cases share one file)."""
    bases: dict[str, Any] = {}
    runners: dict[str, Any] = {}
    settings_cache: dict = {}
    out = []
    for case in cases:
        overrides, described = dict(case.overrides), case.to_dict()
        if case.scenario not in bases:
            try:
                base = scenario_mod.load(case.scenario)
                bases[case.scenario] = (base, scenario_mod.content_digest(base))
            except Exception as exc:
                bases[case.scenario] = (None, f"unloadable: {_failure_text(exc)}")
        base, content = bases[case.scenario]
        scn, plain = base, all(k in _PLAIN_OVERRIDES for k in overrides)
        if base is not None and not plain:
            try:
                scn = base.with_overrides(overrides)
                content = scenario_mod.content_digest(scn)
            except Exception as exc:
                scn, content = None, f"unloadable: {_failure_text(exc)}"
        if case.engine not in runners:
            try:
                engine = engines.get(case.engine)
                ok, text = engine.availability()
                runners[case.engine] = (engine, {"versions": dict(engine.versions()),
                                                 "availability": text if ok else "unavailable"})
            except Exception as exc:
                runners[case.engine] = (None, {"error": _failure_text(exc)})
        engine, versions = runners[case.engine]
        if engine is None or scn is None:
            settings = None
        else:
            table = scn.engine_settings(case.engine)
            cache_key = (case.scenario, case.engine, _plain_json(described["settings"])) if plain else None
            settings = settings_cache.get(cache_key) if plain else None
            if settings is None:
                settings = _key_settings(engine, table, dict(case.settings))
                if plain:
                    settings_cache[cache_key] = settings
        payload = {"format": STORE_FORMAT, "case": described, "scenario": content, "settings": settings,
                   "versions": jsonable(versions)}
        out.append(hashlib.sha256(_plain_json(payload).encode("ascii")).hexdigest()[:32])
    return out


def _keyed(cases: Sequence[SweepCase], run: Callable[[], list[dict]]) -> list[dict]:
    """``run()``'s records of ``cases``, each stamped with its store key, taken before and after the run: where
    they differ (a file edited while the case ran) the key is "", which no sweep reuses."""
    before = store_keys(cases)
    records = run()
    after = store_keys(cases)
    for record, key, again in zip(records, before, after):
        record["key"] = key if key == again else ""
    return records


def run_case(case: SweepCase) -> dict:
    """Run one case; every failure becomes a record with an error string (the sweep goes on). The record's ``key``
    is the :func:`store_keys` key of what ran."""
    return _keyed([case], lambda: [_run_case(case)])[0]


def _run_case(case: SweepCase) -> dict:
    start = time.perf_counter()
    record = {"case_id": case.case_id, "case": case.to_dict(), "peaks": {}, "wall_time_s": math.nan,
              "rebound_s": None, "error": "", "versions": {}, "settings_used": {}}
    try:
        scn = scenario_mod.load(case.scenario, dict(case.overrides))
        result = engines.get(case.engine).run(scn, dict(case.settings))
    except Exception as exc:
        record["error"] = f"{type(exc).__name__}: {exc}"
        record["wall_time_s"] = time.perf_counter() - start
        return record
    record["peaks"] = {name: [p.value, p.time] for name, p in result.peaks().items()}
    record["rebound_s"] = lift_off_time(result.time, result["main_disp"])
    record["wall_time_s"] = result.wall_time_s
    record["versions"] = dict(result.versions)
    record["settings_used"] = jsonable(result.settings)
    return record


@dataclass
class SweepResult:
    """Records in the order of the cases, and how many ran now versus came from the store."""

    cases: list[SweepCase]
    records: list[dict]
    ran: int  #: cases run by this call
    resumed: int  #: cases taken from the store
    wall_time_s: float
    executor: str
    workers: int | None
    tasks: int = 0  #: tasks sent to the executor (a batched task runs many cases)
    slots: int = 0  #: tasks the executor ran at once (local processes, dask worker threads)
    map_wall_s: float = math.nan  #: from the first task sent to the last result (no pool or cluster start-up)
    compute_s: float = 0.0  #: seconds spent inside the tasks, summed over them (measured in the workers)
    cpu_s: float = 0.0  #: CPU seconds of the tasks' processes while in them (below compute_s: cores shared)

    @property
    def task_overhead(self) -> float:
        """Share of the executor's time not spent computing: ``1 - compute_s / (slots x map_wall_s)`` with the
        slots the tasks could fill (scheduling, transfers, pickling, start of the workers, idle at the end)."""
        used = min(self.slots, self.tasks)
        if not used or not self.map_wall_s > 0:
            return math.nan
        return 1.0 - self.compute_s / (used * self.map_wall_s)

    @property
    def failed(self) -> list[dict]:
        return [r for r in self.records if r["error"]]

    def peaks(self, channel: str) -> np.ndarray:
        """Signed peak of ``channel`` per case (nan for failed cases)."""
        return np.array([r["peaks"][channel][0] if not r["error"] else math.nan for r in self.records])


#: the record fields of a store line and their types (``wall_time_s`` a number, ``rebound_s`` a number or null)
_RECORD_FIELDS = {"case_id": str, "case": dict, "peaks": dict, "error": str, "versions": dict, "settings_used": dict}
#: a sweep refuses a grid of more cases than this (a typo'd COUNT must not allocate gigabytes or run for weeks)
MAX_CASES = 100_000
#: an upper estimate of one sweep record's bytes in a store (measured ~780 on the paper's drop), for ``ulimit -f``
STORE_RECORD_BYTES = 1024
#: ``sweep`` checks every case's scenario before starting; the engine settings (stability, step and memory
#: limits: ~20 ms a case for fem) are checked on every case up to this many, else on the grid's corners
FULL_SETTINGS_CHECK = 64


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def valid_record(record) -> bool:
    """A store line that is a whole record: every field of :func:`run_case`'s record, of the right type, and a
    ``case`` that hashes to its ``case_id`` (a line edited or garbled into another case is not trusted). Whether
    it is reused is for its ``key`` to say (:func:`run_sweep`): a record without one (an older crossval's) is whole
    but never reused."""
    if not isinstance(record, dict):
        return False
    if any(not isinstance(record.get(key), kind) for key, kind in _RECORD_FIELDS.items()):
        return False
    if "key" in record and not isinstance(record["key"], str):
        return False
    if not _is_number(record.get("wall_time_s")):
        return False
    if record.get("rebound_s") is not None and not _is_number(record["rebound_s"]):
        return False
    if not record["error"] and not record["peaks"]:
        return False
    for value in record["peaks"].values():
        if not (isinstance(value, list) and len(value) == 2 and all(_is_number(v) for v in value)):
            return False
    case = record["case"]
    if set(case) != {"scenario", "overrides", "engine", "settings"} or not isinstance(case["scenario"], str) \
            or not isinstance(case["engine"], str) or not isinstance(case["overrides"], dict) \
            or not isinstance(case["settings"], dict):
        return False
    try:
        return SweepCase(**case).case_id == record["case_id"]
    except Exception:  # an unhashable or unserialisable value: not a record this code wrote
        return False


def _parse_store(data: bytes) -> tuple[dict[str, dict], list[str | None], bool, dict[str, dict]]:
    """(case id -> last valid record, the unusable lines' case ids (None if unknown), looks like a store, store
    key -> last valid record with that key)."""
    done: dict[str, dict] = {}
    by_key: dict[str, dict] = {}
    unusable: list[str | None] = []
    lines = [line for line in data.split(b"\n") if line.strip()]
    keyed = False
    for line in lines:
        try:
            record = json.loads(line)
        except (ValueError, RecursionError):  # torn, not UTF-8, not JSON
            unusable.append(None)
            continue
        case_id = record.get("case_id") if isinstance(record, dict) else None
        keyed = keyed or isinstance(case_id, str)
        if valid_record(record):
            done[case_id] = record
            if record.get("key"):
                by_key[record["key"]] = record
        else:
            unusable.append(case_id if isinstance(case_id, str) else None)
    torn_first = len(lines) == 1 and lines[0].lstrip().startswith(b'{"case')  # killed during the first write
    return done, unusable, keyed or torn_first or not lines, by_key


def load_store(path) -> dict[str, dict]:
    """case id -> its last whole record in a JSON-lines store; unusable lines (torn by an interruption, incomplete,
    garbled) are ignored, so their cases run again (:func:`run_sweep` says how many). :func:`run_sweep` reuses a
    record only where its ``key`` is the case's :func:`store_keys` key now."""
    try:
        data = Path(path).read_bytes()
    except FileNotFoundError:
        return {}
    except OSError as exc:
        raise CrossvalError(f"--store {path}: cannot read it ({exc.strerror or exc}); choose another file") from None
    return _parse_store(data)[0]












#: batched fem tasks of a sweep (``run_sweep(batch=True)``, the automatic chunk size of :func:`batch_task_size`):
#: at least this many cases a task, unless fewer would leave a worker idle. A batched drop costs 0.4-2 ms plus
#: ~0.2 s of fixed cost per block (the step loop, the engine's checks on a member per beam), so a task of 256
#: computes for ~0.3-1 s, against ~1 ms per task on the local pool and a few ms on dask (scheduling, transfers)
BATCH_TASK_MIN_CASES = 256
#: ... at most this many (the batched scheme's block); progress, and dask's loss on an interruption, go by tasks
BATCH_TASK_MAX_CASES = 4096
#: ... and this many tasks per worker and round: the chunks are dealt out, so they hold like mixes and finish
#: together; smaller ones cost more (measured, 5000 cases on 2 workers: 2 tasks a worker took 12 % more CPU than 1,
#: each task paying the step loop's fixed cost on its own partial blocks)
BATCH_TASKS_PER_WORKER = 1
#: fem cases of one scenario and settings fewer than this run one by one, a task each (a batched call's fixed
#: cost is that of ~4 single drops, so a batch of a few saves well under a second)
BATCH_MIN_CASES = 16


def batch_task_size(cases: int, slots: int) -> int:
    """Cases per batched task (the automatic chunk size, :func:`crossval.exec.plan.task_size`): a task per slot
    and round, as few rounds as keep a task within :data:`BATCH_TASK_MAX_CASES`, at least
    :data:`BATCH_TASK_MIN_CASES` unless that would leave a slot idle."""
    return task_size(cases, slots, most=BATCH_TASK_MAX_CASES, least=BATCH_TASK_MIN_CASES,
                     per_slot=BATCH_TASKS_PER_WORKER)


def _batchable_case(case: SweepCase) -> bool:
    return engines.get(case.engine).batchable(case.settings)


def _plan_tasks(cases: Sequence[SweepCase], batch: bool, slots: int) -> list[tuple[bool, list[int]]]:
    """(batched, indexes of ``cases``) per task: batchable fem cases in chunks of one scenario and settings, of
    about :func:`batch_task_size` cases (equal within a group, dealt out in turn, so that each chunk holds a like mix
    of a grid's cheap and dear corners and the workers finish together); every other case a task of its own."""
    groups: dict = {}
    singles: list[int] = []
    for i, case in enumerate(cases):
        if batch and _batchable_case(case):
            groups.setdefault((case.scenario, repr(sorted(dict(case.settings).items()))), []).append(i)
        else:
            singles.append(i)
    for key in [k for k, idx in groups.items() if len(idx) < BATCH_MIN_CASES]:
        singles += groups.pop(key)
    size = batch_task_size(sum(map(len, groups.values())), slots)
    tasks = [(False, [i]) for i in sorted(singles)]
    for idx in groups.values():
        count = math.ceil(len(idx) / size)
        tasks += [(True, idx[k::count]) for k in range(count)]
    return tasks


def _sweep_task(task: tuple[bool, tuple[SweepCase, ...]]) -> tuple[list[dict], float, float]:
    """Worker entry: (batched, cases) -> (their records in order, the seconds this task computed, its CPU seconds)."""
    start, cpu = time.perf_counter(), time.process_time()
    batched, cases = task
    if batched:
        from .batch import run_cases_batch

        records = _keyed(cases, lambda: run_cases_batch(cases))
    else:
        records = [run_case(case) for case in cases]
    return records, time.perf_counter() - start, time.process_time() - cpu


class _Store:
    """The sweep's records in the study store (:class:`crossval.exec.store.JsonlStore`: locked against a second
    sweep, one write per record as it arrives, so an interruption loses none and a failed write leaves no torn
    record). A file none of whose lines is a sweep record is refused, not appended to."""

    def __init__(self, path):
        self.file = JsonlStore(path, busy="another sweep is running on this store; wait for it to finish (then "
                               "rerun: only missing cases run) or give another --store", runs="sweeps")
        self.path = self.file.path
        self.records, self.unusable, store_like, self.by_key = _parse_store(self.file.data)
        try:
            if not store_like:
                raise CrossvalError(f"--store {self.path}: this file is not a sweep store (no line of it is a "
                                    "record); give a new or a store file")
            self.file.end_torn_line()
        except BaseException:
            self.close()
            raise
        self.ids: set[str] = set(self.records)

    def append(self, record: dict) -> None:
        if self.path:
            self.file.append([record], "a record", f"the {len(self.ids)} case(s) stored")
            self.ids.add(record["case_id"])

    def close(self) -> None:
        self.file.close()


def run_sweep(cases: Sequence[SweepCase], executor: str = "local", workers: int | None = None, scheduler=None,
              store=None, progress: bool = True, retry_failed: bool = False, batch: bool = True) -> SweepResult:
    """Run ``cases`` in parallel; records come back in the order of ``cases`` whichever executor ran them.

    Parameters
    ----------
    cases : sequence of SweepCase
        The drops.
    executor : "local" or "dask"
        ``local``: a process pool on this machine; ``dask``: a dask.distributed cluster.
    workers : int, optional
        Local processes (default ``os.cpu_count()``); for ``dask`` without a scheduler, the local cluster's size.
    scheduler : str or dask.distributed.Client, optional
        The cluster's address (``tcp://host:8786``, reached within :data:`DASK_CONNECT_TIMEOUT_S`) or a connected
        client; only with ``executor="dask"``. A dask scheduler runs the pickled tasks it is sent: use only a
        trusted one.
    store : path, optional
        Append-only JSON-lines file, one record per finished case, keyed by what computed it (:func:`store_keys`:
        the case, the content of its scenario and of the files it reads, the engine's resolved settings, the
        versions); a case whose record has the key it has now is not run again (a recorded failure is, with
        ``retry_failed``). A record of other content, settings or versions (the scenario or its curve file edited,
        another crossval or simulator version, or an older crossval's record without a key) is not reused: the
        case runs again, with one line on stderr saying how many. Unusable lines (torn, incomplete) are ignored and
        their cases run again, also counted on stderr. The store is locked while the sweep runs: a second sweep on
        it is refused (CrossvalError).
    progress : bool
        A progress bar (tqdm) or counter on stderr.
    batch : bool
        fem cases with the batched scheme's settings (modal integrator, no profiles) run in chunks, one batched
        fem call per task (``crossval.studies.batch.run_cases_batch``: each case at exactly fem's step, so its
        record equals ``run_case``'s to round-off, 1e-12, with its own error if it fails); the chunk size is
        automatic (:func:`batch_task_size`: a task per worker and round, at most 4096 cases, so the task
        overhead stays a few % of the compute: ``SweepResult.task_overhead``). A batched task the executor loses (a
        crashed or lost worker) has its cases run again one by one; Ctrl-C lets a running batched task finish
        whole (seconds). ``False``: every case a task of its own.

    Notes
    -----
    Local workers are fresh interpreters (forkserver, else spawn), so a script calling this needs the usual
    ``if __name__ == "__main__":`` guard.  Ctrl-C or SIGTERM (from the main thread) cancels the cases not
    started, lets the running ones finish into the store (local executor; dask cancels them) and raises
    KeyboardInterrupt; the next call with the same store runs only the rest. Workers exit when this process
    dies, even by SIGKILL. A store write that fails (disk full) raises :class:`~crossval.io.OutputFailure`; the
    records written before it are kept.
    """
    start = time.perf_counter()
    pool = Executor(executor, workers, scheduler)
    cases = [c if isinstance(c, SweepCase) else SweepCase(**c) for c in cases]
    ids = [c.case_id for c in cases]
    unique = set(ids)
    sink = _Store(store)
    try:
        keys = store_keys(cases) if sink.path else [""] * len(cases)
        key_of = dict(zip(ids, keys))
        stored = {i: sink.by_key[k] for i, k in key_of.items()
                  if k in sink.by_key and sink.by_key[k]["case_id"] == i}  # made by what this sweep would run
        again = {i for i in sink.unusable if i in unique and i not in stored}
        if sink.unusable:
            log(f"warning: --store {store}: ignored {len(sink.unusable)} unusable line(s) (torn or incomplete "
                f"records); {len(again)} case(s) of this sweep run again because of them")
        stale = {i for i in unique if i in sink.records and i not in stored and i not in again}
        if stale:
            log(f"note: --store {store}: {len(stale)} stored case(s) of this sweep are out of date (the scenario, a file it "
                "reads, the engine settings or the versions changed since, or an older crossval stored them): they run "
                "again")
        if retry_failed:
            stored = {k: v for k, v in stored.items() if not v.get("error")}
        records: dict[str, dict] = {i: stored[i] for i in ids if i in stored}
        todo_ids = list(dict.fromkeys(i for i in ids if i not in records))  # a case listed twice runs once
        todo = [cases[ids.index(i)] for i in todo_ids]
        if todo:
            pool.open()  # a dask cluster is reached before the bar starts; kept for a second round, closed below
        bar = Progress(len(unique), len(unique) - len(todo), progress)
        slots = pool.slots
        plan = _plan_tasks(todo, batch, slots)
        current = plan
        stats = {"compute": 0.0, "cpu": 0.0, "map": 0.0}
        retry: list[int] = []
        moved: list[str] = []  # cases whose worker ran other content, settings or versions than planned here

        def done(index: int, record: dict | None, failure: str) -> None:
            case = todo[index]
            if record is None:  # the executor, not the case, failed: reported now, retried on the next run
                record = {"case_id": case.case_id, "case": case.to_dict(), "peaks": {}, "wall_time_s": math.nan,
                          "rebound_s": None, "error": failure, "versions": {}, "settings_used": {}, "key": ""}
            else:
                if sink.path and record.get("key") != key_of[case.case_id]:
                    moved.append(case.case_id)
                sink.append(record)
            records[case.case_id] = record
            bar.update()

        def task_done(index: int, value, failure: str) -> None:
            batched, members = current[index]
            if value is None:
                if batched:  # the executor lost a batched task: its cases run again, one by one
                    retry.extend(members)
                else:
                    done(members[0], None, failure)
                return
            task_records, seconds, cpu = value
            stats["compute"] += seconds
            stats["cpu"] += cpu
            for i, record in zip(members, task_records):
                done(i, record, "")

        def run(tasks) -> None:
            items = [(batched, tuple(todo[i] for i in members)) for batched, members in tasks]
            tic = time.perf_counter()
            pool.map(_sweep_task, items, task_done)
            stats["map"] += time.perf_counter() - tic

        try:
            with sigterm_as_interrupt():
                if todo:
                    run(plan)
                if retry:
                    current = [(False, [i]) for i in retry]
                    run(current)
        except KeyboardInterrupt:
            bar.close()
            if sink.path:
                log(f"--store {sink.path}: {len(sink.ids & unique)} of {len(unique)} cases stored; run the same "
                    "command again to resume")
            raise
        finally:
            bar.close()
            pool.close()
            if moved:
                log(f"warning: --store {store}: {len(moved)} case(s) ran on another scenario content, settings or "
                    "versions than this machine has now (a file edited during the sweep, or workers with other files "
                    "or versions): their records are stored under what ran, so they run again next time")
    finally:
        sink.close()
    return SweepResult(cases, [records[i] for i in ids], len(todo), len(unique) - len(todo),
                       time.perf_counter() - start, executor, workers, len(plan), slots, stats["map"],
                       stats["compute"], stats["cpu"])


def _grid_axes(specs: Sequence[str]) -> list[tuple[str, list]]:
    axes: list[tuple[str, list]] = []
    for spec in specs:
        key, _, text = spec.partition("=")
        key, text = key.strip(), text.strip()
        if not key or not text:
            raise CrossvalError(f"--grid {spec!r}: expected KEY=START:STOP:COUNT or KEY=V1,V2,...")
        if any(key == k for k, _ in axes):
            raise CrossvalError(f"--grid {spec!r}: {key} is on the grid twice; give all its values in one --grid")
        if text.count(":") == 2:
            first, last, count = text.split(":")
            try:
                lo, hi, n = float(first), float(last), int(count)
            except ValueError:
                raise CrossvalError(f"--grid {spec!r}: START and STOP must be numbers, COUNT an integer") from None
            if n < 1:
                raise CrossvalError(f"--grid {spec!r}: COUNT must be >= 1, got {n}")
            if n > MAX_CASES:
                raise CrossvalError(f"--grid {spec!r}: COUNT {n} is more than {MAX_CASES} cases")
            if not (math.isfinite(lo) and math.isfinite(hi)):
                raise CrossvalError(f"--grid {spec!r}: START and STOP must be finite")
            values = [float(v) for v in np.linspace(lo, hi, n)]
        else:
            items = text.split(",")
            if len(items) > MAX_CASES:
                raise CrossvalError(f"--grid {spec!r}: {len(items)} values is more than {MAX_CASES} cases")
            values = [scenario_mod.parse_override(f"{key}={item}")[1] for item in items]
        axes.append((key, values))
    total = math.prod(len(values) for _, values in axes)
    if total > MAX_CASES:
        raise CrossvalError(f"--grid: {total} cases is more than {MAX_CASES}; use fewer values")
    return axes


def _product(axes: Sequence[tuple[str, list]]) -> list[dict[str, Any]]:
    grid = [{}]
    for key, values in axes:
        grid = [{**point, key: value} for point in grid for value in values]
    return grid


def parse_grid(specs: Sequence[str]) -> list[dict[str, Any]]:
    """Cartesian product of ``KEY=START:STOP:COUNT`` (linspace) or ``KEY=V1,V2,...`` specs, as override dicts.

    COUNT >= 1, START and STOP finite, a key once, at most :data:`MAX_CASES` points; else CrossvalError.
    """
    return _product(_grid_axes(specs))


def _label(point: Mapping[str, Any]) -> str:
    return ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in point.items())


def check_cases(cases: Sequence[SweepCase], points: Sequence[Mapping[str, Any]], corners: Sequence[int]) -> None:
    """Refuse bad input before any worker starts (CrossvalError naming the case): every case's scenario and
    overrides; the engine; its settings (keys, types, stability and limits) on every case up to
    :data:`FULL_SETTINGS_CHECK` cases, else on ``corners`` (the grid's extremes). A setting refused on another
    case at run time is that case's failure."""
    names = {c.engine for c in cases}
    for name in names:
        engines.get(name)  # an unknown engine: CrossvalError with a suggestion
    scenarios = []
    for case, point in zip(cases, points):
        try:
            scenarios.append(scenario_mod.load(case.scenario, dict(case.overrides)))
        except CrossvalError as exc:
            raise CrossvalError(f"sweep case {_label(point)}: {exc}") from None
    checked = range(len(cases)) if len(cases) <= FULL_SETTINGS_CHECK else corners
    for index in checked:
        case = cases[index]
        if not engines.get(case.engine).availability()[0]:
            continue  # said once by the caller (exit 1), not as a settings error
        try:
            engines.get(case.engine).resolve_settings(scenarios[index], dict(case.settings))
        except CrossvalError as exc:
            raise CrossvalError(f"sweep case {_label(points[index])}: {exc}") from None


def _corners(axes: Sequence[tuple[str, list]], limit: int = FULL_SETTINGS_CHECK) -> list[int]:
    """Indexes, in the product order of :func:`_product`, of the points at the first/last value of every axis."""
    sizes = [len(values) for _, values in axes]
    out = []
    for choice in itertools.product(*[sorted({0, n - 1}) for n in sizes]):
        index = 0
        for pick, n in zip(choice, sizes):
            index = index * n + pick
        out.append(index)
        if len(out) >= limit:
            break
    return out


def plan_sweep(scenario_name: str, engine: str = REFERENCE_ENGINE, grid: Sequence[str] = (),
               overrides: Mapping[str, Any] | None = None, settings: Mapping[str, Any] | None = None
               ) -> list[SweepCase]:
    """The cases of a sweep of ``engine`` over ``grid`` (``KEY=START:STOP:COUNT`` or ``KEY=V1,V2`` per axis), each
    checked before any worker starts (CrossvalError, exit 2, naming the case): the scenario, the grid (COUNT >= 1,
    a key once), every case's overrides, the engine and its settings (:func:`check_cases`)."""
    scenario_mod.scenario_path(scenario_name)  # an unknown scenario is a usage error, before any worker starts
    axes = _grid_axes(grid)
    points = _product(axes)
    cases = [SweepCase(scenario_name, {**(overrides or {}), **point}, engine, dict(settings or {}))
             for point in points]
    check_cases(cases, points, _corners(axes))
    return cases


def case_label(overrides: Mapping[str, Any]) -> str:
    """``key=value, ...`` of a case's overrides, as the sweep's text output names it."""
    return _label(overrides)


def benchmark_cases(n_cases: int = 200, engine: str = REFERENCE_ENGINE) -> list[SweepCase]:
    """A grid of about ``n_cases`` baseline drops over drop height x cushion nonlinearity."""
    n_e = max(1, int(round(math.sqrt(n_cases / 2))))
    n_h = max(1, math.ceil(n_cases / n_e))
    heights = np.linspace(0.3, 1.5, n_h)
    cushion_e = np.linspace(2e7, 5e8, n_e)
    grid = [SweepCase("hao_chen_2015", {"drop.height": float(h), "cushion.e": float(e)}, engine)
            for h in heights for e in cushion_e]
    return grid[:n_cases]


#: cases of the batched and dask parts of :func:`sweep_benchmark`
BENCH_BATCHED_CASES = 5000


def _bench_line(label: str, result: SweepResult, count: int) -> str:
    busy = result.cpu_s / result.compute_s if result.compute_s else math.nan
    return (f"  {label}: {result.wall_time_s:7.2f} s, {count / result.wall_time_s:7.1f} cases/s, {result.tasks} tasks, "
            f"task overhead {100 * result.task_overhead:4.1f} %, tasks on a core {100 * busy:3.0f} % of their time "
            f"({len(result.failed)} failed)")


def sweep_benchmark(n_cases: int = 200, workers: Sequence[int] = (1, 2), engine: str = REFERENCE_ENGINE,
                    out=None, batched_cases: int = BENCH_BATCHED_CASES, dask: bool = True) -> dict:
    """Print and return cases per second of sweeps over a drop height x cushion.e grid on each local worker count,
    with the scaling ratio: ``n_cases`` one case a task (``batch=False``), then ``batched_cases`` in batched fem
    tasks (the automatic chunk size), then (``dask`` and dask.distributed installed) the batched sweep on a local
    dask cluster of ``max(workers)`` one-thread workers, started and warmed up (imports) outside the timing, as an
    existing cluster is.  Each line gives the task overhead, ``1 - compute in the tasks / (slots x the executor's
    wall time)``: scheduling, transfers, pool start, idle workers at the end (target < 5 %).

    Local wall times include starting each pool's workers (forked from a server started once, before the timings).
    Returns ``{count: cases/s}`` of the one-case-a-task sweeps, plus ``"batched"`` and ``"dask"``: ``{count:
    {"rate", "overhead"}}``.
    """
    out = out or sys.stdout
    cases = benchmark_cases(n_cases, engine)
    run_sweep(cases[:1], workers=1, progress=False)  # start the fork server once, outside the timings
    rates: dict = {}
    print(f"sweep benchmark: {engine} drops over a drop height x cushion.e grid, {os.cpu_count()} cores, load "
          f"average {os.getloadavg()[0]:.2f}", file=out)
    print(f"one case a task ({len(cases)} cases), local process pool:", file=out)
    for count in workers:
        result = run_sweep(cases, workers=count, progress=False, batch=False)
        rates[count] = len(cases) / result.wall_time_s
        print(_bench_line(f"{count} worker{'s' if count > 1 else ' '}", result, len(cases)), file=out)
    if 1 in rates and len(rates) > 1:
        top = max(rates)
        print(f"  scaling ratio {top} vs 1 worker: {rates[top] / rates[1]:.2f} (ideal {top})", file=out)
    if not engines.get(engine).batchable({}) or batched_cases < 1:
        return rates
    big = benchmark_cases(batched_cases, engine)
    rates["batched"] = {}
    print(f"batched {engine} tasks ({len(big)} cases, automatic chunk size), local process pool:", file=out)
    for count in workers:
        result = run_sweep(big, workers=count, progress=False)
        rates["batched"][count] = {"rate": len(big) / result.wall_time_s, "overhead": result.task_overhead}
        print(_bench_line(f"{count} worker{'s' if count > 1 else ' '}", result, len(big)), file=out)
    batched = rates["batched"]
    if 1 in batched and len(batched) > 1:
        top = max(batched)
        print(f"  scaling ratio {top} vs 1 worker: {batched[top]['rate'] / batched[1]['rate']:.2f} (ideal {top}); "
              f"{batched[1]['rate'] / rates.get(1, math.nan):.1f}x the one-case-a-task rate on 1 worker", file=out)
    if not dask:
        return rates
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        print("dask: not installed (pip install \"dask[distributed]\"): no dask figures", file=out)
        return rates
    import dask

    count = max(workers)
    tic = time.perf_counter()
    with one_blas_thread_for_children(), dask.config.set(dask_worker_config()):
        cluster = LocalCluster(n_workers=count, threads_per_worker=1, processes=True, dashboard_address=None)
    try:
        with Client(cluster) as client:
            run_sweep(big[:2 * BATCH_MIN_CASES * count], executor="dask", scheduler=client, progress=False)  # imports
            started = time.perf_counter() - tic
            result = run_sweep(big, executor="dask", scheduler=client, progress=False)
    finally:
        cluster.close()
    rates["dask"] = {count: {"rate": len(big) / result.wall_time_s, "overhead": result.task_overhead}}
    print(f"batched {engine} tasks ({len(big)} cases) on a local dask cluster ({count} workers x 1 thread; started and "
          f"warmed up in {started:.1f} s, not counted):", file=out)
    print(_bench_line(f"{count} worker{'s' if count > 1 else ' '}", result, len(big)), file=out)
    return rates


# ============================================================================================== for `all`

#: the coarse damage map of `all`: drop heights [m] x cushion.e [N/m^3]
