"""The arithmetic ceiling of the Model A kernels on this machine.

    python -m benchmarks.ceiling [--cases 20000] [--rolls 256] [--json PATH]

Two measurements, side by side, and what follows from them:

1. **What each operation costs here**: nanoseconds per element of exp, log, expm1, log1p, sqrt, a
   division and a plain multiply-add, each timed as a chain of 40 dependent applications inside one
   jitted kernel over 65,536 lanes (one fused loop: no memory traffic, both cores), in the default
   float type (float64; ``TIRESOIL_JAX_ENABLE_X64=0`` measures float32).
2. **What each kernel executes**: the executed count of every elementwise and transcendental
   primitive per case (``benchmarks.flops.executed_primitives``: the jaxpr interpreted on the
   kernel's own arguments, every loop trip counted, before fusion), and its measured run time.

The sum of (count x cost) is the time the kernel's arithmetic needs at this machine's throughput:
its ceiling, if nothing else cost anything. The ratio measured / arithmetic says how close to it a
kernel runs; a target above 1 / arithmetic cannot be met by tuning, only by executing less. The
count is an upper bound (XLA removes some operations when it fuses), so the ratio may be below 1.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import tiresoil_jax as ts
from benchmarks.cases import random_tire_cases
from benchmarks.flops import executed_primitives
from benchmarks.suite import _roll_cases, _timed

#: Operation classes with their own measured cost; every other elementwise primitive costs a "simple" op.
_CLASSES = {
    "exp": ("exp", "exp2"),
    "log": ("log",),
    "expm1": ("expm1",),
    "log1p": ("log1p",),
    "sqrt": ("sqrt", "rsqrt"),
    "div": ("div",),
}
_CHAIN = 40
_LANES = 65_536


def _chain_ns(step, simple_ops: int, simple_ns: float, x) -> float:
    """ns per element of ``step``'s special operation: the chain's time less its ``simple_ops`` plain ops."""

    def chain(y):
        for _ in range(_CHAIN):
            y = step(y)
        return y

    best = _timed(jax.jit(chain), (x,), 20)[2]
    return best / (_CHAIN * _LANES) * 1e9 - simple_ops * simple_ns


def unit_costs() -> dict:
    """ns per float64 element of each operation class on this machine (both cores, fused, in cache)."""
    x = jax.random.uniform(jax.random.PRNGKey(0), (_LANES,), minval=0.1, maxval=0.5, dtype=float)
    simple = _chain_ns(lambda y: y * 0.999 + 0.001, 0, 0.0, x) / 2.0  # a multiply and an add
    return {
        "simple": simple,
        "exp": _chain_ns(lambda y: jnp.exp(y) * 0.3 + 0.05, 2, simple, x),
        "log": _chain_ns(lambda y: jnp.log(y + 1.0) * 0.5 + 0.1, 3, simple, x),
        "expm1": _chain_ns(lambda y: jnp.expm1(y) * 0.5 + 0.1, 2, simple, x),
        "log1p": _chain_ns(lambda y: jnp.log1p(y) * 0.5 + 0.1, 2, simple, x),
        "sqrt": _chain_ns(lambda y: jnp.sqrt(y) * 0.6 + 0.1, 2, simple, x),
        "div": _chain_ns(lambda y: 0.25 / (y + 0.5) + 0.1, 2, simple, x),
    }


def _classify(counts: dict) -> dict:
    """Executed counts per operation class."""
    out = {name: 0.0 for name in ("simple", *_CLASSES)}
    for prim, n in counts.items():
        cls = next((c for c, prims in _CLASSES.items() if prim in prims), "simple")
        out[cls] += n
    return out


def _kernels(cases: int, rolls: int):
    """(name, jitted function, arguments, static keywords, case count, target cases/s) of the kernels."""
    from tiresoil_jax.model_a import _equilibrium as eq
    from tiresoil_jax.vehicle._groundroll import LAG_STEPS, SPEED_NODES, _ground_roll_batched

    x = jnp.asarray(random_tire_cases(cases))
    tire = ts.Tire(x[:, 2], x[:, 3], x[:, 4], x[:, 5])
    leaves = eq._leaves(tire, ts.BekkerSoil(*x[:, 6:].T), x[:, 0], x[:, 1])
    path, q, load_pos, _, _ = jax.jit(lambda leaves: jax.vmap(eq._setup_scalar)(*leaves))(leaves)
    x_root = jax.jit(eq._solve_lanes)(path, q, load_pos)[0]

    @jax.jit
    def forces(path, q, x):  # at the equilibrium states of random soils
        return jax.vmap(eq._path_forces)(path, q, x)

    @jax.jit
    def forces_tangent(path, q, x):  # what one step of a solve evaluates
        def one(p, q, x):
            return jax.jvp(lambda y: eq._path_forces(p, q, y), (x,), (jnp.ones_like(x),))

        return jax.vmap(one)(path, q, x)

    # The suite's ground-roll rows' cases (benchmarks.suite._roll), fewer of them.
    w, h, v, p = _roll_cases(rolls)
    as_array = lambda t: jax.tree_util.tree_map(lambda a: jnp.asarray(a, dtype=float), t)
    ac, sand = as_array(ts.load_aircraft("c130e_reference")), as_array(ts.bekker_soil("paper_sand"))
    names = ("gross_weight_lb", "altitude_ft", "speed_kt", "inflation_psi", "slope_pct")

    def columns(speed):
        return {k: jnp.asarray(c) for k, c in zip(names, (w, h, speed, p, np.zeros(rolls)))}

    def roll_kw(landing):
        return {"landing": landing, "all_main": True, "speed_nodes": SPEED_NODES, "lag_steps": LAG_STEPS}

    return [
        ("capped forces, random soils", forces, (path, q, x_root), {}, cases, 5e6),
        ("capped forces + tangent", forces_tangent, (path, q, x_root), {}, cases, None),
        ("tire_equilibrium", eq._equilibrium_batched, (leaves,), {}, cases, 1e6),
        (
            "takeoff_ground_roll, paper's sand",
            _ground_roll_batched,
            (ac, sand, columns(v)),
            roll_kw(False),
            rolls,
            1e4,
        ),
        (
            "landing_ground_roll, paper's sand",
            _ground_roll_batched,
            (ac, sand, columns(v + 5.0)),
            roll_kw(True),
            rolls,
            5e3,
        ),
    ]


def measure(cases: int = 20_000, rolls: int = 256) -> dict:
    """Unit costs, and per kernel: executed counts per case, arithmetic and measured time per case."""
    costs = unit_costs()
    rows = []
    for name, fn, args, kwargs, count, target in _kernels(cases, rolls):
        run_s = _timed(fn, args, 5, kwargs)[2]
        per_case = {k: v / count for k, v in _classify(executed_primitives(fn, *args, **kwargs)).items()}
        arithmetic_us = sum(per_case[k] * costs[k] for k in per_case) * 1e-3
        transcendental_us = sum(per_case[k] * costs[k] for k in per_case if k not in ("simple", "div")) * 1e-3
        rows.append(
            {
                "kernel": name,
                "cases": count,
                "measured_us_per_case": run_s / count * 1e6,
                "arithmetic_us_per_case": arithmetic_us,
                "transcendental_us_per_case": transcendental_us,
                "executed_per_case": per_case,
                "measured_per_s": count / run_s,
                "arithmetic_ceiling_per_s": 1e6 / arithmetic_us,
                "target_per_s": target,
            }
        )
    return {
        "unit_ns": costs,
        "backend": jax.default_backend(),
        "dtype": str(jnp.result_type(float)),
        "rows": rows,
    }


def report(result: dict) -> str:
    unit = result["unit_ns"]
    lines = [
        f"ns per element ({result['dtype']}, fused, both cores): "
        + ", ".join(f"{k} {v:.2f}" for k, v in unit.items()),
        "",
        (
            f"{'kernel':36s} {'exp+log+.. /case':>16s} {'other ops':>10s} {'measured us':>12s} "
            f"{'arith. us':>10s} {'ratio':>6s} {'ceiling /s':>11s} {'target /s':>10s}"
        ),
    ]
    for r in result["rows"]:
        per = r["executed_per_case"]
        special = sum(per[k] for k in ("exp", "log", "expm1", "log1p", "sqrt"))
        target = f"{r['target_per_s']:.0e}" if r["target_per_s"] else "-"
        lines.append(
            f"{r['kernel']:36s} {special:16.0f} {per['simple'] + per['div']:10.0f} "
            f"{r['measured_us_per_case']:12.2f} {r['arithmetic_us_per_case']:10.2f} "
            f"{r['measured_us_per_case'] / r['arithmetic_us_per_case']:6.2f} "
            f"{r['arithmetic_ceiling_per_s']:11.3g} {target:>10s}"
        )
    return "\n".join(lines)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=20_000, help="random equilibrium cases")
    parser.add_argument("--rolls", type=int, default=256, help="takeoff ground rolls")
    parser.add_argument("--json", type=Path, default=Path("benchmarks/results/ceiling.json"))
    args = parser.parse_args(argv)
    result = measure(args.cases, args.rolls)
    print(report(result))
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
