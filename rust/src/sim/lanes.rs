//! The fast closed loop: `C` candidates side by side, each on its own
//! contour, with the plant and the controllers in their lane forms
//! ([`PlantLanes`], [`ControllerLanes`]). Per lane, the same IEEE operations
//! in the same order as the reference loop, so the results are the same bits
//! (tests check it on random parameters, contours and configs).
//!
//! - `C = 1` is the single-candidate loop; `C = LANES` the population's.
//!   With `C = 1` the controllers choose by branches (the loop is
//!   latency-bound and its conditions predictable), with more by bitwise
//!   selects (throughput-bound; selects vectorise).
//! - Everything the sample loop touches lives in fixed-size arrays (the plant
//!   order is the const generic `N`), so the loop allocates nothing.
//! - Each loop is compiled for the baseline target and again with AVX2, and
//!   the best the CPU runs is chosen at run time ([`Isa`]).

use super::scenario::Scenario;
use super::step::{self, Candidate};
use crate::config::{Config, Sync};
use crate::controller::{ControllerLanes, ControllerLanesState};
use crate::metrics::{saturated, Accumulator, Metrics, Sums};
use crate::objective::Objective;
use crate::plant::{DiscretePlant, PlantLanes};
use crate::realism::Realism;
use crate::select::select;

/// Candidates per lane group in the population's loop.
pub const LANES: usize = 4;

/// The single-candidate loop (three axes and one spare controller lane, so
/// the bank fills a 256-bit register).
pub type SingleLoop<const N: usize> = Lanes<N, 1, 4>;
/// The population's loop: [`LANES`] candidates, three axes each.
pub type LaneGroup<const N: usize> = Lanes<N, LANES, { 3 * LANES }>;

/// The instruction set the fast loops run with. Both copies execute the same
/// IEEE operations (Rust never fuses a multiply and an add on its own), so
/// their results are the same bits; AVX2 only packs four lanes in a register
/// where the baseline packs two.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Isa {
    /// The target's baseline (SSE2 on x86_64).
    Baseline,
    /// x86_64 with AVX2.
    Avx2,
}

impl Isa {
    /// The best instruction set this CPU runs, unless the environment
    /// variable `GANTRY_RS_ISA=baseline` asks for the baseline. Read once.
    pub fn detect() -> Isa {
        static ISA: std::sync::OnceLock<Isa> = std::sync::OnceLock::new();
        *ISA.get_or_init(|| {
            let forced = std::env::var("GANTRY_RS_ISA").ok();
            if forced.as_deref() != Some("baseline") && Isa::Avx2.available() {
                Isa::Avx2
            } else {
                Isa::Baseline
            }
        })
    }

    /// Whether this CPU runs code compiled for `self`.
    pub fn available(self) -> bool {
        match self {
            Isa::Baseline => true,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
            #[cfg(not(target_arch = "x86_64"))]
            Isa::Avx2 => false,
        }
    }

    /// The name users see: "avx2" or "baseline".
    pub fn name(self) -> &'static str {
        match self {
            Isa::Baseline => "baseline",
            Isa::Avx2 => "avx2",
        }
    }
}

/// `C` candidates in one closed loop; `B` controller lanes (`B >= 3 C`):
/// lane `a * C + c` holds axis `a` (x, ym, ys) of candidate `c`, and any
/// lanes past `3 C` repeat candidate 0's X controller and are ignored.
#[derive(Debug, Clone)]
pub struct Lanes<const N: usize, const C: usize, const B: usize> {
    plant: PlantLanes<N, C>,
    bank: ControllerLanes<B>,
    sync: Sync,
    kc: [f64; C],
    ts: f64,
    abort: f64,
    u_max: f64,
    objective: Objective,
    realism: Realism,
    isa: Isa,
}

impl<const N: usize, const C: usize, const B: usize> Lanes<N, C, B> {
    /// `None` when the plant or an operator does not fit the lane forms (a
    /// model order above `N`, too many filter sections): the reference loop
    /// takes such runs.
    pub fn new(cfg: &Config, plant: &DiscretePlant, cands: [&Candidate; C]) -> Option<Self> {
        const { assert!(C >= 1 && B >= 3 * C) };
        let axis = |j: usize| {
            if j < 3 * C {
                &cands[j % C].axes[j / C]
            } else {
                &cands[0].axes[0]
            }
        };
        Some(Lanes {
            plant: PlantLanes::new(plant)?,
            bank: ControllerLanes::new(std::array::from_fn(axis))?,
            sync: cfg.sync,
            kc: cands.map(|c| c.kc),
            ts: cfg.ts,
            abort: cfg.abort_error,
            u_max: cfg.u_max,
            objective: cfg.objective,
            realism: cfg.realism.clone(),
            isa: Isa::detect(),
        })
    }

    /// The same loop with instruction set `isa` (where the CPU has it); the
    /// results are the same bits.
    pub fn with_isa(mut self, isa: Isa) -> Self {
        self.isa = isa;
        self
    }

    /// Every metric (but contour errors) of each candidate, all on `sc`.
    pub fn run(&self, sc: &Scenario) -> [Metrics; C] {
        self.run_each([sc; C])
    }

    /// Every metric (but contour errors) of each candidate, candidate `c` on
    /// `scs[c]` (the contours may differ in length: a lane that reaches the
    /// end of its reference stops accumulating, as its own run would end).
    pub fn run_each(&self, scs: [&Scenario; C]) -> [Metrics; C] {
        self.dispatch::<true, false>(scs, None).0
    }

    /// Only each candidate's contour term of the fitness (its contour ITAE
    /// under the paper's objective), the same bits as `run(sc)[c].objective`;
    /// skips the accumulators the objective does not read.
    pub fn run_fitness(&self, sc: &Scenario) -> [f64; C] {
        self.run_fitness_each([sc; C])
    }

    /// [`Lanes::run_fitness`] with candidate `c` on `scs[c]`.
    pub fn run_fitness_each(&self, scs: [&Scenario; C]) -> [f64; C] {
        self.dispatch::<false, false>(scs, None)
            .0
            .map(|m| m.objective)
    }

    /// Each candidate's contour term, candidate `c` on `scs[c]`, as
    /// [`Lanes::run_fitness_each`], or `None` for a candidate stopped early by
    /// `cut` (see [`Cut`]): every [`CUT_EVERY`] samples, once its bound
    /// reaches its limit. The second array holds the samples each stopped
    /// candidate had run.
    pub fn run_fitness_cut(
        &self,
        scs: [&Scenario; C],
        cut: &Cut<C>,
    ) -> ([Option<f64>; C], [usize; C]) {
        let (m, cut_at) = self.dispatch::<false, true>(scs, Some(cut));
        (
            std::array::from_fn(|l| cut_at[l].is_none().then_some(m[l].objective)),
            cut_at.map(|k| k.unwrap_or(0)),
        )
    }

    /// The copy of the loop for this CPU and these contours.
    #[allow(clippy::type_complexity)]
    fn dispatch<const ALL_METRICS: bool, const CUT: bool>(
        &self,
        scs: [&Scenario; C],
        cut: Option<&Cut<C>>,
    ) -> ([Metrics; C], [Option<usize>; C]) {
        // Lanes on one contour (most groups of a population) broadcast its
        // reference; lanes on several gather theirs.
        // Realism runs its own copy (gathering, as lanes on several contours
        // do), so that the loop without it is not slowed by its tests.
        // The linear laws (no fuzzy controller) run one copy, the gathering
        // one with the realism tests, which holds every case.
        let one = scs.iter().all(|s| std::ptr::eq(*s, scs[0]));
        let real = self.realism.is_on() || self.bank.anti_windup();
        let fuzzy = self.bank.fuzzy();
        #[cfg(target_arch = "x86_64")]
        if self.isa == Isa::Avx2 && Isa::Avx2.available() {
            // SAFETY: the CPU reports AVX2.
            return unsafe {
                if !fuzzy {
                    self.run_avx2::<ALL_METRICS, false, CUT, true, false>(scs, cut)
                } else if real {
                    self.run_avx2::<ALL_METRICS, false, CUT, true, true>(scs, cut)
                } else if one {
                    self.run_avx2::<ALL_METRICS, true, CUT, false, true>(scs, cut)
                } else {
                    self.run_avx2::<ALL_METRICS, false, CUT, false, true>(scs, cut)
                }
            };
        }
        if !fuzzy {
            self.run_baseline::<ALL_METRICS, false, CUT, true, false>(scs, cut)
        } else if real {
            self.run_baseline::<ALL_METRICS, false, CUT, true, true>(scs, cut)
        } else if one {
            self.run_baseline::<ALL_METRICS, true, CUT, false, true>(scs, cut)
        } else {
            self.run_baseline::<ALL_METRICS, false, CUT, false, true>(scs, cut)
        }
    }

    // Each copy of the loop is its own function: inlined into its callers,
    // the loop body makes release builds of the tests and benches take minutes.
    #[inline(never)]
    #[allow(clippy::type_complexity)]
    fn run_baseline<
        const ALL_METRICS: bool,
        const ONE_CONTOUR: bool,
        const CUT: bool,
        const REAL: bool,
        const FUZZY: bool,
    >(
        &self,
        scs: [&Scenario; C],
        cut: Option<&Cut<C>>,
    ) -> ([Metrics; C], [Option<usize>; C]) {
        self.run_loop::<ALL_METRICS, ONE_CONTOUR, CUT, REAL, FUZZY>(scs, cut)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    #[inline(never)]
    #[allow(clippy::type_complexity)]
    fn run_avx2<
        const ALL_METRICS: bool,
        const ONE_CONTOUR: bool,
        const CUT: bool,
        const REAL: bool,
        const FUZZY: bool,
    >(
        &self,
        scs: [&Scenario; C],
        cut: Option<&Cut<C>>,
    ) -> ([Metrics; C], [Option<usize>; C]) {
        self.run_loop::<ALL_METRICS, ONE_CONTOUR, CUT, REAL, FUZZY>(scs, cut)
    }

    /// The loop; with `ONE_CONTOUR` every lane is on `scs[0]`; with `CUT`
    /// (fitness only) a lane stops once `cut` says its candidate cannot
    /// matter, and the second array says at which sample; with `REAL` the
    /// config's realism options apply (without it they must be off).
    #[inline(always)]
    #[allow(clippy::type_complexity)]
    fn run_loop<
        const ALL_METRICS: bool,
        const ONE_CONTOUR: bool,
        const CUT: bool,
        const REAL: bool,
        const FUZZY: bool,
    >(
        &self,
        scs: [&Scenario; C],
        cut: Option<&Cut<C>>,
    ) -> ([Metrics; C], [Option<usize>; C]) {
        let branch_free = C > 1;
        let mut x = PlantLanes::<N, C>::ZERO;
        let mut bs = ControllerLanesState::<B>::ZERO;
        let refs = scs.map(|sc| &sc.reference);
        // Samples per lane (every reference has at least one).
        let len = scs.map(|sc| sc.n());
        let last = len.map(|n| n - 1);
        let n_max = if ONE_CONTOUR {
            len[0]
        } else {
            len.into_iter().max().unwrap_or(0)
        };
        let start = scs.map(|sc| sc.start());
        let ts = self.ts;
        let abort = self.abort;
        let u_max = self.u_max;
        let objective = self.objective;
        let effort = objective.needs_effort();
        let real = &self.realism;
        let (measures, acts) = (REAL && real.measures(), REAL && real.acts());
        let noise: [Option<&[Vec<f64>; 3]>; C] = scs.map(|sc| sc.noise.as_deref());
        // The true positions (for the disturbances) and the delay's memory.
        let mut p_true = [[0.0f64; 3]; C];
        let mut rst = [crate::realism::RealismState::default(); C];
        let mut acc: [Accumulator; C] = std::array::from_fn(|_| Accumulator::new(u_max));
        // The fitness-only run's sums, per lane (as [`Sums`] holds them):
        // ITAE per error, and where the objective reads them the effort's.
        let mut itae = [[0.0f64; C]; 4];
        let mut u2 = [[0.0f64; C]; 3];
        let mut du2 = [[0.0f64; C]; 3];
        let mut sat = [[0.0f64; C]; 3];
        let mut max_sync = [0.0f64; C];
        let mut u_prev = [[0.0f64; C]; 3];
        let sums = |l: usize,
                    itae: &[[f64; C]; 4],
                    u2: &[[f64; C]; 3],
                    du2: &[[f64; C]; 3],
                    sat: &[[f64; C]; 3],
                    max_sync: &[f64; C]| Sums {
            itae: [0, 1, 2, 3].map(|j| itae[j][l]),
            u2: [0, 1, 2].map(|a| u2[a][l]),
            du2: [0, 1, 2].map(|a| du2[a][l]),
            sat: [0, 1, 2].map(|a| sat[a][l]),
            max_sync: max_sync[l],
        };
        // Select masks: all ones while the lane runs (it has neither stopped
        // nor reached the end of its reference).
        let mut live = [u64::MAX; C];
        let mut stopped: [Option<usize>; C] = [None; C];
        let mut cut_at: [Option<usize>; C] = [None; C];
        let mut alive = C;
        // The next sample at which some lane's reference has ended.
        let mut next_end = len.into_iter().min().unwrap_or(0);
        for k in 0..n_max {
            if k == next_end {
                for l in 0..C {
                    if len[l] == k && live[l] != 0 {
                        live[l] = 0;
                        alive -= 1;
                    }
                }
                if alive == 0 {
                    break;
                }
                next_end = len.into_iter().filter(|&n| n > k).min().unwrap_or(n_max);
            }
            let (rx, ry): ([f64; C], [f64; C]) = if ONE_CONTOUR {
                let r = refs[0];
                ([r.rx[k]; C], [r.ry[k]; C])
            } else {
                // A lane past its end repeats its last sample (its results
                // are no longer recorded).
                let at: [usize; C] = std::array::from_fn(|l| k.min(last[l]));
                // SAFETY: at[l] <= last[l] < the length of both of lane l's
                // reference arrays.
                unsafe {
                    (
                        std::array::from_fn(|l| *refs[l].rx.get_unchecked(at[l])),
                        std::array::from_fn(|l| *refs[l].ry.get_unchecked(at[l])),
                    )
                }
            };
            let t = k as f64 * ts;
            let [dx, dm, ds] = self.plant.outputs(&x);
            // A plain loop, not `std::array::from_fn`: LLVM kept that call
            // out of line, compiled for the baseline target (scalar SSE2)
            // inside the AVX2 copy, and it took 13 % of a lane group's time.
            let mut s = [step::Sample::default(); C];
            for l in 0..C {
                let p = step::positions(start[l], [dx[l], dm[l], ds[l]]);
                if acts {
                    p_true[l] = p;
                }
                let pm = if measures {
                    // A lane past its end repeats its last sample's noise.
                    step::measured(real, p, noise[l], k.min(last[l]))
                } else {
                    p
                };
                s[l] = step::sample_at(self.sync, self.kc[l], [rx[l], ry[l]], pm);
            }
            let mut e = [s[0].ex; B];
            for l in 0..C {
                e[l] = s[l].ex;
                e[C + l] = s[l].in_m;
                e[2 * C + l] = s[l].in_s;
            }
            let u = if REAL {
                self.bank.step_with::<true, FUZZY>(branch_free, &mut bs, e)
            } else {
                self.bank.step_with::<false, FUZZY>(branch_free, &mut bs, e)
            };
            let ux: [f64; C] = std::array::from_fn(|l| u[l]);
            let um: [f64; C] = std::array::from_fn(|l| u[C + l]);
            let us: [f64; C] = std::array::from_fn(|l| u[2 * C + l]);
            let mut bad = [false; C];
            let mut any_bad = false;
            for l in 0..C {
                bad[l] = step::diverged(abort, &s[l], [ux[l], um[l], us[l]]);
                any_bad |= bad[l] & (live[l] != 0);
            }
            if any_bad {
                for l in 0..C {
                    if bad[l] && live[l] != 0 {
                        live[l] = 0;
                        stopped[l] = Some(k);
                        alive -= 1;
                    }
                }
                if alive == 0 {
                    break;
                }
            }
            if ALL_METRICS {
                for l in 0..C {
                    if live[l] != 0 {
                        let u = [ux[l], um[l], us[l]];
                        acc[l].add(t, s[l].ex, s[l].em, s[l].es, s[l].esync, u);
                    }
                }
            } else {
                // The accumulator's ITAE sums, lane-wise; a stopped lane adds
                // nothing (selected, not multiplied, so a NaN stays out).
                let errs: [[f64; C]; 4] = [
                    s.map(|s| s.ex),
                    s.map(|s| s.em),
                    s.map(|s| s.es),
                    s.map(|s| s.esync),
                ];
                for (sum, e) in itae.iter_mut().zip(errs) {
                    for l in 0..C {
                        sum[l] += select(live[l], t * e[l].abs(), 0.0);
                    }
                }
                if effort {
                    // [`Sums::add_effort`], lane-wise.
                    let uu = [ux, um, us];
                    for a in 0..3 {
                        for l in 0..C {
                            let u = uu[a][l];
                            let du = u - u_prev[a][l];
                            u2[a][l] += select(live[l], u * u, 0.0);
                            du2[a][l] += select(live[l], du * du, 0.0);
                            sat[a][l] += select(live[l], saturated(u, u_max), 0.0);
                        }
                    }
                    u_prev = uu;
                    for l in 0..C {
                        max_sync[l] = max_sync[l].max(select(live[l], s[l].esync.abs(), 0.0));
                    }
                }
                if CUT && (k + 1) % CUT_EVERY == 0 {
                    if let Some(c) = cut {
                        for l in 0..C {
                            if live[l] == 0 {
                                continue;
                            }
                            let partial = sums(l, &itae, &u2, &du2, &sat, &max_sync);
                            if c.reached(l, objective.bound(&partial, len[l], ts)) {
                                live[l] = 0;
                                cut_at[l] = Some(k + 1);
                                alive -= 1;
                            }
                        }
                        if alive == 0 {
                            break;
                        }
                    }
                }
            }
            let v = if acts {
                let mut v = [ux, um, us];
                for l in 0..C {
                    let a = real.applied([ux[l], um[l], us[l]], &mut rst[l], t, p_true[l], u_max);
                    for j in 0..3 {
                        v[j][l] = a[j];
                    }
                }
                v
            } else {
                [ux, um, us]
            };
            self.plant.advance(&mut x, &v[0], &v[1], &v[2]);
        }
        let metrics = std::array::from_fn(|l| {
            if !ALL_METRICS {
                // The loop only ends early once every lane has stopped, been
                // cut or ended, so a lane that did none of these recorded all
                // its samples.
                let samples = stopped[l].unwrap_or(len[l]);
                let all = sums(l, &itae, &u2, &du2, &sat, &max_sync);
                acc[l] = Accumulator::from_sums(all, samples, u_max);
            }
            acc[l].finish(ts, len[l], stopped[l], &objective)
        });
        (metrics, cut_at)
    }
}

/// How often (in samples) a cut run compares its candidates' bounds with
/// their limits.
pub const CUT_EVERY: usize = 128;

/// Early abandoning of a fitness run on one of several contours: candidate
/// `l`'s fitness will be `(prior[l] + J + later contours' J) / count`, `J`
/// the contour term of the objective, summed in that order, and its search
/// only needs it if it is below `limit[l]`. From a contour term's lower
/// bound ([`Objective::bound`]) the same
/// expression, with the later contours at 0, bounds the fitness from below
/// (IEEE addition and division by a positive number are monotone), so a
/// candidate whose bound reaches its limit can stop: its fitness is at least
/// the limit.
#[derive(Debug, Clone, Copy)]
pub struct Cut<const C: usize> {
    pub prior: [f64; C],
    pub limit: [f64; C],
    pub count: f64,
}

impl<const C: usize> Cut<C> {
    /// Whether lane `l`, whose contour term is at least `contour`, can be
    /// stopped.
    #[inline]
    pub fn reached(&self, l: usize, contour: f64) -> bool {
        Self::bound(self.prior[l], contour, self.count) >= self.limit[l]
    }

    /// The fitness bound from the contours done (`prior`) and this one's
    /// bound: the fitness's own expression, later contours at 0.
    #[inline]
    pub fn bound(prior: f64, contour: f64, count: f64) -> f64 {
        (prior + contour) / count
    }
}
