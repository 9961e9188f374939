"""fem-nl: geometrically exact (large-rotation) reference of the drop test, absolute nodal coordinates.

Linear fem is wrong at large deflection (tip deflection ~10 % of L); this in-house large-rotation reference,
independent of the simulators, reduces to fem at small amplitude.

Rod.  Planar extensible Kirchhoff (Euler-Bernoulli) rod of cubic ANCF elements (Hermite interpolation of the
position field, as Exudyn's ANCFCable2D; own code): per node the position ``(x, y)`` and the slope
``r' = (x', y')``.  Strain energy over the reference arc length ``U = int 1/2 EA eps^2 + 1/2 EI kappa^2 ds``,
``eps = |r'| - 1``, exact curvature ``kappa = (r' x r'') / |r'|^3``; force and tangent are its analytic
derivatives (tests: finite differences), vectorised over elements and Gauss points (the time loop's force is
complex arithmetic on x + i y: one matrix product in, one out).  Quadrature per element: 4 Gauss points for
bending (exact for its degree-6 small-rotation integrand; 5 change the 70-degree elastica by 1e-10) and 2 for
the axial term, 3 in the tip element (see Clamp).  Deviation, measured: 2 points is *reduced* integration of
the axial energy, the classical cure of this element's membrane locking.  On the slender elastica (EA L^2 / EI
= 1e8, 70 degrees, 16 elements) 3 points everywhere (exact at small strain) lock, tip_x error 6.8e-4 (1.1e-4 at
32 elements); the rule used gives 2.0e-7 and converges at 4th order.  The undeformed tangent's transverse block
and the mass are fem's Hermite matrices either way (x and y decouple there).

Coordinates.  Relative to the main body: the nodal coordinates ``u`` are measured in a frame translating with the
body (it only translates vertically; y downward positive, as y1) from the straight state ``(x_i, 0, 1, 0)``;
unknowns ``q = [y1, u_free]``.  The kinetic energy ``1/2 m1 y1_t^2 + 1/2 (u_t + y1_t E)^T M (u_t + y1_t E)``
(E = 1 on every node's y) gives the constant mass ``[[m1 + E^T M E, (M E)^T], [M E, M]]`` (two-way); one-way
keeps ``m1`` alone in row 0 (M^-1 K0 stays block diagonal, its real spectrum found by ``eig``; y1 is then the
lone Duffing oscillator, equal to fem's).  ``M`` is the consistent ``rho A int S^T S ds``, the tip mass on the
last node's x and y.

Clamp: the root's position (0, 0) and its slope's direction (``y'(0) = 0``, the body's axis) are held; the
slope's length ``x'(0)``, the root's stretch, is a coordinate (``q = [y1, x'(0), node 1 ..]``).  The rod's
stretch is algebraic (the energy has no ``lam'``): ``lam = (EA + N) / (EA - m^2 / EI)`` with N the axial force
and ``m = EI kappa / lam`` (tests/test_fem_nl.py, ``extensible_elastica``), so at the root, where the moment is
largest, ``lam(0) > 1``.  Holding the slope at (1, 0), as this solver did, contradicted it and made the static
error first order in the mesh (EA L^2 / EI = 100, P L^2 / EI = 5, against shooting: tip_x 2.8e-3 / 1.4e-3 /
6.8e-4 at 16 / 32 / 64 elements); now it is fourth order (6.5e-6 at 16, observed 3.95-3.98 over 8-64; 2.2e-6
at 16 against 1.4e-5 held at EA L^2 / EI = 1e4, the shipped beams' range).  A free ``x'(0)`` with 2 axial
points in every element leaves one zero-energy mode: every nodal slope stretched alike at fixed nodal
positions (its strain is each element's bubble ``1 - 6 xi + 6 xi^2``, zero at both Gauss points), held only
by the bending's ``|r'|^-3`` (~ EI kappa^2, nothing at the straight state).  Measured: in the aluminium drop it
wandered to nodal stretches of 1e-2, moved the peaks by up to 5e-4 and broke their convergence in time.  So
the tip element integrates its axial energy exactly (3 points): 2n + 1 axial samples for the 2n + 1 axial
coordinates, no zero mode (the axial spectrum is the held clamp's to 2 %), and next to no locking there, where
the moment vanishes at the free end.

Integrator.  As fem's "modal" one: ``f_int(u) = K0 u + g(u)``, K0 the undeformed tangent; the modes of
``(M, K0)`` are stepped exactly with the load ``p = -F e0 - g(u) (+ g M e0)`` linear over the step (first-order
hold, implicit in ``p_{k+1}``).  Deviation, measured: with every mode stepped so the scheme is unstable at large
deflection, because g carries the rotated axial stiffness (entries ~ EA theta): at the largest deflection of
the 0.5 kg tip case the spectral radius of the linearised step is 1.12 (16 elements) and 2.49 (32), 1.08 / 1.34
in the aluminium case, and Newton fails at t = 19 ms.  (Holding g at its step average instead is stable but
rings the unresolved modes: tip-acceleration noise at 64 elements; re-linearising K0 needs a rotation threshold
that shrinks with the mesh, 8e-3 rad at 32 elements.)  So the modes the step cannot resolve, ``omega h > pi``
(fewer than two steps per period), follow the remainder quasi-statically, ``eta = zeta + pi_g / omega^2``,
while their response to the cushion force and gravity stays exact (``zeta``).  Then the spectral radius is 1
(to 1e-7) at 8, 16 and 32 elements, steps h/2 to 4h, in both cases; the error is O((omega_load h / pi)^2).
At small amplitude g -> 0 and the step is fem's (peaks equal to 2e-8).  Formal order 2 in time (measured
2.02 / 2.13 / 2.03 on the aluminium peaks), 4 in the mesh (3.71 / 3.53 / 3.86 from 2 to 8 elements, 0.5 kg
tip: pre-asymptotic as the static rod of its EA L^2 / EI = 4.4e3 is, 3.1 / 3.5 / 3.8 / 3.95 from 4 to 64).
Accelerations are the step map's (``pi - omega^2 eta`` for resolved modes, ``pi_c - omega^2 zeta`` for the
others): tip_rel_acc is computed directly, not as a difference of absolute accelerations.

Newton.  The unknown is the new step's load p (q = q_pred + C p and the carried rates v = v_pred + C_v p follow
it): modified Newton on ``L(p) - p = 0``, Jacobian ``I - dL/dp``, on the beam rows ``(K0 - K_T(u)) (C + beta
C_v)``, on the cushion's ``-k_cushion C[0]`` (zero while a unilateral cushion does not push; a viscous one also
follows the beam's load through its rate), inverted once and refreshed when an iteration contracts by less
than 0.5 (0.1 refreshed 4x as often for more work: 0.5 kg tip 2500 vs 557 refreshes), guess from the load
extrapolated quadratically.  Without beam damping the iterates are those of Newton on q (``C J_p^-1 = J_q^-1
C``).  With it, iterating q with the rates of the last iterate's load stalled (not converged in 25 iterations)
on the damped large-deflection drops tried (aluminium with zeta = 5 % and a viscous unilateral cushion, 0.5 kg
tip with zeta = 5 %) at the default step and at 10-100 x it; the load iterate carries its own rates and the
damping's ``beta (K0 - K_T) C_v`` is in the Jacobian, and they converge.  Converged when the correction of q,
scaled per group (y1; beam positions over L and slopes), is below ``rtol`` times the group's state plus its
change over the step, or, once the iteration stops contracting, within ``ROUNDOFF_MARGIN`` of its own rounding
level, measured then (one more evaluation): the change of the correction when the load moves by its rounding
level ``eps (|K0| |u| + beta |K0| |u_t|)`` (the beam load is a difference of large terms).  So the test is
reached under any summation order and any ``rtol``: with ``rtol`` = 0 every scenario tried converges (5-8
evaluations per step, peaks within 6e-9 of ``rtol`` = 1e-13), where the fixed test failed at 1e-16 on each of
them (the damped drop stalled at 5.8e-15).  Safeguards: a trial that does not reduce the correction, or whose
load is not finite, is retried from its base with a fresh Jacobian, then halved along that direction down to
``MIN_STEP_LENGTH``.  EngineFailure only then (a fresh Jacobian's direction that reduces nothing: the Jacobian
is singular there, no solution near the predictor), for a non-finite load at the predictor, or after
``MAX_NEWTON_ITERATIONS`` (each iteration halves the correction, refreshes the Jacobian or backtracks).
``rtol`` = min(1e-10, 1e-6 / steps): the per-step errors add up, 1e-10 at the 97 000 steps of 32 elements and
dt / 8 moved the aluminium tip_rel_acc peak by 3.8e-5, the budget holds it to 3e-6; at the defaults (~1e4
steps, 1e-10, one force evaluation per step at small deflection) the peaks are within 1.2e-6 of rtol = 1e-13,
which costs twice the evaluations (as the budget does on the 0.8 s physical drop: 2 evaluations per step).

Root stress.  The reaction of the clamped ``y'(0)``: ``lambda = (M a_abs + f - g M E)`` at that row (f: internal
and damping forces; a_abs = relative accelerations + y1_tt E), the generalised force conjugate to the held
slope.  A rotation ``delta theta = (x' delta y' - y' delta x') / |r'|^2 = delta y' / x'`` at ``y' = 0``, so the
moment is exactly ``M = lambda x'(0)`` with the free root stretch ``x'(0)`` (its own reaction is zero);
rotational invariance of U makes the static reaction the exact moment of the dead load, ``-P x_tip`` (checked
to 1e-13).  ``sigma = M c / I``
(c the outer-fibre distance), fem's sign (``-E c y2_xx(0)`` at small amplitude; fem's reaction to 4e-9).

Scenario features.  Sections: A, I and the fibre distance follow the scenario's section.  Measured cushion
curves: the elastic law is the scenario's (PCHIP) curve, probed linearly continued during the iterations; the
end of the table is checked on the solution (CushionRangeError).  Viscous cushion: the new step's y1_t is
affine in its load, so the force solves a linear equation exactly; contact begins at t = 0 moving in at v0, so
the damper pushes c v0 at once and the first step's hold starts from that right limit (fem takes F(0) = 0, a
first-order error: its default step is 1.5e-4 off on the damped drop's peaks; fem-nl 3e-7).  Beam damping:
Kelvin-Voigt on the material strain rates, section forces ``EA (eps + beta eps_t)``, ``EI (kappa + beta
kappa_t)`` with fem's ``beta = 2 zeta / omega_1`` (objective, and fem's ``beta K0 u_t`` at small amplitude); the
linear part ``beta K0 u_t`` is in the exact damped modal step (a Van Loan matrix exponential per mode, scaled),
the rest in the remainder with the carried rates of the new step (not those of the quasi-static offsets, which
fed back at 1 / (omega^2 h) stall Newton).

Defaults: ``DEFAULT_ELEMENTS`` = 16, ``auto_time_step`` = min(T1 / 1000, T_main / 10000), half fem's step.
Evidence: the three peaks at the defaults against 32 elements and dt / 8 (relative), wall time of one drop
(single thread, 2-core machine, best of 2; other jobs shared it).  The tip acceleration of damped_drop peaks
0.2 ms after the damper's jump at contact, so its sampled value moves with the step (4e-5 at the default,
1e-10 below it):

======================  ======  ========  ========  ========  ======
case                    dt us   disp      acc       stress    wall s
======================  ======  ========  ========  ========  ======
hao_chen_2015           5.11    1.4e-07   4.1e-05   9.6e-09   0.57
tip_mass_10g            3.98    1.3e-07   2.7e-05   7.6e-08   0.75
tip_mass_30g            6.04    2.0e-07   4.5e-06   1.4e-07   0.50
tip_mass_40g            6.38    2.9e-07   1.1e-05   2.2e-07   0.49
cushion_e_216           4.89    2.8e-07   9.1e-07   3.5e-07   0.61
cushion_e_500           3.98    5.2e-07   5.0e-06   4.4e-07   0.77
cushion_e_1000          3.35    3.1e-07   3.9e-07   2.8e-07   0.92
unilateral_baseline     5.11    1.4e-07   2.7e-05   9.4e-08   0.57
unilateral_e_1000       3.35    3.1e-07   3.9e-07   2.8e-07   0.92
physical_drop (0.8 s)   5.11    1.7e-07   2.0e-05   2.2e-07   17.6
damped_drop             5.11    2.9e-07   4.2e-05   2.5e-07   0.82
tabulated_cushion       5.11    4.9e-07   2.9e-05   2.4e-06   1.37
rectangular_strip       6.38    1.4e-06   2.1e-05   2.9e-06   0.86
large_deflection (Al)   4.12    1.9e-05   4.8e-05   2.3e-05   1.39
tip mass 0.5 kg         6.38    2.1e-07   8.2e-07   1.2e-06   1.22
no tip mass             2.36    3.2e-08   8.9e-04   2.9e-07   1.24
======================  ======  ========  ========  ========  ======

fem's step would leave 1.8e-4 on the aluminium tip_rel_acc (second order: the remainder's hold), hence half of
it.  16 elements: the mesh error is below 5e-5 everywhere (64 elements at the default step move the 0.5 kg tip
and aluminium peaks by < 1e-6), except the tip acceleration without a tip mass, carried by the high modes: it
scatters by +-4e-4 with the mesh in fem too, at every mesh from 16 to 96 elements (8.9e-4 between 16 and 32):
no affordable mesh meets 1e-4 there; fem-nl equals fem there to 1e-6.

Geometric effect (fem-nl / fem - 1 on tip_rel_disp / tip_rel_acc / root_stress, fem at its defaults): baseline
-1.6e-5 / -4.8e-5 / -9.4e-6 (tip deflection 0.4 % of L); shipped cubic-cushion scenarios down to -8e-5 /
-3.2e-4 / -4.8e-5 (the acceleration's difference grows over the window: amplitude-dependent frequencies shift
the phase of mode 2); tip mass 0.5 kg (w/L = 0.111, (w/L)^2 / 3 = 0.41 %) -0.71 % / -0.80 % / -0.36 %; aluminium
(large_deflection, w/L = 0.101) -0.17 % / -0.30 % / +0.08 %; rectangular_strip (w/L = 0.067) -0.32 % / -0.68 %
/ -0.16 %.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import as_strided
from scipy import linalg

from ..errors import EngineFailure
from . import modes as modal
from .common import gauss_points, hermite, modal_step, rayleigh_beta

#: Gauss points per element for the axial energy: 2 (reduced) cures membrane locking (see the docstring)
AXIAL_GAUSS_POINTS = 2
#: ... except the tip element, integrated exactly (3 points): it fixes the stretch of the nodal slopes, which the
#: reduced rule leaves free once the clamp leaves the root's stretch free (see the docstring)
TIP_AXIAL_GAUSS_POINTS = 3
#: Gauss points per element for the bending energy: exact for the degree-6 small-rotation integrand
BENDING_GAUSS_POINTS = 4
#: modes with omega h above this are unresolved (fewer than two steps per period): they follow the geometric
#: remainder quasi-statically (their linear response stays exact); pi is the Nyquist limit
RESOLVED_PHASE = math.pi
#: Newton: scaled correction relative to the state plus its change over the step, at most NEWTON_RTOL and at most
#: NEWTON_BUDGET / steps (the per-step errors add up over a run: see the docstring), and the iteration cap
NEWTON_RTOL = 1e-10
NEWTON_BUDGET = 1e-6
MAX_NEWTON_ITERATIONS = 50
#: a frozen Jacobian is refreshed when one iteration shrinks the correction by less than this factor
JACOBIAN_CONTRACTION = 0.5
#: a correction within this factor of its own rounding-error level (measured: the change of the correction when
#: the state, or the load, moves by its rounding level) is converged, whatever the tolerance: the test is reachable
#: under round-off
ROUNDOFF_MARGIN = 8.0
#: backtracking along a fresh Newton direction halves the step down to this before it declares no solution
MIN_STEP_LENGTH = 2.0**-10
#: defaults (measured, see the docstring): elements, and steps per first beam period / main-body period
DEFAULT_ELEMENTS = 16
STEPS_PER_BEAM_PERIOD = 1000
STEPS_PER_MAIN_PERIOD = 10000
#: a prescribed pulse is resolved by this many steps over its duration (twice fem's STEPS_PER_PULSE, as for the
#: periods above)
STEPS_PER_PULSE = 400

_NODE_DOFS = 4  #: per node (x, y, x', y'), node-major
#: the clamp holds the root's position (0, 0) and its slope's direction, y'(0) = 0; the slope's length x'(0), the
#: root's axial stretch, is free
_HELD = (0, 1, 3)
_ROOT_STRETCH = 2  #: index of x'(0)
_ROOT_SLOPE_Y = 3  #: index of y'(0): its reaction is the root moment


class Rod:
    """Planar extensible Kirchhoff rod of cubic ANCF elements (Hermite position field), clamped-free.

    The state is the displacement ``u`` of all ``4 (n + 1)`` nodal coordinates ``(x, y, x', y')`` from the
    straight reference ``(x_i, 0, 1, 0)``; arrays may carry leading (e.g. time) dimensions.
    Strain energy ``U = int 1/2 EA eps^2 + 1/2 EI kappa^2 ds`` over the reference arc length, with
    ``eps = |r'| - 1`` and the curvature ``kappa = (r' x r'') / |r'|^3``.
    """

    def __init__(self, length: float, bending_stiffness: float, axial_stiffness: float, n_elements: int,
                 axial_points: int = AXIAL_GAUSS_POINTS, bending_points: int = BENDING_GAUSS_POINTS,
                 tip_axial_points: int = TIP_AXIAL_GAUSS_POINTS):
        self.n = int(n_elements)
        self.length = float(length)
        self.l = self.length / self.n
        self.ei, self.ea = float(bending_stiffness), float(axial_stiffness)
        # axial points: the union of the interior elements' rule and the tip element's, each element weighting
        # only its own (a zero weight elsewhere keeps one vectorised path)
        xa, wa = gauss_points(axial_points)
        weights = np.tile(wa, (self.n, 1))
        if tip_axial_points != axial_points:
            xt, wt = gauss_points(tip_axial_points)
            xa = np.r_[xa, xt]
            weights = np.hstack([weights, np.zeros((self.n, xt.size))])
            weights[-1] = np.r_[np.zeros(wa.size), wt]
        xb, wb = gauss_points(bending_points)
        _, a1, _ = hermite(xa, self.l)
        _, b1, b2 = hermite(xb, self.l)
        self._a1, self._b1, self._b2 = a1, b1, b2
        self._na, self._nb = xa.size, bending_points
        #: axial quadrature weights per element and point on [0, 1], (n, points); the axial points are ``axial_xi``
        self.axial_weights, self.axial_xi = weights, xa
        # stiffness and element length (ds = l dxi) folded into the weights
        self._wa = self.ea * self.l * weights
        self._wb = self.ei * self.l * wb
        # one matrix from the element's 8 coordinates to every derivative needed: columns [x-parts | y-parts]
        # of r' at the axial points, r' at the bending points, r'' at the bending points
        deriv = np.vstack([a1, b1, b2])
        self._g = g = deriv.shape[0]
        b = np.zeros((8, 2 * g))
        b[0::2, :g] = deriv.T
        b[1::2, g:] = deriv.T
        self._b = b
        self._deriv, self._deriv_t = deriv.astype(complex), np.ascontiguousarray(deriv.T).astype(complex)

    @property
    def n_dofs(self) -> int:
        """Number of nodal coordinates, clamped ones included."""
        return _NODE_DOFS * (self.n + 1)

    @property
    def free(self) -> np.ndarray:
        """Indices of the coordinates the clamp leaves free: x'(0) and every other node's four."""
        return np.setdiff1d(np.arange(self.n_dofs), _HELD)

    def _element_view(self, u: np.ndarray) -> np.ndarray:
        """The 8 coordinates of every element, (..., n, 8), as an overlapping view (no copy)."""
        u = np.ascontiguousarray(u, dtype=float)
        item = u.itemsize
        return as_strided(u, shape=u.shape[:-1] + (self.n, 8),
                          strides=u.strides[:-1] + (_NODE_DOFS * item, item), writeable=False)

    def _derivatives(self, u):
        """x and y parts of r' - (1, 0) at the axial points, r' - (1, 0) and r'' at the bending points."""
        d = self._element_view(u) @ self._b
        na, nb, g = self._na, self._nb, self._g
        return (d[..., :na], d[..., g:g + na], d[..., na:na + nb], d[..., g + na:g + na + nb],
                d[..., na + nb:g], d[..., g + na + nb:])

    def strains(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Axial strain at the axial Gauss points and curvature at the bending ones, (..., n, points) each."""
        dx, dy, ax, ay, bx, by = self._derivatives(u)
        s = dx * (2 + dx) + dy * dy
        ax = 1 + ax
        return s / (np.sqrt(1 + s) + 1), (ax * by - ay * bx) / (ax * ax + ay * ay) ** 1.5

    def energy(self, u: np.ndarray) -> np.ndarray:
        """Strain energy U(u)."""
        dx, dy, ax, ay, bx, by = self._derivatives(u)
        s = dx * (2 + dx) + dy * dy  # |r'|^2 - 1, free of cancellation at small strain
        eps = s / (np.sqrt(1 + s) + 1)
        ax = 1 + ax
        r2 = ax * ax + ay * ay
        c = ax * by - ay * bx
        return 0.5 * (np.einsum("...eg,eg->...", eps * eps, self._wa)
                      + np.einsum("...eg,g->...", c * c / (r2 * r2 * r2), self._wb))

    def force(self, u: np.ndarray, rate: np.ndarray | None = None, beta: float = 0.0) -> np.ndarray:
        """Internal force dU/du, plus Kelvin-Voigt damping if ``beta`` > 0 (``rate`` = du/dt).

        Damping acts on the material strain rates: the section forces are ``EA (eps + beta eps_t)`` and
        ``EI (kappa + beta kappa_t)``, so it is objective and equals ``beta K0 u_t`` at small amplitude (fem's
        stiffness-proportional damping).
        """
        u = np.ascontiguousarray(u, dtype=float)
        # one 2-D product for a whole history (a stacked matmul over the overlapping view is ~20x slower)
        view = np.ascontiguousarray(self._complex_view(u)).reshape(-1, 4)
        rate_view = None
        if beta:
            rate_view = np.ascontiguousarray(self._complex_view(np.ascontiguousarray(rate, dtype=float)))
            rate_view = rate_view.reshape(-1, 4)
        weights = np.tile(self._wa, (view.shape[0] // self.n, 1))  # the elements of every state, stacked
        nodes = self._element_forces(view, rate_view, beta, weights).reshape(u.shape[:-1] + (self.n, 4))
        f = np.zeros(u.shape[:-1] + (self.n + 1, 2), dtype=complex)
        f[..., :-1, :] = nodes[..., :2]
        f[..., 1:, :] += nodes[..., 2:]
        return f.view(float).reshape(u.shape)

    def _complex_view(self, u: np.ndarray) -> np.ndarray:
        """Element nodal vectors as complex numbers x + i y, (..., n, 4): ``r_a, r'_a, r_b, r'_b`` (no copy)."""
        c = u.view(np.complex128)
        item = c.itemsize
        return as_strided(c, shape=c.shape[:-1] + (self.n, 4), strides=c.strides[:-1] + (2 * item, item),
                          writeable=False)

    def _element_forces(self, view: np.ndarray, rate_view: np.ndarray | None = None, beta: float = 0.0,
                        axial_weights: np.ndarray | None = None) -> np.ndarray:
        """Element forces on ``r_a, r'_a, r_b, r'_b`` (complex, (..., n, 4)) from the element view.

        ``axial_weights`` (EA l w per element and axial point, broadcast against the view's elements) default to
        every element's own.

        The hot path: planar vectors as complex numbers, so r' x r'' = Im(conj(r') r''), a.b = Re(conj(a) b),
        and the 90-degree turns in dc/dr' = -i r'', dc/dr'' = i r' are products by -i and i; one matrix
        product in, one out.
        """
        d = view @ self._deriv_t
        na, nb = self._na, self._nb
        wa = self._wa if axial_weights is None else axial_weights
        da = d[..., :na]  # r' - (1, 0) at the axial points
        r1 = d[..., na:na + nb] + 1.0  # r' at the bending points
        r2 = d[..., na + nb:]  # r''
        # |r'|^2 - 1 and eps from the displacement derivative: no cancellation at small strain (|r'| - 1
        # from |r'| would quantise the axial force at EA * 1e-16 and stall Newton's relative test)
        s = 2.0 * da.real + (da.real * da.real + da.imag * da.imag)
        rho = np.sqrt(1.0 + s)
        ra = da + 1.0
        c = (r1.conj() * r2).imag  # r' x r''
        s1 = r1.real * r1.real + r1.imag * r1.imag  # |r'|^2
        if not beta:
            f_axial = (wa * s / ((rho + 1.0) * rho)) * ra  # dU/dr' = EA eps r' / |r'|
            k = self._wb * c / (s1 * s1 * s1)  # EI c / |r'|^6
            ik = 1j * k
            # dU/dr' = EI c (-i r'') / |r'|^6 - 3 EI c^2 r' / |r'|^8,  dU/dr'' = EI c (i r') / |r'|^6
            gen = np.concatenate([f_axial, -(ik * r2 + (3.0 * k * c / s1) * r1), ik * r1], axis=-1)
            return gen @ self._deriv
        dv = rate_view @ self._deriv_t
        # axial: N = EA (eps + beta eps_t), eps_t = r'.r'_t / |r'|; force N r' / |r'|
        eps = s / (rho + 1.0)
        eps_t = (ra.conj() * dv[..., :na]).real / rho
        f_axial = (wa * (eps + beta * eps_t) / rho) * ra
        # bending: M = EI (kappa + beta kappa_t), kappa = c / |r'|^3; forces M dkappa/dr', M dkappa/dr''
        inv3 = 1.0 / (s1 * np.sqrt(s1))
        kr1 = -1j * r2 * inv3 - (3.0 * c * inv3 / s1) * r1  # dkappa/dr'
        kr2 = 1j * r1 * inv3  # dkappa/dr''
        kappa_t = (kr1.conj() * dv[..., na:na + nb]).real + (kr2.conj() * dv[..., na + nb:]).real
        moment = self._wb * (c * inv3 + beta * kappa_t)
        gen = np.concatenate([f_axial, moment * kr1, moment * kr2], axis=-1)
        return gen @ self._deriv

    def root_slope_force(self, u: np.ndarray, rate: np.ndarray | None = None, beta: float = 0.0) -> np.ndarray:
        """Internal (and damping) force on the root slope ``(x'(0), y'(0))`` as x + i y: the first element's."""
        first = np.ascontiguousarray(self._complex_view(np.ascontiguousarray(u, dtype=float))[..., 0, :])
        first_rate = None
        if beta:
            first_rate = np.ascontiguousarray(
                self._complex_view(np.ascontiguousarray(rate, dtype=float))[..., 0, :])
        return self._element_forces(first, first_rate, beta, self._wa[0])[..., 1]

    def force_kernel(self, beta: float = 0.0):
        """Buffers ``u`` (and ``u_t``) and a function returning the free part of the internal (+ damping)
        force: the time loop's fast path (views of the buffers and the output are allocated once)."""
        u, rate = np.zeros(self.n_dofs), np.zeros(self.n_dofs)
        view, rate_view = self._complex_view(u), self._complex_view(rate)
        nodes = np.zeros((self.n + 1, 2), dtype=complex)
        flat = nodes.view(float).reshape(-1)
        free = self.free
        out = np.empty(free.size)

        def free_force() -> np.ndarray:
            fe = self._element_forces(view, rate_view, beta)
            nodes[:-1] = fe[:, :2]
            nodes[-1] = fe[-1, 2:]
            nodes[1:-1] += fe[:-1, 2:]
            return np.take(flat, free, out=out)

        return u, rate, free_force

    def tangent(self, u: np.ndarray) -> np.ndarray:
        """Tangent stiffness d2U/du2 of one state (dense, symmetric)."""
        ue = self._element_view(u).reshape(self.n, 4, 2)
        eye = np.eye(2)
        out = lambda x, y: x[..., :, None] * y[..., None, :]
        unit = np.array([1.0, 0.0])
        # axial: d2/dr'2 of 1/2 EA (|r'| - 1)^2 = EA [(1 - 1/|r'|) I + r' r'^T / |r'|^3]
        a = self._a1 @ ue + unit
        rho = np.sqrt(np.sum(a * a, axis=-1))
        haa = self._wa[..., None, None] * ((1 - 1 / rho)[..., None, None] * eye
                                           + out(a, a) / rho[..., None, None]**3)
        ke = np.einsum("gi,gj,egab->eiajb", self._a1, self._a1, haa)
        # bending: 1/2 EI c^2 phi with c = r' x r'', phi = |r'|^-6
        a = self._b1 @ ue + unit
        b = self._b2 @ ue
        ax, ay, bx, by = a[..., 0], a[..., 1], b[..., 0], b[..., 1]
        c = ax * by - ay * bx
        r2 = ax * ax + ay * ay
        phi = 1 / r2**3
        ga = np.stack([by, -bx], axis=-1)  # dc/dr'
        gb = np.stack([-ay, ax], axis=-1)  # dc/dr''
        pa = (-6 * phi / r2)[..., None] * a  # dphi/dr'
        paa = (-6 * phi / r2)[..., None, None] * eye + (48 * phi / r2**2)[..., None, None] * out(a, a)
        cross = np.array([[0.0, 1.0], [-1.0, 0.0]])  # d2c / dr' dr''
        cc = c[..., None, None]
        w = self._wb[:, None, None]
        haa = w * (phi[..., None, None] * out(ga, ga) + cc * (out(ga, pa) + out(pa, ga)) + 0.5 * cc**2 * paa)
        hab = w * (phi[..., None, None] * out(ga, gb) + (c * phi)[..., None, None] * cross + cc * out(pa, gb))
        hbb = w * phi[..., None, None] * out(gb, gb)
        ke = (ke + np.einsum("gi,gj,egab->eiajb", self._b1, self._b1, haa)
              + np.einsum("gi,gj,egab->eiajb", self._b1, self._b2, hab)
              + np.einsum("gi,gj,egba->eiajb", self._b2, self._b1, hab)
              + np.einsum("gi,gj,egab->eiajb", self._b2, self._b2, hbb))
        return self._assemble_matrix(ke.reshape(self.n, 8, 8))

    def _assemble_matrix(self, ke: np.ndarray) -> np.ndarray:
        """Sum element matrices (n, 8, 8) into the dense global matrix (block tridiagonal by nodes)."""
        n = self.n
        diag = np.zeros((n + 1, 4, 4))
        diag[:-1] += ke[:, :4, :4]
        diag[1:] += ke[:, 4:, 4:]
        full = np.zeros((n + 1, 4, n + 1, 4))
        i, j = np.arange(n + 1), np.arange(n)
        full[i, :, i, :] = diag
        full[j, :, j + 1, :] = ke[:, :4, 4:]
        full[j + 1, :, j, :] = ke[:, 4:, :4]
        return full.reshape(self.n_dofs, self.n_dofs)

    def mass(self, mass_per_length: float, tip_mass: float = 0.0) -> np.ndarray:
        """Consistent mass ``rho A int S^T S ds`` (constant), tip point mass on the last node's x and y."""
        xi, w = gauss_points(4)  # h_i h_j has degree 6: exact
        h, _, _ = hermite(xi, self.l)
        m_el = mass_per_length * self.l * np.einsum("g,gi,gj->ij", w, h, h)
        mass = self._assemble_matrix(np.broadcast_to(np.kron(m_el, np.eye(2)), (self.n, 8, 8)))
        mass[-4, -4] += tip_mass
        mass[-3, -3] += tip_mass
        return mass


def _scaled_max(x: np.ndarray, length: float) -> float:
    """Largest nodal displacement / length or slope change: the scale the static Newton test uses."""
    return max(np.max(np.abs(x[0::4])) / length, np.max(np.abs(x[1::4])) / length,
               np.max(np.abs(x[2::4])), np.max(np.abs(x[3::4])))


def static_tip_load(length: float, bending_stiffness: float, axial_stiffness: float, n_elements: int,
                    load: float, load_steps: int = 10, rtol: float = 1e-12, max_iterations: int = 30,
                    axial_points: int = AXIAL_GAUSS_POINTS) -> dict:
    """Clamped cantilever under a vertical dead tip load, solved by Newton with load stepping.

    ``load`` acts along +y (the drop direction).  Returns the tip displacements ``tip_x`` (along the axis,
    negative when the beam bends), ``tip_y``, the tip rotation ``tip_rotation`` [rad], the root moment
    ``root_moment`` from the clamp reaction (fem's sign: ``-P x_tip``), the root stretch ``root_stretch``
    (``x'(0)``, free), the nodal displacements ``u`` and the Newton iterations.

    Each load level is solved by Newton with the tangent of every iterate, whole steps (a line search on the
    potential energy stalls here: a transverse step stretches the stiff axis first, which the next step undoes).
    The level is converged when the correction is below ``rtol`` of the state or, once Newton stops contracting,
    within ``ROUNDOFF_MARGIN`` of its own rounding level (measured by moving the state an ulp), which any
    arithmetic reaches.  A level Newton cannot reach (a singular or non-finite tangent, ``max_iterations``) is
    approached in halved load increments, the safeguard of the continuation; only an increment of 2^-12 of
    ``1 / load_steps`` that still fails is an EngineFailure: the equilibrium path has no regular continuation there
    (a limit point), which the dead tip load on this rod (energy bounded below, positive EI and EA) does not have.
    """
    rod = Rod(length, bending_stiffness, axial_stiffness, n_elements, axial_points=axial_points)
    u = np.zeros(rod.n_dofs)
    free = rod.free
    tip_y = rod.n_dofs - 3
    eps, tiny = np.finfo(float).eps, np.finfo(float).tiny
    flip = np.where(np.arange(rod.n_dofs) % 2 == 0, 1.0, -1.0)
    total = 0

    def residual(v: np.ndarray, force: float) -> np.ndarray:
        r = rod.force(v)
        r[tip_y] -= force
        return r[free]

    def scaled(delta: np.ndarray) -> float:
        full = np.zeros(rod.n_dofs)
        full[free] = delta
        return _scaled_max(full, length)

    def newton(v: np.ndarray, force: float) -> np.ndarray | None:
        nonlocal total
        r = residual(v, force)
        last = math.inf
        for _ in range(max_iterations):
            total += 1
            try:
                factors = linalg.lu_factor(rod.tangent(v)[np.ix_(free, free)])
            except (ValueError, np.linalg.LinAlgError):
                return None  # a tangent that is not finite
            delta = -linalg.lu_solve(factors, r)
            err = scaled(delta)
            if not math.isfinite(err):
                return None  # a singular tangent
            if err <= rtol * max(_scaled_max(v, length), tiny):
                v[free] += delta
                return v
            if err > JACOBIAN_CONTRACTION * last:  # Newton stopped contracting: rounding noise, or far out
                moved = v * (1.0 + eps * flip)  # the correction's rounding level: an ulp's move re-rounds it all
                floor = max(scaled(linalg.lu_solve(factors, residual(moved, force) - r)), eps)
                if err <= ROUNDOFF_MARGIN * floor:
                    return v  # converged: the correction is rounding noise
            last = err
            v[free] += delta
            r = residual(v, force)
        return None

    level, target_step = 0.0, 1.0 / load_steps
    step = target_step
    while level < 1.0:
        trial_level = min(1.0, level + step)
        solved = newton(u.copy(), trial_level * load)
        if solved is None:
            step /= 2
            if step < target_step / 2**12:
                raise EngineFailure(f"fem-nl static: no equilibrium reached at load factor {trial_level:.3g}: "
                                    f"Newton fails from the last equilibrium even 2^-12 of a load step away")
            continue
        u, level, step = solved, trial_level, min(target_step, 2 * step)
    reaction = rod.force(u)[_ROOT_SLOPE_Y]
    tip = u[-4:]
    return {
        "tip_x": tip[0], "tip_y": tip[1], "tip_rotation": math.atan2(tip[3], 1.0 + tip[2]),
        "root_moment": reaction * (1.0 + u[_ROOT_STRETCH]), "root_stretch": 1.0 + u[_ROOT_STRETCH], "u": u,
        "iterations": total,
    }


@dataclass(frozen=True)
class DropModel:
    """Constant matrices of the drop in relative coordinates ``q = [y1, u_free]`` (see the module docstring)."""

    rod: Rod
    mass: np.ndarray  #: augmented mass matrix (two-way: symmetric; one-way: first row m1 e0)
    stiffness: np.ndarray  #: tangent at the undeformed state, zero first row and column
    mass_full: np.ndarray  #: beam mass over all nodal coordinates
    rigid: np.ndarray  #: M E over all nodal coordinates (load of a unit absolute vertical acceleration)


def drop_model(scenario, n_elements: int) -> DropModel:
    """Assemble the rod, the augmented constant mass matrix and the undeformed tangent of a scenario."""
    beam = scenario.beam
    rod = Rod(beam.length, beam.bending_stiffness, beam.youngs_modulus * beam.area, n_elements)
    mass_full = rod.mass(beam.mass_per_length, beam.tip_mass)
    k_full = rod.tangent(np.zeros(rod.n_dofs))
    translation = np.zeros(rod.n_dofs)
    translation[1::4] = 1.0  # E: a unit vertical translation moves every node's y, no slope change
    rigid = mass_full @ translation
    free = rod.free
    n = free.size
    mass = np.zeros((n + 1, n + 1))
    stiffness = np.zeros((n + 1, n + 1))
    mass[1:, 1:] = mass_full[np.ix_(free, free)]
    mass[1:, 0] = rigid[free]
    stiffness[1:, 1:] = k_full[np.ix_(free, free)]
    if not scenario.one_way:
        mass[0, 0] = scenario.main_body.mass + translation @ rigid
        mass[0, 1:] = rigid[free]
    else:
        mass[0, 0] = scenario.main_body.mass
    return DropModel(rod, mass, stiffness, mass_full, rigid)


class _Stepper:
    """One step of ``M q'' + beta K0 q' + K0 q = p`` as matrices: exact modes, load linear over the step.

    ``p = [-F, K0 u + beta K0 u_t - f(u, u_t)] + g M e0`` (f: internal + Kelvin-Voigt forces).  Column 0
    (cushion) and gravity drive every mode exactly with the first-order hold; the remainder columns drive the
    resolved modes the same way and the unresolved ones (omega h > ``RESOLVED_PHASE``) quasi-statically,
    ``eta = zeta + pi_g / omega^2``, where the carried state ``zeta`` holds their exact linear motion.
    """

    def __init__(self, model: DropModel, h: float, gravity: float, resolved_phase: float = RESOLVED_PHASE,
                 beta: float = 0.0):
        mass, stiffness = model.mass, model.stiffness
        m = mass.shape[0]
        if np.array_equal(mass, mass.T):
            omega2, vecs = linalg.eigh(stiffness, mass)
        else:  # one-way: block-triangular mass, real spectrum (M^-1 K0 is block diagonal)
            eigvals, vecs = linalg.eig(stiffness, mass)
            order = np.argsort(eigvals.real)
            omega2, vecs = eigvals.real[order], vecs.real[:, order]
        # K0's null space is exactly the rigid translation e0 (no deformation): set it exactly
        omega2[0], vecs[:, 0] = 0.0, np.eye(m)[:, 0]
        to_modal = np.linalg.inv(vecs) @ np.linalg.inv(mass)
        w = np.sqrt(omega2[1:])
        cat = lambda rigid, modes: np.concatenate([[rigid], modes])
        damp_rate = cat(0.0, beta * w**2)  # 2 zeta omega with zeta = beta omega / 2
        # exact modes (the rigid one, omega = 0, included): zeta_i = beta omega_i / 2
        r = modal_step(omega2, h, 0.5 * beta * np.sqrt(omega2))
        cos_x, sin_w, w_sin, cos_v = r["d0"], r["d1"], r["v0"], r["v1"]
        d_const, d_ramp, v_const, v_ramp = r["disp_const"], r["disp_ramp"], r["vel_const"], r["vel_ramp"]
        d0, d1, v0, v1 = d_const - d_ramp, d_ramp, v_const - v_ramp, v_ramp
        fast = np.sqrt(omega2) * h > resolved_phase
        slow = (~fast).astype(float)
        offset = np.zeros(m)
        offset[fast] = 1.0 / omega2[fast]
        psi_c, psi_g = to_modal[:, :1], to_modal[:, 1:]
        cols = lambda coef_c, coef_g: np.hstack([coef_c[:, None] * psi_c, coef_g[:, None] * psi_g])
        grav = gravity * (to_modal @ mass[:, 0])
        # [zeta, zeta_dot, p_k, 1] -> [q_pred, zeta_pred, zeta_dot_pred, V zeta_dot_pred]
        predict = np.zeros((4 * m, 3 * m + 1))
        predict[m:2 * m, :m] = np.diag(cos_x)
        predict[m:2 * m, m:2 * m] = np.diag(sin_w)
        predict[m:2 * m, 2 * m:3 * m] = cols(d0, d0 * slow)
        predict[m:2 * m, 3 * m] = d_const * grav
        predict[2 * m:3 * m, :m] = np.diag(w_sin)
        predict[2 * m:3 * m, m:2 * m] = np.diag(cos_v)
        predict[2 * m:3 * m, 2 * m:3 * m] = cols(v0, v0 * slow)
        predict[2 * m:3 * m, 3 * m] = v_const * grav
        predict[:m] = vecs @ predict[m:2 * m]
        predict[3 * m:] = vecs @ predict[2 * m:3 * m]
        self.predict = predict
        self.update = np.vstack([cols(d1, d1 * slow), cols(v1, v1 * slow)])  #: p_{k+1} -> zeta, zeta_dot
        self.gain = vecs @ cols(d1, d1 * slow + offset)  #: q_{k+1} = q_pred + gain p_{k+1}
        #: the carried rates V zeta_dot of the new step: V zeta_dot_pred + carried_gain p_{k+1}
        self.carried_gain = vecs @ self.update[m:]
        #: rates of the quasi-static offsets: offset_rate (p_g,k+1 - p_g,k)
        self.offset_rate = vecs @ ((offset / h)[:, None] * psi_g)
        self.vecs, self.to_modal, self.omega2, self.damp_rate = vecs, to_modal, omega2, damp_rate
        #: modal accelerations: pi_c + pi_g (resolved) - omega^2 zeta - 2 zeta omega zeta_dot, rows on p
        self.acc_load = cols(np.ones(m), slow)
        self.n_unresolved = int(fast.sum())


def solve_fem_nl(scenario, n_elements: int, dt: float, keep_state: bool = False,
                 resolved_phase: float = RESOLVED_PHASE, rtol: float = NEWTON_RTOL,
                 max_iterations: int = MAX_NEWTON_ITERATIONS, stats: dict | None = None) -> dict[str, np.ndarray]:
    """Simulate the drop with the large-rotation rod; return time and the five channels (as ``solve_fem``).

    With ``keep_state`` also ``q`` and ``v`` (coordinates ``[y1, u_free]`` and their rates), for
    :func:`mechanical_energy`.  ``stats`` (a dict) receives step, force-evaluation and Jacobian counts.
    ``rtol`` is Newton's relative tolerance per step (tightened to ``NEWTON_BUDGET / steps`` on long runs).
    """
    model = drop_model(scenario, n_elements)
    rod, mass = model.rod, model.mass
    m = mass.shape[0]
    n_steps = max(1, int(round(scenario.drop.duration / dt)))
    rtol = min(rtol, NEWTON_BUDGET / n_steps)
    h = scenario.drop.duration / n_steps
    gravity = scenario.drop.gravity if scenario.drop.gravity_during_impact else 0.0
    beta = rayleigh_beta(scenario.beam)
    step = _Stepper(model, h, gravity, resolved_phase, beta)
    cushion = scenario.cushion
    cubic = getattr(cushion, "is_cubic", True)
    viscous = float(getattr(cushion, "damping", 0.0))
    general = bool(beta) or not cubic or viscous != 0.0  # the new step's velocity enters the load
    rows = 4 * m if general else 3 * m
    transition = np.ascontiguousarray(step.predict[:rows, :3 * m])
    constant = step.predict[:rows, 3 * m].copy()
    update, gain, carried_gain, offset_rate = step.update, step.gain, step.carried_gain, step.offset_rate
    k0_free = np.ascontiguousarray(model.stiffness[1:, 1:])
    damping_free = beta * k0_free
    k_lin, k_cub, unilateral = float(cushion.k0), float(cushion.e), cushion.contact == "unilateral"
    # a measured curve is probed linearly continued during the iterations; the end of the table is checked on
    # the solution (CushionRangeError) after the run
    law = cushion if cubic else dataclasses.replace(cushion, extrapolate="linear")
    # y1_t of the new step, affine in its load: the carried rates and those of the quasi-static offsets
    y1_rate_load = carried_gain[0, 1:] + offset_rate[0]
    softening = 1.0 + viscous * carried_gain[0, 0]  # F = (E + c v*) / (1 + c dv/dF): the damper is implicit
    u_full, rate_full, free_force = rod.force_kernel(beta)
    # Newton's scale: nodal positions over the beam length, slopes as they are, y1 over the beam length
    free = rod.free
    weights = np.where(free % _NODE_DOFS < 2, 1.0 / scenario.beam.length, 1.0)
    weights = np.concatenate([[1.0 / scenario.beam.length], weights])
    tiny = np.finfo(float).tiny
    # a prescribed pulse: the one-way main body driven by the known force m1 y1_tt(t_k) in place of the cushion
    excitation = scenario.excitation
    drive = mass[0, 0] * excitation.acceleration(np.arange(n_steps + 1) * h) if excitation.prescribed else None
    k = 0  # the step being solved (read by the load functions)

    def load(q: np.ndarray) -> np.ndarray:  # the paper's law, no damping: the hot path
        y1 = float(q[0])
        u_full[free] = q[1:]
        p = np.empty(m)
        if drive is not None:
            p[0] = drive[k]
        else:
            p[0] = 0.0 if (unilateral and y1 <= 0.0) else -(k_lin + k_cub * y1 * y1) * y1
        np.subtract(k0_free @ q[1:], free_force(), out=p[1:])
        return p

    def load_general(q: np.ndarray, v_pred: np.ndarray, p_last: np.ndarray, p_old: np.ndarray) -> np.ndarray:
        u_full[free] = q[1:]
        p = np.empty(m)
        if beta:
            # the beam's damping sees the carried rates of the new step, from the last iterate's load (the
            # iteration converges them with q); not the rates of the unresolved modes' quasi-static offsets,
            # which follow the remainder without inertia and, fed back at 1 / (omega^2 h), would stall Newton
            v = v_pred + carried_gain @ p_last
            rate_full[free] = v[1:]
            np.subtract(k0_free @ q[1:] + damping_free @ v[1:], free_force(), out=p[1:])
        else:
            np.subtract(k0_free @ q[1:], free_force(), out=p[1:])
        y1 = float(q[0])
        if drive is not None:
            p[0] = drive[k]
        elif unilateral and y1 <= 0.0:
            p[0] = 0.0
        else:  # y1_t = v* - (d y1_t / dF) F, exactly: the cushion force solves a linear equation
            v_star = float(v_pred[0] + y1_rate_load @ p[1:] - offset_rate[0] @ p_old[1:])
            force = (law.elastic(y1) + viscous * v_star) / softening
            p[0] = -(max(force, 0.0) if unilateral else force)
        return p

    def cushion_stiffness(y1: float, pushing: bool) -> float:
        if drive is not None or (unilateral and (y1 <= 0.0 or not pushing)):
            return 0.0
        if cubic:
            return (k_lin + 3.0 * k_cub * y1 * y1) / softening
        return float(law.elastic_stiffness(y1)) / softening

    def jacobian_inverse(q: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # Newton's unknown is the new step's load p (q = q_pred + gain p and the carried rates v = v_pred +
        # carried_gain p follow it): residual L(p) - p, Jacobian I - dL/dp at the load p of the state q. The beam:
        # L = K0 u - f(u) + beta (K0 - G(u)) v, dL/dp = (K0 - K_T) (gain + beta carried_gain) (the damping's
        # G(u), the tangent without its stress terms, taken as K_T); the cushion: -k gain[0] (none for a
        # unilateral cushion that does not push), a viscous one also -c / (1 + c dv/dF) y1_rate_load times the
        # beam rows. Returns J^-1 and gain J^-1 (the correction of q).
        u_full[free] = q[1:]
        slope = np.zeros((m, m))
        geometric = rod.tangent(u_full)[np.ix_(free, free)] - k0_free
        slope[1:] = -geometric @ (gain[1:] + beta * carried_gain[1:]) if beta else -geometric @ gain[1:]
        pushing = drive is None and p[0] < 0.0
        slope[0] = -cushion_stiffness(float(q[0]), pushing) * gain[0]
        if viscous and drive is None and (pushing or not unilateral):
            slope[0] -= (viscous / softening) * (y1_rate_load @ slope[1:])
        inverse = np.linalg.inv(np.eye(m) - slope)
        return inverse, gain @ inverse

    def evaluate(p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # the state q of the load iterate p and the load there (the beam's damping at the rates of p itself)
        q = q_pred + gain @ p
        return q, (load_general(q, pred[3 * m:], p, p_now) if general else load(q))

    # history of the step map's state [zeta, zeta_dot, p] and of the coordinates
    states = np.empty((n_steps + 1, 3 * m))
    q_hist = np.empty((n_steps + 1, m))
    q_hist[0] = 0.0
    q = q_hist[0]
    velocity = np.zeros(m)
    velocity[0] = scenario.initial_velocity  # every point at v0 (or the pulse's dv): relative rates zero
    states[0, :m] = 0.0
    states[0, m:2 * m] = np.linalg.solve(step.vecs, velocity)
    if general:
        states[0, 2 * m:] = load_general(q, velocity, np.zeros(m), np.zeros(m))
        # contact begins at t = 0 with y1 = 0 moving in at v0: a viscous cushion pushes c v0 at once (the force
        # jumps there). The first-order hold of the first step starts from that right limit: taking F(0) = 0
        # would smear the jump over the step, a first-order error in the impulse
        if drive is None:
            states[0, 2 * m] = -max(float(law.elastic(0.0)) + viscous * velocity[0], 0.0) if unilateral else -(
                float(law.elastic(0.0)) + viscous * velocity[0])
    else:
        states[0, 2 * m:] = load(q)
    p_now = p_prev = p_prev2 = states[0, 2 * m:]
    pred, q_pred = np.zeros(4 * m), np.zeros(m)  # read by evaluate and jacobian_inverse; set per step below
    jinv, gj = jacobian_inverse(q, p_now)
    inv_scale = np.empty(m)
    eps = np.finfo(float).eps
    flip = np.where(np.arange(m) % 2 == 0, 1.0, -1.0)
    abs_k0 = np.abs(k0_free)
    n_eval = n_refresh = 0

    def roundoff_level(p: np.ndarray, q: np.ndarray, residual: np.ndarray) -> float:
        # the scaled correction's rounding-error level at p, measured: the load's beam part K0 u - f(u, u_t) is
        # a difference of large terms, rounded at eps (|K0| |u| + beta |K0| |u_t|); moving p by that re-rounds
        # every operation of the load, the products and the sums (as another kernel's summation order would) and
        # moves the correction by its own rounding level
        nonlocal n_eval
        level = np.empty(m)
        level[0] = abs(p[0])
        v = np.abs(pred[3 * m + 1:] + carried_gain[1:] @ p) if beta else 0.0
        level[1:] = abs_k0 @ (np.abs(q[1:]) + beta * v)
        p2 = p + eps * flip * level
        q2, load2 = evaluate(p2)
        n_eval += 1
        change = gj @ ((load2 - p2) - residual)
        return max(float((np.abs(change) * inv_scale).max()), eps)

    for k in range(1, n_steps + 1):
        pred = transition @ states[k - 1]
        pred += constant
        q_pred = pred[:m]
        q_old = q
        p = 3.0 * (p_now - p_prev) + p_prev2  # guess: the load extrapolated quadratically
        # the base iterate, its residual and load correction; a trial is p = base + t correction
        base = base_residual = base_delta = base_q = base_load = None
        base_err, fresh, t, floor = math.inf, False, 1.0, None
        for it in range(max_iterations):
            q, load_p = evaluate(p)
            n_eval += 1
            residual = load_p - p
            dq = gj @ residual  # Newton's correction of q
            if it == 0:  # Newton's reference: the state plus its change over the step, per group, scaled
                q_new = q + gain @ residual
                ref = (np.abs(q_new) + np.abs(q_new - q_old)) * weights
                inv_scale[0] = weights[0] / (ref[0] + tiny)
                inv_scale[1:] = weights[1:] / (ref[1:].max() + tiny)
            err = float((np.abs(dq) * inv_scale).max())
            if err <= rtol:
                break
            if not err <= JACOBIAN_CONTRACTION * base_err:  # slow, growing or not finite
                finite = math.isfinite(err)
                if finite:
                    floor = roundoff_level(p, q, residual) if floor is None else floor
                    if err <= ROUNDOFF_MARGIN * floor:
                        break  # the correction is rounding noise: converged
                if finite and err < base_err:  # modified Newton slowed down: refresh the Jacobian here
                    jinv, gj = jacobian_inverse(q, load_p)
                    n_refresh += 1
                    fresh = True
                    err = float((np.abs(gj @ residual) * inv_scale).max())
                elif base is None:
                    raise EngineFailure(f"fem-nl: Newton diverged at t = {k * h:.6g} s (the predicted state has "
                                        f"a non-finite load)")
                else:  # no decrease: retry the base's step with a fresh Jacobian, then backtrack along it
                    if not fresh:
                        jinv, gj = jacobian_inverse(base_q, base_load)
                        n_refresh += 1
                        fresh, t = True, 1.0
                        base_delta = jinv @ base_residual
                        base_err = float((np.abs(gj @ base_residual) * inv_scale).max())
                        if base_err <= max(rtol, ROUNDOFF_MARGIN * (floor or 0.0)):
                            q, load_p = base_q, base_load  # the base is converged under the fresh Jacobian
                            break
                    else:
                        t /= 2.0
                        if t < MIN_STEP_LENGTH:
                            raise EngineFailure(
                                f"fem-nl: the step equations have no solution near t = {k * h:.6g} s: along "
                                f"Newton's direction from a fresh Jacobian no step down to {MIN_STEP_LENGTH:.0e} "
                                f"reduces the scaled correction {base_err:.1e} (round-off {floor or 0.0:.1e}): "
                                f"the Jacobian is singular there or the step too large for the nonlinearity")
                    p = base + t * base_delta
                    continue
            else:
                fresh = False  # the Jacobian is now an older iterate's
            base, base_residual, base_q, base_load, base_err, t = p, residual, q, load_p, err, 1.0
            base_delta = jinv @ residual
            p = p + base_delta
        else:
            raise EngineFailure(f"fem-nl: Newton did not converge at t = {k * h:.6g} s (scaled correction "
                                f"{err:.1e} > {rtol:.0e} after {max_iterations} iterations)")
        # accept the step map's state for the load at the last iterate: consistent with it to the tolerance
        p = load_p
        state = states[k]
        np.add(pred[m:3 * m], update @ p, out=state[:2 * m])
        state[2 * m:] = p
        q = q_hist[k] = q_new if it == 0 else q_pred + gain @ p
        p_prev2, p_prev, p_now = p_prev, p_now, state[2 * m:]
    if stats is not None:
        stats.update(steps=n_steps, evaluations=n_eval, refreshes=n_refresh, unresolved=step.n_unresolved)
    if not cubic and drive is None:
        cushion.force(np.maximum(q_hist[:, 0], 0.0))  # beyond the measured curve: CushionRangeError
    # rates of the coordinates: the carried modal rates plus those of the quasi-static offsets
    p_hist = states[:, 2 * m:]
    v_hist = states[:, m:2 * m] @ step.vecs.T
    v_hist[1:] += (p_hist[1:, 1:] - p_hist[:-1, 1:]) @ step.offset_rate.T
    # accelerations of the step map (not M^-1 f(q) again: that would amplify the Newton residual of the stiff
    # quasi-static modes by omega^2)
    modal_acc = p_hist @ step.acc_load.T - step.omega2 * states[:, :m] - step.damp_rate * states[:, m:2 * m]
    modal_acc += gravity * (step.to_modal @ mass[:, 0])
    # the beam's damping force in the clamp reaction with the rates the integrator used
    carried = states[:, m:2 * m] @ step.vecs.T if beta else v_hist
    out = _channels(scenario, model, q_hist, carried, modal_acc @ step.vecs.T, gravity, beta)
    out["time"] = np.arange(n_steps + 1) * h
    if keep_state:
        out["q"], out["v"] = q_hist, v_hist
    return out


def _channels(scenario, model: DropModel, q_hist: np.ndarray, v_hist: np.ndarray, acc: np.ndarray,
              gravity: float, beta: float) -> dict[str, np.ndarray]:
    """The five channels from the coordinates, rates and accelerations; root moment from the clamp reaction."""
    rod = model.rod
    free = rod.free
    u = np.zeros((q_hist.shape[0], rod.n_dofs))
    u[:, free] = q_hist[:, 1:]
    rate = np.zeros_like(u)
    rate[:, free] = v_hist[:, 1:]
    y1 = q_hist[:, 0]
    # clamp reaction conjugate to y'(0): M a_abs + f_int (+ damping, part of the section's moment) - g M E at
    # that row; a_abs = a_rel + y1_tt E
    row = model.mass_full[_ROOT_SLOPE_Y, free]
    reaction = (acc[:, 1:] @ row + model.rigid[_ROOT_SLOPE_Y] * (acc[:, 0] - gravity)
                + rod.root_slope_force(u, rate, beta).imag)
    root_moment = reaction * (1.0 + u[:, _ROOT_STRETCH])  # M = lambda x'(0): the held y'(0) turns by dy' / x'(0)
    tip_y = 1 + int(np.searchsorted(free, rod.n_dofs - 3))  # index of the tip's y in q
    beam = scenario.beam
    return {
        "main_disp": y1, "main_acc": acc[:, 0],
        "tip_rel_disp": q_hist[:, tip_y], "tip_rel_acc": acc[:, tip_y],
        "root_stress": root_moment * _fibre_distance(beam) / beam.second_moment,
    }


def _fibre_distance(beam) -> float:
    """Outer-fibre distance of the section (the radius of a circular one)."""
    return float(getattr(beam, "fibre_distance", beam.radius))


def mechanical_energy(scenario, n_elements: int, result: dict) -> np.ndarray:
    """Kinetic + strain + cushion energy of a ``keep_state`` run (an invariant of the undamped two-way drop
    without gravity)."""
    model = drop_model(scenario, n_elements)
    q, v = result["q"], result["v"]
    kinetic = 0.5 * np.einsum("ti,ij,tj->t", v, model.mass, v)
    u = np.zeros((q.shape[0], model.rod.n_dofs))
    u[:, model.rod.free] = q[:, 1:]
    return kinetic + model.rod.energy(u) + _cushion_energy(scenario.cushion, q[:, 0])


def _cushion_energy(cushion, y1: np.ndarray) -> np.ndarray:
    """Elastic energy int_0^y1 F dy of the cushion (zero out of a unilateral contact)."""
    if getattr(cushion, "is_cubic", True):
        energy = 0.5 * cushion.k0 * y1**2 + 0.25 * cushion.e * y1**4
    else:  # a measured curve: the trapezoidal integral on a fine grid (it is smooth between its knots)
        top = max(float(np.max(np.abs(y1))), np.finfo(float).tiny)
        grid = np.linspace(0.0, top, 20001)
        force = np.asarray(cushion.elastic(grid), dtype=float)
        cumulative = np.concatenate([[0.0], np.cumsum(0.5 * (force[1:] + force[:-1]) * np.diff(grid))])
        energy = np.interp(np.abs(y1), grid, cumulative)  # the bilateral curve is odd: its energy is even
    if cushion.contact == "unilateral":
        energy = np.where(y1 > 0, energy, 0.0)
    return energy


def default_elements(scenario) -> int:
    """Default number of elements (measured; see the module docstring)."""
    return DEFAULT_ELEMENTS


def auto_time_step(scenario, per_beam_period: int = STEPS_PER_BEAM_PERIOD,
                   per_main_period: int = STEPS_PER_MAIN_PERIOD) -> float:
    """Default step: resolves the first beam period and the main-body (Duffing) period (measured), or a prescribed
    pulse's duration by ``STEPS_PER_PULSE``."""
    f1 = modal.analytic_frequencies(scenario.beam, 1)[0]
    return min(1.0 / (f1 * per_beam_period), modal.main_motion_step(scenario, per_main_period, STEPS_PER_PULSE))
