"""The whole closed loop against an independent plain-numpy implementation.

The implementation below is written from the specification
(docs/specification.md: plant by superposition under an exact ZOH, the
fractional operators as integer part plus Oustaloup's filter discretised
section by section, the 25-rule Mamdani controller, the FOFPID law, the three
synchronisation architectures, the order of one sample), not from the Rust
code: the plant comes from scipy's ``cont2discrete`` in scipy's own
state-space realisation, each filter section runs in direct form I, the
fractional part runs before the integer part, and the fuzzy controller
evaluates all 25 rules. Only the sampled reference (tested against geomdl
elsewhere) is taken from the package.
"""

from __future__ import annotations

import math

import gantry_rs as g
import numpy as np
import pytest
from scipy import signal

# ----------------------------------------------------------------- plant


class Siso:
    """x_{k+1} = Ad x_k + Bd u_k, y_k = C x_k (strictly proper, D = 0)."""

    def __init__(self, num, den, ts):
        a, b, c, d = signal.tf2ss(num, den)
        assert np.allclose(d, 0)
        ad, bd, cd, _, _ = signal.cont2discrete((a, b, c, d), ts, method="zoh")
        self.ad, self.bd, self.c = ad, bd[:, 0], cd[0]
        self.x = np.zeros(len(self.bd))

    def output(self):
        return float(self.c @ self.x)

    def advance(self, u):
        self.x = self.ad @ self.x + self.bd * u


# ------------------------------------------------------ fractional operators


class Section:
    """Tustin of (s + z) / (s + p), run as y_k = b0 x_k + b1 x_{k-1} - a1 y_{k-1}."""

    def __init__(self, z, p, ts):
        c = 2.0 / ts
        self.b0 = (c + z) / (c + p)
        self.b1 = (z - c) / (c + p)
        self.a1 = (p - c) / (c + p)
        self.x1 = 0.0
        self.y1 = 0.0

    def step(self, x):
        y = self.b0 * x + self.b1 * self.x1 - self.a1 * self.y1
        self.x1, self.y1 = x, y
        return y


class Oustaloup:
    """K prod_k (s + w'_k) / (s + w_k), k = -N..N, K = wh^f."""

    def __init__(self, f, wb, wh, n, ts):
        m = 2 * n + 1
        ks = np.arange(-n, n + 1)
        zeros = wb * (wh / wb) ** ((ks + n + (1 - f) / 2) / m)
        poles = wb * (wh / wb) ** ((ks + n + (1 + f) / 2) / m)
        self.gain = wh**f
        self.sections = [Section(z, p, ts) for z, p in zip(zeros, poles)]

    def step(self, x):
        v = self.gain * x
        for s in self.sections:
            v = s.step(v)
        return v


class Difference:
    """s as the backward difference, x_{-1} = x_0."""

    def __init__(self, ts):
        self.ts = ts
        self.prev = None

    def step(self, x):
        prev = x if self.prev is None else self.prev
        self.prev = x
        return (x - prev) / self.ts


class Trapezoid:
    """1/s as the trapezoidal integrator from rest."""

    def __init__(self, ts):
        self.ts = ts
        self.x1 = 0.0
        self.y1 = 0.0

    def step(self, x):
        y = self.y1 + 0.5 * self.ts * (x + self.x1)
        self.x1, self.y1 = x, y
        return y


class Chain:
    def __init__(self, parts):
        self.parts = parts

    def step(self, x):
        for p in self.parts:
            x = p.step(x)
        return x


def power(q, cfg, ts):
    """s^q: the fractional part (if any) then the integer part, trunc(q)."""
    n = math.trunc(q)
    f = q - n
    o = cfg.oustaloup
    parts = []
    if f != 0.0:
        parts.append(Oustaloup(f, o.wb, o.wh, o.n, ts))
    parts += [Difference(ts) if n > 0 else Trapezoid(ts) for _ in range(abs(n))]
    return Chain(parts)


def integral(lam, cfg, ts):
    if cfg.integral_mode == "paper":
        return power(-lam, cfg, ts)
    # s^(ceil(l) - l) / s^ceil(l): whole integrators kept exact.
    c = math.ceil(lam)
    return Chain([power(c - lam, cfg, ts), power(-c, cfg, ts)])


# ------------------------------------------------------------------ fuzzy

PEAKS = np.array([-1.0, -0.5, 0.0, 0.5, 1.0])
SINGLETONS = np.linspace(-1.0, 1.0, 9)


def flc(e, de, t_norm="min", aggregation="max"):
    e = min(max(e, -1.0), 1.0)
    de = min(max(de, -1.0), 1.0)
    mu_e = np.maximum(0.0, 1.0 - np.abs(e - PEAKS) / 0.5)
    mu_d = np.maximum(0.0, 1.0 - np.abs(de - PEAKS) / 0.5)
    strength = np.zeros(9)
    for i in range(5):
        for j in range(5):
            w = min(mu_e[i], mu_d[j]) if t_norm == "min" else mu_e[i] * mu_d[j]
            if aggregation == "max":
                strength[i + j] = max(strength[i + j], w)
            else:
                strength[i + j] += w
    return float(strength @ SINGLETONS / strength.sum())


# ------------------------------------------------------------- controller


class Fofpid:
    def __init__(self, gains, scale, cfg):
        ke, kde, alpha, beta, mu, lam = gains
        self.ke, self.kde, self.alpha, self.beta = ke, kde, alpha, beta
        self.scale = scale
        self.u_max = cfg.u_max
        self.d = power(mu, cfg, cfg.ts)
        self.i = integral(lam, cfg, cfg.ts)
        self.fuzzy = (cfg.fuzzy.t_norm, cfg.fuzzy.aggregation)

    def step(self, e):
        s = self.scale
        c = flc(self.ke * e / s.e_scale, self.kde * self.d.step(e) / s.de_scale, *self.fuzzy)
        u = s.u_scale * (self.alpha * c + self.beta * self.i.step(c))
        return min(max(u, -self.u_max), self.u_max)


class FilteredDerivative:
    """s / (1 + s Tf) by scipy's backward-difference discretisation, run in
    direct form I from x_{-1} = x_0 (no kick at the first sample)."""

    def __init__(self, tf, ts):
        b, a, _ = signal.cont2discrete(([1.0, 0.0], [tf, 1.0]), ts, method="backward_diff")
        b, a = np.ravel(b), np.ravel(a)
        self.b, self.a = b / a[0], a / a[0]
        self.x1 = None
        self.y1 = 0.0

    def step(self, x):
        x1 = x if self.x1 is None else self.x1
        y = self.b[0] * x + self.b[1] * x1 - self.a[1] * self.y1
        self.x1, self.y1 = x, y
        return y


class Linear:
    """The linear laws: u = sat(u_scale (kp e / e_scale + kd D e / de_scale
    + I(ki e / e_scale)))."""

    def __init__(self, kp, ki, kd, d, i, scale, cfg):
        self.kp, self.ki, self.kd = kp, ki, kd
        self.d, self.i = d, i
        self.scale = scale
        self.u_max = cfg.u_max

    def step(self, e):
        s = self.scale
        c = self.kp * e / s.e_scale + self.kd * self.d.step(e) / s.de_scale
        u = s.u_scale * (c + self.i.step(self.ki * e / s.e_scale))
        return min(max(u, -self.u_max), self.u_max)


def axis_law(law, g, scale, cfg):
    """One axis of ``law`` from its gains in the law's documented order."""
    if law == "fofpid":
        return Fofpid(g, scale, cfg)
    if law == "fuzzy-pid":
        return Fofpid(list(g) + [1.0, 1.0], scale, cfg)
    if law == "fopid":
        kp, ki, kd, mu, lam = g
        return Linear(kp, ki, kd, power(mu, cfg, cfg.ts), integral(lam, cfg, cfg.ts), scale, cfg)
    assert law == "pid"
    kp, ki, kd, tf = g
    d = FilteredDerivative(tf * cfg.ts, cfg.ts)
    return Linear(kp, ki, kd, d, Trapezoid(cfg.ts), scale, cfg)


PER_AXIS = {"fofpid": 6, "pid": 4, "fopid": 5, "fuzzy-pid": 4}


def closed_loop(v, cfg, rx, ry):
    """The trace of one run; stops (without recording) at the first sample
    whose error leaves +-abort_error."""
    ts = cfg.ts
    p = cfg.plant
    tx, tmm, tms, tss, tsm = (Siso(t.num, t.den, ts) for t in (p.x, p.mm, p.ms, p.ss, p.sm))
    n = PER_AXIS[cfg.controller]
    axes = [
        axis_law(cfg.controller, v[n * a : n * a + n], s, cfg)
        for a, s in enumerate((cfg.axes.x, cfg.axes.ym, cfg.axes.ys))
    ]
    kc = v[3 * n] if len(v) == 3 * n + 1 else cfg.kc
    cols = {k: [] for k in ("x", "ym", "ys", "ex", "eym", "eys", "esync", "ux", "uym", "uys")}
    for k in range(len(rx)):
        x = rx[0] + tx.output()
        ym = ry[0] + tmm.output() + tsm.output()
        ys = ry[0] + tms.output() + tss.output()
        ex, em, es = rx[k] - x, ry[k] - ym, ry[k] - ys
        esync = ym - ys
        if cfg.sync == "parallel":
            in_m, in_s = em, es
        elif cfg.sync == "master-slave":
            in_m, in_s = em, esync
        else:
            in_m, in_s = em - kc * esync, es + kc * esync
        ux, um, us = axes[0].step(ex), axes[1].step(in_m), axes[2].step(in_s)
        if max(abs(ex), abs(em), abs(es), abs(esync)) > cfg.abort_error:
            break
        for name, val in zip(cols, (x, ym, ys, ex, em, es, esync, ux, um, us)):
            cols[name].append(val)
        tx.advance(ux)
        tmm.advance(um)
        tms.advance(um)
        tss.advance(us)
        tsm.advance(us)
    return {k: np.array(c) for k, c in cols.items()}


# ------------------------------------------------------------------ tests

GAINS = [
    # mu and lambda below and above 1: both integer parts are exercised.
    [1.2, 0.8, 1.1, 0.6, 0.55, 0.45, 1.4, 0.5, 0.9, 1.3, 1.35, 0.7, 0.7, 1.6, 1.5, 0.4, 0.3, 1.45],
    [0.6, 1.7, 0.4, 1.1, 1.6, 1.2, 1.0, 1.1, 1.7, 0.3, 0.8, 0.25, 1.8, 0.9, 0.5, 0.8, 1.5, 0.6],
]


def compare(v, cfg, contour, rtol=1e-9):
    res = g.simulate(v, contour, cfg)
    t = res.trace
    ref = closed_loop(list(v), cfg, t["rx"].to_numpy(), t["ry"].to_numpy())
    assert len(ref["x"]) == t.height, (len(ref["x"]), t.height)
    worst = 0.0
    for name, want in ref.items():
        got = t[name].to_numpy()
        scale = max(1.0, float(np.max(np.abs(want))))
        if name == "esync":
            # y_M - y_S: the difference of two positions carries their
            # rounding, so it is measured on their scale.
            scale = max(scale, float(np.max(np.abs(ref["ym"]))))
        err = float(np.max(np.abs(got - want))) / scale
        worst = max(worst, err)
        assert err <= rtol, f"{name}: relative difference {err:.3g} (scale {scale:.3g})"
    return res, worst


@pytest.mark.parametrize("sync", ["parallel", "master-slave", "cross-coupled"])
@pytest.mark.parametrize("gains", [0, 1])
def test_closed_loop_equals_independent_numpy_loop(sync, gains):
    cfg = g.SimConfig(duration=0.4, sync=sync, kc=-3.0)
    _, worst = compare(GAINS[gains], cfg, "heart")
    assert worst < 1e-9


def test_cross_coupled_with_tuned_kc_and_exact_integrator():
    cfg = g.SimConfig(duration=0.4, sync="cross-coupled", integral_mode="exact-integrator")
    compare(GAINS[0] + [-6.5], cfg, "star")


def test_saturation_and_product_sum_fuzzy():
    cfg = g.SimConfig(
        duration=0.4,
        sync="master-slave",
        u_max=0.5,
        fuzzy={"t_norm": "product", "aggregation": "sum"},
        axes={"x": {"e_scale": 20.0}, "ym": {"e_scale": 50.0}},
    )
    res, _ = compare(GAINS[1], cfg, "bow")
    # The saturation must actually bind for this case to test it.
    assert float(res.trace["ux"].abs().max()) == pytest.approx(0.5)


def test_paper_gains_on_the_circle():
    cfg = g.SimConfig(duration=0.4, sync="cross-coupled")
    compare(g.Params.paper("IWO").to_vector(), cfg, "circle")


def test_divergence_stops_at_the_same_sample():
    cfg = g.SimConfig(duration=0.4, abort_error=2.0)
    res, _ = compare(GAINS[0], cfg, "star")
    assert res.metrics["diverged"]
    assert res.trace.height < 401


# The baselines: each law's gains per axis (x, ym, ys), in its documented
# order; orders below and above 1 for the FOPID. (With mu = 1.4 on ym the
# saturating loop below chatters, and the two implementations' rounding,
# equal to 1e-14 in open loop, grows to 1e-6 V in closed loop.)
BASELINES = {
    "pid": [0.9, 0.3, 0.2, 2.0, 1.2, 0.6, 0.4, 0.5, 1.5, 0.2, 0.3, 6.0],
    "fopid": [0.9, 0.3, 0.2, 1.2, 1.3, 1.2, 0.6, 0.4, 0.8, 0.6, 1.5, 0.2, 0.3, 0.5, 0.9],
    "fuzzy-pid": [1.2, 0.8, 1.1, 0.6, 1.4, 0.5, 0.9, 1.3, 0.7, 1.6, 1.5, 0.4],
}


@pytest.mark.parametrize("sync", ["parallel", "cross-coupled"])
@pytest.mark.parametrize("law", sorted(BASELINES))
def test_each_baseline_law_equals_its_independent_numpy_loop(law, sync):
    cfg = g.SimConfig(duration=0.4, sync=sync, kc=-3.0, controller=law)
    res, worst = compare(BASELINES[law], cfg, "heart")
    assert worst < 1e-9
    assert not res.metrics["diverged"] and res.trace.height == 401


@pytest.mark.parametrize("law", sorted(BASELINES))
def test_baselines_saturate_and_take_kc_under_the_exact_integrator(law):
    cfg = g.SimConfig(
        duration=0.4,
        sync="cross-coupled",
        controller=law,
        u_max=0.5,
        integral_mode="exact-integrator",
        oustaloup={"realisation": "cascade"},
        axes={"x": {"e_scale": 20.0}},
    )
    res, _ = compare(BASELINES[law] + [-6.5], cfg, "star")
    assert float(res.trace["ux"].abs().max()) == pytest.approx(0.5)
