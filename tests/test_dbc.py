"""Damage boundary curves and the cushion check (``crossval/studies/dbc.py``), against closed forms."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from crossval import engines, scenario
from crossval.reference import modes
from crossval.studies import dbc

from conftest import cli

BASE = scenario.load("hao_chen_2015")
BEAM = BASE.beam


def test_asymptotes_are_the_static_and_the_first_mode_impulse():
    closed = dbc.closed_form_asymptotes(BEAM, BEAM.allowable_stress)
    static = (BEAM.mass_per_length * BEAM.length**2 / 2 + BEAM.tip_mass * BEAM.length) * BEAM.fibre_distance \
        / BEAM.second_moment
    assert closed["critical_acceleration"] == pytest.approx(BEAM.allowable_stress / static, rel=1e-12)
    # first mode alone: static critical acceleration of mode 1, over omega_1 (an impulse dv gives q = g dv / omega)
    m = modes.analytic_modes(BEAM, 1)
    first_static = m["gain"][0] * BEAM.youngs_modulus * BEAM.fibre_distance * m["root_curvature"][0] / m["omega"][0]**2
    assert closed["critical_velocity_change_first_mode"] == pytest.approx(
        BEAM.allowable_stress / first_static / m["omega"][0], rel=1e-12)


def test_fem_boundary_matches_the_exact_modal_boundary():
    """fem's critical peaks against the 40-mode closed form at 6 durations: within 5e-4, the 16-element mesh's
    error on the higher modes that the shortest pulses excite (measured 2.9e-4 at T1 / 20, 3.4e-5 with 32
    elements: it converges to the closed form), plus the root finder's 1e-4 on the stress."""
    boundary = dbc.damage_boundary(BASE, "fem", count=6)
    assert not boundary.failures
    exact = np.array(boundary.closed_form["peaks"])
    found = np.array([p.peak for p in boundary.points])
    np.testing.assert_allclose(found, exact, rtol=5e-4)
    for p in boundary.points:
        assert p.stress == pytest.approx(BEAM.allowable_stress, rel=dbc.STRESS_RTOL)
        assert p.velocity_change == pytest.approx(2 * p.peak * p.duration / math.pi, rel=1e-12)
        assert p.evaluations <= 4  # linear: the secant's first step is the root
    # long pulses approach the static critical acceleration from below (shock amplification > 1, -> 1)
    closed = boundary.closed_form
    assert boundary.critical_acceleration < closed["critical_acceleration"]
    assert boundary.critical_acceleration > 0.9 * closed["critical_acceleration"]
    # the half-sine boundary dips below the critical acceleration by the largest shock amplification, ~1.77
    assert min(found) < closed["critical_acceleration"] / 1.5


def test_cushion_check_compares_the_equivalent_pulse_with_the_drop():
    drop = engines.get("fem").run(BASE)
    check = dbc.cushion_check(BASE, drop)
    assert check.complete
    assert check.direct_stress == pytest.approx(drop.peak("root_stress").abs, rel=1e-12)
    # linear beam: the margin on the boundary and the equivalent pulse's stress say the same thing
    assert check.critical_peak / check.pulse_peak == pytest.approx(BEAM.allowable_stress / check.equivalent_stress,
                                                                   rel=2 * dbc.STRESS_RTOL)
    assert check.velocity_change == pytest.approx(2 * check.pulse_peak * check.pulse_duration / math.pi, rel=1e-12)


def test_a_prescribed_pulse_has_no_cushion_check():
    pulse = scenario.load("shock_half_sine")
    with pytest.raises(Exception, match="cushion check needs a drop"):
        dbc.cushion_check(pulse, engines.get("fem").run(pulse))


def test_dbc_cli_json():
    out = cli("dbc", "hao_chen_2015", "--count", "3", "--json")
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    boundary = data["boundaries"][0]
    assert boundary["engine"] == "fem" and len(boundary["points"]) == 3
    assert data["cushion_check"]["scenario"] == "hao_chen_2015"
    bad = cli("dbc", "hao_chen_2015", "--durations", "x")
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "--durations" in bad.stderr


def test_reliability_of_an_uncertain_pulse_agrees_with_the_damage_boundary():
    """A pulse whose peak is uncertain, normal(1.1 A_c, 0.2 A_c) at a fixed duration: the linear beam's stress is
    proportional to the peak, so P(stress > allowable) = P(peak > A_c(T)) exactly, with A_c(T) from the damage
    boundary; the Monte Carlo estimate's 95 % interval must cover it (seeded, so the check is deterministic)."""
    from scipy import stats

    from crossval.studies.reliability import reliability

    pulse = scenario.load("shock_half_sine")
    critical = dbc.critical_peak(pulse, "fem", pulse.excitation.duration).peak
    loc, scale = 1.1 * critical, 0.2 * critical
    spec = {"excitation.peak": {"dist": "norm", "loc": loc, "scale": scale}}
    result = reliability(pulse, spec, 200, method="monte-carlo", seed=3)
    exact = float(stats.norm.sf(critical, loc, scale))
    assert result.ci95[0] <= exact <= result.ci95[1]
    assert result.importance["excitation.peak"]["spearman"] > 0.99  # monotone in the peak: rank correlation 1


@pytest.mark.slow  # ifdm on a T1 / 20 pulse: ~10 s (its step resolves the pulse)
def test_ifdm_on_the_shortest_pulse_is_marked_beyond_a_tight_requirement():
    """ifdm at its defaults on a pulse of T1 / 20: its critical peak 0.9 % above the exact modal one (its root
    stress low), marked at a 0.5 % requirement and not at the default 1 %."""
    from crossval.compare import with_requirement

    pulse = scenario.load("shock_half_sine")
    t1 = dbc.first_period(pulse)
    ifdm = dbc.damage_boundary(with_requirement(pulse, {"root_stress": 0.005}), "ifdm", durations=[t1 / 20])
    (point, deviation), = ifdm.beyond_requirement()
    assert point.duration == t1 / 20 and 0.005 < deviation < 0.01, ifdm.deviations()
    ifdm.requirement = 0.01
    assert not ifdm.beyond_requirement()


def test_a_boundary_point_off_the_exact_one_by_more_than_the_requirement_is_marked():
    """The CLI marks fem's 2.9e-4 at T1 / 20 (its mesh's error on the higher modes, test above) at a 0.01 %
    requirement, in its JSON and its text, and nothing at the default 1 %."""
    pulse = scenario.load("shock_half_sine")  # a shock machine: no cushion check to run
    t1 = dbc.first_period(pulse)
    args = ("dbc", "shock_half_sine", "--engines", "fem", "--durations", f"{t1 / 20:.8g},{t1 / 10:.8g}")
    data = json.loads(cli(*args, "--require", "root_stress=0.01%", "--json").stdout)["boundaries"][0]
    assert data["requirement"] == pytest.approx(1e-4) and 1e-4 < data["deviations_from_exact"][0] < 5e-4, data
    assert len(data["beyond_requirement_s"]) >= 1
    out = cli(*args, "--require", "root_stress=0.01%")
    assert out.returncode == 0 and "WARNING: fem's critical peak is further from the exact modal boundary" in out.stdout
    assert "WARNING" not in cli(*args).stdout
