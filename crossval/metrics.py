"""Comparison metrics on 1-D arrays: alignment, peak errors, NRMSE, Sprague-Geers, ISO/TS 18571, tolerances.

Pure functions, no plotting, no I/O. Signals compared sample by sample must share one time base:
build it with :func:`common_time_base` and :func:`resample`. ``ref`` is the reference (the "measured"
curve of the validation literature), ``cmp`` the curve being judged (the "computed" one).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "common_time_base", "resample", "estimate_time_shift", "peak_relative_error", "peak_time_difference",
    "nrmse", "sprague_geers", "IsoRating", "iso18571", "iso_grade", "channel_range", "Tolerance",
]


# --------------------------------------------------------------------------------------------- alignment

def common_time_base(t_ref, t_cmp, dt: float | None = None) -> np.ndarray:
    """Uniform time grid over the overlap of two sample-time windows.

    Parameters
    ----------
    t_ref, t_cmp : array_like
        Increasing sample times [s] of the two signals.
    dt : float, optional
        Grid step [s]; default is the coarser of the two median steps, so that neither signal is
        interpolated to a resolution it does not have.

    Returns
    -------
    numpy.ndarray
        ``start + k * dt`` for every ``k`` that stays inside the overlap ``[start, end]``.
    """
    t_ref, t_cmp = _times(t_ref), _times(t_cmp)
    if dt is None:
        dt = max(float(np.median(np.diff(t_ref))), float(np.median(np.diff(t_cmp))))
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"time step must be positive and finite, got {dt}")
    start, end = max(t_ref[0], t_cmp[0]), min(t_ref[-1], t_cmp[-1])
    if end <= start:
        raise ValueError(f"time windows do not overlap: [{t_ref[0]}, {t_ref[-1]}] and [{t_cmp[0]}, {t_cmp[-1]}]")
    # the small slack keeps the end point when (end - start) / dt is an integer up to rounding
    count = int(math.floor((end - start) / dt + 1e-9)) + 1
    return start + dt * np.arange(count)


def resample(t, y, t_new) -> np.ndarray:
    """Linear interpolation of samples ``(t, y)`` at the times ``t_new``, which must lie inside ``t``'s window."""
    t, t_new = _times(t), np.asarray(t_new, dtype=float)
    y = np.asarray(y, dtype=float)
    if y.shape != t.shape:
        raise ValueError(f"values have shape {y.shape}, times have {t.shape}")
    slack = 1e-9 * (t[-1] - t[0])  # grid end points computed as start + k*dt may overshoot by rounding
    if t_new.size and (t_new.min() < t[0] - slack or t_new.max() > t[-1] + slack):
        raise ValueError(f"cannot extrapolate: new times [{t_new.min()}, {t_new.max()}] leave [{t[0]}, {t[-1]}]")
    return np.interp(t_new, t, y)


def estimate_time_shift(t, y_ref, y_cmp, max_shift: float) -> float:
    """Time shift [s] that best aligns ``y_cmp`` with ``y_ref``; positive when ``y_cmp`` lags ``y_ref``.

    The integer lag maximises the correlation coefficient of the overlapping parts (as in the ISO/TS 18571
    phase rating, so a scale or offset difference does not bias it); a parabola through the peak and its two
    neighbours refines it below one sample. The shift is only reported: nothing is realigned.

    Parameters
    ----------
    t : array_like
        Uniform common sample times [s].
    y_ref, y_cmp : array_like
        Signals on ``t``.
    max_shift : float
        Largest shift considered [s], either way.
    """
    t = _times(t)
    y_ref, y_cmp = _pair(y_ref, y_cmp, t.size)
    dt = _uniform_step(t)
    max_lag = min(int(math.floor(max_shift / dt + 1e-9)), t.size - 3)
    if max_lag < 1:
        return 0.0
    lags, rho = _lagged_correlation(y_ref, y_cmp, max_lag)
    best = int(lags[np.argmax(rho)])
    by_lag = dict(zip(lags.tolist(), rho.tolist()))
    below, peak, above = by_lag.get(best - 1, -np.inf), by_lag[best], by_lag.get(best + 1, -np.inf)
    lag = float(best)
    curvature = below - 2.0 * peak + above
    if math.isfinite(curvature) and curvature < 0:  # vertex of the parabola through the peak and its neighbours
        lag += 0.5 * (below - above) / curvature
    return float(np.clip(lag * dt, -max_shift, max_shift))


# --------------------------------------------------------------------------------------------- simple errors

def peak_relative_error(y_ref, y_cmp) -> float:
    """``||peak_cmp| - |peak_ref|| / |peak_ref|`` with peak = largest absolute value (the paper's error measure).

    ``y_ref`` and ``y_cmp`` are two signals of any (equal or not) lengths, or two peak values. Magnitudes are
    compared, so the measure does not jump when an oscillation's positive and negative extrema are nearly equal;
    a sign error shows in NRMSE, Sprague-Geers and ISO instead. The one peak-error function of crossval.
    """
    y_ref, y_cmp = np.atleast_1d(np.asarray(y_ref, dtype=float)), np.atleast_1d(np.asarray(y_cmp, dtype=float))
    if not (np.all(np.isfinite(y_ref)) and np.all(np.isfinite(y_cmp))):
        raise ValueError("signals must be finite")
    peak_ref, peak_cmp = float(np.max(np.abs(y_ref))), float(np.max(np.abs(y_cmp)))
    return _ratio(abs(peak_cmp - peak_ref), peak_ref)


def peak_time_difference(t, y_ref, y_cmp) -> float:
    """Time of ``y_cmp``'s largest absolute value minus that of ``y_ref`` [s] (positive: cmp peaks later)."""
    t = _times(t)
    y_ref, y_cmp = _pair(y_ref, y_cmp, t.size)
    return float(t[np.argmax(np.abs(y_cmp))] - t[np.argmax(np.abs(y_ref))])


def nrmse(y_ref, y_cmp) -> float:
    """RMS of ``y_cmp - y_ref`` over the reference's range ``max(y_ref) - min(y_ref)``."""
    y_ref, y_cmp = _pair(y_ref, y_cmp)
    rms = float(np.sqrt(np.mean((y_cmp - y_ref) ** 2)))
    return _ratio(rms, float(np.ptp(y_ref)))


def sprague_geers(y_ref, y_cmp) -> tuple[float, float, float]:
    """Sprague-Geers magnitude, phase and comprehensive errors ``(M, P, C)`` of uniformly sampled signals.

    ``M = sqrt(int c^2 / int m^2) - 1``, ``P = arccos(int m c / sqrt(int m^2 int c^2)) / pi``,
    ``C = sqrt(M^2 + P^2)`` with m = reference, c = compared; on a uniform grid the integrals are sums.
    The angle is computed as ``2 atan2(|u - v|, |u + v|)`` of the unit vectors (Kahan), which equals the
    arccos but stays exact near 0 and pi, where arccos of a rounded cosine loses half the digits.
    """
    y_ref, y_cmp = _pair(y_ref, y_cmp)
    norm_ref, norm_cmp = float(np.linalg.norm(y_ref)), float(np.linalg.norm(y_cmp))
    if norm_ref == 0 or norm_cmp == 0:
        raise ValueError("Sprague-Geers is undefined for an all-zero signal")
    magnitude = norm_cmp / norm_ref - 1.0
    u, v = y_ref / norm_ref, y_cmp / norm_cmp
    phase = 2.0 * math.atan2(float(np.linalg.norm(u - v)), float(np.linalg.norm(u + v))) / math.pi
    return magnitude, phase, math.hypot(magnitude, phase)


# --------------------------------------------------------------------------------------------- ISO/TS 18571

#: ISO/TS 18571:2014 parameters
ISO_SAMPLE_RATE = 10_000.0  #: sampling rate the standard's sample-count rules assume [Hz]
ISO_CORRIDOR_INNER = 0.05  #: a0: inner corridor half-width, fraction of max |reference|
ISO_CORRIDOR_OUTER = 0.5  #: b0: outer corridor half-width, fraction of max |reference|
ISO_CORRIDOR_EXPONENT = 2  #: kz
ISO_MAX_SHIFT = 0.2  #: epsilon_P: largest time shift, fraction of the signal's length
ISO_PHASE_EXPONENT = 1  #: kp
ISO_MAGNITUDE_LIMIT = 0.5  #: epsilon_M: magnitude error that rates 0
ISO_MAGNITUDE_EXPONENT = 1  #: km
ISO_DTW_WINDOW = 0.1  #: Sakoe-Chiba band of the dynamic time warping, fraction of the length
ISO_SLOPE_LIMIT = 2.0  #: epsilon_S: slope error that rates 0
ISO_SLOPE_EXPONENT = 1  #: ks
ISO_SLOPE_SMOOTHING = 9  #: samples of the centred moving average of the derivative
ISO_WEIGHTS = (0.4, 0.2, 0.2, 0.2)  #: corridor, phase, magnitude, slope
#: grade -> R must exceed this (ISO/TS 18571); below the last one the grade is "poor"
ISO_GRADES = (("excellent", 0.94), ("good", 0.80), ("fair", 0.58))


@dataclass(frozen=True)
class IsoRating:
    """ISO/TS 18571 rating of one signal pair: four sub-ratings in [0, 1], their weighted sum and its grade."""

    corridor: float  #: Z, corridor rating (unshifted signals)
    phase: float  #: E_P, phase rating
    magnitude: float  #: E_M, magnitude rating (shifted, time-warped signals)
    slope: float  #: E_S, slope rating (shifted signals' smoothed derivatives)
    overall: float  #: R = 0.4 Z + 0.2 E_P + 0.2 E_M + 0.2 E_S
    grade: str  #: "excellent", "good", "fair" or "poor"
    time_shift: float  #: shift the phase rating found [s] (positive: cmp lags ref)


def iso_grade(rating: float) -> str:
    """Verbal grade of an ISO/TS 18571 overall rating: excellent > 0.94, good > 0.80, fair > 0.58, else poor."""
    for grade, threshold in ISO_GRADES:
        if rating > threshold:
            return grade
    return "poor"


def iso18571(t, y_ref, y_cmp, sample_rate: float | None = ISO_SAMPLE_RATE) -> IsoRating:
    """ISO/TS 18571:2014 objective rating of ``y_cmp`` against the reference ``y_ref``.

    Both signals share the sample times ``t`` (the evaluation window: cut both to the same start and end
    first, as the standard requires). The standard's sample-count rules (the 9-point smoothing of the
    slopes, shifts in whole samples) assume 10 kHz, so the signals are linearly resampled to
    ``sample_rate`` unless already sampled at it; ``None`` keeps the given uniform sampling. Like the
    standard, this expects filtered channels: resampling applies no anti-alias filter.

    Steps (standard section 6):

    * corridor Z: per sample 1 inside ``a0 max|ref|``, 0 outside ``b0 max|ref|``, between
      ``((b - |d|) / (b - a))**kz``; averaged over the unshifted signals;
    * phase E_P: ``cmp`` is shifted against ``ref`` by up to ``epsilon_P N`` samples, both cut to the
      overlap, to the largest correlation coefficient (smallest shift, then a left shift, wins a tie);
      ``E_P = ((epsilon_P N - |n|) / (epsilon_P N))**kp``;
    * magnitude E_M: the shifted signals are aligned by dynamic time warping (squared difference, steps
      of weight 1, Sakoe-Chiba band of 10 % of the length); ``eps = sum|c_w - r_w| / sum|r_w|`` and
      ``E_M = ((epsilon_M - eps) / epsilon_M)**km``;
    * slope E_S: central-difference derivatives of the shifted signals, smoothed by a centred 9-point
      moving average (shorter symmetric windows at the ends); ``eps = sum|c' - r'| / sum|r'|`` and
      ``E_S = ((epsilon_S - eps) / epsilon_S)**ks``;
    * ``R = 0.4 Z + 0.2 E_P + 0.2 E_M + 0.2 E_S``.
    """
    t = _times(t)
    y_ref, y_cmp = _pair(y_ref, y_cmp, t.size)
    t, y_ref, y_cmp = _iso_sampling(t, y_ref, y_cmp, sample_rate)
    if t.size < ISO_SLOPE_SMOOTHING:
        raise ValueError(f"ISO/TS 18571 needs at least {ISO_SLOPE_SMOOTHING} samples, got {t.size}")
    dt = _uniform_step(t)

    corridor = _iso_corridor(y_ref, y_cmp)
    shift, phase = _iso_phase(y_ref, y_cmp)
    ref_shifted, cmp_shifted = _cut_to_shift(y_ref, y_cmp, shift)
    magnitude = _limit_rating(_iso_magnitude_error(ref_shifted, cmp_shifted), ISO_MAGNITUDE_LIMIT,
                              ISO_MAGNITUDE_EXPONENT)
    slope = _limit_rating(_iso_slope_error(ref_shifted, cmp_shifted, dt), ISO_SLOPE_LIMIT, ISO_SLOPE_EXPONENT)
    overall = float(np.dot(ISO_WEIGHTS, (corridor, phase, magnitude, slope)))
    return IsoRating(corridor, phase, magnitude, slope, overall, iso_grade(overall), shift * dt)


def _iso_sampling(t, y_ref, y_cmp, sample_rate):
    """Resample to the standard's rate unless the signals already have it (or no rate is imposed)."""
    if sample_rate is None:
        return t, y_ref, y_cmp
    step = 1.0 / sample_rate
    if np.allclose(np.diff(t), step, rtol=1e-6, atol=0.0):
        return t, y_ref, y_cmp
    t_iso = t[0] + step * np.arange(int(math.floor((t[-1] - t[0]) / step + 1e-9)) + 1)
    return t_iso, resample(t, y_ref, t_iso), resample(t, y_cmp, t_iso)


def _iso_corridor(y_ref, y_cmp) -> float:
    """Corridor rating Z of the unshifted signals."""
    scale = float(np.max(np.abs(y_ref)))
    inner, outer = ISO_CORRIDOR_INNER * scale, ISO_CORRIDOR_OUTER * scale
    deviation = np.abs(y_cmp - y_ref)
    if outer == 0:  # an all-zero reference: only an exact match is inside the (collapsed) corridor
        return float(np.mean(deviation == 0))
    between = np.clip((outer - deviation) / (outer - inner), 0.0, 1.0) ** ISO_CORRIDOR_EXPONENT
    return float(np.mean(np.where(deviation < inner, 1.0, between)))


def _iso_phase(y_ref, y_cmp) -> tuple[int, float]:
    """Best shift in samples (positive: cmp lags ref) and the phase rating E_P."""
    allowed = ISO_MAX_SHIFT * y_ref.size  # epsilon_P N, not rounded: the rating uses it as a real number
    lags, rho = _lagged_correlation(y_ref, y_cmp, int(math.floor(allowed)))
    shift = int(lags[np.argmax(rho)])
    if shift == 0:
        return 0, 1.0
    if abs(shift) >= allowed:
        return shift, 0.0
    return shift, ((allowed - abs(shift)) / allowed) ** ISO_PHASE_EXPONENT


def _cut_to_shift(y_ref, y_cmp, shift: int):
    """The overlapping parts of ``y_ref`` and ``y_cmp`` delayed by ``shift`` samples."""
    if shift > 0:
        return y_ref[:-shift], y_cmp[shift:]
    if shift < 0:
        return y_ref[-shift:], y_cmp[:shift]
    return y_ref, y_cmp


def _iso_magnitude_error(y_ref, y_cmp) -> float:
    """``sum|c_w - r_w| / sum|r_w|`` over the dynamic-time-warping path of the shifted signals."""
    i_cmp, i_ref = _dtw_path(y_cmp, y_ref, int(math.ceil(ISO_DTW_WINDOW * y_ref.size)) - 1)
    warped_ref, warped_cmp = y_ref[i_ref], y_cmp[i_cmp]
    return _ratio(float(np.sum(np.abs(warped_cmp - warped_ref))), float(np.sum(np.abs(warped_ref))))


def _iso_slope_error(y_ref, y_cmp, dt: float) -> float:
    """``sum|c' - r'| / sum|r'|`` of the smoothed derivatives of the shifted signals."""
    slope_ref = _centred_mean(np.gradient(y_ref, dt), ISO_SLOPE_SMOOTHING // 2)
    slope_cmp = _centred_mean(np.gradient(y_cmp, dt), ISO_SLOPE_SMOOTHING // 2)
    return _ratio(float(np.sum(np.abs(slope_cmp - slope_ref))), float(np.sum(np.abs(slope_ref))))


def _limit_rating(error: float, limit: float, exponent: float) -> float:
    """ISO regression: 1 at zero error, 0 from ``limit`` on, ``((limit - error) / limit)**exponent`` between."""
    if error <= 0:
        return 1.0
    if error >= limit:
        return 0.0
    return ((limit - error) / limit) ** exponent


def _centred_mean(values: np.ndarray, half_width: int) -> np.ndarray:
    """Moving average over ``2 h + 1`` samples, with the widest symmetric window that fits near the ends."""
    index = np.arange(values.size)
    half = np.minimum(half_width, np.minimum(index, values.size - 1 - index))
    cumulative = _running_sum(values)
    return (cumulative[index + half + 1] - cumulative[index - half]) / (2 * half + 1)


def _dtw_path(x: np.ndarray, y: np.ndarray, band: int) -> tuple[np.ndarray, np.ndarray]:
    """Dynamic-time-warping path between ``x`` (rows) and ``y`` (columns) inside ``|i - j| <= band``.

    Local cost ``(x_i - y_j)**2``; steps (i-1, j), (i, j-1), (i-1, j-1), all of weight 1. Each row of the
    cumulative cost ``D_i(j) = X(j) + min(D_i(j-1), a(j))``, ``a(j) = min(D_{i-1}(j), D_{i-1}(j-1))``, is
    the min-plus prefix scan ``D_i(j) = S(j) + min_{k <= j} (a(k) - S(k-1))`` with ``S`` the running sum
    of ``X``: one vectorised pass per row instead of a Python loop per cell. The band is stored by
    offset ``k = j - i + band``, in which (i-1, j) is ``k + 1`` and (i-1, j-1) is ``k`` of the row above.
    Backtracking prefers (i-1, j), then (i, j-1), then the diagonal on equal cost.
    """
    n, m = x.size, y.size
    width = 2 * band + 1
    y_padded = np.concatenate((np.full(band, np.nan), y))  # y_padded[i + k] is y at offset k of row i
    previous = np.full(width + 1, np.inf)  # one extra inf so that "k + 1" exists at the band's right edge
    step = np.zeros((n, width), dtype=np.int8)  # 0: (i-1, j), 1: (i, j-1), 2: (i-1, j-1)
    for i in range(n):
        lo, hi = max(0, band - i), min(width, m - i + band)  # offsets with 0 <= j < m
        cost = (x[i] - y_padded[i + lo:i + hi]) ** 2
        vertical, diagonal = previous[lo + 1:hi + 1], previous[lo:hi]
        from_above = np.minimum(vertical, diagonal)
        if i == 0:
            from_above[band - lo] = 0.0  # the path starts at (0, 0)
        running = np.cumsum(cost)
        start_cost = from_above + cost - running  # a(k) - S(k-1)
        current = np.full(width + 1, np.inf)
        current[lo:hi] = running + np.minimum.accumulate(start_cost)
        horizontal = current[lo - 1:hi - 1] if lo > 0 else np.concatenate(([np.inf], current[lo:hi - 1]))
        step[i, lo:hi] = np.where((vertical <= horizontal) & (vertical <= diagonal), 0,
                                  np.where(horizontal <= diagonal, 1, 2))
        previous = current
    return _backtrack(step, n - 1, m - 1, band)


def _backtrack(step: np.ndarray, i: int, j: int, band: int) -> tuple[np.ndarray, np.ndarray]:
    """Follow the stored steps from ``(i, j)`` back to ``(0, 0)``."""
    width = step.shape[1]
    moves = step.tobytes()  # indexing bytes in the loop is much cheaper than indexing a numpy array
    path_i, path_j = [i], [j]
    while i > 0 or j > 0:
        move = moves[i * width + j - i + band] if i > 0 and j > 0 else (0 if j == 0 else 1)
        if move != 1:
            i -= 1
        if move != 0:
            j -= 1
        path_i.append(i)
        path_j.append(j)
    return np.array(path_i[::-1]), np.array(path_j[::-1])


def zero_crossings(time_s: np.ndarray, y: np.ndarray) -> tuple[list, list]:
    """(upward, downward) crossings of y = 0 after the first contact at t = 0 (the main body's y1, downward
    positive: an upward crossing is a lift-off, a downward one a landing)."""
    inside = y > 0
    inside[0] = True  # y1(0) = 0 is the contact itself, not a landing
    change = np.flatnonzero(inside[1:] != inside[:-1])
    up = [float(time_s[i + 1]) for i in change if inside[i]]
    down = [float(time_s[i + 1]) for i in change if not inside[i]]
    return up, down


def lift_off_time(time_s: np.ndarray, y: np.ndarray) -> float:
    """When the main body first leaves the cushion (``y1`` back at 0: lift-off, or for a bilateral cushion the
    cushion in tension), inf if never: the first upward :func:`zero_crossings`."""
    ups, _ = zero_crossings(time_s, y)
    return ups[0] if ups else math.inf


# --------------------------------------------------------------------------------------------- tolerance

def channel_range(y) -> float:
    """The range a tolerance's ``abs_frac`` is a fraction of: ``max(y) - min(y)``; for a flat channel (range 0)
    its magnitude ``max|y|``, for an all-zero one 1 (in the channel's unit), so a range is never 0."""
    y = np.asarray(y, dtype=float)
    return float(np.ptp(y)) or float(np.max(np.abs(y))) or 1.0


@dataclass(frozen=True)
class Tolerance:
    """Allowed deviation of a channel from its reference: a relative part plus absolute parts (OpenFAST-style).

    The one band formula of crossval, along a reference history ``y_ref(t)`` (:meth:`pointwise`)::

        allowed(t) = rel * |y_ref(t)| + abs_frac * range(y_ref) + absolute

    in the channel's unit (SI: m, m/s², Pa), ``range`` being :func:`channel_range` (``max - min``; a flat
    channel's magnitude, 1 for an all-zero one). At the reference's peak it is the **peak band**
    (:meth:`band`), ``rel * max|y_ref| + abs_frac * range(y_ref) + absolute``, what a peak may deviate by.

    Used everywhere a band is: a verdict (a user's requirement, ``crossval.compare``) and whether an engine's
    claimed accuracy held take :meth:`band` of the reference, which the report quotes and draws as ``+-band``
    in the error plot; a stored-baseline check (``crossval.baseline``) takes :meth:`pointwise` of the stored
    history at every stored time, which the report draws around it in the drift plot. The absolute parts keep a
    channel whose peak is near zero from demanding an impossible relative accuracy: ``absolute`` is a fixed
    amount in the channel's unit (a scenario's ``[acceptance.CHANNEL] abs``), ``abs_frac`` a fraction of the
    reference channel's range (dimensionless; what an engine's ``TOLERANCES`` and the baselines' noise floors
    declare).
    """

    rel: float  #: relative part, times the reference's magnitude [-]
    abs_frac: float = 0.0  #: absolute part, times the reference channel's range [-]
    reason: str = field(default="", compare=False)  #: where the numbers come from (measurement, physics, ...)
    absolute: float = 0.0  #: absolute part in the channel's unit [m, m/s², Pa]

    def __post_init__(self):
        for name in ("rel", "abs_frac", "absolute"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"tolerance {name} must be finite and non-negative, got {value}")

    def pointwise(self, y_ref) -> np.ndarray:
        """Allowed absolute deviation at every sample of the reference history ``y_ref`` (in its unit; the
        class's formula)."""
        y_ref = np.asarray(y_ref, dtype=float)
        return self.rel * np.abs(y_ref) + self.abs_frac * channel_range(y_ref) + self.absolute

    def band(self, y_ref) -> float:
        """Allowed absolute deviation of the peak of ``y_ref`` (in its unit): :meth:`pointwise` at the peak, the
        same operations in the same order, so the two agree to the bit."""
        y_ref = np.asarray(y_ref, dtype=float)
        return float(self.rel * np.max(np.abs(y_ref)) + self.abs_frac * channel_range(y_ref) + self.absolute)

    def passes_peak(self, peak_ref: float, peak_cmp: float, y_ref) -> bool:
        """Whether the peak magnitudes differ by no more than :meth:`band` of ``y_ref``."""
        return abs(abs(peak_cmp) - abs(peak_ref)) <= self.band(y_ref)

    def text(self, unit: str = "") -> str:
        """``"1 %"``, ``"1 % + 2e+05 Pa"`` (the absolute part in the channel's ``unit``), ``"0.3 % + 0.001 range"``."""
        out = f"{100 * self.rel:.3g} %"
        if self.abs_frac:
            out += f" + {self.abs_frac:.3g} range"
        if self.absolute:
            out += f" + {self.absolute:.3g}" + (f" {unit}" if unit else "")
        return out


# --------------------------------------------------------------------------------------------- helpers

def _times(t) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise ValueError(f"sample times must be a 1-D array of at least 2 values, got shape {t.shape}")
    if not np.all(np.diff(t) > 0):
        raise ValueError("sample times must be strictly increasing")
    return t


def _pair(y_ref, y_cmp, size: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    y_ref, y_cmp = np.asarray(y_ref, dtype=float), np.asarray(y_cmp, dtype=float)
    if y_ref.ndim != 1 or y_ref.shape != y_cmp.shape or (size is not None and y_ref.size != size):
        raise ValueError(f"signals must be 1-D and of equal length{'' if size is None else f' {size}'}, "
                         f"got {y_ref.shape} and {y_cmp.shape}")
    if not (np.all(np.isfinite(y_ref)) and np.all(np.isfinite(y_cmp))):
        raise ValueError("signals must be finite")
    return y_ref, y_cmp


def _uniform_step(t: np.ndarray) -> float:
    steps = np.diff(t)
    dt = float(np.mean(steps))
    if not np.allclose(steps, dt, rtol=1e-6, atol=0.0):
        raise ValueError("sample times must be uniform: put both signals on common_time_base() first")
    return dt


def _ratio(numerator: float, denominator: float) -> float:
    """``numerator / denominator`` with 0/0 = 0 and x/0 = inf: a zero reference is matched only exactly."""
    if denominator == 0:
        return 0.0 if numerator == 0 else math.inf
    return numerator / denominator


def _lagged_correlation(y_ref: np.ndarray, y_cmp: np.ndarray, max_lag: int) -> tuple[np.ndarray, np.ndarray]:
    """Correlation coefficients of the overlaps at lags 0, +1, -1, +2, -2, ... (+: ``y_cmp`` delayed).

    Ordered so that ``argmax`` breaks ties towards the smallest shift, then the positive (ISO "left") one.
    Each coefficient comes from running sums and one cross-correlation, not a loop over lags. A lag whose
    overlap is constant has no coefficient and never wins.
    """
    n = y_ref.size
    max_lag = min(max_lag, n - 2)
    # centring first keeps the sums-of-squares form free of cancellation
    x, y = y_ref - y_ref.mean(), y_cmp - y_cmp.mean()
    lags = np.zeros(2 * max_lag + 1, dtype=int)
    lags[1::2], lags[2::2] = np.arange(1, max_lag + 1), -np.arange(1, max_lag + 1)
    from scipy import signal  # here, not at the top: scipy.signal costs ~0.9 s to import, every worker pays it

    cross = signal.correlate(y, x, mode="full")[n - 1 + lags]  # sum_i x[i] y[i + lag]
    count = n - np.abs(lags)
    sx, sxx, sy, syy = _running_sum(x), _running_sum(x * x), _running_sum(y), _running_sum(y * y)
    # lag >= 0 pairs x[0:n-lag] with y[lag:n]; lag < 0 pairs x[-lag:n] with y[0:n+lag]
    x_lo, x_hi = np.maximum(0, -lags), n - np.maximum(0, lags)
    y_lo, y_hi = np.maximum(0, lags), n + np.minimum(0, lags)
    mean_x, mean_y = (sx[x_hi] - sx[x_lo]) / count, (sy[y_hi] - sy[y_lo]) / count
    cov = cross / count - mean_x * mean_y
    var_x = (sxx[x_hi] - sxx[x_lo]) / count - mean_x**2
    var_y = (syy[y_hi] - syy[y_lo]) / count - mean_y**2
    with np.errstate(invalid="ignore", divide="ignore"):
        rho = cov / np.sqrt(var_x * var_y)
    rho[~(np.isfinite(rho) & (var_x > 0) & (var_y > 0))] = -np.inf
    return lags, rho


def _running_sum(values: np.ndarray) -> np.ndarray:
    """``S[k] = values[0] + ... + values[k-1]``, so that ``S[b] - S[a]`` sums ``values[a:b]``."""
    return np.concatenate(([0.0], np.cumsum(values)))
