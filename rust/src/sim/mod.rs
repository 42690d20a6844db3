//! The sampled-data closed loop of the three-motor gantry.
//!
//! - [`scenario`]: a contour sampled for a config, shared by every run on it;
//! - [`step`]: the one per-sample step every loop shares;
//! - [`reference`]: the plain loop, with a full trace;
//! - [`lanes`]: the fast loop, `C` candidates side by side;
//! - [`stream`]: the controllers alone, one sample at a time (a servo
//!   loop's side of the loop).
//!
//! This module chooses the path: traces run on the reference loop, fitness
//! on the fast loop wherever the plant and the filters fit its fixed-size
//! forms (the results are the same bits either way), the reference loop
//! otherwise. The kernels below know nothing of [`Simulator`].

pub mod cut;
pub mod lanes;
pub mod reference;
pub mod scenario;
pub mod step;
pub mod stream;

pub use reference::{Trace, TRACE_COLUMNS};
pub use scenario::Scenario;
pub use step::Candidate;

use crate::config::Config;
use crate::controller::{ControllerLanes, Layout, Params};
use crate::error::Result;
use crate::metrics::Metrics;
use crate::plant::{DiscretePlant, MAX_LANE_ORDER};
use lanes::{Cut, LaneGroup, LANES};

/// The fitness of one row evaluated with a limit
/// ([`Simulator::fitness_batch_within`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Fitness {
    /// Evaluated in full: the same bits as [`Simulator::fitness_batch`].
    Value(f64),
    /// Stopped once its fitness was known to be at least its limit, after
    /// this fraction of its samples (over all the contours) had run.
    Abandoned(f64),
}

/// Config plus the discretised plant (and the plant set's members, when
/// the config has one); cheap to share across threads.
#[derive(Debug, Clone)]
pub struct Simulator {
    pub cfg: Config,
    pub plant: DiscretePlant,
    /// The plant set's members, discretised (empty when the set is off).
    /// The fitness is then each member's own fitness combined by the set's
    /// aggregate; traces and metrics stay on `plant`.
    pub plants: Vec<DiscretePlant>,
}

impl Simulator {
    pub fn new(cfg: &Config) -> Result<Simulator> {
        cfg.validate()?;
        let plants = cfg
            .plant_set
            .members(&cfg.plant)?
            .iter()
            .enumerate()
            .map(|(i, p)| {
                p.discretise_checked(cfg.ts, cfg.plant_realisation)
                    .map_err(|e| {
                        crate::error::Error::plant(
                            format!("plant_set member {i}: {}", e.field),
                            e.message,
                        )
                    })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Simulator {
            cfg: cfg.clone(),
            plant: cfg
                .plant
                .discretise_checked(cfg.ts, cfg.plant_realisation)?,
            plants,
        })
    }

    /// The plants the fitness runs on: the set's members, or the config's
    /// plant alone.
    fn fitness_plants(&self) -> &[DiscretePlant] {
        if self.plants.is_empty() {
            std::slice::from_ref(&self.plant)
        } else {
            &self.plants
        }
    }

    /// Per-plant fitnesses combined: the value itself without a set.
    fn combine(&self, f: &[f64]) -> f64 {
        if self.plants.is_empty() {
            f[0]
        } else {
            self.cfg.plant_set.aggregate(f)
        }
    }

    /// Scenarios for the named paper contours.
    pub fn scenarios(&self, names: &[&str]) -> Result<Vec<Scenario>> {
        names
            .iter()
            .map(|n| Scenario::named(n, &self.cfg))
            .collect()
    }

    /// The controllers of `p` under this config.
    pub fn candidate(&self, p: &Params) -> Result<Candidate> {
        Candidate::new(&self.cfg, p)
    }

    /// Closed-loop run on one contour (the reference loop). With `trace` the
    /// signals are recorded and the contour error computed; without it only
    /// the fitness-relevant metrics are (contour errors are NaN).
    pub fn run(&self, p: &Params, sc: &Scenario, trace: Option<&mut Trace>) -> Result<Metrics> {
        reference::run(&self.cfg, &self.plant, p, sc, trace)
    }

    /// The metrics (contour errors NaN: no trace) of `p` on each of
    /// `scenarios` on the fitness's plants `members` (the plant set's
    /// members, or the config's plant alone as member 0), member by member,
    /// in parallel on the reference loop: what a held-out robustness check
    /// reads. A range past the members is refused, naming it.
    pub fn member_metrics(
        &self,
        p: &Params,
        scenarios: &[Scenario],
        members: std::ops::Range<usize>,
    ) -> Result<Vec<Metrics>> {
        use rayon::prelude::*;
        let plants = self.fitness_plants();
        if members.start > members.end || members.end > plants.len() {
            return Err(crate::error::Error::config(
                "members",
                format!(
                    "{}..{} is not within the {} plants",
                    members.start,
                    members.end,
                    plants.len()
                ),
            ));
        }
        let jobs: Vec<(&DiscretePlant, &Scenario)> = plants[members]
            .iter()
            .flat_map(|pl| scenarios.iter().map(move |sc| (pl, sc)))
            .collect();
        jobs.par_iter()
            .map(|(pl, sc)| reference::run(&self.cfg, pl, p, sc, None))
            .collect()
    }

    /// Fitness of eq. 29: mean contour objective (the paper's ITAE unless
    /// the config's `objective` says otherwise) over `scenarios`, the contours
    /// run side by side on the fast loop where the config allows; the same
    /// bits as [`Simulator::fitness_reference`].
    pub fn fitness(&self, v: &[f64], scenarios: &[Scenario]) -> Result<f64> {
        if v.is_empty() || scenarios.is_empty() {
            return self.fitness_reference(v, scenarios);
        }
        self.batch(v, v.len(), scenarios, false)
            .pop()
            .unwrap_or_else(|| self.fitness_reference(v, scenarios))
    }

    /// The parameters of vector `v` under this config's layout (its
    /// controller law; the tuned scales when `tune_scales`).
    pub fn params(&self, v: &[f64]) -> Result<Params> {
        Params::from_layout(&Layout::of(&self.cfg), v)
    }

    /// Fitness of eq. 29 (under the config's objective) by the reference
    /// loop; with a plant set, each member's combined.
    pub fn fitness_reference(&self, v: &[f64], scenarios: &[Scenario]) -> Result<f64> {
        let p = self.params(v)?;
        let mut per = Vec::with_capacity(self.fitness_plants().len());
        for plant in self.fitness_plants() {
            let mut sum = 0.0;
            for sc in scenarios {
                sum += reference::run(&self.cfg, plant, &p, sc, None)?.objective;
            }
            per.push(sum / scenarios.len() as f64);
        }
        Ok(self.combine(&per))
    }

    /// Fitness of every row of a row-major `(rows, dim)` population, in
    /// parallel with rayon's order-preserving maps (deterministic for any
    /// thread count: each value is computed by the same sequential code), on
    /// the fast loop where the config allows; the same bits as
    /// [`Simulator::fitness_batch_reference`].
    pub fn fitness_batch(
        &self,
        pop: &[f64],
        dim: usize,
        scenarios: &[Scenario],
    ) -> Vec<Result<f64>> {
        if dim == 0 || scenarios.is_empty() {
            return map_chunks(pop, dim.max(1), true, |v| {
                self.fitness_reference(v, scenarios)
            });
        }
        self.batch(pop, dim, scenarios, true)
    }

    /// [`Simulator::fitness_batch`] with early abandoning: row `i` is only
    /// needed if its fitness is below `limits[i]`, so it stops as soon as a
    /// lower bound on its fitness reaches that limit. Each row runs its
    /// contours in order, and its bound is checked every
    /// [`lanes::CUT_EVERY`] samples and after each contour ([`cut`]); a row
    /// that runs to the end has exactly the value
    /// [`Simulator::fitness_batch`] gives it, and a stopped row's value is
    /// at least its limit. Rows off the lane loop are evaluated whole.
    pub fn fitness_batch_within(
        &self,
        pop: &[f64],
        dim: usize,
        scenarios: &[Scenario],
        limits: &[f64],
    ) -> Vec<Result<Fitness>> {
        let whole = |v: Vec<Result<f64>>| v.into_iter().map(|r| r.map(Fitness::Value)).collect();
        if dim == 0 || scenarios.is_empty() || limits.len() != pop.len() / dim {
            return whole(self.fitness_batch(pop, dim, scenarios));
        }
        match self.max_order() {
            0..=2 => self.batch_cut_n::<2>(pop, dim, scenarios, limits),
            3 => self.batch_cut_n::<3>(pop, dim, scenarios, limits),
            4 => self.batch_cut_n::<4>(pop, dim, scenarios, limits),
            _ => whole(self.fitness_batch(pop, dim, scenarios)),
        }
    }

    /// [`Simulator::fitness_batch_within`] for plant order `N`. Each row
    /// runs its members' contours in order (member by member), [`LANES`]
    /// rows side by side on one member's plant; the threads take the next
    /// [`LANES`] rows ready for a contour as they become free (a row is
    /// ready for its next contour once the previous one has ended without
    /// reaching its limit), so no thread waits for a whole contour's worth
    /// of rows. On a plant set the bound is the aggregate of the members'
    /// bounds ([`cut`]). Which rows share a group changes only the speed: a
    /// lane's results, and when it stops, depend on its own row alone.
    fn batch_cut_n<const N: usize>(
        &self,
        pop: &[f64],
        dim: usize,
        scenarios: &[Scenario],
        limits: &[f64],
    ) -> Vec<Result<Fitness>> {
        let cands = self.candidates(pop, dim, true);
        let rows = cands.len();
        let plants = self.fitness_plants();
        let km = plants.len();
        let fast: Vec<usize> = (0..rows)
            .filter(|&i| matches!(&cands[i], Ok(c) if fits_lanes(c)))
            .collect();
        let schedule = cut::Schedule::new(&fast, rows, scenarios, limits, km, |f| self.combine(f));
        let run_group = |group: &[cut::Job]| {
            let pick = |l: usize| &group[l.min(group.len() - 1)];
            let cand = |l: usize| match &cands[pick(l).row] {
                Ok(c) => c,
                Err(_) => unreachable!("only valid candidates are scheduled"),
            };
            let cut = Cut::<LANES> {
                prior: std::array::from_fn(|l| pick(l).prior),
                limit: std::array::from_fn(|l| pick(l).threshold),
                count: scenarios.len() as f64,
            };
            let scs = std::array::from_fn(|l| &scenarios[pick(l).contour]);
            // A group's jobs are on one member (the schedule takes them so).
            let plant = &plants[group[0].member];
            match LaneGroup::<N>::new(&self.cfg, plant, std::array::from_fn(cand)) {
                Some(lanes) => lanes.run_fitness_cut(scs, &cut),
                // Every candidate here fits; a group that did not would be a
                // bug, and is ranked last rather than aborting.
                None => ([Some(f64::INFINITY); LANES], [0; LANES]),
            }
        };
        let (sums, stopped) = schedule.run(run_group);
        let count = scenarios.len() as f64;
        let out: Vec<(usize, &[f64])> = pop.chunks(dim).enumerate().collect();
        map_chunks(&out, 1, true, |r| {
            let (row, v) = r[0];
            match (&cands[row], stopped[row]) {
                (Err(e), _) => Err(e.clone()),
                (Ok(_), Some(work)) => Ok(Fitness::Abandoned(work)),
                (Ok(c), None) if fits_lanes(c) => {
                    let per: Vec<f64> = sums[row * km..(row + 1) * km]
                        .iter()
                        .map(|s| s / count)
                        .collect();
                    Ok(Fitness::Value(self.combine(&per)))
                }
                (Ok(_), None) => self.fitness_reference(v, scenarios).map(Fitness::Value),
            }
        })
    }

    /// [`Simulator::fitness_batch`] by the reference loop, row by row.
    pub fn fitness_batch_reference(
        &self,
        pop: &[f64],
        dim: usize,
        scenarios: &[Scenario],
    ) -> Vec<Result<f64>> {
        map_chunks(pop, dim.max(1), true, |v| {
            self.fitness_reference(v, scenarios)
        })
    }

    /// The highest order of the five plant models (of every plant the
    /// fitness runs on).
    fn max_order(&self) -> usize {
        self.fitness_plants()
            .iter()
            .flat_map(|p| [p.x.n, p.mm.n, p.ms.n, p.ss.n, p.sm.n])
            .max()
            .unwrap_or(0)
    }

    /// Eq. 29's fitness (under the config's objective) of each row, on the lane loop of the smallest plant
    /// order that holds the models (fewer operations per sample).
    fn batch(
        &self,
        pop: &[f64],
        dim: usize,
        scenarios: &[Scenario],
        par: bool,
    ) -> Vec<Result<f64>> {
        const _: () = assert!(MAX_LANE_ORDER == 4);
        match self.max_order() {
            0..=2 => self.batch_n::<2>(pop, dim, scenarios, par),
            3 => self.batch_n::<3>(pop, dim, scenarios, par),
            4 => self.batch_n::<4>(pop, dim, scenarios, par),
            _ => map_chunks(pop, dim, par, |v| self.fitness_reference(v, scenarios)),
        }
    }

    /// [`Simulator::batch`] for plant order `N`. The work items are the
    /// (row, contour) pairs of each plant, plant by plant and contour by
    /// contour, run [`LANES`] at a time (the lanes of a group share one
    /// plant; a group needs no padding unless rows x contours is not a
    /// multiple of `LANES`, and the last group of a plant repeats its last
    /// pair, whose result is dropped). Each row's contour terms on a plant
    /// are then summed in contour order and divided by their number, as
    /// [`Simulator::fitness_reference`] does, and its plants' values
    /// combined. A row whose filters do not fit the lane form runs on the
    /// reference loop; a row with invalid parameters gives its error.
    fn batch_n<const N: usize>(
        &self,
        pop: &[f64],
        dim: usize,
        scenarios: &[Scenario],
        par: bool,
    ) -> Vec<Result<f64>> {
        let cands = self.candidates(pop, dim, par);
        let mut fast: Vec<&Candidate> = Vec::with_capacity(cands.len());
        let index: Vec<Option<usize>> = cands
            .iter()
            .map(|c| match c {
                Ok(c) if fits_lanes(c) => {
                    fast.push(c);
                    Some(fast.len() - 1)
                }
                _ => None,
            })
            .collect();
        let m = fast.len();
        let plants = self.fitness_plants();
        // Pair p = j * m + i: contour j of fast row i; each plant's pairs
        // cut into groups of LANES.
        let pairs: Vec<(usize, usize)> = (0..scenarios.len())
            .flat_map(|j| (0..m).map(move |i| (i, j)))
            .collect();
        let groups: Vec<(usize, &[(usize, usize)])> = (0..plants.len())
            .flat_map(|k| pairs.chunks(LANES).map(move |g| (k, g)))
            .collect();
        let terms: Vec<[f64; LANES]> = map_chunks(&groups, 1, par, |one| {
            let (k, g) = one[0];
            let pick = |l: usize| g[l.min(g.len() - 1)];
            let group = LaneGroup::<N>::new(
                &self.cfg,
                &plants[k],
                std::array::from_fn(|l| fast[pick(l).0]),
            );
            match group {
                Some(lanes) => {
                    lanes.run_fitness_each(std::array::from_fn(|l| &scenarios[pick(l).1]))
                }
                // Every candidate here fits; a group that did not would be
                // a bug, and is ranked last rather than aborting.
                None => [f64::INFINITY; LANES],
            }
        });
        let per_plant = pairs.len().div_ceil(LANES);
        let count = scenarios.len() as f64;
        let mut fit = vec![Vec::with_capacity(plants.len()); m];
        for k in 0..plants.len() {
            let mut sums = vec![0.0f64; m];
            for j in 0..scenarios.len() {
                for (i, sum) in sums.iter_mut().enumerate() {
                    let p = j * m + i;
                    *sum += terms[k * per_plant + p / LANES][p % LANES];
                }
            }
            for (f, sum) in fit.iter_mut().zip(sums) {
                f.push(sum / count);
            }
        }
        let rows: Vec<(usize, &[f64])> = pop.chunks(dim).enumerate().collect();
        map_chunks(&rows, 1, par, |r| {
            let (row, v) = r[0];
            match (&cands[row], index[row]) {
                (Err(e), _) => Err(e.clone()),
                (Ok(_), Some(i)) => Ok(self.combine(&fit[i])),
                (Ok(_), None) => self.fitness_reference(v, scenarios),
            }
        })
    }
}

impl Simulator {
    /// The controllers of each row of a row-major population.
    fn candidates(&self, pop: &[f64], dim: usize, par: bool) -> Vec<Result<Candidate>> {
        map_chunks(pop, dim, par, |v| {
            Candidate::new(&self.cfg, &self.params(v)?)
        })
    }
}

/// Whether a candidate's controllers fit the lane form (the plant does: the
/// lane loop's order was chosen for it).
fn fits_lanes(c: &Candidate) -> bool {
    c.axes.iter().all(ControllerLanes::<1>::accepts)
}

/// `f` on each `size`-chunk of `items`, in order; with rayon's
/// order-preserving map when `par`.
fn map_chunks<T: std::marker::Sync, R: Send>(
    items: &[T],
    size: usize,
    par: bool,
    f: impl Fn(&[T]) -> R + std::marker::Sync + Send,
) -> Vec<R> {
    use rayon::prelude::*;
    if par {
        items.par_chunks(size).map(f).collect()
    } else {
        items.chunks(size).map(f).collect()
    }
}
