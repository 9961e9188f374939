"""Numerics shared by the references and the engines, each written once: the beam's Rayleigh damping, the exact
step of a damped modal oscillator under a load linear over the step, the cubic Hermite beam shape functions (and
the Gauss rule their products are integrated with). The half-sine pulse is the signals' (``crossval.shock.half_sine``).

It imports nothing of crossval at import time (``rayleigh_beta`` reads the beam's first frequency from
:mod:`crossval.reference.modes` when called), and scipy only for a damped step.
"""

from __future__ import annotations

import math

import numpy as np

#: the keys of :func:`modal_step`: the free response (``d0 d1`` / ``v0 v1``: displacement / velocity of the step's
#: end per unit initial displacement and velocity) and the responses to a constant load and to a ramp load
MODAL_STEP_KEYS = ("d0", "d1", "v0", "v1", "disp_const", "disp_ramp", "vel_const", "vel_ramp")


def rayleigh_beta(beam) -> float:
    """``beta = 2 zeta / omega_1`` of the beam's stiffness-proportional damping ``C = beta K`` (docs/physics.md).

    ``zeta`` is the beam's ``damping_ratio``, held by its first mode: mode ``i`` of ``M q'' + beta K q' + K q`` then
    has the damping ratio ``zeta_i = beta omega_i / 2 = zeta omega_i / omega_1`` (higher modes more damped), with
    ``omega_1`` the clamped beam's first circular frequency with its tip mass (the exact frequency equation,
    :func:`crossval.reference.modes.analytic_frequencies`). 0 for an undamped beam.
    """
    zeta = float(getattr(beam, "damping_ratio", 0.0))
    if zeta == 0.0:
        return 0.0
    from .modes import analytic_frequencies

    return float(2.0 * zeta / (2.0 * math.pi * analytic_frequencies(beam, 1)[0]))


def modal_step(omega2, h, zeta=0.0) -> dict[str, np.ndarray]:
    """Exact step ``h`` of ``eta'' + 2 zeta omega eta' + omega^2 eta = p(tau)`` with the load linear over the step,
    ``p = p0 + (p1 - p0) tau / h`` (first-order hold): per mode, the coefficients of

        eta_1  = d0 eta_0 + d1 eta'_0 + disp_const p0 + disp_ramp (p1 - p0)
        eta'_1 = v0 eta_0 + v1 eta'_0 + vel_const p0  + vel_ramp (p1 - p0)

    (keys :data:`MODAL_STEP_KEYS`). ``omega2``, ``h`` and ``zeta`` broadcast (e.g. modes along one axis, steps along
    the other). Three exact forms:

    - ``omega2 = 0``, the rigid mode (no stiffness, hence no stiffness-proportional damping): the polynomials
      ``1, h, 0, 1, h^2 / 2, h^2 / 6, h, h / 2``;
    - ``zeta = 0``: the closed form, ``c = cos(omega h)``, ``s = sin(omega h)``: ``d0 = v1 = c``, ``d1 = vel_const =
      s / omega``, ``v0 = -omega s``, ``disp_const = (1 - c) / omega^2``, ``disp_ramp = (h - s / omega) / (omega^2
      h)``, ``vel_ramp = (1 - c) / (omega^2 h)``, with ``1 - c`` as ``2 sin^2(omega h / 2)`` (no cancellation when
      ``omega h`` is small);
    - ``zeta > 0``: one 4x4 matrix exponential per mode (Van Loan: the state ``(x, x', load, ramp)``, the load
      entering the acceleration, the ramp growing the load), in the scaled variables ``X = omega^2 x`` and ``tau =
      t / h`` so that every entry is O(1) even for the stiff, heavily overdamped top modes of a fine mesh.
    """
    omega2, h, zeta = (np.asarray(a, dtype=float) for a in (omega2, h, zeta))
    shape = np.broadcast_shapes(omega2.shape, h.shape, zeta.shape)
    omega2, h, zeta = (np.broadcast_to(a, shape) for a in (omega2, h, zeta))
    out = {key: np.empty(shape) for key in MODAL_STEP_KEYS}

    def put(where, **values):
        for key, value in values.items():
            out[key][where] = value

    rigid = omega2 == 0.0
    hr = h[rigid]
    put(rigid, d0=1.0, d1=hr, v0=0.0, v1=1.0, disp_const=hr * hr / 2, disp_ramp=hr * hr / 6, vel_const=hr,
        vel_ramp=hr / 2)

    free = ~rigid & (zeta == 0.0)
    if free.any():
        w, hf = np.sqrt(omega2[free]), h[free]
        wh = w * hf
        c, s = np.cos(wh), np.sin(wh)
        one_minus_c = 2 * np.sin(wh / 2) ** 2  # 1 - cos without cancellation
        put(free, d0=c, d1=s / w, v0=-w * s, v1=c, disp_const=one_minus_c / w**2,
            disp_ramp=(hf - s / w) / (w**2 * hf), vel_const=s / w, vel_ramp=one_minus_c / (w**2 * hf))

    damped = ~rigid & (zeta != 0.0)
    if damped.any():
        from scipy import linalg

        w2, hd, z = omega2[damped], h[damped], zeta[damped]
        big = np.sqrt(w2) * hd
        block = np.zeros((w2.size, 4, 4))
        block[:, 0, 1] = 1.0
        block[:, 1, 0] = -big**2
        block[:, 1, 1] = -2.0 * z * big
        block[:, 1, 2] = big**2
        block[:, 2, 3] = 1.0
        e = linalg.expm(block)
        put(damped, d0=e[:, 0, 0], d1=hd * e[:, 0, 1], v0=e[:, 1, 0] / hd, v1=e[:, 1, 1],
            disp_const=e[:, 0, 2] / w2, disp_ramp=e[:, 0, 3] / w2,
            vel_const=e[:, 1, 2] / (w2 * hd), vel_ramp=e[:, 1, 3] / (w2 * hd))
    return out


def gauss_points(count: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre points and weights on [0, 1]: ``count`` points integrate polynomials of degree ``2 count - 1``
    exactly (4 points: the degree-6 products of two cubic Hermite shape functions)."""
    x, w = np.polynomial.legendre.leggauss(count)
    return (x + 1.0) / 2.0, w / 2.0


def hermite(xi, l: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cubic Hermite shape functions of a beam element of length ``l`` and their first and second arc-length
    derivatives at the element coordinates ``xi`` in [0, 1] (``s = xi l``), each of shape ``xi.shape + (4,)``.

    Columns multiply the nodal values ``w_a, w'_a, w_b, w'_b`` (a displacement and its slope at each end): the
    cubic interpolant ``w(xi)`` that matches them, as the Euler-Bernoulli elements' ``H = [1 - 3 xi^2 + 2 xi^3,
    l (xi - 2 xi^2 + xi^3), 3 xi^2 - 2 xi^3, l (xi^3 - xi^2)]``; the curvature is the second derivative ``w''``.
    """
    xi = np.asarray(xi, dtype=float)
    h = np.stack([1 - 3 * xi**2 + 2 * xi**3, l * (xi - 2 * xi**2 + xi**3), 3 * xi**2 - 2 * xi**3,
                  l * (-xi**2 + xi**3)], axis=-1)
    d1 = np.stack([-6 * xi + 6 * xi**2, l * (1 - 4 * xi + 3 * xi**2), 6 * xi - 6 * xi**2,
                   l * (-2 * xi + 3 * xi**2)], axis=-1) / l
    d2 = np.stack([-6 + 12 * xi, l * (-4 + 6 * xi), 6 - 12 * xi, l * (-2 + 6 * xi)], axis=-1) / l**2
    return h, d1, d2


def machine_independent_eigh(stiffness, mass) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (ascending) and M-orthonormal eigenvectors (columns) of ``K phi = lam M phi`` for small symmetric
    matrices, in plain Python floats: Cholesky ``M = L L^T``, ``A = L^-1 K L^-T``, cyclic Jacobi rotations until
    the off-diagonal part is below round-off, ``phi = L^-T v``.

    Why not ``scipy.linalg.eigh``: LAPACK's result moves with the BLAS kernel in its last digits (the f1f2 chain's
    tendon stiffness by 8e-12 relative between OpenBLAS's Prescott and the default kernel), and a simulator with
    error-controlled steps turns such a difference into another sequence of steps (``drake``: 1.6e-6 of the tip
    acceleration's range).  CPython's float arithmetic is IEEE double with no fused or reordered operations, so this
    gives the same bits on every machine.  O(N^3) per sweep; ~0.1 s at N = 40, called once per chain (cached)."""
    k = [[float(v) for v in row] for row in np.asarray(stiffness, dtype=float)]
    m = [[float(v) for v in row] for row in np.asarray(mass, dtype=float)]
    n = len(m)
    low = [[0.0] * n for _ in range(n)]  # Cholesky factor of M
    for i in range(n):
        for j in range(i + 1):
            total = m[i][j] - sum(low[i][p] * low[j][p] for p in range(j))
            if i == j:
                if total <= 0.0:
                    raise np.linalg.LinAlgError("the mass matrix is not positive definite")
                low[i][i] = math.sqrt(total)
            else:
                low[i][j] = total / low[j][j]

    def forward(column):  # L^-1 column
        out = [0.0] * n
        for i in range(n):
            out[i] = (column[i] - sum(low[i][p] * out[p] for p in range(i))) / low[i][i]
        return out

    half = [forward([k[r][c] for r in range(n)]) for c in range(n)]  # columns of L^-1 K
    a = [forward([half[c][r] for c in range(n)]) for r in range(n)]  # rows of L^-1 (L^-1 K)^T = L^-1 K L^-T
    a = [[0.5 * (a[i][j] + a[j][i]) for j in range(n)] for i in range(n)]
    v = [[1.0 if i == j else 0.0 for j in range(n)] for i in range(n)]
    for _ in range(60):  # quadratic convergence: ~6-10 sweeps; the bound only guards against a cycle
        rotated = False
        for p in range(n - 1):
            for q in range(p + 1, n):
                # a rotation that would not change the diagonal in double precision is skipped (Rutishauser)
                if abs(a[p][q]) <= 1e-18 * math.sqrt(abs(a[p][p] * a[q][q])) or a[p][q] == 0.0:
                    continue
                rotated = True
                theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q])
                t = math.copysign(1.0, theta) / (abs(theta) + math.sqrt(theta * theta + 1.0))
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for r in range(n):  # columns p, q
                    arp, arq = a[r][p], a[r][q]
                    a[r][p], a[r][q] = c * arp - s * arq, s * arp + c * arq
                for r in range(n):  # rows p, q
                    apr, aqr = a[p][r], a[q][r]
                    a[p][r], a[q][r] = c * apr - s * aqr, s * apr + c * aqr
                for r in range(n):
                    vrp, vrq = v[r][p], v[r][q]
                    v[r][p], v[r][q] = c * vrp - s * vrq, s * vrp + c * vrq
        if not rotated:
            break
    order = sorted(range(n), key=lambda i: a[i][i])
    values = np.array([a[i][i] for i in order])
    vectors = np.empty((n, n))
    for col, i in enumerate(order):  # phi = L^-T v: back substitution with L^T
        x = [0.0] * n
        for r in range(n - 1, -1, -1):
            x[r] = (v[r][i] - sum(low[p][r] * x[p] for p in range(r + 1, n))) / low[r][r]
        vectors[:, col] = x
    return values, vectors
