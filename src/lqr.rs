//! Linear feedback around a deterministic path: the Gaussian fluctuations of a Laplace mode.
//!
//! Around a mode `(x_k, u_k)` the plant is linearised by finite differences of one Rapier
//! step, `dx_{k+1} = A_k dx_k + B_k du_k`, and the smooth costs (control, running and end
//! costs, reach and orientation terms included; obstacles ignored) are expanded to second
//! order. The Riccati recursion gives the
//! gains of `u = u_k - K_k (x - x_k)`, the optimal control of that linear-quadratic problem.
//! By certainty equivalence it is also the optimal *stochastic* control of the expansion, so
//! a sampler that follows it around a mode has nearly uniform weights where obstacles do not
//! act (any adapted drift keeps the importance weights unbiased).

use crate::engine::{self, At, Driver, Start};
use crate::plant::{Plant, PlantState, RolloutBatch};
use crate::problem::Problem;
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use std::sync::Arc;

/// `u = u_k - K_k (x - x_k)` along a path, with `x = (q, v)`.
#[derive(Clone, Debug)]
pub struct Feedback {
    /// State dimension `n = q.len() + v.len()`.
    pub n: usize,
    /// `K_k` for every step, `steps x channels x n`, row-major.
    pub gains: Vec<f64>,
    /// The reference states `x_k`, `steps x n`.
    pub reference: Vec<f64>,
}

impl Feedback {
    /// Adds `-K_k (x - x_k)` to `drift` (length `channels`).
    #[inline]
    pub fn correct(&self, step: usize, state: &PlantState, drift: &mut [f64]) {
        let n = self.n;
        if (step + 1) * n > self.reference.len() {
            return;
        }
        let m = drift.len();
        let x_ref = &self.reference[step * n..(step + 1) * n];
        let k = &self.gains[step * m * n..(step + 1) * m * n];
        for (c, d) in drift.iter_mut().enumerate() {
            let row = &k[c * n..(c + 1) * n];
            let mut acc = 0.0;
            for (i, x) in state.q.iter().chain(&state.v).enumerate() {
                acc += row[i] * (x - x_ref[i]);
            }
            *d -= acc;
        }
    }
}

fn flatten(s: &PlantState) -> Vec<f64> {
    s.q.iter().chain(&s.v).copied().collect()
}

fn unflatten(x: &[f64], like: &PlantState) -> PlantState {
    let nq = like.q.len();
    PlantState {
        q: x[..nq].to_vec(),
        v: x[nq..].to_vec(),
    }
}

/// Replicas driven by one fixed input each.
struct Inputs<'a, P: Plant>(&'a Problem<P>, &'a [Vec<f64>]);

impl<P: Plant> Driver<P> for Inputs<'_, P> {
    fn problem(&self) -> &Problem<P> {
        self.0
    }

    fn input(&mut self, at: &At<P::Batch>, input: &mut [f64]) -> bool {
        input.copy_from_slice(&self.1[at.slot]);
        true
    }
}

/// `(A_k, B_k)` by forward differences of one step from each state of the path.
fn linearise<P: Plant>(
    problem: &Problem<P>,
    states: &[PlantState],
    controls: &[f64],
) -> Vec<(DMatrix<f64>, DMatrix<f64>)> {
    let m = problem.channels();
    let steps = states.len() - 1;
    let n = states[0].q.len() + states[0].v.len();
    (0..steps)
        .into_par_iter()
        .map_init(
            || problem.plant.batch(n + m + 1, problem.dt),
            |world, k| {
                let x = flatten(&states[k]);
                let u = &controls[k * m..(k + 1) * m];
                let hx: Vec<f64> = x.iter().map(|v| 1e-2 * (1.0 + v.abs())).collect();
                let hu: Vec<f64> = u.iter().map(|v| 1e-2 * (1.0 + v.abs())).collect();
                let mut starts = Vec::with_capacity(n + m + 1);
                let mut inputs = Vec::with_capacity(n + m + 1);
                for slot in 0..=n + m {
                    let mut xs = x.clone();
                    let mut us = u.to_vec();
                    if slot < n {
                        xs[slot] += hx[slot];
                    } else if slot < n + m {
                        us[slot - n] += hu[slot - n];
                    }
                    starts.push(unflatten(&xs, &states[k]));
                    inputs.push(us);
                }
                let starts: Vec<Start> = starts
                    .iter()
                    .map(|state| Start { step: 0, state })
                    .collect();
                // A model of the dynamics: no kill query (a perturbed state may sit inside a
                // killing set).
                let ended = engine::run(world, &starts, 1, false, &mut Inputs(problem, &inputs));
                let next = |slot: usize| flatten(&ended.states[slot]);
                let base = next(n + m);
                let mut a = DMatrix::zeros(n, n);
                let mut b = DMatrix::zeros(n, m);
                for i in 0..n {
                    let col = next(i);
                    for r in 0..n {
                        a[(r, i)] = (col[r] - base[r]) / hx[i];
                    }
                }
                for j in 0..m {
                    let col = next(n + j);
                    for r in 0..n {
                        b[(r, j)] = (col[r] - base[r]) / hu[j];
                    }
                }
                (a, b)
            },
        )
        .collect()
}

/// A cost's weighted residuals `(r, w)` at a state and its task frames' poses.
type Residuals<'a> = dyn Fn(&PlantState, &[parry3d::math::Pose]) -> Vec<(f64, f64)> + 'a;

/// The Gauss-Newton expansion in `x = (q, v)` of a cost on task frames at `state`: the
/// gradient `sum_r w_r r g_r` and the Hessian `sum_r w_r g_r g_r^T` over its weighted
/// residuals `r` (`residuals` of a state and its frames' poses: a reach's position error and
/// rotation vector, a pusher's offset from its spot), `g_r` their gradients in `q` by central
/// differences of the poses read back from a Rapier world. The Hessian is exact where the
/// residuals vanish, and positive semi-definite everywhere, as a Riccati recursion needs.
fn frame_expansion<P: Plant>(
    problem: &Problem<P>,
    state: &PlantState,
    residuals: &Residuals<'_>,
) -> Expansion {
    let nq = state.q.len();
    let n = nq + state.v.len();
    let frames = problem.plant.frame_count();
    let mut world = problem.plant.batch(2 * nq + 1, problem.dt);
    const H: f64 = 1e-3;
    let mut states = Vec::with_capacity(2 * nq + 1);
    for i in 0..nq {
        for sign in [1.0, -1.0] {
            let mut s = state.clone();
            s.q[i] += sign * H;
            states.push(s);
        }
    }
    states.push(state.clone());
    for (slot, s) in states.iter().enumerate() {
        world.restore(slot, s);
    }
    let mut poses = vec![parry3d::math::Pose::IDENTITY; frames];
    let mut at = |slot: usize| {
        world.frame_poses(slot, &mut poses);
        residuals(&states[slot], &poses)
    };
    let here = at(2 * nq);
    let columns: Vec<Vec<f64>> = (0..nq)
        .map(|i| {
            let plus = at(2 * i);
            let minus = at(2 * i + 1);
            plus.iter()
                .zip(&minus)
                .map(|(a, b)| (a.0 - b.0) / (2.0 * H))
                .collect()
        })
        .collect();
    let mut g = DVector::<f64>::zeros(n);
    let mut h = DMatrix::<f64>::zeros(n, n);
    for (r, (value, w)) in here.iter().enumerate() {
        for i in 0..nq {
            g[i] += w * value * columns[i][r];
            for j in 0..nq {
                h[(i, j)] += w * columns[i][r] * columns[j][r];
            }
        }
    }
    (g, h)
}

/// The expansion of the running costs that read task frames at `state`, per second (`None`
/// when no running cost reads them).
fn running_frame_expansion<P: Plant>(
    problem: &Problem<P>,
    state: &PlantState,
) -> Option<Expansion> {
    let costs = &problem.costs;
    costs.running_reads_frames().then(|| {
        frame_expansion(problem, state, &|s, frames| {
            costs
                .running
                .iter()
                .flat_map(|c| c.residuals(s, frames))
                .collect()
        })
    })
}

/// The time over which the proposal barrier's running cost adds up to `lambda b(d)` (s).
///
/// Near an absorbing set `psi` vanishes like the clearance `d`, so the cost-to-go grows like
/// `-lambda log d`, and the optimal drift away from the set like `nu / d`. A running cost
/// `lambda b(d) dt / BARRIER_TIME` puts that growth into the value of a path that stays near
/// the set for about this long (a reach past an obstacle spends 0.1 to 0.3 s beside it). A
/// barrier of `lambda b(d)` per step instead (ten times this weight at `dt = 0.02`) kept 97% of
/// ur5_past_ball's rollouts alive, against 70 to 80% with this one, but its feedback cost the
/// weights: median ESS 12% against 35%, and 6.5 draws a step against 1.7.
const BARRIER_TIME: f64 = 0.2;

/// The Gauss-Newton expansion in `x = (q, v)` of the proposal barrier
/// `lambda b(d(q)) dt / BARRIER_TIME` at `state` (`b` the Laplace search's clearance barrier
/// of range `range`, `d` the clearance of the plant's probes to the killing sets): gradient
/// `w b'(d) g` and Hessian `w b''(d) g g^T` with `g` the clearance's gradient in `q` by
/// central differences; `None` beyond the range.
///
/// Only the killing sets within the noise's reach throughout the step count
/// ([`crate::cost::Hazards::reachable_clearance`]). The barrier stands for the killing of paths
/// that stay beside a set, where `psi` vanishes like the clearance. A thin wall crossed by a
/// noise-free motion (the paper's slit, crossed in time) is no such set: it kills only where
/// the path is at the instant it crosses, and at an opening's edge `psi` is near 1/2, not 0.
/// Barriers on such crossings had doubled the Fig. 2 grid's largest error at N = 100.
fn clearance_expansion<P: Plant>(
    problem: &Problem<P>,
    world: &mut P::Batch,
    state: &PlantState,
    range: f64,
) -> Option<Expansion> {
    let hazards = &problem.costs.hazards;
    let probes = problem.probes();
    let mut poses = vec![parry3d::math::Pose::IDENTITY; problem.plant.probes().len()];
    let noise_free = problem.plant.noise_free_motion(state);
    let mut clearance = |s: &PlantState| {
        world.restore(0, s);
        world.probe_poses(0, &mut poses);
        hazards.reachable_clearance(probes, &poses, noise_free, problem.dt, range)
    };
    // Inside a killing set the clearance has no gradient; a floor keeps the expansion finite.
    let floor = 1e-3 * range;
    let d = clearance(state).max(floor);
    if d >= range {
        return None;
    }
    let nq = state.q.len();
    let n = nq + state.v.len();
    const H: f64 = 1e-3;
    let mut g = DVector::<f64>::zeros(n);
    let mut probe = state.clone();
    for i in 0..nq {
        probe.q[i] = state.q[i] + H;
        let plus = clearance(&probe).max(floor);
        probe.q[i] = state.q[i] - H;
        let minus = clearance(&probe).max(floor);
        probe.q[i] = state.q[i];
        g[i] = (plus - minus) / (2.0 * H);
    }
    let weight = problem.noise.lambda() * problem.dt / BARRIER_TIME;
    // b(d) = -log(d/r) + d/r - 1: b' = 1/r - 1/d, b'' = 1/d^2.
    let slope = weight * (1.0 / range - 1.0 / d);
    let curvature = weight / (d * d);
    Some((&g * slope, &g * g.transpose() * curvature))
}

/// The linear-quadratic expansion's optimal law around a path: `u = u_k + k_k - K_k (x - x_k)`
/// (iLQR's backward pass). `K` is the feedback of the Gaussian fluctuations; `k` the
/// feedforward step that the smooth costs' gradients ask of the path (a Gauss-Newton step of
/// the action; zero at a minimiser).
pub struct LinearLaw {
    /// The feedback around the path.
    pub feedback: Feedback,
    /// `k_k`, `steps x channels`.
    pub feedforward: Vec<f64>,
    /// `lambda Q_uu,k^-1`: the input covariance of the discrete-time optimal proposal of the
    /// expansion (the plant's `nu/dt` shrunk where the costs ahead are sharp); `nu/dt` as
    /// `dt -> 0`.
    pub covariance: Vec<DMatrix<f64>>,
    /// The plant's models along the path the law was expanded around.
    pub models: Arc<Models>,
}

/// The plant's linear models `(A_k, B_k)` along a path, one per step.
pub type Models = Vec<(DMatrix<f64>, DMatrix<f64>)>;

/// The iLQR backward pass around a path (`states`: `steps + 1` states; `controls`:
/// `steps x m`): finite-difference models of the plant (or `models`, ones already made along
/// a nearby path), the smooth costs (control, running, end and reach costs) expanded to second
/// order at the path.
pub fn linear_law<P: Plant>(
    problem: &Problem<P>,
    states: &[PlantState],
    controls: &[f64],
    barrier: Option<f64>,
    models: Option<Arc<Models>>,
) -> LinearLaw {
    let steps = states.len() - 1;
    let n = states[0].q.len() + states[0].v.len();
    let models = models
        .filter(|m| m.len() == steps && m.first().is_none_or(|(a, _)| a.nrows() == n))
        .unwrap_or_else(|| Arc::new(linearise(problem, states, controls)));
    let costs = &problem.costs;
    // The proposal barrier at every state of the path (in parallel, one world per worker:
    // two probe pose queries per coordinate and state).
    let barriers: Option<Vec<Option<Expansion>>> = match barrier {
        Some(range) if !costs.hazards.killing.is_empty() => Some(
            states
                .par_iter()
                .map_init(
                    || problem.plant.batch(1, problem.dt),
                    |world, s| clearance_expansion(problem, world, s, range),
                )
                .collect(),
        ),
        _ => None,
    };
    let framed: Vec<Option<Expansion>> = if costs.running_reads_frames() {
        states[..steps]
            .par_iter()
            .map(|s| running_frame_expansion(problem, s))
            .collect()
    } else {
        Vec::new()
    };
    let pass = |barriers: Option<&[Option<Expansion>]>| {
        backward_pass(problem, states, controls, &models, &framed, barriers)
    };
    let (gains, feedforward, mut covariance) = pass(barriers.as_deref());
    // The barrier steers the mean and the feedback; the noise stays that of the smooth
    // costs: the barrier's curvature at a few centimetres would narrow it far below the
    // spread of the optimal paths, whose weights would then have heavy tails.
    if barriers.is_some() {
        covariance = pass(None).2;
    }
    let reference = states[..steps].iter().flat_map(flatten).collect();
    LinearLaw {
        feedback: Feedback {
            n,
            gains,
            reference,
        },
        feedforward,
        covariance,
        models,
    }
}

/// A gradient and Hessian in `x`.
type Expansion = (DVector<f64>, DMatrix<f64>);

/// The Riccati recursion of [`linear_law`] on the models `(A_k, B_k)`, with the proposal
/// barrier's expansion at each state when given: the gains, the feedforward and the
/// covariances `lambda Q_uu^-1`.
fn backward_pass<P: Plant>(
    problem: &Problem<P>,
    states: &[PlantState],
    controls: &[f64],
    models: &[(DMatrix<f64>, DMatrix<f64>)],
    framed: &[Option<Expansion>],
    barriers: Option<&[Option<Expansion>]>,
) -> (Vec<f64>, Vec<f64>, Vec<DMatrix<f64>>) {
    let m = problem.channels();
    let steps = states.len() - 1;
    let n = states[0].q.len() + states[0].v.len();
    let dt = problem.dt;
    let costs = &problem.costs;
    let barrier_at = |k: usize| barriers.and_then(|b| b[k].as_ref());
    let mut vxx = DMatrix::<f64>::zeros(n, n);
    let mut vx = DVector::<f64>::zeros(n);
    let last = &states[steps];
    if let Some(c) = &costs.terminal {
        c.add_hessian(&mut vxx);
        c.add_gradient(last, &mut vx);
    }
    if let Some(reach) = &costs.reach {
        let (g, h) = frame_expansion(problem, last, &|_, frames| reach.residuals(frames));
        vx += g;
        vxx += h;
    }
    if let Some((g, h)) = barrier_at(steps) {
        vx += g;
        vxx += h;
    }
    let r = problem.noise.control_weight() * dt;
    let mut gains = vec![0.0; steps * m * n];
    let mut feedforward = vec![0.0; steps * m];
    let lambda = problem.noise.lambda();
    let mut covariance = vec![problem.noise.nu() / dt; steps];
    for k in (0..steps).rev() {
        let (a, b) = &models[k];
        let u = DVector::from_column_slice(&controls[k * m..(k + 1) * m]);
        let mut lx = DVector::<f64>::zeros(n);
        for c in &costs.running {
            c.add_gradient(&states[k], &mut lx);
        }
        lx *= dt;
        let mut q_here = DMatrix::<f64>::zeros(n, n);
        for c in &costs.running {
            c.add_hessian(&states[k], &mut q_here);
        }
        if let Some(Some((g, h))) = framed.get(k) {
            lx += g * dt;
            q_here += h;
        }
        q_here *= dt;
        if let Some((g, h)) = barrier_at(k) {
            lx += g;
            q_here += h;
        }
        let qx = lx + a.transpose() * &vx;
        let qu = &r * &u + b.transpose() * &vx;
        let qxx = &q_here + a.transpose() * &vxx * a;
        let quu = &r + b.transpose() * &vxx * b;
        let qux = b.transpose() * &vxx * a;
        let Some(quu_inv) = quu.clone().try_inverse() else {
            continue;
        };
        covariance[k] = (&quu_inv + quu_inv.transpose()) * (0.5 * lambda);
        // u = u_k + kff + kfb dx, with kfb = -gain.
        let kff = -&quu_inv * &qu;
        let gain = &quu_inv * &qux;
        vx = qx - gain.transpose() * &quu * &kff - gain.transpose() * &qu + qux.transpose() * &kff;
        vxx = qxx + gain.transpose() * &quu * &gain
            - gain.transpose() * &qux
            - qux.transpose() * &gain;
        vxx = (&vxx + vxx.transpose()) * 0.5;
        for c in 0..m {
            feedforward[k * m + c] = kff[c];
            for i in 0..n {
                gains[(k * m + c) * n + i] = gain[(c, i)];
            }
        }
    }
    (gains, feedforward, covariance)
}

/// The LQR feedback around a path (`states`: `steps + 1` states; `controls`: `steps x m`).
pub fn linear_feedback<P: Plant>(
    problem: &Problem<P>,
    states: &[PlantState],
    controls: &[f64],
    barrier: Option<f64>,
) -> Feedback {
    linear_law(problem, states, controls, barrier, None).feedback
}
