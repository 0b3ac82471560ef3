//! Scenarios nobody tuned: slit problems drawn at random, each run closed loop with the
//! default settings (no `[controller]` table) against the exact optimal control of its closed
//! form on the same plant noise (`run --compare exact`).

mod common;
use common::{json, pathint, slit_log_psi};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::fmt::Write;

/// One random slit problem: its TOML text, start, and closed-form cost-to-go there.
struct Drawn {
    text: String,
    summary: String,
    exact_j: f64,
}

/// nu in [0.3, 2], R in [0.1, 1] (lambda = R nu), the wall at t1 in [0.6, 1.5] s, the end
/// 0.4 to 1 s after it, two or three openings 0.4 to 1.5 standard deviations of the diffusion
/// at the wall (`s = sqrt(nu t1)`) wide with centres within 3 s of 0, at least 0.3 s apart,
/// the start within s of 0, `phi = y^2/2`.
fn draw(rng: &mut ChaCha8Rng, index: usize) -> Drawn {
    let dt = 0.02;
    let nu: f64 = rng.random_range(0.3..2.0);
    let r: f64 = rng.random_range(0.1..1.0);
    let lambda = r * nu;
    let t1 = (rng.random_range(0.6..1.5f64) / dt).round() * dt;
    let tf = t1 + (rng.random_range(0.4..1.0f64) / dt).round() * dt;
    let s = (nu * t1).sqrt();
    let count = rng.random_range(2..=3usize);
    let mut openings: Vec<(f64, f64)> = Vec::new();
    while openings.len() < count {
        let width = rng.random_range(0.4..1.5) * s;
        let centre = rng.random_range(-3.0..3.0) * s;
        let (a, b) = (centre - width / 2.0, centre + width / 2.0);
        if openings
            .iter()
            .all(|(lo, hi)| b + 0.3 * s < *lo || a > *hi + 0.3 * s)
        {
            openings.push((a, b));
        }
    }
    openings.sort_by(|x, y| x.0.total_cmp(&y.0));
    let y0 = rng.random_range(-1.0..1.0) * s;
    let mut text = format!(
        "name = \"random_slit_{index}\"\n[plant]\ntype = \"point_mass\"\nradius = 1e-5\n\
         control = \"velocity\"\nactuated = [\"y\"]\ndrift = [1.0, 0.0, 0.0]\n\
         start = [0.0, {y0}, 0.0]\n[noise]\nnu = {nu}\nlambda = {lambda}\n[task]\n\
         duration = {tf}\ndt = {dt}\n\
         terminal_cost = {{ type = \"quadratic\", axes = [\"y\"], target = [0.0], weight = 1.0 }}\n"
    );
    let mut edges = vec![-1000.0];
    for (a, b) in &openings {
        edges.push(*a);
        edges.push(*b);
    }
    edges.push(1000.0);
    for pair in edges.chunks(2) {
        let (lo, hi) = (pair[0], pair[1]);
        write!(
            text,
            "[[obstacle]]\nshape = \"box\"\ncenter = [{t1}, {}, 0.0]\nhalf_extents = [1e-5, {}, 1.0]\n",
            0.5 * (lo + hi),
            0.5 * (hi - lo)
        )
        .unwrap();
    }
    let exact_j = -lambda * slit_log_psi(y0, lambda, nu, t1, tf - t1, &openings, 1.0);
    let summary = format!(
        "nu {nu:.3} lambda {lambda:.3} t1 {t1:.2} tf {tf:.2} y0 {y0:.3} openings {openings:.2?}"
    );
    Drawn {
        text,
        summary,
        exact_j,
    }
}

/// Ten random slit problems (seed 2026 of the generator), 40 episodes each with the default
/// settings, against the exact control on the same plant noise: survival at least the exact
/// control's minus 0.05, and on the episodes both controllers survived, the mean cost at most
/// 10% above the exact control's. Not against J itself: with killing, `J = -lambda log psi`
/// also charges the chance of dying, and the exact control's own survivors cost 16% and 27%
/// less than J in problems 2 and 3. The cost test is one-sided at two standard errors of the
/// paired mean difference: forty episodes measure a difference of costs to about 5% of the
/// cost (problem 2: 6%), so a controller that matches the exact one would fail a plain 10%
/// bar often, and one 30% worse than it still fails this one.
///
/// Five minutes on two cores, so not in the default suite: docs/results.md quotes its last run.
#[test]
#[ignore = "a five-minute study; docs/results.md quotes its last run"]
fn random_slit_scenarios_with_default_settings() {
    let mut rng = ChaCha8Rng::seed_from_u64(2026);
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"));
    let mut failures = Vec::new();
    for i in 0..10 {
        let d = draw(&mut rng, i);
        let path = dir.join(format!("random_slit_{i}.toml"));
        std::fs::write(&path, &d.text).unwrap();
        let out = json(&pathint(&[
            "run".as_ref(),
            path.as_os_str(),
            "--episodes".as_ref(),
            "40".as_ref(),
            "--compare".as_ref(),
            "exact".as_ref(),
            "--json".as_ref(),
        ]));
        let ours = &out["summary"];
        let exact = &out["exact"]["summary"];
        let (survival, cost) = (
            ours["survival_fraction"].as_f64().unwrap(),
            ours["mean_cost_survivors"]
                .as_f64()
                .unwrap_or(f64::INFINITY),
        );
        let exact_survival = exact["survival_fraction"].as_f64().unwrap();
        let exact_cost = exact["mean_cost_survivors"]
            .as_f64()
            .unwrap_or(f64::INFINITY);
        // The episodes both controllers survived (same plant noise): their survivors differ
        // where one survives more, and the harder paths it keeps cost more.
        let (mut ours_paired, mut exact_paired) = (Vec::new(), Vec::new());
        for (a, b) in out["episodes"]
            .as_array()
            .unwrap()
            .iter()
            .zip(out["exact"]["episodes"].as_array().unwrap())
        {
            if a["survived"].as_bool().unwrap() && b["survived"].as_bool().unwrap() {
                ours_paired.push(a["cost"].as_f64().unwrap());
                exact_paired.push(b["cost"].as_f64().unwrap());
            }
        }
        let both = ours_paired.len();
        let mean = |xs: &[f64]| xs.iter().sum::<f64>() / xs.len().max(1) as f64;
        let differences: Vec<f64> = ours_paired
            .iter()
            .zip(&exact_paired)
            .map(|(a, b)| a - b)
            .collect();
        let excess = mean(&differences);
        let spread = differences
            .iter()
            .map(|d| (d - excess).powi(2))
            .sum::<f64>()
            / (both.max(2) - 1) as f64;
        let excess_se = (spread / both.max(1) as f64).sqrt();
        let paired_exact = mean(&exact_paired);
        let line = format!(
            "{i}: {}\n   survival {survival:.3} (exact control {exact_survival:.3}), survivor cost {cost:.4} \
             (exact control {exact_cost:.4}, J {:.4}); on the {both} episodes both survived {:.4} \
             against {paired_exact:.4}, excess {:+.1}% +- {:.1}%; median ESS {:.1}%, {:.2} draws/step, \
             {} ms/step",
            d.summary,
            d.exact_j,
            mean(&ours_paired),
            100.0 * excess / paired_exact,
            100.0 * excess_se / paired_exact,
            100.0 * ours["median_ess_fraction"].as_f64().unwrap(),
            ours["mean_draws"].as_f64().unwrap(),
            ours["median_step_ms"],
        );
        println!("{line}");
        if survival < exact_survival - 0.05
            || both < 2
            || excess > 0.1 * paired_exact + 2.0 * excess_se
        {
            failures.push(line);
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}
