"""tune(..., checkpoint=dir) and resume(dir): the binary's run directory from
Python, and an interrupted run resumed equals an uninterrupted one."""

from __future__ import annotations

import json
import os
import signal

import gantry_rs as g
import pytest
from gantry_rs import _core

CFG = g.SimConfig(duration=0.3, sync="cross-coupled", tune_kc=True)
KW = dict(contours=["star", "circle"], config=CFG, iterations=8, population=8, seed=3)


def same_history(a, b):
    assert a.history.columns == b.history.columns
    assert a.history.rows() == b.history.rows()


def test_an_interrupted_run_resumed_equals_an_uninterrupted_one(tmp_path):
    whole = g.tune("gwo", checkpoint=tmp_path / "whole", checkpoint_every=1, **KW)
    plain = g.tune("gwo", **KW)
    same_history(whole, plain)
    assert whole.fitness == plain.fitness

    def ctrl_c_at_4(p):
        if p.iteration == 4:
            os.kill(os.getpid(), signal.SIGINT)

    part = tmp_path / "part"
    with pytest.raises(KeyboardInterrupt):
        g.tune("gwo", checkpoint=part, checkpoint_every=0, callback=ctrl_c_at_4, **KW)
    saved = json.loads((part / "checkpoint.json").read_text())
    assert saved["run"]["iteration"] == 5  # iterations 0..4 done
    assert not (part / "best.json").exists()
    seen = []
    resumed = g.resume(part, callback=lambda p: seen.append(p.iteration))
    assert seen == [5, 6, 7, 8]
    same_history(resumed, whole)
    assert resumed.fitness == whole.fitness
    assert resumed.best == whole.best
    assert resumed.metrics.equals(whole.metrics)
    # The directories agree file for file (best.json but for the wall time).
    for name in ("history.csv", "trace_star.csv", "trace_circle.csv"):
        assert (part / name).read_text() == (tmp_path / "whole" / name).read_text(), name
    a, b = (json.loads((d / "best.json").read_text()) for d in (part, tmp_path / "whole"))
    a.pop("wall_time_s"), b.pop("wall_time_s")
    assert a == b
    # A finished run resumes as it stands.
    again = g.resume(part)
    same_history(again, whole)
    # load_run reads what tune wrote.
    run = g.load_run(part)
    assert run.fitness == whole.fitness
    assert run.optimizer["algorithm"] == "gwo"


def test_checkpoint_refuses_what_a_run_directory_cannot_record(tmp_path):
    with pytest.raises(g.ConfigError, match="by name"):
        g.tune("pso", contours=[g.contours.star()], checkpoint=tmp_path / "a", iterations=1)
    with pytest.raises(g.ConfigError, match="initial"):
        g.tune("pso", checkpoint=tmp_path / "b", iterations=1, initial=[[0.5] * 18] * 30)
    with pytest.raises(g.ConfigError, match="checkpoint_every"):
        g.tune("pso", checkpoint=tmp_path / "c", iterations=1, checkpoint_every=-1)
    short = dict(config=g.SimConfig(duration=0.1), contours="star", iterations=1, population=4)
    g.tune("pso", checkpoint=tmp_path / "d", **short)
    with pytest.raises(g.ConfigError, match="already holds a run"):
        g.tune("pso", checkpoint=tmp_path / "d", **short)
    with pytest.raises(g.ConfigError, match="not a run directory"):
        g.resume(tmp_path / "nowhere")
    # A user's own directory is never written over.
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "history.csv").write_text("my data\n")
    with pytest.raises(g.ConfigError, match="not a run directory"):
        g.tune("pso", checkpoint=mine, **short)
    assert (mine / "history.csv").read_text() == "my data\n"


def test_the_binary_resumes_a_python_run(tmp_path):
    # The same files: a run started from Python continues in the binary's
    # reader (the run file parses and the checkpoint loads).
    out = tmp_path / "r"
    g.tune("bbo", checkpoint=out, **KW)
    sim_json, opt_json = _core.run_config_from_toml((out / "config.toml").read_text())
    assert json.loads(opt_json)["contours"] == ["star", "circle"]
    assert g.SimConfig.from_dict(json.loads(sim_json)) == CFG


SMALL = dict(contours=["circle"], config=g.SimConfig(duration=0.2), iterations=5, population=10)


def interrupted_at(tmp_path, name, algorithm, stop_at, **kw):
    def ctrl_c(p):
        if p.iteration == stop_at:
            os.kill(os.getpid(), signal.SIGINT)

    d = tmp_path / name
    with pytest.raises(KeyboardInterrupt):
        g.tune(algorithm, checkpoint=d, checkpoint_every=0, callback=ctrl_c, **{**SMALL, **kw})
    return d


@pytest.mark.parametrize("algorithm", g.optim.ALGORITHMS)
@pytest.mark.parametrize("stop_at", [0, 3])
def test_every_algorithm_resumes_to_the_uninterrupted_run(tmp_path, algorithm, stop_at):
    whole = g.tune(algorithm, **SMALL)
    part = interrupted_at(tmp_path, "part", algorithm, stop_at)
    resumed = g.resume(part)
    same_history(resumed, whole)
    assert resumed.fitness == whole.fitness and resumed.best == whole.best


def test_resume_after_a_config_edit_is_identical_or_refused(tmp_path):
    whole = g.tune("iwo", **SMALL)
    original = (interrupted_at(tmp_path, "base", "iwo", 2) / "config.toml").read_text()
    assert "ts = 0.001" in original and "seed = 0" in original
    # Edits that leave the run as it was: a comment, another spelling of a number.
    for i, text in enumerate(
        ["# my note\n" + original, original.replace("ts = 0.001", "ts = 1e-3")]
    ):
        d = interrupted_at(tmp_path, f"same{i}", "iwo", 2)
        (d / "config.toml").write_text(text)
        r = g.resume(d)
        same_history(r, whole)
        assert r.fitness == whole.fitness
    # Edits that change the run: refused, naming the field, with nothing written.
    for i, (old, new, field) in enumerate(
        [
            ("ts = 0.001", "ts = 0.0005", "ts"),
            ("seed = 0", "seed = 1", "optimizer.seed"),
            ("duration = 0.2", "duration = 0.3", "duration"),
            ('contours = ["circle"]', 'contours = ["star"]', "optimizer.contours"),
        ]
    ):
        d = interrupted_at(tmp_path, f"edit{i}", "iwo", 2)
        assert old in original, old
        (d / "config.toml").write_text(original.replace(old, new))
        before = {f.name: f.read_bytes() for f in d.iterdir() if f.name != "config.toml"}
        with pytest.raises(g.ConfigError, match=field):
            g.resume(d)
        after = {f.name: f.read_bytes() for f in d.iterdir() if f.name != "config.toml"}
        assert before == after, field


def _interrupted_at_3(src, alg, population, seed):
    """A short tune into ``src``, interrupted by Ctrl-C after iteration 3
    (its checkpoint written)."""

    def stop(p):
        if p.iteration == 3:
            os.kill(os.getpid(), signal.SIGINT)

    with pytest.raises(KeyboardInterrupt):
        g.tune(
            alg,
            contours=["star"],
            config=g.SimConfig(duration=0.3),
            iterations=8,
            population=population,
            seed=seed,
            checkpoint=src,
            checkpoint_every=0,
            callback=stop,
            progress=False,
        )
    return src


def _edited(tmp_path, src, name, edit):
    import shutil

    d = tmp_path / name
    shutil.copytree(src, d)
    cp = json.loads((d / "checkpoint.json").read_text())
    edit(cp, cp["run"], cp["run"]["opt"])
    (d / "checkpoint.json").write_text(json.dumps(cp))
    return d


def test_an_edited_checkpoint_is_refused_on_both_command_lines(tmp_path, binary):
    """A checkpoint is trusted only once checked: a best fitness or a
    position that the run could not have, settings that differ from
    config.toml, a stop reason the budget cannot give, an unknown format.
    Each of these resumed with exit 0 before."""
    import subprocess

    src = _interrupted_at_3(tmp_path / "src", "pso", population=6, seed=1)

    def best(value):
        def edit(cp, run, opt):
            opt["gbest_f"] = value
            run["history"][-1]["best"] = value

        return edit

    def outside(cp, run, opt):
        opt["gbest"][0] = 5.0
        run["history"][-1]["best_x"][0] = 5.0

    def only_opt(cp, run, opt):
        opt["gbest_f"] = opt["gbest_f"] - 1.0

    cases = {
        "best-minus-one": (best(-1.0), "evaluates to"),
        "best-lowered": (best(200.0), "evaluates to"),
        "opt-disagrees": (only_opt, "history's last best"),
        "outside": (outside, "outside the box"),
        # A particle's position or personal best outside the box (accepted
        # before: only the best was checked).
        "x-outside": (lambda cp, run, opt: opt["x"].__setitem__(0, 5.0), "opt.x"),
        "pbest-outside": (lambda cp, run, opt: opt["pbest"].__setitem__(3, -2.0), "opt.pbest"),
        "budget": (lambda cp, run, opt: run["budget"].update(iterations=9), "iterations 9"),
        "setting": (lambda cp, run, opt: opt["s"].update(w=0.5), "settings differ"),
        "target": (lambda cp, run, opt: run.update(stop="target"), "target"),
        "iterations": (lambda cp, run, opt: run.update(stop="iterations"), "iterations"),
        "format": (lambda cp, run, opt: cp.update(format=2), "unsupported format"),
        # Another algorithm's name on this state: said as such (a parser
        # error with a character position before).
        "algorithm": (lambda cp, run, opt: opt.update(algorithm="gwo"), "config.toml's algorithm"),
        "wrong-type": (lambda cp, run, opt: opt.update(started="yes"), "not a valid checkpoint"),
        "no-algorithm": (lambda cp, run, opt: opt.update(algorithm=None), "got null"),
        # A particle's fitness below the best the run kept (resumed before).
        "f-below-best": (
            lambda cp, run, opt: opt["f"].__setitem__(0, -1e9),
            "below the best fitness",
        ),
        "format-text": (lambda cp, run, opt: cp.update(format="1"), "not a valid checkpoint"),
        # History rows out of order were resumed and written to history.csv.
        "history-order": (
            lambda cp, run, opt: run["history"][1].update(iteration=999),
            "row 1 says iteration 999",
        ),
        "history-evaluations": (
            lambda cp, run, opt: run["history"][2].update(evaluations=1),
            "row 2 has 1 evaluations",
        ),
        "garbled-config": (lambda cp, run, opt: cp.update(config="x y z"), "checkpoint.config"),
    }
    for name, (edit, what) in cases.items():
        d = _edited(tmp_path, src, name, edit)
        with pytest.raises(g.ConfigError, match="checkpoint") as e:
            g.resume(d)
        assert what in str(e.value), (name, str(e.value))
        r = subprocess.run([binary, "resume", str(d)], capture_output=True, text=True, timeout=60)
        assert r.returncode == 2, (name, r.returncode, r.stderr)
        assert what in r.stderr and len(r.stderr.strip().splitlines()) == 1, (name, r.stderr)
        assert "column" not in r.stderr, (name, r.stderr)
    # The unedited checkpoint still resumes.
    assert g.resume(_edited(tmp_path, src, "as-written", lambda *a: None)).fitness > 0


@pytest.mark.parametrize(
    "alg,edits",
    [
        # The counters the schedules are read from (GWO's a, IWO's sigma).
        (
            "gwo",
            {
                "opt.moves": lambda opt: opt.update(moves=opt["moves"] + 5),
                # The schedule's length (it resumed, and ended elsewhere).
                "opt.iterations": lambda opt: opt.update(iterations=100),
            },
        ),
        (
            "iwo",
            {
                "opt.t": lambda opt: opt.update(t=opt["t"] + 1),
                "opt.sown": lambda opt: opt.update(sown=opt["sown"] - 3),
            },
        ),
        # DE's and CMA-ES's positions, as every other optimiser's.
        (
            "de",
            {
                "opt.x": lambda opt: opt["x"].__setitem__(2, 7.0),
                "opt.cr": lambda opt: opt["cr"].__setitem__(0, 1.5),
            },
        ),
        ("cmaes", {"opt.best.x": lambda opt: opt["best"]["x"].__setitem__(0, -3.0)}),
    ],
)
def test_counters_and_positions_of_every_optimiser_are_checked(tmp_path, binary, alg, edits):
    import subprocess

    src = _interrupted_at_3(tmp_path / "src", alg, population=12 if alg == "iwo" else 6, seed=2)
    for field, edit in edits.items():
        d = _edited(tmp_path, src, field, lambda cp, run, opt, e=edit: e(opt))
        with pytest.raises(g.ConfigError, match="checkpoint." + field.replace(".", r"\.")):
            g.resume(d)
        r = subprocess.run([binary, "resume", str(d)], capture_output=True, text=True, timeout=60)
        assert r.returncode == 2 and f"checkpoint.{field}" in r.stderr, (field, r.stderr)
    assert g.resume(_edited(tmp_path, src, "as-written", lambda *a: None)).fitness > 0
