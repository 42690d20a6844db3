"""Per-call overhead of the Python API: ``simulate`` and ``fitness`` on a
run so short (51 samples) that the boundary, not the loop, is what is timed,
and ``fitness`` on the paper's 10 s contours for scale.

    python benches/call_overhead.py [--repeats 200]

Prints the median and minimum per call, in microseconds.
"""

from __future__ import annotations

import argparse
import time
from typing import Callable

import gantry_rs as g


def timed(f: Callable[[], object], repeats: int) -> str:
    f()  # first call builds and caches what can be reused
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    times.sort()
    return f"median {1e6 * times[len(times) // 2]:9.1f} us, min {1e6 * times[0]:9.1f} us"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=200)
    args = ap.parse_args()
    p = g.Params.paper("GWO")
    short = g.SimConfig(duration=0.05)
    full = g.SimConfig()
    star = g.contours.star()
    cases = {
        "simulate(p, 'star'), 51 samples": lambda: g.simulate(p, "star", short),
        "simulate(p, Nurbs), 51 samples": lambda: g.simulate(p, star, short),
        "fitness(p), four contours, 51 samples": lambda: g.fitness(p, config=short),
        "SimConfig(duration=0.05)": lambda: g.SimConfig(duration=0.05),
        "fitness(p), four contours, 10 s": lambda: g.fitness(p, config=full),
    }
    for name, f in cases.items():
        n = args.repeats if "10 s" not in name else max(5, args.repeats // 20)
        print(f"{name:42s} {timed(f, n)}")


if __name__ == "__main__":
    main()
