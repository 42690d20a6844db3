"""Scales as tuned parameters (``tune_scales``): the nine log10 scales follow
the gains (and kc); a vector carrying them runs exactly as its gains under a
config holding those scales."""

import gantry_rs as g
import numpy as np
import pytest
from gantry_rs import ConfigError, ParamsError, SimConfig

SHORT = dict(duration=0.5, sync="cross-coupled")
SCALE_NAMES = tuple(
    f"{a}.log10_{s}" for a in ("x", "ym", "ys") for s in ("e_scale", "de_scale", "u_scale")
)


def test_layout_names_and_box():
    c = SimConfig(tune_scales=True, tune_kc=True, scale_bounds={"de_scale": (2.0, 7.0)}, **SHORT)
    assert c.dim == 28
    assert c.parameter_names[18] == "kc"
    assert c.parameter_names[19:] == SCALE_NAMES
    lo, hi = c._sim.parameter_bounds()
    assert (lo[19], hi[19]) == (0.0, 5.0)  # e_scale, the default box
    assert (lo[20], hi[20]) == (2.0, 7.0)  # de_scale, as given
    assert (lo[21], hi[21]) == (-1.0, 3.0)
    # The TOML schema carries both fields and round-trips them.
    back = SimConfig.from_toml(c.to_toml())
    assert back.tune_scales and back.scale_bounds.de_scale == (2.0, 7.0)


def test_a_vector_with_scales_runs_as_a_config_holding_them():
    """Integer decades are exact powers of ten, so the reference here is a
    plain config with the scales written out, independent of the core's
    conversion."""
    gains = g.Params.paper("GWO").to_vector()
    logs = [2.0, 4.0, 1.0, 3.0, 5.0, 1.0, 3.0, 6.0, 2.0]
    tuned = SimConfig(tune_scales=True, **SHORT)
    plain = SimConfig(
        axes={
            "x": {"e_scale": 100.0, "de_scale": 1e4, "u_scale": 10.0},
            "ym": {"e_scale": 1000.0, "de_scale": 1e5, "u_scale": 10.0},
            "ys": {"e_scale": 1000.0, "de_scale": 1e6, "u_scale": 100.0},
        },
        **SHORT,
    )
    v = np.concatenate([gains, logs])
    a = g.simulate(v, "circle", tuned)
    b = g.simulate(gains, "circle", plain)
    assert a.trace.equals(b.trace)
    assert a.metrics == b.metrics
    # The fast batch path agrees with the reference loop, bit for bit.
    pop = np.stack([v, v + np.r_[np.zeros(18), 0.5 * np.ones(9)]])
    fast = g.evaluate(pop, ["circle", "star"], tuned)
    assert fast[0] == g.evaluate(gains, ["circle", "star"], plain)["itae"][-1]
    # Other scales give another result (the entries are not ignored).
    assert fast[1] != fast[0]
    # The tuned vector carries its scales under any config.
    assert g.simulate(v, "circle", SHORT).metrics == b.metrics
    p, c = g.optim.split_vector(v, SHORT)
    assert g.simulate(p, "circle", c).metrics == b.metrics
    # Without the scales, the config's own axes apply.
    assert g.simulate(gains, "circle", tuned).metrics == g.simulate(gains, "circle", SHORT).metrics


def test_tune_returns_the_config_its_best_runs_under():
    cfg = SimConfig(tune_scales=True, **SHORT)
    r = g.tune("gwo", ["circle", "star"], cfg, population=8, max_evaluations=48, seed=3)
    assert r.x.shape == (27,)
    assert r.log_scales is not None and len(r.log_scales) == 9
    lo, hi = cfg._sim.parameter_bounds()
    assert np.all(r.x >= lo) and np.all(r.x <= hi)
    assert not r.config.tune_scales
    assert r.config.axes.x.e_scale == pytest.approx(10 ** r.log_scales[0], rel=1e-14)
    assert r.scales["ys"]["u_scale"] == r.config.axes.ys.u_scale
    # The reported metrics are the best's under the tuned scales: the same
    # bits as the fitness the optimiser saw, and as the tuned vector itself.
    assert r.metrics["itae"][-1] == r.fitness
    assert g.fitness(r.x, ["circle", "star"], cfg) == r.fitness
    assert g.fitness(r.best, ["circle", "star"], r.config) == r.fitness
    assert "best.x.log10_e_scale" in r.history.columns
    p, c = g.optim.split_vector(r.x, cfg)
    assert p == r.best and c == r.config
    # Deterministic for any thread count.
    r1 = g.tune("gwo", ["circle", "star"], cfg, population=8, max_evaluations=48, seed=3, threads=1)
    assert np.array_equal(r1.x, r.x)


def test_without_tune_scales_nothing_changes():
    cfg = SimConfig(**SHORT)
    r = g.tune("pso", "circle", cfg, population=6, max_evaluations=18, seed=0)
    assert r.log_scales is None and r.scales is None and r.config == cfg
    assert r.x.shape == (18,)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(scale_bounds={"e_scale": (3.0, 1.0)}), "scale_bounds.e_scale"),
        (dict(scale_bounds={"u_scale": (-20.0, 1.0)}), "scale_bounds.u_scale"),
        (dict(scale_bounds={"de_scale": 5.0}), "scale_bounds.de_scale"),
        (dict(tune_scales="yes"), "tune_scales"),
    ],
)
def test_bad_scale_settings_name_the_field(kwargs, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        SimConfig(**kwargs)


def test_bad_scale_entries_name_the_entry():
    cfg = SimConfig(tune_scales=True, **SHORT)
    v = np.concatenate([g.Params.paper("IWO").to_vector(), np.full(9, 2.0)])
    v[22] = np.nan
    with pytest.raises(ParamsError, match=r"ym\.log10_de_scale"):
        g.simulate(v, "circle", cfg)
    with pytest.raises(ParamsError, match=r"18 values \(19 with kc; 27 or 28 with the nine log10"):
        g.simulate(v[:24], "circle", cfg)
    with pytest.raises(ParamsError, match=r"18 values \(19 with kc; 27 or 28"):
        g.simulate(np.full(20, 1.0), "circle", SimConfig(**SHORT))
    with pytest.raises(ParamsError, match="27 values"):
        g.optim.split_vector(v[:19], cfg)


def test_a_run_directory_keeps_the_tuned_scales(tmp_path):
    cfg = SimConfig(tune_scales=True, **SHORT)
    out = tmp_path / "run"
    r = g.tune(
        "de", ["circle", "star"], cfg, population=8, max_evaluations=40, seed=2, checkpoint=out
    )
    plain = g.tune("de", ["circle", "star"], cfg, population=8, max_evaluations=40, seed=2)
    assert np.array_equal(r.x, plain.x) and r.config == plain.config
    run = g.load_run(out)
    assert run.best == r.best and run.best_config == r.config
    assert g.fitness(run.best, ["circle", "star"], run.best_config) == run.fitness == r.fitness
    header = (out / "history.csv").read_text().splitlines()[0].split(",")
    assert header[-9:] == [f"best.{n}" for n in SCALE_NAMES]
    # The traces written are the best's under its own scales.
    again = g.simulate(r.best, "circle", r.config).trace
    assert np.array_equal(run.traces["circle"]["ex"].to_numpy(), again["ex"].to_numpy())
