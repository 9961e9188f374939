"""Stored regression baselines (OpenFAST r-test style): every shipped scenario on every engine at its defaults.

Layout: ``tests/baselines/<engine>/<scenario>.npz`` holds the five channels on a common time base of
:data:`SAMPLES` points (linear interpolation of the engine's own samples; float64, compressed), and
``<scenario>.json`` beside it the peaks (taken from the full-resolution history), the settings and the package
versions. Why npz + JSON: the arrays stay exact and small (~20 kB per run, a few MB in all), and the JSON header
is what a reviewer reads in a diff: which peaks, settings or versions moved.

Check (OpenFAST's ``pass_fail`` rule): a channel passes where ``|new - old| <= atol + rtol |old|`` at every
stored time, ``atol = abs_frac * (max(old) - min(old))``. ``rtol`` and ``abs_frac`` per engine and channel come
from the measured machine-to-machine noise floor in ``tests/baselines/noise.json`` (:func:`measure_noise`: every
pair under other OpenBLAS kernels, two BLAS threads and numpy without AVX2, as other machines run it), times
:data:`NOISE_MARGIN`, never below :data:`MIN_RTOL` (a few float64 roundings of a quantity built from ~1e4 steps).
The check must stay sharp: a stored channel scaled by 1.0001 (0.01 %) fails it, which ``(2 abs_frac + rtol) <
1e-4`` guarantees (the range is at most twice the largest value; tests/test_baselines.py checks it per engine).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from . import engines, scenario as scenario_mod
from .io import atomic_write_bytes, atomic_write_text
from .result import CHANNELS, TimeHistory, jsonable

#: samples per stored history: a 0.05 s window at 2e-4 s resolves the beam's first mode (~5 ms) with 25 points a
#: period and mode 2 (0.5 ms) with 2.5; the check compares the same interpolation of both histories, so what the
#: grid cannot resolve still has to agree
SAMPLES = 250
#: tolerance = this times the measured machine-to-machine noise floor
NOISE_MARGIN = 10.0
#: the smallest change of a stored channel the check must catch (relative to its largest value)
SHARPNESS = 1e-4
#: smallest rtol / abs_frac: 1e-9 is ~1e7 float64 roundings, what summation order alone can move a long recursion
MIN_RTOL = 1e-9
BASELINE_DIR = Path(__file__).resolve().parent.parent / "tests" / "baselines"


def baseline_dir() -> Path:
    """``tests/baselines`` of the checkout (the baselines are test data, not installed)."""
    return Path(os.environ.get("CROSSVAL_BASELINES", BASELINE_DIR))


def _paths(folder: Path, engine: str, scenario: str) -> tuple[Path, Path]:
    base = folder / engine / scenario
    return base.with_suffix(".npz"), base.with_suffix(".json")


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


def read(engine: str, scenario: str, folder: Path | None = None) -> Stored | None:
    npz, header = _paths(folder or baseline_dir(), engine, scenario)
    if not (npz.is_file() and header.is_file()):
        return None
    with np.load(npz) as data:
        arrays = {k: data[k] for k in data.files}
    time = arrays.pop("time")
    return Stored(engine, scenario, time, arrays, json.loads(header.read_text()))


# ------------------------------------------------------------------------------------------------ tolerances
def noise_path(folder: Path | None = None) -> Path:
    return (folder or baseline_dir()) / "noise.json"


@dataclass(frozen=True)
class ChannelTolerance:
    rtol: float
    abs_frac: float
    noise: float  #: the measured noise floor it came from (relative to the channel's range)


def tolerances(engine: str, folder: Path | None = None) -> dict[str, ChannelTolerance]:
    """Per channel: ``NOISE_MARGIN`` x the measured noise floor, at least ``MIN_RTOL``."""
    path = noise_path(folder)
    measured = json.loads(path.read_text())["noise"].get(engine, {}) if path.is_file() else {}
    out = {}
    for channel in CHANNELS:
        noise = float(measured.get(channel, 0.0))
        value = max(MIN_RTOL, NOISE_MARGIN * noise)
        out[channel] = ChannelTolerance(value, value, noise)
    return out


# --------------------------------------------------------------------------------------------------- check
@dataclass
class ChannelDrift:
    channel: str
    passed: bool
    max_deviation: float  #: largest |new - old| [unit]
    at_time: float  #: where [s]
    allowed: float  #: atol + rtol |old| there [unit]
    relative: float  #: max |new - old| / range(old)
    tolerance: ChannelTolerance
    new: np.ndarray = field(repr=False)
    old: np.ndarray = field(repr=False)
    time: np.ndarray = field(repr=False)


@dataclass
class Drift:
    """A fresh run against its stored baseline."""

    engine: str
    scenario: str
    channels: dict[str, ChannelDrift]
    version_changes: dict[str, tuple[str, str]]  #: package -> (stored, now)
    settings_changes: dict[str, tuple[Any, Any]]
    missing: bool = False  #: no baseline stored

    @property
    def passed(self) -> bool:
        return not self.missing and all(c.passed for c in self.channels.values())

    def lines(self) -> list[str]:
        """One line per failing channel (or a pass line), naming the largest deviation and where."""
        if self.missing:
            return [f"{self.scenario} {self.engine}: no stored baseline (run `crossval baseline update`)"]
        versions = ", ".join(f"{k} {a} -> {b}" for k, (a, b) in self.version_changes.items())
        why = f" (changed with {versions})" if versions else ""
        settings = ", ".join(f"{k} {a!r} -> {b!r}" for k, (a, b) in self.settings_changes.items())
        why += f" (settings {settings})" if settings else ""
        out = []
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
    stored = read(result.engine, result.scenario, folder)
    if stored is None:
        return Drift(result.engine, result.scenario, {}, {}, {}, missing=True)
    tol = tolerances(result.engine, folder)
    out = {}
    for channel, old in stored.channels.items():
        if not result.provides(channel):
            continue
        new = np.interp(stored.time, result.time, result[channel])
        span = float(np.ptp(old)) or float(np.max(np.abs(old))) or 1.0
        t = tol[channel]
        allowed = t.abs_frac * span + t.rtol * np.abs(old)
        deviation = np.abs(new - old)
        i = int(np.argmax(deviation - allowed))
        out[channel] = ChannelDrift(channel, bool(np.all(deviation <= allowed)), float(deviation.max()),
                                    float(stored.time[int(np.argmax(deviation))]), float(allowed[i]),
                                    float(deviation.max() / span), t, new, old, stored.time)
    versions = {k: (v, result.versions.get(k, "absent")) for k, v in stored.meta["versions"].items()
                if result.versions.get(k) != v}
    fresh = jsonable(result.settings)
    declared = getattr(engines.get(result.engine), "SETTINGS", {})
    output_only = {k for k, setting in declared.items() if not setting.affects_results}
    settings = {k: (v, fresh.get(k)) for k, v in stored.meta["settings"].items()
                if fresh.get(k) != v and k not in output_only}
    return Drift(result.engine, result.scenario, out, versions, settings)


def runs(scenarios: Iterable[str] | None = None, engine_names: Iterable[str] | None = None):
    """(scenario name, engine name, outcome) of every requested pair at default settings."""
    names = list(scenarios or scenario_mod.shipped_scenarios())
    wanted = list(engine_names or [n for n, (ok, _) in engines.available().items() if ok])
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
            span = float(np.ptp(values)) or float(np.max(np.abs(values))) or 1.0
            rel = float(np.max(np.abs(values - other)) / span)
            noise.setdefault(engine, {})[channel] = max(noise.get(engine, {}).get(channel, 0.0), rel)
    for engine in {key.split("|")[1] for key in reference}:
        noise.setdefault(engine, {})
    path = noise_path(folder)
    if engine_names and path.is_file():  # a subset of engines re-measured: the others keep their figures
        noise = {**json.loads(path.read_text())["noise"], **noise}
    document = {"measured_under": measured, "not_measured": skipped, "noise": noise}
    atomic_write_text(noise_path(folder), json.dumps(document, indent=1, sort_keys=True) + "\n")
    return document
