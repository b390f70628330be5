"""The tiresoil command line and the float32 mode."""

import os
import subprocess
import sys

import pandas as pd
import pytest

from tiresoil_jax.cli import main


def test_help_lists_subcommands(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    for cmd in ("demo", "equilibrium", "soils", "takeoff", "landing", "field"):
        assert cmd in text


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
    want = ts.takeoff_distance(ts.load_aircraft("c130e_reference"), None, 120e3, 2000.0, 60.0)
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


def test_soils_lists_both_models(capsys):
    assert main(["soils"]) == 0
    text = capsys.readouterr().out
    assert "paper_sand" in text and "ci80" in text and "cbr:N" in text
