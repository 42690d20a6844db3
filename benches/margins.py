"""The loop margins of each algorithm's best gains in one or more study
directories (written by ``gantry-rs reproduce --out DIR``), linearised at
the origin (docs/diagnostics.md).

    python benches/margins.py reproduction [another-study ...]

Reads each exported controller (``controllers/<algorithm>/gantry_fofpid.json``:
the best vector and the config it runs under) and prints each axis loop's
phase margin, gain margin, gain reduction margin, Ms and whether the linear
closed loop is stable.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import gantry_rs as g


def f(v: object) -> str:
    return "-" if v is None else f"{v:.2f}"


def main() -> None:
    dirs = [Path(d) for d in sys.argv[1:]] or [Path("reproduction")]
    for d in dirs:
        for path in sorted(d.glob("controllers/*/gantry_fofpid.json")):
            doc = json.loads(path.read_text())
            cfg = g.SimConfig.from_dict(doc["config"])
            vector = [v for _, v in doc["parameters"]]
            rows = {r["loop"]: r for r in g.diagnose(vector, cfg).iter_rows(named=True)}
            cells = [
                f"{name}: PM {f(r['phase_margin_deg'])} deg, GM {f(r['gain_margin_db'])} dB, "
                f"reduction {f(r['gain_reduction_db'])} dB, Ms {f(r['ms'])}, "
                f"{'stable' if r['stable'] else 'UNSTABLE'}"
                for name, r in ((k, rows[k]) for k in ("x", "ym", "ys"))
            ]
            print(f"{d.name} {path.parent.name} ({cfg.objective.kind}): " + " | ".join(cells))


if __name__ == "__main__":
    main()
