"""The progress bar of long commands (crossval.exec.progress): on a terminal it counts every item once, with its
rate and ETA; on a pipe or a file it writes nothing (stdout and logs stay clean)."""

from __future__ import annotations

import io
import sys

from crossval.exec.pool import parallel_map
from crossval.exec.progress import Progress


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_on_a_terminal_every_item_is_counted(monkeypatch):
    screen = _Terminal()
    monkeypatch.setattr(sys, "stderr", screen)
    assert parallel_map(abs, [-1, -2, 3], 1, progress="all: drops") == [1, 2, 3]
    text = screen.getvalue()
    assert "all: drops" in text and "3/3" in text


def test_on_a_pipe_nothing_is_written(monkeypatch):
    pipe = io.StringIO()  # isatty() is False
    monkeypatch.setattr(sys, "stderr", pipe)
    with Progress(5, label="sweep") as bar:
        for _ in range(5):
            bar.update()
    assert bar.count == 5 and pipe.getvalue() == ""
    assert parallel_map(abs, [-1, 2], 1, progress="all: drops") == [1, 2] and pipe.getvalue() == ""


def test_scales_counts_each_run_on_a_terminal_and_is_silent_with_no_progress(monkeypatch):
    from crossval.studies.scales import scale_study, select_cases

    from conftest import cli

    screen = _Terminal()
    monkeypatch.setattr(sys, "stderr", screen)
    scale_study(["fem"], select_cases("length x0.01"), progress=True)
    assert "scales" in screen.getvalue() and "1/1" in screen.getvalue()
    proc = cli("scales", "--engines", "fem", "--cases", "length x0.01", "--no-progress")
    assert proc.returncode == 0 and "1/1" not in proc.stderr


def test_run_counts_its_runs_on_a_terminal(monkeypatch):
    """A reference's run and its two refinement runs: 3 on the bar; on a pipe nothing but the answer."""
    import contextlib

    from crossval.cli import main

    screen, out = _Terminal(), io.StringIO()
    with contextlib.redirect_stderr(screen), contextlib.redirect_stdout(out):
        assert main(["run", "hao_chen_2015", "--engine", "fem"]) == 0
    assert "run fem" in screen.getvalue() and "3/3" in screen.getvalue()
    assert "3/3" not in out.getvalue()
