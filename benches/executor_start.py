"""What the study's executor costs by itself: start it, run one task per
worker (each imports the package, as a run does), close it; wall time and
the CPU time of this process and its children, per round.

    python benches/executor_start.py [--rounds 3] [--workers 2]

Each round runs in a fresh interpreter (so no import is already done), the
local pool first and then, if Dask is installed, a Dask ``LocalCluster`` of
as many single-threaded worker processes (the study's default executor
before the local pool).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

CHILD = r"""
import json, resource, sys, time
t0 = time.perf_counter()
kind, workers = sys.argv[1], int(sys.argv[2])

def task(x):
    import gantry_rs  # what each run's worker imports first
    return x

if __name__ == "__main__":
    if kind == "pool":
        from gantry_rs.study import local_pool
        with local_pool(workers) as pool:
            pool(task, range(workers))
    else:
        import distributed
        cluster = distributed.LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None
        )
        client = distributed.Client(cluster)
        client.gather(client.map(task, range(workers), pure=False))
        client.close()
        cluster.close()
    wall = time.perf_counter() - t0
    me = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime
    print(json.dumps({"wall": wall, "cpu": cpu}))
"""


def measure(kind: str, workers: int) -> dict:
    # A file, not ``-c``: the pool's spawned workers import the task from it.
    with tempfile.TemporaryDirectory() as d:
        script = Path(d) / "executor_child.py"
        script.write_text(CHILD, encoding="utf-8")
        r = subprocess.run(
            [sys.executable, str(script), kind, str(workers)],
            capture_output=True,
            text=True,
            check=True,
        )
    return json.loads(r.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    try:
        import distributed  # noqa: F401

        kinds = ["pool", "dask"]
    except ImportError:
        kinds = ["pool"]
        print("Dask not installed: the local pool alone")
    for i in range(args.rounds):
        for kind in kinds:
            m = measure(kind, args.workers)
            name = "local pool" if kind == "pool" else "Dask LocalCluster"
            print(f"round {i + 1}: {name:18s} {m['wall']:.2f} s wall, {m['cpu']:.2f} CPU-s")


if __name__ == "__main__":
    main()
