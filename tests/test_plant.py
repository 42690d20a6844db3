"""Plant discretisation against scipy, and the Y differential-mode property."""

import gantry_rs as g
import numpy as np
import pytest
from gantry_rs import PlantError, _core
from scipy import signal

PLANT = g.Plant()


@pytest.mark.parametrize("key", ["x", "mm", "ms", "ss", "sm"])
def test_open_loop_matches_scipy_zoh(key):
    tf = getattr(PLANT, key)
    ts = 1e-3
    rng = np.random.default_rng(11)
    u = rng.uniform(-10, 10, 3000)
    ours = _core.open_loop(list(tf.num), list(tf.den), ts, u)
    a, b, c, d = signal.tf2ss(tf.num, tf.den)
    ad, bd, cd, dd, _ = signal.cont2discrete((a, b, c, d), ts, method="zoh")
    _, y, _ = signal.dlsim((ad, bd, cd, dd, ts), u)
    y = y[:, 0]
    np.testing.assert_allclose(ours, y, rtol=0, atol=1e-9 * np.abs(y).max())


def _scipy_response(num, den, ts, u):
    a, b, c, d = signal.tf2ss(num, den)
    ad, bd, cd, dd, _ = signal.cont2discrete((a, b, c, d), ts, method="zoh")
    return signal.dlsim((ad, bd, cd, dd, ts), u)[1][:, 0]


# The paper's five models, a complex pair beside the integrator, a repeated
# pole, two poles 1e-9 apart (relative), distinct real poles without an
# integrator, and two poles at the origin; with the realisation each takes.
TEN_SECOND_CASES = [(k, getattr(PLANT, k).num, getattr(PLANT, k).den) for k in "x mm ms sm".split()]
TEN_SECOND_CASES = [(k, n, d, "modal") for k, n, d in TEN_SECOND_CASES] + [
    ("ss", PLANT.ss.num, PLANT.ss.den, "modal-block"),
    ("complex pair", [2.0e8], [1.0, 40.0, 4.0e4, 0.0], "modal-block"),
    ("repeated", [1.0e9], [1.0, 600.0, 9.0e4, 0.0], "modal-block"),
    ("near-repeated", [1.0e9], [1.0, 300.0 * (2 + 1e-9), 9.0e4 * (1 + 1e-9), 0.0], "modal-block"),
    ("no integrator", [2.0, 3.0], [1.0, 3.0, 2.0], "modal"),
    ("double integrator", [3.0e4], [1.0, 20.0, 0.0, 0.0], "companion"),
    # A model left out (the paper conventions' Y coupling): no states.
    ("zero numerator", [0.0], PLANT.ms.den, "zero"),
]


# scipy warns of the zero numerator's "badly conditioned" coefficients.
@pytest.mark.filterwarnings("ignore::scipy.signal.BadCoefficients")
@pytest.mark.parametrize(
    "name, num, den, kind", TEN_SECOND_CASES, ids=[c[0] for c in TEN_SECOND_CASES]
)
@pytest.mark.parametrize("realisation", ["modal", "companion"])
def test_ten_seconds_match_scipy_in_either_realisation(name, num, den, kind, realisation):
    """Specification §2: the simulator's plant (the realisation it chose) and
    the companion form against scipy's cont2discrete + dlsim over a 10 s run
    at 1 kHz, within 1e-10 of the largest output."""
    u = np.random.default_rng(3).uniform(-10, 10, 10_001)
    ours = _core.open_loop(list(num), list(den), 1e-3, u, realisation=realisation)
    y = _scipy_response(num, den, 1e-3, u)
    np.testing.assert_allclose(ours, y, rtol=0, atol=1e-10 * np.abs(y).max())
    cfg = g.SimConfig(plant={"x": (list(num), list(den))}, plant_realisation=realisation)
    # A zero model is one under either choice.
    want = kind if realisation == "modal" or kind == "zero" else "companion"
    assert cfg.plant_realisations["x"] == want


def test_paper_plant_realisations_are_reported():
    assert g.SimConfig().plant_realisations == {
        "x": "modal",
        "mm": "modal",
        "ms": "modal",
        "ss": "modal-block",
        "sm": "modal",
    }
    assert set(g.SimConfig(plant_realisation="companion").plant_realisations.values()) == {
        "companion"
    }
    # The paper conventions leave the Y coupling models out: zero models.
    assert g.SimConfig.preset("paper").plant_realisations == {
        "x": "modal",
        "mm": "modal",
        "ms": "zero",
        "ss": "modal-block",
        "sm": "zero",
    }
    with pytest.raises(g.ConfigError, match="plant_realisation"):
        g.SimConfig(plant_realisation="diagonal")
    with pytest.raises(g.ConfigError, match="realisation"):
        _core.open_loop([1.0], [1.0, 1.0], 1e-3, np.ones(3), realisation="jordan")


@pytest.mark.filterwarnings("ignore::scipy.signal.BadCoefficients")
def test_other_sampling_period_matches_scipy():
    num, den = [3.0, 2.0], [1.0, 0.7, 4.0, 0.0]
    u = np.random.default_rng(2).normal(size=500)
    ours = _core.open_loop(num, den, 0.01, u)
    _, y = signal.dlsim(signal.cont2discrete((num, den), 0.01, method="zoh")[:2] + (0.01,), u)
    np.testing.assert_allclose(ours, y[:, 0], rtol=0, atol=1e-10 * np.abs(y).max())


def _velocity(num, den, u_level, t_end=2.0, ts=1e-3):
    n = int(t_end / ts)
    y = _core.open_loop(list(num), list(den), ts, np.full(n, u_level))
    return (y[-1] - y[-101]) / (100 * ts)


def test_y_differential_mode_is_inverted():
    """Specification §2: u_M = -u_S moves y_M - y_S at about -129 um/s/V; common
    mode about +19 400."""
    p = PLANT
    v = {k: _velocity(getattr(p, k).num, getattr(p, k).den, 1.0) for k in ("mm", "ms", "ss", "sm")}
    # Common mode u_M = u_S = 1 V: velocity of each carriage.
    common_m = v["mm"] + v["sm"]
    common_s = v["ms"] + v["ss"]
    assert 19_000 < common_m < 19_800 and 19_000 < common_s < 19_800
    # Differential mode u_M = 1, u_S = -1: velocity of y_M - y_S.
    diff = (v["mm"] - v["sm"]) - (v["ms"] - v["ss"])
    assert -139 < diff < -119


def test_improper_and_bad_plants_rejected():
    with pytest.raises(PlantError, match="strictly proper"):
        g.SimConfig(plant={"x": ([1.0, 2.0, 3.0, 4.0], [1.0, 76.1, 144.73, 0.0])})
    with pytest.raises(PlantError, match="plant.mm"):
        g.SimConfig(plant={"mm": ([1.0], [0.0, 0.0])})
    with pytest.raises(PlantError, match="finite"):
        g.SimConfig(plant={"ss": ([float("nan")], [1.0, 1.0, 0.0])})
    with pytest.raises(PlantError):
        g.SimConfig(plant={"ss": "not a model"})
    assert issubclass(PlantError, ValueError)


def test_user_plant_changes_the_simulation():
    slow = g.SimConfig(plant={"x": ([0.5e7], [1.0, 76.1, 144.73, 0.0])})
    a = g.simulate(g.Params.paper("GWO"), "circle").metrics
    b = g.simulate(g.Params.paper("GWO"), "circle", slow).metrics
    assert a["itae_x"] != b["itae_x"]
    assert a["itae_ym"] == b["itae_ym"]


def test_python_control_transfer_function():
    control = pytest.importorskip("control")
    tf = control.tf([1.41e7], [1.0, 76.1, 144.73, 0.0])
    cfg = g.SimConfig(plant=g.Plant(x=tf))
    assert cfg.plant.x == PLANT.x
    with pytest.raises(PlantError, match="continuous"):
        g.SimConfig(plant=g.Plant(x=control.tf([1.0], [1.0, 0.5], 0.01)))


@pytest.mark.filterwarnings("ignore::scipy.signal.BadCoefficients")
@pytest.mark.parametrize(
    "num, den",
    [
        # Norms of A ts past 1e16: the matrix exponential is scaled by a power
        # of two and squared back (nalgebra's own scaling count overflowed).
        ([1e20], [1.0, 3e19, 2e37, 0.0]),
        ([1.0, 2.0], [1.0, 1e22, 0.0]),
    ],
)
def test_very_fast_poles_match_scipy(num, den):
    u = np.random.default_rng(5).normal(size=200)
    ours = _core.open_loop(num, den, 1e-3, u)
    a, b, c, d = signal.tf2ss(num, den)
    ad, bd, cd, dd, _ = signal.cont2discrete((a, b, c, d), 1e-3, method="zoh")
    _, y, _ = signal.dlsim((ad, bd, cd, dd, 1e-3), u)
    np.testing.assert_allclose(ours, y[:, 0], rtol=1e-9, atol=1e-12 * np.abs(y).max())
