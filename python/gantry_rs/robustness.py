"""Held-out robustness: a controller on plants it was not tuned on.

:func:`perturbed_plants` draws a seeded set of plants around a config's
(each model's gain and poles scaled by factors drawn in a relative spread,
docs/robustness.md); :func:`robustness` runs a controller on every plant
and contour of a set and gives each run's metrics and their summary: mean,
95th percentile and worst ATE, worst synchronisation error and RMS du, and
how many runs diverged or chattered.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any, List, Mapping, Optional, Sequence, Union

import numpy as np
import polars as pl

from . import _core
from .config import Plant, SimConfig, resolve_config
from .contours import CONTOUR_NAMES
from .results import ParamsLike, evaluate

__all__ = ["perturbed_plants", "robustness", "Robustness"]


def perturbed_plants(
    config: Union[SimConfig, Mapping[str, Any], None] = None,
    n: int = 20,
    gain: float = 0.2,
    poles: float = 0.2,
    seed: int = 0,
) -> List[Plant]:
    """``n`` plants around ``config``'s: each of the five models' numerator
    (its gain) times a factor drawn uniformly in ``[1 - gain, 1 + gain]``
    and every pole times one in ``[1 - poles, 1 + poles]``, drawn per model
    and per plant from ``seed`` (a larger set begins with a smaller one of
    the same seed). A model that is zero stays zero."""
    cfg = resolve_config(config)
    for name, v in (("n", n), ("seed", seed)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
            raise _core.PlantError(f"{name}: must be a whole number >= 0, got {v!r}")
    for name, v in (("gain", gain), ("poles", poles)):
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
            raise _core.PlantError(f"{name}: must be a number, got {v!r}")
    texts = _core.perturbed_plants(cfg._sim, int(n), float(gain), float(poles), int(seed))  # type: ignore[attr-defined]
    return [
        Plant(**{k: (tuple(m["num"]), tuple(m["den"])) for k, m in json.loads(t).items()})
        for t in texts
    ]


@dataclass(frozen=True)
class Robustness:
    """What :func:`robustness` measured."""

    #: One row per plant and contour: ``plant`` (its index in the set),
    #: ``contour``, ``ate``, ``itae``, ``max_sync``, ``du_rms_max`` (the
    #: worst axis, V/sample), ``saturation_fraction``, ``diverged``,
    #: ``chatter``.
    runs: pl.DataFrame
    #: One row: ``plants``, ``runs``, ``ate_mean``, ``ate_p95``, ``ate_worst``,
    #: ``max_sync_worst``, ``du_rms_worst``, ``diverged``, ``chattered``.
    summary: pl.DataFrame

    def __repr__(self) -> str:
        s = self.summary.row(0, named=True)
        return (
            f"Robustness({s['plants']} plants x {s['runs'] // max(s['plants'], 1)} contours: "
            f"ATE mean {s['ate_mean']:.3g} / p95 {s['ate_p95']:.3g} / "
            f"worst {s['ate_worst']:.3g} um, "
            f"worst sync {s['max_sync_worst']:.3g} um, worst RMS du {s['du_rms_worst']:.3g} "
            f"V/sample, {s['diverged']} diverged, {s['chattered']} chattered)"
        )


def robustness(
    params: ParamsLike,
    config: Union[SimConfig, Mapping[str, Any], None] = None,
    plants: Optional[Sequence[Plant]] = None,
    contours: Sequence[str] = CONTOUR_NAMES,
    n: int = 20,
    gain: float = 0.2,
    poles: float = 0.2,
    seed: int = 0,
) -> Robustness:
    """``params`` under ``config`` on every plant of ``plants`` (by default
    :func:`perturbed_plants` of ``config`` with ``n``, ``gain``, ``poles``
    and ``seed``) and every contour, everything else in ``config`` (the
    realism options included) as it is."""
    cfg = resolve_config(config)
    if plants is None:
        plants = perturbed_plants(cfg, n, gain, poles, seed)
    plants = list(plants)
    if not plants:
        raise _core.PlantError("plants: need at least one plant")
    frames = []
    for k, plant in enumerate(plants):
        if not isinstance(plant, Plant):
            raise TypeError(f"plants[{k}]: need a Plant, got {type(plant).__name__}")
        df = evaluate(params, list(contours), cfg.replace(plant=plant))
        assert isinstance(df, pl.DataFrame)
        frames.append(
            df.filter(pl.col("contour") != "average").select(
                pl.lit(k).alias("plant"),
                "contour",
                "ate",
                "itae",
                "max_sync",
                pl.max_horizontal("du_rms_x", "du_rms_ym", "du_rms_ys").alias("du_rms_max"),
                "saturation_fraction",
                "diverged",
                "chatter",
            )
        )
    runs = pl.concat(frames)
    ate = runs["ate"].to_numpy()
    summary = pl.DataFrame(
        {
            "plants": [len(plants)],
            "runs": [runs.height],
            "ate_mean": [float(np.mean(ate))],
            "ate_p95": [float(np.percentile(ate, 95))],
            "ate_worst": [float(np.max(ate))],
            "max_sync_worst": [float(runs["max_sync"].max())],  # type: ignore[arg-type]
            "du_rms_worst": [float(runs["du_rms_max"].max())],  # type: ignore[arg-type]
            "diverged": [int(runs["diverged"].sum())],
            "chattered": [int(runs["chatter"].sum())],
        }
    )
    return Robustness(runs, summary)
