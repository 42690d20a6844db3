"""The report's tables: Tables 4 and 5 analogs, the paper's own gains run
here, the runs and their statistics; Markdown and HTML renderings of a
table."""

from __future__ import annotations

import html
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np
import polars as pl

from .. import paper
from ..calibration import PAPER_HYPOTHESIS, read_table4, table4_reading
from ..config import SimConfig
from ..params import PRESETS, Params
from ..plots import display_name
from ..results import deployable, evaluate
from ..study import RunResult, StudySpec, pairwise_ranksums, summary_statistics

NAMES_T4 = ("ke", "mu", "kde", "lambda", "beta", "alpha")  # Table 4's column order


AXES = ("x", "ym", "ys")


def compared_ate(config: SimConfig) -> str:
    """The metric compared with the paper's ATE under ``config``: under the
    recovered conventions they read Table 5's ATE (and TESD) as the mean
    (and SD) of the contour error, ``contour_error_mean``; otherwise the
    ATE itself."""

    recovered = table4_reading(config) != "literal"
    return "contour_error_mean" if recovered and PAPER_HYPOTHESIS.ate == "contour" else "ate"


def _beside_the_paper(metric: str) -> Tuple[str, ...]:
    """Table 5's columns, each of ours beside the paper's that it is
    compared with: under the recovered conventions the contour error's
    mean and SD beside the paper's ATE and TESD, the tracking ATE and
    TESD after."""
    if metric == "ate":
        return ("ate", "paper_ate", "tesd", "paper_tesd", "itae", "paper_itae")
    return (
        "contour_error_mean",
        "paper_ate",
        "contour_error_std",
        "paper_tesd",
        "itae",
        "paper_itae",
        "ate",
        "tesd",
    )


#: The effort columns of the effort table, per contour.
EFFORT_COLUMNS = (
    "du_rms_x",
    "du_rms_ym",
    "du_rms_ys",
    "u_rms_x",
    "u_rms_ym",
    "u_rms_ys",
    "u_peak",
    "saturation_fraction",
    "effort_share",
)


def with_deployability(df: pl.DataFrame) -> pl.DataFrame:
    """``df`` (rows of :func:`gantry_rs.evaluate`) with ``deployable``
    ("yes" or "no") and ``reason`` (why not: divergence, or each chatter
    threshold crossed; docs/objectives.md)."""
    verdicts = [deployable(row) for row in df.iter_rows(named=True)]
    return df.with_columns(
        pl.Series("deployable", ["yes" if ok else "no" for ok, _ in verdicts]),
        pl.Series("reason", [why for _, why in verdicts]),
    )


def presets_table(config: Optional[SimConfig] = None) -> pl.DataFrame:
    """The paper's Table 4 gains run in this simulator, beside its Table 5.

    Under ``SimConfig.preset("paper")`` the gains are read as that preset's
    calibration read them (``gantry_rs.calibration.paper_case``); under any other config
    as Table 4 labels them. They are FOFPID gains: under a config of
    another law they run as the FOFPID, the config's other settings kept."""

    cfg = config or SimConfig()
    if cfg.controller != "fofpid":
        cfg = cfg.replace(controller="fofpid")
    reading = table4_reading(cfg)
    frames = [
        evaluate(read_table4(p, reading), config=cfg).with_columns(  # type: ignore[union-attr]
            pl.lit(name).alias("algorithm"), pl.lit(reading).alias("reading")
        )
        for name, p in PRESETS.items()
    ]
    ours = with_deployability(pl.concat(frames)).select(
        "algorithm",
        "reading",
        "contour",
        "ate",
        "tesd",
        "itae",
        "max_sync",
        "contour_error_mean",
        "contour_error_std",
        "diverged",
        "du_rms",
        "deployable",
    )
    first = _beside_the_paper(compared_ate(cfg))
    rest = [c for c in ("max_sync", "contour_error_mean", "diverged", "du_rms") if c not in first]
    return ours.join(paper.table5(), on=["algorithm", "contour"], how="left").select(
        "algorithm", "reading", "contour", *first, *rest, "deployable"
    )


def table4(best: Dict[str, Params], reading: str = "literal") -> pl.DataFrame:
    """Best gains per algorithm in Table 4's column order, ours beside the
    paper's; the paper's read as ``reading`` says (under the recovered
    conventions its mu and lambda exchanged, the source then
    ``paper (mu-lambda)``), so that the two rows mean the same."""

    rows = []
    label = "paper" if reading == "literal" else f"paper ({reading})"
    for alg, p in best.items():
        paper = PRESETS.get(alg.upper())
        if paper is not None:
            paper = read_table4(paper, reading)
        for source, params in (("gantry_rs", p), (label, paper)):
            if params is None:
                continue
            for axis in AXES:
                row: Dict[str, Any] = {
                    "algorithm": display_name(alg),
                    "source": source,
                    "axis": axis,
                }
                for n in NAMES_T4:
                    row[n] = params[f"{axis}.{n}"]
                rows.append(row)
    return pl.DataFrame(rows)


def table5(per_contour: Dict[str, pl.DataFrame], metric: str = "ate") -> pl.DataFrame:
    """ATE, TESD, ITAE per contour and average, per algorithm, beside Table 5
    (``metric``: the one read as the paper's ATE, :func:`compared_ate`);
    sync and contour errors, the overall RMS du and whether the controller
    could go to a drive as extra columns."""
    frames = []
    for alg, df in per_contour.items():
        frames.append(
            with_deployability(df).select(
                pl.lit(display_name(alg)).alias("algorithm"),
                "contour",
                "ate",
                "tesd",
                "itae",
                "max_sync",
                "contour_error_mean",
                "contour_error_std",
                "contour_error_max",
                "diverged",
                "du_rms",
                "deployable",
            )
        )
    ours = pl.concat(frames)
    t5 = paper.table5()
    first = _beside_the_paper(metric)
    rest = [
        c
        for c in ("max_sync", "contour_error_mean", "contour_error_max", "diverged", "du_rms")
        if c not in first
    ]
    return ours.join(t5, on=["algorithm", "contour"], how="left").select(
        "algorithm", "contour", *first, *rest, "deployable"
    )


def effort_table(per_contour: Dict[str, pl.DataFrame]) -> pl.DataFrame:
    """Per algorithm and contour (and the average), the control effort of
    its best gains: RMS du and RMS u per axis, peak voltage, saturation,
    the master's share of the Y effort, and whether the controller could
    go to a drive, with the reason when not."""
    frames = [
        with_deployability(df).select(
            pl.lit(display_name(alg)).alias("algorithm"),
            "contour",
            *EFFORT_COLUMNS,
            "deployable",
            "reason",
        )
        for alg, df in per_contour.items()
    ]
    return pl.concat(frames)


#: The margins table's columns beside the algorithm and the loop.
MARGIN_COLUMNS = (
    "crossover_hz",
    "phase_margin_deg",
    "gain_margin_db",
    "gain_reduction_db",
    "ms",
    "stable",
)


def margins_table(descriptions: Dict[str, Dict[str, Any]]) -> pl.DataFrame:
    """Per algorithm and loop, the margins of its best gains linearised at
    the origin, as the exported controller's JSON carries them
    (docs/diagnostics.md). ``descriptions``: algorithm -> that JSON."""
    rows = [
        {"algorithm": display_name(alg), "loop": loop, **{k: m[k] for k in MARGIN_COLUMNS}}
        for alg, doc in descriptions.items()
        for loop, m in doc["margins"]["loops"].items()
        if loop in ("x", "ym", "ys")
    ]
    schema = {"algorithm": pl.String, "loop": pl.String}
    schema.update({k: pl.Float64 for k in MARGIN_COLUMNS if k != "stable"})
    schema["stable"] = pl.Boolean
    return pl.DataFrame(rows, schema=schema)


#: Metric columns as people read them: (name, unit).
_LABELS: Dict[str, Tuple[str, str]] = {
    "ate": ("ATE", "µm"),
    "tesd": ("TESD", "µm"),
    "itae": ("ITAE", "µm·s²"),
    "max_sync": ("max sync", "µm"),
    "max_error": ("max error", "µm"),
    "contour_error_mean": ("mean contour error", "µm"),
    "contour_error_max": ("max contour error", "µm"),
    "contour_error_std": ("contour error SD", "µm"),
    "fitness": ("fitness", ""),
    "du_rms": ("RMS du", "V/sample"),
    "u_rms": ("RMS u", "V"),
    "u_peak": ("peak u", "V"),
    "saturation_fraction": ("saturated", "fraction of samples"),
    "effort_share": ("master share of Y effort", ""),
    "elapsed_s": ("elapsed", "s"),
    "median": ("median", ""),
    "mean_rank": ("mean Friedman rank", ""),
}

#: Columns whose header is not a metric's with a suffix.
_EXACT: Dict[str, str] = {
    "fitness_median": "final fitness (median)",
    "itae_ratio": "ITAE ratio",
    "ate_compared": "ATE compared (µm)",
    "ate_ratio": "ATE ratio",
    "published_itae_ratio": "paper's gains here: ITAE ratio",
    "published_ate_ratio": "paper's gains here: ATE ratio",
    "du_rms_worst": "worst axis RMS du (V/sample)",
    "fitness_ratio": "fitness over the FOFPID's",
    "ranksum_p": "rank-sum p vs the FOFPID",
    "chattering": "runs chattering",
    "saturation_worst": "most saturated (fraction of samples)",
    "crossover_hz": "gain crossover (Hz)",
    "phase_margin_deg": "phase margin (°)",
    "gain_margin_db": "gain margin (dB)",
    "gain_reduction_db": "gain reduction margin (dB)",
    "ms": "Ms (sensitivity peak)",
    "stable": "linear loop stable",
}


def label(column: str) -> str:
    """The header people read for a table column: ``ate`` -> ``ATE (µm)``,
    ``paper_ate`` -> ``paper ATE (µm)``, ``tesd_median`` -> ``TESD median
    (µm)``; other columns as they are. CSV files keep the column names."""
    if column in _EXACT:
        return _EXACT[column]
    prefix, rest = ("paper ", column[6:]) if column.startswith("paper_") else ("", column)
    for key in sorted(_LABELS, key=len, reverse=True):
        if rest == key or rest.startswith(key + "_"):
            name, unit = _LABELS[key]
            extra = rest[len(key) :].replace("_", " ").replace(" iqr", " IQR")
            return f"{prefix}{name}{extra}" + (f" ({unit})" if unit else "")
    return column


def column_format(values: Sequence[Any]) -> Any:
    """One number format for a whole column: floats with the decimals that
    give its largest magnitude five significant digits (at most four
    decimals), or four significant digits in scientific form when the
    column holds magnitudes of 1e5 and more or below 1e-3; booleans as
    yes/no; None as an empty cell."""
    floats = [abs(v) for v in values if isinstance(v, float) and np.isfinite(v)]
    big = max(floats, default=0.0)
    if big >= 1e5 or (0 < big < 1e-3):
        fmt = "{:.4g}"
    else:
        decimals = 4 if big == 0 else int(min(4, max(0, 4 - np.floor(np.log10(big)))))
        fmt = "{:.%sf}".replace("%s", str(decimals))

    def cell(v: Any) -> str:
        if v is None:
            return ""
        if isinstance(v, bool):
            return "yes" if v else "no"
        if isinstance(v, float):
            return fmt.format(v) if np.isfinite(v) else str(v)
        return str(v)

    return cell


def _cells(df: pl.DataFrame) -> List[List[str]]:
    fmts = [column_format(df[c].to_list()) for c in df.columns]
    return [[f(v) for f, v in zip(fmts, row)] for row in df.iter_rows()]


def to_markdown(df: pl.DataFrame) -> str:
    head = "| " + " | ".join(label(c) for c in df.columns) + " |"
    sep = "|" + "|".join("---" for _ in df.columns) + "|"
    body = ["| " + " | ".join(row) + " |" for row in _cells(df)]
    return "\n".join([head, sep, *body])


def to_html_table(df: pl.DataFrame) -> str:
    """A table in a box that scrolls sideways when it is wider than the
    page (the page itself never does)."""
    out = ["<div class='table'><table><thead><tr>"]
    out += [f"<th>{html.escape(label(c))}</th>" for c in df.columns]
    out.append("</tr></thead><tbody>")
    # Text columns left-aligned (and wrapped), numbers right-aligned.
    text = [df[c].dtype == pl.Utf8 for c in df.columns]
    for row in _cells(df):
        out.append(
            "<tr>"
            + "".join(
                f"<td class='t'>{html.escape(s)}</td>" if t else f"<td>{html.escape(s)}</td>"
                for s, t in zip(row, text)
            )
            + "</tr>"
        )
    out.append("</tbody></table></div>")
    return "".join(out)


def scales_table(configs: Dict[str, SimConfig]) -> pl.DataFrame:
    """The normalisation scales each algorithm's best runs under (tuned
    with ``tune_scales``), one row per algorithm and axis."""
    rows = []
    for alg, c in configs.items():
        for axis in AXES:
            s = getattr(c.axes, axis)
            rows.append(
                {
                    "algorithm": display_name(alg),
                    "axis": axis,
                    "e_scale": s.e_scale,
                    "de_scale": s.de_scale,
                    "u_scale": s.u_scale,
                }
            )
    return pl.DataFrame(rows)


def study_tables(
    spec: StudySpec,
    results: Sequence[RunResult],
    best: Dict[str, Params],
    fr: Dict[str, Any],
    configs: Optional[Dict[str, SimConfig]] = None,
) -> Dict[str, pl.DataFrame]:
    """Every table of the report, written to ``tables/`` by the caller.
    ``configs``: the config each algorithm's best runs under (with tuned
    scales, its own); by default the study's."""

    cfg = spec.config
    configs = configs or {a: cfg for a in best}
    per_contour = {a: evaluate(p, list(spec.contours), configs[a]) for a, p in best.items()}
    # The paper's own gains first: what its conventions (or these) make of them.
    tables: Dict[str, pl.DataFrame] = {
        "published_gains": presets_table(cfg.replace(tune_scales=False)),
        "table4_gains": table4(best, table4_reading(cfg)),
        "table5_metrics": table5(per_contour, compared_ate(cfg)),  # type: ignore[arg-type]
        "effort": effort_table(per_contour),  # type: ignore[arg-type]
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
    if cfg.tune_scales:
        tables["tuned_scales"] = scales_table(configs)
    if len({r.seed for r in results}) >= 2:
        tables["ranksum_pvalues"] = pairwise_ranksums(results)
    return tables
