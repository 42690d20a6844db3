//! Invasive weed optimisation (Mehrabian and Lucas 2006).
//!
//! Each plant of the population (ranked best first) produces
//! `floor(s_min + (s_max - s_min) (m - 1 - r) / (m - 1))` seeds (r = rank,
//! m = population size; the best gets s_max, the worst s_min), each the parent
//! plus `sigma N(0, 1)` per dimension, clamped to the box, with
//! `sigma_t = ((T - t) / T)^n (sigma_initial - sigma_final) + sigma_final`.
//! Competitive exclusion keeps the best `max_population` of parents and
//! seeds together. The population grows from `initial_population`.

use super::settings::IwoSettings;
use super::{argsort, Bounds, Optimizer, Rng, Scored};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Iwo {
    s: IwoSettings,
    b: Bounds,
    iterations: usize,
    rng: Rng,
    /// Current plants (row-major) and their fitness.
    x: Vec<f64>,
    #[serde(with = "super::nonfinite::vec")]
    f: Vec<f64>,
    /// Seeds of the last ask.
    seeds: Vec<f64>,
    t: usize,
    started: bool,
    initial: Vec<f64>,
    best: Scored,
}

impl Iwo {
    pub fn new(
        s: IwoSettings,
        b: Bounds,
        iterations: usize,
        mut rng: Rng,
        init: Option<Vec<f64>>,
    ) -> Iwo {
        let dim = b.dim();
        let initial = b.initial_population(init, s.initial_population, &mut rng);
        Iwo {
            best: Scored::unknown(&initial[..dim]),
            s,
            b,
            iterations: iterations.max(1),
            rng,
            x: Vec::new(),
            f: Vec::new(),
            seeds: Vec::new(),
            t: 0,
            started: false,
            initial,
        }
    }

    pub fn sigma(t: usize, iterations: usize, s: &IwoSettings) -> f64 {
        let frac = (iterations.saturating_sub(t)) as f64 / iterations.max(1) as f64;
        frac.powf(s.n) * (s.sigma_initial - s.sigma_final) + s.sigma_final
    }

    /// Seeds of the plant of rank `r` (0 = best) in a population of `m`.
    pub fn seed_count(r: usize, m: usize, s: &IwoSettings) -> usize {
        if m <= 1 {
            return s.s_max;
        }
        let span = (s.s_max - s.s_min) as f64;
        (s.s_min as f64 + span * (m - 1 - r) as f64 / (m - 1) as f64).floor() as usize
    }

    pub fn bounds(&self) -> &Bounds {
        &self.b
    }

    pub fn settings(&self) -> super::Settings {
        super::Settings::Iwo(self.s.clone())
    }

    /// A restored state fits a run of dimension `dim` ([`super::state`]).
    pub fn check(&self, dim: usize) -> crate::error::Result<()> {
        use super::state::{dim as same_dim, fitness, rows, scored};
        same_dim("opt.b", self.b.dim(), dim)?;
        let m = rows("opt.x", &self.x, dim, None)?;
        if m > self.s.max_population {
            return Err(crate::error::Error::config(
                "checkpoint.opt.x",
                format!("{m} plants, above max_population {}", self.s.max_population),
            ));
        }
        fitness("opt.f", &self.f, m)?;
        rows("opt.seeds", &self.seeds, dim, None)?;
        rows("opt.initial", &self.initial, dim, None)?;
        scored("opt.best", &self.best, dim)
    }

    pub fn population_size(&self) -> usize {
        self.f.len()
    }
}

impl Optimizer for Iwo {
    fn ask(&mut self) -> Vec<f64> {
        if !self.started {
            self.started = true;
            self.seeds = self.initial.clone();
            return self.seeds.clone();
        }
        self.t += 1;
        let sigma = Self::sigma(self.t, self.iterations, &self.s);
        let dim = self.b.dim();
        let m = self.f.len();
        // Plants are kept sorted best first after every tell.
        let mut seeds = Vec::new();
        for r in 0..m {
            for _ in 0..Self::seed_count(r, m, &self.s) {
                for d in 0..dim {
                    let v = self.x[r * dim + d] + sigma * self.rng.normal();
                    seeds.push(self.b.clamp(d, v));
                }
            }
        }
        self.seeds = seeds;
        self.seeds.clone()
    }

    fn tell(&mut self, fitness: &[f64]) {
        let dim = self.b.dim();
        let mut all_x = std::mem::take(&mut self.x);
        all_x.extend_from_slice(&self.seeds);
        let mut all_f = std::mem::take(&mut self.f);
        all_f.extend_from_slice(fitness);
        let order = argsort(&all_f);
        let keep = order.len().min(self.s.max_population);
        self.x = Vec::with_capacity(keep * dim);
        self.f = Vec::with_capacity(keep);
        for &i in &order[..keep] {
            self.x.extend_from_slice(&all_x[i * dim..(i + 1) * dim]);
            self.f.push(all_f[i]);
        }
        if let Some(&f0) = self.f.first() {
            if f0 < self.best.f {
                self.best = Scored {
                    x: self.x[..dim].to_vec(),
                    f: f0,
                };
            }
        }
    }

    fn population_fitness(&self) -> Vec<f64> {
        self.f.clone()
    }

    fn best(&self) -> (Vec<f64>, f64) {
        (self.best.x.clone(), self.best.f)
    }
}
