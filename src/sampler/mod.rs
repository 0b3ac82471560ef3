//! Proposals: the drifts that sampled rollouts follow.
//!
//! A rollout's input is `v_k = u_q(x_k, t_k) + eps_k` with `eps_k ~ N(0, nu/dt)`. The naive
//! sampler uses `u_q = 0` (the uncontrolled diffusion of the paper's eq. 11); the nominal
//! sampler the warm-start control sequence; the Laplace sampler one component per mode; the
//! adaptive sampler a feedback law refitted to its own weighted rollouts. A proposal may be a
//! mixture of several drifts; rollouts are split across its components in proportion to their
//! shares and weighted with the density of the mixture they were drawn from (the balance
//! heuristic, with the realised fractions), which keeps `psi` unbiased.
//!
//! Every sampler implements one interface, [`Sampler`]; the controller only calls it.

mod adaptive;
pub mod budget;
mod combine;
mod deterministic;
mod exact;
mod guided;
mod nominal;
pub mod planner;
mod step;

pub use adaptive::{Adaptive, AdaptiveSettings};
pub use deterministic::Deterministic;
pub use exact::ExactSlit;
pub use guided::Guided;
pub use nominal::Nominal;
pub use step::{DEFAULT_WARMUP_MS, Settings, StepOutcome};

pub(crate) use crate::proposal::aligned;
pub use crate::proposal::{Component, DEFENSIVE_SHARE, NoiseShaping, Proposal};

use crate::error::{Error, Result};
use crate::estimator::{self, Estimate};
use crate::plant::{Plant, PlantState};
use crate::problem::Problem;
use crate::rng::{Purpose, StreamKey};
use crate::rollout::{self, Rollout, RolloutRequest};

/// Which proposal a controller uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SamplerKind {
    /// Uncontrolled diffusion: `ubar = 0`.
    Naive,
    /// Drift along the warm-start (or given) control sequence.
    Nominal,
    /// A mixture with one drift per Laplace mode (the deterministic action minimisers).
    Laplace,
    /// A feedback proposal refitted to the weighted rollouts until their effective sample
    /// size reaches a target (path integral cross entropy); the default.
    Adaptive,
    /// No rollouts: the first control of the lowest-action Laplace mode (`lambda -> 0`).
    Deterministic,
    /// No rollouts: the closed form's control of a slit problem ([`ExactSlit`]; built from
    /// the scenario, not by name).
    Exact,
}

impl SamplerKind {
    /// Every kind, in the order the documentation lists them.
    pub const ALL: [SamplerKind; 5] = [
        Self::Adaptive,
        Self::Naive,
        Self::Nominal,
        Self::Laplace,
        Self::Deterministic,
    ];

    /// Parses a sampler name as written in scenarios and on the command line.
    pub fn parse(name: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|k| k.name() == name)
            .ok_or_else(|| {
                let names: Vec<String> = Self::ALL
                    .iter()
                    .map(|k| format!("\"{}\"", k.name()))
                    .collect();
                Error::input(format!(
                    "unknown sampler \"{name}\": expected one of {}",
                    names.join(", ")
                ))
            })
    }
    /// The name [`SamplerKind::parse`] accepts.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Naive => "naive",
            Self::Nominal => "nominal",
            Self::Laplace => "laplace",
            Self::Adaptive => "adaptive",
            Self::Deterministic => "deterministic",
            Self::Exact => "exact",
        }
    }

    /// A fresh sampler of this kind. The exact control needs the closed form of its problem
    /// ([`ExactSlit::new`]); built by kind it is the adaptive sampler.
    pub fn build<P: Plant>(&self) -> Box<dyn Sampler<P>> {
        match self {
            Self::Exact => Box::new(Adaptive::default()),
            Self::Naive => Box::new(Nominal::naive()),
            Self::Nominal => Box::new(Nominal::drifted()),
            Self::Laplace => Box::new(Guided::default()),
            Self::Adaptive => Box::new(Adaptive::default()),
            Self::Deterministic => Box::new(Deterministic::default()),
        }
    }
}

/// What a sampler is given for one control step (or one estimate).
pub struct StepContext<'a, P: Plant> {
    /// The problem.
    pub problem: &'a Problem<P>,
    /// The controller's settings.
    pub settings: &'a Settings,
    /// The state the rollouts start from.
    pub state: &'a PlantState,
    /// Its time (s).
    pub time: f64,
    /// Steps each rollout runs.
    pub steps: usize,
    /// The stream key of the step (seed, episode, step).
    pub key: StreamKey,
    /// The control window in steps, resolved for the problem.
    pub window: usize,
    /// A control step (the sampler will be advanced) rather than a bare estimate: rollouts
    /// keep every input, for the warm start.
    pub whole_sequence: bool,
    /// The wall time the step may take ([`budget`]; unlimited unless the controller honours
    /// the wall clock).
    pub budget: budget::Budget,
    /// Counts the step's draws, for the pace of the next.
    pub meter: &'a budget::Meter,
    /// The problem, for work on the planner thread ([`planner`]; only under `realtime`).
    pub shared: Option<&'a planner::SharedProblem<P>>,
}

impl<P: Plant> StepContext<'_, P> {
    /// Inputs each rollout keeps: the whole sequence for a control step, the window for an
    /// estimate.
    pub fn kept_inputs(&self) -> usize {
        if self.whole_sequence {
            self.steps
        } else {
            self.window
        }
    }

    /// The settings' number of rollouts, or as many of them as fit in the time left of a
    /// step with a deadline.
    pub fn affordable_samples(&self) -> usize {
        let budget = &self.budget;
        budget.samples_within(self.settings.samples, self.steps, budget.left_ms())
    }

    /// Draws `samples` rollouts from `proposal` with `key` and combines them; `fallback` is
    /// the control reported if every rollout dies. `None`: the step's deadline came first
    /// and the draw was abandoned whole ([`budget::Budget::abandon_at`]).
    pub fn draw_of(
        &self,
        samples: usize,
        proposal: &Proposal,
        key: StreamKey,
        keep_states: bool,
        fallback: &[f64],
    ) -> Option<(Vec<Rollout>, Estimate)> {
        let started = std::time::Instant::now();
        let request = RolloutRequest {
            start: self.state,
            steps: self.steps,
            proposal,
            samples,
            key,
            kept_inputs: if keep_states {
                self.steps
            } else {
                self.kept_inputs()
            },
            keep_paths: self.settings.keep_paths,
            keep_states,
        };
        let rollouts =
            match rollout::sample_within(self.problem, &request, self.budget.abandon_at()) {
                Ok(rollouts) => {
                    self.meter.count(samples * self.steps, started);
                    rollouts
                }
                Err(done) => {
                    self.meter.count(done, started);
                    return None;
                }
            };
        let estimate = estimator::estimate(
            &rollouts,
            self.problem.noise.lambda(),
            fallback,
            self.window,
        );
        Some((rollouts, estimate))
    }

    /// The outcome of a step whose first draw was abandoned at the deadline: no rollouts,
    /// and the warm start's control `fallback`.
    pub fn abandoned(&self, proposal: Proposal, fallback: &[f64]) -> StepOutcome {
        let estimate = estimator::estimate(&[], self.problem.noise.lambda(), fallback, self.window);
        StepOutcome {
            all_dead: false,
            last_draw_ess: 0.0,
            last_draw_size: 0,
            estimate,
            rollouts: Vec::new(),
            rollout_steps: self.steps,
            fallback: false,
            laplace: None,
            proposal,
            draws: 0,
            abandoned: true,
            saturated: false,
        }
    }

    /// Draws from `proposal`; when every rollout of a drifted proposal dies, the proposal is
    /// what led them all into a killing set (typically a plan pressing against an obstacle),
    /// and following it would kill the plant too: the rollouts are drawn again from the
    /// uncontrolled diffusion, whose estimate is the paper's and needs no warm start. `plan`
    /// is the warm start (its first control is the fallback when everything dies).
    pub fn draw_with_fallback(&self, proposal: Proposal, plan: &[f64]) -> StepOutcome {
        let m = self.problem.channels();
        let samples = self.affordable_samples();
        let Some((mut rollouts, mut estimate)) =
            self.draw_of(samples, &proposal, self.key, false, &plan[..m])
        else {
            return self.abandoned(proposal, &plan[..m]);
        };
        let mut proposal = proposal;
        let mut abandoned = false;
        // Under a deadline the redraw is made only if it fits.
        let fallback = !estimate.cost_to_go.is_finite()
            && !proposal.is_naive()
            && self.budget.left_ms() >= self.budget.draw_ms(samples, self.steps);
        if fallback {
            let naive = Proposal::naive();
            let key = StreamKey {
                purpose: Purpose::Fallback,
                ..self.key
            };
            match self.draw_of(samples, &naive, key, false, &plan[..m]) {
                Some((retried, retried_estimate)) if retried_estimate.cost_to_go.is_finite() => {
                    rollouts = retried;
                    estimate = retried_estimate;
                    proposal = naive;
                }
                Some(_) => {}
                None => abandoned = true,
            }
        }
        StepOutcome {
            all_dead: !estimate.cost_to_go.is_finite(),
            last_draw_ess: estimate.ess,
            last_draw_size: rollouts.len(),
            estimate,
            rollouts,
            rollout_steps: self.steps,
            fallback,
            laplace: None,
            proposal,
            draws: 1 + (fallback && !abandoned) as usize,
            abandoned,
            saturated: false,
        }
    }
}

/// A way of sampling a control step, in the shape of MuJoCo MPC's planners: it is reset at
/// the start of an episode, optimises at a state (draws and weighs rollouts, returning plain
/// data and the action), and is advanced after the step, carrying its warm start forward.
pub trait Sampler<P: Plant>: Send + Sync {
    /// Which sampler this is.
    fn kind(&self) -> SamplerKind;
    /// Forgets everything carried between steps (a new episode).
    fn reset(&mut self);
    /// The warm-start control sequence (`steps x channels`) it would follow next.
    fn plan(&self) -> Vec<f64>;
    /// Replaces the warm start with a given control sequence.
    fn set_plan(&mut self, plan: Vec<f64>);
    /// Samples at `ctx.state`: the estimate, its rollouts and its action
    /// (`estimate.control`). Changes nothing it carries.
    fn optimise(&self, ctx: &StepContext<P>) -> Result<StepOutcome>;
    /// After a control step: carries what `outcome` learned to the next step, shifted by one.
    fn advance(&mut self, ctx: &StepContext<P>, outcome: &StepOutcome);
    /// Before an episode's first step, at its start state and time (the pre-start plan, as a
    /// robot plans before it moves): may sample there and carry what it learned to the first
    /// step, unshifted. Nothing by default.
    fn prepare(&mut self, _ctx: &StepContext<P>) -> Result<()> {
        Ok(())
    }
    /// The plant moved `steps` control steps more than the sampler was advanced by (a late
    /// control under a wall clock held the previous one meanwhile): shifts what it carries
    /// by as many steps of `channels` inputs.
    fn skip(&mut self, steps: usize, channels: usize);
}

/// `plan` without its first `steps` steps of `channels` inputs.
pub(crate) fn skip_steps(plan: &mut Vec<f64>, steps: usize, channels: usize) {
    plan.drain(..(steps * channels).min(plan.len()));
}
