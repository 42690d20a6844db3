"""IWO's seed rules and BBO's elitism modes on the gantry at the paper's
budget (6 030 evaluations, population 30, the study's common start per
seed, the default SimConfig): median and quartiles of the tuned fitness
over seeds, and a Mann-Whitney U test per pair.

    python benches/gantry_variants.py [SEEDS]     (10 seeds: about 5 minutes)
"""

import sys
import time

import gantry_rs as g
import numpy as np
from gantry_rs.study import initial_population
from scipy.stats import mannwhitneyu

VARIANTS = {
    "iwo": ("iwo", {}),
    "iwo[rank]": ("iwo", {"seed_rule": "rank"}),
    "bbo": ("bbo", {}),
    "bbo[simon-code]": ("bbo", {"elitism": "simon-code"}),
}


def main() -> None:
    seeds = range(int(sys.argv[1]) if len(sys.argv) > 1 else 10)
    out = {}
    t0 = time.time()
    for key, (a, st) in VARIANTS.items():
        out[key] = [
            g.tune(
                a,
                population=30,
                seed=s,
                max_evaluations=6030,
                initial=initial_population(s, 30),
                **st,
            ).fitness
            for s in seeds
        ]
        q1, med, q3 = np.percentile(out[key], [25, 50, 75])
        print(f"{key}: median {med:.1f} [{q1:.1f}, {q3:.1f}] ({time.time() - t0:.0f} s)")
    for a, b in (("iwo", "iwo[rank]"), ("bbo", "bbo[simon-code]")):
        print(f"{a} vs {b}: Mann-Whitney p = {mannwhitneyu(out[a], out[b]).pvalue:.3g}")


if __name__ == "__main__":
    main()
