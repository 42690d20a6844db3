//! Invasive weed optimisation (Mehrabian and Lucas 2006).
//!
//! Each plant of the population produces seeds linear in its fitness,
//! `floor(s_min + (s_max - s_min) (f_worst - f) / (f_worst - f_best))` (the
//! best gets s_max, the worst s_min; all plants equal: s_max each; a plant
//! with infinite fitness s_min, the others measured between the finite
//! worst and best), as in the original; the setting `seed_rule = "rank"`
//! makes them linear in rank instead,
//! `floor(s_min + (s_max - s_min) (m - 1 - r) / (m - 1))` (r = rank, m =
//! population size). Each seed is its parent plus `sigma N(0, 1)` per
//! dimension, clamped to the box. Over T iterations,
//! `sigma_t = ((T - t) / T)^n (sigma_initial - sigma_final) + sigma_final`;
//! over an evaluation budget B, `t / T` is replaced by the fraction of
//! `B - initial_population` sown once this iteration's seeds are counted
//! (capped at 1), so the iteration that reaches the budget sows at
//! sigma_final. Competitive exclusion keeps the best `max_population` of
//! parents and seeds together. The population grows from
//! `initial_population`.

use super::settings::{IwoSettings, SeedRule};
use super::{argsort, Bounds, Horizon, Optimizer, Rng, Scored};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Iwo {
    s: IwoSettings,
    b: Bounds,
    horizon: Horizon,
    rng: Rng,
    /// Current plants (row-major) and their fitness.
    x: Vec<f64>,
    #[serde(with = "super::nonfinite::vec")]
    f: Vec<f64>,
    /// Seeds of the last ask.
    seeds: Vec<f64>,
    t: usize,
    /// Seeds asked for after the initial plants.
    sown: usize,
    /// Sigma of the last ask (sigma_initial before the first).
    sigma: f64,
    started: bool,
    initial: Vec<f64>,
    best: Scored,
}

impl Iwo {
    pub fn new(
        s: IwoSettings,
        b: Bounds,
        horizon: Horizon,
        mut rng: Rng,
        init: Option<Vec<f64>>,
    ) -> Iwo {
        let dim = b.dim();
        let initial = b.initial_population(init, s.initial_population, &mut rng);
        Iwo {
            best: Scored::unknown(&initial[..dim]),
            sigma: s.sigma_initial,
            s,
            b,
            horizon,
            rng,
            x: Vec::new(),
            f: Vec::new(),
            seeds: Vec::new(),
            t: 0,
            sown: 0,
            started: false,
            initial,
        }
    }

    /// Sigma of iteration `t` (1-based) of `iterations`.
    pub fn sigma(t: usize, iterations: usize, s: &IwoSettings) -> f64 {
        let iterations = iterations.max(1);
        let frac = (iterations.saturating_sub(t)) as f64 / iterations as f64;
        frac.powf(s.n) * (s.sigma_initial - s.sigma_final) + s.sigma_final
    }

    /// Sigma once `sown` seeds of a budget of `budget` evaluations after
    /// `initial` initial plants are counted.
    pub fn sigma_at(sown: usize, budget: usize, initial: usize, s: &IwoSettings) -> f64 {
        let room = budget.saturating_sub(initial);
        let spent = if room == 0 {
            1.0
        } else {
            (sown as f64 / room as f64).min(1.0)
        };
        (1.0 - spent).powf(s.n) * (s.sigma_initial - s.sigma_final) + s.sigma_final
    }

    /// The sigma of the last iteration's seeds.
    pub fn last_sigma(&self) -> f64 {
        self.sigma
    }

    /// Seeds of the plant of rank `r` (0 = best) in a population of `m`
    /// (the rank rule).
    pub fn seed_count(r: usize, m: usize, s: &IwoSettings) -> usize {
        if m <= 1 {
            return s.s_max;
        }
        let span = (s.s_max - s.s_min) as f64;
        (s.s_min as f64 + span * (m - 1 - r) as f64 / (m - 1) as f64).floor() as usize
    }

    /// Seeds of each plant of fitness `f` (any order) under the settings'
    /// seed rule.
    pub fn seed_counts(f: &[f64], s: &IwoSettings) -> Vec<usize> {
        match s.seed_rule {
            SeedRule::Rank => {
                let order = argsort(f);
                let mut out = vec![0; f.len()];
                for (r, &i) in order.iter().enumerate() {
                    out[i] = Self::seed_count(r, f.len(), s);
                }
                out
            }
            SeedRule::Fitness => {
                let finite = f.iter().copied().filter(|v| v.is_finite());
                let best = finite.clone().fold(f64::INFINITY, f64::min);
                let worst = finite.fold(f64::NEG_INFINITY, f64::max);
                let span = (s.s_max - s.s_min) as f64;
                f.iter()
                    .map(|&v| {
                        if !best.is_finite() || worst == best {
                            // All plants equal (all infinite among them).
                            if v.is_finite() || !best.is_finite() {
                                s.s_max
                            } else {
                                s.s_min
                            }
                        } else if !v.is_finite() {
                            s.s_min
                        } else {
                            let k = s.s_min as f64 + span * (worst - v) / (worst - best);
                            (k.floor() as usize).clamp(s.s_min, s.s_max)
                        }
                    })
                    .collect()
            }
        }
    }

    pub fn bounds(&self) -> &Bounds {
        &self.b
    }

    pub fn settings(&self) -> super::Settings {
        super::Settings::Iwo(self.s.clone())
    }

    /// A restored state fits a run of dimension `dim` ([`super::state`]).
    pub fn check(&self, dim: usize) -> crate::error::Result<()> {
        use super::state::{dim as same_dim, fitness, inside, not_below, rows, scored};
        same_dim("opt.b", self.b.dim(), dim)?;
        let m = rows("opt.x", &self.x, dim, None)?;
        if m > self.s.max_population {
            return Err(crate::error::Error::config(
                "checkpoint.opt.x",
                format!("{m} plants, above max_population {}", self.s.max_population),
            ));
        }
        fitness("opt.f", &self.f, m)?;
        inside("opt.x", &self.x, &self.b)?;
        rows("opt.seeds", &self.seeds, dim, None)?;
        rows("opt.initial", &self.initial, dim, None)?;
        scored("opt.best", &self.best, dim)?;
        not_below("opt.f", &self.f, self.best.f)?;
        inside("opt.best.x", &self.best.x, &self.b)
    }

    /// A restored state's counters are the run's: after `iteration`
    /// iterations it has sown `iteration - 1` generations, every seed of
    /// which was evaluated (`evaluations` counts the initial plants too),
    /// except the last generation's tail when the evaluation cap cut it
    /// (`cut`). The dispersal schedule is read from them.
    pub fn check_progress(
        &self,
        iteration: usize,
        evaluations: usize,
        cut: bool,
        horizon: Horizon,
    ) -> crate::error::Result<()> {
        let fail = |field: &str, msg: String| {
            Err(crate::error::Error::config(
                format!("checkpoint.opt.{field}"),
                msg,
            ))
        };
        if self.horizon != horizon {
            return fail(
                "horizon",
                format!(
                    "{:?}: the dispersal schedule runs over the budget's {horizon:?}",
                    self.horizon
                ),
            );
        }
        let want = iteration.saturating_sub(1);
        if self.t != want || self.started != (iteration > 0) {
            return fail(
                "t",
                format!(
                    "{} generations after {iteration} iterations; a run has sown {want}",
                    self.t
                ),
            );
        }
        let initial = self.initial.len() / self.b.dim().max(1);
        let asked = self.sown + initial;
        if iteration > 0 && !(asked == evaluations || cut && asked > evaluations) {
            return fail(
                "sown",
                format!(
                    "{} seeds and {initial} initial plants, where the run has made {evaluations} \
                     evaluations",
                    self.sown
                ),
            );
        }
        Ok(())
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
        let dim = self.b.dim();
        // Plants are kept sorted best first after every tell.
        let counts = Self::seed_counts(&self.f, &self.s);
        self.sown += counts.iter().sum::<usize>();
        let sigma = match self.horizon {
            Horizon::Iterations(t) => Self::sigma(self.t, t, &self.s),
            Horizon::Evaluations(b) => {
                Self::sigma_at(self.sown, b, self.initial.len() / dim, &self.s)
            }
        };
        self.sigma = sigma;
        let mut seeds = Vec::new();
        for (r, &count) in counts.iter().enumerate() {
            for _ in 0..count {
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

    /// Once the colony is full, its worst plant's fitness for every seed:
    /// the plants come before the seeds in the stable sort, so a seed at or
    /// above the worst plant has `max_population` plants ahead of it and is
    /// not kept. None while the colony is still growing (every seed is kept
    /// and ranked) and for the initial population.
    fn limits(&self) -> Option<Vec<f64>> {
        let dim = self.b.dim();
        let full = self.t > 0 && self.f.len() >= self.s.max_population;
        let worst = *self.f.last()?;
        full.then(|| vec![worst; self.seeds.len() / dim])
    }
}
