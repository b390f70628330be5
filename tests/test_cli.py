"""The tiresoil command line and the float32 mode."""

import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

import tiresoil_jax as ts
from tiresoil_jax.cli import main


def _subcommands():
    from tiresoil_jax.cli import build_parser

    (action,) = [a for a in build_parser()._actions if a.dest == "command"]
    return action.choices  # name -> its parser


def test_help_lists_subcommands(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    for cmd in _subcommands():
        assert f"    {cmd}" in text  # each listed with its one-line help


@pytest.mark.parametrize("command", sorted(_subcommands()))
def test_every_subcommand_help_has_a_description_and_every_option_a_help_text(command, capsys):
    """Issue 21 item 6: subcommands without a description, options without help (--max-iterations)."""
    sub = _subcommands()[command]
    assert sub.description and len(sub.description) > 40, command
    for action in sub._actions:
        assert action.help, f"tiresoil {command} {action.option_strings or action.dest}: no help text"
    with pytest.raises(SystemExit) as exc:
        main([command, "--help"])
    assert exc.value.code == 0 and sub.description.split()[0] in capsys.readouterr().out
    # A vertical load is not a soil property: --load-lb is not filed under the soil options.
    for group in sub._action_groups:
        if group.title == "soil":
            assert all(a.dest != "load_lb" for a in group._group_actions)


def test_field_has_no_single_soil_option_that_it_would_ignore():
    """`tiresoil field --soil cbr:3` was accepted and ignored (the charts take --soils); now it is
    argparse's abbreviation of --soils."""
    from tiresoil_jax.cli import build_parser

    args = build_parser().parse_args(["field", "--soil", "cbr:3"])
    assert args.soils == "cbr:3" and not hasattr(args, "soil")


def test_equilibrium_prints_rounded_values_and_a_named_status(capsys):
    assert main(["equilibrium", "--load-lb", "25000"]) == 0
    text = capsys.readouterr().out
    lines = dict(line.split(None, 1) for line in text.splitlines()[1:])
    assert lines["vertical_lb"] == "25000"  # not 25000.00000000002
    assert lines["status"].startswith("OK") and lines["flattened"] in ("yes", "no")


def test_a_cli_error_does_not_suggest_the_python_only_option(capsys):
    assert main(["equilibrium", "--load-lb", "1e6"]) == 2
    err = capsys.readouterr().err
    assert "exceeds the tire's capacity" in err and "on_error" not in err


def test_aircraft_lists_the_bundled_aircraft_and_the_calibrated_one_loads_by_name(capsys):
    assert main(["aircraft"]) == 0
    text = capsys.readouterr().out
    assert "c130e_reference" in text and "c130e_calibrated" in text and "C-130E-class" in text


def test_demo_writes_table_and_plot(tmp_path, capsys):
    assert main(["demo", "--out", str(tmp_path), "--points", "11", "--max-speed-kt", "150"]) == 0
    frame = pd.read_csv(tmp_path / "model_a_drag_vs_speed.csv")
    assert len(frame) == 11 and (frame.status == 0).all()
    # Self-describing rows: the inputs travel with the outputs.
    assert {"soil", "load_lb", "inflation_psi", "speed_kt", "drag_lb", "sinkage_in"} <= set(frame.columns)
    assert frame.drag_lb.iloc[0] == pytest.approx(1320.0, rel=1e-12)
    assert frame.drag_lb.iloc[-1] == pytest.approx(2640.0, rel=1e-12)
    assert (tmp_path / "model_a_drag_vs_speed.png").stat().st_size > 10_000
    assert "speed_kt" in capsys.readouterr().out


def test_bad_input_exits_with_message(capsys):
    assert main(["equilibrium", "--inflation-psi", "-5"]) == 2
    assert "tire.inflation_psi = -5.0" in capsys.readouterr().err


def test_float32_mode_runs_and_is_close_to_float64():
    code = (
        "import tiresoil_jax as ts\n"
        "e = ts.tire_equilibrium(ts.Tire(28.0, 20.0, 60.0, 6.0), ts.bekker_soil('paper_sand'), 30000.0, 60.0)\n"
        "print(e.drag_lb.dtype, float(e.drag_lb), int(e.status))\n"
    )
    env = dict(os.environ, TIRESOIL_JAX_ENABLE_X64="0")
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    ).stdout
    dtype, drag, status = out.split()
    import tiresoil_jax as ts

    ref = ts.tire_equilibrium(ts.Tire(28.0, 20.0, 60.0, 6.0), ts.bekker_soil("paper_sand"), 30000.0, 60.0)
    assert dtype == "float32" and status == "0"
    assert float(drag) == pytest.approx(float(ref.drag_lb), rel=1e-5)


def test_reproduce_pi_contact_and_drag_sinkage(tmp_path):
    import pandas as pd

    from tiresoil_jax.cli import main

    out = tmp_path / "contact.csv"
    assert main(["reproduce", "pi-contact", "--out", str(out)]) == 0
    frame = pd.read_csv(out)
    assert list(frame.speed_ratio) == [0.02, 0.3, 0.91, 1.0, 1.05, 1.4]
    assert (frame.status == 0).all() and (out.with_suffix(".png")).stat().st_size > 10_000
    out = tmp_path / "ds.csv"
    assert main(["reproduce", "pi-drag-sinkage", "--points", "60", "--out", str(out)]) == 0
    frame = pd.read_csv(out)
    for col in (
        "soil",
        "speed_ratio",
        "speed_kt",
        "drag_ratio",
        "sinkage_ratio",
        "drag_lb",
        "moment_in_lb",
        "sinkage_in",
        "footprint_length_in",
    ):
        assert col in frame.columns
    assert len(frame) == 240 and frame.groupby("soil").size().min() == 60
    assert frame.speed_ratio.min() == 0.02 and abs(frame.speed_ratio.max() - 1.6) < 1e-12


def test_host_devices_uses_the_public_jax_option():
    """Issue 15 item 5: the CLI read jax._src.xla_bridge._backends (private) to split the CPU."""
    import subprocess
    import sys

    code = """
import os, jax
os.environ.pop("XLA_FLAGS", None)
from tiresoil_jax.cli import _host_devices
assert _host_devices(2) == 2
assert len(jax.devices("cpu")) == 2, jax.devices()
assert _host_devices(3) is None  # the backend has started: left as it is
assert len(jax.devices("cpu")) == 2
"""
    env = {k: v for k, v in __import__("os").environ.items() if k != "XLA_FLAGS"}
    env["TIRESOIL_JAX_KEEP_XLA_FLAGS"] = "1"
    run = subprocess.run(
        [sys.executable, "-c", code], check=False, capture_output=True, text=True, timeout=300, env=env
    )
    assert run.returncode == 0, run.stderr[-2000:]


def test_takeoff_and_landing_print_one_case_each_with_units(capsys):
    import tiresoil_jax as ts

    assert main(["takeoff", "--soil", "hard", "--weight-lb", "120000", "--altitude-ft", "2000"]) == 0
    text = capsys.readouterr().out
    # the CLI's default aircraft is the calibrated reference (issue 21 item 4)
    want = ts.takeoff_distance(ts.load_aircraft("c130e_calibrated"), None, 120e3, 2000.0, 60.0)
    assert "distance_ft" in text and "hard runway" in text and f"{float(want.distance_ft):.1f}" in text
    assert main(["landing", "--soil", "hard", "--weight-lb", "120000", "--headwind-kt", "10"]) == 0
    text = capsys.readouterr().out
    assert "10 kt headwind" in text and "touchdown_kt" in text


def test_field_writes_both_charts_and_names_bad_soils(tmp_path, capsys):
    out = tmp_path / "field"
    # One hard-runway curve keeps it quick: the soils' physics is tested in tests/vehicle.
    args = ["field", "--soils", "hard", "--points", "5", "--altitude-ft", "4000", "--out", str(out)]
    assert main(args) == 0
    need = pd.read_csv(out / "field_length_required.csv")
    limit = pd.read_csv(out / "max_takeoff_weight.csv")
    assert len(need) == 5 and len(limit) == 5 and (need.status == 0).all() and (limit.status == 0).all()
    assert (need.field_length_required_ft.diff().dropna() > 0).all()  # heavier: longer
    assert (limit.max_takeoff_weight_lb.diff().dropna() >= 0).all()  # a longer field: heavier
    assert {"field_length", "max_weight"} <= set(limit.limited_by)
    assert (out / "field_chart.png").stat().st_size > 20_000
    capsys.readouterr()
    assert main(["takeoff", "--soil", "cbr:9"]) == 2
    assert "cbr:N with N in [2, 6]" in capsys.readouterr().err
    assert main(["takeoff", "--soil", "peat"]) == 2
    assert "unknown soil 'peat'" in capsys.readouterr().err


def test_bfl_writes_go_and_stop_curves_and_the_balanced_field(tmp_path, capsys):
    out = tmp_path / "bfl"
    # The hard runway keeps it quick: the soils' physics is tested in tests/vehicle/test_enginefail.py.
    args = ["bfl", "--soils", "hard", "--weight-lb", "150000", "--points", "6", "--out", str(out)]
    assert main(args) == 0
    curves = pd.read_csv(out / "go_stop.csv")
    answer = pd.read_csv(out / "balanced_field_length.csv")
    assert len(curves) == 6 and (curves.status == "ok").all() and len(answer) == 1
    assert (curves.go_distance_ft.diff().dropna() < 0).all() and (
        curves.stop_distance_ft.diff().dropna() > 0
    ).all()
    a = answer.iloc[0]
    assert curves.go_distance_ft.min() <= a.balanced_field_length_ft <= curves.stop_distance_ft.max()
    assert a.dominated == "none" and not a.clamped
    assert (out / "balanced_field.png").stat().st_size > 20_000
    assert "balanced_field_length_ft" in capsys.readouterr().out


def test_inflation_writes_the_curve_and_the_optimum(tmp_path, capsys):
    """tiresoil inflation on the paper's sand: the optimum is the curve's lowest feasible pressure
    region (below the first curve point that is OK, the tire overloads), no longer than any point."""
    out = tmp_path / "inflation"
    args = ["inflation", "--soils", "paper_sand", "--weight-lb", "110000", "--points", "8", "--out", str(out)]
    assert main(args) == 0
    curve = pd.read_csv(out / "inflation_curve.csv")
    answer = pd.read_csv(out / "optimal_inflation.csv").iloc[0]
    assert len(curve) == 8 and answer.status == "ok" and answer.limited_by == "deflection"
    ok = curve[curve.status == "ok"]
    assert (curve.status != "ok").any() and (ok.takeoff_distance.diff().dropna() > 0).all()
    assert (
        curve.inflation_psi[curve.status != "ok"].max()
        < answer.optimal_inflation_psi
        < ok.inflation_psi.min()
    )
    assert answer.optimum < ok.takeoff_distance.min() and answer.gain > 0
    assert (out / "inflation.png").stat().st_size > 20_000
    assert "optimal_inflation_psi" in capsys.readouterr().out


def _risk_reference(dist):
    """propagate's Monte Carlo of the risk tests' curve: 3 weights, 3,000 ft, 64 samples."""
    return ts.propagate(
        "distance",
        dist,
        aircraft=ts.load_aircraft("c130e_calibrated"),
        gross_weight_lb=np.array([110e3, 130e3, 150e3]),
        altitude_ft=0.0,
        inflation_psi=60.0,
        field_length_ft=3000.0,
        samples=64,
    )


def test_risk_writes_the_probability_curve_and_the_weight_at_confidence(tmp_path, capsys):
    """tiresoil risk on the paper's sand: the curve is propagate's Monte Carlo (same samples), P(fits)
    falls with weight, and the weight that fits with 90 % confidence lies where the curve crosses 0.9
    (between the weights it brackets) and below the median soil's maximum weight."""
    out = tmp_path / "risk"
    args = ["risk", "--soils", "paper_sand", "--std", "k_phi=4,n=0.05", "--field-ft", "3000"]
    args += ["--min-weight-lb", "110000", "--max-weight-lb", "150000", "--points", "3", "--samples", "64"]
    assert main([*args, "--out", str(out)]) == 0
    curve = pd.read_csv(out / "risk_curve.csv")
    answer = pd.read_csv(out / "weight_at_confidence.csv").iloc[0]
    mc = _risk_reference(
        ts.SoilDistribution.from_std(ts.bekker_soil("paper_sand"), {"k_phi": 4.0, "n": 0.05})
    )
    np.testing.assert_array_equal(curve.p_fits, mc.p_fits)
    np.testing.assert_array_equal(curve.median_soil_distance_ft, mc.deterministic)
    assert (curve.p_fits.diff().dropna() <= 0).all() and curve.p_fits.iloc[0] == 1.0
    assert curve.p_fits.iloc[-1] == 0.0 and (curve.status == "ok").all()
    assert 110e3 < answer.weight_at_confidence_lb < answer.median_soil_max_weight_lb < 150e3
    assert answer.status == "ok" and (out / "risk.png").stat().st_size > 20_000
    assert "weight_at_confidence_lb" in capsys.readouterr().out
    assert main(["risk", "--soils", "paper_sand", "--std", "k_phi:4", "--out", str(out)]) == 2
    assert "write field=std" in capsys.readouterr().err
    assert main(["risk", "--soils", "paper_sand", "--std", "k_c=10%", "--out", str(out)]) == 2
    assert "soil.k_c = 0.0 cannot scatter" in capsys.readouterr().err


def test_risk_on_model_b_readings_is_propagate_on_them(tmp_path, capsys):
    """tiresoil risk --cbr-readings: one Model B curve, the same as propagate on the readings'
    distribution; bad readings and Model B soils with --std are refused by name (exit 2)."""
    out = tmp_path / "risk_b"
    readings = [3.3, 3.35, 3.4, 3.45, 3.5]
    args = ["risk", "--cbr-readings", ",".join(map(str, readings)), "--of", "mean", "--field-ft", "3000"]
    args += ["--min-weight-lb", "110000", "--max-weight-lb", "150000", "--points", "3", "--samples", "64"]
    assert main([*args, "--no-weight-at-confidence", "--out", str(out)]) == 0
    curve = pd.read_csv(out / "risk_curve.csv")
    mc = _risk_reference(ts.SoilDistribution.from_readings(cbr=readings, of="mean"))
    np.testing.assert_array_equal(curve.p_fits, mc.p_fits)
    np.testing.assert_array_equal(curve.p90_distance_ft, mc.percentiles[90.0])
    assert list(curve.soil.unique()) == ["CBR readings (Model B)"] and (curve.status == "ok").all()
    assert "5 readings, scatter of the mean" in capsys.readouterr().out
    for bad, message in (
        (["--cbr-readings", "3,wet"], "--cbr-readings: 'wet' is not a number"),
        (["--cbr-readings", "3,8"], "cbr[1] = 8 is outside CBR [2, 6]"),
        (["--ci-readings", "120"], "at least 2 readings"),
        (["--cbr-readings", "3,3.5", "--ci-readings", "120,130"], "not both"),
        (["--soils", "cbr:3"], "--cbr-readings 2.8,3.4"),
    ):
        assert main(["risk", *bad, "--out", str(out)]) == 2
        assert message in capsys.readouterr().err


def test_soils_lists_both_models(capsys):
    assert main(["soils"]) == 0
    text = capsys.readouterr().out
    assert "paper_sand" in text and "ci80" in text and "cbr:N" in text
    # the column names are the parameter fields' own (density_slug_ft3, not rho)
    assert "density_slug_ft3" in text and "rho" not in text and "thickness_in" in text
