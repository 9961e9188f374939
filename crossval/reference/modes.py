"""Natural frequencies: the clamped-free beam with tip mass (Table 3) and the Duffing main body (Table 2)."""

from __future__ import annotations

import functools
import math
from typing import Sequence

import numpy as np
from scipy import integrate, linalg, optimize

from .beam import assemble_beam

#: paper Table 3, critical-component frequencies [Hz] ("s^-1" in the paper)
PAPER_TABLE3_HZ = (195.63, 1967.7, 6144.4, 12689.0, 21613.0)
#: paper Table 2, main-component frequency by the variational iteration method [Hz], keyed by e [N/cm^3]
PAPER_TABLE2_HZ = {72: 14.32, 216: 18.55, 500: 22.72, 1000: 26.91}


def frequency_equation(b, mu):
    """Clamped-free beam with tip mass, divided by cosh b to stay finite: zero at the eigenvalues b (numbers, or
    arrays that broadcast: the batched drops' bisection, :func:`first_bending_frequency_batch`)."""
    if isinstance(b, float) and isinstance(mu, float):  # the scalar root search: math, as fast as it gets
        return 1.0 / math.cosh(b) + math.cos(b) + mu * b * (math.cos(b) * math.tanh(b) - math.sin(b))
    return 1.0 / np.cosh(b) + np.cos(b) + mu * b * (np.cos(b) * np.tanh(b) - np.sin(b))


def analytic_frequencies(beam, count: int = 5) -> np.ndarray:
    """First ``count`` bending frequencies [Hz] from the exact frequency equation (PHYSICS.md)."""
    b = np.array(_frequency_roots(beam.tip_mass / beam.beam_mass, count))
    omega = b**2 / beam.length**2 * math.sqrt(beam.bending_stiffness / beam.mass_per_length)
    return omega / (2 * math.pi)


@functools.lru_cache(maxsize=512)
def _frequency_roots(mu: float, count: int) -> tuple[float, ...]:
    """The first ``count`` roots b of :func:`frequency_equation` at the tip-mass ratio ``mu``, kept per (mu,
    count): the search costs ~30 ms and one ``all`` asks it hundreds of times of a few beams (the plan checks, the
    validity envelope, the calibrations)."""
    roots = []
    grid = np.linspace(1e-3, (count + 2) * math.pi, 4000 * (count + 2))
    values = np.array([frequency_equation(b, mu) for b in grid])
    for i in np.nonzero(np.sign(values[:-1]) != np.sign(values[1:]))[0]:
        roots.append(optimize.brentq(frequency_equation, grid[i], grid[i + 1], args=(mu,), xtol=1e-14))
        if len(roots) == count:
            break
    return tuple(roots)


def fem_frequencies(beam, n_elements: int, count: int = 5) -> np.ndarray:
    """First ``count`` frequencies [Hz] of the Hermite FEM beam clamped at x = 0 (generalized eigenproblem)."""
    mass, stiffness = assemble_beam(beam.bending_stiffness, beam.mass_per_length, beam.length,
                                    n_elements, beam.tip_mass)
    free = slice(2, None)
    eigvals = linalg.eigh(stiffness[free, free], mass[free, free], eigvals_only=True)
    return np.sqrt(np.abs(eigvals[:count])) / (2 * math.pi)


def duffing_amplitude(mass: float, k0: float, e: float, velocity: float) -> float:
    """Amplitude A of the Duffing oscillator started at y = 0 with speed ``velocity`` (energy balance)."""
    energy = 0.5 * mass * velocity**2
    if e == 0:
        return math.sqrt(2 * energy / k0)
    # e A^4 / 4 + k0 A^2 / 2 = energy, a quadratic in A^2
    a2 = (-k0 / 2 + math.sqrt(k0**2 / 4 + e * energy)) / (e / 2)
    return math.sqrt(a2)


def duffing_period_exact(mass: float, k0: float, e: float, velocity: float) -> float:
    """Exact period [s] of m y'' + k0 y + e y^3 = 0 by energy quadrature.

    With y = A sin(theta) the integrand of T = 4 int_0^A dy / y' is smooth:
    T = 4 int_0^{pi/2} dtheta / sqrt((2/m)(k0/2 + e A^2 (1 + sin^2 theta) / 4)).
    """
    amp = duffing_amplitude(mass, k0, e, velocity)
    integrand = lambda th: 1.0 / math.sqrt((2.0 / mass) * (k0 / 2 + e * amp**2 * (1 + math.sin(th) ** 2) / 4))
    value, _ = integrate.quad(integrand, 0.0, math.pi / 2, epsabs=0.0, epsrel=1e-13)
    return 4.0 * value


def main_motion_step(scenario, per_main_period: float, per_pulse: float) -> float:
    """The step [s] that resolves the main body's motion: its (Duffing) period at the drop's energy by
    ``per_main_period`` steps, or a prescribed pulse's duration by ``per_pulse`` (its own frequency, 1 / (2 T), is
    not what a known smooth force needs). Every in-house solver's automatic step is the smaller of this and its
    beam criterion."""
    excitation = getattr(scenario, "excitation", None)
    if excitation is not None and excitation.prescribed:
        return excitation.duration / per_pulse
    return 1.0 / (main_body_frequencies(scenario)["exact_hz"] * per_main_period)


def duffing_frequency_harmonic_balance(mass: float, k0: float, e: float, velocity: float) -> float:
    """First-order harmonic balance (= first-order VIM) frequency [Hz]: omega^2 = (k0 + 3/4 e A^2) / m."""
    amp = duffing_amplitude(mass, k0, e, velocity)
    return math.sqrt((k0 + 0.75 * e * amp**2) / mass) / (2 * math.pi)


def main_body_frequencies(scenario) -> dict[str, float]:
    """Main-component frequency [Hz] for the drop energy: exact and harmonic balance (Table 2).

    A prescribed pulse (``excitation.kind`` not ``drop``) has no cushion frequency: its own, ``1 / (2 T)`` (the
    half-sine is half a period), is what the steps must resolve; the amplitude is the body's travel over it.
    """
    excitation = getattr(scenario, "excitation", None)
    if excitation is not None and excitation.prescribed:
        frequency = 0.5 / excitation.duration
        return {"exact_hz": frequency, "harmonic_balance_hz": frequency,
                "amplitude_m": float(excitation.displacement(excitation.duration))}
    args = (scenario.main_body.mass, scenario.cushion.k0, scenario.cushion.e, scenario.drop.impact_velocity)
    return {
        "exact_hz": 1.0 / duffing_period_exact(*args),
        "harmonic_balance_hz": duffing_frequency_harmonic_balance(*args),
        "amplitude_m": duffing_amplitude(*args),
    }


#: the Gauss-Legendre rule of :func:`main_body_frequency_batch` (the period integrand is smooth: exact to round-off)
_GAUSS = np.polynomial.legendre.leggauss(48)


def first_bending_frequency_batch(beams: Sequence) -> np.ndarray:
    """f1 [Hz] of many clamped-free beams with tip masses at once (the batched drops' automatic steps): the first
    root of :func:`frequency_equation` by a vectorised bisection to round-off, the root of
    :func:`analytic_frequencies` ``(beam, 1)`` (within 1e-13)."""
    mu = np.array([b.tip_mass / b.beam_mass for b in beams], float)
    lo, hi = np.full(mu.shape, 1e-3), np.full(mu.shape, 1.8751040687119611)  # the mu = 0 root bounds the first
    hi = hi * (1 + 1e-12)

    # each pass halves the bracket until its ends are adjacent doubles (then hi - lo = ulp(hi) <= 2.2e-16 hi passes
    # the test): from [1e-3, 1.88] that is at most log2(1.88 / (4e-16 * 1e-3)) < 63 passes, so 200 is never reached
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        below = frequency_equation(mid, mu) > 0
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
        if np.all(hi - lo <= 4e-16 * hi):
            break
    b = 0.5 * (lo + hi)
    stiff = np.array([math.sqrt(x.bending_stiffness / x.mass_per_length) / x.length**2 for x in beams])
    return b**2 * stiff / (2 * math.pi)


def main_body_frequency_batch(scenarios: Sequence) -> np.ndarray:
    """Exact Duffing frequency [Hz] of many drops at once (:func:`main_body_frequencies` ``["exact_hz"]``,
    vectorised: 48-point Gauss-Legendre on the same smooth integrand as :func:`duffing_period_exact`, exact to
    round-off)."""
    m = np.array([s.main_body.mass for s in scenarios], float)
    k0 = np.array([s.cushion.k0 for s in scenarios], float)
    e = np.array([s.cushion.e for s in scenarios], float)
    v = np.array([s.drop.impact_velocity for s in scenarios], float)
    energy = 0.5 * m * v**2
    with np.errstate(divide="ignore", invalid="ignore"):
        a2 = np.where(e > 0, (-k0 / 2 + np.sqrt(k0**2 / 4 + e * energy)) / (e / 2), 2 * energy / k0)
    x, w = _GAUSS
    theta = (x + 1) * np.pi / 4
    integrand = 1.0 / np.sqrt((2.0 / m)[:, None] * (k0[:, None] / 2 + (e * a2)[:, None] * (1 + np.sin(theta) ** 2) / 4))
    return 1.0 / (4.0 * (integrand @ (w * np.pi / 4)))


# ============================================================================ analytic modes and base pulses
def analytic_modes(beam, count: int = 8, points: int = 256) -> dict[str, np.ndarray]:
    """The first ``count`` exact modes of the clamped-free beam with tip mass (see :func:`_analytic_modes`)."""
    return {key: np.array(value) for key, value in _analytic_modes(beam, count, points).items()}


@functools.lru_cache(maxsize=64)
def _analytic_modes(beam, count: int, points: int) -> dict[str, tuple]:
    """The first ``count`` exact modes of the clamped-free beam with tip mass, for base excitation.

    Mode ``i``: ``phi(x) = cosh bx/L - cos bx/L - s (sinh bx/L - sin bx/L)``, ``s = (cosh b + cos b) / (sinh b +
    sin b)`` (zero moment at the tip; the tip mass's shear condition is the frequency equation), evaluated in the
    form ``((1 - s) e^{bx/L} + (1 + s) e^{-bx/L}) / 2`` so high modes do not cancel.  Returned per mode: ``omega``
    [rad/s]; ``gain = Gamma / M`` with ``Gamma = int rho A phi dx + m2 phi(L)`` and ``M = int rho A phi^2 dx + m2
    phi(L)^2`` (a base acceleration ``a`` drives ``q'' + omega^2 q = -gain a``); ``tip = phi(L)``; ``root_curvature
    = phi''(0) = 2 b^2 / L^2``.
    """
    hz = analytic_frequencies(beam, count)
    omega = 2 * math.pi * hz
    length = beam.length
    b = np.sqrt(omega * length**2 / math.sqrt(beam.bending_stiffness / beam.mass_per_length))
    xi, weights = np.polynomial.legendre.leggauss(points)
    xi, weights = 0.5 * (xi + 1.0), 0.5 * weights
    xi = np.append(xi, 1.0)  # the last column is the tip
    bx = np.outer(b, xi)
    s = (np.cosh(b) + np.cos(b)) / (np.sinh(b) + np.sin(b))
    # 1 - s = (sin b - cos b - e^-b) / (sinh b + sin b); times e^{b xi}, scaled by e^-b to stay finite
    denominator = 0.5 * (1.0 - np.exp(-2.0 * b)) + np.sin(b) * np.exp(-b)
    growing = ((np.sin(b) - np.cos(b) - np.exp(-b)) / denominator)[:, None] * np.exp(bx - b[:, None])
    shape = 0.5 * (growing + (1.0 + s)[:, None] * np.exp(-bx)) - np.cos(bx) + s[:, None] * np.sin(bx)
    line = beam.mass_per_length * length
    tip = shape[:, -1]
    participation = line * shape[:, :-1] @ weights + beam.tip_mass * tip
    modal_mass = line * shape[:, :-1] ** 2 @ weights + beam.tip_mass * tip**2
    return {"omega": tuple(omega), "gain": tuple(participation / modal_mass), "tip": tuple(tip),
            "root_curvature": tuple(2.0 * b**2 / length**2)}


def half_sine_mode_response(omega: float, peak: float, duration: float, t) -> tuple[np.ndarray, np.ndarray]:
    """Closed form of ``q'' + omega^2 q = peak sin(pi t / T)`` on ``[0, T]`` (0 after), from rest: ``(q, q')``.

    On the pulse ``q = peak (sin W t - (W / omega) sin omega t) / (omega^2 - W^2)`` with ``W = pi / T`` (at
    resonance its limit ``peak (sin omega t - omega t cos omega t) / (2 omega^2)``); after it, the free vibration
    from ``q(T), q'(T)``.
    """
    t = np.asarray(t, dtype=float)
    big = math.pi / duration

    def on_pulse(tau):
        if abs(omega - big) <= 1e-9 * omega:
            q = peak * (np.sin(omega * tau) - omega * tau * np.cos(omega * tau)) / (2 * omega**2)
            rate = peak * tau * np.sin(omega * tau) / 2
        else:
            scale = peak / (omega**2 - big**2)
            q = scale * (np.sin(big * tau) - big / omega * np.sin(omega * tau))
            rate = scale * big * (np.cos(big * tau) - np.cos(omega * tau))
        return q, rate

    inside = np.clip(t, 0.0, duration)
    q, rate = on_pulse(inside)
    q_end, rate_end = on_pulse(np.float64(duration))
    after = np.maximum(t - duration, 0.0)
    late = t > duration
    q = np.where(late, q_end * np.cos(omega * after) + rate_end / omega * np.sin(omega * after), q)
    rate = np.where(late, -q_end * omega * np.sin(omega * after) + rate_end * np.cos(omega * after), rate)
    return q, rate


def half_sine_base_response(beam, peak: float, duration: float, t, count: int = 8) -> dict[str, np.ndarray]:
    """Undamped response of the cantilever to the half-sine base deceleration ``y1_tt = -peak sin(pi t / T)``
    (crossval's ``excitation.kind = "half-sine"``) by the superposition of ``count`` exact modes, each in closed
    form (:func:`half_sine_mode_response`): ``tip_rel_disp`` and ``root_stress`` (``-E c w''(0)``) histories."""
    modes = analytic_modes(beam, count)
    tip = np.zeros(np.shape(t))
    curvature = np.zeros(np.shape(t))
    for omega, gain, at_tip, at_root in zip(modes["omega"], modes["gain"], modes["tip"], modes["root_curvature"]):
        q, _ = half_sine_mode_response(omega, gain * peak, duration, t)
        tip += at_tip * q
        curvature += at_root * q
    return {"tip_rel_disp": tip, "root_stress": -beam.youngs_modulus * beam.fibre_distance * curvature}
