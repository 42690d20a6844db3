"""Oustaloup operators against exact (jw)^f, scipy's bilinear transform and
closed forms (specification §4)."""

import json

import gantry_rs as g
import numpy as np
import pytest
from gantry_rs import _core
from scipy import signal

WB, WH, N, TS = 1e-3, 1e2, 3, 1e-3


def simulator(**kw):
    return g.SimConfig(**kw)._sim


def db(h):
    return 20 * np.log10(np.abs(h))


def deg(h):
    return np.degrees(np.angle(h))


def response(q, w, kind, **kw):
    re, im = _core.frac_response(q, w, kind, simulator(**kw))
    return re + 1j * im


# specification §4: one decade inside each edge, about 0.05 dB / 2.4 deg (|f| = 0.5)
# and 0.03 dB / 5 deg (|f| = 0.9). Tolerances: 0.1 dB and a phase bound that
# grows with |f| as the the specification's figures do.
@pytest.mark.parametrize("f", [-0.9, -0.7, -0.5, -0.3, -0.1, 0.1, 0.3, 0.5, 0.7, 0.9])
def test_continuous_oustaloup_inside_band(f):
    w = np.logspace(np.log10(WB * 10), np.log10(WH / 10), 400)
    h = response(f, w, "continuous")
    exact = (1j * w) ** f
    assert np.abs(db(h) - db(exact)).max() < 0.1
    phase_tol = 3.0 if abs(f) <= 0.5 else 6.0
    assert np.abs(deg(h) - deg(exact)).max() < phase_tol


@pytest.mark.parametrize("f,mag,ph", [(0.5, 1.3, 23.0), (0.9, 2.6, 41.0), (-0.5, 1.3, 23.0)])
def test_continuous_oustaloup_whole_band(f, mag, ph):
    w = np.logspace(np.log10(WB), np.log10(WH), 400)
    h = response(f, w, "continuous")
    exact = (1j * w) ** f
    assert np.abs(db(h) - db(exact)).max() < mag * 1.1
    assert np.abs(deg(h) - deg(exact)).max() < ph * 1.1


def test_seven_pairs_and_formula():
    z, p, k = _core.oustaloup_zpk(0.5, simulator())
    assert len(z) == len(p) == 2 * N + 1
    # eq. 18 written out independently.
    kk = np.arange(-N, N + 1)
    ratio = WH / WB
    zz = WB * ratio ** ((kk + N + 0.5 * (1 - 0.5)) / (2 * N + 1))
    pp = WB * ratio ** ((kk + N + 0.5 * (1 + 0.5)) / (2 * N + 1))
    np.testing.assert_allclose(z, zz, rtol=1e-14)
    np.testing.assert_allclose(p, pp, rtol=1e-14)
    assert k == pytest.approx(WH**0.5, rel=1e-14)


@pytest.mark.parametrize("q", [-1.6, -0.5, 0.4, 1.3])
def test_tustin_discrete_tracks_continuous_below_wh(q):
    w = np.logspace(np.log10(WB), np.log10(WH), 300)
    hc = response(q, w, "continuous")
    hd = response(q, w, "discrete")
    # Tustin warps frequency by tan(w ts/2) 2/ts; at wh = 100 rad/s that is 0.08 %.
    # The integer part (backward difference / trapezoid) adds its own small
    # discretisation error, of order w ts.
    assert np.abs(db(hd) - db(hc)).max() < 0.05
    assert np.abs(deg(hd) - deg(hc)).max() < 3.5


@pytest.mark.parametrize("method", ["matched", "zoh"])
def test_other_methods_track_continuous_well_below_wh(method):
    w = np.logspace(np.log10(WB), 1, 200)
    hc = response(0.5, w, "continuous")
    hd = response(0.5, w, "discrete", oustaloup={"method": method})
    assert np.abs(db(hd) - db(hc)).max() < 0.2
    assert np.abs(deg(hd) - deg(hc)).max() < 2.0


def scipy_filter(f, x):
    """Oustaloup s^f written from eq. 17-18, discretised by scipy's bilinear
    transform and run as second-order sections."""
    kk = np.arange(-N, N + 1)
    ratio = WH / WB
    wz = WB * ratio ** ((kk + N + 0.5 * (1 - f)) / (2 * N + 1))
    wp = WB * ratio ** ((kk + N + 0.5 * (1 + f)) / (2 * N + 1))
    zd, pd, kd = signal.bilinear_zpk(-wz, -wp, WH**f, fs=1 / TS)
    return signal.sosfilt(signal.zpk2sos(zd, pd, kd), x)


@pytest.mark.parametrize("f", [-0.8, -0.3, 0.3, 0.8])
def test_time_domain_matches_scipy_bilinear(f):
    x = np.random.default_rng(5).normal(size=5000)
    ours = _core.frac_filter(f, x, simulator())
    ref = scipy_filter(f, x)
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-9 * np.abs(ref).max())


@pytest.mark.parametrize("f", [-0.8, -0.3, 0.3, 0.8])
def test_both_forms_match_scipy_bilinear(f):
    """The parallel form (the default) and the cascade against scipy's
    second-order sections, over 10 s at 1 kHz."""
    x = np.random.default_rng(9).normal(size=10_001)
    ref = scipy_filter(f, x)
    for form in ("parallel", "cascade"):
        cfg = g.SimConfig(oustaloup={"realisation": form})
        assert g.config.fractional_form(f, cfg) == form
        ours = _core.frac_filter(f, x, cfg._sim)
        np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-9 * np.abs(ref).max())


def test_fractional_form_is_reported():
    assert g.config.fractional_form(0.5) == "parallel"
    assert g.config.fractional_form(-1.6, integral=True) == "parallel"
    assert g.config.fractional_form(1.0) == "none"
    assert g.config.fractional_form(0.5, {"oustaloup": {"realisation": "cascade"}}) == "cascade"
    for method in ("matched", "zoh"):
        assert g.config.fractional_form(0.7, {"oustaloup": {"method": method}}) == "parallel"
    with pytest.raises(g.ConfigError, match="realisation"):
        g.SimConfig(oustaloup={"realisation": "serial"})
    with pytest.raises(g.ConfigError, match="q"):
        g.config.fractional_form("half")


def test_integer_split_time_domain():
    x = np.random.default_rng(6).normal(size=3000)
    # q = -1.6 -> trapezoid integrator then s^-0.6.
    trap = signal.lfilter([TS / 2, TS / 2], [1.0, -1.0], x)
    ref = scipy_filter(-0.6, trap)
    ours = _core.frac_filter(-1.6, x, simulator())
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-9 * np.abs(ref).max())
    # q = 1.3 -> backward difference (x_{-1} = x_0) then s^0.3.
    xm1 = np.concatenate([[x[0]], x[:-1]])
    ref = scipy_filter(0.3, (x - xm1) / TS)
    ours = _core.frac_filter(1.3, x, simulator())
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-9 * np.abs(ref).max())
    # Integer orders are exact and have no filter.
    np.testing.assert_allclose(_core.frac_filter(1.0, x, simulator()), (x - xm1) / TS)
    np.testing.assert_allclose(_core.frac_filter(-1.0, x, simulator()), trap, atol=1e-12)
    np.testing.assert_array_equal(_core.frac_filter(0.0, x, simulator()), x)


def test_exact_integrator_mode():
    cfg = simulator(integral_mode="exact-integrator")
    x = np.ones(20_000)
    # I^0.5 in exact-integrator mode is s^0.5 / s: grows without bound on a
    # constant input (true integral action); the paper mode saturates at the
    # DC gain wb^-0.5.
    exact = _core.frac_filter(0.5, x, cfg, integral=True)
    paper = _core.frac_filter(0.5, x, simulator(), integral=True)
    assert exact[-1] > 2 * exact[len(x) // 2] * 0.6
    assert paper[-1] < WB**-0.5
    w = np.logspace(-1, 1, 50)
    re, im = _core.frac_response(0.5, w, "continuous", cfg, True)
    np.testing.assert_allclose(deg(re + 1j * im), -45.0, atol=3.0)


@pytest.mark.parametrize("q", [-1.9, -1.5, -0.5, 0.5, 1.5, 1.9])
def test_long_run_stays_bounded(q):
    n = 1_000_000
    t = np.arange(n) * TS
    x = np.cos(2.0 * t)  # zero-mean, in band, and so is its integral
    y = _core.frac_filter(q, x, simulator())
    assert np.isfinite(y).all()
    expected_amp = 2.0**q  # |(j 2)^q|
    # The trapezoid's start leaves a DC offset of ts/2, amplified by the
    # filter's DC gain wb^-0.9 < 510: at most about 0.26 on top.
    assert np.abs(y[-100_000:]).max() < 3 * expected_amp + 0.3


def test_bad_orders_and_bands():
    with pytest.raises(g.ParamsError, match="order"):
        _core.frac_filter(2.0, np.zeros(3), simulator())
    with pytest.raises(g.ParamsError, match="order"):
        _core.frac_filter(-2.5, np.zeros(3), simulator())
    with pytest.raises(g.ConfigError, match="oustaloup.wh"):
        g.SimConfig(oustaloup={"wh": 4000.0})
    with pytest.raises(g.ConfigError, match="oustaloup.wb"):
        g.SimConfig(oustaloup={"wb": 200.0})
    with pytest.raises(g.ConfigError, match="method"):
        g.SimConfig(oustaloup={"method": "euler"})
    assert json.loads(simulator().config_json())["oustaloup"]["n"] == N
