//! Every kind of proposal weighs its rollouts exactly: with no cost and nothing that kills,
//! `psi = E[exp(-S/lambda)] = 1` whatever the proposal, so the mean of the estimates of
//! `psi` over independent seeds must be 1 within its standard error.

mod common;
use common::*;
use nalgebra::DMatrix;
use pathint::estimator;
use pathint::lqr::Feedback;
use pathint::plant::PointMass;
use pathint::problem::Problem;
use pathint::rollout::{self, RolloutRequest};
use pathint::sampler::{Component, NoiseShaping, Proposal};
use pathint::scenario::Scenario;
use std::path::Path;

const STEPS: usize = 20;
const M: usize = 2;

/// A free point mass actuated in x and y, correlated noise, no cost, no obstacle.
fn free_problem() -> (Scenario, Problem<PointMass>) {
    let text = "name = \"free\"\n[plant]\ntype = \"point_mass\"\nradius = 0.01\ncontrol = \"velocity\"\n\
                actuated = [\"x\", \"y\"]\n[noise]\nnu = [[1.0, 0.3], [0.3, 0.5]]\nlambda = 0.2\n\
                [task]\nduration = 0.4\ndt = 0.02\n[controller]\nsamples = 100\n";
    let scenario = Scenario::parse(text, Path::new("free.toml")).expect("valid scenario");
    let problem = scenario.point_mass_problem().expect("a point mass");
    (scenario, problem)
}

/// 10,000 rollouts of `STEPS` steps from `start`, drawn from `proposal` with `seed`'s streams.
fn draw(
    problem: &Problem<PointMass>,
    start: &pathint::plant::PlantState,
    proposal: &Proposal,
    seed: u64,
) -> Vec<pathint::rollout::Rollout> {
    let request = RolloutRequest {
        start,
        steps: STEPS,
        proposal,
        samples: 10_000,
        key: rollout_key(seed),
        kept_inputs: 1,
        keep_paths: false,
        keep_states: false,
    };
    rollout::sample(problem, &request)
}

/// A drift that turns, a feedback towards a moving reference, noise widened, and noise shaped
/// (narrowed to a twentieth of the plant's in a rotated direction, widened in the other)
/// with its defensive part: each alone and all mixed.
fn proposals(problem: &Problem<PointMass>) -> Vec<(&'static str, Proposal)> {
    let drift: Vec<f64> = (0..STEPS * M)
        .map(|i| {
            if i % 2 == 0 {
                1.0
            } else {
                -0.5 + 0.05 * (i / 2) as f64
            }
        })
        .collect();
    let n = 6;
    let mut gains = vec![0.0; STEPS * M * n];
    let mut reference = vec![0.0; STEPS * n];
    for k in 0..STEPS {
        gains[k * M * n] = 1.0; // u_x -= x - x_k
        gains[k * M * n + n + 1] = 0.7; // u_y -= 0.7 (y - y_k)
        reference[k * n] = 0.03 * k as f64;
        reference[k * n + 1] = -0.02 * k as f64;
    }
    let feedback = Feedback {
        n,
        gains,
        reference,
    };
    let nu = problem.noise.nu().clone();
    let base = &nu / problem.dt;
    let l = base.clone().cholesky().expect("positive definite").l();
    let rotation = DMatrix::from_row_slice(2, 2, &[0.8, -0.6, 0.6, 0.8]);
    let covariances: Vec<DMatrix<f64>> = (0..STEPS)
        .map(|k| {
            let narrow = 0.05 + 0.02 * k as f64;
            let relative = &rotation
                * DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![narrow, 1.3]))
                * rotation.transpose();
            &l * relative * l.transpose()
        })
        .collect();
    let shaping = NoiseShaping::from_covariances(&nu, problem.dt, &covariances).expect("shaped");
    let plain = Component::open_loop(drift.clone(), 1.0);
    let with_feedback = Component {
        feedback: Some(feedback),
        ..plain.clone()
    };
    let widened = Component {
        noise_scale: 1.3,
        ..plain.clone()
    };
    let shaped = Component {
        shaping: Some(shaping),
        drift: drift.iter().map(|d| -0.5 * d).collect(),
        ..with_feedback.clone()
    };
    let one = |c: &Component| Proposal::mixture(vec![c.clone()]).expect("one component");
    vec![
        ("feedback", one(&with_feedback)),
        ("widened", one(&widened)),
        ("shaped and defensive", one(&shaped)),
        (
            "mixture",
            Proposal::mixture(vec![
                Component {
                    share: 0.2,
                    ..plain
                },
                Component {
                    share: 0.3,
                    ..with_feedback
                },
                Component {
                    share: 0.2,
                    ..widened
                },
                Component {
                    share: 0.3,
                    ..shaped
                },
            ])
            .expect("a mixture"),
        ),
    ]
}

/// N = 10,000 rollouts a seed, 40 seeds: the mean estimate of `psi` lies within 3 of its
/// standard errors of 1 (a false alarm once in 370 per proposal), and that standard error is
/// below 0.01 (measured: 0.0013-0.0039) so the test has power against a bias of 3%.
#[test]
fn every_proposal_estimates_psi_one_without_bias() {
    let (scenario, problem) = free_problem();
    let start = state(&scenario, [0.0, 0.0, 0.0]);
    for (name, proposal) in proposals(&problem) {
        let psi: Vec<f64> = (0..40)
            .map(|seed| {
                let rollouts = draw(&problem, &start, &proposal, 500 + seed);
                estimator::estimate(&rollouts, problem.noise.lambda(), &[0.0; M], 1)
                    .log_psi
                    .exp()
            })
            .collect();
        let n = psi.len() as f64;
        let mean = psi.iter().sum::<f64>() / n;
        let se = (psi.iter().map(|p| (p - mean).powi(2)).sum::<f64>() / (n - 1.0) / n).sqrt();
        println!("{name}: mean psi {mean:.5} +- {se:.5}");
        assert!(
            (mean - 1.0).abs() < 3.0 * se,
            "{name}: mean psi {mean} (se {se})"
        );
        assert!(se < 0.01, "{name}: the test has power: se {se}");
    }
}

/// The shaped proposal with no drift and no feedback, narrowed to a twentieth of the
/// plant's noise in one direction (alone, weights of infinite variance): its defensive part
/// bounds every weight by `1/DEFENSIVE_SHARE` (against plain noise with no drift the
/// defensive part's ratio is 1), so the tail is bounded: in each of 10 draws of 10,000 the largest weight is at most 10
/// and the Pareto shape at most 0 (measured: the largest weights tie at the bound, ESS about
/// 1,010 of 10,000: the defensive rollouts carry the weight where the shaping misses).
#[test]
fn a_defended_shaped_proposal_has_bounded_weights() {
    let (scenario, problem) = free_problem();
    let start = state(&scenario, [0.0, 0.0, 0.0]);
    let (_, shaped) = proposals(&problem)
        .into_iter()
        .find(|(name, _)| name.starts_with("shaped"))
        .expect("the shaped proposal");
    let proposal = Proposal::mixture(vec![Component {
        drift: vec![0.0; STEPS * M],
        feedback: None,
        ..shaped.components()[0].clone()
    }])
    .expect("one component");
    let bound = (1.0 / pathint::sampler::DEFENSIVE_SHARE).ln();
    for seed in 0..10 {
        let rollouts = draw(&problem, &start, &proposal, 900 + seed);
        let e = estimator::estimate(&rollouts, problem.noise.lambda(), &[0.0; M], 1);
        let largest = rollouts
            .iter()
            .map(|r| r.log_weight)
            .fold(f64::NEG_INFINITY, f64::max);
        println!(
            "seed {seed}: pareto k {:.3}, ess {:.0}, largest weight {:.3}",
            e.pareto_k,
            e.ess,
            largest.exp()
        );
        assert!(largest <= bound + 1e-9, "seed {seed}: log weight {largest}");
        assert!(
            e.pareto_k <= 0.0 && e.reliable,
            "seed {seed}: k {}",
            e.pareto_k
        );
    }
}
