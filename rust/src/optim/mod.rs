//! Metaheuristics (specification §10): a population-at-once [`Problem`], a
//! step-wise ask/tell [`Optimizer`], the run driver with budgets and history,
//! and seeding.
//!
//! Determinism: every random number is drawn inside `ask` (sequential); the
//! driver evaluates the asked population with an order-preserving map, so a
//! seed gives bit-identical runs for any thread count.

pub mod bbo;
pub mod cmaes;
pub mod de;
pub mod executor;
pub mod functions;
pub mod gwo;
pub mod iwo;
pub mod nonfinite;
pub mod pso;
pub mod settings;
mod state;

use crate::error::{Error, Result};
use rand_chacha::rand_core::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

pub use executor::{execute, Evaluate, Flow, Observer, Outcome};
pub use settings::{Algorithm, Settings};

/// A minimisation problem on a box, evaluated a whole population at a time.
pub trait Problem: Sync {
    fn dim(&self) -> usize;
    fn lower(&self) -> &[f64];
    fn upper(&self) -> &[f64];
    /// Fitness of each row of the row-major `(rows, dim)` array `pop`.
    fn evaluate(&self, pop: &[f64]) -> Vec<f64>;
    /// [`Problem::evaluate`] where row `i` is only needed if its fitness is
    /// below `limits[i]` ([`Optimizer::limits`]): a problem that can tell
    /// early that a row's fitness reaches its limit may stop it and report
    /// it abandoned. By default every row is evaluated whole.
    fn evaluate_within(&self, pop: &[f64], limits: &[f64]) -> Scores {
        let _ = limits;
        self.evaluate(pop).into()
    }
    /// [`Problem::evaluate_within`] when `limits` is given, else
    /// [`Problem::evaluate`].
    fn score(&self, pop: &[f64], limits: Option<&[f64]>) -> Scores {
        match limits {
            Some(l) => self.evaluate_within(pop, l),
            None => self.evaluate(pop).into(),
        }
    }
}

/// The fitness of a batch's rows. A row abandoned early (its fitness was
/// known to be at least its limit, so it could not change the search) has
/// the value +inf and is listed in `abandoned` with the fraction of its
/// work that ran.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Scores {
    pub values: Vec<f64>,
    /// `(row, fraction of its work done)`, rows ascending.
    pub abandoned: Vec<(usize, f64)>,
}

impl From<Vec<f64>> for Scores {
    fn from(values: Vec<f64>) -> Scores {
        Scores {
            values,
            abandoned: Vec::new(),
        }
    }
}

/// The random source of an optimiser: ChaCha8 seeded from a u64.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(into = "RngState", try_from = "RngState")]
pub struct Rng(ChaCha8Rng);

/// Serialised form of [`Rng`]: seed, stream and position (the 128-bit word
/// position as a decimal string, which JSON numbers cannot hold).
#[derive(Serialize, Deserialize)]
struct RngState {
    seed: Vec<u8>,
    stream: u64,
    word_pos: String,
}

impl From<Rng> for RngState {
    fn from(r: Rng) -> RngState {
        RngState {
            seed: r.0.get_seed().to_vec(),
            stream: r.0.get_stream(),
            word_pos: r.0.get_word_pos().to_string(),
        }
    }
}

impl TryFrom<RngState> for Rng {
    type Error = String;
    fn try_from(s: RngState) -> std::result::Result<Rng, String> {
        let seed: [u8; 32] = s
            .seed
            .try_into()
            .map_err(|_| "rng seed must be 32 bytes".to_string())?;
        let pos: u128 = s
            .word_pos
            .parse()
            .map_err(|e| format!("rng word_pos: {e}"))?;
        let mut r = ChaCha8Rng::from_seed(seed);
        r.set_stream(s.stream);
        r.set_word_pos(pos);
        Ok(Rng(r))
    }
}

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(ChaCha8Rng::seed_from_u64(seed))
    }
    /// Uniform in [0, 1) with 53 random bits.
    #[inline]
    pub fn uniform(&mut self) -> f64 {
        (self.0.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
    #[inline]
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }
    /// Standard normal by the Box-Muller transform (one value per call).
    pub fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform(); // (0, 1]
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// A point and its fitness.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scored {
    pub x: Vec<f64>,
    #[serde(with = "nonfinite::num")]
    pub f: f64,
}

impl Scored {
    pub fn unknown(x: &[f64]) -> Scored {
        Scored {
            x: x.to_vec(),
            f: f64::INFINITY,
        }
    }
}

/// Box bounds shared by the algorithms.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Bounds {
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
}

/// The largest magnitude a bound may have ([`Bounds::new`]).
pub const MAX_BOUND: f64 = 1e300;

impl Bounds {
    pub fn new(lower: Vec<f64>, upper: Vec<f64>) -> Result<Bounds> {
        if lower.len() != upper.len() || lower.is_empty() {
            return Err(Error::params(
                "bounds",
                format!(
                    "lower and upper must have the same, non-zero length, got {} and {}",
                    lower.len(),
                    upper.len()
                ),
            ));
        }
        for (i, (l, u)) in lower.iter().zip(&upper).enumerate() {
            if !(l.is_finite() && u.is_finite()) || l >= u {
                return Err(Error::params(
                    "bounds",
                    format!("dimension {i}: need finite lower < upper, got [{l}, {u}]"),
                ));
            }
            // The algorithms add multiples of the width to points in the
            // box: within +-1e300, none of that overflows to infinity.
            if l.abs() > MAX_BOUND || u.abs() > MAX_BOUND {
                return Err(Error::params(
                    "bounds",
                    format!("dimension {i}: each bound must be within +-1e300, got [{l}, {u}]"),
                ));
            }
        }
        Ok(Bounds { lower, upper })
    }
    pub fn dim(&self) -> usize {
        self.lower.len()
    }
    #[inline]
    pub fn clamp(&self, d: usize, x: f64) -> f64 {
        x.clamp(self.lower[d], self.upper[d])
    }
    pub fn random_point(&self, rng: &mut Rng, out: &mut Vec<f64>) {
        for d in 0..self.dim() {
            out.push(rng.range(self.lower[d], self.upper[d]));
        }
    }

    /// `init` if given, else `n` points uniform in the box (row-major).
    pub fn initial_population(&self, init: Option<Vec<f64>>, n: usize, rng: &mut Rng) -> Vec<f64> {
        init.unwrap_or_else(|| {
            let mut x = Vec::with_capacity(n * self.dim());
            for _ in 0..n {
                self.random_point(rng, &mut x);
            }
            x
        })
    }
}

/// An ask/tell optimiser. `ask` returns the next candidates (row-major);
/// `tell` receives their fitness in the same order (+inf for candidates the
/// budget did not allow to be evaluated).
pub trait Optimizer: Send {
    fn ask(&mut self) -> Vec<f64>;
    fn tell(&mut self, fitness: &[f64]);
    /// Fitness of the current population (for the history's mean and std).
    fn population_fitness(&self) -> Vec<f64>;
    /// Best point and fitness found so far.
    fn best(&self) -> (Vec<f64>, f64);
    /// Per row of the last ask, a limit such that telling any fitness at or
    /// above it moves the search exactly as telling +inf would (the same
    /// future asks, the same best): a row whose fitness is known to reach
    /// its limit need not be evaluated to the end. `None` where no such
    /// limit is exact (the default).
    fn limits(&self) -> Option<Vec<f64>> {
        None
    }
}

/// Any of the optimisers; serialisable with its full state (RNG
/// included) for checkpoints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "algorithm", rename_all = "lowercase")]
pub enum AnyOptimizer {
    Pso(pso::Pso),
    Iwo(iwo::Iwo),
    Gwo(gwo::Gwo),
    Bbo(bbo::Bbo),
    De(de::De),
    Cmaes(Box<cmaes::Cmaes>),
}

macro_rules! each {
    ($self:ident, $o:ident => $e:expr) => {
        match $self {
            AnyOptimizer::Pso($o) => $e,
            AnyOptimizer::Iwo($o) => $e,
            AnyOptimizer::Gwo($o) => $e,
            AnyOptimizer::Bbo($o) => $e,
            AnyOptimizer::De($o) => $e,
            AnyOptimizer::Cmaes($o) => $e,
        }
    };
}

impl AnyOptimizer {
    /// The state fits a run of dimension `dim` (for restored checkpoints).
    pub fn check(&self, dim: usize) -> Result<()> {
        let s = self;
        each!(s, o => o.check(dim))
    }

    /// The counters a schedule is read from fit a run's `iteration` and
    /// `evaluations` (GWO's moves, IWO's generations and seeds sown);
    /// `cut`: the evaluation cap cut the last batch short.
    pub fn check_progress(
        &self,
        iteration: usize,
        evaluations: usize,
        cut: bool,
        horizon: Horizon,
    ) -> Result<()> {
        match self {
            AnyOptimizer::Gwo(o) => o.check_progress(iteration, horizon),
            AnyOptimizer::Iwo(o) => o.check_progress(iteration, evaluations, cut, horizon),
            _ => Ok(()),
        }
    }

    pub fn bounds(&self) -> &Bounds {
        let s = self;
        each!(s, o => o.bounds())
    }

    pub fn settings(&self) -> Settings {
        let s = self;
        each!(s, o => o.settings())
    }

    /// The value of the algorithm's schedule at its last step, where it has
    /// one: GWO's `a`, IWO's sigma, CMA-ES's step size (fraction of each
    /// range).
    pub fn schedule(&self) -> Option<f64> {
        match self {
            AnyOptimizer::Gwo(o) => Some(o.a()),
            AnyOptimizer::Iwo(o) => Some(o.last_sigma()),
            AnyOptimizer::Cmaes(o) => Some(o.sigma()),
            _ => None,
        }
    }
}

impl Optimizer for AnyOptimizer {
    fn ask(&mut self) -> Vec<f64> {
        each!(self, o => o.ask())
    }
    fn tell(&mut self, fitness: &[f64]) {
        each!(self, o => o.tell(fitness))
    }
    fn population_fitness(&self) -> Vec<f64> {
        each!(self, o => o.population_fitness())
    }
    fn best(&self) -> (Vec<f64>, f64) {
        each!(self, o => o.best())
    }
    fn limits(&self) -> Option<Vec<f64>> {
        each!(self, o => o.limits())
    }
}

/// Update steps of a run whose budget names neither `iterations` nor
/// `max_evaluations` (the paper's 200).
pub const DEFAULT_ITERATIONS: usize = 200;

/// What the schedules of an optimiser (GWO's `a`, IWO's sigma) run over:
/// a number of update steps, or an evaluation budget (the initial
/// population's evaluations included), so that a schedule ends where the
/// run ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Horizon {
    Iterations(usize),
    Evaluations(usize),
}

/// Build an optimiser for `bounds`; `horizon` sets the schedules (GWO's
/// `a`, IWO's sigma; [`Budget::horizon`]); `initial` (row-major) replaces
/// the random initial population (its first rows are used).
pub fn build(
    settings: &Settings,
    bounds: Bounds,
    horizon: Horizon,
    seed: u64,
    initial: Option<&[f64]>,
) -> Result<AnyOptimizer> {
    settings.validate()?;
    let rng = Rng::new(seed);
    let dim = bounds.dim();
    let needed = settings.initial_population(dim);
    let init = match initial {
        Some(x) => {
            if x.len() % dim != 0 || x.len() / dim < needed {
                return Err(Error::params(
                    "initial",
                    format!(
                        "need at least {needed} rows of {dim} values, got {} values",
                        x.len()
                    ),
                ));
            }
            if let Some(v) = x.iter().find(|v| !v.is_finite()) {
                return Err(Error::params(
                    "initial",
                    format!("values must be finite, got {v:?}"),
                ));
            }
            let outside = x[..needed * dim].iter().enumerate().find(|&(i, &v)| {
                let d = i % dim;
                v < bounds.lower[d] || v > bounds.upper[d]
            });
            if let Some((i, v)) = outside {
                let d = i % dim;
                return Err(Error::params(
                    "initial",
                    format!(
                        "row {}, entry {d} = {v} lies outside the box [{}, {}]",
                        i / dim,
                        bounds.lower[d],
                        bounds.upper[d]
                    ),
                ));
            }
            Some(x[..needed * dim].to_vec())
        }
        None => None,
    };
    Ok(match settings {
        Settings::Pso(s) => AnyOptimizer::Pso(pso::Pso::new(s.clone(), bounds, rng, init)),
        Settings::Gwo(s) => AnyOptimizer::Gwo(gwo::Gwo::new(s.clone(), bounds, horizon, rng, init)),
        Settings::Iwo(s) => AnyOptimizer::Iwo(iwo::Iwo::new(s.clone(), bounds, horizon, rng, init)),
        Settings::Bbo(s) => AnyOptimizer::Bbo(bbo::Bbo::new(s.clone(), bounds, rng, init)),
        Settings::De(s) => AnyOptimizer::De(de::De::new(s.clone(), bounds, rng, init)),
        Settings::Cmaes(s) => {
            AnyOptimizer::Cmaes(Box::new(cmaes::Cmaes::new(s.clone(), bounds, rng, init)))
        }
    })
}

/// When to stop. With `max_evaluations` alone, the run stops at the budget
/// and the schedules run over it; with both, the run stops at whichever
/// comes first (its `stop` says which) and the schedules run over
/// `iterations`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Budget {
    /// Update steps after the initial population.
    pub iterations: Option<usize>,
    /// Evaluation cap, met exactly (the last batch is cut short).
    pub max_evaluations: Option<usize>,
    /// Stop once the best fitness is at or below this.
    pub target: Option<f64>,
    pub time_limit: Option<Duration>,
}

impl Budget {
    /// A validated budget: `max_evaluations` at least 1; `time_limit` (s)
    /// finite, positive and representable as a duration; `target` not NaN;
    /// neither `iterations` nor `max_evaluations` given: the paper's
    /// [`DEFAULT_ITERATIONS`]. Errors name the field (`prefix` + field name).
    pub fn new(
        iterations: Option<usize>,
        max_evaluations: Option<usize>,
        target: Option<f64>,
        time_limit: Option<f64>,
        prefix: &str,
    ) -> Result<Budget> {
        if max_evaluations == Some(0) {
            return Err(Error::config(
                format!("{prefix}max_evaluations"),
                "must be >= 1, got 0",
            ));
        }
        if let Some(t) = target.filter(|t| t.is_nan()) {
            return Err(Error::config(
                format!("{prefix}target"),
                format!("must be a number, got {t:?}"),
            ));
        }
        let time_limit = match time_limit {
            None => None,
            Some(t) => Some(
                Duration::try_from_secs_f64(t)
                    .ok()
                    .filter(|_| t.is_finite() && t > 0.0)
                    .ok_or_else(|| {
                        Error::config(
                            format!("{prefix}time_limit"),
                            format!(
                                "must be finite, > 0 and at most {:e} seconds, got {t:?}",
                                Duration::MAX.as_secs_f64()
                            ),
                        )
                    })?,
            ),
        };
        let iterations = match (iterations, max_evaluations) {
            (None, None) => Some(DEFAULT_ITERATIONS),
            (it, _) => it,
        };
        Ok(Budget {
            iterations,
            max_evaluations,
            target,
            time_limit,
        })
    }
}

impl Budget {
    /// A budget of `iterations` update steps and nothing else.
    pub fn iterations(iterations: usize) -> Budget {
        Budget {
            iterations: Some(iterations),
            ..Budget::default()
        }
    }

    /// A budget of `max_evaluations` evaluations and nothing else.
    pub fn evaluations(max_evaluations: usize) -> Budget {
        Budget {
            max_evaluations: Some(max_evaluations),
            ..Budget::default()
        }
    }

    /// What the schedules run over: `iterations` when given, else
    /// `max_evaluations`, else the default iterations.
    pub fn horizon(&self) -> Horizon {
        match (self.iterations, self.max_evaluations) {
            (Some(t), _) => Horizon::Iterations(t),
            (None, Some(b)) => Horizon::Evaluations(b),
            (None, None) => Horizon::Iterations(DEFAULT_ITERATIONS),
        }
    }
}

/// One row of the history.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Record {
    /// 0 for the initial population, then 1, 2, ...
    pub iteration: usize,
    pub evaluations: usize,
    #[serde(with = "nonfinite::num")]
    pub best: f64,
    #[serde(with = "nonfinite::num")]
    pub mean: f64,
    #[serde(with = "nonfinite::num")]
    pub std: f64,
    pub best_x: Vec<f64>,
    /// Evaluations of this iteration abandoned early (counted in
    /// `evaluations`; left out of `mean` and `std`).
    #[serde(default)]
    pub abandoned: usize,
    /// The work those abandoned evaluations did, in evaluations (the sum of
    /// the fractions of their samples that ran).
    #[serde(default)]
    pub abandoned_work: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    Iterations,
    MaxEvaluations,
    Target,
    TimeLimit,
    /// The caller stopped the run (callback or signal).
    Stopped,
}

impl StopReason {
    /// Its name in results: "iterations", "max_evaluations", "target",
    /// "time_limit" or "callback" (a caller's stop).
    pub fn name(self) -> &'static str {
        match self {
            StopReason::Iterations => "iterations",
            StopReason::MaxEvaluations => "max_evaluations",
            StopReason::Target => "target",
            StopReason::TimeLimit => "time_limit",
            StopReason::Stopped => "callback",
        }
    }
}

/// A run in progress: drive it with [`Run::step`] until it returns `None`.
/// Serialisable (optimiser and RNG state included), so a run can be
/// checkpointed between iterations and resumed bit-identically.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Run {
    opt: AnyOptimizer,
    dim: usize,
    budget: Budget,
    pub evaluations: usize,
    pub iteration: usize,
    pub history: Vec<Record>,
    /// Wall time spent before the current process took the run over.
    elapsed_before: f64,
    #[serde(skip, default = "Instant::now")]
    started: Instant,
    pub stop: Option<StopReason>,
    /// Whether the run applies the optimiser's limits
    /// ([`Optimizer::limits`]) and passes them to the evaluator to abandon
    /// evaluations early.
    #[serde(default)]
    early_abandoning: bool,
}

impl Run {
    pub fn new(opt: AnyOptimizer, dim: usize, budget: Budget) -> Run {
        Run {
            opt,
            dim,
            budget,
            evaluations: 0,
            iteration: 0,
            history: Vec::new(),
            elapsed_before: 0.0,
            started: Instant::now(),
            stop: None,
            early_abandoning: false,
        }
    }

    /// Early abandoning on or off. On, every iteration takes the
    /// optimiser's limits: a row whose fitness reaches its limit is told as
    /// +inf (which moves the search exactly as its value would), counted in
    /// the record's `abandoned` and left out of `mean` and `std`; and the
    /// evaluator is given the limits so that it may stop such rows early.
    /// The results and best vectors are the same bits either way; so is the
    /// history but for `mean`, `std` and the two abandoning columns.
    pub fn set_early_abandoning(&mut self, on: bool) {
        self.early_abandoning = on;
    }

    pub fn early_abandoning(&self) -> bool {
        self.early_abandoning
    }

    pub fn dim(&self) -> usize {
        self.dim
    }

    pub fn budget(&self) -> &Budget {
        &self.budget
    }

    pub fn finished(&self) -> bool {
        self.stop.is_some()
    }

    /// Ask for the next batch, cut to the remaining evaluation budget.
    /// Returns `(candidates, rows to evaluate)`.
    pub fn ask(&mut self) -> (Vec<f64>, usize) {
        let cand = self.opt.ask();
        let rows = cand.len() / self.dim;
        let allowed = match self.budget.max_evaluations {
            Some(m) => rows.min(m.saturating_sub(self.evaluations)),
            None => rows,
        };
        (cand, allowed)
    }

    /// Report the fitness of the first `values.len()` rows of the last ask
    /// (NaN counts as +inf) and record the iteration.
    pub fn tell(&mut self, rows: usize, values: &[f64]) -> &Record {
        self.tell_scores(rows, &Scores::from(values.to_vec()), None)
    }

    /// [`Run::tell`] with the rows the evaluator abandoned and the limits
    /// of the batch: abandoned rows, and rows whose fitness reached their
    /// limit, are told as +inf and counted in the record (a row that ran in
    /// full counts as a whole evaluation's work).
    pub fn tell_scores(&mut self, rows: usize, scores: &Scores, limits: Option<&[f64]>) -> &Record {
        let values = &scores.values;
        let mut fit: Vec<f64> = values
            .iter()
            .map(|v| if v.is_nan() { f64::INFINITY } else { *v })
            .collect();
        let evaluated = fit.len();
        let mut work = vec![None; evaluated];
        for &(row, w) in &scores.abandoned {
            if row < evaluated {
                work[row] = Some(w);
            }
        }
        if let Some(l) = limits {
            for ((w, f), l) in work.iter_mut().zip(&fit).zip(l) {
                if w.is_none() && *f >= *l {
                    *w = Some(1.0);
                }
            }
        }
        for (f, w) in fit.iter_mut().zip(&work) {
            if w.is_some() {
                *f = f64::INFINITY;
            }
        }
        let abandoned = work.iter().flatten().count();
        let abandoned_work: f64 = work.iter().flatten().sum();
        fit.resize(rows, f64::INFINITY);
        self.opt.tell(&fit);
        self.evaluations += evaluated;
        let (best_x, best) = self.opt.best();
        let pf = self.opt.population_fitness();
        let (mean, std) = mean_std(&pf);
        self.history.push(Record {
            iteration: self.iteration,
            evaluations: self.evaluations,
            best,
            mean,
            std,
            best_x,
            abandoned,
            abandoned_work,
        });
        self.iteration += 1;
        if self.budget.iterations.is_some_and(|t| self.iteration > t) {
            self.stop = Some(StopReason::Iterations);
        }
        if let Some(m) = self.budget.max_evaluations {
            if self.evaluations >= m {
                self.stop = Some(StopReason::MaxEvaluations);
            }
        }
        if let Some(t) = self.budget.target {
            if best <= t {
                self.stop = Some(StopReason::Target);
            }
        }
        if let Some(l) = self.budget.time_limit {
            if self.elapsed() >= l {
                self.stop = Some(StopReason::TimeLimit);
            }
        }
        self.history.last().expect("just pushed")
    }

    /// One iteration: ask, evaluate the rows the budget allows, tell.
    pub fn step_with<E>(
        &mut self,
        evaluate: &mut Evaluate<'_, E>,
    ) -> std::result::Result<Record, E> {
        let (cand, allowed) = self.ask();
        let rows = cand.len() / self.dim;
        let limits = if self.early_abandoning {
            self.opt.limits().map(|mut l| {
                l.truncate(allowed);
                l
            })
        } else {
            None
        };
        let scores = if allowed > 0 {
            evaluate(&cand[..allowed * self.dim], limits.as_deref())?
        } else {
            Scores::default()
        };
        Ok(self.tell_scores(rows, &scores, limits.as_deref()).clone())
    }

    /// One iteration on a Rust problem; `None` once finished.
    pub fn step(&mut self, problem: &dyn Problem) -> Option<Record> {
        if self.finished() {
            return None;
        }
        let r: std::result::Result<Record, std::convert::Infallible> =
            self.step_with(&mut |pop, limits| Ok(problem.score(pop, limits)));
        r.ok()
    }

    pub fn best(&self) -> (Vec<f64>, f64) {
        self.opt.best()
    }

    /// The optimiser and its state.
    pub fn optimizer(&self) -> &AnyOptimizer {
        &self.opt
    }

    /// The run as JSON (full optimiser and RNG state), for a checkpoint.
    pub fn to_json(&self) -> String {
        let mut r = self.clone();
        r.elapsed_before = self.elapsed().as_secs_f64();
        serde_json::to_string(&r).expect("a run always serialises")
    }

    /// Restore a run from [`Run::to_json`]; its clock continues from the
    /// stored elapsed time.
    pub fn from_json(text: &str) -> Result<Run> {
        let run: Run = serde_json::from_str(text).map_err(|e| {
            let why = crate::error::without_position(e);
            Error::config("checkpoint", format!("not a valid checkpoint: {why}"))
        })?;
        // Wall time is user-visible and feeds `Duration`: a sane, finite span.
        if !(run.elapsed_before.is_finite() && (0.0..1e12).contains(&run.elapsed_before)) {
            return Err(Error::config(
                "checkpoint.elapsed_before",
                format!(
                    "must be a finite number of seconds in [0, 1e12), got {:?}",
                    run.elapsed_before
                ),
            ));
        }
        Ok(run)
    }

    /// A run restored from a checkpoint fits the problem it is to continue
    /// on (bounds, dimension, budget) and its state is one a run can be in:
    /// every size consistent, every point finite, no NaN or -inf fitness,
    /// its counters in step with its history.
    pub fn check(&self, bounds: &Bounds, budget: &Budget) -> Result<()> {
        let fail =
            |field: &str, msg: String| Err(Error::config(format!("checkpoint.{field}"), msg));
        if self.dim != bounds.dim() {
            return fail(
                "dim",
                format!("{}, the problem's is {}", self.dim, bounds.dim()),
            );
        }
        if &self.budget != budget {
            fn show<T: std::fmt::Debug>(v: Option<T>) -> String {
                v.map_or_else(|| "none".into(), |x| format!("{x:?}"))
            }
            let secs = |b: &Budget| b.time_limit.map(|d| d.as_secs_f64());
            let (a, b) = (&self.budget, budget);
            let fields = [
                ("iterations", show(a.iterations), show(b.iterations)),
                (
                    "max_evaluations",
                    show(a.max_evaluations),
                    show(b.max_evaluations),
                ),
                ("target", show(a.target), show(b.target)),
                ("time_limit", show(secs(a)), show(secs(b))),
            ];
            let diff: Vec<String> = fields
                .iter()
                .filter(|(_, x, y)| x != y)
                .map(|(name, x, y)| format!("{name} {x} against {y}"))
                .collect();
            return fail(
                "budget",
                format!("differs from config.toml's ({})", diff.join("; ")),
            );
        }
        self.opt.check(self.dim)?;
        if self.opt.bounds() != bounds {
            return fail(
                "opt.b",
                "the optimiser's box differs from the problem's".into(),
            );
        }
        self.opt
            .settings()
            .validate()
            .map_err(|e| Error::config(format!("checkpoint.opt.s.{}", e.field), e.message))?;
        if self.iteration != self.history.len() {
            return fail(
                "iteration",
                format!(
                    "{} with {} history rows",
                    self.iteration,
                    self.history.len()
                ),
            );
        }
        if self.history.last().map_or(0, |r| r.evaluations) != self.evaluations {
            return fail(
                "evaluations",
                format!("{} does not match the history", self.evaluations),
            );
        }
        if let Some(t) = budget.iterations.filter(|&t| self.iteration > t + 1) {
            return fail(
                "iteration",
                format!("{} is past the budget's {t}", self.iteration),
            );
        }
        if let Some(m) = budget.max_evaluations.filter(|&m| self.evaluations > m) {
            return fail(
                "evaluations",
                format!("{} is past the budget's {m}", self.evaluations),
            );
        }
        // The run's counters hold; the optimiser's must be theirs.
        let cut = budget.max_evaluations == Some(self.evaluations);
        self.opt
            .check_progress(self.iteration, self.evaluations, cut, budget.horizon())?;
        let inside = |x: &[f64]| {
            x.iter()
                .zip(bounds.lower.iter().zip(&bounds.upper))
                .all(|(v, (lo, hi))| (lo..=hi).contains(&v))
        };
        let mut last_evaluations = 0;
        for (k, r) in self.history.iter().enumerate() {
            if r.iteration != k {
                return fail(
                    "history",
                    format!(
                        "row {k} says iteration {}; a run numbers its rows 0, 1, 2, ...",
                        r.iteration
                    ),
                );
            }
            if r.evaluations < last_evaluations {
                return fail(
                    "history",
                    format!(
                        "row {k} has {} evaluations, fewer than the row before's {last_evaluations}",
                        r.evaluations
                    ),
                );
            }
            last_evaluations = r.evaluations;
            if r.best.is_nan() || r.best == f64::NEG_INFINITY {
                return fail(
                    "history",
                    format!("row {k}'s best must be a number or +inf, got {}", r.best),
                );
            }
            if r.best_x.len() != self.dim {
                return fail(
                    "history",
                    format!(
                        "row {k}'s best vector has {} values, the run's dimension is {}",
                        r.best_x.len(),
                        self.dim
                    ),
                );
            }
            if !inside(&r.best_x) {
                return fail(
                    "history",
                    format!("row {}'s best vector lies outside the box", r.iteration),
                );
            }
        }
        let (x, f) = self.opt.best();
        if self.iteration > 0 && !inside(&x) {
            return fail("opt", "the best vector lies outside the box".into());
        }
        if let Some(last) = self.history.last() {
            if last.best.to_bits() != f.to_bits() {
                return fail(
                    "opt",
                    format!(
                        "the optimiser's best fitness {f} is not the history's last best {}",
                        last.best
                    ),
                );
            }
            if last.best_x != x {
                return fail(
                    "opt",
                    format!(
                        "the optimiser's best vector is not the history's last best vector \
                         (both of fitness {f})"
                    ),
                );
            }
        }
        match self.stop {
            Some(StopReason::Target) if budget.target.is_none_or(|t| f > t) => {
                return fail(
                    "stop",
                    "says the target was reached, and the budget has none or the best is \
                     above it"
                        .into(),
                );
            }
            Some(StopReason::Iterations)
                if budget.iterations.is_none_or(|t| self.iteration <= t) =>
            {
                return fail(
                    "stop",
                    "says the iterations were spent, and they were not".into(),
                );
            }
            Some(StopReason::MaxEvaluations)
                if budget.max_evaluations.is_none_or(|m| self.evaluations < m) =>
            {
                return fail(
                    "stop",
                    "says the evaluation budget was spent, and it was not".into(),
                );
            }
            _ => {}
        }
        Ok(())
    }

    /// Wall time of the run, across resumes.
    pub fn elapsed(&self) -> Duration {
        Duration::from_secs_f64(self.elapsed_before) + self.started.elapsed()
    }
}

/// Mean and population standard deviation over the finite values (NaN if none).
pub fn mean_std(v: &[f64]) -> (f64, f64) {
    let finite: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if finite.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = finite.len() as f64;
    let mean = finite.iter().sum::<f64>() / n;
    let var = finite.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// A new run of `settings` on a Rust problem's box, not started.
pub fn start(
    problem: &dyn Problem,
    settings: &Settings,
    budget: Budget,
    seed: u64,
    initial: Option<&[f64]>,
) -> Result<Run> {
    let bounds = Bounds::new(problem.lower().to_vec(), problem.upper().to_vec())?;
    let opt = build(settings, bounds, budget.horizon(), seed, initial)?;
    Ok(Run::new(opt, problem.dim(), budget))
}

/// Run to completion on a Rust problem.
pub fn minimize(
    problem: &dyn Problem,
    settings: &Settings,
    budget: Budget,
    seed: u64,
    initial: Option<&[f64]>,
) -> Result<Run> {
    let mut run = start(problem, settings, budget, seed, initial)?;
    while run.step(problem).is_some() {}
    Ok(run)
}

/// Indices sorting `f` ascending (stable: ties keep their order).
pub(crate) fn argsort(f: &[f64]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..f.len()).collect();
    idx.sort_by(|&a, &b| f[a].total_cmp(&f[b]));
    idx
}
