"""Exudyn engine ``exudyn-modal``: the beam as a modally reduced flexible body in a floating frame on the main body.

The kind of flexible body commercial multibody codes import from FE (a "flex body", component mode synthesis),
here to show what it gets right and wrong in this drop.

Model.  Exudyn's y axis is the drop direction (downward positive), x runs along the beam.  One
``ObjectFFRFreducedOrder`` (floating frame of reference, Zwoelfer & Gerstmayr's reduced-order formulation, the
FFRF terms computed in C++) carries the beam: its reference frame is an Euler-parameter rigid-body node at the
clamp, and its flexible part ``n_modes`` modal coordinates.  The frame *is* the main body: an ``ObjectRigidBody``
of mass ``m1`` sits on the same node (its rotational inertia, a 0.1 m cube's, only keeps the rotation rows
regular), and ``CoordinateConstraint`` to ground hold the frame's x, z and Euler parameters ep1 .. ep3, so the
frame only translates along y: its y is ``y1``.  Cushion: the shared ``CoordinateSpringDamper`` on the frame's y
with the user force law ``cushion_law``; ``one-way`` coupling multiplies ``m1`` and the cushion law by
``ONE_WAY_MASS_FACTOR``; gravity is a mass-proportional load on the main body and on the modal body (Exudyn
projects it onto the modal coordinates).  The frame starts at ``v0``, the modal coordinates at rest: every point
moves at ``v0``, undeformed.

Modes.  The first ``n_modes`` clamped (fixed-interface) normal modes of crossval's own Hermite beam
(``crossval.reference.beam.assemble_beam``, ``fe_elements`` = 16 elements, fem's default mesh, tip mass in the
mass matrix), mass-normalised.  They are the Craig-Bampton basis of this body: its only interface is the clamped
root, whose constraint modes (a unit root translation or rotation) are rigid-body motions of the beam, which the
floating frame carries.  In the frame, with the rotation held, the equations are exactly fem's projected on the
kept modes: ``(m1 + m) y1_tt + (E^T M Psi) q_tt = -F``, ``(Psi^T M E) y1_tt + q_tt + Omega^2 q = 0``: the linear
theory (small elastic deformation in a frame that only translates), hence ``CAPABILITIES`` "linear", judged
against ``fem``.  The body goes through Exudyn's own FEM interface (``exudyn.FEM.ObjectFFRFreducedOrderInterface``),
which expects a mesh of nodes with three translations: the "mesh" is the beam axis, a point at the root, four
Gauss points per element carrying ``rho A`` times their weight, and the tip carrying ``m2``; the modes are
interpolated there by the Hermite functions.  Four Gauss points integrate products of cubics exactly, so the
interface's reduced mass matrix is the identity, its total mass ``rho A L + m2`` and its frame-mode coupling
``Phi_t^T M Psi`` equal ``E^T M Psi`` of the Hermite matrices to round-off (tested); the reduced stiffness is
``Omega^2``.  (The section's rotary inertia is not in the points: Euler-Bernoulli, as in ``fem``.)

Channels are linear functionals of the frame's y and the modal coordinates ``q``: ``tip_rel_disp = Psi(L) q``,
``tip_rel_acc = Psi(L) q_tt`` (relative by construction).  ``root_stress`` (``stress_recovery``):

- ``mode-displacement`` (default; what a modal body reports, "modal stress recovery"): ``sum_i sigma_i q_i``
  with ``sigma_i`` the clamp moment of mode i, ``(K - omega_i^2 M) phi_i`` at the root rotation, times ``r / I``;
- ``mode-acceleration``: the clamp's reaction from the modal solution (``K w + M a_abs`` at the root rotation, as
  ``fem`` takes it) plus the static response of the truncated modes to the base-acceleration load
  ``-(M E)(y1_tt - g)`` through the residual flexibility ``K^-1 - Psi Omega^-2 Psi^T``; the tip displacement gets
  the same static correction.  With all modes both equal ``fem``'s formula.

Measured against ``fem`` (defaults, 5e-6 s), error against the number of modes (baseline; tip_mass_10g):

- ``tip_rel_disp``: right from 2 modes: +0.13 %, -0.0044 %, +0.0006 %, < 0.0001 % at 1, 2, 3, 4 modes (+0.32,
  -0.012, +0.0013, -0.0004 %);
- ``tip_rel_acc``: 4 modes reach the step's floor: +0.009, -0.073, -0.050, -0.044, -0.041 % at 1, 2, 3, 4, 8
  (-0.20, -0.078, -0.13, -0.11, -0.10 %); -0.018 % (+0.060 %) at 2.5e-6 s, as for the other engines it is
  generalized-alpha's period error in mode 2;
- ``root_stress``, what it gets wrong: the mode-displacement sum misses the truncated modes' quasi-static share
  of the root moment, always low (unconservative) and converging only like ~n^-2: -5.46, -1.32, -0.57, -0.31,
  -0.13, -0.074, -0.033 % at 1, 2, 3, 4, 6, 8, 12 modes (-7.7, -1.9, -0.84, -0.46, -0.20, -0.11, -0.048 %);
  without a tip mass -0.79 % at 4 modes.  Mode acceleration removes it: -0.0028 % with one mode, < 0.001 % from
  two on, every scenario.
- frequencies: those of the Hermite FE it was built from (Exudyn's eigen solver on the body with the frame fixed
  returns them to 1e-8), so ``modes`` can give only ``n_modes`` of them.

Defaults: 4 modes (up to 12.7 kHz, 65x the first beam frequency: what a modal body of this beam would carry),
mode-displacement stress recovery, a 5e-6 s step.  Worst over the shipped scenarios: tip_rel_disp 0.0004 %,
tip_rel_acc 0.11 % (tip_mass_10g), root_stress -0.46 % (tip_mass_10g; -0.19 .. -0.46 %, -0.10 % on
large_deflection, against the linear ``fem``); with ``stress_recovery = "mode-acceleration"`` root_stress
0.0006 %.  Cost: 0.12 s per 50 ms drop (4 modes; 0.20 s with 8), 1.4 s for the 0.8 s ``physical_drop``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import linalg

from ...errors import SettingsError
from ...metrics import Tolerance
from ...reference.beam import assemble_beam, translation_vector
from ...reference.common import gauss_points, hermite
from ...result import TimeHistory
from ...scenario import Scenario
from ..base import Capabilities, Setting, main_body_factor
from .common import SOLVER_SETTINGS, ExudynBase, add_cushion, add_mass_loads, exudyn, node_sensors, quiet

#: the Euler-parameter rigid-body node of the floating frame: position (x, y, z), then ep0 .. ep3
Y = 1
#: frame coordinates held by the CoordinateConstraints to ground: x, z and ep1 .. ep3 (ep0 follows from the
#: Euler-parameter normalisation): the frame, i.e. the main body, only translates along y
FRAME_FIXED = (0, 2, 4, 5, 6)
#: Gauss points per Hermite element at which the modal body's mass points sit: 4 points integrate the products
#: of cubic shape functions (degree 6) exactly, so the lumped points reproduce the consistent mass matrix
GAUSS_POINTS = 4
#: the main body's rotational inertia: a 0.1 m steel-box-like cube (it only keeps the frame's rotation rows of the
#: mass matrix regular; the rotation is held by constraints and enters no result)
MAIN_BODY_SIZE = 0.1
STRESS_RECOVERY = ("mode-displacement", "mode-acceleration")


@dataclass(frozen=True)
class ModalBasis:
    """Clamped (fixed-interface) normal modes of the Hermite beam and the output maps of the modal coordinates."""

    omega2: np.ndarray  #: squared circular frequencies of the kept modes [1/s^2]
    shapes: np.ndarray  #: Hermite DOFs (w, w') of every node of each mode, mass-normalised, (2(n+1), modes)
    tip: np.ndarray  #: w(L) per modal coordinate
    stress: np.ndarray  #: modal root stress per modal coordinate (the mode's clamp moment r / I) [Pa]
    #: mode-acceleration recovery: root stress per modal coordinate, per modal acceleration and per base acceleration
    reaction_q: np.ndarray
    reaction_a: np.ndarray
    reaction_base: float
    tip_base: float  #: mode-acceleration: static tip displacement of the truncated modes per base acceleration
    points: np.ndarray  #: x of the mesh points (root, Gauss points, tip)
    point_masses: np.ndarray  #: their masses [kg]
    point_shapes: np.ndarray  #: w at the mesh points per modal coordinate, (points, modes)


def clamped_modes(scenario: Scenario, n_modes: int, fe_elements: int) -> ModalBasis:
    """The first ``n_modes`` clamped modes of crossval's Hermite beam (``assemble_beam``, tip mass included) and
    everything the channels need, from the same matrices as ``fem``."""
    beam = scenario.beam
    mass, stiffness = assemble_beam(beam.bending_stiffness, beam.mass_per_length, beam.length, fe_elements,
                                    beam.tip_mass)
    free = slice(2, None)
    omega2, vectors = linalg.eigh(stiffness[free, free], mass[free, free])
    omega2, vectors = omega2[:n_modes], vectors[:, :n_modes]
    shapes = np.zeros((mass.shape[0], n_modes))
    shapes[free] = vectors
    to_stress = beam.fibre_distance / beam.second_moment
    rigid = mass @ translation_vector(fe_elements)  # M E: the inertial load of a unit base acceleration
    # the root's rotation row of the beam: its clamp reaction moment is K w + M a_abs there (as in fem)
    k_root, m_root = stiffness[1, free], mass[1, free]
    # residual flexibility of the truncated modes: K^-1 minus the kept modes' part
    residual = linalg.inv(stiffness[free, free]) - vectors @ np.diag(1.0 / omega2) @ vectors.T
    static = residual @ -rigid[free]  # static response of the truncated modes to a unit base acceleration
    points, point_masses, point_shapes = _mass_points(scenario, fe_elements, shapes)
    return ModalBasis(
        omega2=omega2, shapes=shapes, tip=shapes[-2].copy(),
        stress=(k_root @ vectors - omega2 * (m_root @ vectors)) * to_stress,
        reaction_q=k_root @ vectors * to_stress, reaction_a=m_root @ vectors * to_stress,
        reaction_base=float(rigid[1] + k_root @ static) * to_stress, tip_base=float(static[-2]),
        points=points, point_masses=point_masses, point_shapes=point_shapes)


def _mass_points(scenario: Scenario, fe_elements: int, shapes: np.ndarray):
    """The modal body's mesh: the root, ``GAUSS_POINTS`` Gauss points per element carrying ``rho A`` times the
    Gauss weight, and the tip carrying the tip mass; the modes interpolated there by the Hermite functions."""
    beam = scenario.beam
    l = beam.length / fe_elements
    xi, weight = gauss_points(GAUSS_POINTS)
    shape_functions, _, _ = hermite(xi, l)
    points, masses, values = [0.0], [0.0], [np.zeros(shapes.shape[1])]
    for e in range(fe_elements):
        points += list((e + xi) * l)
        masses += list(beam.mass_per_length * l * weight)
        values += list(shape_functions @ shapes[2 * e:2 * e + 4])
    points.append(beam.length)
    masses.append(beam.tip_mass)
    values.append(shapes[-2])
    return np.array(points), np.array(masses), np.array(values)


@dataclass
class _Model:
    system: Any  #: exudyn.SystemContainer (owns mbs; keep alive)
    mbs: Any
    sensors: dict
    basis: ModalBasis
    frame_coordinates: list  #: ODE2 indices of the frame node (fixing them fixes the main body)
    modal_body: int  #: the ObjectFFRFreducedOrder
    user_function: Any


_TARGET = ("accuracy target of 4 clamped modes, mode-displacement stress recovery, at 5e-6 s; measured worst at "
           "defaults {} over the shipped scenarios")


class ExudynModalEngine(ExudynBase):
    """Modally reduced flexible body (ObjectFFRFreducedOrder, clamped modes of crossval's Hermite beam) in Exudyn."""

    name = "exudyn-modal"
    #: measured peak / plan: 1.40-1.51 (tracemalloc; Engine.MEMORY_FACTOR)
    MEMORY_FACTOR = 1.6
    description = "Exudyn: floating-frame modal body (clamped modes of the Hermite beam), generalized-alpha"
    SETTINGS = {
        "n_modes": Setting(4, "clamped modes kept in the modal body"),
        "fe_elements": Setting(16, "Hermite elements of the beam the modes are computed from"),
        "stress_recovery": Setting("mode-displacement", "mode-displacement (sum of modal stresses, as modal bodies "
                                   "report) | mode-acceleration (clamp reaction plus the truncated modes' static "
                                   "response)", choices=STRESS_RECOVERY),
        **SOLVER_SETTINGS,
        "newton_tolerance": Setting(1e-6, "Newton absolute tolerance [N]"),
        "user_function": Setting("symbolic", "cushion force law: symbolic | python", choices=("symbolic", "python")),
    }
    LADDERS = {
        # the modal truncation (n_modes) sets the stress; the step sets tip_rel_acc; the FE mesh of the modes is fem's
        "quick": [{"n_modes": n} for n in (1, 2, 3)] + [{"n_modes": 4, "dt": 1e-5}, {"n_modes": 8}],
        "full": [{"n_modes": n} for n in (1, 2, 3, 6, 8, 12)]
        + [{"dt": h} for h in (2e-5, 1e-5, 2.5e-6)] + [{"fe_elements": 32}],
    }
    TOLERANCES = {
        "tip_rel_disp": Tolerance(0.001, 0.0, _TARGET.format("0.0004 %")),
        "tip_rel_acc": Tolerance(0.003, 0.0, _TARGET.format("0.11 % (tip_mass_10g: mode 2 phase, step)")),
        "root_stress": Tolerance(0.006, 0.0, _TARGET.format("-0.46 % (tip_mass_10g), the modal truncation of the "
                                                            "mode-displacement sum, always low (mode acceleration: "
                                                            "0.0006 %)")),
    }
    CAPABILITIES = Capabilities("linear", modes=True, simulator="exudyn")
    BENCH_TARGET_S = 0.3
    COST_HINT_S = 0.3  # scheduling weight of ``all`` (Engine.COST_HINT_S), not a target

    def validate(self, scenario: Scenario, settings: dict) -> None:
        super().validate(scenario, settings)
        if settings["n_modes"] > 2 * settings["fe_elements"]:
            raise SettingsError(f"{self.name}.n_modes: {settings['n_modes']} modes asked, {settings['fe_elements']} "
                                f"Hermite elements have {2 * settings['fe_elements']}; raise fe_elements")

    def cost(self, scenario: Scenario, settings: dict) -> float:
        return scenario.drop.duration / self.time_step(scenario, settings) * (settings["n_modes"] + 7)

    def _run(self, scenario: Scenario, settings: dict) -> TimeHistory:
        model, kind, time, channels, step = self.simulate(scenario, settings, _build, _channels)
        top = math.sqrt(model.basis.omega2[-1]) / (2 * math.pi)
        return TimeHistory(
            time=time, channels=channels, engine=self.name, scenario=scenario.name,
            settings={"dt_used": step, "user_function_used": kind, "highest_mode_hz": top},
            notes=[f"ObjectFFRFreducedOrder with {settings['n_modes']} clamped modes (up to {top:.0f} Hz) of "
                   f"{settings['fe_elements']} Hermite elements, {settings['stress_recovery']} stress recovery, "
                   f"{settings['solver']} (rho_inf {settings['spectral_radius']:g}), h = {step:.3g} s, "
                   f"{kind} cushion user function"],
        )

    def _modes(self, scenario: Scenario, settings: dict, count: int) -> np.ndarray:
        """The modal body's frequencies [Hz] by ComputeODE2Eigenvalues with the frame (the main body) fixed."""
        if count > settings["n_modes"]:
            raise SettingsError(f"{self.name}: {count} modes asked, the modal body has n_modes = "
                                f"{settings['n_modes']}; raise n_modes")
        model, _ = _build(scenario, settings)
        mbs = model.mbs
        n_free = mbs.systemData.ODE2Size() - len(model.frame_coordinates)
        with quiet():
            frequencies, _ = mbs.ComputeODE2Eigenvalues(
                constrainedCoordinates=model.frame_coordinates, ignoreAlgebraicEquations=True,
                convert2Frequencies=True, numberOfEigenvalues=n_free)
        return np.asarray(frequencies[:count])


def _build(scenario: Scenario, settings: dict) -> tuple[_Model, str]:
    """The floating-frame modal body on the main body, through Exudyn's own FEM interface."""
    import scipy.sparse
    from exudyn.FEM import FEMinterface, ObjectFFRFreducedOrderInterface
    from exudyn.itemInterface import CoordinateConstraint, MarkerNodeCoordinate, NodePointGround, ObjectRigidBody

    drop = scenario.drop
    factor = main_body_factor(scenario)
    gravity = [0.0, drop.gravity if drop.gravity_during_impact else 0.0, 0.0]
    basis = clamped_modes(scenario, settings["n_modes"], settings["fe_elements"])
    # the "mesh" Exudyn's FEM interface reduces: mass points on the beam axis, modes as y displacements
    n_points = len(basis.points)
    fem = FEMinterface()
    fem.nodes = {"Position": np.column_stack([basis.points, np.zeros(n_points), np.zeros(n_points)])}
    fem.massMatrix = scipy.sparse.diags(np.repeat(basis.point_masses, 3)).tocsr()
    fem.stiffnessMatrix = scipy.sparse.csr_matrix((3 * n_points, 3 * n_points))  # replaced by the modal one below
    mode_basis = np.zeros((3 * n_points, settings["n_modes"]))
    mode_basis[1::3] = basis.point_shapes
    fem.modeBasis = {"matrix": mode_basis, "type": "NormalModes"}
    with quiet():
        cms = ObjectFFRFreducedOrderInterface(fem)  # mass, centre of mass, inertia and the FFRF invariants
    cms.stiffnessMatrixReduced = np.diag(basis.omega2)  # the modes are mass-normalised: M_red = I, K_red = Omega^2

    system = exudyn.SystemContainer()
    mbs = system.AddSystem()
    with quiet():
        from ...reference.common import rayleigh_beta

        added = cms.AddObjectFFRFreducedOrder(mbs, positionRef=[0.0, 0.0, 0.0],
                                              initialVelocity=[0.0, scenario.initial_velocity, 0.0],
                                              stiffnessProportionalDamping=rayleigh_beta(scenario.beam))
    frame, modal, body = added["nRigidBody"], added["nGenericODE2"], added["oFFRFreducedOrder"]
    inertia = scenario.main_body.mass * factor * MAIN_BODY_SIZE**2 / 6.0
    main_body = mbs.AddObject(ObjectRigidBody(nodeNumber=frame, mass=scenario.main_body.mass * factor,
                                              inertia=[inertia] * 3 + [0.0] * 3))
    ground = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=mbs.AddNode(NodePointGround()), coordinate=0))
    for coordinate in FRAME_FIXED:
        held = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=frame, coordinate=coordinate))
        mbs.AddObject(CoordinateConstraint(markerNumbers=[ground, held]))
    if drop.gravity_during_impact:
        add_mass_loads(mbs, [main_body, body], gravity)
    user_function, kind = add_cushion(mbs, frame, Y, scenario, settings["user_function"], factor)

    sensors = node_sensors(mbs, {"frame": frame, "modal": modal})
    mbs.Assemble()
    frame_coordinates = [int(i) for i in mbs.systemData.GetNodeLTGODE2(frame)]
    return _Model(system, mbs, sensors, basis, frame_coordinates, body, user_function), kind


def _channels(scenario: Scenario, settings: dict, model: _Model) -> tuple[np.ndarray, dict]:
    """The channels as linear functionals of the frame's y and the modal coordinates."""
    data = {name: model.mbs.GetSensorStoredData(sensor) for name, sensor in model.sensors.items()}
    basis = model.basis
    q, q_tt = data["modal"][:, 1:], data["modal_tt"][:, 1:]
    y1, y1_tt = data["frame"][:, 1 + Y], data["frame_tt"][:, 1 + Y]
    drop = scenario.drop
    # the beam's load is -(M E) times the base acceleration relative to gravity
    base = y1_tt - (drop.gravity if drop.gravity_during_impact else 0.0)
    if settings["stress_recovery"] == "mode-displacement":
        tip, stress = q @ basis.tip, q @ basis.stress
    else:
        tip = q @ basis.tip + basis.tip_base * base
        stress = q @ basis.reaction_q + q_tt @ basis.reaction_a + basis.reaction_base * base
    channels = {"main_disp": y1, "main_acc": y1_tt, "tip_rel_disp": tip, "tip_rel_acc": q_tt @ basis.tip,
                "root_stress": stress}
    return data["frame"][:, 0], {name: np.array(values, dtype=float) for name, values in channels.items()}
