//! Biogeography-based optimisation (Simon 2008).
//!
//! Habitats are ranked best first; the habitat of rank r gets species count
//! `k = n - r`, immigration `lambda = I (1 - k/n)` and emigration
//! `mu = E k/n` (the best has the highest mu). A habitat changes thus: for
//! each dimension it immigrates with probability lambda (the emigrating
//! habitat is chosen by roulette on mu over the previous generation and
//! its value copied); then each dimension mutates with probability `m_max`
//! to a uniform value in the box.
//!
//! Elitism, by the setting `elitism`:
//! - `paper-text` (default): the `elites` best habitats are kept unchanged
//!   and not re-evaluated; only the others change (n - elites evaluations a
//!   generation).
//! - `simon-code`: as Simon's published BBO.m, every habitat changes and is
//!   evaluated (n evaluations a generation), then the previous generation's
//!   `elites` best replace the worst new ones.

use super::settings::{BboSettings, Elitism};
use super::{argsort, Bounds, Optimizer, Rng, Scored};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Bbo {
    s: BboSettings,
    b: Bounds,
    rng: Rng,
    /// Habitats sorted best first, and their fitness.
    x: Vec<f64>,
    #[serde(with = "super::nonfinite::vec")]
    f: Vec<f64>,
    /// Candidates of the last ask (all habitats at the start, then the
    /// non-elites).
    cand: Vec<f64>,
    started: bool,
    told: bool,
    best: Scored,
}

impl Bbo {
    pub fn new(s: BboSettings, b: Bounds, mut rng: Rng, init: Option<Vec<f64>>) -> Bbo {
        let dim = b.dim();
        let x = b.initial_population(init, s.population, &mut rng);
        Bbo {
            best: Scored::unknown(&x[..dim]),
            cand: x.clone(),
            x,
            f: vec![f64::INFINITY; s.population],
            s,
            b,
            rng,
            started: false,
            told: false,
        }
    }

    /// (immigration, emigration) rates of rank `r` (0 = best) among `n`.
    pub fn bounds(&self) -> &Bounds {
        &self.b
    }

    pub fn settings(&self) -> super::Settings {
        super::Settings::Bbo(self.s.clone())
    }

    /// A restored state fits a run of dimension `dim` ([`super::state`]).
    pub fn check(&self, dim: usize) -> crate::error::Result<()> {
        use super::state::{dim as same_dim, fitness, inside, not_below, rows, scored};
        let n = self.s.population;
        same_dim("opt.b", self.b.dim(), dim)?;
        rows("opt.x", &self.x, dim, Some(n))?;
        inside("opt.x", &self.x, &self.b)?;
        fitness("opt.f", &self.f, n)?;
        rows("opt.cand", &self.cand, dim, None)?;
        scored("opt.best", &self.best, dim)?;
        not_below("opt.f", &self.f, self.best.f)?;
        inside("opt.best.x", &self.best.x, &self.b)
    }

    pub fn rates(r: usize, n: usize, s: &BboSettings) -> (f64, f64) {
        let k = (n - r) as f64 / n as f64;
        (s.i_max * (1.0 - k), s.e_max * k)
    }
}

impl Optimizer for Bbo {
    fn ask(&mut self) -> Vec<f64> {
        if !self.started {
            self.started = true;
            self.cand = self.x.clone();
            return self.cand.clone();
        }
        let n = self.s.population;
        let dim = self.b.dim();
        let mu: Vec<f64> = (0..n).map(|r| Self::rates(r, n, &self.s).1).collect();
        let mu_sum: f64 = mu.iter().sum();
        let first = match self.s.elitism {
            Elitism::PaperText => self.s.elites,
            Elitism::SimonCode => 0,
        };
        let mut cand = Vec::with_capacity((n - first) * dim);
        for i in first..n {
            let (lambda, _) = Self::rates(i, n, &self.s);
            for d in 0..dim {
                let mut v = self.x[i * dim + d];
                if self.rng.uniform() < lambda {
                    // Roulette on mu.
                    let mut pick = self.rng.uniform() * mu_sum;
                    let mut j = n - 1;
                    for (jj, m) in mu.iter().enumerate() {
                        if pick < *m {
                            j = jj;
                            break;
                        }
                        pick -= m;
                    }
                    v = self.x[j * dim + d];
                }
                if self.rng.uniform() < self.s.m_max {
                    v = self.rng.range(self.b.lower[d], self.b.upper[d]);
                }
                cand.push(v);
            }
        }
        self.cand = cand;
        self.cand.clone()
    }

    fn tell(&mut self, fitness: &[f64]) {
        let dim = self.b.dim();
        let n = self.s.population;
        let first = !self.told;
        self.told = true;
        let e = self.s.elites;
        let (all_x, all_f) = if first {
            (self.cand.clone(), fitness.to_vec())
        } else if self.s.elitism == Elitism::SimonCode {
            // The new generation, sorted; the previous elites over its worst.
            let order = argsort(fitness);
            let mut xs = Vec::with_capacity(n * dim);
            let mut fs = Vec::with_capacity(n);
            for &i in &order[..n - e] {
                xs.extend_from_slice(&self.cand[i * dim..(i + 1) * dim]);
                fs.push(fitness[i]);
            }
            xs.extend_from_slice(&self.x[..e * dim]);
            fs.extend_from_slice(&self.f[..e]);
            (xs, fs)
        } else {
            let mut xs = self.x[..e * dim].to_vec();
            xs.extend_from_slice(&self.cand);
            let mut fs = self.f[..e].to_vec();
            fs.extend_from_slice(fitness);
            (xs, fs)
        };
        let order = argsort(&all_f);
        self.x = Vec::with_capacity(n * dim);
        self.f = Vec::with_capacity(n);
        for &i in &order {
            self.x.extend_from_slice(&all_x[i * dim..(i + 1) * dim]);
            self.f.push(all_f[i]);
        }
        if self.f[0] < self.best.f {
            self.best = Scored {
                x: self.x[..dim].to_vec(),
                f: self.f[0],
            };
        }
    }

    fn population_fitness(&self) -> Vec<f64> {
        self.f.clone()
    }

    fn best(&self) -> (Vec<f64>, f64) {
        (self.best.x.clone(), self.best.f)
    }
}
