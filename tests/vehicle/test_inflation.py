"""The best tire pressure (issue 19 part 2): optimal_inflation on Model A soils and the hard runway.

Every check runs on one batch (soils x weights, plus bad lanes), so the search compiles once; the
takeoff distances it is checked against are one more batch of the same shape."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import tiresoil_jax as ts
from tiresoil_jax._core.status import Status

SOILS = ("paper_sand", "lete_sand", "clay_thailand_38")
WEIGHTS = np.array([110e3, 150e3])
NOMINAL_PSI = 60.0
#: the bisection's resolution of a feasibility boundary: the node spacing / 2^BOUNDARY_STEPS
RESOLUTION_PSI = 85.0 / 8 / 2**10


def _stack(names):
    soils = [ts.bekker_soil(n) for n in names]
    return jax.tree_util.tree_map(lambda *v: np.array(v, float)[:, None], *soils)


@pytest.fixture(scope="module")
def soils():
    return _stack(SOILS)  # (3, 1) fields: broadcast against the weights (2,)


@pytest.fixture(scope="module")
def best(cal, soils):
    # the range as an array of the batch's shape: the bad-input test's batch compiles the same program
    return ts.optimal_inflation(
        cal,
        soils,
        altitude_ft=0.0,
        inflation_psi=NOMINAL_PSI,
        gross_weight_lb=WEIGHTS,
        inflation_range_psi=(np.full((3, 2), 15.0), 100.0),
        on_error="status",
    )


def _distance(cal, soils, p):
    """takeoff_distance at the (3, 2) pressures p."""
    return ts.takeoff_distance(cal, soils, WEIGHTS, 0.0, p, on_error="status")


def test_lower_inflation_is_better_on_soft_soil_until_the_deflection_limit(cal, soils, best):
    """Spec 05: soft soil favours low pressure (less sinkage) until the tire's deflection limit binds.
    On the paper's sand, LETE sand and the Thailand clay every optimum is the overload boundary below
    it: the tire carries its load at p*, not RESOLUTION_PSI below it, and the distance rises above it
    (positive slope, longer 1 psi higher, and longer again at the nominal 60 psi)."""
    assert np.all(np.asarray(best.status) == Status.OK)
    assert np.all(np.asarray(best.limited_by) == ts.InflationLimit.DEFLECTION)
    assert np.all(np.asarray(best.at_bound))
    p = np.asarray(best.inflation_psi)
    assert np.all((p > 15.0) & (p < NOMINAL_PSI))
    at = _distance(cal, soils, p)
    below = _distance(cal, soils, p - 2 * RESOLUTION_PSI)
    above = _distance(cal, soils, p + 1.0)
    assert np.all(np.asarray(at.status) == Status.OK)
    assert np.all(np.asarray(below.status) == Status.OVERLOAD)
    d = np.asarray(at.distance_ft)
    np.testing.assert_allclose(best.objective, d, rtol=1e-9)
    assert np.all(np.asarray(above.distance_ft) > d)
    assert np.all(np.asarray(best.slope) > 0)
    # heavier: more load per tire, so the deflection limit binds at a higher pressure
    assert np.all(p[:, 1] > p[:, 0])


def test_gain_and_slope_against_the_takeoff_distance(cal, soils, best):
    """gain = distance at the nominal - distance at the optimum, from independent takeoff_distance
    calls; the slope at the boundary is the one-sided derivative into the feasible side, against a
    forward difference."""
    nominal = np.asarray(_distance(cal, soils, np.full((3, 2), NOMINAL_PSI)).distance_ft)
    np.testing.assert_allclose(best.nominal_objective, nominal, rtol=1e-9)
    np.testing.assert_allclose(best.gain, nominal - np.asarray(best.objective), rtol=1e-9)
    assert np.all(np.asarray(best.gain) > 0)
    p = np.asarray(best.inflation_psi)
    h = 0.01
    d0 = np.asarray(_distance(cal, soils, p).distance_ft)
    d1 = np.asarray(_distance(cal, soils, p + h).distance_ft)
    d2 = np.asarray(_distance(cal, soils, p + 2 * h).distance_ft)
    forward = (-3 * d0 + 4 * d1 - d2) / (2 * h)  # second-order one-sided difference
    np.testing.assert_allclose(best.slope, forward, rtol=2e-3)


def test_a_range_end_binds_and_the_hard_runway_keeps_the_nominal(cal):
    """With the range's low end above the deflection limit the optimum is that end (RANGE), within
    the range the distance rises; on a hard runway the takeoff does not depend on the inflation
    (no soil, no brakes), so the nominal pressure is the answer with zero gain."""
    sand = ts.bekker_soil("paper_sand")
    r = ts.optimal_inflation(
        cal,
        sand,
        altitude_ft=0.0,
        inflation_psi=NOMINAL_PSI,
        gross_weight_lb=WEIGHTS,
        inflation_range_psi=(40.0, 90.0),
    )
    np.testing.assert_allclose(r.inflation_psi, 40.0, rtol=0, atol=1e-12)
    assert np.all(np.asarray(r.limited_by) == ts.InflationLimit.RANGE)
    np.testing.assert_allclose(r.range_low_psi, 40.0)
    hard = ts.optimal_inflation(
        cal, None, altitude_ft=0.0, inflation_psi=NOMINAL_PSI, gross_weight_lb=WEIGHTS
    )
    np.testing.assert_allclose(hard.inflation_psi, NOMINAL_PSI)
    np.testing.assert_allclose(hard.gain, 0.0, atol=1e-9)
    np.testing.assert_allclose(hard.slope, 0.0, atol=1e-9)
    assert np.all(np.asarray(hard.limited_by) == ts.InflationLimit.NONE)


def test_gradient_of_the_optimum_against_central_differences(cal):
    """At a range end (40 psi on the paper's sand) the optimal distance's derivative in the gross
    weight is the partial at the held pressure, and in the range's low end the slope there (the
    optimum moves with it, dp/dlow = 1), both against central differences of the whole search.
    (The range-end test's shapes: one compiled search; one jvp program for both tangents.)"""
    sand = ts.bekker_soil("paper_sand")

    def answer(weight, low):
        r = ts.optimal_inflation(
            cal,
            sand,
            altitude_ft=0.0,
            inflation_psi=NOMINAL_PSI,
            gross_weight_lb=weight,
            inflation_range_psi=(low, 90.0),
            on_error="status",
        )
        return r.objective, r.inflation_psi

    w, low = jnp.asarray(WEIGHTS), jnp.asarray(40.0)
    ones, zeros = jnp.ones_like(w), jnp.zeros_like(w)
    (_f, p), (df_dw, dp_dw) = jax.jvp(answer, (w, low), (ones, jnp.zeros_like(low)))
    _, (df_dl, dp_dl) = jax.jvp(answer, (w, low), (zeros, jnp.ones_like(low)))
    np.testing.assert_allclose(p, 40.0)
    h_w, h_l = 50.0, 0.05
    fd_w = (answer(w + h_w, low)[0] - answer(w - h_w, low)[0]) / (2 * h_w)
    fd_l = (answer(w, low + h_l)[0] - answer(w, low - h_l)[0]) / (2 * h_l)
    np.testing.assert_allclose(df_dw, fd_w, rtol=1e-4)
    np.testing.assert_allclose(df_dl, fd_l, rtol=1e-4)
    np.testing.assert_allclose(dp_dl, 1.0)
    np.testing.assert_allclose(dp_dw, 0.0)


def test_bad_input_is_named_eagerly_and_isolated_under_status(cal, soils):
    """A range outside the tire's allowed range, an empty range, an unknown objective or tires and
    a missing weight are eager errors naming the field; under on_error='status' a bad range is
    INVALID_INPUT in its own lane and the others are answered."""
    sand = ts.bekker_soil("paper_sand")
    base = {"altitude_ft": 0.0, "inflation_psi": NOMINAL_PSI, "gross_weight_lb": 130e3}
    with pytest.raises(ValueError, match=r"inflation_range_psi = \(10.0, 90.0\).*\[15, 100\] psi"):
        ts.optimal_inflation(cal, sand, inflation_range_psi=(10.0, 90.0), **base)
    with pytest.raises(ValueError, match=r"inflation_range_psi.*low < high"):
        ts.optimal_inflation(cal, sand, inflation_range_psi=(60.0, 50.0), **base)
    with pytest.raises(ValueError, match="objective = 'landing'"):
        ts.optimal_inflation(cal, sand, objective="landing", **base)
    with pytest.raises(ValueError, match="tires = 'tail'"):
        ts.optimal_inflation(cal, sand, tires="tail", **base)
    with pytest.raises(ValueError, match="needs gross_weight_lb"):
        ts.optimal_inflation(cal, sand, altitude_ft=0.0, inflation_psi=NOMINAL_PSI)
    with pytest.raises(ValueError, match="does not use field_length_ft"):
        ts.optimal_inflation(cal, sand, field_length_ft=3000.0, **base)
    with pytest.raises(ValueError, match="inflation_psi"):
        ts.optimal_inflation(cal, sand, **{**base, "inflation_psi": -5.0})
    # under status: lane (0, 1) asks for a range below the tire's 15 psi
    low = np.full((3, 2), 15.0)
    low[0, 1] = 10.0
    r = ts.optimal_inflation(
        cal,
        soils,
        altitude_ft=0.0,
        inflation_psi=NOMINAL_PSI,
        gross_weight_lb=WEIGHTS,
        inflation_range_psi=(low, 100.0),
        on_error="status",
    )
    status = np.asarray(r.status)
    assert status[0, 1] == Status.INVALID_INPUT and np.isnan(float(r.inflation_psi[0, 1]))
    ok = np.ones((3, 2), bool)
    ok[0, 1] = False
    assert np.all(status[ok] == Status.OK)


def test_the_weight_objective_finds_the_corner_where_the_tire_limit_meets_the_field(cal):
    """max_takeoff_weight on the paper's sand at 2,500 ft: below some pressure the weight is limited
    by a tire (it grows with the pressure), above it by the field (it falls): the optimum is that
    corner (CORNER, not a zero slope), found by the refinement to a fraction of a psi, and no
    lighter than 0.25 psi either side (independent max_takeoff_weight calls)."""
    sand = ts.bekker_soil("paper_sand")
    r = ts.optimal_inflation(
        cal,
        sand,
        altitude_ft=0.0,
        inflation_psi=NOMINAL_PSI,
        objective="max_takeoff_weight",
        field_length_ft=2500.0,
    )
    assert int(r.limited_by) == ts.InflationLimit.CORNER and not bool(r.at_bound)
    p = float(r.inflation_psi)
    side = ts.max_takeoff_weight(
        cal, sand, field_length_ft=2500.0, altitude_ft=0.0, inflation_psi=np.array([p - 0.25, p, p + 0.25])
    )
    w = np.asarray(side.gross_weight_lb)
    assert float(r.objective) == pytest.approx(w[1], rel=1e-9)
    assert w[1] >= w[0] and w[1] >= w[2]
    assert (
        int(side.limited_by[0]) == ts.LimitedBy.TIRE and int(side.limited_by[2]) == ts.LimitedBy.FIELD_LENGTH
    )
    assert float(r.gain) > 0  # the nominal 60 psi is field-limited and lighter
