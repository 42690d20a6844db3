//! The axis structure of every law (module docs of [`super`]): FOFPID, the
//! paper's law (eq. 13):
//! `E = sat(Ke e / e_scale)`, `dE = sat(Kde D^mu e / de_scale)`,
//! `c = FLC(E, dE)`, `u = sat(u_scale (alpha c + beta I^lambda c))`;
//! the integer-order fuzzy PID is the same with `mu = lambda = 1`; the
//! linear laws (PID, FOPID) put the sum `kp e / e_scale + kd D e / de_scale`
//! where the fuzzy controller was and integrate `ki e / e_scale`:
//! `u = sat(u_scale (kp e / e_scale + kd D e / de_scale + I(ki e / e_scale)))`.
//! Their plain form and their lane form. The loop multiplies by `Ke /
//! e_scale` and `Kde / de_scale`, computed once, instead of dividing every
//! sample.

use super::{AxisController, GainSpec, Law};
use crate::config::{AxisScale, Config};
use crate::error::Result;
use crate::fractional::{integral_op, FracLanes, FracLanesState, FracOp, FracState};
use crate::fuzzy::Fuzzy;
use crate::select::{choose, mask};
use serde::{Deserialize, Serialize};

/// Anti-windup of the integral path (the config's `[anti_windup]`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum AntiWindupMethod {
    /// None: the paper's law.
    #[default]
    None,
    /// Back-calculation: the previous sample's saturation excess
    /// `u_{k-1} - v_{k-1}` fed back into the integral's input, scaled so
    /// that the integral path's immediate response sheds `ts / T_t` of it
    /// per sample.
    BackCalculation,
}

/// Anti-windup settings: off by default.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AntiWindup {
    pub method: AntiWindupMethod,
    /// The back-calculation's tracking time `T_t` (s, at least `ts`): the
    /// integral path's immediate response sheds `ts / T_t` of the excess
    /// per sample.
    pub tracking_time: f64,
}

impl Default for AntiWindup {
    fn default() -> Self {
        AntiWindup {
            method: AntiWindupMethod::None,
            tracking_time: 0.01,
        }
    }
}

impl AntiWindup {
    pub fn is_on(&self) -> bool {
        self.method != AntiWindupMethod::None
    }

    /// Valid for sample time `ts`: `tracking_time` finite and at least
    /// `ts` (a faster one would shed more than the whole excess per sample).
    pub fn validate(&self, ts: f64) -> Result<()> {
        let t = self.tracking_time;
        if !t.is_finite() || t < ts {
            return Err(crate::error::Error::config(
                "anti_windup.tracking_time",
                format!("must be finite and at least ts = {ts:?} s, got {t:?}"),
            ));
        }
        Ok(())
    }
}

const fn gain(name: &'static str, order: bool) -> GainSpec {
    // Paper Table 3: every FOFPID gain in [0.1, 1.9].
    GainSpec {
        name,
        lower: 0.1,
        upper: 1.9,
        order,
        non_negative: false,
    }
}

/// A linear law's gain: `[0.1, 1.9]^2 / 2`, what the FOFPID's box reaches
/// on its linear part at the origin (an input factor times an output factor
/// times the fuzzy controller's slope there, 1/2 along each input), so that
/// the baselines and the FOFPID span the same linear gains.
const fn linear_gain(name: &'static str) -> GainSpec {
    GainSpec {
        name,
        lower: 0.005,
        upper: 1.805,
        order: false,
        non_negative: false,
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

/// The PID's gains in vector order: the derivative filter's time constant in
/// sample periods (`Tf / ts`), from nearly none to a corner at about
/// `1 / (2 pi 10 ts)`.
pub const PID_GAINS: [GainSpec; 4] = [
    linear_gain("kp"),
    linear_gain("ki"),
    linear_gain("kd"),
    GainSpec {
        name: "tf_samples",
        lower: 0.1,
        upper: 10.0,
        order: false,
        non_negative: true,
    },
];

/// The FOPID's gains in vector order (the orders' box as the FOFPID's).
pub const FOPID_GAINS: [GainSpec; 5] = [
    linear_gain("kp"),
    linear_gain("ki"),
    linear_gain("kd"),
    gain("mu", true),
    gain("lambda", true),
];

/// The integer-order fuzzy PID's gains in vector order.
pub const FUZZY_PID_GAINS: [GainSpec; 4] = [
    gain("ke", false),
    gain("kde", false),
    gain("alpha", false),
    gain("beta", false),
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

/// One axis's controller of any law (module docs), built from its gains and
/// the config. For the linear laws `ke_n`, `kde_n` and `ki_n` hold `kp /
/// e_scale`, `kd / de_scale` and `ki / e_scale`, and `alpha = beta = 1`.
#[derive(Debug, Clone)]
pub struct Fofpid {
    pub law: Law,
    /// The fuzzy controller runs (FOFPID, fuzzy PID); else the sum.
    pub fuzzy: bool,
    /// The linear laws' integral gain `ki / e_scale` (0 for the fuzzy ones).
    pub ki_n: f64,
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
    /// Back-calculation's coefficient `(ts / T_t) / (u_scale beta h0)`,
    /// `h0` the integral operator's response to a unit input at its first
    /// sample: the integral's input (`c`, or `ki_n e` for a linear law) is
    /// that plus `aw (u_{k-1} - v_{k-1})`; 0 without anti-windup.
    pub aw: f64,
}

/// Running state of a [`Fofpid`].
#[derive(Debug, Clone)]
pub struct FofpidState {
    d: FracState,
    i: FracState,
    /// The last sample's saturation excess `u - v` (V).
    excess: f64,
}

impl Fofpid {
    /// `law`'s controller from its gains in the law's order.
    pub fn of_law(law: Law, v: &[f64], scale: AxisScale, cfg: &Config, axis: &str) -> Result<Self> {
        match law {
            Law::Fofpid => Self::new(&AxisGains::from_slice(v), scale, cfg, axis),
            Law::FuzzyPid => {
                let g = AxisGains {
                    ke: v[0],
                    kde: v[1],
                    alpha: v[2],
                    beta: v[3],
                    mu: 1.0,
                    lambda: 1.0,
                };
                let mut f = Self::new(&g, scale, cfg, axis)?;
                f.law = law;
                Ok(f)
            }
            Law::Fopid => {
                let d = FracOp::new(v[3], &cfg.oustaloup, cfg.ts, &format!("{axis}.mu"))?;
                let i = integral_op(
                    v[4],
                    cfg.integral_mode,
                    &cfg.oustaloup,
                    cfg.ts,
                    &format!("{axis}.lambda"),
                )?;
                Self::linear(law, [v[0], v[1], v[2]], d, i, scale, cfg, axis)
            }
            Law::Pid => {
                let d = FracOp::filtered_derivative(v[3] * cfg.ts, &cfg.oustaloup, cfg.ts);
                let i = FracOp::new(-1.0, &cfg.oustaloup, cfg.ts, &format!("{axis}.ki"))?;
                Self::linear(law, [v[0], v[1], v[2]], d, i, scale, cfg, axis)
            }
        }
    }

    /// A linear law: gains `(kp, ki, kd)`, derivative `d`, integral `i`.
    fn linear(
        law: Law,
        [kp, ki, kd]: [f64; 3],
        d_mu: FracOp,
        i_lambda: FracOp,
        scale: AxisScale,
        cfg: &Config,
        axis: &str,
    ) -> Result<Self> {
        let aw = back_calculation(&i_lambda, scale.u_scale, 1.0, cfg, axis)?;
        Ok(Fofpid {
            law,
            fuzzy: false,
            ki_n: ki / scale.e_scale,
            ke: kp,
            kde: kd,
            alpha: 1.0,
            beta: 1.0,
            scale,
            ke_n: kp / scale.e_scale,
            kde_n: kd / scale.de_scale,
            u_max: cfg.u_max,
            d_mu,
            i_lambda,
            flc: Fuzzy::new(cfg.fuzzy),
            aw,
        })
    }

    pub fn new(g: &AxisGains, scale: AxisScale, cfg: &Config, axis: &str) -> Result<Self> {
        let i_lambda = integral_op(
            g.lambda,
            cfg.integral_mode,
            &cfg.oustaloup,
            cfg.ts,
            &format!("{axis}.lambda"),
        )?;
        let aw = back_calculation(&i_lambda, scale.u_scale, g.beta, cfg, axis)?;
        Ok(Fofpid {
            law: Law::Fofpid,
            fuzzy: true,
            ki_n: 0.0,
            ke: g.ke,
            kde: g.kde,
            alpha: g.alpha,
            beta: g.beta,
            scale,
            ke_n: g.ke / scale.e_scale,
            kde_n: g.kde / scale.de_scale,
            u_max: cfg.u_max,
            d_mu: FracOp::new(g.mu, &cfg.oustaloup, cfg.ts, &format!("{axis}.mu"))?,
            i_lambda,
            flc: Fuzzy::new(cfg.fuzzy),
            aw,
        })
    }
}

/// The back-calculation coefficient of an integral path `u_scale beta I`
/// ([`Fofpid::aw`]); 0 without anti-windup.
fn back_calculation(
    i_lambda: &FracOp,
    u_scale: f64,
    beta: f64,
    cfg: &Config,
    axis: &str,
) -> Result<f64> {
    Ok(if cfg.anti_windup.is_on() {
        let h0 = i_lambda.step(&mut i_lambda.state(), 1.0);
        let aw = (cfg.ts / cfg.anti_windup.tracking_time) / (u_scale * beta * h0);
        if !(aw.is_finite() && aw > 0.0) {
            return Err(crate::error::Error::config(
                "anti_windup",
                format!(
                    "{axis}: the integral's first-sample response {h0:?} gives no usable \
                         back-calculation gain"
                ),
            ));
        }
        aw
    } else {
        0.0
    })
}

impl Fofpid {
    pub fn state(&self) -> FofpidState {
        FofpidState {
            d: self.d_mu.state(),
            i: self.i_lambda.state(),
            excess: 0.0,
        }
    }

    /// One sample: controller input `e` -> saturated voltage.
    #[inline]
    pub fn step(&self, st: &mut FofpidState, e: f64) -> f64 {
        let de = self.d_mu.step(&mut st.d, e);
        let en = self.ke_n * e;
        let den = self.kde_n * de;
        let (c, ii) = if self.fuzzy {
            let c = self.flc.eval(en, den);
            (c, c)
        } else {
            (en + den, self.ki_n * e)
        };
        let ci = if self.aw != 0.0 {
            ii + self.aw * st.excess
        } else {
            ii
        };
        let ic = self.i_lambda.step(&mut st.i, ci);
        let v = self.scale.u_scale * (self.alpha * c + self.beta * ic);
        // NaN passes through unclamped so divergence detection sees it.
        if v.is_nan() {
            v
        } else {
            let u = v.clamp(-self.u_max, self.u_max);
            if self.aw != 0.0 {
                st.excess = u - v;
            }
            u
        }
    }
}

// ------------------------------------------------------------ lane form

/// `L` independent FOFPID controllers in structure-of-arrays form: per
/// lane, [`Fofpid::step`] operation for operation. The lanes share the run's
/// fuzzy configuration and sample time.
#[derive(Debug, Clone, Copy)]
pub struct ControllerLanes<const L: usize> {
    /// Every lane runs the fuzzy controller (else every lane the sum).
    fuzzy: bool,
    ki_n: [f64; L],
    ke_n: [f64; L],
    kde_n: [f64; L],
    alpha: [f64; L],
    beta: [f64; L],
    u_scale: [f64; L],
    u_max: [f64; L],
    aw: [f64; L],
    d: FracLanes<L>,
    i: FracLanes<L>,
    flc: Fuzzy,
}

/// Running state of [`ControllerLanes`].
#[derive(Debug, Clone, Copy)]
pub struct ControllerLanesState<const L: usize> {
    d: FracLanesState<L>,
    i: FracLanesState<L>,
    excess: [f64; L],
}

impl<const L: usize> ControllerLanesState<L> {
    pub const ZERO: Self = ControllerLanesState {
        d: FracLanesState::ZERO,
        i: FracLanesState::ZERO,
        excess: [0.0; L],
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

    /// `None` when the lanes do not all run the fuzzy controller or all the
    /// sum, or an operator does not fit the lane form (too many sections):
    /// the reference loop takes such runs.
    pub fn new(controllers: [&AxisController; L]) -> Option<ControllerLanes<L>> {
        let mut fofpid = Vec::with_capacity(L);
        for c in controllers {
            match c {
                AxisController::Fofpid(f) => fofpid.push(f),
            }
        }
        let axes: [&Fofpid; L] = fofpid.try_into().ok()?;
        let fuzzy = axes.first()?.fuzzy;
        if axes.iter().any(|a| a.fuzzy != fuzzy) {
            return None;
        }
        Some(ControllerLanes {
            fuzzy,
            ki_n: axes.map(|a| a.ki_n),
            ke_n: axes.map(|a| a.ke_n),
            kde_n: axes.map(|a| a.kde_n),
            alpha: axes.map(|a| a.alpha),
            beta: axes.map(|a| a.beta),
            u_scale: axes.map(|a| a.scale.u_scale),
            u_max: axes.map(|a| a.u_max),
            aw: axes.map(|a| a.aw),
            d: FracLanes::new(axes.map(|a| &a.d_mu))?,
            i: FracLanes::new(axes.map(|a| &a.i_lambda))?,
            flc: axes.first()?.flc,
        })
    }

    /// Whether some lane has anti-windup (its loop must then run
    /// [`ControllerLanes::step_with`] with `AW`).
    pub fn anti_windup(&self) -> bool {
        self.aw.iter().any(|&a| a != 0.0)
    }

    /// Whether the lanes run the fuzzy controller (their loop runs
    /// [`ControllerLanes::step_with`] with `FUZZY` so).
    pub fn fuzzy(&self) -> bool {
        self.fuzzy
    }

    /// One sample of every lane; `branch_free` as in [`FracLanes::step`].
    /// Without anti-windup (on no lane).
    #[inline(always)]
    pub fn step(
        &self,
        branch_free: bool,
        st: &mut ControllerLanesState<L>,
        e: [f64; L],
    ) -> [f64; L] {
        if self.fuzzy {
            self.step_with::<false, true>(branch_free, st, e)
        } else {
            self.step_with::<false, false>(branch_free, st, e)
        }
    }

    /// [`ControllerLanes::step`], with the back-calculation of each lane
    /// whose coefficient is not 0 when `AW`; `FUZZY` must be
    /// [`ControllerLanes::fuzzy`] (a constant, so that the fuzzy laws' loop
    /// has no branch for the linear ones: it cost a sixth of its speed).
    #[inline(always)]
    pub fn step_with<const AW: bool, const FUZZY: bool>(
        &self,
        branch_free: bool,
        st: &mut ControllerLanesState<L>,
        e: [f64; L],
    ) -> [f64; L] {
        debug_assert_eq!(FUZZY, self.fuzzy);
        let de = self.d.step(branch_free, &mut st.d, e);
        let mut en = [0.0; L];
        let mut den = [0.0; L];
        for l in 0..L {
            en[l] = self.ke_n[l] * e[l];
            den[l] = self.kde_n[l] * de[l];
        }
        // The integral's input `ci`: c itself, or a linear law's `ki_n e`.
        let mut c = en;
        let mut ci;
        if FUZZY {
            c = self.flc.eval_lanes(&en, &den);
            ci = c;
        } else {
            ci = [0.0; L];
            for l in 0..L {
                c[l] = en[l] + den[l];
                ci[l] = self.ki_n[l] * e[l];
            }
        }
        if AW {
            for l in 0..L {
                // A lane without anti-windup keeps its input itself (not
                // x + 0 y).
                let with = ci[l] + self.aw[l] * st.excess[l];
                ci[l] = choose(branch_free, mask(self.aw[l] != 0.0), with, ci[l]);
            }
        }
        let ic = self.i.step(branch_free, &mut st.i, ci);
        let mut u = [0.0; L];
        for l in 0..L {
            let v = self.u_scale[l] * (self.alpha[l] * c[l] + self.beta[l] * ic[l]);
            // `clamp` as two choices; a NaN fails both comparisons and passes
            // through, as in the plain controller.
            let (lo, hi) = (-self.u_max[l], self.u_max[l]);
            let w = choose(branch_free, mask(v < lo), lo, v);
            u[l] = choose(branch_free, mask(w > hi), hi, w);
            if AW {
                st.excess[l] = u[l] - v;
            }
        }
        u
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::controller::{AntiWindupMethod, AxisState, Law};
    use crate::fractional::IntegralMode;

    #[test]
    fn lanes_equal_the_plain_controller_bitwise() {
        for aw in [false, true] {
            let mut cfg = Config {
                u_max: 2.0,
                integral_mode: IntegralMode::ExactIntegrator,
                ..Config::default()
            };
            if aw {
                cfg.anti_windup.method = AntiWindupMethod::BackCalculation;
            }
            lanes_equal_plain(&cfg, aw);
        }
    }

    fn lanes_equal_plain(cfg: &Config, aw: bool) {
        let mut cfg = cfg.clone();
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
                let u = if aw {
                    lanes.step_with::<true, true>(branch_free, &mut st, e)
                } else {
                    lanes.step(branch_free, &mut st, e)
                };
                for l in 0..3 {
                    let want = ctl[l].step(&mut plain[l], e[l]);
                    assert_eq!(u[l].to_bits(), want.to_bits(), "k={k} lane {l}");
                }
            }
        }
    }

    /// Samples a controller spends at +u_max once its error turns negative
    /// after `hold` samples of a large positive error (of 20 000).
    fn recovery(cfg: &Config, hold: usize) -> usize {
        let c = AxisController::new(Law::Fofpid, &[1.0; 6], cfg.axes.x, cfg, "x").unwrap();
        let mut st = c.state();
        for _ in 0..hold {
            assert_eq!(c.step(&mut st, 500.0), cfg.u_max, "saturates");
        }
        (0..20_000)
            .filter(|_| c.step(&mut st, -100.0) == cfg.u_max)
            .count()
    }

    #[test]
    fn back_calculation_limits_the_windup_under_saturation() {
        let mut cfg = Config {
            u_max: 1.0,
            integral_mode: IntegralMode::ExactIntegrator,
            ..Config::default()
        };
        let plain = [recovery(&cfg, 1000), recovery(&cfg, 4000)];
        cfg.anti_windup.method = AntiWindupMethod::BackCalculation;
        let aw = [recovery(&cfg, 1000), recovery(&cfg, 4000)];
        // Without anti-windup the integral winds up with the time held (the
        // way back takes longer the longer it was held); with it the way
        // back is short and does not depend on the time held.
        assert!(plain[1] > plain[0] + 1000, "{plain:?}");
        assert!(
            aw[0] < plain[0] / 5 && aw[1] <= aw[0] + 2,
            "{aw:?} vs {plain:?}"
        );
    }
}
