"""Robust tuning on an identified plant against tuning on the nominal fit.

    python benches/robust.py [--algorithm gwo] [--tuning-plants 5] [--check-plants 10]

Identifies the paper's plant from the worked example's noisy experiments
(`gantry_rs.identify.demo_identifications`), then tunes three controllers
at the paper's budget: on the identified plant alone (`tune`), and on it
together with plants drawn from the fit's uncertainty, for their mean and
for their worst (`tune_robust`). Each is scored (eq. 29) on the paper's true
plant and on other plants drawn from the uncertainty (a different seed), and
the script prints each controller's fitness there: median, worst, and the
worst relative to the nominal controller's.
"""

from __future__ import annotations

import argparse
import time

import gantry_rs as g
import numpy as np
from gantry_rs.identify import demo_identifications


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--algorithm", default="gwo")
    ap.add_argument("--tuning-plants", type=int, default=5)
    ap.add_argument("--check-plants", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    ident = demo_identifications(seed=a.seed)[1]  # the noisy identification
    base = g.SimConfig()
    tuning = [ident.plant, *ident.sample_plants(a.tuning_plants, seed=100 + a.seed)]
    check = [g.Plant(), *ident.sample_plants(a.check_plants, seed=200 + a.seed)]
    runs = {}
    t0 = time.perf_counter()
    nominal = g.tune(a.algorithm, config=base.replace(plant=ident.plant), seed=a.seed)
    runs["nominal"] = (nominal.best, time.perf_counter() - t0)
    for agg in ("mean", "worst"):
        t0 = time.perf_counter()
        r = g.optim.tune_robust(a.algorithm, tuning, aggregate=agg, config=base, seed=a.seed)
        runs[f"robust ({agg})"] = (r.best, time.perf_counter() - t0)
    print(
        f"{a.algorithm}, paper budget; tuned on the identified plant alone or on it and "
        f"{a.tuning_plants} drawn plants; checked on the paper's plant and "
        f"{a.check_plants} other drawn plants"
    )
    print(
        "| controller | tuning time (s) | on the paper's plant | median on the check plants "
        "| worst on the check plants |"
    )
    print("|---|---|---|---|---|")
    worst_nominal = None
    for name, (best, wall) in runs.items():
        f = np.array([g.fitness(best, config=base.replace(plant=p)) for p in check])
        worst = float(f[1:].max())
        worst_nominal = worst_nominal or worst
        print(
            f"| {name} | {wall:.1f} | {f[0]:.1f} | {np.median(f[1:]):.1f} | {worst:.1f} "
            f"({worst / worst_nominal:.3f} of the nominal's) |"
        )


if __name__ == "__main__":
    main()
