"""Scenario: the physical drop test as a frozen, validated tree of dataclasses loaded from TOML.

Where scenarios come from, first match wins: the folders given with ``--models DIR`` (:func:`set_user_dirs`), then
a ``models/`` folder in the working directory, then the scenarios shipped with the package (:data:`MODELS_DIR`,
the repository's ``models/``). A name found in more than one place is *shadowed*: the first wins and ``list`` and
``load`` say so. A path to a TOML file is always taken as it is.

A scenario may inherit from another with ``extends = "NAME"`` (a scenario name, resolved as above but never to the
file itself, so a local ``hao_chen_2015.toml`` may extend the shipped one) or ``extends = "path/to/file.toml"``
(relative to the extending file): the parent's tables are merged key by key under the child's, except ``name``,
``description`` and ``group``, which describe the file itself. Every dotted key can be overridden from the command
line (``--set beam.tip_mass=0.03``). SI units throughout.
"""

from __future__ import annotations

import dataclasses
import difflib
import bisect
import functools
import hashlib
import json
import math
import os
import re
import stat
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

import numpy as np

from .errors import EngineFailure, ScenarioError, ScenarioErrors

def _shipped_dir() -> Path:
    """The scenarios shipped with the package: ``crossval/models`` when installed, the repository's ``models/``
    when run from a checkout (editable install)."""
    here = Path(__file__).resolve().parent
    installed = here / "models"
    return installed if installed.is_dir() else here.parent / "models"


#: the shipped scenarios
MODELS_DIR = _shipped_dir()
#: a scenario name: letters, digits, "_" and "-" (it names report files: never a path)
NAME_PATTERN = re.compile(r"[A-Za-z0-9_-]+")
_USER_DIRS: list[Path] = []

#: the longest ``extends`` chain followed: the shipped scenarios use one level; a chain of 32 files is far beyond
#: any real family of variants and stops a generated or runaway chain (and Python's recursion limit) early
MAX_EXTENDS_DEPTH = 32
#: the largest scenario or cushion-curve file read [bytes]: a measured curve of a million rows is ~30 MB, the
#: shipped one ~1 kB and a scenario file a few kB; 10 MB is generous for either and stops /dev/zero-like or huge
#: files from filling the memory or reading forever
MAX_FILE_BYTES = 10 * 1024 * 1024

CONTACT_MODES = ("bilateral", "unilateral")
COUPLING_MODES = ("two-way", "one-way")


@dataclass(frozen=True)
class MainBody:
    mass: float  #: main component mass m1 [kg]


class CushionRangeError(EngineFailure):
    """The cushion was compressed beyond the end of its measured curve (and extrapolation is off)."""


@dataclass(frozen=True)
class Cushion:
    """The cushion law ``F(y1, y1_t)``: the paper's ``k0 y + e y^3`` or a measured curve, plus viscous damping.

    With ``curve`` the elastic force is the table's monotone shape-preserving (PCHIP) interpolation, zero at zero
    compression (``k0`` and ``e`` are then unused); beyond the table's last compression the run fails unless
    ``extrapolate = "linear"`` (the last segment's slope continued). A bilateral cushion with a curve is extended
    as an odd function (``F(-y) = -F(y)``). Damping adds ``c y1_t``; a unilateral cushion cannot pull:
    ``F = max(0, elastic + c y1_t)`` while ``y1 > 0``, else 0.
    """

    k0: float  #: linear cushion stiffness [N/m]
    e: float  #: cubic cushion coefficient [N/m^3]
    contact: str = "bilateral"  #: "bilateral" (law holds for y1 < 0) or "unilateral" (F = 0 for y1 < 0)
    damping: float = 0.0  #: viscous coefficient c [N s/m]
    curve: str = ""  #: CSV of (compression [m], force [N]) rows, relative to the scenario file ("" = cubic law)
    extrapolate: str = "none"  #: beyond the curve's end: "none" (fail) or "linear"
    curve_table: tuple = field(default=(), compare=True, repr=False)  #: ((compression, force), ...) as loaded

    @functools.cached_property
    def _interpolant(self):
        from scipy.interpolate import PchipInterpolator

        table = np.asarray(self.curve_table, dtype=float)
        return PchipInterpolator(table[:, 0], table[:, 1], extrapolate=False)

    @functools.cached_property
    def _pieces(self) -> tuple[list, list]:
        """The interpolant's breakpoints and per-interval coefficients (highest power first) as Python floats."""
        return self._interpolant.x.tolist(), self._interpolant.c.T.tolist()

    def _curve_at(self, x: float, derivative: int = 0) -> float:
        """The curve's interpolant (or its first derivative) at one compression ``0 <= x <= end``: scipy's
        ``PPoly`` evaluation (its interval search and its power sum, term by term in the same order) in plain
        floats, ~1 µs instead of ~30-150 µs of a numpy call per scalar, which a simulator's per-step force law
        pays (tests/test_scenario.py checks it against the PPoly bit for bit)."""
        breaks, coefficients = self._pieces
        i = min(max(bisect.bisect_right(breaks, x) - 1, 0), len(breaks) - 2)
        c, z, res, n, offset = coefficients[i], 1.0, 0.0, len(coefficients[i]), x - breaks[i]
        assert derivative in (0, 1), derivative
        for power in range(n):
            if power < derivative:
                continue
            prefactor = float(power) if derivative else 1.0
            res = res + c[n - power - 1] * z * prefactor
            if power < n - 1 and power >= derivative:
                z *= offset
        return res

    def elastic(self, y1):
        """Elastic part of the force [N] for compression ``y1`` (scalar or array), without the contact law."""
        if not self.curve_table:
            return self.k0 * y1 + self.e * y1**3
        if isinstance(y1, (float, int)) and not isinstance(y1, bool):  # one state: the per-step path
            size = abs(float(y1))
            end, last_force = self.curve_table[-1]
            if size > end:
                if self.extrapolate != "linear":
                    raise CushionRangeError(f"cushion: compression {size:.4g} m is beyond the end of the curve "
                                            f"{self.curve} ({end:.4g} m); extend the table or set "
                                            "cushion.extrapolate = \"linear\"")
                force = last_force + self._curve_at(end, 1) * (size - end)
            else:
                force = self._curve_at(size)
            return force if y1 > 0 else -force if y1 < 0 else 0.0 * force
        y = np.asarray(y1, dtype=float)
        size = np.abs(y)
        end, last_force = self.curve_table[-1]
        beyond = size > end
        if np.any(beyond) and self.extrapolate != "linear":
            raise CushionRangeError(f"cushion: compression {float(np.max(size)):.4g} m is beyond the end of the curve "
                                    f"{self.curve} ({end:.4g} m); extend the table or set cushion.extrapolate = "
                                    "\"linear\"")
        inside = np.minimum(size, end)
        force = self._interpolant(inside)
        if np.any(beyond):
            slope = float(self._interpolant(end, 1))
            force = np.where(beyond, last_force + slope * (size - end), force)
        out = np.sign(y) * force
        return float(out) if np.ndim(y1) == 0 else out

    def elastic_stiffness(self, y1):
        """d(elastic)/dy1 [N/m]."""
        if not self.curve_table:
            return self.k0 + 3.0 * self.e * y1**2
        y = np.asarray(y1, dtype=float)
        end = self.curve_table[-1][0]
        out = self._interpolant(np.minimum(np.abs(y), end), 1)
        out = np.where(np.abs(y) > end, float(self._interpolant(end, 1)), out)
        return float(out) if np.ndim(y1) == 0 else out

    def force(self, y1, velocity=0.0):
        """Cushion force on the main body [N], upward positive for positive (downward) ``y1``."""
        if isinstance(y1, float) and isinstance(velocity, (float, int)):  # one state: the per-step path, no numpy
            if self.contact == "unilateral":
                return float(max(self.elastic(y1) + self.damping * velocity, 0.0)) if y1 > 0 else 0.0
            return self.elastic(y1) + self.damping * velocity
        if self.contact == "unilateral":  # out of contact the law is not evaluated (a curve has no y < 0 part)
            f = self.elastic(np.maximum(y1, 0.0) if np.ndim(y1) else max(y1, 0.0)) + self.damping * velocity
        else:
            f = self.elastic(y1) + self.damping * velocity
        if self.contact == "unilateral":
            if np.ndim(y1) == 0 and np.ndim(f) == 0:
                return float(max(f, 0.0)) if y1 > 0 else 0.0
            return np.where(np.asarray(y1) > 0, np.maximum(f, 0.0), 0.0)
        return f

    def stiffness(self, y1):
        """Tangent stiffness dF/dy1 [N/m] of the elastic part (the contact law applied)."""
        k = self.elastic_stiffness(y1)
        if self.contact == "unilateral":
            return k * (np.asarray(y1) > 0) if np.ndim(y1) else (k if y1 > 0 else 0.0)
        return k

    @property
    def is_cubic(self) -> bool:
        """The paper's law (no curve), which the engines may evaluate in closed form."""
        return not self.curve_table


SECTIONS = ("circle", "tube", "rectangle")


@dataclass(frozen=True)
class Beam:
    """The cantilever: an Euler-Bernoulli beam of one of three sections, bending in the drop direction.

    ``section = "circle"`` (``radius``), ``"tube"`` (``outer_radius``, ``inner_radius``) or ``"rectangle"``
    (``width``, ``height``; bending in the plane of ``height``). Area, second moment and the outer-fibre distance
    of the stress follow the section. ``damping_ratio`` is the first bending mode's damping ratio zeta, realised as
    stiffness-proportional (Rayleigh) damping ``C = beta K`` with ``beta = 2 zeta / omega_1`` (docs/physics.md).
    """

    length: float  #: cantilever length L [m]
    density: float  #: mass density rho [kg/m^3]
    youngs_modulus: float  #: Young's modulus E [Pa]
    tip_mass: float  #: concentrated tip mass m2 [kg]
    allowable_stress: float  #: allowable bending stress [Pa]
    elastic_limit: float = 180e6  #: elastic limit [Pa]; default: the paper's steel (its allowable 150 MPa x safety factor 1.2)
    section: str = "circle"  #: "circle" | "tube" | "rectangle"
    radius: float = 0.0  #: circle: radius r [m]
    outer_radius: float = 0.0  #: tube: outer radius [m]
    inner_radius: float = 0.0  #: tube: inner radius [m]
    width: float = 0.0  #: rectangle: width, out of the bending plane [m]
    height: float = 0.0  #: rectangle: height, in the bending plane [m]
    damping_ratio: float = 0.0  #: zeta of the first bending mode, stiffness-proportional [-]

    @property
    def area(self) -> float:
        """Cross-section area A [m^2]."""
        if self.section == "tube":
            return math.pi * (self.outer_radius**2 - self.inner_radius**2)
        if self.section == "rectangle":
            return self.width * self.height
        return math.pi * self.radius**2

    @property
    def second_moment(self) -> float:
        """Second moment of area I about the bending axis [m^4]."""
        if self.section == "tube":
            return math.pi * (self.outer_radius**4 - self.inner_radius**4) / 4.0
        if self.section == "rectangle":
            return self.width * self.height**3 / 12.0
        return math.pi * self.radius**4 / 4.0

    @property
    def fibre_distance(self) -> float:
        """Distance of the outer fibre from the neutral axis, where the bending stress is taken [m]."""
        if self.section == "tube":
            return self.outer_radius
        if self.section == "rectangle":
            return self.height / 2.0
        return self.radius

    @property
    def gyration_squared(self) -> float:
        """I / A [m^2]: rotary inertia per unit mass about the bending axis."""
        return self.second_moment / self.area

    @property
    def polar_gyration_squared(self) -> float:
        """J / A [m^2]: inertia per unit mass about the beam axis (2 I / A for round sections)."""
        if self.section == "rectangle":
            return (self.width**2 + self.height**2) / 12.0
        return 2.0 * self.gyration_squared

    @property
    def bending_stiffness(self) -> float:
        """EI [N m^2]."""
        return self.youngs_modulus * self.second_moment

    @property
    def mass_per_length(self) -> float:
        """rho A [kg/m]."""
        return self.density * self.area

    @property
    def beam_mass(self) -> float:
        """Distributed mass of the beam rho A L [kg] (without the tip mass)."""
        return self.mass_per_length * self.length

    @property
    def section_text(self) -> str:
        if self.section == "tube":
            return f"tube, outer radius {self.outer_radius:g} m, inner radius {self.inner_radius:g} m"
        if self.section == "rectangle":
            return f"rectangle, width {self.width:g} m x height {self.height:g} m (bending in the height)"
        return f"circle, radius {self.radius:g} m"


@dataclass(frozen=True)
class Drop:
    height: float  #: drop height H [m]
    gravity: float  #: gravitational acceleration g [m/s^2], sets v0 = sqrt(2 g H)
    duration: float  #: simulated window after contact [s]
    gravity_during_impact: bool = False  #: apply gravity after contact (the paper neglects it)

    @property
    def impact_velocity(self) -> float:
        """Velocity at contact v0 = sqrt(2 g H) [m/s], downward positive."""
        return math.sqrt(2.0 * self.gravity * self.height)


#: what moves the main body: the drop onto the cushion, or a shock-machine pulse prescribed on the main body
EXCITATION_KINDS = ("drop", "half-sine")


@dataclass(frozen=True)
class Excitation:
    """The main body's motion: ``drop`` (default: it falls onto the cushion at v0 = sqrt(2 g H)) or ``half-sine``
    (a shock machine: its acceleration is prescribed, the cushion and the drop height are not used).

    The half-sine is a deceleration pulse of ``peak`` [m/s^2] lasting ``duration`` [s] from t = 0: ``y1_tt = -peak
    sin(pi t / T)`` for 0 <= t <= T and 0 after (downward positive, as ``main_acc``). The main body arrives moving down
    at the pulse's velocity change ``dv = 2 peak T / pi`` and is at rest after it (a programmer that does not
    rebound); the beam starts undeformed and at rest relative to the main body, weightless (the table falls freely
    before it strikes the programmer, as the package does before it strikes the floor).
    """

    kind: str = "drop"  #: "drop" (onto the cushion) or "half-sine" (a prescribed shock-machine pulse)
    peak: float = 0.0  #: half-sine peak acceleration [m/s^2]
    duration: float = 0.0  #: half-sine duration [s]

    @property
    def prescribed(self) -> bool:
        """True when the main body's motion is prescribed (no cushion, no drop)."""
        return self.kind != "drop"

    @property
    def velocity_change(self) -> float:
        """The pulse's velocity change ``2 peak T / pi`` [m/s] (0 for a drop: it is the drop's own)."""
        return 2.0 * self.peak * self.duration / math.pi if self.prescribed else 0.0

    def acceleration(self, t):
        """``y1_tt(t)`` of the pulse [m/s^2], downward positive (negative while it decelerates the body)."""
        from .shock import half_sine  # the one half-sine

        return -half_sine(np.asarray(t, dtype=float), self.peak, self.duration)

    def velocity(self, t):
        """``y1_t(t)`` [m/s]: ``dv`` at t = 0, falling to 0 at the pulse's end."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        return self.velocity_change - self.peak * self.duration / np.pi * (1.0 - np.cos(np.pi * t / self.duration))

    def displacement(self, t):
        """``y1(t)`` [m] from 0 at t = 0; constant after the pulse."""
        t = np.asarray(t, dtype=float)
        inside = np.clip(t, 0.0, self.duration)
        w = np.pi / self.duration
        return self.velocity_change * inside - self.peak / w * (inside - np.sin(w * inside) / w)


@dataclass(frozen=True)
class Scenario:
    name: str  #: short identifier (the file stem)
    main_body: MainBody
    cushion: Cushion
    beam: Beam
    drop: Drop
    coupling: str = "two-way"  #: "two-way" (paper eq. 35) or "one-way" (paper eq. 36)
    excitation: Excitation = field(default_factory=Excitation)  #: drop (default) or a prescribed pulse
    description: str = ""  #: one line for the report
    group: str = ""  #: report section the scenario belongs to (e.g. "tip-mass sweep")
    engines: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)  #: per-engine settings
    #: overrides of engines' claimed accuracy, [tolerances.ENGINE.CHANNEL] (``crossval.compare.claim_for``)
    tolerances: Mapping[str, Any] = field(default_factory=dict)
    #: the user's accuracy requirement, [acceptance.CHANNEL] rel / abs (``parse_acceptance``); unset channels: 1 %
    acceptance: Mapping[str, Any] = field(default_factory=dict)
    uncertain: Mapping[str, Any] = field(default_factory=dict)  #: [uncertain] inputs (crossval.studies.reliability)
    source: str = ""  #: file the scenario came from

    def __reduce__(self):  # read-only tables do not pickle: rebuild from the plain dict form (process pools)
        return (_rebuild, (to_dict(self), self.name, self.source))

    def with_overrides(self, overrides: Mapping[str, Any]) -> "Scenario":
        """Return a copy with dotted-key overrides applied and validated."""
        return from_dict(_merge(to_dict(self), overrides), name=self.name, source=self.source)

    def engine_settings(self, engine: str) -> dict:
        """Settings given for ``engine`` in the scenario file (may be empty)."""
        return dict(self.engines.get(engine, {}))

    @property
    def one_way(self) -> bool:
        """The main body moves as if alone: paper eq. 36, or a prescribed pulse (the beam cannot push back on it)."""
        return self.coupling == "one-way" or self.excitation.prescribed

    @property
    def initial_velocity(self) -> float:
        """The main body's velocity at t = 0 [m/s], downward: v0 of the drop, or the pulse's velocity change."""
        return self.excitation.velocity_change if self.excitation.prescribed else self.drop.impact_velocity


_SECTIONS = {"main_body": MainBody, "cushion": Cushion, "beam": Beam, "drop": Drop, "excitation": Excitation}
#: sections that may be left out (all their keys have defaults)
_OPTIONAL_SECTIONS = {"excitation"}
_TOP_KEYS = {"coupling", "description", "group", "name"}
_FREE_TABLES = {"acceptance", "engines", "tolerances", "uncertain"}
_POSITIVE = {
    "main_body.mass", "cushion.k0", "beam.length", "beam.density",
    "beam.youngs_modulus", "beam.allowable_stress", "beam.elastic_limit",
    "drop.height", "drop.gravity", "drop.duration",
}
_NON_NEGATIVE = {"cushion.e", "beam.tip_mass", "cushion.damping", "beam.damping_ratio", "beam.radius",
                 "beam.outer_radius", "beam.inner_radius", "beam.width", "beam.height", "excitation.peak",
                 "excitation.duration"}
#: physically reasoned bounds (inclusive) of single inputs, (low, high, why): generous, so that no real product
#: (nor the scale study's products, ``crossval.studies.scales``: lengths x0.01-x100, masses x1e-6-x1e6, moduli,
#: densities and stresses x0.01-x100 of real materials) is refused, but a number no drop test can have is one
#: line naming the key instead of a run with meaningless results
_BOUNDS = {
    # below 1 mg there is no product to package (the scale study's smallest body is 10 mg); above 1e8 kg
    # (100 000 t, ten times its largest replica and far beyond any load ever moved) there is no drop test
    "main_body.mass": (1e-6, 1e8, "a packaged product between 1 mg and 100 000 t"),
    "beam.tip_mass": (0.0, 1e8, "a tip mass up to 100 000 t, like the main body"),
    # a drop of less than 1 um is no impact to speak of: the velocity sqrt(2 g H) is 4 mm/s, below the noise of
    # any drop tester (its upper bound below only keeps the numbers finite: a drop that folds the beam is refused at
    # run time, with the deflection it would cause, reference.limits.check_representable)
    # the stiffest bulk material (diamond) is ~1.05e12 Pa; 1e15 is 1000 times that, room for the scale study's x100
    "beam.youngs_modulus": (0.0, 1e15, "a Young's modulus up to 1e15 Pa (1000 x diamond, the stiffest material)"),
    # the densest material (osmium) is 2.26e4 kg/m^3; 1e7 is 400 times that, room for the scale study's x100
    # the lower bound keeps the frequencies (1 / sqrt(rho)) finite; the cushion solve's tests scale a product's
    # forces by 1e-6 (a 2.7e-3 kg/m^3 beam), so it sits far below any solid (an aerogel is ~1 kg/m^3)
    "beam.density": (1e-6, 1e7, "a density between 1e-6 kg/m^3 and 1e7 kg/m^3 (400 x osmium, the densest "
                                "material)"),
    # the strongest engineering materials (carbon fibre, drawn steel wire) reach ~5-7 GPa; 100 GPa exceeds any
    # engineering material's strength (near the theoretical strength of flawless crystals), room for x100 scaling
    "beam.allowable_stress": (1e3, 1e11, "a stress between 1 kPa (softer than any solid) and 100 GPa (beyond any "
                                         "engineering material's strength)"),
    "beam.elastic_limit": (1e3, 1e11, "a stress between 1 kPa (softer than any solid) and 100 GPa (beyond any "
                                      "engineering material's strength)"),
    # sizes: 100 times past the scale study's replicas (a 1 mm .. 10 m beam of 0.03 .. 300 mm radius, a 60 m drop,
    # g) and any packaged product, and close enough that no power of them a solver takes (L^4, v0^2, 1 / L^2)
    # over- or underflows a double (the section's sizes from MIN_SECTION_SIZE up: _shape_problems)
    "beam.length": (1e-6, 1e3, "a cantilever between 1 um and 1 km long"),
    "beam.radius": (0.0, 100.0, "a section up to 100 m across"),
    "beam.outer_radius": (0.0, 100.0, "a section up to 100 m across"),
    "beam.inner_radius": (0.0, 100.0, "a section up to 100 m across"),
    "beam.height": (0.0, 100.0, "a section up to 100 m across"),
    "drop.height": (1e-6, 1e5, "a drop height between 1 um (below it there is no impact to speak of) and 100 km"),
    "drop.gravity": (0.1, 1e5, "an acceleration of gravity between 0.1 m/s^2 (below it a drop has no impact to speak "
                               "of) and 1e5 m/s^2 (10 000 g)"),
    "cushion.k0": (0.0, 1e15, "a cushion stiffness up to 1e15 N/m (a steel block 1 m across is ~1e11 N/m)"),
    "cushion.e": (0.0, 1e30, "a cubic coefficient up to 1e30 N/m^3"),
}
#: a rectangular strip at most this many times wider than long: wider, it is a plate clamped along a long edge,
#: whose mass and stiffness grow without bound with the width while the tip mass stays a point (tip-mass ratio ->
#: 0) and whose transverse plate modes no beam engine has
MAX_WIDTH_RATIO = 10.0
#: the cushion's viscous damping at most this many times its critical damping 2 sqrt(k m1): real foams are
#: 0.05-0.5 of it, hydraulic buffers ~1; already at 100 the cushion is a rigid dashpot that stops the body in m1/c.
#: The cushion solve is tested to 1000 times critical (tests/test_cushion_solve.py); 1e4 leaves it a decade and
#: still refuses what only a typo gives (1e12 N s/m on a 1 kg product is ~1e8 times critical: the engines fail
#: or return noise)
MAX_CUSHION_DAMPING_RATIO = 1e4
#: the smallest size of a section's dimension [m] (1 um: the scale study's thinnest replica is 30 um); below it
#: the section's second moment (r^4) underflows toward zero
MIN_SECTION_SIZE = 1e-6
#: the dimensions each section needs (> 0)
_SECTION_KEYS = {"circle": ("radius",), "tube": ("outer_radius", "inner_radius"), "rectangle": ("width", "height")}


def known_keys() -> list[str]:
    """All dotted keys a scenario understands (besides the free ``engines``/``tolerances`` tables)."""
    keys = sorted(_TOP_KEYS)
    for section, cls in _SECTIONS.items():
        keys += [f"{section}.{f.name}" for f in fields(cls) if f.name not in _DERIVED]
    return keys


def _suggest(key: str) -> str:
    close = difflib.get_close_matches(key, known_keys(), n=1, cutoff=0.5)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _required(cls) -> set[str]:
    return {f.name for f in fields(cls)
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING}


def _coerce(key: str, value: Any, annotation: str) -> Any:
    if annotation == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(f"{key}: expected a number, got {value!r}")
        try:
            value = float(value)
        except OverflowError:  # a TOML integer of hundreds of digits
            raise ScenarioError(f"{key}: an integer of {value.bit_length()} bits is too large") from None
        if not math.isfinite(value):
            raise ScenarioError(f"{key}: must be finite, got {value!r}")
        if key in _POSITIVE and value <= 0:
            raise ScenarioError(f"{key}: must be > 0, got {value!r}")
        if key in _NON_NEGATIVE and value < 0:
            raise ScenarioError(f"{key}: must be >= 0, got {value!r}")
        if key in _BOUNDS:
            low, high, what = _BOUNDS[key]
            if not low <= value <= high:
                raise ScenarioError(f"{key}: {value:g} is outside [{low:g}, {high:g}]: expected {what}")
        return value
    if annotation == "bool":
        if not isinstance(value, bool):
            raise ScenarioError(f"{key}: expected true or false, got {value!r}")
        return value
    if not isinstance(value, str):
        raise ScenarioError(f"{key}: expected a string, got {value!r}")
    return value


#: keys whose value is one of a few names: checked with the key itself, so each file's every mistake is named at
#: once whatever else is wrong in it
_KEY_CHOICES = {"cushion.contact": CONTACT_MODES, "cushion.extrapolate": ("none", "linear"), "beam.section": SECTIONS}


def _shape_problems(beam: Mapping[str, Any]) -> list[str]:
    """What the beam's section (read and checked, or the default circle) needs of the section keys ``beam`` holds
    (each read and checked, or absent: 0), one problem each."""
    shape = beam.get("section", "circle")
    if shape not in SECTIONS:
        return []  # named with its key
    size = {key: beam.get(key, 0.0) for key in _SECTION_KEYS[shape]}
    if any(v is None for v in size.values()):  # a size that could not be read is named with its key
        return []
    out = [f"beam.{key}: a {shape} section needs beam.{key} > 0 (got {v!r})" if v <= 0 else
           f"beam.{key}: {v:g} m is below {MIN_SECTION_SIZE:g} m: a {shape} section needs beam.{key} of at least "
           f"{MIN_SECTION_SIZE:g} m" for key, v in size.items() if v < MIN_SECTION_SIZE]
    # a radius <= 0 is named just above; the order of two positive radii here
    if shape == "tube" and min(size.values()) > 0 and size["inner_radius"] >= size["outer_radius"]:
        out.append(f"beam.inner_radius: must be below beam.outer_radius ({size['inner_radius']:g} >= "
                   f"{size['outer_radius']:g})")
    return out


def from_dict(data: Mapping[str, Any], name: str = "scenario", source: str = "") -> Scenario:
    """Build and validate a scenario from a nested dict (as read from TOML). Every mistake of the file is found in
    one pass: one problem raises a ScenarioError, several a :class:`ScenarioErrors` listing each (one line each,
    naming the key and the fix). With a ``cushion.curve``, ``k0`` and ``e`` are not required (the curve is the
    law): ``k0`` then defaults to the curve's first slope and ``e`` to 0 (the automatic steps' main-body estimate)."""
    if not isinstance(data, Mapping):
        raise ScenarioError("scenario: expected a table of sections")
    problems: list[str] = []

    def attempt(check, *args):
        try:
            return check(*args)
        except ScenarioErrors as exc:
            problems.extend(exc.problems)
        except ScenarioError as exc:
            problems.append(str(exc))
        return None

    for key in data:
        if key not in _SECTIONS and key not in _TOP_KEYS and key not in _FREE_TABLES:
            problems.append(f"unknown key '{key}'{_suggest(key)}")
    sections = {}
    for section, cls in _SECTIONS.items():
        table = data.get(section, {} if section in _OPTIONAL_SECTIONS else None)
        if table is None:
            missing = sorted(_required(cls))
            problems.append(f"missing section [{section}] (needs {', '.join(f'{section}.{m}' for m in missing)})")
            continue
        if not isinstance(table, Mapping):
            problems.append(f"{section}: expected a table, got {table!r}")
            continue
        types = {f.name: f.type for f in fields(cls) if f.name not in _DERIVED or section != "cushion"}
        complete = True  # every key known, present and valid: the section can be built
        for key in table:
            if key not in types and not (section == "cushion" and key in _DERIVED):
                problems.append(f"unknown key '{section}.{key}'{_suggest(f'{section}.{key}')}")
                complete = False
        required = _required(cls) - ({"k0", "e"} if section == "cushion" and table.get("curve") else set())
        for key in sorted(required):
            if key not in table:
                problems.append(f"missing key '{section}.{key}': add it to the scenario file or pass --set "
                                f"{section}.{key}=VALUE")
                complete = False
        kwargs = {}
        for k, v in table.items():
            if k in types and k not in _DERIVED:
                value = attempt(_coerce, f"{section}.{k}", v, types[k])
                choices = _KEY_CHOICES.get(f"{section}.{k}")
                if value is not None and choices and value not in choices:
                    problems.append(f"{section}.{k}: must be one of {', '.join(choices)}, got {value!r}")
                    value = None
                if value is None:
                    complete = False
                kwargs[k] = value
        if section == "beam":  # the section's own keys, whatever else of the beam is wrong
            problems.extend(_shape_problems(kwargs))
        if section == "cushion" and complete:
            table_rows = attempt(_curve_table, table, source)
            if table_rows is None:
                complete = False
            kwargs["curve_table"] = table_rows or ()
            if table_rows:  # the curve is the law; k0 (its first slope) and e only feed the estimates
                (x0, f0), (x1, f1) = table_rows[0], table_rows[1]
                kwargs.setdefault("k0", (f1 - f0) / (x1 - x0) if f1 > f0 else 1.0)
                kwargs.setdefault("e", 0.0)
        if complete:
            sections[section] = cls(**kwargs)
    beam = sections.get("beam")
    if beam is not None and beam.damping_ratio >= 1:
        problems.append(f"beam.damping_ratio: {beam.damping_ratio:g} is not a structural damping ratio "
                        "(use a fraction below 1, e.g. 0.02 for 2 %)")
    if "excitation" in sections and "drop" in sections:
        attempt(_check_excitation, sections["excitation"], sections["drop"])
    if len(sections) == len(_SECTIONS) and not problems:  # proportions between inputs mean something only once
        attempt(_check_proportions, sections["main_body"], sections["cushion"], beam, sections["excitation"],
                sections["drop"])  # each input is right
    coupling = attempt(_coerce, "coupling", data.get("coupling", "two-way"), "str")
    if coupling is not None and coupling not in COUPLING_MODES:
        problems.append(f"coupling: must be one of {', '.join(COUPLING_MODES)}, got {coupling!r}")
    engines = data.get("engines", {})
    if not isinstance(engines, Mapping) or not all(isinstance(v, Mapping) for v in engines.values()):
        problems.append("engines: expected tables [engines.NAME] of settings")
    tolerances = data.get("tolerances", {})
    if not isinstance(tolerances, Mapping):
        problems.append("tolerances: expected a table")
    else:
        attempt(_check_tolerances, tolerances)
    acceptance = attempt(parse_acceptance, data.get("acceptance", {}))
    uncertain = data.get("uncertain", {})
    if not isinstance(uncertain, Mapping):
        problems.append('uncertain: expected a table of KEY = { dist = "...", ... }')
    elif uncertain:
        from .uncertain import parse_uncertain

        attempt(parse_uncertain, uncertain)  # ScenarioErrors naming the key
    scenario_name = attempt(_coerce, "name", data.get("name", name), "str")
    if scenario_name is not None and not NAME_PATTERN.fullmatch(scenario_name):
        problems.append(f"name: {scenario_name!r} is not a scenario name (letters, digits, _ and - only; it names "
                        "the report files): rename the file or set name = \"...\"")
    description = attempt(_coerce, "description", data.get("description", ""), "str")
    group = attempt(_coerce, "group", data.get("group", ""), "str")
    if problems:
        _raise(problems)
    return Scenario(
        name=scenario_name,
        coupling=coupling,
        description=description,
        group=group,
        engines=MappingProxyType({k: MappingProxyType(dict(v)) for k, v in engines.items()}),
        tolerances=MappingProxyType(_freeze(tolerances)),
        acceptance=MappingProxyType(_freeze(acceptance)),
        uncertain=MappingProxyType(_freeze(uncertain)),
        source=source,
        **sections,
    )


def _raise(problems: list[str]) -> None:
    """One problem: a ScenarioError; several: a :class:`ScenarioErrors` holding each (in the file's order, once)."""
    problems = list(dict.fromkeys(problems))
    if len(problems) == 1:
        raise ScenarioError(problems[0])
    raise ScenarioErrors(problems)


def parse_acceptance(table: Any) -> dict[str, dict[str, float]]:
    """The ``[acceptance]`` table: per compared channel, ``rel`` (a fraction of the reference's peak magnitude:
    0.01 is 1 %) and optional ``abs`` (a fixed amount in the channel's SI unit: m, m/s², Pa; default 0), so the
    allowed deviation of the peak is ``rel * max|ref| + abs`` (``metrics.Tolerance``). Returns {channel: {"rel",
    "abs"}}; a bad table is one ``ScenarioError`` naming the key."""
    from .result import COMPARED

    if not isinstance(table, Mapping):
        raise ScenarioError("acceptance: expected tables [acceptance.CHANNEL] with rel (and abs), e.g. "
                            "[acceptance.root_stress] rel = 0.01")
    out = {}
    for channel, entry in table.items():
        key = f"acceptance.{channel}"
        if channel not in COMPARED:
            raise ScenarioError(f"{key}: not a compared channel; use one of {', '.join(COMPARED)}")
        if not isinstance(entry, Mapping):
            raise ScenarioError(f"{key}: expected a table with rel (and abs), e.g. [{key}] rel = 0.01")
        unknown = sorted(set(entry) - {"rel", "abs"})
        if unknown:
            raise ScenarioError(f"unknown key '{key}.{unknown[0]}': [{key}] takes rel (fraction of the peak) and "
                                "abs (in the channel's unit)")
        if "rel" not in entry:
            raise ScenarioError(f"missing key '{key}.rel': the requirement relative to the peak, e.g. rel = 0.01 "
                                "for 1 %")
        values = {}
        for name in ("rel", "abs"):
            value = entry.get(name, 0.0)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                    or value < 0:
                raise ScenarioError(f"{key}.{name}: expected a finite number >= 0, got {value!r}")
            values[name] = float(value)
        if values["rel"] >= 1:
            raise ScenarioError(f"{key}.rel: {values['rel']:g} is not a fraction below 1 (rel = 0.01 is 1 %)")
        if values["rel"] == 0 and values["abs"] == 0:
            raise ScenarioError(f"{key}: rel = 0 and abs = 0 can only be met exactly; give rel > 0 or abs > 0")
        out[channel] = values
    return out


def _check_proportions(main_body: MainBody, cushion: Cushion, beam: Beam, excitation: Excitation,
                       drop: Drop) -> None:
    """Bounds between inputs (each single input is bounded in :func:`_coerce`): one-line ScenarioError."""
    if beam.section == "rectangle" and beam.width > MAX_WIDTH_RATIO * beam.length:
        raise ScenarioError(f"beam.width: {beam.width:g} m is more than {MAX_WIDTH_RATIO:g} times beam.length "
                            f"({beam.length:g} m): that is a clamped plate, not a cantilever strip; give the strip's "
                            "width across the bending plane")
    if not excitation.prescribed and cushion.damping > 0:
        if cushion.curve_table:  # k0 is unused with a curve: the curve's stiffest segment (the most lenient)
            table = np.asarray(cushion.curve_table, dtype=float)
            stiffness = float(np.max(np.diff(table[:, 1]) / np.diff(table[:, 0])))
        else:  # the cubic law's tangent k0 + 3 e y^2 where it has stored the drop's energy (its stiffest in the
            # impact: a pure cubic, k0 = 0, is not refused for any damping)
            energy = main_body.mass * drop.gravity * drop.height
            if cushion.e > 0:
                y2 = (math.sqrt(cushion.k0**2 / 4 + cushion.e * energy) - cushion.k0 / 2) / (cushion.e / 2)
            else:
                y2 = 2 * energy / cushion.k0 if cushion.k0 > 0 else 0.0
            stiffness = cushion.k0 + 3 * cushion.e * y2
        ratio = cushion.damping / (2.0 * math.sqrt(stiffness * main_body.mass)) if stiffness > 0 else 0.0
        if not ratio <= MAX_CUSHION_DAMPING_RATIO:
            raise ScenarioError(f"cushion.damping: {cushion.damping:g} N s/m is {ratio:.3g} times the cushion's "
                                f"critical damping 2 sqrt(k m1) (at most {MAX_CUSHION_DAMPING_RATIO:g}: the cushion "
                                "would be a rigid dashpot); real cushions are 0.05-1 times critical")


def _check_tolerances(tolerances: Mapping) -> None:
    """``[tolerances.ENGINE.CHANNEL]`` values (``rel``, ``abs_frac``) are finite numbers >= 0, never booleans
    (TOML's ``true`` would otherwise be read as 1.0 by ``float``); the structure is checked by
    ``crossval.compare.claim_for``."""
    for engine, channels in tolerances.items():
        if not isinstance(channels, Mapping):
            raise ScenarioError(f"tolerances.{engine}: expected tables [tolerances.{engine}.CHANNEL] with keys rel "
                                "and/or abs_frac")
        for channel, entry in channels.items():
            if not isinstance(entry, Mapping):
                raise ScenarioError(f"tolerances.{engine}.{channel}: expected a table with keys rel and/or abs_frac")
            for name, value in entry.items():
                if name not in ("rel", "abs_frac"):
                    raise ScenarioError(f"unknown key 'tolerances.{engine}.{channel}.{name}': a claim takes rel "
                                        "and/or abs_frac")
                # a bool is never a number (and TOML's true would be read as 1.0, a 100 % claim)
                if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
                        or value < 0:
                    raise ScenarioError(f"tolerances.{engine}.{channel}.{name}: expected a finite number >= 0 "
                                        f"(e.g. 0.01 for 1 %), got {value!r}")


def _check_excitation(excitation: Excitation, drop: Drop) -> None:
    if excitation.kind not in EXCITATION_KINDS:
        raise ScenarioError(f"excitation.kind: must be one of {', '.join(EXCITATION_KINDS)}, got {excitation.kind!r}")
    if not excitation.prescribed:
        if excitation.peak or excitation.duration:
            raise ScenarioError("excitation.peak: a drop's shock comes from its cushion; set excitation.kind = "
                                "\"half-sine\" to prescribe a pulse, or remove excitation.peak/duration")
        return
    for key in ("peak", "duration"):
        if getattr(excitation, key) <= 0:
            raise ScenarioError(f"excitation.{key}: a {excitation.kind} pulse needs excitation.{key} > 0 "
                                f"(got {getattr(excitation, key)!r})")
    if excitation.duration > drop.duration:
        raise ScenarioError(f"excitation.duration: the pulse ({excitation.duration:g} s) is longer than the window "
                            f"drop.duration = {drop.duration:g} s; lengthen drop.duration")
    if drop.gravity_during_impact:
        raise ScenarioError("drop.gravity_during_impact: a prescribed pulse is the main body's whole acceleration "
                            "(the beam is weightless, as in free fall); set it to false")


#: keys computed at load time, never written by a user
_DERIVED = {"curve_table"}


def _curve_table(table: Mapping, source: str) -> tuple:
    """The measured cushion curve of ``cushion.curve`` (or the already-loaded ``curve_table``), validated.

    ``curve_table`` is derived (the rows of the file ``curve`` names, kept so that a copy of a scenario, e.g.
    :meth:`Scenario.with_overrides` or a process pool's pickle, does not read the file again); a scenario file or
    ``--set`` cannot give it (:func:`load`, :func:`known_keys`), but code may (``from_dict``), so it is checked as
    a loaded file's rows are."""
    rows = table.get("curve_table")
    if rows is not None and not (isinstance(rows, (list, tuple)) and not rows):
        where = "cushion.curve_table"
        if not isinstance(rows, (list, tuple)):
            raise ScenarioError(f"{where}: expected rows (compression [m], force [N]), got a {type(rows).__name__}")
        out = []
        for number, row in enumerate(rows, 1):
            if not isinstance(row, (list, tuple, np.ndarray)) or len(row) != 2 \
                    or not all(isinstance(v, (int, float, np.number)) and not isinstance(v, (bool, np.bool_))
                               for v in row):
                raise ScenarioError(f"{where}: row {number}: expected two numbers (compression [m], force [N])")
            values = tuple(float(v) for v in row)
            if not all(math.isfinite(v) for v in values):
                raise ScenarioError(f"{where}: row {number}: expected two finite numbers")
            out.append(values)
        return _check_curve_rows(out, where)
    path_text = table.get("curve", "")
    if not path_text:
        return ()
    if not isinstance(path_text, str):
        raise ScenarioError(f"cushion.curve: expected the path of a CSV file, got {path_text!r}")
    path = Path(path_text)
    if not path.is_absolute():
        path = (Path(source).parent if source else Path.cwd()) / path
    return load_curve(path)


def _read_regular(path: Path, what: str, limit: int = MAX_FILE_BYTES) -> bytes:
    """The bytes of ``path`` if it is a regular file of at most ``limit`` bytes, else one-line ScenarioError.

    Opened non-blocking (a FIFO would block the open until a writer comes) and checked on the open descriptor
    (``fstat``: no race between the check and the read), so a FIFO, a device (``/dev/zero``, ``/dev/full``), a
    folder or a socket is refused at once, and at most ``limit + 1`` bytes are ever read."""
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_BINARY", 0)
    try:
        fd = os.open(path, flags)
    except (OSError, ValueError) as exc:  # ValueError: a NUL in the path
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise ScenarioError(f"{what} {path}: cannot read: {reason}") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            kind = "a folder" if stat.S_ISDIR(info.st_mode) else "a FIFO" if stat.S_ISFIFO(info.st_mode) else \
                "a device" if stat.S_ISCHR(info.st_mode) or stat.S_ISBLK(info.st_mode) else "not a regular file"
            raise ScenarioError(f"{what} {path}: is {kind}, not a regular file; give the path of a file")
        if info.st_size > limit:
            raise ScenarioError(f"{what} {path}: {info.st_size} bytes is more than the {limit // 2**20} MB read; "
                                "give a smaller file")
        if hasattr(os, "set_blocking"):
            os.set_blocking(fd, True)
        chunks, size = [], 0
        while size <= limit:
            chunk = os.read(fd, min(1 << 20, limit + 1 - size))
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as exc:
        raise ScenarioError(f"{what} {path}: cannot read: {exc.strerror or exc}") from None
    finally:
        os.close(fd)
    if size > limit:  # grew while read
        raise ScenarioError(f"{what} {path}: more than the {limit // 2**20} MB read; give a smaller file")
    return b"".join(chunks)


def _text(data: bytes, what: str, path: Path) -> str:
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{what} {path}: not UTF-8 text (byte {exc.start}); save it as UTF-8") from None


def load_curve(path: Path) -> tuple:
    """Rows (compression [m], force [N]) of a CSV, ``#`` comments and one header line allowed; (0, 0) prepended
    when absent. One-line ScenarioError for a table that is unreadable, unsorted, non-monotone or negative.

    A line that cannot be read is named by its number and what was expected, never quoted: ``cushion.curve`` may
    name any file the user can read (``--set cushion.curve=/etc/passwd``), and its content does not belong in an
    error message, a log or a CI transcript; the line number is enough to find it in the user's own editor."""
    where = f"cushion.curve {path}"
    lines = _text(_read_regular(path, "cushion.curve"), "cushion.curve", path).splitlines()
    rows = []
    header_seen = False
    for number, line in enumerate(lines, 1):
        text = line.split("#", 1)[0].strip()
        if not text:
            continue
        cells = [c.strip() for c in text.replace(";", ",").split(",")]
        try:
            values = [float(c) for c in cells]
        except ValueError:
            if not rows and not header_seen:
                header_seen = True
                continue  # a header line (the first line with content)
            raise ScenarioError(f"{where}: line {number} is not two numbers: expected compression [m], force [N] "
                                f"separated by a comma (got {len(cells)} cell(s), not all numbers)") from None
        header_seen = True
        if len(values) != 2 or not all(math.isfinite(v) for v in values):
            raise ScenarioError(f"{where}: line {number}: expected compression,force (two finite numbers), got "
                                f"{len(values)} value(s)" + ("" if len(values) != 2 else ", not all finite"))
        rows.append(tuple(values))
    return _check_curve_rows(rows, where)


def _check_curve_rows(rows: list, where: str) -> tuple:
    """(0, 0) prepended when absent; the rows checked: sorted, monotone, non-negative."""
    rows = list(rows)
    if rows and rows[0][0] != 0.0:
        rows.insert(0, (0.0, 0.0))
    if len(rows) < 2:
        raise ScenarioError(f"{where}: needs at least one point beyond zero compression")
    if rows[0][1] != 0.0:
        raise ScenarioError(f"{where}: the force at zero compression must be 0, got {rows[0][1]:g}")
    for (x0, f0), (x1, f1) in zip(rows, rows[1:]):
        if x1 < 0 or f1 < 0:
            raise ScenarioError(f"{where}: negative value at compression {x1:g}: compression and force are >= 0")
        if x1 <= x0:
            raise ScenarioError(f"{where}: compressions must increase strictly ({x0:g} then {x1:g})")
        if f1 < f0:
            raise ScenarioError(f"{where}: the force must not fall with compression ({f0:g} N at {x0:g} m, "
                                f"{f1:g} N at {x1:g} m)")
    return tuple(rows)


def _rebuild(data: dict, name: str, source: str) -> Scenario:
    return from_dict(data, name=name, source=source)


def _freeze(table: Mapping) -> dict:
    return {k: MappingProxyType(_freeze(v)) if isinstance(v, Mapping) else v for k, v in table.items()}


def to_dict(scenario: Scenario) -> dict:
    """Nested plain-dict form of a scenario (inverse of :func:`from_dict`)."""
    out: dict[str, Any] = {
        "name": scenario.name, "description": scenario.description, "group": scenario.group,
        "coupling": scenario.coupling,
    }
    for section in _SECTIONS:
        out[section] = dataclasses.asdict(getattr(scenario, section))
    out["engines"] = {k: dict(v) for k, v in scenario.engines.items()}
    out["tolerances"] = _thaw(scenario.tolerances)
    out["acceptance"] = _thaw(scenario.acceptance)
    out["uncertain"] = _thaw(scenario.uncertain)
    return out


def _thaw(table: Mapping) -> dict:
    return {k: _thaw(v) if isinstance(v, Mapping) else v for k, v in table.items()}


#: keys of :func:`to_dict` that describe a scenario or judge its results but never change a drop's numbers
_NOT_CONTENT = ("name", "description", "group", "tolerances", "acceptance", "uncertain")


def content(scenario: Scenario) -> dict:
    """What decides a scenario's drops, as plain JSON types: :func:`to_dict` after ``extends`` and overrides, with
    the measured cushion curve's rows (``cushion.curve_table``, the content of the CSV file ``cushion.curve``
    names), without what only describes the file or judges results (name, description, group, tolerances,
    acceptance, uncertain) and without the curve's path (its content is in the table). The same drop, from
    whichever file or machine, has the same content."""
    from .result import jsonable

    data = {k: v for k, v in to_dict(scenario).items() if k not in _NOT_CONTENT}
    data["cushion"] = {k: v for k, v in data["cushion"].items() if k != "curve"}
    return jsonable(data)


def canonical_json(value: Any) -> str:
    """One text per value on every machine: plain JSON types (``result.jsonable``), keys sorted, no spaces, ASCII,
    floats as ``repr`` (exact: they read back to the same double), never locale-formatted."""
    from .result import jsonable

    return json.dumps(jsonable(value), sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=True)


def content_digest(scenario: Scenario) -> str:
    """sha256 (hex) of :func:`canonical_json` of :func:`content`: equal for equal drops, whatever their file."""
    return hashlib.sha256(canonical_json(content(scenario)).encode("ascii")).hexdigest()


def _merge(data: dict, overrides: Mapping[str, Any]) -> dict:
    data = _thaw(data)
    if "cushion.curve" in overrides and isinstance(data.get("cushion"), dict):
        data["cushion"].pop("curve_table", None)  # a new curve file is loaded, not the old table kept
    for dotted, value in overrides.items():
        parts = dotted.split(".")
        if dotted == "cushion.curve" and isinstance(value, str) and value:
            # a path typed on the command line (or given in code) is the user's, relative to the working
            # directory, not to the scenario file (a curve path written IN a scenario file stays relative to it)
            path = Path(value).expanduser()
            value = str(path if path.is_absolute() else Path.cwd() / path)
        free = parts[0] in _FREE_TABLES
        if not free and dotted not in known_keys():
            raise ScenarioError(f"unknown key '{dotted}'{_suggest(dotted)}")
        node = data
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ScenarioError(f"--set {dotted}: '{part}' is not a table")
        node[parts[-1]] = value
    return data


def parse_override(text: str) -> tuple[str, Any]:
    """Parse one ``key=value`` override; the value is read as a TOML value, else taken as a string."""
    if "=" not in text:
        raise ScenarioError(f"--set {text!r}: expected KEY=VALUE, e.g. --set beam.tip_mass=0.03")
    key, raw = (s.strip() for s in text.split("=", 1))
    if not key:
        raise ScenarioError(f"--set {text!r}: empty key")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except (tomllib.TOMLDecodeError, ValueError):  # ValueError: an integer of more than 4300 digits
        value = raw
    return key, value


def set_user_dirs(folders) -> None:
    """The folders of ``--models DIR`` (searched first); each must exist."""
    dirs = []
    for folder in folders or []:
        path = Path(folder).expanduser()
        if not path.is_dir():
            raise ScenarioError(f"--models {folder}: not a folder")
        dirs.append(_resolved(path, f"--models {folder}"))
    _USER_DIRS[:] = dirs


def search_dirs() -> list[tuple[str, Path]]:
    """(label, folder) in search order: ``--models`` folders, the working directory's ``models/``, the shipped."""
    out = [("--models", d) for d in _USER_DIRS]
    try:
        local = (Path.cwd() / "models").resolve()
    except (OSError, RuntimeError):  # a ./models symlink loop, or a working directory that was removed
        local = None
    if local is not None and local.is_dir() and local != MODELS_DIR.resolve():
        out.append(("local models/", local))
    out.append(("shipped", MODELS_DIR.resolve()))
    seen, unique = set(), []
    for label, folder in out:
        if folder not in seen:
            seen.add(folder)
            unique.append((label, folder))
    return unique


@dataclass(frozen=True)
class ScenarioFile:
    """One scenario file found on the search path."""

    name: str
    path: Path
    origin: str  #: "--models", "local models/" or "shipped"
    shadows: tuple = ()  #: files of the same name further down the search path, hidden by this one


def _toml_entries(folder: Path) -> tuple[list[Path], list[str]]:
    """The regular ``*.toml`` files of ``folder`` (symlinks to regular files included), sorted, and one line per
    entry skipped: a dangling symlink, a symlink loop, a folder, a FIFO or a device named ``*.toml`` (and a folder
    that cannot be listed) is never a scenario, and reading it would fail, block or never end."""
    try:
        entries = sorted(folder.glob("*.toml"))
    except OSError as exc:
        return [], [f"note: skipped {folder}: cannot be listed ({exc.strerror or exc})"]
    files, skipped = [], []
    for path in entries:
        try:
            regular = stat.S_ISREG(path.stat().st_mode)  # follows a symlink
            why = "not a regular file"
        except OSError as exc:  # dangling symlink (ENOENT), symlink loop (ELOOP), no permission
            regular, why = False, exc.strerror or str(exc)
        if regular:
            files.append(path)
        else:
            skipped.append(f"note: skipped {path}: {why} (not a scenario file)")
    return files, skipped


def _same_bytes(a: Path, b: Path) -> bool:
    try:
        return a.stat().st_size == b.stat().st_size and _read_regular(a, "scenario file") == \
            _read_regular(b, "scenario file")
    except (OSError, ScenarioError):  # unreadable or too large: not known to be a copy
        return False


def scenario_files() -> list[ScenarioFile]:
    """Every scenario name on the search path, first match winning, with what it shadows; sorted by name. Entries
    that are not regular files are left out (:func:`skipped_notes` names them)."""
    found: dict[str, list[tuple[str, Path]]] = {}
    for label, folder in search_dirs():
        for path in _toml_entries(folder)[0]:
            found.setdefault(path.stem, []).append((label, path))
    out = []
    for name, hits in sorted(found.items()):
        # a copy with the same bytes (the checkout's models/ beside the installed ones) hides nothing
        shadows = tuple(p for _, p in hits[1:] if not _same_bytes(hits[0][1], p))
        out.append(ScenarioFile(name, hits[0][1], hits[0][0], shadows))
    return out


def skipped_notes() -> list[str]:
    """One line per ``*.toml`` entry on the search path that is not a regular file (left out of the listing)."""
    return [line for _, folder in search_dirs() for line in _toml_entries(folder)[1]]


def scenario_path(name_or_path: str, skip: Path | None = None) -> Path:
    """Resolve a scenario name on the search path (first match, ``skip`` excluded) or a path to a TOML file."""
    path = Path(name_or_path).expanduser()
    if path.suffix == ".toml" or len(path.parts) > 1 or path.exists():
        if not path.is_file():  # False for a dangling symlink or a symlink loop too
            if path.exists():  # a folder, a FIFO or a device
                raise ScenarioError(f"scenario file {path}: not a regular file; give the path of a TOML file")
            raise ScenarioError(f"scenario file not found: {path}")
        return _resolved(path, "scenario file")
    for _, folder in search_dirs():
        candidate = folder / f"{name_or_path}.toml"
        if candidate.is_file() and (skip is None or _resolved(candidate, "scenario file") != skip):
            return _resolved(candidate, "scenario file")
    names = list_scenarios()
    close = difflib.get_close_matches(name_or_path, names, n=1)
    hint = f" (did you mean '{close[0]}'?)" if close else f"; known: {', '.join(names)}"
    raise ScenarioError(f"unknown scenario '{name_or_path}'{hint}")


def _read(path: Path) -> dict:
    text = _text(_read_regular(path, "scenario file"), "scenario file", path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: malformed TOML: {exc}") from None
    cushion = data.get("cushion")
    if isinstance(cushion, Mapping) and "curve_table" in cushion:
        raise ScenarioError(f"{path}: cushion.curve_table is computed from cushion.curve, not an input; give "
                            "cushion.curve = \"your_curve.csv\" (rows compression [m], force [N])")
    return data


def _resolved(path: Path, where: str) -> Path:
    """``path.resolve()`` with a symlink loop (RuntimeError before Python 3.13, OSError after) as a ScenarioError."""
    try:
        return path.resolve()
    except (OSError, RuntimeError) as exc:
        raise ScenarioError(f"{where}: cannot resolve {path}: {exc}") from None


def _chain_text(chain) -> str:
    """``a -> b -> ... -> y -> z``: a chain of files by stem, its middle elided when long (one line)."""
    names = [p.stem for p in chain]
    if len(names) > 8:
        names = names[:3] + [f"... ({len(names) - 6} more)"] + names[-3:]
    return " -> ".join(names)


#: keys that describe a file itself and are not inherited through ``extends``
_OWN_KEYS = ("name", "description", "group", "extends")


def _resolve_extends(path: Path) -> dict:
    """The file's data with its ``extends`` chain merged in (parents first); cycles (by resolved path: a symlink to
    a file of the chain is the same file), chains longer than :data:`MAX_EXTENDS_DEPTH`, missing parents and
    symlink loops fail with one line naming the chain. Iterative: no recursion to exhaust."""
    path = _resolved(path, str(path))
    chain: list[Path] = []
    layers: list[dict] = []
    while True:
        if path in chain:
            raise ScenarioError(f"{chain[0]}: extends: cycle {_chain_text(chain + [path])}; remove one of the "
                                "extends keys")
        if len(chain) >= MAX_EXTENDS_DEPTH:
            raise ScenarioError(f"{chain[0]}: extends: a chain of more than {MAX_EXTENDS_DEPTH} files "
                                f"({_chain_text(chain + [path])}); extend the scenario you need directly")
        chain.append(path)
        data = _read(path)
        layers.append(data)
        parent = data.get("extends")
        if parent is None:
            break
        if not isinstance(parent, str) or not parent:
            raise ScenarioError(f"{path}: extends: expected a scenario name or a TOML path, got {parent!r}")
        if parent.endswith(".toml") or "/" in parent:
            parent_path = _resolved(path.parent / parent, f"{path}: extends")
            if not parent_path.is_file():
                raise ScenarioError(f"{path}: extends: file not found: {parent_path}")
        else:
            try:
                parent_path = scenario_path(parent, skip=path)
            except ScenarioError as exc:
                raise ScenarioError(f"{path}: extends: {exc}") from None
        path = parent_path
    merged = layers[-1]
    for data in reversed(layers[:-1]):
        inherited = {k: v for k, v in merged.items() if k not in _OWN_KEYS}
        merged = _deep_merge(inherited, {k: v for k, v in data.items() if k != "extends"})
    return merged


def _deep_merge(base: Mapping, top: Mapping) -> dict:
    out = {k: _thaw(v) if isinstance(v, Mapping) else v for k, v in base.items()}
    for key, value in top.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = _deep_merge(out[key], value)
        else:
            out[key] = value
    return out


def load(name_or_path: str, overrides: Mapping[str, Any] | None = None) -> Scenario:
    """Load a scenario by name (search path, see the module docstring) or path, apply overrides, validate."""
    path = scenario_path(name_or_path)
    data = _resolve_extends(path)
    if overrides:
        data = _merge(data, overrides)
    return from_dict(data, name=path.stem, source=str(path))


def unused_keys(scn: Scenario) -> list[str]:
    """One note per key the scenario's own file sets (not what it inherits through ``extends``) that its model does
    not use, naming the key and why: ``k0``/``e`` beside a curve, ``extrapolate`` without one, the cushion and the
    drop height under a prescribed pulse (a pulse's keys in a drop are an error: from_dict). The run goes on:
    each is a warning, not an error (another model of the same file may need the key)."""
    if not scn.source:
        return []
    own = _read(Path(scn.source))
    cushion = own.get("cushion") if isinstance(own.get("cushion"), Mapping) else {}
    drop = own.get("drop") if isinstance(own.get("drop"), Mapping) else {}
    notes = []
    if scn.excitation.prescribed:
        for key in cushion:
            notes.append(f"cushion.{key}: not used under a prescribed pulse (excitation.kind = "
                         f"\"{scn.excitation.kind}\": the pulse drives the main body, no cushion)")
        if "height" in drop:
            notes.append("drop.height: not used under a prescribed pulse (its velocity change is the pulse's)")
    else:
        if scn.cushion.curve:
            notes += [f"cushion.{key}: not used with a curve (the curve is the law)" for key in ("k0", "e")
                      if key in cushion]
        elif "extrapolate" in cushion:
            notes.append("cushion.extrapolate: not used without a cushion.curve (the cubic law holds everywhere)")
    return notes


def shadow_notes() -> list[str]:
    """One line per scenario name found in more than one place on the search path, then one per ``*.toml`` entry
    that is not a regular file and is left out (:func:`skipped_notes`)."""
    return [f"note: scenario {f.name} from {f.origin} ({f.path}) shadows {', '.join(map(str, f.shadows))}"
            for f in scenario_files() if f.shadows] + skipped_notes()


def list_scenarios() -> list[str]:
    """Names of the scenarios on the search path (shipped, local, ``--models``)."""
    return [f.name for f in scenario_files()]


def shipped_scenarios() -> list[str]:
    """Names of the scenarios shipped with the package."""
    return [p.stem for p in _toml_entries(MODELS_DIR)[0]]


__all__ = [
    "Beam", "Cushion", "Drop", "MainBody", "Scenario", "from_dict", "to_dict", "load",
    "list_scenarios", "shipped_scenarios", "scenario_files", "set_user_dirs", "parse_override", "scenario_path",
    "known_keys", "content", "content_digest", "canonical_json", "skipped_notes", "load_curve",
]
