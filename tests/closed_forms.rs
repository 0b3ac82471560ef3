//! Estimates against the paper's closed forms. Every tolerance is a multiple of a standard
//! error that the estimator reports (checked itself in `reported_std_error_matches_spread`),
//! plus the absolute bounds the acceptance criteria name. Seeds are fixed.

mod common;
use common::*;

/// Free diffusion: J and u at several x and t within 3 reported standard errors.
#[test]
fn free_diffusion_matches_closed_form() {
    let mut scenario = bundled("free_diffusion.toml");
    scenario.settings.samples = 20_000;
    let c = controller(&scenario);
    let lambda = scenario.noise.lambda();
    for (x, t) in [(-1.0, 0.0), (0.0, 0.0), (1.5, 0.0), (1.0, 0.5), (-2.0, 0.8)] {
        let e = c
            .estimate(&state(&scenario, [t, x, 0.0]), t)
            .unwrap()
            .estimate;
        let to_go = 1.0 - t;
        let j = -lambda * free_log_psi(x, lambda, 1.0, to_go);
        let u = free_control(x, lambda, 1.0, to_go);
        assert!(
            (e.cost_to_go - j).abs() < 3.0 * e.std_error,
            "x={x} t={t}: J {} vs exact {j} (se {})",
            e.cost_to_go,
            e.std_error
        );
        assert!(
            (e.control[0] - u).abs() < 3.0 * e.control_std_error[0],
            "x={x} t={t}: u {} vs exact {u} (se {})",
            e.control[0],
            e.control_std_error[0]
        );
    }
}

/// The reported standard error of J against the spread of J over 40 independent seeds. The
/// sample standard deviation of 40 values has a relative standard error of 1/sqrt(2*39) =
/// 0.11; the ratio must lie within 3 of those of 1.
#[test]
fn reported_std_error_matches_spread() {
    let mut scenario = bundled("free_diffusion.toml");
    scenario.settings.samples = 500;
    let start = state(&scenario, [0.0, 1.0, 0.0]);
    let (mut js, mut ses) = (Vec::new(), Vec::new());
    for seed in 0..40 {
        scenario.settings.seed = 1000 + seed;
        let e = controller(&scenario)
            .estimate(&start, 0.0)
            .unwrap()
            .estimate;
        js.push(e.cost_to_go);
        ses.push(e.std_error);
    }
    let n = js.len() as f64;
    let mean = js.iter().sum::<f64>() / n;
    let sd = (js.iter().map(|j| (j - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    let reported = ses.iter().sum::<f64>() / n;
    let ratio = reported / sd;
    assert!(
        (ratio - 1.0).abs() < 3.0 / (2.0f64 * 39.0).sqrt(),
        "reported {reported} vs spread {sd}"
    );
}

/// Killing alone: the paper's wall with no end cost, J = -lambda log P(pass).
#[test]
fn killing_alone_matches_erf() {
    let openings = [(-6.0, -4.0), (6.0, 8.0)];
    let scenario = slit_scenario(1.0, 0.1, 1.0, 2.0, &openings, None, 100_000);
    let c = controller(&scenario);
    let lambda = 0.1;
    for x in [-5.0, -3.0, 7.0] {
        let e = c
            .estimate(&state(&scenario, [0.0, x, 0.0]), 0.0)
            .unwrap()
            .estimate;
        let j = -lambda * slit_log_psi(x, lambda, 1.0, 1.0, 1.0, &openings, 0.0);
        assert!(
            (e.cost_to_go - j).abs() < 3.0 * e.std_error,
            "x={x}: J {} vs exact {j} (se {})",
            e.cost_to_go,
            e.std_error
        );
    }
}

/// Killing and end cost where naive sampling works: openings (-2.5,-1), (1,2.5), R = 0.5.
#[test]
fn killing_and_end_cost_match_erf() {
    let openings = [(-2.5, -1.0), (1.0, 2.5)];
    let scenario = slit_scenario(1.0, 0.5, 1.0, 2.0, &openings, Some(1.0), 100_000);
    let c = controller(&scenario);
    let lambda = 0.5;
    for x in [-1.5, 2.0] {
        let e = c
            .estimate(&state(&scenario, [0.0, x, 0.0]), 0.0)
            .unwrap()
            .estimate;
        let j = -lambda * slit_log_psi(x, lambda, 1.0, 1.0, 1.0, &openings, 1.0);
        let err = (e.cost_to_go - j).abs();
        assert!(
            err < 3.0 * e.std_error && err < 0.02,
            "x={x}: J {} vs exact {j} (se {})",
            e.cost_to_go,
            e.std_error
        );
    }
}

/// A warm start that drives every rollout into the wall (y + 20 at the wall, where it has no
/// opening): the step draws its rollouts again from the uncontrolled diffusion, and J is the
/// naive estimate's, within 3 reported standard errors and 0.02 of the closed form as in
/// `killing_and_end_cost_match_erf`.
#[test]
fn a_plan_that_kills_every_rollout_falls_back_to_the_uncontrolled_diffusion() {
    let openings = [(-2.5, -1.0), (1.0, 2.5)];
    let mut scenario = slit_scenario(1.0, 0.5, 1.0, 2.0, &openings, Some(1.0), 100_000);
    scenario.settings.sampler = pathint::sampler::SamplerKind::Nominal;
    let mut c = controller(&scenario);
    c.set_plan(vec![20.0; 100]);
    let x = -1.5;
    let outcome = c.estimate(&state(&scenario, [0.0, x, 0.0]), 0.0).unwrap();
    assert!(outcome.fallback && !outcome.all_dead);
    let e = outcome.estimate;
    let j = -0.5 * slit_log_psi(x, 0.5, 1.0, 1.0, 1.0, &openings, 1.0);
    let err = (e.cost_to_go - j).abs();
    assert!(
        err < 3.0 * e.std_error && err < 0.02,
        "J {} vs exact {j} (se {})",
        e.cost_to_go,
        e.std_error
    );
}

/// The closed form itself against reference values of the paper's double slit (four decimals).
#[test]
fn slit_closed_form_reproduces_reference_values() {
    let openings = [(-6.0, -4.0), (6.0, 8.0)];
    for (x, j_ref) in [
        (-10.0, 2.5542),
        (-5.0, 1.1043),
        (0.0, 1.9454),
        (2.0, 2.8415),
        (7.0, 2.0555),
    ] {
        let j = -0.1 * slit_log_psi(x, 0.1, 1.0, 1.0, 1.0, &openings, 1.0);
        assert!((j - j_ref).abs() < 1e-4, "x={x}: {j} vs {j_ref}");
    }
}

/// Importance weights: the nominal sampler along the Laplace path through the left opening
/// (u = 1 until t1, then 3.636) gives J(-5, 0) within 0.02 of the exact 1.1043.
#[test]
fn nominal_sampler_along_laplace_path_is_accurate() {
    let mut scenario = bundled("double_slit.toml");
    scenario.settings.samples = 10_000;
    scenario.settings.sampler = pathint::sampler::SamplerKind::Nominal;
    let mut c = controller(&scenario);
    let plan: Vec<f64> = (0..100)
        .map(|k| if k < 50 { 1.0 } else { 4.0 / 1.1 })
        .collect();
    c.set_plan(plan);
    let e = c
        .estimate(&state(&scenario, [0.0, -5.0, 0.0]), 0.0)
        .unwrap()
        .estimate;
    let j = -0.1 * slit_log_psi(-5.0, 0.1, 1.0, 1.0, 1.0, &[(-6.0, -4.0), (6.0, 8.0)], 1.0);
    assert!(
        (e.cost_to_go - j).abs() < 0.02,
        "J {} vs exact {j}, ess {}",
        e.cost_to_go,
        e.ess
    );
    assert!(e.ess > 300.0, "ess {}", e.ess);
}

/// The naive sampler at x = 7 fails as the paper says, and says so: a handful of effective
/// samples out of 100000, reported without NaN.
#[test]
fn naive_sampler_failure_is_reported_honestly() {
    let mut scenario = bundled("double_slit.toml");
    scenario.settings.samples = 100_000;
    scenario.settings.sampler = pathint::sampler::SamplerKind::Naive;
    let e = controller(&scenario)
        .estimate(&state(&scenario, [0.0, 7.0, 0.0]), 0.0)
        .unwrap()
        .estimate;
    assert!(e.ess < 50.0, "ess {}", e.ess);
    assert!(
        (e.alive_fraction - 0.68).abs() < 0.02,
        "alive {}",
        e.alive_fraction
    );
    let json = serde_json::to_string(&e).unwrap();
    assert!(!json.to_lowercase().contains("nan"), "{json}");
    for x in [e.cost_to_go, e.log_psi, e.std_error, e.ess, e.control[0]] {
        assert!(x.is_finite());
    }
}

/// Delayed choice with the naive sampler, N = 200000: u at x = 0.5 for T = 2 and T = 0.5.
#[test]
fn delayed_choice_control_matches_tanh_law() {
    let mut scenario = bundled("delayed_choice.toml");
    scenario.settings.samples = 200_000;
    let c = controller(&scenario);
    for t_to_go in [2.0, 0.5] {
        let t = 2.0 - t_to_go;
        let e = c
            .estimate(&state(&scenario, [t, 0.5, 0.0]), t)
            .unwrap()
            .estimate;
        let u = delayed_choice_control(0.5, 1.0, t_to_go);
        assert!(
            (e.control[0] - u).abs() < 3.0 * e.control_std_error[0],
            "T={t_to_go}: u {} vs {u} (se {})",
            e.control[0],
            e.control_std_error[0]
        );
        if t_to_go == 0.5 {
            assert!(e.control[0] > 0.0, "committed to the nearer opening");
        }
    }
}
