import contextlib
import functools
import io
import subprocess

import pytest

from crossval import engines, scenario


@pytest.fixture(scope="session")
def baseline():
    """The paper's baseline scenario."""
    return scenario.load("hao_chen_2015")



#: the engine x scenario matrix (verdict and baseline checks share its drops through :func:`default_run`): one
#: pytest-xdist worker takes all of it, so no drop runs twice
MATRIX = pytest.mark.xdist_group("engine-matrix")

#: drops of the matrix that cost most of its time (physical_drop: a 0.6 s window, two impacts; mujoco-flex's damped
#: step is 23 times below its undamped one): with ``-m slow``, and every time in CI (``.ci/run``: the engine and
#: baseline files under two other BLAS kernels)
LONG_DROPS = {("physical_drop", None), ("damped_drop", "mujoco-flex")}


def matrix_case(scenario_name: str, engine_name: str):
    """One (scenario, engine) case of the matrix, marked slow when it is one of :data:`LONG_DROPS`."""
    long = (scenario_name, None) in LONG_DROPS or (scenario_name, engine_name) in LONG_DROPS
    return pytest.param(scenario_name, engine_name, marks=[pytest.mark.slow] if long else [])


@functools.lru_cache(maxsize=None)
def default_run(engine_name: str, scenario_name: str):
    """One engine's run of one shipped scenario at its defaults, shared by every test that needs it (the
    against-the-reference checks and the stored-baseline checks run the same drops)."""
    return engines.get(engine_name).run(scenario.load(scenario_name))


def cli(*args: str) -> subprocess.CompletedProcess:
    """``python -m crossval ARGS`` in this process (``crossval.cli.main``), its exit code and both streams as a
    subprocess would give them; an exception main lets escape fails the test, as a traceback would."""
    from crossval.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(list(args))
    return subprocess.CompletedProcess(["crossval", *args], code, out.getvalue(), err.getvalue())
