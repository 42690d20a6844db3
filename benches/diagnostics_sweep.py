"""The linearised loop against the simulated small-signal loop, under both
fuzzy inferences: the real controller (gantry_rs.Controller) around the X
plant discretised by scipy (zero-order hold), a sinusoid of 1e-3 um on the
reference, the first harmonic of the position over the second half of 30
periods, against L / (1 + L) from gantry_rs.diagnostics.loop_response.

    python benches/diagnostics_sweep.py [--gains PSO]

Prints, per frequency, the relative difference for the product t-norm (the
surface is linear near the origin) and the min t-norm (the default; its
surface is kinked between the inputs).
"""

from __future__ import annotations

import argparse
import math

import gantry_rs as g
import numpy as np
import scipy.signal as signal


def sweep(p, cfg, w, amplitude=1e-3, periods=30):
    a, b, c, _, _ = signal.cont2discrete(
        signal.tf2ss(np.array(cfg.plant.x.num, float), np.array(cfg.plant.x.den, float)),
        cfg.ts,
        method="zoh",
    )
    ctl = g.Controller(p, cfg)
    n = int(periods * 2 * math.pi / (w * cfg.ts)) + 2000
    x = np.zeros((a.shape[0], 1))
    y = np.empty(n)
    for k in range(n):
        y[k] = float((c @ x)[0, 0])
        u = ctl.step(amplitude * math.sin(w * k * cfg.ts), 0.0, y[k], 0.0, 0.0)[0]
        x = a @ x + b * u
    kk = np.arange(n)
    m = kk >= n // 2
    basis = np.column_stack([np.sin(w * kk * cfg.ts), np.cos(w * kk * cfg.ts), np.ones(n), kk])
    s, co, *_ = np.linalg.lstsq(basis[m], y[m], rcond=None)[0]
    return (s + 1j * co) / amplitude


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--gains", default="PSO", help="the paper's gains to use (PSO)")
    args = ap.parse_args()
    p, cfg = g.calibration.paper_case(args.gains)
    ws = np.array([20.0, 80.0, 150.0, 300.0, 1000.0])
    print(f"X loop of the paper's {args.gains} gains; |measured / linear - 1|")
    print(f"{'w (rad/s)':>10} {'product t-norm':>16} {'min t-norm':>12}")
    for k, w in enumerate(ws):
        diffs = []
        for fuzzy in ({"t_norm": "product", "aggregation": "sum"}, {}):
            c = cfg.replace(fuzzy=fuzzy) if fuzzy else cfg
            lin = g.diagnostics.loop_response(p, c, ws)["x"][k]
            diffs.append(abs(sweep(p, c, w) / (lin / (1 + lin)) - 1))
        print(f"{w:>10.0f} {diffs[0]:>16.2e} {diffs[1]:>12.4f}")


if __name__ == "__main__":
    main()
