//! The ask/tell handle over [`Run`]: the caller evaluates each batch
//! itself (pycma's `CMAEvolutionStrategy` shape), one iteration per
//! `ask` and `tell`, with the run's budget, stop rules and history.

use super::{box_run, run_result, stop_name, to_py, ParamsError, Res};
use crate::optim::{Run, StopReason};
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// A run driven by its caller. Asked twice before being told, it gives the
/// same batch (the optimiser moves on only when told).
///
/// Its saved state is the run's own checkpoint ([`Run::to_json`], checked
/// again by [`Run::from_json`] when restored): with a batch asked and not
/// told, the run as it was before that ask, whose next ask gives the same
/// batch (an optimiser's ask is a function of its state). Nothing of the
/// batch itself is stored, so nothing of it can be tampered with.
#[pyclass(name = "AskTell", module = "gantry_rs._core")]
pub struct PyAskTell {
    run: Run,
    /// The run before the batch asked and not told (its history left out:
    /// an ask leaves the history as it was), and that batch: its rows
    /// (row-major) and how many the budget lets be evaluated.
    pending: Option<(Run, Vec<f64>, usize)>,
}

#[pymethods]
impl PyAskTell {
    #[new]
    #[pyo3(signature = (lower, upper, algorithm, settings_json, iterations, seed, max_evaluations=None, target=None, time_limit=None, initial=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        lower: Vec<f64>,
        upper: Vec<f64>,
        algorithm: &str,
        settings_json: &str,
        iterations: Option<usize>,
        seed: u64,
        max_evaluations: Option<usize>,
        target: Option<f64>,
        time_limit: Option<f64>,
        initial: Option<PyReadonlyArray2<'_, f64>>,
    ) -> Res<PyAskTell> {
        let (run, _) = box_run(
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
        Ok(PyAskTell { run, pending: None })
    }

    /// The next batch to evaluate, (rows, dim): only the rows the budget
    /// still allows. Refused once the run has stopped.
    fn ask<'py>(&mut self, py: Python<'py>) -> Res<Bound<'py, numpy::PyArray2<f64>>> {
        if self.run.finished() {
            return Err(PyRuntimeError::new_err(format!(
                "ask: the run has stopped ({}); read its result",
                stop_name(self.run.stop)
            )));
        }
        let dim = self.run.dim();
        if self.pending.is_none() {
            let history = std::mem::take(&mut self.run.history);
            let before = self.run.clone();
            self.run.history = history;
            let (cand, allowed) = self.run.ask();
            self.pending = Some((before, cand, allowed));
        }
        let (_, cand, allowed) = self.pending.as_ref().expect("just set");
        PyArray1::from_slice(py, &cand[..allowed * dim]).reshape([*allowed, dim])
    }

    /// Tell the values of the last batch asked, in its order (NaN counts
    /// as +inf): one iteration.
    fn tell(&mut self, values: PyReadonlyArray1<'_, f64>) -> Res<()> {
        let Some((_, cand, allowed)) = &self.pending else {
            return Err(PyRuntimeError::new_err(
                "tell: nothing asked; call ask() first",
            ));
        };
        let v = values
            .as_slice()
            .map_err(|_| PyValueError::new_err("values: must be a contiguous 1-D array"))?;
        if v.len() != *allowed {
            return Err(ParamsError::new_err(format!(
                "values: expected {allowed} (one per row asked), got {}",
                v.len()
            )));
        }
        let rows = cand.len() / self.run.dim();
        self.run.tell(rows, v);
        self.pending = None;
        Ok(())
    }

    /// The stop reason ("iterations", "max_evaluations", "target",
    /// "time_limit"), or "" while the run goes on.
    fn stop(&self) -> &'static str {
        self.run.stop.map_or("", StopReason::name)
    }

    /// The run's result so far, as the optimisers' result dict.
    fn result<'py>(&self, py: Python<'py>) -> Res<Bound<'py, PyDict>> {
        let settings = self.run.optimizer().settings();
        run_result(py, &self.run, self.run.dim(), &settings)
    }

    /// The run's checkpoint ([`Run::to_json`]): with a batch asked and not
    /// told, the run before that ask.
    fn to_json(&self) -> String {
        match &self.pending {
            None => self.run.to_json(),
            Some((before, _, _)) => {
                let mut b = before.clone();
                b.history = self.run.history.clone();
                b.to_json()
            }
        }
    }

    /// A handle from [`PyAskTell::to_json`]'s text, checked as a checkpoint
    /// is: it goes on as the saved one would have (its first ask gives the
    /// batch asked and not told before the save).
    #[staticmethod]
    fn from_json(text: &str) -> Res<PyAskTell> {
        let run = Run::from_json(text).map_err(to_py)?;
        let bounds = run.optimizer().bounds().clone();
        run.check(&bounds, run.budget()).map_err(to_py)?;
        Ok(PyAskTell { run, pending: None })
    }
}
