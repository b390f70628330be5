"""Benchmark: a Model A soil fit to 20 measured ground rolls (the issue's target: under 30 s).

    python -m benchmarks.bench_calibration [--runs 20] [--json FILE]

Synthetic flight tests (15 takeoffs, 5 landings of the reference aircraft) on a
sand with k_phi = 26, n = 1.15; fits of 1, 2 and 3 parameters from another
start. The first fit of each parameter set includes XLA compilation (reported
as is: that is what a user waits for); a second identical fit shows the
optimizer's own time.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import jax

import tiresoil_jax as ts


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--json", default="benchmarks/results/calibration.json")
    args = parser.parse_args(argv)
    truth = ts.replace(ts.bekker_soil("paper_sand"), k_phi=26.0, n=1.15)
    runs = ts.synthetic_measurements(truth, args.runs)
    start = ts.replace(truth, k_phi=40.0, n=0.9, density_slug_ft3=3.0)
    rows = []
    for params in (("k_phi",), ("k_phi", "n"), ("k_phi", "n", "density_slug_ft3")):
        times = []
        for _ in range(2):
            t0 = time.perf_counter()
            fit = ts.calibrate(runs, params=params, initial=start if len(params) > 1 else
                               ts.replace(truth, k_phi=40.0))
            times.append(time.perf_counter() - t0)
        rows.append({"params": list(params), "first_fit_s": times[0], "repeat_fit_s": times[1],
                     "iterations": fit.iterations, "converged": fit.converged,
                     "fitted": fit.params, "std_errors": fit.std_errors})
        print(f"  {','.join(params):28s} first fit {times[0]:6.1f} s (with compile), repeat {times[1]:5.1f} s, "
              f"{fit.iterations} iterations, {fit.params}")
    result = {"benchmark": "calibration", "runs": args.runs, "fits": rows,
              "machine": {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
                          "jax": jax.__version__, "backend": jax.default_backend()}}
    if args.json:
        os.makedirs(os.path.dirname(args.json) or ".", exist_ok=True)
        with open(args.json, "w") as fh:
            json.dump(result, fh, indent=2, default=float)
        print(f"  wrote {args.json}")
    return result


if __name__ == "__main__":
    main()
