"""Instructions per sample of the fast loops, counted by callgrind (repeatable
to the instruction, unlike time on a shared machine).

    cargo build --release --example fast_profile
    python benches/instructions.py [target/release/examples/fast_profile]

Runs `fast_profile` under `valgrind --tool=callgrind` twice per loop and takes
the difference, so set-up (building the contours) cancels: one candidate and
a lane group of four over 3 and 13 runs of the star (10 001 samples each;
the difference divided by 10 runs x 10 001 samples), and the 30 x 4-contour
population on one thread over 1 and 3 evaluations (the difference halved).
Each with AVX2 (where the CPU has it) and with GANTRY_RS_ISA=baseline.
"""

import os
import re
import subprocess
import sys
import tempfile


def instructions(binary: str, args: list, env: dict) -> int:
    with tempfile.TemporaryDirectory() as d:
        out = os.path.join(d, "cg.out")
        subprocess.run(
            ["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", binary, *args],
            check=True,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            env=env,
        )
        text = open(out).read()
    m = re.search(r"^(?:summary|totals):\s+(\d+)", text, re.M)
    if not m:
        raise SystemExit(f"no instruction total in callgrind's output for {args}")
    return int(m.group(1))


def main() -> None:
    binary = sys.argv[1] if len(sys.argv) > 1 else "target/release/examples/fast_profile"
    loops = [
        ("one candidate, per sample", [], (3, 13), 10 * 10_001),
        ("lane group of 4, per sample", ["lanes"], (3, 13), 10 * 10_001),
        ("30 x 4 population, 1 thread, per evaluation", ["population", "1"], (1, 3), 2),
    ]
    for isa in ("avx2", "baseline"):
        env = dict(os.environ)
        if isa == "baseline":
            env["GANTRY_RS_ISA"] = "baseline"
        for name, mode, (a, b), per in loops:
            lo = instructions(binary, [str(a), *mode], env)
            hi = instructions(binary, [str(b), *mode], env)
            print(f"{isa:8s}  {name:45s} {(hi - lo) / per:14,.0f}")


if __name__ == "__main__":
    main()
