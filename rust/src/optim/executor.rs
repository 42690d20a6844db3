//! The one driver of every run: ask, evaluate, tell, then let each
//! [`Observer`] see the iteration (progress bars, JSON lines, a Python
//! callback, checkpoints, signal checks); the run's [`Budget`](super::Budget)
//! and the observers decide when it ends. The binary and the Python bindings
//! are sets of observers over [`execute`].

use super::{Record, Run, Scores, StopReason};

/// Evaluates the rows of a batch (row-major) the budget allows: their
/// fitness. The limits, when the run passes them, are the optimiser's
/// ([`Optimizer::limits`](super::Optimizer::limits)): an evaluator may stop
/// a row whose fitness is known to reach its limit and report it abandoned.
pub type Evaluate<'a, E> = dyn FnMut(&[f64], Option<&[f64]>) -> Result<Scores, E> + 'a;

/// What an observer wants after an iteration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Flow {
    /// Go on (unless the budget is spent).
    Continue,
    /// End the run here, as finished (`StopReason::Stopped`); its result
    /// stands.
    Stop,
    /// Leave the run here, unfinished, to be resumed: observers hear
    /// [`Observer::interrupted`] (checkpoints write the run as it is).
    Interrupt,
}

/// How [`execute`] left the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    Finished,
    Interrupted,
}

/// Watches a run; every method has a default that does nothing. `E` is the
/// caller's error type (an I/O failure, a Python exception).
pub trait Observer<E> {
    /// After each iteration (iteration 0 is the initial population).
    fn iteration(&mut self, _run: &Run, _record: &Record) -> Result<Flow, E> {
        Ok(Flow::Continue)
    }
    /// The run ended: its budget, a stop rule or an observer's `Stop`.
    fn finished(&mut self, _run: &Run) -> Result<(), E> {
        Ok(())
    }
    /// An observer interrupted the run between iterations.
    fn interrupted(&mut self, _run: &Run) -> Result<(), E> {
        Ok(())
    }
}

/// Drive `run` to its end (or an interruption). `evaluate` gets the rows
/// the budget allows of each asked batch (row-major) and returns their
/// fitness. All observers see every iteration, in order; the strongest wish
/// among them wins (interrupt over stop over continue). An error from
/// `evaluate` or an observer ends the drive at once and is returned; the run
/// is then left as it was after its last complete iteration only if the
/// error came from an observer.
pub fn execute<E>(
    run: &mut Run,
    evaluate: &mut Evaluate<'_, E>,
    observers: &mut [&mut dyn Observer<E>],
) -> Result<Outcome, E> {
    while !run.finished() {
        let record = run.step_with(&mut *evaluate)?;
        let mut flow = Flow::Continue;
        for o in observers.iter_mut() {
            flow = flow.max(o.iteration(run, &record)?);
        }
        match flow {
            Flow::Continue => {}
            Flow::Stop => {
                if !run.finished() {
                    run.stop = Some(StopReason::Stopped);
                }
            }
            Flow::Interrupt if !run.finished() => {
                for o in observers.iter_mut() {
                    o.interrupted(run)?;
                }
                return Ok(Outcome::Interrupted);
            }
            Flow::Interrupt => {}
        }
    }
    for o in observers.iter_mut() {
        o.finished(run)?;
    }
    Ok(Outcome::Finished)
}
