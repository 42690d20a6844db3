"""Each algorithm's best gains in one or more study directories (written by
``gantry-rs reproduce --out DIR``) on a held-out set of perturbed plants
(docs/robustness.md), beside the nominal plant.

    python benches/held_out.py reproduction [another-study ...] [--n 20] [--spread 0.2]

Reads each exported controller (``controllers/<algorithm>/gantry_fofpid.json``:
the best vector and its config); prints the nominal worst-contour ATE and
RMS du, then mean, 95th percentile and worst ATE, worst sync and RMS du,
and how many runs chattered, over ``--n`` plants whose models' gains and
poles are scaled by up to ``--spread`` (seed 0).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import gantry_rs as g
import polars as pl


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dirs", nargs="*", default=["reproduction"])
    ap.add_argument("--n", type=int, default=20)
    ap.add_argument("--spread", type=float, default=0.2)
    args = ap.parse_args()
    for d in map(Path, args.dirs):
        for path in sorted(d.glob("controllers/*/gantry_fofpid.json")):
            doc = json.loads(path.read_text())
            cfg = g.SimConfig.from_dict(doc["config"])
            v = [x for _, x in doc["parameters"]]
            nom = g.evaluate(v, list(g.CONTOUR_NAMES), cfg).filter(pl.col("contour") != "average")
            du = nom.select(pl.max_horizontal("du_rms_x", "du_rms_ym", "du_rms_ys")).max().item()
            r = g.robustness(v, cfg, n=args.n, gain=args.spread, poles=args.spread)
            s = r.summary.row(0, named=True)
            print(
                f"{d.name} {path.parent.name} ({cfg.objective.kind}): nominal worst ATE "
                f"{nom['ate'].max():.1f} um, worst RMS du {du:.3f} | held out: ATE mean "
                f"{s['ate_mean']:.1f} / p95 {s['ate_p95']:.1f} / worst {s['ate_worst']:.1f} um, "
                f"sync worst {s['max_sync_worst']:.0f} um, RMS du worst {s['du_rms_worst']:.3f}, "
                f"chattered {s['chattered']}/{s['runs']}, diverged {s['diverged']}"
            )


if __name__ == "__main__":
    main()
