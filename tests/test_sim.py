"""The closed loop: trace and metrics recomputed independently, determinism,
divergence, sync architectures, time laws."""

import math

import gantry_rs as g
import numpy as np
import polars as pl
import pytest
from gantry_rs import Params, ParamsError, SimConfig, contours

GWO = Params.paper("GWO")
SHORT = SimConfig(duration=2.0)


def test_trace_columns_and_metric_keys():
    r = g.simulate(GWO, "star", SHORT)
    assert r.trace.columns == list(g.results.TRACE_COLUMNS)
    assert r.trace.height == round(2.0 / 1e-3) + 1
    assert set(r.metrics) == set(g.results.METRIC_KEYS)
    assert r.metrics["diverged"] is False and r.metrics["diverged_at"] is None


@pytest.mark.parametrize("name", g.CONTOUR_NAMES)
def test_metrics_recomputed_from_trace(name):
    cfg = SimConfig(duration=3.0)
    r = g.simulate(GWO, name, cfg)
    t = r.trace
    ts = cfg.ts
    tt = t["t"].to_numpy()
    np.testing.assert_allclose(tt, np.arange(len(tt)) * ts)
    # Errors are reference minus measurement; sync is master minus slave.
    np.testing.assert_allclose(t["ex"], t["rx"] - t["x"], atol=1e-9)
    np.testing.assert_allclose(t["eym"], t["ry"] - t["ym"], atol=1e-9)
    np.testing.assert_allclose(t["esync"], t["ym"] - t["ys"], atol=1e-9)
    itae = {
        k: ts * np.sum(tt * np.abs(t[c].to_numpy()))
        for k, c in [
            ("itae_x", "ex"),
            ("itae_ym", "eym"),
            ("itae_ys", "eys"),
            ("itae_sync", "esync"),
        ]
    }
    for k, v in itae.items():
        assert r.metrics[k] == pytest.approx(v, rel=1e-12)
    assert r.metrics["itae"] == pytest.approx(np.mean(list(itae.values())), rel=1e-12)
    e = np.hypot(t["ex"].to_numpy(), 0.5 * (t["eym"].to_numpy() + t["eys"].to_numpy()))
    assert r.metrics["ate"] == pytest.approx(e.mean(), rel=1e-10)
    assert r.metrics["tesd"] == pytest.approx(e.std(ddof=0), rel=1e-8)
    assert r.metrics["max_error"] == pytest.approx(e.max(), rel=1e-12)
    assert r.metrics["max_sync"] == pytest.approx(np.abs(t["esync"]).max(), rel=1e-12)
    # Contour error: distance to the curve, never above the tracking error.
    c = contours.contour(name)
    q = np.column_stack([t["x"], 0.5 * (t["ym"] + t["ys"])])
    d, _ = c.project(q[::50])
    dense = c.evaluate(np.linspace(0, 1, 100_001))
    brute = np.sqrt(((q[::50, None, :] - dense[None, :, :]) ** 2).sum(-1)).min(1)
    assert (d <= brute + 1e-6).all() and (d >= brute - 5.0).all()
    assert r.metrics["contour_error_max"] <= r.metrics["max_error"] + 1e-9
    # Its mean and population SD over every sample, from numpy.
    d_all, _ = c.project(q)
    assert r.metrics["contour_error_mean"] == pytest.approx(d_all.mean(), rel=1e-9)
    assert r.metrics["contour_error_std"] == pytest.approx(d_all.std(ddof=0), rel=1e-8)
    # The reference starts at the curve's start point and ends at its end.
    np.testing.assert_allclose([t["rx"][0], t["ry"][0]], c.evaluate(0.0), atol=1e-9)


def test_plant_starts_at_rest_on_the_start_point():
    r = g.simulate(GWO, "heart", SHORT).trace
    assert r["x"][0] == r["rx"][0] and r["ym"][0] == r["ry"][0] and r["ys"][0] == r["ry"][0]
    assert r["ux"][0] == 0.0 and r["uym"][0] == 0.0


def test_repeatable_and_thread_count_independent():
    a = g.simulate(GWO, "bow", SHORT)
    b = g.simulate(GWO, "bow", SHORT)
    assert a.metrics == b.metrics
    assert a.trace.equals(b.trace)
    rng = np.random.default_rng(0)
    pop = rng.uniform(0.1, 1.9, size=(8, 18))
    f1 = g.evaluate(pop, config=SHORT, threads=1)
    f2 = g.evaluate(pop, config=SHORT, threads=2)
    np.testing.assert_array_equal(f1, f2)
    f0 = g.evaluate(pop, config=SHORT)
    np.testing.assert_array_equal(f0, f1)
    # Row i of the batch equals the single evaluation of row i.
    for i in (0, 5):
        assert f1[i] == g.fitness(pop[i], config=SHORT)


def test_instruction_sets_agree_bitwise():
    """GANTRY_RS_ISA=baseline forces the baseline copy of the fast loops; its
    fitness values equal the default process's to the last bit."""
    import os
    import subprocess
    import sys

    code = (
        "import numpy as np, gantry_rs as g\n"
        "pop = np.random.default_rng(3).uniform(0.1, 1.9, size=(6, 18))\n"
        "f = g.evaluate(pop, config=g.SimConfig(duration=1.0))\n"
        "print(g._core.simd_isa(), *[x.hex() for x in f])\n"
    )

    def run(env_isa):
        env = dict(os.environ)
        env.pop("GANTRY_RS_ISA", None)
        if env_isa:
            env["GANTRY_RS_ISA"] = env_isa
        out = subprocess.run(
            [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
        )
        return out.stdout.split()

    base = run("baseline")
    default = run(None)
    assert base[0] == "baseline"
    assert default[0] in ("avx2", "baseline")
    assert base[1:] == default[1:]
    assert len(base) == 7


def test_evaluate_table_and_fitness():
    df = g.evaluate(GWO, config=SHORT)
    assert isinstance(df, pl.DataFrame)
    assert df["contour"].to_list() == [*g.CONTOUR_NAMES, "average"]
    assert set(g.results.METRIC_KEYS) <= set(df.columns)
    avg = df.filter(pl.col("contour") == "average")["itae"][0]
    per = df.filter(pl.col("contour") != "average")["itae"].to_numpy()
    assert avg == pytest.approx(per.mean(), rel=1e-14)
    assert g.fitness(GWO, config=SHORT) == pytest.approx(avg, rel=1e-14)
    sub = g.evaluate(GWO, ["star", contours.circle()], config=SHORT)
    assert sub["contour"].to_list() == ["star", "circle", "average"]


def test_divergence_gives_finite_penalty():
    cfg = SimConfig(duration=3.0, abort_error=500.0)
    r = g.simulate(GWO, "circle", cfg)
    m = r.metrics
    assert m["diverged"] is True
    n = round(3.0 / 1e-3) + 1
    k = round(m["diverged_at"] / 1e-3)
    assert r.trace.height == k
    assert m["itae"] == pytest.approx(1e9 * (2 - k / n), rel=1e-15)
    assert math.isfinite(m["itae"])
    # Rows before the stop are all within the abort bound.
    for c in ("ex", "eym", "eys", "esync"):
        assert r.trace[c].abs().max() <= 500.0
    f = g.evaluate(GWO.to_vector()[None, :], ["circle"], cfg)
    assert f[0] == m["itae"]


def test_unstable_plant_never_nan():
    cfg = SimConfig(duration=2.0, plant={"x": ([1e7], [1.0, -500.0, 0.0])})
    r = g.simulate(GWO, "star", cfg)
    assert r.metrics["diverged"] and math.isfinite(r.metrics["itae"])
    assert r.trace.select(pl.all().is_finite().all()).row(0) == (True,) * 13


def test_sync_architectures_differ_and_cross_coupling_damps_sync():
    base = g.simulate(GWO, "circle", SimConfig(duration=4.0)).metrics
    ms = g.simulate(GWO, "circle", SimConfig(duration=4.0, sync="master-slave")).metrics
    cc = g.simulate(GWO, "circle", SimConfig(duration=4.0, sync="cross-coupled")).metrics
    assert ms["itae_sync"] != base["itae_sync"]
    # specification §7: with the paper's inverted differential mode, a negative kc damps
    # the sync error.
    assert cc["max_sync"] < base["max_sync"]
    # kc as 19th parameter overrides the config's kc.
    v = np.r_[GWO.to_vector(), -5.0]
    a = g.simulate(v, "circle", SimConfig(duration=4.0, sync="cross-coupled", kc=1.0)).metrics
    assert a == cc


@pytest.mark.parametrize("law", ["min-jerk-arc", "uniform-u", "constant-feed"])
def test_time_laws(law):
    from gantry_rs import _core

    cfg = SimConfig(time_law=law, feed=15_000.0, ramp=0.5)
    c = contours.circle()
    t, u, rx, ry, length = _core.reference(c._curve, cfg._sim)
    assert length == pytest.approx(2 * math.pi * 25_000, rel=1e-12)
    assert u[0] == 0.0 and u[-1] == 1.0
    # Points lie on the curve.
    np.testing.assert_allclose(np.hypot(rx + 25_000, ry), 25_000, rtol=1e-12)
    # Arc length along the reference, by the closed form of the circle.
    ang = np.unwrap(np.arctan2(ry, rx + 25_000))
    s = np.abs(ang - ang[0]) * 25_000
    tau = t / cfg.duration
    if law == "min-jerk-arc":
        expect = length * tau**3 * (10 - 15 * tau + 6 * tau**2)
        np.testing.assert_allclose(s, expect, rtol=0, atol=1e-6 * length)
    elif law == "constant-feed":
        dur = length / 15_000 + 0.5
        assert t[-1] == pytest.approx(dur, abs=1e-3)
        mid = (t > 1.0) & (t < dur - 1.0)
        v = np.diff(s)[mid[1:]] / cfg.ts
        np.testing.assert_allclose(v, 15_000, rtol=1e-6)
    else:
        np.testing.assert_allclose(u, np.clip(t / cfg.duration, 0, 1), atol=1e-15)


def test_constant_feed_too_fast_is_an_error():
    with pytest.raises(g.ConfigError, match="feed"):
        g.simulate(GWO, "star", SimConfig(time_law="constant-feed", feed=1e6, ramp=1.0))


def test_bad_params_and_contours():
    with pytest.raises(ParamsError, match="18"):
        g.simulate(np.ones(5), "star")
    with pytest.raises(g.ContourError, match="unknown contour"):
        g.simulate(GWO, "triangle")
    with pytest.raises(g.ContourError):
        g.simulate(GWO, 42)
    bad = np.ones((3, 18))
    bad[1, 4] = 2.5
    with pytest.raises(ParamsError, match="row 1.*x.mu"):
        g.evaluate(bad, config=SHORT)
    with pytest.raises(ParamsError, match="shape"):
        g.evaluate(np.ones((3, 17)), config=SHORT)
    nan = np.ones(18)
    nan[3] = np.nan
    with pytest.raises(ParamsError, match="x.beta"):
        g.simulate(nan, "star")
    with pytest.raises(g.ConfigError, match="threads"):
        g.evaluate(np.ones((2, 18)), config=SHORT, threads=0)


def test_published_variant_runs():
    r = g.simulate(GWO, "bow", SimConfig(duration=2.0, contour_variant="published"))
    assert r.contour.points[5].tolist() == [15_000.0, 150_000.0]


def test_runaway_horizons_are_refused():
    with pytest.raises(g.ConfigError, match="duration"):
        SimConfig(duration=1e5)
    with pytest.raises(g.ConfigError, match="feed"):
        g.simulate(GWO, "star", SimConfig(time_law="constant-feed", feed=1e-3, ramp=0.0))


def test_result_reads_like_a_python_control_response():
    res = g.simulate(Params.paper("GWO"), "heart", SimConfig(duration=0.2))
    t, y = res
    np.testing.assert_array_equal(t, res.trace["t"].to_numpy())
    assert y.shape == (3, res.trace.height)
    np.testing.assert_array_equal(y[1], res.trace["ym"].to_numpy())
    np.testing.assert_array_equal(res.inputs[2], res.trace["uys"].to_numpy())
    np.testing.assert_array_equal(res.references[0], res.trace["rx"].to_numpy())
    assert res.to_polars().equals(res.trace)


def test_transfer_function_to_python_control_and_back():
    control = pytest.importorskip("control")
    tf = SimConfig().plant.mm
    sys = tf.to_control()
    assert isinstance(sys, control.TransferFunction)
    back = g.config.TransferFunction.from_any(sys)
    np.testing.assert_allclose(back.num, tf.num)
    np.testing.assert_allclose(back.den, tf.den)
