"""The realism options: each off by default (the same bits), each on doing
what docs/realism.md says, checked against an independent replay of the
recorded commands through the plant model in open loop."""

from __future__ import annotations

import dataclasses

import gantry_rs as g
import numpy as np
import pytest
from gantry_rs import _core

PAPER = g.SimConfig.preset("paper").replace(duration=2.0)
GWO = g.calibration.paper_case("GWO")[0]


def _with(cfg: g.SimConfig, **realism) -> g.SimConfig:
    return cfg.replace(realism=dataclasses.replace(cfg.realism, **realism))


def _open_loop(tf: g.config.TransferFunction, cfg: g.SimConfig, u: np.ndarray) -> np.ndarray:
    return _core.open_loop(
        list(tf.num), list(tf.den), cfg.ts, np.ascontiguousarray(u), cfg.plant_realisation
    )


def _x_deviation(res: g.SimResult) -> np.ndarray:
    x = res.trace["x"].to_numpy()
    return x - res.trace["rx"][0]


def test_every_option_off_gives_the_same_bits() -> None:
    off = _with(
        PAPER,
        encoder_resolution=0.0,
        noise_std=0.0,
        delay=0,
        dac_bits=0,
        disturbance=(0.0, 0.0, 0.0),
        cogging=(0.0, 0.0, 0.0),
        noise_seed=5,
        cogging_pitch=12_000.0,
    )
    for c in ("circle", "star"):
        a = g.simulate(GWO, c, PAPER)
        b = g.simulate(GWO, c, off)
        assert repr(a.metrics) == repr(b.metrics)  # floats by their shortest round trip
        assert a.trace.equals(b.trace)


@pytest.mark.parametrize("q", [1.0, 0.5, 3.0])
def test_measured_positions_are_multiples_of_the_resolution(q: float) -> None:
    res = g.simulate(GWO, "heart", _with(PAPER, encoder_resolution=q))
    for col in ("x", "ym", "ys"):
        v = res.trace[col].to_numpy()
        assert np.array_equal(np.round(v / q) * q, v), col
    # It changes the run (the controllers see the rounded positions).
    assert res.metrics["itae"] != g.simulate(GWO, "heart", PAPER).metrics["itae"]


def test_the_delay_shifts_the_voltage_by_exactly_one_sample() -> None:
    cfg = _with(PAPER, delay=1)
    res = g.simulate(GWO, "circle", cfg)
    ux = res.trace["ux"].to_numpy()
    # The X carriage moved as if driven by the commands one sample late.
    shifted = np.concatenate([[0.0], ux[:-1]])
    x = _x_deviation(res)
    assert np.allclose(_open_loop(cfg.plant.x, cfg, shifted), x, rtol=1e-9, atol=1e-9)
    assert not np.allclose(_open_loop(cfg.plant.x, cfg, ux), x, rtol=1e-6, atol=1e-3)


def test_the_dac_quantises_the_voltage_the_plant_gets() -> None:
    bits = 8
    cfg = _with(PAPER, dac_bits=bits)
    res = g.simulate(GWO, "star", cfg)
    ux = res.trace["ux"].to_numpy()
    lsb = 2 * cfg.u_max / 2**bits
    dac = np.clip(np.round(ux / lsb) * lsb, -cfg.u_max, cfg.u_max)
    assert np.allclose(_open_loop(cfg.plant.x, cfg, dac), _x_deviation(res), rtol=1e-9, atol=1e-9)
    assert np.mean(dac != ux) > 0.9, "vacuous: the commands were on the DAC's grid"


def test_cogging_and_a_force_step_enter_at_the_plant_input() -> None:
    a, pitch, step, t0 = 0.3, 15_000.0, 0.2, 0.7
    cfg = _with(PAPER, cogging=(a, 0.0, 0.0), cogging_pitch=pitch, disturbance=(step, 0, 0),
                disturbance_time=t0)  # fmt: skip
    res = g.simulate(GWO, "circle", cfg)
    x = res.trace["x"].to_numpy()
    t = res.trace["t"].to_numpy()
    applied = res.trace["ux"].to_numpy() + a * np.sin(2 * np.pi * x / pitch) + step * (t >= t0)
    assert np.allclose(_open_loop(cfg.plant.x, cfg, applied), _x_deviation(res), rtol=1e-9,
                       atol=1e-8)  # fmt: skip
    # The circle moves X over several pole pitches: the force changes sign.
    assert np.ptp(x) > 2 * pitch


def test_noise_is_seeded_the_same_for_any_thread_count_and_has_its_size() -> None:
    std = 0.8
    cfg = _with(PAPER, noise_std=std, noise_seed=11)
    a = g.simulate(GWO, "bow", cfg)
    b = g.simulate(GWO, "bow", cfg)
    assert a.trace.equals(b.trace)
    other = g.simulate(GWO, "bow", _with(cfg, noise_seed=12))
    assert not a.trace.equals(other.trace)
    # Measured minus true (the true X path: the commands replayed open loop).
    true = _open_loop(cfg.plant.x, cfg, a.trace["ux"].to_numpy())
    n = _x_deviation(a) - true
    assert abs(np.std(n) / std - 1) < 0.05 and abs(np.mean(n)) < 0.05
    # A population's fitness (the lane loop) for one and two threads, and
    # against the reference loop's runs.
    rng = np.random.default_rng(0)
    pop = np.vstack([GWO.to_vector(), rng.uniform(0.1, 1.9, size=(5, 18))])
    one = g.evaluate(pop, ["circle", "bow"], cfg, threads=1)
    two = g.evaluate(pop, ["circle", "bow"], cfg, threads=2)
    assert np.array_equal(one, two)
    for row, f in zip(pop, one):
        assert g.evaluate(row, ["circle", "bow"], cfg)["itae"][2] == pytest.approx(f, rel=1e-12)


def test_realism_is_validated_and_round_trips() -> None:
    cfg = _with(PAPER, encoder_resolution=1.0, delay=1, cogging=(0.0, 0.1, 0.1))
    assert g.SimConfig.from_toml(cfg.to_toml()) == cfg
    with pytest.raises(g.ConfigError, match="realism.delay"):
        _with(PAPER, delay=2)
    with pytest.raises(g.ConfigError, match="realism.noise_std"):
        _with(PAPER, noise_std=-1.0)
    with pytest.raises(g.ConfigError, match="realism.cogging"):
        _with(PAPER, cogging=(1.0, 2.0))
    with pytest.raises(g.ConfigError, match="realism.dac_bits"):
        _with(PAPER, dac_bits=1.5)
    with pytest.raises(g.ConfigError, match="realism"):
        g.SimConfig(realism={"jitter": 1.0})


def test_a_profile_and_coulomb_friction_enter_at_the_plant_input() -> None:
    f = 0.15
    profile = ((0.2, 0.0, 0.1, 0.0), (0.6, 0.4, 0.1, 0.0), (1.0, -0.2, 0.0, 0.0))
    cfg = _with(PAPER, friction=(f, 0.0, 0.0), profile=profile)
    res = g.simulate(GWO, "star", cfg)
    x = res.trace["x"].to_numpy()
    t = res.trace["t"].to_numpy()
    # The profile's X column, linear between its points, 0 before, held after.
    prof = np.interp(t, [p[0] for p in profile], [p[1] for p in profile], left=0.0)
    motion = np.sign(np.diff(np.concatenate([[x[0]], x])))
    applied = res.trace["ux"].to_numpy() + prof - f * motion
    assert np.allclose(_open_loop(cfg.plant.x, cfg, applied), _x_deviation(res), rtol=1e-9,
                       atol=1e-8)  # fmt: skip
    assert np.mean(motion != 0) > 0.5, "vacuous: the carriage hardly moved"
    assert g.SimConfig.from_toml(cfg.to_toml()) == cfg
    with pytest.raises(g.ConfigError, match=r"realism.profile\[1\]"):
        _with(PAPER, profile=((1.0, 0, 0, 0), (0.5, 0, 0, 0)))
    with pytest.raises(g.ConfigError, match=r"realism.profile\[0\]"):
        _with(PAPER, profile=((1.0, 0, 0),))
    with pytest.raises(g.ConfigError, match="realism.friction"):
        _with(PAPER, friction=(-1.0, 0.0, 0.0))


@pytest.mark.parametrize("alg", ["PSO", "IWO", "BBO", "GWO"])
def test_anti_windup_never_destabilises_the_paper_gains(alg: str) -> None:
    p, cfg = g.calibration.paper_case(alg)
    for u_max in (1.0, 3.0):
        for tt in (0.001, 0.01, 0.1):
            c = cfg.replace(
                duration=2.0,
                u_max=u_max,
                anti_windup={"method": "back-calculation", "tracking_time": tt},
            )
            base = g.simulate(p, "circle", c.replace(anti_windup={}))
            res = g.simulate(p, "circle", c)
            assert not res.metrics["diverged"] or base.metrics["diverged"], (alg, u_max, tt)


def test_degenerate_realism_is_refused_by_name() -> None:
    for field, v in [
        ("encoder_resolution", 5e-324),
        ("cogging_pitch", 5e-324),
        ("noise_std", 1e6),
    ]:
        with pytest.raises(g.ConfigError, match=f"realism.{field}"):
            _with(PAPER, **{field: v})
    with pytest.raises(g.ConfigError, match=r"realism.jitter: unknown field; valid: "):
        g.SimConfig(realism={"jitter": 1.0})
    with pytest.raises(g.ConfigError, match="anti_windup.tracking_time"):
        g.SimConfig(anti_windup={"method": "back-calculation", "tracking_time": 1e-4})
