"""The benchmark functions and the independent references the optimisers
are compared with, for ``benches/optimisers.py`` and
``tests/test_yardsticks.py``: pycma (CMA-ES), scipy's
``differential_evolution`` (DE), and numpy implementations of the paper's
four (PSO, IWO, GWO, BBO) written from the original papers with the
settings docs/optimisers.md gives. Each reference minimises ``fn`` (a
function of a ``(rows, dim)`` array) in the box [-5, 5]^dim and returns the
best fitness found.
"""

from __future__ import annotations

import numpy as np


def shift(dim: int) -> np.ndarray:
    return 0.8 * (-3.5 + 7.0 * np.arange(dim) / max(dim - 1, 1))


def sphere(z: np.ndarray) -> np.ndarray:
    return np.sum(z * z, axis=-1)


def rosenbrock(z: np.ndarray) -> np.ndarray:
    z = z + 1.0  # optimum of the shifted function at the shift
    return np.sum(100.0 * (z[..., 1:] - z[..., :-1] ** 2) ** 2 + (1.0 - z[..., :-1]) ** 2, axis=-1)


def rastrigin(z: np.ndarray) -> np.ndarray:
    return 10.0 * z.shape[-1] + np.sum(z * z - 10.0 * np.cos(2 * np.pi * z), axis=-1)


FUNCTIONS = {"sphere": sphere, "rosenbrock": rosenbrock, "rastrigin": rastrigin}


def objective(name: str, dim: int):
    o = shift(dim)
    f = FUNCTIONS[name]
    return lambda x: f(np.atleast_2d(x) - o)


def pycma(fn, dim: int, budget: int, seed: int) -> float:
    import cma

    rng = np.random.default_rng(seed)
    x0 = rng.uniform(-5, 5, dim)
    es = cma.CMAEvolutionStrategy(
        x0,
        3.0,
        {"bounds": [-5, 5], "maxfevals": budget, "seed": seed + 1, "verbose": -9},
    )
    best = np.inf
    while not es.stop() and es.countevals < budget:
        xs = es.ask()
        f = fn(np.asarray(xs))
        best = min(best, float(np.min(f)))
        es.tell(xs, list(f))
    return best


def scipy_de(fn, dim: int, budget: int, seed: int) -> float:
    from scipy.optimize import differential_evolution

    rng = np.random.default_rng(seed)
    init = rng.uniform(-5, 5, (30, dim))
    r = differential_evolution(
        lambda x: float(fn(x)[0]),
        [(-5, 5)] * dim,
        strategy="rand1bin",
        mutation=0.5,
        recombination=0.9,
        init=init,
        maxiter=budget // 30 - 1,
        tol=0,
        atol=0,
        polish=False,
        updating="deferred",
        rng=seed,
    )
    return float(r.fun)


# The same budget rule as the core's: the run ends at ``budget``
# evaluations and every schedule ends there. No code is shared with it.

LO, HI = -5.0, 5.0


def np_pso(fn, dim: int, budget: int, seed: int, n=30, w=0.72, c=1.2, vmax=0.72) -> float:
    """Kennedy and Eberhart (1995), inertia weight and a velocity clamp."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(LO, HI, (n, dim))
    v = rng.uniform(-vmax, vmax, (n, dim))
    f = fn(x)
    evals = n
    pb, pf = x.copy(), f.copy()
    while evals < budget:
        g = pb[np.argmin(pf)]
        r1, r2 = rng.random((n, dim)), rng.random((n, dim))
        v = np.clip(w * v + c * r1 * (pb - x) + c * r2 * (g - x), -vmax, vmax)
        x = np.clip(x + v, LO, HI)
        m = min(n, budget - evals)
        f = np.full(n, np.inf)
        f[:m] = fn(x[:m])
        evals += m
        better = f < pf
        pb[better], pf[better] = x[better], f[better]
    return float(pf.min())


def np_gwo(fn, dim: int, budget: int, seed: int, n=30) -> float:
    """Mirjalili, Mirjalili and Lewis (2014), eq. 3.1-3.7; a from 2 towards
    0 over the moves the budget buys; the leaders are the best three found."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(LO, HI, (n, dim))
    f = fn(x)
    evals = n
    lead = [(np.inf, None)] * 3

    def update(x, f):
        nonlocal lead
        for xi, fi in zip(x, f):
            if fi < lead[0][0]:
                lead = [(fi, xi.copy()), lead[0], lead[1]]
            elif fi < lead[1][0]:
                lead = [lead[0], (fi, xi.copy()), lead[1]]
            elif fi < lead[2][0]:
                lead = [lead[0], lead[1], (fi, xi.copy())]

    update(x, f)
    moves = -(-budget // n) - 1
    for t in range(1, moves + 1):
        a = 2.0 - 2.0 * (t - 1) / moves
        xs = []
        for _, lx in lead:
            r1, r2 = rng.random((n, dim)), rng.random((n, dim))
            big_a, big_c = 2 * a * r1 - a, 2 * r2
            xs.append(lx - big_a * np.abs(big_c * lx - x))
        x = np.clip(sum(xs) / 3.0, LO, HI)
        m = min(n, budget - evals)
        f = fn(x[:m])
        evals += m
        update(x[:m], f)
    return float(lead[0][0])


def np_iwo(
    fn, dim: int, budget: int, seed: int, n0=10, pmax=30, smin=0, smax=5, expo=2, si=0.5, sf=1e-3
) -> float:
    """Mehrabian and Lucas (2006): seeds linear in fitness between the worst
    and the best plant, sigma by the fraction of the budget sown."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(LO, HI, (n0, dim))
    f = fn(x)
    evals, total = n0, budget - n0
    while evals < budget:
        fb, fw = f.min(), f.max()
        if fw > fb:
            seeds = np.floor(smin + (smax - smin) * (fw - f) / (fw - fb)).astype(int)
        else:
            seeds = np.full(len(f), smax)
        k = min(int(seeds.sum()), budget - evals)
        if k == 0:
            seeds = np.full(len(f), smax)
            k = min(int(seeds.sum()), budget - evals)
        frac = (evals - n0 + k) / total
        sigma = (1.0 - frac) ** expo * (si - sf) + sf
        parents = np.repeat(np.arange(len(f)), seeds)[:k]
        kids = np.clip(x[parents] + sigma * rng.standard_normal((k, dim)), LO, HI)
        fk = fn(kids)
        evals += k
        allx, allf = np.vstack([x, kids]), np.concatenate([f, fk])
        keep = np.argsort(allf, kind="stable")[:pmax]
        x, f = allx[keep], allf[keep]
    return float(f.min())


def np_bbo(fn, dim: int, budget: int, seed: int, n=30, mmax=0.1, elites=2) -> float:
    """Simon (2008), linear migration (I = E = 1), roulette emigration on mu,
    uniform mutation; the two elites kept unchanged and not re-evaluated."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(LO, HI, (n, dim))
    f = fn(x)
    evals = n
    order = np.argsort(f, kind="stable")
    x, f = x[order], f[order]
    k = (n - np.arange(n)) / n
    lam, mu = 1.0 - k, k
    while evals < budget:
        new = x[elites:].copy()
        for i in range(elites, n):
            for d in range(dim):
                if rng.random() < lam[i]:
                    j = rng.choice(n, p=mu / mu.sum())
                    new[i - elites, d] = x[j, d]
                if rng.random() < mmax:
                    new[i - elites, d] = rng.uniform(LO, HI)
        m = min(len(new), budget - evals)
        fn_new = np.full(len(new), np.inf)
        fn_new[:m] = fn(new[:m])
        evals += m
        allx, allf = np.vstack([x[:elites], new]), np.concatenate([f[:elites], fn_new])
        order = np.argsort(allf, kind="stable")
        x, f = allx[order], allf[order]
    return float(f[0])


NUMPY_REFERENCES = {"pso": np_pso, "iwo": np_iwo, "gwo": np_gwo, "bbo": np_bbo}
