"""The multi-process path: two local processes with jax.distributed (gloo CPU collectives) run one sweep."""

import json
import os
import pathlib
import socket
import subprocess
import sys

import pandas as pd

import tiresoil_jax as ts

ROOT = pathlib.Path(__file__).resolve().parents[2]
WORKER = pathlib.Path(__file__).with_name("distributed_worker.py")

# Model A and Model B takeoffs: 2 soils x 3 weights x 2 altitudes = 12 cases. (Landings too made it the
# suite's slowest test, 8 min, for nothing the multi-process path does differently.)
CONFIG = {
    "operation": ["takeoff"],
    "gross_weight_lb": {"min": 105000.0, "max": 125000.0, "step": 10000.0},
    "altitude_ft": [0.0, 4000.0],
    "inflation_psi": [70.0],
    "soil": {"bekker": ["paper_sand"], "cbr": [4.0]},
    "run": {"chunk_size": 4},
}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def _run_two_processes(out: pathlib.Path) -> list[str]:
    port = str(_free_port())
    env = {**os.environ, "PYTHONPATH": str(ROOT), "XLA_FLAGS": ""}  # one CPU device per process
    procs = [
        subprocess.Popen(
            [sys.executable, str(WORKER), str(i), port, str(out), json.dumps(CONFIG)],
            env=env,
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
        )
        for i in range(2)
    ]
    logs = []
    for p in procs:
        text, _ = p.communicate(timeout=900)
        logs.append(text.decode())
        assert p.returncode == 0, text.decode()[-3000:]
    return logs


def test_two_process_sweep_equals_the_one_process_sweep_and_writes_each_case_once(tmp_path):
    out = tmp_path / "out"
    logs = _run_two_processes(out)
    assert "process 0: 12 rows" in logs[0] and "process 1: 12 rows" in logs[1]
    manifest = json.loads((out / "manifest.json").read_text())
    assert len(manifest["parts"]) == len(manifest["chunks"]) == 4  # 2 groups of 6 cases, 2 chunks each
    written = ts.read_sweep(out)
    assert sorted(written["case_id"]) == list(range(12))  # each case once
    assert len(list((out / "cases").glob("part-*.parquet"))) == 4
    single = ts.sweep(CONFIG)  # this process alone
    assert (single["status"] == 0).all()
    pd.testing.assert_frame_equal(written, single, check_exact=True)
    for i in range(2):  # every process returns the whole sweep
        pd.testing.assert_frame_equal(pd.read_parquet(f"{out}.process{i}.parquet"), single, check_exact=True)
    # a second two-process run finds the work done and rewrites nothing
    mtimes = {p: p.stat().st_mtime_ns for p in (out / "cases").glob("part-*.parquet")}
    _run_two_processes(out)
    assert {p: p.stat().st_mtime_ns for p in (out / "cases").glob("part-*.parquet")} == mtimes
