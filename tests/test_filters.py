"""CFC filter of SAE J211-1 Appendix C: coefficients, magnitude against the corridor, zero phase, ends."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import optimize, signal

from crossval.filters import (
    CFC_CLASSES, SAE_J211_DESIGN_FACTOR, cfc_coefficients, cfc_corridor, cfc_filter, cfc_magnitude_db,
)

SAMPLE_RATE_MULTIPLES = (10, 20, 100)  #: fs / CFC: J211's minimum, a common choice, near-analogue


def sine_gain_db(cfc, fs, f, cycles=60):
    """Gain [dB] of :func:`cfc_filter` on a sine of ``f`` Hz: least-squares amplitude over the middle third."""
    n = int(round(max(cycles / f, 30.0 / cfc) * fs))
    t = np.arange(n) / fs
    y = cfc_filter(1 / fs, np.sin(2 * np.pi * f * t), cfc)
    mid = slice(n // 3, 2 * n // 3)
    basis = np.column_stack([np.sin(2 * np.pi * f * t[mid]), np.cos(2 * np.pi * f * t[mid])])
    (s, c), *_ = np.linalg.lstsq(basis, y[mid], rcond=None)
    return 20 * math.log10(math.hypot(s, c)), math.atan2(c, s)


def test_coefficients_follow_the_j211_formulas():
    dt, cfc = 1e-4, 180.0
    wd = 2 * math.pi * cfc * 2.0775
    wa = math.sin(wd * dt / 2) / math.cos(wd * dt / 2)
    den = 1 + math.sqrt(2) * wa + wa ** 2
    a0 = wa ** 2 / den
    b1, b2 = -2 * (wa ** 2 - 1) / den, (-1 + math.sqrt(2) * wa - wa ** 2) / den
    b, a = cfc_coefficients(cfc, dt)
    np.testing.assert_allclose(b, [a0, 2 * a0, a0], rtol=1e-14)
    np.testing.assert_allclose(a, [1.0, -b1, -b2], rtol=1e-14)
    assert b.sum() / a.sum() == pytest.approx(1.0, rel=1e-12)  # unit gain at DC
    # it is scipy's bilinear 2-pole Butterworth at the design frequency
    b_ref, a_ref = signal.butter(2, 2.0775 * cfc, fs=1 / dt)
    np.testing.assert_allclose(b, b_ref, rtol=1e-10)
    np.testing.assert_allclose(a, a_ref, rtol=1e-10)


@pytest.mark.parametrize("cfc", CFC_CLASSES)
@pytest.mark.parametrize("multiple", SAMPLE_RATE_MULTIPLES)
def test_magnitude_lies_in_the_pass_band_corridor(cfc, multiple):
    """Breakpoints (a) ±0.5 dB to F_H, (b) +0.5/-1 dB at F_H, (c) +0.5/-4 dB at F_N, on sines and on |H|^2."""
    fs, corridor = multiple * cfc, cfc_corridor(cfc)
    f_h, f_n = corridor.f_h, corridor.f_n
    points = np.array([corridor.f_l, f_h / 4, f_h / 2, f_h, math.sqrt(f_h * f_n), f_n])
    gains = cfc_magnitude_db(points, cfc, 1 / fs)
    lower, upper = corridor.limits(points)
    assert np.all(gains >= lower) and np.all(gains <= upper)
    assert np.all(gains[:4] >= -0.5) and gains[3] >= -1.0 and gains[5] >= -4.0  # the letters themselves
    # the filter applied to sines has that response
    for f, expected in zip(points[2:], gains[2:]):
        assert sine_gain_db(cfc, fs, f)[0] == pytest.approx(expected, abs=2e-3)


@pytest.mark.parametrize("cfc", CFC_CLASSES)
@pytest.mark.parametrize("multiple", (12, 20, 100))
def test_magnitude_lies_in_the_whole_corridor_from_twelve_times_the_class(cfc, multiple):
    """The stop-band lines as read (module docstring): -9 dB/oct upper, -24 dB/oct lower down to -30 dB.

    Measured: inside by at least 0.17 dB (lower) and 0.5 dB (upper) everywhere from 0.1 Hz to Nyquist; at
    fs = 10 CFC the digital filter falls below the -24 dB/octave line by up to 3.8 dB just above 2 F_N.
    """
    fs, corridor = multiple * cfc, cfc_corridor(cfc)
    f = np.geomspace(corridor.f_l, 0.4999 * fs, 4000)
    gains = cfc_magnitude_db(f, cfc, 1 / fs)
    lower, upper = corridor.limits(f)
    assert np.all(gains >= lower) and np.all(gains <= upper)


@pytest.mark.parametrize("multiple, expected", [(10, 1.7496), (20, 1.6861), (100, 1.6658), (10_000, 1.6650)])
def test_minus_3_db_point(multiple, expected):
    """-3 dB at ``(10^0.15 - 1)^(1/4) 2.0775 = 1.6650`` CFC in the analogue limit, higher at low rates."""
    cfc = 1000.0
    dt = 1 / (multiple * cfc)
    f3 = optimize.brentq(lambda f: cfc_magnitude_db([f], cfc, dt)[0] + 3.0, cfc, 0.49 / dt, xtol=1e-6)
    assert f3 / cfc == pytest.approx(expected, abs=1e-4)
    assert (10 ** 0.15 - 1) ** 0.25 * SAE_J211_DESIGN_FACTOR == pytest.approx(1.6650, abs=1e-4)


def test_iso_design_factor_moves_the_corner():
    dt, cfc = 1e-5, 60.0
    f3 = [optimize.brentq(lambda f: cfc_magnitude_db([f], cfc, dt, k)[0] + 3.0, cfc, 3 * cfc)
          for k in (SAE_J211_DESIGN_FACTOR, 25 / 12)]
    assert f3[1] / f3[0] == pytest.approx((25 / 12) / 2.0775, rel=1e-4)


def test_zero_phase_on_a_sine():
    cfc, fs, f = 180.0, 10_000.0, 150.0
    gain_db, phase = sine_gain_db(cfc, fs, f)
    assert abs(phase) < 1e-6  # the input is sin(2 pi f t): phase 0
    assert gain_db == pytest.approx(cfc_magnitude_db([f], cfc, 1 / fs)[0], abs=1e-4)
    # one pass alone lags by tens of degrees: the check above would see it
    b, a = cfc_coefficients(cfc, 1 / fs)
    _, h = signal.freqz(b, a, worN=[f], fs=fs)
    assert np.degrees(np.angle(h[0])) < -30
    # peaks stay where they are
    t = np.arange(4000) / fs
    pulse = np.exp(-((t - 0.2) / 0.01) ** 2)
    assert t[np.argmax(cfc_filter(t, pulse, cfc))] == pytest.approx(0.2, abs=0.5 / fs)


def test_ends_keep_constants_and_trends_and_agree_with_a_longer_record():
    fs, cfc = 20_000.0, 180.0
    t = np.arange(-0.2, 0.3, 1 / fs)
    np.testing.assert_allclose(cfc_filter(t, 3.0 + 2.0 * t, cfc), 3.0 + 2.0 * t, rtol=0, atol=1e-10)
    x = np.exp(-((t - 0.02) / 0.01) ** 2) + 0.3 * np.sin(2 * np.pi * 20 * t) + 0.5 * t
    window = (t >= 0) & (t < 0.1)
    reference = cfc_filter(t, x, cfc)[window]
    cut = cfc_filter(t[window], x[window], cfc)
    # measured 1.5e-4 of a 1.46 range; scipy's default 9-sample padding gives 8e-3, no padding 5e-2
    assert np.max(np.abs(cut - reference)) < 5e-4


def test_axis_and_time_forms():
    fs, cfc = 10_000.0, 60.0
    t = np.arange(1000) / fs
    data = np.stack([np.sin(2 * np.pi * 30 * t), np.cos(2 * np.pi * 200 * t)])
    by_rows = cfc_filter(1 / fs, data, cfc)
    np.testing.assert_allclose(by_rows[1], cfc_filter(t, data[1], cfc), rtol=0, atol=1e-14)
    np.testing.assert_allclose(cfc_filter(t, data.T, cfc, axis=0), by_rows.T, rtol=0, atol=1e-14)
    short = cfc_filter(1 / fs, [0.0, 1.0, 0.0, 1.0], cfc)  # padding capped at the record
    assert short.shape == (4,) and np.all(np.isfinite(short))


@pytest.mark.parametrize("time_or_dt, values, cfc, message", [
    (np.array([0.0, 1e-4, 3e-4, 4e-4]), np.zeros(4), 60.0, "uniform"),
    (np.array([0.0, 2e-4, 1e-4, 3e-4]), np.zeros(4), 60.0, "strictly increasing"),
    (np.arange(5) * 1e-4, np.zeros(4), 60.0, "one time per sample"),
    (1e-4, np.zeros(2), 60.0, "at least 3 samples"),
    (-1e-4, np.zeros(10), 60.0, "time step must be positive"),
    (1e-4, np.zeros(10), -60.0, "cfc must be positive"),
    (1e-4, np.zeros(10), 3000.0, "too low for CFC"),
    (1e-4, [0.0, np.inf, 0.0], 60.0, "finite"),
])
def test_input_validation(time_or_dt, values, cfc, message):
    with pytest.raises(ValueError, match=message) as info:
        cfc_filter(time_or_dt, values, cfc)
    assert "\n" not in str(info.value)


def test_corridor_table():
    assert [(c.f_h, c.f_n) for c in map(cfc_corridor, CFC_CLASSES)] == [
        (60.0, 100.0), (180.0, 300.0), (600.0, 1000.0), (1000.0, 1650.0)]
    lower, upper = cfc_corridor(1000).limits([100.0, 1000.0, 1650.0, 3300.0, 20_000.0])
    np.testing.assert_allclose(lower[:4], [-0.5, -1.0, -4.0, -28.0])
    assert lower[4] == -np.inf
    np.testing.assert_allclose(upper, [0.5, 0.5, 0.5, -8.5, 0.5 - 9 * math.log2(20_000 / 1650)])
    with pytest.raises(ValueError, match="no corridor"):
        cfc_corridor(100)


# ------------------------------------------------------------------------------ selected for metrics and SRS
def test_selected_filter_reaches_the_comparison_and_the_srs():
    """``--cfc``: both histories' accelerations are filtered before the metrics (the comparison says so), the
    displacements and the stress are not; the SRS of a filtered history is that of the filtered channel."""
    from crossval import engines, scenario
    from crossval.compare import compare
    from crossval.filters import cfc_filter, filter_history
    from crossval.pipeline import spectra_of
    from crossval.shock import srs

    scn = scenario.load("hao_chen_2015")
    ref = engines.get("fem").run(scn)
    other = engines.get("ifdm").run(scn)
    raw, filtered = compare(ref, other), compare(ref, other, cfc=180)
    assert raw.cfc is None and filtered.cfc == 180 and filtered.to_dict()["filter"] == "CFC 180"
    expected = cfc_filter(ref.time, ref["tip_rel_acc"], 180)
    assert filtered.channels["tip_rel_acc"].reference_peak.abs == pytest.approx(np.max(np.abs(expected)), rel=1e-12)
    assert filtered.channels["tip_rel_disp"].peak_error == raw.channels["tip_rel_disp"].peak_error
    assert filtered.channels["root_stress"].peak_error == raw.channels["root_stress"].peak_error
    spectra = spectra_of(ref, cfc=180)
    direct = srs(ref.time, expected + cfc_filter(ref.time, ref["main_acc"], 180))
    np.testing.assert_allclose(spectra["tip_abs_acc"].maximax, direct.maximax, rtol=1e-12)
    assert filter_history(ref, None) is ref
