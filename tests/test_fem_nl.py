"""fem-nl, the large-rotation reference: rod mechanics, the elastica, agreement with fem at small amplitude,
observed orders, energy, coupling, contact and the geometric effect at large deflection."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq
from scipy.special import ellipe, ellipeinc, ellipk, ellipkinc

from crossval import scenario
from crossval.errors import EngineFailure
from crossval.reference import common, fem_nl
from crossval.reference.beam import assemble_beam
from crossval.reference.fem import solve_fem
from crossval.reference.modes import analytic_frequencies, duffing_amplitude, main_body_frequencies
from crossval.result import COMPARED

#: the aluminium large-deflection case of the brief (tip deflection ~10 % of L)
ALUMINIUM = {"beam.youngs_modulus": 70e9, "beam.density": 2700.0, "beam.length": 0.15, "beam.radius": 0.002,
             "beam.tip_mass": 0.005, "main_body.mass": 3.0, "drop.height": 1.0}
HEAVY_TIP = {"beam.tip_mass": 0.5}


def _peaks(out, channels=COMPARED):
    return np.array([out[c][np.argmax(np.abs(out[c]))] for c in channels])


def _fem_step(scn):
    """fem's automatic step (crossval.engines.fem.auto_time_step): T1 / 500 and T_main / 5000."""
    f1 = analytic_frequencies(scn.beam, 1)[0]
    return min(1 / (500 * f1), 1 / (5000 * main_body_frequencies(scn)["exact_hz"]))


def elastica(alpha: float, length: float, bending_stiffness: float) -> dict:
    """Inextensible cantilever under a vertical dead tip load P that turns the tip by ``alpha`` (closed form).

    With theta(s) the tangent angle, the moment balance ``EI theta' = P (x_L - x(s))`` gives
    ``EI theta'' = -P cos theta`` with theta(0) = 0 and theta'(L) = 0, whose first integral is
    ``EI theta'^2 / 2 = P (sin alpha - sin theta)``.  Substituting ``1 + sin theta = 2 p^2 sin^2 phi`` with
    ``p^2 = (1 + sin alpha) / 2`` (phi runs from phi0 = asin(1 / (sqrt(2) p)) at the root to pi/2 at the tip)
    turns ``ds = dtheta / theta'`` into ``sqrt(EI / P) dphi / sqrt(1 - p^2 sin^2 phi)``, so, with
    K, F, E the complete/incomplete elliptic integrals of the first/second kind of parameter m = p^2:

    * ``L sqrt(P / EI) = K(m) - F(phi0, m)``  (fixes P for a given alpha),
    * ``y_L = sqrt(EI / P) [K - F(phi0) - 2 (E - E(phi0))]``  (from ``sin theta = 2 p^2 sin^2 phi - 1``),
    * ``x_L = int cos theta ds = 2 sqrt(sin alpha) / sqrt(2 P / EI) = sqrt(2 EI sin alpha / P)``.

    Returns the load and the tip displacements (``tip_x = x_L - L``) and rotation.
    """
    m = (1 + math.sin(alpha)) / 2
    phi0 = math.asin(1 / math.sqrt(2 * m))
    first = ellipk(m) - ellipkinc(phi0, m)
    load = bending_stiffness * first**2 / length**2
    scale = math.sqrt(bending_stiffness / load)
    y = scale * (first - 2 * (ellipe(m) - ellipeinc(phi0, m)))
    x = math.sqrt(2 * bending_stiffness * math.sin(alpha) / load)
    return {"load": load, "tip_x": x - length, "tip_y": y, "tip_rotation": alpha}


def extensible_elastica(load: float, axial_stiffness: float, length: float = 1.0,
                        bending_stiffness: float = 1.0) -> dict:
    """The extensible rod fem-nl discretises, clamped, under a vertical dead tip load P: by shooting.

    Energy per reference length ``W = EA (lam - 1)^2 / 2 + EI kappa^2 / 2`` with ``r' = lam (cos theta,
    sin theta)`` (' = d/ds, s the reference arc length) and the curvature of the deformed line ``kappa =
    (r' x r'') / |r'|^3 = theta' / lam``.  With ``m = dW/dtheta' = EI theta' / lam^2``, the stationarity of
    ``int W ds - P y(L)`` gives

    * theta: ``m' = -P lam cos theta``, with ``theta(0) = 0`` and ``m(L) = 0`` (so ``m(0) = P x_L``);
    * lam, algebraic (W has no lam'): ``EA (lam - 1) - m^2 lam / EI = P sin theta``, i.e.
      ``lam = (EA + P sin theta) / (EA - m^2 / EI)``: no boundary condition, and at the root
      ``lam(0) = EA / (EA - m(0)^2 / EI) > 1``, which a clamp holding ``|r'(0)| = 1`` contradicts.

    ``theta, m, x, y`` are integrated from the root (DOP853, rtol 1e-12) and brentq finds ``m(0)`` with
    ``m(L) = 0``.  Returns fem-nl's quantities (``tip_x = x_L - L``, ``tip_y``, ``tip_rotation``,
    ``root_moment = -m(0)``, fem's sign) and the root stretch ``root_stretch = lam(0)``.
    """
    ei, ea, p = bending_stiffness, axial_stiffness, load

    def rhs(s, z):
        theta, m = z[0], z[1]
        stretch = (ea + p * math.sin(theta)) / (ea - m * m / ei)
        return [m * stretch**2 / ei, -p * stretch * math.cos(theta), stretch * math.cos(theta),
                stretch * math.sin(theta)]

    def tip(m0):
        return solve_ivp(rhs, (0.0, length), [0.0, m0, 0.0, 0.0], method="DOP853", rtol=1e-12,
                         atol=1e-14).y[:, -1]

    # m(L) < 0 for a small root moment (the beam barely bends), > 0 for P L (x_L < L); lam stays finite below
    # sqrt(EI EA)
    m0 = brentq(lambda m: tip(m)[1], 1e-9 * p * length, min(p * length, 0.99 * math.sqrt(ei * ea)),
                xtol=1e-15, rtol=1e-15)
    theta, _, x, y = tip(m0)
    return {"tip_x": x - length, "tip_y": y, "tip_rotation": theta, "root_moment": -m0,
            "root_stretch": ea / (ea - m0 * m0 / ei)}


def test_elastica_closed_form_reduces_to_linear_theory_at_small_load():
    # P L^2 / (3 EI) is the linear tip deflection; the first correction is O(alpha^2) ~ 1e-6 at 1e-3 rad
    ref = elastica(1e-3, 1.0, 1.0)
    assert ref["tip_y"] == pytest.approx(ref["load"] / 3, rel=1e-5)


def test_force_and_tangent_are_the_derivatives_of_the_energy():
    """Analytic internal force and tangent against central differences at a large-rotation state.
    Tolerance: central differences with step 1e-7 carry O(1e-14) truncation and ~1e-9 relative round-off."""
    rod = fem_nl.Rod(0.1, 12.7, 5.6e6, 4)
    rng = np.random.default_rng(1)
    u = rng.normal(size=rod.n_dofs) * np.tile([1e-3, 1e-3, 0.1, 0.1], rod.n + 1)  # slopes ~0.1 rad
    eye = np.eye(rod.n_dofs)
    step = 1e-7
    force_fd = np.array([(rod.energy(u + step * e) - rod.energy(u - step * e)) / (2 * step) for e in eye])
    tangent_fd = np.array([(rod.force(u + step * e) - rod.force(u - step * e)) / (2 * step) for e in eye]).T
    force, tangent = rod.force(u), rod.tangent(u)
    assert np.max(np.abs(force - force_fd)) < 1e-8 * np.max(np.abs(force))
    assert np.max(np.abs(tangent - tangent_fd)) < 1e-8 * np.max(np.abs(tangent))
    np.testing.assert_allclose(tangent, tangent.T, rtol=0, atol=1e-12 * np.max(np.abs(tangent)))
    # the batched (time history) path gives the same forces as the single-state kernel
    buffer, _, free_force = rod.force_kernel()
    buffer[:] = u
    np.testing.assert_array_equal(free_force(), force[rod.free])
    np.testing.assert_allclose(rod.force(np.stack([u, 2 * u]))[1], rod.force(2 * u), rtol=0,
                               atol=1e-12 * np.max(np.abs(force)))


def test_kelvin_voigt_damping_acts_on_the_material_strain_rates():
    """Beam damping: section forces EA (eps + beta eps_t), EI (kappa + beta kappa_t). So the damping force is
    beta grad(phi) with phi = sum_g w (EA eps_t eps + EI kappa_t kappa) at frozen rates (central differences,
    tolerance as above), vanishes for a rigid rotation (objective; round-off), dissipates, and is fem's
    beta K0 u_t at small amplitude (round-off relative to the 1e-9 amplitude)."""
    rod = fem_nl.Rod(0.1, 12.7, 5.6e6, 4)
    rng = np.random.default_rng(2)
    u = rng.normal(size=rod.n_dofs) * np.tile([1e-3, 1e-3, 0.1, 0.1], rod.n + 1)
    v = rng.normal(size=rod.n_dofs) * np.tile([0.1, 0.1, 10.0, 10.0], rod.n + 1)
    beta = 3e-5
    damping = rod.force(u, v, beta) - rod.force(u)
    step = 1e-7
    eps_t, kappa_t = ((a - b) / (2 * step) for a, b in zip(rod.strains(u + step * v), rod.strains(u - step * v)))
    wa = rod.axial_weights  # per element: the tip element has its own rule
    xb, wb = common.gauss_points(fem_nl.BENDING_GAUSS_POINTS)

    def phi(x):
        eps, kappa = rod.strains(x)
        return beta * rod.l * (rod.ea * np.sum(eps_t * eps * wa) + rod.ei * np.sum(kappa_t * kappa * wb))

    grad = np.array([(phi(u + step * e) - phi(u - step * e)) / (2 * step) for e in np.eye(rod.n_dofs)])
    assert np.max(np.abs(damping - grad)) < 1e-7 * np.max(np.abs(damping))
    nodes = u.reshape(-1, 4) + np.c_[np.linspace(0, 0.1, rod.n + 1), np.zeros(rod.n + 1), np.ones(rod.n + 1),
                                     np.zeros(rod.n + 1)]
    rotation = np.c_[-nodes[:, 1], nodes[:, 0], -nodes[:, 3], nodes[:, 2]].ravel()  # d/dt of a rigid rotation
    assert np.max(np.abs(rod.force(u, rotation, beta) - rod.force(u))) < 1e-12 * np.max(np.abs(damping))
    assert v @ damping > 0
    k0 = rod.tangent(np.zeros(rod.n_dofs))
    small = 1e-9 * u
    np.testing.assert_allclose(rod.force(small, v, beta) - rod.force(small), beta * k0 @ v, rtol=0,
                               atol=1e-9 * np.max(np.abs(beta * k0 @ v)))


def test_undeformed_matrices_are_the_hermite_beam_of_fem():
    """At the straight state the transverse block of the tangent and of the mass are fem's Hermite matrices
    (same shape functions), and x decouples from y: so at small amplitude fem-nl reduces to fem. Round-off."""
    ei, rho_a, length, n, tip = 12.7, 0.22, 0.1, 5, 0.02
    rod = fem_nl.Rod(length, ei, 5.6e6, n)
    mass = rod.mass(rho_a, tip)
    stiffness = rod.tangent(np.zeros(rod.n_dofs))
    m_ref, k_ref = assemble_beam(ei, rho_a, length, n, tip)
    y = np.sort(np.r_[1:rod.n_dofs:4, 3:rod.n_dofs:4])
    x = np.sort(np.r_[0:rod.n_dofs:4, 2:rod.n_dofs:4])
    np.testing.assert_allclose(stiffness[np.ix_(y, y)], k_ref, rtol=0, atol=1e-12 * np.max(k_ref))
    np.testing.assert_allclose(mass[np.ix_(y, y)], m_ref, rtol=0, atol=1e-14 * np.max(m_ref))
    assert np.max(np.abs(stiffness[np.ix_(x, y)])) == 0 and np.max(np.abs(mass[np.ix_(x, y)])) == 0


@pytest.mark.parametrize("degrees", [20, 45, 60, 70])
def test_static_large_deflection_matches_the_elastica(degrees):
    """Tip-loaded cantilever, 16 elements, against the closed form. A slender beam (EA L^2 / EI = 1e8, so
    P / EA < 6e-8: extensibility is far below the tolerance). Tolerance 1e-4 (the brief); measured <= 5.8e-7, of
    which ~1e-7 is the extensibility the closed form leaves out (the error falls at 4th order in the mesh:
    test_static_mesh_convergence_is_fourth_order)."""
    ref = elastica(math.radians(degrees), 1.0, 1.0)
    got = fem_nl.static_tip_load(1.0, 1.0, 1e8, 16, ref["load"])
    for key in ("tip_x", "tip_y", "tip_rotation"):
        assert got[key] == pytest.approx(ref[key], rel=1e-4), key
    # rotational invariance of the strain energy makes the clamp reaction the exact moment of the dead load;
    # tolerance: round-off of the stiff axial forces (EA / P ~ 1e8 times 1e-16, measured <= 6e-14)
    assert got["root_moment"] == pytest.approx(-ref["load"] * (1.0 + got["tip_x"]), rel=1e-9)


def test_shooting_reference_is_the_closed_form_elastica_when_inextensible():
    """The shooting solution of the extensible rod against the elliptic-integral elastica, two independent
    solutions: at EA L^2 / EI = 1e12 the stretch (P / EA ~ 4e-12) is below the tolerance, 1e-9 (measured
    1.1e-11: the integrator's rtol 1e-12)."""
    ref = elastica(math.radians(70), 1.0, 1.0)
    got = extensible_elastica(ref["load"], 1e12)
    for key in ("tip_x", "tip_y", "tip_rotation"):
        assert got[key] == pytest.approx(ref[key], rel=1e-9), key
    assert got["root_moment"] == pytest.approx(-ref["load"] * (1.0 + ref["tip_x"]), rel=1e-9)


@pytest.mark.parametrize("axial, load, band", [(100.0, 5.0, 0.15), (1e8, 5.08, 0.3)],
                         ids=["EA-L2-EI-100", "slender"])
def test_static_mesh_convergence_is_fourth_order(axial, load, band):
    """Cubic Hermite position field, the clamp holding the root's direction but not its stretch: the static
    error against the same extensible rod solved by shooting falls like h^4. Observed order: the slope of
    log error against log h over 8, 16, 32, 64 elements (np.polyfit), per quantity.

    EA L^2 / EI = 100 and P L^2 / EI = 5 (tip rotation 73 degrees, root stretch lam(0) = 1.098): measured
    3.96 / 3.95 / 3.98 / 3.96 on tip_x / tip_y / tip_rotation / root_moment, errors 6.5e-6 ... 1.5e-6 at 16
    elements; with the root slope held at (1, 0) instead they were first order (tip_x 2.8e-3 / 1.4e-3 /
    6.8e-4 at 16 / 32 / 64 elements, orders 1.09 / 1.03 / 1.01): the held |r'(0)| = 1 contradicts lam(0).
    Band 4 +- 0.15 (the measured spread plus margin). Slender (EA L^2 / EI = 1e8, 70 degrees): measured 4.23 /
    3.77 / 3.86 / 4.23 (two error terms of different signs), band 4 +- 0.3. The root stretch is a free
    coordinate now, converging to lam(0) at second order (nodal slopes are not where the 2-point axial rule
    samples the strain): measured 3.3e-5 off at 64 elements (EA L^2 / EI = 100), held to 1e-4. The root moment
    (the clamp reaction times x'(0)) is the section's moment there, ``m(0) = EI kappa(0) / lam(0)`` from the
    first element's curvature, to that curvature's discretisation error (measured 6.1e-4 / 3.2e-5 / 8.7e-6 at 16
    / 32 / 64 elements), held to 3e-5 at 64."""
    ref = extensible_elastica(load, axial)
    meshes = np.array([8, 16, 32, 64])
    keys = ("tip_x", "tip_y", "tip_rotation", "root_moment")
    runs = [fem_nl.static_tip_load(1.0, 1.0, axial, n, load) for n in meshes]
    errors = np.array([[abs(run[key] / ref[key] - 1) for key in keys] for run in runs])
    orders = np.array([np.polyfit(np.log(1.0 / meshes), np.log(errors[:, j]), 1)[0] for j in range(len(keys))])
    assert np.all(np.abs(orders - 4.0) < band), dict(zip(keys, orders))
    if axial == 100.0:
        finest = runs[-1]
        assert abs(finest["root_stretch"] - ref["root_stretch"]) < 1e-4
        assert ref["root_stretch"] > 1.09  # the stretch the old clamp forbade
        _, d1, d2 = common.hermite(np.array([0.0]), 1.0 / meshes[-1])
        nodes = finest["u"][:8].reshape(4, 2)  # first element: r_0, r'_0, r_1, r'_1 (displacements)
        slope, second = d1[0] @ nodes + [1.0, 0.0], d2[0] @ nodes
        stretch = math.hypot(*slope)
        kappa = (slope[0] * second[1] - slope[1] * second[0]) / stretch**3
        assert -kappa / stretch == pytest.approx(finest["root_moment"], rel=3e-5)  # fem's sign: -m(0)


def test_reduced_axial_integration_avoids_membrane_locking():
    """Why the axial energy uses 2 Gauss points (3 in the tip element only): with 3 everywhere (exact at small
    strain) the slender elastica locks, over 1000x the error at 16 elements (measured 6.8e-4 vs 2.0e-7 on tip_x
    at 70 degrees)."""
    ref = elastica(math.radians(70), 1.0, 1.0)
    reduced = fem_nl.static_tip_load(1.0, 1.0, 1e8, 16, ref["load"])
    exact = fem_nl.static_tip_load(1.0, 1.0, 1e8, 16, ref["load"], axial_points=3)
    assert abs(exact["tip_x"] / ref["tip_x"] - 1) > 10 * abs(reduced["tip_x"] / ref["tip_x"] - 1)


@pytest.mark.parametrize("name, overrides", [
    ("hao_chen_2015", {}),
    ("hao_chen_2015", {"cushion.contact": "unilateral", "drop.gravity_during_impact": True}),
    ("hao_chen_2015", {"beam.tip_mass": 0.0}),
    ("hao_chen_2015", {"coupling": "one-way"}),
    ("damped_drop", {"cushion.damping": 0.0}),  # the viscous cushion's jump at contact: see below
    ("tabulated_cushion", {}),
    ("rectangular_strip", {}),
], ids=["bilateral", "unilateral-gravity", "no-tip-mass", "one-way", "beam-damping", "measured-curve", "rectangle"])
def test_small_amplitude_reduces_to_fem(name, overrides):
    """Drop height 0.6 mm (tip deflection <= 1.5e-4 L): the geometric effect ~ (w/L)^2 <= 2e-8, so fem-nl must
    equal fem (same mesh, same step, same modal stepping of the linear part, the same damping at small
    amplitude). Tolerance 1e-6: measured <= 2e-8 at 6 mm on the circular beams, the margin covers the Newton
    tolerance (1e-10 relative)."""
    scn = scenario.load(name, {"drop.height": 0.0006, **overrides})
    dt = _fem_step(scn)
    fem = solve_fem(scn, 8, dt)
    nl = fem_nl.solve_fem_nl(scn, 8, dt)
    np.testing.assert_allclose(_peaks(nl), _peaks(fem), rtol=1e-6)
    np.testing.assert_allclose(nl["main_disp"], fem["main_disp"], rtol=0, atol=1e-9 * np.max(fem["main_disp"]))


def test_viscous_cushion_pushes_c_v0_at_contact():
    """A viscous cushion's force jumps to c v0 at contact (y1 = 0 moving in): fem-nl starts the first step's
    first-order hold from that right limit, so the jump costs no first-order error (fem takes F(0) = 0).
    The first acceleration is the one of M a = -c v0 e0 (round-off); the displacement and stress peaks at the
    default step agree with half of it within 1e-5 (measured 3e-7; with F(0) = 0 it was 4e-5)."""
    scn = scenario.load("damped_drop")
    dt = fem_nl.auto_time_step(scn)
    out = fem_nl.solve_fem_nl(scn, 8, dt)
    mass = fem_nl.drop_model(scn, 8).mass
    force = scn.cushion.damping * scn.drop.impact_velocity
    assert out["main_acc"][0] == pytest.approx(-force * np.linalg.inv(mass)[0, 0], rel=1e-10)
    fine = fem_nl.solve_fem_nl(scn, 8, dt / 2)
    rel = _peaks(out) / _peaks(fine) - 1
    assert abs(rel[0]) < 1e-5 and abs(rel[2]) < 1e-5, rel


def test_baseline_geometric_effect_is_below_1e_4(baseline):
    """The baseline bends the tip by 0.4 % of L: the geometric effect on the peaks is O((w/L)^2) ~ 1e-5.
    Measured (16 elements, fem's step for both): tip_rel_disp -1.7e-5, tip_rel_acc -5.7e-5, root_stress
    -9.8e-6 relative to fem, so fem-nl agrees with fem within 1e-4 there and sits below it."""
    dt = _fem_step(baseline)
    rel = _peaks(fem_nl.solve_fem_nl(baseline, 16, dt)) / _peaks(solve_fem(baseline, 16, dt)) - 1
    assert np.all(rel < 0) and np.all(rel > -1e-4), rel


def test_observed_order_in_time_is_two():
    """Aluminium case (the largest time error): peaks at dt, dt/2, dt/4 (fem's step, 8 elements); Richardson
    order of each peak. Formal order 2 (exact linear modes, first-order hold of the load); measured 2.02,
    2.18, 2.07."""
    scn = scenario.load("hao_chen_2015", ALUMINIUM)
    dt = _fem_step(scn)
    peaks = [_peaks(fem_nl.solve_fem_nl(scn, 8, dt / f)) for f in (1, 2, 4)]
    orders = np.log2((peaks[0] - peaks[1]) / (peaks[1] - peaks[2]))
    assert np.all((1.8 < orders) & (orders < 2.4)), orders


def test_observed_order_in_mesh_is_four():
    """Heavy tip (0.5 kg, tip deflection 11 % of L): peaks at 2, 4, 8 elements, fixed step. Formal order 4
    (cubic Hermite position, moment from the clamp reaction); measured 3.71, 3.53, 3.86. Below 4 on these coarse
    meshes as the static rod of the same EA L^2 / EI = 4.4e3 is (3.1, 3.5, 3.8, 3.95 from 4 to 64 elements,
    test_static_mesh_convergence_is_fourth_order's reference), hence the band 3.4-4.7."""
    scn = scenario.load("hao_chen_2015", HEAVY_TIP)
    dt = _fem_step(scn)
    peaks = [_peaks(fem_nl.solve_fem_nl(scn, n, dt)) for n in (2, 4, 8)]
    orders = np.log2((peaks[0] - peaks[1]) / (peaks[1] - peaks[2]))
    assert np.all((3.4 < orders) & (orders < 4.7)), orders


@pytest.mark.parametrize("overrides", [{}, HEAVY_TIP], ids=["baseline", "heavy-tip"])
def test_energy_is_conserved_at_second_order(baseline, overrides):
    """Undamped bilateral two-way drop without gravity: kinetic + strain + cushion energy is an invariant.
    Measured drift at 2500 / 5000 steps (8 elements): baseline 1.07e-6 / 2.67e-7, heavy tip 4.2e-6 / 1.0e-6
    (order 2.0 and 2.05)."""
    scn = baseline.with_overrides(overrides)
    drifts = []
    for n_steps in (2500, 5000):
        out = fem_nl.solve_fem_nl(scn, 8, scn.drop.duration / n_steps, keep_state=True)
        energy = fem_nl.mechanical_energy(scn, 8, out)
        total_mass = scn.main_body.mass + scn.beam.beam_mass + scn.beam.tip_mass
        assert energy[0] == pytest.approx(0.5 * total_mass * scn.drop.impact_velocity**2, rel=1e-14)
        drifts.append((energy.max() - energy.min()) / energy[0])
    assert drifts[1] < 2e-6, drifts
    assert 1.8 < np.log2(drifts[0] / drifts[1]) < 2.3, drifts


def test_one_way_main_body_is_the_duffing_oscillator(baseline):
    """One-way (eq. 36): y1 is the lone Duffing oscillator, independent of the beam (to round-off: the beam
    enters row 0 of the step only through the ~1e-16 off-diagonal round-off of the inverted modal matrices;
    measured 4e-13 between a 0.02 kg and a 0.5 kg tip), and reaches the energy-balance amplitude (tolerance
    as in test_fem: the O(h^2) integrator and peak sampling, ~1e-7)."""
    one_way = baseline.with_overrides({"coupling": "one-way"})
    light = fem_nl.solve_fem_nl(one_way, 8, 1e-5)
    heavy = fem_nl.solve_fem_nl(one_way.with_overrides(HEAVY_TIP), 8, 1e-5)
    np.testing.assert_allclose(light["main_disp"], heavy["main_disp"], rtol=0,
                               atol=1e-11 * np.max(np.abs(light["main_disp"])))
    amplitude = duffing_amplitude(one_way.main_body.mass, one_way.cushion.k0, one_way.cushion.e,
                                  one_way.drop.impact_velocity)
    assert np.max(np.abs(light["main_disp"])) == pytest.approx(amplitude, rel=1e-6)


def test_two_way_peaks_are_slightly_lower(baseline):
    """The beam's inertia on the main body lowers the peaks (PHYSICS.md: ~0.2 %; fem: -0.15 %)."""
    two = _peaks(fem_nl.solve_fem_nl(baseline, 8, 1e-5))
    one = _peaks(fem_nl.solve_fem_nl(baseline.with_overrides({"coupling": "one-way"}), 8, 1e-5))
    rel = two / one - 1
    assert -0.003 < rel[0] < -0.0005 and -0.003 < rel[2] < -0.0005, rel


def test_unilateral_equals_bilateral_until_rebound(baseline):
    """PHYSICS.md: both contact laws agree until the rebound at about 31.9 ms, then the package flies."""
    bilateral = fem_nl.solve_fem_nl(baseline, 8, 1e-5)
    unilateral = fem_nl.solve_fem_nl(baseline.with_overrides({"cushion.contact": "unilateral"}), 8, 1e-5)
    apart = np.nonzero(np.abs(unilateral["main_disp"] - bilateral["main_disp"]) > 1e-12)[0][0]
    assert bilateral["time"][apart] == pytest.approx(31.9e-3, abs=0.2e-3)
    assert np.max(np.abs(unilateral["main_disp"] - bilateral["main_disp"])) > 1e-3


@pytest.mark.parametrize("overrides, measured", [
    (HEAVY_TIP, (-7.06e-3, -7.98e-3, -3.57e-3)),
    (ALUMINIUM, (-1.68e-3, -2.99e-3, +7.65e-4)),
], ids=["heavy-tip", "aluminium"])
def test_large_deflection_departs_from_linear_fem(overrides, measured):
    """Tip deflection ~10 % of L: the geometric effect is O((w/L)^2 / 3) ~ 0.3-0.4 %. Measured (16 elements,
    fem-nl's default step, fem at 16 elements and its step): heavy tip 0.5 kg (w/L = 0.111) -0.71 % / -0.80 % /
    -0.36 %; aluminium (w/L = 0.101) -0.17 % / -0.30 % / +0.08 % (its light beam responds dynamically: the
    stiffening raises the frequencies, and the stress peak rises slightly). Checked: each within 10 % of the
    measured shift (both solvers are converged to < 1e-4 there, 3 % of the smallest shift), and the tip
    deflection below fem."""
    scn = scenario.load("hao_chen_2015", overrides)
    nl = _peaks(fem_nl.solve_fem_nl(scn, 16, fem_nl.auto_time_step(scn)))
    fem = _peaks(solve_fem(scn, 16, _fem_step(scn)))
    rel = nl / fem - 1
    np.testing.assert_allclose(rel, measured, rtol=0.1)
    w_over_l = abs(fem[0]) / scn.beam.length
    assert rel[0] < 0 and np.all(np.abs(rel) < w_over_l**2)


def test_newton_failure_raises_engine_failure(baseline):
    with pytest.raises(EngineFailure, match=r"fem-nl: Newton did not converge at t = "):
        fem_nl.solve_fem_nl(baseline, 4, 1e-5, max_iterations=1)


@pytest.mark.parametrize("name", ["damped_drop", "large_deflection"])
def test_newton_terminates_at_round_off_below_any_tolerance(name):
    """rtol = 0 is met by no arithmetic: each step's Newton stops at its correction's own rounding level, measured
    as it goes, instead of failing (with the fixed relative test rtol = 1e-16 failed at the first steps of both).
    The damped drop has every load path: beam damping, a viscous unilateral cushion, a lift-off. First 10 ms, 8
    elements: peaks equal those at rtol = 1e-13 within 1e-8 (measured 3.2e-14 and 1.5e-9: 1e-13 per step adds
    up over the steps)."""
    scn = scenario.load(name, {"drop.duration": 0.01})
    dt = fem_nl.auto_time_step(scn)
    exact = fem_nl.solve_fem_nl(scn, 8, dt, rtol=0.0)
    tight = fem_nl.solve_fem_nl(scn, 8, dt, rtol=1e-13)
    np.testing.assert_allclose(_peaks(exact), _peaks(tight), rtol=1e-8)


def test_damped_large_deflection_converges():
    """Beam damping at large deflection (0.5 kg tip, zeta = 5 %, first 20 ms, 8 elements): Newton on the load,
    whose iterate carries its own damping rates, converges (measured 1.35 evaluations per step), where iterating
    q with the last iterate's rates stalled at t = 15.6 ms (25 iterations). Its peaks at dt and dt / 2 agree
    within 1e-5 (measured 3.9e-6: the step's second-order error)."""
    scn = scenario.load("hao_chen_2015", {**HEAVY_TIP, "beam.damping_ratio": 0.05, "drop.duration": 0.02})
    dt = fem_nl.auto_time_step(scn)
    stats = {}
    coarse = fem_nl.solve_fem_nl(scn, 8, dt, stats=stats)
    fine = fem_nl.solve_fem_nl(scn, 8, dt / 2)
    np.testing.assert_allclose(_peaks(coarse), _peaks(fine), rtol=1e-5)
    assert stats["evaluations"] < 2 * stats["steps"], stats


@pytest.mark.parametrize("axial", [100.0, 1e8])
def test_static_newton_terminates_at_round_off(axial):
    """The static solve with rtol = 0 stops at the correction's rounding level (measured by moving the state an
    ulp) instead of failing; it is the rtol = 1e-12 solution to round-off (measured <= 4e-16)."""
    exact = fem_nl.static_tip_load(1.0, 1.0, axial, 16, 5.0, rtol=0.0)
    tight = fem_nl.static_tip_load(1.0, 1.0, axial, 16, 5.0)
    for key in ("tip_x", "tip_y", "tip_rotation", "root_moment"):
        assert exact[key] == pytest.approx(tight[key], rel=1e-14), key


@pytest.mark.slow
@pytest.mark.parametrize("name, overrides", [(n, {}) for n in scenario.list_scenarios()]
                         + [("hao_chen_2015", HEAVY_TIP), ("hao_chen_2015", ALUMINIUM),
                            ("hao_chen_2015", {"beam.tip_mass": 0.0})])
def test_default_settings_converge_peaks_to_1e_4(name, overrides):
    """Defaults (16 elements, auto_time_step) against 32 elements and a step / 8: each of the three peaks within
    1e-4 (the brief; the table in the module docstring). One exception, measured: without a tip mass the tip
    acceleration is carried by the high modes and its peak scatters by +-4e-4 with the mesh in fem too, at
    every mesh from 16 to 96 elements (8.9e-4 between 16 and 32); that peak is held to 1.5e-3."""
    scn = scenario.load(name, overrides)
    default = fem_nl.solve_fem_nl(scn, fem_nl.default_elements(scn), fem_nl.auto_time_step(scn))
    fine = fem_nl.solve_fem_nl(scn, 32, fem_nl.auto_time_step(scn) / 8)
    err = np.abs(_peaks(default) / _peaks(fine) - 1)
    tolerance = np.array([1e-4, 1.5e-3 if scn.beam.tip_mass == 0 else 1e-4, 1e-4])
    assert np.all(err < tolerance), dict(zip(COMPARED, err))
