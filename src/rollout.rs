//! Forking sampled rollouts of the plant: the diffusion process of the paper.
//!
//! Rollouts are simulated in batches of [`BATCH`] replicas per Rapier world, in parallel with
//! rayon. Batch `b` always holds rollouts `b*BATCH ..`, and every rollout draws from its own
//! stream, so the result does not depend on the thread count. A rollout that touches a killing
//! set dies there: it is retired from its world and stops costing time.

use crate::plant::{Plant, PlantState, RolloutBatch};
use crate::problem::Problem;
use crate::rng::StreamKey;
use crate::sampler::Proposal;
use parry3d::math::Pose;
use rayon::prelude::*;

/// Replicas per Rapier world. Large enough to amortise the fixed cost of a pipeline step, small
/// enough to balance work across threads.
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
    /// The stream key of the request; each rollout replaces `index` with its own number.
    pub key: StreamKey,
    /// How many leading steps' inputs each rollout keeps (1 gives the control; all steps
    /// give the updated control sequence).
    pub kept_inputs: usize,
    /// Keep the path of the first probe (for recording).
    pub keep_paths: bool,
}

/// One sampled trajectory, reduced to what the estimator and the recorder need.
#[derive(Clone, Debug)]
pub struct Rollout {
    /// `log` of the unnormalised importance weight; `-inf` for a killed rollout.
    pub log_weight: f64,
    /// State cost `phi + sum V dt` (infinite if killed).
    pub state_cost: f64,
    /// The step in which it touched a killing set, if it did.
    pub death_step: Option<usize>,
    /// Inputs `v_k = ubar_k + eps_k` of the first kept steps (`kept x channels`).
    pub inputs: Vec<f64>,
    /// World positions of the first probe, the start included (empty unless requested).
    pub path: Vec<[f32; 3]>,
    /// Index of the proposal component it followed (`None` for the uncontrolled diffusion).
    pub component: Option<usize>,
}

impl Rollout {
    /// The rollout never touched a killing set.
    pub fn alive(&self) -> bool {
        self.death_step.is_none()
    }
}

/// Samples `request.samples` rollouts from `request.start`.
pub fn sample<P: Plant>(problem: &Problem<P>, request: &RolloutRequest) -> Vec<Rollout> {
    let batches = request.samples.div_ceil(BATCH);
    let per_batch: Vec<Vec<Rollout>> = (0..batches)
        .into_par_iter()
        .map_init(
            || problem.plant.batch(BATCH, problem.dt),
            |world, b| simulate_batch(problem, request, world, b),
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
    /// `log q_j/p0` accumulated for each proposal component.
    log_ratio: Vec<f64>,
    rollout: Rollout,
}

fn simulate_batch<P: Plant>(
    problem: &Problem<P>,
    request: &RolloutRequest,
    world: &mut P::Batch,
    b: usize,
) -> Vec<Rollout> {
    let first = b * BATCH;
    let len = BATCH.min(request.samples - first);
    let m = problem.channels();
    let dt = problem.dt;
    let lambda = problem.noise.lambda();
    let proposal = request.proposal;
    let ncomp = proposal.components().len();
    let probes = problem.plant.probes();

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
                    index: index as u64,
                    ..request.key
                }
                .rng(),
                state: request.start.clone(),
                probes: poses,
                alive: !born_dead,
                cost: 0.0,
                log_ratio: vec![0.0; ncomp],
                rollout: Rollout {
                    log_weight: f64::NEG_INFINITY,
                    state_cost: f64::INFINITY,
                    death_step: born_dead.then_some(0),
                    inputs: Vec::with_capacity(request.kept_inputs.min(request.steps) * m),
                    path,
                    component: proposal.component_of(index, request.samples),
                },
            }
        })
        .collect();
    for s in len..world.capacity() {
        world.retire(s);
    }

    // Drifts of every component at the current step, and their `1/2 ubar R ubar`.
    let mut drifts = vec![0.0; ncomp * m];
    let mut quad = vec![0.0; ncomp];
    let mut eps = vec![0.0; m];
    let mut input = vec![0.0; m];
    let mut poses = vec![Pose::IDENTITY; probes.len()];
    let mut alive = slots.iter().filter(|s| s.alive).count();
    let feedback = proposal.has_feedback();

    for k in 0..request.steps {
        if alive == 0 {
            break;
        }
        // Open-loop drifts are shared by the batch; feedback drifts depend on each rollout.
        let refresh = |drifts: &mut [f64], quad: &mut [f64], state: &PlantState| {
            for j in 0..ncomp {
                let d = &mut drifts[j * m..(j + 1) * m];
                proposal.drift_at(j, k, state, d);
                quad[j] = problem.noise.control_cost_rate(d);
            }
        };
        if !feedback {
            refresh(&mut drifts, &mut quad, request.start);
        }
        for (s, slot) in slots.iter_mut().enumerate() {
            if !slot.alive {
                continue;
            }
            if feedback {
                refresh(&mut drifts, &mut quad, &slot.state);
            }
            slot.cost += running_rate(problem, &slot.state, &slot.probes) * dt;
            problem.noise.sample(&mut slot.rng, dt, &mut eps);
            match slot.rollout.component {
                Some(c) => {
                    for i in 0..m {
                        input[i] = drifts[c * m + i] + eps[i];
                    }
                }
                None => input.copy_from_slice(&eps),
            }
            for j in 0..ncomp {
                let d = &drifts[j * m..(j + 1) * m];
                slot.log_ratio[j] += (problem.noise.r_product(d, &input) - quad[j]) * dt / lambda;
            }
            if k < request.kept_inputs {
                slot.rollout.inputs.extend_from_slice(&input);
            }
            world.apply(s, &input);
        }
        world.step();
        for (s, slot) in slots.iter_mut().enumerate() {
            if !slot.alive {
                continue;
            }
            world.read(s, &mut slot.state);
            world.probe_poses(s, &mut poses);
            let killed = problem.dies(&slot.state, &slot.probes, &poses);
            slot.probes.copy_from_slice(&poses);
            if request.keep_paths {
                slot.rollout.path.push(world.trace_point(s, &poses));
            }
            if killed {
                slot.alive = false;
                slot.rollout.death_step = Some(k);
                world.retire(s);
                alive -= 1;
            }
        }
    }

    slots
        .into_iter()
        .enumerate()
        .map(|(s, mut slot)| {
            if slot.alive {
                let state_cost = slot.cost + problem.terminal_cost(world, s, &slot.state);
                slot.rollout.state_cost = state_cost;
                slot.rollout.log_weight =
                    -state_cost / lambda - mixture_log_ratio(proposal, &slot.log_ratio);
            }
            slot.rollout
        })
        .collect()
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
        for (shape, pose) in problem.plant.probes().iter().zip(probes) {
            rate += costs.hazards.potential_rate(&**shape, pose);
        }
    }
    rate
}

/// `log sum_j share_j q_j/p0`: the log density ratio of the mixture against the uncontrolled
/// diffusion (zero for the uncontrolled diffusion itself).
fn mixture_log_ratio(proposal: &Proposal, log_ratio: &[f64]) -> f64 {
    if log_ratio.is_empty() {
        return 0.0;
    }
    let terms = proposal
        .components()
        .iter()
        .zip(log_ratio)
        .map(|(c, g)| c.share.ln() + g);
    crate::estimator::log_sum_exp(terms)
}
