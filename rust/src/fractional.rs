//! Fractional operators `s^q`, q in (-2, 2) (specification §4, paper eq. 17-18).
//!
//! `q = n + f` with `n = trunc(q)` and |f| < 1. The integer part is exact in
//! discrete time (backward difference for `s`, trapezoidal rule for `1/s`);
//! the fractional part is Oustaloup's recursive filter, its first-order
//! sections discretised one by one and run either in parallel (partial
//! fractions: one state per pole, all updated from the same input, the
//! default where well conditioned) or as their cascade (never as one
//! expanded polynomial).

use crate::error::{Error, Result};
use crate::select::{choose, mask};
use nalgebra::Complex;
use serde::{Deserialize, Serialize};

/// How each first-order Oustaloup section is discretised.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Bilinear transform, no prewarping.
    #[default]
    Tustin,
    /// Matched pole-zero, each section's gain matched at sqrt(wb wh).
    Matched,
    /// Zero-order-hold equivalent of each section.
    Zoh,
}

/// How the discretised sections are run (`[oustaloup] realisation`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Form {
    /// Partial fractions of the discretised filter: `y = D v + sum s_k`,
    /// `s_k+ = pi_k s_k + w_k v`; the cascade where that split is not well
    /// conditioned ([`MAX_PARALLEL_AMPLIFICATION`]).
    #[default]
    Parallel,
    /// The sections one after the other.
    Cascade,
}

impl Form {
    /// "parallel" or "cascade".
    pub fn name(self) -> &'static str {
        match self {
            Form::Parallel => "parallel",
            Form::Cascade => "cascade",
        }
    }
}

/// Oustaloup filter settings (`[oustaloup]` in the config).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OustaloupConfig {
    /// Lower band edge (rad/s).
    pub wb: f64,
    /// Upper band edge (rad/s); must be below pi/ts.
    pub wh: f64,
    /// Order: 2N+1 zero/pole pairs.
    pub n: usize,
    pub method: Method,
    /// The form asked for; an operator whose parallel split is not well
    /// conditioned runs its cascade ([`FracOp::form`] says which).
    pub realisation: Form,
}

impl Default for OustaloupConfig {
    fn default() -> Self {
        OustaloupConfig {
            wb: 1e-3,
            wh: 1e2,
            n: 3,
            method: Method::Tustin,
            realisation: Form::Parallel,
        }
    }
}

impl OustaloupConfig {
    pub fn validate(&self, ts: f64) -> Result<()> {
        for (name, v) in [("oustaloup.wb", self.wb), ("oustaloup.wh", self.wh)] {
            if !v.is_finite() || v <= 0.0 {
                return Err(Error::config(
                    name,
                    format!("must be finite and > 0, got {v:?}"),
                ));
            }
        }
        if self.wb >= self.wh {
            return Err(Error::config(
                "oustaloup.wb",
                format!(
                    "must be below oustaloup.wh ({:?}), got {:?}",
                    self.wh, self.wb
                ),
            ));
        }
        let nyq = std::f64::consts::PI / ts;
        if self.wh >= nyq {
            return Err(Error::config(
                "oustaloup.wh",
                format!(
                    "must be below the Nyquist frequency pi/ts = {nyq:?} rad/s, got {:?}",
                    self.wh
                ),
            ));
        }
        if self.n > 20 {
            return Err(Error::config(
                "oustaloup.n",
                format!("must be at most 20 (41 sections), got {}", self.n),
            ));
        }
        if !(self.wh / self.wb).is_finite() {
            return Err(Error::config(
                "oustaloup.wb",
                format!(
                    "the band wh / wb = {:?} / {:?} overflows double precision",
                    self.wh, self.wb
                ),
            ));
        }
        // The filters of every order share these poles and zeros; check that
        // the extremes and the middle of the fractional range discretise to
        // finite coefficients, so no candidate meets a NaN filter.
        for f in [-0.999, -0.5, 0.5, 0.999] {
            let op = FracOp::from_parts(f, 0, f, self, ts);
            let finite = op.gain.is_finite()
                && op
                    .sections
                    .iter()
                    .all(|s| s.b0.is_finite() && s.b1.is_finite() && s.a1.is_finite());
            if !finite {
                return Err(Error::config(
                    "oustaloup",
                    format!(
                        "the Oustaloup filter of s^{f} over [{:?}, {:?}] rad/s with the {:?} method \
                         discretises to non-finite coefficients",
                        self.wb,
                        self.wh,
                        self.method
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Continuous zeros `w'_k`, poles `w_k` and gain `K` of `s^f` (eq. 18).
    pub fn zeros_poles(&self, f: f64) -> (Vec<f64>, Vec<f64>, f64) {
        let n = self.n as i64;
        let m = (2 * n + 1) as f64;
        let ratio = self.wh / self.wb;
        let mut zeros = Vec::with_capacity((2 * n + 1) as usize);
        let mut poles = Vec::with_capacity((2 * n + 1) as usize);
        for k in -n..=n {
            let kk = (k + n) as f64;
            zeros.push(self.wb * ratio.powf((kk + 0.5 * (1.0 - f)) / m));
            poles.push(self.wb * ratio.powf((kk + 0.5 * (1.0 + f)) / m));
        }
        (zeros, poles, self.wh.powf(f))
    }

    /// Continuous frequency response of the Oustaloup approximation of `s^f`.
    pub fn continuous_response(&self, f: f64, w: f64) -> Complex<f64> {
        if f == 0.0 {
            return Complex::new(1.0, 0.0);
        }
        let (z, p, k) = self.zeros_poles(f);
        let jw = Complex::new(0.0, w);
        let mut h = Complex::new(k, 0.0);
        for (zk, pk) in z.iter().zip(&p) {
            h *= (jw + zk) / (jw + pk);
        }
        h
    }
}

/// One first-order section `y = b0 x + s`, `s+ = b1 x - a1 y`
/// (transposed direct form II of `(b0 + b1 z^-1) / (1 + a1 z^-1)`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Section {
    pub b0: f64,
    pub b1: f64,
    pub a1: f64,
}

impl Section {
    /// Discretise `(s + z) / (s + p)`.
    pub fn discretise(z: f64, p: f64, ts: f64, method: Method, w_match: f64) -> Section {
        match method {
            Method::Tustin => {
                let c = 2.0 / ts;
                let den = c + p;
                Section {
                    b0: (c + z) / den,
                    b1: (z - c) / den,
                    a1: (p - c) / den,
                }
            }
            Method::Matched => {
                let zd = (-z * ts).exp();
                let pd = (-p * ts).exp();
                let jw = Complex::new(0.0, w_match);
                let hc = ((jw + z) / (jw + p)).norm();
                let zinv = Complex::new(0.0, -w_match * ts).exp();
                let hd = ((Complex::new(1.0, 0.0) - zinv * zd)
                    / (Complex::new(1.0, 0.0) - zinv * pd))
                    .norm();
                let g = hc / hd;
                Section {
                    b0: g,
                    b1: -g * zd,
                    a1: -pd,
                }
            }
            Method::Zoh => {
                // (s+z)/(s+p) = 1 + (z-p)/(s+p): D = 1, A = -p, B = 1, C = z-p.
                let ad = (-p * ts).exp();
                let bd = -(-p * ts).exp_m1() / p;
                Section {
                    b0: 1.0,
                    b1: (z - p) * bd - ad,
                    a1: -ad,
                }
            }
        }
    }

    pub fn response(&self, w: f64, ts: f64) -> Complex<f64> {
        let zinv = Complex::new(0.0, -w * ts).exp();
        (zinv * self.b1 + self.b0) / (zinv * self.a1 + 1.0)
    }

    /// The discretised `(s + z) / (s + p)` as `b0 (1 - zeta q) / (1 - pi q)`
    /// (`q = z^-1`), returning `(b0, 1 - zeta, 1 - pi)`: the complements of
    /// the discrete zero and pole computed without cancellation (both lie
    /// near 1 for the band's slow corners), which the parallel form's
    /// residues need. The same filter as [`Section::discretise`].
    pub fn complements(z: f64, p: f64, ts: f64, method: Method, w_match: f64) -> (f64, f64, f64) {
        match method {
            Method::Tustin => {
                let c = 2.0 / ts;
                ((c + z) / (c + p), 2.0 * z / (c + z), 2.0 * p / (c + p))
            }
            Method::Matched => {
                let g = Section::discretise(z, p, ts, method, w_match).b0;
                (g, -(-z * ts).exp_m1(), -(-p * ts).exp_m1())
            }
            Method::Zoh => {
                // zeta = ad - (z - p) bd = 1 - (1 - ad) z / p.
                let delta = -(-p * ts).exp_m1();
                (1.0, delta * z / p, delta)
            }
        }
    }
}

/// A parallel split is kept only if its step response's terms add to at
/// most this many times its largest value (see [`Parallel::amplification`]).
pub const MAX_PARALLEL_AMPLIFICATION: f64 = 1e3;

/// The parallel form of a filter `G prod (1 - zeta_k q) / (1 - pi_k q)`:
/// `y = direct v + sum s_k`, then `s_k+ = pole_k s_k + weight_k v`. From the
/// partial fractions `H = D_inf + sum r_k / (1 - pi_k q)`, each term split
/// as `r_k + r_k pi_k q / (1 - pi_k q)`: `direct = H(q = 0) = G`, `weight_k =
/// r_k pi_k`, and `r_k pi_k = G (eps_k - delta_k) prod_{j != k} (eps_j -
/// delta_k) / (delta_j - delta_k)` in the complements `eps = 1 - zeta`,
/// `delta = 1 - pi` (differences of accurately known numbers).
#[derive(Debug, Clone, PartialEq)]
pub struct Parallel {
    pub direct: f64,
    pub pole: Vec<f64>,
    pub weight: Vec<f64>,
    /// `1 - pole`, for the conditioning measure.
    delta: Vec<f64>,
}

impl Parallel {
    /// From each section's `(b0, eps, delta)` and the filter's gain; `None`
    /// when two poles coincide or a coefficient is not finite.
    pub fn new(gain: f64, parts: &[(f64, f64, f64)]) -> Option<Parallel> {
        let direct = parts.iter().fold(gain, |g, &(b0, _, _)| g * b0);
        let mut weight = Vec::with_capacity(parts.len());
        for (k, &(_, eps_k, delta_k)) in parts.iter().enumerate() {
            let mut w = direct * (eps_k - delta_k);
            for (j, &(_, eps_j, delta_j)) in parts.iter().enumerate() {
                if j != k {
                    w *= (eps_j - delta_k) / (delta_j - delta_k);
                }
            }
            weight.push(w);
        }
        let delta: Vec<f64> = parts.iter().map(|&(_, _, d)| d).collect();
        let out = Parallel {
            direct,
            pole: delta.iter().map(|d| 1.0 - d).collect(),
            weight,
            delta,
        };
        let finite =
            out.direct.is_finite() && out.weight.iter().chain(&out.pole).all(|v| v.is_finite());
        finite.then_some(out)
    }

    /// How much the split amplifies rounding: under a unit step the output
    /// runs from `direct` to the DC gain `direct + sum weight_k / delta_k`,
    /// its terms' magnitudes to `|direct| + sum |weight_k / delta_k|`; their
    /// ratio to the larger end. Near 1 when the terms add (Oustaloup's
    /// interlaced zeros and poles give residues of one sign), large when they
    /// cancel.
    pub fn amplification(&self) -> f64 {
        let terms: Vec<f64> = self
            .weight
            .iter()
            .zip(&self.delta)
            .map(|(w, d)| w / d)
            .collect();
        let dc = terms.iter().fold(self.direct, |a, t| a + t);
        let sum = terms.iter().fold(self.direct.abs(), |a, t| a + t.abs());
        let a = sum / self.direct.abs().max(dc.abs());
        if a.is_finite() {
            a
        } else {
            f64::INFINITY
        }
    }
}

/// A discretised `s^q`: `int_order` exact integer stages (positive:
/// differentiators, negative: integrators), then the fractional part: the
/// gain and the sections, run as their cascade or in parallel (`form`).
#[derive(Debug, Clone, PartialEq)]
pub struct FracOp {
    pub q: f64,
    pub int_order: i32,
    pub frac: f64,
    pub gain: f64,
    pub sections: Vec<Section>,
    /// The parallel form, where the config asks for it and it is well
    /// conditioned (then `form` is [`Form::Parallel`]).
    pub parallel: Option<Parallel>,
    pub form: Form,
    /// The config asked for the parallel form and its split was not well
    /// conditioned, so the cascade runs (the lane loop leaves such operators
    /// to the reference loop).
    pub fell_back: bool,
    pub ts: f64,
    /// `1 / ts`: the backward difference multiplies by it.
    pub inv_ts: f64,
}

/// Maximum number of exact integer stages (`exact-integrator` mode with
/// lambda in (1, 2) needs two integrators).
pub const MAX_INT_STAGES: usize = 2;

impl FracOp {
    /// `s^q` with the split of specification §4 `n = trunc(q)`, `f = q - n`.
    pub fn new(q: f64, cfg: &OustaloupConfig, ts: f64, field: &str) -> Result<FracOp> {
        check_order(q, field)?;
        let n = q.trunc();
        Ok(Self::from_parts(q, n as i32, q - n, cfg, ts))
    }

    /// `s^n * s^f` with explicit integer part `n` (|n| <= 2) and |f| < 1.
    pub fn from_parts(q: f64, n: i32, f: f64, cfg: &OustaloupConfig, ts: f64) -> FracOp {
        let (gain, sections, parallel) = if f == 0.0 {
            (1.0, Vec::new(), None)
        } else {
            let (z, p, k) = cfg.zeros_poles(f);
            let w_match = (cfg.wb * cfg.wh).sqrt();
            let secs = z
                .iter()
                .zip(&p)
                .map(|(&zk, &pk)| Section::discretise(zk, pk, ts, cfg.method, w_match))
                .collect();
            let parallel = if cfg.realisation == Form::Parallel {
                let parts: Vec<(f64, f64, f64)> = z
                    .iter()
                    .zip(&p)
                    .map(|(&zk, &pk)| Section::complements(zk, pk, ts, cfg.method, w_match))
                    .collect();
                Parallel::new(k, &parts)
                    .filter(|par| par.amplification() <= MAX_PARALLEL_AMPLIFICATION)
            } else {
                None
            };
            (k, secs, parallel)
        };
        FracOp {
            q,
            int_order: n,
            frac: f,
            gain,
            sections,
            form: if parallel.is_some() {
                Form::Parallel
            } else {
                Form::Cascade
            },
            fell_back: parallel.is_none() && f != 0.0 && cfg.realisation == Form::Parallel,
            parallel,
            ts,
            inv_ts: 1.0 / ts,
        }
    }

    /// The PID's filtered derivative `s / (1 + s tf)` (`tf >= 0` s),
    /// discretised by the backward difference (implicit Euler, stable for
    /// every `tf`): `(1 - q) / ts` (the integer stage, no kick at the first
    /// sample) then the section `b0 / (1 - a q)`, `a = tf / (tf + ts)`, `b0
    /// = 1 - a = ts / (tf + ts)`, run in the form the config asks for (its
    /// parallel split has one term of the section's own sign: always well
    /// conditioned). Its `q` is 1 and its `frac` 0.
    pub fn filtered_derivative(tf: f64, cfg: &OustaloupConfig, ts: f64) -> FracOp {
        let b0 = ts / (tf + ts);
        let a = tf / (tf + ts);
        let parallel = if cfg.realisation == Form::Parallel {
            Parallel::new(1.0, &[(b0, 1.0, b0)])
        } else {
            None
        };
        FracOp {
            q: 1.0,
            int_order: 1,
            frac: 0.0,
            gain: 1.0,
            sections: vec![Section {
                b0,
                b1: 0.0,
                a1: -a,
            }],
            form: if parallel.is_some() {
                Form::Parallel
            } else {
                Form::Cascade
            },
            fell_back: false,
            parallel,
            ts,
            inv_ts: 1.0 / ts,
        }
    }

    /// Discrete frequency response at `w` rad/s (of the form that runs).
    pub fn response(&self, w: f64) -> Complex<f64> {
        let zinv = Complex::new(0.0, -w * self.ts).exp();
        let one = Complex::new(1.0, 0.0);
        let mut h = if let Some(par) = &self.parallel {
            // 1 - pi z^-1 with pi = 1 - delta, without cancellation at low
            // frequencies: (1 - cos th) + delta cos th + j (1 - delta) sin th.
            let th = w * self.ts;
            let (sin, cos) = th.sin_cos();
            let vers = 2.0 * (0.5 * th).sin().powi(2);
            par.delta
                .iter()
                .zip(&par.weight)
                .fold(Complex::new(par.direct, 0.0), |h, (d, wk)| {
                    h + zinv * *wk / Complex::new(vers + d * cos, (1.0 - d) * sin)
                })
        } else {
            self.sections
                .iter()
                .fold(Complex::new(self.gain, 0.0), |h, s| {
                    h * s.response(w, self.ts)
                })
        };
        let d = (one - zinv) / self.ts; // backward difference
        let i = (one + zinv) / (one - zinv) * (self.ts / 2.0); // trapezoid
        for _ in 0..self.int_order.max(0) {
            h *= d;
        }
        for _ in 0..(-self.int_order).max(0) {
            h *= i;
        }
        h
    }

    /// The form [`FracOp::step`] runs: "parallel", "cascade", or "none" for
    /// an integer order (no sections).
    pub fn running_form(&self) -> &'static str {
        if self.sections.is_empty() {
            "none"
        } else {
            self.form.name()
        }
    }

    pub fn state(&self) -> FracState {
        FracState {
            started: false,
            int_prev_in: [0.0; MAX_INT_STAGES],
            int_prev_out: [0.0; MAX_INT_STAGES],
            sec: vec![0.0; self.sections.len()],
        }
    }

    /// One sample: input `x_k`, returns `y_k`.
    #[inline]
    pub fn step(&self, st: &mut FracState, x: f64) -> f64 {
        let mut v = x;
        if self.int_order > 0 {
            for i in 0..self.int_order as usize {
                // x_{-1} = x_0: no derivative kick at k = 0.
                let prev = if st.started { st.int_prev_in[i] } else { v };
                st.int_prev_in[i] = v;
                v = (v - prev) * self.inv_ts;
            }
        } else if self.int_order < 0 {
            for i in 0..(-self.int_order) as usize {
                // Trapezoid with zero initial state (x_{-1} = 0, y_{-1} = 0).
                let y = st.int_prev_out[i] + 0.5 * self.ts * (v + st.int_prev_in[i]);
                st.int_prev_in[i] = v;
                st.int_prev_out[i] = y;
                v = y;
            }
        }
        st.started = true;
        if let Some(par) = &self.parallel {
            // The states hold the past inputs' share: the output needs this
            // input only through `direct`.
            let mut y = par.direct * v;
            for ((s, p), w) in st.sec.iter_mut().zip(&par.pole).zip(&par.weight) {
                y += *s;
                *s = p * *s + w * v;
            }
            v = y;
        } else if !self.sections.is_empty() {
            v *= self.gain;
            for (sec, s) in self.sections.iter().zip(st.sec.iter_mut()) {
                let y = sec.b0 * v + *s;
                *s = sec.b1 * v - sec.a1 * y;
                v = y;
            }
        }
        v
    }
}

impl FracOp {
    /// The operator as the linear system its [`FracOp::step`] runs after
    /// its first sample (the first sample's no-kick rule aside), read off
    /// the step itself: `(A, B, C, D)` row-major, `x' = A x + B v`,
    /// `y = C x + D v`, over the states the step keeps (the integer stages'
    /// last inputs, the integrators' last outputs, the sections).
    /// `st`'s values in [`FracOp::state_space`]'s state order.
    pub fn pack_state(&self, st: &FracState) -> Vec<f64> {
        let ni = self.int_order.unsigned_abs() as usize;
        let no = if self.int_order < 0 { ni } else { 0 };
        let mut v = st.int_prev_in[..ni].to_vec();
        v.extend_from_slice(&st.int_prev_out[..no]);
        v.extend_from_slice(&st.sec);
        v
    }

    pub fn state_space(&self) -> (usize, Vec<f64>, Vec<f64>, Vec<f64>, f64) {
        let ni = self.int_order.unsigned_abs() as usize;
        let no = if self.int_order < 0 { ni } else { 0 };
        let n = ni + no + self.sections.len();
        let pack = |st: &FracState| self.pack_state(st);
        let unpack = |v: &[f64]| -> FracState {
            let mut st = self.state();
            st.started = true;
            st.int_prev_in[..ni].copy_from_slice(&v[..ni]);
            st.int_prev_out[..no].copy_from_slice(&v[ni..ni + no]);
            st.sec.copy_from_slice(&v[ni + no..]);
            st
        };
        let (mut a, mut c) = (vec![0.0; n * n], vec![0.0; n]);
        for j in 0..n {
            let mut e = vec![0.0; n];
            e[j] = 1.0;
            let mut st = unpack(&e);
            c[j] = self.step(&mut st, 0.0);
            for (i, x) in pack(&st).into_iter().enumerate() {
                a[i * n + j] = x;
            }
        }
        let mut st = unpack(&vec![0.0; n]);
        let d = self.step(&mut st, 1.0);
        (n, a, pack(&st), c, d)
    }
}

/// Running state of a [`FracOp`]; all filter states start at zero.
#[derive(Debug, Clone, PartialEq)]
pub struct FracState {
    started: bool,
    int_prev_in: [f64; MAX_INT_STAGES],
    int_prev_out: [f64; MAX_INT_STAGES],
    sec: Vec<f64>,
}

pub fn check_order(q: f64, field: &str) -> Result<()> {
    if !q.is_finite() || q <= -2.0 || q >= 2.0 {
        return Err(Error::params(
            field,
            format!("fractional order must be finite and inside (-2, 2), got {q:?}"),
        ));
    }
    Ok(())
}

/// How the integral `I^lambda` is realised (`integral_mode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum IntegralMode {
    /// `s^-lambda` by the split of specification §4 (finite DC gain for lambda < 1).
    #[default]
    Paper,
    /// FOMCON's form `s^(ceil(lambda) - lambda) / s^ceil(lambda)`.
    ExactIntegrator,
}

/// Build the integral operator `I^lambda`.
pub fn integral_op(
    lambda: f64,
    mode: IntegralMode,
    cfg: &OustaloupConfig,
    ts: f64,
    field: &str,
) -> Result<FracOp> {
    check_order(lambda, field)?;
    match mode {
        IntegralMode::Paper => FracOp::new(-lambda, cfg, ts, field),
        IntegralMode::ExactIntegrator => {
            let c = lambda.ceil();
            Ok(FracOp::from_parts(
                -lambda,
                -(c as i32),
                c - lambda,
                cfg,
                ts,
            ))
        }
    }
}

// ------------------------------------------------------------ lane form

/// Most sections an operator in the lane form holds (2N+1 for N up to 10).
pub const MAX_LANE_SECTIONS: usize = 21;

/// `L` fractional operators (one sample time) in structure-of-arrays form.
/// Every lane computes exactly what its [`FracOp::step`] computes: each
/// integer stage evaluates both the backward difference and the trapezoid and
/// keeps the one the lane's stage uses (or neither), and a lane without a
/// fractional part keeps its input of the sections. Lanes with fewer sections
/// than the widest run identity sections (b0 = 1, b1 = a1 = 0) after their own.
#[derive(Debug, Clone, Copy)]
pub struct FracLanes<const L: usize> {
    /// Per stage and lane, as select masks: backward difference / trapezoid
    /// (neither: the stage passes its input).
    diff: [[u64; L]; MAX_INT_STAGES],
    trap: [[u64; L]; MAX_INT_STAGES],
    /// Stages some lane uses (a prefix of the stages).
    stages: usize,
    ts: f64,
    inv_ts: f64,
    /// Select mask: the lane has a fractional part.
    has_sec: [u64; L],
    gain: [f64; L],
    n: usize,
    /// The lanes' operators with sections all run the parallel form (else
    /// all the cascade).
    parallel: bool,
    b0: [[f64; L]; MAX_LANE_SECTIONS],
    b1: [[f64; L]; MAX_LANE_SECTIONS],
    a1: [[f64; L]; MAX_LANE_SECTIONS],
    direct: [f64; L],
    pole: [[f64; L]; MAX_LANE_SECTIONS],
    weight: [[f64; L]; MAX_LANE_SECTIONS],
}

/// Running state of [`FracLanes`]; starts at zero, as [`FracOp::state`].
#[derive(Debug, Clone, Copy)]
pub struct FracLanesState<const L: usize> {
    started: bool,
    prev_in: [[f64; L]; MAX_INT_STAGES],
    prev_out: [[f64; L]; MAX_INT_STAGES],
    s: [[f64; L]; MAX_LANE_SECTIONS],
}

impl<const L: usize> FracLanesState<L> {
    pub const ZERO: Self = FracLanesState {
        started: false,
        prev_in: [[0.0; L]; MAX_INT_STAGES],
        prev_out: [[0.0; L]; MAX_INT_STAGES],
        s: [[0.0; L]; MAX_LANE_SECTIONS],
    };
}

impl<const L: usize> FracLanes<L> {
    /// `None` when some operator has more than [`MAX_LANE_SECTIONS`]
    /// sections, or the operators with sections do not all run one form.
    /// The sample time is the first operator's (a run has one).
    pub fn new(ops: [&FracOp; L]) -> Option<FracLanes<L>> {
        if ops.iter().any(|o| o.sections.len() > MAX_LANE_SECTIONS) {
            return None;
        }
        let mut forms = ops
            .iter()
            .filter(|o| !o.sections.is_empty())
            .map(|o| o.form);
        let form = forms.next().unwrap_or(Form::Cascade);
        if forms.any(|f| f != form) {
            return None;
        }
        let n = ops.iter().map(|o| o.sections.len()).max().unwrap_or(0);
        let mut f = FracLanes {
            diff: [[0; L]; MAX_INT_STAGES],
            trap: [[0; L]; MAX_INT_STAGES],
            stages: 0,
            ts: ops.first().map_or(1.0, |o| o.ts),
            inv_ts: ops.first().map_or(1.0, |o| o.inv_ts),
            has_sec: [0; L],
            gain: [1.0; L],
            n,
            parallel: form == Form::Parallel,
            b0: [[1.0; L]; MAX_LANE_SECTIONS],
            b1: [[0.0; L]; MAX_LANE_SECTIONS],
            a1: [[0.0; L]; MAX_LANE_SECTIONS],
            direct: [1.0; L],
            pole: [[0.0; L]; MAX_LANE_SECTIONS],
            weight: [[0.0; L]; MAX_LANE_SECTIONS],
        };
        for (l, o) in ops.iter().enumerate() {
            let stages = (o.int_order.unsigned_abs() as usize).min(MAX_INT_STAGES);
            f.stages = f.stages.max(stages);
            for st in 0..stages {
                f.diff[st][l] = mask(o.int_order > 0);
                f.trap[st][l] = mask(o.int_order < 0);
            }
            if !o.sections.is_empty() {
                f.has_sec[l] = u64::MAX;
                f.gain[l] = o.gain;
                for (k, sec) in o.sections.iter().enumerate() {
                    f.b0[k][l] = sec.b0;
                    f.b1[k][l] = sec.b1;
                    f.a1[k][l] = sec.a1;
                }
                if let Some(par) = &o.parallel {
                    f.direct[l] = par.direct;
                    for (k, (p, w)) in par.pole.iter().zip(&par.weight).enumerate() {
                        f.pole[k][l] = *p;
                        f.weight[k][l] = *w;
                    }
                }
            }
        }
        Some(f)
    }

    /// One sample of every lane; `branch_free` chooses selects over branches
    /// (see [`crate::select::choose`]), the same values either way.
    #[inline(always)]
    pub fn step(&self, branch_free: bool, st: &mut FracLanesState<L>, x: [f64; L]) -> [f64; L] {
        let mut v = x;
        let started = mask(st.started);
        let half_ts = 0.5 * self.ts;
        for s in 0..self.stages.min(MAX_INT_STAGES) {
            let (pin, pout) = (&mut st.prev_in[s], &mut st.prev_out[s]);
            let (diff, trap) = (&self.diff[s], &self.trap[s]);
            for l in 0..L {
                let x = v[l];
                let prev = choose(branch_free, started, pin[l], x);
                let d = (x - prev) * self.inv_ts;
                let y = pout[l] + half_ts * (x + pin[l]);
                pin[l] = x;
                pout[l] = y;
                v[l] = choose(branch_free, diff[l], d, choose(branch_free, trap[l], y, x));
            }
        }
        st.started = true;
        if self.n > 0 && self.parallel {
            // A lane with fewer poles than the widest has zero states after
            // its own (they add +0 to its output).
            let pre = v;
            let mut y: [f64; L] = std::array::from_fn(|l| self.direct[l] * v[l]);
            for k in 0..self.n.min(MAX_LANE_SECTIONS) {
                let (p, w, s) = (&self.pole[k], &self.weight[k], &mut st.s[k]);
                for l in 0..L {
                    y[l] += s[l];
                    s[l] = p[l] * s[l] + w[l] * v[l];
                }
            }
            for l in 0..L {
                v[l] = choose(branch_free, self.has_sec[l], y[l], pre[l]);
            }
        } else if self.n > 0 {
            let pre = v;
            for l in 0..L {
                v[l] *= self.gain[l];
            }
            for k in 0..self.n.min(MAX_LANE_SECTIONS) {
                let (b0, b1, a1, s) = (&self.b0[k], &self.b1[k], &self.a1[k], &mut st.s[k]);
                for l in 0..L {
                    let y = b0[l] * v[l] + s[l];
                    s[l] = b1[l] * v[l] - a1[l] * y;
                    v[l] = y;
                }
            }
            for l in 0..L {
                v[l] = choose(branch_free, self.has_sec[l], v[l], pre[l]);
            }
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn split_truncates_toward_zero() {
        let cfg = OustaloupConfig::default();
        let op = FracOp::new(-1.6, &cfg, 1e-3, "q").unwrap();
        assert_eq!(op.int_order, -1);
        assert!((op.frac + 0.6).abs() < 1e-12);
        let op = FracOp::new(1.5, &cfg, 1e-3, "q").unwrap();
        assert_eq!(op.int_order, 1);
        assert_eq!(op.sections.len(), 7);
        let op = FracOp::new(1.0, &cfg, 1e-3, "q").unwrap();
        assert!(op.sections.is_empty());
        assert!(FracOp::new(2.0, &cfg, 1e-3, "q").is_err());
    }

    #[test]
    fn exact_integrator_split() {
        let cfg = OustaloupConfig::default();
        let op = integral_op(1.6, IntegralMode::ExactIntegrator, &cfg, 1e-3, "l").unwrap();
        assert_eq!(op.int_order, -2);
        assert!((op.frac - 0.4).abs() < 1e-12);
        let op = integral_op(1.0, IntegralMode::ExactIntegrator, &cfg, 1e-3, "l").unwrap();
        assert_eq!(op.int_order, -1);
        assert!(op.sections.is_empty());
    }

    #[test]
    fn backward_difference_no_kick() {
        let cfg = OustaloupConfig::default();
        let op = FracOp::new(1.0, &cfg, 0.5, "q").unwrap();
        let mut st = op.state();
        assert_eq!(op.step(&mut st, 3.0), 0.0);
        assert_eq!(op.step(&mut st, 4.0), 2.0);
    }

    #[test]
    fn trapezoid_integrates_ramp_exactly() {
        let cfg = OustaloupConfig::default();
        let ts = 0.1;
        let op = FracOp::new(-1.0, &cfg, ts, "q").unwrap();
        let mut st = op.state();
        for k in 0..50 {
            let t = k as f64 * ts;
            let y = op.step(&mut st, t);
            assert!((y - t * t / 2.0).abs() < 1e-12);
        }
    }

    /// `L` operators in lanes against each run plainly, bit for bit, with
    /// branches and with selects.
    fn lanes_match<const L: usize>(ops: &[FracOp]) {
        for branch_free in [false, true] {
            let lanes = FracLanes::new(std::array::from_fn::<_, L, _>(|l| &ops[l])).unwrap();
            let mut st = FracLanesState::ZERO;
            let mut plain: Vec<FracState> = ops.iter().map(|o| o.state()).collect();
            for k in 0..400 {
                let x: [f64; L] = std::array::from_fn(|l| ((k * (l + 2)) as f64 * 0.01).cos());
                let y = lanes.step(branch_free, &mut st, x);
                for l in 0..L {
                    let want = ops[l].step(&mut plain[l], x[l]);
                    assert_eq!(y[l].to_bits(), want.to_bits(), "k={k} lane {l}");
                }
            }
        }
    }

    #[test]
    fn lanes_equal_the_plain_operators_bitwise() {
        // Lanes mixing differentiators, integrators, both integral modes,
        // pure integer orders (no sections) and different section counts.
        let ts = 1e-3;
        let cfg = OustaloupConfig::default();
        let short = OustaloupConfig {
            n: 1,
            ..OustaloupConfig::default()
        };
        let ops = [
            FracOp::new(0.55, &cfg, ts, "a").unwrap(),
            FracOp::new(1.45, &cfg, ts, "b").unwrap(),
            FracOp::new(-0.3, &short, ts, "c").unwrap(),
            FracOp::new(-1.0, &cfg, ts, "d").unwrap(),
            integral_op(1.6, IntegralMode::ExactIntegrator, &cfg, ts, "e").unwrap(),
            FracOp::new(1.0, &cfg, ts, "f").unwrap(),
            FracOp::new(-1.7, &short, ts, "g").unwrap(),
        ];
        lanes_match::<7>(&ops);
        // The cascade form in lanes, and a lane group mixing the two forms
        // (refused: a group runs one form).
        let cascade = OustaloupConfig {
            realisation: Form::Cascade,
            ..OustaloupConfig::default()
        };
        let ops_c: Vec<FracOp> = [0.55, 1.45, -0.3, -1.7]
            .iter()
            .map(|&q| FracOp::new(q, &cascade, ts, "c").unwrap())
            .collect();
        lanes_match::<4>(&ops_c);
        assert!(FracLanes::new([&ops[0], &ops_c[0]]).is_none());
        assert!(
            FracLanes::new([&ops[5], &ops_c[0]]).is_some(),
            "no sections: either form"
        );
        let long = OustaloupConfig {
            n: 11,
            ..OustaloupConfig::default()
        };
        let op = FracOp::new(0.5, &long, ts, "h").unwrap();
        assert!(FracLanes::new([&op]).is_none(), "23 sections do not fit");
    }

    /// A step and a pseudo-random sequence through `op`.
    fn responses(op: &FracOp) -> Vec<f64> {
        let mut st = op.state();
        let mut seed: u64 = 7;
        (0..6000)
            .map(|k| {
                seed = seed
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let x = if k < 3000 {
                    1.0
                } else {
                    (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
                };
                op.step(&mut st, x)
            })
            .collect()
    }

    #[test]
    fn parallel_and_cascade_forms_agree_for_every_order_and_method() {
        let ts = 1e-3;
        for method in [Method::Tustin, Method::Matched, Method::Zoh] {
            for n in [1, 3, 6] {
                let par = OustaloupConfig {
                    method,
                    n,
                    ..OustaloupConfig::default()
                };
                let cas = OustaloupConfig {
                    realisation: Form::Cascade,
                    ..par.clone()
                };
                for i in 0..40 {
                    let f = -0.999 + 1.998 * i as f64 / 39.0;
                    let p = FracOp::from_parts(f, 0, f, &par, ts);
                    let c = FracOp::from_parts(f, 0, f, &cas, ts);
                    // The parallel split is well conditioned over the whole
                    // range: Oustaloup's interlaced zeros and poles give
                    // residues of one sign.
                    assert_eq!(
                        (p.form, p.fell_back),
                        (Form::Parallel, false),
                        "{method:?} {f}"
                    );
                    assert_eq!(c.form, Form::Cascade);
                    // (A differentiator's step response falls from
                    // `direct` to near zero, so its terms reach about twice
                    // its largest value: 2 is the measure's floor there.)
                    let amp = p.parallel.as_ref().unwrap().amplification();
                    assert!(amp <= 2.1, "{method:?} n={n} f={f}: {amp}");
                    let (yp, yc) = (responses(&p), responses(&c));
                    let scale = yc.iter().fold(0.0f64, |a, v| a.max(v.abs()));
                    let worst = yp
                        .iter()
                        .zip(&yc)
                        .fold(0.0f64, |a, (x, y)| a.max((x - y).abs()));
                    assert!(worst <= 1e-10 * scale, "{method:?} n={n} f={f}: {worst:e}");
                    // The frequency responses too (the cascade's own
                    // evaluation loses digits at low frequency, where its
                    // sections' poles sit near z = 1).
                    for w in [1e-3, 0.1, 10.0, 300.0] {
                        let (hp, hc) = (p.response(w), c.response(w));
                        assert!((hp - hc).norm() <= 1e-9 * hc.norm(), "{f} {w}");
                    }
                }
            }
        }
    }

    #[test]
    fn a_parallel_split_that_cancels_is_refused() {
        // Two poles 1e-9 apart with zeros away from them: residues of about
        // 1e9 and opposite signs.
        let parts = [(1.0, 0.5, 1e-3), (1.0, 0.6, 1e-3 * (1.0 + 1e-9))];
        let par = Parallel::new(1.0, &parts).unwrap();
        assert!(par.amplification() > MAX_PARALLEL_AMPLIFICATION);
        // Coinciding poles: no split at all.
        assert!(Parallel::new(1.0, &[(1.0, 0.5, 1e-3), (1.0, 0.6, 1e-3)]).is_none());
        // Interlaced zeros and poles: residues of one sign (an integrator's
        // step response rises to its DC gain: the measure is 1).
        let par = Parallel::new(2.0, &[(1.0, 2e-4, 1e-4), (1.0, 2e-3, 1e-3)]).unwrap();
        assert!(par.amplification() < 1.0 + 1e-12, "{}", par.amplification());
    }
}
