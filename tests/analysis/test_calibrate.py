"""Inverse soil calibration: synthetic recovery, uncertainty, identifiability, bad data."""

import time

import numpy as np
import pytest

import tiresoil_jax as ts
from tiresoil_jax.analysis import _calibrate as C


def synthetic_runs(soil, count=20, seed=0, noise=0.0):
    return C.synthetic_measurements(soil, count, seed=seed, noise=noise)


@pytest.fixture(scope="module")
def truth():
    return ts.replace(ts.bekker_soil("paper_sand"), k_phi=26.0, n=1.15)


@pytest.fixture(scope="module")
def runs(truth):
    return synthetic_runs(truth)


def test_noise_free_recovery_from_another_start(runs, truth):
    t0 = time.perf_counter()
    fit = C.calibrate(runs, params=("k_phi", "n"), initial=ts.replace(truth, k_phi=40.0, n=0.9))
    elapsed = time.perf_counter() - t0
    assert fit.converged, fit.message
    assert fit.params["k_phi"] == pytest.approx(26.0, rel=1e-4)
    assert fit.params["n"] == pytest.approx(1.15, rel=1e-4)
    assert np.abs(fit.residuals.relative_residual).max() < 1e-5
    assert all(fit.identifiable.values())
    assert fit.history[-1] < 1e-3 * fit.history[0]
    print(f"2-parameter Model A fit to 20 runs: {elapsed:.1f} s, {fit.iterations} iterations")


def test_levenberg_marquardt_reaches_the_same_fit_in_fewer_iterations(truth):
    noisy = synthetic_runs(
        truth, seed=1, noise=0.03
    )  # a loss minimum > 0: standard errors that mean something
    start = ts.replace(truth, k_phi=40.0, n=0.9)
    lbfgs = C.calibrate(noisy, params=("k_phi", "n"), initial=start, method="lbfgs")
    lm = C.calibrate(noisy, params=("k_phi", "n"), initial=start, method="levenberg-marquardt")
    assert lm.converged, lm.message
    for p in ("k_phi", "n"):
        assert lm.params[p] == pytest.approx(lbfgs.params[p], rel=1e-6)
        assert lm.std_errors[p] == pytest.approx(lbfgs.std_errors[p], rel=1e-3)
    assert lm.iterations < lbfgs.iterations
    print(f"iterations: L-BFGS {lbfgs.iterations}, Levenberg-Marquardt {lm.iterations}")
    with pytest.raises(ValueError, match="method = 'newton'; allowed"):
        C.calibrate(noisy, params=("k_phi",), method="newton")


def test_noisy_recovery_within_the_reported_uncertainty(truth):
    noisy = synthetic_runs(truth, seed=1, noise=0.03)
    fit = C.calibrate(noisy, params=("k_phi", "n"), initial=ts.replace(truth, k_phi=45.0, n=0.9))
    assert fit.converged, fit.message
    for name, true in (("k_phi", 26.0), ("n", 1.15)):
        se = fit.std_errors[name]
        assert 0 < se < 0.5 * true  # informative, and not absurdly confident
        assert abs(fit.params[name] - true) < 3.0 * se, (name, fit.params[name], se)
    # The residual scatter is the noise we put in.
    assert 0.015 < np.std(fit.residuals.relative_residual) < 0.05


def test_unidentifiable_parameter_is_flagged(runs, truth):
    # k_phi and k_c enter Model A only as k = k_phi + k_c / b: with nose and main tires of one
    # width no data can separate them, and the fit must say so instead of reporting numbers.
    same_width = ts.replace(ts.load_aircraft("c130e_reference"), nose_width_in=20.0)
    with pytest.warns(UserWarning, match="not identifiable"):
        fit = C.calibrate(
            runs,
            aircraft=same_width,
            params=("k_phi", "k_c"),
            initial=ts.replace(truth, k_c=1.0),
            max_iterations=5,
        )
    assert not all(fit.identifiable.values())
    assert any(np.isnan(v) for v in fit.std_errors.values())


def test_bad_measurements_are_rejected_with_row_and_column(runs, tmp_path):
    bad = runs.copy()
    bad.loc[3, "ground_roll_ft"] = -5.0
    with pytest.raises(C.MeasurementError, match=r"row 3 .*'ground_roll_ft': -5\.0 must be > 0"):
        C.load_measurements(bad)
    with pytest.raises(C.MeasurementError, match=r"missing column\(s\) \['speed_kt'\]"):
        C.load_measurements(runs.drop(columns="speed_kt"))
    unknown = runs.copy()
    unknown.loc[2, "aircraft"] = "c5_galaxy"
    with pytest.raises(C.MeasurementError, match=r"row 2 .*'aircraft': 'c5_galaxy' is neither"):
        C.load_measurements(unknown)
    path = tmp_path / "runs.csv"
    runs.assign(operation=["taxi"] + list(runs.operation[1:])).to_csv(path, index=False)
    with pytest.raises(C.MeasurementError, match=r"runs.csv: row 0 .*'operation': 'taxi'"):
        C.load_measurements(path)
    with pytest.raises(ValueError, match="unknown parameter 'k_x'"):
        C.calibrate(runs, params=("k_x",))
    with pytest.raises(C.MeasurementError, match=r"row 0, column 'soil_model': 'bekker' differs"):
        C.calibrate(runs, soil_model="viscoelastic")
    with pytest.raises(ValueError, match=r"unknown parameter 'k_phi'; allowed for soil_model='viscoelastic'"):
        C.calibrate(runs.drop(columns="soil_model"), soil_model="viscoelastic", params=("k_phi",))
    with pytest.raises(TypeError, match="initial must be a ViscoelasticSoil"):
        C.calibrate(
            runs.drop(columns="soil_model"), soil_model="viscoelastic", initial=ts.bekker_soil("paper_sand")
        )


def test_measurements_may_give_the_equivalent_airspeed_as_a_sweep_writes_it(runs):
    """Issue 21 item 6: speed_kt is the true airspeed (= ground speed, no wind) at lift-off or
    touchdown; a speed_kt_eas column is converted at the row's altitude, and both at once are refused."""
    from tiresoil_jax.vehicle._atmosphere import isa

    sigma = np.asarray(isa(runs.altitude_ft.to_numpy()).density_ratio)
    eas = runs.drop(columns="speed_kt").assign(speed_kt_eas=runs.speed_kt * np.sqrt(sigma))
    np.testing.assert_allclose(C.load_measurements(eas).speed_kt, runs.speed_kt, rtol=1e-12)
    with pytest.raises(C.MeasurementError, match="both speed_kt .* and speed_kt_eas"):
        C.load_measurements(runs.assign(speed_kt_eas=runs.speed_kt))
    bad = eas.copy()
    bad.loc[1, "speed_kt_eas"] = -3.0
    with pytest.raises(C.MeasurementError, match=r"row 1 .*'speed_kt_eas': -3\.0 must be > 0"):
        C.load_measurements(bad)


def test_cli_writes_fit_json_and_plot(runs, tmp_path):
    from tiresoil_jax.cli import main

    path = tmp_path / "runs.csv"
    runs.to_csv(path, index=False)
    out = tmp_path / "fit.json"
    assert (
        main(["calibrate", str(path), "--soil-model", "bekker", "--params", "k_phi,n", "--out", str(out)])
        == 0
    )
    import json

    doc = json.loads(out.read_text())
    assert doc["params"]["k_phi"] == pytest.approx(26.0, rel=1e-4)
    assert doc["params"]["n"] == pytest.approx(1.15, rel=1e-4)
    assert len(doc["residuals"]) == len(runs) and doc["converged"]
    # the fit's own space, which SoilDistribution.from_calibration propagates
    assert doc["transforms"] == {"k_phi": "log", "n": "logit2"}
    assert np.shape(doc["transformed_covariance"]) == (2, 2)
    assert out.with_suffix(".png").stat().st_size > 5_000


# --- Model B ---------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def model_b():
    """Runs on the CBR 4 soil (three inflations: 3 table nodes) and a start 50 % / 20 % off in E, G."""
    truth = ts.viscoelastic_soil("ci160")
    runs = C.synthetic_measurements(truth, 20, seed=1, inflation_psi=(55.0, 70.0, 85.0))
    # eta2 = E / m is held at the truth: only E and G are fitted
    start = ts.replace(
        truth,
        E_psi=1.5 * truth.E_psi,
        G_psi=0.8 * truth.G_psi,
        E_over_eta2_per_s=1.5 * truth.E_over_eta2_per_s,
    )
    return truth, runs, start


def test_model_b_noise_free_recovery(model_b):
    truth, runs, start = model_b
    assert set(runs.soil_model) == {"viscoelastic"}
    t0 = time.perf_counter()
    fit = C.calibrate(runs, params=("E_psi", "G_psi"), initial=start)  # soil_model from the column
    elapsed = time.perf_counter() - t0
    assert fit.converged, fit.message
    assert fit.params["E_psi"] == pytest.approx(float(truth.E_psi), rel=1e-4)
    assert fit.params["G_psi"] == pytest.approx(float(truth.G_psi), rel=1e-4)
    assert isinstance(fit.soil, ts.ViscoelasticSoil)
    assert float(fit.soil.E_psi / fit.soil.E_over_eta2_per_s) == pytest.approx(
        float(truth.E_psi / truth.E_over_eta2_per_s), rel=1e-12
    )  # eta2 held
    assert np.abs(fit.residuals.relative_residual).max() < 1e-5
    assert np.all(fit.residuals.status == 0)
    assert all(fit.identifiable.values()) and fit.condition_number < 1e4
    print(
        f"2-parameter Model B fit to 20 runs: {elapsed:.1f} s, {fit.iterations} iterations, "
        f"condition {fit.condition_number:.3g}"
    )


def test_model_b_jacobian_through_the_table_tangents_matches_central_differences(model_b):
    """The roll programs differentiate along the table program's tangents (the chain rule, so the
    two compile apart): d distance / du must equal central differences of the whole pipeline,
    trial soil -> tables -> ground rolls, for E, G and eta2 (the fit's log space)."""
    import jax.numpy as jnp

    from tests.helpers import central_difference

    _, runs, start = model_b
    frame = C.load_measurements(runs)
    params, kinds = C._checked_params("viscoelastic", ("E_psi", "G_psi", "eta2_psi_s"))
    soil0 = C._checked_initial("viscoelastic", start, params, kinds)
    ((idx, group),) = C._table_groups(frame, None, soil0, params, kinds, 12)
    assert sorted(idx) == list(range(len(frame))) and len(group.rolls) == 2  # takeoffs and landings
    u = np.array([C._inverse(k, float(C._get(soil0, p))) for p, k in zip(params, kinds)])
    d, status, jac = (np.asarray(x) for x in group(jnp.asarray(u)))
    assert np.all(status == 0) and jac.shape == (len(frame), 3)
    for i in range(3):
        fd = central_difference(lambda v: group(jnp.asarray(v))[0], u, i, 1e-4)
        np.testing.assert_allclose(jac[:, i], fd, rtol=2e-4, atol=1e-6 * np.abs(d).max(), err_msg=params[i])
    assert np.all(np.abs(jac[:, :2]) > 1e-3 * d[:, None])  # E and G move every roll


def test_model_b_noisy_recovery_within_the_reported_uncertainty(model_b):
    truth, runs, start = model_b
    noisy = runs.assign(
        ground_roll_ft=runs.ground_roll_ft * (1 + 0.03 * np.random.default_rng(7).standard_normal(len(runs)))
    )
    fit = C.calibrate(noisy, params=("E_psi", "G_psi"), initial=start)
    assert fit.converged, fit.message
    for name in ("E_psi", "G_psi"):
        true, se = float(getattr(truth, name)), fit.std_errors[name]
        assert 0 < se < 0.5 * true
        assert abs(fit.params[name] - true) < 3.0 * se, (name, fit.params[name], se)
    assert -1 < fit.correlation[0, 1] < 0  # a stiffer layer and a faster shear wave both shorten the roll


def test_model_b_cli_takes_the_soil_model_from_the_file(model_b, tmp_path, capsys):
    from tiresoil_jax.cli import main

    truth, runs, _ = model_b
    path = tmp_path / "runs_b.csv"
    runs.to_csv(path, index=False)
    out = tmp_path / "fit_b.json"
    # no --soil-model: the file's soil_model column says viscoelastic; started at the truth
    assert (
        main(
            ["calibrate", str(path), "--params", "E_psi,G_psi", "--initial-soil", "ci160", "--out", str(out)]
        )
        == 0
    )
    import json

    doc = json.loads(out.read_text())
    assert doc["params"]["E_psi"] == pytest.approx(float(truth.E_psi), rel=1e-6)
    assert doc["soil"]["G_psi"] == pytest.approx(float(truth.G_psi), rel=1e-6)
    assert "E_psi" in capsys.readouterr().out


def test_single_run_has_no_error_estimate_and_is_not_identifiable(truth):
    """Trustworthy-numbers item 11: one run for one parameter reported a standard error of 0.0."""
    one = synthetic_runs(truth, count=1, seed=3)
    with pytest.warns(UserWarning, match="no error estimate"):
        fit = C.calibrate(one, params=("k_phi",), initial=ts.replace(truth, k_phi=30.0))
    assert fit.converged, fit.message
    assert np.isnan(fit.std_errors["k_phi"]) and not fit.identifiable["k_phi"]
    assert fit.headline.startswith("FIT CONVERGED, BUT NOT IDENTIFIABLE")
    assert fit.to_dict()["headline"] == fit.headline


def test_max_iterations_stop_is_not_converged_and_bad_options_are_rejected(runs, truth, tmp_path):
    """Items 11, 12: a negative max_iterations was accepted; a max-iterations stop exited 0."""
    with pytest.raises(ValueError, match=r"max_iterations = -1 is outside the allowed range"):
        C.calibrate(runs, params=("k_phi",), max_iterations=-1)
    with pytest.raises(TypeError, match="max_iterations"):
        C.calibrate(runs, params=("k_phi",), max_iterations=2.5)
    fit = C.calibrate(
        runs, params=("k_phi", "n"), initial=ts.replace(truth, k_phi=40.0, n=0.9), max_iterations=1
    )
    assert not fit.converged and fit.headline.startswith("FIT DID NOT CONVERGE")


def test_model_a_runs_make_one_program_in_two_halves(runs, truth):
    """Takeoffs and landings share one program (``either_ground_roll``); 20 runs run as two halves of
    it (every other run), compiled once: each run in exactly one half, the halves' signatures equal."""
    import jax.numpy as jnp

    frame = C.load_measurements(runs)
    assert set(frame["operation"]) == {"takeoff", "landing"}
    groups = C._bekker_groups(frame, None, truth, ("k_phi", "n"), ("log", "logit2"))
    assert len(groups) == 2
    rows = np.sort(np.concatenate([idx for idx, _ in groups]))
    np.testing.assert_array_equal(rows, np.arange(len(frame)))
    (_, first), (_, second) = groups
    assert first.keywords["op"] == "either"
    u = jnp.zeros(2)
    assert C._signature(C._programs(first, u)[0]) == C._signature(C._programs(second, u)[0])
    # the operation column follows the rows: each half's flags are its runs' own
    for idx, fn in groups:
        flags = np.asarray(fn.keywords["cols"][-1])[: len(idx)]
        np.testing.assert_array_equal(flags, (frame["operation"].to_numpy()[idx] == "landing").astype(float))
    few = C._bekker_groups(frame.iloc[:10], None, truth, ("k_phi",), ("log",))
    assert len(few) == 1 and few[0][1].keywords["runs"] == 10
