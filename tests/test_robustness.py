"""Held-out robustness: seeded plant sets around a config's plant, and a
controller's metrics over them."""

from __future__ import annotations

import math

import gantry_rs as g
import numpy as np
import polars as pl
import pytest

MODELS = ("x", "mm", "ms", "ss", "sm")


def test_a_plant_set_scales_each_models_gain_and_poles_as_drawn():
    cfg = g.SimConfig.preset("paper")
    base = cfg.plant
    a = g.plants.perturbed_plants(cfg, n=30, gain=0.25, poles=0.15, seed=3)
    assert len(a) == 30 and a == g.plants.perturbed_plants(cfg, n=30, gain=0.25, poles=0.15, seed=3)
    assert a != g.plants.perturbed_plants(cfg, n=30, gain=0.25, poles=0.15, seed=4)
    assert g.plants.perturbed_plants(cfg, n=40, gain=0.25, poles=0.15, seed=3)[:30] == a
    for p in a:
        for m in MODELS:
            b, q = getattr(base, m), getattr(p, m)
            if b.num == (0.0,):  # the paper's cross-coupling models stay zero
                assert q.num == (0.0,)
                continue
            g_ratio = q.num[0] / b.num[0]
            assert 0.75 <= g_ratio <= 1.25
            # Every pole times one factor (numpy's roots, not the core's).
            rb, rq = np.sort_complex(np.roots(b.den)), np.sort_complex(np.roots(q.den))
            nz = np.abs(rb) > 0
            f = rq[nz] / rb[nz]
            assert np.allclose(f, f[0].real, rtol=1e-9) and 0.85 <= f[0].real <= 1.15
            assert np.allclose(rq[~nz], 0.0)
    same = g.plants.perturbed_plants(cfg, n=3, gain=0.0, poles=0.0)
    assert all(p == base for p in same)


def test_on_the_nominal_plant_robustness_is_evaluate():
    p, cfg = g.calibration.paper_case("GWO")
    r = g.robustness(p, cfg, n=2, gain=0.0, poles=0.0, contours=["star", "heart"])
    nominal = g.evaluate(p, ["star", "heart"], cfg)
    assert r.runs.height == 4 and r.runs["plant"].to_list() == [0, 0, 1, 1]
    for row in r.runs.iter_rows(named=True):
        want = nominal.filter(pl.col("contour") == row["contour"]).row(0, named=True)
        assert row["ate"] == want["ate"] and row["max_sync"] == want["max_sync"]
        assert row["du_rms_max"] == max(want[f"du_rms_{a}"] for a in ("x", "ym", "ys"))
    s = r.summary.row(0, named=True)
    assert s["ate_worst"] == max(r.runs["ate"]) and s["ate_mean"] <= s["ate_p95"] <= s["ate_worst"]
    assert s["plants"] == 2 and s["runs"] == 4 and len(repr(r)) < 300


@pytest.mark.parametrize("realism", [None, {"noise_std": 0.5, "delay": 1}])
def test_each_run_is_the_traced_evaluate_on_its_plant(realism):
    """The set runs on the reference loop without traces, in chunks of
    plants; each run equals ``g.evaluate`` (traced, one plant at a time) bit
    for bit, across a chunk boundary, with the realism options on, and
    with a plant set in the config (left out)."""
    p, cfg = g.calibration.paper_case("GWO")
    if realism:
        cfg = cfg.replace(realism=realism)
    plants = g.plants.perturbed_plants(cfg, n=11, gain=0.3, poles=0.3, seed=5)
    contours = ["star", "bow"]
    tuned = cfg.replace(plant_set=g.PlantSet(perturbed=2))
    r = g.robustness(p, tuned, plants=plants, contours=contours)
    assert r.runs["plant"].to_list() == [k for k in range(11) for _ in contours]
    for k, plant in enumerate(plants):
        want = g.evaluate(p, contours, cfg.replace(plant=plant))
        for c in contours:
            row = r.runs.filter((pl.col("plant") == k) & (pl.col("contour") == c)).row(
                0, named=True
            )
            w = want.filter(pl.col("contour") == c).row(0, named=True)
            for key in ("ate", "itae", "max_sync", "saturation_fraction", "diverged", "chatter"):
                assert row[key] == w[key], (k, c, key)
            assert row["du_rms_max"] == max(w[f"du_rms_{a}"] for a in ("x", "ym", "ys"))
    assert len(set(r.runs["ate"].to_list())) == 22


def test_a_spread_set_is_worse_somewhere_than_the_nominal_plant():
    p, cfg = g.calibration.paper_case("PSO")
    nominal = g.evaluate(p, ["circle"], cfg).row(0, named=True)
    r = g.robustness(p, cfg, n=8, gain=0.3, poles=0.3, seed=1, contours=["circle"])
    assert r.summary["ate_worst"][0] > nominal["ate"]
    assert len(set(r.runs["ate"].to_list())) == 8  # eight different plants


def test_bad_arguments_are_named():
    with pytest.raises(g.PlantError, match=r"gain: a relative spread must be in \[0, 0.9\]"):
        g.plants.perturbed_plants(gain=1.5)
    with pytest.raises(g.PlantError, match="n: must be a whole number from 1 to 10000"):
        g.plants.perturbed_plants(n=0)
    with pytest.raises(g.PlantError, match="seed: must be a whole number"):
        g.plants.perturbed_plants(seed=-1)
    with pytest.raises(g.PlantError, match="seed: must be a whole number"):
        g.plants.perturbed_plants(seed=2**64)
    p = g.Params.paper("GWO")
    with pytest.raises(TypeError, match="n: draw a plant set, so cannot be given with plants="):
        g.robustness(p, plants=[g.SimConfig().plant], n=999)
    one = g.robustness(p, plants=g.SimConfig().plant, contours="star")
    assert one.runs["contour"].to_list() == ["star"]
    with pytest.raises(g.PlantError, match="plants: need at least one"):
        g.robustness(g.Params.paper("GWO"), plants=[])
    with pytest.raises(TypeError, match=r"plants\[0\]: need a Plant"):
        g.robustness(g.Params.paper("GWO"), plants=["x"])
    # The core names a member range past the set.
    cfg = g.SimConfig()
    v = p.to_vector()
    star = [g.contours.contour("star")._curve]
    with pytest.raises(g.ConfigError, match=r"members: 0\.\.2 is not within the 1 plants"):
        g._core.member_metrics(v, star, cfg._sim, 0, 2)
    assert g._core.member_metrics(v, star, cfg._sim, 0, 1).shape == (
        1,
        1,
        len(g.results.METRIC_KEYS),
    )


def test_a_diverged_run_counts_as_infinite():
    """Its ATE covers only the samples before the abort: averaged in, a
    diverging controller looked the most accurate."""
    p, c = g.calibration.paper_case("BBO")
    r = g.robustness(p, c.replace(abort_error=20.0), n=2, contours=["star"])
    s = r.summary.row(0, named=True)
    assert s["diverged"] == 2 and math.isinf(s["ate_mean"]) and math.isinf(s["ate_worst"])


def test_plants_may_be_a_plant_set_or_dicts_and_bad_ones_are_named():
    p, cfg = g.calibration.paper_case("GWO")
    drawn = g.plants.perturbed_plants(cfg, 3, 0.2, 0.2, seed=4)
    by_list = g.robustness(p, cfg, plants=drawn, contours="star")
    as_set = g.PlantSet(perturbed=3, seed=4, nominal=False)
    by_set = g.robustness(p, cfg, plants=as_set, contours="star")
    assert by_set.runs.equals(by_list.runs)
    # A set with the nominal plant first: one run more, the first the
    # nominal plant's.
    with_nominal = g.robustness(p, cfg, plants=g.PlantSet(perturbed=3, seed=4), contours="star")
    assert with_nominal.summary["plants"][0] == 4
    nominal = g.robustness(p, cfg, plants=cfg.plant, contours="star")
    assert with_nominal.runs.row(0) == nominal.runs.row(0)
    dicts = g.robustness(p, cfg, plants=[d.to_dict() for d in drawn], contours="star")
    assert dicts.runs.equals(by_list.runs)
    for bad, match in [
        (5, "plants: need a Plant, a list of them .or of their dicts. or a PlantSet, got int"),
        ("abc", "plants: need a Plant, .* got str"),
        ([cfg.plant, 3], r"plants\[1\]: need a Plant \(or its dict\), got int"),
    ]:
        with pytest.raises(TypeError, match=match):
            g.robustness(p, cfg, plants=bad)
    with pytest.raises(g.PlantError, match=r"^plants\[0\]\.x"):
        g.robustness(p, cfg, plants=[{"x": (1.0, 2.0)}])
    with pytest.raises(g.PlantError, match="plants: at most 10000, got 10001"):
        g.robustness(p, cfg, plants=[cfg.plant] * 10001)
    for bad in (5, None):
        with pytest.raises(TypeError, match="contours: need a contour name or a list of them"):
            g.robustness(p, cfg, contours=bad)
    # The core's limit message leaves the nominal plant out when it is not
    # a member.
    with pytest.raises(g.ConfigError, match=r"at most 10000 members, got 10001 \(10001 given"):
        g.PlantSet(plants=[cfg.plant] * 10001, nominal=False)
