//! The Laplace approximation and the Laplace-guided sampler against the paper's double slit
//! (Fig. 2): x from -10 to 10 in steps of 0.5, t = 0.

mod common;
use common::*;
use pathint::estimator;
use pathint::laplace::{Laplace, LaplaceSettings, laplace};
use pathint::plant::PointMass;
use pathint::problem::Problem;
use pathint::rng::{Purpose, StreamKey};
use pathint::rollout::{self, RolloutRequest};
use pathint::sampler::Proposal;

const OPENINGS: [(f64, f64); 2] = [(-6.0, -4.0), (6.0, 8.0)];

fn grid() -> impl Iterator<Item = f64> {
    (0..=40).map(|i| -10.0 + 0.5 * i as f64)
}

fn key(seed: u64) -> StreamKey {
    StreamKey {
        seed,
        purpose: Purpose::Rollout,
        episode: 0,
        step: 0,
        index: 0,
    }
}

fn exact_j(x: f64) -> f64 {
    -0.1 * slit_log_psi(x, 0.1, 1.0, 1.0, 1.0, &OPENINGS, 1.0)
}

/// The modes at every grid point (the search is deterministic for a seed).
fn modes_on_grid(problem: &Problem<PointMass>) -> Vec<(f64, Laplace)> {
    let scenario = bundled("double_slit.toml");
    grid()
        .map(|x| {
            let start = state(&scenario, [0.0, x, 0.0]);
            (
                x,
                laplace(
                    problem,
                    &start,
                    100,
                    &[],
                    &LaplaceSettings::default(),
                    key(1),
                ),
            )
        })
        .collect()
}

/// Laplace-guided estimate of J at `x` with the given modes.
fn guided_j(problem: &Problem<PointMass>, x: f64, l: &Laplace, samples: usize, seed: u64) -> f64 {
    let scenario = bundled("double_slit.toml");
    let start = state(&scenario, [0.0, x, 0.0]);
    let proposal = Proposal::laplace(problem, l);
    let request = RolloutRequest {
        start: &start,
        steps: 100,
        proposal: &proposal,
        samples,
        key: key(seed),
        kept_inputs: 1,
        keep_paths: false,
        keep_states: false,
    };
    let rollouts = rollout::sample(problem, &request);
    estimator::estimate(&rollouts, 0.1, &[0.0], 1).cost_to_go
}

#[test]
fn laplace_modes_and_guided_sampler_reproduce_fig2() {
    let scenario = bundled("double_slit.toml");
    let problem = scenario.point_mass_problem().unwrap();
    let grid_modes = modes_on_grid(&problem);

    // Laplace against the closed form, and the modes through the openings.
    let mut shifts = Vec::new();
    let mut worst: f64 = 0.0;
    for (x, l) in &grid_modes {
        let (exact, actions) = slit_laplace(*x, 0.1, 1.0, 1.0, &OPENINGS, 1.0);
        assert!(
            (l.cost_to_go - exact).abs() < 0.02,
            "x={x}: J_laplace {} vs {exact}",
            l.cost_to_go
        );
        worst = worst.max((l.cost_to_go - exact).abs());
        shifts.push(l.cost_to_go - exact_j(*x));
        // Every mode crosses the wall (step 50, x = 1) inside an opening, no two the same one.
        let mut used = Vec::new();
        for m in &l.modes {
            let y = m.states[50].q[1];
            let opening = OPENINGS.iter().position(|(a, b)| *a <= y && y <= *b);
            assert!(
                opening.is_some(),
                "x={x}: a mode crosses the wall at y = {y}"
            );
            assert!(
                !used.contains(&opening),
                "x={x}: two modes through one opening"
            );
            used.push(opening);
        }
        // Where the second opening's mode carries weight (within 10 lambda of the best), it
        // is found too.
        let best = actions.iter().cloned().fold(f64::INFINITY, f64::min);
        let relevant = actions.iter().filter(|s| **s - best < 1.0).count();
        assert!(
            l.modes.len() >= relevant,
            "x={x}: {} modes found, {relevant} relevant",
            l.modes.len()
        );
    }
    let (lo, hi) = shifts
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), s| {
            (a.min(*s), b.max(*s))
        });
    println!("max |J_laplace - closed-form Laplace| = {worst:.4}");
    println!("J_laplace - J_exact over the grid: {lo:.4} .. {hi:.4}");

    // Laplace-guided Monte Carlo, N = 100 per x.
    let max_error = |seed: u64| -> f64 {
        grid_modes
            .iter()
            .map(|(x, l)| (guided_j(&problem, *x, l, 100, seed) - exact_j(*x)).abs())
            .fold(0.0, f64::max)
    };
    let seed1 = max_error(1);
    let over_seeds: Vec<f64> = (1..=10).map(max_error).collect();
    let mean = over_seeds.iter().sum::<f64>() / 10.0;
    println!(
        "max |J_MC - J_exact|: seed 1 {seed1:.4}; mean over seeds 1..10 {mean:.4} ({over_seeds:.3?})"
    );
    assert!(seed1 <= 0.1, "seed 1: {seed1}");
    assert!(mean <= 0.1, "mean over 10 seeds: {mean}");
}

/// The naive sampler at N = 100 on the same grid fails as the paper says, and reports it:
/// where no rollout survives, `cost_to_go` is infinite (`"inf"` in JSON) with
/// `alive_fraction = 0` and `ess = 0`; never a NaN.
#[test]
fn naive_sampler_failure_on_the_grid_is_reported_honestly() {
    let mut scenario = bundled("double_slit.toml");
    scenario.settings.samples = 100;
    scenario.settings.sampler = pathint::sampler::SamplerKind::Naive;
    let c = controller(&scenario);
    let mut dead = 0;
    for x in grid() {
        let e = c
            .estimate(&state(&scenario, [0.0, x, 0.0]), 0.0)
            .unwrap()
            .estimate;
        let json = serde_json::to_value(&e).unwrap();
        assert!(
            !json.to_string().to_lowercase().contains("nan"),
            "x={x}: {json}"
        );
        if e.alive_fraction == 0.0 {
            dead += 1;
            assert_eq!(e.cost_to_go, f64::INFINITY);
            assert_eq!(json["cost_to_go"], "inf");
            assert_eq!(e.ess, 0.0);
        } else {
            assert!(e.cost_to_go.is_finite() && e.ess >= 1.0);
        }
    }
    // Between the openings (|x| < 2 or so) survival is below 1e-3 per rollout.
    assert!(dead >= 5, "only {dead} dead estimates");
    println!("naive N = 100: {dead} of 41 grid points have no surviving rollout");
}

/// Unbiasedness of the mixture weights: with a deliberately poor extra component (a constant
/// drift straight into the wall) mixed into the Laplace proposal, the mean of psi over 40
/// seeds matches the exact psi within 3 standard errors of that mean.
#[test]
fn mixture_with_a_poor_component_stays_unbiased() {
    // The paper's wall, 2e-5 thick with a ball of radius 1e-5: the bundled wall (2e-3 thick,
    // radius 1e-3, crossed within one step) kills a few per cent more than the infinitely thin
    // wall of the closed form, which would show here as a bias of psi.
    let scenario = slit_scenario(1.0, 0.1, 1.0, 2.0, &OPENINGS, Some(1.0), 200);
    let problem = scenario.point_mass_problem().unwrap();
    let x = -5.0;
    let start = state(&scenario, [0.0, x, 0.0]);
    let l = laplace(
        &problem,
        &start,
        100,
        &[],
        &LaplaceSettings::default(),
        key(1),
    );
    let mut components = Proposal::laplace(&problem, &l).components().to_vec();
    for c in &mut components {
        c.share *= 0.6;
    }
    components.push(pathint::sampler::Component {
        drift: vec![5.0; 100],
        share: 0.4,
        feedback: None,
        noise_scale: 1.0,
        shaping: None,
    });
    let proposal = Proposal::mixture(components).unwrap();
    let exact_psi = slit_log_psi(x, 0.1, 1.0, 1.0, 1.0, &OPENINGS, 1.0).exp();
    let ratios: Vec<f64> = (0..40)
        .map(|seed| {
            let request = RolloutRequest {
                start: &start,
                steps: 100,
                proposal: &proposal,
                samples: 200,
                key: key(100 + seed),
                kept_inputs: 1,
                keep_paths: false,
                keep_states: false,
            };
            let rollouts = rollout::sample(&problem, &request);
            (estimator::estimate(&rollouts, 0.1, &[0.0], 1).log_psi.exp()) / exact_psi
        })
        .collect();
    let n = ratios.len() as f64;
    let mean = ratios.iter().sum::<f64>() / n;
    let se = (ratios.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / (n - 1.0) / n).sqrt();
    println!("mean psi / exact psi = {mean:.4} +- {se:.4}");
    assert!((mean - 1.0).abs() < 3.0 * se, "mean ratio {mean} (se {se})");
    assert!(se < 0.1, "the test has power: se {se}");
}
