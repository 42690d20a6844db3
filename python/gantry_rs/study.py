"""The paper's study: every algorithm, several seeds, equal budgets.

A study is a set of independent (algorithm, seed) runs. Each run tunes the
gantry on eq. 29's fitness with

- the same evaluation budget for every algorithm, ``population x
  (iterations + 1)`` evaluations (6 030 with the paper's 200 iterations and
  30 agents), met exactly; each algorithm's own schedule (GWO's ``a``, IWO's
  sigma) is laid over the iterations that budget buys it (see
  :func:`iterations_for_budget`);
- the same initial population for every algorithm within a seed
  (:func:`initial_population`; IWO starts from its first 10 rows).

Runs execute in-process (``scheduler="inline"``) or as Dask tasks (a
``LocalCluster`` by default, or an existing cluster's address). Each finished
run is written to ``<out>/runs/<algorithm>-seed<seed>.json`` as it arrives; a
rerun with the same settings skips the runs already there.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import signal
import sys
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable, Dict, Iterator, List, Optional, Sequence, Tuple

import numpy as np
import polars as pl

from . import _core
from .config import SimConfig
from .contours import CONTOUR_NAMES

__all__ = [
    "StudySpec",
    "RunResult",
    "iterations_for_budget",
    "initial_population",
    "run_task",
    "run_study",
    "summary_statistics",
    "pairwise_ranksums",
    "friedman",
    "local_cluster",
    "ClusterMap",
    "Pending",
]

ALGORITHMS = tuple(_core.ALGORITHMS)


@dataclass(frozen=True)
class StudySpec:
    """What to run. ``budget`` defaults to ``population * (iterations + 1)``."""

    algorithms: Tuple[str, ...] = ALGORITHMS
    seeds: Tuple[int, ...] = (0,)
    iterations: int = 200
    population: int = 30
    contours: Tuple[str, ...] = tuple(CONTOUR_NAMES)
    config: SimConfig = field(default_factory=SimConfig)
    budget: Optional[int] = None

    def __post_init__(self) -> None:
        if self.iterations < 1:
            raise ValueError(f"iterations: must be >= 1, got {self.iterations}")
        if self.population < 4:
            raise ValueError(f"population: must be >= 4 (GWO's minimum), got {self.population}")
        if not self.seeds:
            raise ValueError("seeds: need at least one seed")
        bad = [a for a in self.algorithms if a not in ALGORITHMS]
        if bad:
            raise ValueError(f"algorithms: unknown {bad[0]!r}; valid: {', '.join(ALGORITHMS)}")

    @property
    def evaluations(self) -> int:
        return self.budget if self.budget is not None else self.population * (self.iterations + 1)

    def tasks(self) -> List[Dict[str, Any]]:
        """One JSON-serialisable task per (algorithm, seed)."""
        cfg = self.config.to_toml()
        out = []
        for seed in self.seeds:
            for a in self.algorithms:
                t = {
                    "algorithm": a,
                    "seed": int(seed),
                    "population": self.population,
                    "iterations": iterations_for_budget(a, self.evaluations, self.population),
                    "budget": self.evaluations,
                    "contours": list(self.contours),
                    "config": cfg,
                }
                t["key"] = task_key(t)
                out.append(t)
        return out


def task_key(task: Dict[str, Any]) -> str:
    """A hash of everything that determines a run's result."""
    payload = {k: task[k] for k in sorted(task) if k != "key"}
    payload["version"] = _core.__version__
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:16]


def iterations_for_budget(algorithm: str, budget: int, population: int) -> int:
    """Update steps an algorithm needs to spend ``budget`` evaluations with its
    default settings: PSO and GWO ``budget/population - 1``; BBO
    ``(budget - population)/(population - 2)`` (its two elites are not
    re-evaluated); IWO by following its population growth from 10 plants
    (seeds per plant linear in rank from 5 to 0), capped at ``population``."""
    if algorithm in ("pso", "gwo"):
        return max(1, math.ceil(budget / population) - 1)
    if algorithm == "bbo":
        return max(1, math.ceil((budget - population) / (population - 2)))
    if algorithm == "iwo":
        m, spent, t = min(10, population), min(10, population), 0
        while spent < budget:
            seeds = sum(int(5 * (m - 1 - r) / (m - 1)) for r in range(m)) if m > 1 else 5
            spent += seeds
            m = min(population, m + seeds)
            t += 1
        return max(1, t)
    raise ValueError(f"algorithm: unknown {algorithm!r}")


def initial_population(seed: int, population: int, dim: int = 18) -> np.ndarray:
    """The common starting population of a seed: uniform in [0.1, 1.9]."""
    rng = np.random.default_rng([int(seed), 0x6A47])
    return rng.uniform(0.1, 1.9, size=(population, dim))


@dataclass(frozen=True)
class RunResult:
    algorithm: str
    seed: int
    fitness: float
    best: List[float]
    evaluations: int
    iterations: int
    history: Dict[str, List[float]]
    elapsed: float
    key: str

    @classmethod
    def from_dict(cls, d: Dict[str, Any]) -> RunResult:
        return cls(**{k: d[k] for k in cls.__dataclass_fields__})


PROGRESS_TOPIC = "gantry-rs-progress"


def _dask_progress(task: Dict[str, Any]) -> Callable[[Any], bool]:
    """A tune callback that reports progress to the Dask client as worker
    events (at most about four a second)."""
    from distributed import get_worker

    worker = get_worker()
    last = [0.0]

    def cb(p: Any) -> bool:
        now = time.monotonic()
        if now - last[0] > 0.25 or p.iteration >= task["iterations"]:
            last[0] = now
            worker.log_event(
                PROGRESS_TOPIC,
                {
                    "run": f"{task['algorithm']} s{task['seed']}",
                    "iteration": p.iteration,
                    "iterations": task["iterations"],
                    "best": p.best,
                },
            )
        return True

    return cb


def run_task(
    task: Dict[str, Any],
    progress: Optional[Callable[[Any], Any]] = None,
    dask_progress: bool = False,
) -> Dict[str, Any]:
    """Run one (algorithm, seed) task; a pure function of the task (Dask-safe).
    With ``dask_progress`` (on a Dask worker) it reports per-iteration
    progress to the client as worker events."""
    from .optim import tune

    if dask_progress:
        progress = _dask_progress(task)

    cfg = SimConfig.from_toml(task["config"])
    dim = cfg.dim
    init = initial_population(task["seed"], task["population"], dim)
    if cfg.tune_kc:
        lo, hi = cfg.kc_bounds
        init[:, 18] = lo + (hi - lo) * (init[:, 18] - 0.1) / 1.8
    r = tune(
        task["algorithm"],
        contours=task["contours"],
        config=cfg,
        iterations=task["iterations"],
        population=task["population"],
        seed=task["seed"],
        max_evaluations=task["budget"],
        initial=init,
        callback=progress,
    )
    h = r.history
    return asdict(
        RunResult(
            algorithm=task["algorithm"],
            seed=task["seed"],
            fitness=r.fitness,
            best=[float(v) for v in r.best.to_vector()],
            evaluations=r.evaluations,
            iterations=r.iterations,
            history={
                "iteration": h["iteration"].to_list(),
                "evaluations": h["evaluations"].to_list(),
                "best": h["best"].to_list(),
                "mean": h["mean"].to_list(),
            },
            elapsed=r.elapsed,
            key=task["key"],
        )
    )


def _result_path(out: Path, task: Dict[str, Any]) -> Path:
    return out / "runs" / f"{task['algorithm']}-seed{task['seed']}.json"


def _load_cached(out: Path, task: Dict[str, Any]) -> Optional[RunResult]:
    p = _result_path(out, task)
    if not p.is_file():
        return None
    try:
        d = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if d.get("key") != task["key"]:
        return None
    return RunResult.from_dict(d)


def _save(out: Path, task: Dict[str, Any], result: Dict[str, Any]) -> None:
    p = _result_path(out, task)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(result), encoding="utf-8")
    tmp.replace(p)


@dataclass
class StudyOutcome:
    results: List[RunResult]
    skipped: int
    failed: List[Tuple[str, str]]
    wall: float


class _Bar:
    """A one-line per-iteration bar on a terminal; silent otherwise."""

    def __init__(self, label: str, total: int, enabled: bool) -> None:
        self.label, self.total, self.enabled = label, total, enabled

    def __call__(self, p: Any) -> bool:
        if self.enabled:
            n = min(p.iteration + 1, self.total + 1)
            width = 30
            fill = int(width * n / (self.total + 1))
            sys.stderr.write(
                f"\r  {self.label} [{'=' * fill}{' ' * (width - fill)}] "
                f"{p.evaluations} evals, best {p.best:.4g}"
            )
            sys.stderr.flush()
        return True

    def close(self) -> None:
        if self.enabled:
            sys.stderr.write("\r" + " " * 100 + "\r")


def run_study(
    spec: StudySpec,
    out: Path,
    scheduler: Optional[str] = None,
    log: Callable[[str], None] = lambda s: print(s, file=sys.stderr, flush=True),
    n_workers: int = 2,
) -> StudyOutcome:
    """Run every task not already in ``out/runs``; return all results.

    ``scheduler``: None for a Dask ``LocalCluster`` with ``n_workers``
    processes, ``"inline"`` to run in this process, or a Dask scheduler
    address such as ``tcp://host:8786``.
    """
    out = Path(out)
    t0 = time.perf_counter()
    tasks = spec.tasks()
    results: Dict[str, RunResult] = {}
    todo = []
    for t in tasks:
        cached = _load_cached(out, t)
        if cached is not None:
            results[t["key"]] = cached
        else:
            todo.append(t)
    skipped = len(tasks) - len(todo)
    if skipped:
        log(f"{skipped} of {len(tasks)} runs already in {out / 'runs'}; skipping them")
    failed: List[Tuple[str, str]] = []
    done = skipped

    def report(t: Dict[str, Any], r: Dict[str, Any]) -> None:
        nonlocal done
        done += 1
        _save(out, t, r)
        results[t["key"]] = RunResult.from_dict(r)
        log(
            f"[{done}/{len(tasks)}] {t['algorithm']} seed {t['seed']}: fitness {r['fitness']:.4f} "
            f"({r['evaluations']} evaluations, {r['elapsed']:.1f} s)"
        )

    if todo and scheduler == "inline":
        tty = sys.stderr.isatty()
        for t in todo:
            bar = _Bar(f"{t['algorithm']} seed {t['seed']}", t["iterations"], tty)
            try:
                r = run_task(t, bar)
            finally:
                bar.close()
            report(t, r)
    elif todo:
        _run_dask(todo, scheduler, n_workers, report, failed, log)
    ordered = [results[t["key"]] for t in tasks if t["key"] in results]
    return StudyOutcome(ordered, skipped, failed, time.perf_counter() - t0)


def _dask() -> Any:
    try:
        import dask.distributed
    except ImportError:  # pragma: no cover - exercised by users without the extra
        raise ImportError(
            "the study runs on Dask by default; install the extra with "
            "pip install 'gantry_rs[report]' (or pass --scheduler inline)"
        ) from None
    return dask.distributed


class ClusterMap:
    """A parallel ``map`` on a Dask client: ``cmap(fn, *iterables)`` returns
    ``[fn(*args), ...]`` in order; ``cmap.submit(fn, *iterables)`` starts the
    same work and returns at once, with a :class:`Pending` to wait on."""

    def __init__(self, client: Any) -> None:
        self._client = client

    def __call__(self, fn: Callable[..., Any], *iterables: Any) -> List[Any]:
        return self.submit(fn, *iterables).result()

    def submit(self, fn: Callable[..., Any], *iterables: Any) -> Pending:
        return Pending(self._client, self._client.map(fn, *iterables, pure=False))


class Pending:
    """Work started by :meth:`ClusterMap.submit`."""

    def __init__(self, client: Any, futures: List[Any]) -> None:
        self._client = client
        self._futures = futures

    def result(self) -> List[Any]:
        """Wait for every result (in order); re-raises a task's exception."""
        return self._client.gather(self._futures)

    def cancel(self) -> None:
        """Drop the tasks that have not finished."""
        self._client.cancel(self._futures)


@contextlib.contextmanager
def local_cluster(n_workers: int) -> Iterator[Tuple[str, ClusterMap]]:
    """A Dask ``LocalCluster`` of ``n_workers`` single-threaded processes (each
    run's population evaluation is parallel itself): yields its scheduler
    address and a :class:`ClusterMap` on it; closed on exit."""
    dd = _dask()
    cluster = dd.LocalCluster(
        n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=None
    )
    client = dd.Client(cluster)
    try:
        yield cluster.scheduler_address, ClusterMap(client)
    finally:
        with _sigint_deferred():
            client.close()
            cluster.close()


def sigint_is_ours() -> bool:
    """Whether this code may install a SIGINT handler: in the main thread, and
    Ctrl-C not ignored (a background job's SIGINT is, and stays so)."""
    return threading.current_thread() is threading.main_thread() and signal.getsignal(
        signal.SIGINT
    ) not in (signal.SIG_IGN, None)


@contextlib.contextmanager
def _sigint_deferred() -> Iterator[None]:
    """Ctrl-C inside is held until the block ends, then raised: interrupted,
    Dask's shutdown waits out its timeouts (seconds) instead of stopping."""
    if not sigint_is_ours():
        yield
        return
    held: List[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: held.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if held:
        raise KeyboardInterrupt


def _run_dask(todo, scheduler, n_workers, report, failed, log) -> None:
    if scheduler is None:
        with local_cluster(n_workers) as (address, _):
            _run_dask(todo, address, n_workers, report, failed, log)
        return
    dd = _dask()
    Client, as_completed = dd.Client, dd.as_completed
    client = Client(scheduler)
    tty = sys.stderr.isatty()
    status: Dict[str, str] = {}

    def show(event: Any) -> None:
        _, msg = event
        status[msg["run"]] = f"{msg['run']} {msg['iteration']}/{msg['iterations']}"
        sys.stderr.write("\r  " + " | ".join(status.values())[:150].ljust(150))
        sys.stderr.flush()

    try:
        if tty:
            client.subscribe_topic(PROGRESS_TOPIC, show)
        futures = {}
        for t in todo:
            f = client.submit(
                run_task, t, None, tty, key=f"gantry-{t['key']}", retries=1, pure=False
            )
            futures[f] = t
        for f in as_completed(list(futures)):
            t = futures[f]
            status.pop(f"{t['algorithm']} s{t['seed']}", None)
            if tty:
                sys.stderr.write("\r" + " " * 152 + "\r")
            try:
                report(t, f.result())
            except Exception as e:  # a task failed twice: report it, keep the rest
                failed.append((f"{t['algorithm']}-seed{t['seed']}", repr(e)))
                log(f"FAILED {t['algorithm']} seed {t['seed']} (after one retry): {e!r}")
    finally:
        client.close()


# ------------------------------------------------------------------ statistics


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


def friedman(results: Sequence[RunResult]) -> Dict[str, Any]:
    """Friedman test over the seeds that every algorithm finished: mean rank
    per algorithm (1 = best), the statistic and p-value (None with fewer than
    three algorithms or two seeds)."""
    from scipy import stats

    by = _by_algorithm(results)
    algs = list(by)
    common = sorted(set.intersection(*(set(v) for v in by.values()))) if by else []
    if not common:
        return {"mean_rank": {}, "statistic": None, "pvalue": None, "seeds": 0}
    table = np.array([[by[a][s] for a in algs] for s in common])
    ranks = np.apply_along_axis(stats.rankdata, 1, table)
    mean_rank = {a: float(ranks[:, i].mean()) for i, a in enumerate(algs)}
    stat = p = None
    if len(algs) >= 3 and len(common) >= 2:
        res = stats.friedmanchisquare(*[table[:, i] for i in range(len(algs))])
        stat, p = float(res.statistic), float(res.pvalue)
    return {"mean_rank": mean_rank, "statistic": stat, "pvalue": p, "seeds": len(common)}
