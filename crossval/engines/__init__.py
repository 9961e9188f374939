"""Engine registry: the built-in engines and those advertised under the entry-point group ``crossval.engines``.

An engine is one module with one :class:`~crossval.engines.base.Engine` subclass (the protocol is in
``base.py``) plus one registration: a line in :data:`BUILTIN` or, for a third-party package, an entry point::

    [project.entry-points."crossval.engines"]
    my-engine = "my_package.my_module:MyEngine"

Engine modules import their simulator package (mujoco, exudyn) themselves, so a missing package disables that
engine only. ``get(name)`` returns an engine instance; ``available()`` says which can run. The choice of the
reference solver of each beam kinematics (:data:`REFERENCES`) is the one place outside an engine's module that
names an engine.
"""

from __future__ import annotations

import difflib
import functools
import importlib
import sys
import traceback
from dataclasses import dataclass
from importlib import metadata
from typing import Any, Mapping

from ..errors import CrossvalError, EngineFailure, SettingsError, UnsupportedScenario
from ..result import TimeHistory
from ..scenario import Scenario
from .base import (FEATURES, BenchmarkExtras, Capabilities, Engine, ExportsModel, Setting,  # noqa: F401
                   scenario_features)  # (the protocol, re-exported)

#: engine name -> "module:Class"; this order is the report's order
BUILTIN: dict[str, str] = {
    "fem": "crossval.engines.fem:FemEngine",
    "fem-nl": "crossval.engines.fem_nl:FemNlEngine",
    "ifdm": "crossval.engines.ifdm:IfdmEngine",
    "mujoco": "crossval.engines.mujoco.chain:MujocoEngine",
    "mujoco-native": "crossval.engines.mujoco.native:NativeEngine",
    "mujoco-flex": "crossval.engines.mujoco.flex:FlexEngine",
    "drake": "crossval.engines.drake:DrakeEngine",
    "drake-discrete": "crossval.engines.drake:DrakeDiscreteEngine",
    "pybullet": "crossval.engines.pybullet:PybulletEngine",
    "dart": "crossval.engines.dart:DartEngine",
    "chain-exact": "crossval.engines.chain_exact:ChainExactEngine",
    "exudyn": "crossval.engines.exudyn.cable:ExudynEngine",
    "exudyn-gebeam": "crossval.engines.exudyn.gebeam:ExudynGebeamEngine",
    "exudyn-modal": "crossval.engines.exudyn.modal:ExudynModalEngine",
}
ENTRY_POINT_GROUP = "crossval.engines"
#: beam kinematics -> the reference solver every engine of those kinematics is judged against
REFERENCES: dict[str, str] = {"linear": "fem", "large-rotation": "fem-nl"}
#: the reference of the paper's own comparisons (its Tables and Figs. 4-7 are linear)
PAPER_REFERENCE = REFERENCES["linear"]


@functools.lru_cache(maxsize=1)
def registry() -> dict[str, str]:
    """Built-in engines, then the entry points of installed packages (a built-in name cannot be taken over)."""
    out = dict(BUILTIN)
    try:
        points = metadata.entry_points(group=ENTRY_POINT_GROUP)
    except Exception as exc:  # a broken installed distribution must not take the built-in engines down
        print(f"warning: cannot read entry points {ENTRY_POINT_GROUP}: {exc}", file=sys.stderr)
        return out
    for point in sorted(points, key=lambda p: p.name):
        if point.name in out:
            print(f"warning: entry point {point.name} = {point.value} ignored: the name is a built-in engine",
                  file=sys.stderr)
            continue
        out[point.name] = point.value
    return out


def names() -> list[str]:
    return list(registry())


@functools.lru_cache(maxsize=None)
def get(name: str) -> Engine:
    """Engine instance by name; unknown names raise a CrossvalError with a suggestion."""
    table = registry()
    if name not in table:
        close = difflib.get_close_matches(name, list(table), n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise CrossvalError(f"unknown engine '{name}'{hint}; known: {', '.join(table)}")
    module_name, _, class_name = table[name].partition(":")
    try:
        engine = getattr(importlib.import_module(module_name), class_name)()
    except Exception as exc:  # ImportError, or a third-party module that fails on import
        return _Unavailable(name, f"cannot load {table[name]}: {type(exc).__name__}: {exc}")
    if engine.name != name:
        return _Unavailable(name, f"{table[name]} declares the name {engine.name!r}, registered as {name!r}")
    return engine


def available() -> dict[str, tuple[bool, str]]:
    """Engine name -> (available, version or reason)."""
    return {name: get(name).availability() for name in names()}


def reference_for(engine_name: str) -> str:
    """The reference engine an engine is judged against: the reference solver of its beam kinematics."""
    return REFERENCES[get(engine_name).CAPABILITIES.kinematics]


class _Unavailable(Engine):
    description = "(could not be loaded)"

    def __init__(self, name: str, reason: str):
        self.name, self.reason = name, reason

    def availability(self):
        return False, self.reason


@dataclass(frozen=True)
class RunOutcome:
    """A run that either produced a result or failed with a message (the report shows both)."""

    engine: str
    scenario: str
    result: TimeHistory | None = None
    error: str = ""
    unsupported: bool = False  #: the engine does not model a feature of the scenario (not a failure)

    @property
    def ok(self) -> bool:
        return self.result is not None


def run_safely(engine_name: str, scenario: Scenario, overrides: Mapping[str, Any] | None = None,
               settings_errors_fail: bool = False) -> RunOutcome:
    """Run one engine; an engine failure (or crash) becomes an outcome with an error, never an exception.

    Bad *input* (CrossvalError) is raised, as it is the user's to fix, unless ``settings_errors_fail``: then
    (in a batch run, where one engine's bad settings must not stop the others) it is that engine's failure.
    """
    try:
        engine = get(engine_name)
        if engine.availability()[0]:  # a feature it does not model is known from its declaration: nothing runs
            supported, reason = engine.supports(scenario)
            if not supported:
                return RunOutcome(engine_name, scenario.name, error=f"not supported: {reason}", unsupported=True)
        return RunOutcome(engine_name, scenario.name, result=engine.run(scenario, overrides))
    except UnsupportedScenario as exc:  # a refusal at run time (the declaration missed it)
        return RunOutcome(engine_name, scenario.name, error=f"not supported: {exc}", unsupported=True)
    except SettingsError as exc:
        if not settings_errors_fail:
            raise
        return RunOutcome(engine_name, scenario.name, error=f"settings refused: {exc}")
    except CrossvalError:
        raise
    except EngineFailure as exc:
        return RunOutcome(engine_name, scenario.name, error=str(exc))
    except MemoryError:
        return RunOutcome(engine_name, scenario.name, error="out of memory")
    except Exception as exc:  # an engine crash must not take the other engines down
        last = traceback.extract_tb(exc.__traceback__)[-1]
        return RunOutcome(engine_name, scenario.name,
                          error=f"{type(exc).__name__}: {exc} (at {last.filename.rsplit('/', 1)[-1]}:{last.lineno})")
