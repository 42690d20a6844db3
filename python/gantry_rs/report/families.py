"""The controller families at equal budgets: the FOFPID against the
baseline laws (docs/controllers.md), each tuned by the same optimisers with
the same budgets and seeds (each seed's starting draw mapped onto the
law's boxes), in one table."""

from __future__ import annotations

from typing import Any, Dict, List, Sequence, Tuple

import numpy as np
import polars as pl

from ..config import SimConfig
from ..optim import split_vector
from ..results import evaluate
from ..study import RunResult
from ..study.execution import best_summary
from .tables import compared_ate, display_name

#: The families table's columns beside the law and the optimiser.
FAMILY_COLUMNS = (
    "runs",
    "fitness_median",
    "fitness_ratio",
    "ranksum_p",
    "ate_compared",
    "max_sync",
    "du_rms_worst",
    "chattering",
)

#: How the report names each law.
LAW_NAMES = {
    "fofpid": "FOFPID",
    "pid": "PID",
    "fopid": "FOPID",
    "fuzzy-pid": "fuzzy PID",
}


def law_name(law: str) -> str:
    return LAW_NAMES.get(law, law)


def _best_metrics(r: RunResult, contours: Sequence[str], cfg: SimConfig) -> Dict[str, Any]:
    """Of a run's best gains (:func:`best_summary`): the run's own, or
    computed again for a run stored without it."""
    if r.summary is not None:
        return r.summary
    gains, run_cfg = split_vector(r.best, cfg.replace(controller=r.controller))
    return best_summary(evaluate(gains, list(contours), run_cfg))


def families_table(
    results: Sequence[RunResult], contours: Sequence[str], config: SimConfig
) -> pl.DataFrame:
    """One row per (law, optimiser): the runs (seeds) finished, the median
    fitness over them and its ratio to the FOFPID's under the same
    optimiser, the rank-sum p-value of the law's fitnesses against the
    FOFPID's (two-sided; null under one seed, and for the FOFPID itself),
    and of the runs' best gains the mean ATE, the largest sync error, the
    worst axis's RMS du (V/sample) and how many chatter."""
    by: Dict[Tuple[str, str], List[RunResult]] = {}
    for r in results:
        by.setdefault((r.controller, r.algorithm), []).append(r)
    laws = list(dict.fromkeys(r.controller for r in results))
    laws.sort(key=lambda law: (law != "fofpid", list(LAW_NAMES).index(law)))
    algs = list(dict.fromkeys(r.algorithm for r in results))
    rows = []
    for law in laws:
        for alg in algs:
            runs = by.get((law, alg), [])
            if not runs:
                continue
            fit = np.array([r.fitness for r in runs])
            ref = np.array([r.fitness for r in by.get(("fofpid", alg), [])])
            m = [_best_metrics(r, contours, config) for r in runs]
            metric = compared_ate(config)
            p = None
            if law != "fofpid" and len(fit) >= 2 and len(ref) >= 2:
                from scipy import stats

                p = float(stats.ranksums(fit, ref).pvalue)
            rows.append(
                {
                    "controller": law_name(law),
                    "algorithm": display_name(alg),
                    "runs": len(runs),
                    "fitness_median": float(np.median(fit)),
                    "fitness_ratio": float(np.median(fit) / np.median(ref)) if len(ref) else None,
                    "ranksum_p": p,
                    "ate_compared": float(np.mean([x[metric] for x in m])),
                    "max_sync": float(max(x["max_sync"] for x in m)),
                    "du_rms_worst": float(max(x["du_rms_worst"] for x in m)),
                    "chattering": sum(x["chatter"] for x in m),
                }
            )
    # Every column but the counts is a float (a null one too).
    floats = [c for c in FAMILY_COLUMNS if c not in ("runs", "chattering")]
    return pl.DataFrame(rows, schema_overrides={c: pl.Float64 for c in floats})


def families_sentence(df: pl.DataFrame) -> str:
    """The verdict's sentence on the families: per baseline, the range of
    its median fitness over the FOFPID's (per optimiser), and under how
    many optimisers the FOFPID's is the lower."""
    parts = []
    for law in df["controller"].unique(maintain_order=True).to_list():
        if law == "FOFPID":
            continue
        ratios = df.filter(pl.col("controller") == law)["fitness_ratio"].drop_nulls().to_list()
        if not ratios:
            continue
        lo, hi = min(ratios), max(ratios)
        wins = sum(r > 1.0 for r in ratios)
        span = f"{lo:.2f}" if f"{lo:.2f}" == f"{hi:.2f}" else f"{lo:.2f} to {hi:.2f}"
        parts.append(
            f"the {law}'s median fitness is {span} times the FOFPID's (the FOFPID's lower "
            f"under {wins} of {len(ratios)} optimisers)"
        )
    if not parts:
        return ""
    return (
        "Against the baselines at equal budgets and seeds: "
        + "; ".join(parts)
        + " (the controller families table)."
    )
