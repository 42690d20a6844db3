"""Metaheuristic tuning: the paper's PSO, IWO, GWO and BBO, and the DE and
CMA-ES yardsticks, from the Rust core.

``tune`` tunes the gantry's 18 gains (plus ``kc`` with ``tune_kc``, plus the
nine normalisation scales in log10 with ``tune_scales``) on the fitness of
eq. 29;
``optimize`` minimises any objective a user brings. Both take the same
budget, seed and callback arguments and return a history as a Polars
DataFrame. The same seed gives the same run for any thread count.
"""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import polars as pl

from . import _core
from ._core import ConfigError, ParamsError
from .config import (
    Objective,
    Plant,
    PlantSet,
    SimConfig,
    _check_finite,
    check_threads,
    resolve_config,
)
from .contours import CONTOUR_NAMES, Nurbs
from .params import _SCALE_ENTRIES, LAW_GAINS, Params, float_array
from .plots import learning_figure
from .results import _contours, _params_vector, evaluate, fitness

__all__ = [
    "Progress",
    "TuneResult",
    "RobustResult",
    "tune_robust",
    "OptimizeResult",
    "tune",
    "resume",
    "optimize",
    "AskTell",
    "split_vector",
    "algorithms",
    "ALGORITHMS",
]

ALGORITHMS = tuple(_core.ALGORITHMS)

#: name -> (description, the setting ``population`` sets, default settings JSON)
_REGISTRY = {name: (desc, pop, js) for name, desc, pop, js in _core.algorithm_defaults()}


@dataclass(frozen=True)
class Progress:
    """Passed to ``callback`` once per iteration (iteration 0 is the initial population)."""

    iteration: int
    evaluations: int
    best: float
    best_x: np.ndarray


def algorithms() -> List[Dict[str, Any]]:
    """The algorithms with their settings and defaults (the paper's, specification §10)."""
    return [
        {
            "name": name,
            "description": desc,
            "population_setting": pop,
            "settings": json.loads(js),
        }
        for name, (desc, pop, js) in _REGISTRY.items()
    ]


def _settings_json(algorithm: str, population: Optional[int], settings: Mapping[str, Any]) -> str:
    if not isinstance(algorithm, str) or algorithm.lower() not in ALGORITHMS:
        raise ConfigError(
            f"algorithm: unknown algorithm {algorithm!r}; valid: {', '.join(ALGORITHMS)}"
        )
    a = algorithm.lower()
    s = dict(settings)
    if population is not None:
        field = _REGISTRY[a][1]
        if field in s and s[field] != population:
            raise ConfigError(
                f"{a}.{field}: given both as population={population} and {field}={s[field]}"
            )
        s[field] = population
    s = {k: v.item() if isinstance(v, np.generic) else v for k, v in s.items()}
    _check_finite(s, a)
    try:
        text = json.dumps(s)
    except TypeError as e:
        raise ConfigError(f"{a}: settings must be numbers, {e}") from None
    return _core.algorithm_settings(a, text)


def _history(d: Dict[str, Any], names: Sequence[str]) -> pl.DataFrame:
    dim = d["dim"]
    bx = np.asarray(d["h_best_x"]).reshape(-1, dim)
    cols: Dict[str, Any] = {
        "iteration": d["h_iteration"],
        "evaluations": d["h_evaluations"],
        "best": d["h_best"],
        "mean": d["h_mean"],
        "std": d["h_std"],
        "abandoned": d["h_abandoned"],
        "abandoned_work": d["h_abandoned_work"],
    }
    for i, n in enumerate(names):
        cols[f"best.{n}"] = bx[:, i]
    return pl.DataFrame(cols)


def _wrap_callback(cb: Optional[Callable[[Progress], Any]]) -> Optional[Callable[..., bool]]:
    if cb is None:
        return None
    if not callable(cb):
        raise TypeError(f"callback: must be callable, got {type(cb).__name__}")

    def inner(iteration: int, evaluations: int, best: float, best_x: np.ndarray) -> bool:
        return cb(Progress(iteration, evaluations, best, best_x)) is not False

    return inner


_U63 = 2**63


def _check_budget(
    iterations: Optional[int],
    seed: int,
    max_evaluations: Optional[int],
    target: Optional[float] = None,
    time_limit: Optional[float] = None,
) -> None:
    def integer(v: Any) -> bool:
        return isinstance(v, (int, np.integer)) and not isinstance(v, bool)

    if iterations is not None and (not integer(iterations) or not 0 <= iterations < _U63):
        raise ConfigError(
            f"iterations: must be an integer in [0, 2**63) or None, got {iterations!r}"
        )
    if not integer(seed) or not 0 <= seed < _U63:
        raise ConfigError(
            f"seed: must be an integer in [0, 2**63) (a run file's TOML integer), got {seed!r}"
        )
    if max_evaluations is not None and (
        not integer(max_evaluations) or not 1 <= max_evaluations < _U63
    ):
        raise ConfigError(
            f"max_evaluations: must be an integer in [1, 2**63), got {max_evaluations!r}"
        )
    for name, v in (("target", target), ("time_limit", time_limit)):
        if v is not None and (
            isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating))
        ):
            raise ConfigError(f"{name}: must be a number or None, got {v!r}")


def _initial(initial: Any, dim: int) -> Optional[np.ndarray]:
    if initial is None:
        return None
    a = np.ascontiguousarray(float_array(initial, "initial"))
    if a.ndim != 2 or a.shape[1] != dim:
        raise ParamsError(f"initial: expected shape (rows, {dim}), got {a.shape}")
    return a


class _ScipyNames:
    """``scipy.optimize.OptimizeResult``'s names for a run's result."""

    fitness: float
    evaluations: int
    iterations: int
    stop: str

    @property
    def fun(self) -> float:
        """``fitness``."""
        return self.fitness

    @property
    def nfev(self) -> int:
        """``evaluations``."""
        return self.evaluations

    @property
    def nit(self) -> int:
        """``iterations``."""
        return self.iterations

    @property
    def success(self) -> bool:
        """The run ended by its budget or stop rules (not by a callback)."""
        return _success(self.stop)

    @property
    def message(self) -> str:
        """Why the run stopped, in words."""
        return _message(self.stop, self.iterations, self.evaluations)


def split_vector(
    x: Any, config: Union[SimConfig, Mapping[str, Any], None] = None
) -> Tuple[Any, SimConfig]:
    """The ``(gains, SimConfig)`` pair a vector of ``config``'s layout runs
    as: ``p, c = split_vector(x, cfg); simulate(p, "circle", c)`` simulates it.

    The gains are a :class:`Params` under the FOFPID (``controller =
    "fofpid"``) and the gains' vector (numpy) under the other laws. A vector
    of the law's gains [and kc] is taken as it is, with ``config`` itself.
    One that ends in the nine log10 scales (as ``config.parameter_names``
    lists them under ``tune_scales``, where that length is required): they
    become the returned config's ``axes`` (converted by the core, so it runs
    the same bits as the vector did in tuning), with ``tune_scales`` off,
    and the rest becomes the gains.
    """
    cfg = resolve_config(config)
    v = float_array(x)
    if v.ndim != 1 or (cfg.tune_scales and v.shape[0] != cfg.dim):
        raise ParamsError(
            f"params: need a vector of {cfg.dim} values ({', '.join(cfg.parameter_names[-3:])} "
            f"last), got shape {v.shape}"
        )
    dim = 3 * len(LAW_GAINS[cfg.controller])
    if v.shape[0] < dim + _SCALE_ENTRIES:
        return law_gains(v, cfg), cfg
    n = v.shape[0] - _SCALE_ENTRIES
    s = _core.scales_from_log([float(t) for t in v[n:]])
    axes = {
        a: {"e_scale": s[3 * i], "de_scale": s[3 * i + 1], "u_scale": s[3 * i + 2]}
        for i, a in enumerate(("x", "ym", "ys"))
    }
    return law_gains(v[:n], cfg), cfg.replace(tune_scales=False, axes=axes)


def _gains_vector(best: Any) -> np.ndarray:
    """The vector of a result's ``best``: a Params's, or the vector itself."""
    return best.to_vector() if isinstance(best, Params) else np.asarray(best, dtype=float)


def law_gains(v: Any, cfg: SimConfig) -> Any:
    """A vector of ``cfg``'s law's gains [and kc] as the result types hold
    it: a :class:`Params` under the FOFPID, the checked vector otherwise."""
    if cfg.controller == "fofpid":
        return Params.from_vector(v, check_bounds=False)
    return _params_vector(v, cfg).copy()


@dataclass(frozen=True)
class TuneResult(_ScipyNames):
    """A tuning run.

    Attributes
    ----------
    best : Params, or the gains' vector under a law other than the FOFPID
    fitness : float
        eq. 29 fitness of ``best``.
    evaluations : int
        Fitness evaluations used (one = all chosen contours once).
    iterations : int
        Update steps after the initial population.
    history : polars.DataFrame
        iteration, evaluations, best, mean, std (population fitness over its
        finite values; abandoned evaluations are left out, so an iteration
        whose every evaluation was abandoned early has mean NaN and std 0:
        nothing finished to average), abandoned (the
        iteration's evaluations stopped early), abandoned_work (the work
        they did, in evaluations: the sum of the fractions of their samples
        that ran), and ``best.<name>`` for every parameter.
    metrics : polars.DataFrame
        ``evaluate(best, contours, config)``: one row per contour and the average.
    settings : dict
        The resolved algorithm settings.
    schedule : float or None
        The last value of the algorithm's schedule: GWO's a, IWO's sigma,
        CMA-ES's step size (fraction of each range); None for the others.
    config : SimConfig or None
        The config ``best`` runs under, so ``simulate(r.best, "circle",
        r.config)`` reproduces ``metrics``: the tuning config, or with
        ``tune_scales`` that config with the tuned scales as its ``axes``
        and ``tune_scales`` off (:func:`split_vector`).
    algorithm, seed, stop ('iterations' | 'max_evaluations' | 'target' |
    'time_limit' | 'callback'), elapsed (s).

    Also under ``scipy.optimize.OptimizeResult``'s names: ``x`` (the best
    vector as the optimiser saw it, log10 scales included), ``fun``,
    ``nfev``, ``nit``, ``success``, ``message``.
    """

    algorithm: str
    best: Any
    fitness: float
    evaluations: int
    iterations: int
    history: pl.DataFrame
    metrics: pl.DataFrame
    settings: Dict[str, Any]
    seed: int
    stop: str
    elapsed: float
    schedule: Optional[float] = None
    config: Optional[SimConfig] = None
    log_scales: Optional[Tuple[float, ...]] = None

    def __repr__(self) -> str:
        unit = " µm·s²" if self.config is None or self.config.objective.kind == "itae" else ""
        return (
            f"TuneResult({self.algorithm}, seed {self.seed}: fitness {self.fitness:.6g}{unit} "
            f"after {self.evaluations} evaluations, {self.iterations} iterations, stop "
            f"{self.stop!r}, {self.elapsed:.3g} s)"
        )

    def plot(self, path: Any = None) -> Any:
        """The learning curve: the best fitness (log scale) against the
        evaluations spent, with the population's mean where it is finite
        (an iteration whose evaluations were all abandoned early has none);
        a pyplot figure (``plt.show()`` shows it), saved to ``path`` when
        given."""
        itae = self.config is None or self.config.objective.kind == "itae"
        return learning_figure(
            self.history,
            f"{self.algorithm.upper()}, seed {self.seed}",
            path,
            "fitness: mean ITAE (µm·s²)" if itae else f"fitness ({self.config.objective.kind})",
        )

    @property
    def scales(self) -> Optional[Dict[str, Dict[str, float]]]:
        """The tuned scales by axis (``{"x": {"e_scale": ...}, ...}``), or
        None when the config's were used."""
        if self.log_scales is None or self.config is None:
            return None
        return {a: dataclasses.asdict(getattr(self.config.axes, a)) for a in ("x", "ym", "ys")}

    # scipy.optimize.OptimizeResult's names.
    @property
    def x(self) -> np.ndarray:
        """The best vector: the gains (``best.to_vector()`` for a Params)
        [and kc], then the log10 scales when they were tuned."""
        return np.asarray(list(_gains_vector(self.best)) + list(self.log_scales or ()))


@dataclass(frozen=True)
class OptimizeResult(_ScipyNames):
    """Result of ``optimize``: ``x``, ``fitness``, ``evaluations``, ``iterations``,
    ``history`` (same columns as ``TuneResult.history``, with ``best.x<i>``),
    ``settings``, ``stop``, ``elapsed``, and ``schedule`` (the last value of
    GWO's a, IWO's sigma or CMA-ES's step size; None for the others). Also
    under scipy's names: ``fun``, ``nfev``, ``nit``, ``success``, ``message``."""

    x: np.ndarray
    fitness: float
    evaluations: int
    iterations: int
    history: pl.DataFrame
    settings: Dict[str, Any]
    stop: str
    elapsed: float
    schedule: Optional[float] = None

    def __repr__(self) -> str:
        return (
            f"OptimizeResult(fitness {self.fitness:.6g} at a {len(self.x)}-vector after "
            f"{self.evaluations} evaluations, {self.iterations} iterations, stop "
            f"{self.stop!r}, {self.elapsed:.3g} s)"
        )


def _success(stop: str) -> bool:
    return stop in ("iterations", "max_evaluations", "target", "time_limit")


def _message(stop: str, iterations: int, evaluations: int) -> str:
    why = {
        "iterations": "the iteration budget was spent",
        "max_evaluations": "the evaluation budget was spent",
        "target": "the target fitness was reached",
        "time_limit": "the time limit was reached",
        "callback": "the callback stopped the run",
    }.get(stop, f"stopped ({stop})")
    return f"{why} after {iterations} iterations and {evaluations} evaluations"


def tune(
    algorithm: str,
    contours: Union[str, Nurbs, Sequence[Union[str, Nurbs]]] = CONTOUR_NAMES,
    config: Union[SimConfig, Mapping[str, Any], None] = None,
    iterations: Optional[int] = None,
    population: Optional[int] = None,
    seed: int = 0,
    max_evaluations: Optional[int] = None,
    callback: Optional[Callable[[Progress], Any]] = None,
    initial: Optional[np.ndarray] = None,
    target: Optional[float] = None,
    time_limit: Optional[float] = None,
    threads: Optional[int] = None,
    checkpoint: Union[str, os.PathLike, None] = None,
    checkpoint_every: int = 10,
    early_abandoning: bool = True,
    objective: Union[str, Objective, Mapping[str, Any], None] = None,
    progress: Optional[bool] = None,
    plants: Any = None,
    **settings: Any,
) -> TuneResult:
    """Tune the controller's gains (the config's law: the FOFPID's by
    default) with one of 'pso', 'iwo', 'gwo', 'bbo' (the paper's) or 'de',
    'cmaes' (the yardsticks).

    Parameters
    ----------
    algorithm : str
    contours : contour names or Nurbs curves; the fitness is the mean of the
        contour objective over them (eq. 29; the ITAE under the paper's
        objective).
    config : SimConfig or dict; with ``tune_kc=True`` the cross-coupling gain
        is a 19th parameter in ``kc_bounds``; with ``tune_scales=True`` the
        nine normalisation scales follow, in log10 over ``scale_bounds``
        (``result.config`` then holds the tuned scales).
    iterations : update steps after the initial population. None (the
        default): the paper's 200, unless ``max_evaluations`` is given.
    population : the population size (for IWO the maximum population; its
        initial population is the ``initial_population`` setting, 10; for
        CMA-ES lambda). None: each algorithm's default (30 for the paper's
        four and DE, as in the paper; ``4 + floor(3 ln dim)`` for CMA-ES).
    seed : the run's seed; the same seed gives the same run for any thread count.
    max_evaluations : stop exactly at this many evaluations. Given alone, it
        is the whole budget: every schedule (GWO's a, IWO's sigma) ends where
        the budget ends, so runs of different algorithms at one
        ``max_evaluations`` compare fairly. Given with ``iterations``, the
        schedules run over ``iterations`` and the run stops at whichever
        comes first (``stop`` says which).
    callback : called once per iteration with a :class:`Progress`; return
        ``False`` to stop (the result so far is returned).
    initial : (rows, dim) starting population (its first rows are used), for
        comparisons from a common start.
    target : stop when the best fitness reaches this value.
    time_limit : stop after this many seconds (checked between iterations).
    threads : rayon threads for the population evaluation (default: all cores).
    checkpoint : a run directory to write as the ``gantry-tune`` binary does
        (config.toml, history.csv and checkpoint.json as the run goes; at the
        end best.json and the best vector's traces), so that an interrupted
        run can be continued with :func:`resume` (or ``gantry-tune resume``).
        Needs the paper's contours by name; a directory already holding a
        run is refused.
    checkpoint_every : with ``checkpoint``, write it every this many
        iterations (0: only at the end and on Ctrl-C).
    early_abandoning : stop an evaluation as soon as its fitness can no
        longer change what the algorithm does with it (ITAE only grows along
        a run): PSO, a particle that cannot beat its personal best; GWO, a
        wolf that cannot enter the three leaders; DE, a trial that cannot
        beat its target; IWO, once the colony is full, a seed that cannot
        displace its worst plant. Exact: ``best``, ``fitness``, the
        evaluations and the history's best columns are the same bits as
        without it; only the history's ``mean`` and ``std`` change (they
        leave the abandoned evaluations out). BBO and CMA-ES rank every
        candidate and are evaluated whole.
    objective : what to minimise, replacing ``config.objective``: a kind
        (``"itae"``, ``"effort"``, ``"constrained"``, with the config's
        weights and limits), an :class:`Objective` or a dict of its fields
        (docs/objectives.md). None: the config's (the paper's ITAE unless
        it says otherwise).
    progress : a one-line progress bar on stderr (the budget done, the best
        fitness, the time left). None (the default): on when stderr is a
        terminal; False: never; True: always.
    plants : tune on a plant set (robust tuning, docs/robustness.md),
        replacing ``config.plant_set``: a :class:`PlantSet`, or a list of
        plants (:class:`Plant` or dicts) whose mean fitness is minimised
        (the config's own plant is not a member then). The fitness is each
        member's fitness (eq. 29 on that plant) combined by the set's
        aggregate; ``result.metrics`` stay on the config's plant. Works with
        ``tune_kc``, ``tune_scales`` and ``checkpoint`` (the set is part of
        the run's config.toml); early abandoning works on a set too (a row
        stops once the aggregate of its members' bounds reaches its limit).
    **settings : the algorithm's own settings (see :func:`algorithms`).

    Ctrl-C raises KeyboardInterrupt between iterations (after writing the
    checkpoint, when there is one).
    """
    cfg = with_plants(with_objective(resolve_config(config), objective), plants)
    _check_budget(iterations, seed, max_evaluations, target, time_limit)
    k = cfg.plant_set.size
    label = f"{algorithm} x {k} plants" if cfg.plant_set.is_on else algorithm
    bar = _bar(label, iterations, max_evaluations, progress)
    try:
        return _tune(
            algorithm,
            contours,
            cfg,
            iterations,
            population,
            seed,
            max_evaluations,
            _chain(bar, callback),
            initial,
            target,
            time_limit,
            check_threads(threads),
            checkpoint,
            checkpoint_every,
            early_abandoning,
            settings,
        )
    finally:
        bar.close()


def _bar(
    label: str, iterations: Optional[int], max_evaluations: Optional[int], progress: Optional[bool]
) -> Any:
    """The progress bar of a tuning call: by evaluations when the budget is
    one, else by iterations (the paper's 200 by default)."""
    from ._progress import Bar, enabled

    on = enabled(progress)
    if max_evaluations is not None:
        return Bar(str(label), int(max_evaluations), on, "evaluations")
    return Bar(str(label), 200 if iterations is None else int(iterations), on, "iteration")


def _chain(bar: Any, callback: Optional[Callable[[Progress], Any]]) -> Any:
    if not bar.enabled:
        return callback
    if callback is not None and not callable(callback):
        raise TypeError(f"callback: must be callable, got {type(callback).__name__}")
    from ._progress import chain

    return chain(bar, callback)


def _tune(
    algorithm: str,
    contours: Any,
    cfg: SimConfig,
    iterations: Optional[int],
    population: Optional[int],
    seed: int,
    max_evaluations: Optional[int],
    callback: Optional[Callable[[Progress], Any]],
    initial: Optional[np.ndarray],
    target: Optional[float],
    time_limit: Optional[float],
    threads: Optional[int],
    checkpoint: Union[str, os.PathLike, None],
    checkpoint_every: int,
    early_abandoning: bool,
    settings: Dict[str, Any],
) -> TuneResult:
    sj = _settings_json(algorithm, population, settings)
    curves = _contours(contours, cfg)
    dim = cfg.dim
    if checkpoint is not None:
        return _tune_into(
            checkpoint,
            checkpoint_every,
            cfg,
            contours,
            {
                "algorithm": algorithm.lower(),
                "seed": int(seed),
                "iterations": None if iterations is None else int(iterations),
                "max_evaluations": max_evaluations,
                "target": target,
                "time_limit": time_limit,
                "settings": json.loads(sj),
                "early_abandoning": _flag(early_abandoning, "early_abandoning"),
            },
            initial,
            callback,
            check_threads(threads),
        )
    d = _core.tune_gantry(
        algorithm.lower(),
        sj,
        [c._curve for c in curves],
        cfg._sim,  # type: ignore[attr-defined]
        None if iterations is None else int(iterations),
        int(seed),
        max_evaluations,
        target,
        time_limit,
        _initial(initial, dim),
        _wrap_callback(callback),
        check_threads(threads),
        _flag(early_abandoning, "early_abandoning"),
    )
    return _tune_result(d, algorithm.lower(), int(seed), cfg, curves)


def with_objective(
    cfg: SimConfig, objective: Union[str, Objective, Mapping[str, Any], None]
) -> SimConfig:
    """``cfg`` with its objective replaced by ``objective``: a kind name (the
    config's weights and limits kept), an :class:`Objective`, a dict of its
    fields (the rest from the config's) or None (``cfg`` unchanged)."""
    if objective is None:
        return cfg
    if isinstance(objective, str):
        return cfg.replace(objective=dataclasses.replace(cfg.objective, kind=objective))
    if isinstance(objective, Objective):
        return cfg.replace(objective=objective)
    if isinstance(objective, Mapping):
        return cfg.replace(objective={**dataclasses.asdict(cfg.objective), **objective})
    raise ConfigError(
        f"objective: expected a kind ({', '.join(_core.OBJECTIVE_KINDS)}), an Objective or a "
        f"dict, got {objective!r}"
    )


def with_plants(cfg: SimConfig, plants: Any) -> SimConfig:
    """``cfg`` with its plant set replaced by ``plants``: a
    :class:`PlantSet` (or its dict), a list of plants (their mean, without
    the config's own), or None (``cfg`` unchanged)."""
    if plants is None:
        return cfg
    if isinstance(plants, PlantSet):
        return cfg.replace(plant_set=plants)
    if isinstance(plants, Mapping):
        return cfg.replace(plant_set=dict(plants))
    if isinstance(plants, (Plant, str, bytes)) or not hasattr(plants, "__iter__"):
        raise ConfigError(
            f"plants: need a PlantSet or a non-empty list of Plant, got {type(plants).__name__}"
        )
    members = list(plants)
    if not members:
        raise ConfigError("plants: need a PlantSet or a non-empty list of Plant, got []")
    return cfg.replace(plant_set=PlantSet(plants=tuple(members), nominal=False))


def _flag(v: Any, name: str) -> bool:
    if not isinstance(v, (bool, np.bool_)):
        raise ConfigError(f"{name}: must be True or False, got {v!r}")
    return bool(v)


def _tune_result(
    d: Dict[str, Any], algorithm: str, seed: int, cfg: SimConfig, curves: List[Nurbs]
) -> TuneResult:
    best, run_cfg = split_vector(d["best_x"], cfg)
    names = cfg.parameter_names
    n = len(_gains_vector(best))
    return TuneResult(
        algorithm=algorithm,
        best=best,
        fitness=float(d["best"]),
        evaluations=int(d["evaluations"]),
        iterations=int(d["iterations"]),
        history=_history(d, names),
        metrics=evaluate(best, curves, run_cfg),  # type: ignore[arg-type]
        settings=json.loads(d["settings"]),
        seed=seed,
        stop=str(d["stop"]),
        elapsed=float(d["elapsed"]),
        schedule=d.get("schedule"),
        config=run_cfg,
        log_scales=tuple(float(v) for v in d["best_x"][n:]) if cfg.tune_scales else None,
    )


def _tune_into(
    out: Union[str, os.PathLike],
    every: int,
    cfg: SimConfig,
    contours: Any,
    optimizer: Dict[str, Any],
    initial: Any,
    callback: Optional[Callable[[Progress], Any]],
    threads: Optional[int],
) -> TuneResult:
    names = [contours] if isinstance(contours, (str, Nurbs)) else list(contours)
    if not all(isinstance(c, str) for c in names):
        raise ConfigError(
            "checkpoint: a run directory records its contours by name; pass the paper's "
            f"contours by name ({', '.join(CONTOUR_NAMES)}), got {contours!r}"
        )
    if initial is not None:
        raise ConfigError(
            "initial: cannot be combined with checkpoint (a run directory's config.toml "
            "does not record a starting population)"
        )
    if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 0:
        raise ConfigError(f"checkpoint_every: must be an integer >= 0, got {every!r}")
    optimizer = {k: v for k, v in optimizer.items() if v is not None}
    optimizer["contours"] = names
    optimizer["checkpoint_every"] = int(every)
    try:
        d = _core.tune_dir(
            cfg._sim,  # type: ignore[attr-defined]
            json.dumps(optimizer),
            os.fspath(out),
            _wrap_callback(callback),
            check_threads(threads),
        )
    except ConfigError as e:
        # The core names the directory "out", as the command line's option.
        text = str(e)
        if text.startswith("out: "):
            raise ConfigError("checkpoint: " + text[len("out: ") :]) from None
        raise
    return _from_dir(d)


def _from_dir(d: Dict[str, Any]) -> TuneResult:
    cfg = SimConfig.from_dict(json.loads(d["config_json"]))
    opt = json.loads(d["optimizer_json"])
    curves = _contours(opt["contours"], cfg)
    return _tune_result(d, opt["algorithm"], int(opt["seed"]), cfg, curves)


def resume(
    dir: Union[str, os.PathLike],
    callback: Optional[Callable[[Progress], Any]] = None,
    threads: Optional[int] = None,
) -> TuneResult:
    """Continue the run in ``dir`` (written by ``tune(..., checkpoint=dir)`` or
    by ``gantry-tune tune``) from its checkpoint, to the end its config.toml
    sets; the result is the same, bit for bit, as an uninterrupted run.
    A finished run is returned as it stands. ``callback`` and ``threads`` as
    in :func:`tune`; Ctrl-C writes the checkpoint again and raises
    KeyboardInterrupt.
    """
    return _from_dir(
        _core.resume_dir(os.fspath(dir), _wrap_callback(callback), check_threads(threads))
    )


def optimize(
    fn: Callable[[np.ndarray], Any],
    bounds: Any,
    algorithm: str,
    iterations: Optional[int] = None,
    population: Optional[int] = None,
    seed: int = 0,
    max_evaluations: Optional[int] = None,
    callback: Optional[Callable[[Progress], Any]] = None,
    initial: Optional[np.ndarray] = None,
    target: Optional[float] = None,
    time_limit: Optional[float] = None,
    **settings: Any,
) -> OptimizeResult:
    """Minimise ``fn`` over a box with one of the six algorithms.

    ``fn`` receives the whole population as a (population, dim) array and
    returns a (population,) array: one Python call per iteration, not per
    candidate. NaN values count as +inf (and as evaluations). ``bounds`` is a
    sequence of (lower, upper) pairs, one per dimension (shape (dim, 2)).
    ``initial`` rows must lie in the box. The other arguments are those of
    :func:`tune`.
    """
    if not callable(fn):
        raise TypeError(f"fn: must be callable, got {type(fn).__name__}")
    args = _box_run_args(
        bounds,
        algorithm,
        iterations,
        population,
        seed,
        max_evaluations,
        initial,
        target,
        time_limit,
        settings,
    )
    return _optimize_result(_core.optimize_fn(fn, *args, _wrap_callback(callback)))


def _box_run_args(
    bounds: Any,
    algorithm: str,
    iterations: Optional[int],
    population: Optional[int],
    seed: int,
    max_evaluations: Optional[int],
    initial: Any,
    target: Optional[float],
    time_limit: Optional[float],
    settings: Mapping[str, Any],
) -> tuple:
    """The core's arguments for a run on a box, checked: ``(lower, upper,
    algorithm, settings JSON, iterations, seed, max_evaluations, target,
    time_limit, initial)``, as :func:`optimize` and :class:`AskTell` pass
    them."""
    lower, upper = _bounds(bounds)
    _check_budget(iterations, seed, max_evaluations, target, time_limit)
    sj = _settings_json(algorithm, population, settings)
    return (
        lower.tolist(),
        upper.tolist(),
        algorithm.lower(),
        sj,
        None if iterations is None else int(iterations),
        int(seed),
        max_evaluations,
        target,
        time_limit,
        _initial(initial, len(lower)),
    )


def _optimize_result(d: Dict[str, Any]) -> OptimizeResult:
    """An :class:`OptimizeResult` from the core's result dict."""
    names = [f"x{i}" for i in range(int(d["dim"]))]
    return OptimizeResult(
        x=np.asarray(d["best_x"]),
        fitness=float(d["best"]),
        evaluations=int(d["evaluations"]),
        iterations=int(d["iterations"]),
        history=_history(d, names),
        settings=json.loads(d["settings"]),
        stop=str(d["stop"]),
        elapsed=float(d["elapsed"]),
        schedule=d.get("schedule"),
    )


class AskTell:
    """A search driven by its caller, in pycma's shape: ask for a batch,
    evaluate it however you like (a hardware rig, a cluster, another
    simulator), tell the values back::

        es = g.optim.AskTell([(-5, 5)] * 4, "gwo", max_evaluations=2000, seed=1)
        while not es.stop():
            X = es.ask()
            es.tell(X, [f(x) for x in X])
        print(es.result.x, es.result.fitness)

    The arguments are :func:`optimize`'s without ``fn`` and ``callback``;
    the same seed and settings give the same search, bit for bit, as
    :func:`optimize` (the core's one run does both). ``ask()`` gives the
    rows the budget still allows, shape (rows, dim); asked again before
    ``tell``, it gives the same batch. ``tell(X, values)`` takes that batch
    and a value per row (NaN counts as +inf). ``stop()`` is the stop reason
    (``"iterations"``, ``"max_evaluations"``, ``"target"``,
    ``"time_limit"``), or ``""`` while the search goes on. ``result`` is
    the :class:`OptimizeResult` so far. ``to_json()`` saves the run's
    checkpoint (optimiser, random stream, elapsed time; with a batch asked
    and not told, the run before that ask) and :meth:`AskTell.from_json`
    goes on from it as the saved search would have: its first ``ask()``
    gives the batch asked before the save. It pickles the same way."""

    def __init__(
        self,
        bounds: Any,
        algorithm: str,
        iterations: Optional[int] = None,
        population: Optional[int] = None,
        seed: int = 0,
        max_evaluations: Optional[int] = None,
        initial: Optional[np.ndarray] = None,
        target: Optional[float] = None,
        time_limit: Optional[float] = None,
        **settings: Any,
    ) -> None:
        args = _box_run_args(
            bounds,
            algorithm,
            iterations,
            population,
            seed,
            max_evaluations,
            initial,
            target,
            time_limit,
            settings,
        )
        self._h = _core.AskTell(*args)  # type: ignore[attr-defined]
        self._asked: Optional[np.ndarray] = None

    def ask(self) -> np.ndarray:
        X = self._h.ask()
        self._asked = X
        return X.copy()

    def tell(self, solutions: Any, values: Any) -> None:
        if self._asked is None:
            raise RuntimeError("tell: nothing asked; call ask() first")
        asked = self._asked
        try:
            X = np.asarray(solutions, dtype=float)
        except (TypeError, ValueError, OverflowError):
            raise ParamsError(
                f"solutions: must be the batch the last ask() gave, shape {asked.shape}"
            ) from None
        if X.shape != asked.shape or not np.array_equal(X, asked):
            raise ParamsError(
                f"solutions: must be the batch the last ask() gave, shape {asked.shape}; "
                f"got shape {X.shape}" + ("" if X.shape != asked.shape else " with changes")
            )
        v = np.asarray(values)
        if v.dtype.kind not in "fiu":
            raise ParamsError(
                f"values: must be real numbers, one per row asked, got {values!r:.80}"
            )
        if v.shape != (len(asked),):
            raise ParamsError(
                f"values: expected shape ({len(asked)},), one per row asked, got shape {v.shape}"
            )
        self._h.tell(np.ascontiguousarray(v, dtype=float))
        self._asked = None

    def stop(self) -> str:
        return self._h.stop()

    @property
    def result(self) -> OptimizeResult:
        return _optimize_result(self._h.result())

    def to_json(self) -> str:
        return self._h.to_json()

    @classmethod
    def from_json(cls, text: str) -> AskTell:
        es = cls.__new__(cls)
        es._h = _core.AskTell.from_json(text)  # type: ignore[attr-defined]
        es._asked = None
        return es

    def __reduce__(self) -> Any:
        # Pickled (and deep-copied) through its saved state.
        return (AskTell.from_json, (self.to_json(),))

    def __repr__(self) -> str:
        r = self.result
        state = self.stop() or "running"
        return (
            f"AskTell({state}: best {r.fitness:.6g} after {r.evaluations} evaluations, "
            f"{r.iterations} iterations)"
        )


def _bounds(bounds: Any) -> tuple[np.ndarray, np.ndarray]:
    try:
        b = np.asarray(bounds, dtype=float)
    except (TypeError, ValueError):
        raise ParamsError(f"bounds: must be numeric, got {bounds!r}") from None
    # One (lower, upper) pair per dimension, always: a (2, dim) array is not
    # read as (lower, upper) rows, which would be a guess at dimension 2.
    if b.ndim != 2 or b.shape[1] != 2 or b.shape[0] == 0:
        raise ParamsError(
            f"bounds: expected one (lower, upper) pair per dimension, shape (dim, 2), "
            f"got shape {b.shape}; from separate arrays use np.column_stack([lower, upper])"
        )
    lower, upper = b[:, 0], b[:, 1]
    bad = np.flatnonzero(~(np.isfinite(lower) & np.isfinite(upper) & (lower < upper)))
    if bad.size:
        i = int(bad[0])
        raise ParamsError(
            f"bounds: dimension {i}: need finite lower < upper, got [{lower[i]}, {upper[i]}]"
        )
    return lower, upper


#: How :func:`tune_robust` (and a :class:`PlantSet`) combines one
#: candidate's fitness on several plants.
AGGREGATES = ("mean", "worst", "cvar")


@dataclass(frozen=True)
class RobustResult:
    """Result of :func:`tune_robust`.

    ``best``: the gains (a :class:`Params` under the FOFPID, the vector
    under another law); ``fitness``: their aggregate fitness over the tuning
    plants (``aggregate``: their mean, their worst or their CVaR);
    ``per_plant``: their fitness (eq. 29) on each of those plants, in order;
    ``evaluations``: candidates evaluated, each on every plant;
    ``history``, ``stop`` and ``elapsed`` as in :class:`TuneResult`;
    ``config``: the config the run tuned under (its ``plant_set`` the
    plants); ``result``: that :class:`TuneResult` itself."""

    best: Any
    fitness: float
    per_plant: np.ndarray
    aggregate: str
    evaluations: int
    iterations: int
    history: pl.DataFrame
    stop: str
    elapsed: float
    config: SimConfig
    result: Any = None

    def __repr__(self) -> str:
        return (
            f"RobustResult({self.aggregate} fitness {self.fitness:.6g} over "
            f"{len(self.per_plant)} plants after {self.evaluations} evaluations, "
            f"{self.iterations} iterations, stop {self.stop!r}, {self.elapsed:.3g} s)"
        )


def tune_robust(
    algorithm: str,
    plants: Sequence[Any],
    aggregate: str = "mean",
    contours: Union[str, Nurbs, Sequence[Union[str, Nurbs]]] = CONTOUR_NAMES,
    config: Union[SimConfig, Mapping[str, Any], None] = None,
    iterations: Optional[int] = None,
    population: Optional[int] = None,
    seed: int = 0,
    max_evaluations: Optional[int] = None,
    callback: Optional[Callable[[Progress], Any]] = None,
    initial: Optional[np.ndarray] = None,
    progress: Optional[bool] = None,
    cvar_level: float = 0.0,
    **kwargs: Any,
) -> RobustResult:
    """Tune the gains for several plants at once: :func:`tune` with
    ``plants=PlantSet(plants=plants, nominal=False, aggregate=aggregate)``
    (the core's plant set: every candidate runs on every plant in one lane
    batch). Each candidate's fitness (eq. 29 over ``contours``) on every
    plant is combined by ``aggregate``: their mean (``"mean"``), their
    worst (``"worst"``) or their CVaR at ``cvar_level`` (``"cvar"``).
    ``plants``: :class:`Plant` objects (or dicts), e.g. the identified
    plant and some of ``GantryIdentification.sample_plants``; the other
    settings are ``config``'s, ``tune_kc`` and ``tune_scales`` included.
    The budget, ``seed``, ``callback`` and the rest (``checkpoint``,
    ``threads``, the algorithm's settings) are :func:`tune`'s, and a budget
    counts candidates (each costs one run per plant and contour). With one
    plant the run is the same as ``tune`` on that plant (tested).
    ``progress``: a progress bar on stderr, as :func:`tune`'s (on a
    terminal by default).
    """
    cfg = resolve_config(config)
    if aggregate not in AGGREGATES:
        raise ConfigError(f"aggregate: must be one of {', '.join(AGGREGATES)}, got {aggregate!r}")
    if isinstance(plants, (Plant, Mapping)) or not isinstance(plants, Sequence) or not plants:
        raise ConfigError(f"plants: need a non-empty list of Plant, got {plants!r}")
    members = []
    for i, p in enumerate(plants):
        if isinstance(p, Mapping):
            unknown = [k for k in p if k not in ("x", "mm", "ms", "ss", "sm")]
            if unknown:
                raise ConfigError(f"plants[{i}].{unknown[0]}: unknown model (x, mm, ms, ss or sm)")
            p = Plant(**p)
        if not isinstance(p, Plant):
            raise ConfigError(f"plants[{i}]: expected a Plant or a dict, got {type(p).__name__}")
        members.append(p)
    chosen = PlantSet(
        plants=tuple(members), nominal=False, aggregate=aggregate, cvar_level=cvar_level
    )
    r = tune(
        algorithm,
        contours,
        cfg,
        iterations=iterations,
        population=population,
        seed=seed,
        max_evaluations=max_evaluations,
        callback=callback,
        initial=initial,
        progress=progress,
        plants=chosen,
        **kwargs,
    )
    alone = PlantSet()
    per_plant = np.array(
        [fitness(r.x, contours, cfg.replace(plant=p, plant_set=alone)) for p in members]
    )
    return RobustResult(
        best=r.best,
        fitness=r.fitness,
        per_plant=per_plant,
        aggregate=aggregate,
        evaluations=r.evaluations,
        iterations=r.iterations,
        history=r.history,
        stop=r.stop,
        elapsed=r.elapsed,
        config=cfg.replace(plant_set=chosen),
        result=r,
    )
