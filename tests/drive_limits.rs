//! A robot's drives saturate, and its true plant may carry less noise than the rollouts: the
//! rollouts simulate the saturated plant with the commanded inputs in the weights (so that
//! the estimates stay exact for it), every control returned is within the limits, and
//! `noise.plant` scales the true plant's noise alone.

mod common;
use common::{json, pathint, write_temp};
use pathint::controller::Controller;
use pathint::episode::run_episode;
use pathint::scenario::Scenario;
use std::path::Path;

/// A one-axis velocity-driven point mass from y = 0, `phi = (y - 0.5)^2 / 2` at T = 1 s,
/// `nu = 0.02`, `lambda = 0.05`, dt = 0.02, its speed limited to `max_speed` (none if 0).
fn slow_walker(max_speed: f64, sampler: &str, samples: usize) -> String {
    let limit = if max_speed > 0.0 {
        format!("max_speed = {max_speed}\n")
    } else {
        String::new()
    };
    format!(
        r#"name = "slow_walker"
[plant]
type = "point_mass"
radius = 0.001
control = "velocity"
actuated = ["y"]
start = [0.0, 0.0, 0.0]
{limit}[noise]
nu = 0.02
lambda = 0.05
[task]
duration = 1.0
dt = 0.02
terminal_cost = {{ type = "quadratic", axes = ["y"], target = [0.5], weight = 1.0 }}
[controller]
samples = {samples}
sampler = "{sampler}"
seed = 3
"#
    )
}

/// The largest magnitude of any control an episode's controller returned.
fn largest_control(report: &pathint::episode::EpisodeReport) -> f64 {
    report
        .controls
        .iter()
        .flatten()
        .fold(0.0f64, |m, u| m.max(u.abs()))
}

/// `estimate FILE --json` with further arguments: J and its standard error.
fn estimate(file: &str, extra: &[&str]) -> (f64, f64) {
    let mut args = vec!["estimate", file, "--json", "--quiet"];
    args.extend_from_slice(extra);
    let e = json(&pathint(&args));
    (
        e["cost_to_go"].as_f64().unwrap(),
        e["std_error"].as_f64().unwrap(),
    )
}

/// `J = -lambda log psi` of a velocity point mass whose displacement at T is Gaussian with
/// variance `s2`, for `phi = (y - a)^2 / 2` from y = 0.
fn gaussian_cost_to_go(lambda: f64, s2: f64, a: f64) -> f64 {
    -lambda * (0.5 * (lambda / (lambda + s2)).ln() - a * a / (2.0 * (lambda + s2)))
}

/// The rollouts simulate the saturated plant. Each step's velocity noise has standard
/// deviation `sqrt(nu / dt)` = 1 m/s and the drive delivers at most 1 m/s: a clipped
/// standard normal has variance `E[min(z^2, 1)]` = 0.51606, so over 50 steps the end
/// displacement has variance 0.5161 nu T (a sum of 50 independent clipped steps, Gaussian to
/// within the central limit's error, far below the tolerance here), not nu T. The naive
/// estimate (20 000 rollouts of the uncontrolled, saturated plant) must match the saturated
/// closed form, J = 0.10830, within 4 standard errors, and be far from the unsaturated one,
/// 0.09770, by 10 or more (measured: 0.10842 +- 0.00033; without the limit 0.09777 +-
/// 0.00041).
///
/// The weights see the commanded inputs: a drift of 0.2 m/s (a nominal control sequence)
/// pushes every rollout's command further into saturation, and its importance-sampled
/// estimate (20 000 rollouts; measured 0.10821 +- 0.00026, ESS 13 000) must agree with the
/// naive one within 4 combined standard errors. Weights that used the delivered (clipped)
/// inputs would not be those of the saturated plant's path measure.
#[test]
fn the_rollouts_simulate_the_saturated_plant_and_their_weights_stay_exact() {
    let clipped = 0.51606;
    let saturated = gaussian_cost_to_go(0.05, clipped * 0.02, 0.5);
    let free = gaussian_cost_to_go(0.05, 0.02, 0.5);
    assert!((saturated - 0.10830).abs() < 5e-5 && (free - 0.09770).abs() < 5e-5);

    let file = write_temp("slow_walker.toml", &slow_walker(1.0, "naive", 20_000));
    let (naive, naive_se) = estimate(&file, &[]);
    assert!(
        (naive - saturated).abs() < 4.0 * naive_se,
        "naive {naive} +- {naive_se}, saturated closed form {saturated}"
    );
    assert!(
        (naive - free).abs() > 10.0 * naive_se,
        "naive {naive} +- {naive_se} is the unsaturated {free}"
    );

    let plan = write_temp("slow_walker_plan.txt", &"0.2\n".repeat(50));
    let (drifted, drifted_se) = estimate(&file, &["--sampler", "nominal", "--nominal", &plan]);
    let combined = (naive_se.powi(2) + drifted_se.powi(2)).sqrt();
    assert!(
        (drifted - naive).abs() < 4.0 * combined,
        "drifted {drifted} +- {drifted_se} against naive {naive} +- {naive_se}"
    );
}

/// A force-driven 1 kg point mass whose drive gives at most 2 N, under force noise of
/// `sqrt(nu / dt)` = 7 N per step, told to go 1 m in 1 s: every control the controller
/// returns is within 2 N, and the true plant's velocity changes by at most 2 N / 1 kg * dt
/// a step (f32 rounding aside), so the drive delivered no more either. The episode counts
/// the steps whose control was clipped.
#[test]
fn a_point_mass_is_driven_within_its_force_limit() {
    let text = r#"name = "weak_drive"
[plant]
type = "point_mass"
radius = 0.01
mass = 1.0
control = "force"
actuated = ["x", "y"]
max_force = 2.0
[noise]
nu = 1.0
lambda = 1.0
[task]
duration = 1.0
dt = 0.02
terminal_cost = { type = "quadratic", axes = ["x", "y"], target = [1.0, 0.0], weight = 100.0 }
[controller]
samples = 64
seed = 5
"#;
    let path = write_temp("weak_drive.toml", text);
    let s = Scenario::load(&path).unwrap();
    let problem = s.point_mass_problem().unwrap();
    let mut controller = Controller::new(problem, s.settings.clone()).unwrap();
    let report = run_episode(&mut controller, &s.start_state(None), 0, None).unwrap();
    assert!(report.survived);
    let peak = largest_control(&report);
    assert!(peak <= 2.0, "a control of {peak} N");
    assert!(report.saturated_steps > 0, "the task needs the whole drive");
    for (k, w) in report.states.windows(2).enumerate() {
        for axis in 0..2 {
            let dv = (w[1].v[axis] - w[0].v[axis]).abs();
            assert!(dv <= 2.0 * 0.02 * (1.0 + 1e-5), "step {k}: dv {dv}");
        }
    }
    // Asked of the drive, with the plant's noise: well beyond its limit.
    assert!(report.peak_effort_fraction.unwrap() > 2.0);
}

/// `noise.plant` scales the true plant's noise alone, drawing the same numbers: at 0 a
/// velocity point mass ends exactly where its controls take it, `y_T = y_0 + sum u_k dt`
/// (to f32 rounding), and at 0.25 each step's noise is half that of the plant at 1 on the
/// same seed (the controls then differ: the states they see do).
#[test]
fn the_plant_noise_share_scales_the_true_plants_noise_alone() {
    let noise = |share: &str| {
        let text = slow_walker(0.0, "adaptive", 64).replace(
            "lambda = 0.05\n",
            &format!("lambda = 0.05\nplant = {share}\n"),
        );
        let path = write_temp(&format!("plant_share_{share}.toml"), &text);
        let s = Scenario::load(&path).unwrap();
        let problem = s.point_mass_problem().unwrap();
        let mut controller = Controller::new(problem, s.settings.clone()).unwrap();
        let report = run_episode(&mut controller, &s.start_state(None), 0, None).unwrap();
        // The plant's noise of each step: what moved it beyond its control.
        report
            .states
            .windows(2)
            .zip(&report.controls)
            .map(|(w, u)| (w[1].q[1] - w[0].q[1]) / 0.02 - u[0])
            .collect::<Vec<f64>>()
    };
    let (none, quarter, whole) = (noise("0.0"), noise("0.25"), noise("1.0"));
    assert_eq!(none.len(), 50);
    assert!(none.iter().all(|e| e.abs() < 1e-4), "{none:?}");
    for (k, (q, w)) in quarter.iter().zip(&whole).enumerate() {
        assert!(
            (q - 0.5 * w).abs() < 1e-4 * (1.0 + w.abs()),
            "step {k}: {q} against half of {w}"
        );
    }
    assert!(
        whole.iter().any(|e| e.abs() > 0.1),
        "the plant at 1 is noisy"
    );
}

/// What the scenario says of the limits and the share is checked, each key by name.
#[test]
fn bad_limits_and_shares_are_refused_by_name() {
    let refused = |edit: &dyn Fn(String) -> String, says: &[&str]| {
        let text = edit(slow_walker(1.0, "naive", 16));
        let path = write_temp("bad_limit.toml", &text);
        let out = pathint(&["estimate", &path]);
        let err = String::from_utf8_lossy(&out.stderr).into_owned();
        assert_eq!(out.status.code(), Some(2), "{text}\n{err}");
        for s in says {
            assert!(err.contains(s), "{err} lacks {s}");
        }
    };
    refused(
        &|t| t.replace("max_speed = 1", "max_force = 1"),
        &["plant.max_force", "max_speed"],
    );
    refused(
        &|t| t.replace("max_speed = 1", "max_speed = -1"),
        &["plant.max_speed", "positive"],
    );
    refused(
        &|t| t.replace("max_speed = 1", "max_speed = [1.0, 2.0]"),
        &["plant.max_speed", "2 values", "1 actuated"],
    );
    refused(
        &|t| t.replace("lambda = 0.05\n", "lambda = 0.05\nplant = 1.5\n"),
        &["noise.plant", "share"],
    );
    let arm = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/arm_reach.toml");
    let text = std::fs::read_to_string(&arm)
        .unwrap()
        .replace("[noise]", "max_force = 3.0\n[noise]")
        .replace(
            "../robots",
            &format!("{}/robots", env!("CARGO_MANIFEST_DIR")),
        );
    let path = write_temp("arm_max_force.toml", &text);
    let out = pathint(&["estimate", &path]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("plant.max_force") && err.contains("URDF"),
        "{err}"
    );
}

/// cylinder_push at seed 77, episode 9, the regression: before the pusher's drive had a
/// limit, a feedback law of
/// 5e3 N per metre of the cart threw every rollout of a draw to 1e4 N and more at step 463,
/// the control at step 464 was (7834, 38208) N, the pusher flew 42 m, and the episode cost
/// 34 399 (the 20 episodes' median: 3.1). Now every control is within the 20 N drive, the
/// pusher stays within 3 m of the goal (it starts 1 m from it), the cost is below twice the
/// 20 episodes' median (15.8 since the cart's weight is 5; the episode itself: 18.7), and the
/// cart ends within 5 cm (0.95 cm).
#[test]
fn cylinder_push_seed_77_episode_9_stays_within_its_drive() {
    let s = common::bundled("cylinder_push.toml");
    let mut settings = s.settings.clone();
    settings.seed = 77;
    let start = s.episode_start(&s.start_state(None), 77, 9).unwrap();
    let mut controller = Controller::new(s.point_mass_problem().unwrap(), settings).unwrap();
    let report = run_episode(&mut controller, &start, 9, None).unwrap();
    assert!(report.survived, "{:?}", report.death);
    let peak = largest_control(&report);
    assert!(peak <= 20.0, "a control of {peak} N");
    let farthest = report
        .states
        .iter()
        .map(|x| x.q[0].hypot(x.q[1]))
        .fold(0.0f64, f64::max);
    assert!(farthest < 3.0, "the pusher went {farthest} m out");
    assert!(report.cost < 31.6, "cost {}", report.cost);
    let error = report.object_error.unwrap();
    assert!(error < 0.05, "the cart ended {error} m from the goal");
}
