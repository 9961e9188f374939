"""The command line's one contract (crossval.cli, crossval.output): every option documented, the global options
before or after the command, ``--version``, one JSON header on every command's ``--json``, strict JSON (no NaN),
and one exit-code rule (2 bad input, 1 an engine that cannot run)."""

from __future__ import annotations

import argparse
import json

import pytest

from crossval import __version__, engines, output
from crossval.cli import build_parser
from crossval.result import CHANNELS

from conftest import cli

CHEAP = ("--opt", "n_elements=4", "--opt", "dt=4e-5")


@pytest.fixture(scope="module")
def uncertain(tmp_path_factory):
    path = tmp_path_factory.mktemp("inputs") / "unc.toml"
    path.write_text('[uncertain]\n"drop.height" = { dist = "norm", loc = 1.2, scale = 0.1 }\n')
    return str(path)


def _commands():
    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return parser, action.choices


def test_every_option_of_every_command_says_what_it_does():
    parser, commands = _commands()
    missing = [f"{name} {a.option_strings or a.dest}" for name, p in {"": parser, **commands}.items()
               for a in p._actions if not isinstance(a, (argparse._HelpAction, argparse._SubParsersAction))
               and not (a.help and a.help.strip())]
    assert missing == []


def test_defaults_are_shown_in_the_help():
    proc = cli("sweep", "--help")
    assert proc.returncode == 0
    assert "(default: fem)" in proc.stdout and "(default: local)" in proc.stdout


def test_version():
    proc = cli("--version")
    assert proc.returncode == 0 and proc.stdout.strip() == f"crossval {__version__}"


def test_global_options_before_or_after_the_command(tmp_path):
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "my_drop.toml").write_text('extends = "hao_chen_2015"\ndescription = "a user\'s own drop"\n')
    for argv in (["--models", str(folder), "list"], ["list", "--models", str(folder)]):
        proc = cli(*argv)
        assert proc.returncode == 0, proc.stderr
        assert "my_drop" in proc.stdout and "a user's own drop" in proc.stdout
    # a limit given after the command applies too: a run of more steps than it is refused, one line, exit 2
    proc = cli("run", "hao_chen_2015", "--max-steps", "10")
    assert proc.returncode == 2 and "max-steps" in proc.stderr.replace("_", "-"), proc.stderr


def _strict(text: str) -> dict:
    def refuse(constant):
        raise AssertionError(f"not strict JSON: {constant}")
    return json.loads(text, parse_constant=refuse)


def _header(document: dict, command: str) -> None:
    assert document["schema"] == output.SCHEMA and document["command"] == command
    assert document["crossval"]["crossval"] == __version__ and "commit" in document["crossval"]
    assert document["units"] == {name: unit for name, (unit, _) in CHANNELS.items()}


@pytest.mark.parametrize("command, argv", [
    ("list", ["list"]),
    ("run", ["run", "hao_chen_2015", *CHEAP, "--no-uncertainty"]),
    ("modes", ["modes", "hao_chen_2015", "--count", "2"]),
    ("compare", ["compare", "hao_chen_2015", "--engines", "ifdm"]),
    ("srs", ["srs", "hao_chen_2015", *CHEAP, "--low", "100", "--high", "200"]),
    ("dbc", ["dbc", "shock_half_sine", "--durations", "0.001,0.002", "--opt", "fem.n_elements=4"]),
    ("scales", ["scales", "--engines", "fem", "--cases", "paper"]),
    ("reliability", ["reliability", "hao_chen_2015", "--samples", "8", "--no-progress", *CHEAP, "--uncertain", None]),
    ("sweep", ["sweep", "hao_chen_2015", "--grid", "drop.height=1,2", *CHEAP, "--workers", "1", "--no-progress"]),
    ("converge", ["converge", "hao_chen_2015", "--engine", "fem", "--quick"]),
    ("baseline", ["baseline", "check", "hao_chen_2015", "--engines", "fem"]),
    ("check", ["check", "tabulated_cushion"]),
])
def test_every_command_json_has_the_same_header_and_is_strict(command, argv, uncertain):
    proc = cli(*[uncertain if a is None else a for a in argv], "--json")
    assert proc.returncode in (0, 1), proc.stderr  # 1: a failed verdict is still a document
    document = _strict(proc.stdout)  # stdout holds the document alone
    _header(document, command)


def test_sweep_json_peaks_are_shaped_as_run_json_peaks():
    sweep = _strict(cli("sweep", "hao_chen_2015", "--grid", "drop.height=1.2", *CHEAP, "--workers", "1",
                        "--no-progress", "--json").stdout)
    run = _strict(cli("run", "hao_chen_2015", "--set", "drop.height=1.2", *CHEAP, "--no-uncertainty",
                      "--json").stdout)
    case, = sweep["cases"]
    for channel in ("root_stress", "tip_rel_disp", "tip_rel_acc"):
        assert set(case["peaks"][channel]) == set(run["peaks"][channel]) == {"value", "abs", "time"}
        assert case["peaks"][channel]["value"] == pytest.approx(run["peaks"][channel]["value"], rel=1e-12)


def test_reliability_json_file_holds_the_same_document(tmp_path, uncertain):
    path = tmp_path / "p.json"
    argv = ["reliability", "hao_chen_2015", "--samples", "8", "--no-progress", *CHEAP, "--uncertain", uncertain]
    printed = _strict(cli(*argv, "--json").stdout)
    proc = cli(*argv, "--json-file", str(path))
    assert proc.returncode == 0, proc.stderr
    written = _strict(path.read_text())
    _header(written, "reliability")
    assert written["probability"] == printed["probability"] and written["samples"] == 8


def test_nan_is_null():
    document = _strict(output.dumps("run", {"x": float("nan"), "y": [1.0, float("inf")]}))
    assert document["x"] is None and document["y"] == [1.0, None]


@pytest.mark.parametrize("argv", [
    ["dbc", "shock_half_sine", "--engines", "fem", "--durations", "0.001,0.002"],
    ["converge", "hao_chen_2015", "--engine", "fem", "--quick"],
    ["sweep", "hao_chen_2015", "--grid", "drop.height=1,2", "--no-progress"],
])
def test_an_unavailable_engine_exits_1_on_every_command(monkeypatch, argv):
    monkeypatch.setattr(type(engines.get("fem")), "availability", lambda self: (False, "not installed here"))
    proc = cli(*argv)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "not available" in proc.stderr and "not installed here" in proc.stderr
