"""Products that are not in models/: every engine at its defaults holds its claimed accuracy against the reference
of its kinematics (lift-off from a measured curve, re-contact under gravity, cushion and beam damping, a bilateral
linear cushion, one-way coupling, a heavy one-way body, a light tip mass). A claim broken here is a default tuned to
the shipped cases, not to the physics. Slow (every engine on each product): ``python -m pytest -m slow
tests/test_held_out.py`` (170 s on two shared cores); `.ci/run` runs it.

The last two are the steel rod's physics pushed further: a 20 kg body on the linear cushion, one-way (exudyn-gebeam
was 7.6 % off on tip_rel_acc while Exudyn's relative Newton criterion stopped on the 1e4-times heavier main body;
ifdm 3.6 %), and a light aluminium tube whose 2 g tip mass leaves 2 % of the tip acceleration peak in mode 2
(exudyn-gebeam 3.1 %, ifdm 6.4 % at its rate rule's step: the contact's jerk excites the vibration at t = 0)."""

import pytest

from crossval import engines, pipeline

import twin_scenarios as products

HELD_OUT = {
    "foam lift-off": products.foam_tube_product(),
    "foam, damped, re-contact under gravity": products.foam_tube_product(
        damping=20.0, damping_ratio=0.02, duration=0.12).with_overrides({"drop.gravity_during_impact": True}),
    "linear bilateral cushion, steel rod, one-way": products.build(
        main_mass=6.0, contact="bilateral", k0=2.5e4, e=0.0, section=("circle", 0.0025), length=0.09,
        density=7850.0, youngs_modulus=2e11, tip_mass=0.01, height=0.5, coupling="one-way", name="steel_one_way"),
    "stiff cubic cushion, heavy body, steep curve": products.build(
        main_mass=8.0, curve=products.foam_curve(24, 0.02, 1.5e5, 2e9, plateau=0.3), extrapolate="linear",
        section=("circle", 0.003), length=0.1, density=7850.0, youngs_modulus=2e11, tip_mass=0.03, height=0.9,
        name="steep_curve"),
    "linear cushion, steel rod, one-way, 20 kg body": products.build(
        main_mass=20.0, contact="bilateral", k0=2.5e4, e=0.0, section=("circle", 0.0025), length=0.09,
        density=7850.0, youngs_modulus=2e11, tip_mass=0.01, height=0.5, coupling="one-way", name="steel_one_way_heavy"),
    "aluminium tube, 2 g tip mass, one-way": products.build(
        main_mass=3.0, contact="bilateral", k0=3e4, e=1e7, length=0.08, tip_mass=0.002, height=0.4,
        coupling="one-way", name="alu_light_tip"),
}


#: refusals with their cause named, not failures: (product, engine) -> a phrase the one-line reason must hold.
#: mujoco-flex: MuJoCo integrates flex damping explicitly, and stiffness-proportional damping of this thin tube's
#: top bending mode sets a step 91 times below the undamped one (2.5e7 steps, past the step limit; issue 29).
#: Run past the limit (set_limits(3e7)) it holds its claims here: 0.164 / 0.238 / 0.032 % on tip_rel_disp /
#: tip_rel_acc / root_stress against 0.3 / 1 / 0.5 %, in 537 s (measured 2026-12-22, 2 shared cores).
REFUSALS = {("foam, damped, re-contact under gravity", "mujoco-flex"): "integrates the flex damping explicitly"}

#: claims broken here, measured (2026-12-25, the commit that registered dart): a known defect of a default, kept
#: visible and checked to stay broken until it is fixed (then drop the entry). dart's native joint springs are
#: backward Euler, whose numerical damping of the chain's top modes grows with omega h: at its default step
#: (0.075 of 2 / omega_max) the steel rod's tip acceleration peak is 1.03 % (6 kg body) and 1.87 % (20 kg) off
#: fem-nl, the aluminium tube's with its 2 g tip mass (2 % of the peak in mode 2) 1.74 %, past its 1 % claim
#: (0.54 % worst on the shipped scenarios); a step that follows the damping of the modes that carry the tip
#: acceleration is issue 27's to do.
KNOWN_BROKEN = {("linear bilateral cushion, steel rod, one-way", "dart"): {"tip_rel_acc"},
                ("linear cushion, steel rod, one-way, 20 kg body", "dart"): {"tip_rel_acc"},
                ("aluminium tube, 2 g tip mass, one-way", "dart"): {"tip_rel_acc"}}


@pytest.mark.slow
@pytest.mark.parametrize("label", list(HELD_OUT))
def test_every_default_holds_its_claim_on_a_held_out_product(label):
    scn = HELD_OUT[label]
    names = [n for n, (ok, _) in engines.available().items() if ok]
    runs = pipeline.run_scenario(scn, names, uncertainty=False)
    failed = {e: o.error for e, o in runs.outcomes.items() if not o.ok and not o.unsupported}
    for (product, engine), phrase in REFUSALS.items():
        if product == label and engine in names:
            assert phrase in failed.pop(engine, ""), f"{engine} should refuse {label} naming the cause ({phrase})"
    assert not failed, failed
    # the engines' claims (their TOLERANCES), not the verdict at the user's requirement
    broken = {e: {c: f"{100 * ch.peak_error:.3f} % > {100 * ch.claim.rel:.2f} %"
                  for c, ch in comparison.channels.items() if c in comparison.broken_claims}
              for e, comparison in runs.comparisons.items() if not comparison.claims_held}
    for (product, engine), channels in KNOWN_BROKEN.items():
        if product == label and engine in names:
            known = broken.pop(engine, {})
            assert set(known) == channels, f"{engine} on {label}: known broken {sorted(channels)}, now {known}"
    assert not broken, f"{label}: claims broken: {broken}"
