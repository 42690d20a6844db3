"""The ask/tell handle (pycma's shape) over the core's one run: the same
search as ``optimize`` bit for bit, saved and restored mid-run, and its
misuse refused by name."""

import copy
import json
import pickle
import time

import gantry_rs as g
import numpy as np
import pytest

BOUNDS = [(-5.0, 5.0)] * 5


def rastrigin(X):
    X = np.asarray(X)
    return 10 * X.shape[1] + np.sum(X**2 - 10 * np.cos(2 * np.pi * X), axis=1)


def _drive(es, stop_after=None):
    steps = 0
    while not es.stop():
        X = es.ask()
        es.tell(X, rastrigin(X))
        steps += 1
        if stop_after is not None and steps == stop_after:
            break
    return es


@pytest.mark.parametrize("algorithm", g.optim.ALGORITHMS)
def test_ask_tell_is_optimize_bit_for_bit(algorithm):
    kw = dict(max_evaluations=333, seed=7, population=12)
    want = g.optimize(rastrigin, BOUNDS, algorithm, **kw)
    es = _drive(g.optim.AskTell(BOUNDS, algorithm, **kw))
    got = es.result
    assert es.stop() == "max_evaluations" == want.stop
    np.testing.assert_array_equal(got.x, want.x)
    assert got.fitness == want.fitness and got.evaluations == want.evaluations == 333
    cols = [c for c in want.history.columns if c not in ("elapsed",)]
    assert got.history.select(cols).equals(want.history.select(cols))
    assert got.settings == want.settings
    # The last batch is cut to the budget.
    assert got.iterations == want.iterations


@pytest.mark.parametrize("algorithm", g.optim.ALGORITHMS)
@pytest.mark.parametrize("asked", [False, True])
def test_a_saved_search_goes_on_as_the_unsaved_one(algorithm, asked):
    kw = dict(iterations=12, seed=3, population=10)
    whole = _drive(g.optim.AskTell(BOUNDS, algorithm, **kw)).result
    for at in (1, 6):
        es = _drive(g.optim.AskTell(BOUNDS, algorithm, **kw), stop_after=at)
        X = es.ask() if asked else None  # a batch asked and not told
        back = g.optim.AskTell.from_json(es.to_json())
        if asked:
            np.testing.assert_array_equal(back.ask(), X)
        got = _drive(back).result
        np.testing.assert_array_equal(got.x, whole.x)
        assert got.fitness == whole.fitness and got.evaluations == whole.evaluations
        assert got.history["best"].to_list() == whole.history["best"].to_list()
        assert got.settings == whole.settings
    # Pickling and deep copies go through the same state.
    es = _drive(g.optim.AskTell(BOUNDS, algorithm, **kw), stop_after=4)
    twin = pickle.loads(pickle.dumps(es))
    assert _drive(twin).result.fitness == _drive(copy.deepcopy(es)).result.fitness
    assert twin.result.fitness == whole.fitness


def test_the_saved_state_keeps_the_clock_and_is_checked_as_a_checkpoint():
    es = g.optim.AskTell(BOUNDS, "gwo", iterations=50, population=6, seed=2)
    _drive(es, stop_after=2)
    time.sleep(0.2)
    X = es.ask()
    es.tell(X, rastrigin(X))
    back = g.optim.AskTell.from_json(es.to_json())
    assert back.result.elapsed >= 0.2
    state = json.loads(es.to_json())
    for key, bad in [("elapsed_before", -1.0), ("elapsed_before", 1e300), ("dim", 7)]:
        tampered = dict(state, **{key: bad})
        with pytest.raises(g.GantryError, match="checkpoint"):
            g.optim.AskTell.from_json(json.dumps(tampered))
    with pytest.raises(g.GantryError, match="checkpoint"):
        g.optim.AskTell.from_json("{}")


def test_asked_twice_it_gives_the_same_batch_and_nan_counts_as_infinity():
    es = g.optim.AskTell(BOUNDS, "gwo", iterations=3, population=6, seed=1)
    X = es.ask()
    np.testing.assert_array_equal(X, es.ask())
    es.tell(X, [np.nan] * len(X))
    assert es.result.history["best"][0] == np.inf
    assert "running" in repr(es)


def test_misuse_is_refused_by_name():
    es = g.optim.AskTell(BOUNDS, "de", max_evaluations=20, population=8, seed=0)
    with pytest.raises(RuntimeError, match="tell: nothing asked"):
        es.tell(np.zeros((8, 5)), np.zeros(8))
    X = es.ask()
    with pytest.raises(g.ParamsError, match="solutions: must be the batch the last ask"):
        es.tell(X + 1.0, rastrigin(X))
    with pytest.raises(g.ParamsError, match=r"solutions: .*shape \(8, 5\); got shape \(3, 5\)"):
        es.tell(X[:3], rastrigin(X[:3]))
    with pytest.raises(g.ParamsError, match="solutions: must be the batch"):
        es.tell([[1.0, 2.0], [3.0]], rastrigin(X))
    for bad, match in [
        ([1.0, 2.0, 3.0], r"values: expected shape \(8,\), one per row asked, got shape \(3,\)"),
        (np.zeros((2, 4)), r"values: expected shape \(8,\).*got shape \(2, 4\)"),
        (None, "values: must be real numbers"),
        (["1"] * 8, "values: must be real numbers"),
        ([10**400] * 8, "values: must be real numbers"),
        (np.ones(8) + 1j, "values: must be real numbers"),
    ]:
        with pytest.raises(g.ParamsError, match=match):
            es.tell(X, bad)
    es.tell(X, rastrigin(X))  # still pending after the refusals
    _drive(es)
    assert es.stop() == "max_evaluations" and es.result.evaluations == 20
    with pytest.raises(RuntimeError, match=r"ask: the run has stopped \(max_evaluations\)"):
        es.ask()
    for bad_alg in ("nope", None, 3):
        with pytest.raises(g.ConfigError, match="algorithm: unknown algorithm"):
            g.optim.AskTell(BOUNDS, bad_alg, iterations=2)
    with pytest.raises(g.ParamsError, match="bounds: expected one"):
        g.optim.AskTell([1.0, 2.0], "pso", iterations=2)
    with pytest.raises(g.ParamsError, match=r"bounds: dimension 0: each bound must be within"):
        g.optim.AskTell([(-1e308, 1e308)], "pso", iterations=2)
    with pytest.raises(g.ConfigError, match="population"):
        g.optim.AskTell(BOUNDS, "pso", iterations=2, population=0)
    # optimize refuses the same box (the core's check) rather than search
    # with infinite points.
    with pytest.raises(g.ParamsError, match="each bound must be within"):
        g.optimize(rastrigin, [(-1e308, 1e308)] * 2, "gwo", iterations=2)
