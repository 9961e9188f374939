"""Scenarios for the twin-path conformance tests: products that are not in models/, built in code.

``foam_tube_product()`` is the product of issue 21 (a 2 kg body on a 32-point unilateral foam curve that it lifts
off from inside the window, a 60 mm aluminium tube 6 x 1 mm with a 15 g tip mass, dropped from 0.8 m).
``scenarios()`` is a hypothesis strategy over the features a twin path may treat differently: bilateral or
unilateral contact, the cubic law or a curve (with and without linear extrapolation), cushion and beam damping,
lift-off and re-contact inside the window, one-way coupling and the prescribed half-sine.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import strategies as st

from crossval import scenario as scenario_mod


def foam_curve(points: int = 32, end: float = 0.03, k: float = 4.0e4, e: float = 3.0e8,
               plateau: float = 0.0) -> tuple:
    """A foam's monotone force-compression table ``F = k x + e x^3`` (with an optional flattening ``plateau``
    in (0, 1): the force's growth slowed to that fraction in the middle third), ``points`` rows from (0, 0)."""
    x = np.linspace(0.0, end, points)
    force = k * x + e * x**3
    if plateau:
        slope = np.gradient(force, x)
        middle = (x > end / 3) & (x < 2 * end / 3)
        slope[middle] *= plateau
        force = np.concatenate([[0.0], np.cumsum(0.5 * (slope[1:] + slope[:-1]) * np.diff(x))])
    return tuple((float(a), float(b)) for a, b in zip(x, force))


def build(main_mass=2.0, contact="unilateral", curve=None, k0=4.0e4, e=3.0e8, extrapolate="none", damping=0.0,
          length=0.06, section=("tube", 0.003, 0.002), density=2700.0, youngs_modulus=70e9, tip_mass=0.015,
          damping_ratio=0.0, height=0.8, duration=0.05, coupling="two-way", pulse=None,
          name="foam_tube_product"):
    """A scenario from keyword values (SI units); ``section`` is ("circle", r) or ("tube", r_out, r_in)."""
    beam = {"length": length, "density": density, "youngs_modulus": youngs_modulus, "tip_mass": tip_mass,
            "allowable_stress": 150e6, "elastic_limit": 180e6, "damping_ratio": damping_ratio}
    if section[0] == "tube":
        beam.update(section="tube", outer_radius=section[1], inner_radius=section[2])
    else:
        beam.update(section="circle", radius=section[1])
    cushion = {"k0": k0, "e": e, "contact": contact, "damping": damping, "extrapolate": extrapolate}
    if curve is not None:
        cushion["curve_table"] = curve
    data = {"name": name, "coupling": coupling, "main_body": {"mass": main_mass}, "cushion": cushion,
            "beam": beam, "drop": {"height": height, "gravity": 9.81, "duration": duration}}
    if pulse is not None:
        data["excitation"] = {"kind": "half-sine", "peak": pulse[0], "duration": pulse[1]}
    return scenario_mod.from_dict(data, name=name)


def foam_tube_product(**changes):
    """The issue's product: lifts off its foam curve at ~12 ms and flies for the rest of the 50 ms window."""
    return build(curve=foam_curve(), **changes)


@st.composite
def scenarios(draw):
    """A valid scenario exercising one combination of the features twin paths may treat differently."""
    main_mass = draw(st.floats(0.5, 12.0))
    contact = draw(st.sampled_from(["bilateral", "unilateral"]))
    k = draw(st.floats(5e3, 8e4))
    e = draw(st.sampled_from([0.0, 1e7, 7.2e7, 3e8]))
    height = draw(st.floats(0.2, 1.0))
    v0 = math.sqrt(2 * 9.81 * height)
    # a curve that ends before the peak compression needs extrapolation: let the strategy choose both
    use_curve = draw(st.booleans())
    curve, extrapolate = None, "none"
    if use_curve:
        extrapolate = draw(st.sampled_from(["none", "linear"]))
        # the linear spring's peak compression bounds the cubic one's: the table covers it unless extrapolated
        reach = v0 * math.sqrt(main_mass / k)
        end = reach * (1.2 if extrapolate == "none" else draw(st.floats(0.4, 1.2)))
        curve = foam_curve(draw(st.integers(8, 40)), end, k, e, draw(st.sampled_from([0.0, 0.3])))
    critical = 2.0 * math.sqrt(k * main_mass)
    damping = draw(st.sampled_from([0.0, 0.1, 0.3])) * critical
    radius = draw(st.floats(0.002, 0.004))
    tube = draw(st.booleans())
    section = ("tube", radius, 0.6 * radius) if tube else ("circle", radius)
    steel = draw(st.booleans())
    pulse = None
    if draw(st.integers(0, 5)) == 0:
        pulse = (draw(st.floats(100.0, 1000.0)), draw(st.floats(1e-3, 6e-3)))
    return build(main_mass=main_mass, contact=contact, curve=curve, k0=k, e=e, extrapolate=extrapolate,
                 damping=damping, length=draw(st.floats(0.05, 0.12)), section=section,
                 density=7850.0 if steel else 2700.0, youngs_modulus=2e11 if steel else 7e10,
                 tip_mass=draw(st.floats(0.0, 0.03)), damping_ratio=draw(st.sampled_from([0.0, 0.0, 0.02])),
                 height=height, coupling=draw(st.sampled_from(["two-way", "two-way", "one-way"])), pulse=pulse,
                 name="generated")
