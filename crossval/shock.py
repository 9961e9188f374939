"""Shock analysis of acceleration histories: shock response spectrum, deceleration pulse, half-sine pulses.

Pure numpy/scipy functions, no I/O, no plotting.  Sign convention of the drop: downward positive, so the
cushion's push on the falling main body is a *negative* acceleration ``y1_tt < 0``.

Shock response spectrum (SRS)
-----------------------------
A single-degree-of-freedom oscillator (natural frequency ``f_n``, ``omega = 2 pi f_n``, damping ratio
``zeta = 1 / (2 Q)``) is shaken through its base by the acceleration ``a(t)``.  With the relative
displacement ``u = x - z`` (mass minus base)::

    u'' + 2 zeta omega u' + omega^2 u = -a(t),     x'' = -(2 zeta omega u' + omega^2 u)   (absolute acc.)

The maximax SRS is ``max_t |x''(t)|`` over the record *and* the free vibration after it, per ``f_n``;
the pseudo-velocity SRS is ``omega max_t |u(t)|``.  Both start from rest at the first sample.

The absolute acceleration is computed with Smallwood's ramp-invariant recursive filter (D. O. Smallwood,
"An improved recursive formula for calculating shock response spectra", Shock and Vibration Bulletin 51,
part 2, 1981, pp. 211-217; pyyeti's ``srs.absacce`` takes the same coefficients from ISO 18431-4:2007).
With ``dt`` the sample step::

    E = exp(-zeta omega dt),   K = omega_d dt,   omega_d = omega sqrt(1 - zeta^2)
    C = E cos K,   S = E sin K,   S' = S / K
    x''_i = b0 a_i + b1 a_{i-1} + b2 a_{i-2} + 2 C x''_{i-1} - E^2 x''_{i-2}
    b0 = 1 - S',   b1 = 2 (S' - C),   b2 = E^2 - S'

"Ramp invariant" means the recursion is the *exact* response to the input taken as linear between the
samples (first-order hold); the tests check the coefficients against that exact discretisation
(``scipy.signal.cont2discrete(method='foh')``), to which they are identical for any damping.  The
relative displacement uses the same exact first-order-hold discretisation of the state ``(u, u')``
(``Phi = expm(A dt)`` and the two hold integrals ``G_a = int_0^dt expm(A s) B ds``,
``G_b = int_0^dt expm(A s) B (dt - s)/dt ds``, read off one matrix exponential of the augmented
4 x 4 matrix, C. F. Van Loan, "Computing integrals involving the matrix exponential", IEEE Trans. Autom.
Control 23(3), 1978), turned into a second-order recursion with the same poles.

Errors.  For content at the oscillator's own frequency the ramp-invariant model has the bias
``1 - sinc^2(f_n / f_s)`` (linear interpolation of a sine), and the largest response between two samples
is missed by up to ``1 - cos(pi f_n / f_s)`` (the peak is picked from the samples); their sum is the
``error_bound`` reported per frequency: 8.1 % at ``f_s / f_n = 10``, 2.1 % at 20, 0.33 % at 50
(the same figures as pyyeti's ``srs.srs`` table).  Frequencies with fewer than ``points_per_cycle``
samples per period (default 10, pyyeti's minimum recommendation) are flagged ``accurate = False``.
Measured on a resonant sine dwell (Q = 10, 16 phases): -3.3 % to -7.4 % at 10 points per cycle, -2.3 % to
-4.9 % at 12, -0.8 % to -1.7 % at 20, -0.13 % to -0.30 % at 50; the bias alone (incommensurate sampling)
matches ``1 - sinc^2`` to 0.1 %.  On a half-sine the error is far below the bound (the pulse has little
content at high ``f_n``): 0.3 % worst at 20 kHz sampling, 4e-5 at 200 kHz, for 10 Hz - 10 kHz.

Residual response.  After the record the base acceleration is taken as zero: the record is extended by
zeros for one period of each natural frequency (a damped free vibration reaches its largest magnitude
within its first half period) and the maximum over that extension is the residual SRS.  The input is
linear between samples, so a record that does not end at zero acceleration ramps to zero over one step.

Undamped half-sine (closed form, derived in :func:`half_sine_srs_undamped`).  Pulse ``A sin(pi t/T)`` on
``0 <= t <= T``, ``r = 2 f_n T`` (the ratio of ``omega`` to the pulse's ``pi/T``)::

    residual  = A 2 r |cos(pi r / 2)| / |1 - r^2|                     (pi A / 2 at r = 1)
    primary   = A r sin(pi r) / (1 - r^2)                  for r < 1
              = A r / (r - 1) max_n sin(2 pi n / (r + 1))  for r > 1, n = 1 .. floor((r + 1)/2)
                (or the end value A r |sin(pi r)| / (r^2 - 1) where larger)

The residual is ``omega |F(omega)|`` with ``F`` the Fourier transform of the pulse (C. Lalanne,
"Mechanical Shock", Mechanical Vibration and Shock Analysis vol. 2, ISTE/Wiley, ch. on the residual
spectrum); these are the classical half-sine spectra (e.g. Harris' Shock and Vibration Handbook, ch. 8).

Equivalent half-sine
--------------------
A half-sine of peak ``A`` and duration ``T`` changes the velocity by ``dv = int a dt = 2 A T / pi``.
The drop's deceleration pulse is summarised by its peak ``A`` (largest magnitude), duration ``T`` and
``dv`` (trapezoid rule); two half-sines stand for it: the one with the same ``dv`` and peak (duration
``pi dv / (2 A)``), and the one with the same peak and duration (``dv = 2 A T / pi``).  The shape factor
``dv / (A T)`` is ``2/pi`` for a half-sine, 1 for a rectangle, 1/2 for a triangle.  Shock-machine
half-sine testing of packaged products (ASTM D3332, damage boundary) uses the same pulse.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "DEFAULT_Q", "DEFAULT_POINTS_PER_CYCLE", "srs_frequencies", "ShockResponseSpectrum", "srs",
    "srs_error_bound", "HalfSineSpectrum", "half_sine_srs_undamped", "HalfSinePulse", "half_sine_pulse",
    "DecelerationPulse", "equivalent_half_sine", "half_sine",
]

DEFAULT_Q = 10.0  #: amplification at resonance, 5 % damping: the usual SRS damping
DEFAULT_POINTS_PER_CYCLE = 10.0  #: fewest samples per natural period before a frequency is flagged inaccurate
_UNIFORM_RTOL = 1e-6  #: relative spread of the sample steps below which sampling is taken as uniform
_MAX_RESAMPLED = 20_000_000  #: most samples a non-uniform record is resampled to


# --------------------------------------------------------------------------------------------- frequencies

def srs_frequencies(lo: float = 10.0, hi: float = 10_000.0, octave_fraction: float = 12) -> np.ndarray:
    """Log-spaced natural frequencies ``lo * 2**(k / octave_fraction)`` [Hz] from ``lo`` up to ``hi``.

    Parameters
    ----------
    lo, hi : float
        First frequency and upper limit [Hz], ``0 < lo <= hi``.  ``hi`` is included only if it falls on the
        grid (within rounding): 10 Hz to 10 kHz at 1/12 octave gives 120 values, the last 9.76 kHz.
    octave_fraction : float
        Points per octave: 12 for a 1/12-octave spacing, 3 for third octaves.

    Returns
    -------
    numpy.ndarray
        Increasing frequencies [Hz].
    """
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
        raise ValueError(f"frequency limits must satisfy 0 < lo <= hi, got lo={lo}, hi={hi}")
    if not (math.isfinite(octave_fraction) and octave_fraction > 0):
        raise ValueError(f"octave_fraction must be positive, got {octave_fraction}")
    count = int(math.floor(octave_fraction * math.log2(hi / lo) + 1e-9)) + 1
    return lo * 2.0 ** (np.arange(count) / octave_fraction)


# --------------------------------------------------------------------------------------------- SRS

@dataclass(frozen=True)
class ShockResponseSpectrum:
    """Maximax absolute-acceleration SRS of a base acceleration, with its parts and accuracy flags.

    Attributes
    ----------
    frequencies : numpy.ndarray
        Natural frequencies [Hz].
    q : float
        Amplification ``Q = 1 / (2 zeta)`` (``inf``: undamped).
    maximax : numpy.ndarray
        ``max(primary, residual)``: the SRS [units of the input].
    primary : numpy.ndarray
        Largest ``|x''|`` while the record lasts.
    residual : numpy.ndarray
        Largest ``|x''|`` in the free vibration after the record (one natural period of zeros appended).
    pseudo_velocity : numpy.ndarray
        Maximax ``omega |u|`` over record and residual [input units times s].
    sample_rate : float
        Sample rate the filters ran at [Hz] (after resampling, if any).
    error_bound : numpy.ndarray
        A-priori worst-case relative error per frequency (see :func:`srs_error_bound`).
    accurate : numpy.ndarray
        ``sample_rate / frequencies >= points_per_cycle``, per frequency.
    points_per_cycle : float
        The threshold used for ``accurate``.
    resampled : bool
        Whether a non-uniform record was linearly resampled first.
    """

    frequencies: np.ndarray
    q: float
    maximax: np.ndarray
    primary: np.ndarray
    residual: np.ndarray
    pseudo_velocity: np.ndarray
    sample_rate: float
    error_bound: np.ndarray
    accurate: np.ndarray
    points_per_cycle: float
    resampled: bool

    @property
    def all_accurate(self) -> bool:
        """True when every frequency has at least ``points_per_cycle`` samples per period."""
        return bool(np.all(self.accurate))

    @property
    def accuracy_limit(self) -> float:
        """Highest natural frequency [Hz] not flagged: ``sample_rate / points_per_cycle``."""
        return self.sample_rate / self.points_per_cycle


def srs_error_bound(frequencies, sample_rate: float) -> np.ndarray:
    """Worst-case relative SRS error ``1 - sinc^2(f/fs) + 1 - cos(pi f/fs)`` of the ramp-invariant filter.

    The first term is the bias of taking the input as linear between samples for content at ``f``, the
    second the peak missed between two output samples (pyyeti ``srs.srs`` documents the same two terms).

    Parameters
    ----------
    frequencies : array_like
        Natural frequencies [Hz].
    sample_rate : float
        Sample rate [Hz].

    Returns
    -------
    numpy.ndarray
        Relative error bound per frequency (0.0814 at ``fs / f = 10``).
    """
    ratio = np.asarray(frequencies, dtype=float) / float(sample_rate)
    return (1.0 - np.sinc(ratio) ** 2) + (1.0 - np.cos(np.pi * ratio))


def srs(time, acceleration, frequencies=None, q: float = DEFAULT_Q, *,
        points_per_cycle: float = DEFAULT_POINTS_PER_CYCLE, resample: bool = True) -> ShockResponseSpectrum:
    """Maximax absolute-acceleration shock response spectrum of a base acceleration history.

    Parameters
    ----------
    time : array_like
        Strictly increasing sample times [s], at least 2.  Uniform sampling is needed: a non-uniform record
        is linearly interpolated onto a uniform grid with its smallest step when ``resample`` is True
        (exact for the ramp-invariant filter's own piecewise-linear reading of the input).
    acceleration : array_like
        Base acceleration at ``time`` (any unit; the SRS has the same).  The oscillator starts at rest at
        ``time[0]``: a constant such as gravity in the record acts as a step load, remove it first.
    frequencies : array_like, optional
        Natural frequencies [Hz], positive; default :func:`srs_frequencies` (10 Hz to 10 kHz, 1/12 oct).
    q : float
        Amplification ``Q = 1 / (2 zeta) > 0.5`` (underdamped); ``numpy.inf`` for an undamped oscillator.
    points_per_cycle : float
        Frequencies with fewer samples per natural period are flagged ``accurate = False``.
    resample : bool
        Resample a non-uniform record (True) or reject it with ``ValueError`` (False).

    Returns
    -------
    ShockResponseSpectrum
        Maximax, primary and residual absolute-acceleration spectra, pseudo-velocity, accuracy flags.

    Raises
    ------
    ValueError
        Malformed times or values, non-positive frequencies, ``q <= 0.5``, or non-uniform sampling with
        ``resample=False``.
    """
    from scipy import signal

    t = _times(time, minimum=2)
    a = _values(acceleration, t.size)
    freqs = srs_frequencies() if frequencies is None else np.atleast_1d(np.asarray(frequencies, dtype=float))
    if freqs.ndim != 1 or freqs.size == 0 or not np.all(np.isfinite(freqs)) or np.any(freqs <= 0):
        raise ValueError("natural frequencies must be a non-empty 1-D array of positive finite values")
    q = float(q)
    if not q > 0.5:
        raise ValueError(f"q must exceed 0.5 (underdamped oscillator), got {q}")
    if not (math.isfinite(points_per_cycle) and points_per_cycle > 0):
        raise ValueError(f"points_per_cycle must be positive, got {points_per_cycle}")

    dt, resampled = _uniform_step(t), False
    if dt is None:
        if not resample:
            raise ValueError("sample times must be uniform (or pass resample=True)")
        t, a = _resample_uniform(t, a)
        dt, resampled = float(t[1] - t[0]), True
    fs = 1.0 / dt
    zeta = 0.0 if math.isinf(q) else 0.5 / q

    n = a.size
    pad = int(math.ceil(fs / freqs.min())) + 2  # one period of the lowest frequency, and the ramp to zero
    extended = np.concatenate([a, np.zeros(pad)])
    primary, residual, pseudo = (np.empty(freqs.size) for _ in range(3))
    for i, f in enumerate(freqs):
        stop = n + int(math.ceil(fs / f)) + 2  # one period of this frequency is enough for its residual
        x = extended[:stop]
        b_acc, den = _smallwood_coefficients(f, zeta, dt)
        response = signal.lfilter(b_acc, den, x)
        primary[i] = np.max(np.abs(response[:n]))
        residual[i] = np.max(np.abs(response[n:]))
        b_pv, den_pv = _pseudo_velocity_coefficients(f, zeta, dt)
        pseudo[i] = np.max(np.abs(signal.lfilter(b_pv, den_pv, x)))
    return ShockResponseSpectrum(
        frequencies=freqs, q=q, maximax=np.maximum(primary, residual), primary=primary, residual=residual,
        pseudo_velocity=pseudo, sample_rate=fs, error_bound=srs_error_bound(freqs, fs),
        accurate=fs / freqs >= points_per_cycle, points_per_cycle=float(points_per_cycle), resampled=resampled)


def _smallwood_coefficients(f: float, zeta: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Smallwood's ramp-invariant absolute-acceleration filter ``(b, a)`` for ``scipy.signal.lfilter``."""
    omega = 2.0 * math.pi * f
    e = math.exp(-zeta * omega * dt)
    k = omega * math.sqrt(1.0 - zeta * zeta) * dt
    c = e * math.cos(k)
    s_ratio = e * math.sin(k) / k
    return (np.array([1.0 - s_ratio, 2.0 * (s_ratio - c), e * e - s_ratio]),
            np.array([1.0, -2.0 * c, e * e]))


def _pseudo_velocity_coefficients(f: float, zeta: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact first-order-hold filter from base acceleration to ``omega u`` (relative displacement times omega).

    State ``s = (u, u')``, ``s' = A s + B a`` with ``A = [[0, 1], [-w^2, -2 zeta w]]``, ``B = (0, -1)``.  For
    ``a`` linear over a step, ``s_{i+1} = Phi s_i + (G_a - G_b) a_i + G_b a_{i+1}``; with
    ``Phi = [[p11, p12], [p21, p22]]`` the transfer function of ``u`` is
    ``(g1[0] + (g0[0] - p22 g1[0] + p12 g1[1]) z^-1 + (p12 g0[1] - p22 g0[0]) z^-2) / (1 - tr(Phi) z^-1
    + det(Phi) z^-2)`` (``g0 = G_a - G_b``, ``g1 = G_b``), free of the cancellation that a generic
    state-space to transfer-function conversion suffers when ``omega dt`` is small.
    """
    from scipy import linalg

    omega = 2.0 * math.pi * f
    augmented = np.zeros((4, 4))
    augmented[0, 1] = dt
    augmented[1, 0], augmented[1, 1], augmented[1, 2] = -omega * omega * dt, -2.0 * zeta * omega * dt, -dt
    augmented[2, 3] = 1.0
    block = linalg.expm(augmented)
    phi, g_a, g_b = block[:2, :2], block[:2, 2], block[:2, 3]
    g0, g1 = g_a - g_b, g_b
    numerator = omega * np.array([
        g1[0],
        g0[0] - phi[1, 1] * g1[0] + phi[0, 1] * g1[1],
        phi[0, 1] * g0[1] - phi[1, 1] * g0[0],
    ])
    return numerator, np.array([1.0, -np.trace(phi), np.linalg.det(phi)])


# --------------------------------------------------------------------------------------------- half-sine SRS

@dataclass(frozen=True)
class HalfSineSpectrum:
    """Closed-form undamped SRS of a half-sine pulse (see :func:`half_sine_srs_undamped`)."""

    frequencies: np.ndarray  #: natural frequencies [Hz]
    primary: np.ndarray  #: largest |absolute acceleration| during the pulse
    residual: np.ndarray  #: amplitude of the free vibration after the pulse
    maximax: np.ndarray  #: max(primary, residual)
    pseudo_velocity: np.ndarray  #: maximax / omega (undamped: |x''| = omega^2 |u|)


def half_sine_srs_undamped(frequencies, peak: float, duration: float) -> HalfSineSpectrum:
    """Exact primary, residual and maximax SRS of a half-sine base acceleration for an undamped oscillator.

    Parameters
    ----------
    frequencies : array_like
        Natural frequencies [Hz], positive.
    peak : float
        Pulse peak ``A`` (its sign does not matter: the spectra are magnitudes).
    duration : float
        Pulse duration ``T`` [s], positive.

    Returns
    -------
    HalfSineSpectrum

    Notes
    -----
    Derivation.  Base acceleration ``a = A sin(p t)`` on ``[0, T]``, ``p = pi / T``; oscillator
    ``u'' + w^2 u = -a``, at rest at ``t = 0``; ``r = w / p = 2 f_n T``.  For ``r != 1``::

        u(t) = -A / (w^2 - p^2) (sin p t - (p / w) sin w t)
        x''(t) = -w^2 u = A r^2 / (r^2 - 1) (sin th - sin(r th) / r),   th = p t in [0, pi]

    *Primary.*  ``d/dth (sin th - sin(r th)/r) = cos th - cos r th = 0`` at ``th = 2 pi n / (r + 1)`` or
    ``2 pi n / (r - 1)``.  At the first family ``sin(r th) = -sin th`` and ``x'' = A r/(r-1) sin th``; at the
    second ``sin(r th) = sin th`` and ``x'' = A r/(r+1) sin th``, smaller.  Inside ``[0, pi]`` the first
    family needs ``1 <= n <= (r + 1)/2``, so for ``r > 1`` the primary maximum is
    ``A r/(r-1) max_n sin(2 pi n/(r+1))`` (or the end value ``A r |sin(pi r)| / (r^2 - 1)``, whichever is
    larger); for ``r < 1`` no extremum lies inside and the maximum is the end value
    ``A r sin(pi r) / (1 - r^2)``.

    *Residual.*  For ``t > T`` the oscillator rings freely; for an undamped one the amplitude is
    ``w |F(w)|`` with ``F(w) = int_0^T a e^{-i w t} dt``, ``|F(w)| = 2 A p |cos(w T/2)| / |p^2 - w^2|``, so
    ``residual = A 2 r |cos(pi r/2)| / |1 - r^2|``, e.g. ``A 4 f_n T |cos(pi f_n T)| / |1 - 4 f_n^2 T^2|``.

    *r = 1* (``f_n T = 1/2``): ``x'' = (A/2)(sin th - th cos th)``, largest at ``th = pi``: primary and
    residual are both ``pi A / 2``.

    For ``r < 1`` the residual dominates (``2 cos(pi r/2) >= sin(pi r)``); for large ``r`` the primary
    tends to ``A`` (the oscillator follows the base).
    """
    f = np.atleast_1d(np.asarray(frequencies, dtype=float))
    if f.ndim != 1 or not np.all(np.isfinite(f)) or np.any(f <= 0):
        raise ValueError("natural frequencies must be a 1-D array of positive finite values")
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be positive, got {duration}")
    amp = abs(float(peak))
    r = 2.0 * f * duration
    near_one = np.abs(r - 1.0) < 1e-9
    rs = np.where(near_one, 2.0, r)  # placeholder where the closed forms are 0/0
    residual = amp * 2.0 * rs * np.abs(np.cos(np.pi * rs / 2.0)) / np.abs(1.0 - rs ** 2)
    end_value = amp * rs * np.abs(np.sin(np.pi * rs)) / np.abs(rs ** 2 - 1.0)
    n_max = np.floor((rs + 1.0) / 2.0)
    best = np.zeros_like(rs)
    for n in (np.floor((rs + 1.0) / 4.0), np.ceil((rs + 1.0) / 4.0)):
        n = np.clip(n, 1.0, np.maximum(n_max, 1.0))
        best = np.maximum(best, np.sin(2.0 * np.pi * n / (rs + 1.0)))
    interior = np.where(rs > 1.0, amp * rs / np.abs(rs - 1.0) * best, 0.0)
    primary = np.maximum(interior, end_value)
    primary = np.where(near_one, amp * np.pi / 2.0, primary)
    residual = np.where(near_one, amp * np.pi / 2.0, residual)
    maximax = np.maximum(primary, residual)
    return HalfSineSpectrum(f, primary, residual, maximax, maximax / (2.0 * np.pi * f))


# --------------------------------------------------------------------------------------------- pulses

def half_sine(t, peak: float, duration: float, start: float = 0.0, *, exact_ends: bool = False):
    """The half-sine pulse ``peak sin(pi (t - start) / duration)`` on ``[start, start + duration]``, 0 outside: a
    shock machine's acceleration (velocity change ``2 peak duration / pi``).

    Two evaluations of the same function, each kept because results rest on it:

    - default, the phase ``pi (t - start) / duration`` as written: the scenario's prescribed pulse that every
      engine is driven by (its stored baselines were run on it; the symmetric form moves Exudyn's pulse runs past
      their noise bands). ``sin(pi)`` leaves 1.2e-16 of the peak at the end;
    - ``exact_ends``: ``sin(pi min(p, 1 - p))`` of the phase ``p = (t - start) / duration``, symmetric about the
      middle and exactly 0 at both ends, for a pulse that is sampled and then read back
      (:class:`crossval.shock.HalfSinePulse`: the equivalent half-sine of a sampled pulse ends on its last sample).

    A Python number ``t`` (the simulators' per-step callbacks) gives a float by ``math``, anything else an array
    (0-d for a 0-d array).
    """
    if exact_ends:
        t = np.asarray(t, dtype=float)
        phase = (t - start) / duration
        inside = (phase >= 0.0) & (phase <= 1.0)
        phase = np.clip(phase, 0.0, 1.0)
        return np.where(inside, peak * np.sin(np.pi * np.minimum(phase, 1.0 - phase)), 0.0)
    if isinstance(t, (int, float)):
        return peak * math.sin(math.pi * (t - start) / duration) if 0.0 <= t - start <= duration else 0.0
    t = np.asarray(t, dtype=float)
    inside = (t - start >= 0.0) & (t - start <= duration)
    return np.where(inside, peak * np.sin(np.pi * np.clip(t - start, 0.0, duration) / duration), 0.0)


@dataclass(frozen=True)
class HalfSinePulse:
    """Half-sine acceleration pulse ``peak sin(pi (t - start) / duration)`` on ``[start, start + duration]``.

    Call it with times [s] to get the acceleration (zero outside the pulse).
    """

    peak: float  #: signed peak acceleration
    duration: float  #: [s]
    start: float = 0.0  #: [s]

    @property
    def velocity_change(self) -> float:
        """``int a dt = 2 peak duration / pi`` (signed like ``peak``)."""
        return 2.0 * self.peak * self.duration / math.pi

    @property
    def end(self) -> float:
        """End time of the pulse [s]."""
        return self.start + self.duration

    def __call__(self, t):
        """Acceleration at the times ``t`` (scalar or array); zero outside ``[start, end]``."""
        out = half_sine(t, self.peak, self.duration, self.start, exact_ends=True)
        return float(out) if out.ndim == 0 else out


def half_sine_pulse(peak: float, duration: float, start: float = 0.0) -> HalfSinePulse:
    """Half-sine acceleration pulse for a shock-machine excitation.

    Parameters
    ----------
    peak : float
        Peak acceleration (signed, any unit).
    duration : float
        Pulse duration [s], positive.
    start : float
        Start time [s].

    Returns
    -------
    HalfSinePulse
        Callable ``a(t)``, zero outside ``[start, start + duration]``; ``.velocity_change`` is
        ``2 peak duration / pi``.
    """
    if not (math.isfinite(peak) and math.isfinite(start)):
        raise ValueError(f"peak and start must be finite, got peak={peak}, start={start}")
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be positive, got {duration}")
    return HalfSinePulse(float(peak), float(duration), float(start))


@dataclass(frozen=True)
class DecelerationPulse:
    """The main body's deceleration pulse and the half-sines that stand for it.

    Attributes
    ----------
    start, end, duration : float
        Where the acceleration crosses into and out of the pulse (linear interpolation between samples) [s].
    peak : float
        The pulse's sample of largest magnitude (signed: negative for a cushion pulse, downward positive).
    peak_time : float
        Its time [s].
    velocity_change : float
        ``int_start^end a dt`` (trapezoid rule over the samples and the interpolated crossings), signed.
    shape_factor : float
        ``velocity_change / (peak duration)``: ``2/pi`` for a half-sine.
    same_velocity_change : HalfSinePulse
        Same peak and velocity change: duration ``pi dv / (2 peak)``, from ``start``.
    same_peak_duration : HalfSinePulse
        Same peak and duration (its velocity change is ``2 peak duration / pi``), from ``start``.
    complete : bool
        False when the pulse is already on at the first sample or still on at the last: it is truncated.
    """

    start: float
    end: float
    duration: float
    peak: float
    peak_time: float
    velocity_change: float
    shape_factor: float
    same_velocity_change: HalfSinePulse
    same_peak_duration: HalfSinePulse
    complete: bool


def equivalent_half_sine(time, acceleration, *, sign: int = -1, threshold: float = 0.0) -> DecelerationPulse:
    """Find the first deceleration pulse of a drop and its equivalent half-sines.

    The pulse is the first contiguous interval where ``sign * acceleration > threshold``: with the drop's
    downward-positive convention the cushion pushes the body up, ``y1_tt < 0``, hence ``sign = -1``.

    Parameters
    ----------
    time : array_like
        Strictly increasing sample times [s], at least 3 (need not be uniform).
    acceleration : array_like
        Acceleration at ``time``.
    sign : {-1, 1}
        Sign of the acceleration during the pulse.
    threshold : float
        Level, non-negative, that ``sign * acceleration`` must exceed (0: any push counts).

    Returns
    -------
    DecelerationPulse

    Raises
    ------
    ValueError
        Malformed input, or no sample in the pulse.
    """
    t = _times(time, minimum=3)
    a = _values(acceleration, t.size)
    if sign not in (-1, 1):
        raise ValueError(f"sign must be -1 or +1, got {sign}")
    if not (math.isfinite(threshold) and threshold >= 0):
        raise ValueError(f"threshold must be non-negative, got {threshold}")
    level = sign * a - threshold  # > 0 inside the pulse
    inside = np.flatnonzero(level > 0)
    if inside.size == 0:
        raise ValueError(f"no pulse: sign * acceleration never exceeds {threshold}")
    first = int(inside[0])
    outside_after = np.flatnonzero(level[first:] <= 0)
    last = t.size - 1 if outside_after.size == 0 else first + int(outside_after[0]) - 1

    def crossing(i, j):  # time where level changes sign between samples i (outside) and j (inside)
        return t[i] + (t[j] - t[i]) * level[i] / (level[i] - level[j])

    start = t[first] if first == 0 else crossing(first - 1, first)
    end = t[last] if last == t.size - 1 else crossing(last + 1, last)
    times, values = [t[first:last + 1]], [a[first:last + 1]]
    if first > 0:
        times.insert(0, [start])
        values.insert(0, [np.interp(start, t[first - 1:first + 1], a[first - 1:first + 1])])
    if last < t.size - 1:
        times.append([end])
        values.append([np.interp(end, t[last:last + 2], a[last:last + 2])])
    pt, pa = np.concatenate(times), np.concatenate(values)
    from scipy import integrate

    dv = float(integrate.trapezoid(pa, pt))
    k = first + int(np.argmax(np.abs(a[first:last + 1])))
    peak, duration = float(a[k]), float(end - start)
    return DecelerationPulse(
        start=float(start), end=float(end), duration=duration, peak=peak, peak_time=float(t[k]),
        velocity_change=dv, shape_factor=dv / (peak * duration) if duration > 0 else math.nan,
        same_velocity_change=HalfSinePulse(peak, math.pi * dv / (2.0 * peak), float(start)),
        same_peak_duration=HalfSinePulse(peak, duration, float(start)),
        complete=first > 0 and last < t.size - 1)


# --------------------------------------------------------------------------------------------- helpers

def _times(t, minimum: int) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < minimum:
        raise ValueError(f"sample times must be a 1-D array of at least {minimum} values, got shape {t.shape}")
    if not np.all(np.isfinite(t)) or not np.all(np.diff(t) > 0):
        raise ValueError("sample times must be finite and strictly increasing")
    return t


def _values(y, size: int) -> np.ndarray:
    y = np.asarray(y, dtype=float)
    if y.shape != (size,):
        raise ValueError(f"values must be 1-D like the times ({size},), got shape {y.shape}")
    if not np.all(np.isfinite(y)):
        raise ValueError("values must be finite")
    return y


def _uniform_step(t: np.ndarray) -> float | None:
    """The step of a uniform grid, or None when the steps spread more than ``_UNIFORM_RTOL``."""
    steps = np.diff(t)
    dt = float((t[-1] - t[0]) / (t.size - 1))
    return dt if np.allclose(steps, dt, rtol=_UNIFORM_RTOL, atol=0.0) else None


def _resample_uniform(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Linear interpolation onto the uniform grid whose step is the record's smallest."""
    dt = float(np.min(np.diff(t)))
    count = int(math.floor((t[-1] - t[0]) / dt + 1e-9)) + 1
    if count > _MAX_RESAMPLED:
        raise ValueError(f"resampling the non-uniform record at its smallest step needs {count} samples: "
                         "resample it to a uniform grid first")
    grid = t[0] + dt * np.arange(count)
    return grid, np.interp(grid, t, y)
