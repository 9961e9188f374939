"""Running many drops: where the tasks of a study run, and what keeps their results.

One room for the machinery every study shares (sweeps, reliability, damage maps, bisections, ``all``):

- :mod:`.pool`: the local process pool (fresh workers, interrupts, crashed workers, no orphans);
- :mod:`.cluster`: a dask.distributed cluster as the other executor;
- :class:`Executor` (here): the choice between them, checked once, opened once for several maps;
- :mod:`.plan`: how many tasks a batch of drops is cut into;
- :mod:`.store`: the locked, append-only JSON-lines result store a study resumes from;
- :mod:`.progress`: the progress bar on stderr.

What a task computes, and what a record in a store means, is the study's (``crossval.studies``).
"""

from __future__ import annotations

import os
from typing import Any, Callable, Sequence

from ..errors import CrossvalError
from . import cluster
from .pool import MAX_WORKERS_PER_CORE, local_map

EXECUTORS = ("local", "dask")


def check(executor: str, workers, scheduler) -> None:
    """One-line CrossvalError for an executor choice that cannot run: an unknown executor, ``--scheduler``
    without dask, a worker count that is not a positive integer, or more local workers than is useful."""
    if executor not in EXECUTORS:
        raise CrossvalError(f"executor: expected 'local' or 'dask', got {executor!r}")
    if scheduler is not None and executor != "dask":
        raise CrossvalError("--scheduler: only with --executor dask (the local executor runs on this machine)")
    if workers is None:
        return
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise CrossvalError(f"--workers: must be an integer >= 1, got {workers!r}")
    if scheduler is not None:
        raise CrossvalError("--workers: a dask scheduler's cluster has its own workers; drop --workers")
    cores = os.cpu_count() or 1
    if executor == "local" and workers > MAX_WORKERS_PER_CORE * cores:
        raise CrossvalError(f"--workers {workers}: more than {MAX_WORKERS_PER_CORE} per core ({cores} cores) only "
                            "fight over the cores; use at most " + str(MAX_WORKERS_PER_CORE * cores))


class Executor:
    """Where a study's tasks run: ``local``, a process pool of ``workers`` processes (default: one per core), or
    ``dask``, a dask.distributed cluster (``scheduler``: its address, a connected Client, or None for a local
    cluster of ``workers`` processes). Checked when made (:func:`check`); a dask cluster is reached on
    :meth:`open` (or the first :meth:`map`) and kept for every map until :meth:`close`."""

    def __init__(self, kind: str = "local", workers: int | None = None, scheduler=None):
        check(kind, workers, scheduler)
        self.kind, self.workers, self.scheduler = kind, workers, scheduler
        self._client = None
        self._close: Callable[[], None] | None = None

    def open(self) -> "Executor":
        if self.kind == "dask" and self._client is None:
            self._client, self._close = cluster.connect(self.workers, self.scheduler)
        return self

    @property
    def slots(self) -> int:
        """How many tasks run at once: the local workers, or the dask cluster's threads once connected."""
        if self.kind == "local" or self._client is None:
            return self.workers or os.cpu_count() or 1
        try:
            return max(1, sum(self._client.nthreads().values()))
        except Exception:  # a scheduler without workers yet, an old client
            return self.workers or 1

    def map(self, function, items: Sequence, on_done: Callable[[int, Any, str], None]) -> None:
        """``function`` over ``items``; ``on_done(index, value, failure)`` as each one finishes (see
        :func:`crossval.exec.pool.local_map` for interrupts and crashed workers)."""
        if self.kind == "local":
            local_map(function, items, self.slots, on_done)
        else:
            self.open()
            cluster.dask_map(function, items, self.workers, self.scheduler, on_done, (self._client, lambda: None))

    def close(self) -> None:
        if self._close is not None:
            self._close()
        self._client = self._close = None

    def __enter__(self) -> "Executor":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
