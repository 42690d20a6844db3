"""Early abandoning from Python: the same search with it on and off, the
history says what was abandoned, user objectives are evaluated whole."""

import gantry_rs as g
import numpy as np
import polars as pl
import pytest
from gantry_rs import ConfigError, SimConfig

SHORT = SimConfig(duration=2.0, sync="cross-coupled")


def _tune(algorithm, on, **kw):
    return g.tune(
        algorithm,
        config=SHORT,
        population=12,
        max_evaluations=150,
        seed=4,
        early_abandoning=on,
        **kw,
    )


@pytest.mark.parametrize("algorithm", ["pso", "gwo", "de", "iwo"])
def test_on_and_off_give_the_same_search(algorithm):
    off = _tune(algorithm, False)
    on = _tune(algorithm, True)
    np.testing.assert_array_equal(off.x, on.x)
    assert off.fitness == on.fitness
    assert off.evaluations == on.evaluations
    cols = ["iteration", "evaluations", "best"] + [
        c for c in on.history.columns if c.startswith("best.")
    ]
    assert off.history.select(cols).equals(on.history.select(cols))
    assert off.metrics.equals(on.metrics)
    # Off, nothing is abandoned; on, something is, and some of it early.
    assert off.history["abandoned"].sum() == 0
    assert on.history["abandoned"].sum() > 0
    assert on.history["abandoned_work"].sum() < on.history["abandoned"].sum()


def test_the_history_counts_abandoned_evaluations_per_iteration():
    r = _tune("gwo", True)
    h = r.history
    assert h.columns[:7] == [
        "iteration",
        "evaluations",
        "best",
        "mean",
        "std",
        "abandoned",
        "abandoned_work",
    ]
    per_iteration = h["evaluations"].diff().fill_null(h["evaluations"][0])
    assert (h["abandoned"] <= per_iteration).all()
    assert (h["abandoned_work"] <= h["abandoned"].cast(pl.Float64)).all()
    assert (h["abandoned_work"] >= 0).all()
    # GWO's initial pack has no leaders to beat: nothing is abandoned in it.
    assert h["abandoned"][0] == 0


def test_the_same_with_one_thread_or_two():
    a = _tune("pso", True, threads=1)
    b = _tune("pso", True, threads=2)
    assert a.history.equals(b.history)


def test_a_user_objective_is_evaluated_whole():
    shift = np.linspace(-1.0, 1.0, 6)

    def f(pop):
        return ((pop - shift) ** 2).sum(axis=1)

    r = g.optimize(f, np.tile([-5.0, 5.0], (6, 1)), "gwo", max_evaluations=300, seed=1)
    assert r.history["abandoned"].sum() == 0
    assert r.history["abandoned_work"].sum() == 0.0


def test_run_directories_record_the_setting(tmp_path):
    def into(name, **kw):
        r = g.tune(
            "gwo",
            contours=["circle", "star"],
            config=SHORT,
            population=8,
            iterations=3,
            seed=2,
            checkpoint=tmp_path / name,
            **kw,
        )
        return r, g.load_run(tmp_path / name)

    off, off_run = into("off", early_abandoning=False)
    on, on_run = into("on")
    assert off_run.optimizer["early_abandoning"] is False
    assert on_run.optimizer["early_abandoning"] is True
    assert off_run.history["abandoned"].sum() == 0
    assert on_run.history["abandoned"].sum() > 0
    assert on.fitness == off.fitness


@pytest.mark.parametrize("bad", [1, "yes", None])
def test_the_setting_must_be_a_bool(bad):
    with pytest.raises(ConfigError, match="early_abandoning"):
        g.tune("pso", contours=["star"], config=SHORT, iterations=1, early_abandoning=bad)


@pytest.mark.parametrize(
    "plants",
    [
        g.PlantSet(perturbed=3, seed=2),
        g.PlantSet(perturbed=3, seed=2, aggregate="worst"),
        g.PlantSet(perturbed=4, seed=2, aggregate="cvar", cvar_level=0.5),
    ],
)
def test_on_a_plant_set_on_and_off_give_the_same_search(plants):
    off = _tune("gwo", False, plants=plants)
    on = _tune("gwo", True, plants=plants)
    np.testing.assert_array_equal(off.x, on.x)
    assert off.fitness == on.fitness
    cols = ["iteration", "evaluations", "best"]
    assert off.history.select(cols).equals(on.history.select(cols))
    assert off.history["abandoned"].sum() == 0
    assert on.history["abandoned"].sum() > 0
    assert on.history["abandoned_work"].sum() < on.history["abandoned"].sum()
