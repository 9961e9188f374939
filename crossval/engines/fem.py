"""``fem``: the in-house linear reference, Hermite beam FEM on the main body (``crossval/reference/fem.py``).

Defaults (measured, ``tests/test_fem.py``): 16 elements and ``dt = min(T1 / 500, T_main / 5000)`` (1.0e-5 s at the
baseline) converge the three peaks to < 0.01 % on every shipped scenario; 12 elements already do, but without a
tip mass the tip acceleration is carried by higher modes and scatters by ~0.08 % at 12, ~0.04 % at 16.
"""

from __future__ import annotations

from ..errors import SettingsError
from ..reference import modes as modal
from ..result import CHANNELS, Profiles, TimeHistory
from .base import Capabilities, Engine, RunPlan, Setting

#: fem's automatic step resolves the first beam period and the main-body (Duffing) period by these many steps:
#: the measured study of tests/test_fem.py (peaks within 0.01 % of a 96-element, dt/4 run on every scenario)
STEPS_PER_BEAM_PERIOD = 500
STEPS_PER_MAIN_PERIOD = 5000
#: a prescribed pulse (``excitation.kind``) is resolved by this many steps over its duration instead: its force is
#: known and smooth, linear over a step in the modal integrator. Measured (scenario shock_half_sine, pulses of 0.3,
#: 3 and 20 ms, against a T/20000-step, 32-element run): the step's share of the peak errors is < 2.1e-5 at
#: T / 200, below 16 elements' spatial error of short pulses (1.0e-4 at 0.3 ms)
STEPS_PER_PULSE = 200
#: the in-house solvers' matrices are dense and a step is a dense matrix-vector product: 500 elements (a 1000^2
#: system) take ~10 s a drop; 2000 took 211 s (measured). The peaks converge to 1e-6 by ~100 (tests/test_fem.py)
MAX_NODES = 500


def auto_time_step(scenario, per_beam_period: int = STEPS_PER_BEAM_PERIOD,
                   per_main_period: int = STEPS_PER_MAIN_PERIOD) -> float:
    """A step resolving the first beam period and the main-body period (1.0e-5 s at the baseline), or a prescribed
    pulse's duration by ``STEPS_PER_PULSE``."""
    f1 = modal.analytic_frequencies(scenario.beam, 1)[0]
    return min(1.0 / (f1 * per_beam_period), modal.main_motion_step(scenario, per_main_period, STEPS_PER_PULSE))


def check_mesh(engine: str, nodes_key: str, nodes: int) -> None:
    """Refuse a mesh too large for the dense matrices of the in-house solvers."""
    if nodes > MAX_NODES:
        raise SettingsError(f"{engine}.{nodes_key}: {nodes} is more than {MAX_NODES}; use fewer")


#: the refinement ratio of the solution-verification levels (Celik et al. 2008 ask for > 1.3; ASME V&V 20 1.5)
REFINEMENT_RATIO = 1.5


def coarsened_levels(settings: dict, mesh_key: str, dt: float, ratio: float = REFINEMENT_RATIO,
                     minimum: int = 2) -> list[tuple[dict, float]]:
    """Three levels, finest = ``settings`` at the step ``dt``: the mesh count divided by >= ``ratio`` (rounded
    down, so each realised ratio is >= ``ratio``) twice, the step multiplied by the same realised ratios; relative
    spacings."""
    n = settings[mesh_key]
    counts = [n]
    for _ in range(2):
        counts.append(max(minimum, int(counts[-1] / ratio)))
    if counts[1] >= counts[0] or counts[2] >= counts[1]:
        raise SettingsError(f"{mesh_key} = {n} is too coarse for three refinement levels (ratio {ratio})")
    return [({**settings, mesh_key: c, "dt": dt * n / c}, n / c) for c in counts]


def history(engine: str, scenario, out: dict, settings: dict) -> TimeHistory:
    """The TimeHistory of a reference solver's output dict (channels, optional profiles)."""
    profiles = None
    if "x" in out:
        profiles = Profiles(out["x"], out["profile_time"], out["profile_rel_disp"], out["profile_rel_acc"],
                            out["profile_stress"])
    return TimeHistory(time=out["time"], channels={c: out[c] for c in CHANNELS if c in out}, engine=engine,
                       scenario=scenario.name, settings=settings, profiles=profiles)


class FemEngine(Engine):
    """Hermite cubic beam FEM on the main body, nonlinear cushion, exact-modal or Newmark stepping."""

    name = "fem"
    #: measured peak / plan: 1.82-1.90 (tracemalloc; Engine.MEMORY_FACTOR)
    MEMORY_FACTOR = 2.0
    description = "in-house Hermite beam FEM, linear (small-deflection reference)"
    SETTINGS = {
        "n_elements": Setting(16, "Hermite beam elements"),
        "dt": Setting("auto", "time step [s], or auto: min(T1 / 500, T_main / 5000)"),
        "integrator": Setting("modal", "modal (exact per mode, cushion force linear over a step) | newmark",
                              choices=("modal", "newmark")),
        "profile_every": Setting(0, "store along-beam profiles every this many steps (0: none)", minimum=0,
                                 affects_results=False),
    }
    LADDERS = {
        # dt series at the default mesh: the modal integrator's cushion hold is second order in dt
        "quick": [{"n_elements": 16, "dt": dt} for dt in (1.6e-4, 8e-5, 4e-5, 2e-5)] + [{"n_elements": 4, "dt": 8e-5}],
        "full": [{"n_elements": 16, "dt": dt} for dt in (1.6e-4, 8e-5, 4e-5, 2e-5, 1e-5)]
        + [{"n_elements": n, "dt": "auto"} for n in (2, 3, 4, 6, 8)]
        + [{"n_elements": 4, "dt": dt} for dt in (1.6e-4, 8e-5, 4e-5)],
    }
    CAPABILITIES = Capabilities("linear", modes=True, profiles=True, reference=True)
    BENCH_TARGET_S = 0.1
    COST_HINT_S = 0.1  # scheduling weight of ``all`` (Engine.COST_HINT_S), not a target
    #: the defaults were shown to converge (< 0.01 %) on the shipped scenarios and without a tip mass
    VALIDATED = {**Engine.VALIDATED, "tip_mass_ratio": (0.0, 1.81)}

    def validate(self, scenario, settings):
        check_mesh(self.name, "n_elements", settings["n_elements"])
        super().validate(scenario, settings)

    def auto_time_step(self, scenario, settings):
        return auto_time_step(scenario)

    def plan(self, scenario, settings):
        dt = self.time_step(scenario, settings)
        steps = scenario.drop.duration / dt
        unknowns = 2 * settings["n_elements"] + 1
        # the state history (2 x unknowns per step), the forces and the five channels are kept for every step
        return RunPlan(steps, unknowns, steps, (steps + 1) * 8 * (2 * unknowns + 8), dt, dt)

    #: the cushion force's first-order hold is second order in dt; Hermite elements are fourth order in the peaks
    FORMAL_ORDER = 2.0
    #: relative level below which differences of the peaks between refinement levels are noise (u_num's floor):
    #: measured on half-sine pulses against the exact modes (tests/test_effectivity.py), the peaks' errors stop
    #: falling systematically at 3e-7 - 7e-7 (root stress of 5 and 20 T1 pulses: 3.8e-7 at both 16 and 10 elements)
    PEAK_REL_FLOOR = 1e-6

    def batchable(self, settings):
        from .fem_batch import batchable

        return batchable(settings)

    def shared_steps(self, scenarios, settings, quantum):
        from .fem_batch import batch_time_steps

        return None if quantum is None else batch_time_steps(scenarios, settings.get("dt", "auto"), quantum)

    def run_batch(self, scenarios, settings=None, channels=None, step_quantum=None):
        """The batched scheme (``crossval.engines.fem_batch``): the members that share a system through one
        vectorised recursion, at exactly fem's step (or the ``step_quantum`` ladder), the others one by one."""
        from .fem_batch import run_batch

        return run_batch(self, scenarios, settings, channels, step_quantum)

    def refinement_levels(self, scenario, settings):
        """16 -> 10 -> 6 elements (ratios >= 1.5) with the step coarsened by the same ratios."""
        return coarsened_levels(settings, "n_elements", self.time_step(scenario, settings))

    def cost(self, scenario, settings):
        return scenario.drop.duration / self.time_step(scenario, settings) * (2 * settings["n_elements"] + 1)

    def converged_settings(self, scenario) -> dict:
        """Settings of the studies' converged reference: 3x the default mesh, a quarter of the automatic step."""
        return {"n_elements": 48, "dt": auto_time_step(scenario) / 4}

    def _run(self, scenario, settings):
        from ..reference.fem import solve_fem

        dt = self.time_step(scenario, settings)
        out = solve_fem(scenario, settings["n_elements"], dt, integrator=settings["integrator"],
                        profile_every=settings["profile_every"])
        return history(self.name, scenario, out, {"dt_used": float(out["time"][1] - out["time"][0])})

    def _modes(self, scenario, settings, count):
        # the dynamic default (16 elements) is coarser than the 20 needed for mode 5 within 0.01 %
        return modal.fem_frequencies(scenario.beam, max(settings["n_elements"], 20), count)
