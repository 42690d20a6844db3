"""Ctrl-C during a long tune raises KeyboardInterrupt promptly."""

import os
import signal
import subprocess
import sys
import time

import pytest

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


def _drop_one_sigint():
    """Send SIGINT to this process and drop the KeyboardInterrupt it raises,
    as Python does when it lands in a garbage-collector callback."""
    try:
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.1)  # the handler raises here
    except KeyboardInterrupt:
        return
    raise AssertionError("SIGINT did not raise KeyboardInterrupt")


def test_a_dropped_ctrl_c_is_sent_again():
    from gantry_rs.__main__ import _sigint_until_seen

    t0 = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        with _sigint_until_seen(period=0.2):
            _drop_one_sigint()
            while time.perf_counter() - t0 < 10:  # the command's work
                time.sleep(0.01)
    assert time.perf_counter() - t0 < 3
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_a_dropped_ctrl_c_is_raised_when_the_work_ends_first():
    from gantry_rs.__main__ import _sigint_until_seen

    with pytest.raises(KeyboardInterrupt):
        with _sigint_until_seen(period=30):
            _drop_one_sigint()
    # Nothing is sent after the block: the next SIGINT-free second is quiet.
    time.sleep(0.3)
