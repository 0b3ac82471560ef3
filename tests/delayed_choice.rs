//! Delayed choice (Kappen 2005, Fig. 3): two narrow openings at +-1 reached at t1 = 2,
//! `u = (tanh(x/(nu T)) - x)/T` with `T = t1 - t`.
//!
//! Estimator: the naive sampler with the control averaged over each rollout's inputs up to
//! the step in which the first rollout dies (`control_window = 2.0` in the scenario, cut at the
//! wall). Before the wall no cost acts, so the average is exact: given the position at the
//! window's end, the mean of a Brownian increment is the mean increment (the bridge). Its
//! variance is about `nu / (W ESS)` for a window of W seconds, against `nu / (dt ESS)` for the
//! paper's first increment: at T = 2 with N = 200000 (ESS about 8000) the standard error
//! is 0.005 instead of 0.08.

mod common;
use common::*;

#[test]
fn control_matches_tanh_law_on_the_grid() {
    let mut scenario = bundled("delayed_choice.toml");
    scenario.settings.samples = 200_000;
    let c = controller(&scenario);
    for t_to_go in [2.0, 1.0, 0.5] {
        let t = 2.0 - t_to_go;
        for x in [0.25, 0.5, 1.0, 1.5] {
            let e = c
                .estimate(&state(&scenario, [t, x, 0.0]), t)
                .unwrap()
                .estimate;
            let u = delayed_choice_control(x, 1.0, t_to_go);
            let (got, se) = (e.control[0], e.control_std_error[0]);
            println!("T = {t_to_go}, x = {x}: u = {got:.4} +- {se:.4}, theory {u:.4}");
            assert!(
                (got - u).abs() < 3.0 * se,
                "T={t_to_go} x={x}: {got} vs {u} (se {se})"
            );
            assert!((got - u).abs() < 0.05, "T={t_to_go} x={x}: {got} vs {u}");
        }
    }
}

/// The window cut: with the wall inside the window the estimate would average over the
/// kills; the cut keeps it at the steps before the first death, and a first-increment
/// estimate (window of one step) agrees with it within their standard errors.
#[test]
fn windowed_and_first_increment_estimates_agree() {
    let mut scenario = bundled("delayed_choice.toml");
    scenario.settings.samples = 200_000;
    let windowed = controller(&scenario)
        .estimate(&state(&scenario, [1.0, 0.5, 0.0]), 1.0)
        .unwrap()
        .estimate;
    scenario.settings.window = Some(1);
    let first = controller(&scenario)
        .estimate(&state(&scenario, [1.0, 0.5, 0.0]), 1.0)
        .unwrap()
        .estimate;
    let se = (windowed.control_std_error[0].powi(2) + first.control_std_error[0].powi(2)).sqrt();
    assert!((windowed.control[0] - first.control[0]).abs() < 3.0 * se);
    // The window divides the standard error by about sqrt(49 steps) = 7.
    assert!(first.control_std_error[0] > 4.0 * windowed.control_std_error[0]);
}
