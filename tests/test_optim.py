"""tune() and optimize(): budgets, seeds, callbacks, settings validation."""

import gantry_rs as g
import numpy as np
import polars as pl
import pytest
from gantry_rs import ConfigError, ParamsError, SimConfig

FAST = SimConfig(duration=1.0)
SHIFT = np.linspace(-2.0, 3.0, 18)


def sphere(pop):
    return ((pop - SHIFT) ** 2).sum(axis=1)


BOUNDS = np.tile([-5.0, 5.0], (18, 1))


def test_optimize_numpy_objective_each_algorithm():
    # Calibrated on the Rust side (examples/optim_calibration.rs): 199 steps.
    limits = {"pso": 1e-5, "iwo": 1e-3, "gwo": 10.0, "bbo": 25.0}
    for a, lim in limits.items():
        r = g.optimize(sphere, BOUNDS, a, iterations=199, seed=3)
        assert r.fitness < lim, (a, r.fitness)
        assert r.fitness == pytest.approx(sphere(r.x[None, :])[0], rel=1e-12)
        assert r.history.columns[:5] == ["iteration", "evaluations", "best", "mean", "std"]
        assert r.history["best"].is_sorted(descending=True)
        assert r.history["iteration"].to_list() == list(range(200))


def test_one_python_call_per_iteration():
    calls = []

    def f(pop):
        calls.append(pop.shape)
        return sphere(pop)

    r = g.optimize(f, BOUNDS, "pso", iterations=5, seed=0)
    assert calls == [(30, 18)] * 6
    assert r.evaluations == 180


def test_callback_stops_early_and_keeps_history():
    seen = []

    def cb(p):
        seen.append((p.iteration, p.evaluations, p.best))
        return p.iteration < 3

    r = g.optimize(sphere, BOUNDS, "gwo", iterations=50, seed=1, callback=cb)
    assert r.stop == "callback"
    assert [s[0] for s in seen] == [0, 1, 2, 3]
    assert r.history.height == 4 and r.evaluations == 4 * 30
    assert seen[-1][2] == r.fitness


def test_same_seed_same_run_different_seed_differs():
    a = g.optimize(sphere, BOUNDS, "bbo", iterations=20, seed=5)
    b = g.optimize(sphere, BOUNDS, "bbo", iterations=20, seed=5)
    c = g.optimize(sphere, BOUNDS, "bbo", iterations=20, seed=6)
    assert a.history.equals(b.history)
    assert not a.history.equals(c.history)


def test_tune_deterministic_across_threads():
    kw = dict(contours=["circle", "star"], config=FAST, iterations=3, seed=11)
    r1 = g.tune("pso", threads=1, **kw)
    r2 = g.tune("pso", threads=2, **kw)
    assert r1.history.equals(r2.history)
    assert r1.fitness == r2.fitness
    np.testing.assert_array_equal(r1.best.to_vector(), r2.best.to_vector())


def test_tune_result_fields():
    r = g.tune("gwo", contours=["bow"], config=FAST, iterations=2, population=6, seed=2)
    assert isinstance(r.best, g.Params)
    assert r.evaluations == 18 and r.iterations == 2 and r.stop == "iterations"
    assert r.settings == {"population": 6}
    assert r.metrics["contour"].to_list() == ["bow", "average"]
    # The reported fitness is the eq. 29 value of the reported best.
    assert r.fitness == g.fitness(r.best, ["bow"], FAST)
    assert r.metrics.filter(pl.col("contour") == "average")["itae"][0] == pytest.approx(r.fitness)
    assert "best.ym.lambda" in r.history.columns


def test_max_evaluations_exact_with_iwo():
    r = g.tune("iwo", contours=["star"], config=FAST, iterations=100, max_evaluations=47, seed=0)
    assert r.evaluations == 47 and r.stop == "max_evaluations"
    assert r.history["evaluations"].max() == 47
    counted = []
    g.optimize(
        lambda p: counted.append(len(p)) or sphere(p),
        BOUNDS,
        "iwo",
        iterations=100,
        max_evaluations=333,
    )
    assert sum(counted) == 333


def test_nan_counts_as_inf_and_as_an_evaluation():
    def f(pop):
        v = sphere(pop)
        v[::2] = np.nan
        return v

    r = g.optimize(f, BOUNDS, "pso", iterations=3, seed=0)
    assert r.evaluations == 120 and np.isfinite(r.fitness)


def test_tune_kc_adds_a_19th_parameter():
    cfg = SimConfig(duration=1.0, sync="cross-coupled", tune_kc=True)
    r = g.tune("gwo", contours=["circle"], config=cfg, iterations=1, population=5, seed=0)
    assert r.best.kc is not None and -10 <= r.best.kc <= 10
    assert "best.kc" in r.history.columns


def test_common_initial_population():
    init = np.random.default_rng(0).uniform(0.1, 1.9, (30, 18))
    f0 = g.evaluate(init, ["heart"], FAST)
    for a in ("pso", "gwo", "bbo", "iwo"):
        r = g.tune(a, contours=["heart"], config=FAST, iterations=0, initial=init)
        n = 10 if a == "iwo" else 30
        assert r.history["best"][0] == f0[:n].min(), a


def test_algorithms_listing():
    algs = {a["name"]: a for a in g.algorithms()}
    assert set(algs) == {"pso", "iwo", "gwo", "bbo", "de", "cmaes"}
    assert algs["pso"]["settings"] == {
        "population": 30,
        "w": 0.72,
        "c1": 1.2,
        "c2": 1.2,
        "vmax": 0.72,
    }
    assert algs["iwo"]["settings"]["sigma_initial"] == 0.5
    assert algs["bbo"]["settings"]["elites"] == 2
    assert algs["bbo"]["settings"]["elitism"] == "paper-text"
    assert algs["iwo"]["settings"]["seed_rule"] == "fitness"
    assert algs["de"]["settings"] == {
        "population": 30,
        "strategy": "rand/1/bin",
        "f": 0.5,
        "cr": 0.9,
        "jde": False,
    }
    # CMA-ES's lambda defaults to 4 + floor(3 ln dim): not a fixed number.
    assert "population" not in algs["cmaes"]["settings"]
    assert algs["cmaes"]["settings"]["bound_handling"] == "transform"


@pytest.mark.parametrize(
    "kw,exc,match",
    [
        ({"algorithm": "aco"}, ConfigError, "valid: pso, iwo, gwo, bbo, de, cmaes"),
        ({"algorithm": "pso", "inertia": 0.5}, ConfigError, "inertia.*vmax"),
        ({"algorithm": "gwo", "population": 3}, ConfigError, "gwo.population"),
        ({"algorithm": "iwo", "sigma_initial": -0.1}, ConfigError, "iwo.sigma_initial"),
        ({"algorithm": "bbo", "m_max": 1.5}, ConfigError, "bbo.m_max"),
        ({"algorithm": "pso", "max_evaluations": 0}, ConfigError, "max_evaluations"),
        ({"algorithm": "pso", "seed": -1}, ConfigError, "seed"),
        ({"algorithm": "pso", "initial": np.ones((3, 18))}, ParamsError, "initial"),
        # A huge finite time limit is refused, not a panic converting it.
        ({"algorithm": "pso", "time_limit": 1e300}, ConfigError, "time_limit.*at most"),
        ({"algorithm": "pso", "time_limit": -1.0}, ConfigError, "time_limit"),
        ({"algorithm": "pso", "time_limit": float("nan")}, ConfigError, "time_limit"),
        ({"algorithm": "pso", "target": float("nan")}, ConfigError, "target"),
        # Sizes are checked before anything is allocated.
        ({"algorithm": "pso", "population": 10**9}, ConfigError, "pso.population.*<= 100000"),
        ({"algorithm": "pso", "population": 2**63}, ConfigError, "pso.population"),
        ({"algorithm": "iwo", "s_max": 10**10}, ConfigError, "iwo.s_max"),
    ],
)
def test_bad_tune_inputs(kw, exc, match):
    with pytest.raises(exc, match=match):
        g.tune(contours=["star"], config=FAST, iterations=1, **kw)


def test_huge_time_limit_is_refused_in_a_run_file_too(tmp_path):
    with pytest.raises(ConfigError, match="optimizer.time_limit"):
        g.tune(
            "pso",
            contours="star",
            config=FAST,
            iterations=1,
            time_limit=1e300,
            checkpoint=tmp_path / "r",
        )
    with pytest.raises(ConfigError, match="time_limit"):
        g.optimize(sphere, BOUNDS, "pso", iterations=1, time_limit=1e300)


def test_bad_optimize_inputs():
    with pytest.raises(ParamsError, match="lower < upper"):
        g.optimize(sphere, [[0.0, 1.0], [2.0, 2.0], [0, 1]], "pso")
    with pytest.raises(ValueError, match=r"shape \(30,\)"):
        g.optimize(lambda p: np.zeros(3), BOUNDS, "pso", iterations=1)
    with pytest.raises(TypeError, match="callable"):
        g.optimize(42, BOUNDS, "pso")
    with pytest.raises(RuntimeError, match="boom"):

        def bad(p):
            raise RuntimeError("boom")

        g.optimize(bad, BOUNDS, "pso", iterations=1)


def test_bounds_are_pairs_whatever_the_dimension():
    # At dimension 2 a list of pairs must not be read as (lower, upper) rows.
    r = g.optimize(
        lambda p: ((p - [0.5, 2.5]) ** 2).sum(axis=1),
        [(0, 1), (2, 3)],
        "pso",
        iterations=20,
        population=8,
        seed=0,
    )
    assert 0 <= r.x[0] <= 1 and 2 <= r.x[1] <= 3
    r = g.optimize(lambda p: (p**2).sum(axis=1), [(-1, 1)] * 2, "gwo", iterations=2, population=8)
    assert np.all(np.abs(r.x) <= 1)
    with pytest.raises(ParamsError, match="pair per dimension"):
        g.optimize(lambda p: p.sum(axis=1), np.array([[-1.0] * 5, [1.0] * 5]), "pso")


def test_initial_outside_the_box_is_refused_before_any_evaluation():
    calls = []

    def f(p):
        calls.append(1)
        return (p**2).sum(axis=1)

    with pytest.raises(ParamsError, match="row 0, entry 0 = 50 lies outside"):
        g.optimize(
            f, [(0, 1)] * 3, "pso", iterations=0, population=30, initial=np.full((30, 3), 50.0)
        )
    assert calls == []
    with pytest.raises(ParamsError, match="outside the box"):
        g.tune("pso", contours="star", config=FAST, iterations=1, initial=np.full((30, 18), 1.95))


def test_projecting_non_finite_points_is_an_error():
    with pytest.raises(g.ContourError, match="finite"):
        g.contours.star().project([[np.nan, 0.0]])


def test_plant_order_is_bounded():
    with pytest.raises(g.PlantError, match="exceeds the limit"):
        SimConfig(plant={"x": ([1.0], [1.0] + [1.0] * 300)})
