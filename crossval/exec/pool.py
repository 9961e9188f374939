"""The local process pool: tasks on fresh worker processes, with what a long study needs from it.

- workers are fresh interpreters (forkserver, preloaded once, else spawn), one BLAS thread each;
- Ctrl-C or SIGTERM lets the running tasks finish (their results are delivered), a second interrupt stops at once;
- a worker that dies under a task (segfault, out-of-memory kill) costs that task only: the tasks that were running
  run again each alone, and the one that kills its worker alone is reported as failed (:data:`CRASH_FAILURE`);
- workers exit when the process running the pool dies, even by SIGKILL, so no process outlives the command.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import multiprocessing
import os
import select
import signal
import sys
import threading
import time
from typing import Any, Callable, Sequence

from ..errors import one_line
from ..runtime import log, one_blas_thread_for_children

#: the failure of a task whose worker process died under it while it ran alone (after a first crash among others)
CRASH_FAILURE = "the worker process died while running this case (a crash, out of memory or killed); it ran alone"
#: a local pool of more processes per core than this is refused: they would only fight over the cores
MAX_WORKERS_PER_CORE = 8
#: what the fork server imports once for every worker it forks (the drops' engines and the batched scheme)
PRELOAD = ("crossval.studies", "crossval.studies.batch", "crossval.engines.fem", "crossval.engines.fem_batch")


def _mp_context():
    # a fresh interpreter per worker, preloaded once: no fork of a parent holding threads (tqdm, BLAS, dask)
    if "forkserver" in multiprocessing.get_all_start_methods():
        context = multiprocessing.get_context("forkserver")
        context.set_forkserver_preload(list(PRELOAD))
        return context
    return multiprocessing.get_context("spawn")


def prestart_workers() -> None:
    """Start the fork server now, in the background: it imports crossval (~0.7 s) once for every worker it will
    fork, so a pool made a little later (after sampling, checks) need not wait for it. No-op without forkserver."""
    context = _mp_context()
    if context.get_start_method() != "forkserver":
        return
    from multiprocessing import forkserver

    with one_blas_thread_for_children():  # the server's numpy, and so every worker's, gets one BLAS thread
        forkserver.ensure_running()


@contextlib.contextmanager
def sigterm_as_interrupt():
    """Inside the block, SIGTERM raises KeyboardInterrupt in the main thread: a ``kill`` is handled like Ctrl-C
    (running cases finish into the store, the pool and its workers exit). No-op off the main thread, or when
    SIGTERM already has a handler (e.g. one installed by the command line)."""
    if threading.current_thread() is not threading.main_thread() or not hasattr(signal, "SIGTERM"):
        yield
        return
    previous = signal.getsignal(signal.SIGTERM)
    if previous is not signal.SIG_DFL:
        yield
        return

    def interrupt(signum, frame):
        raise KeyboardInterrupt("SIGTERM")

    signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


#: per worker process: one byte per case of the pool's batch, 1 = started, 2 = finished (read by the parent
#: after a worker died, to know which case was running)
_CASE_STATE = None


def _worker_init(parent_pid: int, state) -> None:
    """Worker initializer: SIGINT and SIGHUP ignored (Ctrl-C and a closed terminal reach the whole process group,
    the parent decides what stops); exit when the parent is gone; the shared case states."""
    global _CASE_STATE
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "SIGHUP"):
        signal.signal(signal.SIGHUP, signal.SIG_IGN)
    _CASE_STATE = state
    _exit_with(parent_pid)


def _exit_with(parent_pid: int) -> None:
    """Make this worker exit when the process running the pool dies, even by SIGKILL.

    Two mechanisms: a daemon thread waiting on the parent (a pidfd on Linux >= 5.3, else a 0.5 s poll), which
    needs the GIL, so it fires as soon as the running case returns to Python (each engine call is short); and, on
    Linux, PR_SET_PDEATHSIG = SIGKILL, which fires when the worker's own parent dies (under spawn, the process
    running the pool; under forkserver, the fork server, which exits once the pool's process and its workers have
    closed their ends of its pipe). Only public interfaces: no interpreter internals.
    """
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            ctypes.CDLL(None).prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG
        except Exception:
            pass
    if os.name != "posix":  # os.kill(pid, 0) would terminate the parent on Windows
        return
    try:
        handle = os.pidfd_open(parent_pid)
    except ProcessLookupError:  # already gone
        os._exit(1)
    except (AttributeError, OSError):
        handle = None

    def gone() -> bool:
        try:
            os.kill(parent_pid, 0)
        except ProcessLookupError:
            return True
        except PermissionError:
            return False
        try:
            with open(f"/proc/{parent_pid}/stat", "rb") as stat:  # a zombie is gone too
                return stat.read().rsplit(b")", 1)[1].split()[0] == b"Z"
        except (OSError, IndexError):
            return False

    def watch() -> None:
        if handle is not None:
            select.select([handle], [], [])  # readable once the process has exited
        else:
            while not gone():
                time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="crossval-exit-with-parent", daemon=True).start()


def _tracked(function, index: int, item):
    state = _CASE_STATE
    if state is not None:
        state[index] = 1
    try:
        return function(item)
    finally:
        if state is not None:
            state[index] = 2


def _terminate(workers) -> None:
    for process in workers:
        try:
            process.terminate()
        except Exception:
            pass


def _pool_round(context, function, items: Sequence, batch: list[int], width: int, state, on_done,
                finish_running: bool = True) -> list[int]:
    """One process pool over ``items[batch]``; returns the indexes lost to a worker that died (a broken pool)."""
    if state is not None:
        for i in batch:
            state[i] = 0
    before = set(multiprocessing.active_children())  # the pool's workers are the children it adds
    pool = concurrent.futures.ProcessPoolExecutor(max_workers=width, mp_context=context,
                                                  initializer=_worker_init, initargs=(os.getpid(), state))
    futures: dict = {}
    lost: list[int] = []
    delivered = set()
    stop_now = True

    def deliver(future) -> None:
        delivered.add(future)
        index = futures[future]
        try:
            value = future.result()
        except concurrent.futures.process.BrokenProcessPool:
            lost.append(index)
            return
        except Exception as exc:  # pickling or worker-side crash outside run_case's own guard
            on_done(index, None, one_line(f"{type(exc).__name__}: {exc}"))
            return
        on_done(index, value, "")

    try:
        with one_blas_thread_for_children():  # workers start as cases are submitted; see crossval.runtime
            for i in batch:
                futures[pool.submit(_tracked, function, i, items[i])] = i
        for future in concurrent.futures.as_completed(futures):
            deliver(future)
        stop_now = False
    except KeyboardInterrupt:
        for future in futures:
            future.cancel()
        running = [f for f in futures if f not in delivered and not f.cancelled()]
        if not finish_running:  # nothing would keep them: stop at once
            raise
        log(f"interrupted: finishing {len(running)} running case(s); interrupt again to stop now")
        try:
            for future in concurrent.futures.as_completed(running):
                deliver(future)
            stop_now = False
        except KeyboardInterrupt:
            log("stopping now: the running cases are abandoned (they run again next time)")
        raise
    finally:
        if stop_now:  # a second interrupt, a failed store write, a bug: do not wait for the running cases
            _terminate(set(multiprocessing.active_children()) - before)
        pool.shutdown(wait=True, cancel_futures=True)
    return lost


def local_map(function, items: Sequence, workers: int, on_done: Callable[[int, Any, str], None],
              finish_running: bool = True) -> None:
    """``function`` over ``items`` on a process pool; ``on_done(index, value, failure)`` as each one finishes.

    On Ctrl-C (or SIGTERM inside :func:`sigterm_as_interrupt`) the cases not started are cancelled, the running
    ones (one per worker) finish and are handed to ``on_done`` (so a store keeps them), then KeyboardInterrupt is
    raised; a second interrupt stops at once (the workers are terminated). ``finish_running=False`` (a caller that
    keeps nothing of an interrupted map): the first interrupt stops at once. Workers exit by themselves when this
    process dies (see :func:`_exit_with`).

    A worker dying under a case (segfault, out-of-memory kill) breaks a process pool: the cases that were
    running are then run again, each alone in a fresh pool, and a case that kills its worker alone is handed
    to ``on_done`` as a failure (:data:`CRASH_FAILURE`); the cases not started go on in parallel.
    """
    items = list(items)
    if not items:
        return
    context = _mp_context()
    try:
        state = context.RawArray("b", len(items))
    except OSError:  # no shared memory (e.g. /dev/shm full): after a crash, the lost cases run one at a time
        state = None
    finished: set[int] = set()

    def done(index, value, failure):
        finished.add(index)
        on_done(index, value, failure)

    pending = list(range(len(items)))
    suspects: set[int] = set()
    idle_breaks = 0
    while pending:
        alone = [i for i in pending if i in suspects]
        batch = (alone if state is None else alone[:1]) if alone else pending
        width = 1 if alone else max(1, min(workers, len(batch)))
        lost = _pool_round(context, function, items, batch, width, state, done, finish_running)
        if lost:
            if state is not None:
                started = [i for i in lost if state[i] == 1]
            else:  # untracked: one worker runs its batch in order, so the first lost case was running
                started = sorted(lost)[:1] if width == 1 else sorted(lost)
            if not started:  # died outside any case (killed while idle, or cannot start at all)
                idle_breaks += 1
                if idle_breaks >= 2:
                    for i in lost:
                        done(i, None, "worker processes die before running any case; see the messages above")
            elif width == 1:  # one case at a time: the one that was running killed it
                idle_breaks = 0
                done(started[0], None, CRASH_FAILURE)
            else:
                idle_breaks = 0
                suspects.update(started)
        pending = [i for i in pending if i not in finished]


def parallel_map(function, items, workers: int, progress: str | None = None) -> list:
    """``[function(item) for item in items]`` on ``workers`` processes (in order; 1: in this process).

    The pool of :func:`local_map`: one BLAS thread per worker, workers that exit when this process dies, SIGTERM
    handled like Ctrl-C. A failed item raises RuntimeError with its reason. Nothing of an interrupted map is
    returned, so an interrupt stops the running items at once (``finish_running=False``). ``progress``: the label of
    a progress bar over the items (:class:`crossval.exec.progress.Progress`: on a terminal only).
    """
    from .progress import Progress

    items = list(items)
    with Progress(len(items), 0, progress is not None, progress or "", "task") as bar:
        if workers <= 1 or len(items) <= 1:
            out = []
            for item in items:
                out.append(function(item))
                bar.update()
            return out
        out = [None] * len(items)
        failures: dict[int, str] = {}

        def done(index, value, failure):
            if failure:
                failures[index] = failure
            out[index] = value
            bar.update()

        local_map(function, items, min(workers, len(items)), done, finish_running=False)
    if failures:
        index = min(failures)
        raise RuntimeError(f"worker failed on item {index}: {failures[index]}")
    return out
