"""One command line: gantry-rs runs gantry-tune's subcommands with the same
code, so the same run file gives the same run directory on both; evaluate
and export take a run directory and use its config; --version and help
work on both; global flags act only where they do something."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import gantry_rs as g
import numpy as np
import polars as pl
import pytest

SMALL = (
    'duration = 1.0\n[optimizer]\nalgorithm = "gwo"\niterations = 4\ncontours = ["star"]\n'
    "[optimizer.settings]\npopulation = 5\n"
)

#: best.json fields that record when and how fast, not what.
_TIMING = {"wall_time_s", "elapsed_s", "started", "finished", "git", "version"}


def _gantry_rs(*args, **kw):
    return subprocess.run(
        [sys.executable, "-m", "gantry_rs", *args], capture_output=True, text=True, **kw
    )


def _files(d):
    return sorted(p.relative_to(d).as_posix() for p in d.rglob("*") if p.is_file())


def test_both_command_lines_write_the_same_run_directory(binary, tmp_path):
    cfg = tmp_path / "run.toml"
    cfg.write_text(SMALL)
    a, b = tmp_path / "py", tmp_path / "bin"
    r = _gantry_rs("tune", "--config", str(cfg), "--out", str(a), timeout=300)
    assert r.returncode == 0, r.stderr
    r2 = subprocess.run(
        [binary, "tune", "--config", str(cfg), "--out", str(b)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r2.returncode == 0, r2.stderr
    assert _files(a) == _files(b)
    for name in _files(a):
        if name == "best.json":
            ja, jb = (json.loads((d / name).read_text()) for d in (a, b))
            for k in _TIMING:
                ja.pop(k, None)
                jb.pop(k, None)
            assert ja == jb
        elif name.endswith(".csv") and "history" in name:
            ha, hb = pl.read_csv(a / name), pl.read_csv(b / name)
            keep = [c for c in ha.columns if "elapsed" not in c and "time" not in c]
            assert ha.select(keep).equals(hb.select(keep))
        elif name.endswith((".csv", ".toml")):
            assert (a / name).read_text() == (b / name).read_text(), name
    # Both say where the best went, terminal or not.
    for err, d in ((r.stderr, a), (r2.stderr, b)):
        assert f"written to {d / 'best.json'}" in err, err
        assert "best fitness" in err

    # evaluate RUN_DIR runs under the run's config (duration 1 s), not the
    # defaults; the ITAE it prints is the run's fitness.
    ev = _gantry_rs("evaluate", str(a))
    assert ev.returncode == 0, ev.stderr
    assert "using the run's config" in ev.stderr
    star = next(line for line in ev.stdout.splitlines() if line.startswith("star"))
    best = json.loads((a / "best.json").read_text())
    assert float(star.split()[1]) == pytest.approx(best["fitness"], rel=1e-6)
    ev_default = _gantry_rs("evaluate", "--params", str(a / "best.json"), "--config", str(cfg))
    assert ev_default.returncode == 0
    # export RUN_DIR: the same files from both command lines.
    for tool, out in ((None, tmp_path / "c1"), (binary, tmp_path / "c2")):
        args = ["export", str(a), "--out", str(out)]
        r = (
            _gantry_rs(*args)
            if tool is None
            else subprocess.run([tool, *args], capture_output=True)
        )
        assert r.returncode == 0
    for f in _files(tmp_path / "c1"):
        assert (tmp_path / "c1" / f).read_bytes() == (tmp_path / "c2" / f).read_bytes()


def test_version_help_and_flags(binary):
    for cmd in ([sys.executable, "-m", "gantry_rs"], [binary]):
        v = subprocess.run([*cmd, "--version"], capture_output=True, text=True)
        assert v.returncode == 0 and g._core.__version__ in v.stdout
        h = subprocess.run([*cmd, "--help"], capture_output=True, text=True)
        assert h.returncode == 0
        for sub in ("tune", "resume", "simulate", "evaluate", "identify", "export", "config"):
            assert sub in h.stdout
        assert "``" not in h.stdout and "`" not in h.stdout
        # A run flag before a command it does nothing for is refused by name.
        bad = subprocess.run(
            [*cmd, "--quiet", "evaluate", "--preset", "paper:GWO"], capture_output=True, text=True
        )
        assert bad.returncode == 2 and "--quiet" in bad.stderr
        # Every option of every core subcommand has a help text.
        for sub in ("tune", "resume", "simulate", "evaluate", "identify", "export", "config"):
            hs = subprocess.run([*cmd, sub, "--help"], capture_output=True, text=True)
            assert hs.returncode == 0, hs.stderr
            lines = hs.stdout.splitlines()
            for k, line in enumerate(lines):
                words = line.split()
                if not words or not words[0].startswith("-"):
                    continue
                flag_only = all(w.startswith(("-", "<", "[")) or w.endswith(",") for w in words)
                after = lines[k + 1].strip() if k + 1 < len(lines) else ""
                # The help text is on the line, or on the next (clap wraps long ones).
                assert not flag_only or (after and not after.startswith("-")), (
                    f"{sub}: no help text for {line.strip()!r}"
                )
        # The subcommands' help lists the flags that act there only.
        ev = subprocess.run([*cmd, "evaluate", "--help"], capture_output=True, text=True)
        assert "--quiet" not in ev.stdout and "--threads" not in ev.stdout
        tu = subprocess.run([*cmd, "tune", "--help"], capture_output=True, text=True)
        assert "--quiet" in tu.stdout and "--threads" in tu.stdout
    main = [sys.executable, "-m", "gantry_rs"]
    assert (
        subprocess.run([*main, "identify", "--demo", "--help"], capture_output=True).returncode == 0
    )


def test_a_run_directory_without_best_json_is_named(tmp_path, binary):
    d = tmp_path / "unfinished"
    d.mkdir()
    for cmd in ([sys.executable, "-m", "gantry_rs"], [binary]):
        r = subprocess.run([*cmd, "evaluate", str(d)], capture_output=True, text=True)
        assert r.returncode == 2 and "no best.json" in r.stderr and str(d) in r.stderr
        r = subprocess.run(
            [*cmd, "export", str(d), "--preset", "paper:GWO"], capture_output=True, text=True
        )
        assert r.returncode == 2 and "not several" in r.stderr


def test_ctrl_c_stops_a_python_tune_with_its_checkpoint(tmp_path):
    """gantry-rs tune runs the core's command line inside Python: Ctrl-C
    stops it after the current iteration, writes the checkpoint and exits
    130, as gantry-tune does."""

    cfg = tmp_path / "long.toml"
    cfg.write_text(
        'duration = 2.0\n[optimizer]\nalgorithm = "gwo"\niterations = 100000\n'
        'contours = ["star"]\ncheckpoint_every = 2\n[optimizer.settings]\npopulation = 8\n'
    )
    out = tmp_path / "run"
    p = subprocess.Popen(
        [sys.executable, "-m", "gantry_rs", "tune", "--config", str(cfg), "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 60
    while not (out / "checkpoint.json").is_file() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert (out / "checkpoint.json").is_file(), "the run never checkpointed"
    t0 = time.monotonic()
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert time.monotonic() - t0 < 10
    assert p.returncode == 130, err
    assert "Continue with: gantry-rs resume" in err
    assert json.loads((out / "checkpoint.json").read_text())["format"] == 1
    rows = pl.read_csv(out / "history.csv").height
    assert rows >= 1
    # The run continues from its checkpoint (and stops again the same way).
    p = subprocess.Popen(
        [sys.executable, "-m", "gantry_rs", "resume", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(1.5)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert pl.read_csv(out / "history.csv").height > rows


def test_a_preset_is_read_as_the_configs_conventions_read_table4(tmp_path):
    """`--preset paper:GWO` under `preset = "paper"` runs the gains the report
    and `paper_case` run (mu and lambda exchanged), and says so; under the
    defaults it runs Table 4 as printed. Checked against Python's metrics."""
    from gantry_rs.calibration import PAPER_HYPOTHESIS, paper_conventions, table4_reading

    assert table4_reading(paper_conventions()) == PAPER_HYPOTHESIS.reading == "mu-lambda"
    assert table4_reading(g.SimConfig()) == "literal"
    example = Path(__file__).parent.parent / "examples" / "paper_conventions.toml"
    sim_json, _ = g._core.run_config_from_toml(example.read_text())
    assert g._core.table4_reading(sim_json) == "mu-lambda"
    cfg = tmp_path / "paper.toml"
    cfg.write_text('preset = "paper"\n')
    r = _gantry_rs("evaluate", "--preset", "paper:GWO", "--config", str(cfg), "--contours", "star")
    assert r.returncode == 0, r.stderr
    assert "mu and lambda exchanged" in r.stderr
    star = next(line.split() for line in r.stdout.splitlines() if line.startswith("star"))
    p, c = g.calibration.paper_case("GWO")
    want = g.evaluate(p, contours=["star"], config=c)
    assert float(star[1]) == pytest.approx(want["itae"][0], rel=1e-9, abs=1e-4)
    assert float(star[2]) == pytest.approx(want["ate"][0], rel=1e-9, abs=1e-4)
    plain = _gantry_rs("evaluate", "--preset", "paper:GWO", "--contours", "star")
    assert plain.returncode == 0 and "exchanged" not in plain.stderr
    lit = g.evaluate(g.Params.paper("GWO"), contours=["star"])
    row = next(line.split() for line in plain.stdout.splitlines() if line.startswith("star"))
    assert float(row[2]) == pytest.approx(lit["ate"][0], rel=1e-9, abs=1e-4)


def _thread_started(pid: int, prefix: str) -> bool:
    """Whether process `pid` has a thread whose name starts with `prefix`
    (Linux truncates names to 15 characters)."""
    try:
        tasks = list(Path(f"/proc/{pid}/task").iterdir())
    except OSError:
        return False
    for task in tasks:
        try:
            if (task / "comm").read_text().strip().startswith(prefix[:15]):
                return True
        except OSError:
            pass
    return False


@pytest.fixture(scope="module")
def long_inputs(tmp_path_factory):
    """A run file whose contours are 1e7 samples each (seconds of work for
    simulate, evaluate and export) and a 1e6-sample experiment (tens of
    seconds for identify)."""
    d = tmp_path_factory.mktemp("long")
    (d / "long.toml").write_text("ts = 1e-4\nduration = 999.0\n")
    n = 1_000_000
    t = np.arange(n) * 1e-3
    from gantry_rs.identify import prbs

    u = prbs(n)
    y = g._core.open_loop([1.41e7], [1.0, 76.1, 144.73, 0.0], 1e-3, u)
    np.savetxt(d / "big.csv", np.c_[t, u, y], delimiter=",", header="t,u,y", comments="")
    return d


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux's /proc")
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
@pytest.mark.parametrize("line", ["gantry-rs", "gantry-tune"])
def test_every_subcommand_stops_on_a_signal_with_exit_130(binary, long_inputs, tmp_path, line, sig):
    """simulate, evaluate, identify and export (which write no checkpoint)
    end within seconds of SIGINT or SIGTERM with exit 130 and one line;
    they ignored both before."""
    d = long_inputs
    prog = [binary] if line == "gantry-tune" else [sys.executable, "-m", "gantry_rs"]
    jobs = {
        "simulate": [
            "simulate",
            "--preset",
            "paper:GWO",
            "--config",
            str(d / "long.toml"),
            "--contour",
            "star",
            "--out",
            str(tmp_path / "sim"),
        ],
        "evaluate": ["evaluate", "--preset", "paper:GWO", "--config", str(d / "long.toml")],
        "export": [
            "export",
            "--preset",
            "paper:GWO",
            "--config",
            str(d / "long.toml"),
            "--out",
            str(tmp_path / "exp"),
        ],
        "identify": ["identify", str(d / "big.csv"), "--model", "x"],
    }
    for what, args in jobs.items():
        p = subprocess.Popen(
            [*prog, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        deadline = time.monotonic() + 60
        while not _thread_started(p.pid, f"{line}-{what}") and p.poll() is None:
            assert time.monotonic() < deadline, f"{what} never started"
            time.sleep(0.02)
        assert p.poll() is None, (what, p.communicate())
        time.sleep(0.3)
        t0 = time.monotonic()
        p.send_signal(sig)
        _, err = p.communicate(timeout=30)
        took = time.monotonic() - t0
        assert p.returncode == 130, (what, p.returncode, err)
        assert took < 5.0, (what, took)  # a 20 ms poll; generous for a loaded machine
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"interrupted: {what} stopped"), err
    assert not (tmp_path / "exp").exists() or not any((tmp_path / "exp").iterdir())


@pytest.mark.parametrize("line", ["gantry-rs", "gantry-tune"])
def test_bad_contours_and_spellings_are_met_before_any_work(binary, tmp_path, line):
    """evaluate reads every contour before its first row (a misspelt one
    printed a partial table, then failed); contours and objectives are
    taken in any case and printed canonically; messages name the program
    that runs."""
    prog = [binary] if line == "gantry-tune" else [sys.executable, "-m", "gantry_rs"]
    bad = subprocess.run(
        [*prog, "evaluate", "--preset", "paper:GWO", "--contours", "circle,sqare"],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2 and bad.stdout == "", bad.stdout
    assert "--contours" in bad.stderr and "sqare" in bad.stderr
    twice = subprocess.run(
        [*prog, "evaluate", "--preset", "paper:GWO", "--contours", "star,Star"],
        capture_output=True,
        text=True,
    )
    assert twice.returncode == 2 and "twice" in twice.stderr and twice.stdout == ""
    ok = subprocess.run(
        [*prog, "evaluate", "--preset", "paper:GWO", "--contours", "Circle"],
        capture_output=True,
        text=True,
    )
    assert ok.returncode == 0, ok.stderr
    rows = [r.split()[0] for r in ok.stdout.splitlines()[1:]]
    assert rows == ["circle", "average"]

    cfg = tmp_path / "run.toml"
    cfg.write_text(SMALL.replace("iterations = 4", "iterations = 1"))
    tuned = subprocess.run(
        [
            *prog,
            "tune",
            "--config",
            str(cfg),
            "--objective",
            "Effort",
            "--out",
            str(tmp_path / "r"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert tuned.returncode == 0, tuned.stderr
    assert 'kind = "effort"' in (tmp_path / "r" / "config.toml").read_text()
    again = subprocess.run(
        [*prog, "tune", "--config", str(cfg), "--out", str(tmp_path / "r")],
        capture_output=True,
        text=True,
    )
    assert again.returncode == 2 and "already holds a run" in again.stderr
    assert "`" not in again.stderr
    (tmp_path / "unfinished").mkdir()
    missing = subprocess.run(
        [*prog, "evaluate", str(tmp_path / "unfinished")], capture_output=True, text=True
    )
    assert f"continues with: {line} resume" in missing.stderr, missing.stderr
    for sub in ("evaluate", "tune", "export"):
        h = subprocess.run([*prog, sub, "--help"], capture_output=True, text=True)
        assert "gantry-tune" not in h.stdout.replace("Usage: gantry-tune", ""), h.stdout


@pytest.mark.parametrize("line", ["gantry-rs", "gantry-tune"])
def test_refusals_name_the_option_the_value_and_the_file_once(binary, tmp_path, line):
    """A negative number is a value to refuse by name (clap read it as an
    unknown flag), a parameters file that is not JSON is named, a field is
    not said twice, and a Python subcommand's bad flag comes with that
    subcommand's usage."""
    prog = [binary] if line == "gantry-tune" else [sys.executable, "-m", "gantry_rs"]

    def run(*args):
        r = subprocess.run([*prog, *args], capture_output=True, text=True, timeout=120)
        assert r.returncode == 2 and r.stdout == "" and "Traceback" not in r.stderr, r
        return r.stderr

    cfg = tmp_path / "run.toml"
    cfg.write_text(SMALL)
    for flag in ("--seed", "--threads"):
        err = run("tune", "--config", str(cfg), flag, "-1", "--out", str(tmp_path / "r"))
        assert f"'-1' for '{flag}" in err and "unexpected argument" not in err, err
    assert not (tmp_path / "r").exists()
    csv = tmp_path / "gains.csv"
    csv.write_text("x.ke,x.kde\n1,1\n")
    err = run("evaluate", "--params", str(csv))
    assert str(csv) in err and "JSON" in err, err
    err = run("evaluate", "--preset", "paper:GWO", "--contours", "sqare")
    assert "--contours: unknown contour" in err and "contour: unknown" not in err, err
    head = subprocess.run(
        [*prog, "evaluate", "--preset", "paper:GWO", "--contours", "star"],
        capture_output=True,
        text=True,
    ).stdout.split("\n")[0]
    # The metric names Python's tables use.
    assert "contour_error_mean" in head.split() and "ce_mean" not in head
    if line == "gantry-rs":
        err = run("reproduce", "--bogus")
        assert "usage: gantry-rs reproduce" in err and "--bogus" in err, err


def test_gantry_rs_version_help_and_early_refusals():
    """-V as the binary spells it, `help COMMAND` as git and cargo do, and
    identify --demo refuses a bad --tune before its minute of work."""
    v = _gantry_rs("-V")
    assert v.returncode == 0 and g._core.__version__ in v.stdout
    h = _gantry_rs("help", "tune")
    assert h.returncode == 0 and "--objective" in h.stdout
    h2 = _gantry_rs("help", "reproduce")
    assert h2.returncode == 0 and "--seeds" in h2.stdout
    t0 = time.monotonic()
    bad = _gantry_rs("identify", "--demo", "--tune", "foo", timeout=60)
    assert bad.returncode == 2 and "--tune" in bad.stderr and "foo" in bad.stderr
    assert "Traceback" not in bad.stderr and bad.stdout == ""
    assert time.monotonic() - t0 < 30  # it refused before running the demo


def test_sigint_interrupts_even_when_the_shell_ignored_it(tmp_path):
    """A script's background job (`gantry-rs ... &`) starts with SIGINT
    ignored; gantry-rs takes it back, as the binary's handler does."""
    cfg = tmp_path / "long.toml"
    cfg.write_text("ts = 1e-4\nduration = 999.0\n")
    p = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "gantry_rs",
            "evaluate",
            "--preset",
            "paper:GWO",
            "--config",
            str(cfg),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
    )
    deadline = time.monotonic() + 60
    while not _thread_started(p.pid, "gantry-rs-evaluate") and p.poll() is None:
        assert time.monotonic() < deadline, "evaluate never started"
        time.sleep(0.02)
    time.sleep(0.3)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=30)
    assert p.returncode == 130, err


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
@pytest.mark.parametrize("line", ["gantry-rs", "gantry-tune"])
def test_output_that_cannot_be_written_is_an_error_but_a_closed_pipe_is_not(binary, line):
    """`config --print-default > /dev/full` ended with exit 0 and an empty
    file; `| head` must stay quiet."""
    prog = [binary] if line == "gantry-tune" else [sys.executable, "-m", "gantry_rs"]
    for args in (["config", "--print-default"], ["evaluate", "--preset", "paper:GWO"]):
        with open("/dev/full", "w") as full:
            r = subprocess.run([*prog, *args], stdout=full, stderr=subprocess.PIPE, text=True)
        assert r.returncode == 2 and "cannot write the output" in r.stderr, (args, r.stderr)
    p = subprocess.Popen([*prog, "config", "--print-default"], stdout=subprocess.PIPE)
    assert p.stdout is not None
    p.stdout.readline()
    p.stdout.close()  # the reader goes, as `| head -1` does
    assert p.wait(timeout=60) == 0
