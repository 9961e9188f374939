"""Scenarios for the twin-path conformance tests: products that are not in models/, built in code.

``foam_tube_product()`` is the product of issue 21 (a 2 kg body on a 32-point unilateral foam curve that it lifts
off from inside the window, a 60 mm aluminium tube 6 x 1 mm with a 15 g tip mass, dropped from 0.8 m).  Its
cushion's ``e`` is 0, as a user with a measured curve writes it (``k0`` and ``e`` are unused with a curve, but
required): that was the trigger of the issue (MuJoCo's compiler took the zero-gain actuator with ``e = 0`` for a
position servo and rewrote the unilateral flag, ``crossval/engines/mujoco/common.py``); ``e = 3e8`` hid it.
``scenarios()`` is a hypothesis strategy over the features a twin path may treat differently: bilateral or
unilateral contact, the cubic law (``e = 0`` included) or a curve (with and without linear extrapolation, a
flattened middle, its unused ``e`` 0 or not), cushion and beam damping, gravity during the impact, lift-off and
re-contact inside the window, one-way coupling and the prescribed half-sine.  ``main_body_events()`` says when the
main body lifts off and lands again (the main body alone on the cushion law), so a caller can cut the window short
and keep those events in it.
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
          name="foam_tube_product", gravity=9.81, gravity_during_impact=False):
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
            "beam": beam, "drop": {"height": height, "gravity": gravity, "duration": duration,
                                   "gravity_during_impact": gravity_during_impact}}
    if pulse is not None:
        data["excitation"] = {"kind": "half-sine", "peak": pulse[0], "duration": pulse[1]}
    return scenario_mod.from_dict(data, name=name)


def foam_tube_product(**changes):
    """The issue's product: lifts off its foam curve at ~13 ms and flies for the rest of the 50 ms window; the
    cushion's unused ``e`` is 0 (module docstring) unless ``changes`` say otherwise."""
    return build(**{"curve": foam_curve(), "e": 0.0, **changes})


def main_body_events(scenario, horizon: float | None = None) -> dict:
    """When the main body, alone on the cushion law (``Cushion.force``, curves continued linearly; the beam's mass
    carried rigidly unless one-way), leaves the cushion and meets it again: ``{"peak", "lift_off", "re_contact"}``
    [s] (None when it does not happen before ``horizon``, default the scenario's window).  A bilateral cushion's
    "lift-off" is y1 crossing zero upward (its law then pulls).  A prescribed pulse has none."""
    import dataclasses

    from scipy.integrate import solve_ivp

    horizon = scenario.drop.duration if horizon is None else horizon
    events = {"peak": None, "lift_off": None, "re_contact": None}
    if scenario.excitation.prescribed:
        return events
    cushion = scenario.cushion
    if not cushion.is_cubic:
        cushion = dataclasses.replace(cushion, extrapolate="linear")
    beam = scenario.beam
    mass = scenario.main_body.mass + (0.0 if scenario.one_way else beam.beam_mass + beam.tip_mass)
    g = scenario.drop.gravity if scenario.drop.gravity_during_impact else 0.0

    def rhs(t, state):
        return [state[1], g - cushion.force(float(state[0]), float(state[1])) / mass]

    def stop(t, state):
        return state[1]
    stop.direction = -1.0  # the velocity turns upward: the peak compression

    def up(t, state):
        return state[0]
    up.direction = -1.0

    def down(t, state):
        return state[0]
    down.direction = 1.0

    solution = solve_ivp(rhs, (0.0, horizon), [0.0, scenario.drop.impact_velocity], events=[stop, up, down],
                         max_step=horizon / 200, rtol=1e-8, atol=1e-12)
    peaks, ups, downs = solution.t_events
    events["peak"] = float(peaks[0]) if peaks.size else None
    ups = ups[ups > 0]
    if ups.size:
        events["lift_off"] = float(ups[0])
        later = downs[downs > ups[0]]
        events["re_contact"] = float(later[0]) if later.size else None
    return events


def _covers(curve, main_mass, v0, gravity_during_impact, beam_allowance=0.1) -> bool:
    """The curve stores twice the drop's energy by its end: the main body (plus ``beam_allowance`` kg for the beam
    and tip mass it carries) arriving at ``v0``, and the weight's work over the curve with gravity on."""
    table = np.asarray(curve)
    stored = float(np.sum(0.5 * (table[1:, 1] + table[:-1, 1]) * np.diff(table[:, 0])))
    mass = main_mass + beam_allowance
    needed = 0.5 * mass * v0**2 + (mass * 9.81 * table[-1, 0] if gravity_during_impact else 0.0)
    return stored >= 2.0 * needed


@st.composite
def scenarios(draw):
    """A valid scenario exercising one combination of the features twin paths may treat differently.

    The simplest draws (hypothesis starts there) are issue 21's trigger: a light body dropping on a unilateral
    cushion with e = 0, lifting off inside the window; the pulse comes last."""
    main_mass = draw(st.floats(0.5, 12.0))
    contact = draw(st.sampled_from(["unilateral", "bilateral"]))
    k = draw(st.floats(5e3, 8e4))
    e = draw(st.sampled_from([0.0, 1e7, 7.2e7, 3e8]))
    height = draw(st.floats(0.2, 1.0))
    v0 = math.sqrt(2 * 9.81 * height)
    # gravity after contact (a prescribed pulse refuses it): the cushion then also carries the weight
    pulse = None
    if draw(st.integers(0, 5)) == 5:
        pulse = (draw(st.floats(100.0, 1000.0)), draw(st.floats(1e-3, 6e-3)))
    gravity_during_impact = pulse is None and draw(st.booleans())
    # a curve that ends before the peak compression needs extrapolation: let the strategy choose both
    use_curve = draw(st.booleans())
    curve, extrapolate, cushion_e = None, "none", e
    if use_curve:
        extrapolate = draw(st.sampled_from(["none", "linear"]))
        points, plateau = draw(st.integers(8, 40)), draw(st.sampled_from([0.0, 0.3]))
        reach = v0 * math.sqrt(main_mass / k)  # the linear spring's peak compression
        if extrapolate == "none":
            # the table covers the drop: twice the impact energy (and the weight's work) stored by its end
            end = reach
            while not _covers(foam_curve(points, end, k, e, plateau), main_mass, v0, gravity_during_impact):
                end *= 1.25
        else:
            end = reach * draw(st.floats(0.4, 1.2))
        curve = foam_curve(points, end, k, e, plateau)
        # the cushion's own k0 / e are unused with a curve; users leave e at 0 (the trigger of issue 21) or not
        cushion_e = draw(st.sampled_from([0.0, e]))
    critical = 2.0 * math.sqrt(k * main_mass)
    damping = draw(st.sampled_from([0.0, 0.1, 0.3])) * critical
    radius = draw(st.floats(0.002, 0.004))
    tube = draw(st.booleans())
    section = ("tube", radius, 0.6 * radius) if tube else ("circle", radius)
    steel = draw(st.booleans())
    return build(main_mass=main_mass, contact=contact, curve=curve, k0=k, e=cushion_e, extrapolate=extrapolate,
                 damping=damping, length=draw(st.floats(0.05, 0.12)), section=section,
                 density=7850.0 if steel else 2700.0, youngs_modulus=2e11 if steel else 7e10,
                 tip_mass=draw(st.floats(0.0, 0.03)), damping_ratio=draw(st.sampled_from([0.0, 0.0, 0.02])),
                 height=height, coupling=draw(st.sampled_from(["two-way", "two-way", "one-way"])), pulse=pulse,
                 name="generated", gravity_during_impact=gravity_during_impact)
