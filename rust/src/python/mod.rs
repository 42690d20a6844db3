//! Python bindings (feature `python`): conversion, GIL release and error
//! mapping only. All numerics live in the pure-Rust modules.
//!
//! By domain: [`convert`] (arrays, dicts, pools), [`sim`] (the simulator
//! handle and what runs on it), [`curve`] (NURBS), [`ops`] (single
//! operators), [`files`] (configs, run files, input, locks, the command
//! line), [`optim`] (settings, observers, tuning, a Python objective) and
//! [`ask_tell`] (a run driven by its caller). This file holds the errors
//! and the module's table of contents.

mod ask_tell;
mod convert;
mod curve;
mod files;
mod ops;
mod optim;
mod sim;

use convert::*;
use curve::*;
use files::*;
use ops::*;
use optim::*;
use sim::*;

use crate::config::Config;
use crate::contours::{self, Variant};
use crate::controller::{self, Params};
use crate::error::{Error, ErrorKind};
use crate::fractional::{integral_op, FracOp};
use crate::fuzzy::{Aggregation, Fuzzy, FuzzyConfig, TNorm};
use crate::metrics::Metrics;
use crate::nurbs::{Nurbs, Projector};
use crate::optim::settings::{ALGORITHMS, PAPER_ALGORITHMS};
use crate::plant::{self, TransferFunction};
use crate::sim::lanes::LANES;
use crate::sim::scenario::ScenarioStore;
use crate::sim::{Scenario, Simulator, Trace, TRACE_COLUMNS};
use crate::trajectory::{build_reference, TimeLawSpec};
use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods,
};
use pyo3::create_exception;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::sync::Arc;

create_exception!(
    gantry_rs._core,
    GantryError,
    PyValueError,
    "Base class of gantry_rs input errors (a ValueError)."
);
create_exception!(
    gantry_rs._core,
    ConfigError,
    GantryError,
    "Invalid configuration field."
);
create_exception!(
    gantry_rs._core,
    ContourError,
    GantryError,
    "Invalid NURBS contour or unknown contour name."
);
create_exception!(
    gantry_rs._core,
    ParamsError,
    GantryError,
    "Invalid controller parameters."
);
create_exception!(
    gantry_rs._core,
    PlantError,
    GantryError,
    "Invalid plant model."
);

fn to_py(e: Error) -> PyErr {
    let msg = e.to_string();
    match e.kind {
        ErrorKind::Config => ConfigError::new_err(msg),
        ErrorKind::Contour => ContourError::new_err(msg),
        ErrorKind::Params => ParamsError::new_err(msg),
        ErrorKind::Plant => PlantError::new_err(msg),
        ErrorKind::Io => pyo3::exceptions::PyOSError::new_err(msg),
    }
}

type Res<T> = PyResult<T>;
type Arr<'py> = Bound<'py, PyArray1<f64>>;

impl From<Error> for PyErr {
    fn from(e: Error) -> PyErr {
        to_py(e)
    }
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add_class::<ask_tell::PyAskTell>()?;
    m.add("GantryError", py.get_type::<GantryError>())?;
    m.add("ConfigError", py.get_type::<ConfigError>())?;
    m.add("ContourError", py.get_type::<ContourError>())?;
    m.add("ParamsError", py.get_type::<ParamsError>())?;
    m.add("PlantError", py.get_type::<PlantError>())?;
    m.add("TRACE_COLUMNS", TRACE_COLUMNS.to_vec())?;
    m.add("METRIC_NAMES", crate::metrics::METRIC_NAMES.to_vec())?;
    m.add("CHATTER_DU_RMS", crate::metrics::CHATTER_DU_RMS)?;
    m.add(
        "OBJECTIVE_KINDS",
        crate::objective::ObjectiveKind::NAMES.to_vec(),
    )?;
    m.add("CHATTER_SATURATION", crate::metrics::CHATTER_SATURATION)?;
    m.add("ALGORITHMS", ALGORITHMS.to_vec())?;
    m.add("PAPER_ALGORITHMS", PAPER_ALGORITHMS.to_vec())?;
    m.add("GAIN_NAMES", controller::GAIN_NAMES.to_vec())?;
    m.add("AXIS_NAMES", controller::AXIS_NAMES.to_vec())?;
    m.add("GAIN_BOUNDS", controller::GAIN_BOUNDS.to_vec())?;
    m.add(
        "LAW_GAINS",
        controller::Law::ALL
            .iter()
            .map(|l| {
                let g: Vec<(&str, f64, f64)> = l
                    .gains()
                    .iter()
                    .map(|s| (s.name, s.lower, s.upper))
                    .collect();
                (l.name(), g)
            })
            .collect::<Vec<_>>(),
    )?;
    m.add("CONTOUR_NAMES", contours::CONTOUR_NAMES.to_vec())?;
    m.add("INPUT_LABELS", crate::fuzzy::INPUT_LABELS.to_vec())?;
    m.add("OUTPUT_LABELS", crate::fuzzy::OUTPUT_LABELS.to_vec())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_function(wrap_pyfunction!(scales_from_log, m)?)?;
    m.add_function(wrap_pyfunction!(default_config_json, m)?)?;
    m.add_function(wrap_pyfunction!(config_to_toml, m)?)?;
    m.add_function(wrap_pyfunction!(table4_reading, m)?)?;
    m.add("MAX_THREADS", MAX_THREADS)?;
    m.add("MAX_PLANTS", crate::plantset::MAX_PLANTS)?;
    m.add_function(wrap_pyfunction!(identification_data_check, m)?)?;
    m.add_function(wrap_pyfunction!(read_input, m)?)?;
    m.add_function(wrap_pyfunction!(write_atomic, m)?)?;
    m.add_function(wrap_pyfunction!(read_csv_columns, m)?)?;
    m.add_class::<OutputLock>()?;
    m.add_function(wrap_pyfunction!(config_from_toml, m)?)?;
    m.add_function(wrap_pyfunction!(contour_definition, m)?)?;
    m.add_class::<PySimulator>()?;
    m.add_class::<PyStream>()?;
    m.add_class::<PyCurve>()?;
    m.add_function(wrap_pyfunction!(reference, m)?)?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(export_controller, m)?)?;
    m.add_function(wrap_pyfunction!(diagnose, m)?)?;
    m.add_function(wrap_pyfunction!(perturbed_plants, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate_contours, m)?)?;
    m.add_function(wrap_pyfunction!(fitness_batch, m)?)?;
    m.add_function(wrap_pyfunction!(metrics_batch, m)?)?;
    m.add_function(wrap_pyfunction!(member_metrics, m)?)?;
    m.add_function(wrap_pyfunction!(chatter_reason, m)?)?;
    m.add_function(wrap_pyfunction!(open_loop, m)?)?;
    m.add_function(wrap_pyfunction!(frac_form, m)?)?;
    m.add_function(wrap_pyfunction!(velocity_gain, m)?)?;
    m.add_function(wrap_pyfunction!(frac_response, m)?)?;
    m.add_function(wrap_pyfunction!(frac_filter, m)?)?;
    m.add_function(wrap_pyfunction!(oustaloup_zpk, m)?)?;
    m.add_function(wrap_pyfunction!(fuzzy_eval, m)?)?;
    m.add_function(wrap_pyfunction!(rule_table, m)?)?;
    m.add_function(wrap_pyfunction!(paper_preset, m)?)?;
    m.add_function(wrap_pyfunction!(run_config_from_toml, m)?)?;
    m.add("PRESET_NAMES", crate::presets::PRESET_NAMES.to_vec())?;
    m.add(
        "CONVENTION_NAMES",
        crate::presets::CONVENTION_NAMES.to_vec(),
    )?;
    m.add(
        "PAPER_SCALES_LOG10",
        crate::presets::PAPER_SCALES_LOG10.to_vec(),
    )?;
    m.add_function(wrap_pyfunction!(conventions_json, m)?)?;
    m.add_function(wrap_pyfunction!(algorithm_defaults, m)?)?;
    m.add_function(wrap_pyfunction!(algorithm_settings, m)?)?;
    m.add_function(wrap_pyfunction!(tune_gantry, m)?)?;
    m.add_function(wrap_pyfunction!(tune_dir, m)?)?;
    m.add_function(wrap_pyfunction!(resume_dir, m)?)?;
    m.add_function(wrap_pyfunction!(optimize_fn, m)?)?;
    m.add_function(wrap_pyfunction!(simd_isa, m)?)?;
    m.add_function(wrap_pyfunction!(set_plant_table, m)?)?;
    #[cfg(feature = "cli")]
    m.add_function(wrap_pyfunction!(cli_main, m)?)?;
    Ok(())
}
