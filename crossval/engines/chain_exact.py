"""``chain-exact``: the MuJoCo engine's rigid-link chain solved exactly (``crossval/reference/chain.py``).

The same discrete model as ``mujoco`` (N rigid links on spring hinges, the same stiffness rules, tip mass, cushion,
beam damping ``beta K``, one-way factor), but its own Lagrangian equations of motion integrated by scipy to a
tolerance instead of a simulator's fixed step.  So a chain simulator's error against ``fem-nl`` splits: this
engine against ``fem-nl`` is the chain's discretisation, the simulator against this engine its time stepping
(tests/test_chain_exact.py).

Integration.  ``method`` "auto": DOP853 (explicit Runge-Kutta 8(5,3)), or Radau for a damped beam, at ``rtol`` =
1e-10 with ``atol`` = rtol times each state's expected size (``reference.chain.state_scale``).  Measured at 10
links (2-core machine, one drop alone; 35 us per evaluation of the equations of motion):

- hao_chen_2015 (undamped): DOP853 7.7 s, 9081 steps (mean 5.5 us), 150 k evaluations.  At this accuracy the
  chain's top modes (up to 80 kHz) are resolved anyway, so an implicit method buys no step: Radau took 38 k steps
  and 268 k evaluations; LSODA 123 k and BDF 99 k, but 1.5e-5 and 1.2e-5 off on the tip_rel_acc peak at the same
  rtol (DOP853 9.8e-7), and LSODA needs 447 k at rtol 1e-12 for 2.7e-7.
- damped_drop (zeta = 2 %): ``beta K`` overdamps the top modes (eigenvalues ``-beta omega^2``): stiff.  DOP853
  88 s (64 k steps, bound by stability), Radau 4.1 s (2655 steps, 19 k evaluations, 6 finite-difference
  Jacobians: an analytic one would save ~130 of the 19 k evaluations, so there is none).

Numerical uncertainty, rtol 1e-10 against 1e-12, relative on the peaks (tip_rel_disp, tip_rel_acc, root_stress):
hao_chen_2015 (DOP853) 2.1e-13, 9.8e-7, 4.2e-10 (rtol 1e-9: 1.0e-5 on tip_rel_acc); damped_drop (Radau) 4.6e-11,
3.6e-11, 4.8e-11.  tests/test_chain_exact.py holds rtol / 100 within :data:`RTOL_UNCERTAINTY` on the baseline.
MuJoCo's rk4 at dt = 2.5e-7 s is within 5.2e-9 of it on every peak (the same model, a different integrator).
Its u_num by the GCI (``refinement_levels``: rtol / 100, rtol / 10 and the run's rtol, order 1 in rtol; reported by
``crossval run SCENARIO --engine chain-exact``, not in ``all``, where it would add ~2.7 runs' time to every
scenario): hao_chen_2015 2.1e-7, 6.0e-6, 4.7e-7 relative, mostly the sampled peaks' deficit against their
between-sample peaks; tests/test_chain_exact.py checks it covers the distance to that rk4 run.

Kinks.  A prescribed pulse's force has a kink at its end (its whole slope drops to zero): the window is integrated
in two pieces split there, so no step straddles it and the first step after it starts fresh.  A unilateral
cushion's lift-off (``F = k0 y1 + e y1^3 -> 0`` at ``y1 = 0``, continuous, its slope jumping by ``k0``) and a
viscous one's ``max(0, .)`` are left to the step control, which shortens the step around them like around any
loss of smoothness: an event would relocate the restart but change no equation (not measured against one).

Against fem-nl (the chain's discretisation at 10 links, defaults, relative peak errors): hao_chen_2015 -0.068 %,
+0.054 %, +0.003 %; worst over the shipped scenarios 0.096 % (tip_mass_10g), 0.159 % (damped_drop), 0.108 %
(shock_half_sine) on tip_rel_disp, tip_rel_acc, root_stress.  Wall per drop (defaults, alone): 6-9 s on the
0.05 s drops, ~50 s tabulated_cushion (PCHIP per evaluation), ~140 s physical_drop (0.8 s window).

``dt_used`` is the mean accepted step (window / steps); the run's settings also report ``method_used``, ``steps``
and ``nfev``.
"""

from __future__ import annotations

import math

from ..metrics import Tolerance
from ..reference import chain as solver
from ..reference.modes import analytic_frequencies
from ..result import TimeHistory
from .base import (MIN_SAMPLES, Capabilities, Engine, RunPlan, Setting, check_curve_range, main_body_factor,
                   sample_period, slide_force)
from .hinge_chain import CHAIN_SETTINGS, EXACT_MODEL, SAMPLE_SETTING, FULL_LINKS, QUICK_LINKS

#: the relative movement of the peaks when rtol is tightened 100x, bound on the shipped scenarios (measured
#: worst in the module docstring: 9.8e-7 on tip_rel_acc)
RTOL_UNCERTAINTY = 1e-5
#: the factor between the three tolerances of the GCI (``refinement_levels``: rtol / 100, rtol / 10, rtol)
RTOL_RATIO = 10.0
#: DOP853's mean step at rtol 1e-10 times the chain's highest circular frequency (hao_chen_2015, 10 links: 5.5 us
#: at 80 kHz), for the run plan's estimate of its steps
STEP_PHASE = 2.7

_TARGET = "the 10-link chain's discretisation against fem-nl; measured worst at defaults {} % over the shipped scenarios"


def method_for(scenario, settings) -> str:
    """The integrator of a run: the ``method`` setting, or for ``"auto"`` DOP853, and Radau when the beam is damped
    (``beta K`` makes the top chain modes overdamped, ``-beta omega^2``: a stiff system, module docstring)."""
    if settings["method"] != "auto":
        return settings["method"]
    return "Radau" if scenario.beam.damping_ratio else "DOP853"


class ChainExactEngine(Engine):
    """The MuJoCo engine's hinge chain by its own equations of motion, integrated to a tolerance (scipy)."""

    name = EXACT_MODEL
    description = "in-house exact solution of the rigid-link hinge chain (mujoco's model), scipy DOP853"
    SETTINGS = {
        **CHAIN_SETTINGS,
        "method": Setting("auto", "scipy.integrate method: " + " | ".join(solver.METHODS) + "; auto: DOP853, Radau "
                          "for a damped beam (stiff)", choices=("auto",) + solver.METHODS),
        "rtol": Setting(1e-10, "relative tolerance of the integrator (atol: rtol times each state's scale)"),
        "dt": Setting("auto", "largest step the integrator may take [s] (solve_ivp's max_step); auto: no bound "
                              "but the window (the tolerance sets the step)"),
        "sample_period": SAMPLE_SETTING,
    }
    LADDERS = {
        "quick": QUICK_LINKS,
        "full": FULL_LINKS + [{"rtol": r} for r in (1e-8, 1e-9, 1e-11)],
    }
    #: as mujoco's claims (the same model); measured against fem-nl at the defaults over the 15 shipped scenarios,
    #: worst |peak error|: 0.096 % tip_rel_disp (tip_mass_10g), 0.159 % tip_rel_acc (damped_drop), 0.108 %
    #: root_stress (shock_half_sine); typical 0.07 %, 0.05-0.13 %, 0.003-0.09 %
    TOLERANCES = {"tip_rel_disp": Tolerance(0.003, 0.0, _TARGET.format(0.10)),
                  "tip_rel_acc": Tolerance(0.005, 0.0, _TARGET.format(0.16)),
                  "root_stress": Tolerance(0.003, 0.0, _TARGET.format(0.11))}
    CAPABILITIES = Capabilities("large-rotation", modes=True)
    #: of the peaks in rtol: an error-per-step control's global error is proportional to its tolerance (Hairer,
    #: Norsett & Wanner I, II.4; measured 1.0e-5 at rtol 1e-9 against 9.8e-7 at 1e-10 on tip_rel_acc)
    FORMAL_ORDER = 1.0
    BENCH_TARGET_S = 10.0
    COST_HINT_S = 8.0  # scheduling weight of ``all`` (Engine.COST_HINT_S), not a target

    def validate(self, scenario, settings):
        from ..errors import SettingsError

        longest, period = scenario.drop.duration / MIN_SAMPLES, sample_period(scenario, settings)
        if period > longest:
            raise SettingsError(f"{self.name}.sample_period: {period:g} s leaves fewer than {MIN_SAMPLES} samples "
                                f"in the {scenario.drop.duration:g} s window; use <= {longest:.3g} s")
        if settings["rtol"] >= 1e-3:
            raise SettingsError(f"{self.name}.rtol: {settings['rtol']:g} is no solution of the equations; use < 1e-3")
        super().validate(scenario, settings)

    def auto_time_step(self, scenario, settings) -> float:
        return scenario.drop.duration

    def plan(self, scenario, settings):
        """The adaptive step estimated from the chain's highest frequency (measured :data:`STEP_PHASE`), capped at
        what resolves the first beam period: the integrator resolves it by its tolerance, whatever the chain."""
        calibration = self._calibration(scenario, settings)
        highest = solver.highest_frequency(scenario.beam, settings["links"], settings["rotary_inertia"], calibration)
        step = min(STEP_PHASE / (2 * math.pi * highest), 1.0 / (20 * analytic_frequencies(scenario.beam, 1)[0]),
                   self.time_step(scenario, settings))
        sample = sample_period(scenario, settings)
        samples = scenario.drop.duration / sample + 1
        states = 2 * settings["links"] + 2
        return RunPlan(scenario.drop.duration / step, states, samples, samples * 8 * (3 * states + 5), step, sample)

    def cost(self, scenario, settings):
        plan = self.plan(scenario, settings)
        return plan.steps * plan.unknowns

    def refinement_levels(self, scenario, settings):
        """Its numerical uncertainty by the GCI (``crossval.uncertainty``): the tolerance tightened
        :data:`RTOL_RATIO` times, twice (rtol / 100, rtol / 10, rtol, fine to coarse), the chain unchanged (its
        discretisation is the model, not an error). Tighter, not looser: above rtol ~1e-10 DOP853's step is bound by
        the top chain modes' stability, its error no longer follows the tolerance (hao_chen_2015, tip_rel_acc:
        9.1e-6, 9.3e-6, 8.1e-6 off at rtol 1e-9, 1e-8, 1e-7 in 4900, 4852, 5395 steps; 6.3e-7, 5.5e-8 at 1e-10,
        1e-11 against 1e-12)."""
        rtol = settings["rtol"]
        return [({**settings, "rtol": rtol / RTOL_RATIO**k}, 1.0 / RTOL_RATIO**k) for k in (2, 1, 0)]

    def _modes(self, scenario, settings, count):
        return solver.chain_frequencies(scenario.beam, settings["links"], settings["rotary_inertia"],
                                        self._calibration(scenario, settings))[:count]

    def _run(self, scenario, settings):
        calibration = self._calibration(scenario, settings)
        method = method_for(scenario, settings)
        law = slide_force(scenario)  # the generalized force on y1: minus the upward push

        def push(t, y1, y1_t):
            return -law(y1, y1_t, t)

        raw = solver.solve_chain(scenario, settings["links"], calibration, settings["rotary_inertia"],
                                 main_body_factor(scenario) * scenario.main_body.mass, push, method, settings["rtol"],
                                 sample_period(scenario, settings), self.time_step(scenario, settings))
        check_curve_range(scenario, raw["y1"])
        mean_step = scenario.drop.duration / raw["steps"]
        return TimeHistory(
            time=raw["time"], channels=solver.chain_channels(scenario.beam, raw), engine=self.name,
            scenario=scenario.name,
            settings={"stiffness_scale": calibration.scale, "mode_corrections": list(calibration.tendon_stiffness),
                      "dt_used": mean_step, "method_used": method, "steps": raw["steps"], "nfev": raw["nfev"]},
            notes=[f"{settings['links']} links, stiffness rule {calibration.rule} (scale {calibration.scale:.6f}), "
                   f"{method} at rtol {settings['rtol']:g}: {raw['steps']} steps (mean "
                   f"{mean_step:.3g} s), {raw['nfev']} evaluations"])

    @staticmethod
    def _calibration(scenario, settings) -> solver.Calibration:
        return solver.calibrate(scenario.beam, settings["links"], settings["stiffness_rule"], settings["rotary_inertia"])
