//! The curve handle (NURBS) and the paper's contour definitions.

use super::*;

/// A validated NURBS curve, immutable; Python's `Nurbs` holds one.
#[pyclass(frozen, name = "Curve", module = "gantry_rs._core")]
pub(crate) struct PyCurve {
    pub(crate) curve: Arc<Nurbs>,
    /// Built by the first `project` call and kept for the next ones.
    pub(crate) projector: std::sync::OnceLock<Projector>,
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

/// `(degree, points, knots, weights)` of a paper contour.
#[pyfunction]
pub(crate) fn contour_definition(name: &str, variant: &str) -> Res<CurveArg> {
    let v: Variant = crate::config::parse_name("variant", variant)
        .map_err(|e| ContourError::new_err(e.to_string()))?;
    let c = contours::contour(name, v).map_err(to_py)?;
    Ok((c.degree, c.points, c.knots, c.weights))
}
