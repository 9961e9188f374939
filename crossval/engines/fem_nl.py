"""``fem-nl``: the in-house large-rotation reference (``crossval/reference/fem_nl.py``).

A planar geometrically exact, extensible Kirchhoff rod (cubic Hermite positions and slopes per node, exact
curvature, axial stiffness EA) clamped to the main body, in coordinates that translate with the body (a constant
mass matrix); the linear modes are stepped exactly, the cushion force and the geometric remainder interpolated
linearly over each step (the fem integrator's idea; modes the step cannot resolve follow the remainder
quasi-statically), solved by Newton. At small deflection it is ``fem`` to 2e-8 (tests/test_fem_nl.py); every
large-rotation engine is judged against it. Defaults (16 elements, dt = min(T1 / 1000, T_main / 10000)): each beam
peak within 5e-5 of 32 elements at dt / 8 on every shipped scenario and the 0.5 kg and aluminium cases; the
measured table is in the solver module's docstring.
"""

from __future__ import annotations

from ..reference import fem_nl as solver
from .base import Capabilities, Engine, RunPlan, Setting
from .fem import check_mesh, coarsened_levels, history


class FemNlEngine(Engine):
    """Large-rotation Kirchhoff rod (absolute nodal coordinates) on the main body: the large-rotation reference."""

    name = "fem-nl"
    #: measured peak / plan: 3.64-3.67 (tracemalloc; Engine.MEMORY_FACTOR)
    MEMORY_FACTOR = 3.9
    description = "in-house large-rotation beam (geometrically exact Kirchhoff rod, EA), large-rotation reference"
    SETTINGS = {
        "n_elements": Setting(solver.DEFAULT_ELEMENTS, "cubic rod elements (positions and slopes per node)"),
        "dt": Setting("auto", f"time step [s], or auto: min(T1 / {solver.STEPS_PER_BEAM_PERIOD}, "
                              f"T_main / {solver.STEPS_PER_MAIN_PERIOD})"),
    }
    LADDERS = {
        "quick": [{"n_elements": n} for n in (4, 8)],
        "full": [{"n_elements": n} for n in (4, 6, 8, 12, 24)],
    }
    CAPABILITIES = Capabilities("large-rotation", reference=True)
    BENCH_TARGET_S = 1.0
    COST_HINT_S = 1.0  # scheduling weight of ``all`` (Engine.COST_HINT_S), not a target
    FORMAL_ORDER = 2.0  # the remainder's first-order hold is second order in dt; the elements converge faster
    #: u_num's relative floor: as fem's (the peaks' errors on the exact pulses stop falling at 4e-7 - 6e-7,
    #: tests/test_effectivity.py), and Newton's tolerance moves the peaks by up to 1.2e-6 (solver docstring)
    PEAK_REL_FLOOR = 1e-6
    #: the defaults were shown to converge (1e-4 of a refined run) on the shipped scenarios (the FR-4 strip's L / (h/2)
    #: is 100), a 0.5 kg tip mass, no tip mass and the aluminium large-deflection case (tests/test_fem_nl.py)
    VALIDATED = {"tip_mass_ratio": (0.0, 23.0), "slenderness": (33.0, 100.1), "frequency_ratio": (2.3, 16.1)}

    def validate(self, scenario, settings):
        check_mesh(self.name, "n_elements", settings["n_elements"])
        super().validate(scenario, settings)

    def auto_time_step(self, scenario, settings):
        return solver.auto_time_step(scenario)

    def plan(self, scenario, settings):
        dt = self.time_step(scenario, settings)
        steps = scenario.drop.duration / dt
        unknowns = 4 * settings["n_elements"] + 1
        return RunPlan(steps, unknowns, steps, (steps + 1) * 8 * (3 * unknowns + 8), dt, dt)

    def cost(self, scenario, settings):
        return scenario.drop.duration / self.time_step(scenario, settings) * (4 * settings["n_elements"] + 1)

    def refinement_levels(self, scenario, settings):
        return coarsened_levels(settings, "n_elements", self.time_step(scenario, settings))

    def converged_settings(self, scenario) -> dict:
        """Twice the default mesh and half the automatic step."""
        return {"n_elements": 2 * solver.DEFAULT_ELEMENTS, "dt": solver.auto_time_step(scenario) / 2}

    def _run(self, scenario, settings):
        out = solver.solve_fem_nl(scenario, settings["n_elements"], self.time_step(scenario, settings))
        return history(self.name, scenario, out, {"dt_used": float(out["time"][1] - out["time"][0])})
