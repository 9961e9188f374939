"""The ``[uncertain]`` table of a scenario: its uncertain inputs, their distributions and their dependence.

One entry per dotted scenario key, its distribution named and parametrised as in ``scipy.stats`` (any continuous
distribution; shape parameters by name, ``loc`` and ``scale`` optional)::

    [uncertain]
    "drop.height" = { dist = "norm", loc = 1.2, scale = 0.1 }
    "cushion.e" = { dist = "lognorm", s = 0.2, scale = 7.2e7 }
    "main_body.mass" = { dist = "truncnorm", a = -2, b = 2, loc = 10, scale = 0.5 }

    [uncertain.correlation]         # optional: the inputs' normal scores are correlated (Gaussian copula)
    pairs = [["drop.height", "cushion.e", 0.3]]
    # or: keys = ["drop.height", "cushion.e"]  and  matrix = [[1, 0.3], [0.3, 1]]

Dependence is a Gaussian copula: ``x_j = F_j^-1(Phi(z_j))`` with ``z ~ N(0, R)`` (the correlation is that of the
normal scores ``z``, equal to the inputs' own for normal inputs). Sampling draws independent standard normals
``u`` (numpy Generator, one seed: the same seed gives the same samples, and the first N of a longer run are the
N of a shorter one) and sets ``z = L u`` with ``R = L L^T``; ``u`` is also the space of the design-point search.

Physical domains.  A key's domain is that of the scenario validator (``drop.height > 0``, ``cushion.e >= 0``,
``beam.damping_ratio < 1``...).  A distribution is *truncated* to the domain (sampled from the conditional law
given the domain, through its CDF, so no sample ever leaves it and none is clipped onto a bound); a distribution
with more than :data:`OUTSIDE_MASS_LIMIT` of its probability outside is refused (a normal height of mean 0.2 m and
sd 0.1 m: choose lognorm, weibull_min or truncnorm instead).  The cut-off mass is reported per input.
Constraints between keys (a tube's inner radius below its outer one) are checked on each input's extreme samples.

What is done with them (sampling drops, estimating a probability of failure) is ``crossval.studies.reliability``'s.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, fields
from typing import Any, Mapping

import numpy as np
from scipy import linalg, stats

from . import scenario as scenario_mod
from .errors import ScenarioError
from .scenario import Beam, Cushion, Drop, Excitation, MainBody

#: a distribution with more than this probability outside its key's physical domain is refused (below it the
#: distribution is truncated to the domain, and the cut-off mass reported)
OUTSIDE_MASS_LIMIT = 1e-6
#: a distribution whose interquartile range is below this fraction of its median is refused: its samples are one
#: number to the engines' precision (no correlation, no probability of a spread)
MIN_RELATIVE_SPREAD = 1e-9
#: normal scores are clipped to +-this (Phi(-37.5) ~ 5e-308, the last double above 0): beyond it a tail
#: probability underflows and F^-1 would return the support's end (inf)
NORMAL_SCORE_LIMIT = 37.5
#: the scenario's numeric sections (only numbers can be uncertain)
_NUMERIC_SECTIONS = {"main_body": MainBody, "cushion": Cushion, "beam": Beam, "drop": Drop, "excitation": Excitation}


def numeric_keys() -> list[str]:
    """The dotted scenario keys that hold a number (the ones that can be uncertain)."""
    known = set(scenario_mod.known_keys())
    return [f"{section}.{f.name}" for section, cls in _NUMERIC_SECTIONS.items() for f in fields(cls)
            if f.type in ("float", float) and f"{section}.{f.name}" in known]


def key_domain(key: str) -> tuple[float, bool, float, bool]:
    """(lower, lower included, upper, upper included) of a numeric key, as the scenario validator has it."""
    lower, lower_in, upper, upper_in = -math.inf, False, math.inf, False
    if key in getattr(scenario_mod, "_POSITIVE", ()):
        lower = 0.0
    elif key in getattr(scenario_mod, "_NON_NEGATIVE", ()):
        lower, lower_in = 0.0, True
    if key == "beam.damping_ratio":
        upper = 1.0
    return lower, lower_in, upper, upper_in


def _domain_text(key: str) -> str:
    lower, lower_in, upper, _ = key_domain(key)
    parts = []
    if math.isfinite(lower):
        parts.append(f"{'>=' if lower_in else '>'} {lower:g}")
    if math.isfinite(upper):
        parts.append(f"< {upper:g}")
    return " and ".join(parts) or "any number"


def _continuous_distributions() -> list[str]:
    return sorted(n for n in dir(stats) if isinstance(getattr(stats, n, None), stats.rv_continuous))


@dataclass(frozen=True)
class UncertainInput:
    """One uncertain scenario key: a scipy.stats distribution truncated to the key's physical domain."""

    key: str
    dist: str
    params: tuple[tuple[str, float], ...]  #: (name, value) as given (shapes, loc, scale)
    lower: float  #: the key's domain
    upper: float
    lower_mass: float  #: probability of the distribution below the domain (cut off)
    upper_mass: float  #: above it

    @property
    def frozen(self):
        return getattr(stats, self.dist)(**dict(self.params))

    @property
    def truncated_mass(self) -> float:
        return self.lower_mass + self.upper_mass

    def text(self) -> str:
        return f"{self.dist}({', '.join(f'{k}={v:g}' for k, v in self.params)})"

    def from_normal(self, z: np.ndarray) -> np.ndarray:
        """Values with normal scores ``z``: ``F^-1`` of the truncated law, through the nearer tail (precise far
        out in both tails, where importance sampling goes)."""
        frozen = self.frozen
        mass = 1.0 - self.lower_mass - self.upper_mass
        z = np.clip(np.asarray(z, float), -NORMAL_SCORE_LIMIT, NORMAL_SCORE_LIMIT)
        low = z <= 0
        x = np.empty_like(z)
        x[low] = frozen.ppf(self.lower_mass + stats.norm.cdf(z[low]) * mass)
        x[~low] = frozen.isf(self.upper_mass + stats.norm.sf(z[~low]) * mass)
        lower, lower_in, upper, _ = key_domain(self.key)
        if math.isfinite(lower):  # round-off at an excluded bound: the nearest value inside
            x = np.maximum(x, lower if lower_in else np.nextafter(lower, np.inf))
        if math.isfinite(upper):
            x = np.minimum(x, np.nextafter(upper, -np.inf))
        return x

    def to_normal(self, x: np.ndarray) -> np.ndarray:
        """Normal scores of values ``x`` (inverse of :meth:`from_normal`)."""
        frozen = self.frozen
        mass = 1.0 - self.lower_mass - self.upper_mass
        x = np.asarray(x, float)
        p = (frozen.cdf(x) - self.lower_mass) / mass
        q = (frozen.sf(x) - self.upper_mass) / mass
        with np.errstate(divide="ignore", invalid="ignore"):
            z = np.where(p <= 0.5, stats.norm.ppf(np.clip(p, 0, 1)), -stats.norm.ppf(np.clip(q, 0, 1)))
        # a value beyond the last representable tail (p or q underflowed to 0): the score's end, not +-inf
        return np.clip(z, -NORMAL_SCORE_LIMIT, NORMAL_SCORE_LIMIT)


@dataclass(frozen=True)
class UncertainSpec:
    """The uncertain inputs and the correlation of their normal scores (Gaussian copula)."""

    inputs: tuple[UncertainInput, ...]
    correlation: tuple[tuple[float, ...], ...]  #: R (d x d), identity if none given

    @property
    def keys(self) -> list[str]:
        return [i.key for i in self.inputs]

    @property
    def dimension(self) -> int:
        return len(self.inputs)

    @property
    def cholesky(self) -> np.ndarray:
        return np.linalg.cholesky(np.array(self.correlation, float))

    def standard_normal(self, count: int, seed, stream: int = 0) -> np.ndarray:
        """Independent standard normals (count x d) of ``seed``'s ``stream`` (0: Monte Carlo, 1: importance)."""
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), int(stream)]))
        return rng.standard_normal((count, self.dimension))

    def transform(self, u: np.ndarray) -> np.ndarray:
        """Inputs (n x d) of independent standard normals ``u`` (n x d): ``x_j = F_j^-1(Phi((L u)_j))``."""
        z = np.atleast_2d(u) @ self.cholesky.T
        return np.column_stack([inp.from_normal(z[:, j]) for j, inp in enumerate(self.inputs)])

    def inverse(self, x: np.ndarray) -> np.ndarray:
        """Independent standard normals of inputs ``x`` (n x d)."""
        x = np.atleast_2d(x)
        z = np.column_stack([inp.to_normal(x[:, j]) for j, inp in enumerate(self.inputs)])
        return linalg.solve_triangular(self.cholesky, z.T, lower=True).T

    def sample(self, count: int, seed=0) -> np.ndarray:
        """``count`` samples of the inputs (count x d), deterministic for ``seed``."""
        return self.transform(self.standard_normal(count, seed))

    def to_dict(self) -> dict:
        out: dict = {i.key: {"dist": i.dist, **dict(i.params)} for i in self.inputs}
        if not np.allclose(self.correlation, np.eye(self.dimension)):
            out["correlation"] = {"keys": self.keys, "matrix": [list(r) for r in self.correlation]}
        return out


def _flatten(table: Mapping, prefix: str = "") -> list[tuple[str, Any]]:
    """``{"drop": {"height": {...}}}`` (an unquoted dotted TOML key) and ``{"drop.height": {...}}`` alike."""
    out = []
    for key, value in table.items():
        dotted = f"{prefix}{key}"
        if not prefix and key == "correlation":
            continue
        if isinstance(value, Mapping) and "dist" not in value and value and all(isinstance(v, Mapping) for v in
                                                                                value.values()):
            out += _flatten(value, dotted + ".")
        else:
            out.append((dotted, value))
    return out


def _number(where: str, name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(f"{where}: parameter {name} must be a finite number, got {value!r}")
    return float(value)


def _parse_input(key: str, entry) -> UncertainInput:
    where = f"uncertain.{key}"
    if key not in scenario_mod.known_keys():
        close = difflib.get_close_matches(key, scenario_mod.known_keys(), n=1, cutoff=0.5)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise ScenarioError(f"{where}: '{key}' is not a scenario key{hint}")
    if key not in numeric_keys():
        raise ScenarioError(f"{where}: '{key}' is not a number in the scenario; only numeric keys can be uncertain")
    if not isinstance(entry, Mapping) or "dist" not in entry:
        raise ScenarioError(f"{where}: expected a table like {{ dist = \"norm\", loc = 1.2, scale = 0.1 }}, "
                            f"got {entry!r}")
    name = entry["dist"]
    known = _continuous_distributions()
    if not isinstance(name, str) or name not in known:
        close = difflib.get_close_matches(str(name), known, n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise ScenarioError(f"{where}: unknown distribution {name!r}{hint}; any continuous scipy.stats "
                            "distribution (norm, lognorm, uniform, weibull_min, truncnorm, ...)")
    dist = getattr(stats, name)
    shapes = [s.strip() for s in dist.shapes.split(",")] if dist.shapes else []
    allowed = shapes + ["loc", "scale"]
    params = {k: v for k, v in entry.items() if k != "dist"}
    for k in params:
        if k not in allowed:
            raise ScenarioError(f"{where}: unknown parameter {k!r} for {name} (it takes {', '.join(allowed)})")
    missing = [s for s in shapes if s not in params]
    if missing:
        raise ScenarioError(f"{where}: {name} needs parameter{'s' if len(missing) > 1 else ''} "
                            f"{', '.join(missing)} (it takes {', '.join(allowed)})")
    values = {k: _number(where, k, v) for k, v in params.items()}
    if values.get("scale", 1.0) <= 0:
        raise ScenarioError(f"{where}: parameter scale must be > 0, got {values['scale']:g}")
    ordered = tuple((k, values[k]) for k in allowed if k in values)
    try:
        valid = bool(np.all(dist._argcheck(*[values[s] for s in shapes]))) if shapes else True
        frozen = dist(**values)
        quartiles = frozen.ppf([0.25, 0.5, 0.75])
    except Exception:  # scipy raising on parameters it cannot take
        valid, quartiles = False, [math.nan]
    if not valid or not np.all(np.isfinite(quartiles)):
        raise ScenarioError(f"{where}: bad parameters for {name}: "
                            f"{', '.join(f'{k}={v:g}' for k, v in ordered)}")
    spread = float(quartiles[2] - quartiles[0])
    if not spread > MIN_RELATIVE_SPREAD * abs(float(quartiles[1])):
        raise ScenarioError(f"{where}: {name}({', '.join(f'{k}={v:g}' for k, v in ordered)}) is one value "
                            f"({float(quartiles[1]):g}) to double precision (interquartile range {spread:.3g}, below "
                            f"{MIN_RELATIVE_SPREAD:g} of the median): widen it (scale), or fix the key with --set "
                            f"{key}=VALUE")
    lower, _, upper, _ = key_domain(key)
    lower_mass = float(frozen.cdf(lower)) if math.isfinite(lower) else 0.0
    upper_mass = float(frozen.sf(upper)) if math.isfinite(upper) else 0.0
    outside = lower_mass + upper_mass
    if outside > OUTSIDE_MASS_LIMIT:
        raise ScenarioError(f"{where}: {name}({', '.join(f'{k}={v:g}' for k, v in ordered)}) puts {outside:.3g} of "
                            f"its probability outside the key's domain ({_domain_text(key)}); at most "
                            f"{OUTSIDE_MASS_LIMIT:g} is cut off: choose a distribution on the domain (lognorm, "
                            "weibull_min, truncnorm, ...)")
    return UncertainInput(key, name, ordered, lower, upper, lower_mass, upper_mass)


def _parse_correlation(table, keys: list[str]) -> np.ndarray:
    d = len(keys)
    corr = np.eye(d)
    if table is None:
        return corr
    where = "uncertain.correlation"
    if not isinstance(table, Mapping):
        raise ScenarioError(f"{where}: expected a table with keys + matrix, or pairs = [[KEY, KEY, RHO], ...]")
    allowed = {"keys", "matrix", "pairs"}
    extra = [k for k in table if k not in allowed]
    nested = extra and all(isinstance(table[k], Mapping) for k in extra) and not (set(table) & allowed)
    if extra and not nested:
        raise ScenarioError(f"{where}: unknown entry {extra[0]!r} (expected keys + matrix, or pairs)")

    def index(key):
        if key not in keys:
            raise ScenarioError(f"{where}: {key!r} is not an uncertain key (uncertain: {', '.join(keys)})")
        return keys.index(key)

    def value(rho, label):
        if isinstance(rho, bool) or not isinstance(rho, (int, float)) or not math.isfinite(rho) or abs(rho) > 1:
            raise ScenarioError(f"{where}: {label}: a correlation must be a number in [-1, 1], got {rho!r}")
        return float(rho)

    if "matrix" in table:
        order = table.get("keys", keys)
        if not isinstance(order, list) or not all(isinstance(k, str) for k in order):
            raise ScenarioError(f"{where}: keys must be a list of uncertain keys")
        idx = [index(k) for k in order]
        if len(set(idx)) != len(idx):
            raise ScenarioError(f"{where}: keys lists a key twice")
        matrix = table["matrix"]
        if not isinstance(matrix, list) or len(matrix) != len(idx) or not all(
                isinstance(r, list) and len(r) == len(idx) for r in matrix):
            raise ScenarioError(f"{where}: matrix must be {len(idx)} x {len(idx)} (one row per key of {order})")
        given = np.array([[value(v, f"matrix[{i}][{j}]") for j, v in enumerate(r)] for i, r in enumerate(matrix)])
        if not np.allclose(given, given.T, rtol=0, atol=1e-12):
            raise ScenarioError(f"{where}: matrix is not symmetric")
        if not np.allclose(np.diag(given), 1.0, rtol=0, atol=1e-12):
            raise ScenarioError(f"{where}: matrix must have ones on its diagonal")
        for a, i in enumerate(idx):
            for b, j in enumerate(idx):
                corr[i, j] = given[a, b]
    else:
        pairs = table.get("pairs")
        if nested:
            pairs = [[k1, k2, rho] for k1, inner in table.items() for k2, rho in inner.items()]
        if not isinstance(pairs, list):
            raise ScenarioError(f"{where}: expected pairs = [[KEY, KEY, RHO], ...] or keys + matrix")
        seen: dict = {}
        for pair in pairs:
            if not (isinstance(pair, list) and len(pair) == 3 and all(isinstance(k, str) for k in pair[:2])):
                raise ScenarioError(f"{where}: a pair is [KEY, KEY, RHO], got {pair!r}")
            i, j = index(pair[0]), index(pair[1])
            rho = value(pair[2], f"{pair[0]}, {pair[1]}")
            if i == j:
                raise ScenarioError(f"{where}: pair {pair[0]}, {pair[1]} correlates a key with itself")
            if seen.get((min(i, j), max(i, j)), rho) != rho:
                raise ScenarioError(f"{where}: pair {pair[0]}, {pair[1]} is given twice with different values")
            seen[(min(i, j), max(i, j))] = rho
            corr[i, j] = corr[j, i] = rho
    try:
        np.linalg.cholesky(corr)
    except np.linalg.LinAlgError:
        smallest = float(np.linalg.eigvalsh(corr)[0])
        raise ScenarioError(f"{where}: the correlation matrix is not positive definite (smallest eigenvalue "
                            f"{smallest:.3g}); no joint distribution has these correlations") from None
    return corr


def parse_uncertain(table: Mapping) -> UncertainSpec:
    """The ``[uncertain]`` table (a dict, as read from TOML) -> :class:`UncertainSpec`; one-line ScenarioErrors
    naming the key for an unknown key or distribution, bad parameters, a distribution with significant mass outside
    its key's domain, a bad or non-positive-definite correlation."""
    if not isinstance(table, Mapping):
        raise ScenarioError("uncertain: expected a table of KEY = { dist = \"...\", ... }")
    entries = _flatten(table)
    if not entries:
        raise ScenarioError("uncertain: no uncertain key (e.g. \"drop.height\" = { dist = \"norm\", loc = 1.2, "
                            "scale = 0.1 })")
    inputs = [_parse_input(key, entry) for key, entry in entries]
    keys = [i.key for i in inputs]
    if len(set(keys)) != len(keys):
        raise ScenarioError(f"uncertain: a key is given twice ({', '.join(keys)})")
    corr = _parse_correlation(table.get("correlation"), keys)
    return UncertainSpec(tuple(inputs), tuple(tuple(float(v) for v in row) for row in corr))


__all__ = ["UncertainInput", "UncertainSpec", "parse_uncertain", "numeric_keys", "key_domain"]
