"""The optimisers against independent references at equal budgets: DE
against scipy's ``differential_evolution``, CMA-ES against pycma (``cma`` on
PyPI), and the paper's four against numpy implementations written from the
original papers (``benches/numpy_references.py``).

The functions are shifted (optimum off the centre and off zero) in
[-5, 5]^18. Thresholds are stated factors on the reference's median over
seeds, from ``python benches/optimisers.py`` (15 seeds, 3 000 evaluations:
CMA-ES / pycma median ratio 1.84 on the sphere, 1.04 on Rosenbrock, 1.28 on
Rastrigin; DE / scipy 0.86, 1.3, 1.01, none significant by Mann-Whitney)."""

from __future__ import annotations

import cma
import gantry_rs as g
import numpy as np
import pytest
from scipy.optimize import differential_evolution

DIM = 18
SHIFT = 0.8 * (-3.5 + 7.0 * np.arange(DIM) / (DIM - 1))


def sphere(x):
    z = np.atleast_2d(x) - SHIFT
    return np.sum(z * z, axis=1)


def rosenbrock(x):
    z = np.atleast_2d(x) - SHIFT + 1.0
    return np.sum(100.0 * (z[:, 1:] - z[:, :-1] ** 2) ** 2 + (1.0 - z[:, :-1]) ** 2, axis=1)


def rastrigin(x):
    z = np.atleast_2d(x) - SHIFT
    return 10.0 * DIM + np.sum(z * z - 10.0 * np.cos(2 * np.pi * z), axis=1)


BOUNDS = [(-5.0, 5.0)] * DIM
SEEDS = range(7)


def pycma_best(fn, budget, seed):
    x0 = np.random.default_rng(seed).uniform(-5, 5, DIM)
    es = cma.CMAEvolutionStrategy(
        x0, 3.0, {"bounds": [-5, 5], "maxfevals": budget, "seed": seed + 1, "verbose": -9}
    )
    best = np.inf
    while not es.stop() and es.countevals < budget:
        xs = es.ask()
        f = fn(np.asarray(xs))
        best = min(best, float(f.min()))
        es.tell(xs, list(f))
    return best


@pytest.mark.parametrize(
    "fn,factor", [(sphere, 10.0), (rosenbrock, 2.0), (rastrigin, 2.0)], ids=lambda v: str(v)
)
def test_cmaes_within_a_stated_factor_of_pycma(fn, factor):
    budget = 2000
    ours = [g.optimize(fn, BOUNDS, "cmaes", max_evaluations=budget, seed=s) for s in SEEDS]
    assert all(r.nfev == budget for r in ours)
    mine = np.median([r.fun for r in ours])
    ref = np.median([pycma_best(fn, budget, s) for s in SEEDS])
    assert mine <= factor * ref, (mine, ref)


@pytest.mark.parametrize("fn", [sphere, rosenbrock, rastrigin], ids=lambda f: f.__name__)
def test_de_within_a_factor_of_scipy(fn):
    budget = 2000
    mine, ref = [], []
    for s in SEEDS:
        mine.append(g.optimize(fn, BOUNDS, "de", max_evaluations=budget, seed=s).fun)
        init = np.random.default_rng(s).uniform(-5, 5, (30, DIM))
        r = differential_evolution(
            lambda x: float(fn(x)[0]),
            BOUNDS,
            strategy="rand1bin",
            mutation=0.5,
            recombination=0.9,
            init=init,
            maxiter=budget // 30 - 1,
            tol=0,
            atol=0,
            polish=False,
            updating="deferred",
            rng=s,
        )
        ref.append(r.fun)
    assert np.median(mine) <= 2.0 * np.median(ref), (np.median(mine), np.median(ref))


def test_yardsticks_are_deterministic_and_keep_to_the_box():
    for alg, settings in [
        ("cmaes", {}),
        ("cmaes", {"bound_handling": "penalty"}),
        ("cmaes", {"ipop": True, "population": 6}),
        ("de", {"jde": True}),
        ("de", {"strategy": "current-to-best/1/bin"}),
    ]:
        seen = []

        def f(x, seen=seen):
            seen.append(x.copy())
            return rastrigin(x)

        a = g.optimize(f, BOUNDS, alg, max_evaluations=900, seed=3, **settings)
        b = g.optimize(rastrigin, BOUNDS, alg, max_evaluations=900, seed=3, **settings)
        assert a.fun == b.fun and np.array_equal(a.x, b.x), (alg, settings)
        xs = np.concatenate(seen)
        assert xs.shape[0] == 900 and xs.min() >= -5.0 and xs.max() <= 5.0
        assert rastrigin(a.x)[0] == a.fun


def test_ipop_restarts_double_the_population():
    # On the sphere CMA-ES converges to its tolerances within the budget, so
    # IPOP restarts it: later generations are larger than the first.
    sizes = []

    def f(x):
        sizes.append(len(x))
        return np.sum((x - 0.3) ** 2, axis=1)

    g.optimize(f, [(-5.0, 5.0)] * 4, "cmaes", max_evaluations=20_000, seed=1, ipop=True)
    assert sizes[0] == 8  # 4 + floor(3 ln 4)
    assert max(sizes) >= 16 and all(s in (8, 16, 32, 64, 128, 256) for s in sizes[:-1])


def _numpy_references():
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benches"))
    try:
        from numpy_references import NUMPY_REFERENCES
    finally:
        sys.path.pop(0)
    return NUMPY_REFERENCES


@pytest.mark.parametrize("algorithm", ["pso", "iwo", "gwo", "bbo"])
@pytest.mark.parametrize("fn", [rosenbrock, rastrigin], ids=lambda f: f.__name__)
def test_the_papers_four_match_numpy_references(algorithm, fn):
    """Medians over 7 seeds at 2 000 evaluations within a factor of 2.5 either
    way (measured: 0.70 to 1.77; at 3 000 evaluations and 15 seeds 0.83 to
    1.62 with no difference Mann-Whitney finds at 60 seeds)."""
    ref = _numpy_references()[algorithm]
    budget = 2000
    ours = [
        g.optimize(fn, BOUNDS, algorithm, max_evaluations=budget, seed=s).fitness for s in SEEDS
    ]
    theirs = [ref(fn, dim=DIM, budget=budget, seed=s) for s in SEEDS]
    ratio = np.median(ours) / np.median(theirs)
    assert 1 / 2.5 < ratio < 2.5, (algorithm, fn.__name__, ratio)
