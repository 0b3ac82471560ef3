//! Control-step times against their deadline: a median hides the tail, so every report of
//! step times carries its 90th and 99th percentiles, its maximum and the steps that missed
//! the deadline.

use serde::{Deserialize, Serialize};

/// Wall times of a set of control steps (ms), summarised.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StepTimes {
    /// Median control step.
    pub median_step_ms: f64,
    /// 90th percentile.
    pub p90_step_ms: f64,
    /// 99th percentile.
    pub p99_step_ms: f64,
    /// The slowest control step.
    pub max_step_ms: f64,
    /// Control steps slower than the deadline.
    pub deadline_misses: usize,
}

impl StepTimes {
    /// The summary of `ms` against `deadline_ms` (all zero for no steps).
    pub fn of(ms: &[f64], deadline_ms: f64) -> Self {
        if ms.is_empty() {
            return Self::default();
        }
        let mut sorted = ms.to_vec();
        sorted.sort_by(f64::total_cmp);
        Self {
            median_step_ms: crate::math::median(&sorted),
            p90_step_ms: quantile(&sorted, 0.90),
            p99_step_ms: quantile(&sorted, 0.99),
            max_step_ms: sorted[sorted.len() - 1],
            deadline_misses: ms.iter().filter(|&&t| t > deadline_ms).count(),
        }
    }
}

/// The `p`-quantile of sorted values: the smallest value with at least a fraction `p` of the
/// values at or below it (a step time that was actually measured, never interpolated).
pub fn quantile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let rank = (p * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_are_measured_values_and_misses_count_the_late_steps() {
        let ms: Vec<f64> = (1..=100).rev().map(f64::from).collect();
        let t = StepTimes::of(&ms, 95.0);
        assert_eq!(t.median_step_ms, 50.5);
        assert_eq!(t.p90_step_ms, 90.0);
        assert_eq!(t.p99_step_ms, 99.0);
        assert_eq!(t.max_step_ms, 100.0);
        assert_eq!(t.deadline_misses, 5);
        assert_eq!(StepTimes::of(&[], 1.0), StepTimes::default());
        assert_eq!(quantile(&[3.0], 0.99), 3.0);
    }
}
