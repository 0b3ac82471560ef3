//! Forking sampled rollouts of the plant: the diffusion process of the paper.
//!
//! Rollouts are simulated in batches of replicas per Rapier world ([`Plant::batch_size`], at
//! most [`crate::plant::BATCH`]), in parallel with rayon. Batch `b` always holds the same rollouts, and every
//! rollout draws from its own stream, so the result does not depend on the thread count. A rollout that touches a killing
//! set dies there: it is retired from its world and stops costing time.

use crate::engine::{At, Fate};
use crate::plant::{Plant, PlantState, RolloutBatch, Transition};
use crate::problem::Problem;
use crate::proposal::{NoiseShaping, Proposal};
use crate::rng::StreamKey;
use parry3d::math::Pose;
use rayon::prelude::*;
use std::time::Instant;

/// What to sample.
pub struct RolloutRequest<'a> {
    /// The state every rollout starts from.
    pub start: &'a PlantState,
    /// Time steps each rollout runs (unless it dies).
    pub steps: usize,
    /// The drifts the rollouts follow.
    pub proposal: &'a Proposal,
    /// Number of rollouts.
    pub samples: usize,
    /// The stream key of the request; rollout `i` draws from the stream whose `index` is the
    /// key's `index + i` (a sampler that draws several times in one step offsets `index`).
    pub key: StreamKey,
    /// How many leading steps' inputs each rollout keeps (1 gives the control; all steps
    /// give the updated control sequence).
    pub kept_inputs: usize,
    /// Keep the path of the first probe (for recording).
    pub keep_paths: bool,
    /// Keep every step's state `x_k = (q, v)` before its input, and a survivor's final state
    /// (for fitting a feedback proposal to the weighted rollouts).
    pub keep_states: bool,
}

/// One sampled trajectory, reduced to what the estimator and the recorder need.
#[derive(Clone, Debug)]
pub struct Rollout {
    /// `log` of the unnormalised importance weight; `-inf` for a killed rollout.
    pub log_weight: f64,
    /// State cost `phi + sum V dt` (infinite if killed).
    pub state_cost: f64,
    /// The step in which it touched a killing set (or diverged), if it did.
    pub death_step: Option<usize>,
    /// Its state or cost stopped being finite (a diverging plant): it is dead, and counted.
    pub diverged: bool,
    /// Inputs `v_k = u_q(x_k) + eps_k` of the first kept steps (`kept x channels`).
    pub inputs: Vec<f64>,
    /// The noise `eps_k` of the same steps (mean zero under the proposal: the control
    /// estimator's control variate).
    pub noise: Vec<f64>,
    /// States `x_k = (q, v)` before each step's input, and for a survivor the final state
    /// too (`(steps + 1) x n`; empty unless requested).
    pub states: Vec<f64>,
    /// World positions of the first probe, the start included (empty unless requested).
    pub path: Vec<[f32; 3]>,
    /// Beside `path`, at the same steps, the positions of the free bodies the plant pushes
    /// (`path.len() x bodies`, body by body within a step; empty without any).
    pub bodies: Vec<[f32; 3]>,
    /// Index of the proposal component it followed (`None` for the uncontrolled diffusion).
    pub component: Option<usize>,
    /// `log q_j/p0` of its path under each proposal component `j` (empty for the
    /// uncontrolled diffusion): the terms of the mixture density in its weight.
    pub log_ratios: Vec<f64>,
}

#[cfg(test)]
impl Rollout {
    /// A rollout that carries only its weight (for unit tests of what reads weights); dead
    /// when the weight is zero.
    pub(crate) fn weighted(log_weight: f64) -> Self {
        Self {
            log_weight,
            state_cost: 0.0,
            death_step: (log_weight == f64::NEG_INFINITY).then_some(0),
            diverged: false,
            inputs: Vec::new(),
            noise: Vec::new(),
            states: Vec::new(),
            path: Vec::new(),
            bodies: Vec::new(),
            component: None,
            log_ratios: Vec::new(),
        }
    }
}

impl Rollout {
    /// The rollout never touched a killing set.
    pub fn alive(&self) -> bool {
        self.death_step.is_none()
    }

    /// For a noise-free rollout, its action `S = phi + sum (1/2 u^T R u + V) dt` under its own
    /// component (infinite if it died): `log q_j/p0` of a path without noise is
    /// `sum 1/2 u^T R u dt / lambda`.
    pub fn action(&self, lambda: f64) -> f64 {
        match (self.alive(), self.component) {
            (true, Some(j)) => self.state_cost + lambda * self.log_ratios[j],
            (true, None) => self.state_cost,
            (false, _) => f64::INFINITY,
        }
    }
}

/// Samples `request.samples` rollouts from `request.start`.
pub fn sample<P: Plant>(problem: &Problem<P>, request: &RolloutRequest) -> Vec<Rollout> {
    // Never abandoned without a time to abandon at.
    sample_within(problem, request, None).unwrap_or_default()
}

/// [`sample`], abandoned when the wall clock reaches `abandon_at`: `Err` if any batch was
/// still running then (the draw is discarded whole; a part of it would be the rollouts that
/// ran fastest, not a sample of the proposal), with the rollout-steps it had simulated, as
/// rollouts times steps reached (for the pace of later draws).
pub fn sample_within<P: Plant>(
    problem: &Problem<P>,
    request: &RolloutRequest,
    abandon_at: Option<Instant>,
) -> Result<Vec<Rollout>, usize> {
    let size = problem.plant.batch_size(request.samples);
    let batches = request.samples.div_ceil(size);
    let counts = request.proposal.counts(request.samples);
    let per_batch: Vec<Result<Vec<Rollout>, usize>> = (0..batches)
        .into_par_iter()
        .map_init(
            // A world no larger than the request: an arm's retired slots still cost a step.
            || problem.plant.batch(size, problem.dt),
            |world, b| simulate_batch(problem, request, &counts, world, b * size, abandon_at),
        )
        .collect();
    if per_batch.iter().all(Result::is_ok) {
        return Ok(per_batch.into_iter().flatten().flatten().collect());
    }
    Err(per_batch
        .iter()
        .map(|b| match b {
            Ok(rollouts) => rollouts.len() * request.steps,
            Err(done) => *done,
        })
        .sum())
}

/// Per-slot bookkeeping of one batch.
struct Slot {
    rng: rand_chacha::ChaCha8Rng,
    cost: f64,
    rollout: Rollout,
    /// Draws the plant's own noise around its component's drift, though the component
    /// shapes its noise (the defensive part of a shaped component; see
    /// [`crate::proposal::DEFENSIVE_SHARE`]).
    defensive: bool,
    /// `log q_j/p0` of each component's defensive part, summed over the steps so far.
    defensive_log_ratios: Vec<f64>,
}

/// A batch of sampled rollouts, as the replica engine drives it.
struct Sampling<'a, P: Plant> {
    problem: &'a Problem<P>,
    request: &'a RolloutRequest<'a>,
    slots: Vec<Slot>,
    /// Drifts of every component at the current step (`refreshed` says which: open-loop
    /// drifts are shared by the batch, feedback drifts depend on each rollout).
    drifts: Vec<f64>,
    refreshed: Option<usize>,
    eps: Vec<f64>,
    scales: Vec<f64>,
    kept: usize,
    /// Rollouts of each component drawn with the plant's own noise (its defensive part).
    defensive: Vec<usize>,
    /// When to abandon the batch (see [`sample_within`]), whether it was, and the steps
    /// the world had begun by then.
    abandon_at: Option<Instant>,
    abandoned: bool,
    steps_begun: usize,
}

impl<P: Plant> crate::engine::Driver<P> for Sampling<'_, P> {
    fn problem(&self) -> &Problem<P> {
        self.problem
    }

    fn started(&mut self, at: &At<P::Batch>, dead: bool) {
        let rollout = &mut self.slots[at.slot].rollout;
        if dead {
            rollout.death_step = Some(0);
        }
        if self.request.keep_paths {
            rollout.path.push(at.world.trace_point(at.slot, at.poses));
            at.world.body_points(at.slot, &mut rollout.bodies);
        }
    }

    fn input(&mut self, at: &At<P::Batch>, input: &mut [f64]) -> bool {
        let (s, k, state) = (at.slot, at.step, at.state);
        let (problem, request) = (self.problem, self.request);
        let proposal = request.proposal;
        let m = problem.channels();
        let ncomp = proposal.components().len();
        let feedback = proposal.has_feedback();
        if feedback || self.refreshed != Some(k) {
            let at = if feedback { state } else { request.start };
            for j in 0..ncomp {
                proposal.drift_at(j, k, at, &mut self.drifts[j * m..(j + 1) * m]);
            }
            self.refreshed = Some(k);
        }
        let slot = &mut self.slots[s];
        if request.keep_states {
            let r = &mut slot.rollout.states;
            r.extend_from_slice(&state.q);
            r.extend_from_slice(&state.v);
        }
        let dt = problem.dt;
        slot.cost += running_rate(problem, at) * dt;
        let eps = &mut self.eps;
        problem.noise.sample(&mut slot.rng, dt, eps);
        match slot.rollout.component {
            Some(c) => {
                let widen = self.scales[c].sqrt();
                for e in eps.iter_mut() {
                    *e *= widen;
                }
                if let Some(shaping) = &proposal.components()[c].shaping
                    && !slot.defensive
                {
                    shaping.transform(k, eps);
                }
                for i in 0..m {
                    input[i] = self.drifts[c * m + i] + eps[i];
                }
            }
            None => input.copy_from_slice(eps),
        }
        for j in 0..ncomp {
            let d = &self.drifts[j * m..(j + 1) * m];
            let shaping = proposal.components()[j].shaping.as_ref();
            slot.rollout.log_ratios[j] +=
                step_log_ratio(problem, d, self.scales[j], shaping.map(|s| (s, k)), input);
            if self.defensive[j] > 0 {
                slot.defensive_log_ratios[j] +=
                    step_log_ratio(problem, d, self.scales[j], None, input);
            }
        }
        true
    }

    fn applied(&mut self, s: usize, k: usize, input: &[f64]) {
        if k < self.kept {
            let rollout = &mut self.slots[s].rollout;
            rollout.inputs.extend_from_slice(input);
            rollout.noise.extend_from_slice(&self.eps);
        }
    }

    fn healthy(&self, s: usize) -> bool {
        self.slots[s].cost.is_finite()
    }

    fn halted(&mut self) -> bool {
        self.steps_begun += 1;
        self.abandoned = self.abandon_at.is_some_and(|at| Instant::now() >= at);
        self.abandoned
    }

    fn stepped(&mut self, at: &At<P::Batch>, _step: &Transition, fate: Fate) {
        let rollout = &mut self.slots[at.slot].rollout;
        if fate != Fate::Diverged && self.request.keep_paths {
            rollout.path.push(at.world.trace_point(at.slot, at.poses));
            at.world.body_points(at.slot, &mut rollout.bodies);
        }
        if fate != Fate::Alive {
            rollout.death_step = Some(at.step);
            rollout.diverged = fate == Fate::Diverged;
        }
    }
}

fn simulate_batch<P: Plant>(
    problem: &Problem<P>,
    request: &RolloutRequest,
    counts: &[usize],
    world: &mut P::Batch,
    first: usize,
    abandon_at: Option<Instant>,
) -> Result<Vec<Rollout>, usize> {
    let len = (request.samples - first).min(world.capacity());
    let m = problem.channels();
    let lambda = problem.noise.lambda();
    let proposal = request.proposal;
    let ncomp = proposal.components().len();
    let kept = request.kept_inputs.min(request.steps);
    let n = request.start.q.len() + request.start.v.len();
    // Component j's rollouts are the block of `counts[j]` from `starts[j]` (the stratified
    // allocation), the first `defensive[j]` of them its defensive part.
    let starts: Vec<usize> = counts
        .iter()
        .scan(0, |at, c| {
            let start = *at;
            *at += c;
            Some(start)
        })
        .collect();
    let defensive: Vec<usize> = proposal
        .components()
        .iter()
        .zip(counts)
        .map(|(c, &count)| match c.shaping {
            Some(_) => {
                let share = crate::proposal::DEFENSIVE_SHARE * count as f64;
                (share.round() as usize).clamp(count.min(1), count)
            }
            _ => 0,
        })
        .collect();

    let slots: Vec<Slot> = (0..len)
        .map(|s| {
            let index = first + s;
            let component = proposal.component_of(index, request.samples);
            Slot {
                defensive: component.is_some_and(|j| index - starts[j] < defensive[j]),
                defensive_log_ratios: vec![0.0; ncomp],
                rng: StreamKey {
                    index: request.key.index + index as u64,
                    ..request.key
                }
                .rng(),
                cost: 0.0,
                rollout: Rollout {
                    log_weight: f64::NEG_INFINITY,
                    state_cost: f64::INFINITY,
                    death_step: None,
                    diverged: false,
                    inputs: Vec::with_capacity(kept * m),
                    noise: Vec::with_capacity(kept * m),
                    states: if request.keep_states {
                        Vec::with_capacity((request.steps + 1) * n)
                    } else {
                        Vec::new()
                    },
                    path: if request.keep_paths {
                        Vec::with_capacity(request.steps + 1)
                    } else {
                        Vec::new()
                    },
                    bodies: Vec::new(),
                    component,
                    log_ratios: vec![0.0; ncomp],
                },
            }
        })
        .collect();
    let mut sampling = Sampling {
        problem,
        request,
        slots,
        drifts: vec![0.0; ncomp * m],
        refreshed: None,
        eps: vec![0.0; m],
        scales: proposal
            .components()
            .iter()
            .map(|c| c.noise_scale)
            .collect(),
        kept,
        defensive,
        abandon_at,
        abandoned: false,
        steps_begun: 0,
    };
    let starts = vec![
        crate::engine::Start {
            step: 0,
            state: request.start,
        };
        len
    ];
    let ended = crate::engine::run(world, &starts, request.steps, true, &mut sampling);
    if sampling.abandoned {
        return Err(len * sampling.steps_begun.saturating_sub(1));
    }

    let lambda_inv = 1.0 / lambda;
    let rollouts = sampling
        .slots
        .into_iter()
        .zip(ended.states.iter().zip(&ended.alive))
        .enumerate()
        .map(|(s, (mut slot, (state, &alive)))| {
            // Each shaped component's density is the mixture of its two parts, in the
            // proportions drawn (the balance heuristic within the component).
            for (j, &plain) in sampling.defensive.iter().enumerate() {
                if plain > 0 {
                    let a = plain as f64 / counts[j] as f64;
                    slot.rollout.log_ratios[j] = crate::math::log_sum_exp(
                        [
                            (1.0 - a).ln() + slot.rollout.log_ratios[j],
                            a.ln() + slot.defensive_log_ratios[j],
                        ]
                        .into_iter(),
                    );
                }
            }
            if alive {
                let state_cost = slot.cost + problem.terminal_cost(world, s, state);
                let log_weight = -state_cost * lambda_inv
                    - mixture_log_ratio(counts, request.samples, &slot.rollout.log_ratios);
                if log_weight.is_finite() {
                    slot.rollout.state_cost = state_cost;
                    slot.rollout.log_weight = log_weight;
                    if request.keep_states {
                        let r = &mut slot.rollout.states;
                        r.extend_from_slice(&state.q);
                        r.extend_from_slice(&state.v);
                    }
                } else {
                    slot.rollout.death_step = Some(request.steps.saturating_sub(1));
                    slot.rollout.diverged = true;
                }
            }
            slot.rollout
        })
        .collect();
    Ok(rollouts)
}

/// `log q_j/p0` of one step's input `v` under a component with drift `d` and noise
/// covariance `c nu/dt` (`c = noise_scale`), against the uncontrolled diffusion's `nu/dt`:
/// `(d^T R v - d^T R d / 2) dt/lambda` for `c = 1` (Girsanov), and in general
/// `-(m/2) log c + (v^T R v - (v-d)^T R (v-d)/c) dt/(2 lambda)` (the exact Gaussian ratio).
/// With a shaped noise of step `k` (covariance `Sigma_k`, [`NoiseShaping`]) it is
/// `v^T R v dt/(2 lambda) - (v-d)^T Sigma_k^-1 (v-d)/2 - log |det T_k|`.
fn step_log_ratio<P: Plant>(
    problem: &Problem<P>,
    d: &[f64],
    c: f64,
    shaping: Option<(&NoiseShaping, usize)>,
    v: &[f64],
) -> f64 {
    let noise = &problem.noise;
    let scale = problem.dt / noise.lambda();
    let mut diff = [0.0; crate::noise::MAX_CHANNELS];
    let diff = &mut diff[..v.len()];
    for ((x, vi), di) in diff.iter_mut().zip(v).zip(d) {
        *x = vi - di;
    }
    if let Some((shaping, k)) = shaping
        && let Some((precision, log_det)) = shaping.at(k)
    {
        let m = v.len();
        let mut quad = 0.0;
        for i in 0..m {
            for j in 0..m {
                quad += diff[i] * precision[i * m + j] * diff[j];
            }
        }
        return 0.5 * scale * noise.r_product(v, v) - 0.5 * quad - log_det;
    }
    if c == 1.0 {
        return (noise.r_product(d, v) - noise.control_cost_rate(d)) * scale;
    }
    -0.5 * v.len() as f64 * c.ln()
        + 0.5 * scale * (noise.r_product(v, v) - noise.r_product(diff, diff) / c)
}

/// Running cost rate `V` at a replica's state: state costs (those on task frames read the
/// frames' poses from its world) plus the potentials its probes overlap.
pub(crate) fn running_rate<P: Plant>(problem: &Problem<P>, at: &At<P::Batch>) -> f64 {
    // Each rollout step of an arm that pushes reads its frames: one buffer per thread rather
    // than an allocation per step.
    thread_local! {
        static FRAMES: std::cell::RefCell<Vec<Pose>> = const { std::cell::RefCell::new(Vec::new()) };
    }
    let costs = &problem.costs;
    let state = at.state;
    let running = if costs.running_reads_frames() {
        FRAMES.with_borrow_mut(|frames| {
            frames.clear();
            frames.resize(problem.plant.frame_count(), Pose::IDENTITY);
            at.world.frame_poses(at.slot, frames);
            costs.running_rate(state, frames)
        })
    } else {
        costs.running_rate(state, &[])
    };
    let mut rate = running + problem.plant.penalty_rate(state);
    if !costs.hazards.potentials.is_empty() {
        for ((shape, bounds), pose) in problem.probes().iter().zip(at.poses) {
            rate += costs.hazards.potential_rate(&**shape, bounds, pose);
        }
    }
    rate
}

/// `log sum_j (n_j/N) q_j/p0`: the log density ratio of the mixture the rollouts were
/// actually drawn from (component `j` got `n_j` of the `N` rollouts, the stratified
/// allocation) against the uncontrolled diffusion; zero for the uncontrolled diffusion
/// itself. The realised fractions, not the planned shares, make the balance heuristic
/// unbiased, and a component that got no rollout is not part of the density.
pub fn mixture_log_ratio(counts: &[usize], samples: usize, log_ratio: &[f64]) -> f64 {
    if log_ratio.is_empty() {
        return 0.0;
    }
    let n = samples as f64;
    let terms = counts
        .iter()
        .zip(log_ratio)
        .filter(|(c, _)| **c > 0)
        .map(|(c, g)| (*c as f64 / n).ln() + g);
    crate::math::log_sum_exp(terms)
}
