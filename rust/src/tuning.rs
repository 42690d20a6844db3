//! The gantry as an optimisation [`Problem`]: eq. 29's fitness over a set of
//! contours, the population evaluated with rayon's order-preserving map.

use crate::config::Config;
use crate::controller::Layout;
use crate::error::Result;
use crate::optim::{start, Budget, Problem, Run, Scores, Settings};
use crate::sim::{Fitness, Scenario, Simulator};

pub struct GantryProblem {
    pub sim: Simulator,
    pub scenarios: Vec<Scenario>,
    lower: Vec<f64>,
    upper: Vec<f64>,
}

impl GantryProblem {
    /// The config's parameter layout and box: 18 gains in [0.1, 1.9]
    /// (Table 3), plus `kc` in `kc_bounds` when `tune_kc` is set.
    pub fn new(cfg: &Config, scenarios: Vec<Scenario>) -> Result<GantryProblem> {
        Self::from_simulator(Simulator::new(cfg)?, scenarios)
    }

    /// [`GantryProblem::new`] on an already built simulator.
    pub fn from_simulator(sim: Simulator, scenarios: Vec<Scenario>) -> Result<GantryProblem> {
        let (lower, upper) = Layout::of(&sim.cfg).bounds();
        Ok(GantryProblem {
            sim,
            scenarios,
            lower,
            upper,
        })
    }

    pub fn named(cfg: &Config, contours: &[&str]) -> Result<GantryProblem> {
        let sim = Simulator::new(cfg)?;
        let sc = sim.scenarios(contours)?;
        Self::new(cfg, sc)
    }
}

impl Problem for GantryProblem {
    fn dim(&self) -> usize {
        self.lower.len()
    }
    fn lower(&self) -> &[f64] {
        &self.lower
    }
    fn upper(&self) -> &[f64] {
        &self.upper
    }
    fn evaluate(&self, pop: &[f64]) -> Vec<f64> {
        // In-box vectors cannot fail validation; a failure would be a bug,
        // and is ranked last rather than aborting the run.
        self.sim
            .fitness_batch(pop, self.dim(), &self.scenarios)
            .into_iter()
            .map(|r| r.unwrap_or(f64::INFINITY))
            .collect()
    }
    /// Early abandoning: ITAE only grows along a run, so a row stops once a
    /// lower bound on its fitness reaches its limit
    /// ([`Simulator::fitness_batch_within`]).
    fn evaluate_within(&self, pop: &[f64], limits: &[f64]) -> Scores {
        let mut s = Scores::default();
        for (row, r) in self
            .sim
            .fitness_batch_within(pop, self.dim(), &self.scenarios, limits)
            .into_iter()
            .enumerate()
        {
            s.values.push(match r {
                Ok(Fitness::Value(f)) => f,
                Ok(Fitness::Abandoned(work)) => {
                    s.abandoned.push((row, work));
                    f64::INFINITY
                }
                Err(_) => f64::INFINITY,
            });
        }
        s
    }
}

/// Tune the gantry to completion with early abandoning (Rust API; Python
/// drives [`Run`] itself).
pub fn tune(
    cfg: &Config,
    contours: &[&str],
    settings: &Settings,
    budget: Budget,
    seed: u64,
) -> Result<Run> {
    let p = GantryProblem::named(cfg, contours)?;
    let mut run = start(&p, settings, budget, seed, None)?;
    run.set_early_abandoning(true);
    while run.step(&p).is_some() {}
    Ok(run)
}
