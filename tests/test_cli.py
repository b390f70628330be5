"""The tiresoil command line and the float32 mode."""

import os
import subprocess
import sys

import pandas as pd
import pytest

from tiresoil_jax._cli import main


def test_help_lists_subcommands(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    for cmd in ("demo", "equilibrium", "soils"):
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
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True).stdout
    dtype, drag, status = out.split()
    import tiresoil_jax as ts

    ref = ts.tire_equilibrium(ts.Tire(28.0, 20.0, 60.0, 6.0), ts.bekker_soil("paper_sand"), 30000.0, 60.0)
    assert dtype == "float32" and status == "0"
    assert float(drag) == pytest.approx(float(ref.drag_lb), rel=1e-5)
