//! Differential evolution (Storn and Price 1997), generation-synchronous.
//!
//! Each generation every target `x_i` gets one trial: the mutant
//! `v = x_r1 + F (x_r2 - x_r3)` (`rand/1/bin`) or
//! `v = x_i + F (x_best - x_i) + F (x_r1 - x_r2)` (`current-to-best/1/bin`,
//! `x_best` the best of the current population), r1, r2, r3 distinct from
//! each other and from i; binomial crossover takes `v_j` with probability
//! CR and always at one random index `j_rand`, else `x_ij`. A trial value
//! outside the box is repaired to the midpoint between the target's value
//! and the bound it crossed (as JADE does), so the box's faces are
//! approached rather than piled upon. The whole population of trials is
//! evaluated at once; a trial replaces its target when its fitness is at
//! most the target's.
//!
//! jDE (Brest, Greiner, Boskovic, Mernik and Zumer 2006): each individual
//! carries its own F and CR; a trial draws F' = 0.1 + 0.9 U with
//! probability 0.1 (else keeps F_i) and CR' = U with probability 0.1 (else
//! keeps CR_i), and the pair survives with the trial.

use super::settings::{DeSettings, DeStrategy};
use super::{Bounds, Optimizer, Rng, Scored};
use serde::{Deserialize, Serialize};

/// jDE's probabilities of drawing a new F and a new CR, and F's range.
const TAU1: f64 = 0.1;
const TAU2: f64 = 0.1;
const F_LOW: f64 = 0.1;
const F_SPAN: f64 = 0.9;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct De {
    s: DeSettings,
    b: Bounds,
    rng: Rng,
    /// Targets (row-major) and their fitness.
    x: Vec<f64>,
    #[serde(with = "super::nonfinite::vec")]
    f: Vec<f64>,
    /// Per-individual F and CR (jDE; the settings' values otherwise).
    fw: Vec<f64>,
    cr: Vec<f64>,
    /// Trials of the last ask and the F and CR they were made with.
    trials: Vec<f64>,
    trial_fw: Vec<f64>,
    trial_cr: Vec<f64>,
    started: bool,
    told: bool,
    best: Scored,
}

impl De {
    pub fn new(s: DeSettings, b: Bounds, mut rng: Rng, init: Option<Vec<f64>>) -> De {
        let n = s.population;
        let dim = b.dim();
        let x = b.initial_population(init, n, &mut rng);
        De {
            best: Scored::unknown(&x[..dim]),
            trials: x.clone(),
            x,
            f: vec![f64::INFINITY; n],
            fw: vec![s.f; n],
            cr: vec![s.cr; n],
            trial_fw: vec![s.f; n],
            trial_cr: vec![s.cr; n],
            s,
            b,
            rng,
            started: false,
            told: false,
        }
    }

    pub fn bounds(&self) -> &Bounds {
        &self.b
    }

    pub fn settings(&self) -> super::Settings {
        super::Settings::De(self.s.clone())
    }

    /// A restored state fits a run of dimension `dim` ([`super::state`]).
    pub fn check(&self, dim: usize) -> crate::error::Result<()> {
        use super::state::{dim as same_dim, fitness, inside, not_below, rows, scored, within};
        let n = self.s.population;
        same_dim("opt.b", self.b.dim(), dim)?;
        rows("opt.x", &self.x, dim, Some(n))?;
        rows("opt.trials", &self.trials, dim, Some(n))?;
        // Targets and trials stay in the box: a trial outside it comes back
        // half way from its target.
        inside("opt.x", &self.x, &self.b)?;
        inside("opt.trials", &self.trials, &self.b)?;
        fitness("opt.f", &self.f, n)?;
        // jDE draws F in [0.1, 1] and CR in [0, 1]; the settings' own F is
        // in (0, 2].
        for (field, v, lo, hi) in [
            ("opt.fw", &self.fw, f64::MIN_POSITIVE, 2.0),
            ("opt.cr", &self.cr, 0.0, 1.0),
            ("opt.trial_fw", &self.trial_fw, f64::MIN_POSITIVE, 2.0),
            ("opt.trial_cr", &self.trial_cr, 0.0, 1.0),
        ] {
            rows(field, v, 1, Some(n))?;
            within(field, v, lo, hi)?;
        }
        scored("opt.best", &self.best, dim)?;
        not_below("opt.f", &self.f, self.best.f)?;
        inside("opt.best.x", &self.best.x, &self.b)
    }

    /// A uniform index in `0..n`, not in `avoid`.
    fn pick(rng: &mut Rng, n: usize, avoid: &[usize]) -> usize {
        loop {
            let k = ((rng.uniform() * n as f64) as usize).min(n - 1);
            if !avoid.contains(&k) {
                return k;
            }
        }
    }

    /// F and CR of individual `i`'s trial of this generation.
    fn parameters(&mut self, i: usize) -> (f64, f64) {
        if !self.s.jde {
            return (self.s.f, self.s.cr);
        }
        let f = if self.rng.uniform() < TAU1 {
            F_LOW + F_SPAN * self.rng.uniform()
        } else {
            self.fw[i]
        };
        let cr = if self.rng.uniform() < TAU2 {
            self.rng.uniform()
        } else {
            self.cr[i]
        };
        (f, cr)
    }
}

impl Optimizer for De {
    fn ask(&mut self) -> Vec<f64> {
        if !self.started {
            self.started = true;
            return self.trials.clone();
        }
        let n = self.s.population;
        let dim = self.b.dim();
        let best = super::argsort(&self.f)[0];
        let mut trials = Vec::with_capacity(n * dim);
        for i in 0..n {
            let (fw, cr) = self.parameters(i);
            self.trial_fw[i] = fw;
            self.trial_cr[i] = cr;
            let r1 = Self::pick(&mut self.rng, n, &[i]);
            let r2 = Self::pick(&mut self.rng, n, &[i, r1]);
            let r3 = match self.s.strategy {
                DeStrategy::Rand1Bin => Self::pick(&mut self.rng, n, &[i, r1, r2]),
                DeStrategy::CurrentToBest1Bin => 0,
            };
            let jrand = ((self.rng.uniform() * dim as f64) as usize).min(dim - 1);
            for d in 0..dim {
                let xi = self.x[i * dim + d];
                let take = self.rng.uniform() < cr || d == jrand;
                let u = if take {
                    let at = |r: usize| self.x[r * dim + d];
                    match self.s.strategy {
                        DeStrategy::Rand1Bin => at(r1) + fw * (at(r2) - at(r3)),
                        DeStrategy::CurrentToBest1Bin => {
                            xi + fw * (at(best) - xi) + fw * (at(r1) - at(r2))
                        }
                    }
                } else {
                    xi
                };
                let (lo, hi) = (self.b.lower[d], self.b.upper[d]);
                let u = if u < lo {
                    0.5 * (lo + xi)
                } else if u > hi {
                    0.5 * (hi + xi)
                } else {
                    u
                };
                trials.push(u);
            }
        }
        self.trials = trials;
        self.trials.clone()
    }

    fn tell(&mut self, fitness: &[f64]) {
        let dim = self.b.dim();
        let first = !self.told;
        self.told = true;
        for (i, &fi) in fitness.iter().enumerate() {
            if first || fi <= self.f[i] {
                self.f[i] = fi;
                self.x[i * dim..(i + 1) * dim]
                    .copy_from_slice(&self.trials[i * dim..(i + 1) * dim]);
                if !first {
                    self.fw[i] = self.trial_fw[i];
                    self.cr[i] = self.trial_cr[i];
                }
            }
            if fi < self.best.f {
                self.best = Scored {
                    x: self.trials[i * dim..(i + 1) * dim].to_vec(),
                    f: fi,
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

    /// Above each target's fitness (a trial replaces its target when it is
    /// at most as fit): the next float up, so a trial at or above the limit
    /// loses to its target and cannot be the best. None for the initial
    /// population, which is kept whatever its fitness.
    fn limits(&self) -> Option<Vec<f64>> {
        self.told
            .then(|| self.f.iter().map(|f| f.next_up()).collect())
    }
}
