"""Command line: ``python -m gantry_rs [presets] [--config FILE] [--out CSV]``.

``presets`` (the default) runs the paper's Table 4 gains in this simulator on
the four contours and prints them beside the paper's Table 5.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import List, Optional

import polars as pl

from . import paper
from .config import SimConfig
from .params import PRESETS
from .results import evaluate


def presets_table(config: Optional[SimConfig] = None) -> pl.DataFrame:
    """Every Table 4 preset on every contour, joined with the paper's Table 5."""
    cfg = config or SimConfig()
    frames = []
    for name, params in PRESETS.items():
        df = evaluate(params, config=cfg).with_columns(pl.lit(name).alias("algorithm"))
        frames.append(df)
    ours = pl.concat(frames).select(
        "algorithm",
        "contour",
        "ate",
        "tesd",
        "itae",
        "max_sync",
        "contour_error_mean",
        "diverged",
    )
    return ours.join(paper.table5(), on=["algorithm", "contour"], how="left")


def main(argv: Optional[List[str]] = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m gantry_rs", description=__doc__)
    sub = ap.add_subparsers(dest="command")
    p = sub.add_parser("presets", help="the paper's Table 4 gains in this simulator vs Table 5")
    for parser in (ap, p):
        parser.add_argument("--config", help="TOML config file (SimConfig schema)")
        parser.add_argument("--out", help="also write the table to this CSV file")
    args = ap.parse_args(argv)
    cfg = SimConfig()
    if args.config:
        with open(args.config, encoding="utf-8") as fh:
            cfg = SimConfig.from_toml(fh.read())
    t0 = time.perf_counter()
    table = presets_table(cfg)
    dt = time.perf_counter() - t0
    with pl.Config(tbl_rows=-1, tbl_cols=-1, float_precision=4, tbl_width_chars=200):
        print("Paper Table 4 gains simulated here (ate, tesd, itae) beside Table 5 (paper_*)")
        print(table)
    print(f"{len(PRESETS)} presets x 4 contours in {dt:.2f} s", file=sys.stderr)
    if args.out:
        table.write_csv(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
