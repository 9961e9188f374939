"""Probability of failure: the [uncertain] table, sampling, the estimators against closed forms, resuming."""

import json

import numpy as np
import pytest
from scipy import stats

from crossval.errors import ScenarioError
from crossval.studies import reliability as rel
from crossval.uncertain import parse_uncertain
from crossval.studies.design import critical_value

#: a cheap fem setting for the statistics (the critical height is computed at the same one)
SETTINGS = {"n_elements": 8, "dt": 4e-5}


@pytest.fixture(scope="module")
def critical_height(baseline):
    found = critical_value(baseline, "fem", "drop.height", 0.6, 2.4, SETTINGS)
    assert found.ok
    return found.value


def _height(loc, scale):
    return parse_uncertain({"drop.height": {"dist": "norm", "loc": loc, "scale": scale}})


# ---------------------------------------------------------------------------------------------- the table

def test_parse_distributions_and_correlation_forms():
    table = {
        "drop.height": {"dist": "norm", "loc": 1.2, "scale": 0.1},
        "cushion.e": {"dist": "lognorm", "s": 0.2, "scale": 7.2e7},
        "cushion.k0": {"dist": "uniform", "loc": 9e3, "scale": 2e3},
        "main_body": {"mass": {"dist": "truncnorm", "a": -2, "b": 2, "loc": 10, "scale": 0.5}},  # unquoted key
        "beam.tip_mass": {"dist": "weibull_min", "c": 5.0, "scale": 0.02},
        "correlation": {"pairs": [["drop.height", "cushion.e", 0.3]]},
    }
    spec = parse_uncertain(table)
    assert spec.keys == ["drop.height", "cushion.e", "cushion.k0", "main_body.mass", "beam.tip_mass"]
    assert spec.correlation[0][1] == spec.correlation[1][0] == 0.3
    matrix = parse_uncertain({**table, "correlation": {"keys": ["cushion.e", "drop.height"],
                                                           "matrix": [[1, 0.3], [0.3, 1]]}})
    nested = parse_uncertain({**table, "correlation": {"drop.height": {"cushion.e": 0.3}}})
    assert matrix.correlation == spec.correlation == nested.correlation
    x = spec.sample(2000, seed=4)
    assert np.all(x[:, 3] >= 9.0) and np.all(x[:, 3] <= 11.0)  # truncnorm's +-2 sd
    assert np.all((x[:, 2] >= 9e3) & (x[:, 2] <= 11e3))
    assert np.allclose(spec.inverse(x), spec.inverse(spec.transform(spec.inverse(x))), atol=1e-8)


BAD_TABLES = [
    ({"drop.hieght": {"dist": "norm", "loc": 1, "scale": 0.1}}, "drop.hieght", "did you mean 'drop.height'"),
    ({"cushion.contact": {"dist": "norm", "loc": 1, "scale": 0.1}}, "cushion.contact", "only numeric keys"),
    ({"drop.height": {"dist": "nrom", "loc": 1, "scale": 0.1}}, "drop.height", "unknown distribution 'nrom'"),
    ({"drop.height": {"dist": "lognorm", "scale": 1}}, "drop.height", "needs parameter s"),
    ({"drop.height": {"dist": "norm", "mu": 1, "sigma": 0.1}}, "drop.height", "unknown parameter 'mu'"),
    ({"drop.height": {"dist": "norm", "loc": 1, "scale": -0.1}}, "drop.height", "scale must be > 0"),
    ({"drop.height": {"dist": "truncnorm", "a": 2, "b": 1, "loc": 1, "scale": 0.1}}, "drop.height", "bad parameters"),
    ({"drop.height": {"dist": "norm", "loc": "high", "scale": 0.1}}, "drop.height", "finite number"),
    ({"drop.height": {"dist": "norm", "loc": 0.2, "scale": 0.1}}, "drop.height", "outside the key's domain (> 0)"),
    ({"beam.damping_ratio": {"dist": "uniform", "loc": 0.5, "scale": 1}}, "beam.damping_ratio", "< 1"),
    ({"drop.height": "norm"}, "drop.height", "expected a table"),
    ({"drop.height": {"dist": "norm", "loc": 1, "scale": 0.1},
      "correlation": {"pairs": [["drop.height", "cushion.e", 0.5]]}}, "correlation", "'cushion.e' is not an uncertain"),
    ({"drop.height": {"dist": "norm", "loc": 1, "scale": 0.1}, "cushion.e": {"dist": "norm", "loc": 1e8, "scale": 1e6},
      "correlation": {"matrix": [[1, 0.5], [0.4, 1]]}}, "correlation", "not symmetric"),
    ({"drop.height": {"dist": "norm", "loc": 1, "scale": 0.1}, "cushion.e": {"dist": "norm", "loc": 1e8, "scale": 1e6},
      "cushion.k0": {"dist": "norm", "loc": 1e4, "scale": 1e2},
      "correlation": {"pairs": [["drop.height", "cushion.e", 0.9], ["drop.height", "cushion.k0", 0.9],
                                ["cushion.e", "cushion.k0", -0.9]]}}, "correlation", "not positive definite"),
    ({"drop.height": {"dist": "norm", "loc": 1, "scale": 0.1},
      "correlation": {"pairs": [["drop.height", "drop.height", 0.5]]}}, "correlation", "with itself"),
    ({}, "uncertain", "no uncertain key"),
]


@pytest.mark.parametrize("table, key, text", BAD_TABLES, ids=[t[2][:24] for t in BAD_TABLES])
def test_bad_tables_are_one_line_scenario_errors(table, key, text):
    with pytest.raises(ScenarioError) as info:
        parse_uncertain(table)
    message = str(info.value)
    assert "\n" not in message and key in message and text in message, message


def test_truncated_to_the_domain_and_reported():
    spec = parse_uncertain({"drop.height": {"dist": "norm", "loc": 0.5, "scale": 0.1}})  # 2.9e-7 below 0
    assert spec.inputs[0].truncated_mass == pytest.approx(stats.norm.cdf(-5), rel=1e-6)
    x = spec.transform(np.array([[-40.0], [-6.0], [0.0], [40.0]]))[:, 0]  # far tails of the normal scores
    assert np.all(x > 0) and x[2] == pytest.approx(0.5, rel=1e-6) and np.all(np.isfinite(x))


def test_sampling_is_deterministic_for_a_seed_and_prefix_stable():
    spec = parse_uncertain({"drop.height": {"dist": "lognorm", "s": 0.1, "scale": 1.0},
                                "cushion.e": {"dist": "norm", "loc": 1e8, "scale": 1e7},
                                "correlation": {"pairs": [["drop.height", "cushion.e", -0.6]]}})
    a, b = spec.sample(1000, seed=7), spec.sample(1000, seed=7)
    assert np.array_equal(a, b) and not np.array_equal(a, spec.sample(1000, seed=8))
    assert np.array_equal(spec.sample(400, seed=7), a[:400])
    scores = np.column_stack([stats.norm.ppf(stats.lognorm.cdf(a[:, 0], 0.1)), (a[:, 1] - 1e8) / 1e7])
    assert np.corrcoef(scores.T)[0, 1] == pytest.approx(-0.6, abs=0.05)  # the copula's correlation


# ---------------------------------------------------------------------------------------------- estimators

def test_monte_carlo_interval_covers_the_closed_form(baseline, critical_height):
    """Only the drop height uncertain (normal) and the peak stress rising with it: P = P(H > critical height)."""
    loc, scale = critical_height - 0.25, 0.2
    exact = float(stats.norm.sf(critical_height, loc, scale))  # ~0.106
    result = rel.reliability(baseline, _height(loc, scale), 2000, seed=1, settings=SETTINGS, method="monte-carlo")
    assert result.method == "monte-carlo" and result.samples == 2000 and result.failed_runs == 0
    assert result.ci95_wilson[0] <= exact <= result.ci95_wilson[1]
    assert result.ci95_clopper_pearson[0] <= exact <= result.ci95_clopper_pearson[1]
    assert result.cov == pytest.approx(np.sqrt((1 - result.probability) / (2000 * result.probability)))
    assert [c["samples"] for c in result.convergence] == [100, 200, 500, 1000, 2000]
    assert result.importance["drop.height"]["spearman"] > 0.99
    out = result.to_json()
    assert {"probability", "ci95", "samples", "cov", "method", "importance", "convergence"} <= set(out)
    json.dumps(out, allow_nan=True)


def test_importance_sampling_agrees_with_monte_carlo_at_one_percent(baseline, critical_height):
    """P ~ 1e-2: importance sampling at the critical height (500 samples) and Monte Carlo (4000) agree within
    their intervals and both cover the closed form; "auto" switches to importance below 20 exceedances."""
    loc, scale = critical_height - 0.35, 0.15
    exact = float(stats.norm.sf(critical_height, loc, scale))  # ~0.0098
    spec = _height(loc, scale)
    importance = rel.reliability(baseline, spec, 500, seed=1, settings=SETTINGS, method="importance")
    monte_carlo = rel.reliability(baseline, spec, 4000, seed=2, settings=SETTINGS, method="monte-carlo")
    assert importance.method == "importance" and importance.design_point["converged"]
    assert importance.design_point["form_probability"] == pytest.approx(exact, rel=1e-3)
    for result in (importance, monte_carlo):
        assert result.ci95[0] <= exact <= result.ci95[1], result.summary()
    assert importance.ci95[0] <= monte_carlo.ci95[1] and monte_carlo.ci95[0] <= importance.ci95[1]
    assert importance.cov < monte_carlo.cov / 2
    auto = rel.reliability(baseline, spec, 600, seed=3, settings=SETTINGS)
    assert auto.method == "importance" and auto.monte_carlo["failures"] < rel.MIN_FAILURES
    assert auto.ci95[0] <= exact <= auto.ci95[1]


def test_form_design_point_and_importance_sampling_in_two_dimensions(baseline):
    """Height and cushion nonlinearity, correlated: the FORM search (SLSQP on the batched fem) lands on the limit
    state and importance sampling agrees with plain Monte Carlo (difference within 3 combined standard errors)."""
    spec = parse_uncertain({"drop.height": {"dist": "norm", "loc": 1.0, "scale": 0.12},
                                "cushion.e": {"dist": "lognorm", "s": 0.25, "scale": 7.2e7},
                                "correlation": {"pairs": [["drop.height", "cushion.e", 0.3]]}})
    importance = rel.reliability(baseline, spec, 1000, seed=0, settings=SETTINGS, method="importance")
    monte_carlo = rel.reliability(baseline, spec, 8000, seed=0, settings=SETTINGS, method="monte-carlo")
    point = importance.design_point
    assert point["converged"] and abs(point["limit_state"]) < 1e-3 and point["method"].startswith("FORM")
    se_mc = np.sqrt(monte_carlo.probability * (1 - monte_carlo.probability) / monte_carlo.samples)
    se_is = importance.cov * importance.probability
    assert abs(importance.probability - monte_carlo.probability) < 3 * np.hypot(se_mc, se_is)
    assert set(importance.importance) == {"drop.height", "cushion.e"}


# ---------------------------------------------------------------------------------------------- store, paths

def test_store_resumes_and_batched_equals_single_drops(baseline, tmp_path):
    spec = parse_uncertain({"drop.height": {"dist": "lognorm", "s": 0.3, "scale": 1.0},
                                "cushion.e": {"dist": "uniform", "loc": 5e7, "scale": 1e8}})
    store = tmp_path / "samples.jsonl"
    first = rel.reliability(baseline, spec, 120, seed=5, settings=SETTINGS, store=store, method="monte-carlo")
    again = rel.reliability(baseline, spec, 120, seed=5, settings=SETTINGS, store=store, method="monte-carlo")
    more = rel.reliability(baseline, spec, 150, seed=5, settings=SETTINGS, store=store, method="monte-carlo")
    assert (first.ran, again.ran, again.resumed, more.ran, more.resumed) == (120, 0, 120, 30, 120)
    assert again.probability == first.probability and again.importance == first.importance
    with store.open("a") as handle:
        handle.write('{"study": "torn')  # an interrupted write
    single_store = tmp_path / "single.jsonl"
    single = rel.reliability(baseline, spec, 40, seed=5, settings=SETTINGS, store=single_store, batch=False,
                             method="monte-carlo")
    assert single.ran == 40
    batched = {r["id"]: r for r in map(json.loads, store.read_text().splitlines()[:-1])}
    for line in single_store.read_text().splitlines():
        record = json.loads(line)
        assert record["peak"] == pytest.approx(batched[record["id"]]["peak"], rel=1e-12, abs=0)
