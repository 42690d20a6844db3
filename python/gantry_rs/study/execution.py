"""Running a study: each task in-process or on Dask, each finished run
written to ``<out>/runs/`` as it arrives and reused by a rerun with the same
settings, progress on a terminal, and the local cluster the study and the
report share."""

from __future__ import annotations

import contextlib
import json
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Callable, Dict, Iterator, List, Optional, Tuple

from ..config import SimConfig
from ..params import _DIM
from .interrupt import _sigint_deferred
from .spec import StudySpec, initial_population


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
        if now - last[0] > 0.25 or p.evaluations >= task["budget"]:
            last[0] = now
            worker.log_event(
                PROGRESS_TOPIC,
                {
                    "run": f"{task['algorithm']} s{task['seed']}",
                    "evaluations": p.evaluations,
                    "budget": task["budget"],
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
    from ..optim import tune

    if dask_progress:
        progress = _dask_progress(task)

    cfg = SimConfig.from_toml(task["config"])
    dim = cfg.dim
    init = initial_population(task["seed"], task["population"], dim)
    # The draw is in the gains' box [0.1, 1.9]; kc and the log10 scales, when
    # tuned, take the same uniform draw mapped onto their own boxes.
    lower, upper = cfg._sim.parameter_bounds()  # type: ignore[attr-defined]
    for j in range(_DIM, dim):
        lo, hi = lower[j], upper[j]
        init[:, j] = lo + (hi - lo) * (init[:, j] - 0.1) / 1.8
    r = tune(
        task["algorithm"],
        contours=task["contours"],
        config=cfg,
        population=task["population"],
        seed=task["seed"],
        max_evaluations=task["budget"],
        initial=init,
        callback=progress,
        early_abandoning=task.get("early_abandoning", True),
    )
    h = r.history
    return asdict(
        RunResult(
            algorithm=task["algorithm"],
            seed=task["seed"],
            fitness=r.fitness,
            best=[float(v) for v in r.x],
            evaluations=r.evaluations,
            iterations=r.iterations,
            history={
                "iteration": h["iteration"].to_list(),
                "evaluations": h["evaluations"].to_list(),
                "best": h["best"].to_list(),
                "mean": h["mean"].to_list(),
                "abandoned": h["abandoned"].to_list(),
                "abandoned_work": h["abandoned_work"].to_list(),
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
    """A one-line bar of evaluations against the budget on a terminal;
    silent otherwise."""

    def __init__(self, label: str, total: int, enabled: bool) -> None:
        self.label, self.total, self.enabled = label, max(int(total), 1), enabled

    def __call__(self, p: Any) -> bool:
        if self.enabled:
            n = min(p.evaluations, self.total)
            width = 30
            fill = int(width * n / self.total)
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
            bar = _Bar(f"{t['algorithm']} seed {t['seed']}", t["budget"], tty)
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
        status[msg["run"]] = f"{msg['run']} {msg['evaluations']}/{msg['budget']}"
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
