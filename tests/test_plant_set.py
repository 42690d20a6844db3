"""Plant sets in the core: the fitness over several plants (mean, worst,
CVaR) in one lane batch, equal to each plant's own fitness combined, and
tuning on a set (tune_kc, tune_scales, checkpoints, the binary)."""

import json
import math
import subprocess

import gantry_rs as g
import numpy as np
import pytest

SHORT = g.SimConfig(duration=0.5)
CONTOURS = ["star", "circle"]


def _population(cfg, rows=11, seed=4):
    lo, hi = (np.array(b) for b in cfg._sim.parameter_bounds())
    return lo + (hi - lo) * np.random.default_rng(seed).uniform(size=(rows, cfg.dim))


def _members(cfg):
    """The set's members as configs of one plant each, built independently
    of the set: the nominal plant, the given plants, the seeded draws."""
    ps = cfg.plant_set
    plants = ([cfg.plant] if ps.nominal else []) + list(ps.plants)
    if ps.perturbed:
        plants += g.plants.perturbed_plants(
            cfg, ps.perturbed, ps.gain_spread, ps.pole_spread, ps.seed
        )
    alone = g.PlantSet()
    return [cfg.replace(plant=p, plant_set=alone) for p in plants]


def _combine(how, level, f):
    """The aggregate of per-plant fitnesses, written from its definition."""
    if how == "mean":
        total = 0.0
        for v in f:
            total += v
        return total / len(f)
    if how == "worst":
        return max(f)
    m = min(max(len(f) - math.floor(level * len(f)), 1), len(f))
    if m == len(f):
        return _combine("mean", 0.0, f)
    total = 0.0
    for v in sorted(f, reverse=True)[:m]:
        total += v
    return total / m


@pytest.mark.parametrize(
    "plant_set",
    [
        {"perturbed": 4, "seed": 2},
        {"perturbed": 3, "aggregate": "worst", "gain_spread": 0.3, "pole_spread": 0.1},
        {"perturbed": 5, "aggregate": "cvar", "cvar_level": 0.6, "nominal": False},
    ],
)
@pytest.mark.parametrize("law", ["fofpid", "pid"])
def test_the_lane_batch_is_each_plants_own_fitness_combined(plant_set, law):
    cfg = SHORT.replace(controller=law, plant_set=plant_set, sync="cross-coupled")
    pop = _population(cfg)
    got = g.evaluate(pop, CONTOURS, cfg)
    per = np.stack([g.evaluate(pop, CONTOURS, c) for c in _members(cfg)])
    ps = cfg.plant_set
    want = [_combine(ps.aggregate, ps.cvar_level, list(per[:, i])) for i in range(len(pop))]
    assert got.tolist() == want
    # One row alone (its own path) and the reference loop agree.
    assert g.fitness(pop[3], CONTOURS, cfg) == want[3]
    # The members differ: a set of copies would test nothing.
    assert len({float(v) for v in per[:, 0]}) == per.shape[0]


def test_cvar_runs_from_the_mean_at_level_0_to_the_worst_at_its_limit():
    base = SHORT.replace(plant_set={"perturbed": 6, "seed": 9})
    pop = _population(base)
    mean = g.evaluate(pop, CONTOURS, base)
    worst = g.evaluate(
        pop, CONTOURS, base.replace(plant_set={"perturbed": 6, "seed": 9, "aggregate": "worst"})
    )
    cvar0 = g.evaluate(
        pop, CONTOURS, base.replace(plant_set={"perturbed": 6, "seed": 9, "aggregate": "cvar"})
    )
    # Seven members: above level 6/7 only the largest is kept.
    top = g.evaluate(
        pop,
        CONTOURS,
        base.replace(plant_set={"perturbed": 6, "seed": 9, "aggregate": "cvar", "cvar_level": 0.9}),
    )
    assert cvar0.tobytes() == mean.tobytes()
    assert top.tobytes() == worst.tobytes()
    assert np.all(worst >= mean) and np.any(worst > mean)


@pytest.mark.parametrize(
    "extra",
    [{}, {"tune_kc": True, "sync": "cross-coupled"}, {"tune_scales": True}],
    ids=["gains", "kc", "scales"],
)
def test_a_set_of_one_plant_tunes_as_the_nominal_plant_bit_for_bit(extra):
    cfg = SHORT.replace(**extra)
    kw = dict(iterations=4, population=8, seed=3, progress=False)
    nominal = g.tune("gwo", CONTOURS, cfg, **kw)
    one = g.tune("gwo", CONTOURS, cfg, plants=[cfg.plant], **kw)
    also = g.tune("gwo", CONTOURS, cfg.replace(plant_set={"plants": [cfg.plant]}), **kw)
    for r in (one, also):
        assert r.x.tobytes() == nominal.x.tobytes() and r.fitness == nominal.fitness
        assert r.history["best"].to_list() == nominal.history["best"].to_list()
        assert r.evaluations == nominal.evaluations


def test_tuning_on_a_set_minimises_its_aggregate_and_tune_robust_is_that_path():
    plants = g.plants.perturbed_plants(SHORT, 3, 0.2, 0.2, seed=5)
    kw = dict(iterations=3, population=6, seed=1, progress=False)
    r = g.optim.tune_robust("pso", plants, "worst", CONTOURS, SHORT, **kw)
    chosen = g.PlantSet(plants=plants, nominal=False, aggregate="worst")
    t = g.tune("pso", CONTOURS, SHORT, plants=chosen, **kw)
    assert r.fitness == t.fitness and r.result.x.tobytes() == t.x.tobytes()
    each = [g.fitness(t.x, CONTOURS, c) for c in _members(r.config)]
    assert r.per_plant.tolist() == each and r.fitness == max(each)
    best = r.history["best"].to_numpy()
    assert best[-1] == r.fitness and np.all(np.diff(best) <= 0)
    # The metrics stay on the config's own plant.
    assert t.metrics.equals(g.evaluate(t.best, CONTOURS, SHORT))


def test_a_plant_set_is_part_of_the_config_and_its_errors_name_the_field():
    cfg = SHORT.replace(plant_set={"perturbed": 2, "aggregate": "cvar", "cvar_level": 0.25})
    assert g.SimConfig.from_toml(cfg.to_toml()) == cfg
    assert "[plant_set]" in cfg.to_toml()
    given = SHORT.replace(plant_set={"plants": [g.Plant(), {"x": ([2e7], [1, 80, 150, 0])}]})
    assert g.SimConfig.from_toml(given.to_toml()) == given
    assert given.plant_set.plants[1].x.num == (2e7,)
    for bad, err, match in [
        ({"cvar_level": 1.0}, g.ConfigError, "plant_set.cvar_level"),
        ({"aggregate": "median"}, g.ConfigError, "aggregate"),
        ({"perturbed": -1}, g.ConfigError, "plant_set.perturbed"),
        ({"perturbed": 2, "gain_spread": 1.5}, g.ConfigError, "plant_set.gain_spread"),
        ({"plants": [{"xx": ([1], [1, 0])}]}, g.PlantError, r"plant_set.plants\[0\].xx"),
        ({"plants": [{"x": ([1], [0, 0])}]}, g.PlantError, "plant_set"),
        ({"plants": g.Plant()}, g.PlantError, "plant_set.plants"),
        ({"seeds": 3}, g.ConfigError, "plant_set.seeds"),
    ]:
        with pytest.raises(err, match=match):
            SHORT.replace(plant_set=bad)
    with pytest.raises(g.ConfigError, match="plants: need a PlantSet"):
        g.tune("gwo", config=SHORT, plants=[], iterations=1, population=4)


def test_the_binary_tunes_on_the_run_files_plant_set(binary, tmp_path):
    cfg = SHORT.replace(plant_set={"perturbed": 3, "aggregate": "worst"}, tune_kc=True)
    text = cfg.to_toml() + (
        '\n[optimizer]\nalgorithm = "gwo"\nseed = 2\niterations = 4\n'
        'contours = ["star", "circle"]\ncheckpoint_every = 1\n\n[optimizer.settings]\n'
        "population = 6\n"
    )
    run_file = tmp_path / "run.toml"
    run_file.write_text(text)
    out = tmp_path / "run"
    p = subprocess.run(
        [str(binary), "--quiet", "tune", "--config", str(run_file), "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert p.returncode == 0, p.stderr
    best = json.loads((out / "best.json").read_text())
    run = g.load_run(out)
    assert run.config.plant_set == cfg.plant_set
    v = [best["params"][n] for n in cfg.parameter_names]
    assert g.fitness(v, CONTOURS, cfg) == best["fitness"]
    # The same run in Python gives the same bits.
    r = g.tune("gwo", CONTOURS, cfg, iterations=4, population=6, seed=2, progress=False)
    assert r.fitness == best["fitness"] and r.x.tolist() == v


def test_an_interrupted_plant_set_run_resumes_to_the_uninterrupted_one(tmp_path, binary):
    import os
    import signal

    cfg = SHORT.replace(plant_set={"perturbed": 2, "aggregate": "cvar", "cvar_level": 0.5})
    kw = dict(contours=CONTOURS, config=cfg, iterations=6, population=6, seed=4, progress=False)
    whole = g.tune("pso", **kw)

    def ctrl_c_at_2(p):
        if p.iteration == 2:
            os.kill(os.getpid(), signal.SIGINT)

    part = tmp_path / "part"
    with pytest.raises(KeyboardInterrupt):
        g.tune("pso", checkpoint=part, checkpoint_every=0, callback=ctrl_c_at_2, **kw)
    assert not (part / "best.json").exists()
    p = subprocess.run(
        [str(binary), "--quiet", "resume", str(part)], capture_output=True, text=True
    )
    assert p.returncode == 0, p.stderr
    run = g.load_run(part)
    assert run.fitness == whole.fitness and run.config.plant_set == cfg.plant_set
    assert run.history["best"].to_list() == whole.history["best"].to_list()


def test_a_printed_config_takes_appended_member_tables(binary, tmp_path):
    """The written config leaves an empty plants list out, so that
    [[plant_set.plants]] tables can be appended to it (as the default run
    file's comment says)."""
    text = subprocess.run(
        [str(binary), "config", "--print-default"], capture_output=True, text=True, check=True
    ).stdout
    member = (
        "\n[[plant_set.plants]]\n[plant_set.plants.x]\nnum = [1.5e7]\n"
        "den = [1.0, 80.0, 150.0, 0.0]\n"
    )
    for base in (text, SHORT.to_toml()):
        cfg = g.SimConfig.from_toml(base.split("[optimizer]")[0] + member)
        assert len(cfg.plant_set.plants) == 1 and cfg.plant_set.plants[0].x.num == (1.5e7,)
        assert cfg.plant_set.size == 2


def test_a_plant_set_is_checked_when_it_is_made():
    for kw, match in [
        ({"cvar_level": 1.0}, "plant_set.cvar_level"),
        ({"aggregate": "median"}, "aggregate"),
        ({"gain_spread": 1.5}, "plant_set.gain_spread"),
        ({"pole_spread": float("nan")}, "pole_spread"),
        ({"nominal": "no"}, "plant_set.nominal"),
        ({"nominal": False}, "plant_set.nominal: false leaves the set without a plant"),
        ({"perturbed": 10**9}, "plant_set.perturbed: at most 10000"),
        ({"seed": 2**64}, "plant_set.seed: at most"),
        ({"plants": [{"x": (1, 2)}]}, r"plant_set.plants\[0\].x"),
    ]:
        with pytest.raises((g.ConfigError, g.PlantError), match=match):
            g.PlantSet(**kw)
    # CVaR keeps the K - floor(level K) largest: 3 of 10 at level 0.7.
    cfg = SHORT.replace(plant_set={"perturbed": 9, "aggregate": "cvar", "cvar_level": 0.7})
    v = _population(cfg, rows=1)[0]
    f = [g.fitness(v, CONTOURS, c) for c in _members(cfg)]
    assert g.fitness(v, CONTOURS, cfg) == _combine("cvar", 0.7, f)
    top3 = sorted(f)[-3:]
    assert _combine("cvar", 0.7, f) == pytest.approx(sum(top3) / 3, rel=1e-15)
