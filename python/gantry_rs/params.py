"""Controller parameters: named per-axis gains and the flat 18-vector.

Vector order (paper section 4.1, step 2): per axis
``(Ke, Kde, alpha, beta, mu, lambda)``, axes X, YM, YS; an optional 19th entry
is the cross-coupling gain ``kc``. The paper's Table 4 uses another column
order (Ke, mu, Kde, lambda, beta, alpha), so its presets are entered by name
(in ``rust/src/presets.rs``, shared with the ``gantry-tune`` binary).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Dict, Iterator, Optional, Sequence, Tuple

import numpy as np

from . import _core
from ._core import AXIS_NAMES, GAIN_BOUNDS, GAIN_NAMES, ParamsError

__all__ = ["AxisGains", "LAW_GAINS", "Params", "PRESETS"]

BOUNDS: Tuple[float, float] = (GAIN_BOUNDS[0], GAIN_BOUNDS[1])
#: Every controller law's gains per axis, in vector order: ``{law: {gain:
#: (lower, upper)}}`` with the optimiser's box (the core's registry).
LAW_GAINS: Dict[str, Dict[str, Tuple[float, float]]] = {
    law: {name: (lo, hi) for name, lo, hi in gains} for law, gains in _core.LAW_GAINS
}
#: Gains per axis and entries of the vector without ``kc`` (the core's layout).
_PER_AXIS = len(GAIN_NAMES)
_DIM = len(AXIS_NAMES) * _PER_AXIS
#: Entries the tuned scales add after the gains (and kc): three per axis.
_SCALE_ENTRIES = len(AXIS_NAMES) * 3


@dataclass(frozen=True)
class AxisGains:
    """FOFPID gains of one axis (``lambda_`` because ``lambda`` is a keyword)."""

    ke: float
    kde: float
    alpha: float
    beta: float
    mu: float
    lambda_: float

    def values(self) -> Tuple[float, ...]:
        return tuple(getattr(self, f.name) for f in fields(self))


def _gain_attr(name: str) -> str:
    return "lambda_" if name == "lambda" else name


def _first_non_number(v: Any, field: str = "params") -> str:
    """The message for a vector (or a 2-D population, rows first) that numpy
    cannot read as floats: the first entry that is not a number, or is an
    integer too large for a float, by name (``x.ke``; ``params[3] x.ke`` in
    a population)."""
    try:
        items = list(v)
    except TypeError:
        return f"{field}: need a sequence of numbers, got {type(v).__name__}"
    names = Params.names(with_kc=True)

    def bad(x: Any) -> Optional[str]:
        if x is None or isinstance(x, (str, bytes)):
            shown = repr(x)
            return f"must be a number, got {shown[:60]}{'...' if len(shown) > 60 else ''}"
        try:
            float(x)
        except OverflowError:
            return f"too large for a float (an integer of {len(str(x))} digits)"
        except (TypeError, ValueError):
            shown = repr(x)
            return f"must be a number, got {shown[:60]}{'...' if len(shown) > 60 else ''}"
        return None

    def label(j: int) -> str:
        return names[j] if j < len(names) else f"{field}[{j}]"

    for i, x in enumerate(items):
        if isinstance(x, (list, tuple, np.ndarray)):
            for j, y in enumerate(x):
                why = bad(y)
                if why:
                    return f"{field}[{i}] {label(j)}: {why}"
            continue
        why = bad(x)
        if why:
            return f"{label(i)}: {why}"
    return f"{field}: need a flat vector of numbers, got {repr(v)[:80]}"


def float_array(v: Any, field: str = "params") -> np.ndarray:
    """``v`` as a float array, or a :class:`ParamsError` naming the first
    entry that is not a number (numpy's ``OverflowError`` and ``ValueError``
    name nothing)."""
    try:
        raw = np.asarray(v)
        if raw.dtype.kind in "USO":
            # Text ("1.0") and None are not numbers, however numpy reads them
            # (SimConfig refuses them too).
            items = raw.ravel().tolist()
            if any(x is None or isinstance(x, (str, bytes)) for x in items):
                raise TypeError
        return np.asarray(v, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ParamsError(_first_non_number(v, field)) from None


@dataclass(frozen=True)
class Params:
    """The tuned parameters: ``x``, ``ym``, ``ys`` gains and optional ``kc``.

    Construction checks that every value is finite and that the orders ``mu``
    and ``lambda`` lie in (-2, 2). With ``check_bounds=True`` (the default)
    every gain must also lie in the optimiser box [0.1, 1.9] of Table 3; pass
    ``check_bounds=False`` for a plant that needs gains outside it.
    """

    x: AxisGains
    ym: AxisGains
    ys: AxisGains
    kc: Optional[float] = None
    check_bounds: bool = True

    def __repr__(self) -> str:
        def axis(g: AxisGains) -> str:
            return " ".join(
                f"{n}={getattr(g, f):.4g}"
                for n, f in (
                    ("ke", "ke"),
                    ("kde", "kde"),
                    ("alpha", "alpha"),
                    ("beta", "beta"),
                    ("mu", "mu"),
                    ("lambda", "lambda_"),
                )
            )

        kc = "" if self.kc is None else f"; kc={self.kc:.4g}"
        return f"Params(x: {axis(self.x)}; ym: {axis(self.ym)}; ys: {axis(self.ys)}{kc})"

    def __post_init__(self) -> None:
        for axis in AXIS_NAMES:
            g = getattr(self, axis)
            if not isinstance(g, AxisGains):
                raise ParamsError(f"{axis}: expected AxisGains, got {type(g).__name__}")
            for name in GAIN_NAMES:
                v = getattr(g, _gain_attr(name))
                key = f"{axis}.{name}"
                if not isinstance(v, (int, float, np.floating, np.integer)) or isinstance(v, bool):
                    raise ParamsError(f"{key}: must be a number, got {v!r}")
                if not math.isfinite(v):
                    raise ParamsError(f"{key}: must be finite, got {v}")
                if name in ("mu", "lambda") and not -2.0 < v < 2.0:
                    raise ParamsError(f"{key}: fractional order must be inside (-2, 2), got {v}")
                if self.check_bounds and not BOUNDS[0] <= v <= BOUNDS[1]:
                    raise ParamsError(
                        f"{key}: {v} is outside the bounds [{BOUNDS[0]}, {BOUNDS[1]}] "
                        "(pass check_bounds=False to allow it)"
                    )
        if self.kc is not None and not math.isfinite(self.kc):
            raise ParamsError(f"kc: must be finite, got {self.kc}")

    @staticmethod
    def names(with_kc: bool = False) -> Tuple[str, ...]:
        """Vector entry names, e.g. ``('x.ke', 'x.kde', ..., 'ys.lambda')``."""
        n = tuple(f"{a}.{g}" for a in AXIS_NAMES for g in GAIN_NAMES)
        return n + ("kc",) if with_kc else n

    @classmethod
    def from_vector(cls, v: Sequence[float], check_bounds: bool = True) -> Params:
        """From the flat vector (18 values, or 19 with ``kc``)."""
        arr = float_array(v)
        if arr.ndim != 1 or arr.shape[0] not in (_DIM, _DIM + 1):
            raise ParamsError(
                f"params: need a vector of {_DIM} values ({_DIM + 1} with kc), "
                f"got shape {arr.shape}"
            )
        n = _PER_AXIS
        axes = [AxisGains(*map(float, arr[n * i : n * i + n])) for i in range(len(AXIS_NAMES))]
        kc = float(arr[_DIM]) if arr.shape[0] == _DIM + 1 else None
        return cls(*axes, kc=kc, check_bounds=check_bounds)

    @classmethod
    def from_dict(cls, d: Dict[str, float], check_bounds: bool = True) -> Params:
        """From ``{'x.ke': ..., ..., 'ys.lambda': ...[, 'kc': ...]}``."""
        missing = [n for n in cls.names() if n not in d]
        if missing:
            raise ParamsError(f"{missing[0]}: missing (need all of {', '.join(cls.names())})")
        extra = [k for k in d if k not in cls.names(True)]
        if extra:
            raise ParamsError(f"{extra[0]}: unknown parameter name")
        v = [d[n] for n in cls.names()] + ([d["kc"]] if "kc" in d else [])
        return cls.from_vector(v, check_bounds=check_bounds)

    def to_vector(self) -> np.ndarray:
        """The flat vector in specification §6 order (19 entries with ``kc``)."""
        v = [x for a in AXIS_NAMES for x in getattr(self, a).values()]
        if self.kc is not None:
            v.append(self.kc)
        return np.array(v, dtype=float)

    def to_dict(self) -> Dict[str, float]:
        return dict(zip(self.names(self.kc is not None), map(float, self.to_vector())))

    def __getitem__(self, key: str) -> float:
        """``params['ym.kde']`` or ``params['kc']``."""
        if key == "kc":
            if self.kc is None:
                raise KeyError("kc")
            return self.kc
        try:
            axis, gain = key.split(".")
            return float(getattr(getattr(self, axis), _gain_attr(gain)))
        except (ValueError, AttributeError):
            raise KeyError(key) from None

    def __iter__(self) -> Iterator[Tuple[str, float]]:
        return iter(self.to_dict().items())

    @classmethod
    def paper(cls, algorithm: str) -> Params:
        """The paper's tuned gains (Table 4) as printed: 'PSO', 'IWO', 'BBO'
        or 'GWO'. This is the reading of the specification's conventions
        (``SimConfig()``); under the paper's recovered conventions the report,
        ``paper_case`` and the command line's ``--preset`` exchange each
        axis's mu and lambda (``calibration.table4_reading``)."""
        key = str(algorithm).upper()
        if key.startswith("PAPER:"):
            key = key[6:]
        if key not in PRESETS:
            raise ParamsError(
                f"preset: unknown preset {algorithm!r}; valid: {', '.join(PRESETS)} "
                f"(or 'paper:PSO' etc.)"
            )
        return PRESETS[key]


#: Table 4 of the paper, from the Rust core (entered there by name, in the
#: table's own column order Ke, mu, Kde, lambda, beta, alpha).
PRESETS: Dict[str, Params] = {
    name: Params.from_dict(dict(_core.paper_preset(name))) for name in _core.PRESET_NAMES
}
