"""Inverse calibration: recover a paper's unstated simulation conventions from
its published gain sets and the metrics they produced.

The paper gives four tuned gain sets (Table 4) and the 48 numbers they gave
on one simulator (Table 5: ATE, TESD and ITAE on four contours for four
algorithms). What it leaves out (the normalisation of each axis, how Table
4's columns are read, how the Y motors are wired, how eq. 20 combines the
four ITAE terms, and simulation settings such as the contour's duration) is
fitted here: for each *hypothesis* (one choice of every discrete
convention) the nine normalisation scales are searched in log space
so that the published gains, simulated, give the published numbers; the
hypotheses are then ranked by how well they fit, on training contours and on
held-out ones the fit never saw.

The scales enter the controller only as ``Ke / e_scale``, ``Kde / de_scale``
and ``u_scale * (alpha, beta)``, so a candidate's scales are applied to the
gains and every candidate runs on one simulator whose scales are 1 (equal to
running under the scales themselves up to rounding; tested).
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import sys
import time
from dataclasses import dataclass
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np
import polars as pl

from . import _core
from ._core import ConfigError
from .config import AxisScale, Plant, SimConfig, TransferFunction, resolve_config
from .contours import CONTOUR_NAMES
from .optim import optimize
from .params import Params
from .plots import fig_published, save_png
from .results import _contours, simulate

__all__ = [
    "READINGS",
    "COUPLINGS",
    "ITAE_MODES",
    "ATE_MODES",
    "SETTINGS",
    "Hypothesis",
    "Fit",
    "CalibrationResult",
    "read_table4",
    "coupled_plant",
    "hypotheses",
    "variations",
    "calibrate",
    "simulate_cells",
    "PAPER_HYPOTHESIS",
    "PAPER_SCALES_LOG10",
    "paper_case",
    "fig_ratios",
    "fig_tracking",
    "table4_reading",
]

#: How a published gain table's columns may be read: as labelled, with the
#: two fractional orders exchanged, with the two output gains exchanged, or
#: both.
READINGS: Tuple[str, ...] = ("literal", "mu-lambda", "alpha-beta", "both")
#: The Y wiring: the specification's superposition (y_M = T_MM u_M + T_SM u_S,
#: y_S = T_MS u_M + T_SS u_S), the two coupling models exchanged, or omitted.
COUPLINGS: Tuple[str, ...] = ("superposition", "exchanged", "omitted")
#: Eq. 20's combination of the four ITAE terms: their mean or their sum.
ITAE_MODES: Tuple[str, ...] = ("mean", "sum")
#: What a published ATE and TESD measure: the tracking error (the distance
#: from the carriage to its reference point, eq. 30-31 as this package reads
#: them) or the contour error (the distance to the curve, without the lag
#: along it; about 4 times the cost to simulate).
ATE_MODES: Tuple[str, ...] = ("tracking", "contour")
#: Simulation settings the paper does not state, each a hypothesis
#: dimension of its own: the alternatives to ``SimConfig()``'s choice that
#: :func:`variations` tries. ``duration`` is the time the contour takes and
#: the ITAE horizon (a longer one tracks more slowly and weighs the error by
#: a longer time); ``method`` the Oustaloup discretisation; ``fuzzy`` the
#: inference as ``"<t_norm>-<aggregation>"``.
SETTINGS: Dict[str, Tuple[Any, ...]] = {
    "duration": (15.0, 20.0, 30.0),
    "time_law": ("uniform-u", "constant-feed"),
    "integral_mode": ("exact-integrator",),
    "method": ("matched", "zoh"),
    "contour_variant": ("published",),
    "fuzzy": ("product-max", "min-sum", "product-sum"),
}
#: The three metrics of a published cell, in order.
CELL_METRICS: Tuple[str, ...] = ("ate", "tesd", "itae")

_AXES = ("x", "ym", "ys")
_NAMES = list(_core.METRIC_NAMES)
_IDX = {
    k: _NAMES.index(k)
    for k in ("itae", "ate", "tesd", "diverged", "contour_error_mean", "contour_error_std")
}
_ITAE_PARTS = [_NAMES.index(k) for k in ("itae_x", "itae_ym", "itae_ys", "itae_sync")]


def read_table4(params: Params, reading: str) -> Params:
    """``params`` with the entries a reading exchanges exchanged on every axis."""
    if reading not in READINGS:
        raise ConfigError(f"reading: unknown {reading!r}; valid: {', '.join(READINGS)}")
    swaps = {
        "literal": [],
        "mu-lambda": [("mu", "lambda_")],
        "alpha-beta": [("alpha", "beta")],
        "both": [("mu", "lambda_"), ("alpha", "beta")],
    }[reading]
    axes = {}
    for a in _AXES:
        g = getattr(params, a)
        changes = {}
        for p, q in swaps:
            changes[p], changes[q] = getattr(g, q), getattr(g, p)
        axes[a] = dataclasses.replace(g, **changes)
    return dataclasses.replace(params, **axes, check_bounds=False)


def coupled_plant(plant: Plant, coupling: str) -> Plant:
    """The plant under a Y wiring (``superposition`` returns it unchanged)."""
    if coupling not in COUPLINGS:
        raise ConfigError(f"coupling: unknown {coupling!r}; valid: {', '.join(COUPLINGS)}")
    if coupling == "superposition":
        return plant
    if coupling == "exchanged":
        return dataclasses.replace(plant, ms=plant.sm, sm=plant.ms)
    zero = {k: TransferFunction((0.0,), getattr(plant, k).den) for k in ("ms", "sm")}
    return dataclasses.replace(plant, **zero)


@dataclass(frozen=True)
class Hypothesis:
    """One choice of every discrete convention.

    ``shared_y``: the two Y axes share one normalisation (6 scales fitted)
    or have their own (9). ``ate``: what the published ATE and TESD measure
    (:data:`ATE_MODES`). ``time_law``, ``duration``, ``integral_mode``,
    ``method`` (the Oustaloup discretisation), ``contour_variant`` and
    ``fuzzy`` (``"<t_norm>-<aggregation>"``, e.g. ``"product-sum"``) set that
    simulation setting; ``None`` (the default) keeps the base config's.
    """

    reading: str = "literal"
    coupling: str = "superposition"
    itae: str = "mean"
    shared_y: bool = True
    ate: str = "tracking"
    time_law: Optional[str] = None
    duration: Optional[float] = None
    integral_mode: Optional[str] = None
    method: Optional[str] = None
    contour_variant: Optional[str] = None
    fuzzy: Optional[str] = None

    def __post_init__(self) -> None:
        for name, valid in (
            ("reading", READINGS),
            ("coupling", COUPLINGS),
            ("itae", ITAE_MODES),
            ("ate", ATE_MODES),
        ):
            if getattr(self, name) not in valid:
                raise ConfigError(
                    f"{name}: unknown {getattr(self, name)!r}; valid: {', '.join(valid)}"
                )
        if not isinstance(self.shared_y, bool):
            raise ConfigError(f"shared_y: expected True or False, got {self.shared_y!r}")
        if self.fuzzy is not None and (
            not isinstance(self.fuzzy, str) or len(self.fuzzy.split("-")) != 2
        ):
            raise ConfigError(
                f"fuzzy: expected '<t_norm>-<aggregation>' (e.g. 'product-sum'), got {self.fuzzy!r}"
            )
        if self.duration is not None:
            if isinstance(self.duration, bool) or not isinstance(self.duration, (int, float)):
                raise ConfigError(f"duration: expected a number of seconds, got {self.duration!r}")
            object.__setattr__(self, "duration", float(self.duration))
        # The config's own validation names any bad setting.
        if any(getattr(self, k) is not None for k in SETTINGS):
            self.settings(SimConfig())

    def settings(self, base: SimConfig) -> SimConfig:
        """``base`` with this hypothesis's simulation settings (not its
        scales or wiring)."""
        top = ("time_law", "duration", "integral_mode", "contour_variant")
        changes: Dict[str, Any] = {k: getattr(self, k) for k in top if getattr(self, k) is not None}
        if self.method is not None:
            changes["oustaloup"] = dataclasses.replace(base.oustaloup, method=self.method)
        if self.fuzzy is not None:
            t, a = self.fuzzy.split("-")
            changes["fuzzy"] = dataclasses.replace(base.fuzzy, t_norm=t, aggregation=a)
        return base.replace(**changes) if changes else base

    def setting_values(self, base: SimConfig) -> Dict[str, Any]:
        """Every :data:`SETTINGS` dimension's value under this hypothesis
        with ``base``'s where it keeps the base's."""
        c = self.settings(base)
        return {
            "time_law": c.time_law,
            "duration": c.duration,
            "integral_mode": c.integral_mode,
            "method": c.oustaloup.method,
            "contour_variant": c.contour_variant,
            "fuzzy": f"{c.fuzzy.t_norm}-{c.fuzzy.aggregation}",
        }

    @property
    def name(self) -> str:
        y = "y-shared" if self.shared_y else "y-separate"
        ate = "" if self.ate == "tracking" else f"/ate-{self.ate}"
        extra = ""
        for k in SETTINGS:
            v = getattr(self, k)
            if v is not None:
                shown = f"{v:g}" if k == "duration" else v
                extra += f"/{k.replace('_', '-')}-{shown}"
        return f"{self.reading}/{self.coupling}/itae-{self.itae}/{y}{ate}{extra}"

    @property
    def scale_names(self) -> Tuple[str, ...]:
        axes = ("x", "y") if self.shared_y else _AXES
        return tuple(f"{a}.{s}" for a in axes for s in ("e_scale", "de_scale", "u_scale"))

    def scales(self, z: np.ndarray) -> Dict[str, AxisScale]:
        """Per-axis scales from the log10 vector ``z`` (in ``scale_names`` order)."""
        # The core's conversion, as for tuned scales and the "paper" preset.
        s = _core.scales_from_log([float(v) for v in np.asarray(z, dtype=float).ravel()])
        if self.shared_y:
            x, y = AxisScale(*s[0:3]), AxisScale(*s[3:6])
            return {"x": x, "ym": y, "ys": y}
        return {a: AxisScale(*s[3 * i : 3 * i + 3]) for i, a in enumerate(_AXES)}

    def config(self, base: SimConfig, z: np.ndarray) -> SimConfig:
        """``base`` under this hypothesis with the scales of ``z``."""
        return self.settings(base).replace(
            axes=self.scales(z), plant=coupled_plant(base.plant, self.coupling)
        )


def hypotheses(
    readings: Sequence[str] = READINGS,
    couplings: Sequence[str] = COUPLINGS,
    itae: Sequence[str] = ITAE_MODES,
    shared_y: Sequence[bool] = (True, False),
    ate: Sequence[str] = ("tracking",),
    **settings: Sequence[Any],
) -> List[Hypothesis]:
    """Every combination of the given conventions; ``settings`` adds
    simulation settings as dimensions (e.g. ``duration=(10.0, 20.0)``, the
    names of :data:`SETTINGS`; ``None`` keeps the base config's)."""
    for k in settings:
        if k not in SETTINGS:
            raise ConfigError(f"settings: unknown {k!r}; valid: {', '.join(SETTINGS)}")
    keys = list(settings)
    combos = itertools.product(
        readings, couplings, itae, shared_y, ate, *(settings[k] for k in keys)
    )
    return [Hypothesis(*c[:5], **dict(zip(keys, c[5:]))) for c in combos]


def variations(
    h: Hypothesis, settings: Optional[Mapping[str, Sequence[Any]]] = None
) -> List[Hypothesis]:
    """``h`` and every hypothesis that differs from it in one simulation
    setting (default: the alternatives of :data:`SETTINGS`), one dimension at
    a time: the neighbourhood in which to test settings the paper does not
    state without fitting their whole product."""
    dims = SETTINGS if settings is None else settings
    out = [h]
    for k, values in dims.items():
        if k not in SETTINGS:
            raise ConfigError(f"settings: unknown {k!r}; valid: {', '.join(SETTINGS)}")
        for v in values:
            c = dataclasses.replace(h, **{k: v})
            if c not in out:
                out.append(c)
    return out


def _unit(base: SimConfig, h: Hypothesis) -> SimConfig:
    one = AxisScale(1.0, 1.0, 1.0)
    return h.settings(base).replace(
        axes={"x": one, "ym": one, "ys": one}, plant=coupled_plant(base.plant, h.coupling)
    )


def _scaled_rows(vectors: np.ndarray, h: Hypothesis, z: np.ndarray) -> np.ndarray:
    """Gain vectors (k, 18) with the scales of ``z`` folded in."""
    out = vectors.copy()
    sc = h.scales(z)
    for i, a in enumerate(_AXES):
        j = 6 * i
        out[:, j + 0] /= sc[a].e_scale
        out[:, j + 1] /= sc[a].de_scale
        out[:, j + 2] *= sc[a].u_scale
        out[:, j + 3] *= sc[a].u_scale
    return out


def _cells(m: np.ndarray, h: Hypothesis) -> np.ndarray:
    """(..., 3) ATE, TESD, ITAE under ``h`` from metric arrays (..., len(METRIC_NAMES))."""
    it = m[..., _IDX["itae"]]
    if h.itae == "sum":
        parts = m[..., _ITAE_PARTS].sum(axis=-1)
        it = np.where(m[..., _IDX["diverged"]] > 0, it, parts)
    a, s = ("ate", "tesd") if h.ate == "tracking" else ("contour_error_mean", "contour_error_std")
    return np.stack([m[..., _IDX[a]], m[..., _IDX[s]], it], axis=-1)


def _log_ratio(sim: np.ndarray, target: np.ndarray) -> np.ndarray:
    s = np.where(np.isfinite(sim) & (sim > 0), sim, 1e12)
    return np.log(np.maximum(s, 1e-12) / target)


def simulate_cells(
    gains: Mapping[str, Params],
    h: Hypothesis,
    z: np.ndarray,
    contours: Sequence[str],
    config: Optional[SimConfig] = None,
    folded: bool = False,
) -> np.ndarray:
    """ATE, TESD and ITAE of each gain set on each contour under ``h`` with
    the scales ``z`` (log10, ``h.scale_names`` order), simulated under those
    scales themselves: an array (algorithms, contours, 3).

    ``folded=True`` folds the scales into the gains instead and runs on one
    simulator whose scales are 1: what the fit evaluates. The same up to
    rounding, which a loop near chattering can amplify (to 2e-3 relative
    measured on a 2 s run), so reported cells are simulated unfolded."""
    z = np.asarray(z, dtype=float)
    rows = _read_all(gains, h)
    if folded:
        rows, cfg = _scaled_rows(rows, h, z), _unit(resolve_config(config), h)
    else:
        cfg = h.config(resolve_config(config), z)
    return _cells(_metrics(rows, cfg, _handles(contours, cfg), h), h)


def _read_all(gains: Mapping[str, Params], h: Hypothesis) -> np.ndarray:
    return np.stack([read_table4(p, h.reading).to_vector()[:18] for p in gains.values()])


def _handles(contours: Sequence[str], cfg: SimConfig) -> List[Any]:
    return [c._curve for c in _contours(list(contours), cfg)]


def _metrics(rows: np.ndarray, cfg: SimConfig, handles: List[Any], h: Hypothesis) -> np.ndarray:
    return _core.metrics_batch(  # type: ignore[no-any-return]
        np.ascontiguousarray(rows),
        handles,
        cfg._sim,  # type: ignore[attr-defined]
        contour=h.ate == "contour",
    )


@dataclass(frozen=True)
class Fit:
    """The best fit of one hypothesis.

    ``train_error`` and ``held_out_error`` are RMS log ratios (natural log)
    over the cells' three metrics; ``exp`` of one is the typical factor by
    which a simulated number misses the published one.
    """

    hypothesis: Hypothesis
    z: np.ndarray
    train_error: float
    held_out_error: float
    evaluations: int
    wall_time_s: float

    @property
    def scales(self) -> Dict[str, AxisScale]:
        return self.hypothesis.scales(self.z)


@dataclass(frozen=True)
class CalibrationResult:
    """Every hypothesis's fit, best first, and the cells of the best one."""

    fits: List[Fit]
    gains: Dict[str, Params]
    targets: Dict[str, Dict[str, Tuple[float, float, float]]]
    train: Tuple[str, ...]
    held_out: Tuple[str, ...]
    config: SimConfig

    @property
    def best(self) -> Fit:
        return self.fits[0]

    def ranking(self) -> pl.DataFrame:
        """One row per hypothesis, best first, with its fitted scales."""
        rows = []
        for f in self.fits:
            h = f.hypothesis
            row: Dict[str, Any] = {
                "hypothesis": h.name,
                "reading": h.reading,
                "coupling": h.coupling,
                "itae": h.itae,
                "shared_y": h.shared_y,
                "ate": h.ate,
                **h.setting_values(self.config),
                "train_error": f.train_error,
                "held_out_error": f.held_out_error,
                "train_factor": math.exp(f.train_error),
                "held_out_factor": math.exp(f.held_out_error),
            }
            for a, s in f.scales.items():
                row[f"{a}.e_scale"] = s.e_scale
                row[f"{a}.de_scale"] = s.de_scale
                row[f"{a}.u_scale"] = s.u_scale
            rows.append(row)
        return pl.DataFrame(rows)

    def cells(self, fit: Optional[Fit] = None) -> pl.DataFrame:
        """Published and recovered numbers side by side for every cell."""
        f = fit or self.best
        contours = self.train + self.held_out
        sim = simulate_cells(self.gains, f.hypothesis, f.z, contours, self.config)
        rows = []
        for i, alg in enumerate(self.gains):
            for j, c in enumerate(contours):
                for k, metric in enumerate(CELL_METRICS):
                    pub = self.targets[c][alg][k]
                    rows.append(
                        {
                            "algorithm": alg,
                            "contour": c,
                            "split": "train" if c in self.train else "held-out",
                            "metric": metric,
                            "published": pub,
                            "recovered": float(sim[i, j, k]),
                            "ratio": float(sim[i, j, k]) / pub,
                        }
                    )
        return pl.DataFrame(rows)


def fig_ratios(cells: pl.DataFrame, path: Any, title: str = "") -> None:
    """Heat map of log10(recovered / published) per cell: algorithms down,
    contours across, one panel per metric; white is a match, red too large,
    blue too small. Needs matplotlib (``pip install 'gantry_rs[report]'``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    algs = list(dict.fromkeys(cells["algorithm"].to_list()))
    contours = list(dict.fromkeys(cells["contour"].to_list()))
    split = dict(zip(cells["contour"].to_list(), cells["split"].to_list()))
    fig, axs = plt.subplots(1, 3, figsize=(13.5, 3.8), constrained_layout=True)
    im = None
    for ax, metric in zip(axs, CELL_METRICS):
        sub = cells.filter(pl.col("metric") == metric)
        r = np.full((len(algs), len(contours)), np.nan)
        for row in sub.iter_rows(named=True):
            r[algs.index(row["algorithm"]), contours.index(row["contour"])] = row["ratio"]
        lr = np.log10(r)
        im = ax.imshow(lr, cmap="RdBu_r", vmin=-1.5, vmax=1.5)
        for i in range(len(algs)):
            for j in range(len(contours)):
                ax.text(j, i, f"{r[i, j]:.2g}", ha="center", va="center", fontsize=8)
        ax.set_xticks(range(len(contours)), [f"{c}\n({split[c]})" for c in contours])
        ax.set_yticks(range(len(algs)), algs)
        ax.set_title(f"{metric.upper()}: recovered / published")
    fig.colorbar(im, ax=axs, shrink=0.8, label="log10 ratio")
    if title:
        fig.suptitle(title)
    save_png(fig, path, 90)
    plt.close(fig)


def fig_tracking(result: CalibrationResult, path: Any, fit: Optional[Fit] = None) -> None:
    """The published gains under a fit's conventions (default the best):
    for each gain set and contour, the tracking and contour errors over time,
    titled with their means beside the published ATE (dashed). Needs
    matplotlib (``pip install 'gantry_rs[report]'``)."""
    f = fit or result.best
    h = f.hypothesis
    runs = gain_runs(
        result.gains, h.reading, result.train + result.held_out, h.config(result.config, f.z)
    )
    fig_published(path, runs, result.targets, f"the conventions of {h.name}")


def gain_runs(
    gains: Mapping[str, Params], reading: str, contours: Sequence[str], config: SimConfig
) -> Dict[str, Dict[str, Any]]:
    """Each gain set, its table read as ``reading`` says, simulated on each
    contour under ``config``: algorithm -> contour -> :class:`SimResult`."""
    return {
        a: {c: simulate(read_table4(p, reading), c, config) for c in contours}
        for a, p in gains.items()
    }


def _targets_array(
    targets: Mapping[str, Mapping[str, Sequence[float]]],
    algs: Sequence[str],
    contours: Sequence[str],
) -> np.ndarray:
    out = np.empty((len(algs), len(contours), 3))
    for j, c in enumerate(contours):
        if c not in targets:
            raise ConfigError(f"targets: no published cells for contour {c!r}")
        for i, a in enumerate(algs):
            if a not in targets[c]:
                raise ConfigError(f"targets.{c}: no cell for algorithm {a!r}")
            v = np.asarray(targets[c][a], dtype=float)
            if v.shape != (3,) or not np.all(np.isfinite(v)) or np.any(v <= 0):
                raise ConfigError(
                    f"targets.{c}.{a}: need three positive numbers (ATE, TESD, ITAE), "
                    f"got {targets[c][a]!r}"
                )
            out[i, j] = v
    return out


class _Bar:
    """Progress on stderr: on a terminal one line redrawn per iteration of
    each search (the share of the whole calibration's evaluations done, the
    hypothesis, its best loss so far, the time left at the rate so far);
    otherwise, and at the end of each hypothesis, one line per hypothesis."""

    def __init__(self, n: int, per_fit: int, enabled: bool) -> None:
        self.n, self.per_fit, self.enabled = n, max(per_fit, 1), enabled
        self.tty = enabled and sys.stderr.isatty()
        self.t0 = time.perf_counter()
        self.done = 0  # evaluations of finished searches
        self.i = 0
        self.name = ""

    def start(self, i: int, name: str) -> None:
        self.i, self.name = i, name

    def update(self, evaluations: int, best: float) -> None:
        if not self.tty:
            return
        total = self.n * self.per_fit
        frac = min((self.done + evaluations) / total, 1.0)
        el = time.perf_counter() - self.t0
        left = el * (1 - frac) / frac if frac > 0 else math.nan
        eta = f"{left:.0f} s left" if left < 120 else f"{left / 60:.0f} min left"
        line = f"calibrate {100 * frac:5.1f}% [{self.i + 1}/{self.n}] {self.name}: "
        line += f"loss {best:.3g}, {eta}"
        sys.stderr.write("\r" + line[:160].ljust(160))
        sys.stderr.flush()

    def searched(self, evaluations: int) -> None:
        self.done += evaluations

    def finished(self, line: str) -> None:
        if self.enabled:
            sys.stderr.write(("\r" + " " * 160 + "\r" if self.tty else "") + line + "\n")
            sys.stderr.flush()


def calibrate(
    gains: Mapping[str, Params],
    targets: Mapping[str, Mapping[str, Sequence[float]]],
    candidates: Optional[Sequence[Hypothesis]] = None,
    train: Sequence[str] = ("circle", "star"),
    held_out: Sequence[str] = ("heart", "bow"),
    log10_bounds: Tuple[float, float] = (-1.0, 8.0),
    config: Optional[SimConfig] = None,
    algorithm: str = "bbo",
    iterations: int = 30,
    population: int = 20,
    restarts: int = 2,
    zoom: Sequence[float] = (0.5, 0.1),
    seed: int = 0,
    progress: bool = True,
) -> CalibrationResult:
    """Fit the normalisation scales under each hypothesis; rank the hypotheses.

    Parameters
    ----------
    gains : published gain sets by algorithm name (as the table prints them;
        each hypothesis's ``reading`` says how its columns are taken).
    targets : contour -> algorithm -> (ATE um, TESD um, ITAE), e.g.
        :data:`gantry_rs.paper.TABLE5`.
    candidates : the hypotheses to fit (default: every combination,
        :func:`hypotheses`).
    train, held_out : contours fitted, and contours only reported.
    log10_bounds : the search box of every scale, in decades.
    config : every other simulation setting (default ``SimConfig()``).
    algorithm, iterations, population, restarts, seed : the global search of
        each hypothesis (this package's optimisers); restart ``r`` uses seed
        ``seed + r`` and the best restart is kept. Deterministic for a seed.
    zoom : half-widths (decades) of the boxes searched after the restarts,
        each centred on the best point so far and started from it.

    The objective is the sum over training cells of squared log ratios
    (simulated / published) of ATE, TESD and ITAE.
    """
    if not gains:
        raise ConfigError("gains: need at least one gain set")
    train, held_out = tuple(train), tuple(held_out)
    for c in train + held_out:
        if c not in CONTOUR_NAMES:
            raise ConfigError(f"contours: {c!r} is not one of {', '.join(CONTOUR_NAMES)}")
    if not train:
        raise ConfigError("train: need at least one contour to fit")
    lo, hi = (float(b) for b in log10_bounds)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ConfigError(f"log10_bounds: need finite lower < upper, got {log10_bounds!r}")
    if isinstance(restarts, bool) or not isinstance(restarts, int) or restarts < 1:
        raise ConfigError(f"restarts: must be an integer >= 1, got {restarts!r}")
    try:
        zoom = tuple(float(w) for w in zoom)
    except (TypeError, ValueError):
        raise ConfigError(f"zoom: need half-widths in decades, got {zoom!r}") from None
    if not all(math.isfinite(w) and w > 0 for w in zoom):
        raise ConfigError(f"zoom: each half-width must be finite and > 0, got {zoom!r}")
    cfg = resolve_config(config)
    if not isinstance(gains, Mapping):
        raise ConfigError(f"gains: need a mapping of algorithm name to Params, got {gains!r:.80}")
    gains = dict(gains)
    for name, p in gains.items():
        if not isinstance(p, Params):
            raise ConfigError(f"gains[{name!r}]: need Params, got {type(p).__name__}")
    algs = list(gains)
    t_train = _targets_array(targets, algs, train)
    t_held = _targets_array(targets, algs, held_out) if held_out else None
    cands = list(candidates) if candidates is not None else hypotheses()
    if not cands:
        raise ConfigError("candidates: need at least one hypothesis")
    for i, h in enumerate(cands):
        if not isinstance(h, Hypothesis):
            raise ConfigError(f"candidates[{i}]: need a Hypothesis, got {type(h).__name__}")
    fits = []
    bar = _Bar(len(cands), (restarts + len(zoom)) * population * (iterations + 1), progress)
    for n, h in enumerate(cands):
        t0 = time.perf_counter()
        bar.start(n, h.name)

        def shown(p: Any, bar: _Bar = bar) -> None:
            bar.update(p.evaluations, p.best)

        base = _unit(cfg, h)
        vecs = _read_all(gains, h)
        handles = _handles(train, base)
        d = len(h.scale_names)

        def loss(zs: np.ndarray, h=h, base=base, vecs=vecs, handles=handles) -> np.ndarray:
            rows = np.concatenate([_scaled_rows(vecs, h, z) for z in zs])
            cells = _cells(_metrics(rows, base, handles, h), h).reshape(len(zs), *t_train.shape)
            return (_log_ratio(cells, t_train[None]) ** 2).sum(axis=(1, 2, 3))

        best = None
        evaluations = 0
        for r in range(restarts):
            res = optimize(
                loss,
                [(lo, hi)] * d,
                algorithm,
                iterations=iterations,
                population=population,
                seed=seed + r,
                callback=shown,
            )
            evaluations += res.evaluations
            bar.searched(res.evaluations)
            if best is None or res.fitness < best.fitness:
                best = res
        assert best is not None
        # Zoom: searches in shrinking boxes around the best point, each
        # started from it (the loss is rugged near a fit, where the loop is
        # close to chattering).
        rng = np.random.default_rng(seed)
        for w in zoom:
            box_lo = np.maximum(best.x - w, lo)
            box_hi = np.minimum(best.x + w, hi)
            init = rng.uniform(box_lo, box_hi, size=(population, d))
            init[0] = best.x
            res = optimize(
                loss,
                np.stack([box_lo, box_hi], axis=1),
                algorithm,
                iterations=iterations,
                population=population,
                seed=seed,
                initial=init,
                callback=shown,
            )
            evaluations += res.evaluations
            bar.searched(res.evaluations)
            if res.fitness <= best.fitness:
                best = res
        sim = simulate_cells(gains, h, best.x, train, cfg)
        train_err = float(np.sqrt(np.mean(_log_ratio(sim, t_train) ** 2)))
        if t_held is not None:
            sim = simulate_cells(gains, h, best.x, held_out, cfg)
            held_err = float(np.sqrt(np.mean(_log_ratio(sim, t_held) ** 2)))
        else:
            held_err = math.nan
        fit = Fit(h, np.asarray(best.x), train_err, held_err, evaluations, time.perf_counter() - t0)
        fits.append(fit)
        bar.finished(
            f"[{n + 1}/{len(cands)}] {h.name}: train x{math.exp(train_err):.3g}, "
            f"held-out x{math.exp(held_err):.3g} ({fit.wall_time_s:.1f} s)"
        )
    fits.sort(key=lambda f: (f.train_error, f.held_out_error))
    return CalibrationResult(
        fits, gains, {c: dict(v) for c, v in targets.items()}, train, held_out, cfg
    )


#: The best hypothesis for the paper's Table 5 found so far, and its scales
#: (log10, ``PAPER_HYPOTHESIS.scale_names`` order): Table 4's mu and lambda
#: exchanged, the Y coupling models omitted, ITAE the mean of its terms, one
#: normalisation for both Y axes, ATE and TESD measured on the contour
#: error. Fitted by ``calibrate(gains, TABLE5, [PAPER_HYPOTHESIS],
#: restarts=1)`` (seed 0, the default search, 175 s on two cores): the
#: published cells are missed by a typical factor of 2.45 on the circle and
#: star it was fitted on and 3.05 on the held-out heart and bow (3.06 when
#: recorded, before the modal plant realisation changed the rounding). Not a
#: reproduction; see docs/reproduction.md.
PAPER_HYPOTHESIS = Hypothesis("mu-lambda", "omitted", "mean", True, "contour")
PAPER_SCALES_LOG10: Tuple[float, ...] = tuple(_core.PAPER_SCALES_LOG10)


def paper_conventions(base: Optional[SimConfig] = None) -> SimConfig:
    """``base`` (default ``SimConfig()``) under :data:`PAPER_HYPOTHESIS`
    with :data:`PAPER_SCALES_LOG10`. With the default base this is the
    core's ``"paper"`` conventions, ``SimConfig.preset("paper")`` and
    ``preset = "paper"`` in a TOML file."""
    return PAPER_HYPOTHESIS.config(resolve_config(base), np.asarray(PAPER_SCALES_LOG10))


def paper_case(algorithm: str) -> Tuple[Params, SimConfig]:
    """The paper's gains for ``algorithm`` (Table 4, read as
    :data:`PAPER_HYPOTHESIS` reads them) and the config of the recovered
    conventions: ``p, c = paper_case("IWO"); simulate(p, "circle", c)``
    gives that algorithm's recovered circle cell (its ATE and TESD are the
    metrics ``contour_error_mean`` and ``contour_error_std``)."""
    return read_table4(Params.paper(algorithm), PAPER_HYPOTHESIS.reading), paper_conventions()


def table4_reading(config: SimConfig) -> str:
    """How the paper's Table 4 is read under ``config``: as
    :data:`PAPER_HYPOTHESIS` reads it under ``SimConfig.preset("paper")``
    (with or without ``tune_scales`` or ``tune_kc``, and whatever the
    objective, realism, anti-windup, controller law or plant set: they
    change what is tuned or simulated, not what the paper's gains mean),
    literally otherwise. The core decides (the command line's
    ``--preset`` reads Table 4 the same way)."""
    return _core.table4_reading(resolve_config(config).to_json())
