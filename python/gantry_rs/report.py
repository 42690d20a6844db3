"""Tables, figures and the HTML/Markdown report of the paper's study.

Needs the ``report`` extra (matplotlib, scipy, dask[distributed]):
``pip install 'gantry_rs[report]'``.
"""

from __future__ import annotations

import base64
import html
import json
import platform
import sys
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Dict, Iterable, List, Optional, Sequence

import numpy as np
import polars as pl

from . import _core, paper
from .config import SimConfig
from .contours import contour
from .params import PRESETS, Params
from .results import evaluate, simulate
from .study import (
    RunResult,
    StudyOutcome,
    StudySpec,
    friedman,
    pairwise_ranksums,
    summary_statistics,
)

__all__ = ["write_report", "presets_table", "table4", "table5", "require_report_extra"]

NAMES_T4 = ("ke", "mu", "kde", "lambda", "beta", "alpha")  # Table 4's column order
AXES = ("x", "ym", "ys")


def require_report_extra() -> None:
    missing = []
    for mod in ("matplotlib", "scipy"):
        try:
            __import__(mod)
        except ImportError:
            missing.append(mod)
    if missing:
        raise ImportError(
            f"{', '.join(missing)} not installed: the report needs the extra, "
            "pip install 'gantry_rs[report]'"
        )


# ---------------------------------------------------------------- tables


def presets_table(config: Optional[SimConfig] = None) -> pl.DataFrame:
    """The paper's Table 4 gains run in this simulator, beside its Table 5."""
    cfg = config or SimConfig()
    frames = [
        evaluate(p, config=cfg).with_columns(pl.lit(name).alias("algorithm"))  # type: ignore[union-attr]
        for name, p in PRESETS.items()
    ]
    ours = pl.concat(frames).select(
        "algorithm", "contour", "ate", "tesd", "itae", "max_sync", "contour_error_mean", "diverged"
    )
    return ours.join(paper.table5(), on=["algorithm", "contour"], how="left")


def table4(best: Dict[str, Params]) -> pl.DataFrame:
    """Best gains per algorithm in Table 4's column order, ours beside the paper's."""
    rows = []
    for alg, p in best.items():
        for source, params in (("gantry_rs", p), ("paper", PRESETS.get(alg.upper()))):
            if params is None:
                continue
            for axis in AXES:
                row: Dict[str, Any] = {"algorithm": alg.upper(), "source": source, "axis": axis}
                for n in NAMES_T4:
                    row[n] = params[f"{axis}.{n}"]
                rows.append(row)
    return pl.DataFrame(rows)


def table5(per_contour: Dict[str, pl.DataFrame]) -> pl.DataFrame:
    """ATE, TESD, ITAE per contour and average, per algorithm, beside Table 5;
    sync and contour errors as extra columns."""
    frames = []
    for alg, df in per_contour.items():
        frames.append(
            df.select(
                pl.lit(alg.upper()).alias("algorithm"),
                "contour",
                "ate",
                "tesd",
                "itae",
                "max_sync",
                "contour_error_mean",
                "contour_error_max",
                "diverged",
            )
        )
    ours = pl.concat(frames)
    t5 = paper.table5()
    return ours.join(t5, on=["algorithm", "contour"], how="left").select(
        "algorithm",
        "contour",
        "ate",
        "paper_ate",
        "tesd",
        "paper_tesd",
        "itae",
        "paper_itae",
        "max_sync",
        "contour_error_mean",
        "contour_error_max",
        "diverged",
    )


def to_markdown(df: pl.DataFrame, digits: int = 4) -> str:
    def cell(v: Any) -> str:
        if v is None:
            return ""
        if isinstance(v, float):
            if not np.isfinite(v):
                return str(v)
            return (
                f"{v:.{digits}g}"
                if abs(v) >= 1e5 or (v != 0 and abs(v) < 1e-3)
                else f"{v:.{digits}f}"
            )
        return str(v)

    head = "| " + " | ".join(df.columns) + " |"
    sep = "|" + "|".join("---" for _ in df.columns) + "|"
    body = ["| " + " | ".join(cell(v) for v in row) + " |" for row in df.iter_rows()]
    return "\n".join([head, sep, *body])


def to_html_table(df: pl.DataFrame, digits: int = 4) -> str:
    out = ["<table><thead><tr>"]
    out += [f"<th>{html.escape(c)}</th>" for c in df.columns]
    out.append("</tr></thead><tbody>")
    for row in df.iter_rows():
        out.append("<tr>")
        for v in row:
            if isinstance(v, float):
                s = f"{v:.{digits}f}" if np.isfinite(v) and abs(v) < 1e5 else f"{v:.{digits}g}"
            else:
                s = "" if v is None else str(v)
            out.append(f"<td>{html.escape(s)}</td>")
        out.append("</tr>")
    out.append("</tbody></table>")
    return "".join(out)


# --------------------------------------------------------------- figures


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def fig_contours(path: Path, variant: str) -> None:
    """Figure 8 analog: the four reference contours and their control points."""
    plt = _plt()
    fig, axs = plt.subplots(2, 2, figsize=(9, 8))
    for ax, name in zip(axs.ravel(), ("star", "bow", "circle", "heart")):
        c = contour(name, variant)
        p = c.evaluate(np.linspace(0, 1, 2001))
        ax.plot(p[:, 0], p[:, 1], "b-", lw=1.5, label="NURBS")
        ax.plot(
            c.points[:, 0], c.points[:, 1], "o--", color="0.5", ms=4, lw=0.8, label="control points"
        )
        ax.set_title(name)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x (um)")
        ax.set_ylabel("y (um)")
        ax.grid(alpha=0.3)
    axs[0, 0].legend(fontsize=8)
    fig.suptitle(f"Reference contours ({variant} Table 2)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def fig_learning(path: Path, results: Sequence[RunResult], budget: int) -> None:
    """Figure 9 analog: best fitness vs evaluations, log y; median and IQR over seeds."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 5))
    for alg in dict.fromkeys(r.algorithm for r in results):
        runs = [r for r in results if r.algorithm == alg]
        # From the first evaluation count at which every run has a value.
        grid = np.linspace(max(r.history["evaluations"][0] for r in runs), budget, 300)
        curves = []
        for r in runs:
            ev = np.asarray(r.history["evaluations"], dtype=float)
            best = np.asarray(r.history["best"], dtype=float)
            idx = np.searchsorted(ev, grid, side="right") - 1
            curves.append(np.where(idx >= 0, best[np.clip(idx, 0, None)], np.nan))
        c = np.array(curves)
        med = np.nanmedian(c, axis=0)
        (line,) = ax.plot(grid, med, label=f"{alg.upper()} (n={len(curves)})")
        if len(curves) > 1:
            q1, q3 = np.nanpercentile(c, [25, 75], axis=0)
            ax.fill_between(grid, q1, q3, color=line.get_color(), alpha=0.2)
    ax.set_yscale("log")
    ax.set_xlabel("fitness evaluations")
    ax.set_ylabel("best fitness (mean ITAE, eq. 29)")
    ax.set_title("Learning curves (median; band: inter-quartile range over seeds)")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


class _TrackingCanvas:
    """The tracking figure's artists, built once per thread and redrawn with
    each run's data: building the figure, its axes and ticks is about 45 %
    of drawing one (0.36 s fresh against 0.20 s reused, measured)."""

    def __init__(self) -> None:
        # Outside pyplot: a figure kept for reuse must not show up among the
        # caller's open figures.
        from matplotlib.figure import Figure

        fig = Figure(figsize=(11, 8))
        axs = fig.subplots(2, 2)
        self.fig, self.axs = fig, axs
        (self.ex,) = axs[0, 0].plot([], [], lw=0.8)
        axs[0, 0].set_title("(a) X tracking error")
        axs[0, 0].set_ylabel("e_x (um)")
        (self.eym,) = axs[0, 1].plot([], [], lw=0.8, label="master")
        (self.eys,) = axs[0, 1].plot([], [], lw=0.8, label="slave")
        axs[0, 1].set_title("(b) Y tracking errors")
        axs[0, 1].set_ylabel("e_y (um)")
        axs[0, 1].legend(fontsize=8)
        (self.esync,) = axs[1, 0].plot([], [], lw=0.8, color="C3")
        axs[1, 0].set_title("(c) synchronisation error y_M - y_S")
        axs[1, 0].set_ylabel("e_sync (um)")
        for ax in (axs[0, 0], axs[0, 1], axs[1, 0]):
            ax.set_xlabel("t (s)")
            ax.grid(alpha=0.3)
        ax = axs[1, 1]
        (self.ref,) = ax.plot([], [], color="0.6", lw=2.5, label="reference")
        self.actual = ax.scatter([0.0], [0.0], c=[0.0], s=3, cmap="viridis", label="actual")
        self.colorbar = fig.colorbar(self.actual, ax=ax, label="contour error (um)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title("(d) X-Y: reference and actual")
        ax.set_xlabel("x (um)")
        ax.set_ylabel("(y_M + y_S)/2 (um)")
        # The scatter's legend marker in the colour of zero error (a legend
        # made from the scatter would keep the colour it had when built).
        from matplotlib.lines import Line2D

        marker = Line2D(
            [], [], ls="", marker="o", ms=2, color=self.actual.cmap(0.0), label="actual"
        )
        ax.legend(handles=[self.ref, marker], fontsize=8, loc="upper right")
        self.title = fig.suptitle("")
        # Fixed margins: tight_layout would draw each figure an extra time
        # to measure it.
        fig.subplots_adjust(left=0.08, right=0.97, bottom=0.07, top=0.92, wspace=0.28, hspace=0.3)


_CANVASES: Dict[int, _TrackingCanvas] = {}


def fig_tracking(path: Path, alg: str, name: str, params: Params, cfg: SimConfig) -> None:
    """Figures 10-17 analog: X error, Y errors, sync error, XY with contour error."""
    res = simulate(params, name, cfg)
    t = res.trace
    tt = t["t"].to_numpy()
    cv = _CANVASES.get(threading.get_ident())
    if cv is None:
        cv = _CANVASES[threading.get_ident()] = _TrackingCanvas()
    cv.ex.set_data(tt, t["ex"].to_numpy())
    cv.eym.set_data(tt, t["eym"].to_numpy())
    cv.eys.set_data(tt, t["eys"].to_numpy())
    cv.esync.set_data(tt, t["esync"].to_numpy())
    for ax in (cv.axs[0, 0], cv.axs[0, 1], cv.axs[1, 0]):
        ax.relim()
        ax.autoscale_view()
    c = res.contour
    xs = t["x"].to_numpy()
    ys = 0.5 * (t["ym"].to_numpy() + t["ys"].to_numpy())
    step = max(1, len(xs) // 2000)
    pts = np.column_stack([xs[::step], ys[::step]])
    dist, _ = c.project(pts)
    ref = c.evaluate(np.linspace(0, 1, 2001))
    cv.ref.set_data(ref[:, 0], ref[:, 1])
    cv.actual.set_offsets(pts)
    cv.actual.set_array(dist)
    cv.actual.set_clim(float(np.min(dist)), float(np.max(dist)))
    cv.colorbar.update_normal(cv.actual)
    ax = cv.axs[1, 1]
    # This run's data only (the artists were drawn with earlier runs').
    ax.ignore_existing_data_limits = True
    ax.update_datalim(ref)
    ax.update_datalim(pts)
    ax.autoscale_view()
    m = res.metrics
    cv.title.set_text(
        f"{alg.upper()} on the {name}: ITAE {m['itae']:.1f}, ATE {m['ate']:.2f} um, "
        f"max sync {m['max_sync']:.1f} um, mean contour error {m['contour_error_mean']:.2f} um"
    )
    cv.fig.savefig(path, dpi=80)


_FIGURES: Dict[str, Callable[..., None]] = {
    "contours": fig_contours,
    "learning": fig_learning,
    "tracking": fig_tracking,
}


def _draw_job(job: tuple) -> None:
    """One figure job ``(kind, path, *args)``: a picklable top-level function
    for a parallel map."""
    _FIGURES[job[0]](*job[1:])


# ---------------------------------------------------------------- report


@dataclass
class Report:
    tables: Dict[str, pl.DataFrame]
    figures: List[Path]
    html: Path
    markdown: Path


def _versions() -> Dict[str, str]:
    v = {
        "gantry_rs": _core.__version__,
        "simd": _core.simd_isa(),
        "python": sys.version.split()[0],
        "platform": platform.platform(),
    }
    for mod in ("numpy", "polars", "scipy", "matplotlib", "dask", "distributed"):
        try:
            v[mod] = __import__(mod).__version__
        except ImportError:
            pass
    return v


def _tables(
    spec: StudySpec,
    results: Sequence[RunResult],
    best: Dict[str, Params],
    fr: Dict[str, Any],
) -> Dict[str, pl.DataFrame]:
    """Every table of the report, written to ``tables/`` by the caller."""
    cfg = spec.config
    per_contour = {a: evaluate(p, list(spec.contours), cfg) for a, p in best.items()}
    tables: Dict[str, pl.DataFrame] = {
        "table4_gains": table4(best),
        "table5_metrics": table5(per_contour),  # type: ignore[arg-type]
        "published_gains": presets_table(cfg),
        "runs": pl.DataFrame(
            {
                "algorithm": [r.algorithm for r in results],
                "seed": [r.seed for r in results],
                "fitness": [r.fitness for r in results],
                "evaluations": [r.evaluations for r in results],
                "iterations": [r.iterations for r in results],
                "elapsed_s": [r.elapsed for r in results],
            }
        ),
        "statistics": summary_statistics(results, fr),
    }
    if len({r.seed for r in results}) >= 2:
        tables["ranksum_pvalues"] = pairwise_ranksums(results)
    return tables


def write_report(
    spec: StudySpec,
    outcome: StudyOutcome,
    out: Path,
    pmap: Optional[Callable[..., Iterable[Any]]] = None,
) -> Report:
    """Write every table (CSV and Markdown), figure (PNG) and the reports.

    ``pmap(fn, *iterables)``, a parallel ``map``, renders the figures side by
    side; one with a ``submit`` method (:class:`gantry_rs.study.ClusterMap`)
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
    best = {a: Params.from_vector(r.best, check_bounds=False) for a, r in best_run.items()}

    # The figures first: with a ClusterMap they are drawn on its workers
    # while this process computes the tables.
    fig_paths = [figs / "fig08_contours.png", figs / "fig09_learning_curves.png"]
    jobs: List[tuple] = [
        ("contours", fig_paths[0], cfg.contour_variant),
        ("learning", fig_paths[1], results, spec.evaluations),
    ]
    for a, p in best.items():
        for name in spec.contours:
            path = figs / f"tracking_{a}_{name}.png"
            jobs.append(("tracking", path, a, name, p, cfg))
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
        tables = _tables(spec, results, best, fr)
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
    md = _markdown(spec, tables, fig_paths, meta, out)
    md_path = out / "report.md"
    md_path.write_text(md, encoding="utf-8")
    html_path = out / "report.html"
    html_path.write_text(_html(spec, tables, fig_paths, meta), encoding="utf-8")
    return Report(tables, fig_paths, html_path, md_path)


_TITLES = {
    "table4_gains": (
        "Table 4 analog: best gains per algorithm (paper column order), ours beside the paper's"
    ),
    "table5_metrics": (
        "Table 5 analog: the best gains of each algorithm on each contour, "
        "beside the paper's Table 5"
    ),
    "published_gains": "The paper's own Table 4 gains run in this simulator, beside its Table 5",
    "runs": "Every run",
    "statistics": "Final fitness over seeds (median, quartiles, best, worst; mean Friedman rank)",
    "ranksum_pvalues": "Pairwise Wilcoxon rank-sum p-values (two-sided)",
}

_INTRO = (
    "Each algorithm had the same evaluation budget and, within a seed, the same initial "
    "population. The paper gives neither its normalisation, time law nor fuzzy universes, so its "
    "published gains are not expected to reproduce its numbers here; the tuned gains are this "
    "simulator's own (see docs/reproduction.md)."
)


def _markdown(spec, tables, figs, meta, out: Path) -> str:
    lines = ["# gantry_rs: reproduction of Mao, Chen and Kao (2024)", "", _INTRO, ""]
    for name, df in tables.items():
        lines += [f"## {_TITLES[name]}", "", to_markdown(df), ""]
    lines += ["## Figures", ""]
    for f in figs:
        lines += [f"![{f.stem}]({f.relative_to(out).as_posix()})", ""]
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


def _html(spec, tables, figs, meta) -> str:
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
        f"<p>{html.escape(_INTRO)}</p>",
    ]
    for name, df in tables.items():
        parts += [f"<h2>{html.escape(_TITLES[name])}</h2>", to_html_table(df)]
    parts.append("<h2>Figures</h2>")
    parts += [_img(f) for f in figs]
    parts += [
        "<h2>Study, versions and run times</h2>",
        f"<pre>{html.escape(json.dumps(meta, indent=2, default=str))}</pre>",
        "<h2>Configuration</h2>",
        f"<pre>{html.escape(spec.config.to_toml())}</pre>",
        "</body></html>",
    ]
    return "\n".join(parts)
