//! Single operators for tests and figures: the fractional filters, the
//! fuzzy controller, open-loop responses.

use super::*;

/// The identification's refusals of data it cannot use (`identify::check_length`
/// and `check_output`), for the Python fitter: `n` samples, output `y`.
#[pyfunction]
pub(crate) fn identification_data_check(
    n: usize,
    y: PyReadonlyArray1<'_, f64>,
    when: &str,
) -> Res<()> {
    crate::identify::check_length(n).map_err(to_py)?;
    crate::identify::check_output(slice1(&y, "y")?, when).map_err(to_py)
}

/// Open-loop ZOH response of `num/den` to the voltage sequence `u`, the
/// model realised as the simulator would (`realisation`: "modal" or
/// "companion").
#[pyfunction]
#[pyo3(signature = (num, den, ts, u, realisation = "modal"))]
pub(crate) fn open_loop<'py>(
    py: Python<'py>,
    num: Vec<f64>,
    den: Vec<f64>,
    ts: f64,
    u: PyReadonlyArray1<'py, f64>,
    realisation: &str,
) -> Res<Bound<'py, PyArray1<f64>>> {
    let choice: plant::RealisationChoice =
        crate::config::parse_name("realisation", realisation).map_err(to_py)?;
    let tf = TransferFunction::new(num, den);
    let y = plant::open_loop(&tf, ts, choice, slice1(&u, "u")?).map_err(to_py)?;
    Ok(vec1(py, y))
}

/// Velocity gain of a model with one integrator (None otherwise).
#[pyfunction]
pub(crate) fn velocity_gain(num: Vec<f64>, den: Vec<f64>) -> Res<Option<f64>> {
    let tf = TransferFunction::new(num, den);
    tf.validate("tf").map_err(to_py)?;
    Ok(tf.velocity_gain())
}

pub(crate) fn frac_op(q: f64, integral: bool, cfg: &Config) -> Res<FracOp> {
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
pub(crate) fn frac_response<'py>(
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
pub(crate) fn frac_filter<'py>(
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
pub(crate) fn frac_form(
    q: f64,
    sim: Option<PyRef<'_, PySimulator>>,
    integral: bool,
) -> Res<&'static str> {
    let sim = sim_or_default(sim.as_deref())?;
    Ok(frac_op(q, integral, &sim.cfg)?.running_form())
}

/// Continuous Oustaloup zeros, poles and gain for `s^f`, |f| < 1.
#[pyfunction]
#[pyo3(signature = (f, sim=None))]
pub(crate) fn oustaloup_zpk(
    f: f64,
    sim: Option<PyRef<'_, PySimulator>>,
) -> Res<(Vec<f64>, Vec<f64>, f64)> {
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
pub(crate) fn fuzzy_eval<'py>(
    py: Python<'py>,
    e: PyReadonlyArray1<'py, f64>,
    de: PyReadonlyArray1<'py, f64>,
    t_norm: &str,
    aggregation: &str,
    plain: bool,
) -> Res<Bound<'py, PyArray1<f64>>> {
    let t: TNorm = crate::config::parse_name("fuzzy.t_norm", t_norm).map_err(to_py)?;
    let a: Aggregation =
        crate::config::parse_name("fuzzy.aggregation", aggregation).map_err(to_py)?;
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

/// Rule table: output label index of rule (i, j), a 5x5 array.
#[pyfunction]
pub(crate) fn rule_table<'py>(py: Python<'py>) -> Res<Bound<'py, PyArray2<i64>>> {
    let rows: Vec<Vec<i64>> = (0..5)
        .map(|i| (0..5).map(|j| crate::fuzzy::rule(i, j) as i64).collect())
        .collect();
    PyArray2::from_vec2(py, &rows).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

// ---------------------------------------------------------------- optimisers
