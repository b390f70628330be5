"""What float32 costs: Model A equilibria in float32 vs float64 on the same random cases.

    python -m benchmarks.float32_accuracy [--cases 20000]

Runs each precision in its own subprocess (x64 is a process-wide JAX switch)
and prints the relative differences of drag and sinkage.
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


def _run(x64: bool, cases: int, path: str) -> dict:
    env = dict(os.environ, TIRESOIL_JAX_ENABLE_X64="1" if x64 else "0")
    subprocess.run([sys.executable, "-c", _CHILD, str(cases), path], check=True, env=env)
    return dict(np.load(path))


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=20000)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        f64 = _run(True, args.cases, os.path.join(tmp, "f64.npz"))
        f32 = _run(False, args.cases, os.path.join(tmp, "f32.npz"))
    ok = (f64["status"] == 0) & (f32["status"] == 0)
    report = {"cases": args.cases, "both_ok": int(ok.sum()), "float32_dtype": str(f32["dtype"])}
    for key in ("drag", "sinkage"):
        rel = np.abs(f32[key][ok] - f64[key][ok]) / np.abs(f64[key][ok])
        report[f"{key}_rel_err_median"] = float(np.median(rel))
        report[f"{key}_rel_err_p99"] = float(np.quantile(rel, 0.99))
        report[f"{key}_rel_err_max"] = float(rel.max())
    report["status_differs"] = int((f64["status"] != f32["status"]).sum())
    print(json.dumps(report, indent=2))
    return report


if __name__ == "__main__":
    main()
