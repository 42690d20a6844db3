"""Cost of the contour error: the reference loop's metrics with and without
the trace and the per-sample projection onto the curve.

    python benches/contour_error.py [--rows 32] [--repeats 3]

Runs `metrics_batch` on the paper's four contours for `rows` copies of the
IWO gains under the paper preset (SimConfig.preset("paper")), and prints the
CPU milliseconds per 10 s run (wall time x threads / runs), best of
`repeats`.
"""

from __future__ import annotations

import argparse
import os
import time

import gantry_rs as g
import numpy as np
from gantry_rs import _core
from gantry_rs.results import _contours


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rows", type=int, default=32)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    p, cfg = g.calibration.paper_case("IWO")
    pop = np.ascontiguousarray(np.tile(np.asarray(p.to_vector()), (a.rows, 1)))
    handles = [c._curve for c in _contours(list(g.CONTOUR_NAMES), cfg)]
    threads = os.cpu_count() or 1
    runs = a.rows * len(handles)
    for contour in (False, True):
        best = float("inf")
        for _ in range(a.repeats):
            t = time.perf_counter()
            _core.metrics_batch(pop, handles, cfg._sim, None, contour)
            best = min(best, time.perf_counter() - t)
        label = "with contour error" if contour else "without contour error"
        print(f"{label}: {best * threads / runs * 1e3:.2f} ms CPU per run ({threads} threads)")


if __name__ == "__main__":
    main()
