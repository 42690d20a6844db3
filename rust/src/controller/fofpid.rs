//! FOFPID, the paper's axis law (eq. 13):
//! `E = sat(Ke e / e_scale)`, `dE = sat(Kde D^mu e / de_scale)`,
//! `c = FLC(E, dE)`, `u = sat(u_scale (alpha c + beta I^lambda c))`;
//! its plain form and its lane form. The loop multiplies by `Ke / e_scale`
//! and `Kde / de_scale`, computed once, instead of dividing every sample.

use super::{AxisController, GainSpec};
use crate::config::{AxisScale, Config};
use crate::error::Result;
use crate::fractional::{integral_op, FracLanes, FracLanesState, FracOp, FracState};
use crate::fuzzy::Fuzzy;
use crate::select::{choose, mask};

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

/// FOFPID's gains of one axis by name.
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

/// One axis's FOFPID (paper eq. 13), built from its gains and the config.
#[derive(Debug, Clone)]
pub struct Fofpid {
    pub ke: f64,
    pub kde: f64,
    pub alpha: f64,
    pub beta: f64,
    pub scale: AxisScale,
    /// `ke / e_scale` and `kde / de_scale`: the loop multiplies by them
    /// instead of dividing by the scales.
    pub ke_n: f64,
    pub kde_n: f64,
    pub u_max: f64,
    pub d_mu: FracOp,
    pub i_lambda: FracOp,
    pub flc: Fuzzy,
}

/// Running state of a [`Fofpid`].
#[derive(Debug, Clone)]
pub struct FofpidState {
    d: FracState,
    i: FracState,
}

impl Fofpid {
    pub fn new(g: &AxisGains, scale: AxisScale, cfg: &Config, axis: &str) -> Result<Self> {
        Ok(Fofpid {
            ke: g.ke,
            kde: g.kde,
            alpha: g.alpha,
            beta: g.beta,
            scale,
            ke_n: g.ke / scale.e_scale,
            kde_n: g.kde / scale.de_scale,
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

    pub fn state(&self) -> FofpidState {
        FofpidState {
            d: self.d_mu.state(),
            i: self.i_lambda.state(),
        }
    }

    /// One sample: controller input `e` -> saturated voltage.
    #[inline]
    pub fn step(&self, st: &mut FofpidState, e: f64) -> f64 {
        let de = self.d_mu.step(&mut st.d, e);
        let en = self.ke_n * e;
        let den = self.kde_n * de;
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

/// `L` independent FOFPID controllers in structure-of-arrays form: per
/// lane, [`Fofpid::step`] operation for operation. The lanes share the run's
/// fuzzy configuration and sample time.
#[derive(Debug, Clone, Copy)]
pub struct ControllerLanes<const L: usize> {
    ke_n: [f64; L],
    kde_n: [f64; L],
    alpha: [f64; L],
    beta: [f64; L],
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
    /// Whether `c` fits the lane form: a FOFPID whose operators have at most
    /// [`crate::fractional::MAX_LANE_SECTIONS`] sections each and run the
    /// form the config asked for (so that every lane group runs one form).
    pub fn accepts(c: &AxisController) -> bool {
        let limit = crate::fractional::MAX_LANE_SECTIONS;
        match c {
            AxisController::Fofpid(f) => [&f.d_mu, &f.i_lambda]
                .iter()
                .all(|op| op.sections.len() <= limit && !op.fell_back),
        }
    }

    /// `None` when an axis runs another law, or an operator does not fit the
    /// lane form (too many sections): the reference loop takes such runs.
    pub fn new(controllers: [&AxisController; L]) -> Option<ControllerLanes<L>> {
        let mut fofpid = Vec::with_capacity(L);
        for c in controllers {
            match c {
                AxisController::Fofpid(f) => fofpid.push(f),
            }
        }
        let axes: [&Fofpid; L] = fofpid.try_into().ok()?;
        Some(ControllerLanes {
            ke_n: axes.map(|a| a.ke_n),
            kde_n: axes.map(|a| a.kde_n),
            alpha: axes.map(|a| a.alpha),
            beta: axes.map(|a| a.beta),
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
            en[l] = self.ke_n[l] * e[l];
            den[l] = self.kde_n[l] * de[l];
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
    use crate::controller::{AxisState, Law};
    use crate::fractional::IntegralMode;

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
            .map(|g| AxisController::new(Law::Fofpid, g, cfg.axes.x, &cfg, "x").unwrap())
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
