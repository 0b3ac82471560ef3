//! Forking sampled rollouts of the plant: the diffusion process of the paper.
//!
//! Rollouts are simulated in batches of replicas per Rapier world ([`Plant::batch_size`], at
//! most [`BATCH`]), in parallel with rayon. Batch `b` always holds the same rollouts, and every
//! rollout draws from its own stream, so the result does not depend on the thread count. A rollout that touches a killing
//! set dies there: it is retired from its world and stops costing time.

use crate::plant::{Plant, PlantState, RolloutBatch};
use crate::problem::Problem;
use crate::rng::StreamKey;
use crate::sampler::{NoiseShaping, Proposal};
use parry3d::math::Pose;
use rayon::prelude::*;

/// Replicas per Rapier world at most (and for plants whose world step has a fixed cost). Large
/// enough to amortise the fixed cost of a pipeline step, small enough to balance work across
/// threads.
pub const BATCH: usize = 64;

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
    /// No noise: each rollout follows its component's law deterministically (a sampler's
    /// line search). Rollout `i`'s action is then `state_cost + lambda log_ratios[j]` for its
    /// component `j` (see [`Rollout::action`]).
    pub noise_free: bool,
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
    let size = problem.plant.batch_size(request.samples);
    let batches = request.samples.div_ceil(size);
    let counts = request.proposal.counts(request.samples);
    let per_batch: Vec<Vec<Rollout>> = (0..batches)
        .into_par_iter()
        .map_init(
            // A world no larger than the request: an arm's retired slots still cost a step.
            || problem.plant.batch(size, problem.dt),
            |world, b| simulate_batch(problem, request, &counts, world, b * size),
        )
        .collect();
    per_batch.into_iter().flatten().collect()
}

/// Per-slot bookkeeping of one batch.
struct Slot {
    rng: rand_chacha::ChaCha8Rng,
    state: PlantState,
    probes: Vec<Pose>,
    alive: bool,
    cost: f64,
    rollout: Rollout,
}

/// Whether every value is finite and within the f32 range the Rapier plant computes in.
pub(crate) fn representable(values: &[f64]) -> bool {
    values.iter().all(|x| x.abs() <= f32::MAX as f64)
}

/// Whether every coordinate of a state is finite.
pub(crate) fn finite(state: &PlantState) -> bool {
    state.q.iter().chain(&state.v).all(|x| x.is_finite())
}

fn simulate_batch<P: Plant>(
    problem: &Problem<P>,
    request: &RolloutRequest,
    counts: &[usize],
    world: &mut P::Batch,
    first: usize,
) -> Vec<Rollout> {
    let len = (request.samples - first).min(world.capacity());
    let m = problem.channels();
    let dt = problem.dt;
    let lambda = problem.noise.lambda();
    let proposal = request.proposal;
    let ncomp = proposal.components().len();
    let probes = problem.plant.probes();
    let kept = request.kept_inputs.min(request.steps);
    let n = request.start.q.len() + request.start.v.len();

    let mut slots: Vec<Slot> = (0..len)
        .map(|s| {
            let index = first + s;
            world.restore(s, request.start);
            let mut poses = vec![Pose::IDENTITY; probes.len()];
            world.probe_poses(s, &mut poses);
            let born_dead = problem.dies(request.start, &poses, &poses);
            if born_dead {
                world.retire(s);
            }
            let mut path = Vec::new();
            if request.keep_paths {
                path.reserve(request.steps + 1);
                path.push(world.trace_point(s, &poses));
            }
            Slot {
                rng: StreamKey {
                    index: request.key.index + index as u64,
                    ..request.key
                }
                .rng(),
                state: request.start.clone(),
                probes: poses,
                alive: !born_dead,
                cost: 0.0,
                rollout: Rollout {
                    log_weight: f64::NEG_INFINITY,
                    state_cost: f64::INFINITY,
                    death_step: born_dead.then_some(0),
                    diverged: false,
                    inputs: Vec::with_capacity(kept * m),
                    noise: Vec::with_capacity(kept * m),
                    states: if request.keep_states {
                        Vec::with_capacity((request.steps + 1) * n)
                    } else {
                        Vec::new()
                    },
                    path,
                    component: proposal.component_of(index, request.samples),
                    log_ratios: vec![0.0; ncomp],
                },
            }
        })
        .collect();
    for s in len..world.capacity() {
        world.retire(s);
    }

    // Drifts of every component at the current step.
    let mut drifts = vec![0.0; ncomp * m];
    let mut eps = vec![0.0; m];
    let mut input = vec![0.0; m];
    let mut poses = vec![Pose::IDENTITY; probes.len()];
    let mut alive = slots.iter().filter(|s| s.alive).count();
    let feedback = proposal.has_feedback();
    let scales: Vec<f64> = proposal
        .components()
        .iter()
        .map(|c| c.noise_scale)
        .collect();

    for k in 0..request.steps {
        if alive == 0 {
            break;
        }
        // Open-loop drifts are shared by the batch; feedback drifts depend on each rollout.
        let refresh = |drifts: &mut [f64], state: &PlantState| {
            for j in 0..ncomp {
                proposal.drift_at(j, k, state, &mut drifts[j * m..(j + 1) * m]);
            }
        };
        if !feedback {
            refresh(&mut drifts, request.start);
        }
        for (s, slot) in slots.iter_mut().enumerate() {
            if !slot.alive {
                continue;
            }
            if feedback {
                refresh(&mut drifts, &slot.state);
            }
            if request.keep_states {
                let r = &mut slot.rollout.states;
                r.extend_from_slice(&slot.state.q);
                r.extend_from_slice(&slot.state.v);
            }
            slot.cost += running_rate(problem, &slot.state, &slot.probes) * dt;
            if request.noise_free {
                eps.fill(0.0);
            } else {
                problem.noise.sample(&mut slot.rng, dt, &mut eps);
            }
            match slot.rollout.component {
                Some(c) => {
                    let widen = scales[c].sqrt();
                    for e in eps.iter_mut() {
                        *e *= widen;
                    }
                    if let Some(shaping) = &proposal.components()[c].shaping {
                        shaping.transform(k, &mut eps);
                    }
                    for i in 0..m {
                        input[i] = drifts[c * m + i] + eps[i];
                    }
                }
                None => input.copy_from_slice(&eps),
            }
            for j in 0..ncomp {
                let d = &drifts[j * m..(j + 1) * m];
                let shaping = proposal.components()[j].shaping.as_ref();
                slot.rollout.log_ratios[j] +=
                    step_log_ratio(problem, d, scales[j], shaping.map(|s| (s, k)), &input);
            }
            if !representable(&input) {
                // Rapier works in f32: an input beyond its range would be silently lost.
                slot.alive = false;
                slot.rollout.death_step = Some(k);
                slot.rollout.diverged = true;
                world.retire(s);
                alive -= 1;
                continue;
            }
            if k < kept {
                slot.rollout.inputs.extend_from_slice(&input);
                slot.rollout.noise.extend_from_slice(&eps);
            }
            world.apply(s, &input);
        }
        world.step();
        for (s, slot) in slots.iter_mut().enumerate() {
            if !slot.alive {
                continue;
            }
            world.read(s, &mut slot.state);
            // A diverging plant dies before its non-finite poses reach the kill queries (an
            // AABB test with NaN bounds says "no contact").
            let diverged = !finite(&slot.state) || !slot.cost.is_finite();
            let killed = diverged || {
                world.probe_poses(s, &mut poses);
                problem.dies(&slot.state, &slot.probes, &poses)
            };
            if !diverged {
                slot.probes.copy_from_slice(&poses);
                if request.keep_paths {
                    slot.rollout.path.push(world.trace_point(s, &poses));
                }
            }
            if killed {
                slot.alive = false;
                slot.rollout.death_step = Some(k);
                slot.rollout.diverged = diverged;
                world.retire(s);
                alive -= 1;
            }
        }
    }

    let lambda_inv = 1.0 / lambda;
    slots
        .into_iter()
        .enumerate()
        .map(|(s, mut slot)| {
            if slot.alive {
                let state_cost = slot.cost + problem.terminal_cost(world, s, &slot.state);
                let log_weight = -state_cost * lambda_inv
                    - mixture_log_ratio(counts, request.samples, &slot.rollout.log_ratios);
                if log_weight.is_finite() {
                    slot.rollout.state_cost = state_cost;
                    slot.rollout.log_weight = log_weight;
                    if request.keep_states {
                        let r = &mut slot.rollout.states;
                        r.extend_from_slice(&slot.state.q);
                        r.extend_from_slice(&slot.state.v);
                    }
                } else {
                    slot.rollout.death_step = Some(request.steps.saturating_sub(1));
                    slot.rollout.diverged = true;
                }
            }
            slot.rollout
        })
        .collect()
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

/// Running cost rate `V` at a state: state costs plus the potentials the probes overlap.
pub(crate) fn running_rate<P: Plant>(
    problem: &Problem<P>,
    state: &PlantState,
    probes: &[Pose],
) -> f64 {
    let costs = &problem.costs;
    let mut rate = costs.running_rate(state) + problem.plant.penalty_rate(state);
    if !costs.hazards.potentials.is_empty() {
        for ((shape, bounds), pose) in problem.probes().iter().zip(probes) {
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
    crate::estimator::log_sum_exp(terms)
}
