"""Time the exported C controller: nanoseconds per call of `<name>_step`.

Exports a parameter set (the paper's GWO gains under the recovered
conventions by default), compiles it with the system's C compiler at -O2
without contraction, replays one recorded 10 s run (10 001 samples, held in
memory) through the step many times, and prints the time per call, the
share of a 1 kHz sample period it takes, and the state's size.

    python benches/export_timing.py [--conventions paper|spec] [--repeats 200]
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import tempfile
from pathlib import Path

import gantry_rs as g

HARNESS = r"""
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "ctl.h"

int main(int argc, char **argv)
{
    int repeats = atoi(argv[1]), n = 0, cap = 1 << 15, r, k;
    double *in = malloc(sizeof(double) * 5 * cap), u[3], sink = 0.0;
    struct timespec t0, t1;
    ctl_state st;
    while (n < cap && scanf("%la %la %la %la %la", &in[5 * n], &in[5 * n + 1], &in[5 * n + 2],
                            &in[5 * n + 3], &in[5 * n + 4]) == 5)
        n++;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (r = 0; r < repeats; r++) {
        ctl_init(&st);
        for (k = 0; k < n; k++) {
            const double *s = &in[5 * k];
            ctl_step(&st, s[0], s[1], s[2], s[3], s[4], u);
            sink += u[0] + u[1] + u[2];
        }
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    printf("%d %.3f %zu %g\n", n,
           ((t1.tv_sec - t0.tv_sec) * 1e9 + (t1.tv_nsec - t0.tv_nsec)) / ((double)repeats * n),
           sizeof(ctl_state), sink);
    return 0;
}
"""


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--conventions", choices=("paper", "spec"), default="paper")
    ap.add_argument("--repeats", type=int, default=200)
    args = ap.parse_args()
    cfg = g.SimConfig.preset("paper") if args.conventions == "paper" else g.SimConfig()
    p = g.Params.paper("GWO")
    cc = shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
    if cc is None:
        raise SystemExit("no C compiler on PATH")
    with tempfile.TemporaryDirectory() as d:
        e = g.export_controller(p, d, config=cfg, name="ctl")
        main_c = Path(d) / "time.c"
        main_c.write_text(HARNESS)
        exe = Path(d) / "time"
        flags = ["-std=c99", "-O2", "-ffp-contract=off"]
        subprocess.run(
            [
                cc,
                *flags,
                "-D_POSIX_C_SOURCE=199309L",
                "-I",
                d,
                str(main_c),
                str(e.source),
                "-lm",
                "-o",
                str(exe),
            ],
            check=True,
        )
        tr = g.simulate(p, "star", cfg).trace.select("rx", "ry", "x", "ym", "ys")
        text = "".join(" ".join(v.hex() for v in row) + "\n" for row in tr.iter_rows())
        out = subprocess.run(
            [str(exe), str(args.repeats)], input=text, capture_output=True, text=True, check=True
        )
        n, ns, size, _ = out.stdout.split()
    print(
        f"exported controller ({args.conventions} conventions, GWO gains), {cc} {' '.join(flags)}"
    )
    print(
        f"  {n} samples x {args.repeats} repeats: {float(ns):.1f} ns per step "
        f"({100 * float(ns) * 1e-9 / cfg.ts:.4f} % of a {1 / cfg.ts:.0f} Hz period); "
        f"state {size} bytes"
    )


if __name__ == "__main__":
    main()
