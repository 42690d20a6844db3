"""Compare two `reproduce` studies run with and without `--tune-scales`.

    python -m gantry_rs reproduce --seeds 10 --out A
    python -m gantry_rs reproduce --seeds 10 --tune-scales --out B
    python benches/tune_scales.py A B [--conventions paper | --config FILE]

Each run's best is evaluated on the four contours under its own scales
(`gantry_rs.optim.split_vector`); the script prints, per contour, the medians of
ITAE, ATE, TESD and max sync on both sides with a Mann-Whitney U p-value,
the median fitness per algorithm, and, for the tuned side, which Y carriage
is the weak one (the smaller u_scale / e_scale) with its RMS voltage on the
circle.
"""

from __future__ import annotations

import argparse
import glob
import json

import gantry_rs as g
import numpy as np
import polars as pl
from scipy.stats import mannwhitneyu


def runs(d: str):
    return [json.load(open(f)) for f in sorted(glob.glob(f"{d}/runs/*.json"))]


def per_contour(d: str, cfg: g.SimConfig) -> pl.DataFrame:
    rows = []
    for r in runs(d):
        p, c = g.optim.split_vector(r["best"], cfg)
        for row in g.evaluate(p, config=c).iter_rows(named=True):
            rows.append({"alg": r["algorithm"], "fitness": r["fitness"], **row})
    return pl.DataFrame(rows)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("fixed")
    ap.add_argument("tuned")
    ap.add_argument("--conventions", default="spec")
    ap.add_argument("--config", help="the TOML config both studies ran under (--config)")
    a = ap.parse_args()
    if a.config:
        with open(a.config, encoding="utf-8") as f:
            base = g.SimConfig.from_toml(f.read())
    else:
        base = g.SimConfig.preset(a.conventions)
    tuned_cfg = base.replace(tune_scales=True)
    x, y = per_contour(a.fixed, base), per_contour(a.tuned, tuned_cfg)
    print("contour | metric: fixed scales -> tuned scales (Mann-Whitney p)")
    for contour in (*g.CONTOUR_NAMES, "average"):
        xs, ys = x.filter(pl.col("contour") == contour), y.filter(pl.col("contour") == contour)
        cells = []
        for k in ("itae", "ate", "tesd", "max_sync"):
            p = mannwhitneyu(xs[k].to_numpy(), ys[k].to_numpy()).pvalue
            cells.append(f"{k} {np.median(xs[k]):.4g} -> {np.median(ys[k]):.4g} (p {p:.2g})")
        print(f"{contour}: " + " | ".join(cells))
    print("median fitness per algorithm")
    for alg in sorted(set(x["alg"])):
        fx = x.filter((pl.col("alg") == alg) & (pl.col("contour") == "average"))["fitness"]
        fy = y.filter((pl.col("alg") == alg) & (pl.col("contour") == "average"))["fitness"]
        print(f"  {alg}: {np.median(fx):.1f} -> {np.median(fy):.1f}")
    print("tuned side: the weak Y carriage (smaller log10 u_scale - log10 e_scale)")
    for r in runs(a.tuned):
        v = np.asarray(r["best"][-9:]).reshape(3, 3)
        weak = "master" if v[1, 2] - v[1, 0] < v[2, 2] - v[2, 0] else "slave"
        p, c = g.optim.split_vector(r["best"], tuned_cfg)
        tr = g.simulate(p, "circle", c).trace
        rms = {k: float(np.sqrt(np.mean(tr[k].to_numpy() ** 2))) for k in ("uym", "uys")}
        print(
            f"  {r['algorithm']} seed {r['seed']}: fitness {r['fitness']:.0f}, weak {weak}, "
            f"RMS u master {rms['uym']:.3f} V, slave {rms['uys']:.3f} V, "
            f"log10 scales ym {np.round(v[1], 2).tolist()} ys {np.round(v[2], 2).tolist()}"
        )


if __name__ == "__main__":
    main()
