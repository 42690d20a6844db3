//! LTI plant models: transfer functions, their state-space realisation and the
//! exact zero-order-hold discretisation (specification §2).
//!
//! A transfer function is realised in controllable canonical form (the form
//! `scipy.signal.tf2ss` returns) and discretised through the matrix exponential
//! of the augmented matrix `[[A, B], [0, 0]] * ts`, so the only approximation is
//! floating point. The discrete systems model *deviations* from the start
//! point: the carriages begin at rest with zero state, and the simulator adds
//! the reference's start point to each output.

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

/// Highest model order accepted (the paper's are 3): a higher order costs
/// its square per sample and is no gantry axis.
pub const MAX_PLANT_ORDER: usize = 20;

/// Exact ZOH discretisation of one SISO model: `x+ = Ad x + Bd u`, `y = C x`.
#[derive(Debug, Clone, PartialEq)]
pub struct DiscreteSiso {
    pub n: usize,
    /// Row-major `n x n`.
    pub ad: Vec<f64>,
    pub bd: Vec<f64>,
    pub c: Vec<f64>,
}

impl DiscreteSiso {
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
        }
    }

    /// [`Self::zoh`], refusing a model whose discretisation is not finite in
    /// `f64` (coefficients so large or small that the realisation or its
    /// matrix exponential overflows), naming it as `field`.
    pub fn zoh_checked(tf: &TransferFunction, ts: f64, field: &str) -> Result<DiscreteSiso> {
        let d = Self::zoh(tf, ts);
        if !d.ad.iter().chain(&d.bd).chain(&d.c).all(|v| v.is_finite()) {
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
            v = (0..d.n)
                .map(|i| (0..d.n).map(|j| d.ad[i * d.n + j] * v[j]).sum())
                .collect();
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
        let n = self.n;
        for i in 0..n {
            let row = &self.ad[i * n..(i + 1) * n];
            let mut acc = self.bd[i] * u;
            for j in 0..n {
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

    pub fn discretise(&self, ts: f64) -> DiscretePlant {
        DiscretePlant {
            x: DiscreteSiso::zoh(&self.x, ts),
            mm: DiscreteSiso::zoh(&self.mm, ts),
            ms: DiscreteSiso::zoh(&self.ms, ts),
            ss: DiscreteSiso::zoh(&self.ss, ts),
            sm: DiscreteSiso::zoh(&self.sm, ts),
        }
    }

    /// [`Self::discretise`], refusing a model whose discretisation is not
    /// finite (see [`DiscreteSiso::zoh_checked`]), naming the model.
    pub fn discretise_checked(&self, ts: f64) -> Result<DiscretePlant> {
        Ok(DiscretePlant {
            x: DiscreteSiso::zoh_checked(&self.x, ts, "plant.x")?,
            mm: DiscreteSiso::zoh_checked(&self.mm, ts, "plant.mm")?,
            ms: DiscreteSiso::zoh_checked(&self.ms, ts, "plant.ms")?,
            ss: DiscreteSiso::zoh_checked(&self.ss, ts, "plant.ss")?,
            sm: DiscreteSiso::zoh_checked(&self.sm, ts, "plant.sm")?,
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
pub fn open_loop(tf: &TransferFunction, ts: f64, u: &[f64]) -> Result<Vec<f64>> {
    tf.validate("tf")?;
    crate::error::check_positive(crate::error::ErrorKind::Config, "ts", ts)?;
    let sys = DiscreteSiso::zoh_checked(tf, ts, "tf")?;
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
/// `N` (the padding leaves the output unchanged). Each coefficient is repeated
/// across the lanes, so every product takes its coefficient as a vector
/// operand. Per lane, the same operations in the same order as
/// [`DiscreteSiso::output`] and [`DiscreteSiso::advance`].
#[derive(Debug, Clone, Copy)]
pub struct SisoLanes<const N: usize, const L: usize> {
    ad: [[[f64; L]; N]; N],
    bd: [[f64; L]; N],
    c: [[f64; L]; N],
}

impl<const N: usize, const L: usize> SisoLanes<N, L> {
    /// `None` when the model's order exceeds `N`.
    pub fn new(d: &DiscreteSiso) -> Option<Self> {
        if d.n > N {
            return None;
        }
        let mut s = SisoLanes {
            ad: [[[0.0; L]; N]; N],
            bd: [[0.0; L]; N],
            c: [[0.0; L]; N],
        };
        for i in 0..d.n {
            for j in 0..d.n {
                s.ad[i][j] = [d.ad[i * d.n + j]; L];
            }
            s.bd[i] = [d.bd[i]; L];
            s.c[i] = [d.c[i]; L];
        }
        Some(s)
    }

    #[inline(always)]
    pub fn output(&self, x: &[[f64; L]; N]) -> [f64; L] {
        let mut y = [0.0; L];
        for i in 0..N {
            for l in 0..L {
                y[l] += self.c[i][l] * x[i][l];
            }
        }
        y
    }

    #[inline(always)]
    pub fn advance(&self, x: &mut [[f64; L]; N], u: &[f64; L]) {
        let mut t = [[0.0; L]; N];
        for (i, ti) in t.iter_mut().enumerate() {
            let mut acc: [f64; L] = std::array::from_fn(|l| self.bd[i][l] * u[l]);
            for (j, xj) in x.iter().enumerate() {
                for l in 0..L {
                    acc[l] += self.ad[i][j][l] * xj[l];
                }
            }
            *ti = acc;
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
            let e = p.discretise_checked(1e-3).unwrap_err();
            assert_eq!(e.field, "plant.sm", "{den:?}: {e}");
            assert_eq!(e.kind, crate::error::ErrorKind::Plant);
        }
        assert!(PlantConfig::default().discretise_checked(1e-3).is_ok());
        // A finite model on which nalgebra's own choice of squarings
        // overflowed and never ended (found by the property test).
        let p = PlantConfig {
            x: TransferFunction::new(
                vec![1.5e10, 1.9],
                vec![-5.644_746_303_421_462e16, 1e6, 1.0, 0.0],
            ),
            ..PlantConfig::default()
        };
        let d = p.discretise_checked(1e-3).unwrap();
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
        let y = open_loop(&tf, 0.01, &vec![1.0; 101]).unwrap();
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
        let p = PlantConfig::default().discretise(1e-3);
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
    }
}
