"""One error boundary per command line and one set of input rules: bad
input ends as one line naming the field (exit 2), Ctrl-C as one line with
exit 130 and what is kept, and numbers are numbers whatever their numpy type."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import gantry_rs as g
import numpy as np
import pytest


def _run(*args, **kw):
    return subprocess.run(
        [sys.executable, "-m", "gantry_rs", *args], capture_output=True, text=True, **kw
    )


@pytest.mark.parametrize(
    "args, field",
    [
        (["calibrate-paper", "--quick", "--algorithm", "foo"], "algorithm"),
        (["calibrate-paper", "--quick", "--seed", "-1"], "--seed"),
        (["presets", "--config", "/nonexistent/x.toml"], "/nonexistent/x.toml"),
        (["reproduce", "--quick", "--config", "/nonexistent/x.toml"], "/nonexistent/x.toml"),
    ],
)
def test_bad_input_is_one_line_with_exit_2(args, field, tmp_path):
    r = _run(*args, cwd=tmp_path, timeout=120)
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert field in lines[0], lines[0]


def test_ctrl_c_in_reproduce_is_one_line_saying_what_is_kept(tmp_path):
    p = subprocess.Popen(
        [sys.executable, "-m", "gantry_rs", "reproduce", "--quick", "--out", str(tmp_path / "r")],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120
    while not any((tmp_path / "r" / "runs").glob("*.json")) and p.poll() is None:
        assert time.monotonic() < deadline, "no run finished"
        time.sleep(0.05)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    if p.returncode == 0:
        pytest.skip("the study finished before the signal")  # pragma: no cover
    assert p.returncode == 130, err
    assert "Traceback" not in err
    last = err.strip().splitlines()[-1]
    assert last.startswith("gantry-rs reproduce: interrupted") and "runs/" in last, err


def test_numpy_scalars_are_numbers_and_threads_are_checked_by_name():
    a = g.SimConfig(ts=np.float32(1e-3), duration=np.float64(0.5), oustaloup={"n": np.int64(4)})
    b = g.SimConfig(ts=float(np.float32(1e-3)), duration=0.5, oustaloup={"n": 4})
    assert a == b and type(a.ts) is float
    with pytest.raises(g.ConfigError, match="ts: expected a number.*object"):
        g.SimConfig(ts=object())
    p = g.Params.paper("GWO")
    cfg = g.SimConfig(duration=0.2)
    for bad, what in (
        (-1, "must be >= 1"),
        (0, "must be >= 1"),
        (10**400, "401 digits"),
        (1025, "at most 1024, got 1025"),
    ):
        with pytest.raises(g.ConfigError, match=f"threads: .*{what}"):
            g.evaluate(p, contours=["circle"], config=cfg, threads=bad)
    with pytest.raises(g.ConfigError, match="threads: must be an integer"):
        g.evaluate(p, contours=["circle"], config=cfg, threads=2.5)
    assert (
        g.evaluate(p, contours=["circle"], config=cfg, threads=np.int64(1)).height == 2
    )  # and the average


def test_a_contour_listed_twice_is_refused_as_run_files_refuse_it():
    cfg = g.SimConfig(duration=0.2)
    with pytest.raises(g.ContourError, match="'star' is listed twice"):
        g.evaluate(g.Params.paper("GWO"), contours=["star", "Star"], config=cfg)
    with pytest.raises(g.ContourError, match="listed twice"):
        g.tune("gwo", contours=["star", "star"], config=cfg, iterations=1, population=4)
