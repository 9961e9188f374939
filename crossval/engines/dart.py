"""``dart``: the hinge chain of ``mujoco`` and ``drake`` in DART (dartpy), advanced by DART's own fixed step.

Model.  The same discrete chain as ``crossval/engines/mujoco/chain.py`` (its docstring has the reasoning) and
``crossval/engines/drake.py``: one DART ``Skeleton`` whose root is the main body on a ``PrismaticJoint`` ``drop``
to the world with the axis ``(0, 0, -1)`` (z up, so its position is ``y1``), then ``N`` ``RevoluteJoint`` hinges
``hinge0`` (the clamp) .. ``hinge{N-1}`` about ``+y``, each carrying a link ``link<i>`` of length ``h = L / N``
whose frame sits at the hinge (DART's rotation about +y takes +x to -z: a positive angle turns the beam down,
checked by tests/test_dart.py).  Each link has the mass ``rho A h`` at its midpoint with the in-plane inertia of
``crossval.reference.chain.link_properties``; the tip mass is a point at ``x = L`` added to the last link's
``Inertia`` as a rigid composite (mass, centre of mass, moment about it by the parallel-axis rule): DART's
``Inertia`` warns on a body with a zero moment of inertia, which a welded point body would be, and a rigid
composite is the same rigid body.  The hinge springs are DART's native joint springs (``setSpringStiffness``,
rest position 0) with damping ``beta k_i`` (``setDampingCoefficient``), ``K`` and ``beta`` the in-house chain's
(``crossval.reference.chain.calibrate``, ``rayleigh_beta``): the same numbers ``mujoco``, ``drake`` and
``chain-exact`` get.

What a joint spring cannot hold is applied as joint forces (``Skeleton.setForces``) before every step, from the
state at the step's start: the cushion ``-F(y1, y1_t)`` on the slide (:func:`crossval.engines.base.slide_force`:
cubic or curve, bilateral or unilateral, viscous, one-way, or a prescribed pulse) and the rank-one tendon
corrections of ``f1f2-matched``, ``-k_n c_n (c_n . (theta + beta theta_t))``.  Gravity is the world's
(``World.setGravity``), on during the impact only with ``drop.gravity_during_impact``.

Time stepping.  DART 6's ``World.step`` is one semi-implicit Euler step (forward dynamics, velocities, then
positions) and offers no other integrator (so this engine has no integrator setting).  Its joint springs and
dampers are implicit: DART evaluates them at ``q + h v+`` and ``v+`` by adding ``h D + h^2 K`` to each joint's
articulated inertia, so the hinge part of a step is ``(M + h D + h^2 K_s) v+ = M v - h (K q + ...)``, backward
Euler on the springs (checked to round-off against that map in tests/test_dart.py).  That step is unconditionally
stable (the spectral radius of the linear step map of the clamped chain with the explicit tendon is <= 1 for
every step from 0.1 to 1e4 times ``2 / omega_max``, N = 6, 10, 20, hao_chen_2015 and damped_drop), and a run of
hao_chen_2015 at 10 links at 2.5e-4 s (63 times ``2 / omega_max`` = 3.98e-6 s, the largest step the run plan
allows: a twentieth of the first beam period) stays bounded: no step limit below the plan's is refused.  The
price is backward Euler's numerical damping: ``zeta_num ~ omega h / 2`` per mode, first order in ``h``, so the
step is set by accuracy, not stability (measured in :data:`AUTO_STEP_FRACTION`'s comment).

Channels as ``mujoco``'s and ``drake``'s (``crossval.reference.chain.chain_channels``): the tip through the
chain's kinematics, ``root_stress = M_root r / I`` from the clamp hinge's spring and damper torque ``-(K
theta)_0 - beta (K theta_t)_0`` (its share of the tendon included).  Accelerations are DART's own continuous
forward dynamics at the sampled state: a twin skeleton with its time step set to 0 (so no implicit ``h D + h^2
K`` term) and the same applied forces, ``computeForwardDynamics`` then ``getAccelerations``; after a step, the
skeleton's accelerations are the step map ``(v+ - v) / h`` of the implicit update at the step's start (measured
0.9 relative off the continuous ones at 3e-6 s; at time step 0 within 1.4e-14 of
``crossval.reference.chain.accelerations``).

Measured at the defaults (10 links, auto step 3.0e-7 s; 2-core machine shared with other work), relative peak
errors tip_rel_disp / tip_rel_acc / root_stress against ``fem-nl``, then against ``chain-exact`` (the integration
alone), and the wall time of a drop: hao_chen_2015 -0.065 / -0.17 / -0.0002 %, +2.6e-5 / -2.3e-3 / -3.7e-5, 8.6 s;
damped_drop +0.044 / +0.105 / +0.013 %, -2.5e-4 / -5.4e-4 / +2.3e-4, 10.6 s; shock_half_sine +0.040 / -0.46 /
-0.083 %, -2.9e-4 / -4.6e-3 / +2.4e-4, 3.8 s; unilateral_baseline +0.069 / +0.054 / -0.004 %, +6.9e-6 / +1.5e-3 /
-1.2e-5, 9.5 s; tabulated_cushion -0.091 / -0.45 / +0.095 %, -1.6e-3 / -5.0e-3 / +1.4e-3, 25.6 s (a PCHIP
evaluation each step); against ``fem-nl`` only: cushion_e_1000 and unilateral_e_1000 +0.067 / -0.069 / -0.014 %
(15 s), large_deflection -0.10 / -0.056 / +0.083 %, tip_mass_10g -0.093 / -0.54 / +0.0006 % (12 s).  Against
``mujoco`` at the same step (1e-6 s, 6 links) the largest difference over the window is 1.2 % of the tip
acceleration's peak (damped_drop), 0.14 % of the others': the two schemes' integration errors.

What that damping costs the tip acceleration (measured against ``chain-exact``, default step): the second bending
mode's numerical decay over the window, ``omega_2^2 h t / 2`` at the peak's time ``t``, is 0.5-1.2 on every drop
measured, so DART's step removes nearly all of mode 2's part of the tip acceleration, and its error on that peak is
about mode 2's share of it: hao_chen_2015 -0.23 % (decay 1.09), tip_mass_10g -0.67 % (1.21), and on products
outside ``models/`` (tests/test_held_out.py) a steel rod, one-way, -1.32 % (0.52; -0.75 % and -0.41 % at a half and a
quarter of the step: first order), the same on a 20 kg body -2.16 % (1.18), an aluminium tube with a 2 g tip mass
-2.04 % (0.70).  Keeping mode 2 within 0.3 % there asks ``omega_2^2 h T / 2 <= 0.15``, a step 15-30 times below
the default (a 100-180 s drop): the default keeps its cost and its claim on the shipped scenarios, and the three
products are its known breaks (tests/test_held_out.py ``KNOWN_BROKEN``); at a user's 1 % requirement the
verdict there is "fail", which is the answer.
"""

from __future__ import annotations

import functools
import math
from importlib import metadata
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..errors import EngineFailure
from ..io import atomic_write_text
from ..metrics import Tolerance
from ..reference import chain as chain_model
from ..reference.common import rayleigh_beta
from ..result import TimeHistory
from ..scenario import Scenario
from .base import Capabilities, Engine, Setting, main_body_factor, slide_force
from .hinge_chain import (CHAIN_SETTINGS, EXACT_MODEL, FULL_LINKS, MODEL_SETTINGS, QUICK_LINKS, SAMPLE_SETTING,
                          FixedStepChain, calibration_of, chain_history)


@functools.lru_cache(maxsize=1)
def import_error() -> str:
    """Why DART cannot be used here ("" if it can); dartpy is imported where a skeleton is built, so this module,
    and every command that does not run DART, loads without it."""
    try:
        import dartpy  # noqa: F401
    except ImportError as exc:  # the engine reports itself unavailable; the tool keeps working
        return f"dartpy is not installed ({exc}); pip install dartpy"
    return ""


def _version() -> str:
    import dartpy

    return getattr(dartpy, "__version__", "") or metadata.version("dartpy")


#: ``dt = "auto"``: this fraction of ``2 / omega_max`` of the chain (the explicit limit the same chain has under
#: ``mujoco``'s Euler; DART's implicit springs have none), 3.0e-7 s at 10 links of hao_chen_2015.  Measured there
#: against chain-exact (relative peak errors tip_rel_disp / tip_rel_acc / root_stress): 3e-6 s (mujoco's default
#: step) 2.5e-4 / -1.37e-2 / -2.5e-4; 1e-6 s 8.6e-5 / -5.4e-3 / -1.0e-4; 3e-7 s 2.6e-5 / -2.3e-3 / -3.7e-5 (8.6 s a
#: drop); 1e-7 s 8.6e-6 / -1.1e-3 / -1.4e-5 (25 s).  The tip acceleration falls slower than first order: at
#: these steps backward Euler wipes out the top chain modes (their decay ``omega^2 h t / 2`` is O(1) over the
#: window) and only at h << 2 / (omega_max^2 t) ~ 1e-9 s does it converge at first order, so mujoco's 8.7e-5 at its
#: default step is out of reach at any affordable step; 0.075 buys 0.23 % for ~9 s a drop.
AUTO_STEP_FRACTION = 0.075
#: half-size of the main body's box [m] (its inertia only: it does not rotate)
BOX = 0.05


# ---------------------------------------------------------------------------------------------- the model


def highest_frequency(scenario: Scenario, settings: Mapping[str, Any]) -> float:
    """The chain's highest natural frequency [Hz], main body fixed."""
    return chain_model.highest_frequency(scenario.beam, settings["links"], settings["rotary_inertia"],
                                         calibration_of(scenario, settings))


def body_inertias(scenario: Scenario, settings: Mapping[str, Any]) -> list[tuple[str, float, float, np.ndarray]]:
    """(name, mass [kg], centre of mass along the body's x [m], moment of inertia about it [kg m^2], 3x3) of the
    main body and each link, the tip mass composed into the last link (module docstring)."""
    beam, links = scenario.beam, settings["links"]
    h = beam.length / links
    mass, bend = chain_model.link_properties(beam, links, settings["rotary_inertia"])
    polar = min(mass * beam.polar_gyration_squared, bend)  # no dof turns about the beam: any positive value
    main = main_body_factor(scenario) * scenario.main_body.mass
    bodies = [("main_body", main, 0.0, np.eye(3) * (main * BOX * BOX * 2 / 3))]
    for i in range(links):
        bodies.append((f"link{i}", mass, h / 2, np.diag([polar, bend, bend])))
    name, m, centre, moment = bodies[-1]
    tip = beam.tip_mass
    if tip > 0:
        total = m + tip
        com = (m * centre + tip * h) / total
        shift = m * (centre - com) ** 2 + tip * (h - com) ** 2  # parallel axes (y and z) of both points about com
        bodies[-1] = (name, total, com, moment + np.diag([0.0, shift, shift]))
    return bodies


class _Chain:
    """The DART world and skeleton of one drop, and its twin at time step 0 for the continuous accelerations."""

    def __init__(self, scenario: Scenario, settings: Mapping[str, Any], time_step: float):
        import dartpy as dart

        calibration = calibration_of(scenario, settings)
        links = settings["links"]
        self.links, self.nv = links, links + 1
        self.skeleton = self._skeleton(dart, scenario, settings, calibration)
        self.world = dart.simulation.World()
        self.world.setTimeStep(time_step)
        gravity = scenario.drop.gravity if scenario.drop.gravity_during_impact else 0.0
        self.world.setGravity([0.0, 0.0, -gravity])
        self.world.addSkeleton(self.skeleton)
        self.twin = self._skeleton(dart, scenario, settings, calibration)
        self.twin.setGravity([0.0, 0.0, -gravity])
        self.twin.setTimeStep(0.0)
        self.law = slide_force(scenario)
        # the tendons' joint forces -T (theta + beta theta_t), T = sum_n k_n c_n c_n^T, as two matrices on (q, v)
        tendons = chain_model.stiffness_matrix(calibration) - np.diag(np.asarray(calibration.hinge_stiffness, float))
        self.on_q = np.zeros((self.nv, self.nv))
        self.on_q[1:, 1:] = -tendons
        self.on_v = rayleigh_beta(scenario.beam) * self.on_q
        self.tendons = bool(calibration.tendon_stiffness)

    @staticmethod
    def _skeleton(dart, scenario: Scenario, settings: Mapping[str, Any], calibration: chain_model.Calibration):
        links = settings["links"]
        h = scenario.beam.length / links
        beta = rayleigh_beta(scenario.beam)
        skeleton = dart.dynamics.Skeleton(scenario.name)
        bodies = body_inertias(scenario, settings)
        joint, body = skeleton.createPrismaticJointAndBodyNodePair()
        joint.setName("drop")
        joint.setAxis([0.0, 0.0, -1.0])
        parent = body
        for i, (name, mass, centre, moment) in enumerate(bodies):
            if i:
                joint, body = skeleton.createRevoluteJointAndBodyNodePair(parent)
                joint.setName(f"hinge{i - 1}")
                joint.setAxis([0.0, 1.0, 0.0])
                offset = dart.math.Isometry3()
                offset.set_translation([h if i > 1 else 0.0, 0.0, 0.0])
                joint.setTransformFromParentBodyNode(offset)
                k = calibration.hinge_stiffness[i - 1]
                joint.setSpringStiffness(0, k)
                joint.setRestPosition(0, 0.0)
                joint.setDampingCoefficient(0, beta * k)
            body.setName(name)
            body.setInertia(dart.dynamics.Inertia(mass, [centre, 0.0, 0.0], moment))
            parent = body
        if skeleton.getNumDofs() != links + 1:
            raise EngineFailure(f"dart: the skeleton has {skeleton.getNumDofs()} dofs, expected {links + 1}")
        return skeleton

    def forces(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The applied joint forces at a state: the cushion on the slide, the tendon corrections on the hinges."""
        force = self.on_q @ q + self.on_v @ v if self.tendons else np.zeros(self.nv)
        force[0] = self.law(q[0], v[0], t)
        return force

    def acceleration(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """DART's continuous forward dynamics at a state (the twin, time step 0)."""
        twin = self.twin
        twin.setPositions(q)
        twin.setVelocities(v)
        twin.setForces(self.forces(t, q, v))
        twin.computeForwardDynamics()
        return np.asarray(twin.getAccelerations(), dtype=float)


def _initial_velocity(scenario: Scenario, nv: int) -> np.ndarray:
    v = np.zeros(nv)
    v[0] = scenario.initial_velocity  # every point moves down at v0, the beam undeformed
    return v


def _simulate(name: str, scenario: Scenario, settings: Mapping[str, Any], step: float, every: int,
              samples: int) -> dict:
    """Step the world ``every`` steps between samples; the state and DART's continuous acceleration at each."""
    model = _Chain(scenario, settings, step)
    skeleton, world, nv = model.skeleton, model.world, model.nv
    skeleton.setPositions(np.zeros(nv))
    skeleton.setVelocities(_initial_velocity(scenario, nv))
    state, accel = np.empty((samples, 2 * nv)), np.empty((samples, nv))
    times = np.arange(samples) * (step * every)
    n = 0
    for k in range(samples):
        q, v = np.asarray(skeleton.getPositions()), np.asarray(skeleton.getVelocities())
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
            raise EngineFailure(f"{name}: diverged after t = {times[k - 1]:.6g} s; lower the time step (dt)")
        state[k, :nv], state[k, nv:] = q, v
        accel[k] = model.acceleration(float(times[k]), q, v)
        if k == samples - 1:
            break
        for _ in range(every):
            skeleton.setForces(model.forces(n * step, q, v))
            world.step()
            n += 1
            q, v = np.asarray(skeleton.getPositions()), np.asarray(skeleton.getVelocities())
    return {"time": times, "state": state, "accel": accel, "steps": n}


def _num(value: float) -> str:
    return repr(float(value))


def sdformat(scenario: Scenario, settings: Mapping[str, Any]) -> str:
    """SDFormat 1.6 text of the skeleton (``dartpy.utils.SdfParser`` reads it back with the same bodies, joint
    axes, springs and damping; tests/test_dart.py): what a file can hold.  The cushion and the tendon corrections
    are joint forces of the run, named in the file's comment."""
    beam, links = scenario.beam, settings["links"]
    calibration = calibration_of(scenario, settings)
    h = beam.length / links
    beta = rayleigh_beta(beam)
    lines = [
        '<?xml version="1.0"?>',
        f"<!-- crossval DART engine, scenario {scenario.name}: {links} links, stiffness rule {calibration.rule} "
        f"(scale {calibration.scale!r}); the tip mass is composed into link{links - 1}.",
        "     SI units; z up; the prismatic joint 'drop' points down, so its position is y1.",
        "     Not in this file (crossval applies them as joint forces each step): the cushion force on 'drop' and",
        f"     the rank-one mode corrections on the hinges {list(calibration.tendon_stiffness)!r} N m/rad along "
        f"{[list(c) for c in calibration.tendon_coef]!r}. -->",
        '<sdf version="1.6">',
        f'  <model name="{scenario.name}">',
    ]
    for i, (name, mass, centre, moment) in enumerate(body_inertias(scenario, settings)):
        origin = (i - 1) * h if i else 0.0
        lines += [
            f'    <link name="{name}">',
            f"      <pose>{_num(origin)} 0 0 0 0 0</pose>",
            f"      <inertial><pose>{_num(centre)} 0 0 0 0 0</pose><mass>{_num(mass)}</mass><inertia>"
            f"<ixx>{_num(moment[0, 0])}</ixx><iyy>{_num(moment[1, 1])}</iyy><izz>{_num(moment[2, 2])}</izz>"
            "<ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial>",
            "    </link>",
        ]
        if not i:
            lines.append('    <joint name="drop" type="prismatic"><parent>world</parent><child>main_body</child>'
                         "<axis><xyz>0 0 -1</xyz></axis></joint>")
            continue
        k = calibration.hinge_stiffness[i - 1]
        parent = "main_body" if i == 1 else f"link{i - 2}"
        lines.append(f'    <joint name="hinge{i - 1}" type="revolute"><parent>{parent}</parent><child>{name}</child>'
                     f"<axis><xyz>0 1 0</xyz><dynamics><damping>{_num(beta * k)}</damping>"
                     f"<spring_reference>0</spring_reference><spring_stiffness>{_num(k)}</spring_stiffness>"
                     "</dynamics></axis></joint>")
    return "\n".join(lines + ["  </model>", "</sdf>", ""])


# ---------------------------------------------------------------------------------------------- the engine
_TARGET = ("accuracy target of a 10-link chain at DART's auto step; measured worst at defaults {} over 9 shipped "
           "scenarios (hao_chen_2015, damped_drop, shock_half_sine, unilateral_baseline, tabulated_cushion, "
           "cushion_e_1000, large_deflection, tip_mass_10g, unilateral_e_1000)")


class DartEngine(FixedStepChain, Engine):
    """The hinge chain in DART: native implicit joint springs, semi-implicit Euler at a fixed step."""

    name = "dart"
    description = "DART: rigid-link chain with implicit revolute-joint springs, semi-implicit Euler at a fixed step"
    SETTINGS = {
        **CHAIN_SETTINGS,
        "dt": Setting("auto", "time step [s], or auto: 0.075 of 2 / omega_max of the chain (DART's implicit "
                              "springs have no such limit: an accuracy choice)"),
        "sample_period": SAMPLE_SETTING,
    }
    LADDERS = {
        "quick": QUICK_LINKS,
        "full": FULL_LINKS
        + [{"links": 10, "dt": h} for h in (1e-6, 3e-7, 1e-7)],
    }
    TOLERANCES = {"tip_rel_disp": Tolerance(0.003, 0.0, _TARGET.format("0.10 % (large_deflection)")),
                  "tip_rel_acc": Tolerance(0.01, 0.0, _TARGET.format(
                      "0.54 % (tip_mass_10g; backward Euler's damping of the top chain modes, 0.23 % of it "
                      "against chain-exact on hao_chen_2015)")),
                  "root_stress": Tolerance(0.003, 0.0, _TARGET.format("0.095 % (tabulated_cushion)"))}
    CAPABILITIES = Capabilities("large-rotation", modes=True, simulator="dart", exact_model=EXACT_MODEL,
                                model_settings=MODEL_SETTINGS)
    BENCH_TARGET_S = 15.0
    COST_HINT_S = 10.0  # scheduling weight of ``all`` (Engine.COST_HINT_S), not a target

    def availability(self) -> tuple[bool, str]:
        if import_error():
            return False, import_error()
        return True, f"dartpy {_version()}"

    def versions(self) -> dict[str, str]:
        return {**super().versions(), "dartpy": "absent" if import_error() else _version()}

    def auto_time_step(self, scenario: Scenario, settings: Mapping[str, Any]) -> float:
        return AUTO_STEP_FRACTION * 2.0 / (2 * math.pi * highest_frequency(scenario, settings))

    def explicit_limit(self, scenario: Scenario, settings: Mapping[str, Any]) -> None:
        """None: DART's springs and damping are implicit (backward Euler), no step is unstable; the run plan still
        asks a step to resolve the first beam period."""
        return None

    def export_model(self, scenario: Scenario, folder) -> list[Path]:
        """Write ``<folder>/<scenario>.dart.sdf`` (default settings): the skeleton as SDFormat (:func:`sdformat`)."""
        path = Path(folder) / f"{scenario.name}.dart.sdf"
        atomic_write_text(path, sdformat(scenario, self.resolve_settings(scenario)))
        return [path]

    def _modes(self, scenario: Scenario, settings: dict, count: int) -> np.ndarray:
        return skeleton_frequencies(scenario, settings)[:count]

    def _run(self, scenario: Scenario, settings: dict) -> TimeHistory:
        step, every, samples = self.step_plan(scenario, settings)
        raw = _simulate(self.name, scenario, settings, step, every, samples)
        return chain_history(self.name, scenario, settings, raw["time"], raw["state"], raw["accel"],
                             {"dt_used": step, "steps_taken": raw["steps"]},
                             f"DART semi-implicit Euler with implicit joint springs, h = {step:.3g} s")


def skeleton_frequencies(scenario: Scenario, settings: Mapping[str, Any]) -> np.ndarray:
    """Natural frequencies [Hz] of the clamped chain from DART's mass matrix (``Skeleton.getMassMatrix`` at the
    undeformed pose, the slide's row and column left out: the main body held) and the skeleton's stiffness (its
    joint springs, read back from the joints, plus the tendon corrections), ascending."""
    from scipy import linalg

    import dartpy as dart

    calibration = calibration_of(scenario, settings)
    skeleton = _Chain._skeleton(dart, scenario, settings, calibration)
    skeleton.setPositions(np.zeros(skeleton.getNumDofs()))
    mass = np.asarray(skeleton.getMassMatrix(), dtype=float)[1:, 1:]
    springs = np.array([skeleton.getJoint(f"hinge{i}").getSpringStiffness(0) for i in range(settings["links"])])
    stiffness = np.diag(springs) + (chain_model.stiffness_matrix(calibration)
                                    - np.diag(np.asarray(calibration.hinge_stiffness, dtype=float)))
    return np.sqrt(np.abs(linalg.eigh(stiffness, mass, eigvals_only=True))) / (2 * math.pi)
