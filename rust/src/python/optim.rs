//! The optimisers: settings, budgets, the observers a run reports to,
//! tuning the gantry (in memory or in a run directory) and a Python
//! objective.

use super::*;

use crate::optim::{
    execute, Bounds, Budget, Evaluate, Flow, Observer, Problem, Record, Run, Scores, Settings,
    StopReason,
};
use crate::tuning::GantryProblem;

/// `[(name, description, population setting, default settings JSON)]` of
/// every algorithm.
#[pyfunction]
pub(crate) fn algorithm_defaults() -> Vec<(String, String, String, String)> {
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
pub(crate) fn algorithm_settings(algorithm: &str, settings_json: &str) -> Res<String> {
    Ok(Settings::from_json(algorithm, settings_json)
        .map_err(to_py)?
        .to_json())
}

pub(crate) fn budget_from(
    iterations: Option<usize>,
    max_evaluations: Option<usize>,
    target: Option<f64>,
    time_limit: Option<f64>,
) -> Res<Budget> {
    Budget::new(iterations, max_evaluations, target, time_limit, "").map_err(to_py)
}

pub(crate) fn initial_from(
    initial: &Option<PyReadonlyArray2<'_, f64>>,
    dim: usize,
) -> Res<Option<Vec<f64>>> {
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
pub(crate) fn new_run(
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

/// A fresh run of `algorithm` (its settings as JSON) on the box
/// `lower`..`upper` under the budget given, and its settings: how a Python
/// objective's run starts, whoever evaluates it.
#[allow(clippy::too_many_arguments)]
pub(crate) fn box_run(
    lower: &[f64],
    upper: &[f64],
    algorithm: &str,
    settings_json: &str,
    iterations: Option<usize>,
    seed: u64,
    max_evaluations: Option<usize>,
    target: Option<f64>,
    time_limit: Option<f64>,
    initial: &Option<PyReadonlyArray2<'_, f64>>,
) -> Res<(Run, Settings)> {
    let settings = Settings::from_json(algorithm, settings_json).map_err(to_py)?;
    let budget = budget_from(iterations, max_evaluations, target, time_limit)?;
    let bounds = Bounds::new(lower.to_vec(), upper.to_vec()).map_err(to_py)?;
    let run = new_run(&settings, bounds, seed, budget, initial)?;
    Ok((run, settings))
}

pub(crate) fn stop_name(s: Option<StopReason>) -> &'static str {
    s.map_or("running", StopReason::name)
}

/// The Python callback `(iteration, evaluations, best, best_x) -> bool | None`,
/// called on this thread once per iteration; a false result stops the run.
/// An exception it raises (a Ctrl-C that lands in it among them) interrupts
/// the run between iterations, so a checkpoint observer still writes it,
/// and is raised once the drive has ended.
pub(crate) struct Callback<'py> {
    pub(crate) py: Python<'py>,
    pub(crate) callback: Option<Bound<'py, PyAny>>,
    pub(crate) raised: Option<PyErr>,
}

impl Callback<'_> {
    pub(crate) fn call(&self, rec: &Record) -> Res<Flow> {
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
pub(crate) struct Signals<'py> {
    pub(crate) py: Python<'py>,
    pub(crate) raised: Option<PyErr>,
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
pub(crate) struct PyObservers<'py> {
    pub(crate) cb: Callback<'py>,
    pub(crate) sig: Signals<'py>,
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
pub(crate) fn drive<'py>(
    py: Python<'py>,
    run: &mut Run,
    evaluate: &mut Evaluate<'_, PyErr>,
    callback: Option<Bound<'py, PyAny>>,
) -> Res<()> {
    let mut o = PyObservers::new(py, callback);
    execute(run, evaluate, &mut o.list())?;
    o.end()
}

pub(crate) fn run_result<'py>(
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
pub(crate) fn tune_gantry<'py>(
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
pub(crate) fn tune_dir<'py>(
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
pub(crate) fn resume_dir<'py>(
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

pub(crate) fn drive_disk<'py>(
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
pub(crate) fn optimize_fn<'py>(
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
    let (mut run, settings) = box_run(
        &lower,
        &upper,
        algorithm,
        settings_json,
        iterations,
        seed,
        max_evaluations,
        target,
        time_limit,
        &initial,
    )?;
    let dim = run.dim();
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
pub(crate) fn simd_isa() -> &'static str {
    crate::sim::lanes::Isa::detect().name()
}
