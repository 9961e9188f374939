"""Issue 24, concurrency: a second ``all`` on one reports folder, and a second ``reliability`` on one store, are
refused at once (one line, exit 2) instead of interleaving with the first; a killed holder leaves no stale lock."""

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from conftest import cli
from crossval.errors import CrossvalError
from crossval.io import LOCK_NAME, FolderLock
from crossval.pipeline import reports_lock
from crossval.studies import reliability as rel

pytest.importorskip("fcntl")

ROOT = Path(__file__).resolve().parents[1]
ALL = ("all", "--quick", "--scenario", "hao_chen_2015", "--engines", "fem")


def _one_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err
    return lines[0]


def _not_computed(monkeypatch):
    """Fail the test if a drop runs: a refused run is refused before computing."""
    from crossval import engines

    def refuse(*args, **kwargs):
        raise AssertionError("computed despite the lock")

    monkeypatch.setattr(engines, "run_safely", refuse)
    monkeypatch.setattr("crossval.pipeline.parallel_map", refuse)


@pytest.fixture
def holder(tmp_path):
    """A separate process holding the reports lock of a folder through ``reports_lock`` (until killed)."""
    procs = []

    def start(folder: Path) -> subprocess.Popen:
        code = textwrap.dedent(f"""
            import sys
            from crossval.pipeline import reports_lock
            lock = reports_lock({str(folder)!r}).acquire()
            print("locked", flush=True)
            sys.stdin.read()
        """)
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")])))
        proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                text=True, env=env, cwd=tmp_path)
        procs.append(proc)
        assert proc.stdout.readline().strip() == "locked"
        return proc

    yield start
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
        proc.wait(timeout=30)


def test_a_second_all_on_one_folder_is_refused_and_a_killed_holder_leaves_no_stale_lock(tmp_path, monkeypatch,
                                                                                       holder):
    folder = tmp_path / "reports"
    first = holder(folder)
    _not_computed(monkeypatch)
    proc = cli(*ALL, "--reports", str(folder))
    assert proc.returncode == 2, proc.stderr
    assert _one_line(proc.stderr) == (f"error: --reports {folder}: another crossval all is writing there "
                                      f"(pid {first.pid}); wait for it or choose another folder")
    assert sorted(p.name for p in folder.iterdir()) == [LOCK_NAME]  # nothing written
    first.send_signal(signal.SIGKILL)  # a killed run: the kernel drops its lock
    first.wait(timeout=30)
    with reports_lock(folder) as lock:
        assert lock.fd is not None
        assert (folder / LOCK_NAME).read_text().strip() == str(os.getpid())
        with pytest.raises(CrossvalError, match=f"pid {os.getpid()}"):  # held, even against this process
            reports_lock(folder).acquire()
    assert lock.fd is None
    reports_lock(folder).acquire().release()  # released on exit


def test_all_check_takes_no_lock(tmp_path, monkeypatch):
    """``--check`` only reads: it runs while an ``all`` holds the folder (here it stops at the missing
    results.json, before computing) and never creates the lock file."""
    folder = tmp_path / "reports"
    folder.mkdir()
    _not_computed(monkeypatch)
    with reports_lock(folder):
        proc = cli(*ALL, "--check", "--reports", str(folder))
    assert proc.returncode == 2
    assert "results.json" in _one_line(proc.stderr) and "another crossval all" not in proc.stderr
    plain = tmp_path / "untouched"
    plain.mkdir()
    cli(*ALL, "--check", "--reports", str(plain))
    assert list(plain.iterdir()) == []


def test_the_lock_is_not_inherited_by_child_processes(tmp_path):
    lock = FolderLock(tmp_path, "--reports", "busy {pid}").acquire()
    try:
        assert not os.get_inheritable(lock.fd)
    finally:
        lock.release()


def test_an_odd_lock_file_is_one_line(tmp_path):
    (tmp_path / LOCK_NAME).mkdir()
    with pytest.raises(CrossvalError, match=r"^--reports .*: cannot open its lock file"):
        FolderLock(tmp_path, "--reports", "busy {pid}").acquire()


# ---------------------------------------------------------------------------------------------- reliability

def _inputs(tmp_path) -> Path:
    path = tmp_path / "inputs.toml"
    path.write_text('[uncertain]\n"drop.height" = { dist = "norm", loc = 0.3, scale = 0.01 }\n')
    return path


def _reliability(tmp_path, store):
    return cli("reliability", "hao_chen_2015", "--uncertain", str(_inputs(tmp_path)), "--samples", "10",
               "--method", "monte-carlo", "--no-progress", "--opt", "n_elements=4", "--store", str(store))


def test_a_second_reliability_run_on_one_store_is_refused_then_proceeds(tmp_path, monkeypatch):
    store = tmp_path / "samples.jsonl"
    held = rel._SampleStore(store, "another study")  # the first run's store, through the same code path
    try:
        with monkeypatch.context() as patched:
            patched.setattr(rel, "check_samples", lambda *a, **k: pytest.fail("computed despite the lock"))
            proc = _reliability(tmp_path, store)
        assert proc.returncode == 2, proc.stderr
        line = _one_line(proc.stderr)
        assert line.startswith(f"error: --store {store}: another reliability run is using this store"), line
        assert store.read_bytes() == b""  # nothing appended
    finally:
        held.close()
    proc = _reliability(tmp_path, store)  # the holder has finished: the run proceeds
    assert proc.returncode == 0, proc.stderr
    records = [json.loads(line) for line in store.read_text().splitlines()]
    assert len(records) == len({r["id"] for r in records}) == 10
    again = _reliability(tmp_path, store)  # its lock went with it; a rerun resumes and adds nothing
    assert again.returncode == 0, again.stderr
    assert len(store.read_text().splitlines()) == 10


def test_the_store_lock_goes_with_close_and_keeps_torn_lines_apart(tmp_path):
    store = tmp_path / "samples.jsonl"
    store.write_text('{"study": "s", "id": "a", "peak": 1.0, "error": ""}\n{"study": "s", "id"')
    first = rel._SampleStore(store, "s")
    assert set(first.done) == {"a"}
    with pytest.raises(CrossvalError, match="another reliability run"):
        rel._SampleStore(store, "s")
    first.close()
    second = rel._SampleStore(store, "s")
    second.close()
    assert store.read_text().endswith('"id"\n')
