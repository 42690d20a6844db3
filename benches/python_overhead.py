"""Python overhead of a population evaluation: ``gantry_rs.evaluate`` on the
same (30, 18) batch as the criterion bench ``population_30x4`` (the GWO
preset with small deterministic perturbations, four contours).

    python benches/python_overhead.py [--repeats 20]

Compare its median with ``cargo bench --bench kernels -- population_30x4``
(threads_2 on a 2-core machine).
"""

from __future__ import annotations

import argparse
import time

import gantry_rs as g
import numpy as np


def population() -> np.ndarray:
    gwo = g.Params.paper("GWO").to_vector()
    i = np.arange(30 * 18)
    pop = gwo[i % 18] + 0.01 * ((i * 7919 % 13) - 6.0)
    return np.clip(pop, 0.1, 1.9).reshape(30, 18)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=20)
    args = ap.parse_args()
    pop = population()
    g.evaluate(pop)  # builds and caches the four sampled references
    times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        g.evaluate(pop)
        times.append(time.perf_counter() - t0)
    times.sort()
    print(
        f"evaluate((30, 18)) on four contours: median {1e3 * times[len(times) // 2]:.2f} ms, "
        f"min {1e3 * times[0]:.2f} ms over {args.repeats} calls"
    )


if __name__ == "__main__":
    main()
