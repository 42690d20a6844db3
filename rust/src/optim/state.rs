//! Checks of an optimiser's state restored from a checkpoint: a state that
//! does not fit the run (sizes, dimensions, fitness values no run can
//! produce) is refused with the field that is wrong, never trusted.

use super::{Bounds, Scored};
use crate::error::{Error, Result};

fn bad(field: &str, msg: String) -> Error {
    Error::config(format!("checkpoint.{field}"), msg)
}

/// `v` holds `rows` rows of `dim` finite values (any number of rows when
/// `rows` is `None`); returns the row count.
pub(crate) fn rows(field: &str, v: &[f64], dim: usize, rows: Option<usize>) -> Result<usize> {
    if dim == 0 || !v.len().is_multiple_of(dim) {
        return Err(bad(
            field,
            format!("{} values are not whole rows of {dim}", v.len()),
        ));
    }
    let n = v.len() / dim;
    if let Some(want) = rows.filter(|&w| w != n) {
        return Err(bad(field, format!("need {want} rows of {dim}, got {n}")));
    }
    if let Some(x) = v.iter().find(|x| !x.is_finite()) {
        return Err(bad(field, format!("values must be finite, got {x:?}")));
    }
    Ok(n)
}

/// `f` has `len` fitness values, each a number or +inf (unevaluated); NaN
/// and -inf are never recorded.
pub(crate) fn fitness(field: &str, f: &[f64], len: usize) -> Result<()> {
    if f.len() != len {
        return Err(bad(field, format!("need {len} values, got {}", f.len())));
    }
    if let Some(x) = f.iter().find(|x| x.is_nan() || **x == f64::NEG_INFINITY) {
        return Err(bad(
            field,
            format!("fitness must be a number or +inf, got {x:?}"),
        ));
    }
    Ok(())
}

/// A point of `dim` finite values and its fitness.
pub(crate) fn scored(field: &str, s: &Scored, dim: usize) -> Result<()> {
    rows(&format!("{field}.x"), &s.x, dim, Some(1))?;
    fitness(&format!("{field}.f"), &[s.f], 1)
}

/// The bounds' dimension is the run's.
pub(crate) fn dim(field: &str, got: usize, want: usize) -> Result<()> {
    if got != want {
        return Err(bad(field, format!("dimension {got}, the run's is {want}")));
    }
    Ok(())
}

/// Every row of `v` lies in the box `b` (the optimisers keep their points
/// there: each move is clamped, each new point drawn inside it).
pub(crate) fn inside(field: &str, v: &[f64], b: &Bounds) -> Result<()> {
    let dim = b.dim();
    for (k, x) in v.iter().enumerate() {
        let d = k % dim.max(1);
        if !(b.lower[d]..=b.upper[d]).contains(x) {
            return Err(bad(
                field,
                format!(
                    "entry {k} is {x}, outside the box [{}, {}] of dimension {d}",
                    b.lower[d], b.upper[d]
                ),
            ));
        }
    }
    Ok(())
}

/// Every value of `v` lies in `[lo, hi]` (a rate or a factor the optimiser
/// keeps in its range).
pub(crate) fn within(field: &str, v: &[f64], lo: f64, hi: f64) -> Result<()> {
    if let Some((k, x)) = v.iter().enumerate().find(|(_, x)| !(lo..=hi).contains(*x)) {
        return Err(bad(
            field,
            format!("entry {k} is {x}, outside [{lo}, {hi}]"),
        ));
    }
    Ok(())
}

/// No fitness an optimiser keeps is below its best: the best is the least
/// of everything it was told.
pub(crate) fn not_below(field: &str, f: &[f64], best: f64) -> Result<()> {
    if let Some((k, x)) = f.iter().enumerate().find(|(_, x)| **x < best) {
        return Err(bad(
            field,
            format!("entry {k} is {x}, below the best fitness {best} the optimiser keeps"),
        ));
    }
    Ok(())
}
