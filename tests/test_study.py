"""The paper's study: budgets, statistics, the local pool, the Dask path and
the report."""

import json
import re
import signal
import subprocess
import sys
import threading
import time
from html.parser import HTMLParser
from pathlib import Path

import gantry_rs as g
import numpy as np
import polars as pl
import pytest
from gantry_rs import study
from gantry_rs.__main__ import main
from gantry_rs.study import RunResult, StudySpec, execution

FAST = g.SimConfig(duration=1.0)


@pytest.mark.parametrize("alg", g.optim.ALGORITHMS)
@pytest.mark.parametrize("population,iterations", [(10, 10), (12, 25)])
def test_a_budget_alone_is_spent_exactly_and_ends_the_schedules(alg, population, iterations):
    budget = population * (iterations + 1)
    spec = StudySpec(algorithms=(alg,), iterations=iterations, population=population)
    (task,) = spec.tasks()
    # The study hands each run the budget alone; the core lays the schedules.
    assert task["budget"] == budget and "iterations" not in task
    r = g.tune(alg, ["star"], FAST, population=population, seed=1, max_evaluations=budget)
    assert r.evaluations == r.nfev == budget
    assert r.stop == "max_evaluations" and r.success
    assert "evaluation budget" in r.message
    if alg == "gwo":
        # a = 2 - 2 (t - 1) / T over the T = iterations moves the budget buys.
        assert r.iterations == iterations
        assert r.schedule == pytest.approx(2.0 / iterations, abs=1e-12)
    if alg == "iwo":
        assert r.schedule == 0.001
    if alg in ("pso", "de"):
        assert r.iterations == iterations and r.schedule is None


def test_common_initial_population_per_seed():
    a = study.initial_population(3, 30)
    b = study.initial_population(3, 30)
    c = study.initial_population(4, 30)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert a.min() >= 0.1 and a.max() <= 1.9 and a.shape == (30, 18)


def fake(alg, seed, fitness):
    return RunResult(
        alg, seed, fitness, [1.0] * 18, 10, 1, {"evaluations": [10], "best": [fitness]}, 0.0, "k"
    )


def test_statistics_on_synthetic_results():
    rng = np.random.default_rng(0)
    res = []
    for s in range(15):
        res.append(fake("good", s, 100 + rng.normal()))
        res.append(fake("mid", s, 110 + rng.normal()))
        res.append(fake("bad", s, 120 + rng.normal()))
    st = study.summary_statistics(res)
    assert st["algorithm"].to_list() == ["good", "mid", "bad"]
    ranks = dict(zip(st["algorithm"], st["mean_rank"]))
    assert ranks == {"good": 1.0, "mid": 2.0, "bad": 3.0}
    good = st.filter(pl.col("algorithm") == "good").row(0, named=True)
    assert good["runs"] == 15 and good["best"] < good["median"] < good["worst"]
    p = study.pairwise_ranksums(res)
    row = p.filter(pl.col("algorithm") == "good")
    assert row["bad"][0] < 1e-4 and row["mid"][0] < 1e-4
    fr = study.friedman(res)
    assert fr["pvalue"] < 1e-4 and fr["seeds"] == 15
    # Indistinguishable algorithms: large p.
    same = [fake(a, s, float(rng.normal())) for s in range(15) for a in ("a", "b")]
    assert study.pairwise_ranksums(same).filter(pl.col("algorithm") == "a")["b"][0] > 0.01


def test_average_ranks_match_scipy_rankdata():
    from gantry_rs.study.statistics import average_ranks
    from scipy import stats

    rng = np.random.default_rng(3)
    cases = [
        [5.0],
        [2.0, 2.0, 2.0, 2.0],
        [3.0, 1.0, 2.0],
        [1.0, np.inf, -np.inf, 1.0, 0.0, -0.0],
        [1e9, 1e9, 3.5, 1e9, 3.5],
    ]
    cases += [list(rng.integers(0, 4, size=n).astype(float)) for n in (2, 5, 9, 30)]
    cases += [list(rng.normal(size=n)) for n in (4, 17)]
    for c in cases:
        np.testing.assert_array_equal(average_ranks(c), stats.rankdata(c), err_msg=str(c))
    assert np.isnan(average_ranks([1.0, np.nan, 2.0])).all()
    assert np.isnan(stats.rankdata([1.0, np.nan, 2.0])).all()


def test_one_seed_statistics_do_not_import_scipy_stats():
    # scipy.stats takes about a second to import; one seed needs only ranks.
    code = (
        "import sys\n"
        "from gantry_rs import study\n"
        "from gantry_rs.study import RunResult\n"
        "rs = [RunResult(algorithm=a, seed=0, fitness=f, best=[], evaluations=1,"
        " iterations=0, history={}, elapsed=0.0, key=a)"
        " for a, f in (('x', 2.0), ('y', 1.0), ('z', 2.0))]\n"
        "fr = study.friedman(rs)\n"
        "study.summary_statistics(rs, fr)\n"
        "assert fr['mean_rank'] == {'x': 2.5, 'y': 1.0, 'z': 2.5}, fr\n"
        "print('scipy.stats' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False", out


def test_report_extra_missing_is_named(monkeypatch):
    from gantry_rs.report import require_report_extra

    require_report_extra()  # installed here
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # an import would fail
    with pytest.raises(ImportError, match=r"matplotlib not installed.*gantry_rs\[report\]"):
        require_report_extra()


def spec(**kw):
    base = dict(
        algorithms=("gwo", "pso"),
        seeds=(0, 1),
        iterations=3,
        population=5,
        contours=("star", "circle"),
        config=FAST,
    )
    base.update(kw)
    return StudySpec(**base)


def test_local_pool_matches_inline_and_rerun_skips(tmp_path):
    logs = []
    inline = study.run_study(spec(), tmp_path / "inline", scheduler="inline", log=logs.append)
    pooled = study.run_study(
        spec(), tmp_path / "pool", scheduler=None, n_workers=2, log=logs.append
    )
    assert not pooled.failed and len(pooled.results) == 4
    for a, b in zip(inline.results, pooled.results):
        assert (a.algorithm, a.seed) == (b.algorithm, b.seed)
        assert a.fitness == b.fitness and a.best == b.best
        assert a.history["best"] == b.history["best"]
    again = study.run_study(spec(), tmp_path / "pool", scheduler="inline", log=logs.append)
    assert again.skipped == 4 and [r.fitness for r in again.results] == [
        r.fitness for r in pooled.results
    ]
    # Changing a setting invalidates the stored runs.
    changed = study.run_study(
        spec(iterations=2), tmp_path / "pool", scheduler="inline", log=logs.append
    )
    assert changed.skipped == 0


def test_dask_address_matches_inline(tmp_path):
    """An existing Dask cluster, given by its scheduler's address."""
    distributed = pytest.importorskip("distributed")
    one = spec(algorithms=("gwo",), seeds=(0,))
    inline = study.run_study(one, tmp_path / "inline", scheduler="inline", log=lambda s: None)
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
    ) as cluster:
        on_dask = study.run_study(
            one, tmp_path / "dask", scheduler=cluster.scheduler_address, log=lambda s: None
        )
    assert not on_dask.failed
    assert [r.best for r in on_dask.results] == [r.best for r in inline.results]


def test_a_failing_task_is_retried_once_then_reported_and_the_rest_kept(tmp_path, monkeypatch):
    tasks = spec(seeds=(0,)).tasks()
    assert [t["algorithm"] for t in tasks] == ["gwo", "pso"]
    tasks[0] = dict(tasks[0], algorithm="no-such-algorithm")
    submitted, reported, failed, logs = [], [], [], []
    with study.local_pool(2) as pool:
        submit = pool.submit_one

        def counting(fn, *args):
            submitted.append(args[0]["algorithm"])
            return submit(fn, *args)

        monkeypatch.setattr(pool, "submit_one", counting)
        execution._run_pool(tasks, pool, lambda t, r: reported.append(r), failed, logs.append)
    assert sorted(submitted) == ["no-such-algorithm", "no-such-algorithm", "pso"]
    assert [r["algorithm"] for r in reported] == ["pso"]
    assert [name for name, _ in failed] == ["no-such-algorithm-seed0"]
    assert "no-such-algorithm" in failed[0][1]
    assert any("FAILED no-such-algorithm seed 0 (after one retry)" in line for line in logs)


def test_progress_of_pool_runs_reaches_a_terminal(tmp_path, monkeypatch):
    """On a terminal each running run's evaluations are shown on one line,
    from the workers' events; a finished run leaves the line."""
    import io

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    term = Terminal()
    monkeypatch.setattr(sys, "stderr", term)
    # Runs long enough (10 s contours) that their events arrive while they
    # run: one that arrives after its run has finished is not shown.
    tasks = spec(seeds=(0,), iterations=10, config=g.SimConfig()).tasks()
    reported = []
    with study.local_pool(2) as pool:
        execution._run_pool(tasks, pool, lambda t, r: reported.append(r), [], lambda s: None)
    assert len(reported) == 2
    lines = [seg.strip() for seg in term.getvalue().split("\r") if seg.strip()]
    budget = tasks[0]["budget"]
    for run in ("gwo s0", "pso s0"):
        assert any(re.search(rf"{run} \d+/{budget}\b", line) for line in lines), lines
    # The last thing written was the erasure after the last run.
    assert term.getvalue().rstrip(" ").endswith("\r")


def test_local_pool_exit_waits_for_work_submitted_then_stops_the_workers(tmp_path):
    """Leaving the block normally waits for the work submitted (not waited
    on inside) to end, then no worker is left."""
    target = tmp_path / "written.txt"
    with study.local_pool(2) as pool:
        pool.submit(Path.write_text, [target], ["done"])
        procs = list(pool._executor._processes.values())
    assert target.read_text() == "done"
    assert procs and not any(p.is_alive() for p in procs)
    # Closed, it says so instead of concurrent.futures' "after shutdown";
    # closing again does nothing.
    with pytest.raises(RuntimeError, match="LocalPool: closed.*local_pool"):
        pool(abs, [-1])
    pool.close()


def test_idle_work_is_queued_behind_every_run_and_cannot_fail_the_study(tmp_path, monkeypatch):
    """The report's warm-up goes to the pool after every run (a worker takes
    it only when no run is left to start); one that fails changes nothing."""
    marker = tmp_path / "warm.txt"
    submitted = []
    alone = study.run_study(spec(), tmp_path / "alone", scheduler="inline", log=lambda s: None)
    with study.local_pool(1) as pool:
        submit = pool.submit_one

        def recording(fn, *args):
            submitted.append(fn)
            return submit(fn, *args)

        monkeypatch.setattr(pool, "submit_one", recording)
        idle = [(Path.write_text, (marker, "warm")), (int, ("not a number",))]
        out = study.run_study(spec(), tmp_path / "s", scheduler=pool, log=lambda s: None, idle=idle)
    assert submitted == [study.run_task] * 4 + [Path.write_text, int]
    assert marker.read_text() == "warm"
    assert not out.failed and [r.best for r in out.results] == [r.best for r in alone.results]
    # Work the study's pool should do while waiting is skipped without one.
    unused = tmp_path / "unused.txt"
    idle = [(Path.write_text, (unused, "warm"))]
    inline = study.run_study(spec(), tmp_path / "i", scheduler="inline", idle=idle, log=print)
    assert len(inline.results) == 4 and not unused.exists()


def test_the_comparison_canvas_warm_up_is_the_one_fig_compare_uses():
    pytest.importorskip("matplotlib")
    from gantry_rs.report import figures

    figures.warm_up(3)
    key = (threading.get_ident(), 3)
    canvas = figures._COMPARE[key]
    figures.warm_up(3)
    assert figures._COMPARE[key] is canvas and len(canvas.axs) == 3


def test_local_pool_replaces_a_worker_that_died_and_sends_progress():
    import os
    from concurrent.futures.process import BrokenProcessPool

    with study.local_pool(1) as pool:
        with pytest.raises(BrokenProcessPool):
            pool.submit_one(os._exit, 3).result(timeout=60)
        assert pool(abs, [-2, 3]) == [2, 3]
        # Progress from a run on a worker arrives on the pool's queue.
        t = spec(algorithms=("gwo",), seeds=(0,)).tasks()[0]
        r = pool.submit_one(study.run_task, t, None, "pool").result(timeout=120)
        events = []
        while not pool.events.empty():
            events.append(pool.events.get())
    assert events and events[-1]["run"] == "gwo s0"
    assert events[-1]["evaluations"] == r["evaluations"] == t["budget"]
    with pytest.raises(ValueError, match="n_workers"):
        study.LocalPool(0)
    with pytest.raises(ValueError, match="events"):
        study.run_task(t, None, "carrier pigeon")


class _Images(HTMLParser):
    def __init__(self):
        super().__init__()
        self.srcs = []

    def handle_starttag(self, tag, attrs):
        if tag == "img":
            self.srcs.append(dict(attrs)["src"])


def test_reproduce_quick_end_to_end(tmp_path, capsys):
    out = tmp_path / "rep"
    assert (
        main(["reproduce", "--quick", "--out", str(out), "--scheduler", "inline", "--seeds", "2"])
        == 0
    )
    for f in [
        "report.html",
        "report.md",
        "study.json",
        "figures/fig08_contours.png",
        "figures/summary.png",
        "tables/summary.csv",
        "figures/fig09_learning_curves.png",
        "figures/loops.png",
        "tables/table4_gains.csv",
        "tables/table5_metrics.csv",
        "tables/published_gains.csv",
        "tables/statistics.csv",
        "tables/ranksum_pvalues.csv",
        "tables/runs.md",
    ]:
        assert (out / f).is_file(), f
    for c in g.CONTOUR_NAMES:
        assert (out / "figures" / f"tracking_{c}.png").is_file()
    for a in ("pso", "iwo", "gwo", "bbo"):
        for s in (0, 1):
            assert (out / "runs" / f"{a}-seed{s}.json").is_file()
    t5 = pl.read_csv(out / "tables/table5_metrics.csv")
    assert {
        "algorithm",
        "contour",
        "ate",
        "paper_ate",
        "tesd",
        "paper_tesd",
        "itae",
        "paper_itae",
        "max_sync",
        "contour_error_mean",
    } <= set(t5.columns)
    assert t5.height == 4 * 5  # four contours and the average, per algorithm
    assert {"du_rms", "deployable"} <= set(t5.columns)
    assert set(t5["deployable"]) <= {"yes", "no"}
    effort = pl.read_csv(out / "tables/effort.csv")
    assert {"du_rms_ym", "saturation_fraction", "deployable", "reason"} <= set(effort.columns)
    assert effort.height == 4 * 5
    no = effort.filter(pl.col("deployable") == "no")
    assert all(r for r in no["reason"].to_list()), "every 'no' says why"

    # People read labels with units; the CSV keeps the column names.
    md = (out / "report.md").read_text()
    html = (out / "report.html").read_text()
    for text in (md, html):
        assert "ATE (µm)" in text and "paper TESD (µm)" in text and "max sync (µm)" in text
        assert "RMS du ym (V/sample)" in text and "ITAE (µm·s²)" in text
        assert "(um)" not in text
    assert "| ate |" not in md and "<th>max_sync</th>" not in html
    # The default conventions are the paper's recovered ones, and the first
    # table is the paper's own gains under them.
    assert "recovered from the paper's Tables 4 and 5" in md
    # The report opens with its answer, then a contents list.
    sections = [line for line in md.splitlines() if line.startswith("## ")]
    assert sections[:2] == ["## Verdict", "## Contents"]
    verdict = md.split("## Contents")[0]
    summary = pl.read_csv(out / "tables/summary.csv")
    assert summary["algorithm"].to_list()[0] in verdict.split(" won:")[0]
    assert summary.height == 4 and set(summary["algorithm"]) == {"PSO", "IWO", "GWO", "BBO"}
    # Its ratios are the tables': the tuned average over Table 5's.
    for r in summary.iter_rows(named=True):
        avg = t5.filter((pl.col("algorithm") == r["algorithm"]) & (pl.col("contour") == "average"))
        row = avg.row(0, named=True)
        assert r["itae_ratio"] == pytest.approx(row["itae"] / row["paper_itae"], rel=1e-12)
        assert r["ate_ratio"] == pytest.approx(
            row["contour_error_mean"] / row["paper_ate"], rel=1e-12
        )
    lo, hi = summary["itae_ratio"].min(), summary["itae_ratio"].max()
    assert f"reach {lo:.2f} to {hi:.2f} times its ITAE" in verdict
    # Two seeds: the winner is the lowest median final fitness, the table is
    # in that order, and the verdict's number is the statistics table's.
    stats = pl.read_csv(out / "tables/statistics.csv")
    assert summary["fitness_median"].to_list() == sorted(stats["median"].to_list())
    assert f"median final fitness over 2 seeds, {summary['fitness_median'][0]:.1f}" in verdict
    assert "110 fitness evaluations against the paper's 6030" in verdict
    # The paper's ATE is compared with the contour error, side by side.
    cols = t5.columns
    assert cols.index("paper_ate") == cols.index("contour_error_mean") + 1
    assert f"{hi:.4f}" in md  # the summary table's cell, one format per column
    assert set(t5["algorithm"]) == {"PSO", "IWO", "GWO", "BBO"}
    t4 = pl.read_csv(out / "tables/table4_gains.csv")
    assert t4.columns == [
        "algorithm",
        "source",
        "axis",
        "ke",
        "mu",
        "kde",
        "lambda",
        "beta",
        "alpha",
    ]
    assert t4.height == 4 * 2 * 3
    # Under the default (recovered) conventions the paper's rows are read
    # as those conventions read them: mu and lambda exchanged.
    paper_rows = t4.filter(pl.col("source") == "paper (mu-lambda)")
    assert paper_rows.height == 4 * 3
    iwo_x = paper_rows.filter((pl.col("algorithm") == "IWO") & (pl.col("axis") == "x")).row(
        0, named=True
    )
    assert iwo_x["mu"] == g.Params.paper("IWO")["x.lambda"]
    assert iwo_x["lambda"] == g.Params.paper("IWO")["x.mu"]
    pub = pl.read_csv(out / "tables/published_gains.csv")
    assert pub.height == 4 * 5 and "paper_itae" in pub.columns
    st = pl.read_csv(out / "tables/statistics.csv")
    assert st["runs"].to_list() == [2, 2, 2, 2]
    runs = pl.read_csv(out / "tables/runs.csv")
    assert runs["evaluations"].to_list() == [110] * 8, "equal budgets, IWO included"
    parser = _Images()
    parser.feed((out / "report.html").read_text())
    assert len(parser.srcs) == 4 + 4  # summary, loops, learning, contours; one per contour
    assert all(s.startswith("data:image/png;base64,") for s in parser.srcs)
    meta = json.loads((out / "study.json").read_text())
    assert meta["evaluation budget per run"] == 110
    # Each algorithm's best run, exported as a controller under the study's
    # conventions, and listed in the report.
    runs_df = pl.read_csv(out / "tables/runs.csv")
    for a in ("pso", "iwo", "gwo", "bbo"):
        d = out / "controllers" / a
        for f in ("gantry_fofpid.h", "gantry_fofpid.c", "gantry_fofpid_replay.c"):
            assert (d / f).is_file(), f
        doc = json.loads((d / "gantry_fofpid.json").read_text())
        seed = runs_df.filter(pl.col("algorithm") == a).sort("fitness")["seed"][0]
        best = json.loads((out / "runs" / f"{a}-seed{seed}.json").read_text())["best"]
        assert [v for _, v in doc["parameters"]] == best
        assert g.SimConfig.from_dict(doc["config"]) == g.SimConfig.preset("paper")
        verdict = "NOT deployable" if doc["effort"]["chatter"] else "no chatter"
        assert f"(controllers/{a}/gantry_fofpid.c) ({verdict}" in md
        assert f"controllers/{a}/gantry_fofpid.c" in md
        assert f"controllers/{a}/gantry_fofpid.c" in html
    # The tuned ITAE in the table is the run's fitness on those contours.
    best_gwo = (
        pl.read_csv(out / "tables/runs.csv").filter(pl.col("algorithm") == "gwo")["fitness"].min()
    )
    avg = t5.filter((pl.col("algorithm") == "GWO") & (pl.col("contour") == "average"))["itae"][0]
    assert avg == pytest.approx(best_gwo, rel=1e-12)


def test_reproduce_on_the_default_local_pool(tmp_path):
    """The default scheduler: one local pool runs the study and draws the
    tracking figures on its workers."""
    out = tmp_path / "rep"
    args = ["reproduce", "--out", str(out), "--algorithms", "gwo,pso"]
    assert main([*args, "--iterations", "2", "--population", "4", "--workers", "2"]) == 0
    for c in g.CONTOUR_NAMES:
        assert (out / "figures" / f"tracking_{c}.png").stat().st_size > 10_000
    assert "The star: each algorithm" in (out / "report.html").read_text()


def test_ctrl_c_during_the_report_stops_promptly_and_keeps_the_runs(tmp_path):
    """SIGINT while the report's figures are being drawn on the default
    pool: the process stops within seconds (the figures not yet drawn are
    dropped) and the runs written before are intact."""
    out = tmp_path / "rep"
    args = ["reproduce", "--out", str(out), "--algorithms", "gwo,pso"]
    small = ["--iterations", "2", "--population", "4", "--workers", "2"]
    assert main([*args, *small]) == 0
    before = {p.name: p.read_bytes() for p in (out / "runs").glob("*.json")}
    assert len(before) == 2
    p = subprocess.Popen(
        [sys.executable, "-m", "gantry_rs", *args, *small],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    # The runs are reused (logged); the report follows.
    for line in p.stderr:
        if "skipping them" in line:
            break
    assert _interrupt(p) < 10.0
    after = {q.name: q.read_bytes() for q in (out / "runs").glob("*.json")}
    assert after == before
    for blob in after.values():
        assert json.loads(blob)["evaluations"] == 12


def _interrupt(p):
    """A second after the caller's cue, SIGINT to ``p``; checks that it
    ended as an interruption (exit 130, one line saying the finished runs are
    kept, no traceback) and returns the seconds it took to end."""
    time.sleep(1.0)
    t0 = time.perf_counter()
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    elapsed = time.perf_counter() - t0
    assert p.returncode == 130 and "Traceback" not in err, err[-2000:]
    assert err.strip().splitlines()[-1].startswith("gantry-rs reproduce: interrupted"), err
    return elapsed


def _children(pid):
    """The live processes whose parent is ``pid`` (from /proc)."""
    kids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            kids.append(int(stat.parent.name))
    return kids


def _alive(pid):
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc (Linux)")
def test_ctrl_c_during_the_runs_stops_the_workers_at_once(tmp_path):
    """SIGINT while the pool's workers run: the command stops within a few
    seconds and leaves none of its worker processes behind."""
    out = tmp_path / "rep"
    p = subprocess.Popen(
        [sys.executable, "-m", "gantry_rs", "reproduce", "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    for line in p.stderr:
        if line.startswith("reproduce:"):
            break
    # The workers start with the first runs; wait until both run.
    workers = []
    deadline = time.monotonic() + 60
    while len(workers) < 3 and time.monotonic() < deadline:
        time.sleep(0.2)
        workers = _children(p.pid)  # two workers and the resource tracker
    assert len(workers) >= 3, workers
    assert _interrupt(p) < 5.0
    deadline = time.monotonic() + 5
    while any(_alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not [w for w in workers if _alive(w)]
    assert not list((out / "runs").glob("*.json"))  # none had finished


def test_tracking_figure_reused_draws_what_a_fresh_one_draws(tmp_path):
    """The tracking figure's artists are reused across runs: its axes must
    cover each run's data, and drawing the heart after the circle must give
    the image (and limits) the heart gives on a new figure (the circle
    reaches beyond the heart's extent, so stale limits would show)."""
    pytest.importorskip("matplotlib")
    from gantry_rs import report
    from matplotlib.image import imread

    p = g.Params.paper("GWO")

    def limits():
        cv = report._CANVASES[threading.get_ident()]
        return [(ax.get_xlim(), ax.get_ylim()) for ax in cv.axs.ravel()]

    report._CANVASES.clear()
    report.fig_tracking(tmp_path / "fresh.png", "gwo", "heart", g.simulate(p, "heart", FAST))
    fresh_limits = limits()
    trace = g.simulate(p, "heart", FAST).trace
    for (xl, yl), col in zip(fresh_limits[:3], ["ex", "eym", "esync"]):
        assert xl[0] <= 0.0 and xl[1] >= trace["t"].max()
        assert yl[0] <= trace[col].min() and yl[1] >= trace[col].max()
    (xl, yl) = fresh_limits[3]
    assert xl[0] <= trace["rx"].min() and xl[1] >= trace["rx"].max()
    assert yl[0] <= trace["ry"].min() and yl[1] >= trace["ry"].max()

    report.fig_tracking(tmp_path / "circle.png", "gwo", "circle", g.simulate(p, "circle", FAST))
    report.fig_tracking(tmp_path / "reused.png", "gwo", "heart", g.simulate(p, "heart", FAST))
    assert limits() == fresh_limits
    fresh, reused, other = (imread(tmp_path / f) for f in ("fresh.png", "reused.png", "circle.png"))
    assert fresh.shape == reused.shape
    assert np.array_equal(fresh, reused)
    assert not np.array_equal(fresh, other)


def test_an_interrupted_report_leaves_the_earlier_one_whole(tmp_path, monkeypatch):
    """A report is staged and moved into place at the end: Ctrl-C while one
    is drawn (here, while the controllers are exported) leaves the earlier
    report there file for file, and no staging directory."""
    pytest.importorskip("matplotlib")
    from gantry_rs.report import render

    out = tmp_path / "study"
    one = spec(algorithms=("gwo",), seeds=(0,))
    first = render.write_report(one, study.run_study(one, out, "inline", lambda s: None), out)
    assert first.html == out / "report.html" and first.html.is_file()
    assert all(p.is_file() and p.parent.parent == out for p in first.figures)
    assert first.controllers["gwo"].is_file()

    def snapshot():
        return {
            p.relative_to(out).as_posix(): p.read_bytes()
            for p in out.rglob("*")
            if p.is_file() and "runs" not in p.relative_to(out).parts
        }

    before = snapshot()
    two = spec(algorithms=("gwo", "pso"), seeds=(0,))
    outcome = study.run_study(two, out, "inline", lambda s: None)

    def interrupted(*args, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(render, "export_controller", interrupted)
    with pytest.raises(KeyboardInterrupt):
        render.write_report(two, outcome, out)
    assert snapshot() == before
    assert not (out / render.STAGE).exists()
    monkeypatch.undo()
    second = render.write_report(two, outcome, out)
    listed = json.loads((out / "manifest.json").read_text())["files"]
    assert "controllers/pso/gantry_fofpid.c" in listed and second.controllers["pso"].is_file()
    assert not (out / render.STAGE).exists()
