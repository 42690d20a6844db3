"""gantry_rs: a Rust-accelerated simulator and tuner for a FOFPID-controlled,
synchronized dual-drive gantry (Mao, Chen and Kao, Algorithms 2024, 17, 58).

Quick start::

    import gantry_rs as g
    res = g.simulate(g.Params.paper("GWO"), "star")
    print(res.metrics)

The top level holds the everyday work: a config, a controller's
parameters, simulating, tuning, checking and exporting a controller. The
rest lives in submodules: ``config`` (the config's parts), ``params``,
``contours``, ``identify`` (plant identification), ``plants`` (plant sets
and held-out robustness), ``diagnostics``, ``export``, ``optim``,
``results``, ``runs``, ``study`` and ``report`` (the paper's study),
``calibration`` and ``paper`` (the paper's own numbers and conventions).

See README.md and docs/ for the conventions this package pins where the paper
is silent.
"""

import importlib as _importlib
import warnings as _warnings
from typing import Any as _Any

from . import (  # noqa: F401  (the submodules, as attributes)
    config,
    contours,
    diagnostics,
    export,
    identify,
    optim,
    params,
    plants,
    results,
    runs,
)
from ._core import (
    CONTOUR_NAMES,
    ConfigError,
    ContourError,
    GantryError,
    ParamsError,
    PlantError,
    __version__,
)
from .config import Plant, PlantSet, SimConfig
from .control import Controller
from .diagnostics import diagnose
from .export import export_controller
from .optim import TuneResult, algorithms, optimize, resume, tune
from .params import Params
from .plants import robustness
from .results import SimResult, evaluate, fitness, simulate
from .runs import load_run

__all__ = [
    "__version__",
    "CONTOUR_NAMES",
    "GantryError",
    "ConfigError",
    "ContourError",
    "ParamsError",
    "PlantError",
    "SimConfig",
    "Plant",
    "PlantSet",
    "Params",
    "simulate",
    "SimResult",
    "evaluate",
    "fitness",
    "Controller",
    "tune",
    "optimize",
    "resume",
    "algorithms",
    "TuneResult",
    "load_run",
    "diagnose",
    "robustness",
    "export_controller",
]

#: Names that left the top level, and the submodule that holds each now.
_MOVED = {
    **dict.fromkeys(
        (
            "AntiWindup",
            "Axes",
            "AxisScale",
            "Fuzzy",
            "Objective",
            "Oustaloup",
            "Realism",
            "ScaleBounds",
            "TransferFunction",
            "fractional_form",
        ),
        "config",
    ),
    "AxisGains": "params",
    "Nurbs": "contours",
    **dict.fromkeys(
        ("identify_gantry", "Identification", "GantryIdentification", "IdentificationError"),
        "identify",
    ),
    "loop_response": "diagnostics",
    **dict.fromkeys(("perturbed_plants", "Robustness"), "plants"),
    **dict.fromkeys(
        ("ALGORITHMS", "OptimizeResult", "Progress", "RobustResult", "split_vector", "tune_robust"),
        "optim",
    ),
    **dict.fromkeys(
        ("CHATTER_DU_RMS", "CHATTER_SATURATION", "METRIC_KEYS", "TRACE_COLUMNS", "deployable"),
        "results",
    ),
    "TuningRun": "runs",
    **dict.fromkeys(("calibrate", "Hypothesis", "CalibrationResult", "paper_case"), "calibration"),
    **dict.fromkeys(("ChatterWarning", "ControllerExport"), "export"),
}


#: Submodules imported when first named (``g.study``, ``g.report``, ...).
_LAZY = ("calibration", "control", "paper", "plots", "report", "study")


def __getattr__(name: str) -> _Any:
    """A submodule not yet imported is imported; a name that left the top
    level still resolves, with a DeprecationWarning that says where it
    lives now."""
    if name in _LAZY:
        return _importlib.import_module(f"{__name__}.{name}")
    home = _MOVED.get(name)
    if home is None:
        raise AttributeError(f"module 'gantry_rs' has no attribute {name!r}")
    _warnings.warn(
        f"gantry_rs.{name} is now gantry_rs.{home}.{name}", DeprecationWarning, stacklevel=2
    )
    return getattr(_importlib.import_module(f"{__name__}.{home}"), name)


def __dir__() -> list:
    public = {n for n in globals() if not n.startswith("_")}
    return sorted(set(__all__) | public | set(_LAZY))
