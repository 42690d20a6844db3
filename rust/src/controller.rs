//! The FOFPID per axis (SPEC section 6, paper eq. 13) and the parameter
//! vector in the paper's section 4.1 order.

use crate::config::{AxisScale, Config};
use crate::error::{Error, Result};
use crate::fractional::{integral_op, FracOp, FracState};
use crate::fuzzy::Fuzzy;

/// Gain names of one axis, in vector order.
pub const GAIN_NAMES: [&str; 6] = ["ke", "kde", "alpha", "beta", "mu", "lambda"];
/// Axis names, in vector order.
pub const AXIS_NAMES: [&str; 3] = ["x", "ym", "ys"];
/// The optimiser box of every gain (paper Table 3).
pub const GAIN_BOUNDS: [f64; 2] = [0.1, 1.9];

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
        if v.len() != 18 && v.len() != 19 {
            return Err(Error::params(
                "params",
                format!("need 18 values (19 with kc), got {}", v.len()),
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
            for (g, name) in [(4, "mu"), (5, "lambda")] {
                let q = v[a * 6 + g];
                if q <= -2.0 || q >= 2.0 {
                    return Err(Error::params(
                        format!("{}.{name}", AXIS_NAMES[a]),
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

/// Name of vector entry `i`, e.g. `ym.kde` or `kc`.
pub fn param_name(i: usize) -> String {
    if i >= 18 {
        "kc".to_string()
    } else {
        format!("{}.{}", AXIS_NAMES[i / 6], GAIN_NAMES[i % 6])
    }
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
