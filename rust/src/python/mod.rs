//! Python bindings (feature `python`): conversion, GIL release and error
//! mapping only. All numerics live in the pure-Rust modules.

mod ask_tell;

use crate::config::Config;
use crate::contours::{self, Variant};
use crate::controller::{self, Params};
use crate::error::{Error, ErrorKind};
use crate::fractional::{integral_op, FracOp};
use crate::fuzzy::{Aggregation, Fuzzy, FuzzyConfig, TNorm};
use crate::metrics::Metrics;
use crate::nurbs::{Nurbs, Projector};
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

/// A curve as `(degree, points, knots, weights)`.
type CurveArg = (usize, Vec<[f64; 2]>, Vec<f64>, Vec<f64>);

/// Most scenarios one simulator keeps (four paper contours in two variants
/// and a few of a user's own, with room to spare).
const SCENARIO_CACHE: usize = 64;

/// A validated config with its discretised plant, built once; Python's
/// `SimConfig` holds one. It keeps the scenarios (sampled references) of
/// the curves it has run, keyed by the curve's identity: a scenario is a
/// function of the config and the curve alone, and both are immutable, so a
/// kept scenario can never be stale.
#[pyclass(frozen, name = "Simulator", module = "gantry_rs._core")]
struct PySimulator {
    sim: Simulator,
    json: String,
    scenarios: ScenarioStore,
}

impl PySimulator {
    fn build(cfg: Config) -> crate::Result<PySimulator> {
        Ok(PySimulator {
            json: cfg.to_json(),
            sim: Simulator::new(&cfg)?,
            scenarios: ScenarioStore::new(SCENARIO_CACHE),
        })
    }

    /// The scenario of `curve` under this config, built on first use.
    fn scenario(&self, curve: &PyCurve, name: &str) -> crate::Result<Scenario> {
        self.scenarios.get(&curve.curve, name, &self.sim.cfg)
    }

    fn scenarios_of(&self, curves: &[&PyCurve]) -> crate::Result<Vec<Scenario>> {
        curves
            .iter()
            .enumerate()
            .map(|(i, c)| self.scenario(c, &format!("contour{i}")))
            .collect()
    }
}

#[pymethods]
impl PySimulator {
    /// Parse and validate a (partial) JSON config; discretise the plant.
    #[new]
    fn new(config_json: &str) -> Res<Self> {
        let cfg = Config::from_json(config_json).map_err(to_py)?;
        PySimulator::build(cfg).map_err(to_py)
    }

    /// The whole config, every field resolved, as JSON.
    fn config_json(&self) -> String {
        self.json.clone()
    }

    /// Names of the tuned vector's entries under this config, in order.
    fn parameter_names(&self) -> Vec<String> {
        crate::controller::Layout::of(&self.sim.cfg).names()
    }

    /// The optimiser's box of the tuned vector: (lower, upper).
    fn parameter_bounds(&self) -> (Vec<f64>, Vec<f64>) {
        crate::controller::Layout::of(&self.sim.cfg).bounds()
    }

    /// Scenarios this simulator keeps (for tests of the cache).
    /// Each plant model's name and the realisation it got ("modal",
    /// "modal-block" or "companion").
    fn plant_realisations(&self) -> Vec<(String, String)> {
        self.sim
            .plant
            .realisations()
            .iter()
            .map(|(k, r)| (k.to_string(), r.name().to_string()))
            .collect()
    }

    fn cached_scenarios(&self) -> usize {
        self.scenarios.len()
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> Res<(Bound<'py, PyAny>, (String,))> {
        Ok((slf.get_type().into_any(), (slf.get().json.clone(),)))
    }
}

/// The default config's simulator, when a function is given none.
fn sim_or_default(sim: Option<&PySimulator>) -> Res<std::borrow::Cow<'_, Simulator>> {
    match sim {
        Some(s) => Ok(std::borrow::Cow::Borrowed(&s.sim)),
        None => Ok(std::borrow::Cow::Owned(
            Simulator::new(&Config::default()).map_err(to_py)?,
        )),
    }
}

/// A validated NURBS curve, immutable; Python's `Nurbs` holds one.
#[pyclass(frozen, name = "Curve", module = "gantry_rs._core")]
struct PyCurve {
    curve: Arc<Nurbs>,
    /// Built by the first `project` call and kept for the next ones.
    projector: std::sync::OnceLock<Projector>,
}

#[pymethods]
impl PyCurve {
    /// Validate the definition (a `ContourError` names the field).
    #[new]
    fn new(degree: usize, points: Vec<[f64; 2]>, knots: Vec<f64>, weights: Vec<f64>) -> Res<Self> {
        Ok(PyCurve {
            curve: Arc::new(Nurbs::new(degree, points, knots, weights).map_err(to_py)?),
            projector: std::sync::OnceLock::new(),
        })
    }

    /// Points and derivatives up to `order` (<= 2) at `u`: flat, (len(u), order+1, 2).
    fn evaluate<'py>(
        &self,
        py: Python<'py>,
        u: PyReadonlyArray1<'py, f64>,
        order: usize,
    ) -> Res<Bound<'py, PyArray1<f64>>> {
        if order > 2 {
            return Err(ContourError::new_err(format!(
                "order: must be 0, 1 or 2, got {order}"
            )));
        }
        let c = &*self.curve;
        let us = slice1(&u, "u")?.to_vec();
        let (a, b) = c.domain();
        if let Some(bad) = us.iter().find(|x| !(x.is_finite() && **x >= a && **x <= b)) {
            return Err(ContourError::new_err(format!(
                "u: parameter values must lie in the curve's domain [{a:?}, {b:?}], got {bad:?}"
            )));
        }
        let out = py.detach(|| {
            let mut out = Vec::with_capacity(us.len() * (order + 1) * 2);
            for &x in &us {
                let d = c.derivs(x, order);
                for row in d.iter().take(order + 1) {
                    out.extend_from_slice(row);
                }
            }
            out
        });
        Ok(vec1(py, out))
    }

    /// Nearest-point projection: (distance, u) for each row of `q` (m, 2).
    fn project<'py>(
        &self,
        py: Python<'py>,
        q: PyReadonlyArray2<'py, f64>,
    ) -> Res<(Arr<'py>, Arr<'py>)> {
        if q.shape()[1] != 2 {
            return Err(ContourError::new_err(format!(
                "points: expected shape (m, 2), got {:?}",
                q.shape()
            )));
        }
        let qs = q
            .as_slice()
            .map_err(|_| ContourError::new_err("points: array must be contiguous"))?
            .to_vec();
        if let Some(bad) = qs.iter().find(|v| !v.is_finite()) {
            return Err(ContourError::new_err(format!(
                "points: coordinates must be finite, got {bad:?}"
            )));
        }
        let (d, u): (Vec<f64>, Vec<f64>) = py.detach(|| {
            let pr = self
                .projector
                .get_or_init(|| Projector::new(&self.curve, 128));
            qs.chunks(2).map(|p| pr.project([p[0], p[1]])).unzip()
        });
        Ok((vec1(py, d), vec1(py, u)))
    }

    fn __reduce__<'py>(slf: &Bound<'py, Self>) -> Res<(Bound<'py, PyAny>, CurveArg)> {
        let c = &*slf.get().curve;
        Ok((
            slf.get_type().into_any(),
            (
                c.degree,
                c.points.clone(),
                c.knots.clone(),
                c.weights.clone(),
            ),
        ))
    }
}

fn vec1<'py>(py: Python<'py>, v: Vec<f64>) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_vec(py, v)
}

fn slice1<'a>(a: &'a PyReadonlyArray1<'_, f64>, field: &str) -> Res<&'a [f64]> {
    a.as_slice()
        .map_err(|_| ParamsError::new_err(format!("{field}: array must be contiguous")))
}

fn metrics_dict<'py>(py: Python<'py>, m: &Metrics) -> Res<Bound<'py, PyDict>> {
    use crate::metrics::MetricValue::{Flag, Num, Time};
    let d = PyDict::new(py);
    for (name, v) in m.named() {
        match v {
            Num(x) => d.set_item(name, x)?,
            Flag(b) => d.set_item(name, b)?,
            Time(t) => d.set_item(name, t)?,
        }
    }
    Ok(d)
}

fn trace_dict<'py>(py: Python<'py>, t: Trace) -> Res<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (name, col) in t.columns() {
        d.set_item(name, vec1(py, col.clone()))?;
    }
    Ok(d)
}

/// The parameters of `v` under the simulator's controller law.
fn params_from(sim: &Simulator, v: &[f64]) -> Res<Params> {
    sim.params(v).map_err(to_py)
}

/// The scales of tuned log10 entries (the core's conversion, so a config
/// built from them runs the same bits as the tuned vector).
#[pyfunction]
fn scales_from_log(v: Vec<f64>) -> Vec<f64> {
    v.into_iter().map(controller::scale_of_log).collect()
}

/// The command line of `gantry-tune` (`gantry_rs::cli`) run in this
/// process, for `gantry-rs`'s subcommands that the binary has: `argv` with
/// the program's name first; returns the exit code. The command runs on
/// its own thread without the GIL; Ctrl-C here stops a tuning run after its
/// current iteration, its checkpoint written (exit code 130).
#[cfg(feature = "cli")]
#[pyfunction]
fn cli_main(py: Python<'_>, argv: Vec<String>) -> Res<i32> {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let worker = std::thread::Builder::new()
        .name("gantry-rs-cli".into())
        .spawn(move || crate::cli::run(argv, flag))
        .map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(format!("cannot start: {e}")))?;
    while !worker.is_finished() {
        if py.check_signals().is_err() {
            // Ctrl-C (or another signal Python raises on): ask the command to
            // stop and wait for it to write what it has.
            stop.store(true, Ordering::SeqCst);
        }
        py.detach(|| std::thread::sleep(std::time::Duration::from_millis(20)));
    }
    match worker.join() {
        Ok(code) => Ok(i32::from(code)),
        Err(_) => Err(pyo3::exceptions::PyRuntimeError::new_err(
            "the command failed unexpectedly (a bug: please report it)",
        )),
    }
}

/// `[plant.<model>]` into the run file at `path` (`identify --out` on both
/// command lines): merged, every other line kept, validated, atomic.
#[pyfunction]
fn set_plant_table(path: std::path::PathBuf, model: &str, num: Vec<f64>, den: Vec<f64>) -> Res<()> {
    crate::rundir::set_plant_table(&path, model, &num, &den).map_err(to_py)
}

/// The named simulation conventions (`spec`, `paper`) as config JSON.
#[pyfunction]
fn conventions_json(name: &str) -> Res<String> {
    Ok(crate::presets::conventions(name).map_err(to_py)?.to_json())
}

/// Defaults of every config field, as JSON.
#[pyfunction]
fn default_config_json() -> String {
    Config::default().to_json()
}

#[pyfunction]
fn config_to_toml(json: &str) -> Res<String> {
    Ok(Config::from_json(json).map_err(to_py)?.to_toml())
}

/// How the paper's Table 4 is read under a config (`presets::table4_reading`).
#[pyfunction]
fn table4_reading(json: &str) -> Res<&'static str> {
    crate::presets::table4_reading(&Config::from_json(json).map_err(to_py)?).map_err(to_py)
}

#[pyfunction]
fn config_from_toml(text: &str) -> Res<String> {
    Ok(Config::from_toml(text).map_err(to_py)?.to_json())
}

/// `(degree, points, knots, weights)` of a paper contour.
#[pyfunction]
fn contour_definition(name: &str, variant: &str) -> Res<CurveArg> {
    let v = match variant {
        "corrected" => Variant::Corrected,
        "published" => Variant::Published,
        other => {
            return Err(ContourError::new_err(format!(
                "variant: unknown contour variant {other:?}; valid: corrected, published"
            )))
        }
    };
    let c = contours::contour(name, v).map_err(to_py)?;
    Ok((c.degree, c.points, c.knots, c.weights))
}

/// The sampled reference of a curve under a config: (t, u, rx, ry, length).
#[pyfunction]
#[pyo3(signature = (curve, sim=None))]
#[allow(clippy::type_complexity)]
fn reference<'py>(
    py: Python<'py>,
    curve: PyRef<'py, PyCurve>,
    sim: Option<PyRef<'py, PySimulator>>,
) -> Res<(
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    f64,
)> {
    let cfg = sim
        .as_deref()
        .map_or_else(Config::default, |s| s.sim.cfg.clone());
    let c = &*curve.curve;
    let spec = TimeLawSpec {
        law: cfg.time_law,
        duration: cfg.duration,
        feed: cfg.feed,
        ramp: cfg.ramp,
    };
    let r = py
        .detach(|| build_reference(c, &spec, cfg.ts))
        .map_err(to_py)?;
    let t: Vec<f64> = (0..r.u.len()).map(|k| k as f64 * cfg.ts).collect();
    Ok((
        vec1(py, t),
        vec1(py, r.u),
        vec1(py, r.rx),
        vec1(py, r.ry),
        r.length,
    ))
}

/// The controller of `params` under `sim`'s config as (C header, C source,
/// JSON description, C replay program, why it should not go to a drive or
/// None), symbols prefixed `name`. `paper_curves`: the paper's four
/// contours in the config's variant, in `CONTOUR_NAMES` order, whose
/// scenarios `sim` keeps (building them is most of an export's time).
#[pyfunction]
#[allow(clippy::type_complexity)]
fn export_controller(
    py: Python<'_>,
    params: PyReadonlyArray1<'_, f64>,
    paper_curves: Vec<PyRef<'_, PyCurve>>,
    sim: PyRef<'_, PySimulator>,
    name: Option<&str>,
) -> Res<(String, String, String, String, Option<String>, String)> {
    let p = params_from(&sim.sim, slice1(&params, "params")?)?;
    let name = name
        .map(str::to_string)
        .unwrap_or_else(|| crate::export::default_name(p.law));
    let name = name.as_str();
    let cs: Vec<&PyCurve> = paper_curves.iter().map(|c| &**c).collect();
    let s: &PySimulator = &sim;
    let e = py
        .detach(|| {
            let scenarios = cs
                .iter()
                .zip(crate::contours::CONTOUR_NAMES)
                .map(|(c, n)| s.scenario(c, n))
                .collect::<crate::Result<Vec<_>>>()?;
            crate::export::export_on(&s.sim, &p, name, &scenarios)
        })
        .map_err(to_py)?;
    Ok((
        e.header,
        e.source,
        e.json,
        e.replay,
        e.effort.not_deployable,
        name.to_string(),
    ))
}

/// The controllers of a parameter vector under a simulator's config, one
/// sample at a time (`crate::sim::stream::Stream`): what a servo loop runs.
#[pyclass(module = "gantry_rs._core", name = "Stream")]
struct PyStream {
    s: crate::sim::stream::Stream,
}

#[pymethods]
impl PyStream {
    #[new]
    fn new(params: PyReadonlyArray1<'_, f64>, sim: PyRef<'_, PySimulator>) -> Res<Self> {
        let p = params_from(&sim.sim, slice1(&params, "params")?)?;
        let s = crate::sim::stream::Stream::new(&sim.sim.cfg, &p).map_err(to_py)?;
        Ok(PyStream { s })
    }

    /// One sample: (ux, uym, uys, tripped).
    fn step(&mut self, rx: f64, ry: f64, x: f64, ym: f64, ys: f64) -> (f64, f64, f64, bool) {
        let (u, t) = self.s.step([rx, ry], [x, ym, ys]);
        (u[0], u[1], u[2], t)
    }

    /// Every row of five equal-length arrays in turn: an (n, 3) array of
    /// voltages and an (n,) array of the divergence flags.
    #[allow(clippy::type_complexity)]
    fn run<'py>(
        &mut self,
        py: Python<'py>,
        rx: PyReadonlyArray1<'py, f64>,
        ry: PyReadonlyArray1<'py, f64>,
        x: PyReadonlyArray1<'py, f64>,
        ym: PyReadonlyArray1<'py, f64>,
        ys: PyReadonlyArray1<'py, f64>,
    ) -> Res<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<bool>>)> {
        let cols = [
            slice1(&rx, "rx")?,
            slice1(&ry, "ry")?,
            slice1(&x, "x")?,
            slice1(&ym, "ym")?,
            slice1(&ys, "ys")?,
        ];
        let n = cols[0].len();
        if let Some((name, c)) = ["rx", "ry", "x", "ym", "ys"]
            .iter()
            .zip(cols)
            .find(|(_, c)| c.len() != n)
        {
            return Err(ParamsError::new_err(format!(
                "{name}: {} samples, rx has {n}",
                c.len()
            )));
        }
        let s = &mut self.s;
        let (u, flags) = py.detach(|| {
            let mut u = Vec::with_capacity(3 * n);
            let mut flags = Vec::with_capacity(n);
            for k in 0..n {
                let (v, t) = s.step(
                    [cols[0][k], cols[1][k]],
                    [cols[2][k], cols[3][k], cols[4][k]],
                );
                u.extend_from_slice(&v);
                flags.push(t);
            }
            (u, flags)
        });
        let u = numpy::ndarray::Array2::from_shape_vec((n, 3), u)
            .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        Ok((
            PyArray2::from_owned_array(py, u),
            PyArray1::from_vec(py, flags),
        ))
    }

    fn reset(&mut self) {
        self.s.reset();
    }

    /// A copy with its own state (the same controllers, the state as it is).
    fn copy(&self) -> PyStream {
        PyStream { s: self.s.clone() }
    }

    #[getter]
    fn samples(&self) -> u64 {
        self.s.samples()
    }

    #[getter]
    fn tripped(&self) -> Option<u64> {
        self.s.tripped()
    }

    #[getter]
    fn kc(&self) -> f64 {
        self.s.kc()
    }
}

/// The loops of `params` under `sim`'s config linearised at the origin
/// (`crate::linear`), on the increasing frequencies `w` (rad/s, up to
/// Nyquist): one dict per loop (name, margins, closed-loop spectral radius,
/// return ratio re and im).
#[pyfunction]
fn diagnose<'py>(
    py: Python<'py>,
    params: PyReadonlyArray1<'py, f64>,
    sim: PyRef<'py, PySimulator>,
    w: PyReadonlyArray1<'py, f64>,
) -> Res<Vec<Bound<'py, PyDict>>> {
    let p = params_from(&sim.sim, slice1(&params, "params")?)?;
    let w = slice1(&w, "w")?;
    let s: &PySimulator = &sim;
    let reports = py
        .detach(|| -> crate::Result<_> {
            crate::linear::check_grid(w, s.sim.cfg.ts)?;
            let loops = crate::linear::Loops::new(&s.sim.cfg, &s.sim.plant, &p)?;
            Ok(crate::linear::report(&loops, w))
        })
        .map_err(to_py)?;
    let rows = reports
        .into_iter()
        .map(|r| -> Res<Bound<'py, PyDict>> {
            let d = PyDict::new(py);
            let m = r.margins;
            d.set_item("loop", r.name)?;
            d.set_item("crossover", m.crossover)?;
            d.set_item("phase_margin", m.phase_margin)?;
            d.set_item("gain_margin", m.gain_margin)?;
            d.set_item("phase_crossover", m.phase_crossover)?;
            d.set_item("gain_margin_low", m.gain_margin_low)?;
            d.set_item("phase_crossover_low", m.phase_crossover_low)?;
            d.set_item("ms", m.ms)?;
            d.set_item("radius", r.radius)?;
            d.set_item("re", vec1(py, r.l.iter().map(|c| c.re).collect()))?;
            d.set_item("im", vec1(py, r.l.iter().map(|c| c.im).collect()))?;
            Ok(d)
        })
        .collect::<Res<Vec<_>>>()?;
    Ok(rows)
}

/// `n` seeded relative perturbations of the config's plant
/// (`crate::plantset::perturbed`), each as the JSON of its five models.
#[pyfunction]
fn perturbed_plants(
    sim: PyRef<'_, PySimulator>,
    n: usize,
    gain: f64,
    poles: f64,
    seed: u64,
) -> Res<Vec<String>> {
    let set =
        crate::plantset::perturbed(&sim.sim.cfg.plant, n, gain, poles, seed).map_err(to_py)?;
    set.iter()
        .map(|p| serde_json::to_string(p).map_err(|e| PyRuntimeError::new_err(e.to_string())))
        .collect()
}

/// One closed-loop run: (trace columns dict, metrics dict).
#[pyfunction]
fn simulate<'py>(
    py: Python<'py>,
    params: PyReadonlyArray1<'py, f64>,
    curve: PyRef<'py, PyCurve>,
    sim: PyRef<'py, PySimulator>,
) -> Res<(Bound<'py, PyDict>, Bound<'py, PyDict>)> {
    let p = params_from(&sim.sim, slice1(&params, "params")?)?;
    let (s, c): (&PySimulator, &PyCurve) = (&sim, &curve);
    let (tr, m) = py
        .detach(|| -> crate::Result<(Trace, Metrics)> {
            let sc = s.scenario(c, "custom")?;
            let mut tr = Trace::default();
            let m = s.sim.run(&p, &sc, Some(&mut tr))?;
            Ok((tr, m))
        })
        .map_err(to_py)?;
    Ok((trace_dict(py, tr)?, metrics_dict(py, &m)?))
}

/// Most threads a call may start (as the binary's `--threads`).
const MAX_THREADS: usize = 1024;

fn build_pool(threads: Option<usize>) -> Res<Option<rayon::ThreadPool>> {
    match threads {
        None => Ok(None),
        Some(0) => Err(ConfigError::new_err("threads: must be >= 1, got 0")),
        Some(n) if n > MAX_THREADS => Err(ConfigError::new_err(format!(
            "threads: at most {MAX_THREADS}, got {n}"
        ))),
        Some(n) => rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .map(Some)
            .map_err(|e| PyRuntimeError::new_err(format!("could not start {n} threads: {e}"))),
    }
}

fn in_pool<T: Send>(pool: &Option<rayon::ThreadPool>, f: impl FnOnce() -> T + Send) -> T {
    match pool {
        Some(p) => p.install(f),
        None => f(),
    }
}

/// Per-contour metrics (with contour errors) of one parameter vector.
#[pyfunction]
#[pyo3(signature = (params, curves, sim, threads=None))]
fn evaluate_contours<'py>(
    py: Python<'py>,
    params: PyReadonlyArray1<'py, f64>,
    curves: Vec<PyRef<'py, PyCurve>>,
    sim: PyRef<'py, PySimulator>,
    threads: Option<usize>,
) -> Res<Vec<Bound<'py, PyDict>>> {
    use rayon::prelude::*;
    let p = params_from(&sim.sim, slice1(&params, "params")?)?;
    let cs: Vec<&PyCurve> = curves.iter().map(|c| &**c).collect();
    let s: &PySimulator = &sim;
    let pool = build_pool(threads)?;
    let ms = py
        .detach(|| {
            in_pool(&pool, || -> crate::Result<Vec<Metrics>> {
                cs.par_iter()
                    .map(|c| {
                        let sc = s.scenario(c, "custom")?;
                        let mut tr = Trace::default();
                        s.sim.run(&p, &sc, Some(&mut tr))
                    })
                    .collect()
            })
        })
        .map_err(to_py)?;
    ms.iter().map(|m| metrics_dict(py, m)).collect()
}

/// Fitness (eq. 29) of each row of `population` (rows, 18|19), in parallel.
/// Signals (Ctrl-C) are checked between chunks of rows.
#[pyfunction]
#[pyo3(signature = (population, curves, sim, threads=None))]
fn fitness_batch<'py>(
    py: Python<'py>,
    population: PyReadonlyArray2<'py, f64>,
    curves: Vec<PyRef<'py, PyCurve>>,
    sim: PyRef<'py, PySimulator>,
    threads: Option<usize>,
) -> Res<Bound<'py, PyArray1<f64>>> {
    let (pop, dim) = population_rows(&population, &sim)?;
    let shape = [pop.len() / dim, dim];
    let cs = nonempty_curves(&curves)?;
    let pool = build_pool(threads)?;
    let s: &PySimulator = &sim;
    let scs = py.detach(|| s.scenarios_of(&cs)).map_err(to_py)?;
    let sim = &s.sim;
    let nthreads = pool
        .as_ref()
        .map(|p| p.current_num_threads())
        .unwrap_or_else(rayon::current_num_threads);
    // Large enough to keep every lane group and thread busy, small enough
    // (about 0.1 s of work) for Ctrl-C to be honoured promptly.
    let chunk_rows = (16 * nthreads).max(LANES);
    let mut out = Vec::with_capacity(shape[0]);
    for chunk in pop.chunks(chunk_rows * dim) {
        let part = py.detach(|| in_pool(&pool, || sim.fitness_batch(chunk, dim, &scs)));
        for r in part {
            out.push(r.map_err(to_py)?);
        }
        py.check_signals()?;
    }
    Ok(vec1(py, out))
}

/// The rows of a population (rows, 18|19), each checked under the
/// simulator's law, and the row length.
/// The curves of a fitness call, at least one.
fn nonempty_curves<'a>(curves: &'a [PyRef<'_, PyCurve>]) -> Res<Vec<&'a PyCurve>> {
    if curves.is_empty() {
        return Err(ContourError::new_err("contours: need at least one contour"));
    }
    Ok(curves.iter().map(|c| &**c).collect())
}

fn population_rows(
    population: &PyReadonlyArray2<'_, f64>,
    sim: &PySimulator,
) -> Res<(Vec<f64>, usize)> {
    let shape = population.shape().to_vec();
    let dim = shape[1];
    let n = 3 * crate::controller::Layout::of(&sim.sim.cfg).per_axis();
    let k = crate::controller::SCALE_ENTRIES;
    let dims = [n, n + 1, n + k, n + k + 1];
    if !dims.contains(&dim) {
        let want: Vec<String> = dims.iter().map(|d| format!("(rows, {d})")).collect();
        return Err(ParamsError::new_err(format!(
            "params: population must have shape {}, got {shape:?}",
            want.join(" or ")
        )));
    }
    let pop = population
        .as_slice()
        .map_err(|_| ParamsError::new_err("params: population must be C-contiguous"))?
        .to_vec();
    for (r, row) in pop.chunks(dim).enumerate() {
        if let Err(e) = sim.sim.params(row) {
            return Err(ParamsError::new_err(format!("row {r}: {e}")));
        }
    }
    Ok((pop, dim))
}

/// Every metric of each row of `population` on each contour, as an array
/// (rows, contours, len(METRIC_NAMES)) in `METRIC_NAMES` order (`diverged` as 0 or 1,
/// `diverged_at` NaN when the run did not diverge). The contour errors need
/// a trace and a projection per sample (about 4 times the run's cost):
/// computed with `contour=True`, NaN otherwise. Runs in parallel over rows
/// and contours on the reference loop; signals (Ctrl-C) are checked between
/// chunks of rows.
#[pyfunction]
#[pyo3(signature = (population, curves, sim, threads=None, contour=false))]
fn metrics_batch<'py>(
    py: Python<'py>,
    population: PyReadonlyArray2<'py, f64>,
    curves: Vec<PyRef<'py, PyCurve>>,
    sim: PyRef<'py, PySimulator>,
    threads: Option<usize>,
    contour: bool,
) -> Res<Bound<'py, numpy::PyArray3<f64>>> {
    use rayon::prelude::*;
    let (pop, dim) = population_rows(&population, &sim)?;
    let rows = pop.len() / dim;
    let cs = nonempty_curves(&curves)?;
    let pool = build_pool(threads)?;
    let s: &PySimulator = &sim;
    let scs = py.detach(|| s.scenarios_of(&cs)).map_err(to_py)?;
    let params: Vec<Params> = pop
        .chunks(dim)
        .map(|v| s.sim.params(v))
        .collect::<crate::Result<_>>()
        .map_err(to_py)?;
    let nm = crate::metrics::METRIC_NAMES.len();
    let mut out = Vec::with_capacity(rows * scs.len() * nm);
    for chunk in params.chunks(64) {
        let jobs: Vec<(&Params, &Scenario)> = chunk
            .iter()
            .flat_map(|p| scs.iter().map(move |sc| (p, sc)))
            .collect();
        let part = py
            .detach(|| {
                in_pool(&pool, || {
                    jobs.par_iter()
                        .map(|(p, sc)| {
                            let mut tr = Trace::default();
                            s.sim.run(p, sc, contour.then_some(&mut tr))
                        })
                        .collect::<crate::Result<Vec<Metrics>>>()
                })
            })
            .map_err(to_py)?;
        out.extend(part.iter().flat_map(metric_row));
        py.check_signals()?;
    }
    let arr = numpy::PyArray1::from_vec(py, out);
    arr.reshape([rows, scs.len(), nm])
        .map_err(|e| ConfigError::new_err(format!("metrics: {e}")))
}

/// A run's metrics as numbers in `METRIC_NAMES` order (`diverged` as 0 or
/// 1, `diverged_at` NaN when the run did not diverge).
fn metric_row(m: &Metrics) -> impl Iterator<Item = f64> {
    use crate::metrics::MetricValue::{Flag, Num, Time};
    m.named().into_iter().map(|(_, v)| match v {
        Num(x) => x,
        Flag(b) => f64::from(u8::from(b)),
        Time(t) => t.unwrap_or(f64::NAN),
    })
}

/// Every metric (without the contour errors) of `params` on each contour
/// on the plant set's members `start..stop` (the config's plant alone is
/// member 0 without a set), as an array (members, contours,
/// len(METRIC_NAMES)) as [`metrics_batch`] gives it; in parallel over
/// members and contours on the reference loop.
#[pyfunction]
#[pyo3(signature = (params, curves, sim, start, stop, threads=None))]
fn member_metrics<'py>(
    py: Python<'py>,
    params: PyReadonlyArray1<'py, f64>,
    curves: Vec<PyRef<'py, PyCurve>>,
    sim: PyRef<'py, PySimulator>,
    start: usize,
    stop: usize,
    threads: Option<usize>,
) -> Res<Bound<'py, numpy::PyArray3<f64>>> {
    let p = params_from(&sim.sim, slice1(&params, "params")?)?;
    let cs = nonempty_curves(&curves)?;
    let pool = build_pool(threads)?;
    let s: &PySimulator = &sim;
    let scs = py.detach(|| s.scenarios_of(&cs)).map_err(to_py)?;
    let ms = py
        .detach(|| in_pool(&pool, || s.sim.member_metrics(&p, &scs, start..stop)))
        .map_err(to_py)?;
    let nm = crate::metrics::METRIC_NAMES.len();
    let out: Vec<f64> = ms.iter().flat_map(metric_row).collect();
    numpy::PyArray1::from_vec(py, out)
        .reshape([stop - start, scs.len(), nm])
        .map_err(|e| ConfigError::new_err(format!("metrics: {e}")))
}

/// Why a run with per-axis RMS du `du_rms` (x, ym, ys; V per sample) and
/// saturation fraction `saturation` chatters, or None.
#[pyfunction]
fn chatter_reason(du_rms: [f64; 3], saturation: f64) -> Option<String> {
    crate::metrics::chatter_reason(du_rms, saturation)
}

/// The text of a file through the core's input layer (`input.rs`): a
/// regular file, at most the cap of its `kind` ("config": run files,
/// configs, checkpoints, parameters; "data": experiment CSVs), UTF-8 with a
/// byte-order mark dropped; refusals are `ConfigError`s naming `field`.
#[pyfunction]
fn read_input(py: Python<'_>, path: std::path::PathBuf, field: &str, kind: &str) -> Res<String> {
    let cap = match kind {
        "config" => crate::input::MAX_CONFIG_BYTES,
        "data" => crate::input::MAX_DATA_BYTES,
        other => {
            return Err(pyo3::exceptions::PyValueError::new_err(format!(
                "kind: \"config\" or \"data\", got {other:?}"
            )))
        }
    };
    py.detach(|| crate::input::read_text_capped(&path, field, cap))
        .map_err(to_py)
}

/// An exclusive lock on an output directory (`rundir::RunLock`: its
/// `.gantry-rs.lock` file), held until `release()`, the end of a `with`
/// block or the process's end, however it ends. Taking it while another
/// process holds it raises `ConfigError` naming `field`.
#[pyclass(module = "gantry_rs._core")]
struct OutputLock {
    lock: Option<crate::rundir::RunLock>,
}

#[pymethods]
impl OutputLock {
    #[new]
    #[pyo3(signature = (dir, field = "out"))]
    fn new(dir: std::path::PathBuf, field: &str) -> Res<Self> {
        let rd = crate::rundir::RunDir { path: dir };
        let lock = crate::rundir::RunLock::take_file(&rd, crate::rundir::OUTPUT_LOCK, field)
            .map_err(to_py)?;
        Ok(OutputLock { lock: Some(lock) })
    }

    /// Let the lock go (again: nothing).
    fn release(&mut self) {
        self.lock = None;
    }

    /// Whether it is still held.
    #[getter]
    fn held(&self) -> bool {
        self.lock.is_some()
    }

    fn __enter__(slf: PyRef<'_, Self>) -> PyRef<'_, Self> {
        slf
    }

    #[pyo3(signature = (*_args))]
    fn __exit__(&mut self, _args: &Bound<'_, pyo3::types::PyTuple>) -> bool {
        self.lock = None;
        false
    }
}

/// The columns `names` of a CSV file through the core's one CSV reader
/// (`input::read_csv_columns`; a name starting with `?` may be absent, and
/// is then `None`); `file` names the file's argument, `keys` the columns
/// in messages, `field` the argument that named them.
#[pyfunction]
fn read_csv_columns<'py>(
    py: Python<'py>,
    path: std::path::PathBuf,
    file: &str,
    names: Vec<String>,
    keys: Vec<String>,
    field: &str,
) -> Res<Vec<Option<Arr<'py>>>> {
    let n: Vec<&str> = names.iter().map(String::as_str).collect();
    let k: Vec<&str> = keys.iter().map(String::as_str).collect();
    let cols = py
        .detach(|| crate::input::read_csv_columns(&path, file, &n, &k, field))
        .map_err(to_py)?;
    Ok(cols
        .into_iter()
        .map(|c| c.map(|v| PyArray1::from_vec(py, v)))
        .collect())
}

/// Write `data` to `path` whole or not at all (`rundir::write_atomic`: a
/// temporary file beside it, fsync, rename; removed on failure): the one
/// atomic writer of every file the package writes.
#[pyfunction]
fn write_atomic(py: Python<'_>, path: std::path::PathBuf, data: &[u8]) -> Res<()> {
    py.detach(|| crate::rundir::write_atomic(&path, data))
        .map_err(|e| to_py(Error::io(&path, e)))
}

/// The identification's refusals of data it cannot use (`identify::check_length`
/// and `check_output`), for the Python fitter: `n` samples, output `y`.
#[pyfunction]
fn identification_data_check(n: usize, y: PyReadonlyArray1<'_, f64>, when: &str) -> Res<()> {
    crate::identify::check_length(n).map_err(to_py)?;
    crate::identify::check_output(slice1(&y, "y")?, when).map_err(to_py)
}

/// Open-loop ZOH response of `num/den` to the voltage sequence `u`, the
/// model realised as the simulator would (`realisation`: "modal" or
/// "companion").
#[pyfunction]
#[pyo3(signature = (num, den, ts, u, realisation = "modal"))]
fn open_loop<'py>(
    py: Python<'py>,
    num: Vec<f64>,
    den: Vec<f64>,
    ts: f64,
    u: PyReadonlyArray1<'py, f64>,
    realisation: &str,
) -> Res<Bound<'py, PyArray1<f64>>> {
    let choice = match realisation {
        "modal" => plant::RealisationChoice::Modal,
        "companion" => plant::RealisationChoice::Companion,
        other => {
            return Err(ConfigError::new_err(format!(
                "realisation: expected \"modal\" or \"companion\", got {other:?}"
            )))
        }
    };
    let tf = TransferFunction::new(num, den);
    let y = plant::open_loop(&tf, ts, choice, slice1(&u, "u")?).map_err(to_py)?;
    Ok(vec1(py, y))
}

/// Velocity gain of a model with one integrator (None otherwise).
#[pyfunction]
fn velocity_gain(num: Vec<f64>, den: Vec<f64>) -> Res<Option<f64>> {
    let tf = TransferFunction::new(num, den);
    tf.validate("tf").map_err(to_py)?;
    Ok(tf.velocity_gain())
}

fn frac_op(q: f64, integral: bool, cfg: &Config) -> Res<FracOp> {
    if integral {
        integral_op(q, cfg.integral_mode, &cfg.oustaloup, cfg.ts, "lambda").map_err(to_py)
    } else {
        FracOp::new(q, &cfg.oustaloup, cfg.ts, "q").map_err(to_py)
    }
}

/// Frequency response (re, im) of the operator: `s^q`, or `I^q` when
/// `integral`. `kind` is "continuous" (Oustaloup's fractional part only,
/// with exact integer part) or "discrete" (the implemented filter).
#[pyfunction]
#[pyo3(signature = (q, w, kind, sim=None, integral=false))]
fn frac_response<'py>(
    py: Python<'py>,
    q: f64,
    w: PyReadonlyArray1<'py, f64>,
    kind: &str,
    sim: Option<PyRef<'py, PySimulator>>,
    integral: bool,
) -> Res<(Arr<'py>, Arr<'py>)> {
    let sim = sim_or_default(sim.as_deref())?;
    let cfg = &sim.cfg;
    let op = frac_op(q, integral, cfg)?;
    let ws = slice1(&w, "w")?;
    let mut re = Vec::with_capacity(ws.len());
    let mut im = Vec::with_capacity(ws.len());
    for &x in ws {
        let h = match kind {
            "continuous" => {
                let jw = nalgebra::Complex::new(0.0, x);
                let mut h = cfg.oustaloup.continuous_response(op.frac, x);
                for _ in 0..op.int_order.max(0) {
                    h *= jw;
                }
                for _ in 0..(-op.int_order).max(0) {
                    h /= jw;
                }
                h
            }
            "discrete" => op.response(x),
            other => {
                return Err(ConfigError::new_err(format!(
                    "kind: must be 'continuous' or 'discrete', got {other:?}"
                )))
            }
        };
        re.push(h.re);
        im.push(h.im);
    }
    Ok((vec1(py, re), vec1(py, im)))
}

/// Run the discrete operator over a sequence (time domain).
#[pyfunction]
#[pyo3(signature = (q, x, sim=None, integral=false))]
fn frac_filter<'py>(
    py: Python<'py>,
    q: f64,
    x: PyReadonlyArray1<'py, f64>,
    sim: Option<PyRef<'py, PySimulator>>,
    integral: bool,
) -> Res<Bound<'py, PyArray1<f64>>> {
    let sim = sim_or_default(sim.as_deref())?;
    let op = frac_op(q, integral, &sim.cfg)?;
    let xs = slice1(&x, "x")?.to_vec();
    let y = py.detach(|| {
        let mut st = op.state();
        xs.iter().map(|&v| op.step(&mut st, v)).collect::<Vec<_>>()
    });
    Ok(vec1(py, y))
}

/// The form the operator runs: "parallel", "cascade", or "none" for an
/// integer order (no fractional part).
#[pyfunction]
#[pyo3(signature = (q, sim=None, integral=false))]
fn frac_form(q: f64, sim: Option<PyRef<'_, PySimulator>>, integral: bool) -> Res<&'static str> {
    let sim = sim_or_default(sim.as_deref())?;
    Ok(frac_op(q, integral, &sim.cfg)?.running_form())
}

/// Continuous Oustaloup zeros, poles and gain for `s^f`, |f| < 1.
#[pyfunction]
#[pyo3(signature = (f, sim=None))]
fn oustaloup_zpk(f: f64, sim: Option<PyRef<'_, PySimulator>>) -> Res<(Vec<f64>, Vec<f64>, f64)> {
    let sim = sim_or_default(sim.as_deref())?;
    let cfg = &sim.cfg;
    if !(f.is_finite() && f.abs() < 1.0) {
        return Err(ParamsError::new_err(format!(
            "f: must satisfy |f| < 1, got {f:?}"
        )));
    }
    Ok(cfg.oustaloup.zeros_poles(f))
}

/// Fuzzy controller output for arrays of (E, dE).
#[pyfunction]
#[pyo3(signature = (e, de, t_norm="min", aggregation="max", plain=false))]
fn fuzzy_eval<'py>(
    py: Python<'py>,
    e: PyReadonlyArray1<'py, f64>,
    de: PyReadonlyArray1<'py, f64>,
    t_norm: &str,
    aggregation: &str,
    plain: bool,
) -> Res<Bound<'py, PyArray1<f64>>> {
    let t = match t_norm {
        "min" => TNorm::Min,
        "product" => TNorm::Product,
        o => {
            return Err(ConfigError::new_err(format!(
                "fuzzy.t_norm: must be 'min' or 'product', got {o:?}"
            )))
        }
    };
    let a = match aggregation {
        "max" => Aggregation::Max,
        "sum" => Aggregation::Sum,
        o => {
            return Err(ConfigError::new_err(format!(
                "fuzzy.aggregation: must be 'max' or 'sum', got {o:?}"
            )))
        }
    };
    let (es, ds) = (slice1(&e, "e")?, slice1(&de, "de")?);
    if es.len() != ds.len() {
        return Err(ParamsError::new_err(format!(
            "de: length {} differs from e's {}",
            ds.len(),
            es.len()
        )));
    }
    let f = Fuzzy::new(FuzzyConfig {
        t_norm: t,
        aggregation: a,
    });
    let out = es
        .iter()
        .zip(ds)
        .map(|(&x, &y)| {
            if plain {
                f.eval_plain(x, y)
            } else {
                f.eval(x, y)
            }
        })
        .collect();
    Ok(vec1(py, out))
}

/// Parse a run file (SimConfig schema plus `[optimizer]`): (sim JSON,
/// optimizer section JSON), both resolved.
#[pyfunction]
fn run_config_from_toml(text: &str) -> Res<(String, String)> {
    let rc = crate::rundir::RunConfig::from_toml(text).map_err(to_py)?;
    let opt =
        serde_json::to_string(&rc.optimizer).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    Ok((rc.sim.to_json(), opt))
}

/// A Table 4 preset as `{name: value}` (names as in `Params.names()`).
#[pyfunction]
fn paper_preset(name: &str) -> Res<Vec<(String, f64)>> {
    let p = crate::presets::paper(name).map_err(to_py)?;
    Ok(p.to_vector()
        .into_iter()
        .enumerate()
        .map(|(i, v)| (controller::param_name(i), v))
        .collect())
}

/// Rule table: output label index of rule (i, j), a 5x5 array.
#[pyfunction]
fn rule_table<'py>(py: Python<'py>) -> Res<Bound<'py, PyArray2<i64>>> {
    let rows: Vec<Vec<i64>> = (0..5)
        .map(|i| (0..5).map(|j| crate::fuzzy::rule(i, j) as i64).collect())
        .collect();
    PyArray2::from_vec2(py, &rows).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

// ---------------------------------------------------------------- optimisers

use crate::optim::settings::{ALGORITHMS, PAPER_ALGORITHMS};
use crate::optim::{
    execute, Bounds, Budget, Evaluate, Flow, Observer, Problem, Record, Run, Scores, Settings,
    StopReason,
};
use crate::tuning::GantryProblem;

/// `[(name, description, population setting, default settings JSON)]` of
/// every algorithm.
#[pyfunction]
fn algorithm_defaults() -> Vec<(String, String, String, String)> {
    crate::optim::Algorithm::ALL
        .iter()
        .map(|&a| {
            (
                a.name().to_string(),
                a.description().to_string(),
                a.population_setting().to_string(),
                Settings::default_for(a).to_json(),
            )
        })
        .collect()
}

/// Validate settings; return the resolved JSON (defaults filled in).
#[pyfunction]
fn algorithm_settings(algorithm: &str, settings_json: &str) -> Res<String> {
    Ok(Settings::from_json(algorithm, settings_json)
        .map_err(to_py)?
        .to_json())
}

fn budget_from(
    iterations: Option<usize>,
    max_evaluations: Option<usize>,
    target: Option<f64>,
    time_limit: Option<f64>,
) -> Res<Budget> {
    Budget::new(iterations, max_evaluations, target, time_limit, "").map_err(to_py)
}

fn initial_from(initial: &Option<PyReadonlyArray2<'_, f64>>, dim: usize) -> Res<Option<Vec<f64>>> {
    match initial {
        None => Ok(None),
        Some(a) => {
            if a.shape()[1] != dim {
                return Err(ParamsError::new_err(format!(
                    "initial: expected shape (rows, {dim}), got {:?}",
                    a.shape()
                )));
            }
            Ok(Some(
                a.as_slice()
                    .map_err(|_| ParamsError::new_err("initial: array must be C-contiguous"))?
                    .to_vec(),
            ))
        }
    }
}

/// A fresh run of `settings` on `bounds`, from `initial` when given.
fn new_run(
    settings: &Settings,
    bounds: Bounds,
    seed: u64,
    budget: Budget,
    initial: &Option<PyReadonlyArray2<'_, f64>>,
) -> Res<Run> {
    let dim = bounds.dim();
    let init = initial_from(initial, dim)?;
    let opt = crate::optim::build(settings, bounds, budget.horizon(), seed, init.as_deref())
        .map_err(to_py)?;
    Ok(Run::new(opt, dim, budget))
}

fn stop_name(s: Option<StopReason>) -> &'static str {
    match s {
        Some(StopReason::Iterations) => "iterations",
        Some(StopReason::MaxEvaluations) => "max_evaluations",
        Some(StopReason::Target) => "target",
        Some(StopReason::TimeLimit) => "time_limit",
        Some(StopReason::Stopped) => "callback",
        None => "running",
    }
}

impl From<Error> for PyErr {
    fn from(e: Error) -> PyErr {
        to_py(e)
    }
}

/// The Python callback `(iteration, evaluations, best, best_x) -> bool | None`,
/// called on this thread once per iteration; a false result stops the run.
/// An exception it raises (a Ctrl-C that lands in it among them) interrupts
/// the run between iterations, so a checkpoint observer still writes it,
/// and is raised once the drive has ended.
struct Callback<'py> {
    py: Python<'py>,
    callback: Option<Bound<'py, PyAny>>,
    raised: Option<PyErr>,
}

impl Callback<'_> {
    fn call(&self, rec: &Record) -> Res<Flow> {
        let Some(cb) = &self.callback else {
            return Ok(Flow::Continue);
        };
        let r = cb.call1((
            rec.iteration,
            rec.evaluations,
            rec.best,
            vec1(self.py, rec.best_x.clone()),
        ))?;
        Ok(if !r.is_none() && !r.is_truthy()? {
            Flow::Stop
        } else {
            Flow::Continue
        })
    }
}

impl Observer<PyErr> for Callback<'_> {
    fn iteration(&mut self, _run: &Run, rec: &Record) -> Res<Flow> {
        self.call(rec).or_else(|e| {
            self.raised = Some(e);
            Ok(Flow::Interrupt)
        })
    }
}

/// Ctrl-C between iterations: the run is interrupted (a checkpoint observer
/// writes it) and the KeyboardInterrupt is raised once the drive has ended.
struct Signals<'py> {
    py: Python<'py>,
    raised: Option<PyErr>,
}

impl Observer<PyErr> for Signals<'_> {
    fn iteration(&mut self, _run: &Run, _rec: &Record) -> Res<Flow> {
        match self.py.check_signals() {
            Ok(()) => Ok(Flow::Continue),
            Err(e) => {
                self.raised = Some(e);
                Ok(Flow::Interrupt)
            }
        }
    }
}

/// The bindings' observers of a run: the Python callback, then Ctrl-C. An
/// exception from the callback or a Ctrl-C is raised by [`PyObservers::end`],
/// after every observer (a checkpoint's among them) has seen the interruption.
struct PyObservers<'py> {
    cb: Callback<'py>,
    sig: Signals<'py>,
}

impl<'py> PyObservers<'py> {
    fn new(py: Python<'py>, callback: Option<Bound<'py, PyAny>>) -> Self {
        PyObservers {
            cb: Callback {
                py,
                callback,
                raised: None,
            },
            sig: Signals { py, raised: None },
        }
    }

    fn list(&mut self) -> [&mut dyn Observer<PyErr>; 2] {
        [&mut self.cb, &mut self.sig]
    }

    fn end(self) -> Res<()> {
        match self.cb.raised.or(self.sig.raised) {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }
}

/// Drive `run` with the bindings' observers.
fn drive<'py>(
    py: Python<'py>,
    run: &mut Run,
    evaluate: &mut Evaluate<'_, PyErr>,
    callback: Option<Bound<'py, PyAny>>,
) -> Res<()> {
    let mut o = PyObservers::new(py, callback);
    execute(run, evaluate, &mut o.list())?;
    o.end()
}

fn run_result<'py>(
    py: Python<'py>,
    run: &Run,
    dim: usize,
    settings: &Settings,
) -> Res<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let (bx, bf) = run.best();
    d.set_item("best_x", vec1(py, bx))?;
    d.set_item("best", bf)?;
    d.set_item("evaluations", run.evaluations)?;
    d.set_item("iterations", run.iteration.saturating_sub(1))?;
    d.set_item("stop", stop_name(run.stop))?;
    d.set_item("schedule", run.optimizer().schedule())?;
    d.set_item("settings", settings.to_json())?;
    d.set_item("elapsed", run.elapsed().as_secs_f64())?;
    let h = &run.history;
    d.set_item(
        "h_iteration",
        h.iter().map(|r| r.iteration as i64).collect::<Vec<_>>(),
    )?;
    d.set_item(
        "h_evaluations",
        h.iter().map(|r| r.evaluations as i64).collect::<Vec<_>>(),
    )?;
    d.set_item("h_best", vec1(py, h.iter().map(|r| r.best).collect()))?;
    d.set_item("h_mean", vec1(py, h.iter().map(|r| r.mean).collect()))?;
    d.set_item("h_std", vec1(py, h.iter().map(|r| r.std).collect()))?;
    d.set_item(
        "h_abandoned",
        h.iter().map(|r| r.abandoned as i64).collect::<Vec<_>>(),
    )?;
    d.set_item(
        "h_abandoned_work",
        vec1(py, h.iter().map(|r| r.abandoned_work).collect()),
    )?;
    d.set_item("early_abandoning", run.early_abandoning())?;
    let flat: Vec<f64> = h.iter().flat_map(|r| r.best_x.iter().copied()).collect();
    d.set_item("h_best_x", vec1(py, flat))?;
    d.set_item("dim", dim)?;
    Ok(d)
}

/// Tune the gantry: the fitness of eq. 29 over `curves`, evaluated in
/// parallel with the GIL released.
#[pyfunction]
#[pyo3(signature = (algorithm, settings_json, curves, sim, iterations, seed, max_evaluations=None, target=None, time_limit=None, initial=None, callback=None, threads=None, early_abandoning=true))]
#[allow(clippy::too_many_arguments)]
fn tune_gantry<'py>(
    py: Python<'py>,
    algorithm: &str,
    settings_json: &str,
    curves: Vec<PyRef<'py, PyCurve>>,
    sim: PyRef<'py, PySimulator>,
    iterations: Option<usize>,
    seed: u64,
    max_evaluations: Option<usize>,
    target: Option<f64>,
    time_limit: Option<f64>,
    initial: Option<PyReadonlyArray2<'py, f64>>,
    callback: Option<Bound<'py, PyAny>>,
    threads: Option<usize>,
    early_abandoning: bool,
) -> Res<Bound<'py, PyDict>> {
    let settings = Settings::from_json(algorithm, settings_json).map_err(to_py)?;
    let budget = budget_from(iterations, max_evaluations, target, time_limit)?;
    let cs = nonempty_curves(&curves)?;
    let pool = build_pool(threads)?;
    let s: &PySimulator = &sim;
    let problem = py
        .detach(|| -> crate::Result<GantryProblem> {
            GantryProblem::from_simulator(s.sim.clone(), s.scenarios_of(&cs)?)
        })
        .map_err(to_py)?;
    let dim = problem.dim();
    let bounds = Bounds::new(problem.lower().to_vec(), problem.upper().to_vec()).map_err(to_py)?;
    let mut run = new_run(&settings, bounds, seed, budget, &initial)?;
    run.set_early_abandoning(early_abandoning);
    let mut eval = |pop: &[f64], limits: Option<&[f64]>| -> Res<Scores> {
        Ok(py.detach(|| in_pool(&pool, || problem.score(pop, limits))))
    };
    drive(py, &mut run, &mut eval, callback)?;
    run_result(py, &run, dim, &settings)
}

/// Tune into a run directory, as `gantry-tune tune` does: `optimizer_json`
/// is the run file's `[optimizer]` table; the run is checkpointed and can be
/// continued with [`resume_dir`].
#[pyfunction]
#[pyo3(signature = (sim, optimizer_json, out, callback=None, threads=None))]
fn tune_dir<'py>(
    py: Python<'py>,
    sim: PyRef<'py, PySimulator>,
    optimizer_json: &str,
    out: std::path::PathBuf,
    callback: Option<Bound<'py, PyAny>>,
    threads: Option<usize>,
) -> Res<Bound<'py, PyDict>> {
    let section: crate::rundir::OptimizerSection = serde_json::from_str(optimizer_json)
        .map_err(|e| ConfigError::new_err(format!("optimizer: {e}")))?;
    let rc = crate::rundir::RunConfig::resolve(sim.sim.cfg.clone(), section).map_err(to_py)?;
    let pool = build_pool(threads)?;
    let disk = py
        .detach(|| crate::rundir::DiskRun::create(rc, &out))
        .map_err(to_py)?;
    drive_disk(py, disk, callback, &pool)
}

/// Continue the run in `dir` from its checkpoint.
#[pyfunction]
#[pyo3(signature = (dir, callback=None, threads=None))]
fn resume_dir<'py>(
    py: Python<'py>,
    dir: std::path::PathBuf,
    callback: Option<Bound<'py, PyAny>>,
    threads: Option<usize>,
) -> Res<Bound<'py, PyDict>> {
    let pool = build_pool(threads)?;
    let disk = py
        .detach(|| crate::rundir::DiskRun::resume(&dir))
        .map_err(to_py)?;
    drive_disk(py, disk, callback, &pool)
}

fn drive_disk<'py>(
    py: Python<'py>,
    mut disk: crate::rundir::DiskRun,
    callback: Option<Bound<'py, PyAny>>,
    pool: &Option<rayon::ThreadPool>,
) -> Res<Bound<'py, PyDict>> {
    let mut o = PyObservers::new(py, callback);
    let mut eval = |p: &GantryProblem, pop: &[f64], limits: Option<&[f64]>| -> Res<Scores> {
        Ok(py.detach(|| in_pool(pool, || p.score(pop, limits))))
    };
    disk.drive(&mut eval, &mut o.list())?;
    o.end()?;
    let (run, config) = (&disk.run, &disk.config);
    let d = run_result(py, run, run.dim(), &config.settings)?;
    d.set_item("config_json", config.sim.to_json())?;
    d.set_item(
        "optimizer_json",
        serde_json::to_string(&config.optimizer)
            .map_err(|e| PyRuntimeError::new_err(e.to_string()))?,
    )?;
    Ok(d)
}

/// Minimise a Python objective `fn(population: (rows, dim) array) -> (rows,)`.
#[pyfunction]
#[pyo3(signature = (func, lower, upper, algorithm, settings_json, iterations, seed, max_evaluations=None, target=None, time_limit=None, initial=None, callback=None))]
#[allow(clippy::too_many_arguments)]
fn optimize_fn<'py>(
    py: Python<'py>,
    func: Bound<'py, PyAny>,
    lower: Vec<f64>,
    upper: Vec<f64>,
    algorithm: &str,
    settings_json: &str,
    iterations: Option<usize>,
    seed: u64,
    max_evaluations: Option<usize>,
    target: Option<f64>,
    time_limit: Option<f64>,
    initial: Option<PyReadonlyArray2<'py, f64>>,
    callback: Option<Bound<'py, PyAny>>,
) -> Res<Bound<'py, PyDict>> {
    let settings = Settings::from_json(algorithm, settings_json).map_err(to_py)?;
    let budget = budget_from(iterations, max_evaluations, target, time_limit)?;
    let bounds = Bounds::new(lower, upper).map_err(to_py)?;
    let dim = bounds.dim();
    let mut run = new_run(&settings, bounds, seed, budget, &initial)?;
    // A user objective is evaluated whole (the run passes no limits).
    let mut eval = |pop: &[f64], _limits: Option<&[f64]>| -> Res<Scores> {
        let rows = pop.len() / dim;
        let arr = PyArray1::from_slice(py, pop).reshape([rows, dim])?;
        let out = func.call1((arr,))?;
        let np = py.import("numpy")?;
        let a = np.call_method1("asarray", (out, "float64"))?;
        let shape: Vec<usize> = a.getattr("shape")?.extract()?;
        if shape != [rows] {
            return Err(PyValueError::new_err(format!(
                "fn: must return an array of shape ({rows},) for a population of shape ({rows}, {dim}), got shape {shape:?}"
            )));
        }
        let v: Vec<f64> = a.call_method0("tolist")?.extract()?;
        Ok(v.into())
    };
    drive(py, &mut run, &mut eval, callback)?;
    run_result(py, &run, dim, &settings)
}

/// The instruction set the fast loops run with on this CPU: "avx2" or
/// "baseline" (`GANTRY_RS_ISA=baseline` forces the baseline). Both give
/// the same results to the last bit; only the speed differs.
#[pyfunction]
fn simd_isa() -> &'static str {
    crate::sim::lanes::Isa::detect().name()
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
