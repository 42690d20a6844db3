//! The schedule of a population's fitness runs under early abandoning:
//! each row runs its members' contours in order (member by member, contour
//! by contour), and the threads take the next rows ready for a contour, a
//! lane group at a time (the lanes of a group on one member's plant), as
//! they become free.
//!
//! A row's fitness is its members' values combined (the config's plant
//! alone: that value), each member's value the mean of its contour terms.
//! Every aggregate is monotone in each member's value
//! ([`crate::plantset::aggregate`]), so the aggregate of lower bounds on the
//! members' values bounds the row's fitness from below: a member done at its
//! value, the member running at `(prior + contour bound) / count` (`prior`
//! the sum of its contours before this one, as [`Cut`](super::lanes::Cut)
//! takes it), the members to come at 0. A lane compares its member's bound
//! with the job's `threshold`: the least member value at which the row's
//! bound reaches its limit (the limit itself for one plant), so that the
//! lane's test is the row's. A row stops at the first bound that reaches
//! its limit. Which rows share a group, and in what order groups run,
//! change only the speed: a lane's results depend on its own row alone, and
//! so does every decision to stop it.

use super::scenario::Scenario;
use std::collections::VecDeque;
use std::sync::{Condvar, Mutex, MutexGuard};

/// One row's run on one of its contours on one member's plant.
#[derive(Debug, Clone, Copy)]
pub struct Job {
    pub row: usize,
    /// The member (0 for the config's plant alone).
    pub member: usize,
    pub contour: usize,
    /// The member's sum of contour terms before this contour.
    pub prior: f64,
    /// The member value at and above which the row's fitness reaches its
    /// limit (NaN: none does).
    pub threshold: f64,
}

/// What a lane group returns: per lane, the contour ITAE (`None` if the lane
/// was stopped at its limit) and the samples a stopped lane ran.
pub type GroupResult<const C: usize> = ([Option<f64>; C], [usize; C]);

struct State {
    /// The jobs ready to run, per member.
    ready: Vec<VecDeque<Job>>,
    /// Rows being run by some thread.
    running: usize,
    /// Per row, its members' sums of contour terms so far (row-major; 0
    /// for a member not started).
    sums: Vec<f64>,
    /// Fraction of its samples a stopped row ran.
    stopped: Vec<Option<f64>>,
    /// A thread panicked with a group in hand: the others stop taking work.
    failed: bool,
}

/// The rows to run, their limits, contours and members.
pub struct Schedule<'a, A: Fn(&[f64]) -> f64> {
    scenarios: &'a [Scenario],
    limits: &'a [f64],
    members: usize,
    /// The row's fitness from its members' values.
    aggregate: A,
    /// Samples before each contour, over a member's contours in order.
    offset: Vec<usize>,
    /// Samples over a member's contours.
    total: usize,
    state: Mutex<State>,
    changed: Condvar,
}

impl<'a, A: Fn(&[f64]) -> f64 + Sync> Schedule<'a, A> {
    /// `rows` rows of which those in `fast` run; `limits[row]` per row; each
    /// row's fitness `aggregate` of its `members` values (`members` = 1 and
    /// the value itself for the config's plant alone).
    pub fn new(
        fast: &[usize],
        rows: usize,
        scenarios: &'a [Scenario],
        limits: &'a [f64],
        members: usize,
        aggregate: A,
    ) -> Schedule<'a, A> {
        let members = members.max(1);
        let mut offset = Vec::with_capacity(scenarios.len());
        let mut total = 0;
        for sc in scenarios {
            offset.push(total);
            total += sc.n();
        }
        // Tightest limits first: the likeliest to stop early.
        let mut order = fast.to_vec();
        order.sort_by(|&a, &b| limits[a].total_cmp(&limits[b]).then(a.cmp(&b)));
        let mut ready = vec![VecDeque::new(); members];
        let this = Schedule {
            scenarios,
            limits,
            members,
            aggregate,
            offset,
            total,
            state: Mutex::new(State {
                ready: Vec::new(),
                running: 0,
                sums: vec![0.0; rows * members],
                stopped: vec![None; rows],
                failed: false,
            }),
            changed: Condvar::new(),
        };
        {
            let mut st = this.lock();
            for row in order {
                let threshold = this.threshold(row, 0, &st.sums);
                ready[0].push_back(Job {
                    row,
                    member: 0,
                    contour: 0,
                    prior: 0.0,
                    threshold,
                });
            }
            st.ready = ready;
        }
        this
    }

    /// Lower bounds on row `row`'s members' values from their sums so far:
    /// a finished member at its value, the running one at its sum over the
    /// contour count, one not started at 0 (its sum is 0).
    fn bounds(&self, row: usize, sums: &[f64]) -> Vec<f64> {
        let count = self.scenarios.len() as f64;
        sums[row * self.members..(row + 1) * self.members]
            .iter()
            .map(|&sum| super::lanes::Cut::<1>::bound(sum, 0.0, count))
            .collect()
    }

    /// The least value of member `k` at which row `row`'s fitness bound,
    /// its other members' bounds from `sums`, reaches the row's limit; NaN if no
    /// value does. The aggregate is monotone in member `k`, so a binary
    /// search over the non-negative doubles (ordered as their bits) finds
    /// it; one plant needs none: the threshold is the limit.
    fn threshold(&self, row: usize, k: usize, sums: &[f64]) -> f64 {
        let limit = self.limits[row];
        if self.members == 1 {
            return limit;
        }
        let mut b = self.bounds(row, sums);
        let mut reaches = |t: f64| {
            b[k] = t;
            (self.aggregate)(&b) >= limit
        };
        let (mut lo, mut hi) = (0u64, f64::INFINITY.to_bits());
        if reaches(0.0) {
            return 0.0;
        }
        if !reaches(f64::INFINITY) {
            return f64::NAN;
        }
        // reaches(lo) is false, reaches(hi) is true.
        while hi - lo > 1 {
            let mid = lo + (hi - lo) / 2;
            if reaches(f64::from_bits(mid)) {
                hi = mid;
            } else {
                lo = mid;
            }
        }
        f64::from_bits(hi)
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        // A poisoned lock means a thread panicked mid-update; the panic
        // itself propagates through rayon, so the state is not read again.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The next group of up to `size` jobs, all on one member, or `None`
    /// once every row is done. Waits while no member has `size` rows ready
    /// and others are running (they will make more ready, or finish the
    /// batch).
    fn take(&self, size: usize) -> Option<Vec<Job>> {
        let mut st = self.lock();
        loop {
            if st.failed {
                return None;
            }
            let full = st.ready.iter().position(|q| q.len() >= size);
            let any = st.ready.iter().position(|q| !q.is_empty());
            let pick = match (full, any) {
                (Some(k), _) => Some(k),
                (None, Some(k)) if st.running == 0 => Some(k),
                _ => None,
            };
            if let Some(k) = pick {
                let n = st.ready[k].len().min(size);
                let group: Vec<Job> = st.ready[k].drain(..n).collect();
                st.running += n;
                return Some(group);
            }
            if any.is_none() && st.running == 0 {
                return None;
            }
            st = self.changed.wait(st).unwrap_or_else(|e| e.into_inner());
        }
    }

    /// Record a group's results: each row either stops, moves on to its
    /// next contour (or its next member's first), or is done.
    fn record<const C: usize>(&self, group: &[Job], result: &GroupResult<C>) {
        let last = self.scenarios.len() - 1;
        let km = self.members;
        let mut st = self.lock();
        for (l, job) in group.iter().enumerate() {
            let (row, k, j) = (job.row, job.member, job.contour);
            // Samples of the row's jobs before this one.
            let before = k * self.total + self.offset[j];
            match result.0[l] {
                Some(term) => {
                    let sum = job.prior + term;
                    st.sums[row * km + k] = sum;
                    if j == last && k + 1 == km {
                        continue;
                    }
                    let bound = (self.aggregate)(&self.bounds(row, &st.sums));
                    if bound >= self.limits[row] {
                        let done = before + self.scenarios[j].n();
                        st.stopped[row] = Some(done as f64 / (km * self.total) as f64);
                        continue;
                    }
                    let (member, contour, prior) = if j == last {
                        (k + 1, 0, 0.0)
                    } else {
                        (k, j + 1, sum)
                    };
                    let threshold = self.threshold(row, member, &st.sums);
                    st.ready[member].push_back(Job {
                        row,
                        member,
                        contour,
                        prior,
                        threshold,
                    });
                }
                None => {
                    let done = before + result.1[l];
                    st.stopped[row] = Some(done as f64 / (km * self.total) as f64);
                }
            }
        }
        st.running -= group.len();
        drop(st);
        self.changed.notify_all();
    }

    /// Run every row to its end or its limit with `run_group` (a group of
    /// at most `C` jobs on one member, on the lane loop) on the current
    /// rayon pool's threads. Returns each row's members' sums of contour
    /// terms (row-major, in contour order; complete for rows that did not
    /// stop) and, for stopped rows, the fraction of their samples that ran.
    pub fn run<const C: usize>(
        self,
        run_group: impl Fn(&[Job]) -> GroupResult<C> + Sync,
    ) -> (Vec<f64>, Vec<Option<f64>>) {
        let size = C.max(1);
        let threads = rayon::current_num_threads().max(1);
        let this = &self;
        let run_group = &run_group;
        rayon::scope(|s| {
            for _ in 0..threads {
                s.spawn(move |_| {
                    while let Some(group) = this.take(size) {
                        let held = Held(this);
                        let result = run_group(&group);
                        this.record(&group, &result);
                        std::mem::forget(held);
                    }
                });
            }
        });
        let st = self.state.into_inner().unwrap_or_else(|e| e.into_inner());
        (st.sums, st.stopped)
    }
}

/// Held while a thread runs a group: if it unwinds instead of recording the
/// group, the schedule is marked failed and the waiting threads are woken,
/// so the panic reaches the caller instead of leaving them waiting.
struct Held<'s, 'a, A: Fn(&[f64]) -> f64 + Sync>(&'s Schedule<'a, A>);

impl<A: Fn(&[f64]) -> f64 + Sync> Drop for Held<'_, '_, A> {
    fn drop(&mut self) {
        self.0.lock().failed = true;
        self.0.changed.notify_all();
    }
}
