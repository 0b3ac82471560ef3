//! Closed-loop episodes: the true plant (a Rapier world of its own, with its own seeded noise)
//! driven by the controller from `t = 0` to `t_f`.

use crate::controller::{Controller, StepOutcome};
use crate::engine::{At, Fate};
use crate::error::Result;
use crate::math::median;
use crate::plant::{Plant, PlantState, RolloutBatch, Transition};
use crate::rng::{Purpose, StreamKey};
use crate::rollout::running_rate;
use parry3d::math::Pose;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// What happened in one episode. It is read back from a sharded run's partial results, with
/// the per-step series its JSON leaves out carried beside it ([`EpisodeSeries`]).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EpisodeReport {
    /// The plant never touched a killing set.
    pub survived: bool,
    /// Total cost `control_cost + running_cost + terminal_cost`; `inf` if killed.
    #[serde(
        serialize_with = "crate::report::finite_or_string",
        deserialize_with = "crate::report::number_or_name"
    )]
    pub cost: f64,
    /// `sum 1/2 u^T R u dt` over the executed controls.
    pub control_cost: f64,
    /// `sum V dt` along the executed path (potentials and running costs).
    pub running_cost: f64,
    /// `phi` at the final state (`inf` if killed).
    #[serde(
        serialize_with = "crate::report::finite_or_string",
        deserialize_with = "crate::report::number_or_name"
    )]
    pub terminal_cost: f64,
    /// Control steps executed.
    pub steps: usize,
    /// Control steps in which every rollout died (the warm start was applied).
    pub dead_steps: usize,
    /// Control steps in which every rollout of the proposal died and the rollouts were drawn
    /// again from the uncontrolled diffusion (dead steps included if those died too).
    pub fallback_steps: usize,
    /// Control steps whose control was beyond a drive's limit and was clipped there
    /// ([`crate::plant::Plant::input_limits`]).
    pub saturated_steps: usize,
    /// Wall times of the control steps (median, p90, p99, max, ms) and the steps that took
    /// longer than the controller's deadline.
    #[serde(flatten)]
    pub step_times: crate::timing::StepTimes,
    /// Median over control steps of the estimate's effective sample size.
    pub median_ess: f64,
    /// Median over control steps of the estimate's effective sample size as a fraction of
    /// the rollouts it weighs: an estimate that pools several draws (the adaptive sampler's)
    /// counts every rollout pooled, a draw sized to a deadline its own.
    pub median_ess_fraction: f64,
    /// Control steps whose estimate had an effective sample size below
    /// [`crate::estimator::RELIABLE_ESS`] or a weight tail heavier than
    /// [`crate::pareto::reliable_k`] allows at its number of rollouts (its error bars mean
    /// little); steps where every rollout died are among them.
    pub unreliable_steps: usize,
    /// Control steps with surviving, weighed rollouts whose weights' tail shape exceeded
    /// [`crate::pareto::reliable_k`] of their number (counted among `unreliable_steps`; not
    /// the all-dead or unestimated ones).
    pub heavy_tailed_steps: usize,
    /// Median over control steps of the weights' tail shape ([`crate::pareto::pareto_k`]).
    #[serde(
        serialize_with = "crate::report::finite_or_string",
        deserialize_with = "crate::report::number_or_name"
    )]
    pub median_pareto_k: f64,
    /// Each control step's weight tail shape (`"inf"` where fewer than five rollouts
    /// survived).
    #[serde(
        serialize_with = "crate::report::finite_or_string_vec",
        deserialize_with = "crate::report::number_or_name_vec"
    )]
    pub pareto_k: Vec<f64>,
    /// Mean number of draws of rollouts per control step (the adaptive sampler's iterations).
    pub mean_draws: f64,
    /// Wall ms of the pre-start plan before the first step (0 when it is turned off).
    pub warmup_ms: f64,
    /// Under `realtime`: controls that came later than the step they were computed for (the
    /// plant held the previous control meanwhile), and the plant steps it held them.
    pub late_controls: usize,
    /// See `late_controls`.
    pub held_steps: usize,
    /// Under `realtime`: control steps in which a draw was still running when the time for
    /// draws ran out, and was abandoned whole (the estimate is the draws' before it).
    pub abandoned_steps: usize,
    /// Among `abandoned_steps`, those in which no draw had finished: no estimate, the warm
    /// start's control was applied.
    pub unestimated_steps: usize,
    /// Rollouts whose state or cost stopped being finite, over all control steps.
    pub diverged_rollouts: usize,
    /// Largest `|v_i| / limit_i` over the episode's states, for the coordinates with a speed
    /// limit (an arm's URDF `<limit velocity>`); absent when none has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub peak_speed_fraction: Option<f64>,
    /// Largest `|input_i| / limit_i` over the inputs asked of the plant's drive (control plus
    /// the plant's noise, before the drive saturates them), for the channels with a drive
    /// limit (`Plant::input_limits`: an arm's URDF effort or velocity limit, a point mass's
    /// `max_force` or `max_speed`); absent when none has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub peak_effort_fraction: Option<f64>,
    /// As `peak_effort_fraction`, of the controls alone (at most 1: the controller clips
    /// what it returns at the limits).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub peak_control_fraction: Option<f64>,
    /// Mean squared jerk of the coordinates along the executed path (`(Δ³q/dt³)²`, per step
    /// and coordinate; see [`crate::motion::mean_squared_jerk`]); absent below four states.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean_squared_jerk: Option<f64>,
    /// Effective sample size of each control step.
    #[serde(skip)]
    pub ess: Vec<f64>,
    /// Each control step's effective sample size over the rollouts its estimate weighs.
    #[serde(skip)]
    pub ess_fraction: Vec<f64>,
    /// Wall time of each control step, milliseconds.
    #[serde(skip)]
    pub step_ms: Vec<f64>,
    /// The plant's state after each step, the start included.
    #[serde(skip)]
    pub states: Vec<PlantState>,
    /// The executed controls.
    #[serde(skip)]
    pub controls: Vec<Vec<f64>>,
    /// Where the episode started, when its start was drawn (a scenario's `ring` starts).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<Vec<f64>>,
    /// What killed the plant, if something did.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub death: Option<String>,
    /// With a reach cost: the distance from its frame to the target at the end, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reach_error: Option<f64>,
    /// With a reach cost that sets an orientation: the angle from its frame's rotation to the
    /// target rotation at the end, rad.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub orientation_error: Option<f64>,
    /// With an `object` cost: the object's final planar distance to its target, m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub object_error: Option<f64>,
    /// With an `object` cost: the time from which the object stayed within
    /// [`OBJECT_SETTLED`] of its target to the episode's end, s (`null` if it ended
    /// farther). An object that arrived and was pushed away again has settled only when it
    /// came back for good.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "crate::report::present_option"
    )]
    pub object_settle_time: Option<Option<f64>>,
    /// Where the rollouts step a model of the true plant ([`Plant::simulator`]): how far the
    /// model's step parts from the simulator's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model_mismatch: Option<ModelMismatch>,
    /// Each step's deviation behind `model_mismatch`, m (empty without a simulator).
    #[serde(skip)]
    pub model_deviations: Vec<f64>,
    /// Each step's velocity deviation behind `model_mismatch` (empty without a simulator).
    #[serde(skip)]
    pub model_velocity_deviations: Vec<f64>,
}

/// An episode's report with the per-step series its JSON leaves out: everything a summary or
/// a comparison of episodes reads, as a sharded run's partial result carries it.
#[derive(Debug, Serialize, Deserialize)]
pub struct EpisodeRecord {
    /// The report, as `run --json` prints it.
    pub report: EpisodeReport,
    /// Its per-step series.
    pub series: EpisodeSeries,
}

/// The per-step series of an [`EpisodeReport`] (its fields of the same names).
#[derive(Debug, Default, Serialize, Deserialize)]
pub struct EpisodeSeries {
    #[serde(
        serialize_with = "crate::report::finite_or_string_vec",
        deserialize_with = "crate::report::number_or_name_vec"
    )]
    ess: Vec<f64>,
    #[serde(
        serialize_with = "crate::report::finite_or_string_vec",
        deserialize_with = "crate::report::number_or_name_vec"
    )]
    ess_fraction: Vec<f64>,
    #[serde(
        serialize_with = "crate::report::finite_or_string_vec",
        deserialize_with = "crate::report::number_or_name_vec"
    )]
    step_ms: Vec<f64>,
    states: Vec<PlantState>,
    #[serde(
        serialize_with = "crate::report::finite_or_string_rows",
        deserialize_with = "crate::report::number_or_name_rows"
    )]
    controls: Vec<Vec<f64>>,
    #[serde(
        serialize_with = "crate::report::finite_or_string_vec",
        deserialize_with = "crate::report::number_or_name_vec"
    )]
    model_deviations: Vec<f64>,
    #[serde(
        default,
        serialize_with = "crate::report::finite_or_string_vec",
        deserialize_with = "crate::report::number_or_name_vec"
    )]
    model_velocity_deviations: Vec<f64>,
}

impl From<EpisodeReport> for EpisodeRecord {
    fn from(mut r: EpisodeReport) -> Self {
        let series = EpisodeSeries {
            ess: std::mem::take(&mut r.ess),
            ess_fraction: std::mem::take(&mut r.ess_fraction),
            step_ms: std::mem::take(&mut r.step_ms),
            states: std::mem::take(&mut r.states),
            controls: std::mem::take(&mut r.controls),
            model_deviations: std::mem::take(&mut r.model_deviations),
            model_velocity_deviations: std::mem::take(&mut r.model_velocity_deviations),
        };
        Self { report: r, series }
    }
}

impl From<EpisodeRecord> for EpisodeReport {
    fn from(EpisodeRecord { mut report, series }: EpisodeRecord) -> Self {
        report.ess = series.ess;
        report.ess_fraction = series.ess_fraction;
        report.step_ms = series.step_ms;
        report.states = series.states;
        report.controls = series.controls;
        report.model_deviations = series.model_deviations;
        report.model_velocity_deviations = series.model_velocity_deviations;
        report
    }
}

/// How far the rollouts' model of the plant parts from the simulator the episode's true plant
/// steps: from each true state, with the input the true plant received (control and noise),
/// the distance between the traced point (an arm's tool) after the model's step and after the
/// simulator's, over the episode's steps.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ModelMismatch {
    /// What the true plant steps (e.g. `"rapier"`: Rapier's multibody pipeline).
    pub simulator: std::borrow::Cow<'static, str>,
    /// Median over the steps, m.
    pub median_m: f64,
    /// 99th percentile over the steps, m.
    pub p99_m: f64,
    /// Largest, m.
    pub max_m: f64,
    /// The same for the velocities after the step: the norm of the difference of the
    /// model's and the simulator's `v` (the state's units: rad/s for revolute joints). A
    /// step's position deviation is only `dt` times its velocity deviation, which the
    /// steps after it carry on.
    #[serde(default)]
    pub velocity_median: f64,
    /// 99th percentile of the velocity deviations.
    #[serde(default)]
    pub velocity_p99: f64,
    /// Largest velocity deviation.
    #[serde(default)]
    pub velocity_max: f64,
}

impl ModelMismatch {
    /// The statistics of per-step deviations of the traced point (m) and of the velocities
    /// (those that are not finite are left out), `None` without any.
    pub fn of(
        simulator: impl Into<std::borrow::Cow<'static, str>>,
        deviations: &[f64],
        velocity_deviations: &[f64],
    ) -> Option<Self> {
        let (position, velocity) = (spread(deviations)?, spread(velocity_deviations));
        let velocity = velocity.unwrap_or([f64::NAN; 3]);
        Some(Self {
            simulator: simulator.into(),
            median_m: position[0],
            p99_m: position[1],
            max_m: position[2],
            velocity_median: velocity[0],
            velocity_p99: velocity[1],
            velocity_max: velocity[2],
        })
    }
}

/// Median, 99th percentile and largest of the finite values, `None` without any.
fn spread(values: &[f64]) -> Option<[f64; 3]> {
    let mut finite: Vec<f64> = values.iter().copied().filter(|d| d.is_finite()).collect();
    finite.sort_by(f64::total_cmp);
    let last = *finite.last()?;
    Some([
        median(&finite),
        crate::timing::quantile(&finite, 0.99),
        last,
    ])
}

/// The rollouts' model beside an episode's simulator: one replica that repeats each true step.
struct ModelCheck<B> {
    simulator: &'static str,
    world: B,
    /// The true state the step starts from, and the input it received.
    from: PlantState,
    input: Vec<f64>,
    poses: Vec<Pose>,
    /// The model's state after its step.
    after: PlantState,
    /// Each step's deviation of the traced point, m, and of the velocities.
    deviations: Vec<f64>,
    velocity_deviations: Vec<f64>,
}

impl<B: RolloutBatch> ModelCheck<B> {
    /// The model's step from the true step's start, against where the simulator took it
    /// (its traced point at `simulated`, its state `state`).
    fn repeat(&mut self, simulated: [f32; 3], state: &PlantState) {
        self.world.restore(0, &self.from);
        self.world.apply(0, &self.input);
        self.world.step();
        self.world.probe_poses(0, &mut self.poses);
        self.world.read(0, &mut self.after);
        let modelled = self.world.trace_point(0, &self.poses);
        let d = (0..3)
            .map(|i| (modelled[i] as f64 - simulated[i] as f64).powi(2))
            .sum::<f64>()
            .sqrt();
        self.deviations.push(d);
        let dv = self
            .after
            .v
            .iter()
            .zip(&state.v)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            .sqrt();
        self.velocity_deviations.push(dv);
    }
}

/// The first step from which every state is `within` to the end; `None` when the last one
/// is not (or there is none).
fn settle_step(within: &[bool]) -> Option<usize> {
    if !*within.last()? {
        return None;
    }
    Some(within.iter().rposition(|w| !w).map_or(0, |k| k + 1))
}

/// The distance to its target (m) within which an object counts as placed, for
/// [`EpisodeReport::object_settle_time`].
pub const OBJECT_SETTLED: f64 = 0.05;

/// What an observer sees of one control step of an episode.
pub struct StepView<'a> {
    /// Control step index (0-based).
    pub step: usize,
    /// Time of the step's state, seconds.
    pub time: f64,
    /// The true plant's state the control was computed for.
    pub state: &'a PlantState,
    /// World poses of the plant's probes at that state, read from the true plant's Rapier world.
    pub probe_poses: &'a [Pose],
    /// World poses of the plant's links at that state (see [`Plant::link_count`]); empty
    /// for a plant without links.
    pub link_poses: &'a [Pose],
    /// The point whose path is drawn (an arm's tool, a point mass's centre).
    pub trace: [f32; 3],
    /// What the controller computed.
    pub outcome: &'a StepOutcome,
    /// Cost accumulated so far: control and running costs up to and including this step.
    pub cost_so_far: f64,
}

/// Watches an episode as it runs (the recorder is one).
pub trait EpisodeObserver {
    /// After every control step, before the true plant moves.
    fn step(&mut self, view: &StepView) -> Result<()>;
    /// Once at the end, with the final state and the report.
    fn finish(&mut self, end: &EpisodeEnd, report: &EpisodeReport) -> Result<()>;
}

/// What an observer sees of the final state, one step after the last control.
pub struct EpisodeEnd<'a> {
    /// The true plant's final state.
    pub state: &'a PlantState,
    /// World poses of the plant's probes there.
    pub probe_poses: &'a [Pose],
    /// World poses of the plant's links there.
    pub link_poses: &'a [Pose],
    /// The point whose path is drawn.
    pub trace: [f32; 3],
}

/// The true plant of an episode, as the replica engine drives it: each step's input is the
/// controller's control for the plant's state plus the plant's own noise.
struct TruePlant<'a, 'o, P: Plant> {
    controller: &'a mut Controller<P>,
    observer: Option<&'o mut dyn EpisodeObserver>,
    rng: rand_chacha::ChaCha8Rng,
    report: EpisodeReport,
    eps: Vec<f64>,
    input_limits: Vec<Option<f64>>,
    links: Vec<Pose>,
    /// The probes' poses at the plant's current state.
    poses: Vec<Pose>,
    /// A control step failed: the episode stops with it.
    error: Option<crate::error::Error>,
    /// Under `realtime`: when the episode's plant started (its step `k` is due at
    /// `k dt` after it).
    clock: Option<Instant>,
    /// Under `realtime`: the control that was late, and the plant steps left before it
    /// applies (the last applied control is held until then).
    late: Option<(Vec<f64>, usize)>,
    /// Where the true plant is a simulator the rollouts only model: the model's steps.
    check: Option<ModelCheck<P::Batch>>,
}

impl<P: Plant> TruePlant<'_, '_, P> {
    /// Applies control `u` (plus the plant's noise) for one step from `state`.
    fn apply(&mut self, at: &At<P::Batch>, u: &[f64], input: &mut [f64]) {
        let problem = self.controller.problem();
        let dt = problem.dt;
        let report = &mut self.report;
        report.control_cost += problem.noise.control_cost_rate(u) * dt;
        report.running_cost += running_rate(problem, at) * dt;
        problem.noise.sample_plant(&mut self.rng, dt, &mut self.eps);
        for ((x, u), e) in input.iter_mut().zip(u).zip(&self.eps) {
            *x = u + e;
        }
        let largest = |so_far: Option<f64>, of: &[f64]| {
            crate::motion::peak_fraction([of], &self.input_limits)
                .map(|peak| so_far.unwrap_or(0.0).max(peak))
                .or(so_far)
        };
        report.peak_effort_fraction = largest(report.peak_effort_fraction, input);
        report.peak_control_fraction = largest(report.peak_control_fraction, u);
        report.controls.push(u.to_vec());
    }

    /// The control applied last (held while a late one is computed).
    fn held(&self) -> Vec<f64> {
        self.report.controls.last().cloned().unwrap_or_default()
    }
}

impl<P: Plant> crate::engine::Driver<P> for TruePlant<'_, '_, P> {
    fn problem(&self) -> &crate::problem::Problem<P> {
        self.controller.problem()
    }

    /// The plant dies on an obstacle as it is; its rollouts keep the obstacles' clearances.
    fn dies(&self, step: &Transition) -> bool {
        self.controller.problem().touches(step)
    }

    fn started(&mut self, at: &At<P::Batch>, dead: bool) {
        self.poses.copy_from_slice(at.poses);
        if dead {
            let problem = self.controller.problem();
            let why = problem.contact_reason(&Transition::still(at.state, at.poses));
            self.report.survived = false;
            self.report.death = why.map(|why| format!("{why} at the start"));
        }
    }

    fn input(&mut self, at: &At<P::Batch>, input: &mut [f64]) -> bool {
        let (k, world, state, poses) = (at.step, at.world, at.state, at.poses);
        if let Some(check) = &mut self.check {
            check.from.clone_from(state);
        }
        let dt = self.controller.problem().dt;
        let time = k as f64 * dt;
        if let Some(start) = self.clock {
            // The plant's step k is due k dt after its start: wait for it.
            let due = start + std::time::Duration::from_secs_f64(time);
            std::thread::sleep(due.saturating_duration_since(Instant::now()));
        }
        if let Some((u, left)) = self.late.take() {
            let u = if left == 0 {
                u
            } else {
                self.late = Some((u, left - 1));
                self.report.held_steps += 1;
                self.held()
            };
            self.apply(at, &u, input);
            return true;
        }
        let clock = Instant::now();
        let outcome = match self.controller.step(state, time) {
            Ok(outcome) => outcome,
            Err(e) => {
                self.error = Some(e);
                return false;
            }
        };
        let took_ms = clock.elapsed().as_secs_f64() * 1e3;
        let report = &mut self.report;
        report.step_ms.push(took_ms);
        let u = outcome.estimate.control.clone();
        report.dead_steps += outcome.all_dead as usize;
        report.abandoned_steps += outcome.abandoned as usize;
        let unestimated = outcome.abandoned && outcome.draws == 0;
        report.unestimated_steps += unestimated as usize;
        report.fallback_steps += outcome.fallback as usize;
        report.saturated_steps += outcome.saturated as usize;
        report.ess.push(outcome.estimate.ess);
        let weighed = outcome.estimate.samples.max(1) as f64;
        report.ess_fraction.push(outcome.estimate.ess / weighed);
        report.unreliable_steps += !outcome.estimate.reliable as usize;
        report.pareto_k.push(outcome.estimate.pareto_k);
        // Heavy-tailed: weighed, some rollout alive, and a tail too heavy for the draw's size
        // (an all-dead or unestimated step has no tail, and is counted as what it is).
        report.heavy_tailed_steps += (!(outcome.all_dead || unestimated)
            && outcome.estimate.pareto_k > crate::pareto::reliable_k(outcome.estimate.samples))
            as usize;
        report.mean_draws += outcome.draws as f64;
        report.diverged_rollouts += outcome.estimate.diverged;
        // A control that took longer than a step comes late: the plant holds the last one
        // for the steps that passed meanwhile, and the controller's warm start moves on.
        let late_steps = if self.clock.is_some() {
            ((took_ms / (1e3 * dt)).ceil() as usize).saturating_sub(1)
        } else {
            0
        };
        if late_steps > 0 && !self.report.controls.is_empty() {
            self.report.late_controls += 1;
            self.report.held_steps += 1;
            self.controller.skip(late_steps);
            let held = self.held();
            self.apply(at, &held, input);
            self.late = Some((u, late_steps - 1));
        } else {
            self.apply(at, &u, input);
        }
        let report = &self.report;
        if let Some(obs) = self.observer.as_deref_mut() {
            world.link_poses(0, &mut self.links);
            let view = StepView {
                step: k,
                time,
                state,
                probe_poses: poses,
                link_poses: &self.links,
                trace: world.trace_point(0, poses),
                outcome: &outcome,
                cost_so_far: report.control_cost + report.running_cost,
            };
            if let Err(e) = obs.step(&view) {
                self.error = Some(e);
                return false;
            }
        }
        true
    }

    fn applied(&mut self, _slot: usize, _step: usize, input: &[f64]) {
        if let Some(check) = &mut self.check {
            check.input.clear();
            check.input.extend_from_slice(input);
            // What the drives deliver, as the engine gives the true plant.
            crate::plant::saturate(&mut check.input, &self.input_limits);
        }
    }

    fn stepped(&mut self, at: &At<P::Batch>, step: &Transition, fate: Fate) {
        let (k, state, to) = (at.step, at.state, at.poses);
        if self.error.is_some() {
            return;
        }
        if let Some(check) = &mut self.check
            && fate != Fate::Diverged
        {
            check.repeat(at.world.trace_point(0, to), state);
        }
        let report = &mut self.report;
        report.states.push(state.clone());
        report.steps += 1;
        self.poses.copy_from_slice(to);
        let death = match fate {
            Fate::Alive => return,
            Fate::Killed => self
                .controller
                .problem()
                .contact_reason(step)
                .unwrap_or_else(|| "it touched a killing set".to_string()),
            Fate::Diverged => "the input or the state left the range the plant computes in \
                               (the plant diverged)"
                .to_string(),
        };
        report.survived = false;
        report.death = Some(format!("{death} at step {k}"));
    }
}

/// Runs one episode from `start` at time 0. The plant noise is drawn from the stream
/// (seed, episode), independent of the rollouts' streams.
pub fn run_episode<P: Plant>(
    controller: &mut Controller<P>,
    start: &PlantState,
    episode: u64,
    observer: Option<&mut dyn EpisodeObserver>,
) -> Result<EpisodeReport> {
    let warmup_ms = controller.begin(episode, start)?;
    let problem = controller.problem();
    let dt = problem.dt;
    let m = problem.channels();
    let total_steps = problem.total_steps();
    // The true plant: the simulator where the rollouts step a model of it, checked against
    // the model step by step.
    let simulator = problem.plant.simulator();
    let mut plant = match &simulator {
        Some(s) => s.plant.batch(1, dt),
        None => problem.plant.batch(1, dt),
    };
    let check = simulator.as_ref().map(|s| ModelCheck {
        simulator: s.name,
        world: problem.plant.batch(1, dt),
        from: start.clone(),
        input: vec![0.0; m],
        poses: vec![Pose::IDENTITY; problem.plant.probes().len()],
        after: start.clone(),
        deviations: Vec::with_capacity(total_steps),
        velocity_deviations: Vec::with_capacity(total_steps),
    });
    let links = vec![Pose::IDENTITY; problem.plant.link_count()];
    let rng = StreamKey {
        seed: controller.settings().seed,
        purpose: Purpose::Plant,
        episode,
        step: 0,
        index: 0,
    }
    .rng();

    let report = EpisodeReport {
        survived: true,
        cost: f64::INFINITY,
        control_cost: 0.0,
        running_cost: 0.0,
        terminal_cost: f64::INFINITY,
        steps: 0,
        dead_steps: 0,
        fallback_steps: 0,
        saturated_steps: 0,
        step_times: crate::timing::StepTimes::default(),
        median_ess: 0.0,
        median_ess_fraction: 0.0,
        unreliable_steps: 0,
        heavy_tailed_steps: 0,
        median_pareto_k: 0.0,
        pareto_k: Vec::with_capacity(total_steps),
        mean_draws: 0.0,
        warmup_ms,
        late_controls: 0,
        held_steps: 0,
        abandoned_steps: 0,
        unestimated_steps: 0,
        diverged_rollouts: 0,
        peak_speed_fraction: None,
        peak_effort_fraction: None,
        peak_control_fraction: None,
        mean_squared_jerk: None,
        ess: Vec::with_capacity(total_steps),
        ess_fraction: Vec::with_capacity(total_steps),
        step_ms: Vec::with_capacity(total_steps),
        states: vec![start.clone()],
        controls: Vec::with_capacity(total_steps),
        reach_error: None,
        orientation_error: None,
        object_error: None,
        object_settle_time: None,
        model_mismatch: None,
        model_deviations: Vec::new(),
        model_velocity_deviations: Vec::new(),
        start: None,
        death: None,
    };
    let input_limits = problem.plant.input_limits().to_vec();
    let poses = vec![Pose::IDENTITY; problem.plant.probes().len()];
    let mut driver = TruePlant {
        controller,
        observer,
        rng,
        report,
        eps: vec![0.0; m],
        input_limits,
        links,
        poses,
        error: None,
        clock: None,
        late: None,
        check,
    };
    let starts = [crate::engine::Start {
        step: 0,
        state: start,
    }];
    driver.clock = driver.controller.settings().realtime.then(Instant::now);
    let ended = crate::engine::run(&mut plant, &starts, total_steps, true, &mut driver);
    let TruePlant {
        controller,
        observer,
        mut report,
        mut links,
        poses,
        error,
        check,
        ..
    } = driver;
    if let Some(e) = error {
        return Err(e);
    }
    let state = ended
        .states
        .into_iter()
        .next()
        .unwrap_or_else(|| start.clone());
    if report.survived {
        report.terminal_cost = controller.problem().terminal_cost(&plant, 0, &state);
        report.cost = report.control_cost + report.running_cost + report.terminal_cost;
    }
    report.step_times =
        crate::timing::StepTimes::of(&report.step_ms, controller.settings().deadline_ms(dt));
    report.peak_speed_fraction = crate::motion::peak_fraction(
        report.states.iter().map(|s| &s.v[..]),
        &controller.problem().plant.speed_limits(),
    );
    report.mean_squared_jerk = crate::motion::mean_squared_jerk(&report.states, dt);
    if let Some(c) = check {
        report.model_mismatch =
            ModelMismatch::of(c.simulator, &c.deviations, &c.velocity_deviations);
        report.model_deviations = c.deviations;
        report.model_velocity_deviations = c.velocity_deviations;
    }
    report.median_ess = median(&report.ess);
    report.median_ess_fraction = median(&report.ess_fraction);
    report.median_pareto_k = median(&report.pareto_k);
    if !report.step_ms.is_empty() {
        report.mean_draws /= report.step_ms.len() as f64;
    }
    if let Some(reach) = &controller.problem().costs.reach {
        let mut frames = vec![Pose::IDENTITY; controller.problem().plant.frame_count()];
        plant.frame_poses(0, &mut frames);
        // A diverged plant has no pose to measure from.
        report.reach_error = Some(reach.distance(&frames)).filter(|d| d.is_finite());
        report.orientation_error = reach.angle(&frames).filter(|a| a.is_finite());
    }
    if let Some(goal) = &controller.problem().costs.object_goal {
        let dt = controller.problem().dt;
        report.object_error = Some(goal.distance(&state)).filter(|d| d.is_finite());
        let within: Vec<bool> = report
            .states
            .iter()
            .map(|s| goal.distance(s) < OBJECT_SETTLED)
            .collect();
        report.object_settle_time = Some(settle_step(&within).map(|k| k as f64 * dt));
    }
    if let Some(obs) = observer {
        plant.link_poses(0, &mut links);
        let end = EpisodeEnd {
            state: &state,
            probe_poses: &poses,
            link_poses: &links,
            trace: plant.trace_point(0, &poses),
        };
        obs.finish(&end, &report)?;
    }
    Ok(report)
}

/// Mean control magnitude `|u|` over the executed steps before `until` (e.g. the first half
/// of an episode).
pub fn mean_control_magnitude(report: &EpisodeReport, until: usize) -> f64 {
    let steps: Vec<f64> = report
        .controls
        .iter()
        .take(until)
        .map(|u| u.iter().map(|c| c * c).sum::<f64>().sqrt())
        .collect();
    if steps.is_empty() {
        0.0
    } else {
        steps.iter().sum::<f64>() / steps.len() as f64
    }
}

/// Mean and standard error of the mean of a sample (`inf` error for fewer than two).
pub fn mean_and_std_error(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    if xs.is_empty() {
        return (f64::NAN, f64::INFINITY);
    }
    let mean = xs.iter().sum::<f64>() / n;
    if xs.len() < 2 {
        return (mean, f64::INFINITY);
    }
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, (var / n).sqrt())
}

/// Mean `|u|` over the first `until` steps of paired episodes (the same plant noise):
/// `(mean, std error)` for each controller and for their paired difference `a - b`.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct ControlComparison {
    /// Mean over episodes of the first controller's mean |u|, and its standard error.
    pub first: (f64, f64),
    /// The same for the second controller.
    pub second: (f64, f64),
    /// Mean and standard error of the per-episode difference first - second.
    pub difference: (f64, f64),
}

/// Compares the control magnitude of paired episodes over their first `until` steps.
pub fn compare_control_magnitude(
    a: &[EpisodeReport],
    b: &[EpisodeReport],
    until: usize,
) -> ControlComparison {
    let ma: Vec<f64> = a.iter().map(|e| mean_control_magnitude(e, until)).collect();
    let mb: Vec<f64> = b.iter().map(|e| mean_control_magnitude(e, until)).collect();
    let diff: Vec<f64> = ma.iter().zip(&mb).map(|(x, y)| x - y).collect();
    ControlComparison {
        first: mean_and_std_error(&ma),
        second: mean_and_std_error(&mb),
        difference: mean_and_std_error(&diff),
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn an_object_settles_when_it_stays_to_the_end() {
        use super::settle_step;
        assert_eq!(settle_step(&[false, true, true]), Some(1));
        assert_eq!(settle_step(&[true, true]), Some(0));
        // Arrived, pushed away, back for good: settled at its return.
        assert_eq!(settle_step(&[false, true, false, true, true]), Some(3));
        // Arrived and pushed away: never settled.
        assert_eq!(settle_step(&[true, true, false]), None);
        assert_eq!(settle_step(&[]), None);
    }
}
