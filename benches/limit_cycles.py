"""What "chatter" is in the ITAE-tuned controllers: for each algorithm's best
gains in a study's output directory (``gantry-rs reproduce --out DIR``), and
for the paper's own gains, the dominant frequency, the range and the RMS
sample-to-sample change of each axis's voltage after the first 2 s, on the
circle and the heart, under the study's conventions (the report's preset).

    python benches/limit_cycles.py reproduction

Prints one line per axis whose RMS du exceeds the chatter threshold."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import gantry_rs as g
import numpy as np


def _line(name: str, params: g.Params, cfg: g.SimConfig) -> None:
    for contour in ("circle", "heart"):
        r = g.simulate(params, contour, cfg)
        for axis in ("ux", "uym", "uys"):
            u = r.trace[axis].to_numpy()[int(2.0 / cfg.ts) :]
            du = float(np.sqrt(np.mean(np.diff(u) ** 2)))
            if du <= g.results.CHATTER_DU_RMS:
                continue
            f = np.fft.rfftfreq(len(u), cfg.ts)
            a = np.abs(np.fft.rfft(u - u.mean()))
            k = int(a[5:].argmax()) + 5
            print(
                f"{name:10} {contour:7} {axis:4} peak {f[k]:6.1f} Hz  "
                f"u {u.min():6.2f} .. {u.max():5.2f} V  RMS du {du:.2f} V/sample"
            )


def main(out: str) -> None:
    cfg = g.SimConfig.preset("paper")
    for path in sorted((Path(out) / "runs").glob("*-seed0.json")):
        best = json.loads(path.read_text())["best"]
        _line(path.stem.split("-")[0].upper(), g.Params.from_vector(best), cfg)
    p, pcfg = g.calibration.paper_case("GWO")
    _line("paper GWO", p, pcfg)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "reproduction")
