"""python -m benchmarks [--quick] [--only a,b] [--json FILE] [--check REFERENCE.json]

Runs the suite (benchmarks/suite.py), prints a table, writes JSON with the
machine's description. --quick is the short CI form (4-6 min on 2 cores);
--check fails (exit 1) when a JAX/baseline ratio fell by more than 30 % from
the reference file's in two measurements in a row (a row below the floor is
measured once more). --count-flops (default in full mode) counts the executed
FLOPs of the loop kernels with their real trip counts.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys
import time

from benchmarks import suite


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short form for CI")
    parser.add_argument("--only", default="", help="comma-separated names: " + ", ".join(suite.BENCHMARKS))
    parser.add_argument(
        "--json", default=None, help="results file (default benchmarks/results/suite[_quick].json)"
    )
    parser.add_argument("--check", default=None, help="reference JSON to compare ratios against")
    parser.add_argument(
        "--count-flops",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="count executed FLOPs of loop kernels with real trip counts (default: on in full "
        "mode, off with --quick: it interprets each kernel for 20-60 s)",
    )
    args = parser.parse_args(argv)
    suite.COUNT_LOOPS[0] = (not args.quick) if args.count_flops is None else args.count_flops
    names = [n for n in args.only.split(",") if n] or list(suite.BENCHMARKS)
    unknown = [n for n in names if n not in suite.BENCHMARKS]
    if unknown:
        parser.error(f"unknown benchmark(s) {unknown}; known: {list(suite.BENCHMARKS)}")
    t0 = time.perf_counter()
    rows = []
    for name in names:
        print(f"running {name} ...", flush=True)
        rows.append(suite.BENCHMARKS[name](args.quick))
    doc = {
        "date": time.strftime("%Y-%m-%d"),
        "mode": "quick" if args.quick else "full",
        "machine": suite.machine(),
        "wall_s": time.perf_counter() - t0,
        "results": rows,
    }
    print(suite.table(rows))
    m = doc["machine"]
    print(
        f"{m['cpu']}, {m['cores']} cores, JAX {m['jax']} ({m['backend']}, {m['dtype']}); "
        f"estimated peak {m['peak_fp64_flops_estimate'] or 0:.3g} FLOP/s; wall {doc['wall_s']:.0f} s"
    )
    out = pathlib.Path(args.json or f"benchmarks/results/suite{'_quick' if args.quick else ''}.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(doc, indent=2, default=float))
    print(f"wrote {out}")
    if args.check:
        failures = suite.check(rows, args.check)
        if failures:
            # A shared host's slow spell can hold one benchmark's JAX side for seconds (XLA uses both
            # cores, the baseline one): a row below the floor is measured once more, and only a ratio
            # that stays below the floor twice in a row is a regression.
            for message in failures.values():
                print(f"below the floor once, measuring again: {message}", flush=True)
            failures = suite.check([suite.BENCHMARKS[name](args.quick) for name in failures], args.check)
        for message in failures.values():
            print("REGRESSION:", message)
        if failures:
            return 1
        print(f"no ratio fell below {suite.REGRESSION_FLOOR} x {args.check}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
