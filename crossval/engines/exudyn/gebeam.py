"""Exudyn engine ``exudyn-gebeam``: the beam as geometrically exact (Reissner) 2D beam elements on the main body.

Model.  Exudyn's y axis is the drop direction (downward positive), x runs along the beam, and a node rotation
theta turns x towards y, so ``theta = y2_x`` at small rotation.  The beam is ``n`` ``ObjectBeamGeometricallyExact2D``
elements (Simo-Reissner: axial, shear and bending strains of a planar Cosserat rod, exact for any rotation) on
``NodeRigidBody2D`` nodes (x, y, theta), laid out by ``exudyn.beams.GenerateBeamElementsAlongLine``.  ``element =
"quadratic"`` (default) uses the 3-node element (quadratic displacement and rotation, stiffness by 3-point Gauss);
``"linear"`` the 2-node one (one-point integration of all strains, the classical lock-free Timoshenko element).
The main body is a ``MassPoint2D`` of mass ``m1`` on the root node, and the clamp fixes the root's x and theta to
ground by the helper's two ``CoordinateConstraint``.  Why not a separate rigid body with a joint: the main body
only translates, so the root node's y *is* ``y1``; a body plus a joint would add coordinates and a 3-row constraint
to say the same, and the clamp moment would be one of several multipliers instead of the one of the theta
constraint.  It also keeps the model the same as the ANCF ``exudyn`` engine's except for the element, which is
what the comparison of the two Exudyn beams is about.  The tip mass is a ``MassPoint2D`` on the last node.
Every node starts at ``v0`` downward (the helper leaves them at rest: a beam at rest on a moving clamp would be a
spurious impact), undeformed; gravity (``drop.gravity_during_impact``) is a mass-proportional load on the elements
and on both point masses.  Cushion: the shared ``CoordinateSpringDamper`` on the root's y with the user force law
``cushion_law`` (``crossval/engines/exudyn/common.py``); ``one-way`` coupling multiplies ``m1`` and the cushion law
by ``ONE_WAY_MASS_FACTOR`` as the other engines do.

Section (``section_properties``).  ``EI``, ``EA = E A``, ``rho A`` from the scenario.  Shear stiffness: the
physical value is ``kappa G A`` with ``G = E / (2 (1 + nu))``, ``nu = 0.3`` (steel; the scenario gives no nu) and
Cowper's ``kappa = 6 (1 + nu) / (7 + 6 nu) = 0.886`` for a solid circle.  Rotary inertia: the element's own
``crossSectionInertia`` term, ``rho J`` per unit length with ``J = I`` (the section's second moment about the
bending axis), interpolated like the rotation in the element's consistent mass matrix.  The shipped model
(PHYSICS.md, ``fem``, ``fem-nl``) is Euler-Bernoulli, so the default is its limit: ``shear = "stiff"`` multiplies
``kappa G A`` by ``STIFF_SHEAR_FACTOR`` = 100 and ``rotary_inertia = false`` keeps ``1e-4`` of ``rho I`` (zero
would leave the rotation coordinates massless, which ComputeODE2Eigenvalues refuses).  What the Timoshenko terms
do for this slender beam (L / r = 33), measured with 16 quadratic elements against the Euler-Bernoulli roots
(PHYSICS.md), baseline: ``shear = "physical"`` and ``rotary_inertia = true`` give f1 -0.1184 %, f2 -1.04 %,
f3 -2.7 %; shear alone f1 -0.1067 %, rotary inertia alone f1 -0.0128 %.  The first-order Timoshenko estimate
(:func:`timoshenko_estimate`: shear compliance ``int Q^2 / kappa G A`` over ``int M^2 / EI`` of the Euler-Bernoulli
mode, plus ``int rho I phi'^2`` over its kinetic energy) gives f1 -0.1068 % (shear) - 0.0118 % (rotary) =
-0.1186 %, f2 -1.06 %, f3 -2.86 %: the element carries the Timoshenko beam, and on the peaks the physical section
moves tip_rel_disp by +0.24 %, tip_rel_acc by +0.50 % and root_stress by +0.02 % against ``fem`` (8 elements,
baseline): the model difference, not an error, and larger than the numerical one, hence the Euler-Bernoulli
default.  With the stiff shear what is left of the correction is 1/100 of it (f1 -0.001 %, f5 -0.066 % at 32
elements).  The stiff shear costs one thing: a Newton residual floor from round-off that grows with the absolute
displacement (1.0e-6 N at 0.03 m, 1.2e-5 N at 0.26 m in ``physical_drop``'s flight), hence ``newton_tolerance``
1e-4 N (it moves no peak by more than 4e-6 relative against 3e-7).

Newton.  Exudyn stops Newton when the residual is below the absolute tolerance *or* below 1e-8 of the step's
first residual; that first residual is the whole system's, dominated by the main body's equation, and the beam's
rotation coordinates carry forces ~1e-10 of it (their inertia is the 1e-4 floor of ``rho I``).  Under one-way
coupling the main body and cushion are 1e4 times heavier (``ONE_WAY_MASS_FACTOR``), the relative criterion is met
while the beam's equations are not, and the unconverged beam rings at 60-350 kHz in ``tip_rel_acc`` -- more so the
smaller the step.  Measured on the held-out product "linear bilateral cushion, steel rod, one-way"
(``tests/test_held_out.py``; fem-nl converged to 0.008 %), 8 elements: tip_rel_acc +0.25 / +0.62 / +2.0 / +2.4 /
+4.3 % at 8 / 4 / 2 / 1 / 0.5 us, the default (4.08 us) +0.41 %; the same product with a 20 kg body +7.6 %, without
its tip mass +60 %; tightening ``newton_tolerance`` changes nothing.  So the engine sets
``NEWTON_RELATIVE_TOLERANCE = 0``: the absolute tolerance alone, already scaled to the scenario's forces
(``common.tolerance_scale``), decides.  The held-out product is then +0.0015 % at the default step (+0.12 / +0.20 /
-0.07 / +0.04 % at 8 / 5 / 4 / 2 us: mode 3's phase, below), the 20 kg one +0.075 %, the one without tip mass
+0.07 %; every two-way shipped drop is unchanged bit for bit (Newton met the absolute tolerance there first) and
``shock_half_sine`` (one-way by the same factor) moves tip_rel_acc from -0.016 to -0.035 % (its modal estimate below:
-0.023 %), at the same cost.

Mode content of the tip acceleration peak.  The step and mesh errors of ``tip_rel_acc`` are the phase drift of
modes 2, 3, ... over the window: the linear modal response of the beam to the main body's motion, with each mode's
frequency shifted by generalized-alpha's period error ``(omega h)^2 / 12`` and the elements' own error, reproduces
the measured errors above to ~0.02 %.  On the shipped drops modes 2 and 3 carry <= 0.9 % and <= 0.09 % of that peak
(tip_mass_10g); on a linear cushion (e = 0) the peak is mostly the free vibration excited by the contact's jerk and
they carry 1.7 % and 0.2 % (the held-out steel rod), 3.3 % and 0.43 % with a 2 g tip mass on a 60 mm rod.  Mode 3
then drifts by a good part of a cycle over the window at the defaults (its 8-element frequency error is +0.11 %,
the step's period error 2e-3 at 4 us), so up to its share is the engine's error there: on the steel rod
-0.07 .. +0.20 % with the step (above), 0.23 % two-way; on the 2 g product (tip mass ratio 0.34, outside
``VALIDATED``) 0.39 % at the defaults against fem at 64 elements, and 0.02-0.39 % with 12-24 elements and 0.7-2
us without converging (its modes 3-6 stay out of phase with fem's: the stiff shear's residual 1/100 of the
Timoshenko correction, -0.02 % on f3, -0.04 % on f5, drifts them too).  See docs/physics.md.

Channels.  ``main_disp``/``main_acc`` are the root node's y and its acceleration; ``tip_rel_disp``/``tip_rel_acc``
tip minus root (a float64 difference of two ~500 m/s^2 accelerations: ~1e-13 m/s^2 of rounding).  ``root_stress =
M_root r / I`` with ``M_root`` the Lagrange multiplier of the clamp's theta constraint (``stress_method =
"multiplier"``; ``root_stress = -lambda r / I``, the sign of ``-E r y2_xx(0)``, checked against ``fem``).  Measured
at 1e-5 s against ``fem``, baseline: the multiplier is within 0.007 % from 2 quadratic elements on (0.14 % at 4
linear ones, 0.002 % at 32), whereas the element's own bending moment at x = 0 (``stress_method = "torque"``,
``TorqueLocal`` at the element's local -l/2) converges like ``n^-2`` with quadratic elements (1.46, 0.36,
0.092, 0.025 % at 2, 4, 8, 16) and like ``n^-1`` with linear ones (constant moment per element: 15.9, 8.2, 4.2,
2.1 % at 4 .. 32): the multiplier is the default.

Solver: the shared fixed-step implicit integration of ``common.py`` (generalized-alpha, rho_inf 1).

Defaults (measured against ``fem`` defaults on every shipped scenario, ``tests/test_exudyn_models.py``): 8 quadratic
elements and a 5e-6 s step.  Elements: at 2.5e-6 s the three peaks are the same from 6 to 16 elements to 0.001 %
(tip_rel_disp, root_stress); tip_rel_acc wanders within +-0.06 % with the mesh (tip_mass_10g; mode 2's phase over
~100 cycles, as for the other engines).  Frequencies at 8 elements: f1 -0.0007 %, f2 +0.004 %, f3 +0.10 %, f4
+0.48 %, f5 +1.4 % (quadratic: ~n^-4; linear elements converge like n^-2: f1 +0.044 / 0.010 / 0.0016 % at 16 / 32 /
64, and need 64 elements for the peaks of 8 quadratic ones); ``modes`` therefore uses at least
``MODES_MIN_ELEMENTS`` = 16 elements (all five within 0.03 %, as ``fem`` uses at least 20).  Step: tip_rel_acc,
baseline, -0.164 / -0.088 / -0.015 / -0.017 % at 1e-5 / 5e-6 / 2.5e-6 / 1.25e-6 s (generalized-alpha's period error
in mode 2); tip_rel_disp and root_stress move < 0.002 % over that range.  Worst at the defaults over the shipped
scenarios: tip_rel_disp 0.0054 %, tip_rel_acc 0.088 % (baseline), root_stress 0.0044 % (cushion_e_1000).  The
residual 0.005 % of displacement and stress at e = 1000 N/cm^3 is the geometric nonlinearity, not an error: the
draft large-rotation reference (``crossval/reference/fem_nl.py``, 16 elements, 5e-6 s) differs from ``fem`` by
-0.008 % and -0.005 % there, and this engine from it by +0.0025 % and +0.0004 %.  On ``large_deflection`` (w/L ~
10 %) the engine is -0.17 / -0.31 / +0.075 % off ``fem`` and within 0.003 / 0.009 / 0.003 % of that draft
``fem-nl``.  Cost: 0.18 s per 50 ms drop (the ANCF ``exudyn`` engine 0.10 s), 2.8 s for the 0.8 s ``physical_drop``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ...errors import SettingsError
from ...metrics import Tolerance
from ...result import TimeHistory
from ...scenario import Scenario
from ..base import Capabilities, Setting, main_body_factor
from .common import SOLVER_SETTINGS, STORED, ExudynBase, exudyn, mount_beam, node_channels, node_sensors, quiet

#: the coordinates of a ``NodeRigidBody2D``: position (x, y) and the rotation theta of the cross-section
X, Y, THETA = range(3)
#: the clamp to ground: the root's axial position and its rotation (``y2_x(0) = 0``), in this order
CLAMP = (X, THETA)
#: Poisson's ratio of the beam (steel); the scenario gives E only, the shear modulus needs it
POISSON = 0.3
#: ``shear = "stiff"``: the physical shear stiffness times this (Euler-Bernoulli limit; see the module docstring)
STIFF_SHEAR_FACTOR = 100.0
#: ``rotary_inertia = false``: the cross-section's rotary inertia ``rho I`` times this, not zero: the rotation
#: coordinates need some mass for ComputeODE2Eigenvalues (its mass matrix must be positive definite)
ROTARY_INERTIA_FLOOR = 1e-4
#: nodes per element -> the setting's name
ELEMENT_ORDERS = {"quadratic": 3, "linear": 2}
#: ``modes`` uses at least this many elements (8 quadratic ones put f5 1.4 % high; 16 all five within 0.03 %)
MODES_MIN_ELEMENTS = 16


def shear_coefficient(poisson: float = POISSON) -> float:
    """Timoshenko shear coefficient of a solid circular section, ``kappa = 6 (1 + nu) / (7 + 6 nu)`` (Cowper)."""
    return 6.0 * (1.0 + poisson) / (7.0 + 6.0 * poisson)


def section_properties(scenario: Scenario, settings: dict) -> dict[str, float]:
    """The element's section parameters: mass per length, rotary inertia, EI, EA and the shear stiffness GA."""
    beam = scenario.beam
    shear_modulus = beam.youngs_modulus / (2.0 * (1.0 + POISSON))
    shear = shear_coefficient() * shear_modulus * beam.area
    rotary = beam.density * beam.second_moment
    from ...reference.common import rayleigh_beta

    beta = rayleigh_beta(beam)  # stiffness-proportional damping of every strain rate
    return {
        "bendingDamping": beta * beam.bending_stiffness, "axialDamping": beta * beam.youngs_modulus * beam.area,
        "shearDamping": beta * shear * (STIFF_SHEAR_FACTOR if settings["shear"] == "stiff" else 1.0),
        "massPerLength": beam.mass_per_length,
        "crossSectionInertia": rotary * (1.0 if settings["rotary_inertia"] else ROTARY_INERTIA_FLOOR),
        "bendingStiffness": beam.bending_stiffness,
        "axialStiffness": beam.youngs_modulus * beam.area,
        "shearStiffness": shear * (STIFF_SHEAR_FACTOR if settings["shear"] == "stiff" else 1.0),
    }


def timoshenko_estimate(beam, count: int = 3, n_elements: int = 400) -> np.ndarray:
    """First-order Timoshenko corrections ``df / f`` of the clamped beam's first ``count`` frequencies relative to
    Euler-Bernoulli, one row (shear, rotary inertia) per mode.

    Shear: ``-1/2 int Q^2 / (kappa G A) dx / int M^2 / EI dx`` (the shear compliance under the Euler-Bernoulli
    mode's own moment ``M = EI phi''`` and shear force ``Q = -EI phi'''``); rotary inertia: ``-1/2 int rho I phi'^2 dx
    / (int rho A phi^2 dx + m2 phi(L)^2)``.  The modes are those of ``n_elements`` Hermite elements
    (``crossval.reference.beam``), mass-normalised, so the kinetic norm is 1.
    """
    from scipy import linalg

    from ...reference.beam import assemble_beam
    from ...reference.common import gauss_points, hermite

    mass, stiffness = assemble_beam(beam.bending_stiffness, beam.mass_per_length, beam.length, n_elements,
                                    beam.tip_mass)
    _, vectors = linalg.eigh(stiffness[2:, 2:], mass[2:, 2:])
    l = beam.length / n_elements
    shear = shear_coefficient() * beam.youngs_modulus / (2.0 * (1.0 + POISSON)) * beam.area
    xi, weight = gauss_points(4)
    _, d1, d2 = hermite(xi, l)  # Hermite first and second derivatives at the Gauss points
    d3 = np.array([12.0, 6 * l, -12.0, 6 * l]) / l**3  # constant per element
    out = np.zeros((count, 2))
    for k in range(count):
        shape = np.concatenate([[0.0, 0.0], vectors[:, k]])
        elements = np.stack([shape[2 * e:2 * e + 4] for e in range(n_elements)])
        bending = beam.bending_stiffness * l * np.sum(weight * (elements @ d2.T) ** 2)
        shear_energy = l * np.sum((beam.bending_stiffness * (elements @ d3)) ** 2) / shear
        rotary = beam.density * beam.second_moment * l * np.sum(weight * (elements @ d1.T) ** 2)
        out[k] = -0.5 * shear_energy / bending, -0.5 * rotary
    return out


@dataclass
class _Model:
    """An assembled Exudyn system plus what the channels and the modal analysis need."""

    system: Any  #: exudyn.SystemContainer (owns mbs; keep alive)
    mbs: Any  #: exudyn.MainSystem
    sensors: dict  #: name -> SensorIndex
    coordinates: np.ndarray  #: ODE2 index of coordinate c (X, Y, THETA) of beam node i at [i, c]
    user_function: Any  #: the cushion law; a symbolic one must outlive the run

    @property
    def main_body_coordinates(self) -> list[int]:
        """ODE2 indices of the root's x, y and rotation: fixing them fixes the main body."""
        return [int(i) for i in self.coordinates[0]]


#: accuracy target against the reference of the engine's kinematics; measured at the defaults (module docstring)
_TARGET = ("accuracy target of 8 quadratic Reissner elements (Euler-Bernoulli limit) at 5e-6 s; measured worst at "
           "defaults {} % over the shipped scenarios without large deflection")


class ExudynGebeamEngine(ExudynBase):
    """Geometrically exact (Reissner) 2D beam in Exudyn on the main-body node, clamp by coordinate constraints."""

    name = "exudyn-gebeam"
    #: measured peak / plan: 1.04-1.05 (tracemalloc; Engine.MEMORY_FACTOR)
    MEMORY_FACTOR = 1.15
    description = "Exudyn: 2D geometrically exact (Reissner) beam elements, shear stiff by default, generalized-alpha"
    SETTINGS = {
        "n_elements": Setting(8, "Reissner beam elements along the beam"),
        "element": Setting("quadratic", "quadratic (3 nodes) | linear (2 nodes, one-point integration)",
                           choices=tuple(ELEMENT_ORDERS)),
        **SOLVER_SETTINGS,
        "newton_tolerance": Setting(1e-4, "Newton absolute tolerance [N]; the stiff shear's round-off floor grows "
                                    "with the displacement (1e-5 N at 0.26 m)"),
        "user_function": Setting("symbolic", "cushion force law: symbolic | python", choices=("symbolic", "python")),
        "shear": Setting("stiff", f"stiff (kappa G A x {STIFF_SHEAR_FACTOR:g}: Euler-Bernoulli limit) | physical "
                         f"(kappa G A, kappa = 6(1+nu)/(7+6nu), nu = {POISSON})", choices=("stiff", "physical")),
        "rotary_inertia": Setting(False, f"cross-section rotary inertia rho I (false: x {ROTARY_INERTIA_FLOOR:g}, "
                                  "the Euler-Bernoulli limit)"),
        "stress_method": Setting("multiplier", "root stress from the clamp multiplier | the first element's "
                                 "bending moment at x = 0", choices=("multiplier", "torque")),
    }
    LADDERS = {
        # quadratic Reissner elements with the clamp multiplier: the peaks are mesh-converged from ~4 elements; the
        # step sets generalized-alpha's error of tip_rel_acc; linear elements converge like n^-2
        "quick": [{"n_elements": 2}, {"n_elements": 4}, {"n_elements": 4, "dt": 2e-5},
                  {"n_elements": 8, "dt": 2e-5}, {"n_elements": 8, "dt": 1e-5}],
        "full": [{"n_elements": n} for n in (2, 3, 4, 6, 12, 16)]
        + [{"n_elements": 8, "dt": h} for h in (4e-5, 2e-5, 1e-5, 2.5e-6, 1.25e-6)]
        + [{"element": "linear", "n_elements": n} for n in (8, 16, 32)],
    }
    TOLERANCES = {
        "tip_rel_disp": Tolerance(0.001, 0.0, _TARGET.format("0.0054 (e = 1000 N/cm^3: the geometric nonlinearity)")),
        "tip_rel_acc": Tolerance(0.003, 0.0, _TARGET.format("0.088 (baseline: mode 2 phase, step)")),
        "root_stress": Tolerance(0.001, 0.0, _TARGET.format("0.0044 (e = 1000 N/cm^3: the geometric nonlinearity)")),
    }
    CAPABILITIES = Capabilities("large-rotation", modes=True, simulator="exudyn")
    BENCH_TARGET_S = 0.5
    COST_HINT_S = 0.5  # scheduling weight of ``all`` (Engine.COST_HINT_S), not a target
    #: Newton is held to the absolute ``newton_tolerance`` alone (module docstring, "Newton"): Exudyn's relative
    #: criterion, 1e-8 of the step's first residual, is met on the main body's equation while the beam's are not
    NEWTON_RELATIVE_TOLERANCE = 0.0

    def cost(self, scenario: Scenario, settings: dict) -> float:
        nodes = settings["n_elements"] * (ELEMENT_ORDERS[settings["element"]] - 1) + 1
        return scenario.drop.duration / self.time_step(scenario, settings) * 3 * nodes

    def _run(self, scenario: Scenario, settings: dict) -> TimeHistory:
        model, kind, time, channels, step = self.simulate(scenario, settings, _build, _channels)
        return TimeHistory(
            time=time, channels=channels, engine=self.name, scenario=scenario.name,
            settings={"dt_used": step, "user_function_used": kind},
            notes=[f"{settings['n_elements']} {settings['element']} Reissner beam elements ({settings['shear']} shear, "
                   f"rotary inertia {'on' if settings['rotary_inertia'] else 'off'}), {settings['solver']} "
                   f"(rho_inf {settings['spectral_radius']:g}), h = {step:.3g} s, {kind} cushion user function, "
                   f"root stress from the clamp {settings['stress_method']}"],
        )

    def _modes(self, scenario: Scenario, settings: dict, count: int) -> np.ndarray:
        """Bending frequencies [Hz] by ComputeODE2Eigenvalues with the main body fixed (root x, y, rotation), with
        at least ``MODES_MIN_ELEMENTS`` elements."""
        settings = {**settings, "n_elements": max(settings["n_elements"], MODES_MIN_ELEMENTS)}
        model, _ = _build(scenario, settings)
        mbs, fixed = model.mbs, model.main_body_coordinates
        n_free = mbs.systemData.ODE2Size() - len(fixed)
        with quiet():
            frequencies, vectors = mbs.ComputeODE2Eigenvalues(
                constrainedCoordinates=fixed, ignoreAlgebraicEquations=True, convert2Frequencies=True,
                numberOfEigenvalues=n_free)
        spacing = scenario.beam.length / (len(model.coordinates) - 1)
        bending = [f for f, v in zip(frequencies, np.asarray(vectors).T) if _is_bending(v, model.coordinates, spacing)]
        if len(bending) < count:
            raise SettingsError(f"{self.name}: {count} bending modes asked, {settings['n_elements']} elements give "
                                f"{len(bending)}; raise n_elements")
        return np.asarray(bending[:count])


def _build(scenario: Scenario, settings: dict) -> tuple[_Model, str]:
    """Assemble the Reissner beam on the main body; return it and the user-function kind actually used."""
    from exudyn.beams import GenerateBeamElementsAlongLine
    from exudyn.itemInterface import ObjectBeamGeometricallyExact2D, SensorBody, SensorObject

    beam, drop = scenario.beam, scenario.drop
    factor = main_body_factor(scenario)
    gravity = [0.0, drop.gravity if drop.gravity_during_impact else 0.0, 0.0]
    system = exudyn.SystemContainer()
    mbs = system.AddSystem()
    # nodes (NodeRigidBody2D: x, y, theta), elements with their gravity loads, the clamp's two CoordinateConstraints
    template = ObjectBeamGeometricallyExact2D(nodeNumbers=[-1] * ELEMENT_ORDERS[settings["element"]],
                                              **section_properties(scenario, settings))
    line = GenerateBeamElementsAlongLine(
        mbs, positionStart=[0.0, 0.0, 0.0], positionEnd=[beam.length, 0.0, 0.0],
        numberOfElements=settings["n_elements"], beamTemplate=template, gravity=gravity,
        groundConstraintsStart=[c in CLAMP for c in range(3)])
    nodes = line["nodes"]  # in order along the beam (mid nodes of quadratic elements included)
    root, tip = nodes[0], nodes[-1]
    clamp_rotation = line["constraintObjects"][CLAMP.index(THETA)]
    user_function, kind = mount_beam(mbs, nodes, 3, scenario, settings, factor, gravity)

    ovt = exudyn.OutputVariableType
    sensors = node_sensors(mbs, {"root": root, "tip": tip})
    if settings["stress_method"] == "multiplier":
        sensors["stress"] = mbs.AddSensor(SensorObject(objectNumber=clamp_rotation, outputVariableType=ovt.Force,
                                                       **STORED))
    else:  # the element's local position runs over [-l/2, l/2]: x = 0 of the beam is -l/2 of element 0
        element = beam.length / settings["n_elements"]
        sensors["stress"] = mbs.AddSensor(SensorBody(bodyNumber=line["elements"][0], localPosition=[-element / 2, 0, 0],
                                                     outputVariableType=ovt.TorqueLocal, **STORED))
    mbs.Assemble()
    coordinates = np.array([mbs.systemData.GetNodeLTGODE2(node) for node in nodes])
    return _Model(system, mbs, sensors, coordinates, user_function), kind


def _channels(scenario: Scenario, settings: dict, model: _Model) -> tuple[np.ndarray, dict]:
    """The five channels from the stored sensors (column 0 the time, then the sensor's values in order)."""
    data = {name: model.mbs.GetSensorStoredData(sensor) for name, sensor in model.sensors.items()}
    beam = scenario.beam
    if settings["stress_method"] == "multiplier":
        # the clamp's reaction moment lambda = EI y2_xx(0); sigma = -E r y2_xx(0)
        moment = data["stress"][:, 1]
    else:  # TorqueLocal (mx, my, mz): the bending moment EI theta_x is mz
        moment = data["stress"][:, 3]
    return node_channels(data, -moment * beam.fibre_distance / beam.second_moment)


def _is_bending(vector: np.ndarray, coordinates: np.ndarray, spacing: float) -> bool:
    """A mode is bending if its transverse coordinates (y, theta times the node spacing) outweigh the axial x."""
    rotation = spacing * np.linalg.norm(vector[coordinates[:, THETA]])  # radians times metres: comparable with y
    transverse = np.hypot(np.linalg.norm(vector[coordinates[:, Y]]), rotation)
    return bool(transverse > np.linalg.norm(vector[coordinates[:, X]]))
