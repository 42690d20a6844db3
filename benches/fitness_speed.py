"""The FOFPID's lane loop on one thread: a population of 30 random gain
vectors on the paper's four contours, and a 600-evaluation GWO tune, under
the paper's preset; best of 7 each. Compare two builds by running it with
each on ``PYTHONPATH``.

    python benches/fitness_speed.py [label]
"""

from __future__ import annotations

import sys
import time

import gantry_rs as g
import numpy as np


def best_of(n: int, f) -> float:
    times = []
    for _ in range(n):
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
    return min(times)


def main() -> None:
    label = sys.argv[1] if len(sys.argv) > 1 else g.__version__
    cfg = g.SimConfig.preset("paper")
    pop = np.random.default_rng(0).uniform(0.1, 1.9, size=(30, 18))
    g.evaluate(pop, None, cfg)
    batch = best_of(7, lambda: g.evaluate(pop, None, cfg, threads=1))
    tune = best_of(
        7,
        lambda: g.tune("gwo", config=cfg, max_evaluations=600, seed=1, progress=False, threads=1),
    )
    print(f"{label}: 30 x 4 contours {batch:.4f} s; GWO 600 evaluations {tune:.4f} s (1 thread)")


if __name__ == "__main__":
    main()
