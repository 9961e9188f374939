"""A dask.distributed cluster as an executor: reached within a bounded time or refused in one line, tasks mapped
on it as on the local pool.

A dask cluster unpickles and runs whatever tasks it is sent: connect only to a scheduler you trust, on a network
you trust (dask's TLS/``security`` options are the place for anything else).
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import os
import threading
from typing import Sequence

from ..errors import CrossvalError, one_line
from ..runtime import one_blas_thread_for_children

#: seconds to reach a dask scheduler before ``--scheduler`` is reported unreachable
DASK_CONNECT_TIMEOUT_S = 10
#: the whole handshake with a scheduler (connect, dask's hello, the client's start) is given up after
#: DASK_CONNECT_TIMEOUT_S plus this margin, whatever the other end does (accepts and never answers, speaks HTTP)
DASK_HANDSHAKE_MARGIN_S = 2


def dask_worker_config() -> dict:
    """dask settings for the local clusters crossval starts: no statistical profiler (it samples each task's stack
    every 10 ms: ~5 % of a batched task) and no ``MALLOC_TRIM_THRESHOLD_`` from the nanny (set, it turns off glibc's
    adaptive mmap threshold, so each large temporary of the batched fem is an mmap: measured +47 % CPU, 5000 cases
    on 2 workers). Workers of a cluster of your own: ``MALLOC_MMAP_THRESHOLD_=33554432`` does about as well."""
    import dask

    environ = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}) or {})
    environ.pop("MALLOC_TRIM_THRESHOLD_", None)
    return {"distributed.worker.profile.enabled": False, "distributed.nanny.pre-spawn-environ": environ}


def connect(workers: int | None, scheduler):
    """(client, close) for ``scheduler``: an address, reached within :data:`DASK_CONNECT_TIMEOUT_S` or refused
    (CrossvalError); a connected Client (not closed here); None: a local cluster of ``workers`` processes."""
    try:
        from dask.distributed import Client
    except ImportError:
        raise CrossvalError('the dask executor needs dask.distributed: pip install "dask[distributed]"') from None
    if isinstance(scheduler, Client):
        return scheduler, lambda: None
    if scheduler is None:  # one task per process at a time (the drops hold the GIL), one BLAS thread each
        import dask

        with one_blas_thread_for_children(), dask.config.set(dask_worker_config()):
            client = Client(n_workers=workers or os.cpu_count(), threads_per_worker=1, processes=True,
                            dashboard_address=None)
        cluster = getattr(client, "cluster", None)

        def close() -> None:
            client.close()
            if cluster is not None:
                cluster.close()
        return client, close
    if not isinstance(scheduler, str) or not scheduler.strip():
        raise CrossvalError(f"--scheduler: expected an address such as tcp://host:8786, got {scheduler!r}")
    _probe_scheduler(scheduler)  # an address nobody answers fails at once, not after dask's connect timeout
    client = _connect_bounded(Client, scheduler)
    return client, client.close


def _scheduler_failure(exc: BaseException | None) -> str:
    """Why a scheduler address gave no client, in words: never dask's own text of a garbled reply (an HTTP
    server's bytes read as a frame length give 'Unable to allocate 3.07 EiB')."""
    if exc is None or isinstance(exc, (TimeoutError, concurrent.futures.TimeoutError)):
        return f"no answer within {DASK_CONNECT_TIMEOUT_S} s"
    if isinstance(exc, (MemoryError, OverflowError, ValueError, TypeError, KeyError, UnicodeError, EOFError)) \
            or type(exc).__module__.startswith(("msgpack", "pickle", "struct")):
        return "it answers, but not in dask's protocol: another service on that port?"
    if isinstance(exc, OSError) or "Comm" in type(exc).__name__:
        return "the connection closed during the handshake"
    text = one_line(f"{type(exc).__name__}: {exc}")
    return text if len(text) <= 160 else text[:157] + "..."


def _connect_bounded(Client, scheduler: str):
    """``Client(scheduler)`` within DASK_CONNECT_TIMEOUT_S + DASK_HANDSHAKE_MARGIN_S, or CrossvalError.

    dask's ``timeout`` covers reaching the address; a peer that accepts and then says nothing (or says something
    else than dask's protocol) can hold the handshake for minutes. The Client is made on a daemon thread and
    given up on when the deadline passes (a client that connects after it is closed there)."""
    outcome: dict = {}
    lock = threading.Lock()  # the connecting thread and the deadline agree on who owns a late client

    def connect() -> None:
        try:
            client = Client(scheduler, timeout=DASK_CONNECT_TIMEOUT_S)
        except BaseException as exc:  # noqa: BLE001 - reported as one line below
            with lock:
                outcome.setdefault("error", exc)
        else:
            with lock:
                late = "error" in outcome  # the deadline passed: nobody will use it
                if not late:
                    outcome["client"] = client
            if late:
                with contextlib.suppress(Exception):
                    client.close(timeout=1)

    thread = threading.Thread(target=connect, name="crossval-dask-connect", daemon=True)
    thread.start()
    thread.join(DASK_CONNECT_TIMEOUT_S + DASK_HANDSHAKE_MARGIN_S)
    with lock:
        if not outcome:
            outcome["error"] = None  # no answer in time
    if "client" in outcome:
        return outcome["client"]
    raise CrossvalError(f"--scheduler {scheduler}: no dask scheduler reached ({_scheduler_failure(outcome['error'])});"
                        " start one (dask scheduler) or fix the address")


def _probe_scheduler(address: str) -> None:
    """Refuse at once a TCP address with no port or an impossible one, or where nothing listens (dask's own
    connect retries a refused connection until its timeout)."""
    import socket
    import urllib.parse

    parts = urllib.parse.urlsplit(address if "://" in address else f"tcp://{address}")
    if parts.scheme not in ("tcp", "tls"):
        return  # another transport (inproc, ucx, ...): dask's own connect decides
    try:
        host, port = parts.hostname, parts.port
    except ValueError:
        host, port = parts.hostname, -1
    if not host or port is None or not 0 < port < 65536:
        raise CrossvalError(f"--scheduler {address}: expected host:port with a port in 1..65535, such as "
                            "tcp://host:8786")
    try:
        socket.create_connection((host, port), timeout=DASK_CONNECT_TIMEOUT_S).close()
    except OSError as exc:
        reason = "nothing listens there" if isinstance(exc, ConnectionRefusedError) else one_line(str(exc))
        raise CrossvalError(f"--scheduler {address}: no dask scheduler reached ({reason}); start one (dask "
                            "scheduler) or fix the address") from None


def dask_map(function, items: Sequence, workers: int | None, scheduler, on_done, connected=None) -> None:
    """Same as :func:`crossval.exec.pool.local_map` on a dask.distributed cluster (``scheduler``: address, Client,
    or None = local; ``connected``: the (client, close) of :func:`connect`, made by the caller).

    A dask cluster unpickles and runs whatever tasks it is sent: connect only to a scheduler you trust, on a
    network you trust (dask's TLS/``security`` options are the place for anything else).
    """
    from dask.distributed import as_completed

    client, close = connected or connect(workers, scheduler)
    try:
        futures = client.map(function, list(items), pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        try:
            for future in as_completed(futures):
                try:
                    value = future.result()
                except Exception as exc:  # a killed worker, a lost connection: this case fails, the sweep goes on
                    on_done(index[future.key], None, one_line(f"{type(exc).__name__}: {exc}"))
                else:
                    on_done(index[future.key], value, "")
        except BaseException:
            client.cancel(futures)
            raise
    finally:
        close()
