"""``ifdm``: the paper's implicit finite-difference beam with an RK4 main body (``crossval/reference/ifdm.py``).

The fully implicit scheme damps the beam's vibration numerically at first order in dt. ``dt = "auto"`` holds
that damping rate fixed (:func:`ifdm_time_step`): at the baseline that is 5e-6 s, where the ``tip_rel_acc``
peak is ~1.6 % low (~4 % at 10 g) and the other two peaks within 0.2 %, inside the paper's own FEM-vs-IFDM
agreement; ``n_segments = 40, dt = 5e-7`` brings all three within 0.25 % (``tests/test_ifdm.py``).
"""

from __future__ import annotations

import math

from ..errors import SettingsError
from ..metrics import Tolerance
from ..reference import modes as modal
from .base import Capabilities, Engine, RunPlan, Setting
from .fem import STEPS_PER_PULSE, check_mesh, history

#: amplitude decay rate omega1^2 dt / 2 [1/s] of the first beam mode under the fully implicit step that "auto"
#: holds fixed; 3.78 /s gives dt = 5e-6 s at the baseline
IFDM_DAMPING_RATE = 3.78
#: bound of the automatic step: above 5e-6 s the first-order time error of the quasi-static response grows even
#: where mode 1 is slow (measured: 4.9 % on tip_rel_disp at 7.7e-5 s for a 0.15 m beam). Both numbers are per unit
#: of the impact's time (:func:`ifdm_time_step`). No lower bound: the former 2.5e-7 s (a cost guard, 2e5 steps of a
#: 0.05 s window) tripled the damping of a 100x stiffer beam (tip_rel_acc 18 % low); the run plan's step limit
#: (--max-steps) guards the cost and names the setting
IFDM_MAX_STEP = 5e-6
#: the automatic step resolves the main-body (Duffing) period by at least this many steps: RK4 on y1 then errs by
#: ~(2 pi / 2000)^4 ~ 1e-10 per period, nothing beside the beam's first-order damping error
STEPS_PER_MAIN_PERIOD = 2000
#: the paper's own FEM-vs-IFDM differences of the three compared peaks (Hao & Chen 2015, section 3)
PAPER_AGREEMENT = {"tip_rel_disp": 0.0732, "tip_rel_acc": 0.0522, "root_stress": 0.0342}
#: default tolerances: the measured worst error at the defaults over the shipped scenarios times 1.25, so that a
#: regression is caught (the paper's own figures, 7.32 / 5.22 / 3.42 %, would let a 4x worse ifdm pass); measured
#: worst 0.50 % (large_deflection), 3.45 % (tip_mass_10g), 0.60 % (large_deflection); tabulated_cushion, a
#: vibration-dominated response the fully implicit step damps more, declares its own in its scenario file
_MEASURED = {"tip_rel_disp": (0.0050, "large_deflection"), "tip_rel_acc": (0.0345, "tip_mass_10g"),
             "root_stress": (0.0060, "large_deflection")}
TOLERANCE_MARGIN = 1.25


def ifdm_time_step(scenario) -> float:
    """IFDM step for a fixed numerical damping of mode 1 over the impact, bounded by the main-body period.

    The rate [1/s] and the bound [s] were measured on the shipped drops, whose impacts last 34-64 ms: they are
    per unit of the impact's time (``scaling.time_unit``: 1 over the shipped drops' main-body periods, the period
    over the span's edge outside), so the damping accumulated until the peaks is the measured one at any scale
    (a fixed 3.78 /s is 100x too strict for a 1 mm replica's 0.6 ms impact, 1e6 steps, and 100x too loose for a
    10 m one's 6 s impact)."""
    from .scaling import time_unit

    omega1 = 2 * math.pi * modal.analytic_frequencies(scenario.beam, 1)[0]
    unit = time_unit(scenario)
    # a prescribed pulse has no Runge-Kutta main body: it is resolved as fem resolves it
    main = modal.main_motion_step(scenario, STEPS_PER_MAIN_PERIOD, STEPS_PER_PULSE)
    return min(2 * IFDM_DAMPING_RATE / (unit * omega1**2), IFDM_MAX_STEP * unit, main)


class IfdmEngine(Engine):
    """The paper's implicit finite-difference beam with the main body by Runge-Kutta (section 2.1.2, 2.2)."""

    name = "ifdm"
    description = "in-house implicit finite differences + RK4 (the paper's second method), linear"
    SETTINGS = {
        "n_segments": Setting(20, "finite-difference segments along the beam"),
        "dt": Setting("auto", "time step [s], or auto: fixed numerical damping of mode 1 (ifdm_time_step)"),
        "main_body_method": Setting("rk4", "rk4 | rk2 for the main body", choices=("rk4", "rk2")),
        "profile_every": Setting(0, "store along-beam profiles every this many steps (0: none)", minimum=0,
                                 affects_results=False),
    }
    LADDERS = {
        # the fully implicit beam damps vibration at first order in dt: the step dominates tip_rel_acc
        "quick": [{"n_segments": 10, "dt": 1e-5}, {"n_segments": 20, "dt": 1e-5},
                  {"n_segments": 20, "dt": 2.5e-6}, {"n_segments": 40, "dt": 2.5e-6}],
        "full": [{"n_segments": 40, "dt": dt} for dt in (1e-5, 5e-6, 2.5e-6, 1.25e-6, 6.25e-7, 3.125e-7)]
        + [{"n_segments": n, "dt": 1.25e-6} for n in (10, 20, 80)]
        + [{"n_segments": 80, "dt": 3.125e-7}],
        # the paper's Fig. 5 question: how the FEM-vs-IFDM difference arises as the step shrinks
        "paper": [{"n_segments": 20, "dt": dt} for dt in (1e-4, 2e-5, 1e-5, 5e-6, 2e-6)]
        + [{"n_segments": 40, "dt": 5e-7}],
    }
    TOLERANCES = {c: Tolerance(round(TOLERANCE_MARGIN * worst, 4), 0.0,
                               f"measured worst at defaults {100 * worst:.2f} % ({where}) x {TOLERANCE_MARGIN}")
                  for c, (worst, where) in _MEASURED.items()}
    PAPER_AGREEMENT = PAPER_AGREEMENT
    CAPABILITIES = Capabilities("linear", profiles=True)
    BENCH_TARGET_S = 0.3

    def validity_warnings(self, scenario, settings, result):
        """``numerical-damping``: the time-step error of each compared peak, estimated from a rerun at dt / 2 (the
        scheme is first order in dt, so the error of the dt run is ~2x the difference, Richardson), above the
        engine's tolerance on that channel."""
        from ..validity import ValidityWarning

        half = self.run(scenario, {"n_segments": settings["n_segments"], "dt": settings["dt_used"] / 2,
                                   "main_body_method": settings["main_body_method"]})
        out = []
        for channel, tolerance in self.TOLERANCES.items():
            estimate = 2 * abs(result.peak(channel).abs - half.peak(channel).abs) / half.peak(channel).abs
            if estimate > tolerance.rel:
                out.append(ValidityWarning(
                    "numerical-damping", self.name,
                    f"{channel}: the implicit step dt = {settings['dt_used']:.3g} s costs an estimated "
                    f"{100 * estimate:.2f} % of the peak (rerun at dt/2, first order; limit: the tolerance "
                    f"{100 * tolerance.rel:.2f} %); lower dt", estimate, tolerance.rel))
        return out

    def cost(self, scenario, settings):
        dt = ifdm_time_step(scenario) if settings["dt"] == "auto" else settings["dt"]
        return scenario.drop.duration / dt * (settings["n_segments"] + 1)

    def validate(self, scenario, settings):
        check_mesh(self.name, "n_segments", settings["n_segments"])
        if settings["n_segments"] < 3:
            raise SettingsError(f"ifdm.n_segments: the ghost nodes of both ends need >= 3 segments, got "
                                f"{settings['n_segments']}")
        super().validate(scenario, settings)

    def plan(self, scenario, settings):
        dt = ifdm_time_step(scenario) if settings["dt"] == "auto" else settings["dt"]
        steps = scenario.drop.duration / dt
        # six channels of every step, plus ~200 profile frames of the nodes
        return RunPlan(steps, settings["n_segments"] + 1, steps, (steps + 1) * 8 * 6, dt, dt)

    def _run(self, scenario, settings):
        from ..reference.ifdm import solve_ifdm

        dt = ifdm_time_step(scenario) if settings["dt"] == "auto" else settings["dt"]
        out = solve_ifdm(scenario, settings["n_segments"], dt,
                         main_body_method=settings["main_body_method"], profile_every=settings["profile_every"])
        if not settings["profile_every"]:  # solve_ifdm keeps ~200 profile samples regardless
            out = {k: v for k, v in out.items() if not (k == "x" or k.startswith("profile_"))}
        return history(self.name, scenario, out, {"dt_used": float(out["time"][1] - out["time"][0])})
