//! The schedule of a population's fitness runs under early abandoning:
//! each row runs its contours in order, and the threads take the next rows
//! ready for a contour, a lane group at a time, as they become free.
//!
//! A row's contour `j` runs with `prior`, the sum (in contour order) of its
//! contours before `j`, so a lane can bound the row's fitness from below as
//! it goes ([`Cut`](super::lanes::Cut)); after each contour the row's
//! bound is the sum so far over the number of contours. A row stops at the
//! first bound that reaches its limit. Which rows share a group, and in what
//! order groups run, change only the speed: a lane's results depend on its
//! own row alone, and so does every decision to stop it.

use super::scenario::Scenario;
use std::collections::VecDeque;
use std::sync::{Condvar, Mutex, MutexGuard};

/// One row's run on one of its contours.
#[derive(Debug, Clone, Copy)]
pub struct Job {
    pub row: usize,
    pub contour: usize,
    /// The row's ITAE sum over its contours before this one.
    pub prior: f64,
}

/// What a lane group returns: per lane, the contour ITAE (`None` if the lane
/// was stopped at its limit) and the samples a stopped lane ran.
pub type GroupResult<const C: usize> = ([Option<f64>; C], [usize; C]);

struct State {
    ready: VecDeque<Job>,
    /// Rows being run by some thread.
    running: usize,
    sums: Vec<f64>,
    /// Fraction of its samples a stopped row ran.
    stopped: Vec<Option<f64>>,
    /// A thread panicked with a group in hand: the others stop taking work.
    failed: bool,
}

/// The rows to run, their limits and contours.
pub struct Schedule<'a> {
    scenarios: &'a [Scenario],
    limits: &'a [f64],
    /// Samples before each contour, over a row's contours in order.
    offset: Vec<usize>,
    total: usize,
    state: Mutex<State>,
    changed: Condvar,
}

impl<'a> Schedule<'a> {
    /// `rows` rows of which those in `fast` run; `limits[row]` per row.
    pub fn new(
        fast: &[usize],
        rows: usize,
        scenarios: &'a [Scenario],
        limits: &'a [f64],
    ) -> Schedule<'a> {
        let mut offset = Vec::with_capacity(scenarios.len());
        let mut total = 0;
        for sc in scenarios {
            offset.push(total);
            total += sc.n();
        }
        // Tightest limits first: the likeliest to stop early.
        let mut order = fast.to_vec();
        order.sort_by(|&a, &b| limits[a].total_cmp(&limits[b]).then(a.cmp(&b)));
        Schedule {
            scenarios,
            limits,
            offset,
            total,
            state: Mutex::new(State {
                ready: order
                    .into_iter()
                    .map(|row| Job {
                        row,
                        contour: 0,
                        prior: 0.0,
                    })
                    .collect(),
                running: 0,
                sums: vec![0.0; rows],
                stopped: vec![None; rows],
                failed: false,
            }),
            changed: Condvar::new(),
        }
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        // A poisoned lock means a thread panicked mid-update; the panic
        // itself propagates through rayon, so the state is not read again.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The next group of up to `size` jobs, or `None` once every row is
    /// done. Waits while fewer than `size` rows are ready and others are
    /// running (they will make more ready, or finish the batch).
    fn take(&self, size: usize) -> Option<Vec<Job>> {
        let mut st = self.lock();
        loop {
            if st.failed {
                return None;
            }
            if st.ready.len() >= size || (!st.ready.is_empty() && st.running == 0) {
                let n = st.ready.len().min(size);
                let group: Vec<Job> = st.ready.drain(..n).collect();
                st.running += n;
                return Some(group);
            }
            if st.ready.is_empty() && st.running == 0 {
                return None;
            }
            st = self.changed.wait(st).unwrap_or_else(|e| e.into_inner());
        }
    }

    /// Record a group's results: each row either stops, moves on to its
    /// next contour, or is done.
    fn record<const C: usize>(&self, group: &[Job], result: &GroupResult<C>) {
        let count = self.scenarios.len() as f64;
        let mut st = self.lock();
        for (l, job) in group.iter().enumerate() {
            let row = job.row;
            let j = job.contour;
            match result.0[l] {
                Some(itae) => {
                    let sum = job.prior + itae;
                    st.sums[row] = sum;
                    if j + 1 == self.scenarios.len() {
                        continue;
                    }
                    if super::lanes::Cut::<C>::bound(sum, 0.0, count) >= self.limits[row] {
                        let done = self.offset[j] + self.scenarios[j].n();
                        st.stopped[row] = Some(done as f64 / self.total as f64);
                    } else {
                        st.ready.push_back(Job {
                            row,
                            contour: j + 1,
                            prior: sum,
                        });
                    }
                }
                None => {
                    let done = self.offset[j] + result.1[l];
                    st.stopped[row] = Some(done as f64 / self.total as f64);
                }
            }
        }
        st.running -= group.len();
        drop(st);
        self.changed.notify_all();
    }

    /// Run every row to its end or its limit with `run_group` (a group of
    /// at most `C` jobs, on the lane loop) on the current rayon pool's
    /// threads. Returns each row's ITAE sum over its contours (in contour
    /// order; complete for rows that did not stop) and, for stopped rows,
    /// the fraction of their samples that ran.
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
struct Held<'s, 'a>(&'s Schedule<'a>);

impl Drop for Held<'_, '_> {
    fn drop(&mut self) {
        self.0.lock().failed = true;
        self.0.changed.notify_all();
    }
}
