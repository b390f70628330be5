"""The benchmark suite: throughput, compile time, memory and FLOP/s of each kernel, against a
plain NumPy/SciPy implementation of the same equations run in the same process.

    python -m benchmarks [--quick] [--only NAME[,NAME]] [--json FILE] [--check REFERENCE.json]

Every benchmark returns one row (a dict). The ratio column is JAX cases/s over
baseline cases/s on the same cases; ``--check`` compares ratios (not absolute
times: machines are noisy) with a committed reference and fails when one drops
by more than 30 %.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import os
import pathlib
import platform
import time

import jax
import jax.numpy as jnp
import numpy as np

import tiresoil_jax as ts
from benchmarks import reference as ref
from benchmarks import reference_groundroll as refgr
from benchmarks.flops import executed_costs

#: A ratio may fall to this fraction of the reference before --check fails.
REGRESSION_FLOOR = 0.7
#: Count the executed work of loop kernels (benchmarks/flops.py): 20-60 s of interpretation per
#: kernel, so on in full mode and off in --quick unless --count-flops asks for it.
COUNT_LOOPS = [True]


@functools.cache
def machine() -> dict:
    """CPU model, cores, clock, a peak double-precision FLOP/s estimate, JAX version and backend."""
    model, mhz, flags = platform.processor() or platform.machine(), None, ""
    try:
        text = pathlib.Path("/proc/cpuinfo").read_text()
        for line in text.splitlines():
            key, _, value = line.partition(":")
            key, value = key.strip(), value.strip()
            if key == "model name" and model in ("", platform.machine(), platform.processor()):
                model = value
            elif key == "cpu MHz" and mhz is None:
                mhz = float(value)
            elif key == "flags" and not flags:
                flags = value
    except OSError:
        pass
    cores = os.cpu_count() or 1
    # FP64 FLOPs per cycle per core: 2 FMA units x lanes x 2 (AVX-512: 8 lanes, AVX2: 4, else SSE2: 2).
    lanes = 8 if "avx512f" in flags.split() else 4 if "avx2" in flags.split() else 2
    peak = cores * (mhz or 0.0) * 1e6 * 2 * lanes * 2 if mhz else None
    return {
        "cpu": model,
        "cores": cores,
        "cpu_mhz": mhz,
        "peak_fp64_flops_estimate": peak,
        "jax": jax.__version__,
        "backend": jax.default_backend(),
        "devices": [str(d) for d in jax.devices()],
        "dtype": "float64" if jax.config.jax_enable_x64 else "float32",
    }


def _costs(compiled) -> dict:
    ca = compiled.cost_analysis()
    ca = ca[0] if isinstance(ca, list) else ca
    mem = compiled.memory_analysis()
    peak = None
    if mem is not None:
        peak = int(mem.argument_size_in_bytes + mem.output_size_in_bytes + mem.temp_size_in_bytes)
    return {
        "xla_flops": float(ca.get("flops", 0.0)),
        "xla_transcendentals": float(ca.get("transcendentals", 0.0)),
        "peak_memory_bytes": peak,
    }


def _timed(jitted, args, repeats, kwargs=None, count_loops=False):
    """(output, compile_s, best run_s, cost dict) of a jitted function on args.

    ``count_loops``: also count the work executed with every loop's real trip count
    (``benchmarks.flops``: the jaxpr interpreted on these arguments, untimed).
    """
    kwargs = kwargs or {}
    t0 = time.perf_counter()
    compiled = jitted.lower(*args, **kwargs).compile()
    compile_s = time.perf_counter() - t0
    out = jax.block_until_ready(compiled(*args))
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        best = min(best, time.perf_counter() - t0)
    _LAST_JAX[0] = lambda: jax.block_until_ready(compiled(*args))
    costs = _costs(compiled)
    if count_loops and COUNT_LOOPS[0]:
        t0 = time.perf_counter()
        costs.update(executed_costs(jitted, *args, **kwargs))
        costs["count_s"] = time.perf_counter() - t0
    return out, compile_s, best, costs


# The last compiled JAX call, re-timed between baseline chunks (see _baseline).
_LAST_JAX = [None]


def _baseline(fn, items, chunks=3):
    """(outputs, seconds per item of the fastest chunk, best JAX re-run time).

    The baseline runs in ``chunks`` equal chunks, each followed by a re-run of the
    last timed JAX call: both sides take their best over the same stretch of
    time, so a slow spell of a shared machine moves both and the ratio holds.
    """
    items = list(items)
    size = max(len(items) // chunks, 1)
    outs, best, best_jax = [], np.inf, np.inf
    for start in range(0, size * chunks, size):
        part = items[start : start + size]
        if not part:
            break
        t0 = time.perf_counter()
        outs.extend(fn(x) for x in part)
        best = min(best, (time.perf_counter() - t0) / len(part))
        t0 = time.perf_counter()
        _LAST_JAX[0]()
        best_jax = min(best_jax, time.perf_counter() - t0)
    return outs, best, best_jax


def _row(
    name,
    cases,
    compile_s,
    run_s,
    costs,
    baseline_cases=None,
    baseline_s=None,
    agreement=None,
    loop_free=False,
    note="",
):
    rate = cases / run_s
    row = {"name": name, "cases": cases, "compile_s": compile_s, "run_s": run_s, "cases_per_s": rate, **costs}
    if baseline_s is not None:
        row["baseline_cases"] = baseline_cases
        row["baseline_cases_per_s"] = baseline_cases / baseline_s
        row["ratio_vs_baseline"] = rate / row["baseline_cases_per_s"]
    row["agreement"] = agreement
    # XLA counts a while-loop body once: its FLOP/s are right only for loop-free kernels. Loop
    # kernels get the executed count (every trip counted, benchmarks.flops) where it was taken.
    counted = "executed_flops" in costs
    flops = costs["executed_flops"] if counted else costs.get("xla_flops")
    trans = costs["executed_transcendentals"] if counted else costs.get("xla_transcendentals")
    row["flops_exact"] = loop_free or counted
    row["achieved_flops_per_s"] = flops / run_s if flops else None
    row["achieved_transcendentals_per_s"] = trans / run_s if trans else None
    peak = machine()["peak_fp64_flops_estimate"] if jax.default_backend() == "cpu" else None
    row["fraction_of_peak"] = (
        row["achieved_flops_per_s"] / peak if peak and row["achieved_flops_per_s"] else None
    )
    row["note"] = note
    return row


# --- Model A --------------------------------------------------------------------------------


def bench_bekker_integral(quick: bool) -> dict:
    n_cases = 1_000_000
    rng = np.random.default_rng(0)
    theta, dtheta, n = (
        rng.uniform(0, 0.6, n_cases),
        rng.uniform(0.01, 0.8, n_cases),
        rng.uniform(0.2, 1.9, n_cases),
    )
    f = jax.jit(ts.bekker_integral)
    out, c_s, r_s, costs = _timed(f, (jnp.asarray(theta), jnp.asarray(dtheta), jnp.asarray(n)), 5)
    # Baseline: vectorised NumPy Gauss-Legendre would be this same algorithm; what a user writes
    # with SciPy is QUADPACK with the algebraic end-point weight, one case at a time.
    m = 3000
    want, per, r_again = _baseline(
        lambda i: ref.bekker_integral(theta[i], dtheta[i], n[i]), range(m), chunks=5
    )
    b_s, r_s = per * m, min(r_s, r_again)
    agree = float(np.max(np.abs(np.asarray(out[:m]) / np.array(want) - 1)))
    return _row(
        "bekker_integral",
        n_cases,
        c_s,
        r_s,
        costs,
        m,
        b_s,
        agree,
        loop_free=True,
        note="baseline: scipy.integrate.quad (algebraic weight) per case",
    )


def _force_cases(count):
    rng = np.random.default_rng(1)
    theta = rng.uniform(0.0, 0.5, count)
    dtheta = rng.uniform(0.05, 0.5, count)
    speed = rng.uniform(0.0, 150.0, count)
    return theta, dtheta, speed


def bench_soil_forces(quick: bool) -> dict:
    n_cases = 50_000 if quick else 500_000
    tire = ts.Tire(28.0, 20.0, 60.0, 6.0)
    sand = ts.bekker_soil("paper_sand")
    theta, dtheta, speed = _force_cases(n_cases)

    def forces(v, th, dth):
        out = ts.soil_forces(tire, sand, v, th, dth)
        return out.drag_lb, out.vertical_lb

    args = tuple(jnp.asarray(x) for x in (speed, theta, dtheta))
    out, c_s, r_s, costs = _timed(jax.jit(forces), args, 5)
    m = 1000
    rho = float(sand.density_slug_ft3)
    want, per, r_again = _baseline(
        lambda i: ref.forces(28.0, 20.0, 60.0, 6.0, 0.0, 33.0, 1.0, rho, speed[i], theta[i], dtheta[i]),
        range(m),
        chunks=5,
    )
    b_s, r_s = per * m, min(r_s, r_again)
    agree = float(
        np.max(
            np.abs(np.asarray(out[0][:m]) - np.array([w[0] for w in want]))
            / np.maximum(np.abs([w[0] for w in want]), 1.0)
        )
    )
    return _row(
        "soil_forces",
        n_cases,
        c_s,
        r_s,
        costs,
        m,
        b_s,
        agree,
        loop_free=True,
        note="capped Model A forces of given states; baseline: QUADPACK on min(p, P) per case",
    )


def bench_tire_equilibrium(quick: bool) -> dict:
    from benchmarks.cases import random_tire_cases

    n_cases = 20_000 if quick else 100_000
    cases = random_tire_cases(n_cases)
    x = jnp.asarray(cases)
    tire = ts.Tire(x[:, 2], x[:, 3], x[:, 4], x[:, 5])
    soil = ts.BekkerSoil(x[:, 6], x[:, 7], x[:, 8], x[:, 9])
    from tiresoil_jax.model_a._equilibrium import _equilibrium_batched, _leaves

    leaves = _leaves(tire, soil, x[:, 0], x[:, 1])
    out, c_s, r_s, costs = _timed(_equilibrium_batched, (leaves,), 5, count_loops=True)
    m = 30 if quick else 60

    def scipy_case(c):
        load, v, r, b, p_i, p_c, k_c, k_phi, n, rho = c
        return ref.equilibrium(r, b, p_i, p_c, k_c, k_phi, n, rho, load, v)

    base, per, r_again = _baseline(scipy_case, cases[:m], chunks=5)
    b_s, r_s = per * m, min(r_s, r_again)
    want = np.array([b_["drag_lb"] if b_ else np.nan for b_ in base])
    agree = float(np.nanmax(np.abs(np.asarray(out.drag_lb[:m]) - want) / np.maximum(np.abs(want), 1e-300)))
    return _row(
        "tire_equilibrium",
        n_cases,
        c_s,
        r_s,
        costs,
        m,
        b_s,
        agree,
        note="random tires/soils/loads/speeds; baseline: brentq on QUADPACK forces per case",
    )


# --- ground rolls ---------------------------------------------------------------------------


def _roll_cases(count, seed=0):
    rng = np.random.default_rng(seed)
    return (
        rng.uniform(100e3, 155e3, count),
        rng.uniform(0.0, 6000.0, count),
        rng.uniform(80.0, 105.0, count),
        rng.uniform(40.0, 100.0, count),
    )


def _roll(landing: bool, quick: bool) -> dict:
    from tiresoil_jax.vehicle._groundroll import LAG_STEPS, SPEED_NODES, _ground_roll_batched

    n_cases = 1024 if quick else 10_000
    ac = ts.load_aircraft("c130e_reference")
    sand = ts.bekker_soil("paper_sand")
    w, h, v, p = _roll_cases(n_cases)
    if landing:
        v = v + 5.0
    as_array = lambda t: jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=float), t)
    names = ("gross_weight_lb", "altitude_ft", "speed_kt", "inflation_psi", "slope_pct")
    args = (
        as_array(ac),
        as_array(sand),
        {k: jnp.asarray(x) for k, x in zip(names, (w, h, v, p, np.zeros(n_cases)))},
    )
    kw = {"landing": landing, "all_main": True, "speed_nodes": SPEED_NODES, "lag_steps": LAG_STEPS}
    out, c_s, r_s, costs = _timed(_ground_roll_batched, args, 3, kw, count_loops=True)
    name = "landing_ground_roll" if landing else "takeoff_ground_roll"
    if landing and quick:  # one SciPy landing takes 30-40 s: full mode only
        return _row(
            name,
            n_cases,
            c_s,
            r_s,
            costs,
            note="paper's sand, random weight/altitude/speed/inflation; SciPy baseline in full mode only",
        )
    m = 1 if landing else 2 if quick else 3
    ac_dict = {f.name: float(getattr(ac, f.name)) for f in dataclasses.fields(ac)}
    soil = {f: float(getattr(sand, f)) for f in ("k_c", "k_phi", "n", "density_slug_ft3")}
    scipy_roll = refgr.landing_distance_ft if landing else refgr.takeoff_distance_ft
    want, per, r_again = _baseline(
        lambda i: scipy_roll(ac_dict, soil, w[i], h[i], v[i], p[i]), range(m), chunks=m
    )
    want, b_s, r_s = np.array(want), per * m, min(r_s, r_again)
    agree = float(np.max(np.abs(np.asarray(out.distance_ft[:m]) / want - 1)))
    return _row(
        name,
        n_cases,
        c_s,
        r_s,
        costs,
        m,
        b_s,
        agree,
        note="paper's sand; baseline: brentq moment balance + QUADPACK tires + 16-point Gauss in speed"
        + (" (lags by solve_ivp)" if landing else ""),
    )


def bench_takeoff(quick: bool) -> dict:
    return _roll(False, quick)


def bench_landing(quick: bool) -> dict:
    return _roll(True, quick)


# --- field performance ----------------------------------------------------------------------


def _field_inputs(n_cases):
    w, h, _v, p = _roll_cases(n_cases)
    return {k: jnp.asarray(x) for k, x in zip(("gross_weight_lb", "altitude_ft", "inflation_psi"), (w, h, p))}


def bench_takeoff_distance(quick: bool) -> dict:
    """Takeoff to the 50-ft screen on the paper's sand, timed beside the ground roll of the same cases
    (the same lift-off speeds): the airborne closed forms should add under 10 %."""
    from tiresoil_jax.vehicle._fielddist import distance_batched
    from tiresoil_jax.vehicle._groundroll import LAG_STEPS, SPEED_NODES, _ground_roll_batched

    n_cases = 1024 if quick else 10_000
    ac, sand = ts.load_aircraft("c130e_reference"), ts.bekker_soil("paper_sand")
    as_array = lambda t: jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=float), t)
    x = _field_inputs(n_cases)
    kw = {"landing": False, "all_main": True, "speed_nodes": SPEED_NODES, "lag_steps": LAG_STEPS}
    out, c_s, r_s, costs = _timed(distance_batched, (as_array(ac), as_array(sand), x), 3, kw)
    roll_inputs = {**{k: x[k] for k in ("gross_weight_lb", "altitude_ft", "inflation_psi")}}
    roll_inputs["speed_kt"] = out.liftoff_speed_kt
    _, rc_s, rr_s, _ = _timed(_ground_roll_batched, (as_array(ac), as_array(sand), roll_inputs), 3, kw)
    row = _row(
        "takeoff_distance",
        n_cases,
        c_s,
        r_s,
        costs,
        note=f"paper's sand, to 50 ft; {r_s / rr_s:.3f}x the ground roll's run time on the same cases "
        f"(target <= 1.10; roll {rr_s:.3f} s, compile {rc_s:.1f} s); "
        f"{int(jnp.sum(out.status == 0))} of {n_cases} OK",
    )
    row["cost_vs_ground_roll"] = r_s / rr_s
    return row


def bench_balanced_field_length(quick: bool) -> dict:
    """Balanced field lengths on the paper's sand (issue 19 target: 10^4 under 30 s after compile).
    Full mode only: the three-sweep program compiles in about 30-40 s, which the CI run skips."""
    from tiresoil_jax.vehicle._enginefail import engine_failure_batched
    from tiresoil_jax.vehicle._groundroll import SPEED_NODES

    if quick:
        return {"name": "balanced_field_length", "skipped": "full mode only (compile about 30-40 s)"}
    n_cases = 10_000
    ac, sand = ts.load_aircraft("c130e_calibrated"), ts.bekker_soil("paper_sand")
    as_array = lambda t: jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=float), t)
    x = _field_inputs(n_cases)
    kw = {"mode": "bfl", "all_main": True, "speed_nodes": SPEED_NODES}
    out, c_s, r_s, costs = _timed(engine_failure_batched, (as_array(ac), as_array(sand), x), 3, kw)
    ok = out.status == 0
    return _row(
        "balanced_field_length",
        n_cases,
        c_s,
        r_s,
        costs,
        note=f"paper's sand, calibrated C-130E, random weight/altitude/inflation; {int(jnp.sum(ok))} of "
        f"{n_cases} OK, {int(jnp.sum(ok & out.clamped))} with V1 clamped; 3 x {SPEED_NODES} gear solves per "
        "case (target: 10^4 under 30 s); no SciPy baseline of a BFL (its ground rolls have theirs)",
    )


def bench_optimal_inflation(quick: bool) -> dict:
    """Best inflations on the paper's sand (issue 19 target: 10^3 under 30 s after compile). Full
    mode only: its program compiles in about 80 s, which the CI run skips."""
    from tiresoil_jax.vehicle._groundroll import LAG_STEPS, SPEED_NODES
    from tiresoil_jax.vehicle._inflation import SEARCH_STEPS, optimal_inflation_batched

    if quick:
        return {"name": "optimal_inflation", "skipped": "full mode only (compile about 80 s)"}
    n_cases = 1000
    ac, sand = ts.load_aircraft("c130e_calibrated"), ts.bekker_soil("paper_sand")
    as_array = lambda t: jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=float), t)
    x = _field_inputs(n_cases)
    lo, hi = (float(v) for v in ts.tire_inflation_range(ac, "both"))
    x["inflation_min_psi"] = jnp.full(n_cases, lo)
    x["inflation_max_psi"] = jnp.full(n_cases, hi)
    kw = {
        "objective": "takeoff_distance",
        "tires": "both",
        "basis": "screen",
        "all_main": True,
        "speed_nodes": SPEED_NODES,
        "lag_steps": LAG_STEPS,
    }
    out, c_s, r_s, costs = _timed(optimal_inflation_batched, (as_array(ac), as_array(sand), x), 1, kw)
    ok = np.asarray(out.status) == 0
    codes = np.bincount(np.asarray(out.limited_by)[ok], minlength=len(ts.InflationLimit))
    names = "/".join(c.name.lower() for c in ts.InflationLimit)
    row = _row(
        "optimal_inflation",
        n_cases,
        c_s,
        r_s,
        costs,
        note=f"paper's sand, calibrated C-130E, random weight/altitude/nominal inflation, the tire's "
        f"{lo:g}-{hi:g} psi; {int(ok.sum())} of {n_cases} OK; limited by {names}: "
        f"{'/'.join(str(int(c)) for c in codes)}; {SEARCH_STEPS} takeoff distances with their slopes "
        "per case (target: 10^3 under 30 s); no SciPy baseline (a bounded scalar minimisation over "
        "the reference takeoff roll costs about 20 rolls of 9 s each per case)",
    )
    row["evaluations_per_case"] = SEARCH_STEPS
    return row


def bench_max_takeoff_weight(quick: bool) -> dict:
    """Field-length-limited weights on the paper's sand: random fields 2,000-12,000 ft, altitudes, inflations."""
    if quick:  # no baseline, so no ratio for CI's check; 55-60 s of CI's time
        return {"name": "max_takeoff_weight", "skipped": "full mode only (about 1 min; no baseline)"}
    from tiresoil_jax.vehicle._groundroll import LAG_STEPS, SPEED_NODES
    from tiresoil_jax.vehicle._maxweight import max_weight_batched

    n_cases = 10_000
    rng = np.random.default_rng(3)
    ac, sand = ts.load_aircraft("c130e_reference"), ts.bekker_soil("paper_sand")
    as_array = lambda t: jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=float), t)
    x = _field_inputs(n_cases)
    del x["gross_weight_lb"]
    x["field_length_ft"] = jnp.asarray(rng.uniform(2000.0, 12000.0, n_cases))
    kw = {
        "landing": False,
        "basis": "screen",
        "all_main": True,
        "speed_nodes": SPEED_NODES,
        "lag_steps": LAG_STEPS,
    }
    out, c_s, r_s, costs = _timed(max_weight_batched, (as_array(ac), as_array(sand), x), 1, kw)
    evals = np.asarray(out.evaluations)
    limited = np.bincount(np.asarray(out.limited_by)[np.asarray(out.status) == 0], minlength=4)
    row = _row(
        "max_takeoff_weight",
        n_cases,
        c_s,
        r_s,
        costs,
        note=f"paper's sand, screen basis; distance evaluations per case mean {evals.mean():.2f}, "
        f"max {evals.max()} (the vmapped batch pays the max); limited by field/max weight/"
        f"cannot/tire: {'/'.join(str(int(c)) for c in limited)}; {int(np.sum(np.asarray(out.status) == 0))} of "
        f"{n_cases} OK; target: 10^4 cases under 10 s after compile",
    )
    row["evaluations_mean"] = float(evals.mean())
    row["evaluations_max"] = int(evals.max())
    return row


# --- calibration ----------------------------------------------------------------------------


def _fit_row(name, runs, truth, params, initial, note):
    """A calibration row: the fit timed twice in this process (the first includes the compiles)."""
    t0 = time.perf_counter()
    fit = ts.calibrate(runs, params=params, initial=initial)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    ts.calibrate(runs, params=params, initial=initial)
    again = time.perf_counter() - t0
    err = max(abs(fit.params[k] / float(getattr(truth, k)) - 1) for k in params)
    costs = {"xla_flops": 0.0, "xla_transcendentals": 0.0, "peak_memory_bytes": None}
    row = _row(
        name,
        1,
        first - again,
        again,
        costs,
        agreement=err,
        note=f"{note}, {fit.iterations} iterations; first fit with compile {first:.1f} s",
    )
    row["first_fit_with_compile_s"] = first
    return row


def bench_calibration(quick: bool) -> dict:
    if quick:  # no baseline, so no ratio for CI's check; about 2 min of CI's time (80 s of compile)
        return {
            "name": "calibration_fit",
            "skipped": "full mode only (about 2 min with compile; no baseline)",
        }
    truth = ts.replace(ts.bekker_soil("paper_sand"), k_phi=26.0, n=1.15)
    return _fit_row(
        "calibration_fit",
        ts.synthetic_measurements(truth, 20),
        truth,
        ("k_phi", "n"),
        ts.replace(truth, k_phi=40.0, n=0.9),
        "k_phi, n from 20 runs (15 takeoffs, 5 landings; target < 30 s with compile)",
    )


def bench_calibration_model_b(quick: bool) -> dict:
    """E and G of a viscoelastic layer from 20 runs: force tables rebuilt (with tangents) every step."""
    if quick:
        return {"name": "calibration_fit_model_b", "skipped": "full mode only (about 2-3 min)"}
    truth = ts.viscoelastic_soil("ci160")
    runs = ts.synthetic_measurements(truth, 20, seed=1, inflation_psi=(55.0, 70.0, 85.0))
    start = ts.replace(
        truth,
        E_psi=1.5 * truth.E_psi,
        G_psi=0.8 * truth.G_psi,
        E_over_eta2_per_s=1.5 * truth.E_over_eta2_per_s,
    )
    return _fit_row(
        "calibration_fit_model_b",
        runs,
        truth,
        ("E_psi", "G_psi"),
        start,
        "E, G of CBR 4 (ci160) from 20 runs at 3 inflations; tables of 2 x 27 x 7 x 3 contact "
        "solves and their tangents per step",
    )


def bench_model_b_contact(quick: bool) -> dict:
    from benchmarks import reference_contact as refc
    from tiresoil_jax.model_b._contact import _batched_jit, _leaves
    from tiresoil_jax.model_b._layer import VISCOELASTIC_SOILS
    from tiresoil_jax.model_b._springtire import pi_tire

    points = 20 if quick else 60
    tire = pi_tire(15)
    soils = jax.tree_util.tree_map(lambda *x: jnp.array(x)[:, None], *VISCOELASTIC_SOILS.values())
    speeds = jnp.linspace(0.02, 1.6, points)[None, :] * soils.shear_wave_speed_kt
    leaves = _leaves(tire, soils, 9300.0, speeds)
    spring_x = jnp.asarray(tire.spring_x_in)
    out, c_s, r_s, costs = _timed(
        _batched_jit, (spring_x, leaves), 3, {"slope_drag": True, "order": 12}, count_loops=True
    )
    t_dict = {
        k: (np.asarray(getattr(tire, k)) if k == "spring_x_in" else float(getattr(tire, k)))
        for k in tire._field_names
    }
    names = list(VISCOELASTIC_SOILS)
    picks = [(i, j) for i in range(4) for j in (0, points // 2, points - 1)]

    def scipy_case(ij):
        i, j = ij
        soil = {
            k: float(getattr(VISCOELASTIC_SOILS[names[i]], k))
            for k in VISCOELASTIC_SOILS[names[i]]._field_names
        }
        return refc.contact(t_dict, soil, 9300.0, float(speeds[i, j]))[0]

    base, per, r_again = _baseline(
        scipy_case, picks, chunks=4
    )  # one soil per chunk, as the JAX batch mixes them
    want = np.array(base)
    got = np.array([float(out.drag_lb[i, j]) for i, j in picks])
    agree = float(np.max(np.abs(got / want - 1)))
    return _row(
        "model_b_contact",
        4 * points,
        c_s,
        min(r_s, r_again),
        costs,
        len(picks),
        per * len(picks),
        agree,
        note="15 strips, kernels included, 4 soils x speeds 0.02-1.6 V_s in one batch; baseline: numpy "
        "kernels + scipy.optimize.root per case",
    )


def bench_model_b_kernels(quick: bool) -> dict:
    """The strip kernel matrices (G1, G2, S1, S2) of one speed and soil: the layer's moving-load solution."""
    from benchmarks import reference_contact as refc
    from tiresoil_jax.model_b._contact import contact_kernels
    from tiresoil_jax.model_b._layer import VISCOELASTIC_SOILS
    from tiresoil_jax.model_b._springtire import pi_tire

    points = 20 if quick else 250
    tire = pi_tire(21)
    soils = jax.tree_util.tree_map(lambda *x: jnp.array(x)[:, None], *VISCOELASTIC_SOILS.values())
    speeds = jnp.linspace(0.02, 1.6, points)[None, :] * soils.shear_wave_speed_kt

    def kernels(soil_leaves, v):
        soil = ts.ViscoelasticSoil(*soil_leaves)
        per_case = jax.vmap(jax.vmap(lambda s, u: contact_kernels(tire, s, u, order=12)))
        return per_case(jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, v.shape), soil), v)

    leaves = tuple(jnp.asarray(x, dtype=float) for x in jax.tree_util.tree_leaves(soils))
    out, c_s, r_s, costs = _timed(jax.jit(kernels), (leaves, speeds), 3, count_loops=True)
    names = list(VISCOELASTIC_SOILS)
    x = np.asarray(tire.spring_x_in)
    picks = [(i, j) for i in range(4) for j in range(0, points, max(points // 5, 1))]

    def numpy_case(ij):
        i, j = ij
        soil = {
            k: float(getattr(VISCOELASTIC_SOILS[names[i]], k))
            for k in VISCOELASTIC_SOILS[names[i]]._field_names
        }
        return refc.kernels(soil, float(speeds[i, j]), x)

    base, per, r_again = _baseline(numpy_case, picks, chunks=4)
    agree = max(
        float(np.max(np.abs(np.asarray(out[0][i, j]) - b[0])) / np.max(np.abs(b[0])))
        for (i, j), b in zip(picks, base)
    )
    return _row(
        "model_b_kernels",
        4 * points,
        c_s,
        min(r_s, r_again),
        costs,
        len(picks),
        per * len(picks),
        agree,
        note="21 strips: G1, G2, S1, S2 (Toeplitz) per soil and speed, 2,604-node beta rule + exact tail; "
        "baseline: the same rule in vectorised numpy per case",
    )


def bench_model_b_gear_tables(quick: bool) -> dict:
    """One soil's Model B force tables for the default sweep's grid: 2 tires x 27 speeds x 7 loads x
    7 inflations = 2,646 contact solves (a sweep or calibration pays this per soil)."""
    if quick:
        return {"name": "model_b_gear_tables", "skipped": "full mode only (about 40 s with compile)"}
    from tiresoil_jax.model_b._soiltable import gear_table_inputs, gear_tables_on_grid

    ac = ts.load_aircraft("c130e_calibrated")
    soils, grid, tires = gear_table_inputs(
        ac,
        ts.soil_from_cbr(4.0),
        gross_weight_lb=np.arange(100000.0, 155001.0, 2500.0),
        inflation_psi=np.arange(40.0, 101.0, 10.0),
    )
    soil = jax.tree_util.tree_map(lambda v: jnp.asarray(v, dtype=float), soils[0])
    build = jax.jit(lambda s: gear_tables_on_grid(tires, s, grid))
    out, c_s, r_s, costs = _timed(build, (soil,), 2)
    solves = sum(int(np.prod(t.bad.shape)) for t in (out.nose, out.main))
    failed = int(sum(float(t.bad.sum()) for t in (out.nose, out.main)))
    return _row(
        "model_b_gear_tables",
        solves,
        c_s,
        r_s,
        costs,
        note=f"C-130E nose and main tires on CBR 4, the default sweep's grid; {failed} failed nodes "
        "(overloaded tires, flagged); no baseline of its own: per solve, model_b_contact's applies",
    )


def bench_not_built(name, issue):
    return {"name": name, "skipped": f"not built yet ({issue})"}


# --- sweeps ---------------------------------------------------------------------------------

#: The quick-mode sweep: Model B takeoffs on one CBR soil, 768 cases.
QUICK_SWEEP = {
    "operation": ["takeoff"],
    "gross_weight_lb": {"min": 100000.0, "max": 155000.0, "num": 16},
    "altitude_ft": {"min": 0.0, "max": 6000.0, "num": 12},
    "inflation_psi": [70.0, 80.0, 90.0, 100.0],
    "soil": {"cbr": [5.0]},
}


def bench_default_sweep(quick: bool) -> dict:
    """End to end: the sweep run twice in this process; the first includes compiles and force tables."""
    config = QUICK_SWEEP if quick else None
    t0 = time.perf_counter()
    frame = ts.sweep(config)
    cold = time.perf_counter() - t0
    t0 = time.perf_counter()
    ts.sweep(config)
    warm = time.perf_counter() - t0
    n = len(frame)
    ok = int((frame["status"] == 0).sum())
    costs = {"xla_flops": 0.0, "xla_transcendentals": 0.0, "peak_memory_bytes": None}
    what = "quick sweep: 768 Model B takeoffs on CBR 5" if quick else "the bundled default sweep"
    row = _row(
        "default_sweep",
        n,
        cold - warm,
        warm,
        costs,
        note=f"{what}; {ok} of {n} status OK; end to end {cold:.1f} s with compile (target < 60 s for the "
        "default); warm run includes the force tables (jit-cached); no NumPy baseline of a whole sweep: "
        "its kernels have theirs (ground rolls, contact)",
    )
    row["end_to_end_with_compile_s"] = cold
    return row


def _wall(fn):
    """(output, seconds) of one host-level call (compiled programs inside are jit-cached)."""
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def _uncertainty_case(n_cond):
    """(aircraft, distribution, conditions) of the soil-uncertainty rows: the calibrated C-130E, the
    paper's sand with k_phi +- 4 and n +- 0.05, and ``n_cond`` random weight/altitude/inflation cases."""
    ac, sand = ts.load_aircraft("c130e_calibrated"), ts.bekker_soil("paper_sand")
    dist = ts.SoilDistribution.from_std(sand, {"k_phi": 4.0, "n": 0.05})
    return ac, dist, {k: np.asarray(v) for k, v in _field_inputs(n_cond).items()}


def bench_propagate_monte_carlo(quick: bool) -> dict:
    """Monte Carlo of the takeoff distance over soil scatter on the paper's sand (issue 20 target:
    10^4 samples x 100 conditions = 10^6 takeoffs under 5 min). Full mode only: 1,024 samples x 100
    conditions, timed end to end through ``propagate`` (chunks, statistics); the first call's extra
    time is the compile."""
    if quick:
        return {"name": "propagate_monte_carlo", "skipped": "full mode only (compile about 60 s)"}
    samples, n_cond = 1024, 100
    ac, dist, x = _uncertainty_case(n_cond)
    call = lambda: ts.propagate(
        "distance", dist, aircraft=ac, field_length_ft=4000.0, samples=samples, seed=1, **x
    )
    _, first = _wall(call)
    out, run_s = _wall(call)
    ok = int(np.sum(out.status == 0))
    row = _row(
        "propagate_monte_carlo",
        samples * n_cond,
        first - run_s,
        run_s,
        {},
        note=f"takeoff distances to 50 ft: {samples} soils (k_phi +- 4, n +- 0.05) x {n_cond} random "
        f"weight/altitude/inflation conditions; {ok} of {n_cond} conditions all-OK; 10^6 takeoffs "
        f"extrapolate to {1e6 * run_s / (samples * n_cond):.0f} s (target 300 s); no SciPy baseline (the "
        "ground roll has its own)",
    )
    row["extrapolated_1e6_s"] = 1e6 * run_s / (samples * n_cond)
    return row


def bench_propagate_linear(quick: bool) -> dict:
    """The delta method for 10^4 conditions on the paper's sand (issue 20 target: under 10 s after
    compile): two forward-mode passes of max(k, 2) soils per condition (k = 2 parameters)."""
    if quick:
        return {"name": "propagate_linear", "skipped": "full mode only (compile about 70 s)"}
    n_cond = 10_000
    ac, dist, x = _uncertainty_case(n_cond)
    call = lambda: ts.propagate("distance", dist, aircraft=ac, method="linear", field_length_ft=4000.0, **x)
    _, first = _wall(call)
    out, run_s = _wall(call)
    codes = np.bincount(np.asarray(out.linear_check).ravel(), minlength=len(ts.LinearCheck))
    return _row(
        "propagate_linear",
        n_cond,
        first - run_s,
        run_s,
        {},
        note=f"takeoff distances to 50 ft, k_phi +- 4, n +- 0.05, random weight/altitude/inflation; "
        f"linear_check {'/'.join(c.name.lower() for c in ts.LinearCheck)}: "
        f"{'/'.join(str(int(c)) for c in codes)}; "
        "2 x 2 tangent distances per condition (target: 10 s after compile)",
    )


def bench_propagate_model_b(quick: bool) -> dict:
    """Monte Carlo on Model B soils fitted to CBR readings (issue 20: the cost per sample soil):
    512 soils x 16 random weight/altitude/inflation conditions. The force tables along the CBR axis
    are built once per call (timed on their own: 7 node soils for these readings); each sample soil
    then costs its interpolated tables and its ground rolls, nothing else."""
    if quick:
        return {"name": "propagate_model_b", "skipped": "full mode only (compile about 60 s)"}
    from tiresoil_jax.model_b._cbraxis import cbr_axis_tables

    samples, n_cond = 512, 16
    ac = ts.load_aircraft("c130e_calibrated")
    dist = ts.SoilDistribution.from_readings(cbr=[2.8, 3.4, 3.9, 3.1, 4.4, 3.6])
    x = {k: np.asarray(v) for k, v in _field_inputs(n_cond).items()}
    call = lambda: ts.propagate(
        "distance", dist, aircraft=ac, field_length_ft=4000.0, samples=samples, seed=1, **x
    )
    _, first = _wall(call)
    out, run_s = _wall(call)
    grid = {"gross_weight_lb": x["gross_weight_lb"], "inflation_psi": x["inflation_psi"]}
    tables, table_s = _wall(lambda: jax.block_until_ready(cbr_axis_tables(ac, *dist.cbr_support, **grid)))
    nodes = int(tables.cbr_nodes.shape[0])
    per_soil_ms = 1e3 * (run_s - table_s) / samples
    row = _row(
        "propagate_model_b",
        samples * n_cond,
        first - run_s,
        run_s,
        {},
        note=f"takeoff distances to 50 ft on soils from 6 CBR readings (median {dist.cbr:.2f}, "
        f"support {dist.cbr_support[0]:.2f}-{dist.cbr_support[1]:.2f}): {samples} soils x {n_cond} "
        f"conditions; {int(np.sum(out.status == 0))} of {n_cond} conditions all-OK; force tables along "
        f"the CBR axis {table_s:.1f} s ({nodes} node soils, built per call), then {per_soil_ms:.1f} ms "
        f"per sample soil ({n_cond} takeoffs each); no SciPy baseline",
    )
    row["table_build_s"] = table_s
    row["per_sample_soil_ms"] = per_soil_ms
    return row


BENCHMARKS = {
    "bekker_integral": bench_bekker_integral,
    "soil_forces": bench_soil_forces,
    "tire_equilibrium": bench_tire_equilibrium,
    "takeoff_ground_roll": bench_takeoff,
    "landing_ground_roll": bench_landing,
    "takeoff_distance": bench_takeoff_distance,
    "max_takeoff_weight": bench_max_takeoff_weight,
    "balanced_field_length": bench_balanced_field_length,
    "optimal_inflation": bench_optimal_inflation,
    "propagate_monte_carlo": bench_propagate_monte_carlo,
    "propagate_linear": bench_propagate_linear,
    "propagate_model_b": bench_propagate_model_b,
    "calibration_fit": bench_calibration,
    "calibration_fit_model_b": bench_calibration_model_b,
    "model_b_kernels": bench_model_b_kernels,
    "model_b_contact": bench_model_b_contact,
    "model_b_gear_tables": bench_model_b_gear_tables,
    "default_sweep": bench_default_sweep,
}


def table(rows) -> str:
    head = (
        f"{'benchmark':22s} {'cases':>8s} {'compile s':>9s} {'run s':>8s} {'cases/s':>10s} "
        f"{'baseline/s':>10s} {'ratio':>9s} {'GFLOP/s':>8s} {'peak MB':>8s} {'agreement':>9s}"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        if "skipped" in r:
            lines.append(f"{r['name']:22s} {r['skipped']}")
            continue
        fmt = lambda x, f: f.format(x) if x is not None else "-"
        gflops = r["achieved_flops_per_s"] / 1e9 if r.get("achieved_flops_per_s") else None
        mb = r["peak_memory_bytes"] / 2**20 if r.get("peak_memory_bytes") else None
        lines.append(
            f"{r['name']:22s} {r['cases']:8d} {r['compile_s']:9.1f} {r['run_s']:8.3f} {r['cases_per_s']:10.4g} "
            f"{fmt(r.get('baseline_cases_per_s'), '{:10.4g}'):>10s} {fmt(r.get('ratio_vs_baseline'), '{:9.4g}'):>9s} "
            f"{fmt(gflops, '{:8.3g}') + ('' if r['flops_exact'] or gflops is None else '*'):>8s} {fmt(mb, '{:8.1f}'):>8s} "
            f"{fmt(r.get('agreement'), '{:9.1e}'):>9s}"
        )
    lines.append(
        "GFLOP/s: executed operations (loop kernels: every while/scan trip counted on the benchmark's "
        "own arguments, benchmarks/flops.py); * = XLA's count, which counts a loop body once (a lower "
        "bound)."
    )
    return "\n".join(lines)


def check(rows, reference_path) -> dict[str, str]:
    """{name: message} of the rows whose ratio vs baseline fell below REGRESSION_FLOOR x the reference's."""
    reference = {r["name"]: r for r in json.loads(pathlib.Path(reference_path).read_text())["results"]}
    failures = {}
    for r in rows:
        ref_row = reference.get(r["name"], {})
        if (
            "ratio_vs_baseline" in r
            and "ratio_vs_baseline" in ref_row
            and r["ratio_vs_baseline"] < REGRESSION_FLOOR * ref_row["ratio_vs_baseline"]
        ):
            failures[r["name"]] = (
                f"{r['name']}: ratio {r['ratio_vs_baseline']:.4g} < {REGRESSION_FLOOR} x "
                f"reference {ref_row['ratio_vs_baseline']:.4g}"
            )
    return failures
