//! Grey wolf optimiser (Mirjalili, Mirjalili and Lewis 2014), eq. 21-27 of
//! the paper as written, with no greedy acceptance: every wolf moves.
//!
//! Leaders alpha, beta, delta are the three best positions found so far.
//! For move t = 1..T, `a = 2 - 2 (t - 1) / T` (2 at the first move, as in
//! Mirjalili's reference code where the loop counter starts at 0). Over an
//! evaluation budget B, T is the number of moves B buys,
//! `ceil(B / population) - 1`, so the last move has `a = 2 / T`, one step
//! from 0.

use super::settings::GwoSettings;
use super::{Bounds, Horizon, Optimizer, Rng, Scored};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Gwo {
    s: GwoSettings,
    b: Bounds,
    iterations: usize,
    rng: Rng,
    x: Vec<f64>,
    #[serde(with = "super::nonfinite::vec")]
    f: Vec<f64>,
    /// Leaders (alpha, beta, delta), best first.
    leaders: [Scored; 3],
    moves: usize,
    started: bool,
}

impl Gwo {
    pub fn new(
        s: GwoSettings,
        b: Bounds,
        horizon: Horizon,
        mut rng: Rng,
        init: Option<Vec<f64>>,
    ) -> Gwo {
        let n = s.population;
        let iterations = Self::moves_of(horizon, n);
        let dim = b.dim();
        let x = b.initial_population(init, n, &mut rng);
        // Until candidates are evaluated the leaders are the first three
        // wolves (with unknown fitness), so every move has positions to follow.
        let leader = |i: usize| Scored::unknown(&x[i * dim..(i + 1) * dim]);
        Gwo {
            f: vec![f64::INFINITY; n],
            leaders: [leader(0), leader(1), leader(2)],
            x,
            s,
            b,
            iterations: iterations.max(1),
            rng,
            moves: 0,
            started: false,
        }
    }

    /// Moves T the schedule of `a` runs over: the horizon's iterations, or
    /// the moves an evaluation budget buys after the initial pack.
    pub fn moves_of(horizon: Horizon, population: usize) -> usize {
        match horizon {
            Horizon::Iterations(t) => t,
            Horizon::Evaluations(b) => b.div_ceil(population.max(1)).saturating_sub(1),
        }
        .max(1)
    }

    /// The convergence factor of the last move (2 before the first).
    pub fn a(&self) -> f64 {
        Self::a_of(self.moves.max(1), self.iterations)
    }

    pub fn bounds(&self) -> &Bounds {
        &self.b
    }

    pub fn settings(&self) -> super::Settings {
        super::Settings::Gwo(self.s.clone())
    }

    /// A restored state fits a run of dimension `dim` ([`super::state`]).
    pub fn check(&self, dim: usize) -> crate::error::Result<()> {
        use super::state::{dim as same_dim, fitness, inside, not_below, rows, scored};
        let n = self.s.population;
        same_dim("opt.b", self.b.dim(), dim)?;
        rows("opt.x", &self.x, dim, Some(n))?;
        inside("opt.x", &self.x, &self.b)?;
        fitness("opt.f", &self.f, n)?;
        for (i, l) in self.leaders.iter().enumerate() {
            let field = format!("opt.leaders[{i}]");
            scored(&field, l, dim)?;
            inside(&format!("{field}.x"), &l.x, &self.b)?;
        }
        let best = self.leaders[0].f;
        not_below("opt.f", &self.f, best)?;
        let lf: Vec<f64> = self.leaders.iter().map(|l| l.f).collect();
        not_below("opt.leaders", &lf, best)
    }

    /// A restored state's move counter is the run's: after `iteration`
    /// iterations the pack has moved `iteration - 1` times (the first
    /// evaluates the initial pack). The schedule of `a` is read from it.
    pub fn check_progress(&self, iteration: usize, horizon: Horizon) -> crate::error::Result<()> {
        // The schedule's length is the budget's, as the run was built.
        let t = Self::moves_of(horizon, self.s.population).max(1);
        if self.iterations != t {
            return Err(crate::error::Error::config(
                "checkpoint.opt.iterations",
                format!(
                    "{}: the schedule of a over the budget's horizon has {t} moves",
                    self.iterations
                ),
            ));
        }
        let want = iteration.saturating_sub(1);
        if self.moves != want || self.started != (iteration > 0) {
            return Err(crate::error::Error::config(
                "checkpoint.opt.moves",
                format!(
                    "{} (started: {}); at this checkpoint ({iteration} iterations, the first \
                     evaluating the initial pack) a run has moved {want} times",
                    self.moves, self.started
                ),
            ));
        }
        Ok(())
    }

    /// The convergence factor of move `t` (1-based) of `iterations`.
    pub fn a_of(t: usize, iterations: usize) -> f64 {
        2.0 - 2.0 * (t as f64 - 1.0) / iterations.max(1) as f64
    }
}

impl Optimizer for Gwo {
    fn ask(&mut self) -> Vec<f64> {
        if self.started {
            self.moves += 1;
            let a = Self::a_of(self.moves, self.iterations);
            let dim = self.b.dim();
            for i in 0..self.s.population {
                for d in 0..dim {
                    let k = i * dim + d;
                    let xk = self.x[k];
                    let mut sum = 0.0;
                    for l in 0..3 {
                        let r1 = self.rng.uniform();
                        let r2 = self.rng.uniform();
                        let big_a = 2.0 * a * r1 - a;
                        let c = 2.0 * r2;
                        let xl = self.leaders[l].x[d];
                        let dist = (c * xl - xk).abs();
                        sum += xl - big_a * dist;
                    }
                    self.x[k] = self.b.clamp(d, sum / 3.0);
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
            let xi = &self.x[i * dim..(i + 1) * dim];
            let new = Scored {
                x: xi.to_vec(),
                f: fi,
            };
            if fi < self.leaders[0].f {
                self.leaders.rotate_right(1);
                self.leaders[0] = new;
            } else if fi < self.leaders[1].f {
                self.leaders[2] = std::mem::replace(&mut self.leaders[1], new);
            } else if fi < self.leaders[2].f {
                self.leaders[2] = new;
            }
        }
    }

    fn population_fitness(&self) -> Vec<f64> {
        self.f.clone()
    }

    fn best(&self) -> (Vec<f64>, f64) {
        (self.leaders[0].x.clone(), self.leaders[0].f)
    }

    /// The third leader's fitness before the pack is told: the leaders only
    /// improve as a batch is told, so a wolf at or above it enters none of
    /// them.
    fn limits(&self) -> Option<Vec<f64>> {
        Some(vec![self.leaders[2].f; self.s.population])
    }
}
