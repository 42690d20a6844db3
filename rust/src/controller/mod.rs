//! The axis controllers and the tuned parameter vector.
//!
//! [`Law`] is the registry of controller laws an axis can run, each with the
//! gains it is tuned by ([`GainSpec`]: name, the optimiser's box, whether it
//! is a fractional order); [`Layout`] lays a law's gains out as the flat
//! vector (per axis, axes X, YM, YS; then `kc` when it is tuned). Everything
//! that names, counts or bounds parameters (the tuning problem, run files,
//! the bindings and through them Python, the CLI and the report) reads them
//! from here. FOFPID (the paper's eq. 13) is the first law.

mod fofpid;

pub use fofpid::{
    AxisGains, ControllerLanes, ControllerLanesState, Fofpid, FofpidState, FOFPID_GAINS,
};

use crate::config::{AxisScale, Config};
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

/// One gain of an axis law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GainSpec {
    pub name: &'static str,
    /// The optimiser's box.
    pub lower: f64,
    pub upper: f64,
    /// A fractional order: must lie in (-2, 2) whatever the box.
    pub order: bool,
}

/// The controller laws an axis can run (`controller` in the config).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Law {
    /// Fractional-order fuzzy PID (paper eq. 13).
    #[default]
    Fofpid,
}

impl Law {
    /// Every law, in registry order.
    pub const ALL: [Law; 1] = [Law::Fofpid];

    pub fn name(self) -> &'static str {
        match self {
            Law::Fofpid => "fofpid",
        }
    }

    /// The gains of one axis, in vector order.
    pub fn gains(self) -> &'static [GainSpec] {
        match self {
            Law::Fofpid => &FOFPID_GAINS,
        }
    }
}

/// Axis names, in vector order.
pub const AXIS_NAMES: [&str; 3] = ["x", "ym", "ys"];
/// FOFPID's gain names of one axis, in vector order.
pub const GAIN_NAMES: [&str; 6] = ["ke", "kde", "alpha", "beta", "mu", "lambda"];
/// The optimiser box of every FOFPID gain (paper Table 3).
pub const GAIN_BOUNDS: [f64; 2] = [FOFPID_GAINS[0].lower, FOFPID_GAINS[0].upper];

/// The flat parameter vector of a law: its gains for X, YM and YS, then the
/// cross-coupling gain `kc` when it is tuned.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Layout {
    pub law: Law,
    /// `kc`'s box when `kc` is a parameter.
    pub kc: Option<[f64; 2]>,
}

impl Layout {
    /// The layout a config tunes: its `controller`'s gains (`tune_kc` adds
    /// `kc` in `kc_bounds`).
    pub fn of(cfg: &Config) -> Layout {
        Layout {
            law: cfg.controller,
            kc: cfg.tune_kc.then_some(cfg.kc_bounds),
        }
    }

    /// Gains per axis.
    pub fn per_axis(&self) -> usize {
        self.law.gains().len()
    }

    /// Entries of the vector.
    pub fn dim(&self) -> usize {
        3 * self.per_axis() + self.kc.is_some() as usize
    }

    /// Name of entry `i`, e.g. `ym.kde` or `kc`.
    pub fn name(&self, i: usize) -> String {
        let n = self.per_axis();
        if i >= 3 * n {
            "kc".to_string()
        } else {
            format!("{}.{}", AXIS_NAMES[i / n], self.law.gains()[i % n].name)
        }
    }

    pub fn names(&self) -> Vec<String> {
        (0..self.dim()).map(|i| self.name(i)).collect()
    }

    /// The optimiser's box, `(lower, upper)`.
    pub fn bounds(&self) -> (Vec<f64>, Vec<f64>) {
        let g = self.law.gains();
        let mut lower: Vec<f64> = (0..3).flat_map(|_| g.iter().map(|s| s.lower)).collect();
        let mut upper: Vec<f64> = (0..3).flat_map(|_| g.iter().map(|s| s.upper)).collect();
        if let Some([lo, hi]) = self.kc {
            lower.push(lo);
            upper.push(hi);
        }
        (lower, upper)
    }
}

/// The tuned parameters: each axis's gains of one law (X, YM, YS), and the
/// cross-coupling gain `kc` when it is a parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    pub law: Law,
    gains: [[f64; MAX_GAINS]; 3],
    pub kc: Option<f64>,
}

/// Most gains a law has per axis.
pub const MAX_GAINS: usize = 8;

impl Params {
    /// FOFPID's vector `(Ke, Kde, alpha, beta, mu, lambda)` x (X, YM, YS)
    /// [, kc]: [`Params::from_law_vector`] with [`Law::Fofpid`].
    pub fn from_vector(v: &[f64]) -> Result<Params> {
        Self::from_law_vector(Law::Fofpid, v)
    }

    /// From the flat vector of `law` (its gains per axis, axes X, YM, YS,
    /// then `kc` if given). Checks the length, finiteness and the orders'
    /// range (-2, 2); the optimiser box is not enforced here.
    pub fn from_law_vector(law: Law, v: &[f64]) -> Result<Params> {
        let specs = law.gains();
        let per = specs.len();
        let n = 3 * per;
        if v.len() != n && v.len() != n + 1 {
            return Err(Error::params(
                "params",
                format!("need {n} values ({} with kc), got {}", n + 1, v.len()),
            ));
        }
        let layout = Layout {
            law,
            kc: Some([0.0, 0.0]),
        };
        for (i, x) in v.iter().enumerate() {
            if !x.is_finite() {
                return Err(Error::params(
                    layout.name(i),
                    format!("must be finite, got {x:?}"),
                ));
            }
        }
        let mut gains = [[0.0; MAX_GAINS]; 3];
        for (a, axis) in gains.iter_mut().enumerate() {
            for (g, spec) in specs.iter().enumerate() {
                let q = v[a * per + g];
                if spec.order && (q <= -2.0 || q >= 2.0) {
                    return Err(Error::params(
                        layout.name(a * per + g),
                        format!("fractional order must be inside (-2, 2), got {q:?}"),
                    ));
                }
                axis[g] = q;
            }
        }
        Ok(Params {
            law,
            gains,
            kc: v.get(n).copied(),
        })
    }

    /// FOFPID's gains by name.
    pub fn fofpid(axes: [AxisGains; 3], kc: Option<f64>) -> Params {
        let mut gains = [[0.0; MAX_GAINS]; 3];
        for (g, a) in gains.iter_mut().zip(&axes) {
            g[..6].copy_from_slice(&[a.ke, a.kde, a.alpha, a.beta, a.mu, a.lambda]);
        }
        Params {
            law: Law::Fofpid,
            gains,
            kc,
        }
    }

    /// Axis `a`'s gains (0: X, 1: YM, 2: YS), in the law's order.
    pub fn axis(&self, a: usize) -> &[f64] {
        &self.gains[a][..self.law.gains().len()]
    }

    /// The flat vector (with `kc` last when it is set).
    pub fn to_vector(&self) -> Vec<f64> {
        let mut v: Vec<f64> = (0..3).flat_map(|a| self.axis(a).to_vec()).collect();
        v.extend(self.kc);
        v
    }
}

/// Name of vector entry `i` of the FOFPID vector, e.g. `ym.kde` or `kc`.
pub fn param_name(i: usize) -> String {
    Layout {
        law: Law::Fofpid,
        kc: Some([0.0, 0.0]),
    }
    .name(i)
}

/// One axis's controller: the law's plain form. Adding a law is a variant
/// here and in [`AxisState`], with its arms.
#[derive(Debug, Clone)]
pub enum AxisController {
    Fofpid(Fofpid),
}

/// Running state of an [`AxisController`].
#[derive(Debug, Clone)]
pub enum AxisState {
    Fofpid(FofpidState),
}

impl AxisController {
    /// `law`'s controller from its gains in the law's order; `axis` names
    /// the fields in errors.
    pub fn new(
        law: Law,
        gains: &[f64],
        scale: AxisScale,
        cfg: &Config,
        axis: &str,
    ) -> Result<AxisController> {
        match law {
            Law::Fofpid => Ok(AxisController::Fofpid(Fofpid::new(
                &AxisGains::from_slice(gains),
                scale,
                cfg,
                axis,
            )?)),
        }
    }

    pub fn state(&self) -> AxisState {
        match self {
            AxisController::Fofpid(c) => AxisState::Fofpid(c.state()),
        }
    }

    /// One sample: controller input `e` -> saturated voltage.
    #[inline]
    pub fn step(&self, st: &mut AxisState, e: f64) -> f64 {
        match (self, st) {
            (AxisController::Fofpid(c), AxisState::Fofpid(s)) => c.step(s, e),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_names_counts_and_bounds() {
        let mut cfg = Config::default();
        let l = Layout::of(&cfg);
        assert_eq!(l.dim(), 18);
        assert_eq!(l.name(0), "x.ke");
        assert_eq!(l.name(11), "ym.lambda");
        assert_eq!(l.name(16), "ys.mu");
        let (lo, hi) = l.bounds();
        assert!(lo.iter().all(|&v| v == 0.1) && hi.iter().all(|&v| v == 1.9));
        cfg.tune_kc = true;
        cfg.kc_bounds = [-7.0, 3.0];
        let l = Layout::of(&cfg);
        assert_eq!((l.dim(), l.name(18), cfg.dim()), (19, "kc".to_string(), 19));
        let (lo, hi) = l.bounds();
        assert_eq!((lo[18], hi[18]), (-7.0, 3.0));
        // The vector's checks follow the same layout.
        assert!(Params::from_vector(&[1.0; 19]).is_ok());
        assert!(Params::from_vector(&[1.0; 17]).is_err());
        let mut v = vec![1.0; 18];
        v[11] = 2.0; // ym.lambda, a fractional order
        let e = Params::from_vector(&v).unwrap_err();
        assert_eq!(e.field, "ym.lambda");
    }
}
