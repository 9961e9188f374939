"""``mujoco-flex``: the cantilever as MuJoCo's native 1-D deformable, a ``flexcomp`` cable with ``<elasticity>``.

Model.  The main body (mass ``m1``) slides on the vertical joint ``drop`` (axis down: qpos = ``y1``) and carries
a ``flexcomp type="direct" dim="1"`` cable of ``N`` equal segments, ``h = L / N``, radius ``r``, with
``<elasticity young="E">``.  MuJoCo 4.0.1 gives a 1-D flex a discrete-elastic-rod bending energy per interior
vertex, ``E_b = EI / (l_prev + l_next) |kb|^2`` with ``|kb| = 2 tan(phi / 2)`` (``phi`` the turn angle between the
two edges) and ``I = pi r^4 / 4`` from the radius (circular section, the default ``section``): read back from
``mjModel.flex_bending`` and from ``qfrc_spring`` (``tests/test_mujoco_models.py``).  Linearised, that is the
Hencky bar chain with hinge stiffness ``EI / h``: no spring constant is tuned, the stiffness comes from E and I.
Other sections get the radius of the circle with their I, ``(4 I / pi)^(1/4)`` (the model is planar, only I in
the bending plane enters; MuJoCo has no tube section); mass and the axial springs take the section's A, the
stress its outer fibre.  Beam damping (``beam.damping_ratio``): ``<elasticity damping="beta">`` with fem's Rayleigh
``beta = 2 zeta / omega_1`` (see Damping below).
Each vertex is a body with slide joints; the model is planar: the out-of-plane slides and the per-edge twist
hinges flexcomp adds are removed (in-plane bending does not twist; the twist bodies' ~1e-8 kg m^2 against their
torsion springs would set the step).  Axial: every edge is a spring ``EA / h`` (``<edge stiffness>``, the steel's
own axial stiffness), so the cable is extensible and geometrically exact (``kinematics = "large-rotation"``);
``axial = "none"`` keeps the vertices on their drop-direction slides only (small rotation, no axial modes, a
1.6-3.4 times larger step).

The clamp.  Pinning only the clamp vertex makes a pinned end (a zero-frequency mode); pinning the clamp vertex
and the next one clamps the beam at ``x = h`` (f1 +8.6 % at N = 10, first order).  Here a *ghost* vertex is
pinned ``g = 1e-6 h`` behind the clamp (both in the main body): the clamp vertex then bends with MuJoCo's
coefficient ``EI / (g + h)``, i.e. the root spring ``2 EI / h`` of central differences (``mujoco``'s half-root
rule), and the static tip deflection is exactly the half-root chain's: ``EI_eff = EI / (1 + 1 / (2 N^2))``,
second order.  Mass: lumped on the vertices, ``rho A h`` inside, ``rho A h / 2 + m2`` at the tip, the clamp's half
segment on the main body.  The cushion is ``mujoco``'s actuator with the shared callback (``common.py``); one-way
coupling scales the main body and the cushion by ``ONE_WAY_MASS_FACTOR`` as ``mujoco`` does.

Channels.  ``tip_rel_disp`` / ``tip_rel_acc``: minus the tip vertex's drop-direction slide position /
``qacc_smooth`` (relative to the main body by construction); ``root_stress = -M_root r / I`` with ``M_root`` the
moment about the clamp vertex of the flex's forces on the free vertices (every other hinge and edge spring is
internal to them and cancels), sampled after an ``mj_forward`` at the sample time as in ``mujoco``.

Step.  Bending and edge springs are explicit under both integrators offered, ``euler`` and ``rk4`` (MuJoCo 4.0.1
refuses flex elasticity under ``implicit`` / ``implicitfast`` and edge stiffness under ``discrete``, which would
also damp the beam modes: see ``FLEX_INTEGRATORS``).  The stable step of semi-implicit Euler is
``2 / omega_max``, with ``omega_max`` from the cable's M and tangent K (main body fixed): the axial edges set it
below N ~ 33 (``omega ~ 2 c / h``, ``c = sqrt(E / rho)``), the bending above (``~ 2 r c / h^2``): 2.0e-6 s at
N = 10, 9.9e-7 s at 20, 4.1e-7 s at 40 (baseline).  Measured: 0.98 of it runs, 1.02 diverges (N = 10 and 20);
``dt = "auto"`` takes 0.9 of it (stable up to 0.97 on ``large_deflection`` and ``cushion_e_1000``); 1/2 and
1/4 of the auto step move the peaks by < 0.001 %: the step is set by stability, the error is the spatial
discretisation.

Damping.  MuJoCo's flex damping is ``C = beta K_bend`` on the bending exactly (finite differences of
``qfrc_damper`` against ``beta`` times the tangent bending stiffness: 1e-14), so bending mode ``i`` has
``zeta_i = beta omega_i / 2``; free decay of the clamped 20-segment cable (damped_drop, zeta = 2 %): logarithmic
decrement zeta_1 = 0.019981 = beta omega_1,flex / 2 to 5e-7 (the target 0.02 less the cable's f1 error, -0.094 %),
zeta_2 = 0.19995 (target 0.2012, f2 0.6 % low).  The axial edges are left undamped (fem-nl's Kelvin-Voigt also
damps the axial strain rate; the axial modes, 7.2 to 320 kHz at N = 20, carry none of the compared channels,
and damping them would set a step ~ 2 / (beta omega_axial^2), smaller still).  The root moment
includes the damper forces (Kelvin-Voigt section): 0.006 % of the peak on damped_drop.  The damping is explicit
like the springs, and stiffness-proportional damping overdamps the top bending mode (zeta ~ 20 at N = 20): the
semi-implicit Euler limit of ``q'' + beta omega^2 q' + omega^2 q = 0`` is ``h < sqrt(beta^2 + 4 / omega^2) - beta``
(``~ 2 / (beta omega^2)``, falling like N^-4; :func:`damped_step_limit`, RK4 by bisection on its stability
polynomial), and ``stability_limit`` takes the smaller of it and the undamped one.  Measured on damped_drop at
N = 20: without beam damping 0.99 x 9.94e-7 s runs and 1.01 x diverges; with it the limit is 4.24e-8 s (0.98
runs, 1.02 diverges; RK4 5.91e-8 s, the same), 23 x smaller, so the automatic step (0.9 of it, 3.8e-8 s) costs
~13 s per 0.05 s drop instead of ~0.6 s.  Against fem-nl on damped_drop at the defaults, peak errors: tip_rel_disp
0.082 %, tip_rel_acc 0.055 %, root_stress 0.077 % (within the tolerances below, no scenario override).

Defaults, measured against ``fem`` (default settings; the shipped scenarios' tips move < 0.5 % of L, where the
draft large-rotation reference ``crossval/reference/fem_nl.py`` differs from ``fem`` by < 0.01 % on the baseline)
and, on ``large_deflection`` (w/L ~ 10 %), against that draft (16 elements, 1e-5 s).  Baseline, peak errors
(tip_rel_disp / tip_rel_acc / root_stress) and wall time per drop vs segments::

    N    step [s]   disp      acc       stress    wall
    4    4.8e-06   +4.26 %   +4.89 %   +0.21 %   0.12 s
    6    3.1e-06   +1.96 %   +3.27 %   +0.16 %   0.13 s
    8    2.3e-06   +1.11 %   +1.79 %   +0.10 %   0.17 s
    10   1.8e-06   +0.71 %   +1.30 %   +0.06 %   0.22 s
    14   1.3e-06   +0.37 %   +0.60 %   +0.03 %   0.35 s
    20   8.9e-07   +0.18 %   +0.46 %   +0.01 %   0.65 s
    28   6.4e-07   +0.09 %   -0.03 %   +0.01 %   1.05 s
    40   3.7e-07   +0.04 %   -0.10 %   +0.00 %   2.44 s

``tip_rel_disp`` falls at second order; ``tip_rel_acc`` wanders: it carries mode 2, whose frequency is 2.4 % low
at N = 10 and 0.6 % at 20 (lumped vertex masses), which shifts its phase at the peak.  20 segments is the default:
the first count with all three peaks within 0.5 % on every shipped small-deflection scenario (worst: 0.21 %
tip_rel_disp on ``cushion_e_500``, 0.46 % tip_rel_acc on the baseline, 0.05 % root_stress on ``cushion_e_500``;
0.18 / 0.56 / 0.29 % on ``large_deflection``) at ~0.65 s per 0.05 s drop (14 segments halve the cost and double
the errors).  Not covered: ``physical_drop``'s *second* impact, 0.73 s after the first: the cable's f1 is 0.09 %
low at 20 segments, so after ~140 undamped cycles of flight its residual vibration meets the second impact ~45
degrees out of phase and the window's tip_rel_acc peak is +9.0 % off (the first impact's is +0.35 %; ``mujoco``'s
f1/f2-matched chain stays within 0.1 % over the window); that 0.8 s drop also costs ~12 s at the default.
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
from ...reference.common import rayleigh_beta
from ...result import TimeHistory
from ...scenario import Scenario
from ..base import Capabilities, Setting, check_curve_range, sample_period, whole_samples
from .chain import cushion_frequency
from .common import (INTEGRATORS, STABILITY_LIMIT, DivergenceWatch, MujocoBase, add_cushion,
                     cushion_callback, cushion_installed, main_body_factor, mujoco, time_steps, verify_cushion)

#: ``dt = "auto"``: this fraction of the explicit stability limit (highest frequency of the flex)
AUTO_STEP_FRACTION = 0.9
#: length of the pinned ghost edge behind the clamp, per segment length: it makes the clamp vertex a bending
#: vertex with MuJoCo's coefficient EI / (g + h) on the squared curvature binormal, i.e. a root spring
#: 2 EI / (h + g) -> 2 EI / h (the clamp as central differences, second order); 1e-6 leaves 1e-6 of it
GHOST_FRACTION = 1e-6
#: Poisson's ratio given to MuJoCo (it only sets the torsion modulus; the model has no twist dof: planar bending)
POISSON = 0.3
AXIAL = ("elastic", "none")
#: MuJoCo 4.0.1 refuses flex elasticity under implicit / implicitfast ("no longer integrated implicitly") and flex
#: edge stiffness under discrete; discrete without the edges (axial "none") runs but damps the beam modes: peak
#: tip_rel_acc -0.8 % at the Euler step, -2.0 % at 5e-6 s, -5.8 % at 2e-5 s (baseline, 20 segments)
FLEX_INTEGRATORS = ("euler", "rk4")
BOX = 0.05  #: half-size of the main body's box [m], drawing only


# ---------------------------------------------------------------------------------------------- the model
def flex_radius(beam) -> float:
    """Radius given to the flexcomp: the beam's own for a circle, else the circle's with the beam's I (the model
    is planar: only the second moment in the bending plane enters; MuJoCo has no tube section)."""
    if getattr(beam, "section", "circle") == "circle":
        return beam.radius
    return (4.0 * beam.second_moment / math.pi) ** 0.25


def fibre_distance(beam) -> float:
    """Outer-fibre distance of the section, where the stress is taken (the radius for a circle)."""
    return getattr(beam, "fibre_distance", beam.radius)


def flex_xml(beam, segments: int, axial: str) -> str:
    """MJCF of the main body carrying the flexcomp cable (vertices: ghost, clamp, then one per segment end)."""
    h = beam.length / segments
    points = [-GHOST_FRACTION * h] + [j * h for j in range(segments + 1)]
    point = " ".join(f"{x!r} 0 0" for x in points)
    element = " ".join(f"{i} {i + 1}" for i in range(segments + 1))
    edge_stiffness = beam.youngs_modulus * beam.area / h if axial == "elastic" else 0.0
    # Rayleigh beam damping: MuJoCo's flex damping is beta times the bending stiffness (C = beta K_bend, read back
    # by finite differences of qfrc_damper); the axial edges are left undamped (module docstring, "Damping")
    beta = float(rayleigh_beta(beam))
    damping = f' damping="{beta!r}"' if beta else ""
    return f"""<mujoco model="flex">
  <compiler angle="radian" autolimits="true"/>
  <option gravity="0 0 0">
    <flag contact="disable"/>
  </option>
  <worldbody>
    <body name="main_body">
      <geom name="main_body" type="box" pos="{-BOX!r} 0 0" size="{BOX!r} {BOX!r} {BOX!r}" contype="0"
            conaffinity="0" mass="0" rgba="0.6 0.6 0.7 1"/>
      <flexcomp name="beam" type="direct" dim="1" point="{point}" element="{element}" radius="{flex_radius(beam)!r}"
                mass="1" rgba="0.7 0.7 0.75 1">
        <elasticity young="{beam.youngs_modulus!r}" poisson="{POISSON!r}"{damping}/>
        <edge equality="false" stiffness="{edge_stiffness!r}"/>
        <contact contype="0" conaffinity="0"/>
        <pin id="0 1"/>
      </flexcomp>
    </body>
  </worldbody>
</mujoco>
"""


def vertex_body(i: int) -> str:
    """Name of the body of free vertex ``i`` (1 = first vertex past the clamp, ``segments`` = the tip)."""
    return f"beam_{i + 1}"  # flexcomp numbers the points from 0: ghost 0, clamp 1


def flex_spec(beam, segments: int, axial: str, main_body_mass: float | None = None) -> mujoco.MjSpec:
    """Spec of the main body with the cable: planar (the out-of-plane slides and the twist hinges removed),
    vertex masses lumped (``rho A h``, tip ``rho A h / 2 + m2``, the clamp's half segment on the main body).

    With ``main_body_mass`` the main body slides on the joint ``drop`` (axis down, qpos = y1); without it the main
    body is the world's: the clamped cable alone, whose M and K the modes and the stability limit read.
    """
    spec = mujoco.MjSpec.from_string(flex_xml(beam, segments, axial))
    h = beam.length / segments
    for body in list(spec.bodies):
        if body.name.startswith("beam_twist"):
            for joint in list(body.joints):  # in-plane bending does not twist: no twist dof, planar model
                spec.delete(joint)
        elif body.name.startswith("beam_"):
            i = int(body.name.split("_")[1]) - 1
            body.explicitinertial = True
            body.mass = beam.mass_per_length * h * (0.5 if i == segments else 1.0) + (
                beam.tip_mass if i == segments else 0.0)
            body.inertia = [1e-12] * 3  # point masses: only slides, the inertia never enters
            for joint in list(body.joints):
                along, across = joint.axis[0] == 1, joint.axis[1] == 1
                if across or (along and axial == "none"):
                    spec.delete(joint)
                else:
                    joint.name = f"{'x' if along else 'z'}{i}"
    tip = spec.body(vertex_body(segments))
    tip.add_site(name="tip")
    main = spec.body("main_body")
    main.explicitinertial, main.ipos = True, [0, 0, 0]
    root_half = 0.5 * beam.mass_per_length * h  # the clamp vertex's half segment moves with the main body
    if main_body_mass is not None:
        main.add_joint(name="drop", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, -1])  # qpos = y1, downward
        main.mass = main_body_mass + root_half
        main.inertia = [main.mass * BOX * BOX * 2 / 3] * 3
    else:
        main.mass, main.inertia = root_half, [1e-12] * 3
    return spec


def _compile(spec) -> mujoco.MjModel:
    try:
        return spec.compile()
    except ValueError as exc:
        raise SettingsError(f"mujoco-flex: the generated model does not compile: {exc}") from None


def vertex_dofs(model, segments: int) -> tuple[list[int], list[int]]:
    """(axial dofs or [], drop-direction dofs) of the free vertices, clamp side first."""
    axial = [model.joint(f"x{i}").dofadr[0] for i in range(1, segments + 1)
             if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"x{i}") >= 0]
    return axial, [model.joint(f"z{i}").dofadr[0] for i in range(1, segments + 1)]


def flex_matrices(model, segments: int) -> tuple[np.ndarray, np.ndarray, list[int]]:
    """Mass and tangent stiffness matrices of the free vertices at the undeformed pose (main body held fixed),
    and the dofs they are over. K by central differences of ``qfrc_spring`` (MuJoCo's own flex forces)."""
    axial, drop = vertex_dofs(model, segments)
    dofs = sorted(axial + drop)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    full = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, full)
    delta = 1e-7 * model.flexedge_length0.max()  # [m]; the springs are smooth: central differences, O(delta^2)
    stiffness = np.empty((len(dofs), len(dofs)))
    for col, dof in enumerate(dofs):
        forces = []
        for sign in (1.0, -1.0):
            data.qpos[:] = model.qpos0
            data.qpos[model.jnt_qposadr[model.dof_jntid[dof]]] += sign * delta
            mujoco.mj_forward(model, data)
            forces.append(data.qfrc_spring[dofs].copy())
        stiffness[:, col] = -(forces[0] - forces[1]) / (2 * delta)
    return full[np.ix_(dofs, dofs)], 0.5 * (stiffness + stiffness.T), dofs


def _clamped_model(beam, segments: int, axial: str):
    return _compile(flex_spec(beam, segments, axial))


@functools.lru_cache(maxsize=64)
def flex_modes(beam, segments: int, axial: str) -> tuple[np.ndarray, np.ndarray]:
    """(bending frequencies [Hz] ascending, all frequencies [Hz] ascending) of the clamped cable.

    A mode is a bending mode when most of its kinetic energy is in the drop direction (axial modes interleave
    with the bending ones above mode 3)."""
    model = _clamped_model(beam, segments, axial)
    mass, stiffness, dofs = flex_matrices(model, segments)
    lam, vectors = linalg.eigh(stiffness, mass)
    freq = np.sqrt(np.abs(lam)) / (2 * math.pi)
    drop = set(vertex_dofs(model, segments)[1])
    in_drop = np.array([d in drop for d in dofs])
    energy = (vectors**2) * np.diag(mass)[:, None]
    bending = energy[in_drop].sum(axis=0) / energy.sum(axis=0) > 0.5
    return freq[bending], freq


def static_tip_deflection(beam, segments: int, axial: str = "elastic", force: float = 1.0) -> float:
    """Static tip deflection [m] of the clamped cable under a tip force [N] (K^-1 f, gravity off)."""
    model = _clamped_model(beam, segments, axial)
    _, stiffness, dofs = flex_matrices(model, segments)
    tip = dofs.index(model.joint(f"z{segments}").dofadr[0])
    load = np.zeros(len(dofs))
    load[tip] = -force  # the z slide points up: a downward force
    return float(-np.linalg.solve(stiffness, load)[tip])


def stability_limit(scenario: Scenario, settings: dict) -> tuple[float, float, str]:
    """(largest stable step [s], the frequency that sets it [Hz], which one): the flex's springs (bending and axial
    edges), the flex damping (beam damping, :func:`damped_step_limit`) and the cushion are explicit under every
    integrator offered here."""
    beam = scenario.beam
    # a prescribed pulse is a function of time, not a stiffness: then only the flex sets the step
    cushion = 0.0 if scenario.excitation.prescribed else cushion_frequency(scenario)
    bending, every = flex_modes(beam, settings["segments"], settings["axial"])
    frequency, what = max((cushion, "cushion"), (float(every[-1]), "highest flex frequency"))
    factor = STABILITY_LIMIT[settings["integrator"]]
    limit = factor / (2 * math.pi * frequency)
    beta = float(rayleigh_beta(beam))
    if beta:  # the flex damping is explicit too: the top bending mode, overdamped, sets the step (docstring)
        damped = damped_step_limit(2 * math.pi * float(bending[-1]), beta, settings["integrator"])
        if damped < limit:
            return damped, float(bending[-1]), f"highest bending frequency, damped (beta = {beta:.4g} s)"
    return limit, frequency, what


def damped_step_limit(omega: float, beta: float, integrator: str) -> float:
    """Largest stable step [s] of ``q'' + beta omega^2 q' + omega^2 q = 0`` (a bending mode of the cable with its
    flex damping ``C = beta K``), the damping explicit as MuJoCo's passive forces are.  Semi-implicit Euler:
    ``h^2 omega^2 + 2 beta omega^2 h < 4``, i.e. ``h < sqrt(beta^2 + 4 / omega^2) - beta`` (``2 / omega`` without
    damping, ``~ 2 / (beta omega^2)`` when overdamped); RK4: ``|R(h lambda)| <= 1`` on both roots, by bisection."""
    if integrator == "euler":
        return math.sqrt(beta**2 + 4.0 / omega**2) - beta
    roots = np.roots([1.0, beta * omega**2, omega**2]).astype(complex)

    def stable(h):
        z = h * roots
        return bool(np.all(np.abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24) <= 1 + 1e-12))

    grid = np.linspace(0.0, 4.0 / omega, 4001)[1:]  # beyond RK4's reach (2.83 / |lambda|) for every beta
    first = next(i for i, h in enumerate(grid) if not stable(h))
    lo, hi = (grid[first - 1] if first else 0.0), grid[first]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


def step_plan(scenario: Scenario, settings: dict) -> tuple[float, int, int]:
    """(step [s], steps per sample, samples): ``AUTO_STEP_FRACTION`` of the explicit limit for ``"auto"``, shortened
    so whole samples end on the window."""
    return whole_samples(scenario, FlexEngine().time_step(scenario, settings), sample_period(scenario, settings))


def drop_spec(scenario: Scenario, settings: dict) -> mujoco.MjSpec:
    """Spec of the drop: the cable on the sliding main body, step, gravity, the cushion actuator, impact keyframe."""
    spec = flex_spec(scenario.beam, settings["segments"], settings["axial"],
                     main_body_factor(scenario) * scenario.main_body.mass)
    spec.modelname = scenario.name
    spec.option.timestep = step_plan(scenario, settings)[0]
    spec.option.integrator = getattr(mujoco.mjtIntegrator, INTEGRATORS[settings["integrator"]])
    drop = scenario.drop
    spec.option.gravity = [0.0, 0.0, -drop.gravity if drop.gravity_during_impact else 0.0]
    add_cushion(spec, scenario, "actuator")
    # qvel in dof order: the slide (the tree's root) first, then x1, z1, x2, ... (or z1, z2, ... without axial dofs)
    per_vertex = 2 if settings["axial"] == "elastic" else 1
    spec.add_key(name="impact", qvel=[scenario.initial_velocity] + [0.0] * (per_vertex * settings["segments"]))
    return spec


# ---------------------------------------------------------------------------------------------- simulate
def _simulate(scenario: Scenario, settings: dict, model, data=None) -> dict[str, np.ndarray]:
    """Step over the window; sample the slide, the tip and the clamp moment at the same instants (on ``data``,
    reset to the keyframe first, or a new ``mjData``)."""
    segments = settings["segments"]
    data = mujoco.MjData(model) if data is None else data
    mujoco.mj_resetDataKeyframe(model, data, model.key("impact").id)
    _, every, n_samples = step_plan(scenario, settings)
    slide = model.joint("drop")
    slide_qpos, slide_dof = slide.qposadr[0], slide.dofadr[0]
    axial, drop = vertex_dofs(model, segments)
    h = scenario.beam.length / segments
    x_rest = h * np.arange(1, segments + 1)
    ax_qpos = np.array([model.jnt_qposadr[model.dof_jntid[d]] for d in axial], dtype=int)
    z_qpos = np.array([model.jnt_qposadr[model.dof_jntid[d]] for d in drop], dtype=int)
    ax_dofs, z_dofs = np.array(axial, dtype=int), np.array(drop, dtype=int)
    tip_z_qpos, tip_z_dof = z_qpos[-1], z_dofs[-1]
    raw = {key: np.empty(n_samples) for key in ("time", "y1", "y1_acc", "tip", "tip_acc", "moment")}
    with DivergenceWatch(data) as watch:
        for k in range(n_samples):
            mujoco.mj_forward(model, data)  # accelerations and spring forces of *this* state
            raw["time"][k] = data.time
            raw["y1"][k], raw["y1_acc"][k] = data.qpos[slide_qpos], data.qacc_smooth[slide_dof]
            raw["tip"][k], raw["tip_acc"][k] = data.qpos[tip_z_qpos], data.qacc_smooth[tip_z_dof]
            # bending moment at the clamp: the moment about the clamp vertex of the flex's forces on the free
            # vertices (every other hinge and every edge spring is internal to them and cancels)
            # (springs plus flex damping: a Kelvin-Voigt section's moment includes its damper part)
            x = x_rest + (data.qpos[ax_qpos] if len(ax_qpos) else 0.0)
            internal = data.qfrc_spring + data.qfrc_damper
            fx = internal[ax_dofs] if len(ax_dofs) else 0.0
            raw["moment"][k] = np.sum(x * internal[z_dofs] - data.qpos[z_qpos] * fx)
            if k + 1 < n_samples:
                mujoco.mj_step(model, data, nstep=every)
                watch.check("mujoco-flex", raw["time"][k])
    return raw


def _channels(scenario: Scenario, raw: dict) -> dict[str, np.ndarray]:
    beam = scenario.beam
    return {
        "main_disp": raw["y1"],
        "main_acc": raw["y1_acc"],
        "tip_rel_disp": -raw["tip"],  # the vertex slide points up, relative to the main body
        "tip_rel_acc": -raw["tip_acc"],
        # the flex's moment on the free part about the clamp is +M_root for a beam bent down (y2_xx(0) > 0):
        # sigma = -E r y2_xx(0) = -M_root r / I
        "root_stress": -raw["moment"] * fibre_distance(beam) / beam.second_moment,
    }


#: the reason of each tolerance: measured at the defaults over the shipped scenarios (module docstring)
_TARGET = "20-segment flexcomp cable, no tuned stiffness; measured worst at defaults {} ({}), margin x{}"


class FlexEngine(MujocoBase):
    """MuJoCo's 1-D flexcomp cable (discrete elastic rod bending from E and r), tip mass, cushion actuator."""

    name = "mujoco-flex"
    #: measured peak / plan: 1.39-1.47 (tracemalloc; Engine.MEMORY_FACTOR)
    MEMORY_FACTOR = 1.6
    description = "MuJoCo: native 1-D flexcomp cable, bending from E and I (no tuned stiffness), cushion actuator"
    SETTINGS = {
        "segments": Setting(20, "number of flex segments (edges) along the beam", minimum=2),
        "axial": Setting("elastic", "elastic: edge springs EA/h (extensible, large rotation) | none: vertices move "
                                    "only in the drop direction (small rotation)", choices=AXIAL),
        "integrator": Setting("euler", "MuJoCo integrator: " + " | ".join(FLEX_INTEGRATORS), choices=FLEX_INTEGRATORS),
        "dt": Setting("auto", "time step [s], or auto: 0.9 of the explicit stability limit (beam damping included)"),
        "sample_period": Setting("auto", "output sampling [s], rounded to whole steps; auto: 1e-5 s, held in "
                                 "samples per period outside the shipped drops' periods"),
        "callback": Setting("fastest", "cushion callback: fastest (c if it builds, else python) | c | python",
                            choices=("fastest", "c", "python")),
    }
    LADDERS = {
        "quick": [{"segments": n} for n in (6, 10, 14)],
        "full": [{"segments": n} for n in (6, 8, 10, 14, 28, 40)],
    }
    TOLERANCES = {
        "tip_rel_disp": Tolerance(0.003, 0.0, _TARGET.format("0.21 %", "cushion_e_500", "1.4")),
        "tip_rel_acc": Tolerance(0.01, 0.0, _TARGET.format("0.56 %", "large_deflection", "1.8 (it wanders with N: "
                                                           "mode-2 phase); physical_drop's second impact (+9 %) is "
                                                           "not covered")),
        "root_stress": Tolerance(0.005, 0.0, _TARGET.format("0.29 %", "large_deflection", "1.7")),
    }
    CAPABILITIES = Capabilities("large-rotation", modes=True, simulator="mujoco")
    #: ~0.65 s measured per baseline drop at the defaults (56 k steps, ~11 µs each with the sampling)
    BENCH_TARGET_S = 1.0
    COST_HINT_S = 1.0  # scheduling weight of ``all`` (Engine.COST_HINT_S), not a target

    def validate(self, scenario: Scenario, settings: dict) -> None:
        """Refuse a time step at or beyond the explicit stability limit (flex springs and damping, cushion), and
        a run over the step / memory / sample limits (beam damping can shorten the automatic step ~20-fold)."""
        if mujoco is None:
            return
        if settings["dt"] != "auto":
            limit, frequency, what = stability_limit(scenario, settings)
            if settings["dt"] >= limit:
                raise SettingsError(
                    f"mujoco-flex.dt = {settings['dt']:.3g} s is unstable for integrator "
                    f"'{settings['integrator']}' with {settings['segments']} segments: the stability limit is "
                    f"{limit:.3g} s ({what} {frequency:.4g} Hz); lower the step or use fewer segments")
        else:
            self._refuse_a_damped_step_past_the_limit(scenario, settings)
        super().validate(scenario, settings)  # the run plan against the step / memory / sample limits

    def _refuse_a_damped_step_past_the_limit(self, scenario: Scenario, settings: dict) -> None:
        """The automatic step set by the explicit flex damping, past the step limit: a refusal that names the
        cause and the fixes (a larger step would diverge, which the generic limit's advice would suggest)."""
        from ..base import LIMITS

        limit, _, what = stability_limit(scenario, settings)
        steps = scenario.drop.duration / step_plan(scenario, settings)[0]
        if "damped" not in what or steps <= LIMITS["steps"]:
            return
        undamped = stability_limit(scenario.with_overrides({"beam.damping_ratio": 0.0}), settings)[0]
        raise SettingsError(
            f"mujoco-flex: MuJoCo integrates the flex damping explicitly, so the beam damping (damping_ratio "
            f"{scenario.beam.damping_ratio:g}) sets a stable step of {limit:.3g} s, {undamped / limit:.3g} times "
            f"below the undamped {undamped:.3g} s: {steps:.3g} steps over {scenario.drop.duration:g} s, more than "
            f"the limit {LIMITS['steps']:.3g}; raise --max-steps, or use fewer mujoco-flex.segments (the damped "
            f"step grows like segments^-4)")

    def auto_time_step(self, scenario: Scenario, settings: dict) -> float:
        """``AUTO_STEP_FRACTION`` of the explicit stability limit (beam damping included)."""
        return AUTO_STEP_FRACTION * stability_limit(scenario, settings)[0]

    def plan(self, scenario: Scenario, settings: dict):
        """Steps of the (possibly automatic) step, and the samples kept (six raw arrays, five channels)."""
        from ..base import RunPlan

        step, every, samples = step_plan(scenario, settings)
        nv = settings["segments"] * (2 if settings["axial"] == "elastic" else 1) + 1
        return RunPlan(scenario.drop.duration / step, nv, samples, samples * 8 * 11, step, step * every)

    def stable_timestep(self, scenario: Scenario, settings: dict) -> float:
        return stability_limit(scenario, settings)[0]

    def cost(self, scenario: Scenario, settings: dict) -> float:
        step = step_plan(scenario, settings)[0]
        return scenario.drop.duration / step * (settings["segments"] * (2 if settings["axial"] == "elastic" else 1) + 1)

    def _modes(self, scenario: Scenario, settings: dict, count: int) -> np.ndarray:
        return flex_modes(scenario.beam, settings["segments"], settings["axial"])[0][:count]

    def _run(self, scenario: Scenario, settings: dict) -> TimeHistory:
        model = _compile(drop_spec(scenario, settings))
        callback, kind = cushion_callback(scenario, settings["callback"])
        data = mujoco.MjData(model)
        with cushion_installed(callback):
            verify_cushion(self.name, model, data, scenario, kind)  # the compiled callback is the law, or no run
            raw = _simulate(scenario, settings, model, data)
        check_curve_range(scenario, raw["y1"])  # beyond a curve's end the callback went on linearly: fail it now
        return TimeHistory(
            time=raw["time"], channels=_channels(scenario, raw), engine=self.name, scenario=scenario.name,
            settings={"dt_used": model.opt.timestep, "callback_used": kind},
            notes=[f"{settings['segments']} flex segments, axial {settings['axial']}, integrator "
                   f"{settings['integrator']}, h = {model.opt.timestep:.3g} s, {kind} cushion callback"],
        )

    def export_model(self, scenario: Scenario, folder) -> list[Path]:
        """Write ``<folder>/<scenario>.mujoco-flex.xml`` (default settings, MuJoCo's own writer, 6 significant
        digits) for MuJoCo's viewer; it loads alone, the cushion then inactive (no callback)."""
        path = Path(folder) / f"{scenario.name}.mujoco-flex.xml"
        atomic_write_text(path, drop_spec(scenario, self.resolve_settings(scenario)).to_xml())
        return [path]

    def benchmark_extras(self, scenario: Scenario) -> dict[str, float]:
        """Speed figures for ``crossval bench``: µs per step (cushion callback installed), steps and wall per drop."""
        settings = self.resolve_settings(scenario)
        model = _compile(drop_spec(scenario, settings))
        callback, _ = cushion_callback(scenario, settings["callback"])
        with cushion_installed(None):
            best = time_steps(model, {"used": callback}, repeats=5)["used"]
        start = time.perf_counter()
        self.run(scenario)
        return {"us_per_step": best * 1e6, "wall_per_drop_s": time.perf_counter() - start,
                "steps_per_drop": scenario.drop.duration / step_plan(scenario, settings)[0]}
