"""Closed-loop simulation and evaluation with Polars results."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, Iterator, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import polars as pl

from . import _core
from ._core import AXIS_NAMES, ContourError, ParamsError
from .config import SimConfig, check_threads, resolve_config
from .contours import CONTOUR_NAMES, Nurbs, contour
from .params import _SCALE_ENTRIES, LAW_GAINS, Params, float_array
from .plots import tracking_figure

__all__ = [
    "SimResult",
    "simulate",
    "evaluate",
    "fitness",
    "deployable",
    "METRIC_KEYS",
    "TRACE_COLUMNS",
    "CHATTER_DU_RMS",
    "CHATTER_SATURATION",
]

METRIC_KEYS = tuple(_core.METRIC_NAMES)
TRACE_COLUMNS = tuple(_core.TRACE_COLUMNS)
#: RMS du (V per sample) above which a run chatters, on any axis.
CHATTER_DU_RMS: float = _core.CHATTER_DU_RMS
#: Fraction of samples with some axis saturated above which a run chatters.
CHATTER_SATURATION: float = _core.CHATTER_SATURATION
_FLAGS = ("diverged", "chatter")

ParamsLike = Union[Params, Sequence[float], np.ndarray]
ContourLike = Union[str, Nurbs]


@dataclass(frozen=True)
class SimResult:
    """One closed-loop run, in the style of python-control's time responses:
    ``t, y = result`` unpacks the time and the outputs, ``result.inputs`` are
    the controls, ``result.to_polars()`` is the whole trace.

    Attributes
    ----------
    trace : polars.DataFrame
        Columns t, rx, ry, x, ym, ys, ex, eym, eys, esync (um), ux, uym, uys (V),
        one row per sample (fewer if the run diverged).
    metrics : dict
        itae (eq. 20, or the divergence penalty), itae_x, itae_ym, itae_ys,
        itae_sync, ate, tesd, max_sync, max_error, contour_error_mean,
        contour_error_max, contour_error_std (um; the contour error is the
        distance from the carriage to the curve), diverged (bool),
        diverged_at (s or None); objective (the contour's term of the
        fitness under ``config.objective``: ``itae`` under the paper's); the
        control effort (docs/objectives.md) per axis and overall:
        ``u_rms_<axis>``, ``u_rms`` (V), ``du_rms_<axis>``, ``du_rms`` (V per
        sample, ``du_k = u_k - u_{k-1}`` from rest), ``u_peak_<axis>``,
        ``u_peak`` (V), ``saturation_fraction_<axis>`` and
        ``saturation_fraction`` (of samples with some axis at ``u_max``),
        ``effort_share`` (the master's share of the Y effort, sum u_M^2 over
        sum u_M^2 + u_S^2) and ``chatter`` (bool: RMS du above
        :data:`CHATTER_DU_RMS` on some axis, or saturation above
        :data:`CHATTER_SATURATION` of the samples); see :func:`deployable`.
    contour : Nurbs
    config : SimConfig
    params : numpy.ndarray
    """

    trace: pl.DataFrame
    metrics: Dict[str, Any]
    contour: Nurbs
    config: SimConfig
    params: np.ndarray

    #: Rows of :attr:`outputs` and :attr:`inputs`.
    output_labels: Tuple[str, ...] = ("x", "ym", "ys")
    input_labels: Tuple[str, ...] = ("ux", "uym", "uys")

    @property
    def time(self) -> np.ndarray:
        """Sample times (s), shape (n,)."""
        return self.trace["t"].to_numpy()

    @property
    def outputs(self) -> np.ndarray:
        """Carriage positions x, y_M, y_S (um), shape (3, n)."""
        return self.trace.select(self.output_labels).to_numpy().T

    @property
    def inputs(self) -> np.ndarray:
        """Motor voltages u_X, u_M, u_S (V), shape (3, n)."""
        return self.trace.select(self.input_labels).to_numpy().T

    @property
    def references(self) -> np.ndarray:
        """The reference r_x, r_y (um), shape (2, n)."""
        return self.trace.select("rx", "ry").to_numpy().T

    def to_polars(self) -> pl.DataFrame:
        """The trace: one row per sample, columns as :data:`TRACE_COLUMNS`."""
        return self.trace

    def __iter__(self) -> Iterator[np.ndarray]:
        """``t, y = result``, as python-control's responses unpack."""
        return iter((self.time, self.outputs))

    def __repr__(self) -> str:
        m = self.metrics
        if m["diverged"]:
            return (
                f"SimResult({self.contour.name}, {self.trace.height} samples, diverged at "
                f"{m['diverged_at']} s)"
            )
        du = max(float(m[f"du_rms_{a}"]) for a in ("x", "ym", "ys"))
        return (
            f"SimResult({self.contour.name}, {self.trace.height} samples: ITAE {m['itae']:.4g} "
            f"µm·s², ATE {m['ate']:.4g} µm, max sync {m['max_sync']:.4g} µm, contour error "
            f"{m['contour_error_mean']:.4g} µm, worst axis RMS du {du:.3g} V/sample, "
            f"{verdict(m)})"
        )

    def plot(self, path: Any = None) -> Any:
        """The run as the paper's Figures 10-17 show one (X error, Y errors,
        synchronisation error, the XY path coloured by its contour error)
        plus the motor voltages over the whole run and over 60 ms: a
        pyplot figure with six axes (``plt.show()`` shows it; in a script
        that draws many, ``plt.close(fig)`` frees each), saved to ``path``
        when given. Needs matplotlib (``pip install 'gantry_rs[report]'``)."""
        return tracking_figure(self, verdict(self.metrics), path)


def _params_vector(params: ParamsLike, cfg: Optional[SimConfig] = None) -> np.ndarray:
    """The vector of ``params`` for ``cfg``'s controller law (FOFPID without
    a config): its gains [, kc], optionally followed by the nine log10
    scales (a tuned vector, which runs under its own scales)."""
    law = cfg.controller if cfg is not None else "fofpid"
    if isinstance(params, Params):
        if law != "fofpid":
            raise ParamsError(
                f"params: a Params holds FOFPID gains, and config.controller is {law!r}; "
                f"pass a vector of {', '.join(LAW_GAINS[law])} per axis"
            )
        return params.to_vector()
    if isinstance(params, Mapping) and law != "fofpid":
        # Gains by name (Params.from_dict is the FOFPID's).
        names = [f"{a}.{g}" for a in AXIS_NAMES for g in LAW_GAINS[law]]
        unknown = [k for k in params if k not in names and k != "kc"]
        if unknown:
            raise ParamsError(f"{unknown[0]}: no {law} parameter (need {', '.join(names)})")
        missing = [k for k in names if k not in params]
        if missing:
            raise ParamsError(f"{missing[0]}: missing (need all of {', '.join(names)})")
        params = [params[k] for k in names] + ([params["kc"]] if "kc" in params else [])
    arr = float_array(params)
    n = 3 * len(LAW_GAINS[law])
    dims = [n, n + 1, n + _SCALE_ENTRIES, n + _SCALE_ENTRIES + 1]
    if arr.ndim != 1 or arr.shape[0] not in dims:
        what = "Params or a vector" if law == "fofpid" else f"a {law} vector"
        raise ParamsError(
            f"params: need {what} of {n} values ({n + 1} with kc; {n + _SCALE_ENTRIES} or "
            f"{n + _SCALE_ENTRIES + 1} with the nine log10 scales), got shape {arr.shape}"
        )
    return np.ascontiguousarray(arr)


def _contour(c: ContourLike, cfg: SimConfig) -> Nurbs:
    if isinstance(c, Nurbs):
        return c
    if isinstance(c, str):
        return contour(c, cfg.contour_variant)
    raise ContourError(f"contour: expected a name ({', '.join(CONTOUR_NAMES)}) or Nurbs, got {c!r}")


def _contours(cs: Union[ContourLike, Sequence[ContourLike], None], cfg: SimConfig) -> List[Nurbs]:
    if cs is None:
        cs = list(CONTOUR_NAMES)  # the paper's four, as every default names them
    if isinstance(cs, (str, Nurbs)):
        cs = [cs]
    try:
        cs = list(cs)
    except TypeError:
        raise ContourError(
            f"contours: need a name, a Nurbs or a list of them, got {type(cs).__name__}"
        ) from None
    out = [_contour(c, cfg) for c in cs]
    if not out:
        raise ContourError("contours: need at least one contour")
    names = [c.name for c in out]
    for i, n in enumerate(names):
        if n in names[:i]:
            raise ContourError(f"contours: {n!r} is listed twice; each contour counts once")
    return out


def simulate(
    params: ParamsLike,
    contour: ContourLike,
    config: Union[SimConfig, Mapping[str, Any], None] = None,
) -> SimResult:
    """Simulate the FOFPID-controlled gantry tracking one contour.

    Parameters
    ----------
    params : Params or array of 18 (19 with kc) values in specification §6 order,
        or a tuned vector with the nine log10 scales last (``TuneResult.x``
        under ``tune_scales``), which runs under its own scales.
    contour : a paper contour name ('circle', 'heart', 'bow', 'star') or a Nurbs.
    config : SimConfig, a dict of fields, or None for the defaults.
    """
    cfg = resolve_config(config)
    v = _params_vector(params, cfg)
    curve = _contour(contour, cfg)
    cols, metrics = _core.simulate(v, curve._curve, cfg._sim)  # type: ignore[attr-defined]
    trace = pl.DataFrame({name: cols[name] for name in TRACE_COLUMNS})
    return SimResult(trace=trace, metrics=dict(metrics), contour=curve, config=cfg, params=v)


def evaluate(
    params: Union[ParamsLike, np.ndarray],
    contours: Union[ContourLike, Sequence[ContourLike]] = CONTOUR_NAMES,
    config: Union[SimConfig, Mapping[str, Any], None] = None,
    threads: Optional[int] = None,
) -> Union[pl.DataFrame, np.ndarray]:
    """Evaluate parameters on several contours.

    With one parameter set (Params or a 1-D vector) returns a DataFrame with
    one row per contour (column ``contour`` plus every metric) and a last row
    ``contour == "average"`` holding the mean over the contours (``diverged``
    and ``chatter``: whether any contour did); its ``objective`` is the
    fitness of eq. 29 under ``config.objective`` (the mean ``itae`` under
    the paper's).

    With a 2-D array (population, the config's vector length) returns the
    fitness of each row as a numpy array, computed in parallel with rayon
    (``threads`` sets the pool size; default: all cores). Results do not
    depend on the thread count. Under a plant set (``config.plant_set``)
    that fitness is the set's (each member's combined, docs/robustness.md);
    the metrics table stays on the config's own plant.
    """
    cfg = resolve_config(config)
    curves = _contours(contours, cfg)
    handles = [c._curve for c in curves]
    sim = cfg._sim  # type: ignore[attr-defined]
    if isinstance(params, np.ndarray) and params.ndim == 2:
        pop = np.ascontiguousarray(params, dtype=float)
        return _core.fitness_batch(pop, handles, sim, check_threads(threads))
    v = _params_vector(params, cfg)
    rows = _core.evaluate_contours(v, handles, sim, check_threads(threads))
    df = pl.DataFrame(
        [{"contour": c.name, **{k: r[k] for k in METRIC_KEYS}} for c, r in zip(curves, rows)],
        schema={"contour": pl.String, **{k: _dtype(k) for k in METRIC_KEYS}},
    )
    avg = {"contour": "average"}
    for k in METRIC_KEYS:
        if k in _FLAGS:
            avg[k] = bool(df[k].any())
        elif k == "diverged_at":
            avg[k] = df[k].min()
        else:
            avg[k] = df[k].mean()
    return pl.concat([df, pl.DataFrame([avg], schema=df.schema)])


def _dtype(k: str) -> Any:
    return pl.Boolean if k in _FLAGS else pl.Float64


def deployable(metrics: Mapping[str, Any]) -> Tuple[bool, str]:
    """Whether a run's controller could go to a drive, and why not: ``(True,
    "")``, or ``(False, reason)`` when the run diverged or chatters (RMS du
    above :data:`CHATTER_DU_RMS` V per sample on some axis, or some axis
    saturated at more than :data:`CHATTER_SATURATION` of the samples).

    ``metrics`` is :attr:`SimResult.metrics` or a row of :func:`evaluate`
    (a dict with the effort keys).
    """
    if not isinstance(metrics, Mapping):
        raise TypeError(
            f"metrics: expected a mapping (SimResult.metrics or "
            f"evaluate(...).row(i, named=True)), got {type(metrics).__name__}"
        )
    missing = [k for k in ("diverged", "du_rms_x", "saturation_fraction") if k not in metrics]
    if missing:
        raise TypeError(
            f"metrics: missing {missing[0]!r}; pass SimResult.metrics or a row of evaluate()"
        )
    if metrics["diverged"]:
        return False, "diverged"
    du = [float(metrics[f"du_rms_{a}"]) for a in ("x", "ym", "ys")]
    reason = _core.chatter_reason(du, float(metrics["saturation_fraction"]))
    if reason is None and metrics.get("chatter"):
        # An average row: its means can be below the thresholds while a
        # contour's are not.
        reason = "chatters on at least one contour (this row averages them)"
    return (reason is None, reason or "")


def verdict(metrics: Mapping[str, Any]) -> str:
    """:func:`deployable` in a few words, as titles and reprs give it:
    ``deployable``, ``NOT deployable: diverged``, or ``NOT deployable:``
    followed by ``chatters`` (RMS du above the limit on some axis) and/or
    ``saturates`` (more samples at u_max than the limit)."""
    ok, _ = deployable(metrics)
    if ok:
        return "deployable"
    if metrics["diverged"]:
        return "NOT deployable: diverged"
    du = max(float(metrics[f"du_rms_{a}"]) for a in ("x", "ym", "ys"))
    what = []
    if du > CHATTER_DU_RMS:
        what.append("chatters")
    if float(metrics["saturation_fraction"]) > CHATTER_SATURATION:
        what.append("saturates")
    return "NOT deployable: " + (" and ".join(what) or "chatters on some contour")


def fitness(
    params: ParamsLike,
    contours: Union[ContourLike, Sequence[ContourLike]] = CONTOUR_NAMES,
    config: Union[SimConfig, Mapping[str, Any], None] = None,
) -> float:
    """The fitness of eq. 29: the mean contour objective (``config.objective``;
    the contour ITAE under the paper's), no contour errors computed; under a
    plant set each member's combined (docs/robustness.md)."""
    cfg = resolve_config(config)
    v = _params_vector(params, cfg)
    return float(evaluate(v[None, :], contours, cfg)[0])
