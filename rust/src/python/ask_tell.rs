//! The ask/tell handle over [`Run`]: the caller evaluates each batch
//! itself (pycma's `CMAEvolutionStrategy` shape), one iteration per
//! `ask` and `tell`, with the run's budget, stop rules and history.

use super::{budget_from, new_run, run_result, stop_name, to_py, Res};
use crate::optim::{Bounds, Run, Settings};
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use serde::{Deserialize, Serialize};

/// A run driven by its caller. Asked twice before being told, it gives the
/// same batch (the optimiser moves on only when told).
#[pyclass(name = "AskTell", module = "gantry_rs._core")]
pub struct PyAskTell {
    state: State,
}

#[derive(Serialize, Deserialize)]
struct State {
    run: Run,
    settings: Settings,
    /// The batch asked and not yet told: its rows (row-major) and how
    /// many the budget lets be evaluated.
    pending: Option<(Vec<f64>, usize)>,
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
        let settings = Settings::from_json(algorithm, settings_json).map_err(to_py)?;
        let budget = budget_from(iterations, max_evaluations, target, time_limit)?;
        let bounds = Bounds::new(lower, upper).map_err(to_py)?;
        let run = new_run(&settings, bounds, seed, budget, &initial)?;
        Ok(PyAskTell {
            state: State {
                run,
                settings,
                pending: None,
            },
        })
    }

    /// The next batch to evaluate, (rows, dim): only the rows the budget
    /// still allows. Refused once the run has stopped.
    fn ask<'py>(&mut self, py: Python<'py>) -> Res<Bound<'py, numpy::PyArray2<f64>>> {
        let st = &mut self.state;
        if st.run.finished() {
            return Err(PyRuntimeError::new_err(format!(
                "ask: the run has stopped ({}); read its result",
                stop_name(st.run.stop)
            )));
        }
        let dim = st.run.dim();
        let (cand, allowed) = match &st.pending {
            Some(p) => p.clone(),
            None => {
                let p = st.run.ask();
                st.pending = Some(p.clone());
                p
            }
        };
        PyArray1::from_slice(py, &cand[..allowed * dim]).reshape([allowed, dim])
    }

    /// Tell the values of the last batch asked, in its order (NaN counts
    /// as +inf): one iteration.
    fn tell(&mut self, values: PyReadonlyArray1<'_, f64>) -> Res<()> {
        let st = &mut self.state;
        let Some((cand, allowed)) = st.pending.take() else {
            return Err(PyRuntimeError::new_err(
                "tell: nothing asked; call ask() first",
            ));
        };
        let v = values
            .as_slice()
            .map_err(|_| PyValueError::new_err("values: must be a contiguous 1-D array"))?;
        if v.len() != allowed {
            let n = v.len();
            st.pending = Some((cand, allowed));
            return Err(PyValueError::new_err(format!(
                "values: expected {allowed} (one per row asked), got {n}"
            )));
        }
        let rows = cand.len() / st.run.dim();
        st.run.tell(rows, v);
        Ok(())
    }

    /// The stop reason ("iterations", "max_evaluations", "target",
    /// "time_limit"), or "" while the run goes on.
    fn stop(&self) -> &'static str {
        match self.state.run.stop {
            None => "",
            s => stop_name(s),
        }
    }

    /// The run's result so far, as the optimisers' result dict.
    fn result<'py>(&self, py: Python<'py>) -> Res<Bound<'py, PyDict>> {
        let st = &self.state;
        run_result(py, &st.run, st.run.dim(), &st.settings)
    }

    /// The whole state as JSON (the optimiser's and the RNG's included,
    /// and a batch asked and not told), for [`PyAskTell::from_json`].
    fn to_json(&self) -> Res<String> {
        serde_json::to_string(&self.state).map_err(|e| PyRuntimeError::new_err(e.to_string()))
    }

    /// A handle from [`PyAskTell::to_json`]'s text: it goes on as the
    /// saved one would have.
    #[staticmethod]
    fn from_json(text: &str) -> Res<PyAskTell> {
        let state: State = serde_json::from_str(text)
            .map_err(|e| PyValueError::new_err(format!("state: not an AskTell state: {e}")))?;
        let bounds = state.run.optimizer().bounds().clone();
        state
            .run
            .check(&bounds, state.run.budget())
            .map_err(to_py)?;
        Ok(PyAskTell { state })
    }
}
