"""What float32 costs: Model A equilibria and ground rolls in float32 vs float64 on the same cases.

    python -m benchmarks.float32_accuracy [--cases 20000]

Runs each precision in its own subprocess (x64 is a process-wide JAX switch)
and prints the relative differences of drag and sinkage, and of takeoff and
landing distances over the bundled Bekker soils (Model A) and CBR 2-6 soils
(Model B) at 80-155 klb and 40-100 psi.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

import numpy as np

_CHILD = """
import sys, numpy as np, jax
from benchmarks.cases import random_tire_cases as random_cases, run_jax
out = run_jax(random_cases(int(sys.argv[1]), seed=7))
np.savez(sys.argv[2], drag=np.asarray(out.drag_lb, dtype=np.float64),
         sinkage=np.asarray(out.sinkage_in, dtype=np.float64), status=np.asarray(out.status),
         dtype=str(out.drag_lb.dtype))
"""


_ROLLS_CHILD = """
import sys, numpy as np, jax.numpy as jnp
import tiresoil_jax as ts
ac = ts.load_aircraft("c130e_reference")
w = jnp.array([80e3, 120e3, 155e3])[:, None]
p = jnp.array([40.0, 70.0, 100.0])[None, :]
soils = [ts.bekker_soil(n) for n in ts.BEKKER_SOILS] + [ts.soil_from_cbr(c) for c in (2.0, 4.0, 6.0)]
out = {}
for i, soil in enumerate(soils):
    for op, fn, v in (("takeoff", ts.takeoff_ground_roll, 95.0), ("landing", ts.landing_ground_roll, 90.0)):
        r = fn(ac, soil, w, 0.0, v, p, on_error="status")
        out[f"{op}_distance_{i}"] = np.asarray(r.distance_ft, dtype=np.float64)
        out[f"{op}_status_{i}"] = np.asarray(r.status)
np.savez(sys.argv[1], **out)
"""


def _run(x64: bool, cases: int, path: str) -> dict:
    env = dict(os.environ, TIRESOIL_JAX_ENABLE_X64="1" if x64 else "0")
    subprocess.run([sys.executable, "-c", _CHILD, str(cases), path], check=True, env=env)
    return dict(np.load(path))


def _run_rolls(x64: bool, path: str) -> dict:
    env = dict(os.environ, TIRESOIL_JAX_ENABLE_X64="1" if x64 else "0")
    subprocess.run([sys.executable, "-c", _ROLLS_CHILD, path], check=True, env=env)
    return dict(np.load(path))


def roll_report(r64: dict, r32: dict) -> dict:
    """Status agreement and relative distance differences of the float32 rolls (finite, OK in both)."""
    report = {}
    for op in ("takeoff", "landing"):
        keys = sorted(k for k in r64 if k.startswith(f"{op}_distance_"))
        d64 = np.concatenate([r64[k].ravel() for k in keys])
        d32 = np.concatenate([r32[k].ravel() for k in keys])
        s64 = np.concatenate([r64[k.replace("distance", "status")].ravel() for k in keys])
        s32 = np.concatenate([r32[k.replace("distance", "status")].ravel() for k in keys])
        both = (s64 == 0) & (s32 == 0) & np.isfinite(d64) & np.isfinite(d32)
        rel = np.abs(d32[both] - d64[both]) / d64[both]
        report[op] = {
            "cases": int(d64.size),
            "ok_float64": int((s64 == 0).sum()),
            "ok_float32": int((s32 == 0).sum()),
            "status_differs": int((s64 != s32).sum()),
            "float32_not_converged": int((s32 == 3).sum()),
            "distance_rel_err_median": float(np.median(rel)) if rel.size else None,
            "distance_rel_err_max": float(rel.max()) if rel.size else None,
        }
    return report


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=20000)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        f64 = _run(True, args.cases, os.path.join(tmp, "f64.npz"))
        f32 = _run(False, args.cases, os.path.join(tmp, "f32.npz"))
        r64 = _run_rolls(True, os.path.join(tmp, "r64.npz"))
        r32 = _run_rolls(False, os.path.join(tmp, "r32.npz"))
    ok = (f64["status"] == 0) & (f32["status"] == 0)
    report = {"cases": args.cases, "both_ok": int(ok.sum()), "float32_dtype": str(f32["dtype"])}
    for key in ("drag", "sinkage"):
        rel = np.abs(f32[key][ok] - f64[key][ok]) / np.abs(f64[key][ok])
        report[f"{key}_rel_err_median"] = float(np.median(rel))
        report[f"{key}_rel_err_p99"] = float(np.quantile(rel, 0.99))
        report[f"{key}_rel_err_max"] = float(rel.max())
    report["status_differs"] = int((f64["status"] != f32["status"]).sum())
    report["ground_rolls"] = roll_report(r64, r32)
    print(json.dumps(report, indent=2))
    return report


if __name__ == "__main__":
    main()
