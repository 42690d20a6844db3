"""Calibration study of the per-axis normalisation (specification §6, docs/calibration.md).

For each axis group (X; the two Y carriages together) and each pair of
multipliers (m_e, m_de) on that group's (e_scale, de_scale), with the other
group at its defaults, tune with GWO on a reduced budget for several seeds and
record the tuned fitness (eq. 29, four contours) and the share of that
group's tuned gains that sit on the [0.1, 1.9] box's faces (within 0.02).

    python benches/calibration.py [--seeds 2] [--population 20] [--iterations 40]
                                  [--out calibration.csv]
"""

from __future__ import annotations

import argparse
import itertools
import time

import gantry_rs as g
import numpy as np
import polars as pl

MULTIPLIERS = (0.5, 1.0, 2.0)


def group_indices(group: str):
    axes = ["x"] if group == "x" else ["ym", "ys"]
    names = g.Params.names()
    gains = ("ke", "kde", "alpha", "beta")  # the orders mu, lambda have their own meaning
    return [i for i, n in enumerate(names) if n.split(".")[0] in axes and n.split(".")[1] in gains]


def config_for(group: str, me: float, mde: float) -> g.SimConfig:
    base = g.SimConfig()
    axes = {}
    for a in ("x", "ym", "ys"):
        s = getattr(base.axes, a)
        if (group == "x") == (a == "x"):
            axes[a] = {
                "e_scale": s.e_scale * me,
                "de_scale": s.de_scale * mde,
                "u_scale": s.u_scale,
            }
    return base.replace(axes=axes)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--population", type=int, default=20)
    ap.add_argument("--iterations", type=int, default=40)
    ap.add_argument("--out", default="calibration.csv")
    args = ap.parse_args()
    rows = []
    t0 = time.perf_counter()
    for group in ("x", "y"):
        idx = group_indices(group)
        for me, mde in itertools.product(MULTIPLIERS, MULTIPLIERS):
            cfg = config_for(group, me, mde)
            for seed in range(args.seeds):
                r = g.tune(
                    "gwo",
                    config=cfg,
                    iterations=args.iterations,
                    population=args.population,
                    seed=seed,
                )
                v = r.best.to_vector()[idx]
                at_bounds = float(np.mean((v < 0.12) | (v > 1.88)))
                rows.append(
                    {
                        "group": group,
                        "m_e": me,
                        "m_de": mde,
                        "seed": seed,
                        "fitness": r.fitness,
                        "at_bounds": at_bounds,
                        "evaluations": r.evaluations,
                    }
                )
                print(
                    f"{group} m_e={me} m_de={mde} seed={seed}: fitness {r.fitness:.2f}, "
                    f"gains at bounds {at_bounds:.2f}",
                    flush=True,
                )
    df = pl.DataFrame(rows)
    df.write_csv(args.out)
    summary = df.group_by(["group", "m_e", "m_de"], maintain_order=True).agg(
        pl.col("fitness").median().alias("median_fitness"),
        pl.col("at_bounds").mean().alias("mean_at_bounds"),
    )
    with pl.Config(tbl_rows=-1, float_precision=3):
        print(summary)
    print(f"{len(rows)} runs in {time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
