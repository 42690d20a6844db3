"""Identify the gantry's transfer functions from measured input-output data
(the paper's section 2.2 does it with a MATLAB toolbox).

``identify(t, u, y)`` fits a continuous-time model of the paper's structure,
``K / (s (s^2 + a1 s + a0))``, or another order, by output error: each
candidate model is simulated exactly under zero-order hold (the core's
``open_loop``, the same discretisation the simulator uses) and the squared
difference from the measured output is minimised (Levenberg-Marquardt, from
scipy). The start comes from a discrete ARX least-squares fit and a grid of
pole sets, each with its best numerator by linear least squares. The result
gives the model, the fit (NRMSE, residual whiteness) and the parameters'
covariance from the Jacobian at the optimum (or a residual bootstrap).

``identify_gantry`` runs the paper's procedure: an X experiment and the two
coupled Y experiments (master excited with the slave free, then the other
way), each carriage measured, giving the five models as a :class:`Plant`,
and plants drawn from the fits' uncertainty for robust checks.
"""

from __future__ import annotations

import math
import os
import sys
import types
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from . import _core
from ._core import GantryError
from .config import Plant, TransferFunction, resolve_config
from .optim import tune
from .results import fitness

__all__ = [
    "IdentificationError",
    "Identification",
    "GantryIdentification",
    "identify",
    "identify_gantry",
    "demo",
    "demo_identifications",
    "fig_identification",
    "tune_identified",
    "frequency_response",
    "prbs",
    "STRUCTURES",
]


class IdentificationError(GantryError):
    """Data an identification cannot use (constant input, too short, not
    finite, unevenly sampled) or a structure it cannot fit; the message names
    the field."""


#: Named structures: (poles, zeros, integrator).
STRUCTURES: Dict[str, Tuple[int, int, bool]] = {
    "integrator+2": (3, 0, True),  # the paper's K / (s (s^2 + a1 s + a0))
    "integrator+1": (2, 0, True),
    "integrator+3": (4, 0, True),
}

#: Lags of the residual whiteness test (Ljung-Box).
WHITENESS_LAGS = 20


@dataclass(frozen=True)
class Identification:
    """An identified transfer function and how well it fits.

    Attributes
    ----------
    tf : TransferFunction
        The model, ``num / den`` with a monic denominator (``den[0] = 1``).
    names, values : the fitted parameters: numerator coefficients ``b<i>``
        (highest power first) then denominator coefficients ``a<i>`` (``a0``
        the constant term), without the integrator's fixed zero.
    std, covariance : their standard deviations and covariance, from the
        Jacobian at the optimum (``s^2 (J^T J)^-1``) or, with ``bootstrap``,
        from the bootstrap fits.
    nrmse : fit in percent, ``100 (1 - |y - y_fit| / |y - mean(y)|)`` (100 is
        exact).
    whiteness_p : p-value of the Ljung-Box test on the residuals' first
        ``WHITENESS_LAGS`` autocorrelations; small (below 0.01) means the
        residuals still hold structure the model missed.
    ts : sampling period (s). residuals, y_fit : per sample.
    offset, input_bias : the fitted output offset and input bias (0 when not
        fitted).
    """

    tf: TransferFunction
    names: Tuple[str, ...]
    values: np.ndarray
    std: np.ndarray
    covariance: np.ndarray
    nrmse: float
    whiteness_p: float
    ts: float
    residuals: np.ndarray
    y_fit: np.ndarray
    structure: Tuple[int, int, bool]
    offset: float = 0.0
    input_bias: float = 0.0
    method: str = "jacobian"

    @property
    def params(self) -> Dict[str, float]:
        """``{name: value}``."""
        return dict(zip(self.names, (float(v) for v in self.values)))

    @property
    def exact(self) -> bool:
        """The model reproduces the data to rounding (noise-free data): the
        residuals' RMS is below 1e-9 of the output's spread."""
        spread = float(np.std(self.y_fit + self.residuals))
        return float(np.sqrt(np.mean(self.residuals**2))) <= 1e-9 * max(spread, 1e-300)

    @property
    def white(self) -> bool:
        """The residuals pass the whiteness test at the 1 % level (or the
        fit is exact, where rounding is all that is left and the test does
        not apply)."""
        return self.exact or self.whiteness_p >= 0.01

    def poles(self) -> np.ndarray:
        """The model's poles (rad/s)."""
        return np.roots(self.tf.den)

    def summary(self) -> str:
        """A few lines: the model, each parameter with its standard deviation,
        and the fit, saying when the residuals are not white."""
        lines = [f"num = {list(self.tf.num)}", f"den = {list(self.tf.den)}"]
        for n, v, s in zip(self.names, self.values, self.std):
            lines.append(f"  {n} = {v:.6g} +- {s:.2g}")
        if self.exact:
            lines.append("fit exact to rounding (noise-free data): no whiteness test")
        else:
            lines.append(f"fit {self.nrmse:.3f} %, residual whiteness p = {self.whiteness_p:.3g}")
        if not self.white:
            lines.append(
                "the residuals are not white: the structure may be too simple "
                "(more poles or zeros) or the data disturbed"
            )
        return "\n".join(lines)

    def sample(self, n: int, seed: int = 0) -> List[TransferFunction]:
        """``n`` models drawn from the parameters' normal approximation
        (mean ``values``, covariance ``covariance``); draws with a pole in the
        right half-plane (other than the integrator) are redrawn."""
        rng = np.random.default_rng(seed)
        out: List[TransferFunction] = []
        tries = 0
        while len(out) < n:
            tries += 1
            if tries > 100 * max(n, 1):
                raise IdentificationError(
                    "sample: the uncertainty is too large to draw stable models"
                )
            th = rng.multivariate_normal(self.values, self.covariance, method="eigh")
            tf = _tf_of(th, self.structure)
            p = np.roots(tf.den)
            if self.structure[2]:
                p = p[np.argsort(np.abs(p))][1:]
            if np.all(p.real < 0):
                out.append(tf)
        return out


def _tf_of(theta: np.ndarray, structure: Tuple[int, int, bool]) -> TransferFunction:
    n_poles, n_zeros, integ = structure
    k = n_poles - (1 if integ else 0)
    b = theta[: n_zeros + 1]
    a = theta[n_zeros + 1 : n_zeros + 1 + k]
    den = np.concatenate([[1.0], a, [0.0] if integ else []])
    return TransferFunction(tuple(float(v) for v in b), tuple(float(v) for v in den))


def _names(structure: Tuple[int, int, bool]) -> Tuple[str, ...]:
    n_poles, n_zeros, integ = structure
    k = n_poles - (1 if integ else 0)
    return tuple(f"b{i}" for i in range(n_zeros, -1, -1)) + tuple(
        f"a{i}" for i in range(k - 1, -1, -1)
    )


def _structure(structure: str, n_poles: Optional[int], n_zeros: Optional[int], integrator: Any):
    if n_poles is None and n_zeros is None and integrator is None:
        if structure not in STRUCTURES:
            raise IdentificationError(
                f"structure: unknown {structure!r}; valid: {', '.join(STRUCTURES)}, "
                "or give n_poles (and n_zeros, integrator)"
            )
        return STRUCTURES[structure]
    base = STRUCTURES.get(structure, (3, 0, True))
    np_ = base[0] if n_poles is None else n_poles
    nz = 0 if n_zeros is None else n_zeros
    integ = base[2] if integrator is None else integrator
    for name, v in (("n_poles", np_), ("n_zeros", nz)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
            raise IdentificationError(f"{name}: must be an integer, got {v!r}")
    if not isinstance(integ, (bool, np.bool_)):
        raise IdentificationError(f"integrator: must be True or False, got {integ!r}")
    if not 1 <= np_ <= 6:
        raise IdentificationError(f"n_poles: must be in 1..6, got {np_}")
    if not 0 <= nz < np_:
        raise IdentificationError(
            f"n_zeros: must be in 0..n_poles-1 (a strictly proper model), got {nz}"
        )
    return (int(np_), int(nz), bool(integ))


def _read_csv(path: Path, file: str, field: str, names: Sequence[str], keys: Sequence[str]) -> Any:
    """The columns ``names`` of a CSV experiment as a Polars DataFrame,
    through the core's one CSV reader (the binary's: a regular file within
    the data cap, a byte-order mark dropped, every cell a number); a name
    starting with ``?`` may be absent. Every refusal is an
    :class:`IdentificationError` naming the file and, for a cell that is not
    a number, its line and column."""
    import polars as pl

    try:
        cols = _core.read_csv_columns(path, file, list(names), list(keys), field)
    except GantryError as e:
        raise IdentificationError(str(e)) from None
    return pl.DataFrame({n.lstrip("?"): c for n, c in zip(names, cols) if c is not None})


def _as_1d(v: Any, name: str) -> np.ndarray:
    try:
        a = np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        raise IdentificationError(f"{name}: must be a sequence of numbers") from None
    if a.ndim != 1:
        raise IdentificationError(f"{name}: must be one-dimensional, got shape {a.shape}")
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        raise IdentificationError(
            f"{name}: must be finite, got {a[bad[0]]} at sample {bad[0]} ({bad.size} such)"
        )
    # The core takes contiguous arrays only: a column of a 2-D array
    # (``d[:, 0]``) is a strided view.
    return np.ascontiguousarray(a)


def _check_output(y: np.ndarray, n: int, when: str) -> None:
    """The core's refusals of data no fit can use: more samples than the
    simulator's limit, an output that is not finite, does not vary, or spans
    more than a fit can square."""
    try:
        _core.identification_data_check(n, np.ascontiguousarray(y, dtype=np.float64), when)
    except GantryError as e:
        raise IdentificationError(str(e)) from None


def _sampling_period(t: np.ndarray) -> float:
    d = np.diff(t)
    ts = float(np.median(d))
    if not ts > 0:
        raise IdentificationError("t: must increase")
    worst = float(np.max(np.abs(d - ts)))
    if worst > 1e-3 * ts:
        raise IdentificationError(
            f"t: must be evenly sampled (ZOH data); the period is {ts:g} s but a step "
            f"differs from it by {worst:g} s"
        )
    return ts


def _simulate(tf: TransferFunction, ts: float, u: np.ndarray) -> np.ndarray:
    return _core.open_loop(list(tf.num), list(tf.den), ts, u)


def _numerator_ls(
    den: np.ndarray, n_zeros: int, ts: float, u: np.ndarray, y: np.ndarray
) -> Tuple[np.ndarray, float]:
    """Best numerator for a denominator by linear least squares (the output
    is linear in the numerator): coefficients and the residual sum of squares."""
    cols = []
    for j in range(n_zeros, -1, -1):
        num = [1.0] + [0.0] * j
        cols.append(_core.open_loop(num, list(den), ts, u))
    m = np.column_stack(cols)
    b, *_ = np.linalg.lstsq(m, y, rcond=None)
    r = y - m @ b
    return b, float(r @ r)


def _den_from_poles(poles: np.ndarray, integ: bool) -> Optional[np.ndarray]:
    den = np.real(np.poly(poles)) if len(poles) else np.array([1.0])
    if integ:
        den = np.concatenate([den, [0.0]])
    if not np.all(np.isfinite(den)):
        return None
    return den


def _arx_poles(u: np.ndarray, y: np.ndarray, n: int, ts: float) -> Optional[np.ndarray]:
    """Continuous poles from a discrete ARX(n, n) least-squares fit."""
    rows = len(y) - n
    if rows <= 2 * n:
        return None
    phi = np.column_stack(
        [-y[n - j : len(y) - j] for j in range(1, n + 1)]
        + [u[n - j : len(u) - j] for j in range(1, n + 1)]
    )
    theta, *_ = np.linalg.lstsq(phi, y[n:], rcond=None)
    z = np.roots(np.concatenate([[1.0], theta[:n]]))
    if np.any(np.abs(z) < 1e-12) or np.any((np.abs(z.imag) < 1e-12) & (z.real <= 0)):
        return None
    s = np.log(z.astype(complex)) / ts
    return s


def _starts(
    structure: Tuple[int, int, bool], ts: float, u: np.ndarray, y: np.ndarray
) -> List[np.ndarray]:
    """Candidate starting denominators: the ARX fit's poles and a grid of
    real pole sets spanning 1 rad/s to a third of the Nyquist frequency."""
    n_poles, _, integ = structure
    k = n_poles - (1 if integ else 0)
    out: List[np.ndarray] = []
    s = _arx_poles(u, y, n_poles, ts)
    if s is not None:
        if integ:
            s = s[np.argsort(np.abs(s))][1:]
        s = np.where(s.real >= 0, -np.abs(s.real) - 1.0 + 1j * s.imag, s)
        den = _den_from_poles(s, integ)
        if den is not None:
            out.append(den)
    if k == 0:
        out.append(_den_from_poles(np.array([]), integ))  # type: ignore[arg-type]
        return out
    grid = -np.logspace(0.0, math.log10(math.pi / ts / 3.0), 10)
    from itertools import combinations_with_replacement

    for combo in combinations_with_replacement(grid, k):
        den = _den_from_poles(np.array(combo), integ)
        if den is not None:
            out.append(den)
    return out


def _ljung_box_p(r: np.ndarray, lags: int) -> float:
    from scipy import stats  # type: ignore[import-untyped]

    r = r - r.mean()
    n = len(r)
    var = float(r @ r)
    if var == 0.0 or n <= lags + 1:
        return 1.0
    q = 0.0
    for k in range(1, lags + 1):
        rho = float(r[k:] @ r[:-k]) / var
        q += rho * rho / (n - k)
    q *= n * (n + 2)
    return float(stats.chi2.sf(q, lags))


def identify(
    t: Any,
    u: Any = None,
    y: Any = None,
    structure: str = "integrator+2",
    n_poles: Optional[int] = None,
    n_zeros: Optional[int] = None,
    integrator: Optional[bool] = None,
    offset: str = "fit",
    input_bias: bool = False,
    resolution: float = 1.0,
    columns: Optional[Mapping[str, str]] = None,
    bootstrap: int = 0,
    seed: int = 0,
) -> Identification:
    """Fit a continuous-time transfer function to sampled input-output data
    by output error under zero-order hold.

    Parameters
    ----------
    t, u, y : sample times (s, evenly spaced), input (V, held between
        samples) and measured output; numpy arrays or sequences. Or pass a
        Polars or pandas DataFrame, or a CSV path, as ``t`` with ``u`` and
        ``y`` left out: the columns are ``t``, ``u``, ``y`` unless
        ``columns`` maps those names to others.
    structure : ``"integrator+2"`` (the paper's ``K / (s (s^2 + a1 s +
        a0))``, the default), ``"integrator+1"``, ``"integrator+3"``; or give
        ``n_poles`` (total, the integrator included), ``n_zeros`` and
        ``integrator``.
    offset : ``"fit"`` (the default: a constant output offset, the position
        the record starts from, is fitted with the model), ``"initial"`` (the
        output is taken relative to its first sample: exact only for
        noise-free data, since that sample's noise shifts the whole record)
        or ``"none"`` (the record starts at 0).
    input_bias : fit a constant input bias (V) as well: the drift an
        integrating axis shows under a friction or amplifier offset.
    resolution : the output's unit in the model's units per count (for
        encoder counts: e.g. 1.0 um per count); ``y`` is multiplied by it.
    bootstrap : with ``B > 0``, the covariance comes from ``B`` refits on
        the fitted output plus resampled residuals (seeded by ``seed``)
        instead of the Jacobian.

    Returns an :class:`Identification`. Raises :class:`IdentificationError`
    (a ``ValueError``) for data it cannot use, naming the field.
    """
    try:
        from scipy.optimize import least_squares  # type: ignore[import-untyped]
    except ImportError:
        raise ImportError("identify: needs scipy; pip install 'gantry_rs[identify]'") from None

    t_, u_, y_ = _data(t, u, y, columns)
    if not (isinstance(resolution, (int, float)) and math.isfinite(resolution) and resolution > 0):
        raise IdentificationError(f"resolution: must be a positive number, got {resolution!r}")
    _check_output(y_, len(t_), "")
    with np.errstate(over="ignore", under="ignore"):
        y_ = y_ * float(resolution)
    _check_output(y_, len(t_), " after the resolution")
    st = _structure(structure, n_poles, n_zeros, integrator)
    if offset not in ("initial", "fit", "none"):
        raise IdentificationError(f"offset: must be 'initial', 'fit' or 'none', got {offset!r}")
    if not isinstance(input_bias, (bool, np.bool_)):
        raise IdentificationError(f"input_bias: must be True or False, got {input_bias!r}")
    if isinstance(bootstrap, bool) or not isinstance(bootstrap, (int, np.integer)) or bootstrap < 0:
        raise IdentificationError(f"bootstrap: must be an integer >= 0, got {bootstrap!r}")
    n_samples = len(t_)
    if len(u_) != n_samples or len(y_) != n_samples:
        raise IdentificationError(
            f"u, y: must have one value per sample of t ({n_samples}), got {len(u_)} and {len(y_)}"
        )
    n_par = st[0] + st[1] + (1 if offset == "fit" else 0) + (1 if input_bias else 0)
    if n_samples < max(50, 20 * n_par):
        raise IdentificationError(
            f"t: {n_samples} samples are too few to fit {n_par} parameters "
            f"(need at least {max(50, 20 * n_par)})"
        )
    ts = _sampling_period(t_)
    if np.ptp(u_) == 0.0:
        raise IdentificationError(
            "u: the input is constant, so it excites nothing; use a step from rest, a PRBS "
            "or any signal that varies"
        )
    if offset == "initial":
        y_ = y_ - y_[0]
    fit = _fit(st, ts, u_, y_, offset == "fit", bool(input_bias), least_squares)
    theta, off, bias, jac, resid = fit
    tf = _tf_of(theta, st)
    y_fit = y_ - resid
    ss = float(resid @ resid)
    denom = float(np.sum((y_ - y_.mean()) ** 2))
    nrmse = 100.0 * (1.0 - math.sqrt(ss / denom)) if denom > 0 else float("nan")
    # In the fit's scaled coordinates (every parameter near 1), where J^T J
    # is well conditioned, then back to the parameters' own units.
    jz, scale = jac
    p_all = jz.shape[1]
    s2 = ss / max(n_samples - p_all, 1)
    cov_z = s2 * np.linalg.pinv(jz.T @ jz)
    cov_all = cov_z * np.outer(scale, scale)
    npar = len(theta)
    cov = cov_all[:npar, :npar]
    method = "jacobian"
    if bootstrap > 0:
        rng = np.random.default_rng(seed)
        draws = []
        for _ in range(int(bootstrap)):
            yb = y_fit + rng.choice(resid, size=n_samples, replace=True)
            th_b = _fit(st, ts, u_, yb, offset == "fit", bool(input_bias), least_squares, theta)[0]
            draws.append(th_b)
        cov = np.cov(np.array(draws), rowvar=False).reshape(npar, npar)
        method = f"bootstrap ({bootstrap} refits)"
    return Identification(
        tf=tf,
        names=_names(st),
        values=theta,
        std=np.sqrt(np.maximum(np.diag(cov), 0.0)),
        covariance=cov,
        nrmse=nrmse,
        whiteness_p=_ljung_box_p(resid, WHITENESS_LAGS),
        ts=ts,
        residuals=resid,
        y_fit=y_fit,
        structure=st,
        offset=off,
        input_bias=bias,
        method=method,
    )


def _fit(
    st: Tuple[int, int, bool],
    ts: float,
    u: np.ndarray,
    y: np.ndarray,
    fit_offset: bool,
    fit_bias: bool,
    least_squares: Any,
    start: Optional[np.ndarray] = None,
) -> Tuple[np.ndarray, float, float, Tuple[np.ndarray, np.ndarray], np.ndarray]:
    """Output-error least squares; returns (theta, offset, bias, (the
    Jacobian over every fitted parameter in scaled coordinates, the
    scales), residuals)."""
    n_poles, n_zeros, integ = st
    k = n_poles - (1 if integ else 0)
    if start is None:
        best = None
        for den in _starts(st, ts, u, y):
            try:
                b, ss = _numerator_ls(den, n_zeros, ts, u, y)
            except GantryError:
                continue
            if math.isfinite(ss) and (best is None or ss < best[0]):
                best = (ss, np.concatenate([b, den[1 : 1 + k]]))
        if best is None:
            raise IdentificationError("y: no starting model could be simulated on this data")
        start = best[1]
    x0 = np.concatenate([start, [0.0] if fit_offset else [], [0.0] if fit_bias else []])
    scale = np.where(np.abs(x0) > 0, np.abs(x0), 1.0)
    if fit_offset:
        scale[len(start)] = max(float(np.std(y)), 1e-12)
    if fit_bias:
        scale[-1] = max(float(np.std(u)), 1e-12)
    npar = len(start)

    def split(z: np.ndarray) -> Tuple[np.ndarray, float, float]:
        x = z * scale
        th = x[:npar]
        off = float(x[npar]) if fit_offset else 0.0
        bias = float(x[-1]) if fit_bias else 0.0
        return th, off, bias

    def residual(z: np.ndarray) -> np.ndarray:
        th, off, bias = split(z)
        try:
            yh = _simulate(_tf_of(th, st), ts, u + bias)
        except GantryError:
            return np.full(len(y), 1e30)
        r = y - (yh + off)
        return np.where(np.isfinite(r), r, 1e30)

    res = least_squares(
        residual,
        x0 / scale,
        method="lm",
        x_scale=1.0,
        ftol=1e-15,
        xtol=1e-15,
        gtol=1e-15,
        max_nfev=200 * (len(x0) + 1),
    )
    th, off, bias = split(res.x)
    # The Jacobian in the scaled coordinates, and the scales back to units.
    return th, off, bias, (res.jac, scale), residual(res.x)


def _data(t: Any, u: Any, y: Any, columns: Optional[Mapping[str, str]]):
    if u is None and y is None:
        names = {"t": "t", "u": "u", "y": "y", **dict(columns or {})}
        frame = t
        if isinstance(frame, (str, os.PathLike)):
            keys = ("t", "u", "y")
            frame = _read_csv(Path(frame), "t", "columns", [names[k] for k in keys], keys)
        cols = getattr(frame, "columns", None)
        if cols is None:
            raise IdentificationError(
                "t: give t, u and y, or a DataFrame or CSV path with columns t, u, y"
            )
        out = []
        for key in ("t", "u", "y"):
            if names[key] not in list(cols):
                raise IdentificationError(
                    f"columns.{key}: no column {names[key]!r}; the data has {list(cols)}"
                )
            out.append(_as_1d(np.asarray(frame[names[key]]), names[key]))
        return tuple(out)
    if u is None or y is None:
        raise IdentificationError("u, y: give both (or a DataFrame as t)")
    return _as_1d(t, "t"), _as_1d(u, "u"), _as_1d(y, "y")


@dataclass(frozen=True)
class GantryIdentification:
    """The five models of the gantry identified from three experiments.

    ``fits`` maps ``x``, ``mm``, ``ms``, ``ss``, ``sm`` to their
    :class:`Identification`; ``plant`` is the :class:`Plant` of their
    models, ready for ``SimConfig(plant=...)``.
    """

    fits: Dict[str, Identification]
    plant: Plant = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "plant", Plant(**{k: f.tf for k, f in self.fits.items()}))

    def sample_plants(self, n: int, seed: int = 0) -> List[Plant]:
        """``n`` plants drawn from the fits' uncertainty (each model from its
        parameters' normal approximation, independently), for robust tuning
        and for checking a controller on plants it was not tuned on."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise IdentificationError(f"n: must be an integer >= 0, got {n!r}")
        draws = {k: f.sample(int(n), seed + i) for i, (k, f) in enumerate(self.fits.items())}
        return [Plant(**{k: d[j] for k, d in draws.items()}) for j in range(int(n))]

    def summary(self) -> str:
        """Each model's :meth:`Identification.summary` under its name, and
        the differential mode's velocity gain (negative: the paper's
        inverted mode)."""
        names = {
            "x": "T_X (X voltage to X position)",
            "mm": "T_MM (master voltage to master position)",
            "ms": "T_MS (master voltage to slave position)",
            "ss": "T_SS (slave voltage to slave position)",
            "sm": "T_SM (slave voltage to master position)",
        }
        parts = [
            f"{names[k]}:\n" + "\n".join("  " + line for line in f.summary().splitlines())
            for k, f in self.fits.items()
        ]
        try:
            parts.append(
                f"differential velocity gain {self.differential_velocity_gain():.6g} um/s/V"
            )
        except IdentificationError as e:
            parts.append(f"differential velocity gain: {e}")
        return "\n".join(parts)

    def __repr__(self) -> str:
        fit = ", ".join(f"{k} {f.nrmse:.2f} %" for k, f in self.fits.items())
        return f"GantryIdentification(five models; fit {fit}; summary() for the models)"

    def differential_velocity_gain(self) -> float:
        """Velocity of ``y_M - y_S`` per volt of differential input
        (``u_M = 1, u_S = -1``), um/s/V: the paper's inverted differential
        mode is negative."""
        v = {k: _core.velocity_gain(list(f.tf.num), list(f.tf.den)) for k, f in self.fits.items()}
        if any(v[k] is None for k in ("mm", "ms", "ss", "sm")):
            raise IdentificationError("the Y models need an integrator for a velocity gain")
        return (v["mm"] - v["sm"]) - (v["ms"] - v["ss"])  # type: ignore[operator]


def identify_gantry(
    x: Any,
    master: Any,
    slave: Any,
    progress: Optional[bool] = None,
    **options: Any,
) -> GantryIdentification:
    """The paper's procedure: ``x`` is the X experiment (``t``, ``u``, ``y``);
    ``master`` drives the master motor with the slave free (``t``, ``u``,
    ``y_m``, ``y_s``); ``slave`` drives the slave with the master free (the
    same keys). Each may be a dict of arrays, a DataFrame or the path of a
    CSV file with those columns (as ``identify --demo --save DIR`` writes
    them). ``options`` go to :func:`identify` for every model (structure,
    offset, resolution, ...). ``progress``: a line on stderr per model
    fitted (on a terminal by default).

    Fits T_X (u to x), T_MM and T_MS (master voltage to master and slave
    positions), T_SS and T_SM (slave voltage to slave and master positions).
    """
    from ._progress import enabled

    show = enabled(progress)

    def load(exp: Any, name: str) -> Any:
        if isinstance(exp, (str, os.PathLike)):
            cols = ("t", "u", "?y", "?y_m", "?y_s")
            return _read_csv(Path(exp), name, name, cols, [c.lstrip("?") for c in cols])
        return exp

    x, master, slave = load(x, "x"), load(master, "master"), load(slave, "slave")

    def fit(key: str, t: np.ndarray, u: np.ndarray, y: np.ndarray) -> Identification:
        if show:
            sys.stderr.write(f"\ridentify_gantry: fitting {key} ({list(_MODELS).index(key) + 1}/5)")
            sys.stderr.flush()
        return identify(t, u, y, **options)

    def col(exp: Any, key: str, name: str) -> np.ndarray:
        try:
            return np.asarray(exp[key], dtype=float)
        except (KeyError, TypeError, IndexError, ValueError):
            raise IdentificationError(f"{name}.{key}: missing from the experiment") from None

    try:
        fits = {"x": fit("x", col(x, "t", "x"), col(x, "u", "x"), col(x, "y", "x"))}
        for name, exp, own, other in (
            ("master", master, "mm", "ms"),
            ("slave", slave, "ss", "sm"),
        ):
            t, u = col(exp, "t", name), col(exp, "u", name)
            own_y = col(exp, "y_m" if name == "master" else "y_s", name)
            other_y = col(exp, "y_s" if name == "master" else "y_m", name)
            fits[own] = fit(own, t, u, own_y)
            fits[other] = fit(other, t, u, other_y)
    finally:
        if show:
            sys.stderr.write("\r" + " " * 40 + "\r")
            sys.stderr.flush()
    return GantryIdentification({k: fits[k] for k in _MODELS})


#: The five models, in the order identify_gantry fits them.
_MODELS = ("x", "mm", "ms", "ss", "sm")


def prbs(n: int, period: int = 20, amplitude: float = 1.0, seed: int = 0) -> np.ndarray:
    """A pseudo-random binary sequence of ``n`` samples switching at most
    every ``period`` samples between ``+amplitude`` and ``-amplitude``."""
    rng = np.random.default_rng(seed)
    levels = rng.choice([-1.0, 1.0], size=n // max(period, 1) + 1)
    return amplitude * np.repeat(levels, period)[:n]


def frequency_response(tf: TransferFunction, w: Any) -> np.ndarray:
    """The continuous model's frequency response ``H(j w)`` at ``w`` rad/s."""
    s = 1j * np.asarray(w, dtype=float)
    return np.polyval(tf.num, s) / np.polyval(tf.den, s)


MODEL_TITLES = {
    "x": "T_X: X voltage to X position",
    "mm": "T_MM: master voltage to master",
    "ms": "T_MS: master voltage to slave",
    "ss": "T_SS: slave voltage to slave",
    "sm": "T_SM: slave voltage to master",
}


def fig_identification(
    truth: Plant,
    identified: Plant,
    path: Any,
    samples: Sequence[Plant] = (),
    ts: float = 1e-3,
    t_end: float = 0.3,
    title: str = "",
) -> None:
    """Bode magnitude and phase, the 1 V step response and the relative
    error of the frequency response ``|H_identified - H_truth| / |H_truth|``
    of each of the five models: ``truth`` (solid) against ``identified``
    (dashed), with ``samples`` (plants drawn from the uncertainty, e.g.
    ``GantryIdentification.sample_plants``) as thin lines. At plotting scale
    the first three columns overlap wherever the fit is good; the fourth
    shows how good, and how far the uncertainty reaches. Writes a PNG to
    ``path``. Needs matplotlib (``pip install 'gantry_rs[report]'``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    w = np.logspace(-1, 4, 400)
    n = int(round(t_end / ts)) + 1
    t = np.arange(n) * ts
    keys = ("x", "mm", "ms", "ss", "sm")
    fig, axs = plt.subplots(len(keys), 4, figsize=(17, 2.4 * len(keys)), constrained_layout=True)
    for row, key in zip(axs, keys):
        curves = [(s, dict(color="tab:blue", lw=0.5, alpha=0.4)) for s in samples]
        curves += [
            (truth, dict(color="black", lw=1.6, label="paper (eq. 8-12)")),
            (identified, dict(color="tab:orange", lw=1.4, ls="--", label="identified")),
        ]
        for plant, style in curves:
            tf = getattr(plant, key)
            h = frequency_response(tf, w)
            row[0].semilogx(w, 20 * np.log10(np.abs(h)), **style)
            row[1].semilogx(w, np.degrees(np.unwrap(np.angle(h))), **style)
            y = _core.open_loop(list(tf.num), list(tf.den), ts, np.ones(n))
            row[2].plot(t, y, **style)
            if plant is not truth:
                h0 = frequency_response(getattr(truth, key), w)
                row[3].loglog(w, 100 * np.abs(h - h0) / np.abs(h0), **style)
        row[0].set_ylabel(f"{key}: |H| (dB, um/V)")
        row[1].set_ylabel("phase (deg)")
        row[2].set_ylabel("position (um)")
        row[3].set_ylabel("error of H (%)")
        row[0].set_title(MODEL_TITLES[key], fontsize=9, loc="left")
        for ax in row:
            ax.grid(True, alpha=0.3)
    axs[-1][0].set_xlabel("rad/s")
    axs[-1][1].set_xlabel("rad/s")
    axs[-1][2].set_xlabel("s after a 1 V step")
    axs[-1][3].set_xlabel("rad/s")
    axs[0][2].legend(fontsize=8, loc="upper left")
    axs[0][3].set_title("|H_identified - H_paper| / |H_paper|", fontsize=9, loc="left")
    if title:
        fig.suptitle(title)
    fig.savefig(path, dpi=80)
    plt.close(fig)


def demo_identifications(
    n: int = 4000, noise: float = 0.5, seed: int = 0
) -> Tuple[GantryIdentification, GantryIdentification, float]:
    """The worked example's two identifications of the paper's plant (eq.
    8-12) from simulated PRBS experiments (X; master excited, slave free;
    slave excited, master free): noise-free, and with ``noise`` um of
    Gaussian noise and 1 um quantisation; and the noisy one's wall time (s)."""
    import time

    clean_data = demo_experiments(n, noise, seed, noisy=False)
    noisy_data = demo_experiments(n, noise, seed)
    clean = identify_gantry(*clean_data, progress=False)
    t0 = time.perf_counter()
    noisy = identify_gantry(*noisy_data, progress=False)
    return clean, noisy, time.perf_counter() - t0


def demo_experiments(
    n: int = 4000, noise: float = 0.5, seed: int = 0, noisy: bool = True
) -> Tuple[Dict[str, np.ndarray], Dict[str, np.ndarray], Dict[str, np.ndarray]]:
    """The worked example's three experiments on the paper's plant, as
    :func:`identify_gantry` takes them: X (``t``, ``u``, ``y``), master
    excited with the slave free and slave excited with the master free
    (``t``, ``u``, ``y_m``, ``y_s``); PRBS inputs, simulated exactly and,
    with ``noisy``, measured with ``noise`` um of Gaussian noise and 1 um
    quantisation. ``identify --demo --save DIR`` writes them as CSV."""
    truth = Plant()
    t = np.arange(n) * 1e-3
    rng = np.random.default_rng(seed)
    ux, um, us = (prbs(n, 50, 1.0, seed=seed + i) for i in range(3))

    def response(key: str, u: np.ndarray) -> np.ndarray:
        y = _simulate(getattr(truth, key), 1e-3, u)
        return np.round(y + rng.normal(0.0, noise, len(y))) if noisy else y

    x = {"t": t, "u": ux, "y": response("x", ux)}
    master = {"t": t, "u": um, "y_m": response("mm", um), "y_s": response("ms", um)}
    slave = {"t": t, "u": us, "y_m": response("sm", us), "y_s": response("ss", us)}
    return x, master, slave


def save_experiments(experiments: Sequence[Mapping[str, np.ndarray]], directory: Any) -> List[Path]:
    """Write ``(x, master, slave)`` (:func:`demo_experiments`) as
    ``x.csv``, ``master.csv`` and ``slave.csv`` in ``directory`` (created
    if missing); returns the paths."""
    import polars as pl

    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, exp in zip(("x", "master", "slave"), experiments):
        path = d / f"{name}.csv"
        pl.DataFrame({k: np.asarray(v, dtype=float) for k, v in exp.items()}).write_csv(
            path, float_precision=None
        )
        paths.append(path)
    return paths


def sample_experiments() -> Tuple[Path, Path, Path]:
    """The paths of the sample data set shipped with the package: the
    worked example's noisy experiments (:func:`demo_experiments` with its
    defaults) as ``x.csv``, ``master.csv`` and ``slave.csv``, ready for
    ``identify_gantry(*sample_experiments())``, or for the command line
    ``gantry-rs identify x.csv`` (columns ``t,u,y``, the default) and
    ``gantry-rs identify master.csv --columns t,u,y_m --model mm`` (the
    slave's output is ``y_s``; ``--model ss``)."""
    d = Path(__file__).resolve().parent / "data"
    return d / "x.csv", d / "master.csv", d / "slave.csv"


def demo(
    n: int = 4000,
    noise: float = 0.5,
    seed: int = 0,
    figure: Any = None,
    fits: Optional[Tuple[GantryIdentification, GantryIdentification, float]] = None,
) -> Tuple[Any, float]:
    """The worked example: the paper's plant (eq. 8-12) driven by PRBS
    experiments (X; master excited, slave free; slave excited, master free),
    simulated exactly, measured noise-free and then with ``noise`` um of
    Gaussian noise and 1 um quantisation, identified by
    :func:`identify_gantry` (:func:`demo_identifications`).

    Returns a Polars table (model, parameter, paper's value, noise-free
    estimate, noisy estimate, its standard deviation, its error in standard
    deviations) and the wall time of the noisy identification (s). With
    ``figure`` (a path), also draws the noisy fit's Bode plots and step
    responses against the paper's models, with 20 plants drawn from its
    uncertainty (:func:`fig_identification`). ``fits``: the result of
    :func:`demo_identifications` with the same arguments, to reuse (the
    command line goes on to tune on the noisy one)."""
    import polars as pl

    truth = Plant()
    clean, noisy, wall = fits if fits is not None else demo_identifications(n, noise, seed)
    if figure is not None:
        fig_identification(
            truth,
            noisy.plant,
            figure,
            samples=noisy.sample_plants(20, seed),
            title=f"The paper's plant identified from PRBS data with {noise} um noise "
            "and 1 um quantisation (thin: 20 plants drawn from the fit's uncertainty)",
        )
    rows = []
    for key in ("x", "mm", "ms", "ss", "sm"):
        tf = getattr(truth, key)
        paper = [tf.num[-1], tf.den[1], tf.den[2]]
        f0, f1 = clean.fits[key], noisy.fits[key]
        for i, name in enumerate(f1.names):
            rows.append(
                {
                    "model": key,
                    "parameter": name,
                    "paper": paper[i],
                    "noise_free": float(f0.values[i]),
                    "noisy": float(f1.values[i]),
                    "noisy_std": float(f1.std[i]),
                    "error_in_std": float((f1.values[i] - paper[i]) / f1.std[i]),
                }
            )
    return pl.DataFrame(rows), wall


def tune_identified(
    ident: GantryIdentification,
    truth: Optional[Plant] = None,
    algorithm: str = "gwo",
    samples: int = 10,
    seed: int = 0,
    config: Any = None,
    **tune_args: Any,
) -> Tuple[Any, Any]:
    """Tune on the identified plant, then check the tuned controller where it
    will run: on ``truth`` (when known, as in the worked example) and on
    ``samples`` plants drawn from the identification's uncertainty.

    ``config`` (a :class:`SimConfig` or dict, the defaults if omitted) gives
    every setting but the plant; ``tune_args`` go to :func:`gantry_rs.tune`
    (``iterations``, ``population``, ...). Returns the :class:`TuneResult`
    and a Polars table, one row per plant (``identified``, ``truth``,
    ``sample 0`` ...): its fitness (the paper's ITAE objective over the four
    contours) and the ratio to the fitness on the identified plant."""
    import polars as pl

    base = resolve_config(config)
    cfg = base.replace(plant=ident.plant)
    result = tune(algorithm, config=cfg, seed=seed, **tune_args)
    plants: List[Tuple[str, Plant]] = [("identified", ident.plant)]
    if truth is not None:
        plants.append(("truth", truth))
    plants += [(f"sample {i}", p) for i, p in enumerate(ident.sample_plants(samples, seed))]
    rows = []
    for name, plant in plants:
        f = (
            result.fitness
            if name == "identified"
            else fitness(result.best, config=base.replace(plant=plant))
        )
        rows.append({"plant": name, "fitness": float(f), "ratio": float(f) / result.fitness})
    return result, pl.DataFrame(rows)


class _CallableModule(types.ModuleType):
    """This module, callable as the function it was named after: before the
    top level's names moved into submodules, ``gantry_rs.identify`` was the
    function :func:`identify` (and hid this module)."""

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        warnings.warn(
            "gantry_rs.identify(...) is now gantry_rs.identify.identify(...)",
            DeprecationWarning,
            stacklevel=2,
        )
        return identify(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
