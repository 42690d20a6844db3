//! The simulator handle and what runs on it: simulation, fitness and
//! metric batches, the streaming controller, diagnostics, the export.

use super::*;

/// Most scenarios one simulator keeps (four paper contours in two variants
/// and a few of a user's own, with room to spare).
pub(crate) const SCENARIO_CACHE: usize = 64;

/// A validated config with its discretised plant, built once; Python's
/// `SimConfig` holds one. It keeps the scenarios (sampled references) of
/// the curves it has run, keyed by the curve's identity: a scenario is a
/// function of the config and the curve alone, and both are immutable, so a
/// kept scenario can never be stale.
#[pyclass(frozen, name = "Simulator", module = "gantry_rs._core")]
pub(crate) struct PySimulator {
    pub(crate) sim: Simulator,
    pub(crate) json: String,
    pub(crate) scenarios: ScenarioStore,
}

impl PySimulator {
    pub(crate) fn build(cfg: Config) -> crate::Result<PySimulator> {
        Ok(PySimulator {
            json: cfg.to_json(),
            sim: Simulator::new(&cfg)?,
            scenarios: ScenarioStore::new(SCENARIO_CACHE),
        })
    }

    /// The scenario of `curve` under this config, built on first use.
    pub(crate) fn scenario(&self, curve: &PyCurve, name: &str) -> crate::Result<Scenario> {
        self.scenarios.get(&curve.curve, name, &self.sim.cfg)
    }

    /// What a batch binding runs on: the scenarios of `curves` (at least
    /// one; sampled with the GIL released) and the pool for `threads`.
    pub(crate) fn prepare(
        &self,
        py: Python<'_>,
        curves: &[PyRef<'_, PyCurve>],
        threads: Option<usize>,
    ) -> Res<(Vec<Scenario>, Option<rayon::ThreadPool>)> {
        let cs = nonempty_curves(curves)?;
        let pool = build_pool(threads)?;
        let scs = py.detach(|| self.scenarios_of(&cs)).map_err(to_py)?;
        Ok((scs, pool))
    }

    pub(crate) fn scenarios_of(&self, curves: &[&PyCurve]) -> crate::Result<Vec<Scenario>> {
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
pub(crate) fn sim_or_default(sim: Option<&PySimulator>) -> Res<std::borrow::Cow<'_, Simulator>> {
    match sim {
        Some(s) => Ok(std::borrow::Cow::Borrowed(&s.sim)),
        None => Ok(std::borrow::Cow::Owned(
            Simulator::new(&Config::default()).map_err(to_py)?,
        )),
    }
}

/// The sampled reference of a curve under a config: (t, u, rx, ry, length).
#[pyfunction]
#[pyo3(signature = (curve, sim=None))]
#[allow(clippy::type_complexity)]
pub(crate) fn reference<'py>(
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
pub(crate) fn export_controller(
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
pub(crate) struct PyStream {
    pub(crate) s: crate::sim::stream::Stream,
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
pub(crate) fn diagnose<'py>(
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
pub(crate) fn perturbed_plants(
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
pub(crate) fn simulate<'py>(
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

/// Per-contour metrics (with contour errors) of one parameter vector.
#[pyfunction]
#[pyo3(signature = (params, curves, sim, threads=None))]
pub(crate) fn evaluate_contours<'py>(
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
pub(crate) fn fitness_batch<'py>(
    py: Python<'py>,
    population: PyReadonlyArray2<'py, f64>,
    curves: Vec<PyRef<'py, PyCurve>>,
    sim: PyRef<'py, PySimulator>,
    threads: Option<usize>,
) -> Res<Bound<'py, PyArray1<f64>>> {
    let (pop, dim) = population_rows(&population, &sim)?;
    let shape = [pop.len() / dim, dim];
    let s: &PySimulator = &sim;
    let (scs, pool) = s.prepare(py, &curves, threads)?;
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

/// Every metric of each row of `population` on each contour, as an array
/// (rows, contours, len(METRIC_NAMES)) in `METRIC_NAMES` order (`diverged` as 0 or 1,
/// `diverged_at` NaN when the run did not diverge). The contour errors need
/// a trace and a projection per sample (about 4 times the run's cost):
/// computed with `contour=True`, NaN otherwise. Runs in parallel over rows
/// and contours on the reference loop; signals (Ctrl-C) are checked between
/// chunks of rows.
#[pyfunction]
#[pyo3(signature = (population, curves, sim, threads=None, contour=false))]
pub(crate) fn metrics_batch<'py>(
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
    let s: &PySimulator = &sim;
    let (scs, pool) = s.prepare(py, &curves, threads)?;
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

/// Every metric (without the contour errors) of `params` on each contour
/// on the plant set's members `start..stop` (the config's plant alone is
/// member 0 without a set), as an array (members, contours,
/// len(METRIC_NAMES)) as [`metrics_batch`] gives it; in parallel over
/// members and contours on the reference loop.
#[pyfunction]
#[pyo3(signature = (params, curves, sim, start, stop, threads=None))]
pub(crate) fn member_metrics<'py>(
    py: Python<'py>,
    params: PyReadonlyArray1<'py, f64>,
    curves: Vec<PyRef<'py, PyCurve>>,
    sim: PyRef<'py, PySimulator>,
    start: usize,
    stop: usize,
    threads: Option<usize>,
) -> Res<Bound<'py, numpy::PyArray3<f64>>> {
    let p = params_from(&sim.sim, slice1(&params, "params")?)?;
    let s: &PySimulator = &sim;
    let (scs, pool) = s.prepare(py, &curves, threads)?;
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
pub(crate) fn chatter_reason(du_rms: [f64; 3], saturation: f64) -> Option<String> {
    crate::metrics::chatter_reason(du_rms, saturation)
}
