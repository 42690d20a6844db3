"""Statistics over a study's runs: per-algorithm summaries, pairwise
rank-sum tests and the Friedman test over the seeds."""

from __future__ import annotations

from typing import Any, Dict, List, Optional, Sequence

import numpy as np
import polars as pl

from .execution import RunResult


def summary_statistics(
    results: Sequence[RunResult], fr: Optional[Dict[str, Any]] = None
) -> pl.DataFrame:
    """Per algorithm: runs, median, q1, q3, iqr, best, worst final fitness,
    and the mean Friedman rank over the seeds every algorithm finished
    (``fr``: :func:`friedman`'s result, when the caller already has it)."""
    df = pl.DataFrame(
        {
            "algorithm": [r.algorithm for r in results],
            "seed": [r.seed for r in results],
            "fitness": [r.fitness for r in results],
        }
    )
    ranks = (fr if fr is not None else friedman(results))["mean_rank"]
    rows = []
    for a in dict.fromkeys(r.algorithm for r in results):
        f = df.filter(pl.col("algorithm") == a)["fitness"].to_numpy()
        q1, med, q3 = np.percentile(f, [25, 50, 75])
        rows.append(
            {
                "algorithm": a,
                "runs": len(f),
                "median": float(med),
                "q1": float(q1),
                "q3": float(q3),
                "iqr": float(q3 - q1),
                "best": float(f.min()),
                "worst": float(f.max()),
                "mean_rank": ranks.get(a, float("nan")),
            }
        )
    return pl.DataFrame(rows)


def _by_algorithm(results: Sequence[RunResult]) -> Dict[str, Dict[int, float]]:
    out: Dict[str, Dict[int, float]] = {}
    for r in results:
        out.setdefault(r.algorithm, {})[r.seed] = r.fitness
    return out


def pairwise_ranksums(results: Sequence[RunResult]) -> pl.DataFrame:
    """Two-sided Wilcoxon rank-sum p-values between every pair of algorithms
    (scipy.stats.ranksums); NaN on the diagonal."""
    from scipy import stats

    by = _by_algorithm(results)
    algs = list(by)
    cols: Dict[str, List[float]] = {"algorithm": algs}  # type: ignore[dict-item]
    for b in algs:
        col = []
        for a in algs:
            if a == b:
                col.append(float("nan"))
            else:
                col.append(float(stats.ranksums(list(by[a].values()), list(by[b].values())).pvalue))
        cols[b] = col
    return pl.DataFrame(cols)


def average_ranks(values: Sequence[float]) -> np.ndarray:
    """Ranks 1..n of ``values`` (1 = smallest), ties given the mean of the
    ranks they span: ``scipy.stats.rankdata``'s default, without importing
    scipy.stats (about a second), which the one-seed study does not need.
    A NaN makes every rank NaN, as there."""
    v = np.asarray(values, dtype=float)
    if v.ndim != 1:
        raise ValueError(f"values: need a 1-D sequence, got shape {v.shape}")
    if np.isnan(v).any():
        return np.full(len(v), np.nan)
    order = np.argsort(v, kind="stable")
    s = v[order]
    # Each run of equal values gets the mean of its positions' ranks.
    starts = np.flatnonzero(np.r_[True, s[1:] != s[:-1]])
    ends = np.r_[starts[1:], len(s)]
    mean = (starts + 1 + ends) / 2.0  # the mean of ranks starts+1 .. ends
    out = np.empty(len(v))
    out[order] = np.repeat(mean, ends - starts)
    return out


def friedman(results: Sequence[RunResult]) -> Dict[str, Any]:
    """Friedman test over the seeds that every algorithm finished: mean rank
    per algorithm (1 = best), the statistic and p-value (None with fewer than
    three algorithms or two seeds)."""
    by = _by_algorithm(results)
    algs = list(by)
    common = sorted(set.intersection(*(set(v) for v in by.values()))) if by else []
    if not common:
        return {"mean_rank": {}, "statistic": None, "pvalue": None, "seeds": 0}
    table = np.array([[by[a][s] for a in algs] for s in common])
    ranks = np.array([average_ranks(row) for row in table])
    mean_rank = {a: float(ranks[:, i].mean()) for i, a in enumerate(algs)}
    stat = p = None
    if len(algs) >= 3 and len(common) >= 2:
        from scipy import stats

        res = stats.friedmanchisquare(*[table[:, i] for i in range(len(algs))])
        stat, p = float(res.statistic), float(res.pvalue)
    return {"mean_rank": mean_rank, "statistic": stat, "pvalue": p, "seeds": len(common)}
