"""Nominal against robust tuning, judged on held-out plants
(docs/robustness.md): each algorithm tuned on the nominal plant, and on a
plant set (the nominal plant and ``--train`` seeded perturbations, seed 1,
its worst case), then each best run on a fresh set of ``--n`` plants
(seed 0, the held-out set of ``benches/held_out.py``).

    python benches/robust_tuning.py [--objective constrained] [--train 8] [--n 20]
        [--no-early-abandoning]

Prints, per algorithm and tuning, the nominal worst-contour ATE and worst
axis RMS du, the held-out mean, 95th percentile and worst ATE, the worst
sync error and RMS du, how many runs chattered, and the tuning time.
Under the paper's preset and budget (6030 evaluations), seed 0.
"""

from __future__ import annotations

import argparse
import time

import gantry_rs as g
import polars as pl


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objective", default="constrained")
    ap.add_argument("--aggregate", default="worst", choices=("mean", "worst", "cvar"))
    ap.add_argument("--train", type=int, default=8)
    ap.add_argument("--n", type=int, default=20)
    ap.add_argument("--spread", type=float, default=0.2)
    ap.add_argument("--algorithms", default="pso,iwo,gwo,bbo")
    ap.add_argument(
        "--no-early-abandoning",
        action="store_true",
        help="evaluate every row whole (the same results; compares the tuning times)",
    )
    args = ap.parse_args()
    base = g.SimConfig.preset("paper")
    train = g.PlantSet(
        perturbed=args.train,
        seed=1,
        gain_spread=args.spread,
        pole_spread=args.spread,
        aggregate=args.aggregate,
        cvar_level=0.5,
    )
    contours = list(g.CONTOUR_NAMES)
    print(
        f"objective {args.objective}; robust: the nominal plant and {args.train} perturbed "
        f"(seed 1, spread {args.spread}), {args.aggregate}; held out: {args.n} plants (seed 0)"
    )
    print(
        "| algorithm | tuned | nominal worst ATE (um) / RMS du | held out ATE mean / p95 / worst "
        "(um) | worst sync (um) | worst RMS du | chattered | tuning (s) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for alg in args.algorithms.split(","):
        for label, plants in (("nominally", None), ("robustly", train)):
            t = time.perf_counter()
            r = g.tune(
                alg,
                contours,
                base,
                max_evaluations=6030,
                objective=args.objective,
                plants=plants,
                progress=False,
                early_abandoning=not args.no_early_abandoning,
            )
            took = time.perf_counter() - t
            cfg = r.config.replace(plant_set=g.PlantSet())
            nom = g.evaluate(r.best, contours, cfg).filter(pl.col("contour") != "average")
            du = nom.select(pl.max_horizontal("du_rms_x", "du_rms_ym", "du_rms_ys")).max().item()
            h = g.robustness(r.best, cfg, n=args.n, gain=args.spread, poles=args.spread)
            s = h.summary.row(0, named=True)
            print(
                f"| {alg.upper()} | {label} | {nom['ate'].max():.1f} / {du:.3f} | "
                f"{s['ate_mean']:.1f} / {s['ate_p95']:.1f} / {s['ate_worst']:.1f} | "
                f"{s['max_sync_worst']:.0f} | {s['du_rms_worst']:.3f} | "
                f"{s['chattered']} of {s['runs']} | {took:.0f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
