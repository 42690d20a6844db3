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


def _good_csv(path, n=2000, bom=False, crlf=False):
    """`n` noise-free PRBS samples of the paper's X model (columns t, u, y)."""
    from gantry_rs.identify import prbs

    u = prbs(n)
    y = g._core.open_loop([1.41e7], [1.0, 76.1, 144.73, 0.0], 1e-3, u)
    nl = "\r\n" if crlf else "\n"
    rows = [f"{k * 1e-3!r},{float(u[k])!r},{float(y[k])!r}" for k in range(n)]
    text = nl.join(["t,u,y", *rows]) + nl
    path.write_bytes((b"\xef\xbb\xbf" if bom else b"") + text.encode())
    return path


def _both(binary, *args, **kw):
    """The same arguments on both command lines."""
    return [
        subprocess.run([*prog, *args], capture_output=True, text=True, timeout=120, **kw)
        for prog in ([sys.executable, "-m", "gantry_rs"], [binary])
    ]


@pytest.mark.skipif(not __import__("os").path.exists("/dev/zero"), reason="needs /dev/zero")
def test_files_that_never_end_are_refused_at_once(binary, tmp_path):
    """/dev/zero as data, config or --out grew memory at 1.4 GB/s and could
    not be interrupted; a FIFO blocked; a directory failed late."""
    good = _good_csv(tmp_path / "good.csv", n=200)
    cases = [
        (["identify", "/dev/zero"], "not a regular file"),
        (["evaluate", "--preset", "paper:GWO", "--config", "/dev/zero"], "not a regular file"),
        (["identify", str(good), "--out", "/dev/zero"], "not a regular file"),
        (["identify", str(good), "--out", str(tmp_path)], "a directory"),
        (["identify", str(tmp_path)], "a directory"),
    ]
    for args, said in cases:
        for r in _both(binary, *args):
            assert r.returncode == 2, (args, r.returncode, r.stderr)
            assert said in r.stderr and "Traceback" not in r.stderr, (args, r.stderr)
    with pytest.raises(g.GantryError, match="not a regular file"):
        g.identify.identify("/dev/zero")
    with pytest.raises(g.GantryError, match="not a regular file"):
        g.identify.identify_gantry("/dev/zero", good, good)
    with pytest.raises(g.ConfigError, match="not a regular file"):
        g._core.read_input("/dev/zero", "--config", "config")


def test_both_sides_read_a_bom_and_crlf_csv_alike(binary, tmp_path):
    """The binary refused a UTF-8 BOM CSV that Python accepted."""
    plain = _good_csv(tmp_path / "plain.csv")
    odd = _good_csv(tmp_path / "odd.csv", bom=True, crlf=True)
    a, b = g.identify.identify(plain), g.identify.identify(odd)
    assert a.tf.num == b.tf.num and a.tf.den == b.tf.den
    outs = []
    for f in (plain, odd):
        r = subprocess.run([binary, "identify", str(f)], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        outs.append([line for line in r.stdout.splitlines() if line.startswith(("num", "den"))])
    assert outs[0] == outs[1]


def test_bad_csv_content_is_one_line_naming_the_place(binary, tmp_path):
    """Text past row 100, an empty file and a ten-megabyte header name: one
    line each (the header name cut), on both sides."""
    good = _good_csv(tmp_path / "good.csv", n=300)
    lines = good.read_text().splitlines()
    lines[250] = "0.249,abc,1.0"
    late = tmp_path / "late.csv"
    late.write_text("\n".join(lines) + "\n")
    with pytest.raises(g.GantryError, match=r'line 251: column "u": cannot read "abc"'):
        g.identify.identify(late)
    r = subprocess.run([binary, "identify", str(late)], capture_output=True, text=True)
    assert r.returncode == 2 and "line 251" in r.stderr and '"abc"' in r.stderr, r.stderr
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    for r in _both(binary, "identify", str(empty)):
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    with pytest.raises(g.GantryError):
        g.identify.identify(empty)
    wide = tmp_path / "wide.csv"
    wide.write_text("x" * 10_000_000 + ",u,y\n0,1,2\n")
    for r in _both(binary, "identify", str(wide)):
        assert r.returncode == 2 and len(r.stderr) < 1000, len(r.stderr)
        assert "10000000 characters" in r.stderr


def test_identify_out_keeps_links_and_line_endings(binary, tmp_path):
    """identify --out replaced a symlink with a regular file and rewrote a
    CRLF run file with LF."""
    import os

    good = _good_csv(tmp_path / "good.csv", n=500)
    real = tmp_path / "real.toml"
    real.write_bytes(b'# my run file\r\nts = 0.001\r\n\r\n[optimizer]\r\nalgorithm = "pso"\r\n')
    link = tmp_path / "link.toml"
    os.symlink(real, link)
    for r in _both(binary, "identify", str(good), "--out", str(link)):
        assert r.returncode == 0, r.stderr
    assert link.is_symlink() and os.readlink(link) == str(real)
    data = real.read_bytes()
    assert b"[plant.x]\r\n" in data and b"# my run file\r\n" in data
    assert data.count(b"\n") == data.count(b"\r\n"), data
    import json

    sim_json, _ = g._core.run_config_from_toml(data.decode())
    assert json.loads(sim_json)["plant"]["x"]["den"][1] == pytest.approx(76.1, rel=1e-6)


def test_writes_are_atomic_and_alike_on_both_sides(binary, tmp_path):
    """Python's export wrote mode 0600 files and the binary 0644; a failed
    write left a temporary file behind."""
    import os
    import stat

    p, cfg = g.calibration.paper_case("GWO")
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        e = g.export_controller(p, tmp_path / "py", config=cfg)
    r = subprocess.run(
        [binary, "export", "--preset", "paper:GWO", "--out", str(tmp_path / "bin")],
        capture_output=True,
    )
    assert r.returncode == 0
    mode_py = stat.S_IMODE(os.stat(e.source).st_mode)
    mode_bin = stat.S_IMODE(os.stat(tmp_path / "bin" / "gantry_fofpid.c").st_mode)
    assert mode_py == mode_bin
    # A write that fails leaves neither the target nor a temporary file.
    target = tmp_path / "no_such_dir" / "x.json"
    with pytest.raises(OSError):
        g._core.write_atomic(target, b"{}")
    sub = tmp_path / "sub"
    sub.mkdir()
    (sub / "x.json").mkdir()  # a directory where the file should go: the rename fails
    with pytest.raises(OSError):
        g._core.write_atomic(sub / "x.json", b"{}")
    assert sorted(p.name for p in sub.iterdir()) == ["x.json"]


def test_a_damaged_cached_study_run_is_run_again(tmp_path):
    """A cached study run of `[]`, without history or with a 5-entry best
    gave a traceback; it is run again, as a truncated one is."""
    import json

    args = ["reproduce", "--quick", "--algorithms", "gwo", "--scheduler", "inline"]
    out = tmp_path / "study"
    r = _run(*args, "--out", str(out), timeout=300)
    assert r.returncode == 0, r.stderr
    cached = out / "runs" / "gwo-seed0.json"
    good = json.loads(cached.read_text())
    damaged = [
        "[]",
        json.dumps({k: v for k, v in good.items() if k != "history"}),
        json.dumps({**good, "best": good["best"][:5]}),
        json.dumps({**good, "best": ["a"] * len(good["best"])}),
        cached.read_text()[: len(cached.read_text()) // 2],
    ]
    for text in damaged:
        cached.write_text(text)
        r = _run(*args, "--out", str(out), timeout=300)
        assert r.returncode == 0, (text[:80], r.stderr)
        assert "skipping" not in r.stderr
        assert json.loads(cached.read_text())["best"] == good["best"]


def test_a_study_owns_its_output_directory(tmp_path):
    """Two studies into one --out mixed (a 2-seed study's rank-sum table
    and PSO controller beside a 1-seed GWO study's tables), and two
    processes both wrote there."""
    out = tmp_path / "study"
    base = ["reproduce", "--quick", "--scheduler", "inline", "--out", str(out)]
    r = _run(*base, "--seeds", "2", "--algorithms", "gwo,pso", timeout=300)
    assert r.returncode == 0, r.stderr
    assert (out / "tables" / "ranksum_pvalues.csv").is_file()
    assert (out / "controllers" / "pso" / "gantry_fofpid.c").is_file()
    (out / "notes.txt").write_text("mine")
    (out / "figures" / "mine.png").write_bytes(b"x")
    r = _run(*base, "--seeds", "1", "--algorithms", "gwo", timeout=300)
    assert r.returncode == 0, r.stderr
    assert not (out / "tables" / "ranksum_pvalues.csv").exists()
    assert not (out / "controllers" / "pso").exists()
    assert (out / "controllers" / "gwo" / "gantry_fofpid.c").is_file()
    assert (out / "notes.txt").read_text() == "mine"  # not the study's: kept
    assert (out / "figures" / "mine.png").is_file()
    import json

    listed = set(json.loads((out / "manifest.json").read_text())["files"])
    written = {
        p.relative_to(out).as_posix()
        for p in out.rglob("*")
        if p.is_file() and p.parts[len(out.parts)] not in ("runs",)
    }
    assert written - listed == {"notes.txt", "figures/mine.png", "manifest.json", ".gantry-rs.lock"}
    # Another writer holds the directory: refused at once, naming it.
    with g._core.OutputLock(out, "--out") as lock:
        assert lock.held
        r = _run(*base, "--seeds", "1", "--algorithms", "gwo", timeout=120)
        assert r.returncode == 2 and "another process" in r.stderr, r.stderr
        assert str(out) in r.stderr
    assert not lock.held
    r = _run(*base, "--seeds", "1", "--algorithms", "gwo", timeout=300)
    assert r.returncode == 0, r.stderr


def test_numbers_too_large_or_not_numbers_are_named():
    """10**400 in a parameter vector raised a bare OverflowError."""
    with pytest.raises(g.ParamsError, match=r"x\.ke: too large for a float"):
        g.evaluate([10**400] * 18, contours=["circle"])
    with pytest.raises(g.ParamsError, match=r"params\[1\] ys\.lambda: must be a number"):
        g.evaluate([[1.0] * 18, [1.0] * 17 + ["abc"]], contours=["circle"])
    with pytest.raises(g.ParamsError, match=r"x\.ke: too large"):
        g.Params.from_vector([10**400] * 18)
    with pytest.raises(g.GantryError, match="threads: must be >= 1, got -1"):
        g.evaluate(np.ones((2, 18)), contours=["circle"], threads=-1)
    # Text and None are not numbers (numpy read "1.0" as one, and None as nan).
    with pytest.raises(g.ParamsError, match=r"x\.ke: must be a number, got '1\.0'"):
        g.Params.from_vector(["1.0"] * 18)
    with pytest.raises(g.ParamsError, match=r"x\.ke: must be a number, got None"):
        g.Params.from_vector([None] + [1.0] * 17)


def test_run_directories_that_cannot_be_used_say_why(binary, tmp_path):
    """A dangling link as --out said "File exists"; a run killed before its
    first checkpoint gave only "cannot read checkpoint.json"; an empty config.toml loaded
    as the defaults and a best.json fitness of "abc" passed through."""
    import json
    import os

    cfg = tmp_path / "run.toml"
    cfg.write_text(
        'duration = 1.0\n[optimizer]\nalgorithm = "gwo"\niterations = 2\ncontours = ["star"]\n'
        "[optimizer.settings]\npopulation = 4\n"
    )
    link = tmp_path / "dangling"
    os.symlink(tmp_path / "nowhere", link)
    r = subprocess.run(
        [binary, "tune", "--config", str(cfg), "--out", str(link)], capture_output=True, text=True
    )
    assert r.returncode == 2 and "link to nothing" in r.stderr, r.stderr
    # simulate and export said "File exists" of a link to nothing and of a
    # file; Python's tune(checkpoint=...) raised a bare OSError.
    afile = tmp_path / "afile"
    afile.write_text("x")
    for out, what in ((link, "link to nothing"), (afile, "is a file, not a directory")):
        for sub in (["simulate", "--contour", "star"], ["export"]):
            r = subprocess.run(
                [binary, *sub, "--preset", "paper:GWO", "--out", str(out)],
                capture_output=True,
                text=True,
            )
            assert r.returncode == 2 and f"--out: {out}" in r.stderr and what in r.stderr, r.stderr
        with pytest.raises(g.ConfigError, match=f"checkpoint: .*{what}"):
            g.tune(
                "gwo",
                ["star"],
                g.SimConfig(duration=0.3),
                iterations=1,
                population=5,
                checkpoint=out,
                progress=False,
            )
    assert afile.read_text() == "x" and not (tmp_path / "nowhere").exists()

    # Killed before its first checkpoint: the directory has a config and no checkpoint.
    run = tmp_path / "run"
    r = subprocess.run(
        [binary, "tune", "--config", str(cfg), "--out", str(run)], capture_output=True, text=True
    )
    assert r.returncode == 0, r.stderr
    (run / "checkpoint.json").unlink()
    r = subprocess.run([binary, "resume", str(run)], capture_output=True, text=True)
    assert r.returncode == 2 and "before its first checkpoint" in r.stderr, r.stderr
    assert f"--out {run}" in r.stderr
    # ... and the tune it names starts it again.
    r = subprocess.run(
        [binary, "tune", "--config", str(run / "config.toml"), "--out", str(run)],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr

    loaded = g.load_run(run)
    best = json.loads((run / "best.json").read_text())
    assert loaded.fitness == best["fitness"]
    (run / "best.json").write_text(json.dumps({**best, "fitness": "abc"}))
    with pytest.raises(g.ConfigError, match="fitness: must be a number"):
        g.load_run(run)
    # A metric must be a number (or a flag, or null): text passed before.
    for contour, k, v, field in [
        ("star", "ate", "abc", "metrics.star.ate"),
        ("star", "max_sync", [1.0], "metrics.star.max_sync"),
    ]:
        m = {**best["metrics"], contour: {**best["metrics"][contour], k: v}}
        (run / "best.json").write_text(json.dumps({**best, "metrics": m}))
        with pytest.raises(g.ConfigError, match=f"{field}: must be a number"):
            g.load_run(run)
    (run / "best.json").write_text(json.dumps({**best, "metrics": {"star": 3}}))
    with pytest.raises(g.ConfigError, match="metrics.star: expected an object"):
        g.load_run(run)
    (run / "best.json").write_text(json.dumps(best))
    assert g.load_run(run).metrics.shape[0] == len(best["metrics"])
    (run / "config.toml").write_text("")
    with pytest.raises(g.ConfigError, match="config.toml.*empty"):
        g.load_run(run)


def test_calibrate_and_tune_robust_check_their_arguments_first():
    """calibrate(zoom=...) was checked after its global search; junk gains
    or candidates gave AttributeError; a bad plant key gave TypeError."""
    import time

    from gantry_rs.calibration import calibrate
    from gantry_rs.paper import TABLE5

    gains = {"GWO": g.Params.paper("GWO")}
    t0 = time.monotonic()
    with pytest.raises(g.ConfigError, match="zoom"):
        calibrate(gains, TABLE5, zoom=(0.5, -1.0), iterations=50, population=20)
    with pytest.raises(g.ConfigError, match="zoom"):
        calibrate(gains, TABLE5, zoom=("wide",))
    assert time.monotonic() - t0 < 10  # refused before any search
    with pytest.raises(g.ConfigError, match=r"gains\['GWO'\]: need Params"):
        calibrate({"GWO": [1.0] * 18}, TABLE5)
    with pytest.raises(g.ConfigError, match="gains: need a mapping"):
        calibrate([1, 2, 3], TABLE5)
    with pytest.raises(g.ConfigError, match=r"candidates\[0\]: need a Hypothesis"):
        calibrate(gains, TABLE5, candidates=["paper"])
    with pytest.raises(g.ConfigError, match=r"plants\[0\]\.xx: unknown model"):
        g.optim.tune_robust("gwo", [{"xx": None}], contours=["circle"], iterations=1, population=4)


@pytest.mark.parametrize(
    "args,sig",
    [
        (["--quick"], signal.SIGTERM),
        # The Table 6 fit: its own loop of simulations in Python.
        (["--experiments"], signal.SIGINT),
        (["--experiments"], signal.SIGTERM),
    ],
    ids=["quick-SIGTERM", "experiments-SIGINT", "experiments-SIGTERM"],
)
def test_sigterm_ends_the_python_commands_as_ctrl_c_does(tmp_path, args, sig):
    """SIGTERM reached only the core's subcommands; calibrate-paper (the
    package's own) died with no word. Both signals end either search at
    once, within the simulation under way."""
    p = subprocess.Popen(
        [sys.executable, "-m", "gantry_rs", "calibrate-paper", *args, "--out", str(tmp_path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(4.0)  # past the imports, into the search
    assert p.poll() is None, p.communicate()
    p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    last = [x for x in err.splitlines() if x.strip()][-1]
    assert last.startswith("gantry-rs calibrate-paper: interrupted"), err
    assert "Traceback" not in err


def test_one_csv_reader_says_the_same_on_both_sides(binary, tmp_path):
    """Python and the binary read CSVs with different code and said
    different things (a wrong line and value for a text cell, Polars' own
    wording for a ragged row); --columns t,t,t fitted an unstable model."""
    good = _good_csv(tmp_path / "good.csv", n=300)
    lines = good.read_text().splitlines()
    cases = {}
    bad = lines[:]
    bad[5] = "0.004,,1.0"  # a missing cell
    cases["missing"] = bad
    bad = lines[:]
    bad[7] = "0.006,1,zz"
    cases["text"] = bad
    for name, rows in cases.items():
        f = tmp_path / f"{name}.csv"
        f.write_text("\n".join(rows) + "\n")
        r = subprocess.run([binary, "identify", str(f)], capture_output=True, text=True)
        assert r.returncode == 2, r.stderr
        rust = r.stderr.strip().removeprefix("error: data: ")
        with pytest.raises(g.GantryError) as e:
            g.identify.identify(f)
        assert str(e.value).removeprefix("t: ") == rust
    for r in _both(binary, "identify", str(good), "--columns", "t,t,t"):
        assert r.returncode == 2 and "both name the column" in r.stderr, r.stderr
    with pytest.raises(g.GantryError, match="both name the column"):
        g.identify.identify(good, columns={"u": "t"})


def test_a_study_does_not_write_into_someone_elses_directory(tmp_path, binary):
    """reproduce --out wrote over a directory holding the user's own
    report.md and tables, and into a tuning run's directory."""
    mine = tmp_path / "mine"
    (mine / "tables").mkdir(parents=True)
    (mine / "report.md").write_text("my notes")
    r = _run("reproduce", "--quick", "--algorithms", "pso", "--out", str(mine), timeout=120)
    assert r.returncode == 2 and "not a study's directory" in r.stderr, r.stderr
    assert (mine / "report.md").read_text() == "my notes"
    run = tmp_path / "run"
    cfg = tmp_path / "run.toml"
    cfg.write_text(
        'duration = 0.5\n[optimizer]\nalgorithm = "gwo"\niterations = 1\ncontours = ["star"]\n'
        "[optimizer.settings]\npopulation = 4\n"
    )
    assert subprocess.run([binary, "tune", "--config", str(cfg), "--out", str(run)]).returncode == 0
    r = _run("reproduce", "--quick", "--algorithms", "pso", "--out", str(run), timeout=120)
    assert r.returncode == 2 and "tuning run's directory" in r.stderr, r.stderr
    for args in (["--seeds", "1001"], ["--algorithms", "pso,PSO"]):
        r = _run("reproduce", "--quick", *args, "--out", str(tmp_path / "x"), timeout=120)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_objective_kinds_in_any_case_and_contours_none_is_the_default():
    assert g.SimConfig(objective={"kind": "EFFORT"}).objective.kind == "effort"
    with pytest.raises(g.ConfigError, match="did you mean `effort`"):
        g.SimConfig(objective={"kind": "efort"})
    a = g.tune("pso", contours=None, iterations=1, population=4, seed=3)
    b = g.tune("pso", iterations=1, population=4, seed=3)
    assert a.fitness == b.fitness
    with pytest.raises(g.ContourError, match="contours: need a name"):
        g.tune("pso", contours=5, iterations=1, population=4)
