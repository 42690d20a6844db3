"""Both command lines against generated argument lists and files: CSV and
TOML fuzz, non-regular files, missing and unwritable paths, numbers out of
range. Every outcome is exit 0, 2 or 130, a failure is one line on stderr,
and nothing prints a traceback or panics."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

#: Values an option may get: sensible, out of range, odd, huge.
NUMBERS = ["0", "1", "-1", "3", "1e308", "1e-320", "nan", "inf", "9223372036854775809", "x", ""]
NAMES = ["circle", "Star", "sqare", "heart,bow", "circle,circle", ",", "paper:GWO", "paper:XYZ"]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """A set of inputs, good and bad, that the generated arguments pick from."""
    d = tmp_path_factory.mktemp("fuzz")
    (d / "small.toml").write_text(
        'duration = 0.5\n[optimizer]\nalgorithm = "gwo"\niterations = 1\ncontours = ["star"]\n'
        "[optimizer.settings]\npopulation = 4\n"
    )
    (d / "junk.toml").write_text("ts = [\n[[[ \x00")
    (d / "unknown.toml").write_text("tss = 1e-3\n")
    (d / "bom.toml").write_bytes(b"\xef\xbb\xbfduration = 0.5\r\n")
    rows = "\n".join(f"{k * 1e-3},{(-1) ** (k // 7)},{k * 0.01}" for k in range(300))
    (d / "good.csv").write_text("t,u,y\n" + rows + "\n")
    (d / "empty.csv").write_text("")
    (d / "header.csv").write_text("t,u,y\n")
    (d / "text.csv").write_text("t,u,y\n0,1,2\n0.001,abc,3\n")
    (d / "ragged.csv").write_text("t,u,y\n0,1\n0.001,1,2,3,4\n")
    (d / "zeros.csv").write_text("t,u,y\n" + "\n".join(f"{k * 1e-3},1,0" for k in range(300)))
    (d / "params.json").write_text('{"x.ke": 1.0}')
    (d / "bad.json").write_text("[1, 2")
    (d / "adir").mkdir()
    (d / "afile").write_text("x")
    if hasattr(os, "mkfifo"):
        os.mkfifo(d / "fifo")
    os.symlink(d / "nowhere", d / "dangling")
    paths = [str(p) for p in sorted(d.iterdir())] + ["/dev/zero", "/nonexistent/x", ""]
    return d, paths


def _argv(draw, paths, out_dir):
    cmd = draw(
        st.sampled_from(["tune", "resume", "simulate", "evaluate", "identify", "export", "config"])
    )
    path = st.sampled_from(paths)
    value = st.one_of(st.sampled_from(NUMBERS), st.sampled_from(NAMES), path)
    options = {
        "tune": ["--config", "--algorithm", "--seed", "--objective", "--threads"],
        "resume": ["--threads"],
        "simulate": ["--config", "--params", "--preset", "--contour"],
        "evaluate": ["--config", "--params", "--preset", "--contours"],
        "identify": ["--columns", "--structure", "--resolution", "--offset", "--model", "--out"],
        "export": ["--config", "--params", "--preset", "--name"],
        "config": ["--print-default"],
    }[cmd]
    argv = [cmd]
    if cmd in ("resume", "identify") or draw(st.booleans()) and cmd in ("simulate", "evaluate"):
        argv.append(draw(path))
    for _ in range(draw(st.integers(0, 4))):
        opt = draw(st.sampled_from(options))
        argv += [opt] if opt == "--print-default" else [opt, draw(value)]
    if cmd in ("tune", "simulate", "export"):
        # Outputs go to a fresh directory, or to a path that cannot be one.
        argv += ["--out", draw(st.sampled_from([str(out_dir), *paths]))]
    return argv


@settings(
    max_examples=100,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
    derandomize=True,
)
@given(data=st.data(), line=st.sampled_from(["gantry-rs", "gantry-tune"]))
def test_generated_command_lines_end_in_exit_0_2_or_130_and_one_line(
    data, line, files, binary, tmp_path_factory
):
    d, paths = files
    out = tmp_path_factory.mktemp("out") / "o"
    argv = _argv(data.draw, paths, out)
    prog = [binary] if line == "gantry-tune" else [sys.executable, "-m", "gantry_rs"]
    env = {**os.environ, "RUST_BACKTRACE": "0"}
    try:
        r = subprocess.run(
            [*prog, *argv], capture_output=True, text=True, timeout=120, env=env, cwd=d
        )
    except subprocess.TimeoutExpired:
        pytest.fail(f"{line} {argv}: no answer in 120 s")
    where = f"{line} {argv}"
    hypothesis.event(f"{argv[0]} exit {r.returncode}")
    assert r.returncode in (0, 2, 130), (where, r.returncode, r.stderr[-2000:])
    assert "Traceback" not in r.stderr and "panicked" not in r.stderr, (where, r.stderr[-2000:])
    if r.returncode != 0:
        lines = [x for x in r.stderr.splitlines() if x.strip()]
        # clap's usage errors add tips, a usage line and a --help hint after
        # their one line; every other refusal is the one line.
        hints = ("Usage:", "For more information", "tip:", "  ")
        if lines and lines[0].startswith("error:"):
            lines = lines[:1] + [x for x in lines[1:] if not x.startswith(hints)]
        notes = ("using the run's config", "reading Table 4")
        lines = [x for x in lines if not x.startswith(notes)]
        assert len(lines) == 1, (where, r.stderr[-2000:])
        assert len(lines[0]) < 1000, (where, len(lines[0]))
    assert Path(d / "afile").read_text() == "x"  # no input was written over
