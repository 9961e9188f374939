"""The physical drop: unilateral cushion with gravity, through rebound and a second impact."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from .. import engines
from ..metrics import zero_crossings
from ..result import COMPARED, TimeHistory, jsonable
from ..scenario import Scenario
from .common import REFERENCE_ENGINE, engine_version


PHYSICAL_DROP = "physical_drop"
#: a departure is the first time the two models differ by more than this fraction of the paper model's range
DEPARTURE_FRACTION = 0.01


@dataclass
class DropVariant:
    """One contact/gravity model of the same drop: peaks per phase and where it leaves the paper's model."""

    label: str
    contact: str
    gravity: bool
    peaks_first: dict  #: compared channel -> signed peak before y1 first returns to 0 (the first impact)
    peaks_window: dict  #: compared channel -> (signed peak, its time [s]) over the whole window
    peaks_second: dict  #: compared channel -> signed peak from the first touch-down on (empty: no second impact)
    departure_s: dict  #: channel -> first time it differs from the paper's model by > DEPARTURE_FRACTION (nan: never)
    zero_up_s: list  #: times y1 crosses 0 upward: lift-offs if unilateral, the cushion going into tension if bilateral
    touch_downs_s: list  #: times y1 crosses 0 downward after a flight (a new impact)
    wall_time_s: float
    time: np.ndarray = field(repr=False)  #: thinned, for the figure
    main_disp: np.ndarray = field(repr=False)
    root_stress: np.ndarray = field(repr=False)


@dataclass
class PhysicalDropStudy:
    """The physical drop (unilateral cushion, gravity) against the paper's bilateral model, same window."""

    scenario: str
    engine: str
    settings: dict
    version: str
    duration: float
    variants: dict[str, DropVariant]  #: "paper", "gravity only", "unilateral only", "physical"
    paper_window_s: float  #: the paper's window (the baseline scenario's duration)
    paper_window_peaks: dict  #: compared channel -> (signed peak, time [s]) of the paper's model in that window


def _signed_peak(values: np.ndarray) -> float:
    return float(values[np.argmax(np.abs(values))]) if len(values) else math.nan


def physical_drop_study(physical: Scenario, engine: str = REFERENCE_ENGINE, settings: Mapping | None = None,
                        physical_history: TimeHistory | None = None, paper_window_s: float = 0.05) -> PhysicalDropStudy:
    """Run the physical drop and the paper's model (and each change alone) on ``engine`` over the same window.

    ``paper_window_s`` is the paper's own window (``hao_chen_2015.toml``), where its extrema are taken.
    """
    variants_spec = {
        "paper": {"cushion.contact": "bilateral", "drop.gravity_during_impact": False},
        "gravity only": {"cushion.contact": "bilateral", "drop.gravity_during_impact": True},
        "unilateral only": {"cushion.contact": "unilateral", "drop.gravity_during_impact": False},
        "physical": {"cushion.contact": "unilateral", "drop.gravity_during_impact": True},
    }
    runner = engines.get(engine)
    histories = {}
    for label, overrides in variants_spec.items():
        reuse = (label == "physical" and physical_history is not None and not settings  # same run as `all`'s
                 and physical.cushion.contact == "unilateral" and physical.drop.gravity_during_impact)
        histories[label] = physical_history if reuse else runner.run(physical.with_overrides(overrides), settings)
    paper = histories["paper"]
    variants = {}
    for label, history in histories.items():
        y = history["main_disp"]
        ups, downs = zero_crossings(history.time, y)
        if variants_spec[label]["cushion.contact"] == "bilateral":
            downs = []  # the bilateral cushion holds the package: y1 < 0 is tension, not a flight
        first_end = np.searchsorted(history.time, ups[0]) if ups else len(history.time)
        second_start = np.searchsorted(history.time, downs[0]) if downs else len(history.time)
        departure = {}
        for channel in ("main_disp", "root_stress"):
            gap = np.abs(history[channel] - paper[channel]) > DEPARTURE_FRACTION * np.ptp(paper[channel])
            departure[channel] = float(history.time[np.argmax(gap)]) if gap.any() else math.nan
        stride = max(1, len(history.time) // 4000)
        variants[label] = DropVariant(
            label, variants_spec[label]["cushion.contact"], variants_spec[label]["drop.gravity_during_impact"],
            peaks_first={c: _signed_peak(history[c][:first_end]) for c in COMPARED},
            peaks_window={c: (history.peak(c).value, history.peak(c).time) for c in COMPARED},
            peaks_second={c: _signed_peak(history[c][second_start:]) for c in COMPARED} if downs else {},
            departure_s=departure, zero_up_s=ups, touch_downs_s=downs, wall_time_s=history.wall_time_s,
            time=history.time[::stride], main_disp=y[::stride], root_stress=history["root_stress"][::stride])
    in_window = paper.time <= paper_window_s * (1 + 1e-9)
    window_peaks = {}
    for c in COMPARED:
        i = int(np.argmax(np.abs(paper[c][in_window])))
        window_peaks[c] = (float(paper[c][i]), float(paper.time[i]))
    return PhysicalDropStudy(physical.name, engine, jsonable(runner.resolve_settings(physical, settings)),
                             engine_version(engine), physical.drop.duration, variants, paper_window_s, window_peaks)


# ============================================================================================== sweeps
