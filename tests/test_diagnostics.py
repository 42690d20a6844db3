"""gantry_rs.diagnose: the loops linearised at the origin, against small
signals run through the real controller (gantry_rs.Controller) and the
plant discretised independently (scipy's zero-order hold)."""

from __future__ import annotations

import math

import gantry_rs as g
import numpy as np
import polars as pl
import pytest

signal = pytest.importorskip("scipy.signal")

#: The product t-norm's surface is linear near the origin, so the small
#: signal response of the real controller is the linearised one; with the
#: min t-norm (the default) it is linear along each input but kinked
#: between them (docs/diagnostics.md gives the difference measured).
SMOOTH = {"t_norm": "product", "aggregation": "sum"}

#: A vector whose every loop is stable under the paper preset (found by a
#: seeded random search over the box; any such vector would do).
STABLE = [1.28, 1.13, 1.31, 0.65, 1.5, 0.68, 0.5, 0.7, 0.39, 1.03]
STABLE += [0.24, 1.54, 1.36, 0.4, 0.35, 1.51, 0.17, 0.63]


def _zoh(tf, ts):
    a, b, c, d, _ = signal.cont2discrete(
        signal.tf2ss(np.array(tf.num, float), np.array(tf.den, float)), ts, method="zoh"
    )
    return a, b, c


def _first_harmonic(y, w, ts, start):
    k = np.arange(len(y))
    m = k >= start
    basis = np.column_stack([np.sin(w * k * ts), np.cos(w * k * ts), np.ones(len(y)), k])
    a, b, *_ = np.linalg.lstsq(basis[m], y[m], rcond=None)[0]
    return a + 1j * b  # y = a sin + b cos: the phasor against the sine


def _sweep(params, cfg, axis, w, amplitude=1e-3, periods=30):
    """The closed loop's response y/r at `w` rad/s for a sinusoid of
    `amplitude` um on the `axis` reference ("x" or "y"), the other at 0."""
    ctl = g.Controller(params, cfg)
    plants = {name: _zoh(getattr(cfg.plant, name), cfg.ts) for name in ("x", "mm", "ss")}
    state = {name: np.zeros((p[0].shape[0], 1)) for name, p in plants.items()}
    n = int(periods * 2 * math.pi / (w * cfg.ts)) + 2000
    out = {"x": np.empty(n), "ym": np.empty(n), "ys": np.empty(n)}
    for k in range(n):
        y = {name: float((plants[name][2] @ state[name])[0, 0]) for name in plants}
        r = amplitude * math.sin(w * k * cfg.ts)
        rx, ry = (r, 0.0) if axis == "x" else (0.0, r)
        u = ctl.step(rx, ry, y["x"], y["mm"], y["ss"])
        for name, uk in zip(("x", "mm", "ss"), u):
            a, b, _ = plants[name]
            state[name] = a @ state[name] + b * uk
        out["x"][k], out["ym"][k], out["ys"][k] = y["x"], y["mm"], y["ss"]
    return {k: _first_harmonic(v, w, cfg.ts, n // 2) / amplitude for k, v in out.items()}


@pytest.mark.parametrize(
    "params,loops",
    [(g.calibration.paper_case("PSO")[0], ("x",)), (STABLE, ("x", "ym", "ys"))],
    ids=["paper-PSO-x", "stable-vector"],
)
def test_the_linear_loop_is_the_small_signal_loop(params, loops):
    # The paper's cross-coupling models are zero: under the parallel
    # architecture each carriage's loop is its own, T = L / (1 + L).
    cfg = g.SimConfig.preset("paper").replace(fuzzy=SMOOTH)
    assert cfg.sync == "parallel" and cfg.plant.ms.num == (0.0,) and cfg.plant.sm.num == (0.0,)
    ws = np.array([20.0, 80.0, 150.0, 300.0, 1000.0])
    lin = g.diagnostics.loop_response(params, cfg, ws)
    for k, w in enumerate(ws):
        for name in loops:
            measured = _sweep(params, cfg, "x" if name == "x" else "y", w)[name]
            predicted = lin[name][k] / (1 + lin[name][k])
            assert abs(measured / predicted - 1) < 1e-6, (name, w, measured, predicted)


def test_the_stability_verdict_is_the_small_signal_growth():
    """The paper's GWO gains under the preset (read as it reads Table 4):
    the linear X loop is stable, Y is not, and a reference of 1e-12 um
    grows in the real controller's loop at the rate the largest
    closed-loop pole says."""
    p, cfg = g.calibration.paper_case("GWO")
    cfg = cfg.replace(fuzzy=SMOOTH)
    d = g.diagnose(p, cfg)
    rows = {r["loop"]: r for r in d.iter_rows(named=True)}
    assert rows["x"]["stable"] and not rows["ym"]["stable"]
    radius = rows["ym"]["closed_loop_radius"]
    assert radius > 10
    ctl = g.Controller(p, cfg)
    mm, ss = _zoh(cfg.plant.mm, cfg.ts), _zoh(cfg.plant.ss, cfg.ts)
    xm, xs = np.zeros((mm[0].shape[0], 1)), np.zeros((ss[0].shape[0], 1))
    amp = []
    for _ in range(7):
        ym, ys = float((mm[2] @ xm)[0, 0]), float((ss[2] @ xs)[0, 0])
        _, um, us = ctl.step(0.0, 1e-12, 0.0, ym, ys)
        xm, xs = mm[0] @ xm + mm[1] * um, ss[0] @ xs + ss[1] * us
        amp.append(max(abs(ym), abs(ys)))
    # Far below the fuzzy controller's nonlinear region and saturation.
    assert amp[-1] < 1e-3
    rate = (amp[6] / amp[2]) ** (1 / 4)
    assert abs(rate / radius - 1) < 0.05, (rate, radius)


def test_margins_of_the_paper_gains_say_why_they_chatter():
    """Under the default min t-norm the table is the same (the slopes along
    each input are the product t-norm's), and the paper's gains leave no
    margin on Y: |L| > 1 up to Nyquist, the phase crossing at 120-150 Hz,
    where the simulated loops sustain their limit cycles."""
    for name in ("PSO", "IWO", "GWO", "BBO"):
        p, cfg = g.calibration.paper_case(name)
        d = g.diagnose(p, cfg)
        assert d.columns[0] == "loop" and d["loop"].to_list() == list(g.diagnostics.LOOPS)
        ym = d.row(1, named=True)
        assert ym["crossover_hz"] is None and not ym["stable"]
        assert 100 < ym["phase_crossover_low_hz"] < 160 and ym["gain_reduction_db"] < -40
        smooth = g.diagnose(p, cfg.replace(fuzzy=SMOOTH))
        assert smooth.equals(d)


def test_bad_arguments_are_named():
    p = g.Params.paper("GWO")
    with pytest.raises(g.ConfigError, match="points: must be an integer from 2 to 1000000"):
        g.diagnose(p, points=1)
    with pytest.raises(g.ConfigError, match="points: must be an integer from 2"):
        g.diagnose(p, points=2**70)
    with pytest.raises(g.ConfigError, match="w: must be real numbers"):
        g.diagnostics.loop_response(p, w=["1", "2"])
    with pytest.raises(g.ConfigError, match="w: must be one-dimensional"):
        g.diagnostics.loop_response(p, w=[[1.0, 2.0], [3.0, 4.0]])
    with pytest.raises(TypeError, match="params: a Params"):
        g.diagnose("PSO")
    with pytest.raises(g.ConfigError, match="w: frequencies must increase"):
        g.diagnostics.loop_response(p, w=[10.0, 5.0])
    with pytest.raises(g.ConfigError, match=r"w: frequencies must be in \(0, 3141"):
        g.diagnostics.loop_response(p, w=[10.0, 1e4])
    with pytest.raises(g.ParamsError):
        g.diagnose([1.0] * 17)
    t = g.diagnose(p)
    assert t.schema["stable"] == pl.Boolean and t.height == 5


def test_a_crossing_in_a_phase_lead_band_is_far_from_minus_one():
    """A Y loop with 70 dB less gain crosses |L| = 1 three times, once where
    the derivative's lead puts L in the upper half-plane: that crossing is
    149 degrees from -1, not a margin of -149 (which hid the least one)."""
    p, c = g.calibration.paper_case("PSO")
    axes = {k: dict(v) for k, v in c.to_dict()["axes"].items()}
    for side in ("ym", "ys"):
        axes[side]["u_scale"] *= 10 ** (-70 / 20)
    cc = c.replace(axes=axes)
    row = g.diagnose(p, cc).filter(pl.col("loop") == "ym").row(0, named=True)
    assert row["stable"] and 0 <= row["phase_margin_deg"] <= 180
    w = np.logspace(-1, math.log10(math.pi / cc.ts), 20000)
    lm = g.diagnostics.loop_response(p, cc, w)["ym"]
    cross = np.nonzero(np.diff(np.sign(np.abs(lm) - 1)))[0]
    least = min(180 - abs(np.degrees(np.angle(lm[k]))) for k in cross)
    assert row["phase_margin_deg"] == pytest.approx(least, abs=0.5)
