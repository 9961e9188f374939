"""CFC (channel frequency class) low-pass filter of SAE J211-1 / ISO 6487, and its response corridor.

Pure numpy/scipy functions, no I/O, no plotting.

The filter (SAE J211-1, Appendix C)
-----------------------------------
A 2-pole Butterworth low-pass, designed by the bilinear transform with pre-warping, run forward and then
backward over the data: a 4-pole, zero-phase ("phaseless") filter.  With ``T`` the sample step::

    wd = 2 pi CFC 2.0775
    wa = sin(wd T / 2) / cos(wd T / 2) = tan(wd T / 2)
    a0 = wa^2 / (1 + sqrt(2) wa + wa^2),   a1 = 2 a0,   a2 = a0
    b1 = -2 (wa^2 - 1) / (1 + sqrt(2) wa + wa^2)
    b2 = (-1 + sqrt(2) wa - wa^2) / (1 + sqrt(2) wa + wa^2)
    Y[t] = a0 X[t] + a1 X[t-1] + a2 X[t-2] + b1 Y[t-1] + b2 Y[t-2]

(SAE J211-1 Appendix C; the same formulas are reproduced in the FlexPro and DADiSP CFC documentation
and in several public implementations.)  ``2.0775 CFC`` is the digital corner of one pass; the
forward-backward magnitude is the square of one pass's, ``|H|^2 = 1 / (1 + (tan(w T/2) / wa)^4)``
in the bilinear frequency, so for ``fs >> CFC`` it is -0.45 dB at ``CFC`` and -3 dB at
``(10^0.15 - 1)^(1/4) 2.0775 CFC = 1.665 CFC`` (``F_N`` = 1650 Hz for CFC 1000); the warping moves these
to -0.28 dB and ``1.750 CFC`` at ``fs = 10 CFC`` (-0.41 dB and ``1.686 CFC`` at ``fs = 20 CFC``).
ISO 6487 uses the same filter; secondary sources (FlexPro's documentation, which notes that the two
standards' coefficient formulas "deviate slightly") give ISO's design frequency as
``1.25 * 5/3 CFC = 2.0833 CFC``: pass ``design_factor=25/12`` for that variant.

The sample rate must put the design frequency below Nyquist (``fs > 2 * 2.0775 CFC``); SAE J211-1 asks
for ``fs >= 10 F_H`` (F_H = CFC) for simple reconstruction, FlexPro for ``fs > 6 F_N``.

End treatment.  SAE J211-1 leaves the start-up treatment to the user ("if pre-event data are not available
then special techniques must be applied to eliminate the filter start-up effects").  Here each end is
extended by its point-symmetric (odd) reflection, ``2 x[0] - x[k]``, over ``2 / CFC`` seconds (capped at
one sample less than the record), and each pass starts in the steady state of its first value
(``scipy.signal.filtfilt(padtype='odd')``), then the extension is cut off.  A constant or a linear trend at
an end passes unchanged; the filter's impulse response decays as ``exp(-0.707 wd t)``, to 1e-8 within
``2 / CFC``, so a longer extension would change nothing.

The response corridor (SAE J211-1 Figure 1, ISO 6487 Figure 1)
--------------------------------------------------------------
Magnitude limits for a data channel of class CFC, with ``F_L <= 0.1 Hz``, ``F_H = CFC`` and ``F_N``:
60 -> 100 Hz, 180 -> 300 Hz, 600 -> 1000 Hz, 1000 -> 1650 Hz (FlexPro's "3 dB cut-off frequency")::

    F_L .. F_H     +0.5 / -0.5 dB                                    (a)
    at F_H         +0.5 / -1 dB                                      (b)
    F_H .. F_N     upper +0.5 dB; lower from -1 dB to -4 dB (linear in log f)
    at F_N         +0.5 / -4 dB                                      (c)
    above F_N      upper +0.5 dB - 9 dB/octave                       (d)
                   lower -4 dB - 24 dB/octave down to -30 dB (g), then no lower limit (f = infinite slope)

Source: the standards' text was not available here.  The letters a-g with their values and the F_H / F_N
table are as recalled from the figure and cross-checked against the public FlexPro documentation (F_N as
the classes' 3 dB frequencies).  The pass-band limits (a-c) are the ones the tests rely on; the stop-band
lines (d, e, g) are this module's reading of the figure, not verified against the standard's text.  The
analogue 4-pole Butterworth lies about 1 dB above line (e) and 3 dB below line (d); the digital filter's
bilinear warping makes it fall faster near Nyquist, so it misses line (e) just above ``2 F_N`` unless
``fs >= 12 CFC`` (measured: by 3.8 dB for CFC 60/180/600 and 2.9 dB for CFC 1000 at ``fs = 10 CFC``;
inside by at least 0.17 dB everywhere from ``fs = 12 CFC``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "SAE_J211_DESIGN_FACTOR", "CFC_CLASSES", "cfc_coefficients", "cfc_filter", "cfc_magnitude_db",
    "CfcCorridor", "cfc_corridor",
]

SAE_J211_DESIGN_FACTOR = 2.0775  #: one pass's digital corner frequency in units of CFC (J211-1 Appendix C)
CFC_CLASSES = (60, 180, 600, 1000)  #: the classes with a corridor
_F_N = {60: 100.0, 180: 300.0, 600: 1000.0, 1000: 1650.0}  #: corridor F_N per class [Hz]
_F_L = 0.1  #: corridor's lowest frequency [Hz]
_PAD_PERIODS = 2.0  #: end extension, in units of 1 / CFC [s]
_MIN_SAMPLES = 3
_UNIFORM_RTOL = 1e-6


def cfc_coefficients(cfc: float, dt: float, design_factor: float = SAE_J211_DESIGN_FACTOR
                     ) -> tuple[np.ndarray, np.ndarray]:
    """One pass of the CFC filter as ``(b, a)`` for :func:`scipy.signal.lfilter`.

    Parameters
    ----------
    cfc : float
        Channel frequency class [Hz], positive (60, 180, 600, 1000 have a corridor; any value works).
    dt : float
        Sample step [s].
    design_factor : float
        Corner of one pass in units of ``cfc``: 2.0775 (SAE J211-1); ISO 6487's is reported as 25/12.

    Returns
    -------
    b, a : numpy.ndarray
        ``b = (a0, a1, a2)`` and ``a = (1, -b1, -b2)`` in J211's notation.

    Raises
    ------
    ValueError
        Non-positive ``cfc`` or ``dt``, or a design frequency at or above Nyquist.
    """
    cfc, dt = float(cfc), float(dt)
    if not (math.isfinite(cfc) and cfc > 0):
        raise ValueError(f"cfc must be positive, got {cfc}")
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"time step must be positive, got {dt}")
    if not (math.isfinite(design_factor) and design_factor > 0):
        raise ValueError(f"design_factor must be positive, got {design_factor}")
    half_angle = math.pi * cfc * design_factor * dt  # wd T / 2
    if half_angle >= math.pi / 2:
        raise ValueError(f"sample rate {1 / dt:g} Hz is too low for CFC {cfc:g}: it must exceed "
                         f"{2 * design_factor * cfc:g} Hz (J211 asks for 10 x CFC)")
    wa = math.tan(half_angle)
    den = 1.0 + math.sqrt(2.0) * wa + wa * wa
    a0 = wa * wa / den
    b1 = -2.0 * (wa * wa - 1.0) / den
    b2 = (-1.0 + math.sqrt(2.0) * wa - wa * wa) / den
    return np.array([a0, 2.0 * a0, a0]), np.array([1.0, -b1, -b2])


def cfc_filter(time_or_dt, values, cfc: float, *, design_factor: float = SAE_J211_DESIGN_FACTOR,
               axis: int = -1) -> np.ndarray:
    """Zero-phase CFC low-pass filter of uniformly sampled data (SAE J211-1 Appendix C).

    Parameters
    ----------
    time_or_dt : float or array_like
        The sample step [s], or the uniform sample times [s] (as many as ``values`` along ``axis``).
    values : array_like
        Data, at least 3 samples along ``axis``.
    cfc : float
        Channel frequency class [Hz] (60, 180, 600, 1000, or any positive value).
    design_factor : float
        See :func:`cfc_coefficients`.
    axis : int
        Time axis of ``values``.

    Returns
    -------
    numpy.ndarray
        Filtered data, same shape as ``values``.

    Raises
    ------
    ValueError
        Non-uniform or non-increasing times, fewer than 3 samples, non-finite values, or a sample rate too
        low for the class.

    Notes
    -----
    Forward then backward pass of :func:`cfc_coefficients`, each end extended by its odd reflection over
    ``2 / cfc`` seconds (at most one sample less than the record) and each pass started in steady state;
    see the module docstring.
    """
    y = np.asarray(values, dtype=float)
    if y.ndim == 0:
        raise ValueError("values must be an array, got a scalar")
    n = y.shape[axis]
    if n < _MIN_SAMPLES:
        raise ValueError(f"the CFC filter needs at least {_MIN_SAMPLES} samples, got {n}")
    if not np.all(np.isfinite(y)):
        raise ValueError("values must be finite")
    dt = _step(time_or_dt, n)
    b, a = cfc_coefficients(cfc, dt, design_factor)
    padlen = min(n - 1, int(math.ceil(_PAD_PERIODS / (float(cfc) * dt))))
    from scipy import signal  # here, not at import: scipy.signal costs a second of every command's start

    return signal.filtfilt(b, a, y, axis=axis, padtype="odd", padlen=padlen)


def cfc_magnitude_db(frequencies, cfc: float, dt: float, design_factor: float = SAE_J211_DESIGN_FACTOR
                     ) -> np.ndarray:
    """Magnitude response [dB] of the forward-backward CFC filter: ``20 log10 |H(f)|^2``.

    Parameters
    ----------
    frequencies : array_like
        Frequencies [Hz], ``0 <= f < 1 / (2 dt)``.
    cfc, dt, design_factor
        As in :func:`cfc_coefficients`.

    Returns
    -------
    numpy.ndarray
        Gain in dB (0 at DC, ``-inf`` at Nyquist).
    """
    f = np.asarray(frequencies, dtype=float)
    if not np.all(np.isfinite(f)) or np.any(f < 0) or np.any(f >= 0.5 / dt):
        raise ValueError("frequencies must be finite, non-negative and below Nyquist")
    b, a = cfc_coefficients(cfc, dt, design_factor)
    from scipy import signal

    _, h = signal.freqz(b, a, worN=np.atleast_1d(f), fs=1.0 / dt)
    with np.errstate(divide="ignore"):
        return (40.0 * np.log10(np.abs(h))).reshape(f.shape)


@dataclass(frozen=True)
class CfcCorridor:
    """Magnitude corridor of one channel frequency class (see the module docstring for its source).

    Attributes
    ----------
    cfc : int
        The class.
    f_l, f_h, f_n : float
        Corridor frequencies [Hz]: lowest, end of the flat band (= CFC), and the -4 dB point's frequency.
    """

    cfc: int
    f_l: float
    f_h: float
    f_n: float
    stop_floor_db: float = -30.0  #: (g): below this the lower limit ends

    def limits(self, frequencies) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper magnitude limits [dB] at ``frequencies`` [Hz] (``>= f_l``).

        Returns
        -------
        lower, upper : numpy.ndarray
            ``lower`` is ``-inf`` where the corridor has no lower limit.
        """
        f = np.asarray(frequencies, dtype=float)
        if np.any(f < self.f_l):
            raise ValueError(f"the corridor starts at {self.f_l} Hz")
        octaves = np.log2(np.maximum(f, self.f_l) / self.f_n)
        transition = -1.0 - 3.0 * np.log(np.maximum(f, self.f_h) / self.f_h) / math.log(self.f_n / self.f_h)
        stop_lower = -4.0 - 24.0 * octaves
        lower = np.where(f < self.f_h, -0.5,
                         np.where(f <= self.f_n, transition,
                                  np.where(stop_lower >= self.stop_floor_db, stop_lower, -np.inf)))
        upper = np.where(f <= self.f_n, 0.5, 0.5 - 9.0 * octaves)
        return lower, upper


def cfc_corridor(cfc: int) -> CfcCorridor:
    """The response corridor of CFC 60, 180, 600 or 1000.

    Parameters
    ----------
    cfc : int
        One of :data:`CFC_CLASSES`.

    Returns
    -------
    CfcCorridor
    """
    if cfc not in _F_N:
        raise ValueError(f"no corridor for CFC {cfc}: the classes are {CFC_CLASSES}")
    return CfcCorridor(int(cfc), _F_L, float(cfc), _F_N[int(cfc)])


def _step(time_or_dt, n: int) -> float:
    """The sample step from a scalar step or from ``n`` uniform sample times."""
    t = np.asarray(time_or_dt, dtype=float)
    if t.ndim == 0:
        dt = float(t)
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"time step must be positive and finite, got {dt}")
        return dt
    if t.shape != (n,):
        raise ValueError(f"sample times must be 1-D with one time per sample ({n}), got shape {t.shape}")
    steps = np.diff(t)
    if not (np.all(np.isfinite(t)) and np.all(steps > 0)):
        raise ValueError("sample times must be finite and strictly increasing")
    dt = float((t[-1] - t[0]) / (n - 1))
    if not np.allclose(steps, dt, rtol=_UNIFORM_RTOL, atol=0.0):
        raise ValueError("sample times must be uniform: resample the record first")
    return dt


# --------------------------------------------------------------------------------------------- on histories
#: the channels a CFC filter applies to when it is selected (``--cfc``): the accelerations; displacements and the
#: stress are left as computed
ACCELERATION_CHANNELS = ("main_acc", "tip_rel_acc")


def check_cfc(cfc) -> int | None:
    """``None`` (no filter) or one of the standard's classes; anything else is a one-line error naming ``--cfc``."""
    from .errors import CrossvalError

    if cfc is None:
        return None
    if cfc not in CFC_CLASSES:
        raise CrossvalError(f"--cfc: a channel frequency class of SAE J211-1 / ISO 6487 is one of "
                            f"{', '.join(map(str, CFC_CLASSES))}, got {cfc!r}")
    return int(cfc)


def filter_history(history, cfc: int | None):
    """``history`` with its acceleration channels (:data:`ACCELERATION_CHANNELS`) CFC-filtered (zero phase, on the
    history's own uniform samples); the same object when ``cfc`` is None. A record sampled too slowly for the
    class, or not uniformly, raises ValueError (the comparator reports it)."""
    import dataclasses

    if cfc is None:
        return history
    channels = dict(history.channels)
    for name in ACCELERATION_CHANNELS:
        if name in channels:
            channels[name] = cfc_filter(history.time, channels[name], cfc)
    return dataclasses.replace(history, channels=channels, notes=(*history.notes, f"CFC {cfc} on accelerations"))


def filter_text(cfc: int | None) -> str:
    """What the report says of the filter."""
    if cfc is None:
        return "no filter: the accelerations as computed (CFC off, the default)"
    return (f"CFC {cfc} (SAE J211-1 Appendix C, 4-pole zero-phase Butterworth, -3 dB at {_F_N[cfc]:g} Hz) on "
            f"{' and '.join(ACCELERATION_CHANNELS)}")
