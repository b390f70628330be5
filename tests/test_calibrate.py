"""Inverse soil calibration: synthetic recovery, uncertainty, identifiability, bad data."""

import time

import numpy as np
import pytest

import tiresoil_jax as ts
from tiresoil_jax import _calibrate as C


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
        fit = C.calibrate(runs, aircraft=same_width, params=("k_phi", "k_c"),
                          initial=ts.replace(truth, k_c=1.0), max_iterations=5)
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
    with pytest.raises(NotImplementedError, match="Model B"):
        C.calibrate(runs, soil_model="viscoelastic")


def test_cli_writes_fit_json_and_plot(runs, tmp_path):
    from tiresoil_jax._cli import main

    path = tmp_path / "runs.csv"
    runs.to_csv(path, index=False)
    out = tmp_path / "fit.json"
    assert main(["calibrate", str(path), "--soil-model", "bekker", "--params", "k_phi,n", "--out", str(out)]) == 0
    import json

    doc = json.loads(out.read_text())
    assert doc["params"]["k_phi"] == pytest.approx(26.0, rel=1e-4)
    assert doc["params"]["n"] == pytest.approx(1.15, rel=1e-4)
    assert len(doc["residuals"]) == len(runs) and doc["converged"]
    assert out.with_suffix(".png").stat().st_size > 5_000
