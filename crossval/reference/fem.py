"""FEM reference: Hermite beam on the main body with the nonlinear cushion, Newmark average acceleration.

Coordinates ``q = [y1, w_1, w_1', ..., w_n, w_n']``: main-body displacement and the beam's displacements
relative to the main body, clamp DOFs removed (paper eqs. 6-13, misprint 3 corrected).

Two-way coupling (paper eq. 35): the kinetic energy ``1/2 m1 y1_t^2 + 1/2 (w_t + y1_t E)^T M (w_t + y1_t E)``
gives the symmetric augmented mass matrix ``[[m1 + E^T M E, (M E)^T], [M E, M]]``; the beam's root shear on
the main body is carried by the off-diagonal blocks.  One-way (eq. 36) keeps only ``m1`` in the first row,
so the main body moves as if alone and drives the beam through ``-y1_tt M E``.

The beam is linear and only ``y1`` meets the nonlinearity, so one step of the trapezoidal (Newmark average
acceleration, A-stable, second order, energy conserving for the linear part) rule is a fixed linear map of the
state plus the cushion force times a fixed vector: ``x_{k+1} = T x_k - F(y1_{k+1}) b``.  The implicit equation
reduces to one scalar monotone equation for ``y1_{k+1}``, solved by Newton safeguarded by its bracket
(``cushion_solver``; ``cushion_force_solver`` for a curve or a viscous cushion).
"""

from __future__ import annotations

import dataclasses
import math
import struct
from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy import linalg

from ..errors import EngineFailure, SettingsError
from .beam import assemble_beam, nodal_curvature, translation_vector
from .common import modal_step, rayleigh_beta


@dataclass(frozen=True)
class CoupledSystem:
    """Linear part of the coupled system ``M q_tt + K q + F(y1) e_0 = g M[:, 0]`` and beam output maps."""

    mass: np.ndarray  #: augmented mass matrix (1 + 2n)^2
    stiffness: np.ndarray  #: augmented stiffness (zero first row and column)
    root_moment_stiffness: np.ndarray  #: row of K at the clamp rotation (free DOFs)
    root_moment_mass: np.ndarray  #: row of M at the clamp rotation (free DOFs)
    root_moment_rigid: float  #: (M E) at the clamp rotation


def coupled_system(scenario, n_elements: int) -> CoupledSystem:
    """Assemble the augmented (main body + beam) matrices of the two-way or one-way model."""
    beam = scenario.beam
    mass_full, stiff_full = assemble_beam(beam.bending_stiffness, beam.mass_per_length, beam.length,
                                          n_elements, beam.tip_mass)
    rigid = mass_full @ translation_vector(n_elements)
    free = slice(2, None)
    n = mass_full.shape[0] - 2
    mass = np.zeros((n + 1, n + 1))
    stiffness = np.zeros((n + 1, n + 1))
    mass[1:, 1:] = mass_full[free, free]
    mass[1:, 0] = rigid[free]
    stiffness[1:, 1:] = stiff_full[free, free]
    if not scenario.one_way:
        mass[0, 0] = scenario.main_body.mass + translation_vector(n_elements) @ rigid
        mass[0, 1:] = rigid[free]
    else:
        mass[0, 0] = scenario.main_body.mass
    return CoupledSystem(mass, stiffness, stiff_full[1, free].copy(), mass_full[1, free].copy(), float(rigid[1]))


#: The cushion equations (``cushion_solver``, ``cushion_force_solver``, the batched ``_Newton``) are monotone in one
#: unknown, so each has one root in a bracket known before any iteration.  Newton from the extrapolated guess reaches
#: round-off in 2-3 iterations on every step; after ``NEWTON_ITERATIONS`` without it (a kink, a jump, a wild guess)
#: the bracketed solve :func:`_bracketed_root` takes over, which cannot fail.  A residual is zero to round-off when it
#: is within ``RESIDUAL_ROUNDING`` times the sum of the magnitudes of its terms: each of its few roundings (PCHIP's
#: Horner sum and the argument's own rounding through the law's slope included) errs by at most one unit roundoff
#: (2^-53) of those terms; 64 of them is a margin, not a precision: the Newton step taken after the test carries the
#: result to round-off whatever the margin (quadratic convergence).
NEWTON_ITERATIONS = 8
RESIDUAL_ROUNDING = 64 * 2.0**-53
#: :func:`_bracketed_root`'s bound.  Of two consecutive iterations one at least halves the count of doubles in the
#: bracket (it does, or the next bisects that count), and a bracket of finite ends holds fewer than 2^64 doubles:
#: after 2 * 64 iterations its ends are adjacent doubles and it has returned; the bound is never reached.
BRACKET_ITERATIONS = 2 * 64 + 2

_DOUBLE = struct.Struct("<d")
_INT64 = struct.Struct("<q")


def _ordinal(x: float) -> int:
    """Rank of the double ``x`` among all doubles (+0 and -0 are both 0): adjacent doubles differ by 1."""
    bits = _INT64.unpack(_DOUBLE.pack(x))[0]
    return bits if bits >= 0 else -(bits & 0x7FFF_FFFF_FFFF_FFFF)


def _from_ordinal(rank: int) -> float:
    value = _DOUBLE.unpack(_INT64.pack(abs(rank)))[0]
    return -value if rank < 0 else value


def _bisection_point(lo: float, hi: float) -> float:
    """The double halfway between ``lo`` and ``hi`` in rank: it halves the count of doubles in the bracket, so a
    bracket [0, 1e-2] around a root at 1e-300 is as quick as one around 5e-3 (a value midpoint would take ~1000)."""
    return _from_ordinal((_ordinal(lo) + _ordinal(hi)) // 2)


def _bracketed_root(residual, lo: float, hi: float, x: float) -> float:
    """The root of the nondecreasing ``residual`` in ``[lo, hi]`` (``residual(lo) <= 0 <= residual(hi)``) to round-off.

    ``residual(x) -> (value, slope, rounding)``: the value, its derivative (> 0) and a bound of the
    value's rounding error.  Newton from the best point so far (smallest |value|), the Brent-like safeguard: an
    iteration that does not at least halve the bracket -- counted in doubles -- is followed by a bisection, as is a
    Newton step that would leave the bracket.  It returns at a value within its rounding (after one more Newton step,
    kept in the bracket), at an exact zero, or at a bracket of adjacent doubles (the root to the last bit, or the
    jump of a law that is discontinuous there: the end of the smaller |value|).  The iteration bound
    ``BRACKET_ITERATIONS`` is never reached (its comment).
    """
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise EngineFailure(f"fem: the cushion equation has no finite bracket [{lo!r}, {hi!r}] (the run diverged)")
    count = _ordinal(hi) - _ordinal(lo)
    if count <= 1:
        return min(max(x, lo), hi) if x == x else lo
    if not lo < x < hi:
        x = _bisection_point(lo, hi)
    value_lo, value_hi = -math.inf, math.inf  # the ends' residuals (unknown: unbounded)
    best = None
    for _ in range(BRACKET_ITERATIONS):
        value, slope, rounding = residual(x)
        if abs(value) <= rounding:
            return min(max(x - value / slope, lo), hi) if math.isfinite(value / slope) else x
        if value > 0.0:
            hi, value_hi = x, value
        elif value < 0.0:
            lo, value_lo = x, value
        else:
            raise EngineFailure(f"fem: the cushion residual is not a number at {x!r} (the run diverged)")
        if best is None or abs(value) < abs(best[1]):
            best = (x, value, slope)
        previous, count = count, _ordinal(hi) - _ordinal(lo)
        if count <= 1:  # adjacent doubles: the sign changes between them
            return lo if -value_lo <= value_hi else hi
        candidate = best[0] - best[1] / best[2]
        x = candidate if 2 * count <= previous and lo < candidate < hi else _bisection_point(lo, hi)
    raise EngineFailure(f"fem: the bracketed cushion solve exceeded {BRACKET_ITERATIONS} iterations")  # unreachable


def _cubic_root(c: float, b: float, k0: float, e: float, y: float) -> float:
    """The root of ``y + b (k0 y + e y^3) = c`` (b > 0, k0 > 0, e >= 0) by :func:`_bracketed_root`, from ``y``.

    Bracket: ``F(y)`` has the sign of ``y`` and ``|F(y)| >= k0 |y|``, so the root lies between 0 and
    ``c / (1 + b k0)``.  (A unilateral cushion's root for c > 0 is this one: it is positive.)
    """
    if not math.isfinite(c):
        raise EngineFailure(f"fem: the predicted main-body displacement is {c!r} (the run diverged)")
    edge = c / (1.0 + b * k0)
    lo, hi = (0.0, edge) if c >= 0.0 else (edge, 0.0)
    magnitude = abs(c)

    def residual(y):
        force = (k0 + e * y * y) * y
        return (y + b * force - c, 1.0 + b * (k0 + 3.0 * e * y * y),
                RESIDUAL_ROUNDING * (abs(y) + b * abs(force) + magnitude))

    return _bracketed_root(residual, lo, hi, y)


def cushion_solver(cushion) -> Callable[[float, float, float], tuple[float, float]]:
    """Solver of ``y + b F(y) = c`` (b > 0, F = k0 y + e y^3 nondecreasing: one root) -> (y, F(y)).

    Newton from ``guess``, stopping once the residual is zero to round-off (``RESIDUAL_ROUNDING`` of its terms,
    ``|y| + b |F| + |c|``, which is ``2 |c|`` there: the sign of F is the sign of y), then one more Newton step;
    :func:`_cubic_root` (bracketed) if that takes more than ``NEWTON_ITERATIONS``.  Plain floats in a closure: this
    runs once per time step.
    """
    k0, e, unilateral = float(cushion.k0), float(cushion.e), cushion.contact == "unilateral"
    inf = math.inf

    def solve(c: float, b: float, guess: float) -> tuple[float, float]:
        if not -inf < c < inf:
            raise EngineFailure(f"fem: the predicted main-body displacement is {c!r} (the run diverged)")
        if unilateral:
            if c <= 0.0:
                return c, 0.0  # out of contact: no cushion force at the root
            guess = max(guess, 0.0)  # from y >= 0 Newton stays in y > 0, where the cubic is the law
        rounding = 2.0 * RESIDUAL_ROUNDING * abs(c)
        y = guess
        for _ in range(NEWTON_ITERATIONS):
            y2 = y * y
            residual = y + b * ((k0 + e * y2) * y) - c
            y -= residual / (1.0 + b * (k0 + 3.0 * e * y2))
            if abs(residual) <= rounding:
                return y, (k0 + e * y * y) * y
        y = _cubic_root(c, b, k0, e, y)
        return y, (k0 + e * y * y) * y

    return solve


def cushion_force_solver(cushion, gain_y: float, gain_v: float):
    """Solver of the new step's cushion force ``F = F(y, v)`` with ``y = c_y - gain_y F`` and ``v = c_v - gain_v F``
    (general laws: a measured curve, viscous damping, unilateral contact).

    ``G(F) = F - F(y(F), v(F))`` is increasing (the cushion force does not fall with y or v, which fall with F), so it
    changes sign once, between 0 and ``F0 = F(c_y, c_v)``: ``G(0) = -F0`` and ``G(F0) = F0 - F(y(F0), v(F0))`` have
    opposite signs.  (A unilateral viscous cushion touching down at a speed jumps from 0 to ``c v``: ``G`` jumps too,
    and the solution is where it changes sign, the main body at the cushion's surface.)  Newton from the last step's
    force, stopping at a residual zero to round-off (``RESIDUAL_ROUNDING`` of its terms: the law's, and those of y
    and v through the law's slopes), then one more step; :func:`_bracketed_root` if a step leaves the bracket or
    ``NEWTON_ITERATIONS`` do not reach round-off.
    """
    if not (gain_y > 0.0 and gain_v >= 0.0):
        raise ValueError(f"cushion_force_solver: the gains must be > 0 and >= 0, got {gain_y!r}, {gain_v!r}")
    damping = float(cushion.damping)
    unilateral = cushion.contact == "unilateral"
    strict = cushion
    # the bracket may probe compressions the solution never reaches: probe a linearly continued curve, and hold
    # only the solution to the table's end
    cushion = dataclasses.replace(cushion, extrapolate="linear") if not cushion.is_cubic else cushion
    elastic, stiffness = cushion.elastic, cushion.elastic_stiffness

    def residual(force, c_y, c_v):
        y, v = c_y - gain_y * force, c_v - gain_v * force
        if unilateral and y <= 0.0:
            return force, 1.0, RESIDUAL_ROUNDING * abs(force)  # out of contact: no force, G = F exactly
        el = elastic(y)
        k = stiffness(y)
        law = el + damping * v
        rounding = RESIDUAL_ROUNDING * (abs(force) + abs(el) + damping * abs(v) + k * (abs(c_y) + gain_y * abs(force))
                                        + damping * (abs(c_v) + gain_v * abs(force)))
        if unilateral and law <= 0.0:
            return force, 1.0, rounding  # a unilateral cushion cannot pull
        return force - law, 1.0 + gain_y * k + gain_v * damping, rounding

    def checked(force: float, c_y: float) -> float:
        if strict is not cushion:
            strict.force(c_y - gain_y * force)  # beyond the curve's end without extrapolation: CushionRangeError
        return force

    def solve(c_y: float, c_v: float, guess: float) -> float:
        if not (abs(c_y) < math.inf and abs(c_v) < math.inf):
            raise EngineFailure(f"fem: the predicted main-body motion is not finite (y1 = {c_y!r}, y1_t = {c_v!r}): "
                                "the run diverged")
        edge = float(cushion.force(c_y, c_v))
        if edge == 0.0:
            return checked(0.0, c_y)  # G(0) = 0: out of contact, or pulling on a unilateral cushion
        lo, hi = (0.0, edge) if edge > 0.0 else (edge, 0.0)
        force = min(max(guess, lo), hi)
        for _ in range(NEWTON_ITERATIONS):
            value, slope, rounding = residual(force, c_y, c_v)
            step = value / slope
            if abs(value) <= rounding:
                return checked(min(max(force - step, lo), hi), c_y)
            if value > 0.0:
                hi = force
            elif value < 0.0:
                lo = force
            else:
                break  # not a number: the bracketed solve says why
            force -= step
            if not lo <= force <= hi:
                break
        return checked(_bracketed_root(lambda f: residual(f, c_y, c_v), lo, hi, force), c_y)

    return solve


def solve_fem(scenario, n_elements: int, dt: float, integrator: str = "modal", profile_every: int = 0,
              keep_state: bool = False) -> dict[str, np.ndarray]:
    """Simulate the drop; return time, the five channels, optionally profiles and the state ``q, v``.

    ``integrator``: ``"modal"`` (default) integrates the linear modes of the coupled system exactly with the
    cushion force interpolated linearly over each step (first-order hold); ``"newmark"`` is the classical
    average-acceleration rule.  Both are A-stable and second order; the modal one has no period error in the
    beam modes (Newmark's is (omega h)^2 / 12, which shifts the phase of mode 2 by ~40 degrees over the window
    at h = 1e-5 s), so the acceleration peak converges at much larger steps.
    """
    system = coupled_system(scenario, n_elements)
    n = system.mass.shape[0]
    n_steps = max(1, int(round(scenario.drop.duration / dt)))
    h = scenario.drop.duration / n_steps
    gravity = scenario.drop.gravity if scenario.drop.gravity_during_impact else 0.0
    beta = rayleigh_beta(scenario.beam)
    if integrator == "modal":
        step = _modal_stepper(system, h, gravity, beta)
    elif beta > 0:
        raise SettingsError("fem.integrator: beam damping is integrated by the modal integrator only; use 'modal'")
    else:
        step = _newmark_stepper(system, h, gravity)

    velocity = np.zeros(n)
    velocity[0] = scenario.initial_velocity  # every point at v0 (or the pulse's dv): y1_t = v0, w_t = 0
    state = step.initial_state(velocity)
    forces = np.zeros(n_steps + 1)
    # contact starts undeformed, moving in at v0: the right limit of the force is c v0 (a viscous cushion pushes at
    # once; the first-order hold of the first step starts from it, else the impulse is smeared, a first-order error)
    forces[0] = scenario.cushion.damping * scenario.drop.impact_velocity
    excitation = scenario.excitation
    if excitation.prescribed:  # base excitation: the one-way main body driven by the known F = -m1 y1_tt(t)
        forces = -system.mass[0, 0] * excitation.acceleration(np.arange(n_steps + 1) * h)
    history = np.empty((n_steps + 1, state.size))
    history[0] = state
    solve = cushion_solver(scenario.cushion)
    # one matrix-vector product per step: [x; F_k; 1] -> [predicted x; predicted y1]
    m = state.size
    extended = np.zeros((m + 1, m + 2))
    extended[:m, :m] = step.transition
    extended[:m, m] = -step.previous_force
    extended[:m, m + 1] = step.constant
    extended[m] = step.y1_row @ extended[:m]
    new_force, gain = step.force, step.y1_gain
    z = np.zeros(m + 2)
    z[:m], z[m], z[m + 1] = state, forces[0], 1.0
    y_prev = y_now = 0.0
    if excitation.prescribed:
        for k in range(1, n_steps + 1):
            z[:m] = (extended @ z)[:m] - forces[k] * new_force
            z[m] = forces[k]
            history[k] = z[:m]
    elif scenario.cushion.is_cubic and scenario.cushion.damping == 0.0:
        for k in range(1, n_steps + 1):  # the paper's law: a scalar Newton in closed form, the hot path
            predicted = extended @ z
            y_guess = 2.0 * y_now - y_prev
            y_prev = y_now
            y_now, force = solve(predicted[m], gain, y_guess)
            z[:m] = predicted[:m] - force * new_force
            z[m] = forces[k] = force
            history[k] = z[:m]
    else:  # a measured curve and/or a viscous cushion: the force depends on y1 and y1_t of the new step
        solve_force = cushion_force_solver(scenario.cushion, gain, step.v1_gain)
        v1_row = step.v1_row
        for k in range(1, n_steps + 1):
            predicted = extended @ z
            force = solve_force(predicted[m], float(v1_row @ predicted[:m]), forces[k - 1])
            z[:m] = predicted[:m] - force * new_force
            z[m] = forces[k] = force
            history[k] = z[:m]
    time = np.arange(n_steps + 1) * h
    # channels are linear functionals of (q, a): y1, w(L) and the clamp's reaction moment
    n_dof = system.mass.shape[0]
    q_select = np.zeros((3, n_dof))
    a_select = np.zeros((3, n_dof))
    q_select[0, 0] = a_select[0, 0] = 1.0
    q_select[1, -2] = a_select[1, -2] = 1.0
    # root moment from the clamp's reaction (K w + M a_abs at the clamp rotation): it converges like the
    # energy, unlike the element curvature at x = 0
    q_select[2, 1:] = system.root_moment_stiffness
    a_select[2, 0], a_select[2, 1:] = system.root_moment_rigid, system.root_moment_mass
    q_out, v_out, a_out = step.physical(history, forces, q_select, a_select)
    beam = scenario.beam
    # the clamp's reaction: K w + beta K w_t (the damping force is part of the section's moment) + M a_abs
    root_moment = q_out[:, 2] + beta * v_out[:, 2] + a_out[:, 2] - gravity * system.root_moment_rigid
    out = {
        "time": time,
        "main_disp": q_out[:, 0], "main_acc": a_out[:, 0],
        "tip_rel_disp": q_out[:, 1], "tip_rel_acc": a_out[:, 1],
        "root_stress": root_moment * beam.fibre_distance / beam.second_moment,
    }
    if keep_state or profile_every:
        q, v, a = step.physical(history, forces)
        if keep_state:
            out["q"], out["v"] = q, v
        if profile_every:
            out.update(_profiles(scenario, time, q, a, n_elements, profile_every, out["root_stress"]))
    return out


@dataclass(frozen=True)
class _Stepper:
    """One step as a linear map: ``x1 = T x0 - F0 b0 - F1 b1 + c`` (F = cushion force), plus output maps."""

    transition: np.ndarray  #: T
    previous_force: np.ndarray  #: b0
    force: np.ndarray  #: b1
    constant: np.ndarray  #: c (gravity)
    y1_row: np.ndarray  #: y1 = y1_row @ x
    initial_state: Callable[[np.ndarray], np.ndarray]  #: physical velocities at contact -> x0
    #: (history, forces[, q_select, a_select]) -> (q, v, a), or their projections on the selector rows
    physical: Callable[..., tuple]
    v1_row: np.ndarray | None = None  #: y1_t = v1_row @ x

    @property
    def v1_gain(self) -> float:
        """d y1_t_{k+1} / d(-F_{k+1})."""
        return float(self.force @ self.v1_row)

    @property
    def y1_gain(self) -> float:
        """d y1_{k+1} / d(-F_{k+1}): positive, so the cushion equation has one root."""
        return float(self.force @ self.y1_row)


def _modal_stepper(system: CoupledSystem, h: float, gravity: float, beta: float = 0.0) -> _Stepper:
    """Exact step of the linear modes with a linearly interpolated cushion force (first-order hold).

    ``beta`` > 0 adds stiffness-proportional beam damping ``C = beta K`` (mode i: ``zeta_i = beta omega_i / 2``),
    integrated exactly per mode too.
    """
    n = system.mass.shape[0]
    omega2, vecs, inv_vecs, force_dir, unit_gravity = _modal_decomposition(system)
    gravity_load = gravity * unit_gravity
    # C = beta K: zeta_i = beta omega_i / 2 (the rigid mode, omega = 0, undamped)
    zeta = 0.5 * beta * np.sqrt(omega2) if beta > 0.0 else np.zeros(n)
    r = modal_step(omega2, h, zeta)
    disp_free, vel_free = (r["d0"], r["d1"]), (r["v0"], r["v1"])
    disp_const, disp_ramp, vel_const, vel_ramp = r["disp_const"], r["disp_ramp"], r["vel_const"], r["vel_ramp"]
    transition = np.block([[np.diag(disp_free[0]), np.diag(disp_free[1])],
                           [np.diag(vel_free[0]), np.diag(vel_free[1])]])
    # load p(tau) = p0 + (p1 - p0) tau / h with p = -F force_dir + gravity_load
    b_prev = np.concatenate([(disp_const - disp_ramp) * force_dir, (vel_const - vel_ramp) * force_dir])
    b_next = np.concatenate([disp_ramp * force_dir, vel_ramp * force_dir])
    constant = np.concatenate([disp_const * gravity_load, vel_const * gravity_load])

    def physical(history, forces, q_select=None, a_select=None):
        eta, eta_dot = history[:, :n], history[:, n:]
        eta_acc = -np.outer(forces, force_dir) + gravity_load - omega2 * eta - 2 * zeta * np.sqrt(omega2) * eta_dot
        q_basis = vecs if q_select is None else q_select @ vecs
        a_basis = vecs if a_select is None else a_select @ vecs
        return eta @ q_basis.T, eta_dot @ q_basis.T, eta_acc @ a_basis.T

    def initial_state(velocity):
        return np.concatenate([np.zeros(n), inv_vecs @ velocity])

    y1_row = np.concatenate([vecs[0], np.zeros(n)])
    v1_row = np.concatenate([np.zeros(n), vecs[0]])
    return _Stepper(transition, b_prev, b_next, constant, y1_row, initial_state, physical, v1_row)


def _newmark_stepper(system: CoupledSystem, h: float, gravity: float) -> _Stepper:
    """Newmark average acceleration on x = [q, v, a]: ``S q1 = M (4/h^2 q0 + 4/h v0 + a0) + g - F e0``."""
    mass, stiffness = system.mass, system.stiffness
    n = mass.shape[0]
    eff = stiffness + 4.0 / h**2 * mass
    eff_inv_mass = np.linalg.solve(eff, mass)
    ident, zeros = np.eye(n), np.zeros((n, n))
    q_from = np.hstack([4 / h**2 * eff_inv_mass, 4 / h * eff_inv_mass, eff_inv_mass])
    a_from = 4 / h**2 * (q_from - np.hstack([ident, h * ident, zeros])) - np.hstack([zeros, zeros, ident])
    v_from = np.hstack([zeros, ident, h / 2 * ident]) + h / 2 * a_from

    def lift(q_part):  # q1 response -> (q1, v1, a1) response of a load on the new step
        return np.concatenate([q_part, h / 2 * 4 / h**2 * q_part, 4 / h**2 * q_part])

    force = lift(np.linalg.solve(eff, ident[:, 0]))
    gravity_load = gravity * mass[:, 0]
    constant = lift(np.linalg.solve(eff, gravity_load))

    def physical(history, forces, q_select=None, a_select=None):
        q, v, a = history[:, :n], history[:, n:2 * n], history[:, 2 * n:]
        if q_select is None:
            return q, v, a
        return q @ q_select.T, v @ q_select.T, a @ a_select.T

    def initial_state(velocity):
        # accelerations at contact from the equations of motion: no deformation, F(0) = 0, only gravity
        return np.concatenate([np.zeros(n), velocity, np.linalg.solve(mass, gravity_load)])

    transition = np.vstack([q_from, v_from, a_from])
    y1_row, v1_row = np.zeros(3 * n), np.zeros(3 * n)
    y1_row[0], v1_row[n] = 1.0, 1.0
    return _Stepper(transition, np.zeros(3 * n), force, constant, y1_row, initial_state, physical, v1_row)


def _profiles(scenario, time, q, a, n_elements, every, root_stress) -> dict[str, np.ndarray]:
    """Relative displacement, acceleration and stress at the nodes, every ``every``-th sample (Fig. 4)."""
    beam = scenario.beam
    rows = slice(None, None, every)
    w_full = np.zeros((len(time[rows]), 2 * (n_elements + 1)))
    w_full[:, 2:] = q[rows, 1:]
    acc_full = np.zeros_like(w_full)
    acc_full[:, 2:] = a[rows, 1:]
    stress = -beam.youngs_modulus * beam.fibre_distance * nodal_curvature(w_full, beam.length, n_elements)
    stress[:, 0] = root_stress[rows]  # the reaction moment is the converged value at the clamp
    return {
        "x": np.linspace(0.0, beam.length, n_elements + 1),
        "profile_time": time[rows],
        "profile_rel_disp": w_full[:, 0::2],
        "profile_rel_acc": acc_full[:, 0::2],
        "profile_stress": stress,
    }


def mechanical_energy(scenario, n_elements: int, result: dict) -> np.ndarray:
    """Kinetic + beam strain + cushion energy of a ``keep_state`` run (two-way, no gravity: a constant)."""
    system = coupled_system(scenario, n_elements)
    q, v = result["q"], result["v"]
    kinetic = 0.5 * np.einsum("ti,ij,tj->t", v, system.mass, v)
    strain = 0.5 * np.einsum("ti,ij,tj->t", q, system.stiffness, q)
    y1 = q[:, 0]
    cushion = 0.5 * scenario.cushion.k0 * y1**2 + 0.25 * scenario.cushion.e * y1**4
    if scenario.cushion.contact == "unilateral":
        cushion = np.where(y1 > 0, cushion, 0.0)
    return kinetic + strain + cushion


# ============================================================================================== batched modal stepping
#
# ``solve_fem_batch`` runs many drops of the modal scheme of ``solve_fem`` together: the same recursion
# ``x_{k+1} = T x_k - F_k b0 - F_{k+1} b1 + g c`` and the same scalar cushion Newton per step, vectorised over the
# members.  Members that share the linear system (beam, main-body mass, coupling, mesh) and the step ``h`` are
# stepped in *chunks* of ``s`` steps with matrix products: over a chunk the state is a fixed linear map of the state
# at the chunk's start and of the chunk's cushion forces, so the predicted ``y1`` of every step is one row of
# ``Phi x_k`` minus a short convolution of the forces found so far; the state, the channels and the next chunk's
# start are then three matrix products (BLAS) per chunk.  Members with a system or step of their own are stepped one
# step at a time, elementwise on (modes x members) arrays (the modal transition is 2 x 2 block-diagonal).  Either
# way only the association of the sums differs from ``solve_fem``: the results agree to round-off.

#: members of one chunked group (the per-step work is the vectorised Newton on vectors of this length)
BATCH_BLOCK = 4096
#: members of one elementwise block (state arrays of 2 x modes x members stay in the core's L2 cache)
BATCH_BLOCK_ELEMENTWISE = 512
#: steps per chunk of the chunked path
BATCH_CHUNK = 48
#: channel order of the batched outputs
BATCH_CHANNELS = ("main_disp", "main_acc", "tip_rel_disp", "tip_rel_acc", "root_stress")


def batch_supported(scenario) -> str:
    """Why ``scenario`` cannot be batched (then :func:`solve_fem_batch` runs it alone), or "" if it can."""
    cushion, beam = scenario.cushion, scenario.beam
    excitation = getattr(scenario, "excitation", None)
    if excitation is not None and excitation.prescribed:
        return "a prescribed pulse"
    if not getattr(cushion, "is_cubic", True):
        return "a measured cushion curve"
    if getattr(cushion, "damping", 0.0) != 0.0:
        return "a viscous cushion"
    if getattr(beam, "damping_ratio", 0.0) != 0.0:
        return "beam damping"
    return ""


def _modal_decomposition(system: CoupledSystem):
    """Modes of the coupled system: (omega^2, vectors, their inverse, the modal load of a unit cushion force
    (acting with a minus sign), the modal load of a unit gravity), shared by the single and the batched steppers."""
    mass, stiffness = system.mass, system.stiffness
    n = mass.shape[0]
    if np.allclose(mass, mass.T, rtol=0, atol=0):
        omega2, vecs = linalg.eigh(stiffness, mass)
    else:  # one-way coupling: block-triangular mass, real spectrum
        eigvals, vecs = linalg.eig(stiffness, mass)
        order = np.argsort(eigvals.real)
        omega2, vecs = eigvals.real[order], vecs.real[:, order]
    # K's null space is exactly the rigid translation e0 (w = 0): set it exactly, not to round-off
    omega2[0], vecs[:, 0] = 0.0, np.eye(n)[:, 0]
    inv_vecs = np.linalg.inv(vecs)
    to_modal = inv_vecs @ np.linalg.inv(mass)
    return omega2, vecs, inv_vecs, to_modal[:, 0], to_modal @ mass[:, 0]


def _system_key(scenario, n_elements: int):
    return (scenario.beam, float(scenario.main_body.mass), scenario.one_way, n_elements)


@dataclass(frozen=True)
class _Modes:
    """One linear system's modes and its channel maps: channel = eta @ basis + F * force_coef + g * gravity_coef."""

    omega2: np.ndarray
    y1: np.ndarray  #: y1 = eta @ y1
    velocity0: np.ndarray  #: modal velocities of a unit impact velocity
    force_dir: np.ndarray
    gravity_unit: np.ndarray  #: modal load of a unit gravity
    basis: np.ndarray  #: (modes, channels)
    force_coef: np.ndarray  #: (channels,)
    gravity_coef: np.ndarray  #: (channels,)


def _modes(scenario, n_elements: int) -> _Modes:
    system = coupled_system(scenario, n_elements)
    omega2, vecs, inv_vecs, force_dir, gravity_unit = _modal_decomposition(system)
    n = vecs.shape[0]
    q_select = np.zeros((3, n))
    a_select = np.zeros((3, n))
    q_select[0, 0] = a_select[0, 0] = 1.0
    q_select[1, -2] = a_select[1, -2] = 1.0
    q_select[2, 1:] = system.root_moment_stiffness
    a_select[2, 0], a_select[2, 1:] = system.root_moment_rigid, system.root_moment_mass
    qb, ab = q_select @ vecs, a_select @ vecs
    beam = scenario.beam
    scale = beam.fibre_distance / beam.second_moment
    basis = np.stack([qb[0], -omega2 * ab[0], qb[1], -omega2 * ab[1], (qb[2] - omega2 * ab[2]) * scale], axis=1)
    force_coef = np.array([0.0, -ab[0] @ force_dir, 0.0, -ab[1] @ force_dir, -(ab[2] @ force_dir) * scale])
    gravity_coef = np.array([0.0, ab[0] @ gravity_unit, 0.0, ab[1] @ gravity_unit,
                             (ab[2] @ gravity_unit - system.root_moment_rigid) * scale])
    return _Modes(omega2, vecs[0].copy(), inv_vecs[:, 0].copy(), force_dir, gravity_unit, basis, force_coef,
                  gravity_coef)


def _mode_steps(omega2: np.ndarray, h: np.ndarray) -> dict[str, np.ndarray]:
    """Per mode (columns) and step (rows of ``h``): the exact undamped responses of ``_modal_stepper``
    (:func:`crossval.reference.common.modal_step`)."""
    return modal_step(omega2[None, :], np.asarray(h, float).reshape(-1, 1))


@dataclass
class _Members:
    """The members of one block: cushion, drop and window (vectors over the members)."""

    k0: np.ndarray
    e: np.ndarray
    unilateral: np.ndarray
    speed: np.ndarray  #: impact velocity [m/s]
    gravity: np.ndarray  #: gravity during the impact (0 if neglected) [m/s^2]
    n_steps: np.ndarray
    h: np.ndarray

    @classmethod
    def of(cls, scenarios, steps: np.ndarray) -> "_Members":
        durations = np.array([s.drop.duration for s in scenarios], float)
        n_steps = np.maximum(1, np.round(durations / steps).astype(np.int64))
        return cls(np.array([float(s.cushion.k0) for s in scenarios]),
                   np.array([float(s.cushion.e) for s in scenarios]),
                   np.array([s.cushion.contact == "unilateral" for s in scenarios]),
                   np.array([s.drop.impact_velocity for s in scenarios]),
                   np.array([s.drop.gravity if s.drop.gravity_during_impact else 0.0 for s in scenarios]),
                   n_steps, durations / n_steps)


class _Newton:
    """``cushion_solver`` on a vector of members: the same Newton iteration, guess and test, each member stopping at
    its own convergence, a member that has not after ``NEWTON_ITERATIONS`` solved alone by :func:`_cubic_root`; the
    residual of ``y + g F(y) = c`` is evaluated as ``(a + b y^2) y - c`` with ``a = 1 + g k0``, ``b = g e`` (the same
    equation, fewer operations per member)."""

    def __init__(self, members: _Members, gain: np.ndarray):
        self.k0, self.e, self.gain = members.k0, members.e, gain
        self.a = 1.0 + gain * members.k0
        self.b = gain * members.e
        self.unilateral = members.unilateral
        self.any_unilateral = bool(self.unilateral.any())
        count = gain.size
        self.y_now, self.y_prev = np.zeros(count), np.zeros(count)
        self.failed = np.zeros(count, bool)
        self.n_steps = members.n_steps
        self._active, self._test = np.empty(count, bool), np.empty(count, bool)
        self._t, self._r, self._new = np.empty(count), np.empty(count), np.empty(count)
        self._size, self._rounding = np.empty(count), np.empty(count)

    def __call__(self, c: np.ndarray, step: int) -> np.ndarray:
        """The new step's cushion force for the predicted main-body displacements ``c`` at step ``step``.

        The convergence test (``cushion_solver``'s) runs from the second iteration on: from the extrapolated guess
        the first Newton step is never below it (measured: two iterations on every step of the baseline), and a
        member that stops takes no further step.  A unilateral member starts from y >= 0, where Newton stays
        (``cushion_solver``): with c > 0 the cubic is its law there, with c <= 0 it is out of contact (y = c, F = 0).
        """
        a, b, uni = self.a, self.b, self.unilateral
        t, r, size, test, active = self._t, self._r, self._size, self._test, self._active
        rounding = np.abs(c, out=self._rounding)
        rounding *= 2.0 * RESIDUAL_ROUNDING
        y = self.y_now * 2.0
        y -= self.y_prev
        if self.any_unilateral:
            out = uni & (c <= 0.0)
            y[uni & (y < 0.0)] = 0.0
        new = self._new
        for iteration in range(NEWTON_ITERATIONS):
            np.multiply(y, y, out=t)
            t *= b
            np.add(t, a, out=r)
            r *= y
            r -= c
            if iteration:
                np.abs(r, out=size)
            t *= 3.0
            t += a
            r /= t
            np.subtract(y, r, out=new)
            if iteration == 0:
                y, new = new, y
                continue
            if iteration == 1:
                y, new = new, y
                if self.any_unilateral:
                    np.copyto(test, ~out)
                    active = test
                else:
                    active = None
            else:
                np.copyto(y, new, where=active)
            if active is None:
                active = np.greater(size, rounding, out=self._active)
            else:
                active &= size > rounding
            if not active.any():
                break
        else:
            self._bracketed(y, c, active & (step <= self.n_steps))
        self._new = new
        force = y * y
        force *= self.e
        force += self.k0
        force *= y
        if self.any_unilateral:
            np.copyto(y, c, where=out)
            force[out] = 0.0
        self.y_prev, self.y_now = self.y_now, y
        return force

    def _bracketed(self, y: np.ndarray, c: np.ndarray, members: np.ndarray) -> None:
        """``members`` (a mask) that Newton did not bring to round-off: each by :func:`_cubic_root`, from its ``y``;
        a member whose prediction is not finite has diverged (NaN: its channels say so)."""
        for i in np.flatnonzero(members):
            try:
                y[i] = _cubic_root(float(c[i]), float(self.gain[i]), float(self.k0[i]), float(self.e[i]), float(y[i]))
            except EngineFailure:
                if math.isfinite(float(c[i])):
                    self.failed[i] = True
                y[i] = math.nan


class _Peaks:
    """Running signed peaks (largest |value|, first occurrence: ``TimeHistory.peak``) of the channels, or the full
    channels, fed chunk by chunk with values (members, channels, samples)."""

    def __init__(self, count: int, n_channels: int, n_steps: np.ndarray, record: str, disp_column: int | None = None):
        self.record, self.n_steps = record, n_steps
        #: the main_disp column, if computed: the first sample k >= 1 with y1 <= 0 (the rebound, as
        #: ``metrics.zero_crossings``; -1 while none)
        self.disp_column = disp_column
        self.rebound = np.full(count, -1, np.int64)
        if record == "channels":
            self.channels = np.empty((count, n_channels, int(n_steps.max()) + 1))
        else:
            self.best_abs = np.full((count, n_channels), -1.0)
            self.best_val = np.zeros((count, n_channels))
            self.best_idx = np.zeros((count, n_channels), np.int64)
            self.nonfinite = np.zeros(count, bool)

    def add(self, start: int, values: np.ndarray) -> None:
        stop = start + values.shape[2]
        if self.record == "channels":
            self.channels[:, :, start:stop] = values
            return
        mags = np.abs(values)
        past = np.arange(start, stop)[None, :] > self.n_steps[:, None]  # beyond a member's own window
        if past.any():
            mags[np.broadcast_to(past[:, None, :], mags.shape)] = -1.0
        if self.disp_column is not None:
            out = values[:, self.disp_column, :] <= 0.0
            out &= ~past
            if start == 0:
                out[:, 0] = False  # y1(0) = 0 is the contact itself
            hit = out.any(axis=1) & (self.rebound < 0)
            self.rebound[hit] = start + np.argmax(out[hit], axis=1)
        local = np.argmax(mags, axis=2)  # (members, channels), first occurrence
        top = np.take_along_axis(mags, local[:, :, None], axis=2)[:, :, 0]
        self.nonfinite |= np.isnan(top).any(axis=1) | np.isinf(top).any(axis=1)
        better = top > self.best_abs
        self.best_abs[better] = top[better]
        self.best_val[better] = np.take_along_axis(values, local[:, :, None], axis=2)[:, :, 0][better]
        self.best_idx[better] = (local + start)[better]

    def result(self):
        if self.record == "channels":
            return self.channels
        value = self.best_val.copy()
        value[self.nonfinite] = np.nan
        return value, self.best_idx, self.rebound


def _disp_column(channels: np.ndarray) -> int | None:
    hit = np.flatnonzero(channels == BATCH_CHANNELS.index("main_disp"))
    return int(hit[0]) if hit.size else None


def _run_chunked(modes: _Modes, h: float, members: _Members, record: str, channels: np.ndarray,
                 chunk: int = BATCH_CHUNK):
    """Members sharing the linear system and the step: chunks of ``chunk`` steps by matrix products.

    Over a chunk starting at step k, ``x_{k+j} = T^j x_k - sum_i T^(j-1-i) (F_{k+i} b0 + F_{k+i+1} b1) + g sum_i
    T^i c``: the prediction of y1 at step j is ``phi_j x_k`` (one product for the whole chunk) minus the forces
    found so far through a short convolution; the channels and the next chunk's start are products too.
    """
    count = members.k0.size
    n = modes.omega2.size
    m = 2 * n
    r = {k: v[0] for k, v in _mode_steps(modes.omega2, [h]).items()}
    fd, gu = modes.force_dir, modes.gravity_unit
    transition = np.block([[np.diag(r["d0"]), np.diag(r["d1"])], [np.diag(r["v0"]), np.diag(r["v1"])]])
    b0 = np.concatenate([(r["disp_const"] - r["disp_ramp"]) * fd, (r["vel_const"] - r["vel_ramp"]) * fd])
    b1 = np.concatenate([r["disp_ramp"] * fd, r["vel_ramp"] * fd])
    c1 = np.concatenate([r["disp_const"] * gu, r["vel_const"] * gu])
    y1 = np.concatenate([modes.y1, np.zeros(n)])
    n_ch = channels.size
    rows = np.zeros((n_ch, m))
    rows[:, :n] = modes.basis[:, channels].T  # the channels read eta (and F, g)
    force_coef, gravity_coef = modes.force_coef[channels], modes.gravity_coef[channels]
    s = chunk
    powers = [np.eye(m)]  # T^j, j = 0..s
    for _ in range(s):
        powers.append(transition @ powers[-1])
    powers = np.array(powers)
    tb0, tb1 = powers @ b0, powers @ b1  # (s + 1, m): T^j b0, T^j b1
    tc = np.vstack([np.zeros(m), np.cumsum(powers[:-1] @ c1, axis=0)])  # tc[j] = sum_{i<j} T^i c1
    phi = np.array([y1 @ p for p in powers[1:]])  # (s, m): y1 T^j
    p_k = tb0[:-1] @ y1  # F_k's weight in the prediction of step j = 1..s: y1 T^(j-1) b0
    conv = tb0[:-1] @ y1 + tb1[1:] @ y1  # F_{k+i}'s weight in step j's prediction: conv[j - 1 - i], i >= 1
    conv_reversed = conv[::-1].copy()  # contiguous: conv[j - 2], ..., conv[0] = conv_reversed[s - j + 1:]
    gamma = tc[1:] @ y1
    gain = float(b1 @ y1)
    # channel c at step j = psi[c, j] x_k + sum_i weights[c, j, i] F_{k+i} + g eps[c, j]   (j = 0..s, i = 0..s)
    psi = np.einsum("cm,jmn->cjn", rows, powers)  # (channels, s + 1, m)
    weights = np.zeros((n_ch, s + 1, s + 1))
    rtb0, rtb1 = tb0 @ rows.T, tb1 @ rows.T  # (s + 1, channels)
    later, earlier = np.tril_indices(s + 1, -1)  # every (j, i) with i < j
    weights[:, later, earlier] -= rtb0[later - 1 - earlier].T  # F_{k+i} b0, i = 0..j-1
    weights[:, later, earlier + 1] -= rtb1[later - 1 - earlier].T  # F_{k+i+1} b1
    steps_j = np.arange(1, s + 1)
    weights[:, steps_j, steps_j] += force_coef[:, None]
    eps = (tc @ rows.T).T + gravity_coef[:, None]  # (channels, s + 1)
    # T^s is 2 x 2 block-diagonal like T: the chunk's advance is elementwise per mode, the forces' part a product
    advance = powers[s]
    a00, a01 = np.diag(advance[:n, :n])[:, None], np.diag(advance[:n, n:])[:, None]
    a10, a11 = np.diag(advance[n:, :n])[:, None], np.diag(advance[n:, n:])[:, None]
    feed = np.zeros((m, s + 1))
    feed[:, :s] -= tb0[s - 1::-1].T
    feed[:, 1:] -= tb1[s - 1::-1].T

    state = np.zeros((m, count))
    state[n:] = np.outer(modes.velocity0, members.speed)
    gravity = members.gravity
    has_gravity = bool(np.any(gravity != 0.0))
    newton = _Newton(members, np.full(count, gain))
    peaks = _Peaks(count, n_ch, members.n_steps, record, _disp_column(channels))
    forces = np.zeros((s + 1, count))  # forces[i] = F_{k+i}; forces[0] = F_k, the last chunk's final force
    n_max = int(members.n_steps.max())
    peaks.add(0, ((state.T @ psi[:, 0].T) + np.outer(gravity, eps[:, 0]))[:, :, None])
    k = 0
    with np.errstate(all="ignore"):
        while k < n_max:
            steps = min(s, n_max - k)
            free = phi[:steps] @ state
            free -= np.outer(p_k[:steps], forces[0])
            if has_gravity:
                free += np.outer(gamma[:steps], gravity)
            for j in range(1, steps + 1):
                c = free[j - 1]
                if j > 1:
                    c = c - conv_reversed[s - j + 1:] @ forces[1:j]
                forces[j] = newton(c, k + j)
            values = (state.T @ psi[:, 1:steps + 1].reshape(n_ch * steps, m).T).reshape(count, n_ch, steps)
            values += (forces[:steps + 1].T @ weights[:, 1:steps + 1, :steps + 1].reshape(n_ch * steps, steps + 1).T
                       ).reshape(count, n_ch, steps)
            if has_gravity:
                values += gravity[:, None, None] * eps[None, :, 1:steps + 1]
            peaks.add(k + 1, values)
            if steps == s:
                eta, rate = state[:n], state[n:]
                moved = feed @ forces
                moved[:n] += a00 * eta
                moved[:n] += a01 * rate
                moved[n:] += a10 * eta
                moved[n:] += a11 * rate
                state = moved
                if has_gravity:
                    state += np.outer(tc[s], gravity)
            k += steps
            forces[0] = forces[steps]
    return peaks.result(), newton.failed


def _run_elementwise(modes_list, members: _Members, record: str, channels: np.ndarray, chunk: int = BATCH_CHUNK):
    """Members with systems or steps of their own: one step at a time, elementwise on (modes x members) arrays."""
    count = members.k0.size
    n = modes_list[0].omega2.size
    n_ch = channels.size
    coef = {k: np.empty((n, count)) for k in ("d0", "d1", "v0", "v1", "ge", "gd", "ce", "cv", "y1")}
    basis = np.empty((n_ch, n, count))
    force_coef = np.empty((count, n_ch))
    constant = np.empty((count, n_ch))
    gain = np.empty(count)
    velocity0 = np.empty((n, count))
    by_system: dict[int, list[int]] = {}
    for i, md in enumerate(modes_list):
        by_system.setdefault(id(md), []).append(i)
    for idx in by_system.values():
        md = modes_list[idx[0]]
        idx = np.array(idx)
        r = _mode_steps(md.omega2, members.h[idx])  # (members, modes)
        fd, gu = md.force_dir, md.gravity_unit
        b0e, b0d = (r["disp_const"] - r["disp_ramp"]) * fd, (r["vel_const"] - r["vel_ramp"]) * fd
        b1e, b1d = r["disp_ramp"] * fd, r["vel_ramp"] * fd
        g = members.gravity[idx][:, None]
        for name in ("d0", "d1", "v0", "v1"):
            coef[name][:, idx] = r[name].T
        # the predicted state x + F b1 is carried: its step takes the previous force through T b1 + b0
        coef["ge"][:, idx] = (r["d0"] * b1e + r["d1"] * b1d + b0e).T
        coef["gd"][:, idx] = (r["v0"] * b1e + r["v1"] * b1d + b0d).T
        coef["ce"][:, idx] = (r["disp_const"] * (g * gu)).T
        coef["cv"][:, idx] = (r["vel_const"] * (g * gu)).T
        coef["y1"][:, idx] = md.y1[:, None]
        gain[idx] = b1e @ md.y1
        velocity0[:, idx] = np.outer(md.velocity0, members.speed[idx])
        mb = md.basis[:, channels]  # (modes, channels)
        basis[:, :, idx] = mb.T[:, :, None]
        force_coef[idx] = md.force_coef[channels][None, :] - b1e @ mb  # channels of eta = predicted - F b1e
        constant[idx] = g * md.gravity_coef[channels][None, :]
    has_gravity = bool(np.any(members.gravity != 0.0))
    # elastic modes (j >= 1) as z = w eta + i eta_t: a step of the free response is the rotation z * (c - i s), one
    # complex product; the rigid mode (j = 0) stays a real pair. The predicted state (x + F b1) is carried.
    w = np.sqrt(np.maximum(np.stack([md.omega2 for md in modes_list], axis=1)[1:], 0.0))  # (modes - 1, members)
    rot = coef["d0"][1:] - 1j * (coef["d1"][1:] * w)  # c - i s
    push = coef["ge"][1:] * w + 1j * coef["gd"][1:]
    lift = coef["ce"][1:] * w + 1j * coef["cv"][1:]
    y1w = coef["y1"][1:] / w
    basis_w = basis[:, 1:, :] / w[None]
    h = members.h
    ge0, gd0, ce0, cv0, y10 = (coef[k][0] for k in ("ge", "gd", "ce", "cv", "y1"))
    newton = _Newton(members, gain)
    peaks = _Peaks(count, n_ch, members.n_steps, record, _disp_column(channels))
    n_max = int(members.n_steps.max())
    s = max(1, min(chunk, n_max + 1))
    hist = np.empty((s, n - 1, count), complex)
    rigid = np.empty((s, count))
    forces = np.empty((s, count))
    hist[0], rigid[0], forces[0] = 0.0, 0.0, 0.0
    z, tmp = hist[0], np.empty((n - 1, count), complex)
    z_init = 1j * velocity0[1:]  # u = w eta = 0, v = eta_t
    hist[0] = z_init
    e0, v0r = np.zeros(count), velocity0[0].copy()
    f_row = forces[0]

    def flush(start: int, size: int) -> None:
        values = np.empty((count, n_ch, size))
        real = hist[:size].real
        for c in range(n_ch):
            values[:, c, :] = np.einsum("snb,nb->bs", real, basis_w[c])
            values[:, c, :] += basis[c, 0, :, None] * rigid[:size].T
        values += force_coef[:, :, None] * forces[:size].T[:, None, :]
        values += constant[:, :, None]
        peaks.add(start, values)

    start, slot = 0, 1
    with np.errstate(all="ignore"):
        for k in range(1, n_max + 1):
            if slot == s:
                flush(start, s)
                start, slot = start + s, 0
            z_new = hist[slot]
            np.multiply(rot, z, out=z_new)
            np.multiply(push, f_row, out=tmp)
            z_new -= tmp
            e0_new = e0 + h * v0r - f_row * ge0
            v0r = v0r - f_row * gd0
            if has_gravity:
                z_new += lift
                e0_new += ce0
                v0r += cv0
            rigid[slot] = e0 = e0_new
            predicted = np.einsum("nb,nb->b", y1w, z_new.real)
            predicted += y10 * e0
            forces[slot] = newton(predicted, k)
            f_row = forces[slot]
            z = z_new
            slot += 1
        flush(start, slot)
    return peaks.result(), newton.failed


#: a group of members sharing system and step takes the chunked path from this size (smaller groups are pooled
#: into elementwise blocks: the chunked path's per-step cost is a vector Newton whatever the group's size)
BATCH_MIN_CHUNKED = 32


def _batch_steps(scenarios, dt) -> np.ndarray:
    steps = np.array(np.broadcast_to(np.asarray(dt, float), (len(scenarios),)), float)
    if not np.all(np.isfinite(steps) & (steps > 0)):
        raise SettingsError("fem batch: every time step must be finite and > 0")
    return steps


def _solve_batch(scenarios, n_elements: int, steps: np.ndarray, record: str, channels: np.ndarray):
    """Run the members; yields ``(indices, result, h, failed)`` per block, the block's result as ``_Peaks.result``,
    and ``(index, solve_fem dict or None, None, error)`` for a member run alone."""
    members_all = _Members.of(scenarios, steps)
    cache: dict = {}
    groups: dict = {}
    singles = []
    for i, scn in enumerate(scenarios):
        if batch_supported(scn):
            singles.append(i)
            continue
        key = _system_key(scn, n_elements)
        if key not in cache:
            cache[key] = _modes(scn, n_elements)
        groups.setdefault((key, float(members_all.h[i])), []).append(i)
    pooled = []
    for (key, h), idx in groups.items():
        if len(idx) < BATCH_MIN_CHUNKED:
            pooled += idx
            continue
        idx.sort(key=lambda i: -members_all.n_steps[i])  # similar windows in one block
        for start in range(0, len(idx), BATCH_BLOCK):
            block = np.array(idx[start:start + BATCH_BLOCK])
            members = _Members.of([scenarios[i] for i in block], steps[block])
            result, failed = _run_chunked(cache[key], h, members, record, channels)
            yield block, result, members.h, failed
    pooled.sort(key=lambda i: -members_all.n_steps[i])
    for start in range(0, len(pooled), BATCH_BLOCK_ELEMENTWISE):
        block = np.array(pooled[start:start + BATCH_BLOCK_ELEMENTWISE])
        members = _Members.of([scenarios[i] for i in block], steps[block])
        modes_list = [cache[_system_key(scenarios[i], n_elements)] for i in block]
        result, failed = _run_elementwise(modes_list, members, record, channels)
        yield block, result, members.h, failed
    for i in singles:
        try:
            yield i, solve_fem(scenarios[i], n_elements, steps[i]), None, ""
        except EngineFailure as exc:
            yield i, None, None, str(exc)


def _member_error(newton_failed: bool, finite: bool) -> str:
    if newton_failed:  # unreachable (_bracketed_root cannot fail on a finite bracket), kept for the record's sake
        return "fem: the bracketed cushion solve failed"
    return "" if finite else "fem: result holds NaN or inf (diverged)"


def _channel_indices(channels) -> np.ndarray:
    names = BATCH_CHANNELS if channels is None else tuple(channels)
    unknown = [c for c in names if c not in BATCH_CHANNELS]
    if unknown or not names:
        raise SettingsError(f"fem batch: channels must be among {', '.join(BATCH_CHANNELS)}, got {list(names)}")
    return np.array([BATCH_CHANNELS.index(c) for c in names])


def solve_fem_batch(scenarios, n_elements: int, dt, channels=None) -> list[dict[str, np.ndarray]]:
    """``solve_fem(scenario, n_elements, dt)`` (modal integrator) of every scenario, run together.

    ``dt``: one step for all, or one per scenario.  The members share only ``n_elements``: each may have its own
    main-body mass, beam, coupling, cushion (k0, e, contact law), drop (height, gravity, duration) and step.  Members
    with the same linear system (beam, main-body mass, coupling) and step are stepped in chunks by matrix products
    (the fast path: a sweep over drop heights, cushions, contact laws or gravity); the others elementwise, one step
    at a time; a member this scheme does not cover (:func:`batch_supported`: a measured cushion curve, a viscous
    cushion, beam damping) is run by ``solve_fem`` alone.  Each returned dict holds ``time``, the channels
    (``channels``: names, default all five), equal to the single run's to round-off, and ``error`` ("" or why the
    member failed; its channels are then NaN).  Memory: 8 bytes per sample, channel and member; use
    :func:`fem_batch_peaks` for many members.
    """
    scenarios = list(scenarios)
    which = _channel_indices(channels)
    names = [BATCH_CHANNELS[c] for c in which]
    steps = _batch_steps(scenarios, dt)
    out: list = [None] * len(scenarios)
    for where, result, h, failed in _solve_batch(scenarios, n_elements, steps, "channels", which):
        if h is None:  # run alone
            n_j = max(1, int(round(scenarios[where].drop.duration / steps[where])))
            member = {"time": np.arange(n_j + 1) * (scenarios[where].drop.duration / n_j)}
            finite = result is not None and all(np.all(np.isfinite(result[c])) for c in names)
            for c in names:
                member[c] = result[c] if finite else np.full(n_j + 1, np.nan)
            member["error"] = failed or _member_error(False, finite)
            out[where] = member
            continue
        for j, i in enumerate(where):
            n_j = max(1, int(round(scenarios[i].drop.duration / h[j])))
            values = result[j, :, :n_j + 1]
            error = _member_error(bool(failed[j]), bool(np.all(np.isfinite(values))))
            member = {"time": np.arange(n_j + 1) * h[j]}
            for c, name in enumerate(names):
                member[name] = np.full(n_j + 1, np.nan) if error else values[c].copy()
            member["error"] = error
            out[i] = member
    return out


def fem_batch_peaks(scenarios, n_elements: int, dt, channels=None) -> dict:
    """The peaks of :func:`solve_fem_batch` without keeping the histories (memory per member: a few numbers).

    Returns ``channels`` (the names, default all five), ``value`` and ``time`` (members x channels): each channel's
    signed largest-|value| sample and its time, as ``TimeHistory.peak`` (NaN where a member failed), ``dt_used``
    (members,), ``rebound_time`` (members,: the first sample after contact with y1 <= 0, as
    ``metrics.zero_crossings``; inf if none, NaN unless main_disp is among the channels) and ``error`` (list of
    str, "" for success).
    """
    scenarios = list(scenarios)
    which = _channel_indices(channels)
    names = [BATCH_CHANNELS[c] for c in which]
    steps = _batch_steps(scenarios, dt)
    count = len(scenarios)
    value = np.full((count, which.size), np.nan)
    when = np.full((count, which.size), np.nan)
    used = np.full(count, np.nan)
    rebound = np.full(count, np.nan)
    errors = [""] * count
    for where, result, h, failed in _solve_batch(scenarios, n_elements, steps, "peaks", which):
        if h is None:  # run alone
            if result is None:
                errors[where] = failed
                continue
            t = result["time"]
            used[where] = t[1] - t[0]
            for c, name in enumerate(names):
                i = int(np.argmax(np.abs(result[name])))
                value[where, c], when[where, c] = result[name][i], t[i]
            if "main_disp" in names:
                below = np.flatnonzero(result["main_disp"][1:] <= 0.0)
                rebound[where] = t[below[0] + 1] if below.size else np.inf
            if not np.all(np.isfinite(value[where])):
                value[where], when[where], errors[where] = np.nan, np.nan, _member_error(False, False)
            continue
        best_val, best_idx, first_out = result
        used[where] = h
        if "main_disp" in names:
            rebound[where] = np.where(first_out >= 0, first_out * h, np.inf)
        bad = failed | ~np.all(np.isfinite(best_val), axis=1)
        value[where] = np.where(bad[:, None], np.nan, best_val)
        when[where] = np.where(bad[:, None], np.nan, best_idx * h[:, None])
        for j, i in enumerate(where):
            errors[i] = _member_error(bool(failed[j]), not bad[j] or bool(failed[j]))
    return {"channels": names, "value": value, "time": when, "dt_used": used, "rebound_time": rebound,
            "error": errors}


# ============================================================================================== end of batched modal stepping
