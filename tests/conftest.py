"""Fixtures shared by the Python tests."""

import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def binary():
    """The gantry-tune binary: $GANTRY_TUNE, or the one a cargo build left
    (CI's `cargo test --features cli` builds it before the Python tests),
    built here if there is none."""
    env = os.environ.get("GANTRY_TUNE")
    if env:
        return env
    for profile in ("debug", "release"):
        b = ROOT / "target" / profile / "gantry-tune"
        if b.is_file():
            return str(b)
    subprocess.run(
        ["cargo", "build", "--features", "cli", "--bin", "gantry-tune"], cwd=ROOT, check=True
    )
    return str(ROOT / "target" / "debug" / "gantry-tune")
