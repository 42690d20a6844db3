"""Which gains survive: each algorithm's best controller on a held-out,
seeded set of perturbed plants (docs/robustness.md), for the report's
section of that name (on by default at :data:`PLANTS` plants;
``reproduce --held-out N`` sets how many, 0 leaves it out)."""

from __future__ import annotations

from typing import Any, Dict, List, Sequence, Tuple

import polars as pl

from ..config import SimConfig
from ..plants import robustness

#: The held-out set's relative spread in gain and poles, and its seed: the
#: set of ``benches/held_out.py`` and docs/robustness.md.
SPREAD = 0.2
SEED = 0
#: How many held-out plants the report runs each best on by default.
PLANTS = 20


def held_out_job(job: Tuple[str, List[float], str, int, Sequence[str]]) -> Dict[str, Any]:
    """One algorithm's row: ``(algorithm, best vector, its config as TOML,
    plants, contours)``; a picklable top-level function for a worker. Beside
    the held-out summary: the worst ATE over the runs that did not diverge
    (``ate_worst_not_diverged``; NaN if every run did), and the same controller's
    worst ATE and sync error on the nominal plant, to compare with."""
    alg, v, toml, n, contours = job
    cfg = SimConfig.from_toml(toml)
    names = list(contours)
    r = robustness(
        v, cfg, contours=names, n=n, gain=SPREAD, poles=SPREAD, seed=SEED, progress=False
    )
    nominal = robustness(v, cfg, plants=[cfg.plant], contours=names, progress=False)
    kept = r.runs.filter(~pl.col("diverged"))["ate"]
    return {
        "algorithm": alg,
        **r.summary.row(0, named=True),
        "ate_worst_not_diverged": float(kept.max()) if kept.len() else float("nan"),
        "ate_worst_nominal": float(nominal.summary["ate_worst"][0]),
        "max_sync_worst_nominal": float(nominal.summary["max_sync_worst"][0]),
    }


def held_out_sentence(df: pl.DataFrame) -> str:
    """The verdict's sentence: which best controllers hold up off the
    nominal plant, and how the worst ATE and sync error grow there."""
    n = int(df["plants"][0])
    runs = int(df["runs"][0])
    # Fewest diverged runs first, then the smallest worst ATE of the rest.
    rows = sorted(
        df.iter_rows(named=True),
        key=lambda r: (r["diverged"], _or_inf(r["ate_worst_not_diverged"]), r["algorithm"]),
    )

    def grows(r: Dict[str, Any], whose: str, its: str) -> str:
        held = r["ate_worst_not_diverged"]
        if held != held:  # NaN: every run diverged
            return f"{whose} runs all diverge ({runs} of {runs})"
        d = f", {r['diverged']} of {its} {runs} runs diverging" if r["diverged"] else ""
        return (
            f"{whose} worst ATE goes from {r['ate_worst_nominal']:.1f} µm on the nominal plant "
            f"to {held:.1f} µm and {its} worst sync error from "
            f"{r['max_sync_worst_nominal']:.0f} to {r['max_sync_worst']:.0f} µm{d}"
        )

    plants = f"{n} held-out plant{'' if n == 1 else 's'}"
    head = (
        f"On {plants} (each model's gain and poles within {100 * SPREAD:.0f} %, seed {SEED}; "
        "ATE here is eq. 30's tracking error, not the contour error above)"
    )
    chat = [int(c) for c in df["chattered"].to_list()]
    lo, hi = min(chat), max(chat)
    span = f"{lo}" if lo == hi else f"{lo} to {hi}"
    tail = f"; the best controllers chatter on {span} of their {runs} runs (which gains survive)."
    first, last = rows[0], rows[-1]
    if len(rows) == 1:
        return f"{head}, {grows(first, first['algorithm'] + chr(39) + 's', 'its')}{tail}"
    return (
        f"{head}, {first['algorithm']}'s gains hold up best: {grows(first, 'their', 'their')}; "
        f"at the other end {grows(last, last['algorithm'] + chr(39) + 's', 'its')}{tail}"
    )


def _or_inf(v: float) -> float:
    return float("inf") if v != v else v
