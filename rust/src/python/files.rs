//! Config and run files, the input layer, locks and atomic writes, and
//! the command line.

use super::*;

/// The command line of `gantry-tune` (`gantry_rs::cli`) run in this
/// process, for `gantry-rs`'s subcommands that the binary has: `argv` with
/// the program's name first; returns the exit code. The command runs on
/// its own thread without the GIL; Ctrl-C here stops a tuning run after its
/// current iteration, its checkpoint written (exit code 130).
#[cfg(feature = "cli")]
#[pyfunction]
pub(crate) fn cli_main(py: Python<'_>, argv: Vec<String>) -> Res<i32> {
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
pub(crate) fn set_plant_table(
    path: std::path::PathBuf,
    model: &str,
    num: Vec<f64>,
    den: Vec<f64>,
) -> Res<()> {
    crate::rundir::set_plant_table(&path, model, &num, &den).map_err(to_py)
}

/// The named simulation conventions (`spec`, `paper`) as config JSON.
#[pyfunction]
pub(crate) fn conventions_json(name: &str) -> Res<String> {
    Ok(crate::presets::conventions(name).map_err(to_py)?.to_json())
}

/// Defaults of every config field, as JSON.
#[pyfunction]
pub(crate) fn default_config_json() -> String {
    Config::default().to_json()
}

#[pyfunction]
pub(crate) fn config_to_toml(json: &str) -> Res<String> {
    Ok(Config::from_json(json).map_err(to_py)?.to_toml())
}

/// How the paper's Table 4 is read under a config (`presets::table4_reading`).
#[pyfunction]
pub(crate) fn table4_reading(json: &str) -> Res<&'static str> {
    crate::presets::table4_reading(&Config::from_json(json).map_err(to_py)?).map_err(to_py)
}

#[pyfunction]
pub(crate) fn config_from_toml(text: &str) -> Res<String> {
    Ok(Config::from_toml(text).map_err(to_py)?.to_json())
}

/// The text of a file through the core's input layer (`input.rs`): a
/// regular file, at most the cap of its `kind` ("config": run files,
/// configs, checkpoints, parameters; "data": experiment CSVs), UTF-8 with a
/// byte-order mark dropped; refusals are `ConfigError`s naming `field`.
#[pyfunction]
pub(crate) fn read_input(
    py: Python<'_>,
    path: std::path::PathBuf,
    field: &str,
    kind: &str,
) -> Res<String> {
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
pub(crate) struct OutputLock {
    pub(crate) lock: Option<crate::rundir::RunLock>,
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
pub(crate) fn read_csv_columns<'py>(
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
pub(crate) fn write_atomic(py: Python<'_>, path: std::path::PathBuf, data: &[u8]) -> Res<()> {
    py.detach(|| crate::rundir::write_atomic(&path, data))
        .map_err(|e| to_py(Error::io(&path, e)))
}

/// Parse a run file (SimConfig schema plus `[optimizer]`): (sim JSON,
/// optimizer section JSON), both resolved.
#[pyfunction]
pub(crate) fn run_config_from_toml(text: &str) -> Res<(String, String)> {
    let rc = crate::rundir::RunConfig::from_toml(text).map_err(to_py)?;
    let opt =
        serde_json::to_string(&rc.optimizer).map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
    Ok((rc.sim.to_json(), opt))
}

/// A Table 4 preset as `{name: value}` (names as in `Params.names()`).
#[pyfunction]
pub(crate) fn paper_preset(name: &str) -> Res<Vec<(String, f64)>> {
    let p = crate::presets::paper(name).map_err(to_py)?;
    Ok(p.to_vector()
        .into_iter()
        .enumerate()
        .map(|(i, v)| (controller::param_name(i), v))
        .collect())
}
