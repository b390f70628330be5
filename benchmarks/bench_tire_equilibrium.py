"""Benchmark: Model A tire equilibria per second, JAX (batched) vs the plain SciPy loop.

    python -m benchmarks.bench_tire_equilibrium [--cases 100000] [--baseline-cases 40] [--json FILE]

Both run in this process on the same random valid cases (float64). The SciPy
loop is timed on a subsample and its rate per case reported; the ratio is
JAX cases/s over SciPy cases/s.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import jax
import jax.numpy as jnp
import numpy as np

import tiresoil_jax as ts
from benchmarks import reference as ref


def random_cases(count: int, seed: int = 0) -> np.ndarray:
    """Columns: load, speed, r, b, p_i, p_c, k_c, k_phi, n, rho; all valid and within capacity."""
    rng = np.random.default_rng(seed)
    r = rng.uniform(15, 30, count)
    b = rng.uniform(8, 22, count)
    p_i = rng.uniform(30, 120, count)
    p_c = rng.uniform(0, 12, count)
    k_c = rng.uniform(0, 5, count)
    n = rng.uniform(0.3, 1.9, count)
    P = p_i + p_c
    # k such that Z0 stays in 0.5..5 in (a soft-to-firm soil for every tire).
    z0 = rng.uniform(0.5, 5.0, count)
    k_phi = np.maximum(P / z0**n - k_c / b, 1.0)
    rho = rng.uniform(1.5, 4.0, count)
    load = rng.uniform(0.02, 0.5, count) * 2 * P * r * b * 0.6
    speed = rng.uniform(0, 150, count)
    return np.stack([load, speed, r, b, p_i, p_c, k_c, k_phi, n, rho], axis=1)


def run_jax(cases: np.ndarray):
    x = jnp.asarray(cases)
    tire = ts.Tire(x[:, 2], x[:, 3], x[:, 4], x[:, 5])
    soil = ts.BekkerSoil(x[:, 6], x[:, 7], x[:, 8], x[:, 9])
    return ts.tire_equilibrium(tire, soil, x[:, 0], x[:, 1], on_error="status")


def run_scipy(cases: np.ndarray):
    out = []
    for load, v, r, b, p_i, p_c, k_c, k_phi, n, rho in cases:
        out.append(ref.equilibrium(r, b, p_i, p_c, k_c, k_phi, n, rho, load, v))
    return out


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=100_000)
    parser.add_argument("--baseline-cases", type=int, default=40)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", default="benchmarks/results/tire_equilibrium.json")
    args = parser.parse_args(argv)

    cases = random_cases(args.cases)
    t0 = time.perf_counter()
    first = run_jax(cases)
    jax.block_until_ready(first)
    first_call_s = time.perf_counter() - t0
    times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(run_jax(cases))
        times.append(time.perf_counter() - t0)
    run_s = min(times)
    ok = int(jnp.sum(first.status == 0))

    sub = cases[: args.baseline_cases]
    t0 = time.perf_counter()
    base = run_scipy(sub)
    scipy_s = time.perf_counter() - t0
    scipy_rate = len(sub) / scipy_s
    # Agreement of the two on the subsample (drag, relative).
    drag = np.asarray(first.drag_lb[: len(sub)])
    want = np.array([b["drag_lb"] if b else np.nan for b in base])
    agree = float(np.nanmax(np.abs(drag - want) / np.maximum(np.abs(want), 1e-300)))

    result = {
        "benchmark": "tire_equilibrium",
        "cases": args.cases,
        "cases_ok": ok,
        "dtype": str(first.drag_lb.dtype),
        "jax_compile_plus_first_run_s": first_call_s,
        "jax_run_s": run_s,
        "jax_cases_per_s": args.cases / run_s,
        "scipy_cases": len(sub),
        "scipy_cases_per_s": scipy_rate,
        "speedup_vs_scipy": (args.cases / run_s) / scipy_rate,
        "max_rel_drag_difference_vs_scipy": agree,
        "machine": {
            "cpu": platform.processor() or platform.machine(),
            "cores": os.cpu_count(),
            "jax": jax.__version__,
            "backend": jax.default_backend(),
            "devices": [str(d) for d in jax.devices()],
        },
    }
    print(f"tire_equilibrium: {args.cases} cases ({ok} ok), {result['dtype']}, backend {jax.default_backend()}")
    print(f"  JAX   compile+first run {first_call_s:8.2f} s; run {run_s:8.3f} s -> {result['jax_cases_per_s']:12.4g} cases/s")
    print(f"  SciPy loop ({len(sub)} cases) {scipy_s:8.2f} s -> {scipy_rate:12.4g} cases/s")
    print(f"  speed-up {result['speedup_vs_scipy']:.4g} x; max rel. drag difference {agree:.2e}")
    if args.json:
        os.makedirs(os.path.dirname(args.json) or ".", exist_ok=True)
        with open(args.json, "w") as fh:
            json.dump(result, fh, indent=2)
        print(f"  wrote {args.json}")
    return result


if __name__ == "__main__":
    main()
