"""What bounds the lane loop, from a machine model instead of the clock.

    cargo build --release --example fast_profile
    python benches/loop_mca.py [BINARY] [--mcpu znver3] [--spec] [--bottlenecks]

Runs `fast_profile 1 lanes` (one lane group of four candidates on the star,
10 001 samples; the paper conventions unless --spec) under
`valgrind --tool=callgrind --dump-instr=yes`, keeps the instructions of the
AVX2 lane loop (`run_avx2`) that run at least once per sample, each repeated
as many times per sample as it ran, and gives that one sample's instruction
stream to `llvm-mca` (Debian's `llvm` package) for the CPU model `--mcpu`.
Prints the instructions per sample, their memory operands (loads, stores,
and how many of each address the stack), the model's cycles per sample and
the resource pressure of its busiest units; with --bottlenecks also
llvm-mca's bottleneck analysis (how much of the time register
dependencies and each unit's pressure account for). The stream drops the branches
and keeps the program order of addresses, so the model's cycles are an
estimate; the counts are exact. Needs valgrind, objdump and llvm-mca, and a
CPU with AVX2 (the loop copy it reads).
"""

from __future__ import annotations

import argparse
import collections
import os
import re
import shutil
import subprocess
import sys
import tempfile

SAMPLES = 10_001
ADDR = re.compile(r"^(0x[0-9a-f]+|\+\d+|-\d+|\*)\s+(.*)$")


def hot_counts(profile: str, function: str) -> collections.Counter:
    """Instructions executed per address, within functions whose name holds
    ``function``, from a callgrind profile written with --dump-instr=yes
    (positions "instr line")."""
    counts: collections.Counter = collections.Counter()
    names: dict = {}
    fn, last, after_call = "", 0, False
    with open(profile) as f:
        for line in f:
            m = ADDR.match(line)
            if after_call:  # the cost line of a call: inclusive, not this code's
                after_call = False
                if m:
                    last = _address(m.group(1), last)
                continue
            if line.startswith("calls="):
                after_call = True
                continue
            if line.startswith(("fn=", "cfn=")):
                k = re.match(r"c?fn=\((\d+)\)\s*(.*)", line.strip())
                if k and k.group(2):
                    names[k.group(1)] = k.group(2)
                if line.startswith("fn=") and k:
                    fn = names.get(k.group(1), "")
                continue
            if not m:
                continue
            last = _address(m.group(1), last)
            parts = m.group(2).split()
            if parts and function in fn:
                counts[last] += int(parts[-1])
    return counts


def _address(token: str, last: int) -> int:
    if token.startswith("0x"):
        return int(token, 16)
    if token.startswith("+"):
        return last + int(token[1:])
    if token.startswith("-"):
        return last - int(token[1:])
    return last


def sample_stream(binary: str, counts: collections.Counter) -> list:
    """One sample's instructions (AT&T syntax), each repeated as often per
    sample as it ran; branches and calls left out."""
    hot = {a: c for a, c in counts.items() if c >= 0.9 * SAMPLES}
    if not hot:
        raise SystemExit("no instruction of the lane loop ran once per sample")
    dis = subprocess.run(
        [
            "objdump",
            "-d",
            "--no-show-raw-insn",
            "-M",
            "att",
            f"--start-address={min(hot)}",
            f"--stop-address={max(hot) + 16}",
            binary,
        ],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    stream = []
    for line in dis.splitlines():
        m = re.match(r"^\s*([0-9a-f]+):\s+(.*)$", line)
        addr = int(m.group(1), 16) if m else None
        if addr not in hot:
            continue
        ins = m.group(2).split("#")[0].strip()
        if ins.startswith(("j", "call", "ret")):
            continue
        stream += [ins] * max(1, round(hot[addr] / SAMPLES))
    return stream


def memory_operands(stream: list) -> dict:
    loads = stores = stack_loads = stack_stores = 0
    for ins in stream:
        op, _, args = ins.partition(" ")
        mem = re.findall(r"-?0x[0-9a-f]+\([^)]*\)|\([^)]*\)", args)
        if not mem:
            continue
        dst = re.split(r",(?![^(]*\))", args.strip())[-1]
        if "(" in dst and op.startswith(("vmov", "mov")):
            stores += 1
            stack_stores += "%rsp" in dst
        else:
            loads += 1
            stack_loads += any("%rsp" in m for m in mem)
    return {
        "loads": loads,
        "of them from the stack": stack_loads,
        "stores": stores,
        "of them to the stack": stack_stores,
    }


def mca(stream: list, mcpu: str, bottlenecks: bool = False) -> tuple:
    with tempfile.NamedTemporaryFile("w", suffix=".s", delete=False) as f:
        f.write("\n".join(stream) + "\n")
        path = f.name
    try:
        out = subprocess.run(
            ["llvm-mca", f"-mcpu={mcpu}", "-iterations=200", path]
            + (["-bottleneck-analysis"] if bottlenecks else []),
            capture_output=True,
            text=True,
            check=True,
        ).stdout
    finally:
        os.unlink(path)
    cycles = int(re.search(r"Total Cycles:\s+(\d+)", out).group(1)) / 200
    rthroughput = float(re.search(r"Block RThroughput:\s+([\d.]+)", out).group(1))
    units = re.findall(r"^\[([\d.]+)\]\s+-\s+(\S+)", out, re.M)
    row = out.split("Resource pressure per iteration:")[1].splitlines()[2]
    values = [float(v) if v != "-" else 0.0 for v in row.split()]
    pressure = sorted(zip((u for _, u in units), values), key=lambda p: -p[1])
    analysis = ""
    if bottlenecks and "Cycles with backend pressure" in out:
        head = "Cycles with backend pressure"
        analysis = head + out.split(head)[1].split("\n\n")[0]
    return cycles, rthroughput, pressure, analysis


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("binary", nargs="?", default="target/release/examples/fast_profile")
    ap.add_argument("--mcpu", default="znver3", help="llvm-mca's CPU model (default znver3)")
    ap.add_argument("--spec", action="store_true", help="the specification's conventions")
    ap.add_argument(
        "--bottlenecks", action="store_true", help="also llvm-mca's bottleneck analysis"
    )
    args = ap.parse_args()
    for tool in ("valgrind", "objdump", "llvm-mca"):
        if shutil.which(tool) is None:
            raise SystemExit(f"{tool} not found (apt-get install valgrind binutils llvm)")
    env = dict(os.environ, CONVENTIONS="spec" if args.spec else "paper")
    env.pop("GANTRY_RS_ISA", None)
    with tempfile.TemporaryDirectory() as d:
        profile = os.path.join(d, "cg.out")
        subprocess.run(
            [
                "valgrind",
                "--tool=callgrind",
                "--dump-instr=yes",
                f"--callgrind-out-file={profile}",
                args.binary,
                "1",
                "lanes",
            ],
            check=True,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            env=env,
        )
        counts = hot_counts(profile, "run_avx2")
    stream = sample_stream(args.binary, counts)
    total = sum(counts.values()) / SAMPLES
    print(f"lane loop (AVX2), {env['CONVENTIONS']} conventions, per sample of 4 candidates:")
    print(f"  instructions executed: {total:.0f} ({len(stream)} without branches)")
    for k, v in memory_operands(stream).items():
        print(f"  memory operands, {k}: {v}")
    cycles, rthroughput, pressure, analysis = mca(stream, args.mcpu, args.bottlenecks)
    print(f"  llvm-mca -mcpu={args.mcpu}: {cycles:.0f} cycles per sample, ", end="")
    print(f"resource bound {rthroughput:.0f} (block reciprocal throughput)")
    print("  busiest units (cycles per sample): ", end="")
    print(", ".join(f"{u} {v:.0f}" for u, v in pressure[:6]))
    if analysis:
        print("  " + analysis.replace("\n", "\n  "))


if __name__ == "__main__":
    sys.exit(main())
