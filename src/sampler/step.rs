//! What a control step is set up with (the controller's settings) and what it returns.

use super::{AdaptiveSettings, SamplerKind};
use crate::estimator::Estimate;
use crate::laplace::{Laplace, LaplaceSettings};
use crate::proposal::Proposal;
use crate::rollout::Rollout;

/// How the controller samples.
#[derive(Clone, Debug)]
pub struct Settings {
    /// Rollouts per control step (per draw, for the adaptive sampler).
    pub samples: usize,
    /// Which proposal the rollouts follow.
    pub sampler: SamplerKind,
    /// Receding horizon in seconds; `None` rolls out to `t_f` (the paper's setting).
    pub horizon: Option<f64>,
    /// Root seed of every random stream the controller draws.
    pub seed: u64,
    /// Control window in steps: the control is the weighted average of each rollout's inputs
    /// over its first `window` steps, cut after the step in which the first rollout died.
    /// `None` chooses it from the problem ([`crate::controller::Controller::window`]).
    pub window: Option<usize>,
    /// Keep each rollout's path in the step outcome (for recording).
    pub keep_paths: bool,
    /// The mode search of the `laplace` sampler and of the deterministic control.
    pub laplace: LaplaceSettings,
    /// The target and budget of the `adaptive` sampler.
    pub adaptive: AdaptiveSettings,
    /// The wall time a control step may take (ms); `None`: the problem's `dt`, so that a
    /// control is ready before the next one is due. Misses are always counted; the steps
    /// keep it only under `realtime`.
    pub deadline_ms: Option<f64>,
    /// Honour the deadline on the wall clock: each step sizes its draws, and stops drawing,
    /// so as to return by its deadline (its estimate made of whole draws, still exact), and
    /// an episode's plant advances at wall-clock rate, holding the previous control while a
    /// late one is computed. Results then depend on the machine; off (the default), every
    /// step does the work its settings ask and a seed gives the same numbers anywhere.
    pub realtime: bool,
    /// The pre-start plan's budget (ms): before an episode's first step the sampler adapts
    /// at the start state (the adaptive sampler's first-step search and fits), as a robot
    /// plans before it moves; 0 turns it off. Kept on the wall clock under `realtime` only.
    pub warmup_ms: f64,
}

/// The pre-start plan's budget when the settings do not give one (ms).
pub const DEFAULT_WARMUP_MS: f64 = 1000.0;

impl Settings {
    /// Defaults: roll out to `t_f`, the window chosen from the problem, no paths kept.
    pub fn new(samples: usize, sampler: SamplerKind, seed: u64) -> Self {
        Self {
            samples,
            sampler,
            horizon: None,
            seed,
            window: None,
            keep_paths: false,
            laplace: LaplaceSettings::default(),
            adaptive: AdaptiveSettings::default(),
            deadline_ms: None,
            realtime: false,
            warmup_ms: DEFAULT_WARMUP_MS,
        }
    }

    /// The control-step deadline in ms for a problem with time step `dt` (s).
    pub fn deadline_ms(&self, dt: f64) -> f64 {
        self.deadline_ms.unwrap_or(1e3 * dt)
    }

    /// These settings with `samples` rollouts per control step (per draw, for `adaptive`).
    pub fn with_samples(self, samples: usize) -> Self {
        Self { samples, ..self }
    }

    /// These settings with the rollouts drawn from `sampler`'s proposal.
    pub fn with_sampler(self, sampler: SamplerKind) -> Self {
        Self { sampler, ..self }
    }

    /// These settings with every random stream drawn from `seed`.
    pub fn with_seed(self, seed: u64) -> Self {
        Self { seed, ..self }
    }

    /// These settings with a receding horizon of `seconds` instead of rollouts to `t_f`.
    pub fn with_horizon(self, seconds: f64) -> Self {
        Self {
            horizon: Some(seconds),
            ..self
        }
    }

    /// These settings with a control-step deadline of `ms` (kept under `realtime`; misses
    /// are counted either way).
    pub fn with_deadline_ms(self, ms: f64) -> Self {
        Self {
            deadline_ms: Some(ms),
            ..self
        }
    }

    /// These settings keeping (`true`) or not the wall-clock deadline of every step.
    pub fn with_realtime(self, realtime: bool) -> Self {
        Self { realtime, ..self }
    }

    /// These settings keeping each rollout's path in the step outcome (for a recording).
    pub fn with_paths(self, keep_paths: bool) -> Self {
        Self { keep_paths, ..self }
    }

    /// These settings with a pre-start plan of `ms` (0 turns it off).
    pub fn with_warmup_ms(self, ms: f64) -> Self {
        Self {
            warmup_ms: ms,
            ..self
        }
    }
}

/// A scenario file's defaults: 100 rollouts, the `adaptive` sampler, seed 1.
impl Default for Settings {
    fn default() -> Self {
        Self::new(100, SamplerKind::Adaptive, 1)
    }
}

/// What one control step (or one estimate) produced: plain data, for printing or recording.
#[derive(Clone, Debug)]
pub struct StepOutcome {
    /// `psi`, `J`, the control and their diagnostics at the step's state and time.
    pub estimate: Estimate,
    /// The sampled rollouts of the estimate, in index order.
    pub rollouts: Vec<Rollout>,
    /// Steps each rollout ran (to `t_f` or the horizon).
    pub rollout_steps: usize,
    /// Every rollout died (after the fallback, if one was drawn): the control is the warm
    /// start's.
    pub all_dead: bool,
    /// Every rollout of the proposal died, and `rollouts` were drawn again from the
    /// uncontrolled diffusion (the `nominal` and `laplace` samplers).
    pub fallback: bool,
    /// The Laplace approximation and its modes (with the `laplace` sampler).
    pub laplace: Option<Laplace>,
    /// The proposal the estimate's rollouts were drawn from.
    pub proposal: Proposal,
    /// Draws of rollouts the step made (the adaptive sampler's iterations, a fallback).
    pub draws: usize,
    /// The effective sample size of the step's last draw alone: `estimate.ess` unless the
    /// estimate pools several draws (the adaptive sampler), whose pooled ESS can exceed the
    /// samples of one draw.
    pub last_draw_ess: f64,
    /// Rollouts in the step's last draw: the settings' samples, or fewer in a draw sized to
    /// a deadline.
    pub last_draw_size: usize,
    /// Under a deadline: a draw was still running when the time for draws ran out, and was
    /// abandoned whole. The estimate is then that of the draws before it, or, if there were
    /// none, no estimate at all: the control is the warm start's (`estimate.cost_to_go` is
    /// not finite, and the step is not counted as one where every rollout died).
    pub abandoned: bool,
    /// The estimate's control was beyond a drive's limit ([`crate::plant::Plant::input_limits`])
    /// on some channel, and [`crate::controller::Controller::step`] clipped it there.
    pub saturated: bool,
}
