"""The MuJoCo stiffness calibration table: what bending stiffness a MuJoCo beam model really has.

For each model of the cantilever in MuJoCo, the hinge chain of ``mujoco`` under each stiffness rule (``naive``,
``half-root``, ``f1-matched``, ``f1f2-matched``) over a range of link counts and the 1-D flexcomp cable of
``mujoco-flex`` over its segment counts, the *effective* bending stiffness ``EI_eff`` is measured two ways and set
against the Euler-Bernoulli ``EI``:

- static: the tip deflection ``delta`` under a tip force ``P`` with the main body fixed and gravity off, from the
  model's own stiffness matrix (``delta = (K^-1 f)_tip``: static, so the tip mass plays no part), and
  ``EI_eff = P L^3 / (3 delta)``, the Euler-Bernoulli cantilever formula solved for EI;
- dynamic: the model's frequencies ``f_k`` with the main body fixed (tip mass included); at fixed mass the
  Euler-Bernoulli frequencies scale with ``sqrt(EI)``, so ``EI_eff,k = EI (f_k / f_k,EB)^2`` (modes 1 and 2).

A model with ``EI_eff = EI`` three ways is a faithful beam. The data (:func:`calibration_table`, a list of frozen
:class:`CalibrationRow`) is rendered by the report; :func:`calibration_answer` turns it into the paragraph "what to
set in MuJoCo for a beam of E, I, L". No rendering here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..reference.modes import analytic_frequencies
from ..scenario import Scenario

#: the link / segment counts of the table
LINKS = (4, 6, 8, 10, 14, 20, 28, 40)
#: the chain's stiffness rules, in the order of ``mujoco``'s setting
CHAIN_RULES = ("naive", "half-root", "f1-matched", "f1f2-matched")
FLEX = "flex"  #: the ``rule`` of the flexcomp rows
#: the engines this study is about (its subject, not a capability): the hinge chain and the flexcomp cable
CHAIN_ENGINE, FLEX_ENGINE = "mujoco", "mujoco-flex"


@dataclass(frozen=True)
class CalibrationRow:
    """Effective bending stiffness of one MuJoCo beam model, as ratios ``EI_eff / EI`` (1 = Euler-Bernoulli)."""

    engine: str  #: "mujoco" (hinge chain) or "mujoco-flex" (flexcomp cable)
    rule: str  #: the chain's stiffness rule, or "flex"
    links: int  #: links of the chain / segments of the cable
    static_ratio: float  #: EI_eff / EI from the static tip deflection under a tip force
    f1_ratio: float  #: EI_eff / EI from the first frequency, (f1 / f1_EB)^2
    f2_ratio: float  #: EI_eff / EI from the second frequency, (f2 / f2_EB)^2
    f1_hz: float  #: the model's first frequency, main body fixed [Hz]
    f2_hz: float  #: the model's second frequency [Hz]
    stiffness_scale: float = 1.0  #: the chain's factor on the half-root springs (f1 / f1f2 rules), 1 otherwise
    tip_deflection_m: float = math.nan  #: the static tip deflection under the unit tip force [m/N]

    @property
    def static_error(self) -> float:
        return self.static_ratio - 1.0


def _chain_row(beam, links: int, rule: str, exact: np.ndarray) -> CalibrationRow:
    from ..engines.mujoco.chain import _compile, calibrate, chain_frequencies, chain_matrices, chain_spec

    calibration = calibrate(beam, links, rule, False)
    model = _compile(chain_spec(beam, links, False, calibration))
    _, stiffness = chain_matrices(model)
    h = beam.length / links
    # a tip force P down: hinge j (at x_j = j h) feels the torque P (L - x_j) at the undeformed pose, and the tip
    # moves (L - x_j) per radian of it
    lever = beam.length - h * np.arange(links)
    delta = float(lever @ np.linalg.solve(stiffness, lever))  # [m] per newton
    freq = chain_frequencies(model)[:2]
    return CalibrationRow(CHAIN_ENGINE, rule, links, beam.length**3 / (3 * beam.bending_stiffness * delta),
                          float((freq[0] / exact[0]) ** 2), float((freq[1] / exact[1]) ** 2), float(freq[0]),
                          float(freq[1]), calibration.scale, delta)


def _flex_row(beam, segments: int, exact: np.ndarray, axial: str) -> CalibrationRow:
    from ..engines.mujoco.flex import flex_modes, static_tip_deflection

    delta = static_tip_deflection(beam, segments, axial)
    freq = flex_modes(beam, segments, axial)[0][:2]
    return CalibrationRow(FLEX_ENGINE, FLEX, segments, beam.length**3 / (3 * beam.bending_stiffness * delta),
                          float((freq[0] / exact[0]) ** 2), float((freq[1] / exact[1]) ** 2), float(freq[0]),
                          float(freq[1]), 1.0, delta)


def calibration_table(scenario: Scenario | None = None, links: Sequence[int] = LINKS,
                      rules: Sequence[str] = CHAIN_RULES, flex: bool = True,
                      flex_axial: str = "elastic") -> list[CalibrationRow]:
    """The table for the scenario's beam (default: the paper's baseline): every chain rule at every link count,
    then the flexcomp cable at the same segment counts. A few seconds (the chain's calibration is cached)."""
    if scenario is None:
        from ..scenario import load

        scenario = load("hao_chen_2015")
    beam = scenario.beam
    exact = analytic_frequencies(beam, 2)
    rows = [_chain_row(beam, n, rule, exact) for rule in rules for n in links]
    if flex:
        rows += [_flex_row(beam, n, exact, flex_axial) for n in links]
    return rows


def observed_order(rows: Sequence[CalibrationRow], engine: str, rule: str, quantity: str = "static_ratio") -> float:
    """Slope p of ``|ratio - 1| ~ N^-p`` over the rows of one model (least squares in log-log)."""
    picked = [(r.links, abs(getattr(r, quantity) - 1.0)) for r in rows if r.engine == engine and r.rule == rule]
    picked = [(n, e) for n, e in picked if e > 0]
    if len(picked) < 2:
        return math.nan
    n, err = np.array(picked, dtype=float).T
    return float(-np.polyfit(np.log(n), np.log(err), 1)[0])


def _pick(rows, engine, rule, links) -> CalibrationRow | None:
    for row in rows:
        if row.engine == engine and row.rule == rule and row.links == links:
            return row
    return None


def _pct(ratio: float) -> str:
    return f"{100 * (ratio - 1):+.2g} %"


def calibration_answer(rows: Sequence[CalibrationRow], links: int = 10) -> str:
    """One paragraph, from the computed table: what to set in MuJoCo for a beam of E, I, L (at ``links`` links)."""
    naive, half = _pick(rows, "mujoco", "naive", links), _pick(rows, "mujoco", "half-root", links)
    f1, f12 = _pick(rows, "mujoco", "f1-matched", links), _pick(rows, "mujoco", "f1f2-matched", links)
    flex = _pick(rows, "mujoco-flex", FLEX, links)
    parts = [f"For a beam of modulus E, second moment I and length L modelled by N = {links} rigid links of length "
             "h = L/N joined by hinges (hinge j at x = j h, the clamp at x = 0), set each hinge's stiffness to "
             "EI/h and the clamp hinge's to 2 EI/h (half a link on one side of the clamp: the 'half-root' rule)."]
    if half is not None:
        parts.append(f"That chain's static bending stiffness is EI {_pct(half.static_ratio)} off (it falls like "
                     f"N^-{observed_order(rows, 'mujoco', 'half-root'):.2f}, exactly 1/(1 + 1/(2N^2))), its first "
                     f"frequency gives EI {_pct(half.f1_ratio)} and its second {_pct(half.f2_ratio)}.")
    if naive is not None:
        parts.append(f"EI/h at the clamp as well (the 'naive' rule) is first order only "
                     f"(N^-{observed_order(rows, 'mujoco', 'naive'):.2f}): {_pct(naive.static_ratio)} statically "
                     f"at N = {links}.")
    if f1 is not None:
        parts.append(f"To make the first frequency exact, multiply every hinge spring by "
                     f"s = (f1_EB / f1_chain)^2 = {f1.stiffness_scale:.5f} at N = {links} (the 'f1-matched' rule: "
                     f"f1 exact, {_pct(f1.f2_ratio)} on EI from f2, {_pct(f1.static_ratio)} statically: the scale "
                     "trades static stiffness for frequency)")
        if f12 is not None:
            parts[-1] += (f"; a rank-one tendon along M phi_2 then fixes f2 as well ('f1f2-matched', static "
                          f"{_pct(f12.static_ratio)}).")
        else:
            parts[-1] += "."
    if flex is not None:
        parts.append(f"MuJoCo's own 1-D flexcomp cable needs no spring constant: give <elasticity young=\"E\"> and "
                     f"the cable radius r (circular section, I = pi r^4 / 4) and pin, besides the clamp vertex, a "
                     f"ghost vertex a hair (1e-6 h) behind it, so that the clamp vertex bends with MuJoCo's "
                     f"EI / (g + h) ~ 2 EI/h (pinning the clamp vertex alone leaves a pinned end, pinning the next "
                     f"vertex too clamps the beam at x = h, first order); with N = "
                     f"{links} segments its static EI is {_pct(flex.static_ratio)} off (the half-root chain's, "
                     f"N^-{observed_order(rows, 'mujoco-flex', FLEX):.2f}), and its frequencies give EI "
                     f"{_pct(flex.f1_ratio)} (f1) and {_pct(flex.f2_ratio)} (f2), lower than the chain's because "
                     "its mass is lumped on the vertices (half a segment at the tip on top of m2) where the chain "
                     "spreads each link's mass along it; only more segments reduce that, no constant is tuned.")
    if f1 is not None:
        parts.append(f"In short: k = s EI/h at every hinge and 2 s EI/h at the clamp, s = {f1.stiffness_scale:.5f} "
                     f"at N = {links} (s - 1 falls like N^-2), gives a static EI within "
                     f"{abs(100 * f1.static_error):.2g} % and an exact f1.")
    return " ".join(parts)
