//! CMA-ES: the (mu/mu_w, lambda) evolution strategy with covariance matrix
//! adaptation and cumulative step-size adaptation (Hansen and Ostermeier
//! 2001), with the parameters of Hansen's tutorial (arXiv:1604.00772,
//! Table 1; positive weights only).
//!
//! The search runs in scaled coordinates in which the box is the unit cube
//! (`x = lower + (upper - lower) y`), so one step size fits gains whose
//! ranges differ by decades; the initial step size is `sigma0` (a fraction
//! of every range). The initial mean is uniform in the cube; given an
//! initial population (a study's common start), its rows are evaluated
//! first and the mean starts at the weighted recombination of their best
//! mu (the covariance, paths and step size are left as initialised).
//!
//! Box handling, by the setting `bound_handling`, as pycma does it:
//! - `transform` (pycma's default `BoundTransform`): samples live in an
//!   unbounded space and are evaluated at their image under pycma's
//!   periodic linear-quadratic map onto the cube (the identity on
//!   [0.05, 0.95], quadratic near the faces, mirrored beyond);
//! - `penalty` (pycma's `BoundPenalty`): samples are evaluated repaired
//!   onto the cube (clamped) and ranked on `f + sum_i gamma_i (y_i -
//!   repair(y)_i)^2 / n`, the weights gamma adapted each generation from the
//!   fitness spread and the mean's distance outside the box, as pycma's
//!   update does.
//!
//! Stopping rules (checked only for IPOP restarts; without them the run
//! ends at its budget): the best fitness over the last `10 + ceil(30 n /
//! lambda)` generations and the current fitness both span less than
//! 1e-12 (tolfun); the step in every coordinate is below 1e-12 (tolx); the
//! covariance's condition number exceeds 1e14; a non-finite state. IPOP
//! restarts from a new uniform mean with twice the population (capped at
//! the largest population the settings allow).

use super::settings::{CmaBounds, CmaesSettings, MAX_POPULATION};
use super::{argsort, Bounds, Optimizer, Rng, Scored};
use nalgebra::{DMatrix, SymmetricEigen};
use serde::{Deserialize, Serialize};

/// pycma's margin of the linear-quadratic map on a [0, 1] range:
/// `min(range / 2, 0.05 max(|bound|, 1))` = 0.05 at both faces.
const MARGIN: f64 = 0.05;
const TOLFUN: f64 = 1e-12;
const TOLX: f64 = 1e-12;
const MAX_CONDITION: f64 = 1e14;

/// The inverse of [`linquad`] on [0, 1] (into [-0.05, 1.05]).
pub fn linquad_inverse(z: f64) -> f64 {
    let (al, au) = (MARGIN, MARGIN);
    if z < al {
        -al + 2.0 * (al * z.max(0.0)).sqrt()
    } else if z > 1.0 - au {
        1.0 + au - 2.0 * (au * (1.0 - z).max(0.0)).sqrt()
    } else {
        z
    }
}

/// pycma's `BoxConstraintsLinQuadTransformation` on [0, 1].
pub fn linquad(y: f64) -> f64 {
    let (lb, ub, al, au) = (0.0, 1.0, MARGIN, MARGIN);
    let mut y = y;
    if y < lb - 2.0 * al - (ub - lb) / 2.0 || y > ub + 2.0 * au + (ub - lb) / 2.0 {
        let r = 2.0 * (ub - lb + al + au);
        let s = lb - 2.0 * al - (ub - lb) / 2.0;
        y -= r * ((y - s) / r).floor();
    }
    if y > ub + au {
        y -= 2.0 * (y - ub - au);
    }
    if y < lb - al {
        y += 2.0 * (lb - al - y);
    }
    if y < lb + al {
        y = lb + (y - (lb - al)).powi(2) / 4.0 / al;
    }
    if y > ub - au {
        y = ub - (y - (ub + au)).powi(2) / 4.0 / au;
    }
    y.clamp(lb, ub)
}

/// The strategy parameters of dimension `n` and population `lambda`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Params {
    lambda: usize,
    mu: usize,
    weights: Vec<f64>,
    mueff: f64,
    cc: f64,
    cs: f64,
    c1: f64,
    cmu: f64,
    damps: f64,
    chin: f64,
}

impl Params {
    fn new(n: usize, lambda: usize) -> Params {
        let nf = n as f64;
        let mu = lambda / 2;
        let raw: Vec<f64> = (1..=mu)
            .map(|i| ((lambda as f64 + 1.0) / 2.0).ln() - (i as f64).ln())
            .collect();
        let sum: f64 = raw.iter().sum();
        let weights: Vec<f64> = raw.iter().map(|w| w / sum).collect();
        let mueff = 1.0 / weights.iter().map(|w| w * w).sum::<f64>();
        let cc = (4.0 + mueff / nf) / (nf + 4.0 + 2.0 * mueff / nf);
        let cs = (mueff + 2.0) / (nf + mueff + 5.0);
        let c1 = 2.0 / ((nf + 1.3).powi(2) + mueff);
        let cmu = (1.0 - c1).min(2.0 * (mueff - 2.0 + 1.0 / mueff) / ((nf + 2.0).powi(2) + mueff));
        let damps = 1.0 + 2.0 * (((mueff - 1.0) / (nf + 1.0)).sqrt() - 1.0).max(0.0) + cs;
        let chin = nf.sqrt() * (1.0 - 1.0 / (4.0 * nf) + 1.0 / (21.0 * nf * nf));
        Params {
            lambda,
            mu,
            weights,
            mueff,
            cc,
            cs,
            c1,
            cmu,
            damps,
            chin,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cmaes {
    s: CmaesSettings,
    b: Bounds,
    rng: Rng,
    p: Params,
    mean: Vec<f64>,
    sigma: f64,
    /// Covariance (row-major n x n), its eigenvectors (columns, row-major)
    /// and the square roots of its eigenvalues.
    c: Vec<f64>,
    bmat: Vec<f64>,
    d: Vec<f64>,
    pc: Vec<f64>,
    ps: Vec<f64>,
    /// Generations since the (re)start, and evaluations at the last
    /// eigendecomposition (counted in samples since the (re)start).
    generation: usize,
    samples: usize,
    eigen_at: usize,
    /// Unbounded samples of the last ask (row-major, scaled coordinates).
    genotypes: Vec<f64>,
    /// The given initial population (genotypes), evaluated first.
    initial: Vec<f64>,
    /// The last ask was the initial population.
    initial_asked: bool,
    #[serde(with = "super::nonfinite::vec")]
    f: Vec<f64>,
    /// Recent best fitness per generation (tolfun).
    #[serde(with = "super::nonfinite::vec")]
    recent: Vec<f64>,
    /// BoundPenalty's weights and history of fitness spreads.
    gamma: Vec<f64>,
    gamma_set: bool,
    spreads: Vec<f64>,
    restarts: usize,
    best: Scored,
}

impl Cmaes {
    pub fn new(s: CmaesSettings, b: Bounds, mut rng: Rng, init: Option<Vec<f64>>) -> Cmaes {
        let n = b.dim();
        let lambda = s.lambda(n);
        let mean: Vec<f64> = (0..n).map(|_| rng.uniform()).collect();
        // A given initial population, as genotypes of the chosen map.
        let initial: Vec<f64> = init
            .unwrap_or_default()
            .iter()
            .enumerate()
            .map(|(k, &v)| {
                let d = k % n;
                let z = ((v - b.lower[d]) / (b.upper[d] - b.lower[d])).clamp(0.0, 1.0);
                match s.bound_handling {
                    CmaBounds::Transform => linquad_inverse(z),
                    CmaBounds::Penalty => z,
                }
            })
            .collect();
        let mut c = Cmaes {
            p: Params::new(n, lambda),
            sigma: s.sigma0,
            mean,
            c: identity(n),
            bmat: identity(n),
            d: vec![1.0; n],
            pc: vec![0.0; n],
            ps: vec![0.0; n],
            generation: 0,
            samples: 0,
            eigen_at: 0,
            genotypes: Vec::new(),
            initial,
            initial_asked: false,
            f: Vec::new(),
            recent: Vec::new(),
            gamma: vec![1.0; n],
            gamma_set: false,
            spreads: Vec::new(),
            restarts: 0,
            best: Scored::unknown(&b.lower),
            s,
            b,
            rng,
        };
        c.best = Scored::unknown(&c.phenotype(&c.mean.clone()));
        c
    }

    pub fn bounds(&self) -> &Bounds {
        &self.b
    }

    pub fn settings(&self) -> super::Settings {
        super::Settings::Cmaes(self.s.clone())
    }

    /// The step size (in units of each range) and the restarts so far.
    pub fn sigma(&self) -> f64 {
        self.sigma
    }
    pub fn restarts(&self) -> usize {
        self.restarts
    }
    pub fn lambda(&self) -> usize {
        self.p.lambda
    }

    /// A restored state fits a run of dimension `dim` ([`super::state`]).
    pub fn check(&self, dim: usize) -> crate::error::Result<()> {
        use super::state::{dim as same_dim, inside, not_below, rows, scored};
        same_dim("opt.b", self.b.dim(), dim)?;
        rows("opt.mean", &self.mean, dim, Some(1))?;
        rows("opt.c", &self.c, dim, Some(dim))?;
        rows("opt.bmat", &self.bmat, dim, Some(dim))?;
        rows("opt.d", &self.d, dim, Some(1))?;
        rows("opt.pc", &self.pc, dim, Some(1))?;
        rows("opt.ps", &self.ps, dim, Some(1))?;
        rows("opt.gamma", &self.gamma, dim, Some(1))?;
        rows("opt.genotypes", &self.genotypes, dim, None)?;
        rows("opt.initial", &self.initial, dim, None)?;
        if !(self.sigma.is_finite() && self.sigma > 0.0) {
            return Err(crate::error::Error::config(
                "checkpoint.opt.sigma",
                format!("must be finite and > 0, got {:?}", self.sigma),
            ));
        }
        if self.p != Params::new(dim, self.p.lambda) || self.p.lambda > MAX_POPULATION {
            return Err(crate::error::Error::config(
                "checkpoint.opt.p",
                "strategy parameters do not match the dimension and population",
            ));
        }
        scored("opt.best", &self.best, dim)?;
        not_below("opt.f", &self.f, self.best.f)?;
        not_below("opt.recent", &self.recent, self.best.f)?;
        // The best is a phenotype: a point of the box.
        inside("opt.best.x", &self.best.x, &self.b)
    }

    /// The point of the box a genotype stands for.
    fn phenotype(&self, y: &[f64]) -> Vec<f64> {
        y.iter()
            .enumerate()
            .map(|(d, &v)| {
                let z = match self.s.bound_handling {
                    CmaBounds::Transform => linquad(v),
                    CmaBounds::Penalty => v.clamp(0.0, 1.0),
                };
                let (lo, hi) = (self.b.lower[d], self.b.upper[d]);
                (lo + (hi - lo) * z).clamp(lo, hi)
            })
            .collect()
    }

    fn eigen(&mut self) {
        let n = self.b.dim();
        let mut m = DMatrix::from_row_slice(n, n, &self.c);
        m = (&m + m.transpose()) * 0.5;
        let e = SymmetricEigen::new(m);
        for i in 0..n {
            self.d[i] = e.eigenvalues[i].max(1e-300).sqrt();
            for j in 0..n {
                self.bmat[j * n + i] = e.eigenvectors[(j, i)];
            }
        }
        self.eigen_at = self.samples;
    }

    /// Restart from a new uniform mean with twice the population.
    fn restart(&mut self) {
        let n = self.b.dim();
        self.restarts += 1;
        let lambda = (self.p.lambda * 2).min(MAX_POPULATION);
        self.p = Params::new(n, lambda);
        self.mean = (0..n).map(|_| self.rng.uniform()).collect();
        self.sigma = self.s.sigma0;
        self.c = identity(n);
        self.bmat = identity(n);
        self.d = vec![1.0; n];
        self.pc = vec![0.0; n];
        self.ps = vec![0.0; n];
        self.generation = 0;
        self.samples = 0;
        self.eigen_at = 0;
        self.recent.clear();
        self.gamma = vec![1.0; n];
        self.gamma_set = false;
        self.spreads.clear();
    }

    /// A stopping rule has fired (IPOP restarts on it).
    fn should_stop(&self, f: &[f64]) -> bool {
        let n = self.b.dim();
        let state_ok = self.sigma.is_finite()
            && self.c.iter().all(|v| v.is_finite())
            && self.mean.iter().all(|v| v.is_finite());
        if !state_ok {
            return true;
        }
        let window = 10 + (30 * n).div_ceil(self.p.lambda);
        let span = |v: &[f64]| {
            let fin: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
            if fin.len() < v.len() {
                return f64::INFINITY;
            }
            let lo = fin.iter().copied().fold(f64::INFINITY, f64::min);
            let hi = fin.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            hi - lo
        };
        if self.recent.len() >= window && span(&self.recent) < TOLFUN && span(f) < TOLFUN {
            return true;
        }
        let tolx = (0..n).all(|i| {
            self.sigma * self.pc[i].abs() < TOLX && self.sigma * self.c[i * n + i].sqrt() < TOLX
        });
        let dmax = self.d.iter().copied().fold(0.0, f64::max);
        let dmin = self.d.iter().copied().fold(f64::INFINITY, f64::min);
        tolx || (dmax / dmin).powi(2) > MAX_CONDITION
    }

    /// BoundPenalty's weight update and the penalised fitness.
    fn penalised(&mut self, f: &[f64]) -> Vec<f64> {
        let n = self.b.dim();
        let nf = n as f64;
        let varis: Vec<f64> = (0..n)
            .map(|i| self.sigma * self.sigma * self.c[i * n + i])
            .collect();
        let dmean: Vec<f64> = (0..n)
            .map(|i| (self.mean[i] - self.mean[i].clamp(0.0, 1.0)) / varis[i].sqrt())
            .collect();
        let mut sorted = f.to_vec();
        sorted.sort_by(f64::total_cmp);
        let l = 1 + sorted.len();
        let q = |k: usize| sorted[k.min(sorted.len() - 1)];
        let mean_var = varis.iter().sum::<f64>() / nf;
        let val = (q(3 * l / 4) - q(l / 4)) / mean_var;
        if val.is_finite() && val > 0.0 {
            self.spreads.insert(0, val);
        } else if val == f64::INFINITY && self.spreads.len() > 1 {
            let m = self.spreads.iter().copied().fold(0.0, f64::max);
            self.spreads.insert(0, m);
        }
        if self.spreads.len() as f64 > 20.0 + 3.0 * nf / self.p.lambda as f64 {
            self.spreads.pop();
        }
        if !self.spreads.is_empty() {
            let mut h = self.spreads.clone();
            h.sort_by(f64::total_cmp);
            let dfit = if h.len() % 2 == 1 {
                h[h.len() / 2]
            } else {
                0.5 * (h[h.len() / 2 - 1] + h[h.len() / 2])
            };
            let damp = (self.p.mueff / 10.0 / nf).min(1.0);
            if dmean.iter().any(|&v| v != 0.0) && (!self.gamma_set || self.generation == 1) {
                self.gamma = vec![2.0 * dfit; n];
                self.gamma_set = true;
            }
            if self.gamma_set {
                let edge = 3.0 * (nf.sqrt() / self.p.mueff).max(1.0);
                for i in 0..n {
                    let edist = dmean[i].abs() - edge;
                    if edist > 0.0 {
                        self.gamma[i] *= ((edist / 3.0).tanh() / 2.0).exp().powf(damp);
                    }
                    if self.gamma[i] > 5.0 * dfit {
                        self.gamma[i] *= (-1.0f64 / 3.0).exp().powf(damp);
                    }
                }
            }
        }
        let lambda = self.p.lambda;
        (0..lambda)
            .map(|k| {
                let y = &self.genotypes[k * n..(k + 1) * n];
                let pen: f64 = (0..n)
                    .map(|i| self.gamma[i] * (y[i].clamp(0.0, 1.0) - y[i]).powi(2))
                    .sum::<f64>()
                    / nf;
                f[k] + pen
            })
            .collect()
    }

    /// The CMA update from the fitness of the last ask.
    fn update(&mut self, f: &[f64]) {
        let n = self.b.dim();
        let p = self.p.clone();
        let ranked = match self.s.bound_handling {
            CmaBounds::Transform => f.to_vec(),
            CmaBounds::Penalty => self.penalised(f),
        };
        let order = argsort(&ranked);
        let old = self.mean.clone();
        let steps: Vec<Vec<f64>> = order[..p.mu]
            .iter()
            .map(|&k| {
                (0..n)
                    .map(|i| (self.genotypes[k * n + i] - old[i]) / self.sigma)
                    .collect()
            })
            .collect();
        let mut yw = vec![0.0; n];
        for (w, y) in p.weights.iter().zip(&steps) {
            for i in 0..n {
                yw[i] += w * y[i];
            }
        }
        for i in 0..n {
            self.mean[i] = old[i] + self.sigma * yw[i];
        }
        // C^(-1/2) yw = B D^-1 B' yw.
        let mut t = vec![0.0; n];
        for j in 0..n {
            let s: f64 = (0..n).map(|i| self.bmat[i * n + j] * yw[i]).sum();
            t[j] = s / self.d[j];
        }
        let csn = (p.cs * (2.0 - p.cs) * p.mueff).sqrt();
        for i in 0..n {
            let s: f64 = (0..n).map(|j| self.bmat[i * n + j] * t[j]).sum();
            self.ps[i] = (1.0 - p.cs) * self.ps[i] + csn * s;
        }
        self.generation += 1;
        let ps_norm = self.ps.iter().map(|v| v * v).sum::<f64>().sqrt();
        let decay = 1.0 - (1.0 - p.cs).powi(2 * self.generation as i32);
        let hsig = ps_norm / decay.sqrt() / p.chin < 1.4 + 2.0 / (n as f64 + 1.0);
        let hs = if hsig { 1.0 } else { 0.0 };
        let ccn = (p.cc * (2.0 - p.cc) * p.mueff).sqrt();
        for i in 0..n {
            self.pc[i] = (1.0 - p.cc) * self.pc[i] + hs * ccn * yw[i];
        }
        let keep = 1.0 - p.c1 - p.cmu + (1.0 - hs) * p.c1 * p.cc * (2.0 - p.cc);
        for i in 0..n {
            for j in 0..=i {
                let mut rank_mu = 0.0;
                for (w, y) in p.weights.iter().zip(&steps) {
                    rank_mu += w * y[i] * y[j];
                }
                let v = keep * self.c[i * n + j] + p.c1 * self.pc[i] * self.pc[j] + p.cmu * rank_mu;
                self.c[i * n + j] = v;
                self.c[j * n + i] = v;
            }
        }
        let change = (p.cs / p.damps) * (ps_norm / p.chin - 1.0);
        self.sigma *= change.min(1.0).exp();
        if (self.samples - self.eigen_at) as f64
            > p.lambda as f64 / (p.c1 + p.cmu) / n as f64 / 10.0
        {
            self.eigen();
        }
    }
}

fn identity(n: usize) -> Vec<f64> {
    let mut m = vec![0.0; n * n];
    for i in 0..n {
        m[i * n + i] = 1.0;
    }
    m
}

impl Optimizer for Cmaes {
    fn ask(&mut self) -> Vec<f64> {
        let n = self.b.dim();
        if !self.initial.is_empty() {
            self.genotypes = std::mem::take(&mut self.initial);
            self.initial_asked = true;
            let rows = self.genotypes.len() / n;
            return (0..rows)
                .flat_map(|k| self.phenotype(&self.genotypes[k * n..(k + 1) * n]))
                .collect();
        }
        self.initial_asked = false;
        let lambda = self.p.lambda;
        let mut geno = Vec::with_capacity(lambda * n);
        let mut pheno = Vec::with_capacity(lambda * n);
        for _ in 0..lambda {
            let z: Vec<f64> = (0..n).map(|j| self.d[j] * self.rng.normal()).collect();
            let y: Vec<f64> = (0..n)
                .map(|i| {
                    let s: f64 = (0..n).map(|j| self.bmat[i * n + j] * z[j]).sum();
                    self.mean[i] + self.sigma * s
                })
                .collect();
            pheno.extend(self.phenotype(&y));
            geno.extend(y);
        }
        self.genotypes = geno;
        self.samples += lambda;
        pheno
    }

    fn tell(&mut self, fitness: &[f64]) {
        let n = self.b.dim();
        for (k, &fk) in fitness.iter().enumerate() {
            if fk < self.best.f {
                let y = self.genotypes[k * n..(k + 1) * n].to_vec();
                self.best = Scored {
                    x: self.phenotype(&y),
                    f: fk,
                };
            }
        }
        self.f = fitness.to_vec();
        if self.initial_asked {
            // The mean starts at the recombination of the best initial rows.
            let order = argsort(fitness);
            let mut mean = vec![0.0; n];
            for (w, &k) in self.p.weights.iter().zip(&order) {
                for (i, m) in mean.iter_mut().enumerate() {
                    *m += w * self.genotypes[k * n + i];
                }
            }
            self.mean = mean;
            return;
        }
        self.update(fitness);
        let gen_best = fitness.iter().copied().fold(f64::INFINITY, f64::min);
        self.recent.push(gen_best);
        let window = 10 + (30 * n).div_ceil(self.p.lambda);
        if self.recent.len() > window {
            self.recent.remove(0);
        }
        if self.s.ipop && self.should_stop(fitness) {
            self.restart();
        }
    }

    fn population_fitness(&self) -> Vec<f64> {
        self.f.clone()
    }

    fn best(&self) -> (Vec<f64>, f64) {
        (self.best.x.clone(), self.best.f)
    }
}
