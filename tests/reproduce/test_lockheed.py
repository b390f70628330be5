"""The paper's tables: the bundled conditions and the no-soil calibration machinery."""

import numpy as np
import pytest

import tiresoil_jax as ts
from tiresoil_jax.reproduce import _lockheed as L


def test_tables_load_and_conditions_sit_in_the_papers_ranges():
    t = L.load_tables()
    assert t.names == ("Light", "Low", "Medium", "Heavy")
    assert 102e3 <= t.takeoff_weight_lb.min() and t.takeoff_weight_lb.max() <= 135e3
    assert 71 <= t.takeoff_speed_kt_eas.min() and t.takeoff_speed_kt_eas.max() <= 102
    assert 99e3 <= t.landing_weight_lb.min() and t.landing_weight_lb.max() <= 136e3
    assert 96 <= t.landing_speed_kt_eas.min() and t.landing_speed_kt_eas.max() <= 108
    np.testing.assert_array_equal(t.paper_no_soil_ft[("takeoff", 0.0)], [435, 690, 1070, 1550])
    # Equivalent airspeed -> ground speed at 4000 ft: V / sqrt(0.8881).
    assert float(L.ground_speed_kt(100.0, 4000.0)) == pytest.approx(100.0 / np.sqrt(0.88809), rel=1e-4)


@pytest.mark.parametrize("operation", ["takeoff", "landing_torque", "landing_friction"])
def test_calibration_recovers_known_parameters(operation):
    # Synthetic "paper" distances from known values; fit from a perturbed start. The friction
    # model's mu_b is the surface's (the paper's sand with its soil forces left out).
    tables = L.load_tables()
    table = "takeoff" if operation == "takeoff" else "landing"
    model = {"landing_torque": 1.0, "landing_friction": 0.0}.get(operation, 1.0)
    truth = ts.replace(ts.load_aircraft("c130e_reference"), torque_braking=model)
    surface = ts.Surface(0.55, 0.45)
    names = L.CALIBRATED[operation]
    synthetic = np.asarray(L.ground_rolls(truth, tables, table, surface=surface).distance_ft)
    paper = dict(tables.paper_no_soil_ft)
    for i, h in enumerate(tables.altitudes_ft):
        paper[(table, h)] = synthetic[i]
    tables = L.Tables(**{**tables.__dict__, "paper_no_soil_ft": paper})

    def value(thing, n):
        return float(
            getattr(surface, n.removeprefix("surface.")) if n.startswith("surface.") else getattr(thing, n)
        )

    start, start_surface = L._with_values(truth, surface, {n: 0.9 * value(truth, n) for n in names})
    _, fitted, residuals = L.calibrate(start, tables, operation, surface=start_surface)
    assert np.abs(residuals).max() < 1e-7
    for n in names:
        assert fitted[n] == pytest.approx(value(truth, n), rel=1e-4), n


def test_reproduce_lockheed_tables_writes_32_cases(tmp_path, capsys):
    from tiresoil_jax.cli import main

    out = tmp_path / "tables.csv"
    assert main(["reproduce", "lockheed-tables", "--out", str(out)]) == 0
    import pandas as pd

    frame = pd.read_csv(out)
    assert list(frame.columns) == L.TABLE_COLUMNS and len(frame) == 32
    assert set(frame.table) == {"takeoff", "landing"} and set(frame.altitude_ft) == {0.0, 4000.0}
    no_soil = frame[~frame.with_soil]
    # The paper's value sits beside every no-soil case, and only there (with-soil values are held back).
    assert (
        no_soil.paper_ground_roll_ft.notna().all()
        and frame[frame.with_soil].paper_ground_roll_ft.isna().all()
    )
    assert sorted(
        no_soil[(no_soil.table == "takeoff") & (no_soil.altitude_ft == 0)].paper_ground_roll_ft
    ) == [435, 690, 1070, 1550]
    assert (frame.ground_roll_ft > 0).all() and np.isfinite(frame.ground_roll_ft).all()
    take = frame[frame.table == "takeoff"].pivot_table(
        index=["altitude_ft", "weight_condition"], columns="with_soil", values="ground_roll_ft"
    )
    assert (take[True] > take[False]).all()  # soil lengthens every takeoff
    assert (tmp_path / "tables.png").stat().st_size > 10_000
    assert "paper_no_soil_ft" in capsys.readouterr().out


def test_stored_calibration_is_what_the_calibration_computes(tmp_path):
    # The bundled numbers come from the documented re-runnable fit, not from a hand edit.
    import tomllib

    _path, fitted, _residuals = L.run_calibration(tmp_path / "cal.toml")
    stored = tomllib.loads((L._data_dir() / L.CALIBRATION_FILE).read_text())
    assert set(fitted) == set(stored) == {"takeoff", "landing_torque", "landing_friction", "surfaces"}
    for operation, values in fitted.items():
        assert set(values) == set(stored[operation])
        for name, value in values.items():
            if operation != "surfaces":
                lo, hi = L.CALIBRATED[operation][name]
                assert lo <= value <= hi
            assert value == pytest.approx(stored[operation][name], rel=1e-6, abs=1e-9), name
    ac = L.calibrated_aircraft()
    assert float(ac.thrust_density_exponent) == pytest.approx(fitted["takeoff"]["thrust_density_exponent"])
    # the reference file's braking model picks the landing fit applied; the other is reachable
    assert float(ac.torque_braking) == 1.0
    assert float(ac.brake_torque_ft_lb) == pytest.approx(fitted["landing_torque"]["brake_torque_ft_lb"])
    fric = L.calibrated_aircraft("friction")
    assert float(fric.torque_braking) == 0.0
    assert float(fric.reverse_thrust_lbf) == pytest.approx(fitted["landing_friction"]["reverse_thrust_lbf"])
    mu = fitted["landing_friction"]["surface.mu_braking"]
    assert float(L.calibrated_surface("friction").mu_braking) == pytest.approx(mu)


def test_bundled_calibrated_aircraft_is_the_reference_with_the_stored_calibration():
    """Issue 21 item 4: one aircraft for the CLI and the API. load_aircraft("c130e_calibrated")
    equals calibrated_aircraft() in every field, and the bundled file is what the calibration
    writes from the current reference file (an edit of either without regenerating it fails here)."""
    import tomllib

    import jax

    a, b = ts.load_aircraft(L.CALIBRATED_AIRCRAFT), L.calibrated_aircraft()
    for name, x, y in zip(a._field_names, jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)):
        assert float(x) == float(y), name
    ref = ts.load_aircraft("c130e_reference")
    assert float(a.brake_torque_ft_lb) != float(ref.brake_torque_ft_lb)  # calibrated
    stored = tomllib.loads((L._data_dir() / L.CALIBRATION_FILE).read_text())
    text = (L._data_dir() / f"{L.CALIBRATED_AIRCRAFT}.toml").read_text()
    assert text == L.calibrated_aircraft_toml(stored)
    assert L.CALIBRATED_AIRCRAFT in ts.bundled_aircraft_names()
    assert ts.load_config({"aircraft": L.CALIBRATED_AIRCRAFT})["aircraft"] == [L.CALIBRATED_AIRCRAFT]
