"""The engine protocol: what an engine declares about itself and the one ``run`` every engine goes through.

An engine is one module holding one :class:`Engine` subclass plus one registration line (the built-in list in
``crossval/engines/__init__.py``, or an entry point in the group ``crossval.engines`` for a third-party package).
Everything the rest of crossval needs to know about an engine travels with that class:

- ``name``, ``description``;
- ``SETTINGS``: each setting's default (whose type is the setting's type), a one-line meaning, allowed values;
- ``LADDERS``: what "finer" means for the convergence study (``"quick"`` and ``"full"`` lists of overrides);
- ``TOLERANCES``: the accuracy the engine claims per compared channel, each with the reason for its number (shown
  as held or broken beside the verdict, which is taken at the user's requirement: ``crossval.compare``);
- ``CAPABILITIES``: beam kinematics (``linear`` or ``large-rotation``), the channels it provides, whether it has
  natural frequencies and along-beam profiles, whether it is a reference solver, which simulator package runs it,
  and the scenario features (:data:`FEATURES`) it models, with the one-line reason for each it does not:
  ``Engine.supports(scenario)`` answers from these without running anything;
- ``versions()``: the package versions behind its numbers.

Optional hooks are declared, not probed: :class:`ExportsModel` (``export_model``, a simulator-native model file)
and :class:`BenchmarkExtras` (``benchmark_extras``, speed figures for ``crossval bench``) are runtime-checkable
protocols; modal analysis is ``CAPABILITIES.modes``; ``plan`` and ``cost`` return None when not estimated.
``crossval.testing.check_engine(EngineClass)`` checks a (third-party) engine against this protocol.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Protocol, Sequence, runtime_checkable

import numpy as np

from ..errors import CrossvalError, EngineFailure, SettingsError, UnsupportedScenario
from ..metrics import Tolerance, lift_off_time
from ..result import CHANNELS, Profiles, TimeHistory, jsonable
from ..scenario import Scenario
from ..shock import half_sine

KINEMATICS = ("linear", "large-rotation")

#: scenario features an engine may not model (``Capabilities.features``) -> what each is, for the default reason
FEATURES = {
    "cushion-curve": "a measured cushion curve (cushion.curve)",
    "cushion-damping": "a viscous cushion (cushion.damping)",
    "unilateral-contact": "a unilateral cushion (cushion.contact = unilateral)",
    "beam-damping": "beam damping (beam.damping_ratio)",
    "prescribed-pulse": "a prescribed pulse (excitation.kind)",
    "one-way": "one-way coupling (coupling = one-way)",
    "gravity-during-impact": "gravity during the impact (drop.gravity_during_impact)",
}


def scenario_features(scenario: Scenario) -> tuple[str, ...]:
    """The :data:`FEATURES` the model of ``scenario`` uses, in that order; under a prescribed pulse the cushion is
    not part of the model, so its features are not used."""
    cushion, prescribed = scenario.cushion, scenario.excitation.prescribed
    used = {
        "cushion-curve": not prescribed and not cushion.is_cubic,
        "cushion-damping": not prescribed and bool(cushion.damping),
        "unilateral-contact": not prescribed and cushion.contact == "unilateral",
        "beam-damping": bool(scenario.beam.damping_ratio),
        "prescribed-pulse": prescribed,
        "one-way": scenario.coupling == "one-way",
        "gravity-during-impact": bool(scenario.drop.gravity_during_impact),
    }
    return tuple(f for f in FEATURES if used[f])

#: one-way coupling (paper eq. 36) in a multibody simulator, which has no "ignore this reaction" switch: the main
#: body's mass and the cushion law are both multiplied by this, so ``y1_tt = -F / m1 - R / (factor m1)``; the
#: beam's reaction R (a ~0.2 % effect at factor 1) drops to ~2e-7 while the beam still feels the base motion
ONE_WAY_MASS_FACTOR = 1e4


def main_body_factor(scenario: Scenario) -> float:
    """Scale on a simulator's main-body mass and cushion law: 1 (two-way) or ``ONE_WAY_MASS_FACTOR`` (one-way, and
    a prescribed pulse, which is the one-way main body driven by a known force)."""
    return ONE_WAY_MASS_FACTOR if scenario.one_way else 1.0


def pulse_push(scenario: Scenario):
    """``F(t)``, the upward push on a simulator's main body that makes it follow a prescribed pulse, in the sense of
    a cushion force (``m y1_tt = -F``): ``A sin(pi t / T)`` on the pulse, 0 after.  ``A`` is the main body's whole
    inertia, the scaled main body plus the beam and tip mass it carries, times the peak: the rigid motion is then
    the pulse exactly and only the beam's elastic reaction is left over, ~1e-7 of it through the scaled main body
    (as for one-way coupling)."""
    beam, excitation = scenario.beam, scenario.excitation
    amplitude = (main_body_factor(scenario) * scenario.main_body.mass + beam.beam_mass + beam.tip_mass) * excitation.peak
    duration = excitation.duration

    def push(t: float) -> float:
        return half_sine(float(t), amplitude, duration)

    push.amplitude = amplitude
    return push


def slide_force(scenario: Scenario):
    """The generalized force on a simulator's main-body slide (its coordinate y1, downward), ``law(y1, y1_t, t)``
    (scalars or arrays): ``-F`` of :meth:`Cushion.force` scaled by :func:`main_body_factor`, a measured curve
    continued linearly beyond its end (the run is failed afterwards by :func:`check_curve_range`: an exception
    cannot cross a simulator's C stack), or the prescribed pulse ``-F(t)`` of :func:`pulse_push`."""
    if scenario.excitation.prescribed:
        push = pulse_push(scenario)

        def law(y1, velocity, t):
            return -np.vectorize(push, otypes=[float])(t) if np.ndim(t) else -push(float(t))

        return law
    cushion, factor = scenario.cushion, main_body_factor(scenario)
    continued = dataclasses.replace(cushion, extrapolate="linear") if not cushion.is_cubic else cushion

    def law(y1, velocity, t=0.0):
        return -factor * continued.force(y1, velocity)

    return law


def check_curve_range(scenario: Scenario, main_disp) -> None:
    """A measured curve compressed beyond its end fails the run (:func:`slide_force` continued it linearly)."""
    cushion = scenario.cushion
    if cushion.is_cubic or cushion.extrapolate == "linear" or scenario.excitation.prescribed:
        return
    y = np.asarray(main_disp)
    deepest = float(y.max() if cushion.contact == "unilateral" else np.max(np.abs(y)))
    cushion.force(deepest)  # raises CushionRangeError naming the compression


#: the output sampling every simulator's defaults were measured at on the shipped drops (500 samples per first
#: beam period of the paper's beam, 5000 in its 0.05 s window)
MEASURED_SAMPLE_PERIOD = 1e-5


def sample_period(scenario: Scenario, settings: Mapping[str, Any]) -> float:
    """The requested output sampling [s] of a simulator: the ``sample_period`` setting, or for ``"auto"``
    :data:`MEASURED_SAMPLE_PERIOD` held in samples per beam and main-body period outside the shipped drops' periods
    (``crossval.engines.scaling.held_step``): 1e-5 s leaves a 1 mm replica's 0.5 ms window 50 samples."""
    from .scaling import held_step

    value = settings["sample_period"]
    return held_step(MEASURED_SAMPLE_PERIOD, scenario) if value == "auto" else float(value)


def whole_samples(scenario: Scenario, target_step: float, period: float) -> tuple[float, int, int]:
    """(step [s], steps per sample, number of samples) of a fixed-step simulator sampled every ``period``: the
    step at most ``target_step``, shortened so whole samples of whole steps end on the window."""
    every = max(1, int(round(period / target_step)))
    intervals = max(1, math.ceil(scenario.drop.duration / (every * target_step) - 1e-9))
    return scenario.drop.duration / (intervals * every), every, intervals + 1


@dataclass(frozen=True)
class RunPlan:
    """What a run will cost, estimated from the settings before it starts (checked against :data:`LIMITS`)."""

    steps: float  #: time steps
    unknowns: int  #: state size (degrees of freedom)
    samples: float  #: stored output samples
    memory_bytes: float  #: peak memory the run will allocate for its state history and output
    step_s: float  #: the time step [s]
    sample_s: float  #: the output sample spacing [s]


#: resource limits of one run; the CLI's --max-steps / --max-memory raise them. 2e7 steps is ~3 min of the
#: cheapest engine (fem, ~7 µs per step); 4 GiB is a sixth of this 24 GiB machine
LIMITS = {"steps": 2e7, "memory_bytes": 4 * 2**30}
#: a history needs this many samples in the window to have a meaningful peak (the comparator's time base, the
#: ISO rating and the peak all degrade below it: 100 samples is 0.5 ms at the 0.05 s window)
MIN_SAMPLES = 100
#: the step must resolve the beam's first period by this many steps, or no beam peak means anything
MIN_STEPS_PER_BEAM_PERIOD = 20
#: and a prescribed pulse's duration by this many: an explicit engine samples the pulse's force at each step's
#: start, so at 20 steps its impulse is off by ~(pi / 20)^2 / 12 = 0.2 % (and a pulse inside one step is lost)
MIN_STEPS_PER_PULSE = 20


def set_limits(steps: float | None = None, memory_bytes: float | None = None) -> None:
    """Raise (or lower) the per-run limits (``--max-steps``, ``--max-memory``)."""
    if steps is not None:
        if not (steps > 0 and np.isfinite(steps)):
            raise CrossvalError(f"--max-steps: must be a positive number, got {steps!r}")
        LIMITS["steps"] = float(steps)
    if memory_bytes is not None:
        if not (memory_bytes > 0 and np.isfinite(memory_bytes)):
            raise CrossvalError(f"--max-memory: must be a positive number of bytes, got {memory_bytes!r}")
        LIMITS["memory_bytes"] = float(memory_bytes)


def check_plan(engine: str, plan: RunPlan, scenario: Scenario, step_key: str) -> None:
    """Refuse (SettingsError, one line naming the setting, the estimate and the limit) a run that cannot finish,
    cannot fit, or cannot mean anything: too many steps, too much memory, a step longer than a beam period / 20
    or a prescribed pulse / 20, fewer than :data:`MIN_SAMPLES` samples in the window."""
    from ..reference.modes import analytic_frequencies

    duration = scenario.drop.duration
    if plan.steps > LIMITS["steps"]:
        raise SettingsError(f"{engine}.{step_key}: {plan.step_s:.3g} s over {duration:g} s is {plan.steps:.3g} steps, "
                            f"more than the limit {LIMITS['steps']:.3g}; use a larger step or raise --max-steps")
    if plan.memory_bytes > LIMITS["memory_bytes"]:
        raise SettingsError(f"{engine}: this run would need ~{plan.memory_bytes / 2**30:.3g} GiB ({plan.steps:.3g} "
                            f"steps x {plan.unknowns} unknowns), more than the limit "
                            f"{LIMITS['memory_bytes'] / 2**30:.3g} GiB; shorten drop.duration or raise --max-memory")
    period = 1.0 / analytic_frequencies(scenario.beam, 1)[0]
    if plan.step_s > period / MIN_STEPS_PER_BEAM_PERIOD:
        raise SettingsError(f"{engine}.{step_key}: {plan.step_s:.3g} s does not resolve the first beam period "
                            f"({period:.3g} s) by {MIN_STEPS_PER_BEAM_PERIOD} steps; use <= "
                            f"{period / MIN_STEPS_PER_BEAM_PERIOD:.2g} s")
    pulse = scenario.excitation
    if pulse.prescribed and plan.step_s > pulse.duration / MIN_STEPS_PER_PULSE:
        raise SettingsError(f"{engine}.{step_key}: {plan.step_s:.3g} s does not resolve the {pulse.duration:.3g} s "
                            f"pulse (excitation.duration) by {MIN_STEPS_PER_PULSE} steps; use <= "
                            f"{pulse.duration / MIN_STEPS_PER_PULSE:.2g} s or a longer pulse")
    if duration / plan.sample_s < MIN_SAMPLES:
        raise SettingsError(f"{engine}: {duration / plan.sample_s:.0f} output samples in the {duration:g} s window "
                            f"(sample spacing {plan.sample_s:.3g} s); at least {MIN_SAMPLES} are needed for a peak: "
                            f"use a smaller step or sample period")


#: the setting that holds every engine's time step [s] (a number, or "auto": :meth:`Engine.time_step`)
STEP_SETTING = "dt"
#: settings an older crossval named otherwise: refused with the new name, never silently taken
RENAMED_SETTINGS = {"timestep": STEP_SETTING, "step": STEP_SETTING}


@dataclass(frozen=True)
class Setting:
    """One engine setting: its default (the default's type is the setting's type) and what it means."""

    default: Any
    meaning: str  #: one line, shown by ``crossval list --settings`` and in errors
    choices: tuple = ()  #: allowed values of a string setting (empty: any)
    minimum: int = 1  #: smallest allowed value of an integer setting
    affects_results: bool = True  #: False for output-only settings (what is stored, not what is computed)

    def coerce(self, where: str, value: Any) -> Any:
        """``value`` checked and converted to the setting's type, or a SettingsError naming ``where``."""
        default = self.default
        if default == "auto" and not self.choices:  # a positive number, or "auto" = chosen from the physics
            if value == "auto":
                return value
            return Setting(1.0, self.meaning).coerce(where, value)
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise SettingsError(f"{where}: expected true or false, got {value!r}")
            return value
        if isinstance(default, int):
            if isinstance(value, bool) or not isinstance(value, int) and not (
                    isinstance(value, float) and value.is_integer()):
                raise SettingsError(f"{where}: expected an integer, got {value!r}")
            if int(value) < self.minimum:
                raise SettingsError(f"{where}: must be an integer >= {self.minimum}, got {value!r}")
            return int(value)
        if isinstance(default, float):
            try:  # math, not numpy: an integer beyond 64 bits is an object to numpy; beyond ~1e308 overflows
                finite = not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)
            except OverflowError:
                finite = False
            if not finite:
                shown = f"an integer of {value.bit_length()} bits" if isinstance(value, int) else repr(value)
                raise SettingsError(f"{where}: expected a finite number, got {shown}")
            if value <= 0:
                raise SettingsError(f"{where}: must be > 0, got {value!r}")
            return float(value)
        if not isinstance(value, str):
            raise SettingsError(f"{where}: expected a string, got {value!r}")
        if self.choices and value not in self.choices:
            raise SettingsError(f"{where}: must be one of {', '.join(map(str, self.choices))}, got {value!r}")
        return value


@dataclass(frozen=True)
class Capabilities:
    """What an engine can do; the comparator, the studies and the report ask this, never the engine's name."""

    kinematics: str  #: "linear" (small deflection) or "large-rotation" (geometrically nonlinear beam)
    channels: tuple = tuple(CHANNELS)  #: the channels it provides; the others are shown as "not provided"
    modes: bool = False  #: natural frequencies of the clamped beam (``Engine.modes``)
    profiles: bool = False  #: along-beam profiles (paper Fig. 4) with the ``profile_every`` setting
    reference: bool = False  #: a reference solver: other engines of its kinematics are judged against it
    simulator: str = ""  #: the simulator package that runs the model ("" for crossval's own solvers)
    #: the scenario features (:data:`FEATURES`) it models; a scenario using another one is "not supported"
    features: tuple = tuple(FEATURES)
    #: feature it does not model -> the one-line reason shown as "not supported" (default: names the feature)
    refusals: Mapping[str, str] = field(default_factory=dict, hash=False)
    #: the engine that solves this engine's own discrete model exactly (e.g. ``chain-exact`` for a hinge chain), so
    #: its error against its reference splits into the model's discretisation (that engine against the reference)
    #: and its integration (this engine against that one); "" if none
    exact_model: str = ""
    #: the settings that make the discrete model (same names in both engines): the split holds where they agree
    model_settings: tuple = ()

    def __post_init__(self):
        if self.kinematics not in KINEMATICS:
            raise ValueError(f"kinematics must be one of {KINEMATICS}, got {self.kinematics!r}")
        unknown = set(self.channels) - set(CHANNELS)
        if unknown:
            raise ValueError(f"unknown channels {sorted(unknown)}; known: {', '.join(CHANNELS)}")
        unknown = (set(self.features) | set(self.refusals)) - set(FEATURES)
        if unknown:
            raise ValueError(f"unknown scenario features {sorted(unknown)}; known: {', '.join(FEATURES)}")
        both = set(self.features) & set(self.refusals)
        if both:
            raise ValueError(f"features {sorted(both)} are declared both modelled and refused")

    def refusal(self, engine: str, scenario: Scenario) -> str:
        """Why ``engine`` (declaring these capabilities) does not model ``scenario``, in one line, or "" if it does:
        the first feature of :func:`scenario_features` it lacks. ``Engine.supports`` answers from it and an
        engine's run-time refusal raises it, so the two cannot drift."""
        for feature in scenario_features(scenario):
            if feature not in self.features:
                return self.refusals.get(feature) or f"{engine}: does not model {FEATURES[feature]}"
        return ""


def lacking(*features: str) -> tuple:
    """:data:`FEATURES` less ``features`` (a ``Capabilities.features`` that refuses these)."""
    return tuple(f for f in FEATURES if f not in features)


@runtime_checkable
class ExportsModel(Protocol):
    """An engine that writes its model in its simulator's own format (the report links it)."""

    def export_model(self, scenario: Scenario, folder) -> list[Path]:
        """Write the model of ``scenario`` at the default settings into ``folder``; the paths written."""


@runtime_checkable
class BenchmarkExtras(Protocol):
    """An engine with speed figures beyond its wall time per drop (``crossval bench``)."""

    def benchmark_extras(self, scenario: Scenario) -> dict[str, float]:
        """Named speed figures (e.g. µs per step) of ``scenario`` at the default settings."""


class Engine:
    """Base class of every engine; subclasses declare the class attributes below and implement ``_run``."""

    name: str = ""
    description: str = ""
    SETTINGS: Mapping[str, Setting] = {}
    #: "quick" and "full" lists of settings overrides, coarse to fine; the defaults are always added as a rung
    LADDERS: Mapping[str, list] = {}
    #: compared channel -> claimed accuracy against the reference of the engine's kinematics (never the verdict)
    TOLERANCES: Mapping[str, Tolerance] = {}
    CAPABILITIES: Capabilities = Capabilities("linear")
    #: compared channel -> the paper's own published agreement of this method with its FEM (only the paper's methods)
    PAPER_AGREEMENT: Mapping[str, float] = {}
    #: median wall time per baseline drop [s] the benchmark compares against (None: no target)
    BENCH_TARGET_S: float | None = None
    #: rough wall time [s] of a baseline drop at the defaults, for scheduling only: ``all`` weighs each task by it
    #: times the scenario's window and starts the longest first (never a result, nor the benchmark's target)
    COST_HINT_S: float = 0.1
    #: relative floor of a reference peak's numerical uncertainty (round-off; ``crossval.uncertainty``)
    PEAK_REL_FLOOR: float = 1e-12
    #: envelope (``crossval.validity.envelope_quantities``) on which the defaults were shown to converge: by default
    #: the span of the shipped scenarios, on which tests/test_engines.py checks every engine's claims
    VALIDATED: Mapping[str, tuple[float, float]] = {
        "tip_mass_ratio": (0.45, 1.81), "slenderness": (33.0, 100.1), "frequency_ratio": (2.3, 16.1)}

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        cls.DEFAULTS = {key: setting.default for key, setting in cls.SETTINGS.items()}

    # ------------------------------------------------------------------------------------ declarations
    def availability(self) -> tuple[bool, str]:
        """(True, version text) if the engine can run here, else (False, reason)."""
        return True, "in-house"

    def versions(self) -> dict[str, str]:
        """Package versions behind this engine's numbers."""
        import scipy

        from .. import __version__

        return {"crossval": __version__, "numpy": np.__version__, "scipy": scipy.__version__}

    def supports(self, scenario: Scenario) -> tuple[bool, str]:
        """(True, "") if the engine models every feature ``scenario`` uses, else (False, the one-line reason);
        from the declared ``CAPABILITIES`` alone, nothing is run."""
        reason = self.CAPABILITIES.refusal(self.name, scenario)
        return not reason, reason

    def tolerance(self, channel: str) -> Tolerance:
        """Claimed accuracy on ``channel`` (compared channels are declared; main-body ones are informative)."""
        return self.TOLERANCES.get(channel, INFORMATIVE_TOLERANCE)

    # ------------------------------------------------------------------------------------------ settings
    def resolve_settings(self, scenario: Scenario, overrides: Mapping[str, Any] | None = None) -> dict:
        """Defaults, then the scenario's ``[engines.NAME]`` table, then ``overrides``; validated (the scenario
        first: what no engine can represent is refused before any setting is looked at)."""
        from ..reference.limits import check_representable  # the modal solvers (scipy) load on first use

        check_representable(scenario)
        settings = dict(self.DEFAULTS)
        for source in (scenario.engine_settings(self.name), overrides or {}):
            for key, value in source.items():
                if key in RENAMED_SETTINGS and RENAMED_SETTINGS[key] in self.SETTINGS:
                    new = RENAMED_SETTINGS[key]
                    raise SettingsError(f"{self.name}: the setting '{key}' is called '{new}' now (every engine's "
                                        f"time step is {new}); write {new} = {value!r}")
                if key not in self.SETTINGS:
                    close = difflib.get_close_matches(key, list(self.SETTINGS), n=1)
                    hint = f" (did you mean '{close[0]}'?)" if close else f"; known: {', '.join(self.SETTINGS)}"
                    raise SettingsError(f"{self.name}: unknown setting '{key}'{hint}")
                settings[key] = self.SETTINGS[key].coerce(f"{self.name}.{key}", value)
        self.validate(scenario, settings)
        return settings

    def validate(self, scenario: Scenario, settings: dict) -> None:
        """Raise SettingsError for unusable settings (e.g. an unstable step). Override as needed; engines that
        declare :meth:`plan` call ``super().validate`` to have it checked against :data:`LIMITS`."""
        plan = self.run_plan(scenario, settings)
        if plan is not None:
            check_plan(self.name, plan, scenario, STEP_SETTING)

    # ------------------------------------------------------------------------------------------ time step
    def time_step(self, scenario: Scenario, settings: Mapping[str, Any]) -> float:
        """The time step [s] a run at ``settings`` asks for: the ``dt`` setting, or for ``"auto"`` the engine's
        :meth:`auto_time_step` (the one place ``"auto"`` becomes a number). The step a run actually took (after
        rounding to whole steps over the window, or a simulator's own choice) is its result's ``TimeHistory.dt``."""
        dt = settings[STEP_SETTING]
        return float(self.auto_time_step(scenario, settings)) if dt == "auto" else float(dt)

    def auto_time_step(self, scenario: Scenario, settings: Mapping[str, Any]) -> float:
        """The automatic step [s] for the scenario's physics (engines with a ``dt = "auto"`` default say how)."""
        raise SettingsError(f"{self.name}: no automatic time step; give {STEP_SETTING} in seconds")

    def plan(self, scenario: Scenario, settings: dict) -> RunPlan | None:
        """Steps, state size, stored samples and the bytes of the arrays a run stores, before it starts; None: not
        estimated."""
        return None

    #: a run's measured peak memory over its plan's count of stored bytes (``tracemalloc``'s peak of the run's
    #: allocations over ``plan().memory_bytes``: solver temporaries, the history's copies); measured per engine on
    #: 0.1-0.4 s windows of two scenarios, stable within 5 %, and rounded up (tests/test_memory_plan.py)
    MEMORY_FACTOR: float = 1.0

    def run_plan(self, scenario: Scenario, settings: dict) -> RunPlan | None:
        """:meth:`plan` with its memory scaled to the run's peak (:data:`MEMORY_FACTOR`): what the limits check."""
        plan = self.plan(scenario, settings)
        if plan is None:
            return None
        return dataclasses.replace(plan, memory_bytes=plan.memory_bytes * self.MEMORY_FACTOR)

    # ---------------------------------------------------------------------------------------------- run
    def run(self, scenario: Scenario, overrides: Mapping[str, Any] | None = None) -> TimeHistory:
        """Resolve settings, run, check the result is finite; the returned history carries its provenance."""
        ok, reason = self.availability()
        if not ok:
            raise EngineFailure(f"{self.name} is not available: {reason}")
        ok, reason = self.supports(scenario)
        if not ok:
            raise UnsupportedScenario(reason)
        settings = self.resolve_settings(scenario, overrides)
        entry = _cache_key(self, scenario, settings)
        if entry is not None:
            kept = _cached(entry, scenario)
            if kept is not None:
                return kept
        start = time.perf_counter()
        result = self._run(scenario, settings)
        wall = time.perf_counter() - start
        if not result.is_finite():
            raise EngineFailure(f"{self.name}: result holds NaN or inf (diverged)")
        missing = set(self.CAPABILITIES.channels) - set(result.channels)
        if missing:
            raise EngineFailure(f"{self.name}: declared channels {sorted(missing)} missing from its result")
        final = dataclasses.replace(result, settings={**settings, **result.settings},
                                    versions={**self.versions(), **result.versions}, wall_time_s=wall)
        if entry is not None:
            _keep(entry, final)
        return final

    # ------------------------------------------------------------------------------------------ batches
    def batchable(self, settings: Mapping[str, Any]) -> bool:
        """Whether :meth:`run_batch` runs drops at these settings faster than one after another (a study then
        hands it many at once); False by default."""
        return False

    def shared_steps(self, scenarios: Sequence[Scenario], settings: Mapping[str, Any],
                     quantum: int | None) -> np.ndarray | None:
        """Steps [s] the members of a batch may share, the window cut into a multiple of ``quantum`` steps, each
        at least as fine as the member's own (fewer distinct systems for a batched scheme); None (the default, and
        for ``quantum=None``): each member at its own step."""
        return None

    def run_batch(self, scenarios: Sequence[Scenario], settings: Mapping[str, Any] | None = None,
                  channels: Sequence[str] | None = None, step_quantum: int | None = None) -> dict:
        """The peaks of many drops, each as :meth:`run` gives it, refusals and failures included: one member's
        does not stop the others (the protocol every study uses; an engine with a batched scheme overrides it).

        Returns ``channels``; ``value`` and ``time`` (members x channels: each signed peak and its time);
        ``dt_used``; ``rebound_time`` (when the main body first lifts off, inf if never; NaN unless ``main_disp``
        is a channel); ``error`` (one string per member, "" if it ran) and ``settings`` (each member's resolved
        settings with what the run reported, {} where it failed). ``step_quantum``: see :meth:`shared_steps`.
        By default one run after another (:func:`one_by_one`)."""
        scenarios = list(scenarios)
        steps = self.shared_steps(scenarios, dict(settings or {}), step_quantum) if step_quantum else None
        return one_by_one(self, scenarios, settings, channels, steps)

    def modes(self, scenario: Scenario, overrides: Mapping[str, Any] | None = None, count: int = 5) -> np.ndarray:
        """Natural bending frequencies [Hz] of the clamped critical component (main body fixed)."""
        ok, reason = self.availability()
        if not ok:
            raise EngineFailure(f"{self.name} is not available: {reason}")
        if not self.CAPABILITIES.modes:
            raise CrossvalError(f"{self.name}: modal analysis is not implemented for this engine")
        if count < 1:
            raise CrossvalError(f"--count: must be >= 1, got {count}")
        frequencies = np.asarray(self._modes(scenario, self.resolve_settings(scenario, overrides), count), dtype=float)
        if frequencies.size < count:
            raise CrossvalError(f"--count: {count} modes asked, {self.name} at these settings has {frequencies.size}; "
                                "ask fewer or refine the model")
        return frequencies

    def cost(self, scenario: Scenario, settings: dict) -> float | None:
        """Deterministic work of one run (time steps x unknowns) for choosing the cheapest setting; None: the
        studies fall back to wall time."""
        return None

    def validity_warnings(self, scenario: Scenario, settings: dict, result: TimeHistory) -> list:
        """Engine-specific validity warnings of a result (``crossval.result.ValidityWarning``); none by default."""
        return []

    # ------------------------------------------------------------------------- reference solvers only
    #: formal order of the peaks when mesh and step are refined together (solution verification, GCI)
    FORMAL_ORDER: float | None = None

    def converged_settings(self, scenario: Scenario) -> dict:
        """A reference solver's settings for a converged solution (the studies' reference)."""
        raise CrossvalError(f"{self.name} is not a reference solver")

    def refinement_levels(self, scenario: Scenario, settings: dict) -> list[tuple[dict, float]]:
        """A reference solver's three systematically coarsened settings, finest (``settings``) first, each with its
        representative spacing relative to the finest (1, r21, r21 r32): mesh and step together. An engine whose
        coarser levels leave the asymptotic range may return two levels finer than ``settings`` and ``settings``
        last instead, spacings relative to it (1 / (r21 r32), 1 / r32, 1): ``crossval.uncertainty.run_uncertainty``,
        the run's distance from the finer levels plus their GCI."""
        raise CrossvalError(f"{self.name} is not a reference solver")

    def _run(self, scenario: Scenario, settings: dict) -> TimeHistory:  # pragma: no cover - protocol
        raise NotImplementedError

    def _modes(self, scenario: Scenario, settings: dict, count: int) -> np.ndarray:  # pragma: no cover
        raise NotImplementedError


# ---------------------------------------------------------------------------------------------- result cache
def _cache_key(engine: Engine, scenario: Scenario, settings: Mapping[str, Any]) -> str | None:
    """The result cache's key of this run (``crossval.cache``), or None: no cache in use, or settings that do not
    survive JSON (then the run is not kept)."""
    from .. import cache
    from ..scenario import canonical_json, content

    if cache.folder() is None:
        return None
    return cache.key(canonical_json({"engine": engine.name, "scenario": content(scenario),
                                     "settings": dict(settings), "versions": engine.versions()}))


def _keep(entry: str, result: TimeHistory) -> None:
    """Keep ``result`` under ``entry``, if all of it reads back as it is (plain JSON settings)."""
    from .. import cache

    meta = {"engine": result.engine, "settings": dict(result.settings), "versions": dict(result.versions),
            "wall_time_s": result.wall_time_s, "notes": list(result.notes)}
    if json.loads(json.dumps(jsonable(meta))) != meta:
        return
    arrays = {"time": result.time, **{f"channel:{k}": v for k, v in result.channels.items()}}
    if result.profiles is not None:
        arrays.update({f"profile:{f.name}": getattr(result.profiles, f.name)
                       for f in dataclasses.fields(result.profiles)})
    cache.store(entry, arrays, meta)


def _cached(entry: str, scenario: Scenario) -> TimeHistory | None:
    """The kept run of ``entry`` as this scenario's history, or None."""
    from .. import cache

    found = cache.load(entry)
    if found is None:
        return None
    arrays, meta = found
    try:
        channels = {name.split(":", 1)[1]: values for name, values in arrays.items() if name.startswith("channel:")}
        profile = {name.split(":", 1)[1]: values for name, values in arrays.items() if name.startswith("profile:")}
        return TimeHistory(time=arrays["time"], channels=channels, engine=meta["engine"], scenario=scenario.name,
                           settings=meta["settings"], versions=meta["versions"], wall_time_s=meta["wall_time_s"],
                           notes=tuple(meta["notes"]), profiles=Profiles(**profile) if profile else None)
    except (KeyError, ValueError, TypeError):  # an entry of another layout: recomputed
        return None


def one_by_one(engine: Engine, scenarios: Sequence[Scenario], settings: Mapping[str, Any] | None = None,
               channels: Sequence[str] | None = None, steps: Sequence[float] | None = None) -> dict:
    """:meth:`Engine.run_batch`'s result by one :meth:`Engine.run` per member (at ``steps[i]`` where given)."""
    names = list(channels or engine.CAPABILITIES.channels)
    count = len(scenarios)
    value, when = np.full((count, len(names)), np.nan), np.full((count, len(names)), np.nan)
    used, rebound = np.full(count, np.nan), np.full(count, np.nan)
    errors, used_settings = [""] * count, [{} for _ in range(count)]
    for i, scn in enumerate(scenarios):
        run_settings = dict(settings or {})
        if steps is not None:
            run_settings[STEP_SETTING] = float(steps[i])
        try:
            result = engine.run(scn, run_settings)
        except Exception as exc:  # one drop failing does not stop the others
            errors[i] = f"{type(exc).__name__}: {exc}"
            continue
        for c, name in enumerate(names):
            peak = result.peak(name)
            value[i, c], when[i, c] = peak.value, peak.time
        used[i] = result.dt
        used_settings[i] = jsonable(dict(result.settings))
        if "main_disp" in names:
            rebound[i] = lift_off_time(result.time, result["main_disp"])
    return {"channels": names, "value": value, "time": when, "dt_used": used, "rebound_time": rebound,
            "error": errors, "settings": used_settings}


#: main-body channels are not verdicts; their comparison is shown for information with this band
INFORMATIVE_TOLERANCE = Tolerance(0.01, 0.0, "main-body channels are informative, not verdicts")
