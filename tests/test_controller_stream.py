"""gantry_rs.Controller: the simulator's controllers one sample at a time.
Replaying a simulated run's references and measured positions gives its
voltages bit for bit, for every law and every option the controllers
depend on."""

from __future__ import annotations

import math
import re

import gantry_rs as g
import numpy as np
import polars as pl
import pytest

OUT = ("ux", "uym", "uys")


#: Every controller law the config accepts (read from its own refusal, so a
#: new law is tested here without this list being edited).
def _laws():
    try:
        g.SimConfig(controller="?")
    except g.ConfigError as e:
        return re.findall(r"`([^`]+)`", str(e).split("expected", 1)[1])
    raise AssertionError("controller='?' was accepted")


LAWS = _laws()


def _bits(a):
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


CASES = {
    "paper-preset": (g.SimConfig.preset("paper"), "star"),
    "master-slave": (g.SimConfig(sync="master-slave", duration=3.0), "heart"),
    "cross-coupled": (g.SimConfig(sync="cross-coupled", kc=0.7, duration=3.0), "bow"),
    "exact-integrator": (g.SimConfig(integral_mode="exact-integrator", duration=3.0), "circle"),
    "cascade-product-sum": (
        g.SimConfig(
            oustaloup={"realisation": "cascade"},
            fuzzy={"t_norm": "product", "aggregation": "sum"},
            duration=3.0,
        ),
        "star",
    ),
    "back-calculation": (
        g.SimConfig(anti_windup={"method": "back-calculation"}, duration=3.0),
        "heart",
    ),
    # Noise and encoders: the controllers see the measured positions, which
    # the trace records.
    "realism": (
        g.SimConfig(
            realism={"encoder_resolution": 1.0, "noise_std": 2.0, "delay": 1}, duration=3.0
        ),
        "circle",
    ),
}


@pytest.mark.parametrize("law", LAWS)
@pytest.mark.parametrize("case", list(CASES))
def test_replaying_a_run_gives_its_voltages_bit_for_bit(law, case):
    cfg, contour = CASES[case]
    cfg = cfg.replace(controller=law)
    if law == "fofpid":
        p = g.Params.paper("GWO")
    else:
        # A vector inside the law's own box.
        lo, hi = (np.array(b) for b in cfg._sim.parameter_bounds())
        p = lo + 0.4 * (hi - lo)
    res = g.simulate(p, contour, cfg)
    want = res.trace.select(OUT).to_numpy()
    c = g.Controller(p, cfg)
    u = c.run(res.trace)
    assert u.shape == want.shape
    assert np.array_equal(_bits(u), _bits(want)), case
    assert c.samples == len(want) and c.tripped is None
    # Sample by sample, after a reset, the same bits again.
    c.reset()
    rows = res.trace.select("rx", "ry", "x", "ym", "ys").rows()
    stepped = np.array([c.step(*row) for row in rows])
    assert np.array_equal(_bits(stepped), _bits(want)), case


def test_tuned_scales_and_kc_are_the_vectors_own():
    cfg = g.SimConfig(duration=2.0, tune_scales=True, tune_kc=True, sync="cross-coupled")
    lo, hi = (np.array(b) for b in cfg._sim.parameter_bounds())
    v = lo + 0.37 * (hi - lo)
    res = g.simulate(v, "heart", cfg)
    u = g.Controller(v, cfg).run(*(res.trace[c].to_numpy() for c in ("rx", "ry", "x", "ym", "ys")))
    assert np.array_equal(_bits(u), _bits(res.trace.select(OUT).to_numpy()))


def test_a_tuning_run_brings_its_own_config(tmp_path):
    r = g.tune(
        "gwo",
        ["star"],
        g.SimConfig(duration=0.5, sync="master-slave"),
        iterations=1,
        population=5,
        checkpoint=tmp_path / "run",
        progress=False,
    )
    run = g.load_run(tmp_path / "run")
    c = g.Controller(run)
    assert c.config.sync == "master-slave"
    res = g.simulate(r.best, "star", run.config)
    assert np.array_equal(_bits(c.run(res.trace)), _bits(res.trace.select(OUT).to_numpy()))
    with pytest.raises(TypeError, match="config"):
        g.Controller(run, g.SimConfig())


def test_the_divergence_rule_is_said_at_its_first_sample():
    cfg = g.SimConfig()
    c = g.Controller(g.Params.paper("IWO"), cfg)
    c.step(0.0, 0.0, 0.0, 0.0, 0.0)
    assert c.tripped is None
    c.step(2 * cfg.abort_error, 0.0, 0.0, 0.0, 0.0)
    c.step(0.0, 0.0, float("nan"), 0.0, 0.0)
    assert c.tripped == 1 and c.samples == 3
    assert "tripped at sample 1" in repr(c) and len(repr(c)) < 300
    c.reset()
    assert c.tripped is None and c.samples == 0


def test_bad_input_is_named():
    c = g.Controller(g.Params.paper("GWO"))
    with pytest.raises(TypeError, match="ym: must be a real number, got str"):
        c.step(0.0, 0.0, 0.0, "1", 0.0)
    with pytest.raises(g.ParamsError, match="x: too large"):
        c.step(0.0, 0.0, 10**400, 0.0, 0.0)
    with pytest.raises(g.ParamsError, match="ys: 2 samples, rx has 3"):
        c.run(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(2))
    with pytest.raises(g.ParamsError, match="no column 'ry'"):
        c.run({"rx": [0.0]})
    with pytest.raises(TypeError, match="takes rx, ry, x, ym, ys"):
        c.run(np.zeros(3), np.zeros(3))
    with pytest.raises(g.ParamsError):
        g.Controller([1.0] * 17)
    # numpy would have read text and None as numbers (None as NaN).
    for bad in (["1"] * 3, [0.0, None, 0.0], [True, False, True], [1j, 0, 0]):
        with pytest.raises(g.ParamsError, match="x: must be an array of real numbers"):
            c.run(np.zeros(3), np.zeros(3), bad, np.zeros(3), np.zeros(3))
    with pytest.raises(g.ParamsError, match="no column 'ys'"):
        c.run(pl.DataFrame({k: [0.0] for k in ("rx", "ry", "x", "ym")}))
    with pytest.raises(TypeError, match="one table"):
        c.run("trace.csv")
    with pytest.raises(TypeError, match="params: a Params or a vector"):
        g.Controller("gwo")
    with pytest.raises(TypeError, match="rx: must be a real number, got NoneType"):
        c.step(None, 0.0, 0.0, 0.0, 0.0)
    from fractions import Fraction

    c.step(Fraction(1, 2), 0, 0, 0, 0)  # a real number, as 0.5
    with pytest.raises(g.ParamsError, match="an integer of 401 digits"):
        c.step(10**400, 0.0, 0.0, 0.0, 0.0)
    # Strided arrays are read as they are.
    d = np.zeros((4, 5))
    assert c.run(*(d[:, i] for i in range(5))).shape == (4, 3)


def test_a_copy_has_its_own_state():
    import copy

    c = g.Controller(g.Params.paper("GWO"))
    c.step(1.0, 2.0, 0.0, 0.0, 0.0)
    d, e = copy.copy(c), copy.deepcopy(c)
    assert d.samples == e.samples == 1
    u = d.step(3.0, 1.0, 0.5, 0.2, 0.1)
    assert e.step(3.0, 1.0, 0.5, 0.2, 0.1) == u == c.step(3.0, 1.0, 0.5, 0.2, 0.1)
    d.step(0.0, 0.0, 0.0, 0.0, 0.0)
    assert (c.samples, d.samples, e.samples) == (2, 3, 2)


def test_a_nan_is_passed_on_and_kept_until_reset():
    """As in the simulator and the exported C: the rule sees it."""
    c = g.Controller(g.Params.paper("GWO"))
    u = c.step(float("nan"), 0.0, 0.0, 0.0, 0.0)
    assert math.isnan(u[0]) and c.tripped == 0
    assert math.isnan(c.step(0.0, 0.0, 0.0, 0.0, 0.0)[0])
    c.reset()
    assert c.step(0.0, 0.0, 0.0, 0.0, 0.0) == (0.0, 0.0, 0.0)
