"""Soil uncertainty to risk (issue 20): SoilDistribution and propagate on Model A soils.

Every ground-roll check runs on one batch shape (3 conditions, 64 samples per chunk), so the Monte
Carlo program compiles once and the linear one once; distributions over (k_phi, n) share them."""

import jax
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import tiresoil_jax as ts
from tiresoil_jax._core.status import Status
from tiresoil_jax.analysis._uncertainty import LINEAR_TOLERANCE

WEIGHTS = np.array([110e3, 130e3, 150e3])
SAMPLES = 64
BASE = {"altitude_ft": 0.0, "inflation_psi": 60.0, "gross_weight_lb": WEIGHTS}


def _mc(cal, dist, **kw):
    return ts.propagate("distance", dist, aircraft=cal, samples=SAMPLES, **{**BASE, **kw})


def test_zero_scatter_gives_the_deterministic_answer(cal, sand):
    """With zero scatter every sample is the median soil: mean = P50 = P99 = takeoff_distance on it,
    std 0, and P(fits) a step at that distance; the linear method gives the same with std 0."""
    dist = ts.SoilDistribution.from_std(sand, {"k_phi": 0.0, "n": 0.0})
    ref = np.asarray(ts.takeoff_distance(cal, sand, WEIGHTS, 0.0, 60.0).distance_ft)
    field = np.array([[2000.0], [3000.0], [4000.0]])  # (3, 1) against the weights (3,)
    mc = _mc(cal, dist, field_length_ft=field)
    np.testing.assert_allclose(mc.deterministic, ref, rtol=1e-12)
    np.testing.assert_allclose(mc.mean, ref, rtol=1e-12)
    np.testing.assert_allclose(mc.percentiles[99.0], ref, rtol=1e-12)
    np.testing.assert_allclose(mc.std, 0.0, atol=1e-9)
    np.testing.assert_array_equal(mc.p_fits, (ref[None, :] <= field).astype(float))
    np.testing.assert_array_equal(mc.p_can_take_off, 1.0)
    lin = ts.propagate("distance", dist, aircraft=cal, method="linear", **BASE)
    np.testing.assert_array_equal(lin.linear_check, ts.LinearCheck.OK)
    np.testing.assert_allclose(lin.mean, ref, rtol=1e-12)
    np.testing.assert_allclose(lin.std, 0.0, atol=1e-12)


def test_small_scatter_monte_carlo_and_linear_agree(cal, sand):
    """For small scatter the Monte Carlo mean and std agree with the delta method's within three
    Monte Carlo standard errors, and the linear sensitivities with central differences of the
    median soil's distance (the deterministic row of zero-scatter runs at k_phi +- h)."""
    dist = ts.SoilDistribution.from_std(sand, {"k_phi": 1.0, "n": 0.01})
    mc = _mc(cal, dist, sampler="sobol")
    lin = ts.propagate("distance", dist, aircraft=cal, method="linear", **BASE)
    np.testing.assert_array_equal(lin.linear_check, ts.LinearCheck.OK)
    assert np.all(lin.nonlinearity < LINEAR_TOLERANCE)
    np.testing.assert_allclose(lin.deterministic, mc.deterministic, rtol=1e-12)
    assert np.all(np.abs(mc.mean - lin.mean) < 3 * mc.mean_se)
    std_se = mc.std / np.sqrt(2 * (SAMPLES - 1))
    assert np.all(np.abs(mc.std - lin.std) < 3 * std_se)
    # P90 of the normal approximation against the order statistic, within a few standard errors
    assert np.all(np.abs(mc.percentiles[90.0] - lin.percentiles[90.0]) < 4 * mc.std / np.sqrt(SAMPLES) + 1e-9)
    h = 0.01  # the distance is strongly curved in k_phi: at h = 0.5 the difference is 0.6 % off
    zero = {"k_phi": 0.0, "n": 0.0}
    up = _mc(cal, ts.SoilDistribution.from_std(ts.replace(sand, k_phi=33.0 + h), zero)).deterministic
    down = _mc(cal, ts.SoilDistribution.from_std(ts.replace(sand, k_phi=33.0 - h), zero)).deterministic
    np.testing.assert_allclose(lin.sensitivities["k_phi"], (up - down) / (2 * h), rtol=1e-5)
    assert np.all(lin.sensitivities["k_phi"] < 0)  # a stiffer soil sinks less: a shorter takeoff


def test_near_the_cliff_monte_carlo_gives_the_probability_and_linear_declines(cal, sand):
    """At k_phi = 10 (median) the 130,000-lb takeoff is near the feasibility cliff (it cannot take
    off below about k_phi = 9): Monte Carlo gives P(can take off) strictly between 0 and 1 and an
    infinite P99; the linear method reports CLIFF (and MEDIAN_FAILED at 150,000 lb, which cannot
    take off on the median soil) with NaN answers, never a number. Probabilities fall with weight
    and rise with the field length (common random numbers: exactly monotone)."""
    dist = ts.SoilDistribution.from_std(ts.replace(sand, k_phi=10.0), {"k_phi": 2.0, "n": 0.0})
    field = np.array([[4000.0], [6000.0], [9000.0]])
    mc = _mc(cal, dist, field_length_ft=field)
    p = mc.p_can_take_off
    assert 0.05 < p[1] < 0.95 and p[0] > p[1] >= p[2]
    assert np.isinf(mc.percentiles[99.0][1])
    np.testing.assert_allclose(mc.p_can_take_off_se, np.sqrt(p * (1 - p) / SAMPLES))
    assert np.all(np.diff(mc.p_fits, axis=0) >= 0) and np.all(np.diff(mc.p_fits, axis=1) <= 0)
    assert np.all(mc.p_fits <= p)
    np.testing.assert_array_equal(mc.status, Status.OK)
    again, other = _mc(cal, dist, field_length_ft=field), _mc(cal, dist, field_length_ft=field, seed=1)
    for name in ("mean", "std", "p_can_take_off", "p_fits"):  # a seed reproduces the result exactly
        np.testing.assert_array_equal(getattr(again, name), getattr(mc, name))
    assert not np.array_equal(other.mean, mc.mean)
    frame = mc.to_frame()  # the (3, 1) fields broadcast against the (3,) weights: 9 rows
    assert len(frame) == 9 and np.array_equal(frame.p_fits, mc.p_fits.ravel())
    lin = ts.propagate("distance", dist, aircraft=cal, method="linear", field_length_ft=field, **BASE)
    assert lin.linear_check[1] == ts.LinearCheck.CLIFF
    assert lin.linear_check[2] == ts.LinearCheck.MEDIAN_FAILED
    for value in (lin.mean, lin.std, lin.percentiles[90.0], lin.p_can_take_off):
        assert np.all(np.isnan(value[1:]))
    assert np.all(np.isnan(lin.p_fits[:, 1:]))


def test_weight_at_confidence_fits_with_that_confidence(cal, sand):
    """max_takeoff_weight: the weight at 90 % confidence is the 10 % quantile of the samples' maximum
    weights; the distance Monte Carlo on the same samples (Sobol', same seed) then fits the field
    at that weight for at least 90 % of the soils, and at the median weight for about half."""
    dist = ts.SoilDistribution.from_std(sand, {"k_phi": 4.0, "n": 0.05})
    field = 3000.0
    w = ts.propagate(
        "max_takeoff_weight",
        dist,
        aircraft=cal,
        altitude_ft=0.0,
        inflation_psi=60.0,
        field_length_ft=field,
        samples=SAMPLES,
        sampler="sobol",
        seed=7,
    )
    assert int(w.status) == Status.OK and float(w.p_can_take_off) == 1.0
    w90, w50 = float(w.at_confidence), float(w.percentiles[50.0])
    assert w90 < w50 < float(w.percentiles[99.0])
    weights = np.array([w90, w50, float(w.percentiles[99.0])])
    d = ts.propagate(
        "distance",
        dist,
        aircraft=cal,
        altitude_ft=0.0,
        inflation_psi=60.0,
        gross_weight_lb=weights,
        field_length_ft=field * (1 + 1e-7),  # the search's tolerance: d(W_max) = L to 1e-9
        samples=SAMPLES,
        sampler="sobol",
        seed=7,
    )
    p = d.p_fits
    assert p[0] >= 0.9 and abs(p[1] - 0.5) <= 1.5 / SAMPLES and p[2] <= 0.01 + 1.5 / SAMPLES


def test_linear_checks_classify_zero_gradients_and_boundaries(cal, sand, monkeypatch):
    """The delta method's checks on answers of known shape (the compiled tangent replaced by closed
    forms f = A (u - u0) + Q |u - u0|^2 per case): a linear answer is OK with std sqrt(A Sigma A); a
    zero gradient is checked along the covariance's principal axis (flat: OK with std 0, as a weight
    at the aircraft's maximum; curved: NONLINEAR); an answer on a boundary whose sensitivity is not
    computed (a tire-limited weight) is NO_GRADIENT; all but OK give NaN. (By hand on the paper's
    sand: a 3,000-ft field OK, a 20,000-ft field at the aircraft maximum OK with std 0, and at
    20 psi tire-limited NO_GRADIENT.)"""
    import tiresoil_jax.analysis._uncertainty as unc

    dist = ts.SoilDistribution.from_std(sand, {"k_phi": 4.0, "n": 0.05}, correlation=[[1, 0.3], [0.3, 1]])
    u0 = dist.center
    a = np.array([[100.0, 50.0], [0.0, 0.0], [0.0, 0.0], [100.0, 50.0]])
    q = np.array([0.0, 0.0, 1e3, 0.0])
    exact = np.array([True, True, True, False])

    def tangent(ac, soil, u, direction, inputs, axis_tables, **statics):
        assert axis_tables is None  # a Bekker distribution needs no Model B tables
        du = np.asarray(u) - u0
        v = 1e5 + np.einsum("ck,rck->rc", a, du) + q * np.sum(du**2, axis=-1)
        dv = np.einsum("ck,rck->rc", a, np.asarray(direction)) + 2 * q * np.sum(
            du * np.asarray(direction), -1
        )
        ones = np.ones(v.shape, bool)
        return v, dv, ones, np.zeros(v.shape, np.int32), np.broadcast_to(exact, v.shape)

    monkeypatch.setattr(unc, "_tangent", tangent)
    lin = ts.propagate(
        "max_takeoff_weight",
        dist,
        aircraft=cal,
        altitude_ft=0.0,
        inflation_psi=60.0,
        field_length_ft=np.full(4, 3000.0),
        method="linear",
    )
    check = ts.LinearCheck
    np.testing.assert_array_equal(lin.linear_check, [check.OK, check.OK, check.NONLINEAR, check.NO_GRADIENT])
    np.testing.assert_allclose(lin.std[0], np.sqrt(a[0] @ dist.covariance @ a[0]), rtol=1e-12)
    assert lin.std[1] == 0.0 and lin.mean[1] == 1e5 and np.isinf(lin.nonlinearity[2])
    assert np.all(np.isnan(lin.std[2:])) and np.all(np.isnan(lin.sensitivities["k_phi"][3]))
    np.testing.assert_allclose(lin.at_confidence[0], 1e5 - 1.2815515655446004 * lin.std[0], rtol=1e-12)
    frame = lin.to_frame()  # one row per case, units in the names
    assert len(frame) == 4 and list(frame.linear_check) == list(lin.linear_check)
    np.testing.assert_array_equal(frame.std_lb, lin.std)
    np.testing.assert_array_equal(frame.d_d_k_phi, lin.sensitivities["k_phi"])


def test_bad_input_is_named_eagerly(cal, sand):
    dist = ts.SoilDistribution.from_std(sand, {"k_phi": 4.0})
    with pytest.raises(ValueError, match="unknown field 'k_x'"):
        ts.SoilDistribution.from_std(sand, {"k_x": 1.0})
    with pytest.raises(ValueError, match=r"std\['k_phi'\] = -1"):
        ts.SoilDistribution.from_std(sand, {"k_phi": -1.0})
    with pytest.raises(ValueError, match="soil.k_c = 0.0 cannot scatter"):
        ts.SoilDistribution.from_std(sand, {"k_c": 1.0})
    with pytest.raises(ValueError, match="not positive semi-definite"):
        ts.SoilDistribution.from_std(sand, {"k_phi": 1.0, "n": 0.1}, correlation=[[1.0, 1.5], [1.5, 1.0]])
    with pytest.raises(ValueError, match="non-empty"):
        ts.SoilDistribution.from_std(sand, {})
    with pytest.raises(TypeError, match="BekkerSoil"):
        ts.SoilDistribution.from_std(ts.viscoelastic_soil("ci160"), {"E_psi": 1.0})
    with pytest.raises(ValueError, match="samples = 0"):
        dist.sample_u(0)
    with pytest.raises(ValueError, match="power of two"):
        dist.sample_u(100, sampler="sobol")
    with pytest.raises(ValueError, match="quantity = 'sinkage'"):
        ts.propagate("sinkage", dist, aircraft=cal, **BASE)
    with pytest.raises(ValueError, match="method = 'exact'"):
        ts.propagate("distance", dist, aircraft=cal, method="exact", **BASE)
    with pytest.raises(ValueError, match="confidence = 1"):
        ts.propagate("distance", dist, aircraft=cal, confidence=1.0, **BASE)
    with pytest.raises(ValueError, match="needs speed_kt"):
        ts.propagate("ground_roll", dist, aircraft=cal, **BASE)
    with pytest.raises(ValueError, match="needs field_length_ft"):
        ts.propagate("max_takeoff_weight", dist, aircraft=cal, altitude_ft=0.0, inflation_psi=60.0)
    with pytest.raises(ValueError, match="gross_weight_lb"):
        ts.propagate("distance", dist, aircraft=cal, **{**BASE, "gross_weight_lb": -1.0})
    with pytest.raises(ValueError, match="field_length_ft"):
        ts.propagate("distance", dist, aircraft=cal, field_length_ft=0.0, **BASE)


def test_from_calibration_refuses_an_unidentifiable_fit_and_keeps_the_fit_covariance(sand):
    """The calibration's transformed covariance is the distribution's; a fit with a parameter it
    cannot identify is refused with the reason."""
    base = {
        "params": {"k_phi": 33.0},
        "std_errors": {"k_phi": 1.2},
        "correlation": np.eye(1),
        "identifiable": {"k_phi": True},
        "condition_number": 1.0,
        "soil": sand,
        "residuals": None,
        "history": [0.0],
        "iterations": 3,
        "converged": True,
        "message": "ok",
        "transforms": {"k_phi": "log"},
        "transformed_covariance": np.array([[0.0016]]),
    }
    dist = ts.SoilDistribution.from_calibration(ts.CalibrationResult(**base))
    assert dist.params == ("k_phi",) and dist.source == "calibration"
    np.testing.assert_allclose(dist.covariance, [[0.0016]])
    np.testing.assert_allclose(dist.std["k_phi"], 33.0 * 0.04)
    with pytest.raises(ValueError, match="not identifiable"):
        ts.SoilDistribution.from_calibration(
            ts.CalibrationResult(**{**base, "identifiable": {"k_phi": False}})
        )
    with pytest.raises(ValueError, match="did not converge"):
        ts.SoilDistribution.from_calibration(ts.CalibrationResult(**{**base, "converged": False}))


@settings(max_examples=25, deadline=None)
@given(
    k_phi=st.floats(1.0, 500.0),
    n=st.floats(0.05, 1.95),
    rel=st.floats(0.0, 0.5),
    n_std=st.floats(0.0, 0.2),
    rho=st.floats(-0.9, 0.9),
    sampler=st.sampled_from(["random", "sobol"]),
)
def test_samples_are_physical_and_follow_the_covariance(k_phi, n, rel, n_std, rho, sampler):
    """Any valid median and scatter: every sample soil is physical (k_phi > 0, 0 < n < 2), the
    samples' transformed mean and covariance match the distribution's (4,096 draws), and the
    median soil is the transformed centre."""
    soil = ts.replace(ts.bekker_soil("paper_sand"), k_phi=k_phi, n=n)
    dist = ts.SoilDistribution.from_std(
        soil, {"k_phi": rel * k_phi, "n": n_std}, correlation=[[1.0, rho], [rho, 1.0]]
    )
    u = dist.sample_u(4096, seed=3, sampler=sampler)
    np.testing.assert_array_equal(dist.sample_u(4096, seed=3, sampler=sampler), u)
    soils = dist.soil_at(u)
    k, nn = np.asarray(soils.k_phi), np.asarray(soils.n)
    assert np.all(k > 0) and np.all((nn > 0) & (nn < 2))
    cov = dist.covariance
    sd = np.sqrt(np.diag(cov))
    np.testing.assert_allclose(u.mean(axis=0), dist.center, atol=4 * sd.max() / 64 + 1e-12)
    np.testing.assert_allclose(np.cov(u.T), cov, atol=0.15 * sd.max() ** 2 + 1e-15)
    median = dist.soil_at(dist.center)
    np.testing.assert_allclose([float(median.k_phi), float(median.n)], [k_phi, n], rtol=1e-12)
    assert jax.tree_util.tree_structure(soils) == jax.tree_util.tree_structure(soil)
