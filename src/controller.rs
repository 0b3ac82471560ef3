//! The receding-horizon controller: every control step forks fresh rollouts from the current
//! state, takes the weighted average of their first inputs as the control, and keeps the
//! weighted average of the whole input sequence, shifted by one step, as the next warm start.

use crate::error::{Error, Result};
use crate::estimator::{self, Estimate};
use crate::laplace::{self, Laplace, LaplaceSettings};
use crate::plant::{Plant, PlantState};
use crate::problem::Problem;
use crate::rng::{Purpose, StreamKey};
use crate::rollout::{self, Rollout, RolloutRequest};
use crate::sampler::{Proposal, SamplerKind};

/// How the controller samples.
#[derive(Clone, Debug)]
pub struct Settings {
    /// Rollouts per control step.
    pub samples: usize,
    /// Which proposal the rollouts follow.
    pub sampler: SamplerKind,
    /// Receding horizon in seconds; `None` rolls out to `t_f` (the paper's setting).
    pub horizon: Option<f64>,
    /// Root seed of every random stream the controller draws.
    pub seed: u64,
    /// Control window in steps: the control is the weighted average of each rollout's inputs
    /// over its first `window` steps. 1 is the paper's first-increment estimator, unbiased but
    /// with variance `nu / (dt ESS)`; a window of W steps divides the variance by up to W and
    /// is exact while no cost or obstacle acts inside it (the Brownian-bridge argument), else
    /// biased by the change of the optimal control over the window.
    pub window: usize,
    /// Keep each rollout's path in the step outcome (for recording).
    pub keep_paths: bool,
    /// The mode search of the `laplace` sampler and of the deterministic control.
    pub laplace: LaplaceSettings,
    /// Deterministic control (the `lambda -> 0` limit): the first control of the lowest-action
    /// Laplace mode, re-optimised from the last step's mode every step; no rollouts are
    /// sampled. For comparisons with the path-integral control on the same plant noise.
    pub deterministic: bool,
}

impl Settings {
    /// Defaults: roll out to `t_f`, a one-step window (the paper's setting), no paths kept.
    pub fn new(samples: usize, sampler: SamplerKind, seed: u64) -> Self {
        Self {
            samples,
            sampler,
            horizon: None,
            seed,
            window: 1,
            keep_paths: false,
            laplace: LaplaceSettings::default(),
            deterministic: false,
        }
    }
}

/// What one control step (or one estimate) produced: plain data, for printing or recording.
#[derive(Clone, Debug)]
pub struct StepOutcome {
    /// `psi`, `J`, the control and their diagnostics at the step's state and time.
    pub estimate: Estimate,
    /// The sampled rollouts, in index order.
    pub rollouts: Vec<Rollout>,
    /// Steps each rollout ran (to `t_f` or the horizon).
    pub rollout_steps: usize,
    /// Every rollout died (after the fallback, if one was drawn): the control is the warm
    /// start's.
    pub all_dead: bool,
    /// Every rollout of the proposal died, and `rollouts` were drawn again from the
    /// uncontrolled diffusion (see [`Controller::step`]).
    pub fallback: bool,
    /// The Laplace approximation and its modes (with the `laplace` sampler).
    pub laplace: Option<Laplace>,
}

/// Path-integral controller for a [`Problem`]. Embed it in a simulation loop: call
/// [`Controller::step`] with the current state and time, apply `estimate.control`.
pub struct Controller<P: Plant> {
    problem: Problem<P>,
    settings: Settings,
    /// Warm start aligned with the next call's time (`steps x channels`).
    plan: Vec<f64>,
    /// The last step's Laplace modes, shifted to the next call's time.
    modes: Vec<Vec<f64>>,
    episode: u64,
    step: u64,
}

impl<P: Plant> Controller<P> {
    /// Checks the settings against the problem (at least one sample, a window of at least one
    /// step, a horizon of at least `dt`).
    pub fn new(problem: Problem<P>, settings: Settings) -> Result<Self> {
        if settings.samples == 0 {
            return Err(Error::input("samples must be at least 1"));
        }
        if settings.window == 0 {
            return Err(Error::input("the control window must be at least one step"));
        }
        if let Some(h) = settings.horizon
            && !(h.is_finite() && h >= problem.dt)
        {
            return Err(Error::input(format!(
                "horizon must be at least one time step ({} s), got {h}",
                problem.dt
            )));
        }
        Ok(Self {
            problem,
            settings,
            plan: Vec::new(),
            modes: Vec::new(),
            episode: 0,
            step: 0,
        })
    }

    /// The problem being controlled.
    pub fn problem(&self) -> &Problem<P> {
        &self.problem
    }
    /// The sampling settings.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }
    /// Mutable settings; changes apply from the next call (they are not re-validated).
    pub fn settings_mut(&mut self) -> &mut Settings {
        &mut self.settings
    }

    /// The current warm-start control sequence (`steps x channels`).
    pub fn plan(&self) -> &[f64] {
        &self.plan
    }

    /// Replaces the warm start, e.g. with a known good control sequence for the `nominal`
    /// sampler. Shorter sequences are padded with zeros when used.
    pub fn set_plan(&mut self, plan: Vec<f64>) {
        self.plan = plan;
    }

    /// Starts a new episode: forgets the warm start and restarts the step counter. Streams of
    /// different episodes are independent.
    pub fn reset(&mut self, episode: u64) {
        self.plan.clear();
        self.modes.clear();
        self.episode = episode;
        self.step = 0;
    }

    /// Estimates `psi`, `J` and `u` at `state` and `time` without changing the warm start.
    pub fn estimate(&self, state: &PlantState, time: f64) -> Result<StepOutcome> {
        Ok(self.sample(state, time, false)?.0)
    }

    /// One receding-horizon control step: returns the control for `state` at `time` and
    /// shifts the warm start for the next step.
    ///
    /// When every rollout following a drifted proposal dies, the warm start is what led them
    /// all into a killing set (typically a plan that pushes into an obstacle): following it
    /// open loop would kill the plant too. The step then draws its rollouts again from the
    /// uncontrolled diffusion, whose estimate is the paper's and needs no warm start, and
    /// drops the old plan where those rollouts say nothing.
    pub fn step(&mut self, state: &PlantState, time: f64) -> Result<StepOutcome> {
        let (outcome, plan) = self.sample(state, time, true)?;
        let m = self.problem.channels();
        let updated =
            estimator::control_sequence(&outcome.rollouts, m, &plan, self.settings.window);
        self.plan = updated[m.min(updated.len())..].to_vec();
        if let Some(l) = &outcome.laplace {
            self.modes = l
                .modes
                .iter()
                .map(|k| k.controls[m.min(k.controls.len())..].to_vec())
                .collect();
        }
        self.step += 1;
        Ok(outcome)
    }

    /// The warm start resized to `steps`.
    fn aligned_plan(&self, steps: usize) -> Vec<f64> {
        let mut plan = self.plan.clone();
        plan.resize(steps * self.problem.channels(), 0.0);
        plan
    }

    /// The rollout streams' key of the current step.
    fn stream_key(&self) -> StreamKey {
        StreamKey {
            seed: self.settings.seed,
            purpose: Purpose::Rollout,
            episode: self.episode,
            step: self.step,
            index: 0,
        }
    }

    /// The deterministic control: the best mode, warm-started from the last one when it still
    /// survives, else searched afresh. Its action is reported as `J` (the `lambda -> 0` limit).
    fn deterministic(&self, state: &PlantState, steps: usize) -> Result<StepOutcome> {
        let m = self.problem.channels();
        let settings = &self.settings.laplace;
        let warm = self
            .modes
            .first()
            .and_then(|w| laplace::refine_warm(&self.problem, state, steps, w, settings));
        let l = match warm {
            Some(mode) => Laplace {
                cost_to_go: mode.action,
                modes: vec![mode],
            },
            None => {
                let key = self.stream_key();
                let mut l = laplace::laplace(&self.problem, state, steps, &[], settings, key);
                l.modes.truncate(1);
                l
            }
        };
        let lambda = self.problem.noise.lambda();
        let (control, action) = match l.modes.first() {
            Some(mode) => (mode.controls[..m].to_vec(), mode.action),
            None => (vec![0.0; m], f64::INFINITY),
        };
        let alive = action.is_finite();
        let estimate = Estimate {
            log_psi: -action / lambda,
            cost_to_go: action,
            control,
            control_std_error: vec![0.0; m],
            ess: 0.0,
            alive_fraction: if alive { 1.0 } else { 0.0 },
            std_error: 0.0,
            samples: 0,
        };
        Ok(StepOutcome {
            estimate,
            rollouts: Vec::new(),
            rollout_steps: steps,
            all_dead: !alive,
            fallback: false,
            laplace: Some(l),
        })
    }

    /// Samples rollouts from `state`; returns the outcome and the warm start it used. With
    /// `whole_sequence` every rollout keeps all its inputs (for the plan update), else only
    /// the control window's.
    fn sample(
        &self,
        state: &PlantState,
        time: f64,
        whole_sequence: bool,
    ) -> Result<(StepOutcome, Vec<f64>)> {
        self.problem.check_state(state)?;
        let steps = self.problem.rollout_steps(time, self.settings.horizon)?;
        if self.settings.deterministic {
            return Ok((self.deterministic(state, steps)?, self.aligned_plan(steps)));
        }
        let kept_inputs = if whole_sequence {
            steps
        } else {
            self.settings.window
        };
        let m = self.problem.channels();
        let plan = self.aligned_plan(steps);
        let key = self.stream_key();
        let mut laplace = None;
        let proposal = match self.settings.sampler {
            SamplerKind::Naive => Proposal::naive(),
            SamplerKind::Nominal => Proposal::nominal(plan.clone()),
            SamplerKind::Laplace => {
                let l = laplace::laplace(
                    &self.problem,
                    state,
                    steps,
                    &self.modes,
                    &self.settings.laplace,
                    key,
                );
                let proposal = if l.modes.is_empty() {
                    Proposal::nominal(plan.clone())
                } else {
                    Proposal::laplace(&self.problem, &l)
                };
                laplace = Some(l);
                proposal
            }
        };
        let request = RolloutRequest {
            start: state,
            steps,
            proposal: &proposal,
            samples: self.settings.samples,
            key,
            kept_inputs,
            keep_paths: self.settings.keep_paths,
        };
        let lambda = self.problem.noise.lambda();
        let window = self.settings.window;
        let mut rollouts = rollout::sample(&self.problem, &request);
        let mut estimate = estimator::estimate(&rollouts, lambda, &plan[..m], window);
        let mut plan = plan;
        let fallback = !estimate.cost_to_go.is_finite() && !proposal.is_naive();
        if fallback {
            let naive = Proposal::naive();
            let again = RolloutRequest {
                proposal: &naive,
                key: StreamKey {
                    purpose: Purpose::Fallback,
                    ..key
                },
                ..request
            };
            let retried = rollout::sample(&self.problem, &again);
            let retried_estimate = estimator::estimate(&retried, lambda, &plan[..m], window);
            if retried_estimate.cost_to_go.is_finite() {
                plan.fill(0.0);
                rollouts = retried;
                estimate = retried_estimate;
            }
        }
        let all_dead = !estimate.cost_to_go.is_finite();
        let outcome = StepOutcome {
            estimate,
            rollouts,
            rollout_steps: steps,
            all_dead,
            fallback,
            laplace,
        };
        Ok((outcome, plan))
    }
}
