"""The shared numerics of ``crossval.reference.common`` against independent closed forms.

Tolerances are floating point's, not the methods': every quantity is computed in a few operations of O(1) numbers
(unit roundoff 1.1e-16), so 1e-14 relative is a margin of ~100 roundings; the modal step is compared with
scipy's matrix exponential of the unscaled first-order system, accurate to ~1e-15 of the matrix's norm, and its
ramp term loses 1e-16 / (omega h)^2 to cancellation in the closed form (both bounds measured, see the test).
"""

import math
from types import SimpleNamespace

import numpy as np
import pytest
from scipy import integrate, linalg

from crossval.reference import common
from crossval.shock import half_sine

# ------------------------------------------------------------------------------------------------ Hermite shapes


def test_hermite_shapes_interpolate_the_nodal_values():
    l = 0.37
    h, d1, d2 = common.hermite(np.array([0.0, 1.0]), l)
    # at a node the shapes are its value and its slope: H(0) picks w_a, H'(0) picks w'_a, and at xi = 1 those of b
    assert np.array_equal(h, [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    np.testing.assert_allclose(d1, [[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]], rtol=0, atol=1e-15)
    # the curvature at the ends: the classical -6/l^2, -4/l, 6/l^2, -2/l (beam.nodal_curvature's row)
    np.testing.assert_allclose(d2[0], np.array([-6.0, -4 * l, 6.0, -2 * l]) / l**2, rtol=1e-14)


def test_hermite_shapes_reproduce_rigid_motions_and_cubics_exactly():
    l = 0.37
    xi = np.linspace(0.0, 1.0, 11)
    h, d1, d2 = common.hermite(xi, l)
    s = xi * l
    np.testing.assert_allclose(h[:, 0] + h[:, 2], 1.0, rtol=1e-14)  # a translation: partition of unity
    np.testing.assert_allclose(d1[:, 0] + d1[:, 2], 0.0, atol=1e-13)
    np.testing.assert_allclose(h @ [0.0, 1.0, l, 1.0], s, rtol=1e-14, atol=1e-16)  # a rotation w = s
    np.testing.assert_allclose(d1 @ [0.0, 1.0, l, 1.0], 1.0, rtol=1e-14)
    cubic = [0.0, 0.0, l**3, 3 * l**2]  # w = s^3: the cubic interpolant is exact
    np.testing.assert_allclose(h @ cubic, s**3, rtol=1e-14, atol=1e-17)
    np.testing.assert_allclose(d1 @ cubic, 3 * s**2, rtol=1e-14, atol=1e-16)
    np.testing.assert_allclose(d2 @ cubic, 6 * s, rtol=1e-13, atol=1e-14)


@pytest.mark.parametrize("count", [1, 2, 3, 4, 5])
def test_gauss_points_integrate_degree_2n_minus_1_exactly(count):
    x, w = common.gauss_points(count)
    assert np.all((0.0 < x) & (x < 1.0))
    for k in range(2 * count):
        assert np.sum(w * x**k) == pytest.approx(1.0 / (k + 1), rel=1e-14)


# ---------------------------------------------------------------------------------------------- half-sine pulse


def test_half_sine_values_and_velocity_change():
    peak, duration, start = -300.0, 0.004, 0.01
    pulse = lambda t: half_sine(t, peak, duration, start)
    assert pulse(start + duration / 2) == peak
    # the ends: sin(0) = 0, and sin of pi (t - start) / T rounded, ~1e-16 of the peak (the phase is the engines')
    assert pulse(start) == 0.0 and abs(pulse(start + duration)) <= 4e-16 * abs(peak)
    assert pulse(start - 1e-9) == 0.0 and pulse(start + duration + 1e-9) == 0.0
    assert pulse(start + duration / 6) == pytest.approx(peak / 2, rel=1e-14)  # sin(pi / 6)
    t = start + duration * np.linspace(0.0, 1.0, 101)
    values = pulse(t)
    np.testing.assert_allclose(values, values[::-1], rtol=0.0, atol=1e-14 * abs(peak))  # symmetric, to round-off
    # the scalar path (math, for the simulators' callbacks) and the array path agree to an ulp of sin
    np.testing.assert_allclose([pulse(float(x)) for x in t], values, rtol=2.3e-16, atol=0.0)
    ends = half_sine(np.array([start, start + duration]), peak, duration, start, exact_ends=True)
    assert np.array_equal(ends, [0.0, 0.0])  # exactly, the symmetric form
    symmetric = half_sine(t, peak, duration, start, exact_ends=True)
    phase = np.arange(129) / 128.0  # dyadic phases: 1 - p is exact, so the values are bit-symmetric
    exact = half_sine(phase, 1.0, 1.0, exact_ends=True)
    np.testing.assert_array_equal(exact, exact[::-1])
    np.testing.assert_allclose(symmetric, values, rtol=0.0, atol=1e-14 * abs(peak))  # the same function
    dv, _ = integrate.quad(pulse, start, start + duration, epsabs=0.0, epsrel=1e-13)
    assert dv == pytest.approx(2.0 * peak * duration / math.pi, rel=1e-12)  # int A sin(pi t / T) dt = 2 A T / pi


# ------------------------------------------------------------------------------------------------ Rayleigh beta


def test_rayleigh_beta_holds_the_damping_ratio_on_the_first_mode():
    # a uniform cantilever without a tip mass, EI = rho A = L = 1: omega_1 = (beta_1 L)^2 sqrt(EI / (rho A L^4))
    # with beta_1 L = 1.875104068711961 (the first root of 1 + cos b cosh b = 0), omega_1 = 3.516015
    beam = SimpleNamespace(length=1.0, bending_stiffness=1.0, mass_per_length=1.0, beam_mass=1.0, tip_mass=0.0,
                           damping_ratio=0.02)
    omega_1 = 1.875104068711961**2
    beta = common.rayleigh_beta(beam)
    assert beta == pytest.approx(2.0 * 0.02 / omega_1, rel=1e-12)
    assert beta == pytest.approx(0.01137651487, rel=1e-9)  # by hand: 0.04 / 3.516015268 (11 digits given)
    assert beta * omega_1 / 2.0 == pytest.approx(0.02, rel=1e-12)  # C = beta K: zeta_1 = beta omega_1 / 2
    assert common.rayleigh_beta(SimpleNamespace(**{**vars(beam), "damping_ratio": 0.0})) == 0.0


# -------------------------------------------------------------------------------------------------- modal step


def _van_loan(omega2: float, zeta: float, h: float) -> np.ndarray:
    """exp(A h) of the unscaled first-order system (x, x', p0, ramp): x'' = -omega^2 x - 2 zeta omega x' + p,
    p' = ramp / h (the load grows by p1 - p0 over the step)."""
    omega = math.sqrt(omega2)
    a = np.zeros((4, 4))
    a[0, 1] = 1.0
    a[1, 0], a[1, 1], a[1, 2] = -omega2, -2.0 * zeta * omega, 1.0
    a[2, 3] = 1.0 / h
    return linalg.expm(a * h)


@pytest.mark.parametrize("omega2, zeta", [(0.0, 0.0), (100.0, 0.0), (4e6, 0.0), (100.0, 0.05), (4e6, 0.3),
                                          (4e6, 1.0), (1e8, 4.0)])
@pytest.mark.parametrize("h", [3e-3, 1e-3])
def test_modal_step_is_the_exponential_of_the_first_order_system(omega2, zeta, h):
    e = _van_loan(omega2, zeta, h)
    expected = {"d0": e[0, 0], "d1": e[0, 1], "v0": e[1, 0], "v1": e[1, 1],
                "disp_const": e[0, 2], "disp_ramp": e[0, 3], "vel_const": e[1, 2], "vel_ramp": e[1, 3]}
    step = common.modal_step(np.array([omega2]), h, np.array([zeta]))
    assert set(step) == set(common.MODAL_STEP_KEYS)
    # the exponential's own error, ~1e-15 of its norm, is up to 7e-13 of the smaller entries of a stiff, overdamped
    # mode; the closed form's ramp (h - sin(wh) / w) / (w^2 h) cancels, losing 1e-16 / (omega h)^2 (2.6e-12 at
    # omega h = 0.01, measured)
    wh2 = omega2 * h * h
    rtol = 5e-12 + (3e-16 / wh2 if wh2 else 0.0)
    for key, value in expected.items():
        assert step[key][0] == pytest.approx(value, rel=rtol, abs=0.0), key


def test_modal_step_broadcasts_modes_against_steps():
    omega2 = np.array([0.0, 100.0, 4e6])
    h = np.array([[1e-3], [2e-3]])
    step = common.modal_step(omega2[None, :], h)
    assert step["d0"].shape == (2, 3)
    for i, hi in enumerate(h[:, 0]):
        for j, w2 in enumerate(omega2):
            single = common.modal_step(np.array([w2]), hi)
            for key in common.MODAL_STEP_KEYS:
                assert step[key][i, j] == single[key][0]
    assert step["disp_const"][0, 0] == 1e-3**2 / 2 and step["disp_ramp"][1, 0] == 2e-3**2 / 6  # the rigid mode
