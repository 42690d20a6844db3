"""The baseline laws in the study: each law tuned with the same budget,
seeds and starting draw, its runs kept apart, and the families table."""

import json

import gantry_rs as g
import numpy as np
import polars as pl
import pytest
from gantry_rs import study
from gantry_rs.__main__ import main
from gantry_rs.params import LAW_GAINS
from gantry_rs.report.families import families_sentence, families_table
from gantry_rs.study import StudySpec, execution
from scipy import stats

FAST = g.SimConfig(duration=0.5)
LAWS = tuple(LAW_GAINS)


def spec(**kw):
    base = dict(
        algorithms=("gwo", "pso"),
        seeds=(0, 1),
        iterations=2,
        population=5,
        contours=("star", "circle"),
        config=FAST,
        controllers=LAWS,
    )
    base.update(kw)
    return StudySpec(**base)


def test_the_controllers_are_checked_by_name():
    with pytest.raises(g.ConfigError, match="controllers: unknown law 'pd'.*fuzzy-pid"):
        spec(controllers=("fofpid", "pd"))
    with pytest.raises(g.ConfigError, match="controllers: 'pid' is listed twice"):
        spec(controllers=("pid", "pid"))
    # The config's own law comes first, listed or not.
    assert spec(controllers=("pid",)).laws == ("fofpid", "pid")
    assert spec(controllers=None).laws == ("fofpid",)
    assert spec(controllers=("fofpid",), config=FAST.replace(controller="pid")).laws == (
        "pid",
        "fofpid",
    )


def test_the_config_laws_tasks_are_the_study_without_controllers():
    """Adding laws leaves the config's own tasks (and so their stored runs)
    as they were; each other law's task says its law and runs its config."""
    plain = spec(controllers=None).tasks()
    both = spec().tasks()
    assert both[: len(plain)] == plain
    rest = both[len(plain) :]
    assert len(rest) == (len(LAWS) - 1) * len(plain)
    for t in rest:
        assert g.SimConfig.from_toml(t["config"]).controller == t["controller"] != "fofpid"
    assert len({t["key"] for t in both}) == len(both)


def test_every_law_starts_from_its_seeds_draw_mapped_onto_its_box():
    """The starting population of a seed is the seed's uniform draw (of
    the law's width), each entry mapped onto its own box."""
    seen = {}

    def fake_tune(algorithm, initial, config, **kw):
        seen[config.controller] = (initial, config)
        raise RuntimeError("stop")

    for t in spec(algorithms=("gwo",), seeds=(3,)).tasks():
        with pytest.MonkeyPatch.context() as m:
            m.setattr("gantry_rs.optim.tune", fake_tune)
            with pytest.raises(RuntimeError):
                execution.run_task(t)
    assert sorted(seen) == sorted(LAWS)
    for init, cfg in seen.values():
        lo, hi = (np.array(b) for b in cfg._sim.parameter_bounds())
        u = np.random.default_rng([3, 0x6A47]).uniform(0.1, 1.9, size=(5, cfg.dim))
        np.testing.assert_allclose(init, lo + (hi - lo) * (u - 0.1) / 1.8, rtol=1e-15)


@pytest.fixture(scope="module")
def outcome(tmp_path_factory):
    out = tmp_path_factory.mktemp("families")
    res = study.run_study(spec(), out, scheduler="inline", log=lambda *_: None)
    return out, res


def test_each_law_runs_every_algorithm_and_seed_and_keeps_its_own_files(outcome):
    out, res = outcome
    assert not res.failed
    got = sorted((r.controller, r.algorithm, r.seed) for r in res.results)
    want = sorted((c, a, s) for c in LAWS for a in ("gwo", "pso") for s in (0, 1))
    assert got == want
    for r in res.results:
        name = f"{r.algorithm}-seed{r.seed}.json"
        if r.controller != "fofpid":
            name = f"{r.controller}-{name}"
        stored = json.loads((out / "runs" / name).read_text())
        assert stored["fitness"] == r.fitness and stored["controller"] == r.controller
        # Every run used the whole budget, and its best is a vector of its law.
        assert r.evaluations == spec().evaluations
        assert len(r.best) == 3 * len(LAW_GAINS[r.controller])
        # The stored fitness and summary are the best's own.
        cfg = FAST.replace(controller=r.controller)
        assert g.fitness(r.best, ["star", "circle"], cfg) == pytest.approx(r.fitness, rel=1e-12)
        m = g.evaluate(r.best, ["star", "circle"], cfg)
        avg = m.filter(m["contour"] == "average").row(0, named=True)
        assert r.summary["ate"] == avg["ate"] and r.summary["chatter"] == bool(m["chatter"].any())
        worst = max(m[c].max() for c in ("du_rms_x", "du_rms_ym", "du_rms_ys"))
        assert r.summary["du_rms_worst"] == worst and r.summary["max_sync"] == m["max_sync"].max()
    again = study.run_study(spec(), out, scheduler="inline", log=lambda *_: None)
    assert again.skipped == len(res.results)


def test_the_families_table_from_the_runs(outcome):
    _, res = outcome
    df = families_table(res.results, ("star", "circle"), FAST)
    assert df.height == len(LAWS) * 2
    fit = {}
    for r in res.results:
        fit.setdefault((r.controller, r.algorithm), []).append(r.fitness)
    names = {"fofpid": "FOFPID", "pid": "PID", "fopid": "FOPID", "fuzzy-pid": "fuzzy PID"}
    for row in df.iter_rows(named=True):
        law = next(k for k, v in names.items() if v == row["controller"])
        alg = row["algorithm"].lower()
        mine, ref = fit[(law, alg)], fit[("fofpid", alg)]
        assert row["runs"] == 2
        assert row["fitness_median"] == pytest.approx(np.median(mine), rel=1e-12)
        assert row["fitness_ratio"] == pytest.approx(np.median(mine) / np.median(ref), rel=1e-12)
        if law == "fofpid":
            assert row["ranksum_p"] is None
        else:
            assert row["ranksum_p"] == pytest.approx(stats.ranksums(mine, ref).pvalue)
        assert 0 <= row["chattering"] <= 2 and row["du_rms_worst"] > 0
    said = families_sentence(df)
    for law in ("PID", "FOPID", "fuzzy PID"):
        assert f"the {law}'s median fitness is" in said
    assert "of 2 optimisers" in said


def test_reproduce_with_controllers_reports_the_families(tmp_path, capsys):
    out = tmp_path / "rep"
    code = main(
        [
            "reproduce",
            "--quick",
            "--algorithms",
            "gwo",
            "--controllers",
            "pid,fuzzy-pid",
            "--scheduler",
            "inline",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    err = capsys.readouterr().err
    assert "3 controller laws x 1 algorithm" in err
    table = (out / "tables" / "families.csv").read_text().splitlines()
    assert len(table) == 4 and table[1].startswith("FOFPID,GWO,1,")
    html = (out / "report.html").read_text()
    assert "Controller families" in html and "Against the baselines" in html
    doc = json.loads((out / "study.json").read_text())
    assert doc["controllers"] == ["fofpid", "pid", "fuzzy-pid"]
    assert sorted(p.name for p in (out / "runs").iterdir()) == [
        "fuzzy-pid-gwo-seed0.json",
        "gwo-seed0.json",
        "pid-gwo-seed0.json",
    ]
    assert main(["reproduce", "--quick", "--controllers", "pd", "--out", str(tmp_path / "x")]) == 2
    assert "--controllers: unknown law 'pd'" in capsys.readouterr().err


@pytest.mark.parametrize("law", LAWS)
def test_tune_returns_each_laws_vector_and_its_run_directory_reads_back(law, tmp_path):
    cfg = FAST.replace(controller=law, tune_kc=True, sync="cross-coupled")
    r = g.tune("gwo", ["star"], cfg, iterations=1, population=5, checkpoint=tmp_path / "run")
    assert len(r.x) == cfg.dim == 3 * len(LAW_GAINS[law]) + 1
    assert r.fitness == g.fitness(r.x, ["star"], cfg)
    run = g.load_run(tmp_path / "run")

    def vec(p):
        return p.to_vector() if isinstance(p, g.Params) else np.asarray(p)

    assert isinstance(r.best, g.Params) == (law == "fofpid")
    np.testing.assert_array_equal(vec(run.best), vec(r.best))
    assert run.fitness == r.fitness
    u = g.Controller(run).run(g.simulate(r.best, "star", cfg).trace)
    assert u.shape[1] == 3


def test_reproduce_held_out_shows_which_gains_survive(tmp_path, capsys):
    out = tmp_path / "rep"
    args = ["reproduce", "--quick", "--algorithms", "gwo,pso", "--scheduler", "inline"]
    assert main([*args, "--held-out", "2", "--out", str(out)]) == 0
    table = pl.read_csv(out / "tables" / "held_out.csv")
    assert table["algorithm"].to_list() == ["GWO", "PSO"]
    html = (out / "report.html").read_text()
    assert "Which gains survive" in html and "held-out plants" in html
    # Each row is the exported controller's own robustness on the same set.
    for row in table.iter_rows(named=True):
        doc = json.loads(
            (out / "controllers" / row["algorithm"].lower() / "gantry_fofpid.json").read_text()
        )
        cfg = g.SimConfig.from_dict(doc["config"])
        v = [x for _, x in doc["parameters"]]
        want = g.robustness(v, cfg, n=2, gain=0.2, poles=0.2, seed=0, progress=False)
        s = want.summary.row(0, named=True)
        assert row["runs"] == s["runs"] == 8
        assert row["ate_worst"] == pytest.approx(s["ate_worst"], rel=1e-12)
        assert row["chattered"] == s["chattered"]
    # On by default at 20 plants; 0 leaves it out; refused out of range.
    default = tmp_path / "default"
    assert main([*args, "--out", str(default)]) == 0
    assert pl.read_csv(default / "tables" / "held_out.csv")["plants"].to_list() == [20, 20]
    plain = tmp_path / "plain"
    assert main([*args, "--held-out", "0", "--out", str(plain)]) == 0
    assert not (plain / "tables" / "held_out.csv").exists()
    assert "Which gains survive" not in (plain / "report.html").read_text()
    assert main([*args, "--held-out", "-1", "--out", str(tmp_path / "x")]) == 2
    assert "--held-out: must be from 0 to 10000" in capsys.readouterr().err


def test_the_loops_figure_draws_each_controllers_return_ratios(tmp_path):
    pytest.importorskip("matplotlib")
    from gantry_rs.report import figures

    p, cfg = g.calibration.paper_case("GWO")
    path = tmp_path / "loops.png"
    figures.fig_loops(path, {"GWO": (list(p.to_vector()), cfg.to_toml())})
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 20_000
