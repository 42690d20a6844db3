"""Wall time of tune() at the paper's budget (200 iterations, population 30,
four contours) for each algorithm, one seed.

    python benches/tune_timing.py [--iterations 200] [--seed 0]
"""

from __future__ import annotations

import argparse
import os
import time

import gantry_rs as g


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--iterations", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--algorithms", default="pso,iwo,gwo,bbo")
    args = ap.parse_args()
    print(f"cores: {os.cpu_count()}, iterations: {args.iterations}, seed: {args.seed}")
    print(f"{'algorithm':>9} {'wall s':>8} {'evaluations':>12} {'ms/eval':>8} {'fitness':>12}")
    for a in args.algorithms.split(","):
        t0 = time.perf_counter()
        r = g.tune(a, iterations=args.iterations, seed=args.seed)
        dt = time.perf_counter() - t0
        print(
            f"{a:>9} {dt:8.2f} {r.evaluations:12d} "
            f"{1e3 * dt / r.evaluations:8.2f} {r.fitness:12.3f}"
        )


if __name__ == "__main__":
    main()
