"""MuJoCo engine: the beam as a chain of rigid links joined by spring hinges, on a main body on a slide.

Model.  The main body (mass ``m1``) slides on a vertical joint whose axis points down, so its
``qpos`` is ``y1`` (downward positive).  The cantilever is ``N`` equal rigid links of length ``h = L/N``
with hinges at ``x_j = j h`` (``j = 0 .. N-1``; hinge 0 is the clamp), axis perpendicular to the beam and to
the drop direction; a positive hinge angle turns the beam downward.  Each link carries the mass of its
segment, ``rho A h``, at its midpoint with the rotational inertia ``rho A h^3 / 12`` of a uniform rod: that is
the segment's translational kinetic energy, which Euler-Bernoulli keeps.  The cross-section's rotary inertia
``rho I h`` (Rayleigh's correction) is not in Euler-Bernoulli and is added only with ``rotary_inertia``.
The tip mass is a point mass at ``x = L``.

Hinge stiffness (``stiffness_rule``), with ``EI`` the bending stiffness:

- ``naive``: ``k = EI / h`` at every hinge; the root is too soft by half a link: first order in ``N``.
- ``half-root``: ``k = EI / (tributary length)``; the clamp hinge has half a link on one side only, so
  ``k_0 = 2 EI / h`` (the Hencky bar-chain, central differences): second order in ``N``.
- ``f1-matched``: ``half-root`` times one factor ``s = (f1_analytic / f1_chain)^2`` so the chain's first
  frequency (main body fixed) equals the analytic one (PHYSICS.md); K scales uniformly, so one factor does it.
- ``f1f2-matched``: ``f1-matched`` plus one fixed tendon, a rank-one stiffness ``d (M phi_2)(M phi_2)^T``
  that moves mode 2 alone (``phi_2`` is M-orthonormal, so every other mode stays put) onto the analytic
  second frequency.  Why: the tip acceleration carries up to 0.7 % of mode 2 (1968 Hz, ~93 cycles in the
  window); the chain's mode 2 is ~0.7 % low at N = 12, which scrambles its phase at the peak and makes the
  ``tip_rel_acc`` peak error wander with N (measured against ``fem``: +0.25 .. -0.58 % for N = 8 .. 24 with
  ``f1-matched``, 0.10 .. 0.15 % for N = 8 .. 16 with ``f1f2-matched``).

The cushion is the shared actuator with a user bias of ``crossval/engines/mujoco/common.py``.

Building.  The model is a ``mujoco.MjSpec`` built element by element (:func:`chain_spec`, :func:`drop_spec`) and
compiled directly; every inertia is explicit and geoms only draw (``inertiafromgeom`` false: a capsule's density
would add its caps' mass).  The engine addresses elements by name: the slide ``drop``, hinges ``hinge0`` (the
clamp) .. ``hinge{N-1}``, bodies ``main_body``, ``link<i>``, ``tip_mass``, site ``tip``, tendon ``mode2``,
actuator ``cushion``, keyframe ``impact``.  The calibration reads the chain's M and K from the same builder with
the main body welded to the world.  ``export_model`` writes the spec with MuJoCo's own XML writer
(deterministic; it loads alone, the cushion then inactive); that writer keeps 6 significant digits, so the file
is for viewing, the runs use the spec itself.

Channels.  ``tip_rel_disp`` is the tip site's height below the main body; ``tip_rel_acc`` is the second
derivative of the chain kinematics ``w(L) = sum_i h sin(theta_i)`` (``theta_i`` the cumulative angle) from the
joint accelerations, not a difference of two absolute accelerations; ``root_stress = M_root r / I`` with
``M_root`` the spring torque on the clamp hinge (the clamp hinge carries the whole moment of the outboard
links, so that torque is the bending moment at ``x = 0``), signed as ``-E r y2_xx(0)``.  Samples are taken after
an ``mj_forward`` at the sample time, because after ``mj_step`` the accelerations and spring forces in
``mjData`` belong to the start of the step.  Accelerations are ``qacc_smooth`` (continuous-time ``M^-1 f``),
which stays the physical acceleration under ``discrete``, where ``qacc`` is the step map ``(v+ - v)/h``.

Coupling: ``two-way`` is the multibody model itself.  ``one-way`` (paper eq. 36: the main body moves as if
alone, ``m1 y1_tt + F(y1) = 0``, and drives the beam) multiplies the main body's mass and the cushion law by
``ONE_WAY_MASS_FACTOR`` (``crossval/engines/base.py``): ``y1_tt = -F / m1 - R / (factor m1)``, so the beam's
reaction ``R`` (a ~0.2 % effect at factor 1) drops to ~2e-7 while the beam still feels the base motion;
MuJoCo's tree-structured factorization of M does not lose the light links' precision to the heavy root.
"""

from __future__ import annotations

import functools
import math
import time
from pathlib import Path

import numpy as np
from scipy import linalg

from ...errors import SettingsError
from ...io import atomic_write_text
from ...metrics import Tolerance
from ...reference.chain import (STIFFNESS_RULES, Calibration, chain_channels, half_root_stiffness,  # noqa: F401
                               rule_calibration)
from ...reference.common import rayleigh_beta
from ...reference.modes import duffing_amplitude
from ...result import TimeHistory
from ...scenario import Scenario
from ..base import Capabilities, Setting, check_curve_range, sample_period, whole_samples
from ..hinge_chain import EXACT_MODEL, MODEL_SETTINGS, FULL_LINKS, QUICK_LINKS
from .common import (INTEGRATORS, STABILITY_LIMIT, DivergenceWatch, MujocoBase, add_cushion,
                     cushion_callback, cushion_installed, main_body_factor, mujoco, pulse_force, python_callback,
                     time_steps, verify_cushion)

#: ``dt = "auto"``: this fraction of the chain's explicit limit; halving or quartering the step moved the
#: peaks by < 0.08 % (N = 10, all scenarios), the chain's spatial error dominates
AUTO_STEP_FRACTION = 0.75
BOX = 0.05  #: half-size of the main body's box [m], drawing only


# ---------------------------------------------------------------------------------------------- the chain
def _add_section_geom(body, beam, h: float) -> None:
    """The link's drawing (no mass: inertias are explicit): a box for a rectangular section, else a capsule."""
    if beam.section == "rectangle":  # bending in the drop direction (z): the section's height is along z
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, pos=[h / 2, 0, 0], size=[h / 2, beam.width / 2, beam.height / 2],
                      rgba=[0.7, 0.7, 0.75, 1])
    else:
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[0, 0, 0, h, 0, 0], size=[beam.fibre_distance, 0, 0],
                      rgba=[0.7, 0.7, 0.75, 1])


def link_inertia(beam, links: int, rotary_inertia: bool) -> tuple[float, np.ndarray]:
    """Mass [kg] and principal inertia (along, hinge axis, out of plane) [kg m^2] of one link about its centre."""
    h = beam.length / links
    mass = beam.mass_per_length * h
    bend = mass * h * h / 12.0 + (mass * beam.gyration_squared if rotary_inertia else 0.0)
    # no dof turns about the beam axis: its inertia is capped so MuJoCo's triangle inequality holds for short links
    return mass, np.array([min(mass * beam.polar_gyration_squared, bend), bend, bend])


@functools.lru_cache(maxsize=64)
def calibrate(beam, links: int, rule: str, rotary_inertia: bool) -> Calibration:
    """Hinge springs (and tendon corrections) of a stiffness rule (``crossval.reference.chain.rule_calibration``),
    from the chain's own M (``mj_fullM``); its twin from the analytic M is ``crossval.reference.chain.calibrate``."""
    if rule in ("naive", "half-root"):  # no matrix needed
        return rule_calibration(beam, links, rule, None, None)
    half_root = Calibration("half-root", tuple(half_root_stiffness(beam, links)))
    mass, stiffness = chain_matrices(_compile(chain_spec(beam, links, rotary_inertia, half_root)))
    return rule_calibration(beam, links, rule, mass, stiffness)


def chain_spec(beam, links: int, rotary_inertia: bool, calibration: Calibration,
               main_body_mass: float | None = None, beta: float = 0.0) -> mujoco.MjSpec:
    """Spec of the main body carrying the chain, the tip mass and the mode tendons; gravity and contact off.

    ``beta`` > 0: stiffness-proportional beam damping, every hinge's and tendon's damping ``beta`` times its
    stiffness (``C = beta K`` of the chain exactly; MuJoCo's Euler integrates joint damping implicitly).

    With ``main_body_mass`` the main body slides on the joint ``drop``; without it the main body is welded to
    the world: the clamped chain alone, whose M and K the calibration and the stability limit read.
    """
    spec = mujoco.MjSpec()
    spec.modelname = "chain"
    spec.compiler.degree = False  # SI units throughout
    spec.compiler.autolimits = True
    # every inertia is explicit (a capsule with a density would add its caps' mass): geoms only draw
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.option.gravity = [0.0, 0.0, 0.0]
    spec.option.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT
    # set before any geom is added: a new element copies its default class
    spec.default.geom.contype = spec.default.geom.conaffinity = 0

    main = spec.worldbody.add_body(name="main_body")
    if main_body_mass is not None:
        main.add_joint(name="drop", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, -1])  # qpos = y1, downward
        main.explicitinertial, main.mass, main.ipos = True, main_body_mass, [0, 0, 0]
        main.inertia = [main_body_mass * BOX * BOX * 2 / 3] * 3  # a solid cube of side 2 BOX
    main.add_geom(name="main_body", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[-BOX, 0, 0], size=[BOX] * 3,
                  rgba=[0.6, 0.6, 0.7, 1])

    h = beam.length / links
    link_mass, link_principal = link_inertia(beam, links, rotary_inertia)
    parent = main
    for i in range(links):
        # each link starts at its hinge: the clamp sits on the main body's origin, the others a link further on
        parent = parent.add_body(name=f"link{i}", pos=[0.0 if i == 0 else h, 0, 0], explicitinertial=True,
                                 mass=link_mass, ipos=[h / 2, 0, 0], inertia=link_principal)
        parent.add_joint(name=f"hinge{i}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 0],
                         stiffness=[calibration.hinge_stiffness[i]],
                         damping=[beta * calibration.hinge_stiffness[i]])
        _add_section_geom(parent, beam, h)
    tip = parent.add_body(name="tip_mass", pos=[h, 0, 0], explicitinertial=True, mass=beam.tip_mass,
                          ipos=[0, 0, 0], inertia=[0, 0, 0])
    tip.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[2 * beam.fibre_distance, 0, 0], rgba=[0.8, 0.3, 0.2, 1])
    tip.add_site(name="tip")

    # rank-one stiffness k (c . theta)^2 / 2 along c = M phi_n: it moves mode n only
    for n, (coef, stiffness) in enumerate(zip(calibration.tendon_coef, calibration.tendon_stiffness), start=2):
        tendon = spec.add_tendon(name=f"mode{n}", stiffness=[stiffness], damping=[beta * stiffness])
        for j, c in enumerate(coef):
            tendon.wrap_joint(f"hinge{j}", c)
    return spec


def auto_step(scenario: Scenario, settings: dict) -> float:
    """``dt = "auto"``: ``AUTO_STEP_FRACTION`` of the chain's explicit stability limit."""
    highest = _highest_frequency(scenario.beam, settings["links"], settings["rotary_inertia"],
                                 _calibration(scenario, settings))
    return AUTO_STEP_FRACTION * STABILITY_LIMIT["euler"] / (2 * math.pi * highest)


def step_plan(scenario: Scenario, settings: dict) -> tuple[float, int, int]:
    """(step [s], steps per sample, number of samples): the requested step (``Engine.time_step``: the ``dt``
    setting or :func:`auto_step`) shortened so whole samples end on the window."""
    return whole_samples(scenario, MujocoEngine().time_step(scenario, settings), sample_period(scenario, settings))


def stability_limit(scenario: Scenario, settings: dict) -> tuple[float, float, str]:
    """(largest stable step [s], the frequency that sets it [Hz], which one) for the integrator.

    Joint springs are explicit except under ``discrete``; the cushion (a user bias evaluated at the start of
    the step) is explicit under every integrator, its tangent stiffness taken at the drop's peak compression.
    """
    beam = scenario.beam
    candidates = [] if scenario.excitation.prescribed else [(cushion_frequency(scenario), "cushion")]
    if settings["integrator"] != "discrete":
        highest = _highest_frequency(beam, settings["links"], settings["rotary_inertia"],
                                     _calibration(scenario, settings))
        candidates.append((highest, "highest chain frequency"))
    frequency, what = max(candidates)
    factor = STABILITY_LIMIT.get(settings["integrator"], STABILITY_LIMIT["euler"])
    return factor / (2 * math.pi * frequency), frequency, what


def cushion_frequency(scenario: Scenario) -> float:
    """The cushion's frequency [Hz] with its tangent stiffness at the drop's peak compression (an explicit force:
    it bounds the step too)."""
    beam = scenario.beam
    total_mass = scenario.main_body.mass + (0.0 if scenario.one_way else beam.beam_mass + beam.tip_mass)
    peak = duffing_amplitude(total_mass, scenario.cushion.k0, scenario.cushion.e, scenario.drop.impact_velocity)
    return math.sqrt(scenario.cushion.stiffness(peak) / total_mass) / (2 * math.pi)


def _calibration(scenario: Scenario, settings: dict) -> Calibration:
    return calibrate(scenario.beam, settings["links"], settings["stiffness_rule"], settings["rotary_inertia"])


#: the line of the exported model's comment that says what the cushion is
CUSHION_COMMENT = {
    "actuator": "    Actuator 'cushion': F(y1) = k0 y1 + e y1^3 as a user bias (mjcb_act_bias), "
                "zero without the callback.",
    "native": "    Cushion F(y1) = k0 y1 + e y1^3 as MuJoCo's polynomial spring (stiffness k0 0 e): on the slide "
              "'drop' (bilateral) or on the tendon 'cushion' with the dead band springlength (-1e6, 0) (unilateral).",
}


def drop_spec(scenario: Scenario, settings: dict | None = None, cushion: str = "actuator") -> mujoco.MjSpec:
    """Spec of the drop model: the chain on the sliding main body, step and gravity, cushion, impact keyframe.

    ``cushion``: ``"actuator"`` (this engine: user bias and callback) or ``"native"`` (``mujoco-native``: MuJoCo's
    polynomial joint / dead-band tendon spring), see :func:`crossval.engines.mujoco.common.add_cushion`.
    """
    settings = {**MujocoEngine.DEFAULTS, **(settings or {})}
    drop, links = scenario.drop, settings["links"]
    calibration = _calibration(scenario, settings)
    spec = chain_spec(scenario.beam, links, settings["rotary_inertia"], calibration,
                      main_body_factor(scenario) * scenario.main_body.mass, rayleigh_beta(scenario.beam))
    spec.modelname = scenario.name
    # MuJoCo's writer keeps this one comment, none on the elements: say here what they are
    spec.comment = "\n".join([
        "",
        f"    crossval MuJoCo engine, scenario {scenario.name}: {links} links, stiffness rule {calibration.rule} "
        f"(scale {calibration.scale:.12g}).",
        "    SI units; z up; the slide 'drop' points down, so its qpos is y1.",
        "    Tendons 'mode<n>': a rank-one stiffness along M phi_n, which moves mode n only.",
        CUSHION_COMMENT[cushion],
        "    Keyframe 'impact': zero deformation, every point moving down at v0 = sqrt(2 g H).",
        "    Numbers carry the 6 significant digits of MuJoCo's writer: for viewing; the engine compiles its spec.",
        "  "])
    spec.option.timestep = step_plan(scenario, settings)[0]
    spec.option.integrator = getattr(mujoco.mjtIntegrator, INTEGRATORS[settings["integrator"]])
    spec.option.gravity = [0.0, 0.0, -drop.gravity if drop.gravity_during_impact else 0.0]
    add_cushion(spec, scenario, cushion)
    # qvel is in dof order: the slide is the tree's root, so it comes first
    spec.add_key(name="impact", qvel=[scenario.initial_velocity] + [0.0] * links)
    return spec


def mjcf(scenario: Scenario, settings: dict | None = None) -> str:
    """MJCF text of the drop model by MuJoCo's own writer (deterministic); it loads alone, cushion inactive."""
    return drop_spec(scenario, settings).to_xml()


def _compile(spec: mujoco.MjSpec) -> mujoco.MjModel:
    """Compiled model of a spec; a compiler error is a settings error (the settings shaped the model)."""
    try:
        return spec.compile()
    except ValueError as exc:
        raise SettingsError(f"mujoco: the generated model does not compile: {exc}") from None


def _hinges(model) -> list:
    """The chain's hinge joints by name, clamp (``hinge0``) first."""
    count = sum(model.joint(j).name.startswith("hinge") for j in range(model.njnt))
    return [model.joint(f"hinge{i}") for i in range(count)]


def chain_matrices(model) -> tuple[np.ndarray, np.ndarray]:
    """Mass and stiffness matrices of the hinge chain at the undeformed pose, main body fixed.

    M comes from ``mj_fullM``; K from finite differences of ``qfrc_spring`` (hinge springs and fixed
    tendons), which is exact because those springs are linear in ``qpos``.
    """
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    hinges = _hinges(model)
    dofs = [hinge.dofadr[0] for hinge in hinges]  # a slide, if any, is left out: the main body is held fixed
    stiffness = np.empty((len(dofs), len(dofs)))
    delta = 1e-3  # [rad]; joint and fixed-tendon springs are linear in qpos, so any size is exact
    for col, hinge in enumerate(hinges):
        data.qpos[:] = model.qpos0
        data.qpos[hinge.qposadr[0]] += delta
        mujoco.mj_forward(model, data)
        stiffness[:, col] = -data.qfrc_spring[dofs] / delta
    return full[np.ix_(dofs, dofs)], 0.5 * (stiffness + stiffness.T)


def chain_frequencies(model) -> np.ndarray:
    """All natural frequencies [Hz] of the chain with the main body fixed, ascending."""
    mass, stiffness = chain_matrices(model)
    return np.sqrt(np.abs(linalg.eigh(stiffness, mass, eigvals_only=True))) / (2 * math.pi)


@functools.lru_cache(maxsize=64)
def _highest_frequency(beam, links: int, rotary_inertia: bool, calibration: Calibration) -> float:
    """Highest chain frequency [Hz] (what limits an explicit step), tendon corrections included."""
    return float(chain_frequencies(_compile(chain_spec(beam, links, rotary_inertia, calibration)))[-1])


# ---------------------------------------------------------------------------------------------- simulate
def _simulate(scenario: Scenario, settings: dict, model, engine: str = "mujoco", data=None) -> dict[str, np.ndarray]:
    """Step over the window; sample state, accelerations and the clamp torque at the same instants (on ``data``,
    reset to the keyframe first, or a new ``mjData``)."""
    data = mujoco.MjData(model) if data is None else data
    mujoco.mj_resetDataKeyframe(model, data, model.key("impact").id)
    _, every, n_samples = step_plan(scenario, settings)
    slide, hinges = model.joint("drop"), _hinges(model)
    slide_qpos, slide_dof = slide.qposadr[0], slide.dofadr[0]
    hinge_qpos, hinge_dofs = [j.qposadr[0] for j in hinges], [j.dofadr[0] for j in hinges]
    tip_site, main_body, clamp = model.site("tip").id, model.body("main_body").id, model.joint("hinge0").dofadr[0]
    # mujoco-native's prescribed pulse: the motor ``pulse`` whose ctrl is the pulse's force, set before every step
    pulse = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, "pulse")
    drive = pulse_force(scenario) if pulse >= 0 else None
    raw = {"time": np.empty(n_samples), "y1": np.empty(n_samples), "y1_acc": np.empty(n_samples),
           "angle": np.empty((n_samples, len(hinges))), "rate": np.empty((n_samples, len(hinges))),
           "accel": np.empty((n_samples, len(hinges))), "tip": np.empty(n_samples),
           "clamp_torque": np.empty(n_samples)}
    with DivergenceWatch(data) as watch:
        for k in range(n_samples):
            if drive is not None:
                data.ctrl[pulse] = drive(data.time)
            mujoco.mj_forward(model, data)  # accelerations and spring forces of *this* state
            raw["time"][k] = data.time
            raw["y1"][k], raw["y1_acc"][k] = data.qpos[slide_qpos], data.qacc_smooth[slide_dof]
            raw["angle"][k] = data.qpos[hinge_qpos]  # relative hinge angles, clamp first
            raw["rate"][k], raw["accel"][k] = data.qvel[hinge_dofs], data.qacc_smooth[hinge_dofs]
            raw["tip"][k] = data.site_xpos[tip_site, 2] - data.xpos[main_body, 2]
            # the section's moment at the clamp: spring plus damper torque (Kelvin-Voigt beam damping)
            raw["clamp_torque"][k] = data.qfrc_spring[clamp] + data.qfrc_damper[clamp]
            if k + 1 < n_samples:
                if drive is None:
                    mujoco.mj_step(model, data, nstep=every)
                else:
                    for _ in range(every):
                        data.ctrl[pulse] = drive(data.time)
                        mujoco.mj_step(model, data)
                watch.check(engine, raw["time"][k])
    return raw


def _channels(scenario: Scenario, raw: dict) -> dict[str, np.ndarray]:
    """The five channels of the samples (``crossval.reference.chain.chain_channels``, which chain-exact shares)."""
    return chain_channels(scenario.beam, raw)


#: the accuracy targets of a hinge chain against the reference of its kinematics; measured worst at the defaults over
#: the 15 shipped scenarios (reports/results.json of 366c28c): 0.096 % tip_rel_disp (tip_mass_10g), 0.248 %
#: tip_rel_acc (damped_drop), 0.109 % root_stress (shock_half_sine); of which the chain's discretisation (chain-exact
#: against fem-nl) 0.096 / 0.159 / 0.108 % and MuJoCo's Euler at its auto step up to 0.008 / 0.094 / 0.007 %
_TARGET = "accuracy target of a 10-link chain; measured worst at defaults {} % over the shipped scenarios"


class MujocoEngine(MujocoBase):
    """Hinge-linked rigid-link chain in MuJoCo with calibrated joint stiffness and a cushion actuator."""

    name = "mujoco"
    #: measured peak / plan: 2.51-2.53 (tracemalloc; Engine.MEMORY_FACTOR)
    MEMORY_FACTOR = 2.7
    description = "MuJoCo: rigid-link chain with spring hinges, cushion by actuator callback"
    SETTINGS = {
        "links": Setting(10, "number of rigid links N", minimum=2),
        "stiffness_rule": Setting("f1f2-matched", "hinge springs: naive | half-root | f1-matched | f1f2-matched",
                                  choices=STIFFNESS_RULES),
        "rotary_inertia": Setting(False, "add rho I h (Rayleigh, not Euler-Bernoulli); the f1/f1f2 rules "
                                         "recalibrate it away"),
        "integrator": Setting("euler", "MuJoCo integrator: " + " | ".join(INTEGRATORS), choices=tuple(INTEGRATORS)),
        "dt": Setting("auto", "time step [s], or auto: 0.75 of the explicit stability limit"),
        "sample_period": Setting("auto", "output sampling [s], rounded to whole steps; auto: 1e-5 s, held in "
                                 "samples per period outside the shipped drops' periods"),
        "callback": Setting("fastest", "cushion callback: fastest (c if it builds, else python) | c | python",
                            choices=("fastest", "c", "python")),
    }
    LADDERS = {
        # dt "auto" follows the chain's explicit stability limit (~1/N^2): links set the cost
        "quick": QUICK_LINKS,
        "full": FULL_LINKS
        + [{"links": 10, "dt": h} for h in (2e-6, 1e-6, 5e-7)],
    }
    TOLERANCES = {"tip_rel_disp": Tolerance(0.003, 0.0, _TARGET.format(0.10)),
                  "tip_rel_acc": Tolerance(0.005, 0.0, _TARGET.format(0.25)),
                  "root_stress": Tolerance(0.003, 0.0, _TARGET.format(0.11))}
    CAPABILITIES = Capabilities("large-rotation", modes=True, simulator="mujoco", exact_model=EXACT_MODEL,
                                model_settings=MODEL_SETTINGS)
    BENCH_TARGET_S = 0.5
    COST_HINT_S = 0.5  # scheduling weight of ``all`` (Engine.COST_HINT_S), not a target

    def validate(self, scenario: Scenario, settings: dict) -> None:
        """Refuse a time step at or beyond the explicit stability limit (chain springs, cushion)."""
        if mujoco is None:
            return
        from ..base import MIN_SAMPLES

        # MuJoCo refuses moving bodies lighter than its absolute floor mjMINVAL (1e-15, in the model's SI units): a
        # link's inertia goes like rho A h^3 and its polar one like rho A h r^2, so a small enough beam cannot be a
        # chain at all; refuse in one line, naming the largest link count that compiles (or the engine that can)
        def lightest(links: int) -> float:
            mass, principal = link_inertia(scenario.beam, links, settings["rotary_inertia"])
            return min(mass, float(np.min(principal)))

        floor = mujoco.mjMINVAL
        if lightest(settings["links"]) < floor:
            fits = [n for n in range(settings["links"] - 1, 1, -1) if lightest(n) >= floor]
            fix = f"use links <= {fits[0]}" if fits else "no link count reaches it: use mujoco-flex (point-mass vertices)"
            raise SettingsError(f"{self.name}.links: the lightest inertia of a link is "
                                f"{lightest(settings['links']):.3g} (kg, kg m^2), below MuJoCo's absolute floor "
                                f"mjMINVAL = {floor:g} on moving bodies in SI units (beam L = {scenario.beam.length:g} "
                                f"m); {fix}")
        longest, period = scenario.drop.duration / MIN_SAMPLES, sample_period(scenario, settings)
        if period > longest:
            raise SettingsError(f"{self.name}.sample_period: {period:g} s leaves fewer than "
                                f"{MIN_SAMPLES} samples in the {scenario.drop.duration:g} s window; use <= {longest:.3g} s")
        auto = settings["dt"] == "auto"
        requested = step_plan(scenario, settings)[0] if auto else settings["dt"]
        limit, frequency, what = stability_limit(scenario, settings)
        if requested >= limit:
            raise SettingsError(
                f"mujoco.dt = {requested:.3g} s is unstable for integrator '{settings['integrator']}' with "
                f"{settings['links']} links: the stability limit is {limit:.3g} s ({what} {frequency:.4g} Hz); "
                "lower the step, use fewer links or integrator 'discrete'")
        super().validate(scenario, settings)  # the run plan against the step / memory / sample limits

    def auto_time_step(self, scenario: Scenario, settings: dict) -> float:
        return auto_step(scenario, settings)

    def plan(self, scenario: Scenario, settings: dict):
        """Steps of the (possibly automatic) step, and the samples kept: qpos, qvel, qacc and 3 more per sample."""
        from ..base import RunPlan

        step, every, samples = step_plan(scenario, settings)
        nv = settings["links"] + 1
        return RunPlan(scenario.drop.duration / step, nv, samples, samples * 8 * (3 * nv + 5), step, step * every)

    def cost(self, scenario: Scenario, settings: dict) -> float:
        step = step_plan(scenario, settings)[0]
        return scenario.drop.duration / step * (settings["links"] + 1)

    def stable_timestep(self, scenario: Scenario, settings: dict) -> float:
        """Largest stable step [s] for the integrator and scenario (see :func:`stability_limit`)."""
        return stability_limit(scenario, settings)[0]

    def _modes(self, scenario: Scenario, settings: dict, count: int) -> np.ndarray:
        return chain_frequencies(_compile(drop_spec(scenario, settings)))[:count]

    def _run(self, scenario: Scenario, settings: dict) -> TimeHistory:
        model = _compile(drop_spec(scenario, settings))
        callback, kind = cushion_callback(scenario, settings["callback"])
        data = mujoco.MjData(model)
        with cushion_installed(callback):
            verify_cushion(self.name, model, data, scenario, kind)  # the compiled callback is the law, or no run
            raw = _simulate(scenario, settings, model, self.name, data)
        check_curve_range(scenario, raw["y1"])
        calibration = _calibration(scenario, settings)
        return TimeHistory(
            time=raw["time"], channels=_channels(scenario, raw), engine=self.name, scenario=scenario.name,
            settings={"stiffness_scale": calibration.scale, "mode_corrections": list(calibration.tendon_stiffness),
                      "dt_used": model.opt.timestep, "callback_used": kind},
            notes=[f"{settings['links']} links, stiffness rule {calibration.rule} (scale {calibration.scale:.6f}), "
                   f"integrator {settings['integrator']}, h = {model.opt.timestep:.3g} s, {kind} cushion callback"],
        )

    def export_model(self, scenario: Scenario, folder) -> list[Path]:
        """Write ``<folder>/<scenario>.mujoco.xml`` (default settings, MuJoCo's own writer) for MuJoCo's viewer."""
        path = Path(folder) / f"{scenario.name}.mujoco.xml"
        atomic_write_text(path, mjcf(scenario, self.resolve_settings(scenario)))
        return [path]

    def benchmark_extras(self, scenario: Scenario) -> dict[str, float]:
        """Speed figures for ``crossval bench``: µs per step, wall per drop, callback overhead ratios."""
        settings = self.resolve_settings(scenario)
        model = _compile(drop_spec(scenario, settings))
        callback, kind = cushion_callback(scenario, settings["callback"])
        variants = {"bare": None, "used": callback, "python": python_callback(scenario)}
        with cushion_installed(None):
            best = time_steps(model, variants)
        start = time.perf_counter()
        self.run(scenario)
        return {"us_per_step": best["used"] * 1e6, "us_per_step_bare": best["bare"] * 1e6,
                "wall_per_drop_s": time.perf_counter() - start,
                "callback_overhead_ratio": best["used"] / best["bare"],
                "python_callback_overhead_ratio": best["python"] / best["bare"],
                "compiled_callback": float(kind == "c")}
