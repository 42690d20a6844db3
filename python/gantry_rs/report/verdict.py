"""The report's answer, computed from its tables: who won, how the tuned
results and the paper's own gains compare with its Table 5 (as ratios), and
a few generated sentences on what reproduces and what does not."""

from __future__ import annotations

from typing import Any, Dict, List, Optional

import polars as pl

from .. import paper
from ..config import SimConfig
from .tables import compared_ate, display_name


def _ratio(ours: Optional[float], theirs: Optional[float]) -> Optional[float]:
    if ours is None or theirs is None or theirs == 0:
        return None
    return ours / theirs


def summary_table(
    tables: Dict[str, pl.DataFrame], statistics: pl.DataFrame, config: SimConfig
) -> pl.DataFrame:
    """One row per algorithm, best first (lowest median final fitness over
    the seeds): that median; the average ITAE and compared ATE of its best
    run's gains beside Table 5's and their ratios; the same ratios for the
    paper's own gains run here; the worst RMS du of any axis on any contour
    and the largest saturated fraction (what the chatter test looks at);
    and whether the controller could go to a drive. Every number is read
    from ``tables`` (``table5_metrics``, ``published_gains``, ``effort``)
    and ``statistics``."""
    metric = compared_ate(config)
    t5 = tables["table5_metrics"].filter(pl.col("contour") == "average")
    per_contour = tables["effort"].filter(pl.col("contour") != "average")
    pub = tables["published_gains"].filter(pl.col("contour") == "average")
    rows = []
    for st in statistics.sort("median").iter_rows(named=True):
        name = display_name(st["algorithm"])
        ours = t5.filter(pl.col("algorithm") == name).row(0, named=True)
        published = paper.TABLE5["average"].get(name)
        p_itae, p_ate = (published[2], published[0]) if published else (None, None)
        mine = pub.filter(pl.col("algorithm") == name)
        here = mine.row(0, named=True) if mine.height else None
        eff = per_contour.filter(pl.col("algorithm") == name)
        worst = max(
            (float(v) for c in ("du_rms_x", "du_rms_ym", "du_rms_ys") for v in eff[c]),
            default=float("nan"),
        )
        rows.append(
            {
                "algorithm": name,
                "fitness_median": st["median"],
                "itae": ours["itae"],
                "paper_itae": p_itae,
                "itae_ratio": _ratio(ours["itae"], p_itae),
                "ate_compared": ours[metric],
                "paper_ate": p_ate,
                "ate_ratio": _ratio(ours[metric], p_ate),
                "published_itae_ratio": _ratio(here["itae"], p_itae) if here else None,
                "published_ate_ratio": _ratio(here[metric], p_ate) if here else None,
                "du_rms_worst": worst,
                "saturation_worst": float(eff["saturation_fraction"].max() or 0.0),
                "deployable": ours["deployable"],
            }
        )
    return pl.DataFrame(rows, schema_overrides={c: pl.Float64 for c in _FLOATS})


_FLOATS = (
    "fitness_median",
    "itae",
    "paper_itae",
    "itae_ratio",
    "ate_compared",
    "paper_ate",
    "ate_ratio",
    "published_itae_ratio",
    "published_ate_ratio",
    "du_rms_worst",
    "saturation_worst",
)


def _span(values: List[float], times: bool = True) -> str:
    lo, hi = min(values), max(values)
    x = " times" if times else ""
    return f"{lo:.2f}{x}" if f"{lo:.2f}" == f"{hi:.2f}" else f"{lo:.2f} to {hi:.2f}{x}"


def sentences(
    summary: pl.DataFrame,
    config: SimConfig,
    seeds: int,
    objective_text: str,
    evaluations: Optional[int] = None,
) -> List[str]:
    """The verdict in a few sentences, generated from ``summary``
    (:func:`summary_table`): the winner, the tuned results and the paper's
    own gains against Table 5, the ranking, and deployability."""
    from ..results import CHATTER_DU_RMS, CHATTER_SATURATION

    rows = list(summary.iter_rows(named=True))
    w = rows[0]
    metric = compared_ate(config)
    ate_what = "ATE" if metric == "ate" else "mean contour error"
    article = "an" if ate_what[0] in "AEIOU" else "a"
    unit = " µm·s²" if config.objective.kind == "itae" else ""
    others = ", ".join(f"{r['algorithm']} ({r['fitness_median']:.1f})" for r in rows[1:])
    if seeds == 1:
        what = (
            "the lowest average ITAE over the contours"
            if config.objective.kind == "itae" and not config.plant_set.is_on
            else "the lowest final fitness"
        )
        head = (
            f"{w['algorithm']} won: {what}, {w['fitness_median']:.1f}{unit} ({objective_text}; "
            "one seed, so no spread or significance)"
        )
        if config.objective.kind != "itae":
            head += f", with an average ITAE of {w['itae']:.1f} µm·s²"
        head += f", and {article} {ate_what} of {w['ate_compared']:.2f} µm"
    else:
        head = (
            f"{w['algorithm']} won: the lowest median final fitness over {seeds} seeds, "
            f"{w['fitness_median']:.1f}{unit} ({objective_text}; the rank-sum table says which "
            f"gaps are significant). Its best run's gains give an average ITAE of "
            f"{w['itae']:.1f} µm·s² and {article} {ate_what} of {w['ate_compared']:.2f} µm"
        )
    if metric != "ate":
        head += " (the metric these conventions read as the paper's ATE)"
    out = [head + (f"; then {others}." if others else ".")]
    paper_budget = 30 * (200 + 1)
    if evaluations is not None and evaluations != paper_budget:
        out.append(
            f"Each run had {evaluations} fitness evaluations against the paper's {paper_budget}: "
            + (
                "a reduced budget, so this is a quick check, not the paper's comparison."
                if evaluations < paper_budget
                else "a larger budget than the paper's."
            )
        )
    paired = [r for r in rows if r["itae_ratio"] is not None]
    unpaired = [r["algorithm"] for r in rows if r["itae_ratio"] is None]
    gains = "gains" if seeds == 1 else "best run's gains"
    whose = (
        "each algorithm's" if len(paired) > 1 else f"{paired[0]['algorithm']}'s" if paired else ""
    )
    if paired:
        out.append(
            f"Against the paper's Table 5 (average of the four contours), {whose} {gains} "
            f"reach {_span([r['itae_ratio'] for r in paired])} its ITAE and "
            f"{_span([r['ate_ratio'] for r in paired])} its ATE."
        )
        pub = [r for r in paired if r["published_itae_ratio"] is not None]
        if pub:
            ratios = [r["published_itae_ratio"] for r in pub] + [
                r["published_ate_ratio"] for r in pub
            ]
            worst = max(max(x, 1 / x) for x in ratios)
            fit = (
                "the conventions the paper leaves out are recovered to within a factor of "
                f"{worst:.1f}, a fit, not a reproduction (docs/reproduction.md)"
                if metric != "ate"
                else "the paper leaves out its normalisation, time law and fuzzy universes, "
                "which the specification's conventions do not recover (docs/reproduction.md)"
            )
            out.append(
                "The paper's own Table 4 gains run in this simulator give "
                f"{_span([r['published_itae_ratio'] for r in pub])} its ITAE and "
                f"{_span([r['published_ate_ratio'] for r in pub])} its ATE: {fit}."
            )
        if len(paired) >= 2:
            theirs = sorted(paired, key=lambda r: r["paper_ate"])
            ours = sorted(paired, key=lambda r: r["ate_compared"])
            same = [r["algorithm"] for r in theirs] == [r["algorithm"] for r in ours]
            out.append(
                "Ranked by ATE"
                + ("" if metric == "ate" else " (the mean contour error here)")
                + ", the paper's Table 5 gives "
                + " < ".join(r["algorithm"] for r in theirs)
                + " and the tuned gains here "
                + " < ".join(r["algorithm"] for r in ours)
                + (
                    ": the ranking reproduces."
                    if same
                    else ": the paper's ranking is not reproduced."
                )
            )
    if unpaired:
        names = " and ".join(
            [", ".join(unpaired[:-1]), unpaired[-1]] if len(unpaired) > 1 else unpaired
        )
        out.append(
            f"The paper ran PSO, IWO, GWO and BBO only: {names} "
            + ("have" if len(unpaired) > 1 else "has")
            + " no Table 5 values to compare with."
        )
    bad = [r for r in rows if r["deployable"] != "yes"]
    if not bad:
        out.append(
            "Every tuned controller could go to a drive: no chatter on the paper's contours "
            "(docs/objectives.md)."
        )
    else:
        head = (
            "None of the tuned controllers could"
            if len(bad) == len(rows)
            else f"{len(bad)} of the {len(rows)} tuned controllers ("
            + ", ".join(r["algorithm"] for r in bad)
            + ") could not"
        )
        du = [r["du_rms_worst"] for r in bad]
        sat = [r["saturation_worst"] for r in bad]
        why = (
            f"the worst axis's RMS du on some contour is {_span(du, times=False)} V/sample, "
            f"against a limit of {CHATTER_DU_RMS} V/sample"
        )
        if max(sat) > CHATTER_SATURATION:
            why += (
                f", and up to {100 * max(sat):.0f} % of the samples saturate (limit "
                f"{100 * CHATTER_SATURATION:.0f} %)"
            )
        o = config.objective
        advice = {
            "itae": "tune with --objective constrained for gains a drive can take (effort "
            "alone prices the chatter but can leave a contour above the limit)",
            "effort": f"the effort weight was too small: raise [objective].du_weight (now "
            f"{o.du_weight:g}) or use --objective constrained",
            "constrained": f"the penalty was too small: raise [objective].penalty (now "
            f"{o.penalty:g})",
        }[o.kind]
        out.append(f"{head} go to a drive as tuned: {why}; {advice} (docs/objectives.md).")
    return out


def verdict_data(summary: pl.DataFrame) -> Dict[str, Any]:
    """The summary's numbers by algorithm, as study.json carries them."""
    return {r["algorithm"]: r for r in summary.iter_rows(named=True)}
