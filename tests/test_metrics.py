"""Metrics on synthetic signals with known answers; ISO/TS 18571 against the independent oracle package."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from crossval import metrics
from crossval.metrics import (
    IsoRating, Tolerance, common_time_base, estimate_time_shift, iso18571, iso_grade, nrmse,
    peak_relative_error, peak_time_difference, resample, sprague_geers,
)

DT = 1e-4  #: the standard's 10 kHz
TIME = np.arange(500) * DT  #: a 0.05 s drop window


def damped_sine(t, freq=60.0, damping=0.05, amplitude=1.0, onset=0.005):
    """Free decay that starts at ``onset`` [s]: zero before, so that a shift moves a feature, not a phase."""
    tau = np.clip(np.asarray(t) - onset, 0.0, None)
    return amplitude * np.exp(-damping * 2 * np.pi * freq * tau) * np.sin(2 * np.pi * freq * tau)


def half_sine_pulse(t, start=0.01, width=0.02, amplitude=1.0):
    """Shock pulse: one half sine of ``width`` [s] from ``start`` [s], zero elsewhere."""
    t = np.asarray(t)
    inside = (t > start) & (t < start + width)
    return np.where(inside, amplitude * np.sin(np.pi * (t - start) / width), 0.0)


SIGNALS = {"damped_sine": damped_sine, "pulse": half_sine_pulse}


# --------------------------------------------------------------------------------------------- alignment

def test_common_time_base_spans_the_overlap_at_the_coarser_step():
    t_ref = np.arange(0.0, 0.05, 1e-5)
    t_cmp = 0.001 + np.arange(0.0, 0.06, 2e-5)
    grid = common_time_base(t_ref, t_cmp)
    np.testing.assert_allclose(np.diff(grid), 2e-5, rtol=1e-9, err_msg="step = coarser median step")
    assert grid[0] == pytest.approx(0.001), "starts where both windows have data"
    assert t_ref[-1] - 2e-5 < grid[-1] <= t_ref[-1], "ends within one step of the overlap's end"
    assert len(common_time_base(t_ref, t_cmp, dt=1e-3)) == 49


def test_common_time_base_rejects_disjoint_windows():
    with pytest.raises(ValueError, match="do not overlap"):
        common_time_base(np.linspace(0, 1, 11), np.linspace(2, 3, 11))


def test_resample_is_exact_on_a_linear_signal_and_refuses_to_extrapolate():
    t = np.linspace(0.0, 0.05, 51)
    t_new = common_time_base(t, t, dt=3e-4)
    np.testing.assert_allclose(resample(t, 2.0 * t - 1.0, t_new), 2.0 * t_new - 1.0, atol=1e-14)
    with pytest.raises(ValueError, match="extrapolate"):
        resample(t, t, np.array([0.0, 0.06]))


@pytest.mark.parametrize("signal_name", SIGNALS)
@pytest.mark.parametrize("shift_samples", [-7.3, 0.0, 2.5, 12.8])
def test_time_shift_is_recovered_within_one_sample(signal_name, shift_samples):
    shape = SIGNALS[signal_name]
    shift = shift_samples * DT
    estimate = estimate_time_shift(TIME, shape(TIME), shape(TIME - shift), max_shift=0.005)
    np.testing.assert_allclose(estimate, shift, atol=DT, err_msg=f"time shift of {signal_name} [s]")


def test_lagged_correlation_equals_corrcoef_of_the_overlaps():
    rng = np.random.default_rng(3)
    ref, cmp = rng.standard_normal(200), rng.standard_normal(200) + 0.5 * np.arange(200) / 200
    lags, rho = metrics._lagged_correlation(ref, cmp, 30)
    for lag, value in zip(lags, rho):
        overlap = (ref[:200 - lag], cmp[lag:]) if lag >= 0 else (ref[-lag:], cmp[:200 + lag])
        assert value == pytest.approx(np.corrcoef(*overlap)[0, 1], abs=1e-12), f"lag {lag}"


# --------------------------------------------------------------------------------------------- errors

@pytest.mark.parametrize("scale", [0.5, 1.2, 3.0])
def test_scaled_copy_has_exact_magnitude_errors_and_no_phase_error(scale):
    ref = damped_sine(TIME)
    cmp = scale * ref
    magnitude, phase, comprehensive = sprague_geers(ref, cmp)
    assert magnitude == pytest.approx(scale - 1, abs=1e-12), "Sprague-Geers M"
    assert phase == pytest.approx(0.0, abs=1e-12), "Sprague-Geers P"
    assert comprehensive == pytest.approx(abs(scale - 1), abs=1e-12), "Sprague-Geers C"
    assert peak_relative_error(ref, cmp) == pytest.approx(abs(scale - 1), rel=1e-12), "peak error"
    assert peak_time_difference(TIME, ref, cmp) == 0.0
    expected_nrmse = abs(scale - 1) * np.sqrt(np.mean(ref**2)) / np.ptp(ref)
    assert nrmse(ref, cmp) == pytest.approx(expected_nrmse, rel=1e-12), "NRMSE"


def test_sprague_geers_phase_of_quadrature_and_opposite_signals():
    t = np.arange(1000) / 1000.0  # 5 whole periods at 200 samples each
    sine, cosine = np.sin(2 * np.pi * 5 * t), np.cos(2 * np.pi * 5 * t)
    np.testing.assert_allclose(sprague_geers(sine, cosine)[:2], (0.0, 0.5), atol=1e-12, err_msg="(M, P), 90 deg")
    np.testing.assert_allclose(sprague_geers(sine, -sine)[:2], (0.0, 1.0), atol=1e-12, err_msg="(M, P), 180 deg")


def test_peak_time_difference_is_positive_when_the_comparison_peaks_later():
    ref, cmp = half_sine_pulse(TIME, start=0.01), half_sine_pulse(TIME, start=0.013)
    np.testing.assert_allclose(peak_time_difference(TIME, ref, cmp), 0.003, atol=DT, err_msg="peak time [s]")


def test_nrmse_of_added_noise_is_sigma_over_range():
    t = np.arange(20_000) * 1e-5
    ref = damped_sine(t, freq=20.0)
    sigma = 0.02
    noisy = ref + sigma * np.random.default_rng(7).standard_normal(t.size)
    # the RMS of n normal samples scatters by sigma / sqrt(2 n): allow four of those
    np.testing.assert_allclose(nrmse(ref, noisy), sigma / np.ptp(ref), rtol=4 / math.sqrt(2 * t.size),
                               err_msg="NRMSE of white noise")


# --------------------------------------------------------------------------------------------- ISO/TS 18571

@pytest.mark.parametrize("signal_name", SIGNALS)
def test_identical_signals_rate_one_and_excellent(signal_name):
    ref = SIGNALS[signal_name](TIME)
    rating = iso18571(TIME, ref, ref.copy())
    assert rating == IsoRating(1.0, 1.0, 1.0, 1.0, 1.0, "excellent", 0.0)


@pytest.mark.parametrize("shift_samples", [-20, 5, 40])
def test_iso_phase_rating_of_a_pure_shift_is_linear_in_the_shift(shift_samples):
    ref = half_sine_pulse(TIME, start=0.015, width=0.015)
    cmp = np.roll(ref, shift_samples)  # the pulse has zeros on both sides: a roll is a shift
    rating = iso18571(TIME, ref, cmp)
    assert rating.phase == pytest.approx(1 - abs(shift_samples) / (0.2 * TIME.size), abs=1e-12), "E_P"
    assert rating.time_shift == pytest.approx(shift_samples * DT, abs=1e-15), "shift [s]"
    # once shifted back the signals coincide
    assert (rating.magnitude, rating.slope) == (1.0, 1.0)


def test_iso_resamples_to_the_standard_rate():
    fine = np.arange(5000) * 1e-5  # 100 kHz over the same window: the 10 kHz samples are a subset
    shape = dict(freq=64.0, amplitude=0.9, onset=0.006)
    at_10_khz = iso18571(TIME, damped_sine(TIME), damped_sine(TIME, **shape))
    resampled = iso18571(fine, damped_sine(fine), damped_sine(fine, **shape))
    for field in ("corridor", "phase", "magnitude", "slope", "overall"):
        assert getattr(resampled, field) == pytest.approx(getattr(at_10_khz, field), abs=1e-12), field


def test_iso_without_a_sample_rate_rates_the_samples_as_given():
    fine = np.arange(5000) * 1e-5
    ref, cmp = damped_sine(fine), damped_sine(fine, onset=0.005 + 103e-5)  # 103 fine samples late
    assert iso18571(fine, ref, cmp, sample_rate=None).time_shift == pytest.approx(103e-5, abs=1e-12)
    assert iso18571(fine, ref, cmp).time_shift == pytest.approx(10 * DT, abs=1e-12), "at 10 kHz: 10 samples"


def test_iso_reproduces_the_oracle_documentation_examples():
    # objective-rating-metrics README: sin(20 t) vs 1.3 sin(20 t) -> 0.713; a 10 ms offset -> 0.815
    t = np.arange(0, 0.150, 0.0001)
    assert round(iso18571(t, np.sin(20 * t), 1.3 * np.sin(20 * t)).overall, 3) == 0.713
    assert round(iso18571(t[100:], np.sin(20 * t[100:]), np.sin(20 * t[:1400])).overall, 3) == 0.815


@pytest.mark.parametrize("rating, grade", [(1.0, "excellent"), (0.9401, "excellent"), (0.94, "good"),
                                           (0.81, "good"), (0.80, "fair"), (0.59, "fair"), (0.58, "poor"),
                                           (0.0, "poor")])
def test_iso_grade_thresholds(rating, grade):
    assert iso_grade(rating) == grade


def _dtw_path_by_definition(x, y, band):
    """Cell-by-cell DTW with the same steps, band and tie preference: the vectorised scan's reference."""
    n = x.size
    cost = np.full((n, n), np.inf)
    for i in range(n):
        for j in range(max(0, i - band), min(n, i + band + 1)):
            local = (x[i] - y[j]) ** 2
            if i == j == 0:
                cost[i, j] = local
                continue
            cost[i, j] = local + min(cost[i - 1, j] if i else np.inf, cost[i, j - 1] if j else np.inf,
                                     cost[i - 1, j - 1] if i and j else np.inf)
    i, j, path = n - 1, n - 1, [(n - 1, n - 1)]
    while (i, j) != (0, 0):
        candidates = [cost[i - 1, j] if i else np.inf, cost[i, j - 1] if j else np.inf,
                      cost[i - 1, j - 1] if i and j else np.inf]
        move = int(np.argmin(candidates))  # first minimum: vertical, horizontal, diagonal
        i, j = (i - 1, j) if move == 0 else (i, j - 1) if move == 1 else (i - 1, j - 1)
        path.append((i, j))
    return path[::-1]


@pytest.mark.parametrize("band", [0, 3, 12])
def test_dtw_scan_follows_the_cell_by_cell_definition(band):
    rng = np.random.default_rng(band)
    x, y = rng.standard_normal(60).cumsum(), rng.standard_normal(60).cumsum()
    i_x, i_y = metrics._dtw_path(x, y, band)
    assert list(zip(i_x.tolist(), i_y.tolist())) == _dtw_path_by_definition(x, y, band)


# --------------------------------------------------------------------------------------------- tolerance

def test_tolerance_band_is_relative_plus_absolute_part():
    ref = np.array([-1.0, 0.5, 3.0, 2.0])
    tolerance = Tolerance(rel=0.1, abs_frac=0.02)
    assert tolerance.band(ref) == pytest.approx(0.1 * 3.0 + 0.02 * 4.0)
    assert tolerance.passes_peak(3.0, 3.0 + 0.37, ref)
    assert not tolerance.passes_peak(3.0, 3.0 + 0.39, ref)
    assert tolerance.passes_peak(-3.0, 2.7, ref), "peaks are compared by magnitude"
    with pytest.raises(ValueError, match="non-negative"):
        Tolerance(rel=-0.1, abs_frac=0.0)
    # a requirement's absolute part is a fixed amount in the channel's unit, added to the same band
    fixed = Tolerance(rel=0.1, absolute=0.25)
    assert fixed.band(ref) == pytest.approx(0.1 * 3.0 + 0.25) and fixed.text("Pa") == "10 % + 0.25 Pa"
    with pytest.raises(ValueError, match="absolute must be finite and non-negative"):
        Tolerance(rel=0.1, absolute=float("nan"))


# --------------------------------------------------------------------------------------------- oracle

#: 40 ms: long enough for the features below, short enough for the oracle's uncompiled time warping
ORACLE_TIME = np.arange(400) * DT


def _oracle_pairs():
    """Reference and compared signal per case: shift, magnitude, frequency, shape, noise, two modes."""
    t = ORACLE_TIME
    noise = 0.05 * np.random.default_rng(11).standard_normal(t.size)

    def slow(**shape):
        return damped_sine(t, freq=25.0, damping=0.1, **shape)

    def fast(**shape):
        return 0.3 * damped_sine(t, freq=200.0, damping=0.03, **shape)

    return {
        "delayed_damped_sine": (damped_sine(t), damped_sine(t, onset=0.007)),
        "weaker_detuned_sine": (damped_sine(t), damped_sine(t, freq=64.0, amplitude=0.8)),
        "stronger_leading_sine": (damped_sine(t), damped_sine(t, amplitude=1.15, damping=0.08, onset=0.003)),
        "wider_later_pulse": (half_sine_pulse(t), half_sine_pulse(t, start=0.012, width=0.024, amplitude=1.2)),
        "noisy_copy": (damped_sine(t), damped_sine(t) + noise),
        "two_modes": (slow() + fast(), 0.95 * slow() + fast(amplitude=0.7, onset=0.0055)),
    }


ORACLE_PAIRS = _oracle_pairs()


def _run_dtwalign_uncompiled(patch: pytest.MonkeyPatch) -> None:
    """Run dtwalign's numba kernels as the plain Python they are written in.

    Same code, same IEEE arithmetic, but it skips a 10-15 s compile that would dominate this file's run
    time; if dtwalign's layout changes the kernels stay compiled, which is only slower.
    """
    for module_name, names in (("dtwalign.dtw", ("_calc_cumsum_matrix_jit", "_backtrack_jit")),
                               ("dtwalign.backtrack", ("_get_local_path",))):
        module = sys.modules.get(module_name)
        for name in names:
            kernel = getattr(module, name, None)
            if hasattr(kernel, "py_func"):
                patch.setattr(module, name, kernel.py_func)


@pytest.fixture(scope="module")
def oracle_ratings():
    pytest.importorskip("objective_rating_metrics", reason="the ISO/TS 18571 oracle is a test-only dependency")
    from objective_rating_metrics.rating import ISO18571

    ratings = {}
    with pytest.MonkeyPatch.context() as patch:
        _run_dtwalign_uncompiled(patch)
        for name, (ref, cmp) in ORACLE_PAIRS.items():
            oracle = ISO18571(np.column_stack((ORACLE_TIME, ref)), np.column_stack((ORACLE_TIME, cmp)))
            rating = {"corridor": oracle.corridor_rating(-1), "phase": oracle.phase_rating(-1),
                      "slope": oracle.slope_rating(-1), "overall": oracle.overall_rating(-1)}
            # the oracle's R already ran its (slow) time warping once: recover E_M from R, not a second run
            rating["magnitude"] = (rating["overall"] - 0.4 * rating["corridor"] - 0.2 * rating["phase"]
                                   - 0.2 * rating["slope"]) / 0.2
            ratings[name] = rating
    return ratings


@pytest.mark.parametrize("pair", ORACLE_PAIRS)
def test_iso_agrees_with_the_oracle(pair, oracle_ratings):
    ours = iso18571(ORACLE_TIME, *ORACLE_PAIRS[pair])
    theirs = oracle_ratings[pair]
    for field, value in theirs.items():
        assert getattr(ours, field) == pytest.approx(value, abs=0.01), f"{pair}: {field} ours vs oracle"
    assert ours.phase == pytest.approx(theirs["phase"], abs=1e-12), f"{pair}: both must pick the same shift"


@pytest.mark.parametrize("signal", [
    np.array([-1.0, 0.5, 3.0, 2.0]),  # positive peak
    np.array([0.2, -4.0, 1.0, 3.5]),  # negative peak
    np.sin(np.linspace(0.0, 7.0, 301)) * 3e7 - 1e6,  # a stress history [Pa]
    np.full(5, -2.5),  # flat: the range is the magnitude
    np.zeros(4),  # all zero: the range is 1
])
@pytest.mark.parametrize("tolerance", [
    Tolerance(rel=0.01), Tolerance(rel=0.003, abs_frac=0.001), Tolerance(rel=0.005, absolute=2e5),
    Tolerance(rel=4.4e-6, abs_frac=4.4e-6), Tolerance(rel=0.0, abs_frac=0.02, absolute=0.25),
])
def test_the_pointwise_band_at_the_peak_is_the_peak_band(signal, tolerance):
    """One formula: the band along a history (what a stored-baseline check holds every sample to) is, at the
    reference's peak, the peak band (what a verdict holds the peak to), to the bit; everywhere else it is no wider."""
    along = tolerance.pointwise(signal)
    assert along.shape == signal.shape
    assert along[int(np.argmax(np.abs(signal)))] == tolerance.band(signal)
    assert along.max() == tolerance.band(signal)
    span = metrics.channel_range(signal)
    np.testing.assert_array_equal(along, tolerance.rel * np.abs(signal) + tolerance.abs_frac * span
                                  + tolerance.absolute)


def test_the_range_of_a_flat_channel_is_its_magnitude():
    assert metrics.channel_range([-1.0, 0.5, 3.0]) == 4.0
    assert metrics.channel_range([-2.5, -2.5]) == 2.5  # flat: a fraction of the range would be 0
    assert metrics.channel_range([0.0, 0.0]) == 1.0  # all zero
    assert Tolerance(rel=0.0, abs_frac=0.1).band([-2.5, -2.5]) == 0.25
