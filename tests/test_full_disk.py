"""A full disk and a read-only file system under the writers: each ends
with one line naming the path (exit 2 on the command lines, OSError from
Python), leaves the file it would have replaced as it was, and leaves no
temporary file behind.

A file system of 64 KiB is mounted for each test (tmpfs): that needs root,
which is what this package's CI runs as; elsewhere these tests are skipped
(without root a directory can be made read-only but a disk cannot be
filled)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import gantry_rs as g
import pytest

SIZE = 64 * 1024


@pytest.fixture
def tiny(tmp_path):
    yield from _mounted(tmp_path / "tiny", SIZE)


@pytest.fixture
def small(tmp_path):
    """Room for a quick study's report (about 2 MB), not for two."""
    yield from _mounted(tmp_path / "small", 16 << 20)


def _mounted(d, size):
    if os.geteuid() != 0:
        pytest.skip("mounting a small file system needs root")
    d.mkdir()
    r = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(d)],
        capture_output=True,
        text=True,
    )
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    try:
        yield d
    finally:
        subprocess.run(["umount", "-l", str(d)], capture_output=True)


def _fill(d):
    """Fill the file system at ``d`` to the last byte."""
    with open(d / "filler", "wb", buffering=0) as f:
        for size in (4096, 1):
            try:
                while f.write(b"\0" * size):
                    pass
            except OSError:
                pass


def _readonly(d):
    subprocess.run(["mount", "-o", "remount,ro", str(d)], check=True, capture_output=True)


def _listing(d):
    return sorted(p.name for p in d.iterdir())


@pytest.mark.parametrize("state", ["full", "read-only"])
def test_python_writers_keep_the_old_file_and_leave_no_temporary(tiny, state):
    old = tiny / "kept.txt"
    old.write_text("the earlier contents")
    (state == "full" and _fill or _readonly)(tiny)
    before = _listing(tiny)
    with pytest.raises(OSError) as e:
        g._core.write_atomic(old, b"x" * (2 * SIZE))
    assert str(old) in str(e.value), str(e.value)
    assert old.read_text() == "the earlier contents"
    assert _listing(tiny) == before
    with pytest.raises(OSError) as e:
        g.export_controller(g.Params.paper("GWO"), tiny / "ctl", g.SimConfig.preset("paper"))
    assert str(tiny) in str(e.value), str(e.value)
    # At most the directory it was asked for (a full disk may still have
    # room for it), with nothing in it.
    assert set(_listing(tiny)) - set(before) <= {"ctl"}
    assert not (tiny / "ctl").exists() or not any((tiny / "ctl").iterdir())


@pytest.mark.parametrize("state", ["full", "read-only"])
@pytest.mark.parametrize("line", ["gantry-rs", "gantry-tune"])
def test_command_lines_end_in_one_line_naming_the_path(tiny, binary, tmp_path, state, line):
    prog = [binary] if line == "gantry-tune" else [sys.executable, "-m", "gantry_rs"]
    csv = Path(g.__file__).parent / "data" / "x.csv"  # the shipped sample experiment
    run_file = tiny / "run.toml"
    run_file.write_text('duration = 1.0\n[optimizer]\nalgorithm = "gwo"\n')
    before_text = run_file.read_text()
    (state == "full" and _fill or _readonly)(tiny)
    before = _listing(tiny)
    cases = [
        ["identify", str(csv), "--model", "x", "--out", str(run_file)],
        ["export", "--preset", "paper:GWO", "--out", str(tiny / "ctl")],
        ["simulate", "--preset", "paper:GWO", "--contour", "star", "--out", str(tiny / "sim")],
    ]
    for args in cases:
        r = subprocess.run([*prog, *args], capture_output=True, text=True, timeout=300)
        lines = [x for x in r.stderr.splitlines() if x.strip() and not x.startswith("warning")]
        assert r.returncode == 2, (args, r.returncode, r.stderr)
        assert len(lines) == 1 and str(tiny) in lines[0], (args, r.stderr)
        assert "Traceback" not in r.stderr and "panicked" not in r.stderr
        assert run_file.read_text() == before_text
        leftovers = set(_listing(tiny)) - set(before) - {"ctl", "sim"}
        assert not leftovers, (args, leftovers)
        for d in ("ctl", "sim"):
            # Nothing in it but the writers' lock file (kept by design).
            inside = set(_listing(tiny / d)) if (tiny / d).exists() else set()
            assert inside <= {".gantry-rs.lock"}, (args, d, inside)


def test_a_report_that_cannot_be_written_leaves_the_earlier_one_whole(small):
    out = small / "study"
    base = [sys.executable, "-m", "gantry_rs", "reproduce", "--quick", "--scheduler", "inline"]
    args = [*base, "--algorithms", "gwo", "--out", str(out)]
    r = subprocess.run(args, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    before = {p.relative_to(out).as_posix(): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    _fill(small)
    r = subprocess.run(args, capture_output=True, text=True, timeout=600)
    assert r.returncode == 2, (r.returncode, r.stderr)
    last = [x for x in r.stderr.splitlines() if x.strip()][-1]
    assert "No space left" in last and str(out) in last, r.stderr
    assert "Traceback" not in r.stderr
    after = {p.relative_to(out).as_posix(): p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert after == before
