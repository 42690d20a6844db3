"""The optimisers against independent references at equal budgets: DE
against scipy's ``differential_evolution``, CMA-ES against pycma (``cma`` on
PyPI), and the paper's four against numpy implementations written from the
original papers (``benches/references.py``).

The functions are shifted (optimum off the centre and off zero) in
[-5, 5]^18. Thresholds are stated factors on the reference's median over
seeds, from ``python benches/optimisers.py`` (15 seeds, 3 000 evaluations:
CMA-ES / pycma median ratio 1.84 on the sphere, 1.04 on Rosenbrock, 1.28 on
Rastrigin; DE / scipy 0.86, 1.3, 1.01, none significant by Mann-Whitney)."""

from __future__ import annotations

import sys
from pathlib import Path

import gantry_rs as g
import numpy as np
import pytest

# The references and functions benches/optimisers.py uses.
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benches"))
from references import NUMPY_REFERENCES, objective, pycma, scipy_de  # noqa: E402

sys.path.pop(0)

DIM = 18
rastrigin = objective("rastrigin", DIM)
BOUNDS = [(-5.0, 5.0)] * DIM
SEEDS = range(7)


@pytest.mark.parametrize("name,factor", [("sphere", 10.0), ("rosenbrock", 2.0), ("rastrigin", 2.0)])
def test_cmaes_within_a_stated_factor_of_pycma(name, factor):
    fn = objective(name, DIM)
    budget = 2000
    ours = [g.optimize(fn, BOUNDS, "cmaes", max_evaluations=budget, seed=s) for s in SEEDS]
    assert all(r.nfev == budget for r in ours)
    mine = np.median([r.fun for r in ours])
    ref = np.median([pycma(fn, DIM, budget, s) for s in SEEDS])
    assert mine <= factor * ref, (mine, ref)


@pytest.mark.parametrize("name", ["sphere", "rosenbrock", "rastrigin"])
def test_de_within_a_factor_of_scipy(name):
    fn = objective(name, DIM)
    budget = 2000
    mine, ref = [], []
    for s in SEEDS:
        mine.append(g.optimize(fn, BOUNDS, "de", max_evaluations=budget, seed=s).fun)
        ref.append(scipy_de(fn, DIM, budget, s))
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


@pytest.mark.parametrize("algorithm", ["pso", "iwo", "gwo", "bbo"])
@pytest.mark.parametrize("name", ["rosenbrock", "rastrigin"])
def test_the_papers_four_match_numpy_references(algorithm, name):
    """Medians over 7 seeds at 2 000 evaluations within a factor of 2.5 either
    way (measured: 0.70 to 1.77; at 3 000 evaluations and 15 seeds 0.83 to
    1.62 with no difference Mann-Whitney finds at 60 seeds)."""
    fn, ref = objective(name, DIM), NUMPY_REFERENCES[algorithm]
    budget = 2000
    ours = [
        g.optimize(fn, BOUNDS, algorithm, max_evaluations=budget, seed=s).fitness for s in SEEDS
    ]
    theirs = [ref(fn, dim=DIM, budget=budget, seed=s) for s in SEEDS]
    ratio = np.median(ours) / np.median(theirs)
    assert 1 / 2.5 < ratio < 2.5, (algorithm, name, ratio)
