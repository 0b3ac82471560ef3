//! From weighted rollouts to `psi`, `J`, the control, the effective sample size and standard
//! errors, all in log space.
//!
//! With weights `w_i` (importance ratio times `exp(-(phi + int V)/lambda)`):
//! `psi = mean(w)`, `J = -lambda log psi`, `ESS = (sum w)^2 / sum w^2`, the standard error of
//! J by the delta method, `lambda se(psi)/psi`, and the control
//! `u = sum w_i a_i / sum w_i - mean(e_i)`: `a_i` is rollout `i`'s input averaged over the
//! control window, `e_i` its noise averaged over the same steps. The noise has mean zero under
//! the proposal, so subtracting its plain mean keeps the estimate's expectation and removes
//! the noise that uniform weights would leave: when the proposal is the optimal control
//! (all weights equal) the estimate is its drift, exactly.

use crate::rollout::Rollout;
use serde::Serialize;

/// Below this effective sample size an estimate is flagged `reliable: false`: its standard
/// errors come from the spread of about this many weights or fewer, which says little about
/// the weights that were never drawn (at ESS near 1 the spread of one heavy weight is near
/// zero whatever the truth).
pub const RELIABLE_ESS: f64 = 10.0;

/// The estimate at one state and time.
#[derive(Clone, Debug, Serialize)]
pub struct Estimate {
    /// `log psi`; `-inf` when every rollout died.
    #[serde(serialize_with = "crate::report::finite_or_string")]
    pub log_psi: f64,
    /// `J = -lambda log psi`; `inf` when every rollout died.
    #[serde(serialize_with = "crate::report::finite_or_string")]
    pub cost_to_go: f64,
    /// The optimal control, one value per actuated channel (the fallback when all died).
    pub control: Vec<f64>,
    /// Standard error of each control component (`inf` when no rollout survived).
    #[serde(serialize_with = "crate::report::finite_or_string_vec")]
    pub control_std_error: Vec<f64>,
    /// Effective sample size `(sum w)^2 / sum w^2`.
    pub ess: f64,
    /// The shape of the weights' tail ([`crate::pareto::pareto_k`]): above 1/2 their
    /// variance is infinite and `std_error` and `ess` cannot be trusted; `inf` with fewer
    /// than five survivors, 0 for a flat tail.
    #[serde(serialize_with = "crate::report::finite_or_string")]
    pub pareto_k: f64,
    /// `ess` is at least [`RELIABLE_ESS`] and `pareto_k` at most
    /// [`crate::pareto::reliable_k`] of the number of rollouts weighed: otherwise the standard
    /// errors mean little.
    pub reliable: bool,
    /// Fraction of rollouts not killed.
    pub alive_fraction: f64,
    /// Rollouts whose state or cost stopped being finite (counted among the dead).
    pub diverged: usize,
    /// Standard error of `J` (`lambda se(psi)/psi`); `inf` when no rollout survived.
    #[serde(serialize_with = "crate::report::finite_or_string")]
    pub std_error: f64,
    /// The bias of `J = -lambda log psi` from the noise of `psi` (log is concave): to second
    /// order `E[J] - J = lambda Var(psi) / (2 psi^2) = std_error^2 / (2 lambda)`, so `J`
    /// comes out high by about this much; `inf` when no rollout survived.
    #[serde(serialize_with = "crate::report::finite_or_string")]
    pub cost_to_go_bias: f64,
    /// `cost_to_go - cost_to_go_bias`: J corrected for that bias to second order.
    #[serde(serialize_with = "crate::report::finite_or_string")]
    pub cost_to_go_corrected: f64,
    /// Number of rollouts.
    pub samples: usize,
}

impl Estimate {
    /// The report of a controller that draws no rollouts (the deterministic and the exact
    /// control): its cost-to-go, its control, no error bars, never `reliable`.
    pub fn without_rollouts(cost_to_go: f64, lambda: f64, control: Vec<f64>) -> Self {
        let m = control.len();
        Self {
            log_psi: -cost_to_go / lambda,
            cost_to_go,
            control,
            control_std_error: vec![0.0; m],
            ess: 0.0,
            pareto_k: f64::INFINITY,
            reliable: false,
            alive_fraction: if cost_to_go.is_finite() { 1.0 } else { 0.0 },
            diverged: 0,
            std_error: 0.0,
            cost_to_go_bias: 0.0,
            cost_to_go_corrected: cost_to_go,
            samples: 0,
        }
    }
}

/// Normalised weights (summing to one over the survivors, zero for the dead), or `None` when
/// every rollout died.
pub fn normalized_weights(rollouts: &[Rollout]) -> Option<Vec<f64>> {
    let max = rollouts
        .iter()
        .map(|r| r.log_weight)
        .fold(f64::NEG_INFINITY, f64::max);
    if max == f64::NEG_INFINITY {
        return None;
    }
    let raw: Vec<f64> = rollouts
        .iter()
        .map(|r| (r.log_weight - max).exp())
        .collect();
    let total: f64 = raw.iter().sum();
    Some(raw.into_iter().map(|w| w / total).collect())
}

/// The mean of each rollout's `values` (`kept x m`) over its first `window` steps
/// (`n x m`; zero for a rollout that kept none).
fn window_means(
    rollouts: &[Rollout],
    values: impl Fn(&Rollout) -> &[f64],
    m: usize,
    window: usize,
) -> Vec<f64> {
    let mut out = vec![0.0; rollouts.len() * m];
    for (r, a) in rollouts.iter().zip(out.chunks_exact_mut(m)) {
        let v = values(r);
        let steps = (v.len() / m.max(1)).min(window);
        if steps == 0 {
            continue;
        }
        for k in 0..steps {
            for (ai, x) in a.iter_mut().zip(&v[k * m..(k + 1) * m]) {
                *ai += x;
            }
        }
        a.iter_mut().for_each(|ai| *ai /= steps as f64);
    }
    out
}

/// Combines rollouts into an estimate. `fallback` is the control reported when no rollout
/// survived (the warm start's first control). The control is the weighted average of each
/// rollout's inputs over its first `window` steps (1: the paper's first-increment estimator),
/// less the plain mean of their noise over the same steps (see the module docs).
pub fn estimate(rollouts: &[Rollout], lambda: f64, fallback: &[f64], window: usize) -> Estimate {
    let n = rollouts.len();
    let m = fallback.len();
    let alive = rollouts.iter().filter(|r| r.alive()).count();
    let alive_fraction = if n == 0 { 0.0 } else { alive as f64 / n as f64 };
    let diverged = rollouts.iter().filter(|r| r.diverged).count();
    let dead = Estimate {
        log_psi: f64::NEG_INFINITY,
        cost_to_go: f64::INFINITY,
        control: fallback.to_vec(),
        control_std_error: vec![f64::INFINITY; m],
        ess: 0.0,
        pareto_k: f64::INFINITY,
        reliable: false,
        alive_fraction,
        diverged,
        std_error: f64::INFINITY,
        cost_to_go_bias: f64::INFINITY,
        cost_to_go_corrected: f64::INFINITY,
        samples: n,
    };
    let max = rollouts
        .iter()
        .map(|r| r.log_weight)
        .fold(f64::NEG_INFINITY, f64::max);
    if max == f64::NEG_INFINITY {
        return dead;
    }
    // Scaled weights w_i / w_max in [0, 1].
    let w: Vec<f64> = rollouts
        .iter()
        .map(|r| (r.log_weight - max).exp())
        .collect();
    let sum: f64 = w.iter().sum();
    let sum_sq: f64 = w.iter().map(|x| x * x).sum();
    let nf = n as f64;
    let log_psi = max + (sum / nf).ln();
    let ess = sum * sum / sum_sq;
    let log_weights: Vec<f64> = rollouts.iter().map(|r| r.log_weight).collect();
    let pareto_k = crate::pareto::pareto_k(&log_weights);

    // se(psi)/psi with the unbiased sample variance of w.
    let var = if n > 1 {
        ((sum_sq - sum * sum / nf) / (nf - 1.0)).max(0.0)
    } else {
        f64::INFINITY
    };
    let rel_se = (var / nf).sqrt() / (sum / nf);

    let window = effective_window(rollouts, window);
    let averaged = window_means(rollouts, |r| &r.inputs, m, window);
    let noise = window_means(rollouts, |r| &r.noise, m, window);
    let mut weighted = vec![0.0; m];
    let mut noise_mean = vec![0.0; m];
    for ((a, e), wi) in averaged.chunks_exact(m).zip(noise.chunks_exact(m)).zip(&w) {
        for c in 0..m {
            weighted[c] += wi / sum * a[c];
            noise_mean[c] += e[c] / nf;
        }
    }
    let control: Vec<f64> = weighted
        .iter()
        .zip(&noise_mean)
        .map(|(a, e)| a - e)
        .collect();
    // Delta method: rollout i moves the estimate by w_i (a_i - u_w)/sum w - (e_i - e_mean)/N.
    let mut control_var = vec![0.0; m];
    for ((a, e), wi) in averaged.chunks_exact(m).zip(noise.chunks_exact(m)).zip(&w) {
        for c in 0..m {
            let influence = wi / sum * (a[c] - weighted[c]) - (e[c] - noise_mean[c]) / nf;
            control_var[c] += influence * influence;
        }
    }
    let control_std_error = control_var.iter().map(|v| v.sqrt()).collect();

    Estimate {
        log_psi,
        cost_to_go: -lambda * log_psi,
        control,
        control_std_error,
        ess,
        pareto_k,
        reliable: ess >= RELIABLE_ESS && pareto_k <= crate::pareto::reliable_k(n),
        alive_fraction,
        diverged,
        std_error: lambda * rel_se,
        cost_to_go_bias: 0.5 * lambda * rel_se * rel_se,
        cost_to_go_corrected: -lambda * log_psi - 0.5 * lambda * rel_se * rel_se,
        samples: n,
    }
}

/// The weighted average of every kept input, averaged forward over `window` steps like the
/// control: the updated control sequence (`steps x channels`). Steps with no surviving weight
/// keep the `fallback` values.
pub fn control_sequence(
    rollouts: &[Rollout],
    channels: usize,
    fallback: &[f64],
    window: usize,
) -> Vec<f64> {
    let Some(w) = normalized_weights(rollouts) else {
        return fallback.to_vec();
    };
    let mut plan = vec![0.0; fallback.len()];
    let mut mass = vec![0.0; fallback.len() / channels.max(1)];
    for (r, wi) in rollouts.iter().zip(&w) {
        if *wi == 0.0 {
            continue;
        }
        let kept = r.inputs.len().min(plan.len());
        for (p, v) in plan[..kept].iter_mut().zip(&r.inputs[..kept]) {
            *p += wi * v;
        }
        for m in &mut mass[..kept / channels] {
            *m += wi;
        }
    }
    for (k, total) in mass.iter().enumerate() {
        for c in 0..channels {
            let i = k * channels + c;
            plan[i] = if *total > 0.0 {
                plan[i] / total
            } else {
                fallback[i]
            };
        }
    }
    forward_average(&plan, channels, window)
}

/// The control window cut after the step in which the first rollout was killed (at least
/// 1). Whether step `k` is in the window depends only on the noise before it, so the noise
/// averaged over the window keeps mean zero (the control variate stays exact).
pub fn effective_window(rollouts: &[Rollout], window: usize) -> usize {
    let first_death = rollouts
        .iter()
        .filter_map(|r| r.death_step)
        .min()
        .unwrap_or(usize::MAX);
    window.min(first_death.saturating_add(1)).max(1)
}

/// `out_k = mean(x_k .. x_{k+window-1})`, the window cut at the end of the sequence.
fn forward_average(x: &[f64], channels: usize, window: usize) -> Vec<f64> {
    let steps = x.len() / channels.max(1);
    let window = window.max(1);
    let mut out = vec![0.0; x.len()];
    for k in 0..steps {
        let end = (k + window).min(steps);
        for c in 0..channels {
            let total: f64 = (k..end).map(|j| x[j * channels + c]).sum();
            out[k * channels + c] = total / (end - k) as f64;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `J = -lambda log psi` of `N = 50` weights drawn i.i.d. exponential (so `psi = 1`,
    /// `J = 0` at `lambda = 1`) is biased: its mean is exactly `ln N - digamma(N) = 0.010033`
    /// (the sum of the weights is Gamma(N, 1)). Over 100,000 replicates (standard error of a
    /// mean of `J` about `1/sqrt(N R) = 4.5e-4`) the mean lies within 4 standard errors of
    /// that, and `J - cost_to_go_bias` within 4 standard errors plus the third-order remainder
    /// (`1/N^2 = 4e-4`) of the true 0: the reported bias accounts for the bias.
    #[test]
    fn the_reported_bias_of_j_accounts_for_the_log_of_a_noisy_psi() {
        use rand::SeedableRng;
        use rand_distr::Distribution;
        const N: usize = 50;
        const R: usize = 100_000;
        let mut rng = rand::rngs::StdRng::seed_from_u64(27);
        let (mut sum_j, mut sum_jj, mut sum_corrected) = (0.0, 0.0, 0.0);
        for _ in 0..R {
            let rollouts: Vec<Rollout> = (0..N)
                .map(|_| {
                    let w: f64 = rand_distr::Exp1.sample(&mut rng);
                    Rollout::weighted(w.ln())
                })
                .collect();
            let e = estimate(&rollouts, 1.0, &[0.0], 1);
            sum_j += e.cost_to_go;
            sum_jj += e.cost_to_go * e.cost_to_go;
            sum_corrected += e.cost_to_go_corrected;
        }
        let mean = sum_j / R as f64;
        let se = ((sum_jj / R as f64 - mean * mean) / R as f64).sqrt();
        let exact = (N as f64).ln() - 3.901_989_673_427_892;
        assert!(
            (mean - exact).abs() <= 4.0 * se,
            "mean J {mean}, exact {exact}, se {se}"
        );
        let corrected = sum_corrected / R as f64;
        let remainder = 1.0 / (N * N) as f64;
        assert!(
            corrected.abs() <= 4.0 * se + remainder,
            "mean of J less its reported bias {corrected} (se {se}); J's own mean {mean}"
        );
    }

    fn rollout(log_weight: f64, input: f64) -> Rollout {
        Rollout {
            log_weight,
            state_cost: 0.0,
            death_step: if log_weight.is_finite() {
                None
            } else {
                Some(0)
            },
            diverged: false,
            inputs: vec![input],
            noise: vec![],
            states: vec![],
            path: vec![],
            bodies: vec![],
            component: None,
            log_ratios: vec![],
        }
    }

    #[test]
    fn all_dead_is_infinite_cost_and_no_nan() {
        let rs = vec![rollout(f64::NEG_INFINITY, 1.0); 4];
        let e = estimate(&rs, 0.5, &[0.25], 1);
        assert_eq!(e.cost_to_go, f64::INFINITY);
        assert_eq!(e.ess, 0.0);
        assert_eq!(e.control, vec![0.25]);
        assert_eq!(e.alive_fraction, 0.0);
    }

    #[test]
    fn equal_weights_average_the_inputs() {
        let rs = vec![
            rollout(-3.0, 1.0),
            rollout(-3.0, 3.0),
            rollout(f64::NEG_INFINITY, 9.0),
        ];
        let e = estimate(&rs, 2.0, &[0.0], 1);
        assert!((e.control[0] - 2.0).abs() < 1e-12);
        assert!((e.ess - 2.0).abs() < 1e-12);
        // psi = (2/3) e^-3
        assert!((e.log_psi - (-3.0 + (2.0f64 / 3.0).ln())).abs() < 1e-12);
        assert!((e.alive_fraction - 2.0 / 3.0).abs() < 1e-12);
    }
}
