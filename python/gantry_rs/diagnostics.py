"""Loop diagnostics: how much margin a controller leaves.

:func:`diagnose` linearises each loop at the origin (docs/diagnostics.md):
the fractional operators as the filters the simulator runs, the fuzzy
controller by its slopes at the origin, the plant as the simulator's
discrete model, saturation off. It returns, per loop, the gain crossover,
phase and gain margins, the sensitivity peak Ms and whether the linear
closed loop is stable; :func:`loop_response` gives the return ratios for a
Bode or Nyquist plot.
"""

from __future__ import annotations

import math
from typing import Any, Dict, List, Mapping, Optional, Union

import numpy as np
import polars as pl

from . import _core
from .config import SimConfig, resolve_config
from .results import ParamsLike, _params_vector

__all__ = ["diagnose", "loop_response", "LOOPS"]

#: The loops, in the table's order: X, the Y master and slave each on its
#: own (the other carriage's loop open), and Y's common and differential
#: modes (both carriages together, and against each other).
LOOPS = ("x", "ym", "ys", "y_common", "y_differential")


#: The most frequencies one call takes.
MAX_POINTS = 1_000_000


def _grid(cfg: SimConfig, points: int) -> np.ndarray:
    if (
        isinstance(points, bool)
        or not isinstance(points, (int, np.integer))
        or not 2 <= points <= MAX_POINTS
    ):
        raise _core.ConfigError(
            f"points: must be an integer from 2 to {MAX_POINTS}, got {points!r}"
        )
    return np.logspace(-1.0, math.log10(math.pi / cfg.ts), int(points))


def _frequencies(w: Any) -> np.ndarray:
    a = np.asarray(w)
    if a.dtype.kind not in "iuf":
        raise _core.ConfigError(f"w: must be real numbers (rad/s), got {a.dtype} values")
    if a.ndim != 1:
        raise _core.ConfigError(f"w: must be one-dimensional, got shape {a.shape}")
    return np.ascontiguousarray(a, dtype=np.float64)


def _raw(params: ParamsLike, cfg: SimConfig, w: np.ndarray) -> List[Dict[str, Any]]:
    if isinstance(params, (str, bytes, dict)):
        raise TypeError(
            "params: a Params (Params.from_dict for gains by name) or a vector of numbers, "
            f"got {str(params)[:60]!r}"
        )
    v = _params_vector(params, cfg)
    return _core.diagnose(v, cfg._sim, w)  # type: ignore[attr-defined,no-any-return]


def diagnose(
    params: ParamsLike,
    config: Union[SimConfig, Mapping[str, Any], None] = None,
    points: int = 4000,
) -> pl.DataFrame:
    """The margins of each loop of ``params`` under ``config``, linearised
    at the origin, as a table (one row per loop, :data:`LOOPS`):

    - ``crossover_hz``: the gain crossover (``|L| = 1``) where the phase
      margin is least; null when ``|L|`` does not cross 1 between 0.1 rad/s
      and Nyquist (the grid);
    - ``phase_margin_deg``: the angle between ``L`` and -1 there, ``180 -
      |arg L|`` in [0, 180];
    - ``gain_margin_db``: how far the loop gain may rise, ``-20 log10 |L|``
      at the crossing of the negative real axis with ``|L| < 1`` nearest
      -1, and ``phase_crossover_hz`` (null when there is none);
    - ``gain_reduction_db``: how far it may fall (negative), at the crossing
      with ``|L| > 1`` nearest -1 (a conditionally stable loop's
      low-frequency crossing, or, in an unstable loop, how much lower the
      gain would have to be), and ``phase_crossover_low_hz``;
    - ``ms``: the sensitivity peak ``max |1 / (1 + L)|`` over the grid (2 is
      a common limit); null for a loop that is not stable, where it
      measures nothing;
    - ``closed_loop_radius`` and ``stable``: the largest closed-loop pole
      magnitude of the whole linear loop the row belongs to (X, or Y with
      both carriages and the sync architecture), stable below 1.

    ``points`` log-spaced frequencies from 0.1 rad/s to Nyquist (``pi /
    ts``); crossings are interpolated between them.
    """
    cfg = resolve_config(config)
    rows = _raw(params, cfg, _grid(cfg, points))

    def hz(x: float) -> Optional[float]:
        return None if not math.isfinite(x) else x / (2 * math.pi)

    def opt(x: float) -> Optional[float]:
        return x if math.isfinite(x) else None

    return pl.DataFrame(
        {
            "loop": [r["loop"] for r in rows],
            "crossover_hz": [hz(r["crossover"]) for r in rows],
            "phase_margin_deg": [opt(r["phase_margin"]) for r in rows],
            "gain_margin_db": [
                None if not math.isfinite(r["gain_margin"]) else 20 * math.log10(r["gain_margin"])
                for r in rows
            ],
            "phase_crossover_hz": [hz(r["phase_crossover"]) for r in rows],
            "gain_reduction_db": [
                None if r["gain_margin_low"] <= 0 else 20 * math.log10(r["gain_margin_low"])
                for r in rows
            ],
            "phase_crossover_low_hz": [hz(r["phase_crossover_low"]) for r in rows],
            "ms": [r["ms"] if r["radius"] < 1.0 else None for r in rows],
            "closed_loop_radius": [r["radius"] for r in rows],
            "stable": [bool(r["radius"] < 1.0) for r in rows],
        },
        schema={
            "loop": pl.String,
            "crossover_hz": pl.Float64,
            "phase_margin_deg": pl.Float64,
            "gain_margin_db": pl.Float64,
            "phase_crossover_hz": pl.Float64,
            "gain_reduction_db": pl.Float64,
            "phase_crossover_low_hz": pl.Float64,
            "ms": pl.Float64,
            "closed_loop_radius": pl.Float64,
            "stable": pl.Boolean,
        },
    )


def loop_response(
    params: ParamsLike,
    config: Union[SimConfig, Mapping[str, Any], None] = None,
    w: Any = None,
) -> Dict[str, np.ndarray]:
    """The linearised return ratios ``L(e^{j w ts})`` of every loop
    (:data:`LOOPS`) at the frequencies ``w`` (rad/s, increasing, up to
    Nyquist; default 2000 log-spaced from 0.1 rad/s), as complex arrays,
    with ``"w"`` itself."""
    cfg = resolve_config(config)
    w = _grid(cfg, 2000) if w is None else _frequencies(w)
    rows = _raw(params, cfg, w)
    out: Dict[str, np.ndarray] = {"w": np.asarray(w, dtype=np.float64)}
    for r in rows:
        out[r["loop"]] = np.asarray(r["re"]) + 1j * np.asarray(r["im"])
    return out
