//! One error type for the whole crate. Every message names the field and the
//! offending value so that a user can fix the input without reading code.

use std::fmt;

/// Which part of the input an error is about; mapped to one Python
/// exception class each (`ConfigError`, `ContourError`, ...).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    Config,
    Contour,
    Params,
    Plant,
    /// A file could not be read or written (`field` is its path).
    Io,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Error {
    pub kind: ErrorKind,
    /// Dotted field name, e.g. `oustaloup.wh` or `axes.x.e_scale`.
    pub field: String,
    pub message: String,
}

impl Error {
    pub fn new(kind: ErrorKind, field: impl Into<String>, message: impl Into<String>) -> Self {
        Error {
            kind,
            field: field.into(),
            message: message.into(),
        }
    }
    pub fn config(field: impl Into<String>, message: impl Into<String>) -> Self {
        Self::new(ErrorKind::Config, field, message)
    }
    pub fn contour(field: impl Into<String>, message: impl Into<String>) -> Self {
        Self::new(ErrorKind::Contour, field, message)
    }
    pub fn params(field: impl Into<String>, message: impl Into<String>) -> Self {
        Self::new(ErrorKind::Params, field, message)
    }
    pub fn plant(field: impl Into<String>, message: impl Into<String>) -> Self {
        Self::new(ErrorKind::Plant, field, message)
    }
    /// Writing or reading `path` failed.
    pub fn io(path: &std::path::Path, e: std::io::Error) -> Self {
        Self::new(ErrorKind::Io, path.display().to_string(), e.to_string())
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.field.is_empty() {
            write!(f, "{}", self.message)
        } else {
            write!(f, "{}: {}", self.field, self.message)
        }
    }
}

impl std::error::Error for Error {}

pub type Result<T> = std::result::Result<T, Error>;

/// Check that `value` is finite and strictly positive.
pub(crate) fn check_positive(kind: ErrorKind, field: &str, value: f64) -> Result<()> {
    if !value.is_finite() || value <= 0.0 {
        return Err(Error::new(
            kind,
            field,
            format!("must be finite and > 0, got {value:?}"),
        ));
    }
    Ok(())
}

/// A parser's message without its " at line L column C" tail: said of a
/// one-line JSON document (a checkpoint), the position says nothing.
pub fn without_position(msg: impl std::fmt::Display) -> String {
    let mut m = msg.to_string();
    if let Some(at) = m.rfind(" at line ") {
        m.truncate(at);
    }
    m
}
