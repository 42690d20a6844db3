"""Writing the report: the figure jobs (the tracking figures' runs are
simulated by the job, then drawn), the tables, study.json, and the Markdown
and HTML documents."""

from __future__ import annotations

import base64
import html
import importlib.metadata
import importlib.util
import json
import os
import platform
import shutil
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Dict, Iterable, List, Optional, Tuple

import polars as pl

from .. import _core
from .._core import ConfigError
from ..config import SimConfig
from ..export import ChatterWarning, export_controller
from ..optim import split_vector
from ..params import Params
from ..results import simulate
from ..study import RunResult, StudyOutcome, StudySpec, friedman
from ..study.interrupt import _sigint_deferred
from . import figures
from .families import families_sentence, families_table
from .survival import PLANTS as HELD_OUT_PLANTS
from .survival import held_out_job, held_out_sentence
from .tables import display_name, margins_table, study_tables, to_html_table, to_markdown
from .verdict import compared_ate, sentences, summary_table, verdict_data


def _installed(module: str) -> bool:
    """Whether ``module`` can be imported, found without importing it (this
    process may never draw: with a cluster its workers do)."""
    if module in sys.modules:
        return sys.modules[module] is not None  # None: imports blocked
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        return False


def require_report_extra() -> None:
    missing = [m for m in ("matplotlib", "scipy") if not _installed(m)]
    if missing:
        raise ImportError(
            f"{', '.join(missing)} not installed: the report needs the extra, "
            "pip install 'gantry_rs[report]'"
        )


def _compare(path: Path, name: str, runs: Dict[str, Tuple[Params, SimConfig]]) -> None:
    figures.fig_compare(path, name, {a: simulate(p, name, c) for a, (p, c) in runs.items()})


_FIGURES: Dict[str, Callable[..., None]] = {
    "contours": figures.fig_contours,
    "learning": figures.fig_learning,
    "compare": _compare,
    "summary": figures.fig_summary,
    "loops": figures.fig_loops,
}


def _draw_job(job: tuple) -> None:
    """One figure job ``(kind, path, *args)``: a picklable top-level function
    for a parallel map."""
    _FIGURES[job[0]](*job[1:])


def _draw(jobs: List[tuple], pmap: Optional[Callable[..., Iterable[Any]]]) -> Any:
    """Start drawing ``jobs``: on ``pmap``'s workers (a pending result when
    it can submit, else at once), or here one after another."""
    if pmap is None:
        for job in jobs:
            _draw_job(job)
        return None
    if hasattr(pmap, "submit"):
        return pmap.submit(_draw_job, jobs)
    list(pmap(_draw_job, jobs))
    return None


@dataclass
class Report:
    tables: Dict[str, pl.DataFrame]
    figures: List[Path]
    html: Path
    markdown: Path
    #: Each algorithm's best controller, exported (controllers/<algorithm>/).
    controllers: Dict[str, Path]
    #: The verdict's sentences, as the report's first screen gives them.
    verdict: List[str]


def _versions() -> Dict[str, str]:
    v = {
        "gantry_rs": _core.__version__,
        "simd": _core.simd_isa(),
        "python": sys.version.split()[0],
        "platform": platform.platform(),
    }
    for mod in ("numpy", "polars", "scipy", "matplotlib", "dask", "distributed"):
        # An imported module's own version, else the installed
        # distribution's, read without importing it.
        loaded = sys.modules.get(mod)
        if loaded is not None:
            v[mod] = loaded.__version__
            continue
        try:
            v[mod] = importlib.metadata.version(mod)
        except importlib.metadata.PackageNotFoundError:
            pass
    return v


#: Where a report is written before it replaces the one in its directory.
STAGE = ".report-partial"


def write_report(
    spec: StudySpec,
    outcome: StudyOutcome,
    out: Path,
    pmap: Optional[Callable[..., Iterable[Any]]] = None,
    held_out: int = HELD_OUT_PLANTS,
) -> Report:
    """Write every table (CSV and Markdown), figure (PNG) and the reports.

    ``held_out``: run each algorithm's best on that many held-out perturbed
    plants (the "Which gains survive" section; 20 by default, 0 leaves it
    out).

    The report opens with its answer (who won, the tuned results and the
    paper's own gains against Table 5 as ratios, a chart), then a contents
    list; long tables follow their summaries.

    The report is written whole into ``out/.report-partial`` and then moved
    into ``out`` file by file (Ctrl-C held meanwhile), with what an earlier
    report there wrote and this one did not removed: a report interrupted
    or failing while it is drawn leaves the earlier one as it was, never
    half of each.

    ``pmap(fn, *iterables)``, a parallel ``map``, renders the figures side by
    side; one with a ``submit`` method (:class:`gantry_rs.study.LocalPool`)
    draws them on its workers while this process computes the tables, and
    drops the ones not yet drawn if that fails or is interrupted. Without
    ``pmap`` they are drawn here one after another.
    """
    require_report_extra()
    if isinstance(held_out, bool) or not isinstance(held_out, int) or not 0 <= held_out <= 10000:
        raise ConfigError(f"held_out: must be a whole number from 0 to 10000, got {held_out!r}")
    if spec.config.controller != "fofpid":
        raise ConfigError(
            f"controller: the report compares the FOFPID with the paper; the study's config "
            f'runs {spec.config.controller!r} (keep controller = "fofpid" and tune the '
            "other laws beside it with controllers=...)"
        )
    out = Path(out)
    stage = out / STAGE
    shutil.rmtree(stage, ignore_errors=True)  # what a killed report left
    stage.mkdir(parents=True)
    try:
        rep, written = _render(spec, outcome, stage, pmap, held_out)
        rel = [p.relative_to(stage) for p in written]
        with _sigint_deferred():
            for r in rel:
                (out / r).parent.mkdir(parents=True, exist_ok=True)
                os.replace(stage / r, out / r)
            _replace_manifest(out, [out / r for r in rel])
    finally:
        shutil.rmtree(stage, ignore_errors=True)

    def moved(p: Path) -> Path:
        return out / p.relative_to(stage)

    return Report(
        tables=rep.tables,
        figures=[moved(p) for p in rep.figures],
        html=moved(rep.html),
        markdown=moved(rep.markdown),
        controllers={a: moved(p) for a, p in rep.controllers.items()},
        verdict=rep.verdict,
    )


def _render(
    spec: StudySpec,
    outcome: StudyOutcome,
    out: Path,
    pmap: Optional[Callable[..., Iterable[Any]]],
    held_out: int = 0,
) -> Tuple[Report, List[Path]]:
    """The report written into ``out`` (the stage): it and every file written."""

    out = Path(out)
    figs = out / "figures"
    tabs = out / "tables"
    figs.mkdir(parents=True, exist_ok=True)
    tabs.mkdir(parents=True, exist_ok=True)
    cfg = spec.config
    # The config's own law is the one set beside the paper; the others are
    # the families table's.
    results = [r for r in outcome.results if r.controller == cfg.controller]
    best_run: Dict[str, RunResult] = {}
    for r in results:
        if r.algorithm not in best_run or r.fitness < best_run[r.algorithm].fitness:
            best_run[r.algorithm] = r
    split = {a: split_vector(r.best, cfg) for a, r in best_run.items()}
    best = {a: p for a, (p, _) in split.items()}
    configs = {a: c for a, (_, c) in split.items()}
    metric = compared_ate(cfg)
    ate_label = "ATE" if metric == "ate" else "contour error"

    # The figures first: with a LocalPool they are drawn on its workers
    # while this process computes the tables. The contour comparisons, the
    # slowest, go first.
    fig_paths = {"summary": figs / "summary.png"}
    jobs: List[tuple] = []
    for name in spec.contours:
        path = fig_paths[f"compare_{name}"] = figs / f"tracking_{name}.png"
        jobs.append(("compare", path, name, {a: (best[a], configs[a]) for a in best}))
    fig_paths["loops"] = figs / "loops.png"
    toml = cfg.to_toml()
    loop_entries = {display_name(a): (list(map(float, r.best)), toml) for a, r in best_run.items()}
    jobs.append(("loops", fig_paths["loops"], loop_entries))
    fig_paths["learning"] = figs / "fig09_learning_curves.png"
    fig_paths["contours"] = figs / "fig08_contours.png"
    seeds = len({r.seed for r in results})
    jobs.append(("learning", fig_paths["learning"], results, spec.evaluations, _fitness_label(cfg)))
    jobs.append(("contours", fig_paths["contours"], cfg.contour_variant))
    pending = [_draw(jobs, pmap)]
    # Each best on the held-out plants, on the workers beside the figures.
    survive_jobs = [
        (display_name(a), list(map(float, r.best)), toml, held_out, list(spec.contours))
        for a, r in best_run.items()
    ]
    survive: Any = None
    if held_out:
        if pmap is not None and hasattr(pmap, "submit"):
            survive = pmap.submit(held_out_job, survive_jobs)
        else:
            survive = [held_out_job(j) for j in survive_jobs]
    try:
        fr = friedman(results)
        tables = study_tables(spec, results, best, fr, configs)
        tables = {"summary": summary_table(tables, tables["statistics"], cfg), **tables}
        rows = list(tables["summary"].iter_rows(named=True))
        pending.append(_draw([("summary", fig_paths["summary"], rows, ate_label)], pmap))
        # Each algorithm's best controller, for a servo loop, while the
        # figures are drawn; the report says which chatter (the export's
        # warning would repeat it on stderr).
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ChatterWarning)
            exports = {
                a: export_controller(p, out / "controllers" / a, config=configs[a])
                for a, p in best.items()
            }
        for p in pending:
            if p is not None:
                p.result()
        if survive is not None and not isinstance(survive, list):
            survive = survive.result()
    except BaseException:
        # Ctrl-C or a failure here: drop the figures not yet drawn.
        for p in pending + ([survive] if survive is not None else []):
            if p is not None and not isinstance(p, list):
                p.cancel()
        raise
    tables["margins"] = margins_table({a: e.coefficients() for a, e in exports.items()})
    if len(spec.laws) > 1:
        tables["families"] = families_table(outcome.results, spec.contours, cfg)
    if survive:
        tables["held_out"] = pl.DataFrame(survive)
    for name, df in tables.items():
        _write(tabs / f"{name}.csv", df.write_csv())
        _write(tabs / f"{name}.md", to_markdown(df) + "\n")

    controllers = {a: e.source for a, e in exports.items()}
    said = sentences(tables["summary"], cfg, seeds, _objective_text(cfg), spec.evaluations)
    if "families" in tables:
        said.append(families_sentence(tables["families"]))
    if "held_out" in tables:
        said.append(held_out_sentence(tables["held_out"]))

    meta = {
        "algorithms": list(spec.algorithms),
        "seeds": list(spec.seeds),
        "iterations (paper)": spec.iterations,
        "population": spec.population,
        "evaluation budget per run": spec.evaluations,
        "contours": list(spec.contours),
        "controllers": list(spec.laws),
        "runs finished": len(outcome.results),
        "runs reused from an earlier invocation": outcome.skipped,
        "runs failed": [f"{k}: {e}" for k, e in outcome.failed],
        "study wall time (s)": round(outcome.wall, 2),
        "friedman": {k: v for k, v in fr.items()},
        "verdict": said,
        "summary": verdict_data(tables["summary"]),
        "versions": _versions(),
    }
    _write(out / "study.json", json.dumps(meta, indent=2, default=str, ensure_ascii=False))
    ctl = {a: (e.source.relative_to(out).as_posix(), e.not_deployable) for a, e in exports.items()}
    doc = _document(spec, tables, fig_paths, meta, out, ctl, said, ate_label)
    md_path = out / "report.md"
    _write(md_path, _markdown(doc))
    html_path = out / "report.html"
    _write(html_path, _html(doc, out))
    written = [out / "study.json", md_path, html_path, *fig_paths.values()]
    written += [tabs / f"{name}.{ext}" for name in tables for ext in ("csv", "md")]
    for e in exports.values():
        written += [e.header, e.source, e.description, e.replay]
    rep = Report(tables, list(fig_paths.values()), html_path, md_path, controllers, said)
    return rep, written


def _write(path: Path, text: str) -> None:
    """``text`` at ``path``, whole or not at all."""
    _core.write_atomic(path, text.encode("utf-8"))


#: The list of files the last report wrote into its output directory.
MANIFEST = "manifest.json"


def _replace_manifest(out: Path, written: List[Path]) -> None:
    """Record the files this report wrote, and remove those an earlier
    report into the same directory wrote and this one did not (a 2-seed
    study's rank-sum table beside a 1-seed study's tables). Files no
    manifest lists (the user's, the runs' cache) are never touched."""
    rel = sorted({p.relative_to(out).as_posix() for p in written})
    old: List[str] = []
    try:
        doc = json.loads((out / MANIFEST).read_text(encoding="utf-8"))
        if isinstance(doc, dict) and isinstance(doc.get("files"), list):
            old = [f for f in doc["files"] if isinstance(f, str)]
    except (OSError, ValueError):
        pass
    keep = set(rel)
    for f in old:
        p = out / f
        # Only a plain relative path inside the directory, never a link out.
        if f in keep or ".." in Path(f).parts or Path(f).is_absolute():
            continue
        if p.is_file() and not p.is_symlink():
            p.unlink()
            # A directory it leaves empty (controllers/pso) goes too.
            for d in p.parents:
                if d == out or not d.is_relative_to(out):
                    break
                try:
                    d.rmdir()
                except OSError:
                    break
    _core.write_atomic(out / MANIFEST, json.dumps({"files": rel}, indent=1).encode("utf-8"))


def _fitness_label(cfg: Any) -> str:
    kind = cfg.objective.kind
    return {
        "itae": "best fitness: mean ITAE (µm·s²)",
        "effort": "best fitness: ITAE + effort terms",
        "constrained": "best fitness: ITAE + effort terms + penalties",
    }[kind]


def _objective_text(cfg: Any) -> str:
    text = {
        "itae": "what the optimisers minimised",
        "effort": "ITAE plus the effort terms, what the optimisers minimised",
        "constrained": "ITAE plus effort terms and penalties, what the optimisers minimised",
    }[cfg.objective.kind]
    ps = cfg.plant_set
    if ps.is_on:
        how = {"mean": "the mean", "worst": "the worst", "cvar": f"the CVaR at {ps.cvar_level:g}"}
        text += (
            f", {how[ps.aggregate]} over a plant set of {ps.size} (the tables below are on the "
            "nominal plant)"
        )
    return text


def _tuned_for(cfg: Any) -> str:
    """What the study minimised and what it simulated beyond the ideal loop."""
    from ..config import AntiWindup, Realism

    o = cfg.objective
    what = {
        "itae": "the paper's ITAE (eq. 29)",
        "effort": f"ITAE plus {o.du_weight:g} x the summed RMS du"
        + (f" and {o.u_weight:g} x the summed RMS u" if o.u_weight else ""),
        "constrained": "ITAE plus the effort terms and penalties past the effort and sync limits",
    }[o.kind]
    extra = []
    if cfg.realism != Realism():
        extra.append("realism options on (docs/realism.md)")
    if cfg.anti_windup != AntiWindup():
        extra.append(f"{cfg.anti_windup.method} anti-windup")
    return f"The optimisers minimised {what}" + (
        f", with {' and '.join(extra)}. " if extra else ". "
    )


#: The paper's budget per run: population 30 x (200 iterations + 1).
PAPER_EVALUATIONS = 30 * (200 + 1)


def _intro(cfg: Any, spec: Optional[StudySpec] = None) -> str:
    """What was run, under which conventions."""
    from ..calibration import table4_reading

    budget = ""
    if spec is not None:
        seeds = len(spec.seeds)
        budget = (
            f"{len(spec.algorithms)} algorithms x {seeds} seed{'s' if seeds > 1 else ''}, "
            f"each run {spec.evaluations} fitness evaluations (a population of "
            f"{spec.population}, then {spec.iterations} iterations)"
            + (
                ", the paper's budget. "
                if spec.evaluations == PAPER_EVALUATIONS
                else f": a reduced budget, not the paper's {PAPER_EVALUATIONS}, so the "
                "results are not the paper's comparison. "
            )
        )
    common = budget + (
        "Each algorithm had the same evaluation budget and, within a seed, the same initial "
        "population. " + _tuned_for(cfg)
    )
    if table4_reading(cfg) != "literal":
        return common + (
            "The study runs under the conventions recovered from the paper's Tables 4 and 5 "
            '(SimConfig.preset("paper"): the normalisation fitted to Table 5, Table 4\'s mu and '
            "lambda exchanged, the Y coupling models left out, Table 5's ATE and TESD read as "
            "the mean and SD of the contour error). They are a fit, not a reproduction: the "
            "verdict says how close (docs/reproduction.md). ITAE is ts times the sum of t|e| over "
            "the samples, in µm·s²; errors are in µm."
        )
    return common + (
        "The study runs under the specification's conventions (SimConfig()). The paper gives "
        "neither its normalisation, time law nor fuzzy universes, so its published gains are not "
        "expected to reproduce its numbers here; the tuned gains are this simulator's own "
        "(docs/reproduction.md). ITAE is ts times the sum of t|e| over the samples, in µm·s²; "
        "errors are in µm."
    )


_CONTROLLERS = (
    "Each algorithm's best gains as a C99 controller (one call per sample; the "
    "simulator's voltages to the bit when compiled with -ffp-contract=off), with a JSON "
    "description of every coefficient and a replay program (docs/export.md):"
)


def _verdict(why: Optional[str]) -> str:
    """A controller's line in the report: fit for a drive, or why not."""
    return "no chatter on the paper's contours" if why is None else f"NOT deployable: {why}"


def slug(title: str) -> str:
    """A section's anchor as GitHub makes it from a Markdown heading."""
    kept = "".join(ch for ch in title.lower() if ch.isalnum() or ch in " -")
    return kept.replace(" ", "-")


# A document is a list of sections (title, blocks); a block is one of
# ("p", text), ("list", [text]), ("table", name, df, caption), ("figure",
# path, caption), ("links", [(label, relative path, note)]), ("pre", lang,
# text). Markdown and HTML render the same document.
Block = Tuple[Any, ...]
Section = Tuple[str, List[Block]]


def _on_bounds(gains: pl.DataFrame) -> str:
    """How many of each algorithm's tuned gains sit on the box's edges."""
    from ..params import BOUNDS

    ours = gains.filter(pl.col("source") == "gantry_rs")
    names = [c for c in ours.columns if c not in ("algorithm", "source", "axis")]
    counts = []
    for alg in dict.fromkeys(ours["algorithm"].to_list()):
        rows = ours.filter(pl.col("algorithm") == alg)
        vals = [v for c in names for v in rows[c].to_list()]
        edge = sum(1 for v in vals if v in BOUNDS)
        counts.append(f"{alg} {edge} of {len(vals)}")
    return (
        f"Gains on an edge of the search box [{BOUNDS[0]:g}, {BOUNDS[1]:g}]: "
        + ", ".join(counts)
        + " (a gain the optimiser pushed to the edge may want a wider box)."
    )


def _average(df: pl.DataFrame) -> pl.DataFrame:
    return df.filter(pl.col("contour") == "average").drop("contour")


def _document(
    spec: StudySpec,
    tables: Dict[str, pl.DataFrame],
    figs: Dict[str, Path],
    meta: Dict[str, Any],
    out: Path,
    controllers: Dict[str, Tuple[str, Optional[str]]],
    said: List[str],
    ate_label: str,
) -> List[Section]:
    cfg = spec.config
    t5 = tables["table5_metrics"]
    effort = tables["effort"]
    pub = tables["published_gains"].drop("reading")
    one_seed = len(spec.seeds) == 1
    compare = [
        (
            "figure",
            figs[f"compare_{c}"],
            f"The {c}: each algorithm's best gains (rows) on common scales per column. (a) The X, "
            "Y master and Y slave tracking errors; (b) the synchronisation error; (c) the "
            "contour error, the distance from the carriage to the path; (d) the three motor "
            "voltages over 60 ms at mid-run, sample by sample, with the saturation limit "
            "dashed. A controller that chatters jumps between levels from one sample to the "
            "next in (d), and its errors in (a) and (b) fill a solid band.",
        )
        for c in spec.contours
    ]
    summary = tables["summary"]
    if one_seed and cfg.objective.kind == "itae":
        summary = summary.drop("fitness_median")  # the ITAE column itself
    summary = summary.select(
        [c for c in summary.columns if summary[c].null_count() < summary.height]
    )
    has_paper = "paper_itae" in summary.columns
    summary_caption = (
        "Per algorithm, best first"
        + ("" if one_seed else " (by the median final fitness over the seeds)")
        + ": the average over the four contours of its "
        + ("best gains" if one_seed else "best run's gains")
        + (
            " beside the paper's Table 5, as ratios (ours / paper's; below 1 is better than "
            "the paper), and the paper's own Table 4 gains run in this simulator, as the same "
            "ratios. "
            if has_paper
            else " (the paper has no values for these algorithms). "
        )
        + (
            "'ATE compared' is the ATE itself. "
            if ate_label == "ATE"
            else "'ATE compared' is the mean contour error, the metric the study's conventions "
            "read as the paper's ATE. "
        )
        + "The worst axis RMS du and the most saturated fraction are over every axis and "
        "contour: what the chatter test looks at (docs/objectives.md)."
    )
    sections: List[Section] = [
        (
            "Verdict",
            [
                ("list", said),
                ("table", "summary", summary, summary_caption),
                (
                    "figure",
                    figs["summary"],
                    f"Average ITAE and {ate_label} per algorithm: the paper's Table 5, the "
                    "paper's own gains run here, and the gains tuned here (a log scale when "
                    "the values span more than 50 times).",
                ),
            ],
        ),
        ("What was run", [("p", _intro(cfg, spec))]),
        ("Tracking on each contour", compare),
        (
            "Control effort",
            [
                (
                    "table",
                    "effort (average)",
                    _average(effort),
                    "Per algorithm, the average over the contours: RMS du (V per sample) and "
                    "RMS u (V) per axis, the peak voltage, the share of saturated samples, the "
                    "master's share of the Y effort and whether the controller could go to a "
                    "drive (docs/objectives.md).",
                ),
                ("table", "effort", effort, "The same per contour."),
            ],
        ),
        (
            "Loop margins",
            [
                (
                    "table",
                    "margins",
                    tables["margins"],
                    "Each algorithm's best gains, each axis's loop linearised at the origin (the "
                    "fuzzy slopes, the realised fractional filters, the discrete plant, no "
                    "saturation): the gain crossover, phase margin, how far the loop gain may "
                    "rise (gain margin) or fall (gain reduction margin), the sensitivity peak "
                    "Ms, and whether the linear closed loop (X; Y with both carriages) is "
                    "stable. A Y loop with no crossover has |L| > 1 up to Nyquist: unstable as "
                    "a linear loop, held in a limit cycle by saturation, which is the chatter "
                    "(docs/diagnostics.md).",
                ),
                (
                    "figure",
                    figs["loops"],
                    "The same loops' return ratios (gantry_rs.diagnostics.loop_response): the Bode "
                    "magnitude and the Nyquist plot of the X loop and the Y master's, each "
                    "algorithm's best gains. A magnitude above 0 dB up to the right edge "
                    "(Nyquist) is a loop with no gain crossover; a Nyquist curve close to "
                    "-1 is a small margin.",
                ),
            ],
        ),
        *(
            [
                (
                    "Which gains survive",
                    [
                        (
                            "table",
                            "held_out",
                            tables["held_out"],
                            "Each algorithm's best gains on a held-out set of perturbed plants "
                            "(each of the five models' gain and poles scaled by a factor drawn "
                            "within 20 %, seed 0; docs/robustness.md), on every contour: the "
                            "mean, 95th percentile and worst ATE (eq. 30's tracking error, µm; "
                            "a diverged run counts as infinite), the worst ATE of the runs "
                            "that did not diverge, the largest sync error (µm), the worst "
                            "axis's RMS du (V/sample), how many of the runs diverged or "
                            "chattered; then the same gains' worst ATE and sync error on the "
                            "nominal plant, to compare with.",
                        )
                    ],
                )
            ]
            if "held_out" in tables
            else []
        ),
        *(
            [
                (
                    "Controller families",
                    [
                        (
                            "table",
                            "families",
                            tables["families"],
                            "Each law (docs/controllers.md) tuned by each optimiser with the same "
                            "budget and seeds (each seed's starting draw mapped onto the law's "
                            "boxes): the median final fitness over the seeds and its ratio to "
                            "the FOFPID's under the same optimiser, the "
                            "two-sided rank-sum p-value against the FOFPID's fitnesses (two "
                            f"seeds or more), and of the runs' best gains the mean {ate_label}, "
                            "the largest sync error (µm), the worst axis's RMS du (V/sample) and "
                            "how many chatter.",
                        )
                    ],
                )
            ]
            if "families" in tables
            else []
        ),
        (
            "Table 5 analog",
            [
                (
                    "table",
                    "table5_metrics",
                    t5,
                    "ATE, TESD and ITAE of each algorithm's best gains on each contour and their "
                    "average, beside the paper's Table 5; sync and contour errors, the overall "
                    "RMS du and the verdict as extra columns.",
                )
            ],
        ),
        (
            "The paper's own gains here",
            [
                (
                    "table",
                    "published_gains (average)",
                    _average(pub),
                    "The paper's Table 4 gains, read as the study's conventions read them, run "
                    "in this simulator: the average over the contours beside Table 5.",
                ),
                ("table", "published_gains", pub, "The same per contour."),
            ],
        ),
        (
            "Gains",
            [
                (
                    "table",
                    "table4_gains",
                    tables["table4_gains"],
                    "Table 4 analog: the best gains per algorithm and axis in the paper's "
                    "Table 4 column order (ke, mu, kde, lambda, beta, alpha; Params and the "
                    "parameter vectors use ke, kde, alpha, beta, mu, lambda), beside the "
                    "paper's as the study's conventions read them"
                    + (
                        " ('paper (mu-lambda)': Table 4 with its mu and lambda columns "
                        "exchanged, the reading the recovered conventions fitted)"
                        if ate_label != "ATE"
                        else ""
                    )
                    + ". "
                    + _on_bounds(tables["table4_gains"]),
                ),
            ]
            + (
                [
                    (
                        "table",
                        "tuned_scales",
                        tables["tuned_scales"],
                        "The normalisation scales tuned with the gains, per algorithm and axis.",
                    )
                ]
                if "tuned_scales" in tables
                else []
            ),
        ),
        (
            "Search",
            [
                (
                    "figure",
                    figs["learning"],
                    "Figure 9 analog: the best fitness against the evaluations spent"
                    + (
                        " (one seed: one run per algorithm, no spread)."
                        if one_seed
                        else f", median over {len(spec.seeds)} seeds with the inter-quartile band."
                    ),
                ),
            ]
            + (
                []
                if one_seed
                else [
                    (
                        "table",
                        "statistics",
                        tables["statistics"].with_columns(
                            pl.col("algorithm").map_elements(display_name, return_dtype=pl.Utf8)
                        ),
                        "Final fitness per algorithm over the seeds: median, quartiles, "
                        "inter-quartile range, best, worst and the mean Friedman rank (1 = best).",
                    )
                ]
            )
            + (
                [
                    (
                        "table",
                        "ranksum_pvalues",
                        tables["ranksum_pvalues"],
                        "Two-sided Wilcoxon rank-sum p-values between the algorithms' final "
                        "fitness over the seeds.",
                    )
                ]
                if "ranksum_pvalues" in tables
                else []
            )
            + [
                (
                    "table",
                    "runs",
                    tables["runs"],
                    "Every run. Each had the same evaluation budget; the iterations differ "
                    "because IWO and BBO evaluate a different number of candidates per "
                    "iteration than the population size (IWO's offspring, BBO's elites are "
                    "not re-evaluated).",
                )
            ],
        ),
        (
            "Contours",
            [
                (
                    "figure",
                    figs["contours"],
                    "Figure 8 analog: the four reference NURBS contours and their control points.",
                )
            ],
        ),
        (
            "Tuned controllers",
            [
                ("p", _CONTROLLERS),
                (
                    "links",
                    [(display_name(a), c, _verdict(why)) for a, (c, why) in controllers.items()],
                ),
            ],
        ),
        (
            "Files",
            [
                (
                    "p",
                    "Relative to this report's folder (the HTML embeds its images, so it reads "
                    "on its own; the links work beside the folder's files).",
                ),
                (
                    "links",
                    [("this report in Markdown", "report.md", None)]
                    + [(name, f"tables/{name}.csv", None) for name in tables]
                    + [(f.stem, f"figures/{f.name}", None) for f in figs.values()]
                    + [("study.json", "study.json", "settings, versions, run times")],
                ),
            ],
        ),
        (
            "Study, versions and run times",
            [("pre", "json", json.dumps(meta, indent=2, default=str, ensure_ascii=False))],
        ),
        ("Configuration", [("pre", "toml", cfg.to_toml())]),
    ]
    return sections


def _markdown(doc: List[Section]) -> str:
    lines = ["# gantry_rs: reproduction of Mao, Chen and Kao (2024)", ""]
    for k, (title, blocks) in enumerate(doc):
        lines += [f"## {title}", ""]
        for b in blocks:
            kind = b[0]
            if kind == "p":
                lines += [b[1], ""]
            elif kind == "list":
                lines += [f"- {t}" for t in b[1]] + [""]
            elif kind == "table":
                lines += [f"{b[3]}", "", to_markdown(b[2]), ""]
            elif kind == "figure":
                rel = f"figures/{b[1].name}"
                lines += [f"![{b[2]}]({rel})", "", f"*{b[2]}*", ""]
            elif kind == "links":
                lines += [
                    f"- {lbl}: [`{rel}`]({rel})" + (f" ({note})" if note else "")
                    for lbl, rel, note in b[1]
                ] + [""]
            elif kind == "pre":
                lines += [f"```{b[1]}", b[2], "```", ""]
        if k == 0:
            lines += ["## Contents", ""]
            lines += [f"- [{t}](#{slug(t)})" for t, _ in doc[1:]] + [""]
    return "\n".join(lines)


def _img(path: Path, caption: str) -> str:
    data = base64.b64encode(path.read_bytes()).decode()
    cap = html.escape(caption)
    return (
        f'<figure><img alt="{cap}" src="data:image/png;base64,{data}">'
        f"<figcaption>{cap}</figcaption></figure>"
    )


_CSS = (
    "body{font-family:sans-serif;max-width:1200px;margin:2em auto;padding:0 1em;line-height:1.4}"
    "h2{margin-top:1.6em;border-bottom:1px solid #ddd}"
    ".verdict{background:#f5f8fc;border:1px solid #c9d6e8;border-radius:6px;padding:.4em 1.2em}"
    ".verdict li{margin:.35em 0}"
    ".table{overflow-x:auto;max-width:100%;margin-bottom:1.2em}"
    "table{border-collapse:collapse;font-size:13px}"
    "td,th{border:1px solid #ccc;padding:3px 6px;text-align:right;white-space:nowrap}"
    "th{background:#f0f0f0;white-space:normal;min-width:3.5em}"
    ".caption{text-align:left;color:#333;margin:.3em 0}"
    "figure{margin:1em 0}img{max-width:100%;height:auto}figcaption{color:#333;font-size:14px}"
    "pre{background:#f7f7f7;padding:1em;overflow:auto;max-width:100%;white-space:pre-wrap}"
    "td.t{text-align:left;white-space:normal;min-width:6em}"
    "nav ul{columns:2}code{font-size:13px}"
)


def _html(doc: List[Section], out: Path) -> str:
    parts = [
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
        "<meta name='viewport' content='width=device-width, initial-scale=1'>",
        "<title>gantry_rs reproduction report</title>",
        f"<style>{_CSS}</style></head><body>",
        "<h1>gantry_rs: reproduction of Mao, Chen and Kao (2024)</h1>",
    ]
    for k, (title, blocks) in enumerate(doc):
        first = k == 0
        parts.append(f"<section id='{slug(title)}'" + (" class='verdict'>" if first else ">"))
        parts.append(f"<h2>{html.escape(title)}</h2>")
        for b in blocks:
            kind = b[0]
            if kind == "p":
                parts.append(f"<p>{html.escape(b[1])}</p>")
            elif kind == "list":
                items = [html.escape(t) for t in b[1]]
                if first and items:
                    items[0] = f"<strong>{items[0]}</strong>"
                parts.append("<ul>" + "".join(f"<li>{t}</li>" for t in items) + "</ul>")
            elif kind == "table":
                parts.append(f"<p class='caption'>{html.escape(b[3])}</p>")
                parts.append(to_html_table(b[2]))
            elif kind == "figure":
                parts.append(_img(b[1], b[2]))
            elif kind == "links":
                parts.append(
                    "<ul>"
                    + "".join(
                        f"<li>{html.escape(lbl)}: <a href='{html.escape(rel)}'>"
                        f"<code>{html.escape(rel)}</code></a>"
                        + (f" ({html.escape(note)})" if note else "")
                        + "</li>"
                        for lbl, rel, note in b[1]
                    )
                    + "</ul>"
                )
            elif kind == "pre":
                parts.append(f"<pre>{html.escape(b[2])}</pre>")
        parts.append("</section>")
        if first:
            parts.append("<nav id='contents'><h2>Contents</h2><ul>")
            parts += [f"<li><a href='#{slug(t)}'>{html.escape(t)}</a></li>" for t, _ in doc[1:]]
            parts.append("</ul></nav>")
    parts.append("</body></html>")
    return "\n".join(parts)
