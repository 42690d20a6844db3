"""Simulation configuration: one schema shared with Rust and the TOML files.

Every field and default comes from the Rust core (``_core.default_config_json``),
so Python, the TOML files and the binary cannot drift apart. Instances are
frozen and validated on construction, where the Rust core also builds the
simulator (the discretised plant) that every run under the config uses; use
:meth:`SimConfig.replace` to change a field.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
from dataclasses import dataclass, field
from typing import Any, Dict, Mapping, Optional, Tuple, Union

import numpy as np

from . import _core
from ._core import ConfigError, PlantError

_DEFAULTS: Dict[str, Any] = json.loads(_core.default_config_json())

__all__ = [
    "SimConfig",
    "Oustaloup",
    "Fuzzy",
    "AxisScale",
    "Axes",
    "ScaleBounds",
    "Objective",
    "Realism",
    "AntiWindup",
    "Plant",
    "PlantSet",
    "TransferFunction",
    "fractional_form",
]


class _Named:
    """Refuses a keyword that is no field of the class by name, with the
    nearest field's spelling (a dataclass's own message does not suggest
    one): ``SimConfig(duraton=1)``."""

    def __new__(cls, *args: Any, **kwargs: Any) -> Any:
        if kwargs:
            names = [f.name for f in dataclasses.fields(cls)]  # type: ignore[arg-type]
            for k in kwargs:
                if k not in names:
                    import difflib

                    near = difflib.get_close_matches(k, names, n=1)
                    hint = f"; did you mean {near[0]!r}?" if near else ""
                    raise TypeError(
                        f"{cls.__name__}: no field {k!r}{hint} (fields: {', '.join(names)})"
                    )
        return super().__new__(cls)


@dataclass(frozen=True)
class TransferFunction(_Named):
    """A continuous SISO transfer function ``num(s) / den(s)``.

    Coefficients are in descending powers of ``s``; the model must be
    strictly proper. ``from_any`` also accepts ``(num, den)`` pairs and
    python-control ``TransferFunction`` objects (continuous, SISO).
    """

    num: Tuple[float, ...]
    den: Tuple[float, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "num", _coeffs(self.num, "num"))
        object.__setattr__(self, "den", _coeffs(self.den, "den"))

    @classmethod
    def from_any(cls, obj: Any, field_name: str = "tf") -> TransferFunction:
        if isinstance(obj, TransferFunction):
            return obj
        if isinstance(obj, Mapping):
            for key in obj:
                if key not in ("num", "den"):
                    raise PlantError(f"{field_name}.{key}: unknown field; valid: num, den")
            for key in ("num", "den"):
                if key not in obj:
                    raise PlantError(
                        f"{field_name}.{key}: missing (a transfer function needs num and den)"
                    )
            return cls._named(obj["num"], obj["den"], field_name)
        if hasattr(obj, "num") and hasattr(obj, "den") and hasattr(obj, "dt"):
            return _from_control(obj, field_name)
        try:
            num, den = obj
        except (TypeError, ValueError):
            raise PlantError(
                f"{field_name}: expected (num, den), a TransferFunction or a "
                f"python-control TransferFunction, got {obj!r}"
            ) from None
        return cls._named(num, den, field_name)

    @classmethod
    def _named(cls, num: Any, den: Any, field_name: str) -> TransferFunction:
        """``cls(num, den)`` with coefficient errors named under ``field_name``."""
        return cls(_coeffs(num, f"{field_name}.num"), _coeffs(den, f"{field_name}.den"))

    def to_dict(self) -> Dict[str, list]:
        return {"num": list(self.num), "den": list(self.den)}

    def to_control(self) -> Any:
        """This model as a python-control ``TransferFunction`` (needs the
        ``control`` package: ``pip install 'gantry_rs[control]'``)."""
        try:
            import control
        except ImportError:
            raise ImportError(
                "to_control: needs python-control; pip install 'gantry_rs[control]'"
            ) from None
        return control.tf(list(self.num), list(self.den))


def _coeffs(v: Any, name: str) -> Tuple[float, ...]:
    if isinstance(v, (str, bytes)):
        raise PlantError(f"{name}: coefficients must be a sequence of numbers, got {v!r}")
    try:
        out = tuple(float(x) for x in v)
    except (TypeError, ValueError):
        raise PlantError(f"{name}: coefficients must be a sequence of numbers, got {v!r}") from None
    bad = [x for x in out if not math.isfinite(x)]
    if bad:
        raise PlantError(f"{name}: coefficients must be finite, got {bad[0]}")
    return out


def _check_kinds(obj: Any, prefix: str = "") -> None:
    """Refuse a non-string for a named choice and a non-bool for a switch,
    naming the field (the core's parser would only say what it expected)."""
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if f.type == "str" and not isinstance(v, str):
            raise ConfigError(f"{prefix}{f.name}: expected a name (a string), got {v!r}")
        if f.type == "bool" and not isinstance(v, bool):
            raise ConfigError(f"{prefix}{f.name}: expected True or False, got {v!r}")


def _check_finite(d: Any, path: str = "") -> None:
    """Name the first non-finite number (JSON cannot carry NaN or inf)."""
    if isinstance(d, Mapping):
        for k, v in d.items():
            _check_finite(v, f"{path}.{k}" if path else str(k))
    elif isinstance(d, (list, tuple)):
        for i, v in enumerate(d):
            _check_finite(v, f"{path}[{i}]")
    elif isinstance(d, float) and not math.isfinite(d):
        raise ConfigError(f"{path}: must be finite, got {d}")


def _from_control(sys: Any, field_name: str) -> TransferFunction:
    dt = getattr(sys, "dt", 0)
    if dt not in (0, None):
        raise PlantError(f"{field_name}: need a continuous-time model (dt = 0), got dt = {dt}")
    num, den = sys.num, sys.den
    try:
        if len(num) != 1 or len(num[0]) != 1:
            raise PlantError(f"{field_name}: need a SISO model, got {len(num)} outputs")
        return TransferFunction._named(num[0][0], den[0][0], field_name)
    except TypeError:
        raise PlantError(f"{field_name}: cannot read coefficients of {sys!r}") from None


def _tf_default(key: str) -> TransferFunction:
    d = _DEFAULTS["plant"][key]
    return TransferFunction(tuple(d["num"]), tuple(d["den"]))


@dataclass(frozen=True)
class Plant(_Named):
    """The five transfer functions of the gantry (um per V), specification §2.

    ``x``: X voltage to X position; ``mm``: master to master; ``ms``: master
    voltage to slave position; ``ss``: slave to slave; ``sm``: slave voltage to
    master position. Y uses superposition: ``y_M = mm u_M + sm u_S``,
    ``y_S = ms u_M + ss u_S``. Each field takes a ``TransferFunction``, a
    ``(num, den)`` pair or a python-control ``TransferFunction``.
    """

    x: TransferFunction = field(default_factory=lambda: _tf_default("x"))
    mm: TransferFunction = field(default_factory=lambda: _tf_default("mm"))
    ms: TransferFunction = field(default_factory=lambda: _tf_default("ms"))
    ss: TransferFunction = field(default_factory=lambda: _tf_default("ss"))
    sm: TransferFunction = field(default_factory=lambda: _tf_default("sm"))

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            object.__setattr__(self, f.name, TransferFunction.from_any(v, f"plant.{f.name}"))

    def to_dict(self) -> Dict[str, Any]:
        return {f.name: getattr(self, f.name).to_dict() for f in dataclasses.fields(self)}


_O = _DEFAULTS["oustaloup"]


@dataclass(frozen=True)
class Oustaloup(_Named):
    """Oustaloup filter band (rad/s), order N (2N+1 pairs), discretisation
    ('tustin' | 'matched' | 'zoh') and how the sections run: ``realisation``
    'parallel' (partial fractions, one state per pole; an operator whose
    split is not well conditioned runs its cascade, see
    :func:`fractional_form`) or 'cascade'."""

    wb: float = _O["wb"]
    wh: float = _O["wh"]
    n: int = _O["n"]
    method: str = _O["method"]
    realisation: str = _O["realisation"]


_F = _DEFAULTS["fuzzy"]


@dataclass(frozen=True)
class Fuzzy(_Named):
    """Fuzzy inference: ``t_norm`` 'min' | 'product', ``aggregation`` 'max' | 'sum'."""

    t_norm: str = _F["t_norm"]
    aggregation: str = _F["aggregation"]


@dataclass(frozen=True)
class AxisScale(_Named):
    """Per-axis normalisation: ``E = sat(Ke e / e_scale)``,
    ``dE = sat(Kde D^mu e / de_scale)``, ``u = u_scale (alpha c + beta I c)``."""

    e_scale: float
    de_scale: float
    u_scale: float


def _axis_default(name: str) -> AxisScale:
    return AxisScale(**_DEFAULTS["axes"][name])


@dataclass(frozen=True)
class Axes(_Named):
    x: AxisScale = field(default_factory=lambda: _axis_default("x"))
    ym: AxisScale = field(default_factory=lambda: _axis_default("ym"))
    ys: AxisScale = field(default_factory=lambda: _axis_default("ys"))

    def __post_init__(self) -> None:
        for name in ("x", "ym", "ys"):
            v = getattr(self, name)
            if isinstance(v, Mapping):
                base = dataclasses.asdict(_axis_default(name))
                unknown = [k for k in v if k not in base]
                if unknown:
                    raise ConfigError(
                        f"axes.{name}.{unknown[0]}: unknown field; valid: {', '.join(base)}"
                    )
                base.update(v)
                object.__setattr__(self, name, AxisScale(**base))


_S = _DEFAULTS["scale_bounds"]


@dataclass(frozen=True)
class ScaleBounds(_Named):
    """The optimiser's box for the scales under ``tune_scales``, in decades:
    ``(lower, upper)`` of log10 of ``e_scale`` (um), ``de_scale`` (um/s^mu)
    and ``u_scale`` (V), the same for every axis."""

    e_scale: Tuple[float, float] = tuple(_S["e_scale"])  # type: ignore[assignment]
    de_scale: Tuple[float, float] = tuple(_S["de_scale"])  # type: ignore[assignment]
    u_scale: Tuple[float, float] = tuple(_S["u_scale"])  # type: ignore[assignment]

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, (str, bytes)) or not hasattr(v, "__len__") or len(v) != 2:
                raise ConfigError(
                    f"scale_bounds.{f.name}: expected (lower, upper) in decades, got {v!r}"
                )
            object.__setattr__(self, f.name, (v[0], v[1]))


_OBJ = _DEFAULTS["objective"]


@dataclass(frozen=True)
class Objective(_Named):
    """What the fitness minimises per contour; the fitness is its mean over
    the contours (eq. 29), see docs/objectives.md.

    ``kind``:

    - ``"itae"`` (default): the paper's contour ITAE (eq. 20), nothing else;
    - ``"effort"``: ITAE + ``du_weight`` x (sum over x, ym, ys of RMS du, V
      per sample) + ``u_weight`` x (sum of RMS u, V);
    - ``"constrained"``: ``"effort"`` + ``penalty`` x the summed relative
      violations ``max(0, g / g_max - 1)`` of ``max_du_rms`` (V per sample,
      each axis), ``max_saturation`` (fraction of samples, each axis) and
      ``max_sync`` (um); a limit of 0 is no limit.

    Every term only grows as a run goes on, so early abandoning stays exact
    under each kind.
    """

    kind: str = _OBJ["kind"]
    du_weight: float = _OBJ["du_weight"]
    u_weight: float = _OBJ["u_weight"]
    max_du_rms: float = _OBJ["max_du_rms"]
    max_saturation: float = _OBJ["max_saturation"]
    max_sync: float = _OBJ["max_sync"]
    penalty: float = _OBJ["penalty"]

    def __post_init__(self) -> None:
        # A kind in any case, as the command lines take it ("EFFORT").
        if isinstance(self.kind, str):
            object.__setattr__(self, "kind", self.kind.strip().lower())


_R = _DEFAULTS["realism"]


@dataclass(frozen=True)
class Realism(_Named):
    """What the ideal loop leaves out of a real machine, each off by default
    (with all off, results are unchanged bit for bit); docs/realism.md.

    The controllers see ``encoder_resolution * round((p + n) /
    encoder_resolution)`` for each true position ``p`` (um; 0: exact), with
    ``n`` Gaussian noise of ``noise_std`` um (seeded by ``noise_seed`` and
    the contour: the same for any thread count). The plant gets
    ``dac(u_{k - delay}) + d``: the command ``delay`` samples late (0 or 1),
    through a DAC of ``dac_bits`` bits over +-u_max (0: exact), plus the
    disturbance ``d`` in volts of equivalent command per motor (x, ym, ys):
    the step ``disturbance`` from ``disturbance_time`` (s) on and the
    cogging force ``cogging * sin(2 pi p / cogging_pitch)`` (pitch in um,
    the paper's motors' 15 mm by default), a Coulomb ``friction`` (V per
    motor) opposing the carriage's motion over the last sample, and a
    ``profile`` in time: points ``(t, x, ym, ys)`` (s, V) with increasing
    ``t``, linear between them, 0 before the first and the last values
    after it. Metrics and traces use the measured positions, as a machine's
    encoders give them.
    """

    encoder_resolution: float = _R["encoder_resolution"]
    noise_std: float = _R["noise_std"]
    noise_seed: int = _R["noise_seed"]
    delay: int = _R["delay"]
    dac_bits: int = _R["dac_bits"]
    disturbance: Tuple[float, float, float] = tuple(_R["disturbance"])  # type: ignore[assignment]
    disturbance_time: float = _R["disturbance_time"]
    cogging: Tuple[float, float, float] = tuple(_R["cogging"])  # type: ignore[assignment]
    cogging_pitch: float = _R["cogging_pitch"]
    friction: Tuple[float, float, float] = tuple(_R["friction"])  # type: ignore[assignment]
    profile: Tuple[Tuple[float, float, float, float], ...] = ()

    def __post_init__(self) -> None:
        pr = self.profile
        if isinstance(pr, (str, bytes)) or not hasattr(pr, "__iter__"):
            raise ConfigError(f"realism.profile: expected points (t, x, ym, ys), got {pr!r}")
        points = []
        for i, pt in enumerate(pr):
            if isinstance(pt, (str, bytes)) or not hasattr(pt, "__len__") or len(pt) != 4:
                raise ConfigError(
                    f"realism.profile[{i}]: expected a point (t, x, ym, ys), got {pt!r}"
                )
            points.append(tuple(pt))
        object.__setattr__(self, "profile", tuple(points))
        for name in ("disturbance", "cogging", "friction"):
            v = getattr(self, name)
            if isinstance(v, (str, bytes)) or not hasattr(v, "__len__") or len(v) != 3:
                raise ConfigError(f"realism.{name}: expected three voltages (x, ym, ys), got {v!r}")
            object.__setattr__(self, name, tuple(v))
        for name in ("noise_seed", "delay", "dac_bits"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int):
                raise ConfigError(f"realism.{name}: expected a whole number, got {v!r}")


_AW = _DEFAULTS["anti_windup"]


@dataclass(frozen=True)
class AntiWindup(_Named):
    """Anti-windup of each axis's integral path (docs/realism.md); off by
    default (the paper's law, the same bits).

    ``method``: ``"none"`` or ``"back-calculation"``: the integral's input
    becomes ``c + (u_{k-1} - v_{k-1}) / (tracking_time u_scale beta)``, the
    last sample's saturation excess (saturated ``u`` minus unsaturated
    ``v``) fed back, so the integral sheds about ``ts / tracking_time`` of
    it per sample (``tracking_time`` in s). The exported controller
    implements it too.
    """

    method: str = _AW["method"]
    tracking_time: float = _AW["tracking_time"]


_PS = _DEFAULTS["plant_set"]


@dataclass(frozen=True)
class PlantSet(_Named):
    """The plants a tuning must do well on (docs/robustness.md): off (the
    config's ``plant`` alone) unless it has members. Its members, in order:
    the config's ``plant`` when ``nominal``, the ``plants`` given (each a
    :class:`Plant` or its dict, e.g. ``GantryIdentification.sample_plants``'s
    draws), then ``perturbed`` seeded draws around the config's plant (each
    model's gain and poles scaled within ``gain_spread`` and
    ``pole_spread``, as :func:`gantry_rs.plants.perturbed_plants` draws them).

    The fitness is then each member's own fitness (eq. 29 on that plant)
    combined by ``aggregate``: ``"mean"``, ``"worst"``, or ``"cvar"`` (the
    mean of the ``K - floor(cvar_level K)`` largest of the ``K``: the mean
    at level 0, the worst once the level reaches ``1 - 1/K``). Traces and metrics stay on
    the config's ``plant``.
    """

    aggregate: str = _PS["aggregate"]
    cvar_level: float = _PS["cvar_level"]
    nominal: bool = _PS["nominal"]
    plants: Tuple[Plant, ...] = ()
    perturbed: int = _PS["perturbed"]
    gain_spread: float = _PS["gain_spread"]
    pole_spread: float = _PS["pole_spread"]
    seed: int = _PS["seed"]

    def __post_init__(self) -> None:
        ps = self.plants
        if isinstance(ps, (Plant, Mapping, str, bytes)) or not hasattr(ps, "__iter__"):
            raise PlantError(
                f"plant_set.plants: expected a list of Plant (or dicts), got {type(ps).__name__}"
            )
        out = []
        for i, p in enumerate(ps):
            if isinstance(p, Plant):
                out.append(p)
            elif isinstance(p, Mapping):
                valid = [f.name for f in dataclasses.fields(Plant)]
                unknown = [k for k in p if k not in valid]
                if unknown:
                    raise PlantError(
                        f"plant_set.plants[{i}].{unknown[0]}: unknown model; valid: "
                        f"{', '.join(valid)}"
                    )
                try:
                    out.append(Plant(**p))
                except PlantError as e:
                    msg = str(e)
                    msg = msg[len("plant.") :] if msg.startswith("plant.") else msg
                    raise PlantError(f"plant_set.plants[{i}].{msg}") from None
            elif isinstance(p, SimConfig):
                out.append(p.plant)
            else:
                raise PlantError(
                    f"plant_set.plants[{i}]: expected a Plant, a dict or a SimConfig, got "
                    f"{type(p).__name__}"
                )
        object.__setattr__(self, "plants", tuple(out))
        for name, most in (("perturbed", _core.MAX_PLANTS), ("seed", 2**64 - 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                raise ConfigError(f"plant_set.{name}: expected a whole number >= 0, got {v!r}")
            if v > most:
                shown = str(v) if v < 10**30 else f"an integer of {len(str(v))} digits"
                raise ConfigError(f"plant_set.{name}: at most {most}, got {shown}")
            object.__setattr__(self, name, int(v))
        # Anything but the defaults is checked now, by the core (a config
        # holding it), not first when it is used.
        if any(
            getattr(self, f.name) != (f.default if f.name != "plants" else ())
            for f in dataclasses.fields(self)
        ):
            SimConfig(plant_set=self)

    @property
    def is_on(self) -> bool:
        """Whether the set has members of its own (and so is used)."""
        return bool(self.plants) or self.perturbed > 0

    @property
    def size(self) -> int:
        """How many plants the fitness runs on (1 when the set is off)."""
        if not self.is_on:
            return 1
        return int(self.nominal) + len(self.plants) + self.perturbed

    def to_dict(self) -> Dict[str, Any]:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["plants"] = [p.to_dict() for p in self.plants]
        return d


_NESTED = {
    "oustaloup": Oustaloup,
    "fuzzy": Fuzzy,
    "axes": Axes,
    "scale_bounds": ScaleBounds,
    "plant": Plant,
    "objective": Objective,
    "realism": Realism,
    "anti_windup": AntiWindup,
    "plant_set": PlantSet,
}


def check_threads(threads: Any) -> Optional[int]:
    """``threads=`` of any call: None (all cores) or an integer from 1 to
    the core's cap (the binary's ``--threads`` cap), numpy integers included."""
    if threads is None:
        return None
    if isinstance(threads, (bool, np.bool_)) or not isinstance(threads, (int, np.integer)):
        raise ConfigError(f"threads: must be an integer or None, got {threads!r}")
    n = int(threads)
    if n < 1:
        raise ConfigError(f"threads: must be >= 1, got {n}")
    if n > _core.MAX_THREADS:
        shown = str(n) if n < 10**30 else f"an integer of {len(str(n))} digits"
        raise ConfigError(f"threads: at most {_core.MAX_THREADS}, got {shown}")
    return n


def _json_number(v: Any) -> Any:
    """json.dumps's fallback: numpy scalars and 0-d arrays as Python numbers."""
    if isinstance(v, np.generic) or (isinstance(v, np.ndarray) and v.ndim == 0):
        return v.item()
    if isinstance(v, np.ndarray) and v.ndim == 1:
        return v.tolist()
    raise TypeError(type(v).__name__)


def _unserialisable(d: Any, path: str = "") -> Tuple[str, Any]:
    """The first entry of ``d`` that JSON cannot hold, with its dotted path."""
    items = d.items() if isinstance(d, dict) else enumerate(d) if isinstance(d, list) else ()
    for k, v in items:
        p = f"{path}.{k}" if path and isinstance(k, str) else f"{path}[{k}]" if path else str(k)
        if isinstance(v, (dict, list)):
            found = _unserialisable(v, p)
            if found[0]:
                return found
            continue
        try:
            json.dumps(v, default=_json_number)
        except TypeError:
            return p, v
    return ("" if path else "config"), d


@dataclass(frozen=True)
class SimConfig(_Named):
    """Every simulation setting of the specification (docs/specification.md), with its default.

    Times in seconds, positions in um, control in V. Nested settings accept
    their dataclass or a (partial) dict, e.g.
    ``SimConfig(ts=5e-4, oustaloup={"n": 4}, axes={"x": {"e_scale": 150}})``.
    Construction validates every field and raises :class:`ConfigError` (or
    :class:`PlantError`) naming the field and the value.
    """

    ts: float = _DEFAULTS["ts"]
    duration: float = _DEFAULTS["duration"]
    time_law: str = _DEFAULTS["time_law"]
    feed: float = _DEFAULTS["feed"]
    ramp: float = _DEFAULTS["ramp"]
    u_max: float = _DEFAULTS["u_max"]
    abort_error: float = _DEFAULTS["abort_error"]
    sync: str = _DEFAULTS["sync"]
    controller: str = _DEFAULTS["controller"]
    kc: float = _DEFAULTS["kc"]
    tune_kc: bool = _DEFAULTS["tune_kc"]
    kc_bounds: Tuple[float, float] = tuple(_DEFAULTS["kc_bounds"])  # type: ignore[assignment]
    tune_scales: bool = _DEFAULTS["tune_scales"]
    scale_bounds: ScaleBounds = field(default_factory=ScaleBounds)
    integral_mode: str = _DEFAULTS["integral_mode"]
    contour_variant: str = _DEFAULTS["contour_variant"]
    plant_realisation: str = _DEFAULTS["plant_realisation"]
    oustaloup: Oustaloup = field(default_factory=Oustaloup)
    fuzzy: Fuzzy = field(default_factory=Fuzzy)
    axes: Axes = field(default_factory=Axes)
    plant: Plant = field(default_factory=Plant)
    objective: Objective = field(default_factory=Objective)
    realism: Realism = field(default_factory=Realism)
    anti_windup: AntiWindup = field(default_factory=AntiWindup)
    plant_set: PlantSet = field(default_factory=PlantSet)

    def __post_init__(self) -> None:
        for name, cls in _NESTED.items():
            v = getattr(self, name)
            if isinstance(v, Mapping):
                if cls is Axes:
                    unknown = [k for k in v if k not in ("x", "ym", "ys")]
                    if unknown:
                        raise ConfigError(f"axes.{unknown[0]}: unknown axis; valid: x, ym, ys")
                    v = Axes(**{k: v[k] for k in v})
                else:
                    valid = [f.name for f in dataclasses.fields(cls)]
                    unknown = [k for k in v if k not in valid]
                    if unknown:
                        raise ConfigError(
                            f"{name}.{unknown[0]}: unknown field; valid: {', '.join(valid)}"
                        )
                    try:
                        v = cls(**v)
                    except TypeError as e:
                        raise ConfigError(f"{name}: {e}") from None
                object.__setattr__(self, name, v)
            elif not isinstance(v, cls):
                shown = repr(v)
                shown = shown if len(shown) <= 80 else shown[:77] + "..."
                raise ConfigError(f"{name}: expected {cls.__name__} or dict, got {shown}")
        _check_kinds(self)
        for name in ("oustaloup", "fuzzy", "objective", "anti_windup", "plant_set"):
            _check_kinds(getattr(self, name), f"{name}.")
        kb = self.kc_bounds
        if not isinstance(kb, (tuple, list)) or len(kb) != 2:
            raise ConfigError(f"kc_bounds: expected (lower, upper), got {kb!r}")
        object.__setattr__(self, "kc_bounds", (kb[0], kb[1]))
        # numpy scalars (np.float32(1e-3), np.int64(4)) are numbers here.
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, np.generic) or (isinstance(v, np.ndarray) and v.ndim == 0):
                object.__setattr__(self, f.name, v.item())
        # The Rust core is the validator: types, ranges, Nyquist, plant.
        d = self.to_dict()
        _check_finite(d)
        try:
            text = json.dumps(d, default=_json_number)
        except TypeError:
            field, v = _unserialisable(d)
            raise ConfigError(
                f"{field}: expected a number, string, list or table, got {type(v).__name__} {v!r}"
            ) from None
        object.__setattr__(self, "_sim", _simulator(text))

    def to_dict(self) -> Dict[str, Any]:
        """Plain nested dict in the TOML schema."""
        d: Dict[str, Any] = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            if isinstance(v, (Plant, PlantSet)):
                d[f.name] = v.to_dict()
            elif dataclasses.is_dataclass(v):
                d[f.name] = dataclasses.asdict(v)
            elif isinstance(v, tuple):
                d[f.name] = list(v)
            else:
                d[f.name] = v
        return d

    def to_json(self) -> str:
        """The validated config as JSON, every field resolved."""
        return self._sim.config_json()  # type: ignore[attr-defined,no-any-return]

    @property
    def plant_realisations(self) -> Dict[str, str]:
        """The realisation each plant model got, by name (``x``, ``mm``,
        ``ms``, ``ss``, ``sm``): ``"modal"`` (every pole its own state, a
        diagonal update), ``"modal-block"`` (the integrator and distinct real
        poles their own states, the rest, such as a complex pair or nearly
        repeated poles, one block in companion form) or ``"companion"`` (the
        whole model in companion form: two poles at the origin, a split that
        would amplify rounding more than 1e3 times, or
        ``plant_realisation="companion"``) or ``"zero"`` (a zero numerator,
        such as the Y coupling the paper conventions leave out: no states,
        the output 0, under either choice). Every form is the same exact
        zero-order-hold discretisation; only rounding differs."""
        return dict(self._sim.plant_realisations())  # type: ignore[attr-defined]

    @property
    def parameter_names(self) -> Tuple[str, ...]:
        """Names of the tuned vector's entries: 18 gains, then ``kc`` with
        ``tune_kc``, then the nine log10 scales (``x.log10_e_scale``, ...,
        ``ys.log10_u_scale``) with ``tune_scales``."""
        return tuple(self._sim.parameter_names())  # type: ignore[attr-defined]

    @property
    def dim(self) -> int:
        """Length of the tuned vector under this config."""
        return len(self.parameter_names)

    def to_toml(self) -> str:
        """TOML text in the specification §12 schema (round-trips via from_toml)."""
        return _core.config_to_toml(self.to_json())

    @classmethod
    def from_toml(cls, text: str) -> SimConfig:
        """Parse TOML; missing fields take defaults, unknown keys raise ConfigError."""
        return cls.from_dict(json.loads(_core.config_from_toml(text)))

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> SimConfig:
        if not isinstance(d, Mapping):
            raise ConfigError(f"config: expected a mapping of fields, got {type(d).__name__}")
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = [k for k in d if k not in known]
        if unknown:
            raise ConfigError(f"{unknown[0]}: unknown field; valid fields are {sorted(known)}")
        return cls(**dict(d))

    def replace(self, **changes: Any) -> SimConfig:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def __repr__(self) -> str:
        base, name = _nearest_preset(self)
        changed = [
            f.name
            for f in dataclasses.fields(self)
            if getattr(self, f.name) != getattr(base, f.name)
        ]
        head = "SimConfig()" if name == "spec" else f'SimConfig.preset("{name}")'
        if not changed:
            return head

        def item(name: str) -> str:
            v = getattr(self, name)
            return f"{name}={v!r}" if isinstance(v, (int, float, str, bool)) else name

        shown = ", ".join(item(n) for n in changed[:5])
        more = f" and {len(changed) - 5} more" if len(changed) > 5 else ""
        return f"{head} with {shown}{more} changed (to_toml() shows all)"

    @classmethod
    def preset(cls, name: str) -> SimConfig:
        """Named conventions.

        ``"spec"``: the specification's defaults, ``SimConfig()``.

        ``"paper"``: the conventions recovered so far from the paper's Tables
        4 and 5 by inverse calibration (``python -m gantry_rs
        calibrate-paper``): the normalisation scales fitted under the best
        hypothesis (``gantry_rs.calibration.PAPER_HYPOTHESIS``) and the Y
        coupling models omitted. The fit misses the published cells by a
        typical factor of 2.45 on its training contours and 3.05 on the
        held-out ones, so it is not a reproduction; see docs/reproduction.md.
        Use it with the gains read the same way: ``gantry_rs.calibration.paper_case``.
        The study (``python -m gantry_rs reproduce``) and ``presets`` run
        under it by default; ``SimConfig()`` stays the specification's.

        Both are defined in the Rust core, so a TOML file (or a run file for
        the binary) can start from one: ``preset = "paper"``, its other keys
        overriding the preset's.
        """
        if not isinstance(name, str):
            raise ConfigError(f"preset: expected a name (a string), got {name!r}")
        return cls.from_dict(json.loads(_core.conventions_json(name)))


def _nearest_preset(cfg: SimConfig) -> Tuple[SimConfig, str]:
    """The named conventions ``cfg`` differs least from, with the name."""
    best: Optional[Tuple[int, SimConfig, str]] = None
    for name in ("spec", "paper"):
        base = _preset_cached(name)
        n = sum(getattr(cfg, f.name) != getattr(base, f.name) for f in dataclasses.fields(cfg))
        if best is None or n < best[0]:
            best = (n, base, name)
    assert best is not None
    return best[1], best[2]


@functools.lru_cache(maxsize=4)
def _preset_cached(name: str) -> SimConfig:
    return SimConfig.preset(name)


@functools.lru_cache(maxsize=32)
def _simulator(config_json: str) -> _core.Simulator:
    """The core simulator of a config, shared by equal configs: keyed by the
    whole config (every field), so a shared one is never another config's.
    It keeps the sampled references of the curves run on it, so repeated
    calls with equal configs (``config=None`` among them) build them once."""
    return _core.Simulator(config_json)


def resolve_config(config: Union[SimConfig, Mapping[str, Any], None]) -> SimConfig:
    if config is None:
        return SimConfig()
    if isinstance(config, SimConfig):
        return config
    if isinstance(config, Mapping):
        return SimConfig.from_dict(config)
    raise ConfigError(f"config: expected SimConfig, dict or None, got {type(config).__name__}")


def fractional_form(
    q: float, config: Union[SimConfig, Mapping[str, Any], None] = None, integral: bool = False
) -> str:
    """How the controller runs the operator ``s^q`` (``I^q`` when
    ``integral``) under ``config``: ``"parallel"`` (the Oustaloup filter's
    partial fractions, one state per pole), ``"cascade"`` (its sections one
    after the other: ``oustaloup.realisation="cascade"``, or a parallel
    split that would amplify rounding more than 1e3 times) or ``"none"`` (an
    integer order, no fractional part). Both forms are the same discretised
    filter; only rounding differs."""
    cfg = resolve_config(config)
    if isinstance(q, bool) or not isinstance(q, (int, float)):
        raise ConfigError(f"q: expected a number, got {q!r}")
    return _core.frac_form(float(q), cfg._sim, integral)  # type: ignore[attr-defined,no-any-return]
