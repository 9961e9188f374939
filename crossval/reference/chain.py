"""The discrete rigid-link chain of the MuJoCo engine, solved exactly: its own equations of motion, large rotations.

A chain simulator's error against ``fem-nl`` mixes two things: the chain is not the beam (N rigid links) and the
simulator steps it in time.  This module is the same discrete model as ``crossval/engines/mujoco/chain.py`` builds,
written out as equations and integrated to a tolerance, so the two errors split: chain vs ``fem-nl`` is the
discretisation, simulator vs chain the integration.  It knows no simulator (reference layer).

Model.  Coordinates ``q = [y1, theta_1 .. theta_N]``: the main body's downward displacement and the relative hinge
angles (hinge ``j`` at ``x_j = j h``, ``h = L / N``, hinge 0 the clamp; positive turns the beam down, toward +y1).
Link ``i`` has the absolute angle ``phi_i = sum_{j <= i} theta_j`` (``phi = S theta``, S the lower triangle of
ones), mass ``m = rho A h`` at its midpoint and the inertia ``J = m h^2 / 12 (+ m I / A with rotary_inertia)`` about
it (the in-plane component of ``crossval.engines.mujoco.chain.link_inertia``); the tip mass is a point at the end.
Every mass point ``p`` sits at ``r_p = sum_k a_pk e_k`` from the clamp, ``e_k = (cos phi_k, sin phi_k)`` (x along
the beam, w down), with lever arms ``a_pk = h`` (k < i), ``h / 2`` (k = i), 0 beyond, and ``h`` for every k at the
tip.  With ``G = A^T diag(m_p) A``, ``B = A^T m_p`` and ``M_tot`` the whole mass (the main body's times its
factor, see below), the kinetic energy is

    T = 1/2 M_tot y1_t^2 + y1_t sum_k B_k cos(phi_k) phi_k_t + 1/2 sum_kl G_kl cos(phi_k - phi_l) phi_k_t phi_l_t
        + 1/2 J sum_k phi_k_t^2

and Lagrange's equations in ``(y1, phi)`` are (the ``phi_k_t phi_l_t`` terms of d/dt dT/dphi_t and dT/dphi cancel)

    M_tot y1_tt + sum_k B_k cos(phi_k) phi_k_tt                   = Q_y   + sum_k B_k sin(phi_k) phi_k_t^2
    B_k cos(phi_k) y1_tt + sum_l (G_kl cos(phi_k - phi_l) + J delta_kl) phi_l_tt
                                                                  = Q_k - sum_l G_kl sin(phi_k - phi_l) phi_l_t^2

with ``Q_y = g M_tot - F``, ``Q_phi = g B cos(phi) + D^T (-K theta - beta K theta_t)`` (``theta = D phi``, D the
first difference: virtual work), F the cushion force on the main body (times the factor) or a prescribed pulse's
push.  The main-body row is eliminated first (a Schur complement, ``M_phi - b b^T / M_tot`` with ``b = B cos phi``):
under one-way coupling ``M_tot`` is 1e4 times the main body, and eliminating it keeps the light links' precision.

Stiffness.  ``K = diag(hinge springs) + sum_n k_n c_n c_n^T``, the rules of the MuJoCo engine (naive, half-root,
f1-matched, f1f2-matched: :func:`calibrate`, from this chain's mass matrix at the undeformed pose, main body
fixed, ``S^T (G + J I) S``; its twin from ``mj_fullM`` is ``crossval.engines.mujoco.chain.calibrate``).  Damping
``beta K`` (each hinge's and tendon's damping ``beta`` times its stiffness, ``beta`` = :func:`rayleigh_beta`).

Channels as the MuJoCo engine samples them: ``tip_rel_disp = w(L) = h sum sin(phi)``, ``tip_rel_acc`` its second
derivative through the kinematics, ``root_stress`` = the clamp hinge's spring and damper torque
``-(K theta + beta K theta_t)_0`` times ``r / I``, accelerations from the equations of motion at the samples.

Integration: :func:`solve_chain`, scipy's ``solve_ivp`` (see ``crossval/engines/chain_exact.py`` for the measured
choice of method and tolerance); the prescribed pulse's end, where its force has a kink, splits the window.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dposv as _posv

from .common import machine_independent_eigh, rayleigh_beta
from .modes import analytic_frequencies

STIFFNESS_RULES = ("naive", "half-root", "f1-matched", "f1f2-matched")


# ---------------------------------------------------------------------------------------------- the chain
@dataclass(frozen=True)
class Calibration:
    """Spring constants of the chain: hinge springs plus optional rank-one modal corrections (fixed tendons)."""

    rule: str
    hinge_stiffness: tuple  #: [N m/rad], clamp hinge first
    scale: float = 1.0  #: factor on the half-root springs
    tendon_coef: tuple = ()  #: per correction: coefficients on the hinges (dimensionless, max |coef| = 1)
    tendon_stiffness: tuple = ()  #: per correction [N m/rad]


def half_root_stiffness(beam, links: int) -> np.ndarray:
    """Hinge springs ``EI / tributary length``: ``2 EI / h`` at the clamp, ``EI / h`` elsewhere."""
    k = np.full(links, beam.bending_stiffness / (beam.length / links))
    k[0] *= 2.0
    return k


def rule_calibration(beam, links: int, rule: str, mass: np.ndarray, stiffness: np.ndarray) -> Calibration:
    """The springs of ``rule`` from the clamped chain's mass matrix and its half-root stiffness matrix (both over
    the hinge angles at the undeformed pose): the one statement of the four rules, whichever code measured M."""
    base = half_root_stiffness(beam, links)
    if rule == "naive":
        return Calibration(rule, tuple(base / np.r_[2.0, np.ones(links - 1)]))
    if rule == "half-root":
        return Calibration("half-root", tuple(base))
    if rule not in STIFFNESS_RULES:
        raise ValueError(f"unknown stiffness rule {rule!r}; known: {', '.join(STIFFNESS_RULES)}")
    target = 2 * math.pi * analytic_frequencies(beam, 2)
    # the same bits on every machine (LAPACK's eigh moves with the BLAS kernel: reference.common)
    lam, modes = machine_independent_eigh(stiffness, mass)
    scale = float(target[0] ** 2 / lam[0])
    if rule == "f1-matched":
        return Calibration(rule, tuple(base * scale), scale)
    # rank-one correction of mode 2 (M-orthonormal phi): K' phi_2 = (lam_2 + d) M phi_2, other modes unchanged
    rows, phi = np.asarray(mass, dtype=float).tolist(), modes[:, 1].tolist()
    direction = np.array([math.fsum(m * f for m, f in zip(row, phi)) for row in rows])  # M phi_2, BLAS-free
    direction /= np.max(np.abs(direction))  # keep the sign of the largest entry positive: a stable model
    direction *= np.sign(direction[np.argmax(np.abs(direction))])
    correction = (target[1] ** 2 - scale * lam[1]) / math.fsum(d * f for d, f in zip(direction.tolist(), phi)) ** 2
    return Calibration(rule, tuple(base * scale), scale, (tuple(direction),), (float(correction),))


def link_properties(beam, links: int, rotary_inertia: bool) -> tuple[float, float]:
    """Mass [kg] of one link and its inertia [kg m^2] about its centre and the hinge axis (the in-plane one)."""
    h = beam.length / links
    mass = beam.mass_per_length * h
    return mass, mass * h * h / 12.0 + (mass * beam.gyration_squared if rotary_inertia else 0.0)


def lever_arms(beam, links: int) -> tuple[np.ndarray, np.ndarray]:
    """(A, m_p): the lever arms ``a_pk`` of the mass points (link centres, then the tip) on the link directions
    ``e_k``, and the points' masses."""
    h = beam.length / links
    arms = np.tril(np.full((links + 1, links), h), -1)
    arms[np.arange(links), np.arange(links)] = h / 2
    masses = np.r_[np.full(links, beam.mass_per_length * h), beam.tip_mass]
    return arms, masses


def stiffness_matrix(calibration: Calibration) -> np.ndarray:
    """K over the hinge angles: the hinge springs plus each tendon's rank-one ``k c c^T``."""
    k = np.diag(np.asarray(calibration.hinge_stiffness, dtype=float))
    for coef, stiffness in zip(calibration.tendon_coef, calibration.tendon_stiffness):
        c = np.asarray(coef, dtype=float)
        k += stiffness * np.outer(c, c)
    return k


def clamped_mass(beam, links: int, rotary_inertia: bool) -> np.ndarray:
    """Mass matrix over the hinge angles at the undeformed pose, main body fixed: ``S^T (G + J I) S`` with
    ``G = A^T diag(m) A`` and ``S`` the lower-triangular ones (absolute link angles from the relative ones),
    summed in plain Python floats (``math.fsum``) so it has the same bits on every machine (the calibration's
    eigenproblem starts from it: :func:`rule_calibration`)."""
    arms, masses = lever_arms(beam, links)
    inertia = link_properties(beam, links, rotary_inertia)[1]
    arms, masses = arms.tolist(), masses.tolist()
    g = [[math.fsum(m * row[k] * row[l] for m, row in zip(masses, arms)) + (inertia if k == l else 0.0)
          for l in range(links)] for k in range(links)]
    # (S^T G S)_ij = sum over k >= i, l >= j of G_kl
    return np.array([[math.fsum(g[k][l] for k in range(i, links) for l in range(j, links)) for j in range(links)]
                     for i in range(links)])


@functools.lru_cache(maxsize=64)
def calibrate(beam, links: int, rule: str, rotary_inertia: bool) -> Calibration:
    """Hinge springs (and tendon corrections) of a stiffness rule, from the chain's analytic mass matrix."""
    return rule_calibration(beam, links, rule, clamped_mass(beam, links, rotary_inertia),
                            np.diag(half_root_stiffness(beam, links)))


def chain_matrices(beam, links: int, rotary_inertia: bool, calibration: Calibration) -> tuple[np.ndarray, np.ndarray]:
    """Mass and stiffness matrices over the hinge angles at the undeformed pose, main body fixed."""
    return clamped_mass(beam, links, rotary_inertia), stiffness_matrix(calibration)


def chain_frequencies(beam, links: int, rotary_inertia: bool, calibration: Calibration) -> np.ndarray:
    """All natural frequencies [Hz] of the clamped chain, ascending."""
    mass, stiffness = chain_matrices(beam, links, rotary_inertia, calibration)
    # machine-independent: the highest one sets automatic steps (drake-discrete) and chain-exact's first step
    return np.sqrt(np.abs(machine_independent_eigh(stiffness, mass)[0])) / (2 * math.pi)


def highest_frequency(beam, links: int, rotary_inertia: bool, calibration: Calibration) -> float:
    """The clamped chain's highest natural frequency [Hz]."""
    return float(chain_frequencies(beam, links, rotary_inertia, calibration)[-1])


# ---------------------------------------------------------------------------------------------- the drop
@dataclass(frozen=True)
class ChainDrop:
    """Constants of the drop's equations of motion (module docstring), and the main body's force law."""

    links: int
    link_length: float  #: h [m]
    lever: np.ndarray  #: G = A^T diag(m_p) A [kg m^2]
    lever_inertia: np.ndarray  #: G + J I [kg m^2]
    first_moment: np.ndarray  #: B = A^T m_p [kg m]
    link_inertia: float  #: J about a link's centre [kg m^2]
    total_mass: float  #: M_tot: the (scaled) main body, the links and the tip mass [kg]
    stiffness: np.ndarray  #: K over the hinge angles [N m/rad]
    damping: np.ndarray  #: beta K [N m s/rad]
    spring_torque: np.ndarray  #: D^T K: the springs' generalised forces on the absolute angles, per unit theta
    damper_torque: np.ndarray  #: D^T beta K
    gravity: float  #: [m/s^2], 0 without gravity during the impact
    damped: bool  #: beta > 0
    #: ``force(t, y1, y1_t)``: the upward force on the main body [N] (the scaled cushion, or a pulse's push)
    force: object = None


def drop_model(scenario, links: int, calibration: Calibration, rotary_inertia: bool, main_body_mass: float,
               force) -> ChainDrop:
    """The chain of ``calibration`` on a main body of ``main_body_mass`` (the scenario's, times its one-way factor),
    pushed up by ``force(t, y1, y1_t)``; gravity if the scenario applies it during the impact, beam damping
    ``beta K``."""
    beam = scenario.beam
    arms, masses = lever_arms(beam, links)
    stiffness = stiffness_matrix(calibration)
    damping = rayleigh_beta(beam) * stiffness
    lever = arms.T @ (masses[:, None] * arms)
    inertia = link_properties(beam, links, rotary_inertia)[1]
    difference = np.eye(links) - np.eye(links, k=-1)  # theta = D phi
    drop = scenario.drop
    return ChainDrop(links, beam.length / links, lever, lever + inertia * np.eye(links), arms.T @ masses, inertia,
                     main_body_mass + float(masses.sum()), stiffness, damping, difference.T @ stiffness,
                     difference.T @ damping, drop.gravity if drop.gravity_during_impact else 0.0,
                     bool(np.any(damping)), force)


def accelerations(model: ChainDrop, t, y1, y1_t, theta, theta_t) -> tuple:
    """``(y1_tt, theta_tt)`` of the equations of motion; ``theta`` and ``theta_t`` may carry leading batch axes
    (then ``t``, ``y1``, ``y1_t`` are arrays of the batch's shape).

    Gravity is uniform: in the main body's frame it cancels on the chain exactly (``g b`` in the angles' rows
    against ``b g M_tot / M_tot`` of the elimination), so it is left out there and added to ``y1_tt`` alone.
    """
    phi = np.add.accumulate(theta, axis=-1)
    rate2 = np.add.accumulate(theta_t, axis=-1) ** 2
    diff = phi[..., :, None] - phi[..., None, :]
    mass = model.lever_inertia * np.cos(diff)  # G cos(phi_k - phi_l) + J I: cos(0) = 1 on the diagonal
    b = model.first_moment * np.cos(phi)
    total = model.total_mass
    # the main body's row without gravity, and the angles' rows: springs and dampers (D^T Q_theta), velocity terms
    rhs_y = ((model.first_moment * np.sin(phi))[..., None, :] @ rate2[..., None])[..., 0, 0] - model.force(t, y1, y1_t)
    rhs_phi = ((model.lever * np.sin(diff)) @ rate2[..., None])[..., 0] + theta @ model.spring_torque.T
    if model.damped:
        rhs_phi += theta_t @ model.damper_torque.T
    rhs_phi = -rhs_phi
    # the main body's row eliminated first: M_tot is 1e4 times the main body under one-way coupling
    schur = mass - b[..., :, None] * (b[..., None, :] / total)
    reduced = rhs_phi - b * (np.asarray(rhs_y)[..., None] / total)
    info = 1
    if np.ndim(theta) == 1:  # the integrator's hot path: Cholesky, without numpy's dispatch
        _, phi_tt, info = _posv(schur, reduced)
    if info != 0:  # a batch (or a wild trial state of a rejected step, far from the undeformed pose)
        phi_tt = np.linalg.solve(schur, reduced[..., None])[..., 0]
    y1_tt = model.gravity + (rhs_y - (b[..., None, :] @ phi_tt[..., None])[..., 0, 0]) / total
    theta_tt = phi_tt.copy()
    theta_tt[..., 1:] -= phi_tt[..., :-1]
    return y1_tt, theta_tt


def state_derivative(model: ChainDrop):
    """``f(t, z)`` of ``z = [y1, theta, y1_t, theta_t]`` for ``solve_ivp``."""
    n = model.links

    def rhs(t: float, z: np.ndarray) -> np.ndarray:
        y1_tt, theta_tt = accelerations(model, t, z[0], z[n + 1], z[1:n + 1], z[n + 2:])
        out = np.empty_like(z)
        out[:n + 1] = z[n + 1:]
        out[n + 1] = y1_tt
        out[n + 2:] = theta_tt
        return out

    return rhs


def raw_samples(model: ChainDrop, time: np.ndarray, states: np.ndarray) -> dict[str, np.ndarray]:
    """The samples the MuJoCo engine takes (its ``_simulate``'s keys, and ``y1_rate``) from states ``z`` at ``time``
    (rows)."""
    n = model.links
    y1, theta, y1_t, theta_t = states[:, 0], states[:, 1:n + 1], states[:, n + 1], states[:, n + 2:]
    y1_tt, theta_tt = accelerations(model, time, y1, y1_t, theta, theta_t)
    clamp = -(theta @ model.stiffness[0] + theta_t @ model.damping[0])
    return {"time": time, "y1": y1, "y1_rate": y1_t, "y1_acc": y1_tt, "angle": theta, "rate": theta_t, "accel": theta_tt,
            "tip": -model.link_length * np.sum(np.sin(np.cumsum(theta, axis=1)), axis=1), "clamp_torque": clamp}


def chain_channels(beam, raw: dict) -> dict[str, np.ndarray]:
    """The five channels of a hinge chain's samples (``raw``: times, y1 and its acceleration, the relative hinge
    angles, rates and accelerations, clamp first, the tip's height over the main body, the clamp hinge's torque)."""
    h = beam.length / raw["angle"].shape[1]
    angle = np.cumsum(raw["angle"], axis=1)  # absolute link angles, positive turning down
    rate = np.cumsum(raw["rate"], axis=1)
    accel = np.cumsum(raw["accel"], axis=1)
    # w(L) = sum h sin(theta): differentiate twice through the kinematics
    tip_rel_acc = h * np.sum(np.cos(angle) * accel - np.sin(angle) * rate**2, axis=1)
    return {
        "main_disp": raw["y1"],
        "main_acc": raw["y1_acc"],
        "tip_rel_disp": -raw["tip"],
        "tip_rel_acc": tip_rel_acc,
        # spring torque on the clamp hinge = -M_root (M_root > 0 bends down, y2_xx(0) > 0):
        # sigma = -E r y2_xx(0) = -M_root r / I
        "root_stress": raw["clamp_torque"] * beam.fibre_distance / beam.second_moment,
    }


# ---------------------------------------------------------------------------------------------- the solution
def state_scale(scenario, model: ChainDrop) -> np.ndarray:
    """Each state component's expected size (``atol = rtol`` times it): the main body's travel ``v0 / omega_m`` and
    speed ``v0``; the angles of the beam bent quasi-statically by the main body's peak deceleration ``a = v0
    omega_m``, ``a / (omega_1^2 L)``, and their rates ``a / (omega_1 L)``."""
    from .modes import main_body_frequencies

    v0 = abs(scenario.initial_velocity) or 1.0
    omega_main = 2 * math.pi * main_body_frequencies(scenario)["exact_hz"]
    omega_1 = 2 * math.pi * analytic_frequencies(scenario.beam, 1)[0]
    peak, length, n = v0 * omega_main, scenario.beam.length, model.links
    return np.concatenate([[v0 / omega_main], np.full(n, peak / (omega_1**2 * length)), [v0],
                           np.full(n, peak / (omega_1 * length))])


#: the integrators of ``scipy.integrate`` a run may use (``solve_ivp``'s ``method``)
METHODS = ("DOP853", "RK45", "Radau", "BDF", "LSODA")


def solve_chain(scenario, links: int, calibration: Calibration, rotary_inertia: bool, main_body_mass: float,
                force, method: str = "DOP853", rtol: float = 1e-10, sample_period: float = 1e-5,
                max_step: float = math.inf) -> dict:
    """Integrate the drop over the window and sample it every ``sample_period`` (rounded to whole samples over the
    window): :func:`raw_samples`'s keys plus ``steps`` (accepted), ``nfev``, ``njev``, ``nlu``.

    The main body weighs ``main_body_mass`` and ``force(t, y1, y1_t)`` pushes it up (the cushion, or a prescribed
    pulse's push: ``crossval.engines.base.slide_force`` with its sign turned).  ``method`` is one of ``scipy.integrate``'s (:data:`METHODS`), stepped as ``solve_ivp`` steps it
    (``atol = rtol`` times :func:`state_scale`), each step's dense output evaluated at the samples it spans (the
    step's own interpolant, nothing kept).  A pulse's end (a kink of its force) splits the window in two
    integrations, so no step straddles it.
    """
    from scipy import integrate

    from ..errors import EngineFailure

    n = links
    model = drop_model(scenario, links, calibration, rotary_inertia, main_body_mass, force)
    duration = scenario.drop.duration
    count = max(1, int(round(duration / sample_period)))
    time = np.linspace(0.0, duration, count + 1)
    breaks = [0.0, duration]
    excitation = scenario.excitation
    if excitation.prescribed and excitation.duration < duration:
        breaks.insert(1, excitation.duration)
    state = np.zeros(2 * n + 2)
    state[n + 1] = scenario.initial_velocity  # everything moving down at v0, the chain straight and at rest on it
    atol = rtol * state_scale(scenario, model)
    rhs = state_derivative(model)
    # the drop starts with no acceleration: the integrators' own guess would be the whole window; a tenth of a
    # radian of the highest chain mode instead
    first_step = 0.1 / (2 * math.pi * highest_frequency(scenario.beam, links, rotary_inertia, calibration))
    states = np.empty((time.size, state.size))
    states[0] = state
    stats = {"steps": 0, "nfev": 0, "njev": 0, "nlu": 0}
    done = 1  # samples filled
    for start, end in zip(breaks[:-1], breaks[1:]):
        solver = getattr(integrate, method)(rhs, start, state, end, rtol=rtol, atol=atol, max_step=max_step,
                                            first_step=min(first_step, end - start, max_step))
        while solver.status == "running":
            message = solver.step()
            if solver.status == "failed":
                raise EngineFailure(f"chain: {method} failed at t = {solver.t:.6g} s: {message}")
            stats["steps"] += 1
            upto = done + int(np.searchsorted(time[done:], solver.t, side="right"))
            if upto > done:
                states[done:upto] = solver.dense_output()(time[done:upto]).T
                done = upto
        state = solver.y
        for key in ("nfev", "njev", "nlu"):
            stats[key] += int(getattr(solver, key))
    if done < time.size:  # the window's last sample, at the end to round-off
        states[done:] = state
    return {**raw_samples(model, time, states), **stats}
