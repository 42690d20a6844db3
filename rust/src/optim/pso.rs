//! Particle swarm optimisation (Kennedy and Eberhart 1995) with an inertia
//! weight and an absolute velocity clamp.
//!
//! `v <- w v + c1 r1 (p - x) + c2 r2 (g - x)` per dimension (r1, r2 uniform
//! in [0, 1) per dimension), `v` clamped to `[-vmax, vmax]`, `x <- x + v`
//! clamped to the box (the velocity is kept). Initial velocities are uniform
//! in `[-vmax, vmax]`.

use super::settings::PsoSettings;
use super::{Bounds, Optimizer, Rng};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Pso {
    s: PsoSettings,
    b: Bounds,
    rng: Rng,
    x: Vec<f64>,
    v: Vec<f64>,
    #[serde(with = "super::nonfinite::vec")]
    f: Vec<f64>,
    pbest: Vec<f64>,
    #[serde(with = "super::nonfinite::vec")]
    pbest_f: Vec<f64>,
    gbest: Vec<f64>,
    #[serde(with = "super::nonfinite::num")]
    gbest_f: f64,
    started: bool,
}

impl Pso {
    pub fn new(s: PsoSettings, b: Bounds, mut rng: Rng, init: Option<Vec<f64>>) -> Pso {
        let n = s.population;
        let dim = b.dim();
        let x = b.initial_population(init, n, &mut rng);
        let v = (0..n * dim).map(|_| rng.range(-s.vmax, s.vmax)).collect();
        Pso {
            pbest: x.clone(),
            pbest_f: vec![f64::INFINITY; n],
            gbest: x[..dim].to_vec(),
            gbest_f: f64::INFINITY,
            f: vec![f64::INFINITY; n],
            x,
            v,
            s,
            b,
            rng,
            started: false,
        }
    }

    pub fn bounds(&self) -> &Bounds {
        &self.b
    }

    pub fn settings(&self) -> super::Settings {
        super::Settings::Pso(self.s.clone())
    }

    /// A restored state fits a run of dimension `dim` ([`super::state`]).
    pub fn check(&self, dim: usize) -> crate::error::Result<()> {
        use super::state::{dim as same_dim, fitness, inside, not_below, rows};
        let n = self.s.population;
        same_dim("opt.b", self.b.dim(), dim)?;
        rows("opt.x", &self.x, dim, Some(n))?;
        rows("opt.v", &self.v, dim, Some(n))?;
        rows("opt.pbest", &self.pbest, dim, Some(n))?;
        rows("opt.gbest", &self.gbest, dim, Some(1))?;
        inside("opt.x", &self.x, &self.b)?;
        inside("opt.pbest", &self.pbest, &self.b)?;
        inside("opt.gbest", &self.gbest, &self.b)?;
        fitness("opt.f", &self.f, n)?;
        fitness("opt.pbest_f", &self.pbest_f, n)?;
        fitness("opt.gbest_f", &[self.gbest_f], 1)?;
        not_below("opt.f", &self.f, self.gbest_f)?;
        not_below("opt.pbest_f", &self.pbest_f, self.gbest_f)
    }

    pub fn velocities(&self) -> &[f64] {
        &self.v
    }
}

impl Optimizer for Pso {
    fn ask(&mut self) -> Vec<f64> {
        if self.started {
            let dim = self.b.dim();
            for i in 0..self.s.population {
                for d in 0..dim {
                    let k = i * dim + d;
                    let r1 = self.rng.uniform();
                    let r2 = self.rng.uniform();
                    let v = self.s.w * self.v[k]
                        + self.s.c1 * r1 * (self.pbest[k] - self.x[k])
                        + self.s.c2 * r2 * (self.gbest[d] - self.x[k]);
                    self.v[k] = v.clamp(-self.s.vmax, self.s.vmax);
                    self.x[k] = self.b.clamp(d, self.x[k] + self.v[k]);
                }
            }
        }
        self.started = true;
        self.x.clone()
    }

    fn tell(&mut self, fitness: &[f64]) {
        let dim = self.b.dim();
        for (i, &fi) in fitness.iter().enumerate() {
            self.f[i] = fi;
            if fi < self.pbest_f[i] {
                self.pbest_f[i] = fi;
                self.pbest[i * dim..(i + 1) * dim].copy_from_slice(&self.x[i * dim..(i + 1) * dim]);
            }
            if fi < self.gbest_f {
                self.gbest_f = fi;
                self.gbest.copy_from_slice(&self.x[i * dim..(i + 1) * dim]);
            }
        }
    }

    fn population_fitness(&self) -> Vec<f64> {
        self.f.clone()
    }

    fn best(&self) -> (Vec<f64>, f64) {
        (self.gbest.clone(), self.gbest_f)
    }

    /// Each particle's personal best: a fitness at or above it changes
    /// neither that best nor the global one (which is at most it).
    fn limits(&self) -> Option<Vec<f64>> {
        Some(self.pbest_f.clone())
    }
}
