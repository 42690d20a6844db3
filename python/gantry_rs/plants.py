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
import sys
from dataclasses import dataclass
from typing import Any, List, Mapping, Optional, Sequence, Union

import numpy as np
import polars as pl

from . import _core
from .config import Plant, PlantSet, SimConfig, resolve_config
from .contours import CONTOUR_NAMES
from .results import ParamsLike, _contours, _params_vector

__all__ = ["perturbed_plants", "robustness", "Robustness"]

#: The most plants one set holds (the core's limit).
MAX_PLANTS = 10_000

#: Plants run per call into the core (the progress bar's and Ctrl-C's step).
_CHUNK = 8


def perturbed_plants(
    config: Union[SimConfig, Mapping[str, Any], None] = None,
    n: int = 20,
    gain: float = 0.2,
    poles: float = 0.2,
    seed: int = 0,
) -> List[Plant]:
    """``n`` plants (1 to 10 000) around ``config``'s: each of the five
    models' numerator (its gain) times a factor drawn uniformly in ``[1 -
    gain, 1 + gain]`` (``gain`` and ``poles`` in [0, 0.9])
    and every pole times one in ``[1 - poles, 1 + poles]``, drawn per model
    and per plant from ``seed`` (a larger set begins with a smaller one of
    the same seed). A model that is zero stays zero."""
    cfg = resolve_config(config)
    for name, v, lo, hi in (("n", n, 1, MAX_PLANTS), ("seed", seed, 0, 2**64 - 1)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not lo <= v <= hi:
            raise _core.PlantError(f"{name}: must be a whole number from {lo} to {hi}, got {v!r}")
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
    #: ``max_sync_worst``, ``du_rms_worst``, ``diverged``, ``chattered``. A
    #: run that diverged counts as infinite in the ATE, sync and RMS du
    #: statistics (its metrics cover only the samples before the abort).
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
    plants: Union[Plant, Sequence[Union[Plant, Mapping[str, Any]]], PlantSet, None] = None,
    contours: Union[str, Sequence[str]] = CONTOUR_NAMES,
    n: Optional[int] = None,
    gain: Optional[float] = None,
    poles: Optional[float] = None,
    seed: Optional[int] = None,
    progress: Optional[bool] = None,
) -> Robustness:
    """``params`` under ``config`` on every plant of ``plants`` and every
    contour (one name or several), everything else in ``config`` (the
    realism options included) as it is; a plant set in ``config`` (robust
    tuning's) has no part in it. ``plants``: a :class:`Plant`, a list of
    them (or of their dicts), or a :class:`PlantSet` (its members, as
    ``tune(plants=...)`` takes it). Without ``plants``, the set is
    :func:`perturbed_plants` of ``config`` with ``n`` (20), ``gain`` (0.2),
    ``poles`` (0.2) and ``seed`` (0); those four draw a set, so they cannot
    be given with ``plants``. ``progress``: a bar on a terminal (None: when
    stderr is one)."""
    cfg = resolve_config(config)
    drawn = {"n": n, "gain": gain, "poles": poles, "seed": seed}
    if plants is None:
        plants = perturbed_plants(
            cfg,
            20 if n is None else n,
            0.2 if gain is None else gain,
            0.2 if poles is None else poles,
            0 if seed is None else seed,
        )
    else:
        given = [k for k, v in drawn.items() if v is not None]
        if given:
            raise TypeError(
                f"{', '.join(given)}: draw a plant set, so cannot be given with plants="
            )
    plant_set = _as_set(plants)
    if isinstance(contours, str):
        names = [contours]
    elif isinstance(contours, (bytes, Mapping)) or not hasattr(contours, "__iter__"):
        raise TypeError(
            f"contours: need a contour name or a list of them, got {type(contours).__name__}"
        )
    else:
        names = list(contours)
    count = plant_set.size
    show = sys.stderr.isatty() if progress is None else bool(progress)
    # The plants as the members of a set, run on the reference loop without
    # traces: the contour errors are not needed.
    held = cfg.replace(plant_set=plant_set)
    v = _params_vector(params, held)
    curves = _contours(names, held)
    handles = [c._curve for c in curves]
    frames = []
    line = ""
    try:
        for start in range(0, count, _CHUNK):
            stop = min(start + _CHUNK, count)
            m = _core.member_metrics(v, handles, held._sim, start, stop)  # type: ignore[attr-defined]
            frames.append(_runs(m, start, [c.name for c in curves]))
            if show:
                line = f"\r  robustness: plant {stop}/{count} x {len(names)} contours"
                sys.stderr.write(line)
                sys.stderr.flush()
    finally:
        if show and line:
            sys.stderr.write("\r" + " " * len(line) + "\r")
            sys.stderr.flush()
    return _summarise(frames, count)


def _as_set(plants: Any) -> PlantSet:
    """``robustness``'s ``plants`` as a plant set, its errors naming
    ``plants``."""
    if isinstance(plants, PlantSet):
        return plants
    if isinstance(plants, Plant):
        plants = [plants]
    if isinstance(plants, (str, bytes, Mapping)) or not hasattr(plants, "__iter__"):
        raise TypeError(
            "plants: need a Plant, a list of them (or of their dicts) or a PlantSet, got "
            f"{type(plants).__name__}"
        )
    plants = list(plants)
    if not plants:
        raise _core.PlantError("plants: need at least one plant")
    if len(plants) > MAX_PLANTS:
        raise _core.PlantError(f"plants: at most {MAX_PLANTS}, got {len(plants)}")
    for k, plant in enumerate(plants):
        if not isinstance(plant, (Plant, Mapping)):
            raise TypeError(f"plants[{k}]: need a Plant (or its dict), got {type(plant).__name__}")
    try:
        return PlantSet(plants=plants, nominal=False)
    except (_core.PlantError, _core.ConfigError) as e:
        text = str(e)
        if text.startswith("plant_set."):
            text = text[len("plant_set.") :]
        raise type(e)(text) from None


_COL = {name: i for i, name in enumerate(_core.METRIC_NAMES)}


def _runs(m: np.ndarray, first: int, contours: List[str]) -> pl.DataFrame:
    """The runs of a (plants, contours, metrics) array, plant ``first``
    first: one row per plant and contour."""
    k, c, _ = m.shape
    flat = m.reshape(k * c, -1)

    def col(name: str) -> np.ndarray:
        return flat[:, _COL[name]]

    return pl.DataFrame(
        {
            "plant": np.repeat(np.arange(first, first + k, dtype=np.int64), c),
            "contour": contours * k,
            "ate": col("ate"),
            "itae": col("itae"),
            "max_sync": col("max_sync"),
            "du_rms_max": np.max(flat[:, [_COL[f"du_rms_{a}"] for a in ("x", "ym", "ys")]], axis=1),
            "saturation_fraction": col("saturation_fraction"),
            "diverged": col("diverged") != 0,
            "chatter": col("chatter") != 0,
        }
    )


def _summarise(frames: List[pl.DataFrame], plants: int) -> Robustness:
    runs = pl.concat(frames)
    div = runs["diverged"].to_numpy()

    def held(col: str) -> np.ndarray:
        v = runs[col].to_numpy().astype(float)
        return np.where(div, np.inf, v)

    ate = held("ate")
    summary = pl.DataFrame(
        {
            "plants": [plants],
            "runs": [runs.height],
            "ate_mean": [float(np.mean(ate))],
            # Interpolated between runs, or the run itself where one is
            # infinite (inf - inf has no value).
            "ate_p95": [
                float(
                    np.percentile(ate, 95, method="linear" if np.isfinite(ate).all() else "higher")
                )
            ],
            "ate_worst": [float(np.max(ate))],
            "max_sync_worst": [float(np.max(held("max_sync")))],
            "du_rms_worst": [float(np.max(held("du_rms_max")))],
            "diverged": [int(div.sum())],
            "chattered": [int(runs["chatter"].sum())],
        }
    )
    return Robustness(runs, summary)
