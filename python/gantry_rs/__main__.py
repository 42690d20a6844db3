"""Command line: gantry-rs (installed by pip; also python -m gantry_rs).

The subcommands tune, resume, simulate, evaluate, identify, export and
config are the core's command line: the same code, flags and behaviour as
the gantry-tune binary's. reproduce, presets, calibrate-paper and
identify --demo are the Python package's own. gantry-rs COMMAND --help
gives a command's options.
Exit codes: 0 done, 2 bad arguments, 130 interrupted, 1 other failure.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import importlib.util
import os
import signal
import socket
import sys
import threading
import time
from pathlib import Path
from typing import Any, Dict, Iterator, List, Optional, Tuple

import polars as pl

from . import _core
from ._core import GantryError
from .config import SimConfig


class UsageError(Exception):
    """A command-line input the command cannot run with: one line, exit 2."""


def _config(path: Optional[str], conventions: Optional[str], default: str = "spec") -> SimConfig:
    """The config of a command: ``--config``'s file, or the named
    conventions (``default`` when neither is given)."""
    if not path:
        return SimConfig.preset(conventions or default)
    if conventions is not None:
        raise UsageError(
            f"--conventions {conventions}: give either a preset or --config, not both "
            "(a config file holds every setting; it may start from one with "
            'preset = "paper")'
        )
    try:
        text = _core.read_input(path, "--config", "config")
    except GantryError as e:
        raise UsageError(str(e)) from None
    try:
        return SimConfig.from_toml(text)
    except GantryError as e:
        raise UsageError(f"--config {path}: {e}") from None


def _output_dir(path: str) -> Path:
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out: {path} exists and is not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise UsageError(f"--out: cannot create {path}: {e.strerror or e}") from None
    # One writer per output directory, until the command ends (main lets
    # it go): a second process is told another one is writing there.
    _LOCKS.append(_core.OutputLock(out, "--out"))
    return out


def _check_study_dir(out: Path) -> None:
    """A study writes report.md, tables/ and the rest into ``out``: refuse a
    directory that holds files and is not a study's (someone's own
    report.md, or a tuning run's directory), rather than write over them."""
    if not out.is_dir() or not any(out.iterdir()):
        return
    if (out / "checkpoint.json").exists() or (out / "best.json").exists():
        raise UsageError(
            f"--out: {out} is a tuning run's directory; give the study a directory of its own"
        )
    if not any((out / f).exists() for f in ("manifest.json", "study.json", "runs")):
        raise UsageError(
            f"--out: {out} is not empty and is not a study's directory (no manifest.json); "
            "choose a new or empty directory"
        )


#: The output directories' locks the running command holds.
_LOCKS: List[Any] = []


#: The Dask address schemes a study connects over (a TCP connection each).
_SCHEMES = ("tcp", "tls", "ws", "wss")


def _check_scheduler(address: str, timeout: float = 5.0) -> None:
    """Fail fast, naming the address, when it is not one a study can use or
    nothing listens there (Dask itself would retry for 30 s and then raise a
    traceback). A listener that is not a Dask scheduler is met by the
    study's bounded handshake."""
    if address == "inline":
        return
    scheme, sep, rest = address.partition("://")
    host, _, port = rest.rpartition(":")
    if not sep or scheme not in _SCHEMES or not host or not port.isdigit():
        raise UsageError(
            f"--scheduler: expected 'inline' or a Dask scheduler address "
            f"({', '.join(s + '://host:port' for s in _SCHEMES)}), got {address[:200]!r}"
        )
    if importlib.util.find_spec("distributed") is None:
        raise UsageError(
            f"--scheduler {address}: a Dask scheduler needs Dask, which is not installed: "
            "pip install 'gantry_rs[dask]'"
        )
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except OSError as e:
        raise UsageError(
            f"--scheduler: cannot reach the Dask scheduler at {address}: {e.strerror or e}"
        ) from None


def cmd_presets(args: argparse.Namespace) -> int:
    from .report import presets_table

    t0 = time.perf_counter()
    table = presets_table(_config(args.config, args.conventions, "paper"))
    with pl.Config(tbl_rows=-1, tbl_cols=-1, float_precision=4, tbl_width_chars=200):
        print("Paper Table 4 gains simulated here (ate, tesd, itae) beside Table 5 (paper_*)")
        print(table)
    print(f"4 presets x 4 contours in {time.perf_counter() - t0:.2f} s", file=sys.stderr)
    if args.out:
        table.write_csv(args.out)
    return 0


def cmd_identify(args: argparse.Namespace) -> int:
    from .identify import demo, demo_identifications

    if args.demo:
        # Checked before the demo's minute of work, not after it.
        if args.tune and args.tune.lower() not in _core.ALGORITHMS:
            raise UsageError(
                f"--tune: unknown algorithm {args.tune!r}; valid: {', '.join(_core.ALGORITHMS)}"
            )
        if args.noise is not None and not (args.noise >= 0 and args.noise < float("inf")):
            raise UsageError(f"--noise: must be a finite number >= 0, got {args.noise}")
        if args.save:
            from .identify import demo_experiments, save_experiments

            paths = save_experiments(demo_experiments(noise=args.noise, seed=args.seed), args.save)
            print("wrote " + ", ".join(str(p) for p in paths), file=sys.stderr)
        fits = demo_identifications(noise=args.noise, seed=args.seed)
        table, wall = demo(noise=args.noise, seed=args.seed, figure=args.figure, fits=fits)
        with pl.Config(tbl_rows=-1, tbl_cols=-1, float_precision=6, tbl_width_chars=200):
            print(
                "The paper's plant (eq. 8-12) identified from PRBS experiments: noise-free, "
                f"then with {args.noise} um noise and 1 um quantisation"
            )
            print(table)
        print(f"noisy identification of the five models: {wall:.2f} s", file=sys.stderr)
        if args.figure:
            print(f"wrote the Bode plots and step responses to {args.figure}", file=sys.stderr)
        if args.tune:
            from .config import Plant
            from .identify import tune_identified

            result, check = tune_identified(fits[1], Plant(), args.tune.lower(), seed=args.seed)
            print(
                f"\n{args.tune.upper()} tuned on the noisy identification "
                f"({result.evaluations} evaluations, {result.elapsed:.1f} s), checked on the "
                "paper's plant and on 10 plants drawn from the fit's uncertainty:"
            )
            with pl.Config(tbl_rows=-1, float_precision=4):
                print(check)
        return 0
    raise UsageError(
        "identify: give a CSV of your experiment (gantry-rs identify DATA.csv) or --demo"
    )


def cmd_experiments(args: argparse.Namespace) -> int:
    """``calibrate-paper --experiments``: Table 6 as the held-out test."""
    from .experiments import fit_experiments

    if args.budget < 6:
        raise UsageError(f"--budget: must be >= 6, got {args.budget}")
    config = _config(args.config, None, "paper") if args.config else None
    out = _output_dir(args.out)
    t0 = time.perf_counter()
    fit = fit_experiments(config, budget=args.budget, seed=args.seed, progress=sys.stderr.isatty())
    fit.cells.write_csv(out / "experiments.csv")
    table = fit.cells.filter(pl.col("loop") == "realism").pivot(
        on="metric", index=["algorithm", "contour", "split"], values=["simulated", "machine"]
    )
    with pl.Config(tbl_rows=-1, tbl_cols=-1, float_precision=2, tbl_width_chars=200):
        print(table)
    print(fit.summary())
    print(
        f"done in {time.perf_counter() - t0:.1f} s ({fit.evaluations} settings): "
        f"{out / 'experiments.csv'}",
        file=sys.stderr,
    )
    return 0


def cmd_calibrate_paper(args: argparse.Namespace) -> int:
    if args.experiments:
        return cmd_experiments(args)
    from .calibration import (
        COUPLINGS,
        ITAE_MODES,
        PAPER_HYPOTHESIS,
        READINGS,
        calibrate,
        fig_ratios,
        fig_tracking,
        hypotheses,
        variations,
    )
    from .paper import TABLE5
    from .params import Params

    if args.iterations < 1:
        raise UsageError(f"--iterations: must be >= 1, got {args.iterations}")
    if args.population < 4:
        raise UsageError(f"--population: must be >= 4, got {args.population}")
    if args.restarts < 1:
        raise UsageError(f"--restarts: must be >= 1, got {args.restarts}")
    if args.settings and args.quick:
        raise UsageError("--settings and --quick: choose one")
    if args.seed < 0:
        raise UsageError(f"--seed: must be >= 0, got {args.seed}")
    if args.algorithm.lower() not in _core.ALGORITHMS:
        raise UsageError(
            f"--algorithm: unknown {args.algorithm!r}; valid: {', '.join(_core.ALGORITHMS)}"
        )
    config = _config(args.config, None)
    ate = {"tracking": ("tracking",), "contour": ("contour",), "both": ("tracking", "contour")}[
        args.ate
    ]
    if args.quick:
        # Two readings, two wirings, one ITAE mode, shared Y: the command's
        # shape in well under a minute.
        cands = hypotheses(
            ("literal", "mu-lambda"), ("superposition", "omitted"), ("mean",), (True,), ate
        )
        iterations, population, zoom = min(args.iterations, 12), min(args.population, 12), (0.5,)
    elif args.settings:
        # The recorded preset's hypothesis and each one-setting change of it.
        cands = variations(PAPER_HYPOTHESIS)
        iterations, population, zoom = args.iterations, args.population, (0.5, 0.1)
    else:
        cands = hypotheses(READINGS, COUPLINGS, ITAE_MODES, (True, False), ate)
        iterations, population, zoom = args.iterations, args.population, (0.5, 0.1)
    gains = {a: Params.paper(a) for a in ("PSO", "IWO", "BBO", "GWO")}
    out = _output_dir(args.out)
    print(
        f"calibrate-paper: {len(cands)} hypotheses, {args.algorithm} with population "
        f"{population} x {iterations} iterations, zoom {zoom} -> {out}",
        file=sys.stderr,
    )
    t0 = time.perf_counter()
    res = calibrate(
        gains,
        TABLE5,
        candidates=cands,
        config=config,
        algorithm=args.algorithm,
        iterations=iterations,
        population=population,
        restarts=args.restarts,
        zoom=zoom,
        seed=args.seed,
        progress=True,
    )
    ranking = res.ranking()
    cells = res.cells()
    ranking.write_csv(out / "ranking.csv")
    cells.write_csv(out / "cells.csv")
    figures = [out / "ratios.png", out / "tracking.png"]
    try:
        fig_ratios(cells, figures[0], f"best: {res.best.hypothesis.name}")
        fig_tracking(res, figures[1])
    except ImportError:
        figures = []
    with pl.Config(tbl_rows=-1, tbl_cols=-1, float_precision=3, tbl_width_chars=200):
        print(ranking.select("hypothesis", "train_factor", "held_out_factor").head(10))
        print(f"best: {res.best.hypothesis.name}; simulated / published per cell:")
        print(cells.pivot(on="metric", index=["algorithm", "contour", "split"], values="ratio"))
    print(
        f"done in {time.perf_counter() - t0:.1f} s: "
        + ", ".join(str(p) for p in [out / "ranking.csv", out / "cells.csv", *figures])
        + ("" if figures else " (no figures: matplotlib missing)"),
        file=sys.stderr,
    )
    return 0


@contextlib.contextmanager
def _scheduler(args: argparse.Namespace) -> Iterator[Tuple[Any, Any]]:
    """With the default scheduler, one pool of local worker processes for the
    study and the report's figures (drawn on its workers, which already hold
    the package); otherwise the given scheduler and no parallel map."""
    if args.scheduler is not None:
        yield args.scheduler, None
        return
    from .study import local_pool

    with local_pool(args.workers) as pool:
        yield pool, pool


@contextlib.contextmanager
def _sigint_until_seen(period: float = 1.0) -> Iterator[None]:
    """Ctrl-C raises ``KeyboardInterrupt`` as usual, and is sent again every
    ``period`` seconds until the code inside has seen it. Python drops a
    ``KeyboardInterrupt`` that lands in a garbage-collector callback (Dask's
    client registers one), which would leave the command running; and if the
    work inside ends first, the interrupt is raised on the way out."""
    from .study import sigint_is_ours

    if not sigint_is_ours():
        yield
        return
    requested = threading.Event()
    seen = threading.Event()

    def resend() -> None:
        if not seen.is_set():
            os.kill(os.getpid(), signal.SIGINT)

    def handler(signum: int, frame: Any) -> None:
        requested.set()
        if not seen.is_set():
            timer = threading.Timer(period, resend)
            timer.daemon = True
            timer.start()
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield
        if requested.is_set():
            raise KeyboardInterrupt
    except KeyboardInterrupt:
        seen.set()
        raise
    finally:
        seen.set()
        signal.signal(signal.SIGINT, previous)


def cmd_reproduce(args: argparse.Namespace) -> int:
    from .report import figures as report_figures
    from .report import require_report_extra, write_report
    from .study import StudySpec, run_study

    require_report_extra()
    iterations = args.iterations if args.iterations is not None else (10 if args.quick else 200)
    population = args.population if args.population is not None else (10 if args.quick else 30)
    if args.seeds < 1:
        raise UsageError(f"--seeds: must be >= 1, got {args.seeds}")
    if args.workers < 1:
        raise UsageError(f"--workers: must be >= 1, got {args.workers}")
    if not 0 <= args.held_out <= 10000:
        raise UsageError(f"--held-out: must be from 0 to 10000, got {args.held_out}")
    cores = os.cpu_count() or 1
    if args.workers > cores and args.scheduler is None:
        # More processes than cores only share them (21 on two cores took
        # 2.4 GB and 2.3 times as long): one per core.
        print(
            f"--workers {args.workers}: this machine has {cores} cores; using {cores}",
            file=sys.stderr,
        )
        args.workers = cores
    config = _config(args.config, args.conventions, "paper")
    if config.controller != "fofpid":
        raise UsageError(
            f"--config: the report compares the FOFPID with the paper, and the config's "
            f'controller is {config.controller!r}; keep controller = "fofpid" and tune the '
            f"others beside it with --controllers {config.controller}"
        )
    if args.tune_scales:
        config = config.replace(tune_scales=True)
    if args.objective is not None:
        config = config.replace(
            objective=dataclasses.replace(config.objective, kind=args.objective)
        )
    try:
        spec = StudySpec(
            algorithms=tuple(a.strip().lower() for a in args.algorithms.split(",")),
            seeds=tuple(range(args.seeds)),
            iterations=iterations,
            population=population,
            config=config,
            early_abandoning=not args.no_early_abandoning,
            controllers=(
                tuple(c.strip().lower() for c in args.controllers.split(","))
                if args.controllers is not None
                else None
            ),
        )
    except (ValueError, GantryError) as e:
        raise UsageError(f"--{e}") from None  # the field is the option's name
    if args.scheduler is not None:
        _check_scheduler(args.scheduler)
    _check_study_dir(Path(args.out))
    out = _output_dir(args.out)
    n_alg, n_seed = len(spec.algorithms), len(spec.seeds)
    laws = f"{len(spec.laws)} controller laws x " if len(spec.laws) > 1 else ""
    print(
        f"reproduce: {laws}{n_alg} algorithm{'s' if n_alg > 1 else ''} x {n_seed} "
        f"seed{'s' if n_seed > 1 else ''}, "
        f"{spec.evaluations} evaluations each (population {population} x {iterations} "
        "iterations + 1), "
        f"scheduler {args.scheduler or f'local pool of {args.workers}'} -> {out}",
        file=sys.stderr,
    )
    t0 = time.perf_counter()
    with _scheduler(args) as (scheduler, pmap), _sigint_until_seen():
        t1 = time.perf_counter()
        # A worker with no run left to start imports matplotlib and builds
        # the comparison figures' canvas, while the last runs end.
        warm = (report_figures.warm_up, (len(spec.algorithms),))
        outcome = run_study(
            spec, out, scheduler=scheduler, n_workers=args.workers, idle=[warm] * args.workers
        )
        t2 = time.perf_counter()
        if not outcome.results:
            print("no run finished; nothing to report", file=sys.stderr)
            return 1
        rep = write_report(spec, outcome, out, pmap=pmap, held_out=args.held_out)
        t3 = time.perf_counter()
    import textwrap

    print("Verdict (the report's first screen):")
    for sentence in rep.verdict:
        print(textwrap.fill(sentence, 100, initial_indent="- ", subsequent_indent="  "))
    summary = rep.tables["summary"].select(
        "algorithm",
        "fitness_median",
        "itae",
        "paper_itae",
        "itae_ratio",
        "ate_compared",
        "paper_ate",
        "ate_ratio",
        "du_rms_worst",
        "deployable",
    )
    with pl.Config(tbl_rows=-1, tbl_cols=-1, float_precision=4, tbl_width_chars=200):
        print(summary)
    print(
        f"done in {time.perf_counter() - t0:.1f} s (scheduler start {t1 - t0:.1f} s, runs "
        f"{t2 - t1:.1f} s, report {t3 - t2:.1f} s): {rep.html} ({len(rep.figures)} figures)",
        file=sys.stderr,
    )
    print(_abandoning_summary(outcome.results), file=sys.stderr)
    return 1 if outcome.failed else 0


def _abandoning_summary(results: List[Any]) -> str:
    """One line: the share of the study's closed-loop samples that early
    abandoning did not have to run, per algorithm."""
    per: Dict[str, List[float]] = {}
    for r in results:
        h = r.history
        saved = sum(h.get("abandoned", [])) - sum(h.get("abandoned_work", []))
        tot = per.setdefault(r.algorithm, [0.0, 0.0])
        tot[0] += saved
        tot[1] += r.evaluations
    if not per or all(t[0] == 0 for t in per.values()):
        return "early abandoning: nothing abandoned (off, or no algorithm that supports it)"
    saved = sum(t[0] for t in per.values()) / max(sum(t[1] for t in per.values()), 1)
    parts = ", ".join(f"{a} {100 * t[0] / max(t[1], 1):.0f}%" for a, t in per.items())
    return f"early abandoning: {100 * saved:.0f}% of the samples not run ({parts})"


#: The subcommands the core's command line runs (``gantry-tune``'s), with
#: the line ``gantry-rs --help`` gives each.
CORE_COMMANDS: Dict[str, str] = {
    "tune": "tune the controller's parameters from a run file; writes a run directory",
    "resume": "continue an interrupted tuning run from its checkpoint",
    "simulate": "simulate one contour; writes its trace and metrics",
    "evaluate": "print the per-contour metrics of a run directory, parameters or preset",
    "identify": "fit a transfer function to a measured experiment (a CSV)",
    "export": "write a controller as C99, JSON and a replay program",
    "config": "print the default run file (--print-default)",
}

#: Options the core's command line takes before the subcommand, with a value.
_CORE_VALUED = {"--threads"}


def _core_command(argv: List[str]) -> Optional[str]:
    """The core's subcommand ``argv`` names, if it names one (``identify
    --demo`` is the Python package's own)."""
    k = 0
    while k < len(argv) and argv[k].startswith("-"):
        k += 2 if argv[k] in _CORE_VALUED else 1
    if k >= len(argv) or argv[k] not in CORE_COMMANDS:
        return None
    if argv[k] == "identify" and "--demo" in argv[k + 1 :]:
        return None
    return argv[k]


#: What an interrupted command keeps, said after "interrupted".
_RESUME_HINT = {
    "reproduce": "; the finished runs are kept under the output directory's runs/, and "
    "the same command again continues from them; a report already there is left as it was "
    "(a new one replaces it only once it is whole)",
}


def _interruptible() -> None:
    """Ctrl-C (SIGINT) interrupts, even where the shell started this process
    with SIGINT ignored (``gantry-rs ... &`` in a script), as the binary's
    handler does."""
    if threading.current_thread() is not threading.main_thread():
        return
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def main(argv: Optional[List[str]] = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["help"]:
        # git's and cargo's spelling: ``gantry-rs help tune`` is ``gantry-rs tune --help``.
        argv = [*argv[1:2], "--help"] if len(argv) > 1 else ["--help"]
    _interruptible()

    # SIGTERM interrupts every command as Ctrl-C does (the binary's handler
    # takes both): exit 130, one line, what is kept.
    def terminate(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    in_main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, terminate) if in_main_thread else None
    try:
        return _main(argv)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _main(argv: List[str]) -> int:
    if _core_command(argv) is not None:
        # One implementation: the core's command line, in this process.
        return int(_core.cli_main(["gantry-rs", *argv]))
    ap = argparse.ArgumentParser(
        prog="gantry-rs", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("-V", "--version", action="version", version=f"gantry-rs {_core.__version__}")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")
    r = sub.add_parser("reproduce", help="the paper's study with tables, figures and a report")
    r.add_argument("--out", default="reproduction", help="output directory (default: reproduction)")
    r.add_argument(
        "--seeds", type=int, default=1, help="seeds 0..N-1 (default 1; 30 is the standard protocol)"
    )
    r.add_argument(
        "--iterations", type=int, help="the paper's iterations (default 200; --quick: 10)"
    )
    r.add_argument("--population", type=int, help="population size (default 30; --quick: 10)")
    r.add_argument(
        "--quick", action="store_true", help="a reduced budget that finishes in under a minute"
    )
    r.add_argument(
        "--algorithms",
        default="pso,iwo,gwo,bbo",
        help="comma-separated, from pso,iwo,gwo,bbo (the paper's, the default) and de,cmaes "
        "(yardsticks)",
    )
    r.add_argument(
        "--held-out",
        type=int,
        default=20,
        metavar="N",
        help="run each algorithm's best on N held-out perturbed plants (gain and poles within "
        "20 %%, seed 0) for the report's 'Which gains survive' section (default 20; 0 leaves "
        "it out; at most 10000; each plant costs about as much as one nominal evaluation of "
        "the four contours per algorithm)",
    )
    r.add_argument(
        "--controllers",
        help="comma-separated controller laws to tune beside the config's (fofpid by "
        "default), from fofpid,pid,fopid,fuzzy-pid: each with every algorithm, seed and the "
        "same budget; the report adds a table of law x algorithm (docs/controllers.md)",
    )
    r.add_argument(
        "--scheduler",
        help="Dask scheduler address (tcp://host:8786); 'inline' runs in this process; "
        "default: a pool of --workers processes on this machine",
    )
    r.add_argument(
        "--workers",
        type=int,
        default=2,
        help="worker processes of the default local pool (default 2)",
    )
    conventions = dict(
        choices=("spec", "paper"),
        default=None,
        help="simulation conventions: those recovered from the paper's Tables 4 and 5 by "
        "calibrate-paper (default; SimConfig.preset('paper'), a fit, not a reproduction: "
        "see docs/reproduction.md) or the specification's (SimConfig())",
    )
    r.add_argument("--config", help="TOML SimConfig file")
    r.add_argument("--conventions", **conventions)  # type: ignore[arg-type]
    r.add_argument(
        "--no-early-abandoning",
        action="store_true",
        help="evaluate every candidate to the end (the results are the same bits; "
        "for timing the saving)",
    )
    r.add_argument(
        "--objective",
        type=str.lower,
        choices=tuple(_core.OBJECTIVE_KINDS),
        help="what the optimisers minimise: itae (the paper's, default), effort (ITAE + "
        "du_weight x summed RMS du) or constrained (effort + penalties past the config's "
        "limits); weights and limits from the config's [objective] (docs/objectives.md)",
    )
    r.add_argument(
        "--tune-scales",
        action="store_true",
        help="tune the nine normalisation scales (log10, over the config's scale_bounds) "
        "with the gains; the report lists them",
    )
    p = sub.add_parser("presets", help="the paper's Table 4 gains in this simulator vs its Table 5")
    p.add_argument("--config", help="TOML SimConfig file")
    p.add_argument("--conventions", **conventions)  # type: ignore[arg-type]
    p.add_argument("--out", help="also write the table to this CSV file")
    c = sub.add_parser(
        "calibrate-paper",
        help="fit the paper's unstated conventions to its Table 5 from its Table 4 gains",
    )
    c.add_argument("--out", default="calibration", help="output directory (default: calibration)")
    c.add_argument("--quick", action="store_true", help="four hypotheses, a small search")
    c.add_argument("--algorithm", default="bbo", help="search algorithm (default bbo)")
    c.add_argument("--iterations", type=int, default=30, help="iterations per search (30)")
    c.add_argument("--population", type=int, default=20, help="population per search (20)")
    c.add_argument("--seed", type=int, default=0)
    c.add_argument(
        "--restarts",
        type=int,
        default=1,
        help="global searches per hypothesis, seeds seed, seed+1, ... (1)",
    )
    c.add_argument(
        "--settings",
        action="store_true",
        help="fit the recorded preset's hypothesis and each hypothesis that changes one "
        "simulation setting the paper does not state (duration, time law, integral mode, "
        "Oustaloup discretisation, contour variant, fuzzy inference); --ate is ignored",
    )
    c.add_argument(
        "--ate",
        choices=("tracking", "contour", "both"),
        default="tracking",
        help="what the published ATE and TESD are read as: the tracking error (default), "
        "the contour error (the distance to the curve; about 4 times the cost per run), "
        "or both readings as separate hypotheses",
    )
    c.add_argument("--config", help="TOML SimConfig file (every other setting)")
    c.add_argument(
        "--experiments",
        action="store_true",
        help="the paper's machine results (Table 6) as the held-out test: fit the realism "
        "amplitudes (noise, cogging, friction, delay; encoder 1 um fixed) on the circle and "
        "star, report the heart and bow and the ranking of the four gain sets (about 20 s)",
    )
    c.add_argument(
        "--budget",
        type=int,
        default=90,
        help="--experiments: realism settings per delay the fit may simulate (90)",
    )
    for name, text in CORE_COMMANDS.items():
        if name != "identify":
            sub.add_parser(name, help=text, add_help=False)
    i = sub.add_parser(
        "identify",
        help=CORE_COMMANDS["identify"] + "; --demo: the worked example on the paper's plant",
        description="identify --demo: the worked example on the paper's plant. For a CSV of "
        "your own experiment, gantry-rs identify DATA.csv [options] (see identify DATA --help "
        "or gantry-tune identify --help).",
    )
    i.add_argument("--demo", action="store_true", help="the worked example on the paper's plant")
    i.add_argument("--noise", type=float, default=0.5, help="--demo: noise in um (0.5)")
    i.add_argument("--seed", type=int, default=0, help="--demo: seed (0)")
    i.add_argument(
        "--tune",
        metavar="ALGORITHM",
        help="--demo: tune with this algorithm (gwo, pso, ...) on the identified plant at the "
        "paper's budget and check the result on the paper's plant and on plants drawn from "
        "the fit's uncertainty",
    )
    i.add_argument(
        "--figure",
        help="--demo: draw the fit's Bode plots and step responses against the paper's "
        "models to this PNG (needs matplotlib)",
    )
    i.add_argument(
        "--save",
        metavar="DIR",
        help="--demo: also write its noisy experiments as x.csv, master.csv and slave.csv "
        "(columns t, u, y and t, u, y_m, y_s), the inputs identify_gantry takes",
    )
    args, extra = ap.parse_known_args(argv)
    if extra:
        # Said by the subcommand's own parser, with its usage: the flag is
        # the subcommand's to refuse.
        owner = sub.choices.get(args.command) if args.command else None
        (owner or ap).error(f"unrecognized arguments: {' '.join(extra)}")
    commands = {
        "reproduce": cmd_reproduce,
        "presets": cmd_presets,
        "calibrate-paper": cmd_calibrate_paper,
        "identify": cmd_identify,
    }
    if args.command not in commands:
        ap.print_help()
        return 2
    # One error boundary: bad input, a file that cannot be read or written
    # and Ctrl-C end as one line (exit 2, or 130); anything else is a bug
    # and keeps its traceback.
    prefix = f"gantry-rs {args.command}"
    try:
        try:
            return commands[args.command](args)
        finally:
            for lock in _LOCKS:
                lock.release()
            _LOCKS.clear()
    except (UsageError, GantryError) as e:
        print(f"{prefix}: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:
        where = f"{e.filename}: " if e.filename else ""
        print(f"{prefix}: error: {where}{e.strerror or e}", file=sys.stderr)
        return 2
    except ImportError as e:
        print(f"{prefix}: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"{prefix}: interrupted{_RESUME_HINT.get(args.command, '')}", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
