//! Output-error identification of one continuous transfer function from
//! sampled input-output data, for the headless binary
//! (`gantry-tune identify`).
//!
//! The method is the Python package's (`gantry_rs.identify`, which uses
//! scipy and is the reference the tests compare with): each candidate model
//! is simulated exactly under zero-order hold with the simulator's own
//! discretisation and the squared difference from the measured output is
//! minimised by Levenberg-Marquardt, in coordinates scaled so that every
//! parameter starts near 1. The start is the best of a discrete ARX
//! least-squares fit's poles and a grid of real pole sets, each with its
//! best numerator by linear least squares (the output is linear in the
//! numerator).

use crate::error::{Error, Result};
use crate::plant::{open_loop, RealisationChoice, TransferFunction};
use nalgebra::{Complex, DMatrix, DVector, Schur, SVD};

/// Iteration cap of every SVD and Schur decomposition here: nalgebra's
/// defaults iterate until convergence, which data with no information (an
/// all-zero output) or subnormal values can prevent for ever.
const MAX_NITER: usize = 10_000;

/// A model structure: `n_poles` poles in total (the integrator's included),
/// `n_zeros` zeros, and whether one pole sits at the origin.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Structure {
    pub n_poles: usize,
    pub n_zeros: usize,
    pub integrator: bool,
}

/// The named structures (the Python package's `STRUCTURES`).
pub const STRUCTURE_NAMES: [&str; 3] = ["integrator+2", "integrator+1", "integrator+3"];

impl Structure {
    /// `"integrator+2"` is the paper's `K / (s (s^2 + a1 s + a0))`.
    pub fn named(name: &str) -> Result<Structure> {
        let n_poles = match name {
            "integrator+1" => 2,
            "integrator+2" => 3,
            "integrator+3" => 4,
            _ => {
                return Err(Error::config(
                    "structure",
                    format!("unknown {name:?}; valid: {}", STRUCTURE_NAMES.join(", ")),
                ))
            }
        };
        Ok(Structure {
            n_poles,
            n_zeros: 0,
            integrator: true,
        })
    }

    /// Poles other than the integrator's: the denominator's free coefficients.
    fn free(&self) -> usize {
        self.n_poles - usize::from(self.integrator)
    }

    /// Number of model parameters: the numerator's and the free denominator's.
    pub fn n_params(&self) -> usize {
        self.n_zeros + 1 + self.free()
    }

    /// The model of a parameter vector `(b_nz .. b_0, a_{k-1} .. a_0)`; the
    /// denominator is monic, with a trailing 0 for the integrator.
    pub fn tf(&self, theta: &[f64]) -> TransferFunction {
        let nb = self.n_zeros + 1;
        let mut den = Vec::with_capacity(self.n_poles + 1);
        den.push(1.0);
        den.extend_from_slice(&theta[nb..nb + self.free()]);
        if self.integrator {
            den.push(0.0);
        }
        TransferFunction::new(theta[..nb].to_vec(), den)
    }

    /// Parameter names, as the Python package gives them.
    pub fn names(&self) -> Vec<String> {
        let b = (0..=self.n_zeros).rev().map(|i| format!("b{i}"));
        let a = (0..self.free()).rev().map(|i| format!("a{i}"));
        b.chain(a).collect()
    }
}

/// How the output's starting level is handled.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Offset {
    /// A constant output offset is fitted with the model (the default).
    Fit,
    /// The output is taken relative to its first sample.
    Initial,
    /// The record starts at 0.
    None,
}

impl Offset {
    pub fn parse(s: &str) -> Result<Offset> {
        match s {
            "fit" => Ok(Offset::Fit),
            "initial" => Ok(Offset::Initial),
            "none" => Ok(Offset::None),
            _ => Err(Error::config(
                "offset",
                format!("must be \"fit\", \"initial\" or \"none\", got {s:?}"),
            )),
        }
    }
}

#[derive(Clone, Copy, Debug)]
pub struct Options {
    pub structure: Structure,
    pub offset: Offset,
    /// Fit a constant input bias (V) too.
    pub input_bias: bool,
    /// Output units per count: `y` is multiplied by it.
    pub resolution: f64,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            structure: Structure::named("integrator+2").expect("a named structure"),
            offset: Offset::Fit,
            input_bias: false,
            resolution: 1.0,
        }
    }
}

/// An identified model and how well it fits.
#[derive(Clone, Debug)]
pub struct Identification {
    pub tf: TransferFunction,
    pub names: Vec<String>,
    pub values: Vec<f64>,
    /// Standard deviations from the Jacobian at the optimum, `s^2 (J^T J)^-1`.
    pub std: Vec<f64>,
    /// `100 (1 - |y - y_fit| / |y - mean(y)|)`: 100 is exact.
    pub nrmse: f64,
    pub offset: f64,
    pub input_bias: f64,
    /// Sampling period (s).
    pub ts: f64,
    /// Model simulations the fit ran.
    pub evaluations: usize,
}

/// Fit `opts.structure` to the samples `(t, u, y)`: `t` in seconds, evenly
/// spaced; `u` held between samples; `y` in output units (times
/// `opts.resolution`). Data it cannot use is refused naming the field.
pub fn identify(t: &[f64], u: &[f64], y: &[f64], opts: &Options) -> Result<Identification> {
    for (name, v) in [("t", t), ("u", u), ("y", y)] {
        if let Some(k) = v.iter().position(|x| !x.is_finite()) {
            let count = v.iter().filter(|x| !x.is_finite()).count();
            return Err(Error::config(
                name,
                format!("must be finite, got {} at sample {k} ({count} such)", v[k]),
            ));
        }
    }
    if !(opts.resolution.is_finite() && opts.resolution > 0.0) {
        return Err(Error::config(
            "resolution",
            format!("must be a positive number, got {}", opts.resolution),
        ));
    }
    let st = opts.structure;
    if !(1..=6).contains(&st.n_poles) || st.n_zeros >= st.n_poles {
        return Err(Error::config(
            "structure",
            format!(
                "need 1 to 6 poles and fewer zeros than poles, got {} and {}",
                st.n_poles, st.n_zeros
            ),
        ));
    }
    let n = t.len();
    check_length(n)?;
    if u.len() != n || y.len() != n {
        return Err(Error::config(
            "u, y",
            format!(
                "must have one value per sample of t ({n}), got {} and {}",
                u.len(),
                y.len()
            ),
        ));
    }
    let fit_offset = opts.offset == Offset::Fit;
    let n_par = st.n_poles + st.n_zeros + usize::from(fit_offset) + usize::from(opts.input_bias);
    let need = (20 * n_par).max(50);
    if n < need {
        return Err(Error::config(
            "t",
            format!("{n} samples are too few to fit {n_par} parameters (need at least {need})"),
        ));
    }
    let ts = sampling_period(t)?;
    let (lo, hi) = u
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    if lo == hi {
        return Err(Error::config(
            "u",
            "the input is constant, so it excites nothing; use a step from rest, a PRBS or \
             any signal that varies",
        ));
    }
    check_output(y, "")?;
    let mut y: Vec<f64> = y.iter().map(|v| v * opts.resolution).collect();
    check_output(&y, " after the resolution")?;
    if opts.offset == Offset::Initial {
        let y0 = y[0];
        y.iter_mut().for_each(|v| *v -= y0);
    }
    let fit = Fitter {
        st,
        ts,
        u,
        y: &y,
        fit_offset,
        fit_bias: opts.input_bias,
        evaluations: std::cell::Cell::new(0),
    };
    fit.run()
}

/// More samples than a fit takes (the simulator's limit).
pub fn check_length(n: usize) -> Result<()> {
    if n as f64 > crate::config::MAX_SAMPLES {
        return Err(Error::config(
            "t",
            format!(
                "{n} samples are more than the {:.0e} a fit takes (the simulator's limit); \
                 decimate the record",
                crate::config::MAX_SAMPLES
            ),
        ));
    }
    Ok(())
}

/// Outputs no fit can use: not finite, not varying, or so small or large
/// that their squares leave the floating-point range (a fit sums them).
pub fn check_output(y: &[f64], when: &str) -> Result<()> {
    if let Some(k) = y.iter().position(|v| !v.is_finite()) {
        return Err(Error::config(
            "y",
            format!(
                "is not finite{when} at sample {k} ({}); check the resolution",
                y[k]
            ),
        ));
    }
    let (lo, hi) = y
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    if lo == hi {
        return Err(Error::config(
            "y",
            format!(
                "the output does not vary{when} (every sample is {lo}), so it holds no \
                 response to identify; check the column and the sensor"
            ),
        ));
    }
    let (small, large) = (1e-150, 1e150);
    let spread = hi - lo;
    if !(small..=large).contains(&spread) {
        return Err(Error::config(
            "y",
            format!(
                "the output spans {spread:e}{when}, outside the {small:e} to {large:e} a fit \
                 can square; give a resolution that turns it into micrometres"
            ),
        ));
    }
    Ok(())
}

fn sampling_period(t: &[f64]) -> Result<f64> {
    let mut d: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    let mut sorted = d.clone();
    sorted.sort_by(f64::total_cmp);
    let m = sorted.len();
    let ts = if m % 2 == 1 {
        sorted[m / 2]
    } else {
        0.5 * (sorted[m / 2 - 1] + sorted[m / 2])
    };
    if ts <= 0.0 {
        return Err(Error::config("t", "must increase"));
    }
    d.iter_mut().for_each(|x| *x = (*x - ts).abs());
    let worst = d.iter().cloned().fold(0.0, f64::max);
    if worst > 1e-3 * ts {
        return Err(Error::config(
            "t",
            format!(
                "must be evenly sampled (ZOH data); the period is {ts} s but a step differs \
                 from it by {worst} s"
            ),
        ));
    }
    Ok(ts)
}

/// Least squares of `y` over the columns of `m` (n x p): the
/// coefficients by SVD and the residual sum of squares.
fn lstsq(m: &DMatrix<f64>, y: &DVector<f64>) -> Option<(DVector<f64>, f64)> {
    let svd = SVD::try_new(m.clone(), true, true, f64::EPSILON, MAX_NITER)?;
    let eps = f64::EPSILON * (m.nrows().max(m.ncols()) as f64) * svd.singular_values.max();
    let b = svd.solve(y, eps).ok()?;
    let r = y - m * &b;
    let rss = r.norm_squared();
    (rss.is_finite() && b.iter().all(|v| v.is_finite())).then_some((b, rss))
}

/// Real coefficients (highest power first, monic) of `prod (s - p)`.
fn poly(poles: &[Complex<f64>]) -> Vec<f64> {
    let mut c = vec![Complex::new(1.0, 0.0)];
    for &p in poles {
        let mut next = vec![Complex::new(0.0, 0.0); c.len() + 1];
        for (i, &ci) in c.iter().enumerate() {
            next[i] += ci;
            next[i + 1] -= ci * p;
        }
        c = next;
    }
    c.iter().map(|z| z.re).collect()
}

/// Roots of the monic polynomial `z^n + c_1 z^(n-1) + .. + c_n`: the
/// eigenvalues of its companion matrix.
fn roots(c: &[f64]) -> Option<Vec<Complex<f64>>> {
    let n = c.len();
    let mut m = DMatrix::<f64>::zeros(n, n);
    for j in 0..n {
        m[(0, j)] = -c[j];
    }
    for i in 1..n {
        m[(i, i - 1)] = 1.0;
    }
    let schur = Schur::try_new(m, f64::EPSILON, MAX_NITER)?;
    Some(schur.complex_eigenvalues().iter().cloned().collect())
}

struct Fitter<'a> {
    st: Structure,
    ts: f64,
    u: &'a [f64],
    y: &'a [f64],
    fit_offset: bool,
    fit_bias: bool,
    evaluations: std::cell::Cell<usize>,
}

impl Fitter<'_> {
    fn simulate(&self, tf: &TransferFunction, bias: f64) -> Option<Vec<f64>> {
        self.evaluations.set(self.evaluations.get() + 1);
        let out = if bias == 0.0 {
            open_loop(tf, self.ts, RealisationChoice::Modal, self.u)
        } else {
            let ub: Vec<f64> = self.u.iter().map(|v| v + bias).collect();
            open_loop(tf, self.ts, RealisationChoice::Modal, &ub)
        };
        out.ok().filter(|v| v.iter().all(|x| x.is_finite()))
    }

    /// Continuous poles of a discrete ARX(n, n) least-squares fit.
    fn arx_poles(&self, n: usize) -> Option<Vec<Complex<f64>>> {
        let (u, y) = (self.u, self.y);
        let rows = y.len() - n;
        if rows <= 2 * n {
            return None;
        }
        let phi = DMatrix::from_fn(rows, 2 * n, |r, c| {
            let k = r + n;
            if c < n {
                -y[k - (c + 1)]
            } else {
                u[k - (c - n + 1)]
            }
        });
        let rhs = DVector::from_fn(rows, |r, _| y[r + n]);
        let (theta, _) = lstsq(&phi, &rhs)?;
        let z = roots(&theta.as_slice()[..n])?;
        if z.iter()
            .any(|z| z.norm() < 1e-12 || (z.im.abs() < 1e-12 && z.re <= 0.0))
        {
            return None;
        }
        Some(z.iter().map(|z| z.ln() / self.ts).collect())
    }

    /// Candidate starting denominators: the ARX fit's poles and a grid of
    /// real pole sets from 1 rad/s to a third of the Nyquist frequency.
    fn starts(&self) -> Vec<Vec<f64>> {
        let st = self.st;
        let k = st.free();
        let den = |poles: &[Complex<f64>]| {
            let mut d = poly(poles);
            if st.integrator {
                d.push(0.0);
            }
            d.iter().all(|v| v.is_finite()).then_some(d)
        };
        let mut out = Vec::new();
        if let Some(mut s) = self.arx_poles(st.n_poles) {
            if st.integrator {
                s.sort_by(|a, b| a.norm().total_cmp(&b.norm()));
                s.remove(0);
            }
            for p in s.iter_mut() {
                if p.re >= 0.0 {
                    *p = Complex::new(-p.re.abs() - 1.0, p.im);
                }
            }
            out.extend(den(&s));
        }
        if k == 0 {
            out.extend(den(&[]));
            return out;
        }
        let top = (std::f64::consts::PI / self.ts / 3.0).log10();
        let grid: Vec<f64> = (0..10)
            .map(|i| -(10f64.powf(top * i as f64 / 9.0)))
            .collect();
        // Combinations with replacement of k grid values (indices non-decreasing).
        let mut idx = vec![0usize; k];
        loop {
            let poles: Vec<Complex<f64>> =
                idx.iter().map(|&i| Complex::new(grid[i], 0.0)).collect();
            out.extend(den(&poles));
            let Some(j) = (0..k).rev().find(|&j| idx[j] < grid.len() - 1) else {
                break;
            };
            idx[j] += 1;
            let v = idx[j];
            idx[j + 1..].iter_mut().for_each(|x| *x = v);
        }
        out
    }

    /// The best numerator for a denominator: coefficients and the RSS.
    fn numerator(&self, den: &[f64]) -> Option<(Vec<f64>, f64)> {
        let nz = self.st.n_zeros;
        let n = self.y.len();
        let mut m = DMatrix::<f64>::zeros(n, nz + 1);
        for (c, j) in (0..=nz).rev().enumerate() {
            let mut num = vec![1.0];
            num.extend(std::iter::repeat_n(0.0, j));
            let col = self.simulate(&TransferFunction::new(num, den.to_vec()), 0.0)?;
            m.set_column(c, &DVector::from_vec(col));
        }
        let (b, rss) = lstsq(&m, &DVector::from_column_slice(self.y))?;
        Some((b.as_slice().to_vec(), rss))
    }

    fn run(&self) -> Result<Identification> {
        let st = self.st;
        let k = st.free();
        let mut best: Option<(f64, Vec<f64>)> = None;
        for den in self.starts() {
            if let Some((b, rss)) = self.numerator(&den) {
                if best.as_ref().is_none_or(|(r, _)| rss < *r) {
                    let mut th = b;
                    th.extend_from_slice(&den[1..1 + k]);
                    best = Some((rss, th));
                }
            }
        }
        let Some((_, start)) = best else {
            return Err(Error::config(
                "y",
                "no starting model could be simulated on this data",
            ));
        };
        let npar = start.len();
        let mut x0 = start.clone();
        if self.fit_offset {
            x0.push(0.0);
        }
        if self.fit_bias {
            x0.push(0.0);
        }
        let mut scale: Vec<f64> = x0
            .iter()
            .map(|v| if *v != 0.0 { v.abs() } else { 1.0 })
            .collect();
        let std_of = |v: &[f64]| {
            let m = v.iter().sum::<f64>() / v.len() as f64;
            (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / v.len() as f64).sqrt()
        };
        if self.fit_offset {
            scale[npar] = std_of(self.y).max(1e-12);
        }
        if self.fit_bias {
            let last = scale.len() - 1;
            scale[last] = std_of(self.u).max(1e-12);
        }
        let split = |z: &[f64]| {
            let x: Vec<f64> = z.iter().zip(&scale).map(|(a, s)| a * s).collect();
            let off = if self.fit_offset { x[npar] } else { 0.0 };
            let bias = if self.fit_bias { x[x.len() - 1] } else { 0.0 };
            (x[..npar].to_vec(), off, bias)
        };
        let residual = |z: &[f64]| -> DVector<f64> {
            let (th, off, bias) = split(z);
            match self.simulate(&st.tf(&th), bias) {
                Some(yh) => DVector::from_fn(self.y.len(), |i, _| self.y[i] - (yh[i] + off)),
                None => DVector::from_element(self.y.len(), 1e30),
            }
        };
        let z = levenberg_marquardt(
            &residual,
            x0.iter().zip(&scale).map(|(x, s)| x / s).collect(),
            200 * (x0.len() + 1),
        );
        let r = residual(&z);
        let (theta, offset, input_bias) = split(&z);
        let rss = r.norm_squared();
        let mean = self.y.iter().sum::<f64>() / self.y.len() as f64;
        let spread: f64 = self.y.iter().map(|v| (v - mean) * (v - mean)).sum();
        let nrmse = if spread > 0.0 {
            100.0 * (1.0 - (rss / spread).sqrt())
        } else {
            f64::NAN
        };
        // The covariance in the scaled coordinates, where J^T J is well
        // conditioned, then back to the parameters' units.
        let jac = jacobian(&residual, &z, &r);
        let s2 = rss / (self.y.len().saturating_sub(z.len())).max(1) as f64;
        let jtj = jac.transpose() * &jac;
        let tol = 1e-15 * jtj.norm();
        let cov = SVD::try_new(jtj, true, true, f64::EPSILON, MAX_NITER)
            .and_then(|svd| svd.pseudo_inverse(tol).ok())
            .unwrap_or_else(|| DMatrix::from_element(z.len(), z.len(), f64::NAN));
        let std = (0..npar)
            .map(|i| (s2 * cov[(i, i)]).max(0.0).sqrt() * scale[i])
            .collect();
        Ok(Identification {
            tf: st.tf(&theta),
            names: st.names(),
            values: theta,
            std,
            nrmse,
            offset,
            input_bias,
            ts: self.ts,
            evaluations: self.evaluations.get(),
        })
    }
}

/// Forward-difference Jacobian of `f` at `z` (where `f(z) = r`).
fn jacobian(f: &dyn Fn(&[f64]) -> DVector<f64>, z: &[f64], r: &DVector<f64>) -> DMatrix<f64> {
    let mut j = DMatrix::<f64>::zeros(r.len(), z.len());
    let mut zh = z.to_vec();
    for c in 0..z.len() {
        let h = f64::EPSILON.sqrt() * z[c].abs().max(1.0);
        zh[c] = z[c] + h;
        let rh = f(&zh);
        zh[c] = z[c];
        j.set_column(c, &((rh - r) / h));
    }
    j
}

/// Minimise `|f(z)|^2` from `z` by Levenberg-Marquardt (Marquardt's scaling
/// by the diagonal of `J^T J`), for at most about `max_evaluations` calls.
fn levenberg_marquardt(
    f: &dyn Fn(&[f64]) -> DVector<f64>,
    mut z: Vec<f64>,
    max_evaluations: usize,
) -> Vec<f64> {
    let p = z.len();
    let mut r = f(&z);
    let mut cost = r.norm_squared();
    let mut lambda = 1e-3;
    let mut evaluations = 1;
    while evaluations < max_evaluations {
        let j = jacobian(f, &z, &r);
        evaluations += p;
        let a = j.transpose() * &j;
        let g = j.transpose() * &r;
        let mut improved = false;
        while evaluations < max_evaluations && lambda < 1e16 {
            let mut m = a.clone();
            for i in 0..p {
                m[(i, i)] += lambda * if a[(i, i)] > 0.0 { a[(i, i)] } else { 1.0 };
            }
            let Some(step) = m.lu().solve(&(-&g)) else {
                lambda *= 10.0;
                continue;
            };
            let zn: Vec<f64> = z.iter().zip(step.iter()).map(|(a, b)| a + b).collect();
            let rn = f(&zn);
            evaluations += 1;
            let cn = rn.norm_squared();
            if cn < cost {
                let small = step.norm() <= 1e-15 * (DVector::from_column_slice(&z).norm() + 1e-15);
                let gain = cost - cn;
                z = zn;
                r = rn;
                cost = cn;
                lambda = (lambda / 10.0).max(1e-12);
                improved = true;
                if small || gain <= 1e-15 * cost {
                    return z;
                }
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    z
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A +-1 sequence holding each value `period` samples, signs from a
    /// 31-bit maximal-length LFSR.
    fn prbs(n: usize, period: usize) -> Vec<f64> {
        let mut state: u32 = 0x5eed_1234 & 0x7fff_ffff;
        let mut v = 1.0;
        (0..n)
            .map(|k| {
                if k % period == 0 {
                    let bit = ((state >> 30) ^ (state >> 27)) & 1;
                    state = ((state << 1) | bit) & 0x7fff_ffff;
                    v = if bit == 1 { 1.0 } else { -1.0 };
                }
                v
            })
            .collect()
    }

    fn data(tf: &TransferFunction, n: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let ts = 1e-3;
        let t: Vec<f64> = (0..n).map(|k| k as f64 * ts).collect();
        let u = prbs(n, 20);
        let y = open_loop(tf, ts, RealisationChoice::Modal, &u).unwrap();
        (t, u, y)
    }

    #[test]
    fn noise_free_data_gives_the_papers_models_back() {
        // The paper's eq. 8 and 9 (X and master-to-master), 4 s of PRBS.
        for (num, den) in [
            (vec![1.41e7], vec![1.0, 76.1, 144.73, 0.0]),
            (vec![1.032e9], vec![1.0, 676.71, 1.0681e5, 0.0]),
        ] {
            let truth = TransferFunction::new(num.clone(), den.clone());
            let (t, u, y) = data(&truth, 4000);
            let r = identify(&t, &u, &y, &Options::default()).unwrap();
            let want = [num[0], den[1], den[2]];
            for (got, want) in r.values.iter().zip(want) {
                assert!(((got - want) / want).abs() < 1e-6, "{got} against {want}");
            }
            assert!(r.nrmse > 99.9999, "{}", r.nrmse);
            assert!(r.offset.abs() < 1e-6 * y.iter().fold(0.0f64, |a, v| a.max(v.abs())));
            assert_eq!(r.names, ["b0", "a1", "a0"]);
        }
    }

    #[test]
    fn data_with_no_information_is_refused_by_name() {
        let truth = TransferFunction::new(vec![1.41e7], vec![1.0, 76.1, 144.73, 0.0]);
        let (t, u, y) = data(&truth, 2000);
        let zeros = vec![0.0; y.len()];
        let constant = vec![3.5; y.len()];
        let tiny: Vec<f64> = y.iter().map(|v| v * 1e-300).collect();
        for (out, what) in [
            (&zeros, "does not vary"),
            (&constant, "does not vary"),
            (&tiny, "spans"),
        ] {
            let e = identify(&t, &u, out, &Options::default()).unwrap_err();
            assert_eq!(e.field, "y");
            assert!(e.message.contains(what), "{}", e.message);
        }
        for (resolution, what) in [
            (1e308, "not finite after the resolution"),
            (1e-320, "after the resolution"),
        ] {
            let opts = Options {
                resolution,
                ..Options::default()
            };
            let e = identify(&t, &u, &y, &opts).unwrap_err();
            assert_eq!(e.field, "y", "{resolution}: {}", e.message);
            assert!(e.message.contains(what), "{}", e.message);
        }
        // One sample more than the simulator's limit, refused before any work.
        let n = crate::config::MAX_SAMPLES as usize + 1;
        let long = vec![0.0; n];
        let e = identify(&long, &long, &long, &Options::default()).unwrap_err();
        assert_eq!(e.field, "t");
        assert!(e.message.contains("decimate"), "{}", e.message);
    }

    #[test]
    fn a_structure_with_too_few_poles_fits_visibly_worse() {
        let truth = TransferFunction::new(vec![1.41e7], vec![1.0, 76.1, 144.73, 0.0]);
        let (t, u, y) = data(&truth, 4000);
        let right = identify(&t, &u, &y, &Options::default()).unwrap();
        let opts = Options {
            structure: Structure::named("integrator+1").unwrap(),
            ..Options::default()
        };
        let wrong = identify(&t, &u, &y, &opts).unwrap();
        assert!(
            wrong.nrmse < right.nrmse - 1.0,
            "{} {}",
            wrong.nrmse,
            right.nrmse
        );
    }

    #[test]
    fn degenerate_data_is_refused_naming_the_field() {
        let truth = TransferFunction::new(vec![1.41e7], vec![1.0, 76.1, 144.73, 0.0]);
        let (t, u, mut y) = data(&truth, 400);
        let o = Options::default();
        let field = |r: Result<Identification>| r.unwrap_err().field;
        assert_eq!(field(identify(&t, &vec![1.0; 400], &y, &o)), "u");
        assert_eq!(field(identify(&t[..40], &u[..40], &y[..40], &o)), "t");
        let mut uneven = t.clone();
        uneven[100] += 5e-4;
        assert_eq!(field(identify(&uneven, &u, &y, &o)), "t");
        assert_eq!(field(identify(&t, &u[..399], &y, &o)), "u, y");
        y[7] = f64::NAN;
        let e = identify(&t, &u, &y, &o).unwrap_err();
        assert_eq!(e.field, "y");
        assert!(e.message.contains("sample 7"), "{}", e.message);
        assert_eq!(
            Structure::named("integrator+9").unwrap_err().field,
            "structure"
        );
        assert_eq!(Offset::parse("drift").unwrap_err().field, "offset");
    }

    #[test]
    fn helpers_match_closed_forms() {
        // (s + 1)(s + 2)(s + 3) = s^3 + 6 s^2 + 11 s + 6.
        let p: Vec<Complex<f64>> = [-1.0, -2.0, -3.0]
            .iter()
            .map(|&x| Complex::new(x, 0.0))
            .collect();
        assert_eq!(poly(&p), vec![1.0, 6.0, 11.0, 6.0]);
        let mut r: Vec<f64> = roots(&[6.0, 11.0, 6.0])
            .unwrap()
            .iter()
            .map(|z| z.re)
            .collect();
        r.sort_by(f64::total_cmp);
        for (a, b) in r.iter().zip([-3.0, -2.0, -1.0]) {
            assert!((a - b).abs() < 1e-12);
        }
        // A complex pair: s^2 + 2 s + 5 has -1 +- 2j.
        let z = roots(&[2.0, 5.0]).unwrap();
        assert!(z
            .iter()
            .all(|z| (z.re + 1.0).abs() < 1e-12 && (z.im.abs() - 2.0).abs() < 1e-12));
    }
}
