"""Stored regression baselines (OpenFAST r-test style): every shipped scenario on every engine at its defaults.

Layout: ``tests/baselines/<engine>/<scenario>.npz`` holds the five channels on a common time base of
:data:`SAMPLES` points (linear interpolation of the engine's own samples; float64, compressed), and
``<scenario>.json`` beside it the peaks (taken from the full-resolution history), the settings and the package
versions. Why npz + JSON: the arrays stay exact and small (~20 kB per run, a few MB in all), and the JSON header
is what a reviewer reads in a diff: which peaks, settings or versions moved.

Check (OpenFAST's ``pass_fail`` rule, ``|new - old| <= atol + rtol |old|``): a channel passes where ``|new - old|``
is within its baseline tolerance's band along the stored history, ``metrics.Tolerance.pointwise(old)`` (the one
band formula, stated there; ``rtol`` is the Tolerance's ``rel``, ``atol`` its ``abs_frac`` times the range), at
every stored time. ``rel`` and ``abs_frac`` (equal) per engine and channel come from the measured
machine-to-machine noise floor in ``tests/baselines/noise.json`` (:func:`measure_noise`: every pair under other
OpenBLAS kernels, two BLAS threads and numpy without AVX2, as other machines run it), times :data:`NOISE_MARGIN`,
never below :data:`MIN_RTOL` (a few float64 roundings of a quantity built from ~1e4 steps). The check must stay
sharp: a stored channel scaled by 1.0001 (0.01 %) fails it, which ``(2 abs_frac + rel) < 1e-4`` guarantees (the
range is at most twice the largest value; tests/test_baselines.py checks it per engine).

Nothing stored is trusted: an npz is loaded without pickles and must hold a strictly increasing ``time`` and
known channels, finite, one value per time; the header must be the object :func:`write` writes; every noise
floor a finite number in ``[0, MAX_NOISE)``. Anything else raises :class:`BaselineFileError` (one line: the
file, what is wrong, the command that regenerates it; exit 2 from the CLI). A check cannot pass on nothing: a
channel the engine provides that is not stored (a baseline of ``time`` alone), a stored one it no longer
provides, or a stored window other than the run's fails it.
"""

from __future__ import annotations

import json
import math
import os
import shlex
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from . import engines, scenario as scenario_mod
from .errors import CrossvalError
from .io import atomic_write_bytes, atomic_write_text
from .metrics import Tolerance, channel_range
from .result import CHANNELS, TimeHistory, jsonable

#: samples per stored history: a 0.05 s window at 2e-4 s resolves the beam's first mode (~5 ms) with 25 points a
#: period and mode 2 (0.5 ms) with 2.5; the check compares the same interpolation of both histories, so what the
#: grid cannot resolve still has to agree
SAMPLES = 250
#: tolerance = this times the measured machine-to-machine noise floor
NOISE_MARGIN = 10.0
#: the smallest change of a stored channel the check must catch (relative to its largest value)
SHARPNESS = 1e-4
#: smallest rel / abs_frac: 1e-9 is ~1e7 float64 roundings, what summation order alone can move a long recursion
MIN_RTOL = 1e-9
BASELINE_DIR = Path(__file__).resolve().parent.parent / "tests" / "baselines"
#: the largest noise floor (a fraction of the channel's range) noise.json may hold. How it is used sets it: the
#: tolerance is NOISE_MARGIN x the floor for both rel and abs_frac, and the check stays sharp only while
#: ``2 abs_frac + rel < SHARPNESS`` (module docstring), i.e. while the floor is below SHARPNESS / (3 NOISE_MARGIN)
#: ~ 3.3e-6. A larger figure is not a machine-to-machine noise floor but a band the check would pass a 0.01 %
#: change of the channel in (at 1e-2, the 1 % accuracy requirement of the verdicts, it would pass anything the
#: verdicts can see; at 1e300 everything), so it is refused as a broken file, not used. (The measured floors
#: are <= ~1e-6: summation order, not physics.)
MAX_NOISE = SHARPNESS / (3.0 * NOISE_MARGIN)


class BaselineFileError(CrossvalError):
    """A stored baseline file (npz, JSON header or noise.json) is unreadable or malformed: refused in one line
    naming the file, what is wrong and how to regenerate it (the CLI exits 2)."""

    def __init__(self, path, problem: str, fix: str):
        super().__init__(path, problem, fix)  # all three in args: it pickles across process pools
        self.path, self.problem, self.fix = Path(path), problem, fix

    def __str__(self) -> str:
        return f"{self.path}: {self.problem}; {self.fix}"


def baseline_dir() -> Path:
    """Where the stored baselines are: ``CROSSVAL_BASELINES`` if set, else ``tests/baselines`` of the checkout this
    crossval runs from, else (an installed crossval: the baselines are test data, not installed) ``tests/baselines``
    of the checkout in the working directory; :func:`require_baseline_dir` refuses when none exists."""
    if os.environ.get("CROSSVAL_BASELINES"):
        return Path(os.environ["CROSSVAL_BASELINES"])
    here = Path.cwd() / "tests" / "baselines"
    return here if not BASELINE_DIR.is_dir() and here.is_dir() else BASELINE_DIR


def require_baseline_dir() -> Path:
    """:func:`baseline_dir`, or a one-line CrossvalError where there is none (an installed crossval run outside
    its checkout): never a check that finds nothing to compare, nor an update that writes into site-packages."""
    folder = baseline_dir()
    if not folder.is_dir():
        raise CrossvalError(f"no stored baselines at {folder}: they are test data in the checkout's tests/baselines; "
                            "run from the checkout, or set CROSSVAL_BASELINES to the folder")
    return folder


def _paths(folder: Path, engine: str, scenario: str) -> tuple[Path, Path]:
    base = Path(folder) / engine / f"{scenario}.npz"
    return base, base.with_suffix(".json")


def _command(folder: Path, args: str) -> str:
    """``python -m crossval ARGS``, with the CROSSVAL_BASELINES that writes into ``folder`` when it is not the
    default one."""
    prefix = "" if Path(folder).resolve() == baseline_dir().resolve() else \
        f"CROSSVAL_BASELINES={shlex.quote(str(folder))} "
    return f"{prefix}python -m crossval {args}"


def _update_fix(folder: Path, engine: str, scenario: str) -> str:
    return f"regenerate it with {_command(folder, f'baseline update {scenario} --engines {engine}')}"


def _noise_fix(folder: Path) -> str:
    return f"re-measure it with {_command(folder, 'baseline noise')}"


def _shown(value, limit: int = 40) -> str:
    text = repr(value)
    return text if len(text) <= limit else f"{text[:limit - 3]}..."


def _why(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def sample(result: TimeHistory, count: int = SAMPLES) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The stored form: ``count`` uniform times over the window and each channel interpolated there."""
    time = np.linspace(result.time[0], result.time[-1], count)
    return time, {c: np.interp(time, result.time, result[c]) for c in result.channels}


def write(result: TimeHistory, folder: Path | None = None) -> tuple[Path, Path]:
    """Store one run (atomic writes)."""
    import io

    folder = folder or baseline_dir()
    npz, header = _paths(folder, result.engine, result.scenario)
    time, channels = sample(result)
    buffer = io.BytesIO()
    np.savez_compressed(buffer, time=time, **channels)
    atomic_write_bytes(npz, buffer.getvalue())
    meta = {"engine": result.engine, "scenario": result.scenario, "samples": len(time),
            "peaks": {c: {"value": p.value, "time": p.time} for c, p in result.peaks().items()},
            "settings": jsonable(result.settings), "versions": dict(result.versions)}
    atomic_write_text(header, json.dumps(meta, indent=1, sort_keys=True) + "\n")
    return npz, header


@dataclass
class Stored:
    engine: str
    scenario: str
    time: np.ndarray
    channels: dict
    meta: dict


#: what the JSON header beside each npz holds (:func:`write`)
HEADER_KEYS = ("engine", "scenario", "samples", "peaks", "settings", "versions")


def _load_npz(path: Path, fix: str) -> dict[str, np.ndarray]:
    """Every array of a stored npz, pickles refused; anything unreadable is a :class:`BaselineFileError`."""
    try:
        data = np.load(path, allow_pickle=False)
    except ValueError as exc:  # neither npz nor npy: numpy would unpickle it, which allow_pickle=False refuses
        why = "pickled data, not loaded: allow_pickle=False" if "pickle" in str(exc) else _why(exc)
        raise BaselineFileError(path, f"not an npz archive ({why})", fix) from None
    except Exception as exc:  # empty (EOFError), truncated (BadZipFile), unreadable (OSError)
        raise BaselineFileError(path, f"not a readable npz archive ({_why(exc)})", fix) from None
    if not isinstance(data, np.lib.npyio.NpzFile):
        raise BaselineFileError(path, "a single .npy array, not an npz archive of named channels", fix)
    arrays = {}
    with data:
        for name in data.files:
            try:
                arrays[name] = data[name]
            except ValueError as exc:
                if "allow_pickle" in str(exc):
                    raise BaselineFileError(path, f"array {name!r} is an object array (pickled Python objects, "
                                                  "not loaded: allow_pickle=False)", fix) from None
                raise BaselineFileError(path, f"array {name!r} unreadable ({_why(exc)})", fix) from None
            except Exception as exc:  # a truncated or corrupted member (zlib.error, BadZipFile, EOFError)
                raise BaselineFileError(path, f"array {name!r} unreadable ({_why(exc)})", fix) from None
    return arrays


def _check_arrays(path: Path, arrays: dict[str, np.ndarray], fix: str) -> None:
    """``time`` (>= 2 finite increasing samples) and known channels, each a finite real 1-D array of its length."""
    if "time" not in arrays:
        raise BaselineFileError(path, f"no 'time' array (holds {', '.join(sorted(arrays)) or 'no arrays'})", fix)
    unknown = sorted(set(arrays) - {"time", *CHANNELS})
    if unknown:
        raise BaselineFileError(path, f"unknown array(s) {', '.join(map(repr, unknown))} (known: time, "
                                      f"{', '.join(CHANNELS)})", fix)
    for name, values in arrays.items():
        if values.dtype.kind not in "fiu":
            raise BaselineFileError(path, f"array {name!r} is of dtype {values.dtype}, not real numbers", fix)
        if values.ndim != 1:
            raise BaselineFileError(path, f"array {name!r} has shape {values.shape}, not one dimension", fix)
        if not np.all(np.isfinite(values)):
            raise BaselineFileError(path, f"array {name!r} holds {int(np.sum(~np.isfinite(values)))} non-finite "
                                          "value(s)", fix)
    time = arrays["time"]
    if len(time) < 2:
        raise BaselineFileError(path, f"'time' has {len(time)} sample(s), fewer than 2", fix)
    if not np.all(np.diff(time) > 0):
        raise BaselineFileError(path, "'time' is not strictly increasing", fix)
    for name, values in arrays.items():
        if len(values) != len(time):
            raise BaselineFileError(path, f"array {name!r} has {len(values)} samples but 'time' has {len(time)}",
                                    fix)


def _load_header(path: Path, engine: str, scenario: str, samples: int, fix: str) -> dict:
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, OSError) as exc:  # JSONDecodeError and UnicodeDecodeError are ValueErrors
        raise BaselineFileError(path, f"not a readable JSON header ({_why(exc)})", fix) from None
    if not isinstance(meta, dict):
        raise BaselineFileError(path, f"holds a JSON {type(meta).__name__}, not the header object", fix)
    absent = [k for k in HEADER_KEYS if k not in meta]
    if absent:
        raise BaselineFileError(path, f"header without {', '.join(map(repr, absent))}", fix)
    for key, expected in (("engine", engine), ("scenario", scenario)):
        if meta[key] != expected:
            raise BaselineFileError(path, f"{key!r} is {_shown(meta[key])}, not {expected!r} as its place says",
                                    fix)
    for key in ("peaks", "settings", "versions"):
        if not isinstance(meta[key], dict):
            raise BaselineFileError(path, f"{key!r} is a JSON {type(meta[key]).__name__}, not an object", fix)
    if meta["samples"] != samples:
        raise BaselineFileError(path, f"'samples' is {_shown(meta['samples'])} but its npz holds {samples}", fix)
    return meta


def read(engine: str, scenario: str, folder: Path | None = None) -> Stored | None:
    """The stored pair of ``engine`` on ``scenario`` (None: neither file is there). A half pair, an unreadable
    file or malformed content raises :class:`BaselineFileError` (one line: the file, what is wrong, the fix)."""
    folder = Path(folder) if folder else baseline_dir()
    npz, header = _paths(folder, engine, scenario)
    if not (npz.exists() or header.exists()):
        return None
    fix = _update_fix(folder, engine, scenario)
    for path, other in ((npz, header), (header, npz)):
        if not path.is_file():
            raise BaselineFileError(path, f"{'not a file' if path.exists() else 'missing'} (its pair "
                                          f"{other.name} is there)", fix)
    arrays = _load_npz(npz, fix)
    _check_arrays(npz, arrays, fix)
    time = np.asarray(arrays.pop("time"), dtype=float)
    meta = _load_header(header, engine, scenario, len(time), fix)
    return Stored(engine, scenario, time, {k: np.asarray(v, dtype=float) for k, v in arrays.items()}, meta)


# ------------------------------------------------------------------------------------------------ tolerances
def noise_path(folder: Path | None = None) -> Path:
    return (folder or baseline_dir()) / "noise.json"


def read_noise(folder: Path | None = None) -> dict[str, dict[str, float]] | None:
    """noise.json's floors, engine -> channel -> float (None: no file). Each must be a finite number in
    ``[0, MAX_NOISE)``; anything else raises :class:`BaselineFileError`."""
    folder = Path(folder) if folder else baseline_dir()
    path = noise_path(folder)
    if not path.exists():
        return None
    fix = _noise_fix(folder)
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, OSError) as exc:
        raise BaselineFileError(path, f"not readable JSON ({_why(exc)})", fix) from None
    if not isinstance(document, dict):
        raise BaselineFileError(path, f"holds a JSON {type(document).__name__}, not an object with 'noise'", fix)
    if "noise" not in document:
        raise BaselineFileError(path, "no 'noise' table", fix)
    if not isinstance(document["noise"], dict):
        raise BaselineFileError(path, f"'noise' is a JSON {type(document['noise']).__name__}, not an object", fix)
    out = {}
    for engine, channels in document["noise"].items():
        if not isinstance(channels, dict):
            raise BaselineFileError(path, f"noise of {engine!r} is a JSON {type(channels).__name__}, not an "
                                          "object of channels", fix)
        out[engine] = {}
        for channel, value in channels.items():
            where = f"noise {engine} {channel}"
            if channel not in CHANNELS:
                raise BaselineFileError(path, f"{where}: unknown channel (known: {', '.join(CHANNELS)})", fix)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise BaselineFileError(path, f"{where} is {_shown(value)}, not a number", fix)
            try:
                finite = math.isfinite(value)
            except OverflowError:  # an integer beyond float range
                finite = False
            if not finite or value < 0:
                raise BaselineFileError(path, f"{where} is {_shown(value)}, not a finite non-negative number", fix)
            if 3.0 * NOISE_MARGIN * value >= SHARPNESS:
                raise BaselineFileError(
                    path, f"{where} is {value:.3g} of the range, not below {MAX_NOISE:.2g}: its tolerance "
                          f"({NOISE_MARGIN:g} x) would let the check pass a {100 * SHARPNESS:g} % change of the "
                          "channel, so it cannot be a noise floor", fix + " (if a fresh measurement is this large, "
                          "the engine does not reproduce across machines well enough for a stored baseline)")
            out[engine][channel] = float(value)
    return out


def noise_tolerance(noise: float) -> Tolerance:
    """The baseline tolerance of a channel whose measured noise floor is ``noise`` (a fraction of its range):
    ``rel = abs_frac = NOISE_MARGIN x noise``, at least ``MIN_RTOL``."""
    value = max(MIN_RTOL, NOISE_MARGIN * noise)
    return Tolerance(value, value, f"{NOISE_MARGIN:g} x the measured noise floor {noise:.3g}, at least {MIN_RTOL:g}")


def tolerances(engine: str, folder: Path | None = None) -> dict[str, Tolerance]:
    """Per channel: :func:`noise_tolerance` of its measured noise floor (a floor of 0 where none is measured, so
    ``MIN_RTOL``; a malformed noise.json raises :class:`BaselineFileError`)."""
    measured = (read_noise(folder) or {}).get(engine, {})
    return {channel: noise_tolerance(measured.get(channel, 0.0)) for channel in CHANNELS}


# --------------------------------------------------------------------------------------------------- check
@dataclass
class ChannelDrift:
    channel: str
    passed: bool
    max_deviation: float  #: largest |new - old| [unit]
    at_time: float  #: where [s]
    allowed: float  #: the band where the deviation comes closest to (or furthest beyond) it [unit]
    relative: float  #: max |new - old| / range(old) (``metrics.channel_range``)
    tolerance: Tolerance
    new: np.ndarray = field(repr=False)
    old: np.ndarray = field(repr=False)
    time: np.ndarray = field(repr=False)
    band: np.ndarray = field(repr=False)  #: the allowed deviation at each stored time (what the report draws)


@dataclass
class Drift:
    """A fresh run against its stored baseline."""

    engine: str
    scenario: str
    channels: dict[str, ChannelDrift]
    version_changes: dict[str, tuple[str, str]]  #: package -> (stored, now)
    settings_changes: dict[str, tuple[Any, Any]]
    missing: bool = False  #: no baseline stored
    absent_channels: list = field(default_factory=list)  #: provided by the engine, not in the stored baseline
    vanished_channels: list = field(default_factory=list)  #: in the stored baseline, not provided by the engine
    window_change: tuple | None = None  #: ((stored start, end), (fresh start, end)) [s] when they differ
    fix: str = ""  #: how to regenerate the stored baseline
    broken: str = ""  #: the stored file cannot be read (BaselineFileError's one line): a failure, not a pass

    @property
    def passed(self) -> bool:
        return (not self.missing and not self.broken and bool(self.channels) and not self.absent_channels
                and not self.vanished_channels and self.window_change is None
                and all(c.passed for c in self.channels.values()))

    def lines(self) -> list[str]:
        """One line per failing channel (or a pass line), naming the largest deviation and where."""
        if self.missing:
            return [f"{self.scenario} {self.engine}: no stored baseline (run `crossval baseline update`)"]
        if self.broken:
            return [f"BROKEN {self.scenario} {self.engine}: {self.broken}"]
        versions = ", ".join(f"{k} {a} -> {b}" for k, (a, b) in self.version_changes.items())
        why = f" (changed with {versions})" if versions else ""
        settings = ", ".join(f"{k} {a!r} -> {b!r}" for k, (a, b) in self.settings_changes.items())
        why += f" (settings {settings})" if settings else ""
        out = []
        name = f"{self.scenario} {self.engine}"
        if self.absent_channels:
            out.append(f"INCOMPLETE {name}: the stored baseline has no {', '.join(self.absent_channels)}, which "
                       f"the engine provides; {self.fix}")
        if self.vanished_channels:
            out.append(f"VANISHED {name}: the fresh run no longer provides {', '.join(self.vanished_channels)} "
                       f"of the stored baseline{why}")
        if self.window_change:
            (a0, a1), (b0, b1) = self.window_change
            out.append(f"WINDOW {name}: stored over {a0:.6g} .. {a1:.6g} s, the fresh run over {b0:.6g} .. "
                       f"{b1:.6g} s{why}")
        if not self.channels and not out:
            out.append(f"EMPTY {name}: no channel compared; {self.fix}")
        for c in self.channels.values():
            if not c.passed:
                out.append(f"DRIFT {self.scenario} {self.engine} {c.channel}: max |new - old| = "
                           f"{c.max_deviation:.4g} at t = {c.at_time * 1e3:.3f} ms (allowed {c.allowed:.3g}; "
                           f"{100 * c.relative:.3g} % of the range){why}")
        if not out:
            note = f"; {versions}" if versions else ""
            out.append(f"ok {self.scenario} {self.engine}{note}")
        return out


def check(result: TimeHistory, folder: Path | None = None) -> Drift:
    """Compare a fresh run with the stored baseline of its engine and scenario, channel by channel."""
    folder = Path(folder) if folder else baseline_dir()
    stored = read(result.engine, result.scenario, folder)
    if stored is None:
        return Drift(result.engine, result.scenario, {}, {}, {}, missing=True)
    tol = tolerances(result.engine, folder)
    out = {}
    # every channel the engine provides must be stored and every stored one provided: a baseline holding only
    # ``time`` (or a channel short) would otherwise pass on nothing
    absent = [c for c in result.channels if c not in stored.channels]
    vanished = [c for c in stored.channels if not result.provides(c)]
    window = None
    fresh_window = (float(result.time[0]), float(result.time[-1]))
    stored_window = (float(stored.time[0]), float(stored.time[-1]))
    if not np.allclose(stored_window, fresh_window, rtol=0, atol=1e-6 * (fresh_window[1] - fresh_window[0])):
        window = (stored_window, fresh_window)  # a shorter stored window would compare only part of the drop
    for channel, old in stored.channels.items():
        if not result.provides(channel):
            continue
        new = np.interp(stored.time, result.time, result[channel])
        t = tol[channel]
        band = t.pointwise(old)
        deviation = np.abs(new - old)
        i = int(np.argmax(deviation - band))
        out[channel] = ChannelDrift(channel, bool(np.all(deviation <= band)), float(deviation.max()),
                                    float(stored.time[int(np.argmax(deviation))]), float(band[i]),
                                    float(deviation.max() / channel_range(old)), t, new, old, stored.time, band)
    versions = {k: (v, result.versions.get(k, "absent")) for k, v in stored.meta["versions"].items()
                if result.versions.get(k) != v}
    fresh = jsonable(result.settings)
    declared = engines.get(result.engine).SETTINGS
    output_only = {k for k, setting in declared.items() if not setting.affects_results}
    settings = {k: (v, fresh.get(k)) for k, v in stored.meta["settings"].items()
                if fresh.get(k) != v and k not in output_only}
    return Drift(result.engine, result.scenario, out, versions, settings, absent_channels=absent,
                 vanished_channels=vanished, window_change=window,
                 fix=_update_fix(folder, result.engine, result.scenario))


def pairs(scenarios: Iterable[str] | None = None, engine_names: Iterable[str] | None = None
          ) -> tuple[list[str], list[str]]:
    """(scenario names, engine names) a baseline command covers: those given, else every shipped scenario and
    every available engine."""
    return (list(scenarios or scenario_mod.shipped_scenarios()),
            list(engine_names or [n for n, (ok, _) in engines.available().items() if ok]))


def runs(scenarios: Iterable[str] | None = None, engine_names: Iterable[str] | None = None):
    """(scenario name, engine name, outcome) of every requested pair (:func:`pairs`) at default settings."""
    names, wanted = pairs(scenarios, engine_names)
    for name in names:
        scn = scenario_mod.load(name)
        for engine in wanted:
            yield name, engine, engines.run_safely(engine, scn, settings_errors_fail=True)


#: the configurations another machine would run with: OpenBLAS kernels (``OPENBLAS_CORETYPE``), BLAS threads and
#: numpy's SIMD dispatch. Each runs in a child process; a kernel this CPU cannot execute (AVX-512 on a CPU without
#: it) dies by SIGILL and is recorded as not measured, not as noise.
MACHINE_CONFIGURATIONS = {
    "default": {},
    "Prescott": {"OPENBLAS_CORETYPE": "Prescott"},
    "Sandybridge": {"OPENBLAS_CORETYPE": "Sandybridge"},
    "Haswell": {"OPENBLAS_CORETYPE": "Haswell"},
    "Zen": {"OPENBLAS_CORETYPE": "Zen"},
    "SkylakeX": {"OPENBLAS_CORETYPE": "SkylakeX"},
    "2 BLAS threads": {"OPENBLAS_NUM_THREADS": "2", "OMP_NUM_THREADS": "2", "MKL_NUM_THREADS": "2"},
    "no AVX2 in numpy": {"NPY_DISABLE_CPU_FEATURES": "X86_V3"},
}

_CHILD = """
import sys, numpy as np
from crossval import baseline as b
names, wanted, out = sys.argv[1].split(","), sys.argv[2].split(","), sys.argv[3]
arrays = {}
for s, e, o in b.runs(names, wanted):
    if o.ok:
        for c, v in b.sample(o.result)[1].items():
            arrays[f"{s}|{e}|{c}"] = v
np.savez(out, **arrays)
"""


def _run_configuration(env_changes: dict, names: list, wanted: list, out: Path) -> str | None:
    """Run every pair in a child with ``env_changes``; None when done, else why it was not measured."""
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_CORETYPE", "NPY_DISABLE_CPU_FEATURES")}
    env.update({name: "1" for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")})
    env.update(env_changes)
    proc = subprocess.run([sys.executable, "-c", _CHILD, ",".join(names), ",".join(wanted), str(out)],
                          capture_output=True, text=True, env=env, timeout=3600)
    if proc.returncode == -4 or "Illegal instruction" in proc.stderr:
        return "not on this CPU (SIGILL)"
    if proc.returncode != 0:
        raise RuntimeError(f"noise run under {env_changes} failed: {proc.stderr.strip()[-500:]}")
    return None


def measure_noise(scenarios=None, engine_names=None, folder: Path | None = None,
                  configurations: dict | None = None, log=None) -> dict:
    """The machine-to-machine noise floor per engine and channel: the largest ``max|a - b| / range(a)`` over
    scenarios between the default configuration and each of :data:`MACHINE_CONFIGURATIONS` (another OpenBLAS
    kernel, two BLAS threads, numpy without AVX2), each run in a child process. Writes noise.json with the
    configurations measured and those this CPU could not run."""
    import tempfile

    names = list(scenarios or scenario_mod.shipped_scenarios())
    wanted = list(engine_names or [n for n, (ok, _) in engines.available().items() if ok])
    configurations = configurations or MACHINE_CONFIGURATIONS
    kept = read_noise(folder) if engine_names else None  # a subset keeps the others' figures: refuse a bad file now
    measured, skipped, samples = [], {}, {}
    with tempfile.TemporaryDirectory() as work:
        for label, env_changes in configurations.items():
            if log:
                log(f"noise: {label}")
            out = Path(work) / f"{len(samples) + len(skipped)}.npz"
            why = _run_configuration(env_changes, names, wanted, out)
            if why:
                skipped[label] = why
                continue
            with np.load(out) as data:
                samples[label] = {k: data[k] for k in data.files}
            measured.append(label)
    reference = samples[measured[0]]
    noise: dict[str, dict[str, float]] = {}
    for label in measured[1:]:
        for key, values in reference.items():
            _, engine, channel = key.split("|")
            other = samples[label].get(key)
            if other is None:
                raise RuntimeError(f"noise: {key} ran under {measured[0]} but not under {label}")
            rel = float(np.max(np.abs(values - other)) / channel_range(values))
            noise.setdefault(engine, {})[channel] = max(noise.get(engine, {}).get(channel, 0.0), rel)
    for engine in {key.split("|")[1] for key in reference}:
        noise.setdefault(engine, {})
    if kept:  # a subset of engines re-measured: the others keep their figures
        noise = {**kept, **noise}
    document = {"measured_under": measured, "not_measured": skipped, "noise": noise}
    atomic_write_text(noise_path(folder), json.dumps(document, indent=1, sort_keys=True) + "\n")
    return document
