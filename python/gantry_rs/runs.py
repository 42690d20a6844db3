"""Read the run directories that the ``gantry-tune`` binary writes."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, Union

import polars as pl

from . import _core
from ._core import ConfigError
from .config import SimConfig
from .params import Params

__all__ = ["TuningRun", "load_run"]


@dataclass(frozen=True)
class TuningRun:
    """A run directory, loaded.

    Attributes
    ----------
    path : Path
    config : SimConfig
        The simulation part of the run's resolved config.toml.
    optimizer : dict
        Its ``[optimizer]`` table (algorithm, seed, iterations, settings, ...).
    history : polars.DataFrame
        history.csv: iteration, evaluations, best, mean, std, best.<name>.
    best : Params or None
        From best.json (None while the run is unfinished).
    fitness : float or None
    metrics : polars.DataFrame or None
        One row per contour, from best.json.
    traces : dict of polars.DataFrame
        trace_<contour>.csv of the best parameters.
    info : dict
        The rest of best.json (evaluations, iterations, stop, wall_time_s,
        version, git).
    """

    path: Path
    config: SimConfig
    optimizer: Dict[str, Any]
    history: pl.DataFrame
    best: Any
    fitness: Any
    metrics: Any
    traces: Dict[str, pl.DataFrame]
    info: Dict[str, Any]


def load_run(path: Union[str, Path]) -> TuningRun:
    """Load a ``gantry-tune`` run directory (finished or interrupted)."""
    p = Path(path)
    cfg_file = p / "config.toml"
    if not cfg_file.is_file():
        raise ConfigError(f"dir: {p} is not a run directory (no config.toml)")
    sim_json, opt_json = _core.run_config_from_toml(cfg_file.read_text(encoding="utf-8"))
    config = SimConfig.from_dict(json.loads(sim_json))
    optimizer = json.loads(opt_json)
    hist_file = p / "history.csv"
    history = pl.read_csv(hist_file) if hist_file.is_file() else pl.DataFrame()
    best = fitness = metrics = None
    info: Dict[str, Any] = {}
    best_file = p / "best.json"
    if best_file.is_file():
        doc = json.loads(best_file.read_text(encoding="utf-8"))
        best = Params.from_dict(doc.pop("params"), check_bounds=False)
        fitness = doc.pop("fitness")
        per = doc.pop("metrics")
        metrics = pl.DataFrame([{"contour": name, **m} for name, m in per.items()])
        info = doc
    traces = {f.stem[len("trace_") :]: pl.read_csv(f) for f in sorted(p.glob("trace_*.csv"))}
    return TuningRun(
        path=p,
        config=config,
        optimizer=optimizer,
        history=history,
        best=best,
        fitness=fitness,
        metrics=metrics,
        traces=traces,
        info=info,
    )
