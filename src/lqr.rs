//! Linear feedback around a deterministic path: the Gaussian fluctuations of a Laplace mode.
//!
//! Around a mode `(x_k, u_k)` the plant is linearised by finite differences of one Rapier
//! step, `dx_{k+1} = A_k dx_k + B_k du_k`, and the smooth costs (control, running and end
//! costs; obstacles ignored) are expanded to second order. The Riccati recursion gives the
//! gains of `u = u_k - K_k (x - x_k)`, the optimal control of that linear-quadratic problem.
//! By certainty equivalence it is also the optimal *stochastic* control of the expansion, so
//! a sampler that follows it around a mode has nearly uniform weights where obstacles do not
//! act (any adapted drift keeps the importance weights unbiased).

use crate::plant::{Plant, PlantState, RolloutBatch};
use crate::problem::Problem;
use nalgebra::DMatrix;
use rayon::prelude::*;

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
                for slot in 0..=n + m {
                    let mut xs = x.clone();
                    let mut us = u.to_vec();
                    if slot < n {
                        xs[slot] += hx[slot];
                    } else if slot < n + m {
                        us[slot - n] += hu[slot - n];
                    }
                    world.restore(slot, &unflatten(&xs, &states[k]));
                    world.apply(slot, &us);
                }
                world.step();
                let mut out = states[k].clone();
                let mut next = |slot: usize| {
                    world.read(slot, &mut out);
                    flatten(&out)
                };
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

/// The LQR feedback around a path (`states`: `steps + 1` states; `controls`: `steps x m`).
pub fn linear_feedback<P: Plant>(
    problem: &Problem<P>,
    states: &[PlantState],
    controls: &[f64],
) -> Feedback {
    let m = problem.channels();
    let steps = states.len() - 1;
    let n = states[0].q.len() + states[0].v.len();
    let dt = problem.dt;
    let models = linearise(problem, states, controls);
    let costs = &problem.costs;
    let mut q_run = DMatrix::<f64>::zeros(n, n);
    for c in &costs.running {
        c.add_hessian(&mut q_run);
    }
    let mut p = DMatrix::<f64>::zeros(n, n);
    if let Some(c) = &costs.terminal {
        c.add_hessian(&mut p);
    }
    let r = problem.noise.control_weight() * dt;
    let mut gains = vec![0.0; steps * m * n];
    for k in (0..steps).rev() {
        let (a, b) = &models[k];
        let bt_p = b.transpose() * &p;
        let s = &r + &bt_p * b;
        let Some(s_inv) = s.try_inverse() else {
            continue;
        };
        let gain = s_inv * &bt_p * a;
        p = &q_run * dt + a.transpose() * &p * a - a.transpose() * &p * b * &gain;
        p = (&p + p.transpose()) * 0.5;
        for c in 0..m {
            for i in 0..n {
                gains[(k * m + c) * n + i] = gain[(c, i)];
            }
        }
    }
    let reference = states[..steps].iter().flat_map(flatten).collect();
    Feedback {
        n,
        gains,
        reference,
    }
}
