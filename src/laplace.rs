//! The Laplace approximation: the deterministic paths that minimise the action.
//!
//! `J ~ -lambda log sum_beta exp(-S_beta/lambda)` over the local minimisers `beta` of
//! `S = phi + sum_k (1/2 u_k^T R u_k + V(x_k)) dt` among the control sequences whose
//! noise-free rollout of the plant stays alive. The minimisers are found from the plant, costs
//! and obstacles alone:
//!
//! 1. candidates: random piecewise-constant control sequences (plus the warm starts), rolled
//!    out noise-free in the same Rapier worlds as the sampled rollouts; the survivors are
//!    starts, picked greedily by action among paths far enough apart to be different modes;
//! 2. each start is refined by L-BFGS on `S + mu B`, where `B = sum_k b(clearance_k)` is a
//!    log barrier on the swept clearance to the killing sets (so the minimiser can approach a
//!    slit's edge without crossing it), with `mu` decreasing in stages; gradients are finite
//!    differences of rollouts, computed as one parallel batch;
//! 3. refined paths that end up within `merge_distance` of a better one are merged.

use crate::engine::{At, Driver, Fate, Start};
use crate::math::log_sum_exp;
use crate::plant::{Plant, PlantState, RolloutBatch, Transition};
use crate::problem::Problem;
use crate::proposal::Component;
use crate::rng::{Purpose, StreamKey};
use crate::rollout::running_rate;
use nalgebra::{DMatrix, DVector, DVectorView};

use rand::Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;
use std::time::Instant;

/// How hard the mode search works.
#[derive(Clone, Debug)]
pub struct LaplaceSettings {
    /// Random candidate sequences tried as starts.
    pub candidates: usize,
    /// Constant pieces of a candidate sequence.
    pub pieces: usize,
    /// Largest number of modes kept.
    pub max_modes: usize,
    /// L-BFGS iterations per barrier stage.
    pub iterations: usize,
    /// L-BFGS iterations for a warm start (the last control step's mode, one stage).
    pub warm_iterations: usize,
    /// Range of the clearance barrier (m): obstacles farther than this do not act on a path.
    pub barrier_range: f64,
    /// Paths whose coordinates never differ by more than this are one mode (state units); the
    /// search also merges paths closer than a sixteenth of the candidates' spread.
    pub merge_distance: f64,
}

impl Default for LaplaceSettings {
    fn default() -> Self {
        Self {
            candidates: 1024,
            pieces: 4,
            max_modes: 4,
            iterations: 25,
            warm_iterations: 8,
            barrier_range: 0.1,
            merge_distance: 0.05,
        }
    }
}

/// Barrier weights of the refinement's stages, in units of lambda: the path is first kept
/// well clear of the killing sets, then let approach them.
const STAGES: [f64; 3] = [1e-1, 1e-2, 1e-3];

/// One deterministic path that locally minimises the action.
#[derive(Clone, Debug)]
pub struct Mode {
    /// The control sequence (`steps x channels`).
    pub controls: Vec<f64>,
    /// Its action `S`.
    pub action: f64,
    /// The states along the path, the start included (`steps + 1` states).
    pub states: Vec<PlantState>,
    /// World positions of the plant's first probe along the path (what a recording draws).
    pub trace: Vec<[f32; 3]>,
}

/// Each mode's share of a mixture over them: its Laplace weight `exp(-S/lambda)` normalised
/// over the modes, but at least `floor` (the weights are off by the modes' fluctuation terms,
/// and a mode that gets no samples cannot show that it matters). Any shares keep `psi`
/// unbiased; they only move samples between the modes.
pub fn mode_shares(modes: &[Mode], lambda: f64, floor: f64) -> Vec<f64> {
    let best = modes.iter().map(|m| m.action).fold(f64::INFINITY, f64::min);
    let weights: Vec<f64> = modes
        .iter()
        .map(|m| (-(m.action - best) / lambda).exp())
        .collect();
    let total: f64 = weights.iter().sum();
    weights.iter().map(|w| (w / total).max(floor)).collect()
}

/// The Laplace approximation at one state.
#[derive(Clone, Debug, Default)]
pub struct Laplace {
    /// Modes, best first.
    pub modes: Vec<Mode>,
    /// `-lambda log sum exp(-S/lambda)`; infinite when no alive path was found.
    pub cost_to_go: f64,
}

/// A noise-free rollout of one control sequence.
struct Trajectory {
    /// `S`, infinite if the path was killed.
    action: f64,
    /// `sum_k b(clearance_k)` (0 without a barrier range).
    barrier: f64,
    path: Vec<PlantState>,
    /// The first probe's world positions along `path`.
    trace: Vec<[f32; 3]>,
    /// `(action, barrier)` accumulated after each step along `path`: where a rollout that
    /// differs from this one only from step `k` on can resume ([`Resume`]).
    sums: Vec<(f64, f64)>,
}

/// Where a noise-free rollout starts: step `step` of a known path, in `state`, with the
/// action and barrier that path had accumulated by then. A finite-difference perturbation of
/// step `k`'s input leaves the first `k` steps unchanged, so its rollout resumes there: the
/// same operations in the same order from a restored state (restores are exact), hence the
/// same numbers as a rollout from the start, at about half the cost of a gradient.
#[derive(Clone, Copy)]
struct Resume<'a> {
    step: usize,
    state: &'a PlantState,
    action: f64,
    barrier: f64,
}

/// `b(d) = -log(d/r) + d/r - 1` for `d < r`: zero with zero slope at the range `r`.
fn barrier(d: f64, range: f64) -> f64 {
    if d >= range {
        0.0
    } else if d <= 0.0 {
        f64::INFINITY
    } else {
        -(d / range).ln() + d / range - 1.0
    }
}

/// Rolls out each law noise-free from `start`, in parallel batches of one world each.
fn simulate<P: Plant, L: NoiseFreeLaw>(
    problem: &Problem<P>,
    start: &PlantState,
    steps: usize,
    sequences: &[L],
    barrier_range: Option<f64>,
    keep_paths: bool,
) -> Vec<Trajectory> {
    let from_start = Resume {
        step: 0,
        state: start,
        action: 0.0,
        barrier: 0.0,
    };
    let resumes = vec![from_start; sequences.len()];
    simulate_from(
        problem,
        steps,
        sequences,
        &resumes,
        barrier_range,
        keep_paths,
    )
}

/// [`simulate`] with each sequence resuming where `resumes` says (paths, when kept, begin
/// there).
fn simulate_from<P: Plant, L: NoiseFreeLaw>(
    problem: &Problem<P>,
    steps: usize,
    sequences: &[L],
    resumes: &[Resume],
    barrier_range: Option<f64>,
    keep_paths: bool,
) -> Vec<Trajectory> {
    let size = problem.plant.batch_size(sequences.len());
    let chunks: Vec<(&[L], &[Resume])> = sequences.chunks(size).zip(resumes.chunks(size)).collect();
    chunks
        .par_iter()
        .map_init(
            // No larger than the request: a warm restart's one path needs one replica.
            || problem.plant.batch(size, problem.dt),
            |world, (chunk, resumes)| {
                simulate_batch(
                    problem,
                    steps,
                    chunk,
                    resumes,
                    barrier_range,
                    keep_paths,
                    world,
                )
            },
        )
        .flatten()
        .collect()
}

/// What a noise-free rollout follows: a control sequence (`steps x channels`), or a
/// proposal's component (its drift corrected by its feedback). The one noise-free evaluator
/// of actions (`simulate`) serves the mode search and the samplers' line searches alike.
pub trait NoiseFreeLaw: Sync {
    /// The input at `step` in `state` (`out.len()` channels).
    fn input(&self, step: usize, state: &PlantState, out: &mut [f64]);
}

impl NoiseFreeLaw for Vec<f64> {
    fn input(&self, step: usize, _state: &PlantState, out: &mut [f64]) {
        let m = out.len();
        out.copy_from_slice(&self[step * m..(step + 1) * m]);
    }
}

impl NoiseFreeLaw for Component {
    fn input(&self, step: usize, state: &PlantState, out: &mut [f64]) {
        self.input_at(step, state, out);
    }
}

/// The action `S` of each law's noise-free rollout from `start` over `steps` (infinite for
/// one that dies).
pub fn noise_free_actions<P: Plant, L: NoiseFreeLaw>(
    problem: &Problem<P>,
    start: &PlantState,
    steps: usize,
    laws: &[L],
) -> Vec<f64> {
    simulate(problem, start, steps, laws, None, false)
        .into_iter()
        .map(|t| t.action)
        .collect()
}

/// Noise-free rollouts of one batch, as the replica engine drives them.
struct NoiseFree<'a, P: Plant, L> {
    problem: &'a Problem<P>,
    chunk: &'a [L],
    barrier_range: Option<f64>,
    keep_paths: bool,
    out: Vec<Trajectory>,
}

impl<P: Plant, L: NoiseFreeLaw> Driver<P> for NoiseFree<'_, P, L> {
    fn problem(&self) -> &Problem<P> {
        self.problem
    }

    fn started(&mut self, at: &At<P::Batch>, dead: bool) {
        let t = &mut self.out[at.slot];
        if dead {
            t.action = f64::INFINITY;
        }
        if self.keep_paths {
            t.trace.push(at.world.trace_point(at.slot, at.poses));
        }
    }

    fn input(&mut self, at: &At<P::Batch>, input: &mut [f64]) -> bool {
        let problem = self.problem;
        self.chunk[at.slot].input(at.step, at.state, input);
        self.out[at.slot].action +=
            (problem.noise.control_cost_rate(input) + running_rate(problem, at)) * problem.dt;
        true
    }

    fn stepped(&mut self, at: &At<P::Batch>, step: &Transition, fate: Fate) {
        let t = &mut self.out[at.slot];
        if fate != Fate::Alive {
            t.action = f64::INFINITY;
        } else if let Some(range) = self.barrier_range {
            let problem = self.problem;
            let clearance =
                problem
                    .costs
                    .hazards
                    .clearance(problem.probes(), step.from, step.to, range);
            t.barrier += barrier(clearance, range);
        }
        if self.keep_paths {
            t.path.push(at.state.clone());
            t.trace.push(at.world.trace_point(at.slot, at.poses));
            t.sums.push((t.action, t.barrier));
        }
    }
}

fn simulate_batch<P: Plant, L: NoiseFreeLaw>(
    problem: &Problem<P>,
    steps: usize,
    chunk: &[L],
    resumes: &[Resume],
    barrier_range: Option<f64>,
    keep_paths: bool,
    world: &mut P::Batch,
) -> Vec<Trajectory> {
    let out = resumes
        .iter()
        .map(|resume| Trajectory {
            action: resume.action,
            barrier: resume.barrier,
            path: if keep_paths {
                vec![resume.state.clone()]
            } else {
                Vec::new()
            },
            trace: Vec::new(),
            sums: if keep_paths {
                vec![(resume.action, resume.barrier)]
            } else {
                Vec::new()
            },
        })
        .collect();
    let mut driver = NoiseFree {
        problem,
        chunk,
        barrier_range,
        keep_paths,
        out,
    };
    let starts: Vec<Start> = resumes
        .iter()
        .map(|r| Start {
            step: r.step,
            state: r.state,
        })
        .collect();
    let ended = crate::engine::run(world, &starts, steps, true, &mut driver);
    let mut out = driver.out;
    for (s, (t, state)) in out.iter_mut().zip(&ended.states).enumerate() {
        if t.action.is_finite() {
            t.action += problem.terminal_cost(world, s, state);
        }
    }
    out
}

/// Largest coordinate difference between two paths.
fn path_distance(a: &[PlantState], b: &[PlantState]) -> f64 {
    a.iter()
        .zip(b)
        .flat_map(|(x, y)| x.q.iter().zip(&y.q).map(|(p, q)| (p - q).abs()))
        .fold(0.0, f64::max)
}

/// Finds the modes at `start` for rollouts of `steps` steps. `warm` sequences (the last
/// control step's modes, shifted) lead their clusters and are refined in one barrier stage.
pub fn laplace<P: Plant>(
    problem: &Problem<P>,
    start: &PlantState,
    steps: usize,
    warm: &[Vec<f64>],
    settings: &LaplaceSettings,
    key: StreamKey,
) -> Laplace {
    let m = problem.channels();
    let len = steps * m;
    let mut rng = StreamKey {
        purpose: Purpose::Proposal,
        ..key
    }
    .rng();
    let mut candidates: Vec<Vec<f64>> = warm.iter().map(|w| resized(w, len)).collect();
    let base = resting_sequence(problem, start, steps);
    candidates.push(base.clone());
    // With warm modes the random candidates only look for modes that appeared since.
    let fresh = if warm.is_empty() {
        settings.candidates
    } else {
        settings.candidates / 4
    };
    candidates.extend(random_sequences(
        problem,
        &base,
        steps,
        settings.pieces,
        fresh,
        &mut rng,
    ));
    let tried = simulate(problem, start, steps, &candidates, None, true);
    let alive: Vec<(usize, &Trajectory)> = tried
        .iter()
        .enumerate()
        .filter(|(_, t)| t.action.is_finite())
        .collect();
    if alive.is_empty() {
        return Laplace {
            modes: Vec::new(),
            cost_to_go: f64::INFINITY,
        };
    }
    let paths: Vec<&[PlantState]> = alive.iter().map(|(_, t)| &t.path[..]).collect();
    let actions: Vec<f64> = alive.iter().map(|(_, t)| t.action).collect();
    let warm_member: Vec<bool> = alive.iter().map(|(i, _)| *i < warm.len()).collect();
    let alive_sequences: Vec<&[f64]> = alive.iter().map(|(i, _)| &candidates[*i][..]).collect();
    let (clusters, cut) = cluster_starts(
        &paths,
        &actions,
        &warm_member,
        2 * settings.max_modes,
        settings.merge_distance,
        |pairs| killed_between(problem, start, steps, &alive_sequences, pairs),
    );
    let lambda = problem.noise.lambda();
    // With warm modes (closed loop after the first step) the search refines them and the
    // best fresh cluster only, each with the warm budget (one barrier stage): a new mode that
    // appears is found within a few steps, becomes a warm start and is refined further
    // there. Refining every fresh cluster fully, most of which merge into a known mode, was
    // the search's cost on an arm (6.7 s of a 6.7 s control step).
    let warm_step = !warm.is_empty();
    let clusters: Vec<usize> = if warm_step {
        let fresh = clusters.iter().copied().find(|&c| !warm_member[c]);
        clusters
            .iter()
            .copied()
            .filter(|&c| warm_member[c] || Some(c) == fresh)
            .collect()
    } else {
        clusters
    };
    let mut refined: Vec<Mode> = clusters
        .par_iter()
        .filter_map(|&c| {
            let x = candidates[alive[c].0].clone();
            if warm_step {
                refine_last_stage(problem, start, steps, x, settings)
            } else {
                refine_fully(problem, start, steps, x, settings, None)
            }
        })
        .collect();
    refined.sort_by(|a, b| a.action.total_cmp(&b.action));
    // Refined starts of one mode agree only as far as the optimiser converged: a quarter of
    // the cluster separation tells them apart from distinct modes.
    let merge = settings.merge_distance.max(0.25 * cut);
    let mut modes: Vec<Mode> = Vec::new();
    for mode in refined {
        if modes.len() < settings.max_modes
            && modes
                .iter()
                .all(|k| !same_mode(problem, start, k, &mode, merge))
        {
            modes.push(mode);
        }
    }
    // A mode 30 lambda above the best weighs less than 1e-13 of it: neither J nor the
    // sampler can tell it is there.
    let best = modes.first().map_or(f64::INFINITY, |k| k.action);
    modes.retain(|k| k.action - best <= 30.0 * lambda);
    let cost_to_go = -lambda * log_sum_exp(modes.iter().map(|k| -k.action / lambda));
    Laplace { modes, cost_to_go }
}

/// The sequence that holds the plant where it is: the start's holding input (gravity
/// compensation, [`crate::plant::holding_input`]) at every step, or zero. Searches perturb it,
/// not zero: an arm under gravity that no candidate holds up falls into its limits, and the
/// noise's scale is far below the torques that would catch it.
pub fn resting_sequence<P: Plant>(
    problem: &Problem<P>,
    start: &PlantState,
    steps: usize,
) -> Vec<f64> {
    holding_sequence(problem, start, steps).unwrap_or_else(|| vec![0.0; steps * problem.channels()])
}

/// The start's holding input at every step, `None` for a plant that rests without input.
pub fn holding_sequence<P: Plant>(
    problem: &Problem<P>,
    start: &PlantState,
    steps: usize,
) -> Option<Vec<f64>> {
    let hold = crate::plant::holding_input(&problem.plant, start, problem.dt)?;
    Some((0..steps).flat_map(|_| hold.iter().copied()).collect())
}

/// The noise-free path of one control sequence from `start` (`steps + 1` states, fewer if it
/// died on the way).
pub fn noise_free_path<P: Plant>(
    problem: &Problem<P>,
    start: &PlantState,
    steps: usize,
    sequence: &[f64],
) -> Vec<PlantState> {
    let sequences = [sequence.to_vec()];
    simulate(problem, start, steps, &sequences, None, true)
        .pop()
        .map(|t| t.path)
        .unwrap_or_default()
}

/// `count` random piecewise-constant perturbations of `base` (`steps x m`) of `pieces`
/// pieces: piece values on the scale of what the diffusion itself covers in a piece, times a
/// factor drawn log-uniformly from 1 to 10 per sequence, so that far openings are tried.
fn random_sequences<P: Plant>(
    problem: &Problem<P>,
    base: &[f64],
    steps: usize,
    pieces: usize,
    count: usize,
    rng: &mut impl Rng,
) -> Vec<Vec<f64>> {
    let m = problem.channels();
    let pieces = pieces.clamp(1, steps);
    let piece_time = steps as f64 * problem.dt / pieces as f64;
    let scale: Vec<f64> = (0..m)
        .map(|c| (problem.noise.nu()[(c, c)] / piece_time).sqrt())
        .collect();
    (0..count)
        .map(|_| {
            let factor = 10f64.powf(rng.random::<f64>());
            let values: Vec<f64> = (0..pieces * m)
                .map(|i| factor * scale[i % m] * rng.sample::<f64, _>(StandardNormal))
                .collect();
            (0..steps * m)
                .map(|i| {
                    let p = (i / m * pieces / steps).min(pieces - 1);
                    base[i] + values[p * m + i % m]
                })
                .collect()
        })
        .collect()
}

/// A cheap mode search: `count` random piecewise-constant sequences (as the Laplace search's
/// first stage) rolled out noise-free from `start`, grouped into regions of path space as the
/// Laplace search groups them (paths through different openings apart); the surviving sequence
/// of lowest action in each region, best first, at most `max`. No refinement: a sampler that
/// adapts takes it from there. Empty if none survives. Also returns the distance below which
/// refined paths are one mode (as in [`laplace`]).
pub fn distinct_random_sequences<P: Plant>(
    problem: &Problem<P>,
    start: &PlantState,
    steps: usize,
    count: usize,
    settings: &LaplaceSettings,
    key: StreamKey,
) -> (Vec<Vec<f64>>, f64) {
    let mut rng = StreamKey {
        purpose: Purpose::Proposal,
        ..key
    }
    .rng();
    let base = resting_sequence(problem, start, steps);
    let mut candidates = random_sequences(problem, &base, steps, settings.pieces, count, &mut rng);
    let tried = simulate(problem, start, steps, &candidates, None, true);
    let alive: Vec<usize> = (0..tried.len())
        .filter(|&i| tried[i].action.is_finite())
        .collect();
    if alive.is_empty() {
        return (Vec::new(), settings.merge_distance);
    }
    let paths: Vec<&[PlantState]> = alive.iter().map(|&i| &tried[i].path[..]).collect();
    let actions: Vec<f64> = alive.iter().map(|&i| tried[i].action).collect();
    let alive_sequences: Vec<&[f64]> = alive.iter().map(|&i| &candidates[i][..]).collect();
    let (leaders, cut) = cluster_starts(
        &paths,
        &actions,
        &vec![false; alive.len()],
        settings.max_modes,
        settings.merge_distance,
        |pairs| killed_between(problem, start, steps, &alive_sequences, pairs),
    );
    let sequences = leaders
        .into_iter()
        .map(|l| std::mem::take(&mut candidates[alive[l]]))
        .collect();
    (sequences, settings.merge_distance.max(0.25 * cut))
}

/// For each pair of control sequences, whether the sequence halfway between them survives
/// noise-free: no killing set lies between their paths (always, without killing sets).
fn halfway_survives<P: Plant>(
    problem: &Problem<P>,
    start: &PlantState,
    steps: usize,
    pairs: &[(&[f64], &[f64])],
) -> Vec<bool> {
    if problem.costs.hazards.killing.is_empty() || pairs.is_empty() {
        return vec![true; pairs.len()];
    }
    let midpoints: Vec<Vec<f64>> = pairs
        .iter()
        .map(|(a, b)| a.iter().zip(*b).map(|(x, y)| 0.5 * (x + y)).collect())
        .collect();
    simulate(problem, start, steps, &midpoints, None, false)
        .iter()
        .map(|t| t.action.is_finite())
        .collect()
}

/// For each pair of candidates (indices into `sequences`), whether a killing set lies between
/// them ([`halfway_survives`]): two modes however close their paths run.
fn killed_between<P: Plant>(
    problem: &Problem<P>,
    start: &PlantState,
    steps: usize,
    sequences: &[&[f64]],
    pairs: &[(usize, usize)],
) -> Vec<bool> {
    let pairs: Vec<(&[f64], &[f64])> = pairs
        .iter()
        .map(|&(a, b)| (sequences[a], sequences[b]))
        .collect();
    halfway_survives(problem, start, steps, &pairs)
        .into_iter()
        .map(|alive| !alive)
        .collect()
}

/// Whether two refined paths from `start` are one mode: no coordinate of their states
/// differs by more than `merge` anywhere along them, and no killing set lies between them
/// (the control sequence halfway between survives). `merge` grows with the spread of the
/// search's candidates; two openings closer than that are still two modes.
pub fn same_mode<P: Plant>(
    problem: &Problem<P>,
    start: &PlantState,
    a: &Mode,
    b: &Mode,
    merge: f64,
) -> bool {
    if path_distance(&a.states, &b.states) > merge {
        return false;
    }
    let steps = a.controls.len() / problem.channels().max(1);
    halfway_survives(problem, start, steps, &[(&a.controls[..], &b.controls[..])])[0]
}

fn resized(w: &[f64], len: usize) -> Vec<f64> {
    let mut v = w.to_vec();
    v.resize(len, 0.0);
    v
}

/// Groups alive candidate paths into regions of path space and returns the best candidate
/// (lowest action; a warm start where the cluster has one) of each, best first, at most
/// `max`, with the separation used. The regions
/// are single-linkage clusters: the minimum spanning tree of the paths (distance: largest
/// coordinate difference, on about 20 points per path) cut at its edges longer than half its
/// longest edge, and at every edge longer than `min_cut` whose two ends `separated` says a
/// killing set lies between. Paths through different openings of a wall form clusters
/// separated by about the wall between them; paths through one opening link up in small
/// steps. The length rule alone merged two adjacent openings whenever a third, farther one
/// made the longest edge: a search from one start found one, two or three of three openings
/// depending on its seed.
fn cluster_starts(
    paths: &[&[PlantState]],
    actions: &[f64],
    warm: &[bool],
    max: usize,
    min_cut: f64,
    separated: impl Fn(&[(usize, usize)]) -> Vec<bool>,
) -> (Vec<usize>, f64) {
    let n = paths.len();
    let stride = (paths[0].len() / 20).max(1);
    let sub: Vec<Vec<&Vec<f64>>> = paths
        .iter()
        .map(|p| p.iter().step_by(stride).map(|s| &s.q).collect())
        .collect();
    let dist = |i: usize, j: usize| -> f64 {
        sub[i]
            .iter()
            .zip(&sub[j])
            .flat_map(|(x, y)| x.iter().zip(y.iter()).map(|(p, q)| (p - q).abs()))
            .fold(0.0, f64::max)
    };
    // Prim's algorithm on the dense graph.
    let mut in_tree = vec![false; n];
    let mut best = vec![f64::INFINITY; n];
    let mut parent = vec![0usize; n];
    let mut edges: Vec<(usize, usize, f64)> = Vec::with_capacity(n.saturating_sub(1));
    best[0] = 0.0;
    for _ in 0..n {
        let i = (0..n)
            .filter(|&i| !in_tree[i])
            .min_by(|&a, &b| best[a].total_cmp(&best[b]))
            .unwrap();
        in_tree[i] = true;
        if i != 0 {
            edges.push((parent[i], i, best[i]));
        }
        for j in 0..n {
            if !in_tree[j] {
                let d = dist(i, j);
                if d < best[j] {
                    best[j] = d;
                    parent[j] = i;
                }
            }
        }
    }
    let longest = edges.iter().map(|e| e.2).fold(0.0, f64::max);
    let cut = min_cut.max(0.5 * longest);
    let tested: Vec<usize> = (0..edges.len())
        .filter(|&e| edges[e].2 > min_cut && edges[e].2 <= cut)
        .collect();
    let pairs: Vec<(usize, usize)> = tested.iter().map(|&e| (edges[e].0, edges[e].1)).collect();
    let mut apart = vec![false; edges.len()];
    for (&e, split) in tested.iter().zip(separated(&pairs)) {
        apart[e] = split;
    }
    let mut root: Vec<usize> = (0..n).collect();
    fn find(root: &mut [usize], i: usize) -> usize {
        let mut r = i;
        while root[r] != r {
            r = root[r];
        }
        root[i] = r;
        r
    }
    for (&(a, b, d), apart) in edges.iter().zip(apart) {
        if d <= cut && !apart {
            let (ra, rb) = (find(&mut root, a), find(&mut root, b));
            root[ra] = rb;
        }
    }
    let mut leaders: Vec<usize> = Vec::new();
    let mut seen: Vec<usize> = Vec::new();
    // Warm members first (they lead their cluster), then by action.
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&a, &b| {
        warm[b]
            .cmp(&warm[a])
            .then(actions[a].total_cmp(&actions[b]))
    });
    for i in order {
        let r = find(&mut root, i);
        if !seen.contains(&r) {
            seen.push(r);
            leaders.push(i);
        }
    }
    leaders.sort_by(|&a, &b| actions[a].total_cmp(&actions[b]));
    leaders.truncate(max);
    (leaders, cut)
}

/// The uniform offsets a warm start tries, in units of the diffusion's velocity scale: a
/// geometric series (ratio 1.5) fine enough to bring a path that one step's noise pushed off
/// its mode back through an opening narrower than that noise (the delayed choice's 0.1 wide
/// openings against a step's 0.14: a coarser set of eight offsets missed in one step of five,
/// and each miss costs a full mode search).
const WARM_OFFSETS: [f64; 14] = [
    0.005, 0.0075, 0.011, 0.017, 0.025, 0.038, 0.057, 0.085, 0.13, 0.19, 0.29, 0.43, 0.65, 1.0,
];

/// The noise-free path of one control sequence as a mode, unrefined; `None` if it dies.
pub fn unrefined<P: Plant>(
    problem: &Problem<P>,
    start: &PlantState,
    steps: usize,
    sequence: Vec<f64>,
) -> Option<Mode> {
    let t = simulate(
        problem,
        start,
        steps,
        std::slice::from_ref(&sequence),
        None,
        true,
    )
    .pop()?;
    t.action.is_finite().then_some(Mode {
        controls: sequence,
        action: t.action,
        states: t.path,
        trace: t.trace,
    })
}

/// Re-optimises one warm control sequence (one barrier stage of `warm_iterations`): the cheap
/// update of a known mode after the state moved a little. `None` if it no longer survives.
pub fn refine_warm<P: Plant>(
    problem: &Problem<P>,
    start: &PlantState,
    steps: usize,
    warm: &[f64],
    settings: &LaplaceSettings,
) -> Option<Mode> {
    let m = problem.channels();
    let base = resized(warm, steps * m);
    // The plant moved off the mode's path: next to the shifted sequence try it with uniform
    // offsets per channel (fractions of the diffusion's velocity scale over the horizon), so
    // that a mode through a narrow opening is found again without a fresh search.
    let horizon = steps as f64 * problem.dt;
    let mut tries = vec![base.clone()];
    for c in 0..m {
        let scale = (problem.noise.nu()[(c, c)] / horizon).sqrt();
        for f in WARM_OFFSETS.iter().flat_map(|f| [-f, *f]) {
            let mut x = base.clone();
            x.iter_mut()
                .skip(c)
                .step_by(m)
                .for_each(|u| *u += f * scale);
            tries.push(x);
        }
    }
    let evaluated = simulate(problem, start, steps, &tries, None, false);
    let best = (0..tries.len())
        .filter(|&i| evaluated[i].action.is_finite())
        .min_by(|&a, &b| evaluated[a].action.total_cmp(&evaluated[b].action))?;
    let x = tries.swap_remove(best);
    refine_last_stage(problem, start, steps, x, settings)
}

/// Refines a start with every barrier stage of the Laplace search (`iterations` each), as
/// [`laplace`] refines its cluster leaders, stopping at `stop` if it comes first (a search
/// under a deadline: the path is then as far as the iterations took it). `None` if it does
/// not survive.
pub fn refine_fully<P: Plant>(
    problem: &Problem<P>,
    start: &PlantState,
    steps: usize,
    x: Vec<f64>,
    settings: &LaplaceSettings,
    stop: Option<Instant>,
) -> Option<Mode> {
    let schedule = Schedule {
        stages: &STAGES,
        iterations: settings.iterations,
        stop,
    };
    refine(problem, start, steps, x, &schedule, settings)
}

/// Only the last barrier stage, for `warm_iterations`: a warm start is already a minimiser of
/// a nearby problem.
fn refine_last_stage<P: Plant>(
    problem: &Problem<P>,
    start: &PlantState,
    steps: usize,
    x: Vec<f64>,
    settings: &LaplaceSettings,
) -> Option<Mode> {
    let schedule = Schedule {
        stages: &[1e-3],
        iterations: settings.warm_iterations,
        stop: None,
    };
    refine(problem, start, steps, x, &schedule, settings)
}

/// How a refinement proceeds: L-BFGS iterations per barrier stage, until `stop` at most.
struct Schedule<'a> {
    /// Barrier weights over `lambda`, in turn.
    stages: &'a [f64],
    iterations: usize,
    stop: Option<Instant>,
}

/// L-BFGS on `S + mu B` with `mu = lambda * stage` for each stage in turn, from an alive
/// start.
fn refine<P: Plant>(
    problem: &Problem<P>,
    start: &PlantState,
    steps: usize,
    x: Vec<f64>,
    schedule: &Schedule,
    settings: &LaplaceSettings,
) -> Option<Mode> {
    let Schedule {
        stages,
        iterations,
        stop,
    } = *schedule;
    let lambda = problem.noise.lambda();
    let range = settings.barrier_range;
    // Without killing sets the barrier is zero: every stage would minimise the same action.
    let stages = match stages.split_last() {
        Some((last, _)) if problem.costs.hazards.killing.is_empty() => std::slice::from_ref(last),
        _ => stages,
    };
    let units = Whitening::of(problem.noise.nu());
    let mut w = units.units(&x);
    for mu in stages.iter().map(|f| f * lambda) {
        let objective = Objective {
            problem,
            start,
            steps,
            range,
            mu,
            units: &units,
        };
        w = lbfgs(&objective, w, iterations, stop);
    }
    let x = units.controls(&w);
    let t = simulate(problem, start, steps, std::slice::from_ref(&x), None, true).pop()?;
    t.action.is_finite().then_some(Mode {
        controls: x,
        action: t.action,
        states: t.path,
        trace: t.trace,
    })
}

/// The units in which the search moves the controls: `u_k = L w_k` per step, with `L L^T` the
/// noise covariance `nu` over its largest diagonal entry. The control cost `1/2 u^T R u` with
/// `R = lambda nu^-1` is then isotropic in `w`, and a finite-difference step the same fraction
/// of what the noise moves every direction by. A torque-driven arm's noise (`nu = s M^2`)
/// spans four orders of magnitude between shoulder and wrist, with couplings: in plain torques
/// the wrist's difference step was a kick, and L-BFGS stalled far from the minimum. Isotropic
/// noise gives `L = I` (the search in plain controls, to the bit).
struct Whitening {
    /// `L`, lower triangular.
    l: DMatrix<f64>,
}

impl Whitening {
    fn of(nu: &DMatrix<f64>) -> Self {
        let largest = nu.diagonal().max();
        let l = (largest.is_finite() && largest > 0.0)
            .then(|| (nu / largest).cholesky())
            .flatten()
            .map_or_else(|| DMatrix::identity(nu.nrows(), nu.nrows()), |c| c.l());
        Self { l }
    }

    /// `u = L w`, step by step.
    fn controls(&self, w: &[f64]) -> Vec<f64> {
        let m = self.l.nrows();
        let mut u = Vec::with_capacity(w.len());
        for wk in w.chunks_exact(m) {
            u.extend((&self.l * DVectorView::from_slice(wk, m)).iter());
        }
        u
    }

    /// `w = L^-1 u`, step by step.
    fn units(&self, u: &[f64]) -> Vec<f64> {
        let m = self.l.nrows();
        let mut w = Vec::with_capacity(u.len());
        for uk in u.chunks_exact(m) {
            let wk = self
                .l
                .solve_lower_triangular(&DVector::from_column_slice(uk));
            w.extend(wk.expect("a Cholesky factor is invertible").iter());
        }
        w
    }

    /// Adds `h L e_i` to `u`: coordinate `i` of `w` moves channel `i % m` of its step and
    /// the channels after it.
    fn perturb(&self, u: &mut [f64], i: usize, h: f64) {
        let m = self.l.nrows();
        let (step, c) = (i / m, i % m);
        for r in c..m {
            let l = self.l[(r, c)];
            if l != 0.0 {
                u[step * m + r] += h * l;
            }
        }
    }
}

/// `S + mu B` of control sequences, by noise-free rollouts, as a function of the controls in
/// the noise's units `w` ([`Whitening`]).
struct Objective<'a, P: Plant> {
    problem: &'a Problem<P>,
    start: &'a PlantState,
    steps: usize,
    range: f64,
    mu: f64,
    units: &'a Whitening,
}

impl<P: Plant> Objective<'_, P> {
    fn value(&self, t: &Trajectory) -> f64 {
        t.action + self.mu * t.barrier
    }

    /// The values of `ws`, all rolled out as one batch.
    fn values(&self, ws: &[Vec<f64>]) -> Vec<f64> {
        let xs: Vec<Vec<f64>> = ws.iter().map(|w| self.units.controls(w)).collect();
        simulate(
            self.problem,
            self.start,
            self.steps,
            &xs,
            Some(self.range),
            false,
        )
        .iter()
        .map(|t| self.value(t))
        .collect()
    }

    /// Whether each trial is reached from `x` without crossing a killing set: the sequence
    /// halfway between them survives. A quasi-Newton step towards the action's unconstrained
    /// minimum otherwise jumps a thin wall into the next opening, and a search started in one
    /// opening ends in another (three leaders in three openings refined into one mode).
    fn connected(&self, w: &[f64], trials: &[Vec<f64>]) -> Vec<bool> {
        let x = self.units.controls(w);
        let trials: Vec<Vec<f64>> = trials.iter().map(|t| self.units.controls(t)).collect();
        let pairs: Vec<(&[f64], &[f64])> = trials.iter().map(|t| (&x[..], &t[..])).collect();
        halfway_survives(self.problem, self.start, self.steps, &pairs)
    }

    /// Forward-difference gradient at `x` (value `fx`; backward where the forward point is
    /// infeasible), all perturbed sequences one batch, each resumed at the step it perturbs
    /// from `x`'s own path ([`Resume`]).
    fn gradient(&self, w: &[f64], fx: f64) -> Vec<f64> {
        let m = self.problem.channels();
        let x = self.units.controls(w);
        let base = simulate(
            self.problem,
            self.start,
            self.steps,
            std::slice::from_ref(&x),
            Some(self.range),
            true,
        )
        .pop()
        .expect("one sequence");
        let h = 1e-3 * (1.0 + w.iter().fold(0.0f64, |a, v| a.max(v.abs())));
        let evaluate = |indices: &[usize], sign: f64| -> Vec<f64> {
            let sequences: Vec<Vec<f64>> = indices
                .iter()
                .map(|&i| {
                    let mut y = x.clone();
                    self.units.perturb(&mut y, i, sign * h);
                    y
                })
                .collect();
            let resumes: Vec<Resume> = indices
                .iter()
                .map(|&i| {
                    // A path killed before the perturbed step is rolled out whole.
                    let step = (i / m).min(base.path.len() - 1);
                    let (action, barrier) = base.sums[step];
                    Resume {
                        step,
                        state: &base.path[step],
                        action,
                        barrier,
                    }
                })
                .collect();
            simulate_from(
                self.problem,
                self.steps,
                &sequences,
                &resumes,
                Some(self.range),
                false,
            )
            .iter()
            .map(|t| self.value(t))
            .collect()
        };
        let all: Vec<usize> = (0..x.len()).collect();
        let forward = evaluate(&all, 1.0);
        let mut g: Vec<f64> = forward.iter().map(|fi| (fi - fx) / h).collect();
        let blocked: Vec<usize> = (0..x.len()).filter(|&i| !forward[i].is_finite()).collect();
        if !blocked.is_empty() {
            for (&i, fb) in blocked.iter().zip(evaluate(&blocked, -1.0)) {
                g[i] = if fb.is_finite() { (fx - fb) / h } else { 0.0 };
            }
        }
        g
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Limited-memory BFGS with a backtracking line search whose trial points are one batch.
fn lbfgs<P: Plant>(
    f: &Objective<P>,
    mut x: Vec<f64>,
    iterations: usize,
    stop: Option<Instant>,
) -> Vec<f64> {
    const MEMORY: usize = 8;
    let mut fx = f.values(std::slice::from_ref(&x))[0];
    if !fx.is_finite() {
        return x;
    }
    let mut g = f.gradient(&x, fx);
    let mut history: Vec<(Vec<f64>, Vec<f64>, f64)> = Vec::new();
    for _ in 0..iterations {
        if stop.is_some_and(|t| Instant::now() >= t) {
            break;
        }
        // Two-loop recursion: d = -H g.
        let mut q = g.clone();
        let mut alphas = Vec::with_capacity(history.len());
        for (s, y, rho) in history.iter().rev() {
            let a = rho * dot(s, &q);
            q.iter_mut().zip(y).for_each(|(qi, yi)| *qi -= a * yi);
            alphas.push(a);
        }
        let gamma = history.last().map_or_else(
            || 1.0 / g.iter().fold(1e-12f64, |a, v| a.max(v.abs())),
            |(s, y, _)| dot(s, y) / dot(y, y),
        );
        q.iter_mut().for_each(|v| *v *= gamma);
        for ((s, y, rho), a) in history.iter().zip(alphas.into_iter().rev()) {
            let b = rho * dot(y, &q);
            q.iter_mut().zip(s).for_each(|(qi, si)| *qi += (a - b) * si);
        }
        let mut d: Vec<f64> = q.into_iter().map(|v| -v).collect();
        let mut slope = dot(&g, &d);
        if slope >= 0.0 || history.is_empty() {
            // Steepest descent, the largest component moving by a thousandth of the largest
            // control (or 1e-3) at the first trial; the line search halves from there.
            history.clear();
            let size = 1e-3 * (1.0 + x.iter().fold(0.0f64, |a, v| a.max(v.abs())));
            let scale = size / g.iter().fold(1e-300f64, |a, v| a.max(v.abs()));
            d = g.iter().map(|v| -v * scale).collect();
            slope = dot(&g, &d);
        }
        let trials: Vec<Vec<f64>> = (0..12)
            .map(|j| {
                let step = 0.5f64.powi(j);
                x.iter().zip(&d).map(|(xi, di)| xi + step * di).collect()
            })
            .collect();
        let values = f.values(&trials);
        let connected = f.connected(&x, &trials);
        let accepted = (0..trials.len())
            .find(|&j| values[j] <= fx + 1e-4 * 0.5f64.powi(j as i32) * slope && connected[j]);
        let Some(j) = accepted else {
            if history.is_empty() {
                break;
            }
            // The quasi-Newton direction failed: forget the curvature and retry downhill.
            history.clear();
            continue;
        };
        let x_new = trials[j].clone();
        let f_new = values[j];
        let g_new = f.gradient(&x_new, f_new);
        let s: Vec<f64> = x_new.iter().zip(&x).map(|(a, b)| a - b).collect();
        let y: Vec<f64> = g_new.iter().zip(&g).map(|(a, b)| a - b).collect();
        let sy = dot(&s, &y);
        if sy > 1e-12 {
            if history.len() == MEMORY {
                history.remove(0);
            }
            history.push((s, y, 1.0 / sy));
        }
        let converged = (fx - f_new).abs() <= 1e-10 * (1.0 + fx.abs());
        x = x_new;
        fx = f_new;
        g = g_new;
        if converged {
            break;
        }
    }
    x
}

#[cfg(test)]
mod tests {
    use super::Whitening;
    use nalgebra::DMatrix;

    /// `L L^T = nu / max diag`, `units` inverts `controls`, and `perturb` moves along `L e_i`,
    /// on a coupled noise spanning four orders of magnitude (an arm's `s M^2`).
    #[test]
    fn the_noise_units_whiten_a_coupled_noise() {
        let a = DMatrix::from_row_slice(3, 3, &[1.0, 0.3, 0.0, 0.0, 0.05, 0.01, 0.0, 0.0, 0.01]);
        let nu = &a * a.transpose();
        let units = Whitening::of(&nu);
        let l = &units.l;
        assert!((l * l.transpose() - &nu / nu.diagonal().max()).abs().max() < 1e-12);
        let u: Vec<f64> = (0..6).map(|i| (i as f64 - 2.5) * 0.7).collect();
        let back = units.controls(&units.units(&u));
        assert!(u.iter().zip(&back).all(|(a, b)| (a - b).abs() < 1e-9));
        let mut moved = u.clone();
        units.perturb(&mut moved, 4, 0.5);
        let w = units.units(&u);
        let mut w_moved = w.clone();
        w_moved[4] += 0.5;
        let expected = units.controls(&w_moved);
        assert!(
            moved
                .iter()
                .zip(&expected)
                .all(|(a, b)| (a - b).abs() < 1e-9)
        );
    }

    /// Isotropic noise: the search runs in plain controls, to the bit.
    #[test]
    fn isotropic_noise_keeps_plain_controls() {
        let units = Whitening::of(&(DMatrix::identity(2, 2) * 0.003));
        let u = vec![0.1, -2.0, 3.5e-7, 0.0];
        assert_eq!(units.controls(&u), u);
        assert_eq!(units.units(&u), u);
        let mut moved = u.clone();
        units.perturb(&mut moved, 3, 1e-3);
        assert_eq!(moved, vec![0.1, -2.0, 3.5e-7, 1e-3]);
    }
}
