//! gantry_rs: simulation and metaheuristic tuning of a fractional-order fuzzy
//! PID controlled, synchronized dual-drive gantry (Mao, Chen and Kao 2024).
//!
//! The crate is pure Rust; the Python bindings live in `python/` behind the
//! `python` feature.

#![allow(clippy::needless_range_loop)]

pub mod config;
pub mod contours;
pub mod controller;
pub mod error;
pub mod export;
pub mod fractional;
pub mod fuzzy;
pub mod identify;
pub mod input;
pub mod linear;
pub mod metrics;
pub mod nurbs;
pub mod objective;
pub mod optim;
pub mod plant;
pub mod plantset;
pub mod presets;
pub mod realism;
pub mod rundir;
pub mod select;
pub mod sim;
pub mod sync;
pub mod trajectory;
pub mod tuning;

#[cfg(feature = "cli")]
pub mod cli;
#[cfg(feature = "python")]
mod python;

pub use config::Config;
pub use controller::Params;
pub use error::{Error, ErrorKind, Result};
pub use metrics::Metrics;
pub use nurbs::Nurbs;
pub use sim::{Scenario, Simulator, Trace};
