"""gantry_rs: a Rust-accelerated simulator and tuner for a FOFPID-controlled,
synchronized dual-drive gantry (Mao, Chen and Kao, Algorithms 2024, 17, 58).

Quick start::

    import gantry_rs as g
    res = g.simulate(g.Params.paper("GWO"), "star")
    print(res.metrics)

See README.md and docs/ for the conventions this package pins where the paper
is silent.
"""

from . import contours
from ._core import (
    CONTOUR_NAMES,
    ConfigError,
    ContourError,
    GantryError,
    ParamsError,
    PlantError,
    __version__,
)
from .calibration import CalibrationResult, Hypothesis, calibrate, paper_case
from .config import (
    AntiWindup,
    Axes,
    AxisScale,
    Fuzzy,
    Objective,
    Oustaloup,
    Plant,
    PlantSet,
    Realism,
    ScaleBounds,
    SimConfig,
    TransferFunction,
    fractional_form,
)
from .contours import Nurbs
from .control import Controller
from .diagnostics import diagnose, loop_response
from .export import ChatterWarning, ControllerExport, export_controller
from .identify import (
    GantryIdentification,
    Identification,
    IdentificationError,
    identify,
    identify_gantry,
)
from .optim import (
    ALGORITHMS,
    OptimizeResult,
    Progress,
    RobustResult,
    TuneResult,
    algorithms,
    optimize,
    resume,
    split_vector,
    tune,
    tune_robust,
)
from .params import AxisGains, Params
from .results import (
    CHATTER_DU_RMS,
    CHATTER_SATURATION,
    METRIC_KEYS,
    TRACE_COLUMNS,
    SimResult,
    deployable,
    evaluate,
    fitness,
    simulate,
)
from .robustness import Robustness, perturbed_plants, robustness
from .runs import TuningRun, load_run

__all__ = [
    "__version__",
    "CONTOUR_NAMES",
    "METRIC_KEYS",
    "CHATTER_DU_RMS",
    "CHATTER_SATURATION",
    "TRACE_COLUMNS",
    "GantryError",
    "ConfigError",
    "ContourError",
    "ParamsError",
    "PlantError",
    "SimConfig",
    "fractional_form",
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
    "Params",
    "AxisGains",
    "Nurbs",
    "contours",
    "identify",
    "identify_gantry",
    "Identification",
    "GantryIdentification",
    "IdentificationError",
    "SimResult",
    "simulate",
    "Controller",
    "diagnose",
    "loop_response",
    "perturbed_plants",
    "robustness",
    "Robustness",
    "evaluate",
    "fitness",
    "deployable",
    "ALGORITHMS",
    "algorithms",
    "tune",
    "tune_robust",
    "RobustResult",
    "resume",
    "optimize",
    "split_vector",
    "TuneResult",
    "OptimizeResult",
    "Progress",
    "load_run",
    "TuningRun",
    "calibrate",
    "Hypothesis",
    "CalibrationResult",
    "paper_case",
    "export_controller",
    "ControllerExport",
    "ChatterWarning",
]
