"""The four optimisers under the paper's ITAE against the effort objective,
on the ideal loop and with the realism options on, at the paper's budget
(population 30 x 200 iterations + 1), one seed, under the paper preset.

    python benches/effort_retune.py [--seed 0] [--realism fitted|none]

For each algorithm and tuning objective, the best gains' ATE, max sync,
RMS du per axis and saturation on each of the four contours (and the
average), simulated under the evaluation conditions named in the table's
title; then the ITAE-only gains and the effort gains evaluated with the
realism on. The realism is a fit of Table 6 by ``calibrate-paper
--experiments`` before friction joined it (encoder 1 um, noise 2.17 um,
cogging 0.054 V, no delay) plus a one-sample delay and a 16-bit DAC, which a
real servo loop has.
"""

from __future__ import annotations

import argparse
import time

import gantry_rs as g
import polars as pl

ALGS = ("pso", "iwo", "gwo", "bbo")
COLS = [
    "contour",
    "itae",
    "ate",
    "max_sync",
    "du_rms_x",
    "du_rms_ym",
    "du_rms_ys",
    "saturation_fraction",
    "chatter",
]
REALISM = g.config.Realism(
    encoder_resolution=1.0,
    noise_std=2.17,
    cogging=(0.054, 0.054, 0.054),
    delay=1,
    dac_bits=16,
)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    paper = g.SimConfig.preset("paper")
    real = paper.replace(realism=REALISM)
    runs = {}
    t0 = time.perf_counter()
    for tune_cfg, label in ((paper, "ideal"), (real, "realism")):
        for kind in ("itae", "effort"):
            if label == "realism" and kind == "itae":
                continue  # the ITAE gains are re-evaluated with realism below
            for a in ALGS:
                r = g.tune(a, config=tune_cfg, seed=args.seed, objective=kind)
                runs[(a, kind, label)] = r.best
                print(f"tuned {a} {kind} on the {label} loop: fitness {r.fitness:.1f}", flush=True)
    print(f"tuning took {time.perf_counter() - t0:.1f} s")
    frames = []
    for (a, kind, label), best in runs.items():
        for eval_label, cfg in (("ideal", paper), ("realism", real)):
            df = g.evaluate(best, config=cfg).select(COLS)
            frames.append(
                df.with_columns(
                    pl.lit(a.upper()).alias("algorithm"),
                    pl.lit(f"{kind} on {label}").alias("tuned"),
                    pl.lit(eval_label).alias("evaluated"),
                )
            )
    out = pl.concat(frames).select("algorithm", "tuned", "evaluated", *COLS)
    with pl.Config(tbl_rows=-1, tbl_cols=-1, float_precision=3, tbl_width_chars=250):
        for ev in ("ideal", "realism"):
            print(f"\nevaluated on the {ev} loop")
            print(out.filter(pl.col("evaluated") == ev).drop("evaluated"))
    out.write_csv("effort_retune.csv")
    print("wrote effort_retune.csv")


if __name__ == "__main__":
    main()
