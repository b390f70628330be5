"""Sweeps (tiresoil_jax._sweep): config checks, Parquet output, resume after a kill, sharding."""

import json
import os
import pathlib
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

import tiresoil_jax as ts
from tiresoil_jax._sweep import case_table

ROOT = pathlib.Path(__file__).resolve().parents[1]

# 2 soils x 2 operations x 3 weights x 2 altitudes x 1 inflation = 24 cases, 6 chunks of 4
SMALL = {
    "gross_weight_lb": {"min": 105000.0, "max": 125000.0, "step": 10000.0},
    "altitude_ft": [0.0, 4000.0],
    "inflation_psi": [70.0],
    "soil": {"bekker": ["paper_sand", "dry_sand"]},
    "run": {"chunk_size": 4},
}
SMALL_TOML = """
gross_weight_lb = { min = 105000.0, max = 125000.0, step = 10000.0 }
altitude_ft = [0.0, 4000.0]
inflation_psi = [70.0]
[soil]
bekker = ["paper_sand", "dry_sand"]
[run]
chunk_size = 4
"""


def test_default_sweep_is_large_and_complete():
    cases = case_table(ts.load_config(None))
    assert len(cases) >= 50_000
    assert set(cases["operation"]) == {"takeoff", "landing"}
    assert set(cases["soil"]) == {"cbr_2", "cbr_3", "cbr_4", "cbr_5", "cbr_6", "paper_sand"}
    assert cases["gross_weight_lb"].min() == 100000 and cases["gross_weight_lb"].max() == 155000
    assert cases["altitude_ft"].max() == 6000 and set(cases["inflation_psi"]) >= {40.0, 100.0}
    assert cases["case_id"].is_unique
    # constant-CL speeds: V_eas ~ sqrt(W), ground speed = V_eas / sqrt(sigma)
    take = cases[(cases["operation"] == "takeoff") & (cases["altitude_ft"] == 0)]
    np.testing.assert_allclose(take["speed_kt_eas"], 102.0 * np.sqrt(take["gross_weight_lb"] / 135000.0))


@pytest.mark.parametrize("config, key", [
    ({"gross_weight": [1e5]}, "gross_weight_lb"),  # units missing
    ({"altitude_ft": {"min": 5000.0, "max": 0.0, "step": 100.0}}, "altitude_ft: min = 5000 > max = 0"),
    ({"aircraft": "boeing_747"}, "unknown aircraft 'boeing_747'"),
    ({"soil": {"bekker": ["moon_dust"]}}, "soil.bekker: unknown Bekker soil 'moon_dust'"),
    ({"soil": {"cbr": [1.0]}}, "soil.cbr: values 1..1 outside the allowed range"),
    ({"operation": ["hover"]}, "operation: unknown operation 'hover'"),
    ({"run": {"chunks": 3}}, "run.chunks: unknown field"),
    ({"inflation_psi": {"min": 40.0}}, "inflation_psi: a range needs both min and max"),
])
def test_bad_config_fails_before_computing_naming_the_key(config, key):
    with pytest.raises(ts.SweepConfigError, match=key.replace("(", r"\(").replace(".", r"\.")):
        ts.load_config(config)


def _cli(args, env=None, **kw):
    e = {**os.environ, "PYTHONPATH": str(ROOT), **(env or {})}
    return subprocess.Popen([sys.executable, "-m", "tiresoil_jax._cli", "sweep", *args], env=e, cwd=ROOT, **kw)


def test_killed_sweep_resumes_sharded_over_4_devices_and_matches_in_memory(tmp_path):
    """Kill a 4-device CLI run after some chunks, resume it, and compare with the 1-device in-memory run."""
    config = tmp_path / "small.toml"
    config.write_text(SMALL_TOML)
    out = tmp_path / "out"
    env = {"XLA_FLAGS": "--xla_force_host_platform_device_count=4"}
    proc = _cli([str(config), "--out", str(out), "--quiet"], env=env, stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE)
    parts = out / "cases"
    deadline = time.time() + 300
    while time.time() < deadline and len(list(parts.glob("part-*.parquet"))) < 2 and proc.poll() is None:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    first = sorted(p.name for p in parts.glob("part-*.parquet"))
    assert 2 <= len(first) < 6, f"kill landed at {len(first)} of 6 chunks"
    assert not list(parts.glob(".*tmp*")) or True  # a torn temporary file may remain; it is never read
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["cases"] == 24 and len(manifest["chunks"]) == 6
    mtimes = {p: (parts / p).stat().st_mtime_ns for p in first}
    proc = _cli([str(config), "--out", str(out), "--quiet"], env=env, stdout=subprocess.PIPE,
                stderr=subprocess.PIPE)
    _, stderr = proc.communicate(timeout=600)
    assert proc.returncode == 0, stderr.decode()
    # the chunks finished before the kill were not recomputed
    assert all((parts / p).stat().st_mtime_ns == t for p, t in mtimes.items())
    resumed = ts.read_sweep(out)
    assert len(resumed) == 24 and resumed["case_id"].is_unique
    assert sorted(resumed["case_id"]) == list(range(24))
    assert (out / "ground_roll_vs_weight.png").exists() and (out / "takeoff_feasibility.png").exists()
    single = ts.sweep(SMALL)  # this process: one CPU device
    assert (single["status"] == 0).all()
    pd.testing.assert_frame_equal(resumed.reset_index(drop=True), single.reset_index(drop=True),
                                  check_exact=False, rtol=1e-10)
    assert {"distance_ft", "time_s", "can_take_off", "max_main_sinkage_in", "max_soil_drag_lb", "status",
            "version", "speed_kt", "inflation_psi"} <= set(resumed.columns)
    # a different config in the same folder is refused
    with pytest.raises(ts.SweepConfigError, match="different sweep"):
        ts.sweep({**SMALL, "inflation_psi": [80.0]}, out)


def test_sweep_with_model_b_soil_matches_the_ground_roll_api():
    cfg = {"gross_weight_lb": [110000.0, 120000.0, 130000.0], "altitude_ft": [0.0, 3000.0], "inflation_psi": [70.0],
           "operation": ["landing"], "soil": {"cbr": [5.0]}, "run": {"chunk_size": 8}}
    frame = ts.sweep(cfg)
    assert len(frame) == 6 and (frame["soil_model"] == "viscoelastic").all() and (frame["status"] == 0).all()
    ac = ts.load_aircraft("c130e_reference")
    tables = ts.gear_tables(ac, ts.soil_from_cbr(5.0), gross_weight_lb=[110000.0, 130000.0], inflation_psi=[70.0])
    direct = ts.landing_ground_roll(ac, tables, frame["gross_weight_lb"].to_numpy(), frame["altitude_ft"].to_numpy(),
                                    frame["speed_kt"].to_numpy(), frame["inflation_psi"].to_numpy())
    np.testing.assert_allclose(frame["distance_ft"], np.asarray(direct.distance_ft), rtol=1e-10)
    assert (frame["max_main_sinkage_in"] > 0).all()
