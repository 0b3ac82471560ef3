//! The bundled 7-dof reaching task in closed loop, and its reproducibility.

mod common;
use common::{json, pathint};
use std::sync::OnceLock;

fn run(args: &[&str]) -> serde_json::Value {
    run_scenario("scenarios/arm_reach.toml", args)
}

fn run_scenario(scenario: &str, args: &[&str]) -> serde_json::Value {
    json(&pathint(&[&["run", scenario, "--json"], args].concat()))
}

/// A copy of `arm_reach_torque.toml` with `key` added to its plant, written to the tests'
/// scratch folder as `arm_reach_torque_<suffix>.toml`, its robot file named by absolute path
/// (a test never writes into the bundled `scenarios/`).
fn torque_reach_with(suffix: &str, key: &str) -> std::path::PathBuf {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("scenarios/arm_reach_torque.toml")).unwrap();
    let relative = "urdf = \"../robots/";
    assert!(text.contains("control = \"torque\"\n") && text.contains(relative));
    let absolute = format!("urdf = \"{}/", root.join("robots").display());
    let plant = format!("control = \"torque\"\n{key}\n");
    let text = text
        .replace("control = \"torque\"\n", &plant)
        .replace(relative, &absolute);
    let path = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("arm_reach_torque_{suffix}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

/// Episodes of a `run --json` report that survived and ended within `metres` of the target
/// (and, with `radians`, within that angle of the target rotation).
fn reached(report: &serde_json::Value, metres: f64, radians: Option<f64>) -> usize {
    report["episodes"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| {
            e["survived"] == true
                && e["reach_error"].as_f64().expect("a reach error") < metres
                && radians.is_none_or(|r| e["orientation_error"].as_f64().unwrap() < r)
        })
        .count()
}

/// `run scenarios/arm_reach.toml --episodes 10 --seed 1`, shared by the tests that read it.
fn velocity_reach() -> &'static serde_json::Value {
    static REPORT: OnceLock<serde_json::Value> = OnceLock::new();
    REPORT.get_or_init(|| run(&["--episodes", "10", "--seed", "1"]))
}

/// `run scenarios/arm_reach.toml --episodes 10` with the scenario's own (default, adaptive)
/// sampler: every episode within 2 cm, and the weights healthy: the median ESS over the
/// control steps at least 10% of the rollouts, in every episode.
#[test]
fn arm_reach_ends_within_2_cm_with_healthy_weights() {
    let report = velocity_reach();
    assert_eq!(report["episodes"].as_array().unwrap().len(), 10);
    assert_eq!(reached(report, 0.02, None), 10, "{report}");
    for e in report["episodes"].as_array().unwrap() {
        assert!(e["median_ess_fraction"].as_f64().unwrap() >= 0.1, "{e}");
    }
    assert!(report["summary"]["median_ess_fraction"].as_f64().unwrap() >= 0.1);
}

/// The same reach driven by joint accelerations (`arm_reach_smooth.toml`): all 10 episodes
/// within 2 cm, no joint ever beyond its URDF speed limit (2 rad/s; a killing set on the
/// velocity state), and smoother than the velocity-driven run of the same task.
///
/// Both jerks are set by the noise the plant receives. Velocity control: `v_k = u_k + eps_k`
/// with `Var eps = nu_v / dt`, the jerk is the second difference of `v` over `dt^2`, so its
/// mean square is at least `6 nu_v / dt^5` (5.6e6 at nu_v = 0.003, dt = 0.02). Acceleration
/// control: the jerk is the first difference of the acceleration over `dt`, at least
/// `2 nu_a / dt^3` (7.5e3 at nu_a = 0.03). Each mean is over 10 x 47 x 7 = 3290 squared
/// Gaussian terms (relative standard error about 5% with the windows' overlap); the smooth
/// controls add a little on top: the tests allow 0.8 to 1.5 times the floor.
#[test]
fn acceleration_control_is_smoother_and_within_speed_limits() {
    let smooth = run_scenario(
        "scenarios/arm_reach_smooth.toml",
        &["--episodes", "10", "--seed", "1"],
    );
    assert_eq!(reached(&smooth, 0.02, None), 10, "{smooth}");
    for e in smooth["episodes"].as_array().unwrap() {
        let peak = e["peak_speed_fraction"]
            .as_f64()
            .expect("arm7 has speed limits");
        assert!(peak < 1.0, "{e}");
    }
    let dt: f64 = 0.02;
    let jerk = |r: &serde_json::Value| r["summary"]["mean_squared_jerk"].as_f64().unwrap();
    let (smooth_jerk, velocity_jerk) = (jerk(&smooth), jerk(velocity_reach()));
    let floors = [
        (smooth_jerk, 2.0 * 0.03 / dt.powi(3)),
        (velocity_jerk, 6.0 * 0.003 / dt.powi(5)),
    ];
    for (measured, floor) in floors {
        assert!(
            (0.8 * floor..1.5 * floor).contains(&measured),
            "mean squared jerk {measured:e} against a noise floor of {floor:e}"
        );
    }
    assert!(
        smooth_jerk < velocity_jerk / 100.0,
        "{smooth_jerk:e} vs {velocity_jerk:e}"
    );
}

/// `arm_reach_torque.toml`, the reach driven by joint torques under gravity on top of the
/// arm's gravity compensation, torque noise `0.03 M^2`: at least 9 of 10 episodes within 2 cm
/// of the target, the median ESS over each episode's control steps at least 5% of the
/// rollouts, and the torques the URDF's effort limits allow.
fn torque_reach_holds(seed: &str) {
    let report = run_scenario(
        "scenarios/arm_reach_torque.toml",
        &["--episodes", "10", "--seed", seed],
    );
    assert!(reached(&report, 0.02, None) >= 9, "seed {seed}: {report}");
    for e in report["episodes"].as_array().unwrap() {
        assert!(e["median_ess_fraction"].as_f64().unwrap() >= 0.05, "{e}");
        let effort = e["peak_effort_fraction"]
            .as_f64()
            .expect("arm7 has effort limits");
        assert!(effort < 1.0, "{e}");
    }
}

/// In `run` a torque-driven arm's true plant is Rapier's multibody pipeline (the default
/// `plant.simulator`) and its rollouts step the joint-space model: each episode reports the
/// model's deviation from the simulator per step, and it is small against the task. Were the
/// 50 steps' largest deviation to add up in one direction, the tool would drift a tenth of the
/// reach's 2 cm tolerance (so 0.04 mm a step at most). It is not 0 (another simulator ran).
/// The velocities after a step are compared too (a position deviation is only `dt` times a
/// velocity deviation, which the steps after it carry on): a joint velocity off by `dv` for
/// the rest of the 1 s task moves a tool 0.8 m out by 0.8 `dv` m, so the largest must stay
/// under a tenth of the tolerance over that lever (2.5e-3 rad/s; measured 1.5e-4).
/// With `simulator = "joint_space"` the model is the true plant: no mismatch, other numbers.
#[test]
fn a_torque_arm_s_true_plant_is_rapier_and_the_model_mismatch_is_reported() {
    let path = torque_reach_with("model_simulator", "simulator = \"joint_space\"");
    let model = run_scenario(path.to_str().unwrap(), &["--episodes", "2"]);
    let rapier = run_scenario("scenarios/arm_reach_torque.toml", &["--episodes", "2"]);
    for e in rapier["episodes"].as_array().unwrap() {
        let m = &e["model_mismatch"];
        assert_eq!(m["simulator"], "rapier", "{e}");
        let (median, max) = (
            m["median_m"].as_f64().unwrap(),
            m["max_m"].as_f64().unwrap(),
        );
        assert!(median > 0.0 && median <= max, "{m}");
        assert!(max < 0.1 * 0.02 / 50.0, "{m}");
        let (v_median, v_max) = (
            m["velocity_median"].as_f64().unwrap(),
            m["velocity_max"].as_f64().unwrap(),
        );
        assert!(v_median > 0.0 && v_median <= v_max, "{m}");
        assert!(v_max < 0.1 * 0.02 / 0.8, "{m}");
    }
    assert_eq!(rapier["summary"]["model_mismatch"]["simulator"], "rapier");
    assert!(model["summary"].get("model_mismatch").is_none());
    for (a, b) in rapier["episodes"]
        .as_array()
        .unwrap()
        .iter()
        .zip(model["episodes"].as_array().unwrap())
    {
        assert!(b.get("model_mismatch").is_none(), "{b}");
        assert_ne!(a["reach_error"], b["reach_error"]);
    }
}

/// `plant.simulator` is refused with the key named where it means nothing (a velocity-driven
/// arm follows its commands; a point mass has no model apart from its simulator) and for an
/// unknown value.
#[test]
fn a_simulator_where_it_means_nothing_is_refused() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let read = |name: &str| std::fs::read_to_string(dir.join(name)).unwrap();
    let cases = [
        (
            read("arm_reach.toml").replace("[noise]", "simulator = \"rapier\"\n[noise]"),
            "applies only to control = \"torque\"",
        ),
        (
            read("arm_reach_torque.toml").replace(
                "control = \"torque\"\n",
                "control = \"torque\"\nsimulator = \"mujoco\"\n",
            ),
            "\"rapier\"",
        ),
        (
            read("double_slit.toml").replace("[noise]", "simulator = \"rapier\"\n[noise]"),
            "applies only to type = \"urdf\"",
        ),
    ];
    for (text, why) in cases {
        let err = pathint::scenario::Scenario::parse(&text, &dir.join("x.toml"))
            .err()
            .expect("refused")
            .to_string();
        assert!(
            err.contains("plant.simulator") && err.contains(why),
            "{err}"
        );
    }
}

#[test]
fn a_torque_driven_arm_under_gravity_reaches_within_2_cm() {
    torque_reach_holds("1");
}

/// Seeds 2 and 3 of the same (3 minutes): `cargo test --release --test arm -- --ignored`.
#[test]
#[ignore]
fn a_torque_driven_arm_under_gravity_reaches_for_other_seeds() {
    torque_reach_holds("2");
    torque_reach_holds("3");
}

/// `estimate scenarios/arm_reach.toml` with the default sampler: ESS at least 10% of N at
/// N = 200, flagged reliable, and J at N = 200 and N = 2000 (other seeds) within 3 combined
/// standard errors of each other. (The paper's naive and the nominal sampler give ESS 1 here,
/// with J differing by 50% between seeds at a reported error of 0.0006.)
#[test]
fn arm_reach_estimate_has_healthy_weights_and_consistent_errors() {
    let small = json(&pathint(&[
        "estimate",
        "scenarios/arm_reach.toml",
        "--json",
        "--seed",
        "1",
    ]));
    let large = json(&pathint(&[
        "estimate",
        "scenarios/arm_reach.toml",
        "--json",
        "--seed",
        "2",
        "--samples",
        "2000",
    ]));
    assert!(small["ess"].as_f64().unwrap() >= 20.0, "{small}");
    assert_eq!(small["reliable"], true);
    let (j1, e1) = (
        small["cost_to_go"].as_f64().unwrap(),
        small["std_error"].as_f64().unwrap(),
    );
    let (j2, e2) = (
        large["cost_to_go"].as_f64().unwrap(),
        large["std_error"].as_f64().unwrap(),
    );
    println!("J = {j1:.6} +- {e1:.6} (N = 200), {j2:.6} +- {e2:.6} (N = 2000)");
    assert!(
        (j1 - j2).abs() < 3.0 * (e1 * e1 + e2 * e2).sqrt(),
        "{small}\n{large}"
    );
}

#[test]
fn an_arm_episode_is_the_same_for_any_thread_count() {
    let one = run(&["--episodes", "2", "--seed", "3", "--threads", "1"]);
    let two = run(&["--episodes", "2", "--seed", "3", "--threads", "2"]);
    for (a, b) in one["episodes"]
        .as_array()
        .unwrap()
        .iter()
        .zip(two["episodes"].as_array().unwrap())
    {
        assert_eq!(a["cost"], b["cost"]);
        assert_eq!(a["reach_error"], b["reach_error"]);
    }
}

/// arm_reach_around_obstacle with every controller setting at its default: all 10 episodes
/// get past the ball and end within 2 cm (measured: 0.4 to 7.7 mm, median ESS 87%; the
/// `nominal` sampler on the same noise: 9 survive, mean survivor cost 0.55 against 0.012).
#[test]
fn arm_reach_around_obstacle_gets_past_the_ball_in_every_episode() {
    let report = run_scenario(
        "scenarios/arm_reach_around_obstacle.toml",
        &["--episodes", "10", "--seed", "1"],
    );
    // A plant that touched the ball did not survive; survivors never touched it.
    assert_eq!(reached(&report, 0.02, None), 10, "{report}");
}

/// The planar arm threads its last link through the 14 cm opening: at least 9 of 10 episodes
/// survive and end within 2 cm of the target with the link within 0.1 rad of level. (Seeds
/// 1-6, 60 episodes: 59 survived, all within 2 cm; orientation errors 0.01-0.05 rad in seeds
/// 1-2. Without the orientation term the link ended 0.14-0.23 rad off level in episodes 0-4.)
#[test]
fn planar_reach_slit_threads_the_tool_through_the_opening() {
    let report = run_scenario(
        "scenarios/planar_reach_slit.toml",
        &["--episodes", "10", "--seed", "1"],
    );
    assert!(reached(&report, 0.02, Some(0.1)) >= 9, "{report}");
}

/// `plant.dynamics = "rapier"` (Rapier's multibody pipeline steps the torque-driven arm)
/// gives the cost-to-go of the default joint-space dynamics at arm_reach_torque's start:
/// 1000 rollouts a draw of each, the two estimates within three standard errors of their
/// difference (the two integrators differ by about `dt |v|` of the forces, far below that),
/// each with most rollouts alive; and they are not the same numbers (another simulator ran).
#[test]
fn rapier_dynamics_give_the_joint_space_cost_to_go() {
    let path = torque_reach_with("rapier_dynamics", "dynamics = \"rapier\"");
    let estimate = |scenario: &str| {
        json(&pathint(&[
            "estimate",
            scenario,
            "--samples",
            "1000",
            "--json",
        ]))
    };
    let rapier = estimate(path.to_str().unwrap());
    let ours = estimate("scenarios/arm_reach_torque.toml");
    let (j, j_rapier) = (
        ours["cost_to_go"].as_f64().unwrap(),
        rapier["cost_to_go"].as_f64().unwrap(),
    );
    let se = ours["std_error"]
        .as_f64()
        .unwrap()
        .hypot(rapier["std_error"].as_f64().unwrap());
    assert!(
        (j - j_rapier).abs() <= 3.0 * se,
        "J {j} (joint space) against {j_rapier} (Rapier), se of the difference {se}"
    );
    assert_ne!(j, j_rapier);
    for e in [&ours, &rapier] {
        assert!(e["alive_fraction"].as_f64().unwrap() > 0.5, "{e}");
    }
}
