//! What the command line reports, as data: the JSON objects of `estimate` and `run` (the
//! same structures the text reports print), the summary of a set of episodes, and the
//! comparison with a baseline controller on the same plant noise.

mod readable;

use crate::episode::EpisodeReport;
use crate::estimator::Estimate;
use crate::math::median;
use serde::Serialize;

/// `estimate --json`.
#[derive(Serialize)]
pub struct EstimateReport<'a> {
    /// The scenario's name.
    pub scenario: &'a str,
    /// The sampler's name.
    pub sampler: &'a str,
    /// Seed of every random stream.
    pub seed: u64,
    /// Time of the state (s).
    pub time: f64,
    /// The state's coordinates.
    pub state: &'a [f64],
    /// The actuated channels, in the order of `control`.
    pub channels: &'a [String],
    /// psi, J, u, their errors and the ESS.
    #[serde(flatten)]
    pub estimate: &'a Estimate,
    /// With the laplace sampler: `-lambda log sum exp(-S/lambda)` over the modes found.
    #[serde(
        skip_serializing_if = "Option::is_none",
        serialize_with = "crate::report::finite_or_string_option"
    )]
    pub laplace_cost_to_go: Option<f64>,
    /// With the laplace sampler: the modes found.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub modes: Option<ModesReport>,
    /// Every rollout of the proposal died and the estimate is from rollouts drawn again from
    /// the uncontrolled diffusion.
    pub fallback: bool,
    /// Draws of rollouts made (the adaptive sampler's estimate combines those of fitted laws).
    pub draws: usize,
    /// The control window in steps.
    pub control_window: usize,
    /// Steps of each rollout (to the end of the horizon).
    #[serde(skip)]
    pub rollout_steps: usize,
}

/// The Laplace modes of an estimate.
#[derive(Serialize)]
pub struct ModesReport {
    /// Number of distinct modes found.
    pub count: usize,
    /// Each mode's action S, best first.
    pub actions: Vec<f64>,
}

/// The summary of a set of closed-loop episodes.
#[derive(Serialize)]
pub struct RunSummary {
    /// Episodes run.
    pub episodes: usize,
    /// Fraction that survived to the end.
    pub survival_fraction: f64,
    /// Mean total cost of the surviving episodes (`inf` when none survived).
    #[serde(serialize_with = "crate::report::finite_or_string")]
    pub mean_cost_survivors: f64,
    /// Standard error of that mean (`inf` with fewer than two survivors).
    #[serde(serialize_with = "crate::report::finite_or_string")]
    pub std_error_cost: f64,
    /// Wall times of every control step of every episode (median, p90, p99, max, ms) and
    /// the steps that took longer than the deadline.
    #[serde(flatten)]
    pub step_times: crate::timing::StepTimes,
    /// The control-step deadline the misses are counted against (ms).
    pub deadline_ms: f64,
    /// The longest pre-start plan of any episode (ms; 0 when turned off).
    pub warmup_ms: f64,
    /// Under `--realtime`: controls applied late, over every episode.
    pub late_controls: usize,
    /// Under `--realtime`: plant steps that held the previous control.
    pub held_steps: usize,
    /// Under `--realtime`: control steps whose last draw was abandoned at the deadline.
    pub abandoned_steps: usize,
    /// Among `abandoned_steps`, those with no finished draw (the warm start was applied).
    pub unestimated_steps: usize,
    /// Median over every control step of every episode of the effective sample size.
    pub median_ess: f64,
    /// Median over every control step of every episode of the effective sample size as a
    /// fraction of the rollouts the step's estimate weighs (see
    /// [`crate::episode::EpisodeReport::median_ess_fraction`]).
    pub median_ess_fraction: f64,
    /// Control steps run, over every episode.
    pub steps: usize,
    /// Control steps whose estimate was flagged unreliable (ESS below 10, or a weight tail
    /// shape above `min(1 - 1/log10 S, 0.7)` for `S` rollouts).
    pub unreliable_steps: usize,
    /// Control steps whose weight tail shape was above that bound (among
    /// `unreliable_steps`; steps with no survivor are not).
    pub heavy_tailed_steps: usize,
    /// Median over every control step of every episode of the weights' tail shape.
    #[serde(serialize_with = "crate::report::finite_or_string")]
    pub median_pareto_k: f64,
    /// Mean draws of rollouts per control step.
    pub mean_draws: f64,
    /// Control steps where every rollout died.
    pub dead_steps: usize,
    /// Control steps where every rollout of the proposal died and rollouts were redrawn from
    /// the uncontrolled diffusion.
    pub fallback_steps: usize,
    /// Control steps whose control was clipped at a drive's limit.
    pub saturated_steps: usize,
    /// Rollouts whose state or cost stopped being finite.
    pub diverged_rollouts: usize,
    /// Largest `peak_speed_fraction` of any episode (absent without speed limits).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub peak_speed_fraction: Option<f64>,
    /// Largest `peak_effort_fraction` of any episode (absent without effort limits).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub peak_effort_fraction: Option<f64>,
    /// Largest `peak_control_fraction` of any episode (absent without drive limits).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub peak_control_fraction: Option<f64>,
    /// Mean over the episodes of their `mean_squared_jerk`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mean_squared_jerk: Option<f64>,
    /// With an `object` cost: the median over episodes of `object_error` (m; a diverged
    /// episode's counts as infinite).
    #[serde(
        skip_serializing_if = "Option::is_none",
        serialize_with = "crate::report::finite_or_string_option"
    )]
    pub median_object_error: Option<f64>,
    /// With an `object` cost: episodes whose object ended within 0.3 m of its target.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub object_within_30cm: Option<usize>,
    /// With an `object` cost: the median over episodes of `object_settle_time` (s; an
    /// episode whose object never came within 5 cm counts as infinite, `"inf"`).
    #[serde(
        skip_serializing_if = "Option::is_none",
        serialize_with = "crate::report::finite_or_string_option"
    )]
    pub median_object_settle_time: Option<f64>,
    /// Where the rollouts step a model of the true plant: the model's deviation from the
    /// simulator per step, over every episode's steps.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub model_mismatch: Option<crate::episode::ModelMismatch>,
}

/// `run --json`.
#[derive(Serialize)]
pub struct RunReport<'a> {
    /// The scenario's name.
    pub scenario: &'a str,
    /// The sampler's name.
    pub sampler: &'a str,
    /// Rollouts per control step.
    pub samples: usize,
    /// Seed of every random stream.
    pub seed: u64,
    /// The true plant's noise covariance as a share of the rollouts' `nu` (`noise.plant`: 1
    /// is the paper's plant, 0 a deterministic one).
    pub plant_noise: f64,
    /// The start state's coordinates.
    pub start: &'a [f64],
    /// Each episode.
    pub episodes: &'a [EpisodeReport],
    /// Their summary.
    pub summary: RunSummary,
    /// With `--compare deterministic`: the deterministic controller on the same noise.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub deterministic: Option<BaselineReport<'a>>,
    /// With `--compare exact`: the closed form's optimal control on the same noise.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub exact: Option<BaselineReport<'a>>,
    /// With `--compare deterministic`: both controllers' magnitudes and trajectories.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub comparison: Option<Comparison>,
}

/// A baseline controller's episodes and their summary.
#[derive(Serialize)]
pub struct BaselineReport<'a> {
    /// Each episode.
    pub episodes: &'a [EpisodeReport],
    /// Their summary.
    pub summary: RunSummary,
}

impl<'a> BaselineReport<'a> {
    /// The episodes with their summary (steps timed against `deadline_ms`).
    pub fn new(episodes: &'a [EpisodeReport], deadline_ms: f64) -> Self {
        Self {
            episodes,
            summary: summarize(episodes, deadline_ms),
        }
    }
}

/// Summarises episodes, their step times against `deadline_ms`.
pub fn summarize(episodes: &[EpisodeReport], deadline_ms: f64) -> RunSummary {
    let costs: Vec<f64> = episodes
        .iter()
        .filter(|e| e.survived)
        .map(|e| e.cost)
        .collect();
    let n = costs.len() as f64;
    let mean = if costs.is_empty() {
        f64::INFINITY
    } else {
        costs.iter().sum::<f64>() / n
    };
    let se = if costs.len() < 2 {
        f64::INFINITY
    } else {
        (costs.iter().map(|c| (c - mean).powi(2)).sum::<f64>() / (n - 1.0) / n).sqrt()
    };
    let all_steps: Vec<f64> = episodes
        .iter()
        .flat_map(|e| e.step_ms.iter().copied())
        .collect();
    let all_ess: Vec<f64> = episodes
        .iter()
        .flat_map(|e| e.ess.iter().copied())
        .collect();
    let steps: usize = episodes.iter().map(|e| e.steps).sum();
    let largest =
        |f: fn(&EpisodeReport) -> Option<f64>| episodes.iter().filter_map(f).reduce(f64::max);
    let jerks: Vec<f64> = episodes
        .iter()
        .filter_map(|e| e.mean_squared_jerk)
        .collect();
    let draws: f64 = episodes
        .iter()
        .map(|e| e.mean_draws * e.step_ms.len() as f64)
        .sum();
    let control_steps: usize = episodes.iter().map(|e| e.step_ms.len()).sum();
    RunSummary {
        median_ess: median(&all_ess),
        median_ess_fraction: median(
            &episodes
                .iter()
                .flat_map(|e| e.ess_fraction.iter().copied())
                .collect::<Vec<f64>>(),
        ),
        unreliable_steps: episodes.iter().map(|e| e.unreliable_steps).sum(),
        heavy_tailed_steps: episodes.iter().map(|e| e.heavy_tailed_steps).sum(),
        median_pareto_k: median(
            &episodes
                .iter()
                .flat_map(|e| e.pareto_k.iter().copied())
                .collect::<Vec<f64>>(),
        ),
        mean_draws: if control_steps == 0 {
            0.0
        } else {
            draws / control_steps as f64
        },
        diverged_rollouts: episodes.iter().map(|e| e.diverged_rollouts).sum(),
        episodes: episodes.len(),
        survival_fraction: if episodes.is_empty() {
            0.0
        } else {
            n / episodes.len() as f64
        },
        mean_cost_survivors: mean,
        std_error_cost: se,
        steps,
        step_times: crate::timing::StepTimes::of(&all_steps, deadline_ms),
        deadline_ms,
        warmup_ms: episodes.iter().map(|e| e.warmup_ms).fold(0.0, f64::max),
        late_controls: episodes.iter().map(|e| e.late_controls).sum(),
        held_steps: episodes.iter().map(|e| e.held_steps).sum(),
        abandoned_steps: episodes.iter().map(|e| e.abandoned_steps).sum(),
        unestimated_steps: episodes.iter().map(|e| e.unestimated_steps).sum(),
        dead_steps: episodes.iter().map(|e| e.dead_steps).sum(),
        fallback_steps: episodes.iter().map(|e| e.fallback_steps).sum(),
        saturated_steps: episodes.iter().map(|e| e.saturated_steps).sum(),
        peak_speed_fraction: largest(|e| e.peak_speed_fraction),
        peak_effort_fraction: largest(|e| e.peak_effort_fraction),
        peak_control_fraction: largest(|e| e.peak_control_fraction),
        mean_squared_jerk: (!jerks.is_empty())
            .then(|| jerks.iter().sum::<f64>() / jerks.len() as f64),
        median_object_error: object_median(episodes, |e| {
            e.object_settle_time
                .map(|_| e.object_error.unwrap_or(f64::INFINITY))
        }),
        object_within_30cm: episodes
            .iter()
            .any(|e| e.object_settle_time.is_some())
            .then(|| {
                episodes
                    .iter()
                    .filter(|e| e.object_error.is_some_and(|d| d <= 0.3))
                    .count()
            }),
        median_object_settle_time: object_median(episodes, |e| {
            e.object_settle_time.map(|t| t.unwrap_or(f64::INFINITY))
        }),
        model_mismatch: episodes
            .iter()
            .find_map(|e| e.model_mismatch.as_ref())
            .and_then(|m| {
                let pooled = |series: fn(&EpisodeReport) -> &[f64]| -> Vec<f64> {
                    episodes
                        .iter()
                        .flat_map(|e| series(e).iter().copied())
                        .collect()
                };
                crate::episode::ModelMismatch::of(
                    m.simulator.clone(),
                    &pooled(|e| &e.model_deviations),
                    &pooled(|e| &e.model_velocity_deviations),
                )
            }),
    }
}

/// The median over the episodes of a value that every episode of a task with an object goal
/// has; `None` without one.
fn object_median(
    episodes: &[EpisodeReport],
    value: fn(&EpisodeReport) -> Option<f64>,
) -> Option<f64> {
    let values: Vec<f64> = episodes.iter().filter_map(value).collect();
    (!values.is_empty()).then(|| median(&values))
}

/// Both controllers' trajectories and controls, and the mean |u| over the first half.
#[derive(Serialize)]
pub struct Comparison {
    /// Mean |u| of the path-integral controller.
    pub stochastic_mean_abs_control: f64,
    /// Its standard error.
    pub stochastic_std_error: f64,
    /// Mean |u| of the deterministic controller.
    pub deterministic_mean_abs_control: f64,
    /// Its standard error.
    pub deterministic_std_error: f64,
    /// Path-integral minus deterministic, paired by episode (same plant noise).
    pub difference: f64,
    /// Its standard error.
    pub difference_std_error: f64,
    /// Per episode, both controllers' paths.
    pub trajectories: Vec<PairedTrajectory>,
}

/// One controller's path through an episode.
#[derive(Serialize)]
pub struct Trajectory {
    /// Times of the states (s).
    pub time: Vec<f64>,
    /// The plant's coordinates q at those times.
    pub q: Vec<Vec<f64>>,
    /// The executed controls (one per step).
    pub u: Vec<Vec<f64>>,
}

/// Both controllers' paths through one episode's noise.
#[derive(Serialize)]
pub struct PairedTrajectory {
    /// The episode.
    pub episode: usize,
    /// The path-integral controller's.
    pub stochastic: Trajectory,
    /// The deterministic controller's.
    pub deterministic: Trajectory,
}

fn trajectory(e: &EpisodeReport, dt: f64) -> Trajectory {
    Trajectory {
        time: (0..e.states.len()).map(|k| k as f64 * dt).collect(),
        q: e.states.iter().map(|s| s.q.clone()).collect(),
        u: e.controls.clone(),
    }
}

/// Compares the path-integral episodes with the deterministic ones run on the same noise:
/// mean |u| over the first half of `total_steps`, and both paths.
pub fn compare(
    stochastic: &[EpisodeReport],
    deterministic: &[EpisodeReport],
    total_steps: usize,
    dt: f64,
) -> Comparison {
    let c = crate::episode::compare_control_magnitude(stochastic, deterministic, total_steps / 2);
    let ((sm, sse), (dm, dse), (df, dfse)) = (c.first, c.second, c.difference);
    Comparison {
        stochastic_mean_abs_control: sm,
        stochastic_std_error: sse,
        deterministic_mean_abs_control: dm,
        deterministic_std_error: dse,
        difference: df,
        difference_std_error: dfse,
        trajectories: stochastic
            .iter()
            .zip(deterministic)
            .enumerate()
            .map(|(episode, (a, b))| PairedTrajectory {
                episode,
                stochastic: trajectory(a, dt),
                deterministic: trajectory(b, dt),
            })
            .collect(),
    }
}
