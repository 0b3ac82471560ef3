//! How smooth and how fast an executed path is: the squared jerk of its coordinates, and its
//! speeds and inputs as fractions of the plant's limits.

use crate::plant::PlantState;

/// Mean over the steps and coordinates of a path of the squared jerk `(Δ³q / dt³)²`, from the
/// positions alone (so that velocity-, acceleration- and torque-driven paths are measured
/// alike); `None` for fewer than four states.
pub fn mean_squared_jerk(states: &[PlantState], dt: f64) -> Option<f64> {
    if states.len() < 4 {
        return None;
    }
    let n = states[0].q.len();
    let mut sum = 0.0;
    let mut count = 0usize;
    for w in states.windows(4) {
        for i in 0..n {
            let jerk = (w[3].q[i] - 3.0 * w[2].q[i] + 3.0 * w[1].q[i] - w[0].q[i]) / dt.powi(3);
            sum += jerk * jerk;
            count += 1;
        }
    }
    (count > 0).then(|| sum / count as f64)
}

/// Largest `|x_i| / limit_i` over a sequence of vectors, for the coordinates that have a limit;
/// `None` when none has.
pub fn peak_fraction<'a>(
    values: impl IntoIterator<Item = &'a [f64]>,
    limits: &[Option<f64>],
) -> Option<f64> {
    if limits.iter().all(Option::is_none) {
        return None;
    }
    let peak = values
        .into_iter()
        .flat_map(|x| x.iter().zip(limits))
        .filter_map(|(x, l)| l.map(|l| x.abs() / l))
        .fold(0.0f64, f64::max);
    Some(peak)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn path(q: impl Fn(f64) -> f64, dt: f64, steps: usize) -> Vec<PlantState> {
        (0..=steps)
            .map(|k| PlantState {
                q: vec![q(k as f64 * dt)],
                v: vec![0.0],
            })
            .collect()
    }

    #[test]
    fn a_cubic_has_its_constant_jerk() {
        // q = t^3 has jerk 6 everywhere; the third difference of a cubic is exact.
        let jerk = mean_squared_jerk(&path(|t| t * t * t, 0.02, 50), 0.02).unwrap();
        assert!((jerk - 36.0).abs() < 1e-6, "{jerk}");
        let still = mean_squared_jerk(&path(|t| 2.0 * t * t - t, 0.02, 50), 0.02).unwrap();
        assert!(still.abs() < 1e-6, "{still}");
        assert!(mean_squared_jerk(&path(|t| t, 0.02, 2), 0.02).is_none());
    }

    #[test]
    fn peak_fraction_reads_only_limited_coordinates() {
        let v = [vec![1.0, -30.0], vec![-3.0, 0.0]];
        let limits = [Some(2.0), None];
        let peak = peak_fraction(v.iter().map(Vec::as_slice), &limits);
        assert_eq!(peak, Some(1.5));
        assert_eq!(
            peak_fraction(v.iter().map(Vec::as_slice), &[None, None]),
            None
        );
    }
}
