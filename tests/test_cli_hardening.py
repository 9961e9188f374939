"""Issue 24: closed and full output streams, stores and outputs that are no files, absurd reliability inputs,
zero exceedances, dask addresses that are no schedulers, SIGHUP.

Each refusal is one line on stderr naming the option and the fix, exit 2, before anything is computed; a failed
write of results is one line and exit 1; never a traceback, never a hang.
"""

import math
import os
import signal
import socket
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from crossval import io
from crossval.exec import cluster
from crossval.studies import reliability as rel, sweeps

from conftest import cli

linux_only = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="Linux: /proc, /dev/full, bash")
GRID = ["--grid", "drop.height=1,2"]


def _one_line(err: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert "Traceback" not in err
    return lines[0]


def _shell(command: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", "-c", command], capture_output=True, text=True, timeout=timeout,
                          cwd=Path(__file__).resolve().parents[1])


PY = f"{sys.executable} -m crossval"


# ---------------------------------------------------------------------------------------------- 1. streams

@linux_only
def test_a_closed_stdout_is_refused_before_anything_runs():
    proc = _shell(f"{PY} list >&-")
    assert proc.returncode == 2, proc.stderr
    assert "stdout is closed" in _one_line(proc.stderr)


@linux_only
def test_stdout_on_dev_full_is_refused_before_the_run(tmp_path):
    """Before the run, shown by what the run would leave, not by a clock: it would write its --csv file and warn
    of the 0.5 kg tip mass's large deflection on stderr (tests/test_cli.py) before printing anything."""
    csv = tmp_path / "drop.csv"
    proc = _shell(f"{PY} run hao_chen_2015 --engine fem --set beam.tip_mass=0.5 --csv {csv} > /dev/full")
    assert proc.returncode == 2, proc.stderr
    assert "/dev/full" in _one_line(proc.stderr)
    assert not csv.exists()


@linux_only
def test_a_write_of_results_that_fails_midway_is_one_line_exit_1(tmp_path):
    """stdout a file under ``ulimit -f 1`` (1 KiB): the write fails with EFBIG after the listing began."""
    out = tmp_path / "out.txt"
    proc = _shell(f"ulimit -f 1; {PY} list --settings > {out}")
    assert proc.returncode == 1, proc.stderr
    line = _one_line(proc.stderr)
    assert "cannot write the output to stdout" in line and "Exception ignored" not in proc.stderr


@linux_only
def test_a_closed_stderr_keeps_the_results_on_stdout_alone():
    proc = _shell(f"{PY} list 2>&-")
    assert proc.returncode == 0
    assert "engines:" in proc.stdout and "error" not in proc.stdout


# ---------------------------------------------------------------------------------------------- 2. stores, outputs

def _not_computed(monkeypatch):
    def computed(*args, **kwargs):
        raise AssertionError("computed before the output location was checked")

    monkeypatch.setattr(sweeps, "run_sweep", computed)
    monkeypatch.setattr(rel, "reliability", computed)


def _fifo(tmp_path):
    path = tmp_path / "fifo"
    os.mkfifo(path)
    return str(path)


def _read_only(tmp_path):
    path = tmp_path / "ro.jsonl"
    path.write_text("")
    path.chmod(0o444)
    return str(path)


BAD_FILES = {
    "fifo": (_fifo, "FIFO"),
    "dev-full": (lambda t: "/dev/full", "character device"),
    "dev-zero": (lambda t: "/dev/zero", "character device"),
    "folder": (lambda t: str(t), "is a folder"),
    "read-only": (_read_only, "read-only"),
    "proc": (lambda t: "/proc/self/status", "pseudo-file system"),
}


@linux_only
@pytest.mark.parametrize("command", ["sweep", "reliability"])
@pytest.mark.parametrize("bad", sorted(BAD_FILES))
def test_a_store_that_is_no_regular_writable_file_is_refused_first(tmp_path, monkeypatch, command, bad):
    _not_computed(monkeypatch)
    make, expected = BAD_FILES[bad]
    path = make(tmp_path)
    extra = GRID if command == "sweep" else ["--uncertain", str(_inputs(tmp_path)), "--samples", "10"]
    proc = cli(command, "hao_chen_2015", *extra, "--no-progress", "--store", path)
    assert proc.returncode == 2, proc.stderr
    line = _one_line(proc.stderr)
    assert line.startswith(f"error: --store {path}") and expected.lower() in line.lower(), line


@pytest.mark.parametrize("bad", ["folder", "read-only", "dev-full"])
def test_a_reliability_json_output_is_checked_before_computing(tmp_path, monkeypatch, bad):
    _not_computed(monkeypatch)
    make, expected = BAD_FILES[bad]
    path = make(tmp_path)
    proc = cli("reliability", "hao_chen_2015", "--uncertain", str(_inputs(tmp_path)), "--samples", "10",
               "--no-progress", "--json-file", path)
    assert proc.returncode == 2, proc.stderr
    assert expected.lower() in _one_line(proc.stderr).lower()


@pytest.mark.parametrize("command", ["sweep", "reliability"])
def test_a_store_past_the_file_size_limit_is_refused_first(tmp_path, monkeypatch, command):
    _not_computed(monkeypatch)
    monkeypatch.setattr(io, "_file_size_limit", lambda: 1000)  # as under ulimit -f: room for no record
    store = tmp_path / "s.jsonl"
    extra = GRID if command == "sweep" else ["--uncertain", str(_inputs(tmp_path)), "--samples", "10"]
    proc = cli(command, "hao_chen_2015", *extra, "--no-progress", "--store", str(store))
    assert proc.returncode == 2, proc.stderr
    assert "ulimit -f" in _one_line(proc.stderr)
    assert not store.exists()


def test_check_writable_refuses_a_fifo_without_blocking(tmp_path):
    path = _fifo(tmp_path)
    for kind in ("file", "append"):
        with pytest.raises(io.CrossvalError, match="FIFO"):
            io.check_writable(path, "--out", kind=kind)


def test_a_fifo_given_to_the_stores_directly_is_refused_not_read(tmp_path):
    path = _fifo(tmp_path)
    with pytest.raises(io.CrossvalError, match="not a regular file"):
        sweeps._Store(path)
    with pytest.raises(io.CrossvalError, match="not a regular file"):
        rel._SampleStore(path, "study")


# ---------------------------------------------------------------------------------------------- 2. reliability input

def _inputs(tmp_path, scale="0.01", key="drop.height", loc="0.3") -> Path:
    path = tmp_path / "inputs.toml"
    path.write_text(f'[uncertain]\n"{key}" = {{ dist = "norm", loc = {loc}, scale = {scale} }}\n')
    return path


@pytest.mark.parametrize("args, expected", [
    (["--seed", "-1"], "--seed -1: must be an integer >= 0"),
    (["--samples", "1000000000"], "beyond the limit of 10,000,000 samples"),
    (["--samples", "0"], "--samples 0: must be an integer >= 1"),
])
def test_absurd_reliability_counts_and_seeds_are_one_line(tmp_path, monkeypatch, args, expected):
    _not_computed(monkeypatch)
    proc = cli("reliability", "hao_chen_2015", "--uncertain", str(_inputs(tmp_path)), "--no-progress", *args)
    assert proc.returncode == 2, proc.stderr
    assert expected in _one_line(proc.stderr)


def test_a_distribution_narrower_than_double_precision_is_refused(tmp_path, monkeypatch):
    _not_computed(monkeypatch)
    proc = cli("reliability", "hao_chen_2015", "--uncertain", str(_inputs(tmp_path, scale="1e-300")),
               "--samples", "10", "--no-progress")
    assert proc.returncode == 2, proc.stderr
    line = _one_line(proc.stderr)
    assert "uncertain.drop.height" in line and "one value" in line and "--set drop.height=" in line


def test_the_library_refuses_a_negative_seed_too(baseline):
    with pytest.raises(io.CrossvalError, match="seed"):
        rel.reliability(baseline, {"drop.height": {"dist": "norm", "loc": 0.3, "scale": 0.01}}, 10, seed=-1)


# ---------------------------------------------------------------------------------------------- 3. zero exceedances

def test_no_sample_over_gives_the_exact_clopper_pearson_bound_not_zero():
    n = 50
    est = rel._mc_estimate(np.zeros(n, bool))
    lo, hi = est["ci95"]
    assert lo == 0 and est["ci95_method"] == "Clopper-Pearson"
    assert hi == pytest.approx(float(stats.beta.ppf(0.975, 1, n))) and hi == pytest.approx(1 - 0.025 ** (1 / n))
    assert 3 / n < hi < 4 / n  # about the rule of three's 3 / n (that one is one-sided)
    assert rel._mc_estimate(np.array([True] * 5 + [False] * 45))["ci95_method"] == "Wilson"


def test_importance_sampling_with_no_hit_has_no_interval_rather_than_zero():
    est = rel._is_estimate(np.zeros(100))
    assert est["ci95"][0] == 0 and math.isnan(est["ci95"][1]) and est["ci95_method"] == "undefined"


def test_spearman_of_a_constant_is_undefined_and_says_why():
    x = np.column_stack([np.ones(10), np.arange(10.0)])
    out = rel._spearman(x, np.arange(10.0), ["a", "b"])
    assert out["a"]["undefined"] == "constant input" and "undefined" not in out["b"]
    assert rel._spearman(x, np.ones(10), ["a", "b"])["b"]["undefined"] == "constant output"


def test_a_zero_exceedance_run_prints_a_real_interval_and_no_nan(tmp_path):
    """The allowable stress uncertain: the peak stress is one number, none of 20 samples exceeds it."""
    inputs = _inputs(tmp_path, key="beam.allowable_stress", loc="1.5e8", scale="1e6")
    proc = cli("reliability", "hao_chen_2015", "--uncertain", str(inputs), "--samples", "20",
               "--method", "monte-carlo", "--no-progress", "--opt", "n_elements=4")
    assert proc.returncode == 0, proc.stderr
    assert "nan" not in proc.stdout.lower(), proc.stdout
    assert "CI 0 .. 0," not in proc.stdout and "Clopper-Pearson" in proc.stdout, proc.stdout
    assert "Spearman undefined (constant output)" in proc.stdout, proc.stdout


# ---------------------------------------------------------------------------------------------- 4. dask addresses

class _FakeServer:
    """A TCP server on localhost that accepts and either never answers or answers as an HTTP server."""

    def __init__(self, mode: str):
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.mode, self.conns, self.stop = mode, [], False
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        self.sock.settimeout(0.2)
        while not self.stop:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                continue
            self.conns.append(conn)
            if self.mode == "http":
                try:
                    conn.settimeout(2)
                    conn.recv(65536)
                except OSError:
                    pass
                try:
                    conn.sendall(b"HTTP/1.1 200 OK\r\nContent-Length: 2\r\n\r\nok")
                except OSError:
                    pass

    def close(self):
        self.stop = True
        self.thread.join(5)
        for conn in self.conns:
            conn.close()
        self.sock.close()


@pytest.mark.parametrize("mode", ["silent", "http"])
def test_an_address_that_is_no_dask_scheduler_is_exit_2_within_seconds(mode):
    pytest.importorskip("distributed")
    server = _FakeServer(mode)
    try:
        address = f"tcp://127.0.0.1:{server.port}"
        # the timeout only keeps a hang from stalling the suite (10 x the bound); the bound itself is checked on
        # its arguments by the next test, not on a clock
        proc = subprocess.run([sys.executable, "-m", "crossval", "sweep", "hao_chen_2015", *GRID, "--executor",
                               "dask", "--scheduler", address, "--no-progress"], capture_output=True, text=True,
                              timeout=120)
    finally:
        server.close()
    assert proc.returncode == 2, proc.stderr
    line = _one_line(proc.stderr)
    assert f"--scheduler {address}: no dask scheduler reached" in line
    assert "EiB" not in line and "MemoryError" not in line and "allocate" not in line


def test_the_dask_handshake_is_given_up_at_its_bound(monkeypatch):
    """A Client that never returns (a peer that accepts and says nothing) is waited for DASK_CONNECT_TIMEOUT_S +
    DASK_HANDSHAKE_MARGIN_S, dask itself is given DASK_CONNECT_TIMEOUT_S, and the refusal says no answer came:
    checked on the join's and the Client's arguments (the join returns at once here), not on a clock."""
    entered, release, asked, joins = threading.Event(), threading.Event(), {}, []

    class Client:
        def __init__(self, address, timeout=None):
            asked.update(address=address, timeout=timeout)
            entered.set()
            release.wait(60)  # never answers while the deadline is decided
            raise OSError("closed")

    class Thread(threading.Thread):
        def join(self, timeout=None):
            joins.append(timeout)
            entered.wait(60)  # the connection is under way: the deadline passes now

    monkeypatch.setattr(cluster.threading, "Thread", Thread)
    try:
        refusal = rf"no dask scheduler reached \(no answer within {cluster.DASK_CONNECT_TIMEOUT_S} s\)"
        with pytest.raises(io.CrossvalError, match=refusal):
            cluster._connect_bounded(Client, "tcp://127.0.0.1:8786")
    finally:
        release.set()
    assert joins == [cluster.DASK_CONNECT_TIMEOUT_S + cluster.DASK_HANDSHAKE_MARGIN_S]
    assert asked == {"address": "tcp://127.0.0.1:8786", "timeout": cluster.DASK_CONNECT_TIMEOUT_S}


# ---------------------------------------------------------------------------------------------- 5. SIGHUP

@linux_only
def test_sighup_to_a_sweep_is_handled_like_sigterm(tmp_path):
    store = tmp_path / "s.jsonl"
    err = open(tmp_path / "stderr", "w")
    proc = subprocess.Popen([sys.executable, "-m", "crossval", "sweep", "hao_chen_2015", "--grid",
                             "drop.height=0.3:1.5:40", "--opt", "n_elements=200", "--workers", "1", "--no-batch",
                             "--no-progress", "--store", str(store)], stdout=subprocess.DEVNULL, stderr=err)
    try:
        deadline = time.monotonic() + 90
        while not (store.exists() and store.stat().st_size) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.1)
        assert proc.poll() is None, (tmp_path / "stderr").read_text()
        proc.send_signal(signal.SIGHUP)
        code = proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        err.close()
    text = (tmp_path / "stderr").read_text()
    assert code == 130, text
    assert "interrupted" in text and "Traceback" not in text
    assert all(sweeps.valid_record(__import__("json").loads(line)) for line in store.read_text().splitlines())
