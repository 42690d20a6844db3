//! The axis controllers and the tuned parameter vector.
//!
//! [`Law`] is the registry of controller laws an axis can run, each with the
//! gains it is tuned by ([`GainSpec`]: name, the optimiser's box, whether it
//! is a fractional order); [`Layout`] lays a law's gains out as the flat
//! vector (per axis, axes X, YM, YS; then `kc` when it is tuned). Everything
//! that names, counts or bounds parameters (the tuning problem, run files,
//! the bindings and through them Python, the CLI and the report) reads them
//! from here. FOFPID (the paper's eq. 13) is the first law.

use crate::config::{AxisScale, Config};
use crate::error::{Error, Result};
use crate::fractional::{integral_op, FracLanes, FracLanesState, FracOp, FracState};
use crate::fuzzy::Fuzzy;
use crate::select::{choose, mask};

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

const fn gain(name: &'static str, order: bool) -> GainSpec {
    // Paper Table 3: every FOFPID gain in [0.1, 1.9].
    GainSpec {
        name,
        lower: 0.1,
        upper: 1.9,
        order,
    }
}

/// FOFPID's gains in vector order (paper section 4.1, step 2).
pub const FOFPID_GAINS: [GainSpec; 6] = [
    gain("ke", false),
    gain("kde", false),
    gain("alpha", false),
    gain("beta", false),
    gain("mu", true),
    gain("lambda", true),
];

/// The controller laws an axis can run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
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
    /// The layout a config tunes (`tune_kc` adds `kc` in `kc_bounds`).
    pub fn of(cfg: &Config) -> Layout {
        Layout {
            law: Law::Fofpid,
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

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisGains {
    pub ke: f64,
    pub kde: f64,
    pub alpha: f64,
    pub beta: f64,
    pub mu: f64,
    pub lambda: f64,
}

impl AxisGains {
    pub fn from_slice(v: &[f64]) -> AxisGains {
        AxisGains {
            ke: v[0],
            kde: v[1],
            alpha: v[2],
            beta: v[3],
            mu: v[4],
            lambda: v[5],
        }
    }
}

/// The 18 (or 19, with `kc`) tuned parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    pub axes: [AxisGains; 3],
    pub kc: Option<f64>,
}

impl Params {
    /// From the flat vector `(Ke, Kde, alpha, beta, mu, lambda)` x (X, YM, YS)
    /// [, kc]. Checks length and finiteness and the orders' range (-2, 2);
    /// the optimiser box is not enforced here.
    pub fn from_vector(v: &[f64]) -> Result<Params> {
        let n = 3 * FOFPID_GAINS.len();
        if v.len() != n && v.len() != n + 1 {
            return Err(Error::params(
                "params",
                format!("need {n} values ({} with kc), got {}", n + 1, v.len()),
            ));
        }
        for (i, x) in v.iter().enumerate() {
            if !x.is_finite() {
                return Err(Error::params(
                    param_name(i),
                    format!("must be finite, got {x}"),
                ));
            }
        }
        for a in 0..3 {
            for (g, spec) in FOFPID_GAINS.iter().enumerate().filter(|(_, s)| s.order) {
                let q = v[a * FOFPID_GAINS.len() + g];
                if q <= -2.0 || q >= 2.0 {
                    return Err(Error::params(
                        format!("{}.{}", AXIS_NAMES[a], spec.name),
                        format!("fractional order must be inside (-2, 2), got {q}"),
                    ));
                }
            }
        }
        Ok(Params {
            axes: [
                AxisGains::from_slice(&v[0..6]),
                AxisGains::from_slice(&v[6..12]),
                AxisGains::from_slice(&v[12..18]),
            ],
            kc: v.get(18).copied(),
        })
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

/// One axis' FOFPID, built from its gains and the config.
#[derive(Debug, Clone)]
pub struct AxisController {
    pub ke: f64,
    pub kde: f64,
    pub alpha: f64,
    pub beta: f64,
    pub scale: AxisScale,
    pub u_max: f64,
    pub d_mu: FracOp,
    pub i_lambda: FracOp,
    pub flc: Fuzzy,
}

#[derive(Debug, Clone)]
pub struct AxisState {
    d: FracState,
    i: FracState,
}

impl AxisController {
    pub fn new(g: &AxisGains, scale: AxisScale, cfg: &Config, axis: &str) -> Result<Self> {
        Ok(AxisController {
            ke: g.ke,
            kde: g.kde,
            alpha: g.alpha,
            beta: g.beta,
            scale,
            u_max: cfg.u_max,
            d_mu: FracOp::new(g.mu, &cfg.oustaloup, cfg.ts, &format!("{axis}.mu"))?,
            i_lambda: integral_op(
                g.lambda,
                cfg.integral_mode,
                &cfg.oustaloup,
                cfg.ts,
                &format!("{axis}.lambda"),
            )?,
            flc: Fuzzy::new(cfg.fuzzy),
        })
    }

    pub fn state(&self) -> AxisState {
        AxisState {
            d: self.d_mu.state(),
            i: self.i_lambda.state(),
        }
    }

    /// One sample: controller input `e` -> saturated voltage.
    #[inline]
    pub fn step(&self, st: &mut AxisState, e: f64) -> f64 {
        let de = self.d_mu.step(&mut st.d, e);
        let en = self.ke * e / self.scale.e_scale;
        let den = self.kde * de / self.scale.de_scale;
        let c = self.flc.eval(en, den);
        let ic = self.i_lambda.step(&mut st.i, c);
        let u = self.scale.u_scale * (self.alpha * c + self.beta * ic);
        // NaN passes through unclamped so divergence detection sees it.
        if u.is_nan() {
            u
        } else {
            u.clamp(-self.u_max, self.u_max)
        }
    }
}

// ------------------------------------------------------------ lane form

/// `L` independent axis controllers in structure-of-arrays form: per lane,
/// [`AxisController::step`] operation for operation. The lanes share the
/// run's fuzzy configuration and sample time.
#[derive(Debug, Clone, Copy)]
pub struct ControllerLanes<const L: usize> {
    ke: [f64; L],
    kde: [f64; L],
    alpha: [f64; L],
    beta: [f64; L],
    e_scale: [f64; L],
    de_scale: [f64; L],
    u_scale: [f64; L],
    u_max: [f64; L],
    d: FracLanes<L>,
    i: FracLanes<L>,
    flc: Fuzzy,
}

/// Running state of [`ControllerLanes`].
#[derive(Debug, Clone, Copy)]
pub struct ControllerLanesState<const L: usize> {
    d: FracLanesState<L>,
    i: FracLanesState<L>,
}

impl<const L: usize> ControllerLanesState<L> {
    pub const ZERO: Self = ControllerLanesState {
        d: FracLanesState::ZERO,
        i: FracLanesState::ZERO,
    };
}

impl<const L: usize> ControllerLanes<L> {
    /// `None` when an operator does not fit the lane form (too many sections).
    pub fn new(axes: [&AxisController; L]) -> Option<ControllerLanes<L>> {
        Some(ControllerLanes {
            ke: axes.map(|a| a.ke),
            kde: axes.map(|a| a.kde),
            alpha: axes.map(|a| a.alpha),
            beta: axes.map(|a| a.beta),
            e_scale: axes.map(|a| a.scale.e_scale),
            de_scale: axes.map(|a| a.scale.de_scale),
            u_scale: axes.map(|a| a.scale.u_scale),
            u_max: axes.map(|a| a.u_max),
            d: FracLanes::new(axes.map(|a| &a.d_mu))?,
            i: FracLanes::new(axes.map(|a| &a.i_lambda))?,
            flc: axes.first()?.flc,
        })
    }

    /// One sample of every lane; `branch_free` as in [`FracLanes::step`].
    #[inline(always)]
    pub fn step(
        &self,
        branch_free: bool,
        st: &mut ControllerLanesState<L>,
        e: [f64; L],
    ) -> [f64; L] {
        let de = self.d.step(branch_free, &mut st.d, e);
        let mut en = [0.0; L];
        let mut den = [0.0; L];
        for l in 0..L {
            en[l] = self.ke[l] * e[l] / self.e_scale[l];
            den[l] = self.kde[l] * de[l] / self.de_scale[l];
        }
        let c = self.flc.eval_lanes(&en, &den);
        let ic = self.i.step(branch_free, &mut st.i, c);
        let mut u = [0.0; L];
        for l in 0..L {
            let v = self.u_scale[l] * (self.alpha[l] * c[l] + self.beta[l] * ic[l]);
            // `clamp` as two choices; a NaN fails both comparisons and passes
            // through, as in the plain controller.
            let (lo, hi) = (-self.u_max[l], self.u_max[l]);
            let w = choose(branch_free, mask(v < lo), lo, v);
            u[l] = choose(branch_free, mask(w > hi), hi, w);
        }
        u
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fractional::IntegralMode;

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
        assert!(Params::from_vector(&vec![1.0; 19]).is_ok());
        assert!(Params::from_vector(&vec![1.0; 17]).is_err());
        let mut v = vec![1.0; 18];
        v[11] = 2.0; // ym.lambda, a fractional order
        let e = Params::from_vector(&v).unwrap_err();
        assert_eq!(e.field, "ym.lambda");
    }

    #[test]
    fn lanes_equal_the_plain_controller_bitwise() {
        let mut cfg = Config {
            u_max: 2.0,
            integral_mode: IntegralMode::ExactIntegrator,
            ..Config::default()
        };
        cfg.axes.x.e_scale = 30.0;
        let gains = [
            [1.2, 0.8, 1.1, 0.6, 0.55, 0.45],
            [0.4, 1.7, 1.9, 1.2, 1.6, 1.5],
            [1.9, 0.1, 0.3, 1.8, 1.0, 1.0],
        ];
        let ctl: Vec<AxisController> = gains
            .iter()
            .map(|g| AxisController::new(&AxisGains::from_slice(g), cfg.axes.x, &cfg, "x").unwrap())
            .collect();
        for branch_free in [false, true] {
            let lanes = ControllerLanes::new([&ctl[0], &ctl[1], &ctl[2]]).unwrap();
            let mut st = ControllerLanesState::ZERO;
            let mut plain: Vec<AxisState> = ctl.iter().map(|c| c.state()).collect();
            for k in 0..600 {
                // Errors large enough to saturate the output, a NaN once.
                let e: [f64; 3] = std::array::from_fn(|l| {
                    if k == 500 && l == 1 {
                        f64::NAN
                    } else {
                        80.0 * ((k * (l + 1)) as f64 * 0.02).sin()
                    }
                });
                let u = lanes.step(branch_free, &mut st, e);
                for l in 0..3 {
                    let want = ctl[l].step(&mut plain[l], e[l]);
                    assert_eq!(u[l].to_bits(), want.to_bits(), "k={k} lane {l}");
                }
            }
        }
    }
}
