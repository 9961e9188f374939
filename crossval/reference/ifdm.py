"""Implicit finite-difference reference solver (IFDM) of the drop test (Hao & Chen 2015, sections 2.1.2 and 2.2).

The critical component is solved in relative coordinates ``w = y2 - y1`` (paper eq. 33):

    w_tt + a w_xxxx = -y1_tt,        a = EI / (rho A)        (eq. 24 with eq. 29 corrected)

on the grid ``x_i = i h``, ``h = L / N``, ``i = 0..N``, with central differences in space and the second
difference in time, the spatial operator taken at step k+1 (eq. 27, fully implicit):

    (w_i^{k+1} - 2 w_i^k + w_i^{k-1}) / tau^2 + a (d4 w^{k+1})_i / h^4 = -y1_tt^{k+1}.

The scheme is first-order in ``tau`` and damps vibration numerically (a mode of frequency omega loses a
factor ``1 / sqrt(1 + omega^2 tau^2)`` in amplitude per step): that is the paper's scheme, kept as such.

Ghost nodes (eq. 30 is garbled in the paper; derived here from the boundary conditions, eq. 26 corrected):

* root, ``w_0 = 0`` and zero slope ``(w_1 - w_{-1}) / 2h = 0``  ->  ``w_{-1} = w_1``;
* tip, zero moment ``(w_{N+1} - 2 w_N + w_{N-1}) / h^2 = 0``  ->  ``w_{N+1} = 2 w_N - w_{N-1}``;
* tip shear, ``EI w_xxx(L) = m2 (w_tt(L) + y1_tt)`` (the beam's shear ``Q = -EI y2_xxx`` is the force of the
  tip mass on the beam, so the beam pushes the tip mass with ``+EI y2_xxx``), central third difference
  ``(w_{N+2} - 2 w_{N+1} + 2 w_{N-1} - w_{N-2}) / 2h^3`` -> ``w_{N+2}`` in terms of the tip acceleration.

Substituting both tip ghosts into the PDE at node N and multiplying by ``rho A h / 2`` gives the tip row

    (rho A h / 2 + m2) (w_tt,N + y1_tt) + EI / h^3 (w_{N-2} - 2 w_{N-1} + w_N) = 0,

i.e. the tip mass plus half a cell, with the stiffness row ``[1, -2, 1]``.  Scaling the other rows by
``rho A h`` gives ``M (w_tt + y1_tt 1) + K w = 0`` with a diagonal ``M`` and a symmetric positive definite
pentadiagonal ``K`` (root row ``[7, -4, 1]``, row N-1 ``[1, -4, 5, -2]``, times ``EI / h^3``): one banded
Cholesky factor of ``M / tau^2 + K`` serves every step.

Main body (section 2.2), integrated by Runge-Kutta: one-way ``m1 y1_tt + F(y1) = 0`` (eq. 36); two-way
``m1 y1_tt + F(y1) + EI y2_xxx(0) = 0`` (eq. 35).  The root shear is taken from the discrete momentum balance
of beam and tip, ``EI y2_xxx(0) = (rho A L + m2) y1_tt + sum_i M_ii w_tt,i`` (the mass of the root half cell
moves with ``y1``), instead of a third difference at the root (eqs. 37-39): the sum is exactly the reaction of
the discrete beam, whereas a one-sided third difference of the nodal values converges slowly and is noisy.
Eq. 35 becomes ``(m1 + rho A L + m2) y1_tt + F(y1) + P = 0`` with ``P = sum_i M_ii w_tt,i``; RK4 advances
``y1`` over a step with ``P`` extrapolated linearly from the two last steps, then ``y1_tt^{k+1}`` and
``w^{k+1}`` are found together (both are linear in ``y1_tt^{k+1}`` once ``y1^{k+1}`` is known).
With ``drop.gravity_during_impact`` the beam feels ``y1_tt - g`` and the main-body equation gains ``m_total g``.

Accuracy (baseline, vs fem): space O(h^2), time O(tau).  The tip acceleration is vibration-dominated and
carries most of the damping error (-3.1 % at N = 20, tau = 1e-5 s; -0.24 % at N = 40, tau = 5e-7 s); tip
displacement and root stress are within 0.2 % already at N = 20, tau = 1e-5 s.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import cholesky_banded
from scipy.linalg.lapack import dpbtrs

from ..scenario import Beam, Scenario

MAIN_BODY_METHODS = ("rk4", "rk2")

#: grid and step when called without them (the engine's defaults live in crossval/engines/ifdm.py);
#: coarse, as the paper would have run it (baseline vs fem: tip_rel_acc -3.1 %, others < 0.1 %)
DEFAULT_SEGMENTS = 20
DEFAULT_DT = 1.0e-5
#: finest tested setting, ~1 s: within 0.25 % of fem on the three compared peaks at the baseline
FINE_SEGMENTS = 40
FINE_DT = 5.0e-7


def assemble_fd_beam(beam: Beam, n_segments: int) -> tuple[np.ndarray, np.ndarray]:
    """Lumped mass diagonal and stiffness matrix of the finite-difference cantilever, unknowns ``w_1..w_N``.

    Returns ``(mass, stiffness)``: ``mass`` of shape (N,) [kg], ``stiffness`` of shape (N, N) [N/m], such that
    ``diag(mass) (w_tt + y1_tt) + stiffness @ w = 0`` is the semi-discrete form of the scheme.
    """
    n = int(n_segments)
    if n < 2:
        raise ValueError(f"n_segments must be >= 2, got {n_segments!r}")
    h = beam.length / n
    # rows of d4 on the extended nodes -1..N+1 (column j + 1 holds node j); row N is the folded tip row
    ext = np.zeros((n, n + 3))
    for i in range(1, n):
        for j, c in zip(range(i - 2, i + 3), (1.0, -4.0, 6.0, -4.0, 1.0)):
            if j <= n + 1:
                ext[i - 1, j + 1] += c
    for j, c in zip((n - 2, n - 1, n), (1.0, -2.0, 1.0)):  # tip row, already scaled by h / 2 (module docstring)
        ext[n - 1, j + 1] += c
    # fold the ghosts: w_{-1} = w_1, w_0 = 0, w_{N+1} = 2 w_N - w_{N-1}
    ext[:, 2] += ext[:, 0]
    ext[:, n] -= ext[:, n + 2]
    ext[:, n + 1] += 2.0 * ext[:, n + 2]
    stiffness = beam.bending_stiffness / h**3 * ext[:, 2:n + 2]
    mass = np.full(n, beam.mass_per_length * h)
    mass[-1] = 0.5 * beam.mass_per_length * h + beam.tip_mass
    return mass, stiffness


def modal_frequencies(beam: Beam, n_segments: int, count: int = 5) -> np.ndarray:
    """Natural frequencies [Hz] of the clamped discrete cantilever with tip mass (``K phi = omega^2 M phi``)."""
    mass, stiffness = assemble_fd_beam(beam, n_segments)
    scale = 1.0 / np.sqrt(mass)
    omega2 = np.linalg.eigvalsh(scale[:, None] * stiffness * scale[None, :])
    return np.sqrt(omega2[:count]) / (2.0 * np.pi)


def _lower_banded(matrix: np.ndarray, bandwidth: int) -> np.ndarray:
    """Lower banded storage (LAPACK ``*pbtrf`` layout) of a symmetric matrix."""
    n = matrix.shape[0]
    band = np.zeros((bandwidth + 1, n))
    for d in range(bandwidth + 1):
        band[d, :n - d] = np.diagonal(matrix, -d)
    return band


def _rk4_step(y, v, dt, accel, a_start, p0, dp):
    """One classical Runge-Kutta step of ``y'' = accel(y, y', p)`` with ``p`` linear over the step."""
    y2, v2 = y + 0.5 * dt * v, v + 0.5 * dt * a_start
    a2 = accel(y2, v2, p0 + 0.5 * dp)
    y3, v3 = y + 0.5 * dt * v2, v + 0.5 * dt * a2
    a3 = accel(y3, v3, p0 + 0.5 * dp)
    y4, v4 = y + dt * v3, v + dt * a3
    a4 = accel(y4, v4, p0 + dp)
    return (y + dt / 6.0 * (v + 2.0 * v2 + 2.0 * v3 + v4),
            v + dt / 6.0 * (a_start + 2.0 * a2 + 2.0 * a3 + a4))


def _rk2_step(y, v, dt, accel, a_start, p0, dp):
    """One Heun (second-order Runge-Kutta) step of ``y'' = accel(y, y', p)``."""
    y2, v2 = y + dt * v, v + dt * a_start
    a2 = accel(y2, v2, p0 + dp)
    return y + 0.5 * dt * (v + v2), v + 0.5 * dt * (a_start + a2)


def solve_ifdm(scenario: Scenario, n_segments: int = DEFAULT_SEGMENTS, dt: float = DEFAULT_DT,
               main_body_method: str = "rk4", profile_every: int = 0) -> dict[str, np.ndarray]:
    """Run the drop with the paper's implicit finite-difference scheme and a Runge-Kutta main body.

    Parameters
    ----------
    scenario : Scenario
        The drop; ``scenario.coupling`` selects eq. 35 ("two-way") or eq. 36 ("one-way").
    n_segments : int
        Number of grid intervals N along the beam (N + 1 nodes).
    dt : float
        Requested time step tau [s]; rounded so that a whole number of steps fills ``drop.duration``.
    main_body_method : {"rk4", "rk2"}
        Runge-Kutta method of the main body.
    profile_every : int
        Keep the along-beam profiles every this many steps (0: about 200 samples over the window).

    Returns
    -------
    dict
        ``time`` [s]; channels ``main_disp``, ``main_acc``, ``tip_rel_disp``, ``tip_rel_acc``, ``root_stress``
        (SI, downward positive); ``x`` (nodes, [m]); ``profile_time`` and ``profile_rel_disp``,
        ``profile_rel_acc``, ``profile_stress`` of shape (len(profile_time), N + 1).
    """
    if main_body_method not in MAIN_BODY_METHODS:
        raise ValueError(f"main_body_method must be one of {', '.join(MAIN_BODY_METHODS)}, got {main_body_method!r}")
    if not dt > 0:
        raise ValueError(f"dt must be > 0, got {dt!r}")
    rk_step = _rk4_step if main_body_method == "rk4" else _rk2_step
    beam, drop = scenario.beam, scenario.drop
    n_steps = max(1, int(round(drop.duration / dt)))
    tau = drop.duration / n_steps
    if profile_every <= 0:
        profile_every = max(1, n_steps // 200)  # ~200 frames: enough for Fig. 4's colour maps, small in memory

    mass, stiffness = assemble_fd_beam(beam, n_segments)
    h = beam.length / n_segments
    mass_tau2 = mass / tau**2
    # stiffness-proportional beam damping beta K w_t (the beta EI w_xxxx,t term), backward difference at k+1
    from .common import rayleigh_beta

    damping_tau = rayleigh_beta(beam) / tau
    factor = np.asfortranarray(cholesky_banded(
        _lower_banded((1.0 + damping_tau) * stiffness + np.diag(mass_tau2), 2), lower=True))
    # w^{k+1} = w_free + (y1_tt^{k+1} - g) unit_response: the response to the base acceleration is solved once
    unit_response = -dpbtrs(factor, mass, lower=1)[0]
    two_way = not scenario.one_way
    # eq. 35 with the root shear from the momentum balance; eq. 36 has the main body alone
    m_total = scenario.main_body.mass + (beam.beam_mass + beam.tip_mass if two_way else 0.0)
    # dP / dy1_tt^{k+1} (negative: the beam's relative acceleration opposes the base's)
    inertia_gain = float(mass_tau2 @ unit_response) if two_way else 0.0
    m_coupled = m_total + inertia_gain
    gravity = drop.gravity if drop.gravity_during_impact else 0.0
    force = scenario.cushion.force

    def accel(y, v, p):
        return gravity - (force(y, v) + p) / m_total

    time = np.linspace(0.0, drop.duration, n_steps + 1)
    main_disp, main_acc = np.empty(n_steps + 1), np.empty(n_steps + 1)
    tip_disp, tip_acc, root_disp = np.empty(n_steps + 1), np.empty(n_steps + 1), np.empty(n_steps + 1)
    kept = np.arange(0, n_steps + 1, profile_every)
    prof_disp, prof_acc = np.zeros((kept.size, n_segments + 1)), np.zeros((kept.size, n_segments + 1))

    excitation = scenario.excitation
    if excitation.prescribed:  # base excitation: the main body's motion is the pulse itself, no Runge-Kutta
        main_disp[:], main_acc[:] = excitation.displacement(time), excitation.acceleration(time)
        main_vel = excitation.velocity(time)
    y, v = 0.0, scenario.initial_velocity
    a = main_acc[0] if excitation.prescribed else accel(y, v, 0.0)  # g - c v0 / m: the cushion is undeformed at contact and the beam too, so w_tt(0) = 0
    w = np.zeros(n_segments)
    w_prev = np.zeros(n_segments)  # w_t(0) = 0 and w_tt(0) = 0: w^{-1} = w^0 to O(tau^3)
    p = p_prev = 0.0
    main_disp[0], main_acc[0], tip_disp[0], tip_acc[0], root_disp[0] = y, a, 0.0, 0.0, 0.0
    row = 1
    for k in range(1, n_steps + 1):
        if excitation.prescribed:
            y, v = main_disp[k], main_vel[k]
        else:
            y, v = rk_step(y, v, tau, accel, a, p, p - p_prev)
        inertia_free = 2.0 * w - w_prev  # w^{k+1} if the step carried no force
        rhs = mass_tau2 * inertia_free + (damping_tau * (stiffness @ w) if damping_tau else 0.0)
        w_free = dpbtrs(factor, rhs, lower=1)[0]
        p_prev = p
        if two_way:
            # (m1 + rho A L + m2) y1_tt + F + P = m_total g, P linear in y1_tt^{k+1}
            p_free = float(mass_tau2 @ (w_free - inertia_free))
            a = gravity - (force(y, v) + p_free) / m_coupled
            p = p_free + (a - gravity) * inertia_gain
        else:
            a = main_acc[k] if excitation.prescribed else accel(y, v, 0.0)
        w_prev, w = w, w_free + (a - gravity) * unit_response
        main_disp[k], main_acc[k], root_disp[k] = y, a, w[0]
        # w_tt^{k+1} straight from the scheme's time difference, not from two absolute accelerations
        tip_disp[k], tip_acc[k] = w[-1], (w[-1] - inertia_free[-1]) / tau**2
        if row < kept.size and kept[row] == k:
            prof_disp[row, 1:], prof_acc[row, 1:] = w, (w - inertia_free) / tau**2
            row += 1

    stress_per_curvature = -beam.youngs_modulus * beam.fibre_distance
    # curvature at the root with the ghost w_{-1} = w_1; at the tip the ghost makes it zero
    curvature = np.zeros_like(prof_disp)
    curvature[:, 0] = 2.0 * prof_disp[:, 1] / h**2
    curvature[:, 1:-1] = (prof_disp[:, 2:] - 2.0 * prof_disp[:, 1:-1] + prof_disp[:, :-2]) / h**2
    return {
        "time": time,
        "main_disp": main_disp,
        "main_acc": main_acc,
        "tip_rel_disp": tip_disp,
        "tip_rel_acc": tip_acc,
        # Kelvin-Voigt section: sigma = -E r (kappa + beta kappa_t), kappa_t by the scheme's backward difference
        "root_stress": stress_per_curvature * 2.0 * (root_disp + damping_tau * np.diff(root_disp, prepend=0.0)) / h**2,
        "x": np.linspace(0.0, beam.length, n_segments + 1),
        "profile_time": time[kept],
        "profile_rel_disp": prof_disp,
        "profile_rel_acc": prof_acc,
        "profile_stress": stress_per_curvature * curvature,
    }
