"""Soil distributions fitted to field readings (issue 20): CBR and cone index for Model B soils
along the CBR axis, Bekker plate tests for Model A, and their propagation on Model B.

The Model B rolls stay inside one CBR piece ([3, 4]: three node soils), so every Monte Carlo run
here is one compiled program and every linear run another."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

import tiresoil_jax as ts
from tiresoil_jax.analysis._calibrate import _inverse

WEIGHTS = np.array([110e3, 130e3, 150e3])
BASE = {"altitude_ft": 0.0, "inflation_psi": 60.0, "gross_weight_lb": WEIGHTS}
SAMPLES = 64
READINGS = [2.5, 2.8, 3.2, 2.7, 3.4, 2.9, 3.0]


def test_cbr_readings_give_a_truncated_lognormal():
    """The median is the readings' geometric mean and sigma their sample std of log CBR (/ sqrt(N)
    for the site's mean); cone index readings read as CBR = CI / 40; every sample lies in the
    support (CBR >= 2 here, where the lognormal is cut at 3.6 sigma) and follows the truncated
    normal in log CBR (Kolmogorov-Smirnov); one seed reproduces the samples exactly."""
    logs = np.log(READINGS)
    d = ts.SoilDistribution.from_readings(cbr=READINGS)
    assert d.model == "B" and d.params == ("cbr",)
    assert d.cbr == pytest.approx(math.exp(logs.mean()), rel=1e-14)
    assert d.covariance[0, 0] == pytest.approx(logs.var(ddof=1), rel=1e-12)
    lo, hi = d.cbr_support
    assert lo == 2.0 and hi == pytest.approx(d.cbr * math.exp(6 * logs.std(ddof=1)), rel=1e-12)
    mean = ts.SoilDistribution.from_readings(cbr=READINGS, of="mean")
    assert mean.covariance[0, 0] == pytest.approx(logs.var(ddof=1) / len(READINGS), rel=1e-12)
    ci = ts.SoilDistribution.from_readings(cone_index_psi=40.0 * np.array(READINGS))
    np.testing.assert_allclose(ci.covariance, d.covariance, rtol=1e-12)
    assert ci.cbr == pytest.approx(d.cbr, rel=1e-14)
    for v in ("E_psi", "thickness_in", "density_lb_s2_in4"):
        assert float(getattr(d.soil, v)) == pytest.approx(
            float(getattr(ts.soil_from_cbr(d.cbr), v)), rel=1e-14
        )
    mu, sigma = d.center[0], math.sqrt(d.covariance[0, 0])
    a, b = (np.log(d.cbr_support) - mu) / sigma
    for sampler in ("random", "sobol"):
        u = d.sample_u(2048, seed=3, sampler=sampler)[:, 0]
        assert np.all(np.exp(u) >= lo) and np.all(np.exp(u) <= hi)
        assert stats.kstest((u - mu) / sigma, stats.truncnorm(a, b).cdf).pvalue > 1e-3
        np.testing.assert_array_equal(u, d.sample_u(2048, seed=3, sampler=sampler)[:, 0])
    # the truncation is real: an untruncated lognormal of these readings has 0.014 % below CBR 2
    assert stats.norm.cdf(a) > 1e-4
    soils = d.sample(16, seed=1)
    assert np.all(np.isfinite(np.asarray(soils.E_psi))) and np.asarray(soils.E_psi).shape == (16,)


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.floats(2.0, 6.0), min_size=2, max_size=12),
    st.sampled_from(["readings", "mean"]),
    st.sampled_from(["random", "sobol"]),
)
def test_any_valid_readings_give_samples_the_model_covers_or_a_named_refusal(readings, of, sampler):
    """Random readings inside CBR [2, 6]: either the lognormal is refused for its mass outside
    [2, 6] (and then that mass really is above 0.1 %), or every sample is a CBR in the support,
    inside [2, 6], and its soil has finite fields."""
    logs = np.log(readings)
    sigma = logs.std(ddof=1) / (math.sqrt(len(logs)) if of == "mean" else 1.0)
    try:
        d = ts.SoilDistribution.from_readings(cbr=readings, of=of)
    except ValueError as err:
        assert "of its soils outside CBR [2, 6]" in str(err)
        mass = stats.norm.cdf((math.log(2) - logs.mean()) / sigma) + stats.norm.sf(
            (math.log(6) - logs.mean()) / sigma
        )
        assert mass > 1e-3
        return
    lo, hi = d.cbr_support
    assert 2.0 <= lo <= d.cbr <= hi <= 6.0
    cbr = np.exp(d.sample_u(256, seed=7, sampler=sampler)[:, 0])
    assert np.all((cbr >= lo * (1 - 1e-12)) & (cbr <= hi * (1 + 1e-12)))
    assert np.all(np.isfinite(np.asarray(d.sample(8, seed=7).E_psi)))


def test_bekker_readings_give_the_transformed_sample_covariance(sand):
    """Paired plate tests: the covariance is the sample covariance of (log k_phi, logit n/2), the
    median soil the back-transformed mean, other fields the given soil's; unequal counts give
    independent fields; of='mean' divides by the counts."""
    k_phi, n = [30.0, 36.0, 33.0, 29.0], [0.95, 1.05, 1.0, 1.02]
    d = ts.SoilDistribution.from_readings(bekker={"k_phi": k_phi, "n": n}, soil=sand)
    u = np.array([[_inverse("log", v) for v in k_phi], [_inverse("logit2", v) for v in n]])
    np.testing.assert_allclose(d.covariance, np.cov(u, ddof=1), rtol=1e-12)
    np.testing.assert_allclose(d.center, u.mean(axis=1), rtol=1e-13)
    assert float(d.soil.k_phi) == pytest.approx(math.exp(np.log(k_phi).mean()), rel=1e-13)
    assert float(d.soil.density_slug_ft3) == float(sand.density_slug_ft3)
    assert d.model == "A" and d.covariance[0, 1] > 0  # these readings are correlated
    unpaired = ts.SoilDistribution.from_readings(bekker={"k_phi": k_phi, "n": n[:3]}, soil=sand, of="mean")
    np.testing.assert_allclose(
        unpaired.covariance, np.diag([u[0].var(ddof=1) / 4, u[1, :3].var(ddof=1) / 3]), rtol=1e-12
    )
    samples = d.sample(512, seed=0)
    assert np.all(np.asarray(samples.k_phi) > 0) and np.all(
        (np.asarray(samples.n) > 0) & (np.asarray(samples.n) < 2)
    )


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({}, r"exactly one of cbr, cone_index_psi or bekker"),
        ({"cbr": [3.0], "cone_index_psi": [120.0]}, r"exactly one"),
        ({"cbr": []}, r"cbr must be a 1-D list of at least 2 readings"),
        ({"cbr": [3.0]}, r"at least 2 readings"),
        ({"cbr": [[3.0, 3.1], [3.2, 3.3]]}, r"1-D list"),
        ({"cbr": [3.0, -1.0]}, r"cbr\[1\] = -1 must be \(0, inf\)"),
        ({"cbr": [3.0, float("nan")]}, r"cbr\[1\] = nan"),
        ({"cbr": [3.0, "wet"]}, r"cbr"),
        ({"cbr": [3.0, 7.0]}, r"cbr\[1\] = 7 is outside CBR \[2, 6\]"),
        ({"cone_index_psi": [120.0, 60.0]}, r"cone_index_psi\[1\] = 60 \(CBR 1.5 at ci_per_cbr = 40\)"),
        ({"cone_index_psi": [120.0, 130.0], "ci_per_cbr": 0.0}, r"ci_per_cbr"),
        (
            {"cbr": [2.1, 2.3, 2.6, 2.2, 2.9, 2.4]},
            r"median CBR 2.4, sigma of log CBR 0.118\) puts 6 % of its soils outside CBR \[2, 6\]",
        ),
        ({"cbr": [3.0, 3.2], "of": "median"}, r"of"),
        ({"cbr": [3.0, 3.2], "soil": "x"}, r"soil is for bekker readings"),
        ({"bekker": {"k_phi": [30.0, 33.0]}}, r"needs soil, a BekkerSoil"),
    ],
)
def test_bad_readings_are_named(kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        ts.SoilDistribution.from_readings(**kwargs)


@pytest.mark.parametrize(
    "bekker, match",
    [
        ({}, r"non-empty mapping"),
        ({"phi": [30.0, 33.0]}, r"unknown field 'phi'"),
        ({"k_phi": [30.0, -2.0]}, r"bekker\['k_phi'\]\[1\] = -2 must be \(0, inf\)"),
        ({"n": [1.0, 2.5]}, r"bekker\['n'\]\[1\] = 2.5: a reading must be in \(0, 2\)"),
        ({"k_phi": [30.0]}, r"at least 2 readings"),
    ],
)
def test_bad_bekker_readings_are_named(sand, bekker, match):
    with pytest.raises(ValueError, match=match):
        ts.SoilDistribution.from_readings(bekker=bekker, soil=sand)


def _mc(cal, dist, **kw):
    return ts.propagate("distance", dist, aircraft=cal, samples=SAMPLES, **{**BASE, **kw})


def test_model_b_zero_scatter_is_the_takeoff_on_that_soil(cal):
    """Equal readings: every sample is the median soil, so Monte Carlo gives the takeoff distance
    on soil_from_cbr(3.3) (through the CBR-axis tables: within 5e-4 of the soil's own tables) with
    std 0, P(fits) a step, and the linear method the same with std 0."""
    dist = ts.SoilDistribution.from_readings(cbr=[3.3, 3.3])
    assert dist.cbr_support == pytest.approx((3.3, 3.3), rel=1e-14)
    ref = np.asarray(ts.takeoff_distance(cal, ts.soil_from_cbr(3.3), WEIGHTS, 0.0, 60.0).distance_ft)
    field = np.array([[2500.0], [3500.0]])
    mc = _mc(cal, dist, field_length_ft=field)
    np.testing.assert_allclose(mc.deterministic, ref, rtol=5e-4)
    np.testing.assert_allclose(mc.mean, mc.deterministic, rtol=1e-12)
    np.testing.assert_allclose(mc.std, 0.0, atol=1e-8)
    np.testing.assert_array_equal(mc.p_fits, (mc.deterministic[None, :] <= field).astype(float))
    lin = ts.propagate("distance", dist, aircraft=cal, method="linear", **BASE)
    np.testing.assert_array_equal(lin.linear_check, ts.LinearCheck.OK)
    np.testing.assert_allclose(lin.mean, mc.deterministic, rtol=1e-12)
    np.testing.assert_allclose(lin.std, 0.0, atol=1e-12)


def test_model_b_small_scatter_monte_carlo_and_linear_agree(cal):
    """The uncertainty of a site's mean CBR from five readings (sigma of log CBR 0.010): Monte
    Carlo mean and std agree with the delta method's within three standard errors, the stiffer
    soil takes off shorter, and the linear d distance / d CBR matches a central difference of the
    median soil's distance (the same CBR-axis tables, forward mode through the rule and the rolls)."""
    dist = ts.SoilDistribution.from_readings(cbr=[3.3, 3.35, 3.4, 3.45, 3.5], of="mean")
    assert 3.0 < dist.cbr_support[0] and dist.cbr_support[1] < 4.0  # one piece: the same programs
    mc = _mc(cal, dist, sampler="sobol")
    lin = ts.propagate("distance", dist, aircraft=cal, method="linear", **BASE)
    np.testing.assert_array_equal(lin.linear_check, ts.LinearCheck.OK)
    assert np.all(np.abs(mc.mean - lin.mean) < 3 * mc.mean_se)
    assert np.all(np.abs(mc.std - lin.std) < 3 * mc.std / np.sqrt(2 * (SAMPLES - 1)))
    assert np.all(lin.sensitivities["cbr"] < 0)
    h = 0.01
    up, down = (
        _mc(cal, ts.SoilDistribution.from_readings(cbr=[dist.cbr + s, dist.cbr + s])).deterministic
        for s in (h, -h)
    )
    np.testing.assert_allclose(lin.sensitivities["cbr"], (up - down) / (2 * h), rtol=1e-4)


def test_from_cbr_and_shared_tables_are_checked(cal, sand):
    """from_cbr names a CBR outside [2, 6] and a bad sigma; propagate(tables=...) refuses tables
    for a Bekker distribution, of another type, or not spanning the distribution's support."""
    import jax.numpy as jnp

    for cbr, sigma, match in (
        (1.5, 0.1, r"cbr = 1.5 is outside"),
        (3.0, -0.1, r"sigma_log = -0.1 is outside"),
        (3.0, float("nan"), r"sigma_log"),
        (5.9, 0.1, r"puts .* % of its soils outside CBR \[2, 6\]"),
    ):
        with pytest.raises(ValueError, match=match):
            ts.SoilDistribution.from_cbr(cbr, sigma)
    d = ts.SoilDistribution.from_cbr(3.5, 0.02)
    assert d.cbr_support == pytest.approx((3.5 * math.exp(-0.12), 3.5 * math.exp(0.12)), rel=1e-12)
    narrow = ts.CbrTables(jnp.array([3.0, 3.25, 3.5]), None)
    kw = {"aircraft": cal, **BASE, "samples": 8}
    with pytest.raises(ValueError, match=r"tables span CBR \[3, 3.5\]; the distribution's support \[3.1"):
        ts.propagate("distance", d, tables=narrow, **kw)
    with pytest.raises(TypeError, match="tables must be CbrTables"):
        ts.propagate("distance", d, tables={"nose": None}, **kw)
    with pytest.raises(ValueError, match="only a Model B distribution"):
        ts.propagate("distance", ts.SoilDistribution.from_std(sand, {"k_phi": 1.0}), tables=narrow, **kw)


def test_from_std_takes_percentages_of_the_soils_value(sand):
    """A "P%" std is P percent of the median soil's field (the CLI's --std and the sweep's bekker_std
    pass theirs through); other strings and booleans are refused by name."""
    d = ts.SoilDistribution.from_std(sand, {"k_phi": "12%", "n": 0.05})
    ref = ts.SoilDistribution.from_std(sand, {"k_phi": 0.12 * float(sand.k_phi), "n": 0.05})
    np.testing.assert_allclose(d.covariance, ref.covariance, rtol=1e-14)
    for bad, match in (
        ("much", r"std\['k_phi'\] = 'much': write a number"),
        (True, "write a number"),
        ("-5%", r"outside"),
    ):
        with pytest.raises(TypeError if bad is True else ValueError, match=match):
            ts.SoilDistribution.from_std(sand, {"k_phi": bad})
