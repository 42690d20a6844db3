"""The ask/tell handle (pycma's shape) over the core's one run: the same
search as ``optimize`` bit for bit, saved and restored mid-run, and its
misuse refused by name."""

import json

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


def test_a_saved_search_goes_on_as_the_unsaved_one():
    kw = dict(iterations=15, seed=3, population=10)
    whole = _drive(g.optim.AskTell(BOUNDS, "pso", **kw)).result
    es = _drive(g.optim.AskTell(BOUNDS, "pso", **kw), stop_after=6)
    es.ask()  # a batch asked and not told is part of the state
    text = es.to_json()
    json.loads(text)
    back = g.optim.AskTell.from_json(text)
    X = back.ask()
    np.testing.assert_array_equal(X, es.ask())
    back.tell(X, rastrigin(X))
    got = _drive(back).result
    np.testing.assert_array_equal(got.x, whole.x)
    assert got.fitness == whole.fitness and got.evaluations == whole.evaluations
    assert got.history["best"].to_list() == whole.history["best"].to_list()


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
    with pytest.raises(ValueError, match="values: expected 8 .one per row asked., got 3"):
        es.tell(X, [1.0, 2.0, 3.0])
    with pytest.raises(g.ParamsError, match="values: must be numbers"):
        es.tell(X, ["a"] * 8)
    es.tell(X, rastrigin(X))  # still pending after the refusals
    _drive(es)
    assert es.stop() == "max_evaluations" and es.result.evaluations == 20
    with pytest.raises(RuntimeError, match=r"ask: the run has stopped \(max_evaluations\)"):
        es.ask()
    with pytest.raises(ValueError, match="state: not an AskTell state"):
        g.optim.AskTell.from_json("{}")
    with pytest.raises(g.ConfigError, match="algorithm: unknown algorithm 'nope'"):
        g.optim.AskTell(BOUNDS, "nope", iterations=2)
    with pytest.raises(g.ParamsError, match="bounds: expected one"):
        g.optim.AskTell([1.0, 2.0], "pso", iterations=2)
    with pytest.raises(g.ConfigError, match="population"):
        g.optim.AskTell(BOUNDS, "pso", iterations=2, population=0)
