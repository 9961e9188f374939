"""Numerics shared by the references and the engines, each written once: the beam's Rayleigh damping, the exact
step of a damped modal oscillator under a load linear over the step, the cubic Hermite beam shape functions (and
the Gauss rule their products are integrated with), and the half-sine pulse.

A leaf module: it imports nothing of crossval at import time (``rayleigh_beta`` reads the beam's first frequency
from :mod:`crossval.reference.modes` when called), and scipy only for a damped step, so the scenario and the shock
module can use the pulse without loading the solvers.
"""

from __future__ import annotations

import math

import numpy as np

def rayleigh_beta(beam) -> float:
    """``beta = 2 zeta / omega_1`` of the beam's stiffness-proportional damping ``C = beta K`` (docs/physics.md).

    ``zeta`` is the beam's ``damping_ratio``, held by its first mode: mode ``i`` of ``M q'' + beta K q' + K q`` then
    has the damping ratio ``zeta_i = beta omega_i / 2 = zeta omega_i / omega_1`` (higher modes more damped), with
    ``omega_1`` the clamped beam's first circular frequency with its tip mass (the exact frequency equation,
    :func:`crossval.reference.modes.analytic_frequencies`). 0 for an undamped beam.
    """
    zeta = float(getattr(beam, "damping_ratio", 0.0))
    if zeta == 0.0:
        return 0.0
    from .modes import analytic_frequencies

    return float(2.0 * zeta / (2.0 * math.pi * analytic_frequencies(beam, 1)[0]))
