"""Params: names, vector order, presets entered by name, bounds."""

import math

import numpy as np
import pytest
from gantry_rs import Params, ParamsError


def test_vector_order_and_names():
    v = np.linspace(0.2, 1.8, 18)
    p = Params.from_vector(v)
    np.testing.assert_array_equal(p.to_vector(), v)
    names = Params.names()
    assert names[:6] == ("x.ke", "x.kde", "x.alpha", "x.beta", "x.mu", "x.lambda")
    assert names[6] == "ym.ke" and names[12] == "ys.ke" and len(names) == 18
    for i, n in enumerate(names):
        assert p[n] == v[i]
    assert p.ym.lambda_ == v[11]
    assert Params.from_dict(p.to_dict()) == p


def test_paper_presets_follow_table4_by_name():
    # Table 4 columns are (Ke, mu, Kde, lambda, beta, alpha); check a few
    # entries of each algorithm against the printed table.
    gwo = Params.paper("GWO")
    assert (gwo.x.ke, gwo.x.mu, gwo.x.kde, gwo.x.lambda_, gwo.x.beta, gwo.x.alpha) == (
        1.3132,
        0.1285,
        1.8970,
        1.6103,
        1.8326,
        1.0344,
    )
    assert gwo.ys.mu == 0.2610 and gwo.ym.alpha == 1.4217
    pso = Params.paper("paper:PSO")
    assert pso.x.kde == 0.4520 and pso.ys.mu == 0.142 and pso.ym.ke == 0.4488
    iwo = Params.paper("iwo")
    assert iwo.ys.beta == 1.9000 and iwo.x.lambda_ == 1.6256
    bbo = Params.paper("BBO")
    assert bbo.ym.mu == 0.4819 and bbo.x.alpha == 0.6967
    v = gwo.to_vector()
    assert list(v[:6]) == [1.3132, 1.8970, 1.0344, 1.8326, 0.1285, 1.6103]
    with pytest.raises(ParamsError, match="unknown preset"):
        Params.paper("ACO")


def test_bounds_and_finiteness():
    v = np.full(18, 1.0)
    v[7] = 2.5
    with pytest.raises(ParamsError, match="ym.kde"):
        Params.from_vector(v)
    Params.from_vector(v, check_bounds=False)
    v[7] = math.nan
    with pytest.raises(ParamsError, match="ym.kde.*finite"):
        Params.from_vector(v, check_bounds=False)
    v[7] = 1.0
    v[16] = 2.0
    with pytest.raises(ParamsError, match=r"ys.mu.*\(-2, 2\)"):
        Params.from_vector(v, check_bounds=False)
    with pytest.raises(ParamsError, match="18"):
        Params.from_vector(np.ones(17))
    with pytest.raises(ParamsError, match="18"):
        Params.from_vector(np.ones((2, 18)))
    p = Params.from_vector(np.r_[np.ones(18), -5.0])
    assert p.kc == -5.0 and len(p.to_vector()) == 19


def test_config_parameter_layout_comes_from_the_core():
    import gantry_rs as g

    plain, with_kc = g.SimConfig(), g.SimConfig(tune_kc=True, sync="cross-coupled")
    assert plain.dim == 18 and with_kc.dim == 19
    assert plain.parameter_names == tuple(g.Params.names(False))
    assert with_kc.parameter_names == tuple(g.Params.names(True))
    lo, hi = with_kc._sim.parameter_bounds()
    assert (lo[18], hi[18]) == tuple(with_kc.kc_bounds)
    assert g.optim.ALGORITHMS == ("pso", "iwo", "gwo", "bbo", "de", "cmaes")
    assert g.results.METRIC_KEYS[0] == "itae" and len(g.results.METRIC_KEYS) == 33
    assert {"du_rms_ym", "saturation_fraction", "chatter", "objective"} <= set(
        g.results.METRIC_KEYS
    )
    assert "contour_error_std" in g.results.METRIC_KEYS
