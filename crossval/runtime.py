"""Process-wide runtime settings and the logger: BLAS threads, messages on stderr."""

from __future__ import annotations

import contextlib
import os
import sys

#: the BLAS/OpenMP thread-count variables numpy's BLAS reads when it loads. The drops' matrices are small, so
#: threaded BLAS only adds synchronisation (measured on 2 cores: fem 0.059 -> 0.038 s, ifdm 0.118 -> 0.077 s per
#: drop with one thread; a sweep's workers fight over the cores otherwise: 200 fem drops, 15 -> 20 cases/s on 1
#: worker, scaling 1.13 -> 1.76 on 2)
BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def default_to_one_blas_thread() -> None:
    """One BLAS thread unless the user set a count; must run before numpy is imported to take effect."""
    for name in BLAS_THREAD_VARIABLES:
        os.environ.setdefault(name, "1")


@contextlib.contextmanager
def one_blas_thread_for_children():
    """Child processes started inside this block get one BLAS thread each; the parent's environment is restored."""
    saved = {name: os.environ.get(name) for name in BLAS_THREAD_VARIABLES}
    os.environ.update({name: "1" for name in BLAS_THREAD_VARIABLES})
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def log(message: str) -> None:
    """A progress or warning line on stderr (the one logger of crossval; stdout carries results only)."""
    print(message, file=sys.stderr, flush=True)
