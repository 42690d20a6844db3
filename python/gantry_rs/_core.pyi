"""Typed stubs of the Rust extension ``gantry_rs._core`` (internal API)."""

import os
from typing import Any, Callable, Dict, List, Optional, Tuple, Union, final

import numpy as np
import numpy.typing as npt
from typing_extensions import Self

_F64 = npt.NDArray[np.float64]
_Curve = Tuple[int, List[List[float]], List[float], List[float]]

__all__ = [
    "ALGORITHMS",
    "AskTell",
    "PAPER_ALGORITHMS",
    "AXIS_NAMES",
    "CHATTER_DU_RMS",
    "CHATTER_SATURATION",
    "CONTOUR_NAMES",
    "OBJECTIVE_KINDS",
    "ConfigError",
    "ContourError",
    "Curve",
    "GAIN_BOUNDS",
    "GAIN_NAMES",
    "LAW_GAINS",
    "GantryError",
    "INPUT_LABELS",
    "METRIC_NAMES",
    "OUTPUT_LABELS",
    "PRESET_NAMES",
    "CONVENTION_NAMES",
    "PAPER_SCALES_LOG10",
    "ParamsError",
    "PlantError",
    "Simulator",
    "Stream",
    "TRACE_COLUMNS",
    "__version__",
    "algorithm_defaults",
    "algorithm_settings",
    "chatter_reason",
    "config_from_toml",
    "config_to_toml",
    "conventions_json",
    "contour_definition",
    "default_config_json",
    "evaluate_contours",
    "diagnose",
    "perturbed_plants",
    "export_controller",
    "fitness_batch",
    "metrics_batch",
    "member_metrics",
    "frac_filter",
    "frac_form",
    "frac_response",
    "fuzzy_eval",
    "open_loop",
    "optimize_fn",
    "oustaloup_zpk",
    "paper_preset",
    "simd_isa",
    "cli_main",
    "set_plant_table",
    "table4_reading",
    "MAX_THREADS",
    "MAX_PLANTS",
    "identification_data_check",
    "read_input",
    "write_atomic",
    "read_csv_columns",
    "OutputLock",
    "reference",
    "rule_table",
    "run_config_from_toml",
    "scales_from_log",
    "simulate",
    "tune_dir",
    "resume_dir",
    "tune_gantry",
    "velocity_gain",
]
__version__: str
ALGORITHMS: List[str]
PAPER_ALGORITHMS: List[str]
METRIC_NAMES: List[str]
CHATTER_DU_RMS: float
CHATTER_SATURATION: float
OBJECTIVE_KINDS: List[str]
TRACE_COLUMNS: List[str]
GAIN_NAMES: List[str]
AXIS_NAMES: List[str]
GAIN_BOUNDS: List[float]
#: Every controller law's gains per axis: ``[(law, [(gain, lower, upper), ...]), ...]``.
LAW_GAINS: List[Tuple[str, List[Tuple[str, float, float]]]]
CONTOUR_NAMES: List[str]
CONVENTION_NAMES: List[str]
PAPER_SCALES_LOG10: List[float]
INPUT_LABELS: List[str]
OUTPUT_LABELS: List[str]

class GantryError(ValueError): ...
class ConfigError(GantryError): ...
class ContourError(GantryError): ...
class ParamsError(GantryError): ...
class PlantError(GantryError): ...

@final
class Simulator:
    """A validated config with its discretised plant, built once."""

    def __new__(cls, config_json: str) -> Self: ...
    def config_json(self) -> str: ...
    def parameter_names(self) -> List[str]: ...
    def parameter_bounds(self) -> Tuple[List[float], List[float]]: ...
    def plant_realisations(self) -> List[Tuple[str, str]]: ...
    def cached_scenarios(self) -> int: ...
    def __reduce__(self) -> Tuple[Any, Tuple[str]]: ...

@final
class Stream:
    """The three axis controllers of a vector under a simulator's config,
    with their state: one sample at a time, as the simulator's loop."""

    def __new__(cls, params: _F64, sim: Simulator) -> Self: ...
    def step(
        self, rx: float, ry: float, x: float, ym: float, ys: float
    ) -> Tuple[float, float, float, bool]: ...
    def run(
        self, rx: _F64, ry: _F64, x: _F64, ym: _F64, ys: _F64
    ) -> Tuple[npt.NDArray[np.float64], npt.NDArray[np.bool_]]: ...
    def reset(self) -> None: ...
    def copy(self) -> Stream: ...
    @property
    def samples(self) -> int: ...
    @property
    def tripped(self) -> Optional[int]: ...
    @property
    def kc(self) -> float: ...

@final
class Curve:
    """A validated, immutable NURBS curve."""

    def __new__(
        cls, degree: int, points: List[List[float]], knots: List[float], weights: List[float]
    ) -> Self: ...
    def evaluate(self, u: _F64, order: int) -> _F64: ...
    def project(self, q: _F64) -> Tuple[_F64, _F64]: ...
    def __reduce__(self) -> Tuple[Any, _Curve]: ...

def default_config_json() -> str: ...
def conventions_json(name: str) -> str: ...
def scales_from_log(v: List[float]) -> List[float]: ...
def config_to_toml(json: str) -> str: ...
def config_from_toml(text: str) -> str: ...

MAX_THREADS: int
#: Most plants one plant set holds.
MAX_PLANTS: int

def table4_reading(json: str) -> str: ...
def identification_data_check(n: int, y: npt.NDArray[np.float64], when: str) -> None: ...
def read_input(path: Union[str, os.PathLike[str]], field: str, kind: str) -> str:
    """The text of a regular file, at most the cap of ``kind`` ("config" or
    "data"), UTF-8 with a byte-order mark dropped; ConfigError naming
    ``field`` otherwise."""
    ...

def read_csv_columns(
    path: Union[str, os.PathLike[str]], file: str, names: List[str], keys: List[str], field: str
) -> List[Optional[_F64]]:
    """The columns ``names`` of a CSV file (a name starting with ``?`` may be
    absent: None), through the core's one CSV reader; ConfigError naming the
    file, line and column otherwise."""
    ...

def write_atomic(path: Union[str, os.PathLike[str]], data: bytes) -> None:
    """Write ``data`` to ``path`` whole or not at all (temporary file, fsync,
    rename; removed on failure); OSError naming the path."""
    ...

def contour_definition(name: str, variant: str) -> _Curve: ...
def reference(
    curve: Curve, sim: Optional[Simulator] = None
) -> Tuple[_F64, _F64, _F64, _F64, float]: ...
def simulate(
    params: _F64, curve: Curve, sim: Simulator
) -> Tuple[Dict[str, _F64], Dict[str, object]]: ...
def diagnose(params: _F64, sim: Simulator, w: _F64) -> List[Dict[str, Any]]: ...
def perturbed_plants(sim: Simulator, n: int, gain: float, poles: float, seed: int) -> List[str]: ...
def export_controller(
    params: _F64, paper_curves: List[Curve], sim: Simulator, name: Optional[str]
) -> Tuple[str, str, str, str, Optional[str], str]: ...
def evaluate_contours(
    params: _F64,
    curves: List[Curve],
    sim: Simulator,
    threads: Optional[int] = None,
) -> List[Dict[str, object]]: ...
def fitness_batch(
    population: _F64,
    curves: List[Curve],
    sim: Simulator,
    threads: Optional[int] = None,
) -> _F64: ...
def metrics_batch(
    population: _F64,
    curves: List[Curve],
    sim: Simulator,
    threads: Optional[int] = None,
    contour: bool = False,
) -> _F64: ...
def member_metrics(
    params: _F64,
    curves: List[Curve],
    sim: Simulator,
    start: int,
    stop: int,
    threads: Optional[int] = None,
) -> _F64: ...
def chatter_reason(du_rms: List[float], saturation: float) -> Optional[str]: ...
def open_loop(
    num: List[float], den: List[float], ts: float, u: _F64, realisation: str = "modal"
) -> _F64: ...
def velocity_gain(num: List[float], den: List[float]) -> Optional[float]: ...
def frac_form(q: float, sim: Optional[Simulator] = None, integral: bool = False) -> str: ...
def frac_response(
    q: float,
    w: _F64,
    kind: str,
    sim: Optional[Simulator] = None,
    integral: bool = False,
) -> Tuple[_F64, _F64]: ...
def frac_filter(
    q: float, x: _F64, sim: Optional[Simulator] = None, integral: bool = False
) -> _F64: ...
def oustaloup_zpk(
    f: float, sim: Optional[Simulator] = None
) -> Tuple[List[float], List[float], float]: ...
def fuzzy_eval(
    e: _F64, de: _F64, t_norm: str = "min", aggregation: str = "max", plain: bool = False
) -> _F64: ...
def rule_table() -> npt.NDArray[np.int64]: ...
def algorithm_defaults() -> List[Tuple[str, str, str, str]]: ...
def algorithm_settings(algorithm: str, settings_json: str) -> str: ...
def tune_gantry(
    algorithm: str,
    settings_json: str,
    curves: List[Curve],
    sim: Simulator,
    iterations: Optional[int],
    seed: int,
    max_evaluations: Optional[int] = None,
    target: Optional[float] = None,
    time_limit: Optional[float] = None,
    initial: Optional[_F64] = None,
    callback: Optional[Callable[[int, int, float, _F64], bool]] = None,
    threads: Optional[int] = None,
    early_abandoning: bool = True,
) -> Dict[str, Any]: ...
def tune_dir(
    sim: Simulator,
    optimizer_json: str,
    out: str,
    callback: Optional[Callable[[int, int, float, _F64], bool]] = None,
    threads: Optional[int] = None,
) -> Dict[str, Any]: ...
def resume_dir(
    dir: str,
    callback: Optional[Callable[[int, int, float, _F64], bool]] = None,
    threads: Optional[int] = None,
) -> Dict[str, Any]: ...
def optimize_fn(
    func: Callable[[_F64], Any],
    lower: List[float],
    upper: List[float],
    algorithm: str,
    settings_json: str,
    iterations: Optional[int],
    seed: int,
    max_evaluations: Optional[int] = None,
    target: Optional[float] = None,
    time_limit: Optional[float] = None,
    initial: Optional[_F64] = None,
    callback: Optional[Callable[[int, int, float, _F64], bool]] = None,
) -> Dict[str, Any]: ...
def run_config_from_toml(text: str) -> Tuple[str, str]: ...
def paper_preset(name: str) -> List[Tuple[str, float]]: ...
def simd_isa() -> str: ...
def cli_main(argv: List[str]) -> int: ...
def set_plant_table(path: str, model: str, num: List[float], den: List[float]) -> None: ...

PRESET_NAMES: List[str]

@final
class AskTell:
    """A run driven by its caller (``gantry_rs.optim.AskTell`` wraps it)."""

    def __new__(
        cls,
        lower: List[float],
        upper: List[float],
        algorithm: str,
        settings_json: str,
        iterations: Optional[int],
        seed: int,
        max_evaluations: Optional[int] = None,
        target: Optional[float] = None,
        time_limit: Optional[float] = None,
        initial: Optional[_F64] = None,
    ) -> Self: ...
    def ask(self) -> _F64: ...
    def tell(self, values: _F64) -> None: ...
    def stop(self) -> str: ...
    def result(self) -> Dict[str, Any]: ...
    def to_json(self) -> str: ...
    @staticmethod
    def from_json(text: str) -> AskTell: ...

@final
class OutputLock:
    """An exclusive lock on an output directory (its ``.gantry-rs.lock``),
    held until :meth:`release`, the end of a ``with`` block or the process's
    end; ConfigError naming ``field`` when another process holds it."""

    def __new__(cls, dir: Union[str, os.PathLike[str]], field: str = "out") -> Self: ...
    def release(self) -> None: ...
    @property
    def held(self) -> bool: ...
    def __enter__(self) -> Self: ...
    def __exit__(self, *args: Any) -> bool: ...
