//! The one per-sample step every closed loop shares (the order of one
//! sample: measure, errors, controller inputs, controllers, divergence
//! check, record, advance). The loops differ only in how they hold the plant
//! and the controllers (plain in the reference loop, lanes in the fast one);
//! what happens between them is written once, here.

use crate::config::{Config, Sync};
use crate::controller::{AxisController, Params};
use crate::error::Result;
use crate::realism::Realism;

/// The three axis controllers of one parameter vector and its coupling gain.
#[derive(Debug, Clone)]
pub struct Candidate {
    /// X, master, slave.
    pub axes: [AxisController; 3],
    /// The cross-coupling gain: the vector's 19th entry, else the config's.
    pub kc: f64,
}

impl Candidate {
    /// The controllers of `p` under `cfg`: `p`'s own scales when it has
    /// them, else the config's `axes`.
    pub fn new(cfg: &Config, p: &Params) -> Result<Candidate> {
        if p.law != cfg.controller {
            return Err(crate::error::Error::params(
                "params",
                format!(
                    "{} gains under a config whose controller is {:?}",
                    p.law.name(),
                    cfg.controller.name()
                ),
            ));
        }
        let s = p.scales().unwrap_or(cfg.axes);
        Ok(Candidate {
            axes: [
                AxisController::new(p.law, p.axis(0), s.x, cfg, "x")?,
                AxisController::new(p.law, p.axis(1), s.ym, cfg, "ym")?,
                AxisController::new(p.law, p.axis(2), s.ys, cfg, "ys")?,
            ],
            kc: p.kc.unwrap_or(cfg.kc),
        })
    }
}

/// Positions, errors and controller inputs at one sample.
#[derive(Debug, Clone, Copy, Default)]
pub struct Sample {
    pub x: f64,
    pub ym: f64,
    pub ys: f64,
    pub ex: f64,
    pub em: f64,
    pub es: f64,
    pub esync: f64,
    /// What the master's and the slave's controllers act on.
    pub in_m: f64,
    pub in_s: f64,
}

/// The carriages' positions: the start point plus the plant's deviations
/// `dev = (x, y_M, y_S)`.
#[inline(always)]
pub fn positions(start: [f64; 2], dev: [f64; 3]) -> [f64; 3] {
    [start[0] + dev[0], start[1] + dev[1], start[1] + dev[2]]
}

/// Measure and form the errors: positions are the start point plus the
/// plant's deviations `dev = (x, y_M, y_S)`; `e = r - y`, `e_sync = y_M - y_S`;
/// the sync architecture mixes the Y errors into the controllers' inputs.
#[inline(always)]
pub fn sample(sync: Sync, kc: f64, r: [f64; 2], start: [f64; 2], dev: [f64; 3]) -> Sample {
    sample_at(sync, kc, r, positions(start, dev))
}

/// [`sample`] from the measured positions `p = (x, y_M, y_S)`.
#[inline(always)]
pub fn sample_at(sync: Sync, kc: f64, r: [f64; 2], p: [f64; 3]) -> Sample {
    let [x, ym, ys] = p;
    let ex = r[0] - x;
    let em = r[1] - ym;
    let es = r[1] - ys;
    let esync = ym - ys;
    let (in_m, in_s) = sync.inputs(kc, em, es, esync);
    Sample {
        x,
        ym,
        ys,
        ex,
        em,
        es,
        esync,
        in_m,
        in_s,
    }
}

/// The positions the controllers see at sample `k`: the true positions
/// `p` through the encoders, with the scenario's noise when it has some.
#[inline(always)]
pub fn measured(real: &Realism, p: [f64; 3], noise: Option<&[Vec<f64>; 3]>, k: usize) -> [f64; 3] {
    std::array::from_fn(|a| real.measure(p[a], noise.map_or(0.0, |n| n[a][k])))
}

/// The divergence rule: some error beyond `abort` (or NaN), or a control
/// that is not finite. The run stops at this sample without recording it.
#[inline(always)]
pub fn diverged(abort: f64, s: &Sample, u: [f64; 3]) -> bool {
    // `&`, not `&&`: every test is cheap, and without short circuits the
    // lane loop's check needs no branch per lane.
    !((s.ex.abs() <= abort)
        & (s.em.abs() <= abort)
        & (s.es.abs() <= abort)
        & (s.esync.abs() <= abort)
        & u[0].is_finite()
        & u[1].is_finite()
        & u[2].is_finite())
}
