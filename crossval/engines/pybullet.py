"""PyBullet engine: the hinge chain of ``mujoco`` and ``drake`` in PyBullet's Featherstone multibody (btMultiBody),
stepped at a fixed step with the springs, dampers and cushion applied as joint torques.

Model.  The same discrete chain as ``crossval/engines/mujoco/chain.py`` (its docstring has the reasoning) and
``crossval/engines/drake.py``: the main body on a prismatic joint ``drop`` whose axis points down (its position is
``y1``), ``N`` equal rigid links ``link0 .. link{N-1}`` of length ``h = L/N`` joined by revolute (URDF
``continuous``) joints ``hinge0`` (the clamp) .. ``hinge{N-1}`` about ``+y`` (a positive angle turns the beam down),
each link's mass ``rho A h`` at its midpoint with the in-plane inertia of ``reference.chain.link_properties``, the
tip mass a point on a fixed joint at ``x = L``.  The model is URDF text (:func:`urdf`) loaded with
``URDF_USE_INERTIA_FROM_FILE`` (PyBullet otherwise recomputes every inertia from collision shapes; the model has
none) into a ``DIRECT`` client, one per run, always disconnected: the exported ``<scenario>.pybullet.urdf`` is the
file that ran (every number in ``repr`` precision).

PyBullet has no joint springs, so every force is a joint torque.  Its default joint motors (velocity motors) are
disabled (``VELOCITY_CONTROL`` with zero force), and before each step ``TORQUE_CONTROL`` applies, from the state
at the step's start, the hinge torques ``-K theta - beta K theta_t`` (``K = reference.chain.stiffness_matrix``:
the calibrated springs and the rank-one mode corrections, full; ``beta = rayleigh_beta``) and the cushion's
generalized force ``slide_force(scenario)(y1, y1_t, t)`` on ``drop`` (cubic or curve, bilateral or unilateral,
viscous, one-way through the main body's mass factor, or the prescribed pulse).  Bullet's own dissipation is
switched off (``changeDynamics``): a btMultiBody carries ``linearDamping = angularDamping = 0.04`` by default (a
drag on every link's motion: left on, it takes 0.7 % off the |tip_rel_disp| peak of hao_chen_2015 at 6 links,
1.5 % off |tip_rel_acc|, 0.09 % off |main_disp|, measured) and clamps every joint velocity at ``maxJointVelocity =
100`` (rad/s, m/s), raised to 1e6 here (no change on hao_chen_2015 at 6 links: its rates stay below it); the URDF's
``jointDamping`` is 0.
Gravity is ``setGravity``, on during the impact only with ``drop.gravity_during_impact``.

Time stepping.  With no contacts and no constraints PyBullet's ``stepSimulation`` is semi-implicit (symplectic)
Euler: the articulated-body algorithm's accelerations at the step's start update the velocities, the new
velocities the positions.  The applied torques are the state's at the step's start, so springs *and dampers* are
explicit (MuJoCo's Euler and Drake's SAP treat the joint damping implicitly).  Undamped, it is MuJoCo's Euler:
measured at the same step, 6 links, the peaks agree within 1.4e-12 and the histories within 4.2e-12 of each
channel's range (hao_chen_2015, unilateral_baseline; tests/test_pybullet.py).  Damped, the two differ by the
explicit against the implicit damping, first order in the step: damped_drop, 6 links, 1.58e-6 s, 9.6e-5 on the
tip_rel_acc peak, 3.3e-5 on tip_rel_disp's and root_stress's (1.6e-3 of tip_rel_acc's range over the history).
Damped, explicit ``beta K`` has the stability limit ``h < sqrt(beta^2 + 4 / omega^2) - beta`` on each
mode (from the amplification matrix of symplectic Euler with explicit damping: ``det = 1 - h c``, ``1 + tr + det
> 0``), far below ``2 / omega_max`` for a damped beam (damped_drop, 10 links: 2.43e-7 s against 3.98e-6 s):
:func:`explicit_limit`.  ``dt = "auto"`` is :data:`AUTO_STEP_FRACTION` of that limit, shortened so whole samples
end on the window (:func:`crossval.engines.base.whole_samples`); a step at or beyond the limit is refused.
Measured stability (10 links, 0.95 / 0.99 / 0.999 of the limit run, 1.001 and 1.01 grow without bound): the
formula is PyBullet's limit, undamped (hao_chen_2015, 3.98e-6 s) and damped (damped_drop, 2.43e-7 s: 0.99
runs, 1.01 diverges).  ``dt = "auto"`` at 0.75 is mujoco's step on an undamped beam, so there the two engines'
defaults agree to round-off; on a damped beam it is 16 times shorter (damped_drop: 275 k steps).
``solver_iterations`` is ``numSolverIterations`` of PyBullet's sequential-impulse solver: this model has no contact
and no constraint but the disabled motors (zero-force rows), so it changes nothing (measured: 1 and 50 iterations
give the same numbers bit for bit); it is a setting so that this is checkable.

Channels as ``mujoco``'s (``crossval.reference.chain.chain_channels``), from the joint states read at each sample.
PyBullet reports no accelerations, and ``(v+ - v) / h`` would be the step map, not the state's: the accelerations
are PyBullet's own continuous forward dynamics at the sampled state, ``qdd = M(q)^-1 (tau(q, qd, t) - c(q, qd))``
with ``M`` from ``calculateMassMatrix``, the bias ``c`` (Coriolis, centrifugal, gravity) from
``calculateInverseDynamics`` at zero acceleration and ``tau`` the torques above: the simulator's model, not the
in-house equations (they agree within 1.3e-13 of the largest component, tests/test_pybullet.py).  ``root_stress``
from the clamp hinge's spring and damper torque ``-(K theta)_0 - beta (K theta_t)_0``, its share of the tendon included.

Integration error against ``chain-exact`` (the same chain at rtol 1e-10), relative |peak| errors of tip_rel_disp /
tip_rel_acc / root_stress at the defaults (10 links): hao_chen_2015 1.6e-8 / 8.6e-5 / 1.4e-6 (mujoco's Euler at the
same step: the same numbers), shock_half_sine 7.4e-7 / 4.7e-4 / 8.4e-6, unilateral_baseline 3.1e-7 / 9.2e-5 /
7.2e-8, tabulated_cushion 6.7e-6 / 9.4e-4 / 1.7e-5, damped_drop 1.4e-6 / 5.5e-5 / 4.5e-7.  As the step shrinks
(6 links, max over the history of each channel's difference, of its range): hao_chen_2015 at 5e-6, 2.5e-6,
1.25e-6 s: tip_rel_disp 4.7e-7, 1.2e-7, 2.9e-8 (second order), tip_rel_acc 9.0e-4, 3.5e-4, 1.6e-4, root_stress
4.8e-6, 1.5e-6, 5.3e-7; damped_drop at 5e-7, 2.5e-7, 1.25e-7 s: tip_rel_acc 4.4e-4, 2.2e-4, 1.1e-4, every channel
first order (the explicit damping).  Against ``fem-nl`` (the chain's discretisation, defaults): tip_rel_disp
0.068-0.069 %, tip_rel_acc 0.044-0.164 % (damped_drop worst), root_stress 0.003-0.109 % (shock_half_sine worst)
over hao_chen_2015, damped_drop, shock_half_sine, unilateral_baseline, tabulated_cushion.

Wall per drop (defaults, 10 links, alone on this 2-core machine): 1.5 s hao_chen_2015 (16.7 k steps, ~60 us a step
of which stepSimulation ~30 us, the rest the Python torque loop), 0.6 s shock_half_sine (0.02 s window), 17 s
damped_drop (275 k steps: the explicit damping's limit).

Modes: PyBullet's mass matrix at the undeformed pose (``calculateMassMatrix``, the slide's row and column removed:
the main body held) with K from the calibration.
"""

from __future__ import annotations

import contextlib
import functools
import math
import os
import sys
import tempfile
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
    """Why PyBullet cannot be used here ("" if it can); it is imported where a client connects, so this module,
    and every command that does not run PyBullet, loads without it."""
    try:
        with _quiet_stderr():  # its C module writes "pybullet build time: ..." to stderr on import: not ours
            import pybullet  # noqa: F401
    except ImportError as exc:  # the engine reports itself unavailable; the tool keeps working
        return f"pybullet is not installed ({exc}); pip install pybullet"
    return ""


@contextlib.contextmanager
def _quiet_stderr():
    """File descriptor 2 sent to /dev/null for the block (PyBullet's C module writes there, past Python)."""
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError, AttributeError):  # no file descriptor 2 (an embedding host): nothing to hide
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
    finally:
        os.close(saved)


#: ``dt = "auto"``: this fraction of :func:`explicit_limit` (as mujoco's and drake-discrete's; the limit itself is
#: measured to be PyBullet's, module docstring)
AUTO_STEP_FRACTION = 0.75
#: half-size of the main body's box [m] (its inertia only: it does not rotate)
BOX = 0.05
#: joint velocity clamp [rad/s, m/s] (btMultiBody's default 100 would cut the run's motion)
MAX_JOINT_VELOCITY = 1e6
#: a state component beyond this [m, rad] is a diverged run (the drops move centimetres and milliradians)
DIVERGED = 10.0


# ---------------------------------------------------------------------------------------------- the model
def _num(value: float) -> str:
    return repr(float(value))




def _inertial(mass: float, x: float, ixx: float, iyy: float, izz: float) -> str:
    return (f'<inertial><origin xyz="{_num(x)} 0 0"/><mass value="{_num(mass)}"/><inertia ixx="{_num(ixx)}" '
            f'ixy="0" ixz="0" iyy="{_num(iyy)}" iyz="0" izz="{_num(izz)}"/></inertial>')


def urdf(scenario: Scenario, settings: Mapping[str, Any]) -> str:
    """URDF text of the drop's multibody model (PyBullet loads it; springs, dampers and the cushion are the
    engine's joint torques, named in the file's comment)."""
    beam, links = scenario.beam, settings["links"]
    calibration = calibration_of(scenario, settings)
    h = beam.length / links
    mass, bend = chain_model.link_properties(beam, links, settings["rotary_inertia"])
    main = main_body_factor(scenario) * scenario.main_body.mass
    box = main * BOX * BOX * 2 / 3
    polar = min(mass * beam.polar_gyration_squared, bend)  # no dof turns about the beam: any positive value
    lines = [
        '<?xml version="1.0"?>',
        f"<!-- crossval PyBullet engine, scenario {scenario.name}: {links} links, stiffness rule {calibration.rule} "
        f"(scale {calibration.scale!r}).",
        "     SI units; z up; the prismatic joint 'drop' points down, so its position is y1. Load with",
        "     URDF_USE_INERTIA_FROM_FILE and useFixedBase. Not in this file (crossval applies them as joint torques",
        "     each step, TORQUE_CONTROL): the cushion force on 'drop', the hinge springs "
        f"{list(calibration.hinge_stiffness)!r} N m/rad,",
        f"     the rank-one mode corrections {list(calibration.tendon_stiffness)!r} N m/rad along "
        f"{[list(c) for c in calibration.tendon_coef]!r},",
        f"     and the damping beta K with beta = {rayleigh_beta(beam)!r} s. -->",
        f'<robot name="{scenario.name}">',
        '  <link name="world"/>',
        f'  <link name="main_body">{_inertial(main, 0.0, box, box, box)}</link>',
        '  <joint name="drop" type="prismatic"><parent link="world"/><child link="main_body"/>'
        '<origin xyz="0 0 0"/><axis xyz="0 0 -1"/><limit lower="1" upper="-1" effort="0" velocity="0"/>'
        '<dynamics damping="0" friction="0"/></joint>',
    ]
    parent, offset = "main_body", 0.0
    for i in range(links):
        lines += [
            f'  <link name="link{i}">{_inertial(mass, h / 2, polar, bend, bend)}</link>',
            f'  <joint name="hinge{i}" type="continuous"><parent link="{parent}"/><child link="link{i}"/>'
            f'<origin xyz="{_num(offset)} 0 0"/><axis xyz="0 1 0"/><dynamics damping="0" friction="0"/></joint>',
        ]
        parent, offset = f"link{i}", h
    lines += [
        f'  <link name="tip_mass">{_inertial(beam.tip_mass, 0.0, 0.0, 0.0, 0.0)}</link>',
        f'  <joint name="tip" type="fixed"><parent link="{parent}"/><child link="tip_mass"/>'
        f'<origin xyz="{_num(h)} 0 0"/></joint>',
        "</robot>",
        "",
    ]
    return "\n".join(lines)


def explicit_limit(scenario: Scenario, settings: Mapping[str, Any]) -> float:
    """The largest stable step [s] of symplectic Euler with the springs and the damping ``beta K`` explicit, on the
    chain's stiffest mode (main body fixed): ``sqrt(beta^2 + 4 / omega^2) - beta``, ``2 / omega`` undamped."""
    omega = 2 * math.pi * chain_model.highest_frequency(scenario.beam, settings["links"], settings["rotary_inertia"],
                                                       calibration_of(scenario, settings))
    beta = rayleigh_beta(scenario.beam)
    return math.sqrt(beta * beta + 4.0 / omega**2) - beta


class _Client:
    """One DIRECT PyBullet client holding the drop's multibody (close it: :meth:`close`)."""

    def __init__(self, scenario: Scenario, settings: Mapping[str, Any], step: float):
        if import_error():
            raise EngineFailure(f"pybullet is not available: {import_error()}")
        import pybullet

        self.p = p = pybullet
        self.links = links = settings["links"]
        self.cid = p.connect(p.DIRECT)
        try:
            fd, path = tempfile.mkstemp(suffix=".urdf", prefix="crossval-pybullet-")
            try:
                with os.fdopen(fd, "w") as handle:
                    handle.write(urdf(scenario, settings))
                self.body = p.loadURDF(path, useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE,
                                       physicsClientId=self.cid)
            finally:
                os.unlink(path)
            self.joints = list(range(links + 1))  # drop, hinge0 .. hinge{N-1}; the tip's fixed joint is last
            names = [p.getJointInfo(self.body, j, physicsClientId=self.cid)[1].decode() for j in self.joints]
            if names != ["drop"] + [f"hinge{i}" for i in range(links)]:
                raise EngineFailure(f"pybullet: unexpected joint order {names}")
            for link in range(-1, p.getNumJoints(self.body, physicsClientId=self.cid)):
                p.changeDynamics(self.body, link, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0,
                                 maxJointVelocity=MAX_JOINT_VELOCITY, physicsClientId=self.cid)
            p.setJointMotorControlArray(self.body, self.joints, p.VELOCITY_CONTROL, forces=[0.0] * (links + 1),
                                        physicsClientId=self.cid)
            gravity = scenario.drop.gravity if scenario.drop.gravity_during_impact else 0.0
            p.setGravity(0.0, 0.0, -gravity, physicsClientId=self.cid)
            p.setPhysicsEngineParameter(fixedTimeStep=step, numSubSteps=0,
                                        numSolverIterations=settings.get("solver_iterations", 50),
                                        physicsClientId=self.cid)
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        if self.cid is not None and self.p.isConnected(self.cid):
            self.p.disconnect(self.cid)
        self.cid = None

    def set_state(self, q: np.ndarray, qd: np.ndarray) -> None:
        for j in self.joints:
            self.p.resetJointState(self.body, j, float(q[j]), targetVelocity=float(qd[j]), physicsClientId=self.cid)

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        states = self.p.getJointStates(self.body, self.joints, physicsClientId=self.cid)
        return np.array([s[0] for s in states]), np.array([s[1] for s in states])

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        return np.array(self.p.calculateMassMatrix(self.body, [float(x) for x in q], physicsClientId=self.cid))

    def acceleration(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """PyBullet's continuous forward dynamics at ``(q, qd)`` under the joint torques ``tau``."""
        q, qd = [float(x) for x in q], [float(x) for x in qd]
        bias = np.array(self.p.calculateInverseDynamics(self.body, q, qd, [0.0] * len(q), physicsClientId=self.cid))
        return np.linalg.solve(self.mass_matrix(q), tau - bias)


class _Forces:
    """The joint torques of a state: the cushion on the slide, springs and dampers on the hinges."""

    def __init__(self, scenario: Scenario, settings: Mapping[str, Any]):
        self.law = slide_force(scenario)
        stiffness = chain_model.stiffness_matrix(calibration_of(scenario, settings))
        links = stiffness.shape[0]
        # tau = -[0 | K | 0 | beta K] [q; qd] on the hinges, one product; the slide's row is the cushion's
        self.matrix = np.zeros((links + 1, 2 * links + 2))
        self.matrix[1:, 1:links + 1] = -stiffness
        self.matrix[1:, links + 2:] = -rayleigh_beta(scenario.beam) * stiffness

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        tau = self.matrix @ np.concatenate((q, qd))
        tau[0] = self.law(float(q[0]), float(qd[0]), t)
        return tau


# ---------------------------------------------------------------------------------------------- the engine
_TARGET = ("accuracy target of a 10-link chain; measured worst at defaults {} % against fem-nl over hao_chen_2015, "
           "damped_drop, shock_half_sine, unilateral_baseline, tabulated_cushion")


class PybulletEngine(FixedStepChain, Engine):
    """The hinge chain in PyBullet's btMultiBody, springs, dampers and cushion as joint torques, fixed step."""

    name = "pybullet"
    description = "PyBullet: rigid-link chain (btMultiBody), springs and cushion as joint torques, fixed step"
    SETTINGS = {
        **CHAIN_SETTINGS,
        "dt": Setting("auto", "time step [s], or auto: 0.75 of the explicit limit of the chain's stiffest mode "
                              "(springs and damping are explicit torques: sqrt(beta^2 + 4 / omega^2) - beta)"),
        "solver_iterations": Setting(50, "numSolverIterations of PyBullet's constraint solver (no contacts or "
                                         "constraints here: it changes nothing)"),
        "sample_period": SAMPLE_SETTING,
    }
    LADDERS = {
        "quick": QUICK_LINKS,
        "full": FULL_LINKS
        + [{"links": 10, "dt": h} for h in (2e-6, 1e-6, 5e-7)],
    }
    #: the claims of every 10-link chain (drake's, mujoco's); measured worst |peak error| against fem-nl at the
    #: defaults: 0.069 % tip_rel_disp (shock_half_sine), 0.164 % tip_rel_acc (damped_drop), 0.109 % root_stress
    #: (shock_half_sine); the chain's discretisation, its integration error being <= 0.094 % (module docstring)
    TOLERANCES = {"tip_rel_disp": Tolerance(0.003, 0.0, _TARGET.format(0.069)),
                  "tip_rel_acc": Tolerance(0.005, 0.0, _TARGET.format(0.164)),
                  "root_stress": Tolerance(0.003, 0.0, _TARGET.format(0.109))}
    CAPABILITIES = Capabilities("large-rotation", modes=True, simulator="pybullet", exact_model=EXACT_MODEL,
                                model_settings=MODEL_SETTINGS)
    BENCH_TARGET_S = 3.0
    LIMIT_WHY = "springs and damping are explicit torques"
    COST_HINT_S = 1.5  # scheduling weight of ``all`` (Engine.COST_HINT_S), not a target

    def availability(self) -> tuple[bool, str]:
        if import_error():
            return False, import_error()
        return True, f"pybullet {metadata.version('pybullet')}"

    def versions(self) -> dict[str, str]:
        return {**super().versions(), "pybullet": "absent" if import_error() else metadata.version("pybullet")}

    def auto_time_step(self, scenario: Scenario, settings: Mapping[str, Any]) -> float:
        return AUTO_STEP_FRACTION * explicit_limit(scenario, settings)

    def explicit_limit(self, scenario: Scenario, settings: Mapping[str, Any]) -> float:
        return explicit_limit(scenario, settings)

    def _modes(self, scenario: Scenario, settings: dict, count: int) -> np.ndarray:
        return _linearised_frequencies(scenario, settings)[:count]

    def export_model(self, scenario: Scenario, folder) -> list[Path]:
        """Write ``<folder>/<scenario>.pybullet.urdf`` (default settings): the URDF the client loads."""
        path = Path(folder) / f"{scenario.name}.pybullet.urdf"
        atomic_write_text(path, urdf(scenario, self.resolve_settings(scenario)))
        return [path]

    def _run(self, scenario: Scenario, settings: dict) -> TimeHistory:
        step, every, samples = self.step_plan(scenario, settings)
        forces = _Forces(scenario, settings)
        client = _Client(scenario, settings, step)
        nv = settings["links"] + 1
        state = np.empty((samples, 2 * nv))
        accel = np.empty((samples, nv))
        try:
            p, body, cid, joints = client.p, client.body, client.cid, client.joints
            q0, qd0 = np.zeros(nv), np.zeros(nv)
            qd0[0] = scenario.initial_velocity  # every point moves down at v0, the beam undeformed
            client.set_state(q0, qd0)
            torque, get_states, stepper = p.TORQUE_CONTROL, p.getJointStates, p.stepSimulation
            control = p.setJointMotorControlArray
            n = 0
            for k in range(samples):
                q, qd = client.state()
                if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd)) and np.max(np.abs(q)) < DIVERGED):
                    raise EngineFailure(f"pybullet: diverged after t = {(n - every) * step:.6g} s; lower the time "
                                        "step (dt)")
                state[k, :nv], state[k, nv:] = q, qd
                accel[k] = client.acceleration(q, qd, forces(n * step, q, qd))
                if k == samples - 1:
                    break
                for _ in range(every):
                    tau = forces(n * step, q, qd)
                    control(body, joints, torque, forces=tau.tolist(), physicsClientId=cid)
                    stepper(physicsClientId=cid)
                    n += 1
                    states = get_states(body, joints, physicsClientId=cid)
                    q = np.array([s[0] for s in states])
                    qd = np.array([s[1] for s in states])
        finally:
            client.close()
        times = np.arange(samples) * (step * every)
        return self._history(scenario, settings, {"time": times, "state": state, "accel": accel}, step)

    def _history(self, scenario: Scenario, settings: dict, raw: dict, step: float) -> TimeHistory:
        return chain_history(self.name, scenario, settings, raw["time"], raw["state"], raw["accel"],
                             {"dt_used": step}, "PyBullet btMultiBody, semi-implicit Euler with explicit joint "
                             f"torques, h = {step:.3g} s")


def _linearised_frequencies(scenario: Scenario, settings: Mapping[str, Any]) -> np.ndarray:
    """Natural frequencies [Hz] of the PyBullet model linearised about the undeformed pose with the main body
    held: M from ``calculateMassMatrix`` (the slide's row and column dropped), K from the calibration (the torques
    the engine applies are exactly ``-K theta``), ascending."""
    from scipy import linalg

    client = _Client(scenario, settings, 1e-6)
    try:
        mass = client.mass_matrix(np.zeros(settings["links"] + 1))[1:, 1:]
    finally:
        client.close()
    stiffness = chain_model.stiffness_matrix(calibration_of(scenario, settings))
    return np.sqrt(np.abs(linalg.eigh(stiffness, mass, eigvals_only=True))) / (2 * math.pi)
