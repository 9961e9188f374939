"""Drake engines: the hinge chain of ``mujoco`` in Drake's MultibodyPlant, continuous (``drake``) and discrete
(``drake-discrete``).

Model.  The same discrete chain as ``crossval/engines/mujoco/chain.py`` (its docstring has the reasoning): the
main body on a prismatic joint ``drop`` whose axis points down (its position is ``y1``), ``N`` equal rigid links
``link0 .. link{N-1}`` of length ``h = L/N`` joined by revolute joints ``hinge0`` (the clamp) .. ``hinge{N-1}``
about ``+y`` (a positive angle turns the beam down), each link's mass ``rho A h`` at its midpoint with the
bending inertia of a uniform rod, the tip mass a point welded at ``x = L``; the hinge springs and the rank-one
mode corrections of the stiffness rule come from the in-house chain model (``crossval/reference/chain.py``), the
same numbers the MuJoCo chain and ``chain-exact`` get.  The model is written as SDFormat (:func:`sdformat`) and
the plant is parsed from that text, so the exported file is the model that ran (every number in ``repr``
precision): the springs are SDFormat's ``spring_stiffness`` (Drake makes each a ``RevoluteSpring``), Rayleigh
damping ``C = beta K`` the joints' ``damping`` (``beta k_i``).

What SDFormat cannot hold is one Drake ``LeafSystem`` (:class:`_SlideAndModes`) that feeds the plant's applied
generalized force from the plant's state at every evaluation: the cushion ``-F(y1, y1_t)`` on the slide
(:func:`crossval.engines.base.slide_force`: cubic or curve, bilateral or unilateral, viscous, one-way, or the
prescribed pulse), and the fixed-tendon corrections ``-k_n c_n (c_n . (theta + beta theta_t))`` on the hinges.
Drake has no cubic or tabulated joint spring and no stiffness coupling joints, and this is its idiom for a
state-dependent force: the plant's state output does not depend on its applied-force input, so the loop is not
algebraic.  Gravity is the plant's gravity field, on during the impact only with ``drop.gravity_during_impact``.

``drake`` (``time_step = 0``): Drake's integrators by their ``ResetIntegratorFromFlags`` names, error-controlled
ones at the target ``accuracy``, ``dt`` their largest step.  The simulator advances to each output sample
(``Simulator.AdvanceTo``), so every sample is a step's end, never a dense-output interpolation (Drake's Hermite
dense output cost 1e-5 relative on the displacements, measured).  Measured on hao_chen_2015 at 10 links against
``mujoco`` at its defaults (3.0e-6 s Euler): ``runge_kutta3`` at accuracy 1e-4, 1e-6 and 1e-8 takes the same
~17,600 steps (its step is held by the chain's stiffest mode, not by the accuracy) and its peaks agree within
1e-7 of each other (3.5 s a drop); ``radau3`` at 1e-6 is 1.6e-4 off on the tip acceleration (1.2 s), at 1e-8 as
``runge_kutta3`` (25 s); ``implicit_euler`` damps the tip acceleration 2 % at 1e-6.  The default is
``runge_kutta3`` at 1e-6, and ``radau3`` for a damped beam (:func:`integrator_of`).

Integration error against ``chain-exact`` (the same chain solved at rtol 1e-12), hao_chen_2015, 10 links, relative
peak errors of tip_rel_disp / tip_rel_acc / root_stress: ``runge_kutta3`` at accuracy 1e-4: 4.7e-11 / 2.7e-5 /
1.1e-7; 1e-6 (default): 4.0e-11 / 4.6e-6 / 1.3e-7; 1e-8: 4.0e-11 / 3.9e-7 / 6.3e-8; 1e-10: 8.2e-14 / 7.9e-7 /
1.9e-11 (78 s): the tip acceleration stops shrinking near 4e-7 (its peak falls between samples of the two
runs at different instants).  ``radau3`` at 1e-6: 1.6e-4 on the tip acceleration.  ``mujoco``'s Euler at its
default 3.0e-6 s: 1.6e-8 / 8.7e-5 / 1.4e-6, at 1e-6 s 3.6e-5, 3e-7 s 4.2e-6, 1e-7 s 5.8e-7 on the tip
acceleration (first order, still falling).

``drake-discrete`` (``time_step = dt``, the SAP solver): springs and the LeafSystem's forces are explicit in
Drake's discrete update, joint damping implicit, so the step is bounded by the chain's stiffest mode as MuJoCo's
Euler is (measured: 10 links of hao_chen_2015 run at 4.0e-6 s and diverge at 5.0e-6 s; ``2 / omega_max`` =
3.98e-6 s); ``dt = "auto"`` is :data:`AUTO_STEP_FRACTION` of that limit, shortened so whole samples end on the
window.  With no contact SAP's update is semi-implicit Euler with implicit joint damping, MuJoCo's Euler: at the
same step the two simulators agree to round-off (<= 2e-12 relative on every peak of the shipped scenarios,
damped and unilateral ones included; tests/test_drake.py), so ``drake-discrete``'s integration error is
``mujoco``'s at that step.

Channels as ``mujoco``'s (``crossval.reference.chain.chain_channels``): ``tip_rel_acc`` through the chain's
kinematics from the joint accelerations, ``root_stress = M_root r / I`` from the clamp hinge's spring and damper
torque (its share of the tendons included).  Accelerations are the continuous plant's forward dynamics at the
sampled state: for ``drake-discrete`` a continuous twin of the diagram evaluates them (as MuJoCo's
``qacc_smooth``: the discrete plant's own acceleration port is the step map ``(v+ - v) / dt``).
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
from .base import Capabilities, Engine, RunPlan, Setting, main_body_factor, sample_period, slide_force
from .hinge_chain import (CHAIN_SETTINGS, EXACT_MODEL, FULL_LINKS, MODEL_SETTINGS, QUICK_LINKS, SAMPLE_SETTING,
                          FixedStepChain, calibration_of, chain_history)



@functools.lru_cache(maxsize=1)
def import_error() -> str:
    """Why Drake cannot be used here ("" if it can); its modules are imported where a plant is built, so this
    module, and every command that does not run Drake, loads without it."""
    try:
        import pydrake.multibody.plant  # noqa: F401
    except ImportError as exc:  # the engines report themselves unavailable; the tool keeps working
        return f"drake is not installed ({exc}); pip install drake"
    return ""

#: Drake's integrator names (``pydrake.systems.analysis.GetIntegrationSchemes()`` less ``cenic``, which is for
#: contact); listed here so this module imports without Drake
INTEGRATORS = ("runge_kutta3", "runge_kutta5", "radau3", "radau1", "implicit_euler", "bogacki_shampine3",
               "velocity_implicit_euler", "runge_kutta2", "semi_explicit_euler", "explicit_euler")
#: those without an error estimate: they take the fixed step ``dt``
FIXED_STEP = ("runge_kutta2", "semi_explicit_euler", "explicit_euler")
#: ``drake-discrete``'s ``dt = "auto"``: this fraction of the explicit limit ``2 / omega_max`` (as ``mujoco``)
AUTO_STEP_FRACTION = 0.75
#: half-size of the main body's box [m] (its inertia only: it does not rotate)
BOX = 0.05


# ---------------------------------------------------------------------------------------------- the model
def _num(value: float) -> str:
    return repr(float(value))


def sdformat(scenario: Scenario, settings: Mapping[str, Any]) -> str:
    """SDFormat 1.9 text of the drop's multibody model (the plant is parsed from it; the cushion and the tendon
    corrections are the LeafSystem's, named in the file's comment)."""
    beam, links = scenario.beam, settings["links"]
    calibration = calibration_of(scenario, settings)
    h = beam.length / links
    mass, bend = chain_model.link_properties(beam, links, settings["rotary_inertia"])
    beta = rayleigh_beta(beam)
    main = main_body_factor(scenario) * scenario.main_body.mass
    box = main * BOX * BOX * 2 / 3
    polar = min(mass * beam.polar_gyration_squared, bend)  # no dof turns about the beam: any positive value
    lines = [
        '<?xml version="1.0"?>',
        f"<!-- crossval Drake engine, scenario {scenario.name}: {links} links, stiffness rule {calibration.rule} "
        f"(scale {calibration.scale!r}).",
        "     SI units; z up; the prismatic joint 'drop' points down, so its position is y1.",
        "     Not in this file (crossval adds them as one LeafSystem on the plant's applied generalized force): the",
        "     cushion force on 'drop' and the rank-one mode corrections on the hinges "
        f"{list(calibration.tendon_stiffness)!r} N m/rad along {[list(c) for c in calibration.tendon_coef]!r}. -->",
        '<sdf version="1.9">',
        f'  <model name="{scenario.name}">',
        '    <link name="main_body">',
        f"      <inertial><mass>{_num(main)}</mass><inertia><ixx>{_num(box)}</ixx><iyy>{_num(box)}</iyy>"
        f"<izz>{_num(box)}</izz><ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial>",
        "    </link>",
        '    <joint name="drop" type="prismatic"><parent>world</parent><child>main_body</child>'
        "<axis><xyz>0 0 -1</xyz></axis></joint>",
    ]
    parent = "main_body"
    for i in range(links):
        k = calibration.hinge_stiffness[i]
        lines += [
            f'    <link name="link{i}">',
            f"      <pose>{_num(i * h)} 0 0 0 0 0</pose>",
            f"      <inertial><pose>{_num(h / 2)} 0 0 0 0 0</pose><mass>{_num(mass)}</mass><inertia>"
            f"<ixx>{_num(polar)}</ixx><iyy>{_num(bend)}</iyy><izz>{_num(bend)}</izz>"
            "<ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial>",
            "    </link>",
            f'    <joint name="hinge{i}" type="revolute"><parent>{parent}</parent><child>link{i}</child>'
            f"<axis><xyz>0 1 0</xyz><dynamics><damping>{_num(beta * k)}</damping>"
            f"<spring_reference>0</spring_reference><spring_stiffness>{_num(k)}</spring_stiffness></dynamics>"
            "</axis></joint>",
        ]
        parent = f"link{i}"
    lines += [
        '    <link name="tip_mass">',
        f"      <pose>{_num(beam.length)} 0 0 0 0 0</pose>",
        f"      <inertial><mass>{_num(beam.tip_mass)}</mass><inertia><ixx>0</ixx><iyy>0</iyy><izz>0</izz>"
        "<ixy>0</ixy><ixz>0</ixz><iyz>0</iyz></inertia></inertial>",
        "    </link>",
        f'    <joint name="tip" type="fixed"><parent>{parent}</parent><child>tip_mass</child></joint>',
        "  </model>",
        "</sdf>",
        "",
    ]
    return "\n".join(lines)




def highest_frequency(scenario: Scenario, settings: Mapping[str, Any]) -> float:
    """The chain's highest natural frequency [Hz], main body fixed (what bounds an explicit step)."""
    return chain_model.highest_frequency(scenario.beam, settings["links"], settings["rotary_inertia"],
                                         calibration_of(scenario, settings))


class _Diagram:
    """The plant parsed from :func:`sdformat` plus the LeafSystem of the slide force and the mode corrections."""

    def __init__(self, scenario: Scenario, settings: Mapping[str, Any], time_step: float):
        from pydrake.multibody.parsing import Parser
        from pydrake.multibody.plant import DiscreteContactApproximation, MultibodyPlant
        from pydrake.systems.framework import DiagramBuilder, LeafSystem

        calibration = calibration_of(scenario, settings)
        links = settings["links"]
        builder = DiagramBuilder()
        plant = builder.AddSystem(MultibodyPlant(time_step))
        if time_step > 0:
            plant.set_discrete_contact_approximation(DiscreteContactApproximation.kSap)
        Parser(plant).AddModelsFromString(sdformat(scenario, settings), "sdf")
        gravity = scenario.drop.gravity if scenario.drop.gravity_during_impact else 0.0
        plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, -gravity])
        plant.Finalize()
        nv = plant.num_velocities()
        if nv != links + 1 or plant.num_positions() != nv:
            raise EngineFailure(f"drake: the parsed plant has {plant.num_positions()} positions and {nv} velocities, "
                                f"expected {links + 1} each")
        order = [plant.GetJointByName(name).velocity_start() for name in ["drop"] + [f"hinge{i}" for i in range(links)]]
        if order != list(range(nv)):
            raise EngineFailure(f"drake: unexpected generalized coordinate order {order}")
        law = slide_force(scenario)
        # the tendons in plain floats: numpy's matrix-vector product is BLAS, whose last bits move with the kernel,
        # and the error-controlled steps would turn those into another step sequence (reference.common)
        tendons = [(tuple(float(c) for c in coef), float(k))
                   for coef, k in zip(calibration.tendon_coef, calibration.tendon_stiffness)]
        beta = rayleigh_beta(scenario.beam)
        self.evaluations = 0
        outer = self

        class _SlideAndModes(LeafSystem):
            def __init__(self):
                super().__init__()
                self.state = self.DeclareVectorInputPort("state", 2 * nv)
                self.DeclareVectorOutputPort("generalized_force", nv, self.calc)

            def calc(self, context, output):
                outer.evaluations += 1
                x = self.state.Eval(context).tolist()
                force = [0.0] * nv
                force[0] = float(law(x[0], x[nv], context.get_time()))
                for coef, k in tendons:
                    stretch = math.fsum(c * (q + beta * v) for c, q, v in zip(coef, x[1:nv], x[nv + 1:]))
                    for j, c in enumerate(coef, start=1):
                        force[j] -= c * k * stretch
                output.SetFromVector(force)

        forces = builder.AddSystem(_SlideAndModes())
        builder.Connect(plant.get_state_output_port(), forces.get_input_port(0))
        builder.Connect(forces.get_output_port(0), plant.get_applied_generalized_force_input_port())
        self.diagram, self.plant, self.nv = builder.Build(), plant, nv
        self.context = self.diagram.CreateDefaultContext()
        self.plant_context = plant.GetMyMutableContextFromRoot(self.context)
        self.acceleration_port = plant.get_generalized_acceleration_output_port()

    def set_state(self, t: float, x: np.ndarray) -> None:
        self.context.SetTime(t)
        self.plant.SetPositionsAndVelocities(self.plant_context, x)

    def acceleration(self) -> np.ndarray:
        """Forward dynamics at the context's state (continuous plants only)."""
        return self.acceleration_port.Eval(self.plant_context)


def _initial_state(scenario: Scenario, nv: int) -> np.ndarray:
    x = np.zeros(2 * nv)
    x[nv] = scenario.initial_velocity  # every point moves down at v0, the beam undeformed
    return x


# ---------------------------------------------------------------------------------------------- engines
#: the accuracy targets of a 10-link chain against ``fem-nl`` (``mujoco``'s); measured worst at the defaults over the
#: 15 shipped scenarios (reports/results.json of 366c28c): ``drake`` 0.096 / 0.159 / 0.108 % (tip_rel_disp,
#: tip_rel_acc, root_stress), the chain's discretisation (chain-exact's, the same figures) plus its integration (up to
#: 0.0000 / 0.028 / 0.0004 %); ``drake-discrete`` 0.096 / 0.248 / 0.109 %, MuJoCo's Euler to round-off
_TARGET = "accuracy target of a 10-link chain; measured worst at defaults {} % over the shipped scenarios"


class _DrakeBase(Engine):
    """What both Drake engines share: availability, versions, the chain's settings, modes, the run loop."""

    CAPABILITIES = Capabilities("large-rotation", modes=True, simulator="drake", exact_model=EXACT_MODEL,
                                model_settings=MODEL_SETTINGS)
    TOLERANCES = {"tip_rel_disp": Tolerance(0.003, 0.0, _TARGET.format(0.10)),
                  "tip_rel_acc": Tolerance(0.005, 0.0, _TARGET.format(0.16)),
                  "root_stress": Tolerance(0.003, 0.0, _TARGET.format(0.11))}

    def availability(self) -> tuple[bool, str]:
        if import_error():
            return False, import_error()
        return True, f"drake {metadata.version('drake')}"

    def versions(self) -> dict[str, str]:
        return {**super().versions(), "drake": "absent" if import_error() else metadata.version("drake")}

    def _modes(self, scenario: Scenario, settings: dict, count: int) -> np.ndarray:
        return _linearised_frequencies(scenario, settings)[:count]

    def _history(self, scenario: Scenario, settings: dict, raw: dict, used: dict, note: str) -> TimeHistory:
        return chain_history(self.name, scenario, settings, raw["time"], raw["state"], raw["accel"], used, note)

    def export_model(self, scenario: Scenario, folder) -> list[Path]:
        """Write ``<folder>/<scenario>.drake.sdf`` (default settings): the SDFormat the plant is parsed from."""
        path = Path(folder) / f"{scenario.name}.drake.sdf"
        atomic_write_text(path, sdformat(scenario, self.resolve_settings(scenario)))
        return [path]


def _linearised_frequencies(scenario: Scenario, settings: Mapping[str, Any]) -> np.ndarray:
    """Natural frequencies [Hz] of the Drake plant linearised about the undeformed pose with the main body held:
    M from ``CalcMassMatrix``, K from central differences of the forward dynamics at rest (``K = -M da/dq``; the
    springs are linear, so only the O(delta^2) geometric terms are left), ascending."""
    from scipy import linalg

    still = scenario.with_overrides({"drop.gravity_during_impact": False})
    model = _Diagram(still, settings, 0.0)
    nv, delta = model.nv, 1e-6
    model.set_state(0.0, np.zeros(2 * nv))
    mass = model.plant.CalcMassMatrix(model.plant_context)[1:, 1:]
    stiffness = np.empty((nv - 1, nv - 1))
    for j in range(1, nv):
        columns = []
        for sign in (1.0, -1.0):
            x = np.zeros(2 * nv)
            x[j] = sign * delta
            model.set_state(0.0, x)
            full_mass = model.plant.CalcMassMatrix(model.plant_context)
            columns.append(full_mass @ model.acceleration())
        # the slide is held: its row is the reaction, left out; M a = -K q on the hinges
        stiffness[:, j - 1] = -(columns[0] - columns[1])[1:] / (2 * delta)
    stiffness = 0.5 * (stiffness + stiffness.T)
    return np.sqrt(np.abs(linalg.eigh(stiffness, mass, eigvals_only=True))) / (2 * math.pi)


def _advance(name: str, simulator, model: _Diagram, times: np.ndarray, twin: _Diagram | None = None,
             lead: float = 0.0) -> dict:
    """Advance ``simulator`` to each sample time (less ``lead``); the state and the forward-dynamics acceleration
    at each (of ``model``'s own continuous plant, or of ``twin`` set to the sampled state at the sample's time)."""
    nv = model.nv
    state, accel = np.empty((times.size, 2 * nv)), np.empty((times.size, nv))
    reader = twin or model
    for k, t in enumerate(times):
        if k:
            try:
                simulator.AdvanceTo(t - lead)
            except RuntimeError as exc:  # Drake's NaN guard, a step size below the integrator's minimum
                raise EngineFailure(f"{name}: failed after t = {times[k - 1]:.6g} s: {str(exc).splitlines()[0]}; "
                                    "lower the time step (dt) or use another integrator") from None
        state[k] = model.plant.GetPositionsAndVelocities(model.plant_context)
        if twin is not None:
            twin.set_state(float(t), state[k])
        accel[k] = reader.acceleration()
        if not np.all(np.isfinite(state[k])):
            raise EngineFailure(f"{name}: diverged after t = {t:.6g} s; lower the time step (dt)")
    return {"time": times, "state": state, "accel": accel}


def _simulator(model: _Diagram, scenario: Scenario):
    from pydrake.systems.analysis import Simulator

    simulator = Simulator(model.diagram, model.context)
    model.set_state(0.0, _initial_state(scenario, model.nv))
    return simulator


def integrator_of(scenario: Scenario, settings: Mapping[str, Any]) -> str:
    """The integrator ``integrator = "auto"`` stands for: ``runge_kutta3``, whose step the chain's stiffest mode
    holds whatever the accuracy; ``radau3`` for a damped beam, whose damping ``beta K`` puts a decay rate
    ``beta omega_max^2`` on the stiffest mode that would hold an explicit step far lower (damped_drop: 34 s with
    ``runge_kutta3``, 7.8 s with ``radau3`` at the same peaks within 2e-6; undamped, ``radau3`` at 1e-6 is 1.6e-4
    off on the tip acceleration)."""
    if settings["integrator"] != "auto":
        return settings["integrator"]
    return "radau3" if scenario.beam.damping_ratio else "runge_kutta3"


class DrakeEngine(_DrakeBase):
    """The hinge chain in Drake's continuous MultibodyPlant, advanced by one of Drake's integrators."""

    name = "drake"
    description = "Drake: rigid-link chain with revolute springs, continuous plant, integrated to a target accuracy"
    SETTINGS = {
        **CHAIN_SETTINGS,
        "integrator": Setting("auto", "Drake integrator: " + " | ".join(INTEGRATORS) + "; auto: runge_kutta3, "
                              "radau3 for a damped beam (its damping bounds an explicit step)",
                              choices=("auto",) + INTEGRATORS),
        "accuracy": Setting(1e-6, "target accuracy of an error-controlled integrator (Drake's set_target_accuracy)"),
        "dt": Setting("auto", "largest step the integrator may take [s] (Drake's max_step_size); auto: the output "
                              "sample period (every sample is a step's end anyway)"),
        "sample_period": SAMPLE_SETTING,
    }
    LADDERS = {
        "quick": QUICK_LINKS,
        "full": FULL_LINKS
        + [{"links": 10, "accuracy": a} for a in (1e-4, 1e-8)],
    }
    BENCH_TARGET_S = 5.0
    COST_HINT_S = 3.5  # scheduling weight of ``all`` (Engine.COST_HINT_S), not a target

    def auto_time_step(self, scenario: Scenario, settings: Mapping[str, Any]) -> float:
        return sample_period(scenario, settings)

    def plan(self, scenario: Scenario, settings: dict) -> RunPlan:
        """At least one step per sample (the integrator's own steps are not known before it runs)."""
        period = sample_period(scenario, settings)
        samples = math.ceil(scenario.drop.duration / period - 1e-9) + 1
        nv = settings["links"] + 1
        return RunPlan(scenario.drop.duration / min(period, self.time_step(scenario, settings)), nv, samples,
                       samples * 8 * (3 * nv + 5), self.time_step(scenario, settings), period)

    def _run(self, scenario: Scenario, settings: dict) -> TimeHistory:
        from pydrake.systems.analysis import ResetIntegratorFromFlags

        model = _Diagram(scenario, settings, 0.0)
        simulator = _simulator(model, scenario)
        scheme = integrator_of(scenario, settings)
        integrator = ResetIntegratorFromFlags(simulator, scheme, self.time_step(scenario, settings))
        controlled = scheme not in FIXED_STEP
        if controlled:
            integrator.set_target_accuracy(settings["accuracy"])
        simulator.Initialize()
        period = sample_period(scenario, settings)
        count = math.ceil(scenario.drop.duration / period - 1e-9)
        raw = _advance(self.name, simulator, model, np.linspace(0.0, scenario.drop.duration, count + 1))
        steps = integrator.get_num_steps_taken()
        used = {"dt_used": scenario.drop.duration / steps, "integrator_used": scheme, "steps_taken": steps,
                "derivative_evaluations": integrator.get_num_derivative_evaluations(),
                "smallest_step": integrator.get_smallest_adapted_step_size_taken()
                if controlled else scenario.drop.duration / steps}
        accuracy = f"accuracy {settings['accuracy']:g}" if controlled else "fixed step"
        return self._history(scenario, settings, raw, used,
                             f"integrator {scheme} ({accuracy}), {steps} steps, mean h = "
                             f"{used['dt_used']:.3g} s")


class DrakeDiscreteEngine(FixedStepChain, _DrakeBase):
    """The hinge chain in Drake's discrete MultibodyPlant (SAP) at a fixed step."""

    name = "drake-discrete"
    description = "Drake: rigid-link chain with revolute springs, discrete plant (SAP) at a fixed step"
    SETTINGS = {
        **CHAIN_SETTINGS,
        "dt": Setting("auto", "time step [s], or auto: 0.75 of the explicit limit 2 / omega_max of the chain "
                              "(springs are explicit in Drake's discrete update)"),
        "sample_period": SAMPLE_SETTING,
    }
    LADDERS = {
        "quick": QUICK_LINKS,
        "full": FULL_LINKS
        + [{"links": 10, "dt": h} for h in (2e-6, 1e-6, 5e-7)],
    }
    TOLERANCES = {**_DrakeBase.TOLERANCES, "tip_rel_acc": Tolerance(0.005, 0.0, _TARGET.format(0.25))}
    LIMIT_WHY = "springs are explicit in Drake's discrete update"
    BENCH_TARGET_S = 3.0
    COST_HINT_S = 2.2

    def auto_time_step(self, scenario: Scenario, settings: Mapping[str, Any]) -> float:
        return AUTO_STEP_FRACTION * self.explicit_limit(scenario, settings)

    def explicit_limit(self, scenario: Scenario, settings: Mapping[str, Any]) -> float:
        """``2 / omega_max`` of the chain (main body fixed): springs are explicit in Drake's discrete update."""
        return 2.0 / (2 * math.pi * highest_frequency(scenario, settings))

    def _run(self, scenario: Scenario, settings: dict) -> TimeHistory:
        step, every, samples = self.step_plan(scenario, settings)
        model = _Diagram(scenario, settings, step)
        twin = _Diagram(scenario, settings, 0.0)
        simulator = _simulator(model, scenario)
        simulator.Initialize()
        # Drake applies the discrete update of t_n = n h at the start of the step from t_n: advancing to half a step
        # before a sample's time holds every update before it and none at it, whatever the round-off of n h
        times = np.arange(samples) * (step * every)
        raw = _advance(self.name, simulator, model, times, twin, lead=0.5 * step)
        return self._history(scenario, settings, raw, {"dt_used": step},
                             f"discrete SAP plant, h = {step:.3g} s")
