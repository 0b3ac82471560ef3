//! One estimate from several draws of a control step, unbiased.
//!
//! Each draw `d` gives an unbiased `psi_d` given the draws before it (its proposal is a
//! function of them). Any combination `sum_d c_d psi_d` whose coefficients are fixed before
//! their draw is made, and sum to one, is then unbiased too: `E[c_d psi_d] = E[c_d] psi`
//! step by step. The coefficients here follow the draws' expected effective sample sizes:
//! a draw whose law was fitted to a draw of effective sample size `e` (its expected own)
//! takes the fraction `e / (e + max(e, target))` of the weight not yet given, as if one more
//! draw, at least at the target, were to follow; a draw whose law is a guess (the rest law, a
//! mode search, widened noise) gets none; the last draw, known to be the last before it is
//! made, takes what is left. Weighting draws by their own
//! effective sample size would bias the estimate: a draw that missed the heavy weights looks
//! better than one that found them.

use crate::rollout::Rollout;

/// The draws kept for the estimate so far.
#[derive(Debug)]
pub(super) struct Combination {
    remaining: f64,
    draws: Vec<(Vec<Rollout>, f64, usize)>,
}

impl Combination {
    pub(super) fn new() -> Self {
        Self {
            remaining: 1.0,
            draws: Vec::new(),
        }
    }

    /// The coefficient of the next draw, decided before it is made. `predicted`: the
    /// effective sample size of the draw its law was fitted to (`None` for a law that was
    /// not fitted); `target`: the effective sample size the last draw is expected to reach.
    pub(super) fn coefficient(&self, last: bool, predicted: Option<f64>, target: f64) -> f64 {
        match predicted {
            _ if last => self.remaining,
            Some(e) if e > 0.0 => self.remaining * e / (e + e.max(target)),
            _ => 0.0,
        }
    }

    /// Keeps a draw made with `coefficient`; `lineage` names the set of laws it was drawn
    /// from (rollouts of different sets number their mixture components differently).
    pub(super) fn keep(&mut self, rollouts: &[Rollout], coefficient: f64, lineage: usize) {
        if coefficient > 0.0 {
            self.remaining -= coefficient;
            self.draws.push((rollouts.to_vec(), coefficient, lineage));
        }
    }

    /// The pooled rollouts, each weight scaled so that their plain mean is
    /// `sum_d c_d psi_d` (a draw of `n_d` of the pool's `n` rollouts by `c_d n / n_d`: draws
    /// sized to a deadline differ), and the part of them drawn from the laws of `lineage`
    /// (for fitting the next law). A single draw is its own estimate: no pool (`None`), and
    /// its rollouts as they were.
    pub(super) fn pooled(mut self, lineage: usize) -> (Option<Vec<Rollout>>, Vec<Rollout>) {
        if self.draws.len() == 1 {
            let (rollouts, _, _) = self.draws.pop().expect("one draw");
            return (None, rollouts);
        }
        let total: usize = self.draws.iter().map(|(r, _, _)| r.len()).sum();
        let mut all = Vec::new();
        let mut own = Vec::new();
        for (rollouts, c, l) in self.draws {
            let offset = (c * total as f64 / rollouts.len() as f64).ln();
            for mut r in rollouts {
                r.log_weight += offset;
                if l == lineage {
                    own.push(r.clone());
                }
                all.push(r);
            }
        }
        (Some(all), own)
    }

    /// The estimate of the draws kept when the next, meant to follow, was abandoned at the
    /// deadline: their coefficients scaled to sum to one, as [`Combination::pooled`] pools
    /// them, with the size of the last one kept if it is of `lineage` (else 0). `None` when
    /// no draw was kept. Each coefficient was fixed before its draw, but the rescaling by
    /// `1/given` is not: whether a draw is abandoned depends on wall time, and wall time on
    /// the draws' contents (dead rollouts end early). The estimate is then consistent, with a
    /// bias of order `1/N`, not unbiased; a step that was not cut short keeps its exact
    /// coefficients.
    pub(super) fn pooled_so_far(
        mut self,
        lineage: usize,
    ) -> Option<(Vec<Rollout>, Vec<Rollout>, usize)> {
        let given = 1.0 - self.remaining;
        if self.draws.is_empty() || given <= 0.0 {
            return None;
        }
        let last_size = self
            .draws
            .last()
            .filter(|(_, _, l)| *l == lineage)
            .map_or(0, |(r, _, _)| r.len());
        for (_, c, _) in &mut self.draws {
            *c /= given;
        }
        self.remaining = 0.0;
        let (all, own) = if self.draws.len() == 1 {
            let (rollouts, _, l) = self.draws.pop().expect("one draw");
            let own = if l == lineage {
                rollouts.clone()
            } else {
                Vec::new()
            };
            (rollouts, own)
        } else {
            let (all, own) = self.pooled(lineage);
            (all.expect("several draws are pooled"), own)
        };
        Some((all, own, last_size))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn draw(weights: &[f64]) -> Vec<Rollout> {
        weights.iter().map(|w| Rollout::weighted(w.ln())).collect()
    }

    /// The pooled plain mean of the weights is `sum_d c_d psi_d`, the coefficients sum to
    /// one, a guessed law's draw is left out, and only the last set of laws is kept for
    /// fitting.
    #[test]
    fn pooled_mean_is_the_combination_of_the_draws() {
        let mut c = Combination::new();
        let target = 20.0;
        let first = c.coefficient(false, None, target);
        assert_eq!(first, 0.0);
        c.keep(&draw(&[5.0, 0.0]), first, 0);
        let second = c.coefficient(false, Some(5.0), target);
        assert!((second - 0.2).abs() < 1e-12);
        c.keep(&draw(&[1.0, 3.0]), second, 1);
        let third = c.coefficient(false, Some(40.0), target);
        assert!((third - 0.4).abs() < 1e-12);
        c.keep(&draw(&[2.0, 2.0]), third, 2);
        let last = c.coefficient(true, Some(1.0), target);
        assert!((last - 0.4).abs() < 1e-12);
        assert!((second + third + last - 1.0).abs() < 1e-12);
        c.keep(&draw(&[4.0, 0.0]), last, 2);
        let (all, own) = c.pooled(2);
        let all = all.expect("several draws are pooled");
        assert_eq!((all.len(), own.len()), (6, 4));
        let mean: f64 = all.iter().map(|r| r.log_weight.exp()).sum::<f64>() / all.len() as f64;
        let expected = 0.2 * 2.0 + 0.4 * 2.0 + 0.4 * 2.0;
        assert!((mean - expected).abs() < 1e-12, "{mean} vs {expected}");
    }

    /// Draws of different sizes (sized to a deadline) keep the combination's mean.
    #[test]
    fn draws_of_different_sizes_keep_the_combination() {
        let mut c = Combination::new();
        let first = c.coefficient(false, Some(20.0), 20.0);
        assert!((first - 0.5).abs() < 1e-12);
        c.keep(&draw(&[1.0, 3.0, 5.0, 7.0]), first, 0);
        c.keep(&draw(&[10.0]), c.coefficient(true, Some(20.0), 20.0), 0);
        let (all, _) = c.pooled(0);
        let all = all.expect("pooled");
        let mean: f64 = all.iter().map(|r| r.log_weight.exp()).sum::<f64>() / all.len() as f64;
        assert!((mean - (0.5 * 4.0 + 0.5 * 10.0)).abs() < 1e-12, "{mean}");
    }

    /// A combination cut short by an abandoned draw: the kept draws' coefficients, scaled
    /// to sum to one, weigh them; with nothing kept there is no estimate.
    #[test]
    fn an_abandoned_draw_leaves_the_kept_ones_in_proportion() {
        let mut c = Combination::new();
        let first = c.coefficient(false, Some(20.0), 20.0);
        c.keep(&draw(&[1.0, 3.0]), first, 0);
        let second = c.coefficient(false, Some(20.0), 20.0);
        c.keep(&draw(&[6.0, 10.0]), second, 1);
        // 0.5 and 0.25 given: scaled to 2/3 and 1/3 of the mean of the two draws' psi.
        let (all, own, last) = c.pooled_so_far(1).expect("two draws kept");
        assert_eq!((all.len(), own.len(), last), (4, 2, 2));
        let mean: f64 = all.iter().map(|r| r.log_weight.exp()).sum::<f64>() / all.len() as f64;
        let expected = 2.0 / 3.0 * 2.0 + 1.0 / 3.0 * 8.0;
        assert!((mean - expected).abs() < 1e-12, "{mean} vs {expected}");
        let mut guessed = Combination::new();
        guessed.keep(&draw(&[1.0]), guessed.coefficient(false, None, 20.0), 0);
        assert!(guessed.pooled_so_far(0).is_none());
        let mut one = Combination::new();
        one.keep(
            &draw(&[2.0, 4.0]),
            one.coefficient(false, Some(5.0), 20.0),
            0,
        );
        let (all, own, last) = one.pooled_so_far(0).expect("one draw kept");
        assert_eq!((all.len(), own.len(), last), (2, 2, 2));
        assert_eq!(all[1].log_weight, 4.0f64.ln());
    }

    /// One draw is returned unchanged.
    #[test]
    fn a_single_draw_is_its_own_estimate() {
        let mut c = Combination::new();
        c.keep(&draw(&[1.5, 2.5]), c.coefficient(true, None, 20.0), 0);
        let (all, own) = c.pooled(0);
        assert!(all.is_none());
        assert_eq!(own.len(), 2);
        assert_eq!(own[0].log_weight, 1.5f64.ln());
    }
}
