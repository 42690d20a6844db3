//! LTI plant models: transfer functions, their state-space realisation and the
//! exact zero-order-hold discretisation (specification §2).
//!
//! Each transfer function is realised in one of two forms, both discretised
//! exactly under a zero-order hold (the only approximation is floating point):
//!
//! - **modal** (the default where it is well conditioned): a pole at the
//!   origin and each distinct real pole become a state of their own
//!   (`x+ = a x + b u`, with `a = e^(p ts)` and `b = (e^(p ts) - 1) / p`, or
//!   `a = 1`, `b = ts` for the integrator), the output the sum of the states
//!   weighted by their residues. Poles that cannot be split safely (a complex
//!   pair, repeated or nearly repeated poles, a remainder above order 2) stay
//!   together in one block in the companion form below
//!   ([`Realisation::ModalBlock`]).
//! - **companion**: controllable canonical form (the form `scipy.signal.tf2ss`
//!   returns), discretised through the matrix exponential of the augmented
//!   matrix `[[A, B], [0, 0]] * ts`: the fallback for a model whose modal
//!   split would amplify rounding ([`modal_amplification`]), and the whole
//!   model under `plant_realisation = "companion"`.
//!
//! A model whose numerator is zero (the paper's conventions leave the Y
//! coupling models out this way) has no output to realise: it is `zero`, no
//! states, output `+0` (under either choice). Its companion form gave `+0`
//! at every sample too (`0 x` summed from `+0`, with the states finite), so
//! the results are the same bits; the loops just skip its updates.
//!
//! The discrete systems model *deviations* from the start point: the
//! carriages begin at rest with zero state, and the simulator adds the
//! reference's start point to each output.

use crate::error::{Error, Result};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// A continuous SISO transfer function `num(s) / den(s)`, coefficients in
/// descending powers of `s`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TransferFunction {
    pub num: Vec<f64>,
    pub den: Vec<f64>,
}

impl TransferFunction {
    pub fn new(num: Vec<f64>, den: Vec<f64>) -> Self {
        TransferFunction { num, den }
    }

    /// Check that the model is usable: finite coefficients, a non-zero leading
    /// denominator coefficient and strictly proper (numerator degree below
    /// denominator degree, so the measurement at `t_k` does not depend on the
    /// control computed from it).
    pub fn validate(&self, field: &str) -> Result<()> {
        if self.den.is_empty() {
            return Err(Error::plant(format!("{field}.den"), "must not be empty"));
        }
        if self.num.is_empty() {
            return Err(Error::plant(format!("{field}.num"), "must not be empty"));
        }
        for (name, coeffs) in [("num", &self.num), ("den", &self.den)] {
            if let Some(bad) = coeffs.iter().find(|c| !c.is_finite()) {
                return Err(Error::plant(
                    format!("{field}.{name}"),
                    format!("coefficients must be finite, got {bad:?}"),
                ));
            }
        }
        let den = trim_leading_zeros(&self.den);
        let num = trim_leading_zeros(&self.num);
        if den.is_empty() {
            return Err(Error::plant(format!("{field}.den"), "is identically zero"));
        }
        if den.len() < 2 {
            return Err(Error::plant(
                format!("{field}.den"),
                format!(
                    "must have degree >= 1 (a dynamic system), got {:?}",
                    self.den
                ),
            ));
        }
        let num_deg = num.len().saturating_sub(1);
        let den_deg = den.len() - 1;
        if den_deg > MAX_PLANT_ORDER {
            return Err(Error::plant(
                format!("{field}.den"),
                format!("order {den_deg} exceeds the limit {MAX_PLANT_ORDER}"),
            ));
        }
        if !num.is_empty() && num_deg >= den_deg {
            return Err(Error::plant(
                field,
                format!(
                    "must be strictly proper (the numerator's degree below the denominator's), \
                     got degrees {num_deg} and {den_deg}: num={:?}, den={:?}",
                    self.num, self.den
                ),
            ));
        }
        Ok(())
    }

    /// Controllable canonical realisation `(A, B, C)` (as scipy's `tf2ss`).
    /// Requires a validated, strictly proper model.
    pub fn state_space(&self) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
        let den = trim_leading_zeros(&self.den);
        let num = trim_leading_zeros(&self.num);
        let lead = den[0];
        let n = den.len() - 1;
        let mut a = DMatrix::zeros(n, n);
        for j in 0..n {
            a[(0, j)] = -den[j + 1] / lead;
        }
        for i in 1..n {
            a[(i, i - 1)] = 1.0;
        }
        let mut b = DMatrix::zeros(n, 1);
        b[(0, 0)] = 1.0;
        let mut c = DMatrix::zeros(1, n);
        // num padded on the left to length n.
        let pad = n - num.len();
        for (i, v) in num.iter().enumerate() {
            c[(0, pad + i)] = v / lead;
        }
        (a, b, c)
    }

    /// DC velocity gain for a model with exactly one pole at the origin:
    /// `lim s->0 s * num/den`. Returns `None` when the model has no single
    /// integrator.
    pub fn velocity_gain(&self) -> Option<f64> {
        let den = trim_leading_zeros(&self.den);
        let num = trim_leading_zeros(&self.num);
        let m = den.len();
        if m < 2 || den[m - 1] != 0.0 || den[m - 2] == 0.0 {
            return None;
        }
        Some(num.last().copied().unwrap_or(0.0) / den[m - 2])
    }
}

fn trim_leading_zeros(c: &[f64]) -> Vec<f64> {
    let first = c.iter().position(|v| *v != 0.0).unwrap_or(c.len());
    c[first..].to_vec()
}

/// Which realisation the simulator asks for (config `plant_realisation`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum RealisationChoice {
    /// Modal where its split is well conditioned, else the companion form,
    /// chosen per model ([`DiscreteSiso::realise`]).
    #[default]
    Modal,
    /// Every model in the companion form.
    Companion,
}

/// The realisation a discrete model got.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Realisation {
    /// Every pole its own state: the update is diagonal.
    Modal,
    /// The integrator and distinct real poles their own states, the other
    /// poles one block in companion form.
    ModalBlock,
    /// The whole model in companion form.
    Companion,
    /// A zero numerator: no states, the output `+0`.
    Zero,
}

impl Realisation {
    /// "modal", "modal-block" or "companion".
    pub fn name(self) -> &'static str {
        match self {
            Realisation::Modal => "modal",
            Realisation::ModalBlock => "modal-block",
            Realisation::Companion => "companion",
            Realisation::Zero => "zero",
        }
    }
}

/// A modal split is kept only if it amplifies rounding at most this much
/// (see [`modal_amplification`]): at most three of double precision's
/// sixteen digits.
pub const MAX_MODAL_AMPLIFICATION: f64 = 1e3;

/// Samples of each test input [`modal_amplification`] runs.
const AMPLIFICATION_SAMPLES: usize = 2048;

/// How much a realisation amplifies rounding in its output: the largest sum
/// of the magnitudes of the output's terms `|c_i x_i|` over the largest
/// `|y|`, under a unit step and under a pseudo-random +-1 sequence of
/// [`AMPLIFICATION_SAMPLES`] samples each (the larger of the two). Near 1 when
/// the terms add; large when they cancel, as the residues of nearly repeated
/// poles (or of a slow pole beside the integrator) do. Infinite for a model
/// whose response is zero or not finite.
pub fn modal_amplification(d: &DiscreteSiso) -> f64 {
    let mut worst: f64 = 0.0;
    for input in TEST_INPUTS {
        let (mut max_y, mut max_terms) = (0.0f64, 0.0f64);
        test_response(d, input, |st| {
            let terms: f64 = d.c.iter().zip(&st.x).map(|(c, x)| (c * x).abs()).sum();
            max_y = max_y.max(st.output(d).abs());
            max_terms = max_terms.max(terms);
        });
        let a = max_terms / max_y;
        if !a.is_finite() || !max_terms.is_finite() {
            return f64::INFINITY;
        }
        worst = worst.max(a);
    }
    worst
}

/// The test inputs: a unit step, and a pseudo-random +-1 sequence.
const TEST_INPUTS: [bool; 2] = [false, true];

/// Run `d` from rest under a test input (`random`) for
/// [`AMPLIFICATION_SAMPLES`] samples, calling `at` with the state at each.
fn test_response(d: &DiscreteSiso, random: bool, mut at: impl FnMut(&SisoState)) {
    let mut st = SisoState::new(d.n);
    let mut seed: u64 = 0x9e37_79b9_7f4a_7c15;
    for _ in 0..AMPLIFICATION_SAMPLES {
        at(&st);
        let u = if random {
            seed = seed
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            if seed >> 63 == 1 {
                1.0
            } else {
                -1.0
            }
        } else {
            1.0
        };
        st.advance(d, u);
    }
}

/// A modal form must agree with the companion form this closely (relative
/// to the largest output) under the test inputs, or it is not kept: a guard
/// against a split that loses a pole to rounding.
pub const MODAL_AGREEMENT: f64 = 1e-9;

/// Whether `m` and `c` give the same response to each test input within
/// [`MODAL_AGREEMENT`] of its largest value.
fn agrees(m: &DiscreteSiso, c: &DiscreteSiso) -> bool {
    TEST_INPUTS.iter().all(|&input| {
        let mut ym = Vec::with_capacity(AMPLIFICATION_SAMPLES);
        test_response(m, input, |st| ym.push(st.output(m)));
        let (mut worst, mut scale) = (0.0f64, 0.0f64);
        let mut k = 0;
        test_response(c, input, |st| {
            let y = st.output(c);
            worst = worst.max((ym[k] - y).abs());
            scale = scale.max(y.abs());
            k += 1;
        });
        worst <= MODAL_AGREEMENT * scale
    })
}

/// A first-order mode `x+ = a x + b u` with output weight `c`.
#[derive(Debug, Clone, Copy)]
struct Mode {
    a: f64,
    b: f64,
    c: f64,
}

impl Mode {
    /// The exact ZOH of `c / (s - p)`, `p != 0`.
    fn real(p: f64, c: f64, ts: f64) -> Mode {
        let pt = p * ts;
        Mode {
            a: pt.exp(),
            b: pt.exp_m1() / p,
            c,
        }
    }
}

/// `num / den` (monic `den`, `num` of lower degree) as the poles it splits
/// into safely: the exact split of a pole at the origin, then the distinct
/// real poles of a remainder of order 2 or less; what remains is one block.
/// The candidates come finest first; none where no split exists (two or
/// more poles at the origin, a complex pair or a remainder above order 2
/// without an integrator to split off): the caller takes the companion form.
#[allow(clippy::type_complexity)]
fn modal_parts(num: &[f64], den: &[f64], ts: f64) -> Vec<(Vec<Mode>, Option<TransferFunction>)> {
    let n = den.len() - 1;
    let at_origin = den.iter().rev().take_while(|&&v| v == 0.0).count();
    if at_origin >= 2 {
        return Vec::new();
    }
    // num padded on the left to length n.
    let mut b = vec![0.0; n - num.len()];
    b.extend_from_slice(num);
    let mut modes = Vec::new();
    let (q, r) = if at_origin == 1 {
        // num / (s q) = r0 / s + (num - r0 q) / (s q), r0 = num(0) / q(0); the
        // second numerator vanishes at 0 exactly (its constant term is set
        // to zero), so s divides out.
        let q = den[..n].to_vec();
        let r0 = b[n - 1] / q[n - 1];
        let mut rest: Vec<f64> = (0..n).map(|i| b[i] - r0 * q[i]).collect();
        rest.pop();
        modes.push(Mode {
            a: 1.0,
            b: ts,
            c: r0,
        });
        (q, rest)
    } else {
        (den.to_vec(), b)
    };
    let order = q.len() - 1;
    // The remainder's numerator, padded on the left to length `order`.
    debug_assert_eq!(r.len(), order);
    let block = (order > 0).then(|| TransferFunction::new(r.clone(), q.clone()));
    let mut out = Vec::new();
    match order {
        0 => out.push((modes.clone(), None)),
        1 => {
            let mut m = modes.clone();
            m.push(Mode::real(-q[1], r[0], ts));
            out.push((m, None));
        }
        2 => {
            let (a1, a0) = (q[1], q[2]);
            let disc = a1 * a1 - 4.0 * a0;
            if disc > 0.0 {
                // The larger root without cancellation, the other from the
                // product of the roots.
                let t = -(a1 + a1.signum() * disc.sqrt()) / 2.0;
                let (p1, p2) = (t, a0 / t);
                let (n1, n0) = (r[0], r[1]);
                let mut m = modes.clone();
                m.push(Mode::real(p1, (n1 * p1 + n0) / (p1 - p2), ts));
                m.push(Mode::real(p2, (n1 * p2 + n0) / (p2 - p1), ts));
                out.push((m, None));
            }
        }
        _ => {}
    }
    if at_origin == 1 && order >= 2 {
        out.push((modes, block));
    }
    out
}

/// Highest model order accepted (the paper's are 3): a higher order costs
/// its square per sample and is no gantry axis.
pub const MAX_PLANT_ORDER: usize = 20;

/// Exact ZOH discretisation of one SISO model: `x+ = Ad x + Bd u`, `y = C x`.
///
/// `Ad` is block diagonal: the first `diag` states each evolve alone
/// (`Ad[i][i]` only), the others form one dense block.
#[derive(Debug, Clone, PartialEq)]
pub struct DiscreteSiso {
    pub n: usize,
    /// Row-major `n x n` (zero outside the blocks).
    pub ad: Vec<f64>,
    pub bd: Vec<f64>,
    pub c: Vec<f64>,
    /// The leading states with diagonal dynamics.
    pub diag: usize,
    pub realisation: Realisation,
}

impl DiscreteSiso {
    /// The model realised as `choice` asks: modal where a split passes
    /// [`MAX_MODAL_AMPLIFICATION`] (the finest such split), else the
    /// companion form ([`Self::zoh`]).
    pub fn realise(tf: &TransferFunction, ts: f64, choice: RealisationChoice) -> DiscreteSiso {
        if tf.num.iter().all(|&v| v == 0.0) {
            return Self::zero();
        }
        let companion = Self::zoh(tf, ts);
        if choice == RealisationChoice::Modal {
            if let Some(d) = Self::modal(tf, ts, &companion) {
                return d;
            }
        }
        companion
    }

    /// The finest modal split of `tf` whose rounding amplification is within
    /// [`MAX_MODAL_AMPLIFICATION`] and whose response agrees with
    /// `companion`'s, the model's companion form ([`MODAL_AGREEMENT`]), or
    /// `None` (also when the companion form is not finite).
    fn modal(tf: &TransferFunction, ts: f64, companion: &DiscreteSiso) -> Option<DiscreteSiso> {
        if !companion.is_finite() {
            return None;
        }
        let den = trim_leading_zeros(&tf.den);
        let num = trim_leading_zeros(&tf.num);
        let lead = den[0];
        let den: Vec<f64> = den.iter().map(|v| v / lead).collect();
        let num: Vec<f64> = num.iter().map(|v| v / lead).collect();
        for (modes, block) in modal_parts(&num, &den, ts) {
            let block = block.map(|b| Self::zoh(&b, ts));
            let d = Self::assemble(&modes, block.as_ref());
            if d.is_finite()
                && modal_amplification(&d) <= MAX_MODAL_AMPLIFICATION
                && agrees(&d, companion)
            {
                return Some(d);
            }
        }
        None
    }

    fn is_finite(&self) -> bool {
        self.ad
            .iter()
            .chain(&self.bd)
            .chain(&self.c)
            .all(|v| v.is_finite())
    }

    /// First-order modes, then a block.
    fn assemble(modes: &[Mode], block: Option<&DiscreteSiso>) -> DiscreteSiso {
        let k = modes.len();
        let n = k + block.map_or(0, |b| b.n);
        let mut d = DiscreteSiso {
            n,
            ad: vec![0.0; n * n],
            bd: vec![0.0; n],
            c: vec![0.0; n],
            diag: k,
            realisation: if block.is_some() {
                Realisation::ModalBlock
            } else {
                Realisation::Modal
            },
        };
        for (i, m) in modes.iter().enumerate() {
            d.ad[i * n + i] = m.a;
            d.bd[i] = m.b;
            d.c[i] = m.c;
        }
        if let Some(b) = block {
            for i in 0..b.n {
                for j in 0..b.n {
                    d.ad[(k + i) * n + k + j] = b.ad[i * b.n + j];
                }
                d.bd[k + i] = b.bd[i];
                d.c[k + i] = b.c[i];
            }
        }
        d
    }

    /// The companion form, exactly discretised.
    /// The model of a zero numerator: no states, output `+0` (the empty
    /// sum [`Self::output`] starts from).
    pub fn zero() -> DiscreteSiso {
        DiscreteSiso {
            n: 0,
            ad: Vec::new(),
            bd: Vec::new(),
            c: Vec::new(),
            diag: 0,
            realisation: Realisation::Zero,
        }
    }

    pub fn zoh(tf: &TransferFunction, ts: f64) -> DiscreteSiso {
        let (a, b, c) = tf.state_space();
        let n = a.nrows();
        let mut m = DMatrix::zeros(n + 1, n + 1);
        m.view_mut((0, 0), (n, n)).copy_from(&(a * ts));
        m.view_mut((0, n), (n, 1)).copy_from(&(b * ts));
        let e = expm_balanced(&m);
        let mut ad = vec![0.0; n * n];
        let mut bd = vec![0.0; n];
        for i in 0..n {
            for j in 0..n {
                ad[i * n + j] = e[(i, j)];
            }
            bd[i] = e[(i, n)];
        }
        DiscreteSiso {
            n,
            ad,
            bd,
            c: c.iter().copied().collect(),
            diag: 0,
            realisation: Realisation::Companion,
        }
    }

    /// [`Self::realise`], refusing a model whose discretisation is not finite in
    /// `f64` (coefficients so large or small that the realisation or its
    /// matrix exponential overflows), naming it as `field`.
    pub fn realise_checked(
        tf: &TransferFunction,
        ts: f64,
        choice: RealisationChoice,
        field: &str,
    ) -> Result<DiscreteSiso> {
        let d = Self::realise(tf, ts, choice);
        if !d.is_finite() {
            return Err(Error::plant(
                field,
                format!(
                    "its exact discretisation at ts = {ts:?} s is not finite: the \
                     coefficients are too large or too small for double precision"
                ),
            ));
        }
        // The first n Markov parameters C Ad^k Bd: all zero means the input
        // never reaches the output (the path underflowed).
        let mut v = d.bd.clone();
        let mut reaches = false;
        for _ in 0..d.n {
            reaches |= d.c.iter().zip(&v).any(|(c, x)| c * x != 0.0);
            let mut next = vec![0.0; d.n];
            d.advance(&mut v, &mut next, 0.0);
        }
        if !reaches && tf.num.iter().any(|&c| c != 0.0) {
            return Err(Error::plant(
                field,
                format!(
                    "its exact discretisation at ts = {ts:?} s loses the input: in double \
                     precision the voltage never reaches the position (coefficients too large \
                     or too small)"
                ),
            ));
        }
        Ok(d)
    }

    #[inline]
    pub fn output(&self, x: &[f64]) -> f64 {
        let mut y = 0.0;
        for i in 0..self.n {
            y += self.c[i] * x[i];
        }
        y
    }

    /// Advance `x` one period with input `u` held; `tmp` is scratch of length n.
    #[inline]
    pub fn advance(&self, x: &mut [f64], tmp: &mut [f64], u: f64) {
        let (n, k) = (self.n, self.diag);
        for i in 0..k {
            tmp[i] = self.bd[i] * u + self.ad[i * n + i] * x[i];
        }
        for i in k..n {
            let row = &self.ad[i * n..(i + 1) * n];
            let mut acc = self.bd[i] * u;
            for j in k..n {
                acc += row[j] * x[j];
            }
            tmp[i] = acc;
        }
        x[..n].copy_from_slice(&tmp[..n]);
    }
}

/// Matrix exponential with a diagonal similarity balancing by powers of two
/// (exact in floating point) before nalgebra's Pade scaling-and-squaring.
/// Companion matrices of the gantry models have entries spanning ten orders of
/// magnitude; balancing keeps the squaring phase well conditioned.
fn expm_balanced(m: &DMatrix<f64>) -> DMatrix<f64> {
    let n = m.nrows();
    let mut d = vec![1.0f64; n];
    let mut a = m.clone();
    // Parlett-Reinsch balancing, radix 2.
    for _ in 0..100 {
        let mut converged = true;
        for i in 0..n {
            let mut c = 0.0;
            let mut r = 0.0;
            for j in 0..n {
                if j != i {
                    c += a[(j, i)].abs();
                    r += a[(i, j)].abs();
                }
            }
            // A zero row or column needs no balancing; an infinite one
            // cannot be balanced (dividing infinity by 4 never ends the
            // loops below) and is reported as a non-finite result.
            if c == 0.0 || r == 0.0 || !c.is_finite() || !r.is_finite() {
                continue;
            }
            let s = c + r;
            let mut f = 1.0;
            let mut cc = c;
            let rr = r;
            while cc < rr / 2.0 {
                cc *= 4.0;
                f *= 2.0;
            }
            while cc >= rr * 2.0 {
                cc /= 4.0;
                f /= 2.0;
            }
            if (c * f + r / f) < 0.95 * s {
                converged = false;
                d[i] *= f;
                for j in 0..n {
                    a[(i, j)] /= f;
                    a[(j, i)] *= f;
                }
            }
        }
        if converged {
            break;
        }
    }
    if a.iter().any(|v| !v.is_finite()) {
        // nalgebra's scaling step never ends on a non-finite norm; the
        // caller reports the non-finite result, naming the model.
        return DMatrix::from_element(n, n, f64::NAN);
    }
    // nalgebra picks its squaring count from norms of powers of A up to
    // A^10, which overflow for norms past about 1e30 (the count then never
    // ends); scale a matrix whose norm may pass 1e16 by an exact power of two first and square
    // the result as many times: exp(A) = exp(A / 2^k)^(2^k).
    // The bound n max|a_ij| on the 1-norm, scaled first so that it cannot
    // itself overflow; k is then at most about 1 090.
    let bound = a.iter().fold(0.0, |m: f64, v| m.max(v.abs())) / 1e16 * n as f64;
    let k = if bound > 1.0 {
        bound.log2().ceil() as i32
    } else {
        0
    };
    let mut e = if k > 0 {
        (&a * 2f64.powi(-k)).exp()
    } else {
        a.exp()
    };
    for _ in 0..k {
        e = &e * &e;
    }
    // expm(D A' D^-1) = D expm(A') D^-1 with A' = D^-1 A D.
    let mut out = e;
    for i in 0..n {
        for j in 0..n {
            out[(i, j)] *= d[i] / d[j];
        }
    }
    out
}

/// The five transfer functions of the gantry (specification §2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantConfig {
    /// X voltage -> X position.
    pub x: TransferFunction,
    /// Master voltage -> master position.
    pub mm: TransferFunction,
    /// Master voltage -> slave position (Y_S / V_M).
    pub ms: TransferFunction,
    /// Slave voltage -> slave position.
    pub ss: TransferFunction,
    /// Slave voltage -> master position (Y_M / V_S).
    pub sm: TransferFunction,
}

impl Default for PlantConfig {
    fn default() -> Self {
        PlantConfig {
            x: TransferFunction::new(vec![1.41e7], vec![1.0, 76.1, 144.73, 0.0]),
            mm: TransferFunction::new(vec![1.032e9], vec![1.0, 676.71, 1.0681e5, 0.0]),
            ms: TransferFunction::new(vec![5.541e9], vec![1.0, 1565.4, 5.6787e5, 0.0]),
            ss: TransferFunction::new(vec![1.804e9], vec![1.0, 862.93, 1.862e5, 0.0]),
            sm: TransferFunction::new(vec![6.957e9], vec![1.0, 1735.1, 7.156e5, 0.0]),
        }
    }
}

impl PlantConfig {
    pub fn validate(&self) -> Result<()> {
        self.x.validate("plant.x")?;
        self.mm.validate("plant.mm")?;
        self.ms.validate("plant.ms")?;
        self.ss.validate("plant.ss")?;
        self.sm.validate("plant.sm")?;
        Ok(())
    }

    pub fn discretise(&self, ts: f64, choice: RealisationChoice) -> DiscretePlant {
        let r = |tf| DiscreteSiso::realise(tf, ts, choice);
        DiscretePlant {
            x: r(&self.x),
            mm: r(&self.mm),
            ms: r(&self.ms),
            ss: r(&self.ss),
            sm: r(&self.sm),
        }
    }

    /// [`Self::discretise`], refusing a model whose discretisation is not
    /// finite (see [`DiscreteSiso::realise_checked`]), naming the model.
    pub fn discretise_checked(&self, ts: f64, choice: RealisationChoice) -> Result<DiscretePlant> {
        let r = |tf, name| DiscreteSiso::realise_checked(tf, ts, choice, name);
        Ok(DiscretePlant {
            x: r(&self.x, "plant.x")?,
            mm: r(&self.mm, "plant.mm")?,
            ms: r(&self.ms, "plant.ms")?,
            ss: r(&self.ss, "plant.ss")?,
            sm: r(&self.sm, "plant.sm")?,
        })
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct DiscretePlant {
    pub x: DiscreteSiso,
    pub mm: DiscreteSiso,
    pub ms: DiscreteSiso,
    pub ss: DiscreteSiso,
    pub sm: DiscreteSiso,
}

impl DiscretePlant {
    /// Each model's name (`x`, `mm`, `ms`, `ss`, `sm`) and realisation.
    pub fn realisations(&self) -> [(&'static str, Realisation); 5] {
        [
            ("x", self.x.realisation),
            ("mm", self.mm.realisation),
            ("ms", self.ms.realisation),
            ("ss", self.ss.realisation),
            ("sm", self.sm.realisation),
        ]
    }
}

/// State of one discrete SISO system, with its scratch buffer.
#[derive(Debug, Clone)]
pub struct SisoState {
    pub x: Vec<f64>,
    tmp: Vec<f64>,
}

impl SisoState {
    pub fn new(n: usize) -> Self {
        SisoState {
            x: vec![0.0; n],
            tmp: vec![0.0; n],
        }
    }
    #[inline]
    pub fn output(&self, sys: &DiscreteSiso) -> f64 {
        sys.output(&self.x)
    }
    #[inline]
    pub fn advance(&mut self, sys: &DiscreteSiso, u: f64) {
        sys.advance(&mut self.x, &mut self.tmp, u);
    }
}

/// State of the whole gantry; outputs are deviations from the start point.
#[derive(Debug, Clone)]
pub struct PlantState {
    x: SisoState,
    mm: SisoState,
    ms: SisoState,
    ss: SisoState,
    sm: SisoState,
}

impl PlantState {
    pub fn new(p: &DiscretePlant) -> Self {
        PlantState {
            x: SisoState::new(p.x.n),
            mm: SisoState::new(p.mm.n),
            ms: SisoState::new(p.ms.n),
            ss: SisoState::new(p.ss.n),
            sm: SisoState::new(p.sm.n),
        }
    }
    /// `(x, y_M, y_S)` deviations at the current sample.
    #[inline]
    pub fn outputs(&self, p: &DiscretePlant) -> (f64, f64, f64) {
        let x = self.x.output(&p.x);
        let ym = self.mm.output(&p.mm) + self.sm.output(&p.sm);
        let ys = self.ms.output(&p.ms) + self.ss.output(&p.ss);
        (x, ym, ys)
    }
    /// Advance one period with `(u_X, u_M, u_S)` held.
    #[inline]
    pub fn advance(&mut self, p: &DiscretePlant, ux: f64, um: f64, us: f64) {
        self.x.advance(&p.x, ux);
        self.mm.advance(&p.mm, um);
        self.ms.advance(&p.ms, um);
        self.ss.advance(&p.ss, us);
        self.sm.advance(&p.sm, us);
    }
}

/// Open-loop response of one transfer function to a voltage sequence
/// (ZOH, zero initial state): `y_k` for k = 0..len(u)-1.
pub fn open_loop(
    tf: &TransferFunction,
    ts: f64,
    choice: RealisationChoice,
    u: &[f64],
) -> Result<Vec<f64>> {
    tf.validate("tf")?;
    crate::error::check_positive(crate::error::ErrorKind::Config, "ts", ts)?;
    let sys = DiscreteSiso::realise_checked(tf, ts, choice, "tf")?;
    let mut st = SisoState::new(sys.n);
    Ok(u.iter()
        .map(|&uk| {
            let y = st.output(&sys);
            st.advance(&sys, uk);
            y
        })
        .collect())
}

// ------------------------------------------------------------ lane form

/// Highest model order the lane form holds.
pub const MAX_LANE_ORDER: usize = 4;

/// One discrete SISO model for `L` independent lanes, zero-padded to order
/// `N` (the padding states come first, diagonal and zero, which leaves the
/// output unchanged). Each coefficient is repeated across the lanes, so every
/// product takes its coefficient as a vector operand. Per lane, the same
/// operations in the same order as [`DiscreteSiso::output`] and
/// [`DiscreteSiso::advance`].
#[derive(Debug, Clone, Copy)]
pub struct SisoLanes<const N: usize, const L: usize> {
    ad: [[[f64; L]; N]; N],
    bd: [[f64; L]; N],
    c: [[f64; L]; N],
    /// The leading states with diagonal dynamics (the padding included).
    diag: usize,
    /// A zero model ([`Realisation::Zero`]): output `+0`, no update.
    zero: bool,
}

impl<const N: usize, const L: usize> SisoLanes<N, L> {
    /// `None` when the model's order exceeds `N`.
    pub fn new(d: &DiscreteSiso) -> Option<Self> {
        if d.n > N {
            return None;
        }
        let pad = N - d.n;
        let mut s = SisoLanes {
            ad: [[[0.0; L]; N]; N],
            bd: [[0.0; L]; N],
            c: [[0.0; L]; N],
            diag: pad + d.diag,
            zero: d.realisation == Realisation::Zero,
        };
        for i in 0..d.n {
            for j in 0..d.n {
                s.ad[pad + i][pad + j] = [d.ad[i * d.n + j]; L];
            }
            s.bd[pad + i] = [d.bd[i]; L];
            s.c[pad + i] = [d.c[i]; L];
        }
        Some(s)
    }

    #[inline(always)]
    pub fn output(&self, x: &[[f64; L]; N]) -> [f64; L] {
        let mut y = [0.0; L];
        if self.zero {
            return y;
        }
        for i in 0..N {
            for l in 0..L {
                y[l] += self.c[i][l] * x[i][l];
            }
        }
        y
    }

    /// A diagonal state's update.
    #[inline(always)]
    fn mode(&self, i: usize, x: &[f64; L], u: &[f64; L]) -> [f64; L] {
        std::array::from_fn(|l| self.bd[i][l] * u[l] + self.ad[i][i][l] * x[l])
    }

    /// A block state's update, the block being states `from..N`. (Every
    /// index is a constant once the loops unroll, so the states can live in
    /// registers; a loop from a run-time `from` would put them in memory.)
    #[inline(always)]
    fn row(&self, i: usize, from: usize, x: &[[f64; L]; N], u: &[f64; L]) -> [f64; L] {
        let mut acc: [f64; L] = std::array::from_fn(|l| self.bd[i][l] * u[l]);
        for (j, xj) in x.iter().enumerate() {
            if j >= from {
                for l in 0..L {
                    acc[l] += self.ad[i][j][l] * xj[l];
                }
            }
        }
        acc
    }

    /// One period (nothing for a zero model). The layouts the gantry's
    /// models take (all diagonal, or a trailing 2 x 2 block) have their own
    /// unrolled copies; the branch is the same for every sample.
    #[inline(always)]
    pub fn advance(&self, x: &mut [[f64; L]; N], u: &[f64; L]) {
        let mut t = [[0.0; L]; N];
        if self.zero {
            return;
        } else if self.diag == N {
            for i in 0..N {
                t[i] = self.mode(i, &x[i], u);
            }
        } else if N >= 2 && self.diag == N - 2 {
            for i in 0..N - 2 {
                t[i] = self.mode(i, &x[i], u);
            }
            for i in N - 2..N {
                t[i] = self.row(i, N - 2, x, u);
            }
        } else {
            let k = self.diag;
            for i in 0..N {
                t[i] = if i < k {
                    self.mode(i, &x[i], u)
                } else {
                    self.row(i, k, x, u)
                };
            }
        }
        *x = t;
    }
}

/// The whole gantry for `L` lanes: [`PlantState`]'s superposition per lane.
#[derive(Debug, Clone, Copy)]
pub struct PlantLanes<const N: usize, const L: usize> {
    x: SisoLanes<N, L>,
    mm: SisoLanes<N, L>,
    ms: SisoLanes<N, L>,
    ss: SisoLanes<N, L>,
    sm: SisoLanes<N, L>,
}

/// States of [`PlantLanes`], in the order x, mm, ms, ss, sm.
pub type PlantLanesState<const N: usize, const L: usize> = [[[f64; L]; N]; 5];

impl<const N: usize, const L: usize> PlantLanes<N, L> {
    /// `None` when some model's order exceeds `N`.
    pub fn new(p: &DiscretePlant) -> Option<Self> {
        Some(PlantLanes {
            x: SisoLanes::new(&p.x)?,
            mm: SisoLanes::new(&p.mm)?,
            ms: SisoLanes::new(&p.ms)?,
            ss: SisoLanes::new(&p.ss)?,
            sm: SisoLanes::new(&p.sm)?,
        })
    }

    /// At rest.
    pub const ZERO: PlantLanesState<N, L> = [[[0.0; L]; N]; 5];

    /// `(x, y_M, y_S)` deviations per lane, as [`PlantState::outputs`].
    #[inline(always)]
    pub fn outputs(&self, st: &PlantLanesState<N, L>) -> [[f64; L]; 3] {
        let x = self.x.output(&st[0]);
        let (mm, sm) = (self.mm.output(&st[1]), self.sm.output(&st[4]));
        let (ms, ss) = (self.ms.output(&st[2]), self.ss.output(&st[3]));
        [
            x,
            std::array::from_fn(|l| mm[l] + sm[l]),
            std::array::from_fn(|l| ms[l] + ss[l]),
        ]
    }

    /// One period with `(u_X, u_M, u_S)` held, per lane.
    #[inline(always)]
    pub fn advance(
        &self,
        st: &mut PlantLanesState<N, L>,
        ux: &[f64; L],
        um: &[f64; L],
        us: &[f64; L],
    ) {
        let [sx, smm, sms, sss, ssm] = st;
        self.x.advance(sx, ux);
        self.mm.advance(smm, um);
        self.ms.advance(sms, um);
        self.ss.advance(sss, us);
        self.sm.advance(ssm, us);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn models_beyond_double_precision_are_refused_by_name() {
        // Overflowing realisations (inf in A) once sent the matrix
        // exponential's scaling loop on forever; finite extremes that
        // overflow in the exponential are refused the same way.
        for (den, num) in [
            (vec![5e-324, 1e300, 0.0], vec![1.0]),
            (vec![1e-300, 1.0, 1.0, 0.0], vec![1.0]),
            (vec![1.0, -1e300, 0.0], vec![1.0]),
            // A stable pole so fast that the input's path underflows.
            (vec![1.0, 1e300, 144.73, 0.0], vec![1.41e7]),
            // Entries whose column sums overflow (the norm is inf).
            (vec![1.0, 1.7e308, 1.7e308, 0.0], vec![20.0]),
        ] {
            let p = PlantConfig {
                sm: TransferFunction::new(num, den.clone()),
                ..PlantConfig::default()
            };
            p.validate().unwrap();
            // The modal form is only offered where the companion form is
            // finite (a split of such a model can stay finite and still
            // lose a pole to rounding).
            for choice in [RealisationChoice::Companion, RealisationChoice::Modal] {
                let e = p.discretise_checked(1e-3, choice).unwrap_err();
                assert_eq!(e.field, "plant.sm", "{den:?}: {e}");
                assert_eq!(e.kind, crate::error::ErrorKind::Plant);
            }
        }
        assert!(PlantConfig::default()
            .discretise_checked(1e-3, RealisationChoice::Modal)
            .is_ok());
        // A finite model on which nalgebra's own choice of squarings
        // overflowed and never ended (found by the property test).
        let p = PlantConfig {
            x: TransferFunction::new(
                vec![1.5e10, 1.9],
                vec![-5.644_746_303_421_462e16, 1e6, 1.0, 0.0],
            ),
            ..PlantConfig::default()
        };
        let d = p
            .discretise_checked(1e-3, RealisationChoice::Modal)
            .unwrap();
        assert!(d.x.ad.iter().all(|v| v.is_finite()));
    }

    #[test]
    fn first_order_closed_form() {
        // 1/(s+a): Ad = e^{-a ts}, Bd = (1-e^{-a ts})/a.
        let tf = TransferFunction::new(vec![1.0], vec![1.0, 2.0]);
        let d = DiscreteSiso::zoh(&tf, 0.1);
        assert!((d.ad[0] - (-0.2f64).exp()).abs() < 1e-15);
        assert!((d.bd[0] - (1.0 - (-0.2f64).exp()) / 2.0).abs() < 1e-15);
    }

    #[test]
    fn double_integrator_closed_form() {
        // 1/s^2 step: y(t) = t^2/2 exactly at samples.
        let tf = TransferFunction::new(vec![1.0], vec![1.0, 0.0, 0.0]);
        let y = open_loop(&tf, 0.01, RealisationChoice::Modal, &vec![1.0; 101]).unwrap();
        for (k, yk) in y.iter().enumerate() {
            let t = k as f64 * 0.01;
            assert!((yk - t * t / 2.0).abs() < 1e-12, "k={k} {yk}");
        }
    }

    #[test]
    fn rejects_improper() {
        let tf = TransferFunction::new(vec![1.0, 0.0], vec![1.0, 1.0]);
        let e = tf.validate("plant.x").unwrap_err();
        assert!(e.to_string().contains("strictly proper"), "{e}");
    }

    #[test]
    fn velocity_gains_of_paper_y_modes() {
        let p = PlantConfig::default();
        let g = |t: &TransferFunction| t.velocity_gain().unwrap();
        let common = (g(&p.mm) + g(&p.sm) + g(&p.ms) + g(&p.ss)) / 2.0;
        let diff_m = g(&p.mm) - g(&p.sm);
        let diff_s = g(&p.ms) - g(&p.ss);
        // differential mode u_M = -u_S = 1: y_M - y_S velocity gain.
        let diff = diff_m - diff_s;
        assert!((common - 19_400.0).abs() < 200.0, "{common}");
        assert!((diff + 129.0).abs() < 10.0, "{diff}");
    }

    #[test]
    fn lanes_equal_the_plain_plant_bitwise() {
        // Lanes driven by different inputs, against one PlantState each;
        // order 3 in N = 3 and N = 4 (zero-padded).
        let p = PlantConfig::default().discretise(1e-3, RealisationChoice::Modal);
        fn check<const N: usize>(p: &DiscretePlant) {
            let lanes = PlantLanes::<N, 3>::new(p).unwrap();
            let mut st = PlantLanes::<N, 3>::ZERO;
            let mut plain: Vec<PlantState> = (0..3).map(|_| PlantState::new(p)).collect();
            for k in 0..500 {
                let u = |l: usize, a: usize| ((k * (l + 1) + 7 * a) as f64 * 0.013).sin() * 3.0;
                let y = lanes.outputs(&st);
                for (l, ps) in plain.iter_mut().enumerate() {
                    let (x, ym, ys) = ps.outputs(p);
                    assert_eq!(
                        [x, ym, ys].map(f64::to_bits),
                        [y[0][l], y[1][l], y[2][l]].map(f64::to_bits),
                        "k={k} lane {l}"
                    );
                    ps.advance(p, u(l, 0), u(l, 1), u(l, 2));
                }
                let ua = |a: usize| std::array::from_fn(|l| u(l, a));
                lanes.advance(&mut st, &ua(0), &ua(1), &ua(2));
            }
        }
        check::<3>(&p);
        check::<4>(&p);
        assert!(PlantLanes::<2, 3>::new(&p).is_none());
        let c = PlantConfig::default().discretise(1e-3, RealisationChoice::Companion);
        check::<3>(&c);
        check::<4>(&c);
        // Every layout: diagonal (orders 1 and 2), a trailing 2 x 2 block, a
        // 3 x 3 block beside the integrator, and the companion form.
        let t = |num: &[f64], den: &[f64]| TransferFunction::new(num.to_vec(), den.to_vec());
        let mixed = PlantConfig {
            x: t(&[2.0, 3.0], &[1.0, 3.0, 2.0]),
            mm: t(&[1e9], &[1.0, 600.0, 90_000.0, 0.0]),
            ms: t(&[4.0], &[1.0, 0.0]),
            ss: t(&[1e9], &[1.0, 20.0, 300.0, 1000.0, 0.0]),
            sm: t(&[3.0], &[1.0, 2.0, 0.0, 0.0]),
        }
        .discretise(1e-3, RealisationChoice::Modal);
        let kinds = mixed.realisations().map(|(_, r)| r);
        assert_eq!(
            kinds,
            [
                Realisation::Modal,
                Realisation::ModalBlock,
                Realisation::Modal,
                Realisation::ModalBlock,
                Realisation::Companion
            ]
        );
        assert_eq!(mixed.ss.diag, 1);
        check::<4>(&mixed);
    }
}

#[cfg(test)]
mod realisation_tests {
    use super::*;

    fn tf(num: &[f64], den: &[f64]) -> TransferFunction {
        TransferFunction::new(num.to_vec(), den.to_vec())
    }

    fn realised(num: &[f64], den: &[f64]) -> DiscreteSiso {
        DiscreteSiso::realise(&tf(num, den), 1e-3, RealisationChoice::Modal)
    }

    /// Step response of `d`.
    fn step(d: &DiscreteSiso, n: usize) -> Vec<f64> {
        let mut st = SisoState::new(d.n);
        (0..n)
            .map(|_| {
                let y = st.output(d);
                st.advance(d, 1.0);
                y
            })
            .collect()
    }

    #[test]
    fn paper_models_take_the_modal_form_ss_keeps_its_complex_pair_in_a_block() {
        let p = PlantConfig::default().discretise(1e-3, RealisationChoice::Modal);
        let names = p.realisations().map(|(k, r)| (k, r.name()));
        assert_eq!(
            names,
            [
                ("x", "modal"),
                ("mm", "modal"),
                ("ms", "modal"),
                ("ss", "modal-block"),
                ("sm", "modal"),
            ]
        );
        // T_SS: the integrator alone, the complex pair one 2 x 2 block.
        assert_eq!((p.ss.n, p.ss.diag), (3, 1));
        assert_eq!((p.x.n, p.x.diag), (3, 3));
        // The integrator's mode: a = 1, b = ts, weight K / a0.
        assert_eq!((p.x.ad[0], p.x.bd[0]), (1.0, 1e-3));
        assert!((p.x.c[0] - 1.41e7 / 144.73).abs() < 1e-9);
        let c = PlantConfig::default().discretise(1e-3, RealisationChoice::Companion);
        assert!(c
            .realisations()
            .iter()
            .all(|(_, r)| *r == Realisation::Companion));
    }

    #[test]
    fn a_zero_numerator_is_a_zero_model_whose_companion_form_gave_plus_zero() {
        let den = PlantConfig::default().ms.den;
        for num in [vec![0.0], vec![0.0, -0.0, 0.0]] {
            for choice in [RealisationChoice::Modal, RealisationChoice::Companion] {
                let d = DiscreteSiso::realise(&tf(&num, &den), 1e-3, choice);
                assert_eq!(
                    (d.realisation, d.n, d.realisation.name()),
                    (Realisation::Zero, 0, "zero")
                );
                assert_eq!(SisoState::new(0).output(&d).to_bits(), 0.0f64.to_bits());
            }
            // The form the loops ran before: its output is +0 at every
            // sample of a 10 s run under a random +-10 V input.
            let c = DiscreteSiso::zoh(&tf(&num, &den), 1e-3);
            assert_eq!(c.n, 3);
            let mut st = SisoState::new(3);
            let mut seed = 12345u64;
            for _ in 0..10_001 {
                assert_eq!(st.output(&c).to_bits(), 0.0f64.to_bits());
                seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
                st.advance(
                    &c,
                    20.0 * ((seed >> 11) as f64 / (1u64 << 53) as f64) - 10.0,
                );
            }
            assert!(st.x.iter().any(|&x| x != 0.0), "the states move");
        }
        // The lane form skips the model: its output is +0 too.
        let lanes = SisoLanes::<3, 4>::new(&DiscreteSiso::zero()).unwrap();
        let mut x = [[1.0; 4]; 3];
        lanes.advance(&mut x, &[1.0; 4]);
        assert_eq!(lanes.output(&x).map(f64::to_bits), [0.0f64.to_bits(); 4]);
    }

    #[test]
    fn poles_that_cannot_be_split_safely_stay_together() {
        // A repeated pole, and two 1e-9 apart (relative): one block beside
        // the integrator.
        for den in [
            [1.0, 600.0, 90_000.0, 0.0],
            [1.0, 300.0 * (2.0 + 1e-9), 300.0 * 300.0 * (1.0 + 1e-9), 0.0],
        ] {
            let d = realised(&[1e9], &den);
            assert_eq!(
                (d.realisation, d.diag),
                (Realisation::ModalBlock, 1),
                "{den:?}"
            );
        }
        // Two poles at the origin, a complex pair and nothing to split off,
        // and a slow pole beside the integrator (the split's residues cancel):
        // the companion form.
        for den in [
            vec![1.0, 2.0, 0.0, 0.0],
            vec![1.0, 2.0, 5.0],
            vec![1.0, 1e-9, 0.0],
        ] {
            assert_eq!(
                realised(&[1e9], &den).realisation,
                Realisation::Companion,
                "{den:?}"
            );
        }
        // Distinct real poles, with and without an integrator, a zero, and
        // a first-order model: modal.
        for (num, den) in [
            (vec![2.0, 3.0], vec![1.0, 3.0, 2.0]),
            (vec![5.0, 1.0, 2.0], vec![1.0, 9.0, 14.0, 0.0]),
            (vec![4.0], vec![2.0, 8.0]),
            (vec![4.0], vec![1.0, 0.0]),
        ] {
            let d = realised(&num, &den);
            assert_eq!(
                (d.realisation, d.diag),
                (Realisation::Modal, d.n),
                "{den:?}"
            );
        }
    }

    #[test]
    fn the_split_amplification_tells_cancelling_residues_apart() {
        // Poles 1e-5 apart (relative) beside the integrator: residues near
        // 1e4 times the output, beyond the limit; 30 % apart: near 1.
        let near = [1.0, 300.0 * (2.0 + 1e-5), 300.0 * 300.0 * (1.0 + 1e-5), 0.0];
        let far = [1.0, 300.0 * 2.3, 300.0 * 300.0 * 1.3, 0.0];
        let split = |den: &[f64]| {
            let q = den.iter().map(|v| v / den[0]).collect::<Vec<_>>();
            let (modes, _) = modal_parts(&[1e9], &q, 1e-3).remove(0);
            assert_eq!(modes.len(), 3);
            modal_amplification(&DiscreteSiso::assemble(&modes, None))
        };
        let (a_near, a_far) = (split(&near), split(&far));
        assert!(a_near > MAX_MODAL_AMPLIFICATION, "{a_near}");
        assert!(a_far < 3.0, "{a_far}");
        assert_eq!(realised(&[1e9], &near).realisation, Realisation::ModalBlock);
    }

    #[test]
    fn every_realisation_gives_the_same_response() {
        // The companion form as the yardstick (scipy's agreement with both
        // is tested from Python).
        for (num, den) in [
            (vec![1.41e7], vec![1.0, 76.1, 144.73, 0.0]),
            (vec![1.804e9], vec![1.0, 862.93, 1.862e5, 0.0]),
            (vec![5.0, 1.0, 2.0], vec![1.0, 9.0, 14.0, 0.0]),
            (vec![2.0, 3.0], vec![1.0, 3.0, 2.0]),
            (vec![1e9], vec![1.0, 600.0, 90_000.0, 0.0]),
        ] {
            let t = tf(&num, &den);
            let m = step(
                &DiscreteSiso::realise(&t, 1e-3, RealisationChoice::Modal),
                10_001,
            );
            let c = step(&DiscreteSiso::zoh(&t, 1e-3), 10_001);
            let scale = c.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            let worst = m
                .iter()
                .zip(&c)
                .fold(0.0f64, |a, (x, y)| a.max((x - y).abs()));
            assert!(worst <= 1e-12 * scale, "{den:?}: {worst} of {scale}");
        }
    }
}
