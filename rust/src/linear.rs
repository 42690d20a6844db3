//! Loop diagnostics: each axis's loop linearised at the origin, with its
//! margins and the closed loop's stability.
//!
//! The controller of an axis is linearised as `u = u_scale (alpha + beta
//! I^lambda) (kE ke/e_scale + kdE kde/de_scale D^mu) e`: the fractional
//! operators as the filters the simulator runs (read off their own step,
//! [`crate::fractional::FracOp::state_space`]), the fuzzy controller by its
//! slopes at the origin along each input (`kE`, `kdE`: exact for the min
//! t-norm, whose surface is linear along each axis near the origin, and
//! the first-order terms for the product t-norm), saturation and
//! anti-windup off (the small-signal loop never saturates). A linear law
//! (PID, FOPID) is its own linearisation, `u = u_scale (kp/e_scale + kd/
//! de_scale D + ki/e_scale I) e` with its own operators. The plant is
//! the simulator's discrete model. The loop is broken at the controller's
//! input; `L(z)` is the return ratio, `S = 1 / (1 + L)`.
//!
//! Y is a two-input, two-output loop (the four models and the sync
//! architecture's mixing of the errors); its common mode (both carriages
//! together) and differential mode (against each other, what the
//! synchronisation error is) are the projections of its return ratio on
//! `(1, 1)` and `(1, -1)`; exact when the two sides are alike, a summary
//! otherwise. Stability is the whole linear loop's: every eigenvalue of the
//! closed loop's state matrix inside the unit circle.

use crate::config::{Config, Sync};
use crate::controller::{AxisController, Params};
use crate::error::{Error, Result};
use crate::fractional::FracOp;
use crate::plant::{DiscretePlant, DiscreteSiso};
use crate::sim::Candidate;
use nalgebra::{Complex, DMatrix};

/// A discrete linear system `x' = A x + B u`, `y = C x + D u`.
#[derive(Debug, Clone)]
pub struct Ss {
    pub a: DMatrix<f64>,
    pub b: DMatrix<f64>,
    pub c: DMatrix<f64>,
    pub d: DMatrix<f64>,
}

impl Ss {
    /// A static gain `k` (one input, one output, no state).
    pub fn gain(k: f64) -> Ss {
        Ss {
            a: DMatrix::zeros(0, 0),
            b: DMatrix::zeros(0, 1),
            c: DMatrix::zeros(1, 0),
            d: DMatrix::from_element(1, 1, k),
        }
    }

    pub fn states(&self) -> usize {
        self.a.nrows()
    }

    fn of_op(op: &FracOp) -> Ss {
        let (n, a, b, c, d) = op.state_space();
        Ss {
            a: DMatrix::from_row_slice(n, n, &a),
            b: DMatrix::from_column_slice(n, 1, &b),
            c: DMatrix::from_row_slice(1, n, &c),
            d: DMatrix::from_element(1, 1, d),
        }
    }

    fn of_siso(m: &DiscreteSiso) -> Ss {
        let n = m.n;
        Ss {
            a: DMatrix::from_row_slice(n, n, &m.ad[..n * n]),
            b: DMatrix::from_column_slice(n, 1, &m.bd[..n]),
            c: DMatrix::from_row_slice(1, n, &m.c[..n]),
            d: DMatrix::zeros(1, 1),
        }
    }

    /// `self` then `next` (the output of one the input of the other).
    pub fn then(&self, next: &Ss) -> Ss {
        let (n1, n2) = (self.states(), next.states());
        let mut a = DMatrix::zeros(n1 + n2, n1 + n2);
        a.view_mut((0, 0), (n1, n1)).copy_from(&self.a);
        a.view_mut((n1, 0), (n2, n1))
            .copy_from(&(&next.b * &self.c));
        a.view_mut((n1, n1), (n2, n2)).copy_from(&next.a);
        let mut b = DMatrix::zeros(n1 + n2, self.b.ncols());
        b.view_mut((0, 0), (n1, self.b.ncols())).copy_from(&self.b);
        b.view_mut((n1, 0), (n2, self.b.ncols()))
            .copy_from(&(&next.b * &self.d));
        let mut c = DMatrix::zeros(next.c.nrows(), n1 + n2);
        c.view_mut((0, 0), (next.c.nrows(), n1))
            .copy_from(&(&next.d * &self.c));
        c.view_mut((0, n1), (next.c.nrows(), n2)).copy_from(&next.c);
        Ss {
            a,
            b,
            c,
            d: &next.d * &self.d,
        }
    }

    /// `self + other` on the same input.
    pub fn plus(&self, other: &Ss) -> Ss {
        Self::stack(&[self, other], true)
    }

    /// The systems side by side: on one input summed (`sum`), or each on its
    /// own input and output (block diagonal).
    fn stack(parts: &[&Ss], sum: bool) -> Ss {
        let n: usize = parts.iter().map(|s| s.states()).sum();
        let (ni, no) = if sum {
            (parts[0].b.ncols(), parts[0].c.nrows())
        } else {
            (
                parts.iter().map(|s| s.b.ncols()).sum(),
                parts.iter().map(|s| s.c.nrows()).sum(),
            )
        };
        let (mut a, mut b, mut c, mut d) = (
            DMatrix::zeros(n, n),
            DMatrix::zeros(n, ni),
            DMatrix::zeros(no, n),
            DMatrix::zeros(no, ni),
        );
        let (mut k, mut i, mut o) = (0, 0, 0);
        for s in parts {
            let (m, pi, po) = (s.states(), s.b.ncols(), s.c.nrows());
            a.view_mut((k, k), (m, m)).copy_from(&s.a);
            b.view_mut((k, i), (m, pi)).copy_from(&s.b);
            c.view_mut((o, k), (po, m)).copy_from(&s.c);
            let mut dv = d.view_mut((o, i), (po, pi));
            dv += &s.d;
            k += m;
            if !sum {
                i += pi;
                o += po;
            }
        }
        Ss { a, b, c, d }
    }

    /// Each output times `k`.
    pub fn scaled(&self, k: f64) -> Ss {
        Ss {
            a: self.a.clone(),
            b: self.b.clone(),
            c: &self.c * k,
            d: &self.d * k,
        }
    }

    /// The transfer matrix at `z`: `C (z I - A)^-1 B + D`.
    pub fn at(&self, z: Complex<f64>) -> DMatrix<Complex<f64>> {
        let n = self.states();
        let cx = |m: &DMatrix<f64>| m.map(|v| Complex::new(v, 0.0));
        let d = cx(&self.d);
        if n == 0 {
            return d;
        }
        let m = DMatrix::<Complex<f64>>::identity(n, n) * z - cx(&self.a);
        let x = m.lu().solve(&cx(&self.b)).unwrap_or_else(|| {
            DMatrix::from_element(n, self.b.ncols(), Complex::new(f64::NAN, 0.0))
        });
        cx(&self.c) * x + d
    }

    /// The largest eigenvalue magnitude of `A` (0 without states).
    pub fn spectral_radius(&self) -> f64 {
        if self.states() == 0 {
            return 0.0;
        }
        self.a
            .clone()
            .complex_eigenvalues()
            .iter()
            .map(|l| l.norm())
            .fold(0.0, f64::max)
    }
}

/// The slopes of the fuzzy controller's surface at the origin along `E` and
/// `dE` (normalised units), by central differences.
pub fn fuzzy_slopes(f: &crate::fuzzy::Fuzzy) -> (f64, f64) {
    let h = 1e-6;
    (
        (f.eval(h, 0.0) - f.eval(-h, 0.0)) / (2.0 * h),
        (f.eval(0.0, h) - f.eval(0.0, -h)) / (2.0 * h),
    )
}

/// One axis controller linearised at the origin (module docs): input the
/// controller's input, output the voltage.
pub fn controller(c: &AxisController) -> Ss {
    match c {
        AxisController::Fofpid(f) if f.fuzzy => {
            let (se, sde) = fuzzy_slopes(&f.flc);
            let fuzzy = Ss::gain(se * f.ke_n).plus(&Ss::of_op(&f.d_mu).scaled(sde * f.kde_n));
            let out = Ss::gain(f.alpha).plus(&Ss::of_op(&f.i_lambda).scaled(f.beta));
            fuzzy.then(&out).scaled(f.scale.u_scale)
        }
        AxisController::Fofpid(f) => {
            // u_scale (alpha (ke_n + kde_n D) + beta ki_n I).
            let pd = Ss::gain(f.ke_n).plus(&Ss::of_op(&f.d_mu).scaled(f.kde_n));
            let i = Ss::of_op(&f.i_lambda).scaled(f.beta * f.ki_n);
            pd.scaled(f.alpha).plus(&i).scaled(f.scale.u_scale)
        }
    }
}

/// The sync architecture's map from the Y errors `(e_M, e_S)` to the Y
/// controllers' inputs (`e_sync = y_M - y_S = e_S - e_M`).
pub fn mixing(sync: Sync, kc: f64) -> [[f64; 2]; 2] {
    match sync {
        Sync::Parallel => [[1.0, 0.0], [0.0, 1.0]],
        Sync::MasterSlave => [[1.0, 0.0], [-1.0, 1.0]],
        Sync::CrossCoupled => [[1.0 + kc, -kc], [-kc, 1.0 + kc]],
    }
}

/// The linearised loops of one parameter vector under one config: each
/// controller and plant model on its own (their responses are multiplied
/// per frequency), and the Y loop's blocks for its closed loop.
pub struct Loops {
    /// X: the controller (its input to the voltage) and the plant.
    pub x_ctrl: Ss,
    pub x_plant: Ss,
    /// The master's and the slave's controllers.
    pub cm: Ss,
    pub cs: Ss,
    /// The Y models: `y_M = mm(u_M) + sm(u_S)`, `y_S = ms(u_M) + ss(u_S)`.
    pub mm: Ss,
    pub sm: Ss,
    pub ms: Ss,
    pub ss: Ss,
    /// The controllers' inputs from the Y errors.
    pub mix: [[f64; 2]; 2],
    pub ts: f64,
}

impl Loops {
    pub fn new(cfg: &Config, plant: &DiscretePlant, p: &Params) -> Result<Loops> {
        let cand = Candidate::new(cfg, p)?;
        let [cx, cm, cs] = &cand.axes;
        Ok(Loops {
            x_ctrl: controller(cx),
            x_plant: Ss::of_siso(&plant.x),
            cm: controller(cm),
            cs: controller(cs),
            mm: Ss::of_siso(&plant.mm),
            sm: Ss::of_siso(&plant.sm),
            ms: Ss::of_siso(&plant.ms),
            ss: Ss::of_siso(&plant.ss),
            mix: mixing(cfg.sync, cand.kc),
            ts: cfg.ts,
        })
    }

    /// The return ratios at `w` rad/s: X's `L = P C`, and Y's 2 x 2
    /// `L = P K M` (errors to positions through the mixing and controllers).
    pub fn at(&self, w: f64) -> (Complex<f64>, [[Complex<f64>; 2]; 2]) {
        let z = Complex::new(0.0, w * self.ts).exp();
        let h = |s: &Ss| s.at(z)[(0, 0)];
        let lx = h(&self.x_plant) * h(&self.x_ctrl);
        let (km, ks) = (h(&self.cm), h(&self.cs));
        // P K: rows the positions, columns the controllers' inputs.
        let pk = [
            [h(&self.mm) * km, h(&self.sm) * ks],
            [h(&self.ms) * km, h(&self.ss) * ks],
        ];
        let m = self.mix;
        let ly = std::array::from_fn(|i| {
            std::array::from_fn(|j| pk[i][0] * m[0][j] + pk[i][1] * m[1][j])
        });
        (lx, ly)
    }

    /// The spectral radius of each closed loop's state matrix (X, Y): the
    /// linear loop is stable when it is below 1.
    pub fn closed_loop_radii(&self) -> (f64, f64) {
        let x = close(&self.x_plant, &self.x_ctrl, &DMatrix::identity(1, 1));
        let y_plant = two_by_two(&self.mm, &self.sm, &self.ms, &self.ss);
        let y_ctrl = Ss::stack(&[&self.cm, &self.cs], false);
        let m = DMatrix::from_fn(2, 2, |i, j| self.mix[i][j]);
        let y = close(&y_plant, &y_ctrl, &m);
        (x.spectral_radius(), y.spectral_radius())
    }
}

/// `[[a, b], [c, d]]` of four SISO systems: inputs `(u1, u2)`, outputs
/// `y1 = a u1 + b u2`, `y2 = c u1 + d u2`.
fn two_by_two(a: &Ss, b: &Ss, c: &Ss, d: &Ss) -> Ss {
    let blocks = Ss::stack(&[a, b, c, d], false); // 4 in, 4 out
                                                  // Inputs: u1 feeds a and c, u2 feeds b and d; outputs: y1 = a + b, y2 = c + d.
    let mut bin = DMatrix::zeros(4, 2);
    bin[(0, 0)] = 1.0;
    bin[(1, 1)] = 1.0;
    bin[(2, 0)] = 1.0;
    bin[(3, 1)] = 1.0;
    let mut bout = DMatrix::zeros(2, 4);
    bout[(0, 0)] = 1.0;
    bout[(0, 1)] = 1.0;
    bout[(1, 2)] = 1.0;
    bout[(1, 3)] = 1.0;
    Ss {
        a: blocks.a.clone(),
        b: &blocks.b * &bin,
        c: &bout * &blocks.c,
        d: &bout * &blocks.d * &bin,
    }
}

/// The closed loop `e = -y`, controller input `M e`, of `plant` (input the
/// voltages, output the positions) and `ctrl` (input its inputs, output
/// the voltages): its state matrix over (plant, controller) states, as an
/// [`Ss`] with no inputs or outputs of interest.
fn close(plant: &Ss, ctrl: &Ss, m: &DMatrix<f64>) -> Ss {
    let (np, nc) = (plant.states(), ctrl.states());
    let mcp = m * &plant.c; // controller input per plant state (sign aside)
    let mut a = DMatrix::zeros(np + nc, np + nc);
    a.view_mut((0, 0), (np, np))
        .copy_from(&(&plant.a - &plant.b * &ctrl.d * &mcp));
    a.view_mut((0, np), (np, nc))
        .copy_from(&(&plant.b * &ctrl.c));
    a.view_mut((np, 0), (nc, np))
        .copy_from(&(-(&ctrl.b * &mcp)));
    a.view_mut((np, np), (nc, nc)).copy_from(&ctrl.a);
    Ss {
        a,
        b: DMatrix::zeros(np + nc, 0),
        c: DMatrix::zeros(0, np + nc),
        d: DMatrix::zeros(0, 0),
    }
}

/// Margins of a SISO return ratio sampled at increasing `w` (rad/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Margins {
    /// The gain crossover (rad/s) where the phase margin is least, or NaN
    /// when `|L|` never crosses 1.
    pub crossover: f64,
    /// Degrees: the angle between `L` and -1 at that crossover, `180 -
    /// |arg L|` in [0, 180] (the least over the crossovers; whether the
    /// loop is stable is the closed loop's poles', not this sign's).
    pub phase_margin: f64,
    /// The gain increase margin: `1 / |L|` at the phase crossover (L on
    /// the negative real axis) with `|L| < 1` where it is least, or +inf
    /// when there is none.
    pub gain_margin: f64,
    /// The frequency of that phase crossover (rad/s) or NaN.
    pub phase_crossover: f64,
    /// The gain reduction margin: `1 / |L|` (below 1) at the phase
    /// crossover with `|L| > 1` where it is greatest (a conditionally stable
    /// loop's low-frequency crossing, or an unstable loop's), or 0 when
    /// there is none.
    pub gain_margin_low: f64,
    pub phase_crossover_low: f64,
    /// `max |1 / (1 + L)|` over the samples.
    pub ms: f64,
}

/// The margins of `l` sampled at `w` (crossings located by linear
/// interpolation in log frequency between samples).
pub fn margins(w: &[f64], l: &[Complex<f64>]) -> Margins {
    let mut out = Margins {
        crossover: f64::NAN,
        phase_margin: f64::INFINITY,
        gain_margin: f64::INFINITY,
        phase_crossover: f64::NAN,
        gain_margin_low: 0.0,
        phase_crossover_low: f64::NAN,
        ms: 0.0,
    };
    let one = Complex::new(1.0, 0.0);
    for k in 0..l.len() {
        out.ms = out.ms.max(1.0 / (one + l[k]).norm());
        if k == 0 {
            continue;
        }
        let (a, b) = (l[k - 1], l[k]);
        let (lw0, lw1) = (w[k - 1].ln(), w[k].ln());
        // Gain crossover: |L| through 1.
        let (g0, g1) = (a.norm().ln(), b.norm().ln());
        if (g0 >= 0.0) != (g1 >= 0.0) {
            let t = g0 / (g0 - g1);
            let at = a + (b - a) * t;
            // The angle between L and -1: 180 - |arg L|, arg in (-180, 180].
            let pm = 180.0 - at.arg().to_degrees().abs();
            if pm < out.phase_margin {
                out.phase_margin = pm;
                out.crossover = (lw0 + t * (lw1 - lw0)).exp();
            }
        }
        // Phase crossover: L through the negative real axis.
        if (a.im >= 0.0) != (b.im >= 0.0) {
            let t = a.im / (a.im - b.im);
            let at = a + (b - a) * t;
            if at.re < 0.0 {
                let gm = 1.0 / at.re.abs();
                let wx = (lw0 + t * (lw1 - lw0)).exp();
                if gm >= 1.0 && gm < out.gain_margin {
                    out.gain_margin = gm;
                    out.phase_crossover = wx;
                } else if gm < 1.0 && gm > out.gain_margin_low {
                    out.gain_margin_low = gm;
                    out.phase_crossover_low = wx;
                }
            }
        }
    }
    if out.phase_margin == f64::INFINITY {
        out.phase_margin = f64::NAN;
    }
    out
}

/// `w` is a frequency grid: at least two finite values, increasing, from
/// above 0 to at most the Nyquist frequency `pi / ts`.
pub fn check_grid(w: &[f64], ts: f64) -> Result<()> {
    let nyquist = std::f64::consts::PI / ts;
    let bad = |m: String| Err(Error::config("w", m));
    if w.len() < 2 || w.len() > 1_000_000 {
        return bad(format!("need 2 to 1000000 frequencies, got {}", w.len()));
    }
    if let Some(x) = w
        .iter()
        .find(|x| !(x.is_finite() && **x > 0.0 && **x <= nyquist * (1.0 + 1e-12)))
    {
        return bad(format!(
            "frequencies must be in (0, {nyquist}] rad/s (Nyquist), got {x}"
        ));
    }
    if w.windows(2).any(|p| p[1] <= p[0]) {
        return bad("frequencies must increase".into());
    }
    Ok(())
}

/// `n` frequencies from 0.1 rad/s to the Nyquist frequency, log spaced.
pub fn grid(ts: f64, n: usize) -> Result<Vec<f64>> {
    if !(2..=1_000_000).contains(&n) {
        return Err(Error::config(
            "points",
            format!("must be from 2 to 1000000, got {n}"),
        ));
    }
    let (lo, hi) = (0.1f64.ln(), (std::f64::consts::PI / ts).ln());
    Ok((0..n)
        .map(|k| (lo + (hi - lo) * k as f64 / (n - 1) as f64).exp())
        .collect())
}

/// One loop's name, return ratio over the grid and margins, and the
/// spectral radius of the closed loop it belongs to.
pub struct LoopReport {
    pub name: &'static str,
    pub l: Vec<Complex<f64>>,
    pub margins: Margins,
    pub radius: f64,
}

/// The loops [`Loops::new`] builds, on `w`: X, the Y master and slave on
/// their own (the other carriage's loop open; each controller's input is
/// its diagonal entry of the mixing), and Y's common and differential
/// modes.
pub fn report(loops: &Loops, w: &[f64]) -> Vec<LoopReport> {
    let (rx, ry) = loops.closed_loop_radii();
    let s = std::f64::consts::FRAC_1_SQRT_2;
    let mut cols: [Vec<Complex<f64>>; 5] = Default::default();
    for &wk in w {
        let (lx, ly) = loops.at(wk);
        let mode = |v: [f64; 2]| {
            let mut acc = Complex::new(0.0, 0.0);
            for i in 0..2 {
                for j in 0..2 {
                    acc += ly[i][j] * (v[i] * v[j]);
                }
            }
            acc
        };
        cols[0].push(lx);
        cols[1].push(ly[0][0]);
        cols[2].push(ly[1][1]);
        cols[3].push(mode([s, s]));
        cols[4].push(mode([s, -s]));
    }
    let names = ["x", "ym", "ys", "y_common", "y_differential"];
    let radii = [rx, ry, ry, ry, ry];
    names
        .into_iter()
        .zip(cols)
        .zip(radii)
        .map(|((name, l), radius)| LoopReport {
            name,
            margins: margins(w, &l),
            l,
            radius,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::fractional::{integral_op, IntegralMode};

    #[test]
    fn an_operators_state_space_is_its_own_filter() {
        for realisation in ["parallel", "cascade"] {
            let cfg: Config = Config::from_json(&format!(
                r#"{{"oustaloup": {{"realisation": "{realisation}"}}}}"#
            ))
            .unwrap();
            for q in [0.5, -0.5, 0.3, 1.3, -1.3, 1.0, -1.0, 1.7, -0.9] {
                let op = if q < 0.0 {
                    integral_op(-q, IntegralMode::Paper, &cfg.oustaloup, cfg.ts, "q").unwrap()
                } else {
                    FracOp::new(q, &cfg.oustaloup, cfg.ts, "q").unwrap()
                };
                let ss = Ss::of_op(&op);
                // The frequency response, against the operator's own
                // formula (written separately from its step).
                for w in [0.3, 3.0, 30.0, 300.0, 3000.0] {
                    let z = Complex::new(0.0, w * cfg.ts).exp();
                    let (a, b) = (ss.at(z)[(0, 0)], op.response(w));
                    assert!(
                        (a - b).norm() <= 1e-9 * b.norm(),
                        "{realisation} q {q} w {w}: {a} {b}"
                    );
                }
                // In time: after the first sample the step is the system.
                let mut st = op.state();
                let u: Vec<f64> = (0..200)
                    .map(|k| ((k * 37 % 11) as f64 - 5.0) * 0.1)
                    .collect();
                let y0: Vec<f64> = u.iter().map(|&v| op.step(&mut st, v)).collect();
                let mut st = op.state();
                op.step(&mut st, u[0]);
                // The state after sample 0, in the system's state order.
                let mut x = nalgebra::DVector::from_vec(op.pack_state(&st));
                for k in 1..u.len() {
                    let y = (&ss.c * &x)[(0, 0)] + ss.d[(0, 0)] * u[k];
                    x = &ss.a * &x + &ss.b * u[k];
                    assert!(
                        (y - y0[k]).abs() <= 1e-9 * (1.0 + y0[k].abs()),
                        "q {q} k {k}"
                    );
                }
            }
        }
    }

    #[test]
    fn margins_of_a_known_loop() {
        // L(z) = k / (z - 1): |L| = 1 at 2 sin(wT/2) = k; the phase there
        // is -90 - wT/2 degrees; the phase crosses -180 at Nyquist, where
        // |L| = k / 2.
        let ts = 1e-3;
        let k = 0.2;
        let ss = Ss {
            a: DMatrix::from_element(1, 1, 1.0),
            b: DMatrix::from_element(1, 1, 1.0),
            c: DMatrix::from_element(1, 1, k),
            d: DMatrix::zeros(1, 1),
        };
        let w = grid(ts, 20001).unwrap();
        let l: Vec<_> = w
            .iter()
            .map(|&x| ss.at(Complex::new(0.0, x * ts).exp())[(0, 0)])
            .collect();
        let m = margins(&w, &l);
        let wc = 2.0 * (k / 2.0).asin() / ts;
        assert!((m.crossover / wc - 1.0).abs() < 1e-3, "{m:?} {wc}");
        let pm = 90.0 - (wc * ts / 2.0).to_degrees();
        assert!((m.phase_margin - pm).abs() < 0.05, "{m:?} {pm}");
        assert!(m.gain_margin.is_infinite() || (m.gain_margin - 2.0 / k).abs() < 0.05 * (2.0 / k));
    }
}
