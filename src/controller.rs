//! The receding-horizon controller: every control step hands the current state to its
//! sampler ([`crate::sampler::Sampler`]), which forks fresh rollouts, weighs them and returns
//! the control, and then carries its warm start to the next step.

use crate::error::{Error, Result};
use crate::plant::{Plant, PlantState};
use crate::problem::Problem;
use crate::rng::{Purpose, StreamKey};
use crate::sampler::budget::{Budget, Meter, Pace};
use crate::sampler::{Sampler, SamplerKind, StepContext};
use std::time::Instant;

pub use crate::sampler::{DEFAULT_WARMUP_MS, Settings, StepOutcome};

/// Path-integral controller for a [`Problem`]. Embed it in a simulation loop: call
/// [`Controller::step`] with the current state and time, apply `estimate.control`.
pub struct Controller<P: Plant> {
    /// Shared with the planner thread under `realtime`.
    problem: std::sync::Arc<Problem<P>>,
    settings: Settings,
    sampler: Box<dyn Sampler<P>>,
    window: usize,
    episode: u64,
    step: u64,
    /// What draws and carries cost on this machine, for sizing steps to their deadline.
    pace: Pace,
}

impl<P: Plant> Controller<P> {
    /// Checks the settings against the problem (at least one sample, a window of at least one
    /// step, a horizon of at least `dt`, an adaptive target in (0, 1]).
    pub fn new(problem: Problem<P>, settings: Settings) -> Result<Self> {
        let sampler = settings.sampler.build();
        Self::with_sampler(problem, settings, sampler)
    }

    /// A controller with a sampler built by the caller (e.g. [`crate::sampler::ExactSlit`],
    /// or a user's own implementation of [`Sampler`]); `settings.sampler` is ignored.
    pub fn with_sampler(
        problem: Problem<P>,
        settings: Settings,
        sampler: Box<dyn Sampler<P>>,
    ) -> Result<Self> {
        if settings.samples == 0 {
            return Err(Error::input("samples must be at least 1"));
        }
        if settings.window == Some(0) {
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
        let a = &settings.adaptive;
        if !(a.target_ess > 0.0 && a.target_ess <= 1.0) {
            return Err(Error::input(format!(
                "the adaptive sampler's target ESS is a fraction of the samples in (0, 1], got {}",
                a.target_ess
            )));
        }
        if a.iterations == 0 {
            return Err(Error::input(
                "the adaptive sampler needs at least one draw per step",
            ));
        }
        check_memory(&problem, &settings)?;
        let window = settings
            .window
            .unwrap_or_else(|| default_window(&problem, settings.horizon));
        Ok(Self {
            sampler,
            problem: std::sync::Arc::new(problem),
            settings,
            window,
            episode: 0,
            step: 0,
            pace: Pace::default(),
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
    /// Which sampler it uses.
    pub fn sampler_kind(&self) -> SamplerKind {
        self.sampler.kind()
    }

    /// The control window in steps: the settings' or, when they leave it open, the whole
    /// rollout for a first-order plant with no running cost (see [`default_window`]), else one
    /// step (the paper's first-increment estimator).
    pub fn window(&self) -> usize {
        self.window
    }

    /// The current warm-start control sequence (`steps x channels`).
    pub fn plan(&self) -> Vec<f64> {
        self.sampler.plan()
    }

    /// Replaces the warm start, e.g. with a known good control sequence for the `nominal`
    /// sampler. Shorter sequences are padded with zeros when used.
    pub fn set_plan(&mut self, plan: Vec<f64>) {
        self.sampler.set_plan(plan);
    }

    /// Starts a new episode: forgets the warm start and restarts the step counter. Streams of
    /// different episodes are independent.
    pub fn reset(&mut self, episode: u64) {
        self.sampler.reset();
        self.episode = episode;
        self.step = 0;
    }

    /// Starts episode `episode` at `start` as `run` does: forgets the warm start
    /// ([`Controller::reset`]), refuses a start the problem does not allow (outside the
    /// plant's limits, inside an obstacle), and makes the pre-start plan
    /// ([`Controller::prepare`]). Returns the plan's wall ms. Call it before the first
    /// [`Controller::step`] of every episode.
    pub fn begin(&mut self, episode: u64, start: &PlantState) -> Result<f64> {
        self.reset(episode);
        self.problem.check_start(start)?;
        self.prepare(start)
    }

    /// [`Controller::step`] at control step `k`, at time `k dt` exactly.
    pub fn step_at(&mut self, state: &PlantState, k: usize) -> Result<StepOutcome> {
        self.step(state, k as f64 * self.problem.dt)
    }

    /// Estimates `psi`, `J` and `u` at `state` and `time` without changing the warm start.
    pub fn estimate(&self, state: &PlantState, time: f64) -> Result<StepOutcome> {
        self.problem.check_start(state)?;
        let steps = self.steps_at(state, time)?;
        let meter = Meter::default();
        self.sampler
            .optimise(&self.context(state, time, steps, false, &meter))
    }

    /// One receding-horizon control step: returns the control for `state` at `time`, within
    /// the plant's drive limits ([`Plant::input_limits`]; `saturated` says whether it was
    /// clipped there), and carries the sampler's warm start to the next step. Under `realtime` it returns by the
    /// deadline when it can ([`crate::sampler::budget`]).
    pub fn step(&mut self, state: &PlantState, time: f64) -> Result<StepOutcome> {
        let steps = self.steps_at(state, time)?;
        let meter = Meter::default();
        let ctx = StepContext {
            problem: &self.problem,
            settings: &self.settings,
            state,
            time,
            steps,
            key: self.stream_key(),
            window: self.window,
            whole_sequence: true,
            budget: self.budget(self.settings.deadline_ms(self.problem.dt), steps),
            meter: &meter,
            shared: self.settings.realtime.then_some(&self.problem),
        };
        let started = Instant::now();
        let mut outcome = self.sampler.optimise(&ctx)?;
        let carrying = Instant::now();
        self.sampler.advance(&ctx, &outcome);
        // The drives deliver no more than their limits: neither does the control returned
        // (the rollouts simulated every command saturated, so that the weights are exact).
        outcome.saturated = crate::plant::saturate(
            &mut outcome.estimate.control,
            self.problem.plant.input_limits(),
        );
        let carry_ms = carrying.elapsed().as_secs_f64() * 1e3;
        let step_ms = (carrying - started).as_secs_f64() * 1e3;
        self.pace = self.pace.updated(&meter, steps, step_ms, carry_ms);
        self.step += 1;
        Ok(outcome)
    }

    /// The pre-start plan at an episode's start state (time 0, before its first step; see
    /// [`Settings::warmup_ms`]): returns the wall ms it took (0 when turned off).
    pub fn prepare(&mut self, state: &PlantState) -> Result<f64> {
        if self.settings.warmup_ms <= 0.0 {
            return Ok(0.0);
        }
        let started = Instant::now();
        let steps = self.steps_at(state, 0.0)?;
        let meter = Meter::default();
        let ctx = StepContext {
            problem: &self.problem,
            settings: &self.settings,
            state,
            time: 0.0,
            steps,
            key: StreamKey {
                purpose: Purpose::Warmup,
                ..self.stream_key()
            },
            window: self.window,
            whole_sequence: true,
            budget: Budget {
                cold_search: true,
                ..self.budget(self.settings.warmup_ms, steps)
            },
            meter: &meter,
            shared: None,
        };
        self.sampler.prepare(&ctx)?;
        // The plan's draws are full ones, cheaper per rollout-step than the small draws of
        // a step under a deadline: they set the pace only when nothing has yet.
        let measured = self.pace.updated(&meter, steps, 0.0, 0.0);
        self.pace = Pace {
            ms_per_rollout_step: self
                .pace
                .ms_per_rollout_step
                .or(measured.ms_per_rollout_step),
            fit_ms: measured.fit_ms,
            search_ms: measured.search_ms,
            ..self.pace
        };
        Ok(started.elapsed().as_secs_f64() * 1e3)
    }

    /// The plant moved `steps` control steps without a control step of this controller (a
    /// late control held the previous one): its warm start moves on as far.
    pub fn skip(&mut self, steps: usize) {
        if steps > 0 {
            self.sampler.skip(steps, self.problem.channels());
            self.step += steps as u64;
        }
    }

    /// What a step over a horizon of `steps` starting now may spend: `ms` on the wall clock
    /// under `realtime`, else no limit.
    fn budget(&self, ms: f64, steps: usize) -> Budget {
        if self.settings.realtime {
            Budget::within(ms, self.pace, steps)
        } else {
            Budget {
                pace: self.pace,
                steps,
                ..Budget::unlimited()
            }
        }
    }

    fn steps_at(&self, state: &PlantState, time: f64) -> Result<usize> {
        self.problem.check_state(state)?;
        self.problem.rollout_steps(time, self.settings.horizon)
    }

    fn context<'a>(
        &'a self,
        state: &'a PlantState,
        time: f64,
        steps: usize,
        whole_sequence: bool,
        meter: &'a Meter,
    ) -> StepContext<'a, P> {
        StepContext {
            problem: &self.problem,
            settings: &self.settings,
            state,
            time,
            steps,
            key: self.stream_key(),
            window: self.window,
            whole_sequence,
            budget: Budget::unlimited(),
            meter,
            shared: None,
        }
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
}

/// The control window a problem gets when the settings leave it open. For a first-order plant
/// with constant drift and no running cost, the optimal control is a martingale along the
/// optimally controlled paths until a killing set acts (`u = nu grad log psi`, and the gradient
/// commutes with the free diffusion), so each rollout's mean input up to the first death
/// estimates the control exactly, with the variance divided by the steps averaged: the whole
/// rollout, cut after the first death. A second-order plant (force, torque) breaks the
/// argument (its optimal force changes along the path even in free space), and a running cost
/// acts inside any window: there the window is one step, the paper's estimator.
pub fn default_window<P: Plant>(problem: &Problem<P>, horizon: Option<f64>) -> usize {
    let costs = &problem.costs;
    let smooth_free = problem.plant.first_order()
        && costs.running.is_empty()
        && costs.hazards.potentials.is_empty()
        && !problem.plant.charges_penalty();
    if smooth_free {
        let steps = match horizon {
            Some(h) => (h / problem.dt).round() as usize,
            None => problem.total_steps(),
        };
        steps.clamp(1, problem.total_steps().max(1))
    } else {
        1
    }
}

/// The memory a control step may take: half of the machine's (from `/proc/meminfo`), or
/// 8 GiB where that cannot be read.
fn memory_limit() -> f64 {
    let total_kib = std::fs::read_to_string("/proc/meminfo").ok().and_then(|m| {
        m.lines()
            .find_map(|l| l.strip_prefix("MemTotal:"))
            .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
    });
    total_kib.map_or(8.0 * (1u64 << 30) as f64, |k| 0.5 * k * 1024.0)
}

/// Refuses, before anything is sampled, a request whose rollouts would not fit in memory:
/// each keeps its inputs and noise, and (the adaptive sampler, which also pools up to its
/// iteration budget of draws) its states, over the longest horizon; recordings keep paths.
fn check_memory<P: Plant>(problem: &Problem<P>, settings: &Settings) -> Result<()> {
    let steps = match settings.horizon {
        Some(h) => ((h / problem.dt).round() as usize).min(problem.total_steps()),
        None => problem.total_steps(),
    } as f64;
    let m = problem.channels() as f64;
    let start = problem.plant.coordinate_names().len() as f64;
    let n = 2.0 * start;
    let adaptive = settings.sampler == crate::sampler::SamplerKind::Adaptive;
    let per_step = 16.0 * m
        + if adaptive { 8.0 * n } else { 0.0 }
        + if settings.keep_paths { 12.0 } else { 0.0 };
    let draws = if adaptive {
        settings.adaptive.iterations as f64
    } else {
        2.0
    };
    let per_rollout =
        std::mem::size_of::<crate::rollout::Rollout>() as f64 + 64.0 + steps * per_step;
    let bytes = settings.samples as f64 * per_rollout * draws;
    let limit = memory_limit();
    if bytes > limit {
        let gb = |b: f64| format!("{:.3} GB", b / 1e9);
        return Err(Error::input(format!(
            "{} rollouts of {} steps would need about {} of memory (the limit is {}, half of \
             this machine's): lower the samples (at most about {} here), the horizon or, for \
             the adaptive sampler, its iterations",
            settings.samples,
            steps,
            gb(bytes),
            gb(limit),
            (limit / (per_rollout * draws)).floor()
        )));
    }
    Ok(())
}

/// Reads a control sequence for [`Controller::set_plan`] (`estimate --nominal FILE`): one
/// line per time step, the comma-separated controls of the `channels` actuated channels;
/// blank lines and lines starting with `#` are skipped.
pub fn read_plan(path: &std::path::Path, channels: usize) -> Result<Vec<f64>> {
    let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut plan = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let values: Vec<f64> = line
            .split(',')
            .map(|v| v.trim().parse::<f64>())
            .collect::<std::result::Result<_, _>>()
            .map_err(|_| {
                Error::Input(format!(
                    "{}:{}: not a list of numbers",
                    path.display(),
                    i + 1
                ))
            })?;
        if values.len() != channels || values.iter().any(|v| !v.is_finite()) {
            return Err(Error::Input(format!(
                "{}:{}: needs {channels} finite values (one per actuated channel), got {}",
                path.display(),
                i + 1,
                values.len()
            )));
        }
        plan.extend(values);
    }
    Ok(plan)
}
