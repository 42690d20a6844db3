"""The core objects behind SimConfig and Nurbs: built once, immutable,
picklable, and the scenarios a simulator keeps are never stale."""

from __future__ import annotations

import pickle

import gantry_rs as g
import numpy as np
import pytest

P = g.Params.paper("GWO")
BASE = dict(duration=0.3)

# Every field that changes the sampled reference or the loop, with a value
# that must change the fitness on the contour given. A field missing from a
# cache key would show up here as an unchanged result.
CHANGES = [
    ({"ts": 5e-4}, "star"),
    ({"duration": 0.25}, "star"),
    ({"time_law": "uniform-u"}, "star"),
    ({"time_law": "constant-feed", "feed": 50_000.0}, "star"),
    ({"time_law": "constant-feed", "ramp": 0.05}, "star"),
    ({"contour_variant": "published"}, "bow"),
    ({"u_max": 0.5}, "star"),
    ({"abort_error": 5.0}, "star"),
    ({"sync": "master-slave"}, "star"),
    ({"sync": "cross-coupled", "kc": 3.0}, "star"),
    ({"integral_mode": "exact-integrator"}, "star"),
    ({"oustaloup": {"n": 2}}, "star"),
    ({"oustaloup": {"wb": 1e-2}}, "star"),
    ({"oustaloup": {"method": "matched"}}, "star"),
    ({"fuzzy": {"t_norm": "product"}}, "star"),
    ({"fuzzy": {"aggregation": "sum"}}, "star"),
    ({"axes": {"x": {"e_scale": 50.0}}}, "star"),
    ({"axes": {"ym": {"de_scale": 10_000.0}}}, "star"),
    ({"axes": {"ys": {"u_scale": 3.0}}}, "star"),
    ({"plant": {"x": ([1.0e7], [1.0, 70.0, 140.0, 0.0])}}, "star"),
]


@pytest.mark.parametrize("change,name", CHANGES, ids=[str(c[0]) for c in CHANGES])
def test_a_field_that_changes_the_run_changes_the_result(change, name):
    base_cfg = g.SimConfig(**BASE)
    changed = dict(BASE)
    if change.get("time_law") == "constant-feed":
        # Compare against constant feed with the defaults, not min-jerk.
        base_cfg = g.SimConfig(**BASE, time_law="constant-feed")
    changed.update(change)
    cfg = g.SimConfig(**changed)
    curve = g.contours.contour(name, cfg.contour_variant)
    base_curve = g.contours.contour(name, base_cfg.contour_variant)
    before = g.fitness(P, base_curve, base_cfg)
    after = g.fitness(P, curve, cfg)
    assert after != before, change
    # And the base again, after the changed run: the same bits as at first.
    assert g.fitness(P, base_curve, base_cfg) == before


def test_scenarios_are_kept_per_simulator_and_curve():
    cfg = g.SimConfig(duration=0.29)
    star = g.contours.star()
    a = g.simulate(P, star, cfg).metrics
    assert cfg._sim.cached_scenarios() == 1
    b = g.simulate(P, star, cfg).metrics
    assert cfg._sim.cached_scenarios() == 1
    assert a == b
    # The named contour shares one core curve, so runs by name reuse it.
    g.simulate(P, "star", cfg)
    g.simulate(P, "star", cfg)
    assert cfg._sim.cached_scenarios() == 1
    # A copy of the curve is another curve: its own scenario, the same result.
    copy = g.contours.Nurbs(star.degree, star.points, star.knots, star.weights, name="copy")
    c = g.simulate(P, copy, cfg).metrics
    assert cfg._sim.cached_scenarios() == 2
    assert c == a
    # Another config has its own (empty) store; an equal config shares it.
    assert g.SimConfig(duration=0.31)._sim.cached_scenarios() == 0
    assert g.SimConfig(duration=0.29)._sim is cfg._sim


def test_config_and_curve_survive_pickling():
    cfg = g.SimConfig(duration=0.3, sync="cross-coupled", axes={"x": {"e_scale": 77.0}})
    cfg2 = pickle.loads(pickle.dumps(cfg))
    assert cfg2 == cfg
    assert cfg2.to_json() == cfg.to_json()
    star = g.contours.star()
    star2 = pickle.loads(pickle.dumps(star))
    np.testing.assert_array_equal(star2.points, star.points)
    assert g.fitness(P, star2, cfg2) == g.fitness(P, star, cfg)


def test_curve_handle_validates():
    with pytest.raises(g.ContourError, match="knots"):
        g.contours.Nurbs(2, [[0, 0], [1, 1], [2, 0]], [0, 0, 0, 1, 1])
