//! Two estimator defects and the tests that would have caught them: mixture weights must use
//! the realised allocation of the rollouts, and a diverging rollout must die (and be counted)
//! instead of turning psi and u into NaN.

mod common;
use common::*;
use pathint::math::log_sum_exp;
use pathint::rng::{Purpose, StreamKey};
use pathint::rollout::{self, RolloutRequest};
use pathint::sampler::{Component, Proposal};
use std::path::Path;

/// A mixture of the uncontrolled diffusion and a far drift, shares 1/2 each, at N = 3: the
/// stratified allocation gives the components 1 and 2 rollouts (N * share = 1.5 is not a whole
/// number). Over 20000 seeds the mean of psi is the exact psi within 3 standard errors with
/// the realised fractions (1/3, 2/3) in the density; the same rollouts weighed with the planned
/// shares (the old estimator) are off by more than 10 standard errors.
#[test]
fn mixture_weights_use_the_realised_counts() {
    let scenario = bundled("free_diffusion.toml");
    let problem = scenario.point_mass_problem().unwrap();
    let (y, lambda, nu, steps) = (1.0, 1.0, 1.0, 100);
    let start = state(&scenario, [0.0, y, 0.0]);
    let proposal = Proposal::mixture(vec![
        Component::open_loop(vec![0.0; steps], 0.5),
        Component::open_loop(vec![3.0; steps], 0.5),
    ])
    .unwrap();
    assert_eq!(proposal.counts(3), vec![1, 2]);
    let exact = free_log_psi(y, lambda, nu, 1.0).exp();
    let (mut new, mut old) = (Vec::new(), Vec::new());
    for seed in 0..20000 {
        let request = RolloutRequest {
            start: &start,
            steps,
            proposal: &proposal,
            samples: 3,
            key: StreamKey {
                seed,
                purpose: Purpose::Rollout,
                episode: 0,
                step: 0,
                index: 0,
            },
            kept_inputs: 1,
            keep_paths: false,
            keep_states: false,
        };
        let rollouts = rollout::sample(&problem, &request);
        let mean_w = |log_w: &dyn Fn(&rollout::Rollout) -> f64| {
            rollouts.iter().map(|r| log_w(r).exp()).sum::<f64>() / 3.0 / exact
        };
        new.push(mean_w(&|r| r.log_weight));
        old.push(mean_w(&|r| {
            let planned = log_sum_exp(r.log_ratios.iter().map(|g| 0.5f64.ln() + g));
            -r.state_cost / lambda - planned
        }));
    }
    let stats = |xs: &[f64]| {
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let se = (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0) / n).sqrt();
        (mean, se)
    };
    let (m_new, se_new) = stats(&new);
    let (m_old, se_old) = stats(&old);
    println!(
        "psi / exact: realised counts {m_new:.4} +- {se_new:.4}, planned shares {m_old:.4} +- {se_old:.4}"
    );
    assert!((m_new - 1.0).abs() < 3.0 * se_new, "{m_new} +- {se_new}");
    assert!((m_old - 1.0).abs() > 10.0 * se_old, "{m_old} +- {se_old}");
}

/// A force-driven ball with noise far beyond f32 range: its states overflow in Rapier.
fn diverging_scenario() -> std::path::PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR"));
    let path = dir.join("diverging.toml");
    std::fs::write(
        &path,
        "name = \"diverging\"\n[plant]\ntype = \"point_mass\"\nradius = 0.01\ncontrol = \"force\"\n\
         actuated = [\"y\"]\n[noise]\nnu = 1e80\nlambda = 1.0\n[task]\nduration = 0.2\ndt = 0.02\n\
         terminal_cost = { type = \"quadratic\", axes = [\"y\"], target = [0.0], weight = 1.0 }\n\
         [[obstacle]]\nshape = \"box\"\ncenter = [0.0, 5.0, 0.0]\nhalf_extents = [1.0, 0.1, 1.0]\n\
         [controller]\nsamples = 50\n",
    )
    .unwrap();
    path
}

fn assert_no_nan(text: &str) {
    assert!(
        !text.contains("NaN") && !text.contains("\"nan\"") && !text.contains("null"),
        "a non-finite number leaked: {text}"
    );
}

#[test]
fn a_diverging_plant_gives_no_nan_and_counts_its_deaths() {
    let path = diverging_scenario();
    let out = pathint(&["estimate".as_ref(), path.as_os_str(), "--json".as_ref()]);
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert_no_nan(&text);
    let e = json(&out);
    assert_eq!(e["diverged"], 50, "{e}");
    assert_eq!(e["cost_to_go"], "inf");
    assert_eq!(e["reliable"], false);

    let out = pathint(&[
        "run".as_ref(),
        path.as_os_str(),
        "--episodes".as_ref(),
        "2".as_ref(),
        "--json".as_ref(),
    ]);
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert_no_nan(&text);
    let r = json(&out);
    assert!(
        r["summary"]["diverged_rollouts"].as_u64().unwrap() > 0,
        "{r}"
    );
    for e in r["episodes"].as_array().unwrap() {
        assert_eq!(e["survived"], false, "{e}");
        assert!(e["death"].as_str().unwrap().contains("diverged"), "{e}");
    }
}
