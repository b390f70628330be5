"""Sweep scaling: cases/s against the case count (1e3 .. 1e5, or 1e6 with --max 1e6) and 1 vs 2 cores.

    python -m benchmarks.sweep_scaling [--max 100000] [--json PATH]

Model B takeoffs on one CBR soil (the sweep's dominant kind of case), warm (after one
compiling run); the core count is set with ``taskset`` on a child process (Linux).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time

import tiresoil_jax as ts


def config(cases: int) -> dict:
    # 10 altitudes x 4 inflations x n weights
    n = max(1, round(cases / 40))
    return {
        "operation": ["takeoff"],
        "gross_weight_lb": {"min": 100000.0, "max": 155000.0, "num": n},
        "altitude_ft": {"min": 0.0, "max": 6000.0, "num": 10},
        "inflation_psi": [70.0, 80.0, 90.0, 100.0],
        "soil": {"cbr": [5.0]},
        "run": {"chunk_size": 1000},
    }  # one chunk shape for every size


def timed(cases: int) -> tuple[int, float]:
    t0 = time.perf_counter()
    frame = ts.sweep(config(cases))
    return len(frame), time.perf_counter() - t0


def inner(cases: int) -> None:
    timed(1000)  # compile the chunk shape and the tables
    n, dt = timed(cases)
    print(json.dumps({"cases": n, "s": dt, "cases_per_s": n / dt}))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--max", type=float, default=1e5)
    ap.add_argument("--json", default=None)
    ap.add_argument("--inner", type=int, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.inner:
        inner(args.inner)
        return 0
    rows = {"by_cases": [], "by_cores": []}
    _, first = timed(1000)
    rows["first_run_with_compile_s"] = first
    size = 1000
    while size <= args.max:
        n, dt = timed(size)
        rows["by_cases"].append({"cases": n, "s": dt, "cases_per_s": n / dt})
        print(f"{n:>9,d} cases  {dt:8.2f} s  {n / dt:9,.0f} cases/s", flush=True)
        size *= 10
    if shutil.which("taskset"):
        for cpus in ("0", "0,1"):
            env = {**os.environ, "PYTHONPATH": os.getcwd()}
            out = subprocess.run(
                ["taskset", "-c", cpus, sys.executable, "-m", "benchmarks.sweep_scaling", "--inner", "24000"],
                capture_output=True,
                text=True,
                env=env,
                check=True,
            )
            r = json.loads(out.stdout.strip().splitlines()[-1]) | {"cpus": cpus}
            rows["by_cores"].append(r)
            print(f"cpus {cpus:>4}: {r['cases']:,d} cases {r['cases_per_s']:,.0f} cases/s", flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
