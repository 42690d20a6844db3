"""Wall time of tune() at the paper's budget (200 iterations, population 30,
four contours) for each algorithm, with early abandoning off and on.

    python benches/tune_timing.py [--iterations 200] [--seeds 0] [--repeats 1]

For each algorithm and seed, the two runs (off, then on, ``repeats`` times
each, interleaved; the minimum wall time is shown) must agree to the bit on
the best vector, its fitness, the evaluations and the history's best
column: the script says so, or fails. ``abandoned`` counts the evaluations
stopped early, ``work`` the share of the run's closed-loop samples that did
not have to run.
"""

from __future__ import annotations

import argparse
import os
import time

import gantry_rs as g
import numpy as np


def timed(algorithm: str, iterations: int, seed: int, ea: bool) -> tuple:
    t0 = time.perf_counter()
    r = g.tune(algorithm, iterations=iterations, seed=seed, early_abandoning=ea)
    return time.perf_counter() - t0, r


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--iterations", type=int, default=200)
    ap.add_argument("--seeds", default="0", help="comma-separated seeds")
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--algorithms", default="pso,iwo,gwo,bbo,de,cmaes")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    print(f"cores: {os.cpu_count()}, iterations: {args.iterations}, seeds: {seeds}")
    print(
        f"{'algorithm':>9} {'seed':>4} {'off s':>7} {'on s':>7} {'ratio':>6} "
        f"{'evals':>6} {'abandoned':>9} {'work saved':>10} {'fitness':>10}"
    )
    total = {False: 0.0, True: 0.0}
    for a in args.algorithms.split(","):
        for seed in seeds:
            best = {False: np.inf, True: np.inf}
            runs = {}
            for _ in range(args.repeats):
                for ea in (False, True):
                    dt, runs[ea] = timed(a, args.iterations, seed, ea)
                    best[ea] = min(best[ea], dt)
            off, on = runs[False], runs[True]
            same = (
                np.array_equal(off.x, on.x)
                and off.fitness == on.fitness
                and off.evaluations == on.evaluations
                and off.history["best"].equals(on.history["best"])
            )
            if not same:
                raise SystemExit(f"{a} seed {seed}: early abandoning changed the result")
            h = on.history
            abandoned = int(h["abandoned"].sum())
            saved = (abandoned - float(h["abandoned_work"].sum())) / on.evaluations
            total[False] += best[False]
            total[True] += best[True]
            print(
                f"{a:>9} {seed:4d} {best[False]:7.2f} {best[True]:7.2f} "
                f"{best[True] / best[False]:6.2f} {on.evaluations:6d} {abandoned:9d} "
                f"{100 * saved:9.1f}% {on.fitness:10.3f}"
            )
    print(
        f"{'all':>9} {'':>4} {total[False]:7.2f} {total[True]:7.2f} "
        f"{total[True] / total[False]:6.2f}   (results identical)"
    )


if __name__ == "__main__":
    main()
