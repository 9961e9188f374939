"""What every hinge-chain simulator shares: the chain's settings, the name of its exact model, the channels of its
samples and, for those at a fixed step, the step plan and the refusal of an unstable step.

The chain itself (links, masses, the stiffness rules, the channels' formulas, its exact equations of motion) is
``crossval/reference/chain.py``; each simulator builds it in its own way (``mujoco/chain.py``, ``drake.py``,
``pybullet.py``, ``dart.py``) and ``chain_exact.py`` solves it exactly, so a chain simulator's error splits into
the chain's discretisation and the simulator's integration (``Capabilities.exact_model``).
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from ..errors import SettingsError
from ..reference import chain as chain_model
from ..reference.common import rayleigh_beta
from ..result import TimeHistory
from ..scenario import Scenario
from .base import STEP_SETTING, RunPlan, Setting, check_curve_range, sample_period, whole_samples

#: the engine that solves a hinge chain exactly, and the settings that make the chain (the same names everywhere)
EXACT_MODEL = "chain-exact"
MODEL_SETTINGS = ("links", "stiffness_rule", "rotary_inertia")

#: the settings of the chain (every hinge-chain engine's, with these meanings)
CHAIN_SETTINGS = {
    "links": Setting(10, "number of rigid links N", minimum=2),
    "stiffness_rule": Setting("f1f2-matched", "hinge springs: " + " | ".join(chain_model.STIFFNESS_RULES),
                              choices=chain_model.STIFFNESS_RULES),
    "rotary_inertia": Setting(False, "add rho I h (Rayleigh, not Euler-Bernoulli); the f1/f1f2 rules "
                                     "recalibrate it away"),
}
#: a chain's refinement ladders in links (``Engine.LADDERS``): the quick one, and the rungs the full one starts with
QUICK_LINKS = [{"links": n} for n in (4, 6, 14)]
FULL_LINKS = [{"links": n} for n in (4, 5, 6, 8, 12, 14, 20)]
#: a simulator's output sampling
SAMPLE_SETTING = Setting("auto", "output sampling [s]; auto: 1e-5 s, held in samples per period outside the "
                                 "shipped drops' periods")


def calibration_of(scenario: Scenario, settings: Mapping[str, Any]) -> chain_model.Calibration:
    """The springs of the chain the settings name."""
    return chain_model.calibrate(scenario.beam, settings["links"], settings["stiffness_rule"],
                                 settings["rotary_inertia"])


def chain_history(engine: str, scenario: Scenario, settings: Mapping[str, Any], time: np.ndarray,
                  state: np.ndarray, accel: np.ndarray, used: Mapping[str, Any], note: str) -> TimeHistory:
    """The history of a chain simulator's samples: ``state`` rows ``(y1, theta_1..N, y1_t, theta_t)`` and the
    physical accelerations ``accel`` (``y1_tt, theta_tt``) at ``time``; the channels by
    ``reference.chain.chain_channels``, the clamp torque from the calibration's springs and damping (its share of
    the tendons included); a measured curve compressed past its end fails the run here."""
    check_curve_range(scenario, state[:, 0])
    calibration = calibration_of(scenario, settings)
    nv, h = settings["links"] + 1, scenario.beam.length / settings["links"]
    angle, rate = state[:, 1:nv], state[:, nv + 1:]
    clamp = chain_model.stiffness_matrix(calibration)[0]  # the clamp hinge's row: its springs and tendons
    channels = chain_model.chain_channels(scenario.beam, {
        "y1": state[:, 0], "y1_acc": accel[:, 0], "angle": angle, "rate": rate, "accel": accel[:, 1:],
        "tip": -h * np.sum(np.sin(np.cumsum(angle, axis=1)), axis=1),
        "clamp_torque": -(angle @ clamp) - rayleigh_beta(scenario.beam) * (rate @ clamp)})
    return TimeHistory(time=time, channels=channels, engine=engine, scenario=scenario.name,
                       settings={"stiffness_scale": calibration.scale,
                                 "mode_corrections": list(calibration.tendon_stiffness), **used},
                       notes=[f"{settings['links']} links, stiffness rule {calibration.rule} (scale "
                              f"{calibration.scale:.6f}), {note}"])


class FixedStepChain:
    """What a hinge-chain simulator at a fixed step shares (mixed in before :class:`Engine`): the step plan (whole
    samples of whole steps), the run plan and cost, and the refusal of a step at or beyond its explicit limit.  The
    engine gives :meth:`explicit_limit` (None: its scheme has none) and :attr:`LIMIT_WHY`."""

    #: what makes the limit explicit, for the refusal's message (e.g. "springs are explicit in its update")
    LIMIT_WHY = ""

    def explicit_limit(self, scenario: Scenario, settings: Mapping[str, Any]) -> float | None:  # pragma: no cover
        raise NotImplementedError

    def step_plan(self, scenario: Scenario, settings: Mapping[str, Any]) -> tuple[float, int, int]:
        return whole_samples(scenario, self.time_step(scenario, settings), sample_period(scenario, settings))

    def stable_timestep(self, scenario: Scenario, settings: Mapping[str, Any]) -> float | None:
        return self.explicit_limit(scenario, settings)

    def validate(self, scenario: Scenario, settings: dict) -> None:
        """Refuse a step at or beyond the explicit limit of the chain's stiffest mode, then the run plan."""
        step, limit = self.step_plan(scenario, settings)[0], self.explicit_limit(scenario, settings)
        if limit is not None and step >= limit:
            raise SettingsError(f"{self.name}.{STEP_SETTING} = {step:.3g} s is unstable with {settings['links']} "
                                f"links: the explicit limit of its stiffest mode is {limit:.3g} s ({self.LIMIT_WHY}); "
                                "lower the step or use fewer links")
        super().validate(scenario, settings)

    def plan(self, scenario: Scenario, settings: dict) -> RunPlan:
        step, every, samples = self.step_plan(scenario, settings)
        nv = settings["links"] + 1
        return RunPlan(scenario.drop.duration / step, nv, samples, samples * 8 * (3 * nv + 5), step, step * every)

    def cost(self, scenario: Scenario, settings: dict) -> float:
        return scenario.drop.duration / self.step_plan(scenario, settings)[0] * (settings["links"] + 1)
