"""What no engine here can represent: a component that is not a slender beam, a drop that would fold it, derived
quantities that overflow. Every engine refuses such a scenario before it looks at its settings
(``Engine.resolve_settings``), with one line naming the key to change."""

from __future__ import annotations

import numpy as np

from ..errors import ScenarioError
from . import modes as modal

#: below this length-to-radius ratio the component is not a slender beam: the shear deflection Euler-Bernoulli
#: neglects is 3 E r^2 / (4 kappa G L^2) of the bending one, 2.2 % at L/r = 10 (steel, kappa = 0.9), and every
#: engine here (Euler-Bernoulli, hinge chains, Kirchhoff cables) leaves it out
MIN_SLENDERNESS = 10.0
#: the dimension that sets a section's outer-fibre distance (named in the slenderness refusal)
_SECTION_SIZE = {"circle": "radius", "tube": "outer_radius", "rectangle": "height"}
#: a quasi-static tip deflection estimate above this fraction of L cannot be represented by any beam model here
MAX_DEFLECTION_RATIO = 1.0


def check_representable(scenario) -> None:
    """Refuse (ScenarioError, one line naming the key) a scenario no engine can represent: not a slender beam,
    derived quantities that overflow, a drop that would fold the beam."""
    beam = scenario.beam
    slenderness = beam.length / beam.fibre_distance
    if slenderness < MIN_SLENDERNESS:
        raise ScenarioError(f"beam.{_SECTION_SIZE[beam.section]}: L/r = {slenderness:.3g} is below {MIN_SLENDERNESS:g}: not a slender beam "
                            "(shear, which every engine here neglects, would be > 2 % of the deflection); use a "
                            "smaller radius or a longer beam")
    try:
        f1 = float(modal.analytic_frequencies(beam, 1)[0])
        main = modal.main_body_frequencies(scenario)
    except (ArithmeticError, ValueError, IndexError, RuntimeError) as exc:
        raise ScenarioError(f"scenario: its frequencies cannot be computed ({exc}); check beam.* and cushion.*") \
            from None
    amplitude = main["amplitude_m"]
    if scenario.excitation.prescribed:
        acceleration, cause = scenario.excitation.peak, "excitation.peak"
    else:
        force = scenario.cushion.k0 * amplitude + scenario.cushion.e * amplitude**3
        acceleration, cause = force / scenario.main_body.mass, "drop.height"
    # quasi-static tip deflection under the peak deceleration: tip mass (L^3 / 3EI) plus the beam's own weight
    # (L^4 / 8EI per unit length)
    stiffness = beam.bending_stiffness
    if not (np.isfinite(stiffness) and stiffness > 0):
        raise ScenarioError(f"beam.youngs_modulus: the bending stiffness E I = {stiffness!r} underflows or "
                            "overflows; check beam.youngs_modulus and beam.radius")
    deflection = acceleration * (beam.tip_mass * beam.length**3 / 3 + beam.mass_per_length * beam.length**4 / 8) \
        / stiffness
    derived = {"first beam frequency": f1, "main-body frequency": main["exact_hz"], "cushion compression": amplitude,
               "peak deceleration": acceleration, "tip deflection estimate": deflection}
    for what, value in derived.items():
        if not np.isfinite(value) or (what.endswith("frequency") and value <= 0):
            raise ScenarioError(f"scenario: the {what} is {value!r} (overflow or degenerate input); check "
                                "drop.height, cushion.*, beam.* and main_body.mass")
    if deflection > MAX_DEFLECTION_RATIO * beam.length:
        raise ScenarioError(f"{cause}: the quasi-static tip deflection estimate {deflection:.3g} m is "
                            f"{deflection / beam.length:.3g} times the beam length {beam.length:g} m: no beam model "
                            f"represents that; lower {cause} or stiffen the beam")


def estimates(scenario) -> dict[str, float]:
    """The quantities a user should sanity-check before running anything (``crossval check``), by closed forms:

    - ``first_beam_frequency_hz``: the clamped beam with its tip mass (the exact frequency equation);
    - ``main_body_frequency_hz``: the Duffing main body at the drop's energy (``nan`` for a measured curve, whose
      "frequency" changes along the stroke), or a pulse's own ``1 / (2 T)``;
    - ``impact_velocity_m_s``: ``sqrt(2 g H)``, or the pulse's velocity change;
    - ``compression_m``: the cushion's largest compression, from the energy balance ``int F dy = m1 v0^2 / 2`` (the
      curve's own integral for a measured curve); ``peak_deceleration_m_s2``: the cushion force there over ``m1``
      (the pulse's peak for a prescribed pulse);
    - ``static_deflection_m``: the tip's deflection under 1 g, ``g (m2 L^3 / 3 + rho A L^4 / 8) / EI``;
    - ``quasi_static_stress_pa``: the root stress if the peak deceleration were applied slowly, ``a (m2 L +
      rho A L^2 / 2) c / I``: the order of the answer (a short impact can amplify it up to ~2x, a long one not);
    - ``slenderness``: ``L / c`` (``c`` the outer-fibre distance; below :data:`MIN_SLENDERNESS` no engine here
      applies); ``frequency_ratio``: beam over main-body frequency (above ~2 the beam follows the body nearly
      quasi-statically).
    """
    from scipy import integrate, optimize

    beam, cushion = scenario.beam, scenario.cushion
    f1 = float(modal.analytic_frequencies(beam, 1)[0])
    v0 = scenario.initial_velocity
    if scenario.excitation.prescribed:
        main_hz = 0.5 / scenario.excitation.duration
        compression, deceleration = float(scenario.excitation.displacement(scenario.excitation.duration)), \
            scenario.excitation.peak
    else:
        energy = 0.5 * scenario.main_body.mass * v0**2
        if cushion.is_cubic:
            main = modal.main_body_frequencies(scenario)
            main_hz, compression = main["exact_hz"], main["amplitude_m"]
        else:
            main_hz = float("nan")
            end = cushion.curve_table[-1][0]
            stored = lambda y: integrate.quad(lambda x: float(cushion.elastic(x)), 0.0, y, limit=200)[0]
            top = end if cushion.extrapolate != "linear" else end * 1e3
            # inf: the drop's energy is more than the curve stores up to its end (the run will fail there)
            compression = (optimize.brentq(lambda y: stored(y) - energy, 0.0, top, xtol=1e-12)
                           if stored(top) >= energy else float("inf"))
        at = compression if np.isfinite(compression) else cushion.curve_table[-1][0]
        deceleration = float(cushion.elastic(at)) / scenario.main_body.mass
    g = scenario.drop.gravity
    weight_moment = beam.tip_mass * beam.length + beam.mass_per_length * beam.length**2 / 2
    return {
        "first_beam_frequency_hz": f1, "main_body_frequency_hz": float(main_hz), "impact_velocity_m_s": v0,
        "compression_m": float(compression), "peak_deceleration_m_s2": float(deceleration),
        "static_deflection_m": g * (beam.tip_mass * beam.length**3 / 3 + beam.mass_per_length * beam.length**4 / 8)
        / beam.bending_stiffness,
        "quasi_static_stress_pa": deceleration * weight_moment * beam.fibre_distance / beam.second_moment,
        "slenderness": beam.length / beam.fibre_distance,
        "frequency_ratio": f1 / main_hz if main_hz > 0 else float("nan"),
    }
