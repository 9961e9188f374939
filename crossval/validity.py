"""Validity warnings: where a result is computed but lies outside its model's or its settings' validity.

Every output carries them (``run --json``, ``compare --json``, stderr, the report) as machine-readable
:class:`ValidityWarning` records: a code, a sentence, the figure and the limit it crossed.

- ``large-deflection``: a *linear* engine's tip deflection above :data:`DEFLECTION_RATIO_LIMIT` of L; with the
  measured model-form error when the large-rotation reference ran.
- ``beyond-elastic-limit``: the peak root stress above the material's elastic limit (every engine is elastic).
- ``outside-validated-range``: a scenario outside the envelope on which the engine's defaults were shown to
  converge (``Engine.VALIDATED``).
- engine-specific ones from ``Engine.validity_warnings`` (e.g. ifdm's numerical damping).
"""

from __future__ import annotations

from .reference import modes as modal
from .result import ValidityWarning

#: tip deflection / length above which the linear theory's geometric error reaches ~0.1 % of the peaks: it grows
#: like (w/L)^2 / 3 (measured: at w/L = 12-13 % the large-rotation engines sit 0.4-0.6 % below fem), so 5 %
#: is ~0.08 %, the accuracy class the simulators are held to
DEFLECTION_RATIO_LIMIT = 0.05


def envelope_quantities(scenario) -> dict[str, float]:
    """Dimensionless quantities that place a scenario in an engine's validated envelope."""
    beam = scenario.beam
    f1 = modal.analytic_frequencies(beam, 1)[0]
    f_main = modal.main_body_frequencies(scenario)["exact_hz"]
    return {
        "tip_mass_ratio": beam.tip_mass / beam.beam_mass,  # m2 / (rho A L)
        "slenderness": beam.length / beam.fibre_distance,  # L / r (r: the outer-fibre distance)
        "frequency_ratio": f1 / f_main,  # first beam frequency over the main body's
    }


def outside_validated(engine, scenario) -> list[tuple[str, float, float, float]]:
    """(quantity, value, low, high) of each :func:`envelope_quantities` of ``scenario`` outside the envelope on
    which ``engine``'s defaults were shown to converge (``Engine.VALIDATED``)."""
    quantities = envelope_quantities(scenario)
    return [(key, quantities[key], low, high) for key, (low, high) in engine.VALIDATED.items()
            if not low <= quantities[key] <= high]


def result_warnings(engine, scenario, result, large_rotation_reference=None) -> list[ValidityWarning]:
    """The warnings of one engine's result on one scenario (``engine`` is the Engine instance)."""
    out = []
    name = result.engine
    if result.provides("tip_rel_disp"):
        ratio = result.peak("tip_rel_disp").abs / scenario.beam.length
        if engine.CAPABILITIES.kinematics == "linear" and ratio > DEFLECTION_RATIO_LIMIT:
            measured = ""
            if large_rotation_reference is not None:
                errors = {c: result.peak(c).abs / large_rotation_reference.peak(c).abs - 1
                          for c in ("tip_rel_disp", "tip_rel_acc", "root_stress")
                          if result.provides(c) and large_rotation_reference.provides(c)}
                measured = "; measured model-form error against " + large_rotation_reference.engine + ": " + ", ".join(
                    f"{c} {100 * e:+.2f} %" for c, e in errors.items())
            out.append(ValidityWarning(
                "large-deflection", name,
                f"the tip moves {100 * ratio:.1f} % of the beam length (limit {100 * DEFLECTION_RATIO_LIMIT:g} %) "
                f"and this engine is linear: expect a model-form error of about (w/L)^2 / 3 = "
                f"{100 * ratio ** 2 / 3:.2f} %{measured}", ratio, DEFLECTION_RATIO_LIMIT))
    if result.provides("root_stress"):
        stress = result.peak("root_stress").abs
        if stress > scenario.beam.elastic_limit:
            out.append(ValidityWarning(
                "beyond-elastic-limit", name,
                f"peak root stress {stress / 1e6:.4g} MPa exceeds the elastic limit "
                f"{scenario.beam.elastic_limit / 1e6:.4g} MPa; the beam model is linear elastic, so the history "
                "after first yield is not physical", stress, scenario.beam.elastic_limit))
    for key, value, low, high in outside_validated(engine, scenario):
        out.append(ValidityWarning(
            "outside-validated-range", name,
            f"{key} = {value:.4g} is outside [{low:.4g}, {high:.4g}], where the engine's defaults were shown "
            "to converge; run `crossval converge` on this scenario before trusting the defaults",
            value, high if value > high else low))
    out += engine.validity_warnings(scenario, dict(result.settings), result)
    return out


def warnings_json(warnings) -> list[dict]:
    return [w.to_dict() for w in warnings]
