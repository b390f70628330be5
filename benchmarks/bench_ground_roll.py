"""Benchmark: takeoff (and landing) ground rolls per second on the paper's sand, JAX vs plain SciPy.

    python -m benchmarks.bench_ground_roll [--cases 10000] [--baseline-cases 2] [--json FILE]

Random cases (gross weight 100,000-155,000 lb, altitude 0-6000 ft, lift-off
80-105 kt, inflation 40-100 psi) on the paper's sand, bundled reference
aircraft, as one batched call; the SciPy loop of ``reference_groundroll.py``
runs the first few of the same cases in this process. Compile time is reported
separately; the run time is the best of the repeats.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import time

import jax
import numpy as np

import tiresoil_jax as ts
from benchmarks import reference_groundroll as refgr


def random_cases(count: int, seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    return {
        "gross_weight_lb": rng.uniform(100e3, 155e3, count),
        "altitude_ft": rng.uniform(0.0, 6000.0, count),
        "speed_kt": rng.uniform(80.0, 105.0, count),
        "inflation_psi": rng.uniform(40.0, 100.0, count),
    }


def _time(fn, repeats):
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn())
    first = time.perf_counter() - t0
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        best = min(best, time.perf_counter() - t0)
    return out, first - best, best


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=10_000)
    parser.add_argument("--baseline-cases", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--json", default="benchmarks/results/ground_roll.json")
    args = parser.parse_args(argv)

    ac = ts.load_aircraft("c130e_reference")
    sand = ts.bekker_soil("paper_sand")
    c = random_cases(args.cases)
    inputs = (c["gross_weight_lb"], c["altitude_ft"], c["speed_kt"], c["inflation_psi"])
    rows = {}
    for label, fn, nodes in (("takeoff", ts.takeoff_ground_roll, ts._groundroll.SPEED_NODES),
                             ("takeoff_13_nodes", ts.takeoff_ground_roll, 13),
                             ("landing", ts.landing_ground_roll, ts._groundroll.SPEED_NODES)):
        out, compile_s, run_s = _time(lambda fn=fn, nodes=nodes: fn(ac, sand, *inputs, speed_nodes=nodes,
                                                                     on_error="status"), args.repeats)
        rows[label] = {"speed_nodes": nodes, "compile_s": compile_s, "run_s": run_s,
                       "rolls_per_s": args.cases / run_s, "status_ok": int(np.sum(np.asarray(out.status) == 0)),
                       "can_take_off": int(np.sum(np.asarray(out.can_take_off)))}
        if label == "takeoff":
            jax_distance = np.asarray(out.distance_ft)

    ac_dict = {f.name: float(getattr(ac, f.name)) for f in dataclasses.fields(ac)}
    soil_dict = {f: float(getattr(sand, f)) for f in ("k_c", "k_phi", "n", "density_slug_ft3")}
    t0 = time.perf_counter()
    base = [refgr.takeoff_distance_ft(ac_dict, soil_dict, *(float(x[i]) for x in inputs))
            for i in range(args.baseline_cases)]
    scipy_s = time.perf_counter() - t0
    scipy_rate = args.baseline_cases / scipy_s
    diff = float(np.max(np.abs(jax_distance[: args.baseline_cases] / np.array(base) - 1)))

    result = {
        "benchmark": "ground_roll",
        "cases": args.cases,
        "jax": rows,
        "scipy_takeoff_cases": args.baseline_cases,
        "scipy_takeoff_rolls_per_s": scipy_rate,
        "speedup_takeoff_vs_scipy": rows["takeoff"]["rolls_per_s"] / scipy_rate,
        "max_rel_distance_difference_vs_scipy": diff,
        "machine": {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
                    "jax": jax.__version__, "backend": jax.default_backend(),
                    "dtype": str(jax_distance.dtype)},
    }
    print(f"ground_roll: {args.cases} cases on paper_sand, backend {jax.default_backend()}, {jax_distance.dtype}")
    for label, row in rows.items():
        print(f"  JAX {label:17s} nodes {row['speed_nodes']:3d}: compile {row['compile_s']:6.1f} s, run "
              f"{row['run_s']:7.2f} s -> {row['rolls_per_s']:9.4g} rolls/s ({row['status_ok']} ok, "
              f"{row['can_take_off']} can take off)")
    print(f"  SciPy takeoff ({args.baseline_cases} cases) {scipy_s:7.1f} s -> {scipy_rate:9.4g} rolls/s; "
          f"speed-up {result['speedup_takeoff_vs_scipy']:.4g} x; max rel. distance difference {diff:.2e}")
    if args.json:
        os.makedirs(os.path.dirname(args.json) or ".", exist_ok=True)
        with open(args.json, "w") as fh:
            json.dump(result, fh, indent=2)
        print(f"  wrote {args.json}")
    return result


if __name__ == "__main__":
    main()
