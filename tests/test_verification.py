"""Solution verification (crossval.verification): GCI on synthetic sequences of known order."""

import json
import math

import pytest

from crossval.verification import NumericalUncertainty, gci, judge, spacing_ratios


def power_law(phi0, c, p, h, extra=lambda h: 0.0):
    return [phi0 + c * x ** p + extra(x) for x in h]


def spacings(h1, r21, r32):
    return (h1, h1 * r21, h1 * r21 * r32)


RATIOS = [(1.5, 1.5), (1.5, 1.7), (2.0, 1.5), (1.5, 2.5), (2.0, 2.0)]


# --------------------------------------------------------------------------------------------- known order

@pytest.mark.parametrize("p", [1.0, 2.0, 4.0])
@pytest.mark.parametrize("r21, r32", RATIOS)
@pytest.mark.parametrize("c", [1.0, -3.0])
def test_exact_power_law_recovers_order_limit_and_is_covered(p, r21, r32, c):
    phi0 = 2.5
    values = power_law(phi0, c, p, spacings(0.1, r21, r32))
    res = gci(values, (r21, r32), formal_order=p)
    assert res.kind == "monotone" and res.valid and res.method == "GCI"
    assert res.observed_order == pytest.approx(p, abs=1e-8)
    assert res.extrapolated == pytest.approx(phi0, abs=1e-13)
    true_error = abs(values[0] - phi0)
    assert res.u >= true_error
    # on an exact power law e21 / (r21^p - 1) is the error itself, so the GCI is Fs times the true relative error
    assert res.u_rel == pytest.approx(1.25 * true_error / abs(values[0]), rel=1e-8)
    assert res.safety_factor == 1.25 and res.order_used == res.observed_order


def test_gci_by_hand():
    # phi = 1 + h^2 at h = 0.1, 0.15, 0.225: e21 = 0.0125, r^p - 1 = 1.25
    res = gci((1.01, 1.0225, 1.050625), (1.5, 1.5), formal_order=2)
    assert res.convergence_ratio == pytest.approx(0.0125 / 0.028125, rel=1e-12)
    assert res.observed_order == pytest.approx(2.0, abs=1e-12)
    assert res.extrapolated == pytest.approx(1.0, abs=1e-14)
    assert res.u_rel == pytest.approx(1.25 * (0.0125 / 1.01) / (1.5 ** 2 - 1), rel=1e-12)  # 0.0123762376...
    assert res.u_rel == pytest.approx(1.25 * abs(1.01 - 1.0) / 1.01, rel=1e-12)
    assert res.u == pytest.approx(0.0125, rel=1e-12)
    assert res.line() == "1.0100e0 ± 1.2e-2 (GCI, p = 2, monotone)"


@pytest.mark.parametrize("r21, r32", [(1.5, 1.7), (1.5, 2.5), (2.0, 1.5)])
def test_observed_order_is_the_fixed_point_of_celiks_iteration(r21, r32):
    values = power_law(1.0, 1.0, 4.0, spacings(0.1, r21, r32))
    res = gci(values, (r21, r32), formal_order=4)
    p, e21, e32 = res.observed_order, values[1] - values[0], values[2] - values[1]
    q = math.log((r21 ** p - 1) / (r32 ** p - 1))
    assert p == pytest.approx(abs(math.log(abs(e32 / e21)) + q) / math.log(r21), abs=1e-10)


def test_unequal_ratios_move_the_divergence_limit():
    # r21 = 2 > r32 = 1.5: a converging p = 0.5 sequence has R > 1 ...
    values = power_law(1.0, 1.0, 0.5, spacings(0.01, 2.0, 1.5))
    res = gci(values, (2.0, 1.5), formal_order=0.5)
    assert res.convergence_ratio > 1.25
    assert res.kind == "monotone" and res.observed_order == pytest.approx(0.5, abs=1e-8)
    # ... and with r21 = 1.5 < r32 = 1.7 an R below 1 may admit no positive order (limit ln 1.5 / ln 1.7 = 0.764)
    res = gci((1.0, 1.9, 2.9), (1.5, 1.7), formal_order=2)
    assert res.convergence_ratio == pytest.approx(0.9)
    assert res.kind == "divergent" and not res.valid


# --------------------------------------------------------------------------------------------- fallbacks

def test_higher_order_term_triggers_the_fallback():
    h = spacings(0.1, 1.5, 1.5)
    values = power_law(1.0, 1.0, 2.0, h, extra=lambda x: 10 * x ** 3)
    res = gci(values, (1.5, 1.5), formal_order=2)
    assert res.kind == "monotone" and res.method == "GCI fallback"
    assert res.observed_order == pytest.approx(2.699, abs=1e-3)  # 10 h^3 still matters at h = 0.1
    assert res.safety_factor == 3.0 and res.order_used == 2.0  # clamped down to the formal order
    e21 = values[1] - values[0]
    assert res.u == pytest.approx(3.0 * e21 / (1.5 ** 2 - 1), rel=1e-12)
    assert res.u >= abs(values[0] - 1.0)
    assert "outside 10 %" in res.note
    # refined far enough the cubic term fades and the observed order is trusted again
    fine = power_law(1.0, 1.0, 2.0, spacings(1e-3, 1.5, 1.5), extra=lambda x: 10 * x ** 3)
    res = gci(fine, (1.5, 1.5), formal_order=2)
    assert res.method == "GCI" and abs(res.observed_order - 2) < 0.2 and res.u >= abs(fine[0] - 1.0)


def test_observed_order_below_formal_is_kept_with_fs_3():
    values = power_law(1.0, 1.0, 1.0, spacings(0.1, 1.5, 1.5))  # first order where second was claimed
    res = gci(values, (1.5, 1.5), formal_order=2)
    assert res.method == "GCI fallback" and res.safety_factor == 3.0
    assert res.order_used == pytest.approx(1.0, abs=1e-8)  # not raised to 2, which would shrink u
    assert res.u == pytest.approx(3.0 * abs(values[0] - 1.0), rel=1e-8) and res.u >= abs(values[0] - 1.0)


def test_oscillatory():
    res = gci((1.0, 1.02, 0.99), (2.0, 2.0), formal_order=2)
    assert res.kind == "oscillatory" and res.valid and res.method == "half-range"
    assert res.u == pytest.approx(3.0 * 0.03 / 2)
    assert math.isnan(res.extrapolated)
    # a regular alternation phi0 + (-1)^i h^2 is covered
    h = spacings(0.1, 1.5, 1.5)
    values = [1.0 + (-1) ** i * x ** 2 for i, x in enumerate(h)]
    res = gci(values, (1.5, 1.5), formal_order=2)
    assert res.kind == "oscillatory" and res.u >= abs(values[0] - 1.0)
    # a growing oscillation is flagged
    res = gci((1.0, 1.1, 1.05), (1.5, 1.5), formal_order=2)
    assert res.kind == "oscillatory" and not res.valid and "grows" in res.note


def test_divergent():
    res = gci((1.0, 1.1, 1.15), (2.0, 2.0), formal_order=2)
    assert res.kind == "divergent" and not res.valid and res.method == "largest difference"
    assert res.u == pytest.approx(0.3)
    assert math.isnan(res.observed_order) and math.isnan(res.extrapolated)
    assert res.line().startswith("1.0000e0 ± 3.0e-1 (NOT VALID")


def test_round_off_gives_the_floor():
    res = gci((1.0, 1.0 + 1e-14, 1.0 - 1e-14), (2.0, 2.0), formal_order=2)
    assert res.kind == "round-off" and res.valid and res.u == pytest.approx(1e-12) and res.extrapolated == 1.0
    res = gci((0.5, 0.5 + 2e-7, 0.5 - 1e-7), (2.0, 2.0), formal_order=2, noise_floor=1e-6)
    assert res.kind == "round-off" and res.u == 1e-6 and res.u_rel == pytest.approx(2e-6)


def test_one_difference_within_the_floor():
    # fine pair at noise: R ~ 0, order undefined -> range bound
    res = gci((1.0, 1.0 + 1e-9, 1.1), (2.0, 2.0), formal_order=2, noise_floor=1e-8)
    assert res.kind == "oscillatory" and res.u == pytest.approx(1.5 * 0.1, rel=1e-6) and "undefined" in res.note
    # coarse pair at noise, fine pair not: R ~ infinity
    res = gci((1.0, 1.1, 1.1 + 1e-9), (2.0, 2.0), formal_order=2, noise_floor=1e-8)
    assert res.kind == "divergent" and not res.valid


def test_u_is_never_below_the_noise_floor():
    values = power_law(1.0, 1.0, 2.0, spacings(1e-3, 2.0, 2.0))  # e21 = 3e-6, u = 1.25 e21 / 3 = 1.25e-6
    res = gci(values, (2.0, 2.0), formal_order=2, noise_floor=2e-6)
    assert res.kind == "monotone" and res.u == 2e-6 and "noise floor" in res.note


# --------------------------------------------------------------------------------------------- API

def test_spacing_ratios_and_validation():
    assert spacing_ratios((1.0, 1.5, 3.0)) == (1.5, 2.0)
    for bad in [(1.0, 1.0, 2.0), (3.0, 1.5, 1.0), (0.0, 1.0, 2.0), (1.0, 2.0)]:
        with pytest.raises(ValueError):
            spacing_ratios(bad)
    with pytest.raises(ValueError):
        gci((1.0, 2.0), (2.0, 2.0), 2)
    with pytest.raises(ValueError):
        gci((1.0, 2.0, 3.0), (0.5, 2.0), 2)
    with pytest.raises(ValueError):
        gci((1.0, 2.0, 3.0), (2.0, 2.0), 0)
    with pytest.raises(ValueError):
        gci((1.0, math.nan, 3.0), (2.0, 2.0), 2)


def test_to_dict_and_summary():
    res = gci((1.0, 1.1, 1.15), (2.0, 2.0), formal_order=2)
    d = res.to_dict()
    json.dumps(d, allow_nan=False)
    assert d["kind"] == "divergent" and d["observed_order"] is None and d["values"] == [1.0, 1.1, 1.15]
    assert res.summary().splitlines()[0] == res.line() == str(res)
    with pytest.raises(AttributeError):
        res.u = 0.0  # frozen


def test_judge_pass_fail_undecidable():
    """pass when |error| + U is within the band, fail when |error| - U exceeds it, undecidable between."""
    assert judge(0.5, 1.0) == "pass" and judge(1.0, 1.0) == "pass" and judge(1.001, 1.0) == "fail"  # no U
    assert judge(0.5, 1.0, 0.5) == "pass" and judge(0.5, 1.0, 0.6) == "undecidable"
    assert judge(1.5, 1.0, 0.4) == "fail" and judge(1.5, 1.0, 0.5) == "undecidable"
    assert judge(0.0, 0.0, 0.0) == "pass"
    assert judge(0.1, 1.0, math.nan) == "undecidable" and judge(0.0, 1e300, math.inf) == "undecidable"
    res = gci((1.01, 1.0225, 1.050625), (1.5, 1.5), formal_order=2)  # u = 0.0125
    assert isinstance(res, NumericalUncertainty)
    assert judge(0.025, 0.0375, res) == "pass" and judge(0.0251, 0.0375, res) == "undecidable"
    assert judge(0.0, 1e6, gci((1.0, 1.1, 1.15), (2.0, 2.0), 2)) == "undecidable"  # divergent: never decided
    with pytest.raises(ValueError):
        judge(0.1, -1.0, 0.1)
    with pytest.raises(ValueError):
        judge(0.1, 1.0, -0.1)


# --------------------------------------------------------------------------------------------- NPARC verify port

def _nparc(h, values):
    convergence = pytest.importorskip(
        "convergence", reason="the 'convergence' package (NPARC verify port) is not installed")
    study = convergence.Convergence(zero_tol=0.0)  # its default 1e-4 silently drops small values
    study.add_grids(list(zip(h, values)))
    return study[0].fine


@pytest.mark.parametrize("p", [1.0, 2.0])
def test_matches_convergence_package_on_constant_ratio(p):
    h = spacings(0.1, 2.0, 2.0)
    values = power_law(1.0, 0.7, p, h, extra=lambda x: 0.01 * x ** (p + 1))  # observed order within 10 %
    ours, theirs = gci(values, spacing_ratios(h), formal_order=p), _nparc(h, values)
    assert ours.method == "GCI"
    assert ours.observed_order == pytest.approx(theirs.p, abs=1e-10)
    assert ours.extrapolated == pytest.approx(theirs.f_exact, abs=1e-10)
    assert ours.u_rel == pytest.approx(theirs.gci_fine, abs=1e-10)


def test_convergence_package_readme_example():
    # the package's README example: p = 1.786170, f_exact = 0.971300, gci_fine = 0.001031
    h, values = (1.0, 2.0, 4.0), (0.970500, 0.968540, 0.961780)
    ours, theirs = gci(values, spacing_ratios(h), formal_order=2), _nparc(h, values)
    assert theirs.p == pytest.approx(1.786170, abs=1e-6) and theirs.gci_fine == pytest.approx(0.001031, abs=1e-6)
    assert ours.observed_order == pytest.approx(theirs.p, abs=1e-10)
    assert ours.extrapolated == pytest.approx(theirs.f_exact, abs=1e-10)
    # 1.786 is 10.7 % off the formal 2: we apply Fs = 3 with the observed order where it keeps Fs = 1.25
    assert ours.method == "GCI fallback" and ours.order_used == ours.observed_order
    assert ours.u_rel == pytest.approx(3.0 / 1.25 * theirs.gci_fine, rel=1e-10)


def test_convergence_package_unequal_ratios_only_to_its_tolerance():
    # its under-relaxed iteration stops at a step of 1e-4: p is good to ~1e-4, ours to round-off
    h = spacings(0.1, 1.5, 1.7)
    values = power_law(1.0, 1.0, 2.0, h)
    ours, theirs = gci(values, spacing_ratios(h), formal_order=2), _nparc(h, values)
    assert abs(ours.observed_order - 2.0) < 1e-10
    assert abs(theirs.p - ours.observed_order) < 1e-3
