//! Conversions between Python and the core: arrays, metric dicts and
//! traces, thread pools, population checks.

use super::*;

/// A curve as `(degree, points, knots, weights)`.
pub(crate) type CurveArg = (usize, Vec<[f64; 2]>, Vec<f64>, Vec<f64>);

pub(crate) fn vec1<'py>(py: Python<'py>, v: Vec<f64>) -> Bound<'py, PyArray1<f64>> {
    PyArray1::from_vec(py, v)
}

pub(crate) fn slice1<'a>(a: &'a PyReadonlyArray1<'_, f64>, field: &str) -> Res<&'a [f64]> {
    a.as_slice()
        .map_err(|_| ParamsError::new_err(format!("{field}: array must be contiguous")))
}

pub(crate) fn metrics_dict<'py>(py: Python<'py>, m: &Metrics) -> Res<Bound<'py, PyDict>> {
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

pub(crate) fn trace_dict<'py>(py: Python<'py>, t: Trace) -> Res<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (name, col) in t.columns() {
        d.set_item(name, vec1(py, col.clone()))?;
    }
    Ok(d)
}

/// The parameters of `v` under the simulator's controller law.
pub(crate) fn params_from(sim: &Simulator, v: &[f64]) -> Res<Params> {
    sim.params(v).map_err(to_py)
}

/// The scales of tuned log10 entries (the core's conversion, so a config
/// built from them runs the same bits as the tuned vector).
#[pyfunction]
pub(crate) fn scales_from_log(v: Vec<f64>) -> Vec<f64> {
    v.into_iter().map(controller::scale_of_log).collect()
}

/// Most threads a call may start (as the binary's `--threads`).
pub(crate) const MAX_THREADS: usize = 1024;

pub(crate) fn build_pool(threads: Option<usize>) -> Res<Option<rayon::ThreadPool>> {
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

pub(crate) fn in_pool<T: Send>(
    pool: &Option<rayon::ThreadPool>,
    f: impl FnOnce() -> T + Send,
) -> T {
    match pool {
        Some(p) => p.install(f),
        None => f(),
    }
}

/// The rows of a population (rows, 18|19), each checked under the
/// simulator's law, and the row length.
/// The curves of a fitness call, at least one.
pub(crate) fn nonempty_curves<'a>(curves: &'a [PyRef<'_, PyCurve>]) -> Res<Vec<&'a PyCurve>> {
    if curves.is_empty() {
        return Err(ContourError::new_err("contours: need at least one contour"));
    }
    Ok(curves.iter().map(|c| &**c).collect())
}

pub(crate) fn population_rows(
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

/// A run's metrics as numbers in `METRIC_NAMES` order (`diverged` as 0 or
/// 1, `diverged_at` NaN when the run did not diverge).
pub(crate) fn metric_row(m: &Metrics) -> impl Iterator<Item = f64> {
    use crate::metrics::MetricValue::{Flag, Num, Time};
    m.named().into_iter().map(|(_, v)| match v {
        Num(x) => x,
        Flag(b) => f64::from(u8::from(b)),
        Time(t) => t.unwrap_or(f64::NAN),
    })
}
