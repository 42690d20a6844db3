"""Read the run directories that the ``gantry-tune`` binary writes."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Dict, Sequence, Tuple, TypeVar, Union

import polars as pl

from . import _core
from ._core import TRACE_COLUMNS, ConfigError, GantryError
from .config import SimConfig
from .params import Params

__all__ = ["TuningRun", "load_run"]

T = TypeVar("T")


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
        history.csv: iteration, evaluations, best, mean, std, abandoned,
        abandoned_work, best.<name> (as ``TuneResult.history``).
    best : Params, a vector, or None
        From best.json (None while the run is unfinished): a Params under
        the FOFPID, the gains' vector under another law.
    best_config : SimConfig or None
        The config ``best`` runs under: ``config``, or with ``tune_scales``
        that config holding the tuned scales (see ``split_vector``).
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
    best_config: Any = None


def load_run(path: Union[str, Path]) -> TuningRun:
    """Load a ``gantry-tune`` run directory (finished or interrupted).

    A missing or damaged file raises :class:`ConfigError` naming the file
    and what is wrong with it."""
    p = Path(path)
    cfg_file = p / "config.toml"
    if not cfg_file.is_file():
        raise ConfigError(f"dir: {p} is not a run directory (no config.toml)")
    sim_json, opt_json = _read(cfg_file, _read_config)
    config = SimConfig.from_dict(json.loads(sim_json))
    optimizer = json.loads(opt_json)
    hist_file = p / "history.csv"
    history = _read(hist_file, _read_history) if hist_file.is_file() else pl.DataFrame()
    best = fitness = metrics = best_config = None
    info: Dict[str, Any] = {}
    best_file = p / "best.json"
    if best_file.is_file():
        best, best_config, fitness, metrics, info = _read(
            best_file, lambda f: _read_best(f, config)
        )
    traces = {f.stem[len("trace_") :]: _read(f, _read_trace) for f in sorted(p.glob("trace_*.csv"))}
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
        best_config=best_config,
    )


def _read_config(file: Path) -> Tuple[str, str]:
    """A run directory's config.toml, which its run wrote whole: an empty or
    foreign one is damage, not the defaults (a partial run file elsewhere
    fills in defaults; this one never needs to)."""
    text = _core.read_input(file, file.name, "config")
    if not text.strip():
        raise ConfigError("empty (damaged: a run writes its whole config here)")
    if "[optimizer]" not in text:
        raise ConfigError("no [optimizer] table (not the config a run wrote)")
    sim_json, opt_json = _core.run_config_from_toml(text)
    return sim_json, opt_json


def _read(file: Path, parse: Callable[[Path], T]) -> T:
    """``parse(file)``, with any failure reported as a ConfigError naming the file."""
    try:
        return parse(file)
    except GantryError as e:
        raise ConfigError(f"{file}: {e}") from None
    except json.JSONDecodeError as e:
        raise ConfigError(f"{file}: not valid JSON (damaged or cut short?): {e}") from None
    except (KeyError, TypeError, AttributeError) as e:
        raise ConfigError(f"{file}: not a run file of this package (missing {e})") from None
    except (OSError, UnicodeDecodeError, pl.exceptions.PolarsError) as e:
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise ConfigError(f"{file}: cannot be read: {first}") from None


def _csv_with(columns: Sequence[str]) -> Callable[[Path], pl.DataFrame]:
    """A reader of a CSV file that must hold ``columns``."""

    def read(file: Path) -> pl.DataFrame:
        t = pl.read_csv(_core.read_input(file, file.name, "data").encode())
        missing = [c for c in columns if c not in t.columns]
        if missing:
            raise ConfigError(f"missing column {missing[0]!r} (has {', '.join(t.columns)})")
        return t

    return read


_read_history = _csv_with(("iteration", "evaluations", "best"))
_read_trace = _csv_with(TRACE_COLUMNS)


def _read_best(
    file: Path, config: SimConfig
) -> Tuple[Params, SimConfig, float, pl.DataFrame, Dict[str, Any]]:
    doc = json.loads(_core.read_input(file, file.name, "config"))
    if not isinstance(doc, dict):
        raise ConfigError(f"expected a JSON object, got {type(doc).__name__}")
    params = doc.pop("params")
    doc.pop("scales", None)  # the same scales as the params' log10 entries
    if config.tune_scales:
        from .optim import split_vector

        missing = [n for n in config.parameter_names if n not in params]
        if missing:
            raise ConfigError(f"params: missing {missing[0]!r} (the run tuned the scales)")
        best, best_config = split_vector([params[n] for n in config.parameter_names], config)
    elif config.controller == "fofpid":
        best, best_config = Params.from_dict(params, check_bounds=False), config
    else:
        from .optim import law_gains

        names = [n for n in config.parameter_names if n != "kc"]
        names += ["kc"] if "kc" in params else []
        missing = [n for n in names if n not in params]
        if missing:
            raise ConfigError(f"params: missing {missing[0]!r}")
        extra = [k for k in params if k not in names]
        if extra:
            raise ConfigError(f"params: {extra[0]!r} is no {config.controller} parameter")
        best, best_config = law_gains([params[n] for n in names], config), config
    fitness = doc.pop("fitness")
    if fitness in ("nan", "inf", "-inf"):
        fitness = float(fitness)  # how the writer stores a non-finite fitness
    if isinstance(fitness, bool) or not isinstance(fitness, (int, float)):
        raise ConfigError(f"fitness: must be a number, got {str(fitness)[:60]!r}")
    fitness = float(fitness)
    per = doc.pop("metrics")
    if not isinstance(per, dict):
        raise ConfigError(f"metrics: expected an object by contour, got {type(per).__name__}")
    rows = []
    for name, m in per.items():
        if not isinstance(m, dict):
            raise ConfigError(f"metrics.{name}: expected an object, got {type(m).__name__}")
        row: Dict[str, Any] = {"contour": name}
        for k, v in m.items():
            # Numbers, flags (diverged, chatter), null (diverged_at of a
            # run that did not) and a non-finite number as the writer
            # stores it; anything else is no metric.
            if v in ("nan", "inf", "-inf"):
                v = float(v)
            elif v is not None and not isinstance(v, (bool, int, float)):
                raise ConfigError(f"metrics.{name}.{k}: must be a number, got {str(v)[:60]!r}")
            row[k] = v
        rows.append(row)
    metrics = pl.DataFrame(rows)
    return best, best_config, fitness, metrics, doc
