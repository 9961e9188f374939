"""The one result type every engine returns: a time history with named channels and provenance."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from types import MappingProxyType
from typing import Any, Mapping

import numpy as np

#: channel name -> (unit, meaning); signed, downward positive (PHYSICS.md)
CHANNELS: dict[str, tuple[str, str]] = {
    "main_disp": ("m", "main-body displacement y1"),
    "main_acc": ("m/s^2", "main-body acceleration y1_tt"),
    "tip_rel_disp": ("m", "tip displacement relative to the main body w(L)"),
    "tip_rel_acc": ("m/s^2", "tip acceleration relative to the main body w_tt(L)"),
    "root_stress": ("Pa", "bending stress at the outer fibre at the clamp"),
}

#: the paper's three compared quantities
COMPARED = ("tip_rel_disp", "tip_rel_acc", "root_stress")
#: standard gravity [m/s^2] (ISO 80000-3): accelerations shown in g are divided by it
STANDARD_GRAVITY = 9.80665


@dataclass(frozen=True)
class Peak:
    value: float  #: signed value at the largest magnitude
    time: float  #: time of that sample [s]

    @property
    def abs(self) -> float:
        return abs(self.value)


@dataclass(frozen=True)
class Profiles:
    """Channels along the beam over time (paper Fig. 4): arrays of shape (n_times, n_positions)."""

    x: np.ndarray  #: positions along the beam [m]
    time: np.ndarray  #: sample times [s]
    rel_disp: np.ndarray  #: w(x, t) [m]
    rel_acc: np.ndarray  #: w_tt(x, t) [m/s^2]
    stress: np.ndarray  #: outer-fibre bending stress sigma(x, t) [Pa]


@dataclass(frozen=True)
class TimeHistory:
    """Time samples plus named channels, units and provenance (engine, settings, versions, wall time).

    Immutable once built: :meth:`crossval.engines.base.Engine.run` builds the final one with its provenance
    (``dataclasses.replace``), and the arrays are read-only. An engine may leave out a channel it does not
    provide (declared in its capabilities); the comparator and the report then show "not provided".
    """

    time: np.ndarray
    channels: Mapping[str, np.ndarray]
    engine: str
    scenario: str
    settings: Mapping[str, Any] = field(default_factory=dict)
    versions: Mapping[str, str] = field(default_factory=dict)
    wall_time_s: float = math.nan
    notes: tuple[str, ...] = ()
    profiles: Profiles | None = None

    def __post_init__(self):
        time = _frozen_array(self.time)
        unknown = set(self.channels) - set(CHANNELS)
        if unknown:
            raise ValueError(f"{self.engine}: unknown channels {sorted(unknown)}; known: {', '.join(CHANNELS)}")
        channels = {name: _frozen_array(self.channels[name]) for name in CHANNELS if name in self.channels}
        for name, values in channels.items():
            if values.shape != time.shape:
                raise ValueError(f"{self.engine}: channel {name!r} has {values.shape}, time has {time.shape}")
        object.__setattr__(self, "time", time)
        object.__setattr__(self, "channels", MappingProxyType(channels))
        object.__setattr__(self, "settings", MappingProxyType(dict(self.settings)))
        object.__setattr__(self, "versions", MappingProxyType(dict(self.versions)))
        object.__setattr__(self, "notes", tuple(self.notes))

    def provides(self, channel: str) -> bool:
        return channel in self.channels

    @property
    def dt(self) -> float:
        """The time step the run integrated with [s]: its ``dt_used`` (every engine reports it), else the sample
        spacing (a history built by hand). The samples may be coarser (``sample_period`` of the simulators)."""
        used = self.settings.get("dt_used")
        if isinstance(used, (int, float)) and not isinstance(used, bool):
            return float(used)
        return float(self.time[1] - self.time[0]) if self.time.size > 1 else math.nan

    def __reduce__(self):  # read-only views do not pickle: rebuild from plain copies (process pools)
        return (TimeHistory, (np.array(self.time), {k: np.array(v) for k, v in self.channels.items()}, self.engine,
                              self.scenario, dict(self.settings), dict(self.versions), self.wall_time_s,
                              self.notes, self.profiles))

    def __getitem__(self, channel: str) -> np.ndarray:
        return self.channels[channel]

    def is_finite(self) -> bool:
        return bool(np.all(np.isfinite(self.time)) and all(np.all(np.isfinite(v)) for v in self.channels.values()))

    def peak(self, channel: str) -> Peak:
        """Largest absolute value of a channel over the window, signed, with its time."""
        values = self.channels[channel]
        i = int(np.argmax(np.abs(values)))
        return Peak(float(values[i]), float(self.time[i]))

    def peaks(self) -> dict[str, Peak]:
        return {name: self.peak(name) for name in self.channels}

    def units(self) -> dict[str, str]:
        return {name: CHANNELS.get(name, ("", ""))[0] for name in self.channels}

    def to_pandas(self):
        """DataFrame indexed by time [s]; ``attrs`` carries units and provenance."""
        import pandas as pd

        frame = pd.DataFrame(dict(self.channels), index=pd.Index(self.time, name="time"))
        frame.attrs.update(self.metadata())
        return frame

    def metadata(self) -> dict[str, Any]:
        return {
            "engine": self.engine, "scenario": self.scenario, "settings": dict(self.settings),
            "versions": dict(self.versions), "wall_time_s": self.wall_time_s, "units": self.units(),
            "notes": list(self.notes),
        }

    def to_csv(self, path) -> None:
        """Write ``time,channel...`` with units in the header; provenance in leading ``#`` lines."""
        from .io import atomic_write_text

        header = ["time [s]"] + [f"{name} [{unit}]" for name, unit in self.units().items()]
        columns = np.column_stack([self.time] + list(self.channels.values()))
        lines = [f"# engine: {self.engine}", f"# scenario: {self.scenario}",
                 f"# settings: {dict(self.settings)}", f"# versions: {dict(self.versions)}",
                 f"# wall_time_s: {self.wall_time_s:.6g}", ",".join(header)]
        lines += [",".join(f"{v:.9e}" for v in row) for row in columns]
        atomic_write_text(path, "\n".join(lines) + "\n")

    def summary(self) -> dict[str, Any]:
        """The JSON contract of ``crossval run --json``."""
        return {
            "scenario": self.scenario, "engine": self.engine, "settings": jsonable(self.settings),
            "versions": dict(self.versions), "wall_time_s": self.wall_time_s,
            "peaks": {name: {"value": p.value, "abs": p.abs, "time": p.time} for name, p in self.peaks().items()},
            "not_provided": [name for name in CHANNELS if name not in self.channels],
            "notes": list(self.notes),
        }


@dataclass(frozen=True)
class ValidityWarning:
    """One validity warning: machine-readable code, a sentence, the figure and the limit it crossed."""

    code: str
    engine: str
    message: str
    figure: float
    limit: float

    def to_dict(self) -> dict:
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in asdict(self).items()}

    def line(self) -> str:
        return f"warning [{self.code}] {self.engine}: {self.message}"


def _frozen_array(values) -> np.ndarray:
    array = np.array(values, dtype=float)
    array.flags.writeable = False
    return array


def settings_text(settings: Mapping[str, Any]) -> str:
    """``key=value`` list with floats to 4 significant digits (the one formatter of engine settings)."""
    if not settings:
        return "defaults"
    return ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in settings.items())


def jsonable(value: Any) -> Any:
    """Plain JSON types: numpy scalars and arrays unwrapped, mappings and sequences recursively, else str."""
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if value is None or isinstance(value, (str, int, float, bool)):
        return value
    return str(value)
