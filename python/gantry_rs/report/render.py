"""Writing the report: the figure jobs (the tracking figures' runs are
simulated by the job, then drawn), the tables, study.json, and the Markdown
and HTML documents."""

from __future__ import annotations

import base64
import html
import importlib.metadata
import importlib.util
import json
import platform
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Dict, Iterable, List, Optional, Tuple

import polars as pl

from .. import _core
from ..config import SimConfig
from ..export import ChatterWarning, export_controller
from ..optim import split_vector
from ..params import Params
from ..results import simulate
from ..study import RunResult, StudyOutcome, StudySpec, friedman
from . import figures
from .tables import display_name, study_tables, to_html_table, to_markdown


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


def _tracking(path: Path, alg: str, name: str, params: Params, cfg: SimConfig) -> None:
    figures.fig_tracking(path, alg, name, simulate(params, name, cfg))


def _published(path: Path, contours: List[str], cfg: SimConfig) -> None:
    from .. import paper
    from ..calibration import gain_runs, table4_reading
    from ..params import PRESETS

    runs = gain_runs(PRESETS, table4_reading(cfg), contours, cfg)
    figures.fig_published(path, runs, paper.TABLE5)


_FIGURES: Dict[str, Callable[..., None]] = {
    "contours": figures.fig_contours,
    "published": _published,
    "learning": figures.fig_learning,
    "tracking": _tracking,
}


def _draw_job(job: tuple) -> None:
    """One figure job ``(kind, path, *args)``: a picklable top-level function
    for a parallel map."""
    _FIGURES[job[0]](*job[1:])


@dataclass
class Report:
    tables: Dict[str, pl.DataFrame]
    figures: List[Path]
    html: Path
    markdown: Path
    #: Each algorithm's best controller, exported (controllers/<algorithm>/).
    controllers: Dict[str, Path]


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


def write_report(
    spec: StudySpec,
    outcome: StudyOutcome,
    out: Path,
    pmap: Optional[Callable[..., Iterable[Any]]] = None,
) -> Report:
    """Write every table (CSV and Markdown), figure (PNG) and the reports.

    ``pmap(fn, *iterables)``, a parallel ``map``, renders the figures side by
    side; one with a ``submit`` method (:class:`gantry_rs.study.LocalPool`)
    draws them on its workers while this process computes the tables, and
    drops the ones not yet drawn if that fails or is interrupted. Without
    ``pmap`` they are drawn here one after another.
    """
    require_report_extra()
    out = Path(out)
    figs = out / "figures"
    tabs = out / "tables"
    figs.mkdir(parents=True, exist_ok=True)
    tabs.mkdir(parents=True, exist_ok=True)
    cfg = spec.config
    results = outcome.results
    best_run: Dict[str, RunResult] = {}
    for r in results:
        if r.algorithm not in best_run or r.fitness < best_run[r.algorithm].fitness:
            best_run[r.algorithm] = r
    split = {a: split_vector(r.best, cfg) for a, r in best_run.items()}
    best = {a: p for a, (p, _) in split.items()}
    configs = {a: c for a, (_, c) in split.items()}

    # The figures first: with a LocalPool they are drawn on its workers
    # while this process computes the tables.
    fig_paths = [
        figs / "published_gains.png",
        figs / "fig08_contours.png",
        figs / "fig09_learning_curves.png",
    ]
    jobs: List[tuple] = [
        ("published", fig_paths[0], list(spec.contours), cfg.replace(tune_scales=False)),
        ("contours", fig_paths[1], cfg.contour_variant),
        ("learning", fig_paths[2], results, spec.evaluations),
    ]
    for a, p in best.items():
        for name in spec.contours:
            path = figs / f"tracking_{a}_{name}.png"
            jobs.append(("tracking", path, a, name, p, configs[a]))
            fig_paths.append(path)
    pending = None
    if pmap is None:
        for job in jobs:
            _draw_job(job)
    elif hasattr(pmap, "submit"):
        pending = pmap.submit(_draw_job, jobs)
    else:
        list(pmap(_draw_job, jobs))
    try:
        fr = friedman(results)
        tables = study_tables(spec, results, best, fr, configs)
        if pending is not None:
            pending.result()
    except BaseException:
        # Ctrl-C or a failure here: drop the figures not yet drawn.
        if pending is not None:
            pending.cancel()
        raise
    for name, df in tables.items():
        df.write_csv(tabs / f"{name}.csv")
        (tabs / f"{name}.md").write_text(to_markdown(df) + "\n", encoding="utf-8")

    # Each algorithm's best controller, for a servo loop; the report says
    # which chatter (the export's warning would repeat it on stderr).
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ChatterWarning)
        exports = {
            a: export_controller(p, out / "controllers" / a, config=configs[a])
            for a, p in best.items()
        }
    controllers = {a: e.source for a, e in exports.items()}

    meta = {
        "algorithms": list(spec.algorithms),
        "seeds": list(spec.seeds),
        "iterations (paper)": spec.iterations,
        "population": spec.population,
        "evaluation budget per run": spec.evaluations,
        "contours": list(spec.contours),
        "runs finished": len(results),
        "runs reused from an earlier invocation": outcome.skipped,
        "runs failed": [f"{k}: {e}" for k, e in outcome.failed],
        "study wall time (s)": round(outcome.wall, 2),
        "friedman": {k: v for k, v in fr.items()},
        "versions": _versions(),
    }
    (out / "study.json").write_text(json.dumps(meta, indent=2, default=str), encoding="utf-8")
    ctl = {a: (e.source.relative_to(out).as_posix(), e.not_deployable) for a, e in exports.items()}
    md = _markdown(spec, tables, fig_paths, meta, out, ctl)
    md_path = out / "report.md"
    md_path.write_text(md, encoding="utf-8")
    html_path = out / "report.html"
    html_path.write_text(_html(spec, tables, fig_paths, meta, ctl), encoding="utf-8")
    return Report(tables, fig_paths, html_path, md_path, controllers)


_TITLES = {
    "table4_gains": (
        "Table 4 analog: best gains per algorithm (paper column order), ours beside the paper's"
    ),
    "table5_metrics": (
        "Table 5 analog: the best gains of each algorithm on each contour, "
        "beside the paper's Table 5"
    ),
    "effort": (
        "Control effort of each algorithm's best gains (RMS du in V per sample, u in V) and "
        "whether the controller could go to a drive (docs/objectives.md)"
    ),
    "published_gains": "The paper's own Table 4 gains run in this simulator, beside its Table 5",
    "tuned_scales": "The normalisation scales tuned with the gains (tune_scales), per algorithm",
    "runs": "Every run",
    "statistics": "Final fitness over seeds (median, quartiles, best, worst; mean Friedman rank)",
    "ranksum_pvalues": "Pairwise Wilcoxon rank-sum p-values (two-sided)",
}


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


def _intro(cfg: Any) -> str:
    """The report's opening paragraph: what was run, under which conventions."""
    from ..calibration import table4_reading

    common = (
        "Each algorithm had the same evaluation budget and, within a seed, the same initial "
        "population. " + _tuned_for(cfg)
    )
    if table4_reading(cfg) != "literal":
        return common + (
            "The study runs under the conventions recovered from the paper's Tables 4 and 5 "
            '(SimConfig.preset("paper"): the normalisation fitted to Table 5, Table 4\'s mu and '
            "lambda exchanged, the Y coupling models left out). The first table is the paper's "
            "own gains under them beside its Table 5: a fit within a factor of about 3, not a "
            "reproduction (docs/reproduction.md). The tuned rows then say how this package's "
            "optimisers do under the same conventions."
        )
    return common + (
        "The study runs under the specification's conventions (SimConfig()). The paper gives "
        "neither its normalisation, time law nor fuzzy universes, so its published gains are not "
        "expected to reproduce its numbers here (the first table); the tuned gains are this "
        "simulator's own (see docs/reproduction.md)."
    )


_CONTROLLERS = (
    "Each algorithm's best gains as a C99 controller (one call per sample; the "
    "simulator's voltages to the bit when compiled with -ffp-contract=off), with a JSON "
    "description of every coefficient and a replay program (docs/export.md):"
)


def _verdict(why: Optional[str]) -> str:
    """A controller's line in the report: fit for a drive, or why not."""
    return "no chatter on the paper's contours" if why is None else f"NOT deployable: {why}"


def _markdown(
    spec, tables, figs, meta, out: Path, controllers: Dict[str, Tuple[str, Optional[str]]]
) -> str:
    lines = ["# gantry_rs: reproduction of Mao, Chen and Kao (2024)", "", _intro(spec.config), ""]
    for name, df in tables.items():
        lines += [f"## {_TITLES[name]}", "", to_markdown(df), ""]
    lines += ["## Figures", ""]
    for f in figs:
        lines += [f"![{f.stem}]({f.relative_to(out).as_posix()})", ""]
    lines += ["## Tuned controllers", "", _CONTROLLERS, ""]
    lines += [
        f"- {display_name(a)}: `{c}` ({_verdict(why)})" for a, (c, why) in controllers.items()
    ] + [""]
    lines += ["## Study", "", "```json", json.dumps(meta, indent=2, default=str), "```", ""]
    lines += ["## Configuration", "", "```toml", spec.config.to_toml(), "```", ""]
    return "\n".join(lines)


def _img(path: Path) -> str:
    data = base64.b64encode(path.read_bytes()).decode()
    name = html.escape(path.stem)
    return (
        f'<figure><img alt="{name}" src="data:image/png;base64,{data}">'
        f"<figcaption>{name}</figcaption></figure>"
    )


def _html(spec, tables, figs, meta, controllers: Dict[str, Tuple[str, Optional[str]]]) -> str:
    css = (
        "body{font-family:sans-serif;max-width:1200px;margin:2em auto;padding:0 1em}"
        "table{border-collapse:collapse;font-size:13px;margin-bottom:1.5em}"
        "td,th{border:1px solid #ccc;padding:3px 6px;text-align:right}"
        "th{background:#f0f0f0}img{max-width:100%}pre{background:#f7f7f7;padding:1em;overflow:auto}"
    )
    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'>",
        "<title>gantry_rs reproduction report</title>",
        f"<style>{css}</style></head><body>",
        "<h1>gantry_rs: reproduction of Mao, Chen and Kao (2024)</h1>",
        f"<p>{html.escape(_intro(spec.config))}</p>",
    ]
    for name, df in tables.items():
        parts += [f"<h2>{html.escape(_TITLES[name])}</h2>", to_html_table(df)]
    parts.append("<h2>Figures</h2>")
    parts += [_img(f) for f in figs]
    parts += ["<h2>Tuned controllers</h2>", f"<p>{html.escape(_CONTROLLERS)}</p>", "<ul>"]
    parts += [
        f"<li>{html.escape(display_name(a))}: <code>{html.escape(c)}</code> "
        f"({html.escape(_verdict(why))})</li>"
        for a, (c, why) in controllers.items()
    ]
    parts += ["</ul>"]
    parts += [
        "<h2>Study, versions and run times</h2>",
        f"<pre>{html.escape(json.dumps(meta, indent=2, default=str))}</pre>",
        "<h2>Configuration</h2>",
        f"<pre>{html.escape(spec.config.to_toml())}</pre>",
        "</body></html>",
    ]
    return "\n".join(parts)
