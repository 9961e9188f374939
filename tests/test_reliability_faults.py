"""Faults the product promises to survive: bad output locations, full disks, killed sweeps, broken stores,
two sweeps on one store, an unreachable dask scheduler, closed pipes.

The promise: bad input is one line on stderr and exit 2, never a traceback; an engine failure is reported and
the rest goes on; nothing already written is lost or half-written; no process outlives the command.
Processes are checked by PID (``/proc``), not by name.
"""

import errno
import fcntl
import json
import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import crossval.exec
from crossval import cli, io
from crossval.exec import cluster, pool
from crossval.errors import CrossvalError
from crossval.studies import SweepCase, parse_grid, run_sweep, sweeps

CHEAP_FEM = {"n_elements": 4, "dt": 4e-5}
#: a sweep of 80 x ~0.15 s of fem drops on 2 workers: long enough to be interrupted, short enough to finish
N_CASES = 80
GRID = f"drop.height=0.3:1.5:{N_CASES}"
SWEEP = ["sweep", "hao_chen_2015", "--grid", GRID, "--workers", "2", "--no-progress", "--no-batch"]  # case by case

linux_only = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads processes from /proc")


# ------------------------------------------------------------------------------------------------ helpers

def _stat(pid: int):
    """(state, ppid) of a process, or None if it is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text.rsplit(")", 1)[1].split()
    return fields[0], int(fields[1])


def _descendants(pid: int) -> set[int]:
    """Every live process below ``pid`` (children, grandchildren, ...), from the ppid of each /proc entry."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            info = _stat(int(entry.name))
            if info and info[0] != "Z":
                children.setdefault(info[1], []).append(int(entry.name))
    out, todo = set(), [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            if child not in out:
                out.add(child)
                todo.append(child)
    return out


def _alive(pids) -> set[int]:
    return {p for p in pids if (_stat(p) or ("Z",))[0] != "Z"}


def _wait_for(condition, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def _lines(path: Path) -> list[str]:
    return path.read_text().splitlines() if path.exists() else []


def _start(args, tmp_path, **kwargs):
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}
    out, err = (tmp_path / "stdout").open("w"), (tmp_path / "stderr").open("w")
    return subprocess.Popen([sys.executable, "-m", "crossval", *args], stdout=out, stderr=err, cwd=tmp_path,
                            env=env, **kwargs)


def _cli(*args, cwd=None, timeout=120, **kwargs):
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}
    return subprocess.run([sys.executable, "-m", "crossval", *args], capture_output=True, text=True, cwd=cwd,
                          env=env, timeout=timeout, **kwargs)


def _one_line_error(stderr: str) -> str:
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert "Traceback" not in stderr, stderr
    assert len(lines) == 1 and lines[0].startswith("error: "), stderr
    return lines[0]


def _records(store: Path) -> list[dict]:
    return [json.loads(line) for line in _lines(store)]


def _main(argv, capsys):
    code = cli.main(argv)
    out, err = capsys.readouterr()
    return code, out, err


# ------------------------------------------------------------------------------ output locations, checked first

@pytest.mark.parametrize("make, kind, message", [
    (lambda t: "/etc/passwd/x.jsonl", "append", "is a file, not a folder"),
    (lambda t: "/proc/x.csv", "file", "cannot create a file in /proc"),
    (lambda t: "/proc/crossval-reports/sub", "folder", "cannot create a folder in /proc"),
    (lambda t: str(t), "file", "is a folder; give a file name"),
    (lambda t: str(t / "f.txt"), "folder", "is a file, not a folder"),
    (lambda t: str(t / "f.txt" / "deeper" / "x.csv"), "file", "f.txt is a file, not a folder"),
    (lambda t: "", "file", "empty path"),
    (lambda t: "a\0b", "file", "NUL"),
    (lambda t: str(t / ("x" * 300)), "file", "name too long"),
])
def test_an_unwritable_output_location_is_one_line_naming_the_option(tmp_path, make, kind, message):
    (tmp_path / "f.txt").write_text("keep me")
    with pytest.raises(CrossvalError, match="^--out") as info:
        io.check_writable(make(tmp_path), "--out", kind=kind)
    text = str(info.value)
    assert message.lower() in text.lower() and "\n" not in text
    assert (tmp_path / "f.txt").read_text() == "keep me"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.txt"]  # the check leaves nothing behind


def test_a_writable_location_passes_and_the_check_creates_nothing(tmp_path):
    for path, kind in [(tmp_path / "new" / "deep" / "x.csv", "file"), (tmp_path / "reports", "folder"),
                       (tmp_path / "store.jsonl", "append"), (tmp_path, "folder")]:
        io.check_writable(path, "--out", kind=kind)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes through permissions")
def test_a_read_only_folder_is_refused(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        with pytest.raises(CrossvalError, match="cannot create"):
            io.check_writable(folder / "x.csv", "--csv")
        with pytest.raises(CrossvalError, match="cannot create a folder"):
            io.check_writable(folder / "reports", "--reports", kind="folder")
    finally:
        folder.chmod(0o755)


@pytest.mark.parametrize("argv", [
    ["sweep", "hao_chen_2015", "--grid", "drop.height=1,2", "--store", "/etc/passwd/x.jsonl"],
    ["sweep", "hao_chen_2015", "--grid", "drop.height=1,2", "--csv", "/proc/x.csv"],
    ["sweep", "hao_chen_2015", "--grid", "drop.height=1,2", "--store", "{tmp}"],
    ["run", "hao_chen_2015", "--csv", "/proc/x.csv"],
    ["run", "hao_chen_2015", "--csv", "{tmp}"],
    ["all", "--quick", "--reports", "/proc/nonexistent-parent/x"],
    ["all", "--quick", "--reports", "/etc/passwd/reports"],
    ["converge", "hao_chen_2015", "--quick", "--reports", "/etc/passwd/reports"],
])
def test_the_cli_refuses_an_output_location_before_computing(tmp_path, capsys, monkeypatch, argv):
    """Exit 2 and one line, before any run: ``run_safely``/``run_all``/``convergence_study`` would raise."""
    from crossval import engines, pipeline
    from crossval.studies import convergence

    def computed(*args, **kwargs):
        raise AssertionError("computed before checking the output location")

    monkeypatch.setattr(engines, "run_safely", computed)
    monkeypatch.setattr(pipeline, "run_all", computed)
    monkeypatch.setattr(convergence, "convergence_study", computed)
    monkeypatch.setattr(sweeps, "run_sweep", computed)
    code, out, err = _main([a.replace("{tmp}", str(tmp_path)) for a in argv], capsys)
    assert code == 2, err
    assert _one_line_error(err).split()[1] in ("--store", "--csv", "--reports")


# ------------------------------------------------------------------------------------ failures during the run

def _no_temporaries(folder: Path) -> bool:
    return not [p for p in folder.rglob("*") if p.name.endswith(".tmp") or p.name.startswith(".crossval-probe")]


@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EDQUOT, errno.EIO, errno.EROFS])
def test_a_failed_write_keeps_the_previous_file_and_says_so(tmp_path, monkeypatch, code):
    target = tmp_path / "out.csv"
    target.write_text("previous")

    def fail(fd):
        raise OSError(code, os.strerror(code))

    monkeypatch.setattr(io.os, "fsync", fail)
    with pytest.raises(io.OutputFailure) as info:
        io.atomic_write_text(target, "new contents")
    assert "unchanged" in str(info.value) and "\n" not in str(info.value)
    assert target.read_text() == "previous" and _no_temporaries(tmp_path)
    with pytest.raises(io.OutputFailure, match="was not created"):
        io.atomic_write_text(tmp_path / "fresh.csv", "new")
    assert not (tmp_path / "fresh.csv").exists() and _no_temporaries(tmp_path)


def test_atomic_writes_keep_the_umask(tmp_path):
    old = os.umask(0o027)
    try:
        io.atomic_write_text(tmp_path / "x.txt", "x")
    finally:
        os.umask(old)
    assert (tmp_path / "x.txt").stat().st_mode & 0o777 == 0o640


def _file_size_limit(limit: int):
    def apply():  # Python ignores SIGXFSZ, so a write beyond the limit fails with EFBIG, like a full disk
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return apply


def test_run_csv_on_a_full_disk_is_one_line_exit_1_and_keeps_the_old_file(tmp_path):
    csv = tmp_path / "drop.csv"
    csv.write_text("old\n")
    proc = _cli("run", "hao_chen_2015", "--no-uncertainty", "--csv", str(csv), cwd=tmp_path,
                preexec_fn=_file_size_limit(20_000))
    assert proc.returncode == 1, proc.stderr
    line = _one_line_error(proc.stderr)
    assert "drop.csv" in line and "unchanged" in line
    assert csv.read_text() == "old\n" and _no_temporaries(tmp_path)


def test_a_store_on_a_full_disk_keeps_whole_records_and_resumes(tmp_path):
    store = tmp_path / "s.jsonl"
    grid = ["sweep", "hao_chen_2015", "--grid", "drop.height=0.3:1.5:12", "--opt", "n_elements=4",
            "--opt", "dt=4e-5", "--workers", "2", "--no-progress", "--store", str(store)]
    proc = _cli(*grid, cwd=tmp_path, preexec_fn=_file_size_limit(4_000))
    assert proc.returncode == 1, proc.stderr
    line = _one_line_error(proc.stderr)
    assert "--store" in line and "kept" in line and "resume" in line
    kept = _records(store)  # every line a whole record: the failed write was cut back
    assert 0 < len(kept) < 12 and all(sweeps.valid_record(r) for r in kept)
    again = _cli(*grid, cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    assert f"ran {12 - len(kept)}, from the store {len(kept)}," in again.stdout
    assert len({r["case_id"] for r in _records(store)}) == len(_records(store)) == 12


# --------------------------------------------------------------------------------------- killed sweeps

def _started_sweep(tmp_path, stored: int = 2, sweep=SWEEP):
    """A real sweep in a subprocess, returned once ``stored`` cases are in its store (its workers are running)."""
    store = tmp_path / "s.jsonl"
    proc = _start([*sweep, "--store", str(store)], tmp_path)
    try:
        _wait_for(lambda: len(_lines(store)) >= stored or proc.poll() is not None, 120, "the first cases")
        assert proc.poll() is None, (tmp_path / "stderr").read_text()
        family = _wait_for(lambda: (lambda d: d if len(d) >= 3 else None)(_descendants(proc.pid)), 30,
                           "workers, fork server and resource tracker")
    except BaseException:
        proc.kill()
        proc.wait()
        raise
    return proc, store, family


@linux_only
@pytest.mark.parametrize("how", [signal.SIGTERM, signal.SIGINT])
def test_a_terminated_sweep_leaves_no_process_and_keeps_its_store(tmp_path, how):
    proc, store, _ = _started_sweep(tmp_path)
    family = _descendants(proc.pid)
    proc.send_signal(how)
    assert proc.wait(timeout=60) == 130
    _wait_for(lambda: not _alive(family), 10, f"no survivor of {sorted(family)}")
    err = (tmp_path / "stderr").read_text()
    assert "Traceback" not in err and "interrupted" in err and "to resume" in err
    assert all(sweeps.valid_record(r) for r in _records(store))


@linux_only
def test_a_second_interrupt_stops_at_once(tmp_path):
    """The first SIGINT lets the running cases finish (a finished case is stored), the second terminates the
    workers: the cases running at the interrupts never reach the store. Checked on the store, not on a clock: an
    n_elements=400 case takes 5-25 s (one core, idle to loaded), far beyond the ~1.3 s from the workers' start to
    the second interrupt, so a second interrupt that waited for them would leave them stored."""
    store = tmp_path / "s.jsonl"
    proc = _start(["sweep", "hao_chen_2015", "--grid", "drop.height=0.3:1.5:8", "--opt", "n_elements=400",
                   "--workers", "2", "--no-progress", "--no-batch", "--store", str(store)], tmp_path)
    try:
        family = _wait_for(lambda: (lambda d: d if len(d) >= 4 else None)(_descendants(proc.pid)), 60, "workers")
        time.sleep(1.0)  # the workers are inside their first (slow) cases
        family = _descendants(proc.pid)
        before = len(_lines(store))
        proc.send_signal(signal.SIGINT)
        time.sleep(0.3)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=60) == 130  # the timeout keeps a hang from stalling the suite
        assert len(_lines(store)) == before, "the second interrupt waited for the running cases"
    finally:
        proc.kill()
        proc.wait()
    _wait_for(lambda: not _alive(family), 10, f"no survivor of {sorted(family)}")
    err = (tmp_path / "stderr").read_text()
    assert "stopping now" in err and "Traceback" not in err, err
    assert all(sweeps.valid_record(r) for r in _records(store))


@linux_only
def test_a_killed_sweep_leaves_no_process(tmp_path):
    proc, store, _ = _started_sweep(tmp_path)
    family = _descendants(proc.pid)  # worker processes are grandchildren (forked by the fork server)
    proc.kill()
    assert proc.wait(timeout=10) == -signal.SIGKILL
    _wait_for(lambda: not _alive(family), 10, f"no survivor of {sorted(family)}")


@linux_only
@pytest.mark.parametrize("how", [signal.SIGKILL, signal.SIGTERM])
def test_a_killed_all_leaves_no_process(tmp_path, how):
    """``all --workers 2`` spreads scenarios over processes: they go with it (needs crossval/pipeline.py's pool to
    be :func:`crossval.exec.pool.local_map`)."""
    # two short scenarios: an interrupt lets each worker's running drop finish (sweeps keep them), and fem-nl's
    # longest shipped drop (physical_drop) takes over a minute on a loaded machine, past the wait below
    proc = _start(["all", "--quick", "--workers", "2", "--engines", "fem", "--scenario", "hao_chen_2015",
                   "--scenario", "tip_mass_10g", "--reports", str(tmp_path / "r")], tmp_path)
    family: set[int] = set()
    try:
        _wait_for(lambda: len(_descendants(proc.pid)) >= 3, 60, "the scenario workers")
        time.sleep(1.0)
        family = _descendants(proc.pid)
        proc.send_signal(how)
        code = proc.wait(timeout=60)
        deadline = time.monotonic() + 10
        while _alive(family) and time.monotonic() < deadline:
            time.sleep(0.1)
        survivors = _alive(family)
    finally:
        proc.kill()
        proc.wait()
        for pid in _alive(family):  # never leave them to the next test
            os.kill(pid, signal.SIGKILL)
    assert not survivors, f"processes outlived 'all': {sorted(survivors)}"
    assert code == (130 if how == signal.SIGTERM else -how)


@linux_only
def test_an_interrupted_all_stops_the_running_drops_at_once_and_writes_nothing(tmp_path):
    """``all`` keeps nothing of an interrupted computation, so its first SIGTERM stops the running drops (fem-nl's
    longest, physical_drop, would run for a minute) instead of finishing them, and says what it left: checked on
    what it says and writes (no "finishing N running case(s)", no page), not on a clock."""
    reports = tmp_path / "r"
    proc = _start(["all", "--quick", "--workers", "2", "--engines", "fem-nl", "--scenario", "physical_drop",
                   "--scenario", "large_deflection", "--reports", str(reports)], tmp_path)
    family: set[int] = set()
    try:
        _wait_for(lambda: len(_descendants(proc.pid)) >= 3, 60, "the scenario workers")
        time.sleep(1.0)
        family = _descendants(proc.pid)
        proc.send_signal(signal.SIGTERM)
        code = proc.wait(timeout=120)  # a hang guard only
    finally:
        proc.kill()
        proc.wait()
        for pid in _alive(family):
            os.kill(pid, signal.SIGKILL)
    err = (tmp_path / "stderr").read_text()
    assert code == 130
    assert "finishing" not in err and "interrupted before anything was written" in err, err
    assert not list(reports.glob("*.md")) and not (reports / "results.json").exists()


def test_an_interrupted_sweep_resumes_from_its_store(tmp_path):
    """A real interruption: SIGINT to a running sweep, then the same command runs only the missing cases."""
    proc, store, _ = _started_sweep(tmp_path, stored=6)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=60) == 130
    first = _records(store)
    ids = [r["case_id"] for r in first]
    assert 6 <= len(first) < N_CASES and len(set(ids)) == len(ids), "the sweep finished before it was interrupted"
    assert all(sweeps.valid_record(r) for r in first)
    again = _cli(*SWEEP, "--store", str(store), cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    assert f"{N_CASES} cases of hao_chen_2015 on fem (local): ran {N_CASES - len(first)}, from the store " \
        f"{len(first)}," in again.stdout
    final = _records(store)
    expected = {SweepCase("hao_chen_2015", point, "fem").case_id for point in parse_grid([GRID])}
    assert [r["case_id"] for r in final][:len(first)] == ids  # nothing written before was touched
    assert len(final) == N_CASES and {r["case_id"] for r in final} == expected  # complete, no duplicates
    third = _cli(*SWEEP, "--store", str(store), cwd=tmp_path)
    assert f"ran 0, from the store {N_CASES}," in third.stdout and len(_records(store)) == N_CASES


def test_a_worker_dying_under_one_case_fails_that_case_only():
    """A segfault or an out-of-memory kill takes its worker down: that case fails, the others still run."""
    items = [signal.SIGCHLD, signal.SIGCHLD, signal.SIGKILL, signal.SIGCHLD, signal.SIGCHLD, signal.SIGCHLD]
    got = {}
    pool.local_map(signal.raise_signal, items, 2, lambda i, value, failure: got.setdefault(i, failure))
    assert sorted(got) == list(range(len(items)))
    assert got[2] == pool.CRASH_FAILURE and all(got[i] == "" for i in got if i != 2)


# ----------------------------------------------------------------------------------------------- stores

def _cheap_cases(n=3):
    return [SweepCase("hao_chen_2015", {"drop.height": 0.4 + 0.2 * i}, "fem", CHEAP_FEM) for i in range(n)]


@pytest.mark.parametrize("bad", [
    lambda r: {"case_id": r["case_id"]},
    lambda r: {k: v for k, v in r.items() if k != "peaks"},
    lambda r: {**r, "peaks": {"root_stress": "big"}},
    lambda r: {**r, "wall_time_s": None},
    lambda r: {**r, "case": {**r["case"], "engine": "ifdm"}},  # another case under this id
    lambda r: [r],
    lambda r: "not a record",
])
def test_incomplete_store_records_are_run_again_and_counted(tmp_path, capsys, bad):
    store = tmp_path / "s.jsonl"
    cases = _cheap_cases()
    first = run_sweep(cases, workers=1, store=store, progress=False)
    lines = _lines(store)
    lines[1] = json.dumps(bad(json.loads(lines[1])))
    store.write_text("\n".join(lines) + "\n")
    capsys.readouterr()
    again = run_sweep(cases, workers=1, store=store, progress=False)
    err = capsys.readouterr().err
    assert (again.ran, again.resumed) == (1, 2)
    assert [r["peaks"] for r in again.records] == [r["peaks"] for r in first.records]
    warning = [line for line in err.splitlines() if "unusable" in line]
    assert len(warning) == 1 and "ignored 1 unusable line" in warning[0]
    assert set(sweeps.load_store(store)) == {c.case_id for c in cases}


def test_the_cli_resumes_over_a_record_with_only_a_case_id(tmp_path, capsys):
    store = tmp_path / "s.jsonl"
    argv = ["sweep", "hao_chen_2015", "--grid", "drop.height=0.5,1.0", "--opt", "n_elements=4", "--opt", "dt=4e-5",
            "--workers", "1", "--no-progress", "--store", str(store)]
    assert _main(argv, capsys)[0] == 0
    lines = _lines(store)
    store.write_text(json.dumps({"case_id": json.loads(lines[0])["case_id"]}) + "\n" + lines[1] + "\n")
    code, out, err = _main(argv, capsys)
    assert code == 0 and "ran 1, from the store 1," in out and "Traceback" not in err
    assert "1 case(s) of this sweep run again" in err


def test_a_file_that_is_not_a_store_is_refused_untouched(tmp_path, capsys):
    store = tmp_path / "results.csv"
    store.write_text("a,b\n1,2\n")
    code, out, err = _main(["sweep", "hao_chen_2015", "--grid", "drop.height=1,2", "--store", str(store)], capsys)
    assert code == 2 and "not a sweep store" in _one_line_error(err)
    assert store.read_text() == "a,b\n1,2\n"


def test_recorded_failures_run_again_only_on_request(tmp_path):
    store = tmp_path / "s.jsonl"
    cases = _cheap_cases(2) + [SweepCase("hao_chen_2015", {"drop.height": 0.5}, "fem", {"n_elements": 5000})]
    first = run_sweep(cases, workers=2, store=store, progress=False)
    assert len(first.failed) == 1 and "n_elements" in first.failed[0]["error"]
    again = run_sweep(cases, workers=2, store=store, progress=False)
    assert (again.ran, again.resumed) == (0, 3)
    retried = run_sweep(cases, workers=1, store=store, progress=False, retry_failed=True)
    assert (retried.ran, retried.resumed) == (1, 2)
    assert len(sweeps.load_store(store)) == 3


def test_a_torn_last_line_is_repaired_and_counted(tmp_path, capsys):
    store = tmp_path / "s.jsonl"
    cases = _cheap_cases(2)
    run_sweep(cases[:1], workers=1, store=store, progress=False)
    with store.open("a") as handle:
        handle.write('{"case": {"engine"')
    again = run_sweep(cases, workers=1, store=store, progress=False)
    assert (again.ran, again.resumed) == (1, 1)
    assert "ignored 1 unusable line" in capsys.readouterr().err
    assert set(sweeps.load_store(store)) == {c.case_id for c in cases}


def test_a_locked_store_is_refused_at_once(tmp_path, capsys, monkeypatch):
    """Refused without waiting for the holder, checked on the calls rather than on a clock: every lock asked for
    is non-blocking (LOCK_NB: a blocking flock would wait until the holder lets go) and nothing sleeps (no retry
    loop); and no case runs."""
    store = tmp_path / "s.jsonl"
    store.write_text("")
    monkeypatch.setattr(crossval.exec, "local_map", lambda *a, **k: pytest.fail("ran although the store is locked"))
    with store.open("a") as holder:
        fcntl.flock(holder, fcntl.LOCK_EX | fcntl.LOCK_NB)
        real_flock, asked, slept = fcntl.flock, [], []

        def flock(fd, operation):
            asked.append(operation)
            return real_flock(fd, operation)

        monkeypatch.setattr(fcntl, "flock", flock)
        monkeypatch.setattr(time, "sleep", slept.append)
        code, out, err = _main(["sweep", "hao_chen_2015", "--grid", "drop.height=1,2", "--no-progress",
                                "--store", str(store)], capsys)
    monkeypatch.undo()
    assert code == 2
    assert "another sweep is running on this store" in _one_line_error(err)
    locks = [op for op in asked if op & (fcntl.LOCK_EX | fcntl.LOCK_SH)]
    assert locks and all(op & fcntl.LOCK_NB for op in locks), asked
    assert slept == []


@linux_only
def test_two_sweeps_on_one_store_the_second_is_refused(tmp_path):
    long_sweep = ["sweep", "hao_chen_2015", "--grid", "drop.height=0.3:1.5:1000", "--workers", "2", "--no-progress",
                  "--no-batch"]
    proc, store, _ = _started_sweep(tmp_path, sweep=long_sweep)
    try:
        # refused while the first still runs (1000 cases: minutes): a second that waited for the lock would get it
        # only once the first had finished, so the first still running is the check, not a clock (the timeout
        # only keeps a hang from stalling the suite)
        second = _cli(*long_sweep, "--store", str(store), cwd=tmp_path)
        assert second.returncode == 2, (second.returncode, second.stderr[-2000:])
        assert "another sweep" in _one_line_error(second.stderr)
        assert proc.poll() is None, "the first sweep stopped"
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=60)
    ids = [r["case_id"] for r in _records(store)]
    assert len(ids) == len(set(ids))


# ---------------------------------------------------------------------------------------- sweep input

@pytest.mark.parametrize("extra", [
    ["--grid", "foo.bar=1,2"],
    ["--grid", "drop.height=1,2", "--opt", "bogus=1"],
    ["--grid", "drop.height=1,2", "--opt", "n_elements=abc"],
    ["--grid", "drop.height=1,2", "--opt", "dt=1"],
    ["--grid", "drop.height=1,2", "--engine", "nope"],
    ["--grid", "drop.height=0.3:1.5:0"],
    ["--grid", "drop.height=0.3:1.5:-2"],
    ["--grid", "drop.height=0.3:1.5:1e9"],
    ["--grid", "drop.height=nan:1:3"],
    ["--grid", "drop.height=-1,1"],
    ["--grid", "drop.height=1,,2"],
    ["--grid", "drop.height=1,2", "--grid", "drop.height=3"],
    ["--grid", "drop.height=1:2:100000", "--grid", "cushion.e=1e7:1e8:100"],
    ["--grid", "drop.height=1,2", "--set", "beam.nope=1"],
    ["--grid", "drop.height=1,2", "--scheduler", "tcp://127.0.0.1:8786"],
    ["--grid", "drop.height=1,2", "--workers", "0"],
    ["--grid", "drop.height=1,2", "--workers", "-3"],
    ["--grid", "drop.height=1,2", "--workers", "100000"],
    ["--grid", "drop.height=1,2", "--executor", "dask", "--scheduler", "garbage"],
    ["--grid", "drop.height=1,2", "--executor", "dask", "--scheduler", "tcp://127.0.0.1:1", "--workers", "2"],
    ["--grid", "="],
])
def test_bad_sweep_input_is_exit_2_before_any_worker_starts(capsys, monkeypatch, extra):
    monkeypatch.setattr(crossval.exec, "local_map", lambda *a, **k: pytest.fail("workers started"))
    code, out, err = _main(["sweep", "hao_chen_2015", "--no-progress", *extra], capsys)
    assert code == 2, err
    _one_line_error(err)


def test_an_unreachable_dask_scheduler_is_exit_2_at_once(capsys, monkeypatch):
    """Nothing listens on port 1: refused at once by the probe's refused connection (its reason, "nothing listens
    there"), not after dask's connect timeout (whose reason is "no answer within"); an impossible port before any
    connection; dask's Client never made. Checked on the path taken, not on a clock."""
    dask_distributed = pytest.importorskip("dask.distributed")
    made = []

    class Client:  # what sweeps imports from dask.distributed: records an attempt to connect
        def __init__(self, *args, **kwargs):
            made.append(args)
            raise OSError("not to be connected in this test")

    monkeypatch.setattr(dask_distributed, "Client", Client)
    for address, expected in [("tcp://127.0.0.1:1", "nothing listens there"), ("localhost:99999", "port in 1..65535")]:
        code, out, err = _main([*SWEEP[:4], "--executor", "dask", "--scheduler", address], capsys)
        assert code == 2, err
        line = _one_line_error(err)
        assert f"--scheduler {address}" in line and expected in line and "no answer within" not in line, line
    assert made == []


# ---------------------------------------------------------------------------------------------- pipes

@pytest.mark.parametrize("args", [["list"], ["list", "--settings"], ["run", "hao_chen_2015", "--no-uncertainty"]])
def test_output_into_a_closed_pipe_ends_quietly(args):
    """``crossval ... | head``: the reader is gone before the output; no traceback, no 'Exception ignored'."""
    proc = subprocess.Popen([sys.executable, "-m", "crossval", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    proc.stdout.close()  # the reader went away at once
    err = proc.stderr.read().decode()
    proc.wait(timeout=60)
    assert "Traceback" not in err and "Exception ignored" not in err and "BrokenPipe" not in err, err
    assert proc.returncode in (0, 1)
