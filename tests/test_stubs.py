"""The hand-written `_core.pyi` matches the compiled extension (mypy stubtest)."""

import subprocess
import sys


def test_core_stub_matches_runtime():
    r = subprocess.run(
        [sys.executable, "-m", "mypy.stubtest", "gantry_rs._core"],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stdout + r.stderr
