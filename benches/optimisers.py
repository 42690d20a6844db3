"""All six optimisers at one evaluation budget on shifted benchmark
functions, beside independent references: pycma (``pip install cma``) for
CMA-ES, scipy's ``differential_evolution`` for DE, and numpy
implementations of PSO, IWO, GWO and BBO written from the original papers;
the functions and every reference are in ``benches/references.py``.

    python benches/optimisers.py [--seeds 15] [--budget 3000] [--dim 18]

Each function is shifted so its optimum sits off the centre and off zero
(``o_i = -3.5 + 7 i / (dim - 1)`` scaled by 0.8) in the box [-5, 5]^dim.
Every gantry_rs run gets only ``max_evaluations`` (its schedules end at the
budget) and the default settings of its algorithm; pycma runs with its
defaults (active CMA, ``BoundTransform``), ``x0`` uniform in the box,
``sigma0`` 0.3 of the range, ``maxfevals`` the budget; scipy's DE with
rand/1/bin, F = 0.5, CR = 0.9, a population of 30 (uniform ``init``),
``updating="deferred"`` and no polishing, for ``budget / 30 - 1``
generations. Prints the median and quartiles of the final best per
algorithm (``--variants``: also the non-default settings of IWO, BBO, DE
and CMA-ES), and a Mann-Whitney U test of gantry_rs's CMA-ES and DE against
their references.
"""

from __future__ import annotations

import argparse
import time

import gantry_rs as g
import numpy as np
from references import NUMPY_REFERENCES, objective, pycma, scipy_de  # benches/, this directory

#: Settings other than the defaults, measured with ``--variants``.
VARIANTS = {
    "iwo[rank]": ("iwo", {"seed_rule": "rank"}),
    "bbo[simon-code]": ("bbo", {"elitism": "simon-code"}),
    "de[current-to-best]": ("de", {"strategy": "current-to-best/1/bin"}),
    "de[jde]": ("de", {"jde": True}),
    "cmaes[penalty]": ("cmaes", {"bound_handling": "penalty"}),
    "cmaes[ipop]": ("cmaes", {"ipop": True}),
}


def ours(alg: str, fn, dim: int, budget: int, seed: int, **settings) -> float:
    bounds = [(-5.0, 5.0)] * dim
    return g.optimize(fn, bounds, alg, max_evaluations=budget, seed=seed, **settings).fitness


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=15)
    ap.add_argument("--budget", type=int, default=3000)
    ap.add_argument("--dim", type=int, default=18)
    ap.add_argument("--functions", default="sphere,rosenbrock,rastrigin")
    ap.add_argument("--variants", action="store_true", help="also the non-default settings")
    args = ap.parse_args()
    from scipy.stats import mannwhitneyu

    runners = {a: (lambda fn, a=a, **k: ours(a, fn, **k)) for a in g.optim.ALGORITHMS}
    if args.variants:
        for key, (a, st) in VARIANTS.items():
            runners[key] = lambda fn, a=a, st=st, **k: ours(a, fn, **k, **st)
    runners["pycma"] = lambda fn, **k: pycma(fn, **k)
    runners["scipy-de"] = lambda fn, **k: scipy_de(fn, **k)
    for a, ref in NUMPY_REFERENCES.items():
        runners[f"numpy-{a}"] = lambda fn, ref=ref, **k: ref(fn, **k)
    print(
        f"{args.dim}-D, box [-5, 5], {args.budget} evaluations, {args.seeds} seeds; "
        "final best: median [quartiles]"
    )
    print(f"| function | {' | '.join(runners)} |")
    print(f"|---|{'---|' * len(runners)}")
    for name in args.functions.split(","):
        fn = objective(name, args.dim)
        finals = {}
        t0 = time.perf_counter()
        for key, run in runners.items():
            finals[key] = np.array(
                [run(fn, dim=args.dim, budget=args.budget, seed=s) for s in range(args.seeds)]
            )
        cells = []
        for key in runners:
            q1, med, q3 = np.percentile(finals[key], [25, 50, 75])
            cells.append(f"{med:.3g} [{q1:.3g}, {q3:.3g}]")
        print(f"| {name} | {' | '.join(cells)} |")
        pairs = [("cmaes", "pycma"), ("de", "scipy-de")]
        pairs += [(a, f"numpy-{a}") for a in NUMPY_REFERENCES]
        for a, ref in pairs:
            p = mannwhitneyu(finals[a], finals[ref]).pvalue
            ratio = np.median(finals[a]) / np.median(finals[ref])
            print(
                f"|   {name}: {a} / {ref} median ratio {ratio:.3g}, Mann-Whitney p = {p:.3g} "
                f"({time.perf_counter() - t0:.0f} s) |"
            )


if __name__ == "__main__":
    main()
