"""Machinery every Exudyn model of the drop shares: the import guard, the base class (availability, versions,
solver validation), the cushion user function, fixed-step implicit simulation settings, quiet solving and
one-line failure messages.

Solvers: implicit generalized-alpha (``spectral_radius`` 1: no numerical damping, Exudyn's modified Newton with one
Jacobian per run) or ``trapezoidal-index2``. The explicit solvers are refused: the clamped cable integrated by RK44
at h = 2e-7 and 1e-7 s oscillates at 209.3 Hz instead of 195.6 Hz (423.7 -> 460.7 Hz without tip mass), converged
in the step, so it is the explicit path's model, not its step. A Newton failure or a NaN raises ``EngineFailure``
with Exudyn's message; nothing is written to the working directory and Exudyn's console output is captured in a
temporary file.
"""

from __future__ import annotations

import dataclasses
import math
import os
import tempfile
from contextlib import contextmanager

from ...errors import EngineFailure, SettingsError
from ...scenario import Scenario
from ..base import Engine, Setting, check_curve_range, pulse_push

try:
    import exudyn
except ImportError as _exc:  # the engines report themselves unavailable; the tool keeps working
    exudyn = None
    IMPORT_ERROR = f"exudyn is not installed ({_exc})"

#: settings name -> exudyn.DynamicSolverType member
SOLVERS = {
    "generalized-alpha": "GeneralizedAlpha", "trapezoidal-index2": "TrapezoidalIndex2",
    "rk44": "RK44", "explicit-euler": "ExplicitEuler", "explicit-midpoint": "ExplicitMidpoint",
    "dopri5": "DOPRI5",
}
IMPLICIT_SOLVERS = ("generalized-alpha", "trapezoidal-index2")
#: the settings :class:`ExudynBase` checks, the same in every Exudyn engine
SOLVER_SETTINGS = {
    "dt": Setting("auto", "time step [s], rounded to whole steps over the window; output at every step; auto: "
                  "5e-6 s, held in mode-2 phase error outside the shipped drops' span (auto_step)"),
    "solver": Setting("generalized-alpha", "generalized-alpha | trapezoidal-index2 (explicit ones refused)",
                      choices=tuple(SOLVERS)),
    "spectral_radius": Setting(1.0, "generalized-alpha rho_inf in (0, 1]; 1 = no numerical damping"),
}
#: coarsest accepted step, as a fraction of the first beam period: generalized-alpha's period error is
#: (omega h)^2 / 12, 8 % at 20 steps per period: coarser than that, no peak of this drop means anything
MIN_STEPS_PER_BEAM_PERIOD = 20
#: the step every Exudyn engine's defaults were measured at on the shipped drops (their module docstrings)
MEASURED_STEP = 5e-6


def auto_step(scenario: Scenario) -> float:
    """``dt = "auto"``: :data:`MEASURED_STEP` on every scenario whose mode-2 phase error over the impact and whose
    main-body period lie in the shipped drops' span (bit for bit: the measured defaults), else the step that holds
    them at the nearest shipped drop's (``crossval.engines.scaling.held_phase_step``): the docstrings' measured
    cause of the step error is mode 2's phase. Not a number tuned on the paper's drop: 5e-6 s does not resolve a
    1 mm replica's 51 us first period, wastes 1e6 steps on a 10 m one's 5 s window, and lets mode 2 of a beam 100x
    stiffer than the paper's drift by 31 cycles over its impact."""
    from ..scaling import held_phase_step

    return held_phase_step(MEASURED_STEP, scenario)


class ExudynBase(Engine):
    """Availability, versions and the solver checks of every Exudyn-based engine (settings ``solver``,
    ``spectral_radius``, ``dt``)."""

    def availability(self) -> tuple[bool, str]:
        if exudyn is None:
            return False, IMPORT_ERROR
        return True, f"exudyn {exudyn.__version__}"

    def versions(self) -> dict[str, str]:
        return {**super().versions(), "exudyn": exudyn.__version__ if exudyn else "absent"}

    def validate(self, scenario: Scenario, settings: dict) -> None:
        """Refuse explicit solvers, rho_inf > 1 and steps that do not resolve the first beam period."""
        if settings["solver"] not in IMPLICIT_SOLVERS:
            raise SettingsError(f"{self.name}.solver: {settings['solver']} refused: Exudyn's explicit solvers give "
                                "the clamped cable f1 = 209 Hz instead of 196 Hz (measured, RK44); use "
                                "generalized-alpha")
        if settings["spectral_radius"] > 1.0:
            raise SettingsError(f"{self.name}.spectral_radius: must be in (0, 1], got {settings['spectral_radius']}")
        duration, step = scenario.drop.duration, self.time_step(scenario, settings)
        if step > duration:
            raise SettingsError(f"{self.name}.dt: {step:g} s exceeds the window ({duration:g} s)")
        period = first_period_estimate(scenario)
        if step > period / MIN_STEPS_PER_BEAM_PERIOD:
            raise SettingsError(f"{self.name}.dt: {step:g} s does not resolve the first beam period "
                                f"({period * 1e3:.3g} ms); use <= {period / MIN_STEPS_PER_BEAM_PERIOD:.2g} s")
        super().validate(scenario, settings)  # the run plan against the step / memory limits

    #: Newton's relative criterion (the residual over the step's first one), or None for Exudyn's own (1e-8). Newton
    #: stops on whichever of it and the absolute ``newton_tolerance`` is met first; the first residual is the whole
    #: system's, so an engine whose beam equations carry forces far below the main body's (``exudyn-gebeam``'s
    #: rotation coordinates) sets 0: the absolute tolerance alone, scaled to the scenario's forces, then decides
    NEWTON_RELATIVE_TOLERANCE: float | None = None

    def auto_time_step(self, scenario: Scenario, settings: dict) -> float:
        """:func:`auto_step` (a run rounds the step to whole steps over the window)."""
        return auto_step(scenario)

    def plan(self, scenario: Scenario, settings: dict):
        """Every step is stored (sensors at the step): ~5 sensors x 5 columns of float64 per step."""
        from ..base import RunPlan

        step = self.time_step(scenario, settings)
        steps = scenario.drop.duration / step
        unknowns = 4 * (settings.get("n_elements", settings.get("n_modes", 8)) + 1)
        return RunPlan(steps, unknowns, steps, (steps + 1) * 8 * 25, step, step)

    def simulate(self, scenario: Scenario, settings: dict, build, read):
        """Every Exudyn engine's run: ``build(scenario, settings) -> (model, cushion kind)`` (``model.mbs`` the
        system), integrated at the fixed step over whole steps of the window (:meth:`solve`), ``read(scenario,
        settings, model) -> (time, channels)``, checked (a curve's range, finite values). Returns ``(model, kind,
        time, channels, step used)``."""
        duration = scenario.drop.duration
        n_steps, step = step_count(duration, self.time_step(scenario, settings))
        model, kind = build(scenario, settings)
        self.solve(model.mbs, settings, duration, n_steps, scenario)
        time, channels = read(scenario, settings, model)
        check_curve_range(scenario, channels["main_disp"])
        check_finite(self.name, time, channels)
        return model, kind, time, channels, step

    def solve(self, mbs, settings: dict, duration: float, n_steps: int, scenario: Scenario | None = None) -> None:
        """Integrate ``mbs`` at a fixed step, quietly; a solver failure becomes one EngineFailure line.

        The Newton tolerance is ``newton_tolerance`` times :func:`tolerance_scale` of the scenario, so it follows
        the scenario's forces instead of being a number tuned on the paper's drop.
        """
        scale = tolerance_scale(scenario) if scenario is not None else 1.0
        # the failure message quotes the tolerance Newton was held to (the scaled one), not the setting
        used = {**settings, "newton_tolerance": settings["newton_tolerance"] * scale}
        simulation = simulation_settings(used, duration, n_steps, self.NEWTON_RELATIVE_TOLERANCE)
        solver_type = getattr(exudyn.DynamicSolverType, SOLVERS[settings["solver"]])
        with quiet() as log:
            try:
                mbs.SolveDynamic(simulation, solverType=solver_type, showHints=False, showCausingItems=False)
            except Exception as exc:  # Exudyn raises SolverError (or RuntimeError) with its reason
                failure = failure_message(self.name, exc, mbs, used)
            else:
                failure = ""
        if failure:
            raise EngineFailure(with_log(failure, log.text))


#: the paper's steel beam's axial stiffness E A [N] and its drop's peak cushion force [N]: the scale on which the
#: engines' absolute Newton tolerances were measured (a residual's round-off floor is ~1e-13 EA: 1.36e-6 N at
#: 100x the paper's E failed an absolute 1e-6)
REFERENCE_AXIAL_STIFFNESS = 5.655e6
REFERENCE_CUSHION_FORCE = 5.34e3
#: the lowest force ratio of a shipped drop (large_deflection: 0.587, its cushion force): down to it the measured
#: absolute tolerance is kept; below it the tolerance shrinks with the forces (a 1 mm replica's forces are 1e-4 of
#: the paper's: 1e-6 N there is 2e-6 of its cushion force, 1e4 times looser than on the paper's drop)
TOLERANCE_SCALE_SPAN = (0.58, 1.0)


def tolerance_scale(scenario: Scenario) -> float:
    """Factor on an absolute Newton tolerance: the scenario's axial stiffness and peak cushion force over the
    paper's, whichever is larger (the residual's round-off floor and its forces follow them), held at 1 over the
    shipped drops' span :data:`TOLERANCE_SCALE_SPAN` (``crossval.engines.scaling.held``): 1 for the paper's drop,
    the ratio above 1, the ratio / 0.58 below the softest shipped drop."""
    from ..scaling import held
    from ...reference.modes import duffing_amplitude

    beam = scenario.beam
    if scenario.excitation.prescribed:
        force = scenario.main_body.mass * scenario.excitation.peak
    else:
        amplitude = duffing_amplitude(scenario.main_body.mass, scenario.cushion.k0, scenario.cushion.e,
                                      scenario.drop.impact_velocity)
        force = scenario.cushion.k0 * amplitude + scenario.cushion.e * amplitude**3
    ratio = max(beam.youngs_modulus * beam.area / REFERENCE_AXIAL_STIFFNESS, force / REFERENCE_CUSHION_FORCE)
    return held(1.0, ratio, *TOLERANCE_SCALE_SPAN)


def first_period_estimate(scenario: Scenario) -> float:
    """First beam period [s] by Rayleigh's cantilever estimate (a guard for the step, not a result; ~1 % off)."""
    beam = scenario.beam
    mass = beam.tip_mass + 33.0 / 140.0 * beam.beam_mass  # Rayleigh: 33/140 of the beam mass at the tip
    return 2.0 * math.pi * math.sqrt(mass * beam.length**3 / (3.0 * beam.bending_stiffness))


def cushion_law(mbs, item, scenario: Scenario, kind: str, factor: float):
    """The cushion user function F(y1, y1_t) (times the one-way factor), symbolic if asked and possible.

    The symbolic expression tree carries the paper's law (``max(y1, 0)`` for the unilateral one); a measured curve
    or a viscous cushion goes through the Python law (``Cushion.force``), continued linearly beyond a curve's end so
    the run finishes; the engine then fails it by :func:`check_curve_range` (an exception cannot cross Exudyn's C++).
    """
    cushion = scenario.cushion
    if scenario.excitation.prescribed:  # the known push that makes the main body follow the pulse
        push = pulse_push(scenario)

        def pulse(mbs, t, itemNumber, u, v, k, d, offset):
            return push(t)

        return pulse, "python"
    if kind == "symbolic" and hasattr(exudyn, "symbolic") and cushion.is_cubic and not cushion.damping:
        from exudyn.advancedUtilities import CreateSymbolicUserFunction

        k0, e, unilateral = factor * cushion.k0, factor * cushion.e, cushion.contact == "unilateral"
        maximum = exudyn.symbolic.max

        def force(mbs, t, itemNumber, u, v, k, d, offset):
            y = maximum(u, 0.0) if unilateral else u  # recorded once into an expression tree
            return k0 * y + e * y**3

        return CreateSymbolicUserFunction(mbs, force, "springForceUserFunction", item), "symbolic"
    continued = dataclasses.replace(cushion, extrapolate="linear") if not cushion.is_cubic else cushion

    def force(mbs, t, itemNumber, u, v, k, d, offset):
        return factor * continued.force(u, v)

    return force, "python"


def simulation_settings(settings: dict, duration: float, n_steps: int, relative_tolerance: float | None = None):
    """Fixed-step implicit integration, sensors at every step into memory, no files, no console; Newton's relative
    criterion ``relative_tolerance`` (None: Exudyn's default)."""
    simulation = exudyn.SimulationSettings()
    integration = simulation.timeIntegration
    integration.endTime = duration
    integration.numberOfSteps = n_steps
    integration.verboseMode = 0
    integration.adaptiveStep = False  # a failing Newton must fail, not shrink the step behind our back
    integration.newton.absoluteTolerance = settings["newton_tolerance"]  # default 1e-10 stalls on EA round-off
    if relative_tolerance is not None:
        integration.newton.relativeTolerance = relative_tolerance
    integration.generalizedAlpha.spectralRadius = settings["spectral_radius"]
    simulation.solution.file.write = False
    simulation.solution.sensors.writePeriod = duration / n_steps  # the default keeps a handful of samples
    return simulation


def failure_message(engine: str, exc: Exception, mbs, settings: dict) -> str:
    """One line: Exudyn's exception plus where and how Newton stopped."""
    message = f"{engine}: {exc}"
    solver = mbs.sys.get("dynamicSolver")
    if solver is not None:
        it, conv = solver.it, solver.conv
        how = ("diverged" if conv.newtonSolutionDiverged else "linear solver failed" if conv.linearSolverFailed
               else "did not converge")
        message += (f" at t = {it.currentTime:.6g} s (step {it.currentStepIndex} of {it.numberOfSteps}): Newton "
                    f"{how}, residual {conv.residual:.3g} vs absolute tolerance {settings['newton_tolerance']:g}")
    return message


def with_log(message: str, log: str) -> str:
    """Append Exudyn's own printed lines (without banners and hints the user cannot act on)."""
    lines = [line.strip() for line in log.splitlines()]
    banners = ("SOLVER FAILED", "showHints")  # already said by the exception, or not actionable here
    useful = [line for line in lines if line and not set(line) <= {"*"} and not any(b in line for b in banners)]
    return f"{message}; exudyn printed: {' | '.join(useful)}" if useful else message


class _Log:
    text = ""


@contextmanager
def quiet():
    """Send Exudyn's printing to a temporary file (read back into ``log.text``), restore the config after."""
    saved = exudyn.config.GetDictionary()
    log = _Log()
    with tempfile.TemporaryDirectory(prefix="crossval-exudyn-") as folder:
        path = os.path.join(folder, "exudyn.log")
        exudyn.config.printToConsole = False
        exudyn.SetWriteToFile(path, True, False, True)
        try:
            yield log
        finally:
            exudyn.SetWriteToFile("", False)
            exudyn.config.SetDictionary(saved)
            if os.path.exists(path):
                with open(path, errors="replace") as handle:
                    log.text = handle.read()


# ------------------------------------------------------------------------ pieces the Exudyn models share
#: keyword arguments of a sensor that stores into memory only (``mbs.GetSensorStoredData``), no file
STORED = {"storeInternal": True, "writeToFile": False}


def step_count(duration: float, step: float) -> tuple[int, float]:
    """Whole steps over the window for the requested ``step``: (number of steps, step actually used)."""
    n_steps = max(1, round(duration / step))
    return n_steps, duration / n_steps


def add_cushion(mbs, node: int, coordinate: int, scenario: Scenario, kind: str, factor: float):
    """The cushion: a ``CoordinateSpringDamper`` between ground and ``coordinate`` of ``node`` (the main body's
    drop coordinate) whose user force law is :func:`cushion_law`; returns (user function, kind used). The user
    function must outlive the run (a symbolic one is an object Exudyn calls)."""
    from exudyn.itemInterface import CoordinateSpringDamper, MarkerNodeCoordinate, NodePointGround

    ground = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=mbs.AddNode(NodePointGround()), coordinate=0))
    drop = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=node, coordinate=coordinate))
    cushion = mbs.AddObject(CoordinateSpringDamper(markerNumbers=[ground, drop]))
    user_function, used = cushion_law(mbs, cushion, scenario, kind, factor)
    mbs.SetObjectParameter(cushion, "springForceUserFunction", user_function)
    return user_function, used


def add_mass_loads(mbs, bodies, gravity) -> None:
    """Gravity as a mass-proportional load on each of ``bodies`` (point masses, rigid or modal bodies)."""
    from exudyn.itemInterface import LoadMassProportional, MarkerBodyMass

    for body in bodies:
        mbs.AddLoad(LoadMassProportional(markerNumber=mbs.AddMarker(MarkerBodyMass(bodyNumber=body)),
                                         loadVector=list(gravity)))


#: the vertical coordinate of every node type the engines use (NodePoint2DSlope1, NodeRigidBody2D), and its column
#: in a node sensor's stored data (column 0 is the time)
NODE_Y = 1
NODE_Y_COLUMN = NODE_Y + 1


def mount_beam(mbs, nodes, node_coordinates: int, scenario: Scenario, settings: dict, factor: float, gravity):
    """Put a beam line (``nodes``, root first, each with ``node_coordinates`` coordinates) on the main body: every
    node moving down at the initial velocity (the line helper leaves them at rest), the main body (mass scaled by
    ``factor``) and the tip mass as point masses on the root and tip nodes (``mbs.CreateMassPoint`` would add nodes
    of their own), their gravity loads when the drop has gravity, and the cushion on the root's y. Returns the
    cushion's (user function, kind used): the function must outlive the run."""
    from exudyn.itemInterface import MassPoint2D

    root, tip = nodes[0], nodes[-1]
    velocity = [0.0] * node_coordinates
    velocity[NODE_Y] = scenario.initial_velocity
    for node in nodes:
        mbs.SetNodeParameter(node, "initialVelocities", velocity)
    masses = [mbs.AddObject(MassPoint2D(nodeNumber=root, mass=scenario.main_body.mass * factor))]
    if scenario.beam.tip_mass > 0:
        masses.append(mbs.AddObject(MassPoint2D(nodeNumber=tip, mass=scenario.beam.tip_mass)))
    if scenario.drop.gravity_during_impact:
        add_mass_loads(mbs, masses, gravity)
    return add_cushion(mbs, root, NODE_Y, scenario, settings["user_function"], factor)


def node_sensors(mbs, nodes: dict) -> dict:
    """Sensors ``name`` (coordinates) and ``name_tt`` (their accelerations), stored in memory, for each
    ``name: node`` of ``nodes``."""
    from exudyn.itemInterface import SensorNode

    ovt = exudyn.OutputVariableType
    sensors = {}
    for name, node in nodes.items():
        for suffix, variable in (("", ovt.Coordinates), ("_tt", ovt.Coordinates_tt)):
            sensors[name + suffix] = mbs.AddSensor(SensorNode(nodeNumber=node, outputVariableType=variable, **STORED))
    return sensors


def node_channels(data: dict, root_stress) -> tuple:
    """(time, the five channels) from the sensors ``root``, ``root_tt``, ``tip``, ``tip_tt`` on the root and tip
    nodes (the main body is the root node, so its y is y1) and the engine's root stress."""
    import numpy as np

    y = NODE_Y_COLUMN
    channels = {
        "main_disp": data["root"][:, y],
        "main_acc": data["root_tt"][:, y],
        "tip_rel_disp": data["tip"][:, y] - data["root"][:, y],
        "tip_rel_acc": data["tip_tt"][:, y] - data["root_tt"][:, y],
        "root_stress": root_stress,
    }
    return data["root"][:, 0], {name: np.array(values, dtype=float) for name, values in channels.items()}


def check_finite(engine: str, time, channels: dict) -> None:
    """EngineFailure naming the first time at which a channel is NaN or inf."""
    import numpy as np

    bad = ~np.all(np.isfinite(np.column_stack(list(channels.values()))), axis=1)
    if bad.any():
        raise EngineFailure(f"{engine}: result holds NaN or inf from t = {time[np.argmax(bad)]:.6g} s (diverged)")
