"""``mujoco-native``: the ``mujoco`` hinge chain with the cushion as MuJoCo's own polynomial spring, no callback.

Model.  The chain, its calibration (stiffness rules), the main body on the slide ``drop``, the step rule and the
channels are those of ``mujoco`` (:mod:`crossval.engines.mujoco.chain`, built by the same ``drop_spec``); only the
cushion differs.  MuJoCo 4.0.1's joint and tendon springs are polynomials: ``stiffness`` takes up to
``1 + mjNPOLY = 3`` coefficients ``(k, p1, p2)`` and the spring force is ``-x (k + p1 x + p2 x^2)``
(``jnt_stiffnesspoly``, ``tendon_stiffnesspoly`` in ``mjModel``), so ``stiffness = "k0 0 e"`` is the cushion
``-(k0 y1 + e y1^3)`` exactly:

- bilateral (the paper's Duffing law): the polynomial spring on the slide itself, ``x = y1`` (``springref`` 0);
- unilateral (the package leaves the floor): a fixed tendon ``cushion`` of length ``y1`` (coefficient 1 on the
  slide) with the dead band ``springlength = (-1e6, 0)``; MuJoCo's tendon spring stretch is ``length - upper``
  above the band, ``length - lower`` below it and exactly 0 inside, so the force is the law for ``y1 > 0`` and
  exactly 0 (not round-off) for ``y1 <= 0`` (``tests/test_mujoco_models.py`` reads ``qfrc_spring``).

Why it exists.  It is the same physics as ``mujoco`` through a different code path (passive forces instead of an
actuator bias and a global callback): no C compiler, no process-global cushion callback and its lock, and the
MJCF it exports is the whole model (it runs in MuJoCo's own viewer, or any MuJoCo tool, with the cushion active).

Agreement with ``mujoco`` (measured, default settings, every shipped scenario plus the baseline with one-way
coupling): the two differ only in the order MuJoCo sums the forces; the largest difference of any channel's whole
history, relative to that channel's peak, is 1.1e-11 (``tip_rel_acc`` of ``physical_drop``, after 0.8 s; that
channel is a sum of joint accelerations ~30 times its peak), 3e-13 for ``tip_rel_disp`` and < 2e-14 for
``main_disp``, ``main_acc`` and ``root_stress`` (``tests/test_mujoco_models.py`` asserts 1e-10 on three cases).
The same holds under ``rk4`` and ``implicitfast`` (measured 5e-12 at h = 2e-6 s).  Under ``discrete`` the two are
*not* the same model: ``discrete`` takes joint and tendon springs implicitly, so also this cushion, while
``mujoco``'s user bias stays explicit (measured: the histories differ by 1e-3 of their peaks at h = 2e-6 s).  The
accuracy against the reference is therefore ``mujoco``'s, and so are the tolerances below.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

from ...io import atomic_write_text
from ...result import TimeHistory
from ...scenario import Scenario
from ..base import lacking
from .chain import MujocoEngine, _calibration, _channels, _compile, _simulate, drop_spec, step_plan
from .common import NATIVE_SPRING_REFUSALS, cushion_installed, time_steps


class NativeEngine(MujocoEngine):
    """``mujoco``'s hinge chain with the cushion as MuJoCo's polynomial joint / dead-band tendon spring."""

    name = "mujoco-native"
    description = "MuJoCo: rigid-link chain with spring hinges, cushion as MuJoCo's polynomial spring (no callback)"
    SETTINGS = {key: value for key, value in MujocoEngine.SETTINGS.items() if key != "callback"}
    LADDERS = MujocoEngine.LADDERS
    #: the chain's own accuracy: this engine reproduces ``mujoco`` to round-off (<= 1.1e-11 of every channel's peak)
    TOLERANCES = MujocoEngine.TOLERANCES
    #: ``mujoco``'s, less what a polynomial spring cannot be: a measured curve or a viscous cushion
    CAPABILITIES = dataclasses.replace(MujocoEngine.CAPABILITIES, features=lacking(*NATIVE_SPRING_REFUSALS),
                                       refusals=NATIVE_SPRING_REFUSALS)
    BENCH_TARGET_S = MujocoEngine.BENCH_TARGET_S

    def _run(self, scenario: Scenario, settings: dict) -> TimeHistory:
        model = _compile(drop_spec(scenario, settings, cushion="native"))
        raw = _simulate(scenario, settings, model, engine=self.name)
        calibration = _calibration(scenario, settings)
        return TimeHistory(
            time=raw["time"], channels=_channels(scenario, raw), engine=self.name, scenario=scenario.name,
            settings={"stiffness_scale": calibration.scale, "mode_corrections": list(calibration.tendon_stiffness),
                      "dt_used": model.opt.timestep},
            notes=[f"{settings['links']} links, stiffness rule {calibration.rule} (scale {calibration.scale:.6f}), "
                   f"integrator {settings['integrator']}, h = {model.opt.timestep:.3g} s, cushion as MuJoCo's "
                   f"polynomial {'tendon' if scenario.cushion.contact == 'unilateral' else 'joint'} spring"],
        )

    def mjcf(self, scenario: Scenario, settings: dict | None = None) -> str:
        """MJCF text of the whole model (MuJoCo's writer, 6 significant digits): it runs alone, cushion active."""
        return drop_spec(scenario, self.resolve_settings(scenario, settings), cushion="native").to_xml()

    def export_model(self, scenario: Scenario, folder):
        """Write ``<folder>/<scenario>.mujoco-native.xml`` (default settings): the complete model, cushion included."""
        path = Path(folder) / f"{scenario.name}.mujoco-native.xml"
        atomic_write_text(path, self.mjcf(scenario))
        return [path]

    def benchmark_extras(self, scenario: Scenario) -> dict[str, float]:
        """Speed figures for ``crossval bench``: µs per step and wall per drop (no callback to compare)."""
        settings = self.resolve_settings(scenario)
        model = _compile(drop_spec(scenario, settings, cushion="native"))
        with cushion_installed(None):  # no callback: the native spring is the cushion
            best = time_steps(model, {"native": None}, repeats=5)["native"]
        start = time.perf_counter()
        self.run(scenario)
        return {"us_per_step": best * 1e6, "wall_per_drop_s": time.perf_counter() - start,
                "steps_per_drop": scenario.drop.duration / step_plan(scenario, settings)[0]}
