//! The axis controllers and the tuned parameter vector.
//!
//! [`Law`] is the registry of controller laws an axis can run, each with the
//! gains it is tuned by ([`GainSpec`]: name, the optimiser's box, whether it
//! is a fractional order); [`Layout`] lays a law's gains out as the flat
//! vector (per axis, axes X, YM, YS; then `kc` when it is tuned). Everything
//! that names, counts or bounds parameters (the tuning problem, run files,
//! the bindings and through them Python, the CLI and the report) reads them
//! from here. FOFPID (the paper's eq. 13) is the paper's law; the three
//! baselines it is compared against (integer-order PID with a filtered
//! derivative, fractional-order PID, integer-order fuzzy PID) run on the
//! same axis structure ([`Fofpid`]), so every path (the reference loop, the
//! lane loop, the streaming controller, the export, the linearisation)
//! runs all four.

mod fofpid;

pub use fofpid::{
    AntiWindup, AntiWindupMethod, AxisGains, ControllerLanes, ControllerLanesState, Fofpid,
    FofpidState, FOFPID_GAINS, FOPID_GAINS, FUZZY_PID_GAINS, PID_GAINS,
};

use crate::config::{Axes, AxisScale, Config, ScaleBounds, MAX_LOG_SCALE, SCALE_NAMES};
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
    /// Must be at least 0 whatever the box (a filter time constant).
    pub non_negative: bool,
}

/// The controller laws an axis can run (`controller` in the config).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Law {
    /// Fractional-order fuzzy PID (paper eq. 13).
    #[default]
    Fofpid,
    /// Integer-order PID with a first-order filter on the derivative:
    /// `u = sat(u_scale (kp e / e_scale + ki I e / e_scale + kd D_f e /
    /// de_scale))`, `D_f = s / (1 + s Tf)`, `Tf = tf_samples ts`.
    Pid,
    /// Fractional-order PID without the fuzzy controller (the paper's
    /// operators): `u = sat(u_scale (kp e / e_scale + ki I^lambda e /
    /// e_scale + kd D^mu e / de_scale))`.
    Fopid,
    /// FOFPID with integer orders (`mu = lambda = 1`): the fuzzy PI + PD.
    FuzzyPid,
}

impl Law {
    /// Every law, in registry order.
    pub const ALL: [Law; 4] = [Law::Fofpid, Law::Pid, Law::Fopid, Law::FuzzyPid];

    pub fn name(self) -> &'static str {
        match self {
            Law::Fofpid => "fofpid",
            Law::Pid => "pid",
            Law::Fopid => "fopid",
            Law::FuzzyPid => "fuzzy-pid",
        }
    }

    /// The law spelt `name` (as [`Law::name`] gives it).
    pub fn from_name(name: &str) -> Result<Law> {
        Law::ALL
            .into_iter()
            .find(|l| l.name() == name)
            .ok_or_else(|| {
                let all: Vec<&str> = Law::ALL.iter().map(|l| l.name()).collect();
                Error::config(
                    "controller",
                    format!("unknown law {name:?}; valid: {}", all.join(", ")),
                )
            })
    }

    /// The gains of one axis, in vector order.
    pub fn gains(self) -> &'static [GainSpec] {
        match self {
            Law::Fofpid => &FOFPID_GAINS,
            Law::Pid => &PID_GAINS,
            Law::Fopid => &FOPID_GAINS,
            Law::FuzzyPid => &FUZZY_PID_GAINS,
        }
    }

    /// Whether the law runs the fuzzy controller.
    pub fn fuzzy(self) -> bool {
        matches!(self, Law::Fofpid | Law::FuzzyPid)
    }
}

/// Axis names, in vector order.
pub const AXIS_NAMES: [&str; 3] = ["x", "ym", "ys"];
/// FOFPID's gain names of one axis, in vector order.
pub const GAIN_NAMES: [&str; 6] = ["ke", "kde", "alpha", "beta", "mu", "lambda"];
/// The optimiser box of every FOFPID gain (paper Table 3).
pub const GAIN_BOUNDS: [f64; 2] = [FOFPID_GAINS[0].lower, FOFPID_GAINS[0].upper];

/// The flat parameter vector of a law: its gains for X, YM and YS, then the
/// cross-coupling gain `kc` when it is tuned, then the nine normalisation
/// scales in log10 (`x.log10_e_scale`, ..., `ys.log10_u_scale`) when they
/// are.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Layout {
    pub law: Law,
    /// `kc`'s box when `kc` is a parameter.
    pub kc: Option<[f64; 2]>,
    /// The scales' box (decades) when the scales are parameters.
    pub scales: Option<ScaleBounds>,
}

/// Entries the tuned scales add to the vector: three per axis.
pub const SCALE_ENTRIES: usize = 9;

/// A tuned scale from its vector entry (log10): every path that turns the
/// entry into a scale goes through here, so they agree to the bit.
pub fn scale_of_log(x: f64) -> f64 {
    10f64.powf(x)
}

impl Layout {
    /// The layout a config tunes: its `controller`'s gains (`tune_kc` adds
    /// `kc` in `kc_bounds`, `tune_scales` the scales in `scale_bounds`).
    pub fn of(cfg: &Config) -> Layout {
        Layout {
            law: cfg.controller,
            kc: cfg.tune_kc.then_some(cfg.kc_bounds),
            scales: cfg.tune_scales.then_some(cfg.scale_bounds),
        }
    }

    /// Gains per axis.
    pub fn per_axis(&self) -> usize {
        self.law.gains().len()
    }

    /// Entries of the vector.
    pub fn dim(&self) -> usize {
        3 * self.per_axis()
            + self.kc.is_some() as usize
            + SCALE_ENTRIES * self.scales.is_some() as usize
    }

    /// Name of entry `i`, e.g. `ym.kde`, `kc` or `x.log10_e_scale`.
    pub fn name(&self, i: usize) -> String {
        let n = self.per_axis();
        if i < 3 * n {
            return format!("{}.{}", AXIS_NAMES[i / n], self.law.gains()[i % n].name);
        }
        let j = i - 3 * n;
        if self.kc.is_some() && j == 0 {
            return "kc".to_string();
        }
        let k = j - self.kc.is_some() as usize;
        if self.scales.is_some() && k < SCALE_ENTRIES {
            format!("{}.log10_{}", AXIS_NAMES[k / 3], SCALE_NAMES[k % 3])
        } else {
            // Past the end: what a vector with kc would call it.
            "kc".to_string()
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
        if let Some(b) = self.scales {
            for _ in 0..3 {
                for [lo, hi] in b.per_axis() {
                    lower.push(lo);
                    upper.push(hi);
                }
            }
        }
        (lower, upper)
    }
}

/// The tuned parameters: each axis's gains of one law (X, YM, YS), the
/// cross-coupling gain `kc` when it is a parameter, and the normalisation
/// scales (log10, X, YM, YS, each `e_scale, de_scale, u_scale`) when they
/// are; without them the config's `axes` apply.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    pub law: Law,
    gains: [[f64; MAX_GAINS]; 3],
    pub kc: Option<f64>,
    pub log_scales: Option<[f64; SCALE_ENTRIES]>,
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
            scales: None,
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
                if spec.non_negative && q < 0.0 {
                    return Err(Error::params(
                        layout.name(a * per + g),
                        format!("must be at least 0, got {q:?}"),
                    ));
                }
                axis[g] = q;
            }
        }
        Ok(Params {
            law,
            gains,
            kc: v.get(n).copied(),
            log_scales: None,
        })
    }

    /// From a vector of `layout`: the law's gains [, kc] as
    /// [`Params::from_law_vector`] reads them, optionally followed by the
    /// nine log10 scales. A vector with them carries its own scales under
    /// any config (as a best.json does); one without them runs under the
    /// config's `axes`, with or without `tune_scales`.
    pub fn from_layout(layout: &Layout, v: &[f64]) -> Result<Params> {
        let n = 3 * layout.per_axis();
        let with_scales =
            matches!(v.len().checked_sub(SCALE_ENTRIES), Some(m) if m == n || m == n + 1);
        if !with_scales {
            if v.len() != n && v.len() != n + 1 {
                return Err(Error::params(
                    "params",
                    format!(
                        "need {n} values ({} with kc), or {} ({}) with the nine log10 scales, \
                         got {}",
                        n + 1,
                        n + SCALE_ENTRIES,
                        n + SCALE_ENTRIES + 1,
                        v.len()
                    ),
                ));
            }
            return Self::from_law_vector(layout.law, v);
        }
        let (head, tail) = v.split_at(v.len() - SCALE_ENTRIES);
        let mut p = Self::from_law_vector(layout.law, head)?;
        let named = Layout {
            law: layout.law,
            kc: p.kc.map(|_| [0.0, 0.0]),
            scales: Some(layout.scales.unwrap_or_default()),
        };
        let mut s = [0.0; SCALE_ENTRIES];
        for (k, (&x, out)) in tail.iter().zip(&mut s).enumerate() {
            if !(x.is_finite() && x.abs() <= MAX_LOG_SCALE) {
                return Err(Error::params(
                    named.name(head.len() + k),
                    format!(
                        "log10 of a scale must be finite and within +-{MAX_LOG_SCALE}, got {x:?}"
                    ),
                ));
            }
            *out = x;
        }
        p.log_scales = Some(s);
        Ok(p)
    }

    /// The tuned scales as scales (10^x), if they are parameters.
    pub fn scales(&self) -> Option<Axes> {
        self.log_scales.map(|s| {
            let axis = |a: usize| {
                AxisScale::from_array(std::array::from_fn(|k| scale_of_log(s[3 * a + k])))
            };
            Axes {
                x: axis(0),
                ym: axis(1),
                ys: axis(2),
            }
        })
    }

    /// The layout of this vector (its entries' names; the boxes are
    /// placeholders).
    pub fn layout(&self) -> Layout {
        Layout {
            law: self.law,
            kc: self.kc.map(|_| [0.0, 0.0]),
            scales: self.log_scales.map(|_| ScaleBounds::default()),
        }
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
            log_scales: None,
        }
    }

    /// Axis `a`'s gains (0: X, 1: YM, 2: YS), in the law's order.
    pub fn axis(&self, a: usize) -> &[f64] {
        &self.gains[a][..self.law.gains().len()]
    }

    /// The flat vector (then `kc` when it is set, then the log10 scales
    /// when they are).
    pub fn to_vector(&self) -> Vec<f64> {
        let mut v: Vec<f64> = (0..3).flat_map(|a| self.axis(a).to_vec()).collect();
        v.extend(self.kc);
        v.extend(self.log_scales.iter().flatten());
        v
    }
}

/// Name of vector entry `i` of the FOFPID vector, e.g. `ym.kde` or `kc`.
pub fn param_name(i: usize) -> String {
    Layout {
        law: Law::Fofpid,
        kc: Some([0.0, 0.0]),
        scales: None,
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
        Ok(AxisController::Fofpid(Fofpid::of_law(
            law, gains, scale, cfg, axis,
        )?))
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

    #[test]
    fn tuned_scales_follow_the_gains_and_kc() {
        let mut cfg = Config {
            tune_scales: true,
            ..Config::default()
        };
        let l = Layout::of(&cfg);
        assert_eq!(l.dim(), 27);
        assert_eq!(l.name(18), "x.log10_e_scale");
        assert_eq!(l.name(23), "ym.log10_u_scale");
        assert_eq!(l.name(26), "ys.log10_u_scale");
        let (lo, hi) = l.bounds();
        let b = ScaleBounds::default();
        assert_eq!((lo[18], hi[18]), (b.e_scale[0], b.e_scale[1]));
        assert_eq!((lo[25], hi[25]), (b.de_scale[0], b.de_scale[1]));
        cfg.tune_kc = true;
        let l = Layout::of(&cfg);
        assert_eq!(
            (l.dim(), l.name(18), l.name(19)),
            (28, "kc".into(), "x.log10_e_scale".into())
        );
        // Integer decades are exact powers of ten.
        let mut v = vec![1.0; 19];
        v.extend([2.0, 3.0, 1.0, 0.0, 5.0, -1.0, 4.0, 6.0, 2.0]);
        let p = Params::from_layout(&l, &v).unwrap();
        assert_eq!(p.kc, Some(1.0));
        let s = p.scales().unwrap();
        assert_eq!(
            (s.x.e_scale, s.x.de_scale, s.x.u_scale),
            (100.0, 1000.0, 10.0)
        );
        assert_eq!((s.ym.e_scale, s.ym.de_scale, s.ym.u_scale), (1.0, 1e5, 0.1));
        assert_eq!(
            (s.ys.e_scale, s.ys.de_scale, s.ys.u_scale),
            (1e4, 1e6, 100.0)
        );
        assert_eq!(p.to_vector(), v);
        assert_eq!(p.layout().names(), l.names());
        // Without the scales the config's apply; a vector of another length
        // is refused, naming both forms.
        let plain = Params::from_layout(&l, &v[..19]).unwrap();
        assert_eq!((plain.log_scales, plain.kc), (None, Some(1.0)));
        let e = Params::from_layout(&l, &v[..25]).unwrap_err();
        assert!(
            e.message.contains("or 27 (28) with the nine log10 scales"),
            "{e}"
        );
        // A vector with the scales carries them under any config.
        let plain_layout = Layout::of(&Config::default());
        assert_eq!(Params::from_layout(&plain_layout, &v).unwrap(), p);
        v[20] = f64::NAN;
        assert_eq!(
            Params::from_layout(&l, &v).unwrap_err().field,
            "x.log10_de_scale"
        );
        v[20] = 13.0;
        assert_eq!(
            Params::from_layout(&l, &v).unwrap_err().field,
            "x.log10_de_scale"
        );
    }

    #[test]
    fn scale_bounds_are_checked() {
        for (toml, field) in [
            (
                "tune_scales = true\n[scale_bounds]\ne_scale = [3.0, 1.0]\n",
                "scale_bounds.e_scale",
            ),
            (
                "[scale_bounds]\nu_scale = [-13.0, 1.0]\n",
                "scale_bounds.u_scale",
            ),
        ] {
            let e = Config::from_toml(toml).unwrap_err();
            assert_eq!(e.field, field, "{e}");
        }
        let c = Config::from_toml("tune_scales = true\n[scale_bounds]\nde_scale = [2.0, 7.0]\n")
            .unwrap();
        assert_eq!(c.scale_bounds.de_scale, [2.0, 7.0]);
        assert_eq!(c.scale_bounds.e_scale, ScaleBounds::default().e_scale);
        assert_eq!(c.dim(), 27);
    }
}
