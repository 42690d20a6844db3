"""Inverse calibration: each discrete convention changes what it should and
nothing else, and the fit recovers conventions it is given."""

import dataclasses
import json
import math

import gantry_rs as g
import numpy as np
import pytest
from gantry_rs import Params, SimConfig
from gantry_rs.calibration import (
    PAPER_SCALES_LOG10,
    Hypothesis,
    calibrate,
    coupled_plant,
    read_table4,
    simulate_cells,
)
from gantry_rs.config import AxisScale, TransferFunction

SHORT = SimConfig(duration=2.0)
GAINS = {a: Params.paper(a) for a in ("PSO", "IWO", "BBO", "GWO")}


def test_readings_exchange_exactly_the_named_entries():
    p = GAINS["IWO"]
    v = p.to_vector().reshape(3, 6)  # per axis: ke, kde, alpha, beta, mu, lambda
    for reading, swaps in [
        ("literal", []),
        ("mu-lambda", [(4, 5)]),
        ("alpha-beta", [(2, 3)]),
        ("both", [(4, 5), (2, 3)]),
    ]:
        want = v.copy()
        for i, j in swaps:
            want[:, [i, j]] = want[:, [j, i]]
        got = read_table4(p, reading).to_vector().reshape(3, 6)
        np.testing.assert_array_equal(got, want)


def test_couplings_change_only_the_y_axes():
    base = SimConfig(duration=2.0)
    p = GAINS["IWO"]
    runs = {}
    for c in ("superposition", "exchanged", "omitted"):
        cfg = base.replace(plant=coupled_plant(base.plant, c))
        runs[c] = g.simulate(p, "circle", cfg).metrics
    for c in ("exchanged", "omitted"):
        assert runs[c]["itae_x"] == runs["superposition"]["itae_x"]
        assert runs[c]["itae_ym"] != runs["superposition"]["itae_ym"]
    pl = base.plant
    assert coupled_plant(pl, "exchanged").ms == pl.sm
    assert coupled_plant(pl, "exchanged").sm == pl.ms
    # Omitted: the slave's voltage no longer moves the master at all.
    om = coupled_plant(pl, "omitted")
    u = np.ones(100)
    assert np.all(g._core.open_loop(list(om.sm.num), list(om.sm.den), 1e-3, u) == 0)
    assert om.x == pl.x and om.mm == pl.mm and om.ss == pl.ss
    assert isinstance(om.ms, TransferFunction)


@pytest.mark.parametrize(
    "reading, z, rtol",
    [
        # The specification's scales: a calm loop, equal to rounding.
        ("literal", [200, 6000, 10, 1300, 1.3e5, 10, 1300, 1.3e5, 10], 1e-12),
        # Wide scales near chattering amplify the rounding (measured 1.8e-3).
        ("mu-lambda", [300, 2e5, 40, 900, 1e6, 70, 1100, 3e5, 90], 1e-2),
    ],
)
def test_scales_folded_into_the_gains_equal_the_scales_themselves(reading, z, rtol):
    h = Hypothesis(reading=reading, shared_y=False)
    z = np.log10(z)
    folded = simulate_cells(GAINS, h, z, ["circle", "star"], SHORT, folded=True)
    exact = simulate_cells(GAINS, h, z, ["circle", "star"], SHORT)
    cfg = h.config(SHORT, z)
    for i, p in enumerate(GAINS.values()):
        for j, c in enumerate(["circle", "star"]):
            m = g.simulate(read_table4(p, reading), c, cfg).metrics
            want = [m["ate"], m["tesd"], m["itae"]]
            np.testing.assert_array_equal(exact[i, j], want)
            np.testing.assert_allclose(folded[i, j], want, rtol=rtol)


def test_itae_sum_is_the_sum_of_the_four_terms_and_nothing_else_changes():
    z = np.log10([200, 6000, 10, 1300, 1.3e5, 10])
    mean = simulate_cells(GAINS, Hypothesis(itae="mean"), z, ["circle"], SHORT)
    total = simulate_cells(GAINS, Hypothesis(itae="sum"), z, ["circle"], SHORT)
    np.testing.assert_array_equal(mean[..., :2], total[..., :2])
    m = g.simulate(GAINS["PSO"], "circle", SHORT).metrics
    parts = m["itae_x"] + m["itae_ym"] + m["itae_ys"] + m["itae_sync"]
    assert math.isclose(total[0, 0, 2], parts, rel_tol=1e-12)
    assert math.isclose(mean[0, 0, 2], parts / 4, rel_tol=1e-12)


def _targets(h, z, contours):
    """Table 5-like targets simulated from a known hypothesis and scales."""
    sim = simulate_cells(GAINS, h, z, contours, SHORT)
    return {c: {a: tuple(sim[i, j]) for i, a in enumerate(GAINS)} for j, c in enumerate(contours)}


def test_calibration_recovers_known_conventions():
    # Truth: the exchanged orders without Y coupling, at scales near the best
    # fit of the paper's Table 5 under that hypothesis.
    true = Hypothesis(reading="mu-lambda", coupling="omitted", itae="mean", shared_y=True)
    z_true = np.array([2.03, 2.44, 0.72, 1.28, 4.44, 0.49])
    contours = ["circle", "star", "heart"]
    targets = _targets(true, z_true, contours)
    wrong = dataclasses.replace(true, reading="literal")
    res = calibrate(
        GAINS,
        targets,
        candidates=[wrong, true],
        train=("circle", "star"),
        held_out=("heart",),
        log10_bounds=(0.0, 6.0),
        config=SHORT,
        # CMA-ES: BBO at this budget ended anywhere from 0.017 to 0.059 in
        # training error as the loop's rounding changed; CMA-ES gave 0.018 to
        # 0.044 (held out 0.038 to 0.051, the wrong reading 0.21 to 0.27)
        # over seeds 0 to 2.
        algorithm="cmaes",
        iterations=60,
        population=24,
        restarts=1,
        progress=False,
    )
    assert res.best.hypothesis == true
    # Stated tolerance: the recovered cells within about 6 % of the targets
    # (RMS log ratio) on the training contours and 10 % on the held-out one.
    # The scales themselves are not identifiable one by one (other scales
    # give the same cells to a few per cent), so they are not compared, and
    # where in that valley the search stops moves both errors (figures
    # above).
    assert res.best.train_error < 0.06, res.ranking()
    assert res.best.held_out_error < 0.1, res.ranking()
    # The wrong reading fits visibly worse: at least 4.8 times the true
    # one's training error in the runs above.
    assert res.fits[1].train_error > 3 * res.best.train_error
    cells = res.cells()
    assert cells.height == 4 * 3 * 3
    assert set(cells["split"]) == {"train", "held-out"}


def test_bad_calibration_inputs_name_the_field():
    with pytest.raises(g.ConfigError, match="^reading"):
        Hypothesis(reading="sideways")
    with pytest.raises(g.ConfigError, match="^targets"):
        calibrate(GAINS, {"circle": {}}, candidates=[Hypothesis()], held_out=(), progress=False)
    with pytest.raises(g.ConfigError, match="^log10_bounds"):
        calibrate(GAINS, {}, log10_bounds=(3, 1), progress=False)


def test_axis_scale_is_what_the_hypothesis_reports():
    h = Hypothesis(shared_y=True)
    s = h.scales(np.log10([1, 10, 100, 1000, 1e4, 1e5]))
    assert s["ym"] == s["ys"] == AxisScale(1000.0, 1e4, 1e5)
    assert h.scale_names[:3] == ("x.e_scale", "x.de_scale", "x.u_scale")


def test_calibrate_paper_quick_writes_its_tables(tmp_path):
    import subprocess
    import sys

    import polars as pl

    r = subprocess.run(
        [sys.executable, "-m", "gantry_rs", "calibrate-paper", "--quick", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    ranking = pl.read_csv(tmp_path / "ranking.csv")
    assert ranking.height == 4
    assert ranking["train_error"].is_sorted()
    cells = pl.read_csv(tmp_path / "cells.csv")
    assert cells.height == 4 * 4 * 3  # algorithms x contours x metrics
    assert set(cells["split"]) == {"train", "held-out"}
    assert (cells["ratio"] > 0).all()
    assert (tmp_path / "ratios.png").stat().st_size > 10_000
    assert (tmp_path / "tracking.png").stat().st_size > 10_000


def test_calibrate_paper_reads_ate_both_ways_on_request(tmp_path):
    import subprocess
    import sys

    import polars as pl

    cmd = [sys.executable, "-m", "gantry_rs", "calibrate-paper", "--quick", "--ate", "contour"]
    r = subprocess.run(
        [*cmd, "--iterations", "3", "--population", "6", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    ranking = pl.read_csv(tmp_path / "ranking.csv")
    assert ranking.height == 4 and set(ranking["ate"]) == {"contour"}
    assert all(n.endswith("/ate-contour") for n in ranking["hypothesis"])
    bad = subprocess.run([*cmd[:-1], "sideways"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--ate" in bad.stderr


def test_contour_ate_reads_the_contour_error_and_changes_nothing_else():
    z = np.log10([200, 6000, 10, 1300, 1.3e5, 10])
    track = simulate_cells(GAINS, Hypothesis(), z, ["star"], SHORT)
    cont = simulate_cells(GAINS, Hypothesis(ate="contour"), z, ["star"], SHORT)
    assert np.array_equal(track[..., 2], cont[..., 2])
    m = g.simulate(GAINS["GWO"], "star", SHORT).metrics
    # (10 ** log10(s) is s only to rounding.)
    np.testing.assert_allclose(
        cont[3, 0, :2], [m["contour_error_mean"], m["contour_error_std"]], rtol=1e-9
    )
    assert np.all(cont[..., 0] <= track[..., 0])
    assert "ate-contour" in Hypothesis(ate="contour").name


def test_paper_preset_and_paper_case_are_the_recorded_fit():
    from gantry_rs.calibration import PAPER_HYPOTHESIS, PAPER_SCALES_LOG10

    cfg = SimConfig.preset("paper")
    assert cfg == PAPER_HYPOTHESIS.config(SimConfig(), np.asarray(PAPER_SCALES_LOG10))
    assert SimConfig.preset("spec") == SimConfig()
    # The coupling is omitted: zero slave-to-master and master-to-slave models.
    assert cfg.plant.ms.num == (0.0,) and cfg.plant.sm.num == (0.0,)
    assert cfg.plant.mm == SimConfig().plant.mm
    p, c = g.calibration.paper_case("IWO")
    assert c == cfg
    assert p == read_table4(Params.paper("IWO"), "mu-lambda")
    # paper_case reproduces the calibration's own cell for that algorithm.
    cells = simulate_cells(
        {"IWO": Params.paper("IWO")}, PAPER_HYPOTHESIS, PAPER_SCALES_LOG10, ["circle"]
    )
    m = g.simulate(p, "circle", c).metrics
    assert cells[0, 0, 0] == m["contour_error_mean"]
    assert cells[0, 0, 2] == m["itae"]
    with pytest.raises(g.ConfigError, match="^preset"):
        SimConfig.preset("matlab")


def test_the_paper_presets_stated_fit_quality_holds():
    # The docstrings state the recorded fit's typical factors (2.45 on the
    # training contours, 3.05 held out); recompute them from the cells. A
    # change of rounding in the loop moves their third digit (the modal plant
    # moved the held-out factor from 3.0557 to 3.0520), hence 0.01.
    from gantry_rs.calibration import PAPER_HYPOTHESIS, PAPER_SCALES_LOG10, _log_ratio
    from gantry_rs.paper import TABLE5

    algs = ("PSO", "IWO", "BBO", "GWO")
    gains = {a: Params.paper(a) for a in algs}
    for contours, factor in ((["circle", "star"], 2.45), (["heart", "bow"], 3.05)):
        sim = simulate_cells(gains, PAPER_HYPOTHESIS, PAPER_SCALES_LOG10, contours)
        pub = np.array([[TABLE5[c][a] for c in contours] for a in algs])
        rms = float(np.sqrt(np.mean(_log_ratio(sim, pub) ** 2)))
        assert abs(math.exp(rms) - factor) <= 0.01


def test_presets_under_the_paper_conventions_read_table4_its_way(tmp_path):
    from gantry_rs.report import presets_table

    t = presets_table(SimConfig.preset("paper"))
    assert set(t["reading"]) == {"mu-lambda"}
    p, c = g.calibration.paper_case("GWO")
    m = g.simulate(p, "star", c).metrics
    row = t.filter((t["algorithm"] == "GWO") & (t["contour"] == "star")).row(0, named=True)
    assert row["itae"] == m["itae"] and row["contour_error_std"] == m["contour_error_std"]
    assert set(presets_table(SimConfig())["reading"]) == {"literal"}
    assert set(presets_table(SimConfig.preset("paper").replace(tune_scales=True))["reading"]) == {
        "mu-lambda"
    }


def test_the_commands_default_to_the_paper_conventions(tmp_path):
    import polars as pl
    from gantry_rs.__main__ import main
    from gantry_rs.report.render import _intro

    def reading(*args):
        out = tmp_path / "t.csv"
        assert main(["presets", *args, "--out", str(out)]) == 0
        return set(pl.read_csv(out)["reading"])

    assert reading() == {"mu-lambda"}
    assert reading("--conventions", "paper") == {"mu-lambda"}
    assert reading("--conventions", "spec") == {"literal"}
    cfg = tmp_path / "c.toml"
    cfg.write_text("ts = 0.001\n")
    assert reading("--config", str(cfg)) == {"literal"}
    cfg.write_text('preset = "paper"\n')
    assert reading("--config", str(cfg)) == {"mu-lambda"}
    for conv in ("paper", "spec"):
        assert main(["presets", "--conventions", conv, "--config", str(cfg)]) == 2
    # The report says which conventions it ran under.
    assert "recovered from the paper's Tables 4 and 5" in _intro(SimConfig.preset("paper"))
    assert "specification's conventions" in _intro(SimConfig())


def test_a_toml_file_can_start_from_the_paper_conventions(tmp_path):
    cfg = SimConfig.from_toml('preset = "paper"\n')
    assert cfg == SimConfig.preset("paper")
    # Its own keys override the preset's, the rest stays the preset's.
    over = SimConfig.from_toml('preset = "paper"\nduration = 2.0\n[axes.x]\ne_scale = 50.0\n')
    assert over.duration == 2.0 and over.axes.x.e_scale == 50.0
    assert over.axes.x.de_scale == cfg.axes.x.de_scale and over.plant == cfg.plant
    # The preset's scales are the recorded log10 values through the core's
    # conversion, the same as the calibration's own.
    assert cfg.axes.x.e_scale == pytest.approx(10 ** PAPER_SCALES_LOG10[0], rel=1e-15)
    assert SimConfig.from_toml('preset = "spec"\n') == SimConfig()
    with pytest.raises(g.ConfigError, match='^preset: unknown conventions "matlab"'):
        SimConfig.from_toml('preset = "matlab"\n')
    # The binary's run files read it too.
    run = tmp_path / "run.toml"
    run.write_text('preset = "paper"\n[optimizer]\nalgorithm = "gwo"\n')
    sim_json, _ = g._core.run_config_from_toml(run.read_text())
    assert SimConfig.from_dict(json.loads(sim_json)) == cfg


EXACT = "exact-integrator"


def _with_method(c: SimConfig) -> SimConfig:
    return c.replace(oustaloup=dataclasses.replace(c.oustaloup, method="zoh"))


def _with_fuzzy(c: SimConfig) -> SimConfig:
    return c.replace(fuzzy={"t_norm": "product", "aggregation": "sum"})


@pytest.mark.parametrize(
    "field, value, change",
    [
        ("duration", 2.5, lambda c: c.replace(duration=2.5)),
        ("time_law", "uniform-u", lambda c: c.replace(time_law="uniform-u")),
        (
            "integral_mode",
            "exact-integrator",
            lambda c: c.replace(integral_mode="exact-integrator"),
        ),
        ("method", "zoh", _with_method),
        ("contour_variant", "published", lambda c: c.replace(contour_variant="published")),
        ("fuzzy", "product-sum", _with_fuzzy),
    ],
)
def test_each_setting_is_the_config_change_it_names(field, value, change):
    # A hypothesis's setting is the same as that change made to the base
    # config, and it changes the cells (each setting is a real dimension).
    z = np.log10([411, 2.75e4, 7.28, 52.9, 65.9, 3.05])
    h = Hypothesis(reading="mu-lambda", coupling="omitted", **{field: value})
    plain = dataclasses.replace(h, **{field: None})
    assert h.config(SHORT, z) == plain.config(change(SHORT), z)
    got = simulate_cells(GAINS, h, z, ["star"], SHORT)
    np.testing.assert_array_equal(got, simulate_cells(GAINS, plain, z, ["star"], change(SHORT)))
    assert not np.array_equal(got, simulate_cells(GAINS, plain, z, ["star"], SHORT))
    shown = f"{value:g}" if field == "duration" else value
    assert h.name == f"{plain.name}/{field.replace('_', '-')}-{shown}"
    assert plain.name == "mu-lambda/omitted/itae-mean/y-shared"
    assert h.setting_values(SHORT)[field] == value
    # Nothing else moves: every other setting keeps the base's value.
    others = {k: v for k, v in h.setting_values(SHORT).items() if k != field}
    assert others == {k: v for k, v in plain.setting_values(SHORT).items() if k != field}


def test_variations_change_one_setting_at_a_time():
    from gantry_rs.calibration import SETTINGS, hypotheses, variations

    h = Hypothesis(reading="mu-lambda", coupling="omitted", ate="contour")
    v = variations(h)
    assert v[0] == h
    assert len(v) == 1 + sum(len(vals) for vals in SETTINGS.values())
    for c in v[1:]:
        diff = [f.name for f in dataclasses.fields(h) if getattr(c, f.name) != getattr(h, f.name)]
        assert len(diff) == 1 and diff[0] in SETTINGS
    assert len(set(c.name for c in v)) == len(v)
    # A setting as a product dimension, and unknown names refused.
    assert len(hypotheses(("literal",), ("omitted",), ("mean",), (True,), duration=(None, 20))) == 2
    with pytest.raises(g.ConfigError, match="^settings: unknown 'horizon'"):
        hypotheses(horizon=(20,))
    with pytest.raises(g.ConfigError, match="^settings: unknown 'horizon'"):
        variations(h, {"horizon": (20,)})
    for bad, match in (
        ({"method": "euler"}, "^oustaloup.method"),
        ({"fuzzy": "product"}, "^fuzzy: expected"),
        ({"fuzzy": "min-mean"}, "^fuzzy.aggregation"),
        ({"duration": "long"}, "^duration"),
        ({"duration": -1.0}, "^duration"),
        ({"time_law": "cubic"}, "^time_law"),
    ):
        with pytest.raises(g.ConfigError, match=match):
            Hypothesis(**bad)


def test_calibration_ranks_the_true_duration_first():
    # Targets simulated with a 3 s contour (the base config's is 2 s): the
    # fit under the true duration beats the one under the base's, whose
    # scales cannot make a slower contour's errors and a longer ITAE
    # horizon. Measured over seeds 0 to 2: the true duration's training
    # error 0.087 to 0.14, the base's 0.40 to 0.61 (3.0 to 7.0 times).
    true = Hypothesis(reading="mu-lambda", coupling="omitted", duration=3.0)
    z_true = np.array([2.03, 2.44, 0.72, 1.28, 4.44, 0.49])
    contours = ["circle", "star"]
    targets = _targets(true, z_true, contours)
    res = calibrate(
        GAINS,
        targets,
        candidates=[dataclasses.replace(true, duration=None), true],
        train=("circle", "star"),
        held_out=(),
        log10_bounds=(0.0, 6.0),
        config=SHORT,
        algorithm="cmaes",
        iterations=60,
        population=24,
        restarts=1,
        progress=False,
    )
    assert res.best.hypothesis == true, res.ranking()
    assert res.best.train_error < 0.2, res.ranking()
    assert res.fits[1].train_error > 2.5 * res.best.train_error, res.ranking()
    r = res.ranking()
    assert r["duration"].to_list() == [3.0, 2.0]
    assert "/duration-3" in r["hypothesis"][0]
