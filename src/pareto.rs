//! The Pareto tail diagnostic of importance weights (Vehtari, Simpson, Gelman, Yao and Gabry,
//! *Pareto smoothed importance sampling*): the shape `k` of a generalized Pareto distribution
//! fitted to the largest weights.
//!
//! Weights whose tail has shape `k` have finite moments of order below `1/k` only. Above
//! `k = 1/2` their variance is infinite: the sample standard error and the Kish ESS of a
//! finite draw then look healthy most of the time and collapse now and then, so neither can
//! vouch for the estimate. How large a `k` a finite draw can still be trusted with shrinks
//! with its size `S`: the paper's rule is `k < min(1 - 1/log10 S, 0.7)` ([`reliable_k`]), 0.34
//! at S = 32 and 0.57 at S = 200; at S = 10 and below no tail is. A Gaussian proposal
//! `N(0, c S)` against the base `N(0, S)` under a bounded cost has weights `exp(a |x|^2)` whose
//! tail shape is exactly `1 - c` for `c < 1`: a proposal narrowed below half the plant's noise
//! has infinite variance, which a shaped component's defensive part
//! ([`crate::proposal::NoiseShaping`]) bounds.

/// The largest tail shape an estimate of any sample size is trusted with (the paper's).
pub const RELIABLE_K: f64 = 0.7;

/// The largest tail shape an estimate from `samples` rollouts is trusted with:
/// `min(1 - 1/log10 S, 0.7)` (Vehtari et al., sec. 3.2); negative, so that no shape passes,
/// for ten rollouts or fewer.
pub fn reliable_k(samples: usize) -> f64 {
    (1.0 - 1.0 / (samples.max(1) as f64).log10()).min(RELIABLE_K)
}

/// The tail shape `k` of the weights `exp(log_weights)` (dead rollouts: `-inf`, weight 0):
/// the Zhang-Stephens fit of a generalized Pareto distribution to the exceedances of the
/// `M = ceil(min(N/5, 3 sqrt N))` largest weights over the next one, with the weakly
/// informative prior of the paper (its `loo`/ArviZ form).
///
/// `inf` when fewer than five weights are positive, or fewer than five stand above the
/// weight below the tail while the largest does (the estimate rests on a handful of
/// rollouts, e.g. one weight and the rest underflowing beside it); `0` when the tail is flat
/// (the largest weights tie with the one below them: a bounded tail, e.g. every weight equal).
pub fn pareto_k(log_weights: &[f64]) -> f64 {
    let n = log_weights.len();
    let mut alive: Vec<f64> = log_weights
        .iter()
        .copied()
        .filter(|w| *w > f64::NEG_INFINITY)
        .collect();
    if alive.len() < 5 {
        return f64::INFINITY;
    }
    alive.sort_by(|a, b| b.total_cmp(a));
    let max = alive[0];
    let tail = ((0.2 * n as f64).min(3.0 * (n as f64).sqrt())).ceil() as usize;
    // The threshold is the next weight below the tail (0, a dead rollout's, past the survivors).
    let threshold = alive.get(tail).map_or(0.0, |w| (w - max).exp());
    let mut exceedances: Vec<f64> = alive[..tail.min(alive.len())]
        .iter()
        .map(|w| (w - max).exp() - threshold)
        .filter(|x| *x > 0.0)
        .collect();
    if exceedances.len() < 5 {
        let flat = (max - alive[tail.min(alive.len() - 1)]).abs() <= 1e-12 * max.abs().max(1.0);
        return if flat { 0.0 } else { f64::INFINITY };
    }
    exceedances.reverse();
    generalized_pareto_shape(&exceedances)
}

/// Zhang and Stephens' (2009) posterior-mean estimate of a generalized Pareto distribution's
/// shape from exceedances `x` sorted ascending, positive, with the prior `N(0.5, ...)` worth
/// ten observations that the PSIS paper adds.
fn generalized_pareto_shape(x: &[f64]) -> f64 {
    const PRIOR_BS: f64 = 3.0;
    const PRIOR_K: f64 = 10.0;
    let n = x.len();
    let nf = n as f64;
    let grid = 30 + nf.sqrt() as usize;
    let quartile = x[(nf / 4.0 + 0.5) as usize - 1];
    let largest = x[n - 1];
    let shape_at = |b: f64| x.iter().map(|xi| (-b * xi).ln_1p()).sum::<f64>() / nf;
    // Candidate values of b = -k/sigma, all below 1/largest so that every 1 - b x > 0.
    let b: Vec<f64> = (1..=grid)
        .map(|j| {
            1.0 / largest + (1.0 - (grid as f64 / (j as f64 - 0.5)).sqrt()) / (PRIOR_BS * quartile)
        })
        .collect();
    let profile: Vec<f64> = b
        .iter()
        .map(|&bj| {
            let k = shape_at(bj);
            nf * ((-bj / k).ln() - k - 1.0)
        })
        .collect();
    // Posterior weights of the candidates, w_j = 1 / sum_i exp(L_i - L_j).
    let weights: Vec<f64> = profile
        .iter()
        .map(|lj| 1.0 / profile.iter().map(|li| (li - lj).exp()).sum::<f64>())
        .map(|w| if w.is_finite() { w } else { 0.0 })
        .collect();
    let total: f64 = weights.iter().sum();
    let b_post = b.iter().zip(&weights).map(|(bj, w)| bj * w).sum::<f64>() / total;
    let k = shape_at(b_post);
    (nf * k + PRIOR_K * 0.5) / (nf + PRIOR_K)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Mean fitted shape over `replicates` draws of `n` weights `w = u^-xi` (a Pareto tail of
    /// shape `xi`), and the standard error of that mean.
    fn fitted(xi: f64, n: usize, replicates: usize, seed: u64) -> (f64, f64) {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let ks: Vec<f64> = (0..replicates)
            .map(|_| {
                let lw: Vec<f64> = (0..n)
                    .map(|_| -xi * (1.0 - rng.random::<f64>()).ln())
                    .collect();
                pareto_k(&lw)
            })
            .collect();
        let mean = ks.iter().sum::<f64>() / replicates as f64;
        let var = ks.iter().map(|k| (k - mean).powi(2)).sum::<f64>() / (replicates - 1) as f64;
        (mean, (var / replicates as f64).sqrt())
    }

    /// The fit recovers the shape of exact Pareto tails. N = 10,000 weights give a tail of
    /// M = 300; over 20 replicates the mean lies within 4 of its standard errors, plus the
    /// prior's pull `(0.5 - xi) 10 / (M + 10)`, of the true shape.
    #[test]
    fn recovers_the_shape_of_pareto_tails() {
        for (i, xi) in [0.2, 0.5, 0.8].into_iter().enumerate() {
            let (mean, se) = fitted(xi, 10_000, 20, 7 + i as u64);
            let pull = (0.5 - xi) * 10.0 / 310.0;
            println!("shape {xi}: fitted {mean:.4} +- {se:.4}");
            assert!(
                (mean - xi - pull).abs() <= 4.0 * se,
                "shape {xi}: fitted {mean} (se {se})"
            );
        }
    }

    #[test]
    fn degenerate_weights_have_a_stated_shape() {
        assert_eq!(pareto_k(&[0.0; 100]), 0.0, "equal weights: a flat tail");
        let mut few = vec![f64::NEG_INFINITY; 100];
        few[..4].fill(0.0);
        assert_eq!(pareto_k(&few), f64::INFINITY, "four survivors");
        // One weight 1e300 times the other 31 (they underflow beside it): ESS 1, no tail to fit.
        let mut one = vec![0.0; 32];
        one[3] = 700.0;
        assert_eq!(pareto_k(&one), f64::INFINITY, "one weight carries the draw");
        // Two levels, the top 30 tied far above the rest (the tail is the 20 largest): flat.
        let mut two = vec![0.0; 100];
        two[..30].fill(50.0);
        assert_eq!(
            pareto_k(&two),
            0.0,
            "the largest weights tie with the one below them"
        );
        // The top 20 tied far above the rest: 20 equal exceedances, a bounded tail.
        two[20..30].fill(0.0);
        assert!(pareto_k(&two) < 0.0, "a bounded tail: {}", pareto_k(&two));
    }

    /// The paper's sample-size rule at the sizes the controller uses.
    #[test]
    fn the_reliable_shape_shrinks_with_the_sample_size() {
        assert!((reliable_k(32) - (1.0 - 1.0 / 32f64.log10())).abs() < 1e-12);
        assert!((reliable_k(32) - 0.3356).abs() < 1e-4);
        assert!((reliable_k(200) - 0.5654).abs() < 1e-4);
        assert_eq!(reliable_k(100_000), RELIABLE_K);
        assert!(reliable_k(16) < 0.17 && reliable_k(10) <= 0.0 && reliable_k(1) < 0.0);
    }

    /// The tail of `N(0, S)` against the proposal `N(0, c S)` in one dimension has shape
    /// `1 - c`: `c = 0.05` (shape 0.95, infinite variance) is flagged in each of 10 draws of
    /// 10,000, `c = 0.75` (shape 0.25) in none. The fits spread by about 0.045 around 0.875
    /// and 0.25 here (the tail's slowly varying factor `1/sqrt(log w)` pulls them below the
    /// asymptotic shape): the threshold lies about 4 and 10 spreads away.
    #[test]
    fn a_narrowed_gaussian_proposal_is_flagged() {
        let shape = |c: f64, seed: u64| {
            let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
            let lw: Vec<f64> = (0..10_000)
                .map(|_| {
                    let x: f64 = c.sqrt()
                        * rand_distr::Distribution::<f64>::sample(
                            &rand_distr::StandardNormal,
                            &mut rng,
                        );
                    // log N(x; 0, 1) - log N(x; 0, c)
                    -0.5 * x * x * (1.0 - 1.0 / c) + 0.5 * c.ln()
                })
                .collect();
            pareto_k(&lw)
        };
        for seed in 0..10 {
            let narrow = shape(0.05, seed);
            let bounded = shape(0.75, 100 + seed);
            println!("seed {seed}: c = 0.05: k {narrow:.3}; c = 0.75: k {bounded:.3}");
            assert!(narrow > RELIABLE_K, "c = 0.05: k {narrow}");
            assert!(bounded < RELIABLE_K, "c = 0.75: k {bounded}");
        }
    }
}
