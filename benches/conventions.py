"""Compare the tuned results of two `reproduce` studies run under different
conventions, contour by contour.

    python -m gantry_rs reproduce --seeds 5 --out A                      # the paper preset
    python -m gantry_rs reproduce --seeds 5 --conventions spec --out B   # SimConfig()
    python benches/conventions.py A B [--a paper --b spec]

Each run's best is evaluated on the four contours under its study's
conventions. The script prints, per contour, the medians of ITAE, ATE, TESD,
the mean contour error and max sync on both sides with a Mann-Whitney U
p-value, and the median RMS voltage of each motor on the circle (a motor the
tuning has switched off shows as a few mV).
"""

from __future__ import annotations

import argparse

import gantry_rs as g
import numpy as np
import polars as pl
from scipy.stats import mannwhitneyu
from tune_scales import runs  # the sibling script: a study's run files

METRICS = ("itae", "ate", "tesd", "contour_error_mean", "max_sync")


def per_contour(d: str, cfg: g.SimConfig) -> pl.DataFrame:
    rows = []
    for r in runs(d):
        p, c = g.optim.split_vector(r["best"], cfg)
        tr = g.simulate(p, "circle", c).trace
        rms = {k: float(np.sqrt(np.mean(tr[k].to_numpy() ** 2))) for k in ("ux", "uym", "uys")}
        for row in g.evaluate(p, config=c).iter_rows(named=True):
            rows.append({"alg": r["algorithm"], "seed": r["seed"], **rms, **row})
    return pl.DataFrame(rows)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("a")
    ap.add_argument("b")
    ap.add_argument("--a-conventions", default="paper")
    ap.add_argument("--b-conventions", default="spec")
    o = ap.parse_args()
    x = per_contour(o.a, g.SimConfig.preset(o.a_conventions))
    y = per_contour(o.b, g.SimConfig.preset(o.b_conventions))
    print(
        f"{len(runs(o.a))} runs under {o.a_conventions} against {len(runs(o.b))} under "
        f"{o.b_conventions}: medians (Mann-Whitney p)"
    )
    print(
        "| contour | "
        + " | ".join(f"{m} {o.a_conventions} | {o.b_conventions} | p" for m in METRICS)
        + " |"
    )
    for contour in (*g.CONTOUR_NAMES, "average"):
        xs, ys = x.filter(pl.col("contour") == contour), y.filter(pl.col("contour") == contour)
        cells = []
        for k in METRICS:
            p = mannwhitneyu(xs[k].to_numpy(), ys[k].to_numpy()).pvalue
            mx, my = np.median(xs[k].to_numpy()), np.median(ys[k].to_numpy())
            cells.append(f"{mx:.4g} | {my:.4g} | {p:.2g}")
        print(f"| {contour} | " + " | ".join(cells) + " |")
    for name, df in ((o.a_conventions, x), (o.b_conventions, y)):
        c = df.filter(pl.col("contour") == "circle")
        print(
            f"RMS voltage on the circle under {name} (median, min over runs): "
            + ", ".join(
                f"{k} {np.median(c[k].to_numpy()):.3f} V ({c[k].min():.3f})"
                for k in ("ux", "uym", "uys")
            )
        )


if __name__ == "__main__":
    main()
