import contextlib
import functools
import io
import os
import subprocess
import sys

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


#: engines whose drops cost seconds each at the defaults (measured alone, 0.05 s windows: drake 3.5-4.5 s,
#: drake-discrete 2-2.5 s, chain-exact 6-9 s, pybullet 1.5 s, 17 s on a damped beam, dart 4-15 s at its 3e-7 s step):
#: in the default run on the scenarios that between them use each of their paths (the cubic law, beam damping, a
#: prescribed pulse, unilateral contact);
#: every scenario with ``-m slow`` (marked ``every_scenario`` too: CI's runs under other BLAS kernels leave them
#: out, their paths are the four scenarios' and ``all --check`` reruns every one of their drops)
SLOW_ENGINES = {"drake", "drake-discrete", "chain-exact", "pybullet", "dart"}
SLOW_ENGINE_DEFAULT_SCENARIOS = {"hao_chen_2015", "damped_drop", "shock_half_sine", "unilateral_baseline"}


def matrix_case(scenario_name: str, engine_name: str):
    """One (scenario, engine) case of the matrix, marked slow when it is one of :data:`LONG_DROPS` or a
    :data:`SLOW_ENGINES` drop outside :data:`SLOW_ENGINE_DEFAULT_SCENARIOS` (that one ``every_scenario`` too)."""
    marks = []
    if engine_name in SLOW_ENGINES and scenario_name not in SLOW_ENGINE_DEFAULT_SCENARIOS:
        marks = [pytest.mark.slow, pytest.mark.every_scenario]
    elif (scenario_name, None) in LONG_DROPS or (scenario_name, engine_name) in LONG_DROPS:
        marks = [pytest.mark.slow]
    return pytest.param(scenario_name, engine_name, marks=marks)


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


def check_runs_without(module: str, engine: str, package: str) -> None:
    """In a child process where ``module`` cannot be imported (the import machinery's own ``None`` entry):
    ``engine`` says it is not installed and how to install ``package``, its run fails saying so, and fem runs."""
    code = (f"import sys; sys.modules[{module!r}] = None\n"
            "from crossval import engines, scenario\n"
            f"print(*engines.get({engine!r}).availability(), sep=': ')\n"
            f"print(engines.run_safely({engine!r}, scenario.load('hao_chen_2015')).error)\n"
            "print(engines.get('fem').run(scenario.load('hao_chen_2015')).peak('root_stress').value > 0)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    availability, error, fem_ran = out.stdout.splitlines()
    assert availability.startswith(f"False: {package} is not installed")
    assert availability.endswith(f"pip install {package}")
    assert "not available" in error and f"pip install {package}" in error
    assert fem_ran == "True"


# every run of the tests is computed afresh (a test checks what the code computes, under whichever BLAS kernel):
# the result cache stays off unless a test turns it on for itself (tests/test_result_cache.py)
os.environ["CROSSVAL_RESULT_CACHE"] = "off"
