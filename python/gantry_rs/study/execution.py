"""Running a study: each task in-process, on a pool of local worker
processes or on Dask, each finished run written to ``<out>/runs/`` as it
arrives and reused by a rerun with the same settings, progress on a
terminal, and the local pool the study and the report share."""

from __future__ import annotations

import concurrent.futures
import contextlib
import json
import math
import multiprocessing
import signal
import sys
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Callable, Dict, Iterator, List, Optional, Sequence, Tuple, Union

from .. import _core
from .._core import GantryError
from .._progress import Bar
from ..config import SimConfig
from ..params import BOUNDS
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
    #: The controller law tuned (docs/controllers.md).
    controller: str = "fofpid"
    #: The best gains' metrics (:func:`best_summary`), from the run itself.
    summary: Optional[Dict[str, Any]] = None

    @classmethod
    def from_dict(cls, d: Dict[str, Any]) -> RunResult:
        optional = {"controller": "fofpid", "summary": None}
        return cls(
            **{k: d[k] for k in cls.__dataclass_fields__ if k not in optional},
            **{k: d.get(k, v) for k, v in optional.items()},
        )


def best_summary(metrics: Any) -> Dict[str, Any]:
    """Of a run's best gains, from their metrics table (one row per contour
    and the average): the average ATE and contour error, the largest sync
    error, the worst axis's RMS du on any contour (V/sample), and whether
    they chatter on one."""
    import polars as pl

    per = metrics.filter(pl.col("contour") != "average")
    avg = metrics.filter(pl.col("contour") == "average").row(0, named=True)
    return {
        "ate": float(avg["ate"]),
        "contour_error_mean": float(avg["contour_error_mean"]),
        "max_sync": float(per["max_sync"].max()),
        "du_rms_worst": max(float(per[c].max()) for c in ("du_rms_x", "du_rms_ym", "du_rms_ys")),
        "chatter": bool(per["chatter"].any()),
    }


PROGRESS_TOPIC = "gantry-rs-progress"

#: In a :class:`LocalPool` worker, the queue its runs' progress goes to.
_EVENTS: Any = None


def _pool_worker_init(events: Any) -> None:
    """A :class:`LocalPool` worker's start: Ctrl-C is the parent's to handle
    (it stops the workers), and progress goes to ``events``."""
    global _EVENTS
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _EVENTS = events


def _run_label(task: Dict[str, Any]) -> str:
    """A run's name on the progress line and in its progress events ("gwo s0",
    "pid gwo s0"): the events and the line's bookkeeping must name a run
    alike."""
    law = f"{task['controller']} " if "controller" in task else ""
    return f"{law}{task['algorithm']} s{task['seed']}"


def _run_title(task: Dict[str, Any]) -> str:
    """A run's name in the log ("gwo seed 0", "pid gwo seed 0")."""
    law = f"{task['controller']} " if "controller" in task else ""
    return f"{law}{task['algorithm']} seed {task['seed']}"


def _run_name(task: Dict[str, Any]) -> str:
    """A run's name in file names and failure lists ("gwo-seed0",
    "pid-gwo-seed0")."""
    law = f"{task['controller']}-" if "controller" in task else ""
    return f"{law}{task['algorithm']}-seed{task['seed']}"


def _event_progress(
    task: Dict[str, Any], send: Callable[[Dict[str, Any]], Any]
) -> Callable[[Any], bool]:
    """A tune callback that sends progress events to the study's process (at
    most about four a second)."""
    last = [0.0]

    def cb(p: Any) -> bool:
        now = time.monotonic()
        if now - last[0] > 0.25 or p.evaluations >= task["budget"]:
            last[0] = now
            send(
                {
                    "run": _run_label(task),
                    "evaluations": p.evaluations,
                    "budget": task["budget"],
                    "best": p.best,
                }
            )
        return True

    return cb


def run_task(
    task: Dict[str, Any],
    progress: Optional[Callable[[Any], Any]] = None,
    events: Optional[str] = None,
) -> Dict[str, Any]:
    """Run one (algorithm, seed) task; a pure function of the task (safe to
    run on any worker). ``events`` sends per-iteration progress to the
    study's process: ``"pool"`` on a :class:`LocalPool` worker, ``"dask"``
    on a Dask worker (as worker events under :data:`PROGRESS_TOPIC`)."""
    from ..optim import tune

    if events == "dask":
        from distributed import get_worker

        worker = get_worker()
        progress = _event_progress(task, lambda m: worker.log_event(PROGRESS_TOPIC, m))
    elif events == "pool" and _EVENTS is not None:
        progress = _event_progress(task, _EVENTS.put)
    elif events is not None:
        raise ValueError(f"events: expected 'pool', 'dask' or None, got {events!r}")

    cfg = SimConfig.from_toml(task["config"])
    dim = cfg.dim
    init = initial_population(task["seed"], task["population"], dim)
    # The draw is in the FOFPID gains' box [0.1, 1.9]; every entry with
    # another box (kc and the log10 scales when tuned, a baseline law's
    # gains) takes the same uniform draw mapped onto its own box.
    lower, upper = cfg._sim.parameter_bounds()  # type: ignore[attr-defined]
    for j in range(dim):
        lo, hi = lower[j], upper[j]
        if (lo, hi) != BOUNDS:
            # 1.8, the box's width as written (1.9 - 0.1 rounds below it).
            init[:, j] = lo + (hi - lo) * (init[:, j] - BOUNDS[0]) / 1.8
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
            controller=cfg.controller,
            summary=best_summary(r.metrics),
        )
    )


def _result_path(out: Path, task: Dict[str, Any]) -> Path:
    return out / "runs" / f"{_run_name(task)}.json"


def _load_cached(out: Path, task: Dict[str, Any]) -> Optional[RunResult]:
    p = _result_path(out, task)
    if not p.is_file():
        return None
    try:
        d = json.loads(_core.read_input(p, p.name, "config"))
    except (GantryError, ValueError):
        return None
    if not isinstance(d, dict) or d.get("key") != task["key"]:
        return None
    try:
        r = RunResult.from_dict(d)
        dim = SimConfig.from_toml(task["config"]).dim
        ok = (
            isinstance(r.best, list)
            and len(r.best) == dim
            and all(isinstance(v, (int, float)) and math.isfinite(v) for v in r.best)
            and isinstance(r.fitness, (int, float))
            and isinstance(r.history, dict)
            and all(isinstance(v, list) for v in r.history.values())
            and isinstance(r.evaluations, int)
            and (
                r.summary is None
                or isinstance(r.summary, dict)
                and all(isinstance(v, (int, float)) for v in r.summary.values())
            )
        )
    except (KeyError, TypeError, GantryError):
        ok = False
    # A damaged record (edited, or from another version) is run again, as a
    # missing or truncated one is.
    return r if ok else None


def _save(out: Path, task: Dict[str, Any], result: Dict[str, Any]) -> None:
    p = _result_path(out, task)
    p.parent.mkdir(parents=True, exist_ok=True)
    _core.write_atomic(p, json.dumps(result).encode("utf-8"))


@dataclass
class StudyOutcome:
    results: List[RunResult]
    skipped: int
    failed: List[Tuple[str, str]]
    wall: float


def run_study(
    spec: StudySpec,
    out: Path,
    scheduler: Union[None, str, LocalPool] = None,
    log: Callable[[str], None] = lambda s: print(s, file=sys.stderr, flush=True),
    n_workers: int = 2,
    idle: Sequence[Tuple[Callable[..., Any], Tuple[Any, ...]]] = (),
) -> StudyOutcome:
    """Run every task not already in ``out/runs``; return all results.

    ``idle``: calls ``(fn, args)`` queued on a :class:`LocalPool` passed as
    ``scheduler`` behind every run, so that a worker takes one only when no
    run is left for it to start (the report's warm-up while the last runs
    end). Their results and failures are ignored; other schedulers skip
    them.

    ``scheduler``: None for a :class:`LocalPool` of ``n_workers`` processes
    (started here and closed on return), a :class:`LocalPool` to run on,
    ``"inline"`` to run in this process, or a Dask scheduler address such as
    ``tcp://host:8786``. The pool's workers are spawned, fresh interpreters
    that import the calling script's main module: a script that runs a
    study on it keeps its top-level work under
    ``if __name__ == "__main__":``.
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
            f"[{done}/{len(tasks)}] {_run_title(t)}: fitness {r['fitness']:.4f} "
            f"({r['evaluations']} evaluations, {r['elapsed']:.1f} s)"
        )

    if todo and scheduler == "inline":
        tty = sys.stderr.isatty()
        for t in todo:
            bar = Bar(_run_title(t), t["budget"], tty)
            try:
                r = run_task(t, bar)
            finally:
                bar.close()
            report(t, r)
    elif todo and isinstance(scheduler, LocalPool):
        _run_pool(todo, scheduler, report, failed, log, idle)
    elif todo and scheduler is None:
        with local_pool(n_workers) as pool:
            _run_pool(todo, pool, report, failed, log)
    elif todo:
        _run_dask(todo, scheduler, report, failed, log)
    ordered = [results[t["key"]] for t in tasks if t["key"] in results]
    return StudyOutcome(ordered, skipped, failed, time.perf_counter() - t0)


def _dask() -> Any:
    try:
        import dask.distributed
    except ImportError:  # pragma: no cover - exercised by users without the extra
        raise ImportError(
            "--scheduler with an address runs on Dask; install it with "
            "pip install 'gantry_rs[dask]' (or use the default local pool, "
            "or --scheduler inline)"
        ) from None
    return dask.distributed


class Pending:
    """Work started by :meth:`LocalPool.submit`: futures to wait on, in order."""

    def __init__(self, futures: List[Any]) -> None:
        self._futures = futures

    def result(self) -> List[Any]:
        """Wait for every result (in order); re-raises a task's exception."""
        return [f.result() for f in self._futures]

    def cancel(self) -> None:
        """Drop the tasks that have not started."""
        for f in self._futures:
            f.cancel()


class LocalPool:
    """``n_workers`` worker processes on this machine (fresh interpreters,
    started on demand) for a study's runs and its report's figures.

    A parallel ``map``: ``pool(fn, *iterables)`` returns ``[fn(*args), ...]``
    in order; ``pool.submit(fn, *iterables)`` starts the same work and
    returns at once, with a :class:`Pending` to wait on. The workers ignore
    Ctrl-C; :meth:`close` (the exit of :func:`local_pool`) stops them, at
    once if work is still running."""

    def __init__(self, n_workers: int) -> None:
        if not isinstance(n_workers, int) or isinstance(n_workers, bool) or n_workers < 1:
            raise ValueError(f"n_workers: must be an integer >= 1, got {n_workers!r}")
        self.n_workers = n_workers
        self._ctx = multiprocessing.get_context("spawn")
        self.events = self._ctx.SimpleQueue()
        self._executor = self._new_executor()
        self._futures: List[Any] = []
        self._closed = False

    def _new_executor(self) -> Any:
        return ProcessPoolExecutor(
            self.n_workers,
            mp_context=self._ctx,
            initializer=_pool_worker_init,
            initargs=(self.events,),
        )

    def submit_one(self, fn: Callable[..., Any], *args: Any) -> Any:
        """One call ``fn(*args)`` on a worker: its ``concurrent.futures``
        future. A pool broken by a worker's death is replaced first; a
        closed pool raises :class:`RuntimeError`."""
        if self._closed:
            raise RuntimeError(
                "LocalPool: closed (its local_pool block has ended or close() was "
                "called); start another with gantry_rs.study.local_pool(n_workers)"
            )
        try:
            f = self._executor.submit(fn, *args)
        except BrokenProcessPool:
            self._stop(self._executor)
            self._executor = self._new_executor()
            f = self._executor.submit(fn, *args)
        self._futures = [g for g in self._futures if not g.done()]
        self._futures.append(f)
        return f

    def submit(self, fn: Callable[..., Any], *iterables: Any) -> Pending:
        return Pending([self.submit_one(fn, *args) for args in zip(*iterables)])

    def __call__(self, fn: Callable[..., Any], *iterables: Any) -> List[Any]:
        return self.submit(fn, *iterables).result()

    @staticmethod
    def _stop(executor: Any) -> None:
        # The workers are terminated rather than waited for: a run in hand
        # would otherwise go on to its end (Python 3.14 has
        # terminate_workers() for this; earlier ones keep them here).
        procs = list((getattr(executor, "_processes", None) or {}).values())
        # The executor's own thread also joins the workers: until it has
        # ended, a worker it reaped can still look alive here (each join
        # sees the other's waitpid fail), so it is waited for below.
        manager = getattr(executor, "_executor_manager_thread", None)
        executor.shutdown(wait=False, cancel_futures=True)
        # A worker the executor started meanwhile is stopped too.
        procs += [
            p for p in (getattr(executor, "_processes", None) or {}).values() if p not in procs
        ]
        for p in procs:
            if p.is_alive():
                p.terminate()
        for p in procs:
            p.join(5.0)
        # One still there after 5 s (a loaded machine, a worker not yet
        # through its start) is killed: it holds nothing of the study's.
        for p in procs:
            if p.is_alive():
                p.kill()
                p.join(5.0)
        if manager is not None:
            manager.join(5.0)

    def close(self, wait: bool = True) -> None:
        """Shut the pool down: with ``wait``, once the work submitted has
        ended; without, at once. Either way the workers are then terminated:
        idle, they have nothing to lose, and their interpreters' own
        shutdown took about 0.5 s."""
        if self._closed:
            return
        self._closed = True
        if wait:
            concurrent.futures.wait(self._futures)
        self._stop(self._executor)
        self._futures = []
        self.events.close()


@contextlib.contextmanager
def local_pool(n_workers: int) -> Iterator[LocalPool]:
    """A :class:`LocalPool` of ``n_workers`` processes, closed on exit: at
    once (its workers terminated) if the block raised, Ctrl-C included."""
    pool = LocalPool(n_workers)
    try:
        yield pool
    except BaseException:
        with _sigint_deferred():
            pool.close(wait=False)
        raise
    with _sigint_deferred():
        pool.close(wait=True)


def _show_progress(status: Dict[str, str], msg: Dict[str, Any]) -> None:
    status[msg["run"]] = f"{msg['run']} {msg['evaluations']}/{msg['budget']}"
    sys.stderr.write("\r  " + " | ".join(status.values())[:150].ljust(150))
    sys.stderr.flush()


def _run_pool(todo, pool: LocalPool, report, failed, log, idle=()) -> None:
    """The tasks on a :class:`LocalPool`, each retried once if it fails
    (a worker's death included: the pool is replaced)."""
    tty = sys.stderr.isatty()
    status: Dict[str, str] = {}
    finished: set = set()  # runs whose late events must not return to the line
    lock = threading.Lock()

    def listen() -> None:
        while True:
            try:
                msg = pool.events.get()
            except (EOFError, OSError):  # the pool closed its queue: the study is over
                return
            if msg is None:
                return
            if tty:
                with lock:
                    if msg["run"] not in finished:
                        _show_progress(status, msg)

    listener = threading.Thread(target=listen, name="gantry-progress", daemon=True)
    listener.start()
    events = "pool" if tty else None
    futures: Dict[Any, Tuple[Dict[str, Any], int]] = {}
    try:
        # Submitted inside the try: an interruption while thousands are
        # submitted still stops the listener and cancels what was submitted.
        for t in todo:
            futures[pool.submit_one(run_task, t, None, events)] = (t, 1)
        for fn, args in idle:
            pool.submit_one(fn, *args)
        while futures:
            done, _ = wait(list(futures), return_when=FIRST_COMPLETED)
            for f in done:
                t, attempt = futures.pop(f)
                with lock:
                    run = _run_label(t)
                    finished.add(run)
                    status.pop(run, None)
                    if tty:
                        sys.stderr.write("\r" + " " * 152 + "\r")
                try:
                    r = f.result()
                except Exception as e:
                    if attempt < 2:
                        with lock:
                            finished.discard(run)
                        futures[pool.submit_one(run_task, t, None, events)] = (t, attempt + 1)
                        continue
                    failed.append((_run_name(t), repr(e)))
                    log(f"FAILED {_run_title(t)} (after one retry): {e!r}")
                    continue
                report(t, r)
    finally:
        pool.events.put(None)
        listener.join(1.0)


#: Seconds a Dask scheduler has to complete its handshake.
CONNECT_TIMEOUT = 20.0


def _connect(Client: Any, address: str, timeout: Optional[float] = None) -> Any:
    """A Dask client of the scheduler at ``address``, or ``ConnectionError``
    naming it. The connection is made on a helper thread with a deadline
    (``timeout``, :data:`CONNECT_TIMEOUT` when None, read at the call): a
    listener that is not a Dask scheduler (a web server, say) accepts the
    connection and then never answers, and Dask's own handshake waited for
    it without end."""
    if timeout is None:
        timeout = CONNECT_TIMEOUT
    box: Dict[str, Any] = {}

    def connect() -> None:
        try:
            box["client"] = Client(address, timeout=timeout)
        except BaseException as e:  # noqa: BLE001 - reported to the caller
            box["error"] = e

    th = threading.Thread(target=connect, name="gantry-rs-dask-connect", daemon=True)
    th.start()
    th.join(timeout + 5.0)
    if th.is_alive():
        raise ConnectionError(
            f"--scheduler: {address} accepted a connection but did not answer as a Dask "
            f"scheduler within {timeout + 5.0:.0f} s"
        )
    if "error" in box:
        e = box["error"]
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise ConnectionError(
            f"--scheduler: cannot use {address} as a Dask scheduler: {first[:200]}"
        ) from None
    return box["client"]


def _run_dask(todo, scheduler, report, failed, log) -> None:
    dd = _dask()
    Client, as_completed = dd.Client, dd.as_completed
    client = _connect(Client, scheduler)
    tty = sys.stderr.isatty()
    status: Dict[str, str] = {}

    def show(event: Any) -> None:
        _show_progress(status, event[1])

    try:
        if tty:
            client.subscribe_topic(PROGRESS_TOPIC, show)
        futures = {}
        for t in todo:
            f = client.submit(
                run_task,
                t,
                None,
                "dask" if tty else None,
                key=f"gantry-{t['key']}",
                retries=1,
                pure=False,
            )
            futures[f] = t
        for f in as_completed(list(futures)):
            t = futures[f]
            status.pop(_run_label(t), None)
            if tty:
                sys.stderr.write("\r" + " " * 152 + "\r")
            try:
                report(t, f.result())
            except Exception as e:  # a task failed twice: report it, keep the rest
                failed.append((_run_name(t), repr(e)))
                log(f"FAILED {_run_title(t)} (after one retry): {e!r}")
    finally:
        client.close()
