//! The wall time a control step may take, and what a draw costs.
//!
//! A control step that honours its deadline decides, before each draw, how many rollouts it
//! can afford and whether the draw will be its last: the estimate is then always made of
//! whole draws whose coefficients were fixed before they were drawn (`combine`), so a step
//! that ends as planned is unbiased however few rollouts it could afford. The costs come from
//! the steps before: the wall time per rollout-step of their draws, and the time the sampler
//! takes after its estimate to carry its law forward (reserved at the end of the step). A
//! draw that runs past the time for draws all the same (a prediction is only a prediction)
//! is abandoned whole ([`Budget::abandon_at`]): the estimate is then the earlier draws'
//! rescaled to sum to one, or none at all. That rescaling depends on wall time, and so on
//! the draws' contents (dead rollouts end early): such a step's estimate is consistent, with
//! an `O(1/N)` bias, not exact (`abandoned_steps` counts them).
//!
//! Only a controller told to honour the wall clock (`run --realtime`, or
//! [`crate::controller::Settings::realtime`]) gets a deadline: its results then depend on
//! the machine's speed. Without it every step does the work its settings ask, whatever it
//! takes, and the same seed gives the same numbers on any machine.

use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

/// Fewest rollouts a draw sized to a deadline keeps: fewer say nothing about the weights.
/// A draw that the deadline overtakes is abandoned whole ([`Budget::abandon_at`]).
pub const MIN_DRAW: usize = 16;
/// Margin on a predicted cost: a draw's time varies from step to step (the shrinking
/// horizon, rollouts that die early, the machine's other work). On arm_reach_around_obstacle
/// under `--realtime` single draws ran up to 1.4 times the pace's prediction.
const SAFETY: f64 = 1.5;
/// Fraction of a step's time kept free of planned work: what no prediction from earlier
/// steps can see (a shared machine's pauses). On panda_reach under `--realtime` (150 steps)
/// single draws ran up to 1.6 times the pace's prediction and carries up to 3 times the
/// last one, each in about one step of a hundred; the two together overran a 20 ms step
/// planned to its end by 1.3 ms.
pub const HEADROOM: f64 = 0.15;

/// Measured costs, carried from step to step by the controller.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Pace {
    /// Wall ms per rollout-step of the draws so far (a moving average; `None` before any).
    pub ms_per_rollout_step: Option<f64>,
    /// Wall ms the sampler took to carry its law forward after a step, per step of that
    /// step's horizon (a carry's work grows with the horizon, which shrinks along an episode
    /// and is whole again at the next one's start): the largest of the last step's and half
    /// the one before, as `other_ms_per_step`.
    pub carry_ms_per_step: f64,
    /// Wall ms of the longest refit of a law between two draws of the last step that made
    /// one (0 before any).
    pub fit_ms: f64,
    /// Wall ms of the last mode search (0 before any).
    pub search_ms: f64,
    /// Wall ms of a step's own work besides its draws, refits and searches (building
    /// proposals, weighing, pooling), per step of its horizon: the largest of the last
    /// step's and half the one before, so that a slow step is remembered for a few.
    pub other_ms_per_step: f64,
}

/// Average of a carried and a new measurement (the new one alone when there was none).
fn blend(old: Option<f64>, new: Option<f64>) -> Option<f64> {
    match (old, new) {
        (Some(old), Some(new)) => Some(0.5 * (old + new)),
        (old, new) => new.or(old),
    }
}

impl Pace {
    /// The pace after a step over a horizon of `steps` that took `step_ms` to its estimate,
    /// whose work `meter` counted, and whose carry took `carry_ms`.
    pub fn updated(self, meter: &Meter, steps: usize, step_ms: f64, carry_ms: f64) -> Self {
        let per_step = |ms: f64| ms / steps.max(1) as f64;
        let (rollout_steps, draw_ms) = meter.totals();
        let measured = (rollout_steps > 0).then(|| draw_ms / rollout_steps as f64);
        let last = |w: Work, old: f64| meter.longest(w).unwrap_or(old);
        let timed = meter.spent(Work::Fit) + meter.spent(Work::Search);
        let other = (step_ms - draw_ms - timed).max(0.0);
        Self {
            ms_per_rollout_step: blend(self.ms_per_rollout_step, measured),
            carry_ms_per_step: per_step(carry_ms).max(0.5 * self.carry_ms_per_step),
            fit_ms: last(Work::Fit, self.fit_ms),
            search_ms: last(Work::Search, self.search_ms),
            other_ms_per_step: per_step(other).max(0.5 * self.other_ms_per_step),
        }
    }
}

/// Work of a step other than its draws, timed for the pace of the next.
#[derive(Clone, Copy, Debug)]
pub enum Work {
    /// A refit of the proposal between two draws.
    Fit,
    /// A mode search.
    Search,
}

/// The work of one step, counted as it is done (draws run inside parallel code).
#[derive(Debug, Default)]
pub struct Meter {
    rollout_steps: AtomicU64,
    nanos: AtomicU64,
    /// Longest fit and search, ns (0: none).
    longest: [AtomicU64; 2],
    /// All fits' and searches' time, ns.
    spent: [AtomicU64; 2],
}

impl Meter {
    /// Counts a draw of `rollout_steps` that took from `started` until now.
    pub fn count(&self, rollout_steps: usize, started: Instant) {
        self.rollout_steps
            .fetch_add(rollout_steps as u64, Ordering::Relaxed);
        self.nanos
            .fetch_add(started.elapsed().as_nanos() as u64, Ordering::Relaxed);
    }

    /// Times a piece of `work` that took from `started` until now.
    pub fn time(&self, work: Work, started: Instant) {
        let ns = started.elapsed().as_nanos() as u64 + 1;
        self.longest[work as usize].fetch_max(ns, Ordering::Relaxed);
        self.spent[work as usize].fetch_add(ns, Ordering::Relaxed);
    }

    /// The time all `work` of the step took, ms.
    fn spent(&self, work: Work) -> f64 {
        self.spent[work as usize].load(Ordering::Relaxed) as f64 * 1e-6
    }

    /// The longest `work` of the step, ms (`None`: none was done).
    fn longest(&self, work: Work) -> Option<f64> {
        let ns = self.longest[work as usize].load(Ordering::Relaxed);
        (ns > 0).then_some(ns as f64 * 1e-6)
    }

    /// Rollout-steps drawn and the wall ms they took.
    pub fn totals(&self) -> (u64, f64) {
        (
            self.rollout_steps.load(Ordering::Relaxed),
            self.nanos.load(Ordering::Relaxed) as f64 * 1e-6,
        )
    }
}

/// What one step may spend.
#[derive(Clone, Copy, Debug, Default)]
pub struct Budget {
    /// When the control must be ready (`None`: no deadline).
    pub deadline: Option<Instant>,
    /// The costs measured in earlier steps.
    pub pace: Pace,
    /// A cold start searches for modes whatever the deadline (the pre-start plan: among
    /// killing sets a plan without them is no plan).
    pub cold_search: bool,
    /// The step's horizon in steps (for the reserve of its carry and other work).
    pub steps: usize,
}

impl Budget {
    /// No deadline: every step does the work its settings ask.
    pub fn unlimited() -> Self {
        Self::default()
    }

    /// A step that starts now and must end within `ms`: its planned work ends by
    /// `1 - HEADROOM` of that.
    pub fn within(ms: f64, pace: Pace, steps: usize) -> Self {
        let planned = (ms * (1.0 - HEADROOM)).max(0.0) * 1e-3;
        Self {
            deadline: Some(Instant::now() + std::time::Duration::from_secs_f64(planned)),
            pace,
            cold_search: false,
            steps,
        }
    }

    /// Whether the step has a deadline.
    pub fn limited(&self) -> bool {
        self.deadline.is_some()
    }

    /// Wall ms left for draws and fits: to the deadline, less the carry reserved after the
    /// estimate and the step's other work (infinite without a deadline).
    pub fn left_ms(&self) -> f64 {
        match self.deadline {
            None => f64::INFINITY,
            Some(d) => {
                let now = Instant::now();
                let left = d.saturating_duration_since(now).as_secs_f64() * 1e3;
                let reserve = self.pace.carry_ms_per_step + self.pace.other_ms_per_step;
                left - SAFETY * reserve * self.steps as f64
            }
        }
    }

    /// When a draw still running must be abandoned: when nothing is left of the time for
    /// draws ([`Budget::left_ms`] reaches 0), so that the estimate of the draws before it and
    /// the carry still end by the deadline. `None` without a deadline.
    pub fn abandon_at(&self) -> Option<Instant> {
        let left = self.left_ms();
        self.deadline.map(|_| {
            let now = Instant::now();
            if left > 0.0 {
                now + std::time::Duration::from_secs_f64(left * 1e-3)
            } else {
                now
            }
        })
    }

    /// The predicted wall ms of a draw of `samples` rollouts over `steps` steps (0 before any
    /// draw was measured).
    pub fn draw_ms(&self, samples: usize, steps: usize) -> f64 {
        self.pace
            .ms_per_rollout_step
            .map_or(0.0, |c| SAFETY * c * (samples * steps) as f64)
    }

    /// How many of `wanted` rollouts over `steps` steps fit in `left_ms`: all of them without
    /// a deadline or a measured pace, else as many as the time allows, at least [`MIN_DRAW`]
    /// (or `wanted`, if fewer).
    pub fn samples_within(&self, wanted: usize, steps: usize, left_ms: f64) -> usize {
        let Some(c) = self.pace.ms_per_rollout_step.filter(|_| self.limited()) else {
            return wanted;
        };
        let affordable = (left_ms / (SAFETY * c * steps.max(1) as f64)).floor();
        if affordable.is_nan() || affordable < 0.0 {
            return wanted.min(MIN_DRAW);
        }
        (affordable as usize).clamp(wanted.min(MIN_DRAW), wanted)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    /// A meter that counted one draw of `rollout_steps` taking `ms`.
    fn metered(rollout_steps: u64, ms: f64) -> Meter {
        let m = Meter::default();
        m.rollout_steps.store(rollout_steps, Ordering::Relaxed);
        m.nanos.store((ms * 1e6) as u64, Ordering::Relaxed);
        m
    }

    #[test]
    fn a_draw_is_sized_to_the_time_left_and_never_below_the_floor() {
        let pace = Pace::default().updated(&metered(10_000, 10.0), 100, 10.0, 0.0);
        assert_eq!(pace.ms_per_rollout_step, Some(1e-3));
        let budget = Budget {
            deadline: Some(Instant::now() + Duration::from_secs(60)),
            pace,
            cold_search: false,
            steps: 100,
        };
        // 100 steps at 1 us each (1.5 with the margin): 12 ms buys 80 rollouts.
        assert_eq!(budget.samples_within(200, 100, 12.0), 80);
        assert_eq!(budget.samples_within(50, 100, 10.0), 50);
        assert_eq!(budget.samples_within(200, 100, 0.1), MIN_DRAW);
        assert_eq!(budget.samples_within(8, 100, -5.0), 8);
        assert_eq!(Budget::unlimited().samples_within(200, 100, 0.0), 200);
        assert!(Budget::unlimited().left_ms().is_infinite());
    }

    #[test]
    fn the_pace_averages_the_measured_costs() {
        let p = Pace::default().updated(&Meter::default(), 10, 0.0, 1.0);
        assert_eq!(p.ms_per_rollout_step, None);
        let fitted = metered(100, 1.0);
        fitted.longest[Work::Fit as usize].store(4_000_000, Ordering::Relaxed);
        fitted.spent[Work::Fit as usize].store(4_000_000, Ordering::Relaxed);
        // 1 ms of draws and 4 of fitting in a 7 ms step over 10 steps: 0.2 ms of other work
        // per step.
        let p = p.updated(&fitted, 10, 7.0, 2.0);
        assert!((p.other_ms_per_step - 0.2).abs() < 1e-9, "{p:?}");
        let p = p.updated(&metered(100, 3.0), 10, 3.5, 0.5);
        assert_eq!(p.ms_per_rollout_step, Some(0.02));
        // The carry's 0.05 ms per step is below half the last one's 0.2.
        assert_eq!(p.carry_ms_per_step, 0.1);
        // A step without a fit keeps the last one measured; other work decays by half.
        assert_eq!(p.fit_ms, 4.0);
        assert_eq!(p.search_ms, 0.0);
        assert!((p.other_ms_per_step - 0.1).abs() < 1e-9, "{p:?}");
    }
}
