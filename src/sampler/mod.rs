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

pub use adaptive::{Adaptive, AdaptiveSettings};
pub use deterministic::Deterministic;
pub use exact::ExactSlit;
pub use guided::Guided;
pub use nominal::Nominal;

use crate::controller::{Settings, StepOutcome};
use crate::error::{Error, Result};
use crate::estimator::{self, Estimate};
use crate::laplace::Laplace;
use crate::lqr::{self, Feedback};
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

    /// Draws the settings' number of rollouts from `proposal` with `key` and combines them;
    /// `fallback` is the control reported if every rollout dies.
    pub fn draw(
        &self,
        proposal: &Proposal,
        key: StreamKey,
        keep_states: bool,
        fallback: &[f64],
    ) -> (Vec<Rollout>, Estimate) {
        self.draw_of(self.settings.samples, proposal, key, keep_states, fallback)
    }

    /// The settings' number of rollouts, or as many of them as fit in the time left of a
    /// step with a deadline.
    pub fn affordable_samples(&self) -> usize {
        let budget = &self.budget;
        budget.samples_within(self.settings.samples, self.steps, budget.left_ms())
    }

    /// [`StepContext::draw`] of `samples` rollouts.
    pub fn draw_of(
        &self,
        samples: usize,
        proposal: &Proposal,
        key: StreamKey,
        keep_states: bool,
        fallback: &[f64],
    ) -> (Vec<Rollout>, Estimate) {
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
            noise_free: false,
        };
        let rollouts = rollout::sample(self.problem, &request);
        self.meter.count(samples * self.steps, started);
        let estimate = estimator::estimate(
            &rollouts,
            self.problem.noise.lambda(),
            fallback,
            self.window,
        );
        (rollouts, estimate)
    }

    /// Draws from `proposal`; when every rollout of a drifted proposal dies, the proposal is
    /// what led them all into a killing set (typically a plan pressing against an obstacle),
    /// and following it would kill the plant too: the rollouts are drawn again from the
    /// uncontrolled diffusion, whose estimate is the paper's and needs no warm start. `plan`
    /// is the warm start (its first control is the fallback when everything dies).
    pub fn draw_with_fallback(&self, proposal: Proposal, plan: &[f64]) -> StepOutcome {
        let m = self.problem.channels();
        let samples = self.affordable_samples();
        let (mut rollouts, mut estimate) =
            self.draw_of(samples, &proposal, self.key, false, &plan[..m]);
        let mut proposal = proposal;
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
            let (retried, retried_estimate) = self.draw_of(samples, &naive, key, false, &plan[..m]);
            if retried_estimate.cost_to_go.is_finite() {
                rollouts = retried;
                estimate = retried_estimate;
                proposal = naive;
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
            draws: 1 + fallback as usize,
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

/// `plan` resized to `steps` steps of `m` channels (zeros past its end).
pub(crate) fn aligned(plan: &[f64], steps: usize, m: usize) -> Vec<f64> {
    let mut p = plan.to_vec();
    p.resize(steps * m, 0.0);
    p
}

/// One drift sequence (`steps x channels`, row-major) and its share of the samples.
#[derive(Clone, Debug)]
pub struct Component {
    /// Drift `ubar` per step and channel.
    pub drift: Vec<f64>,
    /// Fraction of the rollouts that follow this drift (normalised by [`Proposal::mixture`]).
    pub share: f64,
    /// Optional state feedback around a reference path: the drift becomes
    /// `ubar_k - K_k (x - x_k)`.
    pub feedback: Option<Feedback>,
    /// The noise of its rollouts is `N(0, c nu/dt)` with `c = noise_scale >= 1` (1: the
    /// plant's own). A wider proposal explores; the weights carry the exact Gaussian ratio.
    pub noise_scale: f64,
    /// Optional per-step shaping of the noise (a covariance other than `nu/dt`, e.g. the
    /// discrete-time optimal one of a linear-quadratic expansion); needs `noise_scale = 1`.
    pub shaping: Option<NoiseShaping>,
}

/// A per-step linear map of the plant's noise: rollouts draw `eps_k = T_k eps0_k`, covariance
/// `Sigma_k = T_k (nu/dt) T_k^T`, and are weighed with the exact Gaussian density ratio. Past
/// its last step the noise is the plant's own.
#[derive(Clone, Debug)]
pub struct NoiseShaping {
    m: usize,
    /// `T_k`, `steps x m x m` row-major.
    transform: Vec<f64>,
    /// `Sigma_k^-1`, `steps x m x m` row-major.
    precision: Vec<f64>,
    /// `log |det T_k|`.
    log_det: Vec<f64>,
}

impl NoiseShaping {
    /// The shaping whose step-`k` covariance is `covariances[k]` (`m x m`, symmetric positive
    /// definite) for the plant noise `nu/dt`; `None` if one is not positive definite.
    pub fn from_covariances(
        nu: &nalgebra::DMatrix<f64>,
        dt: f64,
        covariances: &[nalgebra::DMatrix<f64>],
    ) -> Option<Self> {
        let m = nu.nrows();
        let base = (nu / dt).cholesky()?.l();
        let base_inv = base.clone().try_inverse()?;
        let mut transform = Vec::with_capacity(covariances.len() * m * m);
        let mut precision = Vec::with_capacity(covariances.len() * m * m);
        let mut log_det = Vec::with_capacity(covariances.len());
        for sigma in covariances {
            let chol = sigma.clone().cholesky()?;
            let t = chol.l() * &base_inv;
            let p = chol.inverse();
            for i in 0..m {
                for j in 0..m {
                    transform.push(t[(i, j)]);
                    precision.push(p[(i, j)]);
                }
            }
            log_det.push(t.determinant().abs().ln());
        }
        Some(Self {
            m,
            transform,
            precision,
            log_det,
        })
    }

    /// Maps the plant's noise of step `k` in place.
    #[inline]
    pub fn transform(&self, k: usize, eps: &mut [f64]) {
        let m = self.m;
        if (k + 1) * m * m > self.transform.len() {
            return;
        }
        let t = &self.transform[k * m * m..(k + 1) * m * m];
        let mut out = [0.0; crate::noise::MAX_CHANNELS];
        for i in 0..m {
            out[i] = (0..m).map(|j| t[i * m + j] * eps[j]).sum();
        }
        eps.copy_from_slice(&out[..m]);
    }

    /// `Sigma_k^-1` and `log |det T_k|` of step `k`; `None` past the last step.
    #[inline]
    pub fn at(&self, k: usize) -> Option<(&[f64], f64)> {
        let m = self.m;
        self.log_det
            .get(k)
            .map(|d| (&self.precision[k * m * m..(k + 1) * m * m], *d))
    }

    /// The shaping `steps` steps later.
    pub fn shifted(&self, steps: usize) -> Self {
        let mm = steps * self.m * self.m;
        Self {
            m: self.m,
            transform: self.transform.get(mm..).unwrap_or_default().to_vec(),
            precision: self.precision.get(mm..).unwrap_or_default().to_vec(),
            log_det: self.log_det.get(steps..).unwrap_or_default().to_vec(),
        }
    }
}

impl Component {
    /// An open-loop drift with the plant's own noise.
    pub fn open_loop(drift: Vec<f64>, share: f64) -> Self {
        Self {
            drift,
            share,
            feedback: None,
            noise_scale: 1.0,
            shaping: None,
        }
    }
}

/// A mixture of drifts. An empty mixture is the uncontrolled diffusion.
#[derive(Clone, Debug, Default)]
pub struct Proposal {
    components: Vec<Component>,
}

impl Proposal {
    /// The uncontrolled diffusion.
    pub fn naive() -> Self {
        Self::default()
    }

    /// A single drift sequence (`steps x channels`).
    pub fn nominal(drift: Vec<f64>) -> Self {
        if drift.iter().all(|u| *u == 0.0) {
            return Self::naive();
        }
        Self {
            components: vec![Component::open_loop(drift, 1.0)],
        }
    }

    /// A mixture; shares are normalised. Components with zero share are dropped.
    pub fn mixture(components: Vec<Component>) -> Result<Self> {
        let total: f64 = components.iter().map(|c| c.share).sum();
        if !(total.is_finite() && total > 0.0) || components.iter().any(|c| c.share < 0.0) {
            return Err(Error::input(
                "mixture shares must be non-negative with a positive sum",
            ));
        }
        if components
            .iter()
            .any(|c| !(c.noise_scale.is_finite() && c.noise_scale >= 1.0))
        {
            return Err(Error::input("a component's noise scale must be at least 1"));
        }
        if components
            .iter()
            .any(|c| c.shaping.is_some() && c.noise_scale != 1.0)
        {
            return Err(Error::input(
                "a component with shaped noise cannot also widen it",
            ));
        }
        let components = components
            .into_iter()
            .filter(|c| c.share > 0.0)
            .map(|c| Component {
                share: c.share / total,
                ..c
            })
            .collect();
        Ok(Self { components })
    }

    /// One component per Laplace mode: the Gaussian of the mode's linear-quadratic expansion
    /// ([`lqr::linear_law`]), following the mode with the LQR feedback and drawing each step's
    /// noise with that law's covariance `lambda Q_uu^-1` (the plant's `nu/dt` narrowed where
    /// the costs ahead are sharp). With the plant's own `nu/dt` the weights of a 7-joint arm's
    /// 350 inputs collapsed (median ESS 11 of 200 on arm_reach, against 185 with it). Shares
    /// are proportional to the modes' Laplace weights `exp(-S/lambda)` but at least a
    /// twentieth of an equal share: the Laplace weights are off by the modes' fluctuation
    /// terms, and a mode that gets no samples cannot correct them. Any shares keep `psi`
    /// unbiased (balance heuristic; the exact Gaussian density ratio weighs the narrowed
    /// noise).
    pub fn laplace<P: Plant>(problem: &Problem<P>, laplace: &Laplace) -> Self {
        let modes = &laplace.modes;
        if modes.is_empty() {
            return Self::naive();
        }
        let lambda = problem.noise.lambda();
        let best = modes.iter().map(|m| m.action).fold(f64::INFINITY, f64::min);
        let weights: Vec<f64> = modes
            .iter()
            .map(|m| (-(m.action - best) / lambda).exp())
            .collect();
        let total: f64 = weights.iter().sum();
        let floor = 0.05 / modes.len() as f64;
        let components = modes
            .iter()
            .zip(&weights)
            .map(|(mode, w)| {
                let law = lqr::linear_law(problem, &mode.states, &mode.controls, None);
                Component {
                    drift: mode.controls.clone(),
                    share: (w / total).max(floor),
                    feedback: Some(law.feedback),
                    noise_scale: 1.0,
                    shaping: NoiseShaping::from_covariances(
                        problem.noise.nu(),
                        problem.dt,
                        &law.covariance,
                    ),
                }
            })
            .collect();
        Self::mixture(components).expect("positive shares")
    }

    /// Whether any component feeds back on the state (then drifts are per rollout).
    pub fn has_feedback(&self) -> bool {
        self.components.iter().any(|c| c.feedback.is_some())
    }

    /// The mixture's components, with normalised shares.
    pub fn components(&self) -> &[Component] {
        &self.components
    }

    /// No components: the uncontrolled diffusion.
    pub fn is_naive(&self) -> bool {
        self.components.is_empty()
    }

    /// Which component rollout `index` of `samples` follows: contiguous blocks sized by share,
    /// so the allocation is deterministic (stratified) and the balance heuristic applies.
    pub fn component_of(&self, index: usize, samples: usize) -> Option<usize> {
        if self.components.is_empty() {
            return None;
        }
        let position = (index as f64 + 0.5) / samples as f64;
        let mut acc = 0.0;
        for (j, c) in self.components.iter().enumerate() {
            acc += c.share;
            if position < acc {
                return Some(j);
            }
        }
        Some(self.components.len() - 1)
    }

    /// How many of `samples` rollouts follow each component (see [`Proposal::component_of`]).
    pub fn counts(&self, samples: usize) -> Vec<usize> {
        let mut counts = vec![0; self.components.len()];
        for i in 0..samples {
            if let Some(j) = self.component_of(i, samples) {
                counts[j] += 1;
            }
        }
        counts
    }

    /// The drift of component `j` at `step` for a rollout in `state`.
    #[inline]
    pub fn drift_at(&self, j: usize, step: usize, state: &PlantState, out: &mut [f64]) {
        self.drift(j, step, out.len(), out);
        if let Some(f) = &self.components[j].feedback {
            f.correct(step, state, out);
        }
    }

    /// The open-loop drift of component `j` at `step` (zero past the end of its sequence).
    #[inline]
    pub fn drift(&self, j: usize, step: usize, channels: usize, out: &mut [f64]) {
        let d = &self.components[j].drift;
        let at = step * channels;
        if at + channels <= d.len() {
            out[..channels].copy_from_slice(&d[at..at + channels]);
        } else {
            out[..channels].fill(0.0);
        }
    }
}
