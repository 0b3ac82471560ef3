//! The adaptive sampler (path integral cross entropy in every control step) against the
//! paper's closed forms: unbiased, healthy weights, and the Fig. 2 grid at N = 100.

mod common;
use common::*;
use pathint::sampler::SamplerKind;

const OPENINGS: [(f64, f64); 2] = [(-6.0, -4.0), (6.0, 8.0)];

fn adaptive(
    mut scenario: pathint::scenario::Scenario,
    samples: usize,
    seed: u64,
) -> pathint::controller::Controller<pathint::plant::PointMass> {
    scenario.settings.sampler = SamplerKind::Adaptive;
    scenario.settings.samples = samples;
    scenario.settings.seed = seed;
    controller(&scenario)
}

/// Free diffusion (`phi = y^2/2`, no obstacle): J within 3 reported standard errors of the
/// closed form at five states, N = 1000, and the weights healthy (ESS at least the target).
#[test]
fn free_diffusion_estimates_match_the_closed_form() {
    let scenario = bundled("free_diffusion.toml");
    let (lambda, nu) = (1.0, 1.0);
    for (i, (y, t)) in [(0.0, 0.0), (1.0, 0.0), (-2.0, 0.3), (3.0, 0.5), (0.5, 0.9)]
        .into_iter()
        .enumerate()
    {
        let c = adaptive(scenario.clone(), 1000, 10 + i as u64);
        let e = c.estimate(&state(&scenario, [t, y, 0.0]), t).unwrap();
        let exact = -lambda * free_log_psi(y, lambda, nu, 1.0 - t);
        let est = &e.estimate;
        println!(
            "y {y} t {t}: J {:.5} +- {:.5} (exact {exact:.5}), ESS {:.0}, draws {}",
            est.cost_to_go, est.std_error, est.ess, e.draws
        );
        assert!(est.reliable && est.ess >= 200.0, "ESS {}", est.ess);
        assert!(
            (est.cost_to_go - exact).abs() < 3.0 * est.std_error,
            "y {y} t {t}: J {} +- {} vs {exact}",
            est.cost_to_go,
            est.std_error
        );
    }
}

/// The paper's double slit with the thin wall of the closed form (2e-5 thick): J within 3
/// reported standard errors of the erf value at five starts (from the shadow of an opening to
/// four standard deviations from both), N = 1000.
#[test]
fn double_slit_estimates_match_the_closed_form() {
    let scenario = slit_scenario(1.0, 0.1, 1.0, 2.0, &OPENINGS, Some(1.0), 1000);
    for (i, y) in [-5.0, -2.0, 0.0, 3.0, 7.0].into_iter().enumerate() {
        let c = adaptive(scenario.clone(), 1000, 20 + i as u64);
        let e = c.estimate(&state(&scenario, [0.0, y, 0.0]), 0.0).unwrap();
        let exact = -0.1 * slit_log_psi(y, 0.1, 1.0, 1.0, 1.0, &OPENINGS, 1.0);
        let est = &e.estimate;
        println!(
            "y {y}: J {:.5} +- {:.5} (exact {exact:.5}), ESS {:.0}, alive {:.2}, draws {}",
            est.cost_to_go, est.std_error, est.ess, est.alive_fraction, e.draws
        );
        assert!(est.reliable, "ESS {}", est.ess);
        assert!(
            (est.cost_to_go - exact).abs() < 3.0 * est.std_error,
            "y {y}: J {} +- {} vs {exact}",
            est.cost_to_go,
            est.std_error
        );
    }
}

/// Unbiasedness of psi itself: over 40 seeds at y = 0 (the openings four standard deviations
/// away, where the sampler must explore) the mean of psi / psi_exact is 1 within 3 standard
/// errors of that mean, N = 1000. A standard error under 0.05 makes the check a real one.
#[test]
fn psi_is_unbiased_over_seeds() {
    let scenario = slit_scenario(1.0, 0.1, 1.0, 2.0, &OPENINGS, Some(1.0), 1000);
    let y = 0.0;
    let exact = slit_log_psi(y, 0.1, 1.0, 1.0, 1.0, &OPENINGS, 1.0).exp();
    let ratios: Vec<f64> = (0..40)
        .map(|seed| {
            let c = adaptive(scenario.clone(), 1000, 100 + seed);
            let e = c.estimate(&state(&scenario, [0.0, y, 0.0]), 0.0).unwrap();
            e.estimate.log_psi.exp() / exact
        })
        .collect();
    let n = ratios.len() as f64;
    let mean = ratios.iter().sum::<f64>() / n;
    let se = (ratios.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / (n - 1.0) / n).sqrt();
    println!("mean psi / exact psi = {mean:.4} +- {se:.4}");
    assert!((mean - 1.0).abs() < 3.0 * se, "mean ratio {mean} (se {se})");
    assert!(se < 0.05, "the test has power: se {se}");
}

/// The largest |J - J_exact| over Fig. 2's grid (y from -10 to 10 by 0.5) on the bundled
/// scenario with the default sampler at N = 100, and where it is.
fn fig2_largest_error(scenario: &pathint::scenario::Scenario, seed: u64) -> (f64, f64) {
    let exact = |y: f64| -0.1 * slit_log_psi(y, 0.1, 1.0, 1.0, 1.0, &OPENINGS, 1.0);
    let c = adaptive(scenario.clone(), 100, seed);
    (0..=40)
        .map(|i| {
            let y = -10.0 + 0.5 * i as f64;
            let e = c.estimate(&state(scenario, [0.0, y, 0.0]), 0.0).unwrap();
            ((e.estimate.cost_to_go - exact(y)).abs(), y)
        })
        .fold((0.0, 0.0), |a, b| if b.0 > a.0 { b } else { a })
}

/// Fig. 2's grid at N = 100 over seeds 1 to 3. The goal is a mean over seeds of the largest
/// error of at most 0.05; one seed's largest error spreads with a standard deviation of
/// 0.016 (ten seeds, docs/results.md), so a mean of three seeds above
/// `0.05 + 2.33 x 0.016 / sqrt(3) = 0.072` would happen with probability 0.01 if the goal
/// held with nothing to spare. This guards against a gross regression only: whether the
/// goal holds is the ten-seed study's to say. A single pinned seed is no gate: seeds alone
/// fall on either side of 0.05.
#[test]
fn fig2_grid_at_100_samples_over_three_seeds() {
    let scenario = bundled("double_slit.toml");
    let worst: Vec<(f64, f64)> = (1..=3)
        .map(|seed| fig2_largest_error(&scenario, seed))
        .collect();
    let mean = worst.iter().map(|w| w.0).sum::<f64>() / worst.len() as f64;
    println!("(largest error, at y) per seed: {worst:.4?}, mean {mean:.4}");
    let bound = 0.05 + 2.33 * 0.016 / 3f64.sqrt();
    assert!(mean <= bound, "mean of seeds 1-3: {mean} > {bound:.4}");
}

/// The same over seeds 1 to 10: the mean of the largest errors at most 0.05 (ten minutes,
/// so not in the default run; docs/results.md quotes it).
#[test]
#[ignore = "ten minutes; docs/results.md quotes the result"]
fn fig2_grid_at_100_samples_over_ten_seeds() {
    let scenario = bundled("double_slit.toml");
    let worst: Vec<(f64, f64)> = (1..=10)
        .map(|seed| fig2_largest_error(&scenario, seed))
        .collect();
    println!("(largest error, at y) per seed: {worst:.3?}");
    let worst: Vec<f64> = worst.into_iter().map(|w| w.0).collect();
    let mean = worst.iter().sum::<f64>() / worst.len() as f64;
    println!("largest error per seed {worst:.3?}, mean {mean:.4}");
    assert!(mean <= 0.05, "mean over seeds: {mean}");
}
