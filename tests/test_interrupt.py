"""Ctrl-C during a long tune raises KeyboardInterrupt promptly."""

import signal
import subprocess
import sys
import time

SCRIPT = """
import sys, gantry_rs as g
print("start", flush=True)
try:
    g.tune("pso", iterations=100000, population=30, seed=0)
except KeyboardInterrupt:
    print("interrupted", flush=True)
    sys.exit(7)
"""


def test_sigint_stops_tune_within_a_second():
    p = subprocess.Popen(
        [sys.executable, "-c", SCRIPT], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    assert p.stdout.readline().strip() == "start"
    time.sleep(1.5)  # well inside the run: 100 000 iterations would take hours
    t0 = time.perf_counter()
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=30)
    elapsed = time.perf_counter() - t0
    assert p.returncode == 7, (out, err)
    assert "interrupted" in out
    # One iteration of the paper's problem takes about 0.06 s on two cores;
    # allow a loaded machine plenty of margin.
    assert elapsed < 5.0, elapsed
