//! Work that runs beside the controller under a wall clock (MuJoCo MPC's agent/planner
//! split): a step that needs a mode search it has no time for asks the planner, keeps acting
//! on its current proposal, and a later step takes what the planner found.
//!
//! The planner thread runs on a pool of one worker, so that it takes at most one of the
//! cores from the rollouts (whose draws the controller then sizes to the pace it measures).
//! Its results join a proposal only at a step's start, so each draw's proposal is still
//! fixed before the draw is made and the weights stay exact. Only a controller under
//! `realtime` has a planner: without it the search runs inside the step that needs it, and a
//! seed gives the same numbers on any machine.

use std::sync::Arc;
use std::thread::JoinHandle;

use crate::problem::Problem;

/// A job on the planner thread: its result and the time of the state it started from.
pub(super) struct Planned<T> {
    /// The time (s) of the state the job started from.
    pub from_time: f64,
    handle: JoinHandle<Option<T>>,
}

impl<T: Send + 'static> Planned<T> {
    /// Starts `job` on a thread of its own with a one-worker pool for its parallel loops.
    pub fn start(from_time: f64, job: impl FnOnce() -> T + Send + 'static) -> Self {
        let handle = std::thread::spawn(move || {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(1)
                .build()
                .ok()?;
            Some(pool.install(job))
        });
        Self { from_time, handle }
    }

    /// Whether the job has finished.
    pub fn done(&self) -> bool {
        self.handle.is_finished()
    }

    /// Its result, waiting for it (`None` if no thread pool could be built for it). A panic
    /// of the job is a bug, and is raised again here rather than read as "no modes".
    pub fn result(self) -> Option<T> {
        match self.handle.join() {
            Ok(found) => found,
            Err(panic) => std::panic::resume_unwind(panic),
        }
    }
}

impl<T> std::fmt::Debug for Planned<T> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Planned")
            .field("from_time", &self.from_time)
            .finish_non_exhaustive()
    }
}

/// The problem, shared with the planner thread.
pub type SharedProblem<P> = Arc<Problem<P>>;
