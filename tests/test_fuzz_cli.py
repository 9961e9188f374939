"""Property-based tests of the command line and the scenario loader (hypothesis).

Generated command lines (``list``, ``run``, ``modes``, ``compare``, ``sweep``, ``srs``, ``dbc``; random ``--set`` keys from
:func:`crossval.scenario.known_keys` and garbage, ``--opt`` settings of every engine and garbage, flags, numbers:
0, negatives, huge, NaN, inf, 400-digit integers) run through :func:`crossval.cli.main` in this process. The
promise: no exception escapes, the code is 0, 1 or 2, no traceback is printed, and an exit-2 error is one line
(the last on stderr). Every run is kept cheap (``--max-steps``, ``--max-memory``, cheap fem settings first, one
sweep worker) and bounded in time (SIGALRM): a command line that costs more is a failure too.

The scenario loader gets generated TOML-like tables: only :class:`~crossval.errors.ScenarioError` may escape
(never KeyError, TypeError, OverflowError ...), and what loads survives a round trip through ``to_dict``.
"""

import contextlib
import io
import math
import os
import signal
import tempfile
import threading
from pathlib import Path

import pytest

pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, event, example, given, settings, strategies as st  # noqa: E402

from crossval import cli, engines, scenario  # noqa: E402
from crossval.engines import base  # noqa: E402
from crossval.errors import ScenarioError  # noqa: E402

from conftest import SLOW_ENGINES  # noqa: E402

#: one generated command line may take this long (in-process runs of a cheap drop take ~0.1 s)
EXAMPLE_BUDGET_S = 25
#: every command line starts with these: a run of more steps / memory is refused (exit 2) instead of computed
CHEAP = ["--max-steps", "3e4", "--max-memory", "0.5"]
#: CROSSVAL_FUZZ_EXAMPLES=1000 for a longer search (the loader tests get 5 times as many)
EXAMPLES = int(os.environ.get("CROSSVAL_FUZZ_EXAMPLES", "60"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, database=None, print_blob=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

NUMBERS = ["0", "-0.0", "-1", "1", "2", "3", "4", "0.5", "1e-300", "1e300", "1e400", "-1e308", "nan", "NaN", "inf",
           "-inf", "1" + "0" * 400, "1" + "0" * 5000, "4e-5", "1e-3", "100000000000000000000", "0x10", "1_000", "+5"]
GARBAGE = ["", " ", "abc", "true", "false", "[1, 2]", "{a = 1}", '"quoted"', "'x'", "=", "==", "1,2", "1:2:3", "a.b",
           "\u00e9\u00e8\u4e2d", "auto", "bilateral", "unilateral", "two-way", "one-way", "modal", "euler",
           "2024-01-01"]
VALUES = st.one_of(st.sampled_from(NUMBERS + GARBAGE), st.floats().map(repr), st.integers(-10**6, 10**6).map(str),
                   st.text(max_size=6))
SCENARIO_KEYS = scenario.known_keys() + ["foo", "beam", "beam.", ".x", "beam.length.x", "engines", "engines.fem",
                                         "engines.fem.dt", "engines.nope.x", "tolerances", "tolerances.x.y", "name"]
#: the engines a generated line may run: all but those whose one drop costs seconds (conftest.SLOW_ENGINES: with
#: compare's reference runs or run's uncertainty a line of them takes 20-60 s, past the budget of a line); what the
#: command line does with an engine name is the same for every engine, and their own refusals are tested in their
#: files. Their setting names stay among the keys drawn (refused by the engines that do not have them).
ENGINE_NAMES = [n for n in engines.names() if n not in SLOW_ENGINES] + ["nope", "", "FEM", "fem,fem"]
SETTING_KEYS = sorted({k for n in engines.names() for k in getattr(engines.get(n), "SETTINGS", {})}) + ["bogus", ""]
SCENARIOS = ["hao_chen_2015"] * 12 + ["tip_mass_30g", "unilateral_baseline", "damped_drop", "shock_half_sine",
                                     "shock_half_sine", "nope", "../etc/passwd",
                                     "/nonexistent.toml", "", "{tmp}/garbage.toml", "{tmp}"]


def _plausible(default) -> list[str]:
    """Values near a valid one (so that some generated runs get past validation and really run)."""
    if isinstance(default, bool):
        return ["true", "false"]
    if isinstance(default, (int, float)):
        return [repr(type(default)(default * f)) for f in (0.5, 1, 1.5, 2)] + [repr(default)]
    if isinstance(default, str):
        return [f'"{default}"', default]
    return []


def _defaults() -> dict[str, list[str]]:
    base = scenario.to_dict(scenario.load("hao_chen_2015"))
    out = {}
    for key in scenario.known_keys():
        section, _, name = key.partition(".")
        value = base.get(section, {}).get(name) if name else base.get(section)
        out[key] = _plausible(value)
    for name in engines.names():
        for key, setting in getattr(engines.get(name), "SETTINGS", {}).items():
            out.setdefault(key, [])
            out[key] += _plausible(setting.default) + [f'"{c}"' for c in setting.choices]
    return out


PLAUSIBLE = _defaults()


def _value_for(key: str):
    near = PLAUSIBLE.get(key.rpartition(".")[2] if key not in PLAUSIBLE else key) or ["1"]
    return st.one_of(st.sampled_from(near), st.sampled_from(near), st.sampled_from(near), VALUES)


def _pair(keys):
    return st.sampled_from(keys).flatmap(lambda k: _value_for(k).map(lambda v: f"{k}={v}"))


PATHS = st.sampled_from(["{tmp}/out.csv", "{tmp}/new/deep/out.csv", "{tmp}", "/proc/x.csv", "/etc/passwd/x",
                         "", "{tmp}/garbage.toml"])


FLAGS = ["--json", "--no-uncertainty", "--help", "--bogus", "--settings", "--quick", "--no-progress", "-x", "--"]
BAD_GLOBAL = st.tuples(st.sampled_from(["--max-steps", "--max-memory", "--models"]),
                       st.sampled_from(["0", "-1", "nan", "inf", "abc", "", "1e-300", "/nonexistent", "{tmp}"]))


def _valid_base(draw, command: str) -> list[str]:
    """A command line that runs (cheaply): the mutations below then break it in one to three places."""
    scn = "hao_chen_2015" if draw(st.integers(0, 4)) else draw(st.sampled_from(SCENARIOS))
    if command == "list":
        return ["list"] + draw(st.sampled_from([[], ["--settings"]]))
    if command == "run":
        engine = draw(st.sampled_from(["fem", "fem", "fem", "ifdm", "mujoco", "exudyn"]))
        cheap = ["--opt", "n_elements=4", "--opt", "dt=4e-5"] if engine == "fem" else []
        return ["run", scn, "--engine", engine, *cheap] + draw(st.sampled_from([["--no-uncertainty"]] * 3 + [[]]))
    if command == "modes":
        return ["modes", scn, "--count", draw(st.sampled_from(["1", "3", "5"]))]
    if command == "compare":
        return ["compare", scn, "--engines", draw(st.sampled_from(["fem", "ifdm", "fem,ifdm"]))]
    if command == "srs":
        return ["srs", scn, "--engine", "fem", "--opt", "n_elements=4", "--opt", "dt=4e-5"]
    if command == "dbc":
        return ["dbc", scn, "--engines", "fem", "--count", "2", "--opt", "fem.n_elements=4"]
    store = draw(st.sampled_from([[], ["--store", "{tmp}/s.jsonl"]]))
    return ["sweep", scn, "--grid", draw(st.sampled_from(["drop.height=0.5,1.0", "drop.height=0.3:1.5:2",
                                                          "cushion.contact=bilateral,unilateral"])),
            "--opt", "n_elements=4", "--opt", "dt=4e-5", "--workers", "1", "--no-progress", *store]


def _mutation(draw, command: str) -> list[str]:
    kinds = {"list": ["flag", "global"], "run": ["set", "set", "opt", "opt", "flag", "path", "engine"],
             "modes": ["set", "opt", "flag", "engine", "count", "count"], "compare": ["set", "opt", "opt", "engine"],
             "sweep": ["set", "opt", "grid", "grid", "path", "engine", "workers", "executor", "flag"],
             "srs": ["set", "opt", "cfc", "cfc", "flag"], "dbc": ["set", "count", "durations", "engine", "flag"]}[command]
    kind = draw(st.sampled_from(kinds + ["set", "flag", "global"] if command != "list" else kinds))
    if kind == "set":
        return ["--set", draw(_pair(SCENARIO_KEYS))]
    if kind == "opt":
        keys = [f"{e}.{k}" for e in ("fem", "ifdm", "nope") for k in SETTING_KEYS] + ["fem", ".dt", "fem."] \
            if command == "compare" else SETTING_KEYS
        return ["--opt", draw(_pair(keys))]
    if kind == "flag":
        return [draw(st.sampled_from(FLAGS))]
    if kind == "global":
        return list(draw(BAD_GLOBAL))  # after the subcommand: argparse refuses it, one line
    if kind == "path":
        option = "--store" if command == "sweep" and draw(st.booleans()) else "--csv"
        return [option, draw(PATHS)]
    if kind == "cfc":
        return ["--cfc", draw(st.sampled_from(["60", "180", "600", "1000", "0", "-1", "7", "abc", "1e3", ""]))]
    if kind == "durations":
        return ["--durations", draw(st.sampled_from(["0.001,0.003", "0.001", "0,1", "-1,2", "x", "1e-300,1e-299",
                                                     "0.001,nan", "", "1e9,2e9", "0.002,0.004,0.008"]))]
    if kind == "engine":
        if command == "dbc":  # a valid boundary on another engine is a costly run, not bad input (~8 drops each)
            return ["--engines", draw(st.sampled_from(["fem", "nope", "fem,nope", ",", "fem,,fem", "mujoco-"]))]
        return ["--engines" if command == "compare" else "--engine",
                draw(st.sampled_from(ENGINE_NAMES + ["fem,nope", ",", "fem,,ifdm"]))]
    if kind == "count":
        return ["--count", draw(st.sampled_from(["0", "-1", "1", "30", "1000000", "1e3", "abc", "nan", ""]))]
    if kind == "grid":
        key = draw(st.sampled_from(["drop.height"] * 3 + SCENARIO_KEYS))
        spec = draw(st.one_of(
            st.lists(_value_for(key), min_size=1, max_size=3).map(",".join),
            st.tuples(st.sampled_from(["0.3", "1", "nan", "-1", "abc", ""]), st.sampled_from(["1.5", "inf", "2"]),
                      st.sampled_from(["0", "1", "2", "-1", "x", "1000000000", "2.5"])).map(":".join),
            st.sampled_from(["nokey", "=", "=1", "drop.height=", "drop.height=1:2"])))
        return ["--grid", spec if "=" in spec or spec == "nokey" else f"{key}={spec}"]
    if kind == "workers":
        return ["--workers", draw(st.sampled_from(["0", "-2", "1", "2", "100000", "x", "1.5"]))]
    return draw(st.sampled_from([["--executor", "dask", "--scheduler", "no-port"], ["--executor", "nope"],
                                 ["--scheduler", "tcp://127.0.0.1:8786"], ["--executor", "local"]]))


@st.composite
def command_lines(draw):
    """A valid, cheap command line with 0-3 mutations: garbage keys/values, flags, paths, engines, numbers."""
    command = draw(st.sampled_from(["list", "run", "run", "modes", "compare", "sweep", "sweep", "srs", "dbc"]))
    argv = list(CHEAP)
    if draw(st.integers(0, 9)) == 0:  # a bad global option, where it takes effect
        argv += list(draw(BAD_GLOBAL))
    argv += _valid_base(draw, command)
    for _ in range(draw(st.sampled_from([0, 0, 1, 1, 1, 2, 2, 3]))):
        argv += _mutation(draw, command)
    return argv


class _TooSlow(BaseException):
    """Raised by SIGALRM inside a run: not an Exception, so no engine guard can swallow it."""


@contextlib.contextmanager
def _time_bound(seconds: float):
    if not hasattr(signal, "setitimer") or threading.current_thread() is not threading.main_thread():
        yield
        return

    def alarm(signum, frame):
        raise _TooSlow(f"a generated command line ran over {seconds} s: it must be refused or kept cheap")

    previous = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _run(argv: list[str], budget: float = EXAMPLE_BUDGET_S) -> tuple[int, str, str]:
    """``cli.main(argv)`` in this process, stdout/stderr captured; the process-wide run limits restored after."""
    out, err = io.StringIO(), io.StringIO()
    limits = dict(base.LIMITS)
    try:
        with _time_bound(budget), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = cli.main(argv)
            except SystemExit as exc:  # argparse's own exit, if main lets it through: a return code as well
                code = exc.code
    finally:
        base.LIMITS.clear()
        base.LIMITS.update(limits)
    return code, out.getvalue(), err.getvalue()


#: an "engine failed" line naming one of these is bad input that slipped past validation (a bug, not an engine's)
BUG_TYPES = ("TypeError", "KeyError", "AttributeError", "OverflowError", "IndexError", "ZeroDivisionError",
             "UnboundLocalError", "NameError", "RecursionError")


def _check(argv, code, out, err) -> None:
    shown = f"argv={argv!r}\nstdout={out[-2000:]}\nstderr={err[-2000:]}"
    assert code in (0, 1, 2), f"exit code {code!r}; {shown}"
    assert "Traceback" not in err and "Traceback" not in out, shown
    slipped = [line for line in (err + out).splitlines()
               if "fail" in line.lower() and any(t in line for t in BUG_TYPES)]
    assert not slipped, f"bad input reported as an engine failure: {slipped[0][:300]}; {shown}"
    if code == 2:
        lines = [line for line in err.splitlines() if line.strip()]
        errors = [line for line in lines if line.startswith("error:")]
        # one line per mistake (a scenario's every mistake at once), together at the end
        assert errors and lines[-len(errors):] == errors, f"exit 2 without one error line a mistake; {shown}"


@contextlib.contextmanager
def _workspace():
    with tempfile.TemporaryDirectory(prefix="crossval-fuzz-") as tmp:
        (Path(tmp) / "garbage.toml").write_text("[beam\nlength = = 3\n\x00")
        yield tmp


@FUZZ
@given(command_lines())
@example(CHEAP + ["run", "hao_chen_2015", "--set", "beam.length=1" + "0" * 400, "--no-uncertainty"])
@example(CHEAP + ["run", "hao_chen_2015", "--opt", "dt=1" + "0" * 400, "--no-uncertainty"])
@example(CHEAP + ["run", "hao_chen_2015", "--set", "drop.height=1" + "0" * 5000, "--no-uncertainty"])
@example(CHEAP + ["sweep", "hao_chen_2015", "--grid", "drop.height=0.3:1.5:0", "--workers", "1"])
@example(CHEAP + ["sweep", "hao_chen_2015", "--grid", "foo.bar=1,2", "--workers", "1"])
@example(CHEAP + ["modes", "hao_chen_2015", "--count", "1000000"])
@example(CHEAP + ["run", "{tmp}/garbage.toml"])
@example(CHEAP + ["run", "hao_chen_2015", "--csv", "/proc/x.csv", "--no-uncertainty"])
def test_generated_command_lines_never_escape(argv):
    with _workspace() as tmp:
        argv = [a.replace("{tmp}", tmp) for a in argv]
        code, out, err = _run(argv)
        command = next((a for a in argv if a in ("list", "run", "modes", "compare", "sweep", "srs", "dbc")), "usage")
        event(f"{command} exit {code}")
        if code == 2 and os.environ.get("CROSSVAL_FUZZ_SHOW"):
            event(err.strip().splitlines()[-1][:60] if err.strip() else "no message")
        _check(argv, code, out, err)


#: the long search of the slow suite (``python -m pytest -m slow tests/test_fuzz_cli.py``; ~0.13 s a line, about
#: 20 min on two cores), each line within twice the budget: it runs for long, beside whatever else the machine runs
LONG_SEARCH = 10_000


@pytest.mark.slow
@settings(max_examples=LONG_SEARCH, deadline=None, database=None, print_blob=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(command_lines())
def test_ten_thousand_generated_command_lines_never_escape(argv):
    with _workspace() as tmp:
        argv = [a.replace("{tmp}", tmp) for a in argv]
        _check(argv, *_run(argv, 2 * EXAMPLE_BUDGET_S))


# ------------------------------------------------------------------------------------------ scenario loader

BASE = scenario.to_dict(scenario.load("hao_chen_2015"))
SECTIONS = [k for k, v in BASE.items() if isinstance(v, dict)]
DELETE = object()
TOML_SCALARS = st.one_of(st.booleans(), st.integers(-2**70, 2**70), st.sampled_from([10**400, -10**400, 0, -1]),
                         st.floats(), st.text(max_size=8), st.dates(), st.datetimes(), st.times())
TOML_VALUES = st.recursive(TOML_SCALARS, lambda inner: st.lists(inner, max_size=3)
                           | st.dictionaries(st.text(max_size=6), inner, max_size=3), max_leaves=6)
PATHS_IN_TABLE = st.sampled_from(scenario.known_keys() + SECTIONS + ["engines.fem.dt", "engines.fem", "tolerances",
                                                                     "tolerances.fem.root_stress", "foo", "beam.foo"])


def _edit(data: dict, dotted: str, value) -> dict:
    node = data
    parts = dotted.split(".")
    for part in parts[:-1]:
        child = node.get(part)
        if not isinstance(child, dict):
            child = node[part] = {}
        node = child
    if value is DELETE:
        node.pop(parts[-1], None)
    else:
        node[parts[-1]] = value
    return data


@settings(max_examples=5 * EXAMPLES, deadline=None, database=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(PATHS_IN_TABLE, st.one_of(TOML_VALUES, st.just(DELETE))), max_size=5),
       st.one_of(st.none(), TOML_VALUES))
@example([("beam.length", 10**400)], None)
@example([("beam", 3)], None)
@example([("engines", {"fem": 3})], None)
def test_the_loader_raises_only_scenario_errors(edits, replace_whole):
    data = scenario._thaw(BASE)
    for dotted, value in edits:
        data = _edit(data, dotted, value)
    if replace_whole is not None:
        data = replace_whole
    try:
        loaded = scenario.from_dict(data)
    except ScenarioError as exc:  # (a key holding a newline is quoted as is: the CLI makes every error one line)
        assert str(exc)
        return
    again = scenario.from_dict(scenario.to_dict(loaded), name=loaded.name)
    assert scenario.to_dict(again) == scenario.to_dict(loaded) or _has_nan(scenario.to_dict(loaded))


def _has_nan(value) -> bool:
    if isinstance(value, dict):
        return any(_has_nan(v) for v in value.values())
    if isinstance(value, (list, tuple)):
        return any(_has_nan(v) for v in value)
    return isinstance(value, float) and math.isnan(value)


@settings(max_examples=5 * EXAMPLES, deadline=None, database=None)
@given(st.dictionaries(st.sampled_from(SCENARIO_KEYS), VALUES, max_size=4))
@example({"cushion.curve": "\x00"})
@example({"cushion.curve": "/etc"})
@example({"drop.height": "1" + "0" * 5000})
def test_overrides_from_the_command_line_raise_only_scenario_errors(pairs):
    overrides = dict(scenario.parse_override(f"{k}={v}") for k, v in pairs.items())
    try:
        scenario.load("hao_chen_2015", overrides)
    except ScenarioError as exc:
        assert str(exc)
