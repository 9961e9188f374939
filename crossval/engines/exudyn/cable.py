"""Exudyn engine: the beam as 2D ANCF cable elements clamped to the main body.

Model.  Exudyn's y axis is the drop direction (downward positive), x runs along the beam.  The beam is ``n``
``ObjectANCFCable2D`` elements on ``NodePoint2DSlope1`` nodes (position and slope vector per node: cubic
Hermite in position, so at small deflection the same bending mass and stiffness as the ``fem`` elements, plus the
axial stiffness ``EA``), laid out by ``exudyn.beams.GenerateBeamElementsAlongLine`` (the successor of the deprecated
``GenerateStraightLineANCFCable2D``).  The root node *is* the main body: a ``MassPoint2D`` of mass ``m1`` sits on
it, so its vertical coordinate is ``y1``; the clamp fixes its axial coordinate and the transverse component of its
slope (``y2_x(0) = 0``) to ground by the helper's two ``CoordinateConstraint``.  The tip mass is a ``MassPoint2D``
on the last node.  Every node starts at ``v0`` downward (else the beam meets the moving clamp as a spurious impact;
the helper leaves the nodes at rest, so the velocity is set node by node), with zero deformation; gravity
(``drop.gravity_during_impact``) is a mass-proportional load on every body.

Cushion.  A ``CoordinateSpringDamper`` between ground and ``y1`` whose user force law returns ``F(y1)``
(``cushion.force``: bilateral or unilateral).  ``user_function = "symbolic"`` compiles the law into Exudyn's
symbolic expression tree (no Python per call, ``max(y1, 0)`` for the unilateral law); ``"python"`` calls
``cushion.force`` from C++.  Both give the same numbers; the symbolic one is faster (``benchmark_extras``).

Channels.  ``main_disp``/``main_acc`` are the root node's vertical coordinate and its acceleration;
``tip_rel_disp`` and ``tip_rel_acc`` are tip minus root.  Exudyn only reports absolute accelerations, so
``tip_rel_acc`` is a float64 difference of two ~500 m/s^2 numbers: the rounding is ~1e-13 m/s^2 and the
Newton tolerance moves it by < 1e-5 relative (tests), against a 0.1 % agreement with ``fem``.
``root_stress = M_root r / I`` with ``M_root`` the Lagrange multiplier of the root-slope constraint
(``stress_method = "multiplier"``): it equals ``EI y2_xx(0)`` up to sign, so ``root_stress = -lambda r / I``
has the sign of ``-E r y2_xx(0)`` (checked against the element curvature and ``fem``).  It is within 0.01 % of
``fem`` from 2 elements on; the element curvature at ``x = 0`` (``stress_method = "curvature"``) converges
only like ``1/n^2`` (1.5 % at 2 elements, 0.09 % at 8).

Solver: the shared fixed-step implicit integration of ``crossval/engines/exudyn/common.py``.

Defaults (measured against ``fem`` defaults on every scenario in ``models/``, tests/test_exudyn.py):
8 elements (frequencies 1-3 within 0.042 % of analytic; 6 elements give 0.13 % on f3) and a 5e-6 s step.
The step is set by ``tip_rel_acc``, the small difference left after the quasi-static part: its peak error
against ``fem`` is worst 0.20 % at 1e-5 s and 0.10 % at 5e-6 s (tip_mass_10g), most likely mode 2's phase
(1968 Hz, ~100 cycles in the window, trapezoidal period error ``(omega_2 h)^2 / 12``); ``tip_rel_disp`` and
``root_stress`` stay within 0.01 % at either step.  Reduced integration changes no peak by more than 1e-6
relative here (deflections below 1 % of L), so full integration is the default.

Coupling: ``two-way`` is the model itself; ``one-way`` (paper eq. 36) multiplies the main body's mass and
the cushion law by ``ONE_WAY_MASS_FACTOR`` (``crossval/engines/base.py``), so ``y1_tt = -F / m1 - R / (factor m1)``
and the beam's reaction ``R`` (a ~0.2 % effect at factor 1) drops to ~2e-7 while the beam still feels the base
motion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ...errors import SettingsError
from ...metrics import Tolerance
from ...reference.common import rayleigh_beta
from ...result import TimeHistory
from ...scenario import Scenario
from ..base import Capabilities, Setting, main_body_factor
from .common import SOLVER_SETTINGS, STORED, ExudynBase, exudyn, mount_beam, node_channels, node_sensors, quiet


#: the coordinates of a ``NodePoint2DSlope1``: position (x, y), then the slope vector (x_x, y_x)
X, Y, SLOPE_X, SLOPE_Y = range(4)
#: the clamp to ground: the root's axial position and the transverse slope ``y2_x(0)``, in this order
CLAMP = (X, SLOPE_Y)


@dataclass
class _Model:
    """An assembled Exudyn system plus what the channels and the modal analysis need."""

    system: Any  #: exudyn.SystemContainer (owns mbs; keep alive)
    mbs: Any  #: exudyn.MainSystem
    sensors: dict  #: name -> SensorIndex
    coordinates: np.ndarray  #: ODE2 index of coordinate c (X, Y, SLOPE_X, SLOPE_Y) of beam node i at [i, c]
    user_function: Any  #: the cushion law; a symbolic one must outlive the run

    @property
    def main_body_coordinates(self) -> list[int]:
        """ODE2 indices of the root's x, y and transverse slope: fixing them fixes the main body."""
        return [int(i) for i in self.coordinates[0, [X, Y, SLOPE_Y]]]


#: accuracy targets of the ANCF cable against the reference of its kinematics; measured worst at the defaults over
#: the shipped scenarios: 0.008 % (tip_rel_disp), 0.10 % (tip_rel_acc), 0.005 % (root_stress), tests/test_exudyn.py
_TARGET = "accuracy target of 8 ANCF elements at 5e-6 s; measured worst at defaults {} % over the shipped scenarios"


class ExudynEngine(ExudynBase):
    """ANCF cable beam in Exudyn on a main-body node, cushion by a symbolic user function."""

    name = "exudyn"
    #: measured peak / plan: 1.20-1.22 (tracemalloc; Engine.MEMORY_FACTOR)
    MEMORY_FACTOR = 1.3
    description = "Exudyn: 2D ANCF cable elements, cushion by symbolic user function, generalized-alpha"
    SETTINGS = {
        "n_elements": Setting(8, "ANCF cable elements along the beam"),
        **SOLVER_SETTINGS,
        "newton_tolerance": Setting(1e-6, "Newton absolute tolerance; <= 1e-8 stalls on round-off of EA"),
        "user_function": Setting("symbolic", "cushion force law: symbolic | python", choices=("symbolic", "python")),
        "stress_method": Setting("multiplier", "root stress from the clamp multiplier | the element curvature",
                                 choices=("multiplier", "curvature")),
        "reduced_integration": Setting(False, "Cable2D reduced-order Gauss integration (axial/bending coupling)"),
    }
    LADDERS = {
        # ANCF cables with the root moment from the clamp's multiplier: accurate from 2 elements; the step sets
        # the generalized-alpha error of tip_rel_acc
        "quick": [{"n_elements": 2}, {"n_elements": 4}, {"n_elements": 4, "dt": 2e-5},
                  {"n_elements": 8, "dt": 2e-5}],
        "full": [{"n_elements": n} for n in (2, 3, 4, 6, 12, 16)]
        + [{"n_elements": 8, "dt": h} for h in (4e-5, 2e-5, 1e-5, 2.5e-6, 1.25e-6)]
        + [{"n_elements": n, "dt": h} for n in (2, 4) for h in (4e-5, 2e-5)],
    }
    TOLERANCES = {"tip_rel_disp": Tolerance(0.001, 0.0, _TARGET.format(0.008)),
                  "tip_rel_acc": Tolerance(0.003, 0.0, _TARGET.format(0.10)),
                  "root_stress": Tolerance(0.001, 0.0, _TARGET.format(0.005))}
    CAPABILITIES = Capabilities("large-rotation", modes=True, simulator="exudyn")
    BENCH_TARGET_S = 0.3
    COST_HINT_S = 0.3  # scheduling weight of ``all`` (Engine.COST_HINT_S), not a target

    def cost(self, scenario: Scenario, settings: dict) -> float:
        return scenario.drop.duration / self.time_step(scenario, settings) * 4 * (settings["n_elements"] + 1)

    def _run(self, scenario: Scenario, settings: dict) -> TimeHistory:
        model, kind, time, channels, step = self.simulate(scenario, settings, _build, _channels)
        return TimeHistory(
            time=time, channels=channels, engine=self.name, scenario=scenario.name,
            settings={"dt_used": step, "user_function_used": kind},
            notes=[f"{settings['n_elements']} ANCF cable elements, {settings['solver']} "
                   f"(rho_inf {settings['spectral_radius']:g}), h = {step:.3g} s, {kind} cushion user function, "
                   f"root stress from the clamp {settings['stress_method']}"],
        )

    def _modes(self, scenario: Scenario, settings: dict, count: int) -> np.ndarray:
        """Bending frequencies [Hz] by ComputeODE2Eigenvalues with the main body fixed (root x, y, slope)."""
        model, _ = _build(scenario, settings)
        mbs, fixed = model.mbs, model.main_body_coordinates
        n_free = mbs.systemData.ODE2Size() - len(fixed)
        with quiet():
            # numberOfEigenvalues = all: with constrainedCoordinates, 0 returns no eigenvectors
            frequencies, vectors = mbs.ComputeODE2Eigenvalues(
                constrainedCoordinates=fixed, ignoreAlgebraicEquations=True, convert2Frequencies=True,
                numberOfEigenvalues=n_free)
        element = scenario.beam.length / settings["n_elements"]
        bending = [f for f, v in zip(frequencies, np.asarray(vectors).T) if _is_bending(v, model.coordinates, element)]
        if len(bending) < count:
            raise SettingsError(f"exudyn: {count} bending modes asked, {settings['n_elements']} elements give "
                                f"{len(bending)}; raise n_elements")
        return np.asarray(bending[:count])

    def benchmark_extras(self, scenario: Scenario) -> dict[str, float]:
        """Wall per drop [s] with the symbolic and the Python cushion user function (best of 3, interleaved)."""
        best = {"symbolic": math.inf, "python": math.inf}
        for _ in range(3):  # interleaved, so machine-load noise hits both alike
            for kind in best:
                best[kind] = min(best[kind], self.run(scenario, {"user_function": kind}).wall_time_s)
        return {"wall_per_drop_symbolic_s": best["symbolic"], "wall_per_drop_python_s": best["python"],
                "python_over_symbolic": best["python"] / best["symbolic"]}


def _build(scenario: Scenario, settings: dict) -> tuple[_Model, str]:
    """Assemble the cable-on-main-body system; return it and the user-function kind actually used."""
    from exudyn.beams import GenerateBeamElementsAlongLine
    from exudyn.itemInterface import Cable2D, SensorBody, SensorObject

    beam, drop = scenario.beam, scenario.drop
    factor = main_body_factor(scenario)
    beta = rayleigh_beta(beam)
    gravity = [0.0, drop.gravity if drop.gravity_during_impact else 0.0, 0.0]
    system = exudyn.SystemContainer()
    mbs = system.AddSystem()
    # the nodes, the cables with their gravity loads and the clamp's CoordinateConstraints to ground
    line = GenerateBeamElementsAlongLine(
        mbs, positionStart=[0.0, 0.0, 0.0], positionEnd=[beam.length, 0.0, 0.0],
        numberOfElements=settings["n_elements"], gravity=gravity,
        groundConstraintsStart=[c in CLAMP for c in range(4)],
        beamTemplate=Cable2D(massPerLength=beam.mass_per_length, bendingStiffness=beam.bending_stiffness,
                             axialStiffness=beam.youngs_modulus * beam.area,
                             # stiffness-proportional damping: the curvature and strain rates times beta EI, beta EA
                             bendingDamping=beta * beam.bending_stiffness,
                             axialDamping=beta * beam.youngs_modulus * beam.area,
                             useReducedOrderIntegration=int(settings["reduced_integration"])))
    nodes = line["nodes"]
    root, tip = nodes[0], nodes[-1]
    slope_clamp = line["constraintObjects"][CLAMP.index(SLOPE_Y)]
    user_function, kind = mount_beam(mbs, nodes, 4, scenario, settings, factor, gravity)

    ovt = exudyn.OutputVariableType
    sensors = node_sensors(mbs, {"root": root, "tip": tip})
    if settings["stress_method"] == "multiplier":
        sensors["stress"] = mbs.AddSensor(SensorObject(objectNumber=slope_clamp, outputVariableType=ovt.Force,
                                                       **STORED))
    else:
        sensors["stress"] = mbs.AddSensor(SensorBody(bodyNumber=line["elements"][0], localPosition=[0.0, 0.0, 0.0],
                                                     outputVariableType=ovt.CurvatureLocal, **STORED))
    mbs.Assemble()
    coordinates = np.array([mbs.systemData.GetNodeLTGODE2(node) for node in nodes])
    return _Model(system, mbs, sensors, coordinates, user_function), kind


def _channels(scenario: Scenario, settings: dict, model: _Model) -> tuple[np.ndarray, dict]:
    """The five channels from the stored sensors (column 0 the time, then the sensor's values in order)."""
    data = {name: model.mbs.GetSensorStoredData(sensor) for name, sensor in model.sensors.items()}
    beam = scenario.beam
    if settings["stress_method"] == "multiplier":
        # lambda = EI y2_xx(0) (the clamp's reaction moment); sigma = -E r y2_xx(0)
        stress = -data["stress"][:, 1] * beam.fibre_distance / beam.second_moment
    else:
        stress = -beam.youngs_modulus * beam.fibre_distance * data["stress"][:, 1]
    return node_channels(data, stress)


def _is_bending(vector: np.ndarray, coordinates: np.ndarray, element_length: float) -> bool:
    """A mode is bending if its transverse coordinates (y, slope_y) outweigh the axial ones (x, slope_x)."""
    part = {c: np.linalg.norm(vector[coordinates[:, c]]) for c in range(4)}
    # slopes times the element length: metres, comparable with the positions
    transverse = np.hypot(part[Y], element_length * part[SLOPE_Y])
    axial = np.hypot(part[X], element_length * part[SLOPE_X])
    return bool(transverse > axial)
