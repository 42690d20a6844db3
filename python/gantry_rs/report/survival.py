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
    plants, contours)``; a picklable top-level function for a worker."""
    alg, v, toml, n, contours = job
    cfg = SimConfig.from_toml(toml)
    r = robustness(
        v, cfg, contours=list(contours), n=n, gain=SPREAD, poles=SPREAD, seed=SEED, progress=False
    )
    return {"algorithm": alg, **r.summary.row(0, named=True)}


def held_out_sentence(df: pl.DataFrame) -> str:
    """The verdict's sentence: how the best controllers fare off the
    nominal plant."""
    chat = df["chattered"].to_list()
    runs = int(df["runs"][0])
    worst = df["ate_worst"].to_list()
    lo, hi = min(chat), max(chat)
    span = f"{lo}" if lo == hi else f"{lo} to {hi}"
    return (
        f"On {int(df['plants'][0])} held-out plants (each model's gain and poles within "
        f"{100 * SPREAD:.0f} %, seed {SEED}), the best controllers chatter on {span} of their "
        f"{runs} runs, with a worst ATE of {min(worst):.1f} to {max(worst):.1f} µm "
        "(which gains survive)."
    )
