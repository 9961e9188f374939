"""fem's cushion solves: they cannot fail on a cushion the scenario loader accepts, and they return the root.

The solves (``crossval/reference/fem.py``): ``cushion_solver`` (the cubic law, ``y + b F(y) = c``),
``cushion_force_solver`` (any law: a curve, viscous damping, unilateral contact; ``G(F) = F - F(y(F), v(F)) = 0``),
the batched ``_Newton`` (checked against the single runs in ``test_twins_fem.py``) and ``_bracketed_root``, the
safeguarded Newton/bisection they hand a hard step to.

What "the root to round-off" is checked against here, independently of the solver's own arithmetic: the cubic law's
residual in exact rational arithmetic (``fractions``), a curve's in float64; the exact root (or, where a unilateral
viscous cushion touches down at a speed and ``G`` jumps, the sign change) must lie within ``delta`` of the answer,
``delta`` = twice the residual's rounding bound (``RESIDUAL_ROUNDING`` x the magnitudes of its terms, computed here
from the law, not taken from the solver) plus 4 ulps; both residuals grow at least at slope 1, so a residual error
of that bound is at most that far in the unknown.

Cases: laws with flat segments, a zero-slope start, near-kinks, forces of 1e-6 to 1e6 times the shipped ones,
damping from none to 1000 times critical, unilateral lift-off and re-contact, curves extrapolated beyond their end;
a hypothesis search over (law, predicted y and y_t, gains, guess); every shipped scenario on fem and ifdm; and the
same runs in subprocesses under other OpenBLAS kernels (``OPENBLAS_CORETYPE``; a kernel this CPU lacks dies by
SIGILL and is skipped).  ``ifdm`` has no iteration to check: its beam step is one banded Cholesky solve and its
main body explicit Runge-Kutta, the cushion force evaluated, never solved for.

Measured cost of the default run: ~30 s of CPU on this 2-core machine, ~20 s of it the shipped fem and ifdm runs,
which the other tests share through ``conftest.default_run``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

import twin_scenarios
from conftest import MATRIX, default_run
from crossval import scenario
from crossval.errors import EngineFailure
from crossval.reference import fem
from crossval.result import CHANNELS
from crossval.scenario import Cushion

ROUNDING = fem.RESIDUAL_ROUNDING
PROPERTY = settings(max_examples=300, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


def _ulps(x: float, count: int = 4) -> float:
    return count * math.ulp(x) if math.isfinite(x) else 0.0


# ------------------------------------------------------------------ independent checks of one solve

def _exact_cubic_residual(cushion, gain_y, gain_v, c_y, c_v, force):
    """G(F) of the cubic law with viscous damping, unilateral or not, in exact rational arithmetic."""
    F = Fraction(force)
    y = Fraction(c_y) - Fraction(gain_y) * F
    v = Fraction(c_v) - Fraction(gain_v) * F
    law = Fraction(cushion.k0) * y + Fraction(cushion.e) * y**3 + Fraction(cushion.damping) * v
    if cushion.contact == "unilateral":
        law = max(law, Fraction(0)) if y > 0 else Fraction(0)
    return F - law


def _force_terms(cushion, gain_y, gain_v, c_y, c_v, force) -> float:
    """The magnitudes of the terms of G(F): the law's and those of y and v through its slopes."""
    y, v = c_y - gain_y * force, c_v - gain_v * force
    elastic = abs(float(cushion.elastic(y)))
    k = abs(float(cushion.elastic_stiffness(y)))
    c = cushion.damping
    return (abs(force) + elastic + c * abs(v) + k * (abs(c_y) + gain_y * abs(force))
            + c * (abs(c_v) + gain_v * abs(force)))


def probe_law(cushion):
    """The law the solve works on: a curve continued linearly beyond its end (the end is checked after)."""
    return cushion if cushion.is_cubic else dataclasses.replace(cushion, extrapolate="linear")


def assert_force_solves(probe, gain_y, gain_v, c_y, c_v, force):
    """``force`` is the solution of G(F) = 0 to round-off and lies in the bracket [0, F(c_y, c_v)]; ``probe``:
    :func:`probe_law` of the cushion."""
    edge = float(probe.force(c_y, c_v))
    assert min(0.0, edge) <= force <= max(0.0, edge), (force, edge)
    delta = 2 * ROUNDING * _force_terms(probe, gain_y, gain_v, c_y, c_v, force) + _ulps(force)
    if probe.is_cubic:
        def G(f):
            return _exact_cubic_residual(probe, gain_y, gain_v, c_y, c_v, f)
    else:
        def G(f):
            return f - float(probe.force(c_y - gain_y * f, c_v - gain_v * f))
    low, high = G(force - delta), G(force + delta)
    assert low <= 0 <= high, (c_y, c_v, force, delta, float(low), float(high))


def assert_displacement_solves(cushion, b, c, y, force):
    """(y, F) solves ``y + b F(y) = c`` to round-off (exactly: y = c, F = 0 out of unilateral contact)."""
    k0, e = Fraction(cushion.k0), Fraction(cushion.e)
    if cushion.contact == "unilateral" and c <= 0:
        assert (y, force) == (c, 0.0)
        return
    edge = c / (1 + b * cushion.k0)
    assert min(0.0, edge) - _ulps(edge) <= y <= max(0.0, edge) + _ulps(edge), (y, edge)
    assert force == pytest.approx((cushion.k0 + cushion.e * y * y) * y, rel=1e-15, abs=0)

    def g(x):
        x = Fraction(x)
        return x + Fraction(b) * (k0 * x + e * x**3) - Fraction(c)

    delta = 2 * ROUNDING * (abs(y) + b * abs(force) + abs(c)) + _ulps(y)
    assert g(y - delta) <= 0 <= g(y + delta), (c, b, y, delta)


@pytest.fixture
def checked_solves(monkeypatch):
    """Every cushion solve of the runs inside the test is checked as it happens; returns the count of checks."""
    count = {"force": 0, "displacement": 0}
    force_solver, displacement_solver = fem.cushion_force_solver, fem.cushion_solver

    def force_checked(cushion, gain_y, gain_v):
        solve, probe = force_solver(cushion, gain_y, gain_v), probe_law(cushion)

        def check(c_y, c_v, guess):
            force = solve(c_y, c_v, guess)
            assert_force_solves(probe, gain_y, gain_v, c_y, c_v, force)
            count["force"] += 1
            return force
        return check

    def displacement_checked(cushion):
        solve = displacement_solver(cushion)

        def check(c, b, guess):
            y, force = solve(c, b, guess)
            assert_displacement_solves(cushion, b, c, y, force)
            count["displacement"] += 1
            return y, force
        return check

    monkeypatch.setattr(fem, "cushion_force_solver", force_checked)
    monkeypatch.setattr(fem, "cushion_solver", displacement_checked)
    return count


# ------------------------------------------------------------------ the bracketed solve

@given(st.floats(-1e3, 1e3), st.floats(1e-300, 1e3), st.floats(0.0, 1.0), st.integers(-300, 300),
       st.one_of(st.floats(-1e6, 1e6), st.just(math.nan)))
@PROPERTY
def test_bracketed_root_ends_next_to_any_sign_change_within_its_bound(low, width, where, slope_exponent, start):
    """A residual that jumps from -1 to +1 at a double (no root: the worst case) with a slope 1e-300..1e300 (Newton
    is lost): the answer is the double at the jump or its neighbour, within BRACKET_ITERATIONS evaluations."""
    high = low + width
    jump = max(low + where * width, math.nextafter(low, math.inf))  # residual(low) < 0 <= residual(high)
    evaluations = []

    def residual(x):
        evaluations.append(x)
        return (1.0 if x >= jump else -1.0), 10.0**slope_exponent, 0.0

    root = fem._bracketed_root(residual, low, high, start)
    assert root in (math.nextafter(jump, -math.inf), jump), (root, jump)
    assert len(evaluations) <= 2 * 64  # the proof's bound (BRACKET_ITERATIONS' comment)


def test_bracketed_root_takes_at_most_64_bisections_across_the_exponents():
    """A root at 1e-300 in [0, 1] with a useless slope: the bisection in the doubles' order finds it in about 64
    evaluations (a midpoint in value would take ~1000)."""
    evaluations = []

    def residual(x):
        evaluations.append(x)
        return x - 1e-300, 1e300, 0.0

    root = fem._bracketed_root(residual, 0.0, 1.0, 0.5)
    assert abs(fem._ordinal(root) - fem._ordinal(1e-300)) <= 1
    assert len(evaluations) <= 66, len(evaluations)


def test_bracketed_root_refuses_a_bracket_that_is_not_finite():
    with pytest.raises(EngineFailure, match="diverged"):
        fem._bracketed_root(lambda x: (x, 1.0, 0.0), 0.0, math.inf, 0.0)
    with pytest.raises(EngineFailure, match="not a number"):
        fem._bracketed_root(lambda x: (math.nan, 1.0, 0.0), 0.0, 1.0, 0.5)


# ------------------------------------------------------------------ one solve: the whole accepted envelope

def _log(low: float, high: float):
    return st.floats(low, high).map(lambda x: 10.0**x)


def _signed(magnitudes):
    return st.one_of(st.just(0.0), magnitudes, magnitudes.map(lambda x: -x))


@st.composite
def curves(draw):
    """A table the loader accepts (load_curve's rules: from (0, 0), compressions increasing, forces >= 0 and
    nondecreasing), with flat segments, a zero-slope start and near-kinks among the shapes drawn."""
    points = draw(st.integers(2, 12))
    steps = draw(st.lists(_log(-6, -1), min_size=points - 1, max_size=points - 1))
    rises = draw(st.lists(st.one_of(st.just(0.0), _log(-3, 6)), min_size=points - 1, max_size=points - 1))
    if not any(rises):
        rises[-1] = 1.0
    x, f = [0.0], [0.0]
    for dx, df in zip(steps, rises):
        x.append(x[-1] + dx)
        f.append(f[-1] + df)
    return tuple(zip(x, f))


@st.composite
def cushions(draw):
    contact = draw(st.sampled_from(["bilateral", "unilateral"]))
    damping = draw(st.one_of(st.just(0.0), _log(-3, 6)))
    if draw(st.booleans()):
        return Cushion(k0=draw(_log(-3, 9)), e=draw(st.one_of(st.just(0.0), _log(3, 15))), contact=contact,
                       damping=damping)
    return Cushion(k0=1.0, e=0.0, contact=contact, damping=damping, curve="drawn.csv", extrapolate="linear",
                   curve_table=draw(curves()))


GUESSES = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.just(0.0))


@given(cushions(), _signed(_log(-15, 0)), _signed(_log(-6, 2)), _log(-16, -2), st.one_of(st.just(0.0), _log(-12, 0)),
       GUESSES)
@PROPERTY
def test_force_solve_returns_the_root_in_its_bracket(cushion, c_y, c_v, gain_y, gain_v, guess):
    force = fem.cushion_force_solver(cushion, gain_y, gain_v)(c_y, c_v, guess)
    assert_force_solves(probe_law(cushion), gain_y, gain_v, c_y, c_v, force)


@given(st.sampled_from(["bilateral", "unilateral"]), _log(-3, 9), st.one_of(st.just(0.0), _log(3, 15)),
       _signed(_log(-15, 0)), _log(-16, -2), GUESSES)
@PROPERTY
def test_displacement_solve_returns_the_root_in_its_bracket(contact, k0, e, c, gain, guess):
    cushion = Cushion(k0=k0, e=e, contact=contact)
    y, force = fem.cushion_solver(cushion)(c, gain, guess)
    assert_displacement_solves(cushion, gain, c, y, force)


def test_the_failing_step_of_damped_drop_converges():
    """The step that failed before (damped_drop rebounding, one BLAS thread): elastic ~420 N and viscous ~-390 N
    leave F ~ 31 N, whose residual's round-off (~1e-13 N) was above the old test's 1e-15 |F|."""
    cushion = scenario.load("damped_drop").cushion
    gains = (1.7413068533590718e-12, 5.109915360666025e-07)
    state = (0.015456437771756476, -2.607271499475513)
    force = fem.cushion_force_solver(cushion, *gains)(*state, 30.984963690989048)
    assert_force_solves(probe_law(cushion), *gains, *state, force)


def test_touchdown_of_a_viscous_unilateral_cushion_stops_at_the_surface():
    """G jumps where y(F) = 0 (the force jumps from 0 to c v): no root; the solve returns the sign change, the
    main body at the cushion's surface, whatever the guess."""
    cushion = scenario.load("damped_drop").cushion
    gain_y, gain_v = 1.74e-12, 5.11e-7
    solve = fem.cushion_force_solver(cushion, gain_y, gain_v)
    for guess in (0.0, 5.0, 1e9, -1e9, math.nan, math.inf):
        force = solve(1e-11, 2.0, guess)
        assert_force_solves(probe_law(cushion), gain_y, gain_v, 1e-11, 2.0, force)
        assert abs(1e-11 - gain_y * force) <= 1e-26


def test_a_prediction_that_is_not_finite_fails_as_a_diverged_run():
    cushion = scenario.load("damped_drop").cushion
    for bad in (math.nan, math.inf):
        with pytest.raises(EngineFailure, match="diverged"):
            fem.cushion_force_solver(cushion, 1e-12, 1e-7)(bad, 0.0, 0.0)
        with pytest.raises(EngineFailure, match="diverged"):
            fem.cushion_solver(scenario.load("hao_chen_2015").cushion)(bad, 1e-12, 0.0)


# ------------------------------------------------------------------ whole runs on adversarial products

FLAT = ((0.0, 0.0), (0.005, 200.0), (0.01, 200.0), (0.02, 200.0), (0.03, 9000.0))
ZERO_START = ((0.0, 0.0), (0.004, 0.0), (0.008, 0.0), (0.02, 3000.0), (0.04, 30000.0))
NEAR_KINK = ((0.0, 0.0), (0.001, 1000.0), (0.0011, 1000.0), (0.002, 50000.0), (0.05, 50001.0))
CRITICAL = 2.0 * math.sqrt(4.0e4 * 2.0)  # c of the foam product's k0 and main body


def _scaled(curve, factor):
    return tuple((x, f * factor) for x, f in curve)


def _weighed(scn):
    """Gravity after contact: the product settles back onto the cushion after it lifts off."""
    return scn.with_overrides({"drop.gravity_during_impact": True})


PRODUCTS = {
    # name: (scenario, lifts off and lands again inside the window)
    "foam curve, lift-off": (twin_scenarios.foam_tube_product(duration=0.03), False),
    "foam curve, damped, gravity: re-contact": (_weighed(twin_scenarios.foam_tube_product(
        damping=20.0, damping_ratio=0.02, duration=0.08, height=0.002)), True),
    "foam curve, 100x critical": (twin_scenarios.foam_tube_product(damping=100 * CRITICAL, duration=0.02), False),
    "flat segments, damped, extrapolated": (twin_scenarios.build(curve=FLAT, damping=300.0, extrapolate="linear",
                                                                 duration=0.03), False),
    "flat segments, bilateral": (twin_scenarios.build(curve=FLAT, contact="bilateral", extrapolate="linear",
                                                      duration=0.03), False),
    "zero-slope start, damped, re-contact": (_weighed(twin_scenarios.build(
        curve=ZERO_START, damping=50.0, extrapolate="linear", height=0.02, duration=0.11)), True),
    "near-kinks, damped": (twin_scenarios.build(curve=NEAR_KINK, damping=80.0, extrapolate="linear",
                                                duration=0.03), False),
    "near-kinks, bilateral, overdamped": (twin_scenarios.build(curve=NEAR_KINK, contact="bilateral", damping=5000.0,
                                                               extrapolate="linear", duration=0.02), False),
    "forces x 1e-6": (twin_scenarios.build(curve=_scaled(twin_scenarios.foam_curve(), 1e-6), main_mass=2e-6,
                                           tip_mass=1e-8, density=2.7e-3, extrapolate="linear", duration=0.03), False),
    "forces x 1e6": (twin_scenarios.build(curve=_scaled(twin_scenarios.foam_curve(), 1e6), main_mass=2e6,
                                          extrapolate="linear", duration=0.03), False),
    "cubic, 1000x critical": (twin_scenarios.build(damping=1000 * CRITICAL, duration=0.02), False),
    "cubic, e = 1e15, bilateral": (twin_scenarios.build(contact="bilateral", k0=1.0, e=1e15, duration=0.01), False),
    "cubic, k0 = 1e-3, damped": (twin_scenarios.build(k0=1e-3, damping=1.0, duration=0.03), False),
    "linear, e = 0, gravity: re-contact": (_weighed(twin_scenarios.build(e=0.0, height=0.002, duration=0.08)), True),
}


#: steps a window of the adversarial runs, with 8 elements: the solves do not depend on the mesh or the step
STEPS = 2000


@pytest.mark.parametrize("name", PRODUCTS)
def test_every_step_of_an_adversarial_product_is_solved(name, checked_solves):
    """Each cushion solve of the run is checked as it happens (``checked_solves``)."""
    scn, re_contact = PRODUCTS[name]
    out = fem.solve_fem(scn, 8, scn.drop.duration / STEPS)
    assert all(np.all(np.isfinite(out[c])) for c in CHANNELS)
    assert sum(checked_solves.values()) == STEPS
    y1 = out["main_disp"]
    if re_contact:  # it leaves the cushion and lands on it again inside the window
        off = np.flatnonzero((y1[:-1] > 0) & (y1[1:] <= 0))
        assert off.size and np.any(y1[off[0] + 1:] > 0), "no lift-off and re-contact in the window"


def test_a_curve_without_extrapolation_still_fails_beyond_its_end():
    """The solve probes a linearly continued curve, but a solution beyond the table's end is refused as before."""
    scn = twin_scenarios.build(curve=twin_scenarios.foam_curve(end=0.005), duration=0.03)  # compressed to ~8 mm
    with pytest.raises(scenario.CushionRangeError, match="beyond the end of the curve"):
        fem.solve_fem(scn, 8, scn.drop.duration / STEPS)
    assert np.isfinite(fem.solve_fem(scn.with_overrides({"cushion.extrapolate": "linear"}), 8,
                                     scn.drop.duration / STEPS)["main_disp"]).all()


# ------------------------------------------------------------------ every shipped scenario, and other kernels

SHIPPED = scenario.list_scenarios()


@pytest.mark.parametrize("engine", ["fem", "ifdm"])
@pytest.mark.parametrize("name", SHIPPED)
@MATRIX
def test_every_shipped_scenario_runs(engine, name):
    result = default_run(engine, name)
    assert all(np.all(np.isfinite(result[c])) for c in result.channels)


#: the subprocess's runs and what it prints: {engine/scenario: {channel: peak}} or {engine/scenario: "error"}
_RUNS = """
import json, sys
sys.path.insert(0, sys.argv[1])
from crossval import engines, scenario
out = {}
for item in sys.argv[2].split(","):
    engine, name = item.split("/")
    try:
        result = engines.get(engine).run(scenario.load(name))
        out[item] = {c: p.value for c, p in result.peaks().items()}
    except Exception as exc:
        out[item] = f"{type(exc).__name__}: {exc}"
print(json.dumps(out))
"""
#: the default run's cases: the issue's failure, a curve, lift-off; ``-m slow`` runs every shipped scenario
KERNEL_CASES = ["fem/damped_drop", "fem/tabulated_cushion", "fem/unilateral_e_1000", "ifdm/damped_drop"]
#: main-body peaks are what the cushion solve decides: equal across kernels to the round-off a long recursion
#: accumulates (1e-9, crossval/baseline.py's floor).  The beam's peaks move more: the first beam mode's omega^2 from
#: the generalized eigh differs by ~4e-9 between kernels (measured, Prescott vs Zen, baseline scenario), which
#: shifts beam channels by up to ~2e-7 of their range over a window (physical_drop); 1e-6 holds that and still
#: catches a wrong cushion root (a percent) or a wrong mode (1e-3)
MAIN_BODY_RTOL, BEAM_RTOL = 1e-9, 1e-6


def _run_under(kernel: str, threads: int, cases) -> dict | None:
    env = {**os.environ, "OPENBLAS_CORETYPE": kernel, "OPENBLAS_NUM_THREADS": str(threads),
           "OMP_NUM_THREADS": str(threads)}
    done = subprocess.run([sys.executable, "-c", _RUNS, str(Path(__file__).parent), ",".join(cases)], env=env,
                          capture_output=True, text=True, timeout=900)
    if done.returncode in (-4, 132) or "Illegal instruction" in done.stderr:
        return None  # SIGILL: this CPU lacks the kernel's instructions
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def _check_kernel(kernel: str, threads: int, cases) -> None:
    got = _run_under(kernel, threads, cases)
    if got is None:
        pytest.skip(f"OPENBLAS_CORETYPE={kernel} is not on this CPU (SIGILL)")
    for item in cases:
        assert isinstance(got[item], dict), f"{item} under {kernel}, {threads} threads: {got[item]}"
        here = default_run(*item.split("/"))
        for channel, value in got[item].items():
            rtol = MAIN_BODY_RTOL if channel.startswith("main_") else BEAM_RTOL
            assert value == pytest.approx(here.peak(channel).value, rel=rtol, abs=0), (kernel, threads, item, channel)


@pytest.mark.parametrize("kernel", ["Prescott", "Haswell"])
@MATRIX
def test_runs_agree_under_other_blas_kernels(kernel):
    _check_kernel(kernel, 1, KERNEL_CASES)


@pytest.mark.slow
@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("kernel", ["Prescott", "Sandybridge", "Haswell", "Zen", "SkylakeX"])
def test_every_shipped_scenario_agrees_under_every_kernel(kernel, threads):
    _check_kernel(kernel, threads, [f"{e}/{n}" for e in ("fem", "ifdm") for n in SHIPPED])
